"""Result files: atomic writes, per-run rows, the summary tables.

Layout of ``<out>/<suite>/``::

    spec.json             frozen specification of the sweep (suite, plant, algorithms, seed)
    runs/<alg>/<test>.json one row per (algorithm, test), written when the run ends
    runs.h5               every run's traces (HDF5, written by :mod:`benchmark.store`)
    summary.csv           every row, one column per metric (units in the names)
    summary.md            the same as Markdown tables per test kind, laid out as
                          the tables of Chen & Tomizuka (2013)

Every file is written to a temporary file in the same folder and renamed, so a crash
never leaves a half-written table and a rerun resumes from the rows present.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["atomic_write_bytes", "atomic_write_text", "write_json", "from_plain",
           "slug", "summary_frame", "write_summary", "markdown_summary", "DESCRIPTIVE_COLUMNS"]

DESCRIPTIVE_COLUMNS = ("suite", "test_id", "test_kind", "tones_hz", "plant", "plant_model",
                       "noise_source", "output_unit", "algorithm", "algorithm_label", "params", "seed")


def _file_mode() -> int:
    """Permissions of a new file under the process umask (``0o666 & ~umask``), as ``open`` gives."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    The file gets the permissions the umask gives (``mkstemp`` alone would leave 0600).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write text (UTF-8) atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _plain(value):
    if isinstance(value, (np.floating, float)):
        v = float(value)
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"   # JSON has no infinity; read back by from_plain
        return None if math.isnan(v) else v
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def from_plain(value):
    """A value of a JSON row as written by :func:`write_json` (null -> NaN, "inf" -> inf)."""
    if value is None:
        return math.nan
    if isinstance(value, str) and value in ("inf", "-inf"):
        return float(value)
    return value


def write_json(path: Path, data) -> None:
    """Write plain data as JSON atomically (NaN written as null)."""
    atomic_write_text(path, json.dumps(_plain(data), indent=2, sort_keys=True, allow_nan=False) + "\n")


SLUG_MAX = 120
"""Longest slug kept whole; a longer one (a label with many ``--param`` settings) is cut and
suffixed with a digest of the whole, so that a file name stays under the file systems' 255 bytes."""


def slug(text: str) -> str:
    """File-name-safe form of an algorithm label or test id (at most :data:`SLUG_MAX` + 13
    characters: a longer one is its first ``SLUG_MAX`` characters, ``-`` and 12 hex digits of the
    SHA-1 of the text, distinct for distinct texts)."""
    out = re.sub(r"[^A-Za-z0-9._=-]+", "_", text).strip("_") or "_"
    if len(out) > SLUG_MAX:
        out = f"{out[:SLUG_MAX]}-{hashlib.sha1(text.encode()).hexdigest()[:12]}"
    return out


_METRIC_ORDER = ("ga_db", "ga_noise_only_db", "da_min_db", "da_", "ma_db", "ma_hz", "t_ratio",
                 "t_score_pct", "e2_transient", "e2_residual", "max_abs_e", "transient_duration_s",
                 "sigma3_ol", "sigma3_cl", "sigma3_reduction_pct", "step", "e2_step", "max_abs_step",
                 "ms_", "max_abs_up", "max_abs_down", "bsi_")


def _metric_rank(column: str) -> tuple:
    for i, prefix in enumerate(_METRIC_ORDER):
        if column == prefix or (prefix.endswith("_") or prefix in ("step", "e2_step", "max_abs_step")) \
                and column.startswith(prefix):
            digits = "".join(ch for ch in column if ch.isdigit())
            return (i, int(digits) if digits else 0, column)
    return (len(_METRIC_ORDER), 0, column)


def _column_order(columns: Iterable[str]) -> list[str]:
    """Descriptive columns, metrics in a fixed order, then timing and ``error``."""
    cols = list(dict.fromkeys(columns))
    head = [c for c in DESCRIPTIVE_COLUMNS if c in cols]
    tail = [c for c in ("health", "saturated_pct", "wall_s", "us_per_sample", "computed_at", "error")
            if c in cols]
    middle = sorted((c for c in cols if c not in head and c not in tail), key=_metric_rank)
    return head + middle + tail


def summary_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows as a DataFrame with descriptive columns first and ``error`` last."""
    frame = pd.DataFrame(rows)
    if "error" not in frame:
        frame["error"] = ""
    frame["error"] = frame["error"].fillna("")
    return frame[_column_order(frame.columns)]


def _fmt(value, scale: float = 1.0, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, str):
        return value
    return f"{value * scale:.{digits}f}"


def _sci(value) -> str:
    """Three significant digits (amplitudes whose scale depends on the plant's unit)."""
    if value is None or (isinstance(value, float) and math.isnan(value)) or isinstance(value, str):
        return "-" if not isinstance(value, str) else value
    return f"{value:.3g}"


def _table(header: list[str], lines: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(line) + " |" for line in lines]
    return "\n".join(out)


def markdown_summary(frame: pd.DataFrame, title: str) -> str:
    """Markdown tables per test kind, columns as in Tables I-VII of the 2013 seed."""
    parts = [f"# {title}", ""]
    meta = frame.iloc[0] if len(frame) else None
    if meta is not None:
        unit = meta.get("output_unit", "V") if hasattr(meta, "get") else "V"
        unit = unit if isinstance(unit, str) and unit else "V"
        parts += [f"Plant `{meta['plant']}` (model: {meta['plant_model']}; noise: {meta['noise_source']}), "
                  f"seed {meta['seed']}. Energies ‖e‖² in 1e-3 {unit}², amplitudes in 1e-3 {unit}, "
                  f"E(e²) in 1e-6 {unit}²; (1) first 3 s after the disturbance starts, (2) last 3 s before it stops.",
                  ""]
    ok = frame[frame["error"] == ""]
    steps = ok[ok["test_kind"] == "simple_step"]
    if len(steps):
        n_da = max((int(c.split("_")[1]) for c in steps.columns if re.fullmatch(r"da_\d+_db", c)), default=0)
        header = ["algorithm", "freq. (Hz)", "GA (dB)", "GA noise-only (dB)"]
        header += [f"DA{i} (dB)" for i in range(1, n_da + 1)] if n_da > 1 else ["DA (dB)"]
        header += ["max. amp. (dB)", "@ (Hz)", "‖e‖² (1)", "‖e‖² (2)", "max e", "T ratio",
                   "BSI (%)", "us/sample"]
        lines = []
        for _, r in steps.iterrows():
            line = [r["algorithm_label"], r["tones_hz"].replace(";", ","), _fmt(r["ga_db"]),
                    _fmt(r["ga_noise_only_db"])]
            line += [_fmt(r.get(f"da_{i}_db")) for i in range(1, max(n_da, 1) + 1)]
            line += [_fmt(r["ma_db"]), _fmt(r["ma_hz"]), _fmt(r["e2_transient"], 1e3),
                     _fmt(r["e2_residual"], 1e3), _fmt(r["max_abs_e"], 1e3), _fmt(r["t_ratio"], digits=4),
                     _fmt(r.get("bsi_pct"), digits=1), _fmt(r.get("us_per_sample"), digits=3)]
            lines.append(line)
        parts += ["## Simple step tests (as Tables II, IV, VI)", "", _table(header, lines), ""]
    changes = ok[ok["test_kind"] == "step_change"]
    if len(changes):
        lines = []
        for _, r in changes.iterrows():
            j = 1
            while f"step{j}_hz" in r and isinstance(r[f"step{j}_hz"], str):
                lines.append([r["algorithm_label"], r["test_id"], r[f"step{j}_hz"].replace("->", " -> "),
                              _fmt(r[f"e2_step{j}"], 1e3), _fmt(r[f"max_abs_step{j}"], 1e3)])
                j += 1
        parts += ["## Step frequency changes (as Tables I, V, VII)", "",
                  _table(["algorithm", "test", "freq. (Hz)", "‖e‖² (1) (3 s)", "max e (1 s)"], lines), ""]
    chirps = ok[ok["test_kind"] == "chirp"]
    if len(chirps):
        lines = [[r["algorithm_label"], r["tones_hz"].replace(";", ", "), _fmt(r.get("max_abs_up"), 1e3),
                  _fmt(r.get("max_abs_down"), 1e3), _fmt(r.get("ms_up"), 1e6), _fmt(r.get("ms_down"), 1e6),
                  _fmt(r["ga_db"])] for _, r in chirps.iterrows()]
        parts += ["## Chirp tests (as Table III)", "",
                  _table(["algorithm", "bands (Hz)", "max e up", "max e down", "E(e²) up", "E(e²) down",
                          "GA final hold (dB)"], lines), ""]
    others = ok[~ok["test_kind"].isin(["simple_step", "step_change", "chirp"])]
    if len(others):
        harmonic = "harm_att_min_db" in others.columns and others["harm_att_min_db"].notna().any()
        unit = others.iloc[0].get("output_unit", "") if hasattr(others.iloc[0], "get") else ""
        plants = others["plant"].nunique() > 1 if "plant" in others else False
        header = ["algorithm", "test"] + (["plant"] if plants else []) + [
                  "kind", "GA (dB)", "DA min (dB)", "max. amp. (dB)", "@ (Hz)",
                  f"3σ open ({unit})", f"3σ closed ({unit})", "3σ reduction (%)"]
        if harmonic:
            header += ["harm. att. min (dB)", "harm. att. mean (dB)", f"RRO 3σ closed ({unit})",
                       f"NRRO 3σ closed ({unit})"]
        lines = []
        for _, r in others.iterrows():
            line = [r["algorithm_label"], r["test_id"]] + ([r["plant"]] if plants else []) + [
                    r["test_kind"], _fmt(r.get("ga_db")), _fmt(r.get("da_min_db")),
                    _fmt(r.get("ma_db")), _fmt(r.get("ma_hz")), _sci(r.get("sigma3_ol")), _sci(r.get("sigma3_cl")),
                    _fmt(r.get("sigma3_reduction_pct"), digits=1)]
            if harmonic:
                line += [_fmt(r.get("harm_att_min_db")), _fmt(r.get("harm_att_mean_db")), _sci(r.get("rro3s_cl")),
                         _sci(r.get("nrro3s_cl"))]
            lines.append(line)
        parts += ["## Other tests (tones, harmonic sets, broadband components)", "", _table(header, lines), ""]
    if "health" in frame:
        unhealthy = ok[ok["health"].fillna("ok") != "ok"]
        if len(unhealthy):
            parts += ["## Runs not healthy (their numbers describe a loop in saturation, not the algorithm)", "",
                      _table(["algorithm", "test", "health", "saturated samples (%)"],
                             [[r["algorithm_label"], r["test_id"], r["health"], _fmt(r.get("saturated_pct"))]
                              for _, r in unhealthy.iterrows()]), ""]
    failed = frame[frame["error"] != ""]
    if len(failed):
        parts += ["## Failed or not applicable runs", "",
                  _table(["algorithm", "test", "error"],
                         [[r["algorithm_label"], r["test_id"], r["error"]] for _, r in failed.iterrows()]), ""]
    return "\n".join(parts)


def write_summary(folder: Path, rows: list[dict], title: str) -> pd.DataFrame:
    """Write ``summary.csv`` and ``summary.md`` in ``folder``; return the frame."""
    frame = summary_frame(rows)
    atomic_write_text(Path(folder) / "summary.csv", frame.to_csv(index=False))
    atomic_write_text(Path(folder) / "summary.md", markdown_summary(frame, title))
    return frame
