"""Every number of Niksefat (2002) that ``hydroqft reproduce`` reproduces, in one table.

Each :class:`ThesisValue`: ``ref`` (equation / figure / table of the thesis), ``quantity``,
the thesis's ``value`` (a number, a ``[low, high]`` range, or a ``("<=", x)`` /
``("~", x)`` statement), ``unit``, ``ours``: how our value is read from the run's typed
step results (:class:`~hydroqft.reproduce.steps.RunSummary`; for the experiments, the
thesis's controllers on the virtual rig) and ``key``: where the same value sits in
``summary.json``; ``designed`` / ``alt_key`` (optional): the same with hydroqft's designed
controllers. A value is ``None`` only when its step, scenario, family or controller was
not computed in the run; a renamed attribute raises.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .steps import RunSummary, ScenarioEntry

__all__ = ["THESIS_VALUES", "ThesisValue", "compare"]

_R = list  # a [low, high] range

Getter = Callable[["RunSummary"], Any]


@dataclass(frozen=True)
class ThesisValue:
    """One published number of the thesis and how to read ours (see the module doc)."""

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

    def row(self, run: RunSummary) -> dict[str, Any]:
        """The row of ``thesis_vs_hydroqft.csv``: ours next to the thesis's value."""
        out: dict[str, Any] = {"ref": self.ref, "quantity": self.quantity, "unit": self.unit,
                               "key": self.key}
        if self.alt_key is not None:
            out["alt_key"] = self.alt_key
        out["thesis"] = list(self.value) if isinstance(self.value, tuple) else self.value
        out["hydroqft"] = self.ours(run)
        out["hydroqft_designed"] = None if self.designed is None else self.designed(run)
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


def _satisfied(mode: str) -> Getter:
    def get(run: RunSummary) -> Any:
        if run.qft is None:
            return None
        return run.qft.designs[mode].ours.satisfied
    return get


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
    return [ThesisValue(ref, f"{what} {c}", v, "", f"families.{kind}.ranges.{c}",
                        _family_range(kind, c), family_range=(kind, c)) for c, v in values]


def _coef_row(ref: str, quantity: str, value: Any, unit: str, mode: str, which: str,
              name: str) -> ThesisValue:
    return ThesisValue(ref, quantity, value, unit, f"coefficients.{mode}.{which}.{name}",
                       _coefficient(mode, which, name))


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
    ThesisValue("(4.54)/(4.55)", "force design satisfies every spec over the family", True,
                "", "qft.force.ours.satisfied", _satisfied("force")),
    ThesisValue("(5.20)/(5.21)", "position design satisfies every spec over the family",
                True, "", "qft.position.ours.satisfied", _satisfied("position")),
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
    _scenario_row("Fig. 5.8", "peak velocity of the 30 mm step", 0.075, "m/s", "fig5.7",
                  "peak_velocity"),
    # ---- contact task
    ThesisValue("Fig. 6.2c", "approach velocity at contact (k_e = 35 kN/m)", ("~", 0.12),
                "m/s", "contact.fig6.2.thesis.approach_velocity",
                _metric("contact", "fig6.2", "thesis", "approach_velocity"),
                alt_key="contact.fig6.2.ours.approach_velocity",
                designed=_metric("contact", "fig6.2", "ours", "approach_velocity")),
    ThesisValue("Figs. 6.2-6.3", "stable contact: rebounds", 0, "", "contact.total_rebounds",
                _contact("total_rebounds")),
    _t61_row("Table 6.1 step 1", "free-space position set-point", 0.02, "m", 0),
    _t61_row("Table 6.1 step 2", "force set-point after contact", 500.0, "N", 1),
    _t61_row("Table 6.1 step 3", "force set-point", 1000.0, "N", 2),
    _t61_row("Table 6.1 step 4", "unload, back to free-space position", 0.02, "m", 3),
    ThesisValue("Sec. 6.2.2", "Filippov uniqueness at every switch (xdot > xdot_d)", True, "",
                "contact.filippov_all", _contact("filippov_all")),
]


def compare(run: RunSummary) -> list[dict[str, Any]]:
    """The table rows with our value next to the thesis's."""
    return [row.row(run) for row in THESIS_VALUES]
