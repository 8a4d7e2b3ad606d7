"""Tests of benchmark.inverse: the eq. (7) nominal inverse and its report.

Synthetic tests use a stable minimum-phase plant P = z^-2 (0.5 + 0.3 z^-1) /
(1 - 1.6 z^-1 + 0.8 z^-2), whose exact m = 2 inverse is stable.  Official tests load
model_sec.mat and hinf_inv_landau_coef.mat at run time from the ``gipsa_dir`` fixture
(all-rights-reserved data: no coefficient is written here) and compare the designed
inverse with the published INVP using the same report code.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import io, signal

from benchmark.errors import ModelError
from benchmark.inverse import (
    BandWeight,
    ButterworthWeight,
    InverseDesign,
    bandpass_prefilter,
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
    with pytest.raises(ModelError):
        design_nominal_inverse([0.0, 1.0], [1.0, -1.1], FS)  # unstable plant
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
