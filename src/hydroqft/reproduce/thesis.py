"""Every number of Niksefat (2002) that ``hydroqft reproduce`` reproduces, in one table.

Each :class:`ThesisValue`: ``ref`` (equation / figure / table of the thesis), ``quantity``,
the thesis's ``value`` (a number, a ``[low, high]`` range, or a ``("<=", x)`` /
``("~", x)`` statement), ``unit``, ``ours``: how our value is read from the run's typed
step results (:class:`~hydroqft.reproduce.steps.RunSummary`; for the experiments, the
thesis's controllers on the virtual rig) and ``key``: where the same value sits in
``summary.json``; ``designed`` / ``alt_key`` (optional): the same with hydroqft's designed
controllers. A value is ``None`` only when its step, scenario, family or controller was
not computed in the run; a renamed attribute raises.

Each row also says what it compares (``compares``: the thesis's object and ours are the
same kind of thing, e.g. the thesis's claim about its own G/F against our verification of
that same G/F), the unit of a family coefficient (``shown_unit``, for the report; the CSV
keeps ``unit``) and, where our number differs for a known reason, a one-line ``note``
with that reason and the measured size of the difference.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hydroqft.reproduce.steps import RunSummary, ScenarioEntry

__all__ = ["ALPHA_UNITS", "COMPARES", "THESIS_VALUES", "ThesisValue", "compare"]

_R = list  # a [low, high] range

Getter = Callable[["RunSummary"], Any]
Note = Callable[["RunSummary"], "str | None"]

#: units of alpha_1, alpha_2, alpha_3 by family kind: a1/((s + a2)(s + a3)) from valve
#: voltage (V) to force (N) or position (m); a1/(s^2 + a2 s + a3) from disturbance force
#: (N) to force or position
ALPHA_UNITS: dict[str, tuple[str, str, str]] = {
    "force": ("N/(V s^2)", "rad/s", "rad/s"),
    "force-experiment": ("N/(V s^2)", "rad/s", "rad/s"),
    "position": ("m/(V s^2)", "rad/s", "rad/s"),
    "position-experiment": ("m/(V s^2)", "rad/s", "rad/s"),
    "force-disturbance": ("1/s^2", "1/s", "1/s^2"),
    "position-disturbance": ("m/(N s^2)", "1/s", "1/s^2"),
}

#: what each kind of row compares (the report's "compares" column)
COMPARES = {
    "family": "the thesis's range vs ours, same family (same route, same form)",
    "coefficient": "the thesis's designed G/F vs our designed G/F (over our family)",
    "qft": "the thesis's claim for its G/F vs our verification of that G/F over the "
           "thesis's family; last column: our G/F over our family",
    "rig": "the thesis's measurement (or its spec) vs the thesis's G/F on our virtual "
           "rig; last column: our G/F on the rig",
}


@dataclass(frozen=True)
class ThesisValue:
    """One published number of the thesis and how to read ours (see the module doc).

    Attributes
    ----------
    ref : str
        Equation, figure or table of the thesis.
    quantity : str
        What the number is, in words.
    value : object
        The thesis's value: a number, a ``[low, high]`` range, or a ``("<=", x)`` /
        ``("~", x)`` statement, in ``unit``.
    unit : str
        Its unit (``""`` for a family coefficient; see :attr:`shown_unit`).
    key : str
        Where our value sits in ``summary.json`` (dotted path).
    ours : callable
        Reads our value from a :class:`~hydroqft.reproduce.steps.RunSummary` (the
        thesis's controllers on the virtual rig, for the experiments).
    alt_key : str or None
        The dotted path of the same value with hydroqft's designed controllers.
    designed : callable or None
        Reads that value from a run.
    family_range : tuple of str or None
        ``(family kind, coefficient)`` for a family's coefficient range.
    kind : str
        Which kind of comparison (a key of :data:`COMPARES`; default ``"rig"``).
    note : callable or None
        Returns the reason our value differs, with its measured size (``None``: nothing
        to explain).
    """

    ref: str
    quantity: str
    value: Any
    unit: str
    key: str
    ours: Getter
    alt_key: str | None = None
    designed: Getter | None = None
    #: (family kind, coefficient) for a family's coefficient range
    family_range: tuple[str, str] | None = None
    #: which kind of comparison (a key of :data:`COMPARES`)
    kind: str = "rig"
    #: the reason our value differs, with its measured size (None: nothing to explain)
    note: Note | None = None

    @property
    def compares(self) -> str:
        """What this row compares, in words."""
        return COMPARES[self.kind]

    @property
    def shown_unit(self) -> str:
        """The unit of the row in the report and the CSV: ``unit``, a family coefficient's
        unit, ``"true/false"`` for a yes/no statement, ``"count"`` for a count and ``"1"``
        for another dimensionless number."""
        if self.family_range is not None:
            kind, coef = self.family_range
            return ALPHA_UNITS[kind][int(coef[-1]) - 1]
        if self.unit:
            return self.unit
        if isinstance(self.value, bool):
            return "true/false"
        if isinstance(self.value, int):
            return "count"
        return "1"

    def row(self, run: RunSummary) -> dict[str, Any]:
        """The row of ``thesis_vs_hydroqft.csv``: ours next to the thesis's value.

        Parameters
        ----------
        run : RunSummary
            The run's step results.

        Returns
        -------
        dict
            ``{ref, quantity, unit, key, alt_key, thesis, hydroqft, hydroqft_designed,
            compares, why_ours_differs}`` (``alt_key`` only when set; values in ``unit``,
            :attr:`shown_unit`; ``None`` where not computed; ``why_ours_differs`` ``""``
            when there is nothing to explain).
        """
        out: dict[str, Any] = {"ref": self.ref, "quantity": self.quantity,
                               "unit": self.shown_unit, "key": self.key}
        if self.alt_key is not None:
            out["alt_key"] = self.alt_key
        out["thesis"] = list(self.value) if isinstance(self.value, tuple) else self.value
        out["hydroqft"] = self.ours(run)
        out["hydroqft_designed"] = None if self.designed is None else self.designed(run)
        out["compares"] = self.compares
        out["why_ours_differs"] = (self.note(run) if self.note is not None else None) or ""
        return out


# ------------------------------------------------------------------ readers
def _family_range(kind: str, coefficient: str) -> Getter:
    def get(run: RunSummary) -> Any:
        entry = None if run.families is None else run.families.families.get(kind)
        if entry is None or entry.family is None:     # not built, or skipped
            return None
        return entry.family.ranges()[coefficient]
    return get


def _coefficient(mode: str, which: str, name: str) -> Getter:
    def get(run: RunSummary) -> Any:
        if run.qft is None:
            return None
        c = getattr(run.qft.coefficients[mode], which)
        return None if c is None else getattr(c, name)
    return get


def _satisfied(mode: str, variant: str) -> Getter:
    """Whether the ``variant`` report of ``mode`` (e.g. ``thesis_on_thesis_family``)
    satisfies every spec."""
    def get(run: RunSummary) -> Any:
        if run.qft is None:
            return None
        report = getattr(run.qft.designs[mode], variant)
        return None if report is None else report.satisfied
    return get


def _worst_violation(mode: str) -> Note:
    """The thesis's G/F over the thesis's family: the specs it misses and by how much."""
    def note(run: RunSummary) -> str | None:
        if run.qft is None:
            return None
        specs = run.qft.designs[mode].thesis_on_thesis_family.to_json()["specs"]
        bad = [s for s in specs if not s["satisfied"] and s.get("worst_margin_db") is not None]
        if not bad:
            return None
        w = min(bad, key=lambda s: s["worst_margin_db"])
        return (f"our verification on a dense frequency grid: the thesis's G/F misses "
                f"{len(bad)} of {len(specs)} specs over its own family, worst {w['name']} "
                f"{w['worst_margin_db']:+.1f} dB at {w['worst_frequency']:.3g} rad/s "
                "(the thesis checks its design frequencies only; docs/qft.md)")
    return note


def _disturbance_alpha3(kind: str, thesis: tuple[float, float]) -> Note:
    def note(run: RunSummary) -> str | None:
        entry = None if run.families is None else run.families.families.get(kind)
        if entry is None or entry.family is None:
            return None
        lo, hi = entry.family.ranges()["alpha_3"]
        ratios = sorted((lo / thesis[0], hi / thesis[1]))
        return (f"ours {ratios[0]:.0f}x-{ratios[1]:.0f}x the thesis's (its low and high "
                "ends): alpha_3 is the oil-column stiffness over the mass; our physically sized "
                "chamber volumes give a hydraulic mode near 1100 rad/s, the thesis's soft "
                "Table 4.1 oil column about 110 rad/s (docs/identification.md)")
    return note


def _peak_velocity_note(run: RunSummary) -> str | None:
    """Fig. 5.8: the prefiltered 30 mm set-point's own peak velocity against the rig's."""
    from hydroqft.controllers.library import PAIRS, get

    m = _metric("scenarios", "fig5.7", "thesis", "peak_velocity")(run)
    if m is None:
        return None
    t = np.linspace(0.0, 2.0, 4001)
    ref = 0.03 * get(PAIRS["position"][1]).step(t)
    v_ref = float(np.max(np.abs(np.gradient(ref, t))))
    return (f"ours {100 * (m / 0.075 - 1):+.0f} % of the thesis's: the prefiltered 30 mm "
            f"set-point F (5.21) itself peaks at {v_ref:.3g} m/s (the thesis's piston stays "
            f"near it); the virtual piston leads it early in the step, where the loop error "
            "is largest (our rig model's valve and friction; the cause is not isolated)")


def _first_run(step: str, scenario: str, variant: str) -> Callable[[RunSummary], Any]:
    """The headline metrics of a scenario's first run (None when it did not run)."""
    def get(run: RunSummary) -> Any:
        st = getattr(run, step)
        entry: ScenarioEntry | None = None if st is None else st.scenarios.get(scenario)
        if entry is None:
            return None
        return entry.thesis if variant == "thesis" else entry.ours
    return get


def _metric(step: str, scenario: str, variant: str, metric: str) -> Getter:
    first = _first_run(step, scenario, variant)

    def get(run: RunSummary) -> Any:
        m = first(run)
        return None if m is None else m[metric]
    return get


def _step_final(scenario: str, variant: str, index: int) -> Getter:
    first = _first_run("contact", scenario, variant)

    def get(run: RunSummary) -> Any:
        m = first(run)
        steps = [] if m is None else m.get("steps", [])    # absent: no set-point steps
        return steps[index].get("final_value") if index < len(steps) else None
    return get


def _contact(name: str) -> Getter:
    return lambda run: None if run.contact is None else getattr(run.contact, name)


def _scenario_row(ref: str, quantity: str, value: Any, unit: str, scenario: str,
                  metric: str) -> ThesisValue:
    return ThesisValue(ref, quantity, value, unit,
                       f"scenarios.{scenario}.thesis.{metric}",
                       _metric("scenarios", scenario, "thesis", metric),
                       alt_key=f"scenarios.{scenario}.ours.{metric}",
                       designed=_metric("scenarios", scenario, "ours", metric))


def _family_rows(ref: str, what: str, kind: str, values) -> list[ThesisValue]:
    thesis = dict(values).get("alpha_3")
    return [ThesisValue(ref, f"{what} {c}", v, "", f"families.{kind}.ranges.{c}",
                        _family_range(kind, c), family_range=(kind, c), kind="family",
                        note=_disturbance_alpha3(kind, thesis)
                        if c == "alpha_3" and kind.endswith("-disturbance") else None)
            for c, v in values]


def _coef_row(ref: str, quantity: str, value: Any, unit: str, mode: str, which: str,
              name: str) -> ThesisValue:
    return ThesisValue(ref, quantity, value, unit, f"coefficients.{mode}.{which}.{name}",
                       _coefficient(mode, which, name), kind="coefficient")


def _t61_row(ref: str, quantity: str, value: float, unit: str, index: int) -> ThesisValue:
    return ThesisValue(ref, quantity, value, unit,
                       f"contact.table6.1.thesis.steps.{index}.final_value",
                       _step_final("table6.1", "thesis", index),
                       alt_key=f"contact.table6.1.ours.steps.{index}.final_value",
                       designed=_step_final("table6.1", "ours", index))


THESIS_VALUES: list[ThesisValue] = [
    # ---- equivalent models
    *_family_rows("(4.36)", "force family (experimental)", "force-experiment",
                  (("alpha_1", _R((2.1e4, 21.5e4))), ("alpha_2", _R((0.01, 0.5))),
                   ("alpha_3", _R((15.6, 44.0))))),
    *_family_rows("(4.46)", "force family (model-based)", "force",
                  (("alpha_1", _R((1.7e4, 25.9e4))), ("alpha_2", _R((-0.0025, 0.048))),
                   ("alpha_3", _R((17.3, 45.6))))),
    *_family_rows("(4.53)", "force disturbance family", "force-disturbance",
                  (("alpha_1", _R((3e3, 10e3))), ("alpha_2", _R((30.0, 50.0))),
                   ("alpha_3", _R((8.7e3, 27.2e3))))),
    *_family_rows("(5.9)", "position family", "position",
                  (("alpha_1", _R((0.77, 4.1))), ("alpha_2", _R((-0.0076, 0.027))),
                   ("alpha_3", _R((16.7, 44.3))))),
    # (5.15): 0.1 / (s^2 + a1 s + a2); hydroqft's form a1/(s^2 + a2 s + a3)
    *_family_rows("(5.15)", "position disturbance family", "position-disturbance",
                  (("alpha_1", 0.1), ("alpha_2", _R((30.0, 50.0))),
                   ("alpha_3", _R((5.7e3, 17.2e3))))),
    # ---- controllers and prefilters, thesis normalized form
    _coef_row("(4.54)", "force controller gain", 0.04, "V/N", "force", "G", "gain"),
    _coef_row("(4.54)", "force controller zeros", [3.8, 38.0], "rad/s", "force", "G",
              "zeros"),
    _coef_row("(4.54)", "force controller pole pair wn", 185.0, "rad/s", "force", "G", "wn"),
    _coef_row("(4.54)", "force controller pole pair zeta", 1.0, "", "force", "G", "zeta"),
    _coef_row("(4.55)", "force prefilter poles", [6.5, 6.7], "rad/s", "force", "F", "poles"),
    _coef_row("(5.20)", "position controller gain", 470.0, "V/m", "position", "G", "gain"),
    _coef_row("(5.20)", "position controller zeros", [2.9, 38.0], "rad/s", "position", "G",
              "zeros"),
    _coef_row("(5.20)", "position controller pole pair wn", 60.0, "rad/s", "position", "G",
              "wn"),
    _coef_row("(5.20)", "position controller pole pair zeta", 0.45, "", "position", "G",
              "zeta"),
    _coef_row("(5.21)", "position prefilter zero", [65.0], "rad/s", "position", "F", "zeros"),
    _coef_row("(5.21)", "position prefilter poles", [3.8, 25.0], "rad/s", "position", "F",
              "poles"),
    # the thesis's claim for its own pair vs our verification of that pair over the
    # thesis's family; our design over our family in the designed column
    ThesisValue("(4.54)/(4.55)", "thesis force G/F satisfies every spec over the thesis's "
                "family (designed column: our G/F over our family)", True, "",
                "qft.force.thesis_on_thesis_family.satisfied",
                _satisfied("force", "thesis_on_thesis_family"),
                alt_key="qft.force.ours.satisfied", designed=_satisfied("force", "ours"),
                kind="qft", note=_worst_violation("force")),
    ThesisValue("(5.20)/(5.21)", "thesis position G/F satisfies every spec over the thesis's "
                "family (designed column: our G/F over our family)", True, "",
                "qft.position.thesis_on_thesis_family.satisfied",
                _satisfied("position", "thesis_on_thesis_family"),
                alt_key="qft.position.ours.satisfied", designed=_satisfied("position", "ours"),
                kind="qft", note=_worst_violation("position")),
    # ---- step responses (the tracking bounds (4.22)/(5.17): ~1 s settling, <= 5 % overshoot)
    _scenario_row("Fig. 4.20, (4.22)", "force step settling time (2 %)", ("~", 1.0), "s",
                  "fig4.20", "settling_time"),
    _scenario_row("Fig. 4.20, (4.22)", "force step overshoot", ("<=", 5.0), "%", "fig4.20",
                  "overshoot_percent"),
    _scenario_row("Fig. 4.20", "force steady-state error ('small')", ("~", 0.0), "N",
                  "fig4.20", "steady_state_error"),
    _scenario_row("Fig. 5.7, (5.17)", "position step settling time (2 %)", ("~", 1.0), "s",
                  "fig5.7", "settling_time"),
    _scenario_row("Fig. 5.7, (5.17)", "position step overshoot", ("<=", 5.0), "%", "fig5.7",
                  "overshoot_percent"),
    _scenario_row("Fig. 5.11", "position steady-state error ('no visible')", ("~", 0.0), "m",
                  "fig5.7", "steady_state_error"),
    dataclasses.replace(_scenario_row("Fig. 5.8", "peak velocity of the 30 mm step", 0.075,
                                      "m/s", "fig5.7", "peak_velocity"),
                        note=_peak_velocity_note),
    # ---- contact task
    ThesisValue("Fig. 6.2c", "approach velocity at contact (k_e = 35 kN/m)", ("~", 0.12),
                "m/s", "contact.fig6.2.thesis.approach_velocity",
                _metric("contact", "fig6.2", "thesis", "approach_velocity"),
                alt_key="contact.fig6.2.ours.approach_velocity",
                designed=_metric("contact", "fig6.2", "ours", "approach_velocity")),
    ThesisValue("Figs. 6.2-6.3", "stable contact: rebounds", 0, "", "contact.total_rebounds",
                _contact("total_rebounds"), alt_key="contact.total_rebounds_ours",
                designed=_contact("total_rebounds_ours")),
    _t61_row("Table 6.1 step 1", "free-space position set-point", 0.02, "m", 0),
    _t61_row("Table 6.1 step 2", "force set-point after contact", 500.0, "N", 1),
    _t61_row("Table 6.1 step 3", "force set-point", 1000.0, "N", 2),
    _t61_row("Table 6.1 step 4", "unload, back to free-space position", 0.02, "m", 3),
    ThesisValue("Sec. 6.2.2", "Filippov uniqueness at every switch (xdot > xdot_d)", True, "",
                "contact.filippov_all", _contact("filippov_all"),
                alt_key="contact.filippov_all_ours", designed=_contact("filippov_all_ours")),
]


def compare(run: RunSummary) -> list[dict[str, Any]]:
    """The table rows with our value next to the thesis's.

    Parameters
    ----------
    run : RunSummary
        The run's step results.

    Returns
    -------
    list of dict
        :meth:`ThesisValue.row` of every entry of :data:`THESIS_VALUES`, in order.
    """
    return [row.row(run) for row in THESIS_VALUES]
