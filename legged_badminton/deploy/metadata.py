"""What a deployed policy needs to know besides its weights, as one JSON document (``FORMAT_VERSION``).

It is written into the ONNX file (``metadata_props["legged_badminton"]``), into the TorchScript file (extra file
``metadata.json``) and next to them (``policy.json``), by :func:`policy_metadata` from a built env::

    observation   the actor's input: terms in order, each with its function (``module:name``), parameters, width,
                  scale, clip and slice of the input vector (the training noise is listed, but is not applied)
    action        joint names in action order, scale, offset (the default pose), clip; target = offset + scale a
    control       control dt (policy rate), decimation and physics dt
    pd            the joint drive: stiffness, damping, effort and velocity limits per joint (action order)
    robot         the description (name and sha256 of its MJCF), base body, sweet-spot and camera sites, frames
    commands      the command terms the observation reads (name -> kind) and their settings
    perception    camera (FOV, frame rate, latency trained on, site and optical frame), the filter, the pipeline
                  rules (trusted after ``min_updates``, held ``hold_s``), the swing-height range
    provenance    task, checkpoint, git commit, export time, the versions of the stack
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
from datetime import datetime, timezone
from pathlib import Path

import torch

from legged_badminton import REPO_ROOT
from legged_badminton.errors import InputError

FORMAT_VERSION = 1
ONNX_KEY = "legged_badminton"  # metadata_props key of the JSON document
ACTION_CLIP = 100.0  # LeggedEnv clamps the actions to +-100 before the PD targets (envs/base/legged_env.py)
OPTICAL_FRAME = "OpenCV optical: x right, y down, z forward"


def _jsonable(x):
    """Config values as JSON (dataclasses to dicts, tuples to lists, callables to 'module:name')."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if callable(x):
        return function_name(x)
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return repr(x)


def function_name(func) -> str:
    """``module:qualname`` of a term function (what :func:`resolve_function` imports back)."""
    return f"{func.__module__}:{func.__qualname__}"


def _floats(x) -> list[float]:
    return [float(v) for v in (x.tolist() if hasattr(x, "tolist") else x)]


def _git_state() -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", "-C", str(REPO_ROOT), *args], capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD")
    return {"commit": commit or None, "dirty": bool(git("status", "--porcelain")) if commit else None}


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("legged_badminton", "torch", "newton", "warp-lang", "rsl-rl-lib", "onnx"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def observation_terms(env, group: str = "policy") -> list[dict]:
    """The observation group's terms in input order, with their widths measured on ``env``."""
    terms, start = [], 0
    for name, term in env.cfg.observations[group].terms.items():
        width = int(term.func(env, **term.params).reshape(env.num_envs, -1).shape[1])
        terms.append({
            "name": name, "func": function_name(term.func), "params": _jsonable(term.params), "dim": width,
            "slice": [start, start + width], "scale": float(term.scale),
            "clip": None if term.clip is None else float(term.clip),
            "training_noise": None if term.noise is None else float(term.noise.scale),
        })
        start += width
    return terms


def policy_metadata(env, task: str | None = None, checkpoint: str | None = None) -> dict:
    """The metadata document of a policy trained on ``env``'s task (a built LeggedEnv)."""
    from legged_badminton.assets import robot_path

    cfg = env.cfg
    terms = observation_terms(env)
    obs_dim = terms[-1]["slice"][1] if terms else 0
    act = env.actuators_resolved
    asset = robot_path(cfg.robot.asset)
    meta = {
        "format_version": FORMAT_VERSION,
        "io": {
            "input": {"name": "obs", "shape": [1, obs_dim], "dtype": "float32"},
            "output": {"name": "actions", "shape": [1, env.num_actions], "dtype": "float32"},
            "note": "observation normalization is inside the graph; the output is the deterministic (mean) action",
        },
        "observation": {"group": "policy", "dim": obs_dim, "terms": terms},
        "action": {
            "joint_names": list(env.joint_names),
            "scale": _floats(env.action_scale_np),
            "offset": _floats(env.default_joint_pos_np),
            "clip": ACTION_CLIP,
            "target": "joint_pos_target = offset + scale * clip(action, -clip, clip) (rad)",
        },
        "control": {"dt": float(env.dt), "decimation": int(cfg.sim.decimation), "physics_dt": float(cfg.sim.dt)},
        "pd": {
            "law": "tau = stiffness (q_target - q) - damping qd, clipped to the DC-motor torque-speed envelope",
            "stiffness": _floats(act.kp), "damping": _floats(act.kd),
            "effort_limit": _floats(act.tau_lim), "velocity_limit": _floats(act.omega_lim),
        },
        "robot": {
            "asset": cfg.robot.asset, "asset_file": asset.name,
            "asset_sha256": hashlib.sha256(asset.read_bytes()).hexdigest(),
            "base_body": cfg.robot.base_body, "ee_site": cfg.robot.ee_site, "camera_site": cfg.robot.camera_site,
            "floating_base": bool(env.has_floating_base), "init_height": float(cfg.robot.init_height),
            "default_joint_pos": dict(zip(env.joint_names, _floats(env.default_joint_pos_np))),
            "frames": {
                "court": "origin at the centre of the robot's half court on the floor, x toward the net, z up "
                         "(positions, the swing command and the perception's map frame)",
                "base": "the base body: x forward, y left, z up (velocities, gravity, command rows)",
                "quaternion": "xyzw",
            },
        },
        "commands": {name: type(term).__name__ for name, term in env.command_manager.terms.items()},
        "command_settings": {name: _jsonable(term.cfg) for name, term in env.command_manager.terms.items()},
        "provenance": {
            "task": task, "checkpoint": None if checkpoint is None else str(checkpoint),
            "git": _git_state(), "exported": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "versions": _versions(),
        },
    }
    perception = _perception(env)
    if perception is not None:
        meta["perception"] = perception
    return meta


def _perception(env) -> dict | None:
    """The perception interface of a task with a shuttle command (None without one)."""
    from legged_badminton.envs.badminton.shuttle_command import ShuttleCommand
    from legged_badminton.envs.badminton.swing_command import SwingCommand
    from legged_badminton.utils.math import quat_conjugate, quat_mul

    terms = list(env.command_manager.terms.values())
    shuttle = next((t for t in terms if isinstance(t, ShuttleCommand)), None)
    swing = next((t for t in terms if isinstance(t, SwingCommand)), None)
    if shuttle is None:
        return None
    c = shuttle.cfg
    _, site_quat, _ = env.site_state("camera")
    _, optical_quat, _ = shuttle.camera_pose()
    optical_in_site = quat_mul(quat_conjugate(site_quat[:1]), optical_quat[:1])[0]
    out = {
        "camera": {
            "site": env.cfg.robot.camera_site, "optical_frame": OPTICAL_FRAME,
            "optical_in_site_quat": _floats(optical_in_site), "hfov_deg": float(c.camera_hfov_deg),
            "vfov_deg": float(c.camera_vfov_deg), "fps": float(c.stream.fps),
            "latency_s_trained": _floats(c.stream.latency),
        },
        "ekf": _jsonable(c.ekf),
        "pipeline": {"min_updates": int(c.min_updates), "hold_s": float(c.hold_s)},
        "measurement": "shuttle_camera rows: the measurement delivered this control step in the camera's optical "
                       "frame at its shutter (0 where none) and the detection flag",
    }
    if swing is not None:
        h = swing.cfg.rules.height_above_base
        out["swing_height_range"] = [float(swing.base_height + h[0]), float(swing.base_height + h[1])]
    return out


# ------------------------------------------------------------------------------------------------ reading
def read_onnx_metadata(path: str | Path) -> dict:
    """The metadata document of an exported ``policy.onnx``; InputError if it has none or of another format."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise InputError(f"policy: {path} does not exist")
    model = onnx.load(str(path), load_external_data=False)
    props = {p.key: p.value for p in model.metadata_props}
    if ONNX_KEY not in props:
        raise InputError(f"policy: {path} has no '{ONNX_KEY}' metadata (export it with legged_badminton.deploy)")
    return check_metadata(json.loads(props[ONNX_KEY]), str(path))


def check_metadata(meta: dict, where: str = "metadata") -> dict:
    if meta.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{where}: metadata format {meta.get('format_version')!r}, this code reads {FORMAT_VERSION}")
    for key in ("io", "observation", "action", "control", "pd", "robot"):
        if key not in meta:
            raise InputError(f"{where}: metadata lacks '{key}'")
    return meta


def resolve_function(name: str):
    """The term function named ``module:qualname``; InputError naming it otherwise."""
    import importlib

    module, _, attr = name.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as e:
        raise InputError(f"observation term function {name!r} cannot be imported ({e})") from None
    return obj


def as_tensor_params(params: dict) -> dict:
    """JSON parameters back to what the term functions take (lists were tuples)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}


def to_json(meta: dict) -> str:
    return json.dumps(meta, indent=1, sort_keys=False, default=lambda o: o.tolist() if torch.is_tensor(o) else repr(o))
