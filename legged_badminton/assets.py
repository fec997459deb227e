"""Where the robot descriptions live. Descriptions are MJCF files generated from
``resources/robots/generate.py`` (one source of truth for the figures) and committed."""

from pathlib import Path

from legged_badminton import ROBOTS_DIR
from legged_badminton.errors import ConfigError

ROBOT_FILES = {
    "anymal_d": ROBOTS_DIR / "anymal_d" / "anymal_d.xml",
    "dynaarm": ROBOTS_DIR / "dynaarm" / "dynaarm.xml",
    "racket": ROBOTS_DIR / "racket" / "racket.xml",
    "anymal_d_dynaarm": ROBOTS_DIR / "anymal_d_dynaarm" / "anymal_d_dynaarm.xml",
}


def robot_path(name: str) -> Path:
    """Path of a robot description by name; raises ConfigError naming the known robots."""
    try:
        return ROBOT_FILES[name]
    except KeyError:
        raise ConfigError(f"robot: unknown robot {name!r}; expected one of {sorted(ROBOT_FILES)}") from None
