"""Perception noise model (paper "Perception noise model", fig. 6C).

Detection probability and position-noise standard deviation are linear in the camera-shuttle distance ``d`` (m)
and the angular speed ``w`` (rad/s) of the shuttle's line of sight in the camera frame, and the detection
probability is zero outside the FOV::

    P(detect) = clip(p0 + p_d d + p_w w, 0, 1) * in_fov
    sigma     = max(s0 + s_d d + s_w w, sigma_min)        # isotropic, per axis, metres

The paper does not publish its coefficients. The shipped defaults (``data/noise_model_default.json``) are fitted by
:func:`fit_noise_model` to the shipped synthetic calibration set (``data/calibration_synthetic.npz``), made by
:func:`generate_synthetic_calibration` with ground-truth coefficients chosen so the noise at typical ranges
(4-6 m, slow camera) matches the EKF's 4e-2 m measurement noise. Refit them from real calibration records.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from legged_badminton.perception.camera import CameraModel
from legged_badminton.perception.errors import CalibrationFileError, PerceptionConfigError, PerceptionInputError

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_COEFFS_PATH = DATA_DIR / "noise_model_default.json"
DEFAULT_CALIBRATION_PATH = DATA_DIR / "calibration_synthetic.npz"


@dataclass(frozen=True)
class NoiseModelCoefficients:
    det_const: float
    det_dist: float
    det_angvel: float
    std_const: float
    std_dist: float
    std_angvel: float
    std_min: float = 1e-3

    def validate(self) -> None:
        vals = asdict(self)
        bad = [k for k, v in vals.items() if not math.isfinite(v)]
        if bad:
            raise PerceptionConfigError(f"NoiseModelCoefficients: non-finite field(s) {bad}")
        if self.std_min <= 0:
            raise PerceptionConfigError(f"NoiseModelCoefficients.std_min: expected > 0, got {self.std_min}")

    def to_json(self, path: str | Path, extra: dict | None = None) -> None:
        payload = {"coefficients": asdict(self), **(extra or {})}
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(payload, indent=2) + "\n")
        tmp.replace(path)  # atomic: nothing half-written

    @classmethod
    def from_json(cls, path: str | Path) -> "NoiseModelCoefficients":
        path = Path(path)
        try:
            data = json.loads(path.read_text())["coefficients"]
            coeffs = cls(**{k: float(v) for k, v in data.items()})
        except FileNotFoundError as e:
            raise CalibrationFileError(f"{path}: file not found") from e
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationFileError(f"{path}: expected {{'coefficients': {{det_const, det_dist, det_angvel, "
                                       f"std_const, std_dist, std_angvel[, std_min]}}}}: {e}") from e
        coeffs.validate()
        return coeffs

    @classmethod
    def default(cls) -> "NoiseModelCoefficients":
        return cls.from_json(DEFAULT_COEFFS_PATH)


# Ground truth of the synthetic calibration set (see module docstring).
SYNTHETIC_TRUTH = NoiseModelCoefficients(det_const=1.0, det_dist=-0.015, det_angvel=-0.15,
                                         std_const=0.004, std_dist=0.005, std_angvel=0.012)


class PerceptionNoiseModel:
    """Samples detections and noisy camera-frame measurements, batched over envs."""

    def __init__(self, coefficients: NoiseModelCoefficients | None = None, camera: CameraModel | None = None):
        self.coefficients = coefficients or NoiseModelCoefficients.default()
        self.coefficients.validate()
        self.camera = camera

    def detection_probability(self, distance: torch.Tensor, ang_speed: torch.Tensor) -> torch.Tensor:
        c = self.coefficients
        return (c.det_const + c.det_dist * distance + c.det_angvel * ang_speed).clamp(0.0, 1.0)

    def noise_std(self, distance: torch.Tensor, ang_speed: torch.Tensor) -> torch.Tensor:
        c = self.coefficients
        return (c.std_const + c.std_dist * distance + c.std_angvel * ang_speed).clamp_min(c.std_min)

    def sample(self, p_cam: torch.Tensor, ang_vel: torch.Tensor, generator: torch.Generator | None = None,
               in_fov: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Detection mask (N,) and noisy measurement (N, 3) in the camera frame.

        Args:
            p_cam: true shuttle position in the camera-optical frame (N, 3).
            ang_vel: line-of-sight angular speed (N,) in rad/s, or an angular-velocity vector (N, 3) whose norm is
                used (e.g. the camera's angular velocity when the shuttle moves little).
            generator: torch.Generator on ``p_cam``'s device, for reproducible training.
            in_fov: (N,) mask; if omitted it is computed with the model's camera (required then).
        Undetected rows of the measurement are NaN, so they can never be mistaken for a measurement.
        """
        if p_cam.shape[-1] != 3:
            raise PerceptionInputError(f"PerceptionNoiseModel.sample: p_cam must be (N, 3), got {tuple(p_cam.shape)}")
        if in_fov is None:
            if self.camera is None:
                raise PerceptionConfigError("PerceptionNoiseModel.sample: pass in_fov or construct with a camera")
            in_fov = self.camera.in_fov(p_cam)
        u = torch.rand(p_cam.shape[:-1], generator=generator, device=p_cam.device, dtype=p_cam.dtype)
        noise = torch.randn(p_cam.shape, generator=generator, device=p_cam.device, dtype=p_cam.dtype)
        return self._draw(p_cam, ang_vel, in_fov, u, noise)

    def sample_from_uniforms(self, p_cam: torch.Tensor, ang_vel: torch.Tensor, in_fov: torch.Tensor,
                             u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`sample` with its randomness given as U[0, 1) numbers ``u`` (N, 4): one for the detection, three
        turned into standard normals (inverse CDF). For the training env's compiled stages, whose random numbers
        come in a block drawn with the env's generator (utils/random.py)."""
        normal = torch.special.ndtri(u[..., 1:4].clamp(1e-7, 1.0 - 1e-7))
        return self._draw(p_cam, ang_vel, in_fov, u[..., 0], normal)

    def _draw(self, p_cam, ang_vel, in_fov, u, normal):
        speed = ang_vel if ang_vel.dim() == p_cam.dim() - 1 else torch.linalg.vector_norm(ang_vel, dim=-1)
        dist = torch.linalg.vector_norm(p_cam, dim=-1)
        prob = self.detection_probability(dist, speed) * in_fov.to(p_cam.dtype)
        detected = (u < prob) & torch.isfinite(p_cam).all(-1)
        meas = p_cam + normal * self.noise_std(dist, speed).unsqueeze(-1)
        meas = torch.where(detected.unsqueeze(-1), meas, torch.full_like(meas, float("nan")))
        return detected, meas


# ---------------------------------------------------------------------------------------------- calibration records
REQUIRED_FIELDS = ("t", "cam_pos", "cam_quat", "shuttle_pos", "detected", "measured")


def load_calibration_records(path: str | Path) -> dict[str, np.ndarray]:
    """Load an .npz calibration file and check its fields and shapes (see docs/perception.md for the format)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            rec = {k: f[k] for k in f.files}
    except FileNotFoundError as e:
        raise CalibrationFileError(f"{path}: file not found") from e
    except (OSError, ValueError) as e:
        raise CalibrationFileError(f"{path}: not a readable .npz file ({e})") from e
    missing = [k for k in REQUIRED_FIELDS if k not in rec]
    if missing:
        raise CalibrationFileError(f"{path}: missing field(s) {missing}; expected {list(REQUIRED_FIELDS)}")
    k = rec["t"].shape[0] if rec["t"].ndim == 1 else -1
    expect = {"t": (k,), "cam_pos": (k, 3), "cam_quat": (k, 4), "shuttle_pos": (3,), "detected": (k,),
              "measured": (k, 3)}
    if "cam_ang_vel" in rec:
        expect["cam_ang_vel"] = (k, 3)
    for name, shape in expect.items():
        if k < 2 or tuple(rec[name].shape) != shape:
            raise CalibrationFileError(f"{path}: field '{name}' expected shape {shape} (K >= 2 records), got "
                                       f"{tuple(rec[name].shape)}")
    if not np.all(np.diff(rec["t"]) > 0):
        raise CalibrationFileError(f"{path}: field 't' must be strictly increasing")
    return rec


def calibration_features(rec: dict[str, np.ndarray], camera: CameraModel | None = None):
    """Per record: distance (K,), line-of-sight angular speed (K,), in-FOV mask (K,), position error (K, 3).

    The camera's linear velocity is the finite difference of ``cam_pos``; its angular velocity is ``cam_ang_vel``
    (map frame) when recorded, else derived from consecutive quaternions.
    """
    camera = camera or CameraModel()
    t = torch.as_tensor(rec["t"], dtype=torch.float64)
    cpos = torch.as_tensor(rec["cam_pos"], dtype=torch.float64)
    cquat = torch.as_tensor(rec["cam_quat"], dtype=torch.float64)
    shuttle = torch.as_tensor(rec["shuttle_pos"], dtype=torch.float64).expand_as(cpos)
    lin_vel = torch.as_tensor(np.gradient(rec["cam_pos"], rec["t"], axis=0), dtype=torch.float64)
    if "cam_ang_vel" in rec:
        ang_vel = torch.as_tensor(rec["cam_ang_vel"], dtype=torch.float64)
    else:
        from legged_badminton.perception.geometry import quat_to_matrix
        rot = quat_to_matrix(cquat)
        drot = torch.as_tensor(np.gradient(rot.numpy(), rec["t"], axis=0))
        skew = drot @ rot.transpose(-1, -2)  # [w]x in the map frame
        ang_vel = torch.stack([skew[:, 2, 1] - skew[:, 1, 2], skew[:, 0, 2] - skew[:, 2, 0],
                               skew[:, 1, 0] - skew[:, 0, 1]], -1) / 2
    p_cam = camera.to_camera(shuttle, cpos, cquat)
    dist = torch.linalg.vector_norm(p_cam, dim=-1)
    rate = camera.line_of_sight_rate(shuttle, torch.zeros_like(shuttle), cpos, lin_vel, ang_vel)
    fov = camera.in_fov(p_cam)
    err = torch.as_tensor(rec["measured"], dtype=torch.float64) - shuttle
    del t
    return dist.numpy(), rate.numpy(), fov.numpy(), err.numpy()


@dataclass
class NoiseFitResult:
    coefficients: NoiseModelCoefficients
    n_in_fov: int
    n_detected: int
    det_r2: float
    std_r2: float
    features: dict  # distance, ang_speed, in_fov, detected, abs_err (for plotting)


def fit_noise_model(rec: dict[str, np.ndarray], camera: CameraModel | None = None,
                    std_min: float = 1e-3) -> NoiseFitResult:
    """Least-squares fit of the linear detection-probability and noise-std models.

    * Detection: a linear probability model, ordinary least squares of the 0/1 detection indicator on
      [1, d, w] over the in-FOV records (unbiased for a linear probability that stays inside [0, 1]).
    * Noise: for an isotropic Gaussian with std sigma, E|e_axis| = sigma sqrt(2/pi); so sqrt(pi/2) |e_axis| is
      regressed on [1, d, w], each axis of each detected record being one sample.
    """
    dist, rate, fov, err = calibration_features(rec, camera)
    det = rec["detected"].astype(bool)
    sel = fov & np.isfinite(dist) & np.isfinite(rate)
    if sel.sum() < 10:
        raise CalibrationFileError(f"fit_noise_model: only {int(sel.sum())} records with the shuttle in the FOV; "
                                   "need at least 10")
    x = np.stack([np.ones(sel.sum()), dist[sel], rate[sel]], 1)
    y = det[sel].astype(float)
    det_coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    det_r2 = 1 - np.sum((y - x @ det_coef) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12)
    dsel = sel & det & np.isfinite(err).all(1)
    if dsel.sum() < 10:
        raise CalibrationFileError(f"fit_noise_model: only {int(dsel.sum())} detections in the FOV; need >= 10")
    xs = np.repeat(np.stack([np.ones(dsel.sum()), dist[dsel], rate[dsel]], 1), 3, axis=0)
    ys = math.sqrt(math.pi / 2) * np.abs(err[dsel]).reshape(-1)
    std_coef, *_ = np.linalg.lstsq(xs, ys, rcond=None)
    std_r2 = 1 - np.sum((ys - xs @ std_coef) ** 2) / max(np.sum((ys - ys.mean()) ** 2), 1e-12)
    coeffs = NoiseModelCoefficients(*(float(c) for c in det_coef), *(float(c) for c in std_coef), std_min=std_min)
    feats = {"distance": dist, "ang_speed": rate, "in_fov": fov, "detected": det,
             "abs_err_axis": np.abs(np.nan_to_num(err))}
    return NoiseFitResult(coeffs, int(sel.sum()), int(dsel.sum()), float(det_r2), float(std_r2), feats)


def generate_synthetic_calibration(seed: int = 0, duration: float = 120.0, rate_hz: float = 60.0,
                                   truth: NoiseModelCoefficients = SYNTHETIC_TRUTH,
                                   camera: CameraModel | None = None) -> dict[str, np.ndarray]:
    """A synthetic stand-in for the paper's motion-capture calibration (camera moved around a fixed shuttle).

    The camera orbits the shuttle at a slowly varying distance (1-9 m), aims at it, and adds smooth sinusoidal
    pan/tilt oscillations whose amplitude ramps up and down (0-0.9 rad) so line-of-sight rates of about 0-2.5 rad/s
    are covered and the shuttle sometimes leaves the FOV. Detections and measurements are drawn from ``truth``
    with the same sampler as training (:meth:`PerceptionNoiseModel.sample`).
    """
    camera = camera or CameraModel()
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    k = int(duration * rate_hz)
    t = np.arange(k) / rate_hz
    shuttle = np.array([0.0, 0.0, 1.5])
    # Slow random-phase modulation of distance, orbit angle, height; faster pan/tilt wobble.
    ph = rng.uniform(0, 2 * np.pi, 8)
    dist = 5.0 + 4.0 * np.sin(2 * np.pi * t / 53.0 + ph[0])
    az = 0.6 * np.sin(2 * np.pi * t / 37.0 + ph[1])
    height = 1.2 + 0.4 * np.sin(2 * np.pi * t / 29.0 + ph[2])
    amp = 0.9 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 41.0 + ph[3]))  # 0 .. 0.9 rad (beyond the half FOV)
    pan = amp * np.sin(2 * np.pi * 0.45 * t + ph[4])
    tilt = 0.6 * amp * np.sin(2 * np.pi * 0.3 * t + ph[5])
    cam_pos = np.stack([shuttle[0] - dist * np.cos(az), shuttle[1] - dist * np.sin(az), height], 1)
    # Look-at rotation (optical z toward the shuttle, x right, y down), then pan (about y_opt) and tilt (about x_opt).
    fwd = shuttle - cam_pos
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    right = np.cross(fwd, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right, axis=1, keepdims=True)
    down = np.cross(fwd, right)
    r_look = np.stack([right, down, fwd], axis=2)  # columns are optical axes in the map frame
    cp, sp, ct, st = np.cos(pan), np.sin(pan), np.cos(tilt), np.sin(tilt)
    r_pan = np.zeros((k, 3, 3))
    r_pan[:, 0, 0], r_pan[:, 0, 2], r_pan[:, 1, 1], r_pan[:, 2, 0], r_pan[:, 2, 2] = cp, sp, 1, -sp, cp
    r_tilt = np.zeros((k, 3, 3))
    r_tilt[:, 0, 0], r_tilt[:, 1, 1], r_tilt[:, 1, 2], r_tilt[:, 2, 1], r_tilt[:, 2, 2] = 1, ct, -st, st, ct
    rot = torch.as_tensor(r_look @ r_pan @ r_tilt)
    from legged_badminton.perception.geometry import matrix_to_quat
    cam_quat = matrix_to_quat(rot).numpy()
    drot = np.gradient(rot.numpy(), t, axis=0)
    skew = drot @ np.transpose(rot.numpy(), (0, 2, 1))
    cam_ang_vel = np.stack([skew[:, 2, 1] - skew[:, 1, 2], skew[:, 0, 2] - skew[:, 2, 0],
                            skew[:, 1, 0] - skew[:, 0, 1]], 1) / 2
    rec = {"t": t, "cam_pos": cam_pos, "cam_quat": cam_quat, "cam_ang_vel": cam_ang_vel, "shuttle_pos": shuttle,
           "detected": np.zeros(k, bool), "measured": np.full((k, 3), np.nan)}
    d, w, fov, _ = calibration_features(rec, camera)
    model = PerceptionNoiseModel(truth)
    p_cam = camera.to_camera(torch.as_tensor(shuttle).expand(k, 3), torch.as_tensor(cam_pos),
                             torch.as_tensor(cam_quat))
    detected, meas_cam = model.sample(p_cam, torch.as_tensor(w), gen, in_fov=torch.as_tensor(fov))
    meas = camera.to_world(torch.nan_to_num(meas_cam), torch.as_tensor(cam_pos), torch.as_tensor(cam_quat)).numpy()
    meas[~detected.numpy()] = np.nan
    rec["detected"], rec["measured"] = detected.numpy(), meas
    del d
    return rec


def save_calibration_records(rec: dict[str, np.ndarray], path: str | Path, meta: dict | None = None) -> None:
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **rec, meta=np.array(json.dumps(meta or {})))
    tmp.replace(path)


def plot_noise_fit(result: NoiseFitResult, path: str | Path, truth: NoiseModelCoefficients | None = None) -> None:
    """Fig. 6C-style plot: binned detection rate and error std against distance and angular speed, with the fit."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = result.features
    c = result.coefficients
    sel = f["in_fov"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for col, (key, label) in enumerate([("distance", "distance to shuttle [m]"),
                                        ("ang_speed", "line-of-sight angular speed [rad/s]")]):
        x = f[key][sel]
        other = "ang_speed" if key == "distance" else "distance"
        o_mean = float(np.mean(f[other][sel]))
        edges = np.quantile(x, np.linspace(0, 1, 13))
        # Partial residuals: remove the other regressor's fitted effect so the bins show this one's dependence.
        c_o_det = c.det_angvel if key == "distance" else c.det_dist
        c_o_std = c.std_angvel if key == "distance" else c.std_dist
        o = f[other][sel] - o_mean
        det_adj = f["detected"][sel] - c_o_det * o
        centers, rate, stds = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:]):
            b = (x >= lo) & (x <= hi)
            db = b & f["detected"][sel]
            centers.append(0.5 * (lo + hi))
            rate.append(det_adj[b].mean())
            e = np.sqrt(np.pi / 2) * f["abs_err_axis"][sel][db]  # (k, 3): unbiased std estimate per axis sample
            stds.append((e - c_o_std * o[db][:, None]).mean() if e.size else np.nan)
        xs = np.linspace(x.min(), x.max(), 50)
        d_arg = (xs, o_mean) if key == "distance" else (o_mean, xs)
        axes[0, col].plot(centers, rate, "o", label="data, binned (partial residual)")
        axes[0, col].plot(xs, np.clip(c.det_const + c.det_dist * d_arg[0] + c.det_angvel * d_arg[1], 0, 1), "-",
                          label=f"linear fit ({other} at mean {o_mean:.2f})")
        axes[1, col].plot(centers, stds, "o", label="sqrt(pi/2)|error| per axis, binned (partial residual)")
        axes[1, col].plot(xs, c.std_const + c.std_dist * d_arg[0] + c.std_angvel * d_arg[1], "-", label="linear fit")
        if truth is not None:
            axes[0, col].plot(xs, np.clip(truth.det_const + truth.det_dist * d_arg[0] + truth.det_angvel * d_arg[1],
                                          0, 1), "k:", label="generator truth")
            axes[1, col].plot(xs, truth.std_const + truth.std_dist * d_arg[0] + truth.std_angvel * d_arg[1], "k:",
                              label="generator truth")
        axes[0, col].set_ylabel("detection probability")
        axes[1, col].set_ylabel("position noise std [m]")
        axes[1, col].set_xlabel(label)
        axes[0, col].legend(fontsize=7)
        axes[1, col].legend(fontsize=7)
    fig.suptitle("Perception noise model fit (synthetic calibration set, in-FOV records)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
