"""Deployment: the exported policy with its metadata, run outside the env (docs/playback.md, "Deploy").

``export_policy`` writes ``policy.onnx`` / ``policy.pt`` / ``policy.json``; ``PolicyController`` runs ``policy.onnx``
with onnxruntime from a robot state and the deployment perception pipeline (``examples/deploy_policy.py``).
"""

from legged_badminton.deploy.export import ExportedPolicy, export_policy, read_torchscript_metadata
from legged_badminton.deploy.metadata import FORMAT_VERSION, policy_metadata, read_onnx_metadata
from legged_badminton.deploy.perception import PerceivedCommands, Shot
from legged_badminton.deploy.policy import OnnxPolicy, PolicyController
from legged_badminton.deploy.state import DeploymentState

__all__ = ["ExportedPolicy", "export_policy", "read_torchscript_metadata", "FORMAT_VERSION", "policy_metadata",
           "read_onnx_metadata", "PerceivedCommands", "Shot", "OnnxPolicy", "PolicyController", "DeploymentState"]
