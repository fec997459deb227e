"""benchmarks/gpu_stage.sh: the staging cut into pieces that fit beside the tree, and put back together."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "gpu_stage.sh"

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _run(args, cwd, env, check=True):
    return subprocess.run(["bash", str(SCRIPT), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          check=check, timeout=120)


def test_pieces_fit_beside_the_tree_and_install_in_order(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "tracked.bin").write_bytes(os.urandom(3 * 2**20))  # a 3 MiB tree
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    (repo / ".git" / "info" / "exclude").write_text("/.gpu/\n")
    stage = tmp_path / "stage"
    payload = os.urandom(9 * 2**20)
    for part in ("a", "b"):
        d = repo / ".gpu" / part
        d.mkdir(parents=True)
        (d / f"data.{part}").write_bytes(payload[: 5 * 2**20] if part == "a" else payload[5 * 2**20:])
        # gpu-wheels' unpack steps, recorded: a before b, from the bundle's own layout
        (d / "unpack.sh").write_text(f'cat "$(dirname "$0")/data.{part}" >> "$GPU_STAGE/joined"; '
                                     f'echo {part} >> "$GPU_STAGE/order"\n')
    env = {**os.environ, "GPU_STAGE": str(stage), "GPU_SHIP_LIMIT_MIB": "8", "GPU_SHIP_MARGIN_MIB": "1"}

    out = _run(["split"], repo, env).stdout
    pieces = sorted((repo / ".gpu" / "s").iterdir())
    assert len(pieces) >= 3 and f"{len(pieces)} calls" in out
    for p in pieces:  # every call's shipment: the tree (3 MiB) + one piece, under the 8 MiB limit
        size = sum(f.stat().st_size for f in p.iterdir())
        assert 3 * 2**20 + size <= 8 * 2**20

    for i, p in enumerate(pieces):
        res = _run(["receive", str(p.relative_to(repo))], repo, env)
        assert f"{i + 1} of {len(pieces)}" in res.stdout
        assert (stage / "order").exists() == (i == len(pieces) - 1)  # installs with the last piece only
    assert (stage / "order").read_text().split() == ["a", "b"]
    assert (stage / "joined").read_bytes() == payload
    assert not (stage / "pieces").exists() and not (stage / "bundle").exists()


def test_split_without_a_packed_staging_is_a_one_line_error(tmp_path):
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    res = _run(["split"], tmp_path, dict(os.environ), check=False)
    assert res.returncode == 2 and "gpu-wheels pack" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    res = _run(["receive", ".gpu/s/00"], tmp_path, dict(os.environ), check=False)
    assert res.returncode == 2 and "not carried" in res.stderr
