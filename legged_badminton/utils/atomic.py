"""Atomic outputs: every file is written to a temporary name in its own directory, flushed to disk and renamed into
place, so a reader (or a crash, a Ctrl-C, a full disk) sees either the old file or the complete new one.

``atomic_path(path)`` yields a temporary path for libraries that write by file name (``torch.jit.save``,
``torch.onnx.export``, ``rerun.save``); ``atomic_torch_save`` and ``atomic_write_text`` cover the common cases.
``check_output_file`` / ``check_output_dir`` validate an output location before any computation starts.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import torch

from legged_badminton.errors import ConfigError

TMP_PREFIX = ".tmp-"
"""Temporary files start with this (hidden, and never matched by ``model_*.pt``)."""


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


_FILE_MODE = 0o666 & ~_umask()  # what open() would give: mkstemp creates 0600 files


def _fsync_dir(directory: Path) -> None:
    # the rename is durable only once the directory entry is on disk (POSIX); not possible on some file systems
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is fsynced and renamed onto ``path``.

    On any exception (KeyboardInterrupt included) the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    # the name keeps the real suffix at its end: some writers choose the format by it
    fd, tmp_name = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=f".{path.name}", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if not tmp.is_file():
            raise OSError(f"{path}: the writer left no file at {tmp}")
        os.chmod(tmp, _FILE_MODE)
        _fsync_file(tmp)
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_torch_save(obj, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _writable_dir(directory: Path) -> bool:
    """True if a file can be created in ``directory`` (tried, not guessed from permission bits: root, ACLs, ro mounts)."""
    try:
        fd, name = tempfile.mkstemp(prefix=TMP_PREFIX + "probe.", dir=directory)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


def check_output_dir(path: str | os.PathLike, flag: str, create_ok: bool = False) -> Path:
    """Check that ``path`` is (or, with ``create_ok``, can become) a writable directory; creates nothing.

    With ``create_ok`` the nearest existing ancestor must be a writable directory.
    """
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise ConfigError(f"{flag} {path}: exists and is not a directory")
        if not _writable_dir(p):
            raise ConfigError(f"{flag} {path}: directory is not writable")
        return p
    if not create_ok:
        raise ConfigError(f"{flag} {path}: directory does not exist")
    anc = p.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise ConfigError(f"{flag} {path}: {anc} is not a directory")
    if not _writable_dir(anc):
        raise ConfigError(f"{flag} {path}: cannot create it, {anc} is not writable")
    return p


def check_output_file(path: str | os.PathLike, flag: str, suffix: str | None = None) -> Path:
    """Check that ``path`` can be written atomically: its directory exists and is writable, it is not a directory."""
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise ConfigError(f"{flag} {path}: expected a '{suffix}' file name")
    if p.is_dir():
        raise ConfigError(f"{flag} {path}: is a directory, expected a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: directory {parent} does not exist")
    if not _writable_dir(parent):
        raise ConfigError(f"{flag} {path}: directory {parent} is not writable")
    return p
