"""gymnasium: the tasks in its registry by entry point, a one-world Env that passes gymnasium's own env checker, and
the batched VectorEnv (make_vec through the vector entry point) checked against its spaces."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import legged_badminton.envs.gym as lg


def test_every_task_is_registered_by_entry_point_with_a_play_variant():
    from legged_badminton.envs import registered_tasks

    # tasks registered after this module's import (the tests' point-mass tasks) join on the next register_tasks()
    ids = lg.register_tasks()
    for task in registered_tasks():
        for play in (False, True):
            spec = gym.spec(lg.gym_id(task, play))
            assert spec.entry_point == "legged_badminton.envs.gym:LeggedGymEnv"
            assert spec.vector_entry_point == "legged_badminton.envs.gym:LeggedVectorEnv"
            assert spec.kwargs == {"task": task, "play": play}
    assert ids == [lg.gym_id(t, p) for t in registered_tasks() for p in (False, True)]
    assert lg.register_tasks() == ids  # idempotent


@pytest.mark.filterwarnings("ignore:.*infinity.*", "ignore:.*normalized space.*")
def test_single_env_passes_gymnasium_check_env():
    env = gym.make("legged_badminton/anymal_reach-play-v0")
    assert isinstance(env.unwrapped, lg.LeggedGymEnv) and env.unwrapped.env.num_envs == 1
    # the unwrapped env carries the spec, so the checker also runs its seeded-determinism checks
    check_env(env.unwrapped, skip_close_check=True)
    obs, _ = env.reset(seed=5)
    assert obs in env.observation_space and set(obs) == {"policy", "critic"}
    env.close()


def test_vector_env_is_the_batched_task():
    from play_envs import small_play_cfg

    # a config passed through make_vec (here the play config with a small trajectory pool)
    envs = gym.make_vec("legged_badminton/anymal_badminton-v0", num_envs=2, env_cfg=small_play_cfg(2))
    raw = envs.unwrapped
    assert isinstance(raw, lg.LeggedVectorEnv) and raw.env.num_envs == 2  # one model of 2 worlds, not copies
    assert raw.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert envs.single_observation_space["policy"].shape == (82,)
    assert envs.observation_space["policy"].shape == (2, 82) and envs.action_space.shape == (2, 18)
    obs, _ = envs.reset(seed=7)
    assert obs in envs.observation_space
    envs.action_space.seed(0)
    actions = envs.action_space.sample() * 0.01
    obs1, rew, term, trunc, infos = envs.step(actions)
    assert obs1 in envs.observation_space
    assert rew.shape == (2,) and rew.dtype == np.float32 and term.dtype == trunc.dtype == bool
    assert infos["costs"].shape == (2, 1) and infos["_costs"].all()  # the arm-current constraint (N-P3O)
    again, _ = envs.reset(seed=7)  # the same seed: the same episodes
    assert all(np.array_equal(again[g], obs[g]) for g in obs)
    obs2, *_ = envs.step(actions)
    assert all(np.allclose(obs2[g], obs1[g], atol=1e-5) for g in obs)
    # a partial reset leaves the other world alone
    before = envs.unwrapped.env.episode_length_buf.clone()
    envs.reset(options={"reset_mask": np.array([False, True])})
    after = envs.unwrapped.env.episode_length_buf
    assert int(after[0]) == int(before[0]) and int(after[1]) == 0
    envs.close()
