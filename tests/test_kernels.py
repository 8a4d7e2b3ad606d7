"""Compiled kernels against the same code interpreted (numba's JIT disabled in a subprocess)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.algorithms.base import KernelAlgorithm
from benchmark.lti import DiscreteTF, sos_filter, sos_step
from benchmark.registry import algorithm_class, algorithm_names, load_plant
from benchmark.simulate import simulate

from conftest import official_dir
from helpers import short_suite

REPO = Path(__file__).resolve().parents[1]
KERNEL_ALGORITHMS = [n for n in algorithm_names() if issubclass(algorithm_class(n), KernelAlgorithm)]

ON_GIPSA = {"afc-unknown-plant": {"fundamental_hz": 80.0, "n_harmonics": 1},   # fs / f0 = 10 samples
            "afc-unknown-plant-v2": {"fundamental_hz": 80.0, "n_harmonics": 1}}
"""Settings that make an algorithm applicable to the active suspension (it declares no harmonic set)."""

WORKER = r"""
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[3])
from helpers import short_suite
from benchmark.registry import load_plant, algorithm_class
from benchmark.scenarios import disturbance
from benchmark.simulate import external_output, simulate
plant = load_plant(own_model=True)
test = short_suite(int(sys.argv[2])).tests[0]
p, _ = disturbance(test, plant.fs)
y_ext = external_output(plant, p, plant.noise.sample(p.size, 0, test.test_id))[:2400]
extra = json.loads(sys.argv[5])
cls = algorithm_class(sys.argv[1])
r = simulate(plant, cls(n=int(sys.argv[2]), **extra) if "n" in cls.defaults else cls(**extra), y_ext,
             compiled=False)
np.save(sys.argv[4], np.stack([r.y, r.u]))
"""


def test_sos_step_matches_scipy():
    g = load_plant().secondary
    x = np.random.default_rng(1).standard_normal(5000)
    state = np.zeros((g.sos.shape[0], 2))
    y = np.array([sos_step(g.sos, state, v) for v in x])
    np.testing.assert_allclose(y, sos_filter(g.sos, x), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", KERNEL_ALGORITHMS)
def test_compiled_equals_jit_disabled(name, tmp_path):
    n_tones = 2
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    env.pop("ARB_GIPSA_DIR", None)
    out = tmp_path / "interp.npy"
    extra = ON_GIPSA.get(name, {})
    if name in ("chen2013-l1", "chen2013-l2"):   # they read the organisers' inverse and band-pass files
        folder = official_dir()
        if folder is None:
            pytest.skip(f"{name} needs the official GIPSA files (ARB_GIPSA_DIR)")
        extra, n_tones = {"data_dir": str(folder)}, int(name[-1])   # the level-l entry: l tones
    r = subprocess.run([sys.executable, "-c", WORKER, name, str(n_tones), str(REPO / "tests"), str(out),
                        json.dumps(extra)],
                       env=env, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    interp = np.load(out)
    from benchmark.scenarios import disturbance
    from benchmark.simulate import external_output

    plant = load_plant(own_model=True)  # as the worker
    test = short_suite(n_tones).tests[0]
    p, _ = disturbance(test, plant.fs)
    y_ext = external_output(plant, p, plant.noise.sample(p.size, 0, test.test_id))[:2400]
    cls = algorithm_class(name)
    algo = cls(n=n_tones, **extra) if "n" in cls.defaults else cls(**extra)
    comp = simulate(plant, algo, y_ext, compiled=True)
    # relative to the record's scale: LLVM may contract a*b+c into one rounding (fma)
    for compiled, interpreted in ((comp.y, interp[0]), (comp.u, interp[1])):
        scale = max(np.max(np.abs(interpreted)), 1e-300)
        assert np.max(np.abs(compiled - interpreted)) <= 1e-9 * scale
