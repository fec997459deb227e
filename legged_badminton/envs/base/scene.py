"""The scene: env origins on a grid, the terrain under them, and one Newton world of the robot per env."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

import newton
from legged_badminton.envs.base.config import EnvCfg
from legged_badminton.errors import ConfigError


def grid_origins(num_envs: int, spacing: float) -> np.ndarray:
    """(num_envs, 3) origins on a square grid centred on the world origin, z = 0 (the terrain sets it)."""
    side = int(math.ceil(math.sqrt(num_envs)))
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)[:num_envs]
    origins = np.zeros((num_envs, 3), dtype=np.float32)
    origins[:, :2] = (ij - (side - 1) / 2.0) * spacing
    return origins


def terrain_size(cfg: EnvCfg, origins: np.ndarray) -> float:
    """Side of the square terrain: ``cfg.terrain.size``, or (None) just enough for the envs."""
    need = 2 * (float(np.abs(origins[:, :2]).max()) + 3.0)  # 3 m margin around the outermost envs
    size = need if cfg.terrain.size is None else cfg.terrain.size
    if size < need:
        raise ConfigError(f"terrain.size: {size} m is too small for {cfg.num_envs} envs at spacing "
                          f"{cfg.terrain.env_spacing} m (need >= {need:.1f} m, or leave it None for automatic)")
    return size


def build_worlds(cfg: EnvCfg, robot: newton.ModelBuilder, origins: np.ndarray, heights: np.ndarray, size: float,
                 terrain_group: int | None, device: str) -> newton.Model:
    """The finalized model: ``robot`` replicated at every origin, on the heightfield ``heights`` of side ``size`` (a
    flat ground plane when the terrain has no relief), a static global shape shared by all worlds."""
    n_envs = origins.shape[0]
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    # one batched pass (much faster than add_world per env for thousands of envs)
    scene.replicate(robot, n_envs,
                    xforms=[wp.transform(wp.vec3(*origins[i, :2], 0.0), wp.quat_identity()) for i in range(n_envs)])
    mu_ground = cfg.terrain.friction
    if cfg.domain_rand.friction_range is not None:
        # MuJoCo takes the max of the two geoms' friction: keep the floor at the range's low end so the
        # randomized robot friction decides the contact
        mu_ground = min(mu_ground, cfg.domain_rand.friction_range[0])
    shape_cfg = newton.ModelBuilder.ShapeConfig(mu=mu_ground)
    if terrain_group is not None:
        shape_cfg.collision_group = terrain_group
    n = heights.shape[0]
    if cfg.terrain.max_height_diff > 0:
        hf = newton.Heightfield(data=heights, nrow=n, ncol=n, hx=size / 2, hy=size / 2,
                                min_z=0.0, max_z=float(cfg.terrain.max_height_diff))
        scene.add_shape_heightfield(heightfield=hf, cfg=shape_cfg, label="terrain")
    else:
        scene.add_ground_plane(cfg=shape_cfg)
    return scene.finalize(device=device)
