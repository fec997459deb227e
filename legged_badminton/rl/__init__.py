"""Thin extensions of rsl-rl used by the training scripts."""
