"""Static data of the loop shaper's Nichols chart: bound edges as polylines and the
closed-loop magnitude contours ``|L/(1+L)| = M``."""

from __future__ import annotations

import functools
import json
import math

import numpy as np

__all__ = ["M_CONTOURS_DB", "m_contours", "m_contours_json", "polylines"]

#: magnitudes (dB) of the closed-loop |L/(1+L)| contours drawn on the Nichols chart
M_CONTOURS_DB = (-12.0, -6.0, -3.0, -1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 6.0, 12.0)


def polylines(lo: np.ndarray, hi: np.ndarray, count: np.ndarray, phases: np.ndarray
               ) -> list[list[list[float]]]:
    """Edges of the allowed ``|L0|`` intervals over phase as polylines ``[[phase, dB]..]``.

    Parameters
    ----------
    lo, hi : numpy.ndarray, dB
        Interval ends per phase (one column per interval).
    count : numpy.ndarray
        Number of intervals per phase.
    phases : numpy.ndarray, deg
        The phases.

    Returns
    -------
    list of list
        Polylines ``[[phase deg, dB], ...]``.

    At each phase the finite interval ends are sorted; the k-th edge continues from the
    previous phase while the number of edges stays the same (a multi-valued bound gives
    several lines), else every line ends and new ones start.
    """
    n = lo.shape[1] if lo.ndim == 2 else 1
    keep = np.arange(n)[None, :] < np.asarray(count)[:, None]
    ends = np.concatenate([np.where(keep, lo.reshape(len(phases), n), np.nan),
                           np.where(keep, hi.reshape(len(phases), n), np.nan)], axis=1)
    ends = np.where(np.isfinite(ends), ends, np.nan)
    ends = np.round(np.sort(ends, axis=1), 3)            # NaN sort last
    counts = np.isfinite(ends).sum(axis=1).tolist()
    rows = ends.tolist()
    ph = [float(p) for p in phases]
    lines: list[list[list[float]]] = []
    open_: list[list[list[float]]] = []
    for p, (k, row) in enumerate(zip(counts, rows, strict=True)):
        if k != len(open_):
            lines += [ln for ln in open_ if len(ln) > 1]
            open_ = [[] for _ in range(k)]
        for ln, e in zip(open_, row[:k], strict=True):
            ln.append([ph[p], e])
    lines += [ln for ln in open_ if len(ln) > 1]
    return lines


@functools.lru_cache(maxsize=2)
def m_contours_json(step: float) -> str:
    """JSON text of :func:`m_contours` on a phase grid of ``step`` degrees (cached)."""
    return json.dumps(m_contours(np.arange(-360.0, 0.01, step)))


def m_contours(phases: np.ndarray) -> list[dict]:
    """Closed-loop ``|L/(1+L)| = M`` on the Nichols chart, one polyline set per M.

    Parameters
    ----------
    phases : numpy.ndarray, deg
        Phase grid of ``L``.

    Returns
    -------
    list of dict
        ``{"db": M (dB), "lines": [[[phase deg, |L| dB], ...], ...]}`` per contour of
        :data:`M_CONTOURS_DB`.
    """
    out = []
    c = np.cos(np.radians(phases))
    for mdb in M_CONTOURS_DB:
        m2 = 10.0 ** (mdb / 10.0)
        a = 1.0 - m2
        roots = []
        for ci in c:
            if abs(a) < 1e-12:
                g = [-1.0 / (2.0 * ci)] if ci < 0 else []
            else:
                disc = (2 * m2 * ci) ** 2 + 4 * a * m2
                if disc < 0:
                    g = []
                else:
                    sq = math.sqrt(disc)
                    g = [x for x in ((2 * m2 * ci + sq) / (2 * a), (2 * m2 * ci - sq) / (2 * a))
                         if x > 0]
            roots.append(sorted(20.0 * math.log10(x) for x in g))
        n = max(len(r) for r in roots)
        lo = np.full((phases.size, 1), np.nan)
        hi = np.full((phases.size, 1), np.nan)
        cnt = np.zeros(phases.size, dtype=int)
        for p, r in enumerate(roots):
            if r:
                lo[p, 0] = r[0]
                hi[p, 0] = r[-1] if len(r) > 1 else np.nan
                cnt[p] = 1
        del n
        out.append({"db": mdb, "lines": polylines(lo, hi, cnt, phases)})
    return out
