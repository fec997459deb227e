"""Writing the suite's results: atomically (a reader never sees half a file), JSON without NaN/inf literals."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from legged_badminton.errors import ConfigError


def check_out_dir(path: str) -> Path:
    """Create ``path`` if needed and make sure files can be written there (before any computation)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError(f"--out: cannot write to {out} ({e.strerror or e})") from None
    return out


def jsonable(x):
    """Plain JSON types; NaN and inf become null (``json`` would write the non-standard NaN/Infinity)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, Path):
        return str(x)
    return x


def _atomic(path: Path, write) -> None:
    """Write through a temporary file in the same directory and rename it over ``path`` (permissions as a plain
    ``open`` would give: mkstemp's are 0600)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, data) -> None:
    text = json.dumps(jsonable(data), indent=1, allow_nan=False).encode()
    _atomic(Path(path), lambda f: f.write(text))


def save_figure(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    _atomic(Path(path), lambda f: fig.savefig(f, format="png", dpi=120, bbox_inches="tight"))
    plt.close(fig)
