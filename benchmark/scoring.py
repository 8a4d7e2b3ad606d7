"""Score one test: the benchmark metrics of a closed-loop record against its open loop.

Pure functions over arrays; every value is a named, unit-suffixed column of the
summary table (``_db`` dB, ``_hz`` Hz, ``_s`` s, ``_pct`` %, energies ``e2_*`` in
output-unit^2 (V^2 on the active suspension), amplitudes ``max_abs_*`` in output units).
"""
from __future__ import annotations

import numpy as np

from . import metrics as m
from .scenarios import TestSpec

__all__ = ["score_test", "BASE_COLUMNS"]

BASE_COLUMNS = ("ga_db", "ga_noise_only_db", "da_min_db", "ma_db", "ma_hz", "e2_residual",
                "max_abs_e", "sigma3_ol", "sigma3_cl", "sigma3_reduction_pct")


def _attenuation(test: TestSpec, fs: float, y_ol, y_cl, y_noise, spec: dict) -> dict:
    t_on, t_off = test.t_on, test.t_off
    psd_window = (t_off - 4.0, t_off - 1.0)   # 16-19 s for the simple step test
    row = {
        "ga_db": m.global_attenuation(y_ol, y_cl, fs, t_off=t_off),
        "ga_noise_only_db": m.global_attenuation(y_ol, y_noise, fs, t_off=t_off),
    }
    da = m.disturbance_attenuation(y_ol, y_cl, fs, test.final_tones_hz, window=psd_window)
    for i, value in enumerate(da, start=1):
        row[f"da_{i}_db"] = float(value)
    row["da_min_db"] = float(np.min(da))
    row["ma_db"], row["ma_hz"] = m.max_amplification(y_ol, y_cl, fs, window=psd_window)
    row["e2_residual"] = m.energy(y_cl, fs, t_off - 3.0, t_off, remove_mean_until=t_off)
    row["max_abs_e"] = m.max_abs(y_cl, fs, t_on, t_off)
    on = m.window_slice(fs, t_on, t_off)
    row["sigma3_ol"] = m.three_sigma(y_ol[on])
    row["sigma3_cl"] = m.three_sigma(y_cl[on])
    row["sigma3_reduction_pct"] = m.three_sigma_reduction_pct(y_ol[on], y_cl[on])
    if spec:
        row["bsi_ga_pct"] = m.ga_satisfaction_pct(row["ga_db"], spec["ga_db"])
        row["bsi_da_pct"] = m.da_satisfaction_pct(row["da_min_db"], spec["da_db"])
        row["bsi_ma_pct"] = m.ma_satisfaction_pct(row["ma_db"], spec["ma_db"])
    return row


def score_test(test: TestSpec, fs: float, y_ol: np.ndarray, y_cl: np.ndarray,
               y_noise: np.ndarray, specification: dict | None = None) -> dict:
    """All metrics of one test as a flat dict of named columns.

    Parameters
    ----------
    test : TestSpec
    fs : float
        Sampling rate in Hz.
    y_ol, y_cl : numpy.ndarray
        Residual of the open loop (baseline controller) and of the closed loop, same
        disturbance and noise.
    y_noise : numpy.ndarray
        Open loop with the same noise and no disturbance (for ``ga_noise_only_db``).
    specification : dict, optional
        Benchmark limits (``ga_db``, ``da_db``, ``ma_db``) for the satisfaction columns.

    Returns
    -------
    dict
    """
    spec = specification or {}
    row = _attenuation(test, fs, y_ol, y_cl, y_noise, spec)
    t_on, t_off = test.t_on, test.t_off
    row["e2_transient"] = m.energy(y_cl, fs, t_on, t_on + 3.0, remove_mean_until=t_off)
    if test.kind == "simple_step":
        row["t_ratio"] = m.transient_ratio(y_cl, fs, t_on=t_on, t_off=t_off)
        row["t_score_pct"] = m.transient_score_pct(row["t_ratio"])
        row["transient_duration_s"] = m.transient_duration(y_cl, fs, t_on=t_on, t_end=t_off)
        if spec:
            row["bsi_pct"] = m.benchmark_satisfaction_pct(
                [row["t_score_pct"], row["bsi_ga_pct"], row["bsi_da_pct"], row["bsi_ma_pct"]])
    elif test.kind == "step_change":
        for j, (t_step, label) in enumerate(test.transitions(), start=1):
            seg_end = min(t_step + 3.0, t_off)
            row[f"step{j}_hz"] = label
            row[f"e2_step{j}"] = m.energy(y_cl, fs, t_step, seg_end, remove_mean_until=t_off)
            row[f"max_abs_step{j}"] = m.max_abs(y_cl, fs, t_step, min(t_step + 1.0, t_off))
    elif test.kind == "chirp":
        for start, end, direction in test.sweeps():
            row[f"ms_{direction}"] = m.mean_square(y_cl, fs, start, end)
            row[f"max_abs_{direction}"] = m.max_abs(y_cl, fs, start, end)
    return row
