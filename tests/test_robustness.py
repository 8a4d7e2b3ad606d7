"""Robustness studies (perturbed true plants) and parameter sweeps: known answers and small end-to-end runs."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from benchmark.errors import ConfigError, UsageError
from benchmark.lti import DiscreteTF, sos_from_zpk
from benchmark.plant import Plant, RecordedNoise, WhiteNoise
from benchmark.robustness import (Perturbation, PlantVariant, draw_variant, load_study, meets_specification,
                                  perturb_plant, run_study, study_names, summarize)
from benchmark.runner import RunConfig
from benchmark.scenarios import load_suite
from benchmark.sweep import grid_choices, parse_grid, run_sweep

from helpers import short_suite

FS = 1000.0


def _mode(f_hz, zeta):
    w = 2 * np.pi * f_hz
    return np.exp(complex(-zeta * w, w * math.sqrt(1 - zeta**2)) / FS)


def _one_mode_plant(noise=None) -> Plant:
    """G = one resonance (100 Hz, zeta 0.05) and one anti-resonance (200 Hz, zeta 0.02), one sample of delay."""
    p, z = _mode(100.0, 0.05), _mode(200.0, 0.02)
    g = DiscreteTF.from_sos(sos_from_zpk([z, np.conj(z)], [p, np.conj(p)], 1.0), FS, 1, "G")
    zero = DiscreteTF([0.0], [1.0], FS, "C")
    return Plant("one-mode", FS, g, None, g, zero, noise or WhiteNoise(0.0), disturbance_entry="output",
                 band_hz=(10.0, 400.0))


def _natural(root):
    s = FS * np.log(root)
    return abs(s) / (2 * np.pi), -s.real / abs(s)


def test_perturbation_moves_the_mode_keeps_its_static_gain_and_the_nominal():
    plant = _one_mode_plant()
    variant = PlantVariant("one-mode", 1, 0, 0, pole_factors=(1.05,), damping_factors=(2.0,),
                           zero_factors=(0.9,), gain=1.1, extra_delay=2)
    true = perturb_plant(plant, variant)
    poles = true.secondary.poles
    f, zeta = _natural(poles[np.argmax(poles.imag)])
    assert f == pytest.approx(105.0, rel=1e-9) and zeta == pytest.approx(0.10, rel=1e-9)
    zeros = np.concatenate([np.roots(r[:3]) for r in true.secondary.sos])
    fz, zz = _natural(zeros[np.argmax(zeros.imag)])
    assert fz == pytest.approx(180.0, rel=1e-9) and zz == pytest.approx(0.02, rel=1e-9)
    dc_old, dc_new = (abs(g.freq_response([0.0])[0]) for g in (plant.secondary, true.secondary))
    assert dc_new / dc_old == pytest.approx(1.1, rel=1e-9)   # only the drawn gain changes the static gain
    assert true.secondary.delay == plant.secondary.delay + 2
    assert true.nominal is plant.nominal   # the algorithm keeps the nominal model
    identity = PlantVariant("one-mode", 0, 0, 0, (1.0,), (1.0,), (1.0,))
    assert perturb_plant(plant, identity) is plant


def test_draws_are_seeded_within_their_ranges_and_sample_zero_is_the_plant():
    plant = _one_mode_plant()
    pert = Perturbation(frequency_pct=5.0, zeros_frequency_pct=2.0, damping_scale=(0.5, 0.8), gain_pct=10.0,
                        delay_samples=(0, 3))
    a = [draw_variant(plant, pert, 7, "study", "one-mode", i, 11, 0) for i in range(1, 40)]
    b = [draw_variant(plant, pert, 7, "study", "one-mode", i, 11, 0) for i in range(1, 40)]
    assert a == b and len({v.pole_factors for v in a}) == 39
    assert draw_variant(plant, pert, 8, "study", "one-mode", 1, 11, 0) != a[0]   # the root seed matters
    assert all(0.95 <= v.pole_factors[0] <= 1.05 and 0.98 <= v.zero_factors[0] <= 1.02 for v in a)
    assert all(0.5 <= v.damping_factors[0] <= 0.8 and 0.9 <= v.gain <= 1.1 for v in a)
    assert {v.extra_delay for v in a} == {0, 1, 2, 3}
    zero = draw_variant(plant, pert, 7, "study", "one-mode", 0, 11, 0)
    assert zero.pole_factors == (1.0,) and zero.gain == 1.0 and zero.extra_delay == 0


def test_recorded_noise_is_shifted_by_a_seeded_offset():
    record = np.arange(100.0)
    plant = _one_mode_plant(RecordedNoise(record, "rec"))
    v0 = draw_variant(plant, Perturbation(), 0, "s", "one-mode", 0, 0, 0)
    v1 = draw_variant(plant, Perturbation(), 0, "s", "one-mode", 0, 5, 1)
    assert v0.noise_offset == 0 and 1 <= v1.noise_offset < 100
    shifted = perturb_plant(plant, v1).noise.sample(10, 0, "t")
    np.testing.assert_array_equal(shifted, (np.arange(10) + v1.noise_offset) % 100)


def test_bad_perturbation_ranges_are_one_line_errors(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[robustness]\nsuite = "level1"\nsamples = 2\n[perturbation]\ndamping_scale = [1.2, 0.8]\n')
    with pytest.raises(ConfigError, match=r"perturbation.damping_scale': \[low, high\] with 0 < low <= high"):
        load_study(str(path))
    path.write_text('[robustness]\nsuite = "level1"\nsamples = 2\n[perturbation]\nfrequencypct = 5\n')
    with pytest.raises(ConfigError, match="unknown key"):
        load_study(str(path))
    assert {"robustness_level1", "robustness_level2", "robustness_level3", "robustness_hdd"} <= set(study_names())
    for name, runs in (("robustness_level1", 1000), ("robustness_level2", 600), ("robustness_level3", 400)):
        study = load_study(name)
        assert study.samples * study.noise_seeds * len(study.tests) == runs, name
        simple_steps = {t.test_id for t in load_suite(study.suite).tests if t.kind == "simple_step"}
        assert set(study.tests) <= simple_steps, name


def test_meets_specification_and_summary_percentiles():
    spec = {"ga_db": 30.0, "da_db": 40.0, "ma_db": 6.0, "transient_s": 2.0}
    good = {"error": "", "health": "ok", "test_kind": "simple_step", "ga_db": 31.0, "da_min_db": 41.0,
            "ma_db": 5.0, "transient_duration_s": 0.5, "t_ratio": 1.0}
    assert meets_specification(good, spec) == 1.0
    assert meets_specification({**good, "ma_db": 6.5}, spec) == 0.0
    assert meets_specification({**good, "t_ratio": 1.3}, spec) == 0.0
    assert meets_specification({**good, "health": "saturated"}, spec) == 0.0
    assert meets_specification({**good, "da_min_db": math.nan}, spec) == 1.0   # not measured: not judged
    assert math.isnan(meets_specification(good, {}))
    frame = pd.DataFrame({"case": "c", "algorithm_label": "a", "error": [""] * 100 + ["boom"],
                          "ga_db": list(np.arange(101.0)[:100]) + [math.nan],
                          "meets_spec": [1.0] * 30 + [0.0] * 71})
    table = summarize(frame, metrics=["ga_db"]).iloc[0]
    assert table["runs"] == 101 and table["failed"] == 1
    assert table["meets_spec_pct"] == pytest.approx(100 * 30 / 101)
    assert (table["ga_db_p5"], table["ga_db_median"], table["ga_db_p95"]) == pytest.approx((4.95, 49.5, 94.05))


def test_small_study_end_to_end_is_reproducible(tmp_path):
    study = load_study("robustness_level1").replace(tests=("step-70",), samples=2, noise_seeds=2)
    frame, table = run_study(study, ["afc"], out=tmp_path, seed=3, compiled=False)
    assert len(frame) == 4 and (frame["error"] == "").all()
    assert len(set(zip(frame["sample"], frame["noise_seed"]))) == 4 and frame["noise_seed"].nunique() == 2
    assert frame["ga_db"].nunique() == 4   # four different plants / noise realisations
    assert table.iloc[0]["runs"] == 4 and table.iloc[0]["ga_db_p5"] <= table.iloc[0]["ga_db_median"]
    assert (tmp_path / "robustness_level1" / "robustness.md").read_text().count("| afc |") == 1
    again, _ = run_study(study, ["afc"], out=tmp_path / "b", seed=3, compiled=False)
    pd.testing.assert_series_equal(frame["ga_db"], again["ga_db"])   # same seed, same numbers
    other, _ = run_study(study, ["afc"], out=tmp_path / "c", seed=4, compiled=False)
    assert not np.allclose(other["ga_db"], frame["ga_db"])


def test_grid_parsing_and_points():
    grid = parse_grid(["alpha=0.95:0.99:9", "n=1,2"], "anbdo-multiq")
    assert grid["alpha"] == pytest.approx([0.95, 0.955, 0.96, 0.965, 0.97, 0.975, 0.98, 0.985, 0.99])
    assert grid["n"] == [1, 2] and isinstance(grid["n"][0], int)
    choices = grid_choices("anbdo-multiq", grid)
    assert len(choices) == 18 and choices[1].params == {"alpha": 0.95, "n": 2}
    with pytest.raises(UsageError, match="--grid alpha=0.9:1: expected KEY=START:STOP:COUNT"):
        parse_grid(["alpha=0.9:1"], "anbdo-multiq")


def test_sweep_writes_table_and_heat_map(tmp_path):
    grid = parse_grid(["tau_s=0.1,0.3", "leak_tau_s=10,50"], "afc")
    frame, table, written = run_sweep(short_suite(), "afc", grid, out=tmp_path, tests=["step-70"],
                                      config=RunConfig(compiled=False, save_traces=False), progress=None)
    assert len(table) == 4 and (table["runs"] == 1).all() and (table["failed"] == 0).all()
    assert table["ga_db_mean"].nunique() == 4 and table["ga_db_mean"].min() > 10.0
    assert [p.name for p in written] == ["sweep-afc.csv", "sweep-afc.md", "sweep-afc-ga_db.png"]
    assert written[2].stat().st_size > 5000
    one = frame[frame["algorithm_label"] == "afc[leak_tau_s=10.0,tau_s=0.3]"]
    assert len(one) == 1 and table.loc[(table["tau_s"] == 0.3) & (table["leak_tau_s"] == 10.0),
                                       "ga_db_mean"].iloc[0] == one["ga_db"].iloc[0]


def test_study_resumes_without_recomputing(tmp_path):
    study = load_study("robustness_level1").replace(tests=("step-60",), samples=2, noise_seeds=1)
    first, _ = run_study(study, ["afc"], out=tmp_path, compiled=False)
    lines: list[str] = []
    again, _ = run_study(study, ["afc"], out=tmp_path, compiled=False, progress=lines.append)
    assert lines == [] and list(again["computed_at"]) == list(first["computed_at"])
    bigger, _ = run_study(study.replace(samples=3), ["afc"], out=tmp_path, compiled=False, progress=lines.append)
    assert len(lines) == 1 and len(bigger) == 3   # only the new plant is computed


def test_cli_robustness_and_sweep(tmp_path, capsys):
    from benchmark.cli import main

    assert main(["robustness", "robustness_level1", "--algorithm", "baseline", "--samples", "2", "--noise-seeds", "1",
                 "--workers", "1", "--interpreted", "--out", str(tmp_path), "-q"]) == 0
    out = capsys.readouterr().out
    assert "| gipsa-active-suspension | baseline | 20 | 0 |" in out
    runs = pd.read_csv(tmp_path / "robustness_level1" / "runs.csv")
    assert len(runs) == 20 and (runs["ga_db"].abs() < 1e-9).all()   # baseline: closed loop = open loop
    assert main(["sweep", "level1", "--algorithm", "afc", "--grid", "tau_s=0.1:0.2", "--out", str(tmp_path)]) == 2
    assert "error: --grid tau_s=0.1:0.2: expected KEY=START:STOP:COUNT" in capsys.readouterr().err
    assert main(["robustness", "nope"]) == 2
    assert "unknown robustness study 'nope'" in capsys.readouterr().err
