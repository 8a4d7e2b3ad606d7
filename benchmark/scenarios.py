"""Disturbance scenarios: suites of tests defined declaratively in ``scenarios/*.toml``.

A suite holds three kinds of test, as in the benchmark protocol:

``simple_step``
    tones of constant frequency switched on at ``t_on`` and off at ``t_off``;
``step_change``
    segments of ``segment`` s following an order such as seq1 -> seq2 -> seq1 -> seq3 -> seq1;
``chirp``
    hold the low frequency, sweep linearly to the high one, hold, sweep back, hold.

Every test expands to a list of :class:`Segment` objects over which each tone's
frequency is linear in time; the disturbance phase is the exact integral of that
frequency, so it is continuous at every frequency change. Times are in s and
frequencies in Hz; the sampling rate comes from the plant.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .config import Table, data_dir, read_toml
from .errors import ConfigError, UnknownNameError

__all__ = ["Segment", "TestSpec", "Suite", "load_suite", "suite_names", "disturbance"]

KINDS = ("simple_step", "step_change", "chirp")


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
        Suite name, test identifier and kind (one of ``simple_step``, ``step_change``, ``chirp``).
    amplitude : float
        Amplitude of every tone (input units).
    duration : float
        Record length in s.
    segments : tuple of Segment
        Frequency schedule while the disturbance is on.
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

    @property
    def t_on(self) -> float:
        """Time the disturbance is switched on (s)."""
        return self.segments[0].t_start

    @property
    def t_off(self) -> float:
        """Time the disturbance is switched off (s)."""
        return self.segments[-1].t_end

    @property
    def n_tones(self) -> int:
        """Number of simultaneous tones."""
        return len(self.segments[0].f_start)

    @property
    def final_tones_hz(self) -> tuple[float, ...]:
        """Tone frequencies during the last segment (the ones DA is measured at)."""
        return self.segments[-1].f_end

    @property
    def tones_label(self) -> str:
        """Frequencies of the test as text (first segment, or the chirp band)."""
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
        Expanded tests, in file order (simple steps, step changes, chirps).
    source : dict
        The validated declarative definition (round-trips through :meth:`from_data`).
    """

    name: str
    description: str
    tests: tuple[TestSpec, ...]
    source: dict = field(repr=False, compare=True)
    specification: dict = field(default_factory=dict)
    algorithm_defaults: dict = field(default_factory=dict)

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
        """Check every frequency is below the Nyquist frequency of rate ``fs`` (Hz)."""
        nyq = fs / 2
        for t in self.tests:
            for seg in t.segments:
                for f in seg.f_start + seg.f_end:
                    if f >= nyq:
                        raise ConfigError(t.source_file or self.name, t.source_field or f"test {t.test_id}",
                                          f"frequencies below Nyquist ({nyq:g} Hz at fs = {fs:g} Hz) "
                                          f"for test {t.test_id}, got {f:g} Hz")


def _parse(root: Table) -> Suite:
    root.check_keys({"suite", "specification", "algorithm_defaults", "simple_step", "step_changes", "chirp"})
    ad = root.table("algorithm_defaults")
    for key, value in ad.data.items():
        if not isinstance(value, (int, float, str, bool)):
            raise ad.error(key, f"expected a number, string or boolean, got {value!r}")
    algorithm_defaults = dict(ad.data)
    sp = root.table("specification")
    sp.check_keys({"transient_s", "ga_db", "da_db", "ma_db"})
    specification = {k: sp.get(k, float, positive=True) for k in sp.data}
    s = root.table("suite")
    s.check_keys({"name", "description", "amplitude", "duration"})
    name = s.get("name", str)
    amplitude = s.get("amplitude", float, positive=True)
    duration = s.get("duration", float, positive=True)
    tests: list[TestSpec] = []

    def add(test_id: str, kind: str, segments: list[Segment], where: Table):
        t_prev = 0.0
        for seg in segments:
            if seg.t_start < t_prev - 1e-12:
                raise where.error("t_on", "segments in time order without overlap")
            if seg.t_end <= seg.t_start:
                raise where.error("t_on", "positive segment durations")
            t_prev = seg.t_end
        t_on, t_off = segments[0].t_start, segments[-1].t_end
        if t_off - t_on < 3.0 - 1e-12 or t_off < 4.0 - 1e-12:
            raise where.error("t_on", "a disturbance on for at least 3 s and ending at 4 s or later "
                                      f"(GA uses its last 3 s, the PSD the window 4 to 1 s before it ends); "
                                      f"it is on over [{t_on:g}, {t_off:g}) s")
        if segments[-1].t_end > duration + 1e-12:
            raise where.error("t_on", f"the disturbance to end by suite.duration = {duration:g} s, "
                                      f"it ends at {segments[-1].t_end:g} s")
        if any(t.test_id == test_id for t in tests):
            raise where.error("tones_hz", f"unique tests, '{test_id}' appears twice")
        tests.append(TestSpec(name, test_id, kind, amplitude, duration, tuple(segments),
                              where.source, where.path))

    if root.has("simple_step"):
        st = root.table("simple_step")
        st.check_keys({"t_on", "t_off", "tones_hz"})
        t_on = st.get("t_on", float, nonnegative=True)
        t_off = st.get("t_off", float, positive=True)
        if t_off - t_on < 3.0:
            raise st.error("t_off", f"at least 3 s after t_on (GA uses the last 3 s), got {t_off - t_on:g} s")
        for i, tones in enumerate(st.get("tones_hz", list)):
            f = _check_freqs(st, f"tones_hz[{i}]", tones, None)
            add("step-" + "-".join(f"{x:g}" for x in f), "simple_step", [Segment(t_on, t_off, f, f)], st)

    if root.has("step_changes"):
        sc = root.table("step_changes")
        sc.check_keys({"t_on", "segment", "order", "series"})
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
            series.check_keys({"id", *order})
            segs = [Segment(t_on + i * seg_len, t_on + (i + 1) * seg_len, seqs[o], seqs[o])
                    for i, o in enumerate(order)]
            add(f"change-{sid}", "step_change", segs, series)

    if root.has("chirp"):
        ch = root.table("chirp")
        ch.check_keys({"t_on", "t_sweep", "sweep", "hold", "bands_hz"})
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
        t1 = t_sweep
        segs = [Segment(t_on, t1, lo, lo), Segment(t1, t1 + sweep, lo, hi),
                Segment(t1 + sweep, t1 + sweep + hold, hi, hi),
                Segment(t1 + sweep + hold, t1 + 2 * sweep + hold, hi, lo),
                Segment(t1 + 2 * sweep + hold, t1 + 2 * sweep + 2 * hold, lo, lo)]
        add("chirp-" + "-".join(f"{a:g}to{b:g}" for a, b in zip(lo, hi)), "chirp", segs, ch)

    if not tests:
        raise root.error("simple_step", "at least one of simple_step, step_changes, chirp")
    return Suite(name, s.get("description", str, ""), tuple(tests), root.data, specification,
                 algorithm_defaults)


def suite_names() -> list[str]:
    """Names of the suites defined in the scenarios folder."""
    return sorted(p.stem for p in data_dir("scenarios").glob("*.toml") if p.stem != "thresholds")


def load_suite(name_or_path: str) -> Suite:
    """Load a suite by name (``scenarios/<name>.toml``) or by file path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = data_dir("scenarios") / f"{name_or_path}.toml"
        if not path.is_file():
            raise UnknownNameError("suite", name_or_path, suite_names())
    suite = _parse(read_toml(path))
    return suite


def disturbance(test: TestSpec, fs: float, n_samples: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Disturbance record of a test and each tone's instantaneous frequency.

    Parameters
    ----------
    test : TestSpec
    fs : float
        Sampling rate in Hz; sample k is at t = k / fs.
    n_samples : int, optional
        Record length (default ``round(test.duration * fs)``).

    Returns
    -------
    p : numpy.ndarray
        ``amplitude * sum_i sin(phi_i(t))`` while on, 0 elsewhere; ``phi_i`` is the exact
        integral of ``2 pi f_i(t)`` from ``t_on``, so it starts at 0 and is continuous.
    freqs : numpy.ndarray, shape (n_tones, n_samples)
        Instantaneous frequency of each tone in Hz (NaN while off).
    """
    n = int(round(test.duration * fs)) if n_samples is None else int(n_samples)
    t = np.arange(n) / fs
    p = np.zeros(n)
    freqs = np.full((test.n_tones, n), np.nan)
    phase0 = np.zeros(test.n_tones)
    for seg in test.segments:
        mask = (t >= seg.t_start - 1e-12) & (t < seg.t_end - 1e-12)
        tau = t[mask] - seg.t_start
        length = seg.t_end - seg.t_start
        for i, (fa, fb) in enumerate(zip(seg.f_start, seg.f_end)):
            slope = (fb - fa) / length
            phase = phase0[i] + 2 * np.pi * (fa * tau + 0.5 * slope * tau**2)
            p[mask] += test.amplitude * np.sin(phase)
            freqs[i, mask] = fa + slope * tau
            phase0[i] += 2 * np.pi * (fa * length + 0.5 * slope * length**2)
    return p, freqs
