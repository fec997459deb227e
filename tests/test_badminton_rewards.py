"""Every reward term of the badminton task on hand-built states, with exact expected values (supplement formulas and
the table's L2 terms), and the single-step swing rewards firing at T only, in the env."""

import math
from types import SimpleNamespace

import pytest
import torch

from legged_badminton.envs.badminton import rewards as rew
from legged_badminton.envs.base import mdp
from legged_badminton.utils.math import quat_from_yaw


def _swing(event, pos_err=0.0, vel_err=0.0, cos=1.0, active=True):
    n = len(event)
    return SimpleNamespace(swing_event=torch.tensor(event), swing_pos_error=torch.full((n,), pos_err),
                           swing_vel_error=torch.full((n,), vel_err), swing_normal_cos=torch.full((n,), cos),
                           has_target=torch.full((n,), active), cur=SimpleNamespace(active=torch.full((n,), active),
                                                                                     pos=torch.zeros(n, 3)))


def _env(**kw):
    cmds = kw.pop("commands", {})
    env = SimpleNamespace(num_envs=2, dt=0.01, num_actions=3, **kw)
    env.command = lambda name: cmds[name]
    return env


def test_ee_pos_tracking_fires_at_T_only():
    env = _env(commands={"swing": _swing([True, False], pos_err=0.05)})
    r = rew.ee_pos_tracking(env, sigma=0.1)
    assert r.tolist() == pytest.approx([1 / (1 + 0.05 / 0.1), 0.0])


def test_path_distance_forgives_the_miss_along_the_path_within_the_window():
    target = torch.zeros(4, 3)
    pos = torch.tensor([[0.3, 0.05, 0.0], [0.3, 0.05, 0.0], [0.03, 0.04, 0.0], [0.3, 0.05, 0.0]])
    vel = torch.tensor([[-10.0, 0.0, 0.0], [-10.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-5.0, 0.0, 0.0]])
    d = rew.path_distance(target, pos, vel, 0.03)
    # passes 5 cm beside the target 0.03 s after T: only the 5 cm across the path count
    assert d[0].item() == pytest.approx(0.05)
    assert d[2].item() == pytest.approx(0.05)  # parked: the distance at T, as in the paper
    # at 5 m/s the window reaches 0.15 m of the 0.3 m: the closest point is 0.15 m short and 5 cm beside
    assert d[3].item() == pytest.approx(math.hypot(0.15, 0.05))
    # the miss along the path counted in full: the distance at T again (the closest point lies inside the window)
    full = rew.path_distance(target, pos, vel, 0.03, along_weight=1.0)
    assert full[:3].tolist() == pytest.approx(torch.linalg.vector_norm(pos - target, dim=-1)[:3].tolist())
    half = rew.path_distance(target[:1], pos[:1], vel[:1], 0.03, along_weight=0.5)
    assert half.item() == pytest.approx(math.hypot(0.05, 0.15))


def test_ee_pos_tracking_with_a_time_window_scores_the_path_at_T_only():
    swing = _swing([True, False], pos_err=0.3)
    swing.swing_target_pos = torch.zeros(2, 3)
    swing.swing_ee_pos = torch.tensor([[0.3, 0.05, 0.0], [0.0, 0.0, 0.0]])
    swing.swing_ee_vel = torch.tensor([[-10.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    env = _env(commands={"swing": swing})
    assert rew.ee_pos_tracking(env, sigma=0.1, time_window_s=0.03).tolist() == pytest.approx([1 / 1.5, 0.0])
    assert rew.ee_pos_tracking(env, sigma=0.1).tolist() == pytest.approx([1 / 4.0, 0.0])  # the paper's: 0.3 m at T


def test_the_swing_window_task_changes_only_the_position_reward():
    from legged_badminton.envs import get_task
    from legged_badminton.errors import ConfigError
    from legged_badminton.tasks import anymal_badminton_swing_window as sw

    main, var = (get_task(n).env_cfg() for n in ("anymal_badminton", sw.NAME))
    assert var.rewards["ee_pos_tracking"].params == {**main.rewards["ee_pos_tracking"].params,
                                                     "time_window_s": 0.02, "along_weight": 0.0}
    assert {k: t for k, t in var.rewards.items() if k != "ee_pos_tracking"} == \
        {k: t for k, t in main.rewards.items() if k != "ee_pos_tracking"}
    assert get_task(sw.NAME).train_cfg().experiment_name == sw.NAME
    with pytest.raises(ConfigError, match=r"time_window_s: expected > 0 s, got 0.0"):
        sw.with_swing_window(main, window_s=0.0)
    with pytest.raises(ConfigError, match=r"along_weight: expected 0..1, got 2"):
        sw.with_swing_window(main, along_weight=2)


def test_ee_orientation_tracking_is_the_squared_cosine_distance():
    angle = math.radians(60)
    env = _env(commands={"swing": _swing([True, False], cos=math.cos(angle))})
    d = 1 - math.cos(angle)
    assert rew.ee_orientation_tracking(env, sigma=1.0).tolist() == pytest.approx([1 / (1 + d * d), 0.0])
    assert rew.ee_orientation_tracking(env, sigma=0.25).tolist() == pytest.approx([1 / (1 + d * d / 0.25), 0.0])
    env = _env(commands={"swing": _swing([True, True], cos=-1.0)})  # the wrong side of the racket: distance 2
    assert rew.ee_orientation_tracking(env).tolist() == pytest.approx([0.2, 0.2])


def test_ee_swing_velocity_is_squared_velocity_error_over_sigma():
    env = _env(commands={"swing": _swing([False, True], vel_err=3.0)})
    assert rew.ee_swing_velocity(env, sigma=4.0).tolist() == pytest.approx([0.0, 1 / (1 + 9 / 4)])


def test_perception_error_is_dense_and_needs_an_estimate():
    swing = _swing([False, False])
    est = SimpleNamespace(point=torch.tensor([[0.3, 0.4, 0.0], [1.0, 0.0, 0.0]]), valid=torch.tensor([True, False]))
    shuttle = SimpleNamespace(perception=SimpleNamespace(estimate=est))
    env = _env(commands={"swing": swing, "shuttle": shuttle})
    assert rew.perception_error(env).tolist() == pytest.approx([1 / (1 + 0.5), 0.0])
    swing.cur.active = torch.tensor([False, True])  # no target: nothing to perceive
    assert rew.perception_error(env).tolist() == pytest.approx([0.0, 0.0])


def test_face_the_net_is_cos_yaw():
    env = _env(base_quat=quat_from_yaw(torch.tensor([0.0, 2.0])))
    assert rew.face_the_net(env).tolist() == pytest.approx([1.0, math.cos(2.0)], abs=1e-6)


def test_stand_still_only_without_target():
    q0 = torch.zeros(2, 3)
    env = _env(joint_pos=torch.tensor([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]]), default_joint_pos=q0,
               commands={"swing": _swing([False, False])})
    env.command("swing").has_target = torch.tensor([False, True])
    assert rew.stand_still(env, sigma=0.1).tolist() == pytest.approx([math.exp(-0.1 / 0.1), 0.0])


def test_regularization_terms():
    tau = torch.tensor([[1.0, -2.0, 0.0], [0.0, 0.0, 3.0]])
    env = _env(torques=tau, joint_vel=torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -20.0]]),
               last_joint_vel=torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, -19.0]]),
               actions=torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]]), last_actions=torch.zeros(2, 3),
               joint_pos=torch.tensor([[1.2, 0.0, -1.5], [0.0, 0.0, 0.0]]),
               soft_joint_limits=torch.tensor([[-1.0, 1.0]] * 3),
               actuator=SimpleNamespace(effort_limit=torch.tensor([2.0, 2.0, 2.0]),
                                        velocity_limit=torch.tensor([10.0, 10.0, 10.0]),
                                        tau_motor=tau, motor_velocity=lambda v: v),  # no belt: motor = joint
               terminated=torch.tensor([False, True]))
    assert mdp.torques_l2(env).tolist() == pytest.approx([5.0, 9.0])
    assert mdp.joint_acc_l2(env).tolist() == pytest.approx([(1 / 0.01) ** 2, (1 / 0.01) ** 2])
    assert mdp.action_rate_l2(env).tolist() == pytest.approx([0.25, 0.0])
    assert mdp.joint_pos_limits(env).tolist() == pytest.approx([0.2 + 0.5, 0.0])
    # |tau| above 0.9 x 2 N m: 0.2 (joint 2 of env 0) and 1.2 (joint 3 of env 1)
    assert mdp.joint_torque_limits(env, soft_ratio=0.9).tolist() == pytest.approx([0.2, 1.2])
    # |qd| above 0.9 x 10 rad/s: 11 (env 1)
    assert mdp.joint_vel_limits(env, soft_ratio=0.9).tolist() == pytest.approx([0.0, 11.0])
    assert mdp.termination(env).tolist() == [0.0, 1.0]


def test_impact_is_squared_vertical_link_acceleration():
    body_qd = torch.zeros(2, 3, 6)
    body_qd[0, 1, 2] = -0.5  # env 0, link 1 lands: v_z from 0 to -0.5 m/s in one step
    body_qd[1, 2, 2] = 0.2
    env = _env(body_qd=body_qd, last_body_vel_z=torch.zeros(2, 3))
    env.body_indices = lambda pats, field: [1] if pats == ("LF_SHANK",) else [0, 1, 2]
    assert mdp.link_z_acc_l2(env).tolist() == pytest.approx([50.0 ** 2, 20.0 ** 2])
    assert mdp.link_z_acc_l2(env, bodies=["LF_SHANK"]).tolist() == pytest.approx([50.0 ** 2, 0.0])


def test_collision_counts_probe_points():
    env = _env()
    env.probe_contacts = lambda key: torch.tensor([2.0, 0.0]) if key == "penalized" else torch.zeros(2)
    assert mdp.collision(env).tolist() == [2.0, 0.0]


@pytest.mark.parametrize("window", [0.0, 0.03], ids=["paper", "swing_window"])
def test_swing_rewards_fire_once_per_swing_in_the_env(window):
    """In the real env: ee_pos/orientation/velocity contribute weight x dt x the formula at the swing step only,
    computed from the racket's state at that step (with a time window: the position term over the racket's path,
    anymal_badminton_swing_window's reward)."""
    from test_badminton_env import small_badminton_cfg

    from legged_badminton.envs import get_task
    from legged_badminton.envs.badminton.swing_command import racket_normal

    from legged_badminton.tasks.anymal_badminton_swing_window import with_swing_window

    cfg = small_badminton_cfg(2, standing_ratio=0.0, first_swing_s=(0.3, 0.3), swing_interval_s=(0.2, 0.2))
    if window:
        with_swing_window(cfg, window)
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    swing, w = env.command("swing"), {k: t.weight * env.dt for k, t in env.reward_terms.items()}
    events = 0
    for step in range(1, 60):
        before = {k: env.episode_sums[k].clone() for k in ("ee_pos_tracking", "ee_orientation_tracking",
                                                           "ee_swing_velocity")}
        target = (swing.cur.pos.clone(), swing.cur.vel.clone(), swing.cur.normal.clone())
        env.step(torch.zeros(2, env.num_actions))
        inc = {k: env.episode_sums[k] - v for k, v in before.items()}
        ev = swing.swing_event
        if not ev.any():
            assert all(float(x.abs().max()) == 0 for x in inc.values()), step
            continue
        events += int(ev.sum())
        assert step in (30, 50)  # first swing at 0.3 s, the next 0.2 s later
        p_err = (rew.path_distance(target[0], env.ee_pos_w, env.ee_vel_w, window) if window
                 else (env.ee_pos_w - target[0]).norm(dim=-1))
        v_err = (env.ee_vel_w - target[1]).norm(dim=-1)
        d = 1 - (racket_normal(env) * target[2]).sum(-1)
        torch.testing.assert_close(inc["ee_pos_tracking"], w["ee_pos_tracking"] * ev / (1 + p_err / 0.1))
        sigma_v = cfg.rewards["ee_swing_velocity"].params["sigma"]
        torch.testing.assert_close(inc["ee_swing_velocity"], w["ee_swing_velocity"] * ev / (1 + v_err ** 2 / sigma_v))
        torch.testing.assert_close(inc["ee_orientation_tracking"], w["ee_orientation_tracking"] * ev / (1 + d ** 2))
    assert events == 4
