"""What a disturbance observer's Q can reach on a benchmark test when its estimates are exact.

Once the frequency estimates have settled, the observer of Chen & Tomizuka is a linear
time-invariant loop: the residual is ``S y_ol`` with ``S = (1 - z^-m Q) / (1 + G_n C + Q Delta)``
(:meth:`benchmark.algorithms.anbdo.ANBDOBase.frozen_loop`; the open-loop record ``y_ol`` of the
test, its tones and its noise). The steady-state numbers of a simple step (GA, DA, MA over the
protocol's windows) then follow from ``S`` alone, without a simulation: this module filters the
test's own open-loop record by ``S`` (in the frequency domain, zero-padded to four times the
record, i.e. the linear convolution for any ``S`` whose impulse response dies out within three
records) and scores it with :func:`benchmark.scoring.score_test`, the runner's scoring.

It answers "can any damping of this Q design meet these numbers on this test?": with the Q
frozen at the true tones, the simulated loop and this evaluation agree to the printed digits on
the official models (``tests/test_limits.py``), so a grid over the per-tone dampings maps the
design's reach. A damping whose loop is unstable (the return difference ``L = 1 + Q Delta /
(1 + G_n C)`` encircles 0; Q, Delta and the baseline loop being stable) is not scored. The transient
numbers (T ratio, the 3-s energy) are scored too, but for a Q active from ``t = 0``: the loop's own
response to the tone's onset and its noise ratio, without the adaptation's transient (a floor of what
the observer reaches with that Q).

``python -m benchmark limits level2`` prints, per simple step of a level, how many dampings of
the grid meet the published DA of every tone and the published MA, the best margin, and the
lowest T ratio among the points that meet them.

The same frozen loop measures how much of a number is the noise record (:func:`noise_spread`,
``limits --noise-spread N``): the test's noise replaced by phase-randomised surrogates of it (its own
amplitude spectrum, other phases), the tones and the loop unchanged. A DA read from one 3-s PSD
window moves by decibels from one such record to the next, and the T ratio by hundredths, so
differences below that spread are the record's, not the algorithm's.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .plant import derive_rng
from .registry import make_algorithm
from .runner import AlgorithmChoice, effective_params, resolve_plant, open_loop_records
from .scenarios import Suite, TestSpec
from .scoring import score_test

__all__ = ["FrozenTest", "filter_by_response", "encirclements", "frozen_test", "reach", "format_reach",
           "surrogate_noises", "noise_spread", "format_noise_spread"]

PAD = 4
"""The record is zero-padded to this many times its length before the frequency-domain filter."""


def filter_by_response(x: np.ndarray, response) -> np.ndarray:
    """``x`` filtered by the LTI system of frequency response ``response(w)`` (rad/sample).

    The product of the spectra on the grid of a ``PAD``-times zero-padded FFT: the linear
    convolution with the impulse response truncated at ``(PAD - 1) len(x)`` samples (exact to
    rounding for a stable response that has decayed by then).
    """
    x = np.asarray(x, dtype=float)
    return _filter_on_grid(x, response(_grid(x.size)))


def _grid(n: int) -> np.ndarray:
    """``w`` (rad/sample) of the ``rfft`` of a record of ``n`` samples zero-padded ``PAD`` times."""
    return 2.0 * np.pi * np.fft.rfftfreq(PAD * n)


def _filter_on_grid(x: np.ndarray, h: np.ndarray, spectrum: np.ndarray | None = None) -> np.ndarray:
    """``x`` filtered by ``h`` given on :func:`_grid` (``spectrum``: ``x``'s padded rfft, if kept)."""
    n_fft = PAD * x.size
    spectrum = np.fft.rfft(x, n_fft) if spectrum is None else spectrum
    return np.fft.irfft(spectrum * h, n_fft)[:x.size]


def encirclements(return_difference: np.ndarray) -> int:
    """Encirclements of 0 by a real-coefficient ``L(e^jw)`` sampled on ``0 <= w <= pi``
    (clockwise negative): twice the phase change over the half circle, in turns."""
    phase = np.unwrap(np.angle(np.asarray(return_difference)))
    return int(round((phase[-1] - phase[0]) / math.pi))


@dataclass(frozen=True)
class FrozenTest:
    """A test's open-loop records and a built observer, ready for frozen-Q evaluations."""

    suite: Suite
    test: TestSpec
    fs: float
    y_ol: np.ndarray
    y_noise: np.ndarray
    algorithm: object
    _w: np.ndarray = field(init=False, repr=False)
    _spectrum: np.ndarray = field(init=False, repr=False)
    _responses: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # what every evaluation shares: the grid, the record's spectrum and the loop without Q
        w = _grid(self.y_ol.size)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_spectrum", np.fft.rfft(self.y_ol, PAD * self.y_ol.size))
        object.__setattr__(self, "_responses", self.algorithm.frozen_loop_responses(w))

    def evaluate(self, alphas=None) -> dict:
        """The scored row (``score_test``'s columns) with the Q frozen at the test's tones and
        dampings ``alphas`` (one per tone or one shared; None: the ones the observer's setting
        chooses there), plus ``encirclements``; an unstable loop gives only ``encirclements``
        and ``stable = False``."""
        return self.evaluate_many(alphas, ())[0]

    def evaluate_many(self, alphas=None, noises: Sequence[np.ndarray] = ()) -> list[dict]:
        """:meth:`evaluate` on the test's record, then on each of ``noises`` in place of its noise
        (records of the same length: the tone part of the open-loop record is kept), all with the
        one frozen loop of ``alphas``; an unstable loop gives the record's row only."""
        s, ret = self.algorithm.frozen_loop(self.test.da_tones_hz, alphas, self._w, self._responses)
        turns = encirclements(ret)
        if turns != 0:
            return [{"stable": False, "encirclements": turns}]
        tone = self.y_ol - self.y_noise
        rows = []
        for noise in (None, *noises):
            y_noise = self.y_noise if noise is None else np.asarray(noise, dtype=float)
            y_ol = self.y_ol if noise is None else tone + y_noise
            y_cl = _filter_on_grid(y_ol, s, self._spectrum if noise is None else None)
            row = score_test(self.test, self.fs, y_ol, y_cl, y_noise, self.suite.specification, self.suite.metrics)
            row.update(stable=True, encirclements=0)
            rows.append(row)
        return rows


def frozen_test(suite: Suite, test_id: str, algorithm: str = "anbdo-multiq", params: Mapping | None = None, *,
                plant=None, plant_data: str | None = None, seed: int = 0) -> FrozenTest:
    """The observer ``algorithm`` (with the suite's defaults for it, then ``params``) built for
    the loop of the suite's plant, and the open-loop records of its simple step ``test_id``."""
    test = suite.test(test_id)
    if test.kind != "simple_step":
        raise ConfigError(f"suite {suite.name}", test_id, "a simple-step test (frozen tones)")
    plant = resolve_plant(suite, plant, plant_data)
    algo = make_algorithm(algorithm, **effective_params(suite, AlgorithmChoice(algorithm, dict(params or {})), test))
    if not hasattr(algo, "frozen_loop_responses"):
        raise ConfigError(f"algorithm {algorithm}", "frozen_loop", "a disturbance observer with a frozen-Q loop")
    records = open_loop_records(plant, test, seed)
    algo.reset(plant.loop_context(records.y_ol.size, seed))
    algo.kernel()
    return FrozenTest(suite, test, float(plant.fs), records.y_ol, records.y_noise, algo)


def _column(row: Mapping, *names: str) -> float:
    for name in names:
        if name in row and row[name] is not None and np.isfinite(row[name]):
            return float(row[name])
    return math.nan


def _point(row: Mapping, n: int) -> tuple[np.ndarray, float, float]:
    """Each tone's DA, MA and the T ratio of a scored row (the authors' windows where it has them)."""
    da = np.array([_column(row, f"da_{i + 1}_exact_db", f"da_{i + 1}_db") for i in range(n)])
    return da, _column(row, "ma_exact_db", "ma_db"), _column(row, "t_ratio_exact", "t_ratio")


def reach(suite: Suite, targets: Mapping[tuple[float, ...], Mapping], grid: Sequence[float],
          algorithm: str = "anbdo-multiq", params: Mapping | None = None, *, plant=None,
          plant_data: str | None = None, seed: int = 0) -> list[dict]:
    """Per simple step of ``suite`` with a target: the dampings of ``grid`` (per tone, every
    combination) that meet the target DA of every tone and its MA with the Q frozen at the tones.

    ``targets[tones] = {"da_db": [...], "max_amp_db": x}`` (e.g.
    :func:`benchmark.published.simple_step_targets`). Returns one row per test: ``feasible``
    (count of stable grid points meeting every target), ``stable`` (count of stable ones),
    ``points``, ``margin_db`` (the best over the stable points of the smallest of
    ``DA_i - target_i`` and ``target MA - MA``; >= 0 means met), ``alphas`` at that point and its
    ``da_db`` (list), ``ma_db`` (the columns ``da_<i>_exact_db``, ``ma_exact_db``: the authors'
    windows) and ``t_ratio`` (``t_ratio_exact``, Q active from ``t = 0``), with the targets
    ``target_da_db``, ``target_ma_db``, ``target_t_ratio``; ``t_floor``, the lowest T ratio over the
    grid points that meet the DA and MA targets (NaN when none does): with the Q active from
    ``t = 0`` there is no adaptation transient left, so a published T below it is out of this design's
    reach on this record whatever the adaptation; and the setting's own point (its dampings,
    :meth:`FrozenTest.evaluate` with none given): ``own_da_db``, ``own_ma_db``, ``own_t_ratio``.
    """
    plant = resolve_plant(suite, plant, plant_data)
    grid = [float(a) for a in grid]
    rows = []
    for test in suite.tests:
        if test.kind != "simple_step" or tuple(test.da_tones_hz) not in targets:
            continue
        target = targets[tuple(test.da_tones_hz)]
        da_t = np.asarray(target["da_db"], dtype=float)
        ma_t = float(target["max_amp_db"])
        frozen = frozen_test(suite, test.test_id, algorithm, params, plant=plant, seed=seed)
        n = len(test.da_tones_hz)
        best, feasible, stable, points, t_floor = None, 0, 0, 0, math.nan
        for alphas in itertools.product(grid, repeat=n):
            points += 1
            row = frozen.evaluate(np.array(alphas))
            if not row["stable"]:
                continue
            stable += 1
            da, ma, t_ratio = _point(row, n)
            margin = float(min(np.min(da - da_t), ma_t - ma))
            feasible += margin >= 0.0
            if margin >= 0.0:
                t_floor = float(np.fmin(t_floor, t_ratio))
            if best is None or margin > best["margin_db"]:
                best = {"margin_db": margin, "alphas": list(alphas), "da_db": da.tolist(), "ma_db": ma,
                        "t_ratio": t_ratio}
        own = frozen.evaluate()
        own_da, own_ma, own_t = _point(own, n) if own["stable"] else (np.array([]), math.nan, math.nan)
        own_point = {"own_da_db": own_da.tolist(), "own_ma_db": own_ma, "own_t_ratio": own_t}
        target_t = target.get("t_ratio")
        rows.append({"test_id": test.test_id, "tones_hz": list(test.da_tones_hz), "points": points,
                     "stable": stable, "feasible": feasible, "target_da_db": da_t.tolist(),
                     "target_ma_db": ma_t, "target_t_ratio": math.nan if target_t is None else float(target_t),
                     "t_floor": t_floor, **own_point,
                     **(best or {"margin_db": math.nan, "alphas": [], "da_db": [],
                                 "ma_db": math.nan, "t_ratio": math.nan})})
    return rows


def surrogate_noises(noise: np.ndarray, count: int, seed: int = 0, label: str = "") -> list[np.ndarray]:
    """``count`` phase-randomised surrogates of a noise record: the record's own amplitude spectrum
    (hence its PSD and variance over the record) with independent uniform phases, drawn from the
    generator of ``seed`` and ``label`` (:func:`benchmark.plant.derive_rng`); the mean and the
    Nyquist term keep their phase, so the surrogates are real and have the record's mean."""
    noise = np.asarray(noise, dtype=float)
    spectrum = np.fft.rfft(noise)
    rng = derive_rng(seed, "surrogate-noise", label)
    out = []
    for _ in range(int(count)):
        phase = np.exp(2j * np.pi * rng.random(spectrum.size))
        phase[0] = 1.0
        if noise.size % 2 == 0:
            phase[-1] = 1.0
        out.append(np.fft.irfft(spectrum * phase, noise.size))
    return out


def noise_spread(suite: Suite, algorithm: str = "anbdo-multiq", params: Mapping | None = None, *,
                 realisations: int = 40, tolerance_db: float = 1.0, plant=None, plant_data: str | None = None,
                 seed: int = 0) -> list[dict]:
    """How much of a simple step's numbers is the noise record: per simple step of ``suite``, the
    observer's setting frozen at the true tones (its own dampings) scored on the test's record and
    on ``realisations`` surrogates of its noise (:func:`surrogate_noises`: the same spectrum, other
    phases), the tones unchanged.

    Returns one row per (test, metric) for GA, each tone's DA, MA (the authors' windows) and the T
    ratio: ``record`` (the value on the record), ``mean``, ``std``, ``p5``, ``p95`` over the
    surrogates and, for the dB metrics, ``share_beyond`` (the fraction of surrogates whose value
    differs from the record's by more than ``tolerance_db``). An unstable setting gives no rows.
    """
    if realisations < 2:
        raise ConfigError("noise_spread", "realisations", f"at least 2, got {realisations}")
    plant = resolve_plant(suite, plant, plant_data)
    rows = []
    for test in suite.tests:
        if test.kind != "simple_step":
            continue
        frozen = frozen_test(suite, test.test_id, algorithm, params, plant=plant, seed=seed)
        scored = frozen.evaluate_many(None, surrogate_noises(frozen.y_noise, realisations, seed, test.test_id))
        if not scored[0]["stable"]:
            continue
        n = len(test.da_tones_hz)
        metrics = [("GA", "ga_db")] + [(f"DA{i + 1}" if n > 1 else "DA", f"da_{i + 1}_exact_db") for i in range(n)]
        metrics += [("MA", "ma_exact_db"), ("T ratio", "t_ratio_exact")]
        for name, column in metrics:
            record = float(scored[0][column])
            values = np.array([float(r[column]) for r in scored[1:]])
            row = {"test_id": test.test_id, "metric": name, "column": column, "record": record,
                   "mean": float(values.mean()), "std": float(values.std(ddof=1)),
                   "p5": float(np.percentile(values, 5)), "p95": float(np.percentile(values, 95)),
                   "share_beyond": (float(np.mean(np.abs(values - record) > tolerance_db))
                                    if column.endswith("_db") else math.nan)}
            rows.append(row)
    return rows


def format_noise_spread(rows: Sequence[Mapping], tolerance_db: float = 1.0) -> str:
    """Markdown table of :func:`noise_spread`'s rows."""
    lines = [f"| test | metric | record | surrogates: mean | std | 5 % .. 95 % | share off the record by > "
             f"{tolerance_db:g} dB |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        digits = 2 if r["column"].endswith("_db") else 4
        share = "-" if not math.isfinite(r["share_beyond"]) else f"{100 * r['share_beyond']:.0f} %"
        lines.append(f"| {r['test_id']} | {r['metric']} | {r['record']:.{digits}f} | {r['mean']:.{digits}f} | "
                     f"{r['std']:.{digits}f} | {r['p5']:.{digits}f} .. {r['p95']:.{digits}f} | {share} |")
    return "\n".join(lines)


def _fixed(value, decimals: int) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{decimals}f}"


def _da_ma(da: Sequence[float], ma: float) -> str:
    return (" / ".join(f"{v:.2f}" for v in da) + f"; {ma:.2f}") if len(da) else "-"


def format_reach(rows: Sequence[Mapping]) -> str:
    """Markdown table of :func:`reach`'s rows."""
    lines = ["| test | target DA / MA (dB); T | stable / points | meet all | best margin | at alphas | DA / MA there | "
             "T there | lowest T meeting DA / MA | setting's own: DA / MA; T |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        target = _da_ma(r["target_da_db"], r["target_ma_db"]) + f"; {_fixed(r.get('target_t_ratio'), 4)}"
        alphas = ", ".join(f"{a:.4g}" for a in r["alphas"]) or "-"
        own = _da_ma(r.get("own_da_db", []), r.get("own_ma_db", math.nan))
        own += f"; {_fixed(r.get('own_t_ratio'), 4)}" if own != "-" else ""
        lines.append(f"| {r['test_id']} | {target} | {r['stable']} / {r['points']} | {r['feasible']} | "
                     f"{r['margin_db']:+.2f} | {alphas} | {_da_ma(r['da_db'], r['ma_db'])} | "
                     f"{_fixed(r.get('t_ratio'), 4)} | {_fixed(r.get('t_floor'), 4)} | {own} |")
    return "\n".join(lines)
