"""Automatic loop shaping (QFT step 3, Niksefat 2002 Sec. 3.3).

:func:`shape_loop` searches the free parameters of a fixed controller
structure (thesis normalized form)::

    G(s) = k prod(s/z_i + 1) / [s^r prod(s/p_i + 1) prod(s^2/wn_j^2 + 2 zeta_j s/wn_j + 1)]

so that the nominal loop ``L0 = P0 G``

(a) lies inside every composite bound at every design frequency
    (:meth:`BoundSet.margin_db` ``>= 0``; that method maps the phase of ``L0``
    into the bound's phase grid, ``-360..0`` by default, so no unwrapping is
    needed here),
(b) gives a stable nominal closed loop (:func:`~hydroqft.qft.analysis.nominal_stability`),
(c) has minimal cost of feedback: the high-frequency gain, the peak of ``|G(j w)|``
    (dB) over the whole band from the gain crossover of ``L0`` (its last ``|L0| = 1``)
    to the upper frequency ``w_up`` (the loop's Nyquist frequency ``pi fs`` for a
    sampled controller, :attr:`ControllerStructure.upper_frequency`; default
    :meth:`ControllerStructure.upper`), or the asymptotic gain ``|G(j inf)|`` of a biproper
    controller where that is larger.  A secondary term, :data:`RMS_WEIGHT` x the mean
    power of ``G`` over the same band (dB; sensor-noise amplification up to ``w_up``),
    breaks ties between controllers of equal peak, so that the same problem gives the
    same controller whatever the template density or seed.

Every corner (real zero or pole, natural frequency of a complex pair) is kept inside a
realizable range: ``corner_range`` and at most :attr:`ControllerStructure.corner_fraction`
x ``w_up`` (default 0.5: a pole the discrete controller can still represent; without an
upper frequency the band reaches ``corner_range[1] / corner_fraction``, so no corner can
hide above the band at the search limit).

Penalty formulation: ``cost = hf_cost_db + BIG * (sum v + sum v^2) + BIG * UNSTABLE * [unstable]``
with ``v = max(0, target - margin)`` (a small positive ``target`` keeps the
optimum strictly inside the bounds).  Parameters are log10 of the gain and
of the corner frequencies (bounded, default 0.1..1000 rad/s) and the
dampings (0.35..1.5; lightly damped controller poles let resonances
slip between the bound frequencies).  Optimiser: seeded
:func:`scipy.optimize.differential_evolution` (deterministic; vectorized: one compiled
kernel, :func:`hydroqft.qft._kernels.loop_population`, evaluates a whole generation)
followed by a Nelder-Mead polish.

The result is re-checked on the returned ``G`` (margins and stability are
recomputed, not copied from the optimiser).  When no controller of the
structure meets the bounds, ``feasible`` is False and ``binding_frequency``
names the design frequency with the worst margin; nothing is raised.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from hydroqft._display import html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, normalized
from hydroqft.qft import _kernels as K
from hydroqft.qft.analysis import StabilityReport, nominal_stability
from hydroqft.qft.bounds import BoundSet
from hydroqft.qft.direct_checks import DirectChecks

__all__ = ["ControllerStructure", "DirectChecks", "LoopShapingResult", "shape_loop"]

#: penalty weight of bound violations (per dB) and of instability
BIG = 1.0e4
#: margin (dB) the optimiser aims for; the feasibility test itself uses 0 dB
TARGET_DB = 0.05
_MARGIN_FLOOR = -200.0
#: instability penalty (times BIG), larger than any bound-violation penalty
UNSTABLE = 1.0e6
#: seed offset between the restarts of the global search
RESTART_SEED_STEP = 7919
#: weight of the band's mean power of G (dB) next to its peak in the cost
RMS_WEIGHT = 0.1
#: points of the log grid on which the high-frequency band of G is evaluated
HF_GRID_POINTS = 160
#: default upper frequency of the cost band, times the highest design frequency
UPPER_FREQUENCY_FACTOR = 20.0


@dataclass(frozen=True)
class ControllerStructure:
    """Controller form: free gain, fixed integrators, free real zeros/poles, complex pole pairs.

    ``corner_range`` (rad/s) bounds every corner and natural frequency,
    ``damping_range`` the damping of the complex pole pairs, ``gain_decades``
    the search range of the gain around an automatic reference (see
    :func:`shape_loop`).  ``upper_frequency`` (rad/s) is the top of the band whose
    controller gain is minimised: the loop's Nyquist frequency ``pi fs`` for a controller
    sampled at ``fs`` (the thesis rig: 200 Hz, 628.3 rad/s); ``None`` (a continuous
    design) means 20 x the highest design frequency or ``corner_range[1] /
    corner_fraction``, whichever is larger.  Corners are further limited to
    ``corner_fraction`` x the upper frequency (with ``None``: to ``corner_range``).
    Thesis (4.54): ``ControllerStructure(integrators=1,
    real_zeros=2, complex_poles=1)``.

    Parameters
    ----------
    integrators : int
        Fixed poles at ``s = 0``.
    real_zeros, real_poles : int
        Free real zeros and poles (in the left half plane).
    complex_poles : int
        Free complex pole pairs.
    corner_range : tuple of float, rad/s
        ``(low, high)`` range of every corner and natural frequency.
    damping_range : tuple of float
        ``(low, high)`` damping ratio of the complex pole pairs (dimensionless).
    gain_decades : float
        Search range of the gain, decades around the automatic reference.
    upper_frequency : float or None, rad/s
        Top of the cost band (``pi fs`` for a sampled controller); ``None``: see
        :meth:`upper`.
    corner_fraction : float
        Highest corner as a fraction of the upper frequency (> 0; above 1 only for a
        continuous design whose specs reach past the sampled loop's Nyquist frequency).
    """

    integrators: int = 0
    real_zeros: int = 0
    real_poles: int = 0
    complex_poles: int = 0
    corner_range: tuple[float, float] = (0.1, 1000.0)
    damping_range: tuple[float, float] = (0.35, 1.5)
    gain_decades: float = 6.0
    upper_frequency: float | None = None
    corner_fraction: float = 0.5

    def __post_init__(self):
        for name in ("integrators", "real_zeros", "real_poles", "complex_poles"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise HydroqftError(f"controller structure: {name} must be an integer >= 0, "
                                    f"got {v!r}")
            object.__setattr__(self, name, int(v))
        lo, hi = (float(v) for v in self.corner_range)
        if not 0 < lo < hi:
            raise HydroqftError("controller structure: corner_range must be (low, high) with "
                                "0 < low < high")
        dlo, dhi = (float(v) for v in self.damping_range)
        if not 0 < dlo <= dhi:
            raise HydroqftError("controller structure: damping_range must be (low, high) with "
                                "0 < low <= high")
        object.__setattr__(self, "corner_range", (lo, hi))
        object.__setattr__(self, "damping_range", (dlo, dhi))
        if self.real_zeros > self.integrators + self.real_poles + 2 * self.complex_poles:
            raise HydroqftError("controller structure is improper (more zeros than poles); "
                                "add poles or remove zeros")
        if not self.gain_decades > 0:
            raise HydroqftError("controller structure: gain_decades must be > 0")
        if self.upper_frequency is not None:
            uf = float(self.upper_frequency)
            if not (np.isfinite(uf) and uf > 0):
                raise HydroqftError("controller structure: upper_frequency must be a "
                                    "frequency > 0 (rad/s), e.g. pi x the sample rate")
            object.__setattr__(self, "upper_frequency", uf)
        cf = float(self.corner_fraction)
        if not (np.isfinite(cf) and cf > 0):
            raise HydroqftError("controller structure: corner_fraction must be a number > 0 "
                                "(0.5: corners up to half the upper frequency)")
        object.__setattr__(self, "corner_fraction", cf)

    def upper(self, omega) -> float:
        """The upper frequency of the cost band for design frequencies ``omega``.

        Parameters
        ----------
        omega : array_like, rad/s
            The enforced design frequencies.

        Returns
        -------
        float, rad/s
            :attr:`upper_frequency`; without one (a continuous design), the larger of
            :data:`UPPER_FREQUENCY_FACTOR` x ``max(omega)`` and ``corner_range[1] /
            corner_fraction``, so that every allowed corner lies inside the cost band.
        """
        if self.upper_frequency is not None:
            return self.upper_frequency
        return max(UPPER_FREQUENCY_FACTOR * float(np.max(omega)),
                   self.corner_range[1] / self.corner_fraction)

    def corner_limits(self, omega) -> tuple[float, float]:
        """The realizable range of the corners for design frequencies ``omega``.

        Parameters
        ----------
        omega : array_like, rad/s
            The enforced design frequencies.

        Returns
        -------
        tuple of float, rad/s
            ``(corner_range[0], min(corner_range[1], corner_fraction x upper))``.

        Raises
        ------
        HydroqftError
            When that range is empty.
        """
        lo = self.corner_range[0]
        hi = min(self.corner_range[1], self.corner_fraction * self.upper(omega))
        if not lo < hi:
            raise HydroqftError(f"controller structure: no corner fits between "
                                f"{lo:g} rad/s and corner_fraction x upper_frequency = "
                                f"{hi:g} rad/s; lower corner_range or raise upper_frequency")
        return lo, hi

    @classmethod
    def from_mapping(cls, m: Mapping) -> ControllerStructure:
        """A structure from a mapping (e.g. a design file's ``[controller]`` table).

        Parameters
        ----------
        m : mapping
            Keys among the constructor's arguments; ranges as 2-sequences.

        Returns
        -------
        ControllerStructure
            The validated structure.

        Raises
        ------
        HydroqftError
            On an unknown key or an invalid value.
        """
        keys = {"integrators", "real_zeros", "real_poles", "complex_poles", "corner_range",
                "damping_range", "gain_decades", "upper_frequency", "corner_fraction"}
        unknown = set(m) - keys
        if unknown:
            raise HydroqftError(f"unknown controller structure keys {sorted(unknown)}; "
                                f"use {sorted(keys)}")
        kw = dict(m)
        for k in ("corner_range", "damping_range"):
            if k in kw:
                kw[k] = tuple(kw[k])
        return cls(**kw)

    @property
    def n_params(self) -> int:
        return 1 + self.real_zeros + self.real_poles + 2 * self.complex_poles

    @property
    def relative_degree(self) -> int:
        return self.integrators + self.real_poles + 2 * self.complex_poles - self.real_zeros

    def build(self, x) -> TransferFunction:
        """The controller for one parameter vector.

        Parameters
        ----------
        x : array_like
            ``[log10 k, log10 z.., log10 p.., log10 wn.., zeta..]`` (corners in
            rad/s, ``zeta`` dimensionless), :attr:`n_params` values.

        Returns
        -------
        TransferFunction
            ``G`` in the normalized (thesis) form, e.g. in V/m.
        """
        x = np.asarray(x, dtype=float)
        nz, npl, nc = self.real_zeros, self.real_poles, self.complex_poles
        k = 10.0 ** x[0]
        z = tuple(sorted(10.0 ** x[1:1 + nz]))
        p = tuple(sorted(10.0 ** x[1 + nz:1 + nz + npl]))
        wn = 10.0 ** x[1 + nz + npl:1 + nz + npl + nc]
        zeta = x[1 + nz + npl + nc:]
        cp = tuple(sorted((float(a), float(b)) for a, b in zip(wn, zeta, strict=True)))
        return normalized(float(k), integrators=self.integrators, zeros=z, poles=p,
                          complex_poles=cp)

    def coefficients(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients of :meth:`build` (descending powers).

        Parameters
        ----------
        x : array_like
            The parameter vector (see :meth:`build`).

        Returns
        -------
        num, den : numpy.ndarray
            Polynomial coefficients of ``G`` in ``s`` (highest power first).
        """
        x = np.asarray(x, dtype=float)
        nz, npl, nc = self.real_zeros, self.real_poles, self.complex_poles
        num = np.array([10.0 ** x[0]])
        for z in 10.0 ** x[1:1 + nz]:
            num = np.convolve(num, [1.0 / z, 1.0])
        den = np.ones(1)
        for p in 10.0 ** x[1 + nz:1 + nz + npl]:
            den = np.convolve(den, [1.0 / p, 1.0])
        for wn, zeta in zip(10.0 ** x[1 + nz + npl:1 + nz + npl + nc],
                            x[1 + nz + npl + nc:], strict=True):
            den = np.convolve(den, [1.0 / (wn * wn), 2.0 * zeta / wn, 1.0])
        if self.integrators:
            den = np.concatenate([den, np.zeros(self.integrators)])
        return num, den

    def describe(self) -> str:
        """The structure in words.

        Returns
        -------
        str
            E.g. ``"1 integrator(s), 2 real zero(s), 0 real pole(s), 1 complex pole pair(s)"``.
        """
        parts = [f"{self.integrators} integrator(s)", f"{self.real_zeros} real zero(s)",
                 f"{self.real_poles} real pole(s)", f"{self.complex_poles} complex pole pair(s)"]
        return ", ".join(parts)


@dataclass(frozen=True, eq=False)
class LoopShapingResult:
    """Outcome of :func:`shape_loop` (all numbers recomputed on ``G``).

    ``margins_db`` ``(F,)``: composite-bound margin of ``L0 = P0 G`` at
    ``omega`` (the enforced design frequencies); ``worst_margin_db`` /
    ``binding_frequency``: their minimum and where it occurs;
    ``nominal``: :class:`StabilityReport` of ``1 + P0 G``; ``hf_gain_db``: the
    high-frequency gain, ``max |G|`` (dB) from the crossover ``crossover_frequency`` to
    ``w_hf`` (the upper frequency) or ``|G(j inf)|``; ``feasible``: every margin ``>= 0``,
    the nominal loop stable and (if asked) the crossover limit met.

    Parameters
    ----------
    G : TransferFunction
        The controller found.
    feasible : bool
        All margins >= 0, nominal loop stable, crossover limit met.
    omega : numpy.ndarray, rad/s
        ``(F,)`` enforced frequencies.
    margins_db : numpy.ndarray, dB
        ``(F,)`` composite-bound margins of ``L0`` at ``omega``.
    worst_margin_db : float, dB
        Least margin.
    binding_frequency : float, rad/s
        Frequency of the least margin.
    nominal : StabilityReport
        Stability of ``1 + P0 G``.
    hf_gain_db : float, dB
        Peak of ``20 log10 |G|`` from the crossover to ``w_hf``, or the asymptotic gain.
    w_hf : float, rad/s
        Upper frequency of the cost band (e.g. the Nyquist frequency ``pi fs``).
    structure : ControllerStructure
        The structure optimised.
    crossover_ok : bool
        The crossover limit is met (True without a limit).
    cost : float
        Final value of the optimiser's cost.
    n_evaluations : int
        Number of cost evaluations.
    x : numpy.ndarray or None
        Parameter vector of ``G`` (see :meth:`ControllerStructure.build`).
    crossover_frequency : float, rad/s
        Lower end of the cost band: the last gain crossover ``|L0| = 1`` (the lowest
        grid frequency when ``|L0| < 1`` throughout).
    hf_rms_db : float, dB
        Mean power of ``G`` over the cost band (log-frequency average), dB.
    """

    G: TransferFunction
    feasible: bool
    omega: np.ndarray
    margins_db: np.ndarray
    worst_margin_db: float
    binding_frequency: float
    nominal: StabilityReport
    hf_gain_db: float
    w_hf: float
    structure: ControllerStructure
    crossover_ok: bool
    cost: float
    n_evaluations: int
    x: np.ndarray | None = None
    crossover_frequency: float = float("nan")
    hf_rms_db: float = float("nan")

    @property
    def nominal_stable(self) -> bool:
        return self.nominal.ok

    @property
    def message(self) -> str:
        if self.feasible:
            return (f"feasible: G = {self.G}; worst bound margin {self.worst_margin_db:.3g} dB "
                    f"at {self.binding_frequency:g} rad/s; max |G| over "
                    f"[{self.crossover_frequency:.3g}, {self.w_hf:.3g}] rad/s = "
                    f"{self.hf_gain_db:.2f} dB")
        why = []
        if self.worst_margin_db <= _MARGIN_FLOOR:
            why.append(f"no |L0| satisfies the bounds at omega = {self.binding_frequency:g} "
                       "rad/s (the bound is empty at the loop's phase: an empty bound, "
                       "not a violation of some size)")
        elif self.worst_margin_db < 0:
            why.append(f"bound violated by {-self.worst_margin_db:.3g} dB at "
                       f"{self.binding_frequency:g} rad/s (binding frequency)")
        if not self.nominal.ok:
            why.append(f"nominal closed loop {self.nominal}")
        if not self.crossover_ok:
            why.append("crossover above w_cross_max")
        return ("NO controller of the structure (" + self.structure.describe() + ") meeting "
                "the bounds was found; best candidate G = " + str(self.G) + ": "
                + "; ".join(why))

    def __str__(self) -> str:
        return self.message

    def __repr__(self) -> str:
        return short_repr(type(self).__name__, "feasible" if self.feasible else "NOT feasible",
                          [("G", self.G), ("worst_margin_db", self.worst_margin_db),
                           ("binding_frequency", self.binding_frequency),
                           ("nominal_stable", self.nominal_stable),
                           ("hf_gain_db", self.hf_gain_db), ("frequencies", self.omega.size)])

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self):
        """A ``pandas.DataFrame``: ``omega`` (rad/s), ``margin_db`` (dB, of ``L0``)."""
        import pandas as pd

        return pd.DataFrame({"omega": self.omega, "margin_db": self.margins_db})

    def plot(self, ax=None):
        """The margin of ``L0`` (dB) over ``omega`` (rad/s) into ``ax`` (matplotlib Axes,
        default: a new figure's); returns the ``matplotlib.figure.Figure``."""
        from hydroqft.plotting.qft import plot_margins

        return plot_margins([("bound margin of L0", self.omega, self.margins_db)], ax=ax).figure

    def to_json(self) -> dict:
        """The result as JSON-ready data.

        Returns
        -------
        dict
            ``{feasible, G, worst_margin_db, binding_frequency, margins_db, omega,
            nominal_stable, hf_gain_db, w_hf, message, crossover_frequency, hf_rms_db,
            poles, zeros}`` (dB, rad/s; ``poles``/``zeros`` of ``G`` as ``[re, im]``
            pairs, rad/s; non-finite numbers become ``None``).
        """
        def num(v):
            v = float(v)
            return v if np.isfinite(v) else None

        return {"feasible": bool(self.feasible), "G": str(self.G),
                "worst_margin_db": num(self.worst_margin_db),
                "binding_frequency": num(self.binding_frequency),
                "margins_db": [num(m) for m in self.margins_db],
                "omega": [float(w) for w in self.omega],
                "nominal_stable": bool(self.nominal.ok), "hf_gain_db": num(self.hf_gain_db),
                "w_hf": float(self.w_hf), "message": self.message,
                "crossover_frequency": num(self.crossover_frequency),
                "hf_rms_db": num(self.hf_rms_db),
                "poles": [[float(np.real(r)), float(np.imag(r))] for r in self.G.poles()],
                "zeros": [[float(np.real(r)), float(np.imag(r))] for r in self.G.zeros()]}


def _pairs_in_band(x, i_wn: int, nc: int, c_hi: float) -> np.ndarray:
    """``x`` (see :meth:`ControllerStructure.build`; pairs' ``log10 wn`` from ``i_wn``, their
    dampings after them) with each pair's damping at most ``(r + 1/r)/2``, ``r = c_hi/wn``:
    the damping at which its faster real pole ``wn (zeta + sqrt(zeta^2 - 1))`` reaches the
    corner limit ``c_hi``."""
    x = np.array(x, dtype=float)
    for i in range(nc):
        r = c_hi / 10.0 ** x[i_wn + i]
        if r >= 1.0:
            x[i_wn + nc + i] = min(x[i_wn + nc + i], 0.5 * (r + 1.0 / r))
    return x


def _as_structure(structure) -> ControllerStructure:
    if isinstance(structure, ControllerStructure):
        return structure
    if isinstance(structure, Mapping):
        return ControllerStructure.from_mapping(structure)
    raise HydroqftError("structure must be a ControllerStructure or a mapping like "
                        "{'integrators': 1, 'real_zeros': 2, 'complex_poles': 1}")


def _design_indices(bounds: BoundSet, design_omega) -> np.ndarray:
    if design_omega is None:
        return np.arange(bounds.omega.size)
    w = np.atleast_1d(np.asarray(design_omega, dtype=float))
    idx = []
    for x in w:
        hit = np.flatnonzero(np.isclose(bounds.omega, x, rtol=1e-9, atol=0.0))
        if hit.size == 0:
            raise HydroqftError(f"design frequency {x:g} rad/s is not one of the bounds' "
                                "frequencies; compute the bounds there")
        idx.append(int(hit[0]))
    return np.array(sorted(set(idx)))


def shape_loop(bounds: BoundSet, P0: TransferFunction, structure, *, design_omega=None,
               w_cross_max: float | None = None, seed: int = 0, maxiter: int = 150,
               popsize: int = 12, upper_frequency: float | None = None, x0=None,
               polish_only: bool = False, direct: DirectChecks | None = None,
               restarts: int = 2) -> LoopShapingResult:
    """Optimise a controller of ``structure`` against ``bounds`` (see module docstring).

    ``design_omega``: the bound frequencies to enforce (default all of
    ``bounds.omega``; must be a subset).  ``w_cross_max``: optional upper
    limit on the gain-crossover frequency (``|L0| <= 1`` on
    ``[w_cross_max, 100 w_cross_max]``).  ``upper_frequency``: top of the cost band
    (default :meth:`ControllerStructure.upper`).  Deterministic for a given
    ``seed``.  ``x0``: a starting parameter vector (:attr:`LoopShapingResult.x` of an
    earlier run with the same structure), added to the initial population;
    ``polish_only=True`` skips the global search and only polishes ``x0`` (Nelder-Mead),
    which is how :func:`~hydroqft.qft.design.design` re-shapes after adding frequencies.
    ``direct``: :class:`DirectChecks` enforced like the bounds (their frequencies join
    ``omega``/``margins_db`` of the result).

    Parameters
    ----------
    bounds : BoundSet
        Bounds from :func:`~hydroqft.qft.bounds.compute_bounds`.
    P0 : TransferFunction
        The nominal plant (e.g. m/V).
    structure : ControllerStructure or mapping
        The controller form.
    design_omega : array_like, rad/s, optional
        Bound frequencies to enforce (a subset of ``bounds.omega``).
    w_cross_max : float, rad/s, optional
        Upper limit on the gain-crossover frequency.
    seed : int
        Seed of the global search.
    maxiter, popsize : int
        Differential-evolution iterations and population size factor.
    upper_frequency : float, rad/s, optional
        Top of the cost band; overrides the structure's.
    x0 : array_like, optional
        Starting parameter vector.
    polish_only : bool
        Only polish ``x0`` (Nelder-Mead), no global search.
    direct : DirectChecks, optional
        Exact checks enforced like the bounds.
    restarts : int
        Further global searches (seeds ``seed + k`` x :data:`RESTART_SEED_STEP`) while the
        best controller found misses the bounds (not with ``polish_only``).

    Returns
    -------
    LoopShapingResult
        The best controller found, feasible or not, and its margins.
    """
    if not isinstance(bounds, BoundSet):
        raise HydroqftError("bounds must be a BoundSet from compute_bounds")
    from hydroqft.lti.transfer import as_transfer_function

    P0 = as_transfer_function(P0, "P0 (the nominal plant)")
    st = _as_structure(structure)
    idx = _design_indices(bounds, design_omega)
    omega = bounds.omega[idx]
    w_hf = float(st.upper(omega) if upper_frequency is None else upper_frequency)
    if not (np.isfinite(w_hf) and w_hf > 0):
        raise HydroqftError("upper_frequency must be a frequency > 0 (rad/s)")
    st_lim = st if upper_frequency is None else replace(st, upper_frequency=w_hf)
    lc = _LoopCost(bounds, P0, st, idx, st_lim.corner_limits(omega), w_hf, w_cross_max,
                   direct)
    x0 = lc.inside(x0)
    if polish_only and x0 is None:
        raise HydroqftError("polish_only needs x0")
    de = dict(seed=seed, popsize=popsize, maxiter=maxiter, x0=x0)
    x_best, f_best = _search(lc, 0, x0 if polish_only else None, de)
    for k in range(1, 0 if polish_only else restarts + 1):
        if lc.meets(x_best):
            break
        x, f = _search(lc, k, None, de)      # a local basin that misses the bounds: again
        if f < f_best:
            x_best, f_best = x, f
    return lc.result(x_best, f_best)


class _LoopCost:
    """The loop shaper's cost of controllers of one structure against one set of bounds
    (what :func:`shape_loop` minimises; parameters as :meth:`ControllerStructure.build`).

    Parameters
    ----------
    bounds : BoundSet
        The bounds.
    P0 : TransferFunction
        The nominal plant.
    st : ControllerStructure
        The controller form.
    idx : numpy.ndarray of int
        Indices of the enforced bound frequencies.
    corners : tuple of float, rad/s
        Lowest and highest corner frequency of ``G``.
    w_hf : float, rad/s
        Top of the cost band.
    w_cross_max : float or None, rad/s
        Upper limit on the gain-crossover frequency.
    direct : DirectChecks or None
        Exact checks enforced like the bounds.
    """

    def __init__(self, bounds: BoundSet, P0: TransferFunction, st: ControllerStructure,
                 idx: np.ndarray, corners: tuple[float, float], w_hf: float,
                 w_cross_max: float | None, direct: DirectChecks | None) -> None:
        omega = bounds.omega[idx]
        self.P0, self.st, self.direct, self.w_hf = P0, st, direct, w_hf
        c_lo, c_hi = corners
        self.c_hi = c_hi
        self.omega = omega
        w_band = np.geomspace(min(float(omega.min()), w_hf / 100.0), w_hf, HF_GRID_POINTS)
        self.w_band = w_band
        p0_band = np.abs(P0.freqresp(w_band))
        p0 = P0.freqresp(omega)
        if not np.all(np.isfinite(p0)) or np.any(p0 == 0):
            raise HydroqftError("nominal plant is zero or infinite at a design frequency")
        w_cross = None
        if w_cross_max is not None:
            w_cross = np.geomspace(float(w_cross_max), 100.0 * float(w_cross_max), 20)
            self.p0_cross = P0.freqresp(w_cross)
        self.w_cross = w_cross

        # gain reference: |L0| = 1 at the geometric-mean design frequency with unit shape
        w_ref = float(np.exp(np.mean(np.log(omega))))
        p_ref = abs(P0.freqresp(np.array([w_ref]))[0])
        lk0 = float(np.log10(w_ref ** st.integrators / p_ref))
        clo, chi = float(np.log10(c_lo)), float(np.log10(c_hi))
        dlo, dhi = st.damping_range
        nz, npl, nc = st.real_zeros, st.real_poles, st.complex_poles
        self.lims = ([(lk0 - st.gain_decades, lk0 + st.gain_decades)]
                     + [(clo, chi)] * (nz + npl + nc) + [(dlo, dhi)] * nc)
        self.lo_b = np.array([a for a, _ in self.lims])
        self.hi_b = np.array([b for _, b in self.lims])
        self.n_eval = 0
        comp = bounds.composite
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        if bounds.phases.size < 2:
            raise HydroqftError("the bounds' phase grid needs at least 2 phases for loop "
                                "shaping")

        pn, pd = P0.num_coeffs, P0.den_coeffs
        # a closed-RHP cancellation needs a plant zero at s = 0 against the integrators (the
        # free zeros and poles of G lie in the open left half plane): check those exactly
        self.exact_stability = st.integrators > 0 and bool(np.any(np.abs(P0.zeros()) < 1e-9))
        # G is evaluated at: design frequencies | cost band | exact checks | crossover limit
        extra = ([] if direct is None else [1j * direct.omega]) + (
            [] if w_cross is None else [1j * w_cross])
        s_all = np.ascontiguousarray(np.concatenate([1j * omega, 1j * w_band] + extra),
                                     dtype=complex)
        n_om, n_band = omega.size, w_band.size
        self.n_d = 0 if direct is None else direct.omega.size
        self.kernel_args = (nz, npl, nc, st.integrators, np.ascontiguousarray(pn, dtype=float),
                            np.ascontiguousarray(pd, dtype=float), s_all, n_om, n_band,
                            np.ascontiguousarray(p0, dtype=complex), comp.lo, comp.hi,
                            comp.count, bounds.phases, idx,
                            np.ascontiguousarray(p0_band, dtype=float), _MARGIN_FLOOR)
        self.i_wn = 1 + nz + npl
        self.nc = nc

    def evaluate(self, X):
        """Margins ``(S, F)``, largest closed-loop pole real part ``(S,)`` (``-1`` for a
        stable loop, NaN when undefined), stable ``(S,)``, peak and mean power of ``G`` in
        the cost band (dB), crossover index and crossover-limit excess (dB) of the columns
        of ``X`` ``(n_params, S)``."""
        m, max_re, hf, rms, last, g_tail = K.loop_population(
            np.ascontiguousarray(X, dtype=float), *self.kernel_args)
        stable = max_re < 0
        if self.exact_stability:  # a closed-RHP cancellation is only seen by the exact test
            for c in range(X.shape[1]):
                try:
                    rep = nominal_stability(self.P0, self.st.build(X[:, c]))
                except HydroqftError:
                    stable[c], max_re[c] = False, np.nan
                    continue
                stable[c], max_re[c] = rep.ok, rep.max_real_part
        n_d = self.n_d
        if self.direct is not None:
            dm = np.maximum(self.direct.margins(g_tail[:, :n_d]), _MARGIN_FLOOR)
            m = np.concatenate([m, dm], axis=1)
        cross_v = np.zeros(X.shape[1])
        if self.w_cross is not None:
            with np.errstate(divide="ignore"):
                lc = 20.0 * np.log10(np.abs(self.p0_cross * g_tail[:, n_d:]))
            cross_v = np.max(np.maximum(lc, 0.0), axis=1)
        return m, max_re, stable, hf, rms, last, cross_v

    def pair_excess(self, X) -> np.ndarray:
        """Decades by which an overdamped pair's faster real pole, wn (zeta + sqrt(zeta^2 -
        1)), lies above the realizable corner limit (the pair's wn alone is bounded)."""
        nc, i_wn = self.nc, self.i_wn
        if not nc:
            return np.zeros(X.shape[1])
        zeta = X[i_wn + nc:]
        fast = 10.0 ** X[i_wn:i_wn + nc] * np.where(
            zeta > 1.0, zeta + np.sqrt(np.maximum(zeta * zeta - 1.0, 0.0)), 1.0)
        return np.sum(np.maximum(0.0, np.log10(fast / self.c_hi)), axis=0)

    def _pair_excess_one(self, x) -> float:
        """:meth:`pair_excess` of one parameter vector ``x`` ``(n_params,)``: the powers,
        logarithms and the sum on arrays as there; the dampings' factors in floats (the
        same correctly rounded operations)."""
        nc, i_wn = self.nc, self.i_wn
        f = [z + math.sqrt(max(z * z - 1.0, 0.0)) if z > 1.0 else 1.0
             for z in x[i_wn + nc:].tolist()]
        fast = 10.0 ** x[i_wn:i_wn + nc] * np.array(f)
        return float(np.add.reduce(np.maximum(0.0, np.log10(fast / self.c_hi))))

    def cost_batch(self, X) -> np.ndarray:
        """The optimiser's cost of every column of ``X`` ``(n_params, S)``."""
        lo_b, hi_b = self.lo_b, self.hi_b
        X = np.clip(np.asarray(X, dtype=float).reshape(lo_b.size, -1), lo_b[:, None],
                    hi_b[:, None])
        self.n_eval += X.shape[1]
        m, mr, stable, hf, rms, _, cross_v = self.evaluate(X)
        v = np.maximum(0.0, TARGET_DB - m)
        pen = np.sum(v, axis=1) + np.sum(v * v, axis=1)
        mr_f = np.where(np.isfinite(mr), mr, 0.0)
        pen += np.where(stable, 0.0, UNSTABLE + np.maximum(0.0, mr_f) / (1.0 + np.abs(mr_f)))
        pen += cross_v + cross_v * cross_v + self.pair_excess(X)
        c = hf + RMS_WEIGHT * rms + BIG * pen
        # an undefined closed loop (non-finite coefficients, a structure that cannot be
        # built) is the worst candidate, not a NaN the optimiser would mishandle
        return np.where(np.isnan(mr) | ~np.isfinite(c), 1e12, c)

    def cost(self, x) -> float:
        """The cost of one parameter vector (the Nelder-Mead polish's): :meth:`cost_batch`'s
        operations on one column, in the same order on the same values, so the same double
        (tested bit for bit), without the batch's reshapes, temporaries and selections."""
        x = np.asarray(x, dtype=float)
        if self.exact_stability or x.shape != self.lo_b.shape:
            return float(self.cost_batch(x[:, None])[0])
        xc = x.clip(self.lo_b, self.hi_b)
        self.n_eval += 1
        m, max_re, hf, rms, _, g_tail = K.loop_population(xc[:, None], *self.kernel_args)
        m, g, mr, n_d = m[0], g_tail[0], float(max_re[0]), self.n_d
        if self.direct is not None:
            dm = self.direct.margins(g[:n_d])
            m = np.concatenate([m, np.maximum(dm, _MARGIN_FLOOR)])
        v = np.maximum(0.0, TARGET_DB - m)
        pen = float(np.add.reduce(v) + np.add.reduce(v * v))     # np.sum's reductions
        if mr < 0.0:
            pen += 0.0
        else:
            mr_f = mr if math.isfinite(mr) else 0.0
            pen += UNSTABLE + max(0.0, mr_f) / (1.0 + abs(mr_f))
        cross = 0.0
        if self.w_cross is not None:
            with np.errstate(divide="ignore"):
                lc = 20.0 * np.log10(np.abs(self.p0_cross * g[n_d:]))
            cross = float(np.maximum.reduce(np.maximum(lc, 0.0)))
        pen += cross + cross * cross + (self._pair_excess_one(xc) if self.nc else 0.0)
        c = float(hf[0]) + RMS_WEIGHT * float(rms[0]) + BIG * pen
        return 1e12 if math.isnan(mr) or not math.isfinite(c) else c

    def inside(self, x0):
        """``x0`` checked and moved strictly inside the box (``None`` stays ``None``)."""
        if x0 is None:
            return None
        lo_b, hi_b = self.lo_b, self.hi_b
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != lo_b.shape:
            raise HydroqftError(f"x0 has {x0.size} parameters; the structure has "
                                f"{lo_b.size}")
        # strictly inside the box (differential_evolution rejects a point on its edge
        # after its own rescaling)
        span = hi_b - lo_b
        return lo_b + span * np.clip((x0 - lo_b) / span, 1e-9, 1.0 - 1e-9)

    def meets(self, x) -> bool:
        """``x`` meets every bound and check, with a stable loop within the crossover
        limit."""
        m, _, stable, _, _, _, cross_v = self.evaluate(np.asarray(x, dtype=float)[:, None])
        return bool(np.all(m >= 0.0) and stable[0] and cross_v[0] <= 0.0)

    def result(self, x_best, f_best: float) -> LoopShapingResult:
        """The result, recomputed on ``G`` itself, its corners inside the band: an
        overdamped pair whose faster real pole the penalty could not pull below the limit
        is damped down to the largest damping that keeps it there."""
        x_best = _pairs_in_band(x_best, self.i_wn, self.nc, self.c_hi)
        G = self.st.build(x_best)
        rep = nominal_stability(self.P0, G)
        m, _, _, hf, rms, last, cross_v = self.evaluate(np.asarray(x_best, dtype=float)[:, None])
        m, hf, rms, cross_v = m[0], float(hf[0]), float(rms[0]), float(cross_v[0])
        wc = float(self.w_band[last[0]])
        omega = self.omega
        if self.direct is not None:
            omega = np.concatenate([omega, self.direct.omega])
        j = int(np.argmin(m))
        feasible = bool(np.all(m >= 0.0) and rep.ok and cross_v <= 0.0)
        return LoopShapingResult(G=G, feasible=feasible, omega=omega.copy(), margins_db=m,
                                 worst_margin_db=float(m[j]),
                                 binding_frequency=float(omega[j]), nominal=rep,
                                 hf_gain_db=hf, w_hf=self.w_hf, structure=self.st,
                                 crossover_ok=bool(cross_v <= 0.0), cost=f_best,
                                 n_evaluations=int(self.n_eval),
                                 x=np.array(x_best, dtype=float), crossover_frequency=wc,
                                 hf_rms_db=rms)


def _search(lc: _LoopCost, k: int, x_start, de: dict) -> tuple[np.ndarray, float]:
    """One search of :func:`shape_loop`: differential evolution (seed ``seed + k`` x
    :data:`RESTART_SEED_STEP`; skipped when ``x_start`` is given) and a Nelder-Mead polish
    kept when it improves."""
    from scipy.optimize import differential_evolution, minimize

    if x_start is not None:
        x, f = x_start, float(lc.cost(x_start))
    else:
        res = differential_evolution(lc.cost_batch, lc.lims,
                                     seed=de["seed"] + RESTART_SEED_STEP * k,
                                     popsize=de["popsize"], maxiter=de["maxiter"], tol=1e-8,
                                     polish=False, init="sobol", updating="deferred",
                                     vectorized=True, x0=de["x0"])
        x, f = res.x, float(res.fun)
    res = minimize(lc.cost, x, method="Nelder-Mead",
                   options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 3000, "adaptive": True})
    if float(res.fun) < f:
        x, f = np.clip(res.x, lc.lo_b, lc.hi_b), float(res.fun)
    return x, f
