"""The three verdicts, each measured against the replay's own numerical error (the floor):

* "no mismatch beyond the replay's own error": nothing selected, and the nominal's error on the held-out
  *and* the training windows is within ``WITHIN`` times the floor;
* "explained by <effects> (held-out RMSE a -> b)": the selected effects leave at most ``WITHIN`` times the
  floor on both splits;
* "mismatch not explained by the candidates": anything else (with what the selected effects did explain),
  with where the rest sits: joints, time windows and experiments, frequency bands and motion conditions,
  each relative to the floor.

Ratios are pooled MSE / pooled floor with any one window left out (the smallest), so one odd window can
neither make nor break a verdict. A term that is not physically present can at most halve the error of a
window (``evidence``), so what is within 2 floors cannot be attributed to any effect."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from legged_badminton.sysid.evidence import LOG2, left_over

WITHIN = 2.0  # pooled MSE / floor a complete model may leave (it leaves about 1)
BANDS = ((0.0, 0.5), (0.5, 2.0), (2.0, 5.0), (5.0, 20.0), (20.0, 200.0))
NO_MISMATCH, EXPLAINED, UNEXPLAINED = "no_mismatch", "explained", "unexplained"


@dataclass
class Verdict:
    kind: str
    text: str
    effects: list
    over_floor: dict  # {"nominal"|"fitted": {"heldout"|"train": ratio}}
    where: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "text": self.text, "effects": self.effects, "over_floor": self.over_floor,
                "where": self.where}


def _where(data, splits: dict, top: int = 3) -> dict:
    """Where the fitted model's error sits, relative to the floor. ``splits``: name -> (starts, n, q_fit,
    err (W, J), floor (W, J))."""
    names = list(data.spec.joint_names)
    err = np.concatenate([s[3] for s in splits.values()])
    fl = np.concatenate([s[4] for s in splits.values()])
    per_joint = err.mean(axis=0) / (fl.mean(axis=0) + 1e-30)
    joints = [{"joint": names[j], "over_floor": round(float(per_joint[j]), 2)}
              for j in np.argsort(per_joint)[::-1] if per_joint[j] > WITHIN]
    rows = []
    fj = fl.mean(axis=0)  # a window's ratio is taken against at least the joint's mean floor: a joint at rest
    for split, (st, n, q, e, f) in splits.items():  # has a near-zero floor of its own
        for w, k0 in enumerate(st):
            ratio = e[w] / (np.maximum(f[w], fj) + 1e-30)
            j = int(np.argmax(ratio))
            rows.append({"split": split, "t_start": round(float(data.rec.t[k0]), 2),
                         "t_end": round(float(data.rec.t[min(k0 + n, len(data.rec.t) - 1)]), 2),
                         "experiment": int(data.seg[k0 + n // 2]), "joint": names[j],
                         "over_floor": round(float(ratio[j]), 2)})
    rows.sort(key=lambda r: -r["over_floor"])
    windows = [r for r in rows[:top] if r["over_floor"] > WITHIN]
    # frequency bands and motion conditions of the output error q_fit - q over all windows
    resid, speed, acc = [], [], []
    for st, n, q, _, _ in splits.values():
        idx = np.asarray(st)[:, None] + 1 + np.arange(n)[None, :]
        resid.append((q - data.q[idx]).reshape(-1, len(names)))
        speed.append(np.abs(data.qd[idx]).reshape(-1, len(names)))
        acc.append(np.abs(data.qdd[idx]).reshape(-1, len(names)))
    resid, speed, acc = np.concatenate(resid), np.concatenate(speed), np.concatenate(acc)
    worst = [names.index(j["joint"]) for j in joints[:3]]
    bands = {}
    fs = 1.0 / data.dt
    n_win = splits[next(iter(splits))][1]
    for j in worst:
        x = resid[:, j].reshape(-1, n_win)
        x = x - x.mean(axis=1, keepdims=True)
        p = np.mean(np.abs(np.fft.rfft(x, axis=1)) ** 2, axis=0)
        f = np.fft.rfftfreq(n_win, 1.0 / fs)
        tot = p[1:].sum() + 1e-30
        bands[names[j]] = {f"{lo:g}-{hi:g}Hz": round(float(p[(f >= lo) & (f < hi) & (f > 0)].sum() / tot), 3)
                           for lo, hi in BANDS}
    conditions = {}
    rms = np.sqrt(np.mean(resid**2, axis=0)) + 1e-30
    p95 = np.percentile(speed, 95, axis=0) + 1e-9
    masks = {"static": speed < 0.05 * p95, "high_speed": speed > np.percentile(speed, 80, axis=0),
             "high_acceleration": acc > np.percentile(acc, 80, axis=0)}
    for j in worst:
        conditions[names[j]] = {c: round(float(np.sqrt(np.mean(resid[m[:, j], j] ** 2)) / rms[j]), 2)
                                for c, m in masks.items() if m[:, j].sum() > 10}
    return {"joints": joints, "windows": windows, "bands": bands, "conditions": conditions}


def resting_on_one_unit(fits: dict, selected_label: str | None, share: float = 0.5) -> list[dict]:
    """Fitted hypotheses that failed only the leave-one-out bound: their pooled held-out log-ratio clears
    log 2, they remove at least ``share`` of the held-out MSE, but with their best window (or experiment)
    left out they do not (an effect that acts in one held-out experiment, e.g. a torque limit reached in one
    fast move). Not evidence; a lead, with what would decide it."""
    out = []
    for k, f in fits.items():
        ev = f.evidence
        if k == selected_label or ev is None or ev.passed or getattr(f, "replaces", None):
            continue
        if ev.log_ratio > LOG2 >= ev.log_ratio_lcb and ev.share >= share and ev.gain > ev.floor \
                and ev.rmse_hyp < ev.rmse_base:
            out.append({"hypothesis": k, "share": round(float(ev.share), 3), "windows": int(ev.windows),
                        "log_ratio": round(float(ev.log_ratio), 2),
                        "log_ratio_lcb": round(float(ev.log_ratio_lcb), 2) if np.isfinite(ev.log_ratio_lcb) else None})
    out.sort(key=lambda d: -d["share"])
    return out


def _lead_text(leads: list[dict]) -> str:
    if not leads:
        return ""
    d = leads[0]
    lcb = f"{d['log_ratio_lcb']:.2f}" if d["log_ratio_lcb"] is not None else "undefined"
    return (f"; {d['hypothesis']} removes {d['share']:.0%} of the held-out MSE, but the improvement rests on one "
            f"held-out window or experiment ({d['windows']} informative, leave-one-out log-ratio {lcb} <= log 2): "
            f"a recording that excites it in more experiments would decide")


def decide(data, effects: list[str], rmse: dict, errs: dict, floors: dict, replays: dict,
           leads: list[dict] | None = None) -> Verdict:
    """``errs``/``floors``: {"nominal"|"fitted": {"heldout"|"train": (W, J)}} and {split: (W, J)};
    ``replays``: {split: (starts, n, q_fitted)} for locating what is left; ``leads``: hypotheses whose
    improvement rests on one held-out unit (``resting_on_one_unit``), named in an unexplained verdict."""
    over = {m: {s: round(left_over(errs[m][s], floors[s]), 2) for s in ("heldout", "train")} for m in errs}
    a, b = rmse["nominal"]["heldout"]["overall"], rmse["fitted"]["heldout"]["overall"]
    fit_ok = max(over["fitted"].values()) <= WITHIN
    if not effects and max(over["nominal"].values()) <= WITHIN:
        return Verdict(NO_MISMATCH, f"no mismatch beyond the replay's own error (held-out RMSE {a:.2e} rad, "
                                    f"{over['nominal']['heldout']:.1f}x / training {over['nominal']['train']:.1f}x "
                                    f"its numerical floor in MSE)", [], over)
    if effects and fit_ok:
        return Verdict(EXPLAINED, f"explained by {', '.join(effects)} (held-out RMSE {a:.2e} -> {b:.2e} rad)",
                       list(effects), over)
    splits = {s: (*replays[s], errs["fitted"][s], floors[s]) for s in ("heldout", "train")}
    where = _where(data, splits)
    part = f"partly explained by {', '.join(effects)} (held-out RMSE {a:.2e} -> {b:.2e} rad); " if effects else ""
    js = ", ".join(f"{j['joint']} {j['over_floor']:.1f}x" for j in where["joints"][:3]) or "spread over the joints"
    ws = "; ".join(f"t {w['t_start']:.1f}-{w['t_end']:.1f} s (experiment {w['experiment']}, {w['split']}, {w['joint']} "
                   f"{w['over_floor']:.0f}x)" for w in where["windows"])
    text = (f"{part}mismatch not explained by the candidates: {over['fitted']['heldout']:.1f}x (held-out) and "
            f"{over['fitted']['train']:.1f}x (training) the numerical floor in MSE; joints {js}"
            + (f"; largest in {ws}" if ws else "") + _lead_text(leads or []))
    if leads:
        where["leads"] = leads
    return Verdict(UNEXPLAINED, text, list(effects), over, where)
