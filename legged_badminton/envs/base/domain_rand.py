"""Domain randomization: per-world draws written into the model once (robot friction, added base mass, actuator
dynamics), and the random base pushes of the step.

The model draws come from the env's numpy generator, in a fixed order (friction, base mass, actuators), at
construction; the pushes take their numbers from the step's block of uniforms, on the device.
"""

from __future__ import annotations

import re

import numpy as np
import torch

import newton
from legged_badminton.envs.base.config import ActuatorRandCfg, DomainRandCfg
from legged_badminton.errors import ConfigError


def randomize_friction(model: newton.Model, rng: np.random.Generator, lo_hi: tuple[float, float], num_envs: int,
                       shapes_per_world: int) -> np.ndarray:
    """One friction coefficient per world, U(lo, hi), on every robot shape of that world; returns them (n,)."""
    lo, hi = lo_hi
    mu = rng.uniform(lo, hi, num_envs).astype(np.float32)
    arr = model.shape_material_mu.numpy()
    robot_shapes = arr[: num_envs * shapes_per_world].reshape(num_envs, shapes_per_world)
    robot_shapes[:] = mu[:, None]
    arr[: num_envs * shapes_per_world] = robot_shapes.reshape(-1)
    model.shape_material_mu.assign(arr)
    return mu


def add_base_mass(model: newton.Model, rng: np.random.Generator, lo_hi: tuple[float, float], num_envs: int,
                  bodies_per_world: int, base_body: int) -> np.ndarray:
    """U(lo, hi) kg added to each world's base (inertia scaled alike); returns the added masses (n,)."""
    lo, hi = lo_hi
    dm = rng.uniform(lo, hi, num_envs).astype(np.float32)
    mass = model.body_mass.numpy().reshape(num_envs, bodies_per_world)
    inertia = model.body_inertia.numpy().reshape(num_envs, bodies_per_world, 3, 3)
    scale = (mass[:, base_body] + dm) / mass[:, base_body]
    inertia[:, base_body] *= scale[:, None, None]  # same shape, heavier: inertia scales with mass
    mass[:, base_body] += dm
    model.body_mass.assign(mass.reshape(-1))
    model.body_inertia.assign(inertia.reshape(-1, 3, 3))
    model.body_inv_mass.assign((1.0 / mass).reshape(-1))
    model.body_inv_inertia.assign(np.linalg.inv(inertia).reshape(-1, 3, 3).astype(np.float32))
    return dm


def draw_actuator_scales(cfg: DomainRandCfg, actuator_groups: dict, joint_names: list[str], rng: np.random.Generator,
                         num_envs: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per-world, per-joint scales of the configured actuator groups' dynamics: ({quantity: (n, a) scales, 1 where
    nothing is drawn}, (n, k) the drawn scales of the randomized (quantity, joint) pairs, for the critic)."""
    n, a = num_envs, len(joint_names)
    scales = {q: np.ones((n, a)) for q in ActuatorRandCfg.QUANTITIES}
    drawn = []
    for gname, rcfg in cfg.actuators.items():
        if gname not in actuator_groups:
            raise ConfigError(f"env.domain_rand.actuators: {gname!r} is not an actuator group; groups: "
                              f"{list(actuator_groups)}")
        pats = actuator_groups[gname].joint_names
        cols = [i for i, j in enumerate(joint_names) if any(re.fullmatch(p, j) for p in pats)]
        for q in ActuatorRandCfg.QUANTITIES:
            rng_q = getattr(rcfg, q)
            if rng_q is None:
                continue
            draw = rng.uniform(rng_q[0], rng_q[1], (n, len(cols)))
            scales[q][:, cols] = draw
            drawn.append(draw)
    return scales, (np.concatenate(drawn, axis=1) if drawn else np.zeros((n, 0)))


def push_due(cfg: DomainRandCfg, has_floating_base: bool, step: int, dt: float) -> bool:
    """Whether the step numbered ``step`` pushes (every ``push_interval_s``; only a floating base is pushed)."""
    if cfg.push_interval_s is None or not has_floating_base:
        return False
    return step % max(int(round(cfg.push_interval_s / dt)), 1) == 0


def push_robots(joint_qd: torch.Tensor, u: torch.Tensor, max_push_vel_xy: float) -> None:
    """A random base velocity change in the horizontal plane, every env at once (``u``: (n, 2) U[0, 1)), in place on
    the free joint's velocity of ``joint_qd`` (n, dofs)."""
    joint_qd[:, 0:2] += (u * 2 - 1) * max_push_vel_xy
