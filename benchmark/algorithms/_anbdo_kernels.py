"""Numba kernel of the adaptive narrow-band disturbance observer, one function per stage.

Private module: :mod:`benchmark.algorithms.anbdo` builds the state
(:func:`benchmark.algorithms._anbdo_state.make_state`) and runs :func:`anbdo_step`
through the harness. Per sample (Chen & Tomizuka 2013, Fig. 2; 2015, Fig. 7) the step
runs the stages in this order, each a compiled function of the named state that can
be called (and tested) alone:

1. :func:`observer_signals` -- the adaptation signal ``w`` and the observer signal ``r``::

       no baseline controller:  w0 = d_hat = y - G_n u          (output disturbance estimate)
       baseline controller C:   w0 = y - T_a a(k-1),  T_a = G_n / (1 + G_n C)
       w = BP w0,   r = M y - u(k - m)

   ``y - T_a a`` is ``(1/(1 + G_n C)) (y - G_n u)`` rearranged (``u = -C y + a``): the
   same signal, but ``T_a`` is the stable closed loop where ``G_n u`` alone drifts for an
   integrating plant. The identity assumes the control is not saturated: while the
   actuator saturates, ``w0`` also carries ``T_a`` times the clipped part of ``a``.
2. :func:`detect` -- onset and removal of the disturbance from the energy of ``w``;
   :func:`start_adaptation` on an onset.
3. The parameter adaptation algorithm (PAA): :func:`adapt` (one RLS step, 2015 eqs.
   21-24, or one output-error step with a fixed compensator, eqs. 25-36; projection
   into the band; drift rate of the estimates), :func:`prediction_error` (the a
   posteriori OE error and its energies) and :func:`supervise` (forgetting-factor rule
   (iii) tracking, RLS -> OE switching, restart).
4. :func:`update_q` -- the Q coefficients from the estimates, with
   :func:`benchmark.qfilter.q_coefficients` (the one Q-design implementation).
5. :func:`filter_q` -- the detection gate and the Q cascade: ``a(k) = -Q [g q_gain r]``.
6. :func:`log_sample` -- one log row every ``log_interval`` samples.

Compilation: the kernel functions are compiled without numba's reference counting
(``numba.njit(_nrt=False)``). Every stage receives the whole named state; with
reference counting each call would increment and decrement the count of all ~50 arrays
of the state (about 0.5 us per call, 5 us per sample; measured). The functions never
allocate (an allocation would not compile), they only read and write the state's
arrays, which the caller owns, so they need no reference counting. The same holds for
the tone map (:mod:`._anbdo_tones`) and the Q routines of :mod:`benchmark.qfilter`.
Numba caches each function with the code it calls: after editing a callee in another
module (``qfilter``, ``_anbdo_tones``, ``lti``) clear ``__pycache__`` to recompile.
"""
from __future__ import annotations

import cmath
import math

import numba
import numpy as np

from ..lti import sos_step
from ..qfilter import q_coefficients
from ._anbdo_state import (  # noqa: F401  (re-exported: the kernel's state and constants)
    ANBDOState, DESIGNS, MAX_TONES, NP_FLOAT, NP_INT, NS_FLOAT, NS_INT, P_ALPHA_PAA0, P_ALPHA_PAA1,
    P_ALPHA_Q, P_ALPHA_RATE, P_ATAB_DF, P_ATAB_F0, P_C_COMP, P_C_ERR, P_C_FAST, P_C_FLOOR, P_C_JREF,
    P_C_SLOW, P_C_VEL, P_C_VEL_OFF, P_F0_OE, P_F0_RLS, P_F_MAX, P_FS, P_GATE_STEP, P_JUMP, P_LAMBDA0,
    P_LAMBDA_BAR, P_LAMBDA_LOW, P_LAMBDA_OE, P_LAMBDA_RATE, P_LAMBDA_TRACK, P_LEAD, P_QGAIN,
    P_RESTART_THR, P_SET_AMAX, P_SET_AMIN, P_SET_DA, P_SET_RS, P_SET_SLACK, P_SET_SMAX, P_SET_TOL, P_PSD_SMAX, P_PSD_MARGIN, P_PSD_UNC, P_ALPHA_SCALE, P_Q0_ALPHA, P_SWITCH_THR, P_THR_OFF, P_THR_ON, P_VEL_OFF, P_VEL_ON, P_X_HI, P_X_LO, P_X_TOL,
    PAAS, PI_ADAPT, PI_ATAB, PI_DESIGN, PI_DETECT, PI_GATE_DELAY, PI_HOLDOFF, PI_LOG_INTERVAL, PI_M,
    PI_N, PI_NBLK, PI_NLOG, PI_OFF_HOLD, PI_PAA, PI_PERSIST, PI_Q0, PI_Q_UPDATE, PI_RLS_MAX,
    PI_RLS_MIN, PI_SET, PI_PSD, PI_ATAB_SETTLED, PI_TRACK_OFF, PI_TRACK_ON, PI_WARM, S_A_PREV, S_ALPHA_PAA, S_EE, S_EE_SLOW, S_EW,
    S_EW2, S_FLOOR, S_GATE, S_LAMBDA, S_UMAX, SI_DET, SI_K, SI_N_DETECT, SI_N_PROJ, SI_N_RESTART,
    SI_N_SWITCH, SI_N_TRACK, SI_OFF_CNT, SI_PERSIST_CNT, SI_Q_CNT, SI_STAGE, SI_T_DET, SI_T_STAGE,
    SI_TRACK, SI_TRACK_CNT, SI_N_ALPHA, STAGE_NAMES, STATE_FIELDS, delay_rows, make_state, with_delay,
)
from ._anbdo_tones import project, roots_x, theta_from_x  # noqa: F401

STAGE_IDLE, STAGE_RLS, STAGE_OE = 0, 1, 2
PAA_RLS, PAA_OE, PAA_TWO_STAGE = PAAS["rls"], PAAS["oe"], PAAS["two-stage"]
DESIGN_FIR = DESIGNS["fir"]


# ----------------------------------------------------------------------------------------------
# 1. signals
@numba.njit(cache=True, _nrt=False)
def observer_signals(st, y, u_prev):
    """Adaptation signal ``w(k)`` (pushed into ``w_hist``) and observer signal ``r(k)``.

    Parameters
    ----------
    st : ANBDOState
    y : float
        Residual ``y(k)``.
    u_prev : float
        Applied control ``u(k-1)``.

    Returns
    -------
    (w, r) : tuple of float
    """
    if st.ta_sos.shape[0] > 0:        # baseline controller: y - T_a a(k-1)
        w0 = y - sos_step(st.ta_sos, st.ta_st, st.S[S_A_PREV])
    else:                             # d_hat = y - G_n u(k)   (one delay of G_n is u(k-1))
        w0 = y - sos_step(st.g_sos, st.g_st, u_prev)
    w = sos_step(st.bp_sos, st.bp_st, w0) if st.bp_sos.shape[0] > 0 else w0
    r = sos_step(st.m_sos, st.m_st, y) - sos_step(st.dm_sos, st.dm_st, u_prev)   # M y(k) - u(k-m)
    wh = st.w_hist
    for j in range(wh.shape[0] - 1, 0, -1):
        wh[j] = wh[j - 1]
    wh[0] = w
    return w, r


# ----------------------------------------------------------------------------------------------
# 2. detection
@numba.njit(cache=True, _nrt=False)
def detect(st, k, w):
    """Energy detector: noise floor during warm-up, onset above ``thr_on`` times the floor,
    removal after ``off_hold`` samples below ``thr_off`` times it. Returns True at an onset.
    """
    P, PI, S, SI = st.P, st.PI, st.S, st.SI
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
                SI[SI_STAGE] = STAGE_IDLE
        else:
            SI[SI_OFF_CNT] = 0
    return rising


@numba.njit(cache=True, _nrt=False)
def _reset_gain(F, n, value):
    """``F = value * I`` (a (re)start of the PAA)."""
    F[:, :] = 0.0
    for i in range(n):
        F[i, i] = value


@numba.njit(cache=True, _nrt=False)
def start_adaptation(st):
    """On an onset: first PAA stage, rule (i) forgetting factor, fresh gain and monitors."""
    P, PI, S, SI = st.P, st.PI, st.S, st.SI
    n = PI[PI_N]
    SI[SI_N_DETECT] += 1
    SI[SI_T_DET] = 0
    SI[SI_OFF_CNT] = 0
    SI[SI_T_STAGE] = 0
    SI[SI_STAGE] = STAGE_RLS if PI[PI_PAA] != PAA_OE else STAGE_OE
    S[S_LAMBDA] = P[P_LAMBDA0]
    S[S_ALPHA_PAA] = P[P_ALPHA_PAA0]
    f0 = (P[P_F0_RLS] if SI[SI_STAGE] == STAGE_RLS else P[P_F0_OE]) / max(S[S_EW], 1e-300)
    _reset_gain(st.F, n, f0)
    for i in range(n):
        st.theta_c[i] = st.theta[i]
    S[S_EE] = 0.0
    S[S_EE_SLOW] = 0.0
    S[S_EW2] = S[S_EW]
    for i in range(n):
        st.x_ref[i] = st.x[i]
        st.drift_hz_s[i] = 0.0
        st.drift_slow_hz_s[i] = 0.0
    SI[SI_TRACK] = 0
    SI[SI_TRACK_CNT] = 0
    SI[SI_PERSIST_CNT] = 0


# ----------------------------------------------------------------------------------------------
# 3. parameter adaptation
@numba.njit(cache=True, _nrt=False)
def _rls_error(st, n):
    """RLS on ``A(q^-1) w``: regressor ``phi`` and a priori error (2015 eqs. 21-24)."""
    wh, phi, theta = st.w_hist, st.phi, st.theta
    nn = 2 * n
    for i in range(1, n):
        phi[i - 1] = wh[i] + wh[nn - i]
    phi[n - 1] = wh[n]
    eps = -(wh[0] + wh[nn])
    for i in range(n):
        eps -= phi[i] * theta[i]
    return eps


@numba.njit(cache=True, _nrt=False)
def _oe_error(st, n):
    """Output-error PAA with the fixed compensator ``theta_c`` (2015 eqs. 25-36)."""
    wh, eh, apw = st.w_hist, st.e_hist, st.alpha_pow
    phi, phic, theta, thc = st.phi, st.phi_c, st.theta, st.theta_c
    nn = 2 * n
    for i in range(1, n):
        phic[i - 1] = apw[i] * eh[i] + apw[nn - i] * eh[nn - i]
        phi[i - 1] = wh[i] + wh[nn - i] - phic[i - 1]
    an = apw[n]
    phi[n - 1] = wh[n] - an * eh[n]
    phic[n - 1] = an * eh[n]
    a2n = apw[nn]
    eo = wh[0] + wh[nn] - a2n * eh[nn]
    for i in range(n):
        eo += phi[i] * theta[i]
    eps = eo + a2n * eh[nn]
    for i in range(n):
        eps += phic[i] * thc[i]
    return -eps      # update along -phi


@numba.njit(cache=True, _nrt=False)
def _gain_update(st, n, eps, lam, ew_norm):
    """``theta += F phi eps / (1 + phi' F phi)``; ``F`` with forgetting ``lam``, bounded diagonal."""
    F, phi, fphi, theta = st.F, st.phi, st.f_phi, st.theta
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
    fmax = st.P[P_F_MAX] / ew_norm
    for i in range(n):
        if F[i, i] > fmax:      # bounded covariance (forgetting without excitation)
            sc = fmax / F[i, i]
            for j in range(n):
                F[i, j] *= sc
                F[j, i] *= sc


@numba.njit(cache=True, _nrt=False)
def _tones_hz(st, n):
    """Current estimates in Hz from ``x``."""
    to_hz = st.P[P_FS] / (2.0 * math.pi)
    for i in range(n):
        st.f_hz[i] = math.acos(min(2.0, max(-2.0, st.x[i])) / 2.0) * to_hz


@numba.njit(cache=True, _nrt=False)
def adapt(st, k, det):
    """One PAA step (RLS or OE stage), projection, forgetting factor, drift of the estimates.

    Idle (no disturbance, ``adapt=false`` or stage 0): the estimates are held (projected
    once at ``k = 0``) and their drift is zero.
    """
    P, PI, S, SI = st.P, st.PI, st.S, st.SI
    n = PI[PI_N]
    nn = 2 * n
    alpha = S[S_ALPHA_PAA]
    stage = SI[SI_STAGE]
    apw = st.alpha_pow
    apw[0] = 1.0
    for i in range(1, nn + 1):
        apw[i] = apw[i - 1] * alpha
    if det == 1 and PI[PI_ADAPT] == 1 and stage > STAGE_IDLE:
        lam = S[S_LAMBDA]
        eps = _rls_error(st, n) if stage == STAGE_RLS else _oe_error(st, n)
        _gain_update(st, n, eps, lam, max(S[S_EW], 1e-300))
        SI[SI_N_PROJ] += project(st.theta, n, st.x, P[P_X_LO], P[P_X_HI], st.apoly, st.roots_work)
        lam_t = P[P_LAMBDA_TRACK] if SI[SI_TRACK] == 1 else P[P_LAMBDA_BAR]
        S[S_LAMBDA] = lam_t - P[P_LAMBDA_RATE] * (lam_t - lam)
        # drift rate of the estimates (Hz/s), for rule (iii)
        to_hz = P[P_FS] / (2.0 * math.pi)
        for i in range(n):
            fi = math.acos(min(2.0, max(-2.0, st.x[i])) / 2.0) * to_hz
            st.drift_hz_s[i] += P[P_C_VEL] * ((fi - st.f_hz[i]) * P[P_FS] - st.drift_hz_s[i])
            st.drift_slow_hz_s[i] += P[P_C_VEL_OFF] * (st.drift_hz_s[i] - st.drift_slow_hz_s[i])
            st.f_hz[i] = fi
        if stage == STAGE_OE:
            S[S_ALPHA_PAA] = P[P_ALPHA_PAA1] - P[P_ALPHA_RATE] * (P[P_ALPHA_PAA1] - alpha)
            for i in range(n):
                st.theta_c[i] += P[P_C_COMP] * (st.theta[i] - st.theta_c[i])
        SI[SI_T_STAGE] += 1
    else:
        if k == 0:
            project(st.theta, n, st.x, P[P_X_LO], P[P_X_HI], st.apoly, st.roots_work)
        _tones_hz(st, n)
        for i in range(n):
            st.drift_hz_s[i] = 0.0
            st.drift_slow_hz_s[i] = 0.0


@numba.njit(cache=True, _nrt=False)
def prediction_error(st):
    """A posteriori OE-form error ``e = A(theta)/A(theta, alpha) w`` (pushed into ``e_hist``),
    its fast and slow energies, and the slow mean of the tones; returns the largest
    ``|x_i - x_ref_i|`` (the switch test's convergence measure)."""
    P, S = st.P, st.S
    n = st.PI[PI_N]
    nn = 2 * n
    wh, eh, apw, theta = st.w_hist, st.e_hist, st.alpha_pow, st.theta
    e = wh[0] + wh[nn] - apw[nn] * eh[nn]
    for i in range(1, n):
        e += theta[i - 1] * (wh[i] + wh[nn - i] - apw[i] * eh[i] - apw[nn - i] * eh[nn - i])
    e += theta[n - 1] * (wh[n] - apw[n] * eh[n])
    for j in range(nn, 1, -1):
        eh[j] = eh[j - 1]
    eh[1] = e
    S[S_EE] += P[P_C_ERR] * (e * e - S[S_EE])
    S[S_EE_SLOW] += P[P_C_JREF] * (S[S_EE] - S[S_EE_SLOW])
    dev = 0.0
    for i in range(n):
        st.x_ref[i] += P[P_C_SLOW] * (st.x[i] - st.x_ref[i])
        dev = max(dev, abs(st.x[i] - st.x_ref[i]))
    return dev


@numba.njit(cache=True, _nrt=False)
def _enter_stage(st, stage, f0_scaled):
    """Switch to ``stage`` with a fresh gain ``f0_scaled / E[w^2]`` and the starting OE alpha."""
    st.SI[SI_STAGE] = stage
    st.SI[SI_T_STAGE] = 0
    st.S[S_ALPHA_PAA] = st.P[P_ALPHA_PAA0]
    _reset_gain(st.F, st.PI[PI_N], f0_scaled / max(st.S[S_EW2], 1e-300))


@numba.njit(cache=True, _nrt=False)
def supervise(st, det, dev):
    """Rule (iii) tracking, RLS -> OE switching and restart to RLS.

    Returns the largest drift rate of the estimates (Hz/s), for the log.
    """
    P, PI, S, SI = st.P, st.PI, st.S, st.SI
    n = PI[PI_N]
    vmax = 0.0
    vsmax = 0.0
    for i in range(n):
        vmax = max(vmax, abs(st.drift_hz_s[i]))
        vsmax = max(vsmax, abs(st.drift_slow_hz_s[i]))
    if det == 1 and PI[PI_ADAPT] == 1 and SI[SI_STAGE] > STAGE_IDLE and PI[PI_TRACK_ON] > 0:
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
                if stage == STAGE_OE and PI[PI_PAA] == PAA_TWO_STAGE:
                    _enter_stage(st, STAGE_RLS, P[P_F0_RLS])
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
    if det == 1 and PI[PI_ADAPT] == 1 and PI[PI_PAA] == PAA_TWO_STAGE:
        ratio = S[S_EE] / max(S[S_EW2], 1e-300)
        ts = SI[SI_T_STAGE]
        converged = ratio < P[P_SWITCH_THR] and dev < P[P_X_TOL]
        jump = ratio > P[P_RESTART_THR] and S[S_EE] > P[P_JUMP] * S[S_EE_SLOW]
        if stage == STAGE_OE and ratio > P[P_RESTART_THR]:
            SI[SI_PERSIST_CNT] += 1
        else:
            SI[SI_PERSIST_CNT] = 0
        if PI[PI_PERSIST] > 0 and SI[SI_PERSIST_CNT] >= PI[PI_PERSIST]:
            jump = True     # a persistent prediction error (not a step): restart too
        if tracking == 1:
            pass            # stay in RLS while the tones move
        elif stage == STAGE_RLS and ts >= PI[PI_RLS_MIN] and (converged or ts >= PI[PI_RLS_MAX]):
            SI[SI_N_SWITCH] += 1
            S[S_LAMBDA] = min(S[S_LAMBDA], P[P_LAMBDA_OE])
            _enter_stage(st, STAGE_OE, P[P_F0_OE])
            for i in range(n):
                st.theta_c[i] = st.theta[i]
        elif ts >= PI[PI_HOLDOFF] and jump:
            SI[SI_N_RESTART] += 1
            SI[SI_PERSIST_CNT] = 0
            S[S_LAMBDA] = P[P_LAMBDA_LOW]
            _enter_stage(st, STAGE_RLS, P[P_F0_RLS])
            S[S_EE_SLOW] = S[S_EE]
    elif det == 1 and PI[PI_ADAPT] == 1 and PI[PI_PAA] == PAA_OE and SI[SI_T_STAGE] == PI[PI_RLS_MIN]:
        for i in range(n):     # OE alone: refresh the fixed compensator once
            st.theta_c[i] = st.theta[i]
    return vmax


# ----------------------------------------------------------------------------------------------
# 4. Q update
@numba.njit(cache=True, _nrt=False)
def alpha_lookup(tab, f0, df, f, size):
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


@numba.njit(cache=True, _nrt=False)
def _step_alphas(st, n, k):
    """Move the per-tone dampings ``alpha_q`` to ``set_target`` by ``alpha_set_step`` at most
    (at ``k = 0``: at once), so a new choice never jumps the Q sections' poles."""
    step = st.P[P_SET_DA]
    for i in range(n):
        if k == 0:
            st.alpha_q[i] = st.set_target[i]
        elif st.alpha_q[i] < st.set_target[i]:
            st.alpha_q[i] = min(st.set_target[i], st.alpha_q[i] + step)
        else:
            st.alpha_q[i] = max(st.set_target[i], st.alpha_q[i] - step)


@numba.njit(cache=True, _nrt=False)
def update_q(st, k):
    """Rebuild the Q coefficients from the estimates every ``q_update`` samples (and at ``k = 0``).

    While tracking (rule iii) with a lead, Q is built at ``f_hat + lead * drift``; with a
    per-tone alpha table each tone's damping is read at the frequency Q is built for (with
    ``alpha_table_settled``: the target of a move of ``alpha_set_step`` per update, the shared
    ``alpha`` outside the OE stage).
    """
    P, PI, SI = st.P, st.PI, st.SI
    SI[SI_Q_CNT] += 1
    if not (SI[SI_Q_CNT] >= PI[PI_Q_UPDATE] or k == 0):
        return
    SI[SI_Q_CNT] = 0
    n = PI[PI_N]
    per_tone = 1 if PI[PI_ATAB] > 0 or PI[PI_SET] > 0 else 0
    lead = SI[SI_TRACK] == 1 and P[P_LEAD] != 0.0
    if PI[PI_ATAB] > 0:
        settled = SI[SI_STAGE] == STAGE_OE  # as the rule "set": the OE stage
        for i in range(n):
            fq = st.f_hz[i] + P[P_LEAD] * st.drift_hz_s[i] if lead else st.f_hz[i]
            a_tab = P[P_ALPHA_SCALE] * alpha_lookup(st.alpha_tab, P[P_ATAB_F0], P[P_ATAB_DF], fq, PI[PI_ATAB])
            if PI[PI_ATAB_SETTLED] == 0:
                st.alpha_q[i] = a_tab
            else:                           # the table once the estimates settle, alpha before
                st.set_target[i] = a_tab if settled else P[P_ALPHA_Q]
        if PI[PI_ATAB_SETTLED] == 1:
            _step_alphas(st, n, k)
    if lead:
        w_per_hz = 2.0 * math.pi / P[P_FS]
        for i in range(n):
            st.x_q[i] = 2.0 * math.cos((st.f_hz[i] + P[P_LEAD] * st.drift_hz_s[i]) * w_per_hz)
    xq = st.x_q if lead else st.x
    if PI[PI_SET] > 0:
        if SI[SI_STAGE] != STAGE_OE:        # estimates not settled: narrowest notches
            for i in range(n):
                st.set_target[i] = P[P_SET_AMAX] * P[P_ALPHA_SCALE]
                st.set_f[i] = -1.0          # chosen again once in the OE stage
        else:
            moved = False
            settled = True                  # "psd": chosen only for settled estimates (rule iii's off test)
            for i in range(n):
                fq = st.f_hz[i] + P[P_LEAD] * st.drift_hz_s[i] if lead else st.f_hz[i]
                st.set_f[n + i] = fq
                if abs(fq - st.set_f[i]) > P[P_SET_TOL]:
                    moved = True
                if PI[PI_PSD] > 0 and abs(st.drift_slow_hz_s[i]) >= P[P_VEL_OFF]:
                    settled = False
            if moved and settled:
                for i in range(n):
                    st.set_f[i] = st.set_f[n + i]
                SI[SI_N_ALPHA] += 1
                if PI[PI_PSD] > 0:
                    psd_alphas(st, xq, n, st.set_target)
                else:
                    set_alphas(st, xq, n, st.set_target)
                for i in range(n):
                    st.set_target[i] *= P[P_ALPHA_SCALE]
        _step_alphas(st, n, k)
    q_coefficients(xq, n, PI[PI_M], PI[PI_DESIGN], PI[PI_Q0], P[P_ALPHA_Q], st.apoly,
                   st.qnum, st.qden, st.q_work, per_tone, st.alpha_q, st.aq_poly, P[P_Q0_ALPHA])


@numba.njit(cache=True, _nrt=False)
def q_response(st, n, zi, iir, nblk, width):
    """Frequency response at ``z^-1 = zi`` of the Q cascade in ``qnum``/``qden``."""
    h = 1.0 + 0.0j
    for b in range(nblk):
        acc = 0.0 + 0.0j
        for j in range(width - 1, -1, -1):
            acc = acc * zi + st.qnum[b, j]
        h *= acc
    if iir:
        for b in range(nblk):
            den = 1.0 + 0.0j
            for i in range(n):
                den *= 1.0 + st.qden[b, i, 0] * zi + st.qden[b, i, 1] * zi * zi
            h /= den
    return h


@numba.njit(cache=True, _nrt=False)
def set_peaks(st, n):
    """Peaks over the grid of ``set_resp`` of the robust-stability term ``|Q Delta / (1 + G C)|``
    (Theorem 1, eq. 6: the loop is robustly stable when it stays below 1) and of the nominal
    ``|S| = |1 - z^-m Q| / |1 + G C + Q Delta|`` for the Q in ``qnum``/``qden``, with the grid
    index of each: ``(rs, g_rs, s, g_s)``."""
    PI, R = st.PI, st.set_resp
    iir = PI[PI_DESIGN] != DESIGN_FIR
    nblk, width = st.qnum.shape[0], st.qnum.shape[1]
    rs, g_rs, sp, g_s = 0.0, 0, 0.0, 0
    for g in range(PI[PI_SET]):
        h = q_response(st, n, R[1, g], iir, nblk, width)
        qd = h * R[3, g]
        v = abs(qd / R[4, g])
        if v > rs:
            rs, g_rs = v, g
        v = abs((1.0 - R[2, g] * h) / (R[4, g] + qd))
        if v > sp:
            sp, g_s = v, g
    return rs, g_rs, sp, g_s


@numba.njit(cache=True, _nrt=False)
def _set_q(st, xq, n, aq):
    """Q of the tones ``xq`` with the per-tone dampings ``aq`` into ``qnum``/``qden``."""
    PI, P = st.PI, st.P
    q_coefficients(xq, n, PI[PI_M], PI[PI_DESIGN], PI[PI_Q0], P[P_ALPHA_Q], st.apoly,
                   st.qnum, st.qden, st.q_work, 1, aq, st.aq_poly, P[P_Q0_ALPHA])


@numba.njit(cache=True, _nrt=False)
def set_alphas(st, xq, n, aq):
    """Alpha rule "set": per-tone dampings ``aq`` (out) for the whole tone set ``xq``.

    The bounds are ``alpha_set_rs_max`` on the peak robust-stability term and
    ``alpha_set_s_max_db`` on the peak nominal ``|S|`` (:func:`set_peaks`), each raised to
    its value with every notch at its narrowest (``alpha``) times the slack where that
    already exceeds it:
    next to an anti-resonance (``|Delta| > 1``) no Q with ``|Q| = 1`` at the tone meets
    Theorem 1, and a wider notch may then raise it by ``alpha_set_slack_db`` at most. Every tone starts at the
    widest notch (``alpha_set_min``); while a bound is broken, the tone nearest the
    frequency of the worst breach (among those not yet at ``alpha``) is narrowed by one
    step. Each notch ends as wide as the bounds allow given the others. Leaves
    ``qnum``/``qden`` at the result. The observer uses it in the OE stage only (the narrowest
    notches before) and moves its dampings to the result by one step per Q update, so a new
    choice never jumps the Q sections' poles.
    """
    P = st.P
    for i in range(n):
        aq[i] = P[P_SET_AMAX]
    _set_q(st, xq, n, aq)
    rs0, _, s0, _ = set_peaks(st, n)
    rs_b = max(P[P_SET_RS], rs0 * P[P_SET_SLACK])
    s_b = max(P[P_SET_SMAX], s0 * P[P_SET_SLACK])
    for i in range(n):
        aq[i] = P[P_SET_AMIN]
    steps = int(math.ceil((P[P_SET_AMAX] - P[P_SET_AMIN]) / P[P_SET_DA])) + 1
    for _ in range(n * steps + 1):
        _set_q(st, xq, n, aq)
        rs, g_rs, sp, g_s = set_peaks(st, n)
        if rs <= rs_b and sp <= s_b:
            return
        g = g_rs if rs / rs_b >= sp / s_b else g_s
        wg = st.set_resp[0, g].real
        best, pick = 1e9, -1
        for i in range(n):
            if aq[i] < P[P_SET_AMAX]:
                d = abs(math.acos(min(1.0, max(-1.0, 0.5 * xq[i]))) - wg)
                if d < best:
                    best, pick = d, i
        if pick < 0:
            return
        aq[pick] = min(P[P_SET_AMAX], aq[pick] + P[P_SET_DA])
        if P[P_SET_AMAX] - aq[pick] < 1e-12:
            aq[pick] = P[P_SET_AMAX]


@numba.njit(cache=True, _nrt=False)
def _psd_average(R, c, h, n_grid):
    """Window average of ``|S|^2`` (row 6 of ``set_resp``) centred on grid point ``c``: the
    weights are row 5's first ``2 h + 1`` entries; past 0 and pi the grid is reflected
    (``|S|`` is even in ``w``)."""
    last = n_grid - 1
    acc = 0.0
    for d in range(-h, h + 1):
        g = c + d
        if g < 0:
            g = -g
        elif g > last:
            g = 2 * last - g
        acc += R[5, d + h].real * R[6, g].real
    return acc


@numba.njit(cache=True, _nrt=False)
def psd_eval(st, xq, n, aq):
    """Alpha rule "psd": the Q of tones ``xq`` with dampings ``aq`` against the nominal loop.

    On the grid of ``set_resp`` (``0 <= w <= pi``): ``|S|^2``, ``S = (1 - z^-m Q) / (1 + G C +
    Q Delta)`` (eq. 2 with the inverse's mismatch ``Delta``), averaged over the PSD window
    (:func:`_psd_average`), and ``L = 1 + Q Delta / (1 + G C)``. ``Q``, ``Delta`` and
    ``1 + G C`` are stable, so the loop of Fig. 2 is stable exactly when ``L`` does not
    encircle 0 (Nyquist; Theorem 1's ``|Q Delta / (1 + G C)| < 1`` is the sufficient form).
    Returns ``(peak, margin, turns)``: the largest window-averaged ``|S|^2``, the margin
    ``min (|L| - u |Q M G_n / (1 + G C)|)`` with ``u = alpha_psd_unc`` (the distance to 0 left
    by the Nyquist plot of every true ``G = G_n (1 + d)``, ``|d| <= u``: positive means robustly
    stable against that relative uncertainty, small-gain form; ``u = 0``: ``min |L|``), and the
    half-circle phase change of ``L`` over pi (0 when stable). The averaged
    ``|S|^2`` at each tone goes to ``set_resp[5, 2 h + 1 + i]``.
    """
    P, PI, R = st.P, st.PI, st.set_resp
    _set_q(st, xq, n, aq)
    iir = PI[PI_DESIGN] != DESIGN_FIR
    nblk, width = st.qnum.shape[0], st.qnum.shape[1]
    n_grid, h = PI[PI_SET], PI[PI_PSD]
    unc = P[P_PSD_UNC]
    margin, turn, prev = 1e300, 0.0, 1.0 + 0.0j
    for g in range(n_grid):
        hq = q_response(st, n, R[1, g], iir, nblk, width)
        qd = hq * R[3, g]
        lg = 1.0 + qd / R[4, g]
        # distance to 0 left once the disk of a true G = G_n (1 + d), |d| <= unc, is taken off:
        # that loop's L is lg + d Q M G_n / (1 + G C), M G_n = Delta + z^-m
        a = abs(lg) - unc * abs(hq * (R[3, g] + R[2, g]) / R[4, g])
        if a < margin:
            margin = a
        if g > 0:
            turn += cmath.phase(lg / prev)
        prev = lg
        sv = (1.0 - R[2, g] * hq) / (R[4, g] + qd)
        R[6, g] = sv.real * sv.real + sv.imag * sv.imag
    peak = 0.0
    for c in range(n_grid):
        v = _psd_average(R, c, h, n_grid)
        if v > peak:
            peak = v
    dw = math.pi / (n_grid - 1)
    for i in range(n):
        c = int(round(math.acos(min(1.0, max(-1.0, 0.5 * xq[i]))) / dw))
        R[5, 2 * h + 1 + i] = _psd_average(R, c, h, n_grid)
    return peak, margin, turn / math.pi


@numba.njit(cache=True, _nrt=False)
def psd_alphas(st, xq, n, aq):
    """Alpha rule "psd": per-tone dampings ``aq`` (out) for the whole tone set ``xq``.

    Starts from the narrowest notches (every ``aq_i = alpha``) and widens, one step of
    ``alpha_set_step`` at a time, the notch of the tone whose PSD bin keeps the most noise
    (largest window-averaged ``|S|^2`` at the tone, :func:`psd_eval`), down to
    ``alpha_set_min``; a step is kept only while the loop stays stable (no encirclement),
    ``min |1 + Q Delta / (1 + G C)|`` stays at or above ``alpha_psd_margin`` and the
    window-averaged ``|S|^2`` stays under ``10^(alpha_psd_db / 10)`` everywhere; a tone
    whose step is refused keeps its damping. Bounds already broken by the narrowest notches
    become their values there (wider notches may not make them worse). A refused tone is
    tried again after another tone's step was kept, so at the end one step wider on any tone
    not at ``alpha_set_min`` breaks a bound: each notch is as wide as the bounds allow given
    the others, the least-attenuated tones widened first.
    """
    P, PI, R = st.P, st.PI, st.set_resp
    h = PI[PI_PSD]
    for i in range(n):
        aq[i] = P[P_SET_AMAX]
    peak0, marg0, turn0 = psd_eval(st, xq, n, aq)
    s_b = max(P[P_PSD_SMAX], peak0)
    m_b = min(P[P_PSD_MARGIN], marg0)
    at_min, refused = 0, 0            # bit i: tone i at alpha_set_min / its last step refused
    full = (1 << n) - 1
    steps = int(math.ceil((P[P_SET_AMAX] - P[P_SET_AMIN]) / P[P_SET_DA])) + 1
    for _ in range((n + 1) * n * (steps + 1)):
        if at_min | refused == full:
            return
        pick, worst = -1, -1.0
        for i in range(n):
            if ((at_min | refused) >> i) & 1 == 0 and R[5, 2 * h + 1 + i].real > worst:
                pick, worst = i, R[5, 2 * h + 1 + i].real
        if aq[pick] - P[P_SET_DA] < P[P_SET_AMIN] - 1e-12:
            at_min |= 1 << pick
            continue
        aq[pick] -= P[P_SET_DA]
        peak, marg, turn = psd_eval(st, xq, n, aq)
        if peak > s_b or marg < m_b or abs(turn - turn0) > 0.5:
            aq[pick] += P[P_SET_DA]
            refused |= 1 << pick
            psd_eval(st, xq, n, aq)          # the tones' averages of the kept dampings
        else:
            refused = 0                      # the others may widen again next to the new notch


# ----------------------------------------------------------------------------------------------
# 5. Q filtering
@numba.njit(cache=True, _nrt=False)
def q_cascade_step(v, n, iir, qnum, qden, qx, qy):
    """Run the Q cascade one sample: per block its FIR numerator on its input history,
    then (IIR designs) its per-tone all-pole sections (direct form, states kept across updates)."""
    width = qx.shape[1]
    for b in range(qx.shape[0]):
        for j in range(width - 1, 0, -1):
            qx[b, j] = qx[b, j - 1]
        qx[b, 0] = v
        acc = 0.0
        for j in range(width):
            acc += qnum[b, j] * qx[b, j]
        if iir:
            for i in range(n):
                out = acc - qden[b, i, 0] * qy[b, i, 0] - qden[b, i, 1] * qy[b, i, 1]
                qy[b, i, 1] = qy[b, i, 0]
                qy[b, i, 0] = out
                acc = out
        v = acc
    return v


@numba.njit(cache=True, _nrt=False)
def filter_q(st, r, det):
    """Detection gate (opens ``gate_delay`` after detection over ``gate_ramp``) and the Q
    cascade on ``q_gain * gate * r``; returns the contribution ``a(k) = -c(k)``."""
    P, PI, S, SI = st.P, st.PI, st.S, st.SI
    if det == 1:
        SI[SI_T_DET] += 1
        if SI[SI_T_DET] > PI[PI_GATE_DELAY]:
            S[S_GATE] = min(1.0, S[S_GATE] + P[P_GATE_STEP])
    else:
        S[S_GATE] = max(0.0, S[S_GATE] - P[P_GATE_STEP])
    c = q_cascade_step(P[P_QGAIN] * S[S_GATE] * r, PI[PI_N], PI[PI_DESIGN] != DESIGN_FIR, st.qnum, st.qden,
                       st.q_in, st.q_out)
    a = -c
    if abs(a) > S[S_UMAX]:
        S[S_UMAX] = abs(a)
    return a


# ----------------------------------------------------------------------------------------------
# 6. logging
@numba.njit(cache=True, _nrt=False)
def log_sample(st, k, det, vmax):
    """Row ``k // log_interval`` of the logs when ``k`` is a multiple of ``log_interval``."""
    PI = st.PI
    interval = PI[PI_LOG_INTERVAL]
    if interval != 1 and k % interval != 0:
        return
    row = k // interval if interval != 1 else k
    if row >= PI[PI_NLOG]:
        return
    n = PI[PI_N]
    for i in range(n):
        st.log_f[row, i] = st.f_hz[i]
        st.log_th[row, i] = st.theta[i]
    st.log_stage[row] = st.SI[SI_STAGE]
    st.log_lam[row] = st.S[S_LAMBDA]
    st.log_det[row] = det
    st.log_gate[row] = st.S[S_GATE]
    st.log_tracking[row] = st.SI[SI_TRACK]
    st.log_drift[row] = vmax
    if PI[PI_ATAB] > 0 or PI[PI_SET] > 0:
        for i in range(n):
            st.log_alpha_q[row, i] = st.alpha_q[i]


# ----------------------------------------------------------------------------------------------
@numba.njit(cache=True, _nrt=False)
def anbdo_step(st, k_loop, y, u_prev):
    """One sample of the adaptive NBDO: the stages in order; returns ``a(k) = -c(k)``.

    The kernel counts its own samples (``SI[SI_K]``); ``k_loop`` is the harness's index.
    """
    k = st.SI[SI_K]
    w, r = observer_signals(st, y, u_prev)
    if detect(st, k, w):
        start_adaptation(st)
    det = st.SI[SI_DET]
    adapt(st, k, det)
    dev = prediction_error(st)
    vmax = supervise(st, det, dev)
    update_q(st, k)
    a = filter_q(st, r, det)
    log_sample(st, k, det, vmax)
    st.S[S_A_PREV] = a
    st.SI[SI_K] = k + 1
    return a


# ----------------------------------------------------------------------------------------------
def ls_inverse_sos(b, a, fs: float, m: int, band_hz: tuple[float, float], taps: int = 24,
                   w_out: float = 0.02, r_stable: float = 1.0, r_max: float = 0.99):
    """A stable nominal inverse ``M`` with ``M G ~ z^-m`` in ``band_hz`` (least-squares design).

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
