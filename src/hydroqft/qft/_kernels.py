"""Compiled (numba) kernels of the QFT bound computation.

Conventions: gains in dB, ``-inf``/``+inf`` for ``g -> 0`` / ``g -> inf``;
interval arrays are ``(..., cap)`` padded with NaN plus a count array.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_INF = math.inf


def run_with_cap(fn, *args, cap: int = 8, rows: tuple[int, ...] = ()):
    """Call the kernel ``fn(*args, cap)`` again with a larger interval capacity until no
    count overflows; returns ``lo, hi`` trimmed to the largest count (at least 1) and
    ``count``.

    ``rows``: positions of the arguments whose first axis is the kernel's first output
    axis (frequency), one row per output row computed independently; with them, an
    overflow recomputes only the overflowing rows (usually a few frequencies), not the
    whole grid."""
    lo, hi, cnt = fn(*args, cap)
    while True:
        need = int(cnt.max()) if cnt.size else 0
        if need <= cap:
            n = max(need, 1)
            return lo[:, :, :n], hi[:, :, :n], cnt
        if not rows:
            cap = need
            lo, hi, cnt = fn(*args, cap)
            continue
        bad = np.flatnonzero((cnt > cap).reshape(cnt.shape[0], -1).any(axis=1))
        sub = [a[bad] if i in rows else a for i, a in enumerate(args)]
        lo_b, hi_b, cnt_b = fn(*sub, need)
        wide = lo.shape[:2] + (need,)
        lo_w, hi_w = np.full(wide, np.nan), np.full(wide, np.nan)
        lo_w[:, :, :cap], hi_w[:, :, :cap] = lo, hi
        lo_w[bad], hi_w[bad] = lo_b, hi_b
        cnt = cnt.copy()
        cnt[bad] = cnt_b
        lo, hi, cap = lo_w, hi_w, need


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
            # int64, not the literal 0: _forbidden and _emit_allowed then compile once
            m = np.int64(0)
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
            m = np.int64(0)         # not the literal 0: see quadratic_bounds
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


@nb.njit(cache=True)
def _upper_envelope(A, B, order, ha, hb, hx):
    """Upper envelope ``max_k (A_k + B_k v)`` on ``v >= 0`` (convex-hull trick).

    ``order`` sorts ``B`` ascending.  Writes the ``h`` pieces in increasing ``v``:
    line ``ha[i] + hb[i] v`` on ``[hx[i], hx[i + 1]]`` (``hx[0] = 0``); returns ``h``.
    """
    h = 0
    for j in range(order.size):
        k = order[j]
        a = A[k]
        b = B[k]
        if h > 0 and b == hb[h - 1]:
            if a <= ha[h - 1]:
                continue
            h -= 1
        while h > 0:
            x = (ha[h - 1] - a) / (b - hb[h - 1])
            if h > 1 and x <= hx[h - 1]:
                h -= 1
            else:
                break
        hx[h] = -_INF if h == 0 else (ha[h - 1] - a) / (b - hb[h - 1])
        ha[h] = a
        hb[h] = b
        h += 1
    # keep the pieces on v >= 0
    i0 = 0
    while i0 + 1 < h and hx[i0 + 1] <= 0.0:
        i0 += 1
    for i in range(i0, h):
        ha[i - i0] = ha[i]
        hb[i - i0] = hb[i]
        hx[i - i0] = max(hx[i], 0.0)
    return h - i0


@nb.njit(cache=True, inline="always")
def _append(vlo, vhi, n, a, b):
    """Append ``[a, b]`` to the sorted allowed ``v`` intervals, merging a touching one."""
    if a >= b:
        return n
    if n > 0 and a <= vhi[n - 1] * (1.0 + 1e-12):
        if b > vhi[n - 1]:
            vhi[n - 1] = b
        return n
    vlo[n] = a
    vhi[n] = b
    return n + 1


@nb.njit(cache=True, inline="always")
def _nonpositive(q2, q1, q0, s, e, vlo, vhi, n):
    """Append ``{v in [s, e] : q2 v^2 + q1 v + q0 <= 0}`` (closed form) to the intervals."""
    if q2 == 0.0:
        if q1 == 0.0:
            if q0 <= 0.0:
                n = _append(vlo, vhi, n, s, e)
            return n
        root = -q0 / q1
        if q1 > 0.0:
            return _append(vlo, vhi, n, s, min(e, root))
        return _append(vlo, vhi, n, max(s, root), e)
    disc = q1 * q1 - 4.0 * q2 * q0
    if disc < 0.0:
        if q2 < 0.0:
            n = _append(vlo, vhi, n, s, e)
        return n
    sq = math.sqrt(disc)
    qq = -0.5 * (q1 + math.copysign(sq, q1))
    if qq == 0.0:
        r1 = 0.0
        r2 = 0.0
    else:
        x1 = qq / q2
        x2 = q0 / qq
        r1 = min(x1, x2)
        r2 = max(x1, x2)
    if q2 > 0.0:
        return _append(vlo, vhi, n, max(s, r1), min(e, r2))
    n = _append(vlo, vhi, n, s, min(e, r1))
    return _append(vlo, vhi, n, max(s, r2), e)


@nb.njit(cache=True)
def tracking_bounds(r, theta, phi, dm1, active, cap):
    """Allowed ``|L0|`` (dB) for the tracking spread, exact (closed form per piece).

    ``r, theta``: ``(F, K)`` magnitude/phase (rad) of ``P_k/P_0``; ``dm1``: ``(F,)``
    ``delta^2 - 1``.  With ``v = 1/|L0|`` and ``c_k = cos(phi + theta_k)``,
    ``1/|T_k|^2 = 1 + v l_k(v)`` with the line ``l_k(v) = 2 c_k/r_k + v/r_k^2``; the
    spread condition ``max_k |T_k| <= delta min_k |T_k|`` is
    ``v (U - W) - dm1 (1 + v W) <= 0`` with ``U = max_k l_k`` and ``W = min_k l_k``.
    Both envelopes are piecewise linear (convex-hull trick, ``O(K)`` per phase after one
    sort per frequency), so on each piece the condition is a quadratic in ``v`` whose
    roots give the boundaries exactly: no magnitude grid, nothing stepped over.
    """
    F, K = r.shape
    P = phi.size
    lo = np.full((F, P, cap), np.nan)
    hi = np.full((F, P, cap), np.nan)
    cnt = np.zeros((F, P), dtype=np.int64)
    ir = np.empty(K)
    q = np.empty(K)
    pc = np.empty(K)
    npc = np.empty(K)
    nq = np.empty(K)
    ua = np.empty(K)
    ub = np.empty(K)
    ux = np.empty(K)
    wa = np.empty(K)
    wb = np.empty(K)
    wx = np.empty(K)
    vlo = np.empty(4 * K + 4)
    vhi = np.empty(4 * K + 4)
    for f in range(F):
        d = dm1[f]
        for k in range(K):
            ir[k] = 1.0 / r[f, k]
            q[k] = ir[k] * ir[k]
            nq[k] = -q[k]
        asc = np.argsort(q)
        desc = asc[::-1].copy()
        for p in range(P):
            if not active[f]:
                lo[f, p, 0] = -_INF
                hi[f, p, 0] = _INF
                cnt[f, p] = 1
                continue
            for k in range(K):
                pc[k] = 2.0 * math.cos(phi[p] + theta[f, k]) * ir[k]
                npc[k] = -pc[k]
            nu = _upper_envelope(pc, q, asc, ua, ub, ux)
            nw = _upper_envelope(npc, nq, desc, wa, wb, wx)  # W = -(wa + wb v)
            n = 0
            i = 0
            j = 0
            s = 0.0
            while True:
                eu = ux[i + 1] if i + 1 < nu else _INF
                ew = wx[j + 1] if j + 1 < nw else _INF
                e = min(eu, ew)
                a1 = ua[i]
                b1 = ub[i]
                a2 = -wa[j]
                b2 = -wb[j]
                n = _nonpositive((b1 - b2) - d * b2, (a1 - a2) - d * a2, -d, s, e,
                                 vlo, vhi, n)
                if e == _INF:
                    break
                s = e
                if eu <= ew:
                    i += 1
                if ew <= eu:
                    j += 1
            # v increasing is |L0| decreasing: emit in reverse, in dB
            m = 0
            for t in range(n - 1, -1, -1):
                if m < cap:
                    lo[f, p, m] = -_INF if vhi[t] == _INF else -20.0 * math.log10(vhi[t])
                    hi[f, p, m] = _INF if vlo[t] <= 0.0 else -20.0 * math.log10(vlo[t])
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


@nb.njit(cache=True, inline="always")
def _search_left(a, v):
    """``np.searchsorted(a, v)`` (side left, NaN sorted last, the same bisection as
    numba's), written out: numba's generic one costs about 1 s of compilation."""
    lo = 0
    hi = a.size
    v_nan = math.isnan(v)
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        x = a[mid]
        if x < v or (v_nan and not math.isnan(x)):
            lo = mid + 1
        else:
            hi = mid
    return lo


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
        k = _search_left(phases, q)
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


# --- loop shaping: one candidate controller, compiled -------------------------------------

@nb.njit(cache=True)
def _convolve(a, b):
    out = np.zeros(a.size + b.size - 1)
    for i in range(a.size):
        for j in range(b.size):
            out[i + j] += a[i] * b[j]
    return out


@nb.njit(cache=True)
def controller_coefficients(x, nz, npl, nc, nint):
    """Numerator and denominator of the normalized controller of parameter vector ``x``
    (the compiled twin of ``ControllerStructure.coefficients``, same operation order)."""
    num = np.array([10.0 ** x[0]])
    for i in range(nz):
        num = _convolve(num, np.array([1.0 / 10.0 ** x[1 + i], 1.0]))
    den = np.ones(1)
    for i in range(npl):
        den = _convolve(den, np.array([1.0 / 10.0 ** x[1 + nz + i], 1.0]))
    for i in range(nc):
        wn = 10.0 ** x[1 + nz + npl + i]
        zeta = x[1 + nz + npl + nc + i]
        den = _convolve(den, np.array([1.0 / (wn * wn), 2.0 * zeta / wn, 1.0]))
    if nint:
        den = np.concatenate((den, np.zeros(nint)))
    return num, den


@nb.njit(cache=True)
def routh_code(c):
    """Routh's test of ``c`` (descending powers, ``c[0] != 0``): 1 when every root lies in
    the open left half plane, 0 when one does not, -1 when a zero pivot leaves it open."""
    n = c.size
    sign = -1.0 if c[0] < 0 else 1.0
    for i in range(n):
        if sign * c[i] <= 0.0:
            return 0
    na = (n + 1) // 2
    nb_ = n // 2
    a = np.empty(na)
    b = np.empty(na)
    for i in range(na):
        a[i] = sign * c[2 * i]
    for i in range(nb_):
        b[i] = sign * c[2 * i + 1]
    while nb_ > 0:
        if b[0] <= 0.0:
            return -1 if b[0] == 0.0 else 0
        r = a[0] / b[0]
        nn = na - 1
        nxt = np.empty(max(nn, 1))
        for i in range(nn):
            nxt[i] = a[i + 1] - r * (b[i + 1] if i + 1 < nb_ else 0.0)
        for i in range(nb_):
            a[i] = b[i]
        na = nb_
        for i in range(nn):
            b[i] = nxt[i]
        nb_ = nn
    return 1


@nb.njit(cache=True)
def _polyval(c, s):
    y = 0.0 + 0.0j
    for i in range(c.size):
        y = y * s + c[i]
    return y


@nb.njit(cache=True)
def loop_candidate(num, den, pn, pd, s_all, n_om, n_band, p0, lo, hi, cnt, phases, idx,
                   p0_band, floor):
    """Everything :func:`~hydroqft.qft.loopshaping.shape_loop` needs of one candidate
    ``G = num/den``: the characteristic polynomial of ``1 + P0 G`` (leading zeros
    stripped) and its Routh code, ``G`` at every point of ``s_all`` (design frequencies,
    cost band, exact checks), the composite-bound margins at the design frequencies
    (``floor`` where ``L0`` is zero or not finite), and the cost band's peak gain (dB),
    mean power (dB) and the index of the last crossover ``|P0 G| >= 1``."""
    a = _convolve(pd, den)      # pn, pd writable: see loop_population
    b = _convolve(pn, num)
    n = max(a.size, b.size)
    char = np.zeros(n)
    # element loops, not slice assignments (those compile numba's shape-mismatch error
    # with its string formatting, about 2 s on a cold cache): the same additions
    for i in range(a.size):
        char[n - a.size + i] += a[i]
    for i in range(b.size):
        char[n - b.size + i] += b[i]
    lead = 0
    while lead < n - 1 and char[lead] == 0.0:
        lead += 1
    char = char[lead:]
    code = routh_code(char) if char.size > 1 else 1
    g = np.empty(s_all.size, dtype=np.complex128)
    for i in range(s_all.size):
        d = _polyval(den, s_all[i])
        g[i] = _polyval(num, s_all[i]) / d if d != 0 else complex(math.inf, math.nan)
    m = np.full(n_om, floor)
    xs = np.empty(n_om)
    ps = np.empty(n_om)
    fi = np.empty(n_om, dtype=np.int64)
    at = np.empty(n_om, dtype=np.int64)     # design frequency of each finite, nonzero L0
    k = 0
    for i in range(n_om):
        L = p0[i] * g[i]
        if L != 0 and math.isfinite(L.real) and math.isfinite(L.imag):
            xs[k] = 20.0 * math.log10(abs(L))
            ps[k] = math.degrees(math.atan2(L.imag, L.real))
            fi[k] = idx[i]
            at[k] = i
            k += 1
    if k:
        mg = np.empty(k)
        bound_margins(lo, hi, cnt, phases, fi[:k], xs[:k], ps[:k], mg)
        for j in range(k):
            m[at[j]] = max(mg[j], floor)
    last = 0
    for i in range(n_band):
        if p0_band[i] * abs(g[n_om + i]) >= 1.0:
            last = i
    peak = 0.0
    power = 0.0
    for i in range(last, n_band):
        v = abs(g[n_om + i])
        if v > peak:
            peak = v
        power += v * v
    if num.size == den.size:
        peak = max(peak, abs(num[0] / den[0]))
    hf = 20.0 * math.log10(peak) if peak > 0 else -_INF
    mean = power / (n_band - last)
    rms = 10.0 * math.log10(mean) if mean > 0 else -_INF
    return char, code, g, m, hf, rms, last


@nb.njit(cache=True)
def max_real_root(char, code):
    """The largest real part of the roots of ``char`` for the penalty of an unstable loop:
    ``-1`` (any negative value would do) when Routh's ``code`` says stable, ``-inf`` for
    a constant, NaN when a coefficient is not finite.

    The roots are those of ``np.roots(char.astype(complex))`` as numba compiles it (the
    same companion matrix, built with the same complex operations, and the same
    ``np.linalg.eigvals``, so the same numbers), and their largest real part is taken as
    numba's ``np.max`` takes it (the first NaN, else the first of the largest); written
    out without the slice assignment, ``np.nonzero`` and ``np.hstack`` of numba's
    ``np.roots``, which cost about 3 s of compilation on a cold cache."""
    if char.size == 1:
        return -_INF
    if code == 1:
        return -1.0
    for v in char:
        if not math.isfinite(v):
            return math.nan
    p = char.astype(np.complex128)
    first = -1              # the nonzero span of p: np.roots' trimming of zero padding
    final = -1
    for i in range(p.size):
        if p[i] != 0:
            if first < 0:
                first = i
            final = i
    if first < 0:           # every coefficient zero: no roots, np.max of nothing
        raise ValueError("max_real_root: the polynomial is zero")
    tz = p.size - final - 1             # trailing zeros: roots at the origin
    n = final - first + 1
    best = 0.0
    have = False
    if n > 1:
        row = -p[first + 1:final + 1] / p[first]    # the companion matrix's first row
        a = np.zeros((n - 1, n - 1), dtype=np.complex128)
        for j in range(n - 1):
            a[0, j] = row[j]
        for i in range(1, n - 1):
            a[i, i - 1] = 1.0
        roots = np.linalg.eigvals(a)
        for i in range(roots.size):
            v = roots[i].real
            if math.isnan(v):
                return v
            if not have or v > best:
                best = v
                have = True
    if tz > 0 and (not have or 0.0 > best):
        best = 0.0
    return best


@nb.njit(cache=True)
def loop_population(X, nz, npl, nc, nint, pn, pd, s_all, n_om, n_band, p0, lo, hi, cnt,
                    phases, idx, p0_band, floor):
    """:func:`loop_candidate` for every column of ``X`` ``(n_params, S)`` (the vectorized
    convention of ``scipy.optimize.differential_evolution``): margins ``(S, n_om)``, the
    largest real part of the closed-loop poles (see :func:`max_real_root`), peak gain and
    mean power (dB), the crossover index, and ``G`` at ``s_all[n_om + n_band:]`` (the exact
    checks) ``(S, n_direct)``."""
    S = X.shape[1]
    n_d = s_all.size - n_om - n_band
    m = np.empty((S, n_om))
    max_re = np.empty(S)
    hf = np.empty(S)
    rms = np.empty(S)
    last = np.empty(S, dtype=np.int64)
    gd = np.empty((S, n_d), dtype=np.complex128)
    x = np.empty(X.shape[0])
    # writable copies of the plant's coefficients (the loop shaper passes them read-only):
    # _convolve then has the one signature of controller_coefficients' calls
    pn = pn.copy()
    pd = pd.copy()
    for c in range(S):
        for i in range(X.shape[0]):
            x[i] = X[i, c]
        num, den = controller_coefficients(x, nz, npl, nc, nint)
        char, code, g, mc, h, r, la = loop_candidate(
            num, den, pn, pd, s_all, n_om, n_band, p0, lo, hi, cnt, phases, idx, p0_band,
            floor)
        for i in range(n_om):       # element loops: see loop_candidate
            m[c, i] = mc[i]
        max_re[c] = max_real_root(char, code)
        hf[c] = h
        rms[c] = r
        last[c] = la
        for i in range(n_d):
            gd[c, i] = g[n_om + n_band + i]
    return m, max_re, hf, rms, last, gd


# --- prefilter fit: the score of one candidate, compiled ----------------------------------

@nb.njit(cache=True)
def prefilter_score(w, x, nz, nc, lo, hi, wide, weight):
    """The prefilter fit's score of one parameter vector ``x`` (``[log z.., log p..,
    log wn.., zeta..]``): the worst band margin of ``|F|`` (dB) over ``w``, plus
    ``weight`` x the worst margin where ``wide`` (the compiled twin of
    ``prefilter._fdb`` + ``fit_prefilter``'s score)."""
    nr = x.size - 2 * nc
    corner = np.empty(nr + nc)      # 10^x once per call, not once per frequency (the
    for j in range(nr + nc):        # same pow of the same double: the same corners)
        corner[j] = 10.0 ** x[j]
    worst = _INF
    worst_wide = _INF
    any_wide = False
    for i in range(w.size):
        f = 0.0
        for j in range(nr):
            r = w[i] / corner[j]
            v = 10.0 * math.log10(1.0 + r * r)
            f += v if j < nz else -v
        for j in range(nc):
            r = w[i] / corner[nr + j]
            zeta = x[nr + nc + j]
            f -= 10.0 * math.log10((1.0 - r * r) ** 2 + (2.0 * zeta * r) ** 2)
        m = min(f - lo[i], hi[i] - f)
        if m < worst:
            worst = m
        if wide[i]:
            any_wide = True
            if m < worst_wide:
                worst_wide = m
    return worst + weight * worst_wide if any_wide else worst



@nb.njit(cache=True)
def prefilter_grid_scores(real, pair, idx, nz, nc, lo, hi, wide, weight):
    """Scores of the prefilter grid's points (rows of ``idx``, axis indices) from the
    tables ``real`` ``(n_grid, F)`` (one real corner's dB) and ``pair`` ``(n_grid, n_damp,
    F)`` (one pair's dB): the compiled twin of ``prefilter._GridScore``, adding the table
    rows in its order (zeros, then poles, then pairs) so the scores are the same numbers,
    without a ``(points, F)`` array per term."""
    n_pts = idx.shape[0]
    nr = idx.shape[1] - 2 * nc
    n_f = real.shape[1]
    any_wide = False
    for i in range(n_f):
        if wide[i]:
            any_wide = True
    out = np.empty(n_pts)
    for r in range(n_pts):
        worst = _INF
        worst_wide = _INF
        for i in range(n_f):
            zs = 0.0
            for k in range(nz):
                zs += real[idx[r, k], i]
            ps = 0.0
            for k in range(nz, nr):
                ps += real[idx[r, k], i]
            f = zs - ps
            for j in range(nc):
                f -= pair[idx[r, nr + j], idx[r, nr + nc + j], i]
            a = f - lo[i]
            b = hi[i] - f
            m = a if a < b else b
            if m < worst:
                worst = m
            if wide[i] and m < worst_wide:
                worst_wide = m
        out[r] = worst + weight * worst_wide if any_wide else worst
    return out
