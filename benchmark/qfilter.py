"""Q-filter designs for narrow-band disturbance observers (Chen & Tomizuka).

This module implements the internal-model based Q filters of the narrow-band
disturbance observer (DOB): the FIR solution, the direct-Q (Diophantine) design
and the multi-Q (cascaded) design, together with the Q0 block, the
frequency <-> parameter maps used by the adaptation and numerically safe
cascade (second-order-section) forms.

References
----------
.. [CT13] X. Chen and M. Tomizuka, "Selective model inversion and adaptive
   disturbance observer for time-varying vibration rejection on an
   active-suspension benchmark", European Journal of Control 19(4), 2013
   (eqs. 9-22 and the Appendix).
.. [CT15] X. Chen and M. Tomizuka, "Overview and new results in disturbance
   observer based adaptive vibration rejection with application to advanced
   manufacturing", Int. J. Adapt. Control Signal Process., 2015 (eqs. 3-14, 37).

Conventions
-----------
* Frequencies ``omegas`` are normalised angular frequencies in rad/sample,
  ``omega = 2*pi*f*Ts``; a design takes ``n >= 1`` of them, each in the open
  interval ``(0, pi)``.  Repeated values are allowed (repeated notches).
* Every filter is a pair ``(b, a)`` of 1-D float arrays holding the
  coefficients in ASCENDING powers of ``z^-1``: ``b[k]`` multiplies ``z^-k``,
  so ``H(z^-1) = (b[0] + b[1] z^-1 + ...) / (a[0] + a[1] z^-1 + ...)``.  This is
  the ``scipy.signal.lfilter`` convention.
* The frequency response of ``(b, a)`` at ``omega`` is ``H`` evaluated at
  ``z^-1 = exp(-1j*omega)`` (the papers write ``Q(e^{-j omega})``).
* ``A(z^-1) = prod_i (1 - 2 cos(omega_i) z^-1 + z^-2)`` is the disturbance
  (internal-model) polynomial, degree ``2n``, mirror symmetric:
  ``1 + a_1 z^-1 + ... + a_n z^-n + ... + a_1 z^-(2n-1) + z^-2n``; the
  adaptation parameters are ``theta = [a_1, ..., a_n]``.
* ``A(alpha z^-1)`` (``damped``) replaces every ``z^-1`` by ``alpha z^-1``,
  ``alpha`` in the open interval ``(0, 1)``; its roots are the tones pulled
  radially inside the unit circle to radius ``alpha``.
* ``m`` is the delay (relative degree) compensated by the Q filter, an integer
  ``>= 0``; the disturbance-rejection ("sensitivity") factor of the DOB is
  ``S(z^-1) = 1 - z^-m Q(z^-1)`` [CT15, eq. 1].
* Cascade forms.  Expanding a high-order Q filter (e.g. ``A(alpha z^-1)^m``
  with ``alpha`` near 1) into one polynomial destroys the notch in floating
  point, so every design has a companion ``*_blocks`` function returning the
  cascade as a list of ``(b, a)`` blocks, each of order <= 2, whose product
  equals the expanded ``(b, a)``.  Denominator blocks are built per tone
  (``1 - 2 alpha cos(omega_i) z^-1 + alpha^2 z^-2``, exact); numerator blocks
  come from the roots of the (low-order) numerator of one sub filter.  The
  overall gain is carried by the first block's numerator.
  ``blocks_to_sos`` turns a cascade into a ``scipy.signal``-style ``sos``
  array (rows ``[b0 b1 b2 1 a1 a2]``) by factoring each block's roots, never
  by expanding the product, and ``freq_response_blocks`` evaluates a cascade
  as the product of the blocks' responses.

* One implementation.  The coefficients of every design come from the
  compiled routines of this module (:func:`q_coefficients`: :func:`tone_poly`,
  :func:`multi_q_numerators`, :func:`diophantine_numerator`), which are also
  what the adaptive observer's kernel
  (:mod:`benchmark.algorithms._anbdo_kernels`) runs at every Q update; the
  design functions only factor (``*_blocks``) or expand what they return.
  :func:`q_cascade` gives the Q filter in the observer's own cascade form
  (one FIR numerator per block over the per-tone sections) and
  :func:`q_cascade_response` its frequency response.
* Per-tone damping.  The multi-Q and direct-Q designs also accept one
  ``alpha_i`` per tone: ``A(alpha z^-1)`` becomes
  ``A_Q = prod(1 - 2 alpha_i cos(omega_i) z^-1 + alpha_i^2 z^-2)``.

All validation errors are ``ValueError`` with a one-line message naming the
offending argument.
"""
from __future__ import annotations

import numbers
from typing import Literal, Sequence

import numba
import numpy as np
from numpy.polynomial import chebyshev as _cheb
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, minimize_scalar

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
Filter = tuple[FloatArray, FloatArray]
Blocks = list[Filter]
Design = Literal["multi", "direct", "fir"]
OnInvalid = Literal["clip", "nan", "raise"]

__all__ = [
    "disturbance_polynomial",
    "params_from_frequencies",
    "params_to_polynomial",
    "frequencies_from_params",
    "damped",
    "fir_q",
    "fir_q_k",
    "fir_q_blocks",
    "direct_q",
    "direct_q_k",
    "direct_q_blocks",
    "direct_q_sensitivity_blocks",
    "q1_filter",
    "q1_blocks",
    "q0_filter",
    "q0_blocks",
    "multi_q",
    "multi_q_blocks",
    "sensitivity_factor",
    "sensitivity_response",
    "freq_response",
    "freq_response_blocks",
    "blocks_to_sos",
    "sos_to_blocks",
    "expand_blocks",
    "blocks_poles",
    "q_blocks_from_params",
    "q_sos_from_params",
    "notch_band",
    "peak_amplification",
    "DESIGN_CODES",
    "tone_poly",
    "damped_tone_poly",
    "q_coefficients",
    "multi_q_numerators",
    "diophantine_numerator",
    "q_work_size",
    "q_k_slice",
    "q_cascade",
    "q_cascade_response",
]


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------
def _check_omegas(omegas: ArrayLike, name: str = "omegas", closed: bool = False) -> FloatArray:
    """Return ``omegas`` as a 1-D float array after checking its range."""
    try:
        w = np.atleast_1d(np.asarray(omegas, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers") from None
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array of frequencies in rad/sample")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{name} must be finite")
    if closed:
        if np.any(w < 0.0) or np.any(w > np.pi):
            raise ValueError(f"{name} must lie in the closed interval [0, pi] rad/sample")
    elif np.any(w <= 0.0) or np.any(w >= np.pi):
        raise ValueError(f"{name} must lie in the open interval (0, pi) rad/sample, got {w.tolist()}")
    return w


def _check_alpha(alpha: float) -> float:
    """Return ``alpha`` as a float after checking ``0 < alpha < 1``."""
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real):
        raise ValueError(f"alpha must be a real number in (0, 1), got {alpha!r}")
    a = float(alpha)
    if not (0.0 < a < 1.0):
        raise ValueError(f"alpha must be in the open interval (0, 1), got {a!r}")
    return a


def _check_q0_alpha(q0_alpha: float) -> float:
    """``q0_alpha`` as a float after checking ``0 <= q0_alpha < 1`` (0: the tones' own damping)."""
    if isinstance(q0_alpha, bool) or not isinstance(q0_alpha, numbers.Real) or not 0.0 <= q0_alpha < 1.0:
        raise ValueError(f"q0_alpha must be 0 (the tones' damping) or in (0, 1), got {q0_alpha!r}")
    return float(q0_alpha)


def _check_tone_alpha(alpha, n: int):
    """``alpha`` as a float (shared) or as an array of ``n`` per-tone values, each in ``(0, 1)``."""
    if np.ndim(alpha) == 0:
        return _check_alpha(alpha)
    try:
        aq = np.asarray(alpha, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError("alpha must be a real number or one real number per tone") from None
    if aq.size != n:
        raise ValueError(f"alpha must be one number or {n} per-tone values, got {aq.size}")
    if not np.all((aq > 0.0) & (aq < 1.0)):
        raise ValueError(f"alpha must lie in the open interval (0, 1), got {aq.tolist()}")
    return aq


def _check_count(value: int, name: str) -> int:
    """Return ``value`` as an int after checking it is a non-negative integer."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


def _check_poly(p: ArrayLike, name: str, lead_nonzero: bool = False) -> FloatArray:
    """Return a coefficient array as 1-D float after basic checks."""
    try:
        c = np.atleast_1d(np.asarray(p, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real coefficients") from None
    if c.ndim != 1 or c.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D coefficient array")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name} must have finite coefficients")
    if lead_nonzero and c[0] == 0.0:
        raise ValueError(f"{name}[0] must be non-zero (causal filter)")
    return c


def _check_blocks(blocks: Sequence[tuple[ArrayLike, ArrayLike]]) -> Blocks:
    """Return ``blocks`` as a list of float ``(b, a)`` pairs."""
    try:
        items = list(blocks)
    except TypeError:
        raise ValueError("blocks must be a sequence of (b, a) pairs") from None
    if not items:
        raise ValueError("blocks must contain at least one (b, a) pair")
    out: Blocks = []
    for i, blk in enumerate(items):
        try:
            b, a = blk
        except (TypeError, ValueError):
            raise ValueError(f"blocks[{i}] must be a (b, a) pair") from None
        out.append((_check_poly(b, f"blocks[{i}] b"), _check_poly(a, f"blocks[{i}] a", True)))
    return out


# --------------------------------------------------------------------------
# polynomial helpers
# --------------------------------------------------------------------------
def _pmul(*polys: ArrayLike) -> FloatArray:
    """Product of polynomials in ``z^-1`` (ascending coefficients)."""
    out = np.array([1.0])
    for p in polys:
        out = np.convolve(out, np.asarray(p, dtype=float))
    return out


def _ppow(p: ArrayLike, k: int) -> FloatArray:
    """``p(z^-1) ** k`` (ascending coefficients)."""
    return _pmul(*([p] * k))


def _real_sections(p: FloatArray) -> tuple[float, list[FloatArray]]:
    """Factor a real polynomial in ``z^-1`` into sections of order <= 2.

    Returns ``(gain, sections)`` with ``p = gain * prod(sections)``; each
    section is a length-3 array.  Sections are ``[1, -2Re r, |r|^2]`` for a
    complex-conjugate root pair ``r``, ``conv([1, -r1], [1, -r2])`` for two
    real roots, ``[1, -r, 0]`` for a left-over real root, and ``[0, 1, 0]`` /
    ``[0, 0, 1]`` (pure delays) for leading zero coefficients.  Roots are the
    z-plane zeros from :func:`numpy.roots` (companion-matrix eigenvalues,
    which come in exact conjugate pairs for real input).  Leading
    coefficients below ``32 eps`` times the largest one are treated as zero
    (delays).
    """
    p = np.asarray(p, dtype=float)
    nz = np.flatnonzero(p)
    if nz.size == 0:
        return 0.0, []
    p = p[: nz[-1] + 1]          # trailing zeros only lower the degree
    # A leading coefficient at rounding level (e.g. a_1 = -2 sum cos(w_i) = 0
    # for tones symmetric about pi/2) is a delay, not a root near infinity.
    big = np.flatnonzero(np.abs(p) > _NEGLIGIBLE * np.max(np.abs(p)))
    delay = int(big[0])
    q = p[delay:]
    gain = float(q[0])
    roots = np.roots(q) if q.size > 1 else np.zeros(0)
    sections: list[FloatArray] = []
    pos = roots[np.imag(roots) > 0.0]
    neg = roots[np.imag(roots) < 0.0]
    if pos.size != neg.size:  # pragma: no cover - LAPACK returns exact pairs
        raise RuntimeError("complex roots are not in conjugate pairs")
    for r in pos:
        sections.append(np.array([1.0, -2.0 * r.real, abs(r) ** 2]))
    firsts = [np.array([1.0, -float(r.real)])
              for r in sorted(roots[np.imag(roots) == 0.0].real, key=abs, reverse=True)]
    firsts += [np.array([0.0, 1.0])] * delay
    for i in range(0, len(firsts) - 1, 2):
        sections.append(np.convolve(firsts[i], firsts[i + 1]))
    if len(firsts) % 2:
        sections.append(np.concatenate([firsts[-1], [0.0]]))
    return gain, sections


_NEGLIGIBLE = 32.0 * np.finfo(float).eps


def _pad3(p: FloatArray) -> FloatArray:
    out = np.zeros(3)
    out[: p.size] = p
    return out


def _tone_sections(w: FloatArray, r=1.0) -> list[FloatArray]:
    """Per-tone quadratics ``1 - 2 r_i cos(w_i) z^-1 + r_i^2 z^-2`` (``r``: one radius or one per tone)."""
    radii = np.broadcast_to(np.asarray(r, dtype=float), w.shape)
    return [np.array([1.0, -2.0 * ri * np.cos(wi), ri * ri]) for wi, ri in zip(w, radii)]


def _den_sections(qden: FloatArray) -> list[FloatArray]:
    """The per-tone sections ``[1, qden_i0, qden_i1]`` of a compiled cascade."""
    return [np.array([1.0, row[0], row[1]]) for row in qden]


def _damped_poly(w: FloatArray, al) -> FloatArray:
    """``A(alpha z^-1)`` (shared ``alpha``) or ``A_Q = prod(1 - 2 alpha_i cos w_i z^-1 + alpha_i^2 z^-2)``."""
    if isinstance(al, np.ndarray):
        out = np.zeros(2 * w.size + 1)
        damped_tone_poly(2.0 * np.cos(w), al, w.size, out)
        return out
    a = _disturbance_poly(w)
    return a * al ** np.arange(a.size)


def _blocks_from(num: FloatArray, den_sections: list[FloatArray]) -> Blocks:
    """Cascade of a numerator polynomial over known denominator sections."""
    gain, nsec = _real_sections(num)
    count = max(len(nsec), len(den_sections), 1)
    one = np.array([1.0, 0.0, 0.0])
    blocks: Blocks = []
    for i in range(count):
        b = _pad3(nsec[i]) if i < len(nsec) else one.copy()
        a = _pad3(den_sections[i]) if i < len(den_sections) else one.copy()
        blocks.append((b, a))
    b0, a0 = blocks[0]
    blocks[0] = (b0 * gain, a0)
    return blocks


def _identity_blocks() -> Blocks:
    return [(np.array([1.0]), np.array([1.0]))]


# --------------------------------------------------------------------------
# compiled coefficient routines: the Q filter the observer runs
# --------------------------------------------------------------------------
# These are the one implementation of the Q designs. The adaptive observer's
# numba kernel (benchmark.algorithms._anbdo_kernels) calls them on every Q
# update; the design functions of this module call them too and only factor
# or expand what they return. A Q filter is held as a cascade of ``nblk``
# blocks: block ``b`` is the FIR numerator ``qnum[b, :]`` (ascending z^-1)
# followed, for the IIR designs, by its ``n`` per-tone all-pole sections
# ``1 + qden[b, i, 0] z^-1 + qden[b, i, 1] z^-2`` (FIR: no sections). They write
# into arrays they are given and never allocate, so they are compiled without
# numba's reference counting (``_nrt=False``), as the observer's kernel is.
DESIGN_CODES = {"multi": 0, "direct": 1, "fir": 2}
"""Integer code of each design in the compiled routines."""


@numba.njit(cache=True, _nrt=False)
def tone_poly(x, n, out):
    """Expand ``A = prod_i (1 - x_i z^-1 + z^-2)`` (``x_i = 2 cos w_i``) into ``out[:2n+1]``."""
    for j in range(2 * n + 1):
        out[j] = 0.0
    out[0] = 1.0
    deg = 0
    for i in range(n):
        xi = x[i]
        for j in range(deg + 2, -1, -1):
            v = out[j]
            if j >= 1:
                v -= xi * out[j - 1]
            if j >= 2:
                v += out[j - 2]
            out[j] = v
        deg += 2


@numba.njit(cache=True, _nrt=False)
def damped_tone_poly(x, aq, n, out):
    """Expand ``A_Q = prod_i (1 - aq_i x_i z^-1 + aq_i^2 z^-2)`` into ``out[:2n+1]``.

    With equal ``aq_i = alpha`` this is ``A(alpha z^-1)``.
    """
    for j in range(2 * n + 1):
        out[j] = 0.0
    out[0] = 1.0
    deg = 0
    for i in range(n):
        c1 = aq[i] * x[i]
        c2 = aq[i] * aq[i]
        for j in range(deg + 2, -1, -1):
            v = out[j]
            if j >= 1:
                v -= c1 * out[j - 1]
            if j >= 2:
                v += c2 * out[j - 2]
            out[j] = v
        deg += 2


def q_work_size(n: int, m: int, nyquist_zeros: int = 0) -> int:
    """Length of the scratch array ``work`` of :func:`q_coefficients`."""
    nz = int(nyquist_zeros)
    return int(n + 2 * n + 1 + 2 * m + 1 + 2 * nz + nz * nz)


def q_k_slice(n: int, m: int, nyquist_zeros: int = 0) -> slice:
    """Where :func:`q_coefficients` leaves the Diophantine factor ``K`` in ``work``."""
    start = n + 2 * n + 1 + m
    return slice(start, start + m + int(nyquist_zeros))


@numba.njit(cache=True, _nrt=False)
def q_coefficients(x, n, m, design, nq0, alpha, apoly, qnum, qden, work, per_tone, aq, aqpoly, alpha0):
    """Coefficients of the Q cascade from the tones ``x_i = 2 cos(omega_i)``.

    Parameters
    ----------
    x : ndarray
        ``n`` tones as ``2 cos(omega_i)``.
    n, m : int
        Number of tones; delay compensated by Q.
    design : int
        :data:`DESIGN_CODES`: 0 multi-Q, 1 direct-Q, 2 FIR.
    nq0 : int
        multi-Q: number of Q0 blocks; FIR: number of zeros of Q at z = -1.
    alpha : float
        Shared damping (used when ``per_tone = 0``).
    apoly : ndarray
        Out: ``A(z^-1)`` (``2n + 1`` coefficients).
    qnum : ndarray, shape (nblk, L)
        Out: FIR numerator of each block (multi-Q: ``m`` blocks Q1 then ``nq0`` blocks
        Q0; direct-Q and FIR: one block).
    qden : ndarray, shape (nblk, n, 2)
        Out: per block, per-tone denominators ``(-alpha_i x_i, alpha_i^2)`` (the Q0 blocks
        of a multi-Q with ``alpha0 > 0``: ``(-alpha0 x_i, alpha0^2)``).
    work : ndarray
        Scratch of :func:`q_work_size` entries (the Diophantine ``K`` is left at
        :func:`q_k_slice`).
    per_tone : int
        1: tone ``i`` has its own damping ``aq[i]``; 0: every tone has ``alpha``.
    aq, aqpoly : ndarray
        Per-tone dampings; out: ``A_Q`` when ``per_tone = 1``.
    alpha0 : float
        multi-Q: damping of the Q0 blocks, shared by the tones (``0``: each tone's own
        damping, as the Q1 blocks); ignored by the other designs.

    Notes
    -----
    multi-Q: ``z^-1 Q1 = 1 - A/A_Q`` and ``Q0 = 1 - k0 A/A_Q`` ([CT13] eqs. 13-14): with
    a shared alpha ``b_{i-1} = (alpha^i - 1) a_i`` and ``b_i = (alpha^i - alpha^n) a_i``
    (``b_n = 0`` exactly); per tone ``b_{i-1} = c_i - a_i`` and ``b_i = c_i - k0 a_i``
    with ``c_i`` the coefficients of ``A_Q`` and ``k0 = prod aq_i``. direct-Q: ``B_Q`` of
    ``K A + z^-m B_Q = A_Q`` ([CT15] eq. 11). FIR: ``(1 - K A) / z^-m`` with
    ``K = [1/A]_m`` ([CT15] eq. 4), optionally with ``nq0`` zeros at z = -1. A multi-Q
    with ``alpha0 > 0`` has Q0 blocks ``1 - alpha0^n A/A(alpha0 z^-1)`` of their own
    (numerator ``(alpha0^i - alpha0^n) a_i``): a narrow Q0 behind wide Q1 notches.
    """
    deg = 2 * n
    tone_poly(x, n, apoly)
    if per_tone == 1:
        damped_tone_poly(x, aq, n, aqpoly)
    for b in range(qnum.shape[0]):
        own_q0 = design == 0 and alpha0 > 0.0 and b >= m
        for i in range(n):
            a_i = alpha0 if own_q0 else aq[i] if per_tone == 1 else alpha
            qden[b, i, 0] = -a_i * x[i]
            qden[b, i, 1] = a_i * a_i
    for b in range(qnum.shape[0]):     # qnum[:, :] = 0 without a view
        for j in range(qnum.shape[1]):
            qnum[b, j] = 0.0
    if design != 0:
        diophantine_numerator(n, m, design, nq0, alpha, apoly, qnum, work, per_tone, aqpoly)
        return
    nq0_tone = 0 if alpha0 > 0.0 else nq0     # Q0 blocks at the tones' damping
    if per_tone == 1:
        k0 = 1.0
        for i in range(n):
            k0 *= aq[i]
        for i in range(deg + 1):
            if i >= 1:
                for b in range(m):
                    qnum[b, i - 1] = aqpoly[i] - apoly[i]
            for b in range(m, m + nq0_tone):
                qnum[b, i] = aqpoly[i] - k0 * apoly[i]
    else:
        multi_q_numerators(n, m, nq0_tone, alpha, apoly, qnum)
    if nq0_tone < nq0:                          # the Q0 blocks at their own damping
        multi_q_numerators(n, 0, nq0, alpha0, apoly, qnum[m:])


@numba.njit(cache=True, _nrt=False)
def multi_q_numerators(n, m, nq0, alpha, apoly, qnum):
    """Shared-alpha multi-Q numerators: Q1 ``b_{i-1} = (alpha^i - 1) a_i``, Q0 ``b_i = (alpha^i - alpha^n) a_i``."""
    deg = 2 * n
    pw = 1.0
    an = alpha ** n
    for i in range(deg + 1):
        if i >= 1:
            for b in range(m):
                qnum[b, i - 1] = (pw - 1.0) * apoly[i]
        for b in range(m, m + nq0):
            qnum[b, i] = 0.0 if i == n else (pw - an) * apoly[i]
        pw *= alpha


@numba.njit(cache=True, _nrt=False)
def diophantine_numerator(n, m, design, nq0, alpha, apoly, qnum, work, per_tone, aqpoly):
    """Direct-Q (``design = 1``) or FIR (``design = 2``) numerator ``qnum[0]``.

    The target ``T`` is ``A_Q`` (``aqpoly`` when ``per_tone = 1``, else ``A(alpha z^-1)``)
    for direct-Q and 1 for FIR; ``K`` is the first ``m`` terms of ``T/A`` (the unique
    minimal solution, ``A(0) = 1``) and ``B = (T - K A) / z^-m``. FIR with ``nq0 = nz > 0``
    zeros of Q at z = -1: ``K = K0 + z^-m R`` with ``R`` of degree ``nz - 1`` chosen so that
    ``d^j/dv^j (1 - K A) = 0`` at ``v = z^-1 = -1`` for ``j < nz`` (a small linear system).
    """
    deg = 2 * n
    tgt = work[n:n + deg + 1 + m]
    kk = work[n + deg + 1 + m:n + deg + 1 + 2 * m]
    pw = 1.0
    for i in range(deg + 1 + m):
        tgt[i] = 0.0
    for i in range(deg + 1):
        if design == 1:
            tgt[i] = aqpoly[i] if per_tone == 1 else apoly[i] * pw
        else:
            tgt[i] = 1.0 if i == 0 else 0.0
        pw *= alpha
    for j in range(m):
        acc = tgt[j]
        for i in range(1, min(j, deg) + 1):
            acc -= apoly[i] * kk[j - i]
        kk[j] = acc
    klen = m
    qlen = deg
    if design == 2 and nq0 > 0:
        nz = nq0
        kk = work[n + deg + 1 + m:n + deg + 1 + 2 * m + nz]
        mx = work[n + deg + 1 + 2 * m + nz:n + deg + 1 + 2 * m + nz + nz * nz]
        rhs = work[n + deg + 1 + 2 * m + nz + nz * nz:n + deg + 1 + 2 * m + 2 * nz + nz * nz]
        for d in range(nz):
            acc = 1.0 if d == 0 else 0.0
            for j in range(d, m + deg):
                c = 0.0
                for i in range(m):
                    if 0 <= j - i <= deg:
                        c += kk[i] * apoly[j - i]
                acc -= c * _derivative_factor(j, d)
            rhs[d] = acc
            for r in range(nz):
                acc = 0.0
                for i in range(deg + 1):
                    j = m + r + i
                    if j >= d:
                        acc += apoly[i] * _derivative_factor(j, d)
                mx[d * nz + r] = acc
        _solve_small(mx, rhs, nz)
        for r in range(nz):
            kk[m + r] = rhs[r]
        klen = m + nz
        qlen = deg + nz
    for j in range(qlen):     # B = (T - K A) shifted by m
        idx = j + m
        acc = tgt[idx] if idx <= deg else 0.0
        for i in range(klen):
            if 0 <= idx - i <= deg:
                acc -= kk[i] * apoly[idx - i]
        qnum[0, j] = acc


@numba.njit(cache=True, _nrt=False)
def _derivative_factor(j, d):
    """d-th derivative of v^j at v = -1: j (j-1) ... (j-d+1) (-1)^(j-d)."""
    f = 1.0
    for t in range(d):
        f *= j - t
    return f if (j - d) % 2 == 0 else -f


@numba.njit(cache=True, _nrt=False)
def _solve_small(a, b, nz):
    """Solve the nz x nz system ``a`` (row-major, flat) x = b in place (partial pivoting)."""
    for c in range(nz):
        piv = c
        for r in range(c + 1, nz):
            if abs(a[r * nz + c]) > abs(a[piv * nz + c]):
                piv = r
        if piv != c:
            for j in range(nz):
                t = a[c * nz + j]
                a[c * nz + j] = a[piv * nz + j]
                a[piv * nz + j] = t
            t = b[c]
            b[c] = b[piv]
            b[piv] = t
        dia = a[c * nz + c]
        if dia == 0.0:
            dia = 1e-300
        for r in range(c + 1, nz):
            f = a[r * nz + c] / dia
            for j in range(c, nz):
                a[r * nz + j] -= f * a[c * nz + j]
            b[r] -= f * b[c]
    for c in range(nz - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, nz):
            acc -= a[c * nz + j] * b[j]
        dia = a[c * nz + c]
        b[c] = acc / (dia if dia != 0.0 else 1e-300)


def q_cascade(omegas: ArrayLike, alpha: float | ArrayLike, m: int, design: Design = "multi",
              q0_blocks: int = 0, nyquist_zeros: int = 0,
              q0_alpha: float = 0.0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The Q filter in the cascade form the observer runs (:func:`q_coefficients`).

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample (closed interval ``[0, pi]``).
    alpha : float or array_like
        Shared damping in ``(0, 1)``, or one per tone.
    m : int
        Delay compensated, ``>= 1``.
    design : {"multi", "direct", "fir"}
    q0_blocks : int
        Number of Q0 blocks (multi-Q).
    nyquist_zeros : int
        Zeros of Q at z = -1 (FIR).
    q0_alpha : float
        Damping of the Q0 blocks (multi-Q), in ``(0, 1)``; ``0`` (default): each tone's own.

    Returns
    -------
    (qnum, qden, k) : tuple of numpy.ndarray
        Block numerators ``(nblk, L)``, per-block per-tone denominators ``(nblk, n, 2)``
        and the Diophantine factor ``K`` (direct-Q and FIR; empty for multi-Q).
    """
    w = _check_omegas(omegas, closed=True)
    if design not in DESIGN_CODES:
        raise ValueError(f"design must be 'multi', 'direct' or 'fir', got {design!r}")
    m = _check_count(m, "m")
    if m < 1:
        raise ValueError(f"m must be >= 1 for the cascade form, got {m}")
    al = _check_tone_alpha(alpha, w.size)
    q = _check_count(q0_blocks, "q0_blocks")
    nz = _check_count(nyquist_zeros, "nyquist_zeros")
    return _q_cascade(w, al, m, design, q, nz, _check_q0_alpha(q0_alpha))


def _q_cascade(w: FloatArray, al, m: int, design: str, q0: int, nz: int, q0_alpha: float = 0.0):
    n = w.size
    per_tone = isinstance(al, np.ndarray)
    aq = al if per_tone else np.full(n, al)
    code = DESIGN_CODES[design]
    nblk = m + q0 if code == 0 else 1
    nq0 = q0 if code == 0 else nz if code == 2 else 0
    qnum = np.zeros((nblk, 2 * n + 1 + (nz if code == 2 else 0)))
    qden = np.zeros((nblk, n, 2))
    work = np.zeros(q_work_size(n, m, nz if code == 2 else 0))
    q_coefficients(2.0 * np.cos(w), n, m, code, nq0, float(aq[0]), np.zeros(2 * n + 1), qnum, qden, work,
                   int(per_tone), np.ascontiguousarray(aq, dtype=float), np.zeros(2 * n + 1), float(q0_alpha))
    k = work[q_k_slice(n, m, nz if code == 2 else 0)].copy() if code else np.zeros(0)
    return qnum, qden, k


def q_cascade_response(qnum: ArrayLike, qden: ArrayLike, omegas_eval: ArrayLike, iir: bool = True) -> ComplexArray:
    """Frequency response of a cascade held as by :func:`q_coefficients`.

    Parameters
    ----------
    qnum : array_like, shape (..., nblk, L)
        Block numerators (leading axes: a batch of filters).
    qden : array_like, shape (..., nblk, n, 2) or (..., n, 2)
        Per-block per-tone denominators (as :func:`q_coefficients` leaves them), or one set
        of per-tone denominators shared by every block (ignored when ``iir`` is False).
    omegas_eval : array_like
        1-D evaluation frequencies in rad/sample.
    iir : bool
        Whether the blocks have the per-tone sections (False for FIR).

    Returns
    -------
    numpy.ndarray, shape (..., len(omegas_eval))
    """
    qnum = np.asarray(qnum, dtype=float)
    qden = np.asarray(qden, dtype=float)
    zi = np.exp(-1j * np.atleast_1d(_check_eval(omegas_eval)))
    num = np.zeros(qnum.shape[:-1] + zi.shape, dtype=complex)
    for j in range(qnum.shape[-1] - 1, -1, -1):        # Horner, per block
        num = num * zi + qnum[..., j, None]
    if not iir:
        return np.prod(num, axis=-2)
    if qden.ndim == qnum.ndim + 1:       # per block
        if np.all(qden == qden[..., :1, :, :]):
            qden = qden[..., 0, :, :]    # every block on the same sections: the shared form (its rounding)
        else:
            den = np.prod(1.0 + qden[..., 0, None] * zi + qden[..., 1, None] * zi * zi, axis=-2)
            return np.prod(num, axis=-2) / np.prod(den, axis=-2)
    den = np.prod(1.0 + qden[..., 0, None] * zi + qden[..., 1, None] * zi * zi, axis=-2)
    return np.prod(num, axis=-2) / den ** qnum.shape[-2]


# --------------------------------------------------------------------------
# disturbance model and parameter maps
# --------------------------------------------------------------------------
def disturbance_polynomial(omegas: ArrayLike) -> FloatArray:
    """Internal-model polynomial ``A(z^-1)`` of ``n`` sinusoidal tones.

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample, each in ``(0, pi)``.

    Returns
    -------
    numpy.ndarray
        ``2n + 1`` coefficients of
        ``A(z^-1) = prod_i (1 - 2 cos(omega_i) z^-1 + z^-2)`` in ascending
        powers of ``z^-1`` ([CT13] eqs. 9/12, [CT15] eqs. 9/10).  The result is
        exactly mirror symmetric (``a[k] == a[2n-k]``), ``a[0] == 1``.
    """
    w = _check_omegas(omegas)
    return _disturbance_poly(w)


def _disturbance_poly(w: FloatArray) -> FloatArray:
    a = np.zeros(2 * w.size + 1)
    tone_poly(2.0 * np.cos(w), w.size, a)       # the observer's expansion, made exactly symmetric
    return 0.5 * (a + a[::-1])


def params_from_frequencies(omegas: ArrayLike) -> FloatArray:
    """Adaptation parameters ``theta = [a_1, ..., a_n]`` of a tone set.

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample, each in ``(0, pi)``.

    Returns
    -------
    numpy.ndarray
        The first ``n`` non-trivial coefficients of the mirror-symmetric
        ``A(z^-1) = 1 + a_1 z^-1 + ... + a_n z^-n + ... + a_1 z^-(2n-1) + z^-2n``
        ([CT13] eq. 12, [CT15] eq. 37).  For ``n = 1``, ``a_1 = -2 cos(omega_1)``.
    """
    w = _check_omegas(omegas)
    return disturbance_polynomial(w)[1 : w.size + 1].copy()


def params_to_polynomial(theta: ArrayLike) -> FloatArray:
    """Mirror-symmetric ``A(z^-1)`` coefficients from ``theta = [a_1..a_n]``.

    Parameters
    ----------
    theta : array_like
        ``n >= 1`` real parameters.

    Returns
    -------
    numpy.ndarray
        ``[1, a_1, ..., a_n, ..., a_1, 1]`` (length ``2n + 1``).
    """
    t = _check_poly(theta, "theta")
    return np.concatenate([[1.0], t, t[:-1][::-1], [1.0]])


def frequencies_from_params(
    theta: ArrayLike, on_invalid: OnInvalid = "clip", tol: float = 1e-6
) -> FloatArray:
    """Tone frequencies (rad/sample, ascending) from ``theta = [a_1..a_n]``.

    The roots of the palindromic ``A(z^-1)`` are ``exp(+-j omega_i)``; instead
    of a degree-``2n`` root search (ill-conditioned on the unit circle), the
    reduction ``x = z + 1/z = 2 cos(omega)`` is used:
    ``z^n A(z^-1) = a_n + sum_{j=1..n} a_{n-j} (z^j + z^-j)`` with ``a_0 = 1``
    and ``z^j + z^-j = 2 T_j(x/2)`` (Chebyshev polynomials of the first kind),
    so with ``y = x/2 = cos(omega)``

    ``P(y) = a_n T_0(y) + 2 sum_{j=1..n} a_{n-j} T_j(y) = 2^n prod_i (y - cos(omega_i))``.

    Its ``n`` roots are found in the Chebyshev basis
    (:func:`numpy.polynomial.chebyshev.chebroots`) and
    ``omega_i = arccos(y_i)``.

    Parameters
    ----------
    theta : array_like
        ``n >= 1`` mirror-symmetric parameters (see
        :func:`params_from_frequencies`).
    on_invalid : {"clip", "nan", "raise"}, optional
        What to do with roots ``y`` that do not correspond to a tone, i.e.
        ``theta`` outside the set of valid tone parameters:

        * a real root with ``|y| > 1`` means ``A`` has a real reciprocal root
          pair ``(r, 1/r)`` off the unit circle;
        * a complex root pair ``(y, conj(y))`` means ``A`` has a root
          quadruple ``(r, 1/r, conj(r), 1/conj(r))`` off the unit circle.

        ``"clip"`` (default) keeps ``Re(y)`` clipped to ``[-1, 1]``, i.e.
        returns ``omega`` clipped to ``[0, pi]`` (``0`` for ``y > 1``, ``pi``
        for ``y < -1``) and the same frequency twice for a complex pair (the
        nearest valid tone set in ``Re(y)``); ``"nan"`` returns NaN for the
        invalid entries (sorted last); ``"raise"`` raises ``ValueError``.
    tol : float, optional
        Tolerance on ``|Im y|`` and on ``|y| - 1`` below which a root is
        taken as valid (repeated tones legitimately perturb roots by about
        ``sqrt(eps)``).

    Returns
    -------
    numpy.ndarray
        ``n`` frequencies in rad/sample, sorted ascending.
    """
    t = _check_poly(theta, "theta")
    if on_invalid not in ("clip", "nan", "raise"):
        raise ValueError(f"on_invalid must be 'clip', 'nan' or 'raise', got {on_invalid!r}")
    n = t.size
    a = np.concatenate([[1.0], t])  # a_0 .. a_n
    cheb = np.empty(n + 1)
    cheb[0] = a[n]
    cheb[1:] = 2.0 * a[n - 1 :: -1]
    y = np.atleast_1d(_cheb.chebroots(cheb)).astype(complex)
    bad = (np.abs(y.imag) > tol) | (np.abs(y.real) > 1.0 + tol)
    if np.any(bad) and on_invalid == "raise":
        raise ValueError(f"theta does not describe {n} real tones (roots cos(omega) = {y.tolist()})")
    w = np.arccos(np.clip(y.real, -1.0, 1.0))
    if on_invalid == "nan":
        w[bad] = np.nan
    return np.sort(w)


def damped(a: ArrayLike, alpha: float) -> FloatArray:
    """Damped polynomial ``A(alpha z^-1)``.

    Parameters
    ----------
    a : array_like
        Coefficients of ``A(z^-1)``, ascending powers of ``z^-1``.
    alpha : float
        Damping factor in ``(0, 1)``.

    Returns
    -------
    numpy.ndarray
        ``a[k] * alpha**k``.
    """
    c = _check_poly(a, "a")
    al = _check_alpha(alpha)
    return c * al ** np.arange(c.size)


# --------------------------------------------------------------------------
# FIR internal-model design
# --------------------------------------------------------------------------
def fir_q_k(omegas: ArrayLike, m: int) -> FloatArray:
    """Realizability filter ``K`` of the FIR design (see :func:`fir_q`).

    Returns
    -------
    numpy.ndarray
        ``K = [1/A]_m``: the first ``m`` coefficients of the power series of
        ``1/A(z^-1)`` (empty for ``m = 0``).  For ``n = 1``,
        ``k_j = sin((j+1) omega)/sin(omega)`` (Chebyshev ``U_j(cos omega)``).
    """
    w = _check_omegas(omegas)
    m = _check_count(m, "m")
    if m == 0:
        return np.zeros(0)
    return _q_cascade(w, 0.5, m, "fir", 0, 0)[2]


def fir_q(omegas: ArrayLike, m: int, nyquist_zeros: int = 0) -> Filter:
    """FIR internal-model Q filter ([CT15] eqs. 3-4, general ``n`` and ``m``).

    Derivation: the internal-model condition ``1 - z^-m Q = K A`` ([CT15]
    eq. 3) with FIR ``Q`` requires ``K A = 1 - z^-m Q`` to have no terms in
    ``z^0 ... z^-(m-1)`` other than the leading 1, i.e.
    ``K A = 1 (mod z^-m)``.  The minimal-degree (degree ``m - 1``) choice is
    the truncated series ``K = [1/A]_m`` and then

    ``Q(z^-1) = (1 - K(z^-1) A(z^-1)) / z^-m``,

    an FIR filter of degree ``2n - 1``; it is the ``alpha -> 0`` limit of the
    direct-Q design (``A(0 z^-1) = 1``).  For ``m = 1``, ``K = 1`` and
    ``Q = -(a_1 + a_2 z^-1 + ... + z^-(2n-1))``, which for ``n = 1`` is
    ``2 cos(omega) - z^-1`` ([CT15] eq. 4).  For ``n = 1`` and any ``m``,
    ``Q = (sin((m+1) omega) - sin(m omega) z^-1) / sin(omega)``.  For
    ``m = 0`` the minimal solution is ``K = 0``, ``Q = 1``.

    With ``nyquist_zeros = nz > 0`` (the observer's ``fir_nyquist_zeros``),
    ``K = K_0 + z^-m R`` with ``R`` of degree ``nz - 1`` chosen so that ``Q`` has
    ``nz`` zeros at ``z = -1`` (``1 - K A`` and its first ``nz - 1`` derivatives
    in ``z^-1`` equal 1 and 0 there); ``1 - z^-m Q = K A`` still holds, so the
    notch at the tones is kept exactly, and ``Q`` has ``2n + nz`` coefficients.

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample, each in ``(0, pi)``.
    m : int
        Delay to compensate, ``>= 0``.
    nyquist_zeros : int, optional
        Zeros of ``Q`` at ``z = -1`` (default 0: the minimal FIR ``Q``).

    Returns
    -------
    (b, a) : tuple of numpy.ndarray
        ``b`` has ``2n + nyquist_zeros`` coefficients, ``a = [1.0]``.
    """
    w = _check_omegas(omegas)
    m = _check_count(m, "m")
    nz = _check_count(nyquist_zeros, "nyquist_zeros")
    if m == 0:
        return np.array([1.0]), np.array([1.0])
    qnum, _, _ = _q_cascade(w, 0.5, m, "fir", 0, nz)
    return qnum[0, : 2 * w.size + nz].copy(), np.array([1.0])


def fir_q_blocks(omegas: ArrayLike, m: int, nyquist_zeros: int = 0) -> Blocks:
    """Cascade form of :func:`fir_q` (numerator factored, ``a = [1, 0, 0]``)."""
    b, _ = fir_q(omegas, m, nyquist_zeros)
    if b.size == 1:
        return _identity_blocks()
    return _blocks_from(b, [])


# --------------------------------------------------------------------------
# direct-Q design
# --------------------------------------------------------------------------
def direct_q_k(omegas: ArrayLike, alpha: float | ArrayLike, m: int) -> FloatArray:
    """FIR factor ``K`` of the direct-Q design (see :func:`direct_q`).

    Returns
    -------
    numpy.ndarray
        The ``m`` coefficients of ``K(z^-1) = [A(alpha z^-1)/A(z^-1)]_m``
        (empty for ``m = 0``); ``1 - z^-m Q = K A / A(alpha z^-1)``.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    m = _check_count(m, "m")
    return _direct_q_k(w, al, m)


def _direct_q_k(w: FloatArray, al, m: int) -> FloatArray:
    return np.zeros(0) if m == 0 else _q_cascade(w, al, m, "direct", 0, 0)[2]


def direct_q(omegas: ArrayLike, alpha: float | ArrayLike, m: int) -> Filter:
    """Direct-Q design ``Q = B_Q / A(alpha z^-1)`` ([CT15] eqs. 6, 11, 12).

    ``K`` (FIR, length ``m``) and ``B_Q`` (degree ``2n - 1``) solve the
    Diophantine equation

    ``K(z^-1) A(z^-1) + z^-m B_Q(z^-1) = A(alpha z^-1)``  ([CT15] eq. 11).

    Solver: ``A(0) = 1`` makes ``A`` and ``z^-m`` coprime, so the solution
    with ``deg K = m - 1`` is unique.  Matching the coefficients of
    ``z^0 ... z^-(m-1)`` is a lower-triangular Toeplitz system whose solution
    is the truncated power series ``K = [A(alpha z^-1)/A(z^-1)]_m`` (forward
    recursion); then ``B_Q = (A(alpha z^-1) - K A) / z^-m`` exactly.  For
    ``m = 1``, ``K = 1`` and this is [CT15] eq. 7 / [CT13] eq. 14; for
    ``m = 2, n = 1`` it reproduces [CT15] eq. 12.  For ``m = 0`` the minimal
    solution is ``K = 0``, ``Q = 1`` (the ``K = k0`` design is
    :func:`q0_filter`).  The disturbance-rejection factor is
    ``1 - z^-m Q = K A / A(alpha z^-1)``.

    With one ``alpha_i`` per tone, ``A(alpha z^-1)`` is replaced by
    ``A_Q = prod(1 - 2 alpha_i cos(omega_i) z^-1 + alpha_i^2 z^-2)`` (the
    observer's per-tone damping); the notch is exact for any ``alpha_i``.

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample, each in ``(0, pi)``.
    alpha : float or array_like
        Damping factor in ``(0, 1)`` (closer to 1: narrower notch), or one per tone.
    m : int
        Delay to compensate, ``>= 0``.

    Returns
    -------
    (b, a) : tuple of numpy.ndarray
        ``b = B_Q`` (``2n`` coefficients), ``a = A(alpha z^-1)``.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    m = _check_count(m, "m")
    return _direct_q(w, al, m)


def _direct_q(w: FloatArray, al, m: int) -> Filter:
    if m == 0:
        return np.array([1.0]), np.array([1.0])
    qnum, _, _ = _q_cascade(w, al, m, "direct", 0, 0)
    return qnum[0, : 2 * w.size].copy(), _damped_poly(w, al)


def direct_q_blocks(omegas: ArrayLike, alpha: float | ArrayLike, m: int) -> Blocks:
    """Cascade form of :func:`direct_q`.

    Denominator blocks are the per-tone ``1 - 2 alpha cos(omega_i) z^-1 +
    alpha^2 z^-2``; numerator blocks come from the roots of ``B_Q``.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    m = _check_count(m, "m")
    return _direct_q_blocks(w, al, m)


def _direct_q_blocks(w: FloatArray, al, m: int) -> Blocks:
    if m == 0:
        return _identity_blocks()
    qnum, qden, _ = _q_cascade(w, al, m, "direct", 0, 0)
    return _blocks_from(qnum[0, : 2 * w.size], _den_sections(qden[0]))


def direct_q_sensitivity_blocks(omegas: ArrayLike, alpha: float, m: int) -> Blocks:
    """Cascade of ``1 - z^-m Q = K A / A(alpha z^-1)`` for the direct-Q design.

    Returns
    -------
    list of (b, a)
        One notch block ``(1 - 2cos w_i z^-1 + z^-2) / (1 - 2 alpha cos w_i
        z^-1 + alpha^2 z^-2)`` per tone followed by the factored ``K``
        blocks.  For ``m = 0`` (``Q = 1``) a single zero block.
    """
    w = _check_omegas(omegas)
    al = _check_alpha(alpha)
    m = _check_count(m, "m")
    if m == 0:
        return [(np.array([0.0]), np.array([1.0]))]
    k = _direct_q_k(w, al, m)
    blocks: Blocks = [(num, den) for num, den in zip(_tone_sections(w), _tone_sections(w, al))]
    if k.size > 1:
        blocks.extend(_blocks_from(k, []))
    else:
        blocks.append((k.copy(), np.array([1.0])))
    return blocks


# --------------------------------------------------------------------------
# multi-Q design: Q1 and Q0 blocks
# --------------------------------------------------------------------------
def q1_filter(omegas: ArrayLike, alpha: float | ArrayLike) -> Filter:
    """Baseline one-step-advance filter ``Q1`` ([CT13] eq. 14, [CT15] eq. 7).

    ``Q1 = sum_{i=1..2n} (alpha^i - 1) a_i z^-(i-1) / A(alpha z^-1)``
    (``a_0 = a_2n = 1``), i.e. ``z^-1 Q1 = 1 - A/A(alpha z^-1)``;
    ``Q1(e^{j w_i}) = e^{j w_i}`` at every tone. With one ``alpha_i`` per tone,
    ``z^-1 Q1 = 1 - A/A_Q`` (``b_{i-1} = c_i - a_i``, ``c_i`` the coefficients of
    ``A_Q``; see :func:`direct_q`).

    Returns
    -------
    (b, a) : tuple of numpy.ndarray
        ``b`` (``2n`` coefficients) and ``a = A(alpha z^-1)``.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    return _q1(w, al)


def _q1(w: FloatArray, al) -> Filter:
    qnum, _, _ = _q_cascade(w, al, 1, "multi", 0, 0)
    return qnum[0, : 2 * w.size].copy(), _damped_poly(w, al)


def q1_blocks(omegas: ArrayLike, alpha: float | ArrayLike) -> Blocks:
    """Cascade form of :func:`q1_filter` (``n`` blocks)."""
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    return _q1_blocks(w, al)


def _q1_blocks(w: FloatArray, al) -> Blocks:
    qnum, qden, _ = _q_cascade(w, al, 1, "multi", 0, 0)
    return _blocks_from(qnum[0, : 2 * w.size], _den_sections(qden[0]))


def q0_filter(omegas: ArrayLike, alpha: float | ArrayLike, k0: float | None = None) -> Filter:
    """Zero-delay block ``Q0`` ([CT13] section IV-A, eq. 13).

    ``B_Q0 = A(alpha z^-1) - k0 A(z^-1)``, i.e.
    ``Q0 = 1 - k0 A/A(alpha z^-1)``: unit gain (``Q0 = 1``) at every tone and
    ``|Q0| ~ 1 - k0`` away from them.  With the default ``k0 = alpha^n`` the
    middle coefficient vanishes and ``B_Q0`` contains the factor
    ``1 - alpha z^-2`` (zeros at ``+-sqrt(alpha)``, [CT13] Appendix). With one
    ``alpha_i`` per tone, ``A_Q`` replaces ``A(alpha z^-1)`` and the default is
    ``k0 = prod alpha_i``.

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample, each in ``(0, pi)``.
    alpha : float or array_like
        Damping factor in ``(0, 1)``, or one per tone.
    k0 : float, optional
        Scalar ``K``; default ``alpha**n`` (``prod alpha_i``).

    Returns
    -------
    (b, a) : tuple of numpy.ndarray
        ``b = B_Q0`` (``2n + 1`` coefficients), ``a = A(alpha z^-1)``.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    return _q0(w, al, _check_k0(k0))


def _check_k0(k0: float | None) -> float | None:
    if k0 is None:
        return None
    if isinstance(k0, bool) or not isinstance(k0, numbers.Real) or not np.isfinite(k0):
        raise ValueError(f"k0 must be a finite real number, got {k0!r}")
    return float(k0)


def _q0(w: FloatArray, al, k0: float | None) -> Filter:
    """``B_Q0`` and its denominator; ``k0 = None``: the observer's Q0 (default ``k0``)."""
    aa = _damped_poly(w, al)
    if k0 is None:
        qnum, _, _ = _q_cascade(w, al, 0, "multi", 1, 0)
        return qnum[0].copy(), aa
    return aa - k0 * _disturbance_poly(w), aa


def q0_blocks(omegas: ArrayLike, alpha: float | ArrayLike, k0: float | None = None) -> Blocks:
    """Cascade form of :func:`q0_filter`.

    With a shared ``alpha`` and ``k0 = alpha^n`` the factor ``1 - alpha z^-2`` is
    split off exactly (stable long division, its roots ``+-sqrt(alpha)`` lie inside
    the unit circle) and only the degree ``2n - 2`` quotient is root-factored.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    return _q0_blocks(w, al, _check_k0(k0))


def _q0_blocks(w: FloatArray, al, k0: float | None) -> Blocks:
    b, _ = _q0(w, al, k0)
    dens = _tone_sections(w, al)
    if k0 is not None or isinstance(al, np.ndarray):
        return _blocks_from(b, dens)
    # long division by (1 - alpha z^-2): q_k = b_k + alpha q_{k-2}
    quo = np.zeros(b.size - 2)
    for k in range(quo.size):
        quo[k] = b[k] + (al * quo[k - 2] if k >= 2 else 0.0)
    gain, nsec = _real_sections(quo)
    nsec = [np.array([1.0, 0.0, -al])] + nsec
    blocks: Blocks = [(_pad3(nsec[i]), _pad3(dens[i])) for i in range(w.size)]
    blocks[0] = (blocks[0][0] * gain, blocks[0][1])
    return blocks


def multi_q(omegas: ArrayLike, alpha: float | ArrayLike, m: int, q0_blocks: int = 0,
            q0_alpha: float = 0.0) -> Filter:
    """Multi-Q design ``Q = Q0^q0_blocks * Q1^m`` ([CT13] eqs. 18-20, [CT15] eq. 13).

    ``Q1`` is :func:`q1_filter` and ``Q0`` is :func:`q0_filter` with
    ``k0 = alpha^n``.  Writing ``N = A/A(alpha z^-1)`` (the notch),
    ``z^-1 Q1 = 1 - N`` and ``Q0 = 1 - alpha^n N``, so

    ``1 - z^-m Q = 1 - (1 - N)^m (1 - alpha^n N)^q``

    which still contains the factor ``N`` and hence vanishes at every tone
    (``Q0 = 1`` there): the ``Q0`` cascade only lowers ``|Q|`` away from the
    tones (``|Q0| ~ 1 - alpha^n`` there), it does not touch the notch.  For
    ``q = 0`` this is [CT13] eq. 21/22. With one ``alpha_i`` per tone,
    ``N = A/A_Q`` and ``k0 = prod alpha_i``.

    Parameters
    ----------
    omegas : array_like
        ``n`` tone frequencies in rad/sample, each in ``(0, pi)``.
    alpha : float or array_like
        Damping factor in ``(0, 1)``, or one per tone.
    m : int
        Delay to compensate (number of ``Q1`` blocks), ``>= 0``.
    q0_blocks : int, optional
        Number of cascaded ``Q0`` blocks, ``>= 0`` (default 0).
    q0_alpha : float, optional
        Damping of the ``Q0`` blocks, shared by the tones (``k0 = q0_alpha^n``); ``0``
        (default): the tones' ``alpha``. A narrow ``Q0`` (``q0_alpha`` near 1) behind wide
        ``Q1`` notches keeps ``|Q|`` small away from the tones ([CT13] section VII: "sharper
        passbands"); ``1 - z^-m Q`` still vanishes at every tone.

    Returns
    -------
    (b, a) : tuple of numpy.ndarray
        Expanded ``B_Q1^m B_Q0^q`` and ``A(alpha z^-1)^m A0^q`` (``A0 = A(q0_alpha z^-1)``,
        or ``A(alpha z^-1)``).  Use :func:`multi_q_blocks` for anything numerical when
        ``alpha`` is near 1.
    """
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    m = _check_count(m, "m")
    q = _check_count(q0_blocks, "q0_blocks")
    a0 = _check_q0_alpha(q0_alpha)
    b1, aa = _q1(w, al)
    b0, a0a = _q0(w, a0 if a0 else al, None)
    return _pmul(_ppow(b1, m), _ppow(b0, q)), _pmul(_ppow(aa, m), _ppow(a0a, q))


def multi_q_blocks(omegas: ArrayLike, alpha: float | ArrayLike, m: int, q0_blocks: int = 0,
                   q0_alpha: float = 0.0) -> Blocks:
    """Cascade form of :func:`multi_q`: ``m`` copies of the ``Q1`` blocks then
    ``q0_blocks`` copies of the ``Q0`` blocks (``n`` blocks each)."""
    w = _check_omegas(omegas)
    al = _check_tone_alpha(alpha, w.size)
    m = _check_count(m, "m")
    q = _check_count(q0_blocks, "q0_blocks")
    return _multi_q_blocks(w, al, m, q, _check_q0_alpha(q0_alpha))


def _multi_q_blocks(w: FloatArray, al, m: int, q: int, q0_alpha: float = 0.0) -> Blocks:
    if m == 0 and q == 0:
        return _identity_blocks()
    blocks: Blocks = []
    q1 = _q1_blocks(w, al) if m else []
    q0 = _q0_blocks(w, q0_alpha if q0_alpha else al, None) if q else []
    for _ in range(m):
        blocks.extend((b.copy(), a.copy()) for b, a in q1)
    for _ in range(q):
        blocks.extend((b.copy(), a.copy()) for b, a in q0)
    return blocks


# --------------------------------------------------------------------------
# sensitivity, responses, cascade utilities
# --------------------------------------------------------------------------
def sensitivity_factor(b: ArrayLike, a: ArrayLike, m: int) -> Filter:
    """Expanded disturbance-rejection factor ``1 - z^-m Q`` of ``Q = b/a``.

    Parameters
    ----------
    b, a : array_like
        Q filter, ascending powers of ``z^-1``.
    m : int
        Delay, ``>= 0``.

    Returns
    -------
    (b_s, a_s) : tuple of numpy.ndarray
        ``b_s = a - z^-m b`` and ``a_s = a``.
    """
    bb = _check_poly(b, "b")
    aa = _check_poly(a, "a", lead_nonzero=True)
    m = _check_count(m, "m")
    out = np.zeros(max(aa.size, m + bb.size))
    out[: aa.size] += aa
    out[m : m + bb.size] -= bb
    return out, aa.copy()


def freq_response(b: ArrayLike, a: ArrayLike, omegas_eval: ArrayLike) -> ComplexArray:
    """Frequency response of ``b/a`` at ``z^-1 = exp(-j omega)``.

    Parameters
    ----------
    b, a : array_like
        Filter coefficients, ascending powers of ``z^-1``.
    omegas_eval : array_like
        Evaluation frequencies in rad/sample (any real values).

    Returns
    -------
    numpy.ndarray
        Complex response, same shape as ``omegas_eval`` (Horner evaluation).
    """
    bb = _check_poly(b, "b")
    aa = _check_poly(a, "a", lead_nonzero=True)
    we = _check_eval(omegas_eval)
    x = np.exp(-1j * we)
    return np.polyval(bb[::-1], x) / np.polyval(aa[::-1], x)


def _check_eval(omegas_eval: ArrayLike) -> NDArray[np.float64]:
    try:
        we = np.asarray(omegas_eval, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("omegas_eval must be an array of real frequencies") from None
    if not np.all(np.isfinite(we)):
        raise ValueError("omegas_eval must be finite")
    return we


def freq_response_blocks(
    blocks: Sequence[tuple[ArrayLike, ArrayLike]], omegas_eval: ArrayLike
) -> ComplexArray:
    """Frequency response of a cascade: the product of the blocks' responses.

    Parameters
    ----------
    blocks : sequence of (b, a)
        Cascade blocks (any order each), ascending powers of ``z^-1``.
    omegas_eval : array_like
        Evaluation frequencies in rad/sample.

    Returns
    -------
    numpy.ndarray
        Complex response, same shape as ``omegas_eval``.
    """
    blks = _check_blocks(blocks)
    we = _check_eval(omegas_eval)
    x = np.exp(-1j * we)
    h = np.ones(we.shape, dtype=complex)
    for b, a in blks:
        h *= np.polyval(b[::-1], x) / np.polyval(a[::-1], x)
    return h


def sensitivity_response(
    blocks: Sequence[tuple[ArrayLike, ArrayLike]], m: int, omegas_eval: ArrayLike
) -> ComplexArray:
    """``1 - e^{-j m omega} Q(e^{-j omega})`` with ``Q`` given as a cascade.

    Parameters
    ----------
    blocks : sequence of (b, a)
        Cascade of the Q filter.
    m : int
        Delay, ``>= 0``.
    omegas_eval : array_like
        Evaluation frequencies in rad/sample.

    Returns
    -------
    numpy.ndarray
        Complex response of the disturbance-rejection factor.
    """
    m = _check_count(m, "m")
    we = _check_eval(omegas_eval)
    return 1.0 - np.exp(-1j * m * we) * freq_response_blocks(blocks, we)


def blocks_to_sos(blocks: Sequence[tuple[ArrayLike, ArrayLike]]) -> FloatArray:
    """Second-order sections of a cascade, factoring each block separately.

    Each block ``(b, a)`` is normalised by ``a[0]``; its numerator and
    denominator are factored (roots, never by expanding the whole product)
    into sections of order <= 2, which are paired in order and padded with
    ``[1, 0, 0]``.  The block gain goes to its first section.

    Parameters
    ----------
    blocks : sequence of (b, a)
        Cascade blocks, ascending powers of ``z^-1``.

    Returns
    -------
    numpy.ndarray
        ``(L, 6)`` array, rows ``[b0, b1, b2, 1, a1, a2]`` as used by
        :func:`scipy.signal.sosfilt`.
    """
    rows: list[FloatArray] = []
    for b, a in _check_blocks(blocks):
        b = b / a[0]
        a = a / a[0]
        gb, nsec = _real_sections(b)
        _, dsec = _real_sections(a)
        count = max(len(nsec), len(dsec), 1)
        one = np.array([1.0, 0.0, 0.0])
        for i in range(count):
            nb = _pad3(nsec[i]) if i < len(nsec) else one.copy()
            da = _pad3(dsec[i]) if i < len(dsec) else one.copy()
            if i == 0:
                nb = nb * gb
            rows.append(np.concatenate([nb, da]))
    return np.vstack(rows)


def sos_to_blocks(sos: ArrayLike) -> Blocks:
    """Split an ``(L, 6)`` sos array into ``(b, a)`` blocks."""
    s = np.asarray(sos, dtype=float)
    if s.ndim != 2 or s.shape[1] != 6 or s.shape[0] == 0:
        raise ValueError(f"sos must be an (L, 6) array, got shape {s.shape}")
    return [(row[:3].copy(), row[3:].copy()) for row in s]


def expand_blocks(blocks: Sequence[tuple[ArrayLike, ArrayLike]]) -> Filter:
    """Expanded ``(b, a)`` of a cascade (for small orders or checks only).

    Exact trailing zeros (from padding first-order sections) are removed.
    """
    blks = _check_blocks(blocks)
    b = _pmul(*[bk for bk, _ in blks])
    a = _pmul(*[ak for _, ak in blks])
    return _trim(b), _trim(a)


def _trim(p: FloatArray) -> FloatArray:
    nz = np.flatnonzero(p)
    return p[: nz[-1] + 1].copy() if nz.size else p[:1].copy()


def blocks_poles(blocks: Sequence[tuple[ArrayLike, ArrayLike]]) -> ComplexArray:
    """z-plane poles of a cascade (roots of each block's denominator)."""
    poles = [np.roots(np.trim_zeros(a, "b")) for _, a in _check_blocks(blocks)]
    return np.concatenate(poles).astype(complex) if poles else np.zeros(0, complex)


# --------------------------------------------------------------------------
# adaptive use: Q filter straight from the adaptation parameters
# --------------------------------------------------------------------------
def q_blocks_from_params(
    theta: ArrayLike,
    alpha: float,
    m: int,
    design: Design = "multi",
    q0_blocks: int = 0,
    on_invalid: OnInvalid = "clip",
) -> Blocks:
    """Q-filter cascade from the adaptation parameters ``theta = [a_1..a_n]``.

    Meant for per-sample updates in adaptive DOBs: ``theta`` is mapped to
    frequencies with :func:`frequencies_from_params` (``on_invalid`` as
    there; with ``"clip"`` an out-of-band ``theta`` gives tones clamped to
    ``[0, pi]``, so the Q filter stays stable with poles at radius
    ``alpha``), then the chosen design is built in cascade form.  Tones at
    exactly ``0`` or ``pi`` are accepted here.

    Parameters
    ----------
    theta : array_like
        ``n`` parameters.
    alpha : float
        Damping factor in ``(0, 1)``.
    m : int
        Delay, ``>= 0``.
    design : {"multi", "direct", "fir"}, optional
        Which design (default multi-Q).
    q0_blocks : int, optional
        Number of ``Q0`` blocks for ``design="multi"``.
    on_invalid : {"clip", "nan", "raise"}, optional
        Passed to :func:`frequencies_from_params`; ``"nan"`` is treated as
        ``"raise"`` here (a filter cannot have NaN tones).

    Returns
    -------
    list of (b, a)
        Cascade blocks of order <= 2.
    """
    al = _check_alpha(alpha)
    m = _check_count(m, "m")
    q = _check_count(q0_blocks, "q0_blocks")
    if design not in ("multi", "direct", "fir"):
        raise ValueError(f"design must be 'multi', 'direct' or 'fir', got {design!r}")
    mode: OnInvalid = "raise" if on_invalid == "nan" else on_invalid
    w = _check_omegas(frequencies_from_params(theta, on_invalid=mode), "theta tones", closed=True)
    if design == "multi":
        return _multi_q_blocks(w, al, m, q)
    if design == "direct":
        return _direct_q_blocks(w, al, m)
    if m == 0:
        return _identity_blocks()
    qnum, _, _ = _q_cascade(w, 0.5, m, "fir", 0, 0)
    return _blocks_from(qnum[0, : 2 * w.size], [])


def q_sos_from_params(
    theta: ArrayLike,
    alpha: float,
    m: int,
    design: Design = "multi",
    q0_blocks: int = 0,
    on_invalid: OnInvalid = "clip",
) -> FloatArray:
    """``blocks_to_sos(q_blocks_from_params(...))``: sos rows of the Q filter."""
    return blocks_to_sos(q_blocks_from_params(theta, alpha, m, design, q0_blocks, on_invalid))


# --------------------------------------------------------------------------
# analysis helpers
# --------------------------------------------------------------------------
def notch_band(
    blocks: Sequence[tuple[ArrayLike, ArrayLike]],
    m: int,
    omega_center: float,
    level: float = 1.0 / np.sqrt(2.0),
    grid: int = 20001,
) -> tuple[float, float]:
    """Edges of the stop band of ``|1 - z^-m Q|`` around one tone.

    The stop band is the connected interval around ``omega_center`` where
    ``|1 - e^{-j m w} Q(e^{-j w})| < level`` (default ``1/sqrt(2)``: the
    -3 dB width).  The edges are bracketed on a grid and refined by Brent's
    method; an edge that is not crossed before ``0`` or ``pi`` is returned as
    that boundary.

    Parameters
    ----------
    blocks : sequence of (b, a)
        Cascade of the Q filter.
    m : int
        Delay, ``>= 0``.
    omega_center : float
        A tone of the design, in ``(0, pi)``.
    level : float, optional
        Positive linear magnitude threshold.
    grid : int, optional
        Number of grid points on each side.

    Returns
    -------
    (low, high) : tuple of float
        Band edges in rad/sample; the width is ``high - low``.
    """
    blks = _check_blocks(blocks)
    m = _check_count(m, "m")
    wc = float(_check_omegas(omega_center, "omega_center")[0])
    if not (np.isfinite(level) and level > 0.0):
        raise ValueError(f"level must be a positive magnitude, got {level!r}")

    def excess(wv: ArrayLike) -> NDArray[np.float64]:
        return np.abs(sensitivity_response(blks, m, wv)) - level

    edges = []
    for end in (0.0, np.pi):
        ws = np.linspace(wc, end, grid)
        above = np.flatnonzero(excess(ws) >= 0.0)
        if above.size == 0:
            edges.append(end)
            continue
        i = int(above[0])
        lo, hi = ws[i - 1], ws[i]
        edges.append(brentq(lambda v: float(excess(v)), lo, hi, xtol=1e-14) if i > 0 else ws[0])
    return float(edges[0]), float(edges[1])


def peak_amplification(
    blocks: Sequence[tuple[ArrayLike, ArrayLike]], m: int, grid: int = 65537
) -> tuple[float, float]:
    """Largest ``|1 - z^-m Q|`` over ``[0, pi]`` (waterbed peak).

    Parameters
    ----------
    blocks : sequence of (b, a)
        Cascade of the Q filter.
    m : int
        Delay, ``>= 0``.
    grid : int, optional
        Grid size before the local (bounded Brent) refinement.

    Returns
    -------
    (omega_peak, magnitude) : tuple of float
        Location (rad/sample) and linear value of the maximum.
    """
    blks = _check_blocks(blocks)
    m = _check_count(m, "m")
    ws = np.linspace(0.0, np.pi, grid)
    mag = np.abs(sensitivity_response(blks, m, ws))
    i = int(np.argmax(mag))
    lo, hi = ws[max(i - 1, 0)], ws[min(i + 1, grid - 1)]
    res = minimize_scalar(lambda v: -float(np.abs(sensitivity_response(blks, m, v))),
                          bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    if -res.fun > mag[i]:
        return float(res.x), float(-res.fun)
    return float(ws[i]), float(mag[i])
