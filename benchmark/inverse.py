r"""Optimal stable nominal inverse of the secondary path (Chen & Tomizuka 2013, eq. 7).

The disturbance observer needs a stable filter :math:`M(z^{-1}) \approx z^{-m}P^{-1}`
over the disturbance band.  Eq. (7) of the paper asks for

.. math::

    \min_{M \in \mathcal S}\;
    \left\| \begin{bmatrix} W_1 (M P - z^{-m}) \\ W_2 M P \end{bmatrix} \right\|_\infty ,

with :math:`W_1` emphasising the band where the model must be matched and :math:`W_2`
a high-pass "gain constraint" on :math:`MP`, followed by model reduction.

Route chosen: a convex frequency-domain design (fixed stable poles, LP)
-----------------------------------------------------------------------
``M`` is parametrised linearly as

.. math::  M(z) = d + c^\top (zI - A)^{-1} b ,

where ``(A, b)`` is a fixed, input-normal (orthonormal, Takenaka-Malmquist) basis built as
a cascade of first- and second-order all-pass sections with prescribed poles, and
``(c, d)`` are free.  Then :math:`W_1(MP - z^{-m})` and :math:`W_2 MP` are *affine* in
``(c, d)`` at every frequency, and the minimax problem over a dense frequency grid is a
convex program.  Each modulus constraint :math:`|x| \le t` is replaced by the
``L``-sided polygon :math:`\mathrm{Re}(x e^{-j 2\pi l/L}) \le t`, which makes it a linear
program solved by HiGHS (:func:`scipy.optimize.linprog`); the polygon under-estimates a
modulus by at most a factor :math:`\cos(\pi/L)` (1.9 % for the default ``L = 16``).
``method="lawson"`` instead minimises the exact stacked 2-norm of eq. (7) at every
frequency by Lawson's iteratively reweighted least squares.  The LP form minimises the
larger of the rows, which is within a factor :math:`\sqrt{\text{rows}}` of the stacked
norm -- the usual mixed-sensitivity surrogate.

Basis poles.  Stable zeros of ``P`` and the mirror images :math:`1/\bar z` of its
non-minimum-phase zeros, both limited to frequencies up to ``pole_fmax``, plus
``n_fir`` poles at the origin (an FIR part).  Zeros on the unit circle (``P`` has an
exact double zero at ``z = 1``) are not inverted.  Every pole is radially clipped to
``|p| <= r_max`` (default 0.995: the slowest mode of ``M`` decays with a time constant
of at most 200 samples, 0.25 s at 800 Hz), so **stability with that margin holds by
construction** -- no a-posteriori check or stabilisation is needed.

Why not route (a), ``hinfsyn`` after a bilinear transform?  python-control's
``hinfsyn`` is continuous-time only (``dico = 'C'``), which the bilinear map would fix
exactly, but the generalised plant of eq. (7) violates the standard assumptions: its
``P12 = [W1 P; W2 P]`` has the double zero of ``P`` at ``z = 1`` (``s = 0``, on the
imaginary axis) and zeros at ``|z| = 1.0027`` (98.5 Hz) and ``1.0035`` (374 Hz), only
3e-3 off the unit circle.  The Riccati solutions of the gamma iteration are then
ill-conditioned or fail, and regularising those zeros changes the problem.  The convex
route is deterministic, needs no slycot, accepts magnitude-only weights, keeps the
margin by construction and evaluates everything in factored form (cascade or zpk),
never as an expanded high-order polynomial.  Its price: the optimum is over the span of
the chosen basis, not over all of :math:`\mathcal S` (on the GIPSA path the cost drops
only from 0.039 to 0.035 when 16 more basis poles are added), and it is computed on a
grid (reports re-evaluate on a 10x finer grid).

Default weights and why ``W1`` is a band indicator.  At each zero :math:`z_0` of ``P``
outside the unit circle the error :math:`E = MP - z^{-m}` is pinned to
:math:`E(z_0) = -z_0^{-m}`; for the 98.5-Hz zero :math:`|E| \approx 1` on the unit
circle near 98.5 Hz, 3.5 Hz above the band edge.  A rational band-pass ``W1`` of
moderate order is still large there (a 4th- or 8th-order Butterworth 50-95 Hz
band-pass has ``|W1(98.5 Hz)| = 0.62`` or ``0.53``) and then bounds the cost from below:
designs with such weights leave errors of 0.5-0.9 over the band.  Since only ``|W1|`` enters the LP,
the default ``W1`` is the ideal band weight, 1 on 50-95 Hz and 0 elsewhere
(:class:`BandWeight`).  Outside the band ``E`` is held by ``W2`` through
:math:`|E| \le |MP| + 1`.  The default ``W2`` is a column of two rows, a 2nd-order
Butterworth high-pass at 150 Hz and a 2nd-order low-pass at 25 Hz, both with gain 0.05
(:class:`ButterworthWeight`): the ratio of the band error to the out-of-band gain of
``MP`` is the design's trade-off knob.  An optional ``w3`` bounds ``|M|`` itself.

Other bands: ``band_hz=(lo, hi)`` derives the weights not given explicitly from the band
(:func:`default_weights`): ``W1 = BandWeight(lo, hi)``, ``W2`` the same two rows with
corners scaled with the band, high-pass at ``hi * 150/95`` (clipped to ``0.45 fs``; the
band must end below ``0.45 fs``) and low-pass at ``lo * 25/50``.  ``band_hz=(50, 95)``
reproduces :data:`DEFAULT_W1`, :data:`DEFAULT_W2` and the default design bit for bit.

Plants with poles on or outside the unit circle
-----------------------------------------------
A rigid-body stage is a double integrator, ZOH-discretised
:math:`G = k T^2/2\; z^{-1}(1 + z^{-1})/(1 - z^{-1})^2`: ``|P| = inf`` at DC and
:math:`z^{-m}/P` has a double zero at ``z = 1`` that ``M`` must reproduce.  The poles
``p_i`` of ``P`` with ``|p_i| >= 1 - 1e-6`` (a tolerance on the modulus: lightly damped
modes with ``|p| < 1 - 1e-6`` stay in ``P``) are factored out,

.. math::  D_u(z^{-1}) = \prod_i (1 - p_i z^{-1}), \qquad P_s = P D_u ,

``P_s`` stable.  The cancellation is exact: in zpk form the poles are removed from the
list of ``P`` (``D_u`` contributes one pole at the origin each), no polynomial is divided
or expanded.  ``M_s`` is designed for ``P_s`` with the same weights, grid and basis
construction (``W3`` rows weight ``M_s D_u``), and ``M = M_s D_u``: it has a zero at each
``p_i`` and a pole at the origin per ``p_i``, so ``M P = M_s P_s`` exactly and ``M`` is
stable by construction, and every quantity of the LP is computed from ``P_s`` (finite on
the whole circle).  ``zeros``, ``poles``, ``gain``, ``sos`` and ``state_space`` are those
of the full ``M`` (the realisation is ``D_u``'s first- and second-order FIR sections
followed by ``M_s``'s basis; it is no longer input-normal).  A multiple pole comes out of
:func:`numpy.roots` split by about ``eps**(1/k)`` (``1 +- 2e-8`` for the double
integrator); the factored poles closer than 1e-4 to each other are replaced by their
centroid (accurate to about ``eps``), so the zeros of ``M`` sit at ``z = 1`` to rounding.
``info`` records ``n_factored_poles``, ``factored_poles`` (``z`` plane) and
``factored_poles_hz``.  A plant that also has a zero at a factored pole (a cancelled
unstable or marginal mode) is rejected with :class:`ModelError`; remove the common
factor.  Choose ``m`` at least the relative degree of ``P``, else ``z^{-m}/P`` is
improper and the band error grows (0.048 -> 0.055 for a delayed double integrator with a
600-Hz mode, relative degree 3, at ``m = 2``); relative degree + 1 (``m = 2`` for the
plain double integrator) costs nothing measurable.  :func:`inverse_report` evaluates
``M P`` as ``(M / D_u) P_s``.  Note that ``P_s`` of the ZOH double integrator has its
zero at ``z = -1`` (not inverted): nothing in eq. (7) limits ``|M|`` near Nyquist
(``|M| = 3.4e8``, 1000 times its in-band peak, for ``k = 1`` at 2.5 kHz); a ``w3`` trades
that against band error.

Model reduction.  With ``order`` given, square-root balanced truncation of the
full-order solution (whose basis is input-normal, so only the observability Gramian is
needed) selects the ``order`` dominant poles.  Plain truncation of ``M`` ignores that
only ``M P`` over the band matters and loses most of the accuracy on the GIPSA path
(max error 0.54 over 50-95 Hz at order 23), so the numerator is then re-optimised by the same LP
with those poles fixed (radially clipped to ``r_max``; discrete balanced truncation
preserves stability, the clip keeps the margin).  The re-fit is convex and can only
lower the weighted cost of the truncated model.

Conventions: coefficient arrays in ascending powers of ``z^-1``; frequencies in Hz with
``fs`` explicit; zeros/poles are in the ``z`` plane (scipy's ``zpk`` convention) and SOS
rows are ``[b0 b1 b2 1 a1 a2]`` in powers of ``z^-1``.

The official GIPSA files are all-rights-reserved: load them at run time
(:func:`scipy.io.loadmat`) and never copy their coefficients into this repository.
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, Union

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray
from scipy import signal
from scipy.optimize import linprog, minimize_scalar

from .errors import ModelError

__all__ = [
    "BandWeight",
    "ButterworthWeight",
    "Weight",
    "DEFAULT_W1",
    "DEFAULT_W2",
    "default_weights",
    "InverseDesign",
    "design_nominal_inverse",
    "inverse_report",
    "bandpass_prefilter",
    "format_report",
    "zpk_from_tf",
    "zpk_freq_response",
]

ComplexArray = NDArray[np.complex128]
FloatArray = NDArray[np.float64]

_UNIT_CIRCLE_TOL = 1e-6
"""Zeros of P with ``abs(abs(z) - 1) < _UNIT_CIRCLE_TOL`` are not inverted."""

_REAL_POLE_TOL = 1e-6
"""Complex poles with imaginary part below this are treated as two real poles."""


# ----------------------------------------------------------------------------- weights
class Weight(Protocol):
    """A frequency weight: only its magnitude on the unit circle enters the design."""

    def magnitude(self, f_hz: ArrayLike, fs: float) -> FloatArray:
        """Return ``|W(e^{j 2 pi f / fs})|`` at the frequencies ``f_hz`` (Hz)."""
        ...


@dataclass(frozen=True)
class BandWeight:
    """Ideal band-emphasis weight: ``gain`` on ``[f_lo, f_hi]`` Hz, ``floor`` elsewhere.

    Parameters
    ----------
    f_lo, f_hi : float
        Band edges in Hz, ``0 <= f_lo < f_hi``.
    gain : float
        Weight inside the band.
    floor : float
        Weight outside the band (0: the band error alone is weighted).
    """

    f_lo: float = 50.0
    f_hi: float = 95.0
    gain: float = 1.0
    floor: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.f_lo < self.f_hi):
            raise ValueError(f"BandWeight: need 0 <= f_lo < f_hi, got {self.f_lo}, {self.f_hi}")
        if self.gain < 0 or self.floor < 0:
            raise ValueError("BandWeight: gain and floor must be >= 0")

    def magnitude(self, f_hz: ArrayLike, fs: float) -> FloatArray:
        """Return the weight magnitude at ``f_hz`` (Hz); ``fs`` is unused."""
        f = np.asarray(f_hz, dtype=float)
        inside = (f >= self.f_lo) & (f <= self.f_hi)
        return np.where(inside, float(self.gain), float(self.floor))

    def dense_region(self) -> tuple[float, float]:
        """Return the band in Hz, where the design grid is refined."""
        return (self.f_lo, self.f_hi)


@dataclass(frozen=True)
class ButterworthWeight:
    """``gain`` times a digital Butterworth filter (:func:`scipy.signal.butter`).

    Parameters
    ----------
    btype : {"lowpass", "highpass", "bandpass", "bandstop"}
        Filter type.
    f_hz : float or (float, float)
        -3 dB corner frequency (or pair of corners) in Hz.
    order : int
        Butterworth prototype order (a band filter has twice this order).
    gain : float
        Multiplier (linear).
    """

    btype: Literal["lowpass", "highpass", "bandpass", "bandstop"]
    f_hz: float | tuple[float, float]
    order: int = 2
    gain: float = 1.0

    def __post_init__(self) -> None:
        if self.btype not in ("lowpass", "highpass", "bandpass", "bandstop"):
            raise ValueError(f"ButterworthWeight: unknown btype {self.btype!r}")
        if int(self.order) < 1:
            raise ValueError("ButterworthWeight: order must be >= 1")
        if self.gain < 0:
            raise ValueError("ButterworthWeight: gain must be >= 0")

    def sos(self, fs: float) -> FloatArray:
        """Return the unit-gain Butterworth filter as second-order sections."""
        return signal.butter(int(self.order), self.f_hz, self.btype, fs=fs, output="sos")

    def magnitude(self, f_hz: ArrayLike, fs: float) -> FloatArray:
        """Return ``gain * |H(e^{j 2 pi f / fs})|`` at ``f_hz`` (Hz)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        _, h = signal.sosfreqz(self.sos(fs), worN=f, fs=fs)
        return (self.gain * np.abs(h)).reshape(np.shape(f_hz))

    def dense_region(self) -> tuple[float, float]:
        """Return the span of the corner frequencies in Hz."""
        c = np.atleast_1d(np.asarray(self.f_hz, dtype=float))
        return (float(c.min()), float(c.max()))


_HP_CLIP = 0.45
"""The default high-pass corner is clipped to ``_HP_CLIP * fs`` (below Nyquist)."""

_W2_GAIN = 0.05
"""Gain of both default ``W2`` rows."""


def _check_band(band_hz: Any, fs: float) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise ValueError(f"band_hz must be a pair (f_lo, f_hi) in Hz, got {band_hz!r}") from None
    if not 0.0 < lo < hi < _HP_CLIP * fs:
        raise ValueError(f"band_hz = ({lo:g}, {hi:g}) Hz: need 0 < f_lo < f_hi < "
                         f"{_HP_CLIP:g} fs = {_HP_CLIP * fs:g} Hz")
    return lo, hi


def default_weights(band_hz: tuple[float, float],
                    fs: float) -> tuple[BandWeight, tuple[ButterworthWeight, ButterworthWeight]]:
    """Default eq. (7) weights for a disturbance band: the GIPSA weights scaled with it.

    ``W1 = BandWeight(lo, hi)`` (1 on the band, 0 elsewhere) and ``W2`` a column of two
    rows of gain 0.05: a 2nd-order Butterworth high-pass at ``hi * 150/95`` and a
    2nd-order low-pass at ``lo * 25/50``.  ``band_hz = (50, 95)`` gives exactly
    :data:`DEFAULT_W1` and :data:`DEFAULT_W2` (150 Hz and 25 Hz).  The high-pass
    corner is clipped to ``0.45 fs`` when ``hi * 150/95`` would exceed it (bands with
    ``hi > 0.285 fs``); the clip always leaves it above ``hi``.

    Parameters
    ----------
    band_hz : (float, float)
        Band edges ``(lo, hi)`` in Hz, ``0 < lo < hi < 0.45 fs``.
    fs : float
        Sampling rate in Hz (used for the check and the clip only).

    Returns
    -------
    w1 : BandWeight
    w2 : (ButterworthWeight, ButterworthWeight)
        High-pass row, low-pass row.

    Raises
    ------
    ValueError
        When ``band_hz`` is not a pair with ``0 < lo < hi < 0.45 fs``.
    """
    fs = float(fs)
    if not fs > 0:
        raise ValueError(f"fs must be > 0, got {fs}")
    lo, hi = _check_band(band_hz, fs)
    # (hi * 150) / 95, not hi * (150 / 95): exactly 150.0 for hi = 95 (same for 25 / 50)
    f_hp = min(hi * 150.0 / 95.0, _HP_CLIP * fs)
    f_lp = lo * 25.0 / 50.0
    return (BandWeight(lo, hi, gain=1.0),
            (ButterworthWeight("highpass", f_hp, order=2, gain=_W2_GAIN),
             ButterworthWeight("lowpass", f_lp, order=2, gain=_W2_GAIN)))


DEFAULT_W1: BandWeight = default_weights((50.0, 95.0), 800.0)[0]
"""Default model-matching weight: 1 on the 50-95 Hz GIPSA disturbance band, 0 elsewhere."""

DEFAULT_W2: tuple[ButterworthWeight, ...] = default_weights((50.0, 95.0), 800.0)[1]
"""Default gain-constraint weight on ``M P`` (a column: high-pass row at 150 Hz, low-pass
row at 25 Hz, both 2nd-order Butterworth with gain 0.05)."""

WeightArg = Union[Weight, Sequence[Weight], None]


def _as_weights(w: WeightArg) -> tuple[Weight, ...]:
    if w is None:
        return ()
    if isinstance(w, str):
        raise TypeError(f"weight must be a Weight, a sequence of them, None or 'default', "
                        f"got {w!r}")
    if hasattr(w, "magnitude"):
        return (w,)  # type: ignore[return-value]
    out = tuple(w)  # type: ignore[arg-type]
    for item in out:
        if not hasattr(item, "magnitude"):
            raise TypeError(f"weight {item!r} has no magnitude(f_hz, fs) method")
    return out


# ------------------------------------------------------------------- zpk helpers
def zpk_from_tf(b: ArrayLike, a: ArrayLike) -> tuple[ComplexArray, ComplexArray, float]:
    """Zeros, poles (z plane) and gain of ``B(z^-1)/A(z^-1)``.

    Parameters
    ----------
    b, a : array_like
        Coefficients in ascending powers of ``z^-1`` (``b[0]`` may be zero).

    Returns
    -------
    z, p : ndarray of complex
        Finite zeros and poles in the ``z`` plane, including those at the origin
        implied by the lengths of ``b`` and ``a``.
    k : float
        Gain such that ``H(z) = k * prod(z - z_i) / prod(z - p_i)``.
    """
    b = np.atleast_1d(np.asarray(b, dtype=float)).ravel()
    a = np.atleast_1d(np.asarray(a, dtype=float)).ravel()
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
        raise ModelError("transfer function: non-finite coefficient")
    if not np.any(b) or not np.any(a):
        raise ModelError("transfer function: all-zero numerator or denominator")
    n = max(b.size, a.size)
    bp = np.r_[b, np.zeros(n - b.size)]
    ap = np.r_[a, np.zeros(n - a.size)]
    # bp, read in descending powers of z, is z^(n-1) B(z^-1): same ratio as B/A.
    z = np.roots(bp).astype(complex)
    p = np.roots(ap).astype(complex)
    k = float(bp[np.flatnonzero(bp)[0]] / ap[np.flatnonzero(ap)[0]])
    return z, p, k


def zpk_freq_response(z: ArrayLike, p: ArrayLike, k: float, f_hz: ArrayLike,
                      fs: float) -> ComplexArray:
    """Frequency response of ``k * prod(z - z_i) / prod(z - p_i)`` at ``f_hz`` (Hz).

    The product is accumulated factor by factor, alternating zeros and poles, so no
    high-order polynomial is ever expanded.
    """
    f = np.asarray(f_hz, dtype=float)
    zz = np.exp(2j * np.pi * f / fs)
    zs = np.asarray(z, dtype=complex).ravel()
    ps = np.asarray(p, dtype=complex).ravel()
    h = np.full(zz.shape, complex(k))
    for i in range(max(zs.size, ps.size)):
        if i < zs.size:
            h = h * (zz - zs[i])
        if i < ps.size:
            h = h / (zz - ps[i])
    return h


def _split_poles(poles: ArrayLike) -> tuple[FloatArray, ComplexArray]:
    """Split a self-conjugate pole set into real poles and upper-half complex poles."""
    p = np.asarray(poles, dtype=complex).ravel()
    real_mask = np.abs(p.imag) <= _REAL_POLE_TOL
    reals = np.sort(p[real_mask].real)
    upper = p[~real_mask & (p.imag > 0)]
    lower = p[~real_mask & (p.imag < 0)]
    if upper.size != lower.size:
        raise ModelError("pole set is not closed under conjugation")
    return reals, upper[np.argsort(np.angle(upper))]


def _clip_radius(poles: ArrayLike, r_max: float) -> ComplexArray:
    p = np.asarray(poles, dtype=complex).ravel()
    r = np.abs(p)
    scale = np.where(r > r_max, r_max / np.where(r > 0, r, 1.0), 1.0)
    return p * scale


# ----------------------------------------- poles on or outside the unit circle
_FACTOR_TOL = 1e-6
"""Poles of P with ``|p| >= 1 - _FACTOR_TOL`` are factored out of the design (see the
module docstring); the tolerance is on the modulus, i.e. relative to the unit circle."""

_CLUSTER_TOL = 1e-4
"""Factored poles closer than this are one multiple pole, replaced by their centroid."""

_CANCEL_TOL = 1e-6
"""A plant zero within ``_CANCEL_TOL * max(1, |p|)`` of a factored pole ``p`` is a
pole-zero cancellation on or outside the unit circle (rejected); an inverse zero that
close to it cancels it in :func:`inverse_report`."""


def _cluster_centroids(p: ComplexArray) -> ComplexArray:
    """Replace each cluster (single linkage, ``_CLUSTER_TOL``) by its centroid, repeated.

    A multiple root comes out of :func:`numpy.roots` split by about ``eps**(1/k)``
    (``1 +- 2e-8`` for the double integrator's pole at ``z = 1``); the centroid of the
    cluster is accurate to about ``eps``.  Conjugate symmetry is restored exactly.
    """
    p = np.asarray(p, dtype=complex).ravel()
    n = p.size
    label = np.arange(n)
    for i in range(n):  # single linkage by repeated relabelling (n is small)
        for j in range(i + 1, n):
            if abs(p[i] - p[j]) <= _CLUSTER_TOL:
                old, new = max(label[i], label[j]), min(label[i], label[j])
                label[label == old] = new
    reals, uppers = [], []
    for lab in np.unique(label):
        members = p[label == lab]
        c = complex(np.mean(members))
        mirror = label[int(np.argmin(np.abs(p - np.conj(members[0]))))]
        if mirror == lab:  # a self-conjugate cluster: its centroid is real
            reals += [c.real] * members.size
        elif c.imag > 0:
            uppers += [c] * members.size
    up = np.array(uppers, dtype=complex)
    out = np.r_[np.array(reals, dtype=float).astype(complex), up, up.conj()]
    if out.size != n:
        raise ModelError("plant poles on or outside the unit circle are not closed under "
                         "conjugation")
    return out[np.lexsort((out.imag, np.abs(np.angle(out)), -np.abs(out)))]


def _factor_plant(zp: ComplexArray, pp: ComplexArray,
                  fs: float) -> tuple[ComplexArray, ComplexArray]:
    """Split the poles of ``P`` for the design of ``P_s = P D_u``.

    Returns ``(ps, pu)``: the poles of ``P_s`` (the plant's poles with
    ``|p| < 1 - _FACTOR_TOL``, plus one pole at the origin per factored pole, since
    ``D_u(z^-1) = prod(1 - p_i z^-1) = prod(z - p_i) / z^len(pu)``) and the factored
    poles ``pu`` (cluster centroids).  The factored poles are removed from the list,
    never divided out numerically.  Raises :class:`ModelError` when a factored pole is
    also a zero of ``P`` (a hidden unstable mode that ``M`` could not cancel).
    """
    unstable = np.abs(pp) >= 1.0 - _FACTOR_TOL
    pu = _cluster_centroids(pp[unstable])
    for p in pu:
        if zp.size and np.min(np.abs(zp - p)) <= _CANCEL_TOL * max(1.0, abs(p)):
            raise ModelError(
                f"plant has a zero and a pole both at z = {p:.6g} "
                f"({abs(np.angle(p)) * fs / (2 * np.pi):.6g} Hz, |z| = {abs(p):.6g}): remove "
                f"the common factor from b and a (a cancelled pole on or outside the unit "
                f"circle cannot be inverted)")
    ps = np.r_[pp[~unstable], np.zeros(pu.size, complex)]
    return ps, pu


def _fir_state_space(pu: ComplexArray) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """``(A, b, c, d)`` of ``D_u(z^-1) = prod(1 - p z^-1)`` as a cascade of FIR sections.

    One section per real pole, ``1 - p z^-1``, and per conjugate pair,
    ``1 - 2 Re(p) z^-1 + |p|^2 z^-2``: no polynomial of higher degree is expanded.
    """
    reals, upper = _split_poles(pu)
    sections = []
    for p in reals:
        sections.append((np.zeros((1, 1)), np.array([1.0]), np.array([-float(p)]), 1.0))
    for p in upper:
        sections.append((np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1.0, 0.0]),
                         np.array([-2.0 * p.real, abs(p) ** 2]), 1.0))
    ss = (np.zeros((0, 0)), np.zeros(0), np.zeros(0), 1.0)
    for sec in sections:
        ss = _series(ss, sec)
    return ss


def _series(first: tuple, second: tuple) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """SISO series connection ``u -> first -> second`` of ``(A, b, c, d)`` (1-D b, c)."""
    a1, b1, c1, d1 = first
    a2, b2, c2, d2 = second
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.zeros((n1 + n2, n1 + n2))
    a[:n1, :n1] = a1
    a[n1:, :n1] = np.outer(b2, c1)
    a[n1:, n1:] = a2
    return (a, np.r_[b1, b2 * d1], np.r_[d2 * c1, c2], float(d2 * d1))


# --------------------------------------------------------------- orthonormal basis
class _OrthonormalBasis:
    """Cascade of balanced all-pass sections: states are orthonormal in H2.

    The states ``x`` of ``x+ = A x + b u`` give the basis functions
    ``(zI - A)^{-1} b``; the cascade's system matrix is orthogonal, so the
    controllability Gramian is the identity (input-normal realisation).
    """

    def __init__(self, poles: ArrayLike):
        reals, upper = _split_poles(poles)
        self.sections: list[tuple[FloatArray, FloatArray, FloatArray, float]] = []
        for p in reals:
            s = np.sqrt(max(1.0 - p * p, 0.0))
            self.sections.append((np.array([[p]]), np.array([s]), np.array([s]), -float(p)))
        for p in upper:
            a1, a2 = -2.0 * p.real, abs(p) ** 2
            a0 = np.array([[-a1, -a2], [1.0, 0.0]])
            b0 = np.array([1.0, 0.0])
            # all-pass (a2 z^2 + a1 z + 1)/(z^2 + a1 z + a2) = a2 + c0 (zI - a0)^-1 b0
            c0 = np.array([a1 * (1.0 - a2), 1.0 - a2 * a2])
            gram = sla.solve_discrete_lyapunov(a0, np.outer(b0, b0))
            lc = np.linalg.cholesky(0.5 * (gram + gram.T))
            li = np.linalg.inv(lc)
            self.sections.append((li @ a0 @ lc, li @ b0, c0 @ lc, float(a2)))
        self.poles = np.r_[reals.astype(complex), upper, upper.conj()]
        self.n = int(reals.size + 2 * upper.size)

    def state_space(self) -> tuple[FloatArray, FloatArray]:
        """Return ``(A, b)`` of the cascade (``b`` as a 1-D array)."""
        n = self.n
        a = np.zeros((n, n))
        b = np.zeros(n)
        cu = np.zeros(n)  # section input = cu @ x + du * u
        du = 1.0
        i = 0
        for ai, bi, ci, di in self.sections:
            k = ai.shape[0]
            s = slice(i, i + k)
            a[s, :] += np.outer(bi, cu)
            a[s, s] += ai
            b[s] = bi * du
            cn = di * cu
            cn[s] += ci
            cu, du = cn, di * du
            i += k
        return a, b

    def freq_response(self, f_hz: ArrayLike, fs: float) -> ComplexArray:
        """Return the basis functions at ``f_hz`` (Hz), shape ``(n, len(f_hz))``."""
        zz = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float).ravel() / fs)
        u = np.ones_like(zz)
        rows = []
        for ai, bi, ci, di in self.sections:
            if ai.shape[0] == 1:
                x = (bi[0] * u / (zz - ai[0, 0]))[None, :]
            else:
                (p, q), (r, s) = ai
                det = (zz - p) * (zz - s) - q * r
                x0 = ((zz - s) * bi[0] + q * bi[1]) / det
                x1 = (r * bi[0] + (zz - p) * bi[1]) / det
                x = np.vstack([x0 * u, x1 * u])
            rows.append(x)
            u = ci @ x + di * u
        return np.vstack(rows) if rows else np.zeros((0, zz.size), complex)


# -------------------------------------------------------------------- solvers
def _whiten(blocks: list[ComplexArray], rtol: float = 1e-10) -> FloatArray:
    """Map ``theta = T @ eta`` making the stacked real regressors orthonormal."""
    stacked = np.vstack(blocks)
    _, s, vh = np.linalg.svd(np.vstack([stacked.real, stacked.imag]), full_matrices=False)
    keep = int(np.sum(s > rtol * s[0]))
    return vh[:keep].T / s[:keep]


def _solve_lp(blocks: list[ComplexArray], consts: list[ComplexArray],
              sides: int) -> tuple[FloatArray, float]:
    """Minimise ``t`` s.t. ``|B_i theta - c_i| <= t`` row-wise (polygon form)."""
    tmat = _whiten(blocks)
    k = tmat.shape[1]
    rot = np.exp(-2j * np.pi * np.arange(sides) / sides)
    a_rows, b_rows = [], []
    for blk, c in zip(blocks, consts):
        bt = blk @ tmat
        for ph in rot:
            a_rows.append(np.hstack([(bt * ph).real, -np.ones((bt.shape[0], 1))]))
            b_rows.append((c * ph).real)
    cost = np.zeros(k + 1)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=np.vstack(a_rows), b_ub=np.hstack(b_rows),
                  bounds=[(None, None)] * (k + 1), method="highs")
    if res.status != 0:
        raise ModelError(f"inverse design: LP failed ({res.message})")
    return tmat @ res.x[:-1], float(res.x[-1])


def _solve_lawson(blocks: list[ComplexArray], consts: list[ComplexArray],
                  masks: list[NDArray[np.bool_]], n_freq: int,
                  max_iter: int = 2000, rtol: float = 5e-3) -> tuple[FloatArray, float]:
    """Minimise ``max_f sqrt(sum_i |B_i theta - c_i|^2)`` by Lawson's IRLS.

    Stops when the Lawson lower bound ``sqrt(sum_f lam_f e_f^2)`` is within ``rtol`` of
    the current maximum ``max_f e_f``; returns the best iterate.
    """
    tmat = _whiten(blocks)
    reg = np.vstack(blocks) @ tmat
    rhs = np.concatenate(consts)
    fidx = np.concatenate([np.flatnonzero(mk) for mk in masks])
    regr = np.vstack([reg.real, reg.imag])
    rhsr = np.r_[rhs.real, rhs.imag]
    fidx2 = np.r_[fidx, fidx]
    lam = np.full(n_freq, 1.0 / n_freq)
    best_eta, best = np.zeros(tmat.shape[1]), np.inf
    for _ in range(max_iter):
        w = np.sqrt(lam[fidx2])
        rw = regr * w[:, None]
        gram = rw.T @ rw
        gram[np.diag_indices_from(gram)] += 1e-13 * np.trace(gram)
        eta = sla.solve(gram, rw.T @ (rhsr * w), assume_a="pos", check_finite=False)
        e2 = np.bincount(fidx, weights=np.abs(reg @ eta - rhs) ** 2, minlength=n_freq)
        e = np.sqrt(e2)
        emax = float(e.max())
        if emax < best:
            best, best_eta = emax, eta
        lower = float(np.sqrt(np.dot(lam, e2)))  # Lawson lower bound on the minimax
        if best - lower <= rtol * best:
            break
        lam = lam * e
        lam /= lam.sum()
    return tmat @ best_eta, best


def _bt_poles(a: FloatArray, b: FloatArray, c: FloatArray,
              order: int) -> tuple[ComplexArray, FloatArray]:
    """Poles of the order-``order`` balanced truncation of an input-normal ``(a, b, c)``.

    With controllability Gramian ``I`` the Hankel singular values are the square roots
    of the eigenvalues of the observability Gramian ``Q``, and the truncated balanced
    ``A`` is similar to ``U_r^T A U_r`` (``U_r``: dominant eigenvectors of ``Q``).
    """
    q = sla.solve_discrete_lyapunov(a.T, np.outer(c, c))
    w, u = np.linalg.eigh(0.5 * (q + q.T))
    order_idx = np.argsort(w)[::-1]
    w, u = w[order_idx], u[:, order_idx]
    hsv = np.sqrt(np.clip(w, 0.0, None))
    ur = u[:, :order]
    return np.linalg.eigvals(ur.T @ a @ ur), hsv


def _transmission_zeros(a: FloatArray, b: FloatArray, c: FloatArray, d: float) -> ComplexArray:
    """Finite transmission zeros of a SISO ``(a, b, c, d)`` (generalised eigenvalues).

    The zeros do not depend on the scale of ``(c, d)``; when its norm is far from that
    of the (orthogonal-like) basis ``a`` -- outside ``[2^-6, 2^6]``, e.g. ``1e7`` for the
    inverse of a double integrator at 2.5 kHz -- it is rescaled by an exact power of two
    first, which brings the pencil's backward error from ~1e-7 to ~1e-14 relative.
    """
    n = a.shape[0]
    cd_norm = float(np.linalg.norm(np.r_[c, d]))
    if cd_norm > 0:
        k = int(np.round(np.log2(cd_norm)))
        if abs(k) > 6:
            c, d = np.ldexp(c, -k), float(np.ldexp(d, -k))
    sysm = np.block([[a, b[:, None]], [c[None, :], np.array([[d]])]])
    emat = np.zeros((n + 1, n + 1))
    emat[:n, :n] = np.eye(n)
    alpha, beta = sla.eig(sysm, emat, right=False, homogeneous_eigvals=True)
    scale = np.maximum(np.abs(alpha), 1.0)
    finite = np.abs(beta) > 1e-9 * scale
    zeros = alpha[finite] / beta[finite]
    # restore exact conjugate symmetry (LAPACK returns pairs; make them bit-exact)
    tol = 1e-12 * np.maximum(1.0, np.abs(zeros))
    real, upper = zeros[np.abs(zeros.imag) <= tol], zeros[zeros.imag > tol]
    if 2 * upper.size + real.size != zeros.size:
        return zeros
    return np.r_[real.real.astype(complex), upper, upper.conj()]


def _ss_freq_response(a: FloatArray, b: FloatArray, c: FloatArray, d: float,
                      f_hz: ArrayLike, fs: float) -> ComplexArray:
    """Frequency response of a SISO state-space model (Hessenberg form, batched solves)."""
    f = np.asarray(f_hz, dtype=float).ravel()
    zz = np.exp(2j * np.pi * f / fs)
    h, qm = sla.hessenberg(a, calc_q=True)
    bt, ct = qm.T @ b, c @ qm
    out = np.empty(zz.size, complex)
    eye = np.eye(a.shape[0])
    for j in range(0, zz.size, 1024):
        zc = zz[j:j + 1024]
        x = np.linalg.solve(zc[:, None, None] * eye - h,
                            np.broadcast_to(bt, (zc.size, bt.size))[..., None])[..., 0]
        out[j:j + 1024] = x @ ct
    return out + d


# ------------------------------------------------------------------ the design
@dataclass(frozen=True, eq=False)
class InverseDesign:
    """A nominal inverse ``M`` with ``M P ~ z^-m``, in robust (factored) forms.

    Attributes
    ----------
    zeros, poles : ndarray of complex
        Zeros and poles of ``M`` in the ``z`` plane.
    gain : float
        ``M(z) = gain * prod(z - zeros) / prod(z - poles)``.
    sos : ndarray, shape (n_sections, 6)
        The same filter as second-order sections (scipy layout, powers of ``z^-1``).
    m : int
        Delay matched: ``M P ~ z^-m`` over the band.
    fs : float
        Sampling rate in Hz.
    weights : dict
        Weights used (``"w1"``, ``"w2"``, ``"w3"``); empty for a wrapped inverse.
    state_space : tuple of ndarray or None
        ``(A, B, C, D)`` of the design (input-normal basis realisation), or None.
    info : dict
        Design details: method, objective, orders, Hankel singular values, timing.
    label : str
        Name used in reports.
    """

    zeros: ComplexArray
    poles: ComplexArray
    gain: float
    sos: FloatArray
    m: int
    fs: float
    weights: dict[str, Any] = field(default_factory=dict)
    state_space: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None
    info: dict[str, Any] = field(default_factory=dict)
    label: str = "designed"

    @property
    def order(self) -> int:
        """Number of poles of ``M``."""
        return int(np.size(self.poles))

    @property
    def max_pole_modulus(self) -> float:
        """Largest ``|p|`` over the poles of ``M`` (0 for an FIR filter)."""
        return float(np.max(np.abs(self.poles))) if np.size(self.poles) else 0.0

    def is_stable(self, margin: float = 0.0) -> bool:
        """Return True when every pole satisfies ``|p| < 1 - margin``."""
        return self.max_pole_modulus < 1.0 - margin

    def freq_response(self, f_hz: ArrayLike) -> ComplexArray:
        """Complex response ``M(e^{j 2 pi f / fs})`` at ``f_hz`` (Hz), from the zpk form."""
        return zpk_freq_response(self.zeros, self.poles, self.gain, f_hz, self.fs)

    @classmethod
    def from_tf(cls, b: ArrayLike, a: ArrayLike, fs: float, m: int,
                label: str = "given") -> InverseDesign:
        """Wrap a given inverse ``B(z^-1)/A(z^-1)`` (e.g. a published one).

        Parameters
        ----------
        b, a : array_like
            Coefficients in ascending powers of ``z^-1``.
        fs : float
            Sampling rate in Hz.
        m : int
            Delay the inverse is meant to match.
        label : str
            Name used in reports.
        """
        z, p, k = zpk_from_tf(b, a)
        sos = signal.zpk2sos(z, p, k)
        return cls(zeros=z, poles=p, gain=k, sos=sos, m=int(m), fs=float(fs),
                   info={"source": "from_tf"}, label=label)


def _design_grid(fs: float, w1: Sequence[Weight], extra_hz: ArrayLike) -> FloatArray:
    """Coarse grid (fs/1600 step) + fine grid (fs/8000) around W1's band + features."""
    nyq = fs / 2.0
    coarse = np.linspace(0.0, nyq, 801)
    lo, hi = nyq, 0.0
    for w in w1:
        reg = getattr(w, "dense_region", None)
        if reg is not None:
            a, b = reg()
            lo, hi = min(lo, a), max(hi, b)
    parts = [coarse]
    if hi > lo:
        pad = 0.0125 * fs  # 10 Hz at 800 Hz
        a, b = max(0.0, lo - pad), min(nyq, hi + pad)
        parts.append(np.linspace(a, b, max(int(round((b - a) / (fs / 8000))), 2) + 1))
    feats = np.asarray(extra_hz, dtype=float).ravel()
    step = fs / 3200
    parts.append((feats[:, None] + step * np.arange(-2, 3)[None, :]).ravel())
    g = np.unique(np.concatenate(parts))
    return g[(g >= 0.0) & (g <= nyq)]


def _basis_poles_from_plant(zp: ComplexArray, fs: float, r_max: float,
                            pole_fmax: float | None) -> ComplexArray:
    """Stable zeros and mirrored NMP zeros of P (up to ``pole_fmax`` Hz), clipped."""
    out = []
    for z in zp:
        r = abs(z)
        if r < 1e-12 or abs(r - 1.0) < _UNIT_CIRCLE_TOL:
            continue
        if pole_fmax is not None and abs(np.angle(z)) * fs / (2 * np.pi) > pole_fmax:
            continue
        out.append(z if r < 1.0 else 1.0 / np.conj(z))
    return _clip_radius(np.array(out, dtype=complex), r_max)


def design_nominal_inverse(
    b: ArrayLike,
    a: ArrayLike,
    fs: float,
    m: int = 2,
    w1: WeightArg | Literal["default"] = "default",
    w2: WeightArg | Literal["default"] = "default",
    order: int | None = None,
    method: Literal["lp", "lawson"] = "lp",
    *,
    band_hz: tuple[float, float] | None = None,
    w3: WeightArg = None,
    r_max: float = 0.995,
    n_fir: int = 24,
    pole_fmax: float | Literal["auto"] | None = "auto",
    extra_poles: ArrayLike = (),
    polygon_sides: int = 16,
    grid_hz: ArrayLike | None = None,
) -> InverseDesign:
    """Optimal stable inverse of eq. (7), optionally reduced to ``order`` poles.

    Solves ``min over stable M of max_f max(|W1 (M P - z^-m)|, |W2_i M P|, |W3_i M|)``
    (``method="lp"``) or of the stacked 2-norm of those rows (``method="lawson"``) over
    ``M`` in the span of a fixed orthonormal basis with poles ``|p| <= r_max`` (see the
    module docstring for the route and its justification).  Poles of ``P`` on or
    outside the unit circle (``|p| >= 1 - 1e-6``) are factored out first:
    ``M = M_s D_u`` with ``D_u(z^-1) = prod(1 - p_i z^-1)`` and ``M_s`` designed for the
    stable ``P_s = P D_u``, so that ``M P = M_s P_s`` exactly and ``M`` has a zero at
    each such pole (module docstring, "Plants with poles on or outside the unit circle").

    Parameters
    ----------
    b, a : array_like
        Plant ``P = B(z^-1)/A(z^-1)``, ascending powers of ``z^-1``.  Poles anywhere
        (stable, marginal, unstable) are accepted.
    fs : float
        Sampling rate in Hz.
    m : int
        Delay to match: ``M P ~ z^-m`` where ``W1`` is large.  With factored poles a
        sensible choice is the relative degree of ``P`` plus one (2 for the ZOH double
        integrator ``z^-1 (1 + z^-1) / (1 - z^-1)^2``).
    w1 : Weight, sequence of Weight or "default"
        Model-matching weight(s) on ``M P - z^-m``.  "default": the ``W1`` of
        :func:`default_weights` for ``band_hz`` when it is given, else :data:`DEFAULT_W1`.
    w2 : Weight, sequence of Weight, None or "default"
        Gain-constraint weight(s) on ``M P``.  "default": the ``W2`` of
        :func:`default_weights` for ``band_hz`` when it is given, else
        :data:`DEFAULT_W2`; None: no gain constraint.
    order : int, optional
        Number of poles of the returned ``M``.  None keeps the full-order solution
        (``n_fir`` plus the plant-derived poles, plus one pole at the origin per factored
        plant pole).  A smaller value triggers balanced truncation (pole selection) of
        ``M_s`` to ``order - n_factored`` poles and an LP re-fit of the numerator.
    method : {"lp", "lawson"}
        Minimax solver.
    band_hz : (float, float), optional
        Disturbance band in Hz, ``0 < lo < hi < 0.45 fs``; sets the weights not passed
        explicitly (``w1``/``w2`` left at "default") to :func:`default_weights`
        ``(band_hz, fs)``.  ``band_hz=(50, 95)`` gives exactly the default design.
    w3 : Weight or sequence of Weight, optional
        Extra weight(s) bounding ``|M|`` itself (not part of eq. 7; with factored poles
        it bounds the full ``M = M_s D_u``).
    r_max : float
        Largest pole modulus allowed (stability margin ``1 - r_max``).
    n_fir : int
        Number of basis poles at the origin.
    pole_fmax : float, "auto" or None
        Only zeros of ``P`` up to this frequency (Hz) seed basis poles.  "auto": twice
        the upper edge of ``w1``'s band (190 Hz for the default 50-95 Hz); None: all.
    extra_poles : array_like
        Additional basis poles (closed under conjugation), clipped to ``r_max``.
    polygon_sides : int
        Sides of the polygon replacing each modulus constraint (LP method).
    grid_hz : array_like, optional
        Design frequency grid in Hz (default: built from ``fs``, ``w1`` and ``P``).

    Returns
    -------
    InverseDesign
        The inverse ``M`` (zeros, poles, gain, sos and state space all of the full
        ``M``), with ``info`` holding the objective, the full order, the Hankel singular
        values (when reduced), the factored plant poles and the compute time.

    Raises
    ------
    ModelError
        The plant is identically zero or non-finite, or has a zero at one of its poles
        on or outside the unit circle, or the LP fails.
    ValueError
        An invalid argument (``band_hz``, ``order``, ``r_max``, ...).
    """
    t_start = time.perf_counter()
    fs = float(fs)
    if not fs > 0:
        raise ValueError(f"fs must be > 0, got {fs}")
    if int(m) != m or m < 0:
        raise ValueError(f"m must be a non-negative integer, got {m}")
    m = int(m)
    if not 0.0 < r_max < 1.0:
        raise ValueError(f"r_max must lie in (0, 1), got {r_max}")
    if method not in ("lp", "lawson"):
        raise ValueError(f"method must be 'lp' or 'lawson', got {method!r}")
    if order is not None and int(order) < 1:
        raise ValueError(f"order must be >= 1, got {order}")
    if int(n_fir) < 0 or int(polygon_sides) < 4:
        raise ValueError("need n_fir >= 0 and polygon_sides >= 4")
    if band_hz is not None:
        band_w1, band_w2 = default_weights(band_hz, fs)
        band_hz = (band_w1.f_lo, band_w1.f_hi)
    else:
        band_w1, band_w2 = DEFAULT_W1, DEFAULT_W2
    source = "band_hz" if band_hz is not None else "default"
    w1_dflt, w2_dflt = (isinstance(w, str) and w == "default" for w in (w1, w2))
    weights_source = {"w1": source if w1_dflt else "explicit",
                      "w2": source if w2_dflt else "explicit"}
    w1, w2 = (band_w1 if w1_dflt else w1), (band_w2 if w2_dflt else w2)
    w1s, w2s, w3s = _as_weights(w1), _as_weights(w2), _as_weights(w3)
    if not w1s:
        raise ValueError("w1 must contain at least one weight")

    if isinstance(pole_fmax, str):
        if pole_fmax != "auto":
            raise ValueError(f"pole_fmax must be a number, 'auto' or None, got {pole_fmax!r}")
        edges = [w.dense_region()[1] for w in w1s if hasattr(w, "dense_region")]
        pole_fmax = 2.0 * max(edges) if edges else None
    zp, pp, kp = zpk_from_tf(b, a)
    # P_s = P D_u: the poles with |p| >= 1 - tol are dropped (exact cancellation)
    ps, pu = _factor_plant(zp, pp, fs)
    n_u = int(pu.size)
    if order is not None and int(order) <= n_u:
        raise ValueError(f"order = {order} must exceed the {n_u} poles at the origin that "
                         f"M gets from the factored plant poles")

    feats = [np.abs(np.angle(v)) * fs / (2 * np.pi) for v in np.r_[zp, pp] if abs(v) > 0.9]
    f = (np.unique(np.asarray(grid_hz, dtype=float)) if grid_hz is not None
         else _design_grid(fs, w1s, feats))
    pf = zpk_freq_response(zp, ps, kp, f, fs)  # P_s: finite on the whole unit circle
    du = zpk_freq_response(pu, np.zeros(n_u, complex), 1.0, f, fs) if n_u else None
    target = np.exp(-2j * np.pi * f * m / fs)
    rows = ([(w.magnitude(f, fs), "E") for w in w1s] + [(w.magnitude(f, fs), "MP") for w in w2s]
            + [(w.magnitude(f, fs), "M") for w in w3s])

    def solve(poles: ComplexArray) -> tuple[_OrthonormalBasis, FloatArray, float]:
        basis = _OrthonormalBasis(poles)
        phi_m = np.vstack([basis.freq_response(f, fs), np.ones((1, f.size))]).T
        blocks, consts, masks = [], [], []
        for mag, kind in rows:
            mask = mag > 1e-9 * max(float(mag.max()), 1e-300)
            if kind == "M":
                reg = phi_m if du is None else phi_m * du[:, None]
            else:
                reg = phi_m * pf[:, None]
            blocks.append(reg[mask] * mag[mask, None])
            consts.append((target * mag)[mask] if kind == "E"
                          else np.zeros(int(mask.sum()), complex))
            masks.append(mask)
        if method == "lp":
            theta, obj = _solve_lp(blocks, consts, int(polygon_sides))
        else:
            theta, obj = _solve_lawson(blocks, consts, masks, f.size)
        return basis, theta, obj

    poles0 = np.r_[_basis_poles_from_plant(zp, fs, r_max, pole_fmax),
                   np.zeros(int(n_fir), complex),
                   _clip_radius(np.asarray(extra_poles, dtype=complex), r_max)]
    basis, theta, obj = solve(poles0)
    info: dict[str, Any] = {"method": method, "full_order": basis.n + n_u,
                            "objective_full": obj,
                            "r_max": r_max, "n_fir": int(n_fir), "pole_fmax": pole_fmax,
                            "grid_points": int(f.size), "polygon_sides": int(polygon_sides),
                            "band_hz": band_hz, "weights_source": weights_source,
                            "n_factored_poles": n_u, "factored_poles": pu.copy(),
                            "factored_poles_hz": np.abs(np.angle(pu)) * fs / (2 * np.pi),
                            "factor_tol": _FACTOR_TOL}
    order_s = None if order is None else int(order) - n_u
    info["reduced"] = order_s is not None and order_s < basis.n
    if info["reduced"]:
        a_full, b_full = basis.state_space()
        poles_r, hsv = _bt_poles(a_full, b_full, theta[:-1], order_s)
        poles_r = _clip_radius(poles_r, r_max)
        info["hsv"] = hsv
        info["bt_error_bound"] = float(2.0 * hsv[order_s:].sum())
        basis, theta, obj = solve(poles_r)
    a_m, b_m = basis.state_space()
    c_m, d_m = theta[:-1], float(theta[-1])
    poles = basis.poles
    zeros = _transmission_zeros(a_m, b_m, c_m, d_m)
    # gain: match the state-space response in the weighted band
    in_band = rows[0][0] > 0
    fk = f[in_band] if np.any(in_band) else f
    fk = fk[:: max(1, fk.size // 16)]
    h_ss = c_m @ basis.freq_response(fk, fs) + d_m
    h_unit = zpk_freq_response(zeros, poles, 1.0, fk, fs)
    gain = float(np.real(np.vdot(h_unit, h_ss) / np.vdot(h_unit, h_unit)))
    h_check = zpk_freq_response(zeros, poles, gain, fk, fs)
    info["zpk_rel_mismatch"] = float(np.max(np.abs(h_check - h_ss)) / np.max(np.abs(h_ss)))
    info["objective"] = obj
    ss = (a_m, b_m, c_m, d_m)
    if n_u:
        # M = M_s D_u: zeros at the factored poles, as many poles at the origin (same
        # gain); the realisation is D_u's FIR sections followed by M_s's basis.
        info["order_s"] = basis.n
        zeros = np.r_[zeros, pu]
        poles = np.r_[poles, np.zeros(n_u, complex)]
        ss = _series(_fir_state_space(pu), ss)
    info["compute_time_s"] = time.perf_counter() - t_start
    sos = signal.zpk2sos(zeros, poles, gain)
    weights = {"w1": w1s, "w2": w2s, "w3": w3s}
    a_m, b_m, c_m, d_m = ss
    return InverseDesign(zeros=zeros, poles=poles, gain=gain, sos=sos, m=m, fs=fs,
                         weights=weights,
                         state_space=(a_m, b_m[:, None], c_m[None, :], np.array([[d_m]])),
                         info=info)


# ---------------------------------------------------------------------- report
def _refined_max(fun, grid: FloatArray, lo: float, hi: float) -> tuple[float, float]:
    """Max of ``fun`` on ``grid``, refined by a bounded 1-D search around the best point."""
    vals = fun(grid)
    i = int(np.nanargmax(vals))
    best_f, best_v = float(grid[i]), float(vals[i])
    step = float(np.max(np.diff(grid))) if grid.size > 1 else 0.0
    if step > 0:
        a, b = max(lo, best_f - step), min(hi, best_f + step)
        if b > a:
            res = minimize_scalar(lambda x: -float(fun(np.array([x]))[0]), bounds=(a, b),
                                  method="bounded", options={"xatol": 1e-6})
            if res.success and -res.fun > best_v:
                best_f, best_v = float(res.x), float(-res.fun)
    return best_v, best_f


def inverse_report(design: InverseDesign, b: ArrayLike, a: ArrayLike, fs: float,
                   band: tuple[float, float] = (50.0, 95.0),
                   inner_band: tuple[float, float] = (55.0, 90.0)) -> dict[str, Any]:
    """Figures of merit of an inverse ``M`` for the plant ``P = B/A``.

    Parameters
    ----------
    design : InverseDesign
        The inverse (designed, or wrapped with :meth:`InverseDesign.from_tf`).
    b, a : array_like
        Plant coefficients, ascending powers of ``z^-1``.
    fs : float
        Sampling rate in Hz (must equal ``design.fs``).
    band, inner_band : (float, float)
        Frequency ranges in Hz for the model-matching error.

    Returns
    -------
    dict
        ``max_err_band`` and ``max_err_inner`` (max ``|M P - z^-m|``), their frequencies
        (``*_hz``), ``peak_gain_M_db`` / ``peak_gain_M_hz`` (over ``[0, fs/2]``),
        ``peak_MP`` / ``peak_MP_hz``, ``max_pole_modulus``, ``stable``, ``order``,
        ``m``, ``band``, ``inner_band``, ``label``, ``plant_factored_poles`` (plant
        poles with ``|p| >= 1 - 1e-6``) and ``uncancelled_plant_poles`` (those of them
        without a zero of ``M`` within ``1e-6``).

    Notes
    -----
    ``M P`` is evaluated as ``(M / D_u) P_s`` in zpk form, each plant pole on or
    outside the unit circle cancelled against a zero of ``M`` at the same place (the
    designed inverse has one), so it is finite at the pole frequencies (DC for an
    integrator).  An uncancelled pole on the unit circle makes ``M P`` infinite there:
    the corresponding figures are then ``inf`` (never NaN).
    """
    fs = float(fs)
    if abs(fs - design.fs) > 1e-9 * fs:
        raise ValueError(f"fs = {fs} differs from the design's fs = {design.fs}")
    zp, pp, kp = zpk_from_tf(b, a)
    m = design.m
    # M P = (M / D_u) P_s: each plant pole on or outside the unit circle is cancelled
    # against the nearest zero of M (the designed M has a zero there); the uncancelled
    # ones stay poles of M P (|M P| = inf exactly at their frequency).
    ps, pu = _factor_plant(zp, pp, fs)
    mz = np.asarray(design.zeros, dtype=complex).ravel()
    keep = np.ones(mz.size, dtype=bool)
    left = []
    for p in pu:
        d = np.where(keep, np.abs(mz - p), np.inf)
        i = int(np.argmin(d)) if d.size else -1
        if i >= 0 and d[i] <= _CANCEL_TOL * max(1.0, abs(p)):
            keep[i] = False
        else:
            left.append(p)
    m_zeros = mz[keep] if pu.size else design.zeros
    p_zeros = np.r_[zp, np.zeros(pu.size, complex)] if pu.size else zp
    p_poles = np.r_[ps, np.array(left, dtype=complex)] if pu.size else pp

    def mp_resp(f: FloatArray) -> ComplexArray:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return (zpk_freq_response(m_zeros, design.poles, design.gain, f, design.fs)
                    * zpk_freq_response(p_zeros, p_poles, kp, f, fs))

    def _inf_for_nan(x: FloatArray) -> FloatArray:
        return np.where(np.isnan(x), np.inf, x)

    def err(f: FloatArray) -> FloatArray:
        h = mp_resp(f)
        return _inf_for_nan(np.abs(h - np.exp(-2j * np.pi * np.asarray(f) * m / fs)))

    def mag_m(f: FloatArray) -> FloatArray:
        return np.abs(design.freq_response(f))

    def mag_mp(f: FloatArray) -> FloatArray:
        return _inf_for_nan(np.abs(mp_resp(f)))

    out: dict[str, Any] = {"label": design.label, "order": design.order, "m": m,
                           "band": tuple(band), "inner_band": tuple(inner_band),
                           "plant_factored_poles": int(pu.size),
                           "uncancelled_plant_poles": len(left)}
    for key, (lo, hi) in (("band", band), ("inner", inner_band)):
        g = np.linspace(lo, hi, int(round((hi - lo) / 0.01)) + 1)
        v, fv = _refined_max(err, g, lo, hi)
        out[f"max_err_{key}"], out[f"max_err_{key}_hz"] = v, fv
    nyq = fs / 2.0
    feats = [abs(np.angle(p)) * fs / (2 * np.pi) for p in np.r_[design.poles, pp] if abs(p) > 0.5]
    g = np.unique(np.r_[np.linspace(0.0, nyq, 16001), np.clip(feats, 0.0, nyq)])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        v, fv = _refined_max(mag_m, g, 0.0, nyq)
        out["peak_gain_M_db"] = float(20 * np.log10(v)) if v > 0 else -np.inf
        out["peak_gain_M_hz"] = fv
        v, fv = _refined_max(mag_mp, g, 0.0, nyq)
        out["peak_MP"], out["peak_MP_hz"] = v, fv
    out["max_pole_modulus"] = design.max_pole_modulus
    out["stable"] = design.is_stable()
    return out


def format_report(rep: dict[str, Any]) -> str:
    """One-line summary of an :func:`inverse_report` dictionary."""
    (b0, b1), (i0, i1) = rep["band"], rep["inner_band"]
    return (f"{rep['label']}: order {rep['order']}, max|MP - z^-{rep['m']}| = "
            f"{rep['max_err_band']:.4f} over {b0:g}-{b1:g} Hz, {rep['max_err_inner']:.4f} "
            f"over {i0:g}-{i1:g} Hz; peak |M| = {rep['peak_gain_M_db']:.1f} dB at "
            f"{rep['peak_gain_M_hz']:.4g} Hz; peak |MP| = {rep['peak_MP']:.3f} at "
            f"{rep['peak_MP_hz']:.4g} Hz; max |pole| = {rep['max_pole_modulus']:.8f}")


# --------------------------------------------------------------- band-pass filter
def bandpass_prefilter(fs: float, f_lo: float = 50.0, f_hi: float = 95.0,
                       order: int = 6) -> FloatArray:
    """Butterworth band-pass ``f_lo``-``f_hi`` Hz (-3 dB corners) as SOS.

    Parameters
    ----------
    fs : float
        Sampling rate in Hz.
    f_lo, f_hi : float
        Corner frequencies in Hz, ``0 < f_lo < f_hi < fs/2``.
    order : int
        Total filter order (even; the Butterworth prototype has ``order // 2``).

    Returns
    -------
    ndarray, shape (order // 2, 6)
        Second-order sections (scipy layout).
    """
    if order < 2 or order % 2:
        raise ValueError(f"order must be an even integer >= 2, got {order}")
    if not 0.0 < f_lo < f_hi < fs / 2.0:
        raise ValueError(f"need 0 < f_lo < f_hi < fs/2, got {f_lo}, {f_hi}, fs={fs}")
    return signal.butter(order // 2, [f_lo, f_hi], btype="bandpass", fs=fs, output="sos")
