"""Each compiled stage of the adaptive NBDO kernel alone, on hand-made states with known answers.

The stages are those of :mod:`benchmark.algorithms._anbdo_kernels` (signals, detection,
PAA, Q update, Q filtering, logging); the states come from the algorithm's own build on
a small synthetic loop and are then set by hand.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from benchmark import qfilter as qf
from benchmark.algorithms import _anbdo_kernels as K
from benchmark.lti import DiscreteTF
from benchmark.plant import Plant, WhiteNoise
from benchmark.registry import make_algorithm

FS = 800.0
G_B = [0.0, 0.0, 0.5]          # G = 0.5 z^-2


def plant(controller=(0.0,), band_hz=(50.0, 95.0), search_band_hz=(40.0, 110.0)) -> Plant:
    """G = 0.5 z^-2, W = z^-1, baseline feedback ``controller`` (numerator, C = B_c / 1)."""
    g = DiscreteTF(G_B, [1.0], FS, "G")
    w = DiscreteTF([0.0, 1.0], [1.0], FS, "W")
    c = DiscreteTF(list(controller), [1.0], FS, "C")
    return Plant("stages", FS, g, w, g, c, WhiteNoise(0.0), band_hz=band_hz, search_band_hz=search_band_hz)


def build(name="anbdo-multiq", loop=None, n_samples=2000, log_interval=1, **params):
    """A fresh algorithm and its kernel state on ``loop`` (default: no baseline controller);
    the stages are tested with the table damping rule unless ``alpha_rule`` is given."""
    params.setdefault("alpha_rule", "table")
    algo = make_algorithm(name, inverse="ls", **params)
    algo.reset((loop or plant()).loop_context(n_samples, log_interval=log_interval))
    return algo, algo.kernel()[1]


# ----------------------------------------------------------------------------------------------
# 1. signals
def test_signals_without_controller_are_dhat_and_the_observer_signal():
    _, st = build(prefilter_order=0, m=2)
    rng = np.random.default_rng(0)
    y, u = rng.standard_normal(300), rng.standard_normal(300)
    out = np.array([K.observer_signals(st, y[k], u[k - 1] if k else 0.0) for k in range(y.size)])
    u_prev = np.concatenate([[0.0], u[:-1]])
    gu = signal.lfilter(G_B[1:], [1.0], u_prev)            # G_n u(k) from u(k-1): 0.5 u(k-2)
    np.testing.assert_allclose(out[:, 0], y - gu, rtol=0, atol=1e-13)
    my = signal.sosfilt(st.m_sos, y)
    np.testing.assert_allclose(out[:, 1], my - np.concatenate([[0.0], u_prev[:-1]]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(st.w_hist, out[::-1, 0][: st.w_hist.size])    # w(k) ... w(k-2n)


def test_signals_with_controller_equal_the_sensitivity_form():
    """y - T_a a(k-1) is (1/(1 + G_n C)) (y - G_n u) in the loop u = -C y + a (no saturation)."""
    c_b = [0.3, -0.1]
    _, st = build(loop=plant(controller=c_b), prefilter_order=0)
    assert st.ta_sos.shape[0] > 0
    rng = np.random.default_rng(1)
    size = 400
    d_out, a = rng.standard_normal(size), rng.standard_normal(size)
    y, u = np.zeros(size), np.zeros(size)
    for k in range(size):        # y = G u + d_out, u = -C y + a
        y[k] = d_out[k] + 0.5 * (u[k - 2] if k >= 2 else 0.0)
        u[k] = -(c_b[0] * y[k] + c_b[1] * (y[k - 1] if k else 0.0)) + a[k]
    w = np.empty(size)
    for k in range(size):
        st.S[K.S_A_PREV] = a[k - 1] if k else 0.0
        w[k], _ = K.observer_signals(st, y[k], u[k - 1] if k else 0.0)
    gu = 0.5 * np.concatenate([[0.0, 0.0], u[:-2]])
    one_plus_gc = np.polyadd(np.convolve(G_B, c_b)[::-1], [1.0])[::-1]      # 1 + G C (G = B/1, C = B_c/1)
    np.testing.assert_allclose(w, signal.lfilter([1.0], one_plus_gc, y - gu), rtol=0, atol=1e-11)
    # which is the output disturbance seen through the sensitivity, whatever a did
    np.testing.assert_allclose(w, signal.lfilter([1.0], one_plus_gc, d_out), rtol=0, atol=1e-11)


def test_observer_signal_on_an_integrating_plant():
    """Test stage (double integrator, baseline controller): M has a zero at z = 1 (the pole
    of G), r = M y - u(k-m) estimates the input force d(k-m) (|M G - z^-m| ~ 0.04 in band)
    and w stays bounded where G_n u alone would integrate."""
    from benchmark.algorithms.baseline import Baseline
    from benchmark.registry import load_plant
    from benchmark.simulate import loop_inputs, simulate

    stage = load_plant("test-stage")
    algo = make_algorithm("anbdo-directq")
    algo.reset(stage.loop_context(100))
    st = algo.kernel()[1]
    zeros = np.concatenate([np.roots(row[:3]) if row[0] else np.roots(row[1:3]) for row in st.m_sos])
    assert np.min(np.abs(zeros - 1.0)) < 1e-9
    fs, m = stage.fs, int(algo.params["m"])
    k = np.arange(int(4 * fs))
    d = np.where(k >= fs, np.sin(2 * np.pi * 40.0 * k / fs), 0.0)
    loop = simulate(stage, Baseline(), loop_inputs(stage, d, np.zeros(k.size)))
    out = np.array([K.observer_signals(st, loop.y[i], loop.u[i - 1] if i else 0.0) for i in k])
    tail = k[-int(fs):]
    assert np.max(np.abs(out[tail, 1] - d[tail - m])) < 0.05
    assert np.max(np.abs(out[:, 0])) < 2.0 * np.max(np.abs(loop.y))


# ----------------------------------------------------------------------------------------------
# 2. detection
def _ema(x, c, x0=0.0):
    out, v = np.empty(x.size), x0
    for i, xi in enumerate(x):
        v += c * (xi - v)
        out[i] = v
    return out


def test_detection_flag_after_an_energy_step_and_removal():
    _, st = build(warm_s=0.1, tau_fast_s=0.05, tau_floor_s=1.0, thr_on_db=10.0, thr_off_db=5.0,
                  off_hold_s=0.05)
    warm = int(st.PI[K.PI_WARM])
    on, off = 400, 900
    w = np.where((np.arange(1400) >= on) & (np.arange(1400) < off), 10.0, 1.0)    # +20 dB between
    w = w * np.where(np.arange(1400) % 2, 1.0, -1.0)                              # w^2 is the step
    flags, rising = [], []
    for k, v in enumerate(w):
        r = K.detect(st, k, v)
        if r:
            K.start_adaptation(st)
        rising.append(r)
        flags.append(int(st.SI[K.SI_DET]))
    # reference: fast energy (EMA of w^2); the floor is 1 (w^2 = 1 in warm-up) and follows
    # w^2 with the slow EMA until the detection, then is frozen
    fast = _ema(w * w, st.P[K.P_C_FAST])
    floor, first = 1.0, None
    for k in range(warm, w.size):
        if fast[k] > 10.0 * floor:
            first = k
            break
        floor += st.P[K.P_C_FLOOR] * (w[k] ** 2 - floor)
    assert on < first < on + 10 and rising.count(True) == 1 and rising[first]
    assert not any(flags[:first]) and all(flags[first:off])
    assert st.SI[K.SI_N_DETECT] == 1 and st.SI[K.SI_STAGE] == 0          # removed again: idle
    below = int(np.flatnonzero((fast < 10 ** 0.5 * floor) & (np.arange(w.size) >= off))[0])
    hold = int(st.PI[K.PI_OFF_HOLD])
    assert flags[below + hold - 2] == 1 and flags[below + hold - 1] == 0


def test_start_adaptation_resets_the_paa():
    _, st = build(n=2, lambda0=0.93, f0_rls=1000.0)
    st.S[K.S_EW] = 0.25
    st.theta[:] = [0.3, -0.2]
    K.start_adaptation(st)
    assert st.SI[K.SI_STAGE] == 1 and st.S[K.S_LAMBDA] == 0.93
    np.testing.assert_array_equal(st.F, 1000.0 / 0.25 * np.eye(2))
    np.testing.assert_array_equal(st.theta_c, st.theta)


# ----------------------------------------------------------------------------------------------
# 3. parameter adaptation
def _run_paa(st, w_record, with_error=True):
    """Feed ``w_record`` (its first 2n samples fill the history) through adapt (+ prediction_error)."""
    hist = st.w_hist.size
    st.w_hist[:] = w_record[:hist][::-1]
    for k, v in enumerate(w_record[hist:]):
        st.w_hist[1:] = st.w_hist[:-1].copy()
        st.w_hist[0] = v
        K.adapt(st, k + 1, 1)
        if with_error:
            K.prediction_error(st)


@pytest.mark.parametrize("paa, tol", [("rls", 1e-9), ("oe", 1e-7)])
@pytest.mark.parametrize("tones_hz", [[63.3], [55.0, 82.0]])
def test_paa_converges_on_clean_sinusoids(paa, tol, tones_hz):
    """RLS (exact regression from the first step) and the OE PAA (its error filter has a
    transient) identify the parameters of clean tones."""
    n = len(tones_hz)
    _, st = build(n=n, paa=paa, lambda0=0.95, lambda_bar=0.99, alpha_paa_start=0.5, f0_oe=1000.0)
    k = np.arange(4000)
    w = sum(np.sin(2 * np.pi * f * k / FS + i) for i, f in enumerate(tones_hz))
    st.S[K.S_EW] = np.mean(w ** 2)
    st.S[K.S_EW2] = st.S[K.S_EW]
    st.SI[K.SI_DET] = 1
    K.start_adaptation(st)
    assert st.SI[K.SI_STAGE] == (1 if paa == "rls" else 2)
    _run_paa(st, w)
    expected = qf.params_from_frequencies(2 * np.pi * np.array(tones_hz) / FS)
    np.testing.assert_allclose(st.theta, expected, rtol=0, atol=tol)
    np.testing.assert_allclose(st.f_hz, tones_hz, atol=1e3 * tol)
    assert abs(st.drift_hz_s).max() < 1e-3                     # estimates at rest


def test_paa_projects_into_the_band():
    _, st = build(band_lo_hz=40.0, band_hi_hz=110.0)
    k = np.arange(800)
    w = np.sin(2 * np.pi * 200.0 * k / FS)                     # out of band: estimate clipped at 110 Hz
    st.S[K.S_EW] = st.S[K.S_EW2] = 0.5
    st.SI[K.SI_DET] = 1
    K.start_adaptation(st)
    _run_paa(st, w)
    assert st.SI[K.SI_N_PROJ] > 0
    assert st.f_hz[0] == pytest.approx(110.0, abs=1e-9)
    assert st.theta[0] == pytest.approx(-2 * np.cos(2 * np.pi * 110.0 / FS), abs=1e-15)


def test_supervise_switches_to_oe_then_restarts():
    _, st = build(rls_min_s=0.1, holdoff_s=0.2, switch_thr=0.5, restart_thr=0.3, restart_jump=4.0,
                  lambda_oe=0.99, lambda_low=0.92, f0_oe=0.1, f0_rls=1000.0, persist_s=0.0)
    st.SI[K.SI_DET] = 1
    st.SI[K.SI_STAGE] = 1
    st.SI[K.SI_T_STAGE] = int(st.PI[K.PI_RLS_MIN])
    st.S[K.S_LAMBDA] = 0.995
    st.S[K.S_EW2] = 2.0
    st.S[K.S_EE] = 0.1                                      # E[e^2]/E[w^2] = 0.05 < switch_thr
    st.theta[0] = -1.1
    K.supervise(st, 1, 0.0)                                 # dev = 0: converged
    assert st.SI[K.SI_STAGE] == 2 and st.SI[K.SI_N_SWITCH] == 1 and st.SI[K.SI_T_STAGE] == 0
    assert st.S[K.S_LAMBDA] == 0.99 and st.theta_c[0] == -1.1
    np.testing.assert_array_equal(st.F, [[0.1 / 2.0]])
    st.SI[K.SI_T_STAGE] = int(st.PI[K.PI_HOLDOFF])
    st.S[K.S_EE] = 1.5                                      # ratio 0.75 > restart_thr ...
    st.S[K.S_EE_SLOW] = 0.2                                 # ... and a jump (1.5 > 4 x 0.2)
    K.supervise(st, 1, 0.0)
    assert st.SI[K.SI_STAGE] == 1 and st.SI[K.SI_N_RESTART] == 1 and st.S[K.S_LAMBDA] == 0.92
    np.testing.assert_array_equal(st.F, [[1000.0 / 2.0]])
    assert st.S[K.S_EE_SLOW] == 1.5


def test_supervise_rule_iii_tracking():
    _, st = build(track_on_s=0.01, track_off_s=0.02, track_on_hz_s=1.5, track_off_hz_s=0.75,
                  lambda_track=0.98, holdoff_s=0.0)
    st.SI[K.SI_DET] = 1
    st.SI[K.SI_STAGE] = 2
    st.S[K.S_LAMBDA] = 0.999
    st.S[K.S_EW2] = 1.0
    st.SI[K.SI_T_STAGE] = int(st.PI[K.PI_HOLDOFF])
    st.drift_hz_s[0] = 3.0                                  # drifting at 3 Hz/s
    on = int(st.PI[K.PI_TRACK_ON])
    for _ in range(on):
        assert K.supervise(st, 1, 0.0) == 3.0               # returns the largest drift
    assert st.SI[K.SI_TRACK] == 1 and st.SI[K.SI_N_TRACK] == 1
    assert st.SI[K.SI_STAGE] == 1 and st.S[K.S_LAMBDA] == 0.98      # back to RLS, lambda_track
    st.drift_hz_s[0] = 0.0
    st.drift_slow_hz_s[0] = 0.1                             # settled below track_off
    for _ in range(int(st.PI[K.PI_TRACK_OFF])):
        K.supervise(st, 1, 0.0)
    assert st.SI[K.SI_TRACK] == 0


# ----------------------------------------------------------------------------------------------
# 4. Q update: the running Q against the design functions of benchmark.qfilter
def _random_tones(rng, n, spacing=0.05, edge=0.05):
    while True:
        w = np.sort(rng.uniform(edge, np.pi - edge, n))
        if n == 1 or np.min(np.diff(w)) >= spacing:
            return w


def _q_state(name, n, m, q0=0, nyquist_zeros=3):
    """State of ``name`` with one shared alpha (no table) unless the test sets one."""
    extra = {"q0_blocks": q0, "alpha_min": 0.0} if name == "anbdo-multiq" else {}
    if name == "anbdo-fir":
        extra = {"fir_nyquist_zeros": nyquist_zeros}
    return build(name, n=n, m=m, band_lo_hz=1.0, band_hi_hz=399.0, **extra)[1]


def _set_tones(st, w):
    st.x[:] = 2.0 * np.cos(w)[::-1]           # descending x, as the kernel keeps them
    st.f_hz[:] = (w * FS / (2 * np.pi))[::-1]


GRID = np.linspace(0.0, np.pi, 1201)


def _close(running, design):
    scale = max(1.0, float(np.max(np.abs(design))))
    return float(np.max(np.abs(running - design))) / scale


@pytest.mark.parametrize("case", range(48))
def test_running_q_equals_the_design_functions(case):
    """The coefficients update_q builds, as the frequency response of the kernel's cascade,
    equal multi_q_blocks / direct_q_blocks / fir_q_blocks of benchmark.qfilter to 1e-12.

    Random tones in (0, pi), at least 0.2 rad apart and 0.1 rad from 0 and pi: with tones
    clustered closer the design itself is ill-conditioned (every double-precision
    evaluation, cascade, factored blocks or expanded, is ~1e-11 from an extended-precision
    one), and 1e-12 would test rounding, not the implementation.
    """
    rng = np.random.default_rng(4000 + case)
    name = ("anbdo-multiq", "anbdo-directq", "anbdo-fir")[case % 3]
    n = 1 + (case // 3) % 6
    m = int(rng.integers(1, 5))
    q0 = int(rng.integers(0, 3))
    nz = int(rng.integers(0, 4))
    alpha = float(rng.uniform(0.8, 0.995))
    w = _random_tones(rng, n, spacing=0.2, edge=0.1)
    st = _q_state(name, n, m, q0=q0, nyquist_zeros=nz)
    _set_tones(st, w)
    st.P[K.P_ALPHA_Q] = alpha
    st.SI[K.SI_Q_CNT] = 0
    K.update_q(st, 0)
    running = qf.q_cascade_response(st.qnum, st.qden, GRID, iir=name != "anbdo-fir")
    if name == "anbdo-multiq":
        design = qf.freq_response_blocks(qf.multi_q_blocks(w, alpha, m, q0), GRID)
        if q0:   # the Q0 block alone, against q0_blocks
            q0_only = qf.q_cascade_response(st.qnum[m:m + 1], st.qden[m:m + 1], GRID)
            assert _close(q0_only, qf.freq_response_blocks(qf.q0_blocks(w, alpha), GRID)) < 1e-12
    elif name == "anbdo-directq":
        design = qf.freq_response_blocks(qf.direct_q_blocks(w, alpha, m), GRID)
    else:
        design = qf.freq_response_blocks(qf.fir_q_blocks(w, m, nyquist_zeros=nz), GRID)
    assert _close(running, design) < 1e-12
    # and the notch: 1 - z^-m Q = 0 at every tone
    at = qf.q_cascade_response(st.qnum, st.qden, w, iir=name != "anbdo-fir")
    assert np.max(np.abs(1.0 - np.exp(-1j * m * w) * at)) < 1e-9


@pytest.mark.parametrize("name", ["anbdo-multiq", "anbdo-directq"])
@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_running_q_with_per_tone_alphas(name, n):
    """With the alpha table on, tone i gets alpha(f_i) and Q is the per-tone design."""
    rng = np.random.default_rng(n)
    w = _random_tones(rng, n, edge=0.3, spacing=0.1)
    st = _q_state(name, n, 2, q0=1)
    _set_tones(st, w)
    table = np.linspace(0.88, 0.97, 20)                     # alpha(f) linear over 0..380 Hz
    st.alpha_tab[:] = 0.0
    st.P[K.P_ATAB_F0], st.P[K.P_ATAB_DF] = 0.0, 20.0
    st.PI[K.PI_ATAB] = table.size
    alpha_tab = np.zeros(max(st.alpha_tab.size, table.size))
    alpha_tab[: table.size] = table
    st = st._replace(alpha_tab=alpha_tab)
    K.update_q(st, 0)
    f_hz = w * FS / (2 * np.pi)
    aq = np.interp(f_hz, 20.0 * np.arange(table.size), table)
    np.testing.assert_allclose(st.alpha_q, aq[::-1], rtol=0, atol=1e-15)
    running = qf.q_cascade_response(st.qnum, st.qden, GRID)
    design = (qf.multi_q_blocks(w, aq, 2, 1) if name == "anbdo-multiq" else qf.direct_q_blocks(w, aq, 2))
    assert _close(running, qf.freq_response_blocks(design, GRID)) < 1e-12


def test_q_update_interval_and_lead():
    _, st = build(q_update=4, track_lead_s=0.1, alpha_min=0.0)
    _set_tones(st, np.array([2 * np.pi * 70.0 / FS]))
    K.update_q(st, 0)
    before = st.qnum.copy()
    _set_tones(st, np.array([2 * np.pi * 75.0 / FS]))
    for k in (1, 2, 3):
        K.update_q(st, k)
        np.testing.assert_array_equal(st.qnum, before)        # not yet
    K.update_q(st, 4)
    assert not np.array_equal(st.qnum, before)
    # while tracking, Q is built at f_hat + lead * drift: 75 + 0.1 * 50 = 80 Hz
    st.SI[K.SI_TRACK] = 1
    st.drift_hz_s[0] = 50.0
    st.SI[K.SI_Q_CNT] = 3
    K.update_q(st, 8)
    np.testing.assert_allclose(st.x_q[0], 2 * np.cos(2 * np.pi * 80.0 / FS), atol=1e-14)
    expected = qf.q_cascade([2 * np.pi * 80.0 / FS], st.P[K.P_ALPHA_Q], 2, "multi", q0_blocks=1)[0]
    np.testing.assert_allclose(st.qnum, expected, rtol=0, atol=1e-14)


# ----------------------------------------------------------------------------------------------
# 5. Q filtering
@pytest.mark.parametrize("name", ["anbdo-multiq", "anbdo-directq", "anbdo-fir"])
def test_filter_q_impulse_response_is_minus_q(name):
    st = _q_state(name, 2, 2, q0=1)
    w = np.array([0.5, 1.1])
    _set_tones(st, w)
    K.update_q(st, 0)
    st.S[K.S_GATE] = 1.0
    st.SI[K.SI_T_DET] = 10 ** 6
    impulse = np.zeros(600)
    impulse[0] = 1.0
    out = np.array([K.filter_q(st, v, 1) for v in impulse])
    blocks = {"anbdo-multiq": lambda: qf.multi_q_blocks(w, st.P[K.P_ALPHA_Q], 2, 1),
              "anbdo-directq": lambda: qf.direct_q_blocks(w, st.P[K.P_ALPHA_Q], 2),
              "anbdo-fir": lambda: qf.fir_q_blocks(w, 2, nyquist_zeros=3)}[name]()
    expected = signal.sosfilt(qf.blocks_to_sos(blocks), impulse)
    np.testing.assert_allclose(out, -expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
    assert st.S[K.S_UMAX] == pytest.approx(np.max(np.abs(expected)), rel=1e-9)


def test_filter_q_gate_opens_after_the_delay_over_the_ramp():
    _, st = build(gate_delay_s=0.01, gate_ramp_s=0.02)
    delay, ramp = int(st.PI[K.PI_GATE_DELAY]), round(1.0 / st.P[K.P_GATE_STEP])
    gates = []
    for _ in range(delay + ramp + 5):
        K.filter_q(st, 0.0, 1)
        gates.append(st.S[K.S_GATE])
    assert gates[delay - 1] == 0.0 and gates[delay] == pytest.approx(1.0 / ramp)
    assert gates[delay + ramp - 1] == pytest.approx(1.0) and gates[-1] == 1.0
    K.filter_q(st, 0.0, 0)                                  # removed: the gate closes by ramp
    assert st.S[K.S_GATE] == pytest.approx(1.0 - 1.0 / ramp)


# ----------------------------------------------------------------------------------------------
# 6. logging
def test_log_sample_writes_every_log_interval():
    n_samples, interval = 50, 7
    algo, st = build(n=2, n_samples=n_samples, log_interval=interval)
    rows = -(-n_samples // interval)
    assert st.log_f.shape == (rows, 2) and st.log_stage.shape == (rows,)
    for k in range(n_samples):
        st.f_hz[:] = [k, 100 + k]
        st.S[K.S_LAMBDA] = k / 100.0
        K.log_sample(st, k, k % 2, 0.5 * k)
    np.testing.assert_array_equal(st.log_f[:, 0], interval * np.arange(rows))
    np.testing.assert_array_equal(st.log_drift, 0.5 * interval * np.arange(rows))
    np.testing.assert_array_equal(st.log_det, (interval * np.arange(rows)) % 2)
    np.testing.assert_allclose(st.log_lam, interval * np.arange(rows) / 100.0)


# ----------------------------------------------------------------------------------------------
# the tone map
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_roots_of_an_invalid_theta_are_projected(n):
    """A theta off the valid set (complex roots) is replaced by the nearest real tones in band."""
    rng = np.random.default_rng(n)
    w = np.sort(rng.uniform(0.4, 0.8, n))
    theta = qf.params_from_frequencies(w)
    theta[-1] += 0.5 if n > 1 else 3.0                       # roots off the unit circle (n = 1: |x| > 2)
    x, apoly, work = np.zeros(n), np.zeros(2 * (2 * n + 1)), np.zeros((n + 4, n + 1))
    x_lo, x_hi = 2 * np.cos(1.2), 2 * np.cos(0.2)
    moved = K.project(theta, n, x, x_lo, x_hi, apoly, work)
    assert moved == 1
    assert np.all(np.diff(x) <= 0) and np.all((x >= x_lo) & (x <= x_hi))
    x_back = np.zeros(n)
    K.roots_x(theta, n, x_back, work)                       # theta re-expanded from those tones
    np.testing.assert_allclose(np.sort(x_back), np.sort(x), atol=1e-6)
