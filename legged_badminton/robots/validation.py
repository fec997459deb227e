"""Checks of a robot description against its RobotCfg, run when the robot is loaded.

The env sees ground contacts of the termination and penalized bodies only through probe points on their collision
primitives (legged_env.LeggedEnv._make_contact_probes: box corners, capsule/cylinder end centres, sphere centres). A
body named there that has no such primitive (only a mesh, an ellipsoid, visual geoms or sites) gets no probe: its
ground contacts would silently never terminate or be penalized. :func:`check_contact_bodies_have_primitives` turns that
into a ConfigError when the robot loads.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import newton
from legged_badminton.errors import ConfigError

# the shape types the contact probes are built on (legged_env.LeggedEnv._make_contact_probes)
PROBE_PRIMITIVES = (newton.GeoType.BOX, newton.GeoType.SPHERE, newton.GeoType.CAPSULE, newton.GeoType.CYLINDER)


@dataclass
class BodyShapeTables:
    """The parts of a robot's body and shape tables the check reads (one robot, builder order)."""

    body_names: Sequence[str]  # short names (last label component)
    shape_body: Sequence[int]  # body index of each shape (-1: world)
    shape_type: Sequence[int]  # newton.GeoType of each shape
    shape_flags: Sequence[int]  # newton.ShapeFlags of each shape

    @classmethod
    def from_builder(cls, builder: newton.ModelBuilder) -> BodyShapeTables:
        return cls(body_names=[lbl.rsplit("/", 1)[-1] for lbl in builder.body_label],
                   shape_body=list(builder.shape_body), shape_type=[int(t) for t in builder.shape_type],
                   shape_flags=[int(f) for f in builder.shape_flags])


def _has_probe_primitive(tables: BodyShapeTables, body: int) -> bool:
    collide = int(newton.ShapeFlags.COLLIDE_SHAPES)
    prims = {int(t) for t in PROBE_PRIMITIVES}
    return any(b == body and int(t) in prims and int(f) & collide
               for b, t, f in zip(tables.shape_body, tables.shape_type, tables.shape_flags))


def check_contact_bodies_have_primitives(robot: newton.ModelBuilder | BodyShapeTables, robot_cfg) -> None:
    """Raise ConfigError naming the first termination or penalized body (``robot_cfg.termination_contact_bodies``,
    then ``penalized_contact_bodies``; bodies in description order within a pattern) that has no primitive collision
    shape (box, sphere, capsule or cylinder with shape collisions enabled), or the first pattern that names no body.

    ``robot``: the loaded ModelBuilder of the robot alone (as the env loads it: after ``add_mjcf`` with the same
    ``collapse_fixed_joints``, since collapsing moves a fixed child's shapes onto its parent), or its tables."""
    tables = robot if isinstance(robot, BodyShapeTables) else BodyShapeTables.from_builder(robot)
    for field in ("termination_contact_bodies", "penalized_contact_bodies"):
        for pattern in getattr(robot_cfg, field):
            hits = [i for i, name in enumerate(tables.body_names) if re.fullmatch(pattern, name)]
            if not hits:
                raise ConfigError(f"robot.{field}: pattern {pattern!r} names no body; bodies: {list(tables.body_names)}")
            for b in hits:
                if not _has_probe_primitive(tables, b):
                    raise ConfigError(
                        f"robot.{field}: body {tables.body_names[b]!r} (pattern {pattern!r}) has no primitive collision "
                        f"shape (box, sphere, capsule or cylinder with collisions enabled), so its ground contacts "
                        f"cannot be probed; give it one in {robot_cfg.asset!r} or drop it from the list")
