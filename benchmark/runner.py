"""Run a suite: every (algorithm, test) pair scored against the same open loop.

For each test the runner builds the disturbance and the noise once, simulates the
open loop (baseline controller alone), the noise-only open loop and the closed loop
of every algorithm, scores each pair and writes its row as soon as it is known.
A failing run (bad parameters, a diverging loop, an exception inside an algorithm)
becomes a row with its ``error`` and the sweep goes on. Rows already on disk with
the same specification key are reused, so a killed sweep resumes where it stopped.
"""
from __future__ import annotations

import functools
import hashlib
import json
import platform
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .algorithms.base import parameter_label
from .errors import BenchmarkError, ConfigError
from .plant import Plant, derive_rng
from .registry import DEFAULT_PLANT, algorithm_class, algorithm_names, load_plant, make_algorithm
from .published import write_published
from .results import load_trace, save_trace, slug, write_json, write_summary
from .scenarios import Suite, TestSpec, disturbance, load_suite
from .scoring import score_test
from .simulate import LoopInputs, loop_inputs, open_loop, simulate

__all__ = ["AlgorithmChoice", "RunConfig", "run_suite", "run_test", "resolve_plant", "PUBLISHED_SUITES"]

PUBLISHED_SUITES = ("level1", "level2", "level3")
"""Suites with published results (Chen & Tomizuka 2013) written beside the summary as ``published.md``."""


@dataclass(frozen=True)
class AlgorithmChoice:
    """An algorithm name with parameter overrides."""

    name: str
    params: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        extra = parameter_label(self.params)
        return f"{self.name}[{extra}]" if extra else self.name


@dataclass(frozen=True)
class RunConfig:
    """Options of a sweep (everything recorded in ``spec.json``)."""

    seed: int = 0
    compiled: bool = True
    residual_bound: float | None = None
    save_traces: bool = True
    resume: bool = True


def _digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _plant_fingerprint(plant: Plant) -> str:
    """Digest of the plant's models and noise (a hash only: no coefficient is stored)."""
    h = hashlib.sha256(json.dumps(plant.describe(), sort_keys=True, default=str).encode())
    for tf in (plant.secondary, plant.primary, plant.nominal, plant.controller):
        if tf is None:
            h.update(b"none")
            continue
        h.update(np.ascontiguousarray(tf.b).tobytes())
        h.update(np.ascontiguousarray(tf.a).tobytes())
    h.update(repr(plant.noise).encode())
    record = getattr(plant.noise, "record", None)
    if record is not None:
        h.update(np.ascontiguousarray(record).tobytes())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """Fingerprint of the package's source: rows computed by other code are not reused."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


@dataclass
class _TestData:
    inputs: LoopInputs
    y_ol: np.ndarray
    y_noise: np.ndarray


def _prepare(plant: Plant, test: TestSpec, seed: int) -> _TestData:
    p, _ = disturbance(test, plant.fs)
    noise = plant.noise.sample(p.size, seed, test.test_id)
    inputs = loop_inputs(plant, p, noise)
    noise_only = loop_inputs(plant, np.zeros(p.size), noise)
    return _TestData(inputs, open_loop(plant, inputs), open_loop(plant, noise_only))


def _describe_row(suite: Suite, test: TestSpec, plant: Plant, choice: AlgorithmChoice, seed: int) -> dict:
    return {
        "suite": suite.name, "test_id": test.test_id, "test_kind": test.kind,
        "tones_hz": test.tones_label, "plant": plant.name, "plant_model": plant.model_source,
        "noise_source": plant.noise_source, "output_unit": plant.output_unit,
        "algorithm": choice.name, "algorithm_label": choice.label,
        "params": json.dumps(choice.params, sort_keys=True), "seed": seed,
    }


def resolve_plant(suite: Suite, plant: str | Plant | None = None, plant_data: str | None = None, *,
                  own_model: bool = False) -> Plant:
    """The plant a suite runs on: the one it names, or ``plant`` when it matches (or the suite names none)."""
    named = getattr(suite, "plant", "") or ""
    given = plant.name if isinstance(plant, Plant) else plant
    if named and given and given != named:
        raise ConfigError(f"suite {suite.name}", "plant",
                          f"the suite is defined for plant '{named}', got plant '{given}'")
    if isinstance(plant, Plant):
        return plant
    return load_plant(given or named or DEFAULT_PLANT, plant_data, own_model=own_model)


def effective_params(suite: Suite, choice: AlgorithmChoice) -> dict:
    """Suite defaults (``[algorithm_defaults]``) the algorithm knows, then the user's overrides."""
    known = algorithm_class(choice.name).defaults
    params = {k: v for k, v in suite.algorithm_defaults.items() if k in known}
    params.update(choice.params)
    return params


def run_test(suite: Suite, test: TestSpec, plant: Plant, choice: AlgorithmChoice, data: _TestData,
             config: RunConfig, trace_path: Path | None = None) -> dict:
    """Simulate and score one (algorithm, test) pair; never raises for a failed run."""
    row = _describe_row(suite, test, plant, choice, config.seed)
    row["error"] = ""
    t0 = time.perf_counter()
    result = None
    info: dict = {}
    try:
        algorithm = make_algorithm(choice.name, **effective_params(suite, choice))
        row["params"] = json.dumps(algorithm.params, sort_keys=True)
        alg_seed = int(derive_rng(config.seed, "algorithm", choice.label, test.test_id).integers(2**31))
        try:
            result = simulate(plant, algorithm, data.inputs, seed=alg_seed, compiled=config.compiled,
                              residual_bound=config.residual_bound)
        finally:
            try:
                info = algorithm.info()
            except Exception:  # diagnostics of a broken run are best effort
                info = {}
        row["params"] = json.dumps(algorithm.params, sort_keys=True)   # as used (build may resolve some)
        row.update(score_test(test, plant.fs, data.y_ol, result.y, data.y_noise, suite.specification))
        row["us_per_sample"] = result.us_per_sample
    except BenchmarkError as exc:
        result = getattr(exc, "result", result)
        row["error"] = str(exc)
    except Exception as exc:  # an algorithm's own bug must not sink the sweep
        result = getattr(exc, "result", result)
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        row["error"] = f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")
    row["wall_s"] = time.perf_counter() - t0
    if trace_path is not None and result is not None:
        arrays = {"y": result.y, "u": result.u, "a": result.a, "fs": plant.fs,
                  "diverged_at": result.diverged_at}
        for key, value in info.items():
            arr = np.asarray(value)
            if arr.dtype.kind in "fiub":
                arrays[f"info_{key}"] = arr
        save_trace(trace_path, **arrays)
    return row


def run_suite(suite: str | Suite, algorithms: Sequence[str | AlgorithmChoice] | None = None, *,
              plant: str | Plant | None = None, plant_data: str | None = None, own_model: bool = False,
              out: str | Path = "results", config: RunConfig = RunConfig(),
              progress: Callable[[str], None] | None = print):
    """Run every selected algorithm on every test of a suite and write the tables.

    Parameters
    ----------
    suite : str or Suite
        Suite name (``scenarios/<name>.toml``), path, or a parsed suite.
    algorithms : sequence, optional
        Names or :class:`AlgorithmChoice` objects; default every registered algorithm.
    plant : str or Plant, optional
        Plant name or instance; default the plant the suite names (``[suite].plant``), else
        :data:`~benchmark.registry.DEFAULT_PLANT`. A plant that does not match the one the
        suite names is an error.
    plant_data : str, optional
        Folder of the official model files (otherwise the plant's environment variable,
        otherwise the project's own model).
    own_model : bool
        Use the project's own model even when official files are available.
    out : path
        Results root; tables go to ``<out>/<suite>/``.
    config : RunConfig
    progress : callable, optional
        Receives one line per finished run.

    Returns
    -------
    pandas.DataFrame
        The summary table (also written to ``summary.csv`` and ``summary.md``).
    """
    suite = suite if isinstance(suite, Suite) else load_suite(suite)
    plant = resolve_plant(suite, plant, plant_data, own_model=own_model)
    suite.validate_for(plant.fs)
    choices = [a if isinstance(a, AlgorithmChoice) else AlgorithmChoice(a)
               for a in (algorithms or algorithm_names())]
    for choice in choices:  # unknown names and parameters fail before any work
        make_algorithm(choice.name, **effective_params(suite, choice))
    plant_key = _plant_fingerprint(plant)
    folder = Path(out) / suite.name
    for stale in folder.rglob(".*.tmp") if folder.is_dir() else ():
        stale.unlink(missing_ok=True)  # left by a writer killed before its rename
    spec = {
        "suite": suite.name, "suite_definition": suite.to_data(), "plant": plant.describe(),
        "algorithms": [{"name": c.name, "label": c.label, "overrides": c.params,
                        "params": make_algorithm(c.name, **effective_params(suite, c)).params} for c in choices],
        "seed": config.seed, "compiled": config.compiled, "residual_bound": config.residual_bound,
        "arb_bench_version": __version__, "code_digest": code_digest(), "python": platform.python_version(),
        "numpy": np.__version__,
    }
    write_json(folder / "spec.json", spec)
    rows = []
    for test in suite.tests:
        data = None
        for choice in choices:
            key = _digest({"suite": suite.to_data(), "plant": plant_key, "test": test.test_id,
                           "algorithm": choice.label, "seed": config.seed,
                           "residual_bound": config.residual_bound, "version": __version__,
                           "code": code_digest(), "compiled": config.compiled})
            row_path = folder / "runs" / slug(choice.label) / f"{slug(test.test_id)}.json"
            trace_path = folder / "traces" / slug(choice.label) / f"{slug(test.test_id)}.npz"
            if config.resume and row_path.is_file():
                try:
                    old = json.loads(row_path.read_text())
                    if old.get("spec_key") == key and (not config.save_traces or trace_path.is_file()):
                        if config.save_traces:
                            load_trace(trace_path)  # raises if the trace is unreadable: recompute
                        rows.append({k: (np.nan if v is None else v) for k, v in old.items()})
                        continue
                except (ValueError, OSError, KeyError):
                    pass  # unreadable leftovers are recomputed
            if data is None:
                try:
                    data = _prepare(plant, test, config.seed)
                except BenchmarkError as exc:  # e.g. a noise record shorter than the test
                    data = exc
            if isinstance(data, BenchmarkError):
                row = _describe_row(suite, test, plant, choice, config.seed)
                row.update(error=f"test not prepared: {data}", wall_s=0.0)
            else:
                row = run_test(suite, test, plant, choice, data, config,
                               trace_path if config.save_traces else None)
            row["spec_key"] = key
            write_json(row_path, row)
            rows.append(row)
            if progress:
                status = f"ERROR {row['error']}" if row["error"] else (
                    f"GA {row.get('ga_db', float('nan')):6.2f} dB  DA {row.get('da_min_db', float('nan')):6.2f} dB"
                    f"  MA {row.get('ma_db', float('nan')):5.2f} dB")
                progress(f"{suite.name:8s} {choice.label:24s} {test.test_id:26s} {status}")
    frame = write_summary(folder, [{k: v for k, v in r.items() if k != "spec_key"} for r in rows],
                          f"{suite.name}: {suite.description}")
    if suite.name in PUBLISHED_SUITES:
        write_published(folder, frame, suite.name)
    return frame
