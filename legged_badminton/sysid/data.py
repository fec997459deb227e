"""The prepared recording (``Data``) and its replay windows: multiple-shooting windows re-initialised from
measured states, replayed in one batched Newton model, and their squared output errors."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from legged_badminton.sysid import effects as fx
from legged_badminton.sysid.recording import Recording
from legged_badminton.sysid.sim import BatchedReplay, Nominal, RobotSpec, choose_substeps, null_params, with_gains

FIT_WINDOW = 0.5  # [s] multiple-shooting window for fitting
EVAL_WINDOW = 1.0  # [s] window for held-out RMSE
MAX_FIT_WINDOWS = 8


@dataclass
class Data:
    rec: Recording
    spec: RobotSpec
    nominal: Nominal
    kp: np.ndarray
    kd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qd_cmd: np.ndarray
    seg: np.ndarray
    heldout: np.ndarray  # (T,) bool
    sh: int
    el: int
    replays: dict = field(default_factory=dict)
    # effects already accepted, for the equation error of a second-effect screen (see ``equation.given``)
    extra_mass: float = 0.0
    half_width: np.ndarray | None = None
    delay: np.ndarray | None = None

    @property
    def dt(self):
        return self.rec.dt

    @property
    def n_joints(self) -> int:
        return len(self.spec.joint_names)

    def replay(self, n_worlds: int, substep_factor: int = 1) -> BatchedReplay:
        # models are cached per size; building one costs seconds on CPU
        key = (n_worlds, substep_factor)
        if key not in self.replays:
            spec = with_gains(self.spec, self.kp, self.kd)
            sub = choose_substeps(spec, self.dt) * substep_factor
            self.replays[key] = BatchedReplay(spec, self.nominal, n_worlds, self.dt, substeps=sub)
        return self.replays[key]


def prepare(rec: Recording, spec: RobotSpec, nominal: Nominal) -> Data:
    T = len(rec.t)
    dt = rec.dt
    win = int(max(7, round(0.03 / dt)) // 2 * 2 + 1)  # ~30 ms smoothing, odd length
    qd = rec.qd if rec.qd is not None else savgol_filter(rec.q, win, 3, deriv=1, delta=dt, axis=0)
    qdd = savgol_filter(rec.q, win, 3, deriv=2, delta=dt, axis=0)
    if rec.segment is not None and len(np.unique(rec.segment)) >= 3:
        seg = rec.segment
    else:
        seg = (np.floor((rec.t - rec.t[0]) / 3.0)).astype(int)
        if len(np.unique(seg)) < 3:
            seg = (np.arange(T) * 3 // T).astype(int)
    ids = np.unique(seg)
    heldout = np.isin(seg, ids[1::3])
    kp = rec.kp if rec.kp is not None else spec.kp
    kd = rec.kd if rec.kd is not None else spec.kd
    names = spec.joint_names
    sh, el = (names.index(spec.belt_pair[0]), names.index(spec.belt_pair[1])) if spec.belt_pair else (-1, -1)
    return Data(rec, spec, nominal, np.asarray(kp, float), np.asarray(kd, float), rec.q, qd, qdd,
                rec.qd_cmd if rec.qd_cmd is not None else np.zeros_like(rec.q), seg, heldout, sh, el)


def windows(data: Data, length: float, heldout: bool) -> np.ndarray:
    """Start samples of non-overlapping windows inside contiguous runs of the chosen split.

    Consecutive segments of the same split are joined (a window may span their boundary) unless the logged
    position jumps there (separately recorded experiments glued together): a step larger than 10x the 99.9th
    percentile of per-sample steps breaks the run."""
    n = int(round(length / data.dt))
    starts = []
    T = len(data.seg)
    step = np.max(np.abs(np.diff(data.q, axis=0)), axis=1)
    jump = step > 10 * np.percentile(step, 99.9) + 1e-12
    brk = (np.diff(data.heldout.astype(int)) != 0) | ((np.diff(data.seg) != 0) & jump)
    bounds = np.flatnonzero(brk) + 1
    edges = np.concatenate([[0], bounds, [T]])
    for a, b in zip(edges[:-1], edges[1:]):
        if bool(data.heldout[a]) != heldout:
            continue
        k = a
        while k + n + 1 <= b:
            starts.append(k)
            k += n
    return np.array(starts, dtype=int)


def fit_windows(data: Data, residual: np.ndarray) -> np.ndarray:
    """Start samples of the (at most MAX_FIT_WINDOWS) 0.5 s fitting windows in the training split.

    Half where the nominal replay misses the measurement most (a missing effect that acts only in some
    conditions, e.g. a torque limit in fast swings, shows there), half spread evenly over the training data
    (so a fit may not buy those at the expense of ordinary motion). Informative = large output error of the
    nominal, or large equation-error residual (local in time: it shows where an effect acts even when the
    free-run error of that window stays small)."""
    n_fit = int(round(FIT_WINDOW / data.dt))
    fit_starts = windows(data, FIT_WINDOW, heldout=False)
    if len(fit_starts) <= MAX_FIT_WINDOWS:
        return fit_starts
    e_all = window_errors(data, replay_windows(data, [{}], fit_starts, n_fit), fit_starts)[0]
    r_all = np.stack([np.mean(residual[k:k + n_fit] ** 2, axis=0) for k in fit_starts])
    score = np.maximum(np.max(e_all / (np.mean(e_all, axis=0) + 1e-18), axis=1),
                       np.max(r_all / (np.mean(r_all, axis=0) + 1e-18), axis=1))
    top = list(np.argsort(score)[::-1][:MAX_FIT_WINDOWS // 2])
    rest = [i for i in range(len(fit_starts)) if i not in top]
    even = [rest[i] for i in np.linspace(0, len(rest) - 1, MAX_FIT_WINDOWS - len(top)).round().astype(int)]
    return fit_starts[np.sort(np.array(top + even, dtype=int))]


def covering_windows(mask: np.ndarray, n: int) -> np.ndarray:
    """Start samples of n-sample windows that cover every contiguous run of ``mask`` (T,): tiled from the
    run's start, plus one window ending at the run's end when a tail is left (it overlaps the previous
    one). Used for the held-out experiment of a cross-validation fold, scored as one unit."""
    starts: list[int] = []
    T = len(mask)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for a, b in zip(edges[0::2], edges[1::2]):
        last = min(b, T) - 1 - n  # a window's samples are k0+1 .. k0+n, inside [a, b)
        if last < a:
            continue
        run = list(range(a, last + 1, n))
        if run[-1] < last:
            run.append(last)
        starts += run
    return np.array(starts, dtype=int)


def _bucket(n: int) -> int:
    """World counts are rounded up (padding worlds replay the nominal) so few model sizes get built."""
    if n <= 64:
        return 1 << max(int(np.ceil(np.log2(max(n, 1)))), 3)
    return int(np.ceil(n / 64) * 64)


def replay_windows(data: Data, params_list: list[dict], starts: np.ndarray, n: int,
                   substep_factor: int = 1) -> np.ndarray:
    """Replay windows for every parameter set: (P, W, n, J) measured-frame positions."""
    P, W = len(params_list), len(starts)
    return np.stack(replay_sets(data, [(p, starts) for p in params_list], n, substep_factor)).reshape(
        P, W, n, data.n_joints)


def replay_sets(data: Data, items: list[tuple[dict, np.ndarray]], n: int, substep_factor: int = 1) -> list[np.ndarray]:
    """One batched replay of several (parameter set, window starts) pairs, each with its own windows (the
    folds of segment cross-validation): a list of (W_i, n, J) measured-frame positions."""
    sizes = [len(st) for _, st in items]
    tot = int(sum(sizes))
    N = _bucket(tot)
    rep = data.replay(N, substep_factor)
    base = null_params(N, data.n_joints)
    k = 0
    for p, st in items:
        for _ in range(len(st)):
            fx.to_sim(p, base, k)
            k += 1
    rep.set_params(base, data.kp, data.kd)
    k0 = np.concatenate([np.asarray(st, int) for _, st in items] + [np.full(N - tot, items[0][1][0], int)])
    q0, qd0 = data.q[k0], data.qd[k0]
    q = rep.run(data.rec.t, data.rec.q_cmd, data.qd_cmd, k0, n, q0, qd0).q
    return np.split(q[:tot], np.cumsum(sizes)[:-1])


def measured(data: Data, starts: np.ndarray, n: int) -> np.ndarray:
    """Measured positions of windows (W, n, J): samples k0+1 .. k0+n."""
    return data.q[np.asarray(starts)[:, None] + 1 + np.arange(n)[None, :]]


def window_errors(data: Data, sim_q: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Squared error per (P, W, J), averaged over the window samples."""
    return np.mean((sim_q - measured(data, starts, sim_q.shape[2])[None]) ** 2, axis=2)
