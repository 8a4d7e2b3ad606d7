"""Small shared builders for the tests (short horizons keep the suite fast)."""
from __future__ import annotations

from benchmark.scenarios import Suite


def short_suite(n_tones: int = 1, name: str = "short") -> Suite:
    """A suite of one test of each kind, 9 s long, tones in 50-95 Hz."""
    tones = [[70], [70, 90], [55, 70, 85]][n_tones - 1]
    seqs = [[60], [60, 80], [55, 70, 85]][n_tones - 1]
    return Suite.from_data({
        "suite": {"name": name, "description": "short test suite", "amplitude": 0.1, "duration": 9.0},
        "algorithm_defaults": {"n": n_tones},
        "specification": {"transient_s": 2.0, "ga_db": 30.0, "da_db": 40.0, "ma_db": 6.0},
        "simple_step": {"t_on": 1.0, "t_off": 7.0, "tones_hz": [tones]},
        "step_changes": {"t_on": 1.0, "segment": 1.5, "order": ["seq1", "seq2", "seq1", "seq3"],
                         "series": [{"id": "A", "seq1": seqs, "seq2": [f + 5 for f in seqs],
                                     "seq3": [f - 5 for f in seqs]}]},
        "chirp": {"t_on": 1.0, "t_sweep": 2.0, "sweep": 1.0, "hold": 1.5,
                  "bands_hz": [[50 + 15 * i, 60 + 15 * i] for i in range(n_tones)]},
    }, origin="tests/helpers.py")


def general_data(components: list[dict], *, fs_duration: float = 6.0, t_on: float = 1.0, t_off: float = 5.0,
                 metrics: dict | None = None, name: str = "general", test_id: str = "g1",
                 kind: str | None = None, amplitude: float | None = 0.1) -> dict:
    """Declarative data of a suite holding one general ``[[tests]]`` test of ``components``."""
    suite = {"name": name, "description": "general test form", "duration": fs_duration}
    if amplitude is not None:
        suite["amplitude"] = amplitude
    test = {"id": test_id, "t_on": t_on, "t_off": t_off, "components": components}
    if kind is not None:
        test["kind"] = kind
    data = {"suite": suite, "tests": [test]}
    if metrics is not None:
        data["metrics"] = metrics
    return data


def general_suite(components: list[dict], **kwargs) -> Suite:
    """A parsed suite of one general test (see :func:`general_data`)."""
    return Suite.from_data(general_data(components, **kwargs), origin="tests/helpers.py")
