"""Actuator model on hand-computed cases: PD, DC-motor torque-speed law, belt transmission, current formula."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
import warp as wp

from legged_badminton.actuators import (
    ActuatorGroupCfg,
    ActuatorModel,
    BeltTransmissionCfg,
    CurrentModelCfg,
    anydrive_legs,
    dynaarm,
    resolve_actuators,
)
from legged_badminton.errors import ConfigError

ARM = ["SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2"]


def _run(groups, names, q, qd, target, substeps=1):
    """One world; joint coordinates == dofs (fixed base)."""
    res = resolve_actuators(groups, names)
    n = len(names)
    act = ActuatorModel(res, list(range(n)), list(range(n)), n, n, 1, "cpu")
    state = SimpleNamespace(joint_q=wp.array(np.asarray(q, np.float32), device="cpu"),
                            joint_qd=wp.array(np.asarray(qd, np.float32), device="cpu"))
    control = SimpleNamespace(joint_f=wp.zeros(n, dtype=wp.float32, device="cpu"))
    act.target[0] = torch.as_tensor(target, dtype=torch.float32)
    for k in range(substeps):
        act.compute(state, control, k, substeps)
    return act, control.joint_f.numpy()


def test_pd_torque_and_limits():
    g = {"j": ActuatorGroupCfg(joint_names=["a", "b", "c"], stiffness=100.0, damping=2.0, effort_limit=80.0,
                               saturation_effort=120.0, velocity_limit=7.5)}
    # a: plain PD 100*0.1 - 2*1 = 8; b: 100*2 = 200 -> clipped at tau_lim 80; c: at omega=5 rad/s driving forward
    # the torque-speed law allows at most 120*(1-5/7.5) = 40 N m
    act, f = _run(g, ["a", "b", "c"], q=[0, 0, 0], qd=[1.0, 0.0, 5.0], target=[0.1, 2.0, 1.0])
    np.testing.assert_allclose(f, [8.0, 80.0, 40.0], rtol=1e-5)
    # braking against the motion is allowed up to the effort limit: omega=5, commanded strongly negative
    act, f = _run(g, ["a", "b", "c"], q=[0, 0, 0], qd=[0, 0, 5.0], target=[0, 0, -3.0])
    np.testing.assert_allclose(f[2], -80.0, rtol=1e-5)  # tau_sat(-1-5/7.5) = -200 -> limited to -80
    # beyond the no-load speed the motor cannot drive forward at all
    act, f = _run(g, ["a", "b", "c"], q=[0, 0, 0], qd=[0, 0, 9.0], target=[0, 0, 1.0])
    assert f[2] == pytest.approx(0.0, abs=1e-6)


def test_belt_transmission_equations():
    g = {"arm": ActuatorGroupCfg(joint_names=["SH", "EL"], stiffness={"SH": 10.0, "EL": 20.0}, damping=1.0,
                                 effort_limit=1e3, saturation_effort=1e4, velocity_limit=1e3,
                                 belt=BeltTransmissionCfg(driver="SH", driven="EL", ratio=1.0))}
    q, qd, tgt = [0.1, 0.2], [0.5, -0.25], [0.3, 0.0]
    act, f = _run(g, ["SH", "EL"], q, qd, tgt)
    tau_sh_m = 10.0 * (0.3 - 0.1) - 1.0 * 0.5  # 1.5
    err_el_m = (0.0 - 0.2) + (0.3 - 0.1)  # elbow motor error = elbow joint error + shoulder joint error = 0
    vel_el_m = -0.25 + 0.5
    tau_el_m = 20.0 * err_el_m - 1.0 * vel_el_m  # -0.25
    np.testing.assert_allclose(act.tau_motor[0].numpy(), [tau_sh_m, tau_el_m], atol=1e-6)
    np.testing.assert_allclose(act.omega_motor[0].numpy(), [0.5, vel_el_m], atol=1e-6)
    # serial torques: shoulder gets its own motor torque + the elbow motor torque
    np.testing.assert_allclose(f, [tau_sh_m + tau_el_m, tau_el_m], atol=1e-6)


def test_current_formula_and_substep_mean():
    g = {"arm": ActuatorGroupCfg(joint_names=["a", "b"], stiffness=10.0, damping=0.0, effort_limit=1e3,
                                 saturation_effort=1e4, velocity_limit=1e3,
                                 current=CurrentModelCfg(motor_constant={"a": 2.0, "b": 4.0}, voltage=48.0))}
    act, f = _run(g, ["a", "b"], q=[0, 0], qd=[3.0, -1.0], target=[1.0, -2.0], substeps=4)
    tau = np.array([10.0, -20.0])
    omega = np.array([3.0, -1.0])
    expected = np.sum((tau / np.array([2.0, 4.0])) ** 2) / 48.0 + np.sum(tau * omega) / 48.0
    # identical substeps: the mean over 4 substeps equals one substep's current
    assert act.current[0].item() == pytest.approx(expected, rel=1e-5)


def test_default_groups_cover_the_robot():
    legs = [f"{l}_{j}" for l in ("LF", "RF", "LH", "RH") for j in ("HAA", "HFE", "KFE")]
    res = resolve_actuators({"legs": anydrive_legs(), "arm": dynaarm()}, legs + ARM)
    assert res.belt_driver[legs.index("LF_HAA")] == -1
    assert res.belt_driver[12 + ARM.index("EL_FLE")] == 12 + ARM.index("SH_FLE")
    assert res.current_mask[:12].sum() == 0 and res.current_mask[12:].sum() == 6


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match=r"actuators.arm.stiffness: pattern 'ELBOW' names no joint"):
        resolve_actuators({"arm": ActuatorGroupCfg(joint_names=ARM, stiffness={"ELBOW": 1.0})}, ARM)
    with pytest.raises(ConfigError, match="driven by no actuator group"):
        resolve_actuators({"arm": ActuatorGroupCfg(joint_names=ARM[:3])}, ARM)
    with pytest.raises(ConfigError, match="belt.driven"):
        resolve_actuators({"arm": ActuatorGroupCfg(joint_names=ARM[:2], belt=BeltTransmissionCfg())}, ARM[:2])
    with pytest.raises(ConfigError, match="voltage"):
        CurrentModelCfg(voltage=0.0)
