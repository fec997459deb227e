"""Velocity tracking of a trained anymal_locomotion policy: fixed commands, the base velocity the robot reaches.

    python benchmarks/eval_locomotion.py --task anymal_locomotion --device cpu --num_envs 32 [--load_run R]
        [--checkpoint N] [--seconds 6] [--settle 2] [--json OUT.json]

Every command of :data:`COMMANDS` (v_x, v_y, ω_z in the base's yaw frame) is held for ``--seconds`` from a reset of
all envs, noise, domain randomization and pushes off (the play config). Reported per command: the mean base
velocity after ``--settle`` seconds over the envs that did not fall, the planar speed error, and the share of envs
that fell. A command's row with ``reached`` near ``commanded`` says the robot walks at that speed in this simulation.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

# standing, forward at the speeds badminton needs, backward, sideways, turning, and a curve
COMMANDS = [(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0), (-0.5, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, -0.5, 0.0),
            (0.0, 0.0, 1.0), (1.0, 0.0, 0.5)]


def track(env, actor, command: tuple[float, float, float], steps: int, settle: int,
          term_name: str = "velocity") -> dict:
    """Hold ``command`` in every env for ``steps`` control steps from a reset; statistics after ``settle`` steps.

    The term's ranges are narrowed to the command itself, so the reset (and any reset of a fallen env) draws exactly
    it and the policy observes it from the first step."""
    term = env.command(term_name)
    term.cfg = dataclasses.replace(term.cfg, lin_vel_x=(command[0],) * 2, lin_vel_y=(command[1],) * 2,
                                   ang_vel_z=(command[2],) * 2, resample_s=(1e6, 1e6), standing_ratio=0.0,
                                   small_speed=0.0)
    obs = env.reset()
    alive = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)
    vel_sum = torch.zeros(env.num_envs, 3, device=env.device)
    for k in range(steps):
        with torch.no_grad():
            obs, _, dones, extras = env.step(actor(obs))
        timeouts = extras.get("time_outs", torch.zeros_like(dones)).bool()
        alive &= ~(dones.bool() & ~timeouts)
        if k >= settle:
            vel_sum += torch.cat([env.base_lin_vel[:, :2], env.base_ang_vel[:, 2:3]], dim=1)
    cmd = torch.tensor(command, dtype=torch.float32, device=env.device)
    reached = (vel_sum / max(steps - settle, 1))[alive]
    if len(reached):
        mean = reached.mean(0)
        err = float(torch.linalg.vector_norm(reached[:, :2] - cmd[:2], dim=1).mean())
    else:
        mean, err = torch.full((3,), float("nan")), float("nan")
    return {"commanded": list(command), "reached": [round(float(x), 3) for x in mean],
            "planar_speed_error": round(err, 3), "yaw_rate_error": round(abs(float(mean[2]) - command[2]), 3),
            "fell": round(float((~alive).float().mean()), 3), "envs": env.num_envs}


def main(argv=None) -> dict:
    from legged_badminton.envs.play_config import play_env_cfg
    from legged_badminton.errors import ConfigError
    from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint
    from legged_badminton.utils.atomic import atomic_write_text, check_output_file
    from legged_badminton.utils.cli import add_flag, build_cfgs, make_parser, seed_everything
    from legged_badminton.utils.progress import configure_warp_output, note

    p = make_parser("Velocity tracking of a trained locomotion policy, command by command.", "evaluate",
                    prog="python benchmarks/eval_locomotion.py")
    add_flag(p, "--seconds", type=float, default=6.0, help="how long each command is held [s]")
    add_flag(p, "--settle", type=float, default=2.0, help="seconds left out of the statistics after the reset")
    add_flag(p, "--json", help="also write the table as JSON")
    args = p.parse_args(argv)
    if not 0 <= args.settle < args.seconds:
        raise ConfigError(f"--settle: expected 0 <= settle < --seconds ({args.seconds}), got {args.settle}")
    configure_warp_output(args.verbose)
    out = check_output_file(args.json, "--json") if args.json else None
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    if "velocity" not in env_cfg.commands:
        raise ConfigError(f"eval_locomotion: task {spec.name} has no 'velocity' command "
                          f"(commands: {', '.join(env_cfg.commands) or 'none'})")
    env_cfg = play_env_cfg(env_cfg)
    seed_everything(env_cfg.seed)
    env = build_env(spec, env_cfg, device, "[loco]")
    runner = build_runner(env, spec.name, train_cfg, device)
    path, ckpt = choose_checkpoint(args.logs_root, spec.name, train_cfg, lambda m: note(f"[loco] {m}"))
    runner.load_checkpoint(path, ckpt, training=False)
    actor = runner.get_inference_policy(device)
    steps, settle = round(args.seconds / env.dt), round(args.settle / env.dt)
    rows = [track(env, actor, c, steps, settle) for c in COMMANDS]
    for r in rows:
        c, v = r["commanded"], r["reached"]
        print(f"cmd ({c[0]:+.1f}, {c[1]:+.1f}, {c[2]:+.1f})  reached ({v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f})  "
              f"planar error {r['planar_speed_error']:.2f} m/s  fell {r['fell']:.0%}", file=sys.stderr)
    result = {"task": spec.name, "checkpoint": str(path), "iteration": int(ckpt["iter"]), "seed": env_cfg.seed,
              "seconds": args.seconds, "settle": args.settle, "rows": rows}
    if out is not None:
        atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from legged_badminton.utils.cli import run_cli

    sys.exit(run_cli(main))
