"""Tests of benchmark.inverse: the eq. (7) nominal inverse and its report.

Synthetic tests use a stable minimum-phase plant P = z^-2 (0.5 + 0.3 z^-1) /
(1 - 1.6 z^-1 + 0.8 z^-2), whose exact m = 2 inverse is stable.  Official tests load
model_sec.mat and hinf_inv_landau_coef.mat at run time from the ``gipsa_dir`` fixture
(all-rights-reserved data: no coefficient is written here) and compare the designed
inverse with the published INVP using the same report code.

Plants with poles on or outside the unit circle: a ZOH double integrator at 2.5 kHz,
G = k T^2/2 z^-1 (1 + z^-1) / (1 - z^-1)^2 with k = 1 (also with one more sample of delay
and a 600-Hz, zeta = 0.02 mode), designed for the 18-90 Hz band, and the synthetic plant
times 1 / (1 - 1.02 z^-1).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import io, signal

from benchmark.errors import ModelError
from benchmark.inverse import (
    DEFAULT_W1,
    DEFAULT_W2,
    BandWeight,
    ButterworthWeight,
    InverseDesign,
    bandpass_prefilter,
    default_weights,
    design_nominal_inverse,
    format_report,
    inverse_report,
    zpk_freq_response,
    zpk_from_tf,
)

FS = 800.0
B_SYN = np.array([0.0, 0.0, 0.5, 0.3])
A_SYN = np.array([1.0, -1.6, 0.8])
BAND = (50.0, 95.0)


def _polyval_tf(b, a, f, fs=FS):
    zi = np.exp(-2j * np.pi * np.asarray(f) / fs)
    return np.polyval(np.asarray(b)[::-1], zi) / np.polyval(np.asarray(a)[::-1], zi)


# --------------------------------------------------------------------- helpers
def test_zpk_from_tf_matches_polynomial_evaluation():
    z, p, k = zpk_from_tf(B_SYN, A_SYN)
    assert z.size == 1 and p.size == 3  # one finite zero; poles incl. one at the origin
    f = np.linspace(0.0, FS / 2, 101)
    np.testing.assert_allclose(zpk_freq_response(z, p, k, f, FS), _polyval_tf(B_SYN, A_SYN, f),
                               rtol=1e-12, atol=1e-12)


def test_from_tf_wraps_a_given_filter():
    b, a = [1.0, -1.6, 0.8], [0.5, 0.3]
    inv = InverseDesign.from_tf(b, a, FS, m=2, label="exact")
    f = np.linspace(1.0, 399.0, 57)
    np.testing.assert_allclose(inv.freq_response(f), _polyval_tf(b, a, f), rtol=1e-12)
    np.testing.assert_allclose(signal.sosfreqz(inv.sos, f, fs=FS)[1], _polyval_tf(b, a, f),
                               rtol=1e-12)
    assert inv.order == 2 and inv.max_pole_modulus == pytest.approx(0.6)  # McMillan degree
    rep = inverse_report(inv, B_SYN, A_SYN, FS)
    assert rep["max_err_band"] < 1e-12 and rep["max_err_inner"] < 1e-12
    assert rep["peak_MP"] == pytest.approx(1.0, abs=1e-12)
    # |M| peaks at Nyquist: |1 + 1.6 + 0.8| / |0.5 - 0.3| = 17
    assert rep["peak_gain_M_db"] == pytest.approx(20 * np.log10(17.0), abs=1e-9)
    assert rep["peak_gain_M_hz"] == pytest.approx(FS / 2)


def test_bandpass_prefilter():
    sos = bandpass_prefilter(FS, 50.0, 95.0, order=6)
    assert sos.shape == (3, 6)
    poles = np.concatenate([np.roots(s[3:]) for s in sos])
    assert np.max(np.abs(poles)) < 1
    _, h = signal.sosfreqz(sos, [10.0, 50.0, 69.0, 95.0, 300.0], fs=FS)
    db = 20 * np.log10(np.abs(h))
    assert db[1] == pytest.approx(-3.0103, abs=1e-3) and db[3] == pytest.approx(-3.0103, abs=1e-3)
    assert abs(db[2]) < 0.05 and db[0] < -40 and db[4] < -40
    with pytest.raises(ValueError):
        bandpass_prefilter(FS, order=5)
    with pytest.raises(ValueError):
        bandpass_prefilter(FS, 95.0, 50.0)


def test_weights():
    w = BandWeight(50.0, 95.0, gain=2.0, floor=0.1)
    np.testing.assert_allclose(w.magnitude([10.0, 50.0, 70.0, 95.0, 96.0], FS),
                               [0.1, 2.0, 2.0, 2.0, 0.1])
    hp = ButterworthWeight("highpass", 150.0, order=2, gain=0.05)
    assert hp.magnitude(150.0, FS) == pytest.approx(0.05 / np.sqrt(2), rel=1e-9)
    with pytest.raises(ValueError):
        BandWeight(95.0, 50.0)
    with pytest.raises(ValueError):
        ButterworthWeight("notch", 10.0)


def test_invalid_inputs():
    with pytest.raises(ModelError, match="all-zero numerator"):
        design_nominal_inverse([0.0, 0.0], [1.0, -1.1], FS)  # identically zero plant
    with pytest.raises(ModelError, match="zero and a pole both at z = 1.1"):
        design_nominal_inverse([0.0, 1.0, -1.1], [1.0, -1.1], FS)  # hidden unstable mode
    with pytest.raises(ValueError, match="order = 2 must exceed the 2 poles"):
        design_nominal_inverse([0.0, 1.0, 1.0], [1.0, -2.0, 1.0], FS, order=2)
    with pytest.raises(TypeError):
        design_nominal_inverse(B_SYN, A_SYN, FS, w1="band")
    with pytest.raises(ValueError, match="band_hz"):
        design_nominal_inverse(B_SYN, A_SYN, FS, band_hz=(50.0, 380.0))
    with pytest.raises(ValueError):
        design_nominal_inverse(B_SYN, A_SYN, FS, r_max=1.0)
    with pytest.raises(ValueError):
        design_nominal_inverse(B_SYN, A_SYN, FS, method="simplex")


# --------------------------------------------------------- synthetic plant
@pytest.mark.parametrize("method", ["lp", "lawson"])
def test_synthetic_min_phase_exact_inverse_without_gain_constraint(method):
    """Without W2 the exact inverse is in the basis: band error < 1e-8."""
    d = design_nominal_inverse(B_SYN, A_SYN, FS, m=2, w2=None, method=method)
    f = np.linspace(*BAND, 451)
    exact = np.exp(-4j * np.pi * f / FS) / _polyval_tf(B_SYN, A_SYN, f)
    assert np.max(np.abs(d.freq_response(f) / exact - 1)) < 1e-8
    assert inverse_report(d, B_SYN, A_SYN, FS)["max_err_band"] < 1e-8


@pytest.mark.parametrize("method", ["lp", "lawson"])
def test_synthetic_min_phase_small_gain_weight(method):
    """W2 = 1e-3 x 2nd-order high-pass at 200 Hz: |M P - z^-2| < 1e-3 over 50-95 Hz."""
    d = design_nominal_inverse(B_SYN, A_SYN, FS, m=2, method=method,
                               w2=ButterworthWeight("highpass", 200.0, order=2, gain=1e-3))
    rep = inverse_report(d, B_SYN, A_SYN, FS)
    assert rep["max_err_band"] < 1e-3
    assert d.is_stable(margin=0.005)


def test_synthetic_default_weights_and_reduction():
    """Default weights: error < 0.035 (full order), < 0.06 at order 6; stable, SOS = zpk."""
    full = design_nominal_inverse(B_SYN, A_SYN, FS)
    red = design_nominal_inverse(B_SYN, A_SYN, FS, order=6)
    r_full, r_red = inverse_report(full, B_SYN, A_SYN, FS), inverse_report(red, B_SYN, A_SYN, FS)
    print("\n" + format_report(r_full) + "\n" + format_report(r_red))
    assert r_full["max_err_band"] < 0.035 and r_full["peak_MP"] < 1.3
    assert red.order == 6 and r_red["max_err_band"] < 0.06
    assert red.max_pole_modulus <= 0.995 + 1e-12
    # the objective reported by the LP agrees with the re-evaluated weighted error
    assert r_full["max_err_band"] <= full.info["objective"] / np.cos(np.pi / 16) * 1.01
    f = np.linspace(0.0, FS / 2, 801)
    h = red.freq_response(f)
    np.testing.assert_allclose(signal.sosfreqz(red.sos, f, fs=FS)[1], h, rtol=1e-9, atol=1e-12)
    a, b, c, dd = red.state_space
    zz = np.exp(2j * np.pi * f / FS)
    eye = np.eye(a.shape[0])
    h_ss = np.array([(c @ np.linalg.solve(z * eye - a, b))[0, 0] for z in zz]) + dd[0, 0]
    np.testing.assert_allclose(h_ss, h, rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------ official GIPSA files
@pytest.fixture(scope="module")
def official(gipsa_dir):
    sec = io.loadmat(gipsa_dir / "model_sec.mat")
    inv = io.loadmat(gipsa_dir / "hinf_inv_landau_coef.mat")
    b, a = sec["B"].ravel().astype(float), sec["A"].ravel().astype(float)
    fs = 1.0 / float(np.ravel(sec["Ts"])[0])
    published = InverseDesign.from_tf(inv["numINVP"].ravel(), inv["denINVP"].ravel(), fs, m=2,
                                      label="published INVP")
    full = design_nominal_inverse(b, a, fs, m=2)
    full23 = design_nominal_inverse(b, a, fs, m=2, order=23)
    full23 = dataclasses.replace(full23, label="designed, order 23")
    return {"b": b, "a": a, "fs": fs, "published": published, "full": full, "order23": full23}


def test_official_plant_conventions(official):
    b, a, fs = official["b"], official["a"], official["fs"]
    assert fs == pytest.approx(800.0)
    assert b[0] == 0.0
    z, p, k = zpk_from_tf(b, a)
    f = np.linspace(1.0, 399.0, 399)
    np.testing.assert_allclose(zpk_freq_response(z, p, k, f, fs), _polyval_tf(b, a, f, fs),
                               rtol=1e-8)


def test_official_designed_inverse_beats_published(official):
    b, a, fs = official["b"], official["a"], official["fs"]
    reps = {key: inverse_report(official[key], b, a, fs)
            for key in ("published", "full", "order23")}
    print()
    for key, rep in reps.items():
        print(format_report(rep))
    for key in ("full", "order23"):
        d = official[key]
        print(f"{d.label}: compute time {d.info['compute_time_s']:.2f} s, "
              f"LP objective {d.info['objective']:.4f}, full order {d.info['full_order']}")
    pub = reps["published"]
    # published INVP, same code: plants.md 1.6 quotes 0.216 at 50 Hz and <= 0.156 over 55-95 Hz
    assert 0.21 < pub["max_err_band"] < 0.22 and 0.15 < pub["max_err_inner"] < 0.16
    assert pub["max_pole_modulus"] > 0.9999  # double integrator at z = 1: marginal
    for key in ("full", "order23"):
        rep, d = reps[key], official[key]
        assert rep["stable"] and d.max_pole_modulus <= 0.995 + 1e-12
        assert rep["max_err_inner"] <= pub["max_err_inner"]
        assert rep["max_err_band"] <= pub["max_err_band"]
        assert rep["peak_MP"] < 3.0
        assert d.info["zpk_rel_mismatch"] < 1e-8
    assert reps["order23"]["order"] == 23
    assert reps["full"]["max_err_inner"] < 0.045  # measured 0.039
    assert reps["order23"]["max_err_inner"] < 0.055  # measured 0.047
    f = np.linspace(0.0, fs / 2, 1601)
    d = official["order23"]
    np.testing.assert_allclose(signal.sosfreqz(d.sos, f, fs=fs)[1], d.freq_response(f),
                               rtol=1e-8, atol=1e-10)


def test_band_hz_gipsa_band_is_bit_identical_to_the_default(official):
    b, a, fs = official["b"], official["a"], official["fs"]
    d = design_nominal_inverse(b, a, fs, m=2, band_hz=(50, 95))
    ref = official["full"]
    for key in ("sos", "zeros", "poles"):
        assert np.array_equal(getattr(d, key), getattr(ref, key)), key
    assert d.gain == ref.gain and d.info["objective"] == ref.info["objective"]
    assert all(np.array_equal(x, y) for x, y in zip(d.state_space, ref.state_space))
    assert d.info["n_factored_poles"] == 0 and d.info["weights_source"]["w1"] == "band_hz"
    d0 = design_nominal_inverse(B_SYN, A_SYN, FS)
    d1 = design_nominal_inverse(B_SYN, A_SYN, FS, band_hz=(50.0, 95.0))
    assert np.array_equal(d1.sos, d0.sos) and d1.gain == d0.gain


# ---------------------------------------------------------------- default weights
def test_default_weights_scale_with_the_band():
    for fs in (800.0, 2500.0, 41760.0):
        assert default_weights((50, 95), fs) == (DEFAULT_W1, DEFAULT_W2)
    assert DEFAULT_W2[0].f_hz == 150.0 and DEFAULT_W2[1].f_hz == 25.0
    w1, (hp, lp) = default_weights((18.0, 90.0), 2500.0)
    assert w1 == BandWeight(18.0, 90.0)
    assert hp.btype == "highpass" and hp.f_hz == pytest.approx(90.0 * 150.0 / 95.0, rel=1e-15)
    assert lp.btype == "lowpass" and lp.f_hz == 9.0
    assert hp.order == lp.order == 2 and hp.gain == lp.gain == 0.05
    # -3 dB (x 0.05) at the scaled corners
    assert hp.magnitude(142.10526315789474, 2500.0) == pytest.approx(0.05 / np.sqrt(2), rel=1e-9)
    assert lp.magnitude(9.0, 2500.0) == pytest.approx(0.05 / np.sqrt(2), rel=1e-9)
    # 1000 * 150/95 = 1579 Hz > 0.45 fs: the high-pass corner is clipped to 1125 Hz
    _, (hp, _) = default_weights((100.0, 1000.0), 2500.0)
    assert hp.f_hz == 1125.0
    for bad in ((0.0, 90.0), (90.0, 18.0), (100.0, 1125.0), (10.0,)):
        with pytest.raises(ValueError, match="band_hz"):
            default_weights(bad, 2500.0)


def test_band_hz_explicit_weights_win():
    w2 = ButterworthWeight("highpass", 200.0, order=2, gain=1e-3)
    d = design_nominal_inverse(B_SYN, A_SYN, FS, band_hz=(40.0, 100.0), w2=w2)
    assert d.weights["w1"] == (BandWeight(40.0, 100.0),) and d.weights["w2"] == (w2,)
    assert d.info["weights_source"] == {"w1": "band_hz", "w2": "explicit"}
    assert d.info["pole_fmax"] == 200.0 and d.info["band_hz"] == (40.0, 100.0)
    assert inverse_report(d, B_SYN, A_SYN, FS, band=(40.0, 100.0))["max_err_band"] < 2e-3


# ------------------------------------------- poles on or outside the unit circle
FS_WS = 2500.0  # wafer-scanner stage
BAND_WS = (18.0, 90.0)


def _zoh_double_integrator(k=1.0, fs=FS_WS):
    t = 1.0 / fs
    return 0.5 * k * t * t * np.array([0.0, 1.0, 1.0]), np.array([1.0, -2.0, 1.0])


def _with_delay_and_mode(b, a, f_mode=600.0, zeta=0.02, fs=FS_WS):
    w = 2 * np.pi * f_mode
    bm, am, _ = signal.cont2discrete(([w * w], [1.0, 2 * zeta * w, w * w]), 1.0 / fs, "zoh")
    return np.convolve(np.r_[0.0, b], np.ravel(bm)), np.convolve(a, am)


def _check_consistent_forms(d, fs):
    f = np.linspace(0.0, fs / 2, 1201)
    h = d.freq_response(f)
    scale = np.max(np.abs(h))
    np.testing.assert_allclose(signal.sosfreqz(d.sos, f, fs=fs)[1], h, rtol=0, atol=1e-11 * scale)
    a, b, c, dd = d.state_space
    assert a.shape == (d.order, d.order)
    zz = np.exp(2j * np.pi * f / fs)
    eye = np.eye(a.shape[0])
    h_ss = np.array([(c @ np.linalg.solve(z * eye - a, b))[0, 0] for z in zz]) + dd[0, 0]
    np.testing.assert_allclose(h_ss, h, rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize("variant", ["rigid", "delay+mode"])
def test_double_integrator_inverse(variant):
    """Band 18-90 Hz at 2.5 kHz; m = relative degree + 1 (2 rigid, 4 with delay and mode).

    Measured max |M G - z^-m| over 18-90 Hz: 0.0478 (rigid) and 0.0479 (delay + mode).
    """
    b, a = _zoh_double_integrator()
    m = 2
    if variant == "delay+mode":
        b, a = _with_delay_and_mode(b, a)
        m = 4
    d = design_nominal_inverse(b, a, FS_WS, m=m, band_hz=BAND_WS)
    assert d.max_pole_modulus <= 0.995 + 1e-12 and d.is_stable()
    assert d.info["n_factored_poles"] == 2
    # centroid of np.roots' split pair 1 +- 2e-8: z = 1 to rounding
    np.testing.assert_allclose(d.info["factored_poles"], [1.0, 1.0], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(d.info["factored_poles_hz"], [0.0, 0.0])
    # band error from the plant polynomials directly (no pole at the band frequencies)
    f = np.linspace(*BAND_WS, 2001)
    err = np.abs(d.freq_response(f) * _polyval_tf(b, a, f, FS_WS)
                 - np.exp(-2j * np.pi * f * m / FS_WS))
    print(f"\n{variant}: max |M G - z^-{m}| over 18-90 Hz = {err.max():.4f}")
    assert err.max() < 0.05
    # double zero at z = 1: |M(e^{jw})| = |M_s(1)| w^2 (1 + O(w)) near DC, M(1) = 0
    assert np.sum(np.abs(d.zeros - 1.0) < 1e-12) == 2
    assert abs(d.freq_response([0.0])[0]) < 1e-20 * abs(d.freq_response([50.0])[0])
    w = np.array([1e-3, 1e-4, 1e-5])
    ratio = np.abs(d.freq_response(w * FS_WS / (2 * np.pi))) / w**2
    assert ratio[1] == pytest.approx(ratio[2], rel=1e-4) and ratio[0] == pytest.approx(
        ratio[2], rel=1e-2)
    # in the band M ~ z^-m / G: |M(50 Hz)| ~ 1 / |G(50 Hz)| ~ (2 pi 50)^2 / k
    assert np.abs(d.freq_response([50.0])[0]) * np.abs(
        _polyval_tf(b, a, [50.0], FS_WS)[0]) == pytest.approx(1.0, abs=0.05)
    assert d.info["zpk_rel_mismatch"] < 1e-12  # zpk of M_s vs its LP state space
    _check_consistent_forms(d, FS_WS)
    # (e) the report is finite and agrees with the direct evaluation
    rep = inverse_report(d, b, a, FS_WS, band=BAND_WS, inner_band=(20.0, 85.0))
    print(format_report(rep))
    for key, val in rep.items():
        if isinstance(val, float):
            assert np.isfinite(val), key
    assert rep["uncancelled_plant_poles"] == 0 and rep["plant_factored_poles"] == 2
    assert rep["max_err_band"] == pytest.approx(err.max(), rel=1e-3)
    assert rep["peak_MP"] < 1.5 and np.isfinite(rep["peak_gain_M_db"])


def test_report_of_an_inverse_that_does_not_cancel_the_integrator():
    b, a = _zoh_double_integrator()
    rep = inverse_report(InverseDesign.from_tf([1.0], [1.0], FS_WS, m=2), b, a, FS_WS,
                         band=BAND_WS, inner_band=(20.0, 85.0))
    assert rep["uncancelled_plant_poles"] == 2
    assert rep["peak_MP"] == np.inf and rep["peak_MP_hz"] == 0.0  # |G| = inf at DC, not NaN
    assert not any(isinstance(v, float) and np.isnan(v) for v in rep.values())


@pytest.mark.parametrize("marginal_pair", [False, True])
def test_unstable_plant_pole(marginal_pair):
    """P = P_syn / (1 - 1.02 z^-1) [x 1 / (1 - 2 cos(th) z^-1 + z^-2), 150 Hz]: M P = M_s P_s.

    P_s is then the synthetic plant, so the band error is that of the stable design
    (measured 0.0295 over 50-95 Hz with the default weights).
    """
    a = np.convolve(A_SYN, [1.0, -1.02])
    if marginal_pair:
        a = np.convolve(a, [1.0, -2.0 * np.cos(2 * np.pi * 150.0 / FS), 1.0])
    d = design_nominal_inverse(B_SYN, a, FS, m=2)
    n_u = 3 if marginal_pair else 1
    assert d.info["n_factored_poles"] == n_u and d.is_stable(margin=0.005)
    assert np.min(np.abs(d.zeros - 1.02)) < 1e-12
    if marginal_pair:
        np.testing.assert_allclose(np.sort(d.info["factored_poles_hz"]), [0.0, 150.0, 150.0],
                                   atol=1e-9)
        zpair = np.exp(2j * np.pi * 150.0 / FS)
        assert np.min(np.abs(d.zeros - zpair)) < 1e-12
        assert np.min(np.abs(d.zeros - zpair.conjugate())) < 1e-12
    f = np.linspace(*BAND, 901)
    err = np.abs(d.freq_response(f) * _polyval_tf(B_SYN, a, f) - np.exp(-4j * np.pi * f / FS))
    assert err.max() < 0.032
    rep = inverse_report(d, B_SYN, a, FS)
    assert rep["max_err_band"] == pytest.approx(err.max(), rel=1e-3)
    assert np.isfinite(rep["peak_MP"]) and rep["peak_MP"] < 1.3
    _check_consistent_forms(d, FS)
