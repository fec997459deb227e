"""benchmarks/np3o_benchmark.py's command line: N-P3O options as JSON, bad ones refused before anything is written."""

from conftest import load_benchmark


def test_np3o_options_parse_as_json_and_a_bad_one_is_refused_before_any_output(tmp_path, capsys):
    bench = load_benchmark("np3o_benchmark")
    args = bench._parser().parse_args(["--kappa-lr", "0.2", "--np3o-option", "cost_control_variate=false",
                                       "--np3o-option", "kappa_max=[1, 2]"])
    assert bench._np3o_options(args) == {"kappa_lr": 0.2, "cost_control_variate": False, "kappa_max": [1, 2]}

    out = tmp_path / "out"
    for bad, why in (("kappa_lr", "expected KEY=VALUE"), ("kappa_lr=fast", "Expecting value")):
        assert bench.main(["--np3o-option", bad, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"error: --np3o-option {bad!r}: ") and why in err and "\n" not in err
    assert not out.exists()
    assert bench.main(["--iterations", "0", "--out", str(out)]) == 2
    assert "--iterations" in capsys.readouterr().err and not out.exists()
