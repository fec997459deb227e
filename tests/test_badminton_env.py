"""anymal_badminton on the CPU: shuttles from the pool descend through the true targets at the swing time, the
deployment perception classes run in the loop, the actor sees no critic-only or ground-truth quantity."""

import dataclasses
import math

import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.badminton.config import STANDING_AFTER_LAST_SWING_S, with_trajectory_pool
from legged_badminton.perception import ShuttleEKF, ShuttlePerceptionPipeline
from legged_badminton.perception.flight import ShuttleFlightModel


def small_badminton_cfg(n=3, **swing):
    spec = get_task("anymal_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs = n
    cfg.domain_rand.push_interval_s = None
    cfg.log_interval = 1
    with_trajectory_pool(cfg, 256)
    cfg.commands["swing"] = dataclasses.replace(cfg.commands["swing"], **swing)
    if swing:  # the episode still fits the schedule (as badminton_env_cfg sizes it)
        cfg.episode_length_s = math.ceil(cfg.commands["swing"].last_swing_s() + STANDING_AFTER_LAST_SWING_S)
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
        # a swing step promotes the next target at its end (in place: keep copies)
        target, track = swing.cur.pos.clone(), shuttle.cur.clone()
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


def test_badminton_stages_trace_without_graph_breaks_and_step_like_eager():
    """The whole badminton step (commands, perception with the EKF and the interception estimate, rewards, resets)
    traces under torch.compile without a graph break and steps like the eager code. The trace is checked with the
    aot_eager backend (Inductor's code generation costs minutes on a CPU; the GPU runs it)."""
    import torch._dynamo as dynamo

    def rollout(mode):
        cfg = small_badminton_cfg(2, standing_ratio=0.0, first_swing_s=(0.3, 0.3), swing_interval_s=(0.2, 0.2))
        cfg.episode_length_s = 0.45  # a reset inside the rollout
        cfg.torch_compile, cfg.torch_compile_backend = mode, "aot_eager"
        cfg.domain_rand.push_interval_s = 0.05
        e = get_task("anymal_badminton").env_class(cfg, device="cpu")
        g = torch.Generator().manual_seed(3)
        out = []
        for _ in range(60):
            obs, rew, done, _ = e.step(torch.randn(2, e.num_actions, generator=g) * 0.3)
            out.append(torch.cat([obs["policy"].flatten(), obs["critic"].flatten(), rew, done.float()]))
        return e, torch.stack(out)

    dynamo.reset()
    dynamo.utils.counters.clear()
    env_e, eager = rollout("never")
    env_c, compiled = rollout("always")
    assert env_c.torch_compiled and not env_e.torch_compiled
    assert not dynamo.utils.counters["graph_break"], dict(dynamo.utils.counters["graph_break"])
    assert torch.allclose(eager, compiled, atol=1e-4, rtol=1e-4)
    assert float(compiled[:, -2:].sum()) == 2  # both envs were reset inside the rollout (step 45), after a swing (30)


def test_cuda_graph_mode_finds_the_state_the_stages_update_in_place(env):
    """With torch_compile_mode "reduce-overhead" every tensor the stages keep between steps must be a static address
    of the CUDA graphs: the env's buffers, the command terms' slots, the perception's filter state. Tensors of other
    devices, and the objects of other libraries, are not collected; on the CPU the env takes no CUDA-graph path."""
    from legged_badminton.envs.base.compile import persistent_tensors

    found = {id(t) for t in persistent_tensors(env, "cpu")}
    swing, shuttle = env.command("swing"), env.command("shuttle")
    for t in (env.actions, env.rew_buf, env.episode_length_buf, env.actuator.target, swing.cur.pos,
              swing.swing_target_vel, shuttle.shuttle_pos, shuttle.perception.t_fed):
        assert id(t) in found
    assert not persistent_tensors(env, "cuda")
    assert not env.cuda_graphs


def test_arm_dynamics_are_randomized_per_world_and_the_critic_sees_the_draws():
    """Friction, damping and armature reach the solver per world (MuJoCo-Warp's per-world dof fields), the PD gains
    the actuator kernel; the critic's actuator_rand rows are the drawn scales."""
    e = get_task("anymal_badminton").env_class(small_badminton_cfg(3), device="cpu")
    arm = [e.joint_names.index(j) for j in ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")]
    params = e.actuator_rand_params
    assert params.shape == (3, 30)  # friction, damping, armature, kp, kd x 6 arm joints
    r = e.cfg.domain_rand.actuators["arm"]
    fr = params[:, 0:6]
    assert bool(((fr >= r.friction[0]) & (fr <= r.friction[1])).all()) and not torch.allclose(fr[0], fr[1])
    dofs = torch.as_tensor(e._qd_index)[arm]
    arm_mj = e.solver.mjw_model.dof_armature.numpy()  # (worlds, dofs)
    base = torch.as_tensor(e.actuators_resolved.armature)[arm].float()
    got = torch.as_tensor(arm_mj[:, dofs.numpy()])
    torch.testing.assert_close(got, base * params[:, 12:18], rtol=1e-5, atol=1e-7)
    kp = torch.as_tensor(e.actuator._kp.numpy())[:, arm]
    torch.testing.assert_close(kp, torch.as_tensor(e.actuators_resolved.kp)[arm].float() * params[:, 18:24],
                               rtol=1e-5, atol=1e-5)
    legs = [i for i in range(e.num_actions) if i not in arm]
    assert torch.equal(torch.as_tensor(e.actuator._kp.numpy())[:, legs],
                       torch.as_tensor(e.actuators_resolved.kp)[legs].float().expand(3, -1))
