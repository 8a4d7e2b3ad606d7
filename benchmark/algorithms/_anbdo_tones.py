"""Tone map of the adaptive narrow-band disturbance observer (private, compiled).

The adapted parameters ``theta = (a_1 .. a_n)`` are the free coefficients of the
mirror-symmetric ``A(z^-1) = prod_i (1 - x_i z^-1 + z^-2)``, ``x_i = 2 cos(omega_i)``
(2013 seed, eq. 12). This module maps ``x -> theta`` (:func:`theta_from_x`), ``theta ->
x`` (:func:`roots_x`) and projects an estimate into the search band
(:func:`project`). No function allocates; they are compiled without reference counting
like the kernel (see :mod:`benchmark.algorithms._anbdo_kernels`).
"""
from __future__ import annotations

import math

import numba

from ..qfilter import tone_poly

__all__ = ["theta_from_x", "roots_x", "project", "hessenberg_eigenvalues"]


@numba.njit(cache=True, _nrt=False)
def theta_from_x(x, n, theta, apoly):
    """Expand ``prod (1 - x_i z^-1 + z^-2)`` into ``apoly`` and ``theta = a_1..a_n``."""
    tone_poly(x, n, apoly)
    for i in range(n):
        theta[i] = apoly[i + 1]


@numba.njit(cache=True, _nrt=False)
def roots_x(theta, n, x, work):
    """Roots ``x_i = 2 cos(omega_i)`` of the disturbance polynomial of ``theta``.

    ``z^n A(z^-1) = prod (s - x_i)`` with ``s = z + z^-1`` is a polynomial of degree
    ``n`` in ``s``. For ``n <= 3`` its roots have closed forms (quadratic formula,
    trigonometric and Cardano forms of the cubic); for ``n > 3`` they are the
    eigenvalues of the Chebyshev colleague matrix of the same polynomial in
    ``y = s / 2 = cos(omega)`` (``P(y) = a_n T_0 + 2 sum_j a_{n-j} T_j(y)``, as
    :func:`benchmark.qfilter.frequencies_from_params`), found by the real
    Hessenberg QR iteration :func:`hessenberg_eigenvalues` in ``work`` (shape
    ``(n + 4, n + 1)``).

    Parameters
    ----------
    theta : ndarray
        ``n`` parameters.
    n : int
        Number of tones (any ``n >= 1``).
    x : ndarray
        Out: the ``n`` roots, unsorted. A complex pair is replaced by its real part
        (twice); if the QR iteration fails, ``x`` keeps its previous values.
    work : ndarray
        Scratch for ``n > 3`` (unused below).

    Returns
    -------
    int
        1 when every root is real, 0 otherwise (an invalid ``theta``).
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
    if n == 3:
        return _cubic_roots(theta, x)
    return _colleague_roots(theta, n, x, work)


@numba.njit(cache=True, _nrt=False)
def _cubic_roots(theta, x):
    """n = 3: roots of s^3 + a1 s^2 + (a2 - 3) s + (a3 - 2 a1)."""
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


@numba.njit(cache=True, _nrt=False)
def _colleague_roots(theta, n, x, work):
    """n > 3: eigenvalues of the colleague matrix of P(y), x = 2 y (see :func:`roots_x`)."""
    # Chebyshev coefficients c_0..c_n of P(y) in row n + 3: c_0 = a_n, c_j = 2 a_{n-j}, c_n = 2
    cheb = n + 3
    work[cheb, 0] = theta[n - 1]
    for j in range(1, n):
        work[cheb, j] = 2.0 * theta[n - 1 - j]
    work[cheb, n] = 2.0
    # colleague matrix, 1-based in rows/columns 1..n (numpy.polynomial.chebyshev.chebcompanion)
    for i in range(n + 1):
        for j in range(n + 1):
            work[i, j] = 0.0
    half_root = math.sqrt(0.5)
    work[1, 2] = half_root
    work[2, 1] = half_root
    for i in range(2, n):
        work[i, i + 1] = 0.5
        work[i + 1, i] = 0.5
    lead = work[cheb, n]
    for i in range(n):
        scale = (1.0 / half_root) if i == 0 else 1.0     # scl_i / scl_{n-1}
        work[i + 1, n] -= work[cheb, i] / lead * scale * 0.5
    if not hessenberg_eigenvalues(work, n, n + 1, n + 2):
        return 0
    real = 1
    for i in range(n):
        x[i] = 2.0 * work[n + 1, i + 1]
        if work[n + 2, i + 1] != 0.0:
            real = 0
    return real


@numba.njit(cache=True, _nrt=False)
def _sign(a, b):
    """``|a|`` with the sign of ``b`` (``b = 0`` counts as positive)."""
    return abs(a) if b >= 0.0 else -abs(a)


@numba.njit(cache=True, _nrt=False)
def hessenberg_eigenvalues(a, n, row_re, row_im):
    """Eigenvalues of the upper Hessenberg matrix ``a[1:n+1, 1:n+1]`` (destroyed).

    Shifted QR (Francis double shift) in real arithmetic, after the classic EISPACK
    ``hqr``: a real eigenvalue has an imaginary part of exactly 0, a complex pair is
    ``re +- j im``. The real parts go to ``a[row_re, 1:n+1]``, the imaginary parts to
    ``a[row_im, 1:n+1]``. Returns False when an eigenvalue needs more than 30 iterations.
    """
    anorm = 0.0
    for i in range(1, n + 1):
        for j in range(max(i - 1, 1), n + 1):
            anorm += abs(a[i, j])
    nn = n
    t = 0.0
    p = q = r = x = y = z = w = 0.0
    while nn >= 1:
        its = 0
        while True:
            ll = nn
            while ll >= 2:                      # a small subdiagonal element splits the matrix
                s = abs(a[ll - 1, ll - 1]) + abs(a[ll, ll])
                if s == 0.0:
                    s = anorm
                if abs(a[ll, ll - 1]) + s == s:
                    a[ll, ll - 1] = 0.0
                    break
                ll -= 1
            x = a[nn, nn]
            if ll == nn:                        # one root found
                a[row_re, nn] = x + t
                a[row_im, nn] = 0.0
                nn -= 1
            else:
                y = a[nn - 1, nn - 1]
                w = a[nn, nn - 1] * a[nn - 1, nn]
                if ll == nn - 1:                # two roots found
                    p = 0.5 * (y - x)
                    q = p * p + w
                    z = math.sqrt(abs(q))
                    x += t
                    if q >= 0.0:                # a real pair
                        z = p + _sign(z, p)
                        a[row_re, nn - 1] = x + z
                        a[row_re, nn] = x + z
                        if z != 0.0:
                            a[row_re, nn] = x - w / z
                        a[row_im, nn - 1] = 0.0
                        a[row_im, nn] = 0.0
                    else:                       # a complex pair
                        a[row_re, nn - 1] = x + p
                        a[row_re, nn] = x + p
                        a[row_im, nn - 1] = -z
                        a[row_im, nn] = z
                    nn -= 2
                else:                           # no root yet: a QR step
                    if its == 30:
                        return False
                    if its == 10 or its == 20:  # exceptional shift
                        t += x
                        for i in range(1, nn + 1):
                            a[i, i] -= x
                        s = abs(a[nn, nn - 1]) + abs(a[nn - 1, nn - 2])
                        x = 0.75 * s
                        y = x
                        w = -0.4375 * s * s
                    its += 1
                    mm = nn - 2
                    while mm >= ll:             # two consecutive small subdiagonal elements
                        z = a[mm, mm]
                        r = x - z
                        s = y - z
                        p = (r * s - w) / a[mm + 1, mm] + a[mm, mm + 1]
                        q = a[mm + 1, mm + 1] - z - r - s
                        r = a[mm + 2, mm + 1]
                        s = abs(p) + abs(q) + abs(r)
                        p /= s
                        q /= s
                        r /= s
                        if mm == ll:
                            break
                        u = abs(a[mm, mm - 1]) * (abs(q) + abs(r))
                        v = abs(p) * (abs(a[mm - 1, mm - 1]) + abs(z) + abs(a[mm + 1, mm + 1]))
                        if u + v == v:
                            break
                        mm -= 1
                    for i in range(mm + 2, nn + 1):
                        a[i, i - 2] = 0.0
                        if i != mm + 2:
                            a[i, i - 3] = 0.0
                    for k in range(mm, nn):    # double QR step on rows ll..nn, columns mm..nn
                        if k != mm:
                            p = a[k, k - 1]
                            q = a[k + 1, k - 1]
                            r = 0.0
                            if k != nn - 1:
                                r = a[k + 2, k - 1]
                            x = abs(p) + abs(q) + abs(r)
                            if x != 0.0:
                                p /= x
                                q /= x
                                r /= x
                        s = _sign(math.sqrt(p * p + q * q + r * r), p)
                        if s != 0.0:
                            if k == mm:
                                if ll != mm:
                                    a[k, k - 1] = -a[k, k - 1]
                            else:
                                a[k, k - 1] = -s * x
                            p += s
                            x = p / s
                            y = q / s
                            z = r / s
                            q /= p
                            r /= p
                            for j in range(k, nn + 1):
                                p = a[k, j] + q * a[k + 1, j]
                                if k != nn - 1:
                                    p += r * a[k + 2, j]
                                    a[k + 2, j] -= p * z
                                a[k + 1, j] -= p * y
                                a[k, j] -= p * x
                            mmin = nn if nn < k + 3 else k + 3
                            for i in range(ll, mmin + 1):
                                p = x * a[i, k] + y * a[i, k + 1]
                                if k != nn - 1:
                                    p += z * a[i, k + 2]
                                    a[i, k + 2] -= p * r
                                a[i, k + 1] -= p * q
                                a[i, k] -= p
            if ll >= nn - 1:
                break
    return True


@numba.njit(cache=True, _nrt=False)
def sort_descending(x, n):
    """Insertion sort of ``x[:n]`` in place, descending ``x = 2 cos(omega)`` = ascending frequency."""
    for i in range(1, n):
        v = x[i]
        j = i - 1
        while j >= 0 and x[j] < v:
            x[j + 1] = x[j]
            j -= 1
        x[j + 1] = v


@numba.njit(cache=True, _nrt=False)
def project(theta, n, x, x_lo, x_hi, apoly, work):
    """Roots of ``theta`` clipped to ``[x_lo, x_hi]``, sorted by frequency (descending x).

    ``theta`` is re-expanded from the clipped roots when a root was complex or out of
    band. Returns 1 when projected, else 0.
    """
    real = roots_x(theta, n, x, work)
    moved = 1 - real
    for i in range(n):
        v = x[i]
        if v < x_lo:
            x[i] = x_lo
            moved = 1
        elif v > x_hi:
            x[i] = x_hi
            moved = 1
    sort_descending(x, n)
    if moved:
        theta_from_x(x, n, theta, apoly)
    return moved
