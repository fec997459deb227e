"""Export a trained policy as a deployable artefact: ``policy.onnx`` (one self-contained file with its metadata),
``policy.pt`` (TorchScript, the same metadata as the extra file ``metadata.json``) and ``policy.json``.

rsl-rl's exporters write the graphs (the MLP with its observation normalizer, deterministic output); this module adds
what a deployment needs to feed the graph and use its output (``legged_badminton.deploy.metadata``). torch's ONNX
exporter may put the weights in a side file (``policy.onnx.data``); they are folded back into the model, so that one
file is the policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from legged_badminton.deploy.metadata import ONNX_KEY, policy_metadata, to_json
from legged_badminton.errors import InputError


@dataclass
class ExportedPolicy:
    onnx: Path
    torchscript: Path
    metadata: Path
    meta: dict


def export_policy(runner, env, out_dir: str | Path, task: str | None = None,
                  checkpoint: str | Path | None = None) -> ExportedPolicy:
    """Export ``runner``'s policy (an rsl-rl OnPolicyRunner) trained on ``env`` (a built LeggedEnv) to ``out_dir``."""
    import onnx

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = policy_metadata(env, task=task, checkpoint=checkpoint)
    doc = to_json(meta)

    onnx_path = out / "policy.onnx"
    for stale in (onnx_path, out / "policy.onnx.data"):
        stale.unlink(missing_ok=True)
    runner.export_policy_to_onnx(str(out), onnx_path.name)
    model = onnx.load(str(onnx_path))  # loads a side file of weights too, if the exporter wrote one
    _check_io(model, meta)
    del model.metadata_props[:]
    model.metadata_props.add(key=ONNX_KEY, value=doc)
    onnx.save_model(model, str(onnx_path), save_as_external_data=False)
    for side in out.glob("policy.onnx.data"):
        side.unlink()
    onnx.checker.check_model(str(onnx_path))

    pt_path = out / "policy.pt"
    runner.export_policy_to_jit(str(out), pt_path.name)
    torch.jit.save(torch.jit.load(str(pt_path)), str(pt_path), _extra_files={"metadata.json": doc})

    json_path = out / "policy.json"
    json_path.write_text(doc)
    return ExportedPolicy(onnx_path, pt_path, json_path, meta)


def _check_io(model, meta: dict) -> None:
    """The graph's input and output widths are the metadata's (a policy of another task would not be)."""

    def width(v):
        return v.type.tensor_type.shape.dim[-1].dim_value

    got_in, got_out = width(model.graph.input[0]), width(model.graph.output[0])
    want_in, want_out = meta["io"]["input"]["shape"][1], meta["io"]["output"]["shape"][1]
    if (got_in, got_out) != (want_in, want_out):
        raise InputError(f"export: the policy maps {got_in} -> {got_out} values, the env's observation and action "
                         f"are {want_in} -> {want_out}")
    meta["io"]["input"]["name"], meta["io"]["output"]["name"] = model.graph.input[0].name, model.graph.output[0].name


def read_torchscript_metadata(path: str | Path) -> dict:
    import json

    extra = {"metadata.json": ""}
    torch.jit.load(str(path), _extra_files=extra)
    if not extra["metadata.json"]:
        raise InputError(f"policy: {path} has no metadata.json (export it with legged_badminton.deploy)")
    return json.loads(extra["metadata.json"])
