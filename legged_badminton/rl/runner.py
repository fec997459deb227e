"""The project's OnPolicyRunner: rsl-rl 5.5.1's runner with the reliability the scripts promise.

What differs from ``rsl_rl.runners.OnPolicyRunner`` (subclassed, the library is not patched):

* **Atomic checkpoints.** ``save`` writes ``model_<N>.pt`` to a temporary file in the run directory, fsyncs it and
  renames it into place (``utils/atomic.py``): a crash or a second Ctrl-C leaves the previous file, never half of one.
  The checkpoint's ``infos`` name the task and algorithm (checked before a resume builds its env) and hold the RNG
  states and the env-step count, so that a resumed run continues them.
* **Iteration numbers.** ``model_<N>.pt`` holds the state after iteration N; a resumed run continues at N + 1
  (rsl-rl repeats N: TensorBoard steps collide and ``--max_iterations 1`` never advances).
* **Stop at an iteration boundary.** ``learn(..., stop=GracefulStop())`` checks the flag after each iteration (all
  ranks agree), saves that iteration beside the earlier checkpoints and returns.
* **No host reads per env step.** No NaN check (the env guards diverged worlds; ``TrainCfg.check_for_nan``) and a
  logger that sums finished episodes on the device (``rl/logger.py``).
* **Single-file, atomic exports.** ONNX with the weights inside (no ``policy.onnx.data`` beside it).
* **Multi-GPU on CPU too.** torchrun ranks on ``cuda:LOCAL_RANK`` (NCCL) or all on the CPU (gloo, for tests).
* **Evaluation-only checkpoints.** ``load_checkpoint(..., training=False)`` loads everything but the optimizer, so
  play and evaluation accept a slim checkpoint (``rl/slim_checkpoint.py``); a resume from one is a one-line
  ``EvaluationOnlyCheckpointError``, never a silently fresh optimizer.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils import check_nan

from legged_badminton.errors import ConfigError
from legged_badminton.rl import distributed
from legged_badminton.rl.logger import RunLogger
from legged_badminton.utils.atomic import atomic_path, atomic_torch_save
from legged_badminton.utils.checkpoint import check_against_models, check_resumable, read_checkpoint

CHECKPOINT_FORMAT = 1
EVALUATION_LOAD_CFG = {"actor": True, "critic": True, "cost_critic": True, "kappa": True, "iteration": True,
                       "optimizer": False, "rnd": False}
"""``alg.load``'s ``load_cfg`` for evaluation: the models (critics too: value plots) and N-P3O state, no optimizer
(and no RND, a training-only reward whose optimizer state a slim checkpoint lacks)."""


def load_for_evaluation(alg, ckpt: dict) -> None:
    """Load an already read checkpoint (full or evaluation-only) into ``alg`` without its optimizer state."""
    alg.load(ckpt, dict(EVALUATION_LOAD_CFG), True)


class Runner(OnPolicyRunner):
    def __init__(self, env, train_cfg: dict, log_dir: str | None = None, device: str = "cpu",
                 infos: dict | None = None, note=None):
        self.checkpoint_infos = {"format": CHECKPOINT_FORMAT, **(infos or {})}
        """Stored in every checkpoint's ``infos`` (task, algorithm, ...); see ``checkpoint_spec`` in train.py."""
        self.note = note
        """Callable for one-off progress lines (the first env step's compile warm-up); None: silent."""
        super().__init__(env, train_cfg, log_dir, device)
        self.logger = RunLogger(log_dir=log_dir, cfg=self.cfg, env_cfg=self.env.cfg, num_envs=self.env.num_envs,
                                is_distributed=self.is_distributed, gpu_world_size=self.gpu_world_size,
                                gpu_global_rank=self.gpu_global_rank, device=self.device)
        self.world = distributed.World(self.gpu_world_size, self.gpu_global_rank, self.gpu_local_rank)
        self.next_iteration = 0
        """The iteration ``learn`` runs first: 0, or N + 1 after loading ``model_<N>.pt``."""
        self.saved: list[Path] = []
        """Checkpoints this runner wrote, in order."""

    # ---------------------------------------------------------------------------------------------- multi-GPU
    def _configure_multi_gpu(self) -> None:
        world = distributed.world_from_env(distributed=False)
        self.gpu_world_size, self.gpu_global_rank, self.gpu_local_rank = world.size, world.rank, world.local_rank
        self.is_distributed = world.is_distributed
        if not self.is_distributed:
            self.cfg["multi_gpu"] = None
            return
        self.cfg["multi_gpu"] = {"global_rank": world.rank, "local_rank": world.local_rank, "world_size": world.size}
        if self.device not in ("cpu", f"cuda:{world.local_rank}"):
            raise ConfigError(f"device {self.device!r}: rank {world.rank} must run on cuda:{world.local_rank} "
                              f"(or every rank on cpu)")
        distributed.init_process_group(world, self.device)

    # ---------------------------------------------------------------------------------------------- training
    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False, stop=None) -> int:
        """rsl-rl's learning loop from ``next_iteration``; returns the number of iterations run.

        ``stop`` (a ``GracefulStop``): checked after every iteration; when set on any rank, that iteration is saved
        (if the save interval did not just do it) and the loop ends.
        """
        if init_at_random_ep_len:
            self.env.episode_length_buf = torch.randint_like(
                self.env.episode_length_buf, high=int(self.env.max_episode_length))
        obs = self.env.get_observations().to(self.device)
        self.alg.train_mode()
        if self.is_distributed:
            self.alg.broadcast_parameters()
        self.logger.init_logging_writer()
        rnd = bool(self.cfg["algorithm"].get("rnd_cfg"))
        start_it = self.next_iteration
        total_it = start_it + num_learning_iterations
        saved_it = None
        for it in range(start_it, total_it):
            start = time.time()
            with torch.inference_mode():
                for step in range(self.cfg["num_steps_per_env"]):
                    obs = self._rollout_step(obs, rnd, first=(it == start_it and step == 0))
                collect_time = time.time() - start
                start = time.time()
                self.alg.compute_returns(obs)
            loss_dict = self.alg.update()
            learn_time = time.time() - start
            self.current_learning_iteration = it
            self.next_iteration = it + 1
            self.logger.log(it=it, start_it=start_it, total_it=total_it, collect_time=collect_time,
                            learn_time=learn_time, loss_dict=loss_dict, learning_rate=self.alg.learning_rate,
                            action_std=self.alg.get_policy().output_std,
                            rnd_weight=self.alg.rnd.weight if rnd else None)
            if self.logger.writer is not None and it % self.cfg["save_interval"] == 0:
                self.save(self._checkpoint_path(it))
                saved_it = it
            if stop is not None and distributed.any_rank(stop.requested, self.world, self.device):
                break
        if self.logger.writer is not None and self.next_iteration > start_it and saved_it != self.current_learning_iteration:
            self.save(self._checkpoint_path(self.current_learning_iteration))
        if self.logger.writer is not None:
            self.logger.stop_logging_writer()
        return self.next_iteration - start_it

    def _rollout_step(self, obs, rnd: bool, first: bool):
        t0 = time.perf_counter() if first else 0.0
        actions = self.alg.act(obs)
        obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
        if first and self.note is not None:
            # the first step compiles the env's torch stages (CUDA) and loads kernels: say where the time went
            self.note(f"[train] first env step: {time.perf_counter() - t0:.1f} s (kernel load / compile warm-up)")
        if self.cfg.get("check_for_nan", False):
            check_nan(obs, rewards, dones)
        obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
        self.alg.process_env_step(obs, rewards, dones, extras)
        self.logger.process_env_step(rewards, dones, extras, self.alg.intrinsic_rewards if rnd else None)
        return obs

    def _checkpoint_path(self, it: int) -> str:
        return os.path.join(self.logger.log_dir, f"model_{it}.pt")  # type: ignore[arg-type]

    def set_log_dir(self, log_dir: str | Path | None) -> None:
        self.logger.set_log_dir(None if log_dir is None else str(log_dir))

    # ---------------------------------------------------------------------------------------------- persistence
    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = {**self.checkpoint_infos, "env_steps": int(self.logger.tot_timesteps),
                          "rng": self._rng_state(), **(infos or {})}
        atomic_torch_save(saved, path)
        self.saved.append(Path(path))
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None):
        """rsl-rl's signature; reads and checks the file (one-line ``CheckpointError``) and continues at N + 1."""
        ckpt = read_checkpoint(Path(path))
        if load_cfg is None or load_cfg.get("optimizer"):
            check_resumable(Path(path), ckpt)
        if load_cfg is None and strict:
            self.load_checkpoint(Path(path), ckpt)
        elif self.alg.load(ckpt, load_cfg, strict):
            self.current_learning_iteration = ckpt["iter"]
            self.next_iteration = ckpt["iter"] + 1
        return ckpt.get("infos")

    def load_checkpoint(self, path: Path, ckpt: dict, training: bool = True) -> None:
        """Everything of an already read checkpoint: models, optimizer, algorithm state, iteration, RNG.

        ``training=False`` (play, evaluation): all but the optimizer, so an evaluation-only checkpoint loads too;
        ``training=True`` refuses one (``EvaluationOnlyCheckpointError``)."""
        models = {"actor": self.alg._raw_actor, "critic": self.alg._raw_critic}
        if hasattr(self.alg, "_raw_cost_critic"):
            models["cost_critic"] = self.alg._raw_cost_critic
        check_against_models(path, ckpt, models)
        if training:
            check_resumable(path, ckpt)
            self.alg.load(ckpt, None, True)
        else:
            load_for_evaluation(self.alg, ckpt)
        self.current_learning_iteration = ckpt["iter"]
        self.next_iteration = ckpt["iter"] + 1
        infos = ckpt.get("infos") if isinstance(ckpt.get("infos"), dict) else {}
        self.logger.tot_timesteps = int(infos.get("env_steps", 0))
        if not self.is_distributed:  # ranks draw different numbers; rank 0's state would make them draw the same
            self._set_rng_state(infos.get("rng"))

    def _rng_state(self) -> dict:
        state = {"torch": torch.get_rng_state()}
        if str(self.device).startswith("cuda"):
            state["cuda"] = torch.cuda.get_rng_state(self.device)
        return state

    def _set_rng_state(self, state) -> None:
        if not isinstance(state, dict):
            return
        if isinstance(state.get("torch"), torch.Tensor):
            torch.set_rng_state(state["torch"])
        if str(self.device).startswith("cuda") and isinstance(state.get("cuda"), torch.Tensor):
            torch.cuda.set_rng_state(state["cuda"], self.device)

    # ---------------------------------------------------------------------------------------------- export
    def export_policy_to_jit(self, path: str, filename: str = "policy.pt") -> None:
        jit_model = self.alg.get_policy().as_jit()
        jit_model.to("cpu")
        os.makedirs(path, exist_ok=True)
        with atomic_path(Path(path) / filename) as tmp:
            torch.jit.script(jit_model).save(str(tmp))

    def export_policy_to_onnx(self, path: str, filename: str = "policy.onnx", verbose: bool = False) -> None:
        onnx_model = self.alg.get_policy().as_onnx(verbose=verbose)
        onnx_model.to("cpu")
        onnx_model.eval()
        os.makedirs(path, exist_ok=True)
        with atomic_path(Path(path) / filename) as tmp:
            # external_data=False: the weights go inside the .onnx file (no policy.onnx.data to ship beside it)
            torch.onnx.export(onnx_model, onnx_model.get_dummy_inputs(), str(tmp), export_params=True,
                              opset_version=18, verbose=verbose, input_names=onnx_model.input_names,
                              output_names=onnx_model.output_names, external_data=False)
