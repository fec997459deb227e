"""The recording format (one ``.npz``) and its validation. Documented in docs/sysid.md.

Required: ``t`` (T,) s strictly increasing, ``joint_names`` (J,) str, ``q`` (T,J) rad, ``q_cmd`` (T,J) rad.
Optional: ``qd``, ``qd_cmd``, ``tau`` (T,J); ``segment`` (T,) int; ``kp``, ``kd`` (J,); ``robot`` str;
``fixed_base`` bool (True/False, 1/0 or the strings true/false; anything else is an error). Every problem raises RecordingError (an InputError) naming the file, the field, what was expected and got.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from legged_badminton.sysid.errors import RecordingError
from legged_badminton.sysid.outputs import write_file

MIN_DURATION = 2.0  # [s] shorter recordings cannot be split into train and held-out segments
MIN_SAMPLES = 200
MAX_JITTER = 0.25  # sample periods may vary by this fraction of the median before we refuse
RATE_RANGE = (50.0, 20000.0)  # [Hz] plausible sample rates of an arm log; outside: t is not in seconds


@dataclass
class Recording:
    t: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray
    q_cmd: np.ndarray
    qd: np.ndarray | None = None
    qd_cmd: np.ndarray | None = None
    tau: np.ndarray | None = None
    segment: np.ndarray | None = None
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None
    robot: str = "dynaarm"
    fixed_base: bool = True
    meta: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def reorder(self, names: tuple[str, ...]) -> "Recording":
        """The recording with its joint columns in the order ``names``."""
        idx = [self.joint_names.index(n) for n in names]
        pick = lambda a: None if a is None else a[..., idx]  # noqa: E731
        return replace(self, joint_names=tuple(names), q=self.q[:, idx], q_cmd=self.q_cmd[:, idx],
                       qd=pick(self.qd), qd_cmd=pick(self.qd_cmd), tau=pick(self.tau), kp=pick(self.kp),
                       kd=pick(self.kd))


def save(path: str | Path, rec: Recording) -> None:
    """Write a recording (atomic: a temp file renamed into place)."""
    path = Path(path)
    out = {"t": rec.t, "joint_names": np.array(rec.joint_names), "q": rec.q, "q_cmd": rec.q_cmd,
           "robot": np.array(rec.robot), "fixed_base": np.array(bool(rec.fixed_base))}
    for k in ("qd", "qd_cmd", "tau", "segment", "kp", "kd"):
        v = getattr(rec, k)
        if v is not None:
            out[k] = v
    write_file(path, out)


def load(path: str | Path, robot_joints: tuple[str, ...] | None = None, robot: str | None = None) -> Recording:
    """Read and validate a recording; columns reordered to ``robot_joints`` when given."""
    path = Path(path)
    where = f"{path}"
    if path.is_dir():
        raise RecordingError(f"{where}: is a directory; expected a .npz recording file")
    if not path.exists():
        raise RecordingError(f"{where}: no such file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise RecordingError(f"{where}: cannot read ({exc.strerror or exc})") from None
    if head != b"PK\x03\x04":  # every .npz is a zip archive
        what = "an empty file" if not head else ("a single .npy array" if head == b"\x93NUM" else
                                                 f"not a zip archive (first bytes {head!r})")
        raise RecordingError(f"{where}: expected a .npz archive (numpy.savez), got {what}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - numpy raises many types on corrupt archives
        raise RecordingError(f"{where}: not a readable .npz archive ({type(exc).__name__}: {exc})") from None
    return from_arrays(data, where, robot_joints, robot)


def from_arrays(data: dict, where: str = "recording", robot_joints: tuple[str, ...] | None = None,
                robot: str | None = None) -> Recording:
    """Validate a dict of arrays as a recording (see module docstring)."""
    for k in ("t", "joint_names", "q", "q_cmd"):
        if k not in data:
            raise RecordingError(f"{where}: field '{k}' is missing (required: t, joint_names, q, q_cmd)")
    t = _float(data["t"], where, "t")
    if t.ndim != 1:
        raise RecordingError(f"{where}: field 't': expected shape (T,), got {t.shape}")
    names = data["joint_names"]
    if names.ndim != 1 or names.dtype.kind not in "US":
        raise RecordingError(f"{where}: field 'joint_names': expected a (J,) array of str, got {names.dtype} {names.shape}")
    names = tuple(str(n) for n in names)
    if len(set(names)) != len(names):
        raise RecordingError(f"{where}: field 'joint_names': duplicate names in {list(names)}")
    T, J = len(t), len(names)
    arrays = {}
    for k, required in (("q", True), ("q_cmd", True), ("qd", False), ("qd_cmd", False), ("tau", False)):
        if k not in data:
            continue
        a = _float(data[k], where, k)
        if a.shape != (T, J):
            raise RecordingError(f"{where}: field '{k}': expected shape (T, J) = ({T}, {J}), got {a.shape}")
        arrays[k] = a
    for k in ("kp", "kd"):
        if k in data:
            a = _float(data[k], where, k)
            if a.shape != (J,):
                raise RecordingError(f"{where}: field '{k}': expected shape (J,) = ({J},), got {a.shape}")
            if np.any(a < 0):
                raise RecordingError(f"{where}: field '{k}': expected gains >= 0, got {a.tolist()}")
            arrays[k] = a
    seg = None
    if "segment" in data:
        seg = np.asarray(data["segment"])
        if seg.shape != (T,):
            raise RecordingError(f"{where}: field 'segment': expected shape (T,) = ({T},), got {seg.shape}")
        if seg.dtype.kind not in "iub":
            raise RecordingError(f"{where}: field 'segment': expected integer labels, got dtype {seg.dtype}")
        seg = seg.astype(np.int64)
    rec_robot = str(data["robot"]) if "robot" in data else (robot or "dynaarm")
    if robot is not None and rec_robot != robot:
        raise RecordingError(f"{where}: field 'robot': recording is for robot {rec_robot!r}, expected {robot!r}")
    fixed = _bool(data["fixed_base"], where, "fixed_base") if "fixed_base" in data else True
    if not fixed:
        raise RecordingError(f"{where}: field 'fixed_base': expected True (the tool replays a fixed-base arm), got False")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise RecordingError(f"{where}: field 't': expected strictly increasing, but t[{i + 1}]={t[i + 1]} <= t[{i}]={t[i]}")
    med = np.median(dt) if T > 1 else 0.0
    if T > 1 and not RATE_RANGE[0] <= 1.0 / med <= RATE_RANGE[1]:
        hint = " (timestamps in milliseconds? t must be in seconds)" if 1.0 / med < RATE_RANGE[0] else ""
        raise RecordingError(f"{where}: field 't': median sample period {med:g} gives {1.0 / med:g} Hz; expected seconds "
                         f"at {RATE_RANGE[0]:g} Hz to {RATE_RANGE[1]:g} Hz{hint}")
    if T < MIN_SAMPLES or (T > 1 and t[-1] - t[0] < MIN_DURATION):
        dur = t[-1] - t[0] if T > 1 else 0.0
        raise RecordingError(f"{where}: recording too short: {T} samples over {dur:.3f} s, "
                         f"expected >= {MIN_SAMPLES} samples and >= {MIN_DURATION} s")
    if np.max(np.abs(dt - med)) > MAX_JITTER * med:
        raise RecordingError(f"{where}: field 't': sample periods vary from {dt.min():.6f} to {dt.max():.6f} s; "
                         f"expected a uniform rate within {MAX_JITTER:.0%}")
    if robot_joints is not None:
        unknown = [n for n in names if n not in robot_joints]
        if unknown:
            raise RecordingError(f"{where}: field 'joint_names': unknown joints {unknown}; robot joints are {list(robot_joints)}")
        missing = [n for n in robot_joints if n not in names]
        if missing:
            raise RecordingError(f"{where}: field 'joint_names': joints {missing} are missing; expected all of {list(robot_joints)}")
    rec = Recording(t=t, joint_names=names, q=arrays["q"], q_cmd=arrays["q_cmd"], qd=arrays.get("qd"),
                    qd_cmd=arrays.get("qd_cmd"), tau=arrays.get("tau"), segment=seg, kp=arrays.get("kp"),
                    kd=arrays.get("kd"), robot=rec_robot, fixed_base=fixed)
    return rec.reorder(robot_joints) if robot_joints is not None else rec


_TRUE, _FALSE = ("true", "1"), ("false", "0")


def _bool(a, where: str, name: str) -> bool:
    """A scalar flag, strictly: a bool, the integers 0/1 or the strings 'true'/'false'/'0'/'1' (any case).
    ``bool(np.array('False'))`` is True, so a string is never cast."""
    a = np.asarray(a)
    if a.shape != ():
        raise RecordingError(f"{where}: field '{name}': expected a scalar bool, got shape {a.shape}")
    v = a.item()
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, int) and v in (0, 1):
        return bool(v)
    if isinstance(v, float) and v in (0.0, 1.0):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in _TRUE + _FALSE:
        return v.strip().lower() in _TRUE
    raise RecordingError(f"{where}: field '{name}': expected True/False (or 1/0, 'true'/'false'), got {v!r}")


def _float(a, where: str, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        raise RecordingError(f"{where}: field '{name}': expected numbers, got dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise RecordingError(f"{where}: field '{name}': contains NaN or inf (first at index {tuple(int(i) for i in bad)})")
    return a
