"""Safe outputs: every path is checked before any computation, every file is written to a temporary name in
its own directory and renamed into place, and nothing is ever deleted that this invocation did not create.

A directory output (``diagnose --out``, ``conceal --out``) may be new, empty, or one of this tool's own outputs
of the same kind (recognised by its marker file); anything else is refused, so a mistyped ``--out`` can never
overwrite a recording or unrelated files.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from legged_badminton.sysid.errors import OutputPathError

TOOL = "legged_badminton.sysid"
TMP_PREFIX = ".sysid-tmp-"
# marker file of each kind of output directory, and what makes an older output of that kind recognisable
MARKERS = {"report": "report.json", "cases": "conceal.json"}


def _nearest_existing(p: Path) -> Path:
    p = p.absolute()
    while not p.exists():
        p = p.parent
    return p


def _probe_writable(d: Path, what: str, target: Path) -> None:
    """Create and remove a temporary file in ``d`` (permission bits alone say nothing for root or read-only mounts)."""
    try:
        fd, name = tempfile.mkstemp(prefix=TMP_PREFIX, dir=d)
        os.close(fd)
        os.remove(name)
    except OSError as exc:
        raise OutputPathError(f"{what} {target}: cannot write in {d} ({exc.strerror or exc})") from None


def check_file(path: str | Path, what: str = "--out") -> Path:
    """An output file path: not an existing directory, its directory creatable and writable."""
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{what} {p}: is a directory; expected a file path")
    if str(path).endswith(("/", os.sep)) or p.name in ("", ".", ".."):
        raise OutputPathError(f"{what} {p}: expected a file path, got a directory name")
    anc = _nearest_existing(p.parent)
    if not anc.is_dir():
        raise OutputPathError(f"{what} {p}: {anc} is a file, not a directory")
    _probe_writable(anc, what, p)
    return p


def _is_own(d: Path, kind: str) -> bool:
    marker = d / MARKERS[kind]
    if kind == "cases" and not marker.exists():
        # case sets written before the marker existed: cases/ and answers/ only (plus benchmark outputs)
        names = {c.name for c in d.iterdir()}
        return {"cases", "answers"} <= names and names <= {"cases", "answers", "reports", "benchmark.json"}
    try:
        meta = json.loads(marker.read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(meta, dict):
        return False
    # reports written before the marker field existed carry these keys
    return meta.get("tool") == TOOL or (kind == "report" and {"verdict", "numerical_floor"} <= set(meta))


def check_dir(path: str | Path, kind: str, what: str = "--out") -> Path:
    """An output directory of ``kind`` ('report' or 'cases'): new, empty, or this tool's own output of that kind."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{what} {p}: is a file; expected a directory")
    if p.is_dir() and any(p.iterdir()) and not _is_own(p, kind):
        raise OutputPathError(f"{what} {p}: directory is not empty and is not a sysid {kind} directory "
                              f"(no {MARKERS[kind]} of this tool); choose a new or empty directory")
    anc = _nearest_existing(p)
    if not anc.is_dir():
        raise OutputPathError(f"{what} {p}: {anc} is a file, not a directory")
    _probe_writable(anc, what, p)
    return p


def _tmp_in(d: Path, name: str) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{name}.", dir=d)
    os.close(fd)
    return Path(tmp)


def _payload(obj) -> bytes:
    if isinstance(obj, bytes):
        return obj
    if isinstance(obj, str):
        return obj.encode()
    if isinstance(obj, dict):  # arrays -> compressed .npz (written through a buffer: no suffix is appended)
        buf = io.BytesIO()
        np.savez_compressed(buf, **obj)
        return buf.getvalue()
    raise TypeError(type(obj))


def write_file(path: str | Path, obj) -> None:
    """Write bytes, text or a dict of arrays (.npz) to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    created = _make_dirs(path.parent)
    tmp = _tmp_in(path.parent, path.name)
    try:
        tmp.write_bytes(_payload(obj))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        _remove_empty(created)
        raise


def _make_dirs(d: Path) -> list[Path]:
    """mkdir -p, returning the directories this call created (deepest last)."""
    made = []
    for p in reversed([d, *d.parents]):
        if not p.exists():
            p.mkdir()
            made.append(p)
    return made


def _remove_empty(dirs: list[Path]) -> None:
    for p in reversed(dirs):
        try:
            p.rmdir()  # only if empty: never removes anything else
        except OSError:
            pass


class OutputDir:
    """Files staged under temporary names inside the directory and renamed into place together by ``commit``.

    On an error before ``commit`` the staged files are removed, and so are the directories this object created
    (only if empty). Files of an earlier output of the same kind that this one does not write are left alone."""

    def __init__(self, path: str | Path, kind: str):
        self.path = Path(path)
        self.kind = kind
        self._created: list[Path] = []
        self._staged: list[tuple[Path, Path]] = []

    def __enter__(self) -> "OutputDir":
        self._created = _make_dirs(self.path)
        return self

    def put(self, name: str, obj) -> None:
        """Stage one file (bytes, text or a dict of arrays); ``name`` may contain sub-directories."""
        dest = self.path / name
        self._created += _make_dirs(dest.parent)
        tmp = _tmp_in(dest.parent, dest.name)
        self._staged.append((tmp, dest))
        tmp.write_bytes(_payload(obj))

    def stage_path(self, name: str) -> Path:
        """A temporary path for a file a library writes itself (e.g. a figure), renamed to ``name`` on commit."""
        dest = self.path / name
        self._created += _make_dirs(dest.parent)
        tmp = _tmp_in(dest.parent, dest.name)
        self._staged.append((tmp, dest))
        return tmp

    def commit(self) -> None:
        for tmp, dest in self._staged:
            os.replace(tmp, dest)
        self._staged = []

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
            return
        for tmp, _ in self._staged:
            tmp.unlink(missing_ok=True)
        self._staged = []
        _remove_empty(self._created)
