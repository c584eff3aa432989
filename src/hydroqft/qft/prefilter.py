"""Prefilter design (QFT step 4, Niksefat 2002 Sec. 3.3 and 4.1.2).

Once ``L0`` satisfies the bounds, the closed loops ``T_k = L_k/(1+L_k)`` vary
by at most ``|Tu|/|Tl|``; the prefilter ``F`` places them inside the band::

    |Tl| / min_k |T_k|  <=  |F|  <=  |Tu| / max_k |T_k|

(in dB: ``Tl_dB - min_k T_dB <= F_dB <= Tu_dB - max_k T_dB``).
:func:`prefilter_band` computes the band; :func:`fit_prefilter` searches a
low-order, stable, minimum-phase ``F`` with unit DC gain inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, normalized
from hydroqft.qft import _kernels as K
from hydroqft.qft.specs import weight_magnitude
from hydroqft.qft.templates import PlantFamily, as_omega

__all__ = ["NO_BAND", "STRUCTURES", "STRUCTURE_TOO_SMALL", "PrefilterBand", "PrefilterFit",
           "fit_prefilter", "prefilter_band"]

#: band width (dB) above which fit_prefilter also maximizes the margin (secondary objective)
WIDE_BAND_DB = 0.2
#: weight of that secondary objective
CENTERING_WEIGHT = 0.1

#: supported prefilter structures -> (real zeros, real poles, complex pole pairs)
STRUCTURES = {"2 real poles": (0, 2, 0), "1 zero 2 poles": (1, 2, 0), "1 real pole": (0, 1, 0),
              "3 real poles": (0, 3, 0), "1 zero 3 poles": (1, 3, 0),
              "complex poles": (0, 0, 1), "1 pole complex poles": (0, 1, 1),
              "1 zero 1 pole complex poles": (1, 1, 1)}
#: damping range of a prefilter's complex pole pair
PREFILTER_DAMPING = (0.3, 1.0)
#: :attr:`PrefilterFit.reason`: the band is empty somewhere (no F can exist)
NO_BAND = "no_band"
#: :attr:`PrefilterFit.reason`: the band is non-empty but the structure cannot follow it
STRUCTURE_TOO_SMALL = "structure_too_small"


@dataclass(frozen=True, eq=False)
class PrefilterBand:
    """Allowed ``|F|`` (dB) per frequency; unpacks as ``lower_db, upper_db = band``.

    Parameters
    ----------
    omega : numpy.ndarray, rad/s
        ``(n,)`` band frequencies.
    lower_db, upper_db : numpy.ndarray, dB
        ``(n,)`` lowest and highest allowed ``|F(j omega)|``.
    """

    omega: np.ndarray
    lower_db: np.ndarray
    upper_db: np.ndarray

    def __iter__(self):
        yield self.lower_db
        yield self.upper_db

    @property
    def width_db(self) -> np.ndarray:
        return self.upper_db - self.lower_db

    @property
    def feasible(self) -> np.ndarray:
        """Per-frequency: ``lower <= upper``."""
        return self.lower_db <= self.upper_db

    @property
    def infeasible_frequencies(self) -> np.ndarray:
        """Frequencies where no ``|F|`` fits (``L0`` lets the ``T_k`` spread too much)."""
        return self.omega[~self.feasible]

    def margin_db(self, F) -> np.ndarray:
        """Per frequency, dB by which ``|F|`` lies inside (+) or outside (-) the band.

        Parameters
        ----------
        F : TransferFunction or array_like
            The prefilter, or ``|F|`` in dB with one value per band frequency.

        Returns
        -------
        numpy.ndarray, dB
            ``(n,)`` margins: positive inside the band, negative outside.
        """
        if isinstance(F, TransferFunction):
            fdb = 20.0 * np.log10(np.abs(F.freqresp(self.omega)))
        else:
            fdb = np.asarray(F, dtype=float)
            if fdb.shape != self.omega.shape:
                raise HydroqftError("give |F| in dB with one value per band frequency")
        return np.minimum(fdb - self.lower_db, self.upper_db - fdb)

    def contains(self, F, tol_db: float = 0.0) -> np.ndarray:
        """Per-frequency boolean: ``|F|`` inside the band (to ``tol_db``).

        Parameters
        ----------
        F : TransferFunction or array_like
            The prefilter, or ``|F|`` in dB with one value per band frequency.
        tol_db : float, dB
            How far outside the band still counts as inside.

        Returns
        -------
        numpy.ndarray of bool
            ``(n,)`` True where :meth:`margin_db` ``>= -tol_db``.
        """
        return self.margin_db(F) >= -tol_db


def prefilter_band(family, G: TransferFunction, Tu, Tl, omega) -> PrefilterBand:
    """Band on ``|F|`` from the closed loops of ``family`` with controller ``G``.

    Parameters
    ----------
    family : PlantFamily or sequence of TransferFunction
        The plants ``P_k``.
    G : TransferFunction
        The controller.
    Tu, Tl : TransferFunction, float or array_like
        Upper and lower tracking bounds on ``|F T|`` (linear), numbers or arrays
        aligned with ``omega``.
    omega : array_like, rad/s
        Band frequencies.

    Returns
    -------
    PrefilterBand
        ``|Tl| - min_k |T_k|`` and ``|Tu| - max_k |T_k|`` (dB) per frequency.
    """
    if not isinstance(family, PlantFamily):
        family = PlantFamily.from_transfer_functions(list(family))
    w = as_omega(omega)
    from hydroqft.lti.transfer import as_transfer_function

    G = as_transfer_function(G, "G")
    L = family.templates(w) * G.freqresp(w)[:, None]
    with np.errstate(divide="ignore"):
        tdb = 20.0 * np.log10(np.abs(L / (1.0 + L)))
    if not np.all(np.isfinite(tdb)):
        raise HydroqftError("a closed loop T_k is zero or infinite at a band frequency; "
                            "move that frequency")
    tu = 20.0 * np.log10(weight_magnitude(Tu, w, "Tu"))
    tl = 20.0 * np.log10(weight_magnitude(Tl, w, "Tl"))
    return PrefilterBand(w, tl - tdb.min(axis=1), tu - tdb.max(axis=1))


@dataclass(frozen=True, eq=False)
class PrefilterFit:
    """Result of :func:`fit_prefilter`.

    ``F``: best prefilter of the structure found (also when it does not fit);
    ``worst_margin_db``: min over the band frequencies of :meth:`PrefilterBand.margin_db`;
    ``feasible``: ``worst_margin_db >= -tol_db``; ``binding_frequency``: where
    the worst margin occurs (for :data:`NO_BAND`, where the band is most empty);
    ``zeros``/``poles``: corner frequencies (rad/s).

    Parameters
    ----------
    F : TransferFunction
        The fitted prefilter (DC gain 1).
    feasible : bool
        ``worst_margin_db >= -tol_db``.
    worst_margin_db : float, dB
        Least band margin over the checked frequencies.
    binding_frequency : float, rad/s
        Frequency of the least margin.
    structure : str
        Name of the structure (a key of ``STRUCTURES``).
    zeros, poles : tuple of float, rad/s
        Real corner frequencies.
    margins_db : numpy.ndarray, dB
        Band margin at each checked frequency.
    complex_poles : tuple of (float, float)
        ``(wn, zeta)`` of each complex pole pair (``wn`` in rad/s, ``zeta``
        dimensionless).
    reason : str or None
        ``None`` when the fit is feasible; else :data:`NO_BAND` (the band is empty at
        ``binding_frequency``: the closed loops spread more than ``|Tu|/|Tl|``, no ``F``
        exists) or :data:`STRUCTURE_TOO_SMALL` (the band is non-empty everywhere, but no
        ``F`` of the structure follows it).
    """

    F: TransferFunction
    feasible: bool
    worst_margin_db: float
    binding_frequency: float
    structure: str
    zeros: tuple[float, ...]
    poles: tuple[float, ...]
    margins_db: np.ndarray
    complex_poles: tuple[tuple[float, float], ...] = ()
    reason: str | None = None

    def to_json(self) -> dict:
        """The fit as JSON-ready data.

        Returns
        -------
        dict
            ``{feasible, worst_margin_db (dB), binding_frequency (rad/s), F,
            structure, reason}`` (``F`` as text; ``reason`` ``None`` when feasible).
        """
        return {"feasible": bool(self.feasible), "worst_margin_db": float(self.worst_margin_db),
                "binding_frequency": float(self.binding_frequency), "F": str(self.F),
                "structure": self.structure, "reason": self.reason}

    def __str__(self) -> str:
        state = "fits" if self.feasible else "does NOT fit"
        return (f"F ({self.structure}) {state}: worst margin {self.worst_margin_db:.4g} dB at "
                f"{self.binding_frequency:.4g} rad/s; zeros {self.zeros}, poles {self.poles}")


def _corner_db(omega: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """``10 log10(1 + (omega/c)^2)`` for corners ``(..., n)`` -> ``(..., n, F)``."""
    return 10.0 * np.log10(1.0 + (omega / corners[..., None]) ** 2)


def _fdb(omega, logc, nz, nc: int = 0) -> np.ndarray:
    """|F| in dB for parameters ``[log z.., log p.., log wn.., zeta..]`` (..., n)."""
    x = np.asarray(logc, dtype=float)
    nr = x.shape[-1] - 2 * nc
    d = _corner_db(omega, 10.0 ** x[..., :nr])
    out = d[..., :nz, :].sum(axis=-2) - d[..., nz:, :].sum(axis=-2)
    for j in range(nc):
        wn = 10.0 ** x[..., nr + j][..., None]
        zeta = x[..., nr + nc + j][..., None]
        r = omega / wn
        out = out - 10.0 * np.log10((1.0 - r * r) ** 2 + (2.0 * zeta * r) ** 2)
    return out


class _GridScore:
    """``fit_prefilter``'s score on its grid, from tables: every corner of the grid takes
    one of ``axis``'s values (a pair's damping one of ``damp``'s), so each corner's
    ``|.|`` in dB is computed once per value and frequency and the grid's points add
    table rows, in the order :func:`_fdb` adds them (the same numbers, without a
    logarithm per point)."""

    def __init__(self, omega, axis, damp, nz: int, nc: int, lo, hi, wide) -> None:
        self.nz, self.nc = nz, nc
        self.lo, self.hi = (np.ascontiguousarray(a, dtype=float) for a in (lo, hi))
        self.wide = np.ascontiguousarray(wide, dtype=np.bool_)
        self.real = _corner_db(omega, 10.0 ** axis)                      # (n_grid, F)
        wn = (10.0 ** axis)[:, None, None]
        zeta = damp[None, :, None]
        r = omega / wn
        self.pair = 10.0 * np.log10((1.0 - r * r) ** 2 + (2.0 * zeta * r) ** 2)

    def __call__(self, idx: np.ndarray) -> np.ndarray:
        """Scores of the grid points whose axis indices are the rows of ``idx`` (compiled,
        :func:`hydroqft.qft._kernels.prefilter_grid_scores`)."""
        return K.prefilter_grid_scores(self.real, self.pair, np.ascontiguousarray(idx),
                                       self.nz, self.nc, self.lo, self.hi, self.wide,
                                       CENTERING_WEIGHT)


def fit_prefilter(band: PrefilterBand, omega=None, structure: str = "2 real poles", *,
                  corner_range=None, n_grid: int = 24, tol_db: float = 0.0) -> PrefilterFit:
    """Fit ``F = prod(s/z+1) / [prod(s/p+1) prod(s^2/wn^2 + 2 zeta s/wn + 1)]`` (DC gain 1,
    ``z, p, wn > 0``, ``zeta`` in :data:`PREFILTER_DAMPING`) into ``band``.

    Maximises the worst band margin over the corner frequencies (log scale), plus
    ``CENTERING_WEIGHT`` x the worst margin where the band is wider than
    ``WIDE_BAND_DB`` (so that ``F`` keeps clear of the band edges between the checked
    frequencies, not only at the binding one):
    a coarse grid search (``n_grid`` points per corner over ``corner_range``,
    default ``[omega_min/10, 10 omega_max]``) refined by Nelder-Mead.  Never
    raises for a band it cannot meet: returns ``feasible=False`` with the best
    ``F`` found and the binding frequency.  ``omega`` defaults to ``band.omega``
    (give it to check only a subset of the band's frequencies: it must be a
    subset).  Frequencies where the band itself is infeasible make every ``F``
    infeasible.

    Parameters
    ----------
    band : PrefilterBand
        The band to fit into.
    omega : array_like, rad/s, optional
        Frequencies to check, a subset of ``band.omega`` (default: all of them).
    structure : str
        A key of ``STRUCTURES`` (e.g. ``"2 real poles"``).
    corner_range : tuple of float, rad/s, optional
        ``(low, high)`` range of the corner frequencies, searched and held (a sampled
        design's realizable band); default: a decade either side of the band's
        frequencies searched, one more decade allowed to the polish.
    n_grid : int
        Grid points per corner of the coarse search.
    tol_db : float, dB
        Margin below zero still counted as feasible.

    Returns
    -------
    PrefilterFit
        The best prefilter found, feasible or not, with its margins.
    """
    if structure not in STRUCTURES:
        raise HydroqftError(f"unknown prefilter structure {structure!r}; choose one of "
                            f"{list(STRUCTURES)}")
    nz, npole, nc = STRUCTURES[structure]
    w, lo, hi = _band_at(band, omega)
    held = corner_range is not None      # a given range is held, not only searched
    if corner_range is None:
        corner_range = (w.min() / 10.0, w.max() * 10.0)
    clo, chi = (float(np.log10(v)) for v in corner_range)
    if not clo < chi:
        raise HydroqftError("corner_range must be (low, high) with 0 < low < high")
    best_x = _search(w, lo, hi, nz, npole, nc, (clo, chi), held, int(n_grid))
    nr = nz + npole
    c = 10.0 ** best_x[:nr + nc]
    zeros = tuple(float(v) for v in c[:nz])
    poles = tuple(sorted(float(v) for v in c[nz:nr]))
    cpoles = tuple(sorted((float(c[nr + j]), float(best_x[nr + nc + j])) for j in range(nc)))
    F = normalized(1.0, zeros=zeros, poles=poles, complex_poles=cpoles)
    margins = band.margin_db(F)
    fdb = _fdb(w, best_x, nz, nc)
    m = np.minimum(fdb - lo, hi - fdb)
    k = int(np.argmin(m))
    feasible = bool(m[k] >= -tol_db)
    reason, w_bind = None, float(w[k])
    if not feasible:
        empty = np.flatnonzero(hi < lo)
        if empty.size:      # binding: where the band is most empty
            w_bind = float(w[empty[np.argmin((hi - lo)[empty])]])
            reason = NO_BAND
        else:
            reason = STRUCTURE_TOO_SMALL
    return PrefilterFit(F, feasible, float(m[k]), w_bind, structure,
                        zeros, poles, margins, cpoles, reason)


def _band_at(band: PrefilterBand, omega) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies (rad/s) and lower/upper band edges (dB) at ``omega`` (a subset of the
    band's frequencies; ``None``: all of them)."""
    if omega is None:
        return band.omega, band.lower_db, band.upper_db
    w = as_omega(omega)
    idx = [np.flatnonzero(np.isclose(band.omega, x, rtol=1e-9, atol=0.0)) for x in w]
    if any(i.size == 0 for i in idx):
        raise HydroqftError("omega must be a subset of the band's frequencies")
    ii = np.array([i[0] for i in idx])
    return band.omega[ii], band.lower_db[ii], band.upper_db[ii]


def _polish_score(w, lo, hi, wide, nz: int, nc: int, low, high):
    """The polish's score of one parameter vector ``x`` (``[log z.., log p.., log wn..,
    zeta..]``) clipped into the box ``[low, high]`` (per parameter): compiled,
    :func:`hydroqft.qft._kernels.prefilter_score` (the grid search scores from tables,
    :class:`_GridScore`); band edges ``lo``, ``hi`` (dB) at ``w`` (rad/s), ``wide`` where
    the centering term applies."""
    w_c, lo_c, hi_c = (np.ascontiguousarray(a, dtype=float) for a in (w, lo, hi))
    wide_c = np.ascontiguousarray(wide, dtype=np.bool_)

    def score(x) -> float:
        return K.prefilter_score(w_c, x.clip(low, high), nz, nc, lo_c, hi_c, wide_c,
                                 CENTERING_WEIGHT)

    return score


def _search(w, lo, hi, nz: int, npole: int, nc: int, log_range: tuple[float, float],
            held: bool, n_grid: int) -> np.ndarray:
    """:func:`fit_prefilter`'s best parameters ``[log z.., log p.., log wn.., zeta..]``:
    the grid search's five best points, each polished by Nelder-Mead (kept when better).
    ``log_range``: ``log10`` of the corner range, held by the polish when ``held`` (else
    one decade more either side)."""
    from scipy.optimize import minimize

    clo, chi = log_range
    # secondary objective: where the band is wide, stay well inside it (the worst margin is
    # usually pinned near 0 dB at low frequency where |Tu| = |Tl|, which leaves F free to
    # graze the band elsewhere, between the frequencies checked)
    wide = (hi - lo) > WIDE_BAND_DB

    dlo, dhi = PREFILTER_DAMPING
    nr = nz + npole
    # the polish's box, per parameter: corners (log10) and dampings
    margin = 0 if held else 1
    low = np.array([clo - margin] * (nr + nc) + [dlo] * nc)
    high = np.array([chi + margin] * (nr + nc) + [dhi] * nc)
    score = _polish_score(w, lo, hi, wide, nz, nc, low, high)
    axis = np.linspace(clo, chi, n_grid)
    damp = np.linspace(dlo, dhi, 6)
    axes = [axis] * (nr + nc) + [damp] * nc
    # zeros: any; real poles: sorted (p1 <= p2 <= ...) to skip permutations
    idx = np.stack(np.meshgrid(*[np.arange(a.size) for a in axes], indexing="ij"),
                   axis=-1).reshape(-1, len(axes))
    if npole > 1:
        idx = idx[np.all(np.diff(idx[:, nz:nr], axis=1) >= 0, axis=1)]
    mesh = np.column_stack([a[idx[:, k]] for k, a in enumerate(axes)])
    grid_score = _GridScore(w, axis, damp, nz, nc, lo, hi, wide)
    scores = grid_score(idx)
    best_x, best_s = None, -np.inf
    for j in np.argsort(scores)[::-1][:5]:
        res = minimize(lambda x: -score(x), mesh[j], method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 4000})
        x = np.clip(res.x, low, high)
        s = float(score(x))
        if s < scores[j]:
            x, s = mesh[j], float(scores[j])
        if s > best_s:
            best_x, best_s = x, s
    return best_x
