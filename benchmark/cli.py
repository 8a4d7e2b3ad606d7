"""Command line: a thin layer over :mod:`benchmark.runner` and :mod:`benchmark.thresholds`.

Usage::

    python -m benchmark list
    python -m benchmark run SUITE [--algorithm NAME ...] [--param [NAME.]KEY=VALUE ...]
                               [--plant NAME] [--plant-data DIR] [--own-model | --own-paths] [--out DIR] [--seed N]
                               [--workers N | --scheduler tcp://HOST:PORT|local]
    python -m benchmark sweep SUITE --algorithm NAME --grid KEY=START:STOP:COUNT [--grid ...]
    python -m benchmark robustness STUDY [--algorithm NAME ...] [--workers N | --scheduler ...]
    python -m benchmark check SUITE [--results DIR] [--thresholds FILE] [--baseline DIR]
    python -m benchmark check-algorithm NAME|module:Class [--plant NAME ...]
    python -m benchmark inverse [--plant NAME] [--plant-data DIR] [--m M] [--order N] [--published FILE]
    python -m benchmark bias [--plant-data DIR] [--param KEY=VALUE ...]
    python -m benchmark limits SUITE [--algorithm NAME] [--param KEY=VALUE ...] [--grid LO:HI:STEP]
                                  [--noise-spread N] [--out FILE]

Exit status: 0 success; 1 ``check`` found violations (or ``check-algorithm`` a failed check); 2 a user error (one line on
stderr, no traceback: an unknown name, a malformed file or argument); 3 ``run``
finished but some rows failed (their ``error`` column says why; every other row is
written); 130 interrupted.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from .errors import BenchmarkError, ConfigError, UsageError

__all__ = ["main", "parse_params", "EXIT_VIOLATIONS", "EXIT_USAGE", "EXIT_FAILED_ROWS"]

EXIT_VIOLATIONS = 1
"""``check`` found threshold violations."""
EXIT_USAGE = 2
"""A user error: one line on stderr."""
EXIT_FAILED_ROWS = 3
"""``run`` completed, but at least one row has an ``error``."""

TERMINAL_COLUMNS = ["test_id", "algorithm_label", "ga_db", "ga_noise_only_db", "da_min_db", "ma_db",
                    "ma_hz", "t_ratio", "health", "us_per_sample", "error"]


def parse_params(items: list[str], algorithms: list[str]) -> dict[str, dict]:
    """Split ``[NAME.]KEY=VALUE`` items into per-algorithm parameter dicts.

    A plain ``KEY=VALUE`` applies to every selected algorithm that is not ``baseline``.
    """
    from .registry import algorithm_names

    out: dict[str, dict] = {name: {} for name in algorithms}
    registered = algorithm_names()
    for item in items:
        if "=" not in item:
            raise ConfigError("--param", item, "KEY=VALUE or ALGORITHM.KEY=VALUE")
        key, value = item.split("=", 1)
        targets = [n for n in algorithms if n != "baseline"]
        for name in sorted(set(registered) | set(algorithms), key=len, reverse=True):
            if key.startswith(name + "."):
                if name not in algorithms:
                    raise UsageError("--param", item, f"a parameter of a selected algorithm; '{name}' is not "
                                                      f"selected (--algorithm {' --algorithm '.join(algorithms)})")
                key, targets = key[len(name) + 1:], [name]
                break
        if not targets:
            raise ConfigError("--param", item, "an algorithm other than baseline to apply to")
        for name in targets:
            out[name][key] = value
    return out


def typed_params(name: str, params: dict) -> dict:
    """CLI strings converted to the types of the algorithm's defaults (unknown names raise)."""
    from .algorithms.base import coerce_param
    from .errors import UnknownNameError
    from .registry import algorithm_class

    defaults = algorithm_class(name).defaults
    for key in params:
        if key not in defaults:
            raise UnknownNameError(f"parameter of algorithm {name}", key, defaults)
    return {k: coerce_param(name, k, defaults[k], v) for k, v in params.items()}


def _cmd_list(args) -> int:
    from .registry import (algorithm_class, algorithm_names, algorithm_provider, algorithm_versions,
                           not_default_reason, plant_names, plant_provider, suite_names, suite_provider)

    if args.params:
        return _list_params(args.params)
    print("algorithms (* = not in the default sweep; run it by name; [package version] = where it comes from):")
    for name in algorithm_names():
        cls = algorithm_class(name)
        params = ", ".join(f"{k}={v!r}" for k, v in cls.defaults.items())
        reason = not_default_reason(name)
        versions = algorithm_versions(name)
        print(f"  {name + (' *' if reason else ''):18s} [{_provider_text(algorithm_provider(name))}] "
              f"{cls.summary}"   # one line each
              + (f" ({len(cls.defaults)} parameters: list --params {name})" if params else "")
              + (f"; versions: {', '.join(versions)}" if len(versions) > 1 else "")
              + (f"; not in the default sweep: {reason}" if reason else ""))
    from .config import read_toml
    from .registry import plant_file

    print("plants:")
    for name in plant_names():
        table = read_toml(plant_file(name)).table("plant")
        fs = table.data.get("fs", "?")
        band = table.data.get("band_hz", [])
        band_text = f", band {band[0]:g}-{band[1]:g} Hz" if len(band) == 2 else ""
        where = f"[{_provider_text(plant_provider(name))}]"
        print(f"  {name:26s} {where} {table.data.get('description', '')} (fs {fs:g} Hz{band_text}, "
              f"builder {table.data.get('builder', '?')})" if isinstance(fs, (int, float)) else f"  {name} {where}")
    print("suites:")
    from .scenarios import load_suite

    for name in suite_names():
        where = f"[{_provider_text(suite_provider(name))}]"
        try:
            s = load_suite(name)
            kinds = ", ".join(f"{sum(t.kind == k for t in s.tests)} {k}" for k in dict.fromkeys(t.kind for t in s.tests))
            print(f"  {name:14s} {where} {s.description} (plant {s.plant or '?'}; {len(s.tests)} tests: {kinds})")
        except BenchmarkError as exc:   # a broken suite file is named, the listing goes on
            print(f"  {name:14s} {where} (unreadable: {exc})")
    return 0


def _provider_text(who) -> str:
    """``arb-bench 0.1.0``, or ``my-pkg 1.0 via arb_bench.algorithms`` for a plugin."""
    return f"{who.package} {who.version}" if who.builtin else f"{who.package} {who.version}, plugin"


def _list_params(name: str) -> int:
    """Every parameter of one algorithm: default, unit, accepted range, meaning."""
    from .registry import algorithm_class

    cls = algorithm_class(name)
    print(f"{name}: {cls.summary}")
    rows = [("parameter", "default", "unit", "range", "meaning")]
    for key, default in cls.defaults.items():
        spec = cls.parameter_docs.get(key)
        rows.append((key, repr(default), spec.unit if spec else "", spec.range_text() if spec else "?",
                     spec.doc if spec else "(undocumented)"))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        print("  " + "  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4])
    return 0


def _cmd_run(args) -> int:
    import pandas as pd

    from .registry import default_algorithm_names
    from .runner import AlgorithmChoice, RunConfig, run_suite

    names = args.algorithm or default_algorithm_names()
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise UsageError("--algorithm", twice[0], "each algorithm once (it is given twice)")
    _check_run_numbers(args)
    if args.own_model and args.own_paths:
        raise UsageError("--own-paths", "with --own-model", "one of the two (--own-model: own model and noise)")
    params = parse_params(args.param or [], names)
    choices = [AlgorithmChoice(n, typed_params(n, params[n])) for n in names]
    config = RunConfig(seed=args.seed, compiled=not args.interpreted, residual_bound=args.residual_bound,
                       save_traces=not args.no_traces, resume=not args.fresh)
    bar = progress_bar(args.suite, enabled=sys.stderr.isatty() and not args.quiet and not args.verbose)
    executor = executor_of(args)
    try:
        frame = run_suite(args.suite, choices, plant=args.plant, plant_data=args.plant_data,
                          own_model=args.own_model, own_paths=args.own_paths, out=args.out, tests=args.test,
                          config=config, progress=print if args.verbose else None, counter=bar,
                          executor=executor)
    finally:
        executor.close()
        if bar is not None:
            bar.close()
    cols = [c for c in TERMINAL_COLUMNS if c in frame.columns]
    if frame["plant"].nunique() > 1:    # a suite's rows on several plants (variants such as temperature cases)
        cols.insert(1, "plant")
    with pd.option_context("display.max_rows", None, "display.width", 200, "display.max_colwidth", 60):
        print(frame[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    folder = Path(args.out) / frame["suite"].iloc[0]
    meta = frame.iloc[0]
    print(f"\nplant {meta['plant']} (model: {meta['plant_model']}, noise: {meta['noise_source']}), seed {args.seed}")
    print(f"wrote {folder / 'summary.csv'}, {folder / 'summary.md'} and {folder / 'spec.json'}")
    if "health" in frame:
        unhealthy = int(frame["health"].isin(["saturated", "diverged"]).sum())
        if unhealthy:
            print(f"{unhealthy} run(s) not healthy (saturated or diverged); see the health column")
    not_applicable = frame["health"] == "not-applicable" if "health" in frame else frame["error"] == "\0"
    if not_applicable.any():
        print(f"{int(not_applicable.sum())} row(s) not applicable (an algorithm that cannot work on this plant; "
              "see the error column)")
    failed = int(((frame["error"] != "") & ~not_applicable).sum())
    if failed:
        print(f"{failed} of {len(frame)} run(s) failed; see the error column (exit status {EXIT_FAILED_ROWS})")
        return EXIT_FAILED_ROWS
    return 0


def _cmd_sweep(args) -> int:
    from .runner import RunConfig
    from .sweep import parse_grid, run_sweep

    _check_run_numbers(args)
    grid = parse_grid(args.grid or [], args.algorithm)
    fixed = typed_params(args.algorithm, parse_params(args.param or [], [args.algorithm])[args.algorithm])
    clash = sorted(set(fixed) & set(grid))
    if clash:
        raise UsageError("--param", clash[0], "a parameter that is not also a --grid axis")
    config = RunConfig(seed=args.seed, compiled=not args.interpreted, save_traces=not args.no_traces,
                       resume=not args.fresh)
    bar = progress_bar(f"{args.suite} sweep", enabled=sys.stderr.isatty() and not args.quiet and not args.verbose)
    executor = executor_of(args)
    try:
        _, table, written = run_sweep(args.suite, args.algorithm, grid, params=fixed, metric=args.metric,
                                      out=args.out, plant=args.plant, plant_data=args.plant_data,
                                      tests=args.test, config=config, executor=executor, counter=bar,
                                      progress=print if args.verbose else None)
    finally:
        executor.close()
        if bar is not None:
            bar.close()
    print(table.to_string(index=False, float_format=lambda v: f"{v:.6g}"))
    for path in written:
        print(f"wrote {path}")
    return EXIT_FAILED_ROWS if int(table["failed"].sum()) else 0


def _cmd_robustness(args) -> int:
    from .robustness import load_study, run_study
    from .runner import AlgorithmChoice

    _check_run_numbers(args)
    study = load_study(args.study)
    if args.samples is not None:
        if args.samples < 1:
            raise UsageError("--samples", str(args.samples), "a positive number of perturbed plants")
        study = study.replace(samples=args.samples)
    if args.noise_seeds is not None:
        if args.noise_seeds < 1:
            raise UsageError("--noise-seeds", str(args.noise_seeds), "a positive number of noise seeds")
        study = study.replace(noise_seeds=args.noise_seeds)
    names = args.algorithm or list(study.algorithms)
    params = parse_params(args.param or [], names)
    choices = [AlgorithmChoice(n, typed_params(n, params[n])) for n in names]
    bar = progress_bar(study.name, enabled=sys.stderr.isatty() and not args.quiet and not args.verbose)
    executor = executor_of(args)
    try:
        frame, table = run_study(study, choices or None, out=args.out, seed=args.seed, plant_data=args.plant_data,
                                 executor=executor, compiled=not args.interpreted, resume=not args.fresh,
                                 counter=bar, progress=print if args.verbose else None)
    finally:
        executor.close()
        if bar is not None:
            bar.close()
    folder = Path(args.out) / study.name
    print((folder / "robustness.md").read_text())
    print(f"wrote {folder / 'runs.csv'}, {folder / 'robustness.csv'} and {folder / 'robustness.md'}")
    failed = int(table["failed"].sum())
    if failed:
        print(f"{failed} of {len(frame)} run(s) failed; see the error column of runs.csv")
        return EXIT_FAILED_ROWS
    return 0


class _ProgressBar:
    """A tqdm progress bar of a sweep, as the ``counter(done, total)`` callback of ``run_suite``."""

    def __init__(self, label: str, stream=None):
        self.label, self.stream, self.bar = label, stream or sys.stderr, None

    def __call__(self, done: int, total: int) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(total=total, desc=self.label, unit="run", file=self.stream, dynamic_ncols=True,
                            leave=True)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def progress_bar(label: str, enabled: bool, stream=None) -> _ProgressBar | None:
    """The sweep's progress bar on a terminal (None when ``enabled`` is false: ``--quiet``, ``-v``, not a tty)."""
    return _ProgressBar(Path(label).stem, stream) if enabled else None


def executor_of(args):
    """The executor of ``--workers`` / ``--scheduler`` (:func:`benchmark.executors.make_executor`)."""
    from .executors import make_executor

    return make_executor(args.workers, args.scheduler)


def add_executor_options(parser: argparse.ArgumentParser) -> None:
    """``--workers N`` and ``--scheduler ADDRESS`` (run, sweep, robustness)."""
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local worker processes (default: the number of cores; 1: in this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="send the runs to a Dask cluster: tcp://HOST:PORT, or 'local' for a LocalCluster "
                             "(of --workers processes)")


def _check_run_numbers(args) -> None:
    """Refuse numbers that cannot mean anything before any work starts."""
    if args.seed < 0:
        raise UsageError("--seed", str(args.seed), "a non-negative integer")
    if args.residual_bound is not None and not (math.isfinite(args.residual_bound) and args.residual_bound > 0):
        raise UsageError("--residual-bound", str(args.residual_bound), "a positive finite bound on |y|")


def _cmd_check(args) -> int:
    from .scenarios import load_suite
    from .thresholds import check_baseline, check_suite, parse_tolerances

    if args.baseline is None and (args.tolerance or args.tolerance_db is not None or args.tolerance_rel is not None):
        raise UsageError("check", "--tolerance", "--baseline DIR to compare with (tolerances apply to it)")
    tolerances = parse_tolerances(args.tolerance)
    bad = 0
    for given in args.suite:
        suite = load_suite(given).name if given.endswith(".toml") or os.sep in given else given
        if args.baseline is None or args.thresholds:
            skipped: list = []
            violations = check_suite(suite, args.results, args.thresholds, skipped)
            for line in violations:
                print(f"VIOLATION {line}")
            note = f" ({len(skipped)} rule(s) for another plant model skipped)" if skipped else ""
            print(f"{suite}: {'ok' if not violations else f'{len(violations)} violation(s)'}{note}")
            bad += len(violations)
        if args.baseline is not None:
            tol_db = 0.5 if args.tolerance_db is None else args.tolerance_db
            tol_rel = 0.05 if args.tolerance_rel is None else args.tolerance_rel
            if tol_db < 0 or tol_rel < 0:
                raise UsageError("check", "--tolerance-db/--tolerance-rel", "non-negative tolerances")
            result = check_baseline(suite, args.results, args.baseline, tol_db=tol_db, tol_rel=tol_rel,
                                    tolerances=tolerances)
            better = sum(c.verdict == "better" for c in result.changes)
            print(f"{suite} against baseline {args.baseline}: {len(result.changes)} metric(s) moved beyond "
                  f"tolerance, {better} better, {len(result.changes) - better} worse")
            for c in result.changes:
                print(f"  {c.verdict:6s} {c.algorithm} / {c.test_id}: {c.metric} {c.a:.5g} -> {c.b:.5g}")
            for n in result.notes:
                print(f"  note: {n}")
            for line in result.problems:
                print(f"VIOLATION {suite}: {line}")
            bad += len(result.problems)
    return EXIT_VIOLATIONS if bad else 0


def _cmd_check_algorithm(args) -> int:
    import importlib

    from .checker import check_algorithm

    target = args.algorithm
    if ":" in target:   # module:Class, an algorithm that is not registered (yet)
        module, _, attr = target.partition(":")
        try:
            target = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise UsageError("check-algorithm", args.algorithm, f"a registered id or module:Class that imports "
                                                                f"({type(exc).__name__}: {exc})") from None
    report = check_algorithm(target, plants=args.plant or None, seed=args.seed, plant_data=args.plant_data)
    for check, plant in report.passed:
        print(f"ok   {report.algorithm}: {check}{f' on {plant}' if plant else ''}")
    print(report.text())
    return 0 if report.ok else EXIT_VIOLATIONS


def _cmd_describe(args) -> int:
    from .loop_analysis import loop_margins
    from .registry import load_plant

    plant = load_plant(args.plant, args.plant_data, own_model=args.own_model)
    print(f"plant {plant.name}: {plant.description}")
    for key, value in plant.describe().items():
        if key != "plant":
            print(f"  {key:22s} {value}")
    if plant.controller.is_zero:
        print("  baseline loop          none (C = 0): the open loop is the plant itself")
        return 0
    m = loop_margins(plant.secondary, plant.controller)
    print(f"  crossover              {m.crossover_hz:.4g} Hz")
    print(f"  phase margin           {m.phase_margin_deg:.1f} deg")
    gm = "inf (the phase never reaches -180 deg)" if math.isinf(m.gain_margin_db) else \
        f"{m.gain_margin_db:.1f} dB at {m.gain_margin_hz:.4g} Hz"
    print(f"  gain margin            {gm}")
    if math.isfinite(m.gain_margin_hz) and m.gain_margin_hz < m.crossover_hz:
        # conditionally stable (a PID around a double integrator): the smallest margin is a gain
        # *decrease* below the crossover; the margin above it is the one for a gain increase
        up = loop_margins(plant.secondary, plant.controller, f_min_hz=m.crossover_hz * 1.001)
        print(f"  gain margin above fc   {up.gain_margin_db:.1f} dB at {up.gain_margin_hz:.4g} Hz")
    print(f"  sensitivity peak       {m.sensitivity_peak_db:.2f} dB at {m.sensitivity_peak_hz:.4g} Hz")
    print(f"  complementary peak     {m.complementary_peak_db:.2f} dB")
    return 0


def _cmd_central(args) -> int:
    from .algorithms.yk_fir import central_report
    from .registry import load_plant, make_algorithm

    plant = load_plant(args.plant, args.plant_data, own_model=args.own_model)
    alg = make_algorithm("yk-fir", **dict(kv.split("=", 1) for kv in (args.param or [])))
    for line in central_report(alg, plant.loop_context(1)):
        print(line)
    return 0


def _cmd_inverse(args) -> int:
    from .config import load_mat_vector
    from .inverse import InverseDesign, design_nominal_inverse, format_report, inverse_report
    from .registry import load_plant

    if args.order is not None and args.order < 1:
        raise UsageError("--order", str(args.order), "a positive number of poles")
    if args.m < 0:
        raise UsageError("--m", str(args.m), "a non-negative delay in samples")
    plant = load_plant(args.plant, args.plant_data)
    g = plant.nominal
    if g is None:
        raise ConfigError(f"plant {plant.name}", "nominal model", "a nominal model to invert (the plant gives none)")
    print(f"plant {plant.name} (model: {plant.model_source}); M G ~ z^-{args.m}")
    designs = [design_nominal_inverse(g.b, g.a, plant.fs, m=args.m, order=args.order, band_hz=plant.band_hz)]
    published = Path(args.published) if args.published else None
    if published is None and args.plant_data:
        published = Path(args.plant_data) / "hinf_inv_landau_coef.mat"
    if published is not None and published.is_file():
        designs.append(InverseDesign.from_tf(load_mat_vector(published, "numINVP"),
                                             load_mat_vector(published, "denINVP"), plant.fs, args.m,
                                             label=f"published ({published.name})"))
    lo, hi = plant.band_hz
    inner = (lo + (hi - lo) / 9, hi - (hi - lo) / 9)   # the band's middle 7/9: 55-90 Hz on 50-95 Hz
    for design in designs:
        print(format_report(inverse_report(design, g.b, g.a, plant.fs, band=plant.band_hz, inner_band=inner)))
    return 0


def _cmd_bias(args) -> int:
    from .algorithms.anbdo import format_bias_table, frequency_bias_table

    params = typed_params("anbdo-multiq", parse_params(args.param or [], ["anbdo-multiq"])["anbdo-multiq"])
    params.pop("paa", None)
    rows = frequency_bias_table(args.plant_data, paas=("rls", "two-stage"), **params)
    extra = f" with {', '.join(f'{k}={v}' for k, v in params.items())}" if params else ""
    print(f"anbdo-multiq{extra}: estimated frequency at the end of each level-1 step test "
          "(mean over the last 0.5 s), RLS alone against the two-stage RLS/OE scheme\n")
    print(format_bias_table(rows))
    return 0


def _grid_values(text: str) -> list[float]:
    try:
        lo, hi, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise UsageError("--grid", text, "LO:HI:STEP (three numbers)") from None
    if not (0.0 < lo <= hi < 1.0 and step > 0.0):
        raise UsageError("--grid", text, "dampings 0 < LO <= HI < 1 and a step > 0")
    return [round(lo + i * step, 10) for i in range(int(math.floor((hi - lo) / step + 1e-9)) + 1)]


def _cmd_limits(args) -> int:
    from .limits import format_noise_spread, format_reach, noise_spread, reach
    from .published import simple_step_targets
    from .scenarios import load_suite

    if args.noise_spread and args.noise_spread < 2:
        raise UsageError("--noise-spread", str(args.noise_spread), "at least 2 surrogate records")
    suite = load_suite(args.suite)
    params = typed_params(args.algorithm, parse_params(args.param or [], [args.algorithm])[args.algorithm])
    grid = _grid_values(args.grid)
    rows = reach(suite, simple_step_targets(suite.name), grid, args.algorithm, params, plant_data=args.plant_data)
    extra = f" with {', '.join(f'{k}={v}' for k, v in params.items())}" if params else ""
    scoped = suite.algorithm_defaults.get(args.algorithm)
    suite_note = (f" (the suite's setting for it: {', '.join(f'{k}={v}' for k, v in scoped.items())})"
                  if isinstance(scoped, dict) and scoped else "")
    text = (f"# {args.algorithm}{extra} on {suite.name}{suite_note}: the Q frozen at the true tones\n\n"
            f"Per-tone dampings {grid[0]:g} to {grid[-1]:g} (step {args.grid.split(':')[2]}), every combination; "
            "a point meets the test when every tone's DA is at least the published one and MA at most it "
            "(the authors' windows); unstable loops (Nyquist) are not scored. Margin: the smallest of "
            "DA - published and published MA - MA at the best point. T: the T ratio with the Q active from "
            "t = 0 (no adaptation transient left); the lowest T meeting DA / MA is the least this design "
            "reaches on this record, whatever the adaptation.\n\n" + format_reach(rows) + "\n")
    if args.noise_spread:
        spread = noise_spread(suite, args.algorithm, params, realisations=args.noise_spread,
                              plant_data=args.plant_data)
        text += (f"\n## The noise record's share: the setting's own Q on {args.noise_spread} surrogate noises\n\n"
                 "Each test's noise record replaced by a phase-randomised surrogate (the same amplitude "
                 "spectrum, so the same PSD and variance over the record; other phases), the tones and the "
                 "frozen loop unchanged. The spread is what any other noise record with this spectrum "
                 "would move each number by.\n\n" + format_noise_spread(spread) + "\n")
    print(text, end="")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    return 0


def _cmd_plot(args) -> int:
    from .plots import FIGURES, run_figures
    from .store import find_run

    for name in args.figure or ():
        if name not in FIGURES:
            from .errors import UnknownNameError

            raise UnknownNameError("figure", name, FIGURES)
    store, rid = find_run(args.results, args.run_id)
    rec = store.read(rid)
    folder = Path(args.out) if args.out else store.folder / "figures" / rid
    written, skipped = run_figures(rec, folder, args.figure, formats=("png", "svg"))
    for path in written:
        print(f"wrote {path}")
    for name, reason in skipped.items():
        print(f"skipped {name}: {reason}")
    if not written:
        raise UsageError("plot", rid, "a run some figure can be drawn from (every figure was skipped)")
    return 0


def _cmd_report(args) -> int:
    import time

    from .report import write_reports

    start = time.perf_counter()
    written = write_reports(args.results, args.suite or None)
    for path in written:
        print(f"wrote {path}")
    print(f"{len(written) - 1} report(s) in {time.perf_counter() - start:.1f} s")
    return 0


def _cmd_compare(args) -> int:
    from .compare import compare_folders, format_changes, run_all, write_tables

    if args.tables:
        if args.dirs:
            raise UsageError("compare", " ".join(args.dirs), "either --tables or two folders, not both")
        errors = run_all(args.suite, args.results, plant_data=args.plant_data) if args.run else {}
        tables = write_tables(args.results, suites=args.suite, extra_errors=errors)
        for name in tables:
            print(f"wrote {Path(args.results) / 'compare' / name}.csv, .md")
        print(f"wrote {Path(args.results) / 'compare' / 'overview'}.csv, .md")
        return 0
    if len(args.dirs) != 2:
        raise UsageError("compare", " ".join(args.dirs) or "(none)", "two result folders DIR_A DIR_B (or --tables)")
    if args.tolerance_db < 0 or args.tolerance_rel < 0:
        raise UsageError("compare", "--tolerance-db/--tolerance-rel", "non-negative tolerances")
    changes, notes = compare_folders(args.dirs[0], args.dirs[1], tol_db=args.tolerance_db,
                                     tol_rel=args.tolerance_rel, metrics=args.metric,
                                     algorithm_a=args.algorithm_a, algorithm_b=args.algorithm_b)
    print(format_changes(changes, notes, args.tolerance_db, args.tolerance_rel))
    return 1 if args.fail_on_worse and any(c.verdict == "worse" for c in changes) else 0


def _cmd_readme_results(args) -> int:
    from .published import update_readme

    changed = update_readme(args.readme, args.results, check=args.check)
    if args.check:
        print(f"{args.readme}: results block {'out of date' if changed else 'up to date'}")
        return 1 if changed else 0
    print(f"{'rewrote' if changed else 'unchanged'}: the results block of {args.readme}")
    return 0


def _cmd_show(args) -> int:
    import json

    from .store import TraceStore, find_run, suite_stores

    if args.list or not args.run_id:
        for folder in suite_stores(args.results):
            if args.run_id and args.run_id != folder.name:
                continue
            for rid in TraceStore(folder).run_ids():
                print(rid)
        return 0
    store, rid = find_run(args.results, args.run_id)
    rec = store.read(rid, traces=False)
    print(f"run {rid}  ({store.path})")
    for key in ("suite", "test_id", "algorithm_label", "plant", "plant_model", "noise_source", "seed", "fs",
                "arb_bench_version", "git_commit", "computed_at", "diverged_at"):
        print(f"  {key:18s} {rec.attrs.get(key, '')}")
    print("spec:")
    print("  " + json.dumps(rec.spec, indent=2, sort_keys=True, default=str).replace("\n", "\n  "))
    print("metrics:")
    for key, value in rec.row.items():
        if key not in rec.spec and key not in ("params",):
            print(f"  {key:22s} {value}")
    print(f"diagnostics: {', '.join(sorted(rec.info)) or '(none)'}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``error: ...``, exit status 2), like every other user error."""

    def error(self, message: str):  # noqa: D102
        self.exit(EXIT_USAGE, f"error: {message.splitlines()[0]} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m benchmark``."""
    parser = _Parser(prog="python -m benchmark", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    lst = sub.add_parser("list", help="list algorithms, plants and suites")
    lst.add_argument("--params", metavar="ALGORITHM", help="every parameter of ALGORITHM: default, unit, range, meaning")
    run = sub.add_parser("run", help="run a suite and write its result tables")
    run.add_argument("suite")
    run.add_argument("--algorithm", action="append", metavar="NAME",
                     help="repeatable; default: the default sweep (every algorithm but those marked * by list)")
    run.add_argument("--param", action="append", metavar="[NAME.]KEY=VALUE", help="algorithm parameter")
    run.add_argument("--plant", default=None, help="default: the plant the suite names")
    run.add_argument("--plant-data", metavar="DIR", help="folder of the official model files")
    run.add_argument("--own-model", action="store_true",
                     help="use the project's own plant model even when official files are set")
    run.add_argument("--own-paths", action="store_true",
                     help="the project's own plant model driven by the official noise record (needs the "
                          "official files): the model's share of a difference, without the noise's")
    run.add_argument("--out", default="results", metavar="DIR")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--residual-bound", type=float, metavar="Y", help="stop a run when |y| exceeds Y")
    run.add_argument("--interpreted", action="store_true", help="run the kernels without compiling")
    run.add_argument("--no-traces", action="store_true", help="do not store traces")
    run.add_argument("--test", action="append", metavar="ID",
                     help="repeatable: run only these tests (other rows in the folder are kept)")
    run.add_argument("--fresh", action="store_true",
                     help="start the suite's results folder over (rows of every algorithm and test)")
    run.add_argument("-v", "--verbose", action="store_true", help="one line per finished run")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_executor_options(run)
    swp = sub.add_parser("sweep", help="one algorithm over a grid of its parameters: table and heat map")
    swp.add_argument("suite")
    swp.add_argument("--algorithm", required=True, metavar="NAME")
    swp.add_argument("--grid", action="append", metavar="KEY=START:STOP:COUNT",
                     help="repeatable (one or two axes for the heat map); also KEY=V1,V2,...")
    swp.add_argument("--param", action="append", metavar="KEY=VALUE", help="a parameter fixed at every point")
    swp.add_argument("--metric", default="ga_db", help="metric of the heat map (mean over the tests; default ga_db)")
    swp.add_argument("--plant", default=None)
    swp.add_argument("--plant-data", metavar="DIR")
    swp.add_argument("--out", default="results", metavar="DIR")
    swp.add_argument("--seed", type=int, default=0)
    swp.add_argument("--test", action="append", metavar="ID", help="repeatable: only these tests")
    swp.add_argument("--interpreted", action="store_true")
    swp.add_argument("--no-traces", action="store_true")
    swp.add_argument("--fresh", action="store_true")
    swp.add_argument("-v", "--verbose", action="store_true")
    swp.add_argument("-q", "--quiet", action="store_true")
    swp.set_defaults(residual_bound=None)
    add_executor_options(swp)
    rob = sub.add_parser("robustness", help="a robustness study (scenarios/robustness/): perturbed true plants "
                                            "x noise seeds, percentiles and the fraction meeting the specification")
    rob.add_argument("study", help="study name (scenarios/robustness/<name>.toml) or path")
    rob.add_argument("--algorithm", action="append", metavar="NAME", help="repeatable; default: the study's")
    rob.add_argument("--param", action="append", metavar="[NAME.]KEY=VALUE")
    rob.add_argument("--samples", type=int, default=None, help="perturbed plants per case (default: the study's)")
    rob.add_argument("--noise-seeds", type=int, default=None, help="noise seeds per plant (default: the study's)")
    rob.add_argument("--plant-data", metavar="DIR")
    rob.add_argument("--out", default="results", metavar="DIR")
    rob.add_argument("--seed", type=int, default=0, help="root seed of every draw")
    rob.add_argument("--interpreted", action="store_true")
    rob.add_argument("--fresh", action="store_true")
    rob.add_argument("-v", "--verbose", action="store_true")
    rob.add_argument("-q", "--quiet", action="store_true")
    rob.set_defaults(residual_bound=None)
    add_executor_options(rob)
    check = sub.add_parser("check", help="check result tables against the regression thresholds")
    check.add_argument("suite", nargs="+", help="suite names or suite files (as for run)")
    check.add_argument("--results", default="results", metavar="DIR")
    check.add_argument("--thresholds", metavar="FILE", help="default: scenarios/thresholds.toml (not used with "
                                                         "--baseline unless given)")
    check.add_argument("--baseline", metavar="DIR", help="also gate on a stored result folder: a metric worse by "
                                                         "more than its tolerance is a violation")
    check.add_argument("--tolerance", action="append", metavar="METRIC=VALUE",
                       help="with --baseline: the tolerance of one metric (repeatable), e.g. ga_db=1.0")
    check.add_argument("--tolerance-db", type=float, default=None, help="with --baseline: dB metrics (default 0.5)")
    check.add_argument("--tolerance-rel", type=float, default=None,
                       help="with --baseline: relative tolerance of the other metrics (default 0.05)")
    chk = sub.add_parser("check-algorithm", help="conformance checks of an algorithm on every plant it supports")
    chk.add_argument("algorithm", metavar="NAME", help="a registered id, or module:Class")
    chk.add_argument("--plant", action="append", metavar="NAME", help="repeatable; default: every registered plant")
    chk.add_argument("--plant-data", metavar="DIR", help="folder of the official model files")
    chk.add_argument("--seed", type=int, default=5)
    desc = sub.add_parser("describe", help="a plant's declarations and its baseline loop's margins")
    desc.add_argument("plant", nargs="?", default="gipsa-active-suspension")
    desc.add_argument("--plant-data", metavar="DIR", help="folder of the official model files")
    desc.add_argument("--own-model", action="store_true")
    cen = sub.add_parser("central", help="yk-fir's central controller on a plant: pole-placement design, "
                                         "|S_yp| peak, modulus and delay margins")
    cen.add_argument("plant", nargs="?", default="gipsa-active-suspension")
    cen.add_argument("--plant-data", metavar="DIR", help="folder of the official model files")
    cen.add_argument("--own-model", action="store_true")
    cen.add_argument("--param", action="append", metavar="KEY=VALUE", help="yk-fir parameter (pp_zeta=0.03 ...)")
    inv = sub.add_parser("inverse", help="design the nominal inverse and report it (against a published one)")
    inv.add_argument("--plant", default="gipsa-active-suspension")
    inv.add_argument("--plant-data", metavar="DIR", help="official files (and hinf_inv_landau_coef.mat)")
    inv.add_argument("--m", type=int, default=2, help="delay matched by M G (samples)")
    inv.add_argument("--order", type=int, default=None, help="reduced order of the design")
    inv.add_argument("--published", metavar="FILE", help=".mat file with numINVP/denINVP")
    bias = sub.add_parser("bias", help="frequency estimates of RLS alone and of RLS/OE (level 1)")
    bias.add_argument("--plant-data", metavar="DIR")
    bias.add_argument("--param", action="append", metavar="KEY=VALUE", help="anbdo-multiq parameter")
    lim = sub.add_parser("limits", help="per simple step of a level: the dampings of a frozen Q that meet the "
                                        "published DA and MA (no simulation; benchmark.limits)")
    lim.add_argument("suite")
    lim.add_argument("--algorithm", default="anbdo-multiq")
    lim.add_argument("--param", action="append", metavar="KEY=VALUE", help="parameter of that algorithm")
    lim.add_argument("--grid", default="0.9:0.98:0.005", metavar="LO:HI:STEP", help="per-tone dampings tried")
    lim.add_argument("--noise-spread", type=int, default=0, metavar="N",
                     help="also score the setting's own frozen Q on N phase-randomised surrogates of each test's "
                          "noise record (the same spectrum): how much of a number is the record")
    lim.add_argument("--plant-data", metavar="DIR")
    lim.add_argument("--out", metavar="FILE", help="also write the table there")
    plot = sub.add_parser("plot", help="figures of one stored run (PNG and SVG), from runs.h5 only")
    plot.add_argument("run_id", metavar="RUN_ID", help="a run id (see 'show --list'), or a part matching one run")
    plot.add_argument("--results", default="results", metavar="DIR")
    plot.add_argument("--out", metavar="DIR", help="default: <results>/<suite>/figures/<run id>")
    plot.add_argument("--figure", action="append", metavar="NAME", help="repeatable; default: every figure")
    report = sub.add_parser("report", help="HTML report of suites (default: every suite with results) and index")
    report.add_argument("suite", nargs="*")
    report.add_argument("--results", default="results", metavar="DIR")
    cmp_ = sub.add_parser("compare", help="DIR_A DIR_B: two result folders test by test; --tables: the "
                                          "comparison tables of every suite (results/compare)")
    cmp_.add_argument("dirs", nargs="*", metavar="DIR", help="two results folders (or suite folders)")
    cmp_.add_argument("--tables", action="store_true", help="write <results>/compare/<suite>.csv/.md and the overview")
    cmp_.add_argument("--run", action="store_true", help="with --tables: first run every default algorithm on every suite")
    cmp_.add_argument("--suite", action="append", metavar="NAME", help="with --tables: only these suites (repeatable)")
    cmp_.add_argument("--results", default="results", metavar="DIR")
    cmp_.add_argument("--plant-data", default=None, metavar="DIR")
    cmp_.add_argument("--tolerance-db", type=float, default=0.5, help="tolerance of dB metrics (default 0.5)")
    cmp_.add_argument("--tolerance-rel", type=float, default=0.05, help="relative tolerance of other metrics (0.05)")
    cmp_.add_argument("--algorithm-a", default=None, metavar="LABEL", help="compare this label of A ...")
    cmp_.add_argument("--algorithm-b", default=None, metavar="LABEL", help="... with this label of B")
    cmp_.add_argument("--metric", action="append", metavar="COLUMN",
                      help="repeatable: compare these summary columns (default: the key metrics)")
    cmp_.add_argument("--fail-on-worse", action="store_true", help="exit status 1 when a metric got worse")
    rdm = sub.add_parser("readme-results", help="rewrite the README's results block from results/<suite>/published.md")
    rdm.add_argument("--results", default="results", metavar="DIR")
    rdm.add_argument("--readme", default="README.md", metavar="FILE")
    rdm.add_argument("--check", action="store_true", help="write nothing; exit status 1 when the block is out of date")
    show = sub.add_parser("show", help="a stored run's spec and metrics (or --list the run ids)")
    show.add_argument("run_id", metavar="RUN_ID", nargs="?", help="a run id, or a part matching one run")
    show.add_argument("--results", default="results", metavar="DIR")
    show.add_argument("--list", action="store_true", help="list the stored run ids (of suite RUN_ID if given)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        commands = {"list": _cmd_list, "run": _cmd_run, "check": _cmd_check, "inverse": _cmd_inverse,
                    "bias": _cmd_bias, "describe": _cmd_describe, "central": _cmd_central,
                    "plot": _cmd_plot, "report": _cmd_report, "show": _cmd_show, "compare": _cmd_compare,
                    "sweep": _cmd_sweep, "robustness": _cmd_robustness,
                    "check-algorithm": _cmd_check_algorithm,
                    "readme-results": _cmd_readme_results, "limits": _cmd_limits}
        return commands[args.command](args)
    except BenchmarkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rows already written are kept", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``... | head -1``): stop quietly, as a Unix filter does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
