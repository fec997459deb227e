"""Report directory: report.json, report.md and PNG plots (time overlays, joint x time residual map, FRF).

Every file is staged under a temporary name in the report directory and renamed into place at the end
(``outputs.OutputDir``), so a failure leaves nothing half-written; an existing directory is only ever one of
this tool's own reports (checked by ``outputs.check_dir`` before any computation) and is never deleted.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.signal import csd, welch

from legged_badminton.sysid.diagnose import Diagnosis
from legged_badminton.sysid.locate import locate
from legged_badminton.sysid.outputs import TOOL, OutputDir


def build(diag: Diagnosis, real_path: str, nominal: str) -> dict:
    d = diag.data
    names = d.spec.joint_names
    loc = locate(d.rec.t, diag.screen.residual, d.q, d.qd, d.qdd, names)
    return {
        "tool": TOOL,
        "recording": str(real_path), "robot": d.spec.name, "nominal": nominal,
        "nominal_effects_present": list(d.nominal.present),
        "mismatch": loc["mismatch"], "conditions": loc["conditions"], "bands": loc["bands"],
        "hypotheses": diag.hypotheses, "selected": diag.selected,
        "verdict": diag.verdict.text, "verdict_kind": diag.verdict.kind, "verdict_detail": diag.verdict.to_dict(),
        "retuned": diag.retuned, "confounds": diag.confounds, "rmse": diag.rmse, "split": diag.split,
        "numerical_floor": diag.floor, "signature_after_fit": diag.signatures,
        "decision_rule": ("held-out windows where the hypothesis' replay differs from the base's by more than the"
                          " base replay's own time-step error (floor f) are informative; over them the pooled ratio"
                          " R = sum(MSE_base + f) / sum(MSE_hyp + f) is <= 2 for a term that is not present (it can at"
                          " most absorb f). Selected when log R with any one informative window left out exceeds"
                          " log 2, the pooled MSE gain exceeds the floor and the overall held-out RMSE improves. A"
                          " second effect (screened again on the residual the first leaves) must pass the same test"
                          " against the nominal, each single fit, the selected single and the pair without either"
                          " effect; of rivals the held-out data cannot separate, the one with fewer parameters is taken"),
        "units": {"friction": "N·m", "damping": "N·m·s/rad", "armature": "kg·m²", "delay": "s", "width": "rad",
                  "limit": "N·m", "ratio": "-", "mass": "kg", "kp_scale": "-", "kd_scale": "-", "offset": "rad"},
    }, loc


def _markdown(rep: dict) -> str:
    L = [f"# Sim-to-real diagnosis: {rep['recording']}", "", f"Nominal model: `{rep['nominal']}`. "
         f"**Verdict: {rep['verdict']}.**", ""]
    fl = rep["numerical_floor"]
    L += [f"Numerical floor of the nominal replay (time-step error, Richardson): RMSE {fl['rmse']:.2e} rad.", ""]
    vd = rep["verdict_detail"]
    of = vd["over_floor"]
    L += [f"Error relative to the floor (pooled MSE / floor, leave-one-window-out minimum): nominal "
          f"{of['nominal']['heldout']:.1f}x held-out, {of['nominal']['train']:.1f}x training; fitted "
          f"{of['fitted']['heldout']:.1f}x held-out, {of['fitted']['train']:.1f}x training (a complete model leaves "
          "about 1x; up to 2x cannot be told from numerics).", ""]
    if vd["where"]:
        w = vd["where"]
        L += ["## Where the unexplained mismatch sits", ""]
        L += [f"- joint {j['joint']}: {j['over_floor']:.1f}x the floor" for j in w["joints"]]
        L += [f"- t {x['t_start']:.2f}-{x['t_end']:.2f} s (experiment {x['experiment']}, {x['split']}): {x['joint']} "
              f"{x['over_floor']:.0f}x the floor" for x in w["windows"]]
        for j, b in w["bands"].items():
            L.append(f"- {j} error by band: " + ", ".join(f"{k} {v:.0%}" for k, v in b.items()))
        for j, c in w["conditions"].items():
            L.append(f"- {j} error RMS in condition / overall: " + ", ".join(f"{k} {v:.2f}" for k, v in c.items()))
        for d in w.get("leads", []):
            L.append(f"- lead, not evidence: {d['hypothesis']} removes {d['share']:.0%} of the held-out MSE, but "
                     f"the improvement rests on one held-out window or experiment ({d['windows']} informative); "
                     "record more experiments that excite it")
        L.append("")
    L += ["## Selected effects", ""]
    if not rep["selected"]:
        L.append("None: no candidate's held-out improvement cleared the numerical-floor bound (log 2) with any one window left out.")
    for s in rep["selected"] + rep.get("retuned", []):
        ev = s["evidence"]
        tag = " (already in the nominal: parameter re-tuned, not missing)" if s in rep.get("retuned", []) else ""
        L.append(f"- **{s['effect']}**{tag} on {', '.join(s['joints'])}: held-out RMSE {ev['rmse_base']:.2e} -> "
                 f"{ev['rmse_hyp']:.2e} rad; pooled log-ratio {ev['log_ratio']:.2f} (leave-one-window-out minimum "
                 f"{ev['log_ratio_lcb']:.2f}, needs > log 2 = 0.69) over {ev['windows']} informative held-out windows")
        for p, v in s["params"].items():
            if "value" in v:
                L.append(f"  - {p} = {v['value']:.4g} ± {v['std']:.2g} {rep['units'][p]} (1σ)")
            else:
                for j, vv in v.items():
                    L.append(f"  - {p}[{j}] = {vv['value']:.4g} ± {vv['std']:.2g} {rep['units'][p]} (1σ)")
    L += ["", "± is one standard deviation from the cluster-robust (sandwich) covariance of the least-squares fit "
          "over the training windows at the optimum.", ""]
    L += ["", "## Hypotheses (ranked by held-out output-error score; screen = equation-error score)", "",
          "| effect | joints | held-out MSE share removed | log-ratio, leave-one-out min (needs > 0.69) | passed | screen score |",
          "|---|---|---|---|---|---|"]
    for h in rep["hypotheses"]:
        ev = h["evidence"]
        sc = "-" if h["score"] is None else f"{h['score']:.3f}"
        lf = "-" if not ev else f"{ev['log_ratio_lcb']:.2f}"
        ps = "-" if not ev else ("yes" if ev["passed"] else "no")
        L.append(f"| {h['effect']}{' (in nominal)' if h['in_nominal'] else ''} | {', '.join(h['joints'])} | {sc} | {lf} | {ps} | {h['screen_score']:.4f} |")
    if rep["confounds"]:
        L += ["", "## Confounded pairs", ""]
        for c in rep["confounds"]:
            what = (f"scores {c['scores']}" if "scores" in c else
                    "; ".join(f"{a} ~ {b}, ρ = {r}" for a, b, r in c["params"]))
            L.append(f"- {c['effects'][0]} vs {c['effects'][1]} ({c['kind']}; {what}): {c['advice']}. "
                     f"Command file: `{c['separate']}`")
            for k, f in c.get("fits", {}).items():
                L.append(f"  - {k}: held-out RMSE {f['heldout_rmse']:.2e} rad, {f['params']}")
    L += ["", "## RMSE [rad] per joint", "", "| joint | nominal train | fitted train | nominal held-out | fitted held-out "
          "| held-out error / floor (nominal -> fitted) |", "|---|---|---|---|---|---|"]
    r, sg = rep["rmse"], rep["signature_after_fit"]
    for j in r["nominal"]["heldout"]:
        s_ = sg.get(j)
        sig = f"{s_['nominal_over_floor']:.1f} -> {s_['fitted_over_floor']:.1f}" if s_ else ""
        L.append(f"| {j} | {r['nominal']['train'][j]:.5f} | {r['fitted']['train'][j]:.5f} | "
                 f"{r['nominal']['heldout'][j]:.5f} | {r['fitted']['heldout'][j]:.5f} | {sig} |")
    L += ["", "## Where the mismatch concentrates", "", "| joint | t_start | t_end | score |", "|---|---|---|---|"]
    L += [f"| {m['joint']} | {m['t_start']:.2f} | {m['t_end']:.2f} | {m['score']:.2f} |" for m in rep["mismatch"]]
    L += ["", "Plots: `overlay.png`, `residual_map.png`, `frf.png`.", ""]
    return "\n".join(L)


def _plots(diag: Diagnosis, loc: dict, out: OutputDir) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d, tr = diag.data, diag.traces
    names = d.spec.joint_names
    J = len(names)
    st, n = tr["starts"], tr["n"]
    idx = st[:, None] + 1 + np.arange(n)[None]
    real = d.q[idx]
    fig, axs = plt.subplots(J, 1, figsize=(10, 2 * J), sharex=True)
    w = min(3, len(st))
    tt = d.rec.t[idx[:w]].reshape(-1)
    for j in range(J):
        axs[j].plot(tt, real[:w, :, j].reshape(-1), "k.", ms=1, label="real")
        axs[j].plot(tt, tr["nominal"][:w, :, j].reshape(-1), "r-", lw=0.8, label="nominal")
        axs[j].plot(tt, tr["fitted"][:w, :, j].reshape(-1), "b-", lw=0.8, label="fitted")
        axs[j].set_ylabel(names[j] + " [rad]")
    axs[0].legend(loc="upper right")
    axs[-1].set_xlabel("t [s] (held-out windows, re-initialised from measured state)")
    fig.tight_layout()
    fig.savefig(out.stage_path("overlay.png"), dpi=80, format="png")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(10, 3))
    s = loc["window_score"].T
    im = ax.imshow(s, aspect="auto", cmap="magma", extent=[loc["window_t"][0], loc["window_t"][-1] + 1, J - 0.5, -0.5])
    ax.set_yticks(range(J), names)
    ax.set_xlabel("t [s]")
    ax.set_title("torque residual per joint and 1 s window (relative to the joint's median)")
    fig.colorbar(im)
    fig.tight_layout()
    fig.savefig(out.stage_path("residual_map.png"), dpi=80, format="png")
    plt.close(fig)
    fs = 1.0 / d.dt
    cmd = d.rec.q_cmd[idx]
    fig, axs = plt.subplots(2, J, figsize=(3 * J, 5), sharex=True)
    for j in range(J):
        for sig, col, lab in ((real, "k", "real"), (tr["nominal"], "r", "nominal"), (tr["fitted"], "b", "fitted")):
            u = cmd[:, :, j] - cmd[:, :, j].mean(axis=1, keepdims=True)
            y = sig[:, :, j] - sig[:, :, j].mean(axis=1, keepdims=True)
            f, puu = welch(u, fs=fs, nperseg=n, axis=1)
            _, puy = csd(u, y, fs=fs, nperseg=n, axis=1)
            H = puy.mean(axis=0) / (puu.mean(axis=0) + 1e-20)
            m = (f > 0.2) & (f < 10)
            if not np.any(np.abs(H[m]) > 0):
                continue  # a joint the held-out windows do not command: no response to plot
            axs[0, j].loglog(f[m], np.abs(H[m]), col, lw=0.8, label=lab)
            axs[1, j].semilogx(f[m], np.degrees(np.angle(H[m])), col, lw=0.8)
        axs[0, j].set_title(names[j])
        axs[1, j].set_xlabel("f [Hz]")
    axs[0, 0].set_ylabel("|q/q_cmd|")
    axs[1, 0].set_ylabel("phase [deg]")
    axs[0, 0].legend()
    fig.tight_layout()
    fig.savefig(out.stage_path("frf.png"), dpi=80, format="png")
    plt.close(fig)


def write(diag: Diagnosis, out_dir: str | Path, real_path: str, nominal: str) -> dict:
    """Write report.json, report.md and the plots into ``out_dir`` (checked beforehand with
    ``outputs.check_dir(out_dir, 'report')``)."""
    rep, loc = build(diag, real_path, nominal)
    with OutputDir(out_dir, "report") as out:
        out.put("report.json", json.dumps(rep, indent=1, default=_jsonable))
        out.put("report.md", _markdown(rep))
        _plots(diag, loc, out)
    return rep


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))
