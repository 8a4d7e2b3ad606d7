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
is a violation too, so a silently missing result cannot pass.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .config import data_dir, read_toml
from .errors import ConfigError

__all__ = ["Rule", "load_rules", "applicable_rules", "check_frame", "check_suite"]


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


def load_rules(path: str | Path | None = None) -> list[Rule]:
    """Parse the thresholds file (default ``scenarios/thresholds.toml``)."""
    path = Path(path) if path else data_dir("scenarios") / "thresholds.toml"
    root = read_toml(path)
    root.check_keys({"rule"})
    rules = []
    for t in root.tables("rule"):
        t.check_keys({"suite", "algorithm", "kind", "tests", "exclude", "model", "metric", "min", "max", "note"})
        model = t.get("model", str, None)
        if model not in (None, "official", "own"):
            raise t.error("model", f"'official' or 'own', got {model!r}")
        lo, hi = t.get("min", float, None), t.get("max", float, None)
        if lo is None and hi is None:
            raise t.error("min", "at least one of min and max")
        def names(key):
            vals = t.get(key, list, [])
            if not all(isinstance(v, str) for v in vals):
                raise t.error(key, "expected an array of test ids")
            return tuple(vals)
        rules.append(Rule(t.get("suite", str), t.get("algorithm", str), t.get("metric", str), lo, hi,
                          t.get("kind", str, None), names("tests"), names("exclude"), model,
                          t.get("note", str, "")))
    return rules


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
    frame = pd.read_csv(path, keep_default_na=True)
    frame["error"] = frame["error"].fillna("")
    rules = load_rules(thresholds)
    if not any(r.suite == suite for r in rules):
        return [f"no threshold rule for suite {suite}"]
    if skipped is not None:
        skipped.extend(applicable_rules(frame, rules, suite)[1])
    return check_frame(frame, rules, suite)
