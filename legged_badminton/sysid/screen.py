"""Stage 1, screen: which effects could explain the equation-error residual, on which joints, with what seed.

Each effect's signature (its ``effects.LIB`` entry: linear columns, a profiled parameter or a robot-level
regressor) gives the seed of the output-error fit from the training segments alone. Which effects and joints
are worth fitting is decided by cross-validation over the *whole* recording (``screen(..., floor=...)``):
every experiment is predicted by the signature fitted on the other experiments, so an effect that acts only
in held-out experiments, or only in a transient such as the start-up sag, is still seen. The out-of-fold
explained torque power is converted to the output error it would cause, torque / kp (the drive's stiffness),
and compared with the replay's numerical floor on that joint: an effect is proposed where it would move the
replay by more than the floor (visible), however small it is next to the gravity torque the joint carries.

Without a floor (``floor=None``) the former rule applies: signatures fitted on training segments, scored by
the held-out residual power they explain relative to the joint's drive-torque power."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.data import Data
from legged_badminton.sysid.equation import EquationError, equation_error

SCREEN_MIN = 1e-3  # explained torque power (relative to the drive torque) an effect needs to be tried
JOINT_MIN = 0.05  # per-joint share for the joint to be part of a hypothesis
JOINT_POWER = 1e-3  # ... and explained power relative to the drive torque power (effect torque >~3 % of it)
# cross-validated screen: output-error visibility, (explained torque / kp)^2 over the numerical floor
VISIBLE_MIN = 1.0  # per joint, for the joint to be part of a hypothesis
CV_FOLDS = 6  # experiments are dealt round-robin into this many folds
POOL = 6  # top screened effects whose seeds are checked in the replay (and whose linear pairs get a joint seed)


@dataclass
class EffectScreen:
    share: np.ndarray  # (J,) held-out share of the residual the signature explains
    seed: dict  # training-segment estimate {param: value(s)}, the seed of the output-error fit
    explained: np.ndarray = None  # (J,) share x residual power / drive-torque power, or the visibility
    score: float = 0.0  # sum of ``explained`` (over the proposed joints for the cross-validated screen)
    joints: list = None  # joints where the effect explains enough to be part of a hypothesis
    share_cv: np.ndarray | None = None  # (J,) out-of-fold share over the whole recording


@dataclass
class Screen:
    effects: dict[str, EffectScreen]
    residual: np.ndarray  # (T, J) filtered equation-error residual
    tau_pd: np.ndarray  # (T, J) nominal drive torque
    rel_power: np.ndarray  # (J,) held-out residual power / drive-torque power
    tau_max: np.ndarray  # (J,) largest nominal drive torque

    cv: bool = False  # scored by cross-validated visibility (else by the split's torque share)

    def candidates(self, top_k: int, exclude=()) -> list[str]:
        """The top ``top_k`` effects by score above the threshold that name a joint (robot-level: any)."""
        ranked = sorted(fx.EFFECTS, key=lambda n: -self.effects[n].score)
        low = VISIBLE_MIN if self.cv else SCREEN_MIN
        return [n for n in ranked if n not in exclude and self.effects[n].score > low
                and (fx.LIB[n].per_joint is False or self.effects[n].joints)][:top_k]


class _Fitter:
    """Signature fits on training rows ``tr``, scored on held-out rows ``ho``."""

    def __init__(self, ee: EquationError, tr: np.ndarray, ho: np.ndarray):
        self.ee, self.tr, self.ho = ee, tr, ho
        r = ee.r
        self.sse0_tr = np.sum(r[tr] ** 2, axis=0) + 1e-12
        self.sse0_ho = np.sum(r[ho] ** 2, axis=0) + 1e-12

    def linear(self, sig: fx.Linear) -> EffectScreen:
        r, tr, ho, sm = self.ee.r, self.tr, self.ho, self.ee.sm
        cols = [sm(c) for c in sig.columns(self.ee)]
        J = r.shape[1]
        share, coef = np.zeros(J), np.zeros((J, len(cols)))
        for j in range(J):
            X = np.stack([c[:, j] for c in cols], axis=1)
            c, *_ = np.linalg.lstsq(X[tr], r[tr, j], rcond=None)
            coef[j] = c
            share[j] = 1 - np.sum((r[ho, j] - X[ho] @ c) ** 2) / self.sse0_ho[j]
        return EffectScreen(share, sig.seed(coef))

    def profile(self, sig: fx.Profile) -> EffectScreen:
        r, tr, ho, sm, ee = self.ee.r, self.tr, self.ho, self.ee.sm, self.ee
        grid = sig.grid(ee)
        preds = [sm(sig.predict(ee, v)) for v in grid]
        J = r.shape[1]
        if sig.per_joint:
            sse = np.array([np.sum((r[tr] - p[tr]) ** 2, axis=0) for p in preds])  # (G, J)
            best = np.argmin(sse, axis=0)
            share = np.array([1 - np.sum((r[ho, j] - preds[best[j]][ho, j]) ** 2) / self.sse0_ho[j] for j in range(J)])
            return EffectScreen(share, sig.seed(ee, np.asarray(grid)[best]))
        sse = np.array([np.sum(np.sum((r[tr] - p[tr]) ** 2, axis=0) / self.sse0_tr) for p in preds])
        b = int(np.argmin(sse))
        share = 1 - np.sum((r[ho] - preds[b][ho]) ** 2, axis=0) / self.sse0_ho
        if sig.joints is not None:
            mask = np.zeros(J, bool)
            mask[sig.joints(ee)] = True
            share = np.where(mask, share, 0.0)
        return EffectScreen(share, sig.seed(ee, grid[b]))

    def robot_linear(self, sig: fx.RobotLinear) -> EffectScreen:
        r, tr, ho = self.ee.r, self.tr, self.ho
        col = self.ee.sm(sig.column(self.ee))
        a = np.sum(np.sum(col[tr] * r[tr], axis=0) / self.sse0_tr) / max(
            np.sum(np.sum(col[tr] ** 2, axis=0) / self.sse0_tr), 1e-12)
        share = 1 - np.sum((r[ho] - a * col[ho]) ** 2, axis=0) / self.sse0_ho
        return EffectScreen(share, sig.seed(a))

    def run(self, sig) -> EffectScreen:
        if isinstance(sig, fx.Linear):
            return self.linear(sig)
        if isinstance(sig, fx.Profile):
            return self.profile(sig)
        return self.robot_linear(sig)


class _CrossValidated:
    """Out-of-fold predictions of each signature over the whole recording (folds of whole experiments)."""

    def __init__(self, ee: EquationError, seg: np.ndarray, n_folds: int = CV_FOLDS):
        self.ee = ee
        ids, inv = np.unique(seg, return_inverse=True)
        self.fold = (inv % min(n_folds, len(ids))).astype(int)  # experiment k -> fold k mod n
        self.seg_inv, self.n_seg = inv, len(ids)

    def _oof(self, fit_predict) -> np.ndarray:
        out = np.zeros_like(self.ee.r)
        for f in np.unique(self.fold):
            test = self.fold == f
            out[test] = fit_predict(~test, test)
        return out

    def run(self, sig) -> np.ndarray:
        r, sm, ee = self.ee.r, self.ee.sm, self.ee
        J = r.shape[1]
        if isinstance(sig, fx.Linear):
            cols = [sm(c) for c in sig.columns(ee)]

            def fp(tr, te):
                pred = np.zeros((int(te.sum()), J))
                for j in range(J):
                    X = np.stack([c[:, j] for c in cols], axis=1)
                    c, *_ = np.linalg.lstsq(X[tr], r[tr, j], rcond=None)
                    pred[:, j] = X[te] @ c
                return pred
            return self._oof(fp)
        if isinstance(sig, fx.Profile):
            preds = np.stack([sm(sig.predict(ee, v)) for v in sig.grid(ee)])  # (G, T, J)
            mask = np.ones(J, bool)
            if sig.joints is not None:
                mask[:] = False
                mask[sig.joints(ee)] = True

            def fp(tr, te):
                sse = np.sum((r[None, tr] - preds[:, tr]) ** 2, axis=1)  # (G, J)
                if sig.per_joint:
                    best = np.argmin(sse, axis=0)
                    return np.stack([preds[best[j], te, j] for j in range(J)], axis=1)
                b = int(np.argmin(np.sum(sse[:, mask] / (np.sum(r[tr][:, mask] ** 2, axis=0) + 1e-12), axis=1)))
                return np.where(mask[None], preds[b, te], 0.0)
            return self._oof(fp)
        col = sm(sig.column(ee))

        def fp(tr, te):
            w = 1.0 / (np.sum(r[tr] ** 2, axis=0) + 1e-12)
            a = np.sum(np.sum(col[tr] * r[tr], axis=0) * w) / max(np.sum(np.sum(col[tr] ** 2, axis=0) * w), 1e-30)
            return a * col[te]
        return self._oof(fp)

    def visibility(self, pred: np.ndarray, kp: np.ndarray, floor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Out-of-fold share per joint, and the visibility: explained torque power over kp^2 and the floor,
        over the whole recording or in the second most affected experiment, whichever is larger (an effect
        acting in a few experiments is not averaged away; one experiment alone is not enough)."""
        r = self.ee.r
        gain = r**2 - (r - pred) ** 2  # (T, J) explained power per sample
        share = np.sum(gain, axis=0) / (np.sum(r**2, axis=0) + 1e-30)
        per_seg = np.zeros((self.n_seg, r.shape[1]))
        np.add.at(per_seg, self.seg_inv, gain)
        per_seg /= np.bincount(self.seg_inv, minlength=self.n_seg)[:, None]
        second = np.sort(per_seg, axis=0)[-2] if self.n_seg >= 2 else per_seg[0]
        power = np.maximum(np.maximum(np.mean(gain, axis=0), second), 0.0)
        return share, power / (kp**2 + 1e-30) / (floor + 1e-30)


def joint_seed(ee: EquationError, rows: np.ndarray, effects: dict[str, list[int]]) -> dict[str, dict] | None:
    """Seeds for several effects fitted together: per joint, one least squares of the residual on the
    ``Linear`` columns of every effect acting there (rows ``rows``). Two effects whose columns overlap, such
    as friction's tanh(v/0.02) and damping's v, are separated here, where each effect's column alone absorbs
    the other. None unless every effect has a ``Linear`` signature and a joint."""
    sigs = {e: fx.LIB[e].screen for e in effects}
    if len(effects) < 2 or not all(isinstance(s, fx.Linear) and effects[e] for e, s in sigs.items()):
        return None
    cols = {e: [ee.sm(c) for c in s.columns(ee)] for e, s in sigs.items()}
    coef = {e: np.zeros((ee.r.shape[1], len(c))) for e, c in cols.items()}
    for j in sorted({j for js in effects.values() for j in js}):
        act = [e for e in effects if j in effects[e]]
        X = np.stack([c[rows, j] for e in act for c in cols[e]], axis=1)
        c, *_ = np.linalg.lstsq(X, ee.r[rows, j], rcond=None)
        k = 0
        for e in act:
            coef[e][j] = c[k:k + len(cols[e])]
            k += len(cols[e])
    return {e: sigs[e].seed(coef[e]) for e in effects}


def screen(data: Data, ee: EquationError | None = None, floor: np.ndarray | None = None) -> Screen:
    """Per effect and joint: the training-segment parameter estimate (seed for the output-error fit) and the
    score that decides whether it is fitted. ``floor`` (J,) [rad^2]: the replay's numerical floor per joint;
    given, the score is the cross-validated output-error visibility (module docstring)."""
    ee = equation_error(data) if ee is None else ee
    tr, ho = ~data.heldout, data.heldout
    fitter = _Fitter(ee, tr, ho)
    out = {name: fitter.run(e.screen) for name, e in fx.LIB.items()}
    rel = fitter.sse0_ho / (np.sum(ee.sm(ee.tau0)[ho] ** 2, axis=0) + 1e-12)
    if floor is not None:
        cv = _CrossValidated(ee, data.seg)
        for name, o in out.items():
            share, vis = cv.visibility(cv.run(fx.LIB[name].screen), data.kp, floor)
            o.share_cv, o.explained = share, vis
            ok = (share > JOINT_MIN) & (vis > VISIBLE_MIN)
            o.joints = [int(j) for j in np.flatnonzero(ok)] if fx.LIB[name].per_joint else []
            o.score = float(np.sum(vis[ok])) if fx.LIB[name].per_joint else float(np.sum(vis[share > JOINT_MIN]))
        return Screen(out, ee.r, ee.tau0, rel, np.max(np.abs(ee.tau0), axis=0), cv=True)
    # scale-aware score: held-out residual power explained, relative to the drive torque's power on that
    # joint (a share of a residual that is itself tiny next to the torque the joint carries says little)
    for name, o in out.items():
        o.explained = np.clip(o.share, 0, None) * rel
        o.score = float(np.sum(o.explained))
        o.joints = [int(j) for j in np.flatnonzero((o.share > JOINT_MIN) & (o.explained > JOINT_POWER))]
        if not fx.LIB[name].per_joint:
            o.joints = []
    return Screen(out, ee.r, ee.tau0, rel, np.max(np.abs(ee.tau0), axis=0))
