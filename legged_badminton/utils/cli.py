"""Command-line plumbing shared by train.py and play.py.

Order of precedence, lowest first, each step explicit and printed: the task's config factories -> device-sized
defaults (CPU: a small smoke-sized run; CUDA: the paper's 4096 envs) -> command-line overrides. Nothing after the
CLI step changes a value.
"""

from __future__ import annotations

import argparse
import os
import re
from datetime import datetime
from pathlib import Path

import torch

from legged_badminton import LOGS_DIR
from legged_badminton.errors import ConfigError, LeggedBadmintonError

CPU_DEFAULTS = {"num_envs": 8, "max_iterations": 3, "num_steps_per_env": 24}
CUDA_DEFAULTS = {"num_envs": 4096}


def make_parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--task", required=True, help="registered task name")
    p.add_argument("--num_envs", type=int, help="number of parallel environments")
    p.add_argument("--seed", type=int, help="random seed (env and policy)")
    p.add_argument("--max_iterations", type=int, help="training iterations")
    p.add_argument("--device", help="'cuda', 'cuda:N' or 'cpu' (default: cuda if available)")
    p.add_argument("--headless", action="store_true", help="no viewer")
    p.add_argument("--resume", action="store_true", help="resume from a checkpoint (see --load_run/--checkpoint)")
    p.add_argument("--load_run", help="run directory name under logs/<experiment>/ ('-1' or omitted: newest by time)")
    p.add_argument("--checkpoint", type=int, help="checkpoint iteration ('-1' or omitted: the latest of that run)")
    p.add_argument("--experiment_name", help="logs/<experiment_name>/")
    p.add_argument("--run_name", help="suffix of the run directory")
    p.add_argument("--logs_root", default=str(LOGS_DIR), help=argparse.SUPPRESS)
    return p


def resolve_device(requested: str | None) -> str:
    if requested is None:
        return "cuda:0" if torch.cuda.is_available() else "cpu"
    if not re.fullmatch(r"cpu|cuda(:\d+)?", requested):
        raise ConfigError(f"--device: expected 'cpu', 'cuda' or 'cuda:N', got {requested!r}")
    if requested.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"--device: {requested!r} requested but CUDA is not available on this machine")
    return "cuda:0" if requested == "cuda" else requested


def build_cfgs(args) -> tuple:
    """Task spec, env cfg and train cfg with device defaults and CLI overrides applied (in that order)."""
    from legged_badminton.envs import get_task

    spec = get_task(args.task)
    env_cfg, train_cfg = spec.env_cfg(), spec.train_cfg()
    device = resolve_device(args.device)
    sized = CPU_DEFAULTS if device == "cpu" else CUDA_DEFAULTS
    env_cfg.num_envs = sized["num_envs"]
    if "max_iterations" in sized:
        train_cfg.max_iterations = sized["max_iterations"]
    if "num_steps_per_env" in sized:
        train_cfg.num_steps_per_env = sized["num_steps_per_env"]
    # command-line overrides: last, never overwritten afterwards
    if args.num_envs is not None:
        env_cfg.num_envs = args.num_envs
    if args.seed is not None:
        env_cfg.seed = args.seed
        train_cfg.seed = args.seed
    for key in ("max_iterations", "experiment_name", "run_name", "load_run", "checkpoint"):
        val = getattr(args, key, None)
        if val is not None:
            setattr(train_cfg, key, val if key != "load_run" else str(val))
    if args.resume:
        train_cfg.resume = True
    env_cfg.validate()
    train_cfg.__post_init__()
    return spec, env_cfg, train_cfg, device


def new_run_dir(logs_root: str, experiment: str, run_name: str) -> Path:
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    name = stamp + (f"_{run_name}" if run_name else "")
    return Path(logs_root) / experiment / name


def find_checkpoint(logs_root: str, experiment: str, load_run: str = "-1", checkpoint: int = -1) -> Path:
    """The checkpoint to load. ``load_run='-1'``: the run directory modified most recently (by time, not by name);
    ``checkpoint=-1``: the highest ``model_<N>.pt`` in it."""
    root = Path(logs_root) / experiment
    if not root.is_dir():
        raise ConfigError(f"--load_run: no runs under {root}")
    if load_run in (None, "-1", ""):
        runs = [d for d in root.iterdir() if d.is_dir() and any(d.glob("model_*.pt"))]
        if not runs:
            raise ConfigError(f"--load_run: no run with a checkpoint under {root}")
        run = max(runs, key=lambda d: d.stat().st_mtime)
    else:
        run = root / load_run
        if not run.is_dir():
            raise ConfigError(f"--load_run: run {load_run!r} not found under {root}")
    ckpts = {int(m.group(1)): p for p in run.glob("model_*.pt") if (m := re.fullmatch(r"model_(\d+)\.pt", p.name))}
    if not ckpts:
        raise ConfigError(f"--checkpoint: no model_<N>.pt in {run}")
    if checkpoint in (None, -1):
        return ckpts[max(ckpts)]
    if checkpoint not in ckpts:
        raise ConfigError(f"--checkpoint: model_{checkpoint}.pt not in {run}; have {sorted(ckpts)}")
    return ckpts[checkpoint]


def run_cli(main, argv=None) -> int:
    """Run ``main(argv)``; typed errors become one line on stderr and exit code 2."""
    import sys

    try:
        main(argv)
    except LeggedBadmintonError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def seed_everything(seed: int) -> None:
    import random

    import numpy as np

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    os.environ["PYTHONHASHSEED"] = str(seed)
