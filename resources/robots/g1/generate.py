"""Author the Unitree G1 23-DoF description (MJCF) from the figures in resources/robots/g1/FIGURES.md.

Writes ``g1/g1.xml``: floating pelvis, 12 leg DoF, waist yaw, 2 x 5 arm DoF, the project's racket in the right hand
(sites ``sweet_spot``, ``racket_tip``), a head ``camera`` site and primitive collision shapes only (four sole spheres
per foot for the terrain). Run ``python resources/robots/g1/generate.py`` after changing a figure; the output is
committed.

The left side is authored from the figures; the right side is its mirror image through the sagittal (x-z) plane
(positions and COMs y -> -y; inertia products xy, yz change sign; origin rpy (r, p, y) -> (-r, p, -y); the ranges of
roll (x) and yaw (z) joints are negated and swapped, pitch (y) ranges stay). The vendor's right-side figures equal the
mirrored left ones to the digits given, except the knee inertia (differences < 0.1 %).

As for the project's other robots, joint friction, damping and armature are not authored here: they belong to the
actuator configuration (legged_badminton/robots/g1.py), which writes them into Newton's joint fields.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _load_common():
    """The project's shared generator (resources/robots/generate.py): helpers and the racket model.

    Loaded by path: this file is also named generate.py, so a plain import would find itself."""
    spec = importlib.util.spec_from_file_location("_robots_generate", HERE.parent / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


common = _load_common()
_fmt, inertial, quat_from_rpy, quat_from_matrix = common._fmt, common.inertial, common.quat_from_rpy, common.quat_from_matrix

MIRROR = np.diag([1.0, -1.0, 1.0])


def quat_to_matrix(q) -> np.ndarray:
    """Quaternion (w, x, y, z) -> rotation matrix."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def full_inertia(principal, quat) -> np.ndarray:
    """Inertia about the COM in the link frame from principal moments and the principal axes' orientation."""
    R = quat_to_matrix(quat)
    return R @ np.diag(principal) @ R.T


def _six(I: np.ndarray) -> tuple:
    return (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])


# --------------------------------------------------------------------------------------------- figures (left side)
# FIGURES.md, tables 1 and 2: (joint, body, origin xyz, origin rpy, axis, range, mass, COM, principal inertia, quat of
# the principal axes). Each body's frame is its joint's frame; the joint sits at the body origin.
LEG = [
    ("hip_pitch", "hip_pitch_link", (0, 0.064452, -0.1027), (0, 0, 0), "y", (-2.5307, 2.8798),
     1.35, (0.002741, 0.047791, -0.02606), (0.00181517, 0.00153422, 0.00116212), (0.954862, 0.293964, 0.0302556, 0.030122)),
    ("hip_roll", "hip_roll_link", (0, 0.052, -0.030465), (0, -0.1749, 0), "x", (-0.5236, 2.9671),
     1.52, (0.029812, -0.001045, -0.087934), (0.00254986, 0.00241169, 0.00148755), (0.977808, -1.97119e-05, 0.205576, -0.0403793)),
    ("hip_yaw", "hip_yaw_link", (0.025001, 0, -0.12412), (0, 0, 0), "z", (-2.7576, 2.7576),
     1.702, (-0.057709, -0.010981, -0.15078), (0.00776166, 0.00717575, 0.00160139), (0.600598, 0.15832, 0.223482, 0.751181)),
    ("knee", "knee_link", (-0.078273, 0.0021489, -0.17734), (0, 0.1749, 0), "y", (-0.087267, 2.8798),
     1.932, (0.005457, 0.003964, -0.12074), (0.0113804, 0.0112778, 0.00146458), (0.923418, -0.0327699, 0.0158246, 0.382067)),
    ("ankle_pitch", "ankle_pitch_link", (0, -9.4445e-05, -0.30001), (0, 0, 0), "y", (-0.87267, 0.5236),
     0.074, (-0.007269, 0, 0.011137), (1.89e-05, 1.40805e-05, 6.9195e-06), (0.603053, 0.369225, 0.369225, 0.603053)),
    ("ankle_roll", "ankle_roll_link", (0, 0, -0.017558), (0, 0, 0), "x", (-0.2618, 0.2618),
     0.608, (0.026505, 0, -0.016425), (0.00167218, 0.0016161, 0.000217621), (-0.000481092, 0.728482, -0.000618967, 0.685065)),
]
ARM = [  # origins of the first joint in the torso frame
    ("shoulder_pitch", "shoulder_pitch_link", (0.0039563, 0.10022, 0.24778), (0.27931, 5.5e-05, -1.9e-04), "y",
     (-3.0892, 2.6704), 0.718, (0, 0.035892, -0.011628), (0.000465864, 0.000432842, 0.000406394),
     (0.654152, 0.0130458, -0.326267, 0.68225)),
    ("shoulder_roll", "shoulder_roll_link", (0, 0.038, -0.013831), (-0.27925, 0, 0), "x", (-1.5882, 2.2515),
     0.643, (-0.000227, 0.00727, -0.063243), (0.000691311, 0.000618011, 0.000388977), (0.701256, -0.0196223, -0.00710317, 0.712604)),
    ("shoulder_yaw", "shoulder_yaw_link", (0, 0.00624, -0.1032), (0, 0, 0), "z", (-2.618, 2.618),
     0.734, (0.010773, -0.002949, -0.072009), (0.00106187, 0.00103217, 0.000400661), (0.716879, -0.0964829, -0.0679942, 0.687134)),
    ("elbow", "elbow_link", (0.015783, 0, -0.080518), (0, 0, 0), "y", (-1.0472, 2.0944),
     0.600, (0.064956, 0.004454, -0.010062), (0.000443035, 0.000421612, 0.000259353), (0.541765, 0.636132, 0.388821, 0.388129)),
    ("wrist_roll", "wrist_roll_rubber_hand", (0.100, 0.00188791, -0.010), (0, 0, 0), "x", (-1.97222, 1.97222),
     0.356929, (0.107947, 0.00163512, 0.00202245), (0.00200292, 0.0019426, 0.000195232), (0.494051, 0.504265, 0.48416, 0.516933)),
]
PELVIS = (3.813, (0, 0, -0.07605), (0.010549, 0.0093089, 0.0079184), (1, 0, -0.000399148, 0))
# torso_link with the head merged into it (the head is rigidly fixed; the vendor's MJCF merges them the same way)
WAIST = ("waist_yaw", (-0.0039635, 0, 0.044), (-2.618, 2.618))
TORSO = (7.818, (0.00203158, 0.000339683, 0.184568), (0.121847, 0.109825, 0.0273735),
         (0.999803, -6.03319e-05, 0.0198256, 0.00131986))
AXES = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}

# --------------------------------------------------------------------------------------------- collision set
# FIGURES.md table 4 (after MuJoCo Menagerie's G1 capsule set; the hand capsule is a guess). Link frames, left side.
# (name suffix, type, size, fromto or pos)
LEG_COLLISION = {
    "hip_roll_link": [("hip", "capsule", 0.06, ("fromto", (0.02, 0, 0, 0.02, 0, -0.08)))],
    "hip_yaw_link": [("thigh", "capsule", 0.055, ("fromto", (0, 0, -0.03, -0.06, 0, -0.17)))],
    "knee_link": [("shin_upper", "capsule", 0.045, ("fromto", (0.01, 0, 0, 0.01, 0, -0.15))),
                  ("shin_lower", "capsule", 0.03, ("fromto", (0.01, 0, -0.2, 0.01, 0, -0.28)))],
}
ARM_COLLISION = {
    "shoulder_yaw_link": [("upper_arm", "capsule", 0.035, ("fromto", (0, 0, -0.08, 0, 0, 0.05)))],
    "elbow_link": [("forearm", "capsule", 0.035, ("fromto", (-0.01, 0, -0.01, 0.08, 0, -0.01)))],
    "wrist_roll_rubber_hand": [("hand", "capsule", 0.03, ("fromto", (0.03, 0, 0, 0.16, 0, 0)))],
}
PELVIS_COLLISION = [("pelvis_sphere", "sphere", 0.07, ("pos", (0, 0, -0.08)))]
TORSO_COLLISION = [("torso_capsule", "capsule", 0.09, ("fromto", (0.01, 0, 0.08, 0.01, 0, 0.2))),
                   ("head_sphere", "sphere", 0.06, ("pos", (0, 0, 0.43)))]

# Foot soles: the vendor's four contact points (heel x -0.05, toe x 0.12; y +-0.025 / +-0.03; sole 0.035 below the
# ankle-roll axis), as spheres of radius FOOT_SPHERE_RADIUS whose bottoms lie on that sole plane. Larger than the
# vendor's 5 mm points: a 2 cm sphere keeps a smooth, well-conditioned contact on the heightfield's bumps.
SOLE_Z = -0.035
FOOT_SPHERE_RADIUS = 0.02
# named outer/inner (lateral/medial), which mirroring keeps: the left foot's +y side is its outer side
FOOT_POINTS = {"heel_out": (-0.05, 0.025), "heel_in": (-0.05, -0.025), "toe_out": (0.12, 0.03), "toe_in": (0.12, -0.03)}

# --------------------------------------------------------------------------------------------- racket and camera
# The project's racket (resources/robots/generate.py: racket_xml) in the right hand, "handshake" grip: the handle
# lies in the fist, the shaft leaves it tilted RACKET_TILT from the forearm (hand x) axis toward hand +z (up when the
# palm faces inward), the face normal is the hand's y axis. 45 deg as the paper's racket mount on the DynaArm flange.
RACKET_TILT = math.radians(45.0)
GRIP_POINT = (0.13, 0.0, 0.0)  # fist centre in the hand frame (a guess: 2 cm beyond the hand COM along the hand)
GRIP_ON_HANDLE = 0.07  # the fist holds the handle this far from the butt (handle 0-0.20 m)
# Head camera: at the position of the G1's head depth camera (D435 mount, torso frame), pitched UP by CAMERA_PITCH_UP
# instead of the vendor's 47.6 deg down (that one looks at the floor for walking; a badminton camera must see the
# incoming shuttle, which is ahead and above). Torso frame, i.e. it turns with the waist yaw.
CAMERA_POS = (0.0576235, 0.01753, 0.42987)
CAMERA_PITCH_UP = math.radians(25.0)  # as the ANYmal's front camera (resources/robots/generate.py)
IMU_PELVIS = (0.04525, 0.0, -0.08339)
IMU_TORSO = (-0.03959, -0.00224, 0.14792)


# --------------------------------------------------------------------------------------------- mirroring
def mirror_vec(v) -> tuple:
    return (v[0], -v[1], v[2])


def mirror_fromto(ft) -> tuple:
    return (*mirror_vec(ft[:3]), *mirror_vec(ft[3:]))


def side_values(spec, side: str):
    """Origin, rpy, range, COM and inertia (6-vector) of one link for ``side`` ('left' authored, 'right' mirrored)."""
    joint, body, xyz, rpy, axis, rng, mass, com, principal, quat = spec
    I = full_inertia(principal, quat)
    if side == "right":
        xyz, com = mirror_vec(xyz), mirror_vec(com)
        rpy = (-rpy[0], rpy[1], -rpy[2])
        I = MIRROR @ I @ MIRROR
        if axis in ("x", "z"):
            rng = (-rng[1], -rng[0])
    return xyz, rpy, rng, mass, com, _six(I)


def geom_xml(name: str, gtype: str, size: float, placement, side: str | None, cls: str = "collision") -> str:
    kind, v = placement
    if side == "right":
        v = mirror_fromto(v) if kind == "fromto" else mirror_vec(v)
    return f'<geom name="{name}" class="{cls}" type="{gtype}" size="{size}" {kind}="{_fmt(v)}"/>'


# --------------------------------------------------------------------------------------------- chains
def racket_mount() -> str:
    """The racket body (fixed in the right hand): butt placed so the grip point holds the handle."""
    c, s = math.cos(RACKET_TILT), math.sin(RACKET_TILT)
    xr = np.array([c, 0.0, s])  # shaft
    zr = np.array([0.0, 1.0, 0.0])  # face normal
    R = np.stack([xr, np.cross(zr, xr), zr], axis=1)
    butt = np.array(GRIP_POINT) - GRIP_ON_HANDLE * xr
    return (f'<body name="racket" pos="{_fmt(butt)}" quat="{_fmt(quat_from_matrix(R))}">'
            f"{common.racket_xml()}\n</body>")


def chain_xml(specs, collisions, side: str, tail: str = "") -> str:
    """Nested bodies of one limb; ``tail`` goes inside the last body (e.g. the racket)."""
    opening, closing = [], []
    for i, spec in enumerate(specs):
        joint, body = spec[0], spec[1]
        xyz, rpy, rng, mass, com, I6 = side_values(spec, side)
        name = f"{side}_{body}"
        lines = [
            f'<body name="{name}" pos="{_fmt(xyz)}"'
            + (f' quat="{_fmt(quat_from_rpy(*rpy))}"' if any(rpy) else "") + ">",
            inertial(mass, com, full=I6),
            f'<joint name="{side}_{joint}_joint" type="hinge" axis="{AXES[spec[4]]}" range="{rng[0]:.6g} {rng[1]:.6g}"/>',
        ]
        for suffix, gtype, size, placement in collisions.get(body, []):
            lines.append(geom_xml(f"{side}_{suffix}", gtype, size, placement, side))
        if body == "ankle_roll_link":
            for tag, (x, y) in FOOT_POINTS.items():
                pos = (x, y, SOLE_Z + FOOT_SPHERE_RADIUS)
                lines.append(geom_xml(f"{side}_foot_{tag}", "sphere", FOOT_SPHERE_RADIUS, ("pos", pos), side, cls="foot"))
            lines.append(f'<site name="{side}_foot" pos="{_fmt((0.035, 0, SOLE_Z))}" size="0.01"/>')
        if i == len(specs) - 1 and tail:
            lines.append(tail)
        opening.append("\n".join(lines))
        closing.append("</body>")
    return "\n".join(opening + closing[::-1])


def g1_doc() -> str:
    pm, pcom, pI, pq = PELVIS
    tm, tcom, tI, tq = TORSO
    cam_q = quat_from_rpy(0, -CAMERA_PITCH_UP, 0)
    legs = "\n".join(chain_xml(LEG, LEG_COLLISION, side) for side in ("left", "right"))
    arms = "\n".join(chain_xml(ARM, ARM_COLLISION, side, tail=racket_mount() if side == "right" else "")
                     for side in ("left", "right"))
    wj, wpos, wrng = WAIST
    body = f"""<body name="pelvis" pos="0 0 0.80">
<freejoint name="floating_base"/>
{inertial(pm, pcom, full=_six(full_inertia(pI, pq)))}
{chr(10).join(geom_xml(*g, None) for g in PELVIS_COLLISION)}
<site name="imu" pos="{_fmt(IMU_PELVIS)}" size="0.01"/>
{legs}
<body name="torso_link" pos="{_fmt(wpos)}">
{inertial(tm, tcom, full=_six(full_inertia(tI, tq)))}
<joint name="{wj}_joint" type="hinge" axis="0 0 1" range="{wrng[0]} {wrng[1]}"/>
{chr(10).join(geom_xml(*g, None) for g in TORSO_COLLISION)}
<site name="imu_torso" pos="{_fmt(IMU_TORSO)}" size="0.01"/>
<site name="camera" pos="{_fmt(CAMERA_POS)}" quat="{_fmt(cam_q)}" size="0.01"/>
{arms}
</body>
</body>"""
    text = common.mjcf_doc("g1", _indent(body, "    "))
    return text.replace("Generated by resources/robots/generate.py from shared/reference/robot_figures.md",
                        "Generated by resources/robots/g1/generate.py from resources/robots/g1/FIGURES.md")


def _indent(xml: str, base: str) -> str:
    """Indent nested body lines by depth (readability of the committed file only)."""
    out, depth = [], 0
    for line in xml.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("</body>"):
            depth -= 1
        out.append(base + "  " * depth + line)
        if line.startswith("<body") and not line.endswith("/>"):
            depth += 1
    return "\n".join(out)


def main() -> None:
    path = HERE / "g1.xml"
    path.write_text(g1_doc())
    print(f"wrote {path.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
