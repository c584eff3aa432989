"""The actuator the loop shaper runs on: the user's rig, its sample rate and its box.

One :class:`ShaperRig` per session holds what "Run on the rig", "Sweep the box",
"Design on rig" and the C export use, so that none of them falls back to the thesis's
rig:

* the parameters (``--config``; the built-in default actuator without one) and their
  ``sample_rate`` (``f_samp``), the one rate of the sampled loop, the C export and the
  controllers file;
* the built-in scenarios loaded onto that rig (``load_scenario(name, base=params)``;
  a scenario's own values that replace the rig's are its :attr:`Scenario.overrides
  <hydroqft.sim.scenario.Scenario.overrides>`);
* the uncertainty box of each scenario's sweep: the user's ``--box`` as given; without
  one the thesis table of the loop (Table 4.2 for force and contact, Table 5.1 for
  position), on a user's rig as its relative ranges about the rig's own values
  (:meth:`UncertaintyBox.centred_on <hydroqft.params.uncertainty.UncertaintyBox.centred_on>`),
  on the built-in rig as the table itself (as ``hydroqft reproduce`` picks them).

:meth:`ShaperRig.override_lines` lists every rig parameter a scenario or a box replaces;
the page shows them and ``qft shape`` prints them once on stderr.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hydroqft._io import json_ready
from hydroqft.errors import HydroqftError
from hydroqft.shaper.jsonnum import finite, rounded

if TYPE_CHECKING:
    from hydroqft.lti.transfer import TransferFunction
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.params.uncertainty import UncertaintyBox
    from hydroqft.qft.problem import DesignProblem
    from hydroqft.sim.scenario import Scenario

__all__ = ["BUILTIN_LABEL", "MAX_SWEEP_SAMPLES", "RIG_BOXES", "RIG_POINTS", "SCENARIOS",
           "ShaperRig", "box_json", "resolve_rig", "thesis_box"]

#: built-in scenarios offered for "run on the rig"
SCENARIOS = ("fig4.20", "fig5.7", "table6.1")
#: the thesis table of the rig sweep per loop (Table 4.2 / Table 5.1), on the built-in rig
#: as it is, on a user's rig its relative ranges about the rig's values
RIG_BOXES = {"force": "4.2", "position": "5.1"}
#: most samples of one rig sweep from the page
MAX_SWEEP_SAMPLES = 200
#: points per signal sent back from a rig run
RIG_POINTS = 1200
#: how the page names the rig when no ``--config`` is given
BUILTIN_LABEL = "built-in default actuator"


def thesis_box(loop: str, scenario: str) -> str:
    """The thesis table a scenario of a ``loop`` design is swept over.

    Parameters
    ----------
    loop : {"force", "position"}
        The design's loop.
    scenario : str
        A name of :data:`SCENARIOS`.

    Returns
    -------
    str
        ``"5.1"`` (Table 5.1) for a position design's free-space scenarios, else
        ``"4.2"`` (Table 4.2: force, and the contact task's environment).
    """
    return RIG_BOXES["force" if scenario == "table6.1" else loop]


def resolve_rig(rig: Any, rig_name: str | None = None) -> tuple[ActuatorParameters, str, bool]:
    """(parameters, label, whether it is the user's) of a ``rig`` argument.

    Parameters
    ----------
    rig : ActuatorParameters, str, path-like or None
        Parameters, a parameter TOML file, a built-in rig name, or None (the built-in
        default actuator).
    rig_name : str, optional
        The label (default: the file's name, or :data:`BUILTIN_LABEL`).

    Returns
    -------
    tuple of (ActuatorParameters, str, bool)
    """
    from hydroqft.params.actuator import BUILTIN_RIGS, ActuatorParameters

    if rig is None:
        return ActuatorParameters.default(), rig_name or BUILTIN_LABEL, False
    if isinstance(rig, ActuatorParameters):
        return rig, rig_name or "ActuatorParameters given in Python", True
    if isinstance(rig, str | os.PathLike):
        params = ActuatorParameters.from_toml(rig)
        name = os.fspath(rig)
        if name in BUILTIN_RIGS and not Path(name).exists():
            label = f"built-in rig {name!r}"
        else:
            label = Path(name).name
        return params, rig_name or label, True
    raise HydroqftError(f"rig must be ActuatorParameters, a parameter TOML file or a built-in "
                        f"rig name, got {type(rig).__name__}")


def _in_unit(x: float, unit: str) -> tuple[str, str]:
    """(number, unit) of ``x`` (SI) in ``unit`` (``("35", "kN/m")``); SI ``%.4g`` and no
    unit where ``unit`` does not parse."""
    from hydroqft.units import UnitError, parse_quantity

    if unit in ("", "1"):
        return f"{x:.4g}", ""
    try:
        return f"{x / parse_quantity(f'1 {unit}'):.4g}", unit
    except (UnitError, ValueError, ZeroDivisionError):
        return f"{x:.4g}", ""


def box_json(label: str, box: UncertaintyBox) -> dict[str, Any]:
    """What the page shows of a sweep box.

    Parameters
    ----------
    label : str
        The box's label in the API (``"4.2"``, ``"table_4_2 about the rig"``).
    box : UncertaintyBox
        The box.

    Returns
    -------
    dict
        ``{label, name, source, symbols, ranges: [{symbol, low, high (SI), unit, text}],
        text}``; ``text`` is one line (``"k_e [30, 100] kN/m, ..."``).
    """
    from hydroqft.params.actuator import field_by_key

    ranges = []
    for sym, iv in box.items():
        unit = iv.unit
        if unit in ("", "1"):
            try:
                unit = field_by_key(sym).metadata["unit"]
            except HydroqftError:
                unit = ""
        (lo, shown), (hi, _) = _in_unit(iv.low, unit), _in_unit(iv.high, unit)
        text = f"{sym} [{lo}, {hi}]" + (f" {shown}" if shown else "")
        ranges.append({"symbol": sym, "low": iv.low, "high": iv.high, "unit": unit,
                       "text": text})
    return {"label": label, "name": box.name, "source": box.source,
            "symbols": list(box.symbols), "ranges": ranges,
            "text": ", ".join(r["text"] for r in ranges)}


class ShaperRig:
    """The rig, sample rate, scenarios and boxes of one loop-shaper session.

    Parameters
    ----------
    loop : {"force", "position"}
        The design's loop (picks the thesis box of a scenario).
    rig : ActuatorParameters, str or path-like, optional
        The user's actuator: parameters, a parameter TOML file (``--config``) or a
        built-in rig name (default: the built-in default actuator, the thesis's rig).
    box : UncertaintyBox, str, path-like or mapping, optional
        The box of every sweep and rig design (``"4.2"``, a box TOML, SI ranges);
        default: see the module docstring.
    rig_name : str, optional
        How the page names the rig (default: the file's name).

    Attributes
    ----------
    params : ActuatorParameters
        The rig's parameters.
    label : str
        How the page names the rig.
    user : bool
        Whether the rig is the user's (``rig`` given) rather than the built-in one.
    sample_rate : float, Hz
        The rig's ``f_samp``.
    """

    def __init__(self, loop: str, rig: Any = None, box: Any = None,
                 rig_name: str | None = None):
        from hydroqft.sim.scenario import load_scenario
        from hydroqft.sweep import sweep_box

        self.loop = loop
        self.params, self.label, self.user = resolve_rig(rig, rig_name)
        self.sample_rate = float(self.params.sample_rate)
        base = self.params if self.user else None
        self.scenarios: dict[str, Scenario] = {n: load_scenario(n, base=base)
                                               for n in SCENARIOS}
        self._given = None if box is None else sweep_box(box)
        self._boxes: dict[str, tuple[str, Any, UncertaintyBox]] = {}
        for n in SCENARIOS:
            if self._given is not None:
                g = self._given
                self._boxes[n] = (g.name or "box", g, g)
                continue
            table = thesis_box(loop, n)
            b = sweep_box(table)
            if self.user:
                c = b.centred_on(self.params)
                self._boxes[n] = (c.name, c, c)
            else:                      # the built-in rig: the table as it always was
                self._boxes[n] = (table, table, b)

    # ------------------------------------------------------------------ queries
    def scenario(self, name: str) -> Scenario:
        """The built-in scenario ``name`` on this rig (its own controllers).

        Parameters
        ----------
        name : str
            One of :data:`SCENARIOS`.

        Returns
        -------
        Scenario
        """
        if name not in self.scenarios:
            raise HydroqftError(f"unknown scenario {name!r}; choose one of "
                                f"{', '.join(SCENARIOS)}")
        return self.scenarios[name]

    def box_for(self, name: str) -> tuple[str, Any]:
        """(label, box argument of ``run_sweep`` / ``design_on_rig``) of a scenario.

        Parameters
        ----------
        name : str
            One of :data:`SCENARIOS`.

        Returns
        -------
        tuple of (str, str or UncertaintyBox)
            On the built-in rig without ``box`` the thesis table's name (``"4.2"``) twice.
        """
        self.scenario(name)
        label, arg, _ = self._boxes[name]
        return label, arg

    def override_lines(self) -> list[str]:
        """Every rig parameter a scenario's runs or a box replace, one line each (in
        scenario order, each line once).

        Returns
        -------
        list of str
            Empty on the built-in rig without ``box`` (nothing of the user's is replaced).
        """
        lines: list[str] = []
        seen_boxes: set[int] = set()
        for n in SCENARIOS:
            lines += self.scenarios[n].overrides
            _, _, b = self._boxes[n]
            if (self.user or self._given is not None) and id(b) not in seen_boxes:
                seen_boxes.add(id(b))
                lines += b.overrides(self.params)
        return list(dict.fromkeys(lines))

    def check_design(self, design: DesignProblem) -> None:
        """Refuse a sampled design whose rate is not the rig's.

        Parameters
        ----------
        design : DesignProblem
            The design problem (one built in Python: a design file is loaded at the rig's
            rate).

        Raises
        ------
        HydroqftError
            ``design.sample_rate`` differs from :attr:`sample_rate`.
        """
        if design.sampled and not math.isclose(float(design.sample_rate), self.sample_rate,
                                               rel_tol=1e-9):
            raise HydroqftError(f"design {design.name!r} is sampled at "
                                f"{float(design.sample_rate):g} Hz but the rig "
                                f"({self.label}) runs at {self.sample_rate:g} Hz; load the "
                                "design with load_design(file, rig=params) or pass the rig "
                                "it was designed for")

    def summary(self, n_plants: int | None = None) -> str:
        """One line: the rig, its rate, the box of the loop's first scenario, the plants.

        Parameters
        ----------
        n_plants : int, optional
            The design family's size.

        Returns
        -------
        str
        """
        first = "fig5.7" if self.loop == "position" else "fig4.20"
        label, _, b = self._boxes[first]
        line = f"rig: {self.label}, f_samp {self.sample_rate:g} Hz; box {label}"
        if label != b.name:
            line += f" ({b.name})"
        line += f": {box_json(label, b)['text']}"
        if n_plants is not None:
            line += f"; {n_plants} plants"
        return line

    def to_json(self, n_plants: int | None = None) -> dict[str, Any]:
        """The page's rig block.

        Parameters
        ----------
        n_plants : int, optional
            The design family's size.

        Returns
        -------
        dict
            ``{label, user, sample_rate_hz, u_max_v, summary, boxes: {label: box_json},
            scenario_boxes: {scenario: label}, overrides: [str]}``.
        """
        boxes = {lab: box_json(lab, b) for lab, _, b in self._boxes.values()}
        return {"label": self.label, "user": self.user, "sample_rate_hz": self.sample_rate,
                "u_max_v": float(self.params.u_max), "summary": self.summary(n_plants),
                "boxes": boxes,
                "scenario_boxes": {n: self._boxes[n][0] for n in SCENARIOS},
                "overrides": self.override_lines()}

    # ------------------------------------------------------------------ runs
    def with_controllers(self, name: str, G: TransferFunction,
                         F: TransferFunction | None) -> Scenario:
        """The scenario ``name`` on this rig with ``G``/``F`` in the design's loop.

        Parameters
        ----------
        name : str
            One of :data:`SCENARIOS`.
        G, F : TransferFunction, TransferFunction or None
            Controller and prefilter (``None``: ``F = 1``).

        Returns
        -------
        Scenario

        Raises
        ------
        HydroqftError
            A scenario of the other loop.
        """
        from dataclasses import replace

        from hydroqft.lti.transfer import TransferFunction

        sc = self.scenario(name)
        F = TransferFunction([1.0], [1.0]) if F is None else F
        slot = self.loop
        runs = []
        for label, setup in sc.runs:
            if setup.control not in (slot, "contact"):
                raise HydroqftError(f"scenario {name} runs the {setup.control} loop; this "
                                    f"design is a {slot} controller")
            ctrl = replace(setup.controllers, **{slot: G, f"{slot}_prefilter": F})
            runs.append((label, replace(setup, controllers=ctrl)))
        return replace(sc, runs=tuple(runs))

    def run(self, name: str, G: TransferFunction, F: TransferFunction | None) -> dict:
        """Simulate the scenario ``name`` on this rig with ``G``/``F``.

        Parameters
        ----------
        name : str
            One of :data:`SCENARIOS`.
        G, F : TransferFunction, TransferFunction or None
            Controller and prefilter of the design's loop.

        Returns
        -------
        dict
            ``{scenario, title, rig, sample_rate_hz (Hz), overrides, runs, server_ms}``;
            per run ``t`` (s), ``y`` (N or m), ``ref``, ``u`` (V), the envelope, the
            metrics and ``params`` (the run's parameters by symbol, SI), at most
            :data:`RIG_POINTS` points per signal.
        """
        import time

        from hydroqft.sim.runner import run_scenario

        t0 = time.perf_counter()
        sc = self.with_controllers(name, G, F)
        res = run_scenario(sc)
        runs = []
        for (label, r), env in zip(res.results, res.envelopes, strict=True):
            setup = r.setup
            ch = "f" if setup.control == "force" else "x"
            sl = slice(None, None, max(1, r.t.size // RIG_POINTS))
            item = {"label": label, "control": setup.control, "t": rounded(r.t[sl]),
                    "y": rounded(r[ch][sl]), "ref": rounded(r["r_filtered"][sl]),
                    "u": rounded(r["u"][sl]), "unit": "N" if ch == "f" else "m",
                    "metrics": json_ready(res.metrics["runs"][label]),
                    "params": json_ready(setup.params.to_symbol_dict())}
            if setup.control == "contact":
                item["f"] = rounded(r["f"][sl])
            if env is not None:
                item["envelope"] = {"lower": rounded(env.lower[sl]),
                                    "upper": rounded(env.upper[sl])}
            runs.append(item)
        return {"scenario": name, "title": sc.title, "rig": self.label,
                "sample_rate_hz": self.sample_rate, "overrides": list(sc.overrides),
                "runs": runs, "server_ms": round(1e3 * (time.perf_counter() - t0), 2)}

    def sweep(self, name: str, G: TransferFunction, F: TransferFunction | None,
              samples: int = 20, seed: int = 0) -> dict:
        """A small LHS sweep of the scenario's first run over its box (:meth:`box_for`).

        Parameters
        ----------
        name : str
            One of :data:`SCENARIOS`.
        G, F : TransferFunction, TransferFunction or None
            Controller and prefilter.
        samples : int
            Samples, 2 to :data:`MAX_SWEEP_SAMPLES`.
        seed : int
            Seed of the Latin hypercube.

        Returns
        -------
        dict
            ``samples``, ``passed``, ``pass_rate``, ``box`` (its label), ``rig``, the
            failed checks' counts, ``server_ms``.
        """
        import time

        from hydroqft.sweep.runner import run_sweep

        if isinstance(samples, bool) or not isinstance(samples, int) or \
                not 2 <= samples <= MAX_SWEEP_SAMPLES:
            raise HydroqftError(f"samples must be an integer in [2, {MAX_SWEEP_SAMPLES}]")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise HydroqftError(f"seed must be an integer >= 0, got {seed!r}")
        t0 = time.perf_counter()
        label, box = self.box_for(name)
        sc = self.with_controllers(name, G, F)
        res = run_sweep(sc, box, n_samples=samples, method="lhs", seed=seed, progress=False)
        s = res.summary()
        failed: dict[str, int] = {}
        for f in res.table["failed"]:
            for check in filter(None, str(f).split(";")):
                failed[check] = failed.get(check, 0) + 1
        return {"samples": s["samples"], "passed": s["passed"],
                "pass_rate": finite(s["pass_rate"]), "box": label, "rig": self.label,
                "failed_checks": failed,
                "server_ms": round(1e3 * (time.perf_counter() - t0), 2)}
