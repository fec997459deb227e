"""Effect library, excitation limits, screening signatures and the batched replay (small, CPU)."""

import numpy as np

from legged_badminton.sysid import diagnose, effects, excite, fit, recording
from legged_badminton.sysid.conceal import TruthSim
from legged_badminton.sysid.sim import BatchedReplay, nominal_model, null_params, robot_spec


def test_names_and_params():
    assert effects.EFFECTS == ("coulomb_friction", "viscous_damping", "armature", "actuation_delay", "backlash",
                               "torque_limit", "belt_coupling", "payload_mass", "gain_mismatch", "encoder_offset")
    assert effects.LIB["gain_mismatch"].params == ("kp_scale", "kd_scale")
    assert effects.LIB["belt_coupling"].params == ("ratio",)


def test_drive_torque_belt_and_deadzone():
    q, qd = np.zeros(6), np.zeros(6)
    qc = np.array([0, 0.1, 0.2, 0, 0, 0])
    kp, kd = np.full(6, 100.0), np.zeros(6)
    tau = effects.drive_torque(q, qd, qc, np.zeros(6), kp, kd, ratio=1.0, sh=1, el=2)
    assert np.isclose(tau[2], 100 * (0.2 + 0.1))  # elbow motor error = elbow + shoulder error
    assert np.isclose(tau[1], 100 * 0.1 + tau[2])  # its torque reacts on the shoulder
    tau = effects.drive_torque(q, qd, qc, np.zeros(6), kp, kd, ratio=0.0, sh=1, el=2, half_width=0.15)
    assert np.isclose(tau[1], 0.0) and np.isclose(tau[2], 100 * 0.05)


def test_hypothesis_encode_decode_roundtrip():
    h = fit.Hypothesis({"coulomb_friction": [1, 4], "payload_mass": []}, 6)
    p = {"coulomb_friction": {"friction": np.array([0, 2.0, 0, 0, 1.0, 0])}, "payload_mass": {"mass": 1.0}}
    d = h.decode(h.encode(p))
    assert np.allclose(d["coulomb_friction"]["friction"], p["coulomb_friction"]["friction"])
    assert np.isclose(d["payload_mass"]["mass"], 1.0)


def test_excite_within_limits():
    spec = robot_spec("dynaarm")
    c = excite.generate(spec, duration=8.0, seed=3)
    qc = c["q_cmd"]
    assert np.all(qc >= spec.q_lower) and np.all(qc <= spec.q_upper)
    v = np.abs(np.diff(qc, axis=0)).max(axis=0) * 100  # held at 100 Hz
    assert np.all(v <= 0.5 * spec.qd_limit + 1e-9)
    assert len(np.unique(c["segment"])) >= 8


def _truth_recording(effs, seed=0, duration=6.0):
    spec = robot_spec("dynaarm")
    c = excite.generate(spec, duration=duration, seed=seed)
    q, qd, _ = TruthSim(spec, effs).run(c["t"], c["q_cmd"], np.zeros_like(c["q_cmd"]), spec.kp, spec.kd,
                                        np.random.default_rng(seed))
    d = {**c, "q": q, "qd": qd}
    return spec, recording.from_arrays(d, "test", spec.joint_names)


def test_screen_ranks_hidden_friction_first():
    fr = np.zeros(6)
    fr[2] = 3.0
    spec, rec = _truth_recording({"coulomb_friction": {"friction": fr}})
    data = diagnose.prepare(rec, spec, nominal_model(spec, "ideal"))
    scr = diagnose.screen(data).effects
    assert scr["coulomb_friction"].share[2] > 0.5
    assert 2 in scr["coulomb_friction"].joints
    assert abs(scr["coulomb_friction"].seed["friction"][2] - 3.0) < 1.0


def test_replay_matches_truth_and_friction_changes_it():
    spec, rec = _truth_recording({}, seed=1, duration=6.0)
    rep = BatchedReplay(spec, nominal_model(spec, "ideal"), 2, rec.dt)
    p = null_params(2, 6)
    p["friction"][1, 2] = 3.0
    rep.set_params(p, spec.kp, spec.kd)
    k0 = np.array([800, 800])
    n = 100
    out = rep.run(rec.t, rec.q_cmd, np.zeros_like(rec.q_cmd), k0, n, rec.q[k0], rec.qd[k0])
    real = rec.q[k0[0] + 1:k0[0] + 1 + n]
    err_null = np.sqrt(np.mean((out.q[0] - real) ** 2))
    err_fric = np.sqrt(np.mean((out.q[1] - real) ** 2))
    assert err_null < 2e-3  # independent truth simulator (C MuJoCo RK4 at 4 kHz) agrees with the replay
    assert err_fric > 2 * err_null


def test_truth_and_replay_soften_friction_alike_after_armature_and_mass_change():
    """MuJoCo's frictionloss softness comes from dof_invweight0, compiled from the inertia: the truth must
    recompute it after adding the project's armature and a payload, as the replay's solver does (the bare
    arm's value made the truth's wrist friction 9-14x softer, a gap no hidden effect could explain)."""
    spec = robot_spec("dynaarm")
    nom = nominal_model(spec, "project")
    truth = TruthSim(spec, {"payload_mass": {"mass": 0.4}}, base=nom)
    rep = BatchedReplay(spec, nom, 1, 0.01)
    p = null_params(1, 6)
    p["mass"][:] = 0.4
    rep.set_params(p, spec.kp, spec.kd)
    assert np.allclose(truth.m.dof_invweight0, rep.solver.mjw_model.dof_invweight0.numpy()[0], rtol=1e-3)


def test_sysid_drive_kernel_matches_the_actuator_kernel():
    """Both kernels call actuators.model.motor_torque: same torques for the project's DynaArm (belt, DC clip)."""
    from types import SimpleNamespace

    import torch
    import warp as wp

    from legged_badminton.actuators import ActuatorModel, dynaarm, resolve_actuators
    from legged_badminton.sysid.sim import _drive_torque

    names = list(robot_spec("dynaarm").joint_names)
    res = resolve_actuators({"arm": dynaarm()}, names)
    rng = np.random.default_rng(5)
    q, qd, tgt = rng.normal(0, 0.5, 6), rng.normal(0, 6.0, 6), rng.normal(0, 0.5, 6)
    f32 = lambda a: wp.array(np.asarray(a, np.float32), device="cpu")  # noqa: E731
    act = ActuatorModel(res, list(range(6)), list(range(6)), 6, 6, 1, "cpu")
    state = SimpleNamespace(joint_q=f32(q), joint_qd=f32(qd))
    control = SimpleNamespace(joint_f=wp.zeros(6, dtype=wp.float32, device="cpu"))
    act.target[0] = torch.as_tensor(tgt, dtype=torch.float32)
    act.compute(state, control, 0, 1)
    out = wp.zeros(6, dtype=wp.float32, device="cpu")
    sh, el = names.index("SH_FLE"), names.index("EL_FLE")
    row = lambda a: f32(np.asarray(a)[None, :])  # noqa: E731
    wp.launch(_drive_torque, dim=1, device="cpu", inputs=[
        f32(q), f32(qd), row(tgt), row(np.zeros(6)), row(res.kp), row(res.kd), row(np.zeros(6)), row(res.tau_lim),
        f32(res.tau_sat), f32(res.omega_lim), f32([res.belt_ratio[el]]), row(np.zeros(6)), 6, sh, el, out])
    np.testing.assert_allclose(out.numpy(), control.joint_f.numpy(), rtol=1e-6, atol=1e-6)
    assert abs(control.joint_f.numpy()[sh] - act.tau_motor[0].numpy()[sh]) > 1e-3  # the belt reaction is in it


def test_second_effect_screen_sees_what_the_first_leaves():
    fr = np.zeros(6)
    fr[2] = 3.0
    spec, rec = _truth_recording({"coulomb_friction": {"friction": fr}})
    data = diagnose.prepare(rec, spec, nominal_model(spec, "ideal"))
    before = diagnose.screen(data).effects["coulomb_friction"].score
    after = diagnose.screen(diagnose.given(data, {"coulomb_friction": {"friction": fr}})).effects
    assert after["coulomb_friction"].score < 0.05 * before
    assert max(o.score for o in after.values()) < 0.1 * before


def test_fitting_no_hypothesis_is_a_no_op():
    """A stage left with nothing to fit (a pair plan whose screen proposes no partner) must not replay an
    empty batch: benchmark seed 105's first case crashed there."""
    calls = []
    assert fit.fit_lockstep([], lambda batch: calls.append(batch)) == []
    fit.polish([], [], lambda batch: calls.append(batch))
    assert calls == []


def test_seed_check_promotes_helpful_seeds_and_keeps_the_screen_order_otherwise():
    """The replay's seed check moves effects whose seed lowers the fitting error to the front; seeds that raise
    it keep the screen's order (under the project nominal an encoder offset's seed, spread over the belt's two
    joints, made the error 34x worse and pushed the true effect out of the fitted top 3)."""
    from legged_badminton.sysid.confirm import Fitter

    names = ["encoder_offset", "gain_mismatch", "backlash", "armature", "coulomb_friction"]
    gains = {"encoder_offset": -33.0, "gain_mismatch": -25.0, "backlash": 0.03, "armature": 0.07,
             "coulomb_friction": -1.0}

    class _Stub(Fitter):
        def __init__(self):
            pass

        def hypothesis(self, effs, seed_from=None, screens=None):
            return fit.Hypothesis({e: [0] for e in effs}, 6)

        def _cost(self, batch):
            # the last set is the base; each other set carries one effect
            return np.array([1.0 - gains[next(iter(p))] if p else 1.0 for _, p in batch])

    order = _Stub().rank_seeds(names, log=lambda m: None)
    assert order == ["armature", "backlash", "encoder_offset", "gain_mismatch", "coulomb_friction"]


def test_joint_seed_separates_friction_from_damping_where_single_seeds_absorb_each_other():
    """Friction's tanh(v/0.02) and damping's v overlap: each single screen seed absorbs the other effect,
    one least squares of both columns (``screen.joint_seed``) recovers both."""
    from legged_badminton.sysid.equation import equation_error
    from legged_badminton.sysid.screen import joint_seed

    fr, dm = np.zeros(6), np.zeros(6)
    fr[2], dm[2] = 1.5, 2.0
    spec, rec = _truth_recording({"coulomb_friction": {"friction": fr}, "viscous_damping": {"damping": dm}})
    data = diagnose.prepare(rec, spec, nominal_model(spec, "ideal"))
    ee = equation_error(data)
    single = diagnose.screen(data, ee).effects
    js = joint_seed(ee, ~data.heldout, {"coulomb_friction": [2], "viscous_damping": [2]})
    f_joint, d_joint = js["coulomb_friction"]["friction"][2], js["viscous_damping"]["damping"][2]
    assert abs(f_joint - 1.5) < 0.25 * 1.5 and abs(d_joint - 2.0) < 0.25 * 2.0, (f_joint, d_joint)
    assert abs(single["viscous_damping"].seed["damping"][2] - 2.0) > 2 * abs(d_joint - 2.0)
    assert joint_seed(ee, ~data.heldout, {"coulomb_friction": [2], "backlash": [2]}) is None  # not linear


def test_fit_cost_weighs_each_joint_in_units_of_its_floor():
    """A fit that leaves 48x the floor on a shoulder the nominal misses 1000-fold must cost more than one at
    the floor everywhere, even if it gains 50 % on a wrist already at the floor (normalised by the nominal's
    own per-joint error, it cost less: 0.27 against 0.5)."""
    from legged_badminton.sysid.confirm import cost_norm

    nominal, floor = np.array([1000.0, 1.0]), np.array([1.0, 1.0])
    norm = cost_norm(nominal, floor)
    cost = lambda err: float(np.mean(np.asarray(err) / norm))  # noqa: E731  (Fitter._cost per window)
    assert np.isclose(cost(nominal), 1.0)
    assert cost([1.0, 1.0]) < cost([48.0, 0.5])
