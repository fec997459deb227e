"""Experiments that separate two confounded explanations (``excite --separate A,B``).

When two effects fit the held-out data alike, the recording did not excite what tells them apart. Each
known confusable pair has a physical difference that one kind of motion exposes:

* viscous damping vs a kd scale: damping acts on the joint speed, the drive's kd on the speed *error*; with
  a velocity feed-forward (qd_cmd = d q_cmd/dt) the kd term nearly vanishes while damping stays;
* armature vs payload mass: armature acts only through acceleration, a payload also through gravity: static
  holds at several poses show the payload and not the armature, fast one-joint sweeps the reverse;
* actuation delay vs backlash: a delay lags the phase by 2πf·d at any amplitude, backlash matters less the
  larger the motion: the same sweep at three amplitudes;
* Coulomb friction vs viscous damping: constant-speed ramps at several speeds (friction does not grow with
  speed, damping does);
* torque limit vs gain mismatch: position steps of growing size (a limit clips only the large ones);
* encoder offset vs payload: static holds at several poses (an offset is the same everywhere);
* anything else: one-joint sweeps of the named joints at two amplitudes and speeds.
"""

from __future__ import annotations

import numpy as np

from legged_badminton.errors import ConfigError
from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.sim import RobotSpec

SAMPLE_RATE, COMMAND_RATE = 400.0, 100.0
POSE = {"SH_ROT": 0.0, "SH_FLE": 0.5, "EL_FLE": 1.4, "FA_ROT": 0.0, "WRIST_1": 0.4, "WRIST_2": 0.0}
SPAN = {"SH_ROT": 0.5, "SH_FLE": 0.35, "EL_FLE": 0.45, "FA_ROT": 0.8, "WRIST_1": 0.6, "WRIST_2": 1.0}

ADVICE = {
    frozenset({"viscous_damping", "gain_mismatch"}):
        "sweeps with a velocity feed-forward (qd_cmd = d q_cmd/dt): a kd error acts on the speed error, damping on the speed",
    frozenset({"armature", "payload_mass"}):
        "static holds at several poses (payload loads gravity, armature does not) and fast one-joint sweeps",
    frozenset({"actuation_delay", "backlash"}):
        "one sweep at three amplitudes: delay lags the phase ∝ f at any amplitude, backlash fades with amplitude",
    frozenset({"coulomb_friction", "viscous_damping"}):
        "constant-speed ramps at several speeds: friction does not grow with speed, damping does",
    frozenset({"torque_limit", "gain_mismatch"}):
        "position steps of growing size: a limit clips only the large ones",
    frozenset({"encoder_offset", "payload_mass"}):
        "static holds at several poses: an offset is the same at every pose, a payload load follows gravity",
}
GENERIC = "one-joint sweeps of the named joints at two amplitudes and speeds (excite one effect without the other)"


def advice(a: str, b: str) -> str:
    """What separates effects a and b (same text as the report's confounds)."""
    if a == b == "gain_mismatch":
        return "slow holds and ramps (kp only) and fast sweeps (kd): the two scales trade off on this excitation"
    if a == b:
        return "excite the joints of this effect one at a time: its per-joint parameters trade off here"
    return ADVICE.get(frozenset({a, b}), GENERIC)


class _Builder:
    def __init__(self, spec: RobotSpec, joints: list[int], rng: np.random.Generator):
        names = spec.joint_names
        self.spec, self.rng, self.J = spec, rng, len(names)
        self.joints = joints or list(range(self.J))
        self.home = np.array([POSE.get(n, 0.5 * (lo + hi)) for n, lo, hi in zip(names, spec.q_lower, spec.q_upper)])
        self.span = np.array([SPAN.get(n, 0.3) for n in names])
        self.dtc = 1.0 / COMMAND_RATE
        self.vmax = 0.6 * spec.qd_limit
        self.segs: list[np.ndarray] = []

    def add(self, x: np.ndarray) -> None:
        self.segs.append(x)

    def hold(self, pose, t: float) -> np.ndarray:
        return np.tile(pose, (int(round(t / self.dtc)), 1))

    def ramp_to(self, a, b, t: float) -> np.ndarray:
        n = max(int(round(t / self.dtc)), 2)
        s = np.linspace(0, 1, n)[:, None]
        return a + (s**3 * (10 - 15 * s + 6 * s**2)) * (b - a)

    def sweep(self, j: int, amp: float, f0: float, f1: float, t: float) -> np.ndarray:
        n = int(round(t / self.dtc))
        tt = np.arange(n) * self.dtc
        fade = np.minimum(1.0, np.minimum(tt, tt[-1] - tt) / 0.4)
        f = f0 + (f1 - f0) * tt / tt[-1]
        a = np.minimum(amp, self.vmax[j] / (2 * np.pi * f))  # speed-limited amplitude
        x = np.tile(self.home, (n, 1))
        x[:, j] += fade * a * np.sin(2 * np.pi * (f0 * tt + 0.5 * (f1 - f0) / tt[-1] * tt**2))
        return x

    def statics(self, n_poses: int = 5) -> None:
        cur = self.home
        for _ in range(n_poses):
            goal = self.home + 0.8 * self.span * self.rng.uniform(-1, 1, self.J)
            self.add(self.ramp_to(cur, goal, 1.0))
            self.add(self.hold(goal, 2.0))
            cur = goal
        self.add(self.ramp_to(cur, self.home, 1.0))

    def speed_ramps(self) -> None:
        for j in self.joints:
            for frac in (0.1, 0.3, 0.6):
                v = frac * self.vmax[j]
                lo, hi = self.home[j] - self.span[j], self.home[j] + self.span[j]
                t_move = (hi - lo) / v
                a, b = self.home.copy(), self.home.copy()
                a[j], b[j] = lo, hi
                self.add(self.ramp_to(self.home, a, 1.0))
                n = int(round(t_move / self.dtc))
                x = np.tile(a, (n, 1))
                x[:, j] = np.linspace(lo, hi, n)  # constant speed, then back
                self.add(x)
                self.add(x[::-1])
                self.add(self.ramp_to(a, self.home, 1.0))

    def steps(self) -> None:
        for j in self.joints:
            for size in (0.02, 0.05, 0.1, 0.2):
                g = self.home.copy()
                g[j] += size
                self.add(self.hold(g, 0.8))
                self.add(self.hold(self.home, 0.8))


def command_file(spec: RobotSpec, a: str, b: str, joints: list[str] | None = None, seed: int = 0) -> dict:
    """Command recording arrays (the ``excite`` format, with ``qd_cmd`` where the experiment needs it) whose
    experiments separate effects ``a`` and ``b`` on ``joints`` (default: all)."""
    for e in (a, b):
        if e not in fx.LIB:
            raise ConfigError(f"excite --separate: unknown effect {e!r}; expected two of {list(fx.EFFECTS)}")
    names = spec.joint_names
    bad = [j for j in (joints or []) if j not in names]
    if bad:
        raise ConfigError(f"excite --joints: unknown joints {bad}; robot joints are {list(names)}")
    js = [names.index(j) for j in (joints or [])]
    bl = _Builder(spec, js, np.random.default_rng(seed))
    pair = frozenset({a, b})
    feed_forward = pair == frozenset({"viscous_damping", "gain_mismatch"})
    bl.add(bl.hold(bl.home, 1.0))
    if pair in (frozenset({"armature", "payload_mass"}), frozenset({"encoder_offset", "payload_mass"})):
        bl.statics()
    if pair == frozenset({"coulomb_friction", "viscous_damping"}):
        bl.speed_ramps()
    if pair == frozenset({"torque_limit", "gain_mismatch"}):
        bl.steps()
    if pair == frozenset({"actuation_delay", "backlash"}):
        for j in bl.joints:
            for amp in (0.05, 0.15, 0.4):
                bl.add(bl.sweep(j, amp * bl.span[j] / 0.4, 0.3, 4.0, 6.0))
    if feed_forward or pair == frozenset({"armature", "payload_mass"}) or pair not in ADVICE:
        for j in bl.joints:
            for amp, f1 in ((0.5, 1.5), (1.0, 3.0)):
                bl.add(bl.sweep(j, amp * bl.span[j], 0.2, f1, 6.0))
    qc = np.clip(np.concatenate(bl.segs), spec.q_lower + 0.1, spec.q_upper - 0.1)
    labels = np.concatenate([np.full(len(s), i) for i, s in enumerate(bl.segs)])
    rep = int(round(SAMPLE_RATE / COMMAND_RATE))
    q_cmd = np.repeat(qc, rep, axis=0)
    out = {"t": np.arange(len(q_cmd)) / SAMPLE_RATE, "joint_names": np.array(names), "q_cmd": q_cmd,
           "segment": np.repeat(labels, rep), "kp": spec.kp.copy(), "kd": spec.kd.copy(),
           "robot": np.array(spec.name), "fixed_base": np.array(True), "separates": np.array(f"{a},{b}")}
    if feed_forward:
        # the velocity feed-forward of the held command: its slope over each command period
        qdc = np.gradient(qc, 1.0 / COMMAND_RATE, axis=0)
        out["qd_cmd"] = np.repeat(qdc, rep, axis=0)
    return out
