"""Run a suite: every (algorithm, test) pair scored against the same open loop.

For each test the runner builds the disturbance and the noise once, simulates the
open loop (baseline controller alone), the noise-only open loop and the closed loop
of every algorithm, scores each pair and writes its traces into the suite's HDF5
store (``runs.h5``, :mod:`benchmark.store`) and its row as soon as it is known.
A failing run (bad parameters, a diverging loop, an exception inside an algorithm)
becomes a row with its ``error`` and the sweep goes on. Rows already on disk with
the same specification key (and whose traces are a finished group of the store) are
reused, so a killed sweep resumes where it stopped.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import platform
import re
import shutil
import sys
import time
import traceback
from datetime import datetime, timezone
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .algorithms.base import parameter_label
from .errors import BenchmarkError, ConfigError, NotApplicableError
from .plant import Plant, derive_rng
from .registry import (DEFAULT_PLANT, algorithm_class, algorithm_names, algorithm_provider, default_algorithm_names,
                       load_plant, make_algorithm, plant_file, plugin_key, providers_of)
from .published import write_hdd_published, write_published, write_wafer_published
from .results import from_plain, slug, write_json, write_summary
from .scenarios import Suite, TestSpec, disturbance, input_disturbance, load_suite
from .scoring import score_test
from .simulate import LoopInputs, loop_inputs, open_loop, simulate
from .store import STORE_NAME, TraceStore, git_commit, run_id, sweep_lock
from .executors import Executor, InProcessExecutor

__all__ = ["AlgorithmChoice", "open_loop_records", "RunConfig", "run_suite", "run_test", "resolve_plant",
           "PUBLISHED_SUITES", "RunTask", "RunContext", "RunOutcome", "execute_task", "task_group", "warm_task"]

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
    saturation_tolerance: float = 0.001
    """A run whose control sits at the input limit on more than this fraction of its samples is
    flagged ``health = "saturated"`` (its numbers describe a loop in saturation, not the algorithm)."""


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
    p: np.ndarray | None = None
    y_nrro: np.ndarray | None = None
    nrro_inputs: LoopInputs | None = None


def _prepare(plant: Plant, test: TestSpec, seed: int) -> _TestData:
    p, _ = disturbance(test, plant.fs, seed=seed)
    noise = plant.noise.sample(p.size, seed, test.test_id)
    inputs = loop_inputs(plant, p, noise, input_disturbance(test, plant.fs, p.size, seed=seed))
    noise_only = loop_inputs(plant, np.zeros(p.size), noise)
    nrro_inputs = _non_repeatable_inputs(plant, test, seed, noise)
    y_nrro = None if nrro_inputs is None else open_loop(plant, nrro_inputs)
    return _TestData(inputs, open_loop(plant, inputs), open_loop(plant, noise_only), np.asarray(p, float),
                     y_nrro, nrro_inputs if y_nrro is not None and np.any(y_nrro) else None)


def open_loop_records(plant: Plant, test: TestSpec, seed: int = 0) -> _TestData:
    """The loop inputs and open-loop records of ``test`` on ``plant`` with root ``seed``, as
    every run of it sees them: ``inputs``, ``y_ol`` (open loop), ``y_noise`` (the noise alone)."""
    return _prepare(plant, test, seed)


def _non_repeatable_inputs(plant: Plant, test: TestSpec, seed: int, noise: np.ndarray) -> LoopInputs | None:
    """On a harmonic test: the loop inputs of the non-repeatable part alone (the test's broadband
    components, wherever they enter, and the plant's noise; the same realisation, since a component
    draws its noise from its own index). The baseline loop's response to them is what that part
    leaves in each harmonic's bin for a pure feedforward (a frozen replay) exactly; the algorithm's
    own run on them (:func:`_non_repeatable_run`) what it leaves under the algorithm."""
    from .scenarios import Broadband
    if not test.harmonic_components:
        return None
    rest = dataclasses.replace(test, components=tuple(c for c in test.components if isinstance(c, Broadband)))
    p, _ = disturbance(rest, plant.fs, noise.size, seed=seed)
    return loop_inputs(plant, p, noise, input_disturbance(rest, plant.fs, noise.size, seed=seed))


def _non_repeatable_run(suite: Suite, test: TestSpec, plant: Plant, choice: AlgorithmChoice, data: _TestData,
                        config: RunConfig, alg_seed: int) -> tuple[np.ndarray | None, str]:
    """The algorithm's response to the non-repeatable part alone: new instances of it (same parameters,
    same seed) run on that part and on no disturbance at all, the difference of the two. An adaptive
    feedforward also reacts to the NRRO inside its notch, which moves what the NRRO leaves in each bin;
    once its model is fixed it is linear in the disturbance, so the difference is exactly its NRRO
    response, and for anything affine in it (a replayed feedforward, an excitation) too: the output
    it makes with no disturbance cancels. ``(None, reason)`` when the test has no non-repeatable part
    or a run fails (the main row is kept; the reason goes to ``nrro_run_error``)."""
    if data.nrro_inputs is None:
        return None, ""
    quiet = LoopInputs(np.zeros_like(data.nrro_inputs.y_ext),
                       None if data.nrro_inputs.d_in is None else np.zeros_like(data.nrro_inputs.d_in))
    ys = []
    for inputs in (data.nrro_inputs, quiet):
        try:
            algorithm = make_algorithm(choice.name, **effective_params(suite, choice, test))
            result = simulate(plant, algorithm, inputs, seed=alg_seed, compiled=config.compiled,
                              residual_bound=config.residual_bound)
        except Exception as exc:  # noqa: BLE001 - the main run's row is kept whatever this one does
            return None, f"{type(exc).__name__}: {exc}".replace("\n", " ")
        if result.diverged_at >= 0:
            return None, f"diverged at sample {result.diverged_at}"
        ys.append(result.y)
    return ys[0] - ys[1], ""


RESPONSE_POINTS = 2049
"""Frequencies (0 to fs/2) at which the store keeps the plant's nominal and controller responses."""


def plant_responses(plant: Plant, key: str) -> dict:
    """The plant's nominal-model and controller frequency responses on a grid (for the store's plots;
    a pole on the unit circle, e.g. a controller's integrator at 0 Hz, leaves a non-finite value there)."""
    f = np.linspace(0.0, plant.fs / 2, RESPONSE_POINTS)
    with np.errstate(divide="ignore", invalid="ignore"):
        nominal = plant.nominal.freq_response(f) if plant.nominal is not None else None
        controller = plant.controller.freq_response(f)
    return {"plant_key": key, "plant": plant.name, "plant_model": plant.model_source, "fs": plant.fs,
            "f_hz": f, "nominal": nominal, "controller": controller}


@dataclass
class _Trace:
    """What a finished run leaves for the store: its traces, diagnostics and design."""

    arrays: dict
    info: dict
    design: dict
    diverged_at: int
    q_design: str = ""


def _design_of(algorithm) -> dict:
    """The nominal inverse an observer used (``z^-d M`` as SOS rows), when its state holds one."""
    m_sos = getattr(getattr(algorithm, "_state", None), "m_sos", None)
    return {"m_sos": np.asarray(m_sos, float)} if m_sos is not None and np.ndim(m_sos) == 2 else {}


def _describe_row(suite: Suite, test: TestSpec, plant: Plant, choice: AlgorithmChoice, seed: int) -> dict:
    return {
        "suite": suite.name, "test_id": test.test_id, "test_kind": test.kind,
        "tones_hz": test.tones_label, "plant": plant.name, "plant_model": plant.model_source,
        "noise_source": plant.noise_source, "output_unit": plant.output_unit,
        "algorithm": choice.name, "algorithm_label": choice.label,
        "algorithm_package": algorithm_provider(choice.name).package,
        "algorithm_version": algorithm_provider(choice.name).version,
        "params": json.dumps(choice.params, sort_keys=True), "seed": seed,
    }


def _variant_of(plant: str | Plant) -> str:
    """``[plant] variant_of`` of a plant (name or instance), "" when none."""
    if isinstance(plant, Plant):
        return plant.variant_of
    from .config import read_toml
    from .plants.common import variant_of
    return variant_of(read_toml(plant_file(plant)).table("plant"))


def _row_path(folder: Path, suite: Suite, plant: Plant, label: str, test_id: str) -> Path:
    """``runs/<label>/<test>.json``; ``<test>@<plant>.json`` on a plant other than the suite's
    (a variant such as a temperature case), so that every plant's rows stay side by side."""
    own = not suite.plant or plant.name == suite.plant
    name = slug(test_id) if own else f"{slug(test_id)}@{slug(plant.name)}"
    return folder / "runs" / slug(label) / f"{name}.json"


def resolve_plant(suite: Suite, plant: str | Plant | None = None, plant_data: str | None = None, *,
                  own_model: bool = False, own_paths: bool = False) -> Plant:
    """The plant a suite runs on: the one it names, or ``plant`` when it matches, is a variant of it
    (``[plant] variant_of``, e.g. a temperature case) or the suite names none.

    ``own_model``: the project's own model and noise even when official files are set.
    ``own_paths``: the project's own plant model driven by the official noise record (it needs
    the official files), which separates the model's share of a difference from the noise's.
    """
    named = getattr(suite, "plant", "") or ""
    given = plant.name if isinstance(plant, Plant) else plant
    if isinstance(plant, str):
        plant_file(plant)   # an unknown name is reported as such first
    if named and given and given != named and _variant_of(plant) != named:
        raise ConfigError(f"suite {suite.name}", "plant",
                          f"the suite is defined for plant '{named}' (or a plant file with "
                          f"variant_of = \"{named}\"), got plant '{given}'")
    if isinstance(plant, Plant):
        return plant
    name = given or named or DEFAULT_PLANT
    if own_paths:
        return own_paths_plant(name, plant_data)
    return load_plant(name, plant_data, own_model=own_model)


def own_paths_plant(name: str, plant_data: str | None = None) -> Plant:
    """Plant ``name`` with the project's own model of its paths and the official noise record.

    Raises :class:`~benchmark.errors.ConfigError` when the plant has no official files here or
    no own model distinct from them (nothing would be separated).
    """
    official = load_plant(name, plant_data)
    own = load_plant(name, None, own_model=True)
    if official.model_source == own.model_source or official.noise_source == own.noise_source:
        raise ConfigError(f"plant {name}", "own_paths",
                          "official model files (--plant-data or the plant's environment variable) "
                          "and an own model of the plant")
    return dataclasses.replace(own, noise=official.noise, noise_source=official.noise_source)


def effective_params(suite: Suite, choice: AlgorithmChoice, test: TestSpec | None = None) -> dict:
    """Suite defaults (``[algorithm_defaults]``) the algorithm knows, then those scoped to it
    (``[algorithm_defaults.<name>]``), then the test's own for it (``[<table>.algorithm_defaults.<name>]``,
    given ``test``), then the user's overrides."""
    known = algorithm_class(choice.name).defaults
    params = {k: v for k, v in suite.algorithm_defaults.items() if k in known and not isinstance(v, dict)}
    scoped = suite.algorithm_defaults.get(choice.name)
    if isinstance(scoped, dict):
        params.update(scoped)
    if test is not None:
        params.update(test.algorithm_defaults.get(choice.name, {}))
    params.update(choice.params)
    return params


def _health(result, plant: Plant, config: RunConfig) -> dict:
    """``health`` (ok / saturated / diverged) and ``saturated_pct`` of a finished run."""
    n = result.y.size if result.diverged_at < 0 else max(result.diverged_at + 1, 1)
    u = result.u[:n]
    lim = plant.input_limit
    frac = float(np.mean(np.abs(u[np.isfinite(u)]) >= lim * (1.0 - 1e-12))) if np.isfinite(lim) and n else 0.0
    health = "diverged" if result.diverged_at >= 0 else "saturated" if frac > config.saturation_tolerance else "ok"
    return {"health": health, "saturated_pct": 100.0 * frac}


def _evaluate(algorithm, info: dict, suite: Suite, test: TestSpec, plant: Plant, data: _TestData, result,
              config: RunConfig) -> dict:
    """The algorithm's own claims checked against the true loop (:meth:`Algorithm.evaluate`) and,
    on a harmonic test, the replay of its frozen form (``replay_*``: the learned control alone)."""
    from .algorithms.base import Evaluation
    from .metrics import harmonic_attenuation_db
    if result.diverged_at >= 0:
        return {}

    def loop_response(f_hz):
        g = plant.secondary.freq_response(f_hz)
        return g / (1.0 + g * plant.controller.freq_response(f_hz))

    window = suite.metrics.harmonic_window(test.t_off) if test.harmonic_components else None
    ev = Evaluation(plant.fs, loop_response, data.y_ol, result.y, test.fundamental_hz, window,
                    test.compensated_numbers if window else ())
    out = dict(algorithm.evaluate(info, ev))
    frozen = algorithm.frozen() if window else None
    if frozen is not None:
        replay = simulate(plant, frozen, data.inputs, compiled=config.compiled, residual_bound=config.residual_bound)
        hs = test.compensated_numbers
        f0 = test.fundamental_hz
        att = harmonic_attenuation_db(data.y_ol, result.y, plant.fs, f0, hs, window)
        att_r = harmonic_attenuation_db(data.y_ol, replay.y, plant.fs, f0, hs, window)
        out.update(replay_harm_att_mean_db=float(np.mean(att_r)), replay_harm_att_min_db=float(np.min(att_r)),
                   replay_delta_mean_db=float(np.mean(att_r) - np.mean(att)),
                   replay_delta_max_db=float(np.max(np.abs(att_r - att))))
    return out


def run_test(suite: Suite, test: TestSpec, plant: Plant, choice: AlgorithmChoice, data: _TestData,
             config: RunConfig, trace: list | None = None) -> dict:
    """Simulate and score one (algorithm, test) pair; never raises for a failed run.

    Parameters
    ----------
    trace : list, optional
        When given, a :class:`_Trace` of the run (when it produced traces) is appended to it.

    Returns
    -------
    dict
        The result row.
    """
    row = _describe_row(suite, test, plant, choice, config.seed)
    row["error"] = ""
    t0 = time.perf_counter()
    result = None
    info: dict = {}
    algorithm = None
    try:
        algorithm = make_algorithm(choice.name, **effective_params(suite, choice, test))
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
        y_nrro_cl, nrro_error = _non_repeatable_run(suite, test, plant, choice, data, config, alg_seed)
        if data.nrro_inputs is not None:
            row["nrro_run_error"] = nrro_error
        row.update(score_test(test, plant.fs, data.y_ol, result.y, data.y_noise, suite.specification,
                              suite.metrics, estimates_hz=info.get("freq_hz"),
                              log_interval=int(info.get("log_interval", 1)), y_nrro=data.y_nrro,
                              y_nrro_cl=y_nrro_cl))
        row["us_per_sample"] = result.us_per_sample
        row.update(_health(result, plant, config))
        row.update(_evaluate(algorithm, info, suite, test, plant, data, result, config))
    except NotApplicableError as exc:
        row["error"] = f"not applicable: {exc}"
        row["health"] = "not-applicable"
    except BenchmarkError as exc:
        result = getattr(exc, "result", result)
        row["error"] = str(exc)
        row.update(_health(result, plant, config) if result is not None else {"health": "error"})
    except Exception as exc:  # an algorithm's own bug must not sink the sweep
        result = getattr(exc, "result", result)
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        row["error"] = f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")
        row["health"] = "error"
    row["wall_s"] = time.perf_counter() - t0
    if trace is not None and result is not None:
        kept = {k: v for k, v in info.items() if np.asarray(v).dtype.kind in "fiub"}
        trace.append(_Trace({"y": result.y, "u": result.u, "a": result.a}, kept,
                            _design_of(algorithm) if algorithm is not None else {}, int(result.diverged_at),
                            str(getattr(algorithm, "design", "") or "")))
    return row


@dataclass(frozen=True)
class RunTask:
    """One run to compute (what a worker receives): a test of the context's suite, an algorithm, a seed.

    ``variant``, when given, is applied to the context's plant to give the *true* plant of the
    run (``variant.apply(plant)``, e.g. a perturbation of a robustness study; the algorithm keeps
    the nominal model); its ``key`` identifies it. ``traces``: return the traces for the store.
    """

    index: int
    test_id: str
    choice: AlgorithmChoice
    seed: int
    variant: Any = None
    traces: bool = True


@dataclass(frozen=True)
class RunContext:
    """What every task of a sweep shares (sent once per worker): the suite, the plant, the options."""

    suite: Suite
    plant: Plant
    config: RunConfig
    token: str = field(default_factory=lambda: os.urandom(8).hex())


@dataclass
class RunOutcome:
    """A computed run: its row, and (when traces are kept) its traces and the test's records."""

    row: dict
    trace: _Trace | None = None
    data: _TestData | None = None


_PREPARED: dict[tuple, Any] = {}
_PREPARED_KEEP = 2   # prepared tests kept per process (the runs of one test follow one another in process)


def _prepared(context: RunContext, plant: Plant, variant_key: Any, test: TestSpec, seed: int):
    """The test's records on ``plant`` (a :class:`BenchmarkError` when they cannot be made), cached."""
    key = (context.token, variant_key, test.test_id, int(seed))
    if key not in _PREPARED:
        try:
            value: Any = _prepare(plant, test, seed)
        except BenchmarkError as exc:  # e.g. a noise record shorter than the test
            value = exc
        while len(_PREPARED) >= _PREPARED_KEEP:
            _PREPARED.pop(next(iter(_PREPARED)))
        _PREPARED[key] = value
    return _PREPARED[key]


def execute_task(context: RunContext, task: RunTask) -> RunOutcome:
    """Compute one run (in whatever process the executor chose); never raises for a failed run.

    Parameters
    ----------
    context : RunContext
    task : RunTask

    Returns
    -------
    RunOutcome
    """
    suite, test, choice = context.suite, context.suite.test(task.test_id), task.choice
    config = context.config if task.seed == context.config.seed else dataclasses.replace(context.config,
                                                                                         seed=task.seed)
    plant = context.plant
    if task.variant is not None:
        try:
            plant = task.variant.apply(context.plant)
        except BenchmarkError as exc:   # e.g. a perturbed plant the baseline loop cannot stabilise
            row = _describe_row(suite, test, plant, choice, task.seed)
            row.update(error=f"perturbed plant: {exc}", wall_s=0.0, health="error")
            return RunOutcome(row)
    data = _prepared(context, plant, None if task.variant is None else task.variant.key, test, task.seed)
    if isinstance(data, BenchmarkError):
        row = _describe_row(suite, test, plant, choice, task.seed)
        row.update(error=f"test not prepared: {data}", wall_s=0.0, health="error")
        return RunOutcome(row)
    traces: list | None = [] if task.traces else None
    row = run_test(suite, test, plant, choice, data, config, traces)
    if traces:
        return RunOutcome(row, traces[0], data)
    return RunOutcome(row)


WARM_SAMPLES = 16
"""Samples of the short closed loop :func:`warm_task` compiles an algorithm's kernel on."""


def warm_task(context: RunContext, task: RunTask) -> None:
    """Compile the closed loop of the task's algorithm on its plant (a few samples of its test's
    inputs), as the local pool's fork server does once for all its workers."""
    if not context.config.compiled:
        return
    plant = context.plant if task.variant is None else task.variant.apply(context.plant)
    data = _prepared(context, plant, None if task.variant is None else task.variant.key,
                     context.suite.test(task.test_id), task.seed)
    if isinstance(data, BenchmarkError):
        return
    n = WARM_SAMPLES
    head = data.inputs[:n] if isinstance(data.inputs, np.ndarray) else LoopInputs(
        data.inputs.y_ext[:n], None if data.inputs.d_in is None else data.inputs.d_in[:n])
    algorithm = make_algorithm(task.choice.name, **effective_params(context.suite, task.choice,
                                                                    context.suite.test(task.test_id)))
    simulate(plant, algorithm, head, compiled=True, raise_on_divergence=False)


def task_group(task: RunTask) -> str:
    """Executors send the runs of one algorithm label together (its kernel compiled once per worker)."""
    return task.choice.label


def _progress_line(suite: Suite, choice: AlgorithmChoice, test: TestSpec, row: dict) -> str:
    status = f"ERROR {row['error']}" if row["error"] else (
        f"GA {row.get('ga_db', float('nan')):6.2f} dB  DA {row.get('da_min_db', float('nan')):6.2f} dB"
        f"  MA {row.get('ma_db', float('nan')):5.2f} dB  {row.get('health', '')}")
    return f"{suite.name:8s} {choice.label:24s} {test.test_id:26s} {status}"


_SUITE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def results_folder(out: str | Path, suite: Suite) -> Path:
    """``<out>/<suite name>``, refusing a name that could leave ``out`` (a suite name is an identifier)."""
    name = suite.name
    source = suite.tests[0].source_file if suite.tests and suite.tests[0].source_file else f"suite {name}"
    if not _SUITE_NAME.fullmatch(name) or name.strip(".") == "":
        raise ConfigError(source, "suite.name", f"an identifier (letters, digits, '_', '-', '.'), got {name!r}")
    root = Path(out)
    folder = root / name
    if folder.resolve().parent != root.resolve():   # e.g. a symlink pointing elsewhere
        raise ConfigError(source, "suite.name", f"a results folder inside {root}, got {folder.resolve()}")
    return folder


def _prepare_folder(folder: Path, out: str | Path) -> None:
    """Create the results folder, with a one-line error when ``out`` cannot hold it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-probe-{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(out, "(folder)", f"a writable results folder ({exc.strerror or exc}: "
                                           f"{exc.filename or folder})") from None


def _remove_stale(folder: Path) -> None:
    """Remove temporary files left by a writer killed before its rename (under the sweep lock)."""
    for stale in folder.rglob(".*.tmp"):
        stale.unlink(missing_ok=True)


def _previous_spec(folder: Path) -> dict | None:
    try:
        spec = json.loads((folder / "spec.json").read_text())
    except (OSError, ValueError):
        return None
    return spec if isinstance(spec, dict) else None


def _check_same_suite(folder: Path, suite: Suite, previous: dict | None, fresh: bool) -> bool:
    """Whether rows already in ``folder`` may be kept (False: start over).

    A folder holding results of a suite of the same name from *another file* is never
    replaced silently: that is a one-line error unless ``fresh``. Results of an earlier
    definition from the same file are dropped (the definition changed), with a notice.
    """
    if previous is None or fresh:
        return not fresh
    source = suite.tests[0].source_file if suite.tests else ""
    old_source = previous.get("suite_source", "")
    if old_source and source and Path(old_source).resolve() != Path(source).resolve():
        raise ConfigError(folder / "spec.json", "suite_source",
                          f"results of suite '{suite.name}' from {source}; the folder holds results of "
                          f"a suite of the same name from {old_source} (use --out elsewhere, or --fresh "
                          "to replace them)")
    return previous.get("suite_digest") == _digest(suite.to_data())


def _load_rows(folder: Path, suite: Suite) -> dict[tuple[str, str, str], dict]:
    """Rows already on disk (``runs/*/*.json``) of the suite's tests, by (algorithm label, test id, plant)."""
    test_ids = {t.test_id for t in suite.tests}
    out = {}
    for path in sorted((folder / "runs").glob("*/*.json")) if (folder / "runs").is_dir() else ():
        try:
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(row, dict) and row.get("test_id") in test_ids and isinstance(row.get("algorithm_label"), str):
            out[(row["algorithm_label"], row["test_id"], str(row.get("plant", "")))] = \
                {k: from_plain(v) for k, v in row.items()}
    return out


def _reusable(row_path: Path, finished: dict[str, str], rid: str, key: str, config: RunConfig) -> dict | None:
    """The row on disk when it was computed with the same specification key and, when traces are
    kept, its group in the store is finished with that key (a row whose traces are gone is recomputed)."""
    if not (config.resume and row_path.is_file()):
        return None
    try:
        old = json.loads(row_path.read_text())
        if not isinstance(old, dict) or old.get("spec_key") != key:
            return None
        if config.save_traces and finished.get(rid) != key:
            return None
        return {k: from_plain(v) for k, v in old.items()}
    except Exception:  # noqa: BLE001 - any damaged leftover (truncated zip, bad JSON ...) is recomputed
        return None


def check_buildable(instances: dict, plant: Plant, test: TestSpec | None,
                    overridden: set[str] | frozenset[str] = frozenset()) -> None:
    """Build every algorithm the user gave settings to (``overridden`` labels) once on the plant
    before the sweep: a setting it cannot be built with (a missing inverse file, a filter band
    beyond Nyquist ...) is one refusal, not an error row per test. An algorithm run with its
    defaults that cannot work on the plant (no nominal model, more harmonics than it handles)
    is left to its error rows, which say why."""
    if test is None:
        return
    n = int(round(test.duration * plant.fs))
    for label, algorithm in instances.items():
        if label not in overridden or (algorithm.requires_nominal and plant.nominal is None):
            continue
        ctx = plant.loop_context(n, 0, log_interval=int(algorithm.params.get("log_interval", 1)))
        try:
            algorithm.reset(ctx)
        except BenchmarkError:
            raise
        except Exception as exc:  # noqa: BLE001 - an algorithm's own failure to build, reported as one line
            text = str(exc).splitlines()[0] if str(exc) else ""
            raise ConfigError(f"algorithm {label}", "parameters",
                              f"settings it can be built with on plant {plant.name} ({type(exc).__name__}: "
                              f"{text})") from None


def check_algorithm_defaults(suite: Suite) -> None:
    """Refuse a suite default (``[algorithm_defaults]``) that no registered algorithm has, and a
    test's defaults (``[<table>.algorithm_defaults.<name>]``) for an unknown algorithm or parameter."""
    known = set()
    names = set(algorithm_names())
    for name in names:
        known |= set(algorithm_class(name).defaults)
    source = suite.tests[0].source_file if suite.tests else f"suite {suite.name}"

    def check_scoped(file: str, where: str, name: str, params: dict) -> None:
        if name not in names:
            raise ConfigError(file, where, "a table named after a registered algorithm (see 'python -m benchmark list')")
        own = algorithm_class(name).defaults
        for sub in params:
            if sub not in own:
                raise ConfigError(file, f"{where}.{sub}",
                                  f"a parameter of {name} (see 'python -m benchmark list --params {name}')")

    for key, value in suite.algorithm_defaults.items():
        if isinstance(value, dict):
            check_scoped(source, f"algorithm_defaults.{key}", key, value)
        elif key not in known:
            raise ConfigError(source, f"algorithm_defaults.{key}",
                              "a parameter of a registered algorithm (see 'python -m benchmark list')")
    for test in suite.tests:
        for key, value in test.algorithm_defaults.items():
            check_scoped(test.source_file or source, f"{test.source_field or test.test_id}.algorithm_defaults.{key}",
                         key, value)


def run_suite(suite: str | Suite, algorithms: Sequence[str | AlgorithmChoice] | None = None, *,
              plant: str | Plant | None = None, plant_data: str | None = None, own_model: bool = False,
              own_paths: bool = False, out: str | Path = "results", config: RunConfig = RunConfig(),
              progress: Callable[[str], None] | None = print, tests: Sequence[str] | None = None,
              counter: Callable[[int, int], None] | None = None, executor: Executor | None = None):
    """Run every selected algorithm on every (or every selected) test of a suite and write the tables.

    Parameters
    ----------
    suite : str or Suite
        Suite name (``scenarios/<name>.toml``), path, or a parsed suite.
    algorithms : sequence, optional
        Names or :class:`AlgorithmChoice` objects; default the default sweep
        (:func:`~benchmark.registry.default_algorithm_names`: every registered algorithm but ``anbdo-fir``).
    plant : str or Plant, optional
        Plant name or instance; default the plant the suite names (``[suite].plant``), else
        :data:`~benchmark.registry.DEFAULT_PLANT`. A plant that does not match the one the
        suite names is an error.
    plant_data : str, optional
        Folder of the official model files (otherwise the plant's environment variable,
        otherwise the project's own model).
    own_model : bool
        Use the project's own model even when official files are available.
    own_paths : bool
        The project's own model of the plant's paths driven by the official noise record
        (:func:`own_paths_plant`).
    out : path
        Results root; tables go to ``<out>/<suite>/``.
    config : RunConfig
    progress : callable, optional
        Receives one line per finished run.
    tests : sequence of str, optional
        Ids of the tests to run (default: all). Rows of other tests and algorithms already
        in the folder stay in the tables.
    counter : callable, optional
        Called as ``counter(done, total)`` before the first and after every run.
    executor : Executor, optional
        Where the runs are computed (:mod:`benchmark.executors`): default in this process,
        in order. Whatever the executor, this process alone writes the folder and its store,
        and the rows are the same, bit for bit (timings aside).

    Returns
    -------
    pandas.DataFrame
        The summary table (also written to ``summary.csv`` and ``summary.md``): the rows
        just computed or reused, merged with the rows already in the folder for other
        algorithms or tests (``computed_at`` says when each row was computed). With
        ``config.resume = False`` (``--fresh``) the folder starts over.
    """
    suite = suite if isinstance(suite, Suite) else load_suite(suite)
    plant = resolve_plant(suite, plant, plant_data, own_model=own_model, own_paths=own_paths)
    suite.validate_for(plant.fs)
    check_algorithm_defaults(suite)
    selected = [suite.test(t) for t in dict.fromkeys(tests)] if tests else list(suite.tests)
    choices = [a if isinstance(a, AlgorithmChoice) else AlgorithmChoice(a)
               for a in (algorithms or default_algorithm_names())]
    labels = [c.label for c in choices]
    if len(set(labels)) != len(labels):
        twice = next(lbl for lbl in labels if labels.count(lbl) > 1)
        raise ConfigError("algorithms", twice, "each algorithm (with its parameters) once")
    instances = {c.label: make_algorithm(c.name, **effective_params(suite, c)) for c in choices}  # fail early
    check_buildable(instances, plant, selected[0] if selected else None, {c.label for c in choices if c.params})
    plant_key = _plant_fingerprint(plant)
    folder = results_folder(out, suite)
    _prepare_folder(folder, out)
    with sweep_lock(folder):   # a second sweep into the same folder is refused, never interleaved
        _remove_stale(folder)
        return _sweep(suite, plant, plant_key, folder, selected, choices, labels, instances, config,
                      progress, counter, executor)


def _sweep(suite, plant, plant_key, folder, selected, choices, labels, instances, config, progress, counter,
           executor=None):
    """The sweep proper, under the folder's sweep lock (see :func:`run_suite`)."""
    previous = _previous_spec(folder)
    keep = _check_same_suite(folder, suite, previous, fresh=not config.resume)
    if not keep:
        if previous is not None and config.resume and progress:
            progress(f"{suite.name}: the suite's definition changed since the results in {folder}; starting over")
        for sub in ("runs", "traces"):   # traces/: the .npz traces of earlier versions
            shutil.rmtree(folder / sub, ignore_errors=True)
        (folder / STORE_NAME).unlink(missing_ok=True)
    algorithms_spec = [{"name": c.name, "label": c.label, "overrides": c.params,
                        "params": instances[c.label].params, **algorithm_provider(c.name).as_dict()}
                       for c in choices]
    if keep and previous:
        algorithms_spec = [a for a in previous.get("algorithms", []) if isinstance(a, dict)
                           and a.get("label") not in labels] + algorithms_spec
    spec = {
        "suite": suite.name, "suite_source": suite.tests[0].source_file if suite.tests else "",
        "suite_digest": _digest(suite.to_data()), "suite_definition": suite.to_data(),
        "plant": plant.describe(), "algorithms": algorithms_spec,
        "plants": {**((previous or {}).get("plants", {}) if keep else {}), plant.name: plant.describe()},
        "seed": config.seed, "compiled": config.compiled, "residual_bound": config.residual_bound,
        "saturation_tolerance": config.saturation_tolerance,
        "arb_bench_version": __version__, "code_digest": code_digest(), "python": platform.python_version(),
        "numpy": np.__version__,
        "providers": providers_of(suite.name, plant.name, suite.tests[0].source_file if suite.tests else ""),
    }
    write_json(folder / "spec.json", spec)
    table = _load_rows(folder, suite) if keep else {}
    store = TraceStore(folder, notice=lambda line: print(line, file=sys.stderr))
    finished = store.finished() if config.save_traces and config.resume else {}
    plant_info = plant_responses(plant, plant_key) if config.save_traces else None
    commit = git_commit() if config.save_traces else ""
    total, done = len(selected) * len(choices), 0
    tasks: list[RunTask] = []
    pending: dict[int, tuple] = {}
    for test in selected:
        for choice in choices:
            key = _digest({"suite": suite.to_data(), "plant": plant_key, "test": test.test_id,
                           "algorithm": choice.label, "seed": config.seed,
                           "residual_bound": config.residual_bound, "version": __version__,
                           "code": code_digest(), "compiled": config.compiled,
                           "saturation_tolerance": config.saturation_tolerance, **plugin_key(choice.name)})
            row_path = _row_path(folder, suite, plant, choice.label, test.test_id)
            rid = run_id(plant.name, suite.name, test.test_id, choice.label, config.seed)
            row = _reusable(row_path, finished, rid, key, config)
            if row is None:
                task = RunTask(len(tasks), test.test_id, choice, config.seed, traces=config.save_traces)
                tasks.append(task)
                pending[task.index] = (test, choice, key, row_path, rid)
            else:
                table[(choice.label, test.test_id, plant.name)] = row
                done += 1
    if counter:
        counter(0, total)
        if done:
            counter(done, total)
    context = RunContext(suite, plant, config)
    executor = executor or InProcessExecutor()
    for item in executor.run(execute_task, context, tasks, group=task_group, warm=warm_task):
        test, choice, key, row_path, rid = pending.pop(item.task.index)
        outcome: RunOutcome | None = item.result
        if outcome is None:   # the worker failed (lost, or an exception outside run_test): not a resume record
            row = _describe_row(suite, test, plant, choice, config.seed)
            row.update(error=item.error or "no result from the worker", wall_s=0.0, health="error")
        else:
            row = outcome.row
        row["spec_key"] = key
        row["computed_at"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        if outcome is not None and outcome.trace is not None and outcome.data is not None:
            _store_run(store, rid, key, row, outcome.trace, suite, test, plant, plant_key, plant_info,
                       outcome.data, config, commit)
        if outcome is not None:
            write_json(row_path, row)   # after the traces: the row is the resume record
        if progress:
            progress(_progress_line(suite, choice, test, row))
        table[(choice.label, test.test_id, plant.name)] = row
        done += 1
        if counter:
            counter(done, total)
    order = {t.test_id: i for i, t in enumerate(suite.tests)}
    rank = {lbl: i for i, lbl in enumerate(labels)}
    keys = sorted(table, key=lambda k: (order[k[1]], k[2] != (suite.plant or plant.name), k[2],
                                        rank.get(k[0], len(rank)), k[0]))
    frame = write_summary(folder, [{k: v for k, v in table[key].items() if k != "spec_key"} for key in keys],
                          f"{suite.name}: {suite.description}")
    if suite.name in PUBLISHED_SUITES:
        write_published(folder, frame, suite.name)
    elif suite.name == "wafer":
        write_wafer_published(folder, frame)
    elif suite.name == "hdd":
        write_hdd_published(folder, frame)
    return frame


def _store_run(store: TraceStore, rid: str, key: str, row: dict, trace: _Trace, suite: Suite, test: TestSpec,
               plant: Plant, plant_key: str, plant_info: dict, data: _TestData, config: RunConfig,
               commit: str) -> None:
    """Write one finished run's group into the suite's store (see :mod:`benchmark.store`)."""
    spec = {"run_id": rid, "suite": suite.name, "suite_source": suite.tests[0].source_file if suite.tests else "",
            "test": test.test_id, "test_kind": test.kind, "t_on": getattr(test, "t_on", None),
            "t_off": getattr(test, "t_off", None), "tones_hz": test.tones_label,
            "test_definition": _test_definition(test),
            "algorithm": row["algorithm"], "algorithm_label": row["algorithm_label"],
            "params": json.loads(row["params"]), "plant": plant.describe(), "seed": config.seed,
            "compiled": config.compiled, "residual_bound": config.residual_bound,
            "saturation_tolerance": config.saturation_tolerance, "metrics_settings": suite.metrics.to_data(),
            "specification": dict(suite.specification)}
    data_key = _digest({"suite": suite.to_data(), "plant": plant_key, "seed": config.seed, "test": test.test_id})
    store.write_run(
        rid, key=key, arrays=trace.arrays, info=trace.info, design=trace.design, plant=plant_info,
        test={"test_id": test.test_id, "data_key": data_key, "fs": plant.fs, "y_ol": data.y_ol,
              "y_noise": data.y_noise, "disturbance": data.p if data.p is not None else np.zeros(data.y_ol.size),
              "disturbance_in": data.inputs.d_in},
        attrs={"spec": spec, "row": {k: v for k, v in row.items() if k != "spec_key"}, "suite": suite.name,
               "arb_bench_version": __version__, "git_commit": commit, "code_digest": code_digest(),
               "seed": int(config.seed), "plant": plant.name, "plant_model": plant.model_source,
               "noise_source": plant.noise_source, "output_unit": plant.output_unit, "fs": float(plant.fs),
               "diverged_at": trace.diverged_at, "test_id": test.test_id, "test_kind": test.kind,
               "algorithm": row["algorithm"], "algorithm_label": row["algorithm_label"], "plant_key": plant_key,
               "q_design": trace.q_design, "computed_at": row.get("computed_at", "")})


def _test_definition(test: TestSpec) -> dict:
    """The expanded test (segments, components, windows) as plain data, for a run's spec."""
    data = {f.name: getattr(test, f.name) for f in dataclasses.fields(test) if f.name not in ("metrics",)}
    return json.loads(json.dumps(data, default=lambda v: dataclasses.asdict(v) if dataclasses.is_dataclass(v)
                                 else str(v)))
