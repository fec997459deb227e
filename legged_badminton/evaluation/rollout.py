"""Rollouts of the suite: rounds of one-swing trials in lockstep, and whole episodes for the value function.

A round resets every env (``env.reset_idx``), fixes each env's trial through the commands' evaluation API
(``SwingCommand.set_scenario``: the nominal shuttle shifted onto the trial's point, the nominal racket command; a
trial set by landing location is first turned into its interception point, ``protocol.interception_xy`` on the
env's own copy of the nominal flight), and
steps the deterministic policy for one trial (reset -> T + tail). Per step it records on the device what the figures
need; per trial it keeps the swing's errors at T (``swing_results()``) and aggregates over the trial's windows:

    approach window  from the shuttle's launch to T (inclusive): mechanical power and racket travel (Fig. 4C)
    swing window     from the launch to T + tail: peaks of base angular velocity, arm current, joint speed and torque
                     against their limits (Fig. 3C, 7D-F; in motor space, where the limits apply: the belt-driven
                     elbow's column is its motor's); the arm-current samples of Fig. 7D

A robot that falls (the env terminates it and starts a new episode) is out of its trial from that step: its data
after the fall are NaN and a fall at or before T fails the trial. Envs that share a seed draw the same reset
perturbations and perception noise in the same round, so policies are compared on the same random numbers.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from legged_badminton.envs.base import mdp
from legged_badminton.errors import ConfigError
from legged_badminton.evaluation.metrics import mechanical_power
from legged_badminton.evaluation.protocol import (GRID_OF, SuiteProtocol, flight_crossing_xy, interception_xy,
                                                  landing_offset_xy, nominal_pool_cfg)
from legged_badminton.perception import TrajectoryPool

ARM_GROUP = "arm"  # the actuator group of the arm (Fig. 7D-E); the other groups are the legs (Fig. 7F)


@dataclass
class TrialSet:
    """K trials: a court point (court frame x, y), swing height above the nominal base, rule parameters; ``grid_of``
    says what the point is: the interception point itself, or the landing location of the shifted nominal flight
    (the trial is intercepted at ``protocol.interception_xy`` of it)."""

    point: np.ndarray  # (K, 2)
    height: np.ndarray  # (K,)
    params: np.ndarray  # (K, 4): speed, aim x, aim y, elevation [rad]
    grid_of: str = "interception"  # a key of protocol.GRID_OF

    def __post_init__(self):
        if self.grid_of not in GRID_OF:
            raise ConfigError(f"TrialSet.grid_of: expected {' or '.join(repr(k) for k in GRID_OF)}, "
                              f"got {self.grid_of!r}")

    def __len__(self) -> int:
        return int(self.point.shape[0])


@dataclass
class RunData:
    """One policy on one trial set: per-trial columns, per-trial time series, per-step means, and what they mean.

    ``trials["cell"]``: the trial set's point (the grid cell: a landing location or an interception point, as
    ``meta["grid_of"]`` says); ``trials["point"]``: the interception point the shuttle was placed on (court frame
    x, y; the same as the cell for ``grid_of="interception"``)."""

    trials: dict[str, np.ndarray]
    series: dict[str, np.ndarray]  # (K, steps)
    per_step: dict[str, np.ndarray]  # (steps, joints)
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(next(iter(self.trials.values())).shape[0])


def add_nominal_trajectory(env) -> int:
    """Append the nominal flight to the env's trajectory pool (once, right after the env is built) and return its
    pool index."""
    shuttle = env.command("shuttle")
    pool = TrajectoryPool.generate(nominal_pool_cfg(shuttle.pool.config), device=env.device)
    return int(shuttle.add_trajectories(pool)[0])


def nominal_crossing_xy(env, idx: int, height_abs: torch.Tensor) -> torch.Tensor:
    """(K, 2) court-frame point where the (unshifted) nominal flight descends through each absolute height."""
    return flight_crossing_xy(env.command("shuttle").pool, idx, height_abs)


def trial_offsets(env, trials: TrialSet, idx: int) -> list[dict]:
    """Per distinct swing height of ``trials``: the interception point minus the trial's point (landing_offset_xy
    on the env's nominal flight for a landing grid; zero otherwise), for the record."""
    out = []
    base = env.command("swing").base_height
    for h in np.unique(np.round(trials.height, 6)):
        off = [0.0, 0.0]
        if trials.grid_of == "landing":
            ha = torch.tensor([base + float(h)], device=env.device)
            off = [float(v) for v in landing_offset_xy(env.command("shuttle").pool, idx, ha)[0]]
        out.append({"height_above_base_m": float(h), "interception_minus_point_xy_m": off})
    return out


class _RoundBuffers:
    """Per-step records of one round on the env's device (env x step [x joint])."""

    SCALARS = ("dist", "power", "current", "base_w", "ee_step")

    def __init__(self, n: int, steps: int, joints: int, device):
        self.f = {k: torch.zeros(n, steps, device=device) for k in self.SCALARS}
        self.qv = torch.zeros(n, steps, joints, device=device)
        self.tq = torch.zeros(n, steps, joints, device=device)
        self.alive = torch.zeros(n, steps, dtype=torch.bool, device=device)

    def record(self, k: int, env, alive: torch.Tensor, target: torch.Tensor, prev_ee: torch.Tensor) -> None:
        f = self.f
        f["dist"][:, k] = torch.linalg.vector_norm(env.ee_pos_w - target, dim=-1)
        f["power"][:, k] = mechanical_power(env.torques, env.joint_vel)
        f["current"][:, k] = env.arm_current.abs()
        f["base_w"][:, k] = torch.linalg.vector_norm(env.base_ang_vel_w, dim=-1)
        f["ee_step"][:, k] = torch.linalg.vector_norm(env.ee_pos_w - prev_ee, dim=-1)
        # against the limits in motor space (the limits are the motors'; they differ from joint space on the belt)
        self.qv[:, k] = mdp.motor_vel(env).abs() / env.actuator.velocity_limit
        self.tq[:, k] = mdp.motor_torques(env).abs() / env.actuator.effort_limit
        self.alive[:, k] = alive


def _masked_max(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    m = mask if x.dim() == mask.dim() else mask.unsqueeze(-1)
    out = torch.where(m, x, torch.full_like(x, -torch.inf)).amax(dim=1)
    return torch.where(torch.isinf(out), torch.full_like(out, torch.nan), out)


def _start_round(env, trials: TrialSet, sel: np.ndarray, t_step: int, nominal_idx: int) -> dict:
    """Reset every env and fix its trial (rows ``sel`` of ``trials``); returns the trials' fixed quantities."""
    n, dev = env.num_envs, env.device
    swing, shuttle = env.command("swing"), env.command("shuttle")
    point, height, params = (torch.as_tensor(a[sel], dtype=torch.float32, device=dev)
                             for a in (trials.point, trials.height, trials.params))
    env.reset_idx(torch.arange(n, device=dev))
    height_abs = swing.base_height + height
    point = interception_xy(shuttle.pool, nominal_idx, point, height_abs, trials.grid_of)
    shift = point - nominal_crossing_xy(env, nominal_idx, height_abs)
    swing.set_scenario(torch.ones(n, dtype=torch.bool, device=dev), torch.full((n,), t_step, device=dev), height,
                       params, torch.full((n,), nominal_idx, device=dev), shift)
    env._compute_observations()  # the reset above happened outside env.step: observe the fixed trial
    origin = env.env_origins
    cpos, cquat, _ = shuttle.camera_pose()
    cpos = cpos.clone()
    cpos[:, :2] -= origin[:, :2]  # court frame: horizontally from the env origin, heights absolute (as the swings')
    q = cquat.mean(0)
    return {"target": swing.cur.pos.clone(), "point": point.clone(), "t_launch": shuttle.cur.t_launch.clone(),
            "start_xy": (env.base_pos[:, :2] - origin[:, :2]).clone(),
            "camera": {"pos": cpos.mean(0).tolist(), "quat": (q / q.norm()).tolist()}}


def _step_round(env, actor, start: dict, steps: int, t_step: int, progress) -> tuple[_RoundBuffers, dict | None]:
    """One trial's steps of the deterministic policy; the per-step records and the swing results at T."""
    buf = _RoundBuffers(env.num_envs, steps, env.num_actions, env.device)
    alive = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)
    prev_ee = env.ee_pos_w.clone()
    obs = env.get_observations()
    at_t = None
    for k in range(steps):
        obs, _, done, _ = env.step(actor(obs))
        alive = alive & ~done  # a fall resets the env: its data from this step on belong to another episode
        buf.record(k, env, alive, start["target"], prev_ee)
        prev_ee = env.ee_pos_w.clone()
        if k + 1 == t_step:
            at_t = env.command("swing").swing_results()
        if progress is not None:
            progress.update(1)
    return buf, at_t


def _aggregate(env, buf: _RoundBuffers, start: dict, t_step: int) -> tuple[dict, dict]:
    """Per-trial aggregates over the windows (module docstring) and the series kept per trial."""
    dt, steps = env.dt, buf.alive.shape[1]
    step_no = torch.arange(1, steps + 1, device=env.device)  # the commands' clock after each recorded step
    launched = (step_no.float() * dt)[None, :] >= start["t_launch"][:, None] - 1e-6
    approach = launched & (step_no <= t_step)[None, :] & buf.alive
    swing_win = launched & buf.alive
    f = buf.f
    n_app = approach.sum(1)
    origin_xy = env.env_origins[:, :2]
    agg = {
        "power_mean": torch.where(n_app > 0, (f["power"] * approach).sum(1) / n_app.clamp_min(1), torch.nan),
        "energy": (f["power"] * approach).sum(1) * dt,
        "racket_travel": (f["ee_step"] * approach).sum(1),
        "base_ang_vel_max": _masked_max(f["base_w"], swing_win),
        "arm_current_max": _masked_max(f["current"], swing_win),
        "joint_vel_max": _masked_max(buf.qv, swing_win),
        "joint_torque_max": _masked_max(buf.tq, swing_win),
        "fell": ~buf.alive[:, t_step - 1],
        "fell_in_trial": ~buf.alive[:, -1],
        "t_launch": start["t_launch"],
        "start_xy": start["start_xy"],
        "start_distance": torch.linalg.vector_norm(start["target"][:, :2] - origin_xy - start["start_xy"], dim=-1),
    }
    nan = torch.full_like(f["dist"], torch.nan)
    series = {"dist": torch.where(buf.alive, f["dist"], nan), "current": torch.where(swing_win, f["current"], nan),
              "power": torch.where(approach, f["power"], nan)}
    return agg, series


@torch.inference_mode()
def run_trials(env, actor, trials: TrialSet, protocol: SuiteProtocol, nominal_idx: int, progress=None) -> RunData:
    """Run ``trials`` in rounds of ``env.num_envs`` (the last round is padded, its padding dropped);
    ``nominal_idx``: the nominal flight's pool index (:func:`add_nominal_trajectory`)."""
    t0 = time.time()
    n, dev = env.num_envs, env.device
    t_step, steps = protocol.trial_steps(env.dt)
    k_total = len(trials)
    rounds = -(-k_total // n)
    cols: dict[str, list] = {}
    series: dict[str, list] = {}
    sums = {"joint_vel": torch.zeros(steps, env.num_actions, device=dev),
            "joint_torque": torch.zeros(steps, env.num_actions, device=dev)}
    count = torch.zeros(steps, device=dev)
    camera = None
    for r in range(rounds):
        sel = np.arange(r * n, r * n + n) % k_total  # padding repeats the first trials
        used = min(n, k_total - r * n)
        start = _start_round(env, trials, sel, t_step, nominal_idx)
        camera = camera or start["camera"]
        buf, at_t = _step_round(env, actor, start, steps, t_step, progress)
        agg, ser = _aggregate(env, buf, start, t_step)
        for name, v in {**agg, "point": start["point"], **_swing_columns(at_t, n, dev)}.items():
            cols.setdefault(name, []).append(v[:used].cpu().numpy())
        for name, v in ser.items():
            series.setdefault(name, []).append(v[:used].cpu().numpy())
        a = buf.alive[:used].float()
        sums["joint_vel"] += (buf.qv[:used] * a[..., None]).sum(0)
        sums["joint_torque"] += (buf.tq[:used] * a[..., None]).sum(0)
        count += a.sum(0)
    trial_cols = {k: np.concatenate(v) for k, v in cols.items()}
    trial_cols.update(cell=trials.point, height=trials.height, params=trials.params)
    groups = env.actuator_groups
    arm = [i for i, j in enumerate(env.joint_names)
           if ARM_GROUP in groups and any(re.fullmatch(p, j) for p in groups[ARM_GROUP].joint_names)]
    meta = {
        "dt": env.dt, "swing_step": t_step, "steps": steps,
        "rel_time": (np.arange(1, steps + 1) - t_step) * env.dt,
        "joint_names": list(env.joint_names), "arm_joints": arm,
        "leg_joints": [i for i in range(env.num_actions) if i not in arm], "camera_start": camera,
        "env_steps": rounds * steps * n, "env_step_calls": rounds * steps, "rounds": rounds,
        "wall_s": time.time() - t0, "num_envs": n,
        "grid_of": trials.grid_of, "offsets": trial_offsets(env, trials, nominal_idx),
    }
    c = count.clamp_min(1)[:, None]
    return RunData(trials=trial_cols, series={k: np.concatenate(v) for k, v in series.items()},
                   per_step={k: (v / c).cpu().numpy() for k, v in sums.items()}, meta=meta)


def _swing_columns(rows: dict | None, n: int, dev) -> dict[str, torch.Tensor]:
    """The swing results at T as per-env columns (NaN where an env did not swing at T, e.g. after a fall)."""
    keys = {"position_error": (), "velocity_error": (), "normal_angle": (), "perception_error": (),
            "target_pos": (3,), "target_vel": (3,), "target_normal": (3,), "shuttle_vel": (3,), "ee_pos": (3,),
            "ee_vel": (3,), "ee_normal": (3,)}
    out = {k: torch.full((n, *s), torch.nan, device=dev) for k, s in keys.items()}
    swung = torch.zeros(n, dtype=torch.bool, device=dev)
    if rows is not None and rows["env"].numel():
        e = rows["env"]
        for k in keys:
            out[k][e] = rows[k].float()
        swung[e] = True
    out["swung"] = swung
    return out


@torch.inference_mode()
def run_value(env, actor, critic, steps: int, progress=None) -> dict[str, np.ndarray]:
    """The critic's value of every state and the rewards and dones of a ``steps``-long rollout of the task's own
    episodes from their start (the env is freshly built: every env starts an episode at step 0)."""
    start = time.time()
    obs = env.get_observations()
    values, rewards, dones = [], [], []
    standing = env.command("swing").standing.clone() if "swing" in env.command_manager else None
    for _ in range(steps):
        values.append(critic(obs).reshape(-1))
        obs, rew, done, _ = env.step(actor(obs))
        rewards.append(rew.clone())
        dones.append(done.clone())
        if progress is not None:
            progress.update(1)
    out = {k: torch.stack(v).cpu().numpy() for k, v in (("values", values), ("rewards", rewards), ("dones", dones))}
    out["standing"] = (standing.cpu().numpy() if standing is not None
                       else np.zeros(env.num_envs, dtype=bool))
    out["meta"] = {"dt": env.dt, "env_steps": steps * env.num_envs, "env_step_calls": steps,
                   "wall_s": time.time() - start, "num_envs": env.num_envs}
    return out
