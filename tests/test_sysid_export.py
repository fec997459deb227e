"""Closing the loop with training: `diagnose --export-config` writes an actuator override that
`legged_badminton.actuators.overrides` loads and applies to the env's actuator groups; the arm replayed with
those groups tracks the recording better than with the nominal config."""

import json

import numpy as np
import pytest

from legged_badminton.actuators import anydrive_legs, dynaarm, resolve_actuators
from legged_badminton.actuators.overrides import apply_actuator_override, load_actuator_override
from legged_badminton.errors import ConfigError
from legged_badminton.sysid import data as sd
from legged_badminton.sysid import excite, recording
from legged_badminton.sysid.__main__ import main
from legged_badminton.sysid.conceal import TruthSim
from legged_badminton.sysid.sim import nominal_from_groups, nominal_model, robot_spec

ARM = ["SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2"]


def _write(tmp_path, d, name="ov.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def _ov(values, **extra):
    return {"format": "legged_badminton/actuator-override-v1", "values": values, **extra}


def test_apply_expands_patterns_keeps_the_rest_and_leaves_inputs_alone(tmp_path):
    groups = {"arm": dynaarm(), "legs": anydrive_legs()}
    p = _write(tmp_path, _ov({"friction": {"SH_FLE": 2.5}, "stiffness": {"EL_FLE": 150.0},
                              "effort_limit": {"WRIST_.*": 10.0}}, belt={"driven": "EL_FLE", "ratio": 0.9}))
    out = apply_actuator_override(groups, load_actuator_override(p))
    assert groups["arm"].friction == 0.3 and groups["arm"].belt.ratio == 1.0  # not modified in place
    r = resolve_actuators({"arm": out["arm"]}, ARM)
    assert r.friction.tolist() == [0.3, 2.5, 0.3, 0.3, 0.3, 0.3]
    assert r.kp.tolist() == [200.0, 200.0, 150.0, 40.0, 40.0, 20.0]  # "SH_.*" etc. expanded per joint
    assert r.tau_lim.tolist() == [40.0, 40.0, 40.0, 40.0, 10.0, 10.0]
    assert r.belt_ratio[2] == 0.9
    assert out["legs"] is groups["legs"]
    # a group of regex patterns: the override's joint is cut out of the group's own patterns
    legs = ["LF_HAA", "LF_HFE", "LF_KFE", "RF_HAA", "RF_HFE", "RF_KFE"]
    p2 = _write(tmp_path, _ov({"armature": {"LF_HAA": 0.2}}), "ov2.json")
    r2 = resolve_actuators({"legs": apply_actuator_override(groups, load_actuator_override(p2))["legs"]}, legs)
    assert r2.armature.tolist() == [0.2, 0.06, 0.06, 0.06, 0.06, 0.06]


@pytest.mark.parametrize("doc,needle", [
    ({"format": "other"}, "field 'format'"),
    (_ov({"friction": {"SH_FLE": -1.0}}), "field 'values.friction.SH_FLE'"),
    (_ov({"effort_limit": {"SH_FLE": 0.0}}), "field 'values.effort_limit.SH_FLE'"),
    (_ov({"velocity_gain": {"SH_FLE": 1.0}}), "field 'values.velocity_gain'"),
    (_ov({"friction": {"SH_FLE": "a lot"}}), "expected a finite number"),
    (_ov({}, belt={"driven": "EL_FLE"}), "field 'belt'"),
    (_ov({}, extra=1), "unknown fields ['extra']"),
])
def test_bad_override_files_name_file_and_field(tmp_path, doc, needle):
    p = _write(tmp_path, doc)
    with pytest.raises(ConfigError) as ei:
        load_actuator_override(p)
    assert needle in str(ei.value) and str(p) in str(ei.value)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_actuator_override(tmp_path / "bad.json")


def test_override_of_a_joint_no_group_drives_is_an_error(tmp_path):
    p = _write(tmp_path, _ov({"friction": {"ELBOW": 1.0}}))
    with pytest.raises(ConfigError, match="'ELBOW' is driven by no actuator group") as ei:
        apply_actuator_override({"arm": dynaarm()}, load_actuator_override(p))
    assert str(p) in str(ei.value)
    p = _write(tmp_path, _ov({}, belt={"driven": "WRIST_1", "ratio": 1.0}), "b.json")
    with pytest.raises(ConfigError, match="belt.driven"):
        apply_actuator_override({"arm": dynaarm()}, load_actuator_override(p))


def _replay_rmse(rec, spec, groups) -> float:
    """The arm as the env's actuator model gets it (groups -> resolved gains, friction, damping, armature,
    clamp, belt), replayed from measured states over 1 s windows covering the recording."""
    nom = nominal_from_groups(spec, groups)
    d = sd.prepare(rec, spec, nom)
    d.kp, d.kd = nom.kp, nom.kd
    n = int(round(1.0 / d.dt))
    st = np.arange(0, len(rec.t) - n - 1, n)
    err = sd.window_errors(d, sd.replay_windows(d, [{}], st, n), st)[0]
    return float(np.sqrt(np.mean(err)))


# the real arm: the training config's arm with more friction and damping on the shoulder and elbow
DAMPING = np.array([0.0, 3.0, 2.0, 0.0, 0.0, 0.0])
FRICTION = np.array([0.0, 2.0, 1.5, 0.0, 0.0, 0.0])


def _real(tmp_path, spec, duration):
    c = excite.generate(spec, duration=duration, seed=4)
    effects = {"viscous_damping": {"damping": DAMPING}, "coulomb_friction": {"friction": FRICTION}}
    q, qd, _ = TruthSim(spec, effects, base=nominal_model(spec, "project")).run(
        c["t"], c["q_cmd"], np.zeros_like(c["q_cmd"]), spec.kp, spec.kd, np.random.default_rng(4))
    np.savez(tmp_path / "real.npz", **c, q=q, qd=qd)


def test_export_of_identified_effects_feeds_the_env_groups(tmp_path):
    """The export half of the loop without a diagnosis (fast): report items with the true extra friction and
    damping -> actuator_override -> JSON -> load -> the env's groups -> a replay that tracks the recording
    better than the training config; an inexpressible effect is listed, not applied."""
    from legged_badminton.sysid.export import actuator_override

    spec = robot_spec("dynaarm")
    _real(tmp_path, spec, 6.0)
    rec = recording.load(tmp_path / "real.npz", spec.joint_names)
    data = sd.prepare(rec, spec, nominal_model(spec, "project"))
    per = lambda a: {spec.joint_names[j]: {"value": float(a[j]), "std": 0.01} for j in (1, 2)}  # noqa: E731
    items = [{"effect": "viscous_damping", "params": {"damping": per(DAMPING)}},
             {"effect": "coulomb_friction", "params": {"friction": per(FRICTION)}},
             {"effect": "actuation_delay", "params": {"delay": {"value": 0.002, "std": 0.0}}}]
    rep = {"recording": "real.npz", "nominal": "project", "verdict": "explained",
           "rmse": {k: {"heldout": {"overall": 1e-3}} for k in ("nominal", "fitted")}}
    ov = actuator_override(items, data, rep)
    assert [x["effect"] for x in ov.not_applied] == ["actuation_delay"]
    (tmp_path / "ov.json").write_text(ov.to_json())
    loaded = load_actuator_override(tmp_path / "ov.json")
    assert set(loaded.values) == {"friction", "joint_damping"} and set(loaded.values["friction"]) == {"SH_FLE", "EL_FLE"}
    groups = {"arm": dynaarm()}
    before, after = _replay_rmse(rec, spec, groups), _replay_rmse(rec, spec, apply_actuator_override(groups, loaded))
    assert after < 0.5 * before, (before, after, loaded.values)


@pytest.mark.slow  # ~130 s on a CPU: the diagnosis half of the loop; python -m pytest --runslow (docs/sysid.md)
def test_exported_config_replays_the_recording_better_than_the_nominal(tmp_path, capsys):
    spec = robot_spec("dynaarm")
    _real(tmp_path, spec, 6.0)
    ov_path = tmp_path / "arm_override.json"
    rc = main(["diagnose", "--real", str(tmp_path / "real.npz"), "--nominal", "project", "--out",
               str(tmp_path / "rep"), "--export-config", str(ov_path), "--generations", "3", "--popsize", "6",
               "--top-k", "2", "--polish-iters", "1"])
    assert rc == 0, capsys.readouterr().err
    ov = load_actuator_override(ov_path)
    assert set(ov.values) & {"friction", "joint_damping", "damping"}, ov.values
    groups = {"arm": dynaarm()}
    tuned = apply_actuator_override(groups, ov)
    rec = recording.load(tmp_path / "real.npz", spec.joint_names)
    before, after = _replay_rmse(rec, spec, groups), _replay_rmse(rec, spec, tuned)
    assert after < 0.7 * before, (before, after, ov.values)
