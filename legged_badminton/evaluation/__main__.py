"""``python -m legged_badminton.evaluation --task anymal_badminton --suite paper --out DIR`` (see cli.py)."""

import sys

from legged_badminton.evaluation.cli import main
from legged_badminton.utils.cli import run_cli

sys.exit(run_cli(main))
