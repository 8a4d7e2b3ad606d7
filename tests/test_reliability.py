"""Reliability: bad input gets a one-line error, a killed sweep resumes, runs are reproducible.

The fake model files below hold invented low-order coefficients (not the official data).
"""
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmark.config import data_dir, read_toml
from benchmark.errors import BenchmarkError, ConfigError
from benchmark.plants.gipsa import build_gipsa
from benchmark.registry import load_plant
from benchmark.store import TraceStore
from benchmark.runner import RunConfig, run_suite
from benchmark.scenarios import Suite

from helpers import short_suite

REPO = Path(__file__).resolve().parents[1]
SPEC = data_dir("plants") / "gipsa_active_suspension.toml"


def fake_official(folder: Path, **override) -> Path:
    """Write a self-consistent fake set of official files (a stable 2nd-order model)."""
    folder.mkdir(parents=True, exist_ok=True)
    a = np.array([1.0, -1.6, 0.81])
    sec = {"A": a, "B": np.array([0.0, 0.5, 0.2]), "Ts": np.array([[0.00125]])}
    prim = {"Ap": a, "Bp": np.array([0.0, 0.3, 0.1]), "Ts": np.array([[0.00125]])}
    noise = {"bruitbench": 1e-3 * np.random.default_rng(0).standard_normal((80000, 1))}
    for name, data in (("model_sec.mat", sec), ("model_prim.mat", prim), ("bruitbench.mat", noise)):
        data = dict(data, **override.get(name, {}))
        scipy.io.savemat(folder / name, data)
    return folder


def build(folder):
    return build_gipsa(read_toml(SPEC), folder)


def test_fake_official_files_load(tmp_path):
    p = build(fake_official(tmp_path))
    assert p.model_source.startswith("official:") and p.secondary.delay == 1


@pytest.mark.parametrize("override, message", [
    ({"model_sec.mat": {"Ts": np.array([[0.001]])}}, r"model_sec.mat: field 'Ts': sampling time 0.00125 s"),
    ({"model_sec.mat": {"B": np.array([0.0, np.nan, 0.2])}}, r"model_sec.mat: field 'B': finite values"),
    ({"model_sec.mat": {"A": np.array([1.0, -2.2, 1.21])}}, r"model_sec.mat: field 'A': a stable denominator"),
    ({"model_sec.mat": {"B": np.array([0.4, 0.5, 0.2])}}, r"model_sec.mat: field 'B': a strictly proper path"),
    ({"model_prim.mat": {"Ap": np.array([0.0, 1.0])}}, r"model_prim.mat: field 'Ap': a leading coefficient"),
    ({"bruitbench.mat": {"bruitbench": np.array([[np.inf]])}}, r"bruitbench.mat: field 'bruitbench': finite"),
])
def test_malformed_official_files(tmp_path, override, message):
    with pytest.raises(ConfigError, match=message):
        build(fake_official(tmp_path, **override))


def test_missing_or_corrupt_official_files(tmp_path):
    folder = fake_official(tmp_path / "f")
    (folder / "model_prim.mat").unlink()
    with pytest.raises(ConfigError, match=r"model_prim.mat: field '\(file\)': file not found"):
        build(folder)
    (folder / "model_prim.mat").write_bytes(b"not a MATLAB file at all" * 10)
    with pytest.raises(ConfigError, match=r"model_prim.mat: field '\(file\)': a readable MATLAB file"):
        build(folder)
    scipy.io.savemat(folder / "model_prim.mat", {"Numerator": np.ones(3)})
    with pytest.raises(ConfigError, match=r"field 'Ts': variable missing \(found: Numerator\)"):
        build(folder)
    with pytest.raises(ConfigError, match=r"field '\(folder\)'"):
        build(tmp_path / "nowhere")


def _plant_dir_with(tmp_path, edit) -> Path:
    folder = tmp_path / "plants"
    folder.mkdir()
    text = SPEC.read_text()
    (folder / SPEC.name).write_text(edit(text))
    return folder


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("fs = 800.0", "fs = -800.0"), r"field 'plant.fs': expected a positive value"),
    (lambda t: t.replace("fs = 800.0", 'fs = "fast"'), r"field 'plant.fs': expected a number"),
    (lambda t: t.replace("[official]", "colour = 3\n[official]"), r"field 'plant.colour': unknown key"),
    (lambda t: t.replace("[29.94, 0.2945]", "[29.94, -0.2945]"), r"field 'own.secondary.pole_pairs': stable poles"),
    (lambda t: t.replace("std = 1.245e-3", "std = 0.0"), r"field 'own.noise.std': expected a positive value"),
    (lambda t: t.replace("[plant]", "[plant"), r"field '\(syntax\)': valid TOML"),
])
def test_malformed_plant_file(tmp_path, monkeypatch, edit, message):
    monkeypatch.setenv("ARB_PLANTS_DIR", str(_plant_dir_with(tmp_path, edit)))
    monkeypatch.delenv("ARB_GIPSA_DIR", raising=False)
    with pytest.raises(ConfigError, match=message):
        load_plant()


def test_cli_bad_plant_file_exits_2(tmp_path):
    folder = _plant_dir_with(tmp_path, lambda t: t.replace("[official]", "colour = 3\n[official]"))
    env = dict(os.environ, ARB_PLANTS_DIR=str(folder))
    env.pop("ARB_GIPSA_DIR", None)
    r = subprocess.run([sys.executable, "-m", "benchmark", "run", "level1"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    from benchmark.plants.common import COMMON_KEYS

    assert r.stderr.strip().splitlines() == [
        f"error: {folder / SPEC.name}: field 'plant.colour': unknown key (allowed: "
        f"{', '.join(sorted(COMMON_KEYS))})"]


def test_same_seed_same_arrays(tmp_path):
    plant = load_plant(own_model=True)  # generated noise: the seed reaches it
    for out in ("a", "b"):
        run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path / out, progress=None,
                  config=RunConfig(seed=11))
    ids = TraceStore(tmp_path / "a" / "short").run_ids()
    assert len(ids) == 3 and ids == TraceStore(tmp_path / "b" / "short").run_ids()
    for rid in ids:
        a, b = (TraceStore(tmp_path / o / "short").read(rid).arrays for o in ("a", "b"))
        np.testing.assert_array_equal(a["y"], b["y"])
        np.testing.assert_array_equal(a["u"], b["u"])
    run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path / "c", progress=None,
              config=RunConfig(seed=12))
    a = TraceStore(tmp_path / "a" / "short").read(f"{plant.name}__short__step-70__baseline__s11").arrays
    c = TraceStore(tmp_path / "c" / "short").read(f"{plant.name}__short__step-70__baseline__s12").arrays
    assert not np.array_equal(a["y"], c["y"])  # the seed reaches the generated noise


# --- a sweep killed with SIGKILL at random moments resumes and completes exactly once ---------

KILL_SUITE = {
    "suite": {"name": "killme", "description": "kill test", "amplitude": 0.1, "duration": 9.0},
    "simple_step": {"t_on": 1.0, "t_off": 7.0, "tones_hz": [[f] for f in range(50, 98)]},
}


def test_killed_sweep_resumes(tmp_path):
    suite_file = tmp_path / "killme.toml"
    suite_file.write_text(tomli_w.dumps(KILL_SUITE))
    out = tmp_path / "out"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")  # pure Python: slow enough to be killed mid-sweep
    env.pop("ARB_GIPSA_DIR", None)
    cmd = [sys.executable, "-m", "benchmark", "run", str(suite_file), "--algorithm", "baseline",
           "--out", str(out)]
    rng = random.Random(1234)
    kills = 0
    for _ in range(4):
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(rng.uniform(1.0, 4.0))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait(timeout=60)
    assert kills >= 3, "the sweep finished before it could be killed; lengthen it"
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    frame = pd.read_csv(out / "killme" / "summary.csv")
    assert len(frame) == 48 and frame["test_id"].is_unique and (frame["error"].isna() | (frame["error"] == "")).all()
    store = TraceStore(out / "killme")
    ids = store.run_ids()
    assert len(ids) == 48, "every run has exactly one finished group in runs.h5"
    for test_id in frame["test_id"]:
        rec = store.read(f"gipsa-active-suspension__killme__{test_id}__baseline__s0")
        assert rec.arrays["y"].shape == (7200,) and np.isfinite(rec.arrays["y"]).all()
        assert rec.row["test_id"] == test_id and rec.attrs["finished"] == rec.attrs["spec_key"]
        json.loads((out / "killme" / "runs" / "baseline" / f"{test_id}.json").read_text())
    assert not list(out.rglob("*.tmp")), "temporary files left behind"


# --- property tests on scenarios ----------------------------------------------------------

freq = st.integers(min_value=40, max_value=120).map(float)


@st.composite
def suites(draw):
    n = draw(st.integers(1, 3))
    t_on = draw(st.sampled_from([0.5, 1.0, 2.0]))
    length = draw(st.sampled_from([5.0, 6.0]))
    tones = draw(st.lists(st.lists(freq, min_size=n, max_size=n), min_size=1, max_size=3, unique_by=tuple))
    seg = draw(st.sampled_from([1.0, 1.5]))
    seqs = {k: draw(st.lists(freq, min_size=n, max_size=n)) for k in ("seq1", "seq2", "seq3")}
    lo = draw(st.lists(st.integers(40, 80).map(float), min_size=n, max_size=n))
    return {
        "suite": {"name": "random", "description": "hypothesis", "amplitude": draw(st.sampled_from([0.05, 0.1])),
                  "duration": t_on + max(length, 5 * seg, 2 + 2 * 1.0 + 2 * 0.5) + 1.0},
        # GIPSA-like suites: the benchmark's PSD settings (tones may be closer than the
        # spacing spectral_defaults would resolve, e.g. chirps ending 1 Hz apart)
        "metrics": {"nfft": 512, "da_half_band_hz": 2.0},
        "simple_step": {"t_on": t_on, "t_off": t_on + length, "tones_hz": tones},
        "step_changes": {"t_on": t_on, "segment": seg, "order": ["seq1", "seq2", "seq1", "seq3", "seq1"],
                         "series": [dict(id="A", **seqs)]},
        "chirp": {"t_on": t_on, "t_sweep": t_on + 1.0, "sweep": 1.0, "hold": 0.5,
                  "bands_hz": [[f, f + 10.0] for f in lo]},
    }


@settings(max_examples=40, deadline=None)
@given(suites())
def test_scenario_roundtrip(data):
    import tomllib

    suite = Suite.from_data(data)
    again = Suite.from_data(tomllib.loads(tomli_w.dumps(suite.to_data())))
    assert again == suite and [t.test_id for t in again.tests] == [t.test_id for t in suite.tests]


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(suites())
def test_random_valid_scenarios_run(tmp_path, data):
    frame = run_suite(Suite.from_data(data), ["baseline"], plant=load_plant(), out=tmp_path, progress=None,
                      config=RunConfig(save_traces=False, resume=False))
    assert (frame["error"] == "").all() and np.allclose(frame["ga_db"], 0.0)


MUTATIONS = [
    (("suite", "duration"), -1.0, "suite.duration"),
    (("suite", "amplitude"), "loud", "suite.amplitude"),
    (("simple_step", "t_off"), 0.0, "simple_step.t_off"),
    (("simple_step", "tones_hz"), [[-5.0]], "simple_step.tones_hz[0][0]"),
    (("step_changes", "segment"), 0.0, "step_changes.segment"),
    (("step_changes", "segment"), 0.2, "step_changes.series[0].t_on"),
    (("step_changes", "order"), [], "step_changes.order"),
    (("chirp", "sweep"), -2.0, "chirp.sweep"),
    (("chirp", "bands_hz"), [[90.0, 50.0]], "chirp.bands_hz[0]"),
    (("chirp", "t_sweep"), 0.1, "chirp.t_sweep"),
    (("suite", "unknown_key"), 1, "suite.unknown_key"),
    (("suite", "duration"), 1.0, "t_on"),
]


@settings(max_examples=60, deadline=None)
@given(suites(), st.sampled_from(MUTATIONS))
def test_random_invalid_scenarios_name_the_field(data, mutation):
    (table, key), value, field = mutation
    data = json.loads(json.dumps(data))
    data[table][key] = value
    with pytest.raises(ConfigError) as info:
        Suite.from_data(data, origin="random.toml")
    message = str(info.value)
    assert message.startswith("random.toml: field '") and field in message and "\n" not in message


def test_test_that_cannot_be_prepared_is_an_error_row(tmp_path):
    """Tests longer than the recorded noise become error rows; the sweep completes."""
    plant = build(fake_official(tmp_path / "official"))   # its noise record: 80000 samples (100 s)
    data = short_suite().to_data()
    data = dict(data, suite=dict(data["suite"], duration=120.0),
                simple_step=dict(data["simple_step"], t_off=110.0))
    frame = run_suite(Suite.from_data(data), ["baseline"], plant=plant, out=tmp_path / "out", progress=None)
    assert len(frame) == 3 and len(pd.read_csv(tmp_path / "out" / "short" / "summary.csv")) == 3
    for error in frame["error"]:
        assert error.startswith("test not prepared: noise record 'bruitbench' holds 80000 samples, 96000 needed")
