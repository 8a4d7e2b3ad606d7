"""arb-bench: closed-loop benchmark harness for adaptive vibration rejection."""

__version__ = "0.1.0"
