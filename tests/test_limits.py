"""benchmark.limits: the frozen-Q evaluation of a simple step, held to the simulator."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from benchmark.cli import main
from benchmark.errors import ConfigError
from benchmark.limits import (encirclements, filter_by_response, format_noise_spread, format_reach, frozen_test,
                              noise_spread, reach, surrogate_noises)
from benchmark.published import simple_step_targets
from benchmark.registry import load_plant, make_algorithm
from benchmark.runner import open_loop_records
from benchmark.scenarios import load_suite
from benchmark.scoring import score_test
from benchmark.simulate import simulate


def test_filter_by_response_is_the_linear_convolution():
    """A stable second-order section by its frequency response equals ``lfilter``."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal(4000)
    b, a = [0.2, -0.1, 0.05], [1.0, -1.6, 0.9]

    def response(w):
        return signal.freqz(b, a, worN=w)[1]

    np.testing.assert_allclose(filter_by_response(x, response), signal.lfilter(b, a, x), atol=1e-10)


def test_encirclements_of_a_first_order_return_difference():
    """``L = 1 - c z^-1`` encircles 0 once (clockwise) when its zero ``c`` is outside the unit circle."""
    w = np.linspace(0.0, np.pi, 2001)
    assert encirclements(1.0 - 2.0 * np.exp(-1j * w)) == -1
    assert encirclements(1.0 - 0.5 * np.exp(-1j * w)) == 0
    assert encirclements((1.0 - 2.0 * np.exp(-1j * w)) * (1.0 - 3.0 * np.exp(-1j * w))) == -2


def test_published_simple_step_targets():
    t = simple_step_targets("level2")
    assert t[(75.0, 95.0)]["da_db"] == [49.84, 43.08] and t[(75.0, 95.0)]["max_amp_db"] == 4.87
    assert simple_step_targets("level1")[(90.0,)]["da_db"] == [45.83]
    assert len(simple_step_targets("level3")) == 4


def test_frozen_loop_needs_a_built_instance_and_a_simple_step():
    with pytest.raises(ConfigError, match="built instance"):
        make_algorithm("anbdo-multiq").frozen_loop([70.0], 0.95, np.linspace(0.1, 3.0, 8))
    with pytest.raises(ConfigError, match="simple-step"):
        frozen_test(load_suite("level1"), "chirp-50to95", plant=load_plant(own_model=True))


@pytest.mark.official
def test_frozen_evaluation_equals_the_simulated_loop_with_q_frozen(gipsa_dir):
    """anbdo-multiq with adaptation off and Q at the true tones (75, 95 Hz, level 2): the
    simulated loop and the frozen-Q evaluation score alike (DA, MA of the authors' windows, GA);
    alpha 0.93 is unstable there (two encirclements), as the simulation saturates."""
    suite = load_suite("level2")
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    test = suite.test("step-75-95")
    records = open_loop_records(plant, test, 0)
    algo = make_algorithm("anbdo-multiq", n=2, adapt=False, init_hz=(75.0, 95.0))
    sim = score_test(test, plant.fs, records.y_ol, simulate(plant, algo, records.inputs).y, records.y_noise,
                     suite.specification, suite.metrics)
    frozen = frozen_test(suite, "step-75-95", params={"q0_alpha": 0.0}, plant=plant)
    row = frozen.evaluate(0.96)                       # n = 2: the suite's tones and alpha 0.96
    assert row["stable"]
    for col in ("da_1_exact_db", "da_2_exact_db", "ma_exact_db", "ga_db", "da_min_db"):
        assert row[col] == pytest.approx(sim[col], abs=1e-3), col
    assert row["da_2_exact_db"] == pytest.approx(39.08, abs=0.01)
    assert frozen.evaluate(0.93) == {"stable": False, "encirclements": -2}


@pytest.mark.official
def test_frozen_evaluation_of_a_narrow_q0_equals_the_simulated_loop(gipsa_dir):
    """The level-2 setting of anbdo-multiq (wide Q1 notches at alpha 0.3 behind a Q0 block at
    q0_alpha 0.983, the suite's defaults): the kernel's cascade with its per-block sections and
    the frozen-Q evaluation score alike with the Q held at (75, 95) Hz; the wide notches meet
    Table IV's DA (49.84 / 43.08 dB) and MA (4.87 dB) there, as the shared 0.96 does not."""
    suite = load_suite("level2")
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    test = suite.test("step-75-95")
    records = open_loop_records(plant, test, 0)
    algo = make_algorithm("anbdo-multiq", n=2, adapt=False, init_hz=(75.0, 95.0), alpha=0.3, q0_alpha=0.983)
    sim = score_test(test, plant.fs, records.y_ol, simulate(plant, algo, records.inputs).y, records.y_noise,
                     suite.specification, suite.metrics)
    frozen = frozen_test(suite, "step-75-95", plant=plant)
    assert frozen.algorithm.params["q0_alpha"] == 0.983 and frozen.algorithm.params["alpha"] == 0.3
    row = frozen.evaluate(0.3)
    assert row["stable"]
    for col in ("da_1_exact_db", "da_2_exact_db", "ma_exact_db", "ga_db", "da_min_db"):
        assert row[col] == pytest.approx(sim[col], abs=1e-3), col
    assert row["da_1_exact_db"] > 49.84 and row["da_2_exact_db"] > 43.08 and row["ma_exact_db"] < 4.87
    # the T ratio of a Q active from t = 0 (no gate, no adaptation) is within 1e-3 of the simulated one,
    # whose Q opens at detection: the loop's own onset response and noise ratio (1.0436 / 1.0426)
    assert row["t_ratio_exact"] == pytest.approx(sim["t_ratio_exact"], abs=2e-3)
    shared = frozen_test(suite, "step-75-95", params={"q0_alpha": 0.0}, plant=plant).evaluate(0.96)
    assert shared["da_2_exact_db"] < 43.08


@pytest.mark.official
def test_limits_cli_prints_the_reach_of_a_grid(gipsa_dir, capsys, tmp_path):
    out = tmp_path / "limits.md"
    assert main(["limits", "level2", "--grid", "0.96:0.96:0.01", "--plant-data", str(gipsa_dir),
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "level2 (the suite's setting for it: alpha=0.3, q0_alpha=0.983)" in text.splitlines()[0]
    line = next(x for x in text.splitlines() if x.startswith("| step-75-95"))
    assert "| 1 / 1 | 0 |" in line and "0.96" in line
    assert "lowest T meeting DA / MA" in text and line.rstrip().endswith("|") and line.count("|") == 11
    assert "49.84 / 43.08; 4.87; 1.0525" in line      # Table IV's DA, MA and T of the test
    assert out.read_text() == text
    assert main(["limits", "level2", "--grid", "0.9:x"]) == 2
    assert main(["limits", "level2", "--noise-spread", "1"]) == 2


def test_surrogate_noises_keep_the_records_spectrum():
    """Phase-randomised surrogates: the record's amplitude spectrum (so its PSD, variance and mean),
    real, reproducible from the seed, and each realisation other than the record and the others."""
    rng = np.random.default_rng(5)
    record = signal.lfilter([1.0, 0.4], [1.0, -0.5], rng.standard_normal(2400)) + 0.01
    a = surrogate_noises(record, 3, seed=1, label="step-70")
    b = surrogate_noises(record, 3, seed=1, label="step-70")
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
        assert x.dtype == float and x.shape == record.shape
        np.testing.assert_allclose(np.abs(np.fft.rfft(x)), np.abs(np.fft.rfft(record)), rtol=1e-9, atol=1e-9)
        assert np.mean(x) == pytest.approx(np.mean(record), abs=1e-12)
        assert np.std(x) == pytest.approx(np.std(record), rel=1e-9)
        assert abs(np.corrcoef(x, record)[0, 1]) < 0.2
    assert abs(np.corrcoef(a[0], a[1])[0, 1]) < 0.2
    assert not np.array_equal(surrogate_noises(record, 1, seed=2, label="step-70")[0], a[0])
    assert not np.array_equal(surrogate_noises(record, 1, seed=1, label="step-75")[0], a[0])


def test_noise_spread_scores_the_record_and_its_surrogates():
    """The record's row is :meth:`FrozenTest.evaluate`'s; the record itself given as a "surrogate"
    scores the same; the surrogates spread DA by decibels (a 3-s PSD window of a tone over noise)."""
    suite = load_suite("level1")
    plant = load_plant(own_model=True)
    frozen = frozen_test(suite, "step-70", plant=plant)
    record, again = frozen.evaluate_many(None, [frozen.y_noise])
    assert record == frozen.evaluate()
    for column in ("ga_db", "da_1_exact_db", "ma_exact_db", "t_ratio_exact"):
        assert again[column] == pytest.approx(record[column], abs=1e-9), column
    rows = noise_spread(suite, realisations=8, plant=plant)
    assert {r["test_id"] for r in rows} == {f"step-{f}" for f in range(50, 100, 5)}
    at70 = {r["metric"]: r for r in rows if r["test_id"] == "step-70"}
    assert set(at70) == {"GA", "DA", "MA", "T ratio"}
    assert at70["DA"]["record"] == pytest.approx(record["da_1_exact_db"], abs=1e-9)
    assert at70["T ratio"]["record"] == pytest.approx(record["t_ratio_exact"], abs=1e-12)
    assert 0.3 < at70["DA"]["std"] < 5.0 and at70["GA"]["std"] < at70["DA"]["std"]
    assert at70["DA"]["p5"] <= at70["DA"]["mean"] <= at70["DA"]["p95"]
    assert 0.0 <= at70["DA"]["share_beyond"] <= 1.0 and np.isnan(at70["T ratio"]["share_beyond"])
    assert "| step-70 | DA |" in format_noise_spread(rows)
    with pytest.raises(ConfigError, match="realisations"):
        noise_spread(suite, realisations=1, plant=plant)


def test_reach_reports_the_t_floor_and_the_settings_own_point():
    """``t_floor`` is the lowest T ratio of the grid points meeting DA and MA, NaN when none does;
    the setting's own point is :meth:`FrozenTest.evaluate` of its own dampings."""
    suite = load_suite("level1")
    plant = load_plant(own_model=True)
    grid = [0.9, 0.92, 0.94]
    easy = {(70.0,): {"da_db": [20.0], "max_amp_db": 20.0, "t_ratio": 1.05}}
    rows = reach(suite, easy, grid, plant=plant)
    assert len(rows) == 1 and rows[0]["feasible"] == 3
    frozen = frozen_test(suite, "step-70", plant=plant)
    ts = [frozen.evaluate([a])["t_ratio_exact"] for a in grid]
    assert rows[0]["t_floor"] == pytest.approx(min(ts), abs=1e-12)
    own = frozen.evaluate()
    assert rows[0]["own_t_ratio"] == pytest.approx(own["t_ratio_exact"], abs=1e-12)
    assert rows[0]["own_da_db"] == [pytest.approx(own["da_1_exact_db"], abs=1e-12)]
    assert rows[0]["target_t_ratio"] == 1.05
    hard = {(70.0,): {"da_db": [90.0], "max_amp_db": 0.1, "t_ratio": None}}
    row = reach(suite, hard, grid, plant=plant)[0]
    assert row["feasible"] == 0 and np.isnan(row["t_floor"]) and np.isnan(row["target_t_ratio"])
    assert "| step-70 | 90.00; 0.10; - |" in format_reach([row])


def test_damping_schedule_is_read_as_given_and_refused_when_malformed():
    """``alpha_breaks_hz`` / ``alpha_breaks``: alpha(f) piecewise linear through the points, flat
    outside; with the breaks on the table's grid (40 + 0.5 j Hz on the GIPSA suspension) the
    kernel's lookup returns the schedule itself at every frequency."""
    suite = load_suite("level3")
    frozen = frozen_test(suite, "step-60-75-90", params={"alpha": 0.88, "q0_alpha": 0.987,
                                                         "alpha_breaks_hz": (72.0, 75.0),
                                                         "alpha_breaks": (0.88, 0.6)},
                         plant=load_plant(own_model=True))
    algo = frozen.algorithm
    np.testing.assert_allclose(algo.chosen_alphas([41.0, 60.0, 72.0, 73.5, 74.7, 75.0, 90.0, 109.0]),
                               [0.88, 0.88, 0.88, 0.74, 0.6 + 0.28 * 0.1, 0.6, 0.6, 0.6], atol=1e-12)
    grid, tab = algo.alpha_table
    assert grid[0] == 40.0 and grid[-1] == 110.0 and tab.size == 141
    # the frozen evaluation of the setting's own choice is the one of those dampings given
    assert frozen.evaluate() == frozen.evaluate([0.88, 0.6, 0.6])
    for bad, match in (({"alpha_breaks_hz": (70.0, 75.0), "alpha_breaks": (0.9,)}, "one damping per frequency"),
                       ({"alpha_breaks_hz": (75.0, 70.0), "alpha_breaks": (0.9, 0.6)}, "ascending"),
                       ({"alpha_breaks_hz": (70.0,), "alpha_breaks": (1.2,)}, "alpha_breaks"),
                       ({"alpha_breaks_hz": (70.0,), "alpha_breaks": (0.9,), "alpha_rule": "set"}, "in place of"),
                       ({"alpha_breaks_hz": (70.0,), "alpha_breaks": (0.9,), "alpha_min": 0.8,
                         "alpha_max": 0.95}, "in place of")):
        with pytest.raises(ConfigError, match=match):
            make_algorithm("anbdo-multiq", **bad)
    with pytest.raises(ConfigError, match="in place of"):
        make_algorithm("anbdo-fir", alpha_breaks_hz=(70.0,), alpha_breaks=(0.9,))
    with pytest.raises(ConfigError, match="'table' for dampings chosen outside"):
        make_algorithm("anbdo-multiq", alpha_rule="set").chosen_alphas([70.0])


def test_frozen_loop_builds_the_dampings_times_alpha_scale():
    """As the kernel does: every damping Q is built with is ``alpha_scale`` times the chosen one
    (here the Q0 blocks at each tone's own damping, q0_alpha 0), so a scaled instance at alpha
    equals an unscaled one at alpha times the scale."""
    suite = load_suite("level2")
    plant = load_plant(own_model=True)
    scaled = frozen_test(suite, "step-60-80", params={"q0_alpha": 0.0, "alpha_scale": 1.002}, plant=plant)
    plain = frozen_test(suite, "step-60-80", params={"q0_alpha": 0.0}, plant=plant)
    w = np.linspace(0.01, 3.1, 400)
    s1, l1 = scaled.algorithm.frozen_loop([60.0, 80.0], [0.95, 0.96], w)
    s2, l2 = plain.algorithm.frozen_loop([60.0, 80.0], [0.95 * 1.002, 0.96 * 1.002], w)
    np.testing.assert_allclose(s1, s2, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(l1, l2, rtol=1e-12, atol=1e-14)
    s3, _ = plain.algorithm.frozen_loop([60.0, 80.0], [0.95, 0.96], w)
    assert np.max(np.abs(s3 - s2)) > 1e-4


def test_frozen_evaluation_of_a_schedule_equals_the_simulated_loop():
    """The kernel reads the schedule where the frozen evaluation does: with adaptation off at
    (60, 75, 90) Hz (own model, level 3) the simulated and the frozen loop score alike."""
    suite = load_suite("level3")
    plant = load_plant(own_model=True)
    test = suite.test("step-60-75-90")
    setting = {"alpha": 0.88, "q0_alpha": 0.987, "alpha_breaks_hz": (72.0, 75.0), "alpha_breaks": (0.88, 0.6)}
    records = open_loop_records(plant, test, 0)
    algo = make_algorithm("anbdo-multiq", n=3, adapt=False, init_hz=(60.0, 75.0, 90.0), **setting)
    sim = score_test(test, plant.fs, records.y_ol, simulate(plant, algo, records.inputs).y, records.y_noise,
                     suite.specification, suite.metrics)
    row = frozen_test(suite, "step-60-75-90", params=setting, plant=plant).evaluate()
    assert row["stable"]
    for col in ("da_1_exact_db", "da_2_exact_db", "da_3_exact_db", "ma_exact_db", "ga_db"):
        assert row[col] == pytest.approx(sim[col], abs=1e-3), col
    # the narrow notch of the shared 0.88 at 75 and 90 Hz gives less DA there
    narrow = frozen_test(suite, "step-60-75-90", params={"alpha": 0.88, "q0_alpha": 0.987, "alpha_breaks_hz": (),
                                                          "alpha_breaks": (), "alpha_table_settled": False},
                         plant=plant).evaluate()
    assert narrow["da_3_exact_db"] < row["da_3_exact_db"] - 0.1


@pytest.mark.official
def test_level3_schedule_meets_every_simple_step_frozen_at_every_scaling(gipsa_dir):
    """level3.toml's setting of anbdo-multiq (Q0 at 0.987, Q1 0.88 to 72 Hz and 0.62 from 75 Hz),
    frozen at the true tones: every simple step meets Table VI's DA of each tone and MA with every
    damping scaled by 0.998, 1 and 1.002 (the margin that no shared pair has)."""
    suite = load_suite("level3")
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    targets = simple_step_targets("level3")
    worst = np.inf
    for test in (t for t in suite.tests if t.kind == "simple_step"):
        target = targets[tuple(test.da_tones_hz)]
        for scale in (0.998, 1.0, 1.002):
            row = frozen_test(suite, test.test_id, params={"alpha_scale": scale}, plant=plant).evaluate()
            da = np.array([row[f"da_{i + 1}_exact_db"] for i in range(3)])
            worst = min(worst, float(np.min(da - target["da_db"])), target["max_amp_db"] - row["ma_exact_db"])
    assert worst > 0.0
    shared = frozen_test(suite, "step-60-75-90", params={"alpha_breaks_hz": (), "alpha_breaks": (),
                                                         "alpha_table_settled": False, "alpha": 0.76,
                                                         "q0_alpha": 0.99}, plant=plant).evaluate()
    assert shared["da_3_exact_db"] < targets[(60.0, 75.0, 90.0)]["da_db"][2]


@pytest.mark.official
def test_level1_setting_without_q0_meets_table_ii_frozen_at_every_scaling(gipsa_dir):
    """level1.toml's setting of anbdo-multiq (Q1^2 without the Q0 block, 0.93 up to 90 Hz), frozen at
    the tone: Table II's DA and MA at every tone 50-90 Hz with every damping scaled by 0.998, 1 and
    1.002. With the Q0 block at the tone's damping no damping of a grid meets 70 Hz (issue 14)."""
    suite = load_suite("level1")
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    targets = simple_step_targets("level1")
    worst = np.inf
    for f in range(50, 95, 5):
        target = targets[(float(f),)]
        for scale in (0.998, 1.0, 1.002):
            row = frozen_test(suite, f"step-{f}", params={"alpha_scale": scale}, plant=plant).evaluate()
            worst = min(worst, row["da_1_exact_db"] - target["da_db"][0], target["max_amp_db"] - row["ma_exact_db"])
    assert 0.2 < worst < 1.0     # measured +0.30 dB (MA at 90 Hz, x 0.998)
    with_q0 = reach(suite, {(70.0,): targets[(70.0,)]}, np.arange(0.85, 0.995, 0.01),
                    params={"q0_blocks": 1, "alpha_breaks_hz": (), "alpha_breaks": ()}, plant=plant)[0]
    assert with_q0["feasible"] == 0 and with_q0["margin_db"] < -0.1
