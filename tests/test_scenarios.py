"""Scenario suites: the benchmark protocol expanded into tests, and the disturbances."""
import numpy as np
import pytest

from benchmark.errors import ConfigError, UnknownNameError
from benchmark.scenarios import Suite, disturbance, load_suite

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


def test_roundtrip_and_errors():
    s = load_suite("level2")
    assert Suite.from_data(s.to_data()) == s
    with pytest.raises(UnknownNameError, match="known: level1, level2, level3"):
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
