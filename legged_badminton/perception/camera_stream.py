"""Camera frames at the camera's rate, delivered to the filter after the perception latency (batched, mask-based).

The paper's camera runs at 60 fps, the policy at 100 Hz, and a measurement is available 60-160 ms after the shutter
(section "Perception deployment"). Per env, frame k is taken at ``phase + k / fps`` (a random phase per episode) and
delivered at its shutter time + the env's latency; frames are delivered in order, at most one per control step
(the frame period 1/60 s is longer than the control step 0.01 s and the latency is constant within an episode).
The deployment pipeline fuses each measurement at its *shutter* time and propagates the estimate to "now"; the
training env does the same with what this stream delivers (see ``perception/training.py``).

Frames wait in a ring buffer of ``depth`` slots (enough for the longest latency), indexed by frame number, with
whatever the caller records at the shutter (measurement, flags, the true shuttle state for the linearised
interception). Everything is a fixed-shape tensor operation selected by masks: no host reads, compile-friendly, and
the stream's tensors are updated in place (CUDA graphs keep addresses: envs/base/compile.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from legged_badminton.perception.errors import PerceptionConfigError


@dataclass(frozen=True)
class CameraStreamConfig:
    fps: float = 60.0  # paper
    latency: tuple[float, float] = (0.06, 0.16)  # shutter -> measurement available [s], per episode (paper: 60-160 ms)

    def validate(self, control_dt: float) -> None:
        if not self.fps > 0:
            raise PerceptionConfigError(f"CameraStreamConfig.fps: expected > 0, got {self.fps}")
        if 1.0 / self.fps < control_dt:
            raise PerceptionConfigError(f"CameraStreamConfig.fps: at most one frame per control step is modelled; "
                                        f"expected fps <= {1.0 / control_dt:g}, got {self.fps}")
        lo, hi = self.latency
        if not 0.0 <= lo <= hi:
            raise PerceptionConfigError(f"CameraStreamConfig.latency: expected 0 <= low <= high [s], got {self.latency}")

    def depth(self) -> int:
        """Ring-buffer slots: frames shuttered but not yet delivered, plus one."""
        return int(math.ceil(self.latency[1] * self.fps)) + 2


class CameraStream:
    """Per-env frame clock and delay line. Field buffers are declared by :meth:`add_field` (name, trailing shape)."""

    def __init__(self, num_envs: int, control_dt: float, config: CameraStreamConfig | None = None,
                 device: str | torch.device = "cpu"):
        self.config = config or CameraStreamConfig()
        self.config.validate(control_dt)
        self.num_envs, self.device, self.dt = num_envs, torch.device(device), control_dt
        self.depth = self.config.depth()
        n, d = num_envs, self.depth
        self.phase = torch.zeros(n, device=self.device)
        self.latency = torch.zeros(n, device=self.device)
        self.next_frame = torch.zeros(n, dtype=torch.long, device=self.device)  # number of the next frame to shutter
        self.next_delivery = torch.zeros(n, dtype=torch.long, device=self.device)  # number of the next to deliver
        self.t_shutter = torch.zeros(n, d, device=self.device)
        self.fields: dict[str, torch.Tensor] = {}
        self._rows = torch.arange(n, device=self.device)

    def add_field(self, name: str, shape: tuple[int, ...] = (), dtype: torch.dtype = torch.float32) -> None:
        self.fields[name] = torch.zeros(self.num_envs, self.depth, *shape, dtype=dtype, device=self.device)

    def reset(self, mask: torch.Tensor, u: torch.Tensor) -> None:
        """New episode (clock at 0) where ``mask``: random phase and latency from ``u`` (N, 2) U[0, 1)."""
        lo, hi = self.config.latency
        self.phase.copy_(torch.where(mask, u[:, 0] / self.config.fps, self.phase))
        self.latency.copy_(torch.where(mask, lo + (hi - lo) * u[:, 1], self.latency))
        self.next_frame.masked_fill_(mask, 0)
        self.next_delivery.masked_fill_(mask, 0)

    def frame_time(self, k: torch.Tensor) -> torch.Tensor:
        return self.phase + k.float() / self.config.fps

    def shutter(self, t_now: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mask, shutter time) of the frame taken during the control step that ends at ``t_now`` (N,)."""
        t = self.frame_time(self.next_frame)
        return t <= t_now, t

    def record(self, mask: torch.Tensor, t_shutter: torch.Tensor, **values: torch.Tensor) -> None:
        """Store the frame of :meth:`shutter` where ``mask`` (its fields by name) and advance the frame counter."""
        slot = self.next_frame % self.depth
        self._write(self.t_shutter, slot, mask, t_shutter)
        for name, v in values.items():
            self._write(self.fields[name], slot, mask, v)
        self.next_frame.add_(mask.long())

    def deliver(self, t_now: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """The oldest frame whose measurement is available at ``t_now``: (mask, shutter time, fields), and the
        delivery counter advances where delivered."""
        k = self.next_delivery
        slot = k % self.depth
        t = self.t_shutter[self._rows, slot]
        due = (k < self.next_frame) & (t + self.latency <= t_now)
        out = {name: buf[self._rows, slot] for name, buf in self.fields.items()}
        self.next_delivery.add_(due.long())
        return due, t, out

    def _write(self, buf: torch.Tensor, slot: torch.Tensor, mask: torch.Tensor, value: torch.Tensor) -> None:
        """``value`` into the ``slot`` column of ``buf`` where ``mask``, in place."""
        sel = torch.nn.functional.one_hot(slot, self.depth).bool() & mask[:, None]  # (N, depth)
        sel = sel.view(*sel.shape, *([1] * (buf.dim() - 2)))
        buf.copy_(torch.where(sel, value.unsqueeze(1).to(buf.dtype), buf))
