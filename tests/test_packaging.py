"""Packaging: the wheel carries the plants and suites, and runs from another directory."""
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(out), str(REPO)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    (path,) = out.glob("arb_bench-*.whl")
    return path


def test_wheel_holds_every_plant_and_suite(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder, target in (("plants", "benchmark/data/plants"), ("scenarios", "benchmark/data/scenarios")):
        files = sorted((REPO / folder).rglob("*.toml"))
        assert files
        for f in files:
            assert f"{target}/{f.relative_to(REPO / folder).as_posix()}" in names, f
    assert "benchmark/plants/gipsa.py" in names and "benchmark/plants/rigid_body.py" in names


def test_installed_wheel_runs_from_another_directory(wheel, tmp_path):
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                        str(wheel)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARB_")}
    env["PYTHONPATH"] = str(target)
    where = subprocess.run([sys.executable, "-c", "import benchmark, benchmark.config as c; "
                            "print(benchmark.__file__); print(c.data_dir('plants'))"],
                           cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert where.returncode == 0, where.stderr
    module_file, plants = where.stdout.split()
    assert Path(module_file).is_relative_to(target) and Path(plants).is_relative_to(target)
    r = subprocess.run([sys.executable, "-m", "benchmark", "run", "level1", "--algorithm", "baseline",
                        "--no-traces", "--out", str(work / "results")], cwd=work, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (work / "results" / "level1" / "summary.csv").is_file()
    listing = subprocess.run([sys.executable, "-m", "benchmark", "list"], cwd=work, env=env,
                             capture_output=True, text=True, timeout=120)
    assert "gipsa-active-suspension" in listing.stdout and "test-stage" in listing.stdout
    assert "level1" in listing.stdout
