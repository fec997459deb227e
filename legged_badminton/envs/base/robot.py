"""The robot of one world, read from its MJCF: actuated joints, bodies, sites, contact probes, terrain collision.

:func:`load_robot` returns a :class:`RobotSpec`: the Newton builder of one world (``scene.py`` replicates it into the
worlds) and the names, indices and per-joint values the env keeps. It runs once, on the host, at construction.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

import newton
from legged_badminton.actuators import resolve_actuators
from legged_badminton.assets import robot_path
from legged_badminton.envs.base.config import RobotCfg
from legged_badminton.errors import ConfigError
from legged_badminton.utils.joints import resolve_joint_values

TERRAIN_GROUP = 2  # Newton collision group shared by the terrain and the robot shapes allowed to touch it
PROBE_SHAPES = (newton.GeoType.BOX, newton.GeoType.CAPSULE, newton.GeoType.CYLINDER, newton.GeoType.SPHERE)


@dataclass
class RobotSpec:
    """One world's robot: its builder and what the env reads from it (host values; the env makes the tensors)."""

    builder: newton.ModelBuilder
    has_floating_base: bool
    joint_names: list[str]  # the actuated (revolute, prismatic) joints, in builder order
    q_index: list[int]  # their coordinate / dof index within a world
    qd_index: list[int]
    coords_per_world: int
    dofs_per_world: int
    bodies_per_world: int
    shape_count: int
    body_names: list[str]
    body_parent: list[int]  # parent body of every body (-1: world), for drawing the kinematic tree
    base_body: int
    default_joint_pos: np.ndarray  # (a,) rad, also written into the builder's joint_q
    actuator_groups: dict  # cfg.actuators, with the identified override applied
    actuators_resolved: object  # resolve_actuators(actuator_groups, joint_names)
    action_scale: np.ndarray  # (a,)
    reset_noise: np.ndarray  # (a,) half-range of the reset's joint noise
    soft_limits: np.ndarray  # (a, 2) soft joint position limits
    sites: dict[str, tuple[int, np.ndarray]]  # "ee"/"camera" -> (body, local transform (7,))
    site_names: list[str]
    contact_probes: dict[str, tuple[list[int], np.ndarray]]  # "termination"/"penalized" -> (bodies, points)
    terrain_group: int | None  # the terrain's collision group; None: every robot shape touches it
    terrain_collision_shapes: list[str] | None  # names of the shapes put in the terrain's group


def load_robot(cfg: RobotCfg) -> RobotSpec:
    """Parse ``cfg.asset`` and resolve every per-joint and per-body setting of ``cfg`` (ConfigError on a bad name)."""
    robot = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(robot)
    robot.add_mjcf(str(robot_path(cfg.asset)), enable_self_collisions=False, collapse_fixed_joints=True)
    short = [lbl.rsplit("/", 1)[-1] for lbl in robot.joint_label]
    types = list(robot.joint_type)
    actuated = [i for i, t in enumerate(types) if t in (newton.JointType.REVOLUTE, newton.JointType.PRISMATIC)]
    joint_names = [short[i] for i in actuated]
    q_index = [robot.joint_q_start[i] for i in actuated]
    qd_index = [robot.joint_qd_start[i] for i in actuated]
    body_names = [lbl.rsplit("/", 1)[-1] for lbl in robot.body_label]
    body_parent = [-1] * robot.body_count
    for j in range(robot.joint_count):
        if robot.joint_child[j] >= 0:
            body_parent[robot.joint_child[j]] = robot.joint_parent[j]
    base_body = body_index(body_names, cfg.base_body, "robot.base_body")
    # default joint configuration (every joint must exist; unmatched joints default to 0)
    default_joint_pos = np.array(
        resolve_joint_values(cfg.default_joint_pos, joint_names, "robot.default_joint_pos", default=0.0))
    groups = cfg.actuators
    if cfg.actuator_override is not None:  # identified parameters (sysid diagnose --export-config)
        from legged_badminton.actuators.overrides import apply_actuator_override, load_actuator_override

        groups = apply_actuator_override(groups, load_actuator_override(cfg.actuator_override))
    actuators_resolved = resolve_actuators(groups, joint_names)
    action_scale = np.array(resolve_joint_values(cfg.action_scale, joint_names, "robot.action_scale"))
    reset_noise = np.array(resolve_joint_values(cfg.reset_joint_pos_noise, joint_names, "robot.reset_joint_pos_noise"))
    lower = np.array([robot.joint_limit_lower[d] for d in qd_index])
    upper = np.array([robot.joint_limit_upper[d] for d in qd_index])
    mid, half = (lower + upper) / 2, (upper - lower) / 2 * cfg.soft_joint_pos_limit
    for i, q in zip(q_index, default_joint_pos):
        robot.joint_q[i] = float(q)
    sites, site_names = _sites(robot, cfg)
    term_bodies = bodies_matching(body_names, cfg.termination_contact_bodies, "robot.termination_contact_bodies")
    pen_bodies = bodies_matching(body_names, cfg.penalized_contact_bodies, "robot.penalized_contact_bodies")
    probes = make_contact_probes(robot, body_names, {"termination": term_bodies, "penalized": pen_bodies})
    terrain_group, terrain_shapes = assign_terrain_collision(robot, cfg, body_names)
    return RobotSpec(
        builder=robot, has_floating_base=any(t == newton.JointType.FREE for t in types), joint_names=joint_names,
        q_index=q_index, qd_index=qd_index, coords_per_world=robot.joint_coord_count,
        dofs_per_world=robot.joint_dof_count, bodies_per_world=robot.body_count, shape_count=robot.shape_count,
        body_names=body_names, body_parent=body_parent, base_body=base_body, default_joint_pos=default_joint_pos,
        actuator_groups=groups, actuators_resolved=actuators_resolved, action_scale=action_scale,
        reset_noise=reset_noise, soft_limits=np.stack([mid - half, mid + half], axis=1), sites=sites,
        site_names=site_names, contact_probes=probes, terrain_group=terrain_group,
        terrain_collision_shapes=terrain_shapes)


def _sites(robot, cfg: RobotCfg) -> tuple[dict[str, tuple[int, np.ndarray]], list[str]]:
    """Sites (sweet spot, camera): the shape named by the config -> (body, local transform)."""
    shape_names = [lbl.rsplit("/", 1)[-1] for lbl in robot.shape_label]
    sites, names = {}, []
    for key, name in (("ee", cfg.ee_site), ("camera", cfg.camera_site)):
        if name is None:
            continue
        if name not in shape_names:
            raise ConfigError(f"robot.{key}_site: site {name!r} not in {cfg.asset}; sites/shapes: {shape_names}")
        s = shape_names.index(name)
        sites[key] = (robot.shape_body[s], np.array(robot.shape_transform[s], dtype=np.float32))
        names.append(key)
    return sites, names


def body_index(body_names: list[str], name: str, field: str) -> int:
    if name not in body_names:
        raise ConfigError(f"{field}: body {name!r} not in the robot; bodies: {body_names}")
    return body_names.index(name)


def bodies_matching(body_names: list[str], patterns, field: str) -> list[int]:
    """Sorted indices of the bodies whose name fully matches one of ``patterns`` (each must match one)."""
    out = []
    for p in patterns:
        hits = [i for i, b in enumerate(body_names) if re.fullmatch(p, b)]
        if not hits:
            raise ConfigError(f"{field}: pattern {p!r} names no body; bodies: {body_names}")
        out += hits
    return sorted(set(out))


def assign_terrain_collision(robot, cfg: RobotCfg, body_names: list[str]) -> tuple[int | None, list[str] | None]:
    """Put the collision shapes of ``cfg.terrain_collision_bodies`` / ``terrain_collision_shapes`` in the terrain's
    collision group and the other robot shapes in group 1 (positive groups collide only within themselves, so those
    never touch the terrain). Returns the terrain's group and the shapes in it, or (None, None) when every shape
    collides (the builder's defaults)."""
    body_pats, shape_pats = cfg.terrain_collision_bodies, cfg.terrain_collision_shapes
    if body_pats is None and shape_pats is None:
        return None, None
    bodies = set(bodies_matching(body_names, body_pats or [], "robot.terrain_collision_bodies"))
    names = [lbl.rsplit("/", 1)[-1] for lbl in robot.shape_label]
    colliding = [s for s in range(robot.shape_count)
                 if robot.shape_collision_group[s] != 0 and robot.shape_flags[s] & newton.ShapeFlags.COLLIDE_SHAPES]
    for p in shape_pats or []:
        if not any(re.fullmatch(p, names[s]) for s in colliding):
            raise ConfigError(f"robot.terrain_collision_shapes: pattern {p!r} names no collision shape; "
                              f"shapes: {[names[s] for s in colliding]}")
    in_group = []
    for s in colliding:
        if robot.shape_body[s] in bodies or any(re.fullmatch(p, names[s]) for p in shape_pats or []):
            robot.shape_collision_group[s] = TERRAIN_GROUP
            in_group.append(names[s])
        else:
            robot.shape_collision_group[s] = 1
    return TERRAIN_GROUP, in_group


def make_contact_probes(robot, body_names: list[str],
                        watched: dict[str, list[int]]) -> dict[str, tuple[list[int], np.ndarray]]:
    """Points on the collision primitives of the watched bodies (box corners, capsule ends and bottoms), per key of
    ``watched`` (``termination``, ``penalized``): (body of each point, (P, 3) points in the body frame).

    Contact with the floor is the event "a probe point is below the local terrain height"; for boxes and
    capsules resting on a floor this is exact at the corners/ends, and it needs no contact-force readback.
    """
    probes: dict[str, tuple[list[int], np.ndarray]] = {}
    for key, bodies in watched.items():
        idx, pts = [], []
        bare = [b for b in bodies if not any(
            robot.shape_body[s] == b and robot.shape_type[s] in PROBE_SHAPES
            and robot.shape_flags[s] & int(newton.ShapeFlags.COLLIDE_SHAPES) for s in range(robot.shape_count))]
        if bare:
            raise ConfigError(f"robot.{key}_contact_bodies: body {body_names[bare[0]]!r} has no primitive "
                              f"collision shape (box, sphere, capsule, cylinder), so its ground contact cannot be "
                              f"seen")
        for s in range(robot.shape_count):
            b = robot.shape_body[s]
            if b not in bodies or robot.shape_type[s] not in PROBE_SHAPES:
                continue
            if not (robot.shape_flags[s] & int(newton.ShapeFlags.COLLIDE_SHAPES)):
                continue
            tf = robot.shape_transform[s]
            p, rot = np.array(tf[:3]), _quat_to_mat_np(np.array(tf[3:]))
            for lp in _probe_points(robot.shape_type[s], np.array(robot.shape_scale[s])):
                idx.append(b)
                pts.append(p + rot @ lp)
        probes[key] = (idx, np.array(pts, dtype=np.float32).reshape(-1, 3))
    return probes


def _probe_points(shape_type, sc: np.ndarray) -> np.ndarray:
    """Probe points of one primitive in its own frame."""
    if shape_type == newton.GeoType.BOX:
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * sc
    if shape_type == newton.GeoType.SPHERE:
        return np.array([[0, 0, 0.0]])  # centre; its radius is left to the probe's margin
    return np.array([[0, 0, -sc[1]], [0, 0, sc[1]]])  # capsule/cylinder along z: the two end centres


def as_slice(idx: list[int]) -> slice | None:
    """``slice(a, b)`` when ``idx`` is ``a, a+1, ..., b-1``, else None."""
    if idx and list(idx) == list(range(idx[0], idx[0] + len(idx))):
        return slice(idx[0], idx[0] + len(idx))
    return None


def _quat_to_mat_np(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
