"""Conformance: every registered algorithm, plant and suite obeys the protocols."""
import inspect

import numpy as np
import pytest

from benchmark.algorithms.base import Algorithm, KernelAlgorithm, LoopContext
from benchmark.errors import UnknownNameError
from benchmark.registry import algorithm_class, algorithm_names, load_plant, plant_names, suite_names
from benchmark.runner import AlgorithmChoice, run_suite
from benchmark.scenarios import disturbance, load_suite
from benchmark.simulate import external_output, simulate

from helpers import short_suite

ALGORITHMS = algorithm_names()


@pytest.fixture(scope="module")
def plant():
    return load_plant()


@pytest.fixture(scope="module")
def y_ext(plant):
    test = short_suite().tests[0]
    p, _ = disturbance(test, plant.fs)
    return external_output(plant, p, plant.noise.sample(p.size, 0, test.test_id))


def test_registry_lists_baseline_first():
    assert ALGORITHMS[0] == "baseline" and len(set(ALGORITHMS)) == len(ALGORITHMS)
    with pytest.raises(UnknownNameError, match="unknown algorithm 'nope'; known: .*baseline"):
        algorithm_class("nope")


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_protocol(name):
    cls = algorithm_class(name)
    assert issubclass(cls, Algorithm) and cls.name == name and cls.summary
    assert list(inspect.signature(cls.step).parameters) == ["self", "k", "y", "u_prev"]
    algo = cls()
    assert algo.label == name and set(algo.params) == set(cls.defaults) and algo.overrides == {}
    assert cls(**algo.params).params == algo.params  # recorded parameters reproduce the run
    with pytest.raises(UnknownNameError, match=f"unknown parameter of algorithm {name} 'no_such_param'"):
        cls(no_such_param=1)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_runs_deterministically(name, plant, y_ext):
    a = simulate(plant, algorithm_class(name)(), y_ext, seed=5)
    b = simulate(plant, algorithm_class(name)(), y_ext, seed=5)
    assert a.diverged_at == -1 and np.isfinite(a.y).all() and np.isfinite(a.u).all()
    assert np.all(np.abs(a.u) <= plant.input_limit)
    np.testing.assert_array_equal(a.y, b.y)
    algo = algorithm_class(name)()
    simulate(plant, algo, y_ext)
    for key, value in algo.info().items():
        assert np.asarray(value).dtype.kind in "fiub", (key, np.asarray(value).dtype)


@pytest.mark.parametrize("name", [n for n in ALGORITHMS if issubclass(algorithm_class(n), KernelAlgorithm)])
def test_compiled_matches_interpreted(name, plant, y_ext):
    n = 2400  # interpreted runs are slow: 3 s is enough to cover onset and adaptation
    a = simulate(plant, algorithm_class(name)(), y_ext[:n], compiled=True)
    b = simulate(plant, algorithm_class(name)(), y_ext[:n], compiled=False)
    np.testing.assert_allclose(a.y, b.y, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(a.u, b.u, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_scored_on_every_kind(name, plant, tmp_path):
    frame = run_suite(short_suite(), [AlgorithmChoice(name)], plant=plant, out=tmp_path, progress=None)
    assert (frame["error"] == "").all(), frame["error"].tolist()
    assert np.isfinite(frame[["ga_db", "da_min_db", "ma_db", "e2_residual"]].to_numpy(float)).all()


@pytest.mark.parametrize("name", plant_names())
def test_plant_protocol(name):
    p = load_plant(name)
    assert p.fs > 0 and p.secondary.delay >= 1 and p.secondary.is_stable and p.primary.is_stable
    desc = p.describe()
    assert desc["plant"] == name and desc["plant_model"] and desc["noise_source"]
    n = p.noise.sample(1000, 0, "x")
    assert n.shape == (1000,) and np.isfinite(n).all()


@pytest.mark.parametrize("suite", suite_names())
def test_suite_protocol(suite):
    s = load_suite(suite)
    fs = load_plant().fs
    s.validate_for(fs)
    assert {t.kind for t in s.tests} == {"simple_step", "step_change", "chirp"}
    for t in s.tests:
        p, f = disturbance(t, fs)
        assert p.shape == (int(round(t.duration * fs)),)
        assert np.max(np.abs(p)) <= t.amplitude * t.n_tones + 1e-12
        assert np.nanmax(f) < fs / 2 and t.t_off <= t.duration
