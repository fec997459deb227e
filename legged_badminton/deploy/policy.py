"""The exported policy on the robot: onnxruntime on ``policy.onnx``, fed and read through its metadata.

    controller = PolicyController("policy.onnx")              # metadata, kinematics, observation, perception
    controller.set_robot_state(base_pos, base_quat, v_base, w_base, q, qd)   # each control step (state estimate)
    controller.perceive(t_now, results)                         # this step's pipeline results (if perceiving)
    targets = controller.step()                                 # joint position targets for the PD drives
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_badminton.deploy.kinematics import SiteKinematics
from legged_badminton.deploy.metadata import read_onnx_metadata
from legged_badminton.deploy.observations import ObservationBuilder
from legged_badminton.deploy.perception import PerceivedCommands, Shot
from legged_badminton.deploy.state import DeploymentState
from legged_badminton.errors import InputError


class OnnxPolicy:
    """``policy.onnx`` in an onnxruntime session; ``meta`` is its metadata."""

    def __init__(self, path: str | Path):
        import onnxruntime as ort

        self.meta = read_onnx_metadata(path)
        self.session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        io = self.meta["io"]
        self.input_name, self.output_name = io["input"]["name"], io["output"]["name"]
        self.obs_dim = io["input"]["shape"][1]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        if obs.shape[1] != self.obs_dim:
            raise InputError(f"policy: expected {self.obs_dim} observation values, got {obs.shape[1]}")
        return self.session.run([self.output_name], {self.input_name: obs})[0]


class PolicyController:
    """A policy running on one robot, outside the env: robot state and perception in, joint targets out."""

    def __init__(self, onnx_path: str | Path, mjcf: str | Path | None = None, shot: Shot | None = None):
        self.policy = OnnxPolicy(onnx_path)
        self.meta = self.policy.meta
        self.state = DeploymentState(self.meta, SiteKinematics(self.meta, mjcf))
        self.observation = ObservationBuilder(self.meta)
        if self.observation.dim != self.policy.obs_dim:
            raise InputError(f"policy: metadata observation {self.observation.dim} != graph input {self.policy.obs_dim}")
        self.commands = None
        kinds = self.meta.get("commands", {})
        if "SwingCommand" in kinds.values():
            swing = next(n for n, k in kinds.items() if k == "SwingCommand")
            shuttle = next((n for n, k in kinds.items() if k == "ShuttleCommand"), "shuttle")
            hold = self.meta.get("perception", {}).get("pipeline", {}).get("hold_s", 2.0)
            self.commands = PerceivedCommands(self.state, hold, swing=swing, shuttle=shuttle)
            self.shot = shot or Shot.middle(self.meta, swing)

    @property
    def dt(self) -> float:
        return float(self.meta["control"]["dt"])

    def set_robot_state(self, *args, **kwargs) -> None:
        """See :meth:`DeploymentState.set_robot_state`."""
        self.state.set_robot_state(*args, **kwargs)

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The camera's optical-frame pose (court frame) from the last robot state: what the pipeline is given."""
        import torch

        from legged_badminton.utils.math import quat_mul

        q_opt = torch.tensor(self.meta["perception"]["camera"]["optical_in_site_quat"])[None]
        quat = quat_mul(self.state.camera_quat_w, q_opt)
        return self.state.camera_pos_w[0].double().numpy(), quat[0].double().numpy()

    def perceive(self, t_now: float, results=()) -> None:
        """This control step's pipeline results ``(PipelineResult, cam_pos, cam_quat)`` (see PerceivedCommands)."""
        if self.commands is None:
            raise InputError("policy: this task has no swing command to perceive")
        self.commands.update(t_now, self.shot, results)

    def step(self) -> np.ndarray:
        """Observation -> action -> joint position targets (A,) [rad]; the action becomes the next last_action."""
        action = self.policy(self.observation(self.state))
        self.state.record_action(action)
        return self.state.joint_targets()
