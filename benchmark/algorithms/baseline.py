"""``baseline``: the reference run, no add-on compensation."""
from __future__ import annotations

import numba
import numpy as np

from ..registry import register_algorithm
from .base import KernelAlgorithm, LoopContext


@numba.njit(cache=True)
def baseline_step(state, k, y, u_prev):
    """Contribute nothing: the loop keeps its baseline controller only."""
    state[0][0] += 1.0
    return 0.0


@register_algorithm
class Baseline(KernelAlgorithm):
    """The benchmark's reference: the baseline controller alone (``a(k) = 0``)."""

    name = "baseline"
    summary = "no add-on compensation (reference run)"
    defaults = {}

    def build(self, context: LoopContext):
        return baseline_step, (np.zeros(1),)

    def info(self):
        return {"samples": self._state[0][0]}
