"""Concealed test data: "real" recordings from a truth simulator with hidden effects. Answers go to a
separate ``answers/`` folder the tool never reads.

Two engines (``--engine``):

* ``mujoco-rk4`` (default; the benchmark's engine before ``independent`` existed): C MuJoCo (not Newton /
  MuJoCo-Warp) with the RK4 integrator at 4 kHz, the drive computed explicitly in numpy, sensor noise, the
  commands of ``excite``, a settled start. Coulomb friction, viscous damping and armature go into MuJoCo's
  joint fields, so they run the same frictionloss/damping/armature code as the replay's MuJoCo-Warp solver.
* ``independent`` (``truthsim``): the rigid-body terms from MuJoCo, everything else its own: semi-implicit
  Euler at 8 kHz with hard Coulomb friction, every effect written apart from the replay's, encoder
  quantisation, the excitation families of ``motions`` (not ``excite``'s), a start from rest under gravity.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from legged_badminton.errors import ConfigError
from legged_badminton.sysid import excite, motions
from legged_badminton.sysid.effects import EFFECTS
from legged_badminton.sysid.outputs import TOOL, check_dir, write_file
from legged_badminton.sysid.sim import Nominal, RobotSpec, nominal_model, robot_spec
from legged_badminton.sysid.truthsim import IndependentTruth

ENGINES = ("mujoco-rk4", "independent")

TRUTH_RATE = 4000.0
Q_NOISE = 2.5e-5  # [rad] encoder accuracy (robot_figures.md B5: ±25 µrad)
QD_NOISE = 2e-3  # [rad/s]


class TruthSim:
    """C-MuJoCo arm with explicit drives and the hidden effects.

    ``base`` (optional): a nominal model whose effects the truth already has (``--nominal project``: the
    training env's friction, damping, armature, DC-motor torque-speed clamp and belt); the hidden effects go
    on top by the documented rules (friction/damping/armature add, a limit takes the minimum, ratio replaces)."""

    def __init__(self, spec: RobotSpec, effects: dict[str, dict], rate: float = TRUTH_RATE, base: Nominal | None = None):
        import mujoco

        self.mj = mujoco
        self.spec = spec
        self.m = mujoco.MjModel.from_xml_path(spec.mjcf)
        self.m.opt.timestep = 1.0 / rate
        self.m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        self.d = mujoco.MjData(self.m)
        J = len(spec.joint_names)
        self.J = J
        self.p = {"friction": np.zeros(J), "damping": np.zeros(J), "armature": np.zeros(J), "delay": np.zeros(J),
                  "width": np.zeros(J), "limit": np.full(J, np.inf), "ratio": 0.0, "mass": 0.0,
                  "kp_scale": np.ones(J), "kd_scale": np.ones(J), "offset": np.zeros(J)}
        self.sat, self.omega_lim = np.full(J, np.inf), np.full(J, np.inf)
        if base is not None:
            self.p["ratio"] = float(base.ratio)
            self.p["limit"] = np.asarray(base.limit, float).copy()
            if base.sat is not None:
                self.sat, self.omega_lim = np.asarray(base.sat, float), np.asarray(base.omega_lim, float)
        for params in effects.values():
            for k, v in params.items():
                val = np.asarray(v, dtype=float) if np.ndim(v) else float(v)
                self.p[k] = np.minimum(self.p[k], val) if k == "limit" else val
        if base is not None:
            self.m.dof_frictionloss[:] += base.friction
            self.m.dof_damping[:] += base.damping
            self.m.dof_armature[:] += base.armature
        self.m.dof_frictionloss[:] += self.p["friction"]
        self.m.dof_damping[:] += self.p["damping"]
        self.m.dof_armature[:] += self.p["armature"]
        bid = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, spec.payload_body)
        self.m.body_mass[bid] += self.p["mass"]  # point mass at the racket's centre of mass
        # recompute the constants compiled from the inertia (dof_invweight0 sets the frictionloss constraint's
        # softness): edited armature or mass would otherwise keep the bare arm's, 9-14x softer friction on the
        # wrist joints than the replay, whose solver recomputes them when the model changes
        mujoco.mj_setConst(self.m, self.d)
        names = spec.joint_names
        self.sh, self.el = names.index(spec.belt_pair[0]), names.index(spec.belt_pair[1])

    def _drive(self, q, qd, qc, qdc, kp, kd):
        p = self.p
        r = p["ratio"]
        e, ed, om = qc - q, qdc - qd, qd.copy()
        e[self.el] += r * e[self.sh]
        ed[self.el] += r * ed[self.sh]
        om[self.el] += r * qd[self.sh]
        h = 0.5 * p["width"]
        e = np.where(e > h, e - h, np.where(e < -h, e + h, 0.0))
        tau = kp * p["kp_scale"] * e + kd * p["kd_scale"] * ed
        # torque-speed law of a DC motor (inf: none), then the symmetric limit
        with np.errstate(invalid="ignore"):
            hi = np.where(np.isfinite(self.sat), np.maximum(self.sat * (1 - om / self.omega_lim), 0.0), np.inf)
            lo = np.where(np.isfinite(self.sat), np.minimum(self.sat * (-1 - om / self.omega_lim), 0.0), -np.inf)
        tau = np.clip(tau, np.maximum(lo, -p["limit"]), np.minimum(hi, p["limit"]))
        out = tau.copy()
        out[self.sh] += r * tau[self.el]
        return out

    def run(self, t: np.ndarray, q_cmd: np.ndarray, qd_cmd: np.ndarray, kp: np.ndarray, kd: np.ndarray,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Simulate the command stream; returns logged q, qd (with noise and encoder offset) and the
        applied drive torque at the sample times."""
        mj, m, d, p = self.mj, self.m, self.d, self.p
        h = m.opt.timestep
        mj.mj_resetData(m, d)
        # start at rest where the first command holds the arm statically (a settled robot)
        d.qpos[:] = q_cmd[0] - p["offset"] * 0.0
        for _ in range(int(1.0 / h)):
            d.qfrc_applied[:] = self._drive(d.qpos.copy(), d.qvel.copy(), q_cmd[0].copy(), qd_cmd[0].copy(), kp, kd)
            mj.mj_step(m, d)
        d.time = t[0]
        T = len(t)
        out_q, out_qd, out_tau = np.zeros((T, self.J)), np.zeros((T, self.J)), np.zeros((T, self.J))
        n_sub = int(round((t[1] - t[0]) / h))
        t0 = t[0]
        dts = t[1] - t[0]
        for k in range(T):
            out_q[k] = d.qpos
            out_qd[k] = d.qvel
            for s in range(n_sub):
                tn = t0 + (k * n_sub + s) * h
                # command stream as the drive sees it after the transport delay (latest sample <= tn - delay)
                idx = np.clip(np.floor((tn - p["delay"] - t0) / dts + 1e-6).astype(int), 0, T - 1)
                cols = np.arange(self.J)
                tau = self._drive(d.qpos.copy(), d.qvel.copy(), q_cmd[idx, cols], qd_cmd[idx, cols], kp, kd)
                if s == 0:
                    out_tau[k] = tau
                d.qfrc_applied[:] = tau
                mj.mj_step(m, d)
        out_q = out_q + p["offset"] + rng.normal(0, Q_NOISE, out_q.shape)
        out_qd = out_qd + rng.normal(0, QD_NOISE, out_qd.shape)
        return out_q, out_qd, out_tau


def _pick_joints(rng, J, lo=1, hi=3):
    n = int(rng.integers(lo, hi + 1))
    return np.sort(rng.choice(J, n, replace=False))


def random_effect(name: str, spec: RobotSpec, rng: np.random.Generator, tau_max: np.ndarray) -> dict:
    """Random parameters of one effect, sized so the effect is physically plausible for the DynaArm."""
    J = len(spec.joint_names)
    big = np.array([n in ("SH_ROT", "SH_FLE", "EL_FLE") for n in spec.joint_names])
    js = _pick_joints(rng, J)
    vec = lambda null: np.full(J, null, dtype=float)  # noqa: E731
    if name == "coulomb_friction":
        v = vec(0.0)
        v[js] = np.where(big[js], rng.uniform(1.0, 4.0, len(js)), rng.uniform(0.15, 0.6, len(js)))
        return {"friction": v}
    if name == "viscous_damping":
        v = vec(0.0)
        v[js] = np.where(big[js], rng.uniform(1.0, 5.0, len(js)), rng.uniform(0.05, 0.3, len(js)))
        return {"damping": v}
    if name == "armature":
        v = vec(0.0)
        v[js] = np.where(big[js], rng.uniform(0.05, 0.3, len(js)), rng.uniform(0.005, 0.03, len(js)))
        return {"armature": v}
    if name == "actuation_delay":
        return {"delay": vec(rng.uniform(0.004, 0.02))}  # one transport delay for all drives
    if name == "backlash":
        v = vec(0.0)
        v[js] = rng.uniform(0.01, 0.04, len(js))
        return {"width": v}
    if name == "torque_limit":
        v = vec(np.inf)
        js = _pick_joints(rng, J, 1, 2)
        v[js] = rng.uniform(0.5, 0.75, len(js)) * tau_max[js]
        return {"limit": v}
    if name == "belt_coupling":
        return {"ratio": float(rng.uniform(0.6, 1.2))}
    if name == "payload_mass":
        return {"mass": float(rng.uniform(0.3, 1.5))}
    if name == "gain_mismatch":
        kp, kd = vec(1.0), vec(1.0)
        s = rng.choice([-1, 1], len(js))
        kp[js] = 1 + s * rng.uniform(0.2, 0.5, len(js))
        kd[js] = 1 + s * rng.uniform(0.2, 0.5, len(js))
        return {"kp_scale": kp, "kd_scale": kd}
    if name == "encoder_offset":
        v = vec(0.0)
        v[js] = rng.choice([-1, 1], len(js)) * rng.uniform(0.01, 0.05, len(js))
        return {"offset": v}
    raise ConfigError(f"conceal: unknown effect {name!r}")


def _commands(spec: RobotSpec, engine: str, duration: float, seed: int) -> dict:
    if engine == "independent":
        c = motions.plan(spec, duration, seed)
        return {**c, "joint_names": np.array(spec.joint_names)}
    return excite.generate(spec, duration=duration, seed=seed, what="conceal --duration")


def _truth(engine: str):
    if engine not in ENGINES:
        raise ConfigError(f"conceal --engine: expected one of {list(ENGINES)}, got {engine!r}")
    return IndependentTruth if engine == "independent" else TruthSim


def make_case(spec: RobotSpec, effect_names: list[str], seed: int, duration: float,
              base: str = "ideal", engine: str = "mujoco-rk4") -> tuple[dict, dict]:
    """One concealed case: (recording arrays, answer). ``base``: the nominal the truth is built on."""
    truth = _truth(engine)
    nom = nominal_model(spec, base) if base != "ideal" else None
    rng = np.random.default_rng(seed)
    cmds = _commands(spec, engine, duration, seed)
    t, qc = cmds["t"], cmds["q_cmd"]
    qdc = np.zeros_like(qc)
    kp, kd = spec.kp, spec.kd
    tau_max = np.ones(len(spec.joint_names))
    if "torque_limit" in effect_names:
        _, _, tau0 = truth(spec, {}, base=nom).run(t, qc, qdc, kp, kd, np.random.default_rng(0))
        tau_max = np.percentile(np.abs(tau0), 99, axis=0)
    effects = {n: random_effect(n, spec, rng, tau_max) for n in effect_names}
    q, qd, _ = truth(spec, effects, base=nom).run(t, qc, qdc, kp, kd, rng)
    rec = {"t": t, "joint_names": cmds["joint_names"], "q": q, "qd": qd, "q_cmd": qc, "segment": cmds["segment"],
           "kp": kp, "kd": kd, "robot": np.array(spec.name), "fixed_base": np.array(True)}
    answer = {"effects": [{"effect": n, "params": {k: np.asarray(v).tolist() for k, v in p.items()}}
                          for n, p in effects.items()], "seed": seed, "duration": duration, "base": base,
              "engine": engine}
    return rec, answer


MIN_DURATION = 6.0  # [s] the excitation plan needs this much


def check_args(n_cases: int, duration: float, null_share: float, pair_share: float,
               engine: str = "mujoco-rk4") -> None:
    """Validate ``conceal``'s arguments (named as on the command line)."""
    _truth(engine)
    if n_cases < 1:
        raise ConfigError(f"conceal --cases: expected >= 1, got {n_cases}")
    if not np.isfinite(duration) or duration < MIN_DURATION:
        raise ConfigError(f"conceal --duration: expected >= {MIN_DURATION:g} s, got {duration}")
    for name, v in (("--null-share", null_share), ("--pair-share", pair_share)):
        if not 0.0 <= v <= 1.0:
            raise ConfigError(f"conceal {name}: expected a probability in [0, 1], got {v}")
    if null_share + pair_share > 1.0:
        raise ConfigError(f"conceal --null-share + --pair-share: expected <= 1, got {null_share} + {pair_share}")


def generate_cases(out: str | Path, n_cases: int, robot: str = "dynaarm", duration: float = 20.0, seed: int = 0,
                   null_share: float = 0.2, pair_share: float = 0.2, base: str = "ideal",
                   engine: str = "mujoco-rk4") -> list[str]:
    """Write ``n_cases`` cases: ``out/cases/<id>.npz`` and ``out/answers/<id>.json`` (each file atomically;
    ``out`` must be new, empty or an earlier case set, see ``outputs.check_dir``)."""
    check_args(n_cases, duration, null_share, pair_share, engine)
    spec = robot_spec(robot)
    out = check_dir(out, "cases")
    write_file(out / "conceal.json", json.dumps({"tool": TOOL, "cases": n_cases, "seed": seed, "duration": duration,
                                                 "base": base, "null_share": null_share, "pair_share": pair_share,
                                                 "engine": engine}))
    rng = np.random.default_rng(seed)
    ids = []
    for i in range(n_cases):
        u = rng.uniform()
        if u < null_share:
            names = []
        elif u < null_share + pair_share:
            names = [str(x) for x in rng.choice(EFFECTS, 2, replace=False)]
        else:
            names = [str(EFFECTS[(i + seed) % len(EFFECTS)])]  # cycle so every effect is covered
        cid = f"case{i:03d}"
        rec, ans = make_case(spec, names, seed * 1000 + i, duration, base, engine)
        write_file(out / "cases" / f"{cid}.npz", rec)
        write_file(out / "answers" / f"{cid}.json", json.dumps(ans, indent=1))
        ids.append(cid)
    return ids
