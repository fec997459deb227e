"""sysid CLI flags: snake_case (canonical, as train.py/play.py) and kebab-case (the old spellings) both parse to
the same value; help lists the snake_case spelling; bad values are one line and exit 2 (parser only, fast)."""

import pytest

from legged_badminton.sysid.__main__ import _parser

BASE = {"diagnose": ["--real", "r.npz", "--out", "o"], "excite": ["--out", "c.npz"],
        "conceal": ["--cases", "2", "--out", "d"], "benchmark": ["d"], "baseline": ["d"]}
CASES = [("diagnose", "top_k", "2", 2), ("diagnose", "polish_iters", "0", 0), ("diagnose", "export_config", "x.json",
                                                                              "x.json"),
         ("conceal", "null_share", "0.3", 0.3), ("conceal", "pair_share", "0.1", 0.1), ("excite", "seed", "7", 7)]


@pytest.mark.parametrize("cmd,dest,text,value", CASES, ids=[c[1] for c in CASES])
def test_snake_and_kebab_spellings_parse_alike(cmd, dest, text, value):
    for spelling in ("--" + dest, "--" + dest.replace("_", "-")):
        a = _parser().parse_args([cmd, *BASE[cmd], spelling, text])
        assert getattr(a, dest) == value, spelling


def test_every_option_has_both_spellings_and_help_lists_snake_case(capsys):
    subs = _parser()._subparsers._group_actions[0].choices
    assert set(subs) == set(BASE)
    n = 0
    for name, sp in subs.items():
        for act in sp._actions:
            long = [o for o in act.option_strings if o.startswith("--") and o != "--help"]
            if not long or "_" not in act.dest:
                continue
            assert long == ["--" + act.dest, "--" + act.dest.replace("_", "-")], (name, long)
            n += 1
    assert n >= 5  # top_k, polish_iters, export_config, null_share, pair_share
    with pytest.raises(SystemExit):
        _parser().parse_args(["diagnose", "--help"])
    out = capsys.readouterr().out
    assert "--top_k" in out and "--export_config" in out and "--top-k" not in out


def test_bad_flag_values_are_one_line_exit_2(capsys):
    for argv in (["excite", "--out", "c.npz", "--seed", "-1"], ["diagnose", "--real", "r", "--out", "o", "--top-k", "x"],
                 ["diagnose", "--real", "r"]):
        with pytest.raises(SystemExit) as ei:
            _parser().parse_args(argv)
        assert ei.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err and "error:" in err[-1] and "--top_k/--top-k" not in err[-1]
