"""The classical AFC peer (``afc``): Bodson's AFC with the nominal response and Nehorai's ANF.

Numbers are measured values with a margin: official GIPSA models (level 1), the test stage, and
analytic cases of the nominal response and the kernel.
"""
import math

import numpy as np
import pytest

from benchmark.algorithms.afc import AFC, nominal_loop_response
from benchmark.errors import ConfigError
from benchmark.lti import DiscreteTF
from benchmark.registry import load_plant, make_algorithm
from benchmark.runner import RunConfig, run_suite
from benchmark.scenarios import Suite

pytestmark = pytest.mark.filterwarnings("ignore::numba.NumbaPerformanceWarning")


def stage_suite(tones=((40.0,), (70.0,)), n=1):
    return Suite.from_data({
        "suite": {"name": "peer-stage", "description": "test-stage peers", "amplitude": 1.0, "duration": 8.0},
        "algorithm_defaults": {"n": n},
        "metrics": {"ga_window_s": 2.0, "psd_window_before_off_s": [2.0, 0.0],
                    "transient_window_after_on_s": [2.0, 3.0], "residual_window_s": 2.0,
                    "transient_energy_window_s": 2.0},
        "simple_step": {"t_on": 1.0, "t_off": 7.0, "tones_hz": [list(t) for t in tones]},
    }, origin="tests/test_afc.py")


def test_nominal_loop_response_is_g_over_one_plus_gc():
    g = DiscreteTF(np.array([0.0, 0.5]), np.array([1.0, -0.5]), 100.0)
    c = DiscreteTF(np.array([0.2]), np.array([1.0]), 100.0)
    f = np.array([1.0, 10.0, 25.0])
    z1 = np.exp(-2j * np.pi * f / 100.0)
    gv = 0.5 * z1 / (1 - 0.5 * z1)
    assert np.allclose(nominal_loop_response(g, c, f), gv / (1 + 0.2 * gv), atol=1e-12)
    zero = DiscreteTF(np.array([0.0]), np.array([1.0]), 100.0)
    assert np.allclose(nominal_loop_response(g, zero, f), gv, atol=1e-12)


def test_afc_needs_a_nominal_model_and_refuses_bad_settings():
    assert AFC.requires_nominal
    with pytest.raises(ConfigError, match="tau_s"):
        make_algorithm("afc", tau_s=0.0)
    plant = load_plant("test-stage")
    alg = make_algorithm("afc", init_hz=(40.0, 50.0))
    with pytest.raises(ConfigError, match="init_hz.*2 frequencies|1 frequencies"):
        alg.reset(plant.loop_context(1000))


def test_afc_known_tone_converges_on_the_test_stage(tmp_path):
    """Known frequency (adapt=false): the residual tone decays with the time constant tau_s."""
    f = run_suite(stage_suite(((40.0,),)), [("afc")], plant="test-stage", out=tmp_path,
                  config=RunConfig(save_traces=False, resume=False), progress=None)
    row = f.iloc[0]
    assert row["error"] == "" and row["health"] == "ok"
    assert row["ga_db"] > 90.0          # measured 100.8 dB (noise 1e-9 m)
    assert row["da_min_db"] > 45.0      # measured 50.4 dB
    assert row["ma_db"] < 1.5           # measured 0.88 dB


def test_afc_level1_official(gipsa_dir, tmp_path):
    f = run_suite("level1", ["afc"], plant_data=str(gipsa_dir), out=tmp_path,
                  config=RunConfig(save_traces=False), progress=None, tests=["step-55", "step-85", "step-95"])
    rows = f.set_index("test_id")
    # measured: DA 44.9 / 39.2 / 38.3 dB, T ratio 1.048 / 1.064 / 1.062, MA 1.9 / 1.6 / 2.8 dB
    assert rows.loc["step-55", "da_min_db"] > 44.5
    assert rows.loc["step-85", "da_min_db"] > 38.8
    assert rows.loc["step-95", "da_min_db"] > 38.0
    assert (rows["t_ratio"] <= 1.21).all()
    assert (rows["ma_db"] < 3.5).all()
    assert (rows["health"] == "ok").all()


def test_afc_level3_spectral_initialisation(gipsa_dir):
    """Level 3, 50-65-80 Hz: started from the fixed spread, the 3-tone notch locked on 65 and 80 Hz
    and its third tone stayed above them (GA 6.5 dB); restarted from the running spectrum's peaks
    it finds all three (measured GA 43.8 dB, final estimates within 0.1 Hz)."""
    from benchmark.scenarios import disturbance, load_suite
    from benchmark.simulate import loop_inputs, simulate
    from benchmark.metrics import global_attenuation

    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    test = load_suite("level3").test("step-50-65-80")
    p, _ = disturbance(test, plant.fs)
    y_ext = loop_inputs(plant, p, plant.noise.sample(p.size, 0, test.test_id))
    base = simulate(plant, make_algorithm("baseline"), y_ext)
    out = {}
    for flag in (False, True):
        alg = make_algorithm("afc", n=3, spectral_init=flag, log_interval=8)
        r = simulate(plant, alg, y_ext)
        out[flag] = (global_attenuation(base.y, r.y, fs=plant.fs, t_off=20.0), alg.info())
    assert out[False][0] < 10.0 and out[True][0] > 42.0
    final = np.mean(out[True][1]["freq_hz"][int(15.0 * 100): int(20.0 * 100)], axis=0)
    assert np.allclose(final, [50.0, 65.0, 80.0], atol=0.1)
    assert out[True][1]["n_spectral_inits"] >= 1


def test_afc_anf_tracks_the_tone_frequency(gipsa_dir):
    """Nehorai's ANF on the disturbance estimate finds the level-1 tone within 0.1 Hz."""
    from benchmark.scenarios import disturbance, load_suite
    from benchmark.simulate import loop_inputs, simulate

    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    test = load_suite("level1").test("step-65")
    p, _ = disturbance(test, plant.fs)
    alg = make_algorithm("afc", log_interval=8)
    simulate(plant, alg, loop_inputs(plant, p, plant.noise.sample(p.size, 0, test.test_id)))
    freq = alg.info()["freq_hz"][:, 0]
    i0, i1 = int(15.0 * 800 / 8), int(20.0 * 800 / 8)
    assert abs(np.mean(freq[i0:i1]) - 65.0) < 0.1
    assert math.isfinite(alg.info()["max_abs_a"]) and alg.info()["max_abs_a"] < 0.7


def test_afc_uses_the_plants_known_harmonics():
    """On a plant with a harmonic set the frequencies are those, fixed (the HDD case)."""
    plant = load_plant("test-stage")
    ctx = plant.loop_context(100)
    from dataclasses import replace

    alg = make_algorithm("afc")
    alg.reset(replace(ctx, harmonics_hz=(30.0, 60.0, 90.0)))
    assert alg.info()["freq_hz"].shape[1] == 3
    with pytest.raises(ConfigError, match="at most 400 known tones"):
        make_algorithm("afc").reset(replace(ctx, harmonics_hz=tuple(np.arange(1, 402) * 1.0)))


def test_afc_on_the_wafer_stage_tone_present_from_the_start(tmp_path):
    """Wafer stage, tones on from t = 0 (never above a noise floor): at the end of the warm-up the
    ANF starts from the running spectrum's peaks (``start_peak_db``). Without it the notch crept
    from the band's centre (57.5 Hz) to 40 Hz in 1.7 s: GA 5.6 dB on tone-40, 8.9 dB on env-18
    (18 Hz); with it (measured) 99.96 and 23.0 dB, tone-53 88.3 -> 101.0 dB."""
    from benchmark.runner import AlgorithmChoice

    tests = ["tone-40", "tone-53", "env-18"]
    f = run_suite("wafer", [AlgorithmChoice("afc"), AlgorithmChoice("afc", {"start_peak_db": 0.0})],
                  out=tmp_path, config=RunConfig(save_traces=False), progress=None, tests=tests)
    new = f[f["algorithm_label"] == "afc"].set_index("test_id")
    old = f[f["algorithm_label"] != "afc"].set_index("test_id")
    assert (new["health"] == "ok").all() and (new["error"].fillna("") == "").all()
    assert new.loc["tone-40", "ga_db"] > 95.0 and old.loc["tone-40", "ga_db"] < 10.0
    assert new.loc["tone-53", "ga_db"] > 98.0 and old.loc["tone-53", "ga_db"] > 85.0
    assert new.loc["env-18", "ga_db"] > 21.0 and old.loc["env-18", "ga_db"] < 10.0
    assert new.loc["tone-40", "sigma3_ss_reduction_pct"] > 99.6     # measured 99.68 % (was 27.6 %)


def test_afc_start_from_the_spectrum_needs_a_narrow_band_peak():
    """``narrow_band``: the largest bin against the median bin of the running spectrum. A tone
    (leakage of the exponential window: mean bin about 1/20 of the peak, median far lower)
    passes 12 dB; white noise (largest of ~190 bins about 7.6 dB above the median) does not."""
    from benchmark.algorithms import _afc_peer_kernels as K

    v = np.array([5.0, 1.0, 4.0, 2.0, 3.0, 9.0, 0.5])
    assert K._median_inplace(v.copy(), v.size) == 3.0
    assert K._median_inplace(np.array([2.0, 1.0, 4.0, 3.0]), 4) == 2.0
    fs = 2500.0
    om = 2.0 * np.pi * np.arange(10.75, 104.25 + 1e-9, 0.5) / fs
    P = np.zeros(K.NP)
    P[K.P_SPEC_LAM] = math.exp(-1.0 / (0.1 * fs))
    P[K.P_START_PEAK] = 10.0 ** 1.2
    rng = np.random.default_rng(3)
    for signal, expected in ((lambda k: math.sin(2 * math.pi * 53.0 * k / fs) + 0.1 * rng.standard_normal(), True),
                             (lambda k: rng.standard_normal(), False)):
        spec = np.zeros((om.size, 6))
        spec[:, 0], spec[:, 1], spec[:, 2] = np.cos(om), np.sin(om), 1.0
        for k in range(500):
            K.spectrum_step(P[K.P_SPEC_LAM], spec, signal(k))
        assert K.narrow_band(P[K.P_START_PEAK], spec, np.zeros(om.size)) is expected
    P[K.P_START_PEAK] = 0.0                      # start_peak_db = 0: off
    assert K.narrow_band(P[K.P_START_PEAK], spec, np.zeros(om.size)) is False
