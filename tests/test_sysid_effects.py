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
    scr = diagnose.screen(data)["effects"]
    assert scr["coulomb_friction"]["share"][2] > 0.5
    assert 2 in scr["coulomb_friction"]["joints"]
    assert abs(scr["coulomb_friction"]["seed"]["friction"][2] - 3.0) < 1.0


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
