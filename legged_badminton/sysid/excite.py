"""Excitation commands: per-joint sine sweeps, multisines, swing-like moves and static holds.

Commands are generated at the command rate (100 Hz), held to the sample rate (400 Hz) and kept inside
the joint limits (with a margin) and below a fraction of the speed limit. Each experiment gets its own
``segment`` label so diagnosis can hold out whole experiments.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_badminton.errors import ConfigError
from legged_badminton.sysid.outputs import check_file, write_file
from legged_badminton.sysid.sim import RobotSpec

HOME = {"SH_ROT": 0.0, "SH_FLE": 0.6, "EL_FLE": 1.3, "FA_ROT": 0.0, "WRIST_1": 0.5, "WRIST_2": 0.0}
AMPL = {"SH_ROT": 0.5, "SH_FLE": 0.35, "EL_FLE": 0.45, "FA_ROT": 0.8, "WRIST_1": 0.6, "WRIST_2": 1.0}


def _smooth_ramp(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return s**3 * (10 - 15 * s + 6 * s**2)  # min-jerk profile 0 -> 1


def generate(spec: RobotSpec, duration: float = 60.0, sample_rate: float = 400.0, command_rate: float = 100.0,
             seed: int = 0, what: str = "excite.duration") -> dict[str, np.ndarray]:
    """Command recording arrays (t, joint_names, q_cmd, segment, kp, kd, robot, fixed_base). ``what`` names the
    duration in an error (the caller's option)."""
    if not np.isfinite(duration) or duration < 6.0:
        raise ConfigError(f"{what}: expected >= 6 s, got {duration}")
    if not sample_rate > 0 or not command_rate > 0 or sample_rate % command_rate:
        raise ConfigError(f"excite: sample rate {sample_rate} must be a positive multiple of command rate {command_rate}")
    rng = np.random.default_rng(seed)
    names = spec.joint_names
    J = len(names)
    home = np.array([HOME.get(n, 0.5 * (lo + hi)) for n, lo, hi in zip(names, spec.q_lower, spec.q_upper)])
    ampl = np.array([AMPL.get(n, 0.3) for n in names])
    dtc = 1.0 / command_rate
    # experiment list: (kind, duration); durations scaled to fill the requested total
    plan = [("hold", 1.0)] + [(f"sweep{j}", 3.0) for j in range(J)] + [("multisine", 4.0), ("swing", 3.0),
                                                                      ("statics", 3.0), ("multisine", 4.0),
                                                                      ("swing", 3.0)]
    scale = (duration - 1.0) / sum(d for _, d in plan[1:])
    segs, labels = [np.tile(home, (int(round(1.0 / dtc)), 1))], [np.zeros(int(round(1.0 / dtc)), int)]
    for si, (kind, d) in enumerate(plan[1:], start=1):
        n = max(int(round(d * scale / dtc)), 20)
        tt = np.arange(n) * dtc
        x = np.tile(home, (n, 1))
        env = np.minimum(1.0, np.minimum(tt, tt[-1] - tt) / 0.3)  # fade in/out so experiments join smoothly
        if kind.startswith("sweep"):
            j = int(kind[5:])
            f0, f1 = 0.2, rng.uniform(2.0, 3.0)
            phase = 2 * np.pi * (f0 * tt + 0.5 * (f1 - f0) / tt[-1] * tt**2)
            a = ampl[j] * rng.uniform(0.6, 1.0) * np.interp(tt, [0, tt[-1]], [1.0, 0.4])  # smaller at high f
            x[:, j] += env * a * np.sin(phase)
        elif kind == "multisine":
            for j in range(J):
                fs = rng.uniform(0.15, 2.0, 3)
                ph = rng.uniform(0, 2 * np.pi, 3)
                x[:, j] += env * ampl[j] / 3 * np.sum(np.sin(2 * np.pi * fs[None] * tt[:, None] + ph[None]), axis=1)
        elif kind == "swing":
            # point-to-point moves between random poses with short pauses: high speed, reversals, statics
            k, cur = 0, home.copy()
            while k < n:
                m = int(rng.uniform(0.35, 0.7) / dtc)
                goal = home + ampl * rng.uniform(-1, 1, J)
                r = _smooth_ramp(m)[:, None]
                mv = cur + r * (goal - cur)
                hold = np.tile(goal, (int(rng.uniform(0.1, 0.4) / dtc), 1))
                blk = np.concatenate([mv, hold])[: n - k]
                x[k:k + len(blk)] = blk
                k += len(blk)
                cur = goal
            x = home + (x - home) * env[:, None]
        elif kind == "statics":
            k = 0
            while k < n:
                m = int(0.8 / dtc)
                goal = home + 0.7 * ampl * rng.uniform(-1, 1, J)
                seg = np.concatenate([np.tile(segs[-1][-1] if k == 0 else x[k - 1], (1, 1)) +
                                      _smooth_ramp(m // 3)[:, None] * (goal - (segs[-1][-1] if k == 0 else x[k - 1])),
                                      np.tile(goal, (m - m // 3, 1))])[: n - k]
                x[k:k + len(seg)] = seg
                k += len(seg)
            x = home + (x - home) * env[:, None]
        segs.append(x)
        labels.append(np.full(n, si))
    qc = np.concatenate(segs)
    lab = np.concatenate(labels)
    margin = 0.1
    qc = np.clip(qc, spec.q_lower + margin, spec.q_upper - margin)
    # speed limit: scale down any command step that exceeds half the joint speed limit
    vmax = 0.5 * spec.qd_limit
    dq = np.diff(qc, axis=0, prepend=qc[:1])
    dq = np.clip(dq, -vmax * dtc, vmax * dtc)
    qc = qc[0] + np.cumsum(dq, axis=0)
    qc = np.clip(qc, spec.q_lower + margin, spec.q_upper - margin)
    rep = int(round(sample_rate / command_rate))
    q_cmd = np.repeat(qc, rep, axis=0)  # the controller holds each command for `rep` samples
    segment = np.repeat(lab, rep)
    t = np.arange(len(q_cmd)) / sample_rate
    return {"t": t, "joint_names": np.array(names), "q_cmd": q_cmd, "segment": segment, "kp": spec.kp.copy(),
            "kd": spec.kd.copy(), "robot": np.array(spec.name), "fixed_base": np.array(True)}


def write(path: str | Path, cmds: dict[str, np.ndarray]) -> None:
    """Write a command file atomically (the path is checked first: not a directory, writable)."""
    write_file(check_file(path), cmds)
