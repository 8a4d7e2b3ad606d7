"""Speed benchmarks: ``python -m benchmark.perf`` (``make bench``).

Writes ``<out>/bench.json`` and ``<out>/bench.md`` with, for every plant and algorithm:
simulated samples per second of the compiled closed loop, real-time factor, mean
microseconds per sample, compile time, peak traced memory, and, on the same closed loop
over a short horizon, the speed-up against (a) the same code interpreted (numba's JIT
disabled, in a subprocess) and (b) python-control's ``input_output_response`` with the
algorithm wrapped as a ``NonlinearIOSystem``. It also measures how the cost grows with
the number of tones (1, 2, 3), the full HDD algorithm of Shahsavari, Pan & Horowitz
(``afc-unknown-plant``: 58 compensated harmonics, 174 modelled, online identification) on
``hdd-vcm`` with the RRO of suite ``hdd`` (target: >= 20x real time, 835 k samples/s), the cost
of its harmonic recursion against the number of harmonics (1 ... 174, all compensated and
modelled) and the wall time of the three level runs. The scale-out section runs one
40-run workload in this process, on a local pool and on a Dask ``LocalCluster`` (throughput
ratios measured in the same run), counts the kernels each pool worker compiled, and times the
1000-run level-1 robustness study on the pool.

Figures are measurements on the machine that runs the benchmark; nothing here is asserted.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numba
import numpy as np

from .errors import NotApplicableError
from .plant import Plant
from .registry import algorithm_class, algorithm_names, load_plant, plant_names
from .results import atomic_write_text, write_json
from .runner import AlgorithmChoice, effective_params
from .scenarios import disturbance, input_disturbance, load_suite, suite_names
from .simulate import LoopInputs, loop_inputs, simulate

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------------------------
# inputs
def level_input(plant: Plant, level: int, seconds: float | None = None):
    """External output of the first simple-step test of ``level`` (optionally truncated)."""
    return suite_input(plant, load_suite(f"level{level}"), seconds)


def suite_input(plant: Plant, suite, seconds: float | None = None):
    """Exogenous inputs (:class:`LoopInputs`) of the first simple-step (else first) test of ``suite``."""
    test = next((t for t in suite.tests if t.kind == "simple_step"), suite.tests[0])
    p, _ = disturbance(test, plant.fs)
    inputs = loop_inputs(plant, p, plant.noise.sample(p.size, 0, test.test_id), input_disturbance(test, plant.fs))
    if inputs.d_in is None:
        y = inputs.y_ext
        return suite, (y if seconds is None else y[: int(seconds * plant.fs)])
    n = inputs.y_ext.size if seconds is None else int(seconds * plant.fs)
    return suite, LoopInputs(inputs.y_ext[:n], inputs.d_in[:n])


def plant_suites(plant: Plant) -> list:
    """The suites written for ``plant`` (``[suite].plant``), by name: what its speed is measured on."""
    out = []
    for name in suite_names():
        suite = load_suite(name)
        if suite.plant == plant.name:
            out.append(suite)
    return out


def _length(inputs) -> int:
    return inputs.y_ext.size if isinstance(inputs, LoopInputs) else inputs.size


def _head(inputs, n: int):
    return LoopInputs(inputs.y_ext[:n], inputs.d_in[:n]) if isinstance(inputs, LoopInputs) else inputs[:n]


def make(name: str, suite, **params):
    """Algorithm with the suite's defaults (e.g. the number of tones) and overrides."""
    choice = AlgorithmChoice(name, params)
    return algorithm_class(name)(**effective_params(suite, choice))


# ------------------------------------------------------------------------------------------
# compiled closed loop
def _refusal(plant: Plant, algorithm_factory, y_ext) -> str:
    """The reason an algorithm gives for not running on ``plant`` (``NotApplicableError``), or ``""``."""
    try:
        simulate(plant, algorithm_factory(), _head(y_ext, 16))
    except NotApplicableError as exc:
        return str(exc)
    return ""


def time_compiled(plant: Plant, algorithm_factory, y_ext: np.ndarray, repeats: int = 3) -> dict:
    """Compile time, best-of-``repeats`` wall time and traced peak memory of a closed loop."""
    t0 = time.perf_counter()
    simulate(plant, algorithm_factory(), _head(y_ext, 16))
    compile_s = time.perf_counter() - t0
    walls = []
    for _ in range(repeats):
        result = simulate(plant, algorithm_factory(), y_ext, raise_on_divergence=False)
        walls.append(result.wall_s)
    tracemalloc.start()
    simulate(plant, algorithm_factory(), y_ext, raise_on_divergence=False)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    wall = min(walls)
    sps = _length(y_ext) / wall
    return {"samples": int(_length(y_ext)), "compile_s": compile_s, "wall_s": wall, "samples_per_s": sps,
            "us_per_sample": 1e6 / sps, "real_time_factor": sps / plant.fs,
            "peak_traced_mb": peak / 2**20, "diverged_at": int(result.diverged_at), "y": result.y}


# ------------------------------------------------------------------------------------------
# python-control reference: the same loop, the algorithm as a NonlinearIOSystem
def python_control_loop(plant: Plant, algorithm_factory, y_ext: np.ndarray) -> dict:
    """Simulate the closed loop with ``control.input_output_response``.

    The secondary path is a discrete state-space system; the algorithm is an
    ``nlsys`` whose state is its flattened state arrays, and whose update and output
    functions run the same (compiled) step function on a copy of that state, so
    python-control's repeated output evaluations stay pure.
    """
    import control as ct

    if isinstance(y_ext, LoopInputs):
        raise NotImplementedError("the python-control reference loop has no input disturbance")
    algo = algorithm_factory()
    algo.reset(plant.loop_context(y_ext.size, 0))
    step_fn, state = algo.kernel()
    shapes = [s.shape for s in state]
    sizes = [s.size for s in state]
    offsets = np.cumsum([0] + sizes)
    dtypes = [s.dtype for s in state]
    lim = plant.input_limit

    def unpack(x):
        arrays = tuple(np.array(x[offsets[i]:offsets[i + 1]], dtype=dtypes[i]).reshape(shapes[i])
                       for i in range(len(state)))
        return type(state)(*arrays) if hasattr(state, "_fields") else arrays   # named-tuple states

    def pack(st):
        return np.concatenate([s.ravel().astype(float) for s in st]) if st else np.zeros(0)

    # algorithm state + the previous applied control
    def updfcn(t, x, u, params):
        st = unpack(x[:-1])
        a = step_fn(st, int(round(t * plant.fs)), float(u[0]), float(x[-1]))
        return np.concatenate([pack(st), [min(max(a, -lim), lim)]])

    def outfcn(t, x, u, params):
        st = unpack(x[:-1])
        return np.array([min(max(step_fn(st, int(round(t * plant.fs)), float(u[0]), float(x[-1])), -lim), lim)])

    dt = 1.0 / plant.fs
    x0 = np.concatenate([pack(state), [0.0]])
    alg_sys = ct.nlsys(updfcn, outfcn, inputs=["y"], outputs=["u"], states=x0.size, dt=dt, name="alg")
    g = plant.secondary
    g_sys = ct.ss(ct.tf(np.concatenate([g.b, np.zeros(max(0, g.a.size - g.b.size))]),
                        np.concatenate([g.a, np.zeros(max(0, g.b.size - g.a.size))]), dt),
                  inputs=["u"], outputs=["yg"], name="G")
    summing = ct.summing_junction(inputs=["yg", "yext"], output="y", dt=dt, name="sum")
    loop = ct.interconnect([g_sys, alg_sys, summing], inputs=["yext"], outputs=["y"], dt=dt)
    t = np.arange(y_ext.size) * dt
    t0 = time.perf_counter()
    # interconnected state: the subsystems' states in list order (G, then the algorithm)
    resp = ct.input_output_response(loop, t, y_ext, X0=np.concatenate([np.zeros(g_sys.nstates), x0]))
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "us_per_sample": 1e6 * wall / y_ext.size, "y": np.asarray(resp.outputs).ravel()}


def interpreted_us_per_sample(algorithm: str, suite: str, samples: int, plant_data: str | None,
                              plant: str = "gipsa-active-suspension") -> float:
    """Run the same loop with numba's JIT disabled in a subprocess; mean us per sample."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    if plant_data:
        env["ARB_GIPSA_DIR"] = plant_data
    out = subprocess.run([sys.executable, "-m", "benchmark.perf", "--worker-interpreted", algorithm,
                          "--suite", suite, "--plant", plant, "--samples", str(samples)], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=1800)
    if out.returncode:
        raise RuntimeError(out.stderr.strip().splitlines()[-1] if out.stderr else "worker failed")
    return float(json.loads(out.stdout.strip().splitlines()[-1])["us_per_sample"])


# ------------------------------------------------------------------------------------------
# the HDD study's algorithm on its plant
HDD_TARGET_SAMPLES_PER_S = 835_200.0
"""20x real time at 41.76 kHz (issue 11)."""


def hdd_rows(report: dict, seconds: float = 1.0) -> None:
    """The full 58-harmonic ``afc-unknown-plant`` (suite ``hdd``, test ``rro58``, 14 s) and its cost
    against the number of harmonics (1 s of the same input per count) into ``report``."""
    plant = load_plant("hdd-vcm")
    suite = load_suite("hdd")
    test = suite.test("rro58")
    p, _ = disturbance(test, plant.fs)
    inputs = loop_inputs(plant, p, np.zeros(p.size), input_disturbance(test, plant.fs))
    r = time_compiled(plant, lambda: make("afc-unknown-plant", suite), inputs, repeats=5)   # best of 5: a shared machine
    r.pop("y")
    report["hdd_full"] = {"plant": "hdd-vcm", "suite": "hdd", "test": "rro58", "compensated": 58, "modelled": 174,
                          "target_samples_per_s": HDD_TARGET_SAMPLES_PER_S,
                          "meets_target": bool(r["samples_per_s"] >= HDD_TARGET_SAMPLES_PER_S), **r}
    print(f"hdd-vcm afc-unknown-plant, 58 harmonics with identification: {r['samples_per_s']:,.0f} samples/s "
          f"(x{r['real_time_factor']:.1f} real time; target {HDD_TARGET_SAMPLES_PER_S:,.0f})", flush=True)
    short = _head(inputs, int(seconds * plant.fs))
    for h in (1, 2, 4, 8, 16, 29, 58, 116, 174):
        row = {"harmonics": h, "adapted_parameters": 4 * h, "fs_hz": plant.fs}
        for model in ("compensated", "all"):
            params = {"fundamental_hz": 120.0, "n_harmonics": h, "model_harmonics": model}
            t = time_compiled(plant, lambda: make("afc-unknown-plant", suite, **params), short)
            key = "" if model == "compensated" else "model_all_"
            row.update({f"{key}samples_per_s": t["samples_per_s"], f"{key}us_per_sample": t["us_per_sample"],
                        f"{key}real_time_factor": t["real_time_factor"]})
        report["harmonics"].append(row)
        print(f"harmonics {h:3d}: {row['samples_per_s']:,.0f} samples/s (x{row['real_time_factor']:.1f} real "
              f"time); theta_M over all 174: {row['model_all_samples_per_s']:,.0f}", flush=True)


# ------------------------------------------------------------------------------------------
def level_run_wall(out_dir: Path) -> dict:
    """Wall time of ``python -m benchmark run level1/2/3`` (every algorithm), in subprocesses."""
    walls = {}
    for level in (1, 2, 3):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "benchmark", "run", f"level{level}", "--fresh",
                            "--no-traces", "--out", str(out_dir)], cwd=REPO, capture_output=True,
                           text=True, timeout=3600)
        walls[f"level{level}"] = time.perf_counter() - t0
        if r.returncode:
            walls[f"level{level}_error"] = r.stderr.strip()[-300:]
    walls["total"] = sum(v for k, v in walls.items() if k.startswith("level") and not k.endswith("error"))
    return walls


# ------------------------------------------------------------------------------------------
# scale-out: local pool, Dask, a 1000-run robustness study
SCALEOUT_ALGORITHMS = ("anbdo-multiq", "anbdo-directq", "afc", "yk-fir")
"""The 40-run workload: these algorithms on the 10 simple-step tests of level 1."""


def _probe_task(context, task):
    """A run, with the number of closed-loop kernels this worker process has compiled so far."""
    from .runner import execute_task
    from .simulate import closed_loop_kernel

    outcome = execute_task(context, task)
    return {"wall_s": outcome.row.get("wall_s", float("nan")), "error": outcome.row.get("error", ""),
            "label": task.choice.label, "compiled_kernels": len(closed_loop_kernel.signatures), "pid": os.getpid()}


def _timed_sweep(suite, choices, tests, plant, executor, folder: Path) -> float:
    """Wall time of one fresh sweep (no traces) through ``executor``."""
    from .runner import RunConfig, run_suite

    t0 = time.perf_counter()
    frame = run_suite(suite, choices, plant=plant, out=folder, tests=tests, progress=None, executor=executor,
                      config=RunConfig(save_traces=False, resume=False))
    wall = time.perf_counter() - t0
    failed = frame["error"].astype(str).str.len().gt(0).sum()
    if failed:
        raise RuntimeError(f"{failed} failed runs in the scale-out workload")
    return wall


def scaleout(plant_data: str | None = None, workers: int = 2, repeats: int = 7, study_runs: bool = True) -> dict:
    """Throughput of the executors on the same 40-run workload, compilations per worker, and the
    wall time of the 1000-run level-1 robustness study (pool of ``workers``).

    Every executor is warmed by one sweep first (its workers compile each kernel once), then
    the best of ``repeats`` fresh sweeps (interleaved over the executors) is kept. The cold
    figures (first sweep, compilation included) are reported too.
    """
    from .executors import DaskExecutor, InProcessExecutor, PoolExecutor
    from .robustness import load_study, run_study
    from .runner import RunConfig, RunContext, RunTask, task_group

    plant = load_plant("gipsa-active-suspension", plant_data)
    suite = load_suite("level1")
    tests = [t.test_id for t in suite.tests if t.kind == "simple_step"]
    choices = [AlgorithmChoice(a) for a in SCALEOUT_ALGORITHMS if a in algorithm_names()]
    out: dict = {"workers": workers, "runs": len(tests) * len(choices), "algorithms": [c.name for c in choices],
                 "load_average_before": list(os.getloadavg())}
    with tempfile.TemporaryDirectory() as tmp:
        def measure(executors: dict, cold: dict) -> dict:
            """Best of ``repeats`` warm sweeps per executor, interleaved (a burst of the machine's
            other load hits all alike); the first sweep of a new executor is its cold figure."""
            for name, ex in executors.items():
                if name in cold:
                    continue
                cold[name] = _timed_sweep(suite, choices, tests, plant, ex, Path(tmp) / name)
                if hasattr(ex, "max_chunk"):   # warm every worker with every kernel (one run per chunk)
                    chunk, ex.max_chunk = ex.max_chunk, 1
                    _timed_sweep(suite, choices, tests, plant, ex, Path(tmp) / name)
                    ex.max_chunk = chunk
            warm: dict[str, list[float]] = {name: [] for name in executors}
            for _ in range(repeats):
                for name, ex in executors.items():
                    warm[name].append(_timed_sweep(suite, choices, tests, plant, ex, Path(tmp) / name))
            return warm

        def record(name: str, walls: list[float], cold_s: float, key: str | None = None) -> None:
            best = min(walls)
            out[key or name] = {"cold_wall_s": cold_s, "warm_wall_s": best, "warm_walls_s": walls,
                                "runs_per_s": out["runs"] / best}
            print(f"scale-out {key or name}: {out['runs']} runs in {best:.2f} s warm (best of {repeats}; "
                  f"{cold_s:.1f} s cold)", flush=True)

        # pool against one process, with no Dask cluster alive (its processes would share the cores);
        # then Dask against the pool, both with the cluster alive
        executors: dict = {"in-process": InProcessExecutor(), "pool": PoolExecutor(workers)}
        cold: dict[str, float] = {}
        try:
            warm = measure(executors, cold)
            for name in executors:
                record(name, warm[name], cold[name])
            try:
                executors["dask-local"] = DaskExecutor("local", workers)
            except Exception as exc:  # noqa: BLE001 - reported, the other rows still measured
                out["dask_error"] = f"{type(exc).__name__}: {exc}"
            if "dask-local" in executors:
                pair = {"pool": executors["pool"], "dask-local": executors["dask-local"]}
                warm = measure(pair, cold)
                record("dask-local", warm["dask-local"], cold["dask-local"])
                record("pool", warm["pool"], cold["pool"], key="pool_beside_dask")
                executors.pop("dask-local").close()
            # compilations per worker: a fresh pool, 2 x 40 runs, the kernels each worker compiled
            pool = PoolExecutor(workers)
            try:
                context = RunContext(suite, plant, RunConfig(save_traces=False))
                tasks = [RunTask(i, t, c, seed, traces=False) for i, (seed, c, t) in
                         enumerate((s, c, t) for s in (0, 1) for c in choices for t in tests)]
                probe = importlib.import_module("benchmark.perf")._probe_task   # by name, also under -m
                probes = [d.result for d in pool.run(probe, context, tasks, group=task_group)]
            finally:
                pool.close()
            per_worker: dict = {}
            for p in probes:
                w = per_worker.setdefault(p["pid"], {"runs": 0, "labels": set(), "compiled_kernels": 0, "walls": {}})
                w["runs"] += 1
                w["labels"].add(p["label"])
                w["compiled_kernels"] = max(w["compiled_kernels"], p["compiled_kernels"])
                w["walls"].setdefault(p["label"], []).append(p["wall_s"])
            first = [ws[0] for w in per_worker.values() for ws in w["walls"].values()]
            later = [v for w in per_worker.values() for ws in w["walls"].values() for v in ws[1:]]
            out["compilation"] = {
                "runs": len(probes),
                "workers": [{"runs": w["runs"], "algorithms": len(w["labels"]), "compiled_kernels": w["compiled_kernels"]}
                            for w in per_worker.values()],
                "first_run_per_worker_and_algorithm_s": float(np.median(first)) if first else float("nan"),
                "later_runs_s": float(np.median(later)) if later else float("nan")}
        finally:
            for ex in executors.values():
                ex.close()
        if "pool" in out:
            out["pool_speedup"] = out["in-process"]["warm_wall_s"] / out["pool"]["warm_wall_s"]
            out["pool_speedup_cold"] = out["in-process"]["cold_wall_s"] / out["pool"]["cold_wall_s"]
        if "dask-local" in out:
            out["dask_overhead_pct"] = 100.0 * (out["dask-local"]["warm_wall_s"]
                                                / out["pool_beside_dask"]["warm_wall_s"] - 1.0)
        if study_runs:
            study = load_study("robustness_level1")
            pool = PoolExecutor(workers)
            try:
                t0 = time.perf_counter()
                frame, _ = run_study(study, out=Path(tmp) / "study", plant_data=plant_data, executor=pool)
                out["robustness_level1"] = {"runs": len(frame), "wall_s": time.perf_counter() - t0,
                                            "failed": int(frame["error"].astype(str).str.len().gt(0).sum())}
            finally:
                pool.close()
            print(f"scale-out robustness_level1: {out['robustness_level1']}", flush=True)
    out["load_average_after"] = list(os.getloadavg())
    return out


def scaleout_markdown(r: dict) -> list[str]:
    """The scale-out section of ``bench.md``."""
    def f(v, d=2):
        return "-" if v is None else f"{v:,.{d}f}"
    lines = ["", f"## Scale-out ({r['runs']} runs: {', '.join(r['algorithms'])} on the level-1 simple steps; "
             f"{r['workers']} workers)", "",
             "| executor | warm wall (s) | runs/s | cold wall (s, compilation included) |", "|---|---|---|---|"]
    labels = {"in-process": "in-process", "pool": "pool", "pool_beside_dask": "pool, Dask cluster alive",
              "dask-local": "dask-local"}
    for name, label in labels.items():
        if name in r:
            lines.append(f"| {label} | {f(r[name]['warm_wall_s'])} | {f(r[name]['runs_per_s'], 1)} | "
                         f"{f(r[name]['cold_wall_s'])} |")
    lines += ["", f"Pool / single worker: x{f(r.get('pool_speedup'))} warm (target >= 1.7), "
              f"x{f(r.get('pool_speedup_cold'))} cold, measured with no Dask cluster alive; Dask over the pool: "
              f"{f(r.get('dask_overhead_pct'), 1)} % (target <= 20 %), both measured with the cluster alive "
              "(its idle processes share the two cores)."]
    if "dask_error" in r:
        lines.append(f"Dask not measured: {r['dask_error']}")
    c = r.get("compilation")
    if c:
        lines += [f"Compilations: {c['runs']} runs on a second pool of the process (its workers fork from the fork server "
                  f"the first pool warmed); per worker (runs, algorithms, closed-loop kernels in the worker): {', '.join(str((w['runs'], w['algorithms'], w['compiled_kernels'])) for w in c['workers'])}; "
                  f"a worker's first run of an algorithm {f(c['first_run_per_worker_and_algorithm_s'])} s (median), "
                  f"every later run {f(c['later_runs_s'], 3)} s."]
    if "robustness_level1" in r:
        s = r["robustness_level1"]
        lines.append(f"Robustness study robustness_level1: {s['runs']} runs in {f(s['wall_s'], 1)} s "
                     f"({s['failed']} failed; target <= 180 s).")
    lines.append(f"Load average (1, 5, 15 min) before {r['load_average_before']}, after {r['load_average_after']}: "
                 "the machine is shared, the ratios move with the other load.")
    return lines


def run(out: Path, short_s: float = 1.0, plant_data: str | None = None, skip_suites: bool = False,
        skip_interpreted: bool = False, scaleout_only: bool = False, skip_scaleout: bool = False) -> dict:
    """Run every benchmark and write ``bench.json`` and ``bench.md`` to ``out``."""
    if scaleout_only:
        report = {"machine": {"python": platform.python_version(), "cpu_count": os.cpu_count()},
                  "scaleout": scaleout(plant_data)}
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "bench.json", report)
        atomic_write_text(out / "bench.md", "\n".join(["# arb-bench scale-out", ""]
                                                      + scaleout_markdown(report["scaleout"])) + "\n")
        return report
    report: dict = {"machine": {"python": platform.python_version(), "numpy": np.__version__,
                                "numba": numba.__version__, "cpu_count": os.cpu_count(),
                                "platform": platform.platform()},
                    "closed_loop": [], "tones": [], "harmonics": []}
    report["plants_without_suite"] = []
    for plant_name in plant_names():
        plant = load_plant(plant_name, plant_data)
        suites = plant_suites(plant)
        if not suites:   # nothing to measure it on (e.g. the test stage)
            report["plants_without_suite"].append(plant_name)
            continue
        for name in algorithm_names():
            suite = suites[-1] if name != "baseline" else suites[0]   # GIPSA: level 3 (level 1 for baseline)
            suite, y_ext = suite_input(plant, suite)
            factory = lambda: make(name, suite)  # noqa: E731
            refused = _refusal(plant, factory, y_ext)
            if refused and suite is not suites[0]:   # e.g. a one-tone entry: time it on the first suite
                suite, y_ext = suite_input(plant, suites[0])
                refused = _refusal(plant, factory, y_ext)
            row = {"plant": plant_name, "plant_model": plant.model_source, "algorithm": name,
                   "level": suite.name, "fs_hz": plant.fs}
            if refused:   # the algorithm declares it cannot run on this plant: say so, time the rest
                row["not_applicable"] = refused
                report["closed_loop"].append(row)
                print(f"closed loop {plant_name} {name}: not applicable ({refused})", flush=True)
                continue
            full = time_compiled(plant, factory, y_ext)
            full.pop("y")
            row.update(full)
            short = _head(y_ext, int(short_s * plant.fs))
            short_c = time_compiled(plant, factory, short)
            row["short_samples"] = int(_length(short))
            row["short_us_per_sample"] = short_c["us_per_sample"]
            try:
                pc = python_control_loop(plant, factory, short)
                row["python_control_us_per_sample"] = pc["us_per_sample"]
                row["speedup_vs_python_control"] = pc["us_per_sample"] / short_c["us_per_sample"]
                row["python_control_max_abs_diff"] = float(np.max(np.abs(pc["y"] - short_c["y"])))
            except Exception as exc:  # report, do not hide
                row["python_control_error"] = f"{type(exc).__name__}: {exc}"
            if not skip_interpreted:
                try:
                    us = interpreted_us_per_sample(name, suite.name, _length(short), plant_data, plant_name)
                    row["interpreted_us_per_sample"] = us
                    row["speedup_vs_interpreted"] = us / short_c["us_per_sample"]
                except Exception as exc:
                    row["interpreted_error"] = str(exc)
            report["closed_loop"].append(row)
            print(f"closed loop {plant_name} {name}: {row['samples_per_s']:,.0f} samples/s "
                  f"({row['us_per_sample']:.3f} us/sample), x{row.get('speedup_vs_python_control', float('nan')):.0f} "
                  f"vs python-control, x{row.get('speedup_vs_interpreted', float('nan')):.0f} vs interpreted",
                  flush=True)
        if "anbdo-multiq" in algorithm_names():
            for suite in suites:
                suite, y_ext = suite_input(plant, suite)
                r = time_compiled(plant, lambda: make("anbdo-multiq", suite), y_ext)
                tones = len(next((t for t in suite.tests if t.kind == "simple_step"), suite.tests[0]).da_tones_hz)
                report["tones"].append({"plant": plant_name, "algorithm": "anbdo-multiq", "tones": tones,
                                        "samples_per_s": r["samples_per_s"], "us_per_sample": r["us_per_sample"]})
    if "hdd-vcm" in plant_names() and "afc-unknown-plant" in algorithm_names():
        hdd_rows(report)
    if not skip_suites:
        with tempfile.TemporaryDirectory() as tmp:
            report["level_runs_wall_s"] = level_run_wall(Path(tmp))
        print(f"level runs: {report['level_runs_wall_s']}", flush=True)
    if not skip_scaleout:
        report["scaleout"] = scaleout(plant_data)
    report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "bench.json", report)
    atomic_write_text(out / "bench.md", markdown(report))
    return report


def markdown(report: dict) -> str:
    """The benchmark report as Markdown tables."""
    def f(v, d=2):
        return "-" if v is None else (f"{v:,.{d}f}" if isinstance(v, float) else str(v))
    lines = ["# arb-bench speed", "", f"Machine: {report['machine']}", "",
             "## Closed loop (compiled), per plant and algorithm", "",
             "| plant | model | algorithm | suite | samples/s | real-time factor | us/sample | compile (s) | "
             "peak traced (MB) | x vs interpreted | x vs python-control | max abs diff vs python-control |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    timed = [r for r in report["closed_loop"] if "not_applicable" not in r]
    for r in timed:
        lines.append(f"| {r['plant']} | {r['plant_model'][:24]} | {r['algorithm']} | {r['level']} | "
                     f"{f(r['samples_per_s'], 0)} | {f(r['real_time_factor'], 0)} | {f(r['us_per_sample'], 3)} | "
                     f"{f(r['compile_s'])} | {f(r['peak_traced_mb'])} | {f(r.get('speedup_vs_interpreted'), 0)} | "
                     f"{f(r.get('speedup_vs_python_control'), 0)} | {f(r.get('python_control_max_abs_diff'), 3)} |")
    refused = [r for r in report["closed_loop"] if "not_applicable" in r]
    if refused:
        lines += ["", "Not applicable (the algorithm declares it cannot run on the plant): "
                  + "; ".join(f"{r['algorithm']} on {r['plant']}" for r in refused)]
    lines += ["", "Ratios are measured on the first "
              f"{timed[0]['short_samples'] if timed else '-'} samples of the same "
              "closed loop; 'interpreted' is the same code with numba's JIT disabled.", "",
              "## Cost against the number of tones (anbdo-multiq)", "", "| plant | tones | samples/s | us/sample |",
              "|---|---|---|---|"]
    lines += [f"| {r['plant']} | {r['tones']} | {f(r['samples_per_s'], 0)} | {f(r['us_per_sample'], 3)} |"
              for r in report["tones"]]
    if "hdd_full" in report:
        r = report["hdd_full"]
        lines += ["", "## HDD: afc-unknown-plant, 58 compensated harmonics (174 modelled) with identification, "
                  "hdd-vcm, suite hdd test rro58 (14 s)", "",
                  "| samples/s | real-time factor | us/sample | target samples/s (20x real time) | meets target | "
                  "compile (s) |", "|---|---|---|---|---|---|",
                  f"| {f(r['samples_per_s'], 0)} | {f(r['real_time_factor'], 1)} | {f(r['us_per_sample'], 3)} | "
                  f"{f(r['target_samples_per_s'], 0)} | {'yes' if r['meets_target'] else 'NO'} | "
                  f"{f(r['compile_s'])} |"]
    lines += ["", "## Cost against the number of harmonics (afc-unknown-plant on hdd-vcm, 41.76 kHz, 1 s, "
              "harmonics 1 ... h of 120 Hz compensated)", "",
              "| harmonics | adapted parameters (theta_M, theta_D) | samples/s | us/sample | real-time factor | "
              "samples/s with theta_M over all 174 | us/sample with theta_M over all 174 |",
              "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['harmonics']} | {r['adapted_parameters']} | {f(r['samples_per_s'], 0)} | "
              f"{f(r['us_per_sample'], 3)} | {f(r['real_time_factor'], 1)} | {f(r.get('model_all_samples_per_s'), 0)} | "
              f"{f(r.get('model_all_us_per_sample'), 3)} |" for r in report["harmonics"]]
    if "level_runs_wall_s" in report:
        lines += ["", "## Level runs (every registered algorithm, fresh, in subprocesses)", "",
                  "| run | wall (s) |", "|---|---|"]
        lines += [f"| {k} | {f(v) if isinstance(v, float) else v} |" for k, v in report["level_runs_wall_s"].items()]
    if report.get("plants_without_suite"):
        lines += ["", "Plants without a suite written for them (not measured): "
                  + ", ".join(report["plants_without_suite"])]
    if "scaleout" in report:
        lines += scaleout_markdown(report["scaleout"])
    lines += ["", f"Peak RSS of the benchmark process: {report['peak_rss_mb']:.0f} MB", ""]
    return "\n".join(lines)


def _worker_interpreted(algorithm: str, suite_name: str, samples: int, plant_name: str) -> None:
    plant = load_plant(plant_name)  # ARB_GIPSA_DIR (set by the parent) selects the official models
    suite, y_ext = suite_input(plant, load_suite(suite_name))
    y_ext = _head(y_ext, samples)
    result = simulate(plant, make(algorithm, suite), y_ext, compiled=False, raise_on_divergence=False)
    print(json.dumps({"us_per_sample": result.us_per_sample}))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmark.perf", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="results/bench")
    parser.add_argument("--short", type=float, default=1.0, help="short horizon for the ratios (s)")
    parser.add_argument("--plant-data", metavar="DIR")
    parser.add_argument("--skip-suites", action="store_true")
    parser.add_argument("--skip-interpreted", action="store_true")
    parser.add_argument("--skip-scaleout", action="store_true", help="no executor / robustness-study figures")
    parser.add_argument("--scaleout-only", action="store_true", help="only the executor / robustness-study figures")
    parser.add_argument("--worker-interpreted", metavar="ALGORITHM", help=argparse.SUPPRESS)
    parser.add_argument("--suite", default="level1", help=argparse.SUPPRESS)
    parser.add_argument("--plant", default="gipsa-active-suspension", help=argparse.SUPPRESS)
    parser.add_argument("--samples", type=int, default=800, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker_interpreted:
        _worker_interpreted(args.worker_interpreted, args.suite, args.samples, args.plant)
        return 0
    run(Path(args.out), args.short, args.plant_data, args.skip_suites, args.skip_interpreted,
        args.scaleout_only, args.skip_scaleout)
    print(f"wrote {Path(args.out) / 'bench.json'} and {Path(args.out) / 'bench.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
