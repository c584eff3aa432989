"""The single-weight QFT specifications: ``|f(L)| <= W`` for one closed-loop function.

Robust stability and sensor noise (the complementary sensitivity), sensitivity,
input disturbance and control effort (eqs. 3.2, 3.4, 3.5): each a
:class:`~hydroqft.qft.specs.protocol.QuadraticSpec` with one weight field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.specs.protocol import (
    BoundGrid,
    LoopResponse,
    QuadraticSpec,
    ShapingCheck,
    Spec,
)
from hydroqft.qft.specs.weights import check_weight, is_aligned, weight_at

__all__ = ["ControlEffort", "InputDisturbance", "RobustStability", "SensorNoise",
           "Sensitivity"]


@dataclass(frozen=True)
class _SingleWeight(QuadraticSpec):
    """A :class:`QuadraticSpec` with one weight field, named by ``weight_field``."""

    weight_field: ClassVar[str] = "W"

    def __post_init__(self):
        super().__post_init__()
        name = f"{type(self).__name__}.{self.weight_field}"
        object.__setattr__(self, self.weight_field,
                           check_weight(getattr(self, self.weight_field), name))

    def weight(self, omega, select=None) -> np.ndarray:
        return weight_at(getattr(self, self.weight_field), np.asarray(omega, dtype=float),
                          select, self.kind)

    @property
    def frequency_aligned(self) -> bool:
        return is_aligned(getattr(self, self.weight_field))

    def tightened(self) -> Spec:
        """The spec with its weight lowered by :attr:`required_margin_db`.

        Returns
        -------
        Spec
            ``|f| <= W 10^(-margin/20)`` (same range, required margin 0).
        """
        if self.required_margin_db == 0.0:
            return self
        k = 10.0 ** (-self.required_margin_db / 20.0)
        w = getattr(self, self.weight_field)
        w = (TransferFunction(w.num_coeffs * k, w.den_coeffs) if isinstance(w, TransferFunction)
             else w * k)
        return dataclasses.replace(self, **{self.weight_field: w}, required_margin_db=0.0)


class _Complementary(_SingleWeight):
    """``|L/(1+L)| <= W``: the complementary sensitivity under one weight."""

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return loop.loop * loop.sensitivity

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        return loop.loop_db + loop.sensitivity_db

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        r = grid.ratio
        w2 = w * w
        return (w2 - 1.0) * r * r, 2.0 * w2 * r, np.broadcast_to(w2, r.shape)


# --------------------------------------------------------------------------- the specs
@dataclass(frozen=True)
class RobustStability(_Complementary):
    """``|L/(1+L)| <= M`` for every plant (eq. 3.2); gain margin ``>= 1 + 1/M``.

    Parameters
    ----------
    M : float, array_like or TransferFunction
        Bound on ``|T|`` (linear, not dB; > 0): a number, one value per design
        frequency, or a transfer function whose magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    M: object = 1.2
    kind = "stability"
    weight_field = "M"


@dataclass(frozen=True)
class SensorNoise(_Complementary):
    """``|L/(1+L)| <= W`` (complementary sensitivity with a frequency weight).

    Parameters
    ----------
    W : float, array_like or TransferFunction
        Bound on ``|T|`` (linear, not dB; > 0): a number, one value per design
        frequency, or a transfer function whose magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    W: object = 1.0
    kind = "sensor_noise"


@dataclass(frozen=True)
class Sensitivity(_SingleWeight):
    """``|1/(1+L)| <= M`` (eq. 3.5, disturbance at the plant output).

    Parameters
    ----------
    M : float, array_like or TransferFunction
        Bound on ``|S|`` (linear, not dB; > 0): a number, one value per design
        frequency, or a transfer function whose magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    M: object = 2.0
    kind = "sensitivity"
    weight_field = "M"

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return loop.sensitivity

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        return loop.sensitivity_db

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        r = grid.ratio
        return r * r, 2.0 * r, np.broadcast_to(1.0 - 1.0 / (w * w), r.shape)


@dataclass(frozen=True)
class InputDisturbance(_SingleWeight):
    """``|P2/(1+L)| <= W`` (eq. 3.4).

    Parameters
    ----------
    W : float, array_like or TransferFunction
        Bound on ``|P2 S|`` in the unit of ``P2`` (e.g. N/N or m/N for a force
        disturbance; > 0): a number, one value per design frequency, or a
        transfer function whose magnitude is used.
    disturbance_plant : TransferFunction, PlantFamily or None
        ``None`` (``P2 = P`` plant by plant), one :class:`TransferFunction` for
        all plants, or a :class:`~hydroqft.qft.templates.PlantFamily` with one
        ``P2`` per plant.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    W: object = 1.0
    disturbance_plant: object = None
    kind = "input_disturbance"

    def disturbance_response(self, omega: np.ndarray, plants: np.ndarray) -> np.ndarray:
        """The disturbance path ``P2_k(j omega)`` next to the plants.

        Parameters
        ----------
        omega : numpy.ndarray, rad/s
            ``(n,)`` frequencies.
        plants : numpy.ndarray, complex
            ``(n, n_plants)`` ``P_k(j omega)`` (returned as is when ``P2 = P``).

        Returns
        -------
        numpy.ndarray, complex
            ``(n, n_plants)`` ``P2_k(j omega)``.

        Raises
        ------
        HydroqftError
            When a disturbance family has another number of plants than ``plants``.
        """
        from hydroqft.qft.templates import PlantFamily

        d = self.disturbance_plant
        if d is None:
            return plants
        if isinstance(d, TransferFunction):
            return d.freqresp(omega)[:, None] * np.ones(plants.shape[1])
        if isinstance(d, PlantFamily):
            if len(d) != plants.shape[1]:
                raise HydroqftError(f"disturbance_plant has {len(d)} plants, the family has "
                                    f"{plants.shape[1]}; give one P2 per plant")
            return d.templates(omega)
        raise HydroqftError("disturbance_plant must be None, a TransferFunction or a "
                            "PlantFamily")

    def disturbance_plants(self):
        return self.disturbance_plant

    def with_disturbance_plants(self, p2) -> InputDisturbance:
        if self.disturbance_plant is None:
            return self
        return dataclasses.replace(self, disturbance_plant=p2)

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return self.disturbance_response(loop.omega, loop.plants) * loop.sensitivity

    def shaping_check(self, omega, plants, prefilter=None) -> ShapingCheck:
        wdb = 20.0 * np.log10(self.weight(omega))
        p2db = 20.0 * np.log10(np.abs(self.disturbance_response(omega, plants)))

        def check(loop: LoopResponse) -> np.ndarray:
            return wdb - (p2db + loop.sensitivity_db).max(axis=1)

        return check

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        p2 = np.abs(self.disturbance_response(grid.omega, grid.plants))
        if not np.all(np.isfinite(p2)):
            raise HydroqftError("disturbance plant P2 is infinite/NaN at a design frequency")
        r = grid.ratio
        return r * r, 2.0 * r, 1.0 - (p2 / w) ** 2


@dataclass(frozen=True)
class ControlEffort(_SingleWeight):
    """``|G/(1+L)| <= W`` with ``G = L0/P0``.

    Parameters
    ----------
    W : float, array_like or TransferFunction
        Bound on ``|G S|`` in the unit of the controller (e.g. V/m; > 0): a
        number, one value per design frequency, or a transfer function whose
        magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    W: object = 1.0
    kind = "control_effort"

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return loop.controller[:, None] * loop.sensitivity

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        return loop.sensitivity_db + 20.0 * np.log10(np.abs(loop.controller))[:, None]

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        w2 = w * w
        r = grid.ratio
        return (w2 * r * r - 1.0 / (grid.nominal_magnitude[:, None] ** 2), 2.0 * w2 * r,
                np.broadcast_to(w2, r.shape))
