"""Tests of the adaptive narrow-band disturbance observer (benchmark.algorithms.anbdo)."""
from __future__ import annotations

import numpy as np
import pytest

from benchmark import qfilter
from benchmark.algorithms import _anbdo_kernels as K
from benchmark.algorithms.anbdo import format_bias_table, frequency_bias_table
from benchmark.lti import DiscreteTF
from benchmark.plant import Plant
from benchmark.registry import load_plant, make_algorithm
from benchmark.scenarios import disturbance, load_suite
from benchmark.scoring import score_test
from benchmark.simulate import external_output, open_loop, simulate

FS = 800.0


class _NoNoise:
    label = "none"

    def sample(self, n_samples, seed, test_id):
        return np.zeros(n_samples)


class _White:
    label = "white"

    def __init__(self, std):
        self.std = std

    def sample(self, n_samples, seed, test_id):
        return self.std * np.random.default_rng(seed).standard_normal(n_samples)


def synthetic_plant(noise=None, band_hz=(50.0, 95.0), search_band_hz=(40.0, 110.0)) -> Plant:
    """G = 0.5 z^-2 (known exactly), W = z^-1, no baseline feedback; GIPSA's bands by default."""
    g = DiscreteTF([0.0, 0.0, 0.5], [1.0], FS, "G")
    w = DiscreteTF([0.0, 1.0], [1.0], FS, "W")
    c = DiscreteTF([0.0], [1.0], FS, "C")
    return Plant("synthetic", FS, g, w, g, c, noise or _NoNoise(), band_hz=band_hz,
                 search_band_hz=search_band_hz)


def tone(f_hz, n, k_on=0, amp=0.01):
    k = np.arange(n)
    return np.where(k >= k_on, amp * np.sin(2 * np.pi * f_hz * k / FS), 0.0)


def amplitude_at(y, f_hz):
    k = np.arange(y.size)
    return 2.0 * abs(np.mean(y * np.exp(-2j * np.pi * f_hz * k / FS)))


def test_known_frequency_notches_the_tone():
    plant = synthetic_plant()
    n = 4000
    y_ext = external_output(plant, tone(70.0, n), np.zeros(n))
    alg = make_algorithm("anbdo-multiq", adapt=False, init_hz=(70.0,), detect=False, inverse="ls",
                         warm_s=0.05, gate_delay_s=0.0)
    res = simulate(plant, alg, y_ext)
    tail = slice(n - 1600, n)
    att_db = 20 * np.log10(amplitude_at(y_ext[tail], 70.0) / amplitude_at(res.y[tail], 70.0))
    assert att_db > 40.0


def test_compiled_and_interpreted_agree():
    plant = synthetic_plant(_White(1e-4))
    n = 1200
    y_ext = external_output(plant, tone(63.0, n, k_on=300), plant.noise.sample(n, 3, "x"))
    params = dict(inverse="ls", warm_s=0.1, rls_min_s=0.05, rls_max_s=0.3, holdoff_s=0.05)
    a = make_algorithm("anbdo-multiq", **params)
    b = make_algorithm("anbdo-multiq", **params)
    ra = simulate(plant, a, y_ext, compiled=True)
    rb = simulate(plant, b, y_ext, compiled=False)
    ia, ib = a.info(), b.info()
    assert ia["n_switches"] >= 1       # both stages ran
    np.testing.assert_allclose(rb.y, ra.y, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(rb.a, ra.a, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ib["freq_hz"], ia["freq_hz"], rtol=1e-9)
    np.testing.assert_array_equal(ib["stage"], ia["stage"])


def test_rls_converges_on_a_clean_tone():
    plant = synthetic_plant()
    n = 1600
    y_ext = external_output(plant, tone(63.3, n), np.zeros(n))
    alg = make_algorithm("anbdo-multiq", paa="rls", detect=False, warm_s=0.05, inverse="ls")
    simulate(plant, alg, y_ext)
    assert abs(alg.info()["final_freq_hz"][0] - 63.3) < 0.01


@pytest.mark.parametrize("n_tones", [1, 3])
def test_estimates_stay_in_band(n_tones):
    plant = synthetic_plant(_White(1e-3))
    n = 1600
    x = tone(200.0, n) + tone(20.0, n)   # out of the 40-110 Hz band
    y_ext = external_output(plant, x, plant.noise.sample(n, 1, "x"))
    alg = make_algorithm("anbdo-multiq", n=n_tones, detect=False, warm_s=0.05, prefilter_order=0,
                         inverse="ls")
    simulate(plant, alg, y_ext, raise_on_divergence=False)
    f = alg.info()["freq_hz"]
    assert np.all(f >= 40.0 - 1e-6) and np.all(f <= 110.0 + 1e-6)
    assert alg.info()["n_projections"] > 0


def test_root_map_round_trip():
    for tones in ([60.0], [55.0, 80.0], [50.0, 65.0, 80.0], [45.0, 60.0, 80.0, 105.0],
                  [45.0, 60.0, 80.0, 105.0, 140.0], [45.0, 60.0, 80.0, 105.0, 140.0, 190.0]):
        nt = len(tones)
        x = 2 * np.cos(2 * np.pi * np.array(tones) / FS)
        theta = np.zeros(nt)
        K.theta_from_x(x, nt, theta, np.zeros(2 * (2 * nt + 1)))
        out = np.zeros(nt)
        assert K.roots_x(theta, nt, out, np.zeros((nt + 4, nt + 1))) == 1
        np.testing.assert_allclose(np.sort(out), np.sort(x), atol=1e-9)


def test_no_injection_before_detection():
    plant = synthetic_plant(_White(1e-3))
    n = 2400
    y_ext = external_output(plant, tone(75.0, n, k_on=1600), plant.noise.sample(n, 2, "x"))
    alg = make_algorithm("anbdo-multiq", inverse="ls")
    res = simulate(plant, alg, y_ext)
    assert np.all(res.a[:1600] == 0.0)
    det = alg.info()["detected"]
    assert det[1600 + 40] == 1.0 and not det[:1600].any()


def _official_row(gipsa_dir, suite_name, test_id, **params):
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    suite = load_suite(suite_name)
    test = suite.test(test_id)
    p, _ = disturbance(test, plant.fs)
    noise = plant.noise.sample(p.size, 0, test.test_id)
    y_ext = external_output(plant, p, noise)
    res = simulate(plant, make_algorithm("anbdo-multiq", **params), y_ext)
    return score_test(test, plant.fs, open_loop(plant, y_ext), res.y, open_loop(plant, noise))


@pytest.mark.official
@pytest.mark.parametrize("test_id,da_min,ga_min", [("step-70", 40.0, 30.0), ("step-95", 30.0, 24.0)])
def test_official_level1_targets(gipsa_dir, test_id, da_min, ga_min):
    row = _official_row(gipsa_dir, "level1", test_id)
    assert row["da_min_db"] >= da_min
    assert row["ma_db"] <= 6.0
    assert row["t_ratio"] <= 1.21
    assert row["ga_db"] >= ga_min


@pytest.mark.official
def test_oe_stage_removes_the_rls_bias(gipsa_dir):
    rows = frequency_bias_table(str(gipsa_dir), tests=("step-50", "step-95"))
    print("\n" + format_bias_table(rows))
    for r in rows:
        assert abs(r["two-stage_err_hz"]) < 0.02
        assert abs(r["two-stage_err_hz"]) < abs(r["rls_err_hz"])


def _chirp(f0, f1, n, k0, k1, amp=0.01):
    """Tone at f0 until k0, linear sweep to f1 at k1, then f1 (phase-continuous)."""
    k = np.arange(n)
    f = np.where(k < k0, f0, np.where(k < k1, f0 + (f1 - f0) * (k - k0) / (k1 - k0), f1))
    return np.where(k >= 800, amp * np.sin(2 * np.pi * np.cumsum(f) / FS), 0.0)   # on at 1 s


def test_rule_iii_tracks_a_chirp_and_settles():
    """Moving tone: tracking mode (lambda_track) while it moves, lambda_bar after it stops."""
    plant = synthetic_plant(_White(1e-4))
    n = 6400
    y_ext = external_output(plant, _chirp(60.0, 80.0, n, 1600, 3600), plant.noise.sample(n, 4, "x"))
    res = {}
    for on in (0.15, 0.0):
        alg = make_algorithm("anbdo-multiq", inverse="ls", track_on_s=on)
        r = simulate(plant, alg, y_ext)
        res[on] = (r, alg.info())
    r, inf = res[0.15]
    sweep = slice(2400, 3600)
    assert inf["tracking"][2500:3500].all() and inf["n_tracking"] >= 1
    assert np.allclose(inf["lambda"][2500:3500], 0.98)
    assert inf["tracking"][-400:].sum() == 0 and inf["stage"][-1] == 2     # settled: OE again
    assert abs(inf["final_freq_hz"][0] - 80.0) < 0.05
    ms_track = np.mean(r.y[sweep] ** 2)
    ms_fixed = np.mean(res[0.0][0].y[sweep] ** 2)
    assert ms_track < 0.2 * ms_fixed


def test_multiq_n_dependent_defaults():
    """The benchmark entry keeps one Q0 block; alphas follow n (and q0_blocks); explicit
    values win and are what ``params`` records; the other designs keep their own defaults."""
    for n, alpha in ((1, 0.93), (2, 0.96), (3, 0.97)):
        algo = make_algorithm("anbdo-multiq", n=n)
        assert algo.params["alpha"] == alpha and algo.params["q0_blocks"] == 1
    for n, alpha in ((1, 0.955), (2, 0.97), (3, 0.975)):
        assert make_algorithm("anbdo-multiq", n=n, q0_blocks=0).params["alpha"] == alpha
    algo = make_algorithm("anbdo-multiq", n=3, alpha=0.95, q0_blocks=0)
    assert algo.params["alpha"] == 0.95 and algo.overrides == {"alpha": 0.95, "n": 3, "q0_blocks": 0}
    assert make_algorithm("anbdo-directq", n=3).params["alpha"] == 0.98
    assert make_algorithm("anbdo-fir", n=2).params["alpha"] == 0.96
    # the recorded parameters, passed back explicitly, give the same parameters
    again = make_algorithm("anbdo-multiq", **make_algorithm("anbdo-multiq", n=2).params)
    assert again.params == make_algorithm("anbdo-multiq", n=2).params


# ----------------------------------------------------------------------------------------------
# per-tone damping alpha_i of the Q filter
def _q_response(x, aq, m=2, nq0=1, design=0, per_tone=1, alpha=0.93, n_w=2000):
    """Frequency response of the kernel's Q cascade (numerators x per-tone denominators)."""
    n = x.size
    nn = 2 * n
    nblk = m + nq0 if design == 0 else 1
    qnum = np.zeros((nblk, nn + 1))
    qden = np.zeros((nblk, n, 2))
    work = np.zeros(qfilter.q_work_size(n, m))
    aqpoly = np.zeros(nn + 1)
    # the routine the kernel runs: per-tone alphas, or the shared alpha when the table is off
    qfilter.q_coefficients(x, n, m, design, nq0, alpha, np.zeros(nn + 1), qnum, qden, work, int(per_tone),
                           np.asarray(aq, float), aqpoly, 0.0)
    w = np.linspace(1e-3, np.pi, n_w)
    zi = np.exp(-1j * w)
    q = np.ones_like(zi)
    for b in range(nblk):
        den = np.ones_like(zi)
        for i in range(n):
            den = den * (1.0 + qden[b, i, 0] * zi + qden[b, i, 1] * zi ** 2)
        q = q * np.polyval(qnum[b, ::-1], zi) / den
    return q, qnum, qden[0], w


def _kernel_q_at(x, aq, w, m=2, nq0=1):
    """Q of the kernel evaluated at the frequencies ``w`` (rad/sample)."""
    n = x.size
    nn = 2 * n
    qnum = np.zeros((m + nq0, nn + 1))
    qden = np.zeros((m + nq0, n, 2))
    qfilter.q_coefficients(x, n, m, 0, nq0, 0.9, np.zeros(nn + 1), qnum, qden, np.zeros(qfilter.q_work_size(n, m)),
                           1, np.asarray(aq, float), np.zeros(nn + 1), 0.0)
    zi = np.exp(-1j * np.asarray(w, float))
    q = np.ones_like(zi)
    for b in range(m + nq0):
        den = np.ones_like(zi)
        for i in range(n):
            den = den * (1.0 + qden[b, i, 0] * zi + qden[b, i, 1] * zi ** 2)
        q = q * np.polyval(qnum[b, ::-1], zi) / den
    assert np.all(qden == qden[:1])     # every block on the tones' sections
    return q, qden[0]


@pytest.mark.parametrize("tones,aq", [([63.0], [0.88]), ([55.0, 82.0], [0.9, 0.96]),
                                      ([52.0, 71.0, 93.0], [0.89, 0.95, 0.97])])
def test_per_tone_alpha_exact_notch_and_stable(tones, aq):
    """1 - z^-m Q1^m Q0 vanishes at every tone whatever its own alpha; Q is stable with
    the poles of each tone at radius alpha_i."""
    x = 2 * np.cos(2 * np.pi * np.array(tones) / FS)
    w = 2 * np.pi * np.array(tones) / FS
    for m in (1, 2, 3):
        q, qden = _kernel_q_at(x, aq, w, m=m)
        np.testing.assert_allclose(1.0 - np.exp(-1j * w * m) * q, 0.0, atol=1e-10)
    for i, a in enumerate(aq):
        poles = np.roots([1.0, qden[i, 0], qden[i, 1]])
        np.testing.assert_allclose(np.abs(poles), a, rtol=1e-12)
    # the in-band notch of 1 - z^-2 Q is wider (smaller |.| next to the tone) for a smaller alpha
    off = 2 * np.pi * (np.array(tones) + 0.5) / FS
    q_wide, _ = _kernel_q_at(x, np.asarray(aq) - 0.02, off)
    q_narrow, _ = _kernel_q_at(x, aq, off)
    assert np.all(np.abs(1 - np.exp(-2j * off) * q_wide) < np.abs(1 - np.exp(-2j * off) * q_narrow))


@pytest.mark.parametrize("design", [0, 1])
@pytest.mark.parametrize("tones", [[60.0], [55.0, 80.0], [50.0, 65.0, 90.0]])
def test_equal_alphas_reproduce_the_shared_alpha_filter(tones, design):
    x = 2 * np.cos(2 * np.pi * np.array(tones) / FS)
    for alpha in (0.88, 0.93, 0.97):
        qa, na, da, _ = _q_response(x, [alpha] * x.size, design=design, per_tone=1, alpha=0.5,
                                    nq0=1 if design == 0 else 0)
        qb, nb, db, _ = _q_response(x, [0.1] * x.size, design=design, per_tone=0, alpha=alpha,
                                    nq0=1 if design == 0 else 0)
        np.testing.assert_allclose(na, nb, rtol=0, atol=1e-12)
        np.testing.assert_allclose(da, db, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qa, qb, rtol=1e-10, atol=1e-12)


def test_per_tone_q0_zeros():
    """Q0 = 1 - k0 A/A_Q, k0 = prod alpha_i: equal alphas give the Appendix's zeros at
    +-sqrt(alpha); for one tone they sit at +-sqrt(alpha_1); unequal alphas move them
    close to +-sqrt of the geometric mean (the pair is no longer exact)."""
    for tones, aq in (([70.0], [0.88]), ([60.0, 80.0], [0.93, 0.93]), ([60.0, 80.0], [0.9, 0.96])):
        x = 2 * np.cos(2 * np.pi * np.array(tones) / FS)
        _, qnum, _, _ = _q_response(x, aq, m=2, nq0=1)
        zeros = np.roots(qnum[2])
        target = np.sqrt(np.prod(aq) ** (1.0 / len(aq)))
        d = np.min(np.abs(zeros[:, None] - np.array([target, -target])[None, :]), axis=0)
        tol = 1e-8 if len(set(aq)) == 1 else 0.02
        assert np.all(d < tol)


def test_alpha_table_lookup():
    tab = np.array([0.93, 0.90, 0.88, 0.88, 0.92])
    f0, df = 50.0, 2.0
    assert K.alpha_lookup(tab, f0, df, 40.0, 5) == 0.93        # clamped below
    assert K.alpha_lookup(tab, f0, df, 70.0, 5) == 0.92        # clamped above
    assert K.alpha_lookup(np.append(tab, [0.5, 0.5]), f0, df, 70.0, 5) == 0.92   # only size entries
    assert K.alpha_lookup(tab, f0, df, 52.0, 5) == pytest.approx(0.90, abs=1e-15)
    assert K.alpha_lookup(tab, f0, df, 51.0, 5) == pytest.approx(0.915, abs=1e-15)
    assert K.alpha_lookup(tab, f0, df, 57.5, 5) == pytest.approx(0.88 + 0.75 * 0.04, abs=1e-15)
    assert K.alpha_lookup(np.array([0.9, 0.0]), f0, df, 80.0, 1) == 0.9


def test_alpha_table_follows_the_model_mismatch():
    """alpha(f) stays in [alpha_min, alpha_max], is alpha_max where |M G - z^-m| is large
    around f, alpha_min where it is small; with a perfect inverse it is alpha_min
    wherever the waterbed alone meets the bound."""
    from scipy import signal as sg

    from benchmark.algorithms.anbdo import alpha_table

    g = DiscreteTF([0.0, 0.0, 0.5], [1.0], FS, "G")
    c = DiscreteTF([0.0], [1.0], FS, "C")
    # an inverse that is exact (2, delay 0) except for a resonance at 100 Hz
    cw = np.cos(2 * np.pi * 100.0 / FS)
    m_bad = np.array([[2.0, -2 * 2 * 0.9 * cw, 2 * 0.81, 1.0, -2 * 0.97 * cw, 0.97 ** 2]])
    f0, df, tab = alpha_table(g, c, m_bad, 0, alpha_min=0.88, alpha_max=0.93, s_max_db=6.0,
                              f_lo=40.0, f_hi=110.0, df=0.5)
    f = f0 + df * np.arange(tab.size)
    assert np.all(tab >= 0.88 - 1e-12) and np.all(tab <= 0.93 + 1e-12)
    w = 2 * np.pi * f / FS
    _, hm = sg.sosfreqz(m_bad, worN=w)
    delta = np.abs(hm * 0.5 * np.exp(-2j * w) - np.exp(-2j * w))
    assert delta[(f >= 97) & (f <= 103)].min() > 10 * delta[(f >= 50) & (f <= 60)].max()
    assert tab[(f >= 50) & (f <= 60)].max() == pytest.approx(0.88)
    assert tab[(f >= 95) & (f <= 105)].min() == pytest.approx(0.93)
    m_ok = np.array([[2.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    _, _, tab_p = alpha_table(g, c, m_ok, 0, alpha_min=0.88, alpha_max=0.93, s_max_db=6.0, f_lo=40.0, f_hi=110.0)
    np.testing.assert_allclose(tab_p, 0.88)


def test_equal_alpha_bounds_reproduce_the_shared_alpha_run():
    """alpha_min = alpha_max = alpha is today's filter bit for bit; the per-tone path with
    a constant table (alpha_min < alpha_max, bound always met at alpha_min... = alpha)
    agrees to rounding."""
    plant = synthetic_plant(_White(1e-4))
    n = 2400
    y_ext = external_output(plant, tone(67.0, n, k_on=400), plant.noise.sample(n, 5, "x"))
    common = dict(inverse="ls", warm_s=0.1, alpha_rule="table")
    ref = simulate(plant, make_algorithm("anbdo-multiq", alpha_min=0.93, alpha_max=0.93, **common), y_ext)
    same = simulate(plant, make_algorithm("anbdo-multiq", alpha=0.93, alpha_min=0.93, **common), y_ext)
    np.testing.assert_array_equal(ref.y, same.y)
    # per-tone path: perfect model, so the table is alpha_min everywhere
    a = make_algorithm("anbdo-multiq", alpha=0.95, alpha_min=0.9, alpha_max=0.95, **common)
    b = make_algorithm("anbdo-multiq", alpha=0.9, alpha_min=0.9, alpha_max=0.9, **common)
    ra, rb = simulate(plant, a, y_ext), simulate(plant, b, y_ext)
    assert a.alpha_table is not None and b.alpha_table is None
    np.testing.assert_allclose(a.alpha_table[1], 0.9)
    np.testing.assert_allclose(ra.y, rb.y, rtol=1e-9, atol=1e-12)
    assert np.allclose(a.info()["alpha_q"][-1], 0.9)


def test_per_tone_alpha_defaults():
    """One tone, one Q0 block: per-tone alpha in [0.88, alpha]; two or three tones and
    q0_blocks=0 keep one shared alpha."""
    one = make_algorithm("anbdo-multiq")
    assert one.params["alpha_min"] == 0.88 and one.alpha_range() == (0.88, 0.93)
    assert one.params["alpha_s_max_db"] == 5.0
    for n in (2, 3):
        algo = make_algorithm("anbdo-multiq", n=n)
        lo, hi = algo.alpha_range()
        assert lo == hi == algo.params["alpha"]
    lo, hi = make_algorithm("anbdo-multiq", q0_blocks=0).alpha_range()
    assert lo == hi == 0.955
    assert make_algorithm("anbdo-multiq", alpha_min=0.93).alpha_range() == (0.93, 0.93)
    with pytest.raises(Exception):
        make_algorithm("anbdo-multiq", alpha_min=0.95)     # above alpha_max = alpha = 0.93


def test_per_tone_alpha_compiled_and_interpreted_agree():
    plant = synthetic_plant(_White(1e-4))
    n = 1200
    y_ext = external_output(plant, tone(63.0, n, k_on=300), plant.noise.sample(n, 3, "x"))
    params = dict(inverse="ls", warm_s=0.1, rls_min_s=0.05, rls_max_s=0.3, holdoff_s=0.05,
                  alpha_min=0.88, alpha_max=0.93)
    a = make_algorithm("anbdo-multiq", **params)
    b = make_algorithm("anbdo-multiq", **params)
    ra = simulate(plant, a, y_ext, compiled=True)
    rb = simulate(plant, b, y_ext, compiled=False)
    np.testing.assert_allclose(rb.y, ra.y, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b.info()["alpha_q"], a.info()["alpha_q"], rtol=1e-12)


# ----------------------------------------------------------------------------------------------
# plant-derived settings
def test_bands_come_from_the_plant_and_are_recorded():
    """On GIPSA's bands every value is today's: prefilter 50-95 Hz, projection 40-110 Hz,
    tones spread over 50-95 Hz, switch tolerance at 72.5 Hz; other bands move them all;
    explicit values win; ``params`` records what was used."""
    from benchmark.errors import ConfigError

    def built(plant, **params):
        algo = make_algorithm("anbdo-multiq", inverse="ls", **params)
        algo.reset(plant.loop_context(100))
        return algo, algo.kernel()[1]

    algo, st = built(synthetic_plant(), n=3)
    p = algo.params
    assert (p["prefilter_lo_hz"], p["prefilter_hi_hz"], p["band_lo_hz"], p["band_hi_hz"]) == (50.0, 95.0, 40.0, 110.0)
    assert p["init_hz"] == (57.5, 72.5, 87.5) and p["f_max"] == 1e6
    assert st.P[K.P_X_LO] == 2.0 * np.cos(2.0 * np.pi * 110.0 / FS)
    assert st.P[K.P_X_HI] == 2.0 * np.cos(2.0 * np.pi * 40.0 / FS)
    assert st.P[K.P_X_TOL] == 2.0 * np.sin(2.0 * np.pi * 72.5 / FS) * 2.0 * np.pi * 0.3 / FS
    np.testing.assert_array_equal(st.bp_sos, signal_butter(8, (50.0, 95.0)))
    assert algo.overrides == {"inverse": "ls", "n": 3}      # the label does not change
    # other bands, and explicit values
    other = synthetic_plant(band_hz=(100.0, 200.0), search_band_hz=(80.0, 250.0))
    algo, st = built(other, n=2, band_hi_hz=240.0)
    p = algo.params
    assert (p["prefilter_lo_hz"], p["prefilter_hi_hz"], p["band_lo_hz"], p["band_hi_hz"]) == (100.0, 200.0, 80.0, 240.0)
    assert p["init_hz"] == (125.0, 175.0)
    assert st.P[K.P_X_TOL] == 2.0 * np.sin(2.0 * np.pi * 150.0 / FS) * 2.0 * np.pi * 0.3 / FS
    again = make_algorithm("anbdo-multiq", **p)               # recorded values reproduce the run
    again.reset(other.loop_context(100))
    assert again.params == p
    # the same instance on another plant resolves again from what was requested
    algo.reset(synthetic_plant().loop_context(100))
    assert algo.params["prefilter_lo_hz"] == 50.0 and algo.params["band_hi_hz"] == 240.0
    with pytest.raises(ConfigError, match="band_hz"):
        built(synthetic_plant(band_hz=(0.0, 0.0)))
    with pytest.raises(ConfigError, match="band_lo_hz"):
        make_algorithm("anbdo-multiq", band_lo_hz=120.0, band_hi_hz=100.0)


def test_inverse_band_defaults_to_the_plant_band_and_is_recorded():
    """The inverse's match band: the plant's band for the H-infinity design, the projection
    band for the least-squares one; an explicit edge wins, is recorded, and a reversed pair is
    refused."""
    from benchmark.errors import ConfigError

    def params(**kw):
        algo = make_algorithm("anbdo-multiq", **kw)
        algo.reset(synthetic_plant().loop_context(100))
        algo.kernel()
        return algo.params

    p = params(inverse="ls")
    assert (p["inverse_lo_hz"], p["inverse_hi_hz"]) == (40.0, 110.0)
    p = params(inverse="ls", inverse_lo_hz=45.0)
    assert (p["inverse_lo_hz"], p["inverse_hi_hz"]) == (45.0, 110.0)
    with pytest.raises(ConfigError, match="inverse_lo_hz"):
        make_algorithm("anbdo-multiq", inverse_lo_hz=100.0, inverse_hi_hz=90.0)


def test_q0_alpha_builds_the_kernel_q_and_is_refused_without_q0_blocks():
    """q0_alpha: the Q0 blocks of the running Q sit at that damping (the kernel's per-block
    sections), the Q1 blocks at the tones'; on a design or a setting without Q0 blocks it is
    refused with a one-line error naming it."""
    from benchmark.errors import ConfigError

    algo = make_algorithm("anbdo-multiq", n=1, adapt=False, init_hz=(70.0,), alpha=0.7, q0_alpha=0.985,
                          alpha_min=0.0)
    algo.reset(synthetic_plant().loop_context(400))
    algo.kernel()
    st = algo._state
    K.update_q(st, 0)
    m = int(algo.params["m"])
    np.testing.assert_allclose(np.abs(np.roots([1.0, *st.qden[0, 0]])), 0.7, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.roots([1.0, *st.qden[m, 0]])), 0.985, rtol=1e-12)
    w = np.linspace(0.05, 3.1, 64)
    tone = np.arccos(-st.qden[0, 0, 0] / (2 * 0.7))      # the tone this Q update was built at
    blocks = qfilter.multi_q_blocks([tone], 0.7, m, 1, q0_alpha=0.985)
    np.testing.assert_allclose(qfilter.q_cascade_response(st.qnum, st.qden, w),
                               qfilter.freq_response_blocks(blocks, w), rtol=1e-10, atol=1e-12)
    for name, kw in (("anbdo-directq", {}), ("anbdo-multiq", {"q0_blocks": 0}),
                     ("anbdo-multiq", {"alpha_scale": 1.02})):
        with pytest.raises(ConfigError, match="q0_alpha"):
            make_algorithm(name, q0_alpha=0.99, **kw)


@pytest.mark.official
def test_inverse_matched_from_42_hz_covers_the_45_hz_anti_resonance(gipsa_dir):
    """On the official model the 50-95 Hz H-infinity inverse leaves |M G - z^-2| ~ 1 at
    42-47.5 Hz (where a 50 Hz tone's Q still has gain: MA 5.3 dB at 50 Hz); matched from 42 Hz
    it is below -18 dB there at the price of about 2 dB in the band (level1.toml's setting)."""
    from benchmark.algorithms.anbdo import _key, _loop_responses, nominal_inverse

    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    ctx = plant.loop_context(100)
    nom, ctrl = ctx.nominal, ctx.controller
    f_low = np.array([42.5, 45.0, 47.5])
    f_band = np.linspace(50.0, 95.0, 91)
    w = 2.0 * np.pi * np.r_[f_low, f_band] / ctx.fs

    def mismatch_db(band):
        sos, delay, _ = nominal_inverse(nom, 2, band_hz=band)
        _, delta, base = _loop_responses(_key(nom.b), _key(nom.a), _key(sos), delay, _key(ctrl.b),
                                         _key(ctrl.a), 2, w)
        return 20.0 * np.log10(np.abs(delta / base))

    plant_band, wide = mismatch_db((50.0, 95.0)), mismatch_db((42.0, 95.0))
    assert plant_band[:3].min() > -3.0 and plant_band[3:].max() < -27.0
    assert wide[:3].max() < -18.0 and wide[3:].max() < -24.0
    row = load_suite("level1").algorithm_defaults["anbdo-multiq"]
    assert (row["inverse_lo_hz"], row["q0_blocks"], row["alpha"]) == (42.0, 0, 0.93)


def signal_butter(order, band):
    from scipy import signal as sg

    return sg.butter(order, band, btype="bandpass", fs=FS, output="sos")


def test_covariance_bound_follows_the_regressor_conditioning():
    """f_max stays 1e6 wherever that is enough (GIPSA, n <= 3); three tones on the 2.5 kHz test
    stage need a larger adaptation gain and get it."""
    from benchmark.algorithms.anbdo import regressor_conditioning

    assert regressor_conditioning([70.0], FS) == pytest.approx(1.0)
    gipsa_like = synthetic_plant()
    for n in (1, 2, 3):
        algo = make_algorithm("anbdo-multiq", n=n)
        algo.params.update(algo.plant_bands(gipsa_like.loop_context(10)))
        assert algo.covariance_bound(gipsa_like.loop_context(10)) == 1e6
    stage = load_plant("test-stage")
    algo = make_algorithm("anbdo-directq", n=3)
    algo.params.update(algo.plant_bands(stage.loop_context(10)))
    rho = regressor_conditioning(algo.params["init_hz"], stage.fs)
    assert rho < 1e-9
    assert algo.covariance_bound(stage.loop_context(10)) == pytest.approx(10.0 * 0.08 / rho)


def test_nominal_model_required_and_n_validated():
    from benchmark.algorithms.anbdo import ANBDOBase
    from benchmark.errors import ConfigError

    assert ANBDOBase.requires_nominal
    for bad in (0, 7):
        with pytest.raises(ConfigError, match=r"field 'n': in \[1, 6\]"):
            make_algorithm("anbdo-directq", n=bad)
    assert make_algorithm("anbdo-multiq", n=6).params["alpha"] == 0.98
    g = DiscreteTF([0.0, 0.0, 0.5], [1.0], FS, "G")
    c = DiscreteTF([0.0], [1.0], FS, "C")
    no_model = Plant("no-model", FS, g, g, None, c, _NoNoise(), band_hz=(50.0, 95.0))
    with pytest.raises(ConfigError, match="nominal"):
        simulate(no_model, make_algorithm("anbdo-multiq"), np.zeros(10))


# ----------------------------------------------------------------------------------------------
# decimated diagnostics
def test_log_interval_decimates_the_logs():
    plant = synthetic_plant(_White(1e-4))
    n = 2401
    y_ext = external_output(plant, tone(67.0, n, k_on=400), plant.noise.sample(n, 5, "x"))
    full = make_algorithm("anbdo-multiq", inverse="ls")
    sparse = make_algorithm("anbdo-multiq", inverse="ls", log_interval=10)
    r_full, r_sparse = simulate(plant, full, y_ext), simulate(plant, sparse, y_ext)
    np.testing.assert_array_equal(r_full.y, r_sparse.y)      # the loop does not change
    a, b = full.info(), sparse.info()
    assert a["log_interval"] == 1 and b["log_interval"] == 10
    assert a["freq_hz"].shape == (n, 1) and b["freq_hz"].shape == (241, 1)
    for key in ("freq_hz", "theta", "stage", "lambda", "detected", "gate", "tracking", "alpha_q", "drift_hz_s"):
        np.testing.assert_array_equal(b[key], a[key][::10], err_msg=key)
    assert b["n_switches"] == a["n_switches"] and np.array_equal(b["final_theta"], a["final_theta"])


# ----------------------------------------------------------------------------------------------
# more tones
@pytest.mark.parametrize("name", ["anbdo-multiq", "anbdo-directq"])
@pytest.mark.parametrize("tones_hz", [[60.0, 130.0, 210.0, 300.0], [55.0, 110.0, 170.0, 240.0, 310.0],
                                      [50.0, 100.0, 150.0, 200.0, 250.0, 310.0]])
def test_four_to_six_tones_identified_and_notched(name, tones_hz):
    """n = 4..6 (the project's n_defaults) on a synthetic plant with a wide band (40-340 Hz):
    every tone is identified and notched."""
    plant = synthetic_plant(_White(1e-5), band_hz=(40.0, 340.0), search_band_hz=(30.0, 360.0))
    n = 9600
    x = sum(tone(f, n, k_on=800) for f in tones_hz)
    y_ext = external_output(plant, x, plant.noise.sample(n, 7, "x"))
    alg = make_algorithm(name, n=len(tones_hz), inverse="ls")
    res = simulate(plant, alg, y_ext)
    np.testing.assert_allclose(alg.info()["final_freq_hz"], tones_hz, atol=0.01)
    tail = slice(n - 3200, n)
    att_db = [20 * np.log10(amplitude_at(y_ext[tail], f) / amplitude_at(res.y[tail], f)) for f in tones_hz]
    assert min(att_db) > 60.0, att_db


# ----------------------------------------------------------------------------------------------
# a plant with a baseline controller and an integrating G: the 2.5 kHz test stage
@pytest.mark.parametrize("name", ["anbdo-directq", "anbdo-multiq"])
@pytest.mark.parametrize("f_hz", [30.0, 55.0, 80.0])
def test_test_stage_rejects_an_input_force_tone(name, f_hz):
    """1 N at the plant input from t = 1 s: stable, no saturation, and the residual drops to
    the sensor-noise floor. Measured (GIPSA GA definition, last 3 s of 8 s; DA with NFFT 2048):
    GA 93.1-112.0 dB and DA 113.0-133.3 dB for 30-80 Hz; thresholds just under."""
    from benchmark import metrics
    from benchmark.algorithms.baseline import Baseline
    from benchmark.simulate import loop_inputs

    plant = load_plant("test-stage")
    fs, t_end = plant.fs, 8.0
    k = np.arange(int(t_end * fs))
    force = np.where(k >= fs, np.sin(2 * np.pi * f_hz * k / fs), 0.0)
    inputs = loop_inputs(plant, force, plant.noise.sample(k.size, 0, f"stage-{f_hz}"))
    base = simulate(plant, Baseline(), inputs)
    alg = make_algorithm(name)
    res = simulate(plant, alg, inputs)
    assert res.diverged_at == -1 and np.all(np.abs(res.u) < plant.input_limit)
    assert alg.info()["max_abs_a"] < 1.1                       # about the 1 N tone, no overshoot
    assert abs(alg.info()["final_freq_hz"][0] - f_hz) < 1e-3
    ga = metrics.global_attenuation(base.y, res.y, fs, t_off=t_end, window_s=3.0)
    da = metrics.disturbance_attenuation(base.y, res.y, fs, [f_hz], window=(t_end - 3.0, t_end), nfft=2048)[0]
    assert ga > 90.0 and da > 110.0, (ga, da)


def test_test_stage_three_tones():
    """Three tones on the test stage (regressor conditioning ~3e-10: the raised covariance bound)."""
    from benchmark.algorithms.baseline import Baseline
    from benchmark.simulate import loop_inputs

    plant = load_plant("test-stage")
    fs = plant.fs
    k = np.arange(int(10 * fs))
    tones_hz = (25.0, 50.0, 85.0)
    force = sum(np.where(k >= fs, np.sin(2 * np.pi * f * k / fs), 0.0) for f in tones_hz)
    inputs = loop_inputs(plant, force, plant.noise.sample(k.size, 0, "three"))
    base = simulate(plant, Baseline(), inputs)
    alg = make_algorithm("anbdo-directq", n=3)
    res = simulate(plant, alg, inputs)
    np.testing.assert_allclose(alg.info()["final_freq_hz"], tones_hz, atol=1e-3)
    tail = slice(k.size - int(3 * fs), k.size)
    assert 10 * np.log10(np.sum(base.y[tail] ** 2) / np.sum(res.y[tail] ** 2)) > 60.0


# ----------------------------------------------------------------------------------------------
# alpha rule "set": per-tone dampings chosen for the whole tone set
def _set_state(design="anbdo-multiq", n=2, **params):
    algo = make_algorithm(design, n=n, inverse="ls", alpha_rule="set", **params)
    algo.reset(synthetic_plant().loop_context(100))
    return algo._state


def _x(tones):
    return np.sort(2.0 * np.cos(2.0 * np.pi * np.asarray(tones, float) / FS))[::-1].copy()


def _peaks(st, x, aq):
    st.alpha_q[:] = aq
    K._set_q(st, x, x.size, st.alpha_q)
    return K.set_peaks(st, x.size)


@pytest.mark.parametrize("design, slack_db", [("anbdo-multiq", 1.0), ("anbdo-directq", 0.1)])
def test_set_rule_alphas_follow_the_mismatch_and_meet_the_bounds(design, slack_db):
    """A mismatch |Delta| = 2 over 95-105 Hz only: a tone at 60 Hz gets a wider notch than
    one at 96 Hz, as wide as the set allows; the combined Q meets both bounds (the robust-stability one
    raised to the narrowest notches' peak times the slack, since |Delta| > 1 at the tone
    makes Theorem 1 unattainable there) and the peaks are those recomputed independently."""
    from benchmark.qfilter import q_cascade_response

    alpha = 0.98 if design == "anbdo-directq" else 0.96
    st = _set_state(design, alpha=alpha, alpha_set_min=0.9, alpha_set_rs_max=0.5, alpha_set_s_max_db=20.0,
                    alpha_set_slack_db=slack_db)
    f = st.set_resp[0].real * FS / (2 * np.pi)
    st.set_resp[3] = np.where((f > 95.0) & (f < 105.0), 2.0, 0.0)       # Delta
    x = _x((60.0, 96.0))
    rs0, _, s0, _ = _peaks(st, x, alpha)
    assert rs0 > 1.0                                                    # Theorem 1 fails at any alpha
    K.set_alphas(st, x, 2, st.alpha_q)
    aq = st.alpha_q.copy()
    assert 0.9 - 1e-12 <= aq[0] < aq[1] <= alpha + 1e-12 and aq[0] < alpha - 0.01
    rs, g, sp, _ = K.set_peaks(st, 2)
    assert 95.0 < f[g] < 105.0 and rs <= rs0 * 10 ** (slack_db / 20) * (1 + 1e-12) and sp <= 10.0
    # independent evaluation of the same Q
    h = q_cascade_response(st.qnum, st.qden, st.set_resp[0].real, iir=True)
    assert rs == pytest.approx(np.max(np.abs(h * st.set_resp[3] / st.set_resp[4])), rel=1e-9)
    # one step wider on the 60 Hz tone breaks the bound (it is as wide as the set allows)
    rs_w, _, _, _ = _peaks(st, x, [aq[0] - 0.0025, aq[1]])
    assert aq[0] > 0.9 + 1e-9 and rs_w > rs0 * 10 ** (slack_db / 20)


def test_set_rule_no_mismatch_gives_the_widest_notches_and_tight_bounds_the_narrowest():
    st = _set_state(alpha=0.96, alpha_set_min=0.9, alpha_set_s_max_db=20.0)
    x = _x((60.0, 80.0))
    K.set_alphas(st, x, 2, st.alpha_q)                                  # Delta = 0 (exact inverse): rs = 0
    np.testing.assert_allclose(st.alpha_q, 0.9)
    st = _set_state(alpha=0.96, alpha_set_min=0.9, alpha_set_s_max_db=0.01, alpha_set_slack_db=0.0)
    K.set_alphas(st, x, 2, st.alpha_q)                                  # |S| bound below every peak: stay at alpha
    np.testing.assert_allclose(st.alpha_q, 0.96)


def test_set_rule_runs_and_equals_the_shared_alpha_at_its_limit():
    """alpha_set_min = alpha: every tone at alpha, the shared-alpha run to rounding; the set
    rule compiled and interpreted agree and log per-tone alphas in [alpha_set_min, alpha]."""
    from benchmark.errors import ConfigError

    plant = synthetic_plant(_White(1e-4))
    n = 1600
    y_ext = external_output(plant, tone(63.0, n, k_on=300) + tone(81.0, n, k_on=300),
                            plant.noise.sample(n, 3, "x"))
    common = dict(n=2, inverse="ls", warm_s=0.1, alpha=0.96)
    ref = simulate(plant, make_algorithm("anbdo-multiq", alpha_rule="table", **common), y_ext)
    lim = simulate(plant, make_algorithm("anbdo-multiq", alpha_rule="set", alpha_set_min=0.96, **common), y_ext)
    np.testing.assert_allclose(lim.y, ref.y, rtol=1e-9, atol=1e-12)
    a = make_algorithm("anbdo-multiq", alpha_rule="set", alpha_set_min=0.9, alpha_set_s_max_db=8.0, **common)
    b = make_algorithm("anbdo-multiq", alpha_rule="set", alpha_set_min=0.9, alpha_set_s_max_db=8.0, **common)
    ra, rb = simulate(plant, a, y_ext, compiled=True), simulate(plant, b, y_ext, compiled=False)
    np.testing.assert_allclose(rb.y, ra.y, rtol=1e-9, atol=1e-15)
    log = a.info()["alpha_q"]
    assert np.all(log >= 0.9 - 1e-12) and np.all(log <= 0.96 + 1e-12) and log[-1].min() < 0.96
    np.testing.assert_allclose(b.info()["alpha_q"], log, rtol=1e-12)
    with pytest.raises(ConfigError, match="alpha_set_min"):
        simulate(plant, make_algorithm("anbdo-multiq", alpha_rule="set", alpha_set_min=0.97, **common), y_ext)
    with pytest.raises(ConfigError, match="alpha_rule"):
        simulate(plant, make_algorithm("anbdo-fir", alpha_rule="set"), y_ext)


# ----------------------------------------------------------------------------------------------
# alpha rule "psd": per-tone dampings against the window-averaged |S| and the Nyquist margin
def _psd_state(n, plant=None, **params):
    plant = plant or load_plant("gipsa-active-suspension", own_model=True)
    algo = make_algorithm("anbdo-multiq", n=n, alpha_rule="psd", **params)
    algo.reset(plant.loop_context(100))
    return algo._state, plant.fs


def _psd_reference(st, x, aq, fs, unc=0.0):
    """Window-averaged |S|^2 (peak, at the tones), the margin min(|L| - unc |Q M G / (1 + G C)|)
    and the winding of L, in numpy."""
    from benchmark.qfilter import q_cascade_response

    n = x.size
    st.alpha_q[:] = aq
    K._set_q(st, x, n, st.alpha_q)
    R = st.set_resp
    w = R[0].real
    q = q_cascade_response(st.qnum, st.qden, w, iir=True)
    s2 = np.abs((1.0 - R[2] * q) / (R[4] + q * R[3])) ** 2
    h = int(st.PI[K.PI_PSD])
    kern = R[5, :2 * h + 1].real
    ext = np.concatenate([s2[h:0:-1], s2, s2[-2:-h - 2:-1]])          # reflected at 0 and pi
    avg = np.convolve(ext, kern[::-1], mode="valid")
    lg = 1.0 + q * R[3] / R[4]
    turns = np.sum(np.angle(lg[1:] / lg[:-1])) / np.pi
    at = np.rint(np.arccos(x / 2.0) / (w[1] - w[0])).astype(int)
    margin = np.min(np.abs(lg) - unc * np.abs(q * (R[3] + R[2]) / R[4]))
    return avg.max(), margin, turns, avg[at]


@pytest.mark.parametrize("tones, expected, unc", [
    ((90.0,), [0.885], 0.0), ((95.0,), [0.93], 0.0), ((55.0,), [0.88], 0.0),
    ((60.0, 80.0), [0.935, 0.93], 0.0), ((70.0, 90.0), [0.9525, 0.9525], 0.0), ((75.0, 95.0), [0.96, 0.96], 0.0),
    ((55.0, 70.0, 85.0), [0.965, 0.965, 0.9625], 0.0),
    ((85.0,), [0.895], 0.6), ((90.0,), [0.9175], 0.6), ((70.0, 90.0), [0.9575, 0.955], 0.6)])
def test_psd_rule_alphas_on_the_gipsa_model(tones, expected, unc):
    """The dampings the rule picks for tone sets on the project's GIPSA model (defaults: 5 dB,
    margin 0.3, widest 0.88, alpha 0.93 / 0.96 / 0.97 for 1 / 2 / 3 tones): wide in mid-band,
    narrower next to the 98.5 Hz anti-resonance, 95 Hz at its narrowest. The chosen Q meets
    the bounds (the 5 dB one raised to the narrowest notches' own peak where those exceed
    it), the kernel's peaks equal an independent numpy evaluation, and one step wider on any
    tone not at alpha_set_min breaks a bound. With alpha_psd_unc = 0.6 (the margin kept for
    every true G within +-60 % of the model) the notches next to the anti-resonance are narrower."""
    n = len(tones)
    st, fs = _psd_state(n, alpha_psd_unc=unc)
    x = np.sort(2.0 * np.cos(2.0 * np.pi * np.asarray(tones) / fs))[::-1].copy()
    aq = np.zeros(n)
    K.psd_alphas(st, x, n, aq)
    np.testing.assert_allclose(aq, expected, atol=1e-12)
    alpha = st.P[K.P_SET_AMAX]
    peak0, marg0, _, _ = _psd_reference(st, x, np.full(n, alpha), fs, unc)
    s_b, m_b = max(10 ** 0.5, peak0), min(0.3, marg0)
    peak, marg, turns, at = _psd_reference(st, x, aq, fs, unc)
    kp, km, kt = K.psd_eval(st, x, n, aq)
    assert kp == pytest.approx(peak, rel=1e-9) and km == pytest.approx(marg, rel=1e-9)
    assert kt == pytest.approx(turns, abs=1e-9) and abs(turns) < 0.5
    np.testing.assert_allclose(st.set_resp[5, 17:17 + n].real, at, rtol=1e-9)
    assert peak <= s_b * (1 + 1e-12) and marg >= m_b * (1 - 1e-12)
    for i in range(n):
        if aq[i] > 0.88 + 1e-9:
            wider = aq.copy()
            wider[i] -= 0.0025
            p_w, m_w, t_w, _ = _psd_reference(st, x, wider, fs, unc)
            assert p_w > s_b or m_w < m_b or abs(t_w) > 0.5


def test_psd_rule_margin_binds():
    """A mismatch Delta = 0.5j over 52-68 Hz and a loose |S| bound (20 dB): with
    alpha_psd_margin = 0.5 above the narrowest notches' min |1 + Q Delta/(1 + G C)| (0.4923),
    that value is the bound. The 60 Hz notch inside the mismatch band widens to alpha_set_min
    (which raises the margin), the 85 Hz one stops at 0.9425, where one step more would take
    the margin under the bound; the loop does not encircle 0."""
    st, fs = _psd_state(2, synthetic_plant(), inverse="ls", alpha=0.96, alpha_set_min=0.9, alpha_psd_db=20.0,
                        alpha_psd_margin=0.5)
    f = st.set_resp[0].real * fs / (2 * np.pi)
    st.set_resp[3] = np.where((f > 52.0) & (f < 68.0), 0.5j, 0.0)
    x = _x((60.0, 85.0))
    _, m0, _, _ = _psd_reference(st, x, np.array([0.96, 0.96]), fs)
    assert m0 == pytest.approx(0.4923, abs=1e-4)
    aq = np.zeros(2)
    K.psd_alphas(st, x, 2, aq)
    np.testing.assert_allclose(aq, [0.9, 0.9425], atol=1e-12)
    _, marg, turns, _ = _psd_reference(st, x, aq, fs)
    _, m_w, _, _ = _psd_reference(st, x, aq - [0.0, 0.0025], fs)
    assert marg >= m0 > m_w and abs(turns) < 0.5


def test_alpha_scale_scales_the_shared_damping():
    """alpha_scale = 1.002 with alpha = 0.96 runs the loop of alpha = 0.96192 (to rounding)."""
    plant = synthetic_plant(_White(1e-4))
    n = 1600
    y_ext = external_output(plant, tone(63.0, n, k_on=300) + tone(81.0, n, k_on=300),
                            plant.noise.sample(n, 3, "x"))
    common = dict(n=2, inverse="ls", warm_s=0.1)
    a = simulate(plant, make_algorithm("anbdo-multiq", alpha=0.96, alpha_scale=1.002, **common), y_ext)
    b = simulate(plant, make_algorithm("anbdo-multiq", alpha=0.96 * 1.002, **common), y_ext)
    c = simulate(plant, make_algorithm("anbdo-multiq", alpha=0.96, **common), y_ext)
    np.testing.assert_allclose(a.y, b.y, rtol=1e-9, atol=1e-15)
    assert np.max(np.abs(a.y - c.y)) > 1e-9


def test_psd_rule_is_an_option_the_suites_leave_to_the_user():
    """The table rule is the default on every suite (the psd rule beats more published numbers but
    is less robust to the true plant: README, observer section); --param selects psd."""
    from benchmark.runner import AlgorithmChoice, effective_params

    for name in ("level1", "level2", "level3", "wafer"):
        suite = load_suite(name)
        for alg in ("anbdo-multiq", "anbdo-directq"):
            assert "alpha_rule" not in effective_params(suite, AlgorithmChoice(alg))
        assert effective_params(suite, AlgorithmChoice("anbdo-multiq", {"alpha_rule": "psd"}))["alpha_rule"] == "psd"
    assert make_algorithm("anbdo-multiq").params["alpha_rule"] == "table"
    assert make_algorithm("anbdo-multiq", alpha_rule="psd").params["alpha_rule"] == "psd"


def test_psd_rule_nyquist_test_finds_the_95_hz_instability():
    """(75, 95) Hz on the GIPSA model, the 75 Hz notch at 0.96: a 95 Hz notch at 0.93 (or any
    alpha <= 0.94) makes L = 1 + Q Delta/(1 + G C) encircle 0 twice over the half circle (the
    simulated loop diverges at 0.93 on the official model: GA -25 dB), while |S| on the unit
    circle stays finite; at 0.945 the loop is stable with a margin of 0.04 only (the simulated MA
    is 8.7 dB at 98.4 Hz), at 0.96 with 0.29. So the rule keeps 95 Hz at its narrowest."""
    st, fs = _psd_state(2)
    x = np.sort(2.0 * np.cos(2.0 * np.pi * np.array([75.0, 95.0]) / fs))[::-1].copy()
    turns = {}
    for a in (0.93, 0.94, 0.945, 0.96):
        peak, marg, turns[a] = K.psd_eval(st, x, 2, np.array([0.96, a]))
        assert np.isfinite(peak)
        if a == 0.945:
            assert marg == pytest.approx(0.038, abs=0.002)
        if a == 0.96:
            assert marg == pytest.approx(0.291, abs=0.002)
    assert turns[0.93] == pytest.approx(-2.0, abs=1e-6) and turns[0.94] == pytest.approx(-2.0, abs=1e-6)
    assert abs(turns[0.945]) < 1e-6 and abs(turns[0.96]) < 1e-6
    aq = np.zeros(2)
    K.psd_alphas(st, x, 2, aq)
    np.testing.assert_allclose(aq, [0.96, 0.96], atol=1e-12)


def test_settled_schedule_narrow_until_the_oe_stage_then_one_step_per_update():
    """``alpha_table_settled``: the schedule's dampings (here 0.88 to 72 Hz, 0.6 from 75 Hz) only
    in the OE stage, the shared alpha before, and every change of a tone's damping at most
    ``alpha_set_step`` per Q update (the rule "set"'s move): a level-3 simple step at
    (60, 75, 90) Hz on the own model is at (0.88, 0.6, 0.6) a second before the tones stop (which
    restarts the estimation: the notches narrow again); without the flag the table is read from the first Q
    update on."""
    from benchmark.errors import ConfigError
    from benchmark.runner import AlgorithmChoice, effective_params, open_loop_records
    suite = load_suite("level3")
    test = suite.test("step-60-75-90")
    plant = load_plant(own_model=True)
    records = open_loop_records(plant, test, 0)
    setting = {"alpha": 0.88, "q0_alpha": 0.987, "alpha_breaks_hz": (72.0, 75.0), "alpha_breaks": (0.88, 0.6),
               "alpha_set_step": 0.001}
    logs = {}
    for settled in (True, False):
        params = effective_params(suite, AlgorithmChoice("anbdo-multiq", {**setting, "alpha_table_settled": settled}),
                                  test)
        algo = make_algorithm("anbdo-multiq", **params)
        simulate(plant, algo, records.inputs)
        logs[settled] = algo.info()
    info = logs[True]
    aq, stage = info["alpha_q"], info["stage"]
    oe = np.flatnonzero(stage == K.STAGE_OE)
    assert oe.size and np.all(aq[: oe[0]] == pytest.approx(0.88, abs=1e-12))
    k19 = int(19.0 * plant.fs)                # settled, a second before the tones stop at 20 s
    assert np.all(stage[oe[0]:k19 + 1] == K.STAGE_OE)
    np.testing.assert_allclose(aq[k19], [0.88, 0.6, 0.6], atol=1e-9)
    assert aq[-1] == pytest.approx([0.88, 0.88, 0.88], abs=1e-9)
    assert np.max(np.abs(np.diff(aq, axis=0))) <= 0.001 + 1e-12
    # read at once without the flag: wide notches at the estimates before the OE stage
    free = logs[False]["alpha_q"]
    assert np.min(free[: oe[0], 2]) < 0.7
    with pytest.raises(ConfigError, match="alpha_table_settled"):
        make_algorithm("anbdo-multiq", alpha_table_settled=True, alpha_min=0.0, alpha_max=0.0)   # no table
    with pytest.raises(ConfigError, match="alpha_table_settled"):
        make_algorithm("anbdo-multiq", alpha_table_settled=True, alpha_rule="set")
