"""``diagnose --export-config``: the identified effects as an actuator config override for the training env
(``legged_badminton.actuators.overrides``).

Each identified effect (selected as missing, or re-tuned because the nominal already had it) sets the
absolute value of the actuator field it corresponds to, on the joints it was fitted on: the nominal's value
plus the fitted one where effects add (friction, joint damping, armature), the smaller of the two for a
torque limit, the recording's gains times the fitted scales, the fitted belt ratio. Effects the actuator
config cannot express (delay, backlash, encoder offset, payload) are listed under ``not_applied``.
Diagnose with ``--nominal project`` to feed the training env: then the nominal *is* the env's actuator
config, and every field the override does not set keeps the value the diagnosis assumed.
"""

from __future__ import annotations

import numpy as np

from legged_badminton.actuators.overrides import ActuatorOverride, BeltOverride
from legged_badminton.sysid.outputs import TOOL

# effect parameter -> (actuator field, how the fitted value combines with the nominal's)
FIELD = {"friction": ("friction", "add"), "damping": ("joint_damping", "add"), "armature": ("armature", "add"),
         "limit": ("effort_limit", "min"), "kp_scale": ("stiffness", "scale"), "kd_scale": ("damping", "scale")}
NOT_EXPRESSIBLE = {
    "actuation_delay": "the actuator config has no command delay",
    "backlash": "the actuator config has no transmission play",
    "encoder_offset": "an encoder offset is a measurement property, not an actuator parameter",
    "payload_mass": "a payload is a body of the robot description, not an actuator parameter",
}


def actuator_override(items: list[dict], data, report: dict) -> ActuatorOverride:
    """The override of the report's identified effects ``items`` (its ``selected`` + ``retuned`` entries);
    ``data``: the diagnosis' ``Data`` (nominal, recording gains)."""
    names = list(data.spec.joint_names)
    nom = data.nominal
    base = {"friction": nom.friction, "damping": nom.damping, "armature": nom.armature, "limit": nom.limit,
            "kp_scale": data.kp, "kd_scale": data.kd}
    values: dict[str, dict[str, float]] = {}
    belt, not_applied = None, []
    for it in items:
        eff = it["effect"]
        if eff in NOT_EXPRESSIBLE:
            not_applied.append({"effect": eff, "params": it["params"], "reason": NOT_EXPRESSIBLE[eff]})
            continue
        if eff == "belt_coupling":
            belt = BeltOverride(data.spec.belt_pair[1], float(it["params"]["ratio"]["value"]))
            continue
        for pname, per in it["params"].items():
            fname, how = FIELD[pname]
            for joint, v in per.items():
                b = float(np.asarray(base[pname])[names.index(joint)])
                val = {"add": lambda: b + v["value"], "min": lambda: min(b, v["value"]),
                       "scale": lambda: b * v["value"]}[how]()
                values.setdefault(fname, {})[joint] = round(float(val), 6)
    prov = {"tool": TOOL, "recording": report.get("recording"), "nominal": report.get("nominal"),
            "verdict": report.get("verdict"),
            "heldout_rmse": {k: report["rmse"][k]["heldout"]["overall"] for k in ("nominal", "fitted")},
            "note": ("absolute values for the identified effects' fields; every other actuator value is the "
                     "training config's" + ("" if report.get("nominal") == "project" else
                                            " (this diagnosis assumed the 'ideal' nominal, not that config)"))}
    return ActuatorOverride(values, belt, prov, tuple(not_applied))
