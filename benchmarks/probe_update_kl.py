"""Where an update's KL comes from: per mini-batch, the learning rate, the KL of the new policy against the
rollout's (what rsl-rl's adaptive rate reads) split into its mean and its std part, and the action std (also per
action dimension: which joints still explore).

    python benchmarks/probe_update_kl.py --task anymal_badminton --device cpu --num_envs 256 [--load_run R | --untrained]
        [--iterations 1] [--json OUT.json]

For a diagonal Gaussian, KL(old || new) per action dimension is

    mean part  (mu_old - mu_new)^2 / (2 sigma_new^2)
    std part   log(sigma_new / sigma_old) + sigma_old^2 / (2 sigma_new^2) - 1/2

summed over the dimensions. The KL grows over an update's mini-batches (every one is measured against the rollout's
policy), and rsl-rl shrinks the rate by 1.5 after any mini-batch above twice the target and grows it by 1.5 below
half of it, within [1e-5, 1e-2]. A rate pinned near 1e-5 with the KL still over the target says the policy moves
too far per step at any allowed rate. The probe only reads the rate rule's inputs: training runs unchanged.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402


def kl_parts(old: tuple[torch.Tensor, torch.Tensor], new: tuple[torch.Tensor, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Per sample (B,): ``mean`` and ``std`` parts of KL(old || new) of diagonal Gaussians (mean, std) of shape
    (B, A), summed over the A dimensions, and ``per_dim_mean`` (A,), the mean part averaged over the batch."""
    m1, s1 = (x.detach() for x in old)
    m2, s2 = (x.detach() for x in new)
    mean_part = (m1 - m2) ** 2 / (2.0 * s2**2)
    std_part = torch.log(s2 / s1) + s1**2 / (2.0 * s2**2) - 0.5
    return {"mean": mean_part.sum(-1), "std": std_part.sum(-1),
            "per_dim_mean": mean_part.mean(0)}


def main(argv=None) -> dict:
    from legged_badminton.errors import ConfigError
    from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint
    from legged_badminton.utils.atomic import atomic_write_text, check_output_file
    from legged_badminton.utils.cli import add_flag, build_cfgs, int_in, make_parser, seed_everything
    from legged_badminton.utils.progress import configure_warp_output, note

    p = make_parser("The KL of each mini-batch of an update, split into its mean and std parts.", "evaluate",
                    prog="python benchmarks/probe_update_kl.py")
    add_flag(p, "--iterations", type=int_in(1), default=1, help="training iterations to probe")
    add_flag(p, "--untrained", action="store_true", help="fresh networks (seeded by --seed) instead of a checkpoint")
    add_flag(p, "--json", help="also write the table as JSON")
    args = p.parse_args(argv)
    if args.untrained and (args.load_run is not None or args.checkpoint is not None):
        raise ConfigError("--untrained probes no checkpoint; drop --load_run / --checkpoint")
    configure_warp_output(args.verbose)
    out = check_output_file(args.json, "--json") if args.json else None
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    seed_everything(env_cfg.seed)
    env = build_env(spec, env_cfg, device, "[kl]")
    runner = build_runner(env, spec.name, train_cfg, device)
    checkpoint = "untrained"
    if not args.untrained:
        path, ckpt = choose_checkpoint(args.logs_root, spec.name, train_cfg, lambda m: note(f"[kl] {m}"))
        runner.load_checkpoint(path, ckpt)
        checkpoint = str(path)
    alg = runner.alg
    if not hasattr(alg, "_adapt_learning_rate"):
        raise ConfigError(f"probe_update_kl: {type(alg).__name__} has no _adapt_learning_rate to probe (N-P3O has)")
    rate_rule = alg._adapt_learning_rate
    rows = []

    def probed(old, new):
        parts = kl_parts(old, new)
        total = parts["mean"] + parts["std"]
        rows.append({"iteration": runner.current_learning_iteration, "learning_rate": alg.learning_rate,
                     "kl": float(total.mean()), "kl_mean_part": float(parts["mean"].mean()),
                     "kl_std_part": float(parts["std"].mean()), "kl_p99": float(total.quantile(0.99)),
                     "std_mean": float(old[1].mean()), "std_min": float(old[1].min()),
                     "per_dim_mean_part": [round(float(v), 6) for v in parts["per_dim_mean"]],
                     "per_dim_std": [round(float(v), 5) for v in old[1].mean(0)]})
        rate_rule(old, new)

    alg._adapt_learning_rate = probed
    runner.learn(num_learning_iterations=args.iterations)
    for r in rows:
        print(f"it {r['iteration']:5d}  lr {r['learning_rate']:.2e}  KL {r['kl']:.4f} (mean {r['kl_mean_part']:.4f}, "
              f"std {r['kl_std_part']:.4f}, p99 {r['kl_p99']:.3f})  std {r['std_mean']:.3f} (min {r['std_min']:.3f})",
              file=sys.stderr)
    result = {"task": spec.name, "checkpoint": checkpoint, "num_envs": env.num_envs, "seed": env_cfg.seed,
              "desired_kl": alg.desired_kl, "action_names": list(getattr(env, "joint_names", [])), "mini_batches": rows}
    if out is not None:
        atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from legged_badminton.utils.cli import run_cli

    sys.exit(run_cli(main))
