"""Tests of the adaptive narrow-band disturbance observer (benchmark.algorithms.anbdo)."""
from __future__ import annotations

import numpy as np
import pytest

from benchmark.algorithms import _anbdo_kernels as K
from benchmark.algorithms.anbdo import format_bias_table, frequency_bias_table
from benchmark.lti import DiscreteTF
from benchmark.plant import Plant
from benchmark.registry import load_plant, make_algorithm
from benchmark.scenarios import disturbance, load_suite
from benchmark.scoring import score_test
from benchmark.simulate import external_output, open_loop, simulate

FS = 800.0


class _NoNoise:
    label = "none"

    def sample(self, n_samples, seed, test_id):
        return np.zeros(n_samples)


class _White:
    label = "white"

    def __init__(self, std):
        self.std = std

    def sample(self, n_samples, seed, test_id):
        return self.std * np.random.default_rng(seed).standard_normal(n_samples)


def synthetic_plant(noise=None) -> Plant:
    """G = 0.5 z^-2 (known exactly), W = z^-1, no baseline feedback."""
    g = DiscreteTF([0.0, 0.0, 0.5], [1.0], FS, "G")
    w = DiscreteTF([0.0, 1.0], [1.0], FS, "W")
    c = DiscreteTF([0.0], [1.0], FS, "C")
    return Plant("synthetic", FS, g, w, g, c, noise or _NoNoise())


def tone(f_hz, n, k_on=0, amp=0.01):
    k = np.arange(n)
    return np.where(k >= k_on, amp * np.sin(2 * np.pi * f_hz * k / FS), 0.0)


def amplitude_at(y, f_hz):
    k = np.arange(y.size)
    return 2.0 * abs(np.mean(y * np.exp(-2j * np.pi * f_hz * k / FS)))


def test_known_frequency_notches_the_tone():
    plant = synthetic_plant()
    n = 4000
    y_ext = external_output(plant, tone(70.0, n), np.zeros(n))
    alg = make_algorithm("anbdo-multiq", adapt=False, init_hz=(70.0,), detect=False, inverse="ls",
                         warm_s=0.05, gate_delay_s=0.0)
    res = simulate(plant, alg, y_ext)
    tail = slice(n - 1600, n)
    att_db = 20 * np.log10(amplitude_at(y_ext[tail], 70.0) / amplitude_at(res.y[tail], 70.0))
    assert att_db > 40.0


def test_compiled_and_interpreted_agree():
    plant = synthetic_plant(_White(1e-4))
    n = 1200
    y_ext = external_output(plant, tone(63.0, n, k_on=300), plant.noise.sample(n, 3, "x"))
    params = dict(inverse="ls", warm_s=0.1, rls_min_s=0.05, rls_max_s=0.3, holdoff_s=0.05)
    a = make_algorithm("anbdo-multiq", **params)
    b = make_algorithm("anbdo-multiq", **params)
    ra = simulate(plant, a, y_ext, compiled=True)
    rb = simulate(plant, b, y_ext, compiled=False)
    ia, ib = a.info(), b.info()
    assert ia["n_switches"] >= 1       # both stages ran
    np.testing.assert_allclose(rb.y, ra.y, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(rb.a, ra.a, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ib["freq_hz"], ia["freq_hz"], rtol=1e-9)
    np.testing.assert_array_equal(ib["stage"], ia["stage"])


def test_rls_converges_on_a_clean_tone():
    plant = synthetic_plant()
    n = 1600
    y_ext = external_output(plant, tone(63.3, n), np.zeros(n))
    alg = make_algorithm("anbdo-multiq", paa="rls", detect=False, warm_s=0.05, inverse="ls")
    simulate(plant, alg, y_ext)
    assert abs(alg.info()["final_freq_hz"][0] - 63.3) < 0.01


@pytest.mark.parametrize("n_tones", [1, 3])
def test_estimates_stay_in_band(n_tones):
    plant = synthetic_plant(_White(1e-3))
    n = 1600
    x = tone(200.0, n) + tone(20.0, n)   # out of the 40-110 Hz band
    y_ext = external_output(plant, x, plant.noise.sample(n, 1, "x"))
    alg = make_algorithm("anbdo-multiq", n=n_tones, detect=False, warm_s=0.05, prefilter_order=0,
                         inverse="ls")
    simulate(plant, alg, y_ext, raise_on_divergence=False)
    f = alg.info()["freq_hz"]
    assert np.all(f >= 40.0 - 1e-6) and np.all(f <= 110.0 + 1e-6)
    assert alg.info()["n_projections"] > 0


def test_root_map_round_trip():
    for tones in ([60.0], [55.0, 80.0], [50.0, 65.0, 80.0]):
        nt = len(tones)
        x = 2 * np.cos(2 * np.pi * np.array(tones) / FS)
        theta = np.zeros(nt)
        K._theta_from_x(x, nt, theta, np.zeros(2 * (2 * nt + 1)))
        out = np.zeros(nt)
        assert K._roots_x(theta, nt, out) == 1
        np.testing.assert_allclose(np.sort(out), np.sort(x), atol=1e-9)


def test_no_injection_before_detection():
    plant = synthetic_plant(_White(1e-3))
    n = 2400
    y_ext = external_output(plant, tone(75.0, n, k_on=1600), plant.noise.sample(n, 2, "x"))
    alg = make_algorithm("anbdo-multiq", inverse="ls")
    res = simulate(plant, alg, y_ext)
    assert np.all(res.a[:1600] == 0.0)
    det = alg.info()["detected"]
    assert det[1600 + 40] == 1.0 and not det[:1600].any()


def _official_row(gipsa_dir, suite_name, test_id, **params):
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    suite = load_suite(suite_name)
    test = suite.test(test_id)
    p, _ = disturbance(test, plant.fs)
    noise = plant.noise.sample(p.size, 0, test.test_id)
    y_ext = external_output(plant, p, noise)
    res = simulate(plant, make_algorithm("anbdo-multiq", **params), y_ext)
    return score_test(test, plant.fs, open_loop(plant, y_ext), res.y, open_loop(plant, noise))


@pytest.mark.official
@pytest.mark.parametrize("test_id,da_min,ga_min", [("step-70", 40.0, 30.0), ("step-95", 30.0, 24.0)])
def test_official_level1_targets(gipsa_dir, test_id, da_min, ga_min):
    row = _official_row(gipsa_dir, "level1", test_id)
    assert row["da_min_db"] >= da_min
    assert row["ma_db"] <= 6.0
    assert row["t_ratio"] <= 1.21
    assert row["ga_db"] >= ga_min


@pytest.mark.official
def test_oe_stage_removes_the_rls_bias(gipsa_dir):
    rows = frequency_bias_table(str(gipsa_dir), tests=("step-50", "step-95"))
    print("\n" + format_bias_table(rows))
    for r in rows:
        assert abs(r["two-stage_err_hz"]) < 0.02
        assert abs(r["two-stage_err_hz"]) < abs(r["rls_err_hz"])


def _chirp(f0, f1, n, k0, k1, amp=0.01):
    """Tone at f0 until k0, linear sweep to f1 at k1, then f1 (phase-continuous)."""
    k = np.arange(n)
    f = np.where(k < k0, f0, np.where(k < k1, f0 + (f1 - f0) * (k - k0) / (k1 - k0), f1))
    return np.where(k >= 800, amp * np.sin(2 * np.pi * np.cumsum(f) / FS), 0.0)   # on at 1 s


def test_rule_iii_tracks_a_chirp_and_settles():
    """Moving tone: tracking mode (lambda_track) while it moves, lambda_bar after it stops."""
    plant = synthetic_plant(_White(1e-4))
    n = 6400
    y_ext = external_output(plant, _chirp(60.0, 80.0, n, 1600, 3600), plant.noise.sample(n, 4, "x"))
    res = {}
    for on in (0.15, 0.0):
        alg = make_algorithm("anbdo-multiq", inverse="ls", track_on_s=on)
        r = simulate(plant, alg, y_ext)
        res[on] = (r, alg.info())
    r, inf = res[0.15]
    sweep = slice(2400, 3600)
    assert inf["tracking"][2500:3500].all() and inf["n_tracking"] >= 1
    assert np.allclose(inf["lambda"][2500:3500], 0.98)
    assert inf["tracking"][-400:].sum() == 0 and inf["stage"][-1] == 2     # settled: OE again
    assert abs(inf["final_freq_hz"][0] - 80.0) < 0.05
    ms_track = np.mean(r.y[sweep] ** 2)
    ms_fixed = np.mean(res[0.0][0].y[sweep] ** 2)
    assert ms_track < 0.2 * ms_fixed


def test_multiq_n_dependent_defaults():
    """The benchmark entry keeps one Q0 block; alphas follow n (and q0_blocks); explicit
    values win and are what ``params`` records; the other designs keep their own defaults."""
    for n, alpha in ((1, 0.93), (2, 0.96), (3, 0.97)):
        algo = make_algorithm("anbdo-multiq", n=n)
        assert algo.params["alpha"] == alpha and algo.params["q0_blocks"] == 1
    for n, alpha in ((1, 0.955), (2, 0.97), (3, 0.975)):
        assert make_algorithm("anbdo-multiq", n=n, q0_blocks=0).params["alpha"] == alpha
    algo = make_algorithm("anbdo-multiq", n=3, alpha=0.95, q0_blocks=0)
    assert algo.params["alpha"] == 0.95 and algo.overrides == {"alpha": 0.95, "n": 3, "q0_blocks": 0}
    assert make_algorithm("anbdo-directq", n=3).params["alpha"] == 0.98
    assert make_algorithm("anbdo-fir", n=2).params["alpha"] == 0.96
    # the recorded parameters, passed back explicitly, give the same parameters
    again = make_algorithm("anbdo-multiq", **make_algorithm("anbdo-multiq", n=2).params)
    assert again.params == make_algorithm("anbdo-multiq", n=2).params
