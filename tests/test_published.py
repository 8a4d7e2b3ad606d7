"""Transcription of Chen & Tomizuka (2013) Tables I-VII and the published comparison."""
from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from benchmark.errors import ConfigError, UnknownNameError
from benchmark.published import (DEFAULT_PATH, load_published, published_comparison,
                                 write_published)

SEED = Path(__file__).resolve().parents[2] / "shared" / "seeds" / \
    "chen-tomizuka-2013-smi-active-suspension-benchmark.md"

# (simulation, experiment) rows as printed in the seed
ROW_COUNTS = {"I": (12, 12), "II": (9, 10), "III": (3, 3), "IV": (6, 6), "V": (6, 10),
              "VI": (4, 4), "VII": (8, 8)}


@pytest.fixture(scope="module")
def pub() -> dict:
    return load_published()


def _row(rows, **where):
    found = [r for r in rows if all(r.get(k) == v for k, v in where.items())]
    assert len(found) == 1, (where, found)
    return found[0]


# ---------------------------------------------------------------------------
# the data file

def test_source_and_units(pub):
    cite = pub["source"]["citation"]
    assert cite.startswith("X. Chen and M. Tomizuka, \"Selective Model Inversion and Adaptive Disturbance")
    assert "European Journal of Control 19(4):300-312, 2013" in cite
    t = pub["tables"]
    assert t["I"]["units"] == {"e2_1": "x1e-3 V^2", "max_e": "x1e-3 V"}
    assert t["II"]["units"]["e2_2"] == "x1e-3 V^2" and t["II"]["units"]["max_e"] == "x1e-3 V"
    assert t["III"]["units"] == {"max_e": "x1e-3 V", "ms": "x1e-6 V^2"}
    assert {t[n]["suite"] for n in ("I", "II")} == {"level1"}
    assert {t[n]["suite"] for n in ("IV", "V")} == {"level2"}
    assert {t[n]["suite"] for n in ("VI", "VII")} == {"level3"}


@pytest.mark.parametrize("name", sorted(ROW_COUNTS))
def test_row_counts(pub, name):
    table = pub["tables"][name]
    assert (len(table["simulation"]), len(table["experiment"])) == ROW_COUNTS[name]


def test_table_ii_has_no_simulated_95_hz(pub):
    t = pub["tables"]["II"]
    assert [r["freq"] for r in t["simulation"]] == [str(f) for f in range(50, 95, 5)]
    assert t["experiment"][-1]["freq"] == "95"
    assert "95 Hz" in t["note"]


def test_spot_values(pub):
    t = pub["tables"]
    r = _row(t["II"]["simulation"], freq="75")
    assert (r["ga_db"], r["da_db"], r["max_amp_db"], r["max_amp_hz"]) == (34.77, [54.76], 2.96, 67.19)
    assert (r["e2_1"], r["e2_2"], r["max_e"], r["t_ratio"]) == (8.46, 3.73, 19.27, 1.0511)
    assert _row(t["II"]["experiment"], freq="95")["max_amp_hz"] == 0.10
    assert _row(t["VI"]["simulation"], freq="60,75,90")["da_db"] == [45.57, 47.12, 40.29]
    assert _row(t["VI"]["experiment"], freq="65,80,95")["da_db"] == [43.70, 37.90, 33.14]
    assert _row(t["IV"]["simulation"], freq="50,70")["da_db"] == [43.87, 49.81]
    assert _row(t["IV"]["experiment"], freq="60,80")["da_db"] == [41.91, 39.05]
    l2 = _row(t["III"]["simulation"], level=2)
    assert (l2["max_e_up"], l2["max_e_down"], l2["ms_up"], l2["ms_down"]) == (34.4, 96.5, 87.5, 407)
    assert _row(t["III"]["experiment"], level=3)["ms_down"] == 111
    first = t["I"]["simulation"][0]
    assert (first["sequence"], first["freq"], first["e2_1"], first["max_e"]) == ("Seq. 1", "60→70", 20.78, 22.10)
    assert _row(t["I"]["experiment"], sequence="Seq. 3", freq="85→95")["e2_1"] == 135.00
    assert (t["V"]["simulation"][0]["e2_1"], t["V"]["simulation"][0]["max_e"]) == (52.60, 34.30)
    last = t["VII"]["experiment"][-1]
    assert (last["freq"], last["e2_1"], last["max_e"]) == ("[55,70,85]→[60,75,90]", 133.57, 59.30)


def test_typos_kept_with_notes(pub):
    vii = pub["tables"]["VII"]
    for part in ("simulation", "experiment"):
        rows = vii[part]
        assert rows[1]["freq"] == "[60,75,90]→[50,70,85]" and "note" in rows[1]
        assert rows[6]["freq"] == "[60,75,90]→[55,70,95]" and "note" in rows[6]
        assert rows[1]["freq_evident"] == rows[6]["freq_evident"] == "[60,75,90]→[55,70,85]"
    v = pub["tables"]["V"]["experiment"]
    assert [(r["freq"], r["e2_1"], r["max_e"]) for r in v[:2]] == \
        [("[70,90]→[65,85]", 55.10, 33.90), ("[65,85]→[70,90]", 45.60, 31.80)]
    assert all(r["sequence"] == "Seq. 1" and r["evident_section"] == "simulation" and "note" in r
               for r in v[:2])


def _chains(rows):
    """Evident transitions per sequence as tuples of frequency groups."""
    out: dict[str, list[tuple[str, str]]] = {}
    for r in rows:
        a, b = r.get("freq_evident", r["freq"]).replace("[", "").replace("]", "").split("→")
        out.setdefault(r.get("evident_sequence", r["sequence"]), []).append((a, b))
    return out


@pytest.mark.parametrize("name,suite", [("I", "level1"), ("V", "level2"), ("VII", "level3")])
def test_step_sequences_match_project_series(pub, name, suite):
    """With the evident readings every sequence chains and equals the suite's series."""
    from benchmark.scenarios import load_suite

    table = pub["tables"][name]
    spec = load_suite(suite)
    sim = table["simulation"] + [r for r in table["experiment"] if r.get("evident_section") == "simulation"]
    exp = [r for r in table["experiment"] if r.get("evident_section", "experiment") == "experiment"]
    for rows in (sim, exp):
        chains = _chains(rows)
        assert len(chains) == len([t for t in spec.tests if t.kind == "step_change"])
        for k, (seq, steps) in enumerate(sorted(chains.items())):
            assert all(x[1] == y[0] for x, y in zip(steps, steps[1:])), (seq, steps)
            test = spec.test(f"change-{'ABC'[k]}")
            assert [f"{a}->{b}" for a, b in steps] == [lab for _, lab in test.transitions()]


@pytest.mark.skipif(not SEED.is_file(), reason="seed paper not present")
def test_numbers_match_seed_text(pub):
    """Every table row of the seed gives, in order, the numbers of the TOML row (as printed)."""
    lines = SEED.read_text(encoding="utf-8").splitlines()
    raw = DEFAULT_PATH.read_text(encoding="utf-8")
    label = re.compile(r"\s*(Simulation|Experiment|Sim\.|Exp\.|Seq\. \d|Level \d)?\s*")
    number = re.compile(r"\d+(?:\.\d+)?")
    for name, table in pub["tables"].items():
        start = next(i for i, line in enumerate(lines) if line.startswith(f"Table {name}:"))
        seed_rows = []
        for line in lines[start + 1:]:
            if not line.strip():
                if seed_rows:
                    break
                continue
            cells = [c for c in line.split("\t") if not label.fullmatch(c)]
            if "times" in line or not any(number.search(c) for c in cells):
                continue
            seed_rows.append(number.findall("\t".join(cells)))
        rows = table["simulation"] + table["experiment"]
        assert len(seed_rows) == len(rows), name
        for printed, row in zip(seed_rows, rows):
            values = list(number.findall(row.get("freq", "")))
            for key in ("ga_db", "da_db", "max_amp_db", "max_amp_hz", "e2_1", "e2_2", "max_e", "t_ratio",
                        "max_e_up", "max_e_down", "ms_up", "ms_down"):
                if key in row:
                    v = row[key]
                    values += [str(x) for x in (v if isinstance(v, list) else [v])]
            assert [float(x) for x in printed] == [float(x) for x in values], (name, printed)
            for tok, key in zip(printed[len(number.findall(row.get("freq", ""))):],
                                [k for k in ("ga_db", "da_db", "max_amp_db", "max_amp_hz", "e2_1", "e2_2",
                                             "max_e", "t_ratio") if k in row
                                 for _ in range(len(row[k]) if isinstance(row[k], list) else 1)]):
                assert len(tok.partition(".")[2]) == table["decimals"][key], (name, tok, key)
                assert tok in raw


def test_load_errors(tmp_path):
    with pytest.raises(ConfigError):
        load_published(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[source]\ncitation = 'x'\n[tables.I]\nsimulation = []\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="tables.I.experiment"):
        load_published(bad)


# ---------------------------------------------------------------------------
# the comparison

def _frame(rows: list[dict]) -> pd.DataFrame:
    base = {"algorithm": "anbdo-multiq", "algorithm_label": "anbdo-multiq", "error": ""}
    return pd.DataFrame([{**base, **r} for r in rows])


def _cells(text: str, first: str, after: str | None = None) -> list[str]:
    """Cells of the first table line whose first cell is ``first`` (after heading ``after``)."""
    if after is not None:
        text = text[text.index(after):]
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if cells[0] == first:
                return cells
    raise AssertionError(f"no row {first!r}")


def _metric(cells: list[str], header: list[str], label: str) -> list[str]:
    i = header.index(f"{label} pub")
    return cells[i:i + 3]


LEVEL1 = [
    {"suite": "level1", "test_id": "step-75", "test_kind": "simple_step", "tones_hz": "75", "ga_db": 35.00,
     "da_1_db": 54.00, "da_min_db": 54.00, "ma_db": 3.00, "ma_hz": 67.19, "e2_transient": 0.009,
     "e2_residual": 0.00373, "max_abs_e": 0.020, "t_ratio": 1.0611},
    {"suite": "level1", "test_id": "step-60", "test_kind": "simple_step", "tones_hz": "60",
     "ga_db": float("nan"), "error": "DivergenceError: residual left its bound"},
    {"suite": "level1", "test_id": "step-95", "test_kind": "simple_step", "tones_hz": "95", "ga_db": 30.0},
    {"suite": "level1", "test_id": "change-A", "test_kind": "step_change", "tones_hz": "60",
     "step1_hz": "60->70", "e2_step1": 0.02178, "max_abs_step1": 0.0221,
     "step2_hz": "70->60", "e2_step2": 0.01021, "max_abs_step2": 0.0198,
     "step3_hz": "60->50", "e2_step3": float("nan"), "max_abs_step3": 0.0194,
     "step4_hz": "50->60", "e2_step4": 0.01039, "max_abs_step4": 0.02098},
    {"suite": "level1", "test_id": "chirp-50to95", "test_kind": "chirp", "tones_hz": "50-95",
     "ms_up": 4.00e-6, "ms_down": 2.91e-6, "max_abs_up": 0.0090, "max_abs_down": 0.0050},
    {"suite": "level2", "test_id": "step-75-95", "test_kind": "simple_step", "tones_hz": "75;95", "ga_db": 1.0},
    {"suite": "level1", "test_id": "step-75", "test_kind": "simple_step", "tones_hz": "75", "ga_db": 99.0,
     "algorithm": "other", "algorithm_label": "other"},
]


def test_simple_step_differences():
    text = published_comparison(_frame(LEVEL1), "level1")
    header = _cells(text, "freq. (Hz)", "Table II")
    row = _cells(text, "75", "Table II")
    assert row[1] == "step-75"
    assert _metric(row, header, "GA") == ["34.77", "35.00", "+0.23"]
    assert _metric(row, header, "DA") == ["54.76", "54.00", "-0.76"]
    assert _metric(row, header, "@") == ["67.19", "67.19", "+0.00"]
    assert _metric(row, header, "‖e‖² (1)") == ["8.46", "9.00", "+0.54"]
    assert _metric(row, header, "‖e‖² (2)") == ["3.73", "3.73", "+0.00"]
    assert _metric(row, header, "max e") == ["19.27", "20.00", "+0.73"]
    assert _metric(row, header, "T ratio") == ["1.0511", "1.0611", "+0.0100"]
    assert "Published: X. Chen and M. Tomizuka" in text


def test_missing_and_failed_rows_print_dash():
    text = published_comparison(_frame(LEVEL1), "level1")
    header = _cells(text, "freq. (Hz)", "Table II")
    for freq in ("50", "60"):
        row = _cells(text, freq, "Table II")
        assert row[1] == "-"
        assert _metric(row, header, "GA")[1:] == ["-", "-"]
    assert "60 Hz: step-60 failed: DivergenceError" in text
    assert "50 Hz: no measured row for simple step 50 Hz" in text
    assert "no published simulation row: step-95" in text
    # Table I: a NaN metric is '-', the other metric of the step still compares
    header = _cells(text, "seq.", "Table I:")
    row = _cells(text, "Seq. 1", "Table I:")
    assert row[1] == "60→70" and row[2] == "change-A step 1"
    assert _metric(row, header, "‖e‖² (1)") == ["20.78", "21.78", "+1.00"]
    lines = [ln for ln in text[text.index("Table I:"):].splitlines() if ln.startswith("| Seq. 1 | 60→50")]
    cells = [c.strip() for c in lines[0].strip("|").split("|")]
    assert _metric(cells, header, "‖e‖² (1)") == ["15.51", "-", "-"]
    assert _metric(cells, header, "max e") == ["19.40", "19.40", "+0.00"]
    assert "change-A step 3 lacks a metric value" in text
    seq2 = [ln for ln in text.splitlines() if ln.startswith("| Seq. 2 | 75→85")]
    assert seq2 and seq2[0].count("| - |") >= 3
    assert "Seq. 2 75→85: no measured row for test change-B" in text


def test_chirp_row_and_units():
    text = published_comparison(_frame(LEVEL1), "level1")
    header = _cells(text, "level", "Table III")
    row = _cells(text, "Level 1", "Table III")
    assert row[1] == "chirp-50to95"
    assert _metric(row, header, "max e up") == ["8.8", "9.0", "+0.2"]
    assert _metric(row, header, "max e down") == ["5.3", "5.0", "-0.3"]
    assert _metric(row, header, "E(e²) up") == ["3.83", "4.00", "+0.17"]
    assert _metric(row, header, "E(e²) down") == ["2.91", "2.91", "+0.00"]


def test_level2_group_labels_and_evident_rows():
    rows = [{"suite": "level2", "test_id": "change-B", "test_kind": "step_change", "tones_hz": "70;90",
             "step1_hz": "70,90->75,95", "e2_step1": 0.0635, "max_abs_step1": 0.029,
             "step2_hz": "75,95->70,90", "e2_step2": 0.0536, "max_abs_step2": 0.0364,
             "step3_hz": "70,90->65,85", "e2_step3": 0.0561, "max_abs_step3": 0.0339,
             "step4_hz": "65,85->70,90", "e2_step4": 0.0456, "max_abs_step4": 0.0318},
            {"suite": "level2", "test_id": "chirp-50to75-70to95", "test_kind": "chirp", "ms_up": 88.5e-6,
             "ms_down": 400e-6, "max_abs_up": 0.0344, "max_abs_down": 0.0965}]
    text = published_comparison(_frame(rows), "level2")
    header = _cells(text, "seq.", "Table V")
    line = next(ln for ln in text.splitlines() if ln.startswith("| Seq. 2 | [70,90]→[75,95]"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2] == "change-B step 1"
    assert _metric(cells, header, "‖e‖² (1)") == ["62.50", "63.50", "+1.00"]
    line = next(ln for ln in text.splitlines() if ln.startswith("| Seq. 2 | [70,90]→[65,85] †"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2] == "change-B step 3"
    assert _metric(cells, header, "‖e‖² (1)") == ["55.10", "56.10", "+1.00"]
    row = _cells(text, "Level 2", "Table III")
    header = _cells(text, "level", "Table III")
    assert _metric(row, header, "max e up") == ["34.4", "34.4", "+0.0"]
    assert _metric(row, header, "max e down") == ["96.5", "96.5", "+0.0"]
    assert _metric(row, header, "E(e²) down") == ["407", "400", "-7"]
    assert "Seq. 1 [55,75]→[60,80]: no measured row for test change-A" in text


def test_level3_misprinted_label_matches_evident_transition():
    rows = [{"suite": "level3", "test_id": "change-B", "test_kind": "step_change", "tones_hz": "60;75;90",
             "step1_hz": "60,75,90->65,80,95", "e2_step1": 0.06081, "max_abs_step1": 0.04451,
             "step2_hz": "65,80,95->60,75,90", "e2_step2": 0.07987, "max_abs_step2": 0.04957,
             "step3_hz": "60,75,90->55,70,85", "e2_step3": 0.09496, "max_abs_step3": 0.05669,
             "step4_hz": "55,70,85->60,75,90", "e2_step4": 0.09921, "max_abs_step4": 0.05226},
            {"suite": "level3", "test_id": "step-60-75-90", "test_kind": "simple_step", "tones_hz": "60;75;90",
             "da_1_db": 45.57, "da_2_db": 48.12, "da_3_db": 40.00}]
    text = published_comparison(_frame(rows), "level3")
    header = _cells(text, "seq.", "Table VII")
    line = next(ln for ln in text.splitlines() if ln.startswith("| Seq. 2 | [60,75,90]→[55,70,95] ‡"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2] == "change-B step 3"
    assert _metric(cells, header, "‖e‖² (1)") == ["93.96", "94.96", "+1.00"]
    header = _cells(text, "freq. (Hz)", "Table VI")
    row = _cells(text, "60,75,90", "Table VI")
    assert _metric(row, header, "DA1") == ["45.57", "45.57", "+0.00"]
    assert _metric(row, header, "DA2") == ["47.12", "48.12", "+1.00"]
    assert _metric(row, header, "DA3") == ["40.29", "40.00", "-0.29"]
    assert _metric(row, header, "GA") == ["43.48", "-", "-"]


@pytest.mark.parametrize("frame", [pd.DataFrame(), pd.DataFrame({"suite": ["level1"], "test_id": ["x"]}),
                                   None, _frame(LEVEL1)])
def test_absent_algorithm_never_crashes(frame):
    text = published_comparison(frame, "level1", "not-run")
    assert "No measured rows" in text
    assert _cells(text, "75", "Table II")[3:5] == ["-", "-"]


def test_frame_from_csv_roundtrip(tmp_path):
    """Numbers-as-numbers tones and NaN errors, as pandas reads summary.csv."""
    path = tmp_path / "summary.csv"
    _frame(LEVEL1).to_csv(path, index=False)
    text = published_comparison(pd.read_csv(path), "level1")
    header = _cells(text, "freq. (Hz)", "Table II")
    assert _metric(_cells(text, "75", "Table II"), header, "GA") == ["34.77", "35.00", "+0.23"]
    assert "step-60 failed" in text


def test_several_labels_get_sections():
    rows = LEVEL1[:1] + [{**LEVEL1[0], "algorithm_label": "anbdo-multiq[alpha=0.9]", "ga_db": 34.00}]
    text = published_comparison(_frame(rows), "level1")
    assert "## Measured: `anbdo-multiq`" in text and "## Measured: `anbdo-multiq[alpha=0.9]`" in text
    header = _cells(text, "freq. (Hz)", "Table II")
    assert _metric(_cells(text, "75", "`anbdo-multiq[alpha=0.9]`"), header, "GA")[2] == "-0.77"


def test_unknown_suite():
    with pytest.raises(UnknownNameError):
        published_comparison(_frame(LEVEL1), "level4")


def test_write_published_atomic(tmp_path):
    folder = tmp_path / "level1"
    folder.mkdir()
    (folder / "published.md").write_text("old", encoding="utf-8")
    path = write_published(folder, _frame(LEVEL1), "level1")
    assert path == folder / "published.md"
    text = path.read_text(encoding="utf-8")   # the comparison, then the verdicts
    assert text.startswith(published_comparison(_frame(LEVEL1), "level1"))
    assert "\n## Verdicts: every published simulation number of Tables II and III (level 1)" in text
    assert sorted(p.name for p in folder.iterdir()) == ["published.md"]


def test_targets_section_marks_every_target_cell():
    """Issue 14's targets for anbdo-multiq and a margin run of it: DA, MA, T ratio at the printed precision,
    GA within 0.3 dB (its noise-only ceiling beside it), chirp max e and E(e^2); ✓ / ✗ with the verdict."""
    from benchmark.published import _targets_section, load_published
    step75 = LEVEL1[0]
    margin = {**step75, "algorithm_label": "anbdo-multiq[alpha_scale=0.998]", "ga_db": 34.40, "da_1_db": 55.0,
              "ma_db": 2.95, "t_ratio": 1.0511, "ga_noise_only_db": 35.3}
    text = _targets_section(_frame([{**step75, "ga_noise_only_db": 35.4}, LEVEL1[4], margin]), "level1",
                            load_published()["tables"])
    header = _cells(text, "published number")
    assert header[2:] == ["`anbdo-multiq`", "`anbdo-multiq[alpha_scale=0.998]`"]
    assert _cells(text, "75 Hz GA")[1:] == ["34.77", "35.00 (ceiling 35.40) ✓", "34.40 (ceiling 35.30) ✗ short by 0.37"]
    assert _cells(text, "75 Hz DA")[2:] == ["54.00 ✗ short by 0.76", "55.00 ✓"]
    assert _cells(text, "75 Hz max. amp.")[2:] == ["3.00 ✗ short by 0.04", "2.95 ✓"]
    assert _cells(text, "75 Hz T ratio")[2:] == ["1.0611 ✗ short by 0.0100", "1.0511 ✓"]        # met: printed digits
    assert _cells(text, "chirp max e up")[2] == "9.0 ✗ short by 0.2"
    assert _cells(text, "chirp E(e²) down")[2] == "2.91 ✓"
    assert _cells(text, "50 Hz DA")[2:] == ["-", "-"]                                    # not measured: not counted
    assert "`anbdo-multiq` meets 3 of 8; `anbdo-multiq[alpha_scale=0.998]` meets 3 of 4" in text
    assert "max e |" not in text and "‖e‖²" not in text                                # not targets


def test_published_md_has_a_targets_section_per_target_observer_with_rows(tmp_path):
    """anbdo-multiq's section always; anbdo-directq's when the table has its rows, with its own cells."""
    from benchmark.published import write_published
    direct = {**LEVEL1[0], "algorithm": "anbdo-directq", "algorithm_label": "anbdo-directq", "da_1_db": 55.0}
    text = write_published(tmp_path, _frame([LEVEL1[0], direct]), "level1").read_text()
    multi_at = text.index("## Targets (issue 14): `anbdo-multiq`")
    direct_at = text.index("## Targets (issue 14): `anbdo-directq`")
    assert multi_at < direct_at < text.index("## Verdicts")
    assert _cells(text, "75 Hz DA", after="## Targets (issue 14): `anbdo-directq`")[2] == "55.00 ✓"
    assert "`--param anbdo-directq.alpha_scale=0.998`" in text[direct_at:]
    alone = write_published(tmp_path, _frame([LEVEL1[0]]), "level1").read_text()
    assert "`anbdo-directq`" not in alone.split("## Verdicts")[0]


# ---------------------------------------------------------------------------
# the README's results block (python -m benchmark readme-results)

_LEVEL = ("# level1: published (Chen & Tomizuka 2013) vs measured\n\nlong comparison\n\n"
          "## Verdicts: every published simulation number of Tables II and III (level 1)\n\n"
          "Count: 1 beaten, 0 met, 1 short.\n\n| published number | verdict |\n|---|---|\n"
          "| 50 Hz DA | beaten by 0.10 |\n| 90 Hz DA | short by 2.00 |\n")
_WAFER = "# wafer: measured (published)\n\n## Table I: one tone\n\n| freq. (Hz) |\n|---|\n| 40 |\n"
_EXPECTED_BLOCK = """\
<!-- results:begin (generated by `python -m benchmark readme-results`; do not edit by hand) -->

### level1

From the verdict section of `results/level1/published.md` (the full comparison is in that file).

#### Verdicts: every published simulation number of Tables II and III (level 1)

Count: 1 beaten, 0 met, 1 short.

| published number | verdict |
|---|---|
| 50 Hz DA | beaten by 0.10 |
| 90 Hz DA | short by 2.00 |

### wafer

From `results/wafer/published.md` (the full comparison is in that file).

#### wafer: measured (published)

##### Table I: one tone

| freq. (Hz) |
|---|
| 40 |

Not run here (no `published.md`): level2, level3, hdd.

<!-- results:end -->
"""


def _readme_fixture(tmp_path):
    from benchmark.published import README_BEGIN, README_END

    for suite, text in (("level1", _LEVEL), ("wafer", _WAFER)):
        (tmp_path / "results" / suite).mkdir(parents=True)
        (tmp_path / "results" / suite / "published.md").write_text(text, encoding="utf-8")
    readme = tmp_path / "README.md"
    head, tail = "# title\n\n## Results\n\n", "\n## Next\n\nkept as is\n"
    readme.write_text(head + README_BEGIN + "\nstale text\n" + README_END + "\n" + tail, encoding="utf-8")
    return readme, head, tail


def test_readme_block_regenerated_byte_identically(tmp_path):
    from benchmark.published import readme_results, update_readme

    readme, head, tail = _readme_fixture(tmp_path)
    assert readme_results(tmp_path / "results") == _EXPECTED_BLOCK
    assert update_readme(readme, tmp_path / "results") is True
    assert readme.read_bytes() == (head + _EXPECTED_BLOCK + tail).encode("utf-8")
    # a second run changes nothing, and --check agrees
    assert update_readme(readme, tmp_path / "results") is False
    assert update_readme(readme, tmp_path / "results", check=True) is False
    assert readme.read_bytes() == (head + _EXPECTED_BLOCK + tail).encode("utf-8")


def test_readme_results_cli_and_errors(tmp_path, capsys):
    from benchmark.cli import main

    readme, head, tail = _readme_fixture(tmp_path)
    args = ["readme-results", "--results", str(tmp_path / "results"), "--readme", str(readme)]
    assert main(args + ["--check"]) == 1                 # stale block: out of date, nothing written
    assert "stale text" in readme.read_text(encoding="utf-8")
    assert main(args) == 0
    assert main(args + ["--check"]) == 0
    assert readme.read_text(encoding="utf-8") == head + _EXPECTED_BLOCK + tail
    readme.write_text("# no markers\n", encoding="utf-8")
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "results:begin" in err and "\n" not in err
    assert main(["readme-results", "--readme", str(tmp_path / "absent.md")]) == 2
