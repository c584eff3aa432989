"""The plant family the contact certificate covers: the user's rig, linearized.

Each member is the linearized model of Ch. 4/5 at one parameter point of the rig and one
operating point of the scenario:

* force mode: (4.18), ``P(s) = k_sp / (tau s + 1) * (4.16)`` (:func:`hydroqft.plant.
  linearized.force_plant`) at the contact force ``f_d`` of a force set-point
  (:func:`hydroqft.plant.linearized.operating_point`);
* position mode: the free-space limit of the same model (environment detached, so
  (4.14) with ``k_e = m_e = d_e = 0`` and the force read as the piston's motion):
  ``X/U = k_sp / (tau s + 1) * K_s (A_i + A_o) / (s ((C s + K_p)(m_a s + d) +
  A_i^2 + A_o^2))`` at the chamber volumes of a position set-point ``x_d``
  (:func:`position_plant`). Both are fourth order; the valve gains are taken at the
  null (``x_sp = 0``, so ``K_p = 0`` and each plant has an integrator), as in Sec. 4.1.

The parameter points (:func:`rig_family`) are the scenario's runs on the user's rig (the
rig file with the scenario's values on top) and, without a box, the same runs at the
rig's own environment stiffness when the scenario replaces it: the rig the user has and
the rig the scenario runs are both certified. With a box its points (vertices by
default) are applied to every run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft._display import fmt, html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.plant import linearized

if TYPE_CHECKING:
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.params.uncertainty import UncertaintyBox
    from hydroqft.sim.scenario import Scenario

__all__ = ["FamilyMember", "RigFamily", "force_member_plant", "position_plant", "rig_family"]


def _valve(c: dict[str, float]) -> TransferFunction:
    return TransferFunction([c["k_sp"]], [c["tau"], 1.0])


def position_plant(params: ActuatorParameters, position: float) -> TransferFunction:
    """Linearized free-space plant X/U (m/V) at the piston position ``position``.

    Parameters
    ----------
    params : ActuatorParameters
        The rig.
    position : float, m
        Piston position (sets the chamber volumes, hence C of (4.2)).

    Returns
    -------
    TransferFunction, m/V
        ``k_sp/(tau s+1) K_s (A_i+A_o) / (s ((C s+K_p)(m_a s+d) + A_i^2+A_o^2))``; with
        cross-piston leakage C_ip the uncancelled form of :mod:`hydroqft.plant.linearized`.
    """
    op = linearized.operating_point(params.with_overrides(x_star=float(position)), 0.0)
    c = linearized.coefficients(params, op)
    a = np.array([c["C"], c["K_p"]])
    mech = np.array([c["m_a"], c["d"], 0.0])
    a2 = c["A_i"] ** 2 + c["A_o"] ** 2
    flow = c["K_s"] * (c["A_i"] + c["A_o"])
    if c["C_ip"] == 0.0:
        den = np.polyadd(np.polymul(a, mech), [a2, 0.0])
        return _valve(c) * TransferFunction([flow], den)
    cl = c["C_ip"]
    d = np.polymul(a, np.polyadd(a, [2.0 * cl]))
    hyd = np.polyadd(a2 * a, [cl * (c["A_i"] - c["A_o"]) ** 2])
    den = np.polyadd(np.polymul(d, mech), np.polymul([1.0, 0.0], hyd))
    return _valve(c) * TransferFunction(flow * a, den)


def force_member_plant(params: ActuatorParameters, force: float) -> TransferFunction:
    """Linearized contact plant (4.18) F/U (N/V) at the contact force ``force``.

    Parameters
    ----------
    params : ActuatorParameters
        The rig (its k_e, x*).
    force : float, N
        Contact force of the operating point (compression > 0).

    Returns
    -------
    TransferFunction, N/V
        :func:`hydroqft.plant.linearized.force_plant` at that point.
    """
    return linearized.force_plant(params, linearized.operating_point(params, float(force)))


@dataclass(frozen=True, eq=False)
class FamilyMember:
    """One member of a mode's family: a parameter point and an operating point.

    Attributes
    ----------
    mode : str
        ``"position"`` or ``"force"``.
    parameters : dict of str to float, SI
        The symbols that tell the members apart (k_e for force, the box's symbols).
    operating_point : dict of str to float
        ``{"position": x_d (m)}`` or ``{"force": f_d (N)}``.
    run : str
        The scenario run whose rig gave it.
    plant : TransferFunction
        The linearized plant.
    """

    mode: str
    parameters: dict[str, float]
    operating_point: dict[str, float]
    run: str
    plant: TransferFunction

    def to_json(self) -> dict[str, Any]:
        """JSON-ready ``{parameters, operating_point, run}`` (SI)."""
        return {"parameters": dict(self.parameters),
                "operating_point": dict(self.operating_point), "run": self.run}

    def label(self) -> str:
        """One line naming the member, e.g. ``"k_e = 1e+06 N/m, force = 500 N"``."""
        units = {"position": "m", "force": "N"}
        parts = [f"{k} = {v:.6g}" for k, v in self.parameters.items()]
        parts += [f"{k} = {v:.6g} {units[k]}" for k, v in self.operating_point.items()]
        return ", ".join(parts) + f" (run '{self.run}')"


@dataclass(frozen=True, eq=False)
class RigFamily:
    """The two modes' members and where they come from.

    Attributes
    ----------
    position, force : tuple of FamilyMember
        Distinct members (distinct plants), the first the nominal one.
    sample_rate : float, Hz
        The rig's loop rate.
    source : str
        How the parameter points were chosen.
    """

    position: tuple[FamilyMember, ...]
    force: tuple[FamilyMember, ...]
    sample_rate: float
    source: str

    def members(self, mode: str) -> tuple[FamilyMember, ...]:
        return self.position if mode == "position" else self.force

    @property
    def stiffnesses(self) -> list[float]:
        """Sorted distinct k_e of the force members, N/m."""
        return sorted({m.parameters["k_e"] for m in self.force})

    def __repr__(self) -> str:
        return short_repr(type(self).__name__, f"{len(self.position)} position and "
                          f"{len(self.force)} force members at {self.sample_rate:g} Hz",
                          [("source", self.source),
                           ("k_e", "[" + ", ".join(fmt(k) for k in self.stiffnesses) + "] N/m")])

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self) -> Any:
        """One row per member of either mode.

        Returns
        -------
        pandas.DataFrame
            ``mode``, ``run``, ``position`` (m) or ``force`` (N) (the operating point),
            then the member's parameters (one column per symbol, SI; NaN where a mode
            has none, e.g. k_e for position).
        """
        import pandas as pd

        return pd.DataFrame([{"mode": m.mode, "run": m.run, **m.operating_point,
                              **m.parameters} for m in (*self.position, *self.force)])


def _set_points(setup: Any) -> tuple[list[float], list[float]]:
    """(positions m, forces N) of a run's schedule; the switching threshold and the
    initial position when the schedule has none."""
    xs = sorted({float(s.position) for s in setup.schedule
                 if s.position is not None and math.isfinite(s.position)})
    fs = sorted({float(s.force) for s in setup.schedule
                 if s.force is not None and math.isfinite(s.force)})
    return xs or [float(setup.initial_position)], fs or [float(setup.switching.threshold)]


def _points(sc: Scenario, base: ActuatorParameters, box: UncertaintyBox | None,
            method: str, n: int | None) -> tuple[list[tuple[str, Any, dict[str, float]]], str]:
    """(run label, setup, parameter point) triples and a line saying how they were chosen."""
    out = []
    if box is None:
        for label, setup in sc.runs:
            out.append((label, setup, {}))
            if setup.params.environment_stiffness != base.environment_stiffness:
                out.append((label, setup, {"k_e": float(base.environment_stiffness)}))
        return out, ("the scenario's runs on the rig, and at the rig's own k_e "
                     f"({base.environment_stiffness:.6g} N/m)")
    phys = box.physical_symbols()
    if not phys:
        raise HydroqftError(f"box {box.name!r} has no actuator parameters to apply to the "
                            "rig; give a box of rig symbols (k_e, p_s, beta, ...)")
    samples = box.subset(list(phys)).sample(method, n)
    for label, setup in sc.runs:
        for i in range(len(samples)):
            out.append((label, setup, {k: float(v) for k, v in samples[i].items()}))
    return out, f"{len(samples)} {method} points of box {box.name!r} on every run"


def rig_family(sc: Scenario, base: ActuatorParameters, *, box: UncertaintyBox | None = None,
               box_method: str = "vertices", box_n: int | Sequence[int] | None = None
               ) -> RigFamily:
    """Both modes' linearized members over the rig's parameter points and the
    scenario's operating points.

    Parameters
    ----------
    sc : Scenario
        The contact scenario loaded on the rig (``load_scenario(..., base=base)``).
    base : ActuatorParameters
        The user's rig (before the scenario's values).
    box : UncertaintyBox, optional
        Parameter points instead of the rig's own: its physical symbols applied to every
        run's rig.
    box_method : str
        Sampler of the box (``"vertices"``, ``"lhs"``, ``"grid"``, ...).
    box_n : int, optional
        Points of the sampler (none for vertices).

    Returns
    -------
    RigFamily
        Distinct members of each mode, with their parameters and operating points.
    """
    points, source = _points(sc, base, box, box_method, box_n)
    rates = {float(setup.params.sample_rate) for _, setup, _ in points}
    if len(rates) > 1:
        raise HydroqftError(f"the scenario's runs have different loop rates {sorted(rates)} "
                            "Hz; the certificate needs one f_samp")
    keys = ["k_e", *[k for k in (box.physical_symbols() if box is not None else ())
                     if k != "k_e"]]
    members: dict[str, list[FamilyMember]] = {"position": [], "force": []}
    seen: dict[str, set] = {"position": set(), "force": set()}
    for label, setup, values in points:
        p = setup.params.with_overrides(**values) if values else setup.params
        sym = p.to_symbol_dict()
        xs, fs = _set_points(setup)
        for mode, ops in (("position", xs), ("force", fs)):
            for v in ops:
                try:
                    P = position_plant(p, v) if mode == "position" else force_member_plant(p, v)
                except HydroqftError as exc:
                    raise HydroqftError(f"{mode} member at {v:g} (run '{label}'): {exc}") \
                        from None
                key = (tuple(np.asarray(P.num_coeffs, float)),
                       tuple(np.asarray(P.den_coeffs, float)))
                if key in seen[mode]:
                    continue
                seen[mode].add(key)
                names = keys if mode == "force" else keys[1:]   # x/u has no k_e
                members[mode].append(FamilyMember(mode, {k: float(sym[k]) for k in names},
                                                  {mode: float(v)}, label, P))
    return RigFamily(tuple(members["position"]), tuple(members["force"]), rates.pop(),
                     source)
