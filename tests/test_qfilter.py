"""Tests of benchmark.qfilter: Q-filter designs of the narrow-band DOB.

References: Chen & Tomizuka 2013 (EJC, eqs. 9-22, Appendix) and 2015 (IJACSP,
eqs. 3-13, 37, Example 1, Figs. 2-6 case study).
"""
from __future__ import annotations

from math import comb

import numpy as np
import pytest
import scipy.signal as sig
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from benchmark import qfilter as qf

NOTCH_TOL = 1e-9
RNG_SEED = 20150226


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def random_tones(rng: np.random.Generator, n: int, spacing: float = 0.05,
                 edge: float = 0.05) -> np.ndarray:
    """n frequencies in (edge, pi-edge) with pairwise spacing >= spacing."""
    while True:
        w = np.sort(rng.uniform(edge, np.pi - edge, n))
        if n == 1 or np.min(np.diff(w)) >= spacing:
            return w


def random_cases(count: int, ms=range(1, 5)) -> list[tuple[np.ndarray, float, int]]:
    rng = np.random.default_rng(RNG_SEED)
    cases = []
    for i in range(count):
        n = 1 + i % 3
        w = random_tones(rng, n)
        alpha = float(rng.uniform(0.8, 0.999))
        m = list(ms)[i % len(ms)]
        cases.append((w, alpha, m))
    return cases


CASES = random_cases(24)
CASES_ID = [f"n{c[0].size}-m{c[2]}-a{c[1]:.3f}" for c in CASES]


def notch_error(blocks, m, w) -> float:
    """max_i |1 - e^{-j m w_i} Q(e^{-j w_i})| evaluated on the cascade."""
    return float(np.max(np.abs(qf.sensitivity_response(blocks, m, w))))


def max_pole_radius(blocks) -> float:
    p = qf.blocks_poles(blocks)
    return float(np.max(np.abs(p))) if p.size else 0.0


def pad(p, size):
    out = np.zeros(size)
    out[: len(p)] = p
    return out


def assert_same_poly(p, q, rtol=1e-10):
    size = max(len(p), len(q))
    p, q = pad(p, size), pad(q, size)
    scale = max(np.max(np.abs(p)), np.max(np.abs(q)), 1e-300)
    assert np.max(np.abs(p - q)) <= rtol * scale, (p, q)


def hz_to_w(f, ts):
    return 2.0 * np.pi * f * ts


# --------------------------------------------------------------------------
# input validation
# --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call, word",
    [
        (lambda: qf.disturbance_polynomial([0.0]), "omegas"),
        (lambda: qf.disturbance_polynomial([np.pi]), "omegas"),
        (lambda: qf.disturbance_polynomial([0.5, 4.0]), "omegas"),
        (lambda: qf.disturbance_polynomial([]), "omegas"),
        (lambda: qf.disturbance_polynomial([np.nan]), "omegas"),
        (lambda: qf.direct_q([0.5], 1.0, 2), "alpha"),
        (lambda: qf.direct_q([0.5], 0.0, 2), "alpha"),
        (lambda: qf.multi_q([0.5], -0.3, 2), "alpha"),
        (lambda: qf.direct_q([0.5], True, 2), "alpha"),
        (lambda: qf.direct_q([0.5], 0.9, -1), "m"),
        (lambda: qf.direct_q([0.5], 0.9, 1.5), "m"),
        (lambda: qf.fir_q([0.5], True), "m"),
        (lambda: qf.multi_q([0.5], 0.9, 2, q0_blocks=-1), "q0_blocks"),
        (lambda: qf.multi_q([0.5], 0.9, 2, q0_blocks=1.0), "q0_blocks"),
        (lambda: qf.damped([1.0, 2.0], 1.2), "alpha"),
        (lambda: qf.sensitivity_factor([1.0], [0.0, 1.0], 1), "a[0]"),
        (lambda: qf.frequencies_from_params([]), "theta"),
        (lambda: qf.frequencies_from_params([0.1], on_invalid="x"), "on_invalid"),
        (lambda: qf.blocks_to_sos([]), "blocks"),
        (lambda: qf.q_blocks_from_params([0.1], 0.9, 1, design="iir"), "design"),
    ],
)
def test_invalid_inputs_raise_named_value_error(call, word):
    with pytest.raises(ValueError) as exc:
        call()
    msg = str(exc.value)
    assert word in msg and "\n" not in msg


# --------------------------------------------------------------------------
# disturbance polynomial and parameter maps
# --------------------------------------------------------------------------
def test_disturbance_polynomial_single_tone():
    w = 0.7
    a = qf.disturbance_polynomial([w])
    np.testing.assert_allclose(a, [1.0, -2.0 * np.cos(w), 1.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_disturbance_polynomial_is_mirror_symmetric_with_tone_roots(n):
    rng = np.random.default_rng(n)
    w = random_tones(rng, n)
    a = qf.disturbance_polynomial(w)
    assert a.size == 2 * n + 1 and a[0] == 1.0
    assert np.array_equal(a, a[::-1])
    x = np.exp(-1j * w)  # A(z^-1) vanishes at z = e^{+-j w_i}
    assert np.max(np.abs(np.polyval(a[::-1], x))) < 1e-12
    assert np.max(np.abs(np.polyval(a[::-1], np.conj(x)))) < 1e-12


def test_params_two_tones_closed_form():
    w1, w2 = 0.4, 1.3
    c1, c2 = np.cos(w1), np.cos(w2)
    theta = qf.params_from_frequencies([w1, w2])
    # (1 - 2c1 x + x^2)(1 - 2c2 x + x^2) = 1 - 2(c1+c2) x + (2 + 4 c1 c2) x^2 - ...
    np.testing.assert_allclose(theta, [-2 * (c1 + c2), 2 + 4 * c1 * c2], rtol=1e-14)
    np.testing.assert_allclose(qf.params_to_polynomial(theta), qf.disturbance_polynomial([w1, w2]),
                               rtol=0, atol=1e-14)


@pytest.mark.parametrize("case", range(30))
def test_round_trip_frequencies_params_frequencies(case):
    rng = np.random.default_rng(1000 + case)
    n = 1 + case % 3
    w = random_tones(rng, n)
    back = qf.frequencies_from_params(qf.params_from_frequencies(w))
    np.testing.assert_allclose(back, w, rtol=0, atol=1e-9)


def test_frequencies_sorted_even_for_unsorted_input():
    w = np.array([2.5, 0.2, 1.1])
    np.testing.assert_allclose(qf.frequencies_from_params(qf.params_from_frequencies(w)),
                               np.sort(w), atol=1e-10)


def test_frequencies_from_params_real_out_of_band_roots():
    # n = 1: a_1 = -2 cos(w); |a_1| > 2 means real reciprocal roots off the circle.
    assert qf.frequencies_from_params([3.0])[0] == pytest.approx(np.pi, abs=0)
    assert qf.frequencies_from_params([-3.0])[0] == pytest.approx(0.0, abs=0)
    assert np.isnan(qf.frequencies_from_params([3.0], on_invalid="nan")[0])
    with pytest.raises(ValueError, match="theta"):
        qf.frequencies_from_params([3.0], on_invalid="raise")


def test_frequencies_from_params_complex_pair():
    # P(y) = 4(y^2 - y + 1/2) has roots y = 0.5 +- 0.5j; in the Chebyshev basis
    # P = 2 T2 - 4 T1 + 4 = a_2 T0 + 2 a_1 T1 + 2 T2  ->  theta = [-2, 4].
    theta = [-2.0, 4.0]
    w = qf.frequencies_from_params(theta)
    np.testing.assert_allclose(w, [np.pi / 3, np.pi / 3], atol=1e-12)
    assert np.all(np.isnan(qf.frequencies_from_params(theta, on_invalid="nan")))
    with pytest.raises(ValueError):
        qf.frequencies_from_params(theta, on_invalid="raise")
    # the roots of A really are a quadruple off the unit circle
    r = np.roots(qf.params_to_polynomial(theta))
    assert np.min(np.abs(np.abs(r) - 1.0)) > 0.1


def test_repeated_tone_round_trip():
    w = np.array([0.9, 0.9])
    back = qf.frequencies_from_params(qf.params_from_frequencies(w), on_invalid="raise")
    np.testing.assert_allclose(back, w, atol=1e-6)


def test_damped():
    a = qf.disturbance_polynomial([0.5, 2.0])
    d = qf.damped(a, 0.9)
    np.testing.assert_allclose(d, a * 0.9 ** np.arange(5), rtol=1e-15)
    # roots are pulled to radius alpha
    np.testing.assert_allclose(np.abs(np.roots(d)), 0.9, rtol=1e-9)


# --------------------------------------------------------------------------
# FIR design
# --------------------------------------------------------------------------
def test_fir_q_reproduces_eq4():
    w = 0.37
    b, a = qf.fir_q([w], 1)
    np.testing.assert_allclose(b, [2 * np.cos(w), -1.0], rtol=0, atol=1e-15)
    assert a.tolist() == [1.0]


@pytest.mark.parametrize("w", [0.1, 0.8, 1.5708, 2.4, 3.0])
def test_fir_q_dc_nyquist_gap_is_two(w):
    b, a = qf.fir_q([w], 1)
    q1 = qf.freq_response(b, a, 0.0)
    qm1 = qf.freq_response(b, a, np.pi)
    np.testing.assert_allclose(q1.real, 2 * np.cos(w) - 1, atol=1e-14)
    np.testing.assert_allclose(qm1.real, 2 * np.cos(w) + 1, atol=1e-14)
    assert abs(q1 - qm1) == pytest.approx(2.0, abs=1e-13)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 7])
def test_fir_q_single_tone_closed_form(m):
    w = 0.61
    b, _ = qf.fir_q([w], m)
    expect = np.array([np.sin((m + 1) * w), -np.sin(m * w)]) / np.sin(w)
    np.testing.assert_allclose(b, expect, rtol=0, atol=1e-12)
    k = qf.fir_q_k([w], m)
    np.testing.assert_allclose(k, np.sin((np.arange(m) + 1) * w) / np.sin(w), atol=1e-12)


@pytest.mark.parametrize("w, alpha, m", CASES, ids=CASES_ID)
def test_fir_q_internal_model_identity_and_notch(w, alpha, m):
    b, a = qf.fir_q(w, m)
    assert b.size == 2 * w.size and a.tolist() == [1.0]
    k = qf.fir_q_k(w, m)
    # 1 - z^-m Q == K A exactly as polynomials
    s_b, _ = qf.sensitivity_factor(b, a, m)
    assert_same_poly(s_b, np.convolve(k, qf.disturbance_polynomial(w)), rtol=1e-12)
    assert notch_error(qf.fir_q_blocks(w, m), m, w) < NOTCH_TOL
    assert notch_error([(b, a)], m, w) < NOTCH_TOL


def test_fir_q_m0_is_identity():
    b, a = qf.fir_q([0.4], 0)
    assert b.tolist() == [1.0] and a.tolist() == [1.0]


# --------------------------------------------------------------------------
# direct-Q design
# --------------------------------------------------------------------------
@pytest.mark.parametrize("w, alpha", [(hz_to_w(900, 1 / 26400), 0.9882), (0.3, 0.95), (2.9, 0.81)])
def test_direct_q_reproduces_eq12(w, alpha):
    a1 = -2 * np.cos(w)
    b, den = qf.direct_q([w], alpha, 2)
    b12 = [alpha**2 - 1 - a1**2 * (alpha - 1), -(alpha - 1) * a1]
    np.testing.assert_allclose(b, b12, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(den, [1.0, alpha * a1, alpha**2], rtol=1e-15)
    # Example 1: k0 = 1, k1 = a(alpha - 1)
    np.testing.assert_allclose(qf.direct_q_k([w], alpha, 2), [1.0, a1 * (alpha - 1)], rtol=1e-13)


@pytest.mark.parametrize("w, alpha", [(0.5, 0.9), (1.9, 0.99)])
def test_direct_q_m1_reproduces_eq7(w, alpha):
    b, a = qf.direct_q([w], alpha, 1)
    np.testing.assert_allclose(b, [-2 * (alpha - 1) * np.cos(w), alpha**2 - 1], rtol=1e-13)
    np.testing.assert_allclose(a, [1.0, -2 * alpha * np.cos(w), alpha**2], rtol=1e-15)
    np.testing.assert_array_equal(qf.direct_q_k([w], alpha, 1), [1.0])


def sylvester_solution(a_poly, target, m):
    """Independent solve of K A + z^-m B = T with a dense linear system."""
    d = a_poly.size - 1
    size = m + d
    mat = np.zeros((size, size))
    for j in range(m):  # columns of K
        mat[j : j + d + 1, j] = a_poly
    for j in range(d):  # columns of B
        mat[m + j, m + j] = 1.0
    rhs = pad(target, size)
    sol = np.linalg.solve(mat, rhs)
    return sol[:m], sol[m:]


@pytest.mark.parametrize("w, alpha, m", CASES, ids=CASES_ID)
def test_direct_q_matches_dense_diophantine_solve(w, alpha, m):
    b, den = qf.direct_q(w, alpha, m)
    a_poly = qf.disturbance_polynomial(w)
    np.testing.assert_allclose(den, qf.damped(a_poly, alpha), rtol=1e-15)
    k_ref, b_ref = sylvester_solution(a_poly, den, m)
    np.testing.assert_allclose(qf.direct_q_k(w, alpha, m), k_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b, b_ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("w, alpha, m", CASES, ids=CASES_ID)
def test_direct_q_notch_stability_and_blocks(w, alpha, m):
    blocks = qf.direct_q_blocks(w, alpha, m)
    err = notch_error(blocks, m, w)
    assert err < NOTCH_TOL, err
    radius = max_pole_radius(blocks)
    assert radius < 1.0
    assert radius == pytest.approx(alpha, rel=1e-12)
    b, a = qf.direct_q(w, alpha, m)
    bb, aa = qf.expand_blocks(blocks)
    assert_same_poly(bb, b)
    assert_same_poly(aa, a)
    # the K A / A(alpha) cascade is the same function as 1 - z^-m Q
    grid = np.linspace(0.01, 3.1, 101)
    s_blocks = qf.freq_response_blocks(qf.direct_q_sensitivity_blocks(w, alpha, m), grid)
    np.testing.assert_allclose(s_blocks, qf.sensitivity_response(blocks, m, grid), rtol=0, atol=1e-9)
    assert np.max(np.abs(qf.freq_response_blocks(qf.direct_q_sensitivity_blocks(w, alpha, m), w))) < 1e-12


def test_direct_q_m0_is_identity():
    b, a = qf.direct_q([0.4], 0.9, 0)
    assert b.tolist() == [1.0] and a.tolist() == [1.0]
    assert qf.direct_q_k([0.4], 0.9, 0).size == 0


# --------------------------------------------------------------------------
# Q1, Q0 and multi-Q
# --------------------------------------------------------------------------
@pytest.mark.parametrize("w, alpha, m", CASES[:9], ids=CASES_ID[:9])
def test_q1_equals_direct_q_with_m1(w, alpha, m):
    b1, a1 = qf.q1_filter(w, alpha)
    bd, ad = qf.direct_q(w, alpha, 1)
    np.testing.assert_allclose(b1, bd, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(a1, ad, rtol=0, atol=0)
    # one-step phase advance at every tone: Q1(e^{-j w_i}) = e^{j w_i}
    q = qf.freq_response_blocks(qf.q1_blocks(w, alpha), w)
    np.testing.assert_allclose(q, np.exp(1j * w), rtol=0, atol=1e-10)


def test_q1_single_tone_formula_ct13():
    w, alpha = 0.8, 0.97
    b, _ = qf.q1_filter([w], alpha)
    np.testing.assert_allclose(b, (1 - alpha) * np.array([2 * np.cos(w), -(1 + alpha)]), rtol=1e-14)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_q0_numerator_zeros_at_plus_minus_sqrt_alpha(n):
    rng = np.random.default_rng(77 + n)
    w = random_tones(rng, n)
    alpha = 0.93
    # raw eq. 13 with k0 = alpha^n, computed independently of q0_filter
    a = qf.disturbance_polynomial(w)
    raw = qf.damped(a, alpha) - alpha**n * a
    assert abs(raw[n]) < 1e-14  # b_n = 0 (Appendix)
    for z in (np.sqrt(alpha), -np.sqrt(alpha)):
        val = np.polyval(raw[::-1], 1.0 / z)  # B(z^-1) at z^-1 = 1/z
        assert abs(val) < 1e-12 * np.sum(np.abs(raw) * np.abs(1 / z) ** np.arange(raw.size))
    b, _ = qf.q0_filter(w, alpha)
    np.testing.assert_allclose(b, raw, rtol=0, atol=1e-15)
    roots = np.roots(b)
    for target in (np.sqrt(alpha), -np.sqrt(alpha)):
        assert np.min(np.abs(roots - target)) < 1e-8
    blocks = qf.q0_blocks(w, alpha)
    np.testing.assert_allclose(blocks[0][0] / blocks[0][0][0], [1.0, 0.0, -alpha], atol=1e-15)
    assert_same_poly(qf.expand_blocks(blocks)[0], b)
    # unit gain at every tone, |Q0| ~ 1 - alpha^n far from them
    np.testing.assert_allclose(qf.freq_response_blocks(blocks, w), 1.0, atol=1e-10)


def test_q0_custom_k0():
    w, alpha = np.array([0.6, 1.7]), 0.9
    b, a = qf.q0_filter(w, alpha, k0=0.5)
    np.testing.assert_allclose(b, a - 0.5 * qf.disturbance_polynomial(w), atol=1e-15)
    assert_same_poly(qf.expand_blocks(qf.q0_blocks(w, alpha, k0=0.5))[0], b)


@pytest.mark.parametrize("q0", [0, 1, 2])
@pytest.mark.parametrize("w, alpha, m", CASES, ids=CASES_ID)
def test_multi_q_notch_and_stability(w, alpha, m, q0):
    blocks = qf.multi_q_blocks(w, alpha, m, q0)
    assert len(blocks) == (m + q0) * w.size
    err = notch_error(blocks, m, w)
    assert err < NOTCH_TOL, err
    radius = max_pole_radius(blocks)
    assert radius < 1.0
    assert radius == pytest.approx(alpha, rel=1e-12)


@pytest.mark.parametrize("q0", [0, 1, 2])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_multi_q_sensitivity_closed_forms(m, q0):
    """1 - z^-m Q = 1 - (1-N)^m (1 - alpha^n N)^q, and eq. 22 for q = 0."""
    w, alpha = np.array([0.5, 1.4]), 0.95
    n = w.size
    grid = np.linspace(0.02, 3.12, 157)
    a = qf.disturbance_polynomial(w)
    notch = qf.freq_response(a, qf.damped(a, alpha), grid)
    s = qf.sensitivity_response(qf.multi_q_blocks(w, alpha, m, q0), m, grid)
    np.testing.assert_allclose(s, 1 - (1 - notch) ** m * (1 - alpha**n * notch) ** q0, atol=1e-12)
    if q0 == 0:
        eq22 = notch * sum(comb(m, i) * (-notch) ** (i - 1) for i in range(1, m + 1))
        np.testing.assert_allclose(s, eq22, atol=1e-12)


@pytest.mark.parametrize("q0", [1, 2])
@pytest.mark.parametrize("m", [1, 2])
def test_multi_q_with_its_own_q0_damping(m, q0):
    """A narrow Q0 (q0_alpha) behind wide Q1 notches: 1 - z^-m Q = 1 - (1 - N)^m (1 - a0^n N0)^q
    with N = A/A(alpha z^-1), N0 = A/A(a0 z^-1); it still vanishes at every tone, the Q0 poles sit
    at radius a0, |Q| away from the tones is the Q1 part times about 1 - a0^n, and the observer's
    cascade (q_cascade, the kernel's coefficients) is this design."""
    w, alpha, a0 = np.array([0.5, 1.4]), 0.7, 0.985
    n = w.size
    grid = np.linspace(0.02, 3.12, 157)
    a = qf.disturbance_polynomial(w)
    notch = qf.freq_response(a, qf.damped(a, alpha), grid)
    notch0 = qf.freq_response(a, qf.damped(a, a0), grid)
    blocks = qf.multi_q_blocks(w, alpha, m, q0, q0_alpha=a0)
    s = qf.sensitivity_response(blocks, m, grid)
    np.testing.assert_allclose(s, 1 - (1 - notch) ** m * (1 - a0**n * notch0) ** q0, atol=1e-12)
    assert notch_error(blocks, m, w) < NOTCH_TOL
    radii = np.sort(np.abs(qf.blocks_poles(blocks)))
    np.testing.assert_allclose(radii[-2 * n * q0:], a0, rtol=1e-12)
    np.testing.assert_allclose(radii[:2 * n * m], alpha, rtol=1e-12)
    qnum, qden, _ = qf.q_cascade(w, alpha, m, "multi", q0_blocks=q0, q0_alpha=a0)
    np.testing.assert_allclose(qden[m:], [[[-2 * a0 * np.cos(wi), a0 ** 2] for wi in w]] * q0, rtol=1e-15)
    np.testing.assert_allclose(qf.q_cascade_response(qnum, qden, grid), qf.freq_response_blocks(blocks, grid),
                               rtol=1e-11, atol=1e-13)
    # per-tone Q1 dampings with the shared Q0 damping: the same, tone by tone
    aq = np.array([0.7, 0.8])
    qnum, qden, _ = qf.q_cascade(w, aq, m, "multi", q0_blocks=q0, q0_alpha=a0)
    np.testing.assert_allclose(qf.q_cascade_response(qnum, qden, grid),
                               qf.freq_response_blocks(qf.multi_q_blocks(w, aq, m, q0, q0_alpha=a0), grid),
                               rtol=1e-11, atol=1e-13)
    # the expanded form is the same filter; q0_alpha = 0 is the tones' damping
    b, aa = qf.multi_q(w, alpha, m, q0, q0_alpha=a0)
    np.testing.assert_allclose(qf.freq_response(b, aa, grid), qf.freq_response_blocks(blocks, grid), rtol=1e-8)
    for x, y in zip(qf.multi_q_blocks(w, alpha, m, q0, q0_alpha=0.0), qf.multi_q_blocks(w, alpha, m, q0)):
        np.testing.assert_array_equal(x[0], y[0])
        np.testing.assert_array_equal(x[1], y[1])
    # between the tones, outside both notches: each Q0 block scales the Q1 part by less than 1 - a0^n
    far = np.abs(grid - 0.95) < 0.05
    q1_only = qf.freq_response_blocks(qf.multi_q_blocks(w, alpha, m, 0), grid)
    ratio = np.abs(qf.freq_response_blocks(blocks, grid)[far] / q1_only[far]) ** (1.0 / q0)
    assert np.all(ratio < 1 - a0 ** n), ratio
    with pytest.raises(ValueError, match="q0_alpha"):
        qf.q_cascade(w, alpha, m, "multi", q0_blocks=q0, q0_alpha=1.0)


@pytest.mark.parametrize("w, alpha, m", CASES[:12], ids=CASES_ID[:12])
def test_multi_q_blocks_product_equals_expanded(w, alpha, m):
    for q0 in (0, 1, 2):
        b, a = qf.multi_q(w, alpha, m, q0)
        bb, aa = qf.expand_blocks(qf.multi_q_blocks(w, alpha, m, q0))
        assert_same_poly(bb, b, rtol=1e-9)
        assert_same_poly(aa, a, rtol=1e-12)


def test_q0_blocks_reduce_q_outside_the_passband():
    w, alpha, m = np.array([0.4, 1.2]), 0.98, 2
    far = np.concatenate([np.linspace(0.0, 0.25, 50), np.linspace(0.6, 1.0, 50),
                          np.linspace(1.5, np.pi, 50)])
    peaks = [np.max(np.abs(qf.freq_response_blocks(qf.multi_q_blocks(w, alpha, m, q), far)))
             for q in range(3)]
    assert peaks[0] > 2 * peaks[1] > 4 * peaks[2], peaks
    # and the Q filter still has unit gain at the tones
    for q in range(3):
        np.testing.assert_allclose(np.abs(qf.freq_response_blocks(qf.multi_q_blocks(w, alpha, m, q), w)),
                                   1.0, atol=1e-10)


def test_multi_q_degenerate_orders():
    w = [0.7]
    assert qf.multi_q_blocks(w, 0.9, 0, 0)[0][0].tolist() == [1.0]
    # m = 0 with Q0 blocks: 1 - Q0 = alpha^n A/A(alpha z^-1), still notching
    blocks = qf.multi_q_blocks(w, 0.9, 0, 1)
    assert notch_error(blocks, 0, np.array(w)) < NOTCH_TOL


def test_expanded_multi_q_loses_notch_but_cascade_keeps_it():
    """Why the cascade forms exist: A(alpha z^-1)^(m+q) expanded is unusable."""
    w, alpha, m, q0 = np.array([0.3, 0.35, 2.0]), 0.999, 4, 2
    b, a = qf.multi_q(w, alpha, m, q0)
    expanded_err = float(np.max(np.abs(1 - np.exp(-1j * m * w) * qf.freq_response(b, a, w))))
    cascade_err = notch_error(qf.multi_q_blocks(w, alpha, m, q0), m, w)
    print(f"\nnotch error, n=3 m=4 q0=2 alpha=0.999: expanded {expanded_err:.3e}, cascade {cascade_err:.3e}")
    assert cascade_err < NOTCH_TOL
    assert expanded_err > 1e3 * cascade_err


# --------------------------------------------------------------------------
# cascade utilities
# --------------------------------------------------------------------------
@pytest.mark.parametrize("design", ["fir", "direct", "multi"])
def test_blocks_to_sos_matches_scipy_sosfreqz(design):
    w, alpha, m = np.array([0.5, 1.1, 2.3]), 0.97, 3
    blocks = {"fir": lambda: qf.fir_q_blocks(w, m),
              "direct": lambda: qf.direct_q_blocks(w, alpha, m),
              "multi": lambda: qf.multi_q_blocks(w, alpha, m, 1)}[design]()
    sos = qf.blocks_to_sos(blocks)
    assert sos.ndim == 2 and sos.shape[1] == 6
    np.testing.assert_array_equal(sos[:, 3], 1.0)
    grid = np.linspace(0.0, np.pi, 301)
    _, h = sig.sosfreqz(sos, worN=grid)
    np.testing.assert_allclose(h, qf.freq_response_blocks(blocks, grid), rtol=1e-10, atol=1e-13)
    back = qf.sos_to_blocks(sos)
    np.testing.assert_allclose(qf.freq_response_blocks(back, grid), h, rtol=1e-12, atol=1e-14)


def test_blocks_to_sos_factors_high_order_block():
    # a single 6th-order block with a delay: factored, not expanded
    b = np.convolve([0.0, 1.0], np.convolve([1.0, -0.5, 0.3], [1.0, 0.2, -0.4]))
    a = 2.0 * qf.damped(qf.disturbance_polynomial([0.3, 1.0, 2.5]), 0.9)
    sos = qf.blocks_to_sos([(b, a)])
    assert sos.shape == (3, 6)
    grid = np.linspace(0.0, np.pi, 97)
    _, h = sig.sosfreqz(sos, worN=grid)
    np.testing.assert_allclose(h, qf.freq_response(b, a, grid), rtol=1e-10)
    # scipy time-domain filtering agrees as well
    x = np.random.default_rng(3).standard_normal(200)
    np.testing.assert_allclose(sig.sosfilt(sos, x), sig.lfilter(b, a, x), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_tones_symmetric_about_half_nyquist_give_delay_not_huge_root(m):
    # a_1 = -2 (cos w1 + cos w2) is 0 up to rounding: the leading numerator
    # coefficient must be read as a delay, not as a zero near infinity.
    w = np.array([np.pi / 3, 2 * np.pi / 3])
    for blocks in (qf.multi_q_blocks(w, 0.99, m, 1), qf.direct_q_blocks(w, 0.99, m), qf.fir_q_blocks(w, m)):
        sos = qf.blocks_to_sos(blocks)
        assert np.max(np.abs(sos)) < 10.0
        assert notch_error(blocks, m, w) < 1e-12


def test_freq_response_matches_scipy_freqz():
    b, a = qf.direct_q([0.4, 1.9], 0.95, 2)
    grid = np.linspace(0.0, np.pi, 123)
    _, h = sig.freqz(b, a, worN=grid)
    np.testing.assert_allclose(qf.freq_response(b, a, grid), h, rtol=1e-11)


def test_sensitivity_factor_polynomial():
    b, a = np.array([0.3, -0.2]), np.array([1.0, -0.5, 0.25])
    sb, sa = qf.sensitivity_factor(b, a, 2)
    np.testing.assert_allclose(sb, [1.0, -0.5, 0.25 - 0.3, 0.2])
    np.testing.assert_allclose(sa, a)
    grid = np.linspace(0, 3, 11)
    np.testing.assert_allclose(qf.freq_response(sb, sa, grid),
                               qf.sensitivity_response([(b, a)], 2, grid), atol=1e-14)
    sb0, _ = qf.sensitivity_factor(b, a, 0)
    np.testing.assert_allclose(sb0, [0.7, -0.3, 0.25])


# --------------------------------------------------------------------------
# adaptive helpers
# --------------------------------------------------------------------------
@pytest.mark.parametrize("design", ["fir", "direct", "multi"])
def test_q_blocks_from_params_matches_design(design):
    w, alpha, m = np.array([0.45, 1.3]), 0.985, 2
    theta = qf.params_from_frequencies(w)
    blocks = qf.q_blocks_from_params(theta, alpha, m, design=design, q0_blocks=1)
    ref = {"fir": qf.fir_q_blocks(w, m), "direct": qf.direct_q_blocks(w, alpha, m),
           "multi": qf.multi_q_blocks(w, alpha, m, 1)}[design]
    grid = np.linspace(0.0, np.pi, 201)
    np.testing.assert_allclose(qf.freq_response_blocks(blocks, grid),
                               qf.freq_response_blocks(ref, grid), rtol=1e-8, atol=1e-10)
    sos = qf.q_sos_from_params(theta, alpha, m, design=design, q0_blocks=1)
    _, h = sig.sosfreqz(sos, worN=grid)
    np.testing.assert_allclose(h, qf.freq_response_blocks(ref, grid), rtol=1e-8, atol=1e-10)


def test_q_blocks_from_invalid_params_clip_stays_stable():
    theta = [-2.0, 4.0]  # complex pair, tones clipped to pi/3 (twice)
    blocks = qf.q_blocks_from_params(theta, 0.95, 2)
    assert max_pole_radius(blocks) == pytest.approx(0.95, rel=1e-12)
    assert notch_error(blocks, 2, np.array([np.pi / 3])) < NOTCH_TOL
    blocks = qf.q_blocks_from_params([3.0], 0.95, 2, design="direct")  # tone at pi
    assert max_pole_radius(blocks) < 1.0
    with pytest.raises(ValueError):
        qf.q_blocks_from_params(theta, 0.95, 2, on_invalid="raise")


# --------------------------------------------------------------------------
# 2015 worked example (Figs. 3, 4, 6): Ts = 1/26400 s, m = 2, 900 Hz
# --------------------------------------------------------------------------
TS = 1.0 / 26400.0
W900 = hz_to_w(900.0, TS)


def rad_to_hz(w):
    return w / (2 * np.pi * TS)


@pytest.fixture(scope="module")
def worked_example():
    direct = qf.direct_q_blocks([W900], 0.9882, 2)
    multi = qf.multi_q_blocks([W900], 0.9765, 2)
    out = {}
    for name, blocks in (("direct", direct), ("multi", multi)):
        depth = abs(qf.sensitivity_response(blocks, 2, [W900])[0])
        lo3, hi3 = qf.notch_band(blocks, 2, W900)  # -3 dB
        lo10, hi10 = qf.notch_band(blocks, 2, W900, level=10 ** (-10 / 20))
        wp, peak = qf.peak_amplification(blocks, 2)
        grid = np.linspace(hz_to_w(600, TS), W900, 4001)
        low_side = np.max(np.abs(qf.sensitivity_response(blocks, 2, grid)))
        out[name] = dict(blocks=blocks, depth=depth, w3=rad_to_hz(hi3 - lo3),
                         edges3=(rad_to_hz(lo3), rad_to_hz(hi3)), w10=rad_to_hz(hi10 - lo10),
                         peak=peak, f_peak=rad_to_hz(wp), low_side=low_side)
        print(f"\n{name}: |S(900 Hz)| = {depth:.2e} ({20 * np.log10(max(depth, 1e-300)):.0f} dB), "
              f"-3 dB band {rad_to_hz(lo3):.1f}-{rad_to_hz(hi3):.1f} Hz (width {out[name]['w3']:.1f} Hz), "
              f"-10 dB width {out[name]['w10']:.1f} Hz, peak |S| = {peak:.4f} "
              f"({20 * np.log10(peak):.2f} dB) at {rad_to_hz(wp):.1f} Hz, "
              f"max |S| on 600-900 Hz = {low_side:.4f}")
    return out


def test_worked_example_eq12_coefficients():
    b, a = qf.direct_q([W900], 0.9882, 2)
    a1 = -2 * np.cos(W900)
    np.testing.assert_allclose(b, [0.9882**2 - 1 - a1**2 * (0.9882 - 1), -(0.9882 - 1) * a1], rtol=1e-13)


def test_worked_example_notch_depth(worked_example):
    for name in ("direct", "multi"):
        assert worked_example[name]["depth"] < NOTCH_TOL  # below -180 dB


def test_worked_example_stop_band_width(worked_example):
    # The text reads "a stop-band width that is about 100 Hz" off Fig. 4 and
    # says the two alphas were chosen to give approximately the same band.
    # We define the stop band as |1 - z^-m Q| < -3 dB: 93 Hz (direct) and 78
    # Hz (multi) measured; +-30 % around 100 Hz covers a figure read-off.
    for name in ("direct", "multi"):
        lo, hi = worked_example[name]["edges3"]
        assert lo < 900.0 < hi
        assert 70.0 < worked_example[name]["w3"] < 130.0
    # The designs are matched deeper in the notch: the -10 dB widths agree to 5 %.
    w10d, w10m = worked_example["direct"]["w10"], worked_example["multi"]["w10"]
    assert abs(w10d - w10m) < 0.05 * w10d
    # A smaller alpha is needed by multi-Q to reach the same band (Remark).
    assert worked_example["multi"]["w3"] < worked_example["direct"]["w3"] + 25.0


def test_worked_example_peak_amplification(worked_example):
    # Fig. 6 text: multi-Q slightly amplified near 800 and 1000 Hz, "about
    # 1.185 (1.5 dB) maximum"; direct-Q flatter.  Measured: 1.2016 (1.60 dB)
    # at 1040.6 Hz; allow 1.5 +- 0.3 dB for the figure read-off.
    multi, direct = worked_example["multi"], worked_example["direct"]
    assert 1.2 < 20 * np.log10(multi["peak"]) < 1.8
    assert 950.0 < multi["f_peak"] < 1100.0
    assert 1.05 < multi["low_side"] < multi["peak"]  # the lower side lobe (near 800 Hz)
    assert 20 * np.log10(direct["peak"]) < 0.5
    assert direct["peak"] < multi["peak"]


def test_worked_example_multi_q_smaller_outside_passband(worked_example):
    # Fig. 3: multi-Q has the smaller |Q| outside its pass band.
    far = hz_to_w(np.concatenate([np.linspace(10, 500, 50), np.linspace(1400, 13000, 200)]), TS)
    qd = np.abs(qf.freq_response_blocks(worked_example["direct"]["blocks"], far))
    qm = np.abs(qf.freq_response_blocks(worked_example["multi"]["blocks"], far))
    assert np.all(qm < qd)


# --------------------------------------------------------------------------
# property tests
# --------------------------------------------------------------------------
MIN_SPACING = 0.05


@st.composite
def tone_sets(draw, max_n=3):
    n = draw(st.integers(1, max_n))
    w = sorted(draw(st.lists(st.floats(0.05, np.pi - 0.05), min_size=n, max_size=n)))
    w = np.array(w)
    assume(n == 1 or np.min(np.diff(w)) >= MIN_SPACING)
    return w


alphas = st.floats(0.8, 0.999)
delays = st.integers(1, 4)


@settings(max_examples=60, deadline=None)
@given(w=tone_sets(), alpha=alphas, m=delays)
def test_property_direct_q_stable_and_notching(w, alpha, m):
    blocks = qf.direct_q_blocks(w, alpha, m)
    assert max_pole_radius(blocks) < 1.0
    assert notch_error(blocks, m, w) < NOTCH_TOL


@settings(max_examples=60, deadline=None)
@given(w=tone_sets(), alpha=alphas, m=delays, q0=st.integers(0, 2))
def test_property_multi_q_stable_and_notching(w, alpha, m, q0):
    blocks = qf.multi_q_blocks(w, alpha, m, q0)
    assert max_pole_radius(blocks) < 1.0
    assert notch_error(blocks, m, w) < NOTCH_TOL


@settings(max_examples=60, deadline=None)
@given(w=tone_sets(), m=delays)
def test_property_fir_q_notching(w, m):
    assert notch_error(qf.fir_q_blocks(w, m), m, w) < NOTCH_TOL


@settings(max_examples=100, deadline=None)
@given(w=tone_sets())
def test_property_round_trip(w):
    back = qf.frequencies_from_params(qf.params_from_frequencies(w), on_invalid="raise")
    np.testing.assert_allclose(back, w, rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(w=tone_sets(), alpha=alphas, m=delays)
def test_property_adaptive_sos_notches(w, alpha, m):
    sos = qf.q_sos_from_params(qf.params_from_frequencies(w), alpha, m, design="direct")
    assert np.all(np.abs(np.concatenate([np.roots(r[3:]) for r in sos])) < 1.0)
    assert notch_error(qf.sos_to_blocks(sos), m, w) < 1e-8


# --------------------------------------------------------------------------
# per-tone damping, FIR zeros at Nyquist and the observer's cascade form
# --------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_per_tone_alpha_designs_notch_with_poles_at_each_alpha(n):
    rng = np.random.default_rng(500 + n)
    w = random_tones(rng, n, spacing=0.1)
    aq = rng.uniform(0.85, 0.98, n)
    for blocks, m in ((qf.multi_q_blocks(w, aq, 2, 1), 2), (qf.direct_q_blocks(w, aq, 3), 3),
                      (qf.q1_blocks(w, aq), 1)):
        assert notch_error(blocks, m, w) < NOTCH_TOL
        radii = np.sort(np.abs(qf.blocks_poles(blocks)))
        np.testing.assert_allclose(np.unique(np.round(radii, 12)), np.unique(np.round(aq, 12)), rtol=1e-12)
    # Q0 = 1 - k0 A / A_Q with k0 = prod alpha_i: unit gain at every tone
    np.testing.assert_allclose(qf.freq_response_blocks(qf.q0_blocks(w, aq), w), 1.0, atol=1e-10)
    b0, a_q = qf.q0_filter(w, aq)
    assert_same_poly(b0, a_q - np.prod(aq) * qf.disturbance_polynomial(w), rtol=1e-12)
    # direct-Q per tone: 1 - z^-m Q = K A / A_Q exactly as polynomials
    b, a_q = qf.direct_q(w, aq, 3)
    s_b, _ = qf.sensitivity_factor(b, a_q, 3)
    assert_same_poly(s_b, np.convolve(qf.direct_q_k(w, aq, 3), qf.disturbance_polynomial(w)), rtol=1e-12)


@pytest.mark.parametrize("w, alpha, m", CASES[:12], ids=CASES_ID[:12])
def test_equal_per_tone_alphas_are_the_shared_design(w, alpha, m):
    grid = np.linspace(0.01, 3.13, 211)
    aq = np.full(w.size, alpha)
    for shared, per_tone in ((qf.multi_q_blocks(w, alpha, m, 1), qf.multi_q_blocks(w, aq, m, 1)),
                             (qf.direct_q_blocks(w, alpha, m), qf.direct_q_blocks(w, aq, m))):
        np.testing.assert_allclose(qf.freq_response_blocks(per_tone, grid), qf.freq_response_blocks(shared, grid),
                                   rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("nz", [1, 2, 3])
@pytest.mark.parametrize("w, alpha, m", CASES[:9], ids=CASES_ID[:9])
def test_fir_nyquist_zeros_keep_the_notch(w, alpha, m, nz):
    b, a = qf.fir_q(w, m, nyquist_zeros=nz)
    assert b.size == 2 * w.size + nz and a.tolist() == [1.0]
    assert notch_error(qf.fir_q_blocks(w, m, nyquist_zeros=nz), m, w) < NOTCH_TOL
    # Q and its first nz - 1 derivatives in v = z^-1 vanish at v = -1 (zeros at z = -1)
    poly = np.polynomial.Polynomial(b)
    for d in range(nz):
        assert abs(poly.deriv(d)(-1.0)) < 1e-9 * np.sum(np.abs(b)) * (b.size ** d)
    # without them it is the minimal FIR Q
    np.testing.assert_array_equal(qf.fir_q(w, m, nyquist_zeros=0)[0], qf.fir_q(w, m)[0])


@pytest.mark.parametrize("design", ["multi", "direct", "fir"])
def test_q_cascade_is_the_design(design):
    """The observer's cascade form (one numerator per block over the per-tone sections)."""
    w, alpha, m = np.array([0.45, 1.3, 2.2]), 0.97, 2
    qnum, qden, k = qf.q_cascade(w, alpha, m, design, q0_blocks=1, nyquist_zeros=2)
    grid = np.linspace(0.0, np.pi, 301)
    blocks = {"multi": lambda: qf.multi_q_blocks(w, alpha, m, 1), "direct": lambda: qf.direct_q_blocks(w, alpha, m),
              "fir": lambda: qf.fir_q_blocks(w, m, nyquist_zeros=2)}[design]()
    np.testing.assert_allclose(qf.q_cascade_response(qnum, qden, grid, iir=design != "fir"),
                               qf.freq_response_blocks(blocks, grid), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qden, [[[-2 * alpha * np.cos(wi), alpha ** 2] for wi in w]] * qnum.shape[0],
                               rtol=1e-15)
    if design == "multi":
        assert qnum.shape == (m + 1, 2 * w.size + 1) and k.size == 0
        np.testing.assert_array_equal(qnum[0, : 2 * w.size], qf.q1_filter(w, alpha)[0])
        np.testing.assert_array_equal(qnum[m], qf.q0_filter(w, alpha)[0])
    elif design == "direct":
        np.testing.assert_array_equal(qnum[0, : 2 * w.size], qf.direct_q(w, alpha, m)[0])
        np.testing.assert_array_equal(k, qf.direct_q_k(w, alpha, m))
    else:
        np.testing.assert_array_equal(qnum[0, : 2 * w.size + 2], qf.fir_q(w, m, nyquist_zeros=2)[0])
    # batches of filters evaluate at once
    both = qf.q_cascade_response(np.stack([qnum, qnum]), np.stack([qden, qden]), grid, iir=design != "fir")
    assert both.shape == (2, grid.size)


@pytest.mark.parametrize("call, word", [
    (lambda: qf.q_cascade([0.5], 0.9, 0), "m"),
    (lambda: qf.q_cascade([0.5], 0.9, 2, design="iir"), "design"),
    (lambda: qf.q_cascade([0.5, 1.0], [0.9], 2), "alpha"),
    (lambda: qf.multi_q_blocks([0.5, 1.0], [0.9, 1.2], 2), "alpha"),
    (lambda: qf.fir_q([0.5], 2, nyquist_zeros=-1), "nyquist_zeros"),
])
def test_cascade_and_per_tone_inputs_raise_named_value_error(call, word):
    with pytest.raises(ValueError) as exc:
        call()
    assert word in str(exc.value) and "\n" not in str(exc.value)
