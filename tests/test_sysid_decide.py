"""Decision rule (held-out evidence vs numerical floor) and the Levenberg-Marquardt polish / covariance."""

import numpy as np

from legged_badminton.sysid import fit
from legged_badminton.sysid.diagnose import evidence
from legged_badminton.sysid.sim import robot_spec


def test_term_absorbing_only_numerics_is_rejected():
    rng = np.random.default_rng(0)
    floor = rng.uniform(0.5, 1.5, (8, 6)) * 1e-7
    base = floor * rng.uniform(0.6, 1.2, (8, 6))  # null case: the nominal's error is numerical
    hyp = np.maximum(base - floor, 0.0)  # the most any spurious term can remove
    ev = evidence(base, hyp, floor)
    assert ev.gain > 0 and not ev.passed and ev.log_ratio <= np.log(2) + 1e-9


def test_real_effect_passes_even_when_one_window_dominates():
    floor = np.full((6, 6), 1e-8)
    base = np.full((6, 6), 3e-7)
    base[5] = 3e-5  # one held-out window carries most of the raw gain
    hyp = np.full((6, 6), 2e-8)
    ev = evidence(base, hyp, floor)
    assert ev.passed and ev.log_ratio_lcb > np.log(2)


def test_overall_rmse_must_improve():
    floor = np.full((6, 6), 1e-9)
    base = np.full((6, 6), 1e-6)
    hyp = np.full((6, 6), 1e-8)
    hyp[0] = 5e-5  # most windows better, the pooled error worse
    ev = evidence(base, hyp, floor)
    assert ev.rmse_hyp > ev.rmse_base and not ev.passed


def test_polish_recovers_least_squares_and_sandwich_covariance():
    spec = robot_spec("dynaarm")
    J = len(spec.joint_names)
    h = fit.Hypothesis({"coulomb_friction": [1, 2]}, J)
    rng = np.random.default_rng(3)
    W, M = 12, 40
    A = rng.normal(size=(W, M, 2))
    x_true = np.array([0.3, 0.6])
    noise = rng.normal(scale=0.05, size=(W, M))
    b = A @ x_true + noise

    def resid(batch):
        out = []
        for _, p in batch:
            x = np.array([p["coulomb_friction"]["friction"][1], p["coulomb_friction"]["friction"][2]]) / 10.0
            out.append(A @ x - b)
        return np.array(out)

    res = [{"x": np.array([0.5, 0.5]), "params": None, "cost": np.inf}]
    fit.polish([h], res, resid, iters=3)
    Am = A.reshape(-1, 2)
    x_ls = np.linalg.lstsq(Am, b.reshape(-1), rcond=None)[0]
    assert np.allclose(res[0]["x"], x_ls, atol=1e-3)
    sd = res[0]["std"]["coulomb_friction"]["friction"][[1, 2]] / 10.0
    sd_ols = 0.05 / np.sqrt(np.diag(Am.T @ Am))  # i.i.d. noise: the sandwich should agree within sampling error
    assert np.all(sd > 0.4 * sd_ols) and np.all(sd < 2.5 * sd_ols)
    assert res[0]["corr"].shape == (2, 2)


def test_evidence_counts_only_windows_where_the_hypothesis_predicts_something_new():
    # a torque limit acting in 3 of 7 held-out windows: elsewhere both replays agree and say nothing
    W, n, J = 7, 20, 6
    rng = np.random.default_rng(1)
    floor = np.full((W, J), 1e-8)
    q_base = rng.normal(size=(W, n, J))
    q_hyp = q_base.copy()
    act = [1, 3, 6]
    q_hyp[act] += 0.05
    base = np.full((W, J), 2e-8)
    base[act] = 4e-5
    hyp = base.copy()
    hyp[act] = 2e-8
    ev = evidence(base, hyp, floor, q_base, q_hyp)
    assert ev.windows == 3 and ev.passed
    hyp[act[0]] = base[act[0]]  # the gain rests on two windows only: leaving one out must still clear log 2
    hyp[act[1]] = base[act[1]]
    assert not evidence(base, hyp, floor, q_base, q_hyp).passed


def test_balanced_split_holds_out_part_of_a_localised_mismatch():
    from types import SimpleNamespace

    from legged_badminton.sysid.diagnose import balanced_split

    seg = np.repeat(np.arange(12), 100)
    r = np.full((1200, 6), 1e-3)
    for s in (1, 7, 10):  # the mismatch shows only in these experiments (all ≡ 1 mod 3)
        r[seg == s, 0] = 1.0
    ee = {"r": r, "tau0": np.ones((1200, 6)), "sm": lambda a: a}
    held = balanced_split(SimpleNamespace(seg=seg), ee)
    hit = {s for s in (1, 7, 10) if held[seg == s].all()}
    assert len(hit) == 1  # one of the three held out, two left to fit on
    assert 0.2 < held.mean() < 0.45
    assert all(held[seg == s].all() or not held[seg == s].any() for s in range(12))  # whole segments


def test_evidence_leaves_out_whole_units():
    # two informative windows from one held-out experiment (one cross-validation fold) are one unit: the
    # gain then rests on a single experiment and leave-one-unit-out must reject it
    W, J = 6, 6
    floor = np.full((W, J), 1e-8)
    base = np.full((W, J), 2e-8)
    base[[4, 5]] = 4e-5
    hyp = base.copy()
    hyp[[4, 5]] = 2e-8
    diff = np.zeros((W, J))
    diff[[4, 5]] = 1e-4
    assert evidence(base, hyp, floor, diff=diff).passed  # two units
    one = evidence(base, hyp, floor, diff=diff, units=np.array([0, 1, 2, 3, 4, 4]))
    assert one.windows == 1 and not one.passed and one.log_ratio > 5


def test_evidence_pools_only_the_joints_a_hypothesis_moves():
    # a wrist limit in 3 held-out windows; in the same windows another joint carries a large error the
    # hypothesis does not touch (a second joint's limit outside the hypothesis): it must not dilute the ratio
    W, n, J = 5, 20, 6
    rng = np.random.default_rng(2)
    floor = np.full((W, J), 1e-8)
    q_base = rng.normal(size=(W, n, J))
    q_hyp = q_base.copy()
    act = [0, 2, 4]
    q_hyp[act, :, 4] += 0.01  # the hypothesis changes WRIST_1 only
    base = np.full((W, J), 2e-8)
    base[act, 4] = 1e-5
    base[act, 0] = 5e-3  # unexplained shoulder error, 500x the wrist's
    hyp = base.copy()
    hyp[act, 4] = 2e-8
    ev = evidence(base, hyp, floor, q_base, q_hyp)
    assert ev.windows == 3 and ev.passed and ev.log_ratio_lcb > 3
    # pooled over all joints (the former rule) the shoulder's error would swamp it
    pooled = np.log((base[act] + floor[act]).sum() / (hyp[act] + floor[act]).sum())
    assert pooled < np.log(2)


def test_covering_windows_cover_each_run_with_an_end_window():
    from legged_badminton.sysid.diagnose import covering_windows

    mask = np.zeros(100, bool)
    mask[10:35] = True  # 25 samples: windows of 10 -> starts 10, 20 and one ending at the run's end (24)
    mask[50:55] = True  # too short: no window
    mask[90:100] = True  # at the end of the recording: samples k0+1 .. k0+n must exist
    st = covering_windows(mask, 10)
    assert st.tolist() == [10, 20, 24]
    assert all(mask[k + 1:k + 11].all() for k in st)


def test_pair_is_listed_by_held_out_contribution():
    from legged_badminton.sysid.diagnose import contribution_order

    from types import SimpleNamespace as NS

    h = fit.Hypothesis({"viscous_damping": [1], "coulomb_friction": [1, 2]}, 6)
    f = NS(hyp=h, over={"pair without viscous_damping": NS(gain=1e-6),
                        "pair without coulomb_friction": NS(gain=3e-5), "viscous_damping": NS(gain=2e-5)})
    assert contribution_order(f) == ["coulomb_friction", "viscous_damping"]
    assert contribution_order(NS(hyp=h, over={})) == ["viscous_damping", "coulomb_friction"]  # a single: as fitted


def test_a_fit_resting_on_one_window_is_a_lead_in_the_unexplained_verdict_not_a_selection():
    """i108/case007: a torque limit reached in one held-out experiment removes nearly all the held-out MSE but
    fails the leave-one-out bound; the verdict stays 'not explained' and names it as a lead."""
    from types import SimpleNamespace

    from legged_badminton.sysid.verdict import _lead_text, resting_on_one_unit

    floor = np.full((6, 6), 1e-8)
    base = floor.copy()
    base[0] = 100 * floor[0]  # the limit acts in one window only
    hyp = floor.copy()
    ev = evidence(base, hyp, floor)
    assert not ev.passed and ev.log_ratio > np.log(2) >= ev.log_ratio_lcb
    spread = evidence(base * 3, hyp, floor)  # an improvement everywhere passes and is no lead
    assert spread.passed
    fits = {"torque_limit": SimpleNamespace(evidence=ev), "coulomb_friction": SimpleNamespace(evidence=spread),
            "backlash": SimpleNamespace(evidence=evidence(base, base * 0.9, floor))}
    leads = resting_on_one_unit(fits, selected_label=None)
    assert [d["hypothesis"] for d in leads] == ["torque_limit"] and leads[0]["share"] > 0.9
    assert "torque_limit removes 9" in _lead_text(leads) and "would decide" in _lead_text(leads)
    assert resting_on_one_unit(fits, selected_label="torque_limit") == []
