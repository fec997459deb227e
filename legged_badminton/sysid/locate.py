"""Where the mismatch concentrates: per joint, per time window, per frequency band and per condition.

Works on the equation-error torque residual (local in time, does not drift) normalised per joint by its
median window level, so joints with different torque scales compare.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import welch

BANDS = ((0.0, 0.5), (0.5, 2.0), (2.0, 5.0), (5.0, 20.0), (20.0, 200.0))


def locate(t: np.ndarray, r: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, joint_names,
           window: float = 1.0, top: int = 10) -> dict:
    """Mismatch windows, band powers and condition ratios of the residual ``r`` (T, J)."""
    dt = float(np.median(np.diff(t)))
    n = max(int(round(window / dt)), 8)
    T, J = r.shape
    nw = T // n
    rw = np.sqrt(np.mean(r[: nw * n].reshape(nw, n, J) ** 2, axis=1))  # (W, J) window RMS
    level = np.median(rw, axis=0) + 1e-12
    score = rw / level[None]  # 1 = typical level of that joint
    flat = np.argsort(score, axis=None)[::-1][:top]
    mismatch = []
    for f in flat:
        w, j = divmod(int(f), J)
        if score[w, j] < 1.5:
            break
        mismatch.append({"joint": joint_names[j], "t_start": float(t[w * n]), "t_end": float(t[min((w + 1) * n, T - 1)]),
                         "score": round(float(score[w, j]), 3)})
    # conditions: residual RMS inside each condition relative to the joint's overall RMS
    speed = np.abs(qd)
    conds = {
        "velocity_reversal": np.abs(qd) < 0.05 * (np.percentile(speed, 95, axis=0) + 1e-9),
        "high_speed": speed > np.percentile(speed, 80, axis=0),
        "high_acceleration": np.abs(qdd) > np.percentile(np.abs(qdd), 80, axis=0),
    }
    moving = speed > 0.1 * (np.percentile(speed, 95, axis=0) + 1e-9)
    conds["static"] = ~moving
    other = np.stack([np.any(np.delete(moving, j, axis=1), axis=1) & ~moving[:, j] for j in range(J)], axis=1)
    conds["other_joint_moving"] = other
    rms = np.sqrt(np.mean(r**2, axis=0)) + 1e-12
    conditions = {}
    for name, mask in conds.items():
        vals = {}
        for j in range(J):
            m = mask[:, j]
            vals[joint_names[j]] = round(float(np.sqrt(np.mean(r[m, j] ** 2)) / rms[j]), 3) if m.sum() > 10 else None
        conditions[name] = vals
    f, p = welch(r, fs=1.0 / dt, nperseg=min(256, T), axis=0)
    bands = {}
    for lo, hi in BANDS:
        m = (f >= lo) & (f < hi)
        bands[f"{lo:g}-{hi:g}Hz"] = {joint_names[j]: round(float(p[m, j].sum() / (p[:, j].sum() + 1e-20)), 3)
                                     for j in range(J)}
    joint_share = (rms**2 / np.sum(rms**2 / level**2 * level**2)).tolist()
    return {"mismatch": mismatch, "window_score": score, "window_t": t[: nw * n : n], "bands": bands,
            "conditions": conditions, "joint_rms": {joint_names[j]: float(rms[j]) for j in range(J)},
            "joint_share": joint_share}
