"""Evaluation of a trained policy with the project's own metrics.

``evaluate_policy(env, policy, num_steps)`` rolls the deterministic policy and collects the per-swing reach errors
that the swing command records (``env.command('swing').swing_results()``); the success criterion is its ``success_radius``
(0.1 m) at the commanded time.
CLI: ``python -m legged_badminton.evaluate --task anymal_reach [--load_run R | --untrained] [--num_envs N] [--steps S] [--out F]``
(or ``lb-evaluate``), in the play config (``envs/play_config.py``: observation noise, domain randomization and pushes off;
``--noise``, ``--domain_rand``, ``--pushes`` keep them; the perception's own noise model always stays): stdout carries the metrics as JSON and nothing else (progress and model printouts go to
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
    """Roll the (deterministic) policy for ``num_steps`` control steps. Per swing (the swing command's records):
    success at Level I (sweet spot within ``success_radius`` of the true target at T) and, where the task perceives,
    Level II (that error plus the perception error at T, the paper's criterion); racket velocity and face errors;
    falls; and the arm current's constraint (steps above its limit), where the task has one.

    Whether the robot walks to its targets: per swing, the target's horizontal distance from the base where the
    previous swing (or the reset) left it and at T; the reach error is also reported binned by the first
    (``reach_by_start_distance``). How long the policy had to get there: the command's lead time, from the step its
    command for that target first became valid (perceived: the filter's first trusted estimate; ground truth: the
    launch) to T, 0 for a swing whose command never became valid."""
    from legged_badminton.envs.base.mdp import base_pos_court  # the frame of swing_results' targets

    rows: dict[str, list] = {}
    terminated, episodes, over, steps_counted = 0, 0, 0, 0
    swing = env.command("swing") if "swing" in env.command_manager else None
    limit = _current_limit(env)
    obs = env.get_observations()
    start_xy = base_pos_court(env)
    # the step at which the current target's command first became valid; -1: not yet
    valid_from = torch.full((env.num_envs,), -1, dtype=torch.long, device=env.device)
    if swing is not None:
        valid_from = torch.where(swing.obs_valid, 0, valid_from)
    falls = FallContext(env, swing) if swing is not None else None
    for i in range(num_steps):
        if falls is not None:
            falls.before_step()
        obs, _, dones, extras = env.step(policy(obs))
        if swing is not None:
            falls.after_step(i, dones, extras["time_outs"])
            xy = base_pos_court(env)
            res = swing.swing_results()
            ev = swing.swing_event
            res["start_distance"] = torch.linalg.vector_norm(res["target_pos"][:, :2] - start_xy[ev], dim=-1)
            res["end_distance"] = torch.linalg.vector_norm(res["target_pos"][:, :2] - xy[ev], dim=-1)
            start_xy = torch.where((ev | dones)[:, None], xy, start_xy)
            res["command_lead_time"] = torch.where(valid_from >= 0, (i + 1 - valid_from) * env.dt, 0.0)[ev]
            valid_from = torch.where(ev | dones, -1, valid_from)  # from here on the next target's command
            valid_from = torch.where((valid_from < 0) & swing.obs_valid, i + 1, valid_from)
            for k, v in res.items():
                rows.setdefault(k, []).append(v.cpu())
        if limit is not None:
            over += int((env.arm_current > limit).sum())
            steps_counted += env.num_envs
        terminated += int((dones & ~extras["time_outs"]).sum())
        episodes += int(dones.sum())
        if on_step is not None:
            on_step(i, env)
    r = {k: torch.cat(v) for k, v in rows.items()} if rows else {}
    e = r.get("position_error", torch.zeros(0))
    radius = swing.cfg.success_radius if swing is not None else 0.1
    out = {
        "swings": int(e.numel()),
        "success_rate": _mean(e < radius),
        "reach_error_mean": _mean(e),
        "reach_error_median": float(e.median()) if e.numel() else float("nan"),
    }
    if e.numel():
        pe = r["perception_error"]
        if swing.source is not None and swing.source.estimate() is not None:
            out["success_rate_level2"] = _mean(e + pe < radius)
            out["perception_error_median"] = float(pe[torch.isfinite(pe)].median()) if torch.isfinite(pe).any() \
                else float("nan")
            out["perception_estimate_rate"] = _mean(torch.isfinite(pe))
        out["velocity_error_mean"] = _mean(r["velocity_error"])
        out["normal_angle_deg_mean"] = _mean(torch.rad2deg(r["normal_angle"]))
        out["commanded_speed_mean"] = _mean(r["target_vel"].norm(dim=-1))
        out["racket_speed_mean"] = _mean(r["ee_vel"].norm(dim=-1))
        out["target_start_distance_mean"] = _mean(r["start_distance"])
        out["base_approach_mean"] = _mean(r["start_distance"] - r["end_distance"])
        lead = r["command_lead_time"]
        out["command_lead_time_mean"] = _mean(lead)
        out["command_never_valid_rate"] = _mean(lead == 0)
        out["reach_by_start_distance"] = reach_by_distance(r["start_distance"], e, radius, lead_time=lead)
        level2 = "success_rate_level2" in out
        out["service_area"] = service_area_summary(r["target_pos"], e, radius, pe if level2 else None)
    if falls is not None:
        out["falls_context"] = falls.summary()
    if limit is not None:
        out["arm_current_over_limit_rate"] = over / max(steps_counted, 1)
    # per episode begun (every env starts one, every ended one is followed by another): of the episodes that ended
    # alone it would read 100 % whenever an evaluation is shorter than an episode and only falls end one
    begun = env.num_envs + episodes
    out.update({"episodes_ended": episodes, "episodes_begun": begun, "falls": terminated,
                "fall_rate": terminated / begun,
                "steps": num_steps, "num_envs": env.num_envs})
    return out


FALL_CONTEXT = ("since_last_swing_s", "target_distance_m", "base_speed_mps", "base_tilt_deg", "target_active")


class FallContext:
    """What the robot was doing when it fell (a termination that is not a time-out), from its state before the
    step it fell in (the env resets it within the step): the time since its last swing in the episode, the
    horizontal distance to the target it was going for (court frame; NaN without one), its horizontal speed and its
    tilt (the angle between the base's up axis and the vertical; the env ends an episode beyond about 72 deg)."""

    def __init__(self, env, swing):
        from legged_badminton.envs.badminton.court import court_origin
        from legged_badminton.envs.base.mdp import base_pos_court

        self.env, self.swing = env, swing
        self._court_origin, self._base_pos_court = court_origin, base_pos_court
        self.last_swing = torch.full((env.num_envs,), -1, dtype=torch.long, device=env.device)
        self.cols: dict[str, list] = {k: [] for k in FALL_CONTEXT}
        self._before: dict[str, torch.Tensor] = {}

    def before_step(self) -> None:
        env, cur = self.env, self.swing.cur
        active = cur.active.clone()
        dist = torch.linalg.vector_norm((cur.pos - self._court_origin(env))[:, :2] - self._base_pos_court(env), dim=-1)
        self._before = {"target_distance_m": torch.where(active, dist, torch.nan), "target_active": active,
                        "base_speed_mps": torch.linalg.vector_norm(env.base_lin_vel[:, :2], dim=-1),
                        "base_tilt_deg": torch.rad2deg(torch.acos((-env.projected_gravity[:, 2]).clamp(-1.0, 1.0)))}

    def after_step(self, i: int, dones: torch.Tensor, time_outs: torch.Tensor) -> None:
        fell = dones & ~time_outs
        self.last_swing = torch.where(self.swing.swing_event, i, self.last_swing)
        if bool(fell.any()):
            since = torch.where(self.last_swing >= 0, (i - self.last_swing) * self.env.dt, torch.nan)
            for k, v in {**self._before, "since_last_swing_s": since}.items():
                self.cols[k].append(v[fell].float().cpu())
        self.last_swing = torch.where(dones, -1, self.last_swing)

    def summary(self) -> dict:
        return summarize_falls({k: torch.cat(v) if v else torch.zeros(0) for k, v in self.cols.items()})


def summarize_falls(cols: dict[str, torch.Tensor]) -> dict:
    """Falls (terminations that are not time-outs) and what the robot was doing just before: medians of the time
    since its last swing in the episode (falls before any swing left out), of the distance to the target it was
    going for (falls without a target left out), of its speed and of its tilt, and the share of falls with an active
    target."""
    n = int(cols["target_active"].numel())
    out = {"falls": n}
    if n:
        def median(x):
            x = x[torch.isfinite(x)]
            return float(x.median()) if x.numel() else float("nan")

        out.update({"with_active_target": _mean(cols["target_active"].bool()),
                    "since_last_swing_s_median": median(cols["since_last_swing_s"]),
                    "target_distance_m_median": median(cols["target_distance_m"]),
                    "base_speed_mps_median": median(cols["base_speed_mps"]),
                    "base_tilt_deg_median": median(cols["base_tilt_deg"])})
    return out


def service_area_summary(target_pos: torch.Tensor, error: torch.Tensor, radius: float, perception_error=None) -> dict:
    """Success of the swings whose target lies over the robot's service area (court frame; issue 11's Level I
    criterion is on these), and their share of all swings; with ``perception_error``, Level II on them too."""
    from legged_badminton.envs.badminton.court import in_service_area

    m = in_service_area(target_pos)
    out = {"swings": int(m.sum()), "share_of_swings": _mean(m), "success_rate": _mean(error[m] < radius)}
    if perception_error is not None:
        out["success_rate_level2"] = _mean(error[m] + perception_error[m] < radius)
    return out


DISTANCE_BINS = (0.0, 0.5, 1.0, 1.5, 2.0, math.inf)  # m, the target's horizontal distance from the base


def reach_by_distance(distance: torch.Tensor, error: torch.Tensor, radius: float,
                      edges: tuple[float, ...] = DISTANCE_BINS, lead_time: torch.Tensor | None = None) -> list[dict]:
    """Reach error and success by the target's distance from the base, one row per non-empty bin
    ``[lo, hi)``: near targets need the arm only, far ones locomotion (a policy that has not learned to walk to its
    targets fails only in the far bins). With ``lead_time`` (s, per swing) each row also gives its mean: the time the
    policy had to cover that distance."""
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (distance >= lo) & (distance < hi)
        if m.any():
            out.append({"from_m": lo, "to_m": None if math.isinf(hi) else hi, "swings": int(m.sum()),
                        "reach_error_mean": _mean(error[m]), "success_rate": _mean(error[m] < radius)})
            if lead_time is not None:
                out[-1]["lead_time_mean"] = _mean(lead_time[m])
    return out


def _mean(x: torch.Tensor) -> float:
    return float(x.float().mean()) if x.numel() else float("nan")


def _current_limit(env) -> float | None:
    """The arm current's limit of the task's constraint (A), if it has one."""
    term = (env.cfg.constraints or {}).get("arm_current")
    return None if term is None else float(term.limit)


def set_ground_truth_command(env_cfg) -> None:
    """Level I: every shuttle command of the task gives the true interception (``perception="ground_truth"``)."""
    import dataclasses

    from legged_badminton.envs.badminton.shuttle_command import ShuttleCommandCfg
    from legged_badminton.errors import ConfigError

    names = [k for k, c in env_cfg.commands.items() if isinstance(c, ShuttleCommandCfg)]
    if not names:
        raise ConfigError("--ground_truth_command: this task has no shuttle command (its command is already the truth)")
    for k in names:
        env_cfg.commands[k] = dataclasses.replace(env_cfg.commands[k], perception="ground_truth")


def json_safe(metrics: dict) -> dict:
    """Non-finite floats become None (JSON null): ``NaN`` is not JSON and breaks strict parsers."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a == "--suite" or a.startswith("--suite=") for a in argv):  # the paper suite has its own options
        from legged_badminton.evaluation.cli import main as suite_main

        return suite_main(argv)
    from legged_badminton.envs.play_config import add_play_cfg_args, play_env_cfg_from_args
    from legged_badminton.errors import ConfigError
    from legged_badminton.rl.loading import build_env, build_runner, choose_checkpoint
    from legged_badminton.utils.atomic import atomic_write_text, check_output_file
    from legged_badminton.utils.cli import add_flag, build_cfgs, cli_notes, int_in, make_parser
    from legged_badminton.utils.progress import configure_warp_output, note, step_bar

    p = make_parser("Evaluate a trained policy (deterministic actions).", "evaluate",
                    prog="python -m legged_badminton.evaluate")
    add_flag(p, "--steps", type=int_in(1), default=1000, help="control steps to evaluate")
    add_flag(p, "--out", help="also write the metrics as JSON to this file")
    add_flag(p, "--ground_truth_command", action="store_true",
             help="the policy is told the true interception from the launch on (the paper's Level I) instead of "
                  "what its perception estimates")
    add_flag(p, "--untrained", action="store_true",
             help="evaluate freshly initialised networks (seeded by --seed) instead of a checkpoint: the baseline "
                  "a trained policy is compared with")
    add_play_cfg_args(p)
    args = p.parse_args(argv)
    if args.untrained and (args.load_run is not None or args.checkpoint is not None):
        raise ConfigError("--untrained evaluates no checkpoint; drop --load_run / --checkpoint")
    configure_warp_output(args.verbose)
    for line in cli_notes(args):
        note(f"[evaluate] {line}")
    out = check_output_file(args.out, "--out") if args.out else None
    # stdout is the JSON result only: rsl-rl's model printouts and anything else go to stderr meanwhile
    with contextlib.redirect_stdout(sys.stderr):
        spec, env_cfg, train_cfg, device = build_cfgs(args)
        ckpt_path, ckpt = None, None
        if not args.untrained:
            ckpt_path, ckpt = choose_checkpoint(args.logs_root, spec.name, train_cfg,
                                                lambda m: note(f"[evaluate] {m}"))
            note(f"[evaluate] checkpoint {ckpt_path} (iteration {ckpt['iter']})")
        # the play config (legged_gym's): observation noise, domain randomization and pushes off unless asked
        env_cfg = play_env_cfg_from_args(env_cfg, args)
        if args.ground_truth_command:
            set_ground_truth_command(env_cfg)
        env = build_env(spec, env_cfg, device, "[evaluate]")
        if args.untrained:
            torch.manual_seed(env_cfg.seed)  # the untrained networks are the same for the same --seed
        runner = build_runner(env, spec.name, train_cfg, device)
        if ckpt_path is not None:
            runner.load_checkpoint(ckpt_path, ckpt, training=False)  # evaluation-only checkpoints too
        with step_bar(args.steps, "[evaluate]") as bar:
            metrics = evaluate_policy(env, runner.get_inference_policy(device), args.steps,
                                      on_step=lambda i, e: bar.update(1))
    metrics["checkpoint"] = "untrained" if ckpt_path is None else str(ckpt_path)
    metrics["seed"] = env_cfg.seed
    metrics["command"] = "ground_truth" if args.ground_truth_command else "perceived"
    metrics["training_randomization"] = {"noise": args.noise, "domain_rand": args.domain_rand, "pushes": args.pushes}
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
