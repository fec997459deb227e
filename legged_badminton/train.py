"""Train a registered task: ``python legged_badminton/train.py --task=anymal_reach`` (or ``lb-train``).

Multi-GPU: ``torchrun --nproc_per_node=N legged_badminton/train.py --task=anymal_badminton --distributed``.
Ctrl-C or SIGTERM stops after the iteration under way and saves it (exit 130 / 143); a second one stops at once.
``--max_wall_s S`` does the same, with exit 0, once S seconds have passed since the start (env build included).
"""

import sys
import time
from dataclasses import dataclass
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable without installation
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton import REPO_ROOT
from legged_badminton.errors import ConfigError
from legged_badminton.rl import distributed
from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint, resume_source
from legged_badminton.rl.stop import GracefulStop
from legged_badminton.utils.atomic import check_output_dir
from legged_badminton.utils.checkpoint import check_resumable
from legged_badminton.utils.cli import (EXIT_SIGINT, EXIT_SIGTERM, Stopped, build_cfgs, cli_notes, make_parser,
                                        run_cli, seed_everything)
from legged_badminton.utils.progress import configure_warp_output, note
from legged_badminton.utils.runs import discard_if_unused, manifest, new_run_dir, write_run_params


@dataclass
class TrainResult:
    log_dir: Path | None  # None on ranks other than 0
    runner: object
    iterations: int
    stopped_by: str | None = None  # "SIGINT" / "SIGTERM" / "max_wall_s" when a signal or the budget ended the run

    @property
    def exit_code(self) -> int:
        return {"SIGINT": EXIT_SIGINT, "SIGTERM": EXIT_SIGTERM}.get(self.stopped_by, 0)


def main(argv=None) -> TrainResult:
    started = time.monotonic()
    args = make_parser("Train a legged_badminton task with rsl-rl.", "train", prog="train.py").parse_args(argv)
    configure_warp_output(args.verbose)
    if (args.load_run is not None or args.checkpoint is not None) and not args.resume:
        raise ConfigError("--load_run/--checkpoint choose the checkpoint to resume from, but --resume is not set "
                          "(add --resume, or drop them to start a new run)")
    if args.resume_from_task is not None and not args.resume:
        raise ConfigError(f"--resume_from_task {args.resume_from_task}: chooses the task to resume from, but --resume "
                          "is not set")
    world = distributed.world_from_env(args.distributed)
    say = note if world.is_main else (lambda message: None)
    for line in cli_notes(args):
        say(f"[train] {line}")
    if world.is_distributed and not args.distributed:
        say(f"[train] torchrun detected (WORLD_SIZE={world.size}): training distributed, as with --distributed")
    spec, env_cfg, train_cfg, device = build_cfgs(args, world.rank, distributed.rank_device(args.device, world))
    if world.is_main:  # before anything is computed: the run directory must be creatable
        check_output_dir(Path(args.logs_root) / train_cfg.experiment_name, "--logs_root", create_ok=True)
    distributed.init_process_group(world, device)
    try:
        return _train(args, argv, world, say, spec, env_cfg, train_cfg, device, started)
    finally:
        distributed.shutdown(world)


def _train(args, argv, world, say, spec, env_cfg, train_cfg, device, started: float) -> TrainResult:
    resume = None
    if train_cfg.resume:  # chosen and checked before the env exists and before the new run dir does
        source, source_cfg = resume_source(spec.name, train_cfg, getattr(args, "resume_from_task", None))
        resume = choose_checkpoint(args.logs_root, source, source_cfg, lambda m: say(f"[train] {m}"), world,
                                   flag="--resume_from_task" if source != spec.name else "--resume")
        check_resumable(*resume)  # an evaluation-only checkpoint has no optimizer state to continue
    seed_everything(train_cfg.seed)
    say(f"[train] task={spec.name} device={device} num_envs={env_cfg.num_envs} iterations={train_cfg.max_iterations} "
        f"seed={train_cfg.seed}" + (f" ranks={world.size} (seed + rank per rank)" if world.is_distributed else ""))
    env = build_env(spec, env_cfg, device, "[train]", enabled=world.is_main)
    runner = build_runner(env, spec.name, train_cfg, device, note=say)
    if resume is not None:
        path, ckpt = resume
        runner.load_checkpoint(path, ckpt)
        say(f"[train] resuming from {path} (iteration {ckpt['iter']}): continuing at iteration {runner.next_iteration}")
    log_dir = None
    if world.is_main:
        log_dir = new_run_dir(args.logs_root, train_cfg.experiment_name, train_cfg.run_name)
    try:
        if log_dir is not None:
            info = manifest(spec.name, device, train_cfg.seed, world.size, argv,
                            str(resume[0]) if resume else None, resume[1]["iter"] if resume else None)
            write_run_params(log_dir, env_cfg, train_cfg, runner.cfg, info)
            runner.set_log_dir(log_dir)
            runner.add_git_repo_to_log(str(REPO_ROOT))
        # the budget counts from the start of train.py: what a time-limited job has left for its last save
        budget = None if args.max_wall_s is None else max(0.0, args.max_wall_s - (time.monotonic() - started))
        with GracefulStop(budget_s=budget) as stop:
            try:
                done = runner.learn(train_cfg.max_iterations, init_at_random_ep_len=True, stop=stop)
            except KeyboardInterrupt:
                last = runner.saved[-1] if runner.saved else (resume[0] if resume else None)
                raise Stopped(EXIT_SIGINT, f"[train] stopped at once (second signal): the iteration under way is "
                                           f"lost; last checkpoint: {last or 'none'}") from None
    except BaseException:
        if log_dir is not None and discard_if_unused(log_dir):
            say(f"[train] removed {log_dir}: the run failed before its first iteration")
        raise
    result = TrainResult(log_dir, runner, done, stop.name)
    if stop.requested:
        saved = runner.saved[-1] if runner.saved else None
        say(f"[train] stopped by {stop.name} after iteration {runner.current_learning_iteration}: saved {saved}; "
            f"continue with --resume --load_run {log_dir.name if log_dir else '<run>'}")
    say(f"[train] logs and checkpoints in {log_dir}")
    return result


def cli(argv=None) -> int:
    return run_cli(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
