"""Builder of a rigid-body motion stage: a double integrator with flexible modes and a PD-lead loop.

The continuous plant, from force ``F`` (N) to position ``y`` (m), is::

    G(s) = 1 / (m s (s + 2 pi f_d))  +  sum_i g_i / (m (s^2 + 2 zeta_i w_i s + w_i^2))

a rigid body of mass ``m`` with light viscous damping (pole at ``-2 pi f_d``; ``f_d = 0``
gives the exact double integrator) plus flexible modes ``[f_i (Hz), zeta_i, g_i]``. It is
discretised with a zero-order hold at ``fs`` and delayed by ``delay_samples`` (computation),
so ``G`` has poles on the unit circle: the closed loop with the baseline controller is
what must be stable. The baseline controller is a lead (PD with its derivative filtered)
tuned for the rigid body::

    C(s) = K (1 + s / w_z) / (1 + s / w_p),   w_z = w_c / sqrt(r),  w_p = w_c sqrt(r),
    K = m w_c^2 / sqrt(r)                      (|G_rigid C| = 1 at the crossover w_c)

discretised with the bilinear (Tustin) map, optionally followed by a first-order
low-pass at ``lowpass_hz``. The nominal model given to the algorithms is the exact
``G``, the rigid body alone (``"rigid"``: a lower-order, mismatched model), or none.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from ..config import Table
from ..errors import ConfigError
from ..lti import DiscreteTF
from ..plant import Plant, WhiteNoise
from ..registry import register_plant_builder
from .common import plant_options

__all__ = ["build_rigid_body", "rigid_body_tf", "lead_controller_tf"]

NOMINAL_KINDS = ("exact", "rigid", "none")


def _zoh(num, den, fs: float, delay: int, name: str) -> DiscreteTF:
    """ZOH discretisation of ``num(s)/den(s)`` (descending powers of s), then ``z^-delay``."""
    bz, az = signal.cont2discrete((num, den), 1.0 / fs, method="zoh")[:2]
    bz = np.atleast_1d(np.squeeze(bz))
    # num/den in descending powers of z of equal length = ascending powers of z^-1
    bz = np.concatenate([np.zeros(az.size - bz.size), bz]) if bz.size < az.size else bz
    bz = np.where(np.abs(bz) < 1e-14 * np.max(np.abs(bz)), 0.0, bz)
    return DiscreteTF(np.concatenate([np.zeros(delay), bz]), az, fs, name)


def rigid_body_tf(mass_kg: float, damping_hz: float, modes, fs: float, delay: int = 0,
                  name: str = "G") -> DiscreteTF:
    """ZOH-discretised rigid body plus flexible modes (see the module docstring)."""
    wd = 2 * math.pi * damping_hz
    num = np.array([1.0 / mass_kg])
    den = np.array([1.0, wd, 0.0])
    for f_hz, zeta, gain in modes:
        w = 2 * math.pi * f_hz
        mden = np.array([1.0, 2 * zeta * w, w * w])
        num = np.polyadd(np.polymul(num, mden), np.polymul(np.array([gain / mass_kg]), den))
        den = np.polymul(den, mden)
    return _zoh(num, den, fs, delay, name)


def lead_controller_tf(mass_kg: float, crossover_hz: float, lead_ratio: float, fs: float,
                       lowpass_hz: float = 0.0) -> DiscreteTF:
    """Tustin-discretised lead controller tuned for crossover at ``crossover_hz``."""
    wc = 2 * math.pi * crossover_hz
    root = math.sqrt(lead_ratio)
    wz, wp = wc / root, wc * root
    k = mass_kg * wc * wc / root
    num = k * np.array([1.0 / wz, 1.0])
    den = np.array([1.0 / wp, 1.0])
    if lowpass_hz > 0:
        den = np.polymul(den, np.array([1.0 / (2 * math.pi * lowpass_hz), 1.0]))
    bz, az = signal.bilinear(num, den, fs)
    return DiscreteTF(bz, az, fs, "baseline controller")


@register_plant_builder("rigid_body")
def build_rigid_body(spec: Table, data_dir=None, *, own_model: bool = False) -> Plant:
    """Build a rigid-body stage from its plant file (``data_dir`` and ``own_model`` are unused).

    Parameters
    ----------
    spec : Table
        Parsed plant file with ``[plant]``, ``[model]``, ``[controller]``, ``[nominal]``, ``[noise]``.

    Returns
    -------
    Plant
    """
    spec.check_keys({"plant", "model", "controller", "nominal", "noise"})
    options = plant_options(spec.table("plant"))
    fs = options.pop("fs")
    model = spec.table("model", required=True)
    model.check_keys({"mass_kg", "damping_hz", "delay_samples", "modes"})
    mass = model.get("mass_kg", float, positive=True)
    damping = model.get("damping_hz", float, 0.0, nonnegative=True)
    delay = model.get("delay_samples", int, 0, nonnegative=True)
    modes = []
    for i, row in enumerate(model.get("modes", list, [])):
        if (not isinstance(row, list) or len(row) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)):
            raise model.error(f"modes[{i}]", "expected [f_hz, zeta, gain]")
        if not (0 < row[0] < fs / 2 and 0 < row[1] < 1):
            raise model.error(f"modes[{i}]", f"expected 0 < f_hz < fs/2 and 0 < zeta < 1, got {row}")
        modes.append(tuple(float(v) for v in row))
    g = rigid_body_tf(mass, damping, modes, fs, delay, "control path G")
    ctrl = spec.table("controller", required=True)
    ctrl.check_keys({"crossover_hz", "lead_ratio", "lowpass_hz"})
    c = lead_controller_tf(mass, ctrl.get("crossover_hz", float, positive=True),
                           ctrl.get("lead_ratio", float, 4.0, positive=True), fs,
                           ctrl.get("lowpass_hz", float, 0.0, nonnegative=True))
    nominal_t = spec.table("nominal")
    nominal_t.check_keys({"kind"})
    kind = nominal_t.get("kind", str, "exact")
    if kind not in NOMINAL_KINDS:
        raise nominal_t.error("kind", f"one of {', '.join(NOMINAL_KINDS)}, got {kind!r}")
    nominal = {"exact": g, "none": None}.get(kind) if kind != "rigid" else \
        rigid_body_tf(mass, damping, [], fs, delay, "nominal model (rigid body)")
    noise_t = spec.table("noise")
    noise_t.check_keys({"std"})
    std = noise_t.get("std", float, 0.0, nonnegative=True)
    if options["disturbance_entry"] == "primary":
        raise ConfigError(spec.source, "plant.disturbance_entry", "'input' or 'output' (a rigid-body "
                                                                  "stage has no primary path)")
    return Plant(secondary=g, primary=None, nominal=nominal, controller=c, noise=WhiteNoise(std), fs=fs,
                 model_source="own", noise_source=f"generated:white({std:g})", **options)
