"""The supplement's racket-shuttle deflection model ("Deflection Error"), forward and inverted.

Forward, exactly as the supplement writes it (an elastic collision, reflected racket inertia >> shuttle's)::

    v_impact  = v_in - v_racket
    v_out     = v_in - 2 (v_impact . n) n + 2 (v_racket . n) n
              = v_in + (4 (v_racket . n) - 2 (v_in . n)) n

(the textbook reflection off a moving wall has 2 (v_racket . n) where the supplement's sum gives 4; we keep the
supplement's formula so that the deflection error matches the paper's metric, and use the same model to derive
the commanded face normal, so command and metric agree).

Inverse (the swing command's racket-face normal): given v_in, the commanded racket velocity v_r and the desired
outgoing direction u (unit), find n with v_out(n) = lambda u, lambda > 0. Since v_out - v_in is parallel to n,
n = (lambda u - v_in) / |lambda u - v_in|, and substituting gives lambda^2 - 4 lambda (u . v_r) - |v_in|^2
+ 4 (v_in . v_r) = 0, whose positive root is taken.
"""

from __future__ import annotations

import torch

NOMINAL_INCOMING = (-4.5, 0.0, -4.5)  # m/s, the supplement's nominal incoming shuttle velocity


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1, keepdim=True)


def outgoing_velocity(v_in: torch.Tensor, v_racket: torch.Tensor, normal: torch.Tensor) -> torch.Tensor:
    """(..., 3) outgoing shuttle velocity after the racket (velocity ``v_racket``, unit face normal ``normal``)."""
    return v_in + (4.0 * _dot(v_racket, normal) - 2.0 * _dot(v_in, normal)) * normal


def face_normal_for(v_in: torch.Tensor, v_racket: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit face normal that sends the shuttle along ``direction`` (unit) under :func:`outgoing_velocity`.

    The discriminant 4 (u . v_r)^2 + |v_in|^2 - 4 v_in . v_r is >= 0 whenever the racket moves along u and the
    shuttle comes toward it (u . v_in <= 0); it is clamped at 0 otherwise (the closest normal is returned)."""
    b = _dot(direction, v_racket)
    disc = (4.0 * b * b + _dot(v_in, v_in) - 4.0 * _dot(v_in, v_racket)).clamp_min(0.0)
    lam = 2.0 * b + disc.sqrt()
    m = lam * direction - v_in
    return m / torch.linalg.vector_norm(m, dim=-1, keepdim=True).clamp_min(1e-9)


def deflection_error(v_in: torch.Tensor, v_cmd: torch.Tensor, n_cmd: torch.Tensor, v_exec: torch.Tensor,
                     n_exec: torch.Tensor) -> torch.Tensor:
    """(...,) |v_out(commanded swing) - v_out(executed swing)| [m/s] for the same incoming shuttle (supplement)."""
    d = outgoing_velocity(v_in, v_cmd, n_cmd) - outgoing_velocity(v_in, v_exec, n_exec)
    return torch.linalg.vector_norm(d, dim=-1)
