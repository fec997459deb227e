"""Env mechanics on the CPU: shapes, determinism, observation groups and noise, rewards, resets, terminations."""

import math

import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.base.config import NoiseCfg
from legged_badminton.errors import ConfigError

from conftest import small_reach_cfg


def test_vecenv_contract_and_shapes(reach_env):
    env = reach_env
    obs = env.get_observations()
    assert set(obs.keys()) == {"policy", "critic"}
    assert env.num_actions == 18
    n = env.num_envs
    obs, rew, done, extras = env.step(torch.zeros(n, env.num_actions))
    # policy: lin vel 3, ang vel 3, gravity 3, target 3, time 1, q 18, qd 18, last action 18
    assert obs["policy"].shape == (n, 67)
    assert obs["critic"].shape == (n, 3 + 3 + 1 + 3 + 2 + 1)  # critic-only terms only
    assert rew.shape == (n,) and done.shape == (n,) and done.dtype == torch.bool
    assert extras["time_outs"].shape == (n,)
    assert env.max_episode_length == round(env.cfg.episode_length_s / env.dt)
    assert env.dt == pytest.approx(0.01)  # paper's control dt
    assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()
    assert env.arm_current.shape == (n,) and torch.isfinite(env.arm_current).all()


def test_determinism_under_seed():
    def rollout(seed):
        cfg = small_reach_cfg(num_envs=2)
        cfg.seed = seed
        env = get_task("anymal_reach").env_class(cfg, device="cpu")
        g = torch.Generator().manual_seed(0)
        out = []
        for _ in range(5):
            obs, rew, _, _ = env.step(torch.randn(2, env.num_actions, generator=g) * 0.3)
            out.append(torch.cat([obs["policy"].flatten(), rew]))
        return torch.stack(out)

    a, b, c = rollout(3), rollout(3), rollout(4)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_policy_noise_per_term_and_not_in_critic(reach_env):
    env = reach_env
    env._compute_observations()
    clean = env.obs_buf["critic"].clone()
    env._compute_observations()
    assert torch.equal(clean, env.obs_buf["critic"])  # critic group: no corruption
    # policy noise is applied per term: the noiseless time_to_swing column (index 12) is reproducible
    p1 = env.obs_buf["policy"].clone()
    env._compute_observations()
    p2 = env.obs_buf["policy"]
    assert torch.equal(p1[:, 12], p2[:, 12])
    assert not torch.equal(p1[:, :3], p2[:, :3])  # base_lin_vel has U(-0.1, 0.1) noise
    assert (p1[:, :3] - p2[:, :3]).abs().max() <= 0.2 + 1e-6


def test_swing_reward_fires_once_at_commanded_time():
    cfg = small_reach_cfg(num_envs=2, standing_ratio=0.0, first_swing_s=(0.05, 0.05), swing_interval_s=(0.05, 0.05))
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    swing = env.command("swing")
    assert bool(swing.has_target.all())
    fired = []
    for i in range(8):
        _, _, _, extras = env.step(torch.zeros(2, env.num_actions))
        fired.append(bool(swing.swing_event.any()))
        if swing.swing_event.any():
            assert swing.swing_results()["position_error"].numel() == 2
            assert extras["episode"]["Swing/position_error"] == pytest.approx(float(swing.swing_pos_error.mean()))
        else:
            assert "Swing/position_error" not in extras.get("episode", {})
    # swing time 0.05 s = 5 control steps; the next target is commanded 5 steps later again
    assert fired == [False, False, False, False, True, False, False, False]
    # single-step reward: ee_pos_tracking contributes only on that step, weight x dt x 1/(1+e/sigma)
    term = env.reward_terms["ee_pos_tracking"]
    r = term.func(env, **term.params)
    assert torch.all(r == 0)


def test_evaluation_reports_the_reach_by_the_targets_distance_from_the_base():
    from legged_badminton.evaluate import evaluate_policy, reach_by_distance

    rows = reach_by_distance(torch.tensor([0.2, 0.4, 1.2, 3.0]), torch.tensor([0.05, 0.3, 0.08, 2.0]), 0.1)
    assert [(r["from_m"], r["to_m"], r["swings"]) for r in rows] == [(0.0, 0.5, 2), (1.0, 1.5, 1), (2.0, None, 1)]
    assert rows[0]["reach_error_mean"] == pytest.approx(0.175) and rows[0]["success_rate"] == 0.5
    assert rows[1]["success_rate"] == 1.0 and rows[2]["success_rate"] == 0.0
    assert "lead_time_mean" not in rows[0]
    rows = reach_by_distance(torch.tensor([0.2, 0.4, 1.2]), torch.tensor([0.05, 0.3, 0.08]), 0.1,
                             lead_time=torch.tensor([0.4, 0.0, 1.0]))
    assert [r["lead_time_mean"] for r in rows] == [pytest.approx(0.2), pytest.approx(1.0)]

    # box targets 0.3-1.0 m ahead and within 0.6 m sideways of the base; a swing every 5 steps
    cfg = small_reach_cfg(num_envs=2, standing_ratio=0.0, first_swing_s=(0.05, 0.05), swing_interval_s=(0.05, 0.05))
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    out = evaluate_policy(env, lambda obs: torch.zeros(2, env.num_actions), 12)
    assert out["swings"] == 4
    assert sum(r["swings"] for r in out["reach_by_start_distance"]) == 4
    assert 0.3 - 0.02 <= out["target_start_distance_mean"] <= math.hypot(1.0, 0.6) + 0.02
    assert abs(out["base_approach_mean"]) < 0.05  # zero actions for 0.05 s: the base barely moves
    # no episode ended in 12 steps: no falls of the 2 episodes begun (not 0 / 0)
    assert (out["episodes_ended"], out["episodes_begun"], out["fall_rate"]) == (0, 2, 0.0)
    assert out["falls_context"] == {"falls": 0}
    # the reach task's command is valid from the moment a target is drawn: 5 steps before each swing
    assert out["command_lead_time_mean"] == pytest.approx(0.05) and out["command_never_valid_rate"] == 0.0
    assert all(r["lead_time_mean"] == pytest.approx(0.05) for r in out["reach_by_start_distance"])
    # the box targets lie around the court centre: all over the service area
    assert out["service_area"]["swings"] == 4 and out["service_area"]["share_of_swings"] == 1.0
    assert out["service_area"]["success_rate"] == out["success_rate"] and "success_rate_level2" not in out["service_area"]
    env.close()


def test_fall_context_summary():
    from legged_badminton.evaluate import summarize_falls

    nan = float("nan")
    cols = {"since_last_swing_s": torch.tensor([0.4, nan, 0.8]), "target_distance_m": torch.tensor([2.0, 1.0, nan]),
            "base_speed_mps": torch.tensor([1.0, 0.2, 0.6]), "base_tilt_deg": torch.tensor([70.0, 20.0, 75.0]),
            "target_active": torch.tensor([True, True, False])}
    out = summarize_falls(cols)
    # medians over the finite values: the fall before any swing and the one without a target are left out there
    assert out == pytest.approx({"falls": 3, "with_active_target": 2 / 3, "since_last_swing_s_median": 0.4,
                                 "target_distance_m_median": 1.0, "base_speed_mps_median": 0.6,
                                 "base_tilt_deg_median": 70.0})
    assert summarize_falls({k: torch.zeros(0) for k in cols}) == {"falls": 0}


def test_service_area_summary_counts_only_the_targets_over_it():
    from legged_badminton.envs.badminton import court
    from legged_badminton.evaluate import service_area_summary

    # inside; behind the back boundary; beside the singles side line; on the short service line (a border: inside)
    targets = torch.tensor([[0.0, 0.0, 1.5], [court.BACK_X - 0.1, 0.0, 1.5], [0.0, court.SINGLES_HALF_WIDTH + 0.1, 1.5],
                            [court.SHORT_SERVICE_X, 1.0, 1.5]])
    err = torch.tensor([0.05, 0.01, 0.02, 0.2])
    out = service_area_summary(targets, err, 0.1, perception_error=torch.tensor([0.04, 0.0, 0.0, 0.0]))
    assert out == {"swings": 2, "share_of_swings": 0.5, "success_rate": 0.5, "success_rate_level2": 0.5}
    out = service_area_summary(targets, err, 0.1, perception_error=torch.tensor([0.06, 0.0, 0.0, 0.0]))
    assert out["success_rate_level2"] == 0.0 and "success_rate_level2" not in service_area_summary(targets, err, 0.1)


def test_episode_sums_and_timeouts():
    cfg = small_reach_cfg(num_envs=2)
    cfg.episode_length_s = 0.05  # 5 steps
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    for i in range(5):
        _, _, done, extras = env.step(torch.zeros(2, env.num_actions))
    assert bool(done.all()) and bool(extras["time_outs"].all())
    assert "Episode_Reward/torques" in extras["episode"]
    assert float(extras["episode"]["Episode_Reward/torques"]) < 0
    assert int(env.episode_length_buf.max()) == 0  # reset happened
    assert all(float(s.abs().sum()) == 0 for s in env.episode_sums.values())


def test_reset_selected_envs_only(reach_env):
    env = reach_env
    for _ in range(3):
        env.step(torch.ones(env.num_envs, env.num_actions) * 0.3)
    before = env.joint_pos.clone()
    env.reset_idx(torch.tensor([1]))
    assert torch.equal(env.joint_pos[0], before[0]) and torch.equal(env.joint_pos[2], before[2])
    dev = (env.joint_pos[1] - env.default_joint_pos).abs()
    assert torch.all(dev <= torch.as_tensor(env.reset_noise_np, dtype=torch.float32) + 1e-5)
    assert int(env.episode_length_buf[1]) == 0
    assert float(env.joint_vel[1].abs().max()) == 0.0


def test_public_reset_by_mask_returns_fresh_observations(reach_env):
    env = reach_env
    for _ in range(2):
        env.step(torch.ones(env.num_envs, env.num_actions) * 0.3)
    before, stepped = env.joint_pos.clone(), env.get_observations()["critic"].clone()
    mask = torch.zeros(env.num_envs, dtype=torch.bool)
    mask[0] = True
    obs = env.reset(mask)
    assert torch.equal(env.joint_pos[1:], before[1:]) and int(env.episode_length_buf[0]) == 0
    # the returned observations are those of the reset state (recomputed), not of the last step
    assert not torch.equal(obs["critic"][0], stepped[0])
    env._compute_observations()
    assert torch.equal(obs["critic"], env.get_observations()["critic"])
    with pytest.raises(ConfigError, match="bool tensor of shape"):
        env.reset(torch.zeros(env.num_envs + 1, dtype=torch.bool))
    env.reset()
    assert torch.all(env.episode_length_buf == 0)


def test_illegal_contact_terminates():
    cfg = small_reach_cfg(num_envs=1)
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    assert float(env.probe_contacts("termination")[0]) == 0
    env.joint_q_all[0, 2] = env.env_origins[0, 2] + 0.05  # base box sinks into the floor
    from legged_badminton.envs.base.legged_env import newton, wp

    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
    env._refresh()
    assert float(env.probe_contacts("termination")[0]) > 0
    env._check_termination()
    assert bool(env.terminated[0]) and not bool(env.time_out_buf[0])


def test_diverged_world_terminates_earns_only_the_penalty_and_resets():
    """A world whose physics blew up (here: a NaN joint velocity) must not poison rewards, indices or the solver."""
    cfg = small_reach_cfg(num_envs=3)
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    zero = torch.zeros(3, env.num_actions)
    env.step(zero)
    env.joint_qd_all[1, 8] = float("nan")
    env.joint_qd_all[2, 8] = 1.0e4  # finite but impossible
    _, rew, done, extras = env.step(zero)
    term_penalty = cfg.rewards["termination"].weight * env.dt
    assert done.tolist() == [False, True, True]
    assert rew[1:].tolist() == pytest.approx([term_penalty, term_penalty])
    assert torch.isfinite(rew).all()
    assert float(extras["episode"]["Episode_Termination/diverged"]) == 1.0
    for group in ("policy", "critic"):  # nothing of the diverged step reaches the observation normalizers
        assert torch.isfinite(env.obs_buf[group]).all()
    assert float(env.arm_current[1:].abs().max()) == 0.0  # the actuator outputs were reset with the worlds
    for _ in range(5):  # reset cleared the solver's warm start: the worlds step on normally
        obs, rew, done, _ = env.step(zero)
        assert torch.isfinite(env.joint_qd_all).all() and torch.isfinite(rew).all() and not done.any()
        assert torch.isfinite(obs["critic"]).all() and float(obs["critic"].abs().max()) < 50


def test_only_the_feet_touch_the_terrain(reach_env):
    """robot.terrain_collision_shapes: MuJoCo makes heightfield contacts for the foot spheres only (the probes see
    the rest)."""
    import mujoco

    m = reach_env.solver.mj_model
    hfield = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD]
    assert len(hfield) == 1
    h = hfield[0]
    touching = [g for g in range(m.ngeom) if g != h and
                ((m.geom_contype[g] & m.geom_conaffinity[h]) or (m.geom_contype[h] & m.geom_conaffinity[g]))]
    assert len(touching) == 4 and all(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE for g in touching)
    # MuJoCo body names carry the MJCF path ("..._LF_HIP_LF_THIGH_LF_SHANK"): keep the last "<leg>_<part>"
    names = {"_".join(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])).split("_")[-2:])
             for g in touching}
    assert names == {f"{leg}_SHANK" for leg in ("LF", "RF", "LH", "RH")}
    assert sorted(reach_env.terrain_collision_shapes) == ["LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"]


def test_terrain_collision_by_body_name():
    """robot.terrain_collision_bodies: every collision shape of the named bodies touches the terrain."""
    cfg = small_reach_cfg(num_envs=1)
    cfg.robot.terrain_collision_shapes = None
    cfg.robot.terrain_collision_bodies = [".._THIGH", ".._SHANK"]
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    assert len(env.terrain_collision_shapes) == 12  # thigh box, shank capsule, foot sphere per leg


def test_arm_on_the_floor_is_penalized_by_the_probes(reach_env):
    """The arm makes no heightfield contacts, so the probes must see it: every arm link carries penalized probe points,
    and a probe point pushed below the floor counts."""
    env = reach_env
    watched = {env.body_names[b] for b in env._probe_penalized_body.tolist()}
    assert {"shoulder", "upperarm", "elbow", "forearm", "wrist_1", "wrist_2"} <= watched
    pts = env._probe_penalized_pts.clone()
    before = env.probe_contacts("penalized")
    forearm = [i for i, b in enumerate(env._probe_penalized_body.tolist()) if env.body_names[b] == "forearm"]
    from legged_badminton.utils.math import quat_rotate_inv

    bq = env.body_q[0, env.body_names.index("forearm")]
    try:  # one forearm probe point moved 3 m straight down (world frame) ends below the floor
        env._probe_penalized_pts[forearm[0]] = pts[forearm[0]] + quat_rotate_inv(bq[3:7], torch.tensor([0.0, 0.0, -3.0]))
        assert float(env.probe_contacts("penalized")[0]) == float(before[0]) + 1
    finally:
        env._probe_penalized_pts.copy_(pts)


def test_terrain_collision_pattern_naming_no_body_fails():
    from legged_badminton.errors import ConfigError

    cfg = small_reach_cfg(num_envs=1)
    cfg.robot.terrain_collision_bodies = ["FOOT_.*"]
    with pytest.raises(ConfigError, match=r"robot.terrain_collision_bodies: pattern 'FOOT_.\*' names no body"):
        get_task("anymal_reach").env_class(cfg, device="cpu")


def test_noise_config_validation():
    from legged_badminton.errors import ConfigError

    with pytest.raises(ConfigError, match="noise.scale"):
        NoiseCfg(-1.0)


def test_graph_replay_matches_eager_stepping():
    """The captured physics graph (what runs on CUDA) must step exactly like the Python substep loop."""
    def rollout(mode):
        cfg = small_reach_cfg(num_envs=2)
        cfg.sim.graph_capture = mode
        env = get_task("anymal_reach").env_class(cfg, device="cpu")
        assert (env.graph is not None) == (mode == "always")
        g = torch.Generator().manual_seed(1)
        for _ in range(6):
            env.step(torch.randn(2, env.num_actions, generator=g) * 0.3)
        return env.joint_q_all.clone(), env.arm_current.clone()

    (q_graph, i_graph), (q_eager, i_eager) = rollout("always"), rollout("never")
    torch.testing.assert_close(q_graph, q_eager, rtol=0, atol=1e-5)
    torch.testing.assert_close(i_graph, i_eager, rtol=1e-4, atol=1e-5)


def test_statistics_emitted_every_log_interval_steps():
    cfg = small_reach_cfg(num_envs=2)
    cfg.episode_length_s = 0.03  # 3 steps: both envs time out at steps 3 and 6
    cfg.log_interval = 4
    env = get_task("anymal_reach").env_class(cfg, device="cpu")
    seen = []
    for i in range(1, 9):
        _, _, done, extras = env.step(torch.zeros(2, env.num_actions))
        seen.append("episode" in extras)
        if i == 4:  # the episodes that ended at step 3, both by time-out
            assert float(extras["episode"]["Episode_Termination/time_out"]) == 1.0
            assert float(extras["episode"]["Episode_Reward/torques"]) < 0
    assert seen == [False, False, False, True, False, False, False, True]


def test_log_interval_validated():
    from legged_badminton.errors import ConfigError

    cfg = small_reach_cfg(num_envs=1)
    cfg.log_interval = 0
    with pytest.raises(ConfigError, match="log_interval"):
        cfg.validate()


def test_terrain_collision_shape_pattern_naming_nothing_fails():
    from legged_badminton.errors import ConfigError

    cfg = small_reach_cfg(num_envs=1)
    cfg.robot.terrain_collision_shapes = ["TOE_.*"]
    with pytest.raises(ConfigError, match=r"robot.terrain_collision_shapes: pattern 'TOE_.\*' names no collision shape"):
        get_task("anymal_reach").env_class(cfg, device="cpu")


def test_compiled_stages_step_like_eager():
    """torch_compile="always" (what CUDA runs under "auto") traces the step's torch stages without graph breaks on
    the generator (random numbers come in blocks) and steps like the eager code, through resets and pushes."""
    def rollout(mode):
        cfg = small_reach_cfg(num_envs=3, first_swing_s=(0.05, 0.1), swing_interval_s=(0.05, 0.1))
        cfg.episode_length_s = 0.06
        cfg.torch_compile = mode
        cfg.domain_rand.push_interval_s = 0.04
        env = get_task("anymal_reach").env_class(cfg, device="cpu")
        g = torch.Generator().manual_seed(3)
        out = []
        for _ in range(9):
            obs, rew, done, _ = env.step(torch.randn(3, env.num_actions, generator=g) * 0.3)
            out.append(torch.cat([obs["policy"].flatten(), obs["critic"].flatten(), rew, done.float()]))
        return env, torch.stack(out)

    env_e, eager = rollout("never")
    env_c, compiled = rollout("always")
    assert not env_e.torch_compiled and env_c.torch_compiled
    assert torch.allclose(eager, compiled, atol=1e-4, rtol=1e-4)
    # post-physics block: push (2) + swing command (next interval 1, target draw 5, box 2) + reset joints + base pose (3)
    assert env_c._rand_cols == env_e._rand_cols and env_c._rand_cols["post"] == 2 + 8 + env_c.num_actions + 3
