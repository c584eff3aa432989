"""Closed-loop poles of the contact task's two linear loops (Chapter 6).

The switching controller (6.1)-(6.2) runs two linear sampled-data loops, position
control in free space and force control in contact, and switches between them at
the force threshold ``f_sw``.

* :func:`mode_poles` / :func:`contact_mode_poles`: the closed-loop poles of each
  mode's linear loop over a plant family, sampled exactly as the virtual rig runs
  it (controller by Tustin at the rig's ``sample_rate``, as :mod:`hydroqft.sim.closed_loop` does;
  plant by zero-order hold, since the valve input is held for one period and the
  control is applied at the sample instant with no computation delay). Each plant
  gives the characteristic polynomial of ``1 + G_d(z) P_d(z)``.

Every result is a frozen dataclass with ``to_json()`` giving JSON-ready dicts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import tf2ss

from hydroqft._deprecated import renamed_attribute, renamed_keywords
from hydroqft.errors import HydroqftError
from hydroqft.lti import (
    TransferFunction,
    discretize,
    implementation,
    tustin_matrices,
    zoh_matrices,
)

__all__ = [
    "ContactModePoles",
    "ModePoles",
    "PlantPoles",
    "closed_loop_matrix",
    "closed_loop_polynomial",
    "contact_mode_poles",
    "mode_poles",
    "thesis_mode_poles",
]


# --------------------------------------------------------------------------- poles
@dataclass(frozen=True)
class PlantPoles:
    """Closed-loop poles of one plant's sampled loop.

    ``spectral_radius`` is max |z|; ``damping`` and ``frequency`` (rad/s) are those
    of the equivalent continuous pole ``s = ln(z) fs`` of the least damped pole.

    Parameters
    ----------
    index : int
        Index of the plant in its family.
    poles : tuple of complex
        Closed-loop poles in the z-plane (dimensionless).
    spectral_radius : float
        Largest ``|z|`` (< 1: stable).
    damping : float
        Damping ratio of the least damped pole (dimensionless).
    frequency : float, rad/s
        Natural frequency of the least damped pole.
    """

    index: int
    poles: tuple[complex, ...]
    spectral_radius: float
    damping: float
    frequency: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def to_json(self) -> dict[str, Any]:
        """The poles as JSON-ready data.

        Returns
        -------
        dict
            ``{index, spectral_radius, stable, damping, frequency (rad/s), poles}``,
            each pole as ``[real, imag]``.
        """
        return {"index": self.index, "spectral_radius": self.spectral_radius,
                "stable": self.stable, "damping": self.damping, "frequency": self.frequency,
                "poles": [[float(p.real), float(p.imag)] for p in self.poles]}


@dataclass(frozen=True)
class ModePoles:
    """Closed-loop poles of one mode's sampled loop over a plant family.

    Parameters
    ----------
    sample_rate : float, Hz
        Sample rate of the loop.
    plants : tuple of PlantPoles
        One entry per plant, in family order.
    """

    sample_rate: float
    plants: tuple[PlantPoles, ...]


    fs = renamed_attribute("sample_rate", "fs")
    @property
    def spectral_radii(self) -> np.ndarray:
        return np.array([p.spectral_radius for p in self.plants])

    @property
    def worst(self) -> PlantPoles:
        """The plant with the largest spectral radius."""
        return self.plants[int(np.argmax(self.spectral_radii))]

    @property
    def max_spectral_radius(self) -> float:
        return self.worst.spectral_radius

    @property
    def all_stable(self) -> bool:
        return bool(np.all(self.spectral_radii < 1.0))

    @property
    def least_damped(self) -> PlantPoles:
        """The plant whose least damped closed-loop pole has the smallest damping."""
        return min(self.plants, key=lambda p: p.damping)

    def to_json(self, *, per_plant: bool = False) -> dict[str, Any]:
        """The mode's poles as JSON-ready data.

        Parameters
        ----------
        per_plant : bool
            Also list every plant's :meth:`PlantPoles.to_json` under ``plants``.

        Returns
        -------
        dict
            ``{fs (Hz), n_plants, all_stable, max_spectral_radius, worst_plant,
            min_spectral_radius, least_damped: {plant, damping, frequency (rad/s)},
            spectral_radii}`` (and ``plants``).
        """
        ld = self.least_damped
        out: dict[str, Any] = {
            "sample_rate_hz": self.sample_rate, "n_plants": len(self.plants),
            "all_stable": self.all_stable,
            "max_spectral_radius": self.max_spectral_radius, "worst_plant": self.worst.index,
            "min_spectral_radius": float(np.min(self.spectral_radii)),
            "least_damped": {"plant": ld.index, "damping": ld.damping,
                             "frequency": ld.frequency},
            "spectral_radii": [float(r) for r in self.spectral_radii],
        }
        if per_plant:
            out["plants"] = [p.to_json() for p in self.plants]
        return out


@dataclass(frozen=True)
class ContactModePoles:
    """Both modes of the contact task: position (free space) and force (contact).

    Parameters
    ----------
    position : ModePoles
        The position loop over the position design family.
    force : ModePoles
        The force loop over the force design family.
    """

    position: ModePoles
    force: ModePoles

    @property
    def all_stable(self) -> bool:
        return self.position.all_stable and self.force.all_stable

    def to_json(self, *, per_plant: bool = False) -> dict[str, Any]:
        """Both modes as JSON-ready data.

        Parameters
        ----------
        per_plant : bool
            Also list every plant's poles.

        Returns
        -------
        dict
            ``{position, force, all_stable}`` with :meth:`ModePoles.to_json` of each mode.
        """
        return {"position": self.position.to_json(per_plant=per_plant),
                "force": self.force.to_json(per_plant=per_plant),
                "all_stable": self.all_stable}


def _plant_list(plants: Any) -> list[TransferFunction]:
    if isinstance(plants, TransferFunction):
        plants = [plants]
    elif not isinstance(plants, Sequence):
        tfs = getattr(plants, "transfer_functions", None)   # PlantFamily, FamilyResult
        if tfs is None:
            if hasattr(plants, "templates"):
                raise HydroqftError("the plant family holds frequency data only; closed-loop "
                                    "poles need transfer functions")
            raise HydroqftError(f"plants must be TransferFunctions or a PlantFamily, got "
                                f"{type(plants).__name__}")
        plants = tfs
    plants = list(plants)
    if not plants:
        raise HydroqftError("plant family is empty; give at least one plant")
    for k, tf in enumerate(plants):
        if isinstance(tf, tuple) and len(tf) == 2:       # (num, den), descending powers
            try:
                tf = plants[k] = TransferFunction(*tf)
            except (TypeError, ValueError) as exc:
                raise HydroqftError(f"plant {k}: {exc}") from None
        if not isinstance(tf, TransferFunction):
            raise HydroqftError(f"plant {k} is a {type(tf).__name__}, not a TransferFunction")
        _check_tf(tf, f"plant {k}")
    return plants


def _check_tf(tf: TransferFunction, what: str) -> None:
    if not isinstance(tf, TransferFunction):
        raise HydroqftError(f"{what} is a {type(tf).__name__}, not a TransferFunction")
    if not (np.all(np.isfinite(tf.num_coeffs)) and np.all(np.isfinite(tf.den_coeffs))):
        raise HydroqftError(f"{what} has non-finite coefficients")
    if not tf.is_proper:
        raise HydroqftError(f"{what} is not proper; it cannot be sampled")


def _check_fs(fs: float) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise HydroqftError(f"sample_rate = {fs!r} must be a positive number (Hz)") from None
    if not (math.isfinite(fs) and fs > 0):
        raise HydroqftError(f"sample_rate = {fs} must be a positive, finite sampling rate (Hz)")
    return fs


def _zoh(P: TransferFunction, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH-sampled plant, (num, den) in descending powers of z, equal length."""
    d = discretize(P, fs, method="zoh")
    b, a = np.asarray(d.b, float), np.asarray(d.a, float)   # ascending powers of z^-1
    n = max(b.size, a.size)
    return np.pad(b, (0, n - b.size)), np.pad(a, (0, n - a.size))


@renamed_keywords(fs="sample_rate")
def closed_loop_polynomial(G: TransferFunction, P: TransferFunction,
                           sample_rate: float) -> np.ndarray:
    """Characteristic polynomial of ``1 + G_d P_d`` in descending powers of z.

    ``A_G A_P + B_G B_P`` with G Tustin-sampled (:func:`hydroqft.lti.implementation`, the
    simulator's coefficients) and P ZOH-sampled at ``sample_rate`` Hz.

    Its roots are the closed-loop poles; :func:`mode_poles` computes the same poles
    as eigenvalues of a state-space realization, which stays accurate at high
    sampling rates where the roots of this polynomial cluster at z = 1 and lose
    precision (about 1e-3 in z at 20 kHz).

    Parameters
    ----------
    G : TransferFunction
        Continuous controller (e.g. V/m or V/N).
    P : TransferFunction
        Continuous plant (e.g. m/V or N/V), proper.
    sample_rate : float, Hz
        Sampling rate.

    Returns
    -------
    numpy.ndarray
        Coefficients in descending powers of z.
    """
    fs = sample_rate
    d = implementation(G, fs)
    bg, ag = np.asarray(d.b, float), np.asarray(d.a, float)   # z^-n..: same as z^n desc.
    bp, ap = _zoh(P, fs)
    return np.polyadd(np.polymul(ag, ap), np.polymul(bg, bp))


def _ss(tf: TransferFunction) -> tuple[np.ndarray, ...]:
    A, B, C, D = tf2ss(np.asarray(tf.num_coeffs, float), np.asarray(tf.den_coeffs, float))
    return (np.atleast_2d(A), np.atleast_2d(B).reshape(-1, 1), np.atleast_2d(C).reshape(1, -1),
            float(np.squeeze(D)))


@renamed_keywords(fs="sample_rate")
def closed_loop_matrix(G: TransferFunction, P: TransferFunction,
                       sample_rate: float) -> np.ndarray:
    """State matrix of the sampled loop ``u = G_d (r - y)``, ``y = P_d u``.

    G by Tustin (:func:`hydroqft.lti.tustin_matrices`, the bilinear map of its
    state-space realization: the same transfer function as
    :func:`hydroqft.lti.discretize`), P by zero-order hold (matrix
    exponential). Its eigenvalues are the roots of :func:`closed_loop_polynomial`.

    Parameters
    ----------
    G : TransferFunction
        Continuous controller (e.g. V/m or V/N).
    P : TransferFunction
        Continuous plant (e.g. m/V or N/V), proper.
    sample_rate : float, Hz
        Sampling rate.

    Returns
    -------
    numpy.ndarray
        ``(n_G + n_P, n_G + n_P)`` state matrix (controller states first).

    Raises
    ------
    HydroqftError
        When the sampled loop is ill-posed (``1 + G_d(inf) P_d(inf) = 0``).
    """
    T = 1.0 / sample_rate
    Ag, Bg, Cg, Dg = _ss(G)
    Ap, Bp, Cp, Dp = _ss(P)
    n_p = Ap.shape[0]
    Agd, Bgd, Cgd, Dgd = tustin_matrices(Ag, Bg, Cg, Dg, T)
    if n_p:
        Apd, Bpd = zoh_matrices(Ap, Bp, T)
    else:
        Apd, Bpd = Ap, Bp
    den = 1.0 + Dgd * Dp
    if abs(den) < 1e-12:
        raise HydroqftError("the sampled loop is ill-posed (1 + G_d(inf) P_d(inf) = 0)")
    # u = (Cgd xg - Dgd Cp xp) / den ; e = -y = -(Cp xp + Dp u)
    Ku_g, Ku_p = Cgd / den, -Dgd * Cp / den
    Ke_g, Ke_p = -Dp * Ku_g, -(Cp + Dp * Ku_p)
    top = np.hstack([Agd + Bgd @ Ke_g, Bgd @ Ke_p])
    bot = np.hstack([Bpd @ Ku_g, Apd + Bpd @ Ku_p])
    return np.vstack([top, bot])


def _equivalent(z: np.ndarray, fs: float) -> tuple[float, float]:
    """(damping, frequency rad/s) of the least damped pole, via s = ln(z) fs."""
    z = z[np.abs(z) > 1e-300]
    if z.size == 0:
        return 1.0, 0.0
    s = np.log(z.astype(complex)) * fs
    wn = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(wn > 0, -s.real / wn, 1.0)
    i = int(np.argmin(zeta))
    return float(zeta[i]), float(wn[i])


@renamed_keywords(fs="sample_rate")
def mode_poles(G: TransferFunction, F: TransferFunction | None, plants: Any, *,
               sample_rate: float) -> ModePoles:
    """Closed-loop poles of one mode's sampled loop for every plant.

    Parameters
    ----------
    G : TransferFunction
        Continuous controller, Tustin-discretized at ``sample_rate`` (as the simulator
        does).
    F : TransferFunction or None
        The prefilter; outside the loop, so it does not move the closed-loop poles.
        It is only checked (finite, proper), so a (G, F) pair can be passed as is.
    plants : TransferFunction, sequence of them (or of (num, den) pairs), or a PlantFamily
        The plant set, each ZOH-sampled at ``sample_rate``.
    sample_rate : float, Hz
        The rig's loop rate (``ActuatorParameters.sample_rate``).

    Returns
    -------
    ModePoles
        The closed-loop poles of every plant's sampled loop.
    """
    fs = _check_fs(sample_rate)
    _check_tf(G, "controller G")
    if F is not None:
        _check_tf(F, "prefilter F")
    out = []
    for k, P in enumerate(_plant_list(plants)):
        A = closed_loop_matrix(G, P, fs)
        if not np.all(np.isfinite(A)):
            raise HydroqftError(f"plant {k}: the sampled loop has non-finite coefficients")
        z = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
        zeta, wn = _equivalent(z, fs)
        out.append(PlantPoles(k, tuple(complex(p) for p in z),
                              float(np.max(np.abs(z))) if z.size else 0.0, zeta, wn))
    return ModePoles(fs, tuple(out))


def contact_mode_poles(position: tuple[TransferFunction, TransferFunction | None],
                       force: tuple[TransferFunction, TransferFunction | None],
                       position_plants: Any, force_plants: Any, *,
                       sample_rate: float) -> ContactModePoles:
    """:func:`mode_poles` of the position loop and of the force loop.

    Parameters
    ----------
    position : tuple of (TransferFunction, TransferFunction or None)
        ``(G, F)`` of the position loop (G in V/m).
    force : tuple of (TransferFunction, TransferFunction or None)
        ``(G, F)`` of the force loop (G in V/N).
    position_plants : TransferFunction, sequence or PlantFamily
        Plants of the position loop (m/V).
    force_plants : TransferFunction, sequence or PlantFamily
        Plants of the force loop (N/V).
    sample_rate : float, Hz
        The rig's loop rate.

    Returns
    -------
    ContactModePoles
        The poles of both modes.
    """
    return ContactModePoles(mode_poles(*position, position_plants, sample_rate=sample_rate),
                            mode_poles(*force, force_plants, sample_rate=sample_rate))


@renamed_keywords(fs="sample_rate")
def thesis_mode_poles(sample_rate: float | None = None) -> ContactModePoles:
    """:func:`contact_mode_poles` of the thesis pairs.

    (G_5.20, F_5.21) and (G_4.54, F_4.55) over the position (5.9) and force
    (4.46) design families.

    Parameters
    ----------
    sample_rate : float, Hz, optional
        Sampling rate; default the built-in actuator's
        (``ActuatorParameters.default().sample_rate``, 200 Hz): this function has no
        rig of its own.

    Returns
    -------
    ContactModePoles
        The poles of both modes.
    """
    from hydroqft.controllers.library import PAIRS, get
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.qft.design import load_design

    pos = tuple(get(n) for n in PAIRS["position"])
    frc = tuple(get(n) for n in PAIRS["force-nonlinear"])
    return contact_mode_poles(pos, frc, load_design("position").family,
                              load_design("force_nonlinear").family,
                              sample_rate=(ActuatorParameters.default().sample_rate
                                           if sample_rate is None else sample_rate))
