"""Command line: a thin layer over :mod:`benchmark.runner` and :mod:`benchmark.thresholds`.

Usage::

    python -m benchmark list
    python -m benchmark run SUITE [--algorithm NAME ...] [--param [NAME.]KEY=VALUE ...]
                               [--plant NAME] [--plant-data DIR] [--own-model] [--out DIR] [--seed N]
    python -m benchmark check SUITE [--results DIR] [--thresholds FILE]
    python -m benchmark inverse [--plant NAME] [--plant-data DIR] [--m M] [--order N] [--published FILE]
    python -m benchmark bias [--plant-data DIR] [--param KEY=VALUE ...]

Errors a user can cause print one line and exit with status 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import BenchmarkError, ConfigError

__all__ = ["main", "parse_params"]

TERMINAL_COLUMNS = ["test_id", "algorithm_label", "ga_db", "ga_noise_only_db", "da_min_db", "ma_db",
                    "ma_hz", "t_ratio", "us_per_sample", "error"]


def parse_params(items: list[str], algorithms: list[str]) -> dict[str, dict]:
    """Split ``[NAME.]KEY=VALUE`` items into per-algorithm parameter dicts.

    A plain ``KEY=VALUE`` applies to every selected algorithm that is not ``baseline``.
    """
    out: dict[str, dict] = {name: {} for name in algorithms}
    for item in items:
        if "=" not in item:
            raise ConfigError("--param", item, "KEY=VALUE or ALGORITHM.KEY=VALUE")
        key, value = item.split("=", 1)
        targets = [n for n in algorithms if n != "baseline"]
        for name in sorted(algorithms, key=len, reverse=True):
            if key.startswith(name + "."):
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
    from .registry import algorithm_class, algorithm_names, plant_names, suite_names

    print("algorithms:")
    for name in algorithm_names():
        cls = algorithm_class(name)
        params = ", ".join(f"{k}={v!r}" for k, v in cls.defaults.items())
        print(f"  {name:18s} {cls.summary}" + (f"\n  {'':18s} params: {params}" if params else ""))
    print("plants:")
    for name in plant_names():
        print(f"  {name}")
    print("suites:")
    for name in suite_names():
        print(f"  {name}")
    return 0


def _cmd_run(args) -> int:
    import pandas as pd

    from .registry import algorithm_names
    from .runner import AlgorithmChoice, RunConfig, run_suite

    names = args.algorithm or algorithm_names()
    params = parse_params(args.param or [], names)
    choices = [AlgorithmChoice(n, typed_params(n, params[n])) for n in names]
    config = RunConfig(seed=args.seed, compiled=not args.interpreted, residual_bound=args.residual_bound,
                       save_traces=not args.no_traces, resume=not args.fresh)
    frame = run_suite(args.suite, choices, plant=args.plant, plant_data=args.plant_data,
                      own_model=args.own_model, out=args.out,
                      config=config, progress=print if args.verbose else None)
    cols = [c for c in TERMINAL_COLUMNS if c in frame.columns]
    with pd.option_context("display.max_rows", None, "display.width", 200, "display.max_colwidth", 60):
        print(frame[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    folder = Path(args.out) / frame["suite"].iloc[0]
    meta = frame.iloc[0]
    print(f"\nplant {meta['plant']} (model: {meta['plant_model']}, noise: {meta['noise_source']}), seed {args.seed}")
    print(f"wrote {folder / 'summary.csv'}, {folder / 'summary.md'} and {folder / 'spec.json'}")
    failed = int((frame["error"] != "").sum())
    if failed:
        print(f"{failed} run(s) failed; see the error column")
    return 0


def _cmd_check(args) -> int:
    from .thresholds import check_suite

    bad = 0
    for suite in args.suite:
        skipped: list = []
        violations = check_suite(suite, args.results, args.thresholds, skipped)
        for line in violations:
            print(f"VIOLATION {line}")
        note = f" ({len(skipped)} rule(s) for another plant model skipped)" if skipped else ""
        print(f"{suite}: {'ok' if not violations else f'{len(violations)} violation(s)'}{note}")
        bad += len(violations)
    return 1 if bad else 0


def _cmd_inverse(args) -> int:
    from .config import load_mat_vector
    from .inverse import InverseDesign, design_nominal_inverse, format_report, inverse_report
    from .registry import load_plant

    plant = load_plant(args.plant, args.plant_data)
    g = plant.nominal
    print(f"plant {plant.name} (model: {plant.model_source}); M G ~ z^-{args.m}")
    designs = [design_nominal_inverse(g.b, g.a, plant.fs, m=args.m, order=args.order)]
    published = Path(args.published) if args.published else None
    if published is None and args.plant_data:
        published = Path(args.plant_data) / "hinf_inv_landau_coef.mat"
    if published is not None and published.is_file():
        designs.append(InverseDesign.from_tf(load_mat_vector(published, "numINVP"),
                                             load_mat_vector(published, "denINVP"), plant.fs, args.m,
                                             label=f"published ({published.name})"))
    for design in designs:
        print(format_report(inverse_report(design, g.b, g.a, plant.fs)))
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m benchmark``."""
    parser = argparse.ArgumentParser(prog="python -m benchmark", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list algorithms, plants and suites")
    run = sub.add_parser("run", help="run a suite and write its result tables")
    run.add_argument("suite")
    run.add_argument("--algorithm", action="append", metavar="NAME", help="repeatable; default: all")
    run.add_argument("--param", action="append", metavar="[NAME.]KEY=VALUE", help="algorithm parameter")
    run.add_argument("--plant", default=None, help="default: the plant the suite names")
    run.add_argument("--plant-data", metavar="DIR", help="folder of the official model files")
    run.add_argument("--own-model", action="store_true",
                     help="use the project's own plant model even when official files are set")
    run.add_argument("--out", default="results", metavar="DIR")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--residual-bound", type=float, metavar="Y", help="stop a run when |y| exceeds Y")
    run.add_argument("--interpreted", action="store_true", help="run the kernels without compiling")
    run.add_argument("--no-traces", action="store_true", help="do not store traces")
    run.add_argument("--fresh", action="store_true", help="recompute rows already on disk")
    run.add_argument("-v", "--verbose", action="store_true", help="one line per finished run")
    check = sub.add_parser("check", help="check result tables against the regression thresholds")
    check.add_argument("suite", nargs="+")
    check.add_argument("--results", default="results", metavar="DIR")
    check.add_argument("--thresholds", metavar="FILE")
    inv = sub.add_parser("inverse", help="design the nominal inverse and report it (against a published one)")
    inv.add_argument("--plant", default="gipsa-active-suspension")
    inv.add_argument("--plant-data", metavar="DIR", help="official files (and hinf_inv_landau_coef.mat)")
    inv.add_argument("--m", type=int, default=2, help="delay matched by M G (samples)")
    inv.add_argument("--order", type=int, default=None, help="reduced order of the design")
    inv.add_argument("--published", metavar="FILE", help=".mat file with numINVP/denINVP")
    bias = sub.add_parser("bias", help="frequency estimates of RLS alone and of RLS/OE (level 1)")
    bias.add_argument("--plant-data", metavar="DIR")
    bias.add_argument("--param", action="append", metavar="KEY=VALUE", help="anbdo-multiq parameter")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        commands = {"list": _cmd_list, "run": _cmd_run, "check": _cmd_check, "inverse": _cmd_inverse,
                    "bias": _cmd_bias}
        return commands[args.command](args)
    except BenchmarkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rows already written are kept", file=sys.stderr)
        return 130
