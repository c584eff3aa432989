"""Every number of Niksefat (2002) that ``hydroqft reproduce`` reproduces, in one table.

Each row: ``ref`` (equation / figure / table of the thesis), ``quantity``, the
thesis's ``value`` (a number, a ``[low, high]`` range, or a ``("<=", x)`` /
``("~", x)`` statement), ``unit`` and ``key``: where :mod:`.pipeline` finds our
value in the run's summary (a dotted path, see :func:`ours`): for the experiments, the
thesis's controllers on the virtual rig; ``alt_key`` (optional): the same with
hydroqft's designed controllers.
"""

from __future__ import annotations

from typing import Any

__all__ = ["THESIS_VALUES", "compare", "ours"]

_R = list  # a [low, high] range

THESIS_VALUES: list[dict[str, Any]] = [
    # ---- equivalent models
    *({"ref": "(4.36)", "quantity": f"force family (experimental) {c}", "value": v, "unit": "",
       "key": f"families.force-experiment.ranges.{c}"}
      for c, v in (("alpha_1", _R((2.1e4, 21.5e4))), ("alpha_2", _R((0.01, 0.5))),
                   ("alpha_3", _R((15.6, 44.0))))),
    *({"ref": "(4.46)", "quantity": f"force family (model-based) {c}", "value": v, "unit": "",
       "key": f"families.force.ranges.{c}"}
      for c, v in (("alpha_1", _R((1.7e4, 25.9e4))), ("alpha_2", _R((-0.0025, 0.048))),
                   ("alpha_3", _R((17.3, 45.6))))),
    *({"ref": "(4.53)", "quantity": f"force disturbance family {c}", "value": v, "unit": "",
       "key": f"families.force-disturbance.ranges.{c}"}
      for c, v in (("alpha_1", _R((3e3, 10e3))), ("alpha_2", _R((30.0, 50.0))),
                   ("alpha_3", _R((8.7e3, 27.2e3))))),
    *({"ref": "(5.9)", "quantity": f"position family {c}", "value": v, "unit": "",
       "key": f"families.position.ranges.{c}"}
      for c, v in (("alpha_1", _R((0.77, 4.1))), ("alpha_2", _R((-0.0076, 0.027))),
                   ("alpha_3", _R((16.7, 44.3))))),
    # (5.15): 0.1 / (s^2 + a1 s + a2); hydroqft's form a1/(s^2 + a2 s + a3)
    *({"ref": "(5.15)", "quantity": f"position disturbance family {c}", "value": v,
       "unit": "", "key": f"families.position-disturbance.ranges.{c}"}
      for c, v in (("alpha_1", 0.1), ("alpha_2", _R((30.0, 50.0))),
                   ("alpha_3", _R((5.7e3, 17.2e3))))),
    # ---- controllers and prefilters, thesis normalized form
    {"ref": "(4.54)", "quantity": "force controller gain", "value": 0.04, "unit": "V/N",
     "key": "coefficients.force.G.gain"},
    {"ref": "(4.54)", "quantity": "force controller zeros", "value": [3.8, 38.0],
     "unit": "rad/s", "key": "coefficients.force.G.zeros"},
    {"ref": "(4.54)", "quantity": "force controller pole pair wn", "value": 185.0,
     "unit": "rad/s", "key": "coefficients.force.G.wn"},
    {"ref": "(4.54)", "quantity": "force controller pole pair zeta", "value": 1.0, "unit": "",
     "key": "coefficients.force.G.zeta"},
    {"ref": "(4.55)", "quantity": "force prefilter poles", "value": [6.5, 6.7],
     "unit": "rad/s", "key": "coefficients.force.F.poles"},
    {"ref": "(5.20)", "quantity": "position controller gain", "value": 470.0, "unit": "V/m",
     "key": "coefficients.position.G.gain"},
    {"ref": "(5.20)", "quantity": "position controller zeros", "value": [2.9, 38.0],
     "unit": "rad/s", "key": "coefficients.position.G.zeros"},
    {"ref": "(5.20)", "quantity": "position controller pole pair wn", "value": 60.0,
     "unit": "rad/s", "key": "coefficients.position.G.wn"},
    {"ref": "(5.20)", "quantity": "position controller pole pair zeta", "value": 0.45,
     "unit": "", "key": "coefficients.position.G.zeta"},
    {"ref": "(5.21)", "quantity": "position prefilter zero", "value": [65.0],
     "unit": "rad/s", "key": "coefficients.position.F.zeros"},
    {"ref": "(5.21)", "quantity": "position prefilter poles", "value": [3.8, 25.0],
     "unit": "rad/s", "key": "coefficients.position.F.poles"},
    {"ref": "(4.54)/(4.55)", "quantity": "force design satisfies every spec over the family",
     "value": True, "unit": "", "key": "qft.force.ours.satisfied"},
    {"ref": "(5.20)/(5.21)", "quantity": "position design satisfies every spec over the "
     "family", "value": True, "unit": "", "key": "qft.position.ours.satisfied"},
    # ---- step responses (the tracking bounds (4.22)/(5.17): ~1 s settling, <= 5 % overshoot)
    {"ref": "Fig. 4.20, (4.22)", "quantity": "force step settling time (2 %)",
     "value": ("~", 1.0), "unit": "s", "key": "scenarios.fig4.20.thesis.settling_time",
     "alt_key": "scenarios.fig4.20.ours.settling_time"},
    {"ref": "Fig. 4.20, (4.22)", "quantity": "force step overshoot", "value": ("<=", 5.0),
     "unit": "%", "key": "scenarios.fig4.20.thesis.overshoot_percent",
     "alt_key": "scenarios.fig4.20.ours.overshoot_percent"},
    {"ref": "Fig. 4.20", "quantity": "force steady-state error ('small')",
     "value": ("~", 0.0), "unit": "N", "key": "scenarios.fig4.20.thesis.steady_state_error",
     "alt_key": "scenarios.fig4.20.ours.steady_state_error"},
    {"ref": "Fig. 5.7, (5.17)", "quantity": "position step settling time (2 %)",
     "value": ("~", 1.0), "unit": "s", "key": "scenarios.fig5.7.thesis.settling_time",
     "alt_key": "scenarios.fig5.7.ours.settling_time"},
    {"ref": "Fig. 5.7, (5.17)", "quantity": "position step overshoot", "value": ("<=", 5.0),
     "unit": "%", "key": "scenarios.fig5.7.thesis.overshoot_percent",
     "alt_key": "scenarios.fig5.7.ours.overshoot_percent"},
    {"ref": "Fig. 5.11", "quantity": "position steady-state error ('no visible')",
     "value": ("~", 0.0), "unit": "m", "key": "scenarios.fig5.7.thesis.steady_state_error",
     "alt_key": "scenarios.fig5.7.ours.steady_state_error"},
    {"ref": "Fig. 5.8", "quantity": "peak velocity of the 30 mm step", "value": 0.075,
     "unit": "m/s", "key": "scenarios.fig5.7.thesis.peak_velocity",
     "alt_key": "scenarios.fig5.7.ours.peak_velocity"},
    # ---- contact task
    {"ref": "Fig. 6.2c", "quantity": "approach velocity at contact (k_e = 35 kN/m)",
     "value": ("~", 0.12), "unit": "m/s", "key": "contact.fig6.2.thesis.approach_velocity",
     "alt_key": "contact.fig6.2.ours.approach_velocity"},
    {"ref": "Figs. 6.2-6.3", "quantity": "stable contact: rebounds", "value": 0, "unit": "",
     "key": "contact.total_rebounds"},
    {"ref": "Table 6.1 step 1", "quantity": "free-space position set-point", "value": 0.02,
     "unit": "m", "key": "contact.table6.1.thesis.steps.0.final_value",
     "alt_key": "contact.table6.1.ours.steps.0.final_value"},
    {"ref": "Table 6.1 step 2", "quantity": "force set-point after contact", "value": 500.0,
     "unit": "N", "key": "contact.table6.1.thesis.steps.1.final_value",
     "alt_key": "contact.table6.1.ours.steps.1.final_value"},
    {"ref": "Table 6.1 step 3", "quantity": "force set-point", "value": 1000.0, "unit": "N",
     "key": "contact.table6.1.thesis.steps.2.final_value",
     "alt_key": "contact.table6.1.ours.steps.2.final_value"},
    {"ref": "Table 6.1 step 4", "quantity": "unload, back to free-space position",
     "value": 0.02, "unit": "m", "key": "contact.table6.1.thesis.steps.3.final_value",
     "alt_key": "contact.table6.1.ours.steps.3.final_value"},
    {"ref": "Sec. 6.2.2", "quantity": "Filippov uniqueness at every switch (xdot > xdot_d)",
     "value": True, "unit": "", "key": "contact.filippov_all"},
]


def ours(summary: dict[str, Any], key: str) -> Any:
    """Follow a dotted path in the summary (list indices as numbers; the scenario names'
    dots are matched greedily against dictionary keys)."""
    node: Any = summary
    parts = key.split(".")
    i = 0
    while i < len(parts):
        if isinstance(node, list):
            try:
                node = node[int(parts[i])]
            except (ValueError, IndexError):
                return None
            i += 1
            continue
        if not isinstance(node, dict):
            return None
        for j in range(len(parts), i, -1):       # longest key first ("fig4.20")
            k = ".".join(parts[i:j])
            if k in node:
                node = node[k]
                i = j
                break
        else:
            return None
    return node


def compare(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The table rows with our value next to the thesis's."""
    return [{**{k: v for k, v in row.items() if k != "value"},
             "thesis": list(row["value"]) if isinstance(row["value"], tuple) else row["value"],
             "hydroqft": ours(summary, row["key"]),
             "hydroqft_designed": ours(summary, row["alt_key"]) if "alt_key" in row else None}
            for row in THESIS_VALUES]
