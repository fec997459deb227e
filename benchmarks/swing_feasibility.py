"""Can the simulated ANYmal-D + DynaArm swing its racket fast? Open-loop arm joint-target profiles on anymal_badminton.

    python benchmarks/swing_feasibility.py [--num_envs 16] [--profiles bang|single|none] [--search cma|random|none]
                                           [--generations 30] [--modes vlim,limits,limits_forward,task]
                                           [--arm_velocity_limit W] [--motor_constant K] [--json OUT.json] [--traces]

The task's env (CPU by default) with the training randomization off (``play_env_cfg``: no observation noise, no
domain randomization, no pushes), no reset noise, the robot at the court centre facing the net. The legs hold their
default pose (action 0); the arm follows one open-loop profile of joint targets per env, through the env's own
action path (``target = default + action_scale * action``, the project's actuator model: PD with the DC-motor
torque-speed law, 40 N m effort / 80 N m saturation / 17 rad/s for the DynaArm, the 1:1 belt to the elbow, the
battery-current model). A profile is

    wind-up  ``windup`` steps: the targets ramp (smoothstep) from the default pose to the start pose
    hold     ``hold`` steps at the start pose (the arm settles)
    strike   ``strike`` steps: joint j's target moves from start_j to target_j after delay_j steps, in one step or
             linearly over ramp_j + 1 steps (a moving target keeps the PD's lead on a fast joint)

Targets beyond a joint's limit are allowed (the env clamps actions at +-100, i.e. +-50 rad of target): a target
``OVERSHOOT`` rad past the hard limit keeps the PD torque saturated over the whole range ("bang-bang"); a target at
the soft limit ("in range") is what a policy aiming at a pose commands.

Per profile and control step: the sweet-spot speed (world frame, the swing command's ``env.ee_vel_w``; and relative
to the base), its component along the nominal command direction (``FORWARD``), the arm joint and motor speeds
against the velocity limit, the joint and motor torques, which bound each motor sits on (effort limit, torque-speed
law, or neither: PD-limited), the battery current (``env.arm_current``, the mean over the control step's substeps,
what the N-P3O constraint reads) against 8 A, the base angular speed. The torque-speed law stops a motor *driving*
past its velocity limit, but the arm's dynamics can still carry a joint past it (a joint whipped by the others), so
the joint-speed limit is checked as the current is. Reported per profile: the peak sweet-spot speed in the strike
window and the peaks reached while, since the strike began, every arm joint and motor stayed within its velocity
limit (``vlim``), |I| stayed <= 8 A (``8A``), or both (``limits``); the forward component within both limits, also
with the sweet spot in the task's swing-height band (``task``); the peak current, the wind-up's peak current, the
time above 8 A and its longest stretch.

``--search cma`` (pycma) or ``random`` then optimizes a parametrized swing (start pose, target pose, per-joint
delays and ramps: 24 numbers in a box) for each objective of ``--modes`` (``MODES``; the current-limited ones less
a penalty on a wind-up above 8 A). ``--arm_velocity_limit`` / ``--motor_constant`` are what-ifs on the arm's
figures (e.g. the current Duatic description's 4 rad/s; the UNVERIFIED K_m).
"""

# no ``from __future__ import annotations``: the tests load this file outside sys.modules (conftest.load_benchmark),
# where dataclasses cannot resolve string annotations
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from legged_badminton.utils.cli import Parser, add_flag, finite_float, int_in  # noqa: E402
from legged_badminton.utils.math import quat_rotate  # noqa: E402

ARM_JOINTS = ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")
OVERSHOOT = 3.0  # rad past the hard limit: kp e >= effort + kd * 17 rad/s on every arm joint (e >= 1.9 / 1.6 / 2.8)
MAX_DELAY = 15  # control steps, the search's per-joint delay range
MAX_RAMP = 30  # control steps, the search's per-joint ramp range
WINDUP, HOLD, STRIKE = 80, 20, 50  # control steps (0.01 s)
CURRENT_LIMIT = 8.0  # A, the fuse (tasks/anymal_badminton.py)
BIND_TOL = 0.5  # N m: a motor torque within this of a bound sits on it
REGULATE_CURRENT = 7.0  # A, the feedback swings' current setpoint (below the 8 A limit: it acts a step late)
U0 = 0.6  # the feedback swings' first torque scale
VEL_GUARD = 0.97  # a feedback swing stops driving a motor past this share of its velocity limit
FACE_MAX_DEG = 45.0  # the racket face within this of face-on to the sweet spot's motion counts as a hit (task_face)
# the nominal commanded direction: toward the opponent's court (+x: the robot starts facing the net, yaw 0) at the
# middle of the task's elevation range (10-40 deg)
FORWARD = np.array([math.cos(math.radians(25.0)), 0.0, math.sin(math.radians(25.0))])
# search objectives: the metric, and whether the wind-up's current is penalized (the current-limited ones)
MODES = {"free": ("peak_speed", False), "vlim": ("speed_vlim", False), "8A": ("speed_8A", True),
         "limits": ("speed_limits", True), "limits_forward": ("forward_limits", True), "task": ("forward_task", True),
         "task_face": ("forward_face", True),
         "free_forward": ("peak_forward", False), "vlim_forward": ("forward_vlim", False)}


# ------------------------------------------------------------------------------------------------ the env
def make_env(num_envs: int = 16, device: str = "cpu", seed: int = 0, pool: int = 16, task: str = "anymal_badminton",
             velocity_limit: float | None = None, motor_constant: float | None = None):
    """The task's env with the training randomization off, no reset noise, the robot at the court centre.
    ``velocity_limit`` [rad/s] / ``motor_constant`` [N m / sqrt(W)]: override the arm's (a what-if; None: the
    project's figures)."""
    spec, cfg = env_cfg(num_envs, seed, pool, task, velocity_limit, motor_constant)
    return spec.env_class(cfg, device=device)


def env_cfg(num_envs: int = 16, seed: int = 0, pool: int = 16, task: str = "anymal_badminton",
            velocity_limit: float | None = None, motor_constant: float | None = None):
    """(task spec, validated config) of :func:`make_env`'s env, for scripts that change more of it before building
    (benchmarks/swing_costs.py)."""
    from legged_badminton.envs import get_task
    from legged_badminton.robots.anymal_d_dynaarm import ARM_GROUP
    from legged_badminton.envs.badminton.config import with_trajectory_pool
    from legged_badminton.envs.base.config import InitStateCfg
    from legged_badminton.envs.play_config import play_env_cfg

    spec = get_task(task)
    cfg = play_env_cfg(spec.env_cfg())
    cfg.num_envs = num_envs
    cfg.seed = seed
    cfg.robot.reset_joint_pos_noise = 0.0
    cfg.init_state = InitStateCfg(pos_xy=0.0, yaw=0.0)
    group = cfg.robot.actuators[ARM_GROUP]
    if velocity_limit is not None:
        group = dataclasses.replace(group, velocity_limit=velocity_limit)
    if motor_constant is not None:
        group = dataclasses.replace(group, current=dataclasses.replace(group.current, motor_constant=motor_constant))
    cfg.robot.actuators[ARM_GROUP] = group
    with_trajectory_pool(cfg, pool)
    cfg.validate()
    return spec, cfg


@dataclasses.dataclass
class ArmInfo:
    """The arm's indices and limits, read from the env (robot's actuated-joint order)."""

    index: list[int]
    default: np.ndarray
    scale: np.ndarray
    lower: np.ndarray  # hard limits (the description's ranges)
    upper: np.ndarray
    soft_lower: np.ndarray
    soft_upper: np.ndarray
    effort: np.ndarray
    saturation: np.ndarray
    velocity: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    swing_band: tuple[float, float]  # world height of the task's swing targets [m]
    belt: tuple[int, int, float] | None  # (driven, driver, ratio) among ARM_JOINTS: the driven motor is on q_n + r q_d

    @classmethod
    def of(cls, env) -> "ArmInfo":
        idx = [env.joint_names.index(j) for j in ARM_JOINTS]
        qd_index = np.asarray(env._qd_index)[idx]
        r = env.actuators_resolved
        sw = env.command("swing")
        h = sw.cfg.rules.height_above_base
        belt = None
        for a, i in enumerate(idx):
            if r.belt_driver[i] >= 0:
                belt = (a, idx.index(int(r.belt_driver[i])), float(r.belt_ratio[i]))
        return cls(swing_band=(sw.base_height + h[0], sw.base_height + h[1]), belt=belt,
                   index=idx, default=env.default_joint_pos_np[idx].copy(), scale=env.action_scale_np[idx].copy(),
                   lower=env.model.joint_limit_lower.numpy()[qd_index].astype(float),
                   upper=env.model.joint_limit_upper.numpy()[qd_index].astype(float),
                   soft_lower=env.soft_limits_np[idx, 0].copy(), soft_upper=env.soft_limits_np[idx, 1].copy(),
                   effort=r.tau_lim[idx].copy(), saturation=r.tau_sat[idx].copy(), velocity=r.omega_lim[idx].copy(),
                   kp=r.kp[idx].copy(), kd=r.kd[idx].copy())


@dataclasses.dataclass
class Profile:
    """Absolute arm joint targets (rad, ARM_JOINTS order): the wind-up pose, the strike targets, per-joint delays
    (control steps into the strike) and ramps (0: a step; r: the target moves linearly over r + 1 steps)."""

    name: str
    start: np.ndarray
    target: np.ndarray
    delay: np.ndarray
    family: str = ""
    ramp: np.ndarray | None = None
    # a feedback swing instead of open-loop targets: each motor's torque as a share of its effort limit (sign: the
    # direction; 0: that joint holds its start pose), scaled by the run's current regulator (``run_batch``)
    torque: np.ndarray | None = None

    def __post_init__(self):
        self.start, self.target = np.asarray(self.start, dtype=float), np.asarray(self.target, dtype=float)
        self.delay = np.asarray(self.delay, dtype=int)
        self.ramp = np.zeros(len(ARM_JOINTS), dtype=int) if self.ramp is None else np.asarray(self.ramp, dtype=int)
        if self.torque is not None:
            self.torque = np.clip(np.asarray(self.torque, dtype=float), -1.0, 1.0)


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


def arm_targets(profiles: list[Profile], arm: ArmInfo, t: int, windup: int, hold: int) -> np.ndarray:
    """(len(profiles), 6) absolute arm targets at control step ``t`` of the run."""
    out = np.empty((len(profiles), len(ARM_JOINTS)))
    for i, p in enumerate(profiles):
        if t < windup:
            out[i] = arm.default + _smoothstep((t + 1) / windup) * (p.start - arm.default)
        elif t < windup + hold:
            out[i] = p.start
        else:
            k = t - windup - hold
            frac = np.clip((k - p.delay + 1) / (p.ramp + 1), 0.0, 1.0)
            out[i] = p.start + frac * (p.target - p.start)
    return out


def regulated_targets(p: Profile, arm: ArmInfo, k: int, q: np.ndarray, qd: np.ndarray, u: float) -> np.ndarray:
    """Joint targets that make the PD (``tau = kp (q* - q) - kd qd``, motor space) produce the motor torques of a
    feedback swing at strike step ``k`` from the state now (``q``, ``qd``: what a policy observes): past its delay
    each driving joint gets ``torque_j * u * effort_j``, except toward a speed past ``VEL_GUARD`` of its limit; the
    others hold the start pose (a PD hold computed here, clipped to the effort limit)."""
    om, q_m, start_m = qd.copy(), q.copy(), p.start.copy()
    if arm.belt is not None:
        n, d, r = arm.belt
        om[n] += r * qd[d]
        q_m[n] += r * q[d]
        start_m[n] += r * p.start[d]
    drive = (p.torque != 0.0) & (k >= p.delay)
    tau = p.torque * u * arm.effort
    tau = np.where(drive & (np.sign(tau) == np.sign(om)) & (np.abs(om) > VEL_GUARD * arm.velocity), 0.0, tau)
    hold = np.clip(arm.kp * (start_m - q_m) - arm.kd * om, -arm.effort, arm.effort)
    tau = np.where(drive, tau, hold)
    e_m = (tau + arm.kd * om) / arm.kp  # the motor-space position error that gives tau
    tgt = q + e_m
    if arm.belt is not None:  # the driven motor's error is e_n + r e_d
        n, d, r = arm.belt
        tgt[n] = q[n] + e_m[n] - r * e_m[d]
    return tgt


def _record(env, arm: ArmInfo) -> dict[str, np.ndarray]:
    """This step's quantities of every env (host arrays)."""
    from legged_badminton.envs.badminton.swing_command import racket_normal

    a = arm.index
    act = env.actuator
    base_com = env.base_pos + quat_rotate(env.base_quat, env._body_com[:, env.base_body])
    v_base_at_ee = env.base_lin_vel_w + torch.cross(env.base_ang_vel_w, env.ee_pos_w - base_com, dim=-1)
    return {
        "speed": torch.linalg.vector_norm(env.ee_vel_w, dim=-1),
        "speed_rel_base": torch.linalg.vector_norm(env.ee_vel_w - v_base_at_ee, dim=-1),
        "forward": env.ee_vel_w @ torch.as_tensor(FORWARD, dtype=torch.float32, device=env.device),
        "ee_z": env.ee_pos_w[:, 2],
        # |cos| of the racket-face normal against the sweet-spot velocity: 1 face-on, 0 edge-on
        "face_cos": ((racket_normal(env) * env.ee_vel_w).sum(-1).abs()
                     / torch.linalg.vector_norm(env.ee_vel_w, dim=-1).clamp_min(1e-6)),
        "ee_vel": env.ee_vel_w,
        "ee_pos": env.ee_pos_w - env.base_pos,
        "current": act.current,
        "q": env.joint_pos[:, a],
        "qd": env.joint_vel[:, a],
        "omega_motor": act.omega_motor[:, a],
        "tau_joint": act.tau_joint[:, a],
        "tau_motor": act.tau_motor[:, a],
        "target": act.target[:, a],
        "base_ang_vel": torch.linalg.vector_norm(env.base_ang_vel_w, dim=-1),
    }


def run_batch(env, arm: ArmInfo, profiles: list[Profile], windup: int = WINDUP, hold: int = HOLD,
              strike: int = STRIKE, regulate: float = REGULATE_CURRENT) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Run up to ``env.num_envs`` profiles side by side from a reset; the spare envs hold the default pose.
    A feedback swing (``Profile.torque``) scales its torques by ``u`` in [0, 1], set every step from the last step's
    battery current toward ``regulate`` A (the constraint's quantity, seen one step late as a policy would).
    Returns the per-step records (T, N, ...) and the first step each env was reset at (T: never)."""
    n = env.num_envs
    if len(profiles) > n:
        raise ValueError(f"{len(profiles)} profiles for {n} envs")
    hold_default = Profile("spare", arm.default, arm.default, np.zeros(6, dtype=int))
    batch = list(profiles) + [hold_default] * (n - len(profiles))
    env.reset()
    total = windup + hold + strike
    actions = torch.zeros(n, env.num_actions, device=env.device)
    steps: dict[str, list] = {}
    first_done = np.full(n, total)
    u = np.full(n, U0)
    with torch.no_grad():
        for t in range(total):
            tgt = arm_targets(batch, arm, t, windup, hold)
            k = t - windup - hold
            if k >= 0 and any(p.torque is not None for p in batch):
                q = env.joint_pos[:, arm.index].cpu().numpy().astype(float)
                qd = env.joint_vel[:, arm.index].cpu().numpy().astype(float)
                cur = np.abs(env.arm_current.cpu().numpy().astype(float))
                if k > 0:  # the regulator: down at once in proportion, up gently
                    ratio = regulate / np.maximum(cur, 1e-3)
                    u = np.clip(np.where(ratio < 1.0, u * ratio, u * np.minimum(ratio, 2.0) ** 0.5), 0.0, 1.0)
                for i, p in enumerate(batch):
                    if p.torque is not None:
                        tgt[i] = regulated_targets(p, arm, k, q[i], qd[i], u[i])
            actions[:, arm.index] = torch.as_tensor((tgt - arm.default) / arm.scale, dtype=torch.float32,
                                                    device=env.device)
            _, _, done, _ = env.step(actions)
            for k, v in _record(env, arm).items():
                steps.setdefault(k, []).append(v.detach().cpu().numpy().copy())
            d = done.cpu().numpy()
            first_done = np.where(d & (first_done == total), t, first_done)
    rec = {k: np.stack(v) for k, v in steps.items()}
    return rec, first_done


def _bound(omega, tau_sat, tau_lim, omega_lim):
    hi = np.clip(tau_sat * (1.0 - omega / omega_lim), 0.0, tau_lim)
    lo = np.clip(tau_sat * (-1.0 - omega / omega_lim), -tau_lim, 0.0)
    return lo, hi


def binding(tau_motor: np.ndarray, omega: np.ndarray, arm: ArmInfo) -> np.ndarray:
    """(T, 6) per step and motor: 2 on the torque-speed law (a bound below the effort limit), 1 on the effort limit,
    0 inside the bounds (PD-limited)."""
    lo, hi = _bound(omega, arm.saturation, arm.effort, arm.velocity)
    on_hi, on_lo = tau_motor >= hi - BIND_TOL, tau_motor <= lo + BIND_TOL
    law = (on_hi & (hi < arm.effort - BIND_TOL)) | (on_lo & (lo > -arm.effort + BIND_TOL))
    eff = (on_hi | on_lo) & ~law
    return np.where(law, 2, np.where(eff, 1, 0))


def _cum_ok(x: np.ndarray, limit) -> np.ndarray:
    """Per step: ``x`` stayed <= ``limit`` at every step so far."""
    return np.maximum.accumulate(x) <= limit


def _peak(x: np.ndarray, ok: np.ndarray) -> tuple[float, int | None]:
    if not ok.any():
        return 0.0, None
    k = int(np.argmax(np.where(ok, x, -np.inf)))
    return float(x[k]), k


def metrics(rec: dict[str, np.ndarray], i: int, first_done: int, arm: ArmInfo, dt: float, windup: int = WINDUP,
            hold: int = HOLD, limit: float = CURRENT_LIMIT) -> dict:
    """One env's metrics over the strike window. The limited peaks count the steps up to which every strike step
    so far kept |I| <= ``limit`` (``_8A``), every arm joint and motor speed <= its velocity limit (``_vlim``), or
    both (``_limits``); ``forward_task`` also needs the sweet spot in the task's swing-height band at that step,
    ``forward_face`` that and the racket face within ``FACE_MAX_DEG`` of face-on to the motion.
    A limited peak is 0 where no step qualifies."""
    s0 = windup + hold
    end = min(rec["speed"].shape[0], first_done)  # the steps before an automatic reset
    if end <= s0:
        return {"terminated": True, "valid": False}
    w = slice(s0, end)
    speed, fwd = rec["speed"][w, i], rec["forward"][w, i]
    cur = np.abs(rec["current"][:end, i])
    qd, om = rec["qd"][w, i], rec["omega_motor"][w, i]
    tj, tm = rec["tau_joint"][w, i], rec["tau_motor"][w, i]
    ok_i = _cum_ok(cur[s0:], limit)
    ok_v = _cum_ok((np.maximum(np.abs(qd), np.abs(om)) / arm.velocity).max(1), 1.0)
    ok = ok_i & ok_v
    z = rec["ee_z"][w, i]
    band = (z >= arm.swing_band[0]) & (z <= arm.swing_band[1])
    k = int(np.argmax(speed))
    out = {"valid": True, "terminated": bool(first_done < rec["speed"].shape[0]),
           "peak_speed": float(speed[k]), "t_peak": (k + 1) * dt,
           "peak_speed_rel_base": float(rec["speed_rel_base"][w, i].max()), "peak_forward": float(fwd.max())}
    for tag, mask in (("8A", ok_i), ("vlim", ok_v), ("limits", ok)):
        out[f"speed_{tag}"], kk = _peak(speed, mask)
        out[f"forward_{tag}"], _ = _peak(fwd, mask)
        out[f"t_peak_{tag}"] = None if kk is None else (kk + 1) * dt
    out["forward_task"], k_task = _peak(fwd, ok & band)
    face = rec["face_cos"][w, i] >= math.cos(math.radians(FACE_MAX_DEG))
    out["forward_face"], k_face = _peak(fwd, ok & band & face)
    _, k_lim = _peak(speed, ok)
    over = np.abs(rec["current"][w, i]) > limit
    runs, longest = 0, 0
    for o in over:
        runs = runs + 1 if o else 0
        longest = max(longest, runs)
    over_v = ~_cum_ok((np.maximum(np.abs(qd), np.abs(om)) / arm.velocity).max(1), 1.0)
    bind = binding(tm[: k + 1], om[: k + 1], arm)
    q_peak = rec["q"][s0 + k, i]
    at_limit = (q_peak <= arm.lower + 0.03) | (q_peak >= arm.upper - 0.03)
    after = slice(s0 + k + 1, min(end, s0 + k + 11))

    def state_at(kk):
        if kk is None:
            return None
        t = s0 + kk
        b = binding(tm[: kk + 1], om[: kk + 1], arm)
        return {"t": (kk + 1) * dt, "speed": float(speed[kk]), "forward": float(fwd[kk]),
                "current": float(rec["current"][t, i]),
                "q": rec["q"][t, i].tolist(), "qd": rec["qd"][t, i].tolist(), "ee_vel": rec["ee_vel"][t, i].tolist(),
                "ee_pos": rec["ee_pos"][t, i].tolist(), "ee_z": float(rec["ee_z"][t, i]),
                "face_angle_deg": math.degrees(math.acos(min(1.0, float(rec["face_cos"][t, i])))),
                "share_on_speed_law": (b == 2).mean(0).tolist(), "share_on_effort_limit": (b == 1).mean(0).tolist()}

    out.update({
        "peak_current": float(np.abs(rec["current"][w, i]).max()),
        "current_at_peak": float(rec["current"][s0 + k, i]),
        "windup_peak_current": float(cur[:s0].max()),
        "time_over_limit": float(over.sum() * dt),
        "longest_over_limit": float(longest * dt),
        "first_over_limit": (float((np.argmax(over) + 1) * dt) if over.any() else None),
        "first_over_speed_limit": (float((np.argmax(over_v) + 1) * dt) if over_v.any() else None),
        "post_peak_current": float(np.abs(rec["current"][after, i]).max()) if after.start < after.stop else None,
        "peak_base_ang_vel": float(rec["base_ang_vel"][w, i].max()),
        "joint_speed_max": np.abs(qd).max(0).tolist(),
        "motor_speed_max": np.abs(om).max(0).tolist(),
        "joint_torque_max": np.abs(tj).max(0).tolist(),
        "motor_torque_max": np.abs(tm).max(0).tolist(),
        "q_at_peak": q_peak.tolist(),
        "qd_at_peak": rec["qd"][s0 + k, i].tolist(),
        "ee_vel_at_peak": rec["ee_vel"][s0 + k, i].tolist(),
        "ee_pos_at_peak": rec["ee_pos"][s0 + k, i].tolist(),
        "joints_at_hard_limit_at_peak": [j for j, a in zip(ARM_JOINTS, at_limit) if a],
        # share of the strike steps up to the peak each motor spent on the torque-speed law / effort limit
        "share_on_speed_law": (bind == 2).mean(0).tolist(),
        "share_on_effort_limit": (bind == 1).mean(0).tolist(),
        "at_limits_peak": state_at(k_lim),
        "at_task_peak": state_at(k_task),
        "at_face_peak": state_at(k_face),
    })
    return out


def run_profiles(env, profiles: list[Profile], arm: ArmInfo | None = None, windup: int = WINDUP, hold: int = HOLD,
                 strike: int = STRIKE, traces: bool = False, limit: float = CURRENT_LIMIT,
                 regulate: float = REGULATE_CURRENT) -> list[dict]:
    """Every profile's metrics (``profiles`` in batches of ``env.num_envs``); ``traces``: the per-step records too."""
    arm = arm or ArmInfo.of(env)
    out = []
    for b in range(0, len(profiles), env.num_envs):
        chunk = profiles[b:b + env.num_envs]
        rec, first_done = run_batch(env, arm, chunk, windup, hold, strike, regulate)
        for i, p in enumerate(chunk):
            m = {"name": p.name, "family": p.family, "start": p.start.tolist(), "target": p.target.tolist(),
                 "delay": p.delay.tolist(), "ramp": p.ramp.tolist(),
                 "torque": None if p.torque is None else p.torque.tolist()}
            m.update(metrics(rec, i, int(first_done[i]), arm, env.dt, windup, hold, limit))
            if traces:
                m["trace"] = {k: v[:, i].tolist() for k, v in rec.items()}
            out.append(m)
    return out


# ------------------------------------------------------------------------------------------------ the profiles
def _vec(arm: ArmInfo, **joints) -> np.ndarray:
    v = arm.default.copy()
    for j, x in joints.items():
        v[ARM_JOINTS.index(j)] = x
    return v


def bang(arm: ArmInfo, signs: dict[str, int], windup: bool, overshoot: bool = True, family: str = "") -> Profile:
    """A step of the joints in ``signs`` (+1 / -1) toward one end of their range: from the default pose or wound up
    at the other end (soft limit); to ``OVERSHOOT`` past the hard limit or to the soft limit (``overshoot=False``)."""
    start, target = {}, {}
    for j, s in signs.items():
        k = ARM_JOINTS.index(j)
        if windup:
            start[j] = arm.soft_lower[k] if s > 0 else arm.soft_upper[k]
        if overshoot:
            target[j] = arm.upper[k] + OVERSHOOT if s > 0 else arm.lower[k] - OVERSHOOT
        else:
            target[j] = arm.soft_upper[k] if s > 0 else arm.soft_lower[k]
    name = " ".join(f"{j}{'+' if s > 0 else '-'}" for j, s in signs.items())
    name += f" [{'windup' if windup else 'default'}, {'overshoot' if overshoot else 'in range'}]"
    return Profile(name, _vec(arm, **start), _vec(arm, **target), np.zeros(6, dtype=int), family)


def _sign_combos(joints: tuple[str, ...]):
    for bits in range(2 ** len(joints)):
        yield {j: (1 if bits >> n & 1 else -1) for n, j in enumerate(joints)}


COMBOS = (("SH_FLE", "EL_FLE"), ("SH_FLE", "EL_FLE", "WRIST_1"), ("SH_ROT", "EL_FLE", "WRIST_1"),
          ("SH_ROT", "SH_FLE", "EL_FLE", "WRIST_1"), ARM_JOINTS)


def single_joint_profiles(arm: ArmInfo) -> list[Profile]:
    out = [Profile("hold default", arm.default, arm.default, np.zeros(6, dtype=int), "hold")]
    for j in ARM_JOINTS:
        for s in (1, -1):
            out.append(bang(arm, {j: s}, windup=False, family="single"))
            out.append(bang(arm, {j: s}, windup=True, family="single"))
            out.append(bang(arm, {j: s}, windup=True, overshoot=False, family="single in range"))
    return out


def combo_profiles(arm: ArmInfo) -> list[Profile]:
    out = []
    for joints in COMBOS:
        fam = "+".join(joints) if joints != ARM_JOINTS else "all six"
        for signs in _sign_combos(joints):
            out.append(bang(arm, signs, windup=True, family=fam))
            if len(joints) <= 3:  # the in-range version of the small combos
                out.append(bang(arm, signs, windup=True, overshoot=False, family=fam + " in range"))
    return out


def feedback(arm: ArmInfo, signs: dict[str, int], family: str = "") -> Profile:
    """A feedback swing: the joints in ``signs`` wound up at one end of their range (soft limit), then driven at full
    torque toward the other under the current regulator; the other joints hold the default pose."""
    start, torque = {}, np.zeros(len(ARM_JOINTS))
    for j, s in signs.items():
        k = ARM_JOINTS.index(j)
        start[j] = arm.soft_lower[k] if s > 0 else arm.soft_upper[k]
        torque[k] = float(s)
    name = " ".join(f"{j}{'+' if s > 0 else '-'}" for j, s in signs.items()) + " [feedback, regulated]"
    return Profile(name, _vec(arm, **start), _vec(arm, **start), np.zeros(6, dtype=int), family, torque=torque)


def feedback_profiles(arm: ArmInfo) -> list[Profile]:
    out = [feedback(arm, {j: s}, "feedback single") for j in ARM_JOINTS for s in (1, -1)]
    for joints in COMBOS:
        fam = "feedback " + ("+".join(joints) if joints != ARM_JOINTS else "all six")
        out += [feedback(arm, signs, fam) for signs in _sign_combos(joints)]
    return out


# ------------------------------------------------------------------------------------------------ the search
class SwingBox:
    """A swing as numbers in [0, 1]. Open loop (24): start pose (soft-limit box), target (hard limits +-
    OVERSHOOT), delays, ramps. Feedback (``feedback``, 18): start pose, torque shares (2 x - 1; below 0.1 in
    magnitude: hold), delays."""

    def __init__(self, arm: ArmInfo, feedback: bool = False):
        self.arm, self.feedback = arm, feedback
        self.dim = 18 if feedback else 24
        self.s_lo, self.s_hi = arm.soft_lower, arm.soft_upper
        self.t_lo, self.t_hi = arm.lower - OVERSHOOT, arm.upper + OVERSHOOT

    def fits(self, p: Profile) -> bool:
        return (p.torque is not None) == self.feedback

    def profile(self, x: np.ndarray, name: str, family: str) -> Profile:
        x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
        start = self.s_lo + x[0:6] * (self.s_hi - self.s_lo)
        if self.feedback:
            torque = 2 * x[6:12] - 1
            torque = np.where(np.abs(torque) < 0.1, 0.0, torque)
            delay = np.round(x[12:18] * MAX_DELAY).astype(int)
            return Profile(name, start, start, delay, family, torque=torque)
        target = self.t_lo + x[6:12] * (self.t_hi - self.t_lo)
        delay = np.round(x[12:18] * MAX_DELAY).astype(int)
        ramp = np.round(x[18:24] * MAX_RAMP).astype(int)
        return Profile(name, start, target, delay, family, ramp)

    def encode(self, p: Profile) -> np.ndarray:
        if self.feedback:
            x = np.concatenate([(p.start - self.s_lo) / (self.s_hi - self.s_lo), (p.torque + 1) / 2,
                                p.delay / MAX_DELAY])
            return np.clip(x, 0.0, 1.0)
        x = np.concatenate([(p.start - self.s_lo) / (self.s_hi - self.s_lo),
                            (p.target - self.t_lo) / (self.t_hi - self.t_lo), p.delay / MAX_DELAY, p.ramp / MAX_RAMP])
        return np.clip(x, 0.0, 1.0)


def _score(m: dict, mode: str, limit: float) -> float:
    if not m.get("valid") or m.get("terminated"):
        return 0.0
    key, constrained = MODES[mode]
    if not constrained:
        return m[key]
    return m[key] - 0.05 * max(0.0, m["windup_peak_current"] - limit)


def search(env, arm: ArmInfo, method: str, mode: str, generations: int, seeds: list[Profile],
           rng_seed: int = 0, strike: int = STRIKE, limit: float = CURRENT_LIMIT, feedback: bool = False,
           regulate: float = REGULATE_CURRENT, log=print) -> dict:
    """CMA-ES (pycma) or random search over :class:`SwingBox` (open-loop, or ``feedback`` swings) maximizing the
    ``mode``'s metric (``MODES``: the peak speed, or the forward component, with or without the limits). One
    generation is one batch of ``env.num_envs`` swings. Returns the best profile's metrics and the history."""
    box, n = SwingBox(arm, feedback), env.num_envs
    seeds = [p for p in seeds if box.fits(p)]
    label = f"{mode}{' feedback' if feedback else ''}"
    best, history = None, []
    rng = np.random.default_rng(rng_seed)
    x0 = np.clip(box.encode(seeds[0]), 0.02, 0.98) if seeds else np.full(box.dim, 0.5)

    def evaluate(xs, g):
        nonlocal best
        profs = [box.profile(x, f"search {label} g{g} #{i}", f"search {method} {label}") for i, x in enumerate(xs)]
        ms = run_profiles(env, profs, arm, strike=strike, limit=limit, regulate=regulate)
        scores = [_score(m, mode, limit) for m in ms]
        for m, s in zip(ms, scores):
            if best is None or s > best[0]:
                best = (s, m)
        history.append({"generation": g, "best": float(max(scores)), "mean": float(np.mean(scores)),
                        "best_so_far": float(best[0])})
        log(f"  search {method} {label} generation {g}: best {max(scores):.2f}, so far {best[0]:.2f} m/s", flush=True)
        return scores

    if method == "cma":
        import cma

        es = cma.CMAEvolutionStrategy(x0, 0.25, {"bounds": [0.0, 1.0], "popsize": n, "seed": rng_seed + 1,
                                                 "verbose": -9})
        # the seeds (the best hand-made profiles) are the first generation's first members
        for g in range(generations):
            xs = es.ask()
            if g == 0:
                for k, p in enumerate(seeds[: n // 2]):
                    xs[k] = box.encode(p)
            scores = evaluate(xs, g)
            es.tell(xs, [-s for s in scores])
    elif method == "random":
        for g in range(generations):
            xs = [rng.uniform(0, 1, box.dim) for _ in range(n)]
            if g == 0:
                for k, p in enumerate(seeds[: n // 2]):
                    xs[k] = box.encode(p)
            evaluate(xs, g)
    else:
        raise ValueError(f"search method {method!r}")
    s, m = best
    m = dict(m, score=s)
    key, constrained = MODES[mode]
    m["name"] = f"best of search ({method}, {label}: max {key})"
    return {"method": method, "mode": mode, "feedback": feedback, "objective": key, "constrained": constrained,
            "generations": generations, "popsize": n, "best": m, "history": history}


# ------------------------------------------------------------------------------------------------ kinematics
def jacobian(env, arm: ArmInfo, q_arm: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """(6, 3) d p_sweet_spot / d q_j [m/rad] of each arm joint at the arm pose ``q_arm`` (legs default, base at its
    reset pose, by finite differences of the forward kinematics): row j is the sweet-spot velocity per rad/s of joint
    j. Resets the env before and after."""
    import newton

    s = env.state_0
    env.reset()
    base_q = env.joint_q_all.clone()
    cols = env.q_index[arm.index]

    def site(q):
        jq = base_q.clone()
        jq[0, cols] = torch.as_tensor(q, dtype=jq.dtype, device=jq.device)
        env.joint_q_all.copy_(jq)
        env.joint_qd_all.zero_()
        newton.eval_fk(env.model, s.joint_q, s.joint_qd, s)
        return env.site_state("ee")[0][0].detach().cpu().numpy().astype(float)

    p0 = site(np.asarray(q_arm, dtype=float))
    rows = []
    for k in range(len(ARM_JOINTS)):
        dq = np.zeros(len(ARM_JOINTS))
        dq[k] = eps
        rows.append((site(q_arm + dq) - p0) / eps)
    env.reset()
    return np.array(rows)


# ------------------------------------------------------------------------------------------------ output
def _profile_of(m: dict) -> Profile:
    return Profile(m["name"], m["start"], m["target"], m["delay"], m.get("family", ""), m.get("ramp"),
                   m.get("torque"))


def _fmt(v, f="{:.2f}"):
    return "-" if v is None else f.format(v)


def table(rows: list[dict]) -> str:
    head = ("| profile | peak v [m/s] | t peak [s] | v, joints <= vel. limit | v, abs(I) <= I limit | v, both limits "
            "| forward v, both limits | forward v, both + swing height | same, face-on | peak abs(I) [A] "
            "| wind-up abs(I) [A] "
            "| > I limit [s] | longest > I limit [s] | max joint speed [rad/s] (joint) "
            "| max motor torque [N m] (joint) "
            "| max base ang. vel [rad/s] |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for m in rows:
        if not m.get("valid"):
            lines.append(f"| {m['name']} | terminated before the strike |" + " |" * 14)
            continue
        js = int(np.argmax(m["joint_speed_max"]))
        jt = int(np.argmax(m["motor_torque_max"]))
        lines.append(
            f"| {m['name']}{' (fell)' if m['terminated'] else ''} | {m['peak_speed']:.2f} | {m['t_peak']:.2f} "
            f"| {m['speed_vlim']:.2f} | {m['speed_8A']:.2f} | {m['speed_limits']:.2f} | {m['forward_limits']:.2f} "
            f"| {m['forward_task']:.2f} | {m['forward_face']:.2f} | {m['peak_current']:.1f} "
            f"| {m['windup_peak_current']:.1f} "
            f"| {m['time_over_limit']:.2f} | {m['longest_over_limit']:.2f} "
            f"| {m['joint_speed_max'][js]:.1f} ({ARM_JOINTS[js]}) | {m['motor_torque_max'][jt]:.1f} ({ARM_JOINTS[jt]}) "
            f"| {m['peak_base_ang_vel']:.2f} |")
    return "\n".join(lines)


def _v(v, p=1):
    return "[" + ", ".join(f"{x:.{p}f}" for x in v) + "]"


def detail(m: dict) -> str:
    f = _v
    lines = [
        f"{m['name']}: peak {m['peak_speed']:.2f} m/s at {m['t_peak']:.2f} s; joints <= velocity limit "
        f"{m['speed_vlim']:.2f}, "
        f"|I| <= limit {m['speed_8A']:.2f}, both {m['speed_limits']:.2f} m/s; forward component: peak "
        f"{m['peak_forward']:.2f}, both limits {m['forward_limits']:.2f}, both + swing height "
        f"{m['forward_task']:.2f}, and face-on {m['forward_face']:.2f} m/s",
        f"  start {f(m['start'], 2)} target {f(m['target'], 2)} delay {m['delay']} ramp {m['ramp']}",
        f"  at the peak: q {f(m['q_at_peak'], 2)}, qd {f(m['qd_at_peak'])}, sweet spot from the base "
        f"{f(m['ee_pos_at_peak'], 2)} m, velocity {f(m['ee_vel_at_peak'])} m/s",
        f"  max |qd| {f(m['joint_speed_max'])}, max |motor speed| {f(m['motor_speed_max'])}; first above the limit "
        f"at {_fmt(m['first_over_speed_limit'])} s",
        f"  max |joint tau| {f(m['joint_torque_max'])}, max |motor tau| {f(m['motor_torque_max'])}",
        f"  share of the steps to the peak on the torque-speed law {f(m['share_on_speed_law'], 2)}, on the effort "
        f"limit {f(m['share_on_effort_limit'], 2)}",
        f"  |I| peak {m['peak_current']:.1f} A, at the peak {m['current_at_peak']:.1f} A, wind-up peak "
        f"{m['windup_peak_current']:.1f} A, first over the limit at {_fmt(m['first_over_limit'])} s, in the 0.1 s "
        f"after the "
        f"peak up to {_fmt(m['post_peak_current'], '{:.1f}')} A; at hard position limits at the peak: "
        f"{m['joints_at_hard_limit_at_peak']}",
    ]
    for what, a in (("within both limits", m.get("at_limits_peak")),
                    ("forward, within both limits, at the swing height", m.get("at_task_peak")),
                    ("forward, within both limits, at the swing height, face-on", m.get("at_face_peak"))):
        if a is None:
            continue
        lines.append(f"  at the peak {what} ({a['t']:.2f} s, {a['speed']:.2f} m/s, forward "
                     f"{a['forward']:.2f}, I {a['current']:.1f} A, sweet spot height {a['ee_z']:.2f} m, face "
                     f"{a['face_angle_deg']:.0f} deg off face-on): "
                     f"q {f(a['q'], 2)}, qd {f(a['qd'])};"
                     f" on the torque-speed law {f(a['share_on_speed_law'], 2)}, on the effort limit "
                     f"{f(a['share_on_effort_limit'], 2)}")
        if "contribution" in a:
            lines.append(f"    lever arms [m/rad] {f(a['lever_arms'], 2)}; each joint's share of the sweet-spot speed "
                         f"(J_j qd_j along v, base at rest) {f(a['contribution'], 2)} m/s")
    return "\n".join(lines)


def main(argv=None):
    p = Parser(description=__doc__)
    add_flag(p, "--task", default="anymal_badminton")
    add_flag(p, "--num_envs", type=int_in(1), default=16, help="profiles run side by side (the search's population)")
    add_flag(p, "--profiles", choices=("bang", "single", "feedback", "all", "none"), default="bang",
             help="hand-made profiles: open-loop single-joint and combination bang-bang steps (bang), single-joint "
                  "only, the current-regulated feedback swings of the same joints (feedback), both (all), none")
    add_flag(p, "--feedback_search", action="store_true",
             help="the search varies feedback swings (start pose, torque shares, delays) instead of open-loop targets")
    add_flag(p, "--regulate_current", type=finite_float(0.0), default=REGULATE_CURRENT,
             help="the feedback swings' current setpoint [A]")
    add_flag(p, "--search", choices=("cma", "random", "none"), default="cma")
    add_flag(p, "--generations", type=int_in(1), default=30, help="search generations, each mode")
    add_flag(p, "--modes", default="vlim,limits,limits_forward,task",
             help=f"comma-separated search objectives, of {list(MODES)}: free (peak |v|), vlim (every arm joint and "
                  f"motor <= its velocity limit since the strike began), 8A (|I| <= the current limit since the "
                  f"strike began), limits (both), *_forward (v along the nominal command direction, +x elevated "
                  f"25 deg), task (forward, both limits, the sweet spot in the task's swing-height band), task_face "
                  f"(and the racket face within {FACE_MAX_DEG:.0f} deg of face-on to the motion)")
    add_flag(p, "--strike", type=int_in(5), default=STRIKE, help="control steps of the strike window")
    add_flag(p, "--current_limit", type=finite_float(0.0), default=CURRENT_LIMIT)
    add_flag(p, "--arm_velocity_limit", type=finite_float(0.0), default=None,
             help="what-if: the arm motors' velocity limit [rad/s] (default: the project's, 17)")
    add_flag(p, "--motor_constant", type=finite_float(0.0), default=None,
             help="what-if: the arm's K_m in the current model [N m / sqrt(W)] (default: the project's, 3)")
    add_flag(p, "--device", default="cpu")
    add_flag(p, "--seed", type=int_in(0), default=0)
    add_flag(p, "--seeds_from", help="a previous run's --json: its profiles and search bests seed the searches")
    add_flag(p, "--json", help="write results here")
    add_flag(p, "--traces", action="store_true", help="per-step traces of the best profiles in the JSON")
    add_flag(p, "--verbose", action="store_true", help="Warp's per-module load lines")
    args = p.parse_args(argv)
    modes = [m for m in args.modes.split(",") if m]
    if not modes or any(m not in MODES for m in modes):
        p.error(f"--modes: expected a comma-separated list of {list(MODES)}, got {args.modes!r}")
    strike, limit = args.strike, args.current_limit
    from legged_badminton.utils.progress import configure_warp_output

    configure_warp_output(args.verbose)
    t0 = time.time()
    env = make_env(args.num_envs, args.device, args.seed, task=args.task, velocity_limit=args.arm_velocity_limit,
                   motor_constant=args.motor_constant)
    arm = ArmInfo.of(env)
    print(f"{args.task}: {args.num_envs} envs on {args.device}, built in {time.time() - t0:.1f} s; control dt "
          f"{env.dt} s, arm kp {arm.kp.tolist()}, kd {arm.kd.tolist()}, effort {arm.effort.tolist()} N m, "
          f"saturation {arm.saturation.tolist()} N m, velocity limit {arm.velocity.tolist()} rad/s, action scale "
          f"{arm.scale.tolist()}, swing-height band {arm.swing_band} m", flush=True)
    levers = np.linalg.norm(jacobian(env, arm, arm.default), axis=1).tolist()
    print("lever arm of each joint at the default pose [m/rad]: "
          + ", ".join(f"{j} {x:.2f}" for j, x in zip(ARM_JOINTS, levers)), flush=True)
    out = {"task": args.task, "device": args.device, "machine": f"{platform.processor() or platform.machine()}, "
           f"{os.cpu_count()} cores", "date": datetime.datetime.now(datetime.timezone.utc).isoformat(),
           "windup_steps": WINDUP, "hold_steps": HOLD, "strike_steps": strike, "dt": env.dt,
           "current_limit": limit, "overshoot_rad": OVERSHOOT, "forward_direction": FORWARD.tolist(),
           "arm_velocity_limit_override": args.arm_velocity_limit, "motor_constant_override": args.motor_constant,
           "regulate_current": args.regulate_current,
           "arm": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(arm).items()},
           "joints": list(ARM_JOINTS), "lever_arms_default": levers}
    profiles = []
    if args.profiles in ("bang", "single", "all"):
        profiles += single_joint_profiles(arm)
    if args.profiles in ("bang", "all"):
        profiles += combo_profiles(arm)
    if args.profiles in ("feedback", "all"):
        profiles += feedback_profiles(arm)
    rows = []
    if profiles:
        t = time.time()
        rows = run_profiles(env, profiles, arm, strike=strike, limit=limit, regulate=args.regulate_current)
        print(f"{len(profiles)} profiles in {time.time() - t:.0f} s", flush=True)
    out["profiles"] = rows
    searches = []
    valid = [m for m in rows if m.get("valid") and not m["terminated"]]
    # the search's seeds: the best hand-made profiles, a previous run's profiles and bests, this run's earlier bests
    pool = list(valid)
    if args.seeds_from:
        prev = json.loads(Path(args.seeds_from).read_text())
        pool += [m for m in prev.get("profiles", []) + [r["best"] for r in prev.get("search", [])]
                 if m.get("valid") and not m.get("terminated")]
    if args.search != "none":
        for mode in modes:
            key, _ = MODES[mode]
            ranked = sorted((m for m in pool if key in m), key=lambda m, key=key: -m[key])
            seeds = [_profile_of(m) for m in ranked]  # the search keeps the best num_envs / 2 of its kind
            t = time.time()
            res = search(env, arm, args.search, mode, args.generations, seeds, args.seed, strike, limit,
                         args.feedback_search, args.regulate_current)
            print(f"search ({mode}): {time.time() - t:.0f} s", flush=True)
            searches.append(res)
            pool.append(res["best"])
    out["search"] = searches
    # the best of each kind, with their kinematics (and traces)
    bests = [s["best"] for s in searches]
    for key in ("peak_speed", "speed_limits", "forward_limits", "forward_task", "forward_face"):
        if valid:
            b = max(valid, key=lambda m, key=key: m[key])
            if all(b is not x for x in bests):
                bests.append(b)
    for m in bests:
        for a in (m.get("at_limits_peak"), m.get("at_task_peak"), m.get("at_face_peak")):
            if a is not None:
                jac = jacobian(env, arm, np.array(a["q"]))
                v = np.array(a["ee_vel"])
                a["lever_arms"] = np.linalg.norm(jac, axis=1).tolist()
                a["contribution"] = ((jac @ (v / max(np.linalg.norm(v), 1e-9))) * np.array(a["qd"])).tolist()
    if args.traces and bests:
        again = run_profiles(env, [_profile_of(m) for m in bests], arm, strike=strike, traces=True, limit=limit,
                             regulate=args.regulate_current)
        out["traces"] = {m["name"]: m["trace"] for m in again}
    env.close()
    # the printout: per family the best, then every profile
    fams: dict[str, list] = {}
    for m in valid:
        fams.setdefault(m["family"], []).append(m)
    seen, uniq = set(), []
    for key in ("peak_speed", "speed_limits", "forward_task", "forward_face"):
        for v in fams.values():
            b = max(v, key=lambda m, key=key: m[key])
            if id(b) not in seen:
                seen.add(id(b))
                uniq.append(b)
    uniq.sort(key=lambda m: list(fams).index(m["family"]))
    print("\nbest per family (by peak speed, by speed within both limits, by forward speed within both limits at "
          "the swing height, and also face-on):\n")
    print(table(uniq))
    if searches:
        print("\nthe searches' best:\n")
        print(table([s["best"] for s in searches]))
    print("\nall profiles:\n")
    print(table(rows))
    print()
    for m in bests:
        print(detail(m))
    out["wall_s"] = time.time() - t0
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
    return out


if __name__ == "__main__":
    main()
