"""Builder of the GIPSA active-suspension plant (Landau et al. 2013 benchmark).

The official models are loaded at run time from a folder the user gives
(``--plant-data DIR`` or the environment variable named in the plant file,
``ARB_GIPSA_DIR``); they are all-rights-reserved data and are never copied into
the repository. Without them the plant is the project's own model, built from the
published pole/zero characteristics listed in ``plants/gipsa_active_suspension.toml``,
with generated noise of the same standard deviation; every result row says which.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..config import Table, load_mat_vector
from ..errors import ConfigError, ModelError
from ..lti import DiscreteTF, sos_freq_response, sos_from_zpk
from ..plant import MovingAverageNoise, Plant, RecordedNoise
from ..registry import register_plant_builder
from .common import plant_options

__all__ = ["build_gipsa", "load_mat_vector", "roots_from_characteristics", "own_path_model"]


def _check_ts(path: Path, fs: float) -> None:
    ts = load_mat_vector(path, "Ts", length=1)[0]
    if abs(ts * fs - 1.0) > 1e-9:
        raise ConfigError(path, "Ts", f"sampling time {1.0 / fs} s (fs = {fs} Hz), found {ts}")


def _official_path(path: Path, num: str, den: str, fs: float, name: str,
                   strictly_proper: bool = False) -> DiscreteTF:
    """One official path, checked: a stable ``num/den`` (strictly proper when asked)."""
    b, a = load_mat_vector(path, num), load_mat_vector(path, den)
    if a[0] == 0:
        raise ConfigError(path, den, "a leading coefficient different from 0")
    try:
        tf = DiscreteTF(b, a, fs, name)
    except ModelError as exc:
        raise ConfigError(path, f"{num}/{den}", str(exc)) from None
    if not tf.is_stable:
        raise ConfigError(path, den, f"a stable denominator, largest pole modulus {np.max(np.abs(tf.poles)):.6f}")
    if strictly_proper and tf.delay < 1:
        raise ConfigError(path, num, f"a strictly proper path ({num}[0] = 0)")
    return tf


def roots_from_characteristics(pairs, reals, fs: float) -> np.ndarray:
    """Roots in z from ``[f0 (Hz), zeta]`` characteristics.

    ``z = exp(-zeta w0 Ts +- j w0 Ts sqrt(1 - zeta^2))`` with ``w0 = 2 pi f0``; a real
    root takes the sign of ``cos`` of that angle (0 or pi for a real root).
    """
    ts = 1.0 / fs
    out = []
    for f0, zeta in pairs:
        w0 = 2 * np.pi * f0
        z = np.exp(complex(-zeta * w0 * ts, w0 * ts * np.sqrt(max(0.0, 1 - zeta**2))))
        out += [z, np.conj(z)]
    for f0, zeta in reals:
        w0 = 2 * np.pi * f0
        angle = w0 * ts * np.sqrt(max(0.0, 1 - zeta**2))
        out.append(np.sign(np.cos(angle)) * np.exp(-zeta * w0 * ts))
    return np.array(out, dtype=complex)


def own_path_model(table: Table, fs: float, name: str) -> DiscreteTF:
    """Build one path of the project's own model from its characteristics table."""
    table.check_keys({"delay", "pole_pairs", "pole_reals", "zero_pairs", "zero_reals",
                      "fit_f_hz", "fit_mag_db", "fit_phase_deg"})

    def pairs(key):
        rows = table.get(key, list, [])
        for i, row in enumerate(rows):
            if (not isinstance(row, list) or len(row) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)):
                raise table.error(f"{key}[{i}]", "expected [f0_hz, zeta]")
            if not 0 <= row[0] <= fs or abs(row[1]) > 1:
                raise table.error(f"{key}[{i}]", f"expected 0 <= f0 and |zeta| <= 1, got {row}")
        return rows

    poles = roots_from_characteristics(pairs("pole_pairs"), pairs("pole_reals"), fs)
    zeros = roots_from_characteristics(pairs("zero_pairs"), pairs("zero_reals"), fs)
    delay = table.get("delay", int, 1, nonnegative=True)
    if np.any(np.abs(poles) >= 1.0):
        worst = float(np.max(np.abs(poles)))
        raise table.error("pole_pairs", f"stable poles (|z| < 1, i.e. zeta > 0), largest |z| = {worst:.6f}")
    sos = sos_from_zpk(zeros, poles, 1.0)
    f = np.array(table.numbers("fit_f_hz"))
    mag = np.array(table.numbers("fit_mag_db", length=f.size))
    phase = np.array(table.numbers("fit_phase_deg", length=f.size))
    target = 10 ** (mag / 20) * np.exp(1j * np.deg2rad(phase))
    h = sos_freq_response(sos, f, fs, delay)
    gain = float(np.real(np.vdot(h, target)) / np.real(np.vdot(h, h)))
    sos[0, :3] *= gain
    return DiscreteTF.from_sos(sos, fs, delay, name)


@register_plant_builder("gipsa")
def build_gipsa(spec: Table, data_dir: str | os.PathLike | None = None, *, own_model: bool = False) -> Plant:
    """Build the GIPSA plant from its definition, official files when available.

    Parameters
    ----------
    spec : Table
        Parsed ``plants/gipsa_active_suspension.toml``.
    data_dir : path, optional
        Folder of the official files; defaults to the environment variable named in
        ``official.env``. When neither is given, the project's own model is used.
    own_model : bool
        Use the project's own model even when official files are available.

    Returns
    -------
    Plant
    """
    spec.check_keys({"plant", "official", "baseline", "own"})
    p = spec.table("plant")
    options = plant_options(p)
    fs = options.pop("fs")
    official = spec.table("official")
    official.check_keys({"env", "secondary", "primary", "noise"})
    baseline = spec.table("baseline")
    baseline.check_keys({"r", "s"})
    controller = DiscreteTF(baseline.numbers("r"), baseline.numbers("s"), fs, "baseline controller")
    env = official.get("env", str, "ARB_GIPSA_DIR")
    if own_model:
        data_dir = None
    elif data_dir is None:
        data_dir = os.environ.get(env) or None
    own = spec.table("own")
    own.check_keys({"noise", "secondary", "primary"})
    if data_dir is not None:
        folder = Path(data_dir)
        if not folder.is_dir():
            raise ConfigError(folder, "(folder)", "a folder holding the official model files")
        sec = folder / official.get("secondary", str)
        prim = folder / official.get("primary", str)
        noise_file = folder / official.get("noise", str)
        _check_ts(sec, fs)
        _check_ts(prim, fs)
        g = _official_path(sec, "B", "A", fs, "secondary path G", strictly_proper=True)
        w = _official_path(prim, "Bp", "Ap", fs, "primary path W")
        noise = RecordedNoise(load_mat_vector(noise_file, "bruitbench"), "bruitbench")
        model_source, noise_source = f"official:{folder.resolve()}", "official:bruitbench"
    else:
        g = own_path_model(own.table("secondary"), fs, "secondary path G (own model)")
        w = own_path_model(own.table("primary"), fs, "primary path W (own model)")
        nt = own.table("noise")
        nt.check_keys({"std", "ma1"})
        noise = MovingAverageNoise(nt.get("std", float, positive=True), nt.get("ma1", float, 0.0), "generated")
        model_source, noise_source = "own", "generated:ma1-gaussian"
    return Plant(secondary=g, primary=w, nominal=g, controller=controller, noise=noise, fs=fs,
                 model_source=model_source, noise_source=noise_source, **options)
