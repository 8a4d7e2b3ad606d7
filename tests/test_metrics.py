"""Tests of benchmark.metrics against hand-computed values and the GIPSA MATLAB formulas."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmark import metrics as m

FS = 800.0
N20 = 16000  # samples in [0, 20) s at 800 Hz


def alternating(n: int, start: int = 0) -> np.ndarray:
    """+1, -1, +1, ... with sign (-1)**k for absolute sample index k."""
    return np.where((np.arange(start, start + n) % 2) == 0, 1.0, -1.0)


def piecewise_alternating(fs: float, pieces: list[tuple[float, float, float]]) -> np.ndarray:
    """Alternating +-a record; pieces = [(t_start, t_end, a), ...] covering [0, T)."""
    n = int(round(pieces[-1][1] * fs))
    y = alternating(n)
    for a0, a1, amp in pieces:
        y[int(round(a0 * fs)):int(round(a1 * fs))] *= amp
    return y


# ----------------------------------------------------------------------- independent MATLAB re-implementations
def matlab_global_attenuation(y_ol, y_cl, Fs, ED):
    """Straight transcription of global_attenuation_additional_output.m (1-based indices)."""
    Fs, ED = int(Fs), int(ED)
    mu_ol, mu_cl = sum(y_ol) / len(y_ol), sum(y_cl) / len(y_cl)   # mean(y_ol), mean(y_cl)
    y_ol2 = [v - mu_ol for v in y_ol]
    y_cl2 = [v - mu_cl for v in y_cl]
    idx = range(Fs * (ED - 3) + 1, Fs * ED + 1)          # MATLAB Fs*(ED-3)+1 : Fs*ED
    norm_ol = sum(y_ol2[i - 1] ** 2 for i in idx)
    norm_cl = sum(y_cl2[i - 1] ** 2 for i in idx)
    return 20 * math.log10(norm_ol / norm_cl)


def matlab_transient_evaluation(y, Fs, DR, Td):
    """Straight transcription of transient_evaluation.m (1-based indices)."""
    Fs, DR, Td = int(Fs), int(DR), int(Td)
    mu = sum(y) / len(y)
    y = [v - mu for v in y]
    res = range((DR - 3) * Fs, DR * Fs - 1 + 1)          # MATLAB (DR-3)*Fs : DR*Fs-1
    tr = range((Td + 2) * Fs, (Td + 5) * Fs - 1 + 1)     # MATLAB (Td+2)*Fs : (Td+5)*Fs-1
    norm_residual = sum(y[i - 1] ** 2 for i in res)
    norm_after_transient = sum(y[i - 1] ** 2 for i in tr)
    return norm_after_transient / norm_residual


def ga_form_transient(y, Fs, DR, Td):
    """transient_evaluation.m with the GA-style windows Fs*(a)+1 : Fs*b (module convention)."""
    Fs, DR, Td = int(Fs), int(DR), int(Td)
    mu = sum(y) / len(y)
    y = [v - mu for v in y]
    res = range(Fs * (DR - 3) + 1, Fs * DR + 1)
    tr = range(Fs * (Td + 2) + 1, Fs * (Td + 5) + 1)
    return sum(y[i - 1] ** 2 for i in tr) / sum(y[i - 1] ** 2 for i in res)


def brute_transient_duration(y, fs, t_on, t_end):
    """Direct loop of transient_duration.m, scanning from t_on, returning t_k - t_on."""
    n = int(round(t_end * fs))
    y = np.asarray(y[:n], float)
    y = y - y.mean()
    sigma = np.sqrt(np.var(y[int(round((t_end - 3) * fs)):n], ddof=1))
    for k in range(int(round(t_on * fs)), n):
        if abs(y[k]) <= 2.17 * sigma:
            g = int(np.count_nonzero(np.abs(y[k:]) > 4 * sigma))
            if g < (n - k) * 0.001:
                return k / fs - t_on
    return math.nan


def random_record(seed: int, n: int = N20, fs: float = FS) -> np.ndarray:
    """Noise + offset + a decaying 70 Hz tone switched on at 5 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    tone = 0.05 * np.sin(2 * np.pi * 70 * t) * (t >= 5) * (0.02 + np.exp(-(t - 5) / 0.6))
    return 0.3 + 1.2e-3 * rng.standard_normal(n) + tone


# ----------------------------------------------------------------------- windows
def test_window_slice_ga_window():
    assert m.window_slice(800, 17.0, 20.0) == slice(13600, 16000)
    assert m.window_slice(800, 16.0, 19.0) == slice(12800, 15200)
    assert m.window_slice(1000, 0.0, 0.0015) == slice(0, 2)      # 1.5 rounds up


@pytest.mark.parametrize("args, name", [
    ((800, 20.0, 17.0), "t_end"),
    ((800, 5.0, 5.0), "t_end"),
    ((800, -1.0, 2.0), "t_start"),
    ((0.0, 1.0, 2.0), "fs"),
    ((800, float("nan"), 2.0), "t_start"),
    ((800, 1.0, 1.0 + 1e-5), "window"),
])
def test_window_slice_rejects(args, name):
    with pytest.raises(ValueError, match=name):
        m.window_slice(*args)


def test_energy_mean_square_max_abs():
    y = piecewise_alternating(FS, [(0, 5, 1.0), (5, 8, 3.0), (8, 10, 0.5)])
    assert m.energy(y, FS, 5.0, 8.0) == pytest.approx(2400 * 9.0, rel=1e-12)
    assert m.mean_square(y, FS, 5.0, 8.0) == pytest.approx(9.0, rel=1e-12)
    assert m.max_abs(y, FS, 5.0, 10.0) == 3.0
    assert m.max_abs(y, FS, 8.0, 10.0) == 0.5
    # constant offset removed by the mean over [0, 10): the record mean is 0 before it
    assert m.energy(y + 2.0, FS, 5.0, 8.0, remove_mean_until=10.0) == pytest.approx(21600.0, rel=1e-12)
    # without removal the offset counts: sum (2 +- 3)^2 = 1200*25 + 1200*1
    assert m.energy(y + 2.0, FS, 5.0, 8.0) == pytest.approx(31200.0, rel=1e-12)
    # mean over [0, 5) only: that piece is +-1 so its mean is the offset itself
    assert m.energy(y + 2.0, FS, 5.0, 8.0, remove_mean_until=5.0) == pytest.approx(21600.0, rel=1e-12)


# ----------------------------------------------------------------------- GA
def test_ga_known_norms():
    # OL: +-1 on [0,17), +-2 on [17,20) -> N2_ol = 2400*4; CL: +-0.02 on [17,20) -> 2400*4e-4
    y_ol = piecewise_alternating(FS, [(0, 17, 1.0), (17, 20, 2.0)])
    y_cl = piecewise_alternating(FS, [(0, 17, 1.0), (17, 20, 0.02)])
    assert m.global_attenuation(y_ol, y_cl, FS) == pytest.approx(80.0, abs=1e-9)
    # offsets are removed by the mean over [0, 20)
    assert m.global_attenuation(y_ol + 3.0, y_cl - 7.0, FS) == pytest.approx(80.0, abs=1e-9)


def test_ga_scaled_closed_loop_is_40_db():
    y = random_record(1)
    assert m.global_attenuation(y, 0.1 * y, FS) == pytest.approx(40.0, abs=1e-9)


def test_ga_ignores_samples_after_t_off():
    y_ol = random_record(2)
    y_cl = random_record(3) * 0.3
    ga = m.global_attenuation(y_ol, y_cl, FS)
    tail = np.full(8000, 100.0)                      # 10 s of junk after t_off
    ga_long = m.global_attenuation(np.r_[y_ol, tail], np.r_[y_cl, -tail], FS)
    assert ga_long == ga


def test_ga_matches_gipsa_matlab_formula():
    y_ol = random_record(10)
    y_cl = 0.02 * random_record(11) + 1e-3 * np.sin(np.arange(N20) / 3.0)
    expected = matlab_global_attenuation(list(y_ol), list(y_cl), 800, 20)
    assert m.global_attenuation(y_ol, y_cl, FS, t_off=20.0) == pytest.approx(expected, rel=1e-9)
    # the 2010 default ED = 15 on a 15-s record
    n15 = 12000
    expected15 = matlab_global_attenuation(list(y_ol[:n15]), list(y_cl[:n15]), 800, 15)
    assert m.global_attenuation(y_ol, y_cl, FS, t_off=15.0) == pytest.approx(expected15, rel=1e-9)


def test_ga_zero_closed_loop_is_inf():
    y_ol = piecewise_alternating(FS, [(0, 20, 1.0)])
    y_cl = np.zeros(N20)
    assert m.global_attenuation(y_ol, y_cl, FS) == math.inf


@pytest.mark.parametrize("bad_ol, bad_cl, kwargs, name", [
    (np.ones((2, N20)), None, {}, "y_ol"),
    (None, np.r_[np.ones(N20 - 1), np.nan], {}, "y_cl"),
    (np.r_[np.inf, np.ones(N20 - 1)], None, {}, "y_ol"),
    (None, np.ones(N20 - 1), {}, "y_cl"),              # one sample short
    (None, None, {"t_off": 2.0}, "t_off"),
    (None, None, {"fs": -800.0}, "fs"),
    (np.zeros(N20), None, {}, "y_ol"),                 # zero OL energy
])
def test_ga_rejects(bad_ol, bad_cl, kwargs, name):
    y_ol = random_record(4) if bad_ol is None else bad_ol
    y_cl = random_record(5) if bad_cl is None else bad_cl
    fs = kwargs.pop("fs", FS)
    with pytest.raises(ValueError, match=name):
        m.global_attenuation(y_ol, y_cl, fs, **kwargs)


@settings(max_examples=40, deadline=None)
@given(scale=st.floats(min_value=1e-4, max_value=1e4), seed=st.integers(0, 2**16))
def test_ga_invariant_to_common_scaling(scale, seed):
    fs = 100.0
    y_ol = random_record(seed, n=2000, fs=fs)
    y_cl = 0.05 * random_record(seed + 1, n=2000, fs=fs)
    ga = m.global_attenuation(y_ol, y_cl, fs)
    assert m.global_attenuation(scale * y_ol, scale * y_cl, fs) == pytest.approx(ga, rel=1e-9, abs=1e-9)


# ----------------------------------------------------------------------- transient ratio
STEP = [(0, 5, 0.1), (5, 7, 5.0), (7, 10, 3.0), (10, 20, 2.0)]


def test_transient_ratio_step_record():
    y = piecewise_alternating(FS, STEP) + 0.25
    # ||e||^2 over [7,10) = 2400*9, over [17,20) = 2400*4
    assert m.transient_ratio(y, FS) == pytest.approx(2.25, rel=1e-12)
    # gipsa_indexing: both windows one sample earlier; sample 5599 (t = 6.99875 s) is +-5
    expected = (2399 * 9.0 + 25.0) / (2400 * 4.0)
    assert m.transient_ratio(y, FS, gipsa_indexing=True) == pytest.approx(expected, rel=1e-12)
    assert m.transient_score_pct(2.25) == pytest.approx((2.42 - 2.25) / 1.21 * 100, rel=1e-12)


def test_transient_ratio_matches_both_matlab_forms():
    y = random_record(20)
    exact = matlab_transient_evaluation(list(y), 800, 20, 5)
    ga_form = ga_form_transient(list(y), 800, 20, 5)
    got_gipsa = m.transient_ratio(y, FS, 5.0, 20.0, gipsa_indexing=True)
    got_default = m.transient_ratio(y, FS, 5.0, 20.0)
    assert got_gipsa == pytest.approx(exact, rel=1e-9)
    assert got_default == pytest.approx(ga_form, rel=1e-9)
    assert abs(got_gipsa - got_default) > 1e-9 * got_default    # the forms differ


def test_transient_ratio_default_windows_equal_ga_window():
    y = random_record(21)
    yc = y - y[:N20].mean()
    e_res = float(np.sum(yc[13600:16000] ** 2))
    e_tr = float(np.sum(yc[5600:8000] ** 2))
    assert m.transient_ratio(y, FS) == pytest.approx(e_tr / e_res, rel=1e-12)
    assert e_res == pytest.approx(m.energy(y, FS, 17.0, 20.0, remove_mean_until=20.0), rel=1e-12)


@pytest.mark.parametrize("kwargs, name", [
    ({"t_on": 16.0}, "t_off"),          # transient window past t_off
    ({"t_on": -1.0}, "t_on"),
    ({"t_off": 25.0}, "y"),             # record of 20 s too short
])
def test_transient_ratio_rejects(kwargs, name):
    with pytest.raises(ValueError, match=name):
        m.transient_ratio(random_record(22), FS, **kwargs)


def test_transient_ratio_rejects_bad_signal():
    with pytest.raises(ValueError, match="y"):
        m.transient_ratio(np.r_[random_record(23)[:-1], np.nan], FS)
    with pytest.raises(ValueError, match="1-D"):
        m.transient_ratio(random_record(23)[None, :], FS)


@pytest.mark.parametrize("ratio, pct", [
    (0.0, 100.0), (1.0, 100.0), (1.21, 100.0), (1.815, 50.0), (2.0, (2.42 - 2.0) / 1.21 * 100),
    (2.42, 0.0), (5.0, 0.0),
])
def test_transient_score(ratio, pct):
    assert m.transient_score_pct(ratio) == pytest.approx(pct, rel=1e-12, abs=1e-12)


def test_transient_score_rejects():
    for bad in (float("nan"), -0.1, float("inf")):
        with pytest.raises(ValueError, match="ratio"):
            m.transient_score_pct(bad)


# ----------------------------------------------------------------------- transient duration
def td_record(n_outliers: int) -> np.ndarray:
    """+-1 everywhere, +-10 on [5, 6.5) s, n_outliers samples of +-5 from sample 6000 on."""
    y = piecewise_alternating(FS, [(0, 5, 1.0), (5, 6.5, 10.0), (6.5, 20, 1.0)])
    y[6000:6000 + n_outliers] *= 5.0
    return y


def test_transient_duration_known_answer():
    # sigma ~ 1.0002 (last 3 s, ddof=1): thresholds 2.17 and 4.0; the mean is exactly 0.
    # 10 outliers in the 10800 samples after 6.5 s are < 0.1 % (10.8): TD = 6.5 - 5.
    assert m.transient_duration(td_record(10), FS) == pytest.approx(1.5, abs=1e-12)
    # 12 outliers are too many until the last of them (sample 6011) is passed
    assert m.transient_duration(td_record(12), FS) == pytest.approx(6012 / 800 - 5.0, abs=1e-12)
    # longer record: samples after t_end are ignored
    assert m.transient_duration(np.r_[td_record(10), 50 * np.ones(800)], FS) == pytest.approx(1.5)


def test_transient_duration_never_converges_is_nan():
    # zeros with a +-1 spike every 100 samples up to the last one: sigma ~ 0.1, every
    # suffix holds >= 1 % of samples above 4 sigma
    y = np.zeros(N20)
    spikes = np.arange(N20 - 1, 3999, -100)
    y[spikes] = np.where(np.arange(spikes.size) % 2 == 0, 1.0, -1.0)
    assert math.isnan(m.transient_duration(y, FS))


@pytest.mark.parametrize("seed", [30, 31, 32])
def test_transient_duration_matches_brute_force(seed):
    fs = 100.0
    y = random_record(seed, n=2000, fs=fs)
    got = m.transient_duration(y, fs, 5.0, 20.0)
    want = brute_transient_duration(y, fs, 5.0, 20.0)
    assert got == pytest.approx(want, abs=1e-12)
    assert 0.0 < got < 10.0


@pytest.mark.parametrize("kwargs, name", [
    ({"t_on": 20.0}, "t_end"), ({"t_end": 25.0}, "y"), ({"t_on": -2.0}, "t_on"),
    ({"t_end": 2.0, "t_on": 1.0}, "t_end"),
])
def test_transient_duration_rejects(kwargs, name):
    with pytest.raises(ValueError, match=name):
        m.transient_duration(td_record(0), FS, **kwargs)


# ----------------------------------------------------------------------- PSD
def test_psd_bin_centred_sine_exact():
    # bin nfft/4 = 200 Hz: the symmetric window's DFT vanishes at bin nfft/2, so there is
    # no leakage from the negative-frequency image and the level is exact
    amp, nfft = 0.37, 512
    t = np.arange(2400) / FS
    x = amp * np.sin(2 * np.pi * 200.0 * t + 0.3)
    f, p = m.psd_db(x, FS, nfft)
    assert f.shape == p.shape == (257,)
    assert f[1] == 1.5625 and f[-1] == 400.0 and f[128] == 200.0
    assert p[128] == pytest.approx(20 * math.log10(amp / math.sqrt(2)), abs=1e-9)


def test_psd_bin_centred_sine_other_bin():
    # 75 Hz = bin 48: the image leaks ~2e-7 of the amplitude, i.e. < 2e-6 dB
    amp = 0.1
    x = amp * np.cos(2 * np.pi * 75.0 * np.arange(2400) / FS)
    f, p = m.psd_db(x, FS)
    assert f[48] == 75.0
    assert p[48] == pytest.approx(20 * math.log10(amp / math.sqrt(2)), abs=1e-5)
    assert int(np.argmax(p)) == 48


def test_psd_matches_scipy_welch():
    rng = np.random.default_rng(40)
    x = 0.5 + rng.standard_normal(2400)
    nfft = 512
    f, p = m.psd_db(x, FS, nfft)
    w = ss.windows.hann(nfft + 2)[1:-1]
    fw, pw = ss.welch(x, FS, window=w, nperseg=nfft, noverlap=nfft // 2, detrend=False,
                      scaling="spectrum", return_onesided=True)
    # scipy doubles the interior one-sided bins only; spectre_psd_rms doubles all bins
    pw = pw.copy()
    pw[[0, -1]] *= 2.0
    np.testing.assert_allclose(f, fw, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p, 10 * np.log10(pw), rtol=0, atol=1e-9)


def test_psd_window_and_segment_count():
    w = ss.windows.hann(514)[1:-1]
    k = np.arange(1, 513)
    np.testing.assert_allclose(w, 0.5 * (1 - np.cos(2 * np.pi * k / 513)), atol=1e-15)
    # 2400 samples -> fix((2400-256)/256) = 8 segments, so samples 2304.. are unused
    rng = np.random.default_rng(41)
    x = rng.standard_normal(2400)
    y = x.copy()
    y[2304:] = 99.0
    np.testing.assert_array_equal(m.psd_db(x, FS)[1], m.psd_db(y, FS)[1])
    z = x.copy()
    z[2303] = 99.0
    assert not np.array_equal(m.psd_db(x, FS)[1], m.psd_db(z, FS)[1])


def test_psd_zero_signal_is_floored():
    _, p = m.psd_db(np.zeros(1024), FS)
    np.testing.assert_array_equal(p, np.full(257, 20 * math.log10(1e-300)))


@pytest.mark.parametrize("x, kwargs, name", [
    (np.zeros(511), {}, "x"), (np.zeros((2, 1024)), {}, "x"), (np.zeros(1024), {"nfft": 511}, "nfft"),
    (np.r_[np.zeros(1023), np.inf], {}, "x"), (np.zeros(1024), {"fs": 0.0}, "fs"),
])
def test_psd_rejects(x, kwargs, name):
    fs = kwargs.pop("fs", FS)
    with pytest.raises(ValueError, match=name):
        m.psd_db(x, fs, **kwargs)


# ----------------------------------------------------------------------- DA and MA
def tone_record(freqs, amps, seed=50, noise=1e-4, n=N20):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    y = noise * rng.standard_normal(n)
    for f, a in zip(freqs, amps):
        y += a * np.sin(2 * np.pi * f * t + 0.7 * f)
    return y


def test_da_identical_records_is_zero():
    y = tone_record([60.0, 80.0], [0.1, 0.05])
    np.testing.assert_array_equal(m.disturbance_attenuation(y, y, FS, [60.0, 80.0]), [0.0, 0.0])


def test_da_known_factor():
    y_ol = tone_record([75.0], [0.1])
    # the whole record scaled by 10**-2.5: DA = 50 dB exactly, any tone frequency
    da = m.disturbance_attenuation(y_ol, y_ol * 10 ** -2.5, FS, 75.0)
    assert da.shape == (1,)
    assert da[0] == pytest.approx(50.0, abs=1e-9)
    y2 = tone_record([72.3], [0.1])
    assert m.disturbance_attenuation(y2, 0.01 * y2, FS, [72.3])[0] == pytest.approx(40.0, abs=1e-9)


def test_da_sine_attenuated_over_common_noise():
    # only the tone is attenuated (by 1000 = 60 dB); the noise floor (-100 dB) limits DA
    t = np.arange(N20) / FS
    rng = np.random.default_rng(51)
    noise = 1e-5 * rng.standard_normal(N20)
    sine = 0.1 * np.sin(2 * np.pi * 200.0 * t)
    y_ol, y_cl = sine + noise, 1e-3 * sine + noise
    da = m.disturbance_attenuation(y_ol, y_cl, FS, [199.0])       # tone guessed 1 Hz off
    f, p_cl = m.psd_db(y_cl[12800:15200], FS)
    _, p_ol = m.psd_db(y_ol[12800:15200], FS)
    assert int(np.argmax(p_ol)) == 128
    assert da[0] == pytest.approx(p_ol[128] - p_cl[128], abs=1e-12)
    assert 55.0 < da[0] < 60.5


def test_da_uses_open_loop_peak_bin():
    # OL peak at 75 Hz; the CL has its own larger residual at 76.5625 Hz (bin 49).
    y_ol = tone_record([75.0], [0.1])
    y_cl = 1e-3 * tone_record([75.0], [0.1]) + tone_record([76.5625], [0.01], seed=52)
    _, p_ol = m.psd_db(y_ol[12800:15200], FS)
    _, p_cl = m.psd_db(y_cl[12800:15200], FS)
    da = m.disturbance_attenuation(y_ol, y_cl, FS, [76.0])
    assert da[0] == pytest.approx(p_ol[48] - p_cl[48], abs=1e-12)


def test_da_rejects():
    y = tone_record([75.0], [0.1])
    with pytest.raises(ValueError, match="freqs_hz"):
        m.disturbance_attenuation(y, y, FS, [450.0])
    with pytest.raises(ValueError, match="freqs_hz"):
        m.disturbance_attenuation(y, y, FS, [np.nan])
    with pytest.raises(ValueError, match="window"):
        m.disturbance_attenuation(y, y, FS, [75.0], window=(19.0, 16.0))
    with pytest.raises(ValueError, match="y_cl"):
        m.disturbance_attenuation(y, y[:15000], FS, [75.0])
    with pytest.raises(ValueError, match="y_ol"):
        m.disturbance_attenuation(y[:, None], y, FS, [75.0])


@settings(max_examples=40, deadline=None)
@given(f0=st.floats(min_value=2.5, max_value=397.5), amp=st.floats(min_value=1e-3, max_value=1.0))
def test_da_identical_records_zero_property(f0, amp):
    y = tone_record([f0], [amp], n=3200)
    da = m.disturbance_attenuation(y, y.copy(), FS, [f0, 0.5 * (f0 + 200.0)], window=(0.5, 3.5))
    np.testing.assert_array_equal(da, [0.0, 0.0])


def test_ma_finds_injected_amplification():
    t = np.arange(N20) / FS
    rng = np.random.default_rng(60)
    noise = 1e-3 * rng.standard_normal(N20)
    bump = 0.05 * np.sin(2 * np.pi * 200.0 * t)           # bin 128 of 512
    y_ol, y_cl = noise, noise + bump
    ma, f_ma = m.max_amplification(y_ol, y_cl, FS)
    assert f_ma == 200.0
    # expected: the sine's level over the OL noise level at 200 Hz (independent scipy PSD)
    w = ss.windows.hann(514)[1:-1]
    _, pw = ss.welch(y_ol[12800:15200], FS, window=w, nperseg=512, noverlap=256,
                     detrend=False, scaling="spectrum")
    expected = 20 * math.log10(0.05 / math.sqrt(2)) - 10 * math.log10(pw[128])
    assert ma == pytest.approx(expected, abs=0.2)
    assert ma > 20.0


def test_ma_respects_f_min_and_matlab_index_10():
    t = np.arange(N20) / FS
    rng = np.random.default_rng(61)
    noise = 1e-3 * rng.standard_normal(N20)
    low = 0.1 * np.sin(2 * np.pi * 12.5 * t)               # bin 8: below 14 Hz, ignored
    edge = 0.02 * np.sin(2 * np.pi * 14.0625 * t)          # bin 9 = MATLAB index 10, used
    ma, f_ma = m.max_amplification(noise, noise + low + edge, FS)
    assert f_ma == 14.0625
    ma0, f0 = m.max_amplification(noise, noise + low + edge, FS, f_min=0.0)
    assert f0 == 12.5 and ma0 > ma
    ma_id, _ = m.max_amplification(noise, noise, FS)
    assert ma_id == 0.0
    ma_att, _ = m.max_amplification(noise, 0.5 * noise, FS)
    assert ma_att == pytest.approx(20 * math.log10(0.5), abs=1e-9)


def test_ma_rejects():
    y = tone_record([75.0], [0.1])
    with pytest.raises(ValueError, match="f_min"):
        m.max_amplification(y, y, FS, f_min=500.0)
    with pytest.raises(ValueError, match="window"):
        m.max_amplification(y, y, FS, window=(16.0,))
    with pytest.raises(ValueError, match="y_ol"):
        m.max_amplification(y[:1000], y, FS)
    with pytest.raises(ValueError, match="nfft"):
        m.max_amplification(y, y, FS, nfft=500.5)


# ----------------------------------------------------------------------- 3 sigma
def test_three_sigma():
    assert m.three_sigma([1.0, -1.0, 1.0, -1.0]) == pytest.approx(3.0, rel=1e-15)
    assert m.three_sigma([2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]) == pytest.approx(6.0, rel=1e-15)
    x_ol = 2.0 * alternating(100)
    assert m.three_sigma_reduction_pct(x_ol, 0.25 * x_ol + 3.0) == pytest.approx(75.0, rel=1e-12)
    assert m.three_sigma_reduction_pct(x_ol, 2 * x_ol) == pytest.approx(-100.0, rel=1e-12)
    with pytest.raises(ValueError, match="x_ol"):
        m.three_sigma_reduction_pct(np.ones(10), x_ol)
    with pytest.raises(ValueError, match="x_cl"):
        m.three_sigma_reduction_pct(x_ol, [1.0, np.nan])
    with pytest.raises(ValueError, match="x"):
        m.three_sigma([])


# ----------------------------------------------------------------------- BSI
def test_satisfaction_forms():
    assert m.ga_satisfaction_pct(30.0, 30.0) == 100.0
    assert m.ga_satisfaction_pct(35.0, 30.0) == 100.0
    assert m.ga_satisfaction_pct(24.0, 30.0) == pytest.approx(80.0, rel=1e-12)
    assert m.ga_satisfaction_pct(-10.0, 30.0) == 0.0
    assert m.ga_satisfaction_pct(math.inf, 30.0) == 100.0
    assert m.da_satisfaction_pct(36.0, 40.0) == pytest.approx(90.0, rel=1e-12)
    np.testing.assert_allclose(m.da_satisfaction_pct([45.0, 30.0, 0.0], 40.0), [100.0, 75.0, 0.0])
    assert m.ma_satisfaction_pct(6.0, 6.0) == 100.0
    assert m.ma_satisfaction_pct(-3.0, 6.0) == 100.0
    assert m.ma_satisfaction_pct(7.5, 6.0) == pytest.approx(75.0, rel=1e-12)
    assert m.ma_satisfaction_pct(20.0, 6.0) == 0.0
    assert isinstance(m.ga_satisfaction_pct(24.0, 30.0), float)
    assert m.benchmark_satisfaction_pct([100.0, 80.0, 90.0]) == pytest.approx(90.0, rel=1e-15)
    assert m.benchmark_satisfaction_pct([100.0, np.array([50.0, 0.0])]) == pytest.approx(50.0)
    assert m.benchmark_satisfaction_pct(np.array([20.0, 40.0])) == pytest.approx(30.0)


def test_satisfaction_rejects():
    with pytest.raises(ValueError, match="spec_db"):
        m.ga_satisfaction_pct(30.0, 0.0)
    with pytest.raises(ValueError, match="da_db"):
        m.da_satisfaction_pct([np.nan], 40.0)
    with pytest.raises(ValueError, match="ma_db"):
        m.ma_satisfaction_pct(np.nan, 6.0)
    with pytest.raises(ValueError, match="scores"):
        m.benchmark_satisfaction_pct([])
    with pytest.raises(ValueError, match="scores"):
        m.benchmark_satisfaction_pct([100.0, np.nan])


def test_end_to_end_chen_style_figures():
    """A synthetic OL/CL pair through every Table II metric gives consistent numbers."""
    t = np.arange(N20) / FS
    rng = np.random.default_rng(70)
    noise = 1.245e-3 * rng.standard_normal(N20)
    on = t >= 5.0
    dist = 0.012 * np.sin(2 * np.pi * 75.0 * t) * on
    y_ol = noise + dist
    y_cl = noise + dist * np.exp(-np.clip(t - 5.0, 0, None) / 0.3)
    ga = m.global_attenuation(y_ol, y_cl, FS)
    da = m.disturbance_attenuation(y_ol, y_cl, FS, [75.0])[0]
    ma, _ = m.max_amplification(y_ol, y_cl, FS)
    ratio = m.transient_ratio(y_cl, FS)
    td = m.transient_duration(y_cl, FS)
    # OL window energy ~ 2400*(0.012^2/2 + noise var); CL ~ 2400*noise var
    expected_ga = 20 * math.log10((0.012 ** 2 / 2 + 1.245e-3 ** 2) / 1.245e-3 ** 2)
    assert ga == pytest.approx(expected_ga, abs=0.5)
    assert da > 25.0
    assert abs(ma) < 3.0
    assert ratio == pytest.approx(1.0, abs=0.15)
    assert m.transient_score_pct(ratio) == 100.0
    assert 0.0 < td < 2.0
