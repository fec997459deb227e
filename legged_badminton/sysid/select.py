"""Stage 4, select: which fitted hypothesis explains the recording.

A single is selected when its held-out evidence passes (``evidence.evidence``); a rival with fewer parameters
replaces it only when shown to fit the held-out data about as well (``evidence.equivalent``). A second
effect (forward selection with a backward check) is screened on the residual the first leaves and must pass
the same test against the nominal, against each single fit and against the pair without either effect.
Confounds are reported with the experiment that would separate them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.confirm import FitRecord, Fitter
from legged_badminton.sysid.equation import given
from legged_badminton.sysid.evidence import equivalent, evidence, indistinguishable, left_over, oe_score
from legged_badminton.sysid.screen import POOL, joint_seed, screen
from legged_badminton.sysid.separate import advice


def _n_par(f: FitRecord) -> int:
    return len(f.hyp.coords())


def _simpler_equivalent(fits: dict[str, FitRecord], best: str, rivals: list[str], floor_w: np.ndarray) -> str | None:
    """Parsimony: of the rivals with fewer parameters than ``best`` shown equivalent to it on the held-out data
    (``evidence.equivalent``), the one with the fewest parameters (then the largest gain); None if there is none."""
    ties = [k for k in rivals if _n_par(fits[k]) < _n_par(fits[best])
            and equivalent(fits[k].err_heldout, fits[best].err_heldout, floor_w)[0]]
    return min(ties, key=lambda k: (_n_par(fits[k]), -fits[k].evidence.gain)) if ties else None


def select_single(fits: dict[str, FitRecord], labels: list[str], floor_w: np.ndarray, log=print) -> str | None:
    """The passing single with the largest held-out gain, or a simpler one shown equivalent to it on the
    held-out data (e.g. viscous damping vs a kd scale with kp at 1, when qd_cmd = 0)."""
    order = sorted(labels, key=lambda k: -fits[k].evidence.gain)
    passed = [k for k in order if fits[k].evidence.passed]
    best = passed[0] if passed else None
    simple = _simpler_equivalent(fits, best, passed[1:], floor_w) if best else None
    if simple:
        log(f"  {simple} fits the held-out data at least as well as {best} with fewer parameters")
        best = simple
    return best


@dataclass
class PairPlan:
    anchor: str
    combos: list[tuple[str, str]]
    screens: dict  # effect -> the screen of what the anchor leaves, for effects it proposed
    joint: list = field(default_factory=list)  # combos proposed by ``_joint_combos``: joints from the first screen, joint seed


def plan_pairs(fx_: Fitter, fits: dict[str, FitRecord], labels: list[str], ref: str | None, log=print) -> PairPlan | None:
    """The pairs to try: only when the selected single (or, when none passed, the nominal) leaves a held-out
    MSE above 2 floors with any one window left out (a complete model leaves about 1x). Anchor: the selected
    single, else the single with the largest held-out gain; its partners: the top two of a screen of the
    residual it leaves (forward selection) and the fitted runners-up (two effects that each explain part of
    the error can lose, one by one, to a flexible single that mimics both), plus the runners-up together; and
    the best linear pair of the first screen whose joint least-squares seed beats every single fit
    (``_joint_combos``)."""
    w = fx_.win
    order = sorted(labels, key=lambda k: -fits[k].evidence.gain)
    left = left_over(fits[ref].err_heldout if ref else w.base_err["heldout"], w.floor_w)
    useful = [k for k in order if fits[k].evidence.gain > 0]
    if left <= 2.0 or not useful:
        log(f"{ref or 'nominal'} leaves held-out MSE {left:.2f}x the floor (leave-one-out min): no pair fit")
        return None
    anchor = ref or useful[0]
    scr2 = screen(given(fx_.data, fits[anchor].params), floor=w.floor_joint if fx_.scr.cv else None)
    second = scr2.candidates(5 if scr2.cv else 2, exclude=(anchor,))
    if scr2.cv:  # the seeds of the second screen, added to the anchor's fit, checked in the replay
        second = fx_.rank_seeds(second, base=fits[anchor].params, screens={n: scr2 for n in second}, log=log)[:2]
    log(f"screen of what {anchor} leaves: {[(n, round(scr2.effects[n].score, 4)) for n in second]}")
    # an effect the second screen proposes takes its joints and seed from that screen (the residual the
    # anchor leaves), not from its single fit, which had to mimic the anchor's effect as well
    screens = {n: scr2 for n in second}
    rest = [k for k in useful if k != anchor][:2]
    combos = [(anchor, k) for k in dict.fromkeys(second + rest)]
    if len(rest) == 2:
        combos.append(tuple(rest))
    combos = combos[:3]
    joint = _joint_combos(fx_, fits, log)[:1]
    # a linear pair proposed from the first screen replaces the same pair from the residual screen, where
    # the partner shows only as far as the anchor's fit did not absorb it
    combos = [c for c in combos if c not in joint and c[::-1] not in joint] + joint
    if not combos:  # neither the second screen nor the fitted runners-up propose a partner
        log(f"no partner for {anchor}: no pair fit")
        return None
    return PairPlan(anchor, combos, screens, joint)


def _joint_combos(fx_: Fitter, fits: dict[str, FitRecord], log=print) -> list[tuple[str, str]]:
    """Pairs of screened effects with linear signatures on shared joints whose joint least-squares seed
    (``screen.joint_seed``) already fits the fitting windows better than every single fit, best first. Two
    effects with overlapping columns (friction's tanh(v/0.02) and damping's v) each absorb the other when
    fitted alone: the one fitted first leaves a residual in which the other no longer shows, and the other's
    own seed is too large to help, so neither the single fits nor the residual screen propose the pair."""
    scr = fx_.scr
    lin = [n for n in scr.candidates(POOL) if isinstance(fx.LIB[n].screen, fx.Linear)]
    cands = [(a, b) for i, a in enumerate(lin) for b in lin[i + 1:]
             if set(scr.effects[a].joints) & set(scr.effects[b].joints)]
    if not cands or not fits:
        return []
    hyps = [fx_.hypothesis(list(c)) for c in cands]
    cost = fx_.cost([h.decode(h.encode(joint_seed(fx_.ee, ~fx_.data.heldout, h.effects))) for h in hyps])
    best = min(f.cost for f in fits.values())
    log("joint least-squares seeds of linear pairs (fitting cost; best single fit "
        f"{best:.3g}): " + ", ".join(f"{'+'.join(c)} {x:.3g}" for c, x in zip(cands, cost)))
    return [cands[i] for i in np.argsort(cost) if cost[i] < best]


def fit_pairs(fx_: Fitter, fits: dict[str, FitRecord], plan: PairPlan, ref: str | None,
              log=print) -> tuple[list[str], list[str]]:
    """Fit the planned pairs (and, in the same lock-step stage, any of their effects that was never fitted
    alone: a pair must beat each of its effects' single fits, and a single that was never tried cannot be
    ruled out). Adds the records to ``fits``; returns the late singles' and the pairs' labels."""
    w, scr = fx_.win, fx_.scr
    combos, screens = plan.combos, plan.screens
    first = plan.joint
    pairs = [fx_.hypothesis(list(c), seed_from={e: fits[e].params[e] for e in c if e in fits
                                                and (e == c[0] or e not in screens or c in first)},
                            screens=screens if c[0] == plan.anchor and c not in first else {}) for c in combos]
    _joint_seeds(fx_, pairs, log)
    extra = [e for e in dict.fromkeys(e for c in combos for e in c) if e not in fits]
    extra_h = [fx_.hypothesis([e]) if (not fx.LIB[e].per_joint or scr.effects[e].joints)
               else fx_.hypothesis([e], screens=screens) for e in extra]
    log(f"fitting pairs {[h.label() for h in pairs]}" + (f" and singles {extra}" if extra else ""))
    res = fx_.fit(pairs + extra_h)
    res, res_x = res[:len(pairs)], res[len(pairs):]
    if extra:
        fx_.score(res_x)
        for e, r in zip(extra, res_x):
            fits[e] = r
            log(f"  {e}: held-out RMSE {r.evidence.rmse_base:.2e} -> {r.evidence.rmse_hyp:.2e}, "
                f"log-ratio LCB {r.evidence.log_ratio_lcb:.2f} vs log 2: {'pass' if r.evidence.passed else 'fail'}")
    # backward check: each pair also without one of its effects, the other kept at the pair's values (a pair
    # must not pass only because its re-fit improved the first effect's parameters)
    reduced = [{e: v for e, v in r.params.items() if e != drop} for r in res for drop in r.params]
    pe = fx_.evaluate([r.params for r in res] + reduced)
    nr = len(res)
    for i, r in enumerate(res):
        r.err_heldout, r.q_heldout = pe["heldout"][i], pe["q_heldout"][i]
        rivals = [k for k in dict.fromkeys([*combos[i], *([ref] if ref else [])]) if k in fits]
        over = {k: evidence(fits[k].err_heldout, r.err_heldout, w.floor_w, fits[k].q_heldout, r.q_heldout)
                for k in rivals}
        for m, drop in enumerate(r.params):
            kk = nr + 2 * i + m
            over[f"pair without {drop}"] = evidence(pe["heldout"][kk], r.err_heldout, w.floor_w,
                                                    pe["q_heldout"][kk], r.q_heldout)
        r.evidence = evidence(w.base_err["heldout"], r.err_heldout, w.floor_w, w.q_nominal, r.q_heldout)
        r.score = oe_score(r.err_heldout, w.base_err["heldout"])
        r.over = over
        r.evidence_over_single = over[min(over, key=lambda k: over[k].log_ratio_lcb)]
        r.pair_passed = r.evidence.passed and all(o.passed for o in over.values())
        fits[r.label] = r
        log(f"  {r.label}: over nominal LCB {r.evidence.log_ratio_lcb:.2f}, over "
            + ", ".join(f"{k} {o.log_ratio_lcb:.2f}" for k, o in over.items())
            + f" vs log 2: {'pass' if r.pair_passed else 'fail'}")
    return extra, [r.label for r in res]


def _joint_seeds(fx_: Fitter, pairs: list, log=print) -> None:
    """A pair of effects with linear signatures also gets the seed of one least squares of both on the
    equation error (``screen.joint_seed``); of that and the seed from the single fits (each of which absorbed
    part of the other effect) the one with the lower error on the fitting windows is kept, in one replay."""
    alt = {i: js for i, h in enumerate(pairs)
           if (js := joint_seed(fx_.ee, ~fx_.data.heldout, h.effects)) is not None}
    if not alt:
        return
    sets = []
    for i, js in alt.items():  # per pair: the single fits' seed, then the joint seed
        h = pairs[i]
        sets += [h.decode(h.encode(h.seed)), h.decode(h.encode(js))]
    cost = fx_.cost(sets)
    for k, (i, js) in enumerate(alt.items()):
        c_single, c_joint = cost[2 * k], cost[2 * k + 1]
        if c_joint < c_single:
            pairs[i].seed = {**pairs[i].seed, **js}
        log(f"  {pairs[i].label()} seed: from the single fits {c_single:.3g}, joint least squares {c_joint:.3g}"
            f" -> {'joint' if c_joint < c_single else 'singles'}")


def select_pair(fits: dict[str, FitRecord], pair_labels: list[str], late: list[str], selected: str | None,
                floor_w: np.ndarray, log=print) -> str | None:
    """Of passing pairs the largest gain, or a simpler equivalent one; if no pair passes, a single
    fitted only in the pair stage replaces the selected one when its held-out gain is larger."""
    ok = sorted((k for k in pair_labels if fits[k].pair_passed), key=lambda k: -fits[k].evidence.gain)
    if ok:
        return _simpler_equivalent(fits, ok[0], ok[1:], floor_w) or ok[0]
    late = sorted((e for e in late if fits[e].evidence.passed), key=lambda k: -fits[k].evidence.gain)
    if late and (selected is None or fits[late[0]].evidence.gain > fits[selected].evidence.gain):
        log(f"  {late[0]} (fitted alone with the pairs) passes with a larger held-out gain than {selected}")
        return late[0]
    return selected


def fit_partners(fx_: Fitter, fits: dict[str, FitRecord], selected: str | None, log=print) -> list[str]:
    """Fit the selected hypothesis with each of its effects replaced by that effect's confusable partner
    (``effects.LIB[e].confusable``), the other effects kept at their fitted values as the seed, the partner on
    the replaced effect's joints: two explanations that fit the held-out data alike must both be seen to be
    reported as a confound (a kd scale answered for viscous damping, with damping never tried, would name one
    and hide the other). Returns the new labels (already fitted ones are not fitted again)."""
    if not selected:
        return []
    sel = fits[selected]
    hyps, swapped = [], []
    for eff, joints in sel.hyp.effects.items():
        for p in fx.LIB[eff].confusable:
            if p in sel.hyp.effects:
                continue
            effs = [p if e == eff else e for e in sel.hyp.effects]
            if "+".join(effs) in fits or any(h.label() == "+".join(effs) for h in hyps):
                continue
            h = fx_.hypothesis(effs, seed_from={e: sel.params[e] for e in effs if e != p})
            for e in effs:
                if e != p:
                    h.effects[e] = list(sel.hyp.effects[e])
            if fx.LIB[p].per_joint:
                js = list(joints) if joints else list(h.effects[p])
                if not js:
                    continue
                h.effects[p] = js
            hyps.append(h)
            swapped.append((eff, p))
    if not hyps:
        return []
    log(f"fitting {[h.label() for h in hyps]}: {selected} with an effect replaced by its confusable partner")
    recs = fx_.fit(hyps)
    fx_.score(recs)
    for r, sw in zip(recs, swapped):
        r.replaces = sw
        fits[r.label] = r
        log(f"  {r.label}: held-out RMSE {r.evidence.rmse_base:.2e} -> {r.evidence.rmse_hyp:.2e}, "
            f"log-ratio LCB {r.evidence.log_ratio_lcb:.2f} vs log 2: {'pass' if r.evidence.passed else 'fail'}")
    return [r.label for r in recs]


def prefer_rival(fits: dict[str, FitRecord], selected: str | None, rivals: list[str], floor_w: np.ndarray,
                 log=print) -> str | None:
    """The confusable-partner rivals against the selected hypothesis: a passing rival that improves on it
    beyond the pass test (``evidence`` of the rival over the selected) replaces it, the largest gain first;
    otherwise a passing rival with fewer parameters shown equivalent to it replaces it (parsimony, as among
    the first singles)."""
    if not selected:
        return selected
    sel = fits[selected]
    ok = [k for k in rivals if fits[k].evidence.passed]
    better = [k for k in ok if evidence(sel.err_heldout, fits[k].err_heldout, floor_w, sel.q_heldout,
                                        fits[k].q_heldout).passed]
    if better:
        best = max(better, key=lambda k: fits[k].evidence.gain)
        log(f"  {best} fits the held-out data better than {selected}")
        return best
    simple = _simpler_equivalent(fits, selected, ok, floor_w)
    if not simple:
        return selected
    log(f"  {simple} fits the held-out data at least as well as {selected} with fewer parameters")
    return simple


def contribution_order(f: FitRecord) -> list[str]:
    """The effects of a selected fit in reporting order. A pair is listed by each effect's held-out
    contribution: the held-out MSE gain of the pair over the pair without that effect (the other kept at
    the pair's values), largest first, not by which effect anchored the search (an effect that takes part
    of another's error can pass alone first: viscous damping for a Coulomb friction the screen ranked 4th)."""
    effs = list(f.hyp.effects)
    over = f.over or {}
    if all(f"pair without {e}" in over for e in effs):
        effs.sort(key=lambda e: -over[f"pair without {e}"].gain)
    return effs


def _summary(f: FitRecord, joint_names) -> dict:
    out = {}
    for eff, joints in f.hyp.effects.items():
        for p, v in f.params[eff].items():
            if fx.LIB[eff].per_joint:
                out[f"{eff}.{p}"] = {joint_names[j]: round(float(v[j]), 6) for j in joints}
            else:
                out[f"{eff}.{p}"] = round(float(v), 6)
    return {"params": out, "heldout_rmse": f.evidence.rmse_hyp, "passed": f.evidence.passed}


def _separate_cmd(a: str, b: str, joints: list[str]) -> str:
    js = f" --joints {','.join(joints)}" if joints else ""
    return f"python -m legged_badminton.sysid excite --separate {a},{b}{js} --out separate_{a}_{b}.npz"


def confounds(fits: dict[str, FitRecord], labels: list, selected_label: str | None, joint_names,
              floor_w: np.ndarray) -> list:
    """Confounded explanations, each with both fits and the experiment that separates them (``excite
    --separate``): (a) rival hypotheses of the selected one (single rivals of its effects, and the selected
    hypothesis with an effect replaced by its confusable partner) whose held-out errors are not significantly
    different (paired t of the floor-regularised log MSE over held-out windows) while both pass; (b) inside the
    selected fit, parameters whose estimates are strongly correlated (|ρ| > 0.9 in the sandwich covariance),
    one entry per pair of effects."""
    out = []
    if not selected_label:
        return out
    top = selected_label.split("+")
    good = [k for k in labels if k in fits and fits[k].evidence.passed]
    pairs = [(a, b, a, b) for i, a in enumerate(good) for b in good[i + 1:] if "+" not in a + b and (a in top or b in top)]
    for k in good:  # partner-substituted hypotheses against the selected one
        rep = fits[k].replaces
        if rep and k != selected_label and selected_label in fits:
            pairs.append((selected_label, k, rep[0], rep[1]))
        elif rep and k == selected_label:  # parsimony took the substitute: compare with what it replaced
            orig = "+".join(rep[0] if e == rep[1] else e for e in k.split("+"))
            if orig in fits and fits[orig].evidence.passed:
                pairs.append((orig, k, rep[0], rep[1]))
    seen = set()
    for a, b, ea, eb in pairs:
        if (a, b) in seen:
            continue
        seen.add((a, b))
        same, tstat = indistinguishable(fits[a].err_heldout, fits[b].err_heldout, floor_w)
        if same:
            js = sorted({joint_names[j] for k, e in ((a, ea), (b, eb)) for j in fits[k].hyp.effects.get(e, [])},
                        key=list(joint_names).index)
            out.append({"effects": [ea, eb], "hypotheses": [a, b], "kind": "held-out evidence indistinguishable",
                        "scores": [round(fits[a].score, 4), round(fits[b].score, 4)], "t": round(tstat, 3),
                        "fits": {k: _summary(fits[k], joint_names) for k in (a, b)},
                        "advice": advice(ea, eb), "separate": _separate_cmd(ea, eb, js)})
    f = fits[selected_label]
    if f.corr is not None:
        c, co = f.corr, f.coords
        name = lambda k: f"{co[k][0]}.{co[k][1]}" + (f"[{joint_names[co[k][2]]}]" if co[k][2] is not None else "")  # noqa: E731
        grouped: dict = {}
        for i in range(len(co)):
            for j in range(i + 1, len(co)):
                if abs(c[i, j]) > 0.9:
                    g = grouped.setdefault((co[i][0], co[j][0]), {"params": [], "joints": set()})
                    g["params"].append([name(i), name(j), round(float(c[i, j]), 3)])
                    g["joints"].update(joint_names[co[k][2]] for k in (i, j) if co[k][2] is not None)
        for (ea, eb), g in grouped.items():
            out.append({"effects": [ea, eb], "kind": "parameter correlation", "params": g["params"],
                        "advice": advice(ea, eb),
                        "separate": _separate_cmd(ea, eb, sorted(g["joints"], key=list(joint_names).index))})
    return out
