"""Constrained RL on rsl-rl 5.5.1: N-P3O (n_p3o), cost rollout storage, constraint terms, CPU benchmark task."""
