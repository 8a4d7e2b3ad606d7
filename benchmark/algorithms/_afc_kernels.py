"""Per-sample recursion of ``afc-unknown-plant`` (Shahsavari, Pan & Horowitz, eqs. 15, 20-24).

One numba function, :func:`afc_step`, over a named tuple of a few packed arrays
(:class:`AFCState`; few arrays and inlined helpers keep the per-sample call cheap).
Notation of the seed, with the harmonic parameters held as phasors: a pair ``(c_s, c_c)``
multiplying ``(sin w_h k, cos w_h k)`` is ``X = c_s + j c_c`` and its signal is
``Im(X exp(j w_h k))``; a filter ``L(q^-1)`` multiplies ``X`` by ``L(exp(j w_h))`` (the
block ``D_L`` of eqs. 5-6). Per sample ``k``::

    phi(k)    = [e(k-1) .. e(k-n_A), u(k-1) .. u(k-n_A)]                           (11)
    y_hat(k)  = theta_AB(k-1)' phi(k) + theta_M(k-1)' phi_R(k)                      (20)
    eps(k)    = e(k) - y_hat(k)                                                     (21)
    theta_AB += gamma_1 F(k)^-1 phi eps,  F(k) = F + gamma_1 (phi phi' - F)          (22)
    theta_M  += gamma_2 / f(k) phi_R eps, f(k) = f + gamma_2 (phi_R' phi_R - f)      (22)
    u_A(k)    = theta_D(k)' phi_R(k)                                                (15)
    theta_D(k+1) = beta theta_D(k) - alpha theta_M(k) D_B(k)^-1                     (24)
    a(k)      = u_A(k) + u(k)           u: the exogenous excitation (multisine or white)

``F^-1`` is propagated by the matrix-inversion lemma; ``F(0)`` is the mean of ``phi phi'``
over the first ``warmup`` samples (a positive-definite start of the right scale) and weighs
as one update, so the estimate, which starts at 0, is the least-squares one within a few
hundred samples (``gamma_1 = 1/k`` counts from the end of the warm-up). ``theta_M`` covers the modelled harmonics
(the compensated ones first), ``theta_D`` the compensated ones.

Identification regressor (``I_IDENT``): ``IDENT_SEED`` is (22) as written, ``theta_AB``
updated with ``phi`` and the a-priori error ``eps`` it shares with ``theta_M``.
``IDENT_COMB`` runs the same recursion on period-differenced signals
``e~(k) = e(k) - e(k-P)``, ``a~(k) = a(k) - a(k-P)`` (``P = fs / f0`` samples, ``a = u + u_A``
the whole injected signal), for which ``e~ = (B/A) a~`` (plus noise) holds with every
``P``-periodic component (the runout, the converged part of ``u_A``) removed and the
changes of ``u_A`` during adaptation accounted for, so the plant parameters no longer share the periodic part of the error
with ``theta_M``. ``IDENT_AVERAGED`` does the same on ``e`` averaged synchronously over
``2P`` samples (the period of the half-harmonic multisine excitation): the running mean
``e_bar[k mod 2P] += mu (e(k) - e_bar[k mod 2P])``, ``mu = max(1 / n, avg_floor)`` at the
``n``-th pass (and the same for ``a``), gives ``e~(k) = e_bar[k] - e_bar[k - P]``, the
response to ``a~ = a_bar[k] - a_bar[k - P]`` with the
non-periodic part (NRRO, noise) averaged down, which removes the equation-error bias the
NRRO causes. ``IDENT_COMB_OE`` and ``IDENT_COMB_REL`` run ``IDENT_COMB`` on ``e~``, ``a~``
filtered by ``1 / W`` (regressors and target alike: ``x_f(k) = x(k) - sum w_i x_f(k-i)``), ``W``
refreshed every ``I_W_INTERVAL`` samples from the current estimate (:func:`_refresh_weight`):
the equation error ``A e~ - B a~`` of the comb fit weighs the model error by ``|A|^2``, small
near the closed loop's resonances; over ``W = A_hat`` (Steiglitz-McBride) it is the output
error at the fixed point (weight 1), over ``W = B_hat`` the relative output error
``1 - R_hat / R`` (weight ``1 / |R|^2``, the error the control rule's equilibrium depends on).
``theta_M`` is updated by (22) with ``eps`` of (20)-(21) in every case.

Projections of Remark 4: from ``control_start`` on, every ``a_check_interval`` samples the
roots of ``A_hat`` are tested (Schur-Cohn) and, when one is on or outside the unit circle, all are
scaled radially so that the largest modulus is ``1 - a_margin`` (before ``control_start``
the estimates are not used, and projecting the first RLS iterates, often unstable, would
bias the estimate for good under ``gamma_1 = 1/k``; condition 3 of Theorem 1 only asks for
``A_hat`` stable infinitely often). ``D_B^-1`` uses ``B_hat(exp(j w_h))`` floored in
magnitude at ``b_floor_rel`` times its largest value over the compensated harmonics,
refreshed every ``inverse_interval`` samples. The
control rule (24) starts at ``control_start`` once the identification has started and
``B_hat`` is non-zero.

State layout (indices below): ``vec`` holds ``theta`` (``2 n_A``), ``phi``, ``phi~``, the
scratch ``F^-1 phi``, the Schur-Cohn row and the prefilter ``w`` (``n_A``); ``mats[0]`` is ``F^-1``, ``mats[1]`` the
warm-up sum; ``harm`` has one column per modelled harmonic (rows: frequency, rotation, phasor,
``theta_M``, ``theta_M`` at the control start); ``ctrl`` one column per compensated harmonic
(rows: ``theta_D``, ``D_B^-1``, ``exp(-j i w_h)``; column-wise layouts let the loops over the
harmonics vectorise); ``ring`` the last ``P`` samples of ``e``, the last ``2P`` of ``a`` and
the synchronous averages of ``e`` and ``a``;
``log`` one row per logged sample (``k``, ``theta_A``, ``theta_B``, ``theta_M``, ``|theta_D|``,
mean ``eps^2``, ``u_A``).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numba
import numpy as np

__all__ = ["AFCState", "afc_step", "schur_stable", "new_state"]

# cfg (float parameters)
C_ALPHA, C_BETA, C_G1_POW, C_G1_FLOOR, C_G2_0, C_G2_K, C_G2_POW, C_G2_FLOOR, C_BFLOOR, C_FS, \
    C_AMARGIN, C_AVG_FLOOR, C_WMARGIN, C_EMPH, C_ALPHA_2, C_BETA_2 = range(16)
N_CFG = 16
# icfg (integer parameters)
I_WARMUP, I_START, I_LOG, I_RESYNC, I_INV_INTERVAL, I_MODE, I_PROJECT, I_NCTRL, I_IDENT, \
    I_PERIOD, I_NA, I_CHECK_INTERVAL, I_W_INTERVAL, I_ID_STOP, I_AVG, I_RESCALE = range(16)
N_ICFG = 16
NEVER = 2 ** 62                   # I_ID_STOP of an identification that never stops
MODE_OFF, MODE_ADAPT, MODE_REPLAY = 0, 1, 2
IDENT_SEED, IDENT_COMB, IDENT_AVERAGED, IDENT_COMB_OE, IDENT_COMB_REL = 0, 1, 2, 3, 4
# cnt (integer counters)
K_NEXT, K_READY, K_STARTED, K_ROWS, K_NPROJ_A, K_NFLOOR, K_NSAMPLES, K_NID = range(8)
N_CNT = 8
# sc (float scalars)
S_F, S_EPS2, S_NEPS, S_UAMAX = range(4)
N_SC = 4
# harm columns
H_FREQ, H_RC, H_RS, H_C, H_S, H_MS, H_MC, H_M0S, H_M0C = range(9)
N_HARM = 9
# ctrl columns (then 2 n_A columns of exp(-j i w_h): re, im of i = 1, 2, ...)
D_S, D_C, D_IR, D_II = range(4)
N_CTRL0 = 4

AFCState = namedtuple("AFCState", ["cfg", "icfg", "cnt", "sc", "vec", "mats", "harm", "ctrl", "ring",
                                   "exc", "log"])


def vec_offsets(na: int) -> dict[str, int]:
    """Offsets of ``theta``, ``phi``, ``phic``, ``pphi``, ``work``, ``wf`` in ``vec`` (and its size)."""
    nt = 2 * na
    return {"theta": 0, "phi": nt, "phic": 2 * nt, "pphi": 3 * nt, "work": 4 * nt, "wf": 4 * nt + 2 * (na + 1),
            "size": 4 * nt + 2 * (na + 1) + na}


def log_width(na: int, nh: int) -> int:
    """Columns of a log row: k, theta_A, theta_B, theta_M (2 n_h), |theta_D|, mean eps^2, u_A."""
    return 1 + 2 * na + 2 * nh + 3


def new_state(cfg, icfg, freqs, n_ctrl, period, exc, n_log, xd=None) -> AFCState:
    """A fresh state for ``freqs`` (Hz, compensated first), ``icfg[I_NA]`` and the excitation."""
    na = int(icfg[I_NA])
    nh = len(freqs)
    fs = float(cfg[C_FS])
    w = 2 * np.pi * np.asarray(freqs, dtype=float) / fs
    harm = np.zeros((N_HARM, nh))
    harm[H_FREQ] = freqs
    harm[H_RC] = np.cos(w)
    harm[H_RS] = np.sin(w)
    ctrl = np.zeros((N_CTRL0 + 2 * na, n_ctrl))
    for i in range(na):
        ctrl[N_CTRL0 + 2 * i] = np.cos((i + 1) * w[:n_ctrl])
        ctrl[N_CTRL0 + 2 * i + 1] = -np.sin((i + 1) * w[:n_ctrl])
    if xd is not None:
        ctrl[D_S], ctrl[D_C] = xd[0], xd[1]
    sc = np.zeros(N_SC)
    sc[S_F] = float(nh)
    nt = 2 * na
    return AFCState(cfg=np.asarray(cfg, dtype=float), icfg=np.asarray(icfg, dtype=np.int64),
                    cnt=np.zeros(N_CNT, dtype=np.int64), sc=sc, vec=np.zeros(vec_offsets(na)["size"]),
                    mats=np.zeros((2, nt, nt)), harm=harm, ctrl=ctrl, ring=np.zeros((4, 2 * max(int(period), 1))),
                    exc=np.ascontiguousarray(exc, dtype=float), log=np.zeros((int(n_log), log_width(na, nh))))


@numba.njit(cache=True, inline="always")
def _schur(vec, a0, w0, n):
    """Schur-Cohn test of ``z^n + a_1 z^(n-1) + ... + a_n`` (``a = vec[a0:a0+n]``; ``vec[w0:w0+n+1]`` scratch)."""
    vec[w0] = 1.0
    for i in range(n):
        vec[w0 + i + 1] = vec[a0 + i]
    m = n
    while m > 0:
        km = vec[w0 + m] / vec[w0]
        if abs(km) >= 1.0:
            return False
        d = 1.0 / (1.0 - km * km)
        i, j = 0, m
        while i < j:
            ci = vec[w0 + i]
            cj = vec[w0 + j]
            vec[w0 + i] = (ci - km * cj) * d
            if j < m:
                vec[w0 + j] = (cj - km * ci) * d
            i += 1
            j -= 1
        if i == j and i < m:
            vec[w0 + i] = vec[w0 + i] * (1.0 - km) * d
        m -= 1
    return True


@numba.njit(cache=True)
def schur_stable(a):
    """Whether ``z^n + a[0] z^(n-1) + ... + a[n-1]`` has every root strictly inside |z| = 1."""
    n = a.size
    vec = np.empty(2 * n + 1)
    vec[:n] = a
    return _schur(vec, 0, n, n)


@numba.njit(cache=True)
def _project_a(st, na, w0):
    """Radial projection of ``A_hat`` into the stable polynomials (Remark 4); True when changed."""
    vec = st.vec
    for i in range(na):
        vec[w0 + na + 1 + i] = -vec[i]          # a_i = -theta_A[i], behind the Schur row
    if _schur(vec, w0 + na + 1, w0, na):
        return False
    c = np.empty(na + 1, dtype=np.complex128)
    c[0] = 1.0
    for i in range(na):
        c[i + 1] = -vec[i]
    rho = np.max(np.abs(np.roots(c)))
    lam = (1.0 - st.cfg[C_AMARGIN]) / rho
    scale = 1.0
    for i in range(na):
        scale *= lam
        vec[i] *= scale
    return True


@numba.njit(cache=True)
def _refresh_weight(st, na, o_w):
    """The prefilter ``W`` of the weighted comb identifications from the current estimates (True when set).

    ``IDENT_COMB_OE``: ``W = A_hat`` (Steiglitz-McBride: at the fixed point the equation error
    ``A e~ - B a~`` divided by ``A_hat`` is the output error ``e~ - (B/A) a~``);
    ``IDENT_COMB_REL``: ``W = B_hat`` without its delay (the equation error over ``B_hat`` is the
    relative output error ``(e~ - (B/A) a~) / (B/A)`` at the fixed point). Only ``|W(e^jw)|``
    matters: roots outside the unit circle are reflected to ``1 / conj(z)`` and every root is
    pulled radially to at most ``1 - C_WMARGIN`` (a stable ``1/W``); ``W`` is then made monic,
    ``W = 1 + w_1 q^-1 + ... + w_m q^-m`` with ``w`` in ``vec[o_w:o_w+na]`` (``m = n_A`` or ``n_A - 1``).
    With ``C_EMPH = rho > 0`` (``IDENT_COMB_REL`` only) ``W`` is multiplied by ``1 - rho q^-1``, the
    emphasis of the excitation's spectrum, so the fit weighs every line as with a flat excitation.
    """
    vec = st.vec
    rel = st.icfg[I_IDENT] == IDENT_COMB_REL
    m = na - 1 if rel else na
    if m <= 0:
        return False
    c = np.empty(m + 1, dtype=np.complex128)
    if rel:
        big = 0.0
        for i in range(na):
            big = max(big, abs(vec[na + i]))
        if big == 0.0 or abs(vec[na]) < 1e-9 * big:
            return False
        for i in range(na):
            c[i] = vec[na + i] / vec[na]
    else:
        c[0] = 1.0
        for i in range(na):
            c[i + 1] = -vec[i]
    for i in range(m + 1):
        if not np.isfinite(c[i].real):
            return False
    roots = np.roots(c)
    rmax = 1.0 - st.cfg[C_WMARGIN]
    rho = st.cfg[C_EMPH]
    w = np.zeros(m + 2, dtype=np.complex128)
    w[0] = 1.0
    for j in range(m):
        z = roots[j]
        r = abs(z)
        if r > 1.0:
            z = 1.0 / np.conj(z)
            r = 1.0 / r
        if r > rmax:
            z = z * (rmax / r)
        for i in range(j + 1, 0, -1):        # (1 - z q^-1) times the product so far
            w[i] = w[i] - z * w[i - 1]
    if rho > 0.0 and m < na:
        m += 1                               # the excitation's emphasis (1 - rho q^-1) compensated
        for i in range(m, 0, -1):
            w[i] = w[i] - rho * w[i - 1]
    for i in range(na):
        vec[o_w + i] = w[i + 1].real if i < m else 0.0
    return True


@numba.njit(cache=True)
def _resync(harm, k, fs):
    """Exact phasors at sample ``k`` (the rotation recursion restarts from them)."""
    for h in range(harm.shape[1]):
        x = harm[H_FREQ, h] * k / fs
        x -= math.floor(x)
        harm[H_C, h] = math.cos(2.0 * math.pi * x)
        harm[H_S, h] = math.sin(2.0 * math.pi * x)


@numba.njit(cache=True, inline="always")
def _update_binv(vec, ctrl, cnt, na, bfloor):
    """``D_B^-1``: ``1 / B_hat(exp(j w_h))`` of the compensated harmonics, magnitude floored (Remark 4)."""
    nc = ctrl.shape[1]
    bmax2 = 0.0
    br_row = ctrl[D_IR]
    bi_row = ctrl[D_II]
    b = vec[na]
    wr = ctrl[N_CTRL0]
    wi = ctrl[N_CTRL0 + 1]
    for h in range(nc):
        br_row[h] = b * wr[h]
        bi_row[h] = b * wi[h]
    for i in range(1, na):
        b = vec[na + i]
        wr = ctrl[N_CTRL0 + 2 * i]
        wi = ctrl[N_CTRL0 + 2 * i + 1]
        for h in range(nc):
            br_row[h] += b * wr[h]
            bi_row[h] += b * wi[h]
    for h in range(nc):
        m2 = br_row[h] * br_row[h] + bi_row[h] * bi_row[h]
        if m2 > bmax2:
            bmax2 = m2
    if bmax2 <= 0.0:
        return False
    floor2 = bfloor * bfloor * bmax2
    for h in range(nc):
        br = ctrl[D_IR, h]
        bi = ctrl[D_II, h]
        m2 = br * br + bi * bi
        if m2 < floor2:
            cnt[K_NFLOOR] += 1
            if m2 > 0.0:
                s = math.sqrt(floor2 / m2)
                br *= s
                bi *= s
            else:
                br = math.sqrt(floor2)
                bi = 0.0
            m2 = floor2
        inv = 1.0 / m2
        ctrl[D_IR, h] = br * inv        # 1/B = conj(B) / |B|^2
        ctrl[D_II, h] = -bi * inv
    return True


@numba.njit(cache=True, inline="always")
def _rls(vec, mats, cnt, cfg, warmup, p0, eps, na, o_pphi):
    """Plant parameters: (22) with ``gamma_1`` in RLS form (``F^-1`` in ``mats[0]``) after the warm-up.

    The regressor is ``vec[p0:p0+2 n_A]`` and ``eps`` its error (eq. 22 as written, or the
    period-differenced ones); ``K_NID`` counts the updates.
    """
    nt = 2 * na
    n = cnt[K_NID]
    cnt[K_NID] = n + 1
    if cnt[K_READY] == 0:
        acc = mats[1]
        for i in range(nt):
            for j in range(nt):
                acc[i, j] += vec[p0 + i] * vec[p0 + j]
        if n + 1 >= warmup:
            tr = 0.0
            for i in range(nt):
                tr += acc[i, i]
            if tr > 0.0:
                f0 = acc / (n + 1.0)
                for i in range(nt):
                    f0[i, i] += 1e-9 * f0[i, i] + 1e-15 * tr / ((n + 1.0) * nt)
                mats[0, :, :] = np.linalg.inv(f0)
                for i in range(nt):
                    for j in range(i):
                        mats[0, i, j] = 0.0       # the lower triangle is not used
                cnt[K_READY] = 1
                cnt[K_NID] = 1                    # F(0) weighs as one update: theta starts at 0
        return
    P = mats[0]                     # F^-1, kept symmetric: only its upper triangle is read
    pw = cfg[C_G1_POW]
    g1 = 1.0 / (n + 1.0) if pw == 1.0 else (n + 1.0) ** (-pw)
    if g1 < cfg[C_G1_FLOOR]:
        g1 = cfg[C_G1_FLOOR]
    lam = 1.0 - g1
    den = lam / g1
    pphi = vec[o_pphi:o_pphi + nt]
    x = vec[p0:p0 + nt]
    for i in range(nt):
        pphi[i] = 0.0
    for i in range(nt):
        xi = x[i]
        pii = P[i, i] * xi
        for j in range(i + 1, nt):
            pij = P[i, j]
            pii += pij * x[j]
            pphi[j] += pij * xi
        pphi[i] += pii
    for i in range(nt):
        den += x[i] * pphi[i]
    g = eps / den
    for i in range(nt):
        vec[i] += pphi[i] * g
    inv_den = 1.0 / den
    inv_lam = 1.0 / lam
    for i in range(nt):
        pi = pphi[i] * inv_den
        for j in range(i, nt):
            P[i, j] = (P[i, j] - pi * pphi[j]) * inv_lam


@numba.njit(cache=True)
def afc_step(st, k, y, u_prev):
    """One sample of the seed's algorithm; returns the contribution ``a(k) = u_A(k) + u(k)``."""
    st.cnt[K_NSAMPLES] += 1
    mode = st.icfg[I_MODE]
    if mode == MODE_OFF:
        return 0.0
    cfg = st.cfg
    icfg = st.icfg
    cnt = st.cnt
    sc = st.sc
    harm = st.harm
    ctrl = st.ctrl
    vec = st.vec
    nh = harm.shape[1]
    nc = ctrl.shape[1]
    na = icfg[I_NA]
    nt = 2 * na
    o_phi, o_phic, o_pphi, o_work = nt, 2 * nt, 3 * nt, 4 * nt
    o_w = o_work + 2 * (na + 1)
    if k != cnt[K_NEXT] or k % icfg[I_RESYNC] == 0:
        _resync(harm, k, cfg[C_FS])
    cnt[K_NEXT] = k + 1
    # u_A(k) = theta_D(k)' phi_R(k)  (15)
    ua = 0.0
    for h in range(nc):
        ua += ctrl[D_S, h] * harm[H_S, h] + ctrl[D_C, h] * harm[H_C, h]
    if mode == MODE_REPLAY:
        for h in range(nh):
            c = harm[H_C, h]
            s = harm[H_S, h]
            harm[H_C, h] = c * harm[H_RC, h] - s * harm[H_RS, h]
            harm[H_S, h] = s * harm[H_RC, h] + c * harm[H_RS, h]
        return ua
    # a-priori prediction (20) and error (21)
    yhat = 0.0
    for i in range(nt):
        yhat += vec[i] * vec[o_phi + i]
    for h in range(nh):
        yhat += harm[H_MS, h] * harm[H_S, h] + harm[H_MC, h] * harm[H_C, h]
    eps = y - yhat
    sc[S_EPS2] += eps * eps
    sc[S_NEPS] += 1.0
    u = st.exc[k % st.exc.size]
    # plant parameters (22), until I_ID_STOP (then theta_A, theta_B are frozen)
    if k >= icfg[I_ID_STOP]:
        pass
    elif icfg[I_IDENT] == IDENT_SEED:
        _rls(vec, st.mats, cnt, cfg, icfg[I_WARMUP], o_phi, eps, na, o_pphi)
    else:
        ring = st.ring
        period = icfg[I_PERIOD]
        j2 = k % (2 * period)
        jp = (j2 + period) % (2 * period)           # k - P on the 2P ring
        a_in = u + ua                               # everything injected at the plant input
        ident = icfg[I_IDENT]
        if icfg[I_AVG] == 0:
            du = a_in - ring[1, jp]
            ring[1, j2] = a_in
            j = k % period
            de = y - ring[0, j]
            ring[0, j] = y
            first = period + na
        else:
            npass = k // (2 * period) + 1
            mu = 1.0 / npass
            if mu < cfg[C_AVG_FLOOR]:
                mu = cfg[C_AVG_FLOOR]
            ring[2, j2] += mu * (y - ring[2, j2])
            ring[3, j2] += mu * (a_in - ring[3, j2])
            de = ring[2, j2] - ring[2, jp]
            du = ring[3, j2] - ring[3, jp]
            first = 2 * period + na
        if ident >= IDENT_COMB_OE:
            # the weighted forms: e~, a~ through 1/W (phic holds the filtered past)
            if cnt[K_READY] != 0 and k % icfg[I_W_INTERVAL] == 0:
                _refresh_weight(st, na, o_w)
            for i in range(na):
                wi = vec[o_w + i]
                de -= wi * vec[o_phic + i]
                du -= wi * vec[o_phic + na + i]
        if k >= first:
            ec = de
            for i in range(nt):
                ec -= vec[i] * vec[o_phic + i]
            _rls(vec, st.mats, cnt, cfg, icfg[I_WARMUP], o_phic, ec, na, o_pphi)
        for i in range(na - 1, 0, -1):
            vec[o_phic + i] = vec[o_phic + i - 1]
            vec[o_phic + na + i] = vec[o_phic + na + i - 1]
        vec[o_phic] = de
        vec[o_phic + na] = du
    started = k >= icfg[I_START] and cnt[K_READY] != 0
    if started and icfg[I_PROJECT] != 0 and k % icfg[I_CHECK_INTERVAL] == 0 and _project_a(st, na, o_work):
        cnt[K_NPROJ_A] += 1
    # residual parameters: stochastic gradient of (22) with gamma_2 and f
    g2 = cfg[C_G2_0] / (1.0 + k / cfg[C_G2_K]) ** cfg[C_G2_POW]
    if g2 < cfg[C_G2_FLOOR]:
        g2 = cfg[C_G2_FLOOR]
    sc[S_F] += g2 * (nh - sc[S_F])          # phi_R' phi_R = n_h exactly
    step = g2 / sc[S_F] * eps
    control = False
    if started:
        if cnt[K_STARTED] == 0 or k % icfg[I_INV_INTERVAL] == 0:
            ok = _update_binv(vec, ctrl, cnt, na, cfg[C_BFLOOR])
            if ok and cnt[K_STARTED] == 0:
                cnt[K_STARTED] = 1
                for h in range(nh):
                    harm[H_M0S, h] = harm[H_MS, h] + step * harm[H_S, h]
                    harm[H_M0C, h] = harm[H_MC, h] + step * harm[H_C, h]
        control = cnt[K_STARTED] != 0
    h0 = 0
    if control:
        alpha = cfg[C_ALPHA]
        beta = cfg[C_BETA]
        if k >= icfg[I_RESCALE]:             # the rescaled rule: the same alpha / (1 - beta), another notch width
            alpha = cfg[C_ALPHA_2]
            beta = cfg[C_BETA_2]
        for h in range(nc):
            c = harm[H_C, h]
            s = harm[H_S, h]
            xr = harm[H_MS, h] + step * s
            xi = harm[H_MC, h] + step * c
            harm[H_MS, h] = xr
            harm[H_MC, h] = xi
            ir = ctrl[D_IR, h]
            ii = ctrl[D_II, h]
            ctrl[D_S, h] = beta * ctrl[D_S, h] - alpha * (xr * ir - xi * ii)      # (24)
            ctrl[D_C, h] = beta * ctrl[D_C, h] - alpha * (xr * ii + xi * ir)
            harm[H_C, h] = c * harm[H_RC, h] - s * harm[H_RS, h]
            harm[H_S, h] = s * harm[H_RC, h] + c * harm[H_RS, h]
        h0 = nc
    for h in range(h0, nh):
        c = harm[H_C, h]
        s = harm[H_S, h]
        harm[H_MS, h] += step * s
        harm[H_MC, h] += step * c
        harm[H_C, h] = c * harm[H_RC, h] - s * harm[H_RS, h]
        harm[H_S, h] = s * harm[H_RC, h] + c * harm[H_RS, h]
    if abs(ua) > sc[S_UAMAX]:
        sc[S_UAMAX] = abs(ua)
    if k % icfg[I_LOG] == 0 and cnt[K_ROWS] < st.log.shape[0]:
        _log(st, k, na, ua)
    # regressor shift: e(k), u(k) become e(k-1), u(k-1)
    for i in range(na - 1, 0, -1):
        vec[o_phi + i] = vec[o_phi + i - 1]
        vec[o_phi + na + i] = vec[o_phi + na + i - 1]
    vec[o_phi] = y
    vec[o_phi + na] = u
    return ua + u


@numba.njit(cache=True)
def _log(st, k, na, ua):
    """One row of the decimated logs."""
    r = st.cnt[K_ROWS]
    row = st.log[r]
    harm = st.harm
    ctrl = st.ctrl
    row[0] = k
    for i in range(2 * na):
        row[1 + i] = st.vec[i]
    o = 1 + 2 * na
    for h in range(harm.shape[1]):
        row[o + 2 * h] = harm[H_MS, h]
        row[o + 2 * h + 1] = harm[H_MC, h]
    o += 2 * harm.shape[1]
    dn = 0.0
    for h in range(ctrl.shape[1]):
        dn += ctrl[D_S, h] ** 2 + ctrl[D_C, h] ** 2
    row[o] = math.sqrt(dn)
    row[o + 1] = st.sc[S_EPS2] / max(st.sc[S_NEPS], 1.0)
    row[o + 2] = ua
    st.sc[S_EPS2] = 0.0
    st.sc[S_NEPS] = 0.0
    st.cnt[K_ROWS] = r + 1
