"""Executors: chunking, the local pool and a real Dask cluster give the in-process rows, bit for bit."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.executors import InProcessExecutor, PoolExecutor, TaskQueue, make_executor
from benchmark.errors import UsageError
from benchmark.registry import load_plant
from benchmark.runner import RunConfig, run_suite

from helpers import short_suite

REPO = Path(__file__).resolve().parents[1]
TIMING = ["wall_s", "us_per_sample", "computed_at"]
ALGORITHMS = ["baseline", "afc"]
CONFIG = RunConfig(compiled=False)   # the interpreted kernels: no per-process compilation in a unit test


@pytest.fixture(scope="module")
def plant():
    return load_plant("gipsa-active-suspension", own_model=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, plant):
    """The rows computed in this process, in order (the executor every other one must match)."""
    out = tmp_path_factory.mktemp("inproc")
    frame = run_suite(short_suite(), ALGORITHMS, plant=plant, out=out, config=CONFIG, progress=None,
                      executor=InProcessExecutor())
    return frame, out


def _same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a.drop(columns=TIMING).reset_index(drop=True),
                                  b.drop(columns=TIMING).reset_index(drop=True), check_exact=True)


def _same_traces(folder_a: Path, folder_b: Path) -> None:
    import h5py

    with h5py.File(folder_a / "short" / "runs.h5") as fa, h5py.File(folder_b / "short" / "runs.h5") as fb:
        assert sorted(fa["runs"]) == sorted(fb["runs"]) and len(fa["runs"]) == 6
        for rid in fa["runs"]:
            for name in ("y", "u", "a"):
                assert np.array_equal(fa["runs"][rid][name][()], fb["runs"][rid][name][()]), (rid, name)


def _drain(queue: TaskQueue, seconds: dict) -> list[list]:
    """Every chunk the queue hands out, each reported done after its group's cost per task."""
    chunks = []
    while len(queue):
        chunk = queue.next_chunk()
        assert chunk and len({a for a, _ in chunk}) == 1   # one group per chunk
        queue.done(chunk, seconds[chunk[0][0]] * len(chunk))
        chunks.append(chunk)
    assert queue.next_chunk() == []
    return chunks


def test_task_queue_probes_each_group_then_costliest_first_single_tasks_at_the_end():
    # the 40-run bench workload: three cheap algorithms (20 ms a run) and one costly (120 ms)
    tasks = [(alg, t) for t in range(10) for alg in ("m", "d", "a", "y")]
    seconds = {"m": 0.02, "d": 0.02, "a": 0.02, "y": 0.12}
    chunks = _drain(TaskQueue(tasks, group=lambda x: x[0], workers=2, max_chunk=16, chunk_s=0.1), seconds)
    assert chunks[:4] == [[("m", 0)], [("d", 0)], [("a", 0)], [("y", 0)]]   # every group measured first
    assert chunks[4:13] == [[("y", t)] for t in range(1, 10)]               # then the costliest, one by one
    # then the cheap ones: 0.1 s / 20 ms = 5 a chunk, cut to remaining // (4 x 2 workers): 27 left -> 3, ...
    assert [(c[0][0], len(c)) for c in chunks[13:20]] == [("m", 3), ("m", 3), ("m", 2), ("m", 1), ("d", 2), ("d", 2),
                                                          ("d", 1)]
    assert [len(c) for c in chunks[20:]] == [1] * 13
    assert sorted(sum(chunks, [])) == sorted(tasks)                          # each task exactly once
    # chunks of about chunk_s seconds, bounded by max_chunk and by the tail rule (remaining / (4 workers))
    many = [("g", i) for i in range(1000)]
    sizes = [len(c) for c in _drain(TaskQueue(many, lambda x: x[0], workers=2, max_chunk=16, chunk_s=0.1),
                                     {"g": 0.004})]
    assert sizes[0] == 1 and sizes[1] == 16 and sizes[-8:] == [1] * 8 and sum(sizes) == 1000
    sizes = [len(c) for c in _drain(TaskQueue(many, lambda x: x[0], workers=2, max_chunk=8, chunk_s=0.1),
                                     {"g": 0.02})]
    assert sizes[1] == 5 and max(sizes) == 5   # 0.1 s / 20 ms
    # an unmeasured group counts as the costliest; a lost chunk goes back ahead of its group
    queue = TaskQueue([("a", 0), ("a", 1), ("b", 0), ("b", 1)], lambda x: x[0], workers=1, chunk_s=0.1)
    assert queue.unprobed() == 2 and not queue.measured()
    first, second = queue.next_chunk(), queue.next_chunk()
    assert (first, second) == ([("a", 0)], [("b", 0)]) and queue.cost("a") is None and queue.unprobed() == 0
    queue.done(first, 0.5)
    assert not queue.measured()   # b's first task is still out (Dask waits for it before the second wave)
    queue.done(second, 0.25)
    assert queue.measured() and queue.cost("a") == 0.5 and queue.next_chunk() == [("a", 1)]
    queue.put_back(second)
    assert queue.next_chunk() == [("b", 0)] and queue.next_chunk() == [("b", 1)] and len(queue) == 0



def test_make_executor_and_bad_worker_counts():
    assert isinstance(make_executor(1), InProcessExecutor)
    pool = make_executor(2)
    assert isinstance(pool, PoolExecutor) and pool.workers == 2
    pool.close()
    with pytest.raises(UsageError, match="--workers 0: expected a positive number"):
        make_executor(0)
    with pytest.raises(UsageError, match="--scheduler nowhere: expected tcp://HOST:PORT"):
        make_executor(scheduler="nowhere")


def test_pool_rows_identical_to_in_process(tmp_path, plant, reference):
    frame_ref, out_ref = reference
    pool = PoolExecutor(2, max_chunk=1)   # one run per chunk: the two workers share both algorithms
    lines: list[str] = []
    try:
        frame = run_suite(short_suite(), ALGORITHMS, plant=plant, out=tmp_path, config=CONFIG,
                          progress=lines.append, executor=pool)
    finally:
        pool.close()
    assert len(lines) == 6 and (frame["error"] == "").all()
    _same_rows(frame_ref, frame)
    _same_traces(out_ref, tmp_path)
    assert frame_ref.loc[frame_ref["algorithm"] == "afc", "ga_db"].min() > 5.0   # real runs (34 dB on the step)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "tests")]))
    return subprocess.Popen(cmd, stdout=log.open("w"), stderr=subprocess.STDOUT, env=env, cwd=REPO,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def test_dask_cluster_loses_a_worker_every_row_once_then_resumes(tmp_path, plant, reference):
    pytest.importorskip("distributed")
    from benchmark.executors import DaskExecutor

    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_start(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], tmp_path / "sched.log")]
    worker = [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
              "--no-dashboard", "--death-timeout", "30"]
    executor = None
    try:
        procs += [_start(worker + ["--name", f"w{i}"], tmp_path / f"w{i}.log") for i in (1, 2)]
        deadline = time.monotonic() + 40
        while True:   # the scheduler accepts connections a moment after it starts
            try:
                executor = DaskExecutor(address, max_chunk=1, timeout=5)
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        executor.client.wait_for_workers(2, timeout=40)
        killed = []

        def counter(done, total):
            if done == 2 and not killed:   # mid-sweep: worker 2 has runs queued or running
                os.killpg(procs[2].pid, signal.SIGKILL)
                killed.append(done)

        lines: list[str] = []
        frame = run_suite(short_suite(), ALGORITHMS, plant=plant, out=tmp_path / "out", config=CONFIG,
                          progress=lines.append, counter=counter, executor=executor)
        assert killed and procs[2].wait(timeout=10) is not None
        assert len(executor.client.scheduler_info()["workers"]) == 1   # the scheduler saw it go
        keys = list(zip(frame["algorithm_label"], frame["test_id"]))
        assert len(lines) == 6 and len(keys) == 6 == len(set(keys))   # every row arrived exactly once
        assert (frame["error"] == "").all()
        assert len(list((tmp_path / "out" / "short" / "runs").glob("*/*.json"))) == 6
        _same_rows(reference[0], frame)   # the rows of a Dask cluster are the in-process rows
        _same_traces(reference[1], tmp_path / "out")
        # resume: nothing is recomputed, the rows on disk are the same
        again: list[str] = []
        frame2 = run_suite(short_suite(), ALGORITHMS, plant=plant, out=tmp_path / "out", config=CONFIG,
                           progress=again.append, executor=executor)
        assert again == []
        pd.testing.assert_frame_equal(frame.reset_index(drop=True), frame2.reset_index(drop=True))
        row = json.loads((tmp_path / "out" / "short" / "runs" / "baseline" / "step-70.json").read_text())
        assert row["computed_at"] == frame.loc[(frame["algorithm"] == "baseline")
                                               & (frame["test_id"] == "step-70"), "computed_at"].iloc[0]
    finally:
        if executor is not None:
            executor.close()
        for proc in reversed(procs):
            _stop(proc)


def test_dask_local_cluster_rows_identical_and_stopped_on_close(tmp_path, plant, reference):
    """``--scheduler local``: a scheduler process and two worker processes of this machine."""
    pytest.importorskip("distributed")
    from benchmark.executors import DaskExecutor

    executor = DaskExecutor("local", 2)
    try:
        info = executor.client.scheduler_info()
        assert len(info["workers"]) == 2 and executor.workers == 2
        frame = run_suite(short_suite(), ALGORITHMS, plant=plant, out=tmp_path, config=CONFIG, progress=None,
                          executor=executor)
    finally:
        executor.close()
    _same_rows(reference[0], frame)
    assert executor.client.status in ("closed", "closing")


def _die_once(marker, task):
    """Kill the worker process on the first call that finds no marker file (tests only)."""
    if task == 3 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return task * 10


def _die_always(marker, task):
    if task == 3:
        os._exit(1)
    return task * 10


def test_pool_retries_the_chunks_of_a_dead_worker_once(tmp_path):
    pool = PoolExecutor(2, max_chunk=1)
    try:
        done = list(pool.run(_die_once, str(tmp_path / "marker"), list(range(6))))
        assert sorted(d.task for d in done) == list(range(6)) and all(d.error == "" for d in done)
        assert sorted(d.result for d in done) == [0, 10, 20, 30, 40, 50] and (tmp_path / "marker").exists()
        done = list(pool.run(_die_always, None, list(range(6))))
        assert sorted(d.task for d in done) == list(range(6))   # every task reported once
        lost = [d for d in done if d.error]
        assert [d.task for d in lost if d.task == 3] == [3] and all("worker process lost" in d.error for d in lost)
    finally:
        pool.close()


def test_cli_scheduler_local_gives_the_in_process_rows(tmp_path, capsys):
    pytest.importorskip("distributed")
    from benchmark.cli import main

    common = ["run", "level1", "--algorithm", "baseline", "--algorithm", "afc", "--test", "step-70", "--test",
              "change-B", "--interpreted", "--no-traces", "--own-model", "-q"]
    assert main(common + ["--workers", "1", "--out", str(tmp_path / "one")]) == 0
    assert main(common + ["--scheduler", "local", "--workers", "2", "--out", str(tmp_path / "dask")]) == 0
    capsys.readouterr()
    a = pd.read_csv(tmp_path / "one" / "level1" / "summary.csv")
    b = pd.read_csv(tmp_path / "dask" / "level1" / "summary.csv")
    assert len(a) == 4 and a["ga_db"].max() > 20.0
    _same_rows(a, b)
