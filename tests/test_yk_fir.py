"""The direct adaptive Youla-Kucera peer (``yk-fir``): central controller, YK regression, runs.

Numbers are measured values with a margin (official GIPSA models, level 1; the test stage) or
analytic (the Youla-Kucera identities).
"""
import numpy as np
import pytest

from benchmark.algorithms.yk_fir import YKFir, central_polynomials, sensitivity
from benchmark.errors import ConfigError
from benchmark.lti import DiscreteTF
from benchmark.registry import load_plant, make_algorithm
from benchmark.runner import RunConfig, run_suite

from test_afc import stage_suite


def test_central_polynomials_and_youla_identities():
    """P = A S0 + B R0 and, for any Q, S_yp - S_up G = 1 ... checked as S_yp = A (S0 - B Q) / P."""
    g = DiscreteTF(np.array([0.0, 0.2, 0.1]), np.array([1.0, -1.2, 0.5]), 1000.0)
    c = DiscreteTF(np.array([0.4, -0.1]), np.array([1.0, -0.3]), 1000.0)
    poly = central_polynomials(g, c)
    assert np.allclose(poly["P"], np.polyadd(np.convolve([1, -1.2, 0.5], [1, -0.3])[::-1],
                                            np.convolve([0, 0.2, 0.1], [0.4, -0.1])[::-1])[::-1])
    f = np.array([5.0, 50.0, 300.0])
    q = np.array([0.3, -0.2, 0.05])
    syp, sup = sensitivity(poly, q, f, 1000.0)
    gv = g.freq_response(f)
    # the YK controller K = (R0 + A Q)/(S0 - B Q): S_yp = 1/(1 + G K), S_up = -K/(1 + G K)
    z1 = np.exp(-2j * np.pi * f / 1000.0)
    ev = lambda p: np.polyval(np.asarray(p)[::-1], z1)  # noqa: E731
    k = (ev(poly["R0"]) + ev(poly["A"]) * ev(q)) / (ev(poly["S0"]) - ev(poly["B"]) * ev(q))
    assert np.allclose(syp, 1.0 / (1.0 + gv * k), atol=1e-12)
    assert np.allclose(sup, -k / (1.0 + gv * k), atol=1e-12)


def test_gipsa_central_controller_is_the_open_loop_pole_placement():
    """R0 = 0, S0 = 1: P = A, S_yp = 1 without Q."""
    plant = load_plant("gipsa-active-suspension")
    poly = central_polynomials(plant.nominal, plant.controller)
    assert np.allclose(poly["P"], poly["A"]) and np.allclose(poly["S0"], [1.0]) and not np.any(poly["R0"])
    syp, _ = sensitivity(poly, np.zeros(0), np.array([50.0, 100.0]), plant.fs)
    assert np.allclose(syp, 1.0, atol=1e-12)


def test_yk_fir_settings():
    assert YKFir.requires_nominal
    assert make_algorithm("yk-fir").q_length() == 16 and make_algorithm("yk-fir", n=3).q_length() == 20
    assert make_algorithm("yk-fir", q_len=4).q_length() == 4
    with pytest.raises(ConfigError, match="q_len"):
        make_algorithm("yk-fir", q_len=65)
    plant = load_plant("test-stage")
    with pytest.raises(ConfigError, match="at most 32 tones|n"):
        make_algorithm("yk-fir", n=32).reset(plant.loop_context(100))


def test_yk_fir_on_the_test_stage(tmp_path):
    """70 Hz on the test stage. (At 40 Hz the 16-coefficient regression is ill-conditioned at
    2.5 kHz and the result depends on the start: GA -0.4 dB with the default start_s = 0.5 s,
    33.6 dB from t = 0; not asserted, reported.)"""
    f = run_suite(stage_suite(((70.0,),)), ["yk-fir"], plant="test-stage", out=tmp_path,
                  config=RunConfig(save_traces=False), progress=None).set_index("test_id")
    assert (f["health"] == "ok").all() and (f["error"] == "").all()
    # measured GA 42.85 dB, DA 21.35 dB, MA 4.98 dB
    assert f.loc["step-70", "ga_db"] > 41.5
    assert f.loc["step-70", "da_min_db"] > 20.5 and f.loc["step-70", "ma_db"] < 5.5


def test_yk_fir_level1_official(gipsa_dir, tmp_path):
    f = run_suite("level1", ["yk-fir"], plant_data=str(gipsa_dir), out=tmp_path,
                  config=RunConfig(save_traces=False), progress=None,
                  tests=["step-60", "step-75", "step-95"]).set_index("test_id")
    # measured DA 54.1 / 55.5 / 16.8 dB, T ratio 1.078 / 1.130 / 1.198, MA 3.9 / 3.3 / 13.7 dB
    assert f.loc["step-60", "da_min_db"] > 50.0 and f.loc["step-75", "da_min_db"] > 50.0
    assert f.loc["step-95", "da_min_db"] > 15.0      # next to the 98.5 Hz anti-resonance: poor
    assert f.loc["step-60", "t_ratio"] < 1.10 and f.loc["step-75", "t_ratio"] < 1.15
    assert f.loc["step-60", "ma_db"] < 4.5 and f.loc["step-95", "ma_db"] < 15.0
    assert (f["health"] == "ok").all()


def test_yk_fir_refuses_a_harmonic_set_it_cannot_hold():
    """HDD: 58 spindle harmonics need a Q of 116+ coefficients: a one-line refusal (error row)."""
    from dataclasses import replace

    ctx = load_plant("test-stage").loop_context(100)
    with pytest.raises(ConfigError, match="at most 32 tones: plant .* declares 58 harmonics"):
        make_algorithm("yk-fir").reset(replace(ctx, harmonics_hz=tuple(120.0 * np.arange(1, 59))))


def test_yk_fir_supervision_falls_back_to_the_central_controller():
    """Wafer stage (true plant +4 % gain and a 560 Hz mode off the nominal): without supervision the
    adapted Q destabilised the loop within about 1 s; with it the run stays bounded."""
    import test_conformance as tc
    from benchmark.simulate import simulate

    plant = load_plant("wafer-stage")
    alg = make_algorithm("yk-fir")
    r = simulate(plant, alg, tc._inputs(plant), seed=5)
    assert r.diverged_at == -1 and np.isfinite(r.y).all()
    assert alg.info()["n_fallbacks"] >= 1
