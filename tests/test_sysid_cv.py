"""Segment cross-validation: an effect that acts only in training experiments (a torque limit reached in a
few fast moves, none of them held out) has no held-out evidence on the split; leave-one-experiment-out
folds over the training experiments where its fit acts must supply it."""

import numpy as np
import pytest

from legged_badminton.sysid import diagnose as dg
from legged_badminton.sysid import excite, recording
from legged_badminton.sysid.conceal import TruthSim
from legged_badminton.sysid.sim import nominal_model, robot_spec


@pytest.mark.slow  # ~110 s on a CPU: python -m pytest --runslow (docs/sysid.md)
def test_limit_acting_only_in_training_experiments_is_found_by_segment_cv(tmp_path, monkeypatch):
    spec = robot_spec("dynaarm")
    c = excite.generate(spec, duration=12.0, seed=3)
    qdc = np.zeros_like(c["q_cmd"])
    j = spec.joint_names.index("WRIST_1")
    _, _, tau0 = TruthSim(spec, {}).run(c["t"], c["q_cmd"], qdc, spec.kp, spec.kd, np.random.default_rng(0))
    seg = c["segment"]
    ids = np.unique(seg)
    peak = np.array([np.abs(tau0[seg == s, j]).max() for s in ids])
    order = ids[np.argsort(peak)[::-1]]
    limit = 0.9 * np.sort(peak)[-4]  # clips the 4 experiments with the largest wrist torques only
    quiet = [int(s) for s in ids if peak[ids == s][0] < 0.9 * limit and s != ids[0]]
    assert len(quiet) >= 3
    lim = np.full(len(spec.joint_names), np.inf)
    lim[j] = limit
    q, qd, _ = TruthSim(spec, {"torque_limit": {"limit": lim}}).run(
        c["t"], c["q_cmd"], qdc, spec.kp, spec.kd, np.random.default_rng(3))
    np.savez(tmp_path / "real.npz", **c, q=q, qd=qd)
    rec = recording.load(tmp_path / "real.npz", spec.joint_names)
    # the split holds out the experiment that only just reaches the limit and three where it is never reached:
    # at most one held-out window where a limit changes the replay, the three strong ones all in training
    held = [int(order[3])] + quiet[::2][:3]
    monkeypatch.setattr(dg, "balanced_split", lambda data, ee: np.isin(data.seg, held))
    d = dg.diagnose(rec, spec, nominal_model(spec, "ideal"), generations=2, popsize=4, polish_iters=1,
                    top_k=1, log=lambda *a: None)
    assert [s["effect"] for s in d.selected] == ["torque_limit"]
    ev = d.fits["torque_limit"].evidence
    assert ev.split_evidence.windows < 2 and not ev.split_evidence.passed
    assert len(ev.cv_segments) >= 2 and set(ev.cv_segments) <= set(ids.tolist()) - set(held)
    assert ev.passed and ev.log_ratio_lcb > np.log(2)
    v = d.selected[0]["params"]["limit"]["WRIST_1"]["value"]
    assert abs(v - limit) < 0.2 * limit


def test_heldout_experiments_counts_the_experiments_of_informative_windows():
    """A single that changes the replay in two held-out windows of two experiments (one strongly, one barely)
    is informative in 2 experiments: below CV_BELOW_EXPERIMENTS, so it also gets segment cross-validation."""
    from types import SimpleNamespace

    from legged_badminton.sysid.confirm import Fitter

    n, J = 10, 2
    seg = np.repeat([1, 2, 7, 8], 40)
    starts = np.array([0, 20, 40, 80, 100, 120])  # experiments 1, 1, 2, 7, 7, 7
    q_nom = np.zeros((len(starts), n, J))
    floor_w = np.full((len(starts), J), 1e-6)
    q_hyp = q_nom.copy()
    q_hyp[2, :, 0] = 3e-3  # experiment 2: ~9x the floor
    q_hyp[4, :, 1] = 0.1  # experiment 7: far above it
    fake = SimpleNamespace(win=SimpleNamespace(q_nominal=q_nom, floor_w=floor_w, eval_starts={"heldout": starts}),
                           data=SimpleNamespace(seg=seg))
    rec = SimpleNamespace(q_heldout=q_hyp)
    assert Fitter.heldout_experiments(fake, rec) == 2
    assert 2 < dg.CV_BELOW_EXPERIMENTS
    q_hyp[3, :, 0] = 1e-4  # a third window, but in experiment 7 again: still 2
    assert Fitter.heldout_experiments(fake, rec) == 2
    q_hyp[5, :, :] = 0.0
    q_hyp[0, :, 1] = 1e-2  # experiment 1
    assert Fitter.heldout_experiments(fake, rec) == 3
