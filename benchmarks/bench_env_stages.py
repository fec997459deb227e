"""Where an env step's time goes: each phase of ``LeggedEnv.step`` timed on the device and on the host.

    python benchmarks/bench_env_stages.py --task anymal_badminton --num_envs 4096 [--steps 100] [--kernels 15]
                                          [--terms] [--json OUT.json]

The phases, in step order: ``pre`` (actions to joint targets), ``physics`` (the captured Newton graph), ``post``
(derived state, pushes, the command terms with the perception, terminations, rewards, costs), ``reset_warp`` (the
solver-side part of the resets), ``after`` (the rest of the resets and the observations) and ``other`` (the stages'
random-number blocks, the TensorDict, the step's bookkeeping: the total less the phases).

``device_ms``: the time between CUDA events recorded on the torch stream around the phase (the physics joins that
stream when its Warp section ends), summed over the timed steps, per step. With the host ahead of the device this is
the phase's kernel time; where the device waits for the host's launches it includes that wait. ``host_ms``: the
host's time inside the phase (no synchronization): a phase whose host time is as long as its device time is bound by
its launches, not its kernels. On the CPU both columns are the host's time.

``--kernels K`` then profiles 10 more steps with torch.profiler and lists the K kernels (CPU: operators) with the most
device time, each with the phase it ran in. ``--terms`` builds a second env with eager stages and times each of the
task's terms inside them (command terms' update and reset, reward and observation terms, refresh, terminations,
constraints): the cost of each before Inductor fuses them.
"""

from __future__ import annotations

import datetime
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from legged_badminton.utils.cli import Parser, add_compile_mode_flag, add_flag, int_in  # noqa: E402

PHASES = ("pre", "physics", "post", "reset_warp", "after")
# the env attribute behind each phase; ``step`` looks each up on the instance at call time
PHASE_ATTRS = {"pre": "_stage_pre", "physics": "step_physics", "post": "_stage_post_physics",
               "reset_warp": "_reset_warp", "after": "_stage_after_reset"}


class PhaseTimer:
    """Wraps callables (``name -> (object, attribute)``; default: the env's phases); records device events (CUDA)
    and host time per call. A callable reached under two names is timed under the first."""

    def __init__(self, env, targets: dict[str, tuple[object, str]] | None = None):
        self.env = env
        self.cuda = torch.device(env.device).type == "cuda"
        targets = targets if targets is not None else {p: (env, a) for p, a in PHASE_ATTRS.items()}
        self.names = list(targets)
        self.events: dict[str, list] = {p: [] for p in self.names}
        self.host: dict[str, float] = dict.fromkeys(self.names, 0.0)
        self.calls: dict[str, int] = dict.fromkeys(self.names, 0)
        self.active = False
        self._orig: list[tuple[object, str, object]] = []
        seen = set()
        for name, (obj, attr) in targets.items():
            if (id(obj), attr) in seen:
                continue
            seen.add((id(obj), attr))
            fn = getattr(obj, attr)
            self._orig.append((obj, attr, fn))
            setattr(obj, attr, self._wrap(name, fn))

    def _wrap(self, name, fn):
        def timed(*args, **kwargs):
            if not self.active:
                return fn(*args, **kwargs)
            with torch.profiler.record_function(f"env/{name}"):
                t = time.perf_counter()
                if self.cuda:
                    start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
                    start.record()
                out = fn(*args, **kwargs)
                if self.cuda:
                    end.record()
                    self.events[name].append((start, end))
                self.host[name] += time.perf_counter() - t
                self.calls[name] += 1
            return out
        return timed

    def restore(self):
        for obj, attr, fn in reversed(self._orig):
            setattr(obj, attr, fn)

    def device_s(self) -> dict[str, float]:
        if not self.cuda:
            return dict(self.host)
        torch.cuda.synchronize()
        return {p: sum(s.elapsed_time(e) for s, e in ev) / 1e3 for p, ev in self.events.items()}


def _sync(env):
    if torch.device(env.device).type == "cuda":
        import warp as wp

        torch.cuda.synchronize()
        wp.synchronize_device(env.device)


def _random_actions(env, n: int, seed: int) -> torch.Tensor:
    gen = torch.Generator(device=env.device).manual_seed(seed)
    return torch.randn(n, env.num_envs, env.num_actions, device=env.device, generator=gen) * 0.5


def _timed_steps(env, timer: PhaseTimer, steps: int, warmup: int, seed: int) -> tuple[float, dict[str, float]]:
    """``warmup`` untimed then ``steps`` timed env steps under random actions (std 0.5); the wall time of the timed
    steps and the timer's device seconds per name. The env's callables are restored in every case."""
    acts = _random_actions(env, warmup + steps, seed)
    try:
        for k in range(warmup):
            env.step(acts[k])
        _sync(env)
        timer.active = True
        t = time.perf_counter()
        for k in range(steps):
            env.step(acts[warmup + k])
        _sync(env)
        wall = time.perf_counter() - t
        timer.active = False
        return wall, timer.device_s()
    finally:
        timer.restore()


def term_targets(env) -> dict[str, tuple[object, str]]:
    """The task's own parts inside the phases: the command terms' update and reset, every reward and observation
    term, the state refresh, the terminations and the constraints."""
    t = {"refresh": (env, "_refresh"), "termination": (env, "_check_termination")}
    for n, term in env.command_manager.terms.items():
        for m in ("update", "reset"):
            if callable(getattr(term, m, None)):
                t[f"command/{n}.{m}"] = (term, m)
    for n, term in env.reward_terms.items():
        t[f"reward/{n}"] = (term, "func")
    for g, group in env.cfg.observations.items():
        for n, term in group.terms.items():
            t[f"obs/{g}.{n}"] = (term, "func")
    if env.constraint_manager is not None:
        t["constraints"] = (env.constraint_manager, "compute")
    return t


def bench_terms(env, steps: int, warmup: int = 10, seed: int = 0) -> list[dict]:
    """Device and host milliseconds per step of each of ``term_targets`` (eager envs only: a timer inside a
    compiled stage would break its graph), most expensive first."""
    if getattr(env, "torch_compiled", False):
        raise ValueError("bench_terms: build the env with torch_compile='never' (timers inside compiled stages)")
    timer = PhaseTimer(env, term_targets(env))
    _, device = _timed_steps(env, timer, steps, warmup, seed)
    rows = [{"name": n, "device_ms": 1e3 * device[n] / steps, "host_ms": 1e3 * timer.host[n] / steps,
             "calls_per_step": timer.calls[n] / steps} for n in timer.names if timer.calls[n]]
    return sorted(rows, key=lambda r: -r["device_ms"])


def bench_stages(env, steps: int, warmup: int = 20, seed: int = 0) -> dict:
    """Per-phase device and host milliseconds per step of ``env.step`` under random actions (std 0.5), after
    ``warmup`` untimed steps; the phases' shares of the step's wall time; env-steps per second."""
    timer = PhaseTimer(env)
    wall, device = _timed_steps(env, timer, steps, warmup, seed)
    per = {p: {"device_ms": 1e3 * device[p] / steps, "host_ms": 1e3 * timer.host[p] / steps,
               "share": device[p] / wall} for p in PHASES}
    rest = wall - sum(device.values())
    per["other"] = {"device_ms": 1e3 * rest / steps, "host_ms": float("nan"), "share": rest / wall}
    return {"num_envs": env.num_envs, "steps": steps, "step_ms": 1e3 * wall / steps,
            "env_steps_per_s": env.num_envs * steps / wall, "phases": per}


def top_kernels(env, steps: int, k: int, seed: int = 1) -> list[dict]:
    """The ``k`` kernels (CPU: operators) with the most self device time over ``steps`` steps, each with its phase."""
    from torch.profiler import ProfilerActivity, profile

    cuda = torch.device(env.device).type == "cuda"
    acts = _random_actions(env, steps, seed)
    timer = PhaseTimer(env)  # only for the record_function labels
    timer.active = True
    acts_list = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    try:
        with profile(activities=acts_list) as prof:
            for i in range(steps):
                env.step(acts[i])
            _sync(env)
    finally:
        timer.restore()
    events = prof.events()
    phase_of = _phase_ranges(events)
    totals: dict[tuple[str, str], float] = {}
    for e in events:
        if e.device_type != torch.autograd.DeviceType.CPU or e.name.startswith("env/"):
            continue
        if cuda:  # a kernel is attached to the host event that launched it: its phase is that event's
            items = [(kn.name, kn.duration) for kn in e.kernels]
        else:  # leaf operators only, so that no time counts twice
            items = [] if e.cpu_children else [(e.name, e.self_cpu_time_total)]
        for name, t_us in items:
            if t_us > 0:
                key = (name, phase_of(e.time_range.start))
                totals[key] = totals.get(key, 0.0) + t_us
    rows = sorted(totals.items(), key=lambda kv: -kv[1])[:k]
    return [{"name": n[:120], "phase": ph, "ms_per_step": us / 1e3 / steps} for (n, ph), us in rows]


def _phase_ranges(events):
    ranges = [(e.time_range.start, e.time_range.end, e.name[4:]) for e in events if e.name.startswith("env/")
              and e.device_type == torch.autograd.DeviceType.CPU]

    def phase_of(t_us):
        for s, e, name in ranges:
            if s <= t_us <= e:
                return name
        return "other"
    return phase_of


def main(argv=None):
    p = Parser(description=__doc__)
    add_flag(p, "--task", default="anymal_badminton")
    add_flag(p, "--num_envs", type=int_in(1), default=4096)
    add_flag(p, "--steps", type=int_in(1), default=100)
    add_flag(p, "--kernels", type=int_in(0), default=15, help="list this many top kernels (0: no profile)")
    add_flag(p, "--terms", action="store_true",
             help="also time each command, reward and observation term, on a second, eager env")
    add_flag(p, "--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    add_compile_mode_flag(p, default="auto")
    add_flag(p, "--json", help="write results here")
    add_flag(p, "--verbose", action="store_true", help="Warp's per-module load lines")
    args = p.parse_args(argv)
    from legged_badminton.envs import get_task
    from legged_badminton.utils.progress import configure_warp_output

    configure_warp_output(args.verbose)
    spec = get_task(args.task)
    cfg = spec.env_cfg()
    cfg.num_envs, cfg.torch_compile_mode = args.num_envs, args.compile_mode
    env = spec.env_class(cfg, device=args.device)
    out = bench_stages(env, args.steps)
    from torch._dynamo.utils import counters  # whether Inductor skipped a stage's CUDA graph


    out["kernels"] = top_kernels(env, 10, args.kernels) if args.kernels else []
    card = torch.cuda.get_device_name(0) if args.device.startswith("cuda") else platform.processor() or "cpu"
    out.update({"task": args.task, "card": card, "date": datetime.date.today().isoformat(),
                "torch_compiled": bool(getattr(env, "torch_compiled", False)),
                "compile_mode": getattr(env, "torch_compile_mode", args.compile_mode),
                "cuda_graphs": bool(getattr(env, "cuda_graphs", False)),
                "cudagraph_skips": int(counters["inductor"]["cudagraph_skips"])})
    print(f"\n{args.task}, {args.num_envs} envs on {card}: {out['step_ms']:.2f} ms per step, "
          f"{out['env_steps_per_s']:,.0f} env-steps/s (compiled stages: {out['torch_compiled']}, mode "
          f"{out['compile_mode']}, CUDA graphs: {out['cuda_graphs']}, stages skipped by them: {out['cudagraph_skips']})\n")
    print("| phase | device ms / step | host ms / step | share of the step |")
    print("|---|---:|---:|---:|")
    for name, r in out["phases"].items():
        print(f"| {name} | {r['device_ms']:.3f} | {r['host_ms']:.3f} | {100 * r['share']:.1f} % |")
    if out["kernels"]:
        print("\n| kernel | phase | ms / step |\n|---|---|---:|")
        for r in out["kernels"]:
            print(f"| `{r['name']}` | {r['phase']} | {r['ms_per_step']:.3f} |")
    env.close()
    if args.terms:  # eager: the per-term cost before fusion, i.e. which term issues the heavy or the many kernels
        cfg = spec.env_cfg()
        cfg.num_envs, cfg.torch_compile = args.num_envs, "never"
        env = spec.env_class(cfg, device=args.device)
        out["terms_eager"] = bench_terms(env, min(args.steps, 50))
        env.close()
        print("\n| term (eager env) | device ms / step | host ms / step | calls / step |\n|---|---:|---:|---:|")
        for r in out["terms_eager"][:30]:
            print(f"| {r['name']} | {r['device_ms']:.3f} | {r['host_ms']:.3f} | {r['calls_per_step']:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=float))
    return out


if __name__ == "__main__":
    main()
