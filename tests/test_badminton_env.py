"""anymal_badminton on the CPU: shuttles from the pool descend through the true targets at the swing time, the
deployment perception classes run in the loop, the actor sees no critic-only or ground-truth quantity."""

import dataclasses

import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.perception import ShuttleEKF, ShuttlePerceptionPipeline
from legged_badminton.perception.flight import ShuttleFlightModel


def small_badminton_cfg(n=3, **swing):
    spec = get_task("anymal_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs = n
    cfg.domain_rand.push_interval_s = None
    cfg.log_interval = 1
    sh = cfg.commands["shuttle"]
    cfg.commands["shuttle"] = dataclasses.replace(sh, pool=dataclasses.replace(sh.pool, num_trajectories=256))
    cfg.commands["swing"] = dataclasses.replace(cfg.commands["swing"], **swing)
    return cfg


@pytest.fixture(scope="module")
def env():
    e = get_task("anymal_badminton").env_class(small_badminton_cfg(3, standing_ratio=0.0, first_swing_s=(1.6, 1.8)),
                                               device="cpu")
    yield e
    e.close()


def test_shuttle_descends_through_the_true_target_at_the_swing_time_and_is_perceived(env):
    swing, shuttle = env.command("swing"), env.command("shuttle")
    assert env.get_observations()["policy"].shape == (3, 82)
    seen_estimate = torch.zeros(3, dtype=torch.bool)
    swung = 0
    for _ in range(190):
        target, track = swing.cur.pos.clone(), shuttle.cur  # a swing step promotes the next target at its end
        env.step(torch.zeros(3, env.num_actions))
        seen_estimate |= swing.obs_valid
        if bool(swing.swing_event.any()):
            ids = swing.swing_event.nonzero().flatten()
            swung += len(ids)
            assert torch.allclose(swing.swing_target_pos[ids], target[ids])
            # at T the true shuttle is at the interception target, at the swing height (court frame, no translation)
            p = shuttle.pool.lookup(track, swing.time)[0]
            assert torch.allclose(p[ids], target[ids], atol=1e-3)
            h = target[ids, 2] - swing.base_height
            assert bool(((h > 0.9 - 1e-3) & (h < 1.4 + 1e-3)).all())
    assert swung == 3
    assert bool(seen_estimate.any()), "perception never produced a command"


def test_training_and_deployment_share_one_perception_implementation(env):
    perc = env.command("shuttle").perception
    assert type(perc.ekf) is ShuttleEKF
    pipe = ShuttlePerceptionPipeline()
    assert type(pipe.ekf) is ShuttleEKF
    assert isinstance(perc.ekf.flight, ShuttleFlightModel) and isinstance(pipe.ekf.flight, ShuttleFlightModel)


def test_np3o_trains_on_the_arm_current_constraint(tmp_path):
    """One N-P3O iteration on the robot: costs come from the actuator model's current, kappa is logged."""
    from rsl_rl.runners import OnPolicyRunner

    spec = get_task("anymal_badminton")
    e = spec.env_class(small_badminton_cfg(2), device="cpu")
    assert e.costs.shape == (2, 1)
    train = spec.train_cfg()
    train.num_steps_per_env = 4
    runner = OnPolicyRunner(e, train.to_rsl_rl(), str(tmp_path), device="cpu")
    runner.learn(1)
    assert (tmp_path / "model_0.pt").exists()
    ckpt = torch.load(tmp_path / "model_0.pt", weights_only=False)
    assert any("cost" in k for k in ckpt), list(ckpt)


def test_diverged_world_costs_are_dropped():
    """A NaN world must not reach N-P3O's cost storage: its costs are zeroed like its rewards (hinge cost: an
    indicator would turn NaN into 0 by itself)."""
    cfg = small_badminton_cfg(2)
    cfg.constraints["arm_current"].cost_type = "hinge"
    e = get_task("anymal_badminton").env_class(cfg, device="cpu")
    e.joint_qd_all[1, 10] = float("nan")
    _, rew, done, extras = e.step(torch.zeros(2, e.num_actions))
    assert done.tolist() == [False, True]
    assert torch.isfinite(extras["costs"]).all() and torch.isfinite(rew).all()
    assert extras["costs"][1].abs().sum() == 0
