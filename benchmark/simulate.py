"""Closed-loop simulation of a plant, a disturbance and an algorithm.

Per sample ``k`` (``t = k / fs``)::

    y(k)  = y_ext(k) + G sat(u)(k)          y_ext = W sat(p) + n, computed beforehand
    a(k)  = algorithm.step(y(k), u(k-1))
    u(k)  = sat(-C y(k) + a(k))

``G`` is strictly proper, so ``y(k)`` depends on ``u`` only up to ``k-1``. The loop is
one numba kernel, :func:`closed_loop_kernel`; with ``compiled=False`` the same
function runs interpreted (its ``py_func``), which is also the path for algorithms
written in plain Python.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np

from .algorithms.base import Algorithm, LoopContext
from .errors import DivergenceError
from .lti import sos_filter, sos_step
from .plant import Plant

__all__ = ["SimulationResult", "external_output", "simulate", "closed_loop_kernel"]


@dataclass
class SimulationResult:
    """Traces of one closed-loop run.

    Attributes
    ----------
    y, u, a : numpy.ndarray
        Residual, applied (saturated) control and algorithm contribution, per sample.
        After a divergence they hold the samples computed up to it (NaN afterwards).
    diverged_at : int
        Sample at which the run was stopped, or -1.
    wall_s : float
        Wall time of the loop (s).
    """

    y: np.ndarray
    u: np.ndarray
    a: np.ndarray
    diverged_at: int
    wall_s: float

    @property
    def us_per_sample(self) -> float:
        """Mean wall time per simulated sample in microseconds."""
        n = self.y.size if self.diverged_at < 0 else max(self.diverged_at, 1)
        return 1e6 * self.wall_s / n


@numba.njit(cache=True)
def _delayed_sos_step(sos, state, buf, pos, x):
    """``z^-len(buf) * sos`` one sample; ``buf`` holds the delayed inputs (ring, index pos[0])."""
    if buf.size == 0:
        return sos_step(sos, state, x)
    i = pos[0]
    xd = buf[i]
    buf[i] = x
    pos[0] = (i + 1) % buf.size
    return sos_step(sos, state, xd)


@numba.njit
def closed_loop_kernel(step_fn, alg_state, g_sos, g_delay, c_sos, c_delay, use_c,
                       y_ext, u_limit, bound, y_out, u_out, a_out):
    """Run the closed loop over ``y_ext.size`` samples; return the divergence index or -1."""
    g_state = np.zeros((g_sos.shape[0], 2))
    c_state = np.zeros((c_sos.shape[0], 2))
    g_buf = np.zeros(g_delay - 1)   # G = z^-g_delay sos: one delay is the loop's u(k-1)
    c_buf = np.zeros(c_delay)
    g_pos = np.zeros(1, np.int64)
    c_pos = np.zeros(1, np.int64)
    u_prev = 0.0
    for k in range(y_ext.size):
        y = y_ext[k] + _delayed_sos_step(g_sos, g_state, g_buf, g_pos, u_prev)
        a = step_fn(alg_state, y, u_prev)
        v = a
        if use_c:
            v -= _delayed_sos_step(c_sos, c_state, c_buf, c_pos, y)
        u = min(max(v, -u_limit), u_limit)
        y_out[k] = y
        u_out[k] = u
        a_out[k] = a
        if not (np.isfinite(y) and np.isfinite(a) and abs(y) <= bound):
            return k
        u_prev = u
    return -1


def external_output(plant: Plant, p: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """``W sat(p) + n``: the part of the output that does not depend on the control."""
    lim = plant.disturbance_limit
    return plant.primary.filter(np.clip(p, -lim, lim)) + noise


def simulate(plant: Plant, algorithm: Algorithm, y_ext: np.ndarray, *, seed: int = 0,
             compiled: bool = True, residual_bound: float | None = None,
             raise_on_divergence: bool = True) -> SimulationResult:
    """Simulate the closed loop of ``plant`` and ``algorithm`` for the external output ``y_ext``.

    Parameters
    ----------
    plant : Plant
    algorithm : Algorithm
        Reset here, so one instance can run several tests.
    y_ext : numpy.ndarray
        Output without control, :func:`external_output`.
    seed : int
        Seed passed to the algorithm's context.
    compiled : bool
        Run the numba kernel (default) or the same code interpreted.
    residual_bound : float, optional
        Stop when ``|y|`` exceeds it (default: the plant's ``residual_bound``).
    raise_on_divergence : bool
        Raise :class:`DivergenceError` (carrying the partial result) when the run is stopped.

    Returns
    -------
    SimulationResult
    """
    y_ext = np.ascontiguousarray(y_ext, dtype=float)
    n = y_ext.size
    ctx = LoopContext(plant.fs, n, plant.nominal, plant.controller, plant.input_limit, seed)
    algorithm.reset(ctx)
    kernel = algorithm.kernel()
    if kernel is not None:
        step_fn, state = kernel
        if not compiled:
            step_fn = getattr(step_fn, "py_func", step_fn)
    else:
        state = ()
        step_fn = lambda _state, y, u_prev: float(algorithm.step(y, u_prev))  # noqa: E731
        compiled = False
    loop = closed_loop_kernel if compiled else getattr(closed_loop_kernel, "py_func", closed_loop_kernel)
    y = np.full(n, np.nan)
    u = np.full(n, np.nan)
    a = np.full(n, np.nan)
    bound = plant.residual_bound if residual_bound is None else residual_bound
    c = plant.controller
    if compiled:  # compile (or load) the kernel outside the timed run, on a copy of the state
        warm = tuple(np.array(s, copy=True) for s in state)
        loop(step_fn, warm, plant.secondary.sos, plant.secondary.delay, c.sos, c.delay,
             not c.is_zero, y_ext[:2].copy(), plant.input_limit, bound, y[:2].copy(), u[:2].copy(), a[:2].copy())
    t0 = time.perf_counter()
    k = loop(step_fn, state, plant.secondary.sos, plant.secondary.delay, c.sos, c.delay,
             not c.is_zero, y_ext, plant.input_limit, bound, y, u, a)
    wall = time.perf_counter() - t0
    result = SimulationResult(y, u, a, int(k), wall)
    if k >= 0 and raise_on_divergence:
        err = DivergenceError(
            f"{algorithm.label}: run diverged at t = {k / plant.fs:.4f} s "
            f"(|y| = {abs(y[k]):.3g}, a = {a[k]:.3g}; bound {bound:g})")
        err.result = result
        raise err
    return result


def open_loop(plant: Plant, y_ext: np.ndarray) -> np.ndarray:
    """Residual with the baseline controller alone (exactly ``y_ext`` when C = 0)."""
    if plant.controller.is_zero:
        return np.array(y_ext, dtype=float)
    from .algorithms.baseline import Baseline

    return simulate(plant, Baseline(), y_ext).y
