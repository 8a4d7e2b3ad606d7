"""Errors the harness reports to users as one line.

Every problem a user can cause (an unknown name, a malformed file, an unstable
model, a diverging run) raises a subclass of :class:`BenchmarkError` whose message
is one self-contained line naming the problem. The CLI prints that line and exits
with status 2, without a traceback.
"""
from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "BenchmarkError",
    "ConfigError",
    "UnknownNameError",
    "ModelError",
    "DivergenceError",
    "UsageError",
    "NotApplicableError",
]


class BenchmarkError(Exception):
    """Base class of every user-facing error of the harness."""


class ConfigError(BenchmarkError):
    """A plant, scenario, threshold or parameter file is malformed.

    Parameters
    ----------
    source : str
        File (or other origin) of the bad value.
    field : str
        Dotted name of the offending field.
    expected : str
        What was expected, in words.
    """

    def __init__(self, source: str, field: str, expected: str):
        self.source, self.field, self.expected = str(source), field, expected
        super().__init__(f"{source}: field '{field}': {expected}")


class UnknownNameError(BenchmarkError, KeyError):
    """A name (algorithm, plant, suite, parameter) is not registered."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        self.kind, self.name, self.known = kind, name, sorted(known)
        super().__init__(f"unknown {kind} '{name}'; known: {', '.join(self.known) or '(none)'}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class ModelError(BenchmarkError):
    """A plant or filter model is unusable (unstable, non-finite, wrong sampling time)."""


class DivergenceError(BenchmarkError):
    """A closed-loop run produced non-finite values or left its residual bound."""


class UsageError(BenchmarkError):
    """A command-line option has a value that cannot mean anything.

    Parameters
    ----------
    option : str
        The option as typed (``--seed``).
    value : str
        The value given.
    expected : str
        What was expected, in words.
    """

    def __init__(self, option: str, value: str, expected: str):
        self.option, self.value, self.expected = option, value, expected
        super().__init__(f"{option} {value}: expected {expected}")


class NotApplicableError(ConfigError):
    """An algorithm, run with its defaults, cannot work on this plant (it needs a harmonic set the
    plant does not declare, more tones than it handles ...). Its rows say why, with
    ``health = "not-applicable"``; they are not failures (``run`` does not exit 3 for them)."""
