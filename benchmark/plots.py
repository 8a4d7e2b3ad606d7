"""Figures drawn from stored runs only (``runs.h5``, :mod:`benchmark.store`): nothing is simulated.

Each ``fig_*`` function takes one or more :class:`~benchmark.store.RunRecord` and returns a
matplotlib ``Figure``, or raises :class:`PlotUnavailable` with the reason when the run does
not hold what the figure needs (a baseline run has no Q filter, a test without a harmonic
set has no harmonic spectrum). The figures follow the seeds:

=====================  ====================================================================
``residual``           residual open vs closed loop (Chen & Tomizuka 2013, Figs. 5, 8, 10, 12)
``spectrum``           PSD open vs closed over the DA/MA window, DA and MA marked (Figs. 6, 9, 11)
``sensitivity``        sensitivity with and without the adapted compensator (Fig. 7)
``frequencies``        estimated frequencies over time against the true ones (Fig. 13)
``qfilter``            Q-filter magnitude/phase and ``|1 - z^-m Q|`` (Chen & Tomizuka 2015, Figs. 2-6)
``harmonics``          harmonic spectrum before/after (Shahsavari et al., Fig. 5)
``feedforward``        one period of the learned feedforward ``a`` (Shahsavari et al., Fig. 6)
``sigma3``             3-sigma of the residual before/after, with the residual histograms
=====================  ====================================================================

The Q filter and the sensitivity are rebuilt from the parameters adapted at the end of the
DA window (``info/theta`` and ``info/alpha_q`` at ``t_off - 1`` s on GIPSA; ``final_theta``
when no log is kept; ``m`` and ``q0_blocks`` from the spec's ``params``) with
:mod:`benchmark.qfilter`, the stored nominal inverse (``design/m_sos``) and the plant's
stored frequency responses.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import metrics  # noqa: E402
from .errors import BenchmarkError  # noqa: E402
from .store import RunRecord  # noqa: E402

__all__ = ["PlotUnavailable", "FIGURES", "fig_residual", "fig_residual_summary", "fig_spectrum",
           "fig_sensitivity", "fig_frequencies", "fig_qfilter", "fig_harmonics", "fig_feedforward",
           "fig_sigma3", "q_responses", "sensitivity_responses", "save_figure", "run_figures"]

_OL = dict(color="0.55", lw=0.8, label="open loop")
_CL = dict(color="C0", lw=0.8, label="closed loop")


class PlotUnavailable(BenchmarkError):
    """The stored run does not hold what a figure needs (the message says what)."""


def _window(rec: RunRecord) -> tuple[float, float]:
    spec = rec.spec
    return float(spec.get("t_on") or 0.0), float(spec.get("t_off") or rec.arrays["t"][-1])


def _unit(rec: RunRecord) -> str:
    return str(rec.attrs.get("output_unit") or "V")


def _title(rec: RunRecord) -> str:
    return f"{rec.attrs.get('algorithm_label', '?')} - {rec.attrs.get('suite', '')}/{rec.attrs.get('test_id', '')}"


def _need_traces(rec: RunRecord) -> None:
    if "y" not in rec.arrays or "y_ol" not in rec.arrays:
        raise PlotUnavailable(f"run {rec.run_id}: no stored traces")


def _residual_axes(ax, rec: RunRecord) -> None:
    t = rec.arrays["t"]
    ax.plot(t, rec.arrays["y_ol"], **_OL)
    ax.plot(t, rec.arrays["y"], **_CL)
    t_on, t_off = _window(rec)
    for x in (t_on, t_off):
        ax.axvline(x, color="k", ls=":", lw=0.7)
    ax.set_ylabel(f"residual ({_unit(rec)})")
    ax.grid(True, alpha=0.3)


def fig_residual(rec: RunRecord):
    """Residual time trace, open versus closed loop (2013 seed, Figs. 5, 8, 10, 12).

    Parameters
    ----------
    rec : RunRecord

    Returns
    -------
    matplotlib.figure.Figure
    """
    _need_traces(rec)
    fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
    _residual_axes(ax, rec)
    ax.set_xlabel("time (s)")
    ga = rec.row.get("ga_db")
    ax.set_title(_title(rec) + (f"  (GA {ga:.1f} dB)" if isinstance(ga, (int, float)) else ""), fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def fig_residual_summary(records: Sequence[RunRecord]):
    """One residual subplot per run (2013 seed, Figs. 8, 10, 12): on the same scale for the
    benchmark's test kinds, each on its own for general tests (whose amplitudes differ by decades)."""
    records = [r for r in records if "y" in r.arrays]
    if not records:
        raise PlotUnavailable("no stored traces for a time-domain summary")
    protocol = all(r.attrs.get("test_kind") in ("simple_step", "step_change", "chirp") for r in records)
    fig, axes = plt.subplots(len(records), 1, figsize=(8, 2.2 * len(records) + 0.5), sharey=protocol,
                             layout="constrained", squeeze=False)
    for ax, rec in zip(axes[:, 0], records):
        _residual_axes(ax, rec)
        ax.set_title(f"{rec.attrs.get('test_id')} ({rec.attrs.get('test_kind')})", fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{records[0].attrs.get('algorithm_label')} - {records[0].attrs.get('suite')}", fontsize=10)
    return fig


def _psd_settings(rec: RunRecord) -> tuple[tuple[float, float], int, float]:
    """PSD window (s), nfft and the DA half band of the run, as the scoring used them."""
    ms = rec.spec.get("metrics_settings") or {}
    a, b = ms.get("psd_window_before_off_s", (4.0, 1.0))
    _, t_off = _window(rec)
    window = (t_off - float(a), t_off - float(b))
    nfft, half = ms.get("nfft"), ms.get("da_half_band_hz")
    if not nfft or not half:
        d = metrics.spectral_defaults(rec.fs, window[1] - window[0], _tones(rec))
        nfft, half = nfft or d.nfft, half or d.da_half_band_hz
    return window, int(nfft), float(half)


def _tones(rec: RunRecord) -> list[float]:
    text = str(rec.spec.get("tones_hz") or rec.row.get("tones_hz") or "")
    out = []
    for part in text.replace("->", ";").replace(",", ";").split(";"):
        try:
            out.append(float(part))
        except ValueError:
            continue
    segs = (rec.spec.get("test_definition") or {}).get("segments") or []
    if segs:   # DA is measured at the tones of the last segment
        out = [float(f) for f in segs[-1].get("f_end", [])] or out
    return out


def fig_spectrum(rec: RunRecord):
    """Error spectra open versus closed loop with DA and MA marked (2013 seed, Figs. 6, 9, 11)."""
    _need_traces(rec)
    window, nfft, half = _psd_settings(rec)
    i0, i1 = (int(math.floor(x * rec.fs + 0.5)) for x in window)
    y_ol, y = rec.arrays["y_ol"], rec.arrays["y"]
    if i1 > y.size or i1 - i0 < nfft or not np.isfinite(y[i0:i1]).all():
        raise PlotUnavailable(f"run {rec.run_id}: no finite closed-loop record over the PSD window {window}")
    f, p_ol = metrics.psd_db(y_ol[i0:i1], rec.fs, nfft)
    _, p_cl = metrics.psd_db(y[i0:i1], rec.fs, nfft)
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    ax.plot(f, p_ol, **_OL)
    ax.plot(f, p_cl, **_CL)
    for i, tone in enumerate(_tones(rec), start=1):
        sel = np.abs(f - tone) < half
        if not sel.any():
            continue
        k = np.flatnonzero(sel)[np.argmax(p_ol[sel])]
        da = rec.row.get(f"da_{i}_db", rec.row.get("da_min_db"))
        ax.annotate("", xy=(f[k], p_cl[k]), xytext=(f[k], p_ol[k]),
                    arrowprops=dict(arrowstyle="<->", color="C3", lw=1.0))
        label = f"DA{i} {da:.1f} dB" if isinstance(da, (int, float)) and math.isfinite(da) else f"DA{i}"
        ax.text(f[k], 0.5 * (p_ol[k] + p_cl[k]), " " + label, color="C3", fontsize=8, va="center")
    ma, ma_hz = rec.row.get("ma_db"), rec.row.get("ma_hz")
    if isinstance(ma_hz, (int, float)) and math.isfinite(ma_hz):
        k = int(np.argmin(np.abs(f - ma_hz)))
        ax.plot([f[k]], [p_cl[k]], "v", color="C1", ms=7, label=f"MA {ma:.2f} dB at {ma_hz:.1f} Hz")
    ax.set_xlim(0, rec.fs / 2)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"PSD (dB {_unit(rec)}rms)")
    ax.set_title(f"{_title(rec)}  [{window[0]:g}, {window[1]:g}) s, nfft {nfft}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def adapted_at(rec: RunRecord) -> float:
    """Time (s) whose adapted parameters the Q and sensitivity figures use: the end of the
    DA/MA window (``t_off - 1`` s on GIPSA), while the disturbance is still on (after
    ``t_off`` the estimates may wander: there is nothing left to identify)."""
    (_, t_end), _, _ = _psd_settings(rec)
    return t_end


def _final_q(rec: RunRecord):
    """(omegas rad/sample, alpha, m, q0, design) of the Q filter adapted at :func:`adapted_at`."""
    from . import qfilter

    theta = rec.info.get("final_theta")
    design = str(rec.attrs.get("q_design") or "")
    if theta is None or not design:
        raise PlotUnavailable(f"run {rec.run_id}: algorithm {rec.attrs.get('algorithm')} has no Q filter")
    params = rec.spec.get("params") or {}
    m = int(params.get("m", 1))
    q0 = int(params.get("q0_blocks", 0)) if design == "multi" else int(params.get("fir_nyquist_zeros", 0))
    interval = int(np.asarray(rec.info.get("log_interval", 1)))
    log, aq = rec.info.get("theta"), rec.info.get("alpha_q")
    j = None
    if log is not None and np.ndim(log) == 2 and len(log):
        j = int(np.clip(int(adapted_at(rec) * rec.fs) // max(interval, 1), 0, len(log) - 1))
        theta = log[j]
    if aq is not None and np.ndim(aq) == 2 and len(aq):
        alpha = np.asarray(aq[min(j if j is not None else len(aq) - 1, len(aq) - 1)], float)
    else:
        alpha = float(params.get("alpha", 0.99))
    w = np.asarray(qfilter.frequencies_from_params(np.asarray(theta, float), on_invalid="clip"), float)
    return w, alpha, m, q0, design


def q_responses(rec: RunRecord, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """``Q`` and ``1 - z^-m Q`` of the run's final parameters at ``f_hz`` (Hz), and ``m``.

    Parameters
    ----------
    rec : RunRecord
    f_hz : numpy.ndarray
        Frequencies in Hz (below fs/2).

    Returns
    -------
    q, s, m : numpy.ndarray, numpy.ndarray, int
    """
    from . import qfilter

    w, alpha, m, q0, design = _final_q(rec)
    if design == "multi":
        blocks = qfilter.multi_q_blocks(w, alpha, m, q0)
    elif design == "direct":
        blocks = qfilter.direct_q_blocks(w, alpha, m)
    else:
        blocks = qfilter.fir_q_blocks(w, m, q0)
    we = 2 * np.pi * np.asarray(f_hz, float) / rec.fs
    return qfilter.freq_response_blocks(blocks, we), qfilter.sensitivity_response(blocks, m, we), m


def fig_qfilter(rec: RunRecord):
    """Q-filter magnitude and phase and ``|1 - z^-m Q|`` at the final parameters (2015 seed, Figs. 2-6)."""
    f = np.linspace(rec.fs / 2000, rec.fs / 2 * 0.999, 4000)
    q, s, m = q_responses(rec, f)
    w, *_ = _final_q(rec)
    tones = w * rec.fs / (2 * np.pi)
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 7), sharex=True, layout="constrained")
    a1.plot(f, 20 * np.log10(np.maximum(np.abs(q), 1e-12)), color="C0")
    a1.set_ylabel("|Q| (dB)")
    a2.plot(f, np.degrees(np.angle(q)), color="C0")
    a2.set_ylabel("phase Q (deg)")
    a3.plot(f, 20 * np.log10(np.maximum(np.abs(s), 1e-12)), color="C2")
    a3.set_ylabel(f"|1 - z^-{m} Q| (dB)")
    a3.set_xlabel("frequency (Hz)")
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
        for tone in tones:
            ax.axvline(tone, color="C3", ls=":", lw=0.8)
    a1.set_title(f"{_title(rec)}: Q at t = {adapted_at(rec):g} s ({rec.attrs.get('q_design')}, m = {m}); tones "
                 + ", ".join(f"{t:.2f}" for t in tones) + " Hz", fontsize=9)
    return fig


def sensitivity_responses(rec: RunRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f_hz``, the baseline sensitivity ``1/(1 + G C)`` and the one with the adapted compensator.

    With ``u = -C y - Q (M y - z^-m u)``: ``S = (1 - z^-m Q) / (1 - z^-m Q + G (C + Q M))``,
    ``G`` the plant's nominal model, ``M`` the stored nominal inverse (``z^-d M``).
    """
    from .lti import sos_freq_response

    plant = rec.plant
    if not plant or plant.get("nominal") is None:
        raise PlotUnavailable(f"run {rec.run_id}: the plant's nominal response is not stored")
    if "m_sos" not in rec.design:
        raise PlotUnavailable(f"run {rec.run_id}: no nominal inverse stored (not an observer)")
    f = np.asarray(plant["f_hz"], float)
    keep = (f > 0) & (f < rec.fs / 2)
    f = f[keep]
    g, c = plant["nominal"][keep], plant["controller"][keep]
    q, one_minus, _ = q_responses(rec, f)
    mm = sos_freq_response(rec.design["m_sos"], f, rec.fs)
    s0 = 1.0 / (1.0 + g * c)
    s1 = one_minus / (one_minus + g * (c + q * mm))
    return f, s0, s1


def fig_sensitivity(rec: RunRecord):
    """Sensitivity with and without the adapted compensator (2013 seed, Fig. 7)."""
    f, s0, s1 = sensitivity_responses(rec)
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    ax.plot(f, 20 * np.log10(np.abs(s0)), color="0.55", label="w/o compensator (baseline loop)")
    ax.plot(f, 20 * np.log10(np.maximum(np.abs(s1), 1e-12)), color="C0", label="w/ adapted compensator")
    w, *_ = _final_q(rec)
    for tone in w * rec.fs / (2 * np.pi):
        ax.axvline(tone, color="C3", ls=":", lw=0.8)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|S| (dB)")
    ax.set_title(f"{_title(rec)}: sensitivity (nominal model, parameters at t = {adapted_at(rec):g} s)",
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return fig


def _true_frequency(rec: RunRecord, t: np.ndarray) -> np.ndarray | None:
    """The disturbance's tone frequencies at times ``t`` (NaN while off), from the stored test."""
    definition = rec.spec.get("test_definition") or {}
    segs = definition.get("segments") or []
    tones = [c for c in definition.get("components") or [] if isinstance(c, dict) and "f_start_hz" in c]
    if not segs and tones:   # general test: each tone while it is on (linear from f_start to f_end)
        out = np.full((t.size, len(tones)), np.nan)
        for i, c in enumerate(tones):
            a, b = float(c["t_on"]), float(c["t_off"])
            sel = (t >= a) & (t < b)
            x = (t[sel] - a) / (b - a) if b > a else np.zeros(sel.sum())
            out[sel, i] = float(c["f_start_hz"]) + x * (float(c["f_end_hz"]) - float(c["f_start_hz"]))
        return out
    if not segs:
        return None
    n = max(len(s.get("f_start", [])) for s in segs)
    out = np.full((t.size, n), np.nan)
    for s in segs:
        a, b = float(s["t_start"]), float(s["t_end"])
        sel = (t >= a) & (t < b)
        f0, f1 = np.asarray(s["f_start"], float), np.asarray(s["f_end"], float)
        x = (t[sel] - a) / (b - a) if b > a else np.zeros(sel.sum())
        out[sel, :f0.size] = f0 + np.outer(x, f1 - f0)
    return out


def fig_frequencies(rec: RunRecord):
    """Estimated frequencies over time against the disturbance's (2013 seed, Fig. 13)."""
    est = rec.info.get("freq_hz")
    if est is None or np.ndim(est) != 2 or not len(est):
        raise PlotUnavailable(f"run {rec.run_id}: algorithm {rec.attrs.get('algorithm')} logs no frequency estimates")
    interval = int(np.asarray(rec.info.get("log_interval", 1)))
    t = np.arange(len(est)) * interval / rec.fs
    fig, ax = plt.subplots(figsize=(8, 3.4), layout="constrained")
    for i in range(est.shape[1]):
        ax.plot(t, est[:, i], lw=1.0, label=f"estimate {i + 1}")
    true = _true_frequency(rec, t)
    if true is not None:
        for i in range(true.shape[1]):
            ax.plot(t, true[:, i], color="k", ls="--", lw=0.8, label="disturbance" if i == 0 else None)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(f"{_title(rec)}: identified frequencies", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def _harmonic_set(rec: RunRecord) -> tuple[float, np.ndarray, tuple[float, float]]:
    comps = (rec.spec.get("test_definition") or {}).get("components") or []
    for c in comps:
        if isinstance(c, dict) and "fundamental_hz" in c:
            numbers = np.asarray(c.get("harmonics") or [1], int)   # the expanded harmonic numbers
            ms = rec.spec.get("metrics_settings") or {}
            _, t_off = _window(rec)
            length = float(ms.get("harmonic_window_s") or ms.get("ga_window_s") or 3.0)
            return float(c["fundamental_hz"]), numbers, (max(t_off - length, _window(rec)[0]), t_off)
    raise PlotUnavailable(f"run {rec.run_id}: test {rec.attrs.get('test_id')} has no harmonic set")


def fig_harmonics(rec: RunRecord):
    """Amplitude at the harmonics before and after the compensator (HDD seed, Fig. 5)."""
    _need_traces(rec)
    f0, numbers, window = _harmonic_set(rec)
    a_ol = metrics.harmonic_amplitudes(rec.arrays["y_ol"], rec.fs, f0, numbers, window)
    a_cl = metrics.harmonic_amplitudes(rec.arrays["y"], rec.fs, f0, numbers, window)
    fh = numbers * f0
    fig, ax = plt.subplots(figsize=(8, 3.4), layout="constrained")
    ax.semilogy(fh, a_ol, "o", color="0.55", ms=3, label="before (baseline loop)")
    ax.semilogy(fh, np.maximum(a_cl, 1e-30), "o", color="C0", ms=3, label="after (with compensator)")
    ax.vlines(fh, 1e-30, a_ol, color="0.75", lw=0.6)
    ax.set_ylim(bottom=max(min(np.min(a_cl[a_cl > 0]) if (a_cl > 0).any() else 1e-12, np.min(a_ol)) / 3, 1e-30))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"amplitude ({_unit(rec)})")
    ax.set_title(f"{_title(rec)}: harmonics of {f0:g} Hz over [{window[0]:g}, {window[1]:g}) s", fontsize=9)
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return fig


def fig_feedforward(rec: RunRecord):
    """One period of the learned feedforward contribution ``a`` at the end of the run (HDD seed, Fig. 6)."""
    _need_traces(rec)
    f0, _, window = _harmonic_set(rec)
    p = metrics.samples_per_period(rec.fs, f0)
    a = rec.arrays["a"]
    i1 = int(round(window[1] * rec.fs))
    seg = a[i1 - p:i1]
    if seg.size != p or not np.isfinite(seg).all():
        raise PlotUnavailable(f"run {rec.run_id}: no finite period of the contribution before t_off")
    fig, ax = plt.subplots(figsize=(8, 3.0), layout="constrained")
    ax.plot(np.arange(p) / rec.fs * 1e3, seg, color="C0")
    ax.set_xlabel("time in the period (ms)")
    ax.set_ylabel("u_A (control units)")
    ax.set_title(f"{_title(rec)}: learned feedforward, last period before t_off", fontsize=9)
    ax.grid(True, alpha=0.3)
    return fig


def fig_sigma3(records: Sequence[RunRecord]):
    """3-sigma of the residual while the disturbance is on, before and after (wafer stage).

    Parameters
    ----------
    records : sequence of RunRecord
        Runs of one or more algorithms on one test (3-sigma from their rows).
    """
    rows = [r for r in records if isinstance(r.row.get("sigma3_cl"), (int, float))
            and math.isfinite(r.row["sigma3_cl"])]
    if not rows:
        raise PlotUnavailable("no run with a 3-sigma (sigma3_cl) result")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained",
                                 gridspec_kw={"width_ratios": [1.2, 1]})
    labels = [r.attrs.get("algorithm_label", "?") for r in rows]
    x = np.arange(len(rows))
    a1.bar(x - 0.2, [r.row["sigma3_ol"] for r in rows], 0.4, color="0.6", label="before (open loop)")
    a1.bar(x + 0.2, [r.row["sigma3_cl"] for r in rows], 0.4, color="C0", label="after (closed loop)")
    for i, r in enumerate(rows):
        red = r.row.get("sigma3_reduction_pct")
        if isinstance(red, (int, float)) and math.isfinite(red):
            a1.text(i + 0.2, r.row["sigma3_cl"], f"{red:.0f} %", ha="center", va="bottom", fontsize=7)
    a1.set_xticks(x, labels, rotation=20, ha="right", fontsize=7)
    a1.set_ylabel(f"3σ ({_unit(rows[0])})")
    a1.legend(fontsize=7)
    best = min(rows, key=lambda r: r.row["sigma3_cl"])
    if "y" in best.arrays:
        t_on, t_off = _window(best)
        sl = slice(int(round(t_on * best.fs)), int(round(t_off * best.fs)))
        a2.hist(best.arrays["y_ol"][sl], bins=60, color="0.6", alpha=0.7, label="before")
        a2.hist(best.arrays["y"][sl], bins=60, color="C0", alpha=0.7, label="after")
        a2.set_xlabel(f"residual ({_unit(best)})")
        a2.set_title(best.attrs.get("algorithm_label", ""), fontsize=8)
        a2.legend(fontsize=7)
    fig.suptitle(f"{rows[0].attrs.get('suite')}/{rows[0].attrs.get('test_id')}: 3σ before and after", fontsize=10)
    return fig


FIGURES: dict[str, Callable[[RunRecord], object]] = {
    "residual": fig_residual, "spectrum": fig_spectrum, "sensitivity": fig_sensitivity,
    "frequencies": fig_frequencies, "qfilter": fig_qfilter, "harmonics": fig_harmonics,
    "feedforward": fig_feedforward, "sigma3": lambda rec: fig_sigma3([rec]),
}
"""Per-run figures by name (``python -m benchmark plot RUN_ID --figure NAME``)."""


def save_figure(fig, stem: Path, formats: Sequence[str] = ("png", "svg"), dpi: int = 110) -> list[Path]:
    """Save ``fig`` as ``stem.<format>`` for each format, close it, return the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        fig.savefig(path, dpi=dpi)
        out.append(path)
    plt.close(fig)
    return out


def run_figures(rec: RunRecord, folder: Path, names: Sequence[str] | None = None,
                formats: Sequence[str] = ("png", "svg")) -> tuple[list[Path], dict[str, str]]:
    """Every figure (or ``names``) of one run saved under ``folder``; returns paths and the reasons of those skipped."""
    written, skipped = [], {}
    for name in names or FIGURES:
        try:
            fig = FIGURES[name](rec)
        except PlotUnavailable as exc:
            skipped[name] = str(exc)
            continue
        written += save_figure(fig, Path(folder) / name, formats)
    return written, skipped
