"""check_contact_bodies_have_primitives: every termination/penalized body needs a probe-able collision primitive."""

import pytest

import newton
from legged_badminton.assets import robot_path
from legged_badminton.envs.base.config import RobotCfg
from legged_badminton.errors import ConfigError
from legged_badminton.robots import anymal_d_dynaarm, g1
from legged_badminton.robots.validation import BodyShapeTables, check_contact_bodies_have_primitives

# base: a box; arm: only a visual geom and a site; blob: an ellipsoid (collides, but the probes have no points for
# it); mount: nothing itself, but a welded child with a sphere, which collapsing fixed joints moves onto it
MJCF = """<mujoco model="probe_test">
  <worldbody>
    <body name="base" pos="0 0 0.5">
      <freejoint/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom name="base_box" type="box" size="0.1 0.1 0.1"/>
      <body name="arm" pos="0.2 0 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
        <joint name="j_arm" type="hinge" axis="0 1 0"/>
        <geom name="arm_visual" type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" contype="0" conaffinity="0" group="2"/>
        <site name="arm_tip" pos="0.2 0 0"/>
      </body>
      <body name="blob" pos="-0.2 0 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
        <joint name="j_blob" type="hinge" axis="0 1 0"/>
        <geom name="blob_ellipsoid" type="ellipsoid" size="0.05 0.03 0.02"/>
      </body>
      <body name="mount" pos="0 0.2 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/>
        <joint name="j_mount" type="hinge" axis="1 0 0"/>
        <body name="pad" pos="0 0.05 0">
          <inertial pos="0 0 0" mass="0.05" diaginertia="0.0001 0.0001 0.0001"/>
          <geom name="pad_sphere" type="sphere" size="0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _builder(path, collapse=True):
    b = newton.ModelBuilder()
    b.add_mjcf(str(path), enable_self_collisions=False, collapse_fixed_joints=collapse)
    return b


@pytest.fixture
def probe_mjcf(tmp_path):
    p = tmp_path / "probe_test.xml"
    p.write_text(MJCF)
    return p


def _cfg(term, pen):
    return RobotCfg(asset="probe_test", termination_contact_bodies=term, penalized_contact_bodies=pen)


def test_project_robots_pass():
    for mod in (g1, anymal_d_dynaarm):
        cfg = mod.robot_cfg()
        check_contact_bodies_have_primitives(_builder(robot_path(cfg.asset)), cfg)


def test_body_without_primitive_is_named(probe_mjcf):
    b = _builder(probe_mjcf)
    check_contact_bodies_have_primitives(b, _cfg(["base"], ["mount"]))  # the pad's sphere now belongs to mount
    with pytest.raises(ConfigError, match=r"penalized_contact_bodies: body 'arm' \(pattern 'a.m'\)"):
        check_contact_bodies_have_primitives(b, _cfg(["base"], ["mount", "a.m"]))
    with pytest.raises(ConfigError, match="body 'blob'"):  # an ellipsoid is no probe primitive
        check_contact_bodies_have_primitives(b, _cfg(["base"], ["blob"]))
    # the first offender in order: termination list first
    with pytest.raises(ConfigError, match="termination_contact_bodies: body 'blob'"):
        check_contact_bodies_have_primitives(b, _cfg(["base", "blob"], ["arm"]))


def test_collapsing_decides_where_shapes_are(probe_mjcf):
    # without collapsing, the welded pad keeps its sphere and mount has none
    with pytest.raises(ConfigError, match="body 'mount'"):
        check_contact_bodies_have_primitives(_builder(probe_mjcf, collapse=False), _cfg(["base"], ["mount"]))


def test_pattern_naming_no_body(probe_mjcf):
    with pytest.raises(ConfigError, match="termination_contact_bodies: pattern 'trunk' names no body"):
        check_contact_bodies_have_primitives(_builder(probe_mjcf), _cfg(["trunk"], []))


def test_tables_without_a_builder():
    sphere, mesh = int(newton.GeoType.SPHERE), int(newton.GeoType.MESH)
    collide, site = int(newton.ShapeFlags.COLLIDE_SHAPES), int(newton.ShapeFlags.SITE)
    tables = BodyShapeTables(body_names=["base", "hand", "foot"], shape_body=[0, 1, 2, 2],
                             shape_type=[sphere, mesh, sphere, sphere], shape_flags=[collide, collide, site, collide])
    check_contact_bodies_have_primitives(tables, _cfg(["base"], ["foot"]))
    with pytest.raises(ConfigError, match="body 'hand'"):  # a mesh only
        check_contact_bodies_have_primitives(tables, _cfg(["base"], ["hand"]))
    tables.shape_flags[3] = 0  # the foot's sphere no longer collides; its site never did
    with pytest.raises(ConfigError, match="body 'foot'"):
        check_contact_bodies_have_primitives(tables, _cfg(["base"], ["foot"]))
