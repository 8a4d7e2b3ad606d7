"""Regression-threshold rules: selection, bounds, missing and failed rows, plant-model scoping."""
import pandas as pd
import pytest

from benchmark.errors import ConfigError
from benchmark.thresholds import Rule, check_frame, load_rules


def frame(model="official:/data", ga=(35.0, 26.0), error=("", "")):
    return pd.DataFrame({"suite": "level1", "test_id": ["step-50", "step-95"], "test_kind": "simple_step",
                         "algorithm_label": "alg", "plant_model": model, "ga_db": list(ga), "error": list(error)})


def test_bounds_and_selectors():
    rules = [Rule("level1", "alg", "ga_db", min=30.0, exclude=("step-95",)),
             Rule("level1", "alg", "ga_db", min=24.0, tests=("step-95",)),
             Rule("level2", "alg", "ga_db", min=99.0)]
    assert check_frame(frame(), rules, "level1") == []
    bad = check_frame(frame(ga=(29.0, 26.0)), rules, "level1")
    assert len(bad) == 1 and "step-50 ga_db = 29" in bad[0]


def test_missing_failed_and_nonfinite_rows_are_violations():
    assert "no matching result row" in check_frame(frame(), [Rule("level1", "other", "ga_db", min=0.0)], "level1")[0]
    out = check_frame(frame(error=("", "DivergenceError: boom")), [Rule("level1", "alg", "ga_db", min=0.0)], "level1")
    assert out == ["level1/alg: 0 <= ga_db <= inf: step-95 failed: DivergenceError: boom"]
    out = check_frame(frame(ga=(float("nan"), 30.0)), [Rule("level1", "alg", "ga_db", min=0.0)], "level1")
    assert "step-50 has no finite ga_db" in out[0]
    frame_nan_col = frame().assign(da_min_db=float("nan"))
    out = check_frame(frame_nan_col, [Rule("level1", "alg", "da_min_db", min=0.0)], "level1")
    assert len(out) == 2 and "no finite da_min_db" in out[0]


def test_rule_naming_nothing_is_refused():
    """A typo in a rule is a malformed file, never a silent 'ok' or a flood of missing values."""
    with pytest.raises(ConfigError, match=r"t.toml: rule\[2\]: field 'metric': a column of the summary "
                                          r"table, got 'ga_dbb'"):
        check_frame(frame(), [Rule("level1", "alg", "ga_dbb", min=0.0, source="t.toml: rule[2]")], "level1")
    with pytest.raises(ConfigError, match=r"field 'exclude': test ids of the suite \(step-50, step-95\), "
                                          r"got 'step_95'"):
        check_frame(frame(), [Rule("level1", "alg", "ga_db", min=0.0, exclude=("step_95",))], "level1")
    with pytest.raises(ConfigError, match=r"field 'tests': .* got 'step-51'"):
        check_frame(frame(), [Rule("level1", "alg", "ga_db", min=0.0, tests=("step-51",))], "level1")


def test_model_scoping():
    official_only = [Rule("level1", "alg", "ga_db", min=99.0, model="official")]
    assert len(check_frame(frame(), official_only, "level1")) == 2       # binds official results
    assert check_frame(frame(model="own"), official_only, "level1") == []  # skipped for the own model
    own_only = [Rule("level1", "alg", "ga_db", min=99.0, model="own")]
    assert len(check_frame(frame(model="own"), own_only, "level1")) == 2
    # a rule of the frame's model for an algorithm that was not run: missing, not a crash
    other = [Rule("level1", "not-run", "ga_db", min=0.0, model="own")]
    assert check_frame(frame(model="own"), other, "level1")[0].endswith("no matching result row")


def test_repository_rules_parse():
    rules = load_rules()
    assert {r.suite for r in rules} == {"level1", "level2", "level3", "wafer", "hdd_quick", "hdd"}
    assert any(r.algorithm == "baseline" and r.metric == "ga_db" for r in rules)


def test_bad_rule_suite_and_bounds(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('[[rule]]\nsuite = "levle1"\nalgorithm = "a"\nmetric = "ga_db"\nmin = 1\n')
    with pytest.raises(ConfigError, match=r"field 'rule\[0\].suite': a known suite \(level1, level2, "
                                          r"level3\), got 'levle1'"):
        load_rules(path, suites={"level1", "level2", "level3"})
    path.write_text('[[rule]]\nsuite = "level1"\nalgorithm = "a"\nmetric = "ga_db"\nmin = 50\nmax = 10\n')
    with pytest.raises(ConfigError, match=r"field 'rule\[0\].min': min <= max, got min = 50 > max = 10"):
        load_rules(path)


@pytest.mark.parametrize("content, expected", [
    (b"", "found an empty file"),
    (b"\x00\xff\xfe\x01garbage\x00" * 50, "a summary table written by 'run'"),
    (b"a,b\n1,2\n", "field 'suite': a summary table written by 'run' (columns suite, test_id"),
    (b'"unterminated\n1,2,3\n4,5\n', "a summary table written by 'run'"),
])
def test_bad_summary_table_is_one_line(tmp_path, content, expected):
    from benchmark.thresholds import check_suite

    (tmp_path / "level1").mkdir()
    (tmp_path / "level1" / "summary.csv").write_bytes(content)
    with pytest.raises(ConfigError) as info:
        check_suite("level1", tmp_path)
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_bad_rules_file(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('[[rule]]\nsuite = "level1"\nalgorithm = "a"\nmetric = "ga_db"\n')
    with pytest.raises(ConfigError, match=r"field 'rule\[0\].min': at least one of min and max"):
        load_rules(path)
    path.write_text('[[rule]]\nsuite = "level1"\nalgorithm = "a"\nmetric = "ga_db"\nmin = 1\nmodel = "x"\n')
    with pytest.raises(ConfigError, match=r"field 'rule\[0\].model': 'official' or 'own'"):
        load_rules(path)
