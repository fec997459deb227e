"""``baseline``'s mujoco.sysid fit (small, CPU)."""

import json

import numpy as np

from legged_badminton.sysid import baseline, conceal, recording
from legged_badminton.sysid.sim import robot_spec


def test_mujoco_sysid_fit_of_an_actuation_delay_runs(tmp_path):
    # an actuator delay adds a history buffer to MuJoCo's state: the initial state must come from the model with
    # the parameters applied (it came from the bare model: "trailing dimension of initial_state must be 793,
    # got 13" on the first delay case of the 2026-12-17 baseline run)
    spec = robot_spec("dynaarm")
    rec, ans = conceal.make_case(spec, ["actuation_delay"], seed=7, duration=6.0)
    np.savez(tmp_path / "c.npz", **rec)
    r = recording.load(tmp_path / "c.npz", spec.joint_names)
    out = baseline.mujoco_sysid_fit(r, spec, json.loads(json.dumps(ans))["effects"], max_iters=1)
    d = out["fitted"]["actuation_delay"]["delay"]
    assert d and all(0.0 <= v <= 0.04 for v in d.values())
    assert out["not_expressible"] == []


def test_fixed_structure_fit_starts_at_the_nominal(tmp_path):
    # the fit starts at zero friction/damping/armature and keeps the start unless a sample beats it on the
    # training windows: on a null case it is never worse than the nominal there (it started at 0.2 N·m etc.
    # on every joint, 660x the nominal's training cost, and ended 18x the nominal's held-out RMSE)
    from legged_badminton.sysid.fit import Hypothesis
    from legged_badminton.sysid.sim import nominal_model

    h = Hypothesis({"coulomb_friction": [0, 1]}, 6, seed={"coulomb_friction": {"friction": np.zeros(6)}})
    assert np.all(h.decode(h.encode(h.seed))["coulomb_friction"]["friction"] == 0.0)  # the null: exactly
    h.seed = {"coulomb_friction": {"friction": np.array([0.0, 12.0, 0, 0, 0, 0])}}  # above the 10 N·m bound
    assert h.encode(h.seed).tolist() == [0.0, 0.98]  # other seeds are kept inside the bounds ...
    h.seed_margin = 0.0
    assert h.encode(h.seed).tolist() == [0.0, 1.0]  # ... unless the margin is set to 0
    spec = robot_spec("dynaarm")
    rec, _ = conceal.make_case(spec, [], seed=3, duration=6.0)
    np.savez(tmp_path / "c.npz", **rec)
    r = recording.load(tmp_path / "c.npz", spec.joint_names)
    out = baseline.fixed_structure_fit(r, spec, nominal_model(spec, "ideal"), generations=1, popsize=4,
                                       polish_iters=0)  # the start is what is tested; LM is covered by every fit
    assert out["heldout_rmse"]["fitted"] <= 1.5 * out["heldout_rmse"]["nominal"]
