"""Interception prediction: where and when the shuttle descends through a target height.

* :func:`predict_crossings` / :func:`predict_interception` roll the flight model forward from a state (e.g. the EKF
  estimate) and return the first *descending* crossing of each requested height. Batched over N; the loop runs over
  time steps only, and can stop early once every row has crossed its lowest height.
* :func:`linearized_interception` is the training approximation of the supplement (eq. "badminton_pred_approx"):
  instead of rolling out from the estimate, the estimation error at time t is propagated linearly to the swing
  time T along the noiseless trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from legged_badminton.perception.errors import PerceptionConfigError
from legged_badminton.perception.flight import ShuttleFlightModel


@dataclass
class Crossings:
    """Per row and height: crossing point (N, H, 3), velocity (N, H, 3), time from the start state (N, H), found."""

    point: torch.Tensor
    velocity: torch.Tensor
    time: torch.Tensor
    found: torch.Tensor


def predict_crossings(p, v, heights, flight: ShuttleFlightModel, dt: float = 0.01, horizon: float = 3.0, L=None,
                      early_exit: bool = True) -> Crossings:
    """First descending crossings of ``heights`` (N, H) (or (H,) / scalar, shared) by the trajectories from (p, v).

    Works on torch tensors (any device, batched training use) and on numpy arrays (single-shuttle deployment,
    where numpy's per-op cost is ~10x lower than torch's on 3-vectors); the code is the same.
    The bracketing RK4 step is found on a ``dt`` grid, then the crossing time is refined by Newton iterations on
    z(t) with exact (RK4) partial steps, so the result does not depend on ``dt`` beyond ~1e-6 m.
    A state already below a height with v_z < 0 has no crossing of it (found = False).
    ``early_exit`` checks every 10 steps whether all rows are done (one host sync per check on a GPU).
    """
    if dt <= 0 or horizon <= 0:
        raise PerceptionConfigError(f"predict_crossings: dt and horizon must be > 0, got {dt}, {horizon}")
    xp = np if isinstance(p, np.ndarray) else torch
    squeeze = p.ndim == 1
    if squeeze:
        p, v = p[None], v[None]
    n = p.shape[0]
    if xp is np:
        h = np.asarray(heights, dtype=p.dtype)
    else:
        h = torch.as_tensor(heights, device=p.device, dtype=p.dtype)
    h = h.reshape(1, -1) if h.ndim <= 1 else h
    h = h + 0 * p[:, :1]  # broadcast to (N, H)
    n_h = h.shape[1]
    found = h < -1e30  # all False, right type/device
    k_cross = 0 * h
    p_at = p[:, None, :] + 0 * h[..., None]  # state at the start of the bracketing step, (N, H, 3)
    v_at = v[:, None, :] + 0 * h[..., None]
    n_steps = int(round(horizon / dt))
    cur_p, cur_v = p, v
    for k in range(n_steps):  # loop over time; all rows and heights are handled together
        nxt_p, nxt_v = flight.step(cur_p, cur_v, dt, L)
        z0, z1 = cur_p[:, 2:3], nxt_p[:, 2:3]
        hit = (z0 >= h) & (z1 < h) & ~found
        k_cross = xp.where(hit, k_cross * 0 + k, k_cross)
        p_at = xp.where(hit[..., None], cur_p[:, None, :], p_at)
        v_at = xp.where(hit[..., None], cur_v[:, None, :], v_at)
        found = found | hit
        cur_p, cur_v = nxt_p, nxt_v
        if early_exit and k % 10 == 9 and bool(found.all()):
            break
    # Newton refinement of the fractional time inside the bracketing step.
    flat_p, flat_v = p_at.reshape(-1, 3), v_at.reshape(-1, 3)
    hf = h.reshape(-1)
    L_flat = L.repeat_interleave(n_h) if isinstance(L, torch.Tensor) and L.dim() == 1 else L
    s = 0 * hf + 0.5 * dt
    for _ in range(4):
        q, w = flight.step(flat_p, flat_v, s, L_flat)
        s = (s - (q[:, 2] - hf) / xp.minimum(w[:, 2], 0 * w[:, 2] - 1e-6)).clip(0, dt)
    q, w = flight.step(flat_p, flat_v, s, L_flat)
    time = k_cross * dt + s.reshape(n, n_h)
    out = Crossings(point=q.reshape(n, n_h, 3), velocity=w.reshape(n, n_h, 3), time=time, found=found)
    if squeeze:
        out = Crossings(out.point[0], out.velocity[0], out.time[0], out.found[0])
    return out


@dataclass
class Interception:
    point: torch.Tensor  # (N, 3)
    velocity: torch.Tensor  # (N, 3) shuttle velocity at the crossing
    time: torch.Tensor  # (N,) time from the given state to the crossing
    found: torch.Tensor  # (N,)


def predict_interception(p: torch.Tensor, v: torch.Tensor, height, flight: ShuttleFlightModel | None = None,
                         dt: float = 0.01, horizon: float = 3.0, L=None) -> Interception:
    """Interception point/time where the trajectory from (p, v) (N, 3) first descends through ``height``
    (scalar or (N,), map-frame z, e.g. base height + 0.9..1.4 m)."""
    flight = flight or ShuttleFlightModel()
    if isinstance(p, np.ndarray):
        hh = np.asarray(height, dtype=p.dtype)
    else:
        hh = torch.as_tensor(height, device=p.device, dtype=p.dtype)
    hh = hh.reshape(-1, 1) if hh.ndim == 1 else hh
    c = predict_crossings(p, v, hh, flight, dt, horizon, L)
    if p.ndim == 1:
        return Interception(c.point[0], c.velocity[0], c.time[0], c.found[0])
    return Interception(c.point[:, 0], c.velocity[:, 0], c.time[:, 0], c.found[:, 0])


def linearized_interception(p_T: torch.Tensor, p_t: torch.Tensor, v_t: torch.Tensor, p_hat_t: torch.Tensor,
                            v_hat_t: torch.Tensor, time_to_go: torch.Tensor | float, dt: float,
                            L: float | torch.Tensor = 4.1) -> torch.Tensor:
    """Supplement approximation of the interception predicted from the estimate (p_hat_t, v_hat_t)::

        p_hat_T ~ p_T + (p_hat_t - p_t) + (1 - 2 dt / L) (v_hat_t - v_t) (T - t)

    Args:
        p_T: true interception point (N, 3) (from the noiseless, e.g. pooled, trajectory).
        p_t, v_t: true shuttle state at the current time t (N, 3).
        p_hat_t, v_hat_t: EKF estimate at t (N, 3).
        time_to_go: T - t (N,) or scalar, clamped at 0 (after the swing the offset is the position error only).
        dt: the time step of the formula (the control step in training; see docs/perception.md on its accuracy).
        L: aerodynamic length (scalar or (N,)).
    """
    ttg = torch.as_tensor(time_to_go, device=p_T.device, dtype=p_T.dtype).clamp_min(0)
    ttg = ttg.unsqueeze(-1) if ttg.dim() == p_T.dim() - 1 else ttg
    L = L.unsqueeze(-1) if isinstance(L, torch.Tensor) and L.dim() == p_T.dim() - 1 else L
    return p_T + (p_hat_t - p_t) + (1 - 2 * dt / L) * (v_hat_t - v_t) * ttg
