"""Comparison tables: every algorithm ranked on the same suites, and result folders compared.

Two uses, both reading ``summary.csv`` tables (never traces):

* :func:`suite_table` / :func:`write_tables` (``make compare``, ``python -m benchmark compare
  --tables``): one row per algorithm of a suite with, per test kind, the median and the worst of
  the key metrics over the tests, the benchmark satisfaction index of the level
  (:mod:`benchmark.satisfaction`, with the cannot-score rule), the mean per-sample compute time
  (``us_per_sample``, the analogue of the benchmark's task execution time), how many runs were
  healthy, the first error, and the rank; the seeds' published simulation numbers (Chen &
  Tomizuka 2013, Tables II / IV / VI) are their own rows, marked ``published``. Writes
  ``<out>/<suite>.csv`` and ``.md`` and an overview across suites and plants
  (``overview.csv`` / ``.md``). :func:`run_all` first runs every default algorithm on every
  suite (an algorithm that cannot be built on a suite's plant is a row whose ``error`` says why).
* :func:`compare_folders` (``python -m benchmark compare DIR_A DIR_B``): two result folders
  (two parameter sets, two versions) test by test: which metrics got better or worse beyond a
  tolerance.
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import satisfaction as sat
from .errors import BenchmarkError, ConfigError
from .results import atomic_write_text
from .thresholds import read_summary

__all__ = ["KIND_METRICS", "DIRECTION", "suite_table", "published_rows", "write_tables", "run_all",
           "compare_folders", "format_changes", "Change"]

# key metrics per test kind, and whether larger is better (+1) or smaller (-1)
DIRECTION: dict[str, int] = {
    "ga_db": +1, "da_min_db": +1, "ma_db": -1, "t_ratio": -1, "ms_up": -1, "ms_down": -1,
    "harm_att_min_db": +1, "sigma3_reduction_pct": +1, "runout3s_reduction_pct": +1,
    "e2_residual": -1, "max_abs_e": -1, "sigma3_cl": -1, "us_per_sample": -1,
}
KIND_METRICS: dict[str, tuple[str, ...]] = {
    "simple_step": ("ga_db", "da_min_db", "ma_db", "t_ratio"),
    "step_change": ("ga_db", "da_min_db", "ma_db"),
    "chirp": ("ga_db", "ma_db", "ms_up", "ms_down"),
    "general": ("ga_db", "da_min_db", "ma_db", "sigma3_reduction_pct", "harm_att_min_db"),
}
_RANK_NOTE = ("rank: by the satisfaction index (bsi_pct) where the suite has a specification, otherwise by "
              "the median GA over every test; rows with errors or no healthy run last; published rows unranked")


def _kind(row_kind: str, metrics_present: set[str]) -> str:
    return row_kind if row_kind in KIND_METRICS else "general"


def _stats(values: pd.Series, direction: int) -> tuple[float, float]:
    v = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    return float(np.median(v)), float(np.min(v) if direction > 0 else np.max(v))


def suite_table(frame: pd.DataFrame, suite: str, spec: dict | None = None,
                extra_errors: dict[str, str] | None = None) -> pd.DataFrame:
    """One row per algorithm of one suite's summary frame (see the module docstring).

    Parameters
    ----------
    frame : pandas.DataFrame
        ``summary.csv`` of the suite.
    suite : str
        Suite name (selects the level specification and the published rows).
    spec : dict, optional
        The suite's ``[specification]`` (default: :data:`benchmark.satisfaction.LEVEL_SPECS`).
    extra_errors : dict, optional
        ``{algorithm: error}`` for algorithms that could not run at all on the suite.

    Returns
    -------
    pandas.DataFrame
    """
    rows = []
    frame = frame.copy()
    frame["error"] = frame["error"].fillna("").astype(str)
    kinds = [k for k in ("simple_step", "step_change", "chirp") if k in set(frame["test_kind"])]
    if any(k not in KIND_METRICS for k in set(frame["test_kind"])):
        kinds.append("general")
    index = sat.level_index(frame, suite, spec)
    for label, g in frame.groupby("algorithm_label", sort=False):
        row: dict = {"suite": suite, "algorithm": label, "source": "measured",
                     "plant": str(g["plant"].iloc[0]) if "plant" in g else "",
                     "plant_model": str(g["plant_model"].iloc[0]).split(":")[0] if "plant_model" in g else ""}
        for kind in kinds:
            sub = g[g["test_kind"].map(lambda k: _kind(k, set())) == kind]
            for metric in KIND_METRICS[kind]:
                if metric not in g:
                    continue
                med, worst = _stats(sub[metric], DIRECTION[metric])
                row[f"{kind}.{metric}.median"] = med
                row[f"{kind}.{metric}.worst"] = worst
        if not index.empty and label in index.index:
            for col in ("bsi_pct", "bsi_transient_pct", "bsi_steady_pct", "bsi_zeroed"):
                row[col] = index.loc[label, col]
            row["bsi_zero_reasons"] = index.loc[label, "bsi_zero_reasons"]
        us = pd.to_numeric(g.get("us_per_sample", pd.Series(dtype=float)), errors="coerce")
        row["us_per_sample"] = float(us.mean()) if us.notna().any() else math.nan
        health = g.get("health", pd.Series([""] * len(g))).fillna("").astype(str)
        row["tests"] = int(len(g))
        row["healthy"] = int((health == "ok").sum())
        errs = g.loc[g["error"] != "", "error"]
        row["error"] = str(errs.iloc[0]) if len(errs) else ""
        rows.append(row)
    for name, err in (extra_errors or {}).items():
        rows.append({"suite": suite, "algorithm": name, "source": "measured", "tests": 0, "healthy": 0,
                     "error": err})
    out = pd.DataFrame(rows)
    out = _rank(out, suite)
    pub = published_rows(suite, spec)
    if not pub.empty:
        out = pd.concat([out, pub], ignore_index=True)
    return out


def _rank(table: pd.DataFrame, suite: str) -> pd.DataFrame:
    if table.empty:
        return table
    key = "bsi_pct" if "bsi_pct" in table and table["bsi_pct"].notna().any() else None
    if key is None:
        ga_cols = [c for c in table.columns if c.endswith("ga_db.median")]
        score = table[ga_cols].median(axis=1) if ga_cols else pd.Series(np.nan, index=table.index)
    else:
        score = table[key]
    bad = (table["error"].fillna("") != "") | (table["healthy"].fillna(0) == 0)
    order = pd.DataFrame({"bad": bad, "score": -score.fillna(-np.inf)}).sort_values(["bad", "score"], kind="stable")
    table = table.loc[order.index].reset_index(drop=True)
    table.insert(0, "rank", range(1, len(table) + 1))
    return table


def published_rows(suite: str, spec: dict | None = None) -> pd.DataFrame:
    """The seeds' published simulation numbers of a level as comparison rows (``source = published``).

    Chen & Tomizuka (2013) Tables II / IV / VI (simple steps): median and worst of GA, DA (the
    smallest per test), MA and T ratio, and the satisfaction index computed from them by the
    same rules; the index they report is in ``bsi_reported_*``. Other suites: empty.
    """
    from .published import SUITE_TABLES, load_published

    if suite not in SUITE_TABLES:
        return pd.DataFrame()
    table = load_published()["tables"][SUITE_TABLES[suite][1]]
    recs = []
    for r in table["simulation"]:
        da = r.get("da_db")
        recs.append({"test_kind": "simple_step", "ga_db": r.get("ga_db", math.nan),
                     "da_min_db": float(min(da)) if isinstance(da, list) and da else math.nan,
                     "ma_db": r.get("max_amp_db", math.nan), "t_ratio": r.get("t_ratio", math.nan),
                     "health": "ok", "error": "", "algorithm_label": "published", "test_id": str(r.get("freq"))})
    frame = pd.DataFrame(recs)
    row: dict = {"suite": suite, "algorithm": "anbdo-multiq (published: Chen & Tomizuka 2013, Table "
                                             f"{SUITE_TABLES[suite][1]}, simulation)", "source": "published"}
    for metric in KIND_METRICS["simple_step"]:
        med, worst = _stats(frame[metric], DIRECTION[metric])
        row[f"simple_step.{metric}.median"] = med
        row[f"simple_step.{metric}.worst"] = worst
    index = sat.level_index(frame, suite, spec)
    if not index.empty:
        for col in ("bsi_pct", "bsi_transient_pct", "bsi_steady_pct", "bsi_zeroed"):
            row[col] = index.iloc[0][col]
    for key, value in sat.SEED_REPORTED.get(suite, {}).items():
        row[key.replace("bsi_", "bsi_reported_")] = value
    row["tests"] = int(len(frame))
    row["error"] = ""
    return pd.DataFrame([row])


_INT_COLUMNS = ("rank", "tests", "healthy", "bsi_zeroed")


def _fmt(v, column: str = "") -> str:
    if column in _INT_COLUMNS and isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "-" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return f"{v:.3g}" if abs(v) < 1e-2 and v != 0 else f"{v:.2f}"
    return "" if v is None else str(v).replace("|", "/")


def _markdown(table: pd.DataFrame, title: str, notes: Sequence[str], drop: Sequence[str] = ("suite",)) -> str:
    cols = [c for c in table.columns if c not in (*drop, "bsi_zero_reasons")]
    lines = [f"# {title}", ""]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for _, r in table.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c], c) if c in r else "" for c in cols) + " |")
    lines.append("")
    lines += [f"* {n}" for n in notes if n]
    reasons = table[["algorithm", "bsi_zero_reasons"]].dropna() if "bsi_zero_reasons" in table else pd.DataFrame()
    for _, r in reasons.iterrows():
        if str(r["bsi_zero_reasons"]).strip():
            lines.append(f"* cannot score, {r['algorithm']}: {r['bsi_zero_reasons']}")
    return "\n".join(lines) + "\n"


def write_tables(results: str | Path = "results", out: str | Path | None = None,
                 suites: Sequence[str] | None = None,
                 extra_errors: dict[str, dict[str, str]] | None = None) -> dict[str, pd.DataFrame]:
    """Write ``<out>/<suite>.csv`` / ``.md`` for every suite folder of ``results`` and the overview.

    Returns
    -------
    dict
        Suite name -> its comparison table.
    """
    results = Path(results)
    out = Path(out) if out is not None else results / "compare"
    out.mkdir(parents=True, exist_ok=True)
    names = list(suites) if suites else sorted(p.parent.name for p in results.glob("*/summary.csv")
                                               if p.parent.name != "compare")
    tables = {}
    for name in names:
        path = results / name / "summary.csv"
        if not path.is_file():
            raise ConfigError(path, "(file)", f"a summary table of suite {name} (run it first)")
        frame = read_summary(path)
        spec = _suite_spec(name)
        table = suite_table(frame, name, spec, (extra_errors or {}).get(name))
        tables[name] = table
        atomic_write_text(out / f"{name}.csv", table.to_csv(index=False))
        notes = [sat.specification_note(name, spec), _RANK_NOTE,
                 "columns <kind>.<metric>.median / .worst: over the tests of that kind (worst: smallest GA/DA, "
                 "largest MA/T ratio/E(e^2)); us_per_sample: mean compute time per sample of the closed loop",
                 "published rows: the seed's printed simulation numbers, not regenerated; bsi_reported_*: the index "
                 "the seed reports (section VIII)" if name in sat.SEED_REPORTED else ""]
        atomic_write_text(out / f"{name}.md", _markdown(table, f"Comparison: {name}", notes))
    overview = _overview(tables)
    atomic_write_text(out / "overview.csv", overview.to_csv(index=False))
    atomic_write_text(out / "overview.md", _markdown(overview, "Comparison across suites and plants",
                                                     [_RANK_NOTE, "ga_db.median: over every test of the suite"],
                                                     drop=()))
    return tables


def _suite_spec(name: str) -> dict | None:
    try:
        from .scenarios import load_suite

        return load_suite(name).specification or None
    except BenchmarkError:
        return None


def _overview(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    rows = []
    for name, t in tables.items():
        for _, r in t.iterrows():
            ga = [r[c] for c in t.columns if c.endswith(".ga_db.median") and isinstance(r[c], float)]
            rows.append({"suite": name, "plant": r.get("plant", ""), "algorithm": r["algorithm"],
                         "source": r.get("source", ""), "rank": r.get("rank", math.nan),
                         "bsi_pct": r.get("bsi_pct", math.nan),
                         "ga_db.median": float(np.nanmedian(ga)) if ga and np.isfinite(ga).any() else math.nan,
                         "us_per_sample": r.get("us_per_sample", math.nan),
                         "healthy": r.get("healthy", math.nan), "tests": r.get("tests", math.nan),
                         "error": r.get("error", "")})
    return pd.DataFrame(rows)


def run_all(suites: Sequence | None = None, results: str | Path = "results", *,
            plant_data: str | None = None, progress=print) -> dict[str, dict[str, str]]:
    """Run every default algorithm on every suite (each algorithm on its own, so one that cannot
    be built on a plant is an error entry, not a refused sweep). Returns the errors per suite.

    ``suites``: names (default: every suite of ``scenarios/``) or parsed :class:`~benchmark.scenarios.Suite`
    objects (their tables go to ``<results>/<suite.name>/``)."""
    from .registry import default_algorithm_names, suite_names
    from .runner import RunConfig, run_suite

    errors: dict[str, dict[str, str]] = {}
    for suite in suites or suite_names():
        name = str(getattr(suite, "name", suite))
        for alg in default_algorithm_names():
            try:
                run_suite(suite, [alg], plant_data=plant_data, out=results, config=RunConfig(save_traces=False),
                          progress=None)
                if progress:
                    progress(f"compare: {name:10s} {alg} done")
            except BenchmarkError as exc:
                errors.setdefault(name, {})[alg] = f"not run: {exc}"
                if progress:
                    progress(f"compare: {name:10s} {alg} not run: {exc}")
    return errors


# --------------------------------------------------------------------------------------------- A vs B
@dataclass(frozen=True)
class Change:
    """One metric of one test that moved beyond the tolerance between folder A and folder B."""

    suite: str
    test_id: str
    algorithm: str
    metric: str
    a: float
    b: float
    verdict: str   # "better" / "worse"


def _direction(metric: str) -> int:
    """+1 where larger is better, -1 where smaller is: :data:`DIRECTION`, also for the exact-window
    (``*_exact*``) and per-tone (``da_<i>_db``) forms of its metrics; +1 for other columns."""
    base = metric.replace("_exact", "")
    if re.fullmatch(r"da_\d+_db", base):
        base = "da_min_db"
    return DIRECTION.get(metric, DIRECTION.get(base, +1))


def _tolerance(metric: str, a: float, tol_db: float, tol_rel: float) -> float:
    if metric.endswith("_db"):
        return tol_db
    if metric.endswith("_pct"):
        return 100.0 * tol_rel
    return tol_rel * max(abs(a), 1e-300)


def _summaries(folder: Path) -> dict[str, Path]:
    if (folder / "summary.csv").is_file():
        return {folder.name: folder / "summary.csv"}
    found = {p.parent.name: p for p in sorted(folder.glob("*/summary.csv")) if p.parent.name != "compare"}
    if not found:
        raise ConfigError(folder, "(folder)", "a results folder (with <suite>/summary.csv) or a suite folder "
                                              "(with summary.csv)")
    return found


def compare_folders(dir_a: str | Path, dir_b: str | Path, *, tol_db: float = 0.5, tol_rel: float = 0.05,
                    metrics: Sequence[str] | None = None, algorithm_a: str | None = None,
                    algorithm_b: str | None = None) -> tuple[list[Change], list[str]]:
    """Test-by-test comparison of two result folders.

    Parameters
    ----------
    dir_a, dir_b : path
        Results roots (``<dir>/<suite>/summary.csv``) or suite folders.
    tol_db : float
        Tolerance of the dB metrics (GA, DA, MA, harmonic attenuation), in dB.
    tol_rel : float
        Relative tolerance of the other metrics (T ratio, energies, time per sample), and
        ``100 tol_rel`` percentage points for the ``_pct`` metrics.
    metrics : sequence of str, optional
        Metrics compared (default: every metric of :data:`DIRECTION` both tables have).
    algorithm_a, algorithm_b : str, optional
        Compare algorithm label ``algorithm_a`` of A with ``algorithm_b`` of B (two parameter
        sets have different labels); default: rows with the same label.

    Returns
    -------
    (list of Change, list of str)
        The changes beyond tolerance, and notes (suites, rows or metrics only one side has).
    """
    if (algorithm_a is None) != (algorithm_b is None):
        raise ConfigError("compare", "--algorithm-a/--algorithm-b", "both or neither")
    sa, sb = _summaries(Path(dir_a)), _summaries(Path(dir_b))
    changes: list[Change] = []
    notes: list[str] = []
    for suite in sorted(set(sa) | set(sb)):
        if suite not in sa or suite not in sb:
            notes.append(f"{suite}: only in {'A' if suite in sa else 'B'}")
            continue
        fa, fb = read_summary(sa[suite]), read_summary(sb[suite])
        if algorithm_a is not None:
            fa = fa[fa["algorithm_label"] == algorithm_a].assign(algorithm_label=f"{algorithm_a} -> {algorithm_b}")
            fb = fb[fb["algorithm_label"] == algorithm_b].assign(algorithm_label=f"{algorithm_a} -> {algorithm_b}")
            if fa.empty or fb.empty:
                notes.append(f"{suite}: no rows of {algorithm_a if fa.empty else algorithm_b} in "
                             f"{'A' if fa.empty else 'B'}")
                continue
        keys = ["algorithm_label", "test_id"]
        merged = fa.merge(fb, on=keys, how="outer", suffixes=("_a", "_b"), indicator=True)
        for _, r in merged[merged["_merge"] != "both"].iterrows():
            notes.append(f"{suite}: {r['algorithm_label']} / {r['test_id']} only in "
                         f"{'A' if r['_merge'] == 'left_only' else 'B'}")
        both = merged[merged["_merge"] == "both"]
        names = metrics or [m for m in DIRECTION if m in fa.columns and m in fb.columns]
        notes += [f"{suite}: metric {m} in neither table" for m in metrics or ()
                  if m not in fa.columns and m not in fb.columns]
        for _, r in both.iterrows():
            for side in ("a", "b"):
                if str(r.get(f"error_{side}", "") or "").strip():
                    notes.append(f"{suite}: {r['algorithm_label']} / {r['test_id']} failed in {side.upper()}: "
                                 f"{r[f'error_{side}']}")
            for metric in names:
                if f"{metric}_a" not in r:
                    continue
                a, b = pd.to_numeric(r[f"{metric}_a"], errors="coerce"), pd.to_numeric(r[f"{metric}_b"], errors="coerce")
                if not (np.isfinite(a) and np.isfinite(b)):
                    continue
                if abs(b - a) <= _tolerance(metric, a, tol_db, tol_rel):
                    continue
                better = (b - a) * _direction(metric) > 0
                changes.append(Change(suite, str(r["test_id"]), str(r["algorithm_label"]), metric, float(a),
                                      float(b), "better" if better else "worse"))
    return changes, notes


def format_changes(changes: list[Change], notes: list[str], tol_db: float, tol_rel: float) -> str:
    """Text report of :func:`compare_folders`."""
    worse = sum(c.verdict == "worse" for c in changes)
    lines = [f"{len(changes)} metric(s) changed beyond tolerance ({tol_db:g} dB, {100 * tol_rel:g} %): "
             f"{len(changes) - worse} better, {worse} worse"]
    if changes:
        lines.append(f"{'suite':10s} {'algorithm':28s} {'test':22s} {'metric':22s} {'A':>12s} {'B':>12s}  verdict")
        for c in changes:
            lines.append(f"{c.suite:10s} {c.algorithm:28s} {c.test_id:22s} {c.metric:22s} {c.a:12.5g} {c.b:12.5g}  "
                         f"{c.verdict}")
    lines += [f"note: {n}" for n in notes]
    return "\n".join(lines)
