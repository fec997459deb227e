"""Actuator config overrides: identified actuator parameters (``sysid diagnose --export-config``) applied on
top of a robot's actuator groups, so the training env simulates the identified arm.

File format (JSON)::

    {"format": "legged_badminton/actuator-override-v1",
     "values": {"friction": {"SH_FLE": 2.1, "EL_FLE": 1.4},      # ActuatorGroupCfg field -> {joint: value}
                "joint_damping": {...}, "armature": {...}, "effort_limit": {...},
                "stiffness": {...}, "damping": {...}},
     "belt": {"driven": "EL_FLE", "ratio": 0.85},                   # optional: the belt ratio of that joint's group
     "provenance": {...},                                          # optional, free form (what produced it)
     "not_applied": [{"effect": "actuation_delay", "reason": "..."}]}  # optional: identified, not expressible

Values are absolute (what the field of ``ActuatorGroupCfg`` will hold for that joint), keyed by joint names
or name patterns as the groups' configs use them (regular expressions, full match). Joints not named keep
their group's value. A key that no group's ``joint_names`` covers is an error.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from legged_badminton.actuators.config import ActuatorGroupCfg
from legged_badminton.errors import ConfigError

FORMAT = "legged_badminton/actuator-override-v1"
# fields an override may set, and whether 0 is allowed
FIELDS = {"stiffness": True, "damping": True, "effort_limit": False, "armature": True, "friction": True,
          "joint_damping": True}


@dataclass(frozen=True)
class BeltOverride:
    driven: str
    ratio: float


@dataclass(frozen=True)
class ActuatorOverride:
    values: dict[str, dict[str, float]]  # field -> {joint name or pattern: value}
    belt: BeltOverride | None = None
    provenance: dict = field(default_factory=dict)
    not_applied: tuple = ()
    source: str = "<override>"

    def to_json(self) -> str:
        d = {"format": FORMAT, "values": self.values}
        if self.belt is not None:
            d["belt"] = {"driven": self.belt.driven, "ratio": self.belt.ratio}
        d["provenance"] = self.provenance
        d["not_applied"] = list(self.not_applied)
        return json.dumps(d, indent=1)


def _number(v, where: str, positive: bool, zero_ok: bool) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}: expected a finite number, got {v!r}")
    if positive and (v < 0 or (v == 0 and not zero_ok)):
        raise ConfigError(f"{where}: expected a number {'>=' if zero_ok else '>'} 0, got {v!r}")
    return float(v)


def parse_actuator_override(d, source: str = "<override>") -> ActuatorOverride:
    """Validate an override given as a dict (see the module docstring); errors name ``source`` and the field."""
    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise ConfigError(f"{source}: field 'format': expected {FORMAT!r}, got {d.get('format')!r}")
    unknown = set(d) - {"format", "values", "belt", "provenance", "not_applied"}
    if unknown:
        raise ConfigError(f"{source}: unknown fields {sorted(unknown)}; expected format, values, belt, provenance, "
                          "not_applied")
    vals = d.get("values", {})
    if not isinstance(vals, dict):
        raise ConfigError(f"{source}: field 'values': expected an object, got {type(vals).__name__}")
    values: dict[str, dict[str, float]] = {}
    for fname, per in vals.items():
        if fname not in FIELDS:
            raise ConfigError(f"{source}: field 'values.{fname}': not an overridable actuator field; "
                              f"expected one of {sorted(FIELDS)}")
        if not isinstance(per, dict) or not per:
            raise ConfigError(f"{source}: field 'values.{fname}': expected a non-empty {{joint: number}} object, "
                              f"got {per!r}")
        values[fname] = {}
        for key, v in per.items():
            try:
                re.compile(key)
            except re.error as exc:
                raise ConfigError(f"{source}: field 'values.{fname}': invalid joint pattern {key!r} ({exc})") from None
            values[fname][key] = _number(v, f"{source}: field 'values.{fname}.{key}'", True, FIELDS[fname])
    belt = None
    if "belt" in d:
        b = d["belt"]
        if not isinstance(b, dict) or set(b) != {"driven", "ratio"} or not isinstance(b.get("driven"), str):
            raise ConfigError(f"{source}: field 'belt': expected {{\"driven\": joint name, \"ratio\": number}}, got {b!r}")
        belt = BeltOverride(b["driven"], _number(b["ratio"], f"{source}: field 'belt.ratio'", False, True))
    prov = d.get("provenance", {})
    if not isinstance(prov, dict):
        raise ConfigError(f"{source}: field 'provenance': expected an object, got {type(prov).__name__}")
    na = d.get("not_applied", [])
    if not isinstance(na, list):
        raise ConfigError(f"{source}: field 'not_applied': expected a list, got {type(na).__name__}")
    return ActuatorOverride(values, belt, prov, tuple(na), source)


def load_actuator_override(path: str | Path) -> ActuatorOverride:
    """Read and validate an override file; ``ConfigError`` naming the file and the field otherwise."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{p}: is a directory; expected an actuator override .json file")
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read actuator override ({exc.strerror or exc})") from None
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from None
    return parse_actuator_override(d, str(p))


def _literal(pattern: str) -> bool:
    """A plain joint name (no regular-expression syntax)."""
    return re.fullmatch(r"[A-Za-z0-9_]+", pattern) is not None


def _covers(group: ActuatorGroupCfg, key: str) -> bool:
    """Does the group drive the joint(s) named by ``key``? A name its patterns match, one of its patterns, or a
    pattern matching one of its literal joint names."""
    return any(key == pat or re.fullmatch(pat, key) or (_literal(pat) and re.fullmatch(key, pat))
               for pat in group.joint_names)


def _merge(current, new: dict[str, float], group: ActuatorGroupCfg, where: str) -> dict[str, float]:
    """The group's value with ``new`` {joint: value} taking precedence. With a literal joint list the current
    value is expanded to one entry per joint; otherwise its patterns are narrowed to exclude the new keys
    (a lookahead), so that no joint is matched by two patterns with different values."""
    if all(_literal(p) for p in group.joint_names):
        from legged_badminton.utils.joints import resolve_joint_values

        names = list(group.joint_names)
        base = dict(zip(names, resolve_joint_values(current, names, where)))
        for key, v in new.items():
            for n in names:
                if re.fullmatch(key, n):
                    base[n] = v
        return base
    cur = current if isinstance(current, dict) else {".*": float(current)}
    excl = "|".join(re.escape(k) if _literal(k) else f"(?:{k})" for k in new)
    out = {f"(?!(?:{excl})$)(?:{p})": float(v) for p, v in cur.items()}
    out.update(new)
    return out


def apply_actuator_override(groups: dict[str, ActuatorGroupCfg], override: ActuatorOverride) -> dict[str, ActuatorGroupCfg]:
    """New actuator groups with the override's values (the input groups are not modified)."""
    src = override.source
    owners: dict[str, list[str]] = {}
    for fname, per in override.values.items():
        for key in per:
            hit = [g for g, cfg in groups.items() if _covers(cfg, key)]
            if not hit:
                raise ConfigError(f"{src}: field 'values.{fname}.{key}': joint {key!r} is driven by no actuator group "
                                  f"({ {g: list(c.joint_names) for g, c in groups.items()} })")
            owners.setdefault(key, hit)
    out = {}
    for gname, cfg in groups.items():
        changes = {}
        for fname, per in override.values.items():
            mine = {k: v for k, v in per.items() if gname in owners[k]}
            if mine:
                changes[fname] = _merge(getattr(cfg, fname), mine, cfg, f"actuators.{gname}.{fname}")
        out[gname] = dataclasses.replace(cfg, **changes) if changes else cfg
    if override.belt is not None:
        b = override.belt
        hit = [g for g, cfg in out.items() if cfg.belt is not None and cfg.belt.driven == b.driven]
        if not hit:
            raise ConfigError(f"{src}: field 'belt.driven': no actuator group has a belt driving {b.driven!r}")
        for g in hit:
            out[g] = dataclasses.replace(out[g], belt=dataclasses.replace(out[g].belt, ratio=b.ratio))
    return out
