"""The velocity command (ranges, standing draws, the resampling schedule, masks), its tracking rewards, and the
anymal_locomotion task built and stepped."""

from types import SimpleNamespace

from conftest import load_benchmark

import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.base.commands import CommandManager
from legged_badminton.envs.locomotion import rewards as rew
from legged_badminton.envs.locomotion.velocity_command import VelocityCommandCfg, velocity_command
from legged_badminton.errors import ConfigError
from legged_badminton.utils.random import Uniforms


def _fake_env(n, cfg, seed=0):
    env = SimpleNamespace(num_envs=n, device="cpu", dt=0.02)
    manager = CommandManager({"velocity": cfg}, env)
    env.command = lambda name: manager[name]
    gen = torch.Generator().manual_seed(seed)
    return env, manager, (lambda: Uniforms(None, n, gen, "cpu"))


def test_draws_in_range_with_standing_and_slow_commands_zeroed():
    cfg = VelocityCommandCfg(lin_vel_x=(-1.0, 0.5), lin_vel_y=(-0.3, 0.3), ang_vel_z=(-0.8, 0.8), standing_ratio=0.2,
                             small_speed=0.2)
    env, manager, rng = _fake_env(4000, cfg)
    manager.reset(torch.ones(4000, dtype=torch.bool), rng())
    c = manager["velocity"].command
    assert (c[:, 0] >= -1.0).all() and (c[:, 0] <= 0.5).all()
    assert (c[:, 1].abs() <= 0.3).all() and (c[:, 2].abs() <= 0.8).all()
    standing = (c == 0).all(dim=1)
    assert 0.17 < standing.float().mean() < 0.23
    speed = torch.linalg.vector_norm(c[:, :2], dim=1)
    assert not ((speed > 0) & (speed < 0.2)).any()  # slow planar commands are zeroed
    assert ((speed == 0) & (c[:, 2] != 0)).any()  # ... but their yaw rate is kept (turning on the spot)


def test_resampled_on_schedule_and_only_where_due():
    cfg = VelocityCommandCfg(resample_s=(0.1, 0.2), standing_ratio=0.0)  # 5-10 steps of 0.02 s
    env, manager, rng = _fake_env(8, cfg)
    manager.reset(torch.ones(8, dtype=torch.bool), rng())
    term = manager["velocity"]
    due = term.next_step.clone()
    assert ((due >= 5) & (due <= 10)).all()
    for k in range(1, 12):
        before = term.command.clone()
        manager.update(rng())
        changed = (term.command != before).any(dim=1)
        redrawn = due == k
        assert torch.equal(changed, redrawn), k
        due = torch.where(redrawn, term.next_step, due)
        assert (term.next_step[redrawn] - k >= 5).all() and (term.next_step[redrawn] - k <= 10).all()


def test_reset_draws_only_the_masked_envs():
    env, manager, rng = _fake_env(6, VelocityCommandCfg(standing_ratio=0.0))
    manager.reset(torch.ones(6, dtype=torch.bool), rng())
    term = manager["velocity"]
    before = term.command.clone()
    mask = torch.tensor([True, False, True, False, False, False])
    manager.reset(mask, rng())
    assert torch.equal(term.command[~mask], before[~mask])
    assert (term.command[mask] != before[mask]).any(dim=1).all()


@pytest.mark.parametrize("field, value, needle", [
    ("lin_vel_x", (1.0, -1.0), "commands.velocity.lin_vel_x"),
    ("resample_s", (0.0, 1.0), "commands.velocity.resample_s"),
    ("standing_ratio", 1.5, "commands.velocity.standing_ratio"),
    ("small_speed", -0.1, "commands.velocity.small_speed"),
])
def test_bad_config_names_the_field(field, value, needle):
    with pytest.raises(ConfigError, match=needle):
        VelocityCommandCfg(**{field: value})


def test_tracking_rewards_and_arm_deviation():
    cmd = SimpleNamespace(command=torch.tensor([[1.0, 0.0, 0.5], [0.0, 0.0, 0.0]]))
    env = SimpleNamespace(
        base_lin_vel=torch.tensor([[1.0, 0.0, 0.2], [0.5, 0.0, 0.0]]),
        base_ang_vel=torch.tensor([[0.1, 0.0, 0.5], [0.0, 0.0, 0.5]]),
        command=lambda name: cmd, joint_names=["HFE", "SH_ROT", "EL_FLE"], device="cpu",
        joint_pos=torch.tensor([[1.0, 0.2, -0.3], [0.0, 0.0, 0.0]]), default_joint_pos=torch.tensor([0.0, 0.0, 0.1]))
    torch.testing.assert_close(rew.track_lin_vel_xy_exp(env, sigma=0.5), torch.tensor([1.0, torch.exp(torch.tensor(-1.0))]))
    torch.testing.assert_close(rew.track_ang_vel_z_exp(env, sigma=0.5), torch.tensor([1.0, torch.exp(torch.tensor(-1.0))]))
    torch.testing.assert_close(rew.lin_vel_z_l2(env), torch.tensor([0.04, 0.0]))
    torch.testing.assert_close(rew.ang_vel_xy_l2(env), torch.tensor([0.01, 0.0]))
    # only the arm's joints count: |0.2| + |-0.4| and |0| + |-0.1|
    torch.testing.assert_close(rew.joint_deviation_l1(env, joints=("SH_.*", "EL_FLE")), torch.tensor([0.6, 0.1]))
    with pytest.raises(ConfigError, match="'WRIST' names no joint"):
        rew.joint_deviation_l1(env, joints=("WRIST",))


@pytest.fixture(scope="module")
def loco_env():
    spec = get_task("anymal_locomotion")
    cfg = spec.env_cfg()
    cfg.num_envs, cfg.log_interval = 2, 1
    cfg.domain_rand.push_interval_s = None
    env = spec.env_class(cfg, device="cpu")
    yield env
    env.close()


def test_anymal_locomotion_builds_steps_and_observes_its_command(loco_env):
    env = loco_env
    term = env.command("velocity")
    for _ in range(5):
        obs, rew_, dones, extras = env.step(torch.zeros(2, env.num_actions))
    assert torch.isfinite(rew_).all()
    pol = obs["policy"]
    assert pol.shape == (2, 3 + 3 + 3 + 3 + 3 * env.num_actions)
    torch.testing.assert_close(pol[:, 9:12], velocity_command(env))  # the command is observed without noise
    assert torch.equal(velocity_command(env), term.command)
    assert "Velocity/lin_vel_error" in extras["episode"]


def test_eval_locomotion_holds_the_command_it_reports(loco_env):
    """The evaluation pins its command through a reset (the actor sees it from the first step) and measures what the
    base does: with the joints held at their defaults the robot stands, so it reaches ~0 of a 1 m/s command."""
    env = loco_env
    seen = []

    def actor(obs):
        seen.append(obs["policy"][:, 9:12].clone())
        return torch.zeros(env.num_envs, env.num_actions)

    row = load_benchmark("eval_locomotion").track(env, actor, (1.0, -0.5, 0.25), steps=30, settle=10)
    assert len(seen) == 30 and all(torch.equal(c, torch.tensor([[1.0, -0.5, 0.25]] * 2)) for c in seen)
    assert row["commanded"] == [1.0, -0.5, 0.25] and row["fell"] == 0.0
    assert max(abs(v) for v in row["reached"]) < 0.2
    assert abs(row["planar_speed_error"] - 1.118) < 0.2


def test_eval_locomotion_cli_errors_are_one_line(capsys):
    from legged_badminton.utils.cli import run_cli

    bench = load_benchmark("eval_locomotion")
    assert run_cli(bench.main, ["--task", "anymal_locomotion", "--device", "cpu", "--seconds", "2", "--settle", "3"]) == 2
    assert capsys.readouterr().err.strip().startswith("error: --settle: expected 0 <= settle < --seconds")
    assert run_cli(bench.main, ["--task", "anymal_reach", "--device", "cpu"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: eval_locomotion: task anymal_reach has no 'velocity' command (commands: swing)"
