"""Numba kernel and design helpers of the adaptive narrow-band disturbance observer.

Private module (not auto-registered): :mod:`benchmark.algorithms.anbdo` builds the
state with :func:`make_state` and runs :func:`anbdo_step` through the harness.

Per sample (Chen & Tomizuka 2013, Fig. 2; 2015, Fig. 7)::

    d_hat(k) = y(k) - G_n u(k)                 output-level disturbance estimate
    w(k)     = BP (1/(1 + G_n C)) d_hat(k)      adaptation signal
    r(k)     = M y(k) - u(k - m)               observer signal (M = nominal inverse)
    c(k)     = Q(theta_hat) [g(k) q_gain r(k)] Q filter, gate g ramps 0 -> 1 on detection
    a(k)     = -c(k)                           so that u = -C y - c

Everything the step needs is packed in one flat tuple of numpy arrays (see
``make_state``); parameters are in the float array ``P`` and the int array ``PI``
at the fixed indices below, so the step is one ``@njit`` function without Python
objects and without allocation.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from ..lti import sos_step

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
P_C_SLOW = 23          # EMA coefficient of the slow error reference and of the tone reference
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
NP_FLOAT = 37

# indices of the int parameter array PI
PI_N = 0               # number of tones
PI_M = 1               # delay compensated by Q
PI_DESIGN = 2          # 0 multi-Q, 1 direct-Q, 2 FIR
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
PI_NLOG = 15           # length of the logs
PI_TRACK_ON = 16       # ... for this many samples (tracking on)
PI_TRACK_OFF = 17      # ... for this many samples (tracking off)
PI_PERSIST = 18        # OE: restart when E[e^2]/E[w^2] > restart_thr this long (0: off)
PI_ATAB = 19           # entries of the per-tone alpha table alpha_Q(f) (0: one shared alpha)
NP_INT = 20

# indices of the float scalar state S
S_EW = 0               # fast energy of w (detection)
S_FLOOR = 1            # noise floor of w
S_EE = 2               # fast energy of the OE-form prediction error
S_EW2 = 3              # fast energy of w on the error time scale
S_LAMBDA = 4
S_ALPHA_PAA = 5
S_GATE = 6
S_UMAX = 7             # diagnostics: largest |a|
S_EE_SLOW = 8          # slow energy of the prediction error (jump reference)
NS_FLOAT = 9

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
NS_INT = 15

DESIGNS = {"multi": 0, "direct": 1, "fir": 2}
PAAS = {"rls": 0, "oe": 1, "two-stage": 2}
STAGE_NAMES = ("idle", "rls", "oe")


# ----------------------------------------------------------------------------------------------
# small numerical helpers (compiled, no allocation)
@numba.njit(cache=True)
def _roots_x(theta, n, x):
    """Roots ``x_i = 2 cos(omega_i)`` of the disturbance polynomial of ``theta``.

    ``A(z^-1) = z^-n prod (s - x_i)`` with ``s = z + z^-1``; the polynomial in ``s``
    follows from the mirror-symmetric coefficients. Writes ``x`` (unsorted) and
    returns 1 when every root is real, 0 when a complex pair was replaced by its
    real part (an invalid ``theta``).
    """
    if n == 1:
        x[0] = -theta[0]
        return 1
    if n == 2:
        b = theta[0]
        c = theta[1] - 2.0
        disc = b * b - 4.0 * c
        if disc >= 0.0:
            sq = math.sqrt(disc)
            x[0] = 0.5 * (-b + sq)
            x[1] = 0.5 * (-b - sq)
            return 1
        x[0] = -0.5 * b
        x[1] = -0.5 * b
        return 0
    # n == 3: s^3 + a1 s^2 + (a2 - 3) s + (a3 - 2 a1)
    b = theta[0]
    c = theta[1] - 3.0
    d = theta[2] - 2.0 * theta[0]
    p = c - b * b / 3.0
    q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d
    shift = -b / 3.0
    disc = 4.0 * p * p * p + 27.0 * q * q
    if disc <= 0.0 and p < 0.0:
        r = 2.0 * math.sqrt(-p / 3.0)
        arg = 3.0 * q / (p * r)          # = (3q / 2p) sqrt(-3/p)
        arg = min(1.0, max(-1.0, arg))
        phi = math.acos(arg) / 3.0
        # cos(phi - 2 pi i / 3) from one cos and one sin (phi in [0, pi/3])
        cp = math.cos(phi)
        sp = math.sqrt(max(0.0, 1.0 - cp * cp))
        h = 0.8660254037844386 * sp         # sin(2 pi / 3) sin(phi)
        x[0] = r * cp + shift
        x[1] = r * (-0.5 * cp + h) + shift
        x[2] = r * (-0.5 * cp - h) + shift
        return 1
    if p == 0.0 and q == 0.0:
        x[0] = shift
        x[1] = shift
        x[2] = shift
        return 1
    sd = math.sqrt(max(disc / 108.0, 0.0))   # sqrt(q^2/4 + p^3/27)
    u1 = -0.5 * q + sd
    u2 = -0.5 * q - sd
    t = math.copysign(abs(u1) ** (1.0 / 3.0), u1) + math.copysign(abs(u2) ** (1.0 / 3.0), u2)
    x[0] = t + shift
    x[1] = -0.5 * t + shift
    x[2] = -0.5 * t + shift
    return 0


@numba.njit(cache=True)
def _theta_from_x(x, n, theta, apoly):
    """Expand ``prod (1 - x_i z^-1 + z^-2)`` into ``apoly`` and ``theta = a_1..a_n``."""
    for j in range(2 * n + 1):
        apoly[j] = 0.0
    apoly[0] = 1.0
    deg = 0
    for i in range(n):
        xi = x[i]
        for j in range(deg + 2, -1, -1):
            v = apoly[j]
            if j >= 1:
                v -= xi * apoly[j - 1]
            if j >= 2:
                v += apoly[j - 2]
            apoly[j] = v
        deg += 2
    for i in range(n):
        theta[i] = apoly[i + 1]


@numba.njit(cache=True)
def _project(theta, n, x, x_lo, x_hi, apoly):
    """Roots of ``theta`` clipped to the band, sorted by frequency; ``theta`` re-expanded
    from them when a root was complex or out of band. Returns 1 when projected."""
    real = _roots_x(theta, n, x)
    moved = 1 - real
    for i in range(n):
        v = x[i]
        if v < x_lo:
            x[i] = x_lo
            moved = 1
        elif v > x_hi:
            x[i] = x_hi
            moved = 1
    # insertion sort, descending x = ascending frequency
    for i in range(1, n):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] < v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v
    if moved:
        _theta_from_x(x, n, theta, apoly)
    return moved


@numba.njit(cache=True)
def _aq_poly(x, aq, n, out):
    """Expand ``A_Q = prod (1 - alpha_i x_i z^-1 + alpha_i^2 z^-2)`` into ``out`` (2n + 1)."""
    for j in range(2 * n + 1):
        out[j] = 0.0
    out[0] = 1.0
    deg = 0
    for i in range(n):
        c1 = aq[i] * x[i]
        c2 = aq[i] * aq[i]
        for j in range(deg + 2, -1, -1):
            v = out[j]
            if j >= 1:
                v -= c1 * out[j - 1]
            if j >= 2:
                v += c2 * out[j - 2]
            out[j] = v
        deg += 2


@numba.njit(cache=True)
def _alpha_lookup(tab, f0, df, f, size):
    """Linear interpolation of the table ``tab[:size]`` (entries at ``f0 + j df``) at ``f`` (clamped)."""
    t = (f - f0) / df
    last = size - 1
    if t <= 0.0 or last == 0:
        return tab[0]
    if t >= last:
        return tab[last]
    j = int(t)
    fr = t - j
    return tab[j] + fr * (tab[j + 1] - tab[j])


@numba.njit(cache=True)
def _q_coefficients(x, n, m, design, nq0, alpha, apoly, qnum, qden, work):
    """Coefficients of the Q cascade from the tones ``x_i = 2 cos(omega_i)``.

    ``qnum[b, :]`` is the FIR numerator of block ``b`` (ascending z^-1); every IIR
    block shares the per-tone denominators ``qden[i] = (-alpha x_i, alpha^2)``.
    multi-Q: ``m`` blocks Q1 (b_{i-1} = (alpha^i - 1) a_i) then ``nq0`` blocks Q0
    (b_i = (alpha^i - alpha^n) a_i); direct-Q: B_Q of ``K A + z^-m B_Q = A(alpha z^-1)``;
    FIR: ``(1 - K A) / z^-m`` with ``K = [1/A]_m``.
    """
    _theta_from_x(x, n, work, apoly)   # work[:n] (no view)
    for i in range(n):
        qden[i, 0] = -alpha * x[i]
        qden[i, 1] = alpha * alpha
    for b in range(qnum.shape[0]):     # qnum[:, :] = 0 without a view
        for j in range(qnum.shape[1]):
            qnum[b, j] = 0.0
    if design == 0:
        _multi_q_numerators(n, m, nq0, alpha, apoly, qnum)
    else:
        _diophantine_numerator(n, m, design, nq0, alpha, apoly, qnum, work, 0, apoly)


@numba.njit(cache=True)
def _q_coefficients_per_tone(x, n, m, design, nq0, alpha, apoly, qnum, qden, work, per_tone, aq, aqpoly):
    """:func:`_q_coefficients` with per-tone alphas (``per_tone = 1``, else the shared alpha).

    ``qnum[b, :]`` is the FIR numerator of block ``b`` (ascending z^-1); every IIR
    block shares the per-tone denominators ``qden[i] = (-alpha x_i, alpha^2)``.
    multi-Q: ``m`` blocks Q1 (b_{i-1} = (alpha^i - 1) a_i) then ``nq0`` blocks Q0
    (b_i = (alpha^i - alpha^n) a_i); direct-Q: B_Q of ``K A + z^-m B_Q = A(alpha z^-1)``;
    FIR: ``(1 - K A) / z^-m`` with ``K = [1/A]_m``.

    ``per_tone = 1``: tone ``i`` has its own damping ``aq[i]``, ``A_Q = prod (1 - 2 aq_i
    cos w_i z^-1 + aq_i^2 z^-2)`` (expanded into ``aqpoly``) replaces ``A(alpha z^-1)``:
    ``z^-1 Q1 = 1 - A/A_Q`` (b_{i-1} = c_i - a_i, c_i the coefficients of A_Q) and
    ``Q0 = 1 - k0 A/A_Q`` with ``k0 = prod aq_i`` (b_i = c_i - k0 a_i); both are exact
    at every tone for any ``aq``. With equal ``aq_i = alpha`` this is the shared-alpha
    filter (``per_tone = 0`` keeps that code path, bit for bit).
    """
    deg = 2 * n
    _theta_from_x(x, n, work, apoly)   # work[:n] (no view)
    if per_tone == 1:
        _aq_poly(x, aq, n, aqpoly)
        for i in range(n):
            qden[i, 0] = -aq[i] * x[i]
            qden[i, 1] = aq[i] * aq[i]
    else:
        for i in range(n):
            qden[i, 0] = -alpha * x[i]
            qden[i, 1] = alpha * alpha
    for b in range(qnum.shape[0]):     # qnum[:, :] = 0 without a view
        for j in range(qnum.shape[1]):
            qnum[b, j] = 0.0
    if design == 0 and per_tone == 1:
        k0 = 1.0
        for i in range(n):
            k0 *= aq[i]
        for i in range(deg + 1):
            if i >= 1:
                for b in range(m):
                    qnum[b, i - 1] = aqpoly[i] - apoly[i]
            for b in range(m, m + nq0):
                qnum[b, i] = aqpoly[i] - k0 * apoly[i]
        return
    if design == 0:
        _multi_q_numerators(n, m, nq0, alpha, apoly, qnum)
    else:
        _diophantine_numerator(n, m, design, nq0, alpha, apoly, qnum, work, per_tone, aqpoly)


@numba.njit(cache=True)
def _multi_q_numerators(n, m, nq0, alpha, apoly, qnum):
    """Shared-alpha multi-Q numerators: Q1 b_{i-1} = (alpha^i - 1) a_i, Q0 b_i = (alpha^i - alpha^n) a_i."""
    deg = 2 * n
    pw = 1.0
    an = alpha ** n
    for i in range(deg + 1):
        if i >= 1:
            for b in range(m):
                qnum[b, i - 1] = (pw - 1.0) * apoly[i]
        for b in range(m, m + nq0):
            qnum[b, i] = 0.0 if i == n else (pw - an) * apoly[i]
        pw *= alpha


@numba.njit(cache=True)
def _diophantine_numerator(n, m, design, nq0, alpha, apoly, qnum, work, per_tone, aqpoly):
    """Direct-Q (``design = 1``) or FIR (``design = 2``) numerator ``qnum[0]``.

    The target ``T`` is ``A_Q`` (``aqpoly`` when ``per_tone = 1``, else ``A(alpha z^-1)``)
    for direct-Q and 1 for FIR; ``K`` is the first ``m`` terms of ``T/A`` and
    ``B = (T - K A) / z^-m``.
    """
    deg = 2 * n
    # target polynomial T: A(alpha z^-1) (direct) or 1 (FIR); K = first m terms of T/A
    tgt = work[n:n + deg + 1 + m]
    kk = work[n + deg + 1 + m:n + deg + 1 + 2 * m]
    pw = 1.0
    for i in range(deg + 1 + m):
        tgt[i] = 0.0
    for i in range(deg + 1):
        if design == 1:
            tgt[i] = aqpoly[i] if per_tone == 1 else apoly[i] * pw
        else:
            tgt[i] = 1.0 if i == 0 else 0.0
        pw *= alpha
    for j in range(m):
        acc = tgt[j]
        for i in range(1, min(j, deg) + 1):
            acc -= apoly[i] * kk[j - i]
        kk[j] = acc
    klen = m
    qlen = deg
    if design == 2 and nq0 > 0:
        # FIR with nz = nq0 zeros of Q at z = -1 (low-pass Q): K = K0 + z^-m R, R of
        # degree nz - 1, so that 1 - K A = z^-m Q still holds and d^j/dv^j (1 - K A) = 0
        # at v = z^-1 = -1 for j < nz (a small linear system per update).
        nz = nq0
        kk = work[n + deg + 1 + m:n + deg + 1 + 2 * m + nz]
        mx = work[n + deg + 1 + 2 * m + nz:n + deg + 1 + 2 * m + nz + nz * nz]
        rhs = work[n + deg + 1 + 2 * m + nz + nz * nz:n + deg + 1 + 2 * m + 2 * nz + nz * nz]
        for d in range(nz):
            acc = 1.0 if d == 0 else 0.0
            for j in range(d, m + deg):
                c = 0.0
                for i in range(m):
                    if 0 <= j - i <= deg:
                        c += kk[i] * apoly[j - i]
                acc -= c * _dfact(j, d)
            rhs[d] = acc
            for r in range(nz):
                acc = 0.0
                for i in range(deg + 1):
                    j = m + r + i
                    if j >= d:
                        acc += apoly[i] * _dfact(j, d)
                mx[d * nz + r] = acc
        _solve_small(mx, rhs, nz)
        for r in range(nz):
            kk[m + r] = rhs[r]
        klen = m + nz
        qlen = deg + nz
    # B = (T - K A) shifted by m
    for j in range(qlen):
        idx = j + m
        acc = tgt[idx] if idx <= deg else 0.0
        for i in range(klen):
            if 0 <= idx - i <= deg:
                acc -= kk[i] * apoly[idx - i]
        qnum[0, j] = acc


@numba.njit(cache=True)
def _dfact(j, d):
    """d-th derivative of v^j at v = -1: j (j-1) ... (j-d+1) (-1)^(j-d)."""
    f = 1.0
    for t in range(d):
        f *= j - t
    return f if (j - d) % 2 == 0 else -f


@numba.njit(cache=True)
def _solve_small(a, b, nz):
    """Solve the nz x nz system ``a`` (row-major, flat) x = b in place (partial pivoting)."""
    for c in range(nz):
        piv = c
        for r in range(c + 1, nz):
            if abs(a[r * nz + c]) > abs(a[piv * nz + c]):
                piv = r
        if piv != c:
            for j in range(nz):
                t = a[c * nz + j]
                a[c * nz + j] = a[piv * nz + j]
                a[piv * nz + j] = t
            t = b[c]
            b[c] = b[piv]
            b[piv] = t
        dia = a[c * nz + c]
        if dia == 0.0:
            dia = 1e-300
        for r in range(c + 1, nz):
            f = a[r * nz + c] / dia
            for j in range(c, nz):
                a[r * nz + j] -= f * a[c * nz + j]
            b[r] -= f * b[c]
    for c in range(nz - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, nz):
            acc -= a[c * nz + j] * b[j]
        dia = a[c * nz + c]
        b[c] = acc / (dia if dia != 0.0 else 1e-300)


@numba.njit(cache=True)
def _q_filter(r, n, nblk, iir, qnum, qden, qx, qy):
    """Run the Q cascade one sample: per block FIR numerator on its input history,
    then the per-tone all-pole sections (direct form, states kept across updates)."""
    L = qx.shape[1]
    v = r
    for b in range(nblk):
        for j in range(L - 1, 0, -1):
            qx[b, j] = qx[b, j - 1]
        qx[b, 0] = v
        acc = 0.0
        for j in range(L):
            acc += qnum[b, j] * qx[b, j]
        if iir:
            for i in range(n):
                out = acc - qden[i, 0] * qy[b, i, 0] - qden[i, 1] * qy[b, i, 1]
                qy[b, i, 1] = qy[b, i, 0]
                qy[b, i, 0] = out
                acc = out
        v = acc
    return v


# ----------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def anbdo_step(state, k_loop, y, u_prev):
    """One sample of the adaptive NBDO: returns the contribution ``a(k) = -c(k)``."""
    (P, PI, S, SI, g_sos, g_st, m_sos, m_st, dm_sos, dm_st, s0_sos, s0_st, bp_sos, bp_st,
     theta, F, wh, eh, x, apoly, qnum, qden, qx, qy, phi, fphi, phic, thc, work, xref,
     aux, log_f, log_th, log_stage, log_lam, log_det, log_gate, log_trk) = state
    # The rows of aux are indexed in place, aux[r, i], not bound to row views: every array
    # variable costs numba an atomic reference-count pair per call (about 10 ns each), and
    # these eight were a large share of the per-sample cost. Rows passed to a helper are
    # taken at the call.
    #   aux[0] vel     drift rate of the estimates (Hz/s), fast EMA
    #   aux[1] vslow   ... slow EMA (tracking-off test)
    #   aux[2] fcur    current estimates (Hz)
    #   aux[3] xq      tones of Q while tracking (with lead)
    #   aux[4] apw     powers of the OE alpha
    #   aux[5] aqpoly  A_Q with per-tone alphas
    #   aux[6] aq      per-tone alphas of Q
    #   aux[7] atab    table alpha_Q(f) (its first PI_ATAB entries)
    n = PI[PI_N]
    nn = 2 * n
    k = SI[SI_K]

    # --- signals: disturbance estimate, adaptation signal, observer signal -----------------
    gu = sos_step(g_sos, g_st, u_prev)               # G_n u(k) (one delay is u(k-1))
    dhat = y - gu
    w0 = sos_step(s0_sos, s0_st, dhat) if s0_sos.shape[0] > 0 else dhat
    w = sos_step(bp_sos, bp_st, w0) if bp_sos.shape[0] > 0 else w0
    r = sos_step(m_sos, m_st, y) - sos_step(dm_sos, dm_st, u_prev)   # M y(k) - u(k-m)

    for j in range(nn, 0, -1):
        wh[j] = wh[j - 1]
    wh[0] = w

    # --- detection of the disturbance from the energy of w ----------------------------------
    w2 = w * w
    S[S_EW] += P[P_C_FAST] * (w2 - S[S_EW])
    S[S_EW2] += P[P_C_ERR] * (w2 - S[S_EW2])
    rising = False
    if k < PI[PI_WARM]:
        c_init = max(P[P_C_FLOOR], 1.0 / (k + 1.0))
        S[S_FLOOR] += c_init * (w2 - S[S_FLOOR])
    elif PI[PI_DETECT] == 0:
        if SI[SI_DET] == 0:
            SI[SI_DET] = 1
            rising = True
    elif SI[SI_DET] == 0:
        if S[S_EW] > P[P_THR_ON] * S[S_FLOOR]:
            SI[SI_DET] = 1
            rising = True
        else:
            S[S_FLOOR] += P[P_C_FLOOR] * (w2 - S[S_FLOOR])
    else:
        if S[S_EW] < P[P_THR_OFF] * S[S_FLOOR]:
            SI[SI_OFF_CNT] += 1
            if SI[SI_OFF_CNT] >= PI[PI_OFF_HOLD]:
                SI[SI_DET] = 0
                SI[SI_STAGE] = 0
        else:
            SI[SI_OFF_CNT] = 0
    det = SI[SI_DET]
    ew_norm = max(S[S_EW], 1e-300)
    if rising:
        SI[SI_N_DETECT] += 1
        SI[SI_T_DET] = 0
        SI[SI_OFF_CNT] = 0
        SI[SI_T_STAGE] = 0
        SI[SI_STAGE] = 1 if PI[PI_PAA] != 1 else 2
        S[S_LAMBDA] = P[P_LAMBDA0]
        S[S_ALPHA_PAA] = P[P_ALPHA_PAA0]
        f0 = (P[P_F0_RLS] if SI[SI_STAGE] == 1 else P[P_F0_OE]) / ew_norm
        F[:, :] = 0.0
        for i in range(n):
            F[i, i] = f0
            thc[i] = theta[i]
        S[S_EE] = 0.0
        S[S_EE_SLOW] = 0.0
        S[S_EW2] = S[S_EW]
        for i in range(n):
            xref[i] = x[i]
            aux[0, i] = 0.0
            aux[1, i] = 0.0
        SI[SI_TRACK] = 0
        SI[SI_TRACK_CNT] = 0
        SI[SI_PERSIST_CNT] = 0

    # --- parameter adaptation ----------------------------------------------------------------
    alpha = S[S_ALPHA_PAA]
    stage = SI[SI_STAGE]
    aux[4, 0] = 1.0
    for i in range(1, nn + 1):
        aux[4, i] = aux[4, i - 1] * alpha
    if det == 1 and PI[PI_ADAPT] == 1 and stage > 0:
        lam = S[S_LAMBDA]
        if stage == 1:      # RLS on A(q^-1) w, eqs. (24)-(26)
            for i in range(1, n):
                phi[i - 1] = wh[i] + wh[nn - i]
            phi[n - 1] = wh[n]
            eps = -(wh[0] + wh[nn])
            for i in range(n):
                eps -= phi[i] * theta[i]
        else:               # output-error PAA with fixed compensator, eqs. (27)-(29)
            for i in range(1, n):
                phic[i - 1] = aux[4, i] * eh[i] + aux[4, nn - i] * eh[nn - i]
                phi[i - 1] = wh[i] + wh[nn - i] - phic[i - 1]
            an = aux[4, n]
            phi[n - 1] = wh[n] - an * eh[n]
            phic[n - 1] = an * eh[n]
            a2n = aux[4, nn]
            eo = wh[0] + wh[nn] - a2n * eh[nn]
            for i in range(n):
                eo += phi[i] * theta[i]
            eps = eo + a2n * eh[nn]
            for i in range(n):
                eps += phic[i] * thc[i]
            eps = -eps      # update along -phi
        den = lam
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += F[i, j] * phi[j]
            fphi[i] = acc
            den += phi[i] * acc
        gain = eps / (1.0 + (den - lam))
        for i in range(n):
            theta[i] += fphi[i] * gain
        inv_lam = 1.0 / lam
        for i in range(n):
            for j in range(n):
                F[i, j] = (F[i, j] - fphi[i] * fphi[j] / den) * inv_lam
        fmax = P[P_F_MAX] / ew_norm
        for i in range(n):
            if F[i, i] > fmax:      # bounded covariance (forgetting without excitation)
                sc = fmax / F[i, i]
                for j in range(n):
                    F[i, j] *= sc
                    F[j, i] *= sc
        SI[SI_N_PROJ] += _project(theta, n, x, P[P_X_LO], P[P_X_HI], apoly)
        lam_t = P[P_LAMBDA_TRACK] if SI[SI_TRACK] == 1 else P[P_LAMBDA_BAR]
        S[S_LAMBDA] = lam_t - P[P_LAMBDA_RATE] * (lam_t - lam)
        # drift rate of the estimates (Hz/s), for rule (iii)
        to_hz = P[P_FS] / (2.0 * math.pi)
        for i in range(n):
            fi = math.acos(min(2.0, max(-2.0, x[i])) / 2.0) * to_hz
            aux[0, i] += P[P_C_VEL] * ((fi - aux[2, i]) * P[P_FS] - aux[0, i])
            aux[1, i] += P[P_C_VEL_OFF] * (aux[0, i] - aux[1, i])
            aux[2, i] = fi
        if stage == 2:
            S[S_ALPHA_PAA] = P[P_ALPHA_PAA1] - P[P_ALPHA_RATE] * (P[P_ALPHA_PAA1] - alpha)
            for i in range(n):
                thc[i] += P[P_C_COMP] * (theta[i] - thc[i])
        SI[SI_T_STAGE] += 1
    else:
        if k == 0:
            _project(theta, n, x, P[P_X_LO], P[P_X_HI], apoly)
        to_hz = P[P_FS] / (2.0 * math.pi)
        for i in range(n):
            aux[2, i] = math.acos(min(2.0, max(-2.0, x[i])) / 2.0) * to_hz
            aux[0, i] = 0.0
            aux[1, i] = 0.0

    # --- a posteriori OE-form error e = A(theta)/A(theta, alpha) w (monitor and OE history) ----
    e = wh[0] + wh[nn] - aux[4, nn] * eh[nn]
    for i in range(1, n):
        e += theta[i - 1] * (wh[i] + wh[nn - i] - aux[4, i] * eh[i] - aux[4, nn - i] * eh[nn - i])
    e += theta[n - 1] * (wh[n] - aux[4, n] * eh[n])
    for j in range(nn, 1, -1):
        eh[j] = eh[j - 1]
    eh[1] = e
    S[S_EE] += P[P_C_ERR] * (e * e - S[S_EE])
    S[S_EE_SLOW] += P[P_C_JREF] * (S[S_EE] - S[S_EE_SLOW])
    dev = 0.0
    for i in range(n):
        xref[i] += P[P_C_SLOW] * (x[i] - xref[i])
        dev = max(dev, abs(x[i] - xref[i]))

    # --- switching and restart -----------------------------------------------------------------
    vmax = 0.0
    vsmax = 0.0
    for i in range(n):
        vmax = max(vmax, abs(aux[0, i]))
        vsmax = max(vsmax, abs(aux[1, i]))
    if det == 1 and PI[PI_ADAPT] == 1 and SI[SI_STAGE] > 0 and PI[PI_TRACK_ON] > 0:
        # rule (iii): the estimates drift steadily -> tracking (RLS, lambda_track < 1)
        stage = SI[SI_STAGE]
        if SI[SI_TRACK] == 0:
            if SI[SI_T_STAGE] >= PI[PI_HOLDOFF] and vmax > P[P_VEL_ON]:
                SI[SI_TRACK_CNT] += 1
            else:
                SI[SI_TRACK_CNT] = 0
            if SI[SI_TRACK_CNT] >= PI[PI_TRACK_ON]:
                SI[SI_TRACK] = 1
                SI[SI_TRACK_CNT] = 0
                SI[SI_N_TRACK] += 1
                S[S_LAMBDA] = min(S[S_LAMBDA], P[P_LAMBDA_TRACK])
                if stage == 2 and PI[PI_PAA] == 2:
                    SI[SI_STAGE] = 1
                    SI[SI_T_STAGE] = 0
                    S[S_ALPHA_PAA] = P[P_ALPHA_PAA0]
                    f0 = P[P_F0_RLS] / max(S[S_EW2], 1e-300)
                    F[:, :] = 0.0
                    for i in range(n):
                        F[i, i] = f0
        else:
            if vsmax < P[P_VEL_OFF]:
                SI[SI_TRACK_CNT] += 1
            else:
                SI[SI_TRACK_CNT] = 0
            if SI[SI_TRACK_CNT] >= PI[PI_TRACK_OFF]:
                SI[SI_TRACK] = 0
                SI[SI_TRACK_CNT] = 0
    elif det == 0:
        SI[SI_TRACK] = 0
        SI[SI_TRACK_CNT] = 0
    tracking = SI[SI_TRACK]
    stage = SI[SI_STAGE]
    if det == 1 and PI[PI_ADAPT] == 1 and PI[PI_PAA] == 2:
        ratio = S[S_EE] / max(S[S_EW2], 1e-300)
        ts = SI[SI_T_STAGE]
        converged = ratio < P[P_SWITCH_THR] and dev < P[P_X_TOL]
        jump = ratio > P[P_RESTART_THR] and S[S_EE] > P[P_JUMP] * S[S_EE_SLOW]
        if stage == 2 and ratio > P[P_RESTART_THR]:
            SI[SI_PERSIST_CNT] += 1
        else:
            SI[SI_PERSIST_CNT] = 0
        if PI[PI_PERSIST] > 0 and SI[SI_PERSIST_CNT] >= PI[PI_PERSIST]:
            jump = True     # a persistent prediction error (not a step): restart too
        if tracking == 1:
            pass            # stay in RLS while the tones move
        elif stage == 1 and ts >= PI[PI_RLS_MIN] and (converged or ts >= PI[PI_RLS_MAX]):
            SI[SI_STAGE] = 2
            SI[SI_T_STAGE] = 0
            SI[SI_N_SWITCH] += 1
            S[S_ALPHA_PAA] = P[P_ALPHA_PAA0]
            S[S_LAMBDA] = min(S[S_LAMBDA], P[P_LAMBDA_OE])
            f0 = P[P_F0_OE] / max(S[S_EW2], 1e-300)
            F[:, :] = 0.0
            for i in range(n):
                F[i, i] = f0
                thc[i] = theta[i]
        elif ts >= PI[PI_HOLDOFF] and jump:
            SI[SI_STAGE] = 1
            SI[SI_T_STAGE] = 0
            SI[SI_N_RESTART] += 1
            SI[SI_PERSIST_CNT] = 0
            S[S_LAMBDA] = P[P_LAMBDA_LOW]
            S[S_ALPHA_PAA] = P[P_ALPHA_PAA0]
            f0 = P[P_F0_RLS] / max(S[S_EW2], 1e-300)
            F[:, :] = 0.0
            for i in range(n):
                F[i, i] = f0
            S[S_EE_SLOW] = S[S_EE]
    elif det == 1 and PI[PI_ADAPT] == 1 and PI[PI_PAA] == 1 and SI[SI_T_STAGE] == PI[PI_RLS_MIN]:
        for i in range(n):     # OE alone: refresh the fixed compensator once
            thc[i] = theta[i]

    # --- Q filter with the current estimate -----------------------------------------------------
    SI[SI_Q_CNT] += 1
    if SI[SI_Q_CNT] >= PI[PI_Q_UPDATE] or k == 0:
        SI[SI_Q_CNT] = 0
        per_tone = 1 if PI[PI_ATAB] > 0 else 0
        lead = tracking == 1 and P[P_LEAD] != 0.0
        if per_tone == 1:   # alpha_i from the table at the frequency Q is built for
            for i in range(n):
                fq = aux[2, i] + P[P_LEAD] * aux[0, i] if lead else aux[2, i]
                aux[6, i] = _alpha_lookup(aux[7], P[P_ATAB_F0], P[P_ATAB_DF], fq, PI[PI_ATAB])
        if lead:
            w_per_hz = 2.0 * math.pi / P[P_FS]
            for i in range(n):
                aux[3, i] = 2.0 * math.cos((aux[2, i] + P[P_LEAD] * aux[0, i]) * w_per_hz)
        if per_tone == 1:
            _q_coefficients_per_tone(aux[3] if lead else x, n, PI[PI_M], PI[PI_DESIGN], PI[PI_Q0],
                                     P[P_ALPHA_Q], apoly, qnum, qden, work, 1, aux[6], aux[5])
        elif lead:
            _q_coefficients(aux[3], n, PI[PI_M], PI[PI_DESIGN], PI[PI_Q0], P[P_ALPHA_Q], apoly, qnum, qden,
                            work)
        else:
            _q_coefficients(x, n, PI[PI_M], PI[PI_DESIGN], PI[PI_Q0], P[P_ALPHA_Q], apoly, qnum, qden,
                            work)
    if det == 1:
        SI[SI_T_DET] += 1
        if SI[SI_T_DET] > PI[PI_GATE_DELAY]:
            S[S_GATE] = min(1.0, S[S_GATE] + P[P_GATE_STEP])
    else:
        S[S_GATE] = max(0.0, S[S_GATE] - P[P_GATE_STEP])
    c = _q_filter(P[P_QGAIN] * S[S_GATE] * r, n, PI[PI_NBLK], PI[PI_DESIGN] != 2, qnum, qden, qx, qy)
    a = -c
    if abs(a) > S[S_UMAX]:
        S[S_UMAX] = abs(a)

    # --- logs ---------------------------------------------------------------------------------
    if k < PI[PI_NLOG]:
        for i in range(n):
            log_f[k, i] = aux[2, i]
            log_th[k, i] = theta[i]
        log_stage[k] = SI[SI_STAGE]
        log_lam[k] = S[S_LAMBDA]
        log_det[k] = det
        log_gate[k] = S[S_GATE]
        log_trk[k, 0] = tracking
        log_trk[k, 1] = vmax
        if PI[PI_ATAB] > 0:
            for i in range(n):
                log_trk[k, 2 + i] = aux[6, i]
    SI[SI_K] = k + 1
    return a


STATE_FIELDS = ("P", "PI", "S", "SI", "g_sos", "g_st", "m_sos", "m_st", "dm_sos", "dm_st",
                "s0_sos", "s0_st", "bp_sos", "bp_st", "theta", "F", "wh", "eh", "x", "apoly",
                "qnum", "qden", "qx", "qy", "phi", "fphi", "phic", "thc", "work", "xref",
                "aux", "log_f", "log_th", "log_stage", "log_lam", "log_det", "log_gate", "log_trk")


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


def make_state(*, P, PI, g_sos, m_sos, dm_sos, s0_sos, bp_sos, theta0, n_log, atab=None):
    """Fresh state tuple (order of :data:`STATE_FIELDS`); ``atab``: per-tone alpha table
    (``PI[PI_ATAB]`` entries; ``None`` for one shared alpha)."""
    n = int(PI[PI_N])
    m = int(PI[PI_M])
    nblk = int(PI[PI_NBLK])
    nn = 2 * n

    def st(sos):
        return np.zeros((sos.shape[0], 2))

    nz = int(PI[PI_Q0]) if int(PI[PI_DESIGN]) == 2 else 0   # FIR: zeros of Q at z = -1
    L = nn + 1 + nz
    # aux rows: drift rates (2), tones (Hz), tones of Q, OE alpha powers, A_Q, per-tone
    # alphas, then the alpha table (row length covers it)
    n_tab = int(PI[PI_ATAB]) if atab is not None else 0
    aux = np.zeros((8, max(nn + 1, n_tab, 1)))
    if n_tab > 0:
        aux[7, :n_tab] = np.asarray(atab, dtype=float)
    return (
        np.asarray(P, dtype=float).copy(), np.asarray(PI, dtype=np.int64).copy(),
        np.zeros(NS_FLOAT), np.zeros(NS_INT, np.int64),
        g_sos, st(g_sos), m_sos, st(m_sos), dm_sos, st(dm_sos), s0_sos, st(s0_sos), bp_sos, st(bp_sos),
        np.asarray(theta0, dtype=float).copy(), np.zeros((n, n)), np.zeros(nn + 1), np.zeros(nn + 1),
        np.zeros(n), np.zeros(2 * (nn + 1)),
        np.zeros((nblk, L)), np.zeros((n, 2)), np.zeros((nblk, L)), np.zeros((nblk, n, 2)),
        np.zeros(n), np.zeros(n), np.zeros(n), np.asarray(theta0, dtype=float).copy(),
        np.zeros(n + nn + 1 + 2 * m + 1 + 2 * nz + nz * nz), np.zeros(n),
        aux,
        np.zeros((n_log, n)), np.zeros((n_log, n)), np.zeros(n_log), np.zeros(n_log),
        np.zeros(n_log), np.zeros(n_log), np.zeros((n_log, 2 + n)),
    )


# ----------------------------------------------------------------------------------------------
# fallback nominal inverse (used only when benchmark.inverse is not available)
def ls_inverse_sos(b, a, fs: float, m: int, band_hz=(45.0, 100.0), taps: int = 24,
                   w_out: float = 0.02, r_stable: float = 1.0, r_max: float = 0.99):
    """A stable nominal inverse ``M`` with ``M G ~ z^-m`` in ``band_hz`` (fallback design).

    ``G = z^-d k B_s B_u B_1 / A`` with ``B_s`` the zeros inside the unit circle, ``B_u``
    those outside and ``B_1`` those at z = 1. The zeros outside are reflected
    (``B_u = c B_r AP``, ``B_r`` with the mirrored roots, ``|AP| = 1``), the zeros at z = 1
    are not inverted, and a short FIR ``F`` corrects what is left:
    ``M = A F / (k c B_s B_r)`` gives ``M G = z^-d F B_1 AP``, and ``F`` (``taps``
    coefficients) minimises ``|F B_1 AP - z^-(m-d)|^2`` in band plus ``w_out^2 |F B_1 AP|^2``
    outside. Poles of ``M`` are kept inside radius ``r_max`` (a lightly damped anti-resonance
    is inverted only partly: less gain of ``M`` where the model is least reliable).
    Returns ``(sos, delay)`` of ``M``.
    """
    from scipy import signal

    b = np.asarray(b, float)
    a = np.asarray(a, float)
    nz = np.flatnonzero(b)
    d = int(nz[0])
    bt = np.trim_zeros(b[d:], "b")
    k = bt[0]
    zeros = np.roots(bt) if bt.size > 1 else np.zeros(0)
    at_one = np.abs(zeros - 1.0) < 1e-4
    outside = (np.abs(zeros) >= r_stable) & ~at_one
    inside = ~outside & ~at_one
    refl = 1.0 / np.conj(zeros[outside])
    c = float(np.real(np.prod(-zeros[outside]))) if outside.any() else 1.0
    f = np.linspace(0.0, fs / 2, 4001)
    zi = np.exp(-2j * np.pi * f / fs)

    def poly_at(roots):
        h = np.ones_like(zi)
        for r in roots:
            h = h * (1.0 - r * zi)
        return h

    # B_u(z^-1) = prod(1 - z_i z^-1) = c * prod(1 - refl_i z^-1) * AP, |AP| = 1
    clip = np.where(np.abs(refl) > r_max, refl * r_max / np.abs(refl), refl)
    ap = poly_at(zeros[outside]) / (c * poly_at(clip))
    ins = zeros[inside]
    ins_c = np.where(np.abs(ins) > r_max, ins * r_max / np.abs(ins), ins)
    ap = ap * poly_at(ins) / poly_at(ins_c)
    plant_part = poly_at(zeros[at_one]) * ap
    inband = (f >= band_hz[0]) & (f <= band_hz[1])
    weight = np.where(inband, 1.0, w_out)
    target = np.where(inband, zi ** max(m - d, 0), 0.0)
    basis = zi[:, None] ** np.arange(taps)[None, :] * plant_part[:, None]
    wb = weight[:, None] * basis
    A_ls = np.vstack([wb.real, wb.imag])
    rhs = np.concatenate([(weight * target).real, (weight * target).imag])
    F = np.linalg.solve(A_ls.T @ A_ls + 1e-8 * np.eye(taps), A_ls.T @ rhs)
    num = np.convolve(a, F) / (k * c)
    mpoles = np.concatenate([zeros[inside], refl])
    big = np.abs(mpoles) > r_max
    mpoles[big] *= r_max / np.abs(mpoles[big])
    den = np.atleast_1d(np.real(np.poly(mpoles)))
    lead = int(np.flatnonzero(np.abs(num) > 0)[0])
    num_t = np.trim_zeros(num, "b")[lead:]
    zf = np.roots(num_t) if num_t.size > 1 else np.zeros(0)
    pz = np.roots(den) if den.size > 1 else np.zeros(0)
    nmax = max(zf.size, pz.size)
    zf = np.concatenate([zf, np.zeros(nmax - zf.size)])
    pz = np.concatenate([pz, np.zeros(nmax - pz.size)])
    sos = signal.zpk2sos(zf, pz, num_t[0] / den[0], pairing="nearest")
    return np.ascontiguousarray(sos), lead
