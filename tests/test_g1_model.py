"""Unitree G1 23-DoF + racket (resources/robots/g1): loads in Newton with the documented joints, mass within 5 % of the
figure, valid inertias, racket/sweet spot/camera present, the unitree_rl_gym motor model is a plain torque clip, and
the robot stands for 2 s under its default PD on flat ground in the project's env."""

import math
import re

import numpy as np
import pytest
import torch
import warp as wp

import newton
from legged_badminton.actuators import ActuatorModel, resolve_actuators
from legged_badminton.assets import robot_path
from legged_badminton.errors import ConfigError
from legged_badminton.robots import g1
from legged_badminton.robots.validation import check_contact_bodies_have_primitives

# resources/robots/g1/FIGURES.md table 2: sum of the vendor's link masses (rev 1.0, 23 DoF) 32.107 kg + racket 0.090 kg
FIGURE_MASS = 32.107 + 0.090


def _load(collapse: bool):
    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    b.add_mjcf(str(robot_path(g1.ASSET)), enable_self_collisions=False, collapse_fixed_joints=collapse)
    return b


def _short(labels):
    return [lbl.rsplit("/", 1)[-1] for lbl in labels]


@pytest.fixture(scope="module")
def builder():
    return _load(collapse=False)


def test_joints_are_23_revolute_in_the_documented_order(builder):
    types = list(builder.joint_type)
    names = [n for n, t in zip(_short(builder.joint_label), types) if t == newton.JointType.REVOLUTE]
    assert names == g1.JOINT_NAMES and len(names) == 23
    assert types.count(newton.JointType.FREE) == 1 and types[0] == newton.JointType.FREE
    # free joint (6) + 23 hinges; the racket is welded (fixed joint, no DoF)
    assert builder.joint_dof_count == 6 + 23
    # left/right mirror: roll and yaw ranges swap sign, pitch ranges are equal
    dof_names = names  # the hinge DoFs follow the free joint's 6, in joint order
    lower = np.array(builder.joint_limit_lower[6:])
    upper = np.array(builder.joint_limit_upper[6:])
    for i, n in enumerate(dof_names):
        if n.startswith("left_"):
            j = dof_names.index("right_" + n[5:])
            if "roll" in n or "yaw" in n:
                assert (lower[j], upper[j]) == pytest.approx((-upper[i], -lower[i]))
            else:
                assert (lower[j], upper[j]) == pytest.approx((lower[i], upper[i]))
    assert (lower[dof_names.index("left_hip_roll_joint")], upper[dof_names.index("left_hip_roll_joint")]) == \
        pytest.approx((-0.5236, 2.9671))


def test_mass_within_5_percent_and_inertias_valid(builder):
    assert sum(builder.body_mass) == pytest.approx(FIGURE_MASS, rel=0.05)
    assert sum(builder.body_mass) == pytest.approx(FIGURE_MASS, abs=1e-3)  # authored exactly from the figures
    for inertia in builder.body_inertia:
        ev = np.linalg.eigvalsh(np.array(inertia, dtype=np.float64).reshape(3, 3))
        assert ev.min() > 0 and ev.max() <= ev.sum() - ev.max() + 1e-9


def test_racket_sites_and_camera():
    for collapse in (False, True):
        b = _load(collapse)
        bodies, shapes = _short(b.body_label), _short(b.shape_label)
        body_of = {s: bodies[b.shape_body[i]] for i, s in enumerate(shapes)}
        hand = "right_wrist_roll_rubber_hand"
        # the racket is in the right hand: its own (welded) body, merged into the hand when fixed joints collapse
        for site in ("sweet_spot", "racket_tip"):
            assert body_of[site] == ("racket" if not collapse else hand)
        assert body_of["camera"] == "torso_link"
        assert body_of["racket_head"] == body_of["sweet_spot"]
    b = _load(False)
    bodies = _short(b.body_label)
    parent = {bodies[b.joint_child[j]]: bodies[b.joint_parent[j]] for j in range(b.joint_count) if b.joint_parent[j] >= 0}
    assert parent["racket"] == "right_wrist_roll_rubber_hand"


def test_robot_cfg_matches_the_model():
    b = _load(collapse=True)  # as the env loads it
    cfg = g1.robot_cfg()
    resolved = resolve_actuators(cfg.actuators, g1.JOINT_NAMES)  # every joint in exactly one group
    assert resolved.tau_lim[g1.JOINT_NAMES.index("left_knee_joint")] == 139.0
    assert np.all(np.isinf(resolved.tau_sat)) and np.all(np.isinf(resolved.omega_lim))
    check_contact_bodies_have_primitives(b, cfg)
    shapes = _short(b.shape_label)
    feet = [s for s in shapes if any(re.fullmatch(p, s) for p in cfg.terrain_collision_shapes)]
    assert len(feet) == 8 and all(b.shape_type[shapes.index(s)] == newton.GeoType.SPHERE for s in feet)
    assert cfg.base_body in _short(b.body_label)
    # a fresh config every call
    assert g1.robot_cfg() is not cfg and g1.robot_cfg().actuators["knee"] is not cfg.actuators["knee"]


def test_gain_sets():
    rl = g1.robot_cfg("unitree_rl_gym").actuators
    assert (rl["hip_pitch"].stiffness, rl["knee"].stiffness, rl["ankle_pitch"].stiffness) == (100.0, 150.0, 40.0)
    assert (rl["knee"].damping, rl["waist_yaw"].stiffness, rl["wrist_roll"].damping) == (4.0, 300.0, 1.0)
    st = g1.robot_cfg().actuators
    assert (st["hip_pitch"].stiffness, st["knee"].stiffness, st["ankle_pitch"].stiffness) == (200.0, 300.0, 200.0)
    assert st["ankle_roll"].stiffness == rl["ankle_roll"].stiffness  # the lateral gains stay unitree_rl_gym's
    with pytest.raises(ConfigError, match="g1 gains"):
        g1.robot_cfg("stiff")


def test_motor_model_is_pd_with_a_plain_torque_clip():
    """unitree_rl_gym: tau = clip(Kp e - Kd qd, +-effort). Above the joints' speed figures a DC-motor law would give no
    drive torque; this one still gives the full effort, and within the limit it is the exact PD."""
    cfg = g1.robot_cfg()
    r = resolve_actuators(cfg.actuators, g1.JOINT_NAMES)
    n = len(g1.JOINT_NAMES)
    model = ActuatorModel(r, list(range(n)), list(range(n)), n, n, num_worlds=1, device="cpu")

    class _State:
        pass

    def torques(err, vel):
        st, ctl = _State(), _State()
        st.joint_q = wp.zeros(n, dtype=float, device="cpu")
        st.joint_qd = wp.array(np.full(n, vel, dtype=np.float32), device="cpu")
        ctl.joint_f = wp.zeros(n, dtype=float, device="cpu")
        model.target.copy_(torch.full((1, n), err))
        model.compute(st, ctl, 0, 1)
        return ctl.joint_f.numpy()

    assert torques(5.0, 40.0) == pytest.approx(r.tau_lim)  # 40 rad/s: beyond every joint's speed figure
    assert torques(-5.0, -40.0) == pytest.approx(-r.tau_lim)
    assert torques(0.01, 0.5) == pytest.approx(r.kp * 0.01 - r.kd * 0.5, rel=1e-5)


def test_stands_two_seconds_under_default_pd():
    """Flat ground, zero actions, no randomization: upright at the standing height after 2 s (measured: pelvis 0.778 m,
    tilt < 1 deg). With unitree_rl_gym's gains (g1.robot_cfg("unitree_rl_gym")) it falls within ~1.7 s."""
    from legged_badminton.envs.base import mdp
    from legged_badminton.envs.base.config import DomainRandCfg, EnvCfg, ObsGroupCfg, ObsTermCfg, TerrainCfg
    from legged_badminton.envs.base.legged_env import LeggedEnv

    cfg = EnvCfg(
        num_envs=1, episode_length_s=5.0, robot=g1.robot_cfg(),
        observations={"policy": ObsGroupCfg(terms={"projected_gravity": ObsTermCfg(mdp.projected_gravity),
                                                   "joint_pos": ObsTermCfg(mdp.joint_pos_rel)})},
        rewards={}, terrain=TerrainCfg(max_height_diff=0.0),
        domain_rand=DomainRandCfg(friction_range=None, added_base_mass_range=None, push_interval_s=None))
    cfg.robot.reset_joint_pos_noise = 0.0
    env = LeggedEnv(cfg, device="cpu")
    assert env.joint_names == g1.JOINT_NAMES
    assert len(env.terrain_collision_shapes) == 8
    ee0 = env.ee_pos_w.clone()
    max_tilt = 0.0
    for _ in range(int(round(2.0 / env.dt))):
        _, _, done, _ = env.step(torch.zeros(1, env.num_actions))
        assert not bool(done[0])
        max_tilt = max(max_tilt, math.degrees(math.acos(min(1.0, -float(env.projected_gravity[0, 2])))))
    h = float(env.base_pos[0, 2])
    assert 0.76 < h < 0.79  # standing height 0.780 m (FIGURES.md table 3); the PD sags a few mm
    assert max_tilt < 3.0  # degrees, over the whole 2 s
    assert float(env.base_lin_vel.norm()) < 0.05 and float(env.base_ang_vel.norm()) < 0.1
    assert float((env.joint_pos - env.default_joint_pos).abs().max()) < 0.1  # holds its pose, racket included
    assert float((env.ee_pos_w - ee0).norm()) < 0.05


def _max_explicit_damping_eig(gains: str, dt: float = 0.005, poses: int = 200) -> float:
    """max over random joint poses of dt * eig(M^-1 Kd): the explicit PD's damping is stable only below 2."""
    import mujoco

    cfg = g1.robot_cfg(gains)
    r = resolve_actuators(cfg.actuators, g1.JOINT_NAMES)
    m = mujoco.MjModel.from_xml_path(str(robot_path(g1.ASSET)))
    names = [m.joint(i).name for i in range(1, m.njnt)]
    assert names == g1.JOINT_NAMES
    m.dof_armature[6:] = r.armature  # the actuator config writes the armature into the joints (as the env does)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    worst = 0.0
    for k in range(poses):
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        d.qpos[7:] = rng.uniform(lo, hi) if k else 0.0
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        Minv = np.linalg.inv(M)[6:, 6:]  # floating base free: the worst case (in the air)
        worst = max(worst, float(np.linalg.eigvals(Minv @ np.diag(r.kd)).real.max()) * dt)
    return worst


def test_default_gains_are_stable_for_the_explicit_pd_at_5_ms():
    assert _max_explicit_damping_eig("standing") < 1.5
    assert _max_explicit_damping_eig("unitree_rl_gym") > 2.0  # why the arm damping was lowered
