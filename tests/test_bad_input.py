"""Issue 9: every bad input a one-line error, no path out of the results folder, loop health.

One test per defect found by trying the harness as a new user would; each asserts the
exact one-line message (or the behaviour) the harness now gives.
"""
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io

from benchmark.algorithms.base import Algorithm, Param
from benchmark.config import load_mat_vector
from benchmark.errors import ConfigError, UnknownNameError
from benchmark.registry import _ALGORITHMS, load_plant, register_algorithm
from benchmark.results import atomic_write_text
from benchmark.runner import AlgorithmChoice, RunConfig, run_suite
from benchmark.scenarios import Suite, load_suite

from helpers import short_suite

REPO = Path(__file__).resolve().parents[1]


def cli(*args, cwd=REPO, stdin=None):
    env = {k: v for k, v in os.environ.items() if k != "ARB_GIPSA_DIR"}
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=cwd, capture_output=True, text=True,
                          env=env, timeout=300)


def one_line(r, start, code=2):
    assert r.returncode == code, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(start), lines[0]


@pytest.fixture(scope="module")
def plant():
    return load_plant(own_model=True)


def suite_data(**suite):
    data = short_suite().to_data()
    data = json.loads(json.dumps(data))
    data["suite"].update(suite)
    return data


# --------------------------------------------------------------------------- tracebacks before
def test_binary_suite_file(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\x00\xff\xfe\x80 binary")
    one_line(cli("run", str(path)), f"error: {path}: field '(file)': a UTF-8 text file")


def test_out_is_a_regular_file(tmp_path):
    out = tmp_path / "file"
    out.write_text("x")
    one_line(cli("run", "level1", "--algorithm", "baseline", "--out", str(out)),
             f"error: {out}: field '(folder)': a writable results folder")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_read_only(tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    one_line(cli("run", "level1", "--algorithm", "baseline", "--out", str(out)),
             f"error: {out}: field '(folder)': a writable results folder")


def test_out_read_only_as_root_is_reported(tmp_path, monkeypatch, plant):
    """Root ignores permissions, so the unwritable case is simulated at the mkdir."""
    def deny(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "mkdir", deny)
    with pytest.raises(ConfigError, match=r"field '\(folder\)': a writable results folder \(Permission denied"):
        run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path / "x", progress=None)


@pytest.mark.parametrize("damage", ["unfinished_group", "missing_group", "empty_list_record", "garbage_record"])
def test_damaged_leftovers_are_recomputed(tmp_path, plant, damage):
    import h5py

    first = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None)
    store = tmp_path / "short" / "runs.h5"
    record = tmp_path / "short" / "runs" / "baseline" / "step-70.json"
    group = f"runs/{plant.name}__short__step-70__baseline__s0"
    if damage == "unfinished_group":      # a writer killed before the group's last attribute
        with h5py.File(store, "a") as fh:
            del fh[group].attrs["finished"]
    elif damage == "missing_group":       # the row survived, its traces did not
        with h5py.File(store, "a") as fh:
            del fh[group]
    elif damage == "empty_list_record":
        record.write_text("[]")
    else:
        record.write_bytes(b"\x00\x01{")
    lines = []
    again = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=lines.append)
    assert len(lines) == 1 and "step-70" in lines[0]        # only the damaged row is recomputed
    cols = ["test_id", "ga_db", "da_min_db", "ma_db"]
    pd.testing.assert_frame_equal(first[cols], again[cols])
    with h5py.File(store, "r") as fh:
        assert fh[group].attrs["finished"] == json.loads(record.read_text())["spec_key"]


@pytest.mark.parametrize("damage", ["truncate_store", "garbage_store"])
def test_unreadable_store_is_moved_aside(tmp_path, plant, damage, capsys):
    first = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None)
    store = tmp_path / "short" / "runs.h5"
    data = store.read_bytes()
    store.write_bytes(data[:1000] if damage == "truncate_store" else b"\x89HDF\r\n\x1a\n" + b"garbage" * 50)
    lines = []
    again = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=lines.append)
    assert len(lines) == 3                                   # every run's traces were in it: recomputed
    err = capsys.readouterr().err
    assert "unreadable trace store" in err and "moved aside to runs.h5.corrupt-" in err
    aside = list((tmp_path / "short").glob("runs.h5.corrupt-*"))
    assert len(aside) == 1 and aside[0].stat().st_size == (1000 if damage == "truncate_store" else 358)
    cols = ["test_id", "ga_db", "da_min_db", "ma_db"]
    pd.testing.assert_frame_equal(first[cols], again[cols])
    from benchmark.store import TraceStore

    assert len(TraceStore(tmp_path / "short").run_ids()) == 3


@pytest.mark.parametrize("content, expected", [
    (b"", "found an empty file"),
    (b"\x00\xff" * 40, "a summary table written by 'run'"),
    (b"x,y\n1,2\n", "field 'suite': a summary table written by 'run' (columns"),
])
def test_check_on_a_bad_summary(tmp_path, content, expected):
    (tmp_path / "level1").mkdir()
    (tmp_path / "level1" / "summary.csv").write_bytes(content)
    r = cli("check", "level1", "--results", str(tmp_path))
    one_line(r, f"error: {tmp_path / 'level1' / 'summary.csv'}: field ")
    assert expected in r.stderr


@pytest.mark.parametrize("args, start", [
    (["run", "level1", "--seed", "-1"], "error: --seed -1: expected a non-negative integer"),
    (["run", "level1", "--seed", "one"], "error: argument --seed: invalid int value: 'one'"),
    (["inverse", "--order", "-1"], "error: --order -1: expected a positive number of poles"),
    (["run", "level1", "--residual-bound", "0"], "error: --residual-bound 0.0: expected a positive finite"),
    (["run", "level1", "--residual-bound", "-1"], "error: --residual-bound -1.0: expected a positive finite"),
    (["run", "level1", "--residual-bound", "nan"], "error: --residual-bound nan: expected a positive finite"),
    (["run", "level1", "--algorithm", "baseline", "--algorithm", "baseline"],
     "error: --algorithm baseline: expected each algorithm once (it is given twice)"),
    (["run", "level1", "--algorithm", "anbdo-multiq", "--param", "baseline.alpha=0.9"],
     "error: --param baseline.alpha=0.9: expected a parameter of a selected algorithm; 'baseline' is not "
     "selected (--algorithm anbdo-multiq)"),
    (["run"], "error: the following arguments are required: suite"),
])
def test_bad_options(args, start):
    one_line(cli(*args), start)


def test_output_into_a_closed_pipe(tmp_path):
    cmd = (f"{sys.executable} -m benchmark run level1 --algorithm baseline --no-traces --out {tmp_path} | head -1")
    env = {k: v for k, v in os.environ.items() if k != "ARB_GIPSA_DIR"}
    r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], cwd=REPO, capture_output=True, text=True, env=env,
                       timeout=300)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.stdout.count("\n") == 1


# --------------------------------------------------------------------------- path safety
@pytest.mark.parametrize("name", ["../../escaped", "", "..", "a/b", ".hidden/../x"])
def test_suite_name_cannot_leave_out(tmp_path, plant, name):
    suite = Suite.from_data(suite_data(name=name), origin="x.toml")
    with pytest.raises(ConfigError, match=r"field 'suite.name': an identifier"):
        run_suite(suite, ["baseline"], plant=plant, out=tmp_path / "out", progress=None)
    assert not (tmp_path / "escaped").exists() and not any((tmp_path).glob("out/*"))


# --------------------------------------------------------------------------- silently ignored before
def test_unknown_suite_default_is_refused(tmp_path, plant):
    data = suite_data()
    data["algorithm_defaults"]["nn"] = 1
    suite = Suite.from_data(data, origin="tests/x.toml")
    with pytest.raises(ConfigError, match=r"field 'algorithm_defaults.nn': a parameter of a registered algorithm"):
        run_suite(suite, ["baseline"], plant=plant, out=tmp_path, progress=None)


def test_scoped_suite_defaults_reach_only_their_algorithm():
    """``[algorithm_defaults.<name>]``: hdd_quick's afc-unknown-plant ``alpha = 4e-4`` once reached
    anbdo-multiq's Q damping and refused the whole default sweep (alpha_min 0.88 > alpha 0.0004)."""
    from benchmark.runner import AlgorithmChoice, check_algorithm_defaults, effective_params
    data = suite_data()
    data["algorithm_defaults"]["afc-unknown-plant"] = {"alpha": 4e-4, "beta": 0.999998}
    suite = Suite.from_data(data, origin="tests/x.toml")
    check_algorithm_defaults(suite)
    assert effective_params(suite, AlgorithmChoice("afc-unknown-plant")) == {"alpha": 4e-4, "beta": 0.999998}
    assert effective_params(suite, AlgorithmChoice("anbdo-multiq")) == {"n": 1}
    assert effective_params(suite, AlgorithmChoice("afc-unknown-plant", {"alpha": 1e-5}))["alpha"] == 1e-5


def test_scoped_suite_defaults_take_arrays_of_numbers_as_tuples():
    """A tuple parameter in ``[algorithm_defaults.<name>]`` is a TOML array of numbers (level 3's
    damping schedule); an array of anything else is refused in one line."""
    from benchmark.runner import AlgorithmChoice, effective_params
    scoped = load_suite("level3").algorithm_defaults["anbdo-multiq"]
    assert scoped["alpha_breaks_hz"] == (72.0, 75.0) and scoped["alpha_breaks"] == (0.88, 0.62)
    data = suite_data()
    data["algorithm_defaults"]["anbdo-multiq"] = {"init_hz": [60, 80.5]}
    suite = Suite.from_data(data, origin="tests/x.toml")
    assert effective_params(suite, AlgorithmChoice("anbdo-multiq"))["init_hz"] == (60, 80.5)
    data["algorithm_defaults"]["anbdo-multiq"] = {"init_hz": ["60", 80.5]}
    with pytest.raises(ConfigError, match=r"field 'algorithm_defaults.anbdo-multiq.init_hz': expected a number, "
                                          r"string, boolean or an array of numbers"):
        Suite.from_data(data, origin="tests/x.toml")


@pytest.mark.parametrize("table, message", [
    ({"nope-algo": {"alpha": 0.9}}, r"field 'algorithm_defaults.nope-algo': a table named after a registered algorithm"),
    ({"anbdo-multiq": {"excitation_rms": 1.0}}, r"field 'algorithm_defaults.anbdo-multiq.excitation_rms': a parameter of anbdo-multiq"),
])
def test_scoped_suite_defaults_are_checked(tmp_path, plant, table, message):
    data = suite_data()
    data["algorithm_defaults"].update(table)
    suite = Suite.from_data(data, origin="tests/x.toml")
    with pytest.raises(ConfigError, match=message):
        run_suite(suite, ["baseline"], plant=plant, out=tmp_path, progress=None)


@pytest.mark.parametrize("shape", [(2, 13), (26, 26)])
def test_mat_variable_of_the_wrong_shape(tmp_path, shape):
    path = tmp_path / "m.mat"
    scipy.io.savemat(path, {"B": np.ones(shape)})
    with pytest.raises(ConfigError, match=rf"field 'B': a vector \(1 x n or n x 1\), found a "
                                          rf"{shape[0]} x {shape[1]} array"):
        load_mat_vector(path, "B")
    scipy.io.savemat(path, {"B": np.ones((1, 13))})
    assert load_mat_vector(path, "B").shape == (13,)


# --------------------------------------------------------------------------- exit codes, copies, modes
class _Saturating(Algorithm):
    """Plain-Python test algorithm: a huge static gain that drives the control into its limits."""

    name = "test-saturating"
    summary = "tests only"
    defaults = {"g": 1e6, "fail": False}

    def reset(self, context):
        if self.params["fail"]:
            raise RuntimeError("cannot start")

    def step(self, k, y, u_prev):
        return -self.params["g"] * y


@pytest.fixture
def saturating():
    register_algorithm(_Saturating)
    yield "test-saturating"
    _ALGORITHMS.pop("test-saturating", None)


def test_every_row_failed_exits_non_zero(tmp_path):
    r = cli("run", "level1", "--algorithm", "baseline", "--test", "step-50", "--param", "baseline.x=1",
            "--out", str(tmp_path))
    one_line(r, "error: unknown parameter of algorithm baseline 'x'")
    suite = tmp_path / "long.toml"
    text = (REPO / "scenarios" / "level1.toml").read_text().replace('name = "level1"', 'name = "long"')
    suite.write_text(text.replace("duration = 30.0", "duration = 120.0"))  # longer than the noise record
    from conftest import official_dir

    folder = official_dir()
    if folder is None:
        pytest.skip("needs the official noise record (its length makes the failure)")
    env = dict(os.environ, ARB_GIPSA_DIR=str(folder))
    r = subprocess.run([sys.executable, "-m", "benchmark", "run", str(suite), "--algorithm", "baseline",
                        "--no-traces", "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert "14 of 14 run(s) failed; see the error column (exit status 3)" in r.stdout


def test_saturated_loop_is_flagged(tmp_path, plant, saturating):
    frame = run_suite(short_suite(), ["baseline", "test-saturating"], plant=plant, out=tmp_path, progress=None,
                      config=RunConfig(compiled=False), tests=["step-70"])
    sat = frame[frame["algorithm"] == "test-saturating"].iloc[0]
    base = frame[frame["algorithm"] == "baseline"].iloc[0]
    assert base["health"] == "ok" and base["saturated_pct"] == 0.0
    assert sat["health"] in ("saturated", "diverged") and sat["saturated_pct"] > 10.0
    md = (tmp_path / "short" / "summary.md").read_text()
    assert "## Runs not healthy" in md or sat["health"] == "diverged"


def test_same_name_suite_from_another_file_is_refused(tmp_path, plant):
    run_suite(Suite.from_data(short_suite().to_data(), origin=str(tmp_path / "a.toml")), ["baseline"], plant=plant,
              out=tmp_path / "r", progress=None, tests=["step-70"])
    copy = Suite.from_data(short_suite().to_data(), origin=str(tmp_path / "b.toml"))
    with pytest.raises(ConfigError, match=r"spec.json: field 'suite_source': results of suite 'short' from "
                                          r".*b.toml; the folder holds results of a suite of the same name from "
                                          r".*a.toml \(use --out elsewhere, or --fresh to replace them\)"):
        run_suite(copy, ["baseline"], plant=plant, out=tmp_path / "r", progress=None, tests=["step-70"])
    run_suite(copy, ["baseline"], plant=plant, out=tmp_path / "r", progress=None, tests=["step-70"],
              config=RunConfig(resume=False))     # --fresh replaces them


def test_result_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "x.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "x.txt").stat().st_mode) == 0o644


# --------------------------------------------------------------------------- iterating with the CLI
def test_run_one_test_merges_with_the_rows_already_there(tmp_path, plant, saturating):
    run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None)
    lines = []
    frame = run_suite(short_suite(), ["test-saturating"], plant=plant, out=tmp_path, progress=lines.append,
                      tests=["change-A"], config=RunConfig(compiled=False))
    assert len(lines) == 1                                     # one new run
    assert sorted(zip(frame["algorithm"], frame["test_id"])) == sorted(
        [("baseline", "step-70"), ("baseline", "change-A"), ("baseline", "chirp-50to60"),
         ("test-saturating", "change-A")])
    assert frame["computed_at"].str.match(r"\d{4}-\d\d-\d\dT").all()
    on_disk = pd.read_csv(tmp_path / "short" / "summary.csv")
    assert len(on_disk) == 4
    spec = json.loads((tmp_path / "short" / "spec.json").read_text())
    assert [a["name"] for a in spec["algorithms"]] == ["baseline", "test-saturating"]
    fresh = run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None, tests=["step-70"],
                      config=RunConfig(resume=False))
    assert list(fresh["test_id"]) == ["step-70"]              # --fresh starts over


def test_unknown_test_id(tmp_path, plant):
    with pytest.raises(UnknownNameError, match="unknown test of suite short 'step-71'; known: change-A, chirp-50to60, step-70"):
        run_suite(short_suite(), ["baseline"], plant=plant, out=tmp_path, progress=None, tests=["step-71"])


def test_check_accepts_a_suite_path(tmp_path):
    r = cli("run", "level1", "--algorithm", "baseline", "--no-traces", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    rules = tmp_path / "rules.toml"
    rules.write_text('[[rule]]\nsuite = "level1"\nalgorithm = "baseline"\nmetric = "ga_db"\nmin = -1e-9\nmax = 1e-9\n')
    ok = cli("check", str(REPO / "scenarios" / "level1.toml"), "--results", str(tmp_path), "--thresholds", str(rules))
    assert ok.returncode == 0 and "level1: ok" in ok.stdout, ok.stdout + ok.stderr


# --------------------------------------------------------------------------- parameter ranges
class _Ranged(Algorithm):
    name = "test-ranged"
    summary = "tests only"
    defaults = {"m": 2, "df_hz": 0.5, "paa": "rls", "init_hz": ()}
    parameter_docs = {
        "m": Param("delay compensated", "samples", 1, 8),
        "df_hz": Param("table step", "Hz", 0.05, 5.0),
        "paa": Param("adaptation", choices=("rls", "oe")),
        "init_hz": Param("initial tones", "Hz", 0.0, None, open_low=True),
    }

    def reset(self, context):
        pass

    def step(self, k, y, u_prev):
        return 0.0


@pytest.mark.parametrize("params, message", [
    ({"m": 1000000}, r"algorithm test-ranged: field 'm': in \[1, 8\] samples, got 1000000"),
    ({"df_hz": 1e-6}, r"field 'df_hz': in \[0.05, 5\] Hz, got 1e-06"),
    ({"paa": "lms"}, r"field 'paa': one of rls, oe, got 'lms'"),
    ({"init_hz": (50.0, -3.0)}, r"field 'init_hz': in \(0, inf\) Hz, got \(50.0, -3.0\)"),
    ({"log_interval": 0}, r"field 'log_interval': in \[1, 1e\+09\] samples, got 0"),
])
def test_out_of_range_parameters_are_refused_up_front(params, message):
    with pytest.raises(ConfigError, match=message):
        _Ranged(**params)
    assert _Ranged(m=8, df_hz=5.0, paa="oe", init_hz=(1.0,)).params["m"] == 8


def test_list_params_prints_meaning_unit_range():
    r = cli("list", "--params", "baseline")
    assert r.returncode == 0
    line = next(l for l in r.stdout.splitlines() if l.strip().startswith("log_interval"))
    assert "samples" in line and "[1, 1e+09]" in line and "logged diagnostics" in line


def test_unbuildable_settings_are_one_refusal(tmp_path, plant, saturating):
    with pytest.raises(ConfigError, match=r"algorithm test-saturating\[fail=True\]: field 'parameters': settings it "
                                          r"can be built with on plant gipsa-active-suspension \(RuntimeError: "
                                          r"cannot start\)"):
        run_suite(short_suite(), [AlgorithmChoice("test-saturating", {"fail": True})], plant=plant, out=tmp_path,
                  progress=None)
    assert not (tmp_path / "short" / "runs").exists()


def test_observer_with_a_huge_gain_is_flagged_saturated(tmp_path):
    """``--param q_gain=1e6`` gave GA -75 dB as an ordinary row; it is now flagged."""
    r = cli("run", "level1", "--algorithm", "anbdo-multiq", "--param", "q_gain=1e6", "--test", "step-70",
            "--no-traces", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "1 run(s) not healthy (saturated or diverged)" in r.stdout
    row = pd.read_csv(tmp_path / "level1" / "summary.csv").iloc[0]
    assert row["health"] == "saturated" and row["saturated_pct"] > 10 and row["ga_db"] < -20


def test_progress_bar_shows_count_and_eta():
    import io

    from benchmark.cli import progress_bar

    stream = io.StringIO()
    bar = progress_bar("level1", enabled=True, stream=stream)
    for done in (0, 2, 4):
        bar(done, 4)
    bar.close()
    err = stream.getvalue()
    assert "level1:   0%" in err and "0/4 [00:00<?" in err and "level1: 100%" in err and "4/4" in err
    assert err.endswith("\n")   # the bar is left on its own line


@pytest.mark.parametrize("param, start", [
    ("inverse=bad", "error: algorithm anbdo-multiq: field 'inverse': one of hinf, ls, got 'bad'"),
    ("inverse_file=/nonexistent/inv.mat", "error: /nonexistent/inv.mat: field '(file)': file not found"),
    ("prefilter_hi_hz=500", "error: algorithm anbdo-multiq: field 'prefilter_lo_hz': prefilter_lo_hz < "
                            "prefilter_hi_hz < fs/2 on plant gipsa-active-suspension"),
    ("prefilter_order=50", "error: algorithm anbdo-multiq: field 'prefilter_order': in [0, 12], got 50"),
    ("alpha_table_df_hz=1e-6", "error: algorithm anbdo-multiq: field 'alpha_table_df_hz': in 0 | [0.05, inf) Hz"),
    ("m=1000000", "error: algorithm anbdo-multiq: field 'm': in [1, 10] samples, got 1000000"),
])
def test_observer_settings_refused_before_the_sweep(tmp_path, param, start):
    r = cli("run", "level1", "--algorithm", "anbdo-multiq", "--param", param, "--out", str(tmp_path))
    one_line(r, start)
    assert not (tmp_path / "level1" / "runs").exists()      # no error rows: one refusal


def test_not_applicable_rows_are_not_failures(tmp_path):
    """An algorithm that cannot work on the plant gives rows saying why, and run still exits 0."""
    r = cli("run", "level1", "--algorithm", "afc-unknown-plant", "--test", "step-50", "--no-traces",
            "--out", str(tmp_path))
    assert r.returncode == 0, (r.returncode, r.stderr)
    assert "1 row(s) not applicable" in r.stdout
    row = pd.read_csv(tmp_path / "level1" / "summary.csv").iloc[0]
    assert row["health"] == "not-applicable" and row["error"].startswith("not applicable: algorithm afc-unknown-plant")
