"""Author the robot descriptions (MJCF) from the figures in shared/reference/robot_figures.md.

One source of truth for geometry and inertia: this script. It writes

    anymal_d/anymal_d.xml                 ANYmal-D, 12 leg DoF, floating base
    dynaarm/dynaarm.xml                   DynaArm (6 DoF) + racket, fixed base (system identification)
    racket/racket.xml                     the racket alone (fixed), for inspection
    anymal_d_dynaarm/anymal_d_dynaarm.xml the arm on the base's top payload interface, racket, camera

Run ``python resources/robots/generate.py`` after changing a figure; the files are committed.
Primitive collision shapes only; joint friction/damping/armature are NOT authored here: they belong to the
actuator configuration (legged_badminton/actuators), which writes them into Newton's joint fields, so that the
"ideal" rigid-body model and the "project" model differ only by configuration.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


# --------------------------------------------------------------------------------------------- helpers
def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def quat_from_rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF rpy (fixed-axis X, then Y, then Z) -> quaternion (w, x, y, z), MJCF order."""
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> quaternion (w, x, y, z)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def inertial(mass: float, pos, full=None, diag=None) -> str:
    """<inertial>; ``full`` = (xx, yy, zz, xy, xz, yz) about the COM in the body frame. Checked for validity."""
    if full is not None:
        xx, yy, zz, xy, xz, yz = full
        I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    else:
        I = np.diag(diag)
    ev = np.linalg.eigvalsh(I)
    assert mass > 0 and ev.min() > 0, f"invalid inertia {I}"
    assert ev.max() < ev.sum() - ev.max() - 1e-9, f"inertia violates the triangle inequality: {ev}"
    if full is not None:
        return f'<inertial pos="{_fmt(pos)}" mass="{mass:.6g}" fullinertia="{_fmt(full)}"/>'
    return f'<inertial pos="{_fmt(pos)}" mass="{mass:.6g}" diaginertia="{_fmt(diag)}"/>'


def cyl_inertia(m: float, r: float, length: float, axis: int) -> np.ndarray:
    """Diagonal inertia of a solid cylinder about its COM, symmetric axis = ``axis``."""
    a = 0.5 * m * r * r
    b = m * (3 * r * r + length * length) / 12
    d = np.array([b, b, b])
    d[axis] = a
    return d


# --------------------------------------------------------------------------------------------- ANYmal-D
LEGS = {"LF": (1, 1), "RF": (1, -1), "LH": (-1, 1), "RH": (-1, -1)}
FOOT_RADIUS = 0.031455
# HAA ranges: 35 deg abduction / 45 deg adduction on each side (figures A4); HFE/KFE as authored (+-3 pi).
HAA_RANGE = {1: (-0.7854, 0.6109), -1: (-0.6109, 0.7854)}
HFE_KFE_RANGE = (-9.4248, 9.4248)


def leg_xml(name: str, sx: int, sy: int) -> str:
    haa = np.array([0.304 * sx, 0.109 * sy, 0.0])
    hfe = np.array([0.069 * sx, 0.006 * sy, 0.0])  # relative to HAA
    kfe = np.array([0.0, 0.1805 * sy, -0.285])  # relative to HFE
    foot_c = np.array([0.100 * sx, 0.01411 * sy, -0.36208])  # sphere centre rel. KFE
    foot_f = np.array([0.100 * sx, 0.02225 * sy, -0.39246])  # FOOT frame rel. KFE
    lo, hi = HAA_RANGE[sy]
    thigh_I = (0.1080, 0.1049, 0.0139, 0.0, 0.0, 0.0201 * -sy)  # yz product mirrors with y
    shank_I = (0.0167, 0.0189, 0.0025, 0.0, 0.0036 * -sx, 0.0)  # xz product mirrors with x
    return f"""
      <body name="{name}_HIP" pos="{_fmt(haa)}">
        {inertial(0.366, (0.0350 * sx, -0.0012 * sy, 0.0), diag=(0.00025, 0.0006, 0.00045))}
        <joint name="{name}_HAA" type="hinge" axis="1 0 0" range="{lo} {hi}"/>
        <body name="{name}_THIGH" pos="{_fmt(hfe)}">
          {inertial(5.132, (-0.0001 * sx, 0.0905 * sy, -0.1402), full=thigh_I)}
          <joint name="{name}_HFE" type="hinge" axis="0 1 0" range="{HFE_KFE_RANGE[0]} {HFE_KFE_RANGE[1]}"/>
          <geom name="{name}_thigh" class="collision" type="box" size="0.0465 0.0315 0.1425" pos="0 {0.09 * sy:.4g} -0.1425"/>
          <body name="{name}_SHANK" pos="{_fmt(kfe)}">
            {inertial(0.796, (0.0509 * sx, 0.0081 * sy, -0.0900), full=shank_I)}
            <joint name="{name}_KFE" type="hinge" axis="0 1 0" range="{HFE_KFE_RANGE[0]} {HFE_KFE_RANGE[1]}"/>
            <geom name="{name}_shank" class="collision" type="capsule" size="0.0175" fromto="0 {0.01411 * sy:.4g} -0.03 {_fmt(foot_c * np.array([0.75, 1, 0.75]))}"/>
            <geom name="{name}_FOOT" class="foot" type="sphere" size="{FOOT_RADIUS}" pos="{_fmt(foot_c)}"/>
            <site name="{name}_FOOT" pos="{_fmt(foot_f)}" size="0.01"/>
          </body>
        </body>
      </body>"""


BASE_BODY_INNER = f"""
      {inertial(26.363, (-0.0164, 0.0007, -0.0120), full=(0.2518, 1.4679, 1.5340, 0.0051, 0.0239, 0.0006))}
      <geom name="base_box" class="collision" type="box" size="0.447 0.08075 0.128" pos="0 0 0.016"/>
      <geom name="base_lidar" class="collision" type="cylinder" size="0.07 0.06775" pos="-0.31 0 0.1585"/>
      <site name="imu" pos="-0.25565 0.00255 0.07672"/>
      <site name="body_top" pos="0 0 0.144"/>"""

# Front stereo camera (ZED X) on the front face, pitched up so the incoming shuttle stays in view while the robot
# stands: x forward, y left, z up (body convention; the perception module converts to the optical frame).
CAMERA_POS = (0.4387, 0.0, 0.06)
CAMERA_PITCH_UP = math.radians(25.0)

# --------------------------------------------------------------------------------------------- DynaArm
# baracuda12 figures (B3, B4): (joint, body, origin xyz, origin rpy, mass, com, diag inertia, range)
ARM_CHAIN = [
    ("SH_ROT", "shoulder", (0, 0, 0.1105), (0, 0, 0), 2.8255, (0.000012, 0.00048, 0.039513),
     (0.013069, 0.004793, 0.012242), (-4.312, 4.312)),
    ("SH_FLE", "upperarm", (0, 0, 0.047), (math.pi / 2, -math.pi / 2, 0), 2.1204, (0.20391, 0, -0.00015),
     (0.001555, 0.050679, 0.050713), (-1.721, 1.721)),
    ("EL_FLE", "elbow", (0.4127, 0, 0), (0, 0, 0), 0.8232, (0.00384, -0.07803, -0.00027),
     (0.001074, 0.000871, 0.001139), (0.0, 3.092)),
    ("FA_ROT", "forearm", (0.0262, -0.0855, 0), (math.pi / 2, math.pi / 2, math.pi / 2), 1.3372,
     (-0.00157, 0.00005, 0.29216), (0.033872, 0.033868, 0.001041), (-4.712, 4.712)),
    ("WRIST_1", "wrist_1", (0.0295, 0, 0.4207), (0, -math.pi / 2, 0), 1.1501, (0.07973, -0.00005, 0.02335),
     (0.000660, 0.000883, 0.000781), (-1.821, 1.821)),
    ("WRIST_2", "wrist_2", (0.117, 0, 0.0295), (-math.pi / 2, math.pi / 2, -math.pi / 2), 0.0478,
     (0.00046, 0.00001, 0.00345), (1.37e-5, 1.42e-5, 2.70e-5), (-4.712, 4.712)),
]
ARM_COLLISION = {  # simple primitives (B4), link frames
    "shoulder": '<geom class="collision" type="cylinder" size="0.06 0.125" pos="0 0 0.05" quat="0.707107 0.707107 0 0"/>',
    "upperarm": '<geom class="collision" type="capsule" size="0.05" fromto="0.05 0 0 0.35 0 0"/>',
    "elbow": '<geom class="collision" type="cylinder" size="0.065 0.1" pos="-0.01 -0.05 0" quat="0.707107 0.707107 0 0"/>',
    "forearm": '<geom class="collision" type="capsule" size="0.04" fromto="0 0 0.05 0 0 0.38"/>',
    "wrist_1": '<geom class="collision" type="cylinder" size="0.05 0.0625" pos="0 0 0.025"/>',
    "wrist_2": '<geom class="collision" type="cylinder" size="0.052 0.045" pos="0.005 0 -0.035"/>',
}
ARM_BASE = (1.9422, (0.00243, 0.00251, 0.05299), (0.004348, 0.004465, 0.004462))

# --------------------------------------------------------------------------------------------- racket
# 3-part model (figures C): handle 0-0.20 m 48 g, shaft 0.20-0.42 m 7 g, head ring centred 0.55 m, 35 g.
RACKET_LENGTH = 0.675
SWEET_SPOT_X = 0.53  # centre of the string bed, slightly toward the throat
RACKET_TILT = math.radians(45.0)  # racket shaft tilted 45 deg from the flange axis (paper)


def racket_xml() -> str:
    """Racket body content; frame: x along the shaft from the butt, z = face normal."""
    parts = [  # (mass, com x, inertia about own com)
        (0.048, 0.10, cyl_inertia(0.048, 0.0125, 0.20, 0)),
        (0.007, 0.31, cyl_inertia(0.007, 0.004, 0.22, 0)),
        (0.035, 0.55, np.array([0.035 * 0.10**2 / 2, 0.035 * 0.125**2 / 2, 0.035 * (0.125**2 + 0.10**2) / 2])),
    ]
    m = sum(p[0] for p in parts)
    cx = sum(p[0] * p[1] for p in parts) / m
    inertia = sum(p[2] + p[0] * np.array([0.0, (p[1] - cx) ** 2, (p[1] - cx) ** 2]) for p in parts)
    return f"""
          {inertial(m, (cx, 0, 0), diag=inertia)}
          <geom name="racket_handle" class="visual" type="capsule" size="0.0125" fromto="0 0 0 0.2 0 0"/>
          <geom name="racket_shaft" class="visual" type="capsule" size="0.004" fromto="0.2 0 0 0.42 0 0"/>
          <geom name="racket_head" class="racket" type="box" size="0.125 0.10 0.005" pos="0.55 0 0"/>
          <site name="sweet_spot" pos="{SWEET_SPOT_X} 0 0" size="0.01"/>
          <site name="racket_tip" pos="{RACKET_LENGTH} 0 0" size="0.005"/>"""


def racket_mount_quat() -> np.ndarray:
    """Racket frame in the flange frame: shaft = cos45 z_f + sin45 y_f, face normal = x_f."""
    c, s = math.cos(RACKET_TILT), math.sin(RACKET_TILT)
    xr = np.array([0.0, s, c])
    zr = np.array([1.0, 0.0, 0.0])
    yr = np.cross(zr, xr)
    return quat_from_matrix(np.stack([xr, yr, zr], axis=1))


def arm_xml(indent: str = "") -> str:
    """Nested arm bodies from the arm base down to the racket (string), arm base as first body."""
    m, com, diag = ARM_BASE
    opening = [
        '<body name="arm_base">',
        inertial(m, com, diag=diag),
        '<geom class="collision" type="cylinder" size="0.05 0.05" pos="0 0 0.05"/>',
    ]
    closing = ["</body>"]
    for joint, body, xyz, rpy, mass, c, d, rng in ARM_CHAIN:
        opening += [
            f'<body name="{body}" pos="{_fmt(xyz)}" quat="{_fmt(quat_from_rpy(*rpy))}">',
            inertial(mass, c, diag=d),
            f'<joint name="{joint}" type="hinge" axis="0 0 1" range="{rng[0]} {rng[1]}"/>',
            ARM_COLLISION[body],
        ]
        closing.append("</body>")
    # flange (fixed, 9 mm beyond wrist_2, yawed 90 deg) and the racket clamped on it
    flange_q = quat_from_rpy(0, 0, math.pi / 2)
    opening += [
        f'<site name="flange" pos="0 0 0.009" quat="{_fmt(flange_q)}" size="0.01"/>',
        f'<body name="flange_mount" pos="0 0 0.009" quat="{_fmt(flange_q)}">',
        inertial(1e-3, (0, 0, 0), diag=(1e-7, 1e-7, 1e-7)),
        f'<body name="racket" pos="0 0 0.01" quat="{_fmt(racket_mount_quat())}">',
        racket_xml(),
        "</body>",
        "</body>",
    ]
    return "\n".join(indent + line for line in opening + closing[::-1])


# --------------------------------------------------------------------------------------------- documents
DEFAULTS = """
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.0025" gravity="0 0 -9.81"/>
  <default>
    <joint limited="true" damping="0" armature="0" frictionloss="0"/>
    <default class="collision"><geom contype="1" conaffinity="1" group="3" rgba="0.4 0.4 0.45 1"/></default>
    <default class="foot"><geom contype="1" conaffinity="1" friction="0.8 0.02 0.01" rgba="0.1 0.1 0.1 1"/></default>
    <default class="visual"><geom contype="0" conaffinity="0" group="2" rgba="0.9 0.9 0.9 1"/></default>
    <default class="racket"><geom contype="0" conaffinity="0" group="2" rgba="0.2 0.6 0.9 0.6"/></default>
  </default>"""

ARM_MOUNT_POS = (0.14253, 0.0, 0.144)  # top payload interface x, on the top face of the trunk collision box
# Yawed 180 deg: the elbow only flexes one way (EL_FLE in [0, 3.09]), so this mount gives the natural
# "upper arm back, forearm forward" posture toward the robot's front (as isaaclab_hiveboard mounts it).
ARM_MOUNT_YAW = math.pi


def mjcf_doc(model: str, worldbody: str) -> str:
    """A complete MJCF document: generated-by header, shared defaults, the given worldbody content."""
    return f"""<!-- Generated by resources/robots/generate.py from shared/reference/robot_figures.md. Do not edit. -->
<mujoco model="{model}">{DEFAULTS}
  <worldbody>
{worldbody}
  </worldbody>
</mujoco>
"""


def anymal_doc(with_arm: bool) -> str:
    legs = "".join(leg_xml(n, sx, sy) for n, (sx, sy) in LEGS.items())
    cam_q = quat_from_rpy(0, -CAMERA_PITCH_UP, 0)
    arm = ""
    if with_arm:
        arm = f"""
      <body name="arm_mount" pos="{_fmt(ARM_MOUNT_POS)}" quat="{_fmt(quat_from_rpy(0, 0, ARM_MOUNT_YAW))}">
        {inertial(1e-3, (0, 0, 0), diag=(1e-7, 1e-7, 1e-7))}
{arm_xml(indent="        ")}
      </body>"""
    body = f"""    <body name="base" pos="0 0 0.62">
      <freejoint name="floating_base"/>{BASE_BODY_INNER}
      <site name="camera" pos="{_fmt(CAMERA_POS)}" quat="{_fmt(cam_q)}" size="0.01"/>{legs}{arm}
    </body>"""
    return mjcf_doc("anymal_d_dynaarm" if with_arm else "anymal_d", body)


def dynaarm_doc() -> str:
    return mjcf_doc("dynaarm", arm_xml(indent="    "))


def racket_doc() -> str:
    return mjcf_doc("racket", f"""    <body name="racket">{racket_xml()}
    </body>""")


def main() -> None:
    docs = {
        "anymal_d/anymal_d.xml": anymal_doc(with_arm=False),
        "anymal_d_dynaarm/anymal_d_dynaarm.xml": anymal_doc(with_arm=True),
        "dynaarm/dynaarm.xml": dynaarm_doc(),
        "racket/racket.xml": racket_doc(),
    }
    for rel, text in docs.items():
        path = HERE / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(f"wrote {path.relative_to(HERE)}")


if __name__ == "__main__":
    main()
