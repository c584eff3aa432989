"""LTI-equivalent plant families (thesis Sec. 4.2.2, 5.1), model-based route.

For every combination of an acceptable output (4.37)-(4.38) / (5.1)-(5.2) and a
parameter set of the uncertainty box (Table 4.2 / 5.1), the inverse model
computes the plant input that produces it (:mod:`hydroqft.plant.inverse`), and
Golubev's method fits ``alpha_1 / ((s + alpha_2)(s + alpha_3))`` to the pair.
The fitted models form the equivalent family used by the QFT design.

Disturbance families (4.47)-(4.53), (5.10)-(5.15): the acceptable disturbance outputs are
inverted with the valve closed (:func:`~hydroqft.plant.inverse.inverse_force_disturbance`,
:func:`~hydroqft.plant.inverse.inverse_position_disturbance`) and Golubev's method fits
the "quadratic" form ``alpha_1 / (s^2 + alpha_2 s + alpha_3)`` from the disturbance force
to the output. The input of the fit is the disturbance force acting in the extension
direction, -f_bar (f_bar, our ``external_force``, opposes extension), so that alpha_1 is
positive as printed in (4.53) (k_e/m_a) and (5.15) (0.1 = 1/m_a).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft._display import fmt, html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.ident import acceptable
from hydroqft.ident.golubev import GolubevEstimator
from hydroqft.lti import TransferFunction
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.params.uncertainty import UncertaintyBox, load_box
from hydroqft.plant.inverse import (
    inverse_force,
    inverse_force_disturbance,
    inverse_position,
    inverse_position_disturbance,
)

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike


#: the thesis's published ranges, for comparison
THESIS_RANGES = {
    "force": {"alpha_1": (1.7e4, 25.9e4), "alpha_2": (-0.0025, 0.048),
              "alpha_3": (17.3, 45.6)},                                   # (4.46)
    "force-experiment": {"alpha_1": (2.1e4, 21.5e4), "alpha_2": (0.01, 0.5),
                         "alpha_3": (15.6, 44.0)},                        # (4.36)
    "position": {"alpha_1": (0.77, 4.1), "alpha_2": (-0.0076, 0.027),
                 "alpha_3": (16.7, 44.3)},                                # (5.9)
    # the thesis has no experimental position family; its model-based (5.9) for comparison
    "position-experiment": {"alpha_1": (0.77, 4.1), "alpha_2": (-0.0076, 0.027),
                            "alpha_3": (16.7, 44.3)},
    # quadratic form alpha_1/(s^2 + alpha_2 s + alpha_3)
    "force-disturbance": {"alpha_1": (3.0e3, 10.0e3), "alpha_2": (30.0, 50.0),
                          "alpha_3": (8.7e3, 27.2e3)},                    # (4.53)
    "position-disturbance": {"alpha_1": (0.1, 0.1), "alpha_2": (30.0, 50.0),
                             "alpha_3": (5.7e3, 17.2e3)},                 # (5.15), 0.1 fixed
}

#: the thesis table a family kind's parameter sets are drawn from when no box is given
DEFAULT_TABLES = {"force": "4.2", "position": "5.1"}

#: the kinds :func:`model_based_family` builds, and the form of each
KINDS = ("force", "position", "force-disturbance", "position-disturbance")
FORMS = {"force": "alpha", "position": "alpha", "force-experiment": "alpha",
         "position-experiment": "alpha",
         "force-disturbance": "quadratic", "position-disturbance": "quadratic"}
FORM_TEXT = {"alpha": "a1/((s+a2)(s+a3))", "quadratic": "a1/(s^2+a2 s+a3)"}


def _tf(form: str, a1: float, a2: float, a3: float) -> TransferFunction:
    if form == "quadratic":
        return TransferFunction([a1], [1.0, a2, a3])
    return TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3]))


@dataclass(frozen=True)
class FamilyResult:
    """An LTI-equivalent plant family: the fitted models with the conditions that produced
    them (what :func:`model_based_family` and :func:`family_from_records` return).

    Attributes
    ----------
    kind : str
        ``"force"``, ``"position"``, ``"force-disturbance"``, ``"position-disturbance"``,
        ``"force-experiment"`` or ``"position-experiment"``.
    alphas : numpy.ndarray, shape (n, 3)
        ``alpha_1, alpha_2, alpha_3`` of every member (units of the kind's transfer
        function: N/V or m/V over s^2 for the alpha form, N/N or m/N for the quadratic).
    fit_percent : numpy.ndarray, shape (n,), %
        Golubev fit quality of every member.
    conditions : list of dict
        Per member, the parameter set and acceptable output (SI units) or the record
        name it was fitted on.
    form : str
        ``"alpha"``: ``alpha_1/((s+alpha_2)(s+alpha_3))``; ``"quadratic"``:
        ``alpha_1/(s^2+alpha_2 s+alpha_3)``.
    examples : tuple of dict
        A few input-output pairs (``t`` in s, ``u``, ``y``) for the plots; not part of
        the family.
    """

    kind: str
    alphas: np.ndarray                    # (n, 3): alpha_1, alpha_2, alpha_3
    fit_percent: np.ndarray               # (n,)
    conditions: list[dict[str, float]] = field(repr=False)
    #: "alpha": alpha_1/((s+alpha_2)(s+alpha_3)); "quadratic": alpha_1/(s^2+alpha_2 s+alpha_3)
    form: str = "alpha"
    #: a few input-output pairs (dicts with t, u, y) for plots; not part of the family
    examples: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.form not in FORM_TEXT:
            raise HydroqftError(f"unknown family form '{self.form}'; use alpha or quadratic")

    @property
    def transfer_functions(self) -> list[TransferFunction]:
        """The members as :class:`~hydroqft.lti.TransferFunction` (one per row of alphas)."""
        return [_tf(self.form, a1, a2, a3) for a1, a2, a3 in self.alphas]

    def ranges(self) -> dict[str, list[float]]:
        """The range of each coefficient over the members.

        Returns
        -------
        dict of str to list of float
            ``{"alpha_1": [min, max], "alpha_2": [...], "alpha_3": [...]}``, in the
            units of :attr:`alphas`.
        """
        return {f"alpha_{i + 1}": [float(self.alphas[:, i].min()),
                                   float(self.alphas[:, i].max())] for i in range(3)}

    def comparison(self) -> list[dict[str, Any]]:
        """Our ranges next to the thesis's (4.36), (4.46), (4.53), (5.9), (5.15).

        Returns
        -------
        list of dict
            One ``{coefficient, hydroqft: [min, max], thesis: [min, max]}`` per
            coefficient.
        """
        thesis = THESIS_RANGES[self.kind]
        return [{"coefficient": k, "hydroqft": v, "thesis": list(thesis[k])}
                for k, v in self.ranges().items()]

    def summary_lines(self) -> list[str]:
        """What ``hydroqft equivalent`` prints: the pair count, the worst fit and each
        coefficient's range beside the thesis's.

        Returns
        -------
        list of str
            One line each (from :meth:`to_json` and :meth:`comparison`).
        """
        payload = self.to_json()
        lines = [f"{self.kind} family: {payload['pairs']} pairs, worst fit "
                 f"{payload['worst_fit_percent']:.1f} %"]
        for row in self.comparison():
            lo, hi = row["hydroqft"]
            tlo, thi = row["thesis"]
            lines.append(f"  {row['coefficient']}: [{lo:.4g}, {hi:.4g}]   thesis "
                         f"[{tlo:.4g}, {thi:.4g}]")
        return lines

    def to_json(self) -> dict[str, Any]:
        """The family's summary as JSON-ready data.

        Returns
        -------
        dict
            ``{kind, form, ranges, pairs, worst_fit_percent (%), thesis_ranges}``: the
            payload of ``hydroqft equivalent --json``, less ``files``.
        """
        return {"kind": self.kind, "form": self.form, "ranges": self.ranges(),
                "pairs": int(len(self.alphas)),
                "worst_fit_percent": float(self.fit_percent.min()),
                "thesis_ranges": {k: list(v) for k, v in THESIS_RANGES[self.kind].items()}}

    def to_pandas(self) -> pd.DataFrame:
        """The members as a table.

        Returns
        -------
        pandas.DataFrame
            One row per member: ``alpha_1``, ``alpha_2``, ``alpha_3``, ``fit_percent``
            (%), then the member's conditions (one column per key, SI units).
        """
        import pandas as pd

        coef = pd.DataFrame({"alpha_1": self.alphas[:, 0], "alpha_2": self.alphas[:, 1],
                             "alpha_3": self.alphas[:, 2], "fit_percent": self.fit_percent})
        cond = pd.DataFrame(list(self.conditions), index=coef.index)
        return pd.concat([coef, cond.drop(columns=[c for c in cond.columns
                                                   if c in coef.columns])], axis=1)

    def frequency_response(self, omega: ArrayLike | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Frequency response of every member.

        Parameters
        ----------
        omega : array_like, rad/s, optional
            Frequencies (default: 400 points from 0.01 to 1e3 rad/s, 1e4 rad/s for the
            disturbance kinds).

        Returns
        -------
        omega : numpy.ndarray, rad/s
        response : numpy.ndarray, complex, shape (n_members, len(omega))
        """
        if omega is None:
            hi = 1e4 if self.kind.endswith("disturbance") else 1e3
            omega = np.logspace(-2, np.log10(hi), 400)
        w = np.asarray(omega, dtype=float)
        return w, np.array([tf.freqresp(w) for tf in self.transfer_functions])

    def plot(self, ax: Any = None, *, omega: ArrayLike | None = None) -> Figure:
        """Bode plot of every member (Figs. 4.12, 4.14, 5.2), via
        :func:`hydroqft.plotting.ident.plot_family_bode`.

        Parameters
        ----------
        ax : (matplotlib.axes.Axes, matplotlib.axes.Axes), optional
            Magnitude and phase axes to draw into (default: a new figure).
        omega : array_like, rad/s, optional
            See :meth:`frequency_response`.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.ident import plot_family_bode

        w, h = self.frequency_response(omega)
        return plot_family_bode(w, h, f"{self.kind} family", ax=ax)

    def __repr__(self) -> str:
        fit = float(np.min(self.fit_percent)) if len(self.fit_percent) else math.nan
        items = [(k, f"[{fmt(lo)}, {fmt(hi)}]") for k, (lo, hi) in self.ranges().items()] \
            if len(self.alphas) else []
        return short_repr(type(self).__name__, f"{self.kind!r}, {len(self.alphas)} members, "
                          f"{self.form} form, worst fit {fmt(fit)} %", items)

    def _repr_html_(self) -> str:
        return html_table(self)


def _coefficients(est: GolubevEstimator, form: str) -> tuple[float, float, float]:
    """(alpha_1, alpha_2, alpha_3) of a fitted estimator in the family's form."""
    if form == "alpha":
        return tuple(float(v) for v in est.alphas_)
    return float(est.num_[0]), float(est.den_[1]), float(est.den_[2])


def _conditions(box: UncertaintyBox, samples: int, seed: int) -> list[dict[str, float]]:
    # the nominal point of the box's physical parameters, then uniform random points
    physical = box.subset(box.physical_symbols())
    rows = [physical.nominal()]
    if samples > 1:
        rows += physical.random(samples - 1, seed).mappings()
    return rows


def default_box(kind: str, params: ActuatorParameters | None = None) -> UncertaintyBox:
    """The box a family of ``kind`` is drawn from when the caller gives none.

    The thesis's table of the kind (Table 4.2 for the force kinds, 5.1 for the position
    kinds, :data:`DEFAULT_TABLES`) *about the rig* ``params``: each physical symbol keeps
    the table's relative range (``k_e`` x[0.429, 1.43], ``p_s`` x[0.5, 1.5], ...) but is
    centred on the rig's own value (:meth:`UncertaintyBox.centred_on`), so that a user's
    actuator is never silently replaced by the thesis's.  A rig whose values are the
    table's nominals (the built-in default rig) gets the table itself, unchanged.

    Parameters
    ----------
    kind : str
        A family kind (``"force"``, ``"position"``, ``"force-disturbance"``, ...).
    params : ActuatorParameters, optional
        The rig (default: the thesis table as it is).

    Returns
    -------
    UncertaintyBox
        The table, or its relative ranges about ``params``.
    """
    table = load_box(DEFAULT_TABLES["force" if kind.startswith("force") else "position"])
    if params is None or not table.overrides(params):
        return table
    return table.centred_on(params, name=f"{table.name} about the rig")


def relative_ranges_text(box: UncertaintyBox) -> str:
    """A box's relative ranges in one line, ``"k_e x[0.429, 1.43], d x[0.75, 1.25], ..."``.

    Parameters
    ----------
    box : UncertaintyBox
        Any box (symbols whose nominal is 0 are left out).

    Returns
    -------
    str
    """
    return ", ".join(f"{s} x[{lo:.3g}, {hi:.3g}]" for s, (lo, hi)
                     in box.relative_ranges().items())


_N_EXAMPLES = 6       # input-output pairs kept for the plots
#: default scale of the thesis's disturbance gains k (4.47), (5.10); see model_based_family
DISTURBANCE_GAIN_SCALE = 0.01


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise HydroqftError(f"unknown family '{kind}'; use one of {', '.join(KINDS)}")


def _check_family_settings(kind: str, samples: int, outputs_per_sample: int,
                           disturbance_gain_scale: float) -> None:
    _check_kind(kind)
    if samples < 1 or outputs_per_sample < 1:
        raise HydroqftError("samples and outputs_per_sample must be >= 1")
    if not (np.isfinite(disturbance_gain_scale) and disturbance_gain_scale > 0):
        raise HydroqftError(f"disturbance_gain_scale = {disturbance_gain_scale} must be a "
                            "positive number")


def _output_ranges(kind: str, disturbance_gain_scale: float
                   ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Ranges of the acceptable output's gain k and its pole a (or damping xi)."""
    k_range, a_range = {
        "force": (acceptable.FORCE_GAIN_RANGE, acceptable.FORCE_POLE_RANGE),
        "position": (acceptable.POSITION_GAIN_RANGE, acceptable.POSITION_POLE_RANGE),
        "force-disturbance": (acceptable.FORCE_DISTURBANCE_GAIN_RANGE,
                              acceptable.FORCE_DISTURBANCE_DAMPING_RANGE),
        "position-disturbance": (acceptable.POSITION_DISTURBANCE_GAIN_RANGE,
                                 acceptable.POSITION_DISTURBANCE_DAMPING_RANGE),
    }[kind]
    if kind.endswith("-disturbance"):
        k_range = (k_range[0] * disturbance_gain_scale, k_range[1] * disturbance_gain_scale)
    return k_range, a_range


def _acceptable_pair(kind: str, pr: ActuatorParameters, k: float, a: float, t: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The acceptable output ``y`` of gain ``k`` and pole (or damping) ``a``, and the input
    ``u`` the inverse model gives for it (the disturbance force for the disturbance kinds)."""
    if kind == "force":
        y, dy, ddy, dddy = acceptable.force_acceptable(k, a, t, order=3)
        u = inverse_force(pr, t, y, dy, ddy, dddy)["u"]
    elif kind == "position":
        y, dy, ddy, dddy = acceptable.position_acceptable(k, a, t, order=3)
        u = inverse_position(pr, t, y, dy, ddy, dddy)["u"]
    elif kind == "force-disturbance":
        y, dy, ddy = acceptable.force_disturbance_acceptable(k, a, t)
        u = -inverse_force_disturbance(pr, y, dy, ddy)
    else:
        y, dy, ddy = acceptable.position_disturbance_acceptable(k, a, t)
        u = -inverse_position_disturbance(pr, y, dy, ddy)
    return y, u


def model_based_family(kind: str = "force", *, samples: int = 50, outputs_per_sample: int = 4,
                       duration: float | None = None, n_points: int | None = None,
                       seed: int = 0, params: ActuatorParameters | None = None,
                       box: UncertaintyBox | None = None,
                       include_deadband: bool = False,
                       disturbance_gain_scale: float = DISTURBANCE_GAIN_SCALE
                       ) -> FamilyResult:
    """Build the family from the model: invert acceptable outputs and fit each.

    ``samples`` parameter sets x ``outputs_per_sample`` acceptable outputs ((k, a) or
    (k, xi) drawn over their ranges), each inverted and fitted.

    As in the thesis, the inverse model has no friction and the environment is a pure
    stiffness (d_e = 0). The thesis's model (2.1)-(2.15) also has no valve dead-band (its
    effect is left to the controller's integrator), so by default it is removed here too;
    ``include_deadband=True`` keeps it, and the fits then degrade markedly: the 0.05 V
    overlap is a large, nonlinear part of the small inputs of a force step (measured with
    8 x 3 pairs: worst fit 60 % with it, 99 % without). The disturbance kinds have the valve
    closed, so the dead-band plays no part there.

    Disturbance gains: the thesis sized k of (4.47) / (5.10) for its rig, whose chambers are
    about 100x more compliant than ours (hydraulic stiffness ~1e5 N/m implied by (5.15) vs
    1.2e7 N/m here, see :mod:`hydroqft.plant.inverse`). Over the thesis's full k range our
    closed chambers would have to swing by hundreds of MPa and the piston stroke makes the
    chamber law strongly nonlinear (at the nominal set, k = 27 gives a fit of -2000 %, k = 5
    97 %, k = 0.1 99.97 %). So k is drawn over the thesis's range times
    ``disturbance_gain_scale`` (default 0.01, the stiffness ratio), which keeps the
    disturbance *forces* comparable to the thesis's; 1.0 gives the thesis's outputs.

    Record: 2 s on 2001 points for force / position; the disturbance outputs settle in
    0.1 s / 0.25 s and our model's hydraulic mode is near 1100 rad/s (lightly damped), so
    those use 0.5 s on 2501 points (0.2 ms; on 20001 points the fitted coefficients change
    by < 0.5 %). ``duration`` / ``n_points`` override either.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`: ``"force"``, ``"position"``, ``"force-disturbance"``,
        ``"position-disturbance"``.
    samples : int
        Parameter sets drawn from the box.
    outputs_per_sample : int
        Acceptable outputs per parameter set.
    duration : float, s, optional
        Length of each record.
    n_points : int, optional
        Samples per record.
    seed : int
        Seed of the draws.
    params : ActuatorParameters, optional
        Base parameters (default: :meth:`ActuatorParameters.default`).
    box : UncertaintyBox, optional
        Uncertainty box; its values override ``params`` for the symbols it holds
        (default: :func:`default_box`, Table 4.2 for force kinds, 5.1 for position,
        centred on ``params``).
    include_deadband : bool
        Keep the valve dead-band in the inverse model.
    disturbance_gain_scale : float
        Scale of the thesis's range of the disturbance gain ``k`` (dimensionless).

    Returns
    -------
    FamilyResult
        The fitted members and their conditions.
    """
    _check_family_settings(kind, samples, outputs_per_sample, disturbance_gain_scale)
    disturbance = kind.endswith("-disturbance")
    if duration is None:
        duration = 0.5 if disturbance else 2.0
    if n_points is None:
        n_points = 2501 if disturbance else 2001
    base = (params or ActuatorParameters.default()).with_overrides(d_e=0.0)
    if not include_deadband:
        base = base.with_overrides(deadband=0.0)
    box = box or default_box(kind, params)
    rng = np.random.default_rng(seed + 1)
    t = np.linspace(0.0, duration, n_points)
    k_range, a_range = _output_ranges(kind, disturbance_gain_scale)
    form = FORMS[kind]
    alphas, fits, conds, examples = [], [], [], []
    # the thesis's fit: every acceptable-output record starts at rest and lasts seconds
    est = GolubevEstimator(0, 2, form="alpha" if form == "alpha" else "rational", window=None)
    for cond in _conditions(box, samples, seed):
        pr = box.apply(base, cond)
        for _ in range(outputs_per_sample):
            k = float(rng.uniform(*k_range))
            a = float(rng.uniform(*a_range))
            y, u = _acceptable_pair(kind, pr, k, a, t)
            if not np.any(y):
                continue            # k = 0: no output, nothing to fit
            try:
                est.fit(t, u, y)
            except HydroqftError:
                continue            # complex poles: not of the thesis's form; skip it
            alphas.append(_coefficients(est, form))
            fits.append(est.fit_percent_)
            conds.append({**cond, "k": k, ("a" if form == "alpha" else "xi"): a})
            if len(examples) < _N_EXAMPLES:
                step = max(1, (n_points - 1) // 1000)
                examples.append({"t": t[::step].copy(), "u": np.asarray(u)[::step].copy(),
                                 "y": np.asarray(y)[::step].copy()})
    if not alphas:
        raise HydroqftError("no input-output pair could be fitted by the thesis's form")
    return FamilyResult(kind, np.array(alphas), np.array(fits), conds, form=form,
                            examples=tuple(examples))


def family_from_records(kind: str, records) -> FamilyResult:
    """Equivalent family from measured input-output records (the "logs" route).

    ``records``: ``(name, t, u, y)`` tuples, one per experiment (for example one
    closed-loop step test per operating condition, as in Sec. 4.2.1: valve voltage ``u``,
    measured force or position ``y``; for the disturbance kinds ``u`` is the disturbance
    force). Each record is fitted on its own by Golubev's method in the kind's form
    (``alpha_1/((s+alpha_2)(s+alpha_3))`` or ``alpha_1/(s^2+alpha_2 s+alpha_3)``); records
    that the form cannot fit (complex poles for the alpha form, or a failed fit) raise,
    naming the record, rather than being dropped silently.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    records : iterable of (str, array_like, array_like, array_like)
        ``(name, t, u, y)``: times in s, input (V, or N for the disturbance kinds)
        and output (N or m).

    Returns
    -------
    FamilyResult
        One fitted member per record.
    """
    _check_kind(kind)
    records = list(records)
    if not records:
        raise HydroqftError("no records given; pass at least one (name, t, u, y) record")
    form = FORMS[kind]
    est = GolubevEstimator(0, 2, form="alpha" if form == "alpha" else "rational")
    alphas, fits, conds, examples = [], [], [], []
    for name, t, u, y in records:
        try:
            est.fit(t, u, y)
        except HydroqftError as exc:
            raise HydroqftError(f"record {name}: {exc}") from None
        alphas.append(_coefficients(est, form))
        fits.append(est.fit_percent_)
        conds.append({"record": str(name)})
        if len(examples) < _N_EXAMPLES:
            examples.append({"t": np.asarray(t, float), "u": np.asarray(u, float),
                             "y": np.asarray(y, float)})
    return FamilyResult(kind, np.array(alphas, dtype=float), np.array(fits, dtype=float),
                            conds, form=form, examples=tuple(examples))
