"""The LTI-equivalent families of a rig over a box, and the design problems over them:
what ``hydroqft commission`` designs over (and ``reproduce``'s design step shares).

A design file's own family is the thesis rig's (its ``[family]`` table); for another
actuator the plants must be that actuator's.  :func:`design_families` builds, from the
nonlinear model of the given rig over the given box, the model-based route's force and
position families (the inverse model, Ch. 4.2 / 5), their disturbance families, the
experimental route's (closed-loop runs on the rig with its dead-band and friction,
Golubev's fit) at the box's corners, and the linearized plants (4.18) / free-space
position plants at the contact task's set-points over the box's vertices (at most
:data:`MAX_VERTICES`, else as many Latin-hypercube points): the members the
contact certificate checks (:func:`hydroqft.contact.certificate.rig_family.rig_family`),
so that the loop designed is the loop certified.  Without those, a force loop designed
over force steps of 500-1000 N alone can be unstable at the contact task's near-zero
force, where the valve's flow gain is highest (measured on a 90 kg, 500 Hz test actuator:
spectral radius 1.016 at k_e = 214 kN/m).  :func:`problem_over` puts a design file's
specs over them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydroqft._display import html_table

__all__ = ["CONTACT_SCENARIO", "FAMILY_KINDS", "MAX_VERTICES", "LinearizedFamily",
           "design_families", "problem_over", "spread_members"]

#: per mode: (model family, experimental family, disturbance family, linearized members)
FAMILY_KINDS = {"force": ("force", "force-experiment", "force-disturbance",
                          "force-linearized"),
                "position": ("position", "position-experiment", "position-disturbance",
                             "position-linearized")}
#: the contact scenario whose set-points the linearized members are taken at
CONTACT_SCENARIO = "table6.1"
#: the linearized members are taken at the box's vertices when it has at most this many
#: (6 symbols), else at this many Latin-hypercube points (a 10-symbol box has 1024)
MAX_VERTICES = 64


@dataclass(frozen=True, repr=False)
class LinearizedFamily:
    """The linearized members of one mode (:func:`design_families`).

    Attributes
    ----------
    kind : str
        ``"force-linearized"`` or ``"position-linearized"``.
    transfer_functions : tuple of TransferFunction
        The plants.
    labels : tuple of str
        Each member's parameter and operating point.
    """

    kind: str
    transfer_functions: tuple = field(repr=False)
    labels: tuple[str, ...] = field(repr=False)

    def __repr__(self) -> str:
        return f"LinearizedFamily({self.kind!r}, {len(self.transfer_functions)} plants)"

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self) -> Any:
        """One row per member.

        Returns
        -------
        pandas.DataFrame
            ``label`` (its parameter and operating point), ``order`` (poles) and
            ``transfer_function`` (its text).
        """
        import pandas as pd

        return pd.DataFrame({"label": list(self.labels),
                             "order": [len(tf.poles()) for tf in self.transfer_functions],
                             "transfer_function": [str(tf) for tf in self.transfer_functions]})

    def plot(self, ax: Any = None, *, omega: Any = None) -> Any:
        """Bode plot of every member, via :func:`hydroqft.plotting.ident.plot_family_bode`.

        Parameters
        ----------
        ax : (matplotlib.axes.Axes, matplotlib.axes.Axes), optional
            Magnitude and phase axes to draw into (default: a new figure).
        omega : array_like, rad/s, optional
            Frequencies (default: 300 from 0.01 to 1000 rad/s).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.ident import plot_family_bode

        w = np.logspace(-2, 3, 300) if omega is None else np.asarray(omega, dtype=float)
        h = np.array([tf.freqresp(w) for tf in self.transfer_functions])
        return plot_family_bode(w, h, f"{self.kind} family", ax=ax)


def spread_members(fam: Any, n: int = 4) -> list:
    """Up to ``n`` family members spanning its ranges (extremes of each coefficient).

    Parameters
    ----------
    fam : FamilyResult
        A fitted family (``alphas`` one row per member).
    n : int
        Most members returned.

    Returns
    -------
    list of TransferFunction
    """
    a = fam.alphas
    idx: list[int] = []
    for j in range(a.shape[1]):
        for k in (int(np.argmin(a[:, j])), int(np.argmax(a[:, j]))):
            if k not in idx:
                idx.append(k)
    tfs = fam.transfer_functions
    return [tfs[i] for i in idx[:n]]


def design_families(mode: str, params: Any, box: Any, *, samples: int = 25,
                    outputs: int = 4, seed: int = 0,
                    certificate_points: tuple[str, int | None] | None = None,
                    note: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The families of ``mode`` for ``params`` over ``box``.

    Parameters
    ----------
    mode : {"force", "position"}
        The loop.
    params : ActuatorParameters
        The rig (a calibrated one, for commissioning).
    box : UncertaintyBox
        The box the model-based route samples and whose corners the experimental route
        runs at (:func:`hydroqft.ident.experiment.experiment_conditions`).
    samples, outputs : int
        Parameter sets per model-based family and acceptable outputs per set.
    seed : int
        Seed of the draws.
    certificate_points : (str, int or None), optional
        The contact certificate's sampler of the box (``("lhs", 8)``, as
        :func:`~hydroqft.contact.certificate.report.certify_contact`'s ``box_method``,
        ``box_n``): its points join the vertices in the linearized members, so that every
        member the certificate checks was designed for.
    note : callable, optional
        Called with one line per family built.

    Returns
    -------
    dict
        ``{kind: FamilyResult}`` for the kinds of :data:`FAMILY_KINDS` that could be
        built (a :class:`LinearizedFamily` for the linearized members); an experimental
        route with no usable condition is left out (and noted).
    """
    from hydroqft.contact.certificate.rig_family import rig_family
    from hydroqft.errors import HydroqftError
    from hydroqft.ident.equivalent import model_based_family
    from hydroqft.ident.experiment import experiment_conditions, experimental_family
    from hydroqft.sim.scenario import load_scenario

    say = note or (lambda _line: None)
    model, experiment, disturbance, linear = FAMILY_KINDS[mode]
    out: dict[str, Any] = {}
    for kind in (model, disturbance):
        out[kind] = model_based_family(kind, samples=samples, outputs_per_sample=outputs,
                                       seed=seed, params=params, box=box)
        say(f"{kind}: {len(out[kind].transfer_functions)} plants")
    try:
        fam = experimental_family(experiment_conditions(mode, box, params), seed=seed,
                                  params=params, kind=mode)
    except HydroqftError as exc:
        say(f"{experiment}: left out ({exc})")
    else:
        if fam.transfer_functions:
            out[experiment] = fam
            say(f"{experiment}: {len(fam.transfer_functions)} plants")
        else:
            say(f"{experiment}: left out (no condition gave a usable fit)")
    sc = load_scenario(CONTACT_SCENARIO, base=params)
    n_phys = len(box.physical_symbols())
    samplers = [("vertices", None) if 2 ** n_phys <= MAX_VERTICES else ("lhs", MAX_VERTICES)]
    if certificate_points is not None and tuple(certificate_points) not in samplers:
        samplers.append(tuple(certificate_points))
    plants: dict[tuple, Any] = {}
    for method, n in samplers:
        for m in rig_family(sc, params, box=box, box_method=method, box_n=n).members(mode):
            key = (tuple(np.asarray(m.plant.num_coeffs, float)),
                   tuple(np.asarray(m.plant.den_coeffs, float)))
            plants.setdefault(key, m)
    members = list(plants.values())
    out[linear] = LinearizedFamily(linear, tuple(m.plant for m in members),
                                   tuple(m.label() for m in members))
    where = " and ".join("the box's vertices" if m == "vertices" else f"{n} {m} points"
                         for m, n in samplers)
    say(f"{linear}: {len(members)} plants ({CONTACT_SCENARIO}'s set-points at {where})")
    return out


def problem_over(problem: Any, mode: str, families: Mapping[str, Any],
                 name: str | None = None, *, linearized: bool = False) -> Any:
    """``problem``'s specs over the families of :func:`design_families`: the model and
    experimental plants (with ``linearized``, the linearized members too), and the
    disturbance family's spread members (the file's own disturbance plants when there is
    no such family).

    Parameters
    ----------
    problem : DesignProblem
        The design file, loaded at the rig's rate.
    mode : {"force", "position"}
        The loop.
    families : mapping
        ``{kind: FamilyResult}``.
    name : str, optional
        The new problem's name (default ``<problem>@rig-family``).
    linearized : bool
        Put the linearized members in the family too (they are tracking plants then as
        well, which can make a position design over free-space members at the null
        needlessly slow; :func:`~hydroqft.studies.commission.commission` instead pins
        them in the rig loop only when a design needs them).

    Returns
    -------
    DesignProblem
    """
    from hydroqft.qft.design import with_family

    model, experiment, disturbance, linear = FAMILY_KINDS[mode]
    plants = list(families[model].transfer_functions)
    for kind in (experiment, linear) if linearized else (experiment,):
        if kind in families:
            plants += families[kind].transfer_functions
    dist = families.get(disturbance)
    return with_family(problem, plants,
                       disturbance=None if dist is None else spread_members(dist),
                       name=name or f"{problem.name}@rig-family")
