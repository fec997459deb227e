"""Bad-input handling of the recording format and the CLI (exit code 2, one line, no report)."""

import numpy as np
import pytest

from legged_badminton.errors import InputError
from legged_badminton.sysid import recording
from legged_badminton.sysid.__main__ import main

NAMES = ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")


def _rec(T=1200, J=6):
    t = np.arange(T) / 400.0
    q = 0.1 * np.sin(t)[:, None] * np.ones(J)
    return {"t": t, "joint_names": np.array(NAMES[:J]), "q": q, "q_cmd": q.copy(), "robot": np.array("dynaarm"),
            "fixed_base": np.array(True)}


def test_valid_roundtrip(tmp_path):
    d = _rec()
    d["joint_names"] = d["joint_names"][::-1].copy()
    d["q"][:, 0] = 5.0  # column of WRIST_2
    np.savez(tmp_path / "r.npz", **d)
    rec = recording.load(tmp_path / "r.npz", NAMES)
    assert rec.joint_names == NAMES
    assert np.all(rec.q[:, 5] == 5.0)
    recording.save(tmp_path / "s.npz", rec)
    again = recording.load(tmp_path / "s.npz", NAMES)
    assert np.allclose(again.q, rec.q)


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d["q"].__setitem__((5, 2), np.nan), "NaN or inf"),
    (lambda d: d["q_cmd"].__setitem__((7, 1), np.inf), "'q_cmd': contains NaN or inf"),
    (lambda d: d.__setitem__("q", d["q"][:, :5]), "'q': expected shape"),
    (lambda d: d.__setitem__("joint_names", np.array(NAMES[:5] + ("ELBOW",))), "unknown joints ['ELBOW']"),
    (lambda d: d["t"].__setitem__(10, d["t"][9]), "strictly increasing"),
    (lambda d: d.update({k: v[:100] for k, v in d.items() if k in ("t", "q", "q_cmd")}), "too short"),
    (lambda d: d.pop("q_cmd"), "'q_cmd' is missing"),
    (lambda d: d.__setitem__("robot", np.array("anymal_d")), "robot 'anymal_d', expected 'dynaarm'"),
    (lambda d: d.__setitem__("kp", np.ones(3)), "'kp': expected shape"),
])
def test_bad_input(tmp_path, mutate, needle):
    d = _rec()
    mutate(d)
    np.savez(tmp_path / "r.npz", **d)
    with pytest.raises(InputError, match=None) as ei:
        recording.load(tmp_path / "r.npz", NAMES, robot="dynaarm")
    assert needle in str(ei.value)
    assert str(tmp_path / "r.npz") in str(ei.value)


@pytest.mark.parametrize("mutate", [lambda d: d["q"].__setitem__((3, 3), np.nan), lambda d: d.pop("q_cmd"),
                                    lambda d: d.__setitem__("robot", np.array("other"))])
def test_cli_bad_input_exit2_no_report(tmp_path, capsys, mutate):
    d = _rec()
    mutate(d)
    np.savez(tmp_path / "r.npz", **d)
    out = tmp_path / "report"
    rc = main(["diagnose", "--real", str(tmp_path / "r.npz"), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("error: ")
    assert not out.exists()


def test_cli_missing_file_and_unknown_robot(tmp_path, capsys):
    assert main(["diagnose", "--real", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    np.savez(tmp_path / "r.npz", **_rec())
    assert main(["diagnose", "--real", str(tmp_path / "r.npz"), "--robot", "r2d2", "--out", str(tmp_path / "o")]) == 2
    assert "unknown robot 'r2d2'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value,fixed", [(np.array(True), True), (np.array(1), True), (np.array("true"), True),
                                         (np.array("True"), True), (np.array(b"1"), True), (np.array(1.0), True)])
def test_fixed_base_true_spellings_load(tmp_path, value, fixed):
    d = _rec()
    d["fixed_base"] = value
    np.savez(tmp_path / "r.npz", **d)
    assert recording.load(tmp_path / "r.npz", NAMES).fixed_base is fixed


@pytest.mark.parametrize("value,needle", [
    (np.array(False), "expected True (the tool replays a fixed-base arm)"),
    (np.array("False"), "expected True (the tool replays a fixed-base arm)"),  # bool(np.array('False')) is True
    (np.array("false"), "expected True (the tool replays a fixed-base arm)"),
    (np.array(0), "expected True (the tool replays a fixed-base arm)"),
    (np.array("yes"), "expected True/False (or 1/0, 'true'/'false'), got 'yes'"),
    (np.array(2), "expected True/False (or 1/0, 'true'/'false'), got 2"),
    (np.array([True, True]), "expected a scalar bool, got shape (2,)"),
])
def test_fixed_base_parsed_strictly(tmp_path, value, needle):
    d = _rec()
    d["fixed_base"] = value
    np.savez(tmp_path / "r.npz", **d)
    with pytest.raises(InputError) as ei:
        recording.load(tmp_path / "r.npz", NAMES)
    msg = str(ei.value)
    assert needle in msg and "'fixed_base'" in msg and str(tmp_path / "r.npz") in msg
