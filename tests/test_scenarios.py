"""Scenario suites: the benchmark protocol expanded into tests, and the disturbances."""
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from benchmark.errors import ConfigError, UnknownNameError
from benchmark.scenarios import MetricSettings, Suite, disturbance, load_suite

from helpers import general_data, general_suite, short_suite

REPO = Path(__file__).resolve().parents[1]

FS = 800.0


def test_level1_protocol():
    s = load_suite("level1")
    steps = [t for t in s.tests if t.kind == "simple_step"]
    assert [t.final_tones_hz for t in steps] == [(f,) for f in range(50, 96, 5)]
    assert all(t.t_on == 5.0 and t.t_off == 20.0 and t.duration == 30.0 and t.amplitude == 0.1 for t in steps)
    a = s.test("change-A")
    assert [seg.f_start[0] for seg in a.segments] == [60, 70, 60, 50, 60]
    assert [seg.t_start for seg in a.segments] == [5, 8, 11, 14, 17] and a.t_off == 20
    assert a.transitions()[0] == (8.0, "60->70")
    c = s.test("chirp-50to95")
    assert c.sweeps() == [(10.0, 14.5, "up"), (19.5, 24.0, "down")] and c.t_off == 29.0


def test_level2_level3_protocol():
    s2, s3 = load_suite("level2"), load_suite("level3")
    assert [t.final_tones_hz for t in s2.tests if t.kind == "simple_step"] == [
        (50, 70), (55, 75), (60, 80), (65, 85), (70, 90), (75, 95)]
    assert [t.final_tones_hz for t in s3.tests if t.kind == "simple_step"] == [
        (50, 65, 80), (55, 70, 85), (60, 75, 90), (65, 80, 95)]
    assert s2.test("change-A").segments[1].f_start == (60, 75 + 5)
    assert s3.specification["ma_db"] == 9.0 and s2.specification["ma_db"] == 7.0


def test_simple_step_disturbance():
    t = load_suite("level1").test("step-70")
    p, f = disturbance(t, FS)
    k = np.arange(p.size)
    on = (k >= 4000) & (k < 16000)
    np.testing.assert_allclose(p[on], 0.1 * np.sin(2 * np.pi * 70 * (k[on] - 4000) / FS), atol=1e-12)
    assert np.all(p[~on] == 0) and np.all(f[0, on] == 70) and np.all(np.isnan(f[0, ~on]))


def test_phase_continuous_at_changes():
    for name in ("level1", "level2", "level3"):
        for t in load_suite(name).tests:
            if t.kind == "simple_step":
                continue
            p, f = disturbance(t, FS)
            on = slice(int(t.t_on * FS) + 1, int(t.t_off * FS))
            # a continuous phase keeps sample-to-sample jumps below the largest slope
            max_slope = t.amplitude * t.n_tones * 2 * np.pi * 95 / FS
            assert np.max(np.abs(np.diff(p[on]))) <= max_slope * 1.0001
            assert np.nanmax(f) <= 95 and np.nanmin(f) >= 50


def test_chirp_frequency_is_linear():
    t = load_suite("level1").test("chirp-50to95")
    _, f = disturbance(t, FS)
    k = np.arange(int(10 * FS), int(14.5 * FS))
    np.testing.assert_allclose(f[0, k], 50 + (k / FS - 10) * 45 / 4.5, atol=1e-9)


def _simulink_chirp(fs, n, t0, t1, tb, t2, f_beg, f_fin, amp):
    """The benchmark's chirp generator block replayed one sample at a time (forward-Euler
    discrete integrators, sample time 1/fs, step gates at their times)."""
    dt = 1.0 / fs
    freq, cycles, out = f_beg, 0.0, np.zeros(n)
    for k in range(n):
        t = k * dt
        out[k] = amp * math.sin(2 * math.pi * cycles) * (t >= t0 - 1e-9) * (t < t1 + 2 * tb + 2 * t2 - 1e-9)
        gate = ((t >= t1 - 1e-9) - (t >= t1 + tb - 1e-9) - (t >= t1 + tb + t2 - 1e-9)
                + (t >= t1 + 2 * tb + t2 - 1e-9))
        cycles += dt * freq            # y(k+1) = y(k) + dt u(k): the phase integrates the frequency
        freq += dt * (f_fin - f_beg) / tb * gate
    return out


def test_gipsa_chirp_generator_is_the_benchmark_block_sample_for_sample():
    test = load_suite("level1").test("chirp-50to95")
    assert test.generator == "gipsa"
    p, f = disturbance(test, FS)
    ref = _simulink_chirp(FS, p.size, 5.0, 10.0, 4.5, 5.0, 50.0, 95.0, 0.1)
    np.testing.assert_allclose(p, ref, rtol=0, atol=1e-9)
    k_top = int(14.5 * FS)          # the frequency ramps 0.0125 Hz a sample and reaches 95 Hz exactly
    assert f[0, k_top] == pytest.approx(95.0, abs=1e-9) and f[0, k_top - 1] == pytest.approx(95.0 - 45 / 4.5 / FS)
    # against the exact integral: the same frequencies, a phase that drifts during the sweeps only
    exact, f_exact = disturbance(test.__class__(**{**test.__dict__, "generator": "exact"}), FS)
    np.testing.assert_allclose(f, f_exact, atol=1e-9, equal_nan=True)
    gap = np.abs(p - exact)
    assert 0.015 < gap[int(10 * FS):int(24 * FS)].max() < 0.02 and gap[int(24 * FS):].max() < 1e-9
    assert gap[:int(10 * FS)].max() < 1e-9   # the 50 Hz hold from 5 s: 250 whole cycles since t = 0


def test_test_scoped_algorithm_defaults_and_generator_errors():
    from benchmark.runner import AlgorithmChoice, check_algorithm_defaults, effective_params

    suite = load_suite("level1")
    chirp, step = suite.test("chirp-50to95"), suite.test("step-50")
    assert effective_params(suite, AlgorithmChoice("chen2013-l1"), chirp)["t_off_s"] == 29.0
    assert "t_off_s" not in effective_params(suite, AlgorithmChoice("chen2013-l1"), step)   # the class default
    assert effective_params(suite, AlgorithmChoice("chen2013-l1", {"t_off_s": 25.0}), chirp)["t_off_s"] == 25.0
    assert "t_off_s" not in effective_params(suite, AlgorithmChoice("anbdo-multiq"), chirp)
    data = suite.to_data()
    bad = dict(data, chirp={**data["chirp"], "algorithm_defaults": {"no-such-algorithm": {"x": 1}}})
    with pytest.raises(ConfigError, match=r"field 'chirp.algorithm_defaults.no-such-algorithm': a table named after a registered"):
        check_algorithm_defaults(Suite.from_data(bad))
    bad = dict(data, chirp={**data["chirp"], "algorithm_defaults": {"chen2013-l1": {"t_of_s": 29.0}}})
    with pytest.raises(ConfigError, match=r"field 'chirp.algorithm_defaults.chen2013-l1.t_of_s': a parameter of chen2013-l1"):
        check_algorithm_defaults(Suite.from_data(bad))
    with pytest.raises(ConfigError, match=r"chirp.algorithm_defaults.t_off_s.*a table of one algorithm"):
        Suite.from_data(dict(data, chirp={**data["chirp"], "algorithm_defaults": {"t_off_s": 29.0}}))
    with pytest.raises(ConfigError, match=r"chirp.generator.*one of exact, gipsa, got 'simulink'"):
        Suite.from_data(dict(data, chirp={**data["chirp"], "generator": "simulink"}))


def test_roundtrip_and_errors():
    s = load_suite("level2")
    assert Suite.from_data(s.to_data()) == s
    with pytest.raises(UnknownNameError, match="known: .*level1, level2, level3"):
        load_suite("level9")
    bad = dict(s.to_data(), simple_step={"t_on": 5.0, "t_off": 20.0, "tones_hz": [[50, -3]]})
    with pytest.raises(ConfigError, match=r"simple_step.tones_hz\[0\]\[1\]"):
        Suite.from_data(bad)
    bad = dict(s.to_data(), simple_step={"t_on": 5.0, "t_off": 20.0, "tones_hz": [[50]], "colour": 1})
    with pytest.raises(ConfigError, match="simple_step.colour.*unknown key"):
        Suite.from_data(bad)
    bad = dict(s.to_data(), suite=dict(s.to_data()["suite"], duration=-1))
    with pytest.raises(ConfigError, match="suite.duration.*positive"):
        Suite.from_data(bad)
    bad = dict(s.to_data(), simple_step={"t_on": 5.0, "t_off": 20.0, "tones_hz": [[500]]})
    with pytest.raises(ConfigError, match=r"^<data>: field 'simple_step': frequencies below Nyquist "
                                          r"\(400 Hz at fs = 800 Hz\) for test step-500, got 500 Hz$"):
        Suite.from_data(bad).validate_for(FS)


# --------------------------------------------------------------------------- suite settings
GIPSA_METRICS = dict(ga_window_s=3.0, psd_window_before_off_s=(4.0, 1.0), transient_window_after_on_s=(2.0, 5.0),
                     residual_window_s=3.0, transient_energy_window_s=3.0, ma_f_min_hz=14.0, nfft=512,
                     da_half_band_hz=2.0, step_energy_window_s=3.0, step_max_window_s=1.0)


@pytest.mark.parametrize("name", ["level1", "level2", "level3"])
def test_level_files_declare_plant_and_gipsa_metrics(name):
    s = load_suite(name)
    assert s.plant == "gipsa-active-suspension"
    declared = s.to_data()["metrics"]
    assert {k: tuple(v) if isinstance(v, list) else v for k, v in declared.items()} == GIPSA_METRICS
    assert s.metrics == MetricSettings(**GIPSA_METRICS)
    assert all(t.metrics is s.metrics for t in s.tests)
    # the defaults are the GIPSA values, and spectral_defaults gives the GIPSA PSD settings at 800 Hz
    assert MetricSettings(nfft=512, da_half_band_hz=2.0) == s.metrics
    for t in s.tests:
        assert MetricSettings().spectral(FS, t.da_tones_hz) == (512, 2.0)
    m = s.metrics
    assert m.psd_window(20.0) == (16.0, 19.0) and m.transient_window(5.0) == (7.0, 10.0)
    assert m.harmonic_window(20.0) == (17.0, 20.0) and m.min_on_s == 3.0


def test_plant_absent_is_empty():
    assert short_suite().plant == ""
    assert general_suite([{"type": "tone", "frequency_hz": 40.0}]).plant == ""


def test_validation_uses_declared_windows():
    data = general_data([{"type": "tone", "frequency_hz": 40.0}], t_on=1.0, t_off=3.5)
    with pytest.raises(ConfigError, match=r"field 'tests\[0\]\.t_on': a disturbance on for at least 3 s"):
        Suite.from_data(data)
    data["metrics"] = {"ga_window_s": 2.0, "residual_window_s": 2.0, "transient_energy_window_s": 2.0,
                       "psd_window_before_off_s": [2.5, 0.5]}
    assert Suite.from_data(data).tests[0].t_off == 3.5
    data["metrics"]["psd_window_before_off_s"] = [4.0, 0.5]     # PSD window would start before 0
    with pytest.raises(ConfigError, match=r"ending at 4 s or later"):
        Suite.from_data(data)
    s = short_suite().to_data()
    with pytest.raises(ConfigError, match=r"simple_step\.t_off.*at least 7 s after t_on"):
        Suite.from_data(dict(s, metrics={"transient_window_after_on_s": [2.0, 7.0]}))
    with pytest.raises(ConfigError, match=r"simple_step\.t_off.*at least 6.5 s"):
        Suite.from_data(dict(s, metrics={"ga_window_s": 6.5}))


# --------------------------------------------------------------------------- per-tone amplitudes and phases
def test_protocol_forms_take_per_tone_amplitudes_and_phases():
    data = short_suite(2).to_data()
    data = dict(data, simple_step=dict(data["simple_step"], amplitudes=[0.2, 0.05], phases_deg=[0.0, 90.0]),
                chirp=dict(data["chirp"], amplitudes=[0.3, 0.1]))
    s = Suite.from_data(data)
    t = s.tests[0]
    assert t.tone_amplitudes == (0.2, 0.05) and t.phases_deg == (0.0, 90.0) and t.peak_amplitude == 0.25
    p, _ = disturbance(t, FS)
    k = np.arange(p.size)
    on = (k >= 800) & (k < 5600)
    tau = (k[on] - 800) / FS
    expected = 0.2 * np.sin(2 * np.pi * 70 * tau) + 0.05 * np.sin(2 * np.pi * 90 * tau + np.pi / 2)
    np.testing.assert_allclose(p[on], expected, atol=1e-12)
    assert np.all(p[~on] == 0)
    c = s.test("chirp-50to60-65to75")
    assert c.tone_amplitudes == (0.3, 0.1) and c.phases_deg == ()
    ch = s.test("change-A")
    assert ch.tone_amplitudes == (0.1, 0.1)        # default: the suite amplitude
    # one array per tone set, and errors naming the field
    per_set = dict(data, simple_step={"t_on": 1.0, "t_off": 7.0, "tones_hz": [[70], [60, 80]],
                                      "amplitudes": [[0.1], [0.2, 0.3]]})
    assert [t.tone_amplitudes for t in Suite.from_data(per_set).tests[:2]] == [(0.1,), (0.2, 0.3)]
    bad = dict(data, simple_step=dict(data["simple_step"], amplitudes=[0.2]))
    with pytest.raises(ConfigError, match=r"field 'simple_step\.amplitudes': expected 2 amplitudes"):
        Suite.from_data(bad)
    bad = dict(data, simple_step=dict(data["simple_step"], amplitudes=[0.2, -1.0]))
    with pytest.raises(ConfigError, match=r"field 'simple_step\.amplitudes\[1\]': expected a positive number"):
        Suite.from_data(bad)
    series = dict(data["step_changes"]["series"][0], phases_deg=[0.0, "x"])
    bad = dict(data, step_changes=dict(data["step_changes"], series=[series]))
    with pytest.raises(ConfigError, match=r"field 'step_changes\.series\[0\]\.phases_deg\[1\]'"):
        Suite.from_data(bad)


def test_phase_continuous_with_initial_phases():
    data = short_suite(1).to_data()
    data = dict(data, step_changes=dict(data["step_changes"], phases_deg=[45.0], amplitudes=[0.2]))
    t = Suite.from_data(data).test("change-A")
    p, _ = disturbance(t, FS)
    k0 = int(round(t.t_on * FS))
    assert p[k0] == pytest.approx(0.2 * np.sin(np.pi / 4), abs=1e-15)
    on = slice(k0 + 1, int(round(t.t_off * FS)))
    assert np.max(np.abs(np.diff(p[on]))) <= 0.2 * 2 * np.pi * 65 / FS * 1.0001


def test_protocol_tests_do_not_depend_on_the_seed():
    for t in short_suite(2).tests:
        a, fa = disturbance(t, FS)
        b, fb = disturbance(t, FS, seed=12345)
        assert np.array_equal(a, b) and np.array_equal(fa, fb, equal_nan=True)


# --------------------------------------------------------------------------- general tests: components
def test_tone_component_exact_samples():
    fs = 1000.0
    s = general_suite([{"type": "tone", "frequency_hz": 37.0, "amplitude": 0.3, "phase_deg": 30.0,
                        "t_on": 0.5, "t_off": 4.25},
                       {"type": "tone", "f_start_hz": 20.0, "f_end_hz": 60.0, "t_on": 2.0, "t_off": 4.0}],
                      t_on=0.5, t_off=5.0)
    t = s.tests[0]
    assert t.kind == "tones" and t.t_on == 0.5 and t.t_off == 5.0 and t.tones_label == "37;20->60"
    p, f = disturbance(t, fs)
    assert p.shape == (6000,) and f.shape == (2, 6000)
    k = np.arange(p.size)
    tone1 = np.where((k >= 500) & (k < 4250), 0.3 * np.sin(2 * np.pi * 37.0 * (k - 500) / fs + np.pi / 6), 0.0)
    tau = (k - 2000) / fs
    chirp = np.where((k >= 2000) & (k < 4000), 0.1 * np.sin(2 * np.pi * (20.0 * tau + 0.5 * 20.0 * tau**2)), 0.0)
    np.testing.assert_allclose(p, tone1 + chirp, atol=1e-12, rtol=0)
    assert p[499] == 0 and p[500] == pytest.approx(0.15, abs=1e-15) and p[4250] == 0
    assert np.all(f[0, 500:4250] == 37.0) and np.isnan(f[0, 499]) and np.isnan(f[0, 4250])
    np.testing.assert_allclose(f[1, 2000:4000], 20.0 + 20.0 * tau[2000:4000], atol=1e-9)
    # DA is measured at the tones on at t_off: none here (both end before 5 s)
    assert t.da_tones_hz == () and t.n_tones == 0 and t.peak_amplitude == pytest.approx(0.4)
    s = general_suite([{"type": "tone", "frequency_hz": 37.0}, {"type": "tone", "frequency_hz": 80.0, "t_off": 3.0},
                       {"type": "tone", "f_start_hz": 50.0, "f_end_hz": 90.0, "t_on": 3.0}])
    assert s.tests[0].da_tones_hz == (37.0, 90.0)


def test_harmonic_set_equals_sum_of_sines():
    fs = 4800.0
    phases = [10.0, -45.0, 200.0, 0.0, 33.3]
    amps = [0.05, 0.02, 0.01, 0.008, 0.004]
    s = general_suite([{"type": "harmonics", "fundamental_hz": 120.0, "harmonics": [1, 2, 3, 5, 8],
                        "amplitudes": amps, "phases_deg": phases, "t_on": 0.25}], t_on=0.25, t_off=4.5)
    t = s.tests[0]
    assert t.kind == "harmonics" and t.fundamental_hz == 120.0 and t.harmonic_numbers == (1, 2, 3, 5, 8)
    assert t.da_tones_hz == (120.0, 240.0, 360.0, 600.0, 960.0) and t.tones_label == "120x1,2,3,5,8"
    p, f = disturbance(t, fs, seed=7)
    k = np.arange(p.size)
    on = (k >= 1200) & (k < 21600)
    tau = (k[on] - 1200) / fs
    expected = sum(a * np.sin(2 * np.pi * h * 120.0 * tau + np.deg2rad(ph))
                   for h, a, ph in zip([1, 2, 3, 5, 8], amps, phases))
    np.testing.assert_allclose(p[on], expected, atol=1e-12, rtol=0)
    assert np.all(p[~on] == 0) and np.all(f[0, on] == 120.0)
    np.testing.assert_array_equal(disturbance(t, fs, seed=8)[0], p)     # given phases: no seed dependence


def test_harmonic_amplitude_rules():
    t = general_suite([{"type": "harmonics", "fundamental_hz": 100.0, "harmonic_range": [2, 5],
                        "amplitude": 0.2, "decay_power": 1.5}]).tests[0]
    c = t.components[0]
    assert c.harmonics == (2, 3, 4, 5) and t.tones_label == "100x2-5"
    np.testing.assert_allclose(c.amplitudes, [0.2 * h ** -1.5 for h in (2, 3, 4, 5)], rtol=1e-15)
    t = general_suite([{"type": "harmonics", "fundamental_hz": 100.0, "harmonic_range": [1, 3]}]).tests[0]
    assert t.components[0].amplitudes == (0.1, 0.1, 0.1) and t.tones_label == "100x1-3"


def test_seeded_phases_reproducible_and_seed_dependent():
    comps = [{"type": "harmonics", "fundamental_hz": 120.0, "harmonic_range": [1, 58], "amplitude": 1e-3,
              "phases": "seeded"}]
    t = general_suite(comps).tests[0]
    c = t.components[0]
    a = c.phases_rad(3, t.test_id)
    np.testing.assert_array_equal(a, c.phases_rad(3, t.test_id))
    assert a.shape == (58,) and np.all((a >= 0) & (a < 2 * np.pi)) and np.unique(a).size == 58
    assert not np.allclose(a, c.phases_rad(4, t.test_id))
    fs = 41760.0
    p3, _ = disturbance(t, fs, seed=3)
    np.testing.assert_array_equal(p3, disturbance(t, fs, seed=3)[0])
    assert not np.allclose(p3, disturbance(t, fs, seed=4)[0])
    other = general_suite(comps, test_id="g2").tests[0]     # independent stream per test id
    assert not np.allclose(a, other.components[0].phases_rad(3, other.test_id))
    k = int(round(1.0 * fs))
    tau = np.arange(k, k + 2000) / fs - 1.0
    expected = sum(1e-3 * np.sin(2 * np.pi * h * 120.0 * tau + a[h - 1]) for h in range(1, 59))
    np.testing.assert_allclose(p3[k:k + 2000], expected, atol=1e-12)


GENERAL_BAND = {"type": "broadband", "std": 0.01, "b": [0.4], "a": [1.0, -0.8], "t_on": 0.0, "t_off": 100.0}


def test_broadband_std_and_dc_gain():
    from benchmark.lti import sos_freq_response
    fs = 1000.0
    # AR(1): B/A = 0.4 / (1 - 0.8 z^-1): DC gain 2, output variance 0.16 / (1 - 0.64) of the input's
    s = general_suite([GENERAL_BAND, {"type": "broadband", "std": 0.01, "t_on": 0.0, "t_off": 100.0}],
                      fs_duration=100.0, t_on=10.0, t_off=90.0)
    t = s.tests[0]
    assert t.kind == "broadband" and t.da_tones_hz == () and t.peak_amplitude == np.inf
    band, white = t.components
    delay, sos = band.sos()
    assert delay == 0 and sos.shape == (1, 6)
    assert sos_freq_response(sos, [0.0], fs)[0].real == pytest.approx(2.0, rel=1e-12)
    p, f = disturbance(t, fs, seed=11)
    assert f.shape == (0, p.size)
    # the same first component alone (same test id and index: the same stream)
    only_band = general_suite([GENERAL_BAND], fs_duration=100.0, t_on=10.0, t_off=90.0).tests[0]
    y = disturbance(only_band, fs, seed=11)[0]
    assert np.std(y[1000:]) == pytest.approx(0.01 * np.sqrt(0.16 / 0.36), rel=0.03)
    assert np.mean(y[1000:]) == pytest.approx(0.0, abs=5 * 0.01 * 2 / np.sqrt(1e5))
    # DC gain 2: the output's low-frequency content is twice the input's (1 s block means)
    from benchmark.plant import derive_rng
    white = 0.01 * derive_rng(11, "disturbance", "g1", "0").standard_normal(y.size)
    ratio = np.std(y.reshape(100, 1000).mean(axis=1)) / np.std(white.reshape(100, 1000).mean(axis=1))
    assert ratio == pytest.approx(2.0, rel=0.2)
    np.testing.assert_array_equal(disturbance(only_band, fs, seed=11)[0], y)
    assert not np.allclose(disturbance(only_band, fs, seed=12)[0], y)
    w = p - y     # the white component of the two-component test
    assert np.std(w) == pytest.approx(0.01, rel=0.03)
    assert abs(np.corrcoef(w[1:], w[:-1])[0, 1]) < 0.02


def test_broadband_filtered_from_rest_and_gated():
    fs = 1000.0
    t = general_suite([{"type": "broadband", "std": 1.0, "b": [0.0, 1.0], "a": [1.0, -0.5], "t_on": 1.5,
                        "t_off": 4.0}]).tests[0]
    p, _ = disturbance(t, fs, seed=5)
    assert np.all(p[:1500] == 0) and np.all(p[4000:] == 0)
    assert p[1500] == 0.0          # one-sample delay, from rest
    from benchmark.plant import derive_rng
    from scipy.signal import lfilter
    white = derive_rng(5, "disturbance", "g1", "0").standard_normal(2500)
    np.testing.assert_allclose(p[1500:4000], lfilter([0.0, 1.0], [1.0, -0.5], white), atol=1e-12)


# --------------------------------------------------------------------------- general tests: round trip and errors
GENERAL = {
    "suite": {"name": "three-plants", "description": "every component", "plant": "test-stage", "duration": 8.0},
    "metrics": {"ga_window_s": 2.0, "psd_window_before_off_s": [3.0, 0.5], "nfft": 1024, "harmonic_window_s": 2.0},
    "tests": [
        {"id": "stage-tones", "kind": "tones", "t_on": 1.0, "t_off": 7.0, "components": [
            {"type": "tone", "frequency_hz": 18.0, "amplitude": 1.0, "phase_deg": 90.0},
            {"type": "tone", "frequency_hz": 90.0, "amplitude": 0.25, "t_on": 2.0},
            {"type": "tone", "f_start_hz": 23.0, "f_end_hz": 45.0, "amplitude": 0.5, "t_off": 4.0}]},
        {"id": "rro", "t_on": 0.5, "t_off": 7.5, "components": [
            {"type": "harmonics", "fundamental_hz": 120.0, "harmonic_range": [1, 10], "amplitude": 0.02,
             "decay_power": 1.0, "phases": "seeded"},
            {"type": "harmonics", "fundamental_hz": 120.0, "harmonics": [12, 15], "amplitudes": [0.001, 0.002],
             "phases_deg": [0.0, 180.0]},
            {"type": "broadband", "std": 0.001, "b": [1.0, 0.5], "a": [1.0, -1.2, 0.5], "t_on": 0.0,
             "t_off": 8.0}]},
    ],
}


def test_general_roundtrip():
    import tomllib

    import tomli_w

    s = Suite.from_data(GENERAL)
    assert Suite.from_data(s.to_data()) == s
    again = Suite.from_data(tomllib.loads(tomli_w.dumps(s.to_data())))
    assert again == s and again.plant == "test-stage"
    assert s.metrics == MetricSettings(ga_window_s=2.0, psd_window_before_off_s=(3.0, 0.5), nfft=1024,
                                       harmonic_window_s=2.0)
    tones, rro = s.tests
    assert tones.is_general and tones.kind == "tones" and tones.da_tones_hz == (18.0, 90.0)
    assert rro.kind == "harmonics" and rro.amplitude == 0.0 and rro.fundamental_hz == 120.0
    assert rro.harmonic_numbers == tuple(range(1, 11)) + (12, 15)
    assert len(rro.da_tones_hz) == 12 and rro.tones_label == "120x1-10;120x12,15;broadband"
    assert rro.components[2].t_on == 0.0 and rro.components[0].t_on == 0.5
    s.validate_for(4800.0)
    d = rro.to_dict()
    assert d["components"][0]["type"] == "harmonics" and d["on_off"] == (0.5, 7.5)
    p, f = disturbance(rro, 4800.0, seed=1)
    assert p.shape == (38400,) and f.shape == (2, 38400) and np.isfinite(p).all()


def _mutated(path, value):
    data = json.loads(json.dumps(GENERAL))
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


DELETE = object()
GENERAL_ERRORS = [
    (("tests", 0, "components", 0, "colour"), 1, r"tests\[0\]\.components\[0\]\.colour': unknown key"),
    (("tests", 0, "components", 0, "frequency_hz"), "fast",
     r"tests\[0\]\.components\[0\]\.frequency_hz': expected a number"),
    (("tests", 0, "components", 0, "frequency_hz"), -3.0,
     r"tests\[0\]\.components\[0\]\.frequency_hz': expected a positive"),
    (("tests", 0, "components", 0, "type"), "sine",
     r"tests\[0\]\.components\[0\]\.type': expected one of tone, harmonics, broadband"),
    (("tests", 0, "components", 1, "t_on"), 7.5, r"tests\[0\]\.components\[1\]\.t_off': expected t_off > t_on"),
    (("tests", 0, "components", 1, "t_off"), 9.0,
     r"tests\[0\]\.components\[1\]\.t_off': expected t_off <= suite.duration"),
    (("tests", 0, "components", 2, "f_end_hz"), DELETE, r"tests\[0\]\.components\[2\]\.f_end_hz': missing"),
    (("tests", 0, "components", 0, "amplitude"), DELETE,
     r"tests\[0\]\.components\[0\]\.amplitude': missing.*no default amplitude"),
    (("tests", 0, "t_off"), 9.0, r"tests\[0\]\.t_off': expected t_off <= suite.duration"),
    (("tests", 0, "t_off"), 0.5, r"tests\[0\]\.t_off': expected t_off > t_on"),
    (("tests", 0, "t_on"), DELETE, r"tests\[0\]\.t_on': missing"),
    (("tests", 0, "kind"), "chirp", r"tests\[0\]\.kind': a free-text kind other than simple_step"),
    (("tests", 0, "components"), [], r"tests\[0\]\.components': expected at least one component"),
    (("tests", 1, "id"), "stage-tones", r"tests\[1\]\.id': unique tests, 'stage-tones' appears twice"),
    (("tests", 1, "components", 1, "phases_deg"), [0.0],
     r"tests\[1\]\.components\[1\]\.phases_deg': expected 2 phases"),
    (("tests", 1, "components", 0, "phases"), "random", r"tests\[1\]\.components\[0\]\.phases': expected \"seeded\""),
    (("tests", 1, "components", 0, "phases_deg"), [0.0] * 10,
     r"tests\[1\]\.components\[0\]\.phases': either phases_deg"),
    (("tests", 1, "components", 0, "harmonic_range"), [5, 2],
     r"tests\[1\]\.components\[0\]\.harmonic_range': expected \[first, last\]"),
    (("tests", 1, "components", 0, "harmonics"), [1, 2], r"tests\[1\]\.components\[0\]\.harmonics': either harmonics"),
    (("tests", 1, "components", 1, "harmonics"), [12, 12],
     r"tests\[1\]\.components\[1\]\.harmonics': expected distinct"),
    (("tests", 1, "components", 1, "harmonics"), [12, 0],
     r"tests\[1\]\.components\[1\]\.harmonics\[1\]': expected a positive integer"),
    (("tests", 1, "components", 1, "fundamental_hz"), 100.0, r"tests\[1\]\.components': one fundamental per test"),
    (("tests", 1, "components", 2, "a"), [1.0, -2.5, 1.0], r"tests\[1\]\.components\[2\]\.a': a stable filter"),
    (("tests", 1, "components", 2, "a"), [0.0, 1.0], r"tests\[1\]\.components\[2\]\.a': expected a denominator"),
    (("tests", 1, "components", 2, "b"), [0.0], r"tests\[1\]\.components\[2\]\.b': expected a non-zero numerator"),
    (("tests", 1, "components", 2, "std"), 0.0, r"tests\[1\]\.components\[2\]\.std': expected a positive"),
    (("metrics", "nfft"), 1023, r"metrics\.nfft': expected an even integer"),
    (("metrics", "psd_window_before_off_s"), [0.5, 3.0],
     r"metrics\.psd_window_before_off_s': expected \[a, b\] with a > b"),
    (("metrics", "window"), 3.0, r"metrics\.window': unknown key"),
    (("metrics", "harmonic_floor_count_db"), [20.0, -3.0],
     r"metrics\.harmonic_floor_count_db': expected \[a, b\] with a > 0 dB"),
    (("metrics", "harmonic_floor_count_db"), [20.0], r"metrics\.harmonic_floor_count_db'"),
    (("metrics", "harmonic_window_s"), 7.5, r"tests\[1\]\.t_on': a disturbance on for at least 7.5 s"),
    (("suite", "plant"), "", r"suite\.plant': expected a plant name"),
    (("suite", "plant"), 3, r"suite\.plant': expected a string"),
]


@pytest.mark.parametrize("path,value,message", GENERAL_ERRORS, ids=[m[2][:40] for m in GENERAL_ERRORS])
def test_general_bad_input_names_the_field(path, value, message):
    with pytest.raises(ConfigError) as err:
        Suite.from_data(_mutated(path, value), origin="x.toml")
    text = str(err.value)
    assert "\n" not in text and text.startswith("x.toml: field '")
    assert re.search(message, text), text


@pytest.mark.parametrize("path,value,fs,message", [
    (("tests", 0, "components", 1, "frequency_hz"), 1250.0, 2500.0,
     r"^x.toml: field 'tests\[0\]\.components\[1\]': frequencies below Nyquist \(1250 Hz at fs = 2500 Hz\) "
     r"for test stage-tones, got 1250 Hz$"),
    (("tests", 1, "components", 1, "harmonics"), [21, 11], 4800.0,
     r"field 'tests\[1\]\.components\[1\]': harmonics at or below Nyquist .* got harmonic 21 of 120 Hz = 2520 Hz"),
    (("tests", 1, "components", 1, "harmonics"), [12, 15], 5000.0,
     r"field 'tests\[1\]\.components\[0\]\.fundamental_hz': a whole number of samples per period"),
    (("metrics", "nfft"), 16384, 4800.0, r"field 'metrics\.nfft': at most the 12000 samples of the PSD window"),
])
def test_general_bad_for_rate(path, value, fs, message):
    s = Suite.from_data(_mutated(path, value), origin="x.toml")
    if fs != 4800.0:
        s.validate_for(4800.0)      # the same suite is fine at 4.8 kHz
    with pytest.raises(ConfigError, match=message) as err:
        s.validate_for(fs)
    assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- loading by path
def test_load_suite_by_path(tmp_path, monkeypatch):
    import tomli_w

    ref = load_suite("level1")
    assert load_suite("level1.toml") == ref                       # bare file name: the scenarios folder
    assert load_suite(str(REPO / "scenarios" / "level1.toml")) == ref
    assert load_suite(REPO / "scenarios" / "level1.toml") == ref  # a Path object
    (tmp_path / "mine.toml").write_text(tomli_w.dumps(GENERAL))
    monkeypatch.chdir(tmp_path)
    assert load_suite("mine.toml").name == "three-plants"        # in the working directory
    assert load_suite("./mine.toml").origin.endswith("mine.toml")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert load_suite("~/mine.toml").name == "three-plants"
    for missing in ("nothere.toml", "sub/x.toml", str(tmp_path / "none.toml"), "~/none.toml"):
        with pytest.raises(ConfigError, match=r"field '\(file\)': an existing suite file") as err:
            load_suite(missing)
        assert "\n" not in str(err.value)
    (tmp_path / "adir.toml").mkdir()
    with pytest.raises(ConfigError, match="a suite file, got a directory"):
        load_suite("adir.toml")
    (tmp_path / "broken.toml").write_text("[suite\nname=")
    with pytest.raises(ConfigError, match=r"broken.toml: field '\(syntax\)'"):
        load_suite("broken.toml")
    with pytest.raises(UnknownNameError, match="unknown suite 'level9'"):
        load_suite("level9")
