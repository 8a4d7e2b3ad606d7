"""Shared recursive-least-squares kernel pieces (private): one implementation for the peers."""
from __future__ import annotations

import numba


@numba.njit(cache=True, _nrt=False)
def covariance_update(F, fphi, den, lam, n, trace_max):
    """RLS gain update in place: ``F <- (F - F phi phi' F / den) / lam`` over ``F[:n, :n]``.

    ``fphi`` holds ``F phi`` (before the update) and ``den = lam + phi' F phi``; afterwards ``F`` is
    scaled down so that its trace stays at most ``trace_max`` (bounded gain without excitation).
    """
    for i in range(n):
        for j in range(n):
            F[i, j] = (F[i, j] - fphi[i] * fphi[j] / den) / lam
    tr = 0.0
    for i in range(n):
        tr += F[i, i]
    if tr > trace_max:
        c = trace_max / tr
        for i in range(n):
            for j in range(n):
                F[i, j] *= c
