"""The gain-spread integral: a part of the frontier's limit that couples the frequencies.

The per-frequency part of :func:`~hydroqft.qft.frontier_limit.margin_limit` lets the
controller take any value at each frequency, and Bode's integral sees one member at a
time. A family whose members spread widely in gain (a force loop over environment
stiffnesses) forbids, at *every* frequency, a tall region ``W`` of the nominal loop's plane
around ``-1``: the points from which some member's loop lands too close to ``-1``. A
stable nominal loop ``L0`` (poles of the controller and of ``P0`` in the closed unit disc)
that avoids ``W`` maps the outside of the unit disc into the outside of ``W``, and
``L0(infinity) = 0`` (a ZOH plant is strictly proper). With ``g_W`` the Green's function of
the outside of ``W`` with its pole at infinity (harmonic, 0 on ``W``, ``log|z| + O(1)`` far
away), ``g_W(L0(z))`` is harmonic outside the unit disc, so its mean over the unit circle is
its value at infinity:

    (1/pi) int_0^pi g_W(L0(e^{j theta})) d theta = g_W(0).

At each frequency ``L0`` lies in the cells the margins allow, so the integrand is at least
the least ``g_W`` over those cells; when that lower bound's integral exceeds ``pi g_W(0)``,
no such controller keeps the margins. For ``W`` one disc ``|1 + L0| <= 1/M`` this is Bode's
integral; a wide gain spread makes ``W`` large and ``g_W(0)`` small (``W`` reaches towards
0), which is what the per-member integral cannot see. docs/qft.md, "Frontier", states the
premises and the approximations.

``g_W`` is the equilibrium potential of ``W`` (its capacity ``exp(V)``): a piecewise
constant charge density on ``W``'s boundary panels, solved so that the potential is the same
at every panel's midpoint (collocation with the exact integral of ``log|z - s|`` over each
straight panel); tests/test_frontier_green.py checks it against the disc's and the
square's closed forms.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

__all__ = ["Equilibrium", "SpreadTest", "equilibrium", "polar_boundary", "spread_test"]

#: chords per cell arc of ``W``'s boundary (relative sagitta (1.5 deg / 2)^2 / 8 ~ 2e-5;
#: on the force problem at 200 Hz the capacity moved 4e-4 from 4 chords to 2)
CHORDS_PER_ARC = 2
#: cells whose corners' least ``g_W`` is at most ``(1 + REFINE[1]) m + REFINE[0]``, with
#: ``m`` a frequency's least value over the allowed cells' corners, get their edge
#: midpoints sampled too
REFINE = (0.02, 0.0)
#: a panel farther than this many of its lengths from a point: 2-point Gauss quadrature
#: (relative error ~ (1/4)^4 / 4320), else the exact integral
_NEAR = 4.0


@nb.njit(cache=True)
def _panel_mean_log(zr, zi, ar, ai, br, bi):
    """Mean of ``log|z - s|`` over the straight panel ``a -> b``."""
    dr, di = br - ar, bi - ai
    length = math.hypot(dr, di)
    mr, mi = 0.5 * (ar + br), 0.5 * (ai + bi)
    if math.hypot(zr - mr, zi - mi) > _NEAR * length:
        h = 0.5 / math.sqrt(3.0)
        x1, y1 = zr - (mr - h * dr), zi - (mi - h * di)
        x2, y2 = zr - (mr + h * dr), zi - (mi + h * di)
        return 0.25 * (math.log(x1 * x1 + y1 * y1) + math.log(x2 * x2 + y2 * y2))
    u = complex(zr - ar, zi - ai) / complex(dr, di)
    v = 1.0 - u
    t1 = (v * cmath.log(v)).real if v != 0 else 0.0
    t2 = (u * cmath.log(-u)).real if u != 0 else 0.0
    return math.log(length) + t1 + t2 - 1.0


@nb.njit(cache=True)
def _potential(z, a, b, q):
    """``sum_i q_i mean_i log|z - s|`` at every point of ``z``."""
    out = np.empty(z.size)
    for m in range(z.size):
        acc = 0.0
        for i in range(a.size):
            acc += q[i] * _panel_mean_log(z[m].real, z[m].imag, a[i].real, a[i].imag,
                                          b[i].real, b[i].imag)
        out[m] = acc
    return out


@nb.njit(cache=True)
def _matrix(a, b):
    """Mean of ``log|z_j - s|`` over panel ``i`` at panel ``j``'s midpoint ``(N, N)``."""
    n = a.size
    out = np.empty((n, n))
    for j in range(n):
        mid = 0.5 * (a[j] + b[j])
        for i in range(n):
            out[j, i] = _panel_mean_log(mid.real, mid.imag, a[i].real, a[i].imag,
                                        b[i].real, b[i].imag)
    return out


@dataclass(frozen=True)
class Equilibrium:
    """The equilibrium charge of a compact set given by its boundary panels.

    Attributes
    ----------
    a, b : numpy.ndarray, complex
        Panel ends (the boundary, any orientation).
    q : numpy.ndarray
        Charge of each panel (sum 1).
    V : float
        The potential on the set: ``log`` of its logarithmic capacity.
    """

    a: np.ndarray
    b: np.ndarray
    q: np.ndarray
    V: float

    @property
    def capacity(self) -> float:
        """Logarithmic capacity (a disc's is its radius)."""
        return math.exp(self.V)

    def green(self, z) -> np.ndarray:
        """Green's function of the outside with its pole at infinity, at ``z``
        (``>= 0``; 0 on the set)."""
        z = np.ascontiguousarray(np.atleast_1d(z), dtype=complex).ravel()
        return np.maximum(_potential(z, self.a, self.b, self.q) - self.V, 0.0)


def equilibrium(a, b) -> Equilibrium:
    """Solve for the equilibrium charge on the panels ``a -> b`` (collocation at the
    midpoints: equal potential ``V`` on every panel, total charge 1).

    Parameters
    ----------
    a, b : array_like, complex
        Panel ends.

    Returns
    -------
    Equilibrium
    """
    a = np.ascontiguousarray(a, dtype=complex)
    b = np.ascontiguousarray(b, dtype=complex)
    n = a.size
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = _matrix(a, b)
    M[:n, n] = -1.0
    M[n, :n] = 1.0
    rhs = np.zeros(n + 1)
    rhs[n] = 1.0
    sol = np.linalg.solve(M, rhs)
    return Equilibrium(a=a, b=b, q=sol[:n], V=float(sol[n]))


def polar_boundary(mask: np.ndarray, r_edges: np.ndarray, ph_edges: np.ndarray,
                   chords: int = CHORDS_PER_ARC) -> tuple[np.ndarray, np.ndarray]:
    """Boundary panels of a union of polar cells.

    Parameters
    ----------
    mask : numpy.ndarray of bool, ``(n_mag, n_phase)``
        The cells (phase periodic).
    r_edges : numpy.ndarray, ``(n_mag + 1,)``
        Magnitude edges (linear).
    ph_edges : numpy.ndarray, rad, ``(n_phase + 1,)``
        Phase edges.
    chords : int
        Chords per arc.

    Returns
    -------
    tuple of numpy.ndarray
        Panel starts and ends.
    """
    nm, n_ph = mask.shape
    t = np.linspace(0.0, 1.0, chords + 1)
    starts, ends = [], []
    ii, jj = np.nonzero(mask)
    for i, j in zip(ii.tolist(), jj.tolist(), strict=True):
        r1, r2 = r_edges[i], r_edges[i + 1]
        p1, p2 = ph_edges[j], ph_edges[j + 1]
        if i == 0 or not mask[i - 1, j]:
            arc = r1 * np.exp(1j * (p2 + (p1 - p2) * t))
            starts.append(arc[:-1])
            ends.append(arc[1:])
        if i == nm - 1 or not mask[i + 1, j]:
            arc = r2 * np.exp(1j * (p1 + (p2 - p1) * t))
            starts.append(arc[:-1])
            ends.append(arc[1:])
        if not mask[i, (j - 1) % n_ph]:
            starts.append([r1 * np.exp(1j * p1)])
            ends.append([r2 * np.exp(1j * p1)])
        if not mask[i, (j + 1) % n_ph]:
            starts.append([r2 * np.exp(1j * p2)])
            ends.append([r1 * np.exp(1j * p2)])
    return np.concatenate(starts), np.concatenate(ends)


def _component(mask: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """The edge-connected component of ``mask`` (phase periodic) holding ``seed``."""
    from scipy import ndimage

    n_ph = mask.shape[1]
    lab, _ = ndimage.label(np.concatenate([mask, mask], axis=1))
    hit = lab[seed[0], seed[1]]
    if hit == 0:
        return np.zeros_like(mask)
    both = lab == hit
    out = both[:, :n_ph] | both[:, n_ph:]
    # a component that wraps round in phase appears in both copies under other labels
    for extra in np.unique(lab[:, n_ph:][out]):
        if extra:
            other = lab == extra
            out |= other[:, :n_ph] | other[:, n_ph:]
    return out


@dataclass(frozen=True)
class SpreadTest:
    """The gain-spread integral at one margin level.

    Attributes
    ----------
    fails : bool
        True: no controller (see the module docstring's premises) keeps the margins.
    cells : int
        Cells of ``W`` (0: no region forbidden at every frequency holds ``-1``).
    capacity : float
        ``W``'s logarithmic capacity.
    green_at_zero : float
        ``g_W(0)``.
    mean_lower : float
        Lower bound of ``(1/pi) int_0^pi g_W(L0) d theta``.
    """

    fails: bool
    cells: int
    capacity: float = math.nan
    green_at_zero: float = math.nan
    mean_lower: float = math.nan


def spread_test(keys: np.ndarray, theta: np.ndarray, x: float, mag_db: np.ndarray,
                ph_deg: np.ndarray) -> SpreadTest:
    """Whether the gain-spread integral proves margins ``x`` over the required ones out of
    reach.

    Parameters
    ----------
    keys : numpy.ndarray, dB, ``(n, n_mag * n_phase + 2)``
        Per frequency and cell, an upper bound of the least margin over the required one
        (the cells magnitude-major, then the disc round 0 and the outer region).
    theta : numpy.ndarray, rad, ``(n,)``
        The frequencies, ``omega T``, increasing in ``(0, pi)``.
    x : float, dB
        The margin level over the required ones.
    mag_db, ph_deg : numpy.ndarray
        Cell edges: ``|L0|`` (dB, ``n_mag + 1``) and phase (deg, ``n_phase + 1``, 0-360).

    Returns
    -------
    SpreadTest
    """
    nm, n_ph = mag_db.size - 1, ph_deg.size - 1
    n_cells = nm * n_ph
    forbidden = np.all(keys[:, :n_cells] < x, axis=0).reshape(nm, n_ph)
    seed = (int(np.searchsorted(mag_db, 0.0, side="right")) - 1,
            int(np.searchsorted(ph_deg, 180.0, side="right")) - 1)
    W = _component(forbidden, seed)
    if not W.any():
        return SpreadTest(fails=False, cells=0)
    r_edges = 10.0 ** (mag_db / 20.0)
    ph = np.deg2rad(ph_deg)
    eq = equilibrium(*polar_boundary(W, r_edges, ph))
    circle = np.exp(1j * np.linspace(0.0, 2.0 * math.pi, 4 * n_ph + 1))
    low = np.concatenate([_corner_minima(eq, r_edges, ph),
                          [eq.green(r_edges[0] * circle).min(),
                           eq.green(r_edges[-1] * circle).min()]])
    allowed = ~(keys < x)                   # a NaN bound proves nothing: allowed
    m = np.where(allowed, low[None, :], np.inf).min(axis=1)
    # the edge midpoints only where a cell's corners come within REFINE of a frequency's
    # least value: elsewhere a dip between corners (second order in the cell, ~1e-4 off
    # W for 0.5 dB x 1.5 deg) cannot reach it (test: the same numbers as sampling every
    # cell's midpoints)
    near = np.any(allowed[:, :n_cells]
                  & (low[None, :n_cells] <= (1.0 + REFINE[1]) * m[:, None] + REFINE[0]), axis=0)
    idx = np.flatnonzero(near)
    low[idx] = np.minimum(low[idx], _midpoint_minima(eq, r_edges, ph, idx))
    m = np.where(allowed, low[None, :], np.inf).min(axis=1)
    edges = np.concatenate([[0.0], theta, [math.pi]])
    lower = np.concatenate([m[:1], np.minimum(m[:-1], m[1:]), m[-1:]])
    mean = float(np.sum(np.diff(edges) * lower) / math.pi)
    g0 = float(eq.green(0.0)[0])
    return SpreadTest(fails=bool(mean > g0), cells=int(W.sum()), capacity=eq.capacity,
                      green_at_zero=g0, mean_lower=mean)


def _corner_minima(eq: Equilibrium, r_edges: np.ndarray, ph: np.ndarray) -> np.ndarray:
    """Least ``g_W`` over every cell's four corners (magnitude-major)."""
    nm, n_ph = r_edges.size - 1, ph.size - 1
    R, P = np.meshgrid(r_edges, ph[:-1], indexing="ij")
    g = eq.green((R * np.exp(1j * P)).ravel()).reshape(nm + 1, n_ph)
    g = np.concatenate([g, g[:, :1]], axis=1)            # phase 360 = phase 0
    return np.minimum(np.minimum(g[:-1, :-1], g[1:, :-1]),
                      np.minimum(g[:-1, 1:], g[1:, 1:])).ravel()


def _midpoint_minima(eq: Equilibrium, r_edges: np.ndarray, ph: np.ndarray,
                     idx: np.ndarray) -> np.ndarray:
    """Least ``g_W`` over the four edge midpoints of the cells ``idx``."""
    n_ph = ph.size - 1
    i, j = np.divmod(idx, n_ph)
    r1, r2 = r_edges[i], r_edges[i + 1]
    p1, p2 = ph[j], ph[j + 1]
    rm, pm = np.sqrt(r1 * r2), 0.5 * (p1 + p2)
    z = np.concatenate([rm * np.exp(1j * p1), rm * np.exp(1j * p2), r1 * np.exp(1j * pm),
                        r2 * np.exp(1j * pm)])
    return eq.green(z).reshape(4, idx.size).min(axis=0)
