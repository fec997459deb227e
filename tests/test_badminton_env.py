"""anymal_badminton: shuttles from the pool pass through the swing target at the swing time; the deployment
perception classes (the same EKF, flight model and interception code) run inside the training env."""

import torch

from legged_badminton.envs import get_task
from legged_badminton.perception import ShuttleEKF, ShuttlePerceptionPipeline
from legged_badminton.perception.flight import ShuttleFlightModel


def _env(n=3):
    spec = get_task("anymal_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs = n
    cfg.domain_rand.push_interval_s = None
    cfg.task["standing_ratio"] = 0.0
    cfg.task["pool_size"] = 256
    cfg.task["swing_time"] = (1.2, 1.3)  # long enough for the shuttle to fly into view, short for the test
    return spec.env_class(cfg, device="cpu")


def test_shuttle_reaches_target_at_swing_time_and_is_perceived():
    env = _env()
    assert env.get_observations()["policy"].shape == (3, 76)
    seen_estimate = torch.zeros(3, dtype=torch.bool)
    for _ in range(140):
        target_before = env.target_pos_w.clone()  # a swing step re-commands the next target at its end
        env.step(torch.zeros(3, env.num_actions))
        seen_estimate |= env.est_valid
        if bool(env.swing_event.any()):
            ids = env.swing_event.nonzero().flatten()
            # at the swing step the (true) shuttle is at the interception target, within one control step of flight
            gap = torch.norm(env.shuttle_pos_w[ids] - target_before[ids], dim=-1)
            speed = torch.norm(env.shuttle_vel_w[ids], dim=-1)
            assert torch.all(gap <= speed * env.dt + 1e-3), (gap, speed)
    assert bool(seen_estimate.any()), "perception never produced an interception estimate"
    err = torch.norm(env.est_intercept_w - env.target_pos_w, dim=-1)[env.est_valid]
    assert torch.all(torch.isfinite(err))


def test_training_and_deployment_share_one_perception_implementation():
    env = _env(1)
    assert type(env.perception.ekf) is ShuttleEKF
    pipe = ShuttlePerceptionPipeline()
    assert type(pipe.ekf) is ShuttleEKF
    assert isinstance(env.perception.ekf.flight, ShuttleFlightModel) and isinstance(pipe.ekf.flight, ShuttleFlightModel)
    # "auto": the compiled EKF step on CUDA only; on the CPU the filter runs eagerly
    assert env.perception_compiled is False and env.perception.ekf._core_fn == env.perception.ekf._core


def test_perception_compile_option_is_checked():
    import pytest

    from legged_badminton.errors import ConfigError

    spec = get_task("anymal_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs = 1
    cfg.task["perception_compile"] = "yes"
    with pytest.raises(ConfigError, match=r"env.task.perception_compile: expected 'auto', True or False, got 'yes'"):
        spec.env_class(cfg, device="cpu")


def test_np3o_trains_on_the_arm_current_constraint(tmp_path):
    """One N-P3O iteration on the robot: costs come from the actuator model's current, kappa is logged."""
    from rsl_rl.runners import OnPolicyRunner

    spec = get_task("anymal_badminton")
    env = _env(2)
    assert env.costs.shape == (2, 1)
    train = spec.train_cfg()
    train.num_steps_per_env = 4
    runner = OnPolicyRunner(env, train.to_rsl_rl(), str(tmp_path), device="cpu")
    runner.learn(1)
    assert (tmp_path / "model_0.pt").exists()
    ckpt = torch.load(tmp_path / "model_0.pt", weights_only=False)
    assert any("cost" in k for k in ckpt), list(ckpt)


def test_diverged_world_costs_are_dropped():
    """A NaN world must not reach N-P3O's cost storage: its costs are zeroed like its rewards (hinge cost: an
    indicator would turn NaN into 0 by itself)."""
    spec = get_task("anymal_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs, cfg.domain_rand.push_interval_s, cfg.task["pool_size"] = 2, None, 256
    cfg.constraints["arm_current"].cost_type = "hinge"
    env = spec.env_class(cfg, device="cpu")
    env.joint_qd_all[1, 10] = float("nan")
    _, rew, done, extras = env.step(torch.zeros(2, env.num_actions))
    assert done.tolist() == [False, True]
    assert torch.isfinite(extras["costs"]).all() and torch.isfinite(rew).all()
    assert extras["costs"][1].abs().sum() == 0
