"""CMA-ES (pycma) over effect parameters, several hypotheses in lock-step, each population as parallel worlds.

A hypothesis is a set of (effect, joints). Its search vector lives in [0, 1]^n (each coordinate mapped
linearly to the effect's bounds), so one step size fits all units. Every generation all hypotheses'
populations are evaluated in one batched replay (population × windows worlds).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cma
import numpy as np

from legged_badminton.sysid.effects import LIB


LOG_PARAMS = ("limit",)  # scale parameters searched on a log axis (a limit may sit anywhere in decades)


def _from_unit(x: float, lo: float, hi: float, pname: str) -> float:
    if pname in LOG_PARAMS and lo > 0:
        return float(lo * (hi / lo) ** x)
    return float(lo + x * (hi - lo))


def _to_unit(v: float, lo: float, hi: float, pname: str) -> float:
    if pname in LOG_PARAMS and lo > 0:
        return float(np.log(v / lo) / np.log(hi / lo))
    return float((v - lo) / (hi - lo))


def _slope(x: float, lo: float, hi: float, pname: str) -> float:
    """d value / d x of the coordinate map at x."""
    if pname in LOG_PARAMS and lo > 0:
        return float(_from_unit(x, lo, hi, pname) * np.log(hi / lo))
    return float(hi - lo)


@dataclass
class Hypothesis:
    effects: dict[str, list[int]]  # effect -> joint indices it acts on (robot-level effects: [])
    n_joints: int
    seed: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # effect -> param -> (J,) or scalar
    upper_override: dict[tuple[str, str], float] = field(default_factory=dict)
    # per-joint search bounds (effect, param, joint) -> (lower, upper), e.g. a torque limit scaled to the
    # torque that joint actually carries
    joint_bounds: dict[tuple[str, str, int], tuple[float, float]] = field(default_factory=dict)
    # a seed is kept this far (unit coordinates) inside the bounds, except where it is the effect's null value,
    # which is kept exactly: 2 % of friction's range is 0.2 N m, a stiction that stalls a wrist (a seed of zero
    # on a joint the screen proposed made the whole seed fit 20x worse than the nominal). 0: no margin at all
    seed_margin: float = 0.02

    def coords(self) -> list[tuple[str, str, int | None, float, float]]:
        """(effect, param, joint or None, lower, upper) per search coordinate."""
        out = []
        for eff, joints in self.effects.items():
            e = LIB[eff]
            for pi, pname in enumerate(e.params):
                lo, hi = e.lower[pi], self.upper_override.get((eff, pname), e.upper[pi])
                if e.per_joint:
                    out += [(eff, pname, j, *self.joint_bounds.get((eff, pname, j), (lo, hi))) for j in joints]
                else:
                    out.append((eff, pname, None, lo, hi))
        return out

    def decode(self, x: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
        """Search vector -> {effect: {param: value}} with null values on untouched joints."""
        out: dict[str, dict[str, np.ndarray]] = {}
        for eff in self.effects:
            e = LIB[eff]
            out[eff] = {p: (np.full(self.n_joints, e.null[i]) if e.per_joint else float(e.null[i]))
                        for i, p in enumerate(e.params)}
        for xi, (eff, pname, j, lo, hi) in zip(np.clip(x, 0, 1), self.coords()):
            v = _from_unit(xi, lo, hi, pname)
            if j is None:
                out[eff][pname] = float(v)
            else:
                out[eff][pname][j] = v
        return out

    def encode(self, params: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
        x, at_null = [], []
        for eff, pname, j, lo, hi in self.coords():
            null = LIB[eff].null[LIB[eff].params.index(pname)]
            v = params.get(eff, {}).get(pname)
            if v is None:  # not given: the effect's null value (a scalar, also for per-joint parameters)
                v = null
            v = float(v if j is None or np.ndim(v) == 0 else np.asarray(v)[j])
            at_null.append(v == null)
            v = (hi if v > 0 else lo) if not np.isfinite(v) else v  # +inf (no limit) -> the loosest bound
            x.append(_to_unit(min(max(v, lo), hi), lo, hi, pname))
        x = np.clip(np.array(x), 0.0, 1.0)
        return np.where(at_null, x, np.clip(x, self.seed_margin, 1.0 - self.seed_margin))

    def label(self) -> str:
        return "+".join(self.effects)


def fit_lockstep(hyps: list[Hypothesis], cost_fn, generations: int = 15, popsize: int | None = None,
                 sigma0: float = 0.15, seed: int = 1) -> list[dict]:
    """Run one CMA-ES per hypothesis; ``cost_fn(list of (hyp index, params)) -> costs`` evaluates all
    candidates of a generation in one batch. Returns per hypothesis the best params, cost and std."""
    ess = []
    for h in hyps:
        x0 = h.encode(h.seed)
        opts = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "tolfun": 1e-6}
        if popsize:
            opts["popsize"] = popsize
        ess.append(cma.CMAEvolutionStrategy(x0, sigma0, opts))
    best = [(np.inf, h.encode(h.seed)) for h in hyps]
    dead: set[int] = set()
    for g in range(generations):
        active = [i for i, es in enumerate(ess) if i not in dead and not es.stop()]
        if not active:
            break
        asks = {i: ess[i].ask() for i in active}
        batch = [(i, hyps[i].decode(np.asarray(x))) for i in active for x in asks[i]]
        if g == 0:
            # the seed itself is a candidate too (e.g. a single fit's optimum that seeds a pair fit): evaluated
            # with the first generation, kept as the best so far, not told to CMA-ES
            batch += [(i, hyps[i].decode(best[i][1])) for i in active]
        costs = cost_fn(batch)
        if g == 0:
            for m, i in enumerate(active):
                best[i] = (float(costs[len(costs) - len(active) + m]), best[i][1])
        k = 0
        for i in active:
            c = costs[k:k + len(asks[i])]
            k += len(asks[i])
            j = int(np.argmin(c))
            if c[j] < best[i][0]:
                best[i] = (float(c[j]), np.asarray(asks[i][j]))
            try:
                ess[i].tell(asks[i], list(map(float, c)))
            except ValueError:
                # pycma can fail to rescale its step size on 1-D problems at the bounds; keep the best so far
                # (the Levenberg-Marquardt polish continues from it)
                dead.add(i)
    out = []
    for h, es, (c, x) in zip(hyps, ess, best):
        # search-distribution spread at the end, mapped to physical units (a scale of how well the data
        # pin the parameter; not a formal confidence interval)
        std = es.sigma * np.sqrt(np.diag(es.C)) if hasattr(es, "C") else np.full(len(x), es.sigma)
        hi = h.decode(np.clip(x + std, 0, 1))
        lo = h.decode(np.clip(x - std, 0, 1))
        with np.errstate(invalid="ignore"):  # an infinite (inactive) limit has no finite spread: NaN
            unc = {e: {p: np.abs(np.asarray(hi[e][p], float) - np.asarray(lo[e][p], float)) / 2 for p in hi[e]}
                   for e in hi}
        out.append({"params": h.decode(x), "cost": c, "std": unc, "x": x})
    return out


def polish(hyps: list[Hypothesis], results: list[dict], resid_fn, iters: int = 2, step: float = 2e-3) -> None:
    """Levenberg-Marquardt refinement of the CMA-ES optimum and its uncertainty, all hypotheses batched.

    ``resid_fn(list of (hyp index, params)) -> (B, W, M)`` returns each candidate's normalised residual on
    each of W fitting windows (M samples × joints); the cost is its mean square (the CMA-ES cost). The
    Jacobian is taken by forward differences in the search coordinates. The parameter covariance is the
    cluster-robust sandwich H⁻¹ (Σ_w g_w g_wᵀ) H⁻¹ with H = JᵀJ and g_w = J_wᵀ r_w: windows are the
    independent units (samples inside a window are strongly autocorrelated), so no noise model is assumed.
    Updates each result in place: params, x, cost, std (SI, per parameter) and corr (search-space
    correlation matrix with the coordinate labels in ``coords``).
    """
    if not hyps:
        return
    xs = [np.asarray(r["x"], float) for r in results]
    for it in range(iters + 1):
        batch, slices, signs = [], [], []
        for i, (h, x) in enumerate(zip(hyps, xs)):
            start = len(batch)
            batch.append((i, h.decode(x)))
            sg = []
            for k in range(len(x)):
                s = step if x[k] + step <= 1.0 else -step
                xk = x.copy()
                xk[k] += s
                batch.append((i, h.decode(xk)))
                sg.append(s)
            slices.append((start, len(batch)))
            signs.append(np.array(sg))
        R = np.asarray(resid_fn(batch))  # (B, W, M)
        props, owners = [], []
        for i, (h, x) in enumerate(zip(hyps, xs)):
            a, b = slices[i]
            r0 = R[a]  # (W, M)
            Jw = (R[a + 1:b] - r0[None]) / signs[i][:, None, None]  # (p, W, M)
            W, M = r0.shape
            Jm = Jw.reshape(len(x), W * M).T  # (W*M, p)
            rv = r0.reshape(-1)
            H = Jm.T @ Jm
            g = Jm.T @ rv
            results[i]["cost"] = float(np.mean(rv**2))
            results[i]["x"], results[i]["params"] = x.copy(), h.decode(x)
            if it == iters:
                Hi = np.linalg.pinv(H)
                gw = np.einsum("pwm,wm->wp", Jw, r0)  # per-window score contributions
                meat = gw.T @ gw * W / max(W - 1, 1)
                cov = Hi @ meat @ Hi
                sd = np.sqrt(np.clip(np.diag(cov), 0, None))
                with np.errstate(invalid="ignore", divide="ignore"):
                    corr = cov / np.outer(sd, sd)
                corr = np.nan_to_num(corr)
                coords = h.coords()
                std = {e: {p: (np.zeros(h.n_joints) if LIB[e].per_joint else 0.0) for p in LIB[e].params}
                       for e in h.effects}
                for k, (eff, pname, j, lo, hi) in enumerate(coords):
                    v = sd[k] * _slope(x[k], lo, hi, pname)  # delta method through the coordinate map
                    if j is None:
                        std[eff][pname] = float(v)
                    else:
                        std[eff][pname][j] = v
                results[i]["std"] = std
                results[i]["corr"] = corr
                results[i]["coords"] = [(e, p, j) for e, p, j, _, _ in coords]
                continue
            D = np.diag(np.diag(H)) + 1e-12 * np.eye(len(x))
            for lam in (1e-3, 1e-1, 1.0):
                dx = -np.linalg.solve(H + lam * D, g)
                props.append((i, h.decode(np.clip(x + dx, 0, 1))))
                owners.append((i, np.clip(x + dx, 0, 1)))
        if it == iters:
            break
        Rp = np.asarray(resid_fn(props))
        costs = np.mean(Rp.reshape(len(props), -1) ** 2, axis=1)
        for i in range(len(hyps)):
            cands = [(c, xx) for c, (o, xx) in zip(costs, owners) if o == i]
            c, xx = min(cands, key=lambda t: t[0])
            if c < results[i]["cost"]:
                xs[i] = xx
