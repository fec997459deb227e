"""End-to-end: a short concealed recording with one strong hidden effect through the CLI `diagnose`
(small CMA-ES budget), checking the named effect, the fit improvement and the report contents."""

import json

import numpy as np

from legged_badminton.sysid import excite
from legged_badminton.sysid.__main__ import main
from legged_badminton.sysid.conceal import TruthSim
from legged_badminton.sysid.sim import robot_spec


# the one whole diagnosis CI runs (~50 s on a CPU); the other two are marked slow (docs/sysid.md)
def test_diagnose_names_hidden_friction_and_writes_report(tmp_path, capsys):
    spec = robot_spec("dynaarm")
    c = excite.generate(spec, duration=6.0, seed=11)
    fr = np.array([0.0, 2.5, 3.0, 0.0, 0.0, 0.0])
    q, qd, _ = TruthSim(spec, {"coulomb_friction": {"friction": fr}}).run(
        c["t"], c["q_cmd"], np.zeros_like(c["q_cmd"]), spec.kp, spec.kd, np.random.default_rng(11))
    rec = {k: v for k, v in c.items() if k != "segment"}  # no experiment labels: the tool's own blocks
    np.savez(tmp_path / "real.npz", **rec, q=q, qd=qd)
    out = tmp_path / "rep"
    rc = main(["diagnose", "--real", str(tmp_path / "real.npz"), "--out", str(out), "--generations", "2",
               "--popsize", "4", "--top-k", "1", "--polish-iters", "1"])
    assert rc == 0, capsys.readouterr().err
    for f in ("report.json", "report.md", "overlay.png", "residual_map.png", "frf.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    rep = json.loads((out / "report.json").read_text())
    for k in ("mismatch", "hypotheses", "selected", "rmse", "confounds", "numerical_floor", "signature_after_fit"):
        assert k in rep, k
    assert [h["effect"] for h in rep["hypotheses"]][0] == "coulomb_friction"
    assert [s["effect"] for s in rep["selected"]] == ["coulomb_friction"]
    sel = rep["selected"][0]
    assert {"SH_FLE", "EL_FLE"} <= set(sel["joints"])
    f_el = sel["params"]["friction"]["EL_FLE"]
    assert abs(f_el["value"] - 3.0) < 0.6 and f_el["std"] > 0
    r = rep["rmse"]
    for which in ("nominal", "fitted"):
        for split in ("train", "heldout"):
            assert set(r[which][split]) == set(spec.joint_names) | {"overall"}
    assert r["fitted"]["heldout"]["overall"] < 0.5 * r["nominal"]["heldout"]["overall"]
    assert sel["evidence"]["passed"] and sel["evidence"]["log_ratio_lcb"] > np.log(2)
    md = (out / "report.md").read_text()
    assert "coulomb_friction" in md and "Verdict: explained by coulomb_friction" in md
