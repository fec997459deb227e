"""Config validation, the task registry, CLI precedence and checkpoint discovery."""

import os
import time

import torch

import pytest

from legged_badminton.envs import get_task, register, registered_tasks
from legged_badminton.envs.base.config import EnvCfg, ObsGroupCfg, ObsTermCfg, RewardTermCfg, SimCfg
from legged_badminton.errors import ConfigError, RegistryError
from legged_badminton.utils.cli import build_cfgs, find_checkpoint, make_parser

from conftest import small_reach_cfg

POLICY = {"policy": ObsGroupCfg(terms={"x": ObsTermCfg(lambda env: env.joint_pos)})}


def test_invalid_sim_values_fail_at_construction():
    with pytest.raises(ConfigError, match=r"env.sim.dt: expected > 0 s, got 0"):
        EnvCfg(sim=SimCfg(dt=0.0), observations=POLICY)
    with pytest.raises(ConfigError, match=r"env.sim.decimation: expected an integer >= 1, got 0"):
        EnvCfg(sim=SimCfg(decimation=0), observations=POLICY)


def test_reward_term_without_function():
    with pytest.raises(ConfigError, match=r"env.rewards.oops.func: expected a function, got None"):
        EnvCfg(observations=POLICY, rewards={"oops": RewardTermCfg(weight=1.0)})


def test_unknown_observation_group_and_missing_policy():
    with pytest.raises(ConfigError, match="group 'teacher'"):
        EnvCfg(observations={**POLICY, "teacher": ObsGroupCfg()})
    with pytest.raises(ConfigError, match="a 'policy' group is required"):
        EnvCfg(observations={})


def test_gains_naming_unknown_joints_fail_when_the_env_is_built():
    cfg = small_reach_cfg(num_envs=1)
    cfg.robot.actuators["arm"].stiffness = {"SH_.*": 200.0, "ELBOW": 50.0}
    with pytest.raises(ConfigError, match=r"actuators.arm.stiffness: pattern 'ELBOW' names no joint"):
        get_task("anymal_reach").env_class(cfg, device="cpu")


def test_registry():
    assert "anymal_reach" in registered_tasks()
    with pytest.raises(RegistryError, match=r"unknown task 'nope'; registered tasks: .*anymal_reach"):
        get_task("nope")
    with pytest.raises(RegistryError, match="already registered"):
        register("anymal_reach", object, lambda: None, lambda: None)
    # each get returns fresh configs: mutating one never leaks into the next
    spec = get_task("anymal_reach")
    a = spec.env_cfg()
    a.num_envs = 7
    a.rewards["torques"].weight = 123.0
    b = spec.env_cfg()
    assert b.num_envs == 4096 and b.rewards["torques"].weight != 123.0


def test_cli_overrides_are_applied_last():
    args = make_parser("t").parse_args(["--task", "anymal_reach", "--device", "cpu", "--num_envs", "5", "--seed", "9",
                                        "--max_iterations", "2", "--experiment_name", "x", "--run_name", "r"])
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    assert device == "cpu"
    assert env_cfg.num_envs == 5 and env_cfg.seed == 9 and train_cfg.seed == 9
    assert train_cfg.max_iterations == 2 and train_cfg.experiment_name == "x" and train_cfg.run_name == "r"
    # without overrides the device-sized defaults apply (CPU: a few envs and iterations)
    args = make_parser("t").parse_args(["--task", "anymal_reach", "--device", "cpu"])
    _, env_cfg, train_cfg, _ = build_cfgs(args)
    assert env_cfg.num_envs == 8 and train_cfg.max_iterations == 3
    assert env_cfg.torch_compile_mode == "auto"
    for kind in ("train", "play", "evaluate"):
        args = make_parser("t", kind).parse_args(["--task", "anymal_reach", "--device", "cpu",
                                                  "--compile_mode", "reduce-overhead"])
        assert build_cfgs(args)[1].torch_compile_mode == "reduce-overhead"


def test_auto_compile_mode_takes_cuda_graphs_only_on_cuda_with_inductor():
    from legged_badminton.envs.base.config import resolve_compile_mode

    assert resolve_compile_mode("auto", "cuda:0", "inductor") == "reduce-overhead"
    assert resolve_compile_mode("auto", "cpu", "inductor") == "default"
    assert resolve_compile_mode("auto", "cuda", "aot_eager") == "default"
    assert resolve_compile_mode("default", "cuda", "inductor") == "default"  # an explicit mode stays
    assert resolve_compile_mode("reduce-overhead", "cpu", "inductor") == "reduce-overhead"


def test_bad_compile_mode_flag_exits_with_a_message(capsys):
    with pytest.raises(SystemExit) as e:
        make_parser("t").parse_args(["--task", "anymal_reach", "--compile_mode", "max-autotune"])
    assert e.value.code != 0 and "--compile_mode" in capsys.readouterr().err


def test_bad_device_is_a_config_error():
    args = make_parser("t").parse_args(["--task", "anymal_reach", "--device", "tpu"])
    with pytest.raises(ConfigError, match="--device"):
        build_cfgs(args)


def test_resume_picks_newest_run_by_time_not_name(tmp_path):
    root = tmp_path / "exp"
    for name, ckpts in (("zzz_old", [0, 50]), ("aaa_new", [0, 100, 20])):
        d = root / name
        d.mkdir(parents=True)
        for c in ckpts:
            (d / f"model_{c}.pt").write_bytes(b"x")
    old = time.time() - 1000
    os.utime(root / "zzz_old", (old, old))
    assert find_checkpoint(str(tmp_path), "exp").name == "model_100.pt"
    assert find_checkpoint(str(tmp_path), "exp").parent.name == "aaa_new"
    assert find_checkpoint(str(tmp_path), "exp", "zzz_old").name == "model_50.pt"
    assert find_checkpoint(str(tmp_path), "exp", "zzz_old", 0).name == "model_0.pt"
    with pytest.raises(ConfigError, match="model_7.pt not in"):
        find_checkpoint(str(tmp_path), "exp", "zzz_old", 7)
    with pytest.raises(ConfigError, match="run 'nope' not found"):
        find_checkpoint(str(tmp_path), "exp", "nope")


def test_action_std_is_bounded_in_the_built_actor():
    """train.std_range reaches rsl-rl's distribution: a runaway std head is clamped, and bad ranges fail."""
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict

    from legged_badminton.rl.config import TrainCfg

    with pytest.raises(ConfigError, match=r"train.std_range: expected 0 < min <= init_std \(0.5\) <= max"):
        TrainCfg(std_range=(0.6, 1.0))
    cfg = TrainCfg().to_rsl_rl()
    obs = TensorDict({"policy": torch.zeros(5, 4)}, batch_size=[5])
    actor = MLPModel(obs, {"actor": ["policy"]}, "actor", 3, **{k: v for k, v in cfg["actor"].items() if k != "class_name"})
    with torch.no_grad():
        actor.mlp[-2].bias[3:] = 50.0  # log-std head far beyond the range
    actor(obs, stochastic_output=True)
    assert torch.allclose(actor.output_std, torch.full((5, 3), TrainCfg().std_range[1]))


def test_env_config_errors_name_the_field():
    """Issue 16's config probes: each is a ConfigError naming the field, raised by validate() before any env exists."""
    import dataclasses

    from legged_badminton.envs import get_task
    from legged_badminton.envs.base.config import ActuatorRandCfg, RewardTermCfg
    from legged_badminton.envs.base import mdp
    from legged_badminton.errors import ConfigError

    def fresh():
        return get_task("anymal_badminton").env_cfg()

    cases = []
    c = fresh(); c.robot.penalized_contact_bodies = ["(unclosed"]; cases.append((c, r"env.robot.penalized_contact_bodies: '\(unclosed' is not a valid regular expression"))
    c = fresh(); c.rewards["torques"].weight = "big"; cases.append((c, r"env.rewards.torques.weight: expected a finite number, got 'big'"))
    c = fresh(); c.rewards["torques"].weight = float("nan"); cases.append((c, r"env.rewards.torques.weight"))
    c = fresh(); c.terrain.resolution = 0; cases.append((c, r"env.terrain.resolution"))
    c = fresh(); c.domain_rand.friction_range = (1.25, 0.5); cases.append((c, r"env.domain_rand.friction_range: expected \(low, high\)"))
    c = fresh(); c.domain_rand.actuators["arm"] = ActuatorRandCfg(armature=(1.2, 0.8)); cases.append((c, r"env.domain_rand.actuators.arm.armature"))
    c = fresh(); c.rewards["ee_pos_tracking"].params = {"sigmaa": 0.1}; cases.append((c, r"env.rewards.ee_pos_tracking.params: \['sigmaa'\] not accepted by ee_pos_tracking\(env, sigma, command, time_window_s, along_weight\)"))
    c = fresh(); c.observations["policy"].terms["joint_vel"].scale = None; cases.append((c, r"env.observations.policy.joint_vel.scale"))
    c = fresh(); c.init_state.yaw = -1.0; cases.append((c, r"env.init_state"))
    c = fresh(); c.torch_compile_mode = "reduce_overhead"; cases.append((c, r"env.torch_compile_mode: expected 'auto' or 'default' or 'reduce-overhead', got 'reduce_overhead'"))
    c = fresh(); c.torch_compile_mode, c.torch_compile_backend = "reduce-overhead", "aot_eager"; cases.append((c, r"env.torch_compile_mode: 'reduce-overhead' needs torch_compile_backend 'inductor', got 'aot_eager'"))
    c = fresh(); c.commands["swing"] = "swing"; cases.append((c, r"env.commands.swing: expected a CommandTermCfg"))
    c = fresh(); c.rewards["impact"] = RewardTermCfg(mdp.link_z_acc_l2, weight=-1.0, params={"body": ["x"]}); cases.append((c, r"env.rewards.impact.params: \['body'\]"))
    for cfg, msg in cases:
        with pytest.raises(ConfigError, match=msg):
            cfg.validate()
    # a task setting is a typed field: a typo is an error at once, not a key nobody reads
    from legged_badminton.envs.badminton.swing_command import SwingCommandCfg

    with pytest.raises(TypeError, match="standing_ration"):
        SwingCommandCfg(standing_ration=0.2)
    with pytest.raises(TypeError):
        dataclasses.replace(fresh().commands["shuttle"], perceptoin="ekf")


def test_unknown_actuator_group_in_randomization_is_named():
    from legged_badminton.envs import get_task
    from legged_badminton.envs.base.config import ActuatorRandCfg
    from legged_badminton.errors import ConfigError

    cfg = get_task("anymal_reach").env_cfg()
    cfg.num_envs = 1
    cfg.domain_rand.actuators = {"wrist": ActuatorRandCfg(friction=(0.5, 1.5))}
    with pytest.raises(ConfigError, match=r"env.domain_rand.actuators: 'wrist' is not an actuator group; groups: \['legs', 'arm'\]"):
        get_task("anymal_reach").env_class(cfg, device="cpu")
