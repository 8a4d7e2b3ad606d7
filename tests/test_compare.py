"""Comparison tables and the folder-against-folder comparison (from summary tables only)."""
import math

import pandas as pd
import pytest

from benchmark.cli import main
from benchmark.compare import compare_folders, published_rows, suite_table, write_tables


def frame(rows):
    base = {"suite": "level1", "test_kind": "simple_step", "plant": "gipsa-active-suspension",
            "plant_model": "official:/x", "error": "", "health": "ok", "saturated_pct": 0.0,
            "t_ratio": 1.05, "ma_db": 3.0, "da_min_db": 45.0, "ga_db": 34.0, "us_per_sample": 1.0}
    return pd.DataFrame([{**base, **r} for r in rows])


def write(folder, suite, df):
    (folder / suite).mkdir(parents=True, exist_ok=True)
    df.to_csv(folder / suite / "summary.csv", index=False)


FRAME = frame([
    {"algorithm_label": "good", "test_id": "step-50", "ga_db": 34.0, "da_min_db": 45.0},
    {"algorithm_label": "good", "test_id": "step-95", "ga_db": 26.0, "da_min_db": 38.0, "us_per_sample": 3.0},
    {"algorithm_label": "bad", "test_id": "step-50", "ga_db": -79.0, "health": "saturated", "t_ratio": 1.0},
    {"algorithm_label": "bad", "test_id": "step-95", "ga_db": -70.0, "health": "saturated", "t_ratio": 1.0},
    {"algorithm_label": "chirpy", "test_id": "chirp", "test_kind": "chirp", "ga_db": 30.0},
])


def test_suite_table_medians_worsts_index_complexity_rank():
    t = suite_table(FRAME, "level1").set_index("algorithm")
    good = t.loc["good"]
    assert good["simple_step.ga_db.median"] == pytest.approx(30.0)
    assert good["simple_step.ga_db.worst"] == pytest.approx(26.0)
    assert good["simple_step.da_min_db.worst"] == pytest.approx(38.0)
    assert good["us_per_sample"] == pytest.approx(2.0)
    # GA 26/30 -> 86.67 %, DA 38/40 -> 95 % on step-95; everything else 100 %
    assert good["bsi_pct"] == pytest.approx((4 * 100 + 100 + (100 - 4 / 30 * 100) + 95 + 100) / 8)
    bad = t.loc["bad"]
    assert bad["bsi_pct"] == 0.0 and bad["bsi_zeroed"] == 2 and "loop saturated" in bad["bsi_zero_reasons"]
    # no healthy run: last; no index (chirp only): after the indexed ones
    assert good["rank"] == 1 and t.loc["chirpy", "rank"] == 2 and bad["rank"] == 3
    pub = t.loc[[a for a in t.index if a.startswith("anbdo-multiq (published")][0]]
    assert pub["source"] == "published" and math.isnan(pub["rank"])


def test_published_rows_are_the_seeds_table_ii():
    pub = published_rows("level1").iloc[0]
    # Table II simulation (50 ... 90 Hz, 9 rows): GA 34.55 at 50 Hz is among them
    assert pub["tests"] == 9 and "Table II" in pub["algorithm"]
    assert 30.0 < pub["simple_step.ga_db.median"] < 36.0
    assert pub["simple_step.t_ratio.worst"] <= 1.21 and pub["bsi_reported_transient_pct"] == 100.0
    assert published_rows("level3").iloc[0]["bsi_reported_steady_pct"] == 99.78
    assert published_rows("wafer").empty


def test_write_tables_and_overview(tmp_path):
    write(tmp_path, "level1", FRAME)
    tables = write_tables(tmp_path, extra_errors={"level1": {"needs-model": "not run: no nominal model"}})
    assert set(tables) == {"level1"}
    md = (tmp_path / "compare" / "level1.md").read_text()
    assert "NOT verified" in md and "published" in md and "cannot score, bad: step-50: loop saturated" in md
    t = pd.read_csv(tmp_path / "compare" / "level1.csv")
    assert t.loc[t["algorithm"] == "needs-model", "error"].iloc[0] == "not run: no nominal model"
    ov = pd.read_csv(tmp_path / "compare" / "overview.csv")
    assert set(ov["suite"]) == {"level1"} and len(ov) == len(t)


def test_compare_two_folders(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    write(a, "level1", FRAME)
    changed = FRAME.copy()
    changed.loc[0, "ga_db"] = 35.0          # +1 dB: better beyond 0.5 dB
    changed.loc[1, "ma_db"] = 3.3           # +0.3 dB: within tolerance
    changed.loc[1, "t_ratio"] = 1.3         # +24 %: worse
    write(b, "level1", changed.iloc[:-1])   # the chirp row only in A
    changes, notes = compare_folders(a, b)
    got = {(c.test_id, c.algorithm, c.metric): c.verdict for c in changes}
    assert got == {("step-50", "good", "ga_db"): "better", ("step-95", "good", "t_ratio"): "worse"}
    assert any("chirp only in A" in n for n in notes)
    assert main(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "2 metric(s) changed beyond tolerance (0.5 dB, 5 %): 1 better, 1 worse" in out
    assert main(["compare", str(a), str(b), "--fail-on-worse"]) == 1
    # two parameter sets: label A against label B
    changes, _ = compare_folders(a, b, algorithm_a="good", algorithm_b="bad")
    assert {c.metric for c in changes if c.test_id == "step-50"} >= {"ga_db"}
    assert main(["compare", str(a)]) == 2


def _tiny_suite():
    from benchmark.scenarios import Suite

    return Suite.from_data({
        "suite": {"name": "tiny-compare", "description": "one simple step on the test stage",
                  "amplitude": 1.0, "duration": 4.0, "plant": "test-stage"},
        "algorithm_defaults": {"n": 1},
        "metrics": {"ga_window_s": 1.0, "psd_window_before_off_s": [1.0, 0.0],
                    "transient_window_after_on_s": [0.5, 1.5], "residual_window_s": 1.0,
                    "transient_energy_window_s": 1.0},
        "simple_step": {"t_on": 0.5, "t_off": 3.5, "tones_hz": [[70.0]]},
    }, origin="tests/test_compare.py")


def test_compare_regenerates_every_number_from_an_empty_results_folder(tmp_path):
    """run_all + write_tables (what `make compare` runs) on a tiny suite, twice from empty folders:
    one row per default algorithm, every metric cell recomputed from summary.csv, identical numbers
    both times (compute times aside), and each cell equals the median / worst of the summary rows."""
    from benchmark.compare import run_all
    from benchmark.registry import default_algorithm_names
    from benchmark.thresholds import read_summary

    tables = []
    for root in (tmp_path / "a", tmp_path / "b"):
        assert not root.exists()
        errors = run_all([_tiny_suite()], results=root, progress=None)
        tables.append(write_tables(root, extra_errors=errors)["tiny-compare"])
        assert (root / "compare" / "tiny-compare.csv").is_file() and (root / "compare" / "overview.md").is_file()
    a, b = (t.set_index("algorithm") for t in tables)
    assert set(a.index) == set(default_algorithm_names())
    timing = [c for c in a.columns if c == "us_per_sample"]
    num = [c for c in a.columns if c not in timing and pd.api.types.is_numeric_dtype(a[c])]
    pd.testing.assert_frame_equal(a[num], b.loc[a.index, num])
    assert (a["us_per_sample"].dropna() > 0).all() and a["rank"].tolist() == sorted(a["rank"].tolist())
    summary = read_summary(tmp_path / "a" / "tiny-compare" / "summary.csv")
    for alg in ("yk-fir", "afc"):
        rows = summary[summary["algorithm_label"] == alg]
        assert a.loc[alg, "simple_step.ga_db.median"] == pytest.approx(rows["ga_db"].median())
        assert a.loc[alg, "simple_step.ga_db.worst"] == pytest.approx(rows["ga_db"].min())
        assert a.loc[alg, "simple_step.ma_db.worst"] == pytest.approx(rows["ma_db"].max())
        assert a.loc[alg, "us_per_sample"] == pytest.approx(rows["us_per_sample"].mean())


def test_compare_named_metrics_with_their_directions(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    rows = FRAME.iloc[:2].assign(da_2_exact_db=[50.0, 40.0], ma_exact_db=[3.0, 4.0])
    write(a, "level1", rows)
    changed = rows.copy()
    changed.loc[0, "da_2_exact_db"] = 48.5   # -1.5 dB: a per-tone DA, larger is better -> worse
    changed.loc[1, "ma_exact_db"] = 2.0      # -2 dB: an MA, smaller is better -> better
    changed.loc[1, "ga_db"] = 20.0           # not asked for
    write(b, "level1", changed)
    changes, notes = compare_folders(a, b, tol_db=1.0, metrics=["da_2_exact_db", "ma_exact_db", "nothing_db"])
    got = {(c.test_id, c.metric): c.verdict for c in changes}
    assert got == {("step-50", "da_2_exact_db"): "worse", ("step-95", "ma_exact_db"): "better"}
    assert notes == ["level1: metric nothing_db in neither table"]
    assert main(["compare", str(a), str(b), "--tolerance-db", "1", "--metric", "ma_exact_db"]) == 0
    assert "1 metric(s) changed beyond tolerance (1 dB, 5 %): 1 better, 0 worse" in capsys.readouterr().out
