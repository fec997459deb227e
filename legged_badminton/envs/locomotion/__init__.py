"""Velocity-tracking locomotion: a base-velocity command, its observation and tracking rewards (legged_gym's task).

The project uses it to check that a robot walks in this simulation at all (actuators, contacts, friction) before it
is asked to walk to a shuttle: ``anymal_locomotion`` (docs/anymal_locomotion.md)."""
