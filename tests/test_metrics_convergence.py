"""Windowed 3-sigma and convergence time (benchmark.metrics): known answers."""
import math

import numpy as np
import pytest

from benchmark import metrics as m


# --------------------------------------------------------------------------- windowed 3 sigma
def test_window_three_sigma_of_a_sine_is_3_over_sqrt2_amplitude():
    fs = 2500.0
    t = np.arange(5000) / fs
    y = 2e-7 * np.sin(2 * np.pi * 40.0 * t) + 5.0      # whole periods in [1, 2) s; the mean is removed
    assert m.window_three_sigma(y, fs, 1.0, 2.0) == pytest.approx(3 * 2e-7 / math.sqrt(2), rel=1e-9)


def test_window_three_sigma_uses_the_module_window_convention():
    y = np.zeros(100)
    y[10] = 1.0                                          # sample 10 is at t = 0.1 s at fs = 100 Hz
    assert m.window_three_sigma(y, 100.0, 0.11, 0.5) == 0.0
    inside = m.window_three_sigma(y, 100.0, 0.1, 0.5)    # 40 samples, one of them 1
    assert inside == pytest.approx(3 * math.sqrt(1 / 40 - 1 / 1600), rel=1e-12)


def test_window_three_sigma_reduction_reproduces_the_seed_18hz_number():
    # 1.764e-7 m -> 4.8e-8 m is the seed's 72.8 % (2015, section 4)
    fs = 1000.0
    t = np.arange(2000) / fs
    base = np.sin(2 * np.pi * 10.0 * t) * math.sqrt(2) / 3
    red = m.window_three_sigma_reduction_pct(1.764e-7 * base, 4.8e-8 * base, fs, 0.0, 2.0)
    assert red == pytest.approx(100 * (1 - 4.8e-8 / 1.764e-7), rel=1e-12)
    assert round(red, 1) == 72.8


def test_window_three_sigma_errors_are_one_line():
    with pytest.raises(ValueError, match="window out of order"):
        m.window_three_sigma(np.ones(10), 10.0, 0.5, 0.2)
    with pytest.raises(ValueError, match="y"):
        m.window_three_sigma(np.ones(10), 10.0, 0.0, 2.0)     # record shorter than the window
    with pytest.raises(ValueError, match="zero standard deviation"):
        m.window_three_sigma_reduction_pct(np.ones(20), np.zeros(20), 10.0, 0.0, 1.0)


# --------------------------------------------------------------------------- convergence time
def test_convergence_is_the_first_sample_after_which_the_estimate_stays_within():
    est = [30.0, 20.5, 18.2, 17.9, 18.6, 18.1, 18.0]    # leaves the band at row 4, back for good at 5
    assert m.convergence_time_samples(est, 18.0, 0.5) == 5.0
    assert m.convergence_time_samples(est, 18.0, 0.7) == 2.0


def test_convergence_counts_from_start_and_scales_with_the_log_interval():
    est = np.r_[np.full(10, 60.0), np.full(10, 40.0)]   # rows 10.. within: sample 10 * 25 = 250
    assert m.convergence_time_samples(est, 40.0, 0.1, interval=25) == 250.0
    assert m.convergence_time_samples(est, 40.0, 0.1, interval=25, start=100) == 150.0
    # estimates after `end` (e.g. once the tone is switched off) are ignored
    est_off = np.r_[est, np.full(5, 90.0)]
    assert m.convergence_time_samples(est_off, 40.0, 0.1, interval=25) == math.inf
    assert m.convergence_time_samples(est_off, 40.0, 0.1, interval=25, end=500) == 250.0


def test_convergence_of_an_exponential_approach_matches_the_analytic_time():
    # f(k) = 40 + 50 exp(-k / 200): within 0.5 Hz from k = 200 ln(100) = 921.03, i.e. sample 922
    k = np.arange(3000)
    est = 40.0 + 50.0 * np.exp(-k / 200.0)
    assert m.convergence_time_samples(est, 40.0, 0.5) == 922.0


def test_convergence_of_several_tones_and_of_more_estimates_than_tones():
    est = np.array([[55.0, 70.0], [41.0, 52.0], [40.1, 53.2], [39.9, 53.0]])
    assert m.convergence_time_samples(est, [40.0, 53.0], 0.3) == 2.0
    assert m.convergence_time_samples(est, [53.0, 40.0], 0.3) == 2.0      # order of the truth is free
    # r < n (seed eq. 38): the true tone found by one estimate, the other free
    over = np.array([[30.0, 70.0], [39.0, 65.0], [40.05, 61.0], [39.98, 77.0]])
    assert m.convergence_time_samples(over, 40.0, 0.1) == 2.0


def test_convergence_requiring_every_estimate_to_match_a_tone():
    # n = 1 on a signal with a weaker second component (18 Hz) it is not set for: converged once
    # the estimate is at 40 Hz (the "truth" rule would wait for 18 Hz forever)
    est = [55.0, 47.0, 40.3, 40.1, 39.95]
    assert m.convergence_time_samples(est, [40.0, 18.0], 0.5, require="estimates") == 2.0
    assert m.convergence_time_samples(est, [40.0, 18.0], 0.5) == math.inf
    # both estimates near the same tone do not count as finding two under "truth"
    twin = np.array([[40.0, 40.1], [40.0, 53.0]])
    assert m.convergence_time_samples(twin, [40.0, 53.0], 0.2) == 1.0
    assert m.convergence_time_samples(twin, [40.0, 53.0], 0.2, require="estimates") == 0.0
    with pytest.raises(ValueError, match="require must be"):
        m.convergence_time_samples(est, 40.0, 0.5, require="all")


def test_convergence_nan_is_never_within_and_never_converged_is_inf():
    assert m.convergence_time_samples([np.nan, 18.0, 18.0], 18.0, 0.1) == 1.0
    assert m.convergence_time_samples([18.0, 18.0, np.nan], 18.0, 0.1) == math.inf
    assert m.convergence_time_samples([18.0, 18.0], 18.0, 0.1) == 0.0


@pytest.mark.parametrize("kwargs, match", [
    ({"tol_hz": 0.0}, "tol_hz must be > 0"),
    ({"tol_hz": 0.1, "interval": 0}, "interval must be >= 1"),
    ({"tol_hz": 0.1, "start": -1}, "start must be >= 0"),
    ({"tol_hz": 0.1, "start": 2, "end": 2}, "end must be an integer sample after start"),
    ({"tol_hz": 0.1, "start": 10}, "no estimate is logged"),
    ({"tol_hz": 0.1, "start": 1.5}, "start must be an integer"),
])
def test_convergence_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        m.convergence_time_samples([18.0, 18.0, 18.0], 18.0, **kwargs)


def test_convergence_bad_shapes():
    with pytest.raises(ValueError, match="estimates_hz must be"):
        m.convergence_time_samples(np.zeros((2, 2, 2)), 18.0, 0.1)
    with pytest.raises(ValueError, match="true_hz must be"):
        m.convergence_time_samples([18.0], [], 0.1)
