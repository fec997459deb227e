"""Evaluation of a trained policy with the project's own metrics.

``evaluate_policy(env, policy, num_steps)`` rolls the deterministic policy and collects the per-swing reach errors
that the swing command records (``env.command('swing').swing_results()``); the success criterion is its ``success_radius``
(0.1 m) at the commanded time.
CLI: ``python -m legged_badminton.evaluate --task anymal_reach [--load_run R] [--num_envs N] [--steps S] [--out F]``
(or ``lb-evaluate``): stdout carries the metrics as JSON and nothing else (progress and model printouts go to
stderr); undefined metrics (no swing) are ``null``; ``--out`` is checked before the evaluation and written
atomically.
"""

from __future__ import annotations

import contextlib
import json
import math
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


def json_safe(metrics: dict) -> dict:
    """Non-finite floats become None (JSON null): ``NaN`` is not JSON and breaks strict parsers."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}


def main(argv=None):
    from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint
    from legged_badminton.utils.atomic import atomic_write_text, check_output_file
    from legged_badminton.utils.cli import add_flag, build_cfgs, cli_notes, int_in, make_parser
    from legged_badminton.utils.progress import configure_warp_output, note, step_bar

    p = make_parser("Evaluate a trained policy (deterministic actions).", "evaluate",
                    prog="python -m legged_badminton.evaluate")
    add_flag(p, "--steps", type=int_in(1), default=1000, help="control steps to evaluate")
    add_flag(p, "--out", help="also write the metrics as JSON to this file")
    args = p.parse_args(argv)
    configure_warp_output(args.verbose)
    for line in cli_notes(args):
        note(f"[evaluate] {line}")
    out = check_output_file(args.out, "--out") if args.out else None
    # stdout is the JSON result only: rsl-rl's model printouts and anything else go to stderr meanwhile
    with contextlib.redirect_stdout(sys.stderr):
        spec, env_cfg, train_cfg, device = build_cfgs(args)
        ckpt_path, ckpt = choose_checkpoint(args.logs_root, spec.name, train_cfg, lambda m: note(f"[evaluate] {m}"))
        note(f"[evaluate] checkpoint {ckpt_path} (iteration {ckpt['iter']})")
        env_cfg.domain_rand.push_interval_s = None
        env = build_env(spec, env_cfg, device, "[evaluate]")
        runner = build_runner(env, spec.name, train_cfg, device)
        runner.load_checkpoint(ckpt_path, ckpt)
        with step_bar(args.steps, "[evaluate]") as bar:
            metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps,
                                      on_step=lambda i, e: bar.update(1))
    metrics["checkpoint"] = str(ckpt_path)
    metrics["seed"] = env_cfg.seed
    metrics = json_safe(metrics)
    text = json.dumps(metrics, indent=2, allow_nan=False)
    if out is not None:
        atomic_write_text(out, text + "\n")
    print(text)
    return metrics


def cli(argv=None) -> int:
    from legged_badminton.utils.cli import run_cli

    return run_cli(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
