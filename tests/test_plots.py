"""Figures from stored runs: the numbers they draw are the stored / scored ones, nothing is simulated."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark import metrics
from benchmark.registry import load_plant
from benchmark.runner import run_suite
from benchmark.scenarios import Suite
from benchmark.store import TraceStore, run_id

from helpers import short_suite

REPO = Path(__file__).resolve().parents[1]


def figure_suite() -> Suite:
    """The short suite (one test of each kind) plus a general test with a harmonic set of 20 Hz."""
    data = short_suite(name="figs").to_data()
    data = dict(data, tests=[{"id": "harm", "t_on": 1.0, "t_off": 7.0, "components": [
        {"type": "harmonics", "fundamental_hz": 20.0, "harmonic_range": [3, 4], "amplitude": 0.05}]}])
    return Suite.from_data(data, origin="tests/test_plots.py")


def stored_figure_suite(tmp_path_factory) -> Path:
    """``<session tmp>/figs-results``: the figure suite run once per session (shared with test_report)."""
    out = tmp_path_factory.getbasetemp() / "figs-results"
    if not (out / "figs" / "summary.csv").is_file():
        frame = run_suite(figure_suite(), ["baseline", "anbdo-multiq"], plant=load_plant(), out=out, progress=None)
        assert (frame["error"] == "").all()
    return out


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    return stored_figure_suite(tmp_path_factory) / "figs", load_plant()


def _rec(stored, test, alg):
    folder, plant = stored
    return TraceStore(folder).read(run_id(plant.name, "figs", test, alg, 0))


def test_nothing_is_simulated(stored, monkeypatch):
    import benchmark.runner
    import benchmark.simulate
    from benchmark.plots import FIGURES, run_figures

    def forbidden(*a, **k):
        raise AssertionError("a figure ran a simulation")

    monkeypatch.setattr(benchmark.simulate, "simulate", forbidden)
    monkeypatch.setattr(benchmark.runner, "simulate", forbidden)
    written, skipped = run_figures(_rec(stored, "step-70", "anbdo-multiq"), stored[0] / "f", formats=("png",))
    assert sorted(p.stem for p in written) == sorted(set(FIGURES) - {"harmonics", "feedforward"})
    assert set(skipped) == {"harmonics", "feedforward"} and "has no harmonic set" in skipped["harmonics"]


def test_residual_draws_the_stored_traces(stored):
    from benchmark.plots import fig_residual

    rec = _rec(stored, "change-A", "anbdo-multiq")
    ax = fig_residual(rec).axes[0]
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), rec.arrays["y_ol"])
    np.testing.assert_array_equal(ax.lines[1].get_ydata(), rec.arrays["y"])
    assert [line.get_label() for line in ax.lines[:2]] == ["open loop", "closed loop"]


def test_spectrum_marks_the_scored_da_and_ma(stored):
    from benchmark.plots import fig_spectrum

    rec = _rec(stored, "step-70", "anbdo-multiq")
    ax = fig_spectrum(rec).axes[0]
    f, p_ol, p_cl = (np.asarray(v) for v in (ax.lines[0].get_xdata(), ax.lines[0].get_ydata(),
                                              ax.lines[1].get_ydata()))
    i0, i1 = 3 * 800, 6 * 800          # [t_off - 4, t_off - 1) = [3, 6) s
    np.testing.assert_allclose(p_ol, metrics.psd_db(rec.arrays["y_ol"][i0:i1], 800.0, 512)[1])
    labels = [t.get_text().strip() for t in ax.texts if t.get_text().strip()]
    assert labels == [f"DA1 {rec.row['da_1_db']:.1f} dB"]
    k = int(np.argmin(np.abs(f - 70.0)))
    sel = np.abs(f - 70.0) < 2.0
    peak = np.flatnonzero(sel)[np.argmax(p_ol[sel])]
    assert p_ol[peak] - p_cl[peak] == pytest.approx(rec.row["da_1_db"], abs=1e-9) and abs(peak - k) <= 1
    ma = ax.lines[2]
    assert ma.get_xdata()[0] == pytest.approx(rec.row["ma_hz"]) and f"MA {rec.row['ma_db']:.2f} dB" in ma.get_label()


def test_q_filter_and_sensitivity_rebuilt_from_stored_parameters(stored):
    from benchmark.plots import _final_q, fig_qfilter, fig_sensitivity, q_responses, sensitivity_responses

    rec = _rec(stored, "step-70", "anbdo-multiq")
    w, alpha, m, q0, design = _final_q(rec)
    tone = float(w[0] * 800.0 / (2 * np.pi))
    assert design == "multi" and m == 2 and abs(tone - 70.0) < 0.2   # adapted while the tone was on
    q, s, _ = q_responses(rec, np.array([tone, 30.0, 200.0]))
    assert abs(s[0]) < 1e-9                        # 1 - z^-m Q vanishes at the identified tone
    assert abs(q[0] * np.exp(-2j * np.pi * tone / 800.0 * m)) == pytest.approx(1.0, abs=1e-9)
    assert 0.8 < abs(s[1]) < 1.2 and 0.8 < abs(s[2]) < 1.2   # ~1 away from it
    f, s0, s1 = sensitivity_responses(rec)
    np.testing.assert_allclose(np.abs(s0), 1.0)   # C = 0 on the active suspension: S = 1 without
    k = int(np.argmin(np.abs(f - tone)))
    assert 20 * np.log10(np.abs(s1[k])) < -20 and 20 * np.log10(np.abs(s1[(f > 150)])).max() < 3
    assert len(fig_qfilter(rec).axes) == 3 and len(fig_sensitivity(rec).axes[0].lines) >= 2


def test_estimated_frequencies_follow_the_steps(stored):
    from benchmark.plots import fig_frequencies

    rec = _rec(stored, "change-A", "anbdo-multiq")
    ax = fig_frequencies(rec).axes[0]
    t, est = ax.lines[0].get_xdata(), ax.lines[0].get_ydata()
    true = ax.lines[1].get_ydata()
    for when, f_true in ((2.4, 60.0), (3.9, 65.0), (5.4, 60.0), (6.9, 55.0)):   # end of each 1.5 s segment
        j = int(np.argmin(np.abs(t - when)))
        assert true[j] == pytest.approx(f_true) and abs(est[j] - f_true) < 1.0, (when, est[j])


def test_harmonic_spectrum_and_feedforward(stored):
    from benchmark.plots import fig_feedforward, fig_harmonics

    base, obs = _rec(stored, "harm", "baseline"), _rec(stored, "harm", "anbdo-multiq")
    ax = fig_harmonics(base).axes[0]
    before, after = ax.lines[0].get_ydata(), ax.lines[1].get_ydata()
    np.testing.assert_allclose(ax.lines[0].get_xdata(), [60.0, 80.0])
    np.testing.assert_allclose(before, metrics.harmonic_amplitudes(base.arrays["y_ol"], 800.0, 20.0, [3, 4], (4.0, 7.0)))
    np.testing.assert_allclose(after, before)     # the baseline changes nothing
    assert (before > 1e-3).all()
    ff = fig_feedforward(obs).axes[0].lines[0]
    assert ff.get_ydata().size == 40              # one period of 20 Hz at 800 Hz
    np.testing.assert_array_equal(ff.get_ydata(), obs.arrays["a"][5600 - 40:5600])


def test_sigma3_before_and_after(stored):
    from benchmark.plots import fig_sigma3

    recs = [_rec(stored, "harm", a) for a in ("baseline", "anbdo-multiq")]
    ax = fig_sigma3(recs).axes[0]
    bars = [p.get_height() for p in ax.patches]
    assert bars[:2] == pytest.approx([r.row["sigma3_ol"] for r in recs])
    assert bars[2:4] == pytest.approx([r.row["sigma3_cl"] for r in recs])
    assert bars[0] == pytest.approx(metrics.window_three_sigma(recs[0].arrays["y_ol"], 800.0, 1.0, 7.0), rel=1e-9)


def test_unavailable_figures_say_why(stored):
    from benchmark.plots import PlotUnavailable, fig_frequencies, fig_qfilter

    rec = _rec(stored, "step-70", "baseline")
    with pytest.raises(PlotUnavailable, match="algorithm baseline has no Q filter"):
        fig_qfilter(rec)
    with pytest.raises(PlotUnavailable, match="algorithm baseline logs no frequency estimates"):
        fig_frequencies(rec)


def test_cli_plot_writes_png_and_svg(stored, tmp_path):
    folder, _ = stored
    r = subprocess.run([sys.executable, "-m", "benchmark", "plot", "figs__step-70__anbdo-multiq", "--results",
                        str(folder.parent), "--out", str(tmp_path), "--figure", "spectrum", "--figure", "qfilter"],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["qfilter.png", "qfilter.svg", "spectrum.png", "spectrum.svg"]
    assert (tmp_path / "spectrum.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in (tmp_path / "qfilter.svg").read_text()[:2000]
    bad = subprocess.run([sys.executable, "-m", "benchmark", "plot", "figs__step-70", "--results", str(folder.parent),
                          "--figure", "nope"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("error: unknown figure 'nope'; known: feedforward, frequencies, harmonics")
