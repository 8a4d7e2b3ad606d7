"""The HDD VCM plant (benchmark/plants/hdd.py, plants/hdd_vcm*.toml) and its suites.

Known answers: the ZOH of a double integrator, the modal model's low-frequency gain, the
rotational-vibration filter's DC gain, the fan terms of the suite against the plant file;
the baseline loop's margins as computed (thresholds just under the measured values).
"""
import dataclasses
import math

import numpy as np
import pytest

from benchmark.config import Table, read_toml
from benchmark.errors import ConfigError, ModelError, UnknownNameError
from benchmark.loop_analysis import loop_margins
from benchmark.plants.hdd import (HDDPlant, ShapedNoise, build_hdd, fan_filters, loop_figures,
                                  modal_state_space, percent_of_track, rotational_vibration_filter,
                                  shaping_filter, zoh_tf)
from benchmark.registry import load_plant, plant_file
from benchmark.scenarios import disturbance, input_disturbance, load_suite
from benchmark.simulate import loop_inputs, open_loop

FS = 41760.0
CASES = ("hdd-vcm", "hdd-vcm-lt", "hdd-vcm-ht")


@pytest.fixture(scope="module")
def plants():
    return {name: load_plant(name) for name in CASES}


def test_zoh_of_a_double_integrator_is_the_textbook_result():
    # K/s^2 with a ZOH: K T^2 (z + 1) / (2 (z - 1)^2)
    k, T = 3.0e7, 1.0 / FS
    tf = zoh_tf(modal_state_space(k, [(0.0, 1.0, 0.0)]), FS, "rigid")
    f = np.array([10.0, 300.0, 3000.0])
    z = np.exp(2j * np.pi * f / FS)
    want = k * T**2 * (z + 1) / (2 * (z - 1) ** 2)
    np.testing.assert_allclose(tf.freq_response(f), want, rtol=1e-9)
    assert tf.delay == 1


def test_vcm_model_is_the_benchmark_modal_model(plants):
    g = plants["hdd-vcm"].secondary
    assert g.fs == FS and g.delay == 1 and 2 * g.sos.shape[0] == 32     # 16 modes, 2 states each
    # low frequency: the rigid body Kp / w^2 (the flexible modes add sum kappa_i / w_i^2)
    modes = read_toml(plant_file("hdd-vcm")).table("model").get("modes", list)
    flex = sum(kap / (2 * math.pi * f) ** 2 for f, kap, _ in modes if f > 0)
    w = 2 * math.pi * 10.0
    want = 3.7976e7 * (1 / w**2 - flex)
    assert abs(abs(g.freq_response([10.0])[0]) / want - 1) < 1e-3
    # |P| = 0 dB near 1 kHz (plants.md: Kp / (2 pi 1000)^2 = 0.96)
    assert 0.95 < abs(g.freq_response([1000.0])[0]) < 1.06


def test_temperature_cases_shift_the_first_resonance(plants):
    f = np.linspace(4800.0, 5900.0, 2201)
    peaks = {name: f[np.argmax(np.abs(p.secondary.freq_response(f)))] for name, p in plants.items()}
    assert abs(peaks["hdd-vcm"] - 5300) < 15
    assert abs(peaks["hdd-vcm-lt"] - 5300 * 1.04) < 15
    assert abs(peaks["hdd-vcm-ht"] - 5300 * 0.96) < 15
    for name in CASES:
        assert plants[name].describe()["case"] == {"hdd-vcm": "RT", "hdd-vcm-lt": "LT", "hdd-vcm-ht": "HT"}[name]


def test_one_controller_for_every_case(plants):
    c = [plants[n].controller for n in CASES]
    for other in c[1:]:
        np.testing.assert_array_equal(other.sos, c[0].sos)


@pytest.mark.parametrize("name,pm,gm,speak,fc", [
    ("hdd-vcm", 42.0, 8.6, 5.0, 1100.0),       # measured 42.3 deg, 8.71 dB, 4.90 dB, 1.100 kHz
    ("hdd-vcm-lt", 42.0, 9.0, 4.9, 1096.2),    # 42.35, 9.17, 4.84, 1.096
    ("hdd-vcm-ht", 42.0, 8.2, 5.1, 1104.7),    # 42.22, 8.32, 4.98, 1.105
])
def test_baseline_loop_margins(plants, name, pm, gm, speak, fc):
    m = loop_margins(plants[name].secondary, plants[name].controller)
    assert abs(m.crossover_hz - fc) < 2.0
    assert m.phase_margin_deg >= pm and m.gain_margin_db >= gm and m.sensitivity_peak_db <= speak
    assert m.phase_margin_deg >= 30 and m.gain_margin_db >= 6       # the requirements


def test_vcm_to_pes_decays_above_2khz(plants):
    for p in plants.values():
        r = loop_figures(p, [120.0, 500.0, 2000.0, 3000.0, 6960.0])["R_db"]
        assert r[2] < r[1] - 10 and r[3] < r[2] - 4      # measured RT: 6.1, -6.0, -11.7 dB
        assert r[4] < r[0] - 35                          # -33.5 dB at 6.96 kHz against +8.2 at 120 Hz


def test_nominal_model_is_reduced_and_mismatched(plants):
    nom = plants["hdd-vcm"].nominal
    assert 2 * nom.sos.shape[0] == 12
    for p in plants.values():
        g = p.secondary
        lo = abs(nom.freq_response([200.0])[0] / g.freq_response([200.0])[0])
        assert abs(lo - 1) < 0.01
    hi = abs(nom.freq_response([15000.0])[0] / plants["hdd-vcm"].secondary.freq_response([15000.0])[0])
    assert abs(20 * np.log10(hi)) > 3                # the modes above 10 kHz are missing
    ht = abs(nom.freq_response([5300.0])[0] / plants["hdd-vcm-ht"].secondary.freq_response([5300.0])[0])
    assert abs(20 * np.log10(ht)) > 6                # the HT case's resonance has moved


def test_track_pitch_and_units(plants):
    p = plants["hdd-vcm"]
    assert isinstance(p, HDDPlant) and p.output_unit == "m" and p.table_unit == "nm" and p.output_scale == 1e9
    assert p.describe()["track_pitch_nm"] == pytest.approx(52.697)
    assert percent_of_track(0.52697e-9, p.track_pitch_m) == pytest.approx(1.0)
    assert p.harmonics_hz == tuple(120.0 * h for h in range(1, 59)) and p.fs / 120.0 == 348


def test_suite_fan_terms_are_the_plant_files_discretisation():
    terms = fan_filters(read_toml(plant_file("hdd-vcm")).table("fan"), FS)
    test = load_suite("hdd").test("rro58-nrro")
    bb = [c for c in test.components if c.type == "broadband" and c.entry == "disturbance"]
    assert len(bb) == len(terms) + 1 and test.components[-1].type == "harmonics"
    for (f, b, a, std), c in zip(terms, bb):
        np.testing.assert_allclose(c.b, b, rtol=1e-12, atol=0)
        np.testing.assert_allclose(c.a, a, rtol=1e-12, atol=0)
        assert c.std == pytest.approx(std, rel=1e-12)
    assert bb[-1].std == pytest.approx(0.79e-9)


def test_fan_vibration_level_matches_the_benchmark():
    # plants.md 2.1 [C]: open-loop sigma of d_p about 2.84 nm (benchmark discretisation); ours 2.76
    test = load_suite("hdd").test("rro58-nrro")
    fan = [c for c in test.components if c.type == "broadband" and c.entry == "disturbance"][:-1]
    only = dataclasses.replace(test, components=tuple(fan))
    p, _ = disturbance(only, FS, seed=3)
    sigma = np.std(p[int(0.5 * FS):]) * 1e9
    assert 2.55 < sigma < 3.0


def test_shaping_filter_dc_gain_and_drive_density():
    b, a, std = rotational_vibration_filter(read_toml(plant_file("hdd-vcm")).table("rotational_vibration"), FS)
    dc = np.sum(b) / np.sum(a)
    assert dc == pytest.approx(3e-10 * (50 / 3) * (2000 / 250) ** 2, rel=1e-6)
    assert std == pytest.approx(math.sqrt(FS / 12 / 1008000.0))
    # a resonance a / (s^2 + 2 zeta w s + w^2): static gain a / w^2
    b, a, _ = shaping_filter(2.0, denominator_second_order=[(1000.0, 0.1)], fs=FS, drive_variance=1.0,
                             drive_rate_hz=FS)
    assert np.sum(b) / np.sum(a) == pytest.approx(2.0 / (2 * math.pi * 1000) ** 2, rel=1e-9)


def test_rotational_vibration_as_plant_noise_at_the_vcm_input():
    spec = read_toml(plant_file("hdd-vcm"))
    data = {**spec.data, "noise": {"kind": "rotational_vibration"}}
    plant = build_hdd(Table(data, "test", ""))
    assert plant.noise_entry == "input" and isinstance(plant.noise, ShapedNoise)
    n = int(1.0 * FS)
    noise = plant.noise.sample(n, 0, "rv")
    y = open_loop(plant, loop_inputs(plant, np.zeros(n), noise))
    sigma_nm = np.std(y[int(0.3 * FS):]) * 1e9
    assert 3.8 < sigma_nm < 4.8          # measured 4.33 nm (3 sigma 13 nm): the 250 Hz RV peak, S = -16 dB there
    with pytest.raises(ConfigError, match="noise_entry.*'input'"):
        build_hdd(Table({**data, "plant": {**spec.data["plant"], "noise_entry": "output"}}, "test", ""))


def test_bad_plant_files_are_one_line_errors():
    spec = read_toml(plant_file("hdd-vcm"))
    bad_mode = {**spec.data, "model": {**spec.data["model"], "modes": [[5300.0, -1.0]]}}
    with pytest.raises(ConfigError, match=r"modes\[0\]': expected \[f_hz, kappa, zeta\]"):
        build_hdd(Table(bad_mode, "test", ""))
    with pytest.raises(ConfigError, match="nominal.kind"):
        build_hdd(Table({**spec.data, "nominal": {"kind": "magic"}}, "test", ""))
    with pytest.raises(UnknownNameError):
        build_hdd(Table({**spec.data, "model": {"inherit": "no-such-plant"}}, "test", ""))
    with pytest.raises(ConfigError, match="notches"):
        build_hdd(Table({**spec.data, "controller": {**spec.data["controller"], "notches": [[30000.0, 0.1, 0.3]]}},
                        "test", ""))
    with pytest.raises(ModelError, match="strictly proper"):
        zoh_tf((np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]])), FS)


def test_suites_load_and_fit_the_plant():
    hdd = load_suite("hdd")
    assert hdd.plant == "hdd-vcm" and [t.test_id for t in hdd.tests] == ["rro58", "rro58-nrro"]
    rro = hdd.test("rro58").components[0]
    assert rro.harmonics == tuple(range(1, 175)) and set(rro.amplitudes) == {0.05e-9} and rro.seeded
    quick = load_suite("hdd_quick")
    scoped = quick.algorithm_defaults["afc-unknown-plant"]
    assert scoped["alpha"] == 4e-4 and scoped["beta"] == 1 - 2e-6 and "alpha" not in quick.algorithm_defaults
    assert quick.test("rro58").compensated_numbers == tuple(range(1, 59))
    for s in (hdd, quick):
        s.validate_for(FS)
        assert s.metrics.harmonic_window_length_s * 120.0 % 2 == 0    # an even number of revolutions


# --------------------------------------------------------------------------- temperature cases as variants
def test_temperature_cases_run_the_hdd_suites():
    from benchmark.runner import resolve_plant
    suite = load_suite("hdd")
    for name in CASES:
        p = resolve_plant(suite, name)
        assert p.name == name and p.variant_of == ("" if name == "hdd-vcm" else "hdd-vcm")
    with pytest.raises(ConfigError, match=r"defined for plant 'hdd-vcm' \(or a plant file with variant_of") as err:
        resolve_plant(suite, "wafer-stage")
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="defined for plant 'gipsa-active-suspension'"):
        resolve_plant(load_suite("level1"), "hdd-vcm-lt")     # a variant of another plant
    spec = read_toml(plant_file("hdd-vcm-lt"))
    own = {**spec.data, "plant": {**spec.data["plant"], "variant_of": "hdd-vcm-lt"}}
    with pytest.raises(ConfigError, match="variant_of.*the plant's own name"):
        build_hdd(Table(own, "test", ""))


def test_rows_of_every_temperature_case_side_by_side(tmp_path):
    from benchmark.runner import run_suite
    for name in ("hdd-vcm", "hdd-vcm-ht"):
        frame = run_suite("hdd_quick", ["baseline"], plant=name, out=tmp_path, progress=None)
    assert list(frame["plant"]) == ["hdd-vcm", "hdd-vcm-ht"] and (frame["error"] == "").all()
    assert (tmp_path / "hdd_quick/runs/baseline/rro58.json").is_file()
    assert (tmp_path / "hdd_quick/runs/baseline/rro58@hdd-vcm-ht.json").is_file()
    # rerun of the variant: its row is reused, the other plant's row stays
    again = run_suite("hdd_quick", ["baseline"], plant="hdd-vcm-ht", out=tmp_path, progress=None)
    assert list(again["plant"]) == ["hdd-vcm", "hdd-vcm-ht"]
    assert list(again["computed_at"]) == list(frame["computed_at"])


# --------------------------------------------------------------------------- rotational vibration at the VCM input
def test_suite_rotational_vibration_is_the_plant_files_filter_at_the_vcm_input():
    b, a, std = rotational_vibration_filter(read_toml(plant_file("hdd-vcm")).table("rotational_vibration"), FS)
    test = load_suite("hdd").test("rro58-nrro")
    rv = [c for c in test.components if c.type == "broadband" and c.entry == "input"]
    assert len(rv) == 1
    np.testing.assert_allclose(rv[0].b, b, rtol=1e-12, atol=0)
    np.testing.assert_allclose(rv[0].a, a, rtol=1e-12, atol=0)
    assert rv[0].std == pytest.approx(std, rel=1e-12)


def test_input_entry_component_goes_to_the_vcm_input(plants):
    from benchmark.runner import _prepare
    from benchmark.scenarios import input_disturbance
    from benchmark.simulate import LoopInputs
    plant = plants["hdd-vcm"]
    full = load_suite("hdd").test("rro58-nrro")
    only = dataclasses.replace(full, components=tuple(c for c in full.components
                                                      if getattr(c, "entry", "") == "input"))
    p, _ = disturbance(only, FS, seed=3)
    assert not np.any(p)                                          # nothing at the head position
    d = input_disturbance(only, FS, seed=3)
    assert input_disturbance(load_suite("hdd").test("rro58"), FS) is None
    data = _prepare(plant, only, 3)
    np.testing.assert_array_equal(data.inputs.d_in, d)
    y = open_loop(plant, LoopInputs(np.zeros(d.size), d))
    np.testing.assert_array_equal(data.y_ol, y)
    sigma_nm = np.std(y[int(0.3 * FS):]) * 1e9
    assert 3.8 < sigma_nm < 4.8        # as the plant-noise path (measured 4.33 nm over 1 s there)
    # the same component draws the same noise in the full test (seed labels are component indices)
    np.testing.assert_array_equal(input_disturbance(full, FS, seed=3), d)


def _rv_suite(fan: bool = False, scale: float = 1.0):
    """0.4 s: RRO (5 harmonics) with the suite's rotational vibration at the VCM input (test rv; with ``fan``
    also its largest fan term at the head, listed after the RRO; broadband levels times ``scale``) and the
    RRO alone (test rro)."""
    from helpers import general_data
    from benchmark.scenarios import Suite
    full = load_suite("hdd").test("rro58-nrro").components
    rv, fan_term = full[-2], full[9]
    assert rv.entry == "input" and fan_term.entry == "disturbance"
    rro = {"type": "harmonics", "fundamental_hz": 120.0, "harmonic_range": [1, 5], "amplitude": 0.05e-9,
           "phases": "seeded"}
    comps = [{"type": "broadband", "entry": "input", "std": scale * rv.std, "b": list(rv.b), "a": list(rv.a)}, rro]
    if fan:
        comps.append({"type": "broadband", "std": scale * fan_term.std, "b": list(fan_term.b),
                      "a": list(fan_term.a)})
    data = general_data(comps, fs_duration=0.4, t_on=0.0, t_off=0.4, test_id="rv", kind="harmonics+broadband",
                        amplitude=None, metrics={"ga_window_s": 0.2, "residual_window_s": 0.2,
                                                 "transient_energy_window_s": 0.2, "harmonic_window_s": 0.2,
                                                 "psd_window_before_off_s": [0.2, 0.0]})
    data["tests"].append({**data["tests"][0], "id": "rro", "kind": "harmonics", "components": [rro]})
    return Suite.from_data(data, origin="x.toml")


def test_input_disturbance_is_stored_beside_the_traces(tmp_path, plants):
    """runs.h5 keeps d_in (the rotational vibration at the VCM input): the stored records replay the open loop
    exactly and the figures still draw."""
    from benchmark.plots import run_figures
    from benchmark.runner import run_suite
    from benchmark.simulate import LoopInputs
    from benchmark.store import find_run
    suite = _rv_suite()
    frame = run_suite(suite, ["baseline"], plant="hdd-vcm", out=tmp_path, progress=None)
    assert (frame["error"] == "").all()
    store, rid = find_run(tmp_path, "rv__baseline")
    rec = store.read(rid)
    d_in = input_disturbance(suite.test("rv"), FS, seed=0)
    np.testing.assert_array_equal(rec.arrays["disturbance_in"], d_in)
    assert np.std(d_in) > 0
    y = open_loop(plants["hdd-vcm"], LoopInputs(rec.arrays["disturbance"], rec.arrays["disturbance_in"]))
    np.testing.assert_array_equal(y, rec.arrays["y_ol"])       # the records are what the loop saw
    # the RRO test: the VCM input gets the plant's input noise, none on hdd-vcm
    assert not np.any(store.read(find_run(tmp_path, "rro__baseline")[1]).arrays["disturbance_in"])
    written, _ = run_figures(rec, tmp_path / "fig", formats=("png",))
    assert written


def test_bad_entry_is_a_one_line_error():
    from helpers import general_data
    from benchmark.scenarios import Suite
    data = general_data([{"type": "broadband", "std": 1.0, "entry": "primary"}])
    with pytest.raises(ConfigError, match=r"entry'.*one of disturbance, input, got 'primary'") as err:
        Suite.from_data(data, origin="x.toml")
    assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- the 174th harmonic at Nyquist
def test_rro_has_174_harmonics_the_last_at_nyquist():
    from helpers import general_suite
    from benchmark.metrics import harmonic_amplitudes
    test = load_suite("hdd").test("rro58")
    assert test.harmonic_numbers == tuple(range(1, 175)) and 174 * 120.0 == FS / 2
    assert test.compensated_numbers == tuple(range(1, 59)) and test.uncompensated_numbers[0] == 59
    load_suite("hdd").validate_for(FS)
    # sampled at Nyquist: a sin(pi k + phase) = a sin(phase) (-1)^k, amplitude a |sin(phase)|
    s = general_suite([{"type": "harmonics", "fundamental_hz": 120.0, "harmonics": [174], "amplitude": 2.0,
                        "phases_deg": [30.0]}], fs_duration=0.1, t_on=0.0, t_off=0.1,
                      metrics={"ga_window_s": 0.05, "residual_window_s": 0.05, "transient_energy_window_s": 0.05,
                               "harmonic_window_s": 0.05, "psd_window_before_off_s": [0.05, 0.0]})
    s.validate_for(FS)
    p, _ = disturbance(s.tests[0], FS)
    np.testing.assert_allclose(p, 2.0 * 0.5 * (-1.0) ** np.arange(p.size), atol=1e-12)
    assert harmonic_amplitudes(p, FS, 120.0, [174], (0.0, 0.05))[0] == pytest.approx(1.0, rel=1e-9)
    with pytest.raises(ConfigError, match="harmonics at or below Nyquist.*harmonic 175 of 120 Hz = 21000 Hz"):
        general_suite([{"type": "harmonics", "fundamental_hz": 120.0, "harmonics": [175]}],
                      fs_duration=0.1, t_on=0.0, t_off=0.1,
                      metrics={"ga_window_s": 0.05, "residual_window_s": 0.05, "transient_energy_window_s": 0.05,
                               "harmonic_window_s": 0.05, "psd_window_before_off_s": [0.05, 0.0]}).validate_for(FS)


def test_nrro_floor_is_the_non_repeatable_part_alone_on_the_same_realisation(plants):
    """The runner's NRRO record: the baseline loop's response to the broadband components (at the VCM input and at
    the head, the latter listed after the RRO) and noise alone, the same draws as in y_ol; its harmonic bins are
    harm_floor_<h>_db exactly, the neighbouring-bin estimate is kept as harm_floor_est_<h>_db."""
    from benchmark.metrics import harmonic_amplitudes, harmonic_bin_floor
    from benchmark.runner import _prepare
    from benchmark.scoring import score_test
    from benchmark.simulate import LoopInputs
    plant = plants["hdd-vcm"]
    suite = _rv_suite(fan=True, scale=0.002)
    test = suite.test("rv")
    data = _prepare(plant, test, 5)
    rro_only = _prepare(plant, dataclasses.replace(test, components=test.harmonic_components), 5)   # same phases
    assert rro_only.y_nrro is not None and not np.any(rro_only.y_nrro)      # no broadband part, no plant noise
    # linearity: RRO response + NRRO response = the open loop, to rounding
    np.testing.assert_allclose(data.y_nrro + rro_only.y_ol, data.y_ol, rtol=0, atol=1e-12 * np.max(np.abs(data.y_ol)))
    hs, window = list(range(1, 6)), (0.2, 0.4)
    y_cl = rro_only.y_ol * 1e-4 + data.y_nrro                                # RRO down 80 dB, NRRO as in the baseline
    row = score_test(test, FS, data.y_ol, y_cl, data.y_noise, metrics=suite.metrics, y_nrro=data.y_nrro)
    ao = harmonic_amplitudes(data.y_ol, FS, 120.0, hs, window)
    exact = 20 * np.log10(ao / harmonic_amplitudes(data.y_nrro, FS, 120.0, hs, window))
    est = 20 * np.log10(ao / harmonic_bin_floor(y_cl, FS, 120.0, hs, window))
    np.testing.assert_allclose([row[f"harm_floor_{h}_db"] for h in hs], exact, rtol=1e-12)
    np.testing.assert_allclose([row[f"harm_floor_est_{h}_db"] for h in hs], est, rtol=1e-12)
    # the closed-loop bin is the NRRO's bin plus 0.01 % of the RRO: on the exact floor (0.05 dB) on every harmonic
    att = np.array([row[f"harm_att_{h}_db"] for h in hs])
    assert np.median(exact) > 15.0                                           # the NRRO floor mostly below the RRO
    assert np.max(np.abs(att - exact)) < 0.05
    assert not np.allclose(exact, est, atol=0.5)                              # the estimate is another number
    # without the record, the floor is the estimate (scoring alone)
    plain = score_test(test, FS, data.y_ol, y_cl, data.y_noise, metrics=suite.metrics)
    assert plain["harm_floor_3_db"] == pytest.approx(row["harm_floor_est_3_db"], rel=1e-12)


def test_nrro_floor_under_the_algorithm_and_the_repeatable_part(tmp_path, plants):
    """harm_floor_alg_<h>_db: what the NRRO leaves in each bin under the algorithm itself (its runs on the
    non-repeatable part alone and on nothing, differenced); harm_rro_att_<h>_db: the closed loop minus that,
    against the open loop's RRO part. Exact for anything affine in the disturbance: the baseline (floor = the
    baseline floor, 0 dB of RRO attenuation) and a replayed feedforward (its RRO attenuation is the replay on the
    RRO alone); an adaptive run's own floor is another number (it reacts to the NRRO in its notch)."""
    from benchmark.algorithms.afc_unknown_plant import AFCUnknownPlant
    from benchmark.metrics import harmonic_amplitudes
    from benchmark.runner import AlgorithmChoice, _prepare, run_suite
    from benchmark.scoring import score_test
    from benchmark.simulate import simulate
    plant = plants["hdd-vcm"]
    suite = _rv_suite(fan=True, scale=0.01)
    test = suite.test("rv")
    hs, window = list(range(1, 6)), suite.metrics.harmonic_window(test.t_off)
    ff = tmp_path / "ff.npz"
    rng = np.random.default_rng(3)
    np.savez(ff, feedforward_hz=120.0 * np.arange(1, 6), feedforward_re=1e-11 * rng.standard_normal(5),
             feedforward_im=1e-11 * rng.standard_normal(5))
    choices = [AlgorithmChoice("baseline"), AlgorithmChoice("afc-unknown-plant", {"feedforward_file": str(ff)}),
               AlgorithmChoice("afc-unknown-plant", {"excitation_rms": 1e-10, "n_harmonics": 5, **_FAST_GAINS})]
    frame = run_suite(suite, choices, plant="hdd-vcm", out=tmp_path / "out", progress=None)
    assert (frame["error"] == "").all()
    rows = {(r["test_id"], r["algorithm_label"]): r for _, r in frame.iterrows()}
    base, replay = rows[("rv", "baseline")], rows[("rv", choices[1].label)]
    adaptive = rows[("rv", choices[2].label)]
    floor = np.array([base[f"harm_floor_{h}_db"] for h in hs])
    for r in (base, replay):
        assert r["nrro_run_error"] == ""
        np.testing.assert_allclose([r[f"harm_floor_alg_{h}_db"] for h in hs], floor, rtol=1e-9)
    np.testing.assert_allclose([base[f"harm_rro_att_{h}_db"] for h in hs], 0.0, atol=1e-9)
    rro_only = _prepare(plant, dataclasses.replace(test, components=test.harmonic_components), 0)
    y = simulate(plant, AFCUnknownPlant(feedforward_file=str(ff)), rro_only.inputs).y
    expected = 20 * np.log10(harmonic_amplitudes(rro_only.y_ol, FS, 120.0, hs, window)
                             / harmonic_amplitudes(y, FS, 120.0, hs, window))
    assert np.ptp(expected) > 1.0                                   # the random phasors do something
    np.testing.assert_allclose([replay[f"harm_rro_att_{h}_db"] for h in hs], expected, rtol=1e-9)
    assert replay["harm_rro_att_min_db"] == pytest.approx(expected.min(), rel=1e-9)
    # the adaptive feedforward moves the NRRO left in its bins; the RRO-only test has no such columns
    own = np.array([adaptive[f"harm_floor_alg_{h}_db"] for h in hs])
    assert np.all(np.isfinite(own)) and np.max(np.abs(own - floor)) > 0.5
    assert not np.isfinite(rows[("rro", "baseline")].get("harm_floor_alg_1_db", math.nan))
    # scoring alone: an algorithm that halves the NRRO and leaves 1e-4 of the RRO
    data = _prepare(plant, test, 0)
    y_cl = rro_only.y_ol * 1e-4 + 0.5 * data.y_nrro
    row = score_test(test, FS, data.y_ol, y_cl, data.y_noise, metrics=suite.metrics, y_nrro=data.y_nrro,
                     y_nrro_cl=0.5 * data.y_nrro)
    np.testing.assert_allclose([row[f"harm_floor_alg_{h}_db"] - row[f"harm_floor_{h}_db"] for h in hs],
                               20 * np.log10(2.0), rtol=1e-9)
    np.testing.assert_allclose([row[f"harm_rro_att_{h}_db"] for h in hs], 80.0, rtol=1e-6)
    assert "harm_n_at_floor" not in row                              # the suite asks for no count
    # an algorithm that doubles the NRRO in the bins: on its own floor, not on the baseline loop's
    counted = dataclasses.replace(suite.metrics, harmonic_floor_count_db=(20.0, 3.0))
    y_cl = rro_only.y_ol * 1e-4 + 2.0 * data.y_nrro
    row = score_test(test, FS, data.y_ol, y_cl, data.y_noise, metrics=counted, y_nrro=data.y_nrro,
                     y_nrro_cl=2.0 * data.y_nrro)
    att = np.array([row[f"harm_att_{h}_db"] for h in hs])
    assert row["harm_n_at_floor"] == 5
    assert row["harm_n_at_floor_baseline"] == int(np.sum(att >= 20.0)) < 5      # 6 dB over the baseline floor


_FAST_GAINS = {"alpha": 4e-3, "beta": 1 - 2e-5}


# --------------------------------------------------------------------------- scoring over the compensated set
def _harmonic_test(n_comp, noise=0.0):
    from helpers import general_suite
    s = general_suite([{"type": "harmonics", "fundamental_hz": 120.0, "harmonic_range": [1, 6], "amplitude": 1.0,
                        "phases_deg": [0, 40, 80, 120, 160, 200]}], fs_duration=3.0, t_on=0.0, t_off=3.0,
                      metrics={"harmonic_window_s": 2.0, "ga_window_s": 1.0, "residual_window_s": 1.0,
                               "transient_energy_window_s": 1.0, "psd_window_before_off_s": [1.0, 0.0]})
    data = s.to_data()
    data["tests"][0]["compensated_harmonics"] = n_comp
    from benchmark.scenarios import Suite
    return Suite.from_data(data, origin="x.toml").tests[0]


def test_scoring_over_the_compensated_harmonics():
    from benchmark.scoring import score_test
    test = _harmonic_test(3)
    assert test.compensated_numbers == (1, 2, 3) and test.uncompensated_numbers == (4, 5, 6)
    k = np.arange(int(3.0 * FS))
    parts = [np.sin(2 * np.pi * 120.0 * h * k / FS + np.deg2rad(40 * (h - 1))) for h in range(1, 7)]
    y_ol = sum(parts)
    gains = [0.01, 0.001, 0.01, 1.5, 1.0, 0.5]
    noise = 1e-4 * np.random.default_rng(0).standard_normal(k.size)
    exc = 2e-3 * np.sin(2 * np.pi * 60.0 * k / FS)                    # a half-harmonic line
    y_cl = sum(g * x for g, x in zip(gains, parts)) + noise + exc
    row = score_test(test, FS, y_ol, y_cl, np.zeros_like(y_ol))
    assert row["harm_n_compensated"] == 3
    assert row["harm_att_1_db"] == pytest.approx(40.0, abs=0.3) and row["harm_att_2_db"] > 55
    assert row["harm_att_min_db"] == pytest.approx(min(row["harm_att_1_db"], row["harm_att_3_db"]))
    assert row["harm_amp_max_db"] == pytest.approx(20 * np.log10(1.5), abs=1e-4) and row["harm_amp_max_h"] == 4
    assert "harm_att_4_db" not in row
    # the floor: white noise of std s leaves 2 s / sqrt(M) in a bin of M samples (M = 2 s of samples)
    floor = 2e-4 / np.sqrt(2.0 * FS)
    assert 20 * np.log10(1.0 / floor) == pytest.approx(row["harm_floor_1_db"], abs=1.0)
    # the excitation line, apart from the harmonics
    assert row["halfharm_rms_cl"] == pytest.approx(2e-3 / np.sqrt(2), rel=0.02) and row["halfharm_rms_ol"] < 1e-12
    assert row["harm_conv_s"] == pytest.approx(0.25, abs=1e-9)      # settled from the first window
    # all compensated when the test does not say
    assert score_test(_harmonic_test(0), FS, y_ol, y_cl, np.zeros_like(y_ol))["harm_n_compensated"] == 6


def test_harmonic_convergence_time_of_a_step():
    from benchmark.metrics import harmonic_convergence_time
    k = np.arange(int(3.0 * FS))
    y_ol = np.sin(2 * np.pi * 120.0 * k / FS) + np.sin(2 * np.pi * 240.0 * k / FS)
    y_cl = np.where(k < 1.0 * FS, 1.0, 0.01) * y_ol
    t = harmonic_convergence_time(y_ol, y_cl, FS, 120.0, [1, 2], 0.0, 3.0, 0.25)
    assert t == pytest.approx(1.25, abs=1e-9)        # the first window after the step ends at 1.25 s


def test_interline_amplification_leaves_the_lines_out():
    from benchmark.metrics import interline_amplification_db
    rng = np.random.default_rng(4)
    k = np.arange(int(2.0 * FS))
    noise = rng.standard_normal(k.size)
    y_ol = noise + np.sin(2 * np.pi * 120.0 * k / FS)
    exc = 50.0 * np.sin(2 * np.pi * 180.0 * k / FS)            # a strong half-harmonic line: not counted
    # the closed loop doubles the broadband part in 1-2 kHz (+6 dB) and keeps it elsewhere
    spec = np.fft.rfft(noise)
    f = np.fft.rfftfreq(k.size, 1 / FS)
    spec[(f > 1000.0) & (f < 2000.0)] *= 2.0
    y_cl = np.fft.irfft(spec, k.size) + exc
    db, hz = interline_amplification_db(y_ol, y_cl, FS, 120.0, (0.0, 2.0))
    assert db == pytest.approx(20 * np.log10(2.0), abs=0.05) and 1000.0 < hz < 2000.0
    with pytest.raises(ValueError, match="even number of periods"):
        interline_amplification_db(y_ol, y_cl, FS, 120.0, (0.0, 239 / 120.0))
