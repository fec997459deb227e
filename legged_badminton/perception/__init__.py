"""Shuttlecock perception shared by training (batched torch, any device) and deployment (single instance).

Conventions: map frame z up (origin at the centre of the robot's half court, x toward the net); quaternions xyzw
(Warp/Newton); camera frame = OpenCV optical frame (x right, y down, z forward). See docs/perception.md.
"""

from legged_badminton.perception.camera import CameraConfig, CameraModel, optical_mount_quat
from legged_badminton.perception.detector import HSVShuttleDetector, HSVThresholds, StereoRig, StereoShuttleDetector
from legged_badminton.perception.ekf import EKFConfig, EKFStepInfo, ShuttleEKF
from legged_badminton.perception.errors import (CalibrationFileError, ImageError, PerceptionConfigError,
                                                PerceptionInputError, PoseError, TimestampError)
from legged_badminton.perception.flight import ShuttleFlightModel
from legged_badminton.perception.interception import (Crossings, Interception, linearized_interception,
                                                      predict_crossings, predict_interception)
from legged_badminton.perception.noise_model import (NoiseModelCoefficients, PerceptionNoiseModel,
                                                     fit_noise_model, generate_synthetic_calibration)
from legged_badminton.perception.pipeline import (InterceptionCommand, PipelineConfig, PipelineResult,
                                                  ShuttlePerceptionPipeline)
from legged_badminton.perception.trajectory_pool import ShuttleTrack, TrajectoryPool, TrajectoryPoolConfig
from legged_badminton.perception.training import PerceptionStep, SimulatedPerception

__all__ = [
    "CameraConfig", "CameraModel", "optical_mount_quat",
    "HSVShuttleDetector", "HSVThresholds", "StereoRig", "StereoShuttleDetector",
    "EKFConfig", "EKFStepInfo", "ShuttleEKF",
    "CalibrationFileError", "ImageError", "PerceptionConfigError", "PerceptionInputError", "PoseError",
    "TimestampError",
    "ShuttleFlightModel",
    "Crossings", "Interception", "linearized_interception", "predict_crossings", "predict_interception",
    "NoiseModelCoefficients", "PerceptionNoiseModel", "fit_noise_model", "generate_synthetic_calibration",
    "InterceptionCommand", "PipelineConfig", "PipelineResult", "ShuttlePerceptionPipeline",
    "ShuttleTrack", "TrajectoryPool", "TrajectoryPoolConfig",
    "PerceptionStep", "SimulatedPerception",
]
