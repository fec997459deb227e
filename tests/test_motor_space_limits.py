"""The torque- and velocity-limit penalties compare motor-space quantities with the motors' limits, on hand-built
states of the real ANYmal-D legs + DynaArm actuator model (belt SH_FLE -> EL_FLE, ratio 1): exact expected values.

soft_ratio 0.75 keeps every number exact in float32: soft limits 30 N m (arm), 60 N m (legs), 12.75 rad/s (arm)."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
import warp as wp

from legged_badminton.actuators import ActuatorModel, anydrive_legs, dynaarm, resolve_actuators
from legged_badminton.envs.base import mdp

LEGS = [f"{leg}_{j}" for leg in ("LF", "RF", "LH", "RH") for j in ("HAA", "HFE", "KFE")]
ARM = ["SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2"]
NAMES = LEGS + ARM
SH, EL = NAMES.index("SH_FLE"), NAMES.index("EL_FLE")
R = 0.75


def _actuator(groups=None, names=NAMES, worlds=1):
    res = resolve_actuators(groups or {"legs": anydrive_legs(), "arm": dynaarm()}, names)
    n = len(names)
    return ActuatorModel(res, list(range(n)), list(range(n)), n, n, worlds, "cpu")


def _step(act, q, qd, target):
    """One kernel launch on world 0 (joint coordinates == dofs); returns the env-like view the penalties read."""
    n = act.num_actuators
    state = SimpleNamespace(joint_q=wp.array(np.asarray(q, np.float32), device="cpu"),
                            joint_qd=wp.array(np.asarray(qd, np.float32), device="cpu"))
    control = SimpleNamespace(joint_f=wp.zeros(n, dtype=wp.float32, device="cpu"))
    act.target[0] = torch.as_tensor(target, dtype=torch.float32)
    act.compute(state, control, 0, 1)
    return SimpleNamespace(actuator=act, torques=act.tau_joint, joint_vel=torch.as_tensor(qd, dtype=torch.float32)[None])


def _joint_space_torque_penalty(env, soft_ratio):  # the old (joint-space) formula, for comparison
    return torch.sum((env.torques.abs() - soft_ratio * env.actuator.effort_limit).clamp(min=0), dim=1)


def _joint_space_vel_penalty(env, soft_ratio):
    return torch.sum((env.joint_vel.abs() - soft_ratio * env.actuator.velocity_limit).clamp(min=0), dim=1)


def _arm_target(sh, el):
    t = np.zeros(len(NAMES))
    t[SH], t[EL] = sh, el
    return t


def test_shoulder_joint_over_the_limit_with_both_motors_within():
    # q = qd = 0; Kp 200: shoulder motor 200 * 0.125 = 25, elbow motor 200 * (0 + 0.125) = 25 (its error includes
    # the shoulder's); the shoulder joint carries 25 + 25 = 50 N m > 30, both motors 25 < 30
    env = _step(_actuator(), np.zeros(18), np.zeros(18), _arm_target(0.125, 0.0))
    assert env.actuator.tau_motor[0, [SH, EL]].tolist() == [25.0, 25.0]
    assert env.torques[0, [SH, EL]].tolist() == [50.0, 25.0]
    assert _joint_space_torque_penalty(env, R).tolist() == [20.0]  # the old penalty fired on a legal state
    assert mdp.joint_torque_limits(env, soft_ratio=R).tolist() == [0.0]


def test_shoulder_motor_over_the_limit_with_the_joint_within():
    # shoulder motor 200 * 0.1875 = 37.5; elbow motor 200 * (-0.328125 + 0.1875) = -28.125: the shoulder joint
    # carries 9.375 N m (within), its motor 37.5 > 30 (penalty 7.5), the elbow joint = its motor (within)
    env = _step(_actuator(), np.zeros(18), np.zeros(18), _arm_target(0.1875, -0.328125))
    assert env.actuator.tau_motor[0, [SH, EL]].tolist() == [37.5, -28.125]
    assert env.torques[0, [SH, EL]].tolist() == [9.375, -28.125]
    assert _joint_space_torque_penalty(env, R).tolist() == [0.0]  # the old penalty missed it
    assert mdp.joint_torque_limits(env, soft_ratio=R).tolist() == [7.5]
    assert mdp.joint_torque_limits(env).tolist() == [pytest.approx(37.5 - 0.9 * 40.0, abs=1e-5)]  # default 0.9


def test_elbow_motor_speed_is_elbow_plus_shoulder_joint_speed():
    act = _actuator()
    qd = np.zeros(18)
    # (a) joints within 12.75 rad/s (SH 10, EL 5), the elbow motor at 15: motor-space penalty 2.25, old 0
    qd[SH], qd[EL] = 10.0, 5.0
    env = SimpleNamespace(actuator=act, joint_vel=torch.as_tensor(qd, dtype=torch.float32)[None])
    assert mdp.motor_vel(env)[0, [SH, EL]].tolist() == [10.0, 15.0]
    assert _joint_space_vel_penalty(env, R).tolist() == [0.0]
    assert mdp.joint_vel_limits(env, soft_ratio=R).tolist() == [2.25]
    # (b) the elbow joint at 14 rad/s against a shoulder at -10: its motor turns at 4, within; old penalty 1.25
    qd[SH], qd[EL] = -10.0, 14.0
    env = SimpleNamespace(actuator=act, joint_vel=torch.as_tensor(qd, dtype=torch.float32)[None])
    assert mdp.motor_vel(env)[0, [SH, EL]].tolist() == [-10.0, 4.0]
    assert _joint_space_vel_penalty(env, R).tolist() == [1.25]
    assert mdp.joint_vel_limits(env, soft_ratio=R).tolist() == [0.0]


def test_motor_velocity_is_what_the_kernel_clips_with():
    rng = np.random.default_rng(0)
    q, qd, tgt = rng.normal(0, 0.3, 18), rng.normal(0, 4.0, 18), rng.normal(0, 0.3, 18)
    env = _step(_actuator(), q, qd, tgt)
    torch.testing.assert_close(env.actuator.motor_velocity(env.joint_vel), env.actuator.omega_motor, rtol=0, atol=0)


def test_legs_and_beltless_robots_unchanged():
    rng = np.random.default_rng(1)
    act = _actuator(worlds=1)
    q, qd, tgt = rng.normal(0, 0.5, 18), rng.normal(0, 8.0, 18), rng.normal(0, 0.5, 18)
    qd[12:], tgt[12:] = 0.0, 0.0  # the arm idle: the sums are the legs' alone
    q[12:] = 0.0
    env = _step(act, q, qd, tgt)
    assert _joint_space_torque_penalty(env, R).item() > 0 and _joint_space_vel_penalty(env, R).item() > 0
    assert torch.equal(mdp.joint_torque_limits(env, soft_ratio=R), _joint_space_torque_penalty(env, R))
    assert torch.equal(mdp.joint_vel_limits(env, soft_ratio=R), _joint_space_vel_penalty(env, R))
    # per joint, with the arm moving too: every leg column is the joint-space value bit for bit (NaN included)
    v = torch.as_tensor(rng.normal(0, 8.0, (5, 18)), dtype=torch.float32)
    v[0, SH] = torch.nan
    assert torch.equal(act.motor_velocity(v)[:, :12], v[:, :12])
    q[12:], qd[12:], tgt[12:] = rng.normal(0, 0.3, 6), rng.normal(0, 4.0, 6), rng.normal(0, 0.3, 6)
    env = _step(act, q, qd, tgt)
    assert torch.equal(env.actuator.tau_motor[:, :12], env.torques[:, :12])
    # a robot without a belt (the G1's kind: legs only here): motor space is joint space
    legs = _actuator({"legs": anydrive_legs()}, LEGS)
    assert not legs.belt_driven.any() and torch.equal(legs.motor_velocity(v[:, :12]), v[:, :12])
