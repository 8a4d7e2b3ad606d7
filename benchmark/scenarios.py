"""Disturbance scenarios: suites of tests defined declaratively in ``scenarios/*.toml``.

A suite file names its plant, declares the metric settings its tests are scored with
and holds tests of four forms. Times are in s, frequencies in Hz, amplitudes in the
units of the plant's disturbance entry; the sampling rate ``fs`` (Hz) comes from the
plant, and sample ``k`` is at ``t = k / fs``.

``[suite]``
    ``name``, ``description``, ``plant`` (the plant the suite is written for, e.g.
    ``"gipsa-active-suspension"``; optional), ``amplitude`` (default amplitude of
    every tone; required by the three protocol forms below), ``duration`` (record
    length of every test).
``[metrics]``
    Windows and spectral settings of the metrics (:class:`MetricSettings`; every key
    optional, the defaults are the GIPSA values, ``nfft`` / ``da_half_band_hz`` are
    chosen by :func:`benchmark.metrics.spectral_defaults` when omitted).
``[simple_step]``
    tones of constant frequency switched on at ``t_on`` and off at ``t_off``;
``[step_changes]``
    segments of ``segment`` s following an order such as seq1 -> seq2 -> seq1 -> seq3 -> seq1;
``[chirp]``
    hold the low frequency, sweep linearly to the high one, hold, sweep back, hold.
    The three protocol forms accept optional per-tone ``amplitudes`` and ``phases_deg``
    (initial phase at ``t_on`` in degrees; default the suite amplitude and 0).
``[[tests]]``
    the general form: ``id``, ``kind`` (free text, not one of the protocol kinds),
    ``t_on`` / ``t_off`` (the scoring windows) and ``[[tests.components]]``, each a
    ``tone`` (constant or linearly swept), a ``harmonics`` set of one fundamental or
    ``broadband`` filtered white noise, with its own amplitude, phase and on/off times
    (see :class:`Tone`, :class:`Harmonics`, :class:`Broadband`). A ``broadband``
    component with ``entry = "input"`` is added at the plant input instead (the loop's
    input disturbance ``d_in``, applied as ``sat(u + d_in)``: e.g. an HDD's rotational
    vibration at the VCM input), whatever the plant's disturbance entry. An optional
    ``compensated_harmonics = N`` says that only the first ``N`` harmonics of the test's
    harmonic set are meant to be compensated: the harmonic metrics are then computed over
    those, and the others are scored for amplification (:mod:`benchmark.scoring`).

A protocol test expands to a list of :class:`Segment` objects over which each tone's
frequency is linear in time; the disturbance phase is the exact integral of that
frequency, so it is continuous at every frequency change (``[chirp] generator = "gipsa"``:
the benchmark's own Simulink chirp generator, forward-Euler integrators of frequency and
phase from t = 0, on which the published chirp results were computed). A protocol table may
hold ``[<table>.algorithm_defaults.<algorithm>]``: that algorithm's parameters for its tests
(a driver's per-test settings). A component is on over the samples with
``t_on <= k/fs < t_off``; its phase is measured from its ``t_on``.
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Union

import numpy as np

from .config import Table, data_dir, read_toml
from .errors import ConfigError, ModelError, UnknownNameError

__all__ = ["Segment", "TestSpec", "Suite", "MetricSettings", "Tone", "Harmonics", "Broadband",
           "load_suite", "suite_names", "disturbance", "input_disturbance", "KINDS", "COMPONENT_TYPES",
           "BROADBAND_ENTRIES"]

KINDS = ("simple_step", "step_change", "chirp")
"""Kinds of the three protocol forms (a general ``[[tests]]`` test has another kind)."""
COMPONENT_TYPES = ("tone", "harmonics", "broadband")
BROADBAND_ENTRIES = ("disturbance", "input")
"""Where a broadband component enters: with the plant's disturbance, or at the plant input."""
"""Types of the components of a general test."""

_EPS = 1e-12   # s: tolerance of time comparisons (as the sample mask uses)


# --------------------------------------------------------------------------- metric settings
@dataclass(frozen=True)
class MetricSettings:
    """Windows and spectral settings the tests of a suite are scored with (``[metrics]``).

    Every time is in s relative to the test's ``t_on`` / ``t_off``; the defaults are
    the GIPSA active-suspension values (protocol sections 3 and 4).

    Parameters
    ----------
    ga_window_s : float
        GA over the last ``ga_window_s`` before ``t_off``: ``[t_off - 3, t_off)``.
    psd_window_before_off_s : (float, float)
        ``(a, b)``: the PSD window of DA and MA is ``[t_off - a, t_off - b)`` (``(4, 1)``:
        16-19 s for a disturbance removed at 20 s).
    transient_window_after_on_s : (float, float)
        ``(a, b)``: the transient window of the transient ratio, ``[t_on + a, t_on + b)``.
    residual_window_s : float
        The residual window ``[t_off - 3, t_off)`` of the transient ratio, of
        ``e2_residual`` and of the transient duration's sigma.
    transient_energy_window_s : float
        ``e2_transient`` over ``[t_on, t_on + 3)`` (Chen's "3-second transient").
    ma_f_min_hz : float
        MA over the PSD bins at or above 14 Hz.
    nfft : int or None
        PSD segment length; None: :func:`benchmark.metrics.spectral_defaults`.
    da_half_band_hz : float or None
        DA open-loop peak search ``|f - tone| < 2 Hz``; None: ``spectral_defaults``.
    step_energy_window_s, step_max_window_s : float
        Step-change tests: ``e2_step<j>`` over the 3 s after each step, ``max_abs_step<j>``
        over the first 1 s (both cut at ``t_off``).
    harmonic_window_s : float or None
        Harmonic metrics over ``[t_off - w, t_off)``; None: ``ga_window_s``.
    steady_state_after_on_s : float or None
        Steady-state 3-sigma columns (``sigma3_ss_*``) over ``[t_on + s, t_off)``; None: none.
    convergence_tol_hz : float or None
        ``conv_samples``: samples from ``t_on`` after which every estimated tone stays within
        this of a tone on at ``t_off``; None: none.
    harmonic_floor_count_db : (float, float) or None
        ``(a, b)``: on a harmonic test with a non-repeatable part, ``harm_n_at_floor`` (and
        ``harm_n_at_floor_baseline``) count the compensated harmonics attenuated by at least
        ``a`` dB or to within ``b`` dB of the NRRO floor under the algorithm (the baseline
        loop's floor); None: no count.
    """

    ga_window_s: float = 3.0
    psd_window_before_off_s: tuple[float, float] = (4.0, 1.0)
    transient_window_after_on_s: tuple[float, float] = (2.0, 5.0)
    residual_window_s: float = 3.0
    transient_energy_window_s: float = 3.0
    ma_f_min_hz: float = 14.0
    nfft: int | None = None
    da_half_band_hz: float | None = None
    step_energy_window_s: float = 3.0
    step_max_window_s: float = 1.0
    harmonic_window_s: float | None = None
    steady_state_after_on_s: float | None = None
    convergence_tol_hz: float | None = None
    harmonic_floor_count_db: tuple[float, float] | None = None

    @classmethod
    def from_table(cls, table: Table) -> "MetricSettings":
        """Read and validate a ``[metrics]`` table (missing keys take the defaults)."""
        table.check_keys({f.name for f in fields(cls)})
        d = cls()
        kw: dict = {}
        for key in ("ga_window_s", "residual_window_s", "transient_energy_window_s",
                    "step_energy_window_s", "step_max_window_s"):
            kw[key] = table.get(key, float, getattr(d, key), positive=True)
        kw["ma_f_min_hz"] = table.get("ma_f_min_hz", float, d.ma_f_min_hz, nonnegative=True)
        if table.has("psd_window_before_off_s"):
            a, b = table.numbers("psd_window_before_off_s", length=2)
            if not a > b >= 0.0:
                raise table.error("psd_window_before_off_s",
                                  f"expected [a, b] with a > b >= 0 (the window [t_off - a, t_off - b)), "
                                  f"got [{a:g}, {b:g}]")
            kw["psd_window_before_off_s"] = (a, b)
        if table.has("transient_window_after_on_s"):
            a, b = table.numbers("transient_window_after_on_s", length=2)
            if not 0.0 <= a < b:
                raise table.error("transient_window_after_on_s",
                                  f"expected [a, b] with 0 <= a < b (the window [t_on + a, t_on + b)), "
                                  f"got [{a:g}, {b:g}]")
            kw["transient_window_after_on_s"] = (a, b)
        if table.has("nfft"):
            nfft = table.get("nfft", int)
            if nfft < 2 or nfft % 2:
                raise table.error("nfft", f"expected an even integer >= 2, got {nfft}")
            kw["nfft"] = nfft
        kw["da_half_band_hz"] = table.get("da_half_band_hz", float, None, positive=True)
        kw["harmonic_window_s"] = table.get("harmonic_window_s", float, None, positive=True)
        kw["steady_state_after_on_s"] = table.get("steady_state_after_on_s", float, None, nonnegative=True)
        kw["convergence_tol_hz"] = table.get("convergence_tol_hz", float, None, positive=True)
        if table.has("harmonic_floor_count_db"):
            a, b = table.numbers("harmonic_floor_count_db", length=2)
            if not (a > 0.0 and b >= 0.0):
                raise table.error("harmonic_floor_count_db",
                                  f"expected [a, b] with a > 0 dB of attenuation and a margin b >= 0 dB, "
                                  f"got [{a:g}, {b:g}]")
            kw["harmonic_floor_count_db"] = (a, b)
        return cls(**kw)

    def to_data(self) -> dict:
        """The settings as a ``[metrics]`` table (keys left to the defaults omitted when None)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items() if v is not None}

    # windows of a test
    def psd_window(self, t_off: float) -> tuple[float, float]:
        """PSD window ``[t_off - a, t_off - b)`` of DA and MA, in s."""
        a, b = self.psd_window_before_off_s
        return (t_off - a, t_off - b)

    @property
    def psd_window_length_s(self) -> float:
        """Length of the PSD window in s."""
        a, b = self.psd_window_before_off_s
        return a - b

    def transient_window(self, t_on: float) -> tuple[float, float]:
        """Transient-ratio window ``[t_on + a, t_on + b)`` in s."""
        a, b = self.transient_window_after_on_s
        return (t_on + a, t_on + b)

    @property
    def harmonic_window_length_s(self) -> float:
        """Length of the harmonic-metric window (``harmonic_window_s``, else ``ga_window_s``)."""
        return self.ga_window_s if self.harmonic_window_s is None else self.harmonic_window_s

    def harmonic_window(self, t_off: float) -> tuple[float, float]:
        """Harmonic-metric window ``[t_off - w, t_off)`` in s."""
        return (t_off - self.harmonic_window_length_s, t_off)

    @property
    def min_on_s(self) -> float:
        """Shortest disturbance every test needs: GA, residual and transient-energy windows."""
        return max(self.ga_window_s, self.residual_window_s, self.transient_energy_window_s)

    def spectral(self, fs: float, tones_hz=()) -> tuple[int, float]:
        """``(nfft, da_half_band_hz)`` at rate ``fs``: the declared values, else
        :func:`benchmark.metrics.spectral_defaults` over the PSD window and ``tones_hz``."""
        nfft, half = self.nfft, self.da_half_band_hz
        if nfft is None or half is None:
            from .metrics import spectral_defaults
            d = spectral_defaults(fs, self.psd_window_length_s, tuple(tones_hz))
            nfft = d.nfft if nfft is None else nfft
            half = d.da_half_band_hz if half is None else half
        return int(nfft), float(half)


# --------------------------------------------------------------------------- components
@dataclass(frozen=True)
class Tone:
    """A sinusoid ``amplitude * sin(phi(t))`` on over ``[t_on, t_off)``.

    The frequency moves linearly from ``f_start_hz`` at ``t_on`` to ``f_end_hz`` at
    ``t_off`` (equal for a constant tone); ``phi`` is ``phase_deg`` (converted to rad)
    plus the exact integral of ``2 pi f`` from ``t_on``.
    """

    index: int
    t_on: float
    t_off: float
    f_start_hz: float
    f_end_hz: float
    amplitude: float
    phase_deg: float = 0.0
    type: str = "tone"

    def frequency_at(self, t: float) -> float:
        """Instantaneous frequency in Hz at time ``t`` (s) within ``[t_on, t_off]``."""
        slope = (self.f_end_hz - self.f_start_hz) / (self.t_off - self.t_on)
        return self.f_start_hz + slope * (t - self.t_on)

    @property
    def label(self) -> str:
        a, b = self.f_start_hz, self.f_end_hz
        return f"{a:g}" if a == b else f"{a:g}->{b:g}"


@dataclass(frozen=True)
class Harmonics:
    """Harmonics ``h * fundamental_hz`` of one fundamental, on over ``[t_on, t_off)``.

    ``sum_h amplitudes[h] * sin(2 pi h f0 (t - t_on) + phase_h)``. The phases are
    ``phases_deg`` or, when ``seeded``, drawn uniformly in [0, 360) degrees from the
    run's seed (:func:`benchmark.plant.derive_rng` with labels ``"disturbance"``, the
    test id and the component index).

    A harmonic exactly at Nyquist (``h f0 = fs / 2``, e.g. the 174th of 120 Hz at 41.76 kHz)
    is allowed: sampled, it is ``amplitude sin(pi k + phase) = amplitude sin(phase) (-1)^k``,
    a real alternating sequence whose amplitude is ``amplitude |sin(phase)|`` (its phase
    only sets that amplitude and its sign; a cosine there has no quadrature part).
    Harmonics above Nyquist are refused (:meth:`Suite.validate_for`).
    """

    index: int
    t_on: float
    t_off: float
    fundamental_hz: float
    harmonics: tuple[int, ...]
    amplitudes: tuple[float, ...]
    phases_deg: tuple[float, ...] = ()
    seeded: bool = False
    type: str = "harmonics"

    @property
    def frequencies_hz(self) -> tuple[float, ...]:
        """Frequency of each harmonic in Hz."""
        return tuple(h * self.fundamental_hz for h in self.harmonics)

    def phases_rad(self, seed: int, test_id: str) -> np.ndarray:
        """Phase of each harmonic in rad (seeded ones drawn for ``seed``)."""
        if self.seeded:
            from .plant import derive_rng
            rng = derive_rng(seed, "disturbance", test_id, str(self.index))
            return np.deg2rad(rng.uniform(0.0, 360.0, len(self.harmonics)))
        if self.phases_deg:
            return np.deg2rad(np.asarray(self.phases_deg, dtype=float))
        return np.zeros(len(self.harmonics))

    @property
    def label(self) -> str:
        h = self.harmonics
        if len(h) > 2 and list(h) == list(range(h[0], h[-1] + 1)):
            return f"{self.fundamental_hz:g}x{h[0]}-{h[-1]}"
        return f"{self.fundamental_hz:g}x" + ",".join(str(k) for k in h)


@dataclass(frozen=True)
class Broadband:
    """White Gaussian noise of standard deviation ``std`` through ``B(z^-1)/A(z^-1)``.

    ``b`` and ``a`` are in ascending powers of z^-1; the filter runs as second-order
    sections (:func:`benchmark.lti.sos_from_tf`) from rest at ``t_on``, and its output
    is zero outside ``[t_on, t_off)``. The noise is drawn from the run's seed
    (labels ``"disturbance"``, the test id and the component index). ``entry``:
    ``"disturbance"`` (default) adds it to the disturbance record (where the plant's
    disturbance enters), ``"input"`` to the plant input (:func:`input_disturbance`).
    """

    index: int
    t_on: float
    t_off: float
    std: float
    b: tuple[float, ...] = (1.0,)
    a: tuple[float, ...] = (1.0,)
    type: str = "broadband"
    entry: str = "disturbance"

    def sos(self) -> tuple[int, np.ndarray]:
        """``(delay, sos)`` of the shaping filter."""
        from .lti import sos_from_tf
        return sos_from_tf(self.b, self.a)

    @property
    def label(self) -> str:
        return "broadband"


Component = Union[Tone, Harmonics, Broadband]


# --------------------------------------------------------------------------- tests
@dataclass(frozen=True)
class Segment:
    """A time interval over which each tone's frequency moves linearly.

    Parameters
    ----------
    t_start, t_end : float
        Interval [t_start, t_end) in s.
    f_start, f_end : tuple of float
        Tone frequencies (Hz) at both ends.
    """

    t_start: float
    t_end: float
    f_start: tuple[float, ...]
    f_end: tuple[float, ...]

    @property
    def label(self) -> str:
        """Readable frequency label, e.g. ``60`` or ``50->95``."""
        a = ",".join(f"{f:g}" for f in self.f_start)
        b = ",".join(f"{f:g}" for f in self.f_end)
        return a if a == b else f"{a}->{b}"


@dataclass(frozen=True)
class TestSpec:
    """One test of a suite, fully expanded.

    Parameters
    ----------
    suite, test_id, kind : str
        Suite name, test identifier and kind (``simple_step``, ``step_change``,
        ``chirp``, or the free-text kind of a general test).
    amplitude : float
        Default amplitude of every tone (input units); 0 for a general test of a suite
        without ``[suite] amplitude``.
    duration : float
        Record length in s.
    segments : tuple of Segment
        Frequency schedule while the disturbance is on (protocol forms; empty for a
        general test).
    amplitudes, phases_deg : tuple of float
        Protocol forms: per-tone amplitude and initial phase (degrees) at ``t_on``;
        empty means ``amplitude`` and 0 for every tone.
    components : tuple
        General test: its :class:`Tone`, :class:`Harmonics` and :class:`Broadband` parts.
    on_off : (float, float) or None
        General test: ``(t_on, t_off)`` of the scoring windows.
    metrics : MetricSettings
        The suite's metric settings.
    generator : str
        Protocol forms: ``"exact"`` (default), the phase the exact integral of the piecewise-
        linear frequency from ``t_on``; ``"gipsa"``, the benchmark's Simulink chirp generator
        (:func:`disturbance`).
    algorithm_defaults : dict
        Parameters of one algorithm for this test only, ``{algorithm: {parameter: value}}``
        (a driver's per-test settings, e.g. an entry's adaptation switched off at a chirp's
        end), applied over the suite's defaults and under the user's ``--param``.
    """

    __test__ = False  # not a pytest test class

    suite: str
    test_id: str
    kind: str
    amplitude: float
    duration: float
    segments: tuple[Segment, ...]
    source_file: str = field(default="", compare=False, repr=False)
    """File the test was defined in (for error messages)."""
    source_field: str = field(default="", compare=False, repr=False)
    """Table of that file that defined the test (for error messages)."""
    amplitudes: tuple[float, ...] = ()
    phases_deg: tuple[float, ...] = ()
    components: tuple[Component, ...] = ()
    on_off: tuple[float, float] | None = None
    metrics: MetricSettings = field(default_factory=MetricSettings, repr=False)
    compensated_harmonics: int = 0
    """General test: the first ``N`` harmonics of its harmonic set are the compensated ones
    (0: all of them); see :attr:`compensated_numbers`."""
    generator: str = "exact"
    algorithm_defaults: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def is_general(self) -> bool:
        """Whether the test is of the general ``[[tests]]`` form."""
        return self.on_off is not None

    @property
    def t_on(self) -> float:
        """Time the disturbance is switched on (s)."""
        return self.on_off[0] if self.on_off is not None else self.segments[0].t_start

    @property
    def t_off(self) -> float:
        """Time the disturbance is switched off (s)."""
        return self.on_off[1] if self.on_off is not None else self.segments[-1].t_end

    def _on_at_off(self, c) -> bool:
        return c.t_on < self.t_off - _EPS and c.t_off >= self.t_off - _EPS

    @property
    def da_tones_hz(self) -> tuple[float, ...]:
        """Frequencies DA is measured at (Hz): the tones during the last segment, or for
        a general test every tone and harmonic on at ``t_off`` (component order)."""
        if not self.is_general:
            return self.segments[-1].f_end
        out: list[float] = []
        for c in self.components:
            if isinstance(c, Tone) and self._on_at_off(c):
                out.append(c.frequency_at(self.t_off))
            elif isinstance(c, Harmonics) and self._on_at_off(c):
                out.extend(c.frequencies_hz)
        return tuple(out)

    @property
    def final_tones_hz(self) -> tuple[float, ...]:
        """Tone frequencies during the last segment (the ones DA is measured at)."""
        return self.da_tones_hz

    @property
    def n_tones(self) -> int:
        """Number of simultaneous tones (general test: of tones DA is measured at)."""
        if self.is_general:
            return len(self.da_tones_hz)
        return len(self.segments[0].f_start)

    @property
    def tone_amplitudes(self) -> tuple[float, ...]:
        """Protocol forms: the amplitude of each tone."""
        if self.is_general:
            return tuple(c.amplitude for c in self.components if isinstance(c, Tone))
        return self.amplitudes or (self.amplitude,) * self.n_tones

    @property
    def harmonic_components(self) -> tuple[Harmonics, ...]:
        """Harmonic sets on at ``t_off`` (the ones the harmonic metrics are measured on)."""
        return tuple(c for c in self.components if isinstance(c, Harmonics) and self._on_at_off(c))

    @property
    def fundamental_hz(self) -> float | None:
        """Fundamental of the harmonic sets on at ``t_off`` (one per test), else None."""
        sets = self.harmonic_components
        return sets[0].fundamental_hz if sets else None

    @property
    def harmonic_numbers(self) -> tuple[int, ...]:
        """Sorted harmonic numbers on at ``t_off`` (union over the harmonic sets)."""
        return tuple(sorted({h for c in self.harmonic_components for h in c.harmonics}))

    @property
    def compensated_numbers(self) -> tuple[int, ...]:
        """The harmonic numbers meant to be compensated: the first ``compensated_harmonics``
        of :attr:`harmonic_numbers` (all of them when 0)."""
        hs = self.harmonic_numbers
        return hs[:self.compensated_harmonics] if self.compensated_harmonics else hs

    @property
    def uncompensated_numbers(self) -> tuple[int, ...]:
        """Harmonic numbers of the test's set beyond :attr:`compensated_numbers`."""
        return self.harmonic_numbers[len(self.compensated_numbers):]

    @property
    def peak_amplitude(self) -> float:
        """Upper bound of ``|p|``: the sum of the tone and harmonic amplitudes (inf with noise)."""
        if not self.is_general:
            return float(sum(self.tone_amplitudes))
        total = 0.0
        for c in self.components:
            if isinstance(c, Broadband):
                return math.inf
            total += c.amplitude if isinstance(c, Tone) else sum(c.amplitudes)
        return total

    @property
    def tones_label(self) -> str:
        """Frequencies of the test as text (first segment, the chirp band, or the components)."""
        if self.is_general:
            return ";".join(c.label for c in self.components)
        if self.kind == "chirp":
            return ";".join(f"{lo:g}-{hi:g}" for lo, hi in zip(self.segments[0].f_start, self.segments[1].f_end))
        return ";".join(f"{f:g}" for f in self.segments[0].f_start)

    def transitions(self) -> list[tuple[float, str]]:
        """Frequency steps of a step-change test: (time, ``from->to`` label)."""
        out = []
        for prev, seg in zip(self.segments[:-1], self.segments[1:]):
            a = ",".join(f"{f:g}" for f in prev.f_end)
            b = ",".join(f"{f:g}" for f in seg.f_start)
            out.append((seg.t_start, f"{a}->{b}"))
        return out

    def sweeps(self) -> list[tuple[float, float, str]]:
        """Sweep windows of a chirp test: (start, end, ``up``/``down``)."""
        out = []
        for seg in self.segments:
            if seg.f_start != seg.f_end:
                up = seg.f_end[0] > seg.f_start[0]
                out.append((seg.t_start, seg.t_end, "up" if up else "down"))
        return out

    def to_dict(self) -> dict:
        """Plain-data form recorded beside results."""
        return asdict(self)


# --------------------------------------------------------------------------- parsing helpers
def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_freqs(table: Table, key: str, values, n: int | None) -> tuple[float, ...]:
    if not isinstance(values, list) or not values:
        raise table.error(key, "expected a non-empty array of frequencies in Hz")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise table.error(f"{key}[{i}]", f"expected a positive frequency in Hz, got {v!r}")
        out.append(float(v))
    if n is not None and len(out) != n:
        raise table.error(key, f"expected {n} frequencies, got {len(out)}")
    return tuple(out)


def _number_list(table: Table, key: str, values, n: int, *, positive: bool, what: str) -> tuple[float, ...]:
    if not isinstance(values, list):
        raise table.error(key, f"expected an array of {n} {what}, got {values!r}")
    out = []
    for i, v in enumerate(values):
        if not _is_number(v) or (positive and v <= 0):
            raise table.error(f"{key}[{i}]", f"expected {'a positive' if positive else 'a finite'} "
                                             f"number ({what}), got {v!r}")
        out.append(float(v))
    if len(out) != n:
        raise table.error(key, f"expected {n} {what} (one per tone), got {len(out)}")
    return tuple(out)


_PER_TONE = {"amplitudes": (True, "amplitudes"), "phases_deg": (False, "phases in degrees")}


def _per_tone(table: Table, key: str, sizes: list[int]) -> list[tuple[float, ...]]:
    """Optional per-tone values for tone sets of ``sizes``: one array (one value per tone,
    for every set) or an array of arrays (one per set). Empty tuples when absent."""
    if not table.has(key):
        return [()] * len(sizes)
    positive, what = _PER_TONE[key]
    values = table.get(key, list)
    if values and all(isinstance(v, list) for v in values):
        if len(values) != len(sizes):
            raise table.error(key, f"expected one array per tone set ({len(sizes)}), got {len(values)}")
        return [_number_list(table, f"{key}[{i}]", v, n, positive=positive, what=what)
                for i, (v, n) in enumerate(zip(values, sizes))]
    if len(set(sizes)) > 1:
        raise table.error(key, "expected one array per tone set (the sets have different numbers of tones)")
    one = _number_list(table, key, values, sizes[0], positive=positive, what=what)
    return [one] * len(sizes)


def _on_off(t: Table, t_on_default: float | None, t_off_default: float | None,
            duration: float) -> tuple[float, float]:
    t_on = t.get("t_on", float, ... if t_on_default is None else t_on_default, nonnegative=True)
    t_off = t.get("t_off", float, ... if t_off_default is None else t_off_default, positive=True)
    if t_off <= t_on:
        raise t.error("t_off", f"expected t_off > t_on = {t_on:g} s, got {t_off:g} s")
    if t_off > duration + _EPS:
        raise t.error("t_off", f"expected t_off <= suite.duration = {duration:g} s, got {t_off:g} s")
    return t_on, t_off


def _amplitude(t: Table, default: float | None, key: str = "amplitude") -> float:
    value = t.get(key, float, None, positive=True)
    if value is None:
        if default is None:
            raise t.error(key, "missing; expected a positive number (the suite declares no default amplitude)")
        return default
    return value


def _parse_tone(c: Table, index: int, t_on: float, t_off: float, amplitude: float | None) -> Tone:
    c.check_keys({"type", "frequency_hz", "f_start_hz", "f_end_hz", "amplitude", "phase_deg", "t_on", "t_off"})
    if c.has("frequency_hz"):
        if c.has("f_start_hz") or c.has("f_end_hz"):
            raise c.error("frequency_hz", "either frequency_hz (constant) or f_start_hz and f_end_hz (a sweep)")
        f0 = f1 = c.get("frequency_hz", float, positive=True)
    elif c.has("f_start_hz") or c.has("f_end_hz"):
        f0 = c.get("f_start_hz", float, positive=True)
        f1 = c.get("f_end_hz", float, positive=True)
    else:
        raise c.error("frequency_hz", "missing; expected a positive frequency in Hz "
                                      "(or f_start_hz and f_end_hz for a linear sweep)")
    return Tone(index, t_on, t_off, f0, f1, _amplitude(c, amplitude), c.get("phase_deg", float, 0.0))


def _parse_harmonics(c: Table, index: int, t_on: float, t_off: float, amplitude: float | None) -> Harmonics:
    c.check_keys({"type", "fundamental_hz", "harmonics", "harmonic_range", "amplitudes", "amplitude",
                  "decay_power", "phases_deg", "phases", "t_on", "t_off"})
    f0 = c.get("fundamental_hz", float, positive=True)
    if c.has("harmonics") == c.has("harmonic_range"):
        raise c.error("harmonics", "either harmonics (an array of harmonic numbers) or "
                                   "harmonic_range = [first, last]")
    if c.has("harmonics"):
        hs = c.get("harmonics", list)
        if not hs:
            raise c.error("harmonics", "expected a non-empty array of harmonic numbers")
        for i, h in enumerate(hs):
            if isinstance(h, bool) or not isinstance(h, int) or h < 1:
                raise c.error(f"harmonics[{i}]", f"expected a positive integer harmonic number, got {h!r}")
        if len(set(hs)) != len(hs):
            raise c.error("harmonics", f"expected distinct harmonic numbers, got {hs}")
        harmonics = tuple(hs)
    else:
        rng = c.get("harmonic_range", list)
        if (len(rng) != 2 or any(isinstance(h, bool) or not isinstance(h, int) for h in rng)
                or not 1 <= rng[0] <= rng[1]):
            raise c.error("harmonic_range", f"expected [first, last] integers with 1 <= first <= last, got {rng!r}")
        harmonics = tuple(range(rng[0], rng[1] + 1))
    n = len(harmonics)
    if c.has("amplitudes"):
        if c.has("amplitude") or c.has("decay_power"):
            raise c.error("amplitudes", "either amplitudes (one per harmonic) or amplitude with optional "
                                        "decay_power")
        amps = _number_list(c, "amplitudes", c.get("amplitudes", list), n, positive=True,
                            what="amplitudes (one per harmonic)")
    else:
        a0 = _amplitude(c, amplitude)
        p = c.get("decay_power", float, 0.0)
        amps = tuple(a0 * float(h) ** (-p) for h in harmonics) if p else (a0,) * n
    seeded = False
    phases: tuple[float, ...] = ()
    if c.has("phases"):
        if c.has("phases_deg"):
            raise c.error("phases", "either phases_deg (an array) or phases = \"seeded\"")
        mode = c.get("phases", str)
        if mode not in ("seeded", "zero"):
            raise c.error("phases", f"expected \"seeded\" or \"zero\", got {mode!r}")
        seeded = mode == "seeded"
    elif c.has("phases_deg"):
        phases = _number_list(c, "phases_deg", c.get("phases_deg", list), n, positive=False,
                              what="phases in degrees (one per harmonic)")
    return Harmonics(index, t_on, t_off, f0, harmonics, amps, phases, seeded)


def _parse_broadband(c: Table, index: int, t_on: float, t_off: float) -> Broadband:
    c.check_keys({"type", "std", "b", "a", "t_on", "t_off", "entry"})
    std = c.get("std", float, positive=True)
    entry = c.get("entry", str, "disturbance")
    if entry not in BROADBAND_ENTRIES:
        raise c.error("entry", f"one of {', '.join(BROADBAND_ENTRIES)}, got {entry!r}")
    b = tuple(c.numbers("b", [1.0]))
    a = tuple(c.numbers("a", [1.0]))
    if not b or not any(b):
        raise c.error("b", "expected a non-zero numerator in ascending powers of z^-1")
    if not a or a[0] == 0:
        raise c.error("a", "expected a denominator in ascending powers of z^-1 with a[0] != 0")
    from .lti import sos_from_tf, sos_is_stable
    try:
        _, sos = sos_from_tf(b, a)
    except (ModelError, ValueError, np.linalg.LinAlgError) as exc:
        raise c.error("a", f"a filter that factors into second-order sections ({exc})") from None
    if not sos_is_stable(sos):
        raise c.error("a", "a stable filter (every pole of B/A inside the unit circle)")
    return Broadband(index, t_on, t_off, std, b, a, entry=entry)


# --------------------------------------------------------------------------- suite
@dataclass(frozen=True)
class Suite:
    """A named suite of tests parsed from a scenario file.

    Parameters
    ----------
    name : str
        Suite name.
    description : str
        One line about the suite.
    tests : tuple of TestSpec
        Expanded tests, in file order (simple steps, step changes, chirps, general tests).
    source : dict
        The validated declarative definition (round-trips through :meth:`from_data`).
    specification : dict
        Benchmark limits (``[specification]``).
    algorithm_defaults : dict
        Parameters passed to the algorithms that have them (``[algorithm_defaults]``); a nested
        table ``[algorithm_defaults.<algorithm>]`` (a dict value here) holds parameters for that
        algorithm only, applied after the shared ones (two algorithms may give one name, such as
        ``alpha``, different meanings).
    plant : str
        The plant the suite is written for (``[suite] plant``); "" when not named.
    metrics : MetricSettings
        Metric windows and spectral settings (``[metrics]``).
    origin : str
        File (or other origin) the suite was read from, for error messages.
    """

    name: str
    description: str
    tests: tuple[TestSpec, ...]
    source: dict = field(repr=False, compare=True)
    specification: dict = field(default_factory=dict)
    algorithm_defaults: dict = field(default_factory=dict)
    plant: str = ""
    metrics: MetricSettings = field(default_factory=MetricSettings)
    origin: str = field(default="", compare=False, repr=False)

    @classmethod
    def from_data(cls, data: dict, origin: str = "<data>") -> "Suite":
        """Validate a declarative suite definition and expand its tests."""
        return _parse(Table(data, origin, ""))

    def to_data(self) -> dict:
        """The declarative definition (TOML-serialisable)."""
        return self.source

    def test(self, test_id: str) -> TestSpec:
        """Look a test up by id."""
        for t in self.tests:
            if t.test_id == test_id:
                return t
        raise UnknownNameError(f"test of suite {self.name}", test_id, [t.test_id for t in self.tests])

    def validate_for(self, fs: float) -> None:
        """Check the suite can run at rate ``fs`` (Hz): every frequency below Nyquist and
        the PSD settings usable (nfft within the PSD window, bins up to ``ma_f_min_hz``)."""
        nyq = fs / 2

        def fail(t: TestSpec, where: str, f: float, what: str = ""):
            raise ConfigError(t.source_file or self.origin or self.name, where,
                              f"frequencies below Nyquist ({nyq:g} Hz at fs = {fs:g} Hz) "
                              f"for test {t.test_id}, got {what}{f:g} Hz")

        for t in self.tests:
            where = t.source_field or f"test {t.test_id}"
            for seg in t.segments:
                for f in seg.f_start + seg.f_end:
                    if f >= nyq:
                        fail(t, where, f)
            for c in t.components:
                cw = f"{where}.components[{c.index}]"
                if isinstance(c, Tone):
                    for f in (c.f_start_hz, c.f_end_hz):
                        if f >= nyq:
                            fail(t, cw, f)
                elif isinstance(c, Harmonics):
                    h = max(c.harmonics)
                    f_top = h * c.fundamental_hz
                    if f_top > nyq * (1.0 + 1e-12):     # exactly at Nyquist is a real alternating sequence
                        raise ConfigError(t.source_file or self.origin or self.name, cw,
                                          f"harmonics at or below Nyquist ({nyq:g} Hz at fs = {fs:g} Hz) "
                                          f"for test {t.test_id}, got harmonic {h} of {c.fundamental_hz:g} Hz "
                                          f"= {f_top:g} Hz")
                    if c in t.harmonic_components:
                        ratio = fs / c.fundamental_hz
                        if abs(ratio - round(ratio)) > 1e-9:
                            raise ConfigError(t.source_file or self.origin or self.name, f"{cw}.fundamental_hz",
                                              f"a whole number of samples per period at fs = {fs:g} Hz for the "
                                              f"harmonic metrics of test {t.test_id}, got fs / "
                                              f"{c.fundamental_hz:g} Hz = {ratio:.6g}")
                        w = self.metrics.harmonic_window_length_s
                        if round(w * fs) < round(ratio):
                            raise ConfigError(self.origin or self.name, "metrics.harmonic_window_s",
                                              f"at least one period ({1 / c.fundamental_hz:g} s) for test "
                                              f"{t.test_id}, got {w:g} s")
        m = self.metrics
        src = self.origin or self.name
        n_psd = int(round(m.psd_window_length_s * fs))
        if m.nfft is not None and m.nfft > n_psd:
            raise ConfigError(src, "metrics.nfft", f"at most the {n_psd} samples of the PSD window "
                                                   f"({m.psd_window_length_s:g} s at fs = {fs:g} Hz), got {m.nfft}")
        if m.ma_f_min_hz > nyq:
            raise ConfigError(src, "metrics.ma_f_min_hz", f"at most the Nyquist frequency {nyq:g} Hz, "
                                                          f"got {m.ma_f_min_hz:g} Hz")
        if m.nfft is None or m.da_half_band_hz is None:
            for t in self.tests:
                try:
                    m.spectral(fs, t.da_tones_hz)
                except ValueError as exc:
                    raise ConfigError(src, "metrics.nfft", f"a PSD setting for test {t.test_id} at fs = {fs:g} Hz "
                                                           f"(spectral_defaults: {exc})") from None


GENERATORS = ("exact", "gipsa")
"""Disturbance generators of the protocol forms (see :func:`disturbance`)."""


def _algorithm_table(table: Table, key: str) -> dict:
    """``[...algorithm_defaults.<algorithm>]``: one algorithm's parameters (plain values, or an
    array of numbers for a tuple parameter, returned as a tuple)."""
    scoped = table.table(key)
    out = {}
    for sub, item in scoped.data.items():
        if isinstance(item, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item):
            item = tuple(item)
        elif not isinstance(item, (int, float, str, bool)):
            raise scoped.error(sub, f"expected a number, string, boolean or an array of numbers, got {item!r}")
        out[sub] = item
    return out


def _test_defaults(where: Table) -> dict:
    """A protocol table's ``algorithm_defaults``: tables of one algorithm each."""
    ad = where.table("algorithm_defaults")
    out = {}
    for key, value in ad.data.items():
        if not isinstance(value, dict):
            raise ad.error(key, f"expected a table of one algorithm's parameters ([...algorithm_defaults.<algorithm>]), "
                                f"got {value!r}")
        out[key] = _algorithm_table(ad, key)
    return out


def _parse(root: Table) -> Suite:
    root.check_keys({"suite", "specification", "algorithm_defaults", "metrics", "simple_step", "step_changes",
                     "chirp", "tests"})
    ad = root.table("algorithm_defaults")
    algorithm_defaults: dict = {}
    for key, value in ad.data.items():
        if isinstance(value, dict):   # [algorithm_defaults.<algorithm>]: for that algorithm only
            algorithm_defaults[key] = _algorithm_table(ad, key)
        elif isinstance(value, (int, float, str, bool)):
            algorithm_defaults[key] = value
        else:
            raise ad.error(key, f"expected a number, string, boolean or a table of one algorithm's "
                                f"parameters, got {value!r}")
    sp = root.table("specification")
    sp.check_keys({"transient_s", "ga_db", "da_db", "ma_db"})
    specification = {k: sp.get(k, float, positive=True) for k in sp.data}
    s = root.table("suite")
    s.check_keys({"name", "description", "plant", "amplitude", "duration"})
    name = s.get("name", str)
    plant = s.get("plant", str, "")
    if s.has("plant") and not plant.strip():
        raise s.error("plant", "expected a plant name, got an empty string")
    amplitude = s.get("amplitude", float, None, positive=True)
    if amplitude is None and any(root.has(k) for k in ("simple_step", "step_changes", "chirp")):
        raise s.error("amplitude", "missing; expected a number (the tone amplitude of simple_step, "
                                   "step_changes and chirp tests)")
    duration = s.get("duration", float, positive=True)
    metrics = MetricSettings.from_table(root.table("metrics"))
    tests: list[TestSpec] = []
    need_on = metrics.min_on_s
    psd_before = metrics.psd_window_before_off_s[0]

    def check_windows(t_on: float, t_off: float, where: Table, key: str = "t_on"):
        ss = metrics.steady_state_after_on_s
        if ss is not None and t_on + ss >= t_off - _EPS:
            raise where.error(key, f"a disturbance on for more than metrics.steady_state_after_on_s = {ss:g} s "
                                   f"(the steady-state window [t_on + {ss:g}, t_off)); it is on over "
                                   f"[{t_on:g}, {t_off:g}) s")
        if t_off - t_on < need_on - _EPS or t_off < psd_before - _EPS:
            raise where.error(key, f"a disturbance on for at least {need_on:g} s and ending at {psd_before:g} s "
                                   f"or later (GA uses its last {metrics.ga_window_s:g} s, the PSD the window "
                                   f"{psd_before:g} to {metrics.psd_window_before_off_s[1]:g} s before it ends); "
                                   f"it is on over [{t_on:g}, {t_off:g}) s")

    def unique(test_id: str, where: Table, key: str):
        if any(t.test_id == test_id for t in tests):
            raise where.error(key, f"unique tests, '{test_id}' appears twice")

    def add(test_id: str, kind: str, segments: list[Segment], where: Table,
            amplitudes: tuple[float, ...] = (), phases: tuple[float, ...] = (), generator: str = "exact"):
        t_prev = 0.0
        for seg in segments:
            if seg.t_start < t_prev - _EPS:
                raise where.error("t_on", "segments in time order without overlap")
            if seg.t_end <= seg.t_start:
                raise where.error("t_on", "positive segment durations")
            t_prev = seg.t_end
        t_on, t_off = segments[0].t_start, segments[-1].t_end
        check_windows(t_on, t_off, where)
        if segments[-1].t_end > duration + _EPS:
            raise where.error("t_on", f"the disturbance to end by suite.duration = {duration:g} s, "
                                      f"it ends at {segments[-1].t_end:g} s")
        unique(test_id, where, "tones_hz")
        tests.append(TestSpec(name, test_id, kind, amplitude, duration, tuple(segments),
                              where.source, where.path, amplitudes, phases, metrics=metrics,
                              generator=generator, algorithm_defaults=_test_defaults(where)))

    if root.has("simple_step"):
        st = root.table("simple_step")
        st.check_keys({"t_on", "t_off", "tones_hz", "amplitudes", "phases_deg", "algorithm_defaults"})
        t_on = st.get("t_on", float, nonnegative=True)
        t_off = st.get("t_off", float, positive=True)
        need = max(need_on, metrics.transient_window_after_on_s[1])
        if t_off - t_on < need - _EPS:
            raise st.error("t_off", f"at least {need:g} s after t_on (GA uses the last {metrics.ga_window_s:g} s, "
                                    f"the transient ratio the window [t_on + "
                                    f"{metrics.transient_window_after_on_s[0]:g}, t_on + "
                                    f"{metrics.transient_window_after_on_s[1]:g})), got {t_off - t_on:g} s")
        sets = [_check_freqs(st, f"tones_hz[{i}]", tones, None)
                for i, tones in enumerate(st.get("tones_hz", list))]
        sizes = [len(f) for f in sets]
        amps = _per_tone(st, "amplitudes", sizes)
        phases = _per_tone(st, "phases_deg", sizes)
        for f, a, p in zip(sets, amps, phases):
            add("step-" + "-".join(f"{x:g}" for x in f), "simple_step", [Segment(t_on, t_off, f, f)], st, a, p)

    if root.has("step_changes"):
        sc = root.table("step_changes")
        sc.check_keys({"t_on", "segment", "order", "series", "amplitudes", "phases_deg"})
        t_on = sc.get("t_on", float, nonnegative=True)
        seg_len = sc.get("segment", float, positive=True)
        order = sc.get("order", list)
        if not order or not all(isinstance(o, str) for o in order):
            raise sc.error("order", "expected a non-empty array of sequence names")
        for series in sc.tables("series"):
            sid = series.get("id", str)
            seqs = {}
            n = None
            for key in sorted(set(order)):
                seqs[key] = _check_freqs(series, key, series.get(key, list), n)
                n = len(seqs[key])
            series.check_keys({"id", "amplitudes", "phases_deg", *order})
            per = {}
            for key in ("amplitudes", "phases_deg"):
                per[key] = (_per_tone(series, key, [n]) if series.has(key) else _per_tone(sc, key, [n]))[0]
            segs = [Segment(t_on + i * seg_len, t_on + (i + 1) * seg_len, seqs[o], seqs[o])
                    for i, o in enumerate(order)]
            add(f"change-{sid}", "step_change", segs, series, per["amplitudes"], per["phases_deg"])

    if root.has("chirp"):
        ch = root.table("chirp")
        ch.check_keys({"t_on", "t_sweep", "sweep", "hold", "bands_hz", "amplitudes", "phases_deg", "generator",
                       "algorithm_defaults"})
        generator = ch.get("generator", str, "exact")
        if generator not in GENERATORS:
            raise ch.error("generator", f"expected one of {', '.join(GENERATORS)}, got {generator!r}")
        t_on = ch.get("t_on", float, nonnegative=True)
        t_sweep = ch.get("t_sweep", float, positive=True)
        sweep = ch.get("sweep", float, positive=True)
        hold = ch.get("hold", float, positive=True)
        if t_sweep <= t_on:
            raise ch.error("t_sweep", f"after t_on = {t_on:g} s, got {t_sweep:g}")
        bands = ch.get("bands_hz", list)
        lo, hi = [], []
        for i, band in enumerate(bands):
            b = _check_freqs(ch, f"bands_hz[{i}]", band, 2)
            if b[1] <= b[0]:
                raise ch.error(f"bands_hz[{i}]", f"expected [low, high] with low < high, got {band}")
            lo.append(b[0])
            hi.append(b[1])
        if not lo:
            raise ch.error("bands_hz", "expected at least one band")
        lo, hi = tuple(lo), tuple(hi)
        amps = _per_tone(ch, "amplitudes", [len(lo)])[0]
        phases = _per_tone(ch, "phases_deg", [len(lo)])[0]
        t1 = t_sweep
        segs = [Segment(t_on, t1, lo, lo), Segment(t1, t1 + sweep, lo, hi),
                Segment(t1 + sweep, t1 + sweep + hold, hi, hi),
                Segment(t1 + sweep + hold, t1 + 2 * sweep + hold, hi, lo),
                Segment(t1 + 2 * sweep + hold, t1 + 2 * sweep + 2 * hold, lo, lo)]
        add("chirp-" + "-".join(f"{a:g}to{b:g}" for a, b in zip(lo, hi)), "chirp", segs, ch, amps, phases,
            generator)

    for gt in root.tables("tests"):
        gt.check_keys({"id", "kind", "t_on", "t_off", "components", "compensated_harmonics"})
        test_id = gt.get("id", str)
        if not test_id.strip():
            raise gt.error("id", "expected a non-empty test id")
        t_on, t_off = _on_off(gt, None, None, duration)
        check_windows(t_on, t_off, gt)
        comps: list[Component] = []
        for i, c in enumerate(gt.tables("components")):
            ctype = c.get("type", str)
            if ctype not in COMPONENT_TYPES:
                raise c.error("type", f"expected one of {', '.join(COMPONENT_TYPES)}, got {ctype!r}")
            c_on, c_off = _on_off(c, t_on, t_off, duration)
            if ctype == "tone":
                comps.append(_parse_tone(c, i, c_on, c_off, amplitude))
            elif ctype == "harmonics":
                comps.append(_parse_harmonics(c, i, c_on, c_off, amplitude))
            else:
                comps.append(_parse_broadband(c, i, c_on, c_off))
        if not comps:
            raise gt.error("components", "expected at least one component ([[tests.components]])")
        default_kind = ("harmonics" if any(isinstance(c, Harmonics) for c in comps)
                        else "tones" if any(isinstance(c, Tone) for c in comps) else "broadband")
        kind = gt.get("kind", str, default_kind)
        if not kind.strip() or kind in KINDS:
            raise gt.error("kind", f"a free-text kind other than {', '.join(KINDS)} (those come from their "
                                   f"own tables), got {kind!r}")
        n_comp = gt.get("compensated_harmonics", int, 0, nonnegative=True)
        spec = TestSpec(name, test_id, kind, amplitude or 0.0, duration, (), gt.source, gt.path,
                        components=tuple(comps), on_off=(t_on, t_off), metrics=metrics,
                        compensated_harmonics=n_comp)
        if n_comp and n_comp > len(spec.harmonic_numbers):
            raise gt.error("compensated_harmonics", f"at most the {len(spec.harmonic_numbers)} harmonics of the "
                                                    f"test's harmonic set on at t_off, got {n_comp}")
        fundamentals = {c.fundamental_hz for c in spec.harmonic_components}
        if len(fundamentals) > 1:
            raise gt.error("components", "one fundamental per test among the harmonic sets on at t_off, got "
                                         + ", ".join(f"{f:g}" for f in sorted(fundamentals)) + " Hz")
        if spec.harmonic_components and t_off - t_on < metrics.harmonic_window_length_s - _EPS:
            raise gt.error("t_on", f"a disturbance on for at least {metrics.harmonic_window_length_s:g} s "
                                   f"(the harmonic metrics use its last {metrics.harmonic_window_length_s:g} s); "
                                   f"it is on over [{t_on:g}, {t_off:g}) s")
        unique(test_id, gt, "id")
        tests.append(spec)

    if not tests:
        raise root.error("simple_step", "at least one of simple_step, step_changes, chirp, tests")
    return Suite(name, s.get("description", str, ""), tuple(tests), root.data, specification,
                 algorithm_defaults, plant, metrics, root.source)


def suite_names() -> list[str]:
    """Names of the suites defined in the scenarios folder and by plugin packages (``arb_bench.suites``)."""
    from .plugins import suite_files

    return sorted(suite_files())


def _looks_like_path(text: str) -> bool:
    seps = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return text.endswith(".toml") or any(c in text for c in seps) or text.startswith(("~", "."))


def load_suite(name_or_path: str | os.PathLike) -> Suite:
    """Load a suite by name (``scenarios/<name>.toml``) or by file path.

    A path is anything ending in ``.toml``, holding a directory separator or starting
    with ``~`` or ``.`` (``~`` is expanded). A bare file name such as ``level1.toml``
    that is not in the working directory is looked up in the scenarios folder.
    A missing file is a one-line :class:`~benchmark.errors.ConfigError`; an unknown
    name an :class:`~benchmark.errors.UnknownNameError` listing the known suites.
    """
    text = os.fspath(name_or_path)
    if not isinstance(text, str) or not text.strip():
        raise UnknownNameError("suite", str(text), suite_names())
    if not isinstance(name_or_path, os.PathLike) and not _looks_like_path(text):
        from .plugins import suite_files

        files = suite_files()
        if text not in files:
            raise UnknownNameError("suite", text, files)
        return _parse(read_toml(files[text][0]))
    path = Path(text).expanduser()
    if not path.exists() and not path.is_absolute() and len(path.parts) == 1:
        packaged = data_dir("scenarios") / path.name
        if packaged.is_file():
            path = packaged
    if not path.exists():
        raise ConfigError(path, "(file)", "an existing suite file (no such file; give a suite name "
                                          f"({', '.join(suite_names())}) or a path to a .toml file)")
    if not path.is_file():
        raise ConfigError(path, "(file)", "a suite file, got a directory")
    try:
        table = read_toml(path)
    except OSError as exc:
        raise ConfigError(path, "(file)", f"a readable file ({exc.strerror or exc})") from None
    return _parse(table)


# --------------------------------------------------------------------------- disturbances
def _on_mask(t: np.ndarray, t_start: float, t_end: float) -> np.ndarray:
    return (t >= t_start - _EPS) & (t < t_end - _EPS)


def disturbance(test: TestSpec, fs: float, n_samples: int | None = None, *,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Disturbance record of a test and each tone's instantaneous frequency.

    Parameters
    ----------
    test : TestSpec
    fs : float
        Sampling rate in Hz; sample k is at t = k / fs.
    n_samples : int, optional
        Record length (default ``round(test.duration * fs)``).
    seed : int, default 0
        Root seed of the run: seeded harmonic phases and broadband noise are drawn from
        ``derive_rng(seed, "disturbance", test_id, str(component index))``. Tests without
        seeded parts (every protocol test) do not depend on it.

    Returns
    -------
    p : numpy.ndarray
        Protocol forms: ``sum_i amplitude_i * sin(phi_i(t))`` while on, 0 elsewhere;
        ``phi_i`` is the initial phase plus the exact integral of ``2 pi f_i(t)`` from
        ``t_on``, so it is continuous (``generator = "gipsa"``: the forward-Euler integrals of
        the benchmark's chirp generator block from t = 0, :func:`_gipsa_generator`). General
        tests: the sum of the components.
    freqs : numpy.ndarray, shape (n_tracks, n_samples)
        Instantaneous frequency in Hz (NaN while off) of each tone (protocol forms), or
        of each tone component and each harmonic set's fundamental (general tests).
    """
    n = int(round(test.duration * fs)) if n_samples is None else int(n_samples)
    t = np.arange(n) / fs
    p = np.zeros(n)
    if test.is_general:
        return _general(test, fs, t, p, seed, "disturbance")
    freqs = np.full((test.n_tones, n), np.nan)
    amps = test.tone_amplitudes
    phase0 = np.deg2rad(np.asarray(test.phases_deg, dtype=float)) if test.phases_deg else np.zeros(test.n_tones)
    if test.generator == "gipsa":
        return _gipsa_generator(test, fs, t, amps, phase0, p, freqs)
    for seg in test.segments:
        mask = _on_mask(t, seg.t_start, seg.t_end)
        tau = t[mask] - seg.t_start
        length = seg.t_end - seg.t_start
        for i, (fa, fb) in enumerate(zip(seg.f_start, seg.f_end)):
            slope = (fb - fa) / length
            phase = phase0[i] + 2 * np.pi * (fa * tau + 0.5 * slope * tau**2)
            p[mask] += amps[i] * np.sin(phase)
            freqs[i, mask] = fa + slope * tau
            phase0[i] += 2 * np.pi * (fa * length + 0.5 * slope * length**2)
    return p, freqs


def _gipsa_generator(test: TestSpec, fs: float, t: np.ndarray, amps, phase0: np.ndarray, p: np.ndarray,
                     freqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The benchmark's Simulink chirp generator block, sample for sample.

    Per tone, two forward-Euler discrete integrators at ``dt = 1/fs`` running from t = 0: the
    frequency, from the first segment's start value, integrates the slope of the segment each
    sample is in (``f[k] = f[k-1] + dt slope[k-1]``); the phase in cycles integrates the
    frequency (``c[k] = c[k-1] + dt f[k-1]``, ``c[0] = 0``); the output is
    ``amplitude sin(2 pi c[k] + phase)`` switched on at ``t_on`` and off at ``t_off`` (the
    block's step gates). Against the exact integral the ramps lag by a sample and the phase
    drifts by up to about 10 degrees during a sweep (level 1: at most 0.0176 V of 0.1);
    the seed's Table III is computed on this signal.
    """
    dt = 1.0 / fs
    on = _on_mask(t, test.t_on, test.t_off)
    for i in range(test.n_tones):
        slope = np.zeros(t.size)
        for seg in test.segments:
            if seg.f_end[i] != seg.f_start[i]:
                slope[_on_mask(t, seg.t_start, seg.t_end)] = (seg.f_end[i] - seg.f_start[i]) / (seg.t_end - seg.t_start)
        f = test.segments[0].f_start[i] + np.concatenate(([0.0], np.cumsum(slope[:-1]) * dt))
        cycles = np.concatenate(([0.0], np.cumsum(f[:-1]) * dt))
        p[on] += amps[i] * np.sin(2 * np.pi * cycles[on] + phase0[i])
        freqs[i, on] = f[on]
    return p, freqs


def input_disturbance(test: TestSpec, fs: float, n_samples: int | None = None, *,
                      seed: int = 0) -> np.ndarray | None:
    """The record of a test's components that enter at the plant input (``entry = "input"``).

    Parameters
    ----------
    test : TestSpec
    fs : float
        Sampling rate in Hz.
    n_samples : int, optional
        Record length (default ``round(test.duration * fs)``).
    seed : int, default 0
        Root seed (the same labels as :func:`disturbance`: a component draws the same noise
        whichever record it belongs to).

    Returns
    -------
    numpy.ndarray or None
        The sum of those components in plant input units, None when the test has none.
    """
    if not any(isinstance(c, Broadband) and c.entry == "input" for c in test.components):
        return None
    n = int(round(test.duration * fs)) if n_samples is None else int(n_samples)
    return _general(test, fs, np.arange(n) / fs, np.zeros(n), seed, "input")[0]


def _general(test: TestSpec, fs: float, t: np.ndarray, p: np.ndarray, seed: int, entry: str):
    tracks = [c for c in test.components if isinstance(c, (Tone, Harmonics))]
    freqs = np.full((len(tracks), t.size), np.nan)
    row = 0
    for c in test.components:
        if (c.entry if isinstance(c, Broadband) else "disturbance") != entry:
            if not isinstance(c, Broadband):
                row += 1
            continue
        mask = _on_mask(t, c.t_on, c.t_off)
        tau = t[mask] - c.t_on
        if isinstance(c, Tone):
            slope = (c.f_end_hz - c.f_start_hz) / (c.t_off - c.t_on)
            phase = np.deg2rad(c.phase_deg) + 2 * np.pi * (c.f_start_hz * tau + 0.5 * slope * tau**2)
            p[mask] += c.amplitude * np.sin(phase)
            freqs[row, mask] = c.f_start_hz + slope * tau
            row += 1
        elif isinstance(c, Harmonics):
            phases = c.phases_rad(seed, test.test_id)
            part = np.zeros(tau.size)
            for h, a, ph in zip(c.harmonics, c.amplitudes, phases):
                part += a * np.sin(2 * np.pi * h * c.fundamental_hz * tau + ph)
            p[mask] += part
            freqs[row, mask] = c.fundamental_hz
            row += 1
        else:
            from .lti import sos_filter
            from .plant import derive_rng
            rng = derive_rng(seed, "disturbance", test.test_id, str(c.index))
            white = c.std * rng.standard_normal(int(np.count_nonzero(mask)))
            delay, sos = c.sos()
            p[mask] += sos_filter(sos, white, delay)
    return p, freqs
