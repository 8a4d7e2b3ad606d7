"""State of the adaptive narrow-band disturbance observer kernel (private).

The kernel's state is one named tuple of numpy arrays, :class:`ANBDOState`, defined
once here: :func:`make_state` builds it, the stage functions of
:mod:`benchmark.algorithms._anbdo_kernels` read and update its fields by name, and
:meth:`benchmark.algorithms.anbdo.ANBDOBase.info` reads the logs from it. The harness
copies such a state with ``type(state)(*arrays)``.

Scalars are grouped in four small arrays indexed by the constants below: the float
and int parameters ``P`` and ``PI`` (fixed at build time) and the float and int
scalar state ``S`` and ``SI``.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..qfilter import DESIGN_CODES, q_work_size

# ----------------------------------------------------------------------------------------------
# indices of the float parameter array P
P_ALPHA_Q = 0          # alpha of the Q filter
P_QGAIN = 1            # static gain ahead of Q
P_X_LO = 2             # band of the estimates as x = 2 cos(omega): x_lo <= x <= x_hi
P_X_HI = 3
P_LAMBDA0 = 4          # initial forgetting factor after detection
P_LAMBDA_LOW = 5       # forgetting factor after a restart
P_LAMBDA_BAR = 6       # steady-state forgetting factor
P_LAMBDA_RATE = 7      # lambda(k) = bar - rate (bar - lambda(k-1))
P_ALPHA_PAA0 = 8       # alpha of the output-error PAA at its start
P_ALPHA_PAA1 = 9       # ... its final value
P_ALPHA_RATE = 10      # alpha(k) = end - rate (end - alpha(k-1))
P_F0_RLS = 11          # initial adaptation gain of RLS, times 1 / E[w^2]
P_F0_OE = 12           # initial adaptation gain of the OE PAA, times 1 / E[w^2]
P_C_FAST = 13          # EMA coefficient of the detection energy
P_C_FLOOR = 14         # EMA coefficient of the noise-floor estimate
P_C_ERR = 15           # EMA coefficient of the prediction-error monitor
P_THR_ON = 16          # detection: energy > thr_on * floor
P_THR_OFF = 17         # removal: energy < thr_off * floor (for off_hold samples)
P_SWITCH_THR = 18      # RLS -> OE when E[e^2]/E[w^2] < switch_thr (after rls_min)
P_RESTART_THR = 19     # restart when E[e^2]/E[w^2] > restart_thr (after holdoff)
P_GATE_STEP = 20       # gate increment per sample (1 / ramp samples)
P_FS = 21              # sampling rate
P_F_MAX = 22           # largest diagonal of F (covariance bound)
P_C_SLOW = 23          # EMA coefficient of the tone reference of the switch test
P_X_TOL = 24           # RLS converged when max |x - x_ref| < x_tol
P_JUMP = 25            # restart needs E[e^2] > jump * slow E[e^2]
P_C_JREF = 26          # EMA coefficient of the slow error reference
P_C_COMP = 27          # the OE compensator theta_c follows theta_hat at this rate (0: fixed)
P_LAMBDA_OE = 28       # forgetting factor at the start of the OE stage (at most)
P_LAMBDA_TRACK = 29    # rule (iii): forgetting factor while the tones move continuously
P_VEL_ON = 30          # tracking on: |d f_hat / dt| above this (Hz/s) ...
P_VEL_OFF = 31         # tracking off: |d f_hat / dt| below this (Hz/s) ...
P_C_VEL = 32           # EMA coefficient of the drift rate of the estimates
P_LEAD = 33            # while tracking, Q is built at f_hat + lead * d f_hat/dt (lead in s)
P_C_VEL_OFF = 34       # EMA coefficient of the slower drift rate of the tracking-off test
P_ATAB_F0 = 35         # per-tone alpha table: frequency of its first entry (Hz) ...
P_ATAB_DF = 36         # ... and its step (Hz)
P_SET_RS = 37          # alpha rule "set": bound on max |Q Delta / (1 + G C)| (Theorem 1: < 1) ...
P_SET_SMAX = 38        # ... and on max |S| (linear), over the grid of set_resp
P_SET_AMIN = 39        # ... the widest notch (smallest alpha) tried
P_SET_AMAX = 40        # ... the narrowest (largest alpha)
P_SET_DA = 41          # ... alpha step of the search
P_SET_TOL = 42         # ... recomputed when a tone moved more than this (Hz)
P_SET_SLACK = 43       # ... where the narrowest notches exceed a bound, wider ones may raise it this much (x)
P_PSD_SMAX = 44        # alpha rule "psd": bound on the window-averaged |S|^2 (linear power) ...
P_PSD_MARGIN = 45      # ... and on min |1 + Q Delta / (1 + G C)| (distance to instability)
P_ALPHA_SCALE = 46     # every damping Q is built with is this times the one chosen (margin runs; 1: off)
P_PSD_UNC = 47         # alpha rule "psd": relative uncertainty of G the margin must cover (|dG/G| <= this)
P_Q0_ALPHA = 48        # multi-Q: damping of the Q0 blocks (0: each tone's own)
NP_FLOAT = 49

# indices of the int parameter array PI
PI_N = 0               # number of tones
PI_M = 1               # delay compensated by Q
PI_DESIGN = 2          # 0 multi-Q, 1 direct-Q, 2 FIR (benchmark.qfilter.DESIGN_CODES)
PI_NBLK = 3            # number of Q blocks
PI_Q0 = 4              # number of Q0 blocks (multi-Q); FIR: zeros of Q at z = -1
PI_PAA = 5             # 0 RLS only, 1 OE only, 2 two-stage
PI_ADAPT = 6           # 1 adapt, 0 frozen at the initial estimate
PI_WARM = 7            # samples before detection may start
PI_OFF_HOLD = 8        # samples below thr_off before removal
PI_GATE_DELAY = 9      # samples after detection before the gate opens
PI_RLS_MIN = 10        # least samples in RLS before the switch
PI_RLS_MAX = 11        # most samples in RLS before a forced switch
PI_HOLDOFF = 12        # samples after a (re)start before the restart test
PI_Q_UPDATE = 13       # recompute Q every q_update samples
PI_DETECT = 14         # 1 detect, 0 always on (known onset not used: on from sample warm)
PI_NLOG = 15           # rows of the logs
PI_TRACK_ON = 16       # ... for this many samples (tracking on)
PI_TRACK_OFF = 17      # ... for this many samples (tracking off)
PI_PERSIST = 18        # OE: restart when E[e^2]/E[w^2] > restart_thr this long (0: off)
PI_ATAB = 19           # entries of the per-tone alpha table alpha_Q(f) (0: one shared alpha)
PI_LOG_INTERVAL = 20   # samples between two log rows
PI_SET = 21            # alpha rule "set": grid points of set_resp (0: off)
PI_PSD = 22            # alpha rule "psd": half-width of the averaging window in grid points (0: rule off)
PI_ATAB_SETTLED = 23   # 1: the table's dampings only in the OE stage (alpha before), one step per Q update
NP_INT = 24

# indices of the float scalar state S
S_EW = 0               # fast energy of w (detection)
S_FLOOR = 1            # noise floor of w
S_EE = 2               # fast energy of the OE-form prediction error
S_EW2 = 3              # fast energy of w on the error time scale
S_LAMBDA = 4           # forgetting factor
S_ALPHA_PAA = 5        # alpha of the OE PAA
S_GATE = 6             # gate ahead of Q, 0 -> 1 after detection
S_UMAX = 7             # diagnostics: largest |a|
S_EE_SLOW = 8          # slow energy of the prediction error (jump reference)
S_A_PREV = 9           # the algorithm's previous contribution a(k-1)
NS_FLOAT = 10

# indices of the int state SI
SI_K = 0               # sample counter
SI_DET = 1             # detection flag
SI_STAGE = 2           # 0 idle, 1 RLS, 2 OE
SI_T_STAGE = 3         # samples in the current stage
SI_T_DET = 4           # samples since detection
SI_OFF_CNT = 5         # samples below the removal threshold
SI_N_RESTART = 6       # number of restarts
SI_N_SWITCH = 7        # number of RLS -> OE switches
SI_N_DETECT = 8        # number of detections
SI_N_PROJ = 9          # number of projections
SI_Q_CNT = 10          # samples since the last Q update
SI_TRACK = 11          # 1 while the tones are tracked (rule iii)
SI_TRACK_CNT = 12      # samples the tracking on/off condition has held
SI_PERSIST_CNT = 13    # samples the OE error ratio has stayed above restart_thr
SI_N_TRACK = 14        # number of tracking episodes
SI_N_ALPHA = 15        # alpha rules 'set' / 'psd': number of times the dampings were chosen
NS_INT = 16

DESIGNS = dict(DESIGN_CODES)
PAAS = {"rls": 0, "oe": 1, "two-stage": 2}
STAGE_NAMES = ("idle", "rls", "oe")
MAX_TONES = 8
"""Largest number of tones the kernel supports (closed-form roots up to 3, QR beyond)."""

# ----------------------------------------------------------------------------------------------
STATE_FIELDS = (
    # scalars: parameters and state (index constants above)
    "P", "PI", "S", "SI",
    # signal paths: sections and their states
    "g_sos", "g_st",      # G_n from u(k-1): G_n u(k)                 (no baseline controller)
    "ta_sos", "ta_st",    # T_a = G_n / (1 + G_n C) from a(k-1)        (baseline controller C)
    "bp_sos", "bp_st",    # band-pass prefilter of the adaptation signal
    "m_sos", "m_st",      # nominal inverse M
    "dm_sos", "dm_st",    # z^-(m-1) from u(k-1): u(k-m)
    # parameter adaptation
    "theta",              # adapted parameters a_1..a_n of A(z^-1)
    "F",                  # adaptation gain (n, n)
    "w_hist",             # w(k) ... w(k-2n)
    "e_hist",             # a posteriori OE error e(k-1) ... e(k-2n) (index 0 unused)
    "phi", "f_phi",       # regressor and F phi
    "phi_c",              # OE: the compensator's part of the regressor
    "theta_c",            # OE: fixed compensator
    "alpha_pow",          # powers 1, alpha, ... alpha^2n of the OE alpha
    "x",                  # tones as x_i = 2 cos(omega_i), descending (ascending frequency)
    "x_ref",              # slow mean of x (switch test)
    "apoly",              # A(z^-1) of the current tones (scratch of the projection)
    "roots_work",         # scratch of the root map for n > 3 (_anbdo_tones.roots_x)
    # tones and drift (rule iii)
    "f_hz",               # current estimates (Hz)
    "drift_hz_s",         # drift rate of the estimates (Hz/s), fast EMA
    "drift_slow_hz_s",    # ... slow EMA (tracking-off test)
    "x_q",                # tones Q is built for while tracking (with lead)
    # Q filter
    "qnum", "qden",       # block numerators (nblk, L), per-block per-tone denominators (nblk, n, 2)
    "q_in", "q_out",      # block input histories (nblk, L), section states (nblk, n, 2)
    "q_work",             # scratch of benchmark.qfilter.q_coefficients
    "alpha_q",            # per-tone alphas of Q
    "aq_poly",            # A_Q with the per-tone alphas
    "alpha_tab",          # table alpha_Q(f) (its first PI[PI_ATAB] entries)
    "set_resp",           # alpha rule "set": rows w, z^-1, z^-m, Delta, 1 + G C on a grid (complex)
    "set_f",              # ... tones (Hz) the alphas were chosen for; scratch of the tones Q is built at
    "set_target",         # ... the alphas chosen (alpha_q moves to them by one step per Q update)
    # logs, one row every log_interval samples
    "log_f", "log_th", "log_stage", "log_lam", "log_det", "log_gate",
    "log_tracking", "log_drift", "log_alpha_q",
)

ANBDOState = namedtuple("ANBDOState", STATE_FIELDS)
"""The kernel state: one named tuple of numpy arrays (fields :data:`STATE_FIELDS`)."""


def delay_rows(d: int) -> np.ndarray:
    """Sections of a pure delay ``z^-d`` (an identity row for ``d = 0``)."""
    rows = []
    while d >= 2:
        rows.append([0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
        d -= 2
    if d == 1:
        rows.append([0.0, 1.0, 0.0, 1.0, 0.0, 0.0])
    if not rows:
        rows.append([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    return np.array(rows, dtype=float)


def with_delay(sos: np.ndarray, d: int) -> np.ndarray:
    """``z^-d * sos`` as one section array."""
    sos = np.atleast_2d(np.asarray(sos, dtype=float))
    return np.ascontiguousarray(sos if d == 0 else np.vstack([delay_rows(d), sos]))


def _no_sections() -> np.ndarray:
    return np.zeros((0, 6))


def make_state(*, P, PI, g_sos, m_sos, dm_sos, bp_sos, theta0, ta_sos=None, atab=None,
               set_resp=None) -> ANBDOState:
    """A fresh kernel state.

    Parameters
    ----------
    P, PI : numpy.ndarray
        Float and int parameters (index constants of this module); ``PI[PI_NLOG]``
        sets the rows of the logs.
    g_sos, m_sos, dm_sos, bp_sos : numpy.ndarray
        Sections of ``G_n`` (from ``u(k-1)``), of ``M``, of ``z^-(m-1)`` and of the
        prefilter (no rows: off).
    theta0 : numpy.ndarray
        Initial parameters.
    ta_sos : numpy.ndarray, optional
        Sections of ``T_a = G_n / (1 + G_n C)`` from ``a(k-1)``; given (with rows) when
        the plant has a baseline controller.
    atab : numpy.ndarray, optional
        Per-tone alpha table (``PI[PI_ATAB]`` entries); ``None`` for one shared alpha.
    set_resp : numpy.ndarray, optional
        Alpha rules "set" and "psd": complex rows ``w``, ``z^-1``, ``z^-m``, ``Delta``,
        ``1 + G C`` on ``PI[PI_SET]`` grid points; ``None`` when the rule is off. Rule "psd"
        adds row 5 (the averaging window's weights in its first ``2 PI[PI_PSD] + 1``
        entries, then scratch for the tones' averaged ``|S|^2``) and row 6 (scratch: ``|S|^2``
        on the grid).

    Returns
    -------
    ANBDOState
    """
    n = int(PI[PI_N])
    m = int(PI[PI_M])
    nblk = int(PI[PI_NBLK])
    n_log = int(PI[PI_NLOG])
    nn = 2 * n
    nz = int(PI[PI_Q0]) if int(PI[PI_DESIGN]) == DESIGN_CODES["fir"] else 0   # FIR: zeros at z = -1
    width = nn + 1 + nz
    ta_sos = _no_sections() if ta_sos is None else np.ascontiguousarray(ta_sos, dtype=float)
    n_tab = int(PI[PI_ATAB]) if atab is not None else 0
    alpha_tab = np.zeros(max(n_tab, 1))
    if n_tab > 0:
        alpha_tab[:n_tab] = np.asarray(atab, dtype=float)[:n_tab]
    theta0 = np.asarray(theta0, dtype=float)

    def states(sos):
        return np.zeros((sos.shape[0], 2))

    fields = dict(
        P=np.asarray(P, dtype=float).copy(), PI=np.asarray(PI, dtype=np.int64).copy(),
        S=np.zeros(NS_FLOAT), SI=np.zeros(NS_INT, np.int64),
        g_sos=g_sos, g_st=states(g_sos), ta_sos=ta_sos, ta_st=states(ta_sos),
        bp_sos=bp_sos, bp_st=states(bp_sos), m_sos=m_sos, m_st=states(m_sos),
        dm_sos=dm_sos, dm_st=states(dm_sos),
        theta=theta0.copy(), F=np.zeros((n, n)), w_hist=np.zeros(nn + 1), e_hist=np.zeros(nn + 1),
        phi=np.zeros(n), f_phi=np.zeros(n), phi_c=np.zeros(n), theta_c=theta0.copy(),
        alpha_pow=np.zeros(nn + 1), x=np.zeros(n), x_ref=np.zeros(n), apoly=np.zeros(2 * (nn + 1)),
        roots_work=np.zeros((n + 4, n + 1)),
        f_hz=np.zeros(n), drift_hz_s=np.zeros(n), drift_slow_hz_s=np.zeros(n), x_q=np.zeros(n),
        qnum=np.zeros((nblk, width)), qden=np.zeros((nblk, n, 2)), q_in=np.zeros((nblk, width)),
        q_out=np.zeros((nblk, n, 2)), q_work=np.zeros(q_work_size(n, m, nz)),
        alpha_q=np.zeros(n), aq_poly=np.zeros(nn + 1), alpha_tab=alpha_tab,
        set_resp=(np.zeros((5, 1), complex) if set_resp is None else
                  np.ascontiguousarray(set_resp, dtype=complex)),
        set_f=np.full(2 * n, -1.0), set_target=np.zeros(n),
        log_f=np.zeros((n_log, n)), log_th=np.zeros((n_log, n)), log_stage=np.zeros(n_log),
        log_lam=np.zeros(n_log), log_det=np.zeros(n_log), log_gate=np.zeros(n_log),
        log_tracking=np.zeros(n_log), log_drift=np.zeros(n_log), log_alpha_q=np.zeros((n_log, n)),
    )
    return ANBDOState(**fields)
