"""Published results of Chen & Tomizuka (2013) beside the measured ones.

The simulation and experiment rows of Tables I-VII of X. Chen and M. Tomizuka,
"Selective Model Inversion and Adaptive Disturbance Observer for Time-varying
Vibration Rejection on an Active-Suspension Benchmark", European Journal of Control
19(4):300-312, 2013, are transcribed as plain data in
``scenarios/published/chen_tomizuka_2013.toml`` (numbers exactly as printed, evident
misprints kept and annotated with a ``note``).

:func:`published_comparison` puts every published *simulation* number of one suite
beside the number measured by this harness (one row of the summary frame per
algorithm x test) and the difference ``measured - published``, in the published
units:

=========  =========================  =============================
suite      step changes, simple steps  chirp
=========  =========================  =============================
level1     Table I, Table II           Table III, level-1 row
level2     Table V, Table IV           Table III, level-2 row
level3     Table VII, Table VI         Table III, level-3 row
=========  =========================  =============================

Published rows are matched to measured rows by frequencies: simple steps by their
tones, step changes by sequence (``Seq. 1`` -> ``change-A``, ``Seq. 2`` ->
``change-B``, ``Seq. 3`` -> ``change-C``) and transition label (``60→70`` matches
``step<k>_hz == '60->70'``; ``[55,75]→[60,80]`` matches ``'55,75->60,80'``). A
published row without a usable measured row (algorithm not run, test failed, metric
missing) prints ``-`` and is listed under the table.
"""
from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from .config import data_dir
from .config import read_toml
from .errors import ConfigError, UnknownNameError
from .metrics import count_at_floor
from .plugins import PluginError
from .registry import algorithm_class, parse_id
from .results import atomic_write_text

__all__ = ["DEFAULT_PATH", "SUITE_TABLES", "load_published", "published_comparison",
           "write_published", "wafer_comparison", "write_wafer_published", "WAFER_PUBLISHED", "REPRODUCTION",
           "REPRODUCTIONS", "verdict", "readme_results", "update_readme", "README_BEGIN", "README_END",
           "README_SUITES"]

DEFAULT_PATH = data_dir("scenarios") / "published" / "chen_tomizuka_2013.toml"

#: suite -> (step-change table, simple-step table, level of the Table III row)
SUITE_TABLES: dict[str, tuple[str, str, int]] = {
    "level1": ("I", "II", 1),
    "level2": ("V", "IV", 2),
    "level3": ("VII", "VI", 3),
}

_TABLE_NAMES = ("I", "II", "III", "IV", "V", "VI", "VII")
REPRODUCTION = "chen2013-l1"
"""The re-implementation of the published level-1 entry itself (its rows reproduce Table II)."""
REPRODUCTIONS = {"level1": REPRODUCTION, "level2": "chen2013-l2"}
"""Per suite, the re-implementation of the published entry (level 2: Table IV); none for level 3."""
_SERIES = "ABCDEFGH"

# Simple-step metrics: (published key, label, measured column(s), scale to published units).
# "a|b": the first column a row has; the ``*_exact`` columns (benchmark.scoring) are the
# authors' own windows (MATLAB 16/Ts:19/Ts PSD window, transient_evaluation.m indexing,
# no mean removed from the 3-s transient, max |e| over [0, t_off) about the mean), so
# they are the ones compared; older tables without them fall back to the default forms.
# ||e||^2 (2) has no reproducible definition (README, "The 2013 entry itself"): e2_residual,
# the 17-20 s energy of the GA, is shown beside it.
_STEP_METRICS = (
    ("ga_db", "GA", "ga_db", 1.0),
    ("da_db", "DA", "da_{i}_exact_db|da_{i}_db", 1.0),
    ("max_amp_db", "max. amp.", "ma_exact_db|ma_db", 1.0),
    ("max_amp_hz", "@", "ma_exact_hz|ma_hz", 1.0),
    ("e2_1", "‖e‖² (1)", "e2_transient_exact|e2_transient", 1e3),
    ("e2_2", "‖e‖² (2)", "e2_residual", 1e3),
    ("max_e", "max e", "max_abs_e_exact|max_abs_e", 1e3),
    ("t_ratio", "T ratio", "t_ratio_exact|t_ratio", 1.0),
)
_CHIRP_METRICS = (   # Chen's forms (scoring._exact_chirp), else the default ones of tables without them
    ("max_e_up", "max e up", "max_e_up_exact|max_abs_up", 1e3, "max_e"),
    ("max_e_down", "max e down", "max_e_down_exact|max_abs_down", 1e3, "max_e"),
    ("ms_up", "E(e²) up", "ms_up_exact|ms_up", 1e6, "ms"),
    ("ms_down", "E(e²) down", "ms_down_exact|ms_down", 1e6, "ms"),
)


# ---------------------------------------------------------------------------
# loading

def load_published(path: Path | str | None = None) -> dict:
    """Read the transcribed published results.

    Parameters
    ----------
    path : path-like, optional
        TOML file; default ``scenarios/published/chen_tomizuka_2013.toml`` of the
        repository.

    Returns
    -------
    dict
        Plain data as parsed by :mod:`tomllib`: ``source`` (citation and
        bibliographic fields) and ``tables`` keyed ``"I"`` ... ``"VII"``, each with
        ``title``, ``suite``, ``kind``, ``units``, optional ``decimals`` and ``note``,
        and the row lists ``simulation`` and ``experiment``.

    Raises
    ------
    ConfigError
        The file is missing, is not valid TOML, or lacks a table or row list.
    """
    path = Path(path) if path is not None else DEFAULT_PATH
    data = read_toml(path).data
    if not isinstance(data.get("source"), dict) or not isinstance(data["source"].get("citation"), str):
        raise ConfigError(path, "source.citation", "a string")
    tables = data.get("tables")
    if not isinstance(tables, dict):
        raise ConfigError(path, "tables", "a table of Tables I-VII")
    for name in _TABLE_NAMES:
        table = tables.get(name)
        if not isinstance(table, dict):
            raise ConfigError(path, f"tables.{name}", "a table")
        for part in ("simulation", "experiment"):
            rows = table.get(part)
            if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
                raise ConfigError(path, f"tables.{name}.{part}", "an array of tables")
    return data


# ---------------------------------------------------------------------------
# small helpers

def _numbers(text: Any) -> tuple[float, ...]:
    """All numbers of a label such as ``'50;70'``, ``'55,75'`` or ``50.0``."""
    if text is None or (isinstance(text, float) and math.isnan(text)):
        return ()
    return tuple(float(x) for x in re.findall(r"\d+(?:\.\d+)?", str(text)))


def _transition(label: Any) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """``'60->70'``, ``'60→70'`` or ``'[55,75]→[60,80]'`` as (from, to) frequency tuples."""
    if not isinstance(label, str):
        return None
    parts = re.split(r"->|→|\\rightarrow", label)
    if len(parts) != 2:
        return None
    a, b = _numbers(parts[0]), _numbers(parts[1])
    return (a, b) if a and b else None


def _group(freqs: tuple[float, ...]) -> str:
    return ",".join(f"{f:g}" for f in freqs)


def _measured_label(label: str) -> str:
    """Published transition label in the measured frame's form (``'55,75->60,80'``)."""
    t = _transition(label)
    return f"{_group(t[0])}->{_group(t[1])}" if t else label


def _value(row: Mapping | None, column: str, scale: float = 1.0) -> float | None:
    """A finite number of a measured row in published units, else None.

    ``column`` may list alternatives, ``"a|b"``: the first one the row has a number in.
    """
    if row is None:
        return None
    if "|" in column:
        for alternative in column.split("|"):
            v = _value(row, alternative, scale)
            if v is not None:
                return v
        return None
    v = row.get(column)
    if isinstance(v, bool):
        return None
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v * scale if math.isfinite(v) else None


def _decimals(table: Mapping, key: str, value: Any) -> int:
    """Printed precision of a published number (table ``decimals`` or the literal)."""
    declared = table.get("decimals", {}).get(key)
    if isinstance(declared, int):
        return declared
    if isinstance(value, int):
        return 0
    text = repr(float(value))
    return len(text.split(".")[1]) if "." in text and "e" not in text else 2


def _cells(published: Any, measured: float | None, dec: int) -> list[str]:
    """``[published, measured, measured - published]`` formatted at ``dec`` decimals."""
    if published is None:
        return ["-", "-" if measured is None else f"{measured:.{dec}f}", "-"]
    pub = f"{float(published):.{dec}f}"
    if measured is None:
        return [pub, "-", "-"]
    diff = round(measured - float(published), dec)
    if diff == 0:
        diff = 0.0  # no "-0.00"
    return [pub, f"{measured:.{dec}f}", f"{diff:+.{dec}f}"]


def _table(header: list[str], lines: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(line) + " |" for line in lines]
    return "\n".join(out)


def _metric_header(label: str) -> list[str]:
    return [f"{label} pub", f"{label} meas", f"{label} Δ"]


def _units_line(table: Mapping, keys: list[tuple[str, str]]) -> str:
    units = table.get("units", {})
    parts = [f"{label}: {units[key]}" for key, label in keys if key in units and units[key] != "1"]
    return "Published units — " + "; ".join(parts) + "." if parts else ""


# ---------------------------------------------------------------------------
# the measured rows of one algorithm

class _Measured:
    """Measured rows of one algorithm label in one suite, with lookups by frequency."""

    def __init__(self, rows: list[dict]):
        self.rows = rows

    @staticmethod
    def _error(row: Mapping) -> str:
        err = row.get("error", "")
        if err is None or (isinstance(err, float) and math.isnan(err)):
            return ""
        return str(err)

    def _pick(self, candidates: list[dict], what: str) -> tuple[dict | None, str]:
        if not candidates:
            return None, f"no measured row for {what}"
        for row in candidates:
            if not self._error(row):
                return row, ""
        row = candidates[0]
        return None, f"{row.get('test_id', what)} failed: {self._error(row)}"

    def simple_step(self, tones: tuple[float, ...]) -> tuple[dict | None, str]:
        want = tuple(sorted(tones))
        found = [r for r in self.rows if self._kind(r) == "simple_step"
                 and tuple(sorted(_numbers(r.get("tones_hz")) or _numbers(r.get("test_id")))) == want]
        return self._pick(found, f"simple step {_group(tones)} Hz")

    def by_test(self, test_id: str) -> tuple[dict | None, str]:
        return self._pick([r for r in self.rows if str(r.get("test_id", "")) == test_id], f"test {test_id}")

    def chirp(self) -> tuple[dict | None, str]:
        return self._pick([r for r in self.rows if self._kind(r) == "chirp"], "a chirp test")

    @staticmethod
    def _kind(row: Mapping) -> str:
        kind = row.get("test_kind")
        if isinstance(kind, str) and kind:
            return kind
        tid = str(row.get("test_id", ""))
        return ("chirp" if tid.startswith("chirp-") else "step_change" if tid.startswith("change-")
                else "simple_step" if tid.startswith("step-") else "")


def _step_index(row: Mapping, label: str, used: set[int]) -> int | None:
    """Index k of the step of a step-change row whose ``step<k>_hz`` matches ``label``."""
    want = _transition(label)
    k = 1
    while f"step{k}_hz" in row:
        if k not in used and want is not None and _transition(row.get(f"step{k}_hz")) == want:
            return k
        k += 1
    return None


def _select(frame: pd.DataFrame | None, suite: str, algorithm: str) -> tuple[list[tuple[str, _Measured]], list[str]]:
    """Measured rows of ``algorithm`` (name or label) in ``suite``, grouped by label."""
    if frame is None or not isinstance(frame, pd.DataFrame) or frame.empty:
        return [], []
    sub = frame
    if "suite" in sub.columns:
        sub = sub[sub["suite"].astype(str) == suite]
    known = sorted({str(a) for a in sub["algorithm"].dropna()}) if "algorithm" in sub.columns else []
    mask = pd.Series(False, index=sub.index)
    for col in ("algorithm", "algorithm_label"):
        if col in sub.columns:
            mask |= sub[col].astype(str) == algorithm
    sub = sub[mask]
    rows = sub.to_dict("records")
    groups: dict[str, list[dict]] = {}
    for row in rows:
        label = row.get("algorithm_label")
        if not isinstance(label, str) or not label:
            label = str(row.get("algorithm", algorithm))
        groups.setdefault(label, []).append(row)
    return [(label, _Measured(r)) for label, r in groups.items()], known


# ---------------------------------------------------------------------------
# the three kinds of tables

def _series_test(sequence: str) -> str | None:
    n = _numbers(sequence)
    if len(n) != 1 or not 1 <= int(n[0]) <= len(_SERIES):
        return None
    return f"change-{_SERIES[int(n[0]) - 1]}"


def _step_change_section(name: str, table: Mapping, measured: _Measured) -> tuple[str, list[str]]:
    """Markdown of a step-change table (I, V, VII) and the list of missing comparisons."""
    rows = [(r, "") for r in table["simulation"]]
    rows += [(r, "†") for r in table["experiment"] if r.get("evident_section") == "simulation"]
    missing: list[str] = []
    footnotes: list[str] = []
    used: dict[str, set[int]] = {}
    lines = []
    for row, mark in rows:
        sequence = row.get("evident_sequence", row.get("sequence", ""))
        printed = row.get("freq", "")
        label = row.get("freq_evident", printed)
        test_id = _series_test(sequence)
        shown = printed.replace("\\rightarrow", "→")
        if "freq_evident" in row:
            shown += " ‡"
            footnotes.append(f"‡ `{printed}`: {row.get('note', 'evident misprint')}; matched as "
                             f"`{_measured_label(label)}`.")
        if mark:
            shown += " " + mark
            footnotes.append(f"† `{printed}`: {row.get('note', 'printed under Experiment')}.")
        m_row, why = measured.by_test(test_id) if test_id else (None, f"sequence '{sequence}' unknown")
        k = None
        if m_row is not None:
            k = _step_index(m_row, label, used.setdefault(test_id, set()))
            if k is None:
                why = f"{test_id} has no step {_measured_label(label)}"
                m_row = None
            else:
                used[test_id].add(k)
        if m_row is None:
            missing.append(f"{sequence} {shown.rstrip(' †‡')}: {why}")
        dec_e = _decimals(table, "e2_1", row.get("e2_1", 0.0))
        dec_m = _decimals(table, "max_e", row.get("max_e", 0.0))
        e2 = _value(m_row, f"e2_step{k}_exact|e2_step{k}", 1e3) if k else None
        mx = _value(m_row, f"max_abs_step{k}_exact|max_abs_step{k}", 1e3) if k else None
        if m_row is not None and (e2 is None or mx is None):
            missing.append(f"{sequence} {shown.rstrip(' †‡')}: {test_id} step {k} lacks a metric value")
        lines.append([sequence, shown, f"{test_id} step {k}" if k else "-"]
                     + _cells(row.get("e2_1"), e2, dec_e) + _cells(row.get("max_e"), mx, dec_m))
    header = ["seq.", "freq. (Hz)", "measured"] + _metric_header("‖e‖² (1)") + _metric_header("max e")
    parts = [f"### Table {name}: {table.get('title', '')} (simulation)", "",
             _units_line(table, [("e2_1", "‖e‖² (1)"), ("max_e", "max e")])
             + " Measured: ‖e‖² over the 3 s after the step (as the authors: no mean removed), max e over "
               "the same 3 s about their mean (as the authors' transient_duration_step_changes script; "
               "tables without these columns: the default forms, max e over the first 1 s).", "",
             _table(header, lines), ""]
    parts += [f"- {f}" for f in dict.fromkeys(footnotes)]
    return "\n".join(parts).rstrip() + "\n", missing


def _simple_step_section(name: str, table: Mapping, measured: _Measured) -> tuple[str, list[str], set[int]]:
    """Markdown of a simple-step table (II, IV, VI), missing comparisons, matched rows."""
    rows = table["simulation"]
    n_tones = max((len(r.get("da_db", [])) for r in rows), default=1) or 1
    metrics: list[tuple[str, str, str, float, int | None]] = []
    for key, label, column, scale in _STEP_METRICS:
        if key == "da_db":
            for i in range(n_tones):
                metrics.append((key, f"DA{i + 1}" if n_tones > 1 else "DA", column.format(i=i + 1), scale, i))
        else:
            metrics.append((key, label, column, scale, None))
    header = ["freq. (Hz)", "measured"]
    for _, label, _, _, _ in metrics:
        header += _metric_header(label)
    lines, missing, matched = [], [], set()
    for row in rows:
        tones = _numbers(row.get("freq"))
        m_row, why = measured.simple_step(tones)
        if m_row is None:
            missing.append(f"{row.get('freq')} Hz: {why}")
        else:
            matched.add(id(m_row))
        line = [str(row.get("freq", "")), str(m_row.get("test_id", "-")) if m_row is not None else "-"]
        absent = []
        for key, label, column, scale, i in metrics:
            pub = row.get(key)
            if i is not None:
                pub = pub[i] if isinstance(pub, list) and i < len(pub) else None
            meas = _value(m_row, column, scale)
            if m_row is not None and meas is None:
                absent.append(column.split("|")[-1])
            line += _cells(pub, meas, _decimals(table, key, pub if pub is not None else 0.0))
        if absent:
            missing.append(f"{row.get('freq')} Hz: {m_row.get('test_id')} lacks {', '.join(absent)}")
        lines.append(line)
    units = _units_line(table, [("ga_db", "GA, DA, max. amp."), ("max_amp_hz", "@"), ("e2_1", "‖e‖²"),
                                ("max_e", "max e")])
    parts = [f"### Table {name}: {table.get('title', '')} (simulation)", "", units, "",
             _table(header, lines), ""]
    return "\n".join(parts), missing, matched


def _chirp_section(table: Mapping, level: int, measured: _Measured) -> tuple[str, list[str]]:
    """Markdown of the Table III row of ``level`` and the missing comparisons."""
    rows = [r for r in table["simulation"] if r.get("level") == level]
    missing: list[str] = []
    header = ["level", "measured"]
    for _, label, _, _, _ in _CHIRP_METRICS:
        header += _metric_header(label)
    lines = []
    m_row, why = measured.chirp()
    if m_row is None:
        missing.append(f"level {level} chirp: {why}")
    for row in rows:
        line = [f"Level {level}", str(m_row.get("test_id", "")) if m_row is not None else "-"]
        absent = []
        for key, _, column, scale, _unit in _CHIRP_METRICS:
            meas = _value(m_row, column, scale)
            if m_row is not None and meas is None:
                absent.append(column.split("|")[-1])
            line += _cells(row.get(key), meas, _decimals(table, key, row.get(key, 0.0)))
        if absent:
            missing.append(f"level {level} chirp: {m_row.get('test_id')} lacks {', '.join(absent)}")
        lines.append(line)
    if not rows:
        missing.append(f"Table III has no simulation row for level {level}")
    units = table.get("units", {})
    parts = [f"### Table III: {table.get('title', '')} — level-{level} row (simulation)", "",
             f"Published units — max e: {units.get('max_e', '?')}; E(e²): {units.get('ms', '?')}. Measured as the "
             "authors' driver computes them (tables with the `*_exact` chirp columns): max e the largest e, signed, "
             "over the up sweep [T1, T1 + Tb] and over [T1 + Tb + T2, T1 + Tb + 2 T2]; E(e²) the sum of e² over "
             "each window divided by Tb fs; on the benchmark's chirp generator (`[chirp] generator = \"gipsa\"`).",
             "", _table(header, lines), ""]
    return "\n".join(parts), missing


# ---------------------------------------------------------------------------
# verdicts: every published simple-step and chirp number against the project's best entry

#: Published key -> True when a larger value is better (GA, DA), False when smaller is (the rest).
_HIGHER_BETTER = {"ga_db": True, "da_db": True, "max_amp_db": False, "e2_1": False, "max_e": False,
                  "t_ratio": False, "max_e_up": False, "max_e_down": False, "ms_up": False, "ms_down": False}
#: Algorithms that are not entries of the project (the reference run, the reproduction itself).
_NOT_ENTRIES = ("baseline", *REPRODUCTIONS.values())


def verdict(published: float, best: float | None, higher_better: bool, dec: int) -> str:
    """``beaten by x`` / ``met`` / ``short by x`` of ``best`` against ``published`` at ``dec`` decimals.

    ``met`` when the two agree to the printed digits (within half a unit of the last printed
    decimal); otherwise the margin, in the published units, better or worse.
    """
    if best is None:
        return "-"
    margin = (best - published) if higher_better else (published - best)
    if abs(margin) <= 0.5 * 10.0 ** -dec + 1e-12:
        return "met"
    return f"{'beaten' if margin > 0 else 'short'} by {abs(margin):.{dec}f}"


def _entries(frame: pd.DataFrame | None, suite: str) -> list[tuple[str, _Measured]]:
    """Measured rows of every entry (algorithm label) of ``suite`` but the baseline and the reproduction."""
    if frame is None or not isinstance(frame, pd.DataFrame) or frame.empty or "algorithm" not in frame.columns:
        return []
    names = sorted({str(a) for a in frame["algorithm"].dropna()} - set(_NOT_ENTRIES))
    out: list[tuple[str, _Measured]] = []
    for name in names:
        out += _select(frame, suite, name)[0]
    return out


def _published_numbers(suite: str, tables: Mapping):
    """Every published simulation number of the suite's simple-step table and its Table III row, as
    ``(what, key, published, column, scale, decimals, pick)``; ``pick(measured)`` gives the measured row."""
    _, step_name, level = SUITE_TABLES[suite]
    table = tables[step_name]
    for row in table["simulation"]:
        tones = _numbers(row.get("freq"))
        pick = (lambda m, t=tones: m.simple_step(t))
        for key, label, column, scale in _STEP_METRICS:
            if key not in _HIGHER_BETTER:
                continue
            pubs = row.get(key)
            if key == "da_db":
                for i, pub in enumerate(pubs if isinstance(pubs, list) else [pubs]):
                    name = f"DA{i + 1}" if isinstance(pubs, list) and len(pubs) > 1 else "DA"
                    if pub is not None:
                        yield (f"{row.get('freq')} Hz {name}", key, pub, column.format(i=i + 1), scale,
                               _decimals(table, key, pub), pick)
            elif pubs is not None:
                yield f"{row.get('freq')} Hz {label}", key, pubs, column, scale, _decimals(table, key, pubs), pick
    chirp = tables["III"]
    for row in (r for r in chirp["simulation"] if r.get("level") == level):
        for key, label, column, scale, _unit in _CHIRP_METRICS:
            if row.get(key) is not None:
                yield (f"chirp {label}", key, row.get(key), column, scale,
                       _decimals(chirp, key, row.get(key, 0.0)), lambda m: m.chirp())


def simple_step_targets(suite: str, tables: Mapping | None = None) -> dict[tuple[float, ...], dict[str, Any]]:
    """The published simulation row of every simple step of ``suite`` (its tones as the key):
    ``da_db`` (a list, one per tone), ``max_amp_db``, ``t_ratio`` and ``ga_db`` as printed
    (``None`` where the table has none). ``tables``: those of :func:`load_published` (default
    the repository's transcription)."""
    if suite not in SUITE_TABLES:
        raise UnknownNameError("published suite", suite, sorted(SUITE_TABLES))
    tables = load_published()["tables"] if tables is None else tables
    out = {}
    for row in tables[SUITE_TABLES[suite][1]]["simulation"]:
        da = row.get("da_db")
        out[_numbers(row.get("freq"))] = {
            "da_db": [float(v) for v in (da if isinstance(da, list) else [da])] if da is not None else None,
            **{key: (None if row.get(key) is None else float(row[key]))
               for key in ("max_amp_db", "t_ratio", "ga_db")}}
    return out


def _verdict_section(frame: pd.DataFrame | None, suite: str, tables: Mapping) -> str:
    """Markdown: per published simulation number, the reproduction, the best entry and the verdict."""
    _, step_name, level = SUITE_TABLES[suite]
    reproduction = REPRODUCTIONS.get(suite, "")
    repro = _select(frame, suite, reproduction)[0] if reproduction else []
    repro_m = repro[0][1] if repro else _Measured([])
    entries = _entries(frame, suite)
    lines = []
    for what, key, pub, column, scale, dec, pick in _published_numbers(suite, tables):
        r_row, _ = pick(repro_m)
        rep = _value(r_row, column, scale)
        best, who = None, "-"
        for label, measured in entries:
            m_row, _ = pick(measured)
            v = _value(m_row, column, scale)
            if v is not None and (best is None or (v > best if _HIGHER_BETTER[key] else v < best)):
                best, who = v, label
        lines.append([what, f"{float(pub):.{dec}f}", "-" if rep is None else f"{rep:.{dec}f}",
                      "-" if best is None else f"{best:.{dec}f}", who,
                      verdict(float(pub), best, _HIGHER_BETTER[key], dec)])
    header = ["published number", "published", f"reproduction ({reproduction or 'none'})", "best entry", "entry",
              "verdict"]
    counts = {v: sum(1 for ln in lines if ln[-1].startswith(v)) for v in ("beaten", "met", "short")}
    parts = [f"## Verdicts: every published simulation number of Tables {step_name} and III (level {level})", "",
             "Best entry: the best value over the project's algorithms in this table (not the baseline, not "
             f"the reproduction); verdict against the published number at its printed precision "
             f"(`met`: equal to the printed digits). GA and DA: higher is better; the rest: lower. "
             f"Count: {counts['beaten']} beaten, {counts['met']} met, {counts['short']} short.", "",
             _table(header, lines), ""]
    return "\n".join(parts)


#: Issue 14's targets: the published numbers ``algorithm`` must meet with its defaults (DA, MA, T ratio of every
#: simple step, the chirp's max e and E(e^2)) and GA within ``TARGET_GA_SLACK_DB`` (the noise-only ceiling bounds it).
TARGET_KEYS = ("ga_db", "da_db", "max_amp_db", "t_ratio", "max_e_up", "max_e_down", "ms_up", "ms_down")
TARGET_GA_SLACK_DB = 0.3
#: The observers whose target cells ``published.md`` shows (each when the table has its rows): the
#: issue's ``anbdo-multiq`` and the direct-Q design, the one whose Q can reach every DA and MA
#: cell (``python -m benchmark limits``).
TARGET_ALGORITHMS = ("anbdo-multiq", "anbdo-directq")


def _target_met(key: str, published: float, value: float | None, dec: int) -> bool | None:
    if value is None:
        return None
    if key == "ga_db":
        return value >= published - TARGET_GA_SLACK_DB - 0.5 * 10.0 ** -dec
    return not verdict(published, value, _HIGHER_BETTER[key], dec).startswith("short")


def _targets_section(frame: pd.DataFrame | None, suite: str, tables: Mapping, algorithm: str = "anbdo-multiq") -> str:
    """Markdown: issue 14's target cells for every label of ``algorithm`` (its defaults, and margin runs such as
    ``anbdo-multiq[alpha_scale=0.998]`` when the frame has them), value and verdict, with GA's noise-only ceiling."""
    family = _family(algorithm)
    labels = [(label, m) for name in sorted({str(a) for a in frame["algorithm"].dropna()}
                                            if isinstance(frame, pd.DataFrame) and "algorithm" in frame else [])
              if _family(name) == family for label, m in _select(frame, suite, name)[0]]
    labels.sort(key=lambda lm: (lm[0] != algorithm, lm[0]))
    _, step_name, level = SUITE_TABLES[suite]
    title = f"## Targets (issue 14): `{algorithm}` against Tables {step_name} and III (level {level})"
    if not labels:
        return "\n".join([title, "", f"No rows of `{algorithm}`.", ""])
    lines, met = [], {label: [0, 0] for label, _ in labels}
    for what, key, pub, column, scale, dec, pick in _published_numbers(suite, tables):
        if key not in TARGET_KEYS:
            continue
        cells = []
        for label, measured in labels:
            row, _ = pick(measured)
            v = _value(row, column, scale)
            ok = _target_met(key, float(pub), v, dec)
            if ok is not None:
                met[label][0] += int(ok)
                met[label][1] += 1
            text = "-" if v is None else f"{v:.{dec}f}"
            if key == "ga_db" and v is not None:
                ceiling = _value(row, "ga_noise_only_db", 1.0)
                text += f" (ceiling {ceiling:.2f})" if ceiling is not None and math.isfinite(ceiling) else ""
            cells.append(text + ("" if ok is None else " ✓" if ok else
                                 f" ✗ {verdict(float(pub), v, _HIGHER_BETTER[key], dec)}"))
        lines.append([what, f"{float(pub):.{dec}f}", *cells])
    header = ["published number", "published", *[f"`{label}`" for label, _ in labels]]
    summary = "; ".join(f"`{label}` meets {a} of {n}" for label, (a, n) in met.items())
    return "\n".join([title, "",
                      "Issue 14's targets with the algorithm's defaults (and any margin runs of it in this table, e.g. "
                      f"`--param {algorithm}.alpha_scale=0.998`): DA, MA and T ratio of every simple step and the "
                      "chirp's max e and E(e²) at least as good as published (at the printed precision), GA within "
                      f"{TARGET_GA_SLACK_DB:g} dB of it, its noise-only ceiling (`ga_noise_only_db`: GA with no "
                      f"residual disturbance) beside it. {summary}.", "", _table(header, lines), ""])


# ---------------------------------------------------------------------------
# public API

def published_comparison(frame: pd.DataFrame, suite: str, algorithm: str = "anbdo-multiq", *,
                         published: Mapping | None = None) -> str:
    """Markdown comparing the published simulation results with measured ones.

    Parameters
    ----------
    frame : pandas.DataFrame
        Summary frame, one row per algorithm x test (columns as written by
        :func:`benchmark.results.summary_frame`: ``suite``, ``test_id``, ``test_kind``,
        ``tones_hz``, ``algorithm``, ``algorithm_label``, the metrics in SI units and
        ``error``). Missing columns, rows or values are reported, never fatal.
    suite : str
        ``"level1"``, ``"level2"`` or ``"level3"``.
    algorithm : str, optional
        Algorithm name (or label) whose rows are compared; several labels of one
        algorithm name get one section each.
    published : mapping, optional
        Data of :func:`load_published`; read from the default file when omitted.

    Returns
    -------
    str
        Markdown: for the suite's step-change table, simple-step table and Table III
        row, each published simulation number (``pub``) beside the measured one
        (``meas``, converted to the published units) and ``Δ = meas - pub``, three
        columns per metric; ``-`` where nothing was measured, with the reason listed
        under the table.

    Raises
    ------
    UnknownNameError
        ``suite`` is not one of the three levels.
    """
    if suite not in SUITE_TABLES:
        raise UnknownNameError("suite with published results", suite, SUITE_TABLES)
    data = published if published is not None else load_published()
    tables = data["tables"]
    change_name, step_name, level = SUITE_TABLES[suite]
    groups, known = _select(frame, suite, algorithm)
    parts = [f"# Published vs measured: {suite}, {algorithm}", "",
             f"Published: {data['source']['citation']} — simulation rows of Tables {change_name}, "
             f"{step_name} and the level-{level} row of Table III, numbers as printed.",
             "Measured: this harness's summary frame, converted to the published units. "
             "Δ = measured − published.", ""]
    report_missing = bool(groups)
    if not groups:
        why = (f"the frame has no rows of algorithm '{algorithm}' in suite {suite}"
               + (f" (algorithms present: {', '.join(known)})" if known else ""))
        parts += [f"**No measured rows:** {why}; every measured cell is '-'.", ""]
        groups = [(algorithm, _Measured([]))]
    for label, measured in groups:
        if len(groups) > 1 or label != algorithm:
            parts += [f"## Measured: `{label}`", ""]
        text, missing = _step_change_section(change_name, tables[change_name], measured)
        parts += [text]
        parts += _missing_block(missing, report_missing)
        text, missing, matched = _simple_step_section(step_name, tables[step_name], measured)
        parts += [text]
        parts += _missing_block(missing, report_missing)
        extra = [str(r.get("test_id", "")) for r in measured.rows
                 if measured._kind(r) == "simple_step" and id(r) not in matched and not measured._error(r)]
        if extra:
            parts += [f"Measured simple steps with no published simulation row: {', '.join(extra)}.", ""]
        text, missing = _chirp_section(tables["III"], level, measured)
        parts += [text]
        parts += _missing_block(missing, report_missing)
    notes = [(name, tables[name]["note"]) for name in (change_name, step_name, "III") if tables[name].get("note")]
    if notes:
        parts += ["## Transcription notes", ""] + [f"- Table {n}: {note}" for n, note in notes] + [""]
    return "\n".join(parts).rstrip() + "\n"


def _missing_block(missing: list[str], show: bool = True) -> list[str]:
    if not missing or not show:
        return []
    return ["Not compared (measured cells '-'):", ""] + [f"- {m}" for m in missing] + [""]


def write_published(folder: Path | str, frame: pd.DataFrame, suite: str,
                    algorithm: str = "anbdo-multiq", reproduction: str | None = "") -> Path:
    """Write :func:`published_comparison` to ``<folder>/published.md`` atomically.

    When the frame has healthy rows of ``reproduction`` (the authors' entry re-implemented;
    ``""``: the suite's, :data:`REPRODUCTIONS`; ``None``: none), its comparison follows that
    of ``algorithm``; the verdicts (:func:`verdict`) close the file.

    Parameters
    ----------
    folder : path-like
        Output folder (created if needed).
    frame : pandas.DataFrame
        Summary frame of the suite.
    suite : str
        ``"level1"``, ``"level2"`` or ``"level3"``.
    algorithm : str, optional
        Algorithm name (or label) to compare.

    Returns
    -------
    pathlib.Path
        Path of the written file. The text goes to a temporary file in ``folder``
        that is then renamed over ``published.md`` (``os.replace``), so readers never
        see a partial file.
    """
    path = Path(folder) / "published.md"
    text = published_comparison(frame, suite, algorithm)
    if reproduction == "":
        reproduction = REPRODUCTIONS.get(suite)
    if reproduction and reproduction != algorithm and _has_rows(frame, reproduction):
        text += "\n" + published_comparison(frame, suite, reproduction)
    tables = load_published()["tables"]
    for target in dict.fromkeys((algorithm, *TARGET_ALGORITHMS)):
        if target == algorithm or _has_rows(frame, target):
            text += "\n" + _targets_section(frame, suite, tables, target)
    text += "\n" + _verdict_section(frame, suite, tables)
    atomic_write_text(path, text)
    return path


def _has_rows(frame: pd.DataFrame | None, algorithm: str) -> bool:
    """Whether ``frame`` has a row of ``algorithm`` (name or label) without an error."""
    if frame is None or frame.empty:
        return False
    names = [frame[c] for c in ("algorithm", "algorithm_label") if c in frame.columns]
    if not names:
        return False
    mine = names[0] == algorithm
    for col in names[1:]:
        mine |= col == algorithm
    errors = frame["error"].fillna("").astype(str) if "error" in frame.columns else pd.Series("", index=frame.index)
    return bool((mine & (errors == "")).any())


# ---------------------------------------------------------------------------
# the wafer suite: Chen & Tomizuka (2015), section 4

WAFER_PUBLISHED = data_dir("scenarios") / "published" / "chen_tomizuka_2015.toml"


def _num(row, column):
    if row is None or column not in row or pd.isna(row[column]):
        return None
    return float(row[column])


def _cell(measured, published, fmt, pfmt=None):
    """``measured (published)``; ``pfmt`` formats the published number (default ``fmt``)."""
    m = "-" if measured is None else ("inf" if math.isinf(measured) else fmt.format(measured))
    return m if published is None else f"{m} ({(pfmt or fmt).format(published)})"


def _rows(frame, algorithm, test_id):
    sel = frame[(frame["algorithm"] == algorithm) & (frame["test_id"] == test_id)]
    sel = sel[sel["error"].fillna("").astype(str) == ""]
    return [(r, json.loads(r["params"]) if isinstance(r.get("params"), str) else {}) for _, r in sel.iterrows()]


def _pick(frame, algorithm, test_id, n=None, paa=None):
    """The row of ``test_id`` run with ``n`` tones (and PAA ``paa``, if given), most recent first."""
    found = [(r, p) for r, p in _rows(frame, algorithm, test_id)
             if (n is None or int(p.get("n", 1)) == n) and (paa is None or p.get("paa") == paa)]
    found.sort(key=lambda rp: str(rp[0].get("computed_at", "")), reverse=True)
    return found


def wafer_comparison(frame: pd.DataFrame, algorithm: str = "anbdo-directq", path: Path | str | None = None) -> str:
    """Markdown: Tables I-II, the 18 Hz case and Fig. 11 of the 2015 seed beside the measured numbers."""
    pub = read_toml(Path(path) if path else WAFER_PUBLISHED).data
    src = pub["source"]["citation"]
    lines = [f"# wafer: measured (published) — {src}", "",
             "Every cell is `measured (published)`; published numbers are experiments on the testbed "
             "(section 4), measured ones this harness's simulation of the wafer-stage plant. Overall: the "
             "observer-on window [t_on, t_off); steady state: [t_on + "
             f"{pub['evaluation']['steady_state_after_on_s']:g} s, t_off).", ""]
    missing = []
    header = ("| freq. (Hz) | 3σ before (m) | 3σ after, overall (m) | overall reduction (%) | "
              "3σ after, steady state (m) | steady-state reduction (%) | convergence (samples) |")
    rule = "|---|---|---|---|---|---|---|"
    for name, n in (("I", 1), ("II", 2)):
        table = pub["tables"][name]
        lines += [f"## Table {name}: {table['title']}", "", header, rule]
        for prow in table["experiment"]:
            found = _pick(frame, algorithm, prow["test"], n=n)
            row = found[0][0] if found else None
            if row is None:
                missing.append(f"Table {name}, {prow['freq']} Hz ({prow['test']}, n = {n})")
            lines.append("| " + " | ".join([
                prow["freq"],
                _cell(_num(row, "sigma3_ol"), prow["sigma3_before"], "{:.2e}"),
                _cell(_num(row, "sigma3_cl"), prow["sigma3_after_overall"], "{:.2e}"),
                _cell(_num(row, "sigma3_reduction_pct"), prow["red_overall_pct"], "{:.1f}"),
                _cell(_num(row, "sigma3_ss_cl"), prow["sigma3_after_ss"], "{:.2e}"),
                _cell(_num(row, "sigma3_ss_reduction_pct"), prow["red_ss_pct"], "{:.2f}", "{:.1f}"),
                _cell(_num(row, "conv_samples"), None, "{:.0f}"),
            ]) + " |")
        lines.append("")
    env = pub["text"]["environment"]
    found = _pick(frame, algorithm, env["test"], n=1)
    row = found[0][0] if found else None
    if row is None:
        missing.append(f"the 18 Hz case ({env['test']})")
    lines += ["## The 18 Hz environmental vibration (Figs. 9-10)", "",
              "| 3σ before (m) | 3σ after (m) | reduction (%) | convergence (samples) |", "|---|---|---|---|",
              "| " + " | ".join([_cell(_num(row, "sigma3_ss_ol"), env["sigma3_before"], "{:.3e}"),
                                 _cell(_num(row, "sigma3_ss_cl"), env["sigma3_after"], "{:.3e}"),
                                 _cell(_num(row, "sigma3_ss_reduction_pct"), env["red_pct"], "{:.1f}"),
                                 _cell(_num(row, "conv_samples"), env["convergence_steps"], "{:.0f}")]) + " |", ""]
    init = pub["text"]["initialisation"]
    runs = _pick(frame, algorithm, init["test"], paa="oe")
    runs.sort(key=lambda rp: float(rp[1].get("f0_oe", 0.0)))
    lines += ["## Initialisation far from the tone (Fig. 11)", "",
              "| run | initial estimate (Hz) | adaptation gain f0_oe | convergence (samples) | steady-state reduction (%) |",
              "|---|---|---|---|---|"]
    if len(runs) < 2:
        missing.append(f"Fig. 11: two output-error runs of {init['test']} (default and aggressive gain)")
    for label, (row, params) in zip(("far", "far, aggressive gain"), runs[:1] + runs[-1:] if len(runs) >= 2 else runs):
        target = init["convergence_steps_aggressive"] if label.endswith("gain") else None
        lines.append("| " + " | ".join([label, ", ".join(f"{f:g}" for f in params.get("init_hz", [])),
                                         f"{float(params.get('f0_oe', float('nan'))):g}",
                                         _cell(_num(row, "conv_samples"), target, "{:.0f}"),
                                         _cell(_num(row, "sigma3_ss_reduction_pct"), None, "{:.2f}")]) + " |")
    lines.append("")
    if missing:
        lines += ["Not measured (run `make run-wafer`):", ""] + [f"- {m}" for m in missing] + [""]
    return "\n".join(lines)


def write_wafer_published(folder: Path | str, frame: pd.DataFrame, algorithm: str = "anbdo-directq") -> Path:
    """Write :func:`wafer_comparison` to ``<folder>/published.md`` atomically."""
    path = Path(folder) / "published.md"
    atomic_write_text(path, wafer_comparison(frame, algorithm))
    return path


# ---------------------------------------------------------------------------
# the HDD suite: Shahsavari, Pan & Horowitz, section V.A

HDD_PUBLISHED = data_dir("scenarios") / "published" / "shahsavari_2015.toml"

#: the issue's targets (issue 11) the measured values are checked against in published.md
HDD_TARGETS = {"within_db": 6.0, "min_att_db": 40.0, "bb_att_db": 20.0, "bb_floor_db": 3.0, "amp_db": 3.0,
               "id_db": 3.0, "id_deg": 20.0, "theta_m_rel": 0.25, "replay_db": 1.0}


def _per_harmonic(row, prefix: str, n: int) -> list[float]:
    return [float(row.get(f"{prefix}_{h}_db", math.nan)) for h in range(1, n + 1)]


def _floor_prefix(row, n: int, under_algorithm: bool) -> str:
    """The floor columns the NRRO counts use: ``harm_floor_alg`` (the algorithm's own run on the
    non-repeatable part, when the row has it) or ``harm_floor`` (the baseline loop's)."""
    alg = _per_harmonic(row, "harm_floor_alg", n)
    return "harm_floor_alg" if under_algorithm and all(math.isfinite(v) for v in alg) else "harm_floor"


def _over_floor_db(row, n: int, under_algorithm: bool = True) -> float:
    """Median over the compensated harmonics of the closed-loop amplitude over the NRRO floor, in dB
    (the floor: the NRRO's own amplitude in that bin on the same realisation, under the algorithm
    (``harm_floor_alg_<h>_db``) or the baseline loop (``harm_floor_<h>_db``); 0 dB when every harmonic
    is compensated down to it, negative where the algorithm also rejects some of the NRRO within the bin)."""
    att, floor = _per_harmonic(row, "harm_att", n), _per_harmonic(row, _floor_prefix(row, n, under_algorithm), n)
    return float(pd.Series([f - a for a, f in zip(att, floor)]).median())   # inf: no NRRO (RRO-only test)


def _broadband_count(row, n: int, under_algorithm: bool = True) -> int:
    """Harmonics with >= 20 dB of attenuation or within 3 dB of the attenuation the NRRO floor allows
    (the floor under the algorithm when the row has it, else the baseline loop's): the row's own count
    (``harm_n_at_floor`` / ``harm_n_at_floor_baseline``, with the suite's ``harmonic_floor_count_db``)
    when it has one, else counted here with the issue's 20 / 3 dB."""
    prefix = _floor_prefix(row, n, under_algorithm)
    given = _num(row, "harm_n_at_floor" if prefix == "harm_floor_alg" else "harm_n_at_floor_baseline")
    if given is not None and math.isfinite(given):
        return int(given)
    att, floor = _per_harmonic(row, "harm_att", n), _per_harmonic(row, prefix, n)
    return count_at_floor(att, floor, HDD_TARGETS["bb_att_db"], HDD_TARGETS["bb_floor_db"])


def _hdd_case_lines(rows: pd.DataFrame, missing: list[str]) -> list[str]:
    """One table line per plant case and test of ``rows`` (one algorithm label); absent ones go to ``missing``."""
    t = HDD_TARGETS
    lines: list[str] = []
    cases = ["hdd-vcm", "hdd-vcm-lt", "hdd-vcm-ht"]
    for plant in cases + sorted(set(rows["plant"]) - set(cases)):
        for test_id in ("rro58", "rro58-nrro"):
            sel = rows[(rows["plant"] == plant) & (rows["test_id"] == test_id)]
            if not len(sel):
                missing.append(f"{plant} / {test_id}")
                continue
            r = sel.sort_values("computed_at").iloc[-1]
            n = int(r.get("harm_n_compensated", 58))
            theory = r.get("harm_theory_db", math.nan)
            ratio = r.get("theta_m_ratio", math.nan) / r.get("theta_m_ratio_theory", math.nan)
            over_floor = (_over_floor_db(r, n), _over_floor_db(r, n, False))
            nrro = math.isfinite(over_floor[0])
            # the RRO-only targets (theory, >= 40 dB, θ_M ratio, replay) are shown without a target on NRRO rows
            rro_target = (lambda v: None) if nrro else (lambda v: v)
            lines.append("| " + " | ".join([
                plant, test_id,
                _cell(_num(r, "harm_att_mean_db"), theory, "{:.2f}"),
                f"{_cell(_num(r, 'harm_att_min_db'), None, '{:.2f}')} @ {int(r['harm_att_min_h'])}",
                _cell(_num(r, "harm_n_within_6db_theory"), rro_target(n), "{:.0f}"),
                _cell(_num(r, "harm_n_ge_40db"), rro_target(n), "{:.0f}"),
                f"{_cell(float(_broadband_count(r, n)), n, '{:.0f}')} / {_broadband_count(r, n, False)}" if nrro
                else "- (no NRRO)",
                f"{_cell(_num(r, 'harm_amp_max_db'), t['amp_db'], '{:.2f}')} @ {int(r.get('harm_amp_max_h', 0))}",
                f"{r.get('halfharm_rms_cl', math.nan) * 1e9:.3f} / {r.get('halfharm_rms_ol', math.nan) * 1e9:.3f}",
                f"{r.get('id_err_db_max', math.nan):.1f} / {r.get('id_err_deg_max', math.nan):.0f} "
                f"({t['id_db']:g} / {t['id_deg']:g})",
                _cell(_num(r, "id_n_within"), n, "{:.0f}"),
                _cell(ratio, rro_target(1.0), "{:.3f}", "{:.0f} ± 0.25"),
                f"{r.get('replay_delta_mean_db', math.nan):+.2f} / {r.get('replay_delta_max_db', math.nan):.2f}"
                + ("" if nrro else f" ({t['replay_db']:g})"),
                _cell(_num(r, "harm_conv_s"), None, "{:.2f}"),
                _cell(_num(r, "us_per_sample"), None, "{:.3f}"),
                f"{r.get('rro3s_cl', math.nan) * 1e9:.3f} / {r.get('rro3s_ol', math.nan) * 1e9:.3f}",
                f"{r.get('nrro3s_cl', math.nan) * 1e9:.2f} / {r.get('nrro3s_ol', math.nan) * 1e9:.2f}",
                f"{r.get('ma_db', math.nan):.1f} @ {r.get('ma_hz', math.nan):.0f}",
                (f"{_cell(_num(r, 'interline_amp_max_db'), t['amp_db'], '{:.2f}')} @ "
                 f"{r.get('interline_amp_max_hz', math.nan):.0f}") if _num(r, "interline_amp_max_db") is not None
                else "-",
                f"{over_floor[0]:+.1f} / {over_floor[1]:+.1f}" if nrro else "- (no NRRO)",
                (f"{_cell(_num(r, 'harm_rro_att_min_db'), None, '{:.1f}')} @ "
                 f"{int(r['harm_rro_att_min_h'])}") if _num(r, "harm_rro_att_min_db") is not None else "-",
            ]) + " |")
    return lines


def _family(name: str) -> str:
    try:
        return parse_id(name)[0]
    except PluginError:   # not an algorithm id (a plugin's odd name): its own family
        return name


def _algorithm_summary(label: str) -> str:
    """The registered summary of a versioned id such as ``afc-unknown-plant-v2`` (labels with parameters: none)."""
    if "[" in label or _family(label) == label:
        return ""
    try:
        return str(getattr(algorithm_class(label), "summary", ""))
    except UnknownNameError:
        return ""


def hdd_comparison(frame: pd.DataFrame, algorithm: str = "afc-unknown-plant", path: Path | str | None = None) -> str:
    """Markdown: the seed's Table I, setting and claims beside the measured numbers of every plant case
    (one table per label of ``algorithm``: Table I's parameters first, then selectable variants)."""
    pub = read_toml(Path(path) if path else HDD_PUBLISHED).data
    lines = [f"# hdd: measured (seed) — {pub['source']['citation']}", "",
             "The seed prints Table I, the setting (section V) and curves (Figs. 2-6) without numbers; the "
             "numbers it implies are derived with its own formulas (below). Every cell is `measured (seed or "
             "target)`; targets are issue 11's. Measured: suite `hdd` (14 s, harmonic metrics over the last 2 s = "
             "240 revolutions), one row per plant case (room temperature `hdd-vcm`, low `hdd-vcm-lt`, high "
             "`hdd-vcm-ht`) and test (`rro58`: RRO only; `rro58-nrro`: with fan vibration, rotational "
             "vibration and measurement noise).", ""]
    family = _family(algorithm)
    same_family = frame["algorithm"].astype(str).map(lambda name: _family(name) == family)
    rows = frame[same_family & (frame["error"].fillna("").astype(str) == "")]
    main = rows[rows["algorithm_label"] == algorithm]
    params = json.loads(main.iloc[0]["params"]) if len(main) else {}
    lines += ["## Table I (hyper-parameters)", "", "| parameter | measured run | seed |", "|---|---|---|"]
    for prow in pub["parameters"]:
        key = prow["measured"].split(".")[-1]
        got = params.get(key)
        lines.append(f"| {prow['name']} | {'-' if got is None else f'{got:.10g}'} | "
                     f"{prow.get('printed', prow['value'])} |")
    lines.append("")
    lines += ["## Numbers the seed implies (its own formulas)", "", "| quantity | formula | value |", "|---|---|---|"]
    lines += [f"| {d['name']} | `{d['formula']}` | {d['value']:.6g} |" for d in pub["derived"]]
    lines.append("")
    header = ["plant", "test", "harm. att. mean (dB)", "harm. att. min (dB) @ h", "within 6 dB of theory (of 58)",
              ">= 40 dB (of 58)", ">= 20 dB or floor - 3 dB (of 58; floor under the algorithm / baseline loop)",
              "largest amp. uncomp. (dB) @ h",
              "excitation at PES, RMS closed / open (nm)", "B/A error max (dB / deg)", "within 3 dB & 20 deg",
              "θ_M ratio / theory", "frozen replay Δ mean / max (dB)", "convergence (s)", "us/sample",
              "RRO 3σ closed / open (nm)", "NRRO 3σ closed / open (nm)", "PSD max. amp. (dB) @ Hz",
              "broadband amp. between the lines, max (dB) @ Hz",
              "closed-loop harmonic over NRRO floor, median (dB; under the algorithm / baseline loop)",
              "repeatable part with the NRRO on: att. min (dB) @ h"]
    missing: list[str] = []
    labels = sorted(set(rows["algorithm_label"]) | {algorithm}, key=lambda lbl: (lbl != algorithm, lbl))
    for label in labels:
        title = ("Table I's parameters" if label == algorithm else
                 f"`{label}` (a selectable variant, not the seed's Table I)")
        summary = _algorithm_summary(label)
        if summary:
            title += f": {summary}"
        lines += [f"## Per plant case: {title}", "",
                  "Targets (in parentheses in the cells): within 6 dB of theory and >= 40 dB on every harmonic, θ_M "
                  "ratio within 25 % of theory and replay within 1 dB without NRRO (`rro58`; on `rro58-nrro` those "
                  "cells are shown without a target: the NRRO sits in every bin); >= 20 dB or within 3 dB of the NRRO "
                  "floor with it; no amplification > 3 dB; model within 3 dB / 20 deg.", "",
                  "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += _hdd_case_lines(rows[rows["algorithm_label"] == label], missing if label == algorithm else [])
        lines.append("")
    lines += ["Columns: attenuation per harmonic by synchronous averaging (Fig. 5), theory "
              "`20 log10((1 - β + α)/(1 - β))`; the NRRO floor of a harmonic is the attenuation the non-repeatable "
              "part allows in its bin: its own amplitude there, computed on the same realisation (the fan, RV and "
              "noise components alone, same window, no chance element), under the algorithm (its response to that "
              "part alone: new instances, same parameters and seed, run on it and on no disturbance, differenced; "
              "an adaptive feedforward reacts to the NRRO inside its notch, which moves the NRRO left in the bin; "
              "the count's target) and through the "
              "baseline loop (what the NRRO leaves under any pure feedforward such as the frozen replay); the "
              "repeatable part's attenuation is the two runs' difference against the open loop's RRO part (its "
              "response to the RRO when the algorithm is linear in the disturbance, as it is once its model is "
              "fixed); the largest amplification is "
              "over the uncompensated harmonics 59-174; the excitation's own contribution is the RMS of the PES "
              "at the half-harmonic lines where it lies (closed / open loop); B/A is the identified model against "
              "the true loop over the 58 harmonics (Fig. 3); θ_M ratio: median over the harmonics of "
              "|θ_M| / |Â E_ol| against `(1 - β)/(1 - β + α)` (Fig. 4); frozen replay: the learned feedforward "
              "(Fig. 6) replayed with adaptation and excitation off, its mean and largest per-harmonic "
              "difference from the adaptive run; convergence: time the mean compensated attenuation settles "
              "within 3 dB of its final value (the seed: \"converge ... quickly\", Figs. 2 and 4, no number); "
              "3σ over the harmonic window (the RRO part includes the 116 uncompensated harmonics); PSD max. amp.: "
              "largest closed- over open-loop PSD ratio, which with NRRO on sits on an excitation line "
              "((h - 1/2) 120 Hz, e.g. 780 Hz): the excitation's own contribution; broadband amp. between the lines: "
              "the same over the 60 Hz bands between the harmonics and the excitation lines (power ratio per band), "
              "i.e. without the excitation's contribution; closed-loop harmonic over the "
              "floor: with the RRO buried in the NRRO (0.05 nm per harmonic), a harmonic compensated down to the "
              "NRRO reads 0 dB, below 0 where the adaptation also rejects part of the NRRO within the bin, above "
              "where it leaves RRO or amplifies the NRRO there (a harmonic beyond +3 dB misses the "
              "`>= 20 dB or floor - 3 dB` count).", ""]
    lines += ["## Figures (curves in the seed, no printed numbers)", "", "| figure | shows | measured as |", "|---|---|---|"]
    lines += [f"| {f['name']} | {f['shows']} | {f['measured']} |" for f in pub["figures"]]
    lines.append("")
    if missing:
        lines += ["Not measured (run `make run-hdd`):", ""] + [f"- {m}" for m in missing] + [""]
    return "\n".join(lines)


def write_hdd_published(folder: Path | str, frame: pd.DataFrame, algorithm: str = "afc-unknown-plant") -> Path:
    """Write :func:`hdd_comparison` to ``<folder>/published.md`` atomically."""
    path = Path(folder) / "published.md"
    atomic_write_text(path, hdd_comparison(frame, algorithm))
    return path


__all__ += ["hdd_comparison", "write_hdd_published", "HDD_PUBLISHED", "HDD_TARGETS"]

# the README's results section, generated from the published.md files

#: Suites whose ``<results>/<suite>/published.md`` feeds the README block, in this order.
README_SUITES = ("level1", "level2", "level3", "wafer", "hdd")
README_BEGIN = "<!-- results:begin (generated by `python -m benchmark readme-results`; do not edit by hand) -->"
README_END = "<!-- results:end -->"
_VERDICTS = "## Verdicts"


def _demote(text: str, levels: int) -> str:
    """``text`` with every Markdown heading ``levels`` levels deeper (``#`` -> ``###`` for 2)."""
    return re.sub(r"(?m)^(#+) ", lambda mt: "#" * (len(mt.group(1)) + levels) + " ", text)


def readme_results(results: Path | str, suites: tuple[str, ...] = README_SUITES) -> str:
    """The README's results block (markers included) from ``<results>/<suite>/published.md``.

    Per suite with a ``published.md``: its verdict section (``## Verdicts ...``, every
    published number against the reproduction and the project's best entry) when it has
    one (the level suites), else the whole file (the wafer and HDD comparisons), headings
    nested under the README's section. Suites without the file are listed as not run. The
    text depends on the files only (same files, same bytes).

    Parameters
    ----------
    results : path-like
        Results root (the folder holding ``level1/``, ``level2/`` ...).
    suites : tuple of str, optional
        Suites in the order they appear.

    Returns
    -------
    str
        From :data:`README_BEGIN` to :data:`README_END`, ending with a newline.
    """
    root = Path(results)
    parts = [README_BEGIN, ""]
    absent = []
    for suite in suites:
        path = root / suite / "published.md"
        if not path.is_file():
            absent.append(suite)
            continue
        text = path.read_text(encoding="utf-8")
        start = text.find(_VERDICTS)
        if start >= 0:
            body, source = text[start:], f"the verdict section of `results/{suite}/published.md`"
        else:
            body, source = text, f"`results/{suite}/published.md`"
        body = _demote(body.strip("\n"), 2 if start >= 0 else 3)
        parts += [f"### {suite}", "", f"From {source} (the full comparison is in that file).", "", body, ""]
    if absent:
        parts += ["Not run here (no `published.md`): " + ", ".join(absent) + ".", ""]
    parts.append(README_END)
    return "\n".join(parts) + "\n"


def update_readme(readme: Path | str, results: Path | str, *, check: bool = False) -> bool:
    """Replace the block between :data:`README_BEGIN` and :data:`README_END` of ``readme``.

    The new block is :func:`readme_results` of ``results``; the rest of the file is kept
    byte for byte and the file is written atomically. With ``check``, nothing is written.
    Returns whether the block changed (would change, with ``check``).
    """
    path = Path(readme)
    if not path.is_file():
        raise ConfigError(str(path), "README", "an existing file")
    text = path.read_text(encoding="utf-8")
    begin, end = text.find(README_BEGIN), text.find(README_END)
    if begin < 0 or end < begin:
        raise ConfigError(str(path), "results block", f"the markers {README_BEGIN!r} ... {README_END!r}, in order")
    stop = end + len(README_END)
    if text[stop:stop + 1] == "\n":
        stop += 1
    new = text[:begin] + readme_results(results) + text[stop:]
    changed = new != text
    if changed and not check:
        atomic_write_text(path, new)
    return changed
