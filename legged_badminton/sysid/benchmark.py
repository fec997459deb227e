"""Score ``diagnose`` on concealed cases (``conceal`` output): top-1 effect accuracy, null false positives,
median parameter error and held-out gap closed (RMSE_nominal - RMSE_fitted) / (RMSE_nominal - RMSE_truth)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from legged_badminton.errors import ConfigError
from legged_badminton.sysid.errors import CaseSetError
from legged_badminton.sysid.outputs import check_dir, check_file, write_file
from legged_badminton.sysid import diagnose as dg
from legged_badminton.sysid import recording, report
from legged_badminton.sysid.sim import nominal_model, robot_spec


def _param_errors(sel: list, truth: list, names) -> tuple[list[float], list[bool]]:
    """Relative errors of the selected effects' parameters that have a true counterpart (scales: relative to
    the deviation from 1), and whether the truth lies inside the reported ±2σ."""
    errs, cover = [], []
    tmap = {t["effect"]: t["params"] for t in truth}
    for s in sel:
        if s["effect"] not in tmap:
            continue
        for p, v in s["params"].items():
            tv = np.asarray(tmap[s["effect"]][p], float)
            if "value" in v:
                errs.append(abs(v["value"] - float(tv)) / max(abs(float(tv)), 1e-9))
                cover.append(bool(abs(v["value"] - float(tv)) <= 2 * v["std"]))
            else:
                for j, vv in v.items():
                    t = tv[names.index(j)]
                    null = 1.0 if p.endswith("_scale") else 0.0
                    if np.isfinite(t) and abs(t - null) > 1e-9:
                        ref = abs(t - null) if p.endswith("_scale") else abs(t)
                        errs.append(abs(vv["value"] - t) / ref)
                        cover.append(bool(abs(vv["value"] - t) <= 2 * vv["std"]))
    return errs, cover


def check_case_set(case_dir: str | Path) -> list[Path]:
    """The cases of a ``conceal`` directory, each with its answer file, and the outputs writable; raises at once
    (before any diagnosis) otherwise."""
    case_dir = Path(case_dir)
    if not case_dir.is_dir():
        raise CaseSetError(f"benchmark {case_dir}: no such directory")
    cases = sorted((case_dir / "cases").glob("*.npz"))
    if not cases:
        raise CaseSetError(f"benchmark {case_dir}: no cases/*.npz (write them with `conceal --cases N --out {case_dir}`)")
    missing = [c.stem for c in cases if not (case_dir / "answers" / f"{c.stem}.json").is_file()]
    if missing:
        raise CaseSetError(f"benchmark {case_dir}: no answers/<case>.json for {missing[:5]}"
                           f"{' ...' if len(missing) > 5 else ''} ({len(missing)} of {len(cases)} cases); "
                           "the answers folder is written by `conceal` beside cases/")
    for c in cases:
        check_dir(case_dir / "reports" / c.stem, "report", what="benchmark report")
    check_file(case_dir / "benchmark.json", what="benchmark output")
    return cases


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``K/N`` (1 <= K <= N): the K-th of N interleaved parts of the case list."""
    if text is None:
        return None
    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ConfigError(f"benchmark --shard: expected K/N (e.g. 1/2), got {text!r}") from None
    if not 1 <= k <= n:
        raise ConfigError(f"benchmark --shard: expected 1 <= K <= N, got {text!r}")
    return k, n


def _out_name(shard) -> str:
    return "benchmark.json" if shard is None else f"benchmark-{shard[0]}-of-{shard[1]}.json"


def run(case_dir: str | Path, nominal: str = "ideal", log=print, shard: tuple[int, int] | None = None,
        screen_mode: str | None = None) -> dict:
    """Diagnose every case (or the ``shard`` (K, N): cases K-1, K-1+N, ...) and score it; writes
    ``benchmark.json`` (a shard: ``benchmark-K-of-N.json``, merged by ``merge``)."""
    case_dir = Path(case_dir)
    cases = check_case_set(case_dir)
    if shard is not None:
        cases = cases[shard[0] - 1::shard[1]]
    spec = robot_spec("dynaarm")
    nom = nominal_model(spec, nominal)
    rows = []
    for c in cases:
        t0 = time.time()
        rec = recording.load(c, spec.joint_names)
        diag = dg.diagnose(rec, spec, nom, log=lambda *a: None, screen_mode=screen_mode or dg.SCREEN_MODE)
        rep = report.write(diag, case_dir / "reports" / c.stem, str(c), nominal)
        elapsed = time.time() - t0
        ans = json.loads((case_dir / "answers" / f"{c.stem}.json").read_text())  # read only for scoring
        truth = ans["effects"]
        tnames = [t["effect"] for t in truth]
        # an effect the nominal already has is reported as re-tuned, not missing (--nominal project): a hidden
        # effect of that kind counts as found there; on a null case a re-tune is a false positive too
        found = rep["selected"] + rep.get("retuned", [])
        top = found[0]["effect"] if found else None
        st = np.array(diag.split["heldout_starts"])
        tp = {t["effect"]: {k: np.asarray(v, float) if np.ndim(v) else float(v) for k, v in t["params"].items()}
              for t in truth}
        perr, cover = _param_errors(found, truth, list(spec.joint_names))
        gap = None
        if truth:
            err_t = dg.window_errors(diag.data, dg.replay_windows(diag.data, [tp], st, diag.traces["n"]), st)[0]
            r_truth = float(np.sqrt(np.mean(err_t)))
            r_nom, r_fit = rep["rmse"]["nominal"]["heldout"]["overall"], rep["rmse"]["fitted"]["heldout"]["overall"]
            gap = (r_nom - r_fit) / (r_nom - r_truth) if r_nom - r_truth > 1e-12 else None
        row = {"case": c.stem, "truth": tnames, "selected": [s["effect"] for s in rep["selected"]],
               "retuned": [s["effect"] for s in rep.get("retuned", [])], "top1": top,
               "correct": bool((top in tnames) if truth else (top is None)),
               "all_found": sorted(tnames) == sorted(s["effect"] for s in found),
               "base": ans.get("base", "ideal"), "engine": ans.get("engine", "mujoco-rk4"), "nominal": nominal,
               "verdict": rep["verdict_kind"], "screen": screen_mode or dg.SCREEN_MODE, "param_errors": perr, "covered_2sigma": cover,
               "gap_closed": gap, "seconds": round(elapsed, 1)}
        rows.append(row)
        log(json.dumps(row))
    summary = summarize(rows)
    write_file(case_dir / _out_name(shard), json.dumps({"summary": summary, "rows": rows}, indent=1))
    return {"summary": summary, "rows": rows}


def merge(case_dirs: list[str | Path]) -> dict:
    """Rows of every benchmark shard file in ``case_dirs``, summarised together (``benchmark --merge``)."""
    rows, seen = [], set()
    for d in case_dirs:
        files = sorted(Path(d).glob("benchmark-*-of-*.json")) or sorted(Path(d).glob("benchmark.json"))
        if not files:
            raise CaseSetError(f"benchmark --merge {d}: no benchmark.json or benchmark-K-of-N.json")
        for f in files:
            for r in json.loads(f.read_text())["rows"]:
                key = (str(Path(d).resolve()), r["case"])
                if key not in seen:
                    seen.add(key)
                    rows.append({**r, "set": Path(d).name})
    return {"summary": summarize(rows), "rows": rows}


def summarize(rows: list[dict]) -> dict:
    """Benchmark metrics over per-case rows (also used to merge rows of runs split over processes), overall
    and per truth engine (``by_engine``)."""
    out = _metrics(rows)
    engines = sorted({r.get("engine", "mujoco-rk4") for r in rows})
    out["by_engine"] = {e: _metrics([r for r in rows if r.get("engine", "mujoco-rk4") == e]) for e in engines}
    return out


def _metrics(rows: list[dict]) -> dict:
    eff = [r for r in rows if r["truth"]]
    null = [r for r in rows if not r["truth"]]
    perr = [e for r in eff for e in r["param_errors"]]
    gaps = [r["gap_closed"] for r in eff if r["gap_closed"] is not None]
    cover = [c for r in eff for c in r.get("covered_2sigma", [])]
    pairs = [r for r in eff if len(r["truth"]) == 2]
    return {"cases": len(rows), "effect_cases": len(eff), "null_cases": len(null),
            "top1_accuracy": float(np.mean([r["correct"] for r in eff])) if eff else None,
            "null_false_positive": float(np.mean([not r["correct"] for r in null])) if null else None,
            "median_param_error": float(np.median(perr)) if perr else None,
            "median_gap_closed": float(np.median(gaps)) if gaps else None,
            "ci_coverage_2sigma": float(np.mean(cover)) if cover else None,
            "pair_cases_all_found": float(np.mean([r["all_found"] for r in pairs])) if pairs else None,
            "median_seconds": float(np.median([r["seconds"] for r in rows])) if rows else None,
            "verdicts": {k: {v: sum(r.get("verdict") == v for r in grp) for v in ("no_mismatch", "explained", "unexplained")}
                         for k, grp in (("null", null), ("effect", eff))}}
