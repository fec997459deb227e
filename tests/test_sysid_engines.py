"""The independent truth engine (own integrator, hard Coulomb friction, own motions), the cross-validated
screen, the three verdicts and the separating experiments (small, CPU)."""

import numpy as np

from legged_badminton.sysid import motions, separate
from legged_badminton.sysid.__main__ import main
from legged_badminton.sysid.sim import robot_spec
from legged_badminton.sysid.truthsim import IndependentTruth
from legged_badminton.sysid.verdict import EXPLAINED, NO_MISMATCH, UNEXPLAINED, decide


def test_hard_friction_solver_meets_the_coulomb_conditions():
    tr = IndependentTruth(robot_spec("dynaarm"), {})
    rng = np.random.default_rng(0)
    for _ in range(100):
        X = rng.normal(size=(6, 6))
        A = X @ X.T + 0.1 * np.eye(6)
        b = rng.normal(size=6) * 3
        F = np.where(rng.uniform(size=6) < 0.5, rng.uniform(0, 3, 6), 0.0)
        v0 = np.where(rng.uniform(size=6) < 0.5, 0.0, rng.normal(size=6))
        v = tr._velocity(A, b, F, v0)
        g = b - A @ v  # friction torque of the step
        slip = np.abs(v) > 1e-12
        assert np.allclose(g[slip], F[slip] * np.sign(v[slip]), atol=1e-8)  # slipping: full friction, opposing
        assert np.all(np.abs(g[~slip]) <= F[~slip] + 1e-8)  # stuck: within the friction cone


def test_independent_truth_sticks_where_friction_exceeds_the_drive_and_starts_from_rest(monkeypatch):
    from legged_badminton.sysid import truthsim

    monkeypatch.setattr(truthsim, "Q_NOISE", 0.0)  # the sensor model off: the physics alone
    monkeypatch.setattr(truthsim, "Q_COUNTS", 2**40)
    spec = robot_spec("dynaarm")
    c = motions.plan(spec, 3.0, seed=2)
    assert np.all(c["q_cmd"] >= spec.q_lower) and np.all(c["q_cmd"] <= spec.q_upper)
    t, qc = c["t"][:400], c["q_cmd"][:400].copy()
    qc[200:, 4] += 0.02  # a small step on WRIST_1: 0.8 N·m of PD torque, below 2 N·m of friction
    fr = np.zeros(6)
    fr[4] = 2.0
    q, _, _ = IndependentTruth(spec, {"coulomb_friction": {"friction": fr}}, rate=4000.0).run(
        t, qc, np.zeros_like(qc), spec.kp, spec.kd, np.random.default_rng(0))
    assert np.ptp(q[210:, 4]) < 1e-6  # stuck: no creep (MuJoCo's soft frictionloss would creep)
    q0, _, _ = IndependentTruth(spec, {}, rate=4000.0).run(t, qc, np.zeros_like(qc), spec.kp, spec.kd,
                                                            np.random.default_rng(0))
    assert abs(q0[0, 1] - qc[0, 1]) < 1e-4 and abs(q0[150, 1] - qc[0, 1]) > 1e-3  # starts at the command, sags


def _verdict(err_nom, err_fit, effects):
    W, J = 6, 6
    fl = np.full((W, J), 1e-8)
    e = {"nominal": {s: np.full((W, J), err_nom) for s in ("heldout", "train")},
         "fitted": {s: np.full((W, J), err_fit) for s in ("heldout", "train")}}
    rmse = {m: {"heldout": {"overall": float(np.sqrt(e[m]["heldout"].mean()))}} for m in e}

    class D:
        pass
    d = D()
    d.spec = robot_spec("dynaarm")
    d.rec = type("R", (), {"t": np.arange(4000) / 400.0})()
    d.seg = np.repeat(np.arange(10), 400)
    d.q = d.qd = d.qdd = np.zeros((4000, 6))
    d.dt = 1 / 400.0
    st = np.arange(W) * 500
    rep = {s: (st, 400, np.full((W, 400, 6), 1e-3)) for s in ("heldout", "train")}
    return decide(d, effects, rmse, e, {"heldout": fl, "train": fl}, rep)


def test_three_verdicts_against_the_floor():
    assert _verdict(1.5e-8, 1.5e-8, []).kind == NO_MISMATCH
    v = _verdict(5e-6, 1.2e-8, ["armature"])
    assert v.kind == EXPLAINED and "explained by armature" in v.text
    v = _verdict(5e-6, 2e-7, ["armature"])  # 20x the floor left: partly explained, and where
    assert v.kind == UNEXPLAINED and "partly explained by armature" in v.text and v.where["joints"]
    v = _verdict(1.6e-7, 1.6e-7, [])  # 16x the floor and nothing found: never "no mismatch"
    assert v.kind == UNEXPLAINED and "not explained by the candidates" in v.text


def test_excite_separate_writes_the_separating_experiment(tmp_path, capsys):
    out = tmp_path / "sep.npz"
    assert main(["excite", "--separate", "viscous_damping,gain_mismatch", "--joints", "EL_FLE", "--out", str(out)]) == 0
    with np.load(out) as z:
        assert "qd_cmd" in z.files and np.abs(z["qd_cmd"][:, 2]).max() > 0.1  # velocity feed-forward
        assert str(z["separates"]) == "viscous_damping,gain_mismatch"
    assert "feed-forward" in capsys.readouterr().out
    assert main(["excite", "--separate", "viscous_damping", "--out", str(out)]) == 2
    assert "two effects" in capsys.readouterr().err
    assert main(["excite", "--separate", "armature,wobble", "--out", str(out)]) == 2
    assert "unknown effect 'wobble'" in capsys.readouterr().err
    assert separate.advice("armature", "payload_mass").startswith("static holds")


def test_cross_validated_screen_proposes_armature_on_a_gravity_loaded_shoulder():
    """The former screen scored an effect by the torque it explains relative to the joint's drive torque; on
    the shoulder flexion that torque is mostly gravity, so an armature that moves the replay far above the
    numerical floor scored below the threshold and no joint was proposed. The cross-validated screen compares
    the output error the effect would cause (torque / kp) with the floor."""
    from legged_badminton.sysid import excite, recording
    from legged_badminton.sysid.confirm import make_windows
    from legged_badminton.sysid.conceal import TruthSim
    from legged_badminton.sysid.data import prepare
    from legged_badminton.sysid.equation import balanced_split, equation_error
    from legged_badminton.sysid.screen import screen
    from legged_badminton.sysid.sim import nominal_model

    spec = robot_spec("dynaarm")
    c = excite.generate(spec, duration=8.0, seed=5)
    j = spec.joint_names.index("SH_FLE")
    arm = np.zeros(6)
    arm[j] = 0.08
    q, qd, _ = TruthSim(spec, {"armature": {"armature": arm}}).run(
        c["t"], c["q_cmd"], np.zeros_like(c["q_cmd"]), spec.kp, spec.kd, np.random.default_rng(5))
    rec = recording.from_arrays({**c, "q": q, "qd": qd}, "test", spec.joint_names)
    data = prepare(rec, spec, nominal_model(spec, "ideal"))
    ee = equation_error(data)
    data.heldout = balanced_split(data, ee)
    win = make_windows(data, ee.r, log=lambda *a: None)
    assert win.base_err["heldout"][:, j].mean() > 4 * win.floor_w[:, j].mean()  # clearly visible in output error
    split = screen(data, ee)
    cv = screen(data, ee, floor=win.floor_joint)
    assert j not in split.effects["armature"].joints  # the former screen: below its drive-torque threshold
    assert j in cv.effects["armature"].joints and "armature" in cv.candidates(3)
