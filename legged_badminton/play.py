"""Play a trained policy: ``python legged_badminton/play.py --task=anymal_reach [--load_run R] [--checkpoint N]``.

Loads the checkpoint (by default the newest loadable one of the run with the newest checkpoint), runs a few envs,
exports the policy (TorchScript ``policy.pt`` and a single-file ONNX ``policy.onnx``) to ``<run>/exported/`` and
writes a rerun recording ``<run>/play.rrd`` of the robot's bodies, the racket sweet spot and the targets. Every
output is written to a temporary file and renamed into place. ``--viewer`` also spawns the rerun viewer.
"""

import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint
from legged_badminton.utils.atomic import atomic_path, check_output_dir, check_output_file
from legged_badminton.utils.cli import add_flag, build_cfgs, cli_notes, int_in, make_parser, run_cli
from legged_badminton.utils.progress import configure_warp_output, note, step_bar


def record_step(rr, env, step: int, num_show: int) -> None:
    """Log one frame: body origins + kinematic tree lines, sweet spot, target."""
    rr.set_time("step", sequence=step)
    rr.set_time("sim_time", duration=step * env.dt)
    bq = env.body_q[:num_show, :, :3].cpu()
    parents = env.body_parent
    for i in range(bq.shape[0]):
        pts = bq[i].numpy()
        rr.log(f"env_{i}/robot/bodies", rr.Points3D(pts, radii=0.03))
        segs = [[pts[p], pts[c]] for c, p in enumerate(parents) if p >= 0]
        rr.log(f"env_{i}/robot/links", rr.LineStrips3D(segs, radii=0.015))
        rr.log(f"env_{i}/robot/sweet_spot", rr.Points3D(env.ee_pos_w[i:i + 1].cpu().numpy(), radii=0.04,
                                                        colors=[[40, 160, 240]]))
        if "swing" in env.command_manager:
            swing = env.command("swing")
            col = [[240, 80, 40]] if bool(swing.has_target[i]) else [[120, 120, 120]]
            rr.log(f"env_{i}/target", rr.Points3D(swing.cur.pos[i:i + 1].cpu().numpy(), radii=0.05, colors=col))


def main(argv=None):
    p = make_parser("Play a trained policy, export it and record it to rerun.", "play", prog="play.py")
    add_flag(p, "--steps", type=int_in(1), default=300, help="control steps to play")
    add_flag(p, "--viewer", action="store_true", help="also spawn the rerun viewer")
    add_flag(p, "--record_envs", type=int_in(1), default=4, help="envs shown in the recording")
    args = p.parse_args(argv)
    configure_warp_output(args.verbose)
    for line in cli_notes(args):
        note(f"[play] {line}")
    if args.num_envs is None:
        args.num_envs = 8
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    ckpt_path, ckpt = choose_checkpoint(args.logs_root, spec.name, train_cfg, lambda m: note(f"[play] {m}"))
    run_dir = ckpt_path.parent
    export_dir = run_dir / "exported"
    # every output location is checked before the env is built
    check_output_dir(run_dir, "run directory")
    check_output_dir(export_dir, "export directory", create_ok=True)
    rrd = check_output_file(run_dir / "play.rrd", "recording")
    import rerun as rr

    from legged_badminton.evaluate import evaluate_policy

    note(f"[play] checkpoint {ckpt_path} (iteration {ckpt['iter']})")
    env_cfg.domain_rand.push_interval_s = None
    env = build_env(spec, env_cfg, device, "[play]")
    runner = build_runner(env, spec.name, train_cfg, device)
    runner.load_checkpoint(ckpt_path, ckpt)
    runner.export_policy_to_jit(str(export_dir), "policy.pt")
    runner.export_policy_to_onnx(str(export_dir), "policy.onnx")
    note(f"[play] exported policy to {export_dir}/policy.pt and policy.onnx")

    num_show = min(args.record_envs, env.num_envs)
    with atomic_path(rrd) as tmp, step_bar(args.steps, "[play] playing") as bar:
        rr.init(f"legged_badminton/{spec.name}", spawn=args.viewer)
        rr.save(str(tmp))
        rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

        def on_step(i, e):
            record_step(rr, e, i, num_show)
            bar.update(1)

        metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps, on_step=on_step)
        rr.disconnect()
    note(f"[play] recording written to {rrd}")
    note(f"[play] {metrics}")
    return {"rrd": rrd, "export_dir": export_dir, "metrics": metrics, "checkpoint": ckpt_path}


def cli(argv=None) -> int:
    return run_cli(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
