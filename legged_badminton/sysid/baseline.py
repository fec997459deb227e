"""Baselines on the concealed cases (``python -m legged_badminton.sysid baseline DIR``):

* ``mujoco-sysid``: MuJoCo's own ``mujoco.sysid`` (Gauss-Newton / Levenberg-Marquardt over full rollouts of a
  C-MuJoCo model) given the *true structure*: which effects, on which joints (read from ``answers/``). The
  DynaArm description gets position actuators with the recording's gains and joint-position sensors; the
  parameters start at the effect's null value (moved inside the bounds) and share this tool's bounds.
  Effects MuJoCo's model cannot express (backlash, belt coupling, encoder offset) are marked as such.
* ``fixed-structure``: what a fit of a structure chosen in advance concludes, as PACE does: Coulomb
  friction, viscous damping and armature on every joint, fitted by CMA-ES (pycma) on this tool's batched
  replay and training windows, with its held-out RMSE, on null and effect cases alike.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid import recording
from legged_badminton.sysid.outputs import write_file
from legged_badminton.sysid.sim import RobotSpec

NOT_IN_MUJOCO = {"backlash": "no transmission play in MuJoCo's joint or actuator model",
                 "belt_coupling": "the coupled elbow motor needs a tendon actuator (not set up here)",
                 "encoder_offset": "needs a custom residual (a bias on the sensor)"}


def _mj_spec(spec: RobotSpec, dt: float, kp: np.ndarray, kd: np.ndarray, substeps: int = 4):
    import mujoco

    s = mujoco.MjSpec.from_file(spec.mjcf)
    s.option.timestep = dt / substeps
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    s.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    for j, name in enumerate(spec.joint_names):
        a = s.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=float(kp[j]), kv=float(kd[j]))
        s.add_sensor(name=f"{name}_pos", type=mujoco.mjtSensor.mjSENS_JOINTPOS, objname=name,
                     objtype=mujoco.mjtObj.mjOBJ_JOINT)
    return s


def _parameters(truth: list[dict], spec: RobotSpec, kp, kd, payload_mass0: float):
    """mujoco.sysid Parameters for the true effects (per joint where the truth is per joint)."""
    from mujoco import sysid

    names = spec.joint_names
    params = sysid.ParameterDict()
    index = []  # (effect, param, joint or None, sysid parameter name)
    for t in truth:
        eff = t["effect"]
        lib = fx.LIB[eff]
        for pi, pname in enumerate(lib.params):
            tv = np.asarray(t["params"][pname], float)
            joints = [int(j) for j in np.flatnonzero(np.isfinite(tv) & (np.abs(tv - lib.null[pi]) > 1e-12))] \
                if lib.per_joint else [None]
            for j in joints:
                lo, hi = lib.lower[pi], lib.upper[pi]
                if pname == "limit":
                    lo, hi = 1.0, 100.0
                start = float(np.clip(lib.null[pi] if np.isfinite(lib.null[pi]) else hi, lo, hi))
                start = lo + 0.02 * (hi - lo) if start <= lo else (hi - 0.02 * (hi - lo) if start >= hi else start)
                n = names[j] if j is not None else None
                key = f"{eff}.{pname}" + (f"[{n}]" if n else "")
                params.add(sysid.Parameter(key, nominal=start, min_value=lo, max_value=hi,
                                           modifier=_modifier(pname, n, j, kp, kd, payload_mass0)))
                index.append((eff, pname, j, key))
    return params, index


def _modifier(pname, joint, j, kp, kd, m0):
    def f(s, p):
        v = float(p.value[0])
        if pname == "friction":
            s.joint(joint).frictionloss = v
        elif pname == "damping":
            d = np.array(s.joint(joint).damping, float).reshape(-1)
            d[0] = v  # the linear coefficient (MuJoCo 3.17 keeps a damping polynomial)
            s.joint(joint).damping = d
        elif pname == "armature":
            s.joint(joint).armature = v
        elif pname == "mass":
            s.body("racket").mass = m0 + v
        elif pname == "limit":
            a = s.actuator(f"act_{joint}")
            a.forcelimited = 1
            a.forcerange = [-v, v]
        elif pname == "kp_scale":
            a = s.actuator(f"act_{joint}")
            a.gainprm[0] = kp[j] * v
            a.biasprm[1] = -kp[j] * v
        elif pname == "kd_scale":
            s.actuator(f"act_{joint}").biasprm[2] = -kd[j] * v
        elif pname == "delay":
            a = s.actuator(f"act_{joint}")
            a.delay = v
            a.nsample = 64
    return f


def mujoco_sysid_fit(rec: recording.Recording, spec: RobotSpec, truth: list[dict], max_iters: int = 30) -> dict:
    """Fit the true structure with mujoco.sysid; returns fitted values, seconds and what was not expressible."""
    import mujoco
    from mujoco import sysid

    missing = [t["effect"] for t in truth if t["effect"] in NOT_IN_MUJOCO]
    usable = [t for t in truth if t["effect"] not in NOT_IN_MUJOCO]
    if not usable:
        return {"fitted": {}, "seconds": 0.0, "not_expressible": missing}
    kp = rec.kp if rec.kp is not None else spec.kp
    kd = rec.kd if rec.kd is not None else spec.kd
    s = _mj_spec(spec, rec.dt, kp, kd)
    m0 = float(s.body("racket").mass)
    params, index = _parameters(usable, spec, kp, kd, m0)

    # the spec with the start values applied: an actuator delay adds its history buffer to the state, so the
    # initial state and the sequence's model must have the built model's size (the bare spec gave 13 entries
    # where the rollout needs 793); every modifier sets an absolute value, so the fit's builds are unchanged
    for par in params.parameters.values():
        par.apply_modifier(s)
    model = s.compile()
    data = mujoco.MjData(model)
    # the controller holds each command: zero-order hold onto the model's time step
    tt = np.arange(rec.t[0], rec.t[-1], model.opt.timestep)
    idx = np.clip(np.searchsorted(rec.t, tt + 1e-9, side="right") - 1, 0, len(rec.t) - 1)
    control = sysid.TimeSeries(tt, rec.q_cmd[idx])
    sensors = sysid.TimeSeries.from_names(rec.t, rec.q, model)
    qd0 = rec.qd[0] if rec.qd is not None else np.zeros(len(spec.joint_names))
    init = sysid.create_initial_state(model, rec.q[0], qd0, data.act)

    def build(p, sp):
        sp = sp.copy() if hasattr(sp, "copy") else sp
        for par in p.parameters.values():
            par.apply_modifier(sp)
        return sp.compile()

    ms = sysid.ModelSequences("dynaarm", s, "recording", init, control, sensors)
    residual_fn = sysid.build_residual_fn(models_sequences=[ms], build_model=build)
    t0 = time.process_time()
    w0 = time.time()
    opt, _ = sysid.optimize(initial_params=params, residual_fn=residual_fn, optimizer="mujoco", verbose=False,
                            max_iters=max_iters)
    fitted: dict = {}
    for eff, pname, j, key in index:
        v = float(opt[key].value[0])
        fitted.setdefault(eff, {}).setdefault(pname, {})[spec.joint_names[j] if j is not None else "value"] = v
    return {"fitted": fitted, "seconds": round(time.time() - w0, 1), "cpu_seconds": round(time.process_time() - t0, 1),
            "not_expressible": missing}


def fixed_structure_fit(rec: recording.Recording, spec: RobotSpec, nominal, generations: int = 16,
                        popsize: int = 12, sigma0: float = 0.03, polish_iters: int = 4) -> dict:
    """PACE-style: friction + damping + armature on every joint, CMA-ES on the tool's replay (training
    windows) and a Levenberg-Marquardt polish, then the held-out RMSE and the tool's evidence test of that fit
    against the nominal. The search is local (σ0 = 3 % of each coordinate's range) and the polish gradient
    based, because a wide CMA-ES alone in 18 coordinates does not converge (docs/sysid.md, Baseline)."""
    from legged_badminton.sysid.confirm import Fitter, make_windows
    from legged_badminton.sysid.data import prepare
    from legged_badminton.sysid.equation import balanced_split, equation_error
    from legged_badminton.sysid.screen import screen

    t0 = time.time()
    data = prepare(rec, spec, nominal)
    ee = equation_error(data)
    data.heldout = balanced_split(data, ee)
    win = make_windows(data, ee.r, log=lambda *a: None)
    scr = screen(data, ee, floor=win.floor_joint)
    fitter = Fitter(data, scr, win, ee, generations, popsize, polish_iters=polish_iters)
    effs = ["coulomb_friction", "viscous_damping", "armature"]
    h = fitter.hypothesis(effs)
    J = data.n_joints
    for e in effs:
        h.effects[e] = list(range(J))
    # start at the nominal (no friction, damping or armature added), as PACE starts from the nominal model; a
    # seed at the null value is kept exactly (a start 2 % inside the bounds on every joint is far worse than the
    # nominal and the fit does not come back)
    h.seed = {e: {fx.LIB[e].params[0]: np.zeros(J)} for e in effs}
    rec_fit = fitter.fit([h], sigma0=sigma0)[0]
    fitter.score([rec_fit])
    names = spec.joint_names
    fitted = {e: {fx.LIB[e].params[0]: {names[j]: round(float(rec_fit.params[e][fx.LIB[e].params[0]][j]), 5)
                                          for j in range(J)}} for e in effs}
    ev = rec_fit.evidence
    return {"fitted": fitted, "heldout_rmse": {"nominal": ev.rmse_base, "fitted": ev.rmse_hyp},
            "passes_evidence_test": ev.passed, "seconds": round(time.time() - t0, 1)}


def run(case_dir: str | Path, methods=("mujoco-sysid", "fixed-structure"), nominal_kind: str = "ideal",
        limit: int | None = None, log=print) -> dict:
    from legged_badminton.sysid.benchmark import _param_errors, check_case_set
    from legged_badminton.sysid.sim import nominal_model, robot_spec

    case_dir = Path(case_dir)
    cases = check_case_set(case_dir)[:limit]
    spec = robot_spec("dynaarm")
    nom = nominal_model(spec, nominal_kind)
    rows = []
    for c in cases:
        rec = recording.load(c, spec.joint_names)
        truth = json.loads((case_dir / "answers" / f"{c.stem}.json").read_text())["effects"]
        row = {"case": c.stem, "truth": [t["effect"] for t in truth]}
        if "mujoco-sysid" in methods and truth:
            r = mujoco_sysid_fit(rec, spec, truth)
            items = [{"effect": e, "params": {p: ({"value": v["value"], "std": np.inf} if "value" in v else
                                                  {j: {"value": x, "std": np.inf} for j, x in v.items()})
                                              for p, v in pp.items()}} for e, pp in r["fitted"].items()]
            r["param_errors"] = _param_errors(items, truth, list(spec.joint_names))[0]
            row["mujoco_sysid"] = r
        if "fixed-structure" in methods:
            row["fixed_structure"] = fixed_structure_fit(rec, spec, nom)
        rows.append(row)
        log(json.dumps(row))
    write_file(case_dir / "baseline.json", json.dumps({"rows": rows}, indent=1))
    return {"rows": rows}
