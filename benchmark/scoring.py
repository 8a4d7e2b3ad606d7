"""Score one test: the benchmark metrics of a closed-loop record against its open loop.

Pure functions over arrays; every value is a named, unit-suffixed column of the
summary table (``_db`` dB, ``_hz`` Hz, ``_s`` s, ``_pct`` %, energies ``e2_*`` in
output-unit^2 (V^2 on the active suspension), amplitudes ``max_abs_*``, ``sigma3_*``
and ``*3s_*`` in output units). Every window, band and spectral setting comes from the
suite's :class:`~benchmark.scenarios.MetricSettings`; nothing here knows a plant.

Columns by test form:

* every test: ``ga_db``, ``ga_noise_only_db``, ``da_<i>_db`` and ``da_min_db`` (at
  ``test.da_tones_hz``), ``ma_db``, ``ma_hz``, ``e2_residual``, ``e2_transient``,
  the published forms ``da_<i>_exact_db``, ``da_min_exact_db``, ``ma_exact_db``,
  ``ma_exact_hz``, ``max_abs_e_exact``, ``e2_transient_exact`` (Chen's windows exactly,
  :func:`_exact_attenuation`; ``t_ratio_exact`` for simple steps),
  ``max_abs_e``, ``sigma3_ol``, ``sigma3_cl``, ``sigma3_reduction_pct`` and, with a
  specification, ``bsi_ga_pct``, ``bsi_da_pct``, ``bsi_ma_pct``;
* ``simple_step``: ``t_ratio``, ``t_score_pct``, ``transient_duration_s``, ``bsi_t_pct``, ``bsi_pct``;
* with a specification, ``bsi_zero_reason``: a test whose GA is negative scores 0 on every
  ``bsi_*`` criterion and says why here (the cannot-score rule of
  :mod:`benchmark.satisfaction`, which also zeroes saturated / diverged runs in the tables);
* ``step_change``: ``step<j>_hz``, ``e2_step<j>``, ``max_abs_step<j>`` and Chen's forms
  ``e2_step<j>_exact`` (no mean removed), ``max_abs_step<j>_exact`` (over the 3 s after the
  step, about their mean);
* ``chirp``: ``ms_up``, ``ms_down``, ``max_abs_up``, ``max_abs_down`` (over each sweep) and
  Chen's forms ``max_e_up_exact``, ``max_e_down_exact``, ``ms_up_exact``, ``ms_down_exact``
  (:func:`_exact_chirp`);
* a general test with harmonic sets on at ``t_off`` (one fundamental ``f0``), over the
  whole periods of the harmonic window ``[t_off - harmonic_window_s, t_off)``:
  ``harm_att_min_db``, ``harm_att_mean_db`` (mean of the per-harmonic dB values),
  ``harm_att_min_h`` (the harmonic of the minimum), ``runout3s_ol``, ``runout3s_cl``
  (3 sigma of the whole signal), ``rro3s_ol``, ``rro3s_cl`` (repeatable part),
  ``nrro3s_ol``, ``nrro3s_cl`` (non-repeatable part), ``rro3s_reduction_pct``,
  ``nrro3s_reduction_pct``, ``runout3s_reduction_pct`` (``100 (1 - cl/ol)``).
  The ``harm_att_*`` values are over the compensated harmonics (the first
  ``compensated_harmonics`` of the test's set; all when the test does not say), counted in
  ``harm_n_compensated``; per compensated harmonic ``h``: ``harm_att_<h>_db`` and
  ``harm_floor_<h>_db``, the attenuation the non-repeatable part allows in that harmonic's bin,
  ``20 log10(amp_ol / floor)``: with ``y_nrro`` (the runner gives it: the baseline loop's response
  to the test's broadband components and noise alone, the same realisation) ``floor`` is that
  record's amplitude in the bin, computed exactly over the same window (what the non-repeatable
  part leaves there under any pure feedforward, e.g. the frozen replay; an adaptive run's own
  reaction to it within the bin is not included: that is ``harm_floor_alg_<h>_db``, the floor
  under the algorithm, from its response to the non-repeatable part alone, given by the runner
  with ``harm_rro_att_<h>_db``, the attenuation of the repeatable part: the two runs' difference
  against ``y_ol - y_nrro``; with the suite's ``harmonic_floor_count_db = [a, b]``,
  ``harm_n_at_floor`` and ``harm_n_at_floor_baseline``: the harmonics attenuated by ``a`` dB or
  to within ``b`` dB of either floor); ``harm_floor_est_<h>_db`` the estimate from the
  closed loop's neighbouring DFT bins (:func:`benchmark.metrics.harmonic_bin_floor`: its RMS
  expectation, which one noise-dominated bin exceeds by 3 dB with probability ``e^-2``);
  over the uncompensated harmonics (when the test has some): ``harm_amp_max_db`` (the largest
  amplification, ``-min att``; negative when every one is attenuated) at ``harm_amp_max_h``;
  ``harm_conv_s``, the time the mean compensated attenuation settles within 3 dB of its final
  value over windows of 1/8 of the harmonic window (:func:`benchmark.metrics.harmonic_convergence_time`);
  with an even number of periods in the window, ``halfharm_rms_ol`` and ``halfharm_rms_cl``: the
  RMS of the lines midway below and between the harmonics (``(h - 1/2) f0``), where a
  half-harmonic multisine excitation (``afc-unknown-plant``) lies: the excitation's own
  contribution to the PES, reported apart from the harmonics; on a test with broadband components,
  ``interline_amp_max_db`` at ``interline_amp_max_hz``: the largest amplification of the broadband
  part over the ``f0 / 2`` bands between those lines and the harmonics
  (:func:`benchmark.metrics.interline_amplification_db`), the excitation left out.
"""
from __future__ import annotations

import math

import numpy as np

from . import metrics as m
from .satisfaction import ga_zero_reason
from .scenarios import MetricSettings, TestSpec

__all__ = ["score_test", "BASE_COLUMNS", "HARMONIC_COLUMNS"]

BASE_COLUMNS = ("ga_db", "ga_noise_only_db", "da_min_db", "ma_db", "ma_hz", "e2_residual",
                "max_abs_e", "sigma3_ol", "sigma3_cl", "sigma3_reduction_pct")
HARMONIC_COLUMNS = ("harm_att_min_db", "harm_att_mean_db", "harm_att_min_h", "runout3s_ol", "runout3s_cl",
                    "rro3s_ol", "rro3s_cl", "nrro3s_ol", "nrro3s_cl", "runout3s_reduction_pct",
                    "rro3s_reduction_pct", "nrro3s_reduction_pct", "harm_n_compensated", "harm_conv_s")


def _reduction_pct(ol: float, cl: float) -> float:
    return 100.0 * (1.0 - cl / ol) if ol > 0.0 else math.nan


def _attenuation(test: TestSpec, fs: float, y_ol, y_cl, y_noise, spec: dict, ms: MetricSettings) -> dict:
    t_on, t_off = test.t_on, test.t_off
    psd_window = ms.psd_window(t_off)   # 16-19 s for the GIPSA simple step test
    tones = test.da_tones_hz
    nfft, half_band = ms.spectral(fs, tones)
    row = {
        "ga_db": m.global_attenuation(y_ol, y_cl, fs, t_off=t_off, window_s=ms.ga_window_s),
        "ga_noise_only_db": m.global_attenuation(y_ol, y_noise, fs, t_off=t_off, window_s=ms.ga_window_s),
    }
    if tones:
        da = m.disturbance_attenuation(y_ol, y_cl, fs, tones, window=psd_window, nfft=nfft,
                                       half_band_hz=half_band)
        for i, value in enumerate(da, start=1):
            row[f"da_{i}_db"] = float(value)
        row["da_min_db"] = float(np.min(da))
    else:   # broadband only: no tone to measure DA at
        row["da_min_db"] = math.nan
    row["ma_db"], row["ma_hz"] = m.max_amplification(y_ol, y_cl, fs, window=psd_window, nfft=nfft,
                                                     f_min=ms.ma_f_min_hz)
    row.update(_exact_attenuation(test, fs, y_ol, y_cl, ms, psd_window, nfft, half_band))
    row["e2_residual"] = m.energy(y_cl, fs, t_off - ms.residual_window_s, t_off, remove_mean_until=t_off)
    row["max_abs_e"] = m.max_abs(y_cl, fs, t_on, t_off)
    on = m.window_slice(fs, t_on, t_off)
    row["sigma3_ol"] = m.three_sigma(y_ol[on])
    row["sigma3_cl"] = m.three_sigma(y_cl[on])
    row["sigma3_reduction_pct"] = m.three_sigma_reduction_pct(y_ol[on], y_cl[on])
    if ms.steady_state_after_on_s is not None:
        ss = (t_on + ms.steady_state_after_on_s, t_off)
        row["sigma3_ss_ol"] = m.window_three_sigma(y_ol, fs, *ss)
        row["sigma3_ss_cl"] = m.window_three_sigma(y_cl, fs, *ss)
        row["sigma3_ss_reduction_pct"] = m.window_three_sigma_reduction_pct(y_ol, y_cl, fs, *ss)
    if spec:
        row["bsi_ga_pct"] = m.ga_satisfaction_pct(row["ga_db"], spec["ga_db"])
        if tones:
            row["bsi_da_pct"] = m.da_satisfaction_pct(row["da_min_db"], spec["da_db"])
        row["bsi_ma_pct"] = m.ma_satisfaction_pct(row["ma_db"], spec["ma_db"])
    return row


def _exact_attenuation(test: TestSpec, fs: float, y_ol, y_cl, ms: MetricSettings, psd_window, nfft: int,
                       half_band: float) -> dict:
    """The ``*_exact`` columns: DA, MA and max |e| exactly as Chen's analysis scripts compute them.

    The PSD window is MATLAB's ``16/Ts:19/Ts`` (one sample longer and one earlier than the
    module convention, ``chen_indexing``); max |e| is over ``[0, t_off)`` after removing the
    mean of that record. These are the columns compared with the published tables
    (:mod:`benchmark.published`); the default columns keep the module convention.
    """
    row: dict = {}
    tones = test.da_tones_hz
    if psd_window[0] * fs < 1.0:   # no sample before the window: no exact form
        return row
    if tones:
        da = m.disturbance_attenuation(y_ol, y_cl, fs, tones, window=psd_window, nfft=nfft,
                                       half_band_hz=half_band, chen_indexing=True)
        for i, value in enumerate(da, start=1):
            row[f"da_{i}_exact_db"] = float(value)
        row["da_min_exact_db"] = float(np.min(da))
    row["ma_exact_db"], row["ma_exact_hz"] = m.max_amplification(
        y_ol, y_cl, fs, window=psd_window, nfft=nfft, f_min=ms.ma_f_min_hz, chen_indexing=True)
    row["max_abs_e_exact"] = m.max_abs(y_cl, fs, 0.0, test.t_off, remove_mean_until=test.t_off)
    return row


def _harmonic(test: TestSpec, fs: float, y_ol, y_cl, ms: MetricSettings, y_nrro=None, y_nrro_cl=None) -> dict:
    f0, hs, unc = test.fundamental_hz, test.compensated_numbers, test.uncompensated_numbers
    window = ms.harmonic_window(test.t_off)
    att = m.harmonic_attenuation_db(y_ol, y_cl, fs, f0, hs, window)
    j = int(np.argmin(att))
    ol = m.runout_three_sigma(y_ol, fs, f0, window)
    cl = m.runout_three_sigma(y_cl, fs, f0, window)
    estimate = m.harmonic_bin_floor(y_cl, fs, f0, hs, window)
    floor = estimate if y_nrro is None else m.harmonic_amplitudes(y_nrro, fs, f0, hs, window)
    amp_ol = m.harmonic_amplitudes(y_ol, fs, f0, hs, window)
    extra: dict = {"harm_n_compensated": len(hs)}

    def over(ao, fl):
        return float(20.0 * np.log10(ao / fl)) if fl > 0 else math.inf

    for h, a, fl, fe, ao in zip(hs, att, floor, estimate, amp_ol):
        extra[f"harm_att_{h}_db"] = float(a)
        extra[f"harm_floor_{h}_db"] = over(ao, fl)
        extra[f"harm_floor_est_{h}_db"] = over(ao, fe)
    if y_nrro is not None and y_nrro_cl is not None:
        floor_cl = m.harmonic_amplitudes(y_nrro_cl, fs, f0, hs, window)
        rro_ol = m.harmonic_amplitudes(np.asarray(y_ol) - y_nrro, fs, f0, hs, window)
        rro_cl = m.harmonic_amplitudes(np.asarray(y_cl) - y_nrro_cl, fs, f0, hs, window)
        rro_att = [over(ro, rc) for ro, rc in zip(rro_ol, rro_cl)]
        for h, fl, ra, ao in zip(hs, floor_cl, rro_att, amp_ol):
            extra[f"harm_floor_alg_{h}_db"] = over(ao, fl)
            extra[f"harm_rro_att_{h}_db"] = ra
        k = int(np.argmin(rro_att))
        extra.update(harm_rro_att_min_db=float(rro_att[k]), harm_rro_att_min_h=int(hs[k]),
                     harm_rro_att_mean_db=float(np.mean(rro_att)))
        if ms.harmonic_floor_count_db is not None:
            a, b = ms.harmonic_floor_count_db
            extra["harm_n_at_floor"] = m.count_at_floor(att, [extra[f"harm_floor_alg_{h}_db"] for h in hs], a, b)
            extra["harm_n_at_floor_baseline"] = m.count_at_floor(att, [extra[f"harm_floor_{h}_db"] for h in hs], a, b)
    if unc:
        att_u = m.harmonic_attenuation_db(y_ol, y_cl, fs, f0, unc, window)
        k = int(np.argmin(att_u))
        extra["harm_amp_max_db"], extra["harm_amp_max_h"] = float(-att_u[k]), int(unc[k])
    length = window[1] - window[0]
    extra["harm_conv_s"] = m.harmonic_convergence_time(y_ol, y_cl, fs, f0, hs, test.t_on, test.t_off, length / 8)
    n_periods = int(round(length * f0))
    if n_periods % 2 == 0:
        p = m.samples_per_period(fs, f0)
        lines = [h - 0.5 for h in range(1, max(test.harmonic_numbers) + 1) if (h - 0.5) < p / 2]
        extra["halfharm_rms_ol"] = m.line_rms(y_ol, fs, f0, lines, window)
        extra["halfharm_rms_cl"] = m.line_rms(y_cl, fs, f0, lines, window)
        if any(c.type == "broadband" for c in test.components):
            extra["interline_amp_max_db"], extra["interline_amp_max_hz"] = \
                m.interline_amplification_db(y_ol, y_cl, fs, f0, window)
    return {
        **extra,
        "harm_att_min_db": float(att[j]), "harm_att_mean_db": float(np.mean(att)), "harm_att_min_h": int(hs[j]),
        "runout3s_ol": ol.total, "runout3s_cl": cl.total, "rro3s_ol": ol.rro, "rro3s_cl": cl.rro,
        "nrro3s_ol": ol.nrro, "nrro3s_cl": cl.nrro,
        "runout3s_reduction_pct": _reduction_pct(ol.total, cl.total),
        "rro3s_reduction_pct": _reduction_pct(ol.rro, cl.rro),
        "nrro3s_reduction_pct": _reduction_pct(ol.nrro, cl.nrro),
    }


def score_test(test: TestSpec, fs: float, y_ol: np.ndarray, y_cl: np.ndarray,
               y_noise: np.ndarray, specification: dict | None = None,
               metrics: MetricSettings | None = None, estimates_hz: np.ndarray | None = None,
               log_interval: int = 1, y_nrro: np.ndarray | None = None,
               y_nrro_cl: np.ndarray | None = None) -> dict:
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
    metrics : MetricSettings, optional
        The suite's metric settings (``Suite.metrics``); default the settings the test
        was parsed with (``test.metrics``, the same object for a parsed suite).
    y_nrro : numpy.ndarray, optional
        On a harmonic test: the open loop's response to the non-repeatable part alone (the
        test's broadband components and noise, same realisation as in ``y_ol``); the
        ``harm_floor_<h>_db`` columns are then its amplitude in each harmonic's bin, otherwise
        the neighbouring-bin estimate (``harm_floor_est_<h>_db``, always given).
    y_nrro_cl : numpy.ndarray, optional
        With ``y_nrro``: the closed loop's response with the algorithm to that non-repeatable part
        alone (the runner: new instances, same parameters and seed, run on that part and on no
        disturbance, the difference of the two). Adds ``harm_floor_alg_<h>_db`` (what
        the NRRO leaves in each bin under the algorithm itself) and ``harm_rro_att_<h>_db``, the
        attenuation of the repeatable part, ``(y_ol - y_nrro)`` against ``(y_cl - y_nrro_cl)``,
        with its minimum (``harm_rro_att_min_db`` at ``harm_rro_att_min_h``) and mean.

    Returns
    -------
    dict
    """
    spec = specification or {}
    ms = metrics if metrics is not None else test.metrics
    row = _attenuation(test, fs, y_ol, y_cl, y_noise, spec, ms)
    t_on, t_off = test.t_on, test.t_off
    row["e2_transient"] = m.energy(y_cl, fs, t_on, t_on + ms.transient_energy_window_s, remove_mean_until=t_off)
    # Chen's 3-s transient ||e||^2 (1): sum(y(t_on/Ts+1 : (t_on+3)/Ts).^2), no mean removed
    row["e2_transient_exact"] = m.energy(y_cl, fs, t_on, t_on + ms.transient_energy_window_s)
    if test.kind == "simple_step" and not test.is_general:
        row["t_ratio"] = m.transient_ratio(y_cl, fs, t_on=t_on, t_off=t_off,
                                           transient_window=ms.transient_window_after_on_s,
                                           residual_window_s=ms.residual_window_s)
        row["t_ratio_exact"] = m.transient_ratio(y_cl, fs, t_on=t_on, t_off=t_off, gipsa_indexing=True,
                                                 transient_window=ms.transient_window_after_on_s,
                                                 residual_window_s=ms.residual_window_s)
        row["t_score_pct"] = m.transient_score_pct(row["t_ratio"])
        row["transient_duration_s"] = m.transient_duration(y_cl, fs, t_on=t_on, t_end=t_off,
                                                           sigma_window_s=ms.residual_window_s)
        if spec:
            row["bsi_t_pct"] = row["t_score_pct"]
            row["bsi_pct"] = m.benchmark_satisfaction_pct(
                [row["bsi_t_pct"], row["bsi_ga_pct"], row["bsi_da_pct"], row["bsi_ma_pct"]])
    elif test.kind == "step_change" and not test.is_general:
        for j, (t_step, label) in enumerate(test.transitions(), start=1):
            seg_end = min(t_step + ms.step_energy_window_s, t_off)
            row[f"step{j}_hz"] = label
            row[f"e2_step{j}"] = m.energy(y_cl, fs, t_step, seg_end, remove_mean_until=t_off)
            row[f"max_abs_step{j}"] = m.max_abs(y_cl, fs, t_step, min(t_step + ms.step_max_window_s, t_off))
            # Chen's forms (Table I): the raw 3-s energy, and max |e| over the same 3 s about their
            # own mean (transient_duration_step_changes_additional_output.m)
            row[f"e2_step{j}_exact"] = m.energy(y_cl, fs, t_step, seg_end)
            seg = y_cl[m.window_slice(fs, t_step, seg_end)]
            row[f"max_abs_step{j}_exact"] = float(np.max(np.abs(seg - seg.mean())))
    elif test.kind == "chirp" and not test.is_general:
        for start, end, direction in test.sweeps():
            row[f"ms_{direction}"] = m.mean_square(y_cl, fs, start, end)
            row[f"max_abs_{direction}"] = m.max_abs(y_cl, fs, start, end)
        row.update(_exact_chirp(test, fs, y_cl))
    if test.harmonic_components:
        row.update(_harmonic(test, fs, y_ol, y_cl, ms, y_nrro, y_nrro_cl))
    if ms.convergence_tol_hz is not None and estimates_hz is not None and np.size(estimates_hz) \
            and test.da_tones_hz:
        row["conv_samples"] = m.convergence_time_samples(
            estimates_hz, test.da_tones_hz, ms.convergence_tol_hz, start=int(round(t_on * fs)),
            end=int(round(t_off * fs)), interval=int(log_interval), require="estimates")
    if spec:
        _cannot_score(row)
    return row


def _exact_chirp(test: TestSpec, fs: float, y_cl: np.ndarray) -> dict:
    """Chen's chirp columns (seed Table III, computed as the authors' level-1 driver does).

    Windows: the up sweep ``[T1, T1 + Tb]`` and ``[T1 + Tb + T2, T1 + Tb + 2 T2]`` (the down
    sweep and the start of the last hold; ``T2`` the hold between the sweeps).
    ``max_e_<up|down>_exact``: the largest ``e``, signed (their ``max(y)``), over MATLAB's
    ``a/Ts : b/Ts`` (1-based: from one sample before ``a``); ``ms_<up|down>_exact``: the sum
    of ``e^2`` over ``a/Ts + 1 : b/Ts`` divided by ``Tb fs``, both windows by the up sweep's
    length (what reproduces the printed E(e^2)). Empty for a chirp of another shape than
    hold, sweep up, hold, sweep down.
    """
    segs = list(test.segments)
    ups = [i for i, g in enumerate(segs) if g.f_end != g.f_start and g.f_end[0] > g.f_start[0]]
    if not ups or ups[0] + 2 >= len(segs) or segs[ups[0] + 2].f_end[0] >= segs[ups[0] + 2].f_start[0]:
        return {}
    up, hold = segs[ups[0]], segs[ups[0] + 1]
    sweep_s, hold_s = up.t_end - up.t_start, hold.t_end - hold.t_start
    row = {}
    for direction, a in (("up", up.t_start), ("down", up.t_end + hold_s)):
        b = a + (sweep_s if direction == "up" else hold_s)
        i, j = int(round(a * fs)), int(round(b * fs))
        if j > y_cl.size or i < 1:
            continue
        row[f"max_e_{direction}_exact"] = float(np.max(y_cl[i - 1:j]))
        row[f"ms_{direction}_exact"] = float(np.sum(y_cl[i:j] ** 2) / (sweep_s * fs))
    return row


def _cannot_score(row: dict) -> None:
    """A run that made things worse or did nothing (GA below
    :data:`benchmark.satisfaction.NO_ATTENUATION_DB`) scores 0 on every criterion (``bsi_zero_reason``).

    The transient score ``t_score_pct`` stays the raw ``transient_evaluation.m`` percentage;
    ``bsi_t_pct`` is the criterion as scored. The saturated / diverged health of a run is
    known after scoring; :mod:`benchmark.satisfaction` applies it to the tables.
    """
    row["bsi_zero_reason"] = ga_zero_reason(float(row.get("ga_db", math.nan)))
    if row["bsi_zero_reason"]:
        for key in ("bsi_t_pct", "bsi_ga_pct", "bsi_da_pct", "bsi_ma_pct", "bsi_pct"):
            if key in row:
                row[key] = 0.0
