"""Robot constants modules: one per robot (asset, joint order, default pose, actuator groups, contact and
termination bodies, sites), each with a ``robot_cfg()`` factory returning a fresh :class:`RobotCfg`. A task config
imports the one it needs; adding a robot is a new module here and a description folder under resources/robots/."""
