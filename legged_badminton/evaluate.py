"""Evaluation of a trained policy with the project's own metrics.

``evaluate_policy(env, policy, num_steps)`` rolls the deterministic policy and collects the per-swing reach errors
that the swing command records (``env.command('swing').swing_results()``); the success criterion is its ``success_radius``
(0.1 m) at the commanded time.
CLI: ``python -m legged_badminton.evaluate --task anymal_reach [--load_run R] [--num_envs N] [--steps S]``.
"""

from __future__ import annotations

import json
import sys

import torch


@torch.inference_mode()
def evaluate_policy(env, policy, num_steps: int, on_step=None) -> dict:
    errors, terminated, episodes = [], 0, 0
    swing = env.command("swing") if "swing" in env.command_manager else None
    obs = env.get_observations()
    for i in range(num_steps):
        obs, _, dones, extras = env.step(policy(obs))
        if swing is not None:
            errors.append(swing.swing_results()["position_error"].cpu())
        terminated += int((dones & ~extras["time_outs"]).sum())
        episodes += int(dones.sum())
        if on_step is not None:
            on_step(i, env)
    e = torch.cat(errors) if errors else torch.zeros(0)
    radius = swing.cfg.success_radius if swing is not None else 0.1
    return {
        "swings": int(e.numel()),
        "success_rate": float((e < radius).float().mean()) if e.numel() else float("nan"),
        "reach_error_mean": float(e.mean()) if e.numel() else float("nan"),
        "reach_error_median": float(e.median()) if e.numel() else float("nan"),
        "episodes_ended": episodes,
        "falls": terminated,
        "steps": num_steps,
        "num_envs": env.num_envs,
    }


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a == "--suite" or a.startswith("--suite=") for a in argv):  # the paper suite has its own options
        from legged_badminton.evaluation.cli import main as suite_main

        return suite_main(argv)
    from legged_badminton.utils.cli import build_cfgs, find_checkpoint, make_parser

    p = make_parser("Evaluate a trained policy (deterministic actions).")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--out", help="write the metrics as JSON here")
    args = p.parse_args(argv)
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    from rsl_rl.runners import OnPolicyRunner

    ckpt = find_checkpoint(args.logs_root, train_cfg.experiment_name, train_cfg.load_run, train_cfg.checkpoint)
    env_cfg.domain_rand.push_interval_s = None
    env = spec.env_class(env_cfg, device=device, headless=True)
    runner = OnPolicyRunner(env, train_cfg.to_rsl_rl(), None, device=device)
    runner.load(str(ckpt), map_location=device)
    metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps)
    metrics["checkpoint"] = str(ckpt)
    metrics["seed"] = env_cfg.seed
    print(json.dumps(metrics, indent=2))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(metrics, f, indent=2)
    return metrics


if __name__ == "__main__":
    from legged_badminton.utils.cli import run_cli

    sys.exit(run_cli(main))
