"""The ``--config`` file of ``hydroqft reproduce``: your actuator and its uncertainty.

Schema (every table optional; unknown keys are errors)::

    [parameters]               # actuator overrides on the thesis rig, as `simulate --config`
    p_s = "1200 psi"           # symbol = number (SI) or "value unit"
    k_e = "50 kN/m"

    [uncertainty]              # the boxes the equivalent families are sampled over
    force = "4.2"              # a built-in box (4.1, 4.2, 5.1) or a box TOML path
    position = "my_box.toml"   # (relative to this file)

    [uncertainty.force.k_e]    # ... or the entries inline (same layout as a box file)
    nominal = 70
    range = [30, 100]
    unit = "kN/m"

    [families]
    samples = 25               # parameter sets per family (quick: 4)
    outputs = 4                # acceptable outputs per set (quick: 2)
    seed = 0

    [qft]
    maxiter = 120              # loop-shaping iterations (quick: 30; default: the file's)
    seed = 0

    [scenarios]
    names = ["fig4.20", "fig5.7"]      # scenarios of step 3 (default: all closed-loop ones)

    [contact]
    scenarios = ["fig6.2", "fig6.3", "table6.1"]

Values of the box override ``[parameters]`` for the symbols the box holds
while a family is built or a sweep samples; the other parameters apply everywhere
(families, scenarios, contact task). Every symbol a box replaces of the rig is
reported (:meth:`ReproduceConfig.notes`). With a config file and no box for a kind, the
kind's thesis table (4.2 for force, 5.1 for position) is moved onto the rig: its
*relative* ranges about the rig's own values
(:func:`hydroqft.ident.equivalent.default_box`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydroqft.errors import ConfigError, HydroqftError
from hydroqft.params.actuator import PARAMETERS
from hydroqft.params.uncertainty import BOX_ENTRIES
from hydroqft.schema import Either, Field, Int, ListOf, Schema, Str, Table, Where, read_toml

__all__ = ["CONFIG", "CONTACT_SCENARIOS", "QUICK_SCENARIOS", "ReproduceConfig", "load_config"]

#: step 3 subset of --quick
QUICK_SCENARIOS = ("fig4.20", "fig5.7", "table6.1")
#: step 4: the contact task of Ch. 6 (Figs. 6.2-6.4)
CONTACT_SCENARIOS = ("fig6.2", "fig6.3", "table6.1")

_BOX = Either(Str(nonempty=True), BOX_ENTRIES)
_NAMES = ListOf(Str(nonempty=True), min_len=1)

#: the schema of a ``reproduce --config`` file (see the module docstring)
CONFIG = Schema({
    "parameters": Field(PARAMETERS, doc="actuator overrides on the thesis rig"),
    "uncertainty": Field(Table(Schema({
        kind: Field(_BOX, doc=f"the {kind} box: a built-in name, a box .toml path "
                    "(relative to this file) or the entries inline")
        for kind in ("force", "position")})), default={}, doc="uncertainty boxes"),
    "families": Field(Table(Schema({
        "samples": Field(Int(1), doc="parameter sets per family"),
        "outputs": Field(Int(1), doc="acceptable outputs per set"),
        "seed": Field(Int(0), default=0, doc="seed of the family sampling"),
    })), default={"seed": 0}, doc="equivalent families"),
    "qft": Field(Table(Schema({
        "maxiter": Field(Int(1), doc="loop-shaping iterations"),
        "seed": Field(Int(0), doc="seed of the loop shaping"),
    })), default={}, doc="QFT designs"),
    "scenarios": Field(Table(Schema({
        "names": Field(_NAMES, doc="scenarios of step 3"),
    })), default={}, doc="closed-loop scenarios"),
    "contact": Field(Table(Schema({
        "scenarios": Field(_NAMES, doc="scenarios of the contact task"),
    })), default={}, doc="contact task"),
})


@dataclass(frozen=True)
class ReproduceConfig:
    """Parsed config; ``None`` fields take the mode's default (quick or full).

    Attributes
    ----------
    source : str
        The config file read (``""``: the built-in thesis rig).
    parameters : dict
        The ``[parameters]`` overrides as written (symbol -> number in SI units or
        ``"value unit"`` string).
    boxes : dict
        The uncertainty box of each family kind (``"force"``, ``"position"``), as
        :class:`hydroqft.params.uncertainty.UncertaintyBox`.
    samples : int or None
        Parameter sets per family.
    outputs : int or None
        Acceptable outputs per parameter set.
    family_seed : int
        Seed of the family sampling.
    maxiter : int or None
        Loop-shaping iterations (``None``: the mode's, else each design file's).
    qft_seed : int or None
        Seed of the loop shaping.
    scenarios : tuple of str or None
        The scenarios of step 3.
    contact_scenarios : tuple of str or None
        The scenarios of the contact task (step 4).
    controllers : str or None
        A controllers file (``reproduce --controllers``) whose G/F the scenarios, sweeps
        and contact task run in place of hydroqft's designs.
    """

    source: str = ""
    parameters: dict[str, Any] = field(default_factory=dict)
    boxes: dict[str, Any] = field(default_factory=dict)        # kind -> UncertaintyBox
    samples: int | None = None
    outputs: int | None = None
    family_seed: int = 0
    maxiter: int | None = None
    qft_seed: int | None = None
    scenarios: tuple[str, ...] | None = None
    contact_scenarios: tuple[str, ...] | None = None
    controllers: str | None = None

    @property
    def user_rig(self) -> bool:
        """Whether the run's actuator comes from a file (``--config``), not the built-in
        thesis rig."""
        return bool(self.source)

    def box(self, kind: str, params: Any = None) -> Any:
        """The uncertainty box of the family kind ``kind`` (``"force"``, ``"position"``).

        Parameters
        ----------
        kind : str
            ``"force"`` or ``"position"`` (a longer kind uses its first word).
        params : ActuatorParameters, optional
            The run's rig (default :meth:`params`).

        Returns
        -------
        UncertaintyBox or None
            The config's box; else, for a rig of a config file, the thesis table of the
            kind about the rig (:func:`hydroqft.ident.equivalent.default_box`); ``None``
            for the built-in rig without a box (each step's thesis table, as it is).
        """
        from hydroqft.ident.equivalent import default_box

        kind = kind.split("-")[0]
        if kind in self.boxes:
            return self.boxes[kind]
        if not self.user_rig:
            return None
        return default_box(kind, params if params is not None else self.params())

    def notes(self, params: Any = None) -> list[str]:
        """What the run's boxes do to the rig, one line each (stderr and the report):
        each symbol a configured box replaces of the rig
        (:meth:`UncertaintyBox.overrides`), or the relative ranges of the thesis table
        moved onto a config file's rig.

        Parameters
        ----------
        params : ActuatorParameters, optional
            The run's rig (default :meth:`params`).

        Returns
        -------
        list of str
            No line twice; empty for the built-in rig without a box.
        """
        from hydroqft.ident.equivalent import default_box, relative_ranges_text

        params = params if params is not None else self.params()
        lines: list[str] = []
        for kind in ("force", "position"):
            if kind in self.boxes:
                new = self.boxes[kind].overrides(params)
            elif self.user_rig:
                new = [f"box: {default_box(kind).name}'s relative ranges about "
                       f"{Path(self.source).name} ({kind} families and sweeps): "
                       f"{relative_ranges_text(default_box(kind, params))}"]
            else:
                new = []
            lines += [ln for ln in new if ln not in lines]
        return lines

    def params(self):
        """The actuator: the thesis rig with ``[parameters]`` applied.

        Returns
        -------
        ActuatorParameters
            The thesis rig's parameters (SI units) with the overrides applied.

        Raises
        ------
        HydroqftError
            An override is out of range or inconsistent.
        """
        from hydroqft.params.actuator import ActuatorParameters

        base = ActuatorParameters.default()
        return base.with_overrides(**self.parameters) if self.parameters else base

    def to_json(self) -> dict[str, Any]:
        """The config as JSON-ready data (``summary.json``'s ``config``).

        Returns
        -------
        dict
            Every attribute; each box by its name.
        """
        return {"source": self.source, "parameters": dict(self.parameters),
                "boxes": {k: getattr(b, "name", str(b)) for k, b in self.boxes.items()},
                "samples": self.samples, "outputs": self.outputs,
                "family_seed": self.family_seed, "maxiter": self.maxiter,
                "qft_seed": self.qft_seed,
                "scenarios": None if self.scenarios is None else list(self.scenarios),
                "contact_scenarios": None if self.contact_scenarios is None
                else list(self.contact_scenarios), "controllers": self.controllers}


def _names(value: list[str] | None, where: Where) -> tuple[str, ...] | None:
    from hydroqft.sim.scenario import builtin_names, load_scenario

    if value is None:
        return None
    known = set(builtin_names())
    for i, name in enumerate(value):
        if name not in known:
            try:
                load_scenario(name)  # a path, or the scenario loader's one-line error
            except HydroqftError as exc:
                raise (where / i).fail(str(exc)) from None
    return tuple(value)


def _box(value: Any, kind: str, base_dir: Path, where: Where):
    from hydroqft.params.uncertainty import UncertaintyBox, load_box

    if isinstance(value, str):
        path = Path(value)
        if path.suffix == ".toml" and not path.is_absolute():
            path = base_dir / path
        try:
            return load_box(str(path) if path.suffix == ".toml" else value)
        except HydroqftError as exc:
            raise where.fail(str(exc)) from None
    try:
        return UncertaintyBox(value, name=f"config:{kind}")
    except HydroqftError as exc:
        raise where.fail(str(exc)) from None


def load_config(path: str | Path | None) -> ReproduceConfig:
    """Read and validate a config file.

    Parameters
    ----------
    path : str or os.PathLike or None
        The config file; ``None``: the built-in thesis rig.

    Returns
    -------
    ReproduceConfig
        The validated config.

    Raises
    ------
    ConfigError
        Missing or malformed file, unknown key or bad value (one line naming the file
        and the key path).
    """
    if path is None:
        return ReproduceConfig()
    from hydroqft.params.actuator import rig_path

    path = rig_path(path)                # a built-in rig name reads the shipped file
    doc = read_toml(path, what="config file")
    where = Where(path.name)
    values = CONFIG.read(doc, where)
    unc = values["uncertainty"]
    fam, qft = values["families"], values["qft"]
    cfg = ReproduceConfig(
        source=str(path), parameters=dict(doc.get("parameters", {})),
        boxes={k: _box(v, k, path.parent, where / "uncertainty" / k) for k, v in unc.items()},
        samples=fam.get("samples"), outputs=fam.get("outputs"), family_seed=fam["seed"],
        maxiter=qft.get("maxiter"), qft_seed=qft.get("seed"),
        scenarios=_names(values["scenarios"].get("names"), where / "scenarios" / "names"),
        contact_scenarios=_names(values["contact"].get("scenarios"),
                                 where / "contact" / "scenarios"),
    )
    try:
        cfg.params()      # validates every override (range, consistency)
    except HydroqftError as exc:
        raise ConfigError(f"{path.name}: parameters: {exc}") from None
    return cfg
