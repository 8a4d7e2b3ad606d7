"""Loop margins against analytic cases, and the describe command."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.loop_analysis import loop_margins
from benchmark.lti import DiscreteTF

FS = 1000.0


def test_discrete_integrator_loop_analytic():
    """L = k z^-1 / (1 - z^-1): |L| = 1 at 2 sin(w/2) = k, phase -90 - w/2 deg, -180 at Nyquist."""
    k = 0.5
    g = DiscreteTF([0.0, k], [1.0, -1.0], FS)
    c = DiscreteTF([1.0], [1.0], FS)
    m = loop_margins(g, c)
    w = 2 * math.asin(k / 2)
    assert m.crossover_hz == pytest.approx(w * FS / (2 * math.pi), rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(90 - math.degrees(w) / 2, abs=1e-6)
    assert m.gain_margin_hz == pytest.approx(FS / 2) and m.gain_margin_db == pytest.approx(20 * math.log10(2 / k))
    # |S| = |1 - z^-1| / |1 - (1 - k) z^-1| peaks at Nyquist: 2 / (2 - k)
    assert m.sensitivity_peak_db == pytest.approx(20 * math.log10(2 / (2 - k)), abs=1e-3)


def test_loop_without_phase_crossover_has_infinite_gain_margin():
    g = DiscreteTF([0.2], [1.0, -0.5], FS)   # first-order lag without delay: phase > -180 everywhere
    m = loop_margins(g, DiscreteTF([1.0], [1.0], FS))
    assert math.isinf(m.gain_margin_db) and math.isnan(m.crossover_hz)


def test_describe_command():
    r = subprocess.run([sys.executable, "-m", "benchmark", "describe", "test-stage"], capture_output=True,
                       text=True, cwd=Path(__file__).resolve().parents[1], timeout=120)
    assert r.returncode == 0, r.stderr
    values = {line.split()[0]: line for line in r.stdout.splitlines()[1:]}
    assert "2500" in values["fs_hz"] and "input" in values["disturbance_entry"]
    pm = float(r.stdout.split("phase margin")[1].split()[0])
    fc = float(r.stdout.split("crossover")[1].split()[0])
    assert 40.0 < pm < 43.0 and fc == pytest.approx(30.0, rel=0.01)


def test_describe_conditionally_stable_loop_shows_the_margin_above_crossover():
    """A PID around a double integrator: the smallest gain margin is a decrease below fc."""
    r = subprocess.run([sys.executable, "-m", "benchmark", "describe", "wafer-stage"], capture_output=True,
                       text=True, cwd=Path(__file__).resolve().parents[1], timeout=120)
    assert r.returncode == 0, r.stderr
    below = float(r.stdout.split("gain margin ")[1].split()[0])
    above = float(r.stdout.split("gain margin above fc")[1].split()[0])
    assert below < 0 < above and 8.0 < above < 14.0
