"""Command-line plumbing shared by train.py, play.py, evaluate.py, the perception CLI and the benchmarks.

Flags are snake_case (``--num_envs``, as legged_gym and Isaac Lab users type them); ``add_flag`` also registers the
kebab-case spelling (``--num-envs``), which help does not list. A bad flag or value is one line on stderr and exit
code 2 (``Parser.error``), as is every typed error of the package (``run_cli``).

Order of precedence, lowest first, each step explicit: the task's config factories -> device-sized defaults (CPU: a
small smoke-sized run; CUDA: the paper's 4096 envs) -> command-line overrides. Nothing after the CLI step changes a
value.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path

import torch

from legged_badminton import LOGS_DIR
from legged_badminton.errors import ConfigError, LeggedBadmintonError

CPU_DEFAULTS = {"num_envs": 8, "max_iterations": 3, "num_steps_per_env": 24}
CUDA_DEFAULTS = {"num_envs": 4096}
SEED_LIMIT = 2**32
EXIT_USAGE = 2
EXIT_SIGINT = 130  # 128 + SIGINT, the shell's convention for a run stopped by Ctrl-C
EXIT_SIGTERM = 143  # 128 + SIGTERM


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Shows each option under its first (canonical, snake_case) spelling only."""

    def _format_action_invocation(self, action):
        if not action.option_strings or len(action.option_strings) == 1:
            return super()._format_action_invocation(action)
        first = argparse.Action(option_strings=action.option_strings[:1], dest=action.dest, nargs=action.nargs,
                                metavar=action.metavar)
        return super()._format_action_invocation(first)


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error: ``<prog>: error: <message> (see --help)`` and exit code 2."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        # argparse names an option by all its spellings ("--num_envs/--num-envs"): keep the canonical one
        message = re.sub(r"(--[A-Za-z0-9_]+)/--[A-Za-z0-9-]+", r"\1", message)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def flag_spellings(name: str) -> list[str]:
    """``--num_envs`` -> ``["--num_envs", "--num-envs"]`` (the canonical spelling first)."""
    canonical = "--" + name.lstrip("-").replace("-", "_")
    kebab = canonical.replace("_", "-")
    return [canonical] if kebab == canonical else [canonical, "--" + kebab[2:]]


def add_flag(parser: argparse.ArgumentParser, name: str, **kwargs) -> argparse.Action:
    """Register ``--snake_case`` and its ``--kebab-case`` spelling for one option (dest: the snake_case name)."""
    spellings = flag_spellings(name)
    kwargs.setdefault("dest", spellings[0][2:])
    return parser.add_argument(*spellings, **kwargs)


# ------------------------------------------------------------------------------------------------ value types
def int_in(lo: int, hi: int | None = None, what: str = "an integer"):
    """argparse type: an integer in [lo, hi) (hi None: no upper bound)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < lo or (hi is not None and value >= hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi})"
            raise argparse.ArgumentTypeError(f"expected {what} {rng}, got {value}")
        return value

    return parse


def finite_float(lo: float | None = None, lo_open: bool = True):
    """argparse type: a finite float (``nan``/``inf`` rejected), optionally > lo (or >= lo)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text}")
        if lo is not None and not (value > lo if lo_open else value >= lo):
            raise argparse.ArgumentTypeError(f"expected a number {'>' if lo_open else '>='} {lo}, got {value}")
        return value

    return parse


SEED = int_in(0, SEED_LIMIT, "an integer seed")


# ------------------------------------------------------------------------------------------------ the parsers
def add_compile_mode_flag(p, default: str | None = None) -> None:
    """``--compile_mode``: ``EnvCfg.torch_compile_mode`` of the env's compiled torch stages ("reduce-overhead":
    replayed as CUDA graphs, "auto": that on CUDA); ``default`` None keeps the task's."""
    from legged_badminton.envs.base.config import TORCH_COMPILE_MODES

    add_flag(p, "--compile_mode", choices=TORCH_COMPILE_MODES, default=default,
             help="EnvCfg.torch_compile_mode of the env's compiled torch stages (reduce-overhead: replayed as CUDA "
                  "graphs; auto: reduce-overhead on CUDA" + ("; default: the task's)" if default is None else ")"))


def add_model_compile_flag(p) -> None:
    """``--model_compile``: ``TrainCfg.model_compile``, torch.compile of the actor and critics (default: off)."""
    from legged_badminton.rl.config import MODEL_COMPILE_MODES

    add_flag(p, "--model_compile", choices=[m for m in MODEL_COMPILE_MODES if m is not None],
             help="torch.compile the actor and critics (TrainCfg.model_compile; default: not compiled)")


def make_parser(description: str, kind: str = "train", prog: str | None = None) -> Parser:
    """The shared flags of ``train`` (also ``--max_iterations --resume --distributed``), ``play`` and ``evaluate``."""
    if kind not in ("train", "play", "evaluate"):
        raise ValueError(f"make_parser kind: expected train, play or evaluate, got {kind!r}")
    p = Parser(description=description, prog=prog)
    add_flag(p, "--task", required=True, help="registered task name")
    add_flag(p, "--num_envs", type=int_in(1), help="number of parallel environments (per GPU with --distributed)")
    add_flag(p, "--seed", type=SEED, help="random seed of env and policy, in [0, 2^32)")
    add_flag(p, "--device", help="'cuda', 'cuda:N' or 'cpu' (default: cuda if available)")
    add_flag(p, "--experiment_name", help="logs/<experiment_name>/ (default: the task's)")
    add_compile_mode_flag(p)
    if kind == "train":
        add_flag(p, "--max_iterations", type=int_in(0), help="training iterations")
        add_flag(p, "--resume", action="store_true", help="continue from a checkpoint (see --load_run/--checkpoint)")
        add_model_compile_flag(p)
        add_flag(p, "--resume_from_task",
                 help="with --resume: start from a checkpoint of this other task (its runs under logs/, else its "
                      "committed policy; the same networks), e.g. a reward variant continued from the main task")
        add_flag(p, "--run_name", help="suffix of the new run directory")
        add_flag(p, "--max_wall_s", type=finite_float(0.0),
                 help="wall-clock budget in seconds from the start of train.py: the iteration under way when it runs "
                      "out finishes and is saved (exit 0), as on a first SIGINT")
        add_flag(p, "--distributed", action="store_true",
                 help="multi-GPU under torchrun: one env per rank on cuda:LOCAL_RANK (implied by torchrun's WORLD_SIZE)")
    load_help = "run to resume" if kind == "train" else "run to load"
    add_flag(p, "--load_run", help=f"{load_help}, a directory name under logs/<experiment>/ "
                                   "(default: the run with the newest checkpoint)")
    add_flag(p, "--checkpoint", type=int_in(-1), help="checkpoint iteration N of model_<N>.pt "
                                                      "(default: the newest loadable one)")
    add_flag(p, "--verbose", action="store_true", help="also print Warp's per-module load lines")
    add_flag(p, "--logs_root", default=str(LOGS_DIR), help=argparse.SUPPRESS)
    # there is no viewer in training or evaluation: the flag is kept for old scripts and does nothing (see cli_notes)
    add_flag(p, "--headless", action="store_true", help=argparse.SUPPRESS)
    return p


def cli_notes(args) -> list[str]:
    """One-line warnings about flags that are accepted but have no effect."""
    notes = []
    if getattr(args, "headless", False):
        notes.append("--headless is ignored: nothing opens a window (play.py records to a file; --viewer opens rerun)")
    return notes


def resolve_device(requested: str | None) -> str:
    if requested is None:
        return "cuda:0" if torch.cuda.is_available() else "cpu"
    if not re.fullmatch(r"cpu|cuda(:\d+)?", requested):
        raise ConfigError(f"--device: expected 'cpu', 'cuda' or 'cuda:N', got {requested!r}")
    if requested.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ConfigError(f"--device: {requested!r} requested but CUDA is not available on this machine")
        index = int(requested.split(":")[1]) if ":" in requested else 0
        if index >= torch.cuda.device_count():
            raise ConfigError(f"--device: {requested!r} requested but this machine has {torch.cuda.device_count()} "
                              f"CUDA device(s)")
    return "cuda:0" if requested == "cuda" else requested


def build_cfgs(args, rank: int = 0, device: str | None = None) -> tuple:
    """Task spec, env cfg and train cfg with device defaults and CLI overrides applied (in that order).

    ``rank`` (distributed training) offsets the seed of env and policy (``seed + rank``); ``device``, if given,
    replaces ``--device`` (a rank's ``cuda:LOCAL_RANK``).
    """
    from legged_badminton.envs import get_task

    spec = get_task(args.task)
    env_cfg, train_cfg = spec.env_cfg(), spec.train_cfg()
    device = device or resolve_device(getattr(args, "device", None))
    sized = CPU_DEFAULTS if device == "cpu" else CUDA_DEFAULTS
    env_cfg.num_envs = sized["num_envs"]
    if "max_iterations" in sized:
        train_cfg.max_iterations = sized["max_iterations"]
    if "num_steps_per_env" in sized:
        train_cfg.num_steps_per_env = sized["num_steps_per_env"]
    # command-line overrides: last, never overwritten afterwards
    if getattr(args, "num_envs", None) is not None:
        env_cfg.num_envs = args.num_envs
    if getattr(args, "compile_mode", None) is not None:
        env_cfg.torch_compile_mode = args.compile_mode
    if getattr(args, "model_compile", None) is not None:
        train_cfg.model_compile = args.model_compile
    if getattr(args, "seed", None) is not None:
        env_cfg.seed = args.seed
        train_cfg.seed = args.seed
    for key in ("max_iterations", "experiment_name", "run_name", "load_run", "checkpoint"):
        val = getattr(args, key, None)
        if val is not None:
            setattr(train_cfg, key, val if key != "load_run" else str(val))
    if getattr(args, "resume", False):
        train_cfg.resume = True
    if rank:
        if train_cfg.seed + rank >= SEED_LIMIT:
            raise ConfigError(f"--seed: seed + rank must stay below 2^32, got {train_cfg.seed} + {rank}")
        env_cfg.seed = env_cfg.seed + rank
        train_cfg.seed = train_cfg.seed + rank
    env_cfg.validate()
    train_cfg.validate()
    train_cfg.check_rollout(env_cfg.num_envs)
    return spec, env_cfg, train_cfg, device


def find_checkpoint(logs_root: str, experiment: str, load_run: str | None = "-1", checkpoint: int | None = -1,
                    task: str | None = None) -> Path:
    """Path of the checkpoint to load (not read): ``load_run`` by name or the run with the newest checkpoint,
    ``checkpoint`` by number or the highest ``model_<N>.pt``. See ``utils/checkpoint.py`` for validated selection."""
    from legged_badminton.utils.checkpoint import list_checkpoints, resolve_run

    run = resolve_run(logs_root, experiment, load_run, task or experiment)
    ckpts = list_checkpoints(run)
    if not ckpts:
        raise ConfigError(f"no model_<N>.pt in run {run}")
    if checkpoint in (None, -1):
        return ckpts[max(ckpts)]
    if checkpoint not in ckpts:
        raise ConfigError(f"--checkpoint: model_{checkpoint}.pt not in {run}; have {sorted(ckpts)}")
    return ckpts[checkpoint]


class Stopped(Exception):
    """Raised by a CLI's main to end with a given exit code after it has reported why (a signal, an interrupt)."""

    def __init__(self, code: int, message: str = ""):
        super().__init__(message)
        self.code = code


def run_cli(main, argv=None) -> int:
    """Run ``main(argv)``; typed errors become one line on stderr and exit code 2, Ctrl-C exit code 130.

    A result with an ``exit_code`` attribute (train's, after a signal stopped it) sets the exit code.
    """
    try:
        result = main(argv)
    except LeggedBadmintonError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except Stopped as e:
        if str(e):
            print(str(e), file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_SIGINT
    code = getattr(result, "exit_code", 0)
    return code if isinstance(code, int) else 0


def seed_everything(seed: int) -> None:
    import random

    import numpy as np

    if not (isinstance(seed, int) and 0 <= seed < SEED_LIMIT):
        raise ConfigError(f"seed: expected an integer in [0, 2^32), got {seed!r}")
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    os.environ["PYTHONHASHSEED"] = str(seed)
