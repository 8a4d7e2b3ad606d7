"""``afc-unknown-plant``: direct adaptive feedforward for periodic disturbances on an unknown plant.

B. Shahsavari, J. Pan and R. Horowitz, "Adaptive rejection of periodic disturbances acting on
linear systems with unknown dynamics" (seed: ``shahsavari-pan-horowitz-unknown-plant-afc-hdd.md``).
A plug-in controller adds ``u_A(k) = theta_D(k)' phi_R(k)`` (eq. 15) to the baseline control,
``phi_R`` the sines and cosines of the compensated harmonics. It works from the position
error ``e = y`` alone: the closed loop ``R = B/A`` from its injection point to ``e`` (orders
``n_A = n_B``) is identified online from an exogenous excitation ``u`` together with the
residual parameters ``theta_M`` (eqs. 19-22; RLS for ``theta_A, theta_B``, stochastic gradient
for ``theta_M``, decreasing gains ``gamma_1 = 1/k``, ``gamma_2``), and the control parameters
follow the ridge-regularised rule (eq. 24) ``theta_D <- beta theta_D - alpha theta_M D_B^-1``
with the projections of Remark 4 (:mod:`benchmark.algorithms._afc_kernels` has the recursion).
The nominal model and the baseline controller of :class:`~benchmark.algorithms.base.LoopContext`
are never read (the tests run it with the nominal model withheld). At the equilibrium
``theta_M = (1 - beta)/(1 - beta + alpha) theta_R`` (the seed's steady state; -46.06 dB with
Table I's ``alpha = 4e-5``, ``beta = 1 - 2e-7``); with an identified ``R_hat`` different from
``R`` each harmonic settles at ``1 / |1 + alpha / (1 - beta) R / R_hat|`` instead
(:func:`benchmark.algorithms._afc_analysis.equilibrium_ratio`).

What differs from the equations as printed, and why (each selectable):

* ``model_harmonics = "all"`` (default): ``theta_M`` models every harmonic of the fundamental
  up to Nyquist (the seed's ``n = 174``), ``theta_D`` only the compensated ones; the
  uncompensated runout is then explained by ``theta_M`` instead of biasing the plant model.
  ``"compensated"``: ``theta_M`` over the compensated harmonics only.
* ``identification = "comb"`` (default): ``theta_A, theta_B`` are updated by the recursion of
  (22) on period-differenced signals ``e(k) - e(k-P)``, ``a(k) - a(k-P)`` (``a = u + u_A``).
  This equation-error fit weighs the model error by ``|A|^2``; ``"comb-oe"`` filters those
  signals by ``1/A_hat`` (Steiglitz-McBride: output-error weighting at the fixed point),
  ``"comb-relative"`` by ``1/B_hat`` (the relative error ``1 - R_hat/R``, the one the
  equilibrium of (24) depends on), the prefilter refreshed every ``weight_interval`` samples
  (:mod:`benchmark.algorithms._afc_kernels`). Measured on suite ``hdd`` (RRO only, 14 s): with
  ``n_a = 8``, ``"comb-relative"`` brings the worst model error over the 58 harmonics from
  3.7-5.1 dB / 27-59 deg to 0.8-1.6 dB / 5-9 deg on the three temperature cases; with Table I's
  ``n_a = 5`` no weighting reaches 3 dB (the order is the limit: 7.3-9.0 dB / 55-83 deg);
  ``"comb-oe"`` is worse than ``"comb"`` (10.5 dB / 69 deg at ``n_a = 5`` on hdd-vcm, and with
  ``n_a = 8`` it diverges there: the recursive Steiglitz-McBride iteration needs the least
  squares settled between refreshes). With the NRRO on, neither helps (the equation error stays
  biased by the coloured noise: 37-46 dB off).
  As printed (``"seed"``), ``theta_AB`` shares the periodic part of the a-priori error with
  ``theta_M``: the plant model is then pulled far off by the runout (20 dB on the HDD,
  ``tests/test_afc_unknown_plant.py``). ``"averaged"``: the same on a synchronous average of
  ``e`` and ``a`` over two periods (noise averaged down; multisine excitation only).
* with the NRRO on (suite ``hdd``, ``rro58-nrro``) every form above is biased 33-46 dB off: the
  equation error sees the continuous NRRO spectrum against the excitation's lines. Options (all off
  by default): ``synchronous_average`` runs ``comb`` / ``comb-oe`` / ``comb-relative`` on the
  two-period synchronous averages (only the excitation lines are left; ``average_memory = 1e6``: a
  plain mean); ``excitation_boost`` / ``excitation_hold_s`` / ``excitation_decay_s`` a strong early
  excitation tapered back to ``excitation_rms`` (:func:`excitation_envelope`);
  ``excitation_emphasis_hz`` lines times ``|1 - rho exp(-j w)|`` (:func:`emphasis_gain`), divided out
  of the ``comb-relative`` fit by its prefilter; ``identification_stop_s`` freezes ``theta_A,
  theta_B``; ``control_rescale_s`` / ``control_rescale_factor`` scale ``alpha`` and ``1 - beta``
  together from that time (the same steady state, another notch width). With ``n_a = 8``,
  ``comb-relative``, the average, ``weight_margin = 0.003``, ``excitation_emphasis_hz = 1000``, a
  boost of 800 held 3 s, a 0.5 s taper and the stop at 3 s the worst model error over the 58
  harmonics is 1.7 / 2.5 / 1.2 dB, 5-10 deg on RT / LT / HT (the default 38.4 dB on RT), at the cost
  of 28-32 nm RMS of PES during the strong excitation (README).
* ``inverse_interval``, ``a_check_interval`` (default 8): ``D_B^-1`` and the stability test of
  ``A_hat`` are refreshed every 8 samples (0.19 ms at 41.76 kHz) for speed; 1 gives (24) and the
  projection test sample by sample.
* the projection of ``A_hat`` acts from ``control_start_s`` (0.1 s) on, the time the control
  rule (24) starts; the identification and ``theta_M`` run from sample 0.

Compensated frequencies: the plant's harmonic set (``LoopContext.harmonics_hz``), its first
``n_harmonics`` when that is > 0, or ``n_harmonics`` multiples of ``fundamental_hz`` when
that is > 0. On a plant without a harmonic set (and no ``fundamental_hz``) the algorithm is
not applicable: its rows say so (``NotApplicableError``, ``health = "not-applicable"``).

Excitation (``excitation``): ``"multisine"`` (default), a sum of sines at the midpoints
below and between the plant's declared harmonics (all of them, also when fewer are
compensated; the compensated ones when ``fundamental_hz`` is given): ``(h - 1/2) f0``,
60, 180, ... 6900 Hz on the HDD, equal amplitudes (or tilted, ``excitation_tilt``),
Schroeder phases, total RMS ``excitation_rms`` (plant input units); it is periodic over two
revolutions, so it leaves no trace in a synchronous average over an even number of
revolutions; ``"white"``: seeded Gaussian noise of that RMS; ``"none"``. ``excitation_rms = 0``
(the default: its level is plant-specific, the suites set it) means no excitation: nothing
can then be identified and the control never starts.

``feedforward_file`` (an ``.npz`` written by :func:`save_feedforward`, or any ``.npz``
holding ``feedforward_hz/_re/_im`` or ``info_feedforward_hz/_re/_im``): replay the learned
feedforward with adaptation and excitation off (Fig. 6 of the seed as pure feedforward).

After a run, :meth:`AFCUnknownPlant.frozen` is the learned feedforward replayed with adaptation
and excitation off (the runner scores it as the ``replay_*`` columns) and
:meth:`AFCUnknownPlant.evaluate` checks the run against the seed's claims with the true loop,
which only the evaluator knows (identified model error, ``theta_M`` ratio, counts against the
theory: :func:`benchmark.algorithms._afc_analysis.evaluate_run`). A compensated harmonic may sit
exactly at Nyquist (its sine part is identically zero there: only the cosine part adapts).

``info()`` (one log row every ``log_interval`` samples, default 348: one revolution at 41.76 kHz):
``theta_a``, ``theta_b`` (``theta_A``, ``theta_B``), ``theta_m`` (``(n_log, n_h, 2)``:
``c_s, c_c`` of ``theta_M`` per modelled harmonic, frequencies ``theta_m_hz``, the compensated
first), ``theta_d_norm``, ``eps2`` (mean squared a-priori error over the interval), ``u_a``;
final values ``final_theta_a``, ``final_theta_b``, ``final_theta_m``, ``final_theta_d``,
``theta_m_start`` (``theta_M`` when the control started, an estimate of ``theta_R``), and the
learned feedforward ``feedforward_hz``, ``feedforward_re``, ``feedforward_im`` (phasors of
``u_A``) and ``feedforward_rev`` (``u_A`` over one revolution from sample 0, Fig. 6).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ConfigError, NotApplicableError
from ..plant import derive_rng
from ..registry import register_algorithm
from . import _afc_analysis as analysis
from . import _afc_kernels as K
from .base import Evaluation, KernelAlgorithm, LoopContext, Param

__all__ = ["AFCUnknownPlant", "compensated_frequencies", "excitation_record", "save_feedforward",
           "load_feedforward", "feedforward_waveform"]

EXCITATIONS = ("multisine", "white", "none")
MODEL_HARMONICS = ("all", "compensated")
IDENTIFICATIONS = ("comb", "comb-oe", "comb-relative", "averaged", "seed")
_IDENT_CODES = {"comb": K.IDENT_COMB, "comb-oe": K.IDENT_COMB_OE, "comb-relative": K.IDENT_COMB_REL,
                "averaged": K.IDENT_AVERAGED}


def compensated_frequencies(context: LoopContext, n_harmonics: int, fundamental_hz: float) -> np.ndarray:
    """Frequencies (Hz) the algorithm compensates on ``context`` (see the module docstring).

    Parameters
    ----------
    context : LoopContext
    n_harmonics : int
        The first ``n_harmonics`` of the plant's set (0: all), or with ``fundamental_hz``
        the number of its multiples.
    fundamental_hz : float
        Fundamental in Hz (0: the plant's harmonic set).

    Returns
    -------
    numpy.ndarray
        Frequencies in Hz (empty when the plant declares none and no fundamental is given).
    """
    if fundamental_hz > 0:
        if n_harmonics <= 0:
            raise ConfigError("algorithm afc-unknown-plant", "n_harmonics",
                              "a positive number of harmonics with fundamental_hz")
        f = fundamental_hz * np.arange(1, n_harmonics + 1)
    else:
        f = np.asarray(context.harmonics_hz, dtype=float)
        if n_harmonics > 0:
            if n_harmonics > f.size:
                raise ConfigError("algorithm afc-unknown-plant", "n_harmonics",
                                  f"at most the {f.size} harmonics plant {context.plant} declares, "
                                  f"got {n_harmonics}")
            f = f[:n_harmonics]
    if f.size and f.max() > context.fs / 2 * (1.0 + 1e-12):
        # one exactly at Nyquist is a real alternating sequence: only its cosine part is adapted
        raise ConfigError("algorithm afc-unknown-plant", "fundamental_hz",
                          f"harmonics at or below Nyquist ({context.fs / 2:g} Hz), highest is {f.max():g} Hz")
    return f


def modelled_frequencies(compensated_hz: np.ndarray, fs: float, fundamental_hz: float = 0.0) -> np.ndarray:
    """Compensated frequencies followed by every other multiple of the fundamental up to Nyquist.

    The fundamental is ``fundamental_hz`` or, when 0, the lowest compensated frequency (every
    compensated frequency must then be an integer multiple of it).
    """
    f = np.asarray(compensated_hz, dtype=float)
    if f.size == 0:
        return f
    f0 = fundamental_hz if fundamental_hz > 0 else float(f.min())
    ratio = f / f0
    if np.any(np.abs(ratio - np.round(ratio)) > 1e-9):
        raise ConfigError("algorithm afc-unknown-plant", "model_harmonics",
                          "'compensated' (or fundamental_hz): the compensated frequencies are not "
                          f"multiples of {f0:g} Hz")
    have = set(np.round(ratio).astype(int).tolist())
    top = int(math.floor(fs / 2 / f0 + 1e-9))
    extra = [h * f0 for h in range(1, top + 1) if h not in have]
    return np.concatenate([f, np.array(extra, dtype=float)])


def excitation_envelope(n: int, fs: float, boost: float, hold_s: float, decay_s: float) -> np.ndarray:
    """Amplitude schedule of the excitation: ``boost`` until ``hold_s``, then down to 1 over ``decay_s``.

    ``g(t) = boost`` for ``t < hold_s``, ``1 + (boost - 1) (1 + cos(pi (t - hold_s) / decay_s)) / 2``
    on ``[hold_s, hold_s + decay_s)`` (a half-cosine taper, no step) and exactly 1 afterwards, so
    the steady state is the level ``excitation_rms`` states and a multisine is again periodic there.

    Parameters
    ----------
    n : int
        Samples.
    fs : float
        Sampling rate in Hz.
    boost : float
        Amplitude factor of the early excitation (1: constant level).
    hold_s, decay_s : float
        Duration of the boosted level and of the taper, in s.

    Returns
    -------
    numpy.ndarray
        ``g(k / fs)``, ``k = 0 .. n-1``.
    """
    t = np.arange(n) / fs
    g = np.ones(n)
    g[t < hold_s] = boost
    if decay_s > 0.0:
        x = (t - hold_s) / decay_s
        taper = (x >= 0.0) & (x < 1.0)
        g[taper] = 1.0 + (boost - 1.0) * 0.5 * (1.0 + np.cos(np.pi * x[taper]))
    return g


def emphasis_gain(f_hz, fs: float, emphasis_hz: float) -> np.ndarray:
    """``|1 - rho exp(-j 2 pi f / fs)|``, ``rho = exp(-2 pi emphasis_hz / fs)``: the excitation's emphasis."""
    rho = math.exp(-2.0 * math.pi * emphasis_hz / fs)
    return np.abs(1.0 - rho * np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / fs))


def excitation_record(kind: str, rms: float, freqs_hz: np.ndarray, fs: float, n: int,
                      rng: np.random.Generator, tilt: float = 0.0, knee_hz: float = 1000.0,
                      boost: float = 1.0, hold_s: float = 0.0, decay_s: float = 0.0,
                      emphasis_hz: float = 0.0) -> np.ndarray:
    """The exogenous excitation ``u(k)``, ``k = 0 .. n-1`` (plant input units).

    ``multisine``: sines at ``f_1 / 2`` and the midpoints of consecutive compensated
    frequencies with amplitudes proportional to ``max(1, f / knee_hz) ** tilt`` (``tilt = 0``:
    equal amplitudes ``rms sqrt(2 / m)``), scaled to the RMS ``rms``, Schroeder phases
    ``-pi j (j - 1) / m`` (low crest factor), and with ``emphasis_hz > 0`` also proportional to
    ``|1 - rho exp(-j w)|``, ``rho = exp(-2 pi emphasis_hz / fs)`` (a first-order emphasis of the
    high band, rising as ``f / emphasis_hz`` above it; ``comb-relative`` divides it out of its fit);
    ``white``: Gaussian of std ``rms``. With
    ``boost != 1`` either is multiplied by :func:`excitation_envelope` (``boost`` times the level
    until ``hold_s``, back to ``rms`` over ``decay_s``).
    """
    if kind == "none" or rms == 0.0 or n == 0:
        return np.zeros(max(n, 1))
    if kind == "white":
        out = rms * rng.standard_normal(n)
        return out if boost == 1.0 else out * excitation_envelope(n, fs, boost, hold_s, decay_s)
    f = np.sort(np.asarray(freqs_hz, dtype=float))
    lines = np.concatenate([[f[0] / 2], 0.5 * (f[:-1] + f[1:])])
    m = lines.size
    shape = np.maximum(1.0, lines / knee_hz) ** tilt
    if emphasis_hz > 0.0:
        shape = shape * emphasis_gain(lines, fs, emphasis_hz)
    amps = rms * math.sqrt(2.0) * shape / math.sqrt(np.sum(shape ** 2))
    t = np.arange(n) / fs
    out = np.zeros(n)
    for j, (fj, aj) in enumerate(zip(lines, amps), start=1):
        out += aj * np.sin(2 * np.pi * fj * t - np.pi * j * (j - 1) / m)
    return out if boost == 1.0 else out * excitation_envelope(n, fs, boost, hold_s, decay_s)


def feedforward_waveform(freqs_hz, re, im, fs: float, n: int, start: int = 0) -> np.ndarray:
    """``u_A(k) = sum_h Im((re_h + j im_h) exp(j 2 pi f_h k / fs))`` for ``k = start .. start+n-1``."""
    k = np.arange(start, start + n)
    out = np.zeros(n)
    for f, a, b in zip(np.asarray(freqs_hz, float), np.asarray(re, float), np.asarray(im, float)):
        x = (f * k / fs) % 1.0
        out += a * np.sin(2 * np.pi * x) + b * np.cos(2 * np.pi * x)
    return out


def save_feedforward(path, info: dict) -> Path:
    """Write the learned feedforward of an ``info()`` (or a trace) to ``path`` (``.npz``)."""
    path = Path(path)
    get = (lambda key: info[key] if key in info else info[f"info_{key}"])
    np.savez(path, feedforward_hz=get("feedforward_hz"), feedforward_re=get("feedforward_re"),
             feedforward_im=get("feedforward_im"), feedforward_rev=get("feedforward_rev"))
    return path


def load_feedforward(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(freqs_hz, re, im)`` from a file of :func:`save_feedforward` or a run's trace ``.npz``."""
    where = f"algorithm afc-unknown-plant"
    try:
        data = np.load(Path(path).expanduser())
    except (OSError, ValueError) as exc:
        raise ConfigError(where, "feedforward_file", f"a readable .npz file ({exc})") from None
    for prefix in ("", "info_"):
        keys = [prefix + k for k in ("feedforward_hz", "feedforward_re", "feedforward_im")]
        if all(k in data for k in keys):
            f, re, im = (np.asarray(data[k], dtype=float).ravel() for k in keys)
            if not (f.size == re.size == im.size) or not np.all(np.isfinite(np.concatenate([f, re, im]))):
                raise ConfigError(where, "feedforward_file", f"finite feedforward phasors of equal length in {path}")
            return f, re, im
    raise ConfigError(where, "feedforward_file", f"an .npz holding feedforward_hz/_re/_im (a trace of this "
                                                 f"algorithm), {path} has none")


@register_algorithm
class AFCUnknownPlant(KernelAlgorithm):
    """Direct adaptive feedforward of known-frequency harmonics on an unknown plant (see the module)."""

    name = "afc-unknown-plant"
    summary = ("direct adaptive feedforward of known harmonics, plant unknown: online closed-loop "
               "ARX identification + ridge control rule (Shahsavari, Pan & Horowitz)")
    defaults = {
        "n_a": 5,
        "alpha": 4e-5,
        "beta": 1.0 - 2e-7,
        "n_harmonics": 0,
        "fundamental_hz": 0.0,
        "model_harmonics": "all",
        "identification": "comb",
        "average_memory": 64.0,
        "weight_interval": 348,
        "weight_margin": 0.01,
        "excitation": "multisine",
        "excitation_rms": 0.0,
        "excitation_tilt": 0.0,
        "excitation_knee_hz": 1000.0,
        "excitation_boost": 1.0,
        "excitation_hold_s": 0.0,
        "excitation_decay_s": 0.0,
        "excitation_emphasis_hz": 0.0,
        "identification_stop_s": 0.0,
        "synchronous_average": False,
        "control_rescale_s": 0.0,
        "control_rescale_factor": 1.0,
        "gamma1_power": 1.0,
        "gamma1_floor": 0.0,
        "gamma2_0": 0.5,
        "gamma2_s": 1.0,
        "gamma2_power": 0.5,
        "gamma2_floor": 0.0,
        "warmup": 0,
        "control_start_s": 0.1,
        "b_floor_rel": 1e-4,
        "project_a": True,
        "a_margin": 1e-3,
        "inverse_interval": 8,
        "a_check_interval": 8,
        "resync": 4096,
        "feedforward_file": "",
        "log_interval": 348,
    }
    parameter_docs = {
        "n_a": Param("order n_A = n_B of the identified closed loop B/A (Table I: 5)", "", 1, 40),
        "alpha": Param("step of the control rule (24) (Table I: 4e-5)", "", 0.0, 1.0, open_low=True),
        "beta": Param("forgetting of the control rule (24) (Table I: 1 - 2e-7)", "", 0.0, 1.0, open_low=True),
        "n_harmonics": Param("compensated harmonics: the first n of the plant's set (0: all)", "", 0, 10**5),
        "fundamental_hz": Param("fundamental of the compensated harmonics (0: the plant's set)", "Hz", 0.0),
        "model_harmonics": Param("harmonics in theta_M: every multiple of the fundamental up to Nyquist "
                                 "(the disturbance model, n = 174 on the HDD) or the compensated ones only",
                                 choices=MODEL_HARMONICS),
        "identification": Param("regressor of the theta_A, theta_B update: period-differenced signals "
                                "(comb; needs fs / f0 an integer), the same filtered by 1/A_hat (comb-oe: "
                                "Steiglitz-McBride, output-error weighting) or by 1/B_hat (comb-relative: "
                                "relative output error), the same on e averaged over 2 periods "
                                "(averaged; multisine excitation) or eq. 22 as written (seed)",
                                choices=IDENTIFICATIONS),
        "weight_interval": Param("samples between two refreshes of the prefilter of comb-oe / comb-relative "
                                 "(348: one revolution at 41.76 kHz)", "samples", 1, 10**9),
        "weight_margin": Param("the prefilter's roots are pulled to a modulus of at most 1 - weight_margin",
                               "", 0.0, 1.0, open_low=True, open_high=True),
        "average_memory": Param("memory of the synchronous average of 'averaged', in passes of 2 periods",
                                "", 1.0),
        "excitation": Param("exogenous excitation u of the identification", choices=EXCITATIONS),
        "excitation_rms": Param("RMS of the excitation (0: none; then nothing is identified)",
                                "plant input units", 0.0),
        "excitation_tilt": Param("multisine line amplitudes grow as (f / excitation_knee_hz)^tilt above the "
                                 "knee (rough prior of a VCM's 1/f^2 roll-off; 0: flat)", "", 0.0, 4.0),
        "excitation_knee_hz": Param("knee of the excitation tilt", "Hz", 0.0, open_low=True),
        "excitation_boost": Param("amplitude factor of the early excitation: boost x excitation_rms until "
                                  "excitation_hold_s, back to excitation_rms over excitation_decay_s "
                                  "(1: constant level)", "", 1.0, 1e6),
        "excitation_hold_s": Param("duration of the boosted excitation", "s", 0.0),
        "excitation_decay_s": Param("half-cosine taper from the boosted level to excitation_rms", "s", 0.0),
        "synchronous_average": Param("comb / comb-oe / comb-relative on e and a averaged synchronously over "
                                     "2 periods, as 'averaged' (multisine excitation)"),
        "excitation_emphasis_hz": Param("multisine line amplitudes times |1 - rho exp(-j w)|, rho = exp(-2 pi "
                                        "f_e / fs): more power where the loop's response is small, divided "
                                        "out of the comb-relative fit (0: off; comb-relative only)", "Hz", 0.0),
        "control_rescale_s": Param("time from which the control rule (24) runs with alpha and 1 - beta times "
                                   "control_rescale_factor (the same steady state (1 - beta)/(1 - beta + alpha); "
                                   "> 1: a wider notch at each harmonic; 0: never)", "s", 0.0),
        "control_rescale_factor": Param("factor on alpha and 1 - beta from control_rescale_s on", "", 0.0, 100.0,
                                        open_low=True),
        "identification_stop_s": Param("time theta_A, theta_B are frozen (0: identified throughout)", "s", 0.0),
        "gamma1_power": Param("gamma_1(k) = (k+1)^-p of the plant-parameter update (1: RLS)", "", 0.0, 1.0,
                              open_low=True),
        "gamma1_floor": Param("lower bound of gamma_1 (0: decreasing to zero)", "", 0.0, 1.0, open_high=True),
        "gamma2_0": Param("gamma_2(0) of the residual-parameter update", "", 0.0, 2.0, open_low=True,
                          open_high=True),
        "gamma2_s": Param("gamma_2(k) = gamma2_0 / (1 + t/gamma2_s)^gamma2_power", "s", 0.0, open_low=True),
        "gamma2_power": Param("decay power of gamma_2", "", 0.0, 1.0),
        "gamma2_floor": Param("lower bound of gamma_2 (0: decreasing to zero)", "", 0.0, 2.0, open_high=True),
        "warmup": Param("updates whose mean phi phi' starts F (0: two periods of the fundamental, the "
                        "period of the multisine, else 64)", "samples", 0, 10**7),
        "control_start_s": Param("time the control rule (24) starts (identification runs from 0)", "s", 0.0),
        "b_floor_rel": Param("floor of |B_hat| at the harmonics, relative to its largest value (Remark 4)",
                             "", 0.0, 1.0, open_high=True),
        "project_a": Param("project A_hat into the stable polynomials (Remark 4), from control_start_s on"),
        "a_margin": Param("largest root modulus of a projected A_hat is 1 - a_margin", "", 0.0, 1.0,
                          open_low=True, open_high=True),
        "inverse_interval": Param("samples between two evaluations of D_B^-1 (1: every sample, as eq. 24)",
                                  "samples", 1, 10**6),
        "a_check_interval": Param("samples between two stability tests of A_hat (1: every sample)",
                                  "samples", 1, 10**6),
        "resync": Param("samples between exact recomputations of the harmonic phasors", "samples", 1, 10**9),
        "feedforward_file": Param("replay this learned feedforward (.npz) with adaptation frozen (empty: adapt)"),
        "log_interval": Param("samples between two logged diagnostics", "samples", 1, 10**9),
    }

    def validate(self) -> None:
        super().validate()
        if self.params["alpha"] >= self.params["beta"]:
            raise ConfigError(f"algorithm {self.name}", "alpha",
                              f"0 < alpha << beta < 1 (eq. 25), got alpha = {self.params['alpha']:g}, "
                              f"beta = {self.params['beta']:g}")
        f = self.params["control_rescale_factor"]
        a2, b2 = self.params["alpha"] * f, 1.0 - (1.0 - self.params["beta"]) * f
        if self.params["control_rescale_s"] > 0 and not 0.0 < a2 < b2 < 1.0:
            raise ConfigError(f"algorithm {self.name}", "control_rescale_factor",
                              f"0 < alpha f << 1 - (1 - beta) f < 1 (eq. 25 for the rescaled rule), got alpha f = "
                              f"{a2:g}, 1 - (1 - beta) f = {b2:g}")
        if self.params["excitation_emphasis_hz"] > 0 and self.params["identification"] != "comb-relative":
            raise ConfigError(f"algorithm {self.name}", "excitation_emphasis_hz",
                              "identification 'comb-relative' (its prefilter divides the emphasis out), got "
                              f"'{self.params['identification']}'")
        if self.params["synchronous_average"] and self.params["identification"] == "seed":
            raise ConfigError(f"algorithm {self.name}", "synchronous_average",
                              "identification 'comb', 'comb-oe' or 'comb-relative' (the average is over the "
                              "period-differenced signals), got 'seed'")

    def build(self, context: LoopContext):
        p = self.params
        fs = float(context.fs)
        na = int(p["n_a"])
        learned = getattr(self, "_learned", None)
        replay = bool(p["feedforward_file"]) or learned is not None
        if replay:
            freqs, re, im = learned if learned is not None else load_feedforward(p["feedforward_file"])
            n_ctrl = freqs.size
        else:
            comp = compensated_frequencies(context, int(p["n_harmonics"]), float(p["fundamental_hz"]))
            n_ctrl = comp.size
            freqs = (modelled_frequencies(comp, fs, float(p["fundamental_hz"]))
                     if p["model_harmonics"] == "all" else comp)
        nh = freqs.size
        if nh == 0 and not replay:
            raise NotApplicableError(f"algorithm {self.name}", "harmonics",
                                     f"a harmonic set to compensate; plant {context.plant or '?'} declares none "
                                     "(give fundamental_hz and n_harmonics to run it anyway)")
        mode = K.MODE_OFF if nh == 0 else (K.MODE_REPLAY if replay else K.MODE_ADAPT)
        n_log = context.n_log if mode != K.MODE_OFF else 0
        cfg = np.zeros(K.N_CFG)
        cfg[K.C_ALPHA] = p["alpha"]
        cfg[K.C_BETA] = p["beta"]
        cfg[K.C_G1_POW] = p["gamma1_power"]
        cfg[K.C_G1_FLOOR] = p["gamma1_floor"]
        cfg[K.C_G2_0] = p["gamma2_0"]
        cfg[K.C_G2_K] = p["gamma2_s"] * fs
        cfg[K.C_G2_POW] = p["gamma2_power"]
        cfg[K.C_G2_FLOOR] = p["gamma2_floor"]
        cfg[K.C_BFLOOR] = p["b_floor_rel"]
        cfg[K.C_FS] = fs
        cfg[K.C_AMARGIN] = p["a_margin"]
        icfg = np.zeros(K.N_ICFG, dtype=np.int64)
        f_low = float(p["fundamental_hz"]) or (float(freqs[:n_ctrl].min()) if n_ctrl else 0.0)
        icfg[K.I_WARMUP] = int(p["warmup"]) or (int(round(2 * fs / f_low)) if f_low > 0 else 64)
        icfg[K.I_START] = int(round(p["control_start_s"] * fs))
        icfg[K.I_LOG] = int(context.log_interval)
        icfg[K.I_RESYNC] = p["resync"]
        icfg[K.I_INV_INTERVAL] = p["inverse_interval"]
        icfg[K.I_CHECK_INTERVAL] = p["a_check_interval"]
        icfg[K.I_W_INTERVAL] = p["weight_interval"]
        icfg[K.I_RESCALE] = int(round(p["control_rescale_s"] * fs)) if p["control_rescale_s"] > 0 else K.NEVER
        cfg[K.C_ALPHA_2] = p["alpha"] * p["control_rescale_factor"]
        cfg[K.C_BETA_2] = 1.0 - (1.0 - p["beta"]) * p["control_rescale_factor"]
        icfg[K.I_ID_STOP] = int(round(p["identification_stop_s"] * fs)) if p["identification_stop_s"] > 0 else K.NEVER
        cfg[K.C_WMARGIN] = p["weight_margin"]
        if p["excitation_emphasis_hz"] > 0:
            cfg[K.C_EMPH] = math.exp(-2.0 * math.pi * p["excitation_emphasis_hz"] / fs)
        icfg[K.I_MODE] = mode
        icfg[K.I_PROJECT] = int(bool(p["project_a"]))
        icfg[K.I_NCTRL] = n_ctrl
        period = 1
        averaged = p["identification"] == "averaged" or bool(p["synchronous_average"])
        if averaged and p["excitation"] != "multisine" and mode == K.MODE_ADAPT:
            raise ConfigError(f"algorithm {self.name}", "identification",
                              "'comb' or 'seed' with a white excitation ('averaged' needs the multisine, "
                              "periodic over two revolutions)")
        cfg[K.C_AVG_FLOOR] = 1.0 / p["average_memory"]
        if mode == K.MODE_ADAPT and p["identification"] in _IDENT_CODES:
            f0 = float(p["fundamental_hz"]) or float(freqs[:n_ctrl].min())
            period = int(round(fs / f0))
            if abs(fs / f0 - period) > 1e-9 or np.any(np.abs(freqs / f0 - np.round(freqs / f0)) > 1e-9):
                raise ConfigError(f"algorithm {self.name}", "identification",
                                  f"'seed' on this plant: 'comb' needs harmonics of a fundamental f0 with "
                                  f"fs / f0 an integer, got fs / f0 = {fs / f0:.6g}")
            icfg[K.I_IDENT] = _IDENT_CODES[p["identification"]]
        icfg[K.I_PERIOD] = period
        icfg[K.I_AVG] = int(averaged)
        icfg[K.I_NA] = na
        xd = np.stack([re, im]) if mode == K.MODE_REPLAY else None
        exc = np.zeros(1)
        if mode == K.MODE_ADAPT:
            rng = derive_rng(int(context.seed), "afc-excitation")
            # lines between the plant's declared harmonics (all of them: the identification
            # needs the band excited even when fewer harmonics are compensated)
            grid = (np.asarray(context.harmonics_hz, dtype=float)
                    if float(p["fundamental_hz"]) == 0.0 and len(context.harmonics_hz) else freqs[:n_ctrl])
            exc = excitation_record(p["excitation"], float(p["excitation_rms"]), grid, fs,
                                    int(context.n_samples), rng, float(p["excitation_tilt"]),
                                    float(p["excitation_knee_hz"]), float(p["excitation_boost"]),
                                    float(p["excitation_hold_s"]), float(p["excitation_decay_s"]),
                                    float(p["excitation_emphasis_hz"]))
        self.freqs_hz = freqs[:n_ctrl]
        state = K.new_state(cfg, icfg, freqs, n_ctrl, period, exc, n_log, xd)
        return K.afc_step, state

    def frozen(self) -> "AFCUnknownPlant | None":
        """The learned feedforward of the last run replayed with adaptation and excitation off (Fig. 6)."""
        st = getattr(self, "_state", None)
        if st is None or int(st.icfg[K.I_MODE]) != K.MODE_ADAPT or not st.ctrl.shape[1]:
            return None
        info = self.info()
        out = AFCUnknownPlant(log_interval=self.params["log_interval"])
        out._learned = (info["feedforward_hz"], info["feedforward_re"], info["feedforward_im"])
        return out

    def evaluate(self, info: dict, evaluation: Evaluation) -> dict:
        """Identified model, theta_M ratio and per-harmonic counts against the seed's theory
        (:func:`benchmark.algorithms._afc_analysis.evaluate_run`)."""
        if evaluation.harmonic_window is None or not info:
            return {}
        return analysis.evaluate_run(info, evaluation.loop_response, evaluation.y_ol, evaluation.y_cl,
                                     evaluation.fs, evaluation.fundamental_hz, evaluation.harmonic_window,
                                     evaluation.compensated)

    def info(self) -> dict[str, np.ndarray]:
        """Diagnostics of the last run (see the module docstring); row ``j`` of the logs is sample ``log_k[j]``."""
        st = self._state
        rows = int(st.cnt[K.K_ROWS])
        fs = float(st.cfg[K.C_FS])
        na = int(st.icfg[K.I_NA])
        nh = st.harm.shape[1]
        nc = st.ctrl.shape[1]
        log = st.log[:rows]
        o = 1 + 2 * na
        xm = st.harm[[K.H_MS, K.H_MC]].T.copy()
        xd = st.ctrl[[K.D_S, K.D_C]].T.copy()
        f_all = st.harm[K.H_FREQ].copy()
        f_c = f_all[:nc]
        period = int(round(fs / f_c.min())) if nc else 0     # one revolution of the lowest harmonic
        rev = feedforward_waveform(f_c, xd[:, 0], xd[:, 1], fs, period) if nc else np.zeros(0)
        return {
            "active": float(st.icfg[K.I_MODE] != K.MODE_OFF),
            "replay": float(st.icfg[K.I_MODE] == K.MODE_REPLAY),
            "log_k": log[:, 0].astype(np.int64),
            "theta_a": log[:, 1:1 + na].copy(),
            "theta_b": log[:, 1 + na:o].copy(),
            "theta_m": log[:, o:o + 2 * nh].reshape(rows, nh, 2).copy(),
            "theta_d_norm": log[:, o + 2 * nh].copy(),
            "eps2": log[:, o + 2 * nh + 1].copy(),
            "u_a": log[:, o + 2 * nh + 2].copy(),
            "final_theta_a": st.vec[:na].copy(),
            "final_theta_b": st.vec[na:2 * na].copy(),
            "final_theta_m": xm,
            "final_theta_d": xd,
            "theta_m_start": st.harm[[K.H_M0S, K.H_M0C]].T.copy(),
            "theta_m_hz": f_all,
            "n_compensated": float(nc),
            "control_started": float(st.cnt[K.K_STARTED]),
            "n_projections_a": float(st.cnt[K.K_NPROJ_A]),
            "n_floored_b": float(st.cnt[K.K_NFLOOR]),
            "max_abs_u_a": float(st.sc[K.S_UAMAX]),
            "feedforward_hz": f_c.copy(),
            "feedforward_re": xd[:, 0].copy(),
            "feedforward_im": xd[:, 1].copy(),
            "feedforward_rev": rev,
            "alpha": float(st.cfg[K.C_ALPHA]),
            "beta": float(st.cfg[K.C_BETA]),
            "fs": fs,
        }


#: Setting S (README, HDD section): the identification that stays within 3 dB / 20 deg of the true loop over
#: the 58 harmonics with the HDD's broadband disturbances on; Table I's alpha and beta.
SETTING_S = {"n_a": 8, "identification": "comb-relative", "synchronous_average": True, "average_memory": 1e6,
             "weight_margin": 0.003, "excitation_emphasis_hz": 1000.0, "excitation_boost": 800.0,
             "excitation_hold_s": 3.0, "excitation_decay_s": 0.5, "identification_stop_s": 3.0}


@register_algorithm
class AFCUnknownPlantV2(AFCUnknownPlant):
    """``afc-unknown-plant`` with setting S as its defaults (the project's tuning, not the seed's Table I).

    An 8th-order closed-loop model (Table I's ``n_A = 5`` cannot fit the 6.1 / 6.5 kHz modes: its best
    fit of that order is 8.5-11 dB off), fitted in relative error on two-revolution synchronous averages
    of a strong high-emphasised excitation during the first 3 s, then frozen; the control rule (24) with
    Table I's ``alpha``, ``beta``. Every parameter can still be set; ``afc-unknown-plant`` keeps the
    seed's Table I.
    """

    name = "afc-unknown-plant-v2"
    summary = ("afc-unknown-plant with setting S: n_a = 8, relative-error fit on synchronous averages of a "
               "strong early excitation, frozen at 3 s (Table I's alpha, beta)")
    defaults = {**AFCUnknownPlant.defaults, **SETTING_S}
    in_default_sweep = False
    not_default_reason = "afc-unknown-plant's setting S for the HDD (make run-hdd); run it by name"
