"""The policies a suite compares: names, their tasks, their checkpoints, and loading them onto an env.

``--policies main=R1,fov_reward=R2,...``: each name is one of :data:`POLICY_TASKS` (``main`` is ``--task``), each
value a run under ``logs/<the task's experiment>/`` (``-1``: the newest), a run directory, or a ``model_<N>.pt``
file. ``name=R1+R2+R3`` names several runs (seeds): the first is evaluated, all of them feed the training curves of
Fig. 7A-B. With ``--untrained``, a name without a run gets a freshly initialised network (labelled so everywhere).
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, field
from pathlib import Path

import torch

from legged_badminton.errors import ConfigError

# the suite's policy names and the tasks (tasks/anymal_badminton_variants.py) that trained them
POLICY_TASKS = {
    "main": None,  # --task (anymal_badminton)
    "fov_reward": "anymal_badminton_fov_reward",
    "gt_perception": "anymal_badminton_gt_perception",
    "ppo_penalty": "anymal_badminton_ppo_penalty",
    "critic_no_preemptive": "anymal_badminton_critic_no_preemptive",
    "critic_no_enhanced": "anymal_badminton_critic_no_enhanced",
    "critic_symmetric": "anymal_badminton_critic_symmetric",
}
LABELS = {
    "main": "ours (N-P3O, perception reward)",
    "fov_reward": "FOV reward",
    "gt_perception": "no perception behavior (GT)",
    "ppo_penalty": "PPO + soft over-current penalty",
    "critic_no_preemptive": "critic w/o preemptive knowledge",
    "critic_no_enhanced": "critic w/o enhanced sensor data",
    "critic_symmetric": "symmetric (privileged actor)",
}


@dataclass
class PolicySpec:
    name: str
    task: str
    checkpoint: Path | None  # None: untrained
    runs: list[Path] = field(default_factory=list)  # run directories (training curves); the first holds checkpoint

    @property
    def untrained(self) -> bool:
        return self.checkpoint is None

    @property
    def label(self) -> str:
        return LABELS[self.name] + (" [UNTRAINED]" if self.untrained else "")


def parse_policies(text: str | None) -> dict[str, list[str] | None]:
    """``"main=R1,gt_perception=R2+R3,fov_reward"`` -> {name: [runs] or None (no run given)}."""
    out: dict[str, list[str] | None] = {}
    if not text:
        return out
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, _, runs = item.partition("=")
        name = name.strip()
        if name not in POLICY_TASKS:
            raise ConfigError(f"--policies: unknown policy {name!r}; known: {', '.join(POLICY_TASKS)}")
        if name in out:
            raise ConfigError(f"--policies: {name!r} given twice")
        out[name] = [r.strip() for r in runs.split("+") if r.strip()] if runs else None
    return out


def _checkpoint_in(run: Path) -> Path:
    from legged_badminton.utils.checkpoint import list_checkpoints

    ckpts = list_checkpoints(run)
    if not ckpts:
        raise ConfigError(f"--policies: no model_<N>.pt in {run}")
    return ckpts[max(ckpts)]


def resolve_run(name: str, task: str, run: str, logs_root: str, checkpoint: int | None = None) -> tuple[Path, Path]:
    """(checkpoint file, run directory) of one run given as a .pt file, a run directory or a run name."""
    from legged_badminton.envs import get_task
    from legged_badminton.utils.cli import find_checkpoint

    path = Path(run)
    if path.suffix == ".pt":
        if not path.is_file():
            raise ConfigError(f"--policies: {name}: checkpoint file {path} not found")
        return path, path.parent
    if path.is_dir() and any(path.glob("model_*.pt")):
        ckpt = _checkpoint_in(path) if checkpoint in (None, -1) else path / f"model_{checkpoint}.pt"
        if not ckpt.is_file():
            raise ConfigError(f"--checkpoint: {ckpt} not found")
        return ckpt, path
    experiment = get_task(task).train_cfg().experiment_name
    ckpt = find_checkpoint(logs_root, experiment, run, -1 if checkpoint is None else checkpoint, task=task)
    return ckpt, ckpt.parent


def resolve_policies(task: str, policies: str | None, load_run: str | None, checkpoint: int | None,
                     untrained: bool, logs_root: str) -> list[PolicySpec]:
    """The policies to evaluate, checkpoints resolved (nothing loaded yet). ``main`` is always among them: from
    ``--load_run`` or ``--policies main=...``, else untrained with ``--untrained``, else the task's newest run."""
    wanted = parse_policies(policies)
    if load_run is not None:
        if wanted.get("main"):
            raise ConfigError("--load_run and --policies main=... both name the main policy; give one")
        wanted["main"] = [load_run]
    wanted.setdefault("main", None)
    specs = []
    for name, runs in wanted.items():
        t = task if name == "main" else POLICY_TASKS[name]
        if runs is None and not untrained:
            if name != "main":
                raise ConfigError(f"--policies: {name!r} has no run (write {name}=RUN), and --untrained is not set")
            runs = ["-1"]  # like evaluate.py: the task's newest run
        if runs is None:
            specs.append(PolicySpec(name, t, None))
            continue
        resolved = [resolve_run(name, t, r, logs_root, checkpoint if name == "main" and i == 0 else None)
                    for i, r in enumerate(runs)]
        specs.append(PolicySpec(name, t, resolved[0][0], [d for _, d in resolved]))
    return sorted(specs, key=lambda s: list(POLICY_TASKS).index(s.name))


def load_policy(spec: PolicySpec, env, device: str, seed: int):
    """(deterministic actor, critic, gamma) of ``spec`` on ``env`` (built from ``spec.task``'s config). An untrained
    policy's networks are initialised from ``seed``, the same for every env of the suite."""
    from rsl_rl.runners import OnPolicyRunner

    from legged_badminton.envs import get_task
    from legged_badminton.rl.runner import load_for_evaluation
    from legged_badminton.utils.checkpoint import CheckpointError, read_checkpoint

    train_cfg = get_task(spec.task).train_cfg()
    torch.manual_seed(seed)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints every model; the suite builds several envs
        runner = OnPolicyRunner(env, train_cfg.to_rsl_rl(), None, device=device)
    if spec.checkpoint is not None:
        try:  # full or evaluation-only checkpoints alike: the optimizer state is not loaded
            load_for_evaluation(runner.alg, read_checkpoint(spec.checkpoint))
        except CheckpointError as e:
            raise ConfigError(f"--policies: {spec.name}: {e}") from None
        except RuntimeError as e:  # a checkpoint of another task (observation sizes differ)
            first = str(e).strip().splitlines()[0]
            raise ConfigError(f"--policies: {spec.name}: {spec.checkpoint} does not fit task {spec.task} "
                              f"({first})") from None
    actor = runner.get_inference_policy(device)
    critic = runner.alg.critic
    critic.eval()
    return actor, critic, float(train_cfg.algorithm.gamma)
