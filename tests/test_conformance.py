"""Conformance: every registered algorithm, plant and suite obeys the protocols.

Every test that runs a loop runs on every registered plant, with that plant's short
conformance suite (:data:`SHORT_SUITES`; a plant added without one fails
``test_every_plant_has_a_conformance_suite``).
"""
import functools
import os
from pathlib import Path

import numpy as np
import pytest

from benchmark.algorithms.base import KernelAlgorithm
from benchmark.checker import CheckReport, check_compiled, check_on_plant, check_protocol, supports
from benchmark.errors import NotApplicableError, UnknownNameError
from benchmark.plant import closed_loop_poles
from benchmark.registry import algorithm_class, algorithm_names, load_plant, plant_names, suite_names
from benchmark.runner import AlgorithmChoice, effective_params, run_suite
from benchmark.scenarios import Suite, disturbance, load_suite
from benchmark.simulate import loop_inputs

from helpers import short_suite

ALGORITHMS = algorithm_names()
PLANTS = plant_names()


def stage_suite() -> Suite:
    """Short suite of the test stage: ~1 N force tones in its 20-90 Hz band, 9 s."""
    return Suite.from_data({
        "suite": {"name": "short-stage", "description": "short test-stage suite", "amplitude": 1.0,
                  "duration": 9.0},
        "algorithm_defaults": {"n": 1},
        "simple_step": {"t_on": 1.0, "t_off": 7.0, "tones_hz": [[40.0]]},
        "step_changes": {"t_on": 1.0, "segment": 1.5, "order": ["seq1", "seq2", "seq1", "seq3"],
                         "series": [{"id": "A", "seq1": [40.0], "seq2": [50.0], "seq3": [30.0]}]},
        "chirp": {"t_on": 1.0, "t_sweep": 2.0, "sweep": 1.0, "hold": 1.5, "bands_hz": [[30.0, 60.0]]},
    }, origin="tests/test_conformance.py")


def wafer_suite() -> Suite:
    """Short suite of the wafer stage: 1-unit force tones in its band, 9 s."""
    return Suite.from_data({
        "suite": {"name": "short-wafer", "description": "short wafer-stage suite", "amplitude": 1.0,
                  "duration": 9.0},
        "algorithm_defaults": {"n": 1},
        "simple_step": {"t_on": 1.0, "t_off": 7.0, "tones_hz": [[53.0]]},
        "step_changes": {"t_on": 1.0, "segment": 1.5, "order": ["seq1", "seq2", "seq1", "seq3"],
                         "series": [{"id": "A", "seq1": [53.0], "seq2": [63.0], "seq3": [43.0]}]},
        "chirp": {"t_on": 1.0, "t_sweep": 2.0, "sweep": 1.0, "hold": 1.5, "bands_hz": [[40.0, 70.0]]},
    }, origin="tests/test_conformance.py")


def hdd_suite() -> Suite:
    """Short suite of the HDD loop: 1 nm tones at 600-900 Hz at the PES, 0.6 s at 41.76 kHz."""
    return Suite.from_data({
        "suite": {"name": "short-hdd", "description": "short HDD suite", "amplitude": 1e-9, "duration": 0.6},
        "algorithm_defaults": {"n": 1, "excitation_rms": 1e-10},
        "metrics": {"ga_window_s": 0.1, "psd_window_before_off_s": [0.15, 0.0],
                    "transient_window_after_on_s": [0.05, 0.15], "residual_window_s": 0.1,
                    "transient_energy_window_s": 0.1, "step_energy_window_s": 0.1, "step_max_window_s": 0.05,
                    "ma_f_min_hz": 100.0},
        "simple_step": {"t_on": 0.1, "t_off": 0.5, "tones_hz": [[700.0]]},
        "step_changes": {"t_on": 0.1, "segment": 0.1, "order": ["seq1", "seq2", "seq1", "seq3"],
                         "series": [{"id": "A", "seq1": [700.0], "seq2": [800.0], "seq3": [600.0]}]},
        "chirp": {"t_on": 0.1, "t_sweep": 0.15, "sweep": 0.1, "hold": 0.05, "bands_hz": [[600.0, 900.0]]},
    }, origin="tests/test_conformance.py")


SHORT_SUITES = {"gipsa-active-suspension": short_suite, "test-stage": stage_suite, "wafer-stage": wafer_suite,
                "hdd-vcm": hdd_suite, "hdd-vcm-lt": hdd_suite, "hdd-vcm-ht": hdd_suite}
"""Plant name -> builder of its short conformance suite (one test of each kind)."""


@pytest.fixture(scope="module", params=PLANTS)
def plant(request):
    return load_plant(request.param)


def _inputs(plant):
    test = SHORT_SUITES[plant.name]().tests[0]
    p, _ = disturbance(test, plant.fs)
    return loop_inputs(plant, p, plant.noise.sample(p.size, 0, test.test_id))


@pytest.fixture(scope="module")
def y_ext(plant):
    return _inputs(plant)


def test_every_plant_has_a_conformance_suite():
    assert set(PLANTS) <= set(SHORT_SUITES), sorted(set(PLANTS) - set(SHORT_SUITES))


def test_registry_lists_baseline_first():
    assert ALGORITHMS[0] == "baseline" and len(set(ALGORITHMS)) == len(ALGORITHMS)
    with pytest.raises(UnknownNameError, match="unknown algorithm 'nope'; known: .*baseline"):
        algorithm_class("nope")


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_protocol(name):
    """The public checker's class checks (protocol, documented parameters, JSON round trip)."""
    cls = algorithm_class(name)
    assert cls.name == name
    report = check_protocol(cls)
    assert report.ok, report.text()
    assert {"protocol", "parameters"} <= {check for check, _ in report.passed}


EXPECTED_REFUSALS = {
    ("yk-fir", "hdd-vcm"), ("yk-fir", "hdd-vcm-lt"), ("yk-fir", "hdd-vcm-ht"),  # 58 harmonics: Q too long
    ("afc-unknown-plant", "gipsa-active-suspension"), ("afc-unknown-plant", "test-stage"),
    ("afc-unknown-plant", "wafer-stage"),                                         # no harmonic set
    ("afc-unknown-plant-v2", "gipsa-active-suspension"), ("afc-unknown-plant-v2", "test-stage"),
    ("afc-unknown-plant-v2", "wafer-stage"),
    ("chen2013-l1", "hdd-vcm"), ("chen2013-l1", "hdd-vcm-lt"), ("chen2013-l1", "hdd-vcm-ht"),
    ("chen2013-l1", "test-stage"), ("chen2013-l1", "wafer-stage"),                # the 800 Hz benchmark's files
    ("chen2013-l2", "hdd-vcm"), ("chen2013-l2", "hdd-vcm-lt"), ("chen2013-l2", "hdd-vcm-ht"),
    ("chen2013-l2", "test-stage"), ("chen2013-l2", "wafer-stage"),
    ("chen2013-l2", "gipsa-active-suspension"),                                   # the level-2 entry: two tones
}
"""(algorithm, plant) pairs where the algorithm declares it cannot work: its rows are errors saying why."""
if not all((Path(os.environ.get("ARB_GIPSA_DIR", "")) / f).is_file()
           for f in ("hinf_inv_landau_coef.mat", "band_pass_coef_50To95.mat")):
    EXPECTED_REFUSALS.add(("chen2013-l1", "gipsa-active-suspension"))   # the organisers' files are absent


@functools.lru_cache(maxsize=None)
def refusal(name: str, plant_name: str) -> str:
    """The one-line reason the algorithm gives for not running on the plant ("" when it runs)."""
    plant = load_plant(plant_name)
    try:   # with the short suite's algorithm defaults (the number of tones), as run_suite builds it
        params = effective_params(SHORT_SUITES[plant_name](), AlgorithmChoice(name))
        algorithm_class(name)(**params).reset(plant.loop_context(int(plant.fs), 0))
    except NotApplicableError as exc:
        return str(exc)
    return ""


def skip_if_refused(name, plant):
    reason = refusal(name, plant.name)
    if reason:
        assert (name, plant.name) in EXPECTED_REFUSALS, f"{name} refuses {plant.name}: {reason}"
        pytest.skip(f"{name} declares it cannot run on {plant.name}: {reason}")


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_runs_deterministically(name, plant, y_ext):
    """The public checker's plant checks on the plant's short conformance test: step contract, silence,
    no divergence, determinism, no state leaking between runs, numeric diagnostics, recorded parameters
    repeating the run."""
    skip_if_refused(name, plant)
    assert supports(algorithm_class(name), plant) == ""
    report = check_on_plant(algorithm_class(name), plant, y_ext, compiled=False)
    assert report.ok, report.text()
    assert {c for c, _ in report.passed} == {"step", "silence", "runs", "determinism", "info", "state",
                                             "round-trip"}


NOMINAL_ONLY_COMPILED = {"afc-unknown-plant-v2"}
"""Versions that are another id's kernel with other defaults: their (slow, interpreted) compiled-vs-interpreted
check runs on the nominal plant only, not on its variants (``variant_of``: the temperature cases only move the
plant's numbers, not the kernel's code paths)."""


@pytest.mark.parametrize("name", [n for n in ALGORITHMS if issubclass(algorithm_class(n), KernelAlgorithm)])
def test_compiled_matches_interpreted(name, plant, y_ext):
    skip_if_refused(name, plant)
    if name in NOMINAL_ONLY_COMPILED and getattr(plant, "variant_of", ""):
        pytest.skip(f"{name}: compiled vs interpreted checked on {plant.variant_of}, the nominal plant")
    # interpreted runs are slow: 3 s (at most 8000 samples) covers onset and adaptation
    n = min(int(3 * plant.fs), 8000)
    short = type(y_ext)(y_ext.y_ext[:n], None if y_ext.d_in is None else y_ext.d_in[:n])
    report = CheckReport(name)
    check_compiled(algorithm_class(name), plant, short, report)
    assert report.ok and report.passed == [("compiled", plant.name)], report.text()


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_scored_on_every_kind(name, plant, tmp_path):
    frame = run_suite(SHORT_SUITES[plant.name](), [AlgorithmChoice(name)], plant=plant, out=tmp_path,
                      progress=None)
    if (name, plant.name) in EXPECTED_REFUSALS:   # never a silent gap: every row says why
        assert refusal(name, plant.name) and (frame["error"] != "").all() and len(frame) == 3
        assert (frame["health"] == "not-applicable").all(), frame["health"].tolist()
        assert frame["error"].str.startswith("not applicable: ").all()
        return
    assert (frame["error"] == "").all(), frame["error"].tolist()
    assert np.isfinite(frame[["ga_db", "da_min_db", "ma_db", "e2_residual"]].to_numpy(float)).all()


@pytest.mark.parametrize("name", PLANTS)
def test_plant_protocol(name):
    p = load_plant(name)
    assert p.fs > 0 and p.secondary.delay >= 1
    assert np.max(np.abs(closed_loop_poles(p.secondary, p.controller))) < 1.0
    assert p.disturbance_entry in ("primary", "input", "output") and p.noise_entry in ("output", "input")
    assert (p.primary is not None and p.primary.is_stable) or p.disturbance_entry != "primary"
    assert 0 <= p.band_hz[0] <= p.band_hz[1] < p.fs / 2
    assert p.search_band_hz[0] <= p.band_hz[0] and p.band_hz[1] <= p.search_band_hz[1] < p.fs / 2
    assert p.output_unit and p.table_unit and p.output_scale > 0
    desc = p.describe()
    assert desc["plant"] == name and desc["plant_model"] and desc["noise_source"]
    n = p.noise.sample(1000, 0, "x")
    assert n.shape == (1000,) and np.isfinite(n).all()


@pytest.mark.parametrize("suite", suite_names())
def test_suite_protocol(suite):
    s = load_suite(suite)
    fs = load_plant(getattr(s, "plant", "") or "gipsa-active-suspension").fs
    s.validate_for(fs)
    protocol = [t for t in s.tests if not t.is_general]
    if protocol:   # a benchmark-protocol suite has the three kinds
        assert {t.kind for t in protocol} == {"simple_step", "step_change", "chirp"}
    for t in s.tests:
        p, f = disturbance(t, fs)
        assert p.shape == (int(round(t.duration * fs)),)
        bound = t.peak_amplitude
        if np.isfinite(bound):
            assert np.max(np.abs(p)) <= bound + 1e-12 * max(bound, 1.0)
        assert np.nanmax(f) < fs / 2 and t.t_off <= t.duration
