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
