"""The HDF5 trace store: layout, crash safety (SIGKILL mid-write), concurrency, damage, progress bar."""
import io
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from benchmark import __version__
from benchmark.registry import load_plant
from benchmark.runner import RunConfig, run_suite
from benchmark.store import (LAYOUT_VERSION, StoreBusyError, StoreError, TraceStore, find_run, run_id,
                             sweep_lock)

from helpers import short_suite

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    out = tmp_path_factory.mktemp("store")
    plant = load_plant()
    frame = run_suite(short_suite(), ["baseline"], plant=plant, out=out, progress=None)
    return out, plant, frame


def test_layout(stored):
    out, plant, frame = stored
    rid = run_id(plant.name, "short", "step-70", "baseline", 0)
    assert rid == "gipsa-active-suspension__short__step-70__baseline__s0"
    row = json.loads((out / "short" / "runs" / "baseline" / "step-70.json").read_text())
    with h5py.File(out / "short" / "runs.h5", "r") as fh:
        assert fh.attrs["layout_version"] == LAYOUT_VERSION and fh.attrs["suite"] == "short"
        assert sorted(fh["runs"]) == sorted(run_id(plant.name, "short", t, "baseline", 0) for t in frame["test_id"])
        g = fh["runs"][rid]
        assert g["y"].shape == g["u"].shape == g["a"].shape == g["t"].shape == (7200,)
        np.testing.assert_allclose(g["t"][()], np.arange(7200) / 800.0)
        # the open loop and the disturbance are stored once per test and hard-linked from the run
        assert g["y_ol"].id == fh["tests/step-70/y_ol"].id and g["disturbance"].id == fh["tests/step-70/disturbance"].id
        assert np.max(np.abs(fh["tests/step-70/disturbance"][5000:5600])) == pytest.approx(0.1, rel=1e-3)
        assert all(g[k].fletcher32 for k in ("y", "u", "a", "t"))
        assert g["t"].compression == "gzip" and g["a"].compression == "gzip"   # a == 0 for the baseline
        spec = json.loads(g.attrs["spec"])
        assert spec["test"] == "step-70" and spec["seed"] == 0 and spec["plant"]["plant"] == plant.name
        assert spec["test_definition"]["segments"][0]["f_start"] == [70.0] and spec["t_off"] == 7.0
        metrics = json.loads(g.attrs["row"])
        assert metrics["ga_db"] == pytest.approx(0.0, abs=1e-12) and metrics["ga_noise_only_db"] > 20
        assert g.attrs["arb_bench_version"] == __version__ and g.attrs["seed"] == 0
        assert g.attrs["plant_model"] == plant.model_source and g.attrs["fs"] == 800.0
        assert len(g.attrs["git_commit"]) >= 7
        assert g.attrs["finished"] == g.attrs["spec_key"] == row["spec_key"]
        pk = g.attrs["plant_key"]
        f = fh[f"plants/{pk}/f_hz"][()]
        assert f[0] == 0.0 and f[-1] == 400.0 and fh[f"plants/{pk}/nominal_re"].shape == f.shape


def test_read_back_and_find(stored):
    out, plant, frame = stored
    store, rid = find_run(out, "step-70__baseline")
    rec = store.read(rid)
    assert rec.fs == 800.0 and rec.row["test_id"] == "step-70"
    np.testing.assert_array_equal(rec.arrays["y"], rec.arrays["y_ol"])   # baseline = open loop
    with pytest.raises(StoreError, match="3 stored runs match 'baseline'"):
        find_run(out, "baseline")
    with pytest.raises(StoreError, match="no stored run matches 'nothing'"):
        find_run(out, "nothing")
    with pytest.raises(StoreError, match="no finished run 'x'"):
        store.read("x")


def test_damaged_dataset_is_detected(tmp_path, stored):
    """A flipped byte inside a trace fails its Fletcher-32 check: a one-line StoreError, not garbage."""
    out, plant, _ = stored
    folder = tmp_path / "short"
    folder.mkdir()
    data = (out / "short" / "runs.h5").read_bytes()
    (folder / "runs.h5").write_bytes(data)
    rid = run_id(plant.name, "short", "change-A", "baseline", 0)
    with h5py.File(folder / "runs.h5", "r") as fh:
        ds = fh[f"runs/{rid}/y"]
        offset = ds.id.get_chunk_info(0).byte_offset
    raw = bytearray(data)
    raw[offset + 100] ^= 0xFF
    (folder / "runs.h5").write_bytes(bytes(raw))
    with pytest.raises(StoreError, match=f"run '{rid}' is damaged"):
        TraceStore(folder).read(rid)


_WRITER = textwrap.dedent("""
    import sys, numpy as np
    from benchmark.store import TraceStore
    st = TraceStore(sys.argv[1])
    n = 200_000
    for i in range(int(sys.argv[2]), 10_000):
        test = {"test_id": f"t{i % 3}", "data_key": "k", "fs": 1000.0, "y_ol": np.full(n, 1.0),
                "y_noise": np.zeros(n), "disturbance": np.ones(n)}
        arrays = {k: np.random.default_rng(i).standard_normal(n) + i for k in ("y", "u", "a")}
        st.write_run(f"run{i:05d}", key=f"key{i}", arrays=arrays, info={"log": np.arange(n) % 7},
                     attrs={"spec": {"i": i}, "row": {"i": i}}, test=test)
        print(i, flush=True)
""")


def test_writer_killed_mid_write_never_leaves_a_false_finished_run(tmp_path):
    """SIGKILL a writer at random moments: every group marked finished reads back exactly; a
    damaged file is moved aside with a notice; a restarted writer goes on."""
    folder = tmp_path / "s"
    rng = random.Random(7)
    notices, kills, start = [], 0, 0
    for _ in range(5):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(folder), str(start)], cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        time.sleep(rng.uniform(0.7, 1.6))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait(timeout=30)
        printed = [int(x) for x in proc.stdout.read().split()]
        start = (printed[-1] + 1 if printed else start)
        store = TraceStore(folder, notice=notices.append)
        finished = store.finished()
        for name, key in finished.items():
            i = int(name[3:])
            assert key == f"key{i}"
            rec = store.read(name)
            np.testing.assert_array_equal(rec.arrays["y"], np.random.default_rng(i).standard_normal(200_000) + i)
            assert rec.spec == {"i": i} and rec.arrays["y_ol"][0] == 1.0
        for i in printed:    # a run whose write returned is finished, unless the file was moved aside since
            assert f"run{i:05d}" in finished or notices
    assert kills >= 4
    assert all("moved aside to runs.h5.corrupt-" in n for n in notices)


def test_second_sweep_into_the_same_folder_is_refused(tmp_path):
    plant = load_plant()
    (tmp_path / "short").mkdir()
    with sweep_lock(tmp_path / "short"):
        with pytest.raises(StoreBusyError, match=rf"{tmp_path / 'short'}: another run is writing into this results "
                                                 rf"folder \(pid {os.getpid()}\); wait for it"):
            run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None)
    frame = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None,
                      config=RunConfig(save_traces=False))   # released: runs
    assert len(frame) == 3


def test_cli_refuses_a_concurrent_sweep_in_one_line(tmp_path):
    hold = subprocess.Popen([sys.executable, "-c", "import sys, time; from benchmark.store import sweep_lock\n"
                             "with sweep_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)",
                             str(tmp_path / "level1")], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        (tmp_path / "level1").mkdir(exist_ok=True)
        assert hold.stdout.readline().strip() == "held"
        env = dict(os.environ)
        env.pop("ARB_GIPSA_DIR", None)
        r = subprocess.run([sys.executable, "-m", "benchmark", "run", "level1", "--algorithm", "baseline",
                            "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True, env=env, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert r.stderr.strip().splitlines() == [
            f"error: {tmp_path / 'level1'}: another run is writing into this results folder (pid {hold.pid}); "
            "wait for it to finish or use --out elsewhere"]
    finally:
        hold.kill()
        hold.wait()


def test_concurrent_writers_serialise(tmp_path):
    """Two processes writing runs into one store at once: every run of both is there, intact."""
    folder = tmp_path / "c"
    code = textwrap.dedent("""
        import sys, numpy as np
        from benchmark.store import TraceStore
        st, who = TraceStore(sys.argv[1]), sys.argv[2]
        for i in range(12):
            n = 50_000
            test = {"test_id": "t", "data_key": "k", "fs": 100.0, "y_ol": np.zeros(n), "y_noise": np.zeros(n),
                    "disturbance": np.zeros(n)}
            st.write_run(f"{who}{i}", key=f"{who}{i}", arrays={k: np.full(n, float(i)) for k in ("y", "u", "a")},
                         info={}, attrs={"spec": {}, "row": {}}, test=test)
    """)
    procs = [subprocess.Popen([sys.executable, "-c", code, str(folder), who], cwd=REPO) for who in ("a", "b")]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    store = TraceStore(folder)
    assert sorted(store.finished()) == sorted([f"a{i}" for i in range(12)] + [f"b{i}" for i in range(12)])
    assert store.read("b7").arrays["y"][123] == 7.0


def test_progress_bar_counts_runs():
    from benchmark.cli import progress_bar

    assert progress_bar("level1", enabled=False) is None
    stream = io.StringIO()
    bar = progress_bar("scenarios/level1.toml", enabled=True, stream=stream)
    for done in (0, 1, 4):
        bar(done, 4)
    bar.close()
    text = stream.getvalue()
    assert "level1" in text and "4/4" in text and "run" in text


def test_no_progress_bar_when_not_a_terminal(tmp_path):
    env = dict(os.environ)
    env.pop("ARB_GIPSA_DIR", None)
    r = subprocess.run([sys.executable, "-m", "benchmark", "run", str(REPO / "scenarios" / "level1.toml"),
                        "--algorithm", "baseline", "--test", "step-70", "--no-traces", "--out", str(tmp_path)],
                       cwd=REPO, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "run/s" not in r.stderr and "1/1" not in r.stderr and "%|" not in r.stderr
