"""Regression thresholds on result tables.

``scenarios/thresholds.toml`` holds ``[[rule]]`` entries, each a bound on one metric
of the rows matching its selectors::

    [[rule]]
    suite = "level1"          # required
    algorithm = "baseline"    # required: algorithm label as in the summary table
    kind = "simple_step"      # optional: test kind
    tests = ["step-95"]       # optional: test ids
    exclude = ["step-95"]     # optional: test ids left out
    model = "official"        # optional: "official" or "own"; the rule applies only to
                              # results of that plant model and is skipped for the other
    metric = "ga_db"          # required: a summary column
    min = -0.01               # at least one of min / max
    max = 0.01
    note = "why"              # optional

A rule that matches no row, a matching row with an ``error``, or a non-finite value
is a violation too, so a silently missing result cannot pass. A rule that cannot mean
anything is refused as a malformed file (one line naming the rule's field): an unknown
suite, ``min`` above ``max``, and, when the table is checked, a metric that is not a
column of the table or a test id in ``tests`` / ``exclude`` that the table does not have.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .config import data_dir, read_toml
from .errors import ConfigError

__all__ = ["Rule", "load_rules", "applicable_rules", "check_frame", "check_suite", "read_summary", "check_baseline",
           "BaselineCheck", "parse_tolerances", "MACHINE_METRICS",
           "SUMMARY_REQUIRED_COLUMNS"]

SUMMARY_REQUIRED_COLUMNS = ("suite", "test_id", "test_kind", "algorithm_label", "plant_model", "error")
"""Columns every summary table written by ``run`` has (checked before a table is used)."""


def read_summary(path: str | Path) -> pd.DataFrame:
    """Read a ``summary.csv`` written by ``run``, with a one-line error for anything else."""
    path = Path(path)
    try:
        frame = pd.read_csv(path, keep_default_na=True)
    except pd.errors.EmptyDataError:
        raise ConfigError(path, "(file)", "a summary table written by 'run', found an empty file") from None
    except (UnicodeDecodeError, pd.errors.ParserError, ValueError, OSError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(path, "(file)", f"a summary table written by 'run' ({type(exc).__name__}: {first})") from None
    missing = [c for c in SUMMARY_REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise ConfigError(path, missing[0], f"a summary table written by 'run' (columns {', '.join(missing)} "
                                            "missing)")
    errors = frame["error"]   # an all-empty column reads back as float NaN
    frame["error"] = errors.astype(object).where(errors.notna(), "").astype(str)
    return frame


@dataclass(frozen=True)
class Rule:
    """One bound on one metric."""

    suite: str
    algorithm: str
    metric: str
    min: float | None = None
    max: float | None = None
    kind: str | None = None
    tests: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    model: str | None = None
    note: str = ""
    source: str = ""
    """File and field of the rule (``thresholds.toml: rule[3]``), for error messages."""

    def applies_to_model(self, plant_model: str) -> bool:
        """Whether a result of ``plant_model`` (``official:<dir>`` or ``own``) is bound by the rule."""
        return self.model is None or str(plant_model).split(":")[0] == self.model

    def describe(self) -> str:
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "inf" if self.max is None else f"{self.max:g}"
        where = f" kind={self.kind}" if self.kind else ""
        where += f" tests={','.join(self.tests)}" if self.tests else ""
        where += f" exclude={','.join(self.exclude)}" if self.exclude else ""
        where += f" model={self.model}" if self.model else ""
        return f"{self.suite}/{self.algorithm}{where}: {lo} <= {self.metric} <= {hi}"


def load_rules(path: str | Path | None = None, suites: set[str] | None = None) -> list[Rule]:
    """Parse the thresholds file (default ``scenarios/thresholds.toml``).

    Parameters
    ----------
    path : path, optional
        Thresholds file.
    suites : set of str, optional
        Suite names a rule may name (default: the suites of the scenarios folder).
    """
    from .scenarios import suite_names

    path = Path(path) if path else data_dir("scenarios") / "thresholds.toml"
    root = read_toml(path)
    root.check_keys({"rule"})
    known = set(suite_names()) if suites is None else set(suites)
    rules = []
    for t in root.tables("rule"):
        t.check_keys({"suite", "algorithm", "kind", "tests", "exclude", "model", "metric", "min", "max", "note"})
        model = t.get("model", str, None)
        if model not in (None, "official", "own"):
            raise t.error("model", f"'official' or 'own', got {model!r}")
        lo, hi = t.get("min", float, None), t.get("max", float, None)
        if lo is None and hi is None:
            raise t.error("min", "at least one of min and max")
        if lo is not None and hi is not None and lo > hi:
            raise t.error("min", f"min <= max, got min = {lo:g} > max = {hi:g}")
        suite = t.get("suite", str)
        if suite not in known:
            raise t.error("suite", f"a known suite ({', '.join(sorted(known)) or 'none'}), got '{suite}'")
        def names(key):
            vals = t.get(key, list, [])
            if not all(isinstance(v, str) for v in vals):
                raise t.error(key, "expected an array of test ids")
            return tuple(vals)
        rules.append(Rule(suite, t.get("algorithm", str), t.get("metric", str), lo, hi,
                          t.get("kind", str, None), names("tests"), names("exclude"), model,
                          t.get("note", str, ""), f"{t.source}: {t.path}"))
    return rules


def _check_rule_names(rule: Rule, frame: pd.DataFrame) -> None:
    """Refuse a rule naming a column or test the suite's table does not have (one-line ConfigError)."""
    where = rule.source or f"rule {rule.describe()}"
    if rule.metric not in frame.columns:
        raise ConfigError(where, "metric", f"a column of the summary table, got '{rule.metric}'")
    test_ids = set(frame["test_id"]) if "test_id" in frame else set()
    for key in ("tests", "exclude"):
        unknown = [t for t in getattr(rule, key) if t not in test_ids]
        if unknown:
            raise ConfigError(where, key, f"test ids of the suite ({', '.join(sorted(test_ids))}), "
                                          f"got '{unknown[0]}'")


def applicable_rules(frame: pd.DataFrame, rules: list[Rule], suite: str) -> tuple[list[Rule], list[Rule]]:
    """Rules of ``suite`` split into (applicable, skipped for another plant model)."""
    models = set(frame["plant_model"]) if "plant_model" in frame else set()
    mine = [r for r in rules if r.suite == suite]
    use = [r for r in mine if r.model is None or any(r.applies_to_model(m) for m in models)]
    return use, [r for r in mine if r not in use]


def check_frame(frame: pd.DataFrame, rules: list[Rule], suite: str) -> list[str]:
    """Violations of ``rules`` (those of ``suite``) in a summary table, one line each.

    Rules bound to a plant model that no row of the table has are skipped (see
    :func:`applicable_rules`).
    """
    out = []
    for rule in applicable_rules(frame, rules, suite)[0]:
        _check_rule_names(rule, frame)
        rows = frame[frame["algorithm_label"] == rule.algorithm]
        if rule.model:
            rows = rows[rows["plant_model"].map(rule.applies_to_model).astype(bool)]
        if rule.kind:
            rows = rows[rows["test_kind"] == rule.kind]
        if rule.tests:
            rows = rows[rows["test_id"].isin(rule.tests)]
        if rule.exclude:
            rows = rows[~rows["test_id"].isin(rule.exclude)]
        if rows.empty:
            out.append(f"{rule.describe()}: no matching result row")
            continue
        for _, row in rows.iterrows():
            err = row.get("error", "")
            if isinstance(err, str) and err:
                out.append(f"{rule.describe()}: {row['test_id']} failed: {err}")
                continue
            value = row.get(rule.metric, float("nan"))
            try:
                value = float(value)
            except (TypeError, ValueError):
                value = float("nan")
            if rule.metric not in row.index or not math.isfinite(value):
                out.append(f"{rule.describe()}: {row['test_id']} has no finite {rule.metric}")
            elif (rule.min is not None and value < rule.min) or (rule.max is not None and value > rule.max):
                out.append(f"{rule.describe()}: {row['test_id']} {rule.metric} = {value:.4g}")
    return out


def check_suite(suite: str, results: str | Path = "results", thresholds: str | Path | None = None,
                skipped: list | None = None) -> list[str]:
    """Check ``<results>/<suite>/summary.csv`` against the thresholds file.

    Rules skipped for another plant model are appended to ``skipped`` when given.
    """
    path = Path(results) / suite / "summary.csv"
    if not path.is_file():
        raise ConfigError(path, "(file)", f"a summary table; run 'python -m benchmark run {suite}' first")
    frame = read_summary(path)
    rules = load_rules(thresholds)
    if not any(r.suite == suite for r in rules):
        return [f"no threshold rule for suite {suite}"]
    if skipped is not None:
        skipped.extend(applicable_rules(frame, rules, suite)[1])
    return check_frame(frame, rules, suite)


def parse_tolerances(items: list[str] | None) -> dict[str, float]:
    """``METRIC=VALUE`` items (``ga_db=1.0``) as a dict; a malformed item is a one-line error."""
    out: dict[str, float] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        try:
            tol = float(value)
        except ValueError:
            tol = float("nan")
        if not sep or not key or not math.isfinite(tol) or tol < 0:
            raise ConfigError("--tolerance", item, "METRIC=VALUE with a non-negative number, e.g. ga_db=1.0")
        out[key.strip()] = tol
    return out


MACHINE_METRICS = ("us_per_sample", "wall_s")
"""Metrics that depend on the machine, left out of a baseline gate unless given a tolerance."""


@dataclass(frozen=True)
class BaselineCheck:
    """Outcome of :func:`check_baseline`: every metric that moved beyond its tolerance, and what is
    missing or failed."""

    changes: list
    notes: list[str]
    problems: list[str]
    """Violations: a metric that got worse, a row the baseline has and the results lack, a row that failed
    (a row that says it is not applicable is not a failure)."""


def check_baseline(suite: str, results: str | Path, baseline: str | Path, *, tol_db: float = 0.5,
                   tol_rel: float = 0.05, tolerances: dict[str, float] | None = None) -> BaselineCheck:
    """Gate ``<results>/<suite>`` on a stored baseline result folder (e.g. the previous release's).

    The comparison is :func:`benchmark.compare.compare_folders` (baseline = A, results = B) on
    the metrics of :data:`benchmark.compare.DIRECTION` but the machine-dependent ones
    (:data:`MACHINE_METRICS`, unless given a tolerance), and on any other metric given one;
    a metric in ``tolerances`` uses its own tolerance (in its unit: dB for ``*_db``, percentage
    points for ``*_pct``, the metric's unit otherwise), the others ``tol_db`` / ``tol_rel`` as
    in ``compare``.

    Parameters
    ----------
    suite : str
    results, baseline : path
        Results roots (``<dir>/<suite>/summary.csv``) or the suite folders themselves.
    tol_db, tol_rel : float
        Default tolerances (see :func:`~benchmark.compare.compare_folders`).
    tolerances : dict, optional
        Metric -> absolute tolerance.
    """
    from .compare import compare_folders

    def suite_folder(root) -> Path:
        root = Path(root)
        if (root / suite / "summary.csv").is_file():
            return root / suite
        if (root / "summary.csv").is_file():
            return root
        raise ConfigError(root, "(folder)", f"a results folder with {suite}/summary.csv (or a suite folder)")

    from .compare import DIRECTION

    a, b = suite_folder(baseline), suite_folder(results)
    per_metric = dict(tolerances or {})
    metrics = [m for m in DIRECTION if m not in MACHINE_METRICS or m in per_metric]
    metrics += [m for m in per_metric if m not in metrics]
    moved, notes = compare_folders(a, b, tol_db=0.0 if per_metric else tol_db, tol_rel=0.0 if per_metric else tol_rel,
                                   metrics=metrics)
    if per_metric:   # every change was listed: keep those beyond their tolerance
        default, _ = compare_folders(a, b, tol_db=tol_db, tol_rel=tol_rel, metrics=metrics)
        beyond = {(c.test_id, c.algorithm, c.metric) for c in default}
        moved = [c for c in moved if (abs(c.b - c.a) > per_metric[c.metric] if c.metric in per_metric
                                      else (c.test_id, c.algorithm, c.metric) in beyond)]
    problems = [f"{c.algorithm} / {c.test_id}: {c.metric} worse, {c.a:.5g} -> {c.b:.5g} (baseline {a})"
                for c in moved if c.verdict == "worse"]
    fa, fb = read_summary(a / "summary.csv"), read_summary(b / "summary.csv")
    keys = ["algorithm_label", "test_id"]
    done = fb.set_index(keys)
    for key in fa.set_index(keys).index:
        if key not in done.index:
            problems.append(f"{key[0]} / {key[1]}: in the baseline, missing from the results")
    for _, row in fb.iterrows():   # a failed row is a violation, a declared not-applicable one is not
        if row["error"] and not str(row["error"]).startswith("not applicable"):
            problems.append(f"{row['algorithm_label']} / {row['test_id']}: failed: {row['error']}")
    return BaselineCheck(moved, notes, problems)
