"""Multi-GPU training under torchrun: the ranks, their devices and the process group.

``torchrun --nproc_per_node=N legged_badminton/train.py --task=T --distributed`` starts N processes with
``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT`` set. Each rank builds its own env on
``cuda:LOCAL_RANK`` (or, for tests, every rank on the CPU with the gloo backend), seeds it with ``seed + RANK``, and
rsl-rl averages gradients and observation-normalizer statistics over the ranks (N-P3O also pools its cost
statistics, so kappa and the constraint's violation term are the same everywhere). Rank 0 alone writes the run
directory, TensorBoard and checkpoints; every rank loads the checkpoint it resumes from.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from legged_badminton.errors import ConfigError

TORCHRUN_VARS = ("WORLD_SIZE", "RANK", "LOCAL_RANK")


@dataclass(frozen=True)
class World:
    size: int = 1
    rank: int = 0
    local_rank: int = 0

    @property
    def is_distributed(self) -> bool:
        return self.size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def _env_int(name: str) -> int | None:
    text = os.environ.get(name)
    if text is None or text == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"environment variable {name}: expected an integer, got {text!r}") from None


def world_from_env(distributed: bool) -> World:
    """The world torchrun describes. ``distributed`` (the ``--distributed`` flag) requires torchrun's variables;
    without the flag, torchrun's WORLD_SIZE > 1 still means distributed (rsl-rl would infer it anyway)."""
    size, rank, local = (_env_int(v) for v in TORCHRUN_VARS)
    if size is None:
        if distributed:
            raise ConfigError("--distributed: WORLD_SIZE, RANK and LOCAL_RANK are not set; launch with "
                              "torchrun --nproc_per_node=N legged_badminton/train.py --task=... --distributed")
        return World()
    rank = 0 if rank is None else rank
    local = rank if local is None else local
    if size < 1 or not (0 <= rank < size) or not (0 <= local < size):
        raise ConfigError(f"torchrun variables: expected 0 <= RANK, LOCAL_RANK < WORLD_SIZE, got WORLD_SIZE={size} "
                          f"RANK={rank} LOCAL_RANK={local}")
    return World(size, rank, local)


def rank_device(requested: str | None, world: World) -> str | None:
    """``cuda:LOCAL_RANK`` for a CUDA (or default) device, ``cpu`` for the CPU (gloo); None when not distributed."""
    if not world.is_distributed:
        return None
    if requested == "cpu":
        return "cpu"
    if requested not in (None, "cuda", f"cuda:{world.local_rank}"):
        raise ConfigError(f"--device {requested}: with --distributed every rank uses cuda:LOCAL_RANK; "
                          f"pass --device cuda (or cpu)")
    if not torch.cuda.is_available():
        raise ConfigError("--distributed: CUDA is not available on this machine (use --device cpu for gloo ranks)")
    if world.local_rank >= torch.cuda.device_count():
        raise ConfigError(f"--distributed: LOCAL_RANK {world.local_rank} but only {torch.cuda.device_count()} GPU(s)")
    return f"cuda:{world.local_rank}"


def init_process_group(world: World, device: str) -> None:
    """Join the group (NCCL on CUDA, gloo on the CPU); a no-op when not distributed or already joined."""
    if not world.is_distributed or dist.is_initialized():
        return
    if device.startswith("cuda"):
        torch.cuda.set_device(int(device.split(":")[1]))
    dist.init_process_group(backend="nccl" if device.startswith("cuda") else "gloo", rank=world.rank,
                            world_size=world.size)


def broadcast_object(obj, world: World):
    """Rank 0's ``obj`` on every rank (pickled; for small things like a checkpoint path or an error message)."""
    if not world.is_distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def any_rank(flag: bool, world: World, device: str) -> bool:
    """True on every rank if ``flag`` is true on any (e.g. a stop signal that reached one rank first)."""
    if not world.is_distributed:
        return flag
    t = torch.tensor([1 if flag else 0], device=device, dtype=torch.int32)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return bool(t.item())


def shutdown(world: World) -> None:
    if world.is_distributed and dist.is_initialized():
        dist.destroy_process_group()
