"""Loop margins of a plant with its baseline controller: crossover, phase and gain margins, peaks.

Pure functions over :class:`~benchmark.lti.DiscreteTF` (no plant or scenario import): the
open loop ``L = G C`` on a dense logarithmic grid up to Nyquist, refined around each
crossing, gives what a motion engineer checks before accepting a baseline loop.

Conventions: frequencies in Hz, margins in degrees and dB; the loop is negative feedback,
``u = -C y``, so the phase margin is ``180 + angle(L)`` at ``|L| = 1`` and the gain margin is
``-20 log10 |L|`` where ``angle(L) = -180`` (mod 360).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

from .lti import DiscreteTF

__all__ = ["LoopMargins", "loop_margins"]


@dataclass(frozen=True)
class LoopMargins:
    """Margins of the loop ``L = G C``.

    Attributes
    ----------
    crossover_hz : float
        Highest frequency where ``|L| = 1`` (NaN when ``|L|`` never crosses 1).
    phase_margin_deg : float
        Smallest ``180 + angle(L)`` (wrapped to (-180, 180]) over every gain crossover.
    gain_margin_db : float
        Smallest ``-20 log10 |L|`` over every phase crossover (``inf`` when the phase never
        reaches -180 degrees).
    gain_margin_hz : float
        Frequency of that phase crossover.
    sensitivity_peak_db : float
        Peak of ``|1 / (1 + L)|`` in dB, and its frequency ``sensitivity_peak_hz``.
    complementary_peak_db : float
        Peak of ``|L / (1 + L)|`` in dB.
    """

    crossover_hz: float
    phase_margin_deg: float
    gain_margin_db: float
    gain_margin_hz: float
    sensitivity_peak_db: float
    sensitivity_peak_hz: float
    complementary_peak_db: float

    def to_dict(self) -> dict:
        """Plain data (for ``describe`` and ``spec.json``)."""
        return asdict(self)


def _wrap_deg(phase_deg: float) -> float:
    return (phase_deg + 180.0) % 360.0 - 180.0


def loop_margins(g: DiscreteTF, c: DiscreteTF, f_min_hz: float | None = None,
                 points: int = 20000) -> LoopMargins:
    """Crossover, phase and gain margins and sensitivity peaks of ``L = G C``.

    Parameters
    ----------
    g, c : DiscreteTF
        Plant and controller at the same rate ``fs``.
    f_min_hz : float, optional
        Lowest frequency of the grid (default ``fs * 1e-5``).
    points : int
        Points of the logarithmic grid up to Nyquist.

    Returns
    -------
    LoopMargins
    """
    fs = g.fs
    f = np.geomspace(f_min_hz or fs * 1e-5, fs / 2 * (1 - 1e-9), int(points))

    def loop(x):
        return g.freq_response(x) * c.freq_response(x)

    L = loop(f)
    mag = np.abs(L)
    s = np.abs(1.0 / (1.0 + L))
    t = np.abs(L / (1.0 + L))
    i_s = int(np.argmax(s))
    cross = np.flatnonzero(np.diff(np.sign(np.log(mag))) != 0)
    pms, crossover = [], math.nan
    for i in cross:
        fc = brentq(lambda x: math.log(abs(loop([x])[0])), f[i], f[i + 1], xtol=1e-12 * f[i])
        pms.append(_wrap_deg(180.0 + math.degrees(np.angle(loop([fc])[0]))))
        crossover = fc
    # phase crossovers: Im(L) = 0 with Re(L) < 0
    im = np.imag(L)
    gms, gm_hz = [], math.nan
    for i in np.flatnonzero(np.diff(np.sign(im)) != 0):
        fp = brentq(lambda x: float(np.imag(loop([x])[0])), f[i], f[i + 1], xtol=1e-12 * f[i])
        val = loop([fp])[0]
        if np.real(val) < 0:
            gms.append((-20.0 * math.log10(abs(val)), fp))
    nyq = loop([fs / 2])[0]   # the phase may reach -180 degrees exactly at Nyquist (real L there)
    if abs(np.imag(nyq)) <= 1e-9 * abs(nyq) and np.real(nyq) < 0:
        gms.append((-20.0 * math.log10(abs(nyq)), fs / 2))
    gm = min(gms) if gms else (math.inf, math.nan)
    return LoopMargins(
        crossover_hz=float(crossover),
        phase_margin_deg=float(min(pms)) if pms else math.nan,
        gain_margin_db=float(gm[0]), gain_margin_hz=float(gm[1]),
        sensitivity_peak_db=float(20 * np.log10(s[i_s])), sensitivity_peak_hz=float(f[i_s]),
        complementary_peak_db=float(20 * np.log10(np.max(t))),
    )
