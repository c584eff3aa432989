"""The QFT design problem: what :func:`~hydroqft.qft.design.design` designs for.

A :class:`DesignProblem` holds the plant family, the specifications, the design
frequencies, the controller and prefilter structures, the sampled loop and,
optionally, a design's own or the thesis's controller and prefilter.  It is built
from Python objects (:meth:`DesignProblem.from_parts`) or read from a design file
(:func:`~hydroqft.qft.design_file.load_design`); :meth:`DesignProblem.with_family`
gives the same problem over another plant family.

``Design`` is the old name of :class:`DesignProblem`; it works for one release and
warns with a :class:`DeprecationWarning`.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import VerificationResult, nominal_stability, verify
from hydroqft.qft.loop import check_loop
from hydroqft.qft.loopshaping import ControllerStructure
from hydroqft.qft.prefilter import STRUCTURES
from hydroqft.qft.specs import Spec, tracking_spec
from hydroqft.qft.templates import PlantFamily

__all__ = ["MAX_DESIGN_FREQUENCY", "DesignProblem", "check_design_frequencies",
           "pair_plants"]


#: Highest design, bound or spec frequency a design may give, rad/s.  Hydraulic
#: plants roll off far below it (valve and hydraulic modes of 1e1-1e3 rad/s), and above
#: it the templates of a strictly proper family shrink to the float noise floor, so the
#: bounds computed there are meaningless (a frequency of 1e30 rad/s gave an unstable loop
#: reported as satisfying every spec).  A sampled controller adds its own limit: the
#: exported discrete controller (Tustin at f_samp) has no bandwidth above the Nyquist
#: frequency pi f_samp (628 rad/s at 200 Hz); design frequencies above it are accepted
#: for the continuous design but say nothing about the discrete loop.
MAX_DESIGN_FREQUENCY = 1e6


def check_design_frequencies(omega: Any, what: str) -> np.ndarray:
    """Refuse design frequencies that are not finite, positive and at most the limit.

    Parameters
    ----------
    omega : array_like, rad/s
        The frequencies.
    what : str
        Their name in the message (``"frequencies"``).

    Returns
    -------
    numpy.ndarray, rad/s
        ``omega`` as a 1-D float array.

    Raises
    ------
    HydroqftError
        A frequency is NaN, infinite, ``<= 0`` or above :data:`MAX_DESIGN_FREQUENCY`;
        the message names the first such value and the allowed range.
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    bad = ~(np.isfinite(w) & (w > 0) & (w <= MAX_DESIGN_FREQUENCY))
    if np.any(bad):
        raise HydroqftError(f"{what}: {w[bad][0]:g} rad/s is outside (0, "
                            f"{MAX_DESIGN_FREQUENCY:g}] rad/s; give finite positive design "
                            "frequencies up to that limit")
    return w


def pair_plants(plants: list, dist: list) -> tuple[list, PlantFamily]:
    """Every plant with every disturbance plant (independent ranges).

    Parameters
    ----------
    plants : list of TransferFunction
        The plant family ``P``.
    dist : list of TransferFunction
        The disturbance family ``P2``.

    Returns
    -------
    plants : list of TransferFunction
        Each plant repeated ``len(dist)`` times.
    p2 : PlantFamily
        The matching disturbance plants, one per entry of ``plants``.
    """
    p2 = PlantFamily.from_transfer_functions([q for _ in plants for q in dist])
    return [pl for pl in plants for _ in dist], p2


@dataclass(frozen=True, eq=False)
class DesignProblem:
    """A design problem: the plant family, the specs, the frequencies and the structures.

    Build one with :func:`~hydroqft.qft.design_file.load_design` (a design file, see
    :mod:`hydroqft.qft.design_file` for the format) or :meth:`from_parts`.

    Parameters
    ----------
    name : str
        Name of the problem.
    description : str
        One-line description.
    family : PlantFamily
        The plant family (transfer functions, e.g. N/V or m/V).
    nominal : TransferFunction
        The nominal plant ``P0``.
    specs : tuple of Spec
        The specifications.
    omega : numpy.ndarray, rad/s
        Design frequencies.
    extra_omega : numpy.ndarray, rad/s
        Bound frequencies used by :func:`~hydroqft.qft.design.design` only.
    structure : ControllerStructure
        Form of the controller ``G``.
    prefilter_structure : str
        Form of the prefilter ``F`` (a key of ``STRUCTURES``).
    thesis_G, thesis_F : str or None
        Names in :mod:`hydroqft.controllers.library` of the thesis's controller and
        prefilter.
    tracking : Spec or None
        The tracking spec among ``specs``.
    seed : int
        Seed of the loop shaper's global search.
    maxiter : int
        Iterations of the loop shaper's global search.
    dense_ratio : float
        Ratio of the geometric grid :func:`~hydroqft.qft.design.design` also bounds (0: off).
    bounds_w_lo : tuple of float or None, rad/s
        Per spec, the lowest frequency at which :func:`~hydroqft.qft.design.design` bounds it
        (``None``: the spec's own ``w_lo``).
    disturbance_tfs : tuple of TransferFunction
        The disturbance paths ``P2`` of input-disturbance specs (e.g. N/N or m/N).
    path : str or None
        The design file read.
    raw : dict
        The file's parsed tables.
    G, F : TransferFunction or None
        The design's own controller and prefilter (``[controller] G``,
        ``[prefilter] F``, e.g. saved by ``hydroqft qft shape``);
        :func:`~hydroqft.qft.design.analyze` verifies them by default, before the thesis
        pair.
    sample_rate : float or None, Hz
        Rate of the sampled loop the controller runs in (``[loop] sample_rate``; a
        design file's default is the rig's ``f_samp``, 200 Hz); ``None``: a continuous
        design.  A sampled design is made and verified on the sampled loop
        (:mod:`hydroqft.qft.sampled`).
    delay : float, s
        Computation delay from the sample to the held output (``[loop] delay``; default
        0, as on the rig, which applies ``u[k]`` at the sample instant ``k T``).
    """

    name: str
    description: str
    family: PlantFamily
    nominal: TransferFunction
    specs: tuple
    omega: np.ndarray
    extra_omega: np.ndarray
    structure: ControllerStructure
    prefilter_structure: str
    thesis_G: str | None = None
    thesis_F: str | None = None
    tracking: Spec | None = None
    seed: int = 0
    maxiter: int = 150
    dense_ratio: float = 1.1
    bounds_w_lo: tuple = ()
    disturbance_tfs: tuple = ()
    path: str | None = None
    raw: dict = field(default_factory=dict, repr=False)
    G: TransferFunction | None = None
    F: TransferFunction | None = None
    sample_rate: float | None = None
    delay: float = 0.0

    @property
    def sampled(self) -> bool:
        """True for a sampled-data design (a sample rate is set)."""
        return self.sample_rate is not None

    @classmethod
    def from_parts(cls, family, specs, frequencies, structure, *, nominal=None,
                   prefilter_structure: str = "2 real poles", extra_frequencies=(),
                   name: str = "design", description: str = "", seed: int = 0,
                   maxiter: int = 150, dense_ratio: float = 1.1,
                   sample_rate: float | str | None = None, delay: float = 0.0
                   ) -> DesignProblem:
        """A design problem from Python objects (the notebook route; same meaning as the
        TOML keys): ``family`` a :class:`PlantFamily` of transfer functions (or a list of
        hydroqft / python-control transfer functions), ``specs`` spec objects,
        ``frequencies`` the design frequencies, ``structure`` a
        :class:`ControllerStructure` or a mapping such as ``{"integrators": 1,
        "real_zeros": 2, "complex_poles": 1}``; ``nominal`` defaults to the family's.

        Parameters
        ----------
        family : PlantFamily or sequence of TransferFunction
            The plants (transfer functions, e.g. N/V).
        specs : sequence of Spec
            The specifications (at least one).
        frequencies : array_like, rad/s
            The design frequencies.
        structure : ControllerStructure or mapping
            Form of the controller ``G``.
        nominal : TransferFunction, optional
            The nominal plant (default: the family's).
        prefilter_structure : str
            Form of the prefilter (a key of ``STRUCTURES``).
        extra_frequencies : sequence of float, rad/s
            Bound frequencies used by :func:`~hydroqft.qft.design.design` only.
        name, description : str
            Name and description of the problem.
        seed, maxiter : int
            Seed and iterations of the loop shaper's global search.
        dense_ratio : float
            0 (off) or the ratio, in (1, 10], of the geometric grid
            :func:`~hydroqft.qft.design.design` also bounds.
        sample_rate : float or None, Hz
            Rate of the sampled loop: the rig's ``params.sample_rate`` (``"rig"``, the
            built-in default actuator's rate, is deprecated);
            ``None`` or 0 (default here): a continuous design.
        delay : float, s
            Computation delay of the sampled loop (>= 0).

        Returns
        -------
        DesignProblem
            The validated problem.
        """
        from hydroqft.lti.transfer import as_transfer_function

        if not isinstance(family, PlantFamily):
            family = PlantFamily.from_transfer_functions(list(family))
        if family.transfer_functions is None:
            raise HydroqftError("DesignProblem.from_parts needs a family of transfer functions "
                                "(the nominal-stability check needs P0 as a rational TF)")
        nominal = (family.nominal_plant if nominal is None
                   else as_transfer_function(nominal, "nominal"))
        specs = tuple(specs)
        if not specs:
            raise HydroqftError("no specifications given; pass at least one spec")
        check_design_frequencies(frequencies, "frequencies")
        check_design_frequencies(list(extra_frequencies), "extra_frequencies")
        omega = _freqs(frequencies, "frequencies")
        dense_ratio = _check_problem(specs, omega, prefilter_structure, dense_ratio)
        st = (structure if isinstance(structure, ControllerStructure)
              else ControllerStructure.from_mapping(structure))
        fs, tau = check_loop(sample_rate, delay)
        return cls(name=name, description=description, family=family, nominal=nominal,
                   sample_rate=fs, delay=tau, specs=specs, omega=omega,
                   extra_omega=_freqs(list(extra_frequencies), "extra_frequencies"),
                   structure=st, prefilter_structure=prefilter_structure,
                   tracking=tracking_spec(specs), seed=int(seed), maxiter=int(maxiter),
                   dense_ratio=dense_ratio, bounds_w_lo=(None,) * len(specs))

    def verify(self, G: TransferFunction, F: TransferFunction | None = None, *,
               source: str = "given", family: PlantFamily | None = None
               ) -> VerificationResult:
        """Dense-grid verification of ``G``/``F`` over the family, for this problem.

        Parameters
        ----------
        G, F : TransferFunction
            Controller and prefilter (``F`` ``None``: none).
        source : str
            Where the pair comes from (``"design"``, ``"file"``, ``"thesis"``,
            ``"given"``), reported with the result.
        family : PlantFamily, optional
            The plants to verify over (default: the problem's family; e.g. a denser
            template of it).

        Returns
        -------
        VerificationResult
            :func:`~hydroqft.qft.analysis.verify` over the family with this problem's
            specs, ``nominal`` (the nominal loop's stability), ``design`` (its name) and
            ``source`` set.
        """
        res = verify(self.family if family is None else family, G, F, self.specs)
        return dataclasses.replace(res, nominal=nominal_stability(self.nominal, G),
                                   design=self.name, source=source)

    def with_family(self, plants, *, nominal=None, disturbance=None,
                    name: str | None = None) -> DesignProblem:
        """The same problem over another plant family (same specs, frequencies, structures).

        ``plants``: transfer functions (for example ``FamilyResult.transfer_functions``)
        or a :class:`PlantFamily` of them; ``nominal``: a transfer function, an index into
        ``plants`` or ``None`` (the member closest to the family's median frequency
        response at the design frequencies).  ``disturbance``: the ``P2`` family of
        input-disturbance specs (default: this problem's); as in
        :func:`~hydroqft.qft.design_file.load_design`, every plant is paired with every
        disturbance plant.

        Parameters
        ----------
        plants : sequence of TransferFunction or PlantFamily
            The new plant family (e.g. N/V).
        nominal : TransferFunction or int, optional
            The nominal plant, or an index into ``plants``.
        disturbance : sequence of TransferFunction, optional
            The disturbance paths ``P2`` (e.g. N/N or m/N).
        name : str, optional
            Name of the new problem (default: this one's).

        Returns
        -------
        DesignProblem
            The problem with the new family, nominal and disturbance paths.
        """
        from hydroqft.lti.transfer import as_transfer_function, is_control_system

        d = self
        if isinstance(plants, PlantFamily):
            plants = plants.transfer_functions or []
        plants = [as_transfer_function(t, f"with_family: plant {k}")
                  for k, t in enumerate(list(plants))]
        if not plants:
            raise HydroqftError("with_family: plants must be a non-empty list of transfer "
                                "functions")
        if is_control_system(nominal):
            nominal = as_transfer_function(nominal, "with_family: nominal")
        if disturbance is not None:
            disturbance = [as_transfer_function(t, f"with_family: disturbance plant {k}")
                           for k, t in enumerate(list(disturbance))]
        if nominal is None:
            nominal = plants[_median_member(plants, d.omega)]
        elif not isinstance(nominal, TransferFunction):
            if isinstance(nominal, bool) or not isinstance(nominal, (int, np.integer)) \
                    or not -len(plants) <= int(nominal) < len(plants):
                raise HydroqftError("with_family: nominal must be a TransferFunction or an index "
                                    "into plants")
            nominal = plants[int(nominal)]
        dist = list(d.disturbance_tfs if disturbance is None else disturbance)
        if disturbance is not None and (not dist or not all(isinstance(t, TransferFunction)
                                                            for t in dist)):
            raise HydroqftError("with_family: disturbance must be a non-empty list of "
                                "TransferFunction")
        p2 = None
        if dist:
            plants, p2 = pair_plants(plants, dist)
        specs = tuple(s.with_disturbance_plants(p2) for s in d.specs)
        family = PlantFamily.from_transfer_functions(plants, nominal=nominal)
        return dataclasses.replace(d, name=name or d.name, family=family, nominal=nominal,
                                   specs=specs, tracking=tracking_spec(specs),
                                   disturbance_tfs=tuple(dist))


def _check_problem(specs, omega: np.ndarray, prefilter_structure: str, dense_ratio,
                   where: str = "") -> float:
    """Checks shared by design files and :meth:`DesignProblem.from_parts`; returns dense_ratio."""
    if omega.size == 0:
        raise HydroqftError(f"{where}no design frequencies; give at least one")
    for w in omega:
        if not any(sp.w_lo <= w <= sp.w_hi for sp in specs):
            raise HydroqftError(f"{where}design frequency {w:g} rad/s is outside the "
                                "frequency range of every spec; remove it or widen a spec's "
                                "w_lo/w_hi")
    if prefilter_structure not in STRUCTURES:
        raise HydroqftError(f"{where}prefilter structure {prefilter_structure!r} unknown; use "
                            f"one of {list(STRUCTURES)}")
    if (isinstance(dense_ratio, bool) or not isinstance(dense_ratio, (int, float))
            or not (dense_ratio == 0 or 1.0 < dense_ratio <= 10.0)):
        raise HydroqftError(f"{where}dense_ratio must be 0 (off) or a number in (1, 10]")
    return float(dense_ratio)


def _freqs(v, what: str) -> np.ndarray:
    w = np.asarray(v if v is not None else [], dtype=float)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise HydroqftError(f"{what} must be a list of frequencies > 0 (rad/s)")
    return np.unique(w)


def _median_member(tfs: list[TransferFunction], omega: np.ndarray) -> int:
    """Index of the plant closest (log magnitude and phase) to the family's median response."""
    r = np.array([t.freqresp(omega) for t in tfs])
    feat = np.concatenate([20.0 * np.log10(np.abs(r)), np.unwrap(np.angle(r), axis=1)
                           * (20.0 / np.pi)], axis=1)
    return int(np.argmin(np.sum((feat - np.median(feat, axis=0)) ** 2, axis=1)))


def __getattr__(name: str) -> Any:
    if name == "Design":
        warnings.warn("hydroqft.qft.problem.Design is now DesignProblem; the old name goes "
                      "in hydroqft 0.4", DeprecationWarning, stacklevel=2)
        return DesignProblem
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
