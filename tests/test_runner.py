"""Runner: open/closed loop pairing, rows, error rows, resume, reproducibility."""
import json

import numpy as np
import pandas as pd
import pytest

from benchmark.algorithms.base import Algorithm
from benchmark.registry import _ALGORITHMS, load_plant, register_algorithm
from benchmark.store import TraceStore, run_id
from benchmark.runner import AlgorithmChoice, RunConfig, run_suite

from helpers import short_suite


class _Gain(Algorithm):
    """Plain-Python test algorithm: a(k) = -g * y(k) (static feedback)."""

    name = "test-gain"
    summary = "static output feedback (tests only)"
    defaults = {"g": 0.5, "explode_at": -1, "nan_at": -1}

    def reset(self, context):
        self.k = 0

    def step(self, k, y, u_prev):
        self.k += 1
        if self.k == self.params["explode_at"]:
            raise RuntimeError("boom")
        if self.k == self.params["nan_at"]:
            return float("nan")
        return -self.params["g"] * y


@pytest.fixture
def gain_algorithm():
    register_algorithm(_Gain)
    yield "test-gain"
    _ALGORITHMS.pop("test-gain", None)


@pytest.fixture(scope="module")
def plant():
    return load_plant()


def test_baseline_rows(tmp_path, plant):
    frame = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None)
    assert list(frame["test_id"]) == ["step-70", "change-A", "chirp-50to60"]
    assert (frame["error"] == "").all()
    np.testing.assert_allclose(frame["ga_db"], 0.0, atol=1e-12)
    np.testing.assert_allclose(frame["da_min_db"], 0.0, atol=1e-12)
    np.testing.assert_allclose(frame["ma_db"], 0.0, atol=1e-12)
    assert (frame["ga_noise_only_db"] > 20).all()
    for col in ("plant_model", "noise_source", "seed", "params", "us_per_sample", "wall_s", "e2_step1",
                "max_abs_step3", "ms_up", "ms_down", "t_ratio", "bsi_pct"):
        assert col in frame.columns, col
    on_disk = pd.read_csv(tmp_path / "short" / "summary.csv")
    assert len(on_disk) == 3 and (tmp_path / "short" / "summary.md").read_text().count("| baseline |") >= 2
    spec = json.loads((tmp_path / "short" / "spec.json").read_text())
    assert spec["seed"] == 0 and spec["plant"]["plant_model"] == plant.model_source
    rec = TraceStore(tmp_path / "short").read(run_id(plant.name, "short", "step-70", "baseline", 0))
    assert rec.arrays["y"].shape == (7200,) and rec.fs == 800.0
    np.testing.assert_array_equal(rec.arrays["y"], rec.arrays["y_ol"])   # baseline: closed = open loop
    assert rec.arrays["t"][-1] == pytest.approx(7199 / 800.0) and rec.row["ga_db"] == pytest.approx(0.0, abs=1e-12)


def test_error_rows_do_not_sink_the_sweep(tmp_path, plant, gain_algorithm):
    choices = [AlgorithmChoice("test-gain", {"explode_at": 100}), AlgorithmChoice("test-gain", {"nan_at": 2000}),
               AlgorithmChoice("baseline")]
    frame = run_suite(short_suite(), choices, plant=plant, out=tmp_path, progress=None)
    assert len(frame) == 9
    boom = frame[frame["algorithm_label"] == "test-gain[explode_at=100]"]
    assert boom["error"].str.contains("RuntimeError: boom").all()
    big = frame[frame["algorithm_label"] == "test-gain[nan_at=2000]"]
    assert big["error"].str.contains("diverged").all(), big["error"].tolist()
    assert (frame[frame["algorithm"] == "baseline"]["error"] == "").all()
    # the partial trace of a diverged run is kept
    tr = TraceStore(tmp_path / "short").read(run_id(plant.name, "short", "step-70", "test-gain[nan_at=2000]", 0))
    assert int(tr.attrs["diverged_at"]) == 1999 and np.isfinite(tr.arrays["y"][:1999]).all()
    assert "diverged" in tr.row["error"]


def test_a_label_longer_than_a_file_name_is_stored_and_resumed(tmp_path, plant):
    """Many --param settings make a label longer than a file name (255 bytes): its rows are
    written under a cut name plus a digest and reused by the next run."""
    from benchmark.results import SLUG_MAX, slug

    params = {"tau_s": 0.15000000000000002, "leak_tau_s": 50.000000000000007, "min_sep_hz": 3.0000000000000004,
              "off_decay_s": 0.10000000000000002, "detect_ratio": 0.50000000000000011, "n": 2,
              "afc_start_s": 1.0000000000000002e-12, "init_hz": [60.000000000000007, 80.000000000000014],
              "adapt": True, "harmonics": True}
    choice = AlgorithmChoice("afc", params)
    assert len(choice.label) > 255
    name = slug(choice.label)
    assert len(name) == SLUG_MAX + 13 and name != slug(choice.label + "x") and slug("afc[n=2]") == "afc_n=2"
    suite = short_suite()
    first = run_suite(suite, [choice], plant=plant, out=tmp_path, progress=None, tests=["step-70"])
    assert (first["error"] == "").all() and first["ga_db"].iloc[0] > 10   # a real run (afc on a 70 Hz step)
    assert (tmp_path / "short" / "runs" / name / "step-70.json").is_file()
    again = run_suite(suite, [choice], plant=plant, out=tmp_path, progress=None, tests=["step-70"])
    assert again["computed_at"].iloc[0] == first["computed_at"].iloc[0]   # reused, not recomputed


def test_static_gain_is_scored(tmp_path, plant, gain_algorithm):
    frame = run_suite(short_suite(), [AlgorithmChoice("test-gain", {"g": 0.5})], plant=plant,
                      out=tmp_path, progress=None, config=RunConfig(compiled=False))
    assert (frame["error"] == "").all()
    assert np.all(np.abs(frame["ga_db"]) > 0.01)  # a real change from the open loop


def test_resume_reuses_rows_and_same_seed_same_numbers(tmp_path, plant):
    a = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None)
    lines = []
    b = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=lines.append)
    assert lines == []  # everything reused
    pd.testing.assert_frame_equal(a.drop(columns=["wall_s", "us_per_sample"]),
                                  b.drop(columns=["wall_s", "us_per_sample"]))
    c = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=lines.append,
                  config=RunConfig(seed=3))
    assert len(lines) == 3 and (c["seed"] == 3).all()  # a new seed recomputes
