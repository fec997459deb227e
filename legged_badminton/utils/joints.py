"""Joint-name resolution: config values are given per joint-name pattern (regular expressions, full match)."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from legged_badminton.errors import ConfigError


def resolve_joint_values(
    values: float | Mapping[str, float],
    joint_names: Sequence[str],
    field: str,
    default: float | None = None,
) -> list[float]:
    """Expand ``{pattern: value}`` (or a scalar) to one value per joint, in ``joint_names`` order.

    A pattern that matches no joint is an error (a typo must not silently fall back to a default); a joint matched by
    two patterns with different values is an error; a joint matched by none takes ``default`` or is an error.
    """
    if not isinstance(values, Mapping):
        try:
            return [float(values)] * len(joint_names)
        except (TypeError, ValueError):
            raise ConfigError(f"{field}: expected a number or a {{joint pattern: number}} dict, got {values!r}") from None
    out: list[float | None] = [None] * len(joint_names)
    for pattern, value in values.items():
        try:
            rx = re.compile(pattern)
        except re.error as e:
            raise ConfigError(f"{field}: invalid joint pattern {pattern!r} ({e})") from None
        hits = [i for i, n in enumerate(joint_names) if rx.fullmatch(n)]
        if not hits:
            raise ConfigError(f"{field}: pattern {pattern!r} names no joint; joints are {list(joint_names)}")
        for i in hits:
            if out[i] is not None and out[i] != float(value):
                raise ConfigError(f"{field}: joint {joint_names[i]!r} matched by several patterns with different values")
            out[i] = float(value)
    for i, v in enumerate(out):
        if v is None:
            if default is None:
                raise ConfigError(f"{field}: no value for joint {joint_names[i]!r}; give a pattern that matches it")
            out[i] = float(default)
    return out  # type: ignore[return-value]


def match_joints(patterns: Sequence[str], joint_names: Sequence[str], field: str) -> list[int]:
    """Indices of the joints matched by any of ``patterns`` (in joint order); a pattern matching nothing is an error."""
    hits: set[int] = set()
    for pattern in patterns:
        rx = re.compile(pattern)
        found = [i for i, n in enumerate(joint_names) if rx.fullmatch(n)]
        if not found:
            raise ConfigError(f"{field}: pattern {pattern!r} names no joint; joints are {list(joint_names)}")
        hits.update(found)
    return sorted(hits)
