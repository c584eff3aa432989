"""Compiled (numba) kernels of the QFT bound computation.

Conventions: gains in dB, ``-inf``/``+inf`` for ``g -> 0`` / ``g -> inf``;
interval arrays are ``(..., cap)`` padded with NaN plus a count array.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_INF = math.inf


def run_with_cap(fn, *args, cap: int = 8):
    """Call the kernel ``fn(*args, cap)`` again with a larger interval capacity until no
    count overflows; returns ``lo, hi`` trimmed to the largest count (at least 1) and
    ``count``."""
    while True:
        lo, hi, cnt = fn(*args, cap)
        need = int(cnt.max()) if cnt.size else 0
        if need <= cap:
            n = max(need, 1)
            return lo[:, :, :n], hi[:, :, :n], cnt
        cap = need


@nb.njit(cache=True, inline="always")
def _db(g):
    return g


@nb.njit(cache=True)
def _to_db(lo, hi, cnt):
    F, P, cap = lo.shape
    for f in range(F):
        for p in range(P):
            for i in range(min(cnt[f, p], cap)):
                for arr in (lo, hi):
                    g = arr[f, p, i]
                    if g <= 0.0:
                        arr[f, p, i] = -_INF
                    elif g < _INF:
                        arr[f, p, i] = 20.0 * math.log10(g)


@nb.njit(cache=True)
def _forbidden(A, B, C, tlo, thi, m):
    """Append the forbidden set of ``A g^2 + B g + C >= 0`` on ``g > 0`` (dB)."""
    if A == 0.0:
        if B == 0.0:
            if C < 0.0:
                tlo[m] = 0.0
                thi[m] = _INF
                m += 1
            return m
        root = -C / B
        if B > 0.0:
            if root > 0.0:
                tlo[m] = 0.0
                thi[m] = _db(root)
                m += 1
        else:
            tlo[m] = _db(max(root, 0.0))
            thi[m] = _INF
            m += 1
        return m
    disc = B * B - 4.0 * A * C
    if A > 0.0:
        if disc <= 0.0:
            return m
        sq = math.sqrt(disc)
        q = -0.5 * (B + math.copysign(sq, B))
        x1 = q / A
        x2 = C / q
        g1 = min(x1, x2)
        g2 = max(x1, x2)
        if g2 <= 0.0:
            return m
        tlo[m] = _db(max(g1, 0.0))
        thi[m] = _db(g2)
        return m + 1
    # A < 0: allowed between the roots
    if disc <= 0.0:
        tlo[m] = 0.0
        thi[m] = _INF
        return m + 1
    sq = math.sqrt(disc)
    q = -0.5 * (B + math.copysign(sq, B))
    x1 = q / A
    x2 = C / q
    g1 = min(x1, x2)
    g2 = max(x1, x2)
    if g2 <= 0.0:
        tlo[m] = 0.0
        thi[m] = _INF
        return m + 1
    if g1 > 0.0:
        tlo[m] = 0.0
        thi[m] = _db(g1)
        m += 1
    tlo[m] = _db(g2)
    thi[m] = _INF
    return m + 1


@nb.njit(cache=True)
def _emit_allowed(tlo, thi, m, out_lo, out_hi, cap, floor):
    """Complement in ``(floor, inf)`` of the union of ``m`` forbidden intervals; returns
    the count. ``floor`` is ``-inf`` on a dB axis and ``0`` on linear gains."""
    cnt = 0
    a = floor
    if m > 0:
        # fast path: all forbidden intervals overlap -> their union is one interval
        mxlo = tlo[0]
        mnhi = thi[0]
        mnlo = tlo[0]
        mxhi = thi[0]
        for j in range(1, m):
            mxlo = max(mxlo, tlo[j])
            mnhi = min(mnhi, thi[j])
            mnlo = min(mnlo, tlo[j])
            mxhi = max(mxhi, thi[j])
        if mxlo <= mnhi:
            if mnlo > floor:
                out_lo[0] = floor
                out_hi[0] = mnlo
                cnt = 1
            if mxhi < _INF:
                if cnt < cap:
                    out_lo[cnt] = mxhi
                    out_hi[cnt] = _INF
                cnt += 1
            return cnt
        order = np.argsort(tlo[:m])
        cur_lo = tlo[order[0]]
        cur_hi = thi[order[0]]
        for j in range(1, m + 1):
            if j < m:
                lo = tlo[order[j]]
                hi = thi[order[j]]
                if lo <= cur_hi:
                    if hi > cur_hi:
                        cur_hi = hi
                    continue
            # close the merged forbidden interval [cur_lo, cur_hi]
            if cur_lo > a:
                if cnt < cap:
                    out_lo[cnt] = a
                    out_hi[cnt] = cur_lo
                cnt += 1
            if cur_hi > a:
                a = cur_hi
            if j < m:
                cur_lo = lo
                cur_hi = hi
    if a < _INF:
        if cnt < cap:
            out_lo[cnt] = a
            out_hi[cnt] = _INF
        cnt += 1
    return cnt


@nb.njit(cache=True)
def quadratic_bounds(alpha, beta, gamma, theta, phi, active, cap):
    """Allowed ``|L0|`` (dB) for ``alpha g^2 + beta cos(phi+theta) g + gamma >= 0``, all k.

    ``alpha, beta, gamma, theta``: ``(F, K)``; ``phi``: ``(P,)`` rad; ``active``: ``(F,)``.
    Returns ``lo, hi`` ``(F, P, cap)`` and ``count`` ``(F, P)`` (count > cap: overflow).
    """
    F, K = alpha.shape
    P = phi.size
    lo = np.full((F, P, cap), np.nan)
    hi = np.full((F, P, cap), np.nan)
    cnt = np.zeros((F, P), dtype=np.int64)
    tlo = np.empty(2 * K)
    thi = np.empty(2 * K)
    bc = np.cos(theta) * beta
    bs = np.sin(theta) * beta
    for f in range(F):
        for p in range(P):
            m = 0
            cp = math.cos(phi[p])
            sp = math.sin(phi[p])
            if active[f]:
                for k in range(K):
                    B = bc[f, k] * cp - bs[f, k] * sp
                    m = _forbidden(alpha[f, k], B, gamma[f, k], tlo, thi, m)
            # linear gains here: g in (0, inf)
            cnt[f, p] = _emit_allowed(tlo, thi, m, lo[f, p], hi[f, p], cap, 0.0)
    _to_db(lo, hi, cnt)
    return lo, hi, cnt


@nb.njit(cache=True)
def intersect_allowed(los, his, cnts, cap):
    """Intersection of S allowed-interval sets ``(S, F, P, c)`` -> ``(F, P, cap)``."""
    S, F, P, c = los.shape
    lo = np.full((F, P, cap), np.nan)
    hi = np.full((F, P, cap), np.nan)
    cnt = np.zeros((F, P), dtype=np.int64)
    tlo = np.empty(S * (c + 1))
    thi = np.empty(S * (c + 1))
    for f in range(F):
        for p in range(P):
            m = 0
            for s in range(S):
                n = min(cnts[s, f, p], c)
                a = -_INF
                for i in range(n):
                    if los[s, f, p, i] > a:
                        tlo[m] = a
                        thi[m] = los[s, f, p, i]
                        m += 1
                    a = his[s, f, p, i]
                if a < _INF:
                    tlo[m] = a
                    thi[m] = _INF
                    m += 1
            cnt[f, p] = _emit_allowed(tlo, thi, m, lo[f, p], hi[f, p], cap, -_INF)
    return lo, hi, cnt


@nb.njit(cache=True, inline="always")
def _spread_excess(x, r, c, dm1):
    """Sign of ``max_k |T_k|^2 - delta^2 min_k |T_k|^2`` at ``|L0| = x`` dB (<= 0: allowed).

    Evaluated as ``D_max - delta^2 D_min`` with ``D_k = 1/|T_k|^2 = 1 + e_k``,
    ``e_k = v_k^2 + 2 c_k v_k``, ``v_k = 1/(g r_k)`` and ``dm1 = delta^2 - 1``:
    ``(e_max - e_min) - dm1 (1 + e_min)``; free of the cancellation of ``|T_k| -> 1``
    at large ``g`` (where tracking is decided when ``delta -> 1``).
    """
    vg = 10.0 ** (-x / 20.0)
    emax = -_INF
    emin = _INF
    for k in range(r.size):
        v = vg / r[k]
        e = v * (v + 2.0 * c[k])
        if e > emax:
            emax = e
        if e < emin:
            emin = e
        if emax - emin > dm1 * (1.0 + emin):  # the excess only grows with more plants
            break
    return (emax - emin) - dm1 * (1.0 + emin)


@nb.njit(cache=True)
def tracking_bounds(r, theta, phi, dm1, xlo, xhi, xcap, step, tol, active, cap):
    """Allowed ``|L0|`` (dB) for the tracking spread: grid of ``step`` dB then bisection.

    ``r, theta``: ``(F, K)`` magnitude/phase (rad) of ``P_k/P_0``; ``dm1``: ``(F,)``
    ``delta^2 - 1``; ``xlo, xhi``: ``(F,)`` grid range in dB; each sign change is
    bisected to ``tol`` dB.  While the state at the upper end is forbidden the
    scan goes on in chunks of 60 dB up to ``xcap`` dB (for ``delta > 1`` the
    spread tends to 1 as ``|L0| -> inf``, so a high enough ``|L0|`` is allowed).
    """
    F, K = r.shape
    P = phi.size
    lo = np.full((F, P, cap), np.nan)
    hi = np.full((F, P, cap), np.nan)
    cnt = np.zeros((F, P), dtype=np.int64)
    c = np.empty(K)
    rr = np.empty(K)
    for f in range(F):
        n = int(math.ceil((xhi[f] - xlo[f]) / step)) + 1
        h = (xhi[f] - xlo[f]) / (n - 1) if n > 1 else step
        n_ext = int(math.ceil(60.0 / h))
        d = dm1[f]
        for k in range(K):
            rr[k] = r[f, k]
        for p in range(P):
            if not active[f]:
                lo[f, p, 0] = -_INF
                hi[f, p, 0] = _INF
                cnt[f, p] = 1
                continue
            for k in range(K):
                c[k] = math.cos(phi[p] + theta[f, k])
            m = 0
            prev_ok = _spread_excess(xlo[f], rr, c, d) <= 0.0
            start = -_INF if prev_ok else 0.0
            n_end = n
            i = 1
            while True:
                if i >= n_end:
                    if prev_ok or d <= 0.0 or xlo[f] + (n_end - 1) * h >= xcap:
                        break
                    n_end += n_ext  # top still forbidden: extend the scan by 60 dB
                x1 = xlo[f] + i * h
                ok = _spread_excess(x1, rr, c, d) <= 0.0
                if ok != prev_ok:
                    a = x1 - h
                    b = x1
                    while b - a > tol:
                        mid = 0.5 * (a + b)
                        if (_spread_excess(mid, rr, c, d) <= 0.0) == prev_ok:
                            a = mid
                        else:
                            b = mid
                    edge = 0.5 * (a + b)
                    if ok:
                        start = edge
                    else:
                        if m < cap:
                            lo[f, p, m] = start
                            hi[f, p, m] = edge
                        m += 1
                    prev_ok = ok
                i += 1
            if prev_ok:
                if m < cap:
                    lo[f, p, m] = start
                    hi[f, p, m] = _INF
                m += 1
            cnt[f, p] = m
    return lo, hi, cnt


@nb.njit(cache=True, inline="always")
def _margin_at(lo, hi, n, x):
    if n == 0:
        return -_INF
    best = -_INF
    for i in range(n):
        a = lo[i]
        b = hi[i]
        if a <= x <= b:
            return min(x - a, b - x)
        d = -(a - x) if x < a else -(x - b)
        if d > best:
            best = d
    return best


@nb.njit(cache=True)
def bound_margins(lo, hi, cnt, phases, fidx, x, ph, out):
    """Vectorised :meth:`BoundSet.margin_db`: ``out[j]`` for ``|L0| = x[j]`` dB, phase
    ``ph[j]`` deg at bound frequency ``fidx[j]`` (same phase mapping and interpolation)."""
    P = phases.size
    p0 = phases[0]
    p1 = phases[P - 1]
    span = p1 - p0
    for j in range(fidx.size):
        f = fidx[j]
        q = p0 + np.mod(ph[j] - p0, 360.0)
        if q > p1:
            if span >= 360.0 - 1e-9 or q - p1 > 360.0 - (q - p0):
                q = p0 if q - p1 > 360.0 - (q - p0) else p1
            else:
                q = p1
        k = np.searchsorted(phases, q)
        k = min(max(k, 1), P - 1)
        pa = phases[k - 1]
        pb = phases[k]
        ma = _margin_at(lo[f, k - 1], hi[f, k - 1], cnt[f, k - 1], x[j])
        mb = _margin_at(lo[f, k], hi[f, k], cnt[f, k], x[j])
        w = 0.0 if pb == pa else min(max((q - pa) / (pb - pa), 0.0), 1.0)
        if w == 0.0:
            out[j] = ma
        elif w == 1.0:
            out[j] = mb
        elif math.isinf(ma) or math.isinf(mb):
            out[j] = ma if w < 0.5 else mb
        else:
            out[j] = (1.0 - w) * ma + w * mb
