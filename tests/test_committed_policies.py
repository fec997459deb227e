"""The policies the repository ships under resources/policies/<task>/: what a fresh clone plays and resumes."""

import torch

from legged_badminton.utils import checkpoint

TEN_MB = 10 * 10**6


def test_the_committed_badminton_checkpoint_holds_what_a_resume_needs():
    """Small enough to commit, with everything a resume needs: actor, both critics, normalizers, optimizer, kappa."""
    folder = checkpoint.committed_policy_dir("anymal_badminton")
    (path,) = sorted(folder.glob("model_*.pt"))
    assert path.stat().st_size <= TEN_MB and (folder / "README.md").is_file()
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    for key in ("actor_state_dict", "critic_state_dict", "cost_critic_state_dict", "optimizer_state_dict"):
        assert ckpt[key], key
    assert "obs_normalizer._mean" in ckpt["actor_state_dict"] and "obs_normalizer._mean" in ckpt["critic_state_dict"]
    state = ckpt["np3o_state"]
    assert state["constraint_names"] == ["arm_current"] and 0.1 < float(state["kappa"]) <= 1.0  # kappa caps at 1
    assert ckpt["iter"] == int(path.stem.split("_")[1]) and ckpt["infos"]["task"] == "anymal_badminton"
    assert f"model_{ckpt['iter']}.pt" in (folder / "README.md").read_text()


def test_the_committed_badminton_policy_reaches_far_better_than_an_untrained_one(tmp_path):
    """A fresh clone (no run under logs/) evaluates the committed policy; Level I on 4 CPU envs, 3 s, seed 3.

    The untrained policy's numbers on this protocol (``--untrained``, same seed and targets; measured, not re-run
    here to keep the suite short): median reach error 0.96 m, racket-face error 114 deg, 0 of 3 swings within
    0.1 m. The committed policy at commit time (model_7832.pt): 0.019 m, 35 deg, 3 of 3."""
    from legged_badminton.evaluate import main as evaluate_main

    trained = evaluate_main(["--task", "anymal_badminton", "--device", "cpu", "--num_envs", "4", "--steps", "300",
                             "--seed", "3", "--ground_truth_command", "--logs_root", str(tmp_path / "fresh_logs")])
    assert trained["checkpoint"].startswith(str(checkpoint.committed_policy_dir("anymal_badminton")))
    assert trained["swings"] >= 3
    assert trained["reach_error_median"] < 0.4 * 0.96
    assert trained["success_rate"] >= 0.6  # untrained: 0 of 3
    assert trained["normal_angle_deg_mean"] < 60 < 114
    assert trained["fall_rate"] == 0.0


def test_the_committed_g1_checkpoint_holds_what_a_resume_needs():
    """The G1 policy (plain PPO: no cost critic, no N-P3O state): actor, critic, normalizers, optimizer, entropy
    coefficient; small enough to commit and named in its README."""
    folder = checkpoint.committed_policy_dir("g1_badminton")
    (path,) = sorted(folder.glob("model_*.pt"))
    assert path.stat().st_size <= TEN_MB and (folder / "README.md").is_file()
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    for key in ("actor_state_dict", "critic_state_dict", "optimizer_state_dict"):
        assert ckpt[key], key
    assert "obs_normalizer._mean" in ckpt["actor_state_dict"] and "obs_normalizer._mean" in ckpt["critic_state_dict"]
    assert "cost_critic_state_dict" not in ckpt and "np3o_state" not in ckpt and ckpt["entropy_coef"] > 0
    infos = ckpt["infos"]
    assert ckpt["iter"] == int(path.stem.split("_")[1]) and infos["task"] == "g1_badminton"
    assert infos["algorithm"] == "legged_badminton.rl.ppo:PPO"
    assert infos["env_steps"] == (ckpt["iter"] + 1) * 4096 * 24  # one run at the task's 4096 envs x 24 steps
    assert f"model_{ckpt['iter']}.pt" in (folder / "README.md").read_text()


def test_the_committed_g1_policy_stands_and_turns_the_racket_face(tmp_path):
    """A fresh clone evaluates the committed G1 policy; Level I on 4 CPU envs, 3 s, seed 3 (the anymal test's protocol).

    Measured at commit time (model_950.pt): 2 swings, racket-face error 13 deg, racket speed at T 6.6 m/s (command
    10.5), velocity error 4.3 m/s, reach error 1.6 m (median; not learned yet), 0 falls in 4 episodes. Untrained
    networks on the same protocol (``--untrained``; not re-run here: one env build keeps the test under a minute):
    0 swings, 3 falls in 7 episodes (4 begun, 3 after a fall). On the longer CPU protocol of docs/g1_badminton.md
    (16 envs, 15 s), untrained against committed: face error 96 against 19 deg, racket speed 0.3 against 6.2 m/s,
    falls 48 of 67 episodes against 0 of 32. The reach is not asserted: the policy does not reach its targets yet."""
    from legged_badminton.evaluate import main as evaluate_main

    trained = evaluate_main(["--task", "g1_badminton", "--device", "cpu", "--num_envs", "4", "--steps", "300",
                             "--seed", "3", "--ground_truth_command", "--logs_root", str(tmp_path / "fresh_logs")])
    assert trained["checkpoint"].startswith(str(checkpoint.committed_policy_dir("g1_badminton")))
    assert trained["falls"] == 0  # untrained: 3 falls in the 3 s
    assert trained["swings"] >= 1
    assert trained["normal_angle_deg_mean"] < 45 < 96
    assert trained["racket_speed_mean"] > 3.0 > 0.3
