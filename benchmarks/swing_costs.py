"""What does a fast swing cost in the task's own reward? Scripted swings at several racket speeds, scored by the env.

    python benchmarks/swing_costs.py [--speeds 0,2,4,8,12,16] [--command_speed 12] [--iterations 10]
                                     [--json OUT.json] [--traces]

The task's env (``anymal_badminton``, CPU, one env per speed) in swing_feasibility.py's setting: play config (no
observation noise, DR or pushes), no reset noise, the robot at the court centre facing the net, the legs at action 0
(their default PD: standing). Every env gets the same swing target by hand: time T, position, face normal and a
commanded racket velocity of ``--command_speed`` along the swing's own direction of motion at T. So the position and
orientation rewards are the same for every speed, and the speed is what differs.

The swing is one joint-space path through one pose ``Q_T`` at T, run at different speeds:
``q(t) = Q_T + lam * DIRECTION * S(t)``, where S' is a cos^2 bump of half-width ``--half_width`` steps centred on T
(S(T) = 0: every speed passes Q_T at T; a wider path for a faster swing). ``lam`` sets the joint speeds at T, and
so the racket speed. ``lam = 0`` is the parked swing: the arm waits at Q_T. Before the bump the arm winds up from the
default pose to the path's start (smoothstep, ``WINDUP`` steps after the robot has settled), ending before the
window. The arm's targets are ``q_d + (kd / kp) qd_d + c``. The PD's lead cancels its damping; ``c`` is learned
over ``--iterations`` runs (iterative learning control, on the deterministic sim) until the joints track the path.
``lam`` is rescaled each run toward the requested speed at T. A policy could command the same targets: actions
``(target - default) / action_scale``. The action-rate term scores this target sequence, not the only one that
makes the motion.

The last run is the measurement. Each step, each reward term's contribution ``weight * dt * value`` is read from the
env's own per-term episode sums (``env.episode_sums``: their step-to-step difference), the total from the reward it
returns, the arm-current cost from ``extras["costs"]`` (N-P3O's indicator, |I| > 8 A) and |I| from the constraint
manager's values. All are summed over the window from ``BEFORE`` steps before T to ``AFTER`` after (clock steps
T - 50 ... T + 30, 0.81 s). That window holds the whole strike (T +- half_width) and its braking; the wind-up before it
is the same slow move for every speed.
"""

# no ``from __future__ import annotations``: the tests load this file outside sys.modules (conftest.load_benchmark)
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import swing_feasibility as sf  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag, finite_float, int_in  # noqa: E402

# The pass pose and the joint-rate direction: a roll-dominated swing like swing_feasibility.py's fastest legal one
# (forearm and wrist roll, some shoulder rotation and wrist pitch; its joint-speed ratios), with the signs and the
# pose chosen by a one-off random search over FK for sweet-spot speed per rad/s (1.2 m/s at the largest joint
# speed: 16 m/s needs 13.3 rad/s, inside 17) with the motion 5 deg off FORWARD, the face within 3 deg of face-on and
# the sweet spot at 1.77 m with the base at its reset height (1.65 m once it stands; the swing-height band is
# 1.52-2.02 m), to the robot's right.
Q_T = np.array([-1.71, 0.41, 1.45, 0.31, -0.70, 1.81])
DIRECTION = np.array([0.24, 0.01, -0.04, -1.0, -0.34, -0.93])
SETTLE, WINDUP = 30, 60  # control steps: the robot settles after its reset, then the arm winds up
T_STEP = 150  # the swing's clock step (1.5 s after the reset)
HALF_WIDTH = 15  # control steps: the bump's half-width (the strike lasts 0.3 s)
BEFORE, AFTER = 50, 30  # the window: clock steps T - BEFORE ... T + AFTER
COMMAND_SPEED = 12.0  # m/s: the paper's Fig. 3B example (10.8 m/s executed at a 12 m/s command)
SPEEDS = (0.0, 2.0, 4.0, 8.0, 12.0, 16.0)
ILC_GAIN = 1.0  # share of the next step's tracking error added to this step's target per run
SWING_TERMS = ("ee_pos_tracking", "ee_orientation_tracking", "ee_swing_velocity")
TASK_TERMS = ("perception_error", "face_the_net")  # dense task rewards, not regularizers
POSITION_MAX = 6400.0  # the position reward's weight: at most 6400 x dt = 64 per swing in the return


def build_env(num_envs: int, seed: int = 0, pool: int = 16, device: str = "cpu", rough: bool = False):
    """swing_feasibility.py's env, with no standing envs: every env swings (the targets are set by hand). The floor
    is flat unless ``rough``: the task's 6 cm bumps differ between the worlds, and tilt each robot's base, and so
    its sweet spot at Q_T, differently by a few cm (a few rewards of r_p), which one shared target cannot absorb."""
    spec, cfg = sf.env_cfg(num_envs, seed, pool)
    cfg.commands["swing"] = dataclasses.replace(cfg.commands["swing"], standing_ratio=0.0)
    if not rough:
        cfg.terrain = dataclasses.replace(cfg.terrain, max_height_diff=0.0)
    cfg.validate()
    return spec.env_class(cfg, device=device)


def bump(steps: int, t_step: int, half: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """S(t) [s] and S'(t) at the end of every control step (loop index i: clock i + 1): S' = cos^2(pi x / 2) with
    x = (t - T) / (half dt) inside |x| < 1, S(T) = 0, S = +-half dt / 2 outside."""
    x = (np.arange(steps) + 1 - t_step) / half
    xc = np.clip(x, -1.0, 1.0)
    s = half * dt * (xc / 2 + np.sin(np.pi * xc) / (2 * np.pi))
    return s, np.where(np.abs(x) < 1, np.cos(np.pi * xc / 2) ** 2, 0.0)


def desired(arm, lam: np.ndarray, steps: int, dt: float, half: int = HALF_WIDTH) -> tuple[np.ndarray, np.ndarray]:
    """(steps, N, 6) joint path and joint rates: default pose while settling, smoothstep to the path's start,
    then ``Q_T + lam DIRECTION S(t)``."""
    s, _ = bump(steps, T_STEP, half, dt)
    path = Q_T + (lam[None, :, None] * DIRECTION) * s[:, None, None]
    start = path[SETTLE + WINDUP - 1]
    ramp = np.array([sf._smoothstep((i + 1 - SETTLE) / WINDUP) for i in range(steps)])
    wind = arm.default + ramp[:, None, None] * (start - arm.default)
    q = np.where((np.arange(steps) < SETTLE + WINDUP)[:, None, None], wind, path)
    return q, np.gradient(q, dt, axis=0)


def set_target(env, pos: np.ndarray, vel: np.ndarray, normal: np.ndarray) -> None:
    """Every env's current swing: at ``T_STEP`` on the commands' clock, at ``pos`` from the env's origin (the worlds
    are laid out side by side), with the given world velocity and face normal. Right after a reset: the next target
    keeps its draw, seconds later."""
    sw = env.command("swing")
    n = env.num_envs
    t = lambda a: torch.as_tensor(np.broadcast_to(a, (n, 3)).copy(), dtype=torch.float32, device=env.device)  # noqa
    sw.cur.assign(torch.ones(n, dtype=torch.bool, device=env.device),
                  {"active": torch.ones(n, dtype=torch.bool, device=env.device),
                   "step": torch.full((n,), T_STEP, dtype=torch.long, device=env.device),
                   "pos": env.env_origins + t(pos), "vel": t(vel), "normal": t(normal)})


def run_pass(env, arm, targets: np.ndarray, target: dict) -> dict[str, np.ndarray]:
    """One run from a reset with absolute arm targets ``targets`` (steps, N, 6), the legs at action 0. Per step
    (host arrays, (steps, N, ...)): each reward term's contribution (the step's difference of ``env.episode_sums``),
    the total reward the env returns, the constraint cost and |I|, the done flags, the arm's joints and the racket."""
    from legged_badminton.envs.badminton.swing_command import racket_normal

    steps, n = targets.shape[:2]
    env.reset()
    set_target(env, target["pos"], target["vel"], target["normal"])
    sw, cm = env.command("swing"), env.constraint_manager
    actions = torch.zeros(n, env.num_actions, device=env.device)
    out: dict[str, list] = {}

    def keep(k, v):
        out.setdefault(k, []).append(v.detach().cpu().numpy().astype(float).copy())

    with torch.no_grad():
        for i in range(steps):
            actions[:, arm.index] = torch.as_tensor((targets[i] - arm.default) / arm.scale, dtype=torch.float32,
                                                    device=env.device)
            before = {k: s.clone() for k, s in env.episode_sums.items()}
            _, rew, done, extras = env.step(actions)
            for k, s in env.episode_sums.items():
                keep(f"term/{k}", s - before[k])
            keep("reward", rew)
            keep("cost", extras["costs"][:, cm.index("arm_current")])
            keep("current", cm.values[:, cm.index("arm_current")])
            keep("done", done.float())
            keep("event", sw.swing_event.float())
            for k in ("swing_pos_error", "swing_vel_error", "swing_normal_cos"):
                keep(k, getattr(sw, k))
            keep("q", env.joint_pos[:, arm.index])
            keep("motor_speed", env.actuator.omega_motor[:, arm.index])
            keep("ee_pos", env.ee_pos_w)
            keep("ee_vel", env.ee_vel_w)
            keep("normal", racket_normal(env))
    return {k: np.stack(v) for k, v in out.items()}


def learn(env, arm, speeds: np.ndarray, iterations: int, command_speed: float, half: int = HALF_WIDTH,
          log=print) -> tuple[dict, np.ndarray, dict]:
    """Iterative learning control of the swings, then the measured run. Each run: targets ``q_d + lead + c``;
    afterwards ``c[i] += ILC_GAIN e[i + 1]`` (e = q_d - q: a target acts on the joint by the end of the next step)
    and ``lam`` moves toward the requested speed at T. The swing target of each run comes from the run before: the
    slowest swing's sweet spot and face at T, and the fastest's direction of motion at T times ``command_speed``.
    Returns the measured run's records, the final lam and the target."""
    steps, n, dt = T_STEP + AFTER, len(speeds), env.dt
    lead = arm.kd / arm.kp  # the PD's damping, cancelled by a target ahead of the joint: kd qd / kp
    jac = sf.jacobian(env, arm, Q_T)  # (6, 3): sweet-spot velocity per joint rate, base at rest
    lam = speeds / np.linalg.norm(jac.T @ DIRECTION)
    corr = np.zeros((steps, n, 6))
    u = jac.T @ DIRECTION / np.linalg.norm(jac.T @ DIRECTION)
    target = {"pos": np.zeros(3), "vel": command_speed * u, "normal": np.array([0.0, 0.0, 1.0])}
    k = T_STEP - 1  # loop index of the swing step
    slow, fast = int(np.argmin(speeds)), int(np.argmax(speeds))
    for it in range(iterations + 1):
        q_d, qd_d = desired(arm, lam, steps, dt, half)
        rec = run_pass(env, arm, q_d + lead * qd_d + corr, target)
        v_t = np.linalg.norm(rec["ee_vel"][k], axis=-1)
        err = q_d - rec["q"]
        log(f"  run {it}: speed at T {np.round(v_t, 2).tolist()} m/s, joint error at T "
            f"{np.round(np.linalg.norm(err[k], axis=-1), 3).tolist()} rad, max over the strike "
            f"{np.round(np.abs(err[k - half:k + half]).max(axis=(0, 2)), 3).tolist()} rad", flush=True)
        if it == iterations:
            return rec, lam, target
        corr[:-1] += ILC_GAIN * err[1:]
        lam = np.where(speeds > 0, lam * np.clip(speeds / np.maximum(v_t, 1e-3), 0.5, 2.0), 0.0)
        vel = rec["ee_vel"][k, fast]
        if np.linalg.norm(vel) > 1e-3:
            target["vel"] = command_speed * vel / np.linalg.norm(vel)
        target["pos"] = rec["ee_pos"][k, slow] - env.env_origins[slow].cpu().numpy()
        target["normal"] = rec["normal"][k, slow]
    raise AssertionError("unreachable")


def window() -> slice:
    """Loop indices of clock steps T - BEFORE ... T + AFTER (loop index i ends at clock i + 1)."""
    return slice(T_STEP - BEFORE - 1, T_STEP + AFTER)


def regularizers(names) -> list[str]:
    return [k for k in names if k not in SWING_TERMS + TASK_TERMS]


def summarize(rec: dict, speeds: np.ndarray, lam: np.ndarray, command_vel: np.ndarray, limit: float) -> list[dict]:
    """One row per swing: the racket at T, every reward term summed over the window, the arm-current cost."""
    w, k = window(), T_STEP - 1
    pre = slice(w.start, k)  # the window's steps before T
    names = [key[5:] for key in rec if key.startswith("term/")]
    u = command_vel / np.linalg.norm(command_vel)
    rows = []
    for i, v in enumerate(speeds):
        terms = {n: float(rec[f"term/{n}"][w, i].sum()) for n in names}
        over = rec["cost"][:, i] > 0
        rows.append({
            "requested_speed": float(v), "lam": float(lam[i]),
            "speed_at_T": float(np.linalg.norm(rec["ee_vel"][k, i])),
            "speed_along_command_at_T": float(rec["ee_vel"][k, i] @ u),
            "swing_fired_at_T": bool(rec["event"][k, i] > 0 and rec["event"][w, i].sum() == 1),
            "done_in_run": bool(rec["done"][:, i].any()),
            "position_error_at_T": float(rec["swing_pos_error"][k, i]),
            "velocity_error_at_T": float(rec["swing_vel_error"][k, i]),
            "normal_angle_deg_at_T": math.degrees(math.acos(min(1.0, float(rec["swing_normal_cos"][k, i])))),
            "terms": terms, "regularizers": float(sum(terms[n] for n in regularizers(names))),
            "sum_of_terms": float(sum(terms.values())), "env_reward": float(rec["reward"][w, i].sum()),
            "steps_over_limit": int(over[w].sum()), "steps_over_limit_before_T": int(over[pre].sum()),
            "cost": float(rec["cost"][w, i].sum()),
            "peak_current": float(np.abs(rec["current"][w, i]).max()),
            "peak_current_before_T": float(np.abs(rec["current"][pre, i]).max()),
            "peak_current_outside_window": float(np.abs(rec["current"][: w.start, i]).max()),
            "peak_motor_speed": float(np.abs(rec["motor_speed"][w, i]).max()),
            "current_limit": limit,
        })
    ref = rows[int(np.argmin(speeds))]
    for r in rows:  # against the slowest (parked) swing
        d = {n: r["terms"][n] - ref["terms"][n] for n in r["terms"]}
        reg = {n: d[n] for n in regularizers(d)}
        r["delta_terms"] = d
        r["velocity_gain"] = d["ee_swing_velocity"]
        r["delta_regularizers"] = float(sum(reg.values()))
        r["largest_regularizer_cost"] = min(reg, key=reg.get) if reg else None
        # r_p and r_q are left out: the target is the same for every speed, so their change is the scripted
        # swing's tracking miss at T (reported), not a price of the speed
        r["net_velocity_and_regularizers"] = float(r["velocity_gain"] + r["delta_regularizers"])
    return rows


def _num(x: float) -> str:
    return "0" if x == 0 else (f"{x:.2f}" if abs(x) >= 0.1 else f"{x:.1e}")


def table(rows: list[dict], weights: dict[str, float]) -> str:
    """Two markdown tables: the swings against the parked one, and every term per swing."""
    head = ("| requested v [m/s] | v at T (along v*) | miss at T [cm] | r_p | r_q | r_v | r_v gain vs parked "
            "| regularizers | their change vs parked | largest regularizer change | net: r_v gain + regularizer change "
            "| net, % of 64 | steps > 8 A (before T) | peak abs(I) [A] (before T) | peak motor speed [rad/s] |")
    lines = [head, "|" + "---:|" * (head.count("|") - 1)]
    for r in rows:
        t = r["terms"]
        big = r["largest_regularizer_cost"]
        lines.append(
            f"| {r['requested_speed']:g} | {r['speed_at_T']:.2f} ({r['speed_along_command_at_T']:.2f}) "
            f"| {100 * r['position_error_at_T']:.1f} | {t['ee_pos_tracking']:.2f} | {t['ee_orientation_tracking']:.2f} "
            f"| {t['ee_swing_velocity']:.2f} | {r['velocity_gain']:+.2f} | {_num(r['regularizers'])} "
            f"| {_num(r['delta_regularizers'])} | {big} {_num(r['delta_terms'][big]) if big else ''} "
            f"| {r['net_velocity_and_regularizers']:+.2f} "
            f"| {100 * r['net_velocity_and_regularizers'] / (POSITION_MAX * 0.01):+.1f} "
            f"| {r['steps_over_limit']} ({r['steps_over_limit_before_T']}) "
            f"| {r['peak_current']:.1f} ({r['peak_current_before_T']:.1f}) | {r['peak_motor_speed']:.1f} |")
    head2 = "| term | weight | " + " | ".join(f"v = {r['requested_speed']:g}" for r in rows) + " |"
    lines += ["", head2, "|---|" + "---:|" * (head2.count("|") - 2)]
    for n in rows[0]["terms"]:
        lines.append(f"| {n} | {weights[n]:g} | " + " | ".join(_num(r["terms"][n]) for r in rows) + " |")
    for label, key in (("sum of the terms", "sum_of_terms"), ("env's total reward", "env_reward"),
                       ("arm-current cost (steps > 8 A)", "cost")):
        lines.append(f"| **{label}** | | " + " | ".join(_num(r[key]) for r in rows) + " |")
    return "\n".join(lines)


def _commit() -> str | None:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv=None) -> dict:
    p = Parser(description=__doc__)
    add_flag(p, "--speeds", default=",".join(f"{v:g}" for v in SPEEDS),
             help="racket speeds at T [m/s], one env each; the slowest is the reference (0: parked)")
    add_flag(p, "--command_speed", type=finite_float(0.0, lo_open=False), default=COMMAND_SPEED,
             help="the commanded racket speed at T [m/s]")
    add_flag(p, "--iterations", type=int_in(0), default=10, help="learning runs before the measured one")
    add_flag(p, "--half_width", type=int_in(2, T_STEP - SETTLE - WINDUP), default=HALF_WIDTH,
             help="control steps from the strike's start to T (and from T to its end)")
    add_flag(p, "--seed", type=int_in(0), default=0)
    add_flag(p, "--rough", action="store_true", help="the task's rough floor (default: flat, see build_env)")
    add_flag(p, "--device", default="cpu")
    add_flag(p, "--json", help="write the rows (and the settings) here")
    add_flag(p, "--traces", action="store_true", help="per-step records of the measured run in the JSON")
    add_flag(p, "--verbose", action="store_true", help="Warp's per-module load lines")
    args = p.parse_args(argv)
    try:
        speeds = np.array([float(x) for x in args.speeds.split(",") if x.strip()])
    except ValueError:
        p.error(f"--speeds: expected comma-separated numbers, got {args.speeds!r}")
    if len(speeds) == 0 or not np.isfinite(speeds).all() or (speeds < 0).any():
        p.error(f"--speeds: expected speeds >= 0, got {args.speeds!r}")
    from legged_badminton.utils.progress import configure_warp_output

    configure_warp_output(args.verbose)
    t0 = time.time()
    env = build_env(len(speeds), args.seed, device=args.device, rough=args.rough)
    arm = sf.ArmInfo.of(env)
    limit = float(env.constraint_manager.terms["arm_current"].limit)
    print(f"anymal_badminton: {len(speeds)} envs on {args.device}, built in {time.time() - t0:.1f} s; T = "
          f"{T_STEP * env.dt:.2f} s, strike T +- {args.half_width * env.dt:.2f} s, window T - {BEFORE * env.dt:.2f} s"
          f" ... T + {AFTER * env.dt:.2f} s, command {args.command_speed:g} m/s", flush=True)
    rec, lam, target = learn(env, arm, speeds, args.iterations, args.command_speed, args.half_width)
    weights = {n: t.weight for n, t in env.reward_terms.items()}
    env.close()
    rows = summarize(rec, speeds, lam, target["vel"], limit)
    print("\n" + table(rows, weights))
    out = {"task": "anymal_badminton", "device": args.device, "argv": sys.argv[1:] if argv is None else list(argv),
           "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "commit": _commit(),
           "date": datetime.datetime.now(datetime.timezone.utc).isoformat(), "dt": 0.01, "t_step": T_STEP,
           "half_width_steps": args.half_width, "window_steps": [T_STEP - BEFORE, T_STEP + AFTER],
           "iterations": args.iterations, "command_speed": args.command_speed, "q_T": Q_T.tolist(),
           "direction": DIRECTION.tolist(), "target": {k: np.asarray(v).tolist() for k, v in target.items()},
           "weights": weights, "rows": rows, "wall_s": time.time() - t0}
    if args.traces:
        out["traces"] = {k: v.tolist() for k, v in rec.items()}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
