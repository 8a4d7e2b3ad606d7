"""``afc-unknown-plant`` (Shahsavari, Pan & Horowitz) on the HDD VCM plant, shortened horizons.

Thresholds are just under the values measured on these horizons (the full 14 s study is
``make run-hdd``). Fast cases use ``alpha = 4e-4, beta = 1 - 2e-6``: the same steady state
``(1 - beta) / (1 - beta + alpha)`` as Table I, ten times faster.
"""
import dataclasses
import math

import numpy as np
import pytest

from benchmark.algorithms import _afc_analysis as an
from benchmark.algorithms._afc_kernels import schur_stable
from benchmark.algorithms.afc_unknown_plant import (AFCUnknownPlant, excitation_record, feedforward_waveform,
                                                    load_feedforward, modelled_frequencies, save_feedforward)
from benchmark.errors import ConfigError
from benchmark.metrics import harmonic_amplitudes, harmonic_attenuation_db
from benchmark.plants.hdd import loop_figures
from benchmark.registry import load_plant
from benchmark.simulate import loop_inputs, open_loop, simulate

FS = 41760.0
FAST = {"alpha": 4e-4, "beta": 1 - 2e-6}
THEORY = 0.004975124378109453           # (1 - beta) / (1 - beta + alpha), Table I


@pytest.fixture(scope="module")
def plant():
    return load_plant("hdd-vcm")


def rro_inputs(plant, harmonics, seconds, seed=0, amplitude=0.05e-9):
    """Flat RRO with seeded phases at the output (as the suites), and its open loop."""
    n = int(round(seconds * FS))
    t = np.arange(n) / FS
    ph = np.random.default_rng(seed).uniform(0, 2 * np.pi, harmonics)
    p = sum(amplitude * np.sin(2 * np.pi * 120.0 * h * t + ph[h - 1]) for h in range(1, harmonics + 1))
    inp = loop_inputs(plant, p, np.zeros(n))
    return inp, open_loop(plant, inp)


def test_parameters_are_table_1_and_refuse_bad_values():
    alg = AFCUnknownPlant()
    assert alg.params["n_a"] == 5 and alg.params["alpha"] == 4e-5 and alg.params["beta"] == 1 - 2e-7
    assert an.steady_state_ratio(4e-5, 1 - 2e-7) == pytest.approx(THEORY, rel=1e-9)
    assert -20 * np.log10(THEORY) == pytest.approx(46.0639, abs=1e-4)
    with pytest.raises(ConfigError, match="alpha"):
        AFCUnknownPlant(alpha=0.5, beta=0.4)
    with pytest.raises(ConfigError, match="identification"):
        AFCUnknownPlant(identification="magic")
    assert AFCUnknownPlant(**alg.params).params == alg.params
    with pytest.raises(ConfigError, match="synchronous_average"):
        AFCUnknownPlant(identification="seed", synchronous_average=True)


def test_schur_cohn_agrees_with_the_roots():
    rng = np.random.default_rng(1)
    for n in range(1, 8):
        for _ in range(300):
            a = rng.standard_normal(n) * rng.uniform(0.1, 1.5)
            assert schur_stable(a) == bool(np.max(np.abs(np.roots(np.r_[1.0, a]))) < 1.0)


def test_excitation_lines_fall_between_harmonics():
    x = excitation_record("multisine", 1e-10, 120.0 * np.arange(1, 59), FS, 2 * 348 * 10,
                          np.random.default_rng(0))
    assert np.std(x) == pytest.approx(1e-10, rel=1e-3)
    assert np.max(np.abs(x[:696] - x[696:1392])) < 1e-22          # periodic over two revolutions
    np.testing.assert_allclose(x[:348], -x[348:696], atol=1e-22)   # half-harmonics: odd over one revolution
    assert np.max(harmonic_amplitudes(x, FS, 120.0, np.arange(1, 59), (0.0, 696 * 10 / FS))) < 1e-24
    f = modelled_frequencies(120.0 * np.arange(1, 59), FS)
    assert f.size == 174 and f[57] == 6960.0 and f[-1] == FS / 2


def test_identification_without_disturbance_matches_least_squares(plant):
    n = int(0.5 * FS)
    inp = loop_inputs(plant, np.zeros(n), np.zeros(n))
    alg = AFCUnknownPlant(excitation_rms=1e-10, control_start_s=1e3)
    simulate(plant, alg, inp)
    info = alg.info()
    f = 120.0 * np.arange(1, 59)
    d_db, d_deg = an.model_error(loop_figures(plant, f)["R"],
                                 an.identified_response(info["final_theta_a"], info["final_theta_b"], f, FS))
    # a 5th-order ARX of the 38th-order loop: within 1 dB / 12 deg up to 5.88 kHz (measured 0.76 / 10.5),
    # 9.5 dB / 70 deg at worst near the 6.1 and 6.5 kHz modes (frequency-domain LS of the same order: 9.5 / 69)
    assert np.max(np.abs(d_db[:49])) < 1.0 and np.max(np.abs(d_deg[:49])) < 12.0
    assert np.max(np.abs(d_db)) < 10.0 and np.max(np.abs(d_deg)) < 72.0
    assert info["n_projections_a"] == 0 and info["control_started"] == 0


def test_relative_prefilter_is_b_hat_with_its_roots_reflected_and_pulled_in():
    from benchmark.algorithms import _afc_kernels as K
    na = 3
    icfg = np.zeros(K.N_ICFG, dtype=np.int64)
    icfg[K.I_NA], icfg[K.I_IDENT] = na, K.IDENT_COMB_REL
    cfg = np.zeros(K.N_CFG)
    cfg[K.C_FS], cfg[K.C_WMARGIN] = FS, 0.01
    st = K.new_state(cfg, icfg, np.array([120.0]), 1, 1, np.zeros(1), 0)
    o_w = K.vec_offsets(na)["wf"]
    # B_hat = q^-1 2 (1 - 3 q^-1)(1 - 0.5 q^-1): the root 3 is reflected to 1/3, W monic
    st.vec[na:2 * na] = 2.0 * np.array([1.0, -3.5, 1.5])
    assert K._refresh_weight(st, na, o_w)
    np.testing.assert_allclose(st.vec[o_w:o_w + na], [-(1 / 3 + 0.5), 0.5 / 3, 0.0], rtol=1e-12, atol=1e-15)
    # |W| is |B_hat| up to a constant
    zi = np.exp(-2j * np.pi * np.linspace(0, 0.5, 7))
    wb = np.abs(1 + st.vec[o_w] * zi + st.vec[o_w + 1] * zi ** 2) / np.abs(2 * (1 - 3.5 * zi + 1.5 * zi ** 2))
    np.testing.assert_allclose(wb, wb[0], rtol=1e-12)
    # a root on the unit circle is pulled to 1 - weight_margin
    st.vec[na:2 * na] = [1.0, -1.0, 0.0]                 # B_hat = q^-1 (1 - q^-1)
    assert K._refresh_weight(st, na, o_w)
    np.testing.assert_allclose(st.vec[o_w:o_w + na], [-0.99, 0.0, 0.0], atol=1e-12)
    # comb-oe: W = A_hat itself when it is stable
    st.icfg[K.I_IDENT] = K.IDENT_COMB_OE
    st.vec[:na] = [1.2, -0.5, 0.06]                      # A_hat = (1 - 0.2 q^-1)(1 - q^-1 + 0.3 q^-2)
    assert K._refresh_weight(st, na, o_w)
    np.testing.assert_allclose(st.vec[o_w:o_w + na], [-1.2, 0.5, -0.06], rtol=1e-12)


def _relative_fixed_point(r, lines_hz, na, iterations=20):
    """The weighted least squares comb-relative converges to, in the frequency domain: the equation error
    A R - B at the multisine's lines over |B_hat| (iterated), i.e. the relative output error 1 - R_hat/R;
    ``iterations = 0``: the unweighted equation error (comb's fixed point)."""
    zi = np.exp(-2j * np.pi * lines_hz / FS)
    m = np.column_stack([zi ** (i + 1) * r for i in range(na)] + [zi ** (i + 1) for i in range(na)])
    w = np.ones(lines_hz.size)
    for _ in range(max(iterations, 1)):
        mw, yw = m * w[:, None], r * w
        th = np.linalg.lstsq(np.vstack([mw.real, mw.imag]), np.concatenate([yw.real, yw.imag]), rcond=None)[0]
        w = 1.0 / np.abs(sum(th[na + i] * zi ** (i + 1) for i in range(na)))
    return th


def test_relative_identification_meets_the_model_target(plant):
    """n_a = 8 (the run-hdd variant): the comb fit is 5.2 dB / 16 deg off, its |A|^2 weighting small at the 6.1
    and 6.5 kHz modes; weighted by 1/|B_hat| (comb-relative) it is 1.3 dB / 12 deg off after 1 s (1.2 / 9 after the
    14 s of make run-hdd), the frequency-domain fixed point of that weighting being 0.6 dB / 4 deg."""
    n = int(1.0 * FS)
    inp = loop_inputs(plant, np.zeros(n), np.zeros(n))
    f = 120.0 * np.arange(1, 59)
    r_true = loop_figures(plant, f)["R"]
    worst = {}
    for ident in ("comb", "comb-relative"):
        alg = AFCUnknownPlant(excitation_rms=1e-10, control_start_s=1e3, n_a=8, identification=ident)
        simulate(plant, alg, inp)
        info = alg.info()
        d_db, d_deg = an.model_error(r_true, an.identified_response(info["final_theta_a"], info["final_theta_b"],
                                                                    f, FS))
        worst[ident] = (np.max(np.abs(d_db)), np.max(np.abs(d_deg)))
    assert worst["comb"][0] > 5.0 and worst["comb"][1] > 15.0            # measured 5.23 dB / 16.4 deg
    assert worst["comb-relative"][0] < 1.5 and worst["comb-relative"][1] < 12.5   # measured 1.34 / 11.6
    lines = np.concatenate([[60.0], 120.0 * np.arange(1, 58) + 60.0])
    th = _relative_fixed_point(loop_figures(plant, lines)["R"], lines, 8)
    d_db, d_deg = an.model_error(r_true, an.identified_response(th[:8], th[8:], f, FS))
    assert np.max(np.abs(d_db)) < 1.0 and np.max(np.abs(d_deg)) < 6.0     # 0.6 dB / 4 deg


@pytest.mark.parametrize("case", ["hdd-vcm", "hdd-vcm-lt", "hdd-vcm-ht"])
def test_table_one_order_cannot_meet_the_model_target(case):
    """The limit of Table I's n_A = 5 (issue 11's 3 dB / 20 deg over the 58 harmonics): the frequency-domain
    least squares of B/A on the true loop at the excitation's lines, the noise-free fixed points of the two fits
    (equation error: comb; relative error: comb-relative), miss it at order 5 on every temperature case and meet
    it at order 8 (afc-unknown-plant-v2)."""
    p = load_plant(case)
    f = 120.0 * np.arange(1, 59)
    lines = np.concatenate([[60.0], 120.0 * np.arange(1, 58) + 60.0])
    r_true, r_lines = loop_figures(p, f)["R"], loop_figures(p, lines)["R"]
    worst = {}
    for na in (5, 8):
        for form, iterations in (("equation", 0), ("relative", 20)):
            th = _relative_fixed_point(r_lines, lines, na, iterations)
            d_db, d_deg = an.model_error(r_true, an.identified_response(th[:na], th[na:], f, FS))
            worst[na, form] = (np.max(np.abs(d_db)), np.max(np.abs(d_deg)))
    for form in ("equation", "relative"):
        assert worst[5, form][0] > 6.0 and worst[5, form][1] > 40.0, worst    # about 7-11 dB, 55-85 deg
    assert worst[8, "relative"][0] < 3.0 and worst[8, "relative"][1] < 20.0, worst


def test_five_harmonics_reach_the_theoretical_residual(plant):
    inp, y_ol = rro_inputs(plant, 5, 2.0)
    alg = AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5, **FAST)
    r = simulate(plant, alg, inp)
    att = harmonic_attenuation_db(y_ol, r.y, FS, 120.0, np.arange(1, 6), (1.0, 2.0))
    assert np.all(np.abs(att - 46.06) < 1.0)          # measured 46.04 ... 46.07 dB
    assert alg.info()["n_compensated"] == 5 and alg.info()["theta_m_hz"].size == 174


@pytest.fixture(scope="module")
def run58(plant):
    """58 compensated harmonics of a 173-harmonic RRO, fast gains, 2.5 s."""
    inp, y_ol = rro_inputs(plant, 173, 2.5)
    alg = AFCUnknownPlant(excitation_rms=1e-10, **FAST)
    r = simulate(plant, alg, inp)
    return inp, y_ol, r, alg.info()


def test_58_harmonics(run58):
    inp, y_ol, r, info = run58
    w = (1.5, 2.5)
    att = harmonic_attenuation_db(y_ol, r.y, FS, 120.0, np.arange(1, 59), w)
    # measured on harmonics 4-58: mean 46.3 dB, 54 of 55 within 6 dB of 46.06 dB; h 52 (6.24 kHz), where
    # the 5th-order model is 9 dB low, at 37.5 dB as the fixed point with the identified model predicts.
    # h 1-3 (21, 33, 40 dB): their runout at the PES is 28 dB under the excitation's neighbouring line,
    # whose leakage through the theta_M gradient is still integrated by these fast gains
    a = att[3:]
    assert a.mean() > 46.0 and np.sum(np.abs(a - 46.06) <= 6.0) >= 54 and a.min() > 36.5
    assert att[:3].min() > 20.0
    unc = harmonic_attenuation_db(y_ol, r.y, FS, 120.0, np.arange(59, 174), w)
    assert np.min(unc) > -0.01                         # no uncompensated harmonic amplified
    ratio = an.theta_m_ratio(info, y_ol, FS, 120.0, w)
    assert abs(np.median(ratio) / THEORY - 1) < 0.25   # measured within 2 %


def test_fixed_point_with_the_identified_model_predicts_each_harmonic(run58, plant):
    _, y_ol, r, info = run58
    f = 120.0 * np.arange(1, 59)
    pred = -20 * np.log10(np.abs(an.equilibrium_ratio(4e-4, 1 - 2e-6, loop_figures(plant, f)["R"],
                                                      an.identified_response(info["final_theta_a"],
                                                                             info["final_theta_b"], f, FS))))
    att = harmonic_attenuation_db(y_ol, r.y, FS, 120.0, np.arange(1, 59), (1.5, 2.5))
    assert np.median(np.abs(att - pred)) < 0.5 and att[51] < 42 and pred[51] < 42


def test_frozen_replay_reproduces_the_adaptive_result(run58, plant, tmp_path):
    inp, y_ol, r, info = run58
    path = save_feedforward(tmp_path / "ff.npz", info)
    f, re, im = load_feedforward(path)
    np.testing.assert_allclose(feedforward_waveform(f, re, im, FS, 348), info["feedforward_rev"], atol=1e-25)
    replay = AFCUnknownPlant(feedforward_file=str(path))
    r2 = simulate(plant, replay, inp)
    assert replay.info()["replay"] == 1.0
    hs = np.arange(1, 59)
    a_ad = harmonic_attenuation_db(y_ol, r.y, FS, 120.0, hs, (1.5, 2.5))
    a_rp = harmonic_attenuation_db(y_ol, r2.y, FS, 120.0, hs, (1.5, 2.5))
    assert abs(a_rp.mean() - a_ad.mean()) < 1.0        # measured 0.05 dB
    # the replay carries no excitation: its non-repeatable part is ~0
    assert np.std(r2.y[-348 * 10:] - np.tile(r2.y[-348:], 10)) < 1e-14


def test_works_with_the_nominal_model_withheld(plant):
    inp, _ = rro_inputs(plant, 5, 0.4)
    blind = dataclasses.replace(plant, nominal=None)
    a = simulate(plant, AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5), inp)
    b = simulate(blind, AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5), inp)
    np.testing.assert_array_equal(a.y, b.y)
    assert not AFCUnknownPlant.requires_nominal


def test_seed_regressor_is_biased_by_the_runout(plant):
    # eq. 22 as written shares the periodic part of the error between theta_AB and theta_M:
    # with the runout present the identified model is far off (measured 20 dB), the comb is not
    inp, _ = rro_inputs(plant, 173, 1.0)
    f = 120.0 * np.arange(1, 41)
    true = loop_figures(plant, f)["R"]
    errs = {}
    for ident in ("seed", "comb"):
        alg = AFCUnknownPlant(excitation_rms=1e-10, control_start_s=1e3, identification=ident)
        simulate(plant, alg, inp)
        info = alg.info()
        errs[ident] = np.max(np.abs(an.model_error(true, an.identified_response(
            info["final_theta_a"], info["final_theta_b"], f, FS))[0]))
    assert errs["seed"] > 10.0 and errs["comb"] < 1.5


@pytest.mark.parametrize("ident", ["comb", "comb-relative"])
def test_compiled_equals_interpreted(plant, ident):
    inp, _ = rro_inputs(plant, 58, 0.06)
    kw = dict(excitation_rms=1e-10, control_start_s=0.02, inverse_interval=1, a_check_interval=1,
              identification=ident, weight_interval=100)
    a = simulate(plant, AFCUnknownPlant(**kw), inp, compiled=True)
    b = simulate(plant, AFCUnknownPlant(**kw), inp, compiled=False)
    np.testing.assert_allclose(a.y, b.y, rtol=1e-9, atol=1e-22)
    np.testing.assert_allclose(a.a, b.a, rtol=1e-9, atol=1e-22)


def test_not_applicable_without_a_harmonic_set():
    from benchmark.errors import NotApplicableError

    stage = load_plant("test-stage")
    n = 2500
    inp = loop_inputs(stage, 1e-3 * np.sin(2 * np.pi * 40 * np.arange(n) / stage.fs), np.zeros(n))
    with pytest.raises(NotApplicableError, match="a harmonic set to compensate; plant test-stage declares none"):
        simulate(stage, AFCUnknownPlant(excitation_rms=1e-3), inp)
    with pytest.raises(ConfigError, match="n_harmonics"):
        simulate(stage, AFCUnknownPlant(fundamental_hz=40.0), inp)


def test_quick_suite_runs_through_the_runner(tmp_path):
    from benchmark.runner import AlgorithmChoice, run_suite
    frame = run_suite("hdd_quick", [AlgorithmChoice("afc-unknown-plant")], out=tmp_path, progress=None)
    row = frame.iloc[0]
    assert row["error"] == "" and row["health"] == "ok" and json_params(row)["alpha"] == 4e-4   # the suite's gains
    assert row["harm_att_mean_db"] > 46.0 and row["harm_att_min_db"] > 36.5   # measured 46.35 / 37.41 (h 52)


def json_params(row):
    import json
    return json.loads(row["params"])


def test_runner_rows_carry_the_evaluation_and_the_frozen_replay(tmp_path):
    # the quick suite (58 of 174 harmonics, 3 s, fast gains) through the runner: identified model,
    # theta_M ratio, counts against the theory and the replay of the learned feedforward as columns
    from benchmark.runner import AlgorithmChoice, run_suite
    frame = run_suite("hdd_quick", [AlgorithmChoice("afc-unknown-plant")], out=tmp_path, progress=None)
    r = frame.iloc[0]
    # measured on hdd-vcm: 56 / 56 of 58, model 8.9 dB / 68 deg at worst (6.1-6.5 kHz), 49 within 3 dB / 20 deg
    assert r["harm_n_compensated"] == 58 and r["harm_n_within_6db_theory"] >= 55 and r["harm_n_ge_40db"] >= 55
    assert r["harm_theory_db"] == pytest.approx(46.0639, abs=1e-3)
    assert r["id_err_db_max"] < 10.0 and r["id_err_deg_max"] < 72.0 and r["id_n_within"] >= 47
    assert abs(r["theta_m_ratio"] / r["theta_m_ratio_theory"] - 1) < 0.05    # measured 0.6 %
    assert abs(r["replay_delta_mean_db"]) < 0.1 and r["replay_delta_max_db"] < 3.0   # measured 0.0002 / 2.3
    assert r["halfharm_rms_cl"] > 1e6 * r["halfharm_rms_ol"]          # the excitation, reported apart
    assert r["harm_amp_max_db"] < 0.01 and 0 < r["harm_conv_s"] < 1.0


def test_frozen_is_a_replay_of_the_learned_feedforward(run58, plant):
    inp, y_ol, r, info = run58
    alg = AFCUnknownPlant(excitation_rms=1e-10, **FAST)
    assert alg.frozen() is None                                  # nothing learned yet
    simulate(plant, alg, inp)
    frozen = alg.frozen()
    r2 = simulate(plant, frozen, inp)
    assert frozen.info()["replay"] == 1.0 and frozen.frozen() is None
    np.testing.assert_allclose(frozen.info()["feedforward_re"], alg.info()["feedforward_re"], rtol=0, atol=0)
    assert np.std(r2.y[-348 * 10:] - np.tile(r2.y[-348:], 10)) < 1e-14   # no excitation, no adaptation


def test_published_table_puts_the_seed_beside_every_case():
    import pandas as pd
    from benchmark.published import hdd_comparison
    base = {"algorithm": "afc-unknown-plant", "error": "", "params": '{"alpha": 4e-05, "beta": 0.9999998, "n_a": 5}',
            "harm_n_compensated": 58, "harm_theory_db": 46.0639, "harm_att_mean_db": 46.2, "harm_att_min_db": 37.3,
            "harm_att_min_h": 52, "harm_n_within_6db_theory": 56, "harm_n_ge_40db": 57, "harm_amp_max_db": 0.01,
            "harm_amp_max_h": 62, "halfharm_rms_cl": 8.8e-11, "halfharm_rms_ol": 1e-21, "id_err_db_max": 9.5,
            "id_err_deg_max": 69.0, "id_n_within": 52, "theta_m_ratio": 0.004963, "theta_m_ratio_theory": 0.004975,
            "replay_delta_mean_db": -0.04, "replay_delta_max_db": 3.2, "harm_conv_s": 4.0, "us_per_sample": 1.0,
            "computed_at": "2026-01-01"}
    att = {f"harm_att_{h}_db": 46.0 if h != 52 else 10.0 for h in range(1, 59)}
    no_floor = {f"harm_floor_{h}_db": math.inf for h in range(1, 59)}
    floor = {f"harm_floor_{h}_db": 90.0 if h != 52 else 12.0 for h in range(1, 59)}
    own_floor = {f"harm_floor_alg_{h}_db": 90.0 if h != 52 else 30.0 for h in range(1, 59)}
    frame = pd.DataFrame([{**base, **att, **no_floor, "plant": "hdd-vcm", "test_id": "rro58",
                           "algorithm_label": "afc-unknown-plant"},
                          {**base, **att, **floor, **own_floor, "plant": "hdd-vcm", "test_id": "rro58-nrro",
                           "algorithm_label": "afc-unknown-plant", "harm_rro_att_min_db": 41.5,
                           "harm_rro_att_min_h": 7}])
    text = hdd_comparison(frame)
    line = next(ln for ln in text.splitlines() if ln.startswith("| hdd-vcm | rro58 |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2] == "46.20 (46.06)" and cells[4] == "56 (58)" and cells[5] == "57 (58)"
    assert cells[6] == "- (no NRRO)" and cells[-2] == "- (no NRRO)" and cells[-1] == "-"
    assert cells[11] == "0.998 (1 ± 0.25)" and cells[12] == "-0.04 / 3.20 (1)"
    # with the NRRO: h 52 at 10 dB is within 3 dB of the baseline floor (12 dB), not of its own (30 dB);
    # the RRO-only targets are shown without a target
    line = next(ln for ln in text.splitlines() if ln.startswith("| hdd-vcm | rro58-nrro |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[4] == "56" and cells[5] == "57" and cells[11] == "0.998" and cells[12] == "-0.04 / 3.20"
    assert cells[6] == "57 (58) / 58"
    assert cells[-2] == "+44.0 / +44.0" and cells[-1] == "41.5 @ 7"   # median floor - att: 90 - 46
    assert "| alpha | 4e-05 | 4e-05 |" in text and "| beta | 0.9999998 | 1-(2E-7) |" in text
    assert "- hdd-vcm-lt / rro58" in text and "- hdd-vcm-ht / rro58-nrro" in text


def test_a_compensated_harmonic_may_sit_at_nyquist(plant):
    from benchmark.algorithms.afc_unknown_plant import compensated_frequencies
    ctx = plant.loop_context(100)
    f = compensated_frequencies(ctx, 174, 120.0)
    assert f.size == 174 and f[-1] == FS / 2
    with pytest.raises(ConfigError, match=r"at or below Nyquist \(20880 Hz\), highest is 21000 Hz"):
        compensated_frequencies(ctx, 175, 120.0)


def test_excitation_schedule_boosts_then_returns_to_the_stated_level():
    from benchmark.algorithms.afc_unknown_plant import excitation_envelope
    g = excitation_envelope(int(FS), FS, 30.0, 0.25, 0.5)
    k_hold, k_mid, k_end = int(0.25 * FS), int(0.5 * FS), int(0.75 * FS)
    assert np.all(g[:k_hold] == 30.0) and np.all(g[k_end:] == 1.0)
    assert g[k_mid] == pytest.approx(15.5, abs=1e-9)                 # half-way down the half-cosine
    assert np.all(np.diff(g[k_hold:k_end + 1]) <= 0.0)
    f = 120.0 * np.arange(1, 59)
    n = 2 * 348 * 40
    flat = excitation_record("multisine", 1e-10, f, FS, n, np.random.default_rng(0))
    boosted = excitation_record("multisine", 1e-10, f, FS, n, np.random.default_rng(0), boost=30.0,
                                hold_s=0.1, decay_s=0.1)
    assert np.array_equal(flat, excitation_record("multisine", 1e-10, f, FS, n, np.random.default_rng(0),
                                                  boost=1.0, hold_s=5.0, decay_s=5.0))    # boost 1: unchanged
    assert np.std(boosted[:int(0.1 * FS) // 696 * 696]) == pytest.approx(30e-10, rel=1e-2)
    tail = int(0.2 * FS)
    assert np.array_equal(boosted[tail:], flat[tail:])                # the stated level after the taper


def test_identification_stop_freezes_the_plant_model(plant):
    n = int(0.3 * FS)
    inp = loop_inputs(plant, np.zeros(n), np.zeros(n))
    alg = AFCUnknownPlant(excitation_rms=1e-10, control_start_s=1e3, identification_stop_s=0.1)
    simulate(plant, alg, inp)
    info = alg.info()
    after = info["log_k"] >= int(0.1 * FS) + 348
    before = (info["log_k"] < int(0.1 * FS)) & (info["log_k"] > int(0.05 * FS))
    th = np.concatenate([info["theta_a"], info["theta_b"]], axis=1)
    assert np.all(th[after] == th[after][0]) and np.array_equal(th[after][-1],
                                                                  np.r_[info["final_theta_a"], info["final_theta_b"]])
    assert np.ptp(th[before], axis=0).max() > 0.0                    # it was adapting before
    ref = AFCUnknownPlant(excitation_rms=1e-10, control_start_s=1e3)
    simulate(plant, ref, loop_inputs(plant, np.zeros(n), np.zeros(n)))
    k = int(np.argmax(info["log_k"] >= int(0.1 * FS))) - 1           # the last row before the stop agrees
    np.testing.assert_array_equal(th[k], np.c_[ref.info()["theta_a"], ref.info()["theta_b"]][k])


def test_synchronous_average_removes_the_nrro_bias_of_the_relative_fit(plant):
    # identification only, the NRRO of hdd's rro58-nrro on, 2 s, excitation 1e-7 (1000 x Table I's
    # level: the boosted phase of the schedule): the continuous NRRO biases the equation error,
    # the synchronous average keeps only the excitation lines (measured 11.9 dB / 57 deg -> 2.4 / 12)
    from benchmark.scenarios import disturbance, input_disturbance, load_suite
    test = load_suite("hdd").test("rro58-nrro")
    n = int(2.0 * FS)
    p, _ = disturbance(test, FS, seed=0)
    d = input_disturbance(test, FS, seed=0)
    f = 120.0 * np.arange(1, 59)
    r_true = loop_figures(plant, f)["R"]
    err = {}
    for avg in (False, True):
        alg = AFCUnknownPlant(excitation_rms=1e-7, control_start_s=1e3, n_a=8, identification="comb-relative",
                              synchronous_average=avg, average_memory=1e6)
        simulate(plant, alg, loop_inputs(plant, p[:n], np.zeros(n), d[:n]))
        info = alg.info()
        d_db, d_deg = an.model_error(r_true, an.identified_response(info["final_theta_a"], info["final_theta_b"],
                                                                    f, FS))
        err[avg] = (np.max(np.abs(d_db)), np.max(np.abs(d_deg)))
    assert err[True][0] < 3.0 and err[True][1] < 20.0
    assert err[False][0] > 8.0


def test_emphasis_shapes_the_lines_and_the_relative_prefilter_divides_it_out():
    from benchmark.algorithms import _afc_kernels as K
    from benchmark.algorithms.afc_unknown_plant import emphasis_gain
    rho = np.exp(-2 * np.pi * 1000.0 / FS)
    assert emphasis_gain([0.0], FS, 1000.0)[0] == pytest.approx(1 - rho, rel=1e-12)
    assert emphasis_gain([FS / 2], FS, 1000.0)[0] == pytest.approx(1 + rho, rel=1e-12)
    f = 120.0 * np.arange(1, 59)
    n = 2 * 348 * 20
    x = excitation_record("multisine", 1e-10, f, FS, n, np.random.default_rng(0), emphasis_hz=1000.0)
    assert np.std(x) == pytest.approx(1e-10, rel=1e-3)
    lines = np.r_[60.0, 0.5 * (f[:-1] + f[1:])]
    amp = np.abs(np.fft.rfft(x))[np.round(lines * n / FS).astype(int)]
    np.testing.assert_allclose(amp / amp[0], emphasis_gain(lines, FS, 1000.0) / emphasis_gain([60.0], FS, 1000.0),
                               rtol=1e-6)
    # comb-relative: W = B_hat (monic, without its delay) times (1 - rho q^-1)
    na = 3
    icfg = np.zeros(K.N_ICFG, dtype=np.int64)
    icfg[K.I_NA], icfg[K.I_IDENT] = na, K.IDENT_COMB_REL
    cfg = np.zeros(K.N_CFG)
    cfg[K.C_FS], cfg[K.C_WMARGIN], cfg[K.C_EMPH] = FS, 0.01, rho
    st = K.new_state(cfg, icfg, np.array([120.0]), 1, 1, np.zeros(1), 0)
    o_w = K.vec_offsets(na)["wf"]
    st.vec[na:2 * na] = 2.0 * np.array([1.0, -0.7, 0.1])        # 2 (1 - 0.5 q^-1)(1 - 0.2 q^-1)
    assert K._refresh_weight(st, na, o_w)
    np.testing.assert_allclose(st.vec[o_w:o_w + na], np.convolve([1.0, -0.7, 0.1], [1.0, -rho])[1:], rtol=1e-12)
    with pytest.raises(ConfigError, match="excitation_emphasis_hz"):
        AFCUnknownPlant(excitation_emphasis_hz=1000.0)           # identification 'comb'


def test_emphasised_schedule_identifies_the_loop_with_the_nrro_on(plant):
    # hdd's rro58-nrro, control on (Table I's alpha, beta), 3.5 s: a boost of 800 over the emphasised
    # (f_e = 1 kHz) multisine for 3 s, identification frozen at 3 s, the taper back to 1e-10 by 3.5 s
    # (measured worst of 58: 1.7 dB / 9 deg, as the 14 s row; the default comb n_a = 5: 38.4 dB)
    from benchmark.scenarios import disturbance, input_disturbance, load_suite
    test = load_suite("hdd").test("rro58-nrro")
    n = int(3.5 * FS)
    p, _ = disturbance(test, FS, seed=0)
    d = input_disturbance(test, FS, seed=0)
    alg = AFCUnknownPlant(excitation_rms=1e-10, n_a=8, identification="comb-relative", synchronous_average=True,
                          average_memory=1e6, weight_margin=0.003, excitation_emphasis_hz=1000.0,
                          excitation_boost=800.0, excitation_hold_s=3.0, excitation_decay_s=0.5,
                          identification_stop_s=3.0)
    r = simulate(plant, alg, loop_inputs(plant, p[:n], np.zeros(n), d[:n]))
    info = alg.info()
    f = 120.0 * np.arange(1, 59)
    d_db, d_deg = an.model_error(loop_figures(plant, f)["R"],
                                 an.identified_response(info["final_theta_a"], info["final_theta_b"], f, FS))
    assert np.max(np.abs(d_db)) < 2.5 and np.max(np.abs(d_deg)) < 15.0
    pes = np.sqrt(np.mean(r.y[int(0.5 * FS):int(3.0 * FS)] ** 2))
    assert 20e-9 < pes < 40e-9                                         # the strong excitation's cost (29 nm)


def test_control_rescale_is_the_faster_rule_from_its_time_on(plant):
    inp, y_ol = rro_inputs(plant, 5, 1.0)
    fast = simulate(plant, AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5, **FAST), inp).y
    # Table I's alpha, beta rescaled by 10 from the first sample: the FAST rule (alpha 4e-4, 1 - beta 2e-6)
    resc = simulate(plant, AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5, control_rescale_s=1e-9,
                                           control_rescale_factor=10.0), inp).y
    np.testing.assert_allclose(resc, fast, rtol=0, atol=1e-9 * np.max(np.abs(fast)))
    slow = simulate(plant, AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5), inp).y
    late = simulate(plant, AFCUnknownPlant(excitation_rms=1e-10, n_harmonics=5, control_rescale_s=0.5,
                                           control_rescale_factor=10.0), inp).y
    k = int(0.5 * FS)
    assert np.array_equal(late[:k + 1], slow[:k + 1]) and not np.array_equal(late, slow)
    att = harmonic_attenuation_db(y_ol, late, FS, 120.0, np.arange(1, 6), (0.75, 1.0))
    att_slow = harmonic_attenuation_db(y_ol, slow, FS, 120.0, np.arange(1, 6), (0.75, 1.0))
    assert np.all(att > 45.5) and np.all(att_slow < 13.0)   # measured 46.1-46.2 (the theory 46.06) and 11.5-11.9 dB
    with pytest.raises(ConfigError, match="control_rescale_factor"):
        AFCUnknownPlant(control_rescale_s=1.0, control_rescale_factor=100.0, alpha=0.02)
