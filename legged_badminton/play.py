"""Play a trained policy: ``python legged_badminton/play.py --task=anymal_badminton [--load_run R] [--checkpoint N]``.

Loads the checkpoint (newest run by time by default), runs a few envs with the play config (observation noise, domain
randomization and pushes off unless ``--noise`` / ``--domain_rand`` / ``--pushes``), exports the deployable policy to
``<run>/exported/`` (policy.onnx with its metadata, policy.pt, policy.json: legged_badminton.deploy) and records the
playback to ``<run>/play.rrd`` through Newton's rerun viewer: the robot's geometry and the terrain, and what the task's
command terms draw (court, shuttle, detections, EKF, interception, camera frustum, time series; docs/playback.md).
``--viewer null`` records nothing; ``--live`` also streams to a spawned rerun viewer.
"""

import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.deploy import export_policy
from legged_badminton.envs.play_config import add_play_cfg_args, play_env_cfg_from_args
from legged_badminton.utils.cli import build_cfgs, find_checkpoint, make_parser, run_cli
from legged_badminton.viewer import add_viewer_args, open_recorder


def main(argv=None):
    p = make_parser("Play a trained policy, export it and record it to rerun.")
    p.add_argument("--steps", type=int, default=300)
    add_viewer_args(p)
    add_play_cfg_args(p)
    args = p.parse_args(argv)
    if args.num_envs is None:
        args.num_envs = 8
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    env_cfg = play_env_cfg_from_args(env_cfg, args)
    from rsl_rl.runners import OnPolicyRunner

    from legged_badminton.evaluate import evaluate_policy

    ckpt = find_checkpoint(args.logs_root, train_cfg.experiment_name, train_cfg.load_run, train_cfg.checkpoint)
    run_dir = ckpt.parent
    env = spec.env_class(env_cfg, device=device, headless=not args.live)
    runner = OnPolicyRunner(env, train_cfg.to_rsl_rl(), None, device=device)
    runner.load(str(ckpt), map_location=device)
    export_dir = run_dir / "exported"
    export_policy(runner, env, export_dir, task=spec.name, checkpoint=ckpt)
    print(f"[play] exported policy to {export_dir}/policy.onnx, policy.pt and policy.json")

    rrd = run_dir / "play.rrd" if args.viewer == "rerun" else None
    recorder = open_recorder(env, args.viewer, rrd, list(range(min(args.record_envs, env.num_envs))),
                             live=args.live, app_id=f"legged_badminton/{spec.name}")
    metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps, on_step=recorder.on_step)
    recorder.close()
    if rrd is not None:
        print(f"[play] recording written to {rrd} (rerun {rrd})")
    print(f"[play] {metrics}")
    return {"rrd": rrd, "export_dir": export_dir, "metrics": metrics}


if __name__ == "__main__":
    sys.exit(run_cli(main))
