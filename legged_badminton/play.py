"""Play a trained policy: ``python legged_badminton/play.py --task=anymal_badminton [--load_run R] [--checkpoint N]``.

Loads the checkpoint (by default the newest loadable one of the run with the newest checkpoint; with no run at all,
the policy committed under resources/policies/<task>/), runs a few envs with the play config (observation noise,
domain randomization and pushes off unless ``--noise`` / ``--domain_rand`` / ``--pushes``), exports the deployable
policy to ``<run>/exported/`` (policy.onnx with its metadata, policy.pt, policy.json: legged_badminton.deploy) and
records the playback to ``<run>/play.rrd`` through Newton's rerun viewer: the robot's geometry and the terrain, and
what the task's command terms draw (court, shuttle, detections, EKF, interception, camera frustum, time series;
docs/playback.md). ``--viewer null`` records nothing; ``--live`` also streams to a spawned rerun viewer. Every output
is written to a temporary file and renamed into place; a committed policy's outputs go under logs/, never into
resources/.
"""

import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint
from legged_badminton.utils import checkpoint
from legged_badminton.utils.atomic import atomic_path, check_output_dir, check_output_file
from legged_badminton.utils.cli import add_flag, build_cfgs, cli_notes, int_in, make_parser, run_cli
from legged_badminton.utils.progress import configure_warp_output, note, step_bar


def main(argv=None):
    from legged_badminton.envs.play_config import add_play_cfg_args, play_env_cfg_from_args
    from legged_badminton.viewer import add_viewer_args

    p = make_parser("Play a trained policy, export it and record it to rerun.", "play", prog="play.py")
    add_flag(p, "--steps", type=int_in(1), default=300, help="control steps to play")
    add_viewer_args(p)
    add_play_cfg_args(p)
    args = p.parse_args(argv)
    configure_warp_output(args.verbose)
    for line in cli_notes(args):
        note(f"[play] {line}")
    if args.num_envs is None:
        args.num_envs = 8
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    env_cfg = play_env_cfg_from_args(env_cfg, args)
    ckpt_path, ckpt = choose_checkpoint(args.logs_root, spec.name, train_cfg, lambda m: note(f"[play] {m}"))
    out_dir = ckpt_path.parent
    if checkpoint.is_committed_policy(out_dir):  # the committed policy: its outputs go under logs/
        out_dir = Path(args.logs_root) / train_cfg.experiment_name / "committed_policy"
    export_dir = out_dir / "exported"
    # every output location is checked before the env is built
    check_output_dir(out_dir, "output directory", create_ok=True)
    check_output_dir(export_dir, "export directory", create_ok=True)
    out_dir.mkdir(parents=True, exist_ok=True)  # a fresh clone's logs/<experiment>/committed_policy/ for the recording
    rrd = check_output_file(out_dir / "play.rrd", "recording") if args.viewer == "rerun" else None
    from legged_badminton.deploy import export_policy
    from legged_badminton.evaluate import evaluate_policy
    from legged_badminton.viewer import open_recorder

    note(f"[play] checkpoint {ckpt_path} (iteration {ckpt['iter']})")
    env = build_env(spec, env_cfg, device, "[play]")
    runner = build_runner(env, spec.name, train_cfg, device)
    runner.load_checkpoint(ckpt_path, ckpt, training=False)  # evaluation-only checkpoints play too
    export_policy(runner, env, export_dir, task=spec.name, checkpoint=ckpt_path)
    note(f"[play] exported policy to {export_dir}/policy.onnx, policy.pt and policy.json")

    envs_shown = list(range(min(args.record_envs, env.num_envs)))
    with atomic_path(rrd) if rrd is not None else _nothing() as tmp, step_bar(args.steps, "[play] playing") as bar:
        recorder = open_recorder(env, args.viewer, tmp, envs_shown, live=args.live, app_id=f"legged_badminton/{spec.name}")

        def on_step(i, e):
            recorder.on_step(i, e)
            bar.update(1)

        metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps, on_step=on_step)
        recorder.close()
    if rrd is not None:
        note(f"[play] recording written to {rrd} (watch it: rerun {rrd})")
    note(f"[play] {metrics}")
    return {"rrd": rrd, "export_dir": export_dir, "metrics": metrics, "checkpoint": ckpt_path}


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def cli(argv=None) -> int:
    return run_cli(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
