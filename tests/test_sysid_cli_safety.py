"""Reliability of the sysid CLI (issue 16): outputs checked before any computation, nothing deleted or
half-written, every bad input one line on stderr and exit 2, messages that name the real problem."""

import json
import os

import numpy as np
import pytest

from legged_badminton.sysid import diagnose as dg
from legged_badminton.sysid import outputs, recording
from legged_badminton.sysid.__main__ import main
from legged_badminton.sysid.errors import OutputPathError, RecordingError

NAMES = ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")


def _rec(T=1200):
    t = np.arange(T) / 400.0
    q = 0.1 * np.sin(t)[:, None] * np.ones(6)
    return {"t": t, "joint_names": np.array(NAMES), "q": q, "q_cmd": q.copy(), "robot": np.array("dynaarm"),
            "fixed_base": np.array(True)}


@pytest.fixture
def no_compute(monkeypatch):
    """Any diagnosis started means the output check came too late."""
    def boom(*a, **k):
        raise AssertionError("diagnose ran before the output path was checked")
    monkeypatch.setattr(dg, "diagnose", boom)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def _tree(d):
    return sorted((str(p.relative_to(d)), p.stat().st_size) for p in d.rglob("*"))


def test_diagnose_refuses_a_foreign_directory_and_deletes_nothing(tmp_path, capsys, no_compute):
    d = tmp_path / "data"
    d.mkdir()
    np.savez(d / "real.npz", **_rec())
    (d / "notes.txt").write_text("keep me")
    (d / "sub").mkdir()
    (d / "sub" / "x.bin").write_bytes(b"\0" * 10)
    before = _tree(d)
    assert main(["diagnose", "--real", str(d / "real.npz"), "--out", str(d)]) == 2
    line = _one_error_line(capsys)
    assert "not empty" in line and str(d) in line
    assert _tree(d) == before


def test_diagnose_out_onto_a_file_or_unwritable_place_fails_before_computing(tmp_path, capsys, no_compute):
    np.savez(tmp_path / "real.npz", **_rec())
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["diagnose", "--real", str(tmp_path / "real.npz"), "--out", str(f)]) == 2
    assert "is a file" in _one_error_line(capsys)
    assert f.read_text() == "x"
    assert main(["diagnose", "--real", str(tmp_path / "real.npz"), "--out", str(f / "rep")]) == 2
    assert "is a file, not a directory" in _one_error_line(capsys)
    # /proc refuses new entries even to root (a chmod'ed directory would not stop root)
    assert main(["diagnose", "--real", str(tmp_path / "real.npz"), "--out", "/proc/sysid-report"]) == 2
    assert "cannot write" in _one_error_line(capsys)


def test_own_report_directory_is_accepted_and_output_dir_cleans_up_on_failure(tmp_path):
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "report.json").write_text(json.dumps({"tool": outputs.TOOL}))
    assert outputs.check_dir(rep, "report") == rep
    # a failure while staging leaves neither staged files nor the directory it created
    new = tmp_path / "new" / "rep"
    with pytest.raises(RuntimeError):
        with outputs.OutputDir(new, "report") as out:
            out.put("report.json", "{}")
            raise RuntimeError("plot failed")
    assert not (tmp_path / "new").exists()
    # in an existing directory: staged files go, the old files stay untouched
    with pytest.raises(RuntimeError):
        with outputs.OutputDir(rep, "report") as out:
            out.put("report.md", "half")
            raise RuntimeError("x")
    assert sorted(p.name for p in rep.iterdir()) == ["report.json"]


def test_excite_out_existing_directory_one_line_no_temp_file(tmp_path, capsys):
    d = tmp_path / "cmds"
    d.mkdir()
    assert main(["excite", "--out", str(d), "--duration", "6"]) == 2
    assert "is a directory" in _one_error_line(capsys)
    assert list(tmp_path.rglob("*tmp*")) == [] and list(d.iterdir()) == []
    assert main(["excite", "--out", str(tmp_path / "c.npz"), "--duration", "3"]) == 2
    assert "excite --duration" in _one_error_line(capsys)
    assert main(["excite", "--out", str(tmp_path / "c.npz"), "--duration", "6"]) == 0
    assert recording.load.__module__  # the command file is a readable archive without q
    with np.load(tmp_path / "c.npz") as z:
        assert "q_cmd" in z.files and "q" not in z.files
    assert [p.name for p in tmp_path.iterdir() if p.name != "cmds"] == ["c.npz"]


@pytest.mark.parametrize("args,needle", [
    (["--null-share", "5"], "--null-share"),
    (["--pair-share", "-0.1"], "--pair-share"),
    (["--null-share", "0.7", "--pair-share", "0.6"], "<= 1"),
    (["--duration", "3"], "conceal --duration"),
    (["--cases", "0"], "conceal --cases"),
])
def test_conceal_bad_arguments(tmp_path, capsys, args, needle):
    out = tmp_path / "cs"
    argv = ["conceal", "--cases", "2", "--out", str(out)] + args
    assert main(argv) == 2
    assert needle in _one_error_line(capsys)
    assert not out.exists()


def test_conceal_refuses_a_foreign_directory(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("x")
    assert main(["conceal", "--cases", "1", "--out", str(tmp_path), "--duration", "6"]) == 2
    assert "not empty" in _one_error_line(capsys)
    assert [p.name for p in tmp_path.iterdir()] == ["mine.txt"]


def test_benchmark_without_answers_fails_at_once(tmp_path, capsys, no_compute):
    (tmp_path / "cases").mkdir()
    np.savez(tmp_path / "cases" / "case000.npz", **_rec())
    assert main(["benchmark", str(tmp_path)]) == 2
    assert "answers" in _one_error_line(capsys)
    assert not (tmp_path / "reports").exists()


def test_recording_messages_name_the_real_problem(tmp_path):
    d = _rec()
    d["t"] = d["t"][::-1].copy()  # reversed: not "too short over -3 s"
    np.savez(tmp_path / "rev.npz", **d)
    with pytest.raises(RecordingError, match="strictly increasing"):
        recording.load(tmp_path / "rev.npz", NAMES)
    d = _rec()
    d["t"] = d["t"] * 1000.0  # milliseconds
    np.savez(tmp_path / "ms.npz", **d)
    with pytest.raises(RecordingError, match="milliseconds"):
        recording.load(tmp_path / "ms.npz", NAMES)
    (tmp_path / "adir.npz").mkdir()
    with pytest.raises(RecordingError, match="is a directory"):
        recording.load(tmp_path / "adir.npz", NAMES)
    (tmp_path / "text.npz").write_text("t,q\n0,1\n")
    with pytest.raises(RecordingError, match="expected a .npz archive") as ei:
        recording.load(tmp_path / "text.npz", NAMES)
    assert "pickle" not in str(ei.value)


def test_output_checks_reject_directories_and_files_in_the_way(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="is a directory"):
        outputs.check_file(tmp_path)
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        outputs.check_file(tmp_path / "f" / "x.npz")
    outputs.write_file(tmp_path / "a" / "b.npz", {"x": np.arange(3)})
    with np.load(tmp_path / "a" / "b.npz") as z:
        assert z["x"].tolist() == [0, 1, 2]
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["b.npz"]
    assert not any(n.startswith(outputs.TMP_PREFIX) for n in os.listdir(tmp_path))
