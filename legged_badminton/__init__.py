"""legged_badminton: whole-body RL for badminton with legged manipulators on Newton (Warp)."""

from pathlib import Path

__version__ = "0.1.0"

PACKAGE_ROOT = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_ROOT.parent
RESOURCES_DIR = REPO_ROOT / "resources"
ROBOTS_DIR = RESOURCES_DIR / "robots"
LOGS_DIR = REPO_ROOT / "logs"
