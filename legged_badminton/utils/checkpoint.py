"""Finding, validating and choosing checkpoints (``logs/<experiment>/<run>/model_<N>.pt``).

* The newest run is the one whose newest checkpoint was written last (file time of ``model_<N>.pt``), not the run
  directory's modification time: playing or evaluating an old run writes into its directory but makes no checkpoint.
* A checkpoint is read and checked before any env is built (``read_checkpoint``): a truncated, corrupt or foreign
  file, or one of another task, algorithm or network size, is a ``CheckpointError`` naming the file and the problem.
* ``select_checkpoint`` walks a run's checkpoints newest first and falls back, with a one-line note per skipped file,
  to the newest one that passes, unless a checkpoint number was asked for explicitly.
* An **evaluation-only** checkpoint (``rl/slim_checkpoint.py``) is a checkpoint without ``optimizer_state_dict``,
  marked ``infos["evaluation_only"] = True``: it reads, plays and evaluates like a full one, and refuses to resume
  training (``check_resumable``). Without the mark, a missing optimizer state is a damaged checkpoint.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from legged_badminton.errors import ConfigError, InputError

CHECKPOINT_RE = re.compile(r"model_(\d+)\.pt")
MODEL_KEYS = ("actor_state_dict", "critic_state_dict", "optimizer_state_dict")
OPTIMIZER_KEYS = ("optimizer_state_dict", "rnd_optimizer_state_dict")
"""What an evaluation-only checkpoint leaves out: state only a resumed training run reads."""
EVALUATION_ONLY = "evaluation_only"
"""The ``infos`` key (value True) that marks an evaluation-only checkpoint."""
TRAIN_HINT = "python legged_badminton/train.py --task {task}"


class CheckpointError(InputError):
    """A checkpoint file cannot be used: unreadable, incomplete, or made for another task/algorithm/network."""


class EvaluationOnlyCheckpointError(CheckpointError):
    """An evaluation-only checkpoint was given where training resumes (it has no optimizer state to continue)."""


def is_evaluation_only(ckpt: dict) -> bool:
    """Whether ``ckpt`` is marked evaluation-only (``infos["evaluation_only"] is True``)."""
    infos = ckpt.get("infos")
    return isinstance(infos, dict) and infos.get(EVALUATION_ONLY) is True


def check_resumable(path: Path, ckpt: dict) -> None:
    """Raise EvaluationOnlyCheckpointError if training cannot resume from ``ckpt`` (read from ``path``)."""
    if is_evaluation_only(ckpt):
        raise EvaluationOnlyCheckpointError(
            f"{path} is an evaluation-only checkpoint (no optimizer state): it cannot resume training")


@dataclass(frozen=True)
class CheckpointSpec:
    """What a checkpoint must match to be loaded by this task's config (checked before the env exists)."""

    task: str
    algorithm: str
    """``class_name`` of the algorithm (e.g. ``legged_badminton.algorithms.n_p3o:NP3O``)."""
    actor_hidden_dims: tuple[int, ...]
    critic_hidden_dims: tuple[int, ...]
    needs_cost_critic: bool


def list_checkpoints(run: Path) -> dict[int, Path]:
    """``{N: path}`` of the run's ``model_<N>.pt`` files (temporary files of an unfinished save are not listed)."""
    out = {}
    for p in run.glob("model_*.pt"):
        m = CHECKPOINT_RE.fullmatch(p.name)
        if m and p.is_file():
            out[int(m.group(1))] = p
    return out


def _newest_checkpoint_time(run: Path) -> float:
    return max(p.stat().st_mtime for p in list_checkpoints(run).values())


def newest_run(experiment_dir: Path) -> Path | None:
    """The run whose newest checkpoint is the most recent one (ties: the later name); None without any."""
    runs = [d for d in experiment_dir.iterdir() if d.is_dir() and list_checkpoints(d)] if experiment_dir.is_dir() else []
    if not runs:
        return None
    return max(runs, key=lambda d: (_newest_checkpoint_time(d), d.name))


def committed_policies_root() -> Path:
    """Where the repository ships trained policies: ``resources/policies/``, one folder per task."""
    from legged_badminton import RESOURCES_DIR

    return RESOURCES_DIR / "policies"


def committed_policy_dir(task: str) -> Path:
    """Where the repository ships a trained policy of ``task`` (``resources/policies/<task>/``, README beside it)."""
    return committed_policies_root() / task


def is_committed_policy(path: Path) -> bool:
    """Whether ``path`` lies in the committed policies (outputs made from them must go under logs/ instead)."""
    return Path(path).resolve().is_relative_to(committed_policies_root().resolve())


def resolve_run(logs_root: str | Path, experiment: str, load_run: str | None, task: str,
                note=None) -> Path:
    """The run directory: ``load_run`` by name, or (None / "-1" / "") the newest run with a checkpoint; with no run
    at all, the policy committed under ``resources/policies/<task>/`` (a fresh clone plays, evaluates and resumes
    training from it), with a note."""
    root = Path(logs_root) / experiment
    hint = TRAIN_HINT.format(task=task)
    if load_run in (None, "", "-1"):
        run = newest_run(root)
        committed = committed_policy_dir(task)
        if run is None and committed.is_dir() and list_checkpoints(committed):
            if note is not None:
                note(f"no run of experiment '{experiment}' under {root}: using the committed policy in {committed}")
            return committed
        if run is None:
            where = "no runs" if not root.is_dir() else "no run with a checkpoint"
            raise ConfigError(f"{where} of experiment '{experiment}' under {root}: train one first ({hint})")
        return run
    run = root / load_run
    if "/" in load_run or not run.is_dir():
        have = sorted(d.name for d in root.iterdir() if d.is_dir()) if root.is_dir() else []
        listing = f"runs there: {', '.join(have[-5:])}" if have else "no runs there"
        raise ConfigError(f"--load_run: run {load_run!r} not found under {root} ({listing})")
    return run


def _hidden_dims(state: dict) -> tuple[int, ...]:
    """Hidden layer widths of an rsl-rl MLPModel state dict (every ``mlp.<i>.weight`` but the output layer)."""
    layers = sorted((int(m.group(1)), v) for k, v in state.items() if (m := re.fullmatch(r"mlp\.(\d+)\.weight", k)))
    return tuple(int(w.shape[0]) for _, w in layers[:-1])


def read_checkpoint(path: Path, spec: CheckpointSpec | None = None) -> dict:
    """Load ``path`` on the CPU and check that it is a complete checkpoint matching ``spec``; raise CheckpointError."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as e:
        raise CheckpointError(f"{path}: cannot read ({e.strerror})") from None
    if size == 0:
        raise CheckpointError(f"{path}: empty file")
    try:
        # weights_only: our checkpoints hold tensors, numbers, strings and dicts only; nothing else is unpickled
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # any malformed file: zip, pickle or tensor errors differ by the way it is broken
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint (truncated or corrupt?): {reason[:200]}") from None
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"{path}: not an rsl-rl checkpoint (a {type(ckpt).__name__}, expected a dict)")
    required = [k for k in MODEL_KEYS if not (k in OPTIMIZER_KEYS and is_evaluation_only(ckpt))]
    missing = [k for k in (*required, "iter") if k not in ckpt]
    if missing:
        raise CheckpointError(f"{path}: not an rsl-rl checkpoint, missing {missing}")
    if isinstance(ckpt["iter"], bool) or not isinstance(ckpt["iter"], int) or ckpt["iter"] < 0:
        raise CheckpointError(f"{path}: 'iter' expected an integer >= 0, got {ckpt['iter']!r}")
    if spec is not None:
        _check_spec(path, ckpt, spec)
    return ckpt


def _check_spec(path: Path, ckpt: dict, spec: CheckpointSpec) -> None:
    infos = ckpt.get("infos") if isinstance(ckpt.get("infos"), dict) else {}
    task = infos.get("task")
    if task is not None and task != spec.task:
        raise CheckpointError(f"{path}: a checkpoint of task '{task}', not of '{spec.task}'")
    alg = infos.get("algorithm")
    if alg is not None and alg != spec.algorithm:
        raise CheckpointError(f"{path}: trained with algorithm {alg}, this config uses {spec.algorithm}")
    has_cost = "cost_critic_state_dict" in ckpt
    if has_cost != spec.needs_cost_critic:
        what = "has a cost critic (N-P3O)" if has_cost else "has no cost critic (plain PPO)"
        raise CheckpointError(f"{path}: {what}, this config uses {spec.algorithm}")
    for name, want in (("actor", spec.actor_hidden_dims), ("critic", spec.critic_hidden_dims)):
        state = ckpt[f"{name}_state_dict"]
        got = _hidden_dims(state) if isinstance(state, dict) else None
        if got != tuple(want):
            raise CheckpointError(f"{path}: {name} hidden layers {list(got or [])}, this config has {list(want)}")


def check_against_models(path: Path, ckpt: dict, models: dict[str, torch.nn.Module]) -> None:
    """Compare tensor names and shapes with the built models (``{"actor": module, ...}``) in one line, not rsl-rl's
    multi-line ``load_state_dict`` error. Catches a checkpoint of another observation or action layout."""
    for name, module in models.items():
        saved = ckpt.get(f"{name}_state_dict")
        if not isinstance(saved, dict):
            raise CheckpointError(f"{path}: no {name}_state_dict")
        own = module.state_dict()
        if set(saved) != set(own):
            extra, lack = sorted(set(saved) - set(own)), sorted(set(own) - set(saved))
            raise CheckpointError(f"{path}: {name} parameters differ from this config's (extra {extra[:3]}, "
                                  f"missing {lack[:3]})")
        for key, tensor in own.items():
            if tuple(saved[key].shape) != tuple(tensor.shape):
                raise CheckpointError(f"{path}: {name} {key} has shape {tuple(saved[key].shape)}, this env/config "
                                      f"needs {tuple(tensor.shape)} (a checkpoint of another task or observation set?)")


def select_checkpoint(run: Path, checkpoint: int | None, spec: CheckpointSpec | None,
                      note: Callable[[str], None] = print) -> tuple[Path, dict]:
    """The checkpoint to load from ``run`` and its contents.

    ``checkpoint`` None or -1: the newest one that reads and matches ``spec``; every newer one that does not is
    reported through ``note`` (one line each). An explicit number must itself be good: no fall-back.
    """
    ckpts = list_checkpoints(run)
    if not ckpts:
        raise ConfigError(f"no model_<N>.pt in run {run}")
    if checkpoint not in (None, -1):
        if checkpoint not in ckpts:
            raise ConfigError(f"--checkpoint: model_{checkpoint}.pt not in {run}; have {sorted(ckpts)}")
        return ckpts[checkpoint], read_checkpoint(ckpts[checkpoint], spec)
    errors = []
    for n in sorted(ckpts, reverse=True):
        try:
            ckpt = read_checkpoint(ckpts[n], spec)
        except CheckpointError as e:
            errors.append(str(e))
            note(f"skipping {e}")
            continue
        if errors:
            note(f"falling back to {ckpts[n].name}")
        return ckpts[n], ckpt
    raise CheckpointError(f"no usable checkpoint in {run} ({len(errors)} tried; newest: {errors[0]}); "
                          f"choose another run with --load_run")
