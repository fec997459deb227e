"""The swing and shuttle command terms: schedule, ranges, masks, the next-target pre-draw, standing envs, the
court-scale interception distribution, and that no critic-only or ground-truth quantity reaches the actor."""

import math

import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.badminton.deflection import outgoing_velocity
from legged_badminton.errors import ConfigError

from test_badminton_env import small_badminton_cfg


@pytest.fixture(scope="module")
def run():
    """Two envs through one whole episode (3 targets on a compressed schedule: 4 s; the paper's schedule is checked
    on the config in test_swing_config_validation): every swing's record, and the next target seen before each."""
    cfg = small_badminton_cfg(2, standing_ratio=0.0, targets_per_episode=3, first_swing_s=(0.5, 0.8),
                              swing_interval_s=(0.5, 0.5))
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    swing = env.command("swing")
    rec = {"steps": [], "pos": [], "vel": [], "normal": [], "v_in": [], "params": [], "pre_next": [], "env": []}
    for k in range(env.max_episode_length - 1):
        nxt = {f: getattr(swing.nxt, f).clone() for f in ("pos", "vel", "normal", "step", "active")}
        cur_before = {f: getattr(swing.cur, f).clone() for f in ("v_in", "params")}
        env.step(torch.zeros(2, env.num_actions))
        for e in swing.swing_event.nonzero().flatten().tolist():
            rec["env"].append(e)
            rec["steps"].append(k + 1)
            rec["pos"].append(swing.swing_target_pos[e].clone())
            rec["vel"].append(swing.swing_target_vel[e].clone())
            rec["normal"].append(swing.swing_target_normal[e].clone())
            rec["v_in"].append(cur_before["v_in"][e])
            rec["params"].append(cur_before["params"][e])
            # the target promoted now is the one pre-drawn before this step
            rec["pre_next"].append(all(torch.equal(getattr(swing.cur, f)[e], nxt[f][e])
                                       for f in ("pos", "vel", "normal", "step")) if bool(nxt["active"][e]) else None)
    return env, rec


def test_all_targets_on_schedule_inside_the_episode(run):
    env, rec = run
    for e in range(2):
        steps = [s for s, i in zip(rec["steps"], rec["env"]) if i == e]
        assert len(steps) == 3
        assert 50 <= steps[0] <= 80  # first swing first_swing_s (0.5-0.8 s) after the reset
        assert [b - a for a, b in zip(steps, steps[1:])] == [50] * 2  # swing_interval_s apart
        assert steps[-1] <= env.max_episode_length - 200  # the standing phase after the last swing
    assert not env.command("swing").has_target.any()  # after the last swing: stand still


def test_next_target_is_predrawn(run):
    _, rec = run
    flags = [p for p in rec["pre_next"] if p is not None]
    assert len(flags) == 4 and all(flags)  # swings 2 and 3 of both envs were the pre-drawn next target


def test_swing_rules_ranges(run):
    env, rec = run
    swing = env.command("swing")
    pos, vel, normal = torch.stack(rec["pos"]), torch.stack(rec["vel"]), torch.stack(rec["normal"])
    h = pos[:, 2] - swing.base_height
    assert bool(((h >= 0.9 - 1e-3) & (h <= 1.4 + 1e-3)).all())  # paper: 0.9-1.4 m above the base
    speed = vel.norm(dim=-1)
    assert bool(((speed >= 4.0 - 1e-4) & (speed <= 19.0 + 1e-4)).all())
    assert torch.allclose(normal.norm(dim=-1), torch.ones(len(normal)), atol=1e-5)
    # the racket moves toward the opponent's court, and the face sends the shuttle along the racket's direction
    assert bool((vel[:, 0] > 0).all())
    out = outgoing_velocity(torch.stack(rec["v_in"]), vel, normal)
    cos = (torch.nn.functional.normalize(out, dim=-1) * torch.nn.functional.normalize(vel, dim=-1)).sum(-1)
    assert bool((cos > 0.9999).all())
    # elevation of the hit within 10-40 deg
    elev = torch.rad2deg(torch.asin(vel[:, 2] / speed))
    assert bool(((elev > 10 - 1e-3) & (elev < 40 + 1e-3)).all())


def test_standing_envs_get_no_target_and_no_shuttle():
    cfg = small_badminton_cfg(2, standing_ratio=1.0)
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    swing, shuttle = env.command("swing"), env.command("shuttle")
    for _ in range(30):
        env.step(torch.zeros(2, env.num_actions))
        assert not swing.has_target.any() and not swing.obs_valid.any()
        assert not shuttle.visible().any()  # never launched
    assert float(swing.remaining.abs().sum()) == 0
    assert float(env.reward_terms["stand_still"].func(env).min()) > 0


def test_reset_by_mask_leaves_the_other_envs_alone():
    cfg = small_badminton_cfg(3, standing_ratio=0.0)
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    swing, shuttle = env.command("swing"), env.command("shuttle")
    for _ in range(5):
        env.step(torch.zeros(3, env.num_actions))
    before = (swing.cur.pos.clone(), swing.nxt.step.clone(), shuttle.cur.t_launch.clone(), swing.steps.clone())
    env.reset_idx(torch.tensor([1]))
    keep = torch.tensor([0, 2])
    assert torch.equal(swing.cur.pos[keep], before[0][keep]) and torch.equal(swing.nxt.step[keep], before[1][keep])
    assert torch.equal(shuttle.cur.t_launch[keep], before[2][keep]) and torch.equal(swing.steps[keep], before[3][keep])
    assert int(swing.steps[1]) == 0 and not torch.equal(swing.cur.pos[1], before[0][1])


def test_interception_distribution_spans_the_supplement_launch_distribution():
    """The court-frame targets the shuttle command samples are where trajectories of the supplement's launch
    distribution cross the swing height; checked against an independent computation (the deployment predictor's
    rollout from launch states drawn from the same distribution): same spread, about +-2.2 m sideways and about
    -1.1 ... +1.5 m along the court (5-95 %)."""
    from legged_badminton.perception import predict_interception
    from legged_badminton.perception.flight import ShuttleFlightModel

    cfg = small_badminton_cfg(1)
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    shuttle, swing = env.command("shuttle"), env.command("swing")
    n = 4000
    g = torch.Generator().manual_seed(0)
    h = swing.base_height + 0.9 + 0.5 * torch.rand(n, generator=g)

    class _U:  # the term's rng interface over a plain generator
        def take1(self):
            return torch.rand(n, generator=g)

    shuttle.num_envs = n  # draw() works on any batch: n targets at once for env 0's court
    env_origins = env.env_origins
    env.env_origins = env_origins.expand(n, 3)
    try:
        pts = shuttle.draw(h, torch.full((n,), 5.0), _U()).intercept
    finally:
        shuttle.num_envs, env.env_origins = 1, env_origins
    court = pts - torch.cat([env_origins[:, :2], torch.zeros(1, 1)], dim=-1)
    # independent: launch states from the supplement's table, first descending crossing by the deployment predictor
    u = torch.rand(n, 7, generator=g, dtype=torch.float64)
    lo = torch.tensor([6.0, -2.0, -0.5, -19.0, -3.0, 9.0, 3.7], dtype=torch.float64)
    hi = torch.tensor([7.0, 2.0, 2.5, -13.0, 3.0, 15.0, 4.5], dtype=torch.float64)
    s = lo + (hi - lo) * u
    c = predict_interception(s[:, :3], s[:, 3:6], h.double(), ShuttleFlightModel(), dt=0.01, horizon=4.0, L=s[:, 6])
    ref = c.point[c.found]
    q = torch.tensor([0.05, 0.5, 0.95], dtype=torch.float64)
    ours_x, ours_y = torch.quantile(court[:, 0].double(), q), torch.quantile(court[:, 1].double(), q)
    ref_x, ref_y = torch.quantile(ref[:, 0], q), torch.quantile(ref[:, 1], q)
    assert torch.allclose(ours_x, ref_x, atol=0.15) and torch.allclose(ours_y, ref_y, atol=0.2)
    assert ours_y[0] < -1.9 and ours_y[2] > 1.9  # beside the robot
    assert ours_x[0] < -0.8 and ours_x[2] > 1.2  # behind and in front of it
    assert torch.allclose(court[:, 2], h, atol=2e-3)


def test_no_critic_only_or_ground_truth_quantity_reaches_the_actor():
    """Change every critic-only quantity (the true target and time, the next target, the hidden launch times, the
    drawn randomization, the targets remaining): the actor's observations do not move, the critic's do."""
    cfg = small_badminton_cfg(2, standing_ratio=0.0, first_swing_s=(1.2, 1.2))
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    swing, shuttle = env.command("swing"), env.command("shuttle")
    for _ in range(100):  # the shuttle is in flight and perceived
        env.step(torch.zeros(2, env.num_actions))
    u = env.uniforms(torch.zeros(2, 512))
    groups = env._observation_groups(u)
    # perturb what the robot cannot know
    swing.cur.pos = swing.cur.pos + 0.5
    swing.cur.step = swing.cur.step + 7
    swing.nxt.pos, swing.nxt.vel = swing.nxt.pos - 1.0, swing.nxt.vel * 2
    swing.remaining = swing.remaining - 1
    shuttle.cur.t_launch = shuttle.cur.t_launch - 0.3
    shuttle.nxt.t_launch = shuttle.nxt.t_launch + 0.4
    env.friction_coeffs = env.friction_coeffs + 0.1
    env.actuator_rand_params = env.actuator_rand_params + 0.1
    after = env._observation_groups(env.uniforms(torch.zeros(2, 512)))
    assert torch.equal(groups["policy"], after["policy"])
    assert not torch.equal(groups["critic"], after["critic"])
    # and structurally: the actor's terms are the shared rows of table S2
    assert list(env.cfg.observations["policy"].terms) == [
        "base_lin_vel", "base_ang_vel", "projected_gravity", "heading", "swing_command", "command_valid",
        "time_to_interception",
        "joint_pos", "joint_vel", "last_action", "base_pos_court", "shuttle_camera"]


def test_before_perception_the_command_is_zero_and_flagged_invalid():
    cfg = small_badminton_cfg(2, standing_ratio=0.0)
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    swing = env.command("swing")
    env.step(torch.zeros(2, env.num_actions))
    assert not swing.obs_valid.any()  # the first shuttle is not even launched (first swing >= 2 s)
    obs = env.get_observations()["policy"]
    cmd = env.cfg.observations["policy"].terms
    start = sum(t.func(env, **t.params).shape[-1] for k, t in list(cmd.items())[:4])
    block = obs[:, start:start + 11]  # cmd (9), its valid flag and t
    assert float(block[:, 9:].abs().max()) == 0  # valid flag and time exactly 0 (no noise on them)
    assert float(block[:, :9].abs().max()) <= 0.01 + 1e-6  # zero command + its sensor noise


def test_swing_config_validation():
    from legged_badminton.envs.badminton.swing_command import SwingCommandCfg, SwingRulesCfg

    with pytest.raises(ConfigError, match=r"commands.swing.rules.speed: expected \(low, high\)"):
        SwingCommandCfg(rules=SwingRulesCfg(speed=(19.0, 4.0)))
    with pytest.raises(ConfigError, match="commands.swing.standing_ratio"):
        SwingCommandCfg(standing_ratio=1.5)
    with pytest.raises(ConfigError, match="commands.swing.targets_per_episode"):
        SwingCommandCfg(targets_per_episode=0)
    assert SwingCommandCfg().last_swing_s() == pytest.approx(3.0 + 5 * 2.0)
    # the paper's task: 6 targets 2 s apart fit the episode, with the standing phase after the last
    from legged_badminton.envs.badminton.config import STANDING_AFTER_LAST_SWING_S

    cfg = get_task("anymal_badminton").env_cfg()
    assert cfg.commands["swing"].targets_per_episode == 6
    assert cfg.episode_length_s >= cfg.commands["swing"].last_swing_s() + STANDING_AFTER_LAST_SWING_S
    assert math.isclose(SwingCommandCfg().first_swing_s[0], 2.0)


def test_the_actor_sees_the_camera_measurement():
    """shuttle_camera carries the measurement delivered this step and D (a reset of other envs must not clear it)."""
    cfg = small_badminton_cfg(2, standing_ratio=0.0, first_swing_s=(1.3, 1.3))
    env = get_task("anymal_badminton").env_class(cfg, device="cpu")
    terms = env.cfg.observations["policy"].terms
    names = list(terms)
    start = sum(terms[k].func(env, **terms[k].params).shape[-1] for k in names[:names.index("shuttle_camera")])
    seen = 0
    for _ in range(120):
        obs = env.step(torch.zeros(2, env.num_actions))[0]["policy"]
        det = obs[:, start + 3]
        seen += int(det.sum())
        meas = obs[:, start:start + 3]
        assert bool((meas[det == 0] == 0).all()) and bool((meas[det == 1].norm(dim=-1) > 1.0).all())
    assert seen > 10
