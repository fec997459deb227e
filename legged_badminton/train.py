"""Train a registered task: ``python legged_badminton/train.py --task=anymal_reach``."""

import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable without installation
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.utils.cli import build_cfgs, find_checkpoint, make_parser, new_run_dir, run_cli, seed_everything


def main(argv=None):
    args = make_parser("Train a legged_badminton task with rsl-rl.").parse_args(argv)
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    seed_everything(train_cfg.seed)
    from rsl_rl.runners import OnPolicyRunner

    print(f"[train] task={spec.name} device={device} num_envs={env_cfg.num_envs} "
          f"iterations={train_cfg.max_iterations} seed={train_cfg.seed}")
    resume_path = None
    if train_cfg.resume:  # resolve before the new run dir exists, so "newest run" means an earlier one
        resume_path = find_checkpoint(args.logs_root, train_cfg.experiment_name, train_cfg.load_run, train_cfg.checkpoint)
    env = spec.env_class(env_cfg, device=device, headless=args.headless)
    log_dir = new_run_dir(args.logs_root, train_cfg.experiment_name, train_cfg.run_name)
    runner = OnPolicyRunner(env, train_cfg.to_rsl_rl(), str(log_dir), device=device)
    if resume_path is not None:
        print(f"[train] resuming from {resume_path}")
        runner.load(str(resume_path))
    try:
        runner.learn(num_learning_iterations=train_cfg.max_iterations, init_at_random_ep_len=True)
    except KeyboardInterrupt:  # Ctrl-C or `timeout --signal=INT`: keep the iterations done since the last save
        path = log_dir / f"model_{runner.current_learning_iteration}.pt"
        runner.save(str(path))
        print(f"[train] interrupted: saved {path}")
    print(f"[train] logs and checkpoints in {log_dir}")
    return log_dir


if __name__ == "__main__":
    sys.exit(run_cli(main))
