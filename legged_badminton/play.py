"""Play a trained policy: ``python legged_badminton/play.py --task=anymal_reach [--load_run R] [--checkpoint N]``.

Loads the checkpoint (newest run by time by default), runs a few envs, exports the policy (TorchScript and ONNX,
through rsl-rl) to ``<run>/exported/`` and writes a rerun recording ``<run>/play.rrd`` of the robot's bodies,
the racket sweet spot and the targets. Saving works headless; ``--viewer`` also spawns the rerun viewer.
"""

import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.utils.cli import build_cfgs, find_checkpoint, make_parser, run_cli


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
    p = make_parser("Play a trained policy, export it and record it to rerun.")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--viewer", action="store_true", help="also spawn the rerun viewer")
    p.add_argument("--record_envs", type=int, default=4, help="envs shown in the recording")
    args = p.parse_args(argv)
    if args.num_envs is None:
        args.num_envs = 8
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    import rerun as rr
    from rsl_rl.runners import OnPolicyRunner

    from legged_badminton.evaluate import evaluate_policy

    ckpt = find_checkpoint(args.logs_root, train_cfg.experiment_name, train_cfg.load_run, train_cfg.checkpoint)
    run_dir = ckpt.parent
    env_cfg.domain_rand.push_interval_s = None
    env = spec.env_class(env_cfg, device=device, headless=not args.viewer)
    runner = OnPolicyRunner(env, train_cfg.to_rsl_rl(), None, device=device)
    runner.load(str(ckpt), map_location=device)
    export_dir = run_dir / "exported"
    runner.export_policy_to_jit(str(export_dir), "policy.pt")
    runner.export_policy_to_onnx(str(export_dir), "policy.onnx")
    print(f"[play] exported policy to {export_dir}/policy.pt and policy.onnx")

    rrd = run_dir / "play.rrd"
    rr.init(f"legged_badminton/{spec.name}", spawn=args.viewer)
    rr.save(str(rrd))
    rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    num_show = min(args.record_envs, env.num_envs)
    metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps,
                              on_step=lambda i, e: record_step(rr, e, i, num_show))
    rr.disconnect()
    print(f"[play] recording written to {rrd}")
    print(f"[play] {metrics}")
    return {"rrd": rrd, "export_dir": export_dir, "metrics": metrics}


if __name__ == "__main__":
    sys.exit(run_cli(main))
