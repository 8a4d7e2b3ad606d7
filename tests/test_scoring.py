"""Scoring: the suite's metric settings, general tests and harmonic metrics on synthetic records."""
import math
import subprocess
import sys

import numpy as np
import pytest

from benchmark import metrics as m
from benchmark.scenarios import MetricSettings, Suite, disturbance, load_suite
from benchmark.scoring import BASE_COLUMNS, HARMONIC_COLUMNS, score_test

from helpers import general_suite, short_suite

SPEC = {"transient_s": 2.0, "ga_db": 30.0, "da_db": 40.0, "ma_db": 6.0}


def test_scoring_imports_no_plant():
    code = ("import sys, benchmark.scoring; "
            "print(sorted(k for k in sys.modules if k.startswith(('benchmark.plant', 'benchmark.gipsa', "
            "'benchmark.simulate', 'benchmark.registry', 'benchmark.lti'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _records(test, fs, gains, noise=1e-5, seed=0):
    """Open loop = the disturbance + noise; closed loop = each tone scaled by its gain + the same noise."""
    p, _ = disturbance(test, fs)
    k = np.arange(p.size) / fs
    on = (k >= test.t_on) & (k < test.t_off)
    parts = [np.where(on, a * np.sin(2 * np.pi * np.asarray(f) * (k - test.t_on)), 0.0)
             for a, f in zip(test.tone_amplitudes, test.final_tones_hz)]
    np.testing.assert_allclose(sum(parts), p, atol=1e-12)
    n = noise * np.random.default_rng(seed).standard_normal(p.size)
    return p + n, sum(g * x for g, x in zip(gains, parts)) + n, n


def test_protocol_test_uses_todays_values():
    """A level-1 simple step scored with the level file's settings equals the metric
    functions called with the GIPSA numbers written out."""
    suite = load_suite("level1")
    t = suite.test("step-70")
    fs = 800.0
    y_ol, y_cl, y_n = _records(t, fs, [0.01], noise=1e-5)
    row = score_test(t, fs, y_ol, y_cl, y_n, suite.specification)
    assert row == score_test(t, fs, y_ol, y_cl, y_n, suite.specification, metrics=suite.metrics)
    assert row["ga_db"] == m.global_attenuation(y_ol, y_cl, fs, 20.0, window_s=3.0)
    assert row["da_1_db"] == m.disturbance_attenuation(y_ol, y_cl, fs, [70.0], (16.0, 19.0), 512, 2.0)[0]
    assert (row["ma_db"], row["ma_hz"]) == m.max_amplification(y_ol, y_cl, fs, (16.0, 19.0), 512, 14.0)
    assert row["t_ratio"] == m.transient_ratio(y_cl, fs, 5.0, 20.0, transient_window=(2.0, 5.0),
                                               residual_window_s=3.0)
    assert row["e2_transient"] == m.energy(y_cl, fs, 5.0, 8.0, remove_mean_until=20.0)
    assert row["e2_residual"] == m.energy(y_cl, fs, 17.0, 20.0, remove_mean_until=20.0)
    assert row["da_1_db"] == pytest.approx(40.0, abs=0.1)
    assert set(BASE_COLUMNS) <= set(row) and not set(HARMONIC_COLUMNS) & set(row)


def test_every_setting_reaches_the_metrics():
    ms = MetricSettings(ga_window_s=2.0, psd_window_before_off_s=(3.5, 0.5), transient_window_after_on_s=(1.0, 4.0),
                        residual_window_s=2.5, transient_energy_window_s=1.5, ma_f_min_hz=30.0, nfft=256,
                        da_half_band_hz=3.0, step_energy_window_s=1.0, step_max_window_s=0.5)
    suite = short_suite(1)
    fs = 800.0
    step, change = suite.tests[0], suite.tests[1]
    y_ol, y_cl, y_n = _records(step, fs, [0.05], noise=1e-3)
    row = score_test(step, fs, y_ol, y_cl, y_n, metrics=ms)
    t_on, t_off = step.t_on, step.t_off
    assert row["ga_db"] == m.global_attenuation(y_ol, y_cl, fs, t_off, window_s=2.0)
    psd = (t_off - 3.5, t_off - 0.5)
    assert row["da_1_db"] == m.disturbance_attenuation(y_ol, y_cl, fs, [70.0], psd, 256, 3.0)[0]
    assert (row["ma_db"], row["ma_hz"]) == m.max_amplification(y_ol, y_cl, fs, (t_off - 3.5, t_off - 0.5), 256, 30.0)
    assert row["t_ratio"] == m.transient_ratio(y_cl, fs, t_on, t_off, transient_window=(1.0, 4.0),
                                               residual_window_s=2.5)
    assert row["transient_duration_s"] == m.transient_duration(y_cl, fs, t_on, t_off, sigma_window_s=2.5) \
        or (math.isnan(row["transient_duration_s"]))
    assert row["e2_transient"] == m.energy(y_cl, fs, t_on, t_on + 1.5, remove_mean_until=t_off)
    assert row["e2_residual"] == m.energy(y_cl, fs, t_off - 2.5, t_off, remove_mean_until=t_off)
    p, _ = disturbance(change, fs)
    row = score_test(change, fs, p + y_n, 0.1 * p + y_n, y_n, metrics=ms)
    t1 = change.transitions()[0][0]
    assert row["e2_step1"] == m.energy(0.1 * p + y_n, fs, t1, t1 + 1.0, remove_mean_until=change.t_off)
    assert row["max_abs_step1"] == m.max_abs(0.1 * p + y_n, fs, t1, t1 + 0.5)
    # omitted nfft / da_half_band_hz: spectral_defaults over the PSD window
    assert MetricSettings().spectral(800.0, [70.0]) == (512, 2.0)
    assert MetricSettings().spectral(2500.0, [18.0, 23.0, 45.0, 90.0]) == (2048, 1.5625)
    half = m.spectral_defaults(2500.0, 3.0, [18.0]).da_half_band_hz
    assert MetricSettings(nfft=1024).spectral(2500.0, [18.0]) == (1024, half)


def test_general_test_known_attenuation():
    fs = 1000.0
    comps = [{"type": "tone", "frequency_hz": 40.0, "amplitude": 0.1},
             {"type": "tone", "frequency_hz": 130.0, "amplitude": 0.05, "phase_deg": 60.0},
             {"type": "tone", "frequency_hz": 200.0, "amplitude": 0.2, "t_off": 2.0},   # off before the windows
             {"type": "tone", "frequency_hz": 300.0, "amplitude": 1e-3},                 # amplified 10x
             {"type": "broadband", "std": 1e-5, "t_on": 0.0, "t_off": 8.0}]
    metrics = {"nfft": 500, "da_half_band_hz": 3.0, "ma_f_min_hz": 10.0}
    ol = general_suite(comps, fs_duration=8.0, t_on=1.0, t_off=7.0, metrics=metrics).tests[0]
    assert ol.da_tones_hz == (40.0, 130.0, 300.0) and ol.kind == "tones"
    gains = (0.1, 0.03, 0.5, 10.0)
    cl_comps = [dict(c, amplitude=c["amplitude"] * g) for c, g in zip(comps[:4], gains)] + [comps[4]]
    cl = general_suite(cl_comps, fs_duration=8.0, t_on=1.0, t_off=7.0, metrics=metrics).tests[0]
    y_ol, y_cl = disturbance(ol, fs, seed=3)[0], disturbance(cl, fs, seed=3)[0]   # the same broadband noise
    y_noise = disturbance(general_suite([comps[4]], fs_duration=8.0, t_on=1.0, t_off=7.0).tests[0], fs, seed=3)[0]
    row = score_test(ol, fs, y_ol, y_cl, y_noise, SPEC)
    # GA over [4, 7): 120 and 390 whole periods, so the squared norms are N/2 * sum(A^2)
    ga = 20 * np.log10((0.1**2 + 0.05**2 + 1e-3**2) / ((0.1 * 0.1) ** 2 + (0.05 * 0.03) ** 2 + 1e-2**2))
    assert row["ga_db"] == pytest.approx(ga, abs=0.01)
    assert row["da_1_db"] == pytest.approx(20.0, abs=0.01)
    assert row["da_2_db"] == pytest.approx(-20 * np.log10(0.03), abs=0.02)
    assert row["da_3_db"] == pytest.approx(-20.0, abs=0.01)
    assert row["da_min_db"] == row["da_3_db"] and "da_4_db" not in row
    # elsewhere both records hold the same noise (and tone leakage, within about 1.5 dB)
    assert row["ma_db"] == pytest.approx(20.0, abs=0.01) and row["ma_hz"] == pytest.approx(300.0, abs=2.0)  # main lobe
    # 3 sigma while on [1, 7): the 200 Hz tone for 1 s of the 6
    s_ol = 3 * np.sqrt(0.1**2 / 2 + 0.05**2 / 2 + 1e-3**2 / 2 + 0.2**2 / 2 / 6)
    assert row["sigma3_ol"] == pytest.approx(s_ol, rel=2e-3)
    assert row["ga_noise_only_db"] > 80 and row["bsi_ga_pct"] == 100.0
    assert row["bsi_da_pct"] == m.da_satisfaction_pct(row["da_min_db"], 40.0)
    assert not {"t_ratio", "t_score_pct", "bsi_pct", "e2_step1", "ms_up"} & set(row)
    assert not set(HARMONIC_COLUMNS) & set(row)
    assert set(BASE_COLUMNS) | {"e2_transient"} <= set(row)


def test_broadband_only_test_has_no_da():
    fs = 1000.0
    comps = [{"type": "broadband", "std": 0.01, "b": [1.0, 1.0], "a": [1.0]}]
    t = general_suite(comps, fs_duration=8.0, t_on=1.0, t_off=7.0).tests[0]
    y_ol = disturbance(t, fs, seed=1)[0] + 1e-4 * np.random.default_rng(0).standard_normal(8000)
    row = score_test(t, fs, y_ol, 0.5 * y_ol, 1e-4 * np.ones(8000), SPEC)
    assert math.isnan(row["da_min_db"]) and "bsi_da_pct" not in row and "da_1_db" not in row
    assert row["ga_db"] == pytest.approx(20 * np.log10(4.0), abs=1e-9)
    assert row["sigma3_reduction_pct"] == pytest.approx(50.0, abs=1e-9)


def test_harmonic_scoring_runout():
    fs, f0 = 4800.0, 120.0
    comps = [{"type": "harmonics", "fundamental_hz": f0, "harmonic_range": [1, 5], "amplitude": 0.1,
              "decay_power": 1.0, "phases": "seeded"}]
    suite = general_suite(comps, fs_duration=5.0, t_on=0.5, t_off=4.5)
    suite.validate_for(fs)
    t = suite.tests[0]
    assert t.metrics.harmonic_window(4.5) == (1.5, 4.5)
    p, _ = disturbance(t, fs, seed=9)
    rng = np.random.default_rng(2)
    sigma = 3e-3
    n1, n2 = sigma * rng.standard_normal(p.size), sigma * rng.standard_normal(p.size)
    y_ol, y_cl = p + n1, 0.3 * p + n2
    row = score_test(t, fs, y_ol, y_cl, n1)
    amps = 0.1 / np.arange(1, 6)
    rro = 3 * np.sqrt(np.sum(amps**2) / 2)
    assert row["rro3s_ol"] == pytest.approx(rro, rel=2e-3)
    assert row["rro3s_cl"] == pytest.approx(0.3 * rro, rel=5e-3)
    assert row["nrro3s_ol"] == pytest.approx(3 * sigma, rel=0.03)
    assert row["nrro3s_cl"] == pytest.approx(3 * sigma, rel=0.03)
    assert row["runout3s_ol"] == pytest.approx(np.hypot(row["rro3s_ol"], row["nrro3s_ol"]), rel=1e-9)
    assert row["rro3s_reduction_pct"] == pytest.approx(70.0, abs=0.5)
    assert row["nrro3s_reduction_pct"] == pytest.approx(0.0, abs=5.0)
    assert row["harm_att_min_db"] == pytest.approx(-20 * np.log10(0.3), abs=0.2)
    assert row["harm_att_mean_db"] == pytest.approx(-20 * np.log10(0.3), abs=0.1)
    assert row["harm_att_min_h"] in range(1, 6)
    # the same as the metric functions over the harmonic window
    att = m.harmonic_attenuation_db(y_ol, y_cl, fs, f0, [1, 2, 3, 4, 5], (1.5, 4.5))
    assert row["harm_att_min_db"] == att.min() and row["harm_att_mean_db"] == np.mean(att)
    assert row["rro3s_ol"] == m.runout_three_sigma(y_ol, fs, f0, (1.5, 4.5)).rro
    # DA at each harmonic (spectral_defaults at 4.8 kHz)
    assert [row[f"da_{i}_db"] for i in range(1, 6)] == pytest.approx([-20 * np.log10(0.3)] * 5, abs=0.5)
    assert set(HARMONIC_COLUMNS) <= set(row)
    # a declared harmonic window
    short = general_suite(comps, fs_duration=5.0, t_on=0.5, t_off=4.5, metrics={"harmonic_window_s": 1.0}).tests[0]
    r1 = score_test(short, fs, y_ol, y_cl, n1)
    assert r1["rro3s_ol"] == m.runout_three_sigma(y_ol, fs, f0, (3.5, 4.5)).rro


def test_runner_call_keeps_working():
    """The runner's call (positional specification, no metrics) scores with the suite's settings."""
    data = short_suite(1).to_data()
    suite = Suite.from_data(dict(data, metrics={"ga_window_s": 2.0}))
    t = suite.tests[0]
    y_ol, y_cl, y_n = _records(t, 800.0, [0.1], noise=1e-3)
    row = score_test(t, 800.0, y_ol, y_cl, y_n, suite.specification)
    assert row["ga_db"] == m.global_attenuation(y_ol, y_cl, 800.0, t.t_off, window_s=2.0)
    assert row == score_test(t, 800.0, y_ol, y_cl, y_n, suite.specification, metrics=suite.metrics)


def test_exact_columns_are_the_authors_forms():
    """The ``*_exact`` columns: Chen's PSD window (MATLAB 16/Ts:19/Ts), transient_evaluation.m
    indexing, the raw 3-s transient and max |e| about the mean over [0, t_off)."""
    suite = load_suite("level1")
    t = suite.test("step-70")
    fs = 800.0
    y_ol, y_cl, y_n = _records(t, fs, [0.01], noise=1e-5)
    row = score_test(t, fs, y_ol, y_cl, y_n, suite.specification)
    da = m.disturbance_attenuation(y_ol, y_cl, fs, [70.0], (16.0, 19.0), 512, 2.0, chen_indexing=True)[0]
    assert row["da_1_exact_db"] == da and row["da_min_exact_db"] == da
    assert (row["ma_exact_db"], row["ma_exact_hz"]) == m.max_amplification(y_ol, y_cl, fs, (16.0, 19.0), 512, 14.0,
                                                                           chen_indexing=True)
    assert row["t_ratio_exact"] == m.transient_ratio(y_cl, fs, 5.0, 20.0, gipsa_indexing=True)
    assert row["e2_transient_exact"] == pytest.approx(float(np.sum(y_cl[4000:6400] ** 2)), rel=1e-12)
    yc = y_cl[:16000] - y_cl[:16000].mean()
    assert row["max_abs_e_exact"] == pytest.approx(float(np.max(np.abs(yc))), rel=1e-12)
    # the default columns keep the module convention
    assert row["da_1_db"] == m.disturbance_attenuation(y_ol, y_cl, fs, [70.0], (16.0, 19.0), 512, 2.0)[0]


def test_exact_step_columns_are_the_authors_forms():
    """Step changes: e2_step<j>_exact is the raw 3-s energy, max_abs_step<j>_exact the max about the 3 s' mean."""
    suite = load_suite("level1")
    t = suite.test("change-A")
    fs = 800.0
    p, _ = disturbance(t, fs)
    y_n = 1e-4 * np.random.default_rng(2).standard_normal(p.size)
    y_ol = p + y_n
    y_cl = 0.02 * p + y_n + 3e-3   # an offset: the raw energy keeps it, the max about the mean does not
    row = score_test(t, fs, y_ol, y_cl, y_n, suite.specification)
    for j, (t_step, _label) in enumerate(t.transitions(), start=1):
        i = int(round(t_step * fs))
        seg = y_cl[i:i + 2400]
        assert row[f"e2_step{j}_exact"] == pytest.approx(float(np.sum(seg ** 2)), rel=1e-12)
        assert row[f"max_abs_step{j}_exact"] == pytest.approx(float(np.max(np.abs(seg - seg.mean()))), rel=1e-12)
        assert row[f"e2_step{j}_exact"] > row[f"e2_step{j}"]


def test_exact_chirp_columns_on_a_synthetic_record():
    """Chen's chirp forms: signed max over MATLAB's a/Ts : b/Ts, sum of e^2 over a/Ts+1 : b/Ts by Tb fs."""
    from benchmark.scoring import _exact_chirp

    test = load_suite("level1").test("chirp-50to95")   # up sweep 10-14.5 s, hold 5 s, down 19.5-24 s
    fs = 800.0
    y = np.full(int(30 * fs), 0.002)
    y[int(10 * fs) - 1] = 0.05      # the sample before the up window: in MATLAB's max window, not in the energy
    y[int(12 * fs)] = -0.09         # a negative spike: counts in max |e| and in the energy, not in the signed max
    y[int(24.5 * fs) - 1] = 0.03    # the last sample of the down window (24.5 s: T1 + Tb + 2 T2)
    row = _exact_chirp(test, fs, y)
    assert row["max_e_up_exact"] == 0.05 and row["max_e_down_exact"] == 0.03
    n_up = 3600                     # Tb fs
    assert row["ms_up_exact"] == pytest.approx(((n_up - 1) * 0.002**2 + 0.09**2) / n_up, rel=1e-12)
    assert row["ms_down_exact"] == pytest.approx(((4000 - 1) * 0.002**2 + 0.03**2) / n_up, rel=1e-12)   # 5 s / 4.5 s
    # a chirp that does not go up, hold, down (another shape) gets no Chen columns
    assert _exact_chirp(general_suite([{"type": "tone", "frequency_hz": 70.0}]).tests[0], fs, y) == {}
