"""Evaluation metrics of adaptive vibration rejection (GIPSA benchmark, Landau 2013).

Pure functions (no I/O, no state) that turn recorded residual signals into
figures of merit: global attenuation (GA), the 2013 transient ratio and its
score, the 2010 transient duration, the ``spectre_psd_rms`` PSD, the
disturbance attenuation (DA), the maximum amplification (MA), the chirp measures
of Chen & Tomizuka (2013, Table III), the benchmark-satisfaction (BSI) forms, and
the harmonic (repeatable / non-repeatable runout) measures of periodic
disturbances such as HDD spindle harmonics. Definitions follow
``benchmark-protocol.md`` sections 3 and 4.

The module is plant-agnostic: it never imports plants or scenarios. The GIPSA
protocol numbers (3 s GA / residual windows, the 2-5 s transient window, the
16-19 s PSD window, NFFT 512, the +-2 Hz DA search, MA above 14 Hz) appear only as
documented parameter defaults, every one settable by the caller;
:func:`spectral_defaults` derives NFFT and the DA search band for other sampling
rates and tone spacings.

Units and conventions
---------------------
* ``fs`` is in Hz, every time in s, every level in dB.
* A signal is a 1-D float array whose sample ``k`` (0-based) is at ``t = k / fs``;
  every record starts at ``t = 0``.
* A window ``[a, b)`` covers the samples ``round(a*fs) ... round(b*fs) - 1``
  (0-based; rounding is to the nearest integer, halves away from zero, so
  ``round(17.0*800) = 13600`` exactly). With ``fs = 800`` the GA window
  ``[17, 20)`` is 0-based samples 13600..15999, which is exactly the 1-based
  samples ``Fs*(ED-3)+1 .. Fs*ED`` of GIPSA ``global_attenuation*.m``.
* GIPSA ``transient_evaluation.m`` takes its windows one sample earlier
  (1-based ``(DR-3)*Fs : DR*Fs-1``, i.e. 0-based 13599..15998);
  :func:`transient_ratio` reproduces that form with ``gipsa_indexing=True``.
* "Remove the mean over ``[0, t)``" means subtracting the mean of the samples
  ``0 .. round(t*fs) - 1`` from the whole record. The GIPSA functions subtract the
  mean of the vector they are given; in Chen's scripts that vector is the record
  truncated at the disturbance removal, ``y(1:t_distOff*Fs)``, i.e. ``[0, 20)``.

Validation
----------
Every function raises :class:`ValueError` with a one-line message naming the
offending argument when a signal is not 1-D, is empty, holds NaN/Inf, is too short
for a window, when a window is out of order (or starts before 0), or when a
scalar parameter is out of range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "window_slice",
    "global_attenuation",
    "transient_ratio",
    "transient_score_pct",
    "psd_db",
    "disturbance_attenuation",
    "max_amplification",
    "energy",
    "mean_square",
    "max_abs",
    "three_sigma",
    "three_sigma_reduction_pct",
    "spectral_defaults",
    "SpectralDefaults",
    "samples_per_period",
    "synchronous_average",
    "repeatable_part",
    "nonrepeatable_part",
    "harmonic_amplitudes",
    "runout_three_sigma",
    "RunoutSigma",
    "harmonic_attenuation_db",
    "transient_duration",
    "ga_satisfaction_pct",
    "da_satisfaction_pct",
    "ma_satisfaction_pct",
    "benchmark_satisfaction_pct",
    "PSD_FLOOR",
    "TRANSIENT_RATIO_FULL",
    "TRANSIENT_RATIO_ZERO",
]

#: Floor applied to the PSD amplitude before ``20*log10`` so that an exactly zero
#: bin gives ``20*log10(1e-300) = -6000 dB`` instead of ``-inf``.
PSD_FLOOR = 1e-300
#: Transient ratio at or below which the 2013 transient score is 100 %.
TRANSIENT_RATIO_FULL = 1.21
#: Transient ratio at or above which the 2013 transient score is 0 %.
TRANSIENT_RATIO_ZERO = 2.42

_TD_THRESHOLD_IN = 2.17     # 2010 transient duration: |y| <= 2.17 sigma ...
_TD_THRESHOLD_OUT = 4.0     # ... and fewer than 0.1 % of later samples above 4 sigma
_TD_TOLERATED_FRACTION = 0.001


# --------------------------------------------------------------------------- helpers
def _signal(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a 1-D finite float64 array or raise ValueError naming it."""
    if np.iscomplexobj(x):
        raise ValueError(f"{name} must be real-valued, got a complex array")
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of numbers ({exc})") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got an array of shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or Inf")
    return arr


def _finite(value: float, name: str) -> float:
    """Return ``value`` as a finite float or raise ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _fs(fs: float) -> float:
    v = _finite(fs, "fs")
    if v <= 0.0:
        raise ValueError(f"fs must be > 0 Hz, got {v}")
    return v


def _index(fs: float, t: float) -> int:
    """Sample index ``round(t*fs)``, halves rounded away from zero."""
    x = t * fs
    return int(math.floor(x + 0.5)) if x >= 0 else -int(math.floor(-x + 0.5))


def _bounds(fs: float, t_start: float, t_end: float, start_name: str, end_name: str
            ) -> tuple[int, int]:
    """Validated 0-based ``(i0, i1)`` of the window ``[t_start, t_end)``."""
    a = _finite(t_start, start_name)
    b = _finite(t_end, end_name)
    if a < 0.0:
        raise ValueError(f"{start_name} must be >= 0 s, got {a}")
    if b <= a:
        raise ValueError(f"{end_name} must be > {start_name} (window out of order): "
                         f"[{a}, {b})")
    i0, i1 = _index(fs, a), _index(fs, b)
    if i1 <= i0:
        raise ValueError(f"window [{start_name}, {end_name}) = [{a}, {b}) s holds no "
                         f"sample at fs = {fs} Hz")
    return i0, i1


def _need(y: NDArray[np.float64], i1: int, name: str, fs: float, what: str) -> None:
    if y.size < i1:
        raise ValueError(f"{name} is too short for {what}: needs {i1} samples "
                         f"({i1 / fs:g} s at {fs:g} Hz), got {y.size}")


def _pair(window: Sequence[float], name: str = "window") -> tuple[float, float]:
    try:
        a, b = window
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (t_start, t_end), got {window!r}") from None
    a = _finite(a, f"{name}[0]")
    b = _finite(b, f"{name}[1]")
    if a < 0.0 or b <= a:
        raise ValueError(f"{name} must satisfy 0 <= t_start < t_end, got ({a}, {b})")
    return a, b


# --------------------------------------------------------------------------- windows
def window_slice(fs: float, t_start: float, t_end: float) -> slice:
    """Slice of the samples in the time window ``[t_start, t_end)``.

    Parameters
    ----------
    fs : float
        Sampling frequency in Hz (> 0).
    t_start, t_end : float
        Window bounds in s, ``0 <= t_start < t_end``.

    Returns
    -------
    slice
        ``slice(round(t_start*fs), round(t_end*fs))`` (0-based, end exclusive).

    Raises
    ------
    ValueError
        If ``fs`` is not positive, a bound is not finite, ``t_start < 0``,
        ``t_end <= t_start`` or the window holds no sample.

    Examples
    --------
    >>> window_slice(800.0, 17.0, 20.0)
    slice(13600, 16000, None)
    """
    f = _fs(fs)
    i0, i1 = _bounds(f, t_start, t_end, "t_start", "t_end")
    return slice(i0, i1)


def energy(y: ArrayLike, fs: float, t_start: float, t_end: float,
           remove_mean_until: float | None = None) -> float:
    """Squared 2-norm ``||y||^2`` over ``[t_start, t_end)``.

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    t_start, t_end : float
        Window in s.
    remove_mean_until : float, optional
        If given, the mean of ``y`` over ``[0, remove_mean_until)`` is subtracted
        before squaring.

    Returns
    -------
    float
        ``sum(y[k]**2)`` over the window (units V^2 for a signal in V).
    """
    f = _fs(fs)
    arr = _signal(y, "y")
    i0, i1 = _bounds(f, t_start, t_end, "t_start", "t_end")
    _need(arr, i1, "y", f, f"the window [{t_start}, {t_end}) s")
    if remove_mean_until is not None:
        _, m1 = _bounds(f, 0.0, remove_mean_until, "0", "remove_mean_until")
        _need(arr, m1, "y", f, f"the mean window [0, {remove_mean_until}) s")
        arr = arr - arr[:m1].mean()
    seg = arr[i0:i1]
    return float(np.dot(seg, seg))


def mean_square(y: ArrayLike, fs: float, t_start: float, t_end: float) -> float:
    """Mean square ``E(e^2)`` over ``[t_start, t_end)`` (Chen & Tomizuka, Table III).

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    t_start, t_end : float
        Window in s.

    Returns
    -------
    float
        ``mean(y[k]**2)`` over the window; no mean is removed.
    """
    f = _fs(fs)
    arr = _signal(y, "y")
    i0, i1 = _bounds(f, t_start, t_end, "t_start", "t_end")
    _need(arr, i1, "y", f, f"the window [{t_start}, {t_end}) s")
    seg = arr[i0:i1]
    return float(np.dot(seg, seg) / seg.size)


def max_abs(y: ArrayLike, fs: float, t_start: float, t_end: float,
            remove_mean_until: float | None = None) -> float:
    """Maximum of ``|y|`` over ``[t_start, t_end)``.

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    t_start, t_end : float
        Window in s.
    remove_mean_until : float, optional
        If given, the mean of ``y`` over ``[0, remove_mean_until)`` is subtracted first
        (Chen's max |e| of Tables II, IV and VI: ``max(abs(y - mean(y)))`` of
        ``transient_duration.m`` over the record ``y(1:t_off*Fs)``, i.e.
        ``max_abs(y, fs, 0, t_off, remove_mean_until=t_off)``).

    Returns
    -------
    float
        ``max |y[k]|`` over the window.
    """
    f = _fs(fs)
    arr = _signal(y, "y")
    i0, i1 = _bounds(f, t_start, t_end, "t_start", "t_end")
    _need(arr, i1, "y", f, f"the window [{t_start}, {t_end}) s")
    if remove_mean_until is not None:
        _, m1 = _bounds(f, 0.0, remove_mean_until, "0", "remove_mean_until")
        _need(arr, m1, "y", f, f"the mean window [0, {remove_mean_until}) s")
        arr = arr - arr[:m1].mean()
    return float(np.max(np.abs(arr[i0:i1])))


# --------------------------------------------------------------------------- GA and transients
def global_attenuation(y_ol: ArrayLike, y_cl: ArrayLike, fs: float,
                       t_off: float = 20.0, window_s: float = 3.0) -> float:
    """Global attenuation GA in dB (GIPSA ``global_attenuation*.m``, protocol 4.1).

    ``GA = 20*log10(N2_ol / N2_cl)`` where ``N2`` is the squared 2-norm of a record
    over the last ``window_s`` seconds before the disturbance removal,
    ``[t_off - window_s, t_off)`` (GIPSA: the last 3 s), after removing that
    record's mean over ``[0, t_off)``. Being 20*log10 of a ratio of *squared*
    norms, GA is twice the usual power ratio in dB.

    Parameters
    ----------
    y_ol, y_cl : array_like
        Open- and closed-loop residual records (1-D, from t = 0, at least
        ``round(t_off*fs)`` samples each; later samples are ignored).
    fs : float
        Sampling frequency in Hz.
    t_off : float, default 20.0
        Disturbance removal time ``ED`` in s (>= ``window_s``).
    window_s : float, default 3.0
        Length of the GA window in s (> 0); 3 s is the GIPSA protocol value.

    Returns
    -------
    float
        GA in dB; ``+inf`` when the closed-loop window is exactly zero.

    Raises
    ------
    ValueError
        On invalid signals, ``window_s <= 0``, ``t_off < window_s``, records
        shorter than ``t_off``, or an open-loop window of zero energy.

    Notes
    -----
    With ``fs = 800`` and ``t_off = 20`` the window is 0-based samples
    13600..15999, identical to GIPSA's 1-based ``Fs*(ED-3)+1 : Fs*ED``.
    """
    f = _fs(fs)
    ol = _signal(y_ol, "y_ol")
    cl = _signal(y_cl, "y_cl")
    off = _finite(t_off, "t_off")
    win = _finite(window_s, "window_s")
    if win <= 0.0:
        raise ValueError(f"window_s must be > 0 s, got {win}")
    if off < win:
        raise ValueError(f"t_off must be >= window_s = {win:g} s (GA uses the last "
                         f"window_s before t_off), got {off}")
    i0, i1 = _bounds(f, off - win, off, "t_off - window_s", "t_off")
    _need(ol, i1, "y_ol", f, f"t_off = {off} s")
    _need(cl, i1, "y_cl", f, f"t_off = {off} s")
    seg_ol = ol[i0:i1] - ol[:i1].mean()
    seg_cl = cl[i0:i1] - cl[:i1].mean()
    n2_ol = float(np.dot(seg_ol, seg_ol))
    n2_cl = float(np.dot(seg_cl, seg_cl))
    if n2_ol == 0.0:
        raise ValueError("y_ol has zero energy in the GA window [t_off - window_s, t_off)")
    if n2_cl == 0.0:
        return math.inf
    return 20.0 * math.log10(n2_ol / n2_cl)


def transient_ratio(y: ArrayLike, fs: float, t_on: float = 5.0, t_off: float = 20.0,
                    gipsa_indexing: bool = False,
                    transient_window: Sequence[float] = (2.0, 5.0),
                    residual_window_s: float = 3.0) -> float:
    """Transient ratio of GIPSA ``transient_evaluation.m`` (2013, protocol 4.3).

    ``ratio = ||y||^2 over [t_on + a, t_on + b) / ||y||^2 over
    [t_off - residual_window_s, t_off)`` with ``(a, b) = transient_window``, after
    removing the mean of ``y`` over ``[0, t_off)``. The GIPSA protocol values
    (the defaults) are ``[t_on + 2, t_on + 5)`` over ``[t_off - 3, t_off)``.

    Parameters
    ----------
    y : array_like
        Closed-loop residual record (1-D, from t = 0, at least ``round(t_off*fs)``
        samples).
    fs : float
        Sampling frequency in Hz.
    t_on : float, default 5.0
        Disturbance start ``Td`` in s (>= 0).
    t_off : float, default 20.0
        Disturbance removal ``DR`` in s; ``t_on + b <= t_off`` is required so that
        the transient window ends before the disturbance is removed.
    gipsa_indexing : bool, default False
        False: both windows follow the module convention (0-based
        ``round(a*fs) .. round(b*fs)-1``, the same samples as GA).
        True: reproduce ``transient_evaluation.m`` exactly, whose 1-based
        ``y((DR-3)*Fs : DR*Fs-1)`` and ``y((Td+2)*Fs : (Td+5)*Fs-1)`` are one sample
        earlier, i.e. 0-based ``round(a*fs)-1 .. round(b*fs)-2``.
    transient_window : (float, float), default (2.0, 5.0)
        ``(a, b)``, ``0 <= a < b``: the transient window ``[t_on + a, t_on + b)``
        in s relative to the disturbance start (GIPSA: 2 s to 5 s after it).
    residual_window_s : float, default 3.0
        Length in s (> 0, <= ``t_off``) of the residual window
        ``[t_off - residual_window_s, t_off)`` (GIPSA: the last 3 s).

    Returns
    -------
    float
        The ratio (dimensionless); 1.21 or less scores 100 %
        (:func:`transient_score_pct`).

    Raises
    ------
    ValueError
        On invalid signals, windows out of order, a record shorter than ``t_off``,
        or a residual window of zero energy.
    """
    f = _fs(fs)
    arr = _signal(y, "y")
    on = _finite(t_on, "t_on")
    off = _finite(t_off, "t_off")
    ta, tb = _pair(transient_window, "transient_window")
    res_s = _finite(residual_window_s, "residual_window_s")
    if on < 0.0:
        raise ValueError(f"t_on must be >= 0 s, got {on}")
    if on + tb > off:
        raise ValueError(f"t_off must be >= t_on + transient_window[1] = t_on + {tb:g} s "
                         f"(windows out of order): t_on = {on}, t_off = {off}")
    if res_s <= 0.0 or res_s > off:
        raise ValueError(f"residual_window_s must satisfy 0 < residual_window_s <= t_off "
                         f"= {off}, got {res_s}")
    r0, r1 = _bounds(f, off - res_s, off, "t_off - residual_window_s", "t_off")
    a0, a1 = _bounds(f, on + ta, on + tb, "t_on + transient_window[0]",
                     "t_on + transient_window[1]")
    _need(arr, r1, "y", f, f"t_off = {off} s")
    shift = 1 if gipsa_indexing else 0
    if min(r0, a0) - shift < 0:
        raise ValueError("gipsa_indexing needs windows starting at sample 1 or later "
                         f"(t_on + transient_window[0] = {on + ta} s, "
                         f"t_off - residual_window_s = {off - res_s} s at fs = {f} Hz)")
    yc = arr - arr[:r1].mean()
    res = yc[r0 - shift:r1 - shift]
    tr = yc[a0 - shift:a1 - shift]
    e_res = float(np.dot(res, res))
    if e_res == 0.0:
        raise ValueError("y has zero energy in the residual window "
                         "[t_off - residual_window_s, t_off)")
    return float(np.dot(tr, tr)) / e_res


def transient_score_pct(ratio: float) -> float:
    """Transient percentage of ``transient_evaluation.m`` ("percentage of BSI").

    Parameters
    ----------
    ratio : float
        Transient ratio from :func:`transient_ratio` (>= 0).

    Returns
    -------
    float
        100 for ``ratio <= 1.21``, ``(2.42 - ratio)/1.21*100`` for
        ``1.21 < ratio < 2.42``, 0 for ``ratio >= 2.42``.
    """
    r = _finite(ratio, "ratio")
    if r < 0.0:
        raise ValueError(f"ratio must be >= 0, got {r}")
    if r <= TRANSIENT_RATIO_FULL:
        return 100.0
    if r >= TRANSIENT_RATIO_ZERO:
        return 0.0
    return (TRANSIENT_RATIO_ZERO - r) / TRANSIENT_RATIO_FULL * 100.0


def transient_duration(y: ArrayLike, fs: float, t_on: float = 5.0,
                       t_end: float = 20.0, sigma_window_s: float = 3.0) -> float:
    """Transient duration, 2010 GIPSA definition (``transient_duration.m``, protocol 4.2).

    With ``sigma`` the standard deviation of ``y`` over the last ``sigma_window_s``
    seconds before ``t_end`` (GIPSA: 3 s), TD is the first time ``t_k = k/fs >= t_on``
    at which ``|y[k]| <= 2.17*sigma`` and such that, of the samples
    ``k .. round(t_end*fs)-1``, strictly fewer than 0.1 % exceed ``4*sigma`` in
    magnitude; TD = ``t_k - t_on``.

    Parameters
    ----------
    y : array_like
        Closed-loop residual record (1-D, from t = 0, at least ``round(t_end*fs)``
        samples; later samples are ignored).
    fs : float
        Sampling frequency in Hz.
    t_on : float, default 5.0
        Disturbance start ``Td`` in s (>= 0, < ``t_end``).
    t_end : float, default 20.0
        End of the analysed record ``ED`` in s (>= ``sigma_window_s``); 20 s
        (disturbance removal) in the 2013 simple step test.
    sigma_window_s : float, default 3.0
        Length in s (> 0) of the window ``[t_end - sigma_window_s, t_end)`` over
        which ``sigma`` is taken; 3 s is the GIPSA protocol value.

    Returns
    -------
    float
        TD in s, or NaN when no sample satisfies the test (MATLAB raises
        "Algorithm does not converge" there).

    Notes
    -----
    As in the MATLAB source, the record mean over ``[0, t_end)`` is removed first
    and ``sigma = sqrt(var(...))`` uses the sample variance (ddof = 1).
    Differences from the MATLAB loop, which are convention choices:

    * MATLAB scans from the first sample of the record; here the scan starts at
      ``t_on`` (with a disturbance present, earlier candidates fail the 0.1 % test
      in practice anyway).
    * MATLAB returns ``(l+1)/Fs - Td`` for the 1-based hit ``l``, i.e. two samples
      (2.5 ms at 800 Hz) later than ``t_k - t_on`` here, with ``t_k = (l-1)/Fs``.

    The suffix counts of exceedances are computed with a reversed cumulative sum,
    so the cost is O(N).
    """
    f = _fs(fs)
    arr = _signal(y, "y")
    on = _finite(t_on, "t_on")
    end = _finite(t_end, "t_end")
    if on < 0.0:
        raise ValueError(f"t_on must be >= 0 s, got {on}")
    if end <= on:
        raise ValueError(f"t_end must be > t_on (windows out of order): "
                         f"t_on = {on}, t_end = {end}")
    win = _finite(sigma_window_s, "sigma_window_s")
    if win <= 0.0:
        raise ValueError(f"sigma_window_s must be > 0 s, got {win}")
    if end < win:
        raise ValueError(f"t_end must be >= sigma_window_s = {win:g} s (sigma uses the "
                         f"last sigma_window_s before t_end), got {end}")
    r0, n = _bounds(f, end - win, end, "t_end - sigma_window_s", "t_end")
    _need(arr, n, "y", f, f"t_end = {end} s")
    if n - r0 < 2:
        raise ValueError(f"fs is too low (or sigma_window_s too short): the last "
                         f"{win:g} s before t_end hold {n - r0} sample(s), need >= 2")
    yc = arr[:n] - arr[:n].mean()
    sigma = float(np.std(yc[r0:n], ddof=1))
    mag = np.abs(yc)
    exceed = (mag > _TD_THRESHOLD_OUT * sigma).astype(np.int64)
    suffix_count = np.cumsum(exceed[::-1])[::-1]          # exceedances in k..n-1
    suffix_len = n - np.arange(n)                          # samples in k..n-1
    ok = (mag <= _TD_THRESHOLD_IN * sigma) & (suffix_count < suffix_len * _TD_TOLERATED_FRACTION)
    k_on = max(0, min(n, int(math.ceil(on * f - 1e-9))))   # first sample with k/fs >= t_on
    hits = np.flatnonzero(ok[k_on:])
    if hits.size == 0:
        return math.nan
    return (k_on + int(hits[0])) / f - on


# --------------------------------------------------------------------------- spectra
def _hanning(nfft: int) -> NDArray[np.float64]:
    """MATLAB ``hanning(nfft)``: symmetric, without the zero end points."""
    k = np.arange(1, nfft + 1, dtype=np.float64)
    return 0.5 * (1.0 - np.cos(2.0 * np.pi * k / (nfft + 1)))


def _nfft(nfft: int) -> int:
    if isinstance(nfft, bool) or not isinstance(nfft, (int, np.integer)):
        raise ValueError(f"nfft must be an integer, got {nfft!r}")
    n = int(nfft)
    if n < 2 or n % 2:
        raise ValueError(f"nfft must be an even integer >= 2, got {n}")
    return n


def _psd_db(x: NDArray[np.float64], fs: float, nfft: int, name: str
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    half = nfft // 2
    n_seg = (x.size - half) // half                       # fix((N - nfft/2)/(nfft/2))
    if n_seg < 1:
        raise ValueError(f"{name} is too short for the PSD: needs >= nfft = {nfft} "
                         f"samples, got {x.size}")
    w = _hanning(nfft)
    starts = np.arange(n_seg) * half
    segs = x[starts[:, None] + np.arange(nfft)[None, :]]   # (n_seg, nfft), no detrending
    spec = np.fft.rfft(segs * w, axis=1)                   # bins 0 .. nfft/2
    mean_sq = np.mean(spec.real ** 2 + spec.imag ** 2, axis=0)
    # Pxx = mean|X|^2/||w||^2; amplitude = 2*sqrt(Pxx*||w||^2/(sum w)^2)/sqrt(2)
    amplitude = np.sqrt(2.0 * mean_sq) / w.sum()
    level = 20.0 * np.log10(np.maximum(amplitude, PSD_FLOOR))
    freqs = np.arange(half + 1, dtype=np.float64) * (fs / nfft)
    return freqs, level


def psd_db(x: ArrayLike, fs: float, nfft: int = 512
           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """RMS amplitude spectrum in dB(Vrms), as GIPSA ``spectre_psd_rms.m``.

    The routine calls MATLAB's (legacy) ``psd(x, nfft, Fs, hanning(nfft), nfft/2)``
    and rescales it to the RMS amplitude of a sine:

    * window ``w = hanning(nfft)`` = ``0.5*(1 - cos(2*pi*k/(nfft+1)))``, k = 1..nfft
      (symmetric, no zero end points; ``scipy.signal.windows.hann(nfft+2)[1:-1]``);
    * segments of ``nfft`` samples with 50 % overlap, starting at sample 0; their
      number is ``fix((N - nfft/2)/(nfft/2))``; trailing samples are unused;
    * no detrending;
    * ``Pxx = mean_segments |FFT(w*x_seg)|^2 / ||w||^2`` (one-sided bins, not doubled);
    * amplitude ``= 2*sqrt(Pxx*||w||^2/(sum w)^2)/sqrt(2)``, level ``= 20*log10``.

    A sine of amplitude A centred on a bin reads ``20*log10(A/sqrt(2))`` there. The
    DC and Nyquist bins carry the same factor 2 as the others (as in the MATLAB
    routine).

    Parameters
    ----------
    x : array_like
        1-D signal (at least ``nfft`` samples).
    fs : float
        Sampling frequency in Hz.
    nfft : int, default 512
        Segment / FFT length (even).

    Returns
    -------
    freqs_hz : ndarray
        ``k*fs/nfft`` for k = 0..nfft/2.
    level_db : ndarray
        Level in dB(Vrms) for a signal in V. Amplitudes are floored at
        :data:`PSD_FLOOR` (1e-300) before the logarithm, so an exactly zero bin
        reads -6000 dB instead of -inf.
    """
    f = _fs(fs)
    n = _nfft(nfft)
    arr = _signal(x, "x")
    return _psd_db(arr, f, n, "x")


@dataclass(frozen=True)
class SpectralDefaults:
    """PSD length and DA peak search chosen by :func:`spectral_defaults`.

    Attributes
    ----------
    nfft : int
        Segment / FFT length for :func:`psd_db`, :func:`disturbance_attenuation`
        and :func:`max_amplification` (an even power of two).
    da_half_band_hz : float
        Half-width in Hz of the DA open-loop peak search (``half_band_hz`` of
        :func:`disturbance_attenuation`).
    bin_width_hz : float
        ``fs / nfft``, the PSD bin spacing in Hz.
    n_segments : int
        Number of 50 %-overlapped segments the window holds,
        ``floor(2*N/nfft) - 1`` with ``N = round(window_s*fs)``.
    """

    nfft: int
    da_half_band_hz: float
    bin_width_hz: float
    n_segments: int


def _smallest_pow2_nfft(fs: float, max_bin_hz: float) -> int:
    """Smallest power of two ``n >= 2`` with ``fs/n <= max_bin_hz`` (slack 1e-12)."""
    n = 2
    while fs / n > max_bin_hz * (1.0 + 1e-12):
        n *= 2
    return n


def spectral_defaults(fs: float, window_s: float, tones_hz: ArrayLike = (), *,
                      bin_hz: float = 1.5625, search_bins: float = 1.28,
                      min_segments: int = 4) -> SpectralDefaults:
    """PSD length and DA peak-search half-band adapted to ``fs`` and the tone spacing.

    The GIPSA protocol uses NFFT 512 and a +-2 Hz search at 800 Hz; at other rates
    a fixed NFFT gives bins too coarse (2.5 kHz: 4.9 Hz bins, a 22 Hz tone has no
    bin within 2 Hz) or too fine. This function applies one rule, whose defaults
    reproduce the GIPSA values exactly (see Notes for the rule).

    Parameters
    ----------
    fs : float
        Sampling frequency in Hz (> 0).
    window_s : float
        Length in s (> 0) of the PSD window (the DA/MA ``window``; GIPSA 3 s).
    tones_hz : array_like, default ()
        Tones (or harmonics) of interest in Hz, each in ``(0, fs/2]``; only their
        spacing matters. Repeated values count once.
    bin_hz : float, default 1.5625
        Coarsest bin width wanted, in Hz (> 0); the GIPSA resolution
        (800 Hz / 512).
    search_bins : float, default 1.28
        DA search half-band in bins (> 0.5); 1.28 * 1.5625 Hz = 2 Hz (GIPSA).
    min_segments : int, default 4
        Minimum number of 50 %-overlapped segments in the window (>= 1).

    Returns
    -------
    SpectralDefaults
        ``nfft``, ``da_half_band_hz``, ``bin_width_hz`` and ``n_segments``.

    Raises
    ------
    ValueError
        On a bad argument (named in the message), or when ``window_s`` is too short
        for the resolution the tone spacing needs.

    Notes
    -----
    With ``N = round(window_s*fs)`` the samples of the PSD window, ``Delta`` the
    smallest difference between two distinct tones of ``tones_hz`` (``inf`` for
    fewer than two), and ``P2(b)`` the smallest power of two ``n >= 2`` with
    ``fs/n <= b``:

    1. the tone spacing *requires* bins no wider than
       ``b_req = min(Delta/4, Delta/(3*search_bins))`` (bin at most a quarter of
       the spacing, search half-band at most a third of it), i.e.
       ``nfft >= nfft_req = P2(b_req)``;
    2. the *wanted* bin width is ``b_want = min(bin_hz, b_req)``, i.e.
       ``nfft_want = P2(b_want)``;
    3. the window must hold at least ``min_segments`` segments of ``nfft``
       samples with 50 % overlap (the :func:`psd_db` count
       ``floor(2*N/nfft) - 1``), i.e. ``nfft <= nfft_fit``, the largest power of
       two ``<= 2*N/(min_segments + 1)``;
    4. ``nfft = min(nfft_want, nfft_fit)``; if that is below ``nfft_req`` (the
       window is too short for the resolution the tone spacing needs) a
       ValueError says so and gives the window length needed,
       ``(min_segments + 1)*nfft_req/(2*fs)`` s. So ``bin_hz`` is relaxed (by
       factors of 2) only for a short window, never beyond what the spacing needs;
    5. ``da_half_band_hz = search_bins * fs/nfft``.

    Because ``search_bins > 0.5`` the open band ``|f - tone| < da_half_band_hz`` is
    wider than one bin, so every tone in ``(0, fs/2]`` has a bin in its search
    band; by 1. the band holds none of a neighbouring tone's Hann main lobe
    (+-2 bins) and the half-band is at most ``Delta/3``.

    Examples
    --------
    >>> spectral_defaults(800.0, 3.0, [50.0, 65.0, 80.0, 95.0])
    SpectralDefaults(nfft=512, da_half_band_hz=2.0, bin_width_hz=1.5625, n_segments=8)
    >>> spectral_defaults(2500.0, 3.0, [18.0, 23.0, 45.0, 90.0])
    ... # doctest: +NORMALIZE_WHITESPACE
    SpectralDefaults(nfft=2048, da_half_band_hz=1.5625, bin_width_hz=1.220703125,
                     n_segments=6)
    >>> spectral_defaults(41760.0, 3.0, 120.0 * np.arange(1, 59))
    ... # doctest: +NORMALIZE_WHITESPACE
    SpectralDefaults(nfft=32768, da_half_band_hz=1.63125, bin_width_hz=1.2744140625,
                     n_segments=6)
    """
    f = _fs(fs)
    win = _finite(window_s, "window_s")
    if win <= 0.0:
        raise ValueError(f"window_s must be > 0 s, got {win}")
    b_pref = _finite(bin_hz, "bin_hz")
    if b_pref <= 0.0:
        raise ValueError(f"bin_hz must be > 0 Hz, got {b_pref}")
    sb = _finite(search_bins, "search_bins")
    if sb <= 0.5:
        raise ValueError(f"search_bins must be > 0.5 (a search band wider than one bin), "
                         f"got {sb}")
    if (isinstance(min_segments, bool) or not isinstance(min_segments, (int, np.integer))
            or min_segments < 1):
        raise ValueError(f"min_segments must be an integer >= 1, got {min_segments!r}")
    k_seg = int(min_segments)
    if np.iscomplexobj(tones_hz):
        raise ValueError("tones_hz must be real-valued")
    try:
        tones = np.atleast_1d(np.asarray(tones_hz, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"tones_hz must be numbers in Hz, got {tones_hz!r}") from None
    if tones.ndim != 1:
        raise ValueError("tones_hz must be a scalar or a 1-D array")
    if not np.all(np.isfinite(tones)):
        raise ValueError("tones_hz contains NaN or Inf")
    if tones.size and (tones.min() <= 0.0 or tones.max() > f / 2.0):
        raise ValueError(f"tones_hz must lie in (0, fs/2] = (0, {f / 2.0:g}] Hz, got "
                         f"{tones.min():g}..{tones.max():g} Hz")
    distinct = np.unique(tones)
    spacing = float(np.min(np.diff(distinct))) if distinct.size > 1 else math.inf
    n_req = 2 if math.isinf(spacing) else _smallest_pow2_nfft(
        f, min(spacing / 4.0, spacing / (3.0 * sb)))
    n_want = max(n_req, _smallest_pow2_nfft(f, b_pref))
    n_samples = _index(f, win)
    # largest power of two with floor(2N/nfft) - 1 >= k_seg segments (0 if none)
    n_fit = 0
    while 2 * n_samples // max(2, 2 * n_fit) - 1 >= k_seg:
        n_fit = max(2, 2 * n_fit)
    nfft = min(n_want, n_fit)
    if nfft < n_req:
        need_s = (k_seg + 1) * n_req / (2.0 * f)
        why = (f"the tone spacing {spacing:g} Hz needs bins <= "
               f"{min(spacing / 4.0, spacing / (3.0 * sb)):g} Hz (nfft >= {n_req})"
               if not math.isinf(spacing) else f"nfft >= {n_req}")
        raise ValueError(f"window_s = {win:g} s is too short for the resolution needed: "
                         f"{why}, and {k_seg} 50%-overlapped segments of {n_req} samples "
                         f"need window_s >= {need_s:g} s at fs = {f:g} Hz")
    bin_width = f / nfft
    return SpectralDefaults(nfft=int(nfft), da_half_band_hz=sb * bin_width,
                            bin_width_hz=bin_width,
                            n_segments=int(2 * n_samples // nfft - 1))


def _window_psds(y_ol: ArrayLike, y_cl: ArrayLike, fs: float,
                 window: Sequence[float], nfft: int, chen_indexing: bool = False
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """PSDs of both records over ``window``; ``chen_indexing``: MATLAB ``a/Ts:b/Ts`` (1-based,
    both ends included), i.e. 0-based ``round(a*fs)-1 .. round(b*fs)-1``, one sample more
    and starting one sample earlier than the module convention."""
    f = _fs(fs)
    n = _nfft(nfft)
    ol = _signal(y_ol, "y_ol")
    cl = _signal(y_cl, "y_cl")
    a, b = _pair(window)
    i0, i1 = _bounds(f, a, b, "window[0]", "window[1]")
    _need(ol, i1, "y_ol", f, f"window = ({a}, {b}) s")
    _need(cl, i1, "y_cl", f, f"window = ({a}, {b}) s")
    if chen_indexing:
        if i0 < 1:
            raise ValueError(f"chen_indexing needs a window starting at sample 1 or later, got window[0] = {a} s")
        i0 -= 1
    freqs, p_ol = _psd_db(ol[i0:i1], f, n, "y_ol window")
    _, p_cl = _psd_db(cl[i0:i1], f, n, "y_cl window")
    return freqs, p_ol, p_cl


def disturbance_attenuation(y_ol: ArrayLike, y_cl: ArrayLike, fs: float,
                            freqs_hz: ArrayLike, window: Sequence[float] = (16.0, 19.0),
                            nfft: int = 512, half_band_hz: float = 2.0,
                            chen_indexing: bool = False) -> NDArray[np.float64]:
    """Disturbance attenuation DA per tone in dB (Chen's implementation, protocol 4.5).

    Both records' :func:`psd_db` are computed over ``window`` only. For each tone,
    the bin of the open-loop peak among bins with ``|f - tone| < half_band_hz``
    (strict, as in Chen's ``abs(specY.f - freq_test(ii)) < 2``; first bin on ties)
    is found and ``DA = PSD_ol - PSD_cl`` at that bin.

    The defaults are the GIPSA protocol values (16-19 s, NFFT 512, +-2 Hz at
    800 Hz). At other sampling rates or tone spacings take ``nfft`` and
    ``half_band_hz`` from :func:`spectral_defaults`.

    Parameters
    ----------
    y_ol, y_cl : array_like
        Open- and closed-loop residual records (1-D, from t = 0).
    fs : float
        Sampling frequency in Hz.
    freqs_hz : array_like
        Disturbance frequencies in Hz (scalar or 1-D).
    window : (float, float), default (16.0, 19.0)
        PSD window ``[t_start, t_end)`` in s (Chen: 16-19 s).
    nfft : int, default 512
        FFT length (1.5625 Hz bins at 800 Hz).
    half_band_hz : float, default 2.0
        Half-width in Hz (> 0) of the open-loop peak search around each tone
        (Chen: 2 Hz).
    chen_indexing : bool, default False
        False: the module convention (0-based ``round(a*fs) .. round(b*fs)-1``).
        True: the window exactly as Chen's analysis script takes it, MATLAB
        ``16/Ts:19/Ts`` = 1-based 12800..15200 = 0-based 12799..15199 (2401 samples):
        the form that reproduces the published tables (see Notes).

    Returns
    -------
    ndarray
        DA in dB, one value per tone (shape ``(n_tones,)``).

    Raises
    ------
    ValueError
        On invalid signals or window, a bad ``nfft`` or ``half_band_hz``, or a tone
        with no PSD bin strictly within ``half_band_hz`` of it.

    Notes
    -----
    Chen's script takes ``16/Ts:19/Ts`` (1-based 12800..15200, 2401 samples); the
    module convention takes 0-based 12800..15199. Both give 8 segments, which start
    one sample apart; on the same trace the two differ by up to about 0.1 dB
    (``chen_indexing=True`` is the published form).
    """
    freqs, p_ol, p_cl = _window_psds(y_ol, y_cl, fs, window, nfft, chen_indexing)
    half_band = _finite(half_band_hz, "half_band_hz")
    if half_band <= 0.0:
        raise ValueError(f"half_band_hz must be > 0 Hz, got {half_band}")
    if np.iscomplexobj(freqs_hz):
        raise ValueError("freqs_hz must be real-valued")
    try:
        tones = np.atleast_1d(np.asarray(freqs_hz, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"freqs_hz must be numbers in Hz, got {freqs_hz!r}") from None
    if tones.ndim != 1 or tones.size == 0:
        raise ValueError("freqs_hz must be a scalar or a non-empty 1-D array")
    if not np.all(np.isfinite(tones)):
        raise ValueError("freqs_hz contains NaN or Inf")
    out = np.empty(tones.size)
    for j, tone in enumerate(tones):
        band = np.flatnonzero(np.abs(freqs - tone) < half_band)
        if band.size == 0:
            raise ValueError(f"freqs_hz: no PSD bin within half_band_hz = {half_band:g} Hz "
                             f"of {tone} Hz (bins of {freqs[1]:g} Hz over "
                             f"0..{freqs[-1]} Hz; see spectral_defaults)")
        k = band[np.argmax(p_ol[band])]
        out[j] = p_ol[k] - p_cl[k]
    return out


def max_amplification(y_ol: ArrayLike, y_cl: ArrayLike, fs: float,
                      window: Sequence[float] = (16.0, 19.0), nfft: int = 512,
                      f_min: float = 14.0, chen_indexing: bool = False) -> tuple[float, float]:
    """Maximum amplification MA in dB and its frequency (Chen's implementation, 4.6).

    ``MA = max(PSD_cl - PSD_ol)`` over the bins with ``f >= f_min``, both PSDs
    (:func:`psd_db`) taken over ``window``. With 1.5625 Hz bins and
    ``f_min = 14`` the first bin used is 14.0625 Hz, Chen's MATLAB index 10.

    Parameters
    ----------
    y_ol, y_cl : array_like
        Open- and closed-loop residual records (1-D, from t = 0).
    fs : float
        Sampling frequency in Hz.
    window : (float, float), default (16.0, 19.0)
        PSD window ``[t_start, t_end)`` in s.
    nfft : int, default 512
        FFT length.
    f_min : float, default 14.0
        Lowest bin frequency considered, in Hz.
    chen_indexing : bool, default False
        True: Chen's window ``16/Ts:19/Ts`` (0-based 12799..15199), as in
        :func:`disturbance_attenuation`.

    Returns
    -------
    ma_db : float
        Maximum of ``PSD_cl - PSD_ol`` in dB (negative if the closed loop is below
        the open loop everywhere).
    f_hz : float
        Frequency of that bin (the first one on ties).
    """
    freqs, p_ol, p_cl = _window_psds(y_ol, y_cl, fs, window, nfft, chen_indexing)
    fmin = _finite(f_min, "f_min")
    band = np.flatnonzero(freqs >= fmin)
    if band.size == 0:
        raise ValueError(f"f_min = {fmin} Hz is above the last PSD bin ({freqs[-1]} Hz)")
    diff = p_cl[band] - p_ol[band]
    j = int(np.argmax(diff))
    return float(diff[j]), float(freqs[band[j]])


# --------------------------------------------------------------------------- 3 sigma
def three_sigma(x: ArrayLike) -> float:
    """Three times the population standard deviation (ddof = 0).

    Parameters
    ----------
    x : array_like
        1-D signal.

    Returns
    -------
    float
        ``3 * std(x, ddof=0)``.
    """
    arr = _signal(x, "x")
    return 3.0 * float(np.std(arr, ddof=0))


def three_sigma_reduction_pct(x_ol: ArrayLike, x_cl: ArrayLike) -> float:
    """Reduction of the 3-sigma value from open to closed loop, in percent.

    Parameters
    ----------
    x_ol, x_cl : array_like
        Open- and closed-loop signals (1-D, same window chosen by the caller).

    Returns
    -------
    float
        ``100 * (1 - 3sigma_cl / 3sigma_ol)``; negative when the closed loop is larger.
    """
    s_ol = three_sigma(_signal(x_ol, "x_ol"))
    s_cl = three_sigma(_signal(x_cl, "x_cl"))
    if s_ol == 0.0:
        raise ValueError("x_ol has zero standard deviation")
    return 100.0 * (1.0 - s_cl / s_ol)


# --------------------------------------------------------------------------- harmonic runout
def samples_per_period(fs: float, fundamental_hz: float) -> int:
    """Samples per period ``fs / fundamental_hz`` of a periodic disturbance, as an int.

    Parameters
    ----------
    fs : float
        Sampling frequency in Hz (> 0).
    fundamental_hz : float
        Fundamental frequency in Hz (> 0), e.g. the spindle rotation frequency.

    Returns
    -------
    int
        ``round(fs / fundamental_hz)``, at least 2.

    Raises
    ------
    ValueError
        If ``fs / fundamental_hz`` is not an integer within 1e-9 (absolute), or
        is below 2 (the message names ``samples_per_period``).

    Examples
    --------
    >>> samples_per_period(41760.0, 120.0)
    348
    """
    f = _fs(fs)
    f0 = _finite(fundamental_hz, "fundamental_hz")
    if f0 <= 0.0:
        raise ValueError(f"fundamental_hz must be > 0 Hz, got {f0}")
    ratio = f / f0
    p = int(round(ratio))
    if abs(ratio - p) > 1e-9:
        raise ValueError(f"samples_per_period = fs / fundamental_hz = {f:g} / {f0:g} = "
                         f"{ratio!r} is not an integer (within 1e-9)")
    if p < 2:
        raise ValueError(f"samples_per_period = fs / fundamental_hz = {p} must be >= 2")
    return p


def _periods(y: ArrayLike, fs: float, fundamental_hz: float, window: Sequence[float],
             name: str = "y") -> NDArray[np.float64]:
    """Whole periods of ``y`` in ``window``, shape ``(n_periods, samples_per_period)``."""
    f = _fs(fs)
    arr = _signal(y, name)
    p = samples_per_period(f, fundamental_hz)
    a, b = _pair(window)
    i0, i1 = _bounds(f, a, b, "window[0]", "window[1]")
    _need(arr, i1, name, f, f"window = ({a}, {b}) s")
    n_per = (i1 - i0) // p
    if n_per < 1:
        raise ValueError(f"window = ({a}, {b}) s holds {i1 - i0} samples, less than one "
                         f"period (samples_per_period = {p})")
    return arr[i0:i0 + n_per * p].reshape(n_per, p)


def _harmonics(harmonics: ArrayLike, p: int) -> NDArray[np.int64]:
    if np.iscomplexobj(harmonics):
        raise ValueError("harmonics must be real integers")
    try:
        h = np.atleast_1d(np.asarray(harmonics, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"harmonics must be integers, got {harmonics!r}") from None
    if h.ndim != 1 or h.size == 0:
        raise ValueError("harmonics must be a scalar or a non-empty 1-D array")
    if not np.all(np.isfinite(h)) or np.any(h != np.round(h)):
        raise ValueError(f"harmonics must be integers, got {harmonics!r}")
    if h.min() < 0 or h.max() > p // 2:
        raise ValueError(f"harmonics must lie in 0..samples_per_period//2 = 0..{p // 2}, "
                         f"got {int(h.min())}..{int(h.max())}")
    return h.astype(np.int64)


def synchronous_average(y: ArrayLike, fs: float, fundamental_hz: float,
                        window: Sequence[float]) -> NDArray[np.float64]:
    """Synchronous (period) average of ``y``: its repeatable one-period waveform.

    The window ``[a, b)`` (samples ``i0 = round(a*fs) .. round(b*fs) - 1``) is cut
    into ``n = floor((round(b*fs) - i0) / P)`` whole periods of
    ``P = fs / fundamental_hz`` samples starting at ``i0``; the trailing partial
    period is unused. The result is the sample-wise mean over those periods.

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0 (e.g. the position error signal).
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental frequency in Hz; ``fs / fundamental_hz`` must be an integer
        within 1e-9 (see :func:`samples_per_period`).
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s; it must hold a whole period.

    Returns
    -------
    ndarray
        Shape ``(P,)``; element ``j`` is the mean of ``y[i0 + j + m*P]`` over
        ``m = 0..n-1`` (the phase is referenced to the window start).

    Raises
    ------
    ValueError
        On an invalid signal or window, a non-integer ``samples_per_period``, or a
        window shorter than one period.

    Notes
    -----
    Uncorrelated noise of standard deviation ``sigma`` leaves an error of standard
    deviation ``sigma / sqrt(n)`` on each sample of the average.
    """
    return _periods(y, fs, fundamental_hz, window).mean(axis=0)


def repeatable_part(y: ArrayLike, fs: float, fundamental_hz: float,
                    window: Sequence[float]) -> NDArray[np.float64]:
    """Repeatable part (RRO) of ``y`` over the whole periods of ``window``.

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental frequency in Hz (``fs / fundamental_hz`` an integer ``P``).
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s.

    Returns
    -------
    ndarray
        Shape ``(n*P,)``: :func:`synchronous_average` tiled ``n`` times, aligned
        with samples ``i0 .. i0 + n*P - 1`` of ``y`` (``i0 = round(t_start*fs)``,
        ``n`` whole periods, as in :func:`synchronous_average`).
    """
    per = _periods(y, fs, fundamental_hz, window)
    return np.tile(per.mean(axis=0), per.shape[0])


def nonrepeatable_part(y: ArrayLike, fs: float, fundamental_hz: float,
                       window: Sequence[float]) -> NDArray[np.float64]:
    """Non-repeatable part (NRRO) of ``y`` over the whole periods of ``window``.

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental frequency in Hz (``fs / fundamental_hz`` an integer ``P``).
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s.

    Returns
    -------
    ndarray
        Shape ``(n*P,)``: ``y[i0 : i0 + n*P]`` minus :func:`repeatable_part`. Its
        synchronous average is zero, and it is orthogonal to any ``P``-periodic
        signal over the ``n`` periods.
    """
    per = _periods(y, fs, fundamental_hz, window)
    return (per - per.mean(axis=0)).ravel()


def harmonic_amplitudes(y: ArrayLike, fs: float, fundamental_hz: float,
                        harmonics: ArrayLike, window: Sequence[float]
                        ) -> NDArray[np.float64]:
    """Peak amplitude of harmonics of ``fundamental_hz`` over whole periods (exact DFT).

    Over the ``n`` whole periods of ``window`` (``M = n*P`` samples, see
    :func:`synchronous_average`) harmonic ``h`` falls exactly on DFT bin ``h*n``, so
    there is no leakage: ``y = A*sin(2*pi*h*f0*t + phi)`` gives ``A`` (to rounding)
    at ``h`` and 0 at every other harmonic. With ``X_h = sum_k y[i0+k]
    exp(-2j*pi*h*k/P)`` over the ``M`` samples, the amplitude is ``2*|X_h|/M`` for
    ``0 < h < P/2``, and ``|X_h|/M`` for ``h = 0`` (the magnitude of the mean) and
    ``h = P/2`` (``P`` even: the amplitude of the alternating component). It is
    computed as the DFT of the synchronous average, which is the same sum.

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental frequency in Hz (``fs / fundamental_hz`` an integer ``P``).
    harmonics : int or array_like of int
        Harmonic numbers, each in ``0 .. P//2``.
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s.

    Returns
    -------
    ndarray
        Amplitudes (peak, units of ``y``), one per harmonic, shape ``(n_harmonics,)``.

    Raises
    ------
    ValueError
        On an invalid signal or window, a non-integer ``samples_per_period``, or
        harmonic numbers that are not integers in ``0 .. P//2``.
    """
    per = _periods(y, fs, fundamental_hz, window)
    p = per.shape[1]
    h = _harmonics(harmonics, p)
    spec = np.abs(np.fft.rfft(per.mean(axis=0)))[h]
    scale = np.where((h == 0) | (2 * h == p), 1.0, 2.0) / p
    return spec * scale


@dataclass(frozen=True)
class RunoutSigma:
    """3-sigma runout values from :func:`runout_three_sigma` (units of the signal).

    Attributes
    ----------
    total : float
        3 sigma of the signal over the whole periods.
    rro : float
        3 sigma of the repeatable part (repeatable runout).
    nrro : float
        3 sigma of the non-repeatable part (non-repeatable runout).
    n_periods : int
        Number of whole periods used.
    """

    total: float
    rro: float
    nrro: float
    n_periods: int


def runout_three_sigma(y: ArrayLike, fs: float, fundamental_hz: float,
                       window: Sequence[float]) -> RunoutSigma:
    """3-sigma of the total, repeatable (RRO) and non-repeatable (NRRO) runout.

    Over the ``n`` whole periods of ``window`` (see :func:`synchronous_average`),
    each value is ``3 * std(., ddof=0)`` (the population standard deviation, as
    :func:`three_sigma`) of, respectively, the signal, :func:`repeatable_part` and
    :func:`nonrepeatable_part`. The parts are orthogonal, so
    ``total**2 = rro**2 + nrro**2`` (to rounding).

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0 (e.g. the position error signal).
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental frequency in Hz (``fs / fundamental_hz`` an integer ``P``).
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s.

    Returns
    -------
    RunoutSigma
        ``total``, ``rro``, ``nrro`` and ``n_periods``.

    Notes
    -----
    The repeatable part is estimated by the synchronous average, so NRRO of
    variance ``s**2`` adds about ``s**2 / n`` to ``(rro/3)**2`` (and removes it from
    ``(nrro/3)**2``); no correction is applied. The 3 sigma of the tiled repeatable
    part equals that of the one-period average, which is what is computed.
    """
    per = _periods(y, fs, fundamental_hz, window)
    avg = per.mean(axis=0)
    return RunoutSigma(total=3.0 * float(np.std(per, ddof=0)),
                       rro=3.0 * float(np.std(avg, ddof=0)),
                       nrro=3.0 * float(np.std(per - avg, ddof=0)),
                       n_periods=int(per.shape[0]))


def harmonic_attenuation_db(y_ol: ArrayLike, y_cl: ArrayLike, fs: float,
                            fundamental_hz: float, harmonics: ArrayLike,
                            window: Sequence[float]) -> NDArray[np.float64]:
    """Per-harmonic attenuation ``20*log10(amp_ol / amp_cl)`` in dB.

    Both amplitudes are :func:`harmonic_amplitudes` over the same whole periods of
    ``window``.

    Parameters
    ----------
    y_ol, y_cl : array_like
        Open- and closed-loop records (1-D, from t = 0).
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental frequency in Hz (``fs / fundamental_hz`` an integer ``P``).
    harmonics : int or array_like of int
        Harmonic numbers, each in ``0 .. P//2``.
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s.

    Returns
    -------
    ndarray
        Attenuation in dB per harmonic; ``+inf`` where ``amp_cl`` is exactly 0.

    Raises
    ------
    ValueError
        As :func:`harmonic_amplitudes`, and when ``y_ol`` has an amplitude of
        exactly 0 at a requested harmonic.
    """
    per_ol = _periods(y_ol, fs, fundamental_hz, window, "y_ol")
    per_cl = _periods(y_cl, fs, fundamental_hz, window, "y_cl")
    p = per_ol.shape[1]
    h = _harmonics(harmonics, p)
    a_ol = np.abs(np.fft.rfft(per_ol.mean(axis=0)))[h]
    a_cl = np.abs(np.fft.rfft(per_cl.mean(axis=0)))[h]   # common scale factors cancel
    if np.any(a_ol == 0.0):
        raise ValueError("y_ol has zero amplitude at harmonic(s) "
                         f"{h[a_ol == 0.0].tolist()}")
    out = np.full(h.size, math.inf)
    nz = a_cl > 0.0
    out[nz] = 20.0 * np.log10(a_ol[nz] / a_cl[nz])
    return out


# --------------------------------------------------------------------------- BSI
def _spec(spec_db: float) -> float:
    s = _finite(spec_db, "spec_db")
    if s <= 0.0:
        raise ValueError(f"spec_db must be > 0 dB, got {s}")
    return s


def _measured(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} contains NaN")
    return arr


def _out(arr: NDArray[np.float64]) -> float | NDArray[np.float64]:
    return float(arr) if arr.ndim == 0 else arr


def _satisfaction(value: ArrayLike, spec_db: float, name: str, at_least: bool
                  ) -> float | NDArray[np.float64]:
    """100 when the spec is met, else 100 - |shortfall| / spec * 100, floored at 0."""
    s = _spec(spec_db)
    v = _measured(value, name)
    met = v >= s if at_least else v <= s
    return _out(np.maximum(np.where(met, 100.0, 100.0 - np.abs(s - v) / s * 100.0), 0.0))


def ga_satisfaction_pct(ga_db: ArrayLike, spec_db: float = 30.0
                        ) -> float | NDArray[np.float64]:
    """BSI percentage of the global-attenuation criterion (a minimum spec).

    100 when ``ga_db >= spec_db``, else ``100 - (spec_db - ga_db)/spec_db*100``,
    floored at 0. This is the [R]-tagged form of protocol section 4.7: it is
    **unverified** against the EJC benchmark paper (doi 10.1016/j.ejcon.2013.05.007),
    as is the 30 dB level-1 spec.

    Parameters
    ----------
    ga_db : float or array_like
        Measured GA in dB (``+inf`` allowed).
    spec_db : float, default 30.0
        Required minimum GA in dB (> 0).

    Returns
    -------
    float or ndarray
        Percentage in [0, 100], element-wise for arrays.
    """
    return _satisfaction(ga_db, spec_db, "ga_db", at_least=True)


def da_satisfaction_pct(da_db: ArrayLike, spec_db: float = 40.0
                        ) -> float | NDArray[np.float64]:
    """BSI percentage of the disturbance-attenuation criterion (a minimum spec).

    100 when ``da_db >= spec_db``, else ``100 - (spec_db - da_db)/spec_db*100``,
    floored at 0. This is the [R]-tagged form of protocol section 4.7: it is
    **unverified** against the EJC benchmark paper, as is the 40 dB spec.

    Parameters
    ----------
    da_db : float or array_like
        Measured DA in dB, one per tone.
    spec_db : float, default 40.0
        Required minimum DA in dB (> 0).

    Returns
    -------
    float or ndarray
        Percentage in [0, 100], element-wise for arrays.
    """
    return _satisfaction(da_db, spec_db, "da_db", at_least=True)


def ma_satisfaction_pct(ma_db: ArrayLike, spec_db: float = 6.0
                        ) -> float | NDArray[np.float64]:
    """BSI percentage of the maximum-amplification criterion (a maximum spec).

    100 when ``ma_db <= spec_db``, else ``100 - (ma_db - spec_db)/spec_db*100``,
    floored at 0. This is the [R]-tagged form of protocol section 4.7: it is
    **unverified** against the EJC benchmark paper, as are the 6/7/9 dB specs of
    levels 1/2/3.

    Parameters
    ----------
    ma_db : float or array_like
        Measured MA in dB.
    spec_db : float, default 6.0
        Allowed maximum MA in dB (> 0).

    Returns
    -------
    float or ndarray
        Percentage in [0, 100], element-wise for arrays.
    """
    return _satisfaction(ma_db, spec_db, "ma_db", at_least=False)


def benchmark_satisfaction_pct(scores: Iterable[ArrayLike] | ArrayLike) -> float:
    """Benchmark satisfaction index: the mean of the given percentages.

    Parameters
    ----------
    scores : iterable of float or array_like
        Criterion percentages (scalars or arrays, flattened together), e.g. the
        GA, DA, MA and transient scores over the tested frequencies. Weighting
        across criteria is the caller's choice ([R], protocol 4.7).

    Returns
    -------
    float
        Arithmetic mean of all given percentages.
    """
    if isinstance(scores, np.ndarray):
        parts = [scores]
    elif np.isscalar(scores):
        parts = [np.asarray(scores)]
    else:
        parts = [np.asarray(s, dtype=np.float64) for s in scores]
    flat = (np.concatenate([np.ravel(p).astype(np.float64) for p in parts])
            if parts else np.empty(0))
    if flat.size == 0:
        raise ValueError("scores must hold at least one percentage")
    if not np.all(np.isfinite(flat)):
        raise ValueError("scores contains NaN or Inf")
    return float(flat.mean())


# --------------------------------------------------------------------------- windowed 3 sigma, convergence
def window_three_sigma(y: ArrayLike, fs: float, t_start: float, t_end: float) -> float:
    """Three sigma (population, ddof 0) of ``y`` over the window ``[t_start, t_end)``.

    The steady-state 3-sigma of Chen & Tomizuka (2015, Tables I-II) is this over the
    window after the transient; the mean removed is the window's own.

    Parameters
    ----------
    y : array_like
        1-D signal, sample ``k`` at ``k / fs``.
    fs : float
        Sampling frequency in Hz (> 0).
    t_start, t_end : float
        Window in s (module convention: samples ``round(t_start*fs) .. round(t_end*fs) - 1``).

    Returns
    -------
    float
        ``3 * std(y[window], ddof=0)`` in the units of ``y``.

    Raises
    ------
    ValueError
        On an invalid signal, a window out of order or empty, or a record shorter than ``t_end``.
    """
    arr = _signal(y, "y")
    f = _fs(fs)
    i0, i1 = _bounds(f, t_start, t_end, "t_start", "t_end")
    _need(arr, i1, "y", f, f"the window [{t_start}, {t_end}) s")
    return three_sigma(arr[i0:i1])


def window_three_sigma_reduction_pct(y_ol: ArrayLike, y_cl: ArrayLike, fs: float, t_start: float,
                                     t_end: float) -> float:
    """Reduction in percent of the 3-sigma over ``[t_start, t_end)`` from ``y_ol`` to ``y_cl``.

    Parameters
    ----------
    y_ol, y_cl : array_like
        Records without and with the compensation (same disturbance and noise).
    fs : float
        Sampling frequency in Hz.
    t_start, t_end : float
        Window in s.

    Returns
    -------
    float
        ``100 * (1 - 3sigma_cl / 3sigma_ol)``: 72.8 for the seed's 1.764e-7 m -> 4.8e-8 m.

    Raises
    ------
    ValueError
        As :func:`window_three_sigma`, or when ``y_ol`` is constant over the window.
    """
    s_ol = window_three_sigma(y_ol, fs, t_start, t_end)
    s_cl = window_three_sigma(y_cl, fs, t_start, t_end)
    if s_ol == 0.0:
        raise ValueError("y_ol has zero standard deviation over the window")
    return 100.0 * (1.0 - s_cl / s_ol)


def convergence_time_samples(estimates_hz: ArrayLike, true_hz: ArrayLike | float, tol_hz: float, *,
                             start: int = 0, end: int | None = None, interval: int = 1,
                             require: str = "truth") -> float:
    """Samples until an estimated frequency set stays within ``tol_hz`` of the true one.

    Row ``j`` of ``estimates_hz`` is the estimate logged at sample ``j * interval``.
    Among the rows logged over samples ``[start, end)``, a row is *within tolerance*
    when (``require="truth"``) every true frequency has an estimate within ``tol_hz`` of
    it, so an over-determined adaptation (more estimates than true tones) converges when
    the true tones are found, as in the 2015 seed, eq. 38; or (``require="estimates"``)
    every estimate is within ``tol_hz`` of some true frequency, so an adaptation of fewer
    tones than the signal holds (a disturbance with a weaker component the observer is
    not set for) converges when each estimate has found one. NaN estimates are never
    within. The result is ``s_J - start`` with ``s_J`` the sample of the first row from
    which every later row of the range is within tolerance: the estimate entered the
    band for good between samples ``s_J - interval`` and ``s_J``.

    Parameters
    ----------
    estimates_hz : array_like
        Shape ``(N,)`` (one tone) or ``(N, n)`` (``n`` estimates per row), in Hz.
    true_hz : float or array_like
        The true frequencies in Hz (at least one).
    tol_hz : float
        Tolerance in Hz (> 0).
    start : int, default 0
        Sample from which the time is counted (e.g. the disturbance onset).
    end : int, optional
        First sample not considered (e.g. the disturbance removal); default: every row.
    interval : int, default 1
        Samples between two rows (the algorithm's ``log_interval``).
    require : {"truth", "estimates"}, default "truth"
        Which set must be matched by the other (see above).

    Returns
    -------
    float
        Samples (a whole number) from ``start``; ``0.0`` when within tolerance from the
        first row of the range, ``inf`` when the last row of the range is not within it.

    Raises
    ------
    ValueError
        On bad arguments, or when no row is logged in ``[start, end)``.

    Examples
    --------
    >>> convergence_time_samples([30.0, 20.5, 18.2, 17.9, 18.1], 18.0, 0.5)
    2.0
    """
    est = np.asarray(estimates_hz, dtype=float)
    if est.ndim == 1:
        est = est[:, None]
    if est.ndim != 2 or est.shape[0] == 0 or est.shape[1] == 0:
        raise ValueError(f"estimates_hz must be a non-empty (N,) or (N, n) array, got shape {np.shape(estimates_hz)}")
    truth = np.atleast_1d(np.asarray(true_hz, dtype=float))
    if truth.ndim != 1 or truth.size == 0 or not np.all(np.isfinite(truth)):
        raise ValueError(f"true_hz must be one or more finite frequencies, got {true_hz!r}")
    tol = _finite(tol_hz, "tol_hz")
    if tol <= 0:
        raise ValueError(f"tol_hz must be > 0 Hz, got {tol}")
    for name, value in (("start", start), ("interval", interval)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an integer number of samples, got {value!r}")
    if require not in ("truth", "estimates"):
        raise ValueError(f"require must be 'truth' or 'estimates', got {require!r}")
    if start < 0:
        raise ValueError(f"start must be >= 0, got {start}")
    if interval < 1:
        raise ValueError(f"interval must be >= 1 sample, got {interval}")
    samples = np.arange(est.shape[0]) * int(interval)
    if end is not None and (isinstance(end, bool) or not isinstance(end, (int, np.integer)) or end <= start):
        raise ValueError(f"end must be an integer sample after start = {start}, got {end!r}")
    stop = samples[-1] + 1 if end is None else end
    rows = np.flatnonzero((samples >= start) & (samples < stop))
    if rows.size == 0:
        raise ValueError(f"no estimate is logged over the samples [{start}, {stop})")
    dist = np.abs(est[rows][:, :, None] - truth[None, None, :])        # (rows, n, true)
    dist = np.where(np.isnan(dist), np.inf, dist)
    if require == "truth":
        within = np.all(np.min(dist, axis=1) <= tol, axis=1)     # each true tone has an estimate
    else:
        within = np.all(np.min(dist, axis=2) <= tol, axis=1)     # each estimate has a true tone
    if not within[-1]:
        return math.inf
    outside = np.flatnonzero(~within)
    first = rows[outside[-1] + 1] if outside.size else rows[0]
    return float(samples[first] - start)


__all__ += ["window_three_sigma", "window_three_sigma_reduction_pct", "convergence_time_samples"]


# --------------------------------------------------------------------------- harmonic bins: floor, lines, convergence
def harmonic_bin_floor(y: ArrayLike, fs: float, fundamental_hz: float, harmonics: ArrayLike,
                       window: Sequence[float], n_side: int | None = None) -> NDArray[np.float64]:
    """The non-repeatable part's contribution to each harmonic's amplitude (same scale as
    :func:`harmonic_amplitudes`), estimated from the neighbouring DFT bins.

    Over the ``n`` whole periods of ``window`` (``M = n P`` samples) harmonic ``h`` is bin
    ``h n`` of the ``M``-point DFT; the bins ``h n +- j``, ``j = 1 .. n_side``, hold no
    harmonic of the period, so the RMS of their magnitudes is what a stationary
    non-repeatable part (NRRO, noise) leaves, on average, in bin ``h n``: the floor a
    harmonic's amplitude cannot be measured (or compensated) below over that window.
    ``n_side`` defaults to ``max(1, n // 4)``, which keeps clear of the half-harmonic bins
    ``h n +- n / 2`` (a multisine between the harmonics, such as ``afc-unknown-plant``'s
    excitation, is not counted as floor).

    Parameters
    ----------
    y : array_like
        1-D signal starting at t = 0.
    fs : float
        Sampling frequency in Hz.
    fundamental_hz : float
        Fundamental in Hz (``fs / fundamental_hz`` an integer ``P``).
    harmonics : array_like of int
        Harmonic numbers in ``1 .. P//2``.
    window : (float, float)
        Analysis window ``[t_start, t_end)`` in s.
    n_side : int, optional
        Neighbouring bins used on each side.

    Returns
    -------
    ndarray
        Floor amplitude per harmonic (units of ``y``; ``2 rms|X| / M``, ``rms|X| / M`` at ``P/2``).
    """
    per = _periods(y, fs, fundamental_hz, window)
    n, p = per.shape
    h = _harmonics(harmonics, p)
    if np.any(h == 0):
        raise ValueError("harmonic_bin_floor: harmonic numbers >= 1")
    spec = np.abs(np.fft.rfft(per.ravel()))
    m = n * p
    side = max(1, n // 4) if n_side is None else int(n_side)
    if side < 1 or side >= n:
        raise ValueError(f"n_side must be in 1 .. {n - 1} (periods in the window), got {side}")
    out = np.empty(h.size)
    for i, hh in enumerate(h):
        centre = hh * n
        bins = [centre + j for j in range(-side, side + 1) if j != 0 and 0 < centre + j < spec.size]
        rms = math.sqrt(float(np.mean(spec[bins] ** 2)))
        out[i] = rms * (1.0 if 2 * hh == p else 2.0) / m
    return out


def line_rms(y: ArrayLike, fs: float, fundamental_hz: float, multiples: ArrayLike,
             window: Sequence[float]) -> float:
    """RMS of ``y``'s lines at ``m * fundamental_hz`` (``m`` may be a half-integer) over whole periods.

    Over ``n`` whole periods (``M = n P`` samples) the line at ``m f0`` is DFT bin ``m n``,
    which must be an integer (e.g. an even ``n`` for half-integer ``m``). Each line
    contributes ``A^2 / 2`` (``A`` its peak amplitude, ``2 |X| / M``).

    Returns
    -------
    float
        ``sqrt(sum A_m^2 / 2)`` in units of ``y``.
    """
    per = _periods(y, fs, fundamental_hz, window)
    n, p = per.shape
    spec = np.abs(np.fft.rfft(per.ravel()))
    total = 0.0
    for mult in np.asarray(multiples, dtype=float).ravel():
        b = mult * n
        if abs(b - round(b)) > 1e-9 or not 0 < round(b) < n * p / 2:
            raise ValueError(f"line_rms: the line at {mult:g} x f0 is not a DFT bin below Nyquist of "
                             f"{n} periods (use an even number of periods for half-integer multiples)")
        total += 0.5 * (2.0 * spec[int(round(b))] / (n * p)) ** 2
    return math.sqrt(total)


def harmonic_convergence_time(y_ol: ArrayLike, y_cl: ArrayLike, fs: float, fundamental_hz: float,
                              harmonics: ArrayLike, t_start: float, t_end: float, window_s: float,
                              tol_db: float = 3.0) -> float:
    """Time the mean attenuation over ``harmonics`` settles within ``tol_db`` of its final value.

    The attenuation (:func:`harmonic_attenuation_db`, mean of the per-harmonic dB values)
    is measured over consecutive windows of ``window_s`` (whole periods) from ``t_start``;
    the result is the end of the first window from which every later window is within
    ``tol_db`` of the last one (in s, from 0). NaN when fewer than two windows fit.
    """
    p = samples_per_period(fs, fundamental_hz)
    w = max(1, int(round(window_s * fs / p))) * p / fs
    edges = np.arange(t_start, t_end - w + 1e-9, w)
    if edges.size < 2:
        return math.nan
    att = np.array([float(np.mean(harmonic_attenuation_db(y_ol, y_cl, fs, fundamental_hz, harmonics,
                                                          (a, a + w)))) for a in edges])
    bad = np.flatnonzero(np.abs(att - att[-1]) > tol_db)
    return float(edges[0] + w) if bad.size == 0 else float(edges[bad[-1] + 1] + w)


def count_at_floor(attenuation_db: ArrayLike, floor_db: ArrayLike, min_attenuation_db: float,
                   floor_margin_db: float) -> int:
    """Harmonics attenuated by at least ``min_attenuation_db`` or to within ``floor_margin_db`` of their floor.

    Parameters
    ----------
    attenuation_db : array_like
        Attenuation of each harmonic, dB (open- over closed-loop amplitude).
    floor_db : array_like
        The attenuation the non-repeatable part allows in each harmonic's bin, dB (open-loop amplitude
        over the NRRO's amplitude there); ``inf`` where there is none.
    min_attenuation_db, floor_margin_db : float
        The two criteria, dB.

    Returns
    -------
    int

    Examples
    --------
    >>> count_at_floor([25.0, 12.0, 12.0], [30.0, 14.0, 16.0], 20.0, 3.0)
    2
    """
    att, floor = np.asarray(attenuation_db, float), np.asarray(floor_db, float)
    return int(np.sum((att >= min_attenuation_db) | (att >= floor - floor_margin_db)))


__all__ += ["harmonic_bin_floor", "line_rms", "harmonic_convergence_time", "count_at_floor"]


def interline_amplification_db(y_ol: ArrayLike, y_cl: ArrayLike, fs: float, fundamental_hz: float,
                               window: Sequence[float]) -> tuple[float, float]:
    """Largest closed- over open-loop power ratio between the lines at multiples of ``f0 / 2``.

    Over ``n`` whole periods (``n`` even, ``M = n P`` samples) the lines at ``j f0 / 2`` are DFT
    bins ``j n / 2``; the ``n / 2 - 1`` bins strictly between two consecutive lines form a band
    (``f0 / 2`` wide) holding neither a harmonic nor a half-harmonic (where a multisine
    excitation between the harmonics lies). The ratio of the summed powers per band, in dB, is
    the amplification of the broadband (non-repeatable) part at that band.

    Returns
    -------
    (float, float)
        The largest ratio in dB and the band's centre frequency in Hz.
    """
    per_ol = _periods(y_ol, fs, fundamental_hz, window, "y_ol")
    per_cl = _periods(y_cl, fs, fundamental_hz, window, "y_cl")
    n, p = per_ol.shape
    if n % 2:
        raise ValueError(f"interline_amplification_db: an even number of periods, got {n}")
    s_ol = np.abs(np.fft.rfft(per_ol.ravel())) ** 2
    s_cl = np.abs(np.fft.rfft(per_cl.ravel())) ** 2
    half = n // 2
    lines = p                                 # lines j n / 2, j = 0 .. p (p of them below Nyquist)
    best, where = -math.inf, math.nan
    for j in range(lines):
        a, b = j * half + 1, (j + 1) * half   # bins strictly between lines j and j + 1
        po, pc = float(np.sum(s_ol[a:b])), float(np.sum(s_cl[a:b]))
        if po > 0.0 and pc > 0.0:
            r = 10.0 * math.log10(pc / po)
            if r > best:
                best, where = r, (j + 0.5) * fundamental_hz / 2
    return best, where


__all__ += ["interline_amplification_db"]
