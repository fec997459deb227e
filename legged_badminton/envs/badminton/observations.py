"""Observation terms of the badminton task (supplement table S2). ``func(env, **params) -> (N, d)``.

Actor ("shared" rows) read only what the robot has on hardware: the perceived swing command, the camera's
measurement, proprioception. Critic-only rows read the simulator: hidden launch times, the next target, the true
command, the perception error, the drawn randomization.
"""

from __future__ import annotations

import torch

from legged_badminton.envs.badminton.court import court_origin
from legged_badminton.envs.badminton.swing_command import racket_normal
from legged_badminton.errors import ConfigError
from legged_badminton.utils.math import quat_rotate_inv

COMMAND_PARTS = ("pos", "vel", "normal", "valid")


def _check_parts(parts) -> None:
    bad = [p for p in parts if p not in COMMAND_PARTS]
    if bad:
        raise ConfigError(f"observations.swing_command.params.parts: {bad} not in {COMMAND_PARTS}")


def _command_rows(env, pos, vel, normal, valid, parts) -> torch.Tensor:
    rows = []
    v1 = valid.unsqueeze(-1)
    for p in parts:
        if p == "pos":  # the target relative to the sweet spot, in the base frame (paper, "Swing tracking")
            rows.append(torch.where(v1, quat_rotate_inv(env.base_quat, pos - env.ee_pos_w), 0.0))
        elif p == "vel":
            rows.append(quat_rotate_inv(env.base_quat, vel))
        elif p == "normal":
            rows.append(quat_rotate_inv(env.base_quat, normal))
        else:
            rows.append(valid.float().unsqueeze(-1))
    return torch.cat(rows, dim=-1)


# ------------------------------------------------------------------------------------------------ actor (shared)
def swing_command(env, command: str = "swing", parts: tuple[str, ...] = COMMAND_PARTS) -> torch.Tensor:
    """The racket interception command as the robot perceives it (paper's cmd): position (relative to the sweet
    spot), racket velocity and face normal at T, in the base frame, and whether there is one (zeros before)."""
    _check_parts(parts)
    c = env.command(command)
    return _command_rows(env, c.obs_pos, c.obs_vel, c.obs_normal, c.obs_valid, parts)


def time_to_interception(env, command: str = "swing") -> torch.Tensor:
    """Perceived time until the interception [s] (0 without a command)."""
    return env.command(command).obs_time.unsqueeze(-1)


def shuttle_in_camera(env, command: str = "shuttle") -> torch.Tensor:
    """The measurement delivered this step in the camera frame (0 where none) and the detection flag D."""
    last = env.command(command).last
    return torch.cat([last.p_cam_meas, last.detected.float().unsqueeze(-1)], dim=-1)


# ------------------------------------------------------------------------------------------------ critic only
def hidden_times(env, command: str = "shuttle") -> torch.Tensor:
    """t_hidden and t_hidden_next: time until the current and the next shuttle are launched."""
    return torch.stack(env.command(command).hidden_times(), dim=-1)


def ee_state_court(env) -> torch.Tensor:
    """Sweet-spot position and velocity in the court frame."""
    return torch.cat([env.ee_pos_w - court_origin(env), env.ee_vel_w], dim=-1)


def racket_facing(env) -> torch.Tensor:
    """The racket face normal in the court frame."""
    return racket_normal(env)


def next_command(env, command: str = "swing") -> torch.Tensor:
    """cmd_next: the next target's position (court frame), racket velocity and normal (zero without one)."""
    n = env.command(command).nxt
    rows = torch.cat([n.pos - court_origin(env), n.vel, n.normal], dim=-1)
    return torch.where(n.active.unsqueeze(-1), rows, 0.0)


def target_flags(env, command: str = "swing") -> torch.Tensor:
    """Targets remaining (the current one included), T (commanded to intercept) and T next."""
    c = env.command(command)
    return torch.stack([c.remaining, c.cur.active.float(), c.nxt.active.float()], dim=-1)


def true_command(env, command: str = "swing") -> torch.Tensor:
    """The noiseless version of the actor's cmd and t (enhanced sensor data): the true target relative to the sweet
    spot, its velocity and normal (base frame), the true time until the swing."""
    c = env.command(command)
    rows = _command_rows(env, c.cur.pos, c.cur.vel, c.cur.normal, c.cur.active, ("pos", "vel", "normal"))
    rows = torch.where(c.cur.active.unsqueeze(-1), rows, 0.0)
    return torch.cat([rows, c.time_to_swing().unsqueeze(-1)], dim=-1)


def perception_error(env, command: str = "swing", shuttle: str = "shuttle") -> torch.Tensor:
    """epsilon: estimated minus true interception (0 without an estimate), and whether the shuttle is in the FOV."""
    c, s = env.command(command), env.command(shuttle)
    est = s.perception.estimate
    ok = (est.valid & c.cur.active).unsqueeze(-1)
    eps = torch.where(ok, est.point - c.cur.pos, 0.0)
    in_fov = s.last.in_fov
    return torch.cat([eps, in_fov.float().unsqueeze(-1)], dim=-1)
