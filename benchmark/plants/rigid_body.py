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

A stage known only by a published discrete model (the wafer scanner of Chen &
Tomizuka) is declared by its coefficients instead of a mass:

* ``[nominal] kind = "coefficients"`` with ``b`` and ``a`` (ascending powers of z^-1):
  the model the algorithms get, exactly as published;
* ``[model] base = "nominal"``: the true control path is that model with a gain
  error and structural modes, the way a real stage differs from its rigid-body model::

      G(z) = (1 + gain_error) * P_n(z) * prod_i M_i(z)

  each ``M_i`` a unit-DC-gain structural mode, ``[f_hz, zeta]`` (a resonance,
  ``w^2 / (s^2 + 2 zeta w s + w^2)``, as seen by a non-collocated sensor) or
  ``[f_hz, zeta, f_zero_hz, zeta_zero]`` (an anti-resonance/resonance pair, collocated),
  each quadratic mapped with the Tustin map prewarped at its own frequency (the
  resonance and the anti-resonance stay where they are declared). ``gain_error`` and ``structural_modes`` apply to the mass-based body too;
* ``[controller] kind = "pid"``: a PID with a filtered derivative and a second-order
  low-pass, in series form::

      C(s) = K (1 + w_i / s) (1 + s / w_z) / (1 + s / w_p) * w_l^2 / (s^2 + 2 zeta_l w_l s + w_l^2)
      w_z = w_c / sqrt(r),  w_p = w_c sqrt(r),  w_i = w_c / integral_ratio

  discretised with the Tustin map prewarped at the crossover ``w_c``, and ``K`` chosen
  so that ``|P_d C| = 1`` at ``w_c`` exactly, with ``P_d`` the design model (the nominal
  model when there is one, else the rigid body): the controller is designed on the model,
  its margins are those of the true ``G`` (:func:`benchmark.loop_analysis.loop_margins`).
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

__all__ = ["build_rigid_body", "rigid_body_tf", "lead_controller_tf", "pid_controller_tf",
           "structural_mode_tf", "with_gain_and_modes"]

NOMINAL_KINDS = ("exact", "rigid", "none", "coefficients")
MODEL_BASES = ("rigid_body", "nominal")
CONTROLLER_KINDS = ("lead", "pid")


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


def _prewarped_bilinear(num, den, fs: float, f_hz: float):
    """Tustin map of ``num(s)/den(s)`` (descending powers of s) prewarped at ``f_hz``.

    Returns ``(b, a)`` in ascending powers of z^-1 (the response at ``f_hz`` is the
    continuous one exactly).
    """
    w = 2 * math.pi * f_hz
    if not 0 < w / (2 * fs) < math.pi / 2:
        raise ValueError(f"prewarp frequency {f_hz:g} Hz must lie in (0, fs/2) at fs = {fs:g} Hz")
    return signal.bilinear(num, den, w / (2 * math.tan(w / (2 * fs))))


def _tustin_quadratic(c1: float, c0: float, fs: float, f_hz: float) -> np.ndarray:
    """``(1 + z^-1)^2 p(s)`` for ``p(s) = s^2 + c1 s + c0`` under the Tustin map prewarped at ``f_hz``.

    ``s = K (1 - z^-1) / (1 + z^-1)``, ``K = w / tan(w T / 2)``; coefficients in ascending
    powers of z^-1.
    """
    w = 2 * math.pi * f_hz
    if not 0 < w / (2 * fs) < math.pi / 2:
        raise ValueError(f"prewarp frequency {f_hz:g} Hz must lie in (0, fs/2) at fs = {fs:g} Hz")
    k = w / math.tan(w / (2 * fs))
    minus, plus = np.array([1.0, -1.0]), np.array([1.0, 1.0])
    return (k * k * np.convolve(minus, minus) + c1 * k * np.convolve(minus, plus)
            + c0 * np.convolve(plus, plus))


def structural_mode_tf(mode, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit-DC-gain structural mode; each quadratic Tustin-mapped, prewarped at its own frequency.

    Parameters
    ----------
    mode : sequence of float
        ``[f_hz, zeta]``: a resonance ``w^2 / (s^2 + 2 zeta w s + w^2)`` (non-collocated
        sensor); ``[f_hz, zeta, f_zero_hz, zeta_zero]``: an anti-resonance/resonance pair
        ``(w^2 / w_0^2) (s^2 + 2 zeta_0 w_0 s + w_0^2) / (s^2 + 2 zeta w s + w^2)``
        (collocated sensor).
    fs : float
        Sampling rate in Hz.

    Returns
    -------
    b, a : numpy.ndarray
        Coefficients in ascending powers of z^-1, ``sum(b) / sum(a) = 1``. The denominator is
        the resonance's quadratic mapped with the Tustin map prewarped at ``f_hz`` and the
        numerator the anti-resonance's prewarped at ``f_zero_hz`` (a lone resonance has the
        Tustin numerator ``(1 + z^-1)^2``), so both lie at their frequencies exactly: at
        ``f_hz`` a resonance's response is ``1 / (2j zeta)``, as in continuous time.
    """
    f_hz, zeta = float(mode[0]), float(mode[1])
    w = 2 * math.pi * f_hz
    a = _tustin_quadratic(2 * zeta * w, w * w, fs, f_hz)
    if len(mode) == 4:
        f0, zeta0 = float(mode[2]), float(mode[3])
        w0 = 2 * math.pi * f0
        b = _tustin_quadratic(2 * zeta0 * w0, w0 * w0, fs, f0)
    else:
        b = np.array([1.0, 2.0, 1.0])
    b = b * (a.sum() / b.sum())
    return b / a[0], a / a[0]


def with_gain_and_modes(b, a, fs: float, gain_error: float = 0.0, modes=(), name: str = "G") -> DiscreteTF:
    """``(1 + gain_error) B/A * prod_i M_i`` (:func:`structural_mode_tf`), ascending in z^-1.

    Parameters
    ----------
    b, a : array_like
        Base model, ascending powers of z^-1.
    fs : float
        Sampling rate in Hz.
    gain_error : float
        Relative gain error of the true plant (0.04: 4 % more gain than the base).
    modes : sequence
        Structural modes (see :func:`structural_mode_tf`).
    name : str
        Label of the result.

    Returns
    -------
    DiscreteTF
    """
    b = (1.0 + gain_error) * np.asarray(b, dtype=float)
    a = np.asarray(a, dtype=float)
    for mode in modes:
        mb, ma = structural_mode_tf(mode, fs)
        b, a = np.convolve(b, mb), np.convolve(a, ma)
    return DiscreteTF(b, a, fs, name)


def pid_controller_tf(design: DiscreteTF, crossover_hz: float, lead_ratio: float, integral_ratio: float,
                      lowpass_hz: float = 0.0, lowpass_zeta: float = math.sqrt(0.5)) -> DiscreteTF:
    """PID with filtered derivative and a second-order low-pass, crossover on ``design``.

    Parameters
    ----------
    design : DiscreteTF
        Design model ``P_d`` (its rate is the controller's); ``K`` makes
        ``|P_d(f_c) C(f_c)| = 1`` at ``f_c = crossover_hz``.
    crossover_hz : float
        Crossover ``f_c`` (Hz) of the loop with ``design``.
    lead_ratio : float
        ``r = w_p / w_z`` of the derivative lead, centred on ``f_c``
        (``asin((r - 1) / (r + 1))`` of phase lead there).
    integral_ratio : float
        ``f_c / f_i``: the integral corner ``f_i`` sits that factor below the crossover.
    lowpass_hz : float
        Corner of the second-order low-pass (0: none).
    lowpass_zeta : float
        Its damping ratio (default 1/sqrt(2), Butterworth).

    Returns
    -------
    DiscreteTF
        Tustin-discretised, prewarped at ``f_c``; a pole at ``z = 1`` (the integrator).
    """
    fs = design.fs
    wc = 2 * math.pi * crossover_hz
    root = math.sqrt(lead_ratio)
    wz, wp, wi = wc / root, wc * root, wc / integral_ratio
    num = np.polymul([1.0, wi], [1.0 / wz, 1.0])
    den = np.polymul([1.0, 0.0], [1.0 / wp, 1.0])
    if lowpass_hz > 0:
        wl = 2 * math.pi * lowpass_hz
        num = np.polymul(num, [wl * wl])
        den = np.polymul(den, [1.0, 2 * lowpass_zeta * wl, wl * wl])
    bz, az = _prewarped_bilinear(num, den, fs, crossover_hz)
    unit = DiscreteTF(bz, az, fs, "baseline controller")
    loop = abs(design.freq_response([crossover_hz])[0] * unit.freq_response([crossover_hz])[0])
    return DiscreteTF(np.asarray(bz) / loop, az, fs, "baseline controller")


def _modes(table: Table, key: str, fs: float, lengths: tuple[int, ...], shape: str) -> list[tuple[float, ...]]:
    """Rows of a mode list of (frequency, damping) pairs, each row of one of ``lengths`` numbers."""
    out = []
    for i, row in enumerate(table.get(key, list, [])):
        if (not isinstance(row, list) or len(row) not in lengths
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                           for v in row)):
            raise table.error(f"{key}[{i}]", f"expected {shape}")
        freqs, zetas = row[0::2], row[1::2]
        if not (all(0 < f < fs / 2 for f in freqs) and all(0 < z < 1 for z in zetas)):
            raise table.error(f"{key}[{i}]", f"expected frequencies in (0, fs/2) and damping ratios in (0, 1), "
                                             f"got {row}")
        out.append(tuple(float(v) for v in row))
    return out


@register_plant_builder("rigid_body")
def build_rigid_body(spec: Table, data_dir=None, *, own_model: bool = False) -> Plant:
    """Build a rigid-body stage from its plant file (``data_dir`` and ``own_model`` are unused).

    Parameters
    ----------
    spec : Table
        Parsed plant file with ``[plant]``, ``[model]``, ``[controller]``, ``[nominal]``, ``[noise]``
        (see the module docstring for the keys).

    Returns
    -------
    Plant
    """
    spec.check_keys({"plant", "model", "controller", "nominal", "noise"})
    options = plant_options(spec.table("plant"))
    fs = options.pop("fs")
    nominal_t = spec.table("nominal")
    nominal_t.check_keys({"kind", "b", "a"})
    kind = nominal_t.get("kind", str, "exact")
    if kind not in NOMINAL_KINDS:
        raise nominal_t.error("kind", f"one of {', '.join(NOMINAL_KINDS)}, got {kind!r}")
    published = None
    if kind == "coefficients":
        b_n, a_n = nominal_t.numbers("b"), nominal_t.numbers("a")
        if not any(b_n) or not a_n or a_n[0] == 0:
            raise nominal_t.error("a" if any(b_n) else "b", "a non-zero numerator b and a denominator a with "
                                                              "a[0] != 0 (ascending powers of z^-1)")
        published = DiscreteTF(np.array(b_n), np.array(a_n), fs, "nominal model (published coefficients)")
        if published.delay < 1:
            raise nominal_t.error("b", "a strictly proper model (b[0] = 0: at least one sample of delay)")
    elif nominal_t.has("b") or nominal_t.has("a"):
        raise nominal_t.error("b" if nominal_t.has("b") else "a", f"no coefficients for kind = {kind!r} "
                                                                  "(only kind = \"coefficients\" takes b and a)")
    model = spec.table("model", required=True)
    model.check_keys({"base", "mass_kg", "damping_hz", "delay_samples", "modes", "gain_error",
                      "structural_modes"})
    base = model.get("base", str, "rigid_body")
    if base not in MODEL_BASES:
        raise model.error("base", f"one of {', '.join(MODEL_BASES)}, got {base!r}")
    gain_error = model.get("gain_error", float, 0.0)
    if not gain_error > -1.0:
        raise model.error("gain_error", f"expected a relative gain error > -1, got {gain_error:g}")
    structural = _modes(model, "structural_modes", fs, (2, 4),
                        "[f_hz, zeta] or [f_hz, zeta, f_zero_hz, zeta_zero]")
    mass = None
    if base == "nominal":
        if published is None:
            raise model.error("base", "a nominal model given by its coefficients ([nominal] kind = "
                                      "\"coefficients\") for base = \"nominal\"")
        for key in ("mass_kg", "damping_hz", "delay_samples", "modes"):
            if model.has(key):
                raise model.error(key, "no rigid-body parameter with base = \"nominal\" (the published "
                                       "coefficients are the body)")
        g = with_gain_and_modes(published.b, published.a, fs, gain_error, structural, "control path G")
        rigid = published
    else:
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
        rigid = rigid_body_tf(mass, damping, [], fs, delay, "nominal model (rigid body)")
        if gain_error or structural:
            g = with_gain_and_modes(g.b, g.a, fs, gain_error, structural, "control path G")
    ctrl = spec.table("controller", required=True)
    ckind = ctrl.get("kind", str, "lead")
    if ckind not in CONTROLLER_KINDS:
        raise ctrl.error("kind", f"one of {', '.join(CONTROLLER_KINDS)}, got {ckind!r}")
    if ckind == "lead":
        ctrl.check_keys({"kind", "crossover_hz", "lead_ratio", "lowpass_hz"})
        if mass is None:
            raise ctrl.error("kind", "kind = \"pid\" for a body given by coefficients (the lead controller is "
                                     "tuned from mass_kg)")
        c = lead_controller_tf(mass, ctrl.get("crossover_hz", float, positive=True),
                               ctrl.get("lead_ratio", float, 4.0, positive=True), fs,
                               ctrl.get("lowpass_hz", float, 0.0, nonnegative=True))
    else:
        ctrl.check_keys({"kind", "crossover_hz", "lead_ratio", "integral_ratio", "lowpass_hz", "lowpass_zeta"})
        fc = ctrl.get("crossover_hz", float, positive=True)
        lowpass = ctrl.get("lowpass_hz", float, 0.0, nonnegative=True)
        for key, value in (("crossover_hz", fc), ("lowpass_hz", lowpass)):
            if value >= fs / 2:
                raise ctrl.error(key, f"expected a frequency below Nyquist ({fs / 2:g} Hz), got {value:g}")
        ratio = ctrl.get("lead_ratio", float, 4.0, positive=True)
        if ratio < 1.0:
            raise ctrl.error("lead_ratio", f"expected w_p / w_z >= 1, got {ratio:g}")
        design = published if published is not None else rigid
        c = pid_controller_tf(design, fc, ratio, ctrl.get("integral_ratio", float, 10.0, positive=True),
                              lowpass, ctrl.get("lowpass_zeta", float, math.sqrt(0.5), positive=True))
    nominal = {"exact": g, "none": None, "rigid": rigid, "coefficients": published}[kind]
    if kind == "rigid" and base == "nominal":
        raise nominal_t.error("kind", "\"coefficients\" (the published model) for base = \"nominal\"")
    noise_t = spec.table("noise")
    noise_t.check_keys({"std"})
    std = noise_t.get("std", float, 0.0, nonnegative=True)
    if options["disturbance_entry"] == "primary":
        raise ConfigError(spec.source, "plant.disturbance_entry", "'input' or 'output' (a rigid-body "
                                                                  "stage has no primary path)")
    return Plant(secondary=g, primary=None, nominal=nominal, controller=c, noise=WhiteNoise(std), fs=fs,
                 model_source="own", noise_source=f"generated:white({std:g})", **options)
