"""Discrete-time LTI blocks in numerically robust form.

Conventions (used everywhere in the package)
--------------------------------------------
* Coefficient arrays are in **ascending powers of z^-1**: ``b[k]`` multiplies
  ``z^-k``, as in :func:`scipy.signal.lfilter`.
* Frequencies at interfaces are in **Hz**, with the sampling rate ``fs`` (Hz) explicit;
  ``dt = 1 / fs``.
* High-order filters (plants of order 22-25, Q filters of order 18 and more) are run as
  cascades of second-order sections (scipy's ``sos`` layout, rows
  ``[b0 b1 b2 1 a1 a2]``), built from their roots, never as one expanded polynomial.

The per-sample kernel :func:`sos_step` is compiled with numba; the same function runs
interpreted when numba's JIT is disabled (``NUMBA_DISABLE_JIT=1``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import signal

from .errors import ModelError

__all__ = [
    "DiscreteTF",
    "as_coefficients",
    "sos_from_tf",
    "sos_from_zpk",
    "sos_freq_response",
    "sos_step",
    "sos_peek",
    "sos_filter",
    "sos_is_stable",
]

STABILITY_MARGIN = 1e-9
"""Largest pole modulus accepted as stable is ``1 - STABILITY_MARGIN``."""


def as_coefficients(values, name: str) -> np.ndarray:
    """Return ``values`` as a finite 1-D float array, or raise ModelError naming it."""
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size == 0:
        raise ModelError(f"{name}: empty coefficient array")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name}: non-finite coefficient (NaN or Inf)")
    return arr


def _trim(arr: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(arr)
    return arr[: nz[-1] + 1] if nz.size else arr[:1]


def sos_from_zpk(z, p, k) -> np.ndarray:
    """Second-order sections of ``k * prod(1 - z_i q^-1) / prod(1 - p_i q^-1)``.

    Parameters
    ----------
    z, p : array_like of complex
        Zeros and poles (complex ones in conjugate pairs).
    k : float
        Gain.

    Returns
    -------
    numpy.ndarray
        ``(n_sections, 6)`` array in scipy's sos layout.
    """
    z = np.asarray(z, dtype=complex)
    p = np.asarray(p, dtype=complex)
    # Equal numbers of zeros and poles keep each section causal in z^-1.
    if z.size < p.size:
        z = np.concatenate([z, np.zeros(p.size - z.size)])
    elif p.size < z.size:
        p = np.concatenate([p, np.zeros(z.size - p.size)])
    if z.size == 0:
        return np.array([[float(k), 0.0, 0.0, 1.0, 0.0, 0.0]])
    return signal.zpk2sos(z, p, k, pairing="nearest")


def sos_from_tf(b, a) -> tuple[int, np.ndarray]:
    """Factor ``B(z^-1)/A(z^-1)`` into a pure delay and second-order sections.

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator in ascending powers of z^-1.

    Returns
    -------
    delay : int
        Number of leading zero coefficients of ``b`` (pure delay in samples).
    sos : numpy.ndarray
        Sections of ``z^delay * B/A``, built from the roots of ``B`` and ``A``.
    """
    b = as_coefficients(b, "numerator")
    a = as_coefficients(a, "denominator")
    if a[0] == 0:
        raise ModelError("denominator: leading coefficient a[0] is zero")
    nz = np.flatnonzero(b)
    if nz.size == 0:
        return 0, np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    delay = int(nz[0])
    b = _trim(b[delay:])
    a = _trim(a)
    # In z^-1, roots of b0 + b1 x + ... with x = z^-1: zeros z = 1 / x_root.
    zeros = np.roots(b[::-1]) if b.size > 1 else np.array([])
    poles = np.roots(a[::-1]) if a.size > 1 else np.array([])
    zeros = 1.0 / zeros if zeros.size else zeros
    poles = 1.0 / poles if poles.size else poles
    # Polynomials in z^-1 with constant terms b0, a0 have gain b0 / a0.
    return delay, sos_from_zpk(zeros, poles, b[0] / a[0])


def sos_freq_response(sos: np.ndarray, f_hz, fs: float, delay: int = 0) -> np.ndarray:
    """Complex frequency response of ``z^-delay * sos`` at ``f_hz`` (Hz)."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float) / fs
    zinv = np.exp(-1j * w)
    h = np.ones_like(zinv)
    for b0, b1, b2, _, a1, a2 in np.asarray(sos, dtype=float):
        h *= (b0 + b1 * zinv + b2 * zinv**2) / (1.0 + a1 * zinv + a2 * zinv**2)
    return h * zinv**delay


def sos_is_stable(sos: np.ndarray, margin: float = STABILITY_MARGIN) -> bool:
    """Whether every section's poles lie strictly inside the unit circle."""
    for row in np.asarray(sos, dtype=float):
        if np.any(np.abs(np.roots(row[3:])) >= 1.0 - margin):
            return False
    return True


def sos_filter(sos: np.ndarray, x: np.ndarray, delay: int = 0) -> np.ndarray:
    """Filter a whole record through ``z^-delay * sos`` from rest."""
    y = signal.sosfilt(np.asarray(sos, dtype=float), np.asarray(x, dtype=float))
    if delay:
        y = np.concatenate([np.zeros(delay), y[:-delay]]) if delay < y.size else np.zeros_like(y)
    return y


@numba.njit(cache=True)
def sos_step(sos, state, x):
    """Advance a second-order-section cascade by one sample (transposed DF-II).

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        Sections ``[b0 b1 b2 1 a1 a2]``.
    state : ndarray, shape (n, 2)
        Section states, updated in place.
    x : float
        Input sample.

    Returns
    -------
    float
        Output sample.
    """
    for i in range(sos.shape[0]):
        y = sos[i, 0] * x + state[i, 0]
        state[i, 0] = sos[i, 1] * x - sos[i, 4] * y + state[i, 1]
        state[i, 1] = sos[i, 2] * x - sos[i, 5] * y
        x = y
    return x


@numba.njit(cache=True)
def sos_peek(sos, state):
    """Output of the cascade for a zero input, without changing its state."""
    x = 0.0
    for i in range(sos.shape[0]):
        x = sos[i, 0] * x + state[i, 0]
    return x


@dataclass(frozen=True)
class DiscreteTF:
    """A SISO discrete-time transfer function ``z^-delay * B/A`` at rate ``fs``.

    Parameters
    ----------
    b, a : numpy.ndarray
        Coefficients in ascending powers of z^-1 as given (kept for the record).
    fs : float
        Sampling rate in Hz.
    name : str
        Label used in error messages.
    """

    b: np.ndarray
    a: np.ndarray
    fs: float
    name: str = "model"
    delay: int = field(init=False)
    sos: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        b = as_coefficients(self.b, f"{self.name} numerator")
        a = as_coefficients(self.a, f"{self.name} denominator")
        if not (np.isfinite(self.fs) and self.fs > 0):
            raise ModelError(f"{self.name}: sampling rate must be positive, got {self.fs}")
        delay, sos = sos_from_tf(b, a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "delay", delay)
        object.__setattr__(self, "sos", np.ascontiguousarray(sos))

    @classmethod
    def from_sos(cls, sos, fs: float, delay: int = 0, name: str = "model") -> "DiscreteTF":
        """Build from sections (the polynomial record is expanded only for reference)."""
        sos = np.atleast_2d(np.asarray(sos, dtype=float))
        b, a = signal.sos2tf(sos)
        obj = cls(np.concatenate([np.zeros(delay), b]), a, fs, name)
        object.__setattr__(obj, "sos", np.ascontiguousarray(sos))
        return obj

    @property
    def dt(self) -> float:
        """Sampling period in s."""
        return 1.0 / self.fs

    @property
    def poles(self) -> np.ndarray:
        """Poles (roots of the sections' denominators)."""
        return np.concatenate([np.roots(r[3:]) for r in self.sos])

    @property
    def is_stable(self) -> bool:
        """Whether all poles are strictly inside the unit circle."""
        return sos_is_stable(self.sos)

    @property
    def is_zero(self) -> bool:
        """Whether the transfer function is identically zero."""
        return not np.any(self.b)

    def freq_response(self, f_hz) -> np.ndarray:
        """Complex frequency response at ``f_hz`` (Hz)."""
        return sos_freq_response(self.sos, f_hz, self.fs, self.delay)

    def filter(self, x: np.ndarray) -> np.ndarray:
        """Filter a record from rest."""
        return sos_filter(self.sos, x, self.delay)
