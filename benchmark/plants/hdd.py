"""Builder of the hard-disk-drive track-following loop: a voice-coil-motor (VCM) actuator.

The actuator is the single-stage VCM of the IEEJ HDD benchmark (T. Atsumi, "Magnetic-head
positioning control system in HDDs", MATLAB File Exchange 111515, 2024; Python port
``PyHDDBenchmark``, MIT licence, (c) 2024 Mechatronics, Automation, and Control Systems
Laboratory, University of Washington; the notice is kept beside the parameters in
``plants/hdd_vcm.toml``). Its modal model, from the normalised VCM input to the head
position ``y`` in metres, is::

    P(s) = K_p sum_i kappa_i / (s^2 + 2 zeta_i w_i s + w_i^2),    w_i = 2 pi f_i

(the first mode is the rigid body, ``f = 0``, ``zeta = 0``: a double integrator). The
benchmark's temperature cases scale every ``w_i`` and ``zeta_i`` (low temperature:
``w x 1.04``, ``zeta x 0.8``; high: ``w x 0.96``, ``zeta x 1.2``); a plant file gives them as
``omega_scale`` and ``zeta_scale``. The block-diagonal state space of ``P`` is discretised
with a zero-order hold at ``fs`` by :func:`scipy.signal.cont2discrete`; its poles are the
eigenvalues of the discrete state matrix and its zeros the finite generalised eigenvalues of
the Rosenbrock pencil, so the control path runs as second-order sections built from roots
(the expanded 32nd-order polynomial is never formed). The result is checked against the
state-space frequency response.

The baseline track-following controller is the project's own design at ``fs``: a lead
(PD with filtered derivative) giving crossover at ``crossover_hz``, notch filters and a
second-order low-pass, each section a continuous prototype mapped with the bilinear (Tustin)
transform prewarped at its own frequency (so the frequencies in the file are the discrete
ones)::

    C(s) = K (1 + s / w_z) / (1 + s / w_p)
             prod_j (s^2 + 2 zn_j w_j s + w_j^2) / (s^2 + 2 zd_j w_j s + w_j^2)
             w_l^2 / (s^2 + 2 zeta_l w_l s + w_l^2),
    w_z = w_c / sqrt(r),  w_p = w_c sqrt(r)

with ``K`` set so that ``|G_nominal C| = 1`` at ``crossover_hz`` on the *nominal* (room
temperature) modal model, whatever the plant's temperature case: the controller is designed
once and faces the temperature cases unchanged. :func:`benchmark.loop_analysis.loop_margins`
gives its margins (``python -m benchmark describe hdd-vcm``); :func:`loop_figures` adds the
response of the loop ``R = G / (1 + G C)`` from the VCM input to the position error.

The nominal model given to the algorithms is ``"reduced"``: the room-temperature modes below
``max_mode_hz`` (so it mismatches the full model and every temperature case), ``"exact"`` (the
plant's own ``G``) or ``"none"``.

The disturbance terms of the benchmark (fan-induced vibration, rotational vibration) are
continuous shaping filters driven by white noise; :func:`shaping_filter` discretises one at
``fs`` with a zero-order hold and gives the standard deviation of the discrete white noise
that has the benchmark's drive spectrum (``drive_variance`` of a signal held at
``drive_rate_hz``, i.e. the two-sided density ``drive_variance / drive_rate_hz``): the suite
files hold those coefficients and ``tests/test_hdd.py`` checks them against the plant file.
The plant's own noise is ``"none"`` (every broadband term is a suite component, so a test can
leave it out), ``"white"`` (measurement noise at the output) or ``"rotational_vibration"``
(the benchmark's rotational-vibration term at the VCM input).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

from ..config import Table, read_toml
from ..errors import ConfigError, ModelError
from ..lti import DiscreteTF, sos_from_zpk, sos_filter
from ..plant import Plant, WhiteNoise, derive_rng
from ..registry import plant_file, register_plant_builder
from .common import plant_options

__all__ = ["HDDPlant", "ShapedNoise", "build_hdd", "modal_state_space", "zoh_tf", "baseline_controller",
           "shaping_filter", "loop_figures", "percent_of_track", "MODEL_KEYS"]

MODEL_KEYS = frozenset({"gain", "modes", "omega_scale", "zeta_scale", "case", "track_pitch_m"})
NOMINAL_KINDS = ("reduced", "exact", "none")
NOISE_KINDS = ("none", "white", "rotational_vibration")
_SECTIONS = ("model", "controller", "nominal", "noise", "rotational_vibration", "fan")


# --------------------------------------------------------------------------- models
def modal_state_space(gain: float, modes, omega_scale: float = 1.0, zeta_scale: float = 1.0):
    """Continuous block-diagonal state space of ``gain * sum_i kappa_i / (s^2 + 2 zeta_i w_i s + w_i^2)``.

    Parameters
    ----------
    gain : float
        ``K_p`` (output unit per input unit per s^2).
    modes : sequence of (f_hz, kappa, zeta)
        Modal frequency (Hz; 0 for the rigid body), residue weight and damping ratio.
    omega_scale, zeta_scale : float
        Factors on every ``w_i`` and ``zeta_i`` (the benchmark's temperature cases).

    Returns
    -------
    (A, B, C, D) : tuple of numpy.ndarray
        Matrices of the continuous system, 2 states per mode.
    """
    n = len(modes)
    a = np.zeros((2 * n, 2 * n))
    b = np.zeros((2 * n, 1))
    c = np.zeros((1, 2 * n))
    for i, (f_hz, kappa, zeta) in enumerate(modes):
        w = 2.0 * math.pi * f_hz * omega_scale
        a[2 * i, 2 * i + 1] = 1.0
        a[2 * i + 1, 2 * i] = -w * w
        a[2 * i + 1, 2 * i + 1] = -2.0 * zeta * zeta_scale * w
        b[2 * i + 1, 0] = 1.0
        c[0, 2 * i] = gain * kappa
    return a, b, c, np.zeros((1, 1))


def _ss_freq_response(ad, bd, cd, dd, f_hz, fs: float) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` at ``z = exp(j 2 pi f / fs)`` (direct solves, for checks)."""
    n = ad.shape[0]
    out = np.empty(len(f_hz), dtype=complex)
    for i, f in enumerate(f_hz):
        z = np.exp(2j * math.pi * f / fs)
        out[i] = (cd @ np.linalg.solve(z * np.eye(n) - ad, bd))[0, 0] + dd[0, 0]
    return out


def _zoh_zpk(ss, fs: float):
    """ZOH discretisation of a SISO state space: ``(zeros, poles, gain, delay, (Ad, Bd, Cd, Dd))``.

    Poles are the eigenvalues of ``Ad``; zeros the finite generalised eigenvalues of the
    Rosenbrock pencil of a balanced, normalised realisation; ``delay`` = poles - zeros and
    ``gain`` the leading coefficient of ``z^-delay`` (``D`` for a biproper system, else the
    first non-zero Markov parameter ``C A^(delay-1) B``).
    """
    ad, bd, cd, dd, _ = signal.cont2discrete(ss, 1.0 / fs, method="zoh")
    n = ad.shape[0]
    poles = linalg.eigvals(ad)
    # zeros from a balanced, normalised realisation (the raw one mixes w^2 ~ 1e11 with 1)
    _, (scale, _) = linalg.matrix_balance(ad, separate=True, permute=False)
    ab = ad * (scale[None, :] / scale[:, None])
    bb = bd / scale[:, None]
    cb = cd * scale[None, :]
    nb, nc = np.linalg.norm(bb), np.linalg.norm(cb)
    pencil_a = np.block([[ab, bb / nb], [cb / nc, dd / (nb * nc)]])
    pencil_b = np.block([[np.eye(n), np.zeros((n, 1))], [np.zeros((1, n + 1))]])
    zeros = linalg.eigvals(pencil_a, pencil_b)
    zeros = zeros[np.isfinite(zeros) & (np.abs(zeros) < 1e8)]
    delay = n - zeros.size
    gain = float(dd[0, 0]) if delay == 0 else float((cd @ np.linalg.matrix_power(ad, delay - 1) @ bd)[0, 0])
    return zeros, poles, gain, delay, (ad, bd, cd, dd)


def zoh_tf(ss, fs: float, name: str = "G", *, check_hz=(10.0, 100.0, 1000.0, 5000.0)) -> DiscreteTF:
    """Zero-order-hold discretisation of a SISO state space as sections built from its roots.

    Parameters
    ----------
    ss : (A, B, C, D)
        Continuous system, strictly proper (``D = 0``).
    fs : float
        Sampling rate in Hz.
    name : str
        Label of the transfer function.
    check_hz : sequence of float
        Frequencies (Hz) where the sections must match the discrete state space to 1e-6.

    Returns
    -------
    DiscreteTF
        ``z^-d K prod(1 - z_i z^-1) / prod(1 - p_i z^-1)`` with ``d`` = poles - zeros.

    Raises
    ------
    ModelError
        When the model is not strictly proper or the roots do not reproduce the state space.
    """
    if np.any(np.asarray(ss[3])):
        raise ModelError(f"{name}: a strictly proper continuous model is needed (D = 0)")
    zeros, poles, gain, delay, (ad, bd, cd, dd) = _zoh_zpk(ss, fs)
    if delay < 1:
        raise ModelError(f"{name}: the discretised model is not strictly proper")
    sos = sos_from_zpk(zeros, poles, gain)
    tf = DiscreteTF.from_sos(sos, fs, delay, name)
    f = np.asarray(check_hz, dtype=float)
    want = _ss_freq_response(ad, bd, cd, dd, f, fs)
    got = tf.freq_response(f)
    err = float(np.max(np.abs(got - want) / np.abs(want)))
    if not err < 1e-6:
        raise ModelError(f"{name}: zero-order-hold sections mismatch the state space by {err:.2e} (relative)")
    return tf


def _tustin_section(num, den, fs: float):
    """Zeros, poles, gain of one continuous section (descending powers of s) mapped by Tustin."""
    b, a, _ = signal.cont2discrete((np.asarray(num, float), np.asarray(den, float)), 1.0 / fs,
                                   method="bilinear")
    return signal.tf2zpk(np.atleast_1d(np.squeeze(b)), np.atleast_1d(a))


def _prewarp(f_hz: float, fs: float) -> float:
    """Continuous frequency (rad/s) that the bilinear map sends to ``f_hz``."""
    return 2.0 * fs * math.tan(math.pi * f_hz / fs)


def baseline_controller(design: dict, fs: float, g_design: DiscreteTF) -> DiscreteTF:
    """The project's track-following controller (lead, notches, low-pass), see the module docstring.

    Parameters
    ----------
    design : dict
        ``crossover_hz``, ``lead_ratio``, ``notches`` (rows ``[f_hz, zeta_num, zeta_den]``),
        ``lowpass_hz`` (0: none) and ``lowpass_zeta``.
    fs : float
        Sampling rate in Hz.
    g_design : DiscreteTF
        Model the gain is set on (``|g_design C| = 1`` at ``crossover_hz``).

    Returns
    -------
    DiscreteTF
        ``C`` as second-order sections (``u = -C y``).
    """
    fc = design["crossover_hz"]
    wc = _prewarp(fc, fs)
    root = math.sqrt(design["lead_ratio"])
    parts = [([1.0 / (wc / root), 1.0], [1.0 / (wc * root), 1.0])]
    for f0, z_num, z_den in design["notches"]:
        w0 = _prewarp(f0, fs)
        parts.append(([1.0, 2 * z_num * w0, w0 * w0], [1.0, 2 * z_den * w0, w0 * w0]))
    if design["lowpass_hz"] > 0:
        wl = _prewarp(design["lowpass_hz"], fs)
        parts.append(([wl * wl], [1.0, 2 * design["lowpass_zeta"] * wl, wl * wl]))
    zeros, poles, k = [], [], 1.0
    for num, den in parts:
        z, p, kk = _tustin_section(num, den, fs)
        zeros.extend(z)
        poles.extend(p)
        k *= kk
    sos = sos_from_zpk(np.array(zeros), np.array(poles), k)
    c = DiscreteTF.from_sos(sos, fs, 0, "baseline controller")
    loop = abs(g_design.freq_response([fc])[0] * c.freq_response([fc])[0])
    sos[0, :3] /= loop
    return DiscreteTF.from_sos(sos, fs, 0, "baseline controller")


def shaping_filter(gain: float, first_order=(), second_order=(), denominator_second_order=(), *,
                   fs: float, drive_variance: float, drive_rate_hz: float):
    """ZOH-discretised shaping filter of a benchmark noise term and the std of its discrete drive.

    The continuous filter is ``gain * prod (s + 2 pi z_i) / (s + 2 pi p_i)
    * prod (s^2 + 2 zn_j wn_j s + wn_j^2) / (s^2 + 2 zd_j wd_j s + wd_j^2)
    / prod (s^2 + 2 zeta_k w_k s + w_k^2)``.

    Parameters
    ----------
    gain : float
        Constant factor.
    first_order : sequence of (zero_hz, pole_hz)
        First-order lead/lag factors.
    second_order : sequence of (zero_hz, zero_zeta, pole_hz, pole_zeta)
        Second-order factors.
    denominator_second_order : sequence of (f_hz, zeta)
        Pure second-order resonances (the fan terms ``a / (s^2 + 2 zeta w s + w^2)``).
    fs : float
        Sampling rate in Hz.
    drive_variance, drive_rate_hz : float
        The benchmark drives the filter with noise of this variance held at this rate; the
        discrete white noise of the same density at ``fs`` has the std returned.

    Returns
    -------
    b, a : numpy.ndarray
        Discrete filter in ascending powers of z^-1 (at most a few sections: small terms).
    std : float
        Standard deviation of the discrete white drive at ``fs``.
    """
    num, den = np.array([gain]), np.array([1.0])
    for fz, fp in first_order:
        num = np.polymul(num, [1.0, 2 * math.pi * fz])
        den = np.polymul(den, [1.0, 2 * math.pi * fp])
    for fz, zz, fp, zp in second_order:
        wz, wp = 2 * math.pi * fz, 2 * math.pi * fp
        num = np.polymul(num, [1.0, 2 * zz * wz, wz * wz])
        den = np.polymul(den, [1.0, 2 * zp * wp, wp * wp])
    for f0, z0 in denominator_second_order:
        w0 = 2 * math.pi * f0
        den = np.polymul(den, [1.0, 2 * z0 * w0, w0 * w0])
    zeros, poles, k, delay, _ = _zoh_zpk(signal.tf2ss(num, den), fs)   # via the state space: exact DC gain
    # ascending powers of z^-1: z^-delay k prod(1 - z_i z^-1) / prod(1 - p_i z^-1)
    bz = np.concatenate([np.zeros(delay), k * np.real(np.poly(zeros))])
    az = np.real(np.poly(poles))
    std = math.sqrt(drive_variance * fs / drive_rate_hz)
    return bz, az, std


@dataclass(frozen=True)
class ShapedNoise:
    """White noise of std ``std`` through ``B(z^-1)/A(z^-1)`` (the plant's rotational vibration)."""

    b: tuple
    a: tuple
    std: float
    label: str = "rotational_vibration"

    def sample(self, n_samples: int, seed: int, test_id: str) -> np.ndarray:
        white = self.std * derive_rng(seed, "noise", test_id).standard_normal(n_samples)
        from ..lti import sos_from_tf
        delay, sos = sos_from_tf(self.b, self.a)
        return sos_filter(sos, white, delay)


@dataclass(frozen=True)
class HDDPlant(Plant):
    """A :class:`~benchmark.plant.Plant` with the drive's track pitch and temperature case.

    Attributes
    ----------
    track_pitch_m : float
        Track pitch in m (52.697 nm in the IEEJ benchmark): position errors are also given
        in % of it (:func:`percent_of_track`).
    case : str
        Temperature case of the actuator (``RT``, ``LT``, ``HT``).
    """

    track_pitch_m: float = 0.0
    case: str = ""

    def describe(self) -> dict:
        out = super().describe()
        out.update({"track_pitch_nm": self.track_pitch_m * 1e9, "case": self.case})
        return out


def percent_of_track(x_m, track_pitch_m: float):
    """A position (error) in m as % of the track pitch."""
    return 100.0 * np.asarray(x_m, dtype=float) / track_pitch_m


def loop_figures(plant: Plant, f_hz) -> dict:
    """Responses of the baseline loop at ``f_hz``: ``S = 1/(1+GC)`` and ``R = G S`` (VCM input -> PES).

    Parameters
    ----------
    plant : Plant
    f_hz : array_like
        Frequencies in Hz.

    Returns
    -------
    dict
        ``f_hz``, ``S`` and ``R`` (complex arrays), ``S_db`` and ``R_db``.
    """
    f = np.asarray(f_hz, dtype=float)
    g = plant.secondary.freq_response(f)
    s = 1.0 / (1.0 + g * plant.controller.freq_response(f))
    r = g * s
    return {"f_hz": f, "S": s, "R": r, "S_db": 20 * np.log10(np.abs(s)), "R_db": 20 * np.log10(np.abs(r))}


# --------------------------------------------------------------------------- plant files
def _merged_sections(spec: Table) -> dict[str, Table]:
    """The model sections of a plant file, each over the same section of the plant it inherits."""
    plant_t = spec.table("plant")
    base_name = spec.table("model").get("inherit", str, "")
    if not base_name:
        return {key: spec.table(key) for key in _SECTIONS}
    base = read_toml(plant_file(base_name))
    if base.table("model").has("inherit"):
        raise spec.table("model").error("inherit", f"a plant that inherits from none, '{base_name}' does")
    if base.table("plant").get("builder", str) != plant_t.get("builder", str):
        raise spec.table("model").error("inherit", f"a plant built by '{plant_t.get('builder', str)}'")
    out = {}
    for key in _SECTIONS:
        own, inherited = spec.table(key), base.table(key)
        data = {**inherited.data, **{k: v for k, v in own.data.items() if k != "inherit"}}
        out[key] = Table(data, spec.source, own.path)
    return out


def _modes(table: Table) -> list[tuple[float, float, float]]:
    rows = table.get("modes", list)
    if not rows:
        raise table.error("modes", "expected rows [f_hz, kappa, zeta]")
    out = []
    for i, row in enumerate(rows):
        if (not isinstance(row, list) or len(row) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)):
            raise table.error(f"modes[{i}]", "expected [f_hz, kappa, zeta]")
        if row[0] < 0 or not 0 <= row[2] < 1 or (row[0] > 0) != (row[2] > 0):
            raise table.error(f"modes[{i}]", f"expected f_hz >= 0 and 0 <= zeta < 1 (zeta = 0 only for the "
                                             f"rigid body, f_hz = 0), got {row}")
        out.append((float(row[0]), float(row[1]), float(row[2])))
    return out


def _rows(table: Table, key: str, width: int, what: str) -> list[tuple[float, ...]]:
    rows = table.get(key, list, [])
    for i, row in enumerate(rows):
        if (not isinstance(row, list) or len(row) != width
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)):
            raise table.error(f"{key}[{i}]", f"expected {what}")
    return [tuple(float(v) for v in row) for row in rows]


def _controller_design(table: Table, fs: float) -> dict:
    table.check_keys({"crossover_hz", "lead_ratio", "notches", "lowpass_hz", "lowpass_zeta"})
    design = {
        "crossover_hz": table.get("crossover_hz", float, positive=True),
        "lead_ratio": table.get("lead_ratio", float, positive=True),
        "notches": _rows(table, "notches", 3, "[f_hz, zeta_num, zeta_den]"),
        "lowpass_hz": table.get("lowpass_hz", float, 0.0, nonnegative=True),
        "lowpass_zeta": table.get("lowpass_zeta", float, 0.5, positive=True),
    }
    for key, f in [("crossover_hz", design["crossover_hz"]), ("lowpass_hz", design["lowpass_hz"])] + \
            [(f"notches[{i}]", n[0]) for i, n in enumerate(design["notches"])]:
        if f >= fs / 2:
            raise table.error(key, f"a frequency below Nyquist ({fs / 2:g} Hz), got {f:g}")
    if design["lead_ratio"] < 1:
        raise table.error("lead_ratio", f"expected a ratio w_p / w_z >= 1, got {design['lead_ratio']:g}")
    return design


def rotational_vibration_filter(table: Table, fs: float):
    """``(b, a, std)`` of the rotational-vibration term of a plant file (see :func:`shaping_filter`)."""
    table.check_keys({"gain", "first_order", "second_order", "drive_variance", "drive_rate_hz"})
    return shaping_filter(table.get("gain", float, positive=True),
                          _rows(table, "first_order", 2, "[zero_hz, pole_hz]"),
                          _rows(table, "second_order", 4, "[zero_hz, zero_zeta, pole_hz, pole_zeta]"),
                          fs=fs, drive_variance=table.get("drive_variance", float, positive=True),
                          drive_rate_hz=table.get("drive_rate_hz", float, positive=True))


def fan_filters(table: Table, fs: float) -> list:
    """``[(f_hz, b, a, std), ...]`` of the fan-induced vibration terms ``a / (s^2 + 2 zeta w s + w^2)``."""
    table.check_keys({"terms", "drive_variance", "drive_rate_hz"})
    var = table.get("drive_variance", float, positive=True)
    rate = table.get("drive_rate_hz", float, positive=True)
    out = []
    for f_hz, zeta, weight in _rows(table, "terms", 3, "[f_hz, zeta, a]"):
        b, a, std = shaping_filter(weight, denominator_second_order=[(f_hz, zeta)], fs=fs,
                                   drive_variance=var, drive_rate_hz=rate)
        out.append((f_hz, b, a, std))
    return out


@register_plant_builder("hdd")
def build_hdd(spec: Table, data_dir=None, *, own_model: bool = False) -> HDDPlant:
    """Build an HDD VCM plant from its file (``data_dir`` and ``own_model`` are unused).

    Parameters
    ----------
    spec : Table
        Parsed plant file: ``[plant]``, ``[model]`` (``gain``, ``modes``, ``omega_scale``,
        ``zeta_scale``, ``case``, ``track_pitch_m``, or ``inherit`` = the name of a plant whose
        sections this file overrides), ``[controller]``, ``[nominal]``, ``[noise]``,
        ``[rotational_vibration]``, ``[fan]``.

    Returns
    -------
    HDDPlant
    """
    spec.check_keys({"plant", *_SECTIONS})
    options = plant_options(spec.table("plant"))
    fs = options.pop("fs")
    sec = _merged_sections(spec)
    model = sec["model"]
    model.check_keys(MODEL_KEYS)
    gain = model.get("gain", float, positive=True)
    modes = _modes(model)
    w_scale = model.get("omega_scale", float, 1.0, positive=True)
    z_scale = model.get("zeta_scale", float, 1.0, positive=True)
    pitch = model.get("track_pitch_m", float, positive=True)
    g = zoh_tf(modal_state_space(gain, modes, w_scale, z_scale), fs, "control path G (VCM)")
    g_nom = g if (w_scale, z_scale) == (1.0, 1.0) else \
        zoh_tf(modal_state_space(gain, modes), fs, "nominal VCM")
    c = baseline_controller(_controller_design(sec["controller"], fs), fs, g_nom)
    nominal_t = sec["nominal"]
    nominal_t.check_keys({"kind", "max_mode_hz"})
    kind = nominal_t.get("kind", str, "reduced")
    if kind not in NOMINAL_KINDS:
        raise nominal_t.error("kind", f"one of {', '.join(NOMINAL_KINDS)}, got {kind!r}")
    nominal = None
    if kind == "exact":
        nominal = g
    elif kind == "reduced":
        f_max = nominal_t.get("max_mode_hz", float, positive=True)
        kept = [m for m in modes if m[0] <= f_max]
        nominal = zoh_tf(modal_state_space(gain, kept), fs, f"nominal model (modes <= {f_max:g} Hz)")
    noise_t = sec["noise"]
    noise_t.check_keys({"kind", "std"})
    noise_kind = noise_t.get("kind", str, "none")
    if noise_kind not in NOISE_KINDS:
        raise noise_t.error("kind", f"one of {', '.join(NOISE_KINDS)}, got {noise_kind!r}")
    if noise_kind == "rotational_vibration":
        if options["noise_entry"] != "input":
            raise ConfigError(spec.source, "plant.noise_entry", "'input' (rotational vibration acts on the VCM)")
        b, a, std = rotational_vibration_filter(sec["rotational_vibration"], fs)
        noise, label = ShapedNoise(tuple(b), tuple(a), std), f"generated:rotational_vibration(std {std:.4g})"
    elif noise_kind == "white":
        if options["noise_entry"] != "output":
            raise ConfigError(spec.source, "plant.noise_entry", "'output' (white measurement noise)")
        std = noise_t.get("std", float, positive=True)
        noise, label = WhiteNoise(std), f"generated:white({std:g})"
    else:
        noise, label = WhiteNoise(0.0), "none"
    if options["disturbance_entry"] == "primary":
        raise ConfigError(spec.source, "plant.disturbance_entry", "'output' or 'input' (an HDD VCM plant "
                                                                  "has no primary path)")
    return HDDPlant(secondary=g, primary=None, nominal=nominal, controller=c, noise=noise, fs=fs,
                    model_source="own", noise_source=label, track_pitch_m=pitch,
                    case=model.get("case", str, "RT"), **options)
