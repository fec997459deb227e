"""The policy's observation from its metadata: the training env's own term functions, in order, scaled and clipped.

Each term of ``meta["observation"]["terms"]`` names its function (``module:name``) and parameters; the function is
imported and called on the deployment state (:class:`~legged_badminton.deploy.state.DeploymentState`), as the env
calls it on itself, then scaled and clipped as the env does (``LeggedEnv._observation_groups``; the training noise is
not applied). Nothing of the observation math is written twice.
"""

from __future__ import annotations

import numpy as np
import torch

from legged_badminton.deploy.metadata import as_tensor_params, resolve_function
from legged_badminton.errors import InputError


class ObservationBuilder:
    def __init__(self, meta: dict):
        self.dim = int(meta["observation"]["dim"])
        self.terms = [(t["name"], resolve_function(t["func"]), as_tensor_params(t["params"]), float(t["scale"]),
                       t["clip"], int(t["dim"])) for t in meta["observation"]["terms"]]

    def terms_of(self, state) -> dict[str, torch.Tensor]:
        """Each term's rows (1, dim), scaled and clipped."""
        out = {}
        for name, func, params, scale, clip, dim in self.terms:
            x = func(state, **params) * scale
            if clip is not None:
                x = torch.clamp(x, -clip, clip)
            x = x.reshape(1, -1).float()
            if x.shape[1] != dim:
                raise InputError(f"observation term {name!r}: {x.shape[1]} values, the policy expects {dim}")
            out[name] = x
        return out

    def __call__(self, state) -> np.ndarray:
        """(1, dim) float32: the policy's input."""
        obs = torch.cat(list(self.terms_of(state).values()), dim=-1)
        if not torch.isfinite(obs).all():
            bad = [n for n, x in self.terms_of(state).items() if not torch.isfinite(x).all()]
            raise InputError(f"observation: non-finite values in {bad}")
        return obs.numpy()
