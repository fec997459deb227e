"""Run directories ``logs/<experiment>/<date>_<time>[_<run_name>]/`` that explain themselves.

Each holds, besides rsl-rl's checkpoints and TensorBoard events: ``params/env.yaml`` and ``params/train.yaml`` (the
resolved configs, term functions as ``module:qualname``), ``params/rsl_rl.yaml`` (the dict handed to rsl-rl),
``run.yaml`` (command line, task, device, seed, world size, package versions, git commit, resume source) and
``git/<repo>.diff`` (commit, status and diff of the project, written by rsl-rl's logger at the first iteration).
"""

from __future__ import annotations

import platform
import shutil
import socket
import sys
from datetime import datetime
from pathlib import Path

from legged_badminton import REPO_ROOT
from legged_badminton.utils.atomic import atomic_write_text
from legged_badminton.utils.serialize import to_yaml


def new_run_dir(logs_root: str | Path, experiment: str, run_name: str = "") -> Path:
    """Create and return a fresh run directory; never one that exists (two runs in the same second get ``-2``...)."""
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    base = stamp + (f"_{run_name}" if run_name else "")
    parent = Path(logs_root) / experiment
    parent.mkdir(parents=True, exist_ok=True)
    for i in range(1, 1000):
        run = parent / (base if i == 1 else f"{base}-{i}")
        try:
            run.mkdir()  # exclusive: the directory is ours only if this call made it
            return run
        except FileExistsError:
            continue
    raise FileExistsError(f"{parent}: 999 runs named {base}")


def discard_if_unused(run: Path) -> bool:
    """Remove ``run`` (made by this process) if it holds neither a checkpoint nor TensorBoard events: a run that
    failed before its first iteration leaves nothing behind. Returns whether it was removed."""
    if any(run.glob("model_*.pt")) or any(run.glob("events.out.tfevents.*")):
        return False
    shutil.rmtree(run, ignore_errors=True)
    return True


def git_state(path: Path = REPO_ROOT) -> dict:
    """Commit and dirty flag of the git checkout holding ``path`` ({} outside one)."""
    try:
        import git

        repo = git.Repo(path, search_parent_directories=True)
        return {"repo": str(repo.working_dir), "commit": repo.head.commit.hexsha, "dirty": repo.is_dirty()}
    except Exception:  # not a checkout, no git binary, detached odd states: the manifest just says nothing
        return {}


def in_git_repo(path: str | Path) -> bool:
    return bool(git_state(Path(path)))


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in ("torch", "warp", "newton", "rsl_rl", "mujoco_warp"):
        module = sys.modules.get(name)
        if module is None:
            try:
                module = __import__(name)
            except ImportError:
                continue
        out[name] = getattr(module, "__version__", None) or _dist_version(name)
    return out


def _dist_version(name: str) -> str | None:
    from importlib import metadata

    for dist in (name, name.replace("_", "-"), {"rsl_rl": "rsl-rl-lib", "warp": "warp-lang"}.get(name, name)):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return None


def manifest(task: str, device: str, seed: int, world_size: int, argv: list[str] | None,
             resumed_from: str | None = None, resumed_iteration: int | None = None) -> dict:
    return {
        "task": task,
        "command": [sys.executable, *(sys.argv if argv is None else [sys.argv[0], *argv])],
        "started": datetime.now().isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "device": device,
        "seed": seed,
        "world_size": world_size,
        "resumed_from": resumed_from,
        "resumed_iteration": resumed_iteration,
        "versions": versions(),
        "git": git_state(),
    }


def write_run_params(run: Path, env_cfg, train_cfg, rsl_rl_cfg: dict, info: dict) -> None:
    """Write ``params/{env,train,rsl_rl}.yaml`` and ``run.yaml`` into ``run`` (each file atomically)."""
    params = run / "params"
    params.mkdir(exist_ok=True)
    atomic_write_text(params / "env.yaml", to_yaml(env_cfg))
    atomic_write_text(params / "train.yaml", to_yaml(train_cfg))
    atomic_write_text(params / "rsl_rl.yaml", to_yaml(rsl_rl_cfg))
    atomic_write_text(run / "run.yaml", to_yaml(info))
