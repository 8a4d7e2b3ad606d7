"""Tests of ``chen2013-l1``, the reproduction of Chen & Tomizuka's 2013 level-1 benchmark entry."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from benchmark.algorithms import _chen2013_kernels as K
from benchmark.algorithms.chen2013 import state_space
from benchmark.errors import ConfigError, NotApplicableError
from benchmark.published import load_published
from benchmark.registry import load_plant, make_algorithm
from benchmark.runner import AlgorithmChoice, effective_params
from benchmark.scenarios import disturbance, load_suite
from benchmark.scoring import score_test
from benchmark.simulate import external_output, open_loop, simulate

FS = 800.0


def _tone(f_hz, n):
    return np.sin(2.0 * np.pi * f_hz / FS * np.arange(n) + 0.3)


@pytest.mark.parametrize("alpha", [0.92, 0.865])
def test_bandpass_block_passes_its_centre_unchanged(alpha):
    """H(theta) = (1 - k2)/2 (1 - z^-2) / (1 + (1 + k2)/2 theta z^-1 + k2 z^-2) is 1 at the tone."""
    f0 = 73.0
    theta = -2.0 * math.cos(2.0 * math.pi * f0 / FS)
    x = _tone(f0, 4000)
    h = np.zeros(4)
    out = np.array([K.bandpass_block(h, theta, 2.0 * alpha - 1.0, True, v) for v in x])
    assert np.max(np.abs(out[-800:] - x[-800:])) < 1e-9
    # and is exactly that transfer function elsewhere (a tone 30 Hz away: gain about 0.6)
    x2 = _tone(f0 + 30.0, 4000)
    h[:] = 0.0
    k2 = 2.0 * alpha - 1.0
    out2 = np.array([K.bandpass_block(h, theta, k2, True, v) for v in x2])
    ref = signal.lfilter([(1 - k2) / 2, 0.0, -(1 - k2) / 2], [1.0, (1 + k2) / 2 * theta, k2], x2)
    assert np.max(np.abs(out2 - ref)) < 1e-12
    assert 0.3 < np.max(np.abs(out2[-800:])) < 0.8


def test_two_q1_blocks_cancel_the_two_step_delay():
    """1 - z^-2 Q1^2 = 0 at the tone (eq. 21 with m = 2): c(k-2) tracks v(k)."""
    f0, alpha = 61.0, 0.865
    theta = -2.0 * math.cos(2.0 * math.pi * f0 / FS)
    v = _tone(f0, 6000)
    a, b = np.zeros(3), np.zeros(3)
    c = np.array([K.q1_block(b, theta, alpha, K.q1_block(a, theta, alpha, x)) for x in v])
    assert np.max(np.abs(v[-800:] - c[-802:-2])) < 1e-9


def test_state_space_realises_a_delayed_numerator():
    """The realisation pads num / den to one length: a numerator longer than the denominator works."""
    b = np.array([0.0, 0.0, 0.5, -0.2, 0.1])
    a = np.array([1.0, -0.9, 0.2])
    A, B, C, D = state_space(b, a)
    x = np.random.default_rng(3).standard_normal(300)
    st, w = np.zeros(A.shape[0]), np.zeros(A.shape[0])
    out = np.array([K.ss_output(A, B, C, D, st, w, v) for v in x])
    assert np.max(np.abs(out - signal.lfilter(b, a, x))) < 1e-12
    with pytest.raises(ConfigError, match="non-zero first coefficient"):
        state_space([1.0], [0.0, 1.0])


def test_paa_identifies_a_pure_tone():
    """Stage 1 (RLS) then stage 2 (output error) converge to theta = -2 cos(w) on a clean tone."""
    alg = make_algorithm("chen2013-l1", data_dir="unused")
    p = alg.params
    P = np.zeros(K.N_P)
    P[[K.P_LAM_END, K.P_LAM_RATE, K.P_ALPHA2_END, K.P_ALPHA2_RATE, K.P_LAM2_STEADY, K.P_LAM2_JUMP,
       K.P_JUMP_FLOOR, K.P_JUMP_SCALE]] = [p["lambda_end"], p["lambda_rate"], p["alpha2_end"], p["alpha2_rate"],
                                          p["lambda2_steady"], p["lambda2_jump"], p["jump_floor"], p["jump_scale"]]
    I = np.zeros(K.N_I, dtype=np.int64)
    I[K.I_STAGE1], I[K.I_JUMP_AFTER] = p["stage1_samples"], p["jump_after"]
    S = np.zeros(K.N_S)
    S[K.S_THETA], S[K.S_F], S[K.S_LAM], S[K.S_ALPHA2], S[K.S_STAGE] = -2.0, 2000.0, 0.93, 0.96, 1.0
    f0 = 77.0
    x = 0.01 * _tone(f0, 3200)
    for v in x[:150]:
        K.paa_step(S, P, I, v, True)
    assert S[K.S_STAGE] == 1.0
    for v in x[150:]:
        K.paa_step(S, P, I, v, True)
    assert S[K.S_STAGE] == 2.0
    f_hat = math.acos(-S[K.S_THETA] / 2.0) * FS / (2.0 * math.pi)
    assert abs(f_hat - f0) < 1e-3


def test_not_applicable_without_the_files_or_with_more_tones(tmp_path):
    plant = load_plant("gipsa-active-suspension")
    with pytest.raises(NotApplicableError, match="hinf_inv_landau_coef.mat"):
        simulate(plant, make_algorithm("chen2013-l1", data_dir=str(tmp_path)), np.zeros(100))
    with pytest.raises(NotApplicableError, match="one tone"):
        simulate(plant, make_algorithm("chen2013-l1", n=2, data_dir=str(tmp_path)), np.zeros(100))
    with pytest.raises(NotApplicableError, match="800 Hz"):
        simulate(load_plant("hdd-vcm"), make_algorithm("chen2013-l1", data_dir=str(tmp_path)), np.zeros(100))
    with pytest.raises(ConfigError, match="t_off_s"):
        make_algorithm("chen2013-l1", t_on_s=5.0, t_off_s=4.0)


# ---------------------------------------------------------------------------- official models
def _rows(gipsa_dir, test_ids, level: int = 1, algorithm: str = "chen2013-l1"):
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    suite = load_suite(f"level{level}")
    out = {}
    for test_id in test_ids:
        test = suite.test(test_id)
        p, _ = disturbance(test, plant.fs)
        noise = plant.noise.sample(p.size, 0, test.test_id)
        y_ext = external_output(plant, p, noise)
        params = effective_params(suite, AlgorithmChoice(algorithm), test)   # the test's driver settings
        res = simulate(plant, make_algorithm(algorithm, **params, data_dir=str(gipsa_dir)), y_ext)
        out[test_id] = score_test(test, plant.fs, open_loop(plant, y_ext), res.y, open_loop(plant, noise),
                                  metrics=suite.metrics)
    return out


_CELLS = [("ga_db", "ga_db", 1.0), ("da_db", "da_min_exact_db", 1.0), ("max_amp_db", "ma_exact_db", 1.0),
          ("max_amp_hz", "ma_exact_hz", 1.0), ("e2_1", "e2_transient_exact", 1e3),
          ("max_e", "max_abs_e_exact", 1e3), ("t_ratio", "t_ratio_exact", 1.0)]


@pytest.mark.official
def test_table_ii_simulation_row_reproduced_to_the_printed_digits(gipsa_dir):
    published = load_published()["tables"]["II"]["simulation"]
    rows = _rows(gipsa_dir, [f"step-{int(float(r['freq']))}" for r in published] + ["step-95"])
    bad = []
    for r in published:
        row = rows[f"step-{int(float(r['freq']))}"]
        for key, column, scale in _CELLS:
            pub = r[key][0] if isinstance(r[key], list) else r[key]
            half_digit = 0.5 * 10.0 ** -(4 if key == "t_ratio" else 2)
            if abs(row[column] * scale - pub) > half_digit + 1e-9:
                bad.append(f"{r['freq']} Hz {key}: {row[column] * scale:.5f} vs {pub}")
    assert not bad, bad
    r95 = rows["step-95"]   # the authors' code on the official models (issue 14)
    assert round(r95["ga_db"], 2) == 25.39 and round(r95["da_min_exact_db"], 2) == 48.33
    assert round(r95["ma_exact_db"], 2) == 4.72 and round(r95["t_ratio_exact"], 4) == 1.0753


@pytest.mark.official
@pytest.mark.parametrize("level, algorithm, test_id", [(1, "chen2013-l1", "chirp-50to95"),
                                                        (2, "chen2013-l2", "chirp-50to75-70to95")])
def test_table_iii_row_reproduced_to_the_printed_digits(gipsa_dir, level, algorithm, test_id):
    """The chirps: the benchmark's generator, the authors' chirp drivers (level 1: adaptation on to
    29 s; level 2: F = 4e4 I), Chen's forms (signed max e, sum of e^2 by Tb fs)."""
    (published,) = [r for r in load_published()["tables"]["III"]["simulation"] if r.get("level") == level]
    row = _rows(gipsa_dir, [test_id], level, algorithm)[test_id]
    for key, column, scale in (("max_e_up", "max_e_up_exact", 1e3), ("max_e_down", "max_e_down_exact", 1e3),
                               ("ms_up", "ms_up_exact", 1e6), ("ms_down", "ms_down_exact", 1e6)):
        pub = published[key]
        digits = 0 if isinstance(pub, int) else len(repr(float(pub)).split(".")[1])   # as printed: 8.8, 3.83, 407
        assert round(row[column] * scale, digits) == pub, (key, row[column] * scale, pub)
    if level == 1:   # the default forms differ: max |e| over the sweep itself (9.02e-3 up)
        assert row["max_abs_up"] * 1e3 == pytest.approx(9.02, abs=0.01)


def test_published_md_adds_the_reproduction(tmp_path):
    """published.md compares anbdo-multiq and, when its rows are there, the reproduction too (exact columns)."""
    import pandas as pd

    from benchmark.published import write_published

    base = {"suite": "level1", "test_id": "step-50", "test_kind": "simple_step", "tones_hz": "50.0", "error": "",
            "ga_db": 34.5524, "da_1_db": 51.14, "da_1_exact_db": 51.1779, "ma_db": 3.09, "ma_exact_db": 3.0953,
            "ma_hz": 60.9375, "ma_exact_hz": 60.9375, "e2_transient": 0.0100, "e2_transient_exact": 0.01009,
            "e2_residual": 0.00359, "max_abs_e": 0.0182, "max_abs_e_exact": 0.01829, "t_ratio": 1.06,
            "t_ratio_exact": 1.0571}
    frame = pd.DataFrame([{**base, "algorithm": "chen2013-l1", "algorithm_label": "chen2013-l1"}])
    text = (write_published(tmp_path, frame, "level1")).read_text()
    assert "# Published vs measured: level1, chen2013-l1" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("| 50 | step-50"))
    assert "| 51.18 | 51.18 | +0.00 |" in line and "| 1.0571 | 1.0571 | +0.0000 |" in line
    only_multiq = write_published(tmp_path, frame.assign(error="boom"), "level1").read_text()
    assert "chen2013-l1" not in only_multiq.split("\n", 1)[0] and only_multiq.count("# Published vs measured") == 1


def test_verdict_at_the_printed_precision():
    from benchmark.published import verdict

    assert verdict(45.83, 45.834, True, 2) == "met"
    assert verdict(45.83, 43.8, True, 2) == "short by 2.03"
    assert verdict(3.10, 5.29, False, 2) == "short by 2.19"
    assert verdict(3.10, 2.5, False, 2) == "beaten by 0.60"
    assert verdict(1.0571, 1.0400, False, 4) == "beaten by 0.0171"
    assert verdict(1.0, None, True, 2) == "-"


def test_published_md_verdicts_name_the_best_entry(tmp_path):
    import pandas as pd

    from benchmark.published import write_published

    rows = [{"suite": "level1", "test_id": "step-90", "test_kind": "simple_step", "tones_hz": "90.0", "error": "",
             "algorithm": a, "algorithm_label": a, "da_1_exact_db": v, "ga_db": 30.0}
            for a, v in (("anbdo-multiq", 43.8), ("anbdo-directq", 46.0), ("chen2013-l1", 45.8344), ("baseline", 0.0))]
    text = write_published(tmp_path, pd.DataFrame(rows), "level1").read_text()
    verdicts = text[text.index("## Verdicts"):].splitlines()
    line = next(ln for ln in verdicts if ln.startswith("| 90 Hz DA |"))
    assert line == "| 90 Hz DA | 45.83 | 45.83 | 46.00 | anbdo-directq | beaten by 0.17 |"
    ga = next(ln for ln in verdicts if ln.startswith("| 90 Hz GA |"))
    assert ga.endswith("| 30.00 | anbdo-directq | short by 2.53 |")
    # before them, the targets of anbdo-multiq alone (issue 14)
    targets = text[text.index("## Targets (issue 14)"):text.index("## Verdicts")].splitlines()
    assert next(ln for ln in targets if ln.startswith("| 90 Hz DA |")) == "| 90 Hz DA | 45.83 | 43.80 ✗ short by 2.03 |"


# ---------------------------------------------------------------------------- level 2
def test_two_tone_q1_pair_cancels_the_delay_at_both_tones():
    """Two-tone Q1 (eq. 20, m = 1) applied twice: 1 - z^-2 Q1^2 = 0 at both tones."""
    from benchmark.algorithms import _chen2013_l2_kernels as K2

    f1, f2, alpha = 58.0, 81.0, 0.88
    c1, c2 = (2.0 * math.cos(2.0 * math.pi * f / FS) for f in (f1, f2))
    th = np.array([-(c1 + c2), 2.0 + c1 * c2])
    v = _tone(f1, 8000) + 0.5 * _tone(f2, 8000)
    xa, ca, xb, cb = np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(4)
    c = np.array([K2.q1_twice(xa, ca, xb, cb, th, alpha, True, x) for x in v])
    assert np.max(np.abs(v[-800:] - c[-802:-2])) < 1e-8


def test_two_tone_q0_block_passes_both_tones():
    """(A(alpha z^-1) - kappa A(z^-1)) / A(alpha z^-1) is 1 where A = 0."""
    from benchmark.algorithms import _chen2013_l2_kernels as K2

    c1, c2 = (2.0 * math.cos(2.0 * math.pi * f / FS) for f in (64.0, 90.0))
    th = np.array([-(c1 + c2), 2.0 + c1 * c2])
    v = _tone(64.0, 8000) - _tone(90.0, 8000)
    xo, c = np.zeros(4), np.zeros(4)
    out = np.array([K2.q0_block(xo, c, th, 0.98, True, x) for x in v])
    assert np.max(np.abs(out[-800:] - v[-800:])) < 1e-8


def test_two_parameter_gain_update_is_the_rls_formula():
    from benchmark.algorithms import _chen2013_l2_kernels as K2

    F = np.array([[3.0, 0.5], [0.5, 2.0]])
    phi = np.array([0.3, -0.7])
    ref = (F - np.outer(F @ phi, phi @ F) / (0.95 + phi @ F @ phi)) / 0.95
    Fphi = np.zeros(2)
    pfp = K2.gain_update(F, phi, Fphi, 0.95)
    assert pfp == pytest.approx(float(phi @ np.array([[3.0, 0.5], [0.5, 2.0]]) @ phi))
    np.testing.assert_allclose(F, ref, rtol=1e-14)
    np.testing.assert_allclose(Fphi, ref @ phi, rtol=1e-14)


def test_level2_entry_needs_two_tones(tmp_path):
    plant = load_plant("gipsa-active-suspension")
    with pytest.raises(NotApplicableError, match="two tones"):
        simulate(plant, make_algorithm("chen2013-l2", n=1, data_dir=str(tmp_path)), np.zeros(100))


@pytest.mark.official
def test_table_iv_simulation_row_reproduced(gipsa_dir):
    """GA, both DAs, MA and its frequency and T to the printed digits; ||e||^2 (1), max |e| within 0.06e-3."""
    plant = load_plant("gipsa-active-suspension", str(gipsa_dir))
    suite = load_suite("level2")
    bad = []
    for r in load_published()["tables"]["IV"]["simulation"]:
        f1, f2 = (int(float(x)) for x in str(r["freq"]).split(","))
        test = suite.test(f"step-{f1}-{f2}")
        p, _ = disturbance(test, plant.fs)
        noise = plant.noise.sample(p.size, 0, test.test_id)
        y_ext = external_output(plant, p, noise)
        res = simulate(plant, make_algorithm("chen2013-l2", data_dir=str(gipsa_dir)), y_ext)
        row = score_test(test, plant.fs, open_loop(plant, y_ext), res.y, open_loop(plant, noise), metrics=suite.metrics)
        cells = [("ga_db", r["ga_db"], 0.005), ("da_1_exact_db", r["da_db"][0], 0.005),
                 ("da_2_exact_db", r["da_db"][1], 0.005), ("ma_exact_db", r["max_amp_db"], 0.005),
                 ("ma_exact_hz", r["max_amp_hz"], 0.005), ("t_ratio_exact", r["t_ratio"], 0.00005),
                 ("e2_transient_exact", r["e2_1"] * 1e-3, 0.06e-3), ("max_abs_e_exact", r["max_e"] * 1e-3, 0.06e-3)]
        bad += [f"{r['freq']} {col}: {row[col]:.6g} vs {pub}" for col, pub, tol in cells
                if abs(row[col] - pub) > tol + 1e-9]
    assert not bad, bad
