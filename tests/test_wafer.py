"""Wafer-scanner stage (issue 10): the plant, its baseline loop and the wafer suite.

The plant is plants/wafer_stage.toml (published nominal model of Chen & Tomizuka, true
plant with a gain error and a structural mode, the project's PID); the suite is
scenarios/wafer.toml, its published numbers scenarios/published/chen_tomizuka_2015.toml.
Thresholds are just under (or over) the values measured when the test was written.
"""
import io
import math
from contextlib import redirect_stdout

import numpy as np
import pytest

from benchmark.cli import main as cli_main
from benchmark.config import data_dir, read_toml
from benchmark.errors import ConfigError
from benchmark.lti import DiscreteTF
from benchmark.loop_analysis import loop_margins
from benchmark.plant import closed_loop_poles
from benchmark.plants.rigid_body import (build_rigid_body, lead_controller_tf, pid_controller_tf, rigid_body_tf,
                                         structural_mode_tf)
from benchmark.registry import load_plant
from benchmark.scenarios import load_suite
from benchmark.config import Table

FS = 2500.0
PUBLISHED_B = np.array([0.0, 0.0, 3.4766e-7, 0.8 * 3.4766e-7])
PUBLISHED_A = np.array([1.0, -2.0, 1.0])


@pytest.fixture(scope="module")
def plant():
    return load_plant("wafer-stage")


@pytest.fixture(scope="module")
def published():
    return read_toml(data_dir("scenarios") / "published" / "chen_tomizuka_2015.toml").data


# --------------------------------------------------------------------------- plant
def test_rate_entries_and_units(plant):
    assert plant.fs == FS and plant.dt == pytest.approx(4e-4, abs=1e-18)
    assert (plant.disturbance_entry, plant.noise_entry) == ("input", "output")
    assert plant.output_unit == "m" and plant.band_hz == (15.0, 100.0)
    assert plant.noise.std == 1e-8


def test_nominal_is_the_published_model_exactly(plant):
    n = plant.nominal
    np.testing.assert_array_equal(n.b, PUBLISHED_B)
    np.testing.assert_array_equal(n.a, PUBLISHED_A)
    assert n.delay == 2
    # z = e^{jwT}: the published expression evaluated directly
    f = np.array([5.0, 18.0, 40.0, 90.0, 300.0])
    zi = np.exp(-2j * np.pi * f / FS)
    direct = zi**2 * 3.4766e-7 * (1 + 0.8 * zi) / (1 - zi) ** 2
    np.testing.assert_allclose(n.freq_response(f), direct, rtol=1e-9)
    # its low-frequency asymptote k / s^2 with k = 1.8 * 3.4766e-7 / Ts^2 = 3.911 m/s^2 per unit
    w = 2 * np.pi * 0.05
    assert abs(n.freq_response([0.05])[0]) * w * w == pytest.approx(1.8 * 3.4766e-7 * FS**2, rel=1e-3)


def test_true_plant_is_the_model_with_gain_error_and_560hz_mode(plant):
    g, n = plant.secondary, plant.nominal
    assert g is not n
    ratio = g.freq_response(np.array([0.01, 40.0, 90.0, 560.0])) / n.freq_response(np.array([0.01, 40.0, 90.0, 560.0]))
    assert abs(ratio[0]) == pytest.approx(1.04, rel=1e-6)            # DC: the +4 % gain error alone
    # the Tustin map prewarped at 560 Hz keeps the resonance there: |M| = 1 / (2 zeta) = 25, phase -90 deg
    assert abs(ratio[3]) == pytest.approx(1.04 * 25.0, rel=1e-9)
    assert np.degrees(np.angle(ratio[3])) == pytest.approx(-90.0, abs=1e-6)
    # the mismatch the observer works against in the band (documented in the plant file)
    assert abs(ratio[1]) == pytest.approx(1.0437, abs=5e-4)
    assert abs(ratio[2]) == pytest.approx(1.0590, abs=5e-4)
    assert np.all(np.abs(g.poles[np.abs(g.poles - 1) > 1e-6]) < 1)  # the mode is stable


def test_structural_mode_shapes():
    b, a = structural_mode_tf([560.0, 0.02], FS)
    assert b.sum() / a.sum() == pytest.approx(1.0, rel=1e-12)      # unit DC gain
    m = DiscreteTF(b, a, FS)
    assert abs(m.freq_response([560.0])[0]) == pytest.approx(25.0, rel=1e-9)
    # an anti-resonance/resonance pair: each quadratic prewarped at its own frequency, so the
    # anti-resonance is at 400 Hz and the resonance at 560 Hz exactly (a single Tustin map
    # prewarped at 560 Hz would move the anti-resonance to 433.7 Hz)
    b2, a2 = structural_mode_tf([560.0, 0.02, 400.0, 0.01], FS)
    pair = DiscreteTF(b2, a2, FS)
    assert b2.sum() / a2.sum() == pytest.approx(1.0, rel=1e-12)
    f = np.arange(380.0, 600.0, 0.01)
    h = np.abs(pair.freq_response(f))
    assert f[np.argmin(h)] == pytest.approx(400.0, abs=0.1)         # 399.92 Hz (damped, on a sloping resonance)
    assert f[np.argmax(h)] == pytest.approx(560.0, abs=0.5)
    # at the anti-resonance the numerator is the continuous 2j zeta0 w0^2 exactly: |M(400)| is tiny
    assert h.min() < 0.05


def test_controller_is_designed_on_the_published_model(plant):
    c, n = plant.controller, plant.nominal
    assert abs(n.freq_response([40.0])[0] * c.freq_response([40.0])[0]) == pytest.approx(1.0, rel=1e-12)
    poles = c.poles
    assert np.min(np.abs(poles - 1.0)) < 1e-9                          # the integrator
    assert np.all(np.abs(poles[np.abs(poles - 1.0) > 1e-9]) < 1)
    assert pid_controller_tf(n, 40.0, 20.0, 10.0, 450.0, 0.7071).b == pytest.approx(c.b, rel=1e-12)


def test_baseline_loop_margins_a_motion_engineer_accepts(plant):
    m = loop_margins(plant.secondary, plant.controller)
    assert 41.5 < m.crossover_hz < 41.7                               # 41.59 Hz
    assert m.phase_margin_deg >= 42.9                                 # 42.98 deg (issue: >= 35)
    assert m.sensitivity_peak_db <= 4.60                              # 4.59 dB at 69 Hz (issue: <= 6)
    assert 69.0 < m.sensitivity_peak_hz < 69.5
    assert m.complementary_peak_db <= 3.09                            # 3.08 dB
    # lower gain margin (conditionally stable PID on a double integrator): -22.0 dB at 6.5 Hz
    assert m.gain_margin_db == pytest.approx(-22.0, abs=0.05) and 6.4 < m.gain_margin_hz < 6.7
    # gain margins above the crossover: 10.9 dB at 124 Hz; 17.2 dB at the mode's 568 Hz crossover
    above = loop_margins(plant.secondary, plant.controller, f_min_hz=45.0)
    assert above.gain_margin_db >= 10.8 and 123.0 < above.gain_margin_hz < 125.0
    mode = loop_margins(plant.secondary, plant.controller, f_min_hz=300.0)
    assert mode.gain_margin_db >= 17.1 and 560.0 < mode.gain_margin_hz < 575.0
    # the mode is gain-stabilised: |G C| at its peak is -13.5 dB
    assert 20 * math.log10(abs(plant.secondary.freq_response([560.0])[0]
                               * plant.controller.freq_response([560.0])[0])) < -13.4
    assert np.max(np.abs(closed_loop_poles(plant.secondary, plant.controller))) < 0.999


def test_describe_prints_the_margins():
    out = io.StringIO()
    with redirect_stdout(out):
        assert cli_main(["describe", "wafer-stage"]) == 0
    text = out.getvalue()
    assert "crossover              41.59 Hz" in text
    assert "phase margin           43.0 deg" in text
    assert "sensitivity peak       4.59 dB at 69.24 Hz" in text
    assert "nominal                model of order 2" in text


def test_test_stage_builds_exactly_as_before():
    stage = load_plant("test-stage")
    g = rigid_body_tf(1.0, 0.5, [], FS, 0, "G")
    c = lead_controller_tf(1.0, 30.0, 6.0, FS, 600.0)
    np.testing.assert_array_equal(stage.secondary.b, g.b)
    np.testing.assert_array_equal(stage.secondary.a, g.a)
    np.testing.assert_array_equal(stage.controller.b, c.b)
    np.testing.assert_array_equal(stage.controller.a, c.a)
    assert stage.nominal is stage.secondary


def _spec(**tables):
    base = {
        "plant": {"name": "x", "builder": "rigid_body", "fs": FS, "disturbance_entry": "input",
                  "band_hz": [15.0, 100.0]},
        "model": {"base": "nominal", "gain_error": 0.04},
        "controller": {"kind": "pid", "crossover_hz": 40.0, "lead_ratio": 20.0},
        "nominal": {"kind": "coefficients", "b": list(PUBLISHED_B), "a": list(PUBLISHED_A)},
    }
    for key, value in tables.items():
        base[key] = value
    return Table(base, "x.toml", "")


@pytest.mark.parametrize("tables, field, words", [
    ({"nominal": {"kind": "exact"}}, "model.base", "a nominal model given by its coefficients"),
    ({"model": {"base": "nominal", "mass_kg": 1.0}}, "model.mass_kg", "no rigid-body parameter"),
    ({"model": {"base": "moon"}}, "model.base", "one of rigid_body, nominal"),
    ({"model": {"base": "nominal", "gain_error": -1.0}}, "model.gain_error", "gain error > -1"),
    ({"model": {"base": "nominal", "structural_modes": [[2000.0, 0.02]]}}, "model.structural_modes[0]",
     "frequencies in (0, fs/2)"),
    ({"model": {"base": "nominal", "structural_modes": [[560.0]]}}, "model.structural_modes[0]",
     "[f_hz, zeta] or [f_hz, zeta, f_zero_hz, zeta_zero]"),
    ({"controller": {"crossover_hz": 40.0}}, "controller.kind", "kind = \"pid\" for a body given by coefficients"),
    ({"controller": {"kind": "pid", "crossover_hz": 40.0, "lead_ratio": 0.5}}, "controller.lead_ratio", ">= 1"),
    ({"controller": {"kind": "pid", "crossover_hz": 40.0, "lowpass_hz": 1300.0}}, "controller.lowpass_hz",
     "below Nyquist"),
    ({"controller": {"kind": "pi"}}, "controller.kind", "one of lead, pid"),
    ({"nominal": {"kind": "coefficients", "b": [1.0, 0.0], "a": [1.0, -1.0]}}, "nominal.b", "strictly proper"),
    ({"nominal": {"kind": "coefficients", "b": [0.0, 1.0], "a": [0.0, 1.0]}}, "nominal.a", "a[0] != 0"),
    ({"nominal": {"kind": "exact", "b": [0.0, 1.0]}}, "nominal.b", "only kind = \"coefficients\""),
])
def test_builder_bad_input_is_one_line(tables, field, words):
    with pytest.raises(ConfigError) as info:
        build_rigid_body(_spec(**tables))
    text = str(info.value)
    assert field in text and words in text and "\n" not in text


def test_builder_variants_build():
    # the same body with a collocated pair and the published model as the exact nominal
    p = build_rigid_body(_spec(model={"base": "nominal", "structural_modes": [[560.0, 0.02, 450.0, 0.02]]}))
    assert p.nominal.b.tolist() == PUBLISHED_B.tolist()
    # a mass-based body with a gain error and a PID designed on its rigid body
    q = build_rigid_body(_spec(model={"mass_kg": 2.0, "gain_error": 0.1, "structural_modes": [[500.0, 0.05]]},
                               nominal={"kind": "rigid"},
                               controller={"kind": "pid", "crossover_hz": 30.0, "lead_ratio": 10.0,
                                           "lowpass_hz": 400.0}))
    assert abs(q.nominal.freq_response([30.0])[0] * q.controller.freq_response([30.0])[0]) == pytest.approx(1.0)
    assert abs(q.secondary.freq_response([0.01])[0] / q.nominal.freq_response([0.01])[0]) == pytest.approx(1.1, rel=1e-4)


# --------------------------------------------------------------------------- suite: disturbances
def test_suite_names_the_plant_and_its_tests(plant):
    suite = load_suite("wafer")
    assert suite.plant == "wafer-stage"
    ids = [t.test_id for t in suite.tests]
    assert ids == ["env-18", "tone-40", "tone-53", "tone-80", "tone-90", "pair-18-40", "pair-40-53",
                   "pair-53-80", "pair-80-90", "init-53"]
    suite.validate_for(plant.fs)
    for t in suite.tests:
        assert t.duration == 3.4 and t.t_on == 0.2                    # the observer is turned on at 0.2 s ...
        assert t.t_off == (3.4 if t.test_id == "env-18" else 2.6)     # ... and runs 6000 steps with them (Fig. 12)
        assert all(c.t_on == 0.0 for c in t.components)               # the vibrations are there before it
    assert suite.algorithm_defaults["detect"] is False and suite.algorithm_defaults["warm_s"] == 0.2


def test_tone_amplitudes_follow_the_loop(plant):
    # d = A_y / |G S|(f): the |G S| values the suite's comments document
    g, c = plant.secondary, plant.controller
    f = np.array([18.0, 40.0, 53.0, 80.0, 90.0])
    gs = np.abs(g.freq_response(f) / (1 + g.freq_response(f) * c.freq_response(f)))
    np.testing.assert_allclose(gs, [1.644e-4, 8.536e-5, 5.884e-5, 2.722e-5, 2.087e-5], rtol=5e-4)


def _open_loop(plant, test, seed=0):
    from benchmark.runner import _prepare

    return _prepare(plant, test, seed).y_ol


def _published_rows(published):
    rows = {}
    for name in ("I", "II"):
        for row in published["tables"][name]["experiment"]:
            rows[row["test"]] = row
    return rows


def test_open_loop_three_sigma_is_that_of_tables_I_and_II(plant, published):
    """The disturbance-on 3 sigma without the observer against the seed's "before" column."""
    from benchmark.metrics import three_sigma, window_slice

    suite = load_suite("wafer")
    rows = _published_rows(published)
    measured = {}
    for t in suite.tests:
        y = _open_loop(plant, t)
        measured[t.test_id] = three_sigma(y[window_slice(plant.fs, t.t_on, t.t_off)])
    for test_id, row in rows.items():
        # within 2 % of the printed 2-digit values (measured 0.0-1.2 %: the loop's switch-on transient)
        assert measured[test_id] == pytest.approx(row["sigma3_before"], rel=0.02), test_id
    assert measured["init-53"] == pytest.approx(rows["tone-53"]["sigma3_before"], rel=0.02)
    env = published["text"]["environment"]
    assert measured["env-18"] == pytest.approx(env["sigma3_before"], rel=0.02)    # 1.743e-7 against 1.764e-7


def test_environment_floor_without_the_18hz_tone(plant, published):
    """Broadband part plus sensor noise: the floor left once the 18 Hz vibration is gone."""
    from benchmark.metrics import window_three_sigma
    from benchmark.scenarios import Suite

    data = read_toml(data_dir("scenarios") / "wafer.toml").data
    env = next(t for t in data["tests"] if t["id"] == "env-18")
    env["components"] = [c for c in env["components"] if c["type"] != "tone"]
    data["tests"] = [env]
    test = Suite.from_data(data, origin="wafer.toml without the 18 Hz tone").tests[0]
    floor = window_three_sigma(_open_loop(plant, test), plant.fs, 1.4, 3.4)
    # 3 sqrt(1e-8^2 + 1e-8^2) = 4.2e-8 m by design, under the seed's 4.8e-8 m after rejection
    assert 3.9e-8 < floor < 4.5e-8
    assert floor < published["text"]["environment"]["sigma3_after"]


# --------------------------------------------------------------------------- the observer on the suite
# Every test of scenarios/wafer.toml with anbdo-directq, as `make run-wafer` runs them: the
# suite's [algorithm_defaults] for Table I, the environment and the initialisation test,
# plus the pair parameters of the published file's [evaluation] for Table II. The runs use the
# harness's own pieces (disturbance, loop_inputs, open_loop, simulate), so the numbers are
# those of `python -m benchmark run wafer` (tests/test_wafer.py::test_runner_rows_match checks).
ALGORITHM = "anbdo-directq"


def _evaluation(published):
    return published["evaluation"]


def _test_params(suite, published, test_id, extra=None):
    params = {k: v for k, v in suite.algorithm_defaults.items()}
    if test_id.startswith("pair"):
        params.update(_evaluation(published)["pair_params"])
    params.update(extra or {})
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in params.items()}


def _true_tones(test):
    """Frequencies the observer is meant to find: the injected tones, else the 18 Hz environment."""
    injected = sorted({c.f_start_hz for c in test.components if c.type == "tone" and c.amplitude > 1e-2})
    return injected or [18.0]


def _run(plant, test, params, seed=0):
    from benchmark.registry import make_algorithm
    from benchmark.scenarios import disturbance
    from benchmark.simulate import loop_inputs, open_loop, simulate

    p, _ = disturbance(test, plant.fs, seed=seed)
    inputs = loop_inputs(plant, p, plant.noise.sample(p.size, seed, test.test_id))
    algorithm = make_algorithm(ALGORITHM, **params)
    result = simulate(plant, algorithm, inputs)
    return open_loop(plant, inputs), result.y, algorithm.info()


def _amplification_db(plant, params, tones_hz, k0=2000, nfft=2**15, f_min_hz=5.0):
    """Largest ``20 log10 |y_cl / y_ol|`` (f >= f_min_hz) of the loop with the observer frozen
    at ``tones_hz``: the closed-loop spectrum over the open loop for any disturbance or noise.

    The loop with a fixed Q is linear, ``y_cl / y_ol = (1 + G C) / (1 + G K)`` with ``K`` the
    baseline controller and the observer together, the same for a force at the input and for
    noise at the output; it is measured from the response to an impulse at the output.
    """
    from benchmark.algorithms.baseline import Baseline
    from benchmark.registry import make_algorithm
    from benchmark.simulate import LoopInputs, simulate

    frozen = dict(params, adapt=False, init_hz=tuple(float(f) for f in tones_hz), detect=False, warm_s=0.0)
    y_ext = np.zeros(k0 + nfft)
    y_ext[k0] = 1e-9
    cl = simulate(plant, make_algorithm(ALGORITHM, **frozen), LoopInputs(y_ext)).y[k0:]
    ol = simulate(plant, Baseline(), LoopInputs(y_ext)).y[k0:]
    f = np.fft.rfftfreq(nfft, 1.0 / plant.fs)
    ratio_db = 20 * np.log10(np.abs(np.fft.rfft(cl)) / np.abs(np.fft.rfft(ol)))
    band = f >= f_min_hz
    j = int(np.argmax(ratio_db[band]))
    return float(ratio_db[band][j]), float(f[band][j])


@pytest.fixture(scope="module")
def measured(plant, published):
    """Per test: overall and steady-state 3 sigma with and without the observer, convergence,
    the final estimates and the amplification of the converged loop."""
    from benchmark import metrics as mt

    suite = load_suite("wafer")
    ev = _evaluation(published)
    fs = plant.fs
    out = {}
    runs = [(t.test_id, t, {}) for t in suite.tests]
    init = ev["initialisation"]
    runs += [("init-53:far", suite.test("init-53"), init["far"]),
             ("init-53:aggressive", suite.test("init-53"), init["aggressive"])]
    for key, test, extra in runs:
        params = _test_params(suite, published, test.test_id, extra)
        y_ol, y_cl, info = _run(plant, test, params)
        on = mt.window_slice(fs, test.t_on, test.t_off)
        ss = (test.t_on + ev["steady_state_after_on_s"], test.t_off)
        k_on, k_off = int(round(test.t_on * fs)), int(round(test.t_off * fs))
        final = info["freq_hz"][(k_off - 1) // info["log_interval"]]
        row = {
            "ol": mt.three_sigma(y_ol[on]), "cl": mt.three_sigma(y_cl[on]),
            "red": mt.three_sigma_reduction_pct(y_ol[on], y_cl[on]),
            "ss_ol": mt.window_three_sigma(y_ol, fs, *ss), "ss_cl": mt.window_three_sigma(y_cl, fs, *ss),
            "ss_red": mt.window_three_sigma_reduction_pct(y_ol, y_cl, fs, *ss),
            "conv": mt.convergence_time_samples(info["freq_hz"], _true_tones(test), ev["convergence_tol_hz"],
                                                start=k_on, end=k_off, interval=int(info["log_interval"])),
            "final_hz": np.asarray(final, dtype=float),
        }
        if ":" not in key:
            row["amp_db"], row["amp_hz"] = _amplification_db(plant, params, final)
        out[key] = row
    return out


TABLE_I = ("tone-40", "tone-53", "tone-80", "tone-90")
TABLE_II = ("pair-18-40", "pair-40-53", "pair-53-80", "pair-80-90")


def test_observer_finds_every_tone(measured):
    for test_id in TABLE_I + TABLE_II + ("env-18",):
        truth = sorted({float(x) for x in test_id.split("-")[1:]})
        np.testing.assert_allclose(np.sort(measured[test_id]["final_hz"]), truth, atol=0.1, err_msg=test_id)


def test_steady_state_reduction_of_tables_I_and_II(measured, published):
    """Issue 10 target: >= 99.5 % on every single- and two-tone case (the seed: 99.4-99.9 %).

    Measured: 99.91, 99.93, 99.79, 99.81 (Table I); 99.98, 99.54, 99.66, 99.69 (Table II). The
    floor is the 18 Hz environment, which an observer set for the injected tones leaves
    (1.8e-7 m; 4e-8 m where 18 Hz is one of the pair).
    """
    for test_id in TABLE_I + TABLE_II:
        assert measured[test_id]["ss_red"] >= 99.5, (test_id, measured[test_id]["ss_red"])
        assert measured[test_id]["ss_cl"] < 2.0e-7, test_id          # "a few 1e-7 m" (the seed: 2.3-5.2e-7)
    assert measured["pair-18-40"]["ss_cl"] < 5e-8


def test_overall_reduction_of_tables_I_and_II(measured):
    """Issue 10 target: overall (observer-on window) reduction >= 88 % (the seed: 86.8-93.2 %).

    Measured: 90.54, 91.03, 91.48, 91.66 (Table I); 90.64, 93.75, 93.62, 90.29 (Table II).
    """
    for test_id in TABLE_I + TABLE_II:
        assert measured[test_id]["red"] >= 88.0, (test_id, measured[test_id]["red"])


def test_environment_18hz_case(measured, published):
    """72.8 % in the seed (1.764e-7 m -> 4.8e-8 m); measured 77.4 % (1.758e-7 -> 3.97e-8 m) at
    steady state, 75.8 % over the whole observer-on window."""
    env = measured["env-18"]
    seed = published["text"]["environment"]
    assert env["ss_red"] >= seed["red_pct"]
    assert env["ss_red"] >= 77.0
    assert env["ss_ol"] == pytest.approx(seed["sigma3_before"], rel=0.01)
    assert env["ss_cl"] <= seed["sigma3_after"]
    assert env["red"] >= 75.0


def test_convergence_within_the_seeds_steps(measured, published):
    """Within 1 Hz for good: 1000 steps in the seed for the 18 Hz case (measured 580), and
    every injected case within 1000 steps (measured 0 for Table I, 61, 52, 11 and 679 for
    Table II)."""
    limit = published["text"]["environment"]["convergence_steps"]
    for test_id in ("env-18",) + TABLE_I + TABLE_II:
        assert measured[test_id]["conv"] <= limit, (test_id, measured[test_id]["conv"])
    assert measured["env-18"]["conv"] <= 600.0


def test_initialisation_far_away_converges_and_the_aggressive_gain_in_under_200_steps(measured, published):
    """Fig. 11: output-error PAA alone from 150 Hz on the 53 Hz tone: converges (55 steps at
    the default gain at this signal-to-noise ratio), and in 25 steps with the 100 times larger
    gain; both keep the steady-state reduction of Table I."""
    far, fast = measured["init-53:far"], measured["init-53:aggressive"]
    np.testing.assert_allclose(far["final_hz"], [53.0], atol=0.05)
    assert far["conv"] < 100
    assert fast["conv"] < published["text"]["initialisation"]["convergence_steps_aggressive"]
    assert fast["conv"] <= 30 and fast["conv"] < far["conv"]
    assert far["ss_red"] >= 99.9 and fast["ss_red"] >= 99.9


def test_no_frequency_amplified_by_more_than_3db(measured, published):
    """The converged loop over the baseline loop, at every frequency above 5 Hz: at most
    1.36 dB (one tone, alpha 0.98) and 2.75 dB (two tones), both at 531-534 Hz, below the 560 Hz mode
    (the waterbed where the inverse of the rigid-body model meets the mode)."""
    limit = _evaluation(published)["amplification_max_db"]
    for test_id in ("env-18",) + TABLE_I + TABLE_II:
        row = measured[test_id]
        assert row["amp_db"] <= limit, (test_id, row["amp_db"], row["amp_hz"])
        assert 500.0 < row["amp_hz"] < 560.0, test_id
    assert max(measured[t]["amp_db"] for t in TABLE_I + ("env-18",)) < 1.4
    assert max(measured[t]["amp_db"] for t in TABLE_II) < 2.8


def test_runner_rows_match(plant, measured):
    """`python -m benchmark run wafer` gives the same overall numbers (runner, scoring), and the
    harness's PSD-based MA on the environment test (no injected tone) is 1.3 dB."""
    from benchmark.runner import AlgorithmChoice, run_suite

    import tempfile
    with tempfile.TemporaryDirectory() as out:
        frame = run_suite("wafer", [AlgorithmChoice("baseline"), AlgorithmChoice(ALGORITHM)], out=out,
                          tests=["env-18", "tone-40"], progress=None)
    rows = frame[frame["algorithm_label"] == ALGORITHM].set_index("test_id")
    for test_id in ("env-18", "tone-40"):
        assert rows.loc[test_id, "sigma3_reduction_pct"] == pytest.approx(measured[test_id]["red"], abs=1e-9)
        assert rows.loc[test_id, "sigma3_ol"] == pytest.approx(measured[test_id]["ol"], rel=1e-12)
    assert rows.loc["env-18", "ma_db"] <= 1.4
    assert (rows["health"] == "ok").all()


# --------------------------------------------------------------------------- identification (Fig. 8)
FS_ID = 26400.0


def _identify(freqs_hz, amplitudes, n, init_hz, paa="oe", n_samples=26400, noise=0.01, seed=0):
    """Run the observer's stages open loop on a synthetic adaptation signal at Ts = 1/26400 s.

    The loop is a stand-in (G = 0.5 z^-2, no baseline controller) so that ``w = y - G_n u``
    with ``u = 0`` is the synthetic signal itself; the kernel ``anbdo_step`` runs every stage
    (signals, PAA, supervision, Q) and only the estimates are read.
    """
    from benchmark.plant import Plant, WhiteNoise
    from benchmark.registry import make_algorithm

    g = DiscreteTF([0.0, 0.0, 0.5], [1.0], FS_ID, "G")
    stand_in = Plant("fig8", FS_ID, g, DiscreteTF([0.0, 1.0], [1.0], FS_ID, "W"), g,
                     DiscreteTF([0.0], [1.0], FS_ID, "C"), WhiteNoise(0.0), band_hz=(450.0, 1050.0),
                     search_band_hz=(400.0, 1100.0))
    algorithm = make_algorithm(ALGORITHM, n=n, paa=paa, init_hz=tuple(init_hz), detect=False, warm_s=0.01,
                               inverse="ls")
    algorithm.reset(stand_in.loop_context(n_samples))
    step, state = algorithm.kernel()
    rng = np.random.default_rng(seed)
    k = np.arange(n_samples)
    phases = rng.uniform(0.0, 2 * np.pi, len(freqs_hz))
    y = sum(a * np.sin(2 * np.pi * f * k / FS_ID + ph) for f, a, ph in zip(freqs_hz, amplitudes, phases))
    y = y + noise * rng.standard_normal(n_samples)
    for i in range(n_samples):
        step(state, i, float(y[i]), 0.0)
    return algorithm.info()["freq_hz"]


FIG8_FREQS = (500.0, 650.0, 780.0, 900.0)      # four components in 500-1000 Hz ...
FIG8_AMPS = (1.0, 0.25, 0.2, 1.0)             # ... the two main ones at 500 and 900 Hz (Fig. 8b)


def test_fig8_output_error_paa_finds_the_two_main_of_four_components():
    from benchmark.metrics import convergence_time_samples

    est = _identify(FIG8_FREQS, FIG8_AMPS, n=2, init_hz=(600.0, 800.0))
    np.testing.assert_allclose(np.sort(est[-1]), [500.0, 900.0], atol=1.5)      # measured 500.95, 900.08
    tail = est[13200:]                                                           # the second half-second
    assert np.max(np.abs(np.sort(tail, axis=1) - [500.0, 900.0])) < 2.0
    assert convergence_time_samples(est, [500.0, 900.0], 2.0) < 1000             # measured 932 steps


def test_fig8_rls_alone_is_biased_by_the_weaker_components():
    """The reason for the output-error PAA (2015 section 3): RLS alone, same signal, settles
    3-7 Hz off (measured 506.7 / 897.0 Hz), the OE stage of the two-stage PAA removes it."""
    rls = _identify(FIG8_FREQS, FIG8_AMPS, n=2, init_hz=(600.0, 800.0), paa="rls")
    f_rls = np.sort(np.mean(rls[13200:], axis=0))
    assert abs(f_rls[0] - 500.0) > 3.0 or abs(f_rls[1] - 900.0) > 2.0
    two = _identify(FIG8_FREQS, FIG8_AMPS, n=2, init_hz=(600.0, 800.0), paa="two-stage")
    np.testing.assert_allclose(np.sort(two[-1]), [500.0, 900.0], atol=1.5)


@pytest.mark.parametrize("freqs, n, init", [((700.0,), 2, (600.0, 800.0)),
                                            ((500.0, 900.0), 3, (550.0, 700.0, 850.0))])
def test_fig8_fewer_components_than_the_model_are_still_identified(freqs, n, init):
    """r < n (eq. 38): the r true components are found, the other n - r estimates are free. Read as the mean over
    the last half-second: the last sample jitters with the free estimate (0.8 Hz off at 500 and 900 Hz on one
    host, 0.2 Hz on another: the synthetic sines differ in their last bits with the CPU's vector sin); the mean
    is within 0.02 Hz for 5 of 6 noise seeds (seed 4: 3.7 Hz at 900 Hz while the free estimate wanders)."""
    est = _identify(freqs, (1.0,) * len(freqs), n=n, init_hz=init)
    final = np.mean(est[13200:], axis=0)
    for f in freqs:
        assert np.min(np.abs(final - f)) < 0.5, (f, final)                     # measured within 0.15 Hz
