"""Why does the anymal_badminton policy park its racket at the target instead of swinging through it?

    python benchmarks/swing_tradeoff.py [--num_envs 16] [--steps 1500] [--seed 3] [--checkpoint PATH]
                                        [--ground_truth_command] [--pool 512] [--json OUT.json]

The task's env in the play config (``play_env_cfg``: no observation noise, domain randomization or pushes; the
perception - camera, noise model, latency, EKF - stays, it is the robot's sensor) with a trained policy (default: the
newest ``model_<N>.pt`` committed under ``resources/policies/<task>/``), deterministic actions, the task's own
episodes (swing targets drawn as in training). It measures

a. the actor's perceived command against the truth, per swing, at fixed times before the true swing time T
   (``LEADS_S``: 0.5, 0.3, 0.2, 0.1, 0.05 s and T - dt): the timing error dT = (perceived time until interception,
   the ``time_to_interception`` observation) - (true time until T), and the point error dp = (perceived
   interception point, the ``swing_command`` observation) - (true target); whether the command was valid then;
   the racket's distance to the true target and its speed at each of those times;
b. the single-step swing rewards at T (the task's own reward functions and weights): position, orientation and
   velocity, as weight x term (the brief's units: the position term pays up to 6400) and per swing in the return
   (x control dt); the racket speed at T and the commanded speed;
c. the reward landscape (:func:`reward_landscape`, pure numpy): the expected r_p + r_q + r_v of an idealized
   swing that passes through the perceived target at the perceived time with speed s along the perceived commanded
   direction, over the measured (dp, dT) of every swing (the empirical distribution: each swing's pair is one Monte
   Carlo sample, the pair's correlation kept), for s in 0..19 m/s, with the timing on a continuous clock, on the
   control grid (the pass phased to the step nearest the perceived T), or at an unknown phase within a step. At T its
   sweet spot is at  p_hat + s u_hat (T - T_hat), so its position error is |dp - s u_hat dT|; its velocity error is
   |s u_hat - v*|; its face is taken as perfect (r_q constant: it does not move the optimum). Reported: the speed
   that maximizes the expected reward, against the measured (parked) policy; the sigma_p / sigma_v and the timing
   accuracy (the measured dT scaled down) at which a >= 10 m/s swing becomes optimal.

The true T is on the control grid (the swing command fires its rewards at ``steps == T`` and the shuttle is placed to
descend through the swing height at exactly that step's time), which the script checks per swing.
"""

# no ``from __future__ import annotations``: the tests load this file outside sys.modules (conftest.load_benchmark)
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from legged_badminton.utils.cli import Parser, add_flag, finite_float, int_in  # noqa: E402

LEADS_S = (0.5, 0.3, 0.2, 0.1, 0.05, 0.01)  # s before T at which the perceived command is read (0.01: T - dt)
PERCENTILES = (5, 25, 50, 75, 95)
SPEEDS = tuple(float(s) for s in range(20))  # m/s, the landscape's idealized swing speeds (commands: 4-19)
FAST = 10.0  # m/s: "a fast swing"
TIMINGS = ("continuous", "grid", "phase")
PHASES = 8  # stratified phase offsets within a step ("phase" timing)
SIGMA_P_GRID = (0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 5.0)  # m
SIGMA_V_GRID = (4.0, 25.0, 100.0, 400.0, 1600.0, 1e4)  # (m/s)^2
TIMING_SCALES = (1.0, 0.5, 0.3, 0.2, 0.1, 0.05, 0.02, 0.01, 0.0)  # the measured dT scaled by these
SWING_TERMS = {"position": "ee_pos_tracking", "orientation": "ee_orientation_tracking",
               "velocity": "ee_swing_velocity"}


# ------------------------------------------------------------------------------------------------ the landscape
def reward_landscape(dp, dT, u, v_cmd, speeds=SPEEDS, *, w_p=6400.0, sigma_p=0.1, w_v=1200.0, sigma_v=100.0,
                     w_q=1200.0, r_q=1.0, timing="continuous", dt=0.01, relative=False, phases=PHASES,
                     time_window_s=0.0):
    """Expected single-step swing reward of an idealized swing, per speed.

    ``dp`` (K, 3): perceived - true interception point [m]; ``dT`` (K,): perceived - true interception time [s];
    ``u`` (K, 3): the swing's direction (the perceived commanded racket velocity; normalized here); ``v_cmd`` (K, 3):
    the true commanded racket velocity [m/s]; ``speeds`` (S,): the swing's speed [m/s], or with ``relative`` the
    fraction of each swing's commanded speed. Each row is one swing's sample (weights equal).

    The swing passes through the perceived point at the perceived time T_hat, so at the true T its sweet spot is at
    p_hat + s u (T - T_hat) and misses by |dp - s u dT|; ``timing``: "continuous" (the pass at T_hat), "grid"
    (phased to the control step nearest T_hat: T is on the grid, so dT becomes dt round(dT / dt)) or "phase" (the
    pass at an unknown phase within a step: dT + dt (j + 0.5) / phases - dt / 2, j < phases, averaged). The
    velocity error is |s u - v_cmd|; the face term is the constant w_q r_q. ``time_window_s`` > 0 scores the
    position as anymal_badminton_swing_window does: the distance from the target to the straight path through the
    sweet spot at T with velocity s u, within +-time_window_s (``rewards.path_distance``, along_weight 0).

    Returns a dict of (S,) arrays: ``position``, ``orientation``, ``velocity`` (means of w / (1 + ...)), ``total``,
    ``position_error_median`` [m] and ``speed`` (the speeds, or with ``relative`` the mean absolute speed)."""
    dp, dT, u, v_cmd = (np.asarray(a, dtype=np.float64) for a in (dp, dT, u, v_cmd))
    s = np.asarray(speeds, dtype=np.float64)
    k = dT.shape[0]
    if dp.shape != (k, 3) or u.shape != (k, 3) or v_cmd.shape != (k, 3):
        raise ValueError(f"reward_landscape: expected dp, u, v_cmd of shape ({k}, 3), got {dp.shape}, {u.shape}, "
                         f"{v_cmd.shape}")
    if k == 0:
        raise ValueError("reward_landscape: no samples")
    if timing not in TIMINGS:
        raise ValueError(f"reward_landscape: timing must be one of {TIMINGS}, got {timing!r}")
    if not (sigma_p > 0 and sigma_v > 0):
        raise ValueError(f"reward_landscape: sigmas must be > 0, got sigma_p {sigma_p}, sigma_v {sigma_v}")
    u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-9)
    cmd_speed = np.linalg.norm(v_cmd, axis=-1)  # (K,)
    speed = s[:, None] * cmd_speed[None, :] if relative else np.broadcast_to(s[:, None], (s.shape[0], k))  # (S, K)
    if timing == "continuous":
        offsets = dT[None, :]  # (P=1, K)
    elif timing == "grid":
        offsets = (dt * np.round(dT / dt))[None, :]
    else:
        ph = dt * (np.arange(phases) + 0.5) / phases - dt / 2.0
        offsets = dT[None, :] + ph[:, None]  # (P, K)
    # (S, P, K, 3): the sweet spot at T minus the true target
    miss = dp[None, None] - speed[:, None, :, None] * u[None, None] * offsets[None, :, :, None]
    if time_window_s > 0.0:  # the task's own formula: the path p + v tau against the target (``miss``'s origin)
        import torch

        from legged_badminton.envs.badminton.rewards import path_distance

        vel = speed[:, None, :, None] * u[None, None]  # (S, 1, K, 3), broadcast over the phases
        pos_err = path_distance(torch.zeros(3, dtype=torch.float64), torch.from_numpy(miss), torch.from_numpy(vel),
                                time_window_s).numpy()  # (S, P, K)
    else:
        pos_err = np.linalg.norm(miss, axis=-1)  # (S, P, K)
    r_p = (w_p / (1.0 + pos_err / sigma_p)).mean(axis=(1, 2))
    vel_err = np.linalg.norm(speed[..., None] * u[None] - v_cmd[None], axis=-1)  # (S, K)
    r_v = (w_v / (1.0 + vel_err ** 2 / sigma_v)).mean(axis=1)
    r_o = np.full_like(r_p, w_q * r_q)
    return {"speed": speed.mean(axis=1), "position": r_p, "orientation": r_o, "velocity": r_v,
            "total": r_p + r_o + r_v, "position_error_median": np.median(pos_err.reshape(s.shape[0], -1), axis=1)}


def best_speed(land: dict) -> tuple[float, float]:
    """(speed, expected reward) at the landscape's maximum (the first, on ties)."""
    i = int(np.argmax(land["total"]))
    return float(land["speed"][i]), float(land["total"][i])


FRACTIONS = tuple(float(f) for f in np.linspace(0.0, 1.0, 21))  # the relative landscape: fractions of the command


def fraction_summary(samples: dict, weights: dict, timing: str, dt: float) -> dict:
    """The relative landscape (each swing at a fraction f of its commanded speed): the best f, its gain over parking
    (f = 0) in % of the parked reward, the mean speed there, and whether the expected reward rises from f = 0 all
    the way to the best f (no valley a small policy improvement would have to cross)."""
    land = reward_landscape(**samples, speeds=FRACTIONS, relative=True, **weights, timing=timing, dt=dt)
    t = land["total"]
    i = int(np.argmax(t))
    return {"best_fraction": FRACTIONS[i], "best_fraction_speed": float(land["speed"][i]),
            "gain_over_parked_pct": float(100.0 * (t[i] - t[0]) / t[0]),
            "rises_from_parked": bool(i > 0 and np.all(np.diff(t[: i + 1]) > 0)),
            "full_command_vs_parked_pct": float(100.0 * (t[-1] - t[0]) / t[0])}


def sigma_scan(samples: dict, weights: dict, timing: str, dt: float, speeds=SPEEDS) -> list[dict]:
    """The optimal speed (absolute: one speed for every swing) and fraction of the command for each
    (sigma_p, sigma_v) of the grids, the task's weights."""
    rows = []
    for sp in SIGMA_P_GRID:
        for sv in SIGMA_V_GRID:
            w = {**weights, "sigma_p": sp, "sigma_v": sv}
            land = reward_landscape(**samples, speeds=speeds, **w, timing=timing, dt=dt)
            s, r = best_speed(land)
            rows.append({"sigma_p": sp, "sigma_v": sv, "best_speed": s, "best_total": r,
                         "total_at_0": float(land["total"][0]), **fraction_summary(samples, w, timing, dt)})
    return rows


def timing_scan(samples: dict, weights: dict, timing: str, dt: float, speeds=SPEEDS) -> list[dict]:
    """The optimal speed with the measured timing error scaled by each of ``TIMING_SCALES`` (point errors kept)."""
    rows = []
    for c in TIMING_SCALES:
        d = dict(samples, dT=samples["dT"] * c)
        s, r = best_speed(reward_landscape(**d, speeds=speeds, **weights, timing=timing, dt=dt))
        a = np.abs(d["dT"])
        rows.append({"scale": c, "abs_dT_median_ms": 1e3 * float(np.median(a)),
                     "abs_dT_p90_ms": 1e3 * float(np.percentile(a, 90)), "best_speed": s, "best_total": r,
                     **fraction_summary(d, weights, timing, dt)})
    return rows


def bootstrap_best(samples: dict, weights: dict, timing: str, dt: float, n: int = 200, seed: int = 0,
                   speeds=SPEEDS) -> list[float]:
    """5 / 50 / 95 percentiles of the optimal speed over bootstrap resamples of the swings."""
    rng = np.random.default_rng(seed)
    k = samples["dT"].shape[0]
    best = []
    for _ in range(n):
        i = rng.integers(0, k, k)
        best.append(best_speed(reward_landscape(**{key: v[i] for key, v in samples.items()}, speeds=speeds,
                                                **weights, timing=timing, dt=dt))[0])
    return [float(x) for x in np.percentile(best, (5, 50, 95))]


# ------------------------------------------------------------------------------------------------ the env
def make_env(task: str, num_envs: int, seed: int, pool: int, device: str, ground_truth: bool):
    """(task spec, env, train cfg): the task in the play config, its trajectory pool resized to ``pool``."""
    from legged_badminton.envs import get_task
    from legged_badminton.envs.badminton.config import with_trajectory_pool
    from legged_badminton.envs.play_config import play_env_cfg
    from legged_badminton.errors import ConfigError
    from legged_badminton.evaluate import set_ground_truth_command
    from legged_badminton.rl.loading import build_env

    spec = get_task(task)
    cfg = play_env_cfg(spec.env_cfg())
    if "swing" not in cfg.commands or "shuttle" not in cfg.commands:
        raise ConfigError(f"--task {task}: needs a swing command with a shuttle source (a badminton task)")
    cfg.num_envs, cfg.seed = num_envs, seed
    with_trajectory_pool(cfg, pool)
    if ground_truth:
        set_ground_truth_command(cfg)
    cfg.validate()
    train_cfg = spec.train_cfg()
    train_cfg.seed = seed
    return spec, build_env(spec, cfg, device, "[swing_tradeoff]"), train_cfg


def default_checkpoint(task: str) -> Path:
    from legged_badminton.errors import ConfigError
    from legged_badminton.utils.checkpoint import committed_policy_dir, list_checkpoints

    d = committed_policy_dir(task)
    ckpts = list_checkpoints(d) if d.is_dir() else {}
    if not ckpts:
        raise ConfigError(f"--checkpoint: no model_<N>.pt committed under {d}; give one")
    return ckpts[max(ckpts)]


def load_actor(env, task: str, train_cfg, path: Path, device: str):
    """The deterministic actor of checkpoint ``path`` (checked against the task's models) and its iteration."""
    import contextlib

    from legged_badminton.rl.loading import build_runner, checkpoint_spec
    from legged_badminton.utils.checkpoint import read_checkpoint

    ckpt = read_checkpoint(path, checkpoint_spec(task, train_cfg))
    with contextlib.redirect_stdout(sys.stderr):
        runner = build_runner(env, task, train_cfg, device)
    runner.load_checkpoint(path, ckpt, training=False)
    return runner.get_inference_policy(device), int(ckpt["iter"])


def collect(env, actor, steps: int, leads_s=LEADS_S, progress: bool = True) -> dict:
    """Roll the actor for ``steps`` control steps; one row per swing (numpy arrays, rows aligned):

    ``lead_*`` (K, L[, 3]) at each lead time before T: ``lead_valid``, ``lead_dT`` [s], ``lead_dp`` [m] (world),
    ``lead_u`` (perceived commanded direction), ``lead_dist`` (racket to true target) [m], ``lead_speed`` [m/s];
    at T: ``v_cmd`` (K, 3), ``ee_vel`` (K, 3), ``miss`` (K, 3: sweet spot - true target), ``pos_err``, ``vel_err``, ``normal_cos``, ``perception_err``,
    ``r_position`` / ``r_orientation`` / ``r_velocity`` (weight x term), ``t_grid_err`` (the shuttle's crossing
    time - T's step time [s]), ``had_all_leads`` (the swing's target was current at every lead)."""
    import torch

    dt = env.dt
    leads = [max(1, int(round(t / dt))) for t in leads_s]
    swing, shuttle = env.command("swing"), env.command("shuttle")
    n, L, dev = env.num_envs, len(leads), env.device
    terms = {k: env.cfg.rewards[name] for k, name in SWING_TERMS.items()}
    buf = {"valid": torch.zeros(n, L, dtype=torch.bool, device=dev), "dT": torch.full((n, L), math.nan, device=dev),
           "dp": torch.full((n, L, 3), math.nan, device=dev), "u": torch.full((n, L, 3), math.nan, device=dev),
           "dist": torch.full((n, L), math.nan, device=dev), "speed": torch.full((n, L), math.nan, device=dev),
           "tag": torch.full((n, L), -1, dtype=torch.long, device=dev)}  # the swing step the entry belongs to
    lead_t = torch.tensor(leads, device=dev)
    rows: dict[str, list] = {}
    obs = env.get_observations()
    t0 = time.time()
    with torch.inference_mode():
        for i in range(steps):
            prev_step = swing.cur.step.clone()  # the current target's swing step (the one that fires next)
            prev_t_swing = shuttle.cur.t_swing.clone()
            obs, _, dones, _ = env.step(actor(obs))
            ev = swing.swing_event
            if bool(ev.any()):
                r = {k: (t.func(env, **t.params) * t.weight)[ev] for k, t in terms.items()}
                tag_ok = buf["tag"][ev] == prev_step[ev][:, None]
                row = {f"lead_{k}": torch.where(tag_ok.view(*tag_ok.shape, *([1] * (v.dim() - 2))), v[ev],
                                                torch.full_like(v[ev], math.nan) if v.is_floating_point()
                                                else torch.zeros_like(v[ev]))
                       for k, v in buf.items() if k != "tag"}
                row.update(had_all_leads=tag_ok.all(dim=1), v_cmd=swing.swing_target_vel[ev],
                           ee_vel=swing.swing_ee_vel[ev], pos_err=swing.swing_pos_error[ev],
                           vel_err=swing.swing_vel_error[ev], normal_cos=swing.swing_normal_cos[ev],
                           miss=swing.swing_ee_pos[ev] - swing.swing_target_pos[ev],
                           perception_err=swing.swing_perception_error[ev],
                           t_grid_err=prev_t_swing[ev] - prev_step[ev].float() * dt,
                           **{f"r_{k}": v for k, v in r.items()})
                for k, v in row.items():
                    rows.setdefault(k, []).append(v.cpu())
            # the leads of the (new) current target: its true time to go is an integer number of steps
            togo = swing.cur.step - swing.steps  # (N,)
            hit = swing.cur.active[:, None] & (togo[:, None] == lead_t[None, :])  # (N, L)
            if bool(hit.any()):
                h3 = hit[..., None]
                valid = swing.obs_valid[:, None].expand(n, L)
                dT = (swing.obs_time - togo.float() * dt)[:, None].expand(n, L)
                dp = (swing.obs_pos - swing.cur.pos)[:, None].expand(n, L, 3)
                u = (swing.obs_vel / swing.obs_vel.norm(dim=-1, keepdim=True).clamp_min(1e-9))[:, None].expand(n, L, 3)
                dist = (env.ee_pos_w - swing.cur.pos).norm(dim=-1)[:, None].expand(n, L)
                speed = env.ee_vel_w.norm(dim=-1)[:, None].expand(n, L)
                buf["valid"] = torch.where(hit, valid, buf["valid"])
                buf["dT"] = torch.where(hit & valid, dT, torch.where(hit, math.nan, buf["dT"]))
                buf["dp"] = torch.where(h3 & valid[..., None], dp, torch.where(h3, math.nan, buf["dp"]))
                buf["u"] = torch.where(h3 & valid[..., None], u, torch.where(h3, math.nan, buf["u"]))
                buf["dist"] = torch.where(hit, dist, buf["dist"])
                buf["speed"] = torch.where(hit, speed, buf["speed"])
                buf["tag"] = torch.where(hit, swing.cur.step[:, None].expand(n, L), buf["tag"])
            buf["tag"] = torch.where(dones[:, None], -1, buf["tag"])  # a new episode's steps restart at 0
            if progress and (i + 1) % 250 == 0:
                print(f"[swing_tradeoff] step {i + 1}/{steps}, {sum(len(x) for x in rows.get('pos_err', []))} "
                      f"swings, {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    if not rows:
        return {}
    out = {k: torch.cat(v).numpy() for k, v in rows.items()}
    out["leads_steps"] = np.array(leads)
    return out


# ------------------------------------------------------------------------------------------------ the summary
def _pct(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"n": 0}
    return {"n": int(x.size), "mean": float(x.mean()), **{f"p{p}": float(np.percentile(x, p)) for p in PERCENTILES}}


def summarize_perception(data: dict, dt: float) -> list[dict]:
    """Per lead: command validity, timing error dT [s] and |dT|, point error |dp| [m] and its part along the swing
    direction, the racket's distance to the target and its speed."""
    out = []
    for j, lead in enumerate(data["leads_steps"]):
        v = data["lead_valid"][:, j]
        dT, dp, u = data["lead_dT"][:, j], data["lead_dp"][:, j], data["lead_u"][:, j]
        out.append({"lead_s": float(lead * dt), "swings": int(v.size), "valid_rate": float(v.mean()),
                    "dT_s": _pct(dT[v]), "abs_dT_s": _pct(np.abs(dT[v])), "abs_dp_m": _pct(np.linalg.norm(dp[v], axis=-1)),
                    "dp_along_swing_m": _pct((dp[v] * u[v]).sum(-1)),
                    "abs_dT_below_half_step": float((np.abs(dT[v]) < dt / 2).mean()) if v.any() else None,
                    "racket_to_target_m": _pct(data["lead_dist"][:, j]), "racket_speed_mps": _pct(data["lead_speed"][:, j])})
    return out


def summarize_rewards(data: dict, dt: float, weights: dict) -> dict:
    r = {k: data[f"r_{k}"] for k in SWING_TERMS}
    total = sum(r.values())
    return {"swings": int(total.size),
            "weighted_mean": {**{k: float(v.mean()) for k, v in r.items()}, "total": float(total.mean())},
            "weight_max": {k: weights[f"w_{k[0] if k != 'orientation' else 'q'}"] for k in SWING_TERMS},
            "per_swing_return_mean": {k: float(v.mean() * dt) for k, v in r.items()},
            "racket_speed_at_T_mps": _pct(np.linalg.norm(data["ee_vel"], axis=-1)),
            "commanded_speed_mps": _pct(np.linalg.norm(data["v_cmd"], axis=-1)),
            "position_error_at_T_m": _pct(data["pos_err"]), "velocity_error_at_T_mps": _pct(data["vel_err"]),
            "face_angle_at_T_deg": _pct(np.degrees(np.arccos(np.clip(data["normal_cos"], -1, 1)))),
            "success_rate": float((data["pos_err"] < 0.1).mean()),
            "swing_step_vs_crossing_time_max_abs_s": float(np.abs(data["t_grid_err"]).max())}


def task_weights(env) -> dict:
    from legged_badminton.errors import ConfigError

    rw = env.cfg.rewards
    missing = [n for n in SWING_TERMS.values() if n not in rw]
    if missing:
        raise ConfigError(f"the task has no swing reward term(s) {missing}")
    p, q, v = (rw[n] for n in SWING_TERMS.values())  # the face term's sigma does not enter (a constant here)
    return {"w_p": float(p.weight), "sigma_p": float(p.params.get("sigma", 0.1)), "w_v": float(v.weight),
            "sigma_v": float(v.params.get("sigma", 100.0)), "w_q": float(q.weight),
            "time_window_s": float(p.params.get("time_window_s", 0.0))}


def samples_at(data: dict, j: int) -> dict:
    """The landscape's samples from lead ``j``: the swings whose command was valid then."""
    v = data["lead_valid"][:, j] & np.isfinite(data["lead_dT"][:, j])
    return {"dp": data["lead_dp"][v, j], "dT": data["lead_dT"][v, j], "u": data["lead_u"][v, j],
            "v_cmd": data["v_cmd"][v]}


def policy_miss_samples(data: dict, j: int) -> dict:
    """Samples that start from the policy's own miss at T (its sweet spot - the true target) instead of the
    perceived point's error: the measured policy moving through the point it really reached, at speed s along the
    perceived direction, timed by the perceived T at lead ``j``."""
    smp = samples_at(data, j)
    v = data["lead_valid"][:, j] & np.isfinite(data["lead_dT"][:, j])
    return dict(smp, dp=data["miss"][v])


def landscapes(data: dict, dt: float, weights: dict) -> dict:
    """Per lead and timing: the absolute-speed landscape (one speed for every swing) and the relative one (each
    swing at a fraction of its command); also, at T - dt, the same from the policy's own miss."""
    out = {"per_lead": []}
    last = len(data["leads_steps"]) - 1
    for j, lead in enumerate(data["leads_steps"]):
        variants = [("perceived", samples_at(data, j))]
        if j == last:
            variants.append(("policy_miss", policy_miss_samples(data, j)))
        for name, smp in variants:
            if smp["dT"].size < 2:
                continue
            row = {"lead_s": float(lead * dt), "samples": name, "swings": int(smp["dT"].size)}
            for timing in TIMINGS:
                land = reward_landscape(**smp, **weights, timing=timing, dt=dt)
                rel = reward_landscape(**smp, speeds=FRACTIONS, relative=True, **weights, timing=timing, dt=dt)
                s, r = best_speed(land)
                row[timing] = {"speeds": list(SPEEDS), **{k: land[k].tolist() for k in
                                                          ("position", "velocity", "total", "position_error_median")},
                               "best_speed": s, "best_total": r, "total_at_0": float(land["total"][0]),
                               "fractions": list(FRACTIONS), "fraction_total": rel["total"].tolist(),
                               **fraction_summary(smp, weights, timing, dt)}
            out["per_lead"].append(row)
    return out


def table(perc: list[dict], rew: dict, land: dict, weights: dict) -> str:
    f = lambda d, k, s=1.0, fmt="{:.3f}": fmt.format(d[k] * s) if d.get("n") else "-"  # noqa: E731
    lines = ["perceived command vs truth, by time before T (|dT| in ms, |dp| in m; p50 [p5..p95]):",
             "  lead   valid   dT p50      |dT| p50 [p5..p95]     |dp| p50 [p5..p95]    racket->target p50  speed p50"]
    for r in perc:
        lines.append(f"  {r['lead_s']:.2f}s  {r['valid_rate']:5.0%}  {f(r['dT_s'], 'p50', 1e3, '{:+6.1f}')} ms  "
                     f"{f(r['abs_dT_s'], 'p50', 1e3, '{:6.1f}')} [{f(r['abs_dT_s'], 'p5', 1e3, '{:.1f}')}.."
                     f"{f(r['abs_dT_s'], 'p95', 1e3, '{:.1f}')}]     {f(r['abs_dp_m'], 'p50')} "
                     f"[{f(r['abs_dp_m'], 'p5')}..{f(r['abs_dp_m'], 'p95')}]     "
                     f"{f(r['racket_to_target_m'], 'p50')} m            {f(r['racket_speed_mps'], 'p50', 1, '{:.2f}')}")
    w = rew["weighted_mean"]
    lines += ["", f"swing rewards at T ({rew['swings']} swings; weight x term, max {weights['w_p']:.0f} / "
                  f"{weights['w_q']:.0f} / {weights['w_v']:.0f}): position {w['position']:.0f}, orientation "
                  f"{w['orientation']:.0f}, velocity {w['velocity']:.0f}, total {w['total']:.0f}",
              f"racket speed at T p50 {rew['racket_speed_at_T_mps']['p50']:.2f} m/s (commanded p50 "
              f"{rew['commanded_speed_mps']['p50']:.1f}); reach error p50 {rew['position_error_at_T_m']['p50']:.3f} m",
              "", f"landscape (ideal swing through the perceived target; sigma_p {weights['sigma_p']}, sigma_v "
                  f"{weights['sigma_v']}, position over the path within +-{weights.get('time_window_s', 0.0)} s of "
                  f"T): expected r_p + r_q + r_v",
              "  (absolute: one speed s for every swing; relative: each swing at a fraction f of its command)",
              "  lead   samples      timing       s=0    s=4   s=10   s=19  best s | f=0.5    f=1  best f (gain %, "
              "rises from 0)"]
    for row in land["per_lead"]:
        for timing in TIMINGS:
            r = row[timing]
            t, ft = r["total"], r["fraction_total"]
            lines.append(f"  {row['lead_s']:.2f}s  {row['samples']:11s}  {timing:10s} {t[0]:6.0f} {t[4]:6.0f} "
                         f"{t[10]:6.0f} {t[19]:6.0f}  {r['best_speed']:5.0f}  | {ft[10]:6.0f} {ft[-1]:6.0f}  "
                         f"{r['best_fraction']:.2f} ({r['gain_over_parked_pct']:+.1f} %, "
                         f"{'yes' if r['rises_from_parked'] else 'no'})")
    lines.append(f"  measured policy: {w['total']:.0f}")
    return "\n".join(lines)


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def main(argv=None):
    p = Parser(description=__doc__, prog="python benchmarks/swing_tradeoff.py")
    add_flag(p, "--task", default="anymal_badminton")
    add_flag(p, "--checkpoint", help="model_<N>.pt (default: the newest committed under resources/policies/<task>/)")
    add_flag(p, "--num_envs", type=int_in(1), default=16)
    add_flag(p, "--steps", type=int_in(1), default=1500, help="control steps (one episode: 1500)")
    add_flag(p, "--seed", type=int_in(0, 2**32), default=3)
    add_flag(p, "--pool", type=int_in(16), default=512, help="shuttle trajectories in the pool (training: 4096)")
    add_flag(p, "--device", default="cpu")
    add_flag(p, "--ground_truth_command", action="store_true",
             help="the actor is told the true interception (Level I); default: the perceived one, as in training")
    add_flag(p, "--bootstrap", type=int_in(0), default=200, help="resamples for the optimal speed's interval")
    add_flag(p, "--landscape_lead", type=finite_float(0.0), default=0.01,
             help="the lead [s] whose errors the sigma and timing scans use (0.01: T - dt, the last estimate)")
    add_flag(p, "--time_window_s", type=finite_float(0.0),
             help="score the landscape's position reward over the racket's path within +-this of T "
                  "(anymal_badminton_swing_window's reward; default: the task's own, 0 for the paper's)")
    add_flag(p, "--json", help="write the numbers here")
    add_flag(p, "--verbose", action="store_true", help="Warp's per-module load lines")
    args = p.parse_args(argv)
    from legged_badminton.errors import ConfigError
    from legged_badminton.utils.atomic import atomic_write_text, check_output_file
    from legged_badminton.utils.progress import configure_warp_output

    out_path = check_output_file(args.json, "--json") if args.json else None
    ckpt = Path(args.checkpoint) if args.checkpoint else default_checkpoint(args.task)
    if not ckpt.is_file():
        raise ConfigError(f"--checkpoint: {ckpt} not found")
    configure_warp_output(args.verbose)
    t0 = time.time()
    spec, env, train_cfg = make_env(args.task, args.num_envs, args.seed, args.pool, args.device,
                                    args.ground_truth_command)
    actor, iteration = load_actor(env, spec.name, train_cfg, ckpt, args.device)
    dt = env.dt
    weights = task_weights(env)
    if args.time_window_s is not None:
        weights["time_window_s"] = args.time_window_s
    t1 = time.time()
    data = collect(env, actor, args.steps)
    t2 = time.time()
    env.close()
    if not data:
        raise ConfigError(f"no swing in {args.steps} steps of {args.num_envs} envs: run more --steps")
    perc = summarize_perception(data, dt)
    rew = summarize_rewards(data, dt, weights)
    land = landscapes(data, dt, weights)
    leads = list(data["leads_steps"] * dt)
    j = int(np.argmin([abs(x - args.landscape_lead) for x in leads]))
    smp = samples_at(data, j)
    scans = {"lead_s": leads[j], "swings": int(smp["dT"].size)}
    if smp["dT"].size >= 2:
        for timing in TIMINGS:
            scans[timing] = {"sigma": sigma_scan(smp, weights, timing, dt), "timing": timing_scan(smp, weights, timing,
                                                                                                dt)}
            if args.bootstrap:
                scans[timing]["best_speed_bootstrap_p5_p50_p95"] = bootstrap_best(smp, weights, timing, dt,
                                                                                  args.bootstrap, args.seed)
    print(table(perc, rew, land, weights))
    for timing in TIMINGS:
        if timing not in scans:
            continue
        fast = [r for r in scans[timing]["sigma"] if r["best_speed"] >= FAST]
        tfast = [r for r in scans[timing]["timing"] if r["best_speed"] >= FAST]
        boot = scans[timing].get("best_speed_bootstrap_p5_p50_p95")
        print(f"\n[{timing}, errors at {scans['lead_s']:.2f} s before T] optimal single speed"
              + (f" (bootstrap p5/p50/p95 {'/'.join(f'{x:.0f}' for x in boot)} m/s)" if boot else "")
              + f"; >= {FAST:.0f} m/s optimal at (sigma_p, sigma_v): "
              + (", ".join(f"({r['sigma_p']}, {r['sigma_v']:g})" for r in fast) or "none of the grid"))
        print("  (sigma_p, sigma_v) -> best s, best f (gain over parked %, rises from 0): "
              + ", ".join(f"({r['sigma_p']}, {r['sigma_v']:g}) -> {r['best_speed']:.0f}, {r['best_fraction']:.2f} "
                          f"({r['gain_over_parked_pct']:+.0f} %, {'y' if r['rises_from_parked'] else 'n'})"
                          for r in scans[timing]["sigma"]))
        print("  timing error scaled: " + ", ".join(f"x{r['scale']:g} (|dT| p50 {r['abs_dT_median_ms']:.1f} ms) -> "
                                                    f"{r['best_speed']:.0f}, f {r['best_fraction']:.2f} "
                                                    f"({r['gain_over_parked_pct']:+.0f} %)"
                                                    for r in scans[timing]["timing"])
              + (f"; first >= {FAST:.0f} m/s at x{tfast[0]['scale']:g}" if tfast else ""))
    out = {"task": args.task, "checkpoint": str(ckpt), "iteration": iteration, "commit": _git_commit(),
           "command": "python benchmarks/swing_tradeoff.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "perceived_command": "ground_truth" if args.ground_truth_command else "ekf",
           "device": args.device, "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "date": datetime.datetime.now(datetime.timezone.utc).isoformat(), "num_envs": args.num_envs,
           "steps": args.steps, "seed": args.seed, "pool": args.pool, "dt": dt, "weights": weights,
           "build_s": t1 - t0, "rollout_s": t2 - t1, "perception": perc, "rewards": rew, "landscape": land,
           "scans": scans}
    if out_path is not None:
        atomic_write_text(out_path, json.dumps(_jsonable(out), indent=1) + "\n")
    return out


if __name__ == "__main__":
    from legged_badminton.utils.cli import run_cli

    sys.exit(run_cli(main))
