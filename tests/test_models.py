"""Robot descriptions load in Newton with the right joints, masses within 5 % of the figures, and the full robot
stands under its default PD."""

import numpy as np
import pytest
import torch

import newton
from legged_badminton.assets import robot_path
from legged_badminton.errors import ConfigError

LEGS = [f"{l}_{j}" for l in ("LF", "RF", "LH", "RH") for j in ("HAA", "HFE", "KFE")]
ARM = ["SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2"]
# robot_figures.md: ANYmal-D without payload 51.54 kg; DynaArm (baracuda12, no covers) 10.25 kg; racket 90 g
FIGURE_MASS = {"anymal_d": 51.54, "dynaarm": 10.25 + 0.090, "racket": 0.090,
               "anymal_d_dynaarm": 51.54 + 10.25 + 0.090}


def _load(name):
    b = newton.ModelBuilder()
    # no collapsing: a fixed base welded to the world would vanish into it, and its mass with it
    b.add_mjcf(str(robot_path(name)), collapse_fixed_joints=False)
    names = [lbl.rsplit("/", 1)[-1] for lbl, t in zip(b.joint_label, b.joint_type) if t == newton.JointType.REVOLUTE]
    return b, names


@pytest.mark.parametrize("name,joints,floating", [
    ("anymal_d", LEGS, True), ("dynaarm", ARM, False), ("anymal_d_dynaarm", LEGS + ARM, True)])
def test_model_joints_and_mass(name, joints, floating):
    b, names = _load(name)
    assert names == joints
    assert b.joint_dof_count == len(joints) + (6 if floating else 0)
    assert (newton.JointType.FREE in list(b.joint_type)) == floating
    assert sum(b.body_mass) == pytest.approx(FIGURE_MASS[name], rel=0.05)
    # valid inertias: positive definite, triangle inequality
    for inertia in b.body_inertia:
        ev = np.linalg.eigvalsh(np.array(inertia, dtype=np.float64).reshape(3, 3))
        assert ev.min() > 0 and ev.max() <= ev.sum() - ev.max() + 1e-9


def test_racket_and_frames():
    b, _ = _load("racket")
    assert sum(b.body_mass) == pytest.approx(0.090, rel=0.05)
    b, _ = _load("anymal_d_dynaarm")
    shapes = [lbl.rsplit("/", 1)[-1] for lbl in b.shape_label]
    for site in ("sweet_spot", "racket_tip", "flange", "camera", "imu"):
        assert site in shapes


def test_unknown_robot_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown robot 'no_such_robot'"):
        robot_path("no_such_robot")


def test_full_robot_stands_two_seconds():
    """Default PD, flat ground, zero actions: upright at about nominal height after 2 s."""
    from legged_badminton.envs import get_task

    cfg = get_task("anymal_reach").env_cfg()
    cfg.num_envs = 1
    cfg.terrain.max_height_diff = 0.0
    cfg.domain_rand.push_interval_s = None
    cfg.domain_rand.friction_range = None
    cfg.domain_rand.added_base_mass_range = None
    cfg.robot.reset_joint_pos_noise = 0.0
    cfg.episode_length_s = 5.0
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    for _ in range(int(2.0 / env.dt)):
        _, _, done, _ = env.step(torch.zeros(1, env.num_actions))
        assert not bool(done[0])
    assert 0.45 < float(env.base_pos[0, 2]) < 0.62  # derived nominal 0.589 m; the PD sags a few cm
    assert float(env.projected_gravity[0, 2]) < -0.99  # upright
    assert float(env.base_lin_vel.norm()) < 0.05
