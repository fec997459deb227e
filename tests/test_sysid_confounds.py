"""Confounds: rival explanations that fit the held-out data alike are reported with both fits and the command
that writes the separating experiment; the simpler one is taken (parsimony)."""

import numpy as np

from legged_badminton.sysid.confirm import FitRecord
from legged_badminton.sysid.evidence import evidence
from legged_badminton.sysid.fit import Hypothesis
from legged_badminton.sysid.select import confounds, prefer_rival

NAMES = ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")


def _rec(effects: dict, err: np.ndarray, base: np.ndarray, floor: np.ndarray, replaces=None, corr=None):
    h = Hypothesis(effects, 6)
    params = {}
    for e, js in effects.items():
        if e == "gain_mismatch":
            params[e] = {"kp_scale": np.ones(6), "kd_scale": np.where(np.isin(np.arange(6), js), 1.3, 1.0)}
        elif e == "viscous_damping":
            params[e] = {"damping": np.where(np.isin(np.arange(6), js), 6.0, 0.0)}
        else:
            params[e] = {"mass": 1.0}
    r = FitRecord(hyp=h, params=params, std={}, cost=0.0, x=np.zeros(len(h.coords())), corr=corr,
                  coords=[(e, p, j) for e, p, j, _, _ in h.coords()] if corr is not None else None,
                  err_heldout=err, evidence=evidence(base, err, floor), replaces=replaces)
    return r


def test_pair_with_a_confusable_partner_is_reported_and_the_simpler_taken():
    rng = np.random.default_rng(0)
    W = 8
    floor = np.full((W, 6), 1e-9)
    base = np.full((W, 6), 1e-5)
    e1 = 1e-9 * rng.uniform(1.0, 1.5, (W, 6))
    e2 = e1 * rng.uniform(0.95, 1.05, (W, 6))  # the same held-out errors within noise
    fits = {"payload_mass+gain_mismatch": _rec({"payload_mass": [], "gain_mismatch": [2]}, e1, base, floor),
            "payload_mass+viscous_damping": _rec({"payload_mass": [], "viscous_damping": [2]}, e2, base, floor,
                                                 replaces=("gain_mismatch", "viscous_damping"))}
    sel = prefer_rival(fits, "payload_mass+gain_mismatch", ["payload_mass+viscous_damping"], floor, log=lambda m: None)
    assert sel == "payload_mass+viscous_damping"  # 2 parameters instead of 3, indistinguishable
    conf = confounds(fits, list(fits), sel, NAMES, floor)
    c = [x for x in conf if x["kind"] == "held-out evidence indistinguishable"]
    assert len(c) == 1 and set(c[0]["effects"]) == {"gain_mismatch", "viscous_damping"}
    assert set(c[0]["fits"]) == set(fits)
    assert "excite --separate gain_mismatch,viscous_damping --joints EL_FLE" in c[0]["separate"]
    assert "feed-forward" in c[0]["advice"]
    # separable data: no confound, the better fit stays
    fits["payload_mass+viscous_damping"].err_heldout = e1 * 30
    fits["payload_mass+viscous_damping"].evidence = evidence(base, e1 * 30, floor)
    assert prefer_rival(fits, "payload_mass+gain_mismatch", ["payload_mass+viscous_damping"], floor,
                          log=lambda m: None) == "payload_mass+gain_mismatch"


def test_parameter_correlations_are_grouped_per_pair_of_effects():
    W = 6
    floor = np.full((W, 6), 1e-9)
    base = np.full((W, 6), 1e-5)
    corr = np.eye(4)
    corr[0, 2] = corr[2, 0] = 0.95  # kp[SH_FLE] ~ kd[SH_FLE]
    corr[1, 3] = corr[3, 1] = -0.97  # kp[EL_FLE] ~ kd[EL_FLE]
    f = _rec({"gain_mismatch": [1, 2]}, np.full((W, 6), 2e-9), base, floor, corr=corr)
    conf = confounds({"gain_mismatch": f}, ["gain_mismatch"], "gain_mismatch", NAMES, floor)
    assert len(conf) == 1 and conf[0]["kind"] == "parameter correlation" and len(conf[0]["params"]) == 2
    assert conf[0]["separate"].endswith("--separate gain_mismatch,gain_mismatch --joints SH_FLE,EL_FLE "
                                        "--out separate_gain_mismatch_gain_mismatch.npz")


def test_parsimony_needs_equivalence_not_a_failed_difference_test():
    """Few uneven held-out windows: a simpler single 5x worse on average is not significantly different from
    the best one (two-sided t), yet it is not shown to fit as well, so the best one stays (n110/case001:
    an actuation delay taken for viscous damping that a kd scale fitted far better)."""
    from legged_badminton.sysid.evidence import equivalent, indistinguishable
    from legged_badminton.sysid.select import select_single
    W = 4
    floor = np.full((W, 6), 1e-9)
    base = np.full((W, 6), 1e-4)
    best = np.full((W, 6), 2e-9)
    worse = best * np.array([1.0, 1.2, 30.0, 60.0])[:, None]  # large on two windows only
    assert indistinguishable(worse, best, floor)[0] and not equivalent(worse, best, floor)[0]
    fits = {"gain_mismatch": _rec({"gain_mismatch": [1, 2]}, best, base, floor),
            "payload_mass": _rec({"payload_mass": []}, worse, base, floor)}
    assert all(f.evidence.passed for f in fits.values())
    assert select_single(fits, list(fits), floor, log=lambda m: None) == "gain_mismatch"
    near = best * np.array([1.0, 1.1, 0.9, 1.05])[:, None]  # within noise: the simpler one is taken
    fits["payload_mass"] = _rec({"payload_mass": []}, near, base, floor)
    assert equivalent(near, best, floor)[0]
    assert select_single(fits, list(fits), floor, log=lambda m: None) == "payload_mass"


def test_a_partner_that_fits_far_better_replaces_the_simpler_selected_one():
    """Parsimony took viscous damping first (one parameter per joint); its confusable partner, a kd scale fitted
    afterwards, removes most of what damping leaves: the better fit is taken despite more parameters."""
    rng = np.random.default_rng(1)
    W = 8
    floor = np.full((W, 6), 1e-9)
    base = np.full((W, 6), 1e-5)
    damp = 1e-7 * rng.uniform(1.0, 1.5, (W, 6))
    gain = 1e-9 * rng.uniform(1.0, 1.5, (W, 6))
    fits = {"viscous_damping": _rec({"viscous_damping": [2]}, damp, base, floor),
            "gain_mismatch": _rec({"gain_mismatch": [2]}, gain, base, floor,
                                  replaces=("viscous_damping", "gain_mismatch"))}
    assert prefer_rival(fits, "viscous_damping", ["gain_mismatch"], floor, log=lambda m: None) == "gain_mismatch"
    fits["gain_mismatch"] = _rec({"gain_mismatch": [2]}, damp * rng.uniform(0.9, 1.1, (W, 6)), base, floor,
                                 replaces=("viscous_damping", "gain_mismatch"))
    assert prefer_rival(fits, "viscous_damping", ["gain_mismatch"], floor, log=lambda m: None) == "viscous_damping"


def test_left_over_with_one_window_is_that_windows_ratio():
    """The error left over the floor: leave-one-out minimum with several windows, the window's own ratio with
    one (it read 0 there, so a 6 s recording skipped the pair stage while the verdict said 455x the floor)."""
    from legged_badminton.sysid.evidence import left_over

    floor = np.ones((1, 2))
    assert np.isclose(left_over(np.array([[400.0, 500.0]]), floor), 450.0)
    err = np.array([[1.0, 1.0], [1.0, 1.0], [100.0, 100.0]])
    assert np.isclose(left_over(err, np.ones((3, 2))), 1.0)  # the window at 100x is the one left out
