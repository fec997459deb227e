"""gymnasium's interface to the tasks: registry ids, observation and action spaces, a vector env and a single env.

Importing this module registers every task of the registry (``legged_badminton.tasks``) with gymnasium by entry point,
as mjlab registers its tasks, twice: ``legged_badminton/<task>-v0`` (the training config) and
``legged_badminton/<task>-play-v0`` (noise, domain randomization and pushes off: ``envs/play_config.py``)::

    import gymnasium as gym
    import legged_badminton.envs.gym  # noqa: F401  (or gym.make("legged_badminton.envs.gym:legged_badminton/..."))

    envs = gym.make_vec("legged_badminton/anymal_reach-v0", num_envs=64, device="cuda:0")  # LeggedVectorEnv
    env = gym.make("legged_badminton/anymal_reach-play-v0")                                 # LeggedGymEnv, 1 world

The vector env is the task's own batched env (one Newton model of ``num_envs`` worlds), not copies of a single env:
``make_vec`` reaches it through the ``vector_entry_point``. Both adapters speak numpy (gymnasium's convention and what
its checks and spaces take); training on the GPU without host copies uses :class:`~legged_badminton.envs.LeggedEnv`
itself, which is rsl-rl's VecEnv.

Semantics. Observations are a ``Dict`` of the env's groups (``policy``, ``critic``), float32. Actions are the joint
offsets the policy outputs (``Box(-100, 100)``: the env clips there). The env resets an episode inside the step that
ends it (legged_gym's autoreset): the vector env declares ``AutoresetMode.SAME_STEP``, and the observation returned
with ``terminated``/``truncated`` is already the next episode's first; the terminal observation is not kept
(``infos["final_obs"]`` is not provided). ``truncated`` is the episode's time limit, ``terminated`` a fall or a
diverged world. Constraint costs (N-P3O tasks) are ``infos["costs"]``; the env's episode statistics, when it emits
them (every ``log_interval`` steps), ``infos["log"]``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from legged_badminton.deploy.metadata import ACTION_CLIP
from legged_badminton.errors import ConfigError

ID_NAMESPACE = "legged_badminton"


def gym_id(task: str, play: bool = False) -> str:
    return f"{ID_NAMESPACE}/{task}{'-play' if play else ''}-v0"


def make_legged_env(task: str, num_envs: int, device: str = "cpu", play: bool = False, env_cfg=None,
                    seed: int | None = None):
    """The task's LeggedEnv: its config (or ``env_cfg``) with ``num_envs`` worlds, the play config if ``play``."""
    from legged_badminton.envs import get_task
    from legged_badminton.envs.play_config import play_env_cfg

    if not (isinstance(num_envs, int) and num_envs >= 1):
        raise ConfigError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
    spec = get_task(task)
    cfg = spec.env_cfg() if env_cfg is None else env_cfg
    cfg.num_envs = num_envs
    if seed is not None:
        cfg.seed = int(seed)
    if play:
        cfg = play_env_cfg(cfg)
    return spec.env_class(cfg, device=device)


def observation_space(env) -> spaces.Dict:
    """One world's observation space: a Box per observation group (unbounded, float32)."""
    obs = env.get_observations()
    return spaces.Dict({g: spaces.Box(-np.inf, np.inf, (int(obs[g].shape[-1]),), np.float32)
                        for g in env.cfg.observations})


def action_space(env) -> spaces.Box:
    return spaces.Box(-ACTION_CLIP, ACTION_CLIP, (env.num_actions,), np.float32)


def _numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().to("cpu").numpy().copy()  # a fresh array per call: callers keep what they are given


class LeggedVectorEnv(VectorEnv):
    """gymnasium ``VectorEnv`` over a LeggedEnv of ``num_envs`` worlds (numpy in and out)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, task: str, num_envs: int = 1, device: str = "cpu", play: bool = False, env_cfg=None,
                 seed: int | None = None, env=None):
        self.env = env if env is not None else make_legged_env(task, num_envs, device, play, env_cfg, seed)
        self.num_envs = self.env.num_envs
        self.single_observation_space = observation_space(self.env)
        self.single_action_space = action_space(self.env)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def _obs(self) -> dict[str, np.ndarray]:
        obs = self.env.get_observations()
        return {g: _numpy(obs[g]) for g in self.single_observation_space.spaces}

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """A new episode for every world (or, with ``options={"reset_mask": mask}``, for the masked ones). An int
        ``seed`` reseeds the env's random numbers first (the same seed gives the same episodes)."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]  # one generator drives all worlds
        super().reset(seed=seed)
        if seed is not None:
            self.env.torch_gen.manual_seed(int(seed))
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ConfigError(f"reset: options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}")
        self.env.reset(torch.as_tensor(mask, device=self.env.device))
        return self._obs(), {}

    def step(self, actions):
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.env.device)
        if a.shape != (self.num_envs, self.env.num_actions):
            raise ConfigError(f"step: actions must have shape ({self.num_envs}, {self.env.num_actions}), got "
                              f"{tuple(a.shape)}")
        _, rew, done, extras = self.env.step(a)
        truncated = extras["time_outs"]
        terminated = done & ~truncated
        infos = {}
        if "costs" in extras:
            infos["costs"] = _numpy(extras["costs"])
            infos["_costs"] = np.ones(self.num_envs, dtype=bool)
        if "episode" in extras:
            infos["log"] = {k: float(v) for k, v in extras["episode"].items()}
        return self._obs(), _numpy(rew), _numpy(terminated), _numpy(truncated), infos

    def close_extras(self, **kwargs) -> None:
        self.env.close()


class LeggedGymEnv(gym.Env):
    """gymnasium ``Env`` over a LeggedEnv of one world (numpy; python reward and flags)."""

    metadata = {"render_modes": []}

    def __init__(self, task: str, device: str = "cpu", play: bool = False, env_cfg=None, seed: int | None = None):
        self._vec = LeggedVectorEnv(task, 1, device, play, env_cfg, seed)
        self.env = self._vec.env
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=seed)
        return {g: v[0] for g, v in obs.items()}, info

    def step(self, action):
        obs, rew, terminated, truncated, infos = self._vec.step(np.asarray(action, dtype=np.float32)[None])
        info = {"costs": infos["costs"][0]} if "costs" in infos else {}
        return {g: v[0] for g, v in obs.items()}, float(rew[0]), bool(terminated[0]), bool(truncated[0]), info

    def close(self) -> None:
        self._vec.close()


def register_tasks() -> list[str]:
    """Register every task (training and play config) with gymnasium; returns the ids (already registered: kept).

    Importing this module calls it once; a task registered with the project's registry later (a user's own task file
    imported afterwards) joins gymnasium's registry on the next call."""
    from legged_badminton.envs import registered_tasks

    ids = []
    for task in registered_tasks():
        for play in (False, True):
            gid = gym_id(task, play)
            if gid not in gym.registry:
                gym.register(id=gid, entry_point=f"{__name__}:LeggedGymEnv",
                             vector_entry_point=f"{__name__}:LeggedVectorEnv", kwargs={"task": task, "play": play})
            ids.append(gid)
    return ids


register_tasks()
