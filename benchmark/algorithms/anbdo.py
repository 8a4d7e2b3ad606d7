"""Adaptive narrow-band disturbance observer (ANBDO) of Chen & Tomizuka.

Selective model inversion with an internal-model Q filter (Chen & Tomizuka, EJC 2013,
sections II, IV-VI; IJACSP 2015, eqs. 14-37)::

    r(k) = M(q^-1) y(k) - q^-m u(k)          M = P_m^{-1}, nominal inverse designed from
                                             LoopContext.nominal (benchmark.inverse)
    c(k) = Q(theta_hat, q^-1) [g(k) r(k)]     g: detection gate (0 before a disturbance)
    a(k) = -c(k)                             u = -C y - c

The disturbance polynomial ``A = prod(1 - 2 cos w_i z^-1 + z^-2)`` is identified from
``w = BP (1/(1 + G_n C)) (y - G_n u)`` (computed as ``BP (y - T_a a)``,
``T_a = G_n/(1 + G_n C)``, when the plant has a baseline controller) by RLS (eqs. 24-26),
the output-error PAA with a fixed compensator (eqs. 27-29) or both (two-stage, automatic
switching, automatic restart on a jump of the prediction error). Three Q designs are
registered:

* ``anbdo-multiq``: ``Q = Q1^m Q0^q0_blocks``, the benchmark entry with one Q0 block as in the
  paper (``q0_blocks=0`` selects its own narrower alphas, see ``ANBDOMultiQ``); ``q0_alpha``
  gives the Q0 blocks a damping of their own (a narrow Q0 behind wide Q1 notches, the
  setting of the level-2 and level-3 suites);
* ``anbdo-directq``: ``Q = B_Q / A(alpha z^-1)`` from the Diophantine equation;
* ``anbdo-fir``: the FIR internal-model Q (no damping, amplifies noise: waterbed).

No plant constant is built in: the band-pass prefilter, the projection interval, the
initial tones, the switch test's tolerance, the alpha table's range and the inverse's
weights follow the plant's ``band_hz`` and ``search_band_hz`` (``LoopContext``) at build
time; the parameters ``prefilter_lo_hz``, ``prefilter_hi_hz``, ``band_lo_hz``,
``band_hi_hz`` and ``init_hz`` override them (0 / empty: from the plant), and after
:meth:`ANBDOBase.build` ``params`` holds the values used (the runner records ``params``
after the run), as it does for ``f_max`` (raised when the regressor of the plant's band
needs a larger adaptation gain, :meth:`ANBDOBase.covariance_bound`).

The per-sample recursion is one numba function of a named state,
:func:`benchmark.algorithms._anbdo_kernels.anbdo_step`, made of one compiled function
per stage; the Q coefficients come from :func:`benchmark.qfilter.q_coefficients`.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from .. import qfilter
from ..errors import ConfigError
from ..inverse import design_nominal_inverse
from ..lti import DiscreteTF, sos_from_tf, sos_from_zpk
from ..registry import register_algorithm
from . import _anbdo_kernels as K
from .base import KernelAlgorithm, LoopContext, Param

__all__ = ["ANBDOBase", "ANBDOMultiQ", "ANBDODirectQ", "ANBDOFir", "nominal_inverse",
           "alpha_table", "frequency_bias_table", "format_bias_table"]


# ----------------------------------------------------------------------------------------------
# nominal inverse, cached per (model, options)
def _key(arr) -> tuple:
    return tuple(float(v) for v in np.asarray(arr, dtype=float).ravel())


@functools.lru_cache(maxsize=64)
def _inverse_cached(b: tuple, a: tuple, fs: float, m: int, method: str, inverse_file: str,
                    dc_leak: float, band_hz: tuple[float, float]) -> tuple[np.ndarray, int, str]:
    b_arr, a_arr = np.array(b), np.array(a)
    if inverse_file:
        return _inverse_from_file(inverse_file, fs, dc_leak)
    if method == "hinf":  # eq. 7 of the 2013 seed, benchmark.inverse
        design = design_nominal_inverse(b_arr, a_arr, fs, m=m, band_hz=band_hz)
        return np.ascontiguousarray(np.atleast_2d(np.asarray(design.sos, dtype=float))), 0, "hinf"
    if method == "ls":  # least-squares FIR inverse (kept for comparison)
        sos, delay = K.ls_inverse_sos(b_arr, a_arr, fs, m, band_hz=band_hz)
        return sos, delay, "ls"
    raise ConfigError("algorithm anbdo", "inverse", f"'hinf' or 'ls', got {method!r}")


def _inverse_from_file(path: str, fs: float, dc_leak: float) -> tuple[np.ndarray, int, str]:
    """A published inverse (numINVP/denINVP); its poles at z ~ 1 are moved to 1 - dc_leak."""
    from ..config import load_mat_vector

    p = Path(path)
    num = load_mat_vector(p, "numINVP")
    den = load_mat_vector(p, "denINVP")
    nz = np.flatnonzero(num)
    delay = int(nz[0])
    num_t = np.trim_zeros(num[delay:], "b")
    zeros = np.roots(num_t) if num_t.size > 1 else np.zeros(0)
    poles = np.roots(np.trim_zeros(den, "b")) if den.size > 1 else np.zeros(0)
    near_one = np.abs(poles - 1.0) < 1e-3
    poles = np.where(near_one, 1.0 - dc_leak, poles)
    poles = np.where(np.abs(poles) >= 1.0, poles / np.abs(poles) * (1.0 - dc_leak), poles)
    sos = sos_from_zpk(zeros, poles, num_t[0] / den[0])
    return np.ascontiguousarray(sos), delay, f"file:{p.name}"


def nominal_inverse(nominal: DiscreteTF, m: int, method: str = "hinf", inverse_file: str = "",
                    dc_leak: float = 0.01, *, band_hz: tuple[float, float]) -> tuple[np.ndarray, int, str]:
    """Sections, delay and origin label of the nominal inverse ``M`` of ``nominal``.

    ``band_hz`` is the disturbance band where ``M G_n ~ z^-m`` is sought (the weights of
    :func:`benchmark.inverse.design_nominal_inverse` derive from it).
    """
    return _inverse_cached(_key(nominal.b), _key(nominal.a), float(nominal.fs), int(m), method,
                           str(inverse_file), float(dc_leak), (float(band_hz[0]), float(band_hz[1])))


@functools.lru_cache(maxsize=64)
def _loop_path_sos(gb: tuple, ga: tuple, cb: tuple, ca: tuple) -> np.ndarray:
    """Sections of ``T_a = G_n / (1 + G_n C) = B S / (A S + B R)`` from ``a(k-1)``.

    ``G_n = B/A`` (``B`` holds the delay), ``C = R/S``: the path from the algorithm's
    contribution ``a`` to ``y`` in the loop ``u = -C y + a``; its poles are the closed-loop
    poles, stable even when ``G_n`` integrates.
    """
    a, b, r, s = map(np.array, (ga, gb, cb, ca))
    num = np.convolve(b, s)
    den = np.polyadd(np.convolve(a, s)[::-1], np.convolve(b, r)[::-1])[::-1]
    delay, sos = sos_from_tf(num, den)
    if delay < 1:
        raise ConfigError("algorithm anbdo", "nominal model", "a strictly proper nominal model")
    return np.ascontiguousarray(K.with_delay(sos, delay - 1))


@functools.lru_cache(maxsize=64)
def _prefilter_sos(lo: float, hi: float, order: int, fs: float) -> np.ndarray:
    if order <= 0 or lo <= 0 or hi <= 0:
        return np.zeros((0, 6))
    return np.ascontiguousarray(signal.butter(order, [lo, hi], btype="bandpass", fs=fs, output="sos"))


def _single_tone_q(f_hz: float, alphas: np.ndarray, fs: float, m: int, nq0: int, design: str,
                   w: np.ndarray, q0_alpha: float = 0.0) -> np.ndarray:
    """Frequency responses (rows: ``alphas``) on ``w`` (rad/sample) of the observer's one-tone Q
    at ``f_hz`` (its per-tone coefficients, :func:`benchmark.qfilter.q_cascade`)."""
    tone = [2.0 * math.pi * f_hz / fs]
    cascades = [qfilter.q_cascade(tone, [float(a)], m, design, q0_blocks=nq0, q0_alpha=q0_alpha)[:2]
                for a in alphas]
    qnum = np.stack([c[0] for c in cascades])
    qden = np.stack([c[1] for c in cascades])
    return qfilter.q_cascade_response(qnum, qden, w, iir=design != "fir")


def _loop_responses(gb, ga, msos, m_delay, cb, ca, m, w):
    """``(z^-1, Delta, 1 + G C)`` on ``w`` (rad/sample): ``Delta = M G_n - z^-m`` of Theorem 1
    (nominal ``G_n = B/A``, ``B`` holding the delay; inverse ``M``), ``C = R/S`` the baseline."""
    zi = np.exp(-1j * w)
    _, hg = signal.freqz(np.array(gb), np.array(ga), worN=w)
    _, hm = signal.sosfreqz(np.array(msos).reshape(-1, 6), worN=w)
    hm = hm * zi ** m_delay
    _, hc = signal.freqz(np.array(cb), np.array(ca), worN=w)
    return zi, hm * hg - zi ** m, 1.0 + hg * hc


def set_rule_grid(nominal: DiscreteTF, controller: DiscreteTF, m_sos: np.ndarray, m_delay: int, m: int,
                  n_w: int = 512) -> np.ndarray:
    """Rows ``w``, ``z^-1``, ``z^-m``, ``Delta``, ``1 + G C`` (complex, shape ``(5, n_w)``) on
    ``0 < w < pi``: what the alpha rule "set" evaluates the combined Q against (build time)."""
    w = np.linspace(np.pi / n_w, np.pi, int(n_w))
    zi, delta, base = _loop_responses(_key(nominal.b), _key(nominal.a), _key(m_sos), int(m_delay),
                                      _key(controller.b), _key(controller.a), int(m), w)
    return np.ascontiguousarray(np.stack([w + 0j, zi, zi ** m, delta, base]))


def psd_rule_grid(nominal: DiscreteTF, controller: DiscreteTF, m_sos: np.ndarray, m_delay: int, m: int,
                  n_psd: int, n_tones: int) -> tuple[np.ndarray, int]:
    """The grid of the alpha rule "psd" (build time) and the half-width of its window.

    ``4 n_psd + 1`` points ``w = 0 .. pi`` (four per PSD bin of a Hann window of ``n_psd``
    samples) with rows ``w``, ``z^-1``, ``z^-m``, ``Delta``, ``1 + G C`` (as
    :func:`set_rule_grid`), row 5 the weights ``|W(d dw)|^2`` of the window's spectrum over its
    main lobe (``d = -8 .. 8``: +-2 bins, normalised to sum 1) followed by scratch for the
    ``n_tones`` tones, row 6 scratch.
    """
    n_w = 4 * int(n_psd) + 1
    w = np.linspace(0.0, np.pi, n_w)
    zi, delta, base = _loop_responses(_key(nominal.b), _key(nominal.a), _key(m_sos), int(m_delay),
                                      _key(controller.b), _key(controller.a), int(m), w)
    half = 8
    dw = w[1] - w[0]
    han = np.hanning(int(n_psd))
    kern = np.abs(np.exp(-1j * np.outer(np.arange(-half, half + 1) * dw, np.arange(int(n_psd)))) @ han) ** 2
    row5 = np.zeros(n_w)
    row5[:2 * half + 1] = kern / kern.sum()
    if 2 * half + 1 + n_tones > n_w:
        raise ConfigError("algorithm anbdo", "alpha_psd_n", f"a window of at least {n_tones} samples")
    return np.ascontiguousarray(np.stack([w + 0j, zi, zi ** m, delta, base, row5 + 0j, np.zeros(n_w) + 0j])), half


@functools.lru_cache(maxsize=64)
def _alpha_table_cached(gb, ga, fs, msos, m_delay, cb, ca, m, nq0, design, alpha_min, alpha_max,
                        s_max_db, f_lo, f_hi, df, n_w, q0_alpha=0.0):
    w = np.linspace(1e-4, np.pi, int(n_w))
    zi, delta, base = _loop_responses(gb, ga, msos, m_delay, cb, ca, m, w)
    n_a = max(2, int(round((alpha_max - alpha_min) / 0.0025)) + 1)
    alphas = np.linspace(alpha_min, alpha_max, n_a)
    freqs = np.arange(f_lo, f_hi + 0.5 * df, df)
    peak_db = np.empty((freqs.size, n_a))
    for j, f in enumerate(freqs):
        q = _single_tone_q(float(f), alphas, fs, m, nq0, design, w, q0_alpha)
        s = (1.0 - zi ** m * q) / (base + q * delta)
        peak_db[j] = 20.0 * np.log10(np.max(np.abs(s), axis=1))
    tab = np.empty(freqs.size)
    for j in range(freqs.size):
        ok = peak_db[j] <= s_max_db
        if ok.all():
            tab[j] = alpha_min
            continue
        bad = int(np.flatnonzero(~ok)[-1])      # largest alpha violating the bound
        if bad == n_a - 1:
            tab[j] = alpha_max
            continue
        p0, p1 = peak_db[j, bad], peak_db[j, bad + 1]   # p0 > s_max >= p1: interpolate
        fr = (p0 - s_max_db) / (p0 - p1) if p0 != p1 else 1.0
        tab[j] = alphas[bad] + fr * (alphas[bad + 1] - alphas[bad])
    return float(freqs[0]), float(df), np.ascontiguousarray(tab), peak_db, alphas


def alpha_table(nominal: DiscreteTF, controller: DiscreteTF, m_sos: np.ndarray, m_delay: int, *, m: int = 2,
                q0_blocks: int = 1, design: str = "multi", alpha_min: float = 0.88, alpha_max: float = 0.93,
                s_max_db: float = 4.0, f_lo: float, f_hi: float, df: float = 0.5,
                n_w: int = 4000, q0_alpha: float = 0.0) -> tuple[float, float, np.ndarray]:
    """Per-tone damping ``alpha(f)`` of the Q filter from the nominal model (build time).

    For each tone frequency ``f`` of the grid ``f_lo .. f_hi`` (the observer passes its
    projection band, the plant's ``search_band_hz`` by default) and each ``alpha`` in
    ``[alpha_min, alpha_max]`` the nominal sensitivity of Fig. 2 with the one-tone Q of
    that tone (the coefficients the observer runs, :func:`benchmark.qfilter.q_cascade`),
    ``S = (1 - z^-m Q) / (1 + G_n C + Q Delta)``, ``Delta = M G_n - z^-m`` (eq. 2 and
    Theorem 1: the ``Q Delta`` term is what the model inverse leaves), is evaluated on
    ``0 < w < pi``; ``alpha(f)`` is the smallest ``alpha`` (widest notch) whose peak
    ``|S|`` stays below ``s_max_db`` (linear interpolation between the grid alphas;
    ``alpha_max`` where no alpha meets the bound). Where ``|Delta|`` is small around ``f``
    the bound is the waterbed of ``1 - z^-m Q`` alone and a wide notch is allowed; near
    the anti-resonances of the plant (45.6 Hz and 98.5 Hz on the GIPSA benchmark)
    ``|Q Delta|`` grows with the notch width and ``alpha`` goes to ``alpha_max``.
    ``q0_alpha``: damping of the Q0 blocks (0: the tone's own). Returns ``(f0, df, table)``.
    """
    f0, step, tab, _, _ = _alpha_table_cached(
        _key(nominal.b), _key(nominal.a), float(nominal.fs), _key(m_sos), int(m_delay),
        _key(controller.b), _key(controller.a), int(m), int(q0_blocks), str(design), float(alpha_min),
        float(alpha_max), float(s_max_db), float(f_lo), float(f_hi), float(df), int(n_w), float(q0_alpha))
    return f0, step, tab.copy()


def alpha_schedule_table(breaks_hz, breaks, f_lo: float, f_hi: float, df: float) -> tuple[float, float, np.ndarray]:
    """The per-tone damping table of a given schedule: ``alpha(f)`` piecewise linear through the
    points ``(breaks_hz[i], breaks[i])`` (Hz, ascending), flat outside, sampled at
    ``f_lo, f_lo + df, ... <= f_hi`` (the grid of :func:`alpha_table`, which the kernel
    interpolates linearly: exact where every break lies on the grid). Returns ``(f0, df, table)``."""
    freqs = np.arange(f_lo, f_hi + 0.5 * df, df)
    return float(freqs[0]), float(df), np.ascontiguousarray(np.interp(freqs, np.asarray(breaks_hz, float),
                                                                      np.asarray(breaks, float)))


def regressor_conditioning(tones_hz, fs: float) -> float:
    """Smallest eigenvalue of the RLS regressor's covariance, normalised by ``E[w^2]``.

    For ``w`` made of equal-power tones at ``tones_hz``, the regressor
    ``phi = (w(k-1) + w(k-2n+1), ..., w(k-n+1) + w(k-n-1), w(k-n))`` of the mirror-symmetric
    parameters has covariance ``R_ab = sum r(lag_a - lag_b)`` with
    ``r(tau) = E[w(k) w(k-tau)] / E[w^2] = mean_i cos(omega_i tau)``. Its smallest eigenvalue
    ``rho_min`` sets how much adaptation gain RLS needs in its least excited direction
    (about ``(1 - lambda) / rho_min``, in units of ``1 / E[w^2]``): tones close together or
    at a low frequency relative to ``fs`` make it small.
    """
    w = 2.0 * np.pi * np.asarray(tones_hz, dtype=float) / float(fs)
    n = w.size
    lags = [(i, 2 * n - i) for i in range(1, n)] + [(n,)]
    cov = np.array([[sum(np.mean(np.cos(w * (a - b))) for a in la for b in lb) for lb in lags] for la in lags])
    return float(np.linalg.eigvalsh(cov)[0])


F_MAX_MARGIN = 10.0
"""The covariance bound is at least this times the gain RLS needs (see ``ANBDOBase.build``)."""
ALPHA_TABLE_ROWS = 140
"""Rows of the per-tone damping table over the projection band by default (0.5 Hz steps on the
active suspension's 40-110 Hz; 50 Hz steps on the HDD's 60-7020 Hz)."""


def _default_init_hz(n: int, lo: float, hi: float) -> tuple[float, ...]:
    """``n`` initial tones at the centres of ``n`` equal parts of ``[lo, hi]`` (Hz)."""
    step = (hi - lo) / n
    return tuple(lo + step * (i + 0.5) for i in range(n))


# ----------------------------------------------------------------------------------------------
class ANBDOBase(KernelAlgorithm):
    """Adaptive NBDO; subclasses fix the Q design (``design``) and its defaults."""

    design = "multi"
    defaults: dict[str, Any] = {
        "n": 1,                    # number of tones
        "m": 2,                    # delay compensated by Q (plant delay of the inverse)
        "alpha": 0.93,             # Q-filter damping (shared by the tones)
        # per-tone damping alpha_i = alpha(f_i) from a table built from the nominal model
        # (see alpha_table): in [alpha_min, alpha_max], the smallest alpha keeping the peak
        # nominal sensitivity below alpha_s_max_db. 0 means "= alpha"; alpha_min =
        # alpha_max (the default) is the shared-alpha filter.
        "alpha_min": 0.0,
        "alpha_max": 0.0,
        "alpha_s_max_db": 4.0,
        "alpha_table_df_hz": 0.0,  # table step (0: the projection band's width / 140, 0.5 Hz on GIPSA)
        # a damping schedule alpha(f) given instead of the table built from the model: piecewise
        # linear through (alpha_breaks_hz[i], alpha_breaks[i]), flat outside (empty: none)
        "alpha_breaks_hz": (),
        "alpha_breaks": (),
        # the table's (or schedule's) dampings only once the estimates settle (the OE stage),
        # alpha before, moving alpha_set_step per Q update (False: read at every Q update)
        "alpha_table_settled": False,
        # alpha rule: "table" (the above: one shared alpha, or the one-tone table) or "set":
        # alpha_i for the whole tone set, recomputed when a tone moves more than
        # alpha_set_tol_hz: widest notches (from alpha_set_min, steps of alpha_set_step, at most
        # alpha) with max |Q Delta / (1 + G C)| <= alpha_set_rs_max (Theorem 1: < 1) and the
        # peak nominal |S| <= alpha_set_s_max_db over 0 < w < pi
        "alpha_rule": "table",
        "alpha_set_min": 0.88,
        "alpha_set_step": 0.0025,
        "alpha_set_rs_max": 0.5,
        "alpha_set_s_max_db": 6.0,
        "alpha_set_tol_hz": 0.1,
        "alpha_set_slack_db": 0.0,  # where every notch at alpha already exceeds a bound: rise allowed
        # alpha rule "psd": the same search (alpha_set_min, alpha_set_step, alpha_set_tol_hz, at
        # most alpha) from the narrowest notches, widening the tone with the least in-bin
        # attenuation while the loop stays stable with min |1 + Q Delta/(1 + G C)| >=
        # alpha_psd_margin and |S|^2 averaged over a Hann(alpha_psd_n) PSD window <= alpha_psd_db
        "alpha_psd_db": 5.0,
        "alpha_psd_margin": 0.3,
        "alpha_psd_n": 512,
        "alpha_psd_unc": 0.0,      # relative uncertainty of G the margin must hold for
        "alpha_scale": 1.0,        # every damping Q is built with times this (margin runs)
        "q0_blocks": 1,            # Q0 blocks (multi-Q)
        "q0_alpha": 0.0,           # damping of the Q0 blocks (multi-Q; 0: the tones' own)
        "q_gain": 1.0,             # static gain ahead of Q
        "q_update": 1,             # recompute Q every q_update samples
        "paa": "two-stage",        # 'rls', 'oe', 'two-stage'
        "adapt": True,             # False: Q fixed at init_hz
        "init_hz": (),             # initial tones (empty: spread over the plant's band_hz)
        "band_lo_hz": 0.0,         # projection band of the estimates (0: the plant's search_band_hz)
        "band_hi_hz": 0.0,
        "lambda0": 0.93,           # rule (i): start value after detection
        "lambda_low": 0.92,        # rule (ii): value after a restart
        "lambda_bar": 0.9995,      # steady-state value (rule iii: < 1)
        "lambda_rate": 0.99,
        "lambda_oe": 1.0,          # lambda at the start of the OE stage (1: continue)
        "alpha_paa_start": 0.8,    # OE-PAA alpha rises from start to end
        "alpha_paa_end": 0.99,
        "alpha_paa_rate": 0.995,
        "compensator_rate": 0.0,   # OE compensator theta_c -> theta_hat per sample (0: fixed)
        "f0_rls": 1000.0,            # initial gains, in units of 1 / E[w^2]
        "f0_oe": 0.1,
        "f_max": 1e6,              # bound on diag(F) (raised when the regressor needs more, build)
        "prefilter_lo_hz": 0.0,    # band-pass on the adaptation signal (0: the plant's band_hz;
        "prefilter_hi_hz": 0.0,    # order 0: off)
        "prefilter_order": 3,
        "detect": True,            # False: on from the end of warm-up
        "thr_on_db": 10.0,         # detection: fast energy above the noise floor
        "thr_off_db": 5.0,         # removal
        "tau_fast_s": 0.05,
        "tau_floor_s": 1.0,
        "tau_err_s": 0.02,
        "warm_s": 0.25,
        "off_hold_s": 0.1,
        "gate_delay_s": 0.02,      # gate opens this long after detection ...
        "gate_ramp_s": 0.05,       # ... over this ramp
        "rls_min_s": 0.1,          # two-stage switching
        "rls_max_s": 1.5,
        "switch_thr": 0.5,         # ... when E[e^2]/E[w^2] < switch_thr
        "switch_tol_hz": 0.3,      # ... and the tones moved less than this (vs a 50 ms mean)
        "restart_thr": 0.3,        # restart when E[e^2]/E[w^2] > restart_thr ...
        "restart_jump": 4.0,       # ... and E[e^2] jumped above restart_jump x its slow mean
        "tau_slow_s": 0.05,        # mean of the tones for the switch test
        "tau_jump_s": 0.5,         # slow error reference of the restart test
        "holdoff_s": 0.2,
        # rule (iii), continuously moving tones: when the estimates drift faster than
        # track_on_hz_s for track_on_s (after holdoff), stay in RLS with lambda_track;
        # back to lambda_bar (and the OE switch) after track_off_s below track_off_hz_s
        "lambda_track": 0.98,
        "track_on_hz_s": 1.5,
        "track_off_hz_s": 0.75,
        "track_on_s": 0.15,        # 0: rule (iii) off
        "track_off_s": 0.3,
        "tau_vel_s": 0.05,         # EMA of the drift rate (on test)
        "tau_vel_off_s": 0.25,     # slower EMA of the drift rate (off test: noise averages out)
        "track_lead_s": 0.07,      # Q built at f_hat + lead * drift while tracking (lag of RLS and Q)
        "persist_s": 0.1,          # OE: restart after a ratio > restart_thr this long (0: off)
        "inverse": "hinf",         # 'hinf' (benchmark.inverse) or 'ls'
        "inverse_file": "",        # optional .mat with numINVP/denINVP
        "inverse_dc_leak": 0.01,   # poles of a file inverse at z ~ 1 moved to 1 - leak
        "inverse_lo_hz": 0.0,      # band where M G_n ~ z^-m is sought (0: the plant's band_hz
        "inverse_hi_hz": 0.0,      # for 'hinf', the projection band for 'ls')
    }


    # Meaning, unit and accepted range of every parameter (refused up front when out of
    # range; ``python -m benchmark list --params anbdo-multiq`` prints this table).
    parameter_docs = {
        "n": Param("number of tones identified and rejected", "", 1, 6),
        "m": Param("delay compensated by Q (M G ~ z^-m)", "samples", 1, 10),
        "alpha": Param("Q-filter damping shared by the tones (notch width: smaller is wider)", "", 0.0, 1.0,
                       open_low=True, open_high=True),
        "alpha_min": Param("per-tone damping table, lower end (0: = alpha)", "", 0.0, 1.0, open_high=True),
        "alpha_max": Param("per-tone damping table, upper end (0: = alpha)", "", 0.0, 1.0, open_high=True),
        "alpha_s_max_db": Param("per-tone table: largest nominal sensitivity peak allowed", "dB", 0.0, 20.0,
                                open_low=True),
        "alpha_table_df_hz": Param("per-tone table: frequency step (a table of about 140 rows over the "
                                   "projection band by default)", "Hz", 0.05, None,
                                   zero_means="the projection band's width / 140"),
        "alpha_breaks_hz": Param("per-tone damping schedule alpha(f) given point by point: its frequencies, "
                                 "ascending (empty: none; sampled on the table's grid)", "Hz", 0.0, None,
                                 open_low=True),
        "alpha_breaks": Param("per-tone damping schedule: alpha at each of alpha_breaks_hz (linear between, "
                              "flat outside)", "", 0.0, 1.0, open_low=True, open_high=True),
        "alpha_table_settled": Param("per-tone table or schedule: its dampings only once the estimates settle "
                                     "(the OE stage), alpha before, alpha_set_step per Q update between"),
        "alpha_rule": Param("per-tone damping: 'table' (shared alpha, the one-tone table or the schedule "
                            "alpha_breaks), 'set' (chosen for the whole tone set against Theorem 1) or 'psd' (for the whole "
                            "set, against the window-averaged |S| and the Nyquist margin)",
                            choices=("table", "set", "psd")),
        "alpha_set_min": Param("alpha rule 'set': widest notch tried", "", 0.0, 1.0, open_low=True,
                               open_high=True),
        "alpha_set_step": Param("alpha rule 'set': alpha step of the search (and of every move of a "
                                "damping per Q update: rules 'set', 'psd', alpha_table_settled)", "", 0.0, 0.1,
                                open_low=True),
        "alpha_set_rs_max": Param("alpha rule 'set': bound on max |Q Delta / (1 + G C)| (Theorem 1: < 1)",
                                  "", 0.0, 1.0, open_low=True),
        "alpha_set_s_max_db": Param("alpha rule 'set': largest nominal sensitivity peak", "dB", 0.0, 20.0,
                                    open_low=True),
        "alpha_set_slack_db": Param("alpha rule 'set': where the narrowest notches already exceed a bound, "
                                    "how much wider ones may raise that peak", "dB", 0.0, 20.0),
        "alpha_set_tol_hz": Param("alpha rule 'set': recomputed when a tone moved more than this", "Hz",
                                  0.0, None),
        "alpha_psd_db": Param("alpha rule 'psd': largest nominal |S|^2 averaged over the PSD window", "dB",
                              0.0, 20.0, open_low=True),
        "alpha_psd_margin": Param("alpha rule 'psd': least distance min |1 + Q Delta / (1 + G C)| of the "
                                  "nominal loop to instability", "", 0.0, 1.0),
        "alpha_psd_n": Param("alpha rule 'psd': length of the Hann window |S|^2 is averaged over (the "
                             "PSD resolution fs / n)", "samples", 16, 65536),
        "alpha_psd_unc": Param("alpha rule 'psd': the margin holds for every true G = G_n (1 + d), "
                               "|d| <= this (relative uncertainty of the model)", "", 0.0, 10.0),
        "alpha_scale": Param("every damping Q is built with is this times the one chosen (robustness "
                             "of a choice; 1: as chosen)", "", 0.9, 1.1),
        "q0_blocks": Param("Q0 blocks cascaded after Q1^m (multi-Q only)", "", 0, 4),
        "q0_alpha": Param("damping of the Q0 blocks, shared by the tones (0: each tone's own; near 1: a "
                          "narrow Q0 behind wide Q1 notches)", "", 0.0, 1.0, open_high=True),
        "q_gain": Param("static gain ahead of Q", "", 0.0, 1e9, open_low=True),
        "q_update": Param("recompute Q every q_update samples", "samples", 1, 1000),
        "paa": Param("adaptation: RLS, output-error, or RLS then OE", choices=("rls", "oe", "two-stage")),
        "adapt": Param("adapt the frequencies (false: Q fixed at init_hz)"),
        "init_hz": Param("initial tone frequencies (empty: spread over the plant's band)", "Hz", 0.0, None,
                         open_low=True),
        "band_lo_hz": Param("projection band of the estimates, low edge (0: the plant's search band)", "Hz",
                            0.0, None),
        "band_hi_hz": Param("projection band of the estimates, high edge (0: the plant's search band)", "Hz",
                            0.0, None),
        "lambda0": Param("forgetting factor after detection, rule (i)", "", 0.0, 1.0, open_low=True),
        "lambda_low": Param("forgetting factor after a restart, rule (ii)", "", 0.0, 1.0, open_low=True),
        "lambda_bar": Param("steady-state forgetting factor", "", 0.0, 1.0, open_low=True),
        "lambda_rate": Param("lambda(k) = bar - rate (bar - lambda(k-1))", "", 0.0, 1.0, open_low=True),
        "lambda_oe": Param("forgetting factor at the start of the OE stage (1: continue)", "", 0.0, 1.0,
                           open_low=True),
        "alpha_paa_start": Param("OE-PAA compensator alpha at its start", "", 0.0, 1.0, open_low=True),
        "alpha_paa_end": Param("OE-PAA compensator alpha at the end", "", 0.0, 1.0, open_low=True),
        "alpha_paa_rate": Param("OE alpha(k) = end - rate (end - alpha(k-1))", "", 0.0, 1.0, open_low=True),
        "compensator_rate": Param("OE fixed compensator follows the estimate at this rate (0: fixed)",
                                  "1/sample", 0.0, 1.0),
        "f0_rls": Param("initial RLS gain, in units of 1 / E[w^2]", "", 0.0, 1e12, open_low=True),
        "f0_oe": Param("initial OE gain, in units of 1 / E[w^2]", "", 0.0, 1e12, open_low=True),
        "f_max": Param("bound on the gain matrix diagonal (raised at build when the regressor needs it)", "",
                       0.0, 1e15, open_low=True),
        "prefilter_lo_hz": Param("band-pass on the adaptation signal, low edge (0: the plant's band)", "Hz",
                                 0.0, None),
        "prefilter_hi_hz": Param("band-pass on the adaptation signal, high edge (0: the plant's band)", "Hz",
                                 0.0, None),
        "prefilter_order": Param("Butterworth order of that band-pass (0: off; above 12 its sections "
                                 "lose the band to rounding)", "", 0, 12),
        "detect": Param("detect onset and removal (false: on from the end of warm-up)"),
        "thr_on_db": Param("detection: fast energy of w above the noise floor by", "dB", 0.0, 60.0, open_low=True),
        "thr_off_db": Param("removal: fast energy of w below the floor plus", "dB", 0.0, 60.0, open_low=True),
        "tau_fast_s": Param("time constant of the detection energy", "s", 0.0, 60.0, open_low=True),
        "tau_floor_s": Param("time constant of the noise-floor estimate", "s", 0.0, 600.0, open_low=True),
        "tau_err_s": Param("time constant of the prediction-error monitor", "s", 0.0, 60.0, open_low=True),
        "warm_s": Param("warm-up before detection may start", "s", 0.0, 60.0),
        "off_hold_s": Param("time below the removal threshold before removal", "s", 0.0, 60.0, open_low=True),
        "gate_delay_s": Param("delay from detection to opening the gate of Q", "s", 0.0, 10.0),
        "gate_ramp_s": Param("ramp of that gate from 0 to 1", "s", 0.0, 10.0, open_low=True),
        "rls_min_s": Param("two-stage: least time in RLS before the OE switch", "s", 0.0, 60.0),
        "rls_max_s": Param("two-stage: most time in RLS before a forced switch", "s", 0.0, 60.0, open_low=True),
        "switch_thr": Param("switch to OE when E[e^2]/E[w^2] is below this ...", "", 0.0, 10.0, open_low=True),
        "switch_tol_hz": Param("... and the tones moved less than this against their slow mean", "Hz", 0.0,
                               100.0, open_low=True),
        "restart_thr": Param("restart RLS when E[e^2]/E[w^2] exceeds this ...", "", 0.0, 10.0, open_low=True),
        "restart_jump": Param("... and E[e^2] jumped above this many times its slow mean", "", 1.0, 1e6),
        "tau_slow_s": Param("time constant of the tones' slow mean (switch test)", "s", 0.0, 60.0, open_low=True),
        "tau_jump_s": Param("time constant of the slow error reference (restart test)", "s", 0.0, 60.0,
                            open_low=True),
        "holdoff_s": Param("time after a (re)start before the restart test", "s", 0.0, 60.0),
        "lambda_track": Param("forgetting factor while the tones move continuously, rule (iii)", "", 0.0, 1.0,
                              open_low=True),
        "track_on_hz_s": Param("tracking on: estimates drift faster than", "Hz/s", 0.0, 1e4, open_low=True),
        "track_off_hz_s": Param("tracking off: drift slower than", "Hz/s", 0.0, 1e4, open_low=True),
        "track_on_s": Param("... for this long (0: rule (iii) off)", "s", 0.0, 60.0),
        "track_off_s": Param("... for this long", "s", 0.0, 60.0, open_low=True),
        "tau_vel_s": Param("time constant of the drift rate (tracking-on test)", "s", 0.0, 60.0, open_low=True),
        "tau_vel_off_s": Param("time constant of the slower drift rate (tracking-off test)", "s", 0.0, 60.0,
                               open_low=True),
        "track_lead_s": Param("while tracking, Q is built at f_hat + lead * drift", "s", 0.0, 1.0),
        "persist_s": Param("OE: restart after the error ratio stays above restart_thr this long (0: off)", "s",
                           0.0, 60.0),
        "inverse": Param("nominal inverse: eq. 7 H-infinity design, or least-squares FIR",
                         choices=("hinf", "ls")),
        "inverse_file": Param("a published inverse (.mat with numINVP/denINVP) instead of the design"),
        "inverse_dc_leak": Param("poles of a file inverse at z ~ 1 moved to 1 - leak", "", 0.0, 0.5,
                                 open_low=True),
        "inverse_lo_hz": Param("band of the nominal inverse's match M G_n ~ z^-m, low edge (0: the plant's "
                               "band for 'hinf', the projection band for 'ls')", "Hz", 0.0, None),
        "inverse_hi_hz": Param("band of the nominal inverse's match, high edge (0: as inverse_lo_hz)", "Hz",
                               0.0, None),
    }

    requires_nominal = True

    # Defaults that depend on the number of tones: a parameter not given explicitly
    # takes its value from here (narrower Q passbands and a sharper prefilter for more
    # tones, whose closer notches need a more robust loop and a less biased RLS start).
    # n = 1..3 are tuned on the GIPSA levels; n = 4..6 are the project's choice, not
    # tuned on a benchmark: the n = 3 settings with Q narrowed further as tones get
    # closer (checked on a synthetic plant, tests/test_anbdo.py).
    n_defaults: dict[int, dict[str, Any]] = {
        1: {},
        2: {"alpha": 0.96, "prefilter_order": 8, "lambda_bar": 0.999, "f0_oe": 1000.0,
            "alpha_paa_start": 0.9},
        3: {"alpha": 0.97, "prefilter_order": 8, "lambda_bar": 0.999, "f0_oe": 1000.0,
            "alpha_paa_start": 0.9},
        4: {"alpha": 0.975, "prefilter_order": 8, "lambda_bar": 0.999, "f0_oe": 1000.0,
            "alpha_paa_start": 0.9},
        5: {"alpha": 0.98, "prefilter_order": 8, "lambda_bar": 0.999, "f0_oe": 1000.0,
            "alpha_paa_start": 0.9},
        6: {"alpha": 0.98, "prefilter_order": 8, "lambda_bar": 0.999, "f0_oe": 1000.0,
            "alpha_paa_start": 0.9},
    }
    max_tones = 6
    """Largest ``n`` accepted (the kernel's root map is general, ``n_defaults`` stop here)."""

    def __init__(self, **params: Any):
        super().__init__(**params)
        self._requested = dict(self.params)     # before build() records what it resolved

    def derived_defaults(self, params: dict[str, Any]) -> dict[str, Any]:
        """The n-dependent defaults (``n_defaults``) of the parameters not given."""
        return dict(self.n_defaults.get(int(params["n"]), {}))

    def validate(self) -> None:
        super().validate()
        p = self.params
        where = f"algorithm {self.name}"
        if not (isinstance(p["n"], int) and 1 <= p["n"] <= self.max_tones):
            raise ConfigError(where, "n", f"1 to {self.max_tones} tones, got {p['n']}")
        lo, hi = self.alpha_range()
        if lo > hi:
            raise ConfigError(where, "alpha_min", f"alpha_min <= alpha_max, got {lo} > {hi}")
        if self.design != "multi" and p["q0_blocks"] != 0:
            raise ConfigError(where, "q0_blocks", f"0 (only the multi-Q design has Q0 blocks), got {p['q0_blocks']}")
        if p["q0_alpha"] and (self.design != "multi" or p["q0_blocks"] == 0):
            raise ConfigError(where, "q0_alpha", f"0 without Q0 blocks (multi-Q with q0_blocks >= 1), got "
                              f"{p['q0_alpha']}")
        if not p["q0_alpha"] * p["alpha_scale"] < 1.0:
            raise ConfigError(where, "q0_alpha", f"q0_alpha * alpha_scale < 1 (a stable Q0), got "
                              f"{p['q0_alpha']} * {p['alpha_scale']}")
        if p["alpha_breaks_hz"] or p["alpha_breaks"]:
            fb, ab = p["alpha_breaks_hz"], p["alpha_breaks"]
            if len(fb) != len(ab):
                raise ConfigError(where, "alpha_breaks", f"one damping per frequency of alpha_breaks_hz "
                                  f"({len(fb)}), got {len(ab)}")
            if any(b <= a for a, b in zip(fb, fb[1:])):
                raise ConfigError(where, "alpha_breaks_hz", f"ascending frequencies, got {fb}")
            if lo < hi or p["alpha_rule"] != "table" or self.design == "fir":
                raise ConfigError(where, "alpha_breaks", "a schedule only in place of the one-tone table "
                                  "(alpha_rule 'table', alpha_min = alpha_max, a Q with damping)")
        if p["alpha_table_settled"] and (p["alpha_rule"] != "table" or self.design == "fir"
                                         or not (p["alpha_breaks_hz"] or lo < hi)):
            raise ConfigError(where, "alpha_table_settled", "a per-tone table or schedule under the rule 'table' "
                              "(alpha_min < alpha_max or alpha_breaks_hz)")
        if p["init_hz"] and len(p["init_hz"]) != p["n"]:
            raise ConfigError(where, "init_hz", f"{p['n']} frequencies, got {len(p['init_hz'])}")
        for lo_key, hi_key in (("band_lo_hz", "band_hi_hz"), ("prefilter_lo_hz", "prefilter_hi_hz"),
                               ("inverse_lo_hz", "inverse_hi_hz")):
            if p[lo_key] > 0.0 and p[hi_key] > 0.0 and not p[lo_key] < p[hi_key]:
                raise ConfigError(where, lo_key, f"{lo_key} < {hi_key}, got {p[lo_key]} >= {p[hi_key]}")

    def alpha_range(self) -> tuple[float, float]:
        """``(alpha_min, alpha_max)`` of the per-tone damping (0 stands for ``alpha``)."""
        p = self.params
        return (float(p["alpha_min"] or p["alpha"]), float(p["alpha_max"] or p["alpha"]))

    # ------------------------------------------------------------------------------------------
    def plant_bands(self, context: LoopContext) -> dict[str, Any]:
        """The band-dependent parameters in use on the plant of ``context``.

        Each of ``prefilter_lo_hz``/``prefilter_hi_hz`` (default: the plant's ``band_hz``),
        ``band_lo_hz``/``band_hi_hz`` (the projection interval, default: the plant's
        ``search_band_hz``), ``alpha_table_df_hz`` (default: the projection band's width over
        :data:`ALPHA_TABLE_ROWS`) and ``init_hz`` (default: the centres of ``n`` equal parts of
        ``band_hz``) is the value requested when it was given (nonzero), else the plant's.
        """
        req = self._requested
        where = f"algorithm {self.name}"
        band = tuple(float(v) for v in context.band_hz)
        if not 0.0 < band[0] < band[1] < 0.5 * context.fs:
            raise ConfigError(where, "band_hz", f"a disturbance band 0 < lo < hi < fs/2 from plant "
                                                f"{context.plant or '?'}, got {band}")
        search = tuple(float(v) for v in context.search_band_hz)
        if not 0.0 < search[0] < search[1]:
            search = band

        def pick(key, plant_value):
            return float(req[key]) if req[key] > 0.0 else plant_value

        out = {"prefilter_lo_hz": pick("prefilter_lo_hz", band[0]),
               "prefilter_hi_hz": pick("prefilter_hi_hz", band[1]),
               "band_lo_hz": pick("band_lo_hz", search[0]),
               "band_hi_hz": pick("band_hi_hz", search[1]),
               "init_hz": tuple(req["init_hz"]) or _default_init_hz(int(req["n"]), *band)}
        inverse_band = band if req["inverse"] == "hinf" else (out["band_lo_hz"], out["band_hi_hz"])
        out["inverse_lo_hz"] = pick("inverse_lo_hz", inverse_band[0])
        out["inverse_hi_hz"] = pick("inverse_hi_hz", inverse_band[1])
        out["alpha_table_df_hz"] = pick("alpha_table_df_hz", (out["band_hi_hz"] - out["band_lo_hz"]) / ALPHA_TABLE_ROWS)
        for lo_key, hi_key in (("band_lo_hz", "band_hi_hz"), ("prefilter_lo_hz", "prefilter_hi_hz"),
                               ("inverse_lo_hz", "inverse_hi_hz")):
            if not out[lo_key] < out[hi_key] < 0.5 * context.fs:
                raise ConfigError(where, lo_key, f"{lo_key} < {hi_key} < fs/2 on plant {context.plant or '?'}, "
                                                 f"got {out[lo_key]}, {out[hi_key]}")
        return out

    def covariance_bound(self, context: LoopContext) -> float:
        """The bound on the diagonal of the adaptation gain ``F`` (times ``1 / E[w^2]``).

        ``f_max`` as requested, raised when needed to ``F_MAX_MARGIN (1 - lambda_min) /
        rho_min``: ten times the gain RLS needs with its fastest forgetting factor
        (``lambda_min = min(lambda0, lambda_low)``) in the least excited direction of the
        regressor for ``n`` tones at the initial frequencies (:func:`regressor_conditioning`).
        The bound only stops the covariance winding up without excitation; at a high
        sampling rate relative to the band (three tones on the 2.5 kHz test stage:
        ``rho_min ~ 3e-10``) the default 1e6 would also stop RLS converging. On the GIPSA
        benchmark (n <= 3) the requested 1e6 is the larger.
        """
        req = self._requested
        rho = max(regressor_conditioning(self.params["init_hz"], context.fs), 1e-16)
        lam_min = min(float(req["lambda0"]), float(req["lambda_low"]))
        return max(float(req["f_max"]), F_MAX_MARGIN * (1.0 - lam_min) / rho)

    def build(self, context: LoopContext):
        """Design the observer for the loop of ``context`` and return ``(anbdo_step, state)``.

        The band-dependent parameters are resolved from the plant (:meth:`plant_bands`) and
        written into ``params``, so the recorded parameters are the ones used.
        """
        self.params.update(self.plant_bands(context))
        self.params["f_max"] = self.covariance_bound(context)
        p = self.params
        fs = float(context.fs)
        n, m = int(p["n"]), int(p["m"])
        nom = context.nominal
        if nom is None:
            raise ConfigError(f"algorithm {self.name}", "nominal model",
                              f"a nominal model of the control path (plant {context.plant or '?'} gives none)")
        band = tuple(float(v) for v in context.band_hz)
        # the H-infinity inverse matches over the disturbance band by default (its weights
        # derive from it); the least-squares one over the projection band, where a tone may go
        inverse_band = (float(p["inverse_lo_hz"]), float(p["inverse_hi_hz"]))
        m_sos, m_delay, self.inverse_origin = nominal_inverse(nom, m, p["inverse"], p["inverse_file"],
                                                              p["inverse_dc_leak"], band_hz=inverse_band)
        m_sos_raw = m_sos
        m_sos = K.with_delay(m_sos, m_delay)
        g_sos = K.with_delay(nom.sos, nom.delay - 1)        # u(k-1) is the input
        dm_sos = K.delay_rows(m - 1)                         # u(k-1) -> u(k-m)
        ctrl = context.controller
        ta_sos = None if ctrl.is_zero else _loop_path_sos(_key(nom.b), _key(nom.a), _key(ctrl.b), _key(ctrl.a))
        bp_sos = _prefilter_sos(float(p["prefilter_lo_hz"]), float(p["prefilter_hi_hz"]),
                                int(p["prefilter_order"]), fs)
        x0 = np.sort(2.0 * np.cos(2.0 * np.pi * np.asarray(p["init_hz"], float) / fs))[::-1].copy()
        theta0 = np.zeros(n)
        K.theta_from_x(x0, n, theta0, np.zeros(2 * (2 * n + 1)))
        design = K.DESIGNS[self.design]
        nq0 = (int(p["q0_blocks"]) if self.design == "multi" else
               int(p.get("fir_nyquist_zeros", 0)) if self.design == "fir" else 0)
        nblk = m + nq0 if self.design == "multi" else 1
        q0_alpha = float(p["q0_alpha"]) * float(p["alpha_scale"]) if self.design == "multi" else 0.0
        self._frozen_loop = (nom, ctrl, m_sos_raw, int(m_delay), m, nq0, float(p["q_gain"]), fs, q0_alpha)

        def samples(key):
            return max(1, int(round(p[key] * fs)))

        def ema(tau_key):
            return 1.0 - math.exp(-1.0 / (p[tau_key] * fs))

        P = np.zeros(K.NP_FLOAT)
        P[K.P_QGAIN] = p["q_gain"]
        P[K.P_X_LO] = 2.0 * math.cos(2.0 * math.pi * p["band_hi_hz"] / fs)
        P[K.P_X_HI] = 2.0 * math.cos(2.0 * math.pi * p["band_lo_hz"] / fs)
        P[K.P_LAMBDA0] = p["lambda0"]
        P[K.P_LAMBDA_LOW] = p["lambda_low"]
        P[K.P_LAMBDA_BAR] = p["lambda_bar"]
        P[K.P_LAMBDA_RATE] = p["lambda_rate"]
        P[K.P_ALPHA_PAA0] = p["alpha_paa_start"]
        P[K.P_ALPHA_PAA1] = p["alpha_paa_end"]
        P[K.P_ALPHA_RATE] = p["alpha_paa_rate"]
        P[K.P_F0_RLS] = p["f0_rls"]
        P[K.P_F0_OE] = p["f0_oe"]
        P[K.P_F_MAX] = p["f_max"]
        P[K.P_C_FAST] = ema("tau_fast_s")
        P[K.P_C_FLOOR] = ema("tau_floor_s")
        P[K.P_C_ERR] = ema("tau_err_s")
        P[K.P_THR_ON] = 10.0 ** (p["thr_on_db"] / 10.0)
        P[K.P_THR_OFF] = 10.0 ** (p["thr_off_db"] / 10.0)
        P[K.P_SWITCH_THR] = p["switch_thr"]
        P[K.P_RESTART_THR] = p["restart_thr"]
        P[K.P_GATE_STEP] = 1.0 / samples("gate_ramp_s")
        P[K.P_FS] = fs
        P[K.P_C_SLOW] = ema("tau_slow_s")
        # switch_tol_hz as a tolerance on x = 2 cos(w) at the centre of the plant's band
        w_mid = 2.0 * math.pi * (0.5 * (band[0] + band[1])) / fs
        P[K.P_X_TOL] = 2.0 * math.sin(w_mid) * 2.0 * math.pi * p["switch_tol_hz"] / fs
        P[K.P_JUMP] = p["restart_jump"]
        P[K.P_C_COMP] = p["compensator_rate"]
        P[K.P_LAMBDA_OE] = p["lambda_oe"]
        P[K.P_C_JREF] = ema("tau_jump_s")
        P[K.P_LAMBDA_TRACK] = p["lambda_track"]
        P[K.P_VEL_ON] = p["track_on_hz_s"]
        P[K.P_VEL_OFF] = p["track_off_hz_s"]
        P[K.P_C_VEL] = ema("tau_vel_s")
        P[K.P_LEAD] = p["track_lead_s"]
        P[K.P_C_VEL_OFF] = ema("tau_vel_off_s")
        PI = np.zeros(K.NP_INT, np.int64)
        PI[K.PI_N] = n
        PI[K.PI_M] = m
        PI[K.PI_DESIGN] = design
        PI[K.PI_NBLK] = nblk
        PI[K.PI_Q0] = nq0
        PI[K.PI_PAA] = K.PAAS[p["paa"]]
        PI[K.PI_ADAPT] = int(bool(p["adapt"]))
        PI[K.PI_WARM] = samples("warm_s")
        PI[K.PI_OFF_HOLD] = samples("off_hold_s")
        PI[K.PI_GATE_DELAY] = int(round(p["gate_delay_s"] * fs))
        PI[K.PI_RLS_MIN] = samples("rls_min_s")
        PI[K.PI_RLS_MAX] = samples("rls_max_s")
        PI[K.PI_HOLDOFF] = samples("holdoff_s")
        PI[K.PI_Q_UPDATE] = int(p["q_update"])
        PI[K.PI_DETECT] = int(bool(p["detect"]))
        PI[K.PI_NLOG] = int(context.n_log)
        PI[K.PI_LOG_INTERVAL] = int(context.log_interval)
        PI[K.PI_TRACK_ON] = int(round(p["track_on_s"] * fs))
        PI[K.PI_TRACK_OFF] = samples("track_off_s")
        PI[K.PI_PERSIST] = int(round(p["persist_s"] * fs))
        a_lo, a_hi = self.alpha_range()
        atab = None
        self.alpha_table = None
        if p["alpha_breaks_hz"]:
            f0, df, atab = alpha_schedule_table(p["alpha_breaks_hz"], p["alpha_breaks"], float(p["band_lo_hz"]),
                                                float(p["band_hi_hz"]), float(p["alpha_table_df_hz"]))
        elif a_lo < a_hi and self.design != "fir":
            f0, df, atab = alpha_table(nom, ctrl, m_sos_raw, m_delay, m=m, q0_blocks=nq0, design=self.design,
                                       alpha_min=a_lo, alpha_max=a_hi, s_max_db=float(p["alpha_s_max_db"]),
                                       f_lo=float(p["band_lo_hz"]), f_hi=float(p["band_hi_hz"]),
                                       df=float(p["alpha_table_df_hz"]), q0_alpha=q0_alpha)
        if atab is not None:
            P[K.P_ATAB_F0] = f0
            P[K.P_ATAB_DF] = df
            PI[K.PI_ATAB] = atab.size
            self.alpha_table = (f0 + df * np.arange(atab.size), atab.copy())
        PI[K.PI_ATAB_SETTLED] = int(bool(p["alpha_table_settled"]))
        P[K.P_SET_DA] = p["alpha_set_step"]
        set_resp = None
        P[K.P_ALPHA_SCALE] = p["alpha_scale"]
        P[K.P_ALPHA_Q] = p["alpha"] * p["alpha_scale"]
        P[K.P_Q0_ALPHA] = q0_alpha
        if p["alpha_rule"] in ("set", "psd"):
            if self.design == "fir":
                raise ConfigError(f"algorithm {self.name}", "alpha_rule", "'table' (the FIR Q has no damping)")
            if not float(p["alpha_set_min"]) <= float(p["alpha"]):
                raise ConfigError(f"algorithm {self.name}", "alpha_set_min",
                                  f"alpha_set_min <= alpha, got {p['alpha_set_min']} > {p['alpha']}")
            if p["alpha_rule"] == "psd":
                set_resp, PI[K.PI_PSD] = psd_rule_grid(nom, ctrl, m_sos_raw, m_delay, m, int(p["alpha_psd_n"]), n)
                P[K.P_PSD_SMAX] = 10.0 ** (p["alpha_psd_db"] / 10.0)
                P[K.P_PSD_MARGIN] = p["alpha_psd_margin"]
                P[K.P_PSD_UNC] = p["alpha_psd_unc"]
            else:
                set_resp = set_rule_grid(nom, ctrl, m_sos_raw, m_delay, m)
            PI[K.PI_SET] = set_resp.shape[1]
            PI[K.PI_ATAB] = 0
            atab = None
            P[K.P_SET_RS] = p["alpha_set_rs_max"]
            P[K.P_SET_SMAX] = 10.0 ** (p["alpha_set_s_max_db"] / 20.0)
            P[K.P_SET_AMIN] = p["alpha_set_min"]
            P[K.P_SET_AMAX] = p["alpha"]
            P[K.P_SET_TOL] = p["alpha_set_tol_hz"]
            P[K.P_SET_SLACK] = 10.0 ** (p["alpha_set_slack_db"] / 20.0)
        state = K.make_state(P=P, PI=PI, g_sos=g_sos, m_sos=m_sos, dm_sos=dm_sos, bp_sos=bp_sos,
                             theta0=theta0, ta_sos=ta_sos, atab=atab, set_resp=set_resp)
        return K.anbdo_step, state

    # ------------------------------------------------------------------------------------------
    def frozen_loop_responses(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z^-1, Delta, 1 + G_n C)`` on ``w`` (rad/sample) for this built instance: what
        :meth:`frozen_loop` needs besides Q, the same for every tone set and damping."""
        if getattr(self, "_frozen_loop", None) is None:
            raise ConfigError(f"algorithm {self.name}", "frozen_loop", "a built instance (reset, then kernel)")
        nom, ctrl, m_sos, m_delay, m = self._frozen_loop[:5]
        return _loop_responses(_key(nom.b), _key(nom.a), _key(m_sos), m_delay, _key(ctrl.b), _key(ctrl.a), m,
                               np.asarray(w, dtype=float))

    def frozen_loop(self, tones_hz, alphas, w: np.ndarray,
                    responses: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The loop with this observer's Q frozen at ``tones_hz`` (Hz) with dampings ``alphas``.

        After :meth:`build` (``reset`` then ``kernel``): on ``w`` (rad/sample) the sensitivity
        ``S = (1 - z^-m Q) / (1 + G_n C + Q Delta)`` from the disturbance at the output to the
        residual (Fig. 2 of the 2013 seed; ``Delta = M G_n - z^-m`` with the inverse this
        instance designed) and the return difference ``L = 1 + Q Delta / (1 + G_n C)``, whose
        encirclements of 0 count the unstable closed-loop poles (Q, Delta and the baseline loop
        are stable). The Q is the one the kernel runs (:func:`benchmark.qfilter.q_cascade`,
        this design, ``m``, the Q0 blocks, ``q_gain``); ``alphas``: one per tone or one shared
        (None: the ones this instance chooses there, :meth:`chosen_alphas`), built times
        ``alpha_scale`` as the kernel builds them (the Q0 blocks' damping is scaled too).
        Exact while the estimates hold still: :mod:`benchmark.limits` scores it on a test.
        ``responses``: :meth:`frozen_loop_responses` on ``w``, when the caller keeps them.
        """
        zi, delta, base = self.frozen_loop_responses(w) if responses is None else responses
        m, nq0, q_gain, fs, q0_alpha = self._frozen_loop[4:]
        tones = np.atleast_1d(np.asarray(tones_hz, dtype=float))
        if alphas is None:
            alphas = self.chosen_alphas(tones)
        al = np.broadcast_to(np.asarray(alphas, dtype=float), tones.shape) * float(self.params["alpha_scale"])
        w = np.asarray(w, dtype=float)
        qnum, qden, _ = qfilter.q_cascade(2.0 * np.pi * tones / fs, al, m, self.design,
                                          q0_blocks=nq0 if self.design == "multi" else 0,
                                          nyquist_zeros=nq0 if self.design == "fir" else 0, q0_alpha=q0_alpha)
        q = q_gain * qfilter.q_cascade_response(qnum, qden, w, iir=self.design != "fir")
        return (1.0 - zi ** m * q) / (base + q * delta), 1.0 + q * delta / base

    def chosen_alphas(self, tones_hz) -> np.ndarray:
        """The per-tone dampings this instance (after :meth:`build`) gives settled estimates at
        ``tones_hz`` (Hz) under the rule "table": its table read as the kernel reads it
        (:func:`~benchmark.algorithms._anbdo_kernels.alpha_lookup` on the kernel state's own
        table), else the shared ``alpha``; before ``alpha_scale``. The rules "set" and "psd"
        choose in the kernel: refused here."""
        if self.params["alpha_rule"] != "table":
            raise ConfigError(f"algorithm {self.name}", "alpha_rule",
                              "'table' for dampings chosen outside the kernel (pass alphas for 'set' / 'psd')")
        tones = np.atleast_1d(np.asarray(tones_hz, dtype=float))
        st = self._state
        size = int(st.PI[K.PI_ATAB])
        if size == 0:
            return np.full(tones.shape, float(self.params["alpha"]))
        f0, df = float(st.P[K.P_ATAB_F0]), float(st.P[K.P_ATAB_DF])
        return np.array([K.alpha_lookup(st.alpha_tab, f0, df, float(f), size) for f in tones])

    def info(self) -> dict[str, np.ndarray]:
        """Diagnostics of the last run: logs (one row every ``log_interval`` samples) and counts.

        Row ``j`` of the logs is sample ``j * log_interval``.
        """
        st = self._state
        n = int(self.params["n"])
        interval = int(st.PI[K.PI_LOG_INTERVAL])
        rows = min(-(-int(st.SI[K.SI_K]) // interval), st.log_f.shape[0])
        freq = st.log_f[:rows].copy()
        return {
            "freq_hz": freq,
            "theta": st.log_th[:rows].copy(),
            "stage": st.log_stage[:rows].copy(),     # 0 idle, 1 RLS, 2 OE
            "lambda": st.log_lam[:rows].copy(),
            "detected": st.log_det[:rows].copy(),
            "gate": st.log_gate[:rows].copy(),
            "tracking": st.log_tracking[:rows].copy(),   # rule (iii) active
            "alpha_q": (st.log_alpha_q[:rows].copy() if int(st.PI[K.PI_ATAB]) + int(st.PI[K.PI_SET]) > 0 else
                        np.full((rows, n), float(self.params["alpha"]))),  # per tone
            "drift_hz_s": st.log_drift[:rows].copy(),    # largest |d f_hat / dt|
            "log_interval": interval,
            "final_freq_hz": freq[-1].copy() if rows else np.full(n, np.nan),
            "final_theta": st.theta.copy(),
            "n_detections": float(st.SI[K.SI_N_DETECT]),
            "n_switches": float(st.SI[K.SI_N_SWITCH]),
            "n_restarts": float(st.SI[K.SI_N_RESTART]),
            "n_projections": float(st.SI[K.SI_N_PROJ]),
            "n_tracking": float(st.SI[K.SI_N_TRACK]),
            "n_alpha_choices": float(st.SI[K.SI_N_ALPHA]),  # alpha rules 'set' / 'psd'
            "max_abs_a": float(st.S[K.S_UMAX]),
        }


@register_algorithm
class ANBDOMultiQ(ANBDOBase):
    """ANBDO with the multi-Q filter ``Q1^m Q0^q0_blocks`` (Chen & Tomizuka's benchmark entry)."""

    name = "anbdo-multiq"
    summary = "adaptive narrow-band DOB, multi-Q (Q1^m Q0^q0_blocks), two-stage RLS/OE PAA"
    design = "multi"
    defaults = dict(ANBDOBase.defaults)
    # The benchmark entry keeps one Q0 block (2013 seed, section VII), with the alphas of
    # the shared n-dependent defaults. With ``q0_blocks=0`` the alphas below apply: the DA
    # of the simple-step tests is bounded by the broadband noise left in the 1.5625 Hz PSD
    # bin of each tone, not by the frequency estimate (errors < 0.01 Hz; Q frozen at the
    # true tones gives the same DA); near a tone 1 - z^-m Q1^m Q0 ~ (m + alpha^n) A/A(alpha z^-1)
    # against m A/A(alpha z^-1) without Q0, so Q0 costs ~3.5 dB of in-bin attenuation. Those
    # alphas keep the robustness term |Q (G M - z^-m)/(1 + G C)| next to the 98.5 Hz
    # anti-resonance (|G M - z^-m| ~ 1.7) as small as with Q0 for every tone set in 50-95 Hz.
    q0_free_alpha = {1: 0.955, 2: 0.97, 3: 0.975}
    # One tone with one Q0 block: per-tone damping alpha(f) in [0.88, alpha] from the
    # nominal model (alpha_table: peak nominal |S| <= 5 dB, 0.5 dB under the
    # own-model MA bound). Tones away from the 45.6 Hz
    # and 98.5 Hz anti-resonances get a wider notch (more of the broadband noise in the
    # tone's PSD bin is removed); next to them alpha stays 0.93. Not used for two or
    # three tones: the one-tone table misses the interaction of the notches (wider notches
    # next to a 95 Hz tone cost DA and raise MA above the level-2/3 bounds).
    per_tone_alpha = {1: {"alpha_min": 0.88, "alpha_s_max_db": 5.0}}

    def derived_defaults(self, params: dict[str, Any]) -> dict[str, Any]:
        out = super().derived_defaults(params)
        if int(params["q0_blocks"]) == 0 and int(params["n"]) in self.q0_free_alpha:
            out["alpha"] = self.q0_free_alpha[int(params["n"])]
        if int(params["q0_blocks"]) == 1:
            out.update(self.per_tone_alpha.get(int(params["n"]), {}))
        return out


@register_algorithm
class ANBDODirectQ(ANBDOBase):
    """ANBDO with the direct-Q (Diophantine) filter."""

    name = "anbdo-directq"
    summary = "adaptive narrow-band DOB, direct-Q design, two-stage RLS/OE PAA"
    design = "direct"
    defaults = dict(ANBDOBase.defaults, q0_blocks=0, alpha=0.98)   # 0.96 was unstable at 95 Hz
    n_defaults = {n: dict(v, alpha=0.98) for n, v in ANBDOBase.n_defaults.items() if n > 1}


@register_algorithm
class ANBDOFir(ANBDOBase):
    """ANBDO with the FIR internal-model Q (no damping: shows the waterbed)."""

    name = "anbdo-fir"
    summary = "adaptive narrow-band DOB, FIR Q (amplifies noise), two-stage RLS/OE PAA"
    design = "fir"
    # fir_nyquist_zeros: zeros of Q at z = -1 (deviation from the minimal FIR Q, whose
    # |Q| grows to about +11 dB at Nyquist: with the inverse M the loop then oscillates
    # at 400 Hz and saturates; the notch at the tones is kept exactly)
    defaults = dict(ANBDOBase.defaults, q0_blocks=0, fir_nyquist_zeros=3)
    parameter_docs = {"fir_nyquist_zeros": Param("zeros of the FIR Q at z = -1 (a low-pass Q)", "", 0, 6)}


# ----------------------------------------------------------------------------------------------
def frequency_bias_table(plant_data: str | None = None, paas=("rls", "two-stage"),
                         algorithm: str = "anbdo-multiq", tests=None, **params) -> list[dict]:
    """Estimated vs true frequency at the end of each level-1 simple-step test.

    Runs the closed loop of ``algorithm`` for every PAA in ``paas`` and returns rows
    ``{test_id, true_hz, <paa>_hz, <paa>_err_hz ...}``; the estimate is the mean over
    the last 0.5 s before the tone is switched off.
    """
    from ..registry import load_plant, make_algorithm
    from ..scenarios import disturbance, load_suite
    from ..simulate import external_output, simulate

    plant = load_plant("gipsa-active-suspension", plant_data)
    suite = load_suite("level1")
    rows = []
    for test in suite.tests:
        if test.kind != "simple_step" or (tests and test.test_id not in tests):
            continue
        p, _ = disturbance(test, plant.fs)
        y_ext = external_output(plant, p, plant.noise.sample(p.size, 0, test.test_id))
        row = {"test_id": test.test_id, "true_hz": float(test.final_tones_hz[0])}
        i1 = int(round(test.t_off * plant.fs))
        i0 = i1 - int(round(0.5 * plant.fs))
        for paa in paas:
            alg = make_algorithm(algorithm, paa=paa, **params)
            simulate(plant, alg, y_ext)
            est = float(np.mean(alg.info()["freq_hz"][i0:i1, 0]))
            row[f"{paa}_hz"] = est
            row[f"{paa}_err_hz"] = est - row["true_hz"]
        rows.append(row)
    return rows


def format_bias_table(rows: list[dict]) -> str:
    """Markdown table of :func:`frequency_bias_table` rows."""
    if not rows:
        return ""
    keys = list(rows[0])
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        out.append("| " + " | ".join(f"{r[k]:.3f}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |")
    return "\n".join(out)
