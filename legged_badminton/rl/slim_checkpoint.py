"""Evaluation-only ("slim") checkpoints: an rsl-rl checkpoint without its optimizer state, for policies that are
committed to be played and evaluated but never resumed (the paper's baselines beside the main policy).

    python -m legged_badminton.rl.slim_checkpoint IN.pt OUT.pt

OUT is IN's dict less ``optimizer_state_dict`` (and ``rnd_optimizer_state_dict``; Adam's moments are two thirds of
a full file), with ``infos["evaluation_only"] = True``. Everything else stays: actor, critic and cost critic with
the observation normalizers inside their state dicts, ``np3o_state``, ``entropy_coef``, ``iter``, ``infos``. Play,
evaluate and the suite load it like the full file; ``train.py --resume`` refuses it (``utils/checkpoint.py``).
OUT is written atomically; IN is left as it is.
"""

from __future__ import annotations

import sys
from pathlib import Path

from legged_badminton.errors import ConfigError
from legged_badminton.utils.atomic import atomic_torch_save, check_output_file
from legged_badminton.utils.checkpoint import EVALUATION_ONLY, OPTIMIZER_KEYS, read_checkpoint


def slim(ckpt: dict) -> dict:
    """A new checkpoint dict: ``ckpt`` without optimizer state, marked evaluation-only (``ckpt`` is not changed)."""
    out = {k: v for k, v in ckpt.items() if k not in OPTIMIZER_KEYS}
    infos = ckpt.get("infos") if isinstance(ckpt.get("infos"), dict) else {}
    out["infos"] = {**infos, EVALUATION_ONLY: True}
    return out


def write_slim(src: str | Path, dst: str | Path) -> tuple[int, int]:
    """Read and check checkpoint ``src``, write its slim copy to ``dst`` atomically; (bytes of src, bytes of dst).

    Raises CheckpointError (unreadable or incomplete ``src``) or ConfigError (``dst`` not writable, or ``src``)."""
    src, dst = Path(src), Path(dst)
    check_output_file(dst, "OUT")
    if dst.exists() and src.exists() and dst.resolve() == src.resolve():
        raise ConfigError(f"OUT {dst}: is IN; write the slim copy to another file (IN keeps the optimizer state)")
    ckpt = read_checkpoint(src)
    atomic_torch_save(slim(ckpt), dst)
    return src.stat().st_size, dst.stat().st_size


def _mb(n: int) -> str:
    return f"{n / 1e6:.2f} MB"


def main(argv=None) -> tuple[int, int]:
    from legged_badminton.utils.cli import Parser

    p = Parser(prog="python -m legged_badminton.rl.slim_checkpoint",
               description="Write an evaluation-only copy of a checkpoint: no optimizer state, so about a third of "
                           "the size; it plays and evaluates like the original but cannot resume training.")
    p.add_argument("src", metavar="IN", help="the checkpoint (model_<N>.pt) to slim")
    p.add_argument("dst", metavar="OUT", help="where to write the evaluation-only copy (atomically)")
    args = p.parse_args(argv)
    before, after = write_slim(args.src, args.dst)
    print(f"{args.src}: {_mb(before)} -> {args.dst}: {_mb(after)} (evaluation-only, optimizer state dropped)")
    return before, after


def cli(argv=None) -> int:
    from legged_badminton.utils.cli import run_cli

    return run_cli(main, argv)


if __name__ == "__main__":
    sys.exit(cli())
