"""Shuttlecock flight model (Cohen et al. 2015, as used by Ma et al. 2025).

    m dv/dt = m g - m |v| v / L

with aerodynamic length ``L = 2 m / (rho S C_D)`` (4.1 m measured in the paper) and gravity along -z of the map
frame. The mass cancels, so the model has two parameters, ``L`` and ``g``. Terminal speed is ``sqrt(g L)``.

One batched integrator (classical RK4) serves trajectory generation, EKF prediction and interception. ``L`` may
be a scalar or a per-env tensor (randomised aerodynamic length); ``dt`` may be a scalar or a per-env tensor
(variable time between detections).

:meth:`ShuttleFlightModel.acceleration` and :meth:`ShuttleFlightModel.step` also accept numpy arrays (same code,
elementwise arithmetic only): the deployment loop uses float64 numpy for its single-shuttle rollouts, where
torch's per-op overhead on 3-element tensors would dominate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from legged_badminton.perception.errors import PerceptionConfigError

DEFAULT_L = 4.1  # m, paper "Perception noise model" section
DEFAULT_G = 9.81  # m/s^2


def _norm(v):
    """|v| over the last axis, kept as a trailing axis; works for torch tensors and numpy arrays alike."""
    return (v * v).sum(-1)[..., None] ** 0.5


def _as_col(x, like):
    """A per-env scalar (N,) becomes (N, 1) so it broadcasts against (N, 3); python floats pass through."""
    if isinstance(x, np.ndarray):
        return x[..., None] if x.ndim >= 1 and x.ndim == like.ndim - 1 else x
    if isinstance(x, torch.Tensor):
        x = x.to(device=like.device, dtype=like.dtype)
        return x.unsqueeze(-1) if x.dim() >= 1 and x.dim() == like.dim() - 1 else x
    return x


@dataclass(frozen=True)
class ShuttleFlightModel:
    """Quadratic-drag point-mass model of a shuttlecock.

    Args:
        L: aerodynamic length in m (default 4.1, the paper's measurement).
        g: gravitational acceleration in m/s^2, acting along -z.
    """

    L: float = DEFAULT_L
    g: float = DEFAULT_G

    def __post_init__(self):
        if not (self.L > 0 and self.g > 0):
            raise PerceptionConfigError(f"ShuttleFlightModel: L and g must be > 0, got L={self.L}, g={self.g}")

    @property
    def terminal_speed(self) -> float:
        return (self.g * self.L) ** 0.5

    def acceleration(self, v: torch.Tensor, L: torch.Tensor | float | None = None) -> torch.Tensor:
        """dv/dt for velocities (..., 3); ``L`` overrides the model's length (scalar or (...,) tensor)."""
        L = self.L if L is None else _as_col(L, v)
        acc = _norm(v) * v / (-L)
        acc[..., 2] -= self.g  # in place: no constant tensor is built per call (cheap, CUDA-graph safe)
        return acc

    def drag_jacobian(self, v: torch.Tensor, L: torch.Tensor | float | None = None) -> torch.Tensor:
        """d(acceleration)/dv, shape (..., 3, 3): -(|v| I + v v^T / |v|) / L."""
        L = self.L if L is None else _as_col(L, v)
        speed = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
        eye = torch.eye(3, device=v.device, dtype=v.dtype)
        outer = v.unsqueeze(-1) * v.unsqueeze(-2) / speed.clamp_min(1e-9).unsqueeze(-1)
        L3 = L.unsqueeze(-1) if isinstance(L, torch.Tensor) else L
        return -(speed.unsqueeze(-1) * eye + outer) / L3

    def step(self, p: torch.Tensor, v: torch.Tensor, dt, L=None, substeps: int = 1):
        """Advance (p, v) (..., 3) by ``dt`` (float or (...,) tensor, may be 0 or negative) with RK4.

        Returns the new (p, v). ``substeps`` splits ``dt`` into equal RK4 steps.
        """
        h = _as_col(dt, p)
        if substeps > 1:
            h = h / substeps
        L = None if L is None else _as_col(L, v)
        for _ in range(substeps):
            k1v = self.acceleration(v, L)
            k2v = self.acceleration(v + 0.5 * h * k1v, L)
            k3v = self.acceleration(v + 0.5 * h * k2v, L)
            k4v = self.acceleration(v + h * k3v, L)
            # Position derivatives are the stage velocities.
            k1p, k2p, k3p, k4p = v, v + 0.5 * h * k1v, v + 0.5 * h * k2v, v + h * k3v
            p = p + (h / 6.0) * (k1p + 2 * k2p + 2 * k3p + k4p)
            v = v + (h / 6.0) * (k1v + 2 * k2v + 2 * k3v + k4v)
        return p, v

    def step_with_jacobian(self, p: torch.Tensor, v: torch.Tensor, dt, L=None, substeps: int = 1):
        """Like :meth:`step` and also the 6x6 state-transition Jacobian d(p', v')/d(p, v), shape (..., 6, 6).

        The Jacobian of each substep is the second-order expansion exp(A h) ~ I + A h + (A h)^2 / 2 of the
        continuous linearisation A = [[0, I], [0, J(v)]] at the substep's mean velocity, chained over substeps.
        """
        h = _as_col(dt, p)
        if substeps > 1:
            h = h / substeps
        L_col = None if L is None else _as_col(L, v)
        batch = p.shape[:-1]
        eye3 = torch.eye(3, device=p.device, dtype=p.dtype).expand(*batch, 3, 3)
        h3 = h.unsqueeze(-1) if isinstance(h, torch.Tensor) else h
        phi = torch.eye(6, device=p.device, dtype=p.dtype).expand(*batch, 6, 6).clone()
        for _ in range(substeps):
            p_new, v_new = self.step(p, v, h, L_col, substeps=1)
            # Linearise at the substep's mean velocity (midpoint rule): second-order accurate in h.
            jv = self.drag_jacobian(0.5 * (v + v_new), L_col)
            jh = jv * h3
            # exp([[0, I h], [0, J h]]) to second order: [[I, I h + J h^2/2], [0, I + J h + (J h)^2 / 2]]
            top_right = eye3 * h3 + 0.5 * jh * h3
            bottom_right = eye3 + jh + 0.5 * jh @ jh
            sub = torch.zeros(*batch, 6, 6, device=p.device, dtype=p.dtype)
            sub[..., :3, :3] = eye3
            sub[..., :3, 3:] = top_right
            sub[..., 3:, 3:] = bottom_right
            phi = sub @ phi
            p, v = p_new, v_new
        return p, v, phi

    def rollout(self, p0: torch.Tensor, v0: torch.Tensor, dt: float, n_steps: int, L=None, substeps: int = 1):
        """Trajectory from (p0, v0) (N, 3) sampled every ``dt`` for ``n_steps`` steps.

        Returns positions and velocities of shape (N, n_steps + 1, 3); index 0 is the initial state.
        """
        if n_steps < 0:
            raise PerceptionConfigError(f"rollout: n_steps must be >= 0, got {n_steps}")
        ps, vs = [p0], [v0]
        p, v = p0, v0
        for _ in range(n_steps):  # loop over time, batched over trajectories
            p, v = self.step(p, v, dt, L, substeps)
            ps.append(p)
            vs.append(v)
        return torch.stack(ps, dim=-2), torch.stack(vs, dim=-2)
