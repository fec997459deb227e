"""Excitation families of the independent truth (``conceal --engine independent``), written apart from
``excite`` so that the tool is tested on motions it was not designed around: one-joint chirps, multisines,
fast swings (minimum-jerk strokes near the speed limit), position steps, waypoint moves with trapezoidal
speed profiles and static holds at several poses. Commands are planned at the command rate (100 Hz), held
to the sample rate, kept inside the joint limits and below the speed limit; the recording starts at rest at
the first command (the arm sags under gravity until the drives hold it)."""

from __future__ import annotations

import numpy as np

from legged_badminton.sysid.sim import RobotSpec

FAMILIES = ("chirp", "multisine", "swing", "steps", "waypoints", "holds")
# typical pose and motion amplitude per joint [rad]; other robots fall back to mid-range and 0.3 rad
POSE = {"SH_ROT": 0.0, "SH_FLE": 0.4, "EL_FLE": 1.5, "FA_ROT": 0.0, "WRIST_1": 0.3, "WRIST_2": 0.0}
SPAN = {"SH_ROT": 0.7, "SH_FLE": 0.45, "EL_FLE": 0.6, "FA_ROT": 1.0, "WRIST_1": 0.8, "WRIST_2": 1.2}


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, max(n, 2))
    return s**3 * (10 - 15 * s + 6 * s**2)


def _trapezoid(n: int) -> np.ndarray:
    """0 -> 1 with constant acceleration over the first and last quarter (trapezoidal speed)."""
    s = np.linspace(0.0, 1.0, max(n, 2))
    a = 0.25
    v = 1.0 / (1.0 - a)
    return np.where(s < a, 0.5 * v / a * s**2, np.where(s > 1 - a, 1 - 0.5 * v / a * (1 - s) ** 2, v * (s - a / 2)))


class _Planner:
    def __init__(self, spec: RobotSpec, rng: np.random.Generator, dtc: float):
        names = spec.joint_names
        self.rng, self.dtc, self.J = rng, dtc, len(names)
        self.lo, self.hi = spec.q_lower + 0.15, spec.q_upper - 0.15
        self.pose = np.clip([POSE.get(n, 0.5 * (lo + hi)) for n, lo, hi in zip(names, spec.q_lower, spec.q_upper)],
                            self.lo, self.hi)
        self.span = np.array([SPAN.get(n, 0.3) for n in names])
        self.vmax = 0.8 * spec.qd_limit

    def random_pose(self, scale: float = 1.0) -> np.ndarray:
        return np.clip(self.pose + scale * self.span * self.rng.uniform(-1, 1, self.J), self.lo, self.hi)

    def move(self, a: np.ndarray, b: np.ndarray, t_min: float, profile=_min_jerk) -> np.ndarray:
        """Commands from a to b no faster than the speed limit allows (peak speed of the profile ~1.9/T)."""
        T = max(t_min, float(np.max(1.9 * np.abs(b - a) / self.vmax)))
        n = int(round(T / self.dtc))
        return a + profile(n)[:, None] * (b - a)

    def hold(self, x: np.ndarray, t: float) -> np.ndarray:
        return np.tile(x, (max(int(round(t / self.dtc)), 1), 1))

    def family(self, kind: str, start: np.ndarray, dur: float) -> np.ndarray:
        rng, J = self.rng, self.J
        n = int(round(dur / self.dtc))
        tt = np.arange(n) * self.dtc
        if kind in ("chirp", "multisine"):
            centre = self.random_pose(0.4)
            lead = self.move(start, centre, 0.6)
            n2 = max(n - len(lead), 20)
            tt = np.arange(n2) * self.dtc
            x = np.tile(centre, (n2, 1))
            fade = np.minimum(1.0, np.minimum(tt, tt[-1] - tt) / 0.4)
            if kind == "chirp":
                j = int(rng.integers(J))
                f0, f1 = rng.uniform(0.1, 0.3), rng.uniform(2.5, 5.0)
                # exponential sweep; amplitude falls with frequency so speed stays bounded
                k = np.log(f1 / f0) / tt[-1]
                phase = 2 * np.pi * f0 * (np.exp(k * tt) - 1) / k
                f_now = f0 * np.exp(k * tt)
                amp = self.span[j] * rng.uniform(0.5, 0.9) * np.minimum(1.0, 0.8 / f_now)
                x[:, j] += fade * amp * np.sin(phase)
            else:
                for j in range(J):
                    fs = rng.uniform(0.2, 3.0, 4)
                    ph = rng.uniform(0, 2 * np.pi, 4)
                    amp = self.span[j] * rng.uniform(0.15, 0.3) / np.maximum(1.0, fs)
                    x[:, j] += fade * np.sum(amp * np.sin(2 * np.pi * fs * tt[:, None] + ph), axis=1)
            return np.concatenate([lead, x])
        parts, cur, used = [], start, 0.0
        while used < dur:
            if kind == "swing":  # fast strokes with short pauses
                goal = self.random_pose(1.0)
                blk = [self.move(cur, goal, rng.uniform(0.25, 0.5)), self.hold(goal, rng.uniform(0.05, 0.3))]
            elif kind == "steps":  # position steps on one or all joints, held while the drive settles
                goal = cur.copy()
                js = np.arange(J) if rng.uniform() < 0.3 else [int(rng.integers(J))]
                goal[js] = np.clip(cur[js] + rng.choice([-1, 1], len(js)) * rng.uniform(0.05, 0.25, len(js)),
                                   self.lo[js], self.hi[js])
                blk = [self.hold(goal, rng.uniform(0.4, 0.8))]
            elif kind == "waypoints":
                goal = self.random_pose(0.8)
                blk = [self.move(cur, goal, rng.uniform(0.6, 1.2), _trapezoid), self.hold(goal, rng.uniform(0.1, 0.5))]
            else:  # holds: slow moves to a new pose, then a long static phase
                goal = self.random_pose(0.7)
                blk = [self.move(cur, goal, 0.8), self.hold(goal, rng.uniform(0.8, 1.5))]
            blk = np.concatenate(blk)
            parts.append(blk)
            used += len(blk) * self.dtc
            cur = blk[-1]
        return np.concatenate(parts)


def plan(spec: RobotSpec, duration: float, seed: int, sample_rate: float = 400.0,
         command_rate: float = 100.0) -> dict[str, np.ndarray]:
    """Command arrays (t, q_cmd, segment): a random sequence of experiments of 2.5-5 s covering every family
    once before any repeats, starting with a hold at rest."""
    rng = np.random.default_rng(seed)
    p = _Planner(spec, rng, 1.0 / command_rate)
    start = p.random_pose(0.5)
    segs, labels = [p.hold(start, 1.0)], [0]
    used, order = 1.0, []
    while used < duration:
        if not order:
            order = list(rng.permutation(FAMILIES))
        kind = order.pop()
        d = float(min(rng.uniform(2.5, 5.0), max(duration - used, 1.0)))
        x = p.family(kind, segs[-1][-1], d)
        segs.append(x)
        labels.append(len(labels))
        used += len(x) * p.dtc
    qc = np.concatenate(segs)
    lab = np.concatenate([np.full(len(s), i) for i, s in zip(labels, segs)])
    qc = np.clip(qc, spec.q_lower + 0.1, spec.q_upper - 0.1)
    n = int(round(duration * command_rate))
    qc, lab = qc[:n], lab[:n]
    rep = int(round(sample_rate / command_rate))
    q_cmd = np.repeat(qc, rep, axis=0)
    return {"t": np.arange(len(q_cmd)) / sample_rate, "q_cmd": q_cmd, "segment": np.repeat(lab, rep)}
