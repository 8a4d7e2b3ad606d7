"""The command line: one-line errors with status 2, run, list and check."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def cli(*args, env=None):
    full_env = dict(os.environ, **(env or {}))
    full_env.pop("ARB_GIPSA_DIR", None) if env is None else None
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=REPO, capture_output=True,
                          text=True, env=full_env, timeout=300)


def test_list():
    r = cli("list")
    assert r.returncode == 0
    assert "baseline" in r.stdout and "gipsa-active-suspension" in r.stdout and "level3" in r.stdout


@pytest.mark.parametrize("args, message", [
    (["run", "level9"], "error: unknown suite 'level9'; known: hdd, hdd_quick, level1, level2, level3, wafer"),
    (["run", "level1", "--algorithm", "nope"], "error: unknown algorithm 'nope'; known: "),
    (["run", "level1", "--plant", "hdd"], "error: unknown plant 'hdd'; known: gipsa-active-suspension"),
    (["run", "level1", "--param", "alpha=0.9", "--algorithm", "baseline"], "error: --param"),
    (["run", "level1", "--plant-data", "/nonexistent"], "error: /nonexistent: field '(folder)'"),
    (["check", "level1", "--results", "/nonexistent"], "error: /nonexistent/level1/summary.csv"),
])
def test_bad_input_is_one_line(args, message):
    r = cli(*args)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(message), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_run_and_check(tmp_path):
    r = cli("run", "level1", "--algorithm", "baseline", "--out", str(tmp_path), "--no-traces")
    assert r.returncode == 0, r.stderr
    assert "step-95" in r.stdout and "summary.csv" in r.stdout and "model: own" in r.stdout
    baseline_rules = tmp_path / "baseline.toml"
    baseline_rules.write_text("".join(
        f'[[rule]]\nsuite = "level1"\nalgorithm = "baseline"\nmetric = "{m}"\nmin = -1e-9\nmax = 1e-9\n'
        for m in ("ga_db", "da_min_db", "ma_db")))
    ok = cli("check", "level1", "--results", str(tmp_path), "--thresholds", str(baseline_rules))
    assert ok.returncode == 0 and "level1: ok" in ok.stdout, ok.stdout
    # the repository's rules also bound algorithms that were not run: a missing result fails
    missing = cli("check", "level1", "--results", str(tmp_path))
    assert missing.returncode == 1 and "no matching result row" in missing.stdout
    strict = tmp_path / "strict.toml"
    strict.write_text('[[rule]]\nsuite = "level1"\nalgorithm = "baseline"\nkind = "simple_step"\n'
                      'metric = "ga_db"\nmin = 1.0\n')
    bad = cli("check", "level1", "--results", str(tmp_path), "--thresholds", str(strict))
    assert bad.returncode == 1
    assert bad.stdout.count("VIOLATION") == 10 and "step-95 ga_db = 0" in bad.stdout


def test_inverse_report_own_model():
    r = cli("inverse", "--order", "23")
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if l.startswith("designed:"))
    err = float(line.split("max|MP - z^-2| = ")[1].split()[0])
    assert "order 23" in line and err < 0.1


def test_bias_table_rls_biased_oe_not():
    """Without the band-pass prefilter, RLS alone is biased by Hz; the OE stage removes it."""
    r = cli("bias", "--param", "prefilter_order=0")
    assert r.returncode == 0, r.stderr
    rows = {line.split("|")[1].strip(): [float(v) for v in line.split("|")[2:-1]]
            for line in r.stdout.splitlines() if line.startswith("| step-")}
    assert len(rows) == 10
    for test_id, (true, rls, rls_err, oe, oe_err) in rows.items():
        assert abs(oe_err) < 0.05, (test_id, oe_err)
    assert rows["step-50"][2] > 1.0 and rows["step-95"][2] > 1.0
