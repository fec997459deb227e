"""The paper's baselines and critic ablations as registered configs over anymal_badminton, and their terms."""

from types import SimpleNamespace

import pytest
import torch

from legged_badminton.envs import get_task, registered_tasks
from legged_badminton.envs.badminton import baseline_terms
from legged_badminton.tasks import anymal_badminton_variants as variants

MAIN = "anymal_badminton"


def cfgs(name):
    spec = get_task(name)
    return spec.env_cfg(), spec.train_cfg()


def test_every_variant_is_registered_and_trains_into_its_own_experiment():
    for name in variants.VARIANTS:
        assert name in registered_tasks()
        env_cfg, train_cfg = cfgs(name)
        env_cfg.validate()
        assert train_cfg.experiment_name == name
        train_cfg.to_rsl_rl()


def test_fov_reward_replaces_the_perception_reward_at_its_scale():
    main, _ = cfgs(MAIN)
    fov, _ = cfgs("anymal_badminton_fov_reward")
    assert fov.rewards["perception_error"].weight == 0.0
    assert fov.rewards["shuttle_in_fov"].func is baseline_terms.shuttle_in_fov
    assert fov.rewards["shuttle_in_fov"].weight == main.rewards["perception_error"].weight
    assert list(fov.constraints) == list(main.constraints)


def test_gt_perception_has_nothing_to_gain_from_perceiving():
    gt, train = cfgs("anymal_badminton_gt_perception")
    assert gt.commands["shuttle"].perception == "ground_truth"
    assert gt.rewards["perception_error"].weight == 0.0
    assert not any(t.func is baseline_terms.shuttle_in_fov and t.weight for t in gt.rewards.values())
    assert gt.observations["policy"].terms["shuttle_camera"].func is baseline_terms.true_shuttle_in_camera
    assert train.algorithm.class_name.endswith("n_p3o:NP3O")


def test_ppo_penalty_is_plain_ppo_with_a_soft_over_current_penalty():
    ppo, train = cfgs("anymal_badminton_ppo_penalty")
    main, _ = cfgs(MAIN)
    assert ppo.constraints == {}
    assert train.algorithm.class_name == "legged_badminton.rl.ppo:PPO"
    term = ppo.rewards["arm_over_current"]
    assert term.func is baseline_terms.arm_over_current and term.weight < 0
    assert term.params["limit"] == main.constraints["arm_current"].limit == 8.0


def test_critic_ablations_change_only_the_critic():
    main, main_train = cfgs(MAIN)
    full = set(main.observations["critic"].terms)
    shared = set(main.observations["policy"].terms)
    no_pre, t1 = cfgs("anymal_badminton_critic_no_preemptive")
    assert set(no_pre.observations["critic"].terms) == full - set(variants.PREEMPTIVE_ROWS)
    assert t1.obs_groups["critic"] == main_train.obs_groups["critic"] == ["critic"]
    no_enh, t2 = cfgs("anymal_badminton_critic_no_enhanced")
    rows = set(no_enh.observations["critic"].terms)
    assert not rows & (shared | set(variants.ENHANCED_ONLY_ROWS))
    assert set(variants.PREEMPTIVE_ROWS) <= rows and "domain_rand" in rows
    assert t2.obs_groups["critic"] == ["policy", "critic"]  # the actor's noisy rows instead of the noiseless copies
    sym, t3 = cfgs("anymal_badminton_critic_symmetric")
    assert set(sym.observations["critic"].terms) == full
    assert t3.obs_groups["actor"] == t3.obs_groups["critic"] == ["critic"]
    for cfg in (no_pre, no_enh, sym):
        assert set(cfg.observations["policy"].terms) == shared
        assert {k: t.weight for k, t in cfg.rewards.items()} == {k: t.weight for k, t in main.rewards.items()}


def test_arm_over_current_is_the_excess_over_the_fuse():
    env = SimpleNamespace(arm_current=torch.tensor([-10.0, 5.0, 9.0, 8.0]))
    torch.testing.assert_close(baseline_terms.arm_over_current(env, limit=8.0), torch.tensor([2.0, 0.0, 1.0, 0.0]))


def test_shuttle_in_fov_counts_only_envs_with_a_target():
    shuttle = SimpleNamespace(last=SimpleNamespace(in_fov=torch.tensor([True, True, False])))
    swing = SimpleNamespace(has_target=torch.tensor([True, False, True]))
    env = SimpleNamespace(num_envs=3, device="cpu", command=lambda n: {"shuttle": shuttle, "swing": swing}[n])
    torch.testing.assert_close(baseline_terms.shuttle_in_fov(env), torch.tensor([1.0, 0.0, 0.0]))


def test_true_shuttle_in_camera_is_the_noiseless_camera_frame_position():
    from legged_badminton.perception.camera import CameraModel, optical_mount_quat

    cam = CameraModel()
    cam_pos = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    cam_quat = torch.tensor([optical_mount_quat(0.0)] * 2)  # optical z along world +x
    p = torch.tensor([[3.0, 0.5, 2.0], [1.0, 0.0, 1.0]])
    pool = SimpleNamespace(lookup=lambda cur, t: (p, torch.zeros_like(p), torch.tensor([True, False])))
    shuttle = SimpleNamespace(pool=pool, cur=None, time=torch.zeros(2), perception=SimpleNamespace(camera=cam),
                              camera_pose=lambda: (cam_pos, cam_quat, torch.zeros(2, 3)))
    env = SimpleNamespace(command=lambda n: shuttle)
    out = baseline_terms.true_shuttle_in_camera(env)
    # optical frame: x right (-y world), y down (-z world), z forward (+x world)
    torch.testing.assert_close(out[0], torch.tensor([-0.5, -1.0, 3.0, 1.0]), atol=1e-5, rtol=0)
    torch.testing.assert_close(out[1], torch.zeros(4))  # not flying: no reading


@pytest.mark.parametrize("name", ["anymal_badminton_critic_no_enhanced", "anymal_badminton_critic_symmetric"])
def test_ablation_networks_read_their_groups(name):
    """The runner builds the actor and critic of an ablation on its env: input sizes follow its obs groups."""
    import dataclasses

    from legged_badminton.evaluation.policies import PolicySpec, load_policy

    spec = get_task(name)
    cfg = spec.env_cfg()
    cfg.num_envs = 2
    sh = cfg.commands["shuttle"]
    cfg.commands["shuttle"] = dataclasses.replace(sh, pool=dataclasses.replace(sh.pool, num_trajectories=64))
    env = spec.env_class(cfg, device="cpu")
    obs = env.get_observations()
    actor, critic, gamma = load_policy(PolicySpec("x", name, None), env, "cpu", seed=0)
    dims = {g: obs[g].shape[1] for g in ("policy", "critic")}
    train = spec.train_cfg()
    assert actor.obs_dim == sum(dims[g] for g in train.obs_groups["actor"])
    assert critic.obs_dim == sum(dims[g] for g in train.obs_groups["critic"])
    assert critic(obs).shape == (2, 1) and gamma == train.algorithm.gamma
