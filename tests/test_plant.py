"""The GIPSA plant: own model against the published characteristics and the official files."""
import numpy as np
import pytest

from benchmark.config import read_toml
from benchmark.errors import ConfigError, ModelError
from benchmark.plants.gipsa import build_gipsa
from benchmark.registry import load_plant
from benchmark.config import data_dir

SPEC = data_dir("plants") / "gipsa_active_suspension.toml"
# Published |G| and |W| over the disturbance band (plants.md section 1.5, computed there
# from the official files): characteristics, not coefficients.
BAND_F = np.array([50, 55, 60, 65, 70, 75, 80, 85, 90, 95.0])
G_DB = np.array([-4.02, -6.93, -7.91, -8.45, -8.81, -9.09, -9.35, -9.71, -10.46, -13.14])
W_DB = np.array([-18.10, -18.02, -17.98, -17.94, -17.89, -17.83, -17.82, -18.00, -18.83, -22.45])


@pytest.fixture(scope="module")
def own():
    return build_gipsa(read_toml(SPEC), None, own_model=True)


def test_own_model_structure(own):
    g = own.secondary
    assert own.fs == 800.0 and own.dt == 1 / 800
    assert g.delay == 1 and g.is_stable and own.primary.is_stable
    assert own.model_source == "own" and own.noise_source.startswith("generated")
    # double zero at z = 1: DC gain zero
    assert abs(g.freq_response([0.0])[0]) < 1e-12
    # lightly damped antiresonances: deep dips at 45.6 and 98.5 Hz, resonances at 47.4, 101.9, 122.8 Hz
    f = np.linspace(40, 130, 9001)
    mag = 20 * np.log10(np.abs(g.freq_response(f)))
    dip = lambda lo, hi: f[(f >= lo) & (f <= hi)][np.argmin(mag[(f >= lo) & (f <= hi)])]
    peak = lambda lo, hi: f[(f >= lo) & (f <= hi)][np.argmax(mag[(f >= lo) & (f <= hi)])]
    assert abs(dip(44, 46.5) - 45.6) < 0.3 and abs(dip(97, 99.5) - 98.5) < 0.3
    assert abs(peak(46.5, 49) - 47.4) < 0.5 and abs(peak(120, 125) - 121.5) < 2.0
    # non-minimum-phase zeros: G has zeros outside the unit circle
    zeros = np.concatenate([np.roots(r[:3]) for r in g.sos if np.any(r[1:3])])
    assert np.sum(np.abs(zeros) > 1.0) >= 4


def test_own_model_band_gain(own):
    g = 20 * np.log10(np.abs(own.secondary.freq_response(BAND_F)))
    w = 20 * np.log10(np.abs(own.primary.freq_response(BAND_F)))
    np.testing.assert_allclose(g, G_DB, atol=0.1)
    np.testing.assert_allclose(w, W_DB, atol=0.1)


def test_own_noise(own):
    n = own.noise.sample(80000, 7, "t")
    assert abs(np.std(n) - 1.245e-3) < 0.02 * 1.245e-3
    r1 = np.corrcoef(n[1:], n[:-1])[0, 1]
    assert 0.14 < r1 < 0.20
    np.testing.assert_array_equal(n, own.noise.sample(80000, 7, "t"))
    assert not np.array_equal(n, own.noise.sample(80000, 8, "t"))


@pytest.mark.official
def test_official_against_own_model(gipsa_dir, own):
    off = build_gipsa(read_toml(SPEC), gipsa_dir)
    assert off.model_source.startswith("official:") and off.noise_source == "official:bruitbench"
    f = np.linspace(40, 110, 1401)
    for path in ("secondary", "primary"):
        a = np.abs(getattr(own, path).freq_response(f))
        b = np.abs(getattr(off, path).freq_response(f))
        diff = 20 * np.log10(a / b)
        i = int(np.argmax(np.abs(diff)))
        print(f"\n{path}: largest |own - official| over 40-110 Hz = {abs(diff[i]):.3f} dB at {f[i]:.2f} Hz")
        assert abs(diff[i]) < 1.0
    n = off.noise.sample(24000, 0, "x")
    assert abs(np.std(off.noise.record) - 1.245e-3) < 1e-5
    np.testing.assert_array_equal(n, off.noise.sample(24000, 99, "y"))  # the record, whatever the seed


@pytest.mark.official
def test_official_published_band_gain(gipsa_dir):
    off = build_gipsa(read_toml(SPEC), gipsa_dir)
    np.testing.assert_allclose(20 * np.log10(np.abs(off.secondary.freq_response(BAND_F))), G_DB, atol=0.01)
    np.testing.assert_allclose(20 * np.log10(np.abs(off.primary.freq_response(BAND_F))), W_DB, atol=0.01)


def test_registry_default_plant_uses_env(monkeypatch, tmp_path):
    monkeypatch.delenv("ARB_GIPSA_DIR", raising=False)
    assert load_plant().model_source == "own"
    monkeypatch.setenv("ARB_GIPSA_DIR", str(tmp_path))
    with pytest.raises(ConfigError, match="model_sec.mat"):
        load_plant()


@pytest.mark.official
def test_own_paths_plant(gipsa_dir):
    from benchmark.runner import own_paths_plant

    plant = own_paths_plant("gipsa-active-suspension", str(gipsa_dir))
    own = load_plant(own_model=True)
    off = load_plant(data_dir_=str(gipsa_dir))
    assert plant.model_source == "own" and plant.noise_source == "official:bruitbench"
    np.testing.assert_array_equal(plant.secondary.b, own.secondary.b)
    np.testing.assert_array_equal(plant.primary.a, own.primary.a)
    np.testing.assert_array_equal(plant.noise.sample(8000, 3, "t"), off.noise.sample(8000, 3, "t"))


def test_own_paths_needs_official_files(monkeypatch):
    from benchmark.runner import own_paths_plant

    monkeypatch.delenv("ARB_GIPSA_DIR", raising=False)
    with pytest.raises(ConfigError, match="own_paths.*official model files"):
        own_paths_plant("gipsa-active-suspension")
    with pytest.raises(ConfigError, match="own_paths"):
        own_paths_plant("wafer-stage")   # no official files, no own model distinct from them


@pytest.mark.official
def test_own_paths_run_matches_official_model(gipsa_dir, tmp_path):
    """The own model of G and W, driven by the official noise record, gives the official model's
    benchmark numbers (measured over levels 1-3: within 0.08 dB on every dB metric), so what
    separates the own model's figures from the official ones is the noise (issue 14)."""
    from benchmark.runner import RunConfig, own_paths_plant, run_suite

    tests = ["step-55", "step-90", "change-B"]
    config = RunConfig(save_traces=False)
    off = run_suite("level1", ["anbdo-multiq"], plant_data=str(gipsa_dir), out=tmp_path / "off", tests=tests,
                    config=config, progress=None).set_index("test_id")
    own = run_suite("level1", ["anbdo-multiq"], plant=own_paths_plant("gipsa-active-suspension", str(gipsa_dir)),
                    out=tmp_path / "own", tests=tests, config=config, progress=None).set_index("test_id")
    assert set(own["noise_source"]) == {"official:bruitbench"} and set(own["plant_model"]) == {"own"}
    for column in ("ga_db", "da_min_exact_db", "ma_exact_db"):
        diff = (own[column] - off.loc[own.index, column]).abs()
        assert diff.max() < 0.1, (column, diff.to_dict())
    assert off.loc["step-90", "da_min_exact_db"] > 40.0   # a real run, not two empty tables
