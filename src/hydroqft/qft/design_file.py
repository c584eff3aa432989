"""QFT design files (TOML): the reader behind :func:`load_design`.

A design file states the plant family, the specifications, the design
frequencies, the controller and prefilter structures and, optionally, the
thesis's own controller and prefilter (by :mod:`hydroqft.controllers.library`
name).  Shipped files (``hydroqft/qft/data``): ``force_nonlinear``,
``position``, ``force_linear``.  Every table is validated by the config schema
(:mod:`hydroqft.schema`): unknown keys are refused with the nearest valid name,
whole numbers must be TOML integers, and each error is one line naming the file
and the key path.  Layout::

    name = "force_nonlinear"
    description = "..."

    [plant]                       # one of four routes, chosen by its keys:
    form = "alpha"                # form: "alpha" a1/((s+a2)(s+a3)) | "quadratic"
    sampling = "grid"             #   a1/(s^2+a2 s+a3); sampling grid | vertices |
    n = 3                         #   edges | random; n a count (or one per box axis)
    a1 = [1.7e4, 2.59e5]          #   [low, high] or a fixed number
    a2 = [-0.0025, 0.048]
    a3 = [17.3, 45.6]
    # nominal = {a1 = ..., ...}   #   optional, default the box centre
    # or: tfs = [{num = [...], den = [...]}, ...] with nominal = <index>
    # or: file = "force_family.toml" (a family file of `hydroqft equivalent --out`,
    #     relative to this file; nominal = <index> overrides the file's)
    # or: model = "force_linear" (4.18), box = "4.1", uncertain = [...], sampling, n
    #     (n: a count or {symbol = count}), seed; its disturbance path (4.20) gives P2

    [disturbance]                 # optional: P2 family for input_disturbance specs
    form = "quadratic"            # (form, tfs or file route); every plant is paired
    ...                           # with every disturbance plant (independent ranges)

    [[specs]]
    kind = "stability"            # stability | sensitivity | input_disturbance |
    M = 1.4                       # tracking | control_effort | sensor_noise
    # weight (M, W or weight, one of them): a number, a library name, {num, den} or
    # {gain, integrators, differentiators, zeros, poles, complex_zeros, complex_poles}
    # (normalized form); w_lo / w_hi optional (rad/s); tracking: Tu, Tl;
    # input_disturbance: disturbance = false uses P2 = P; bounds_w_lo: lowest frequency
    # at which design() computes this spec's bound; name: a label for your reference

    [design]
    frequencies = [...]           # design frequencies, rad/s (required)
    extra_frequencies = [...]     # optional, bound frequencies used by design() only
    dense_ratio = 1.1             # 0 (off) or in (1, 10]: design() also bounds a
                                  # geometric grid of this ratio
    seed = 0
    maxiter = 150
    output_unit = "N"             # optional, for figures (qft design --out)

    [loop]                        # the sampled loop the controller runs in (optional)
    sample_rate = "200 Hz"        # the rig's f_samp is the rate; stated here it is only
                                  # checked against it (a mismatch is an error); 0: a
                                  # continuous design (no hold, no Nyquist limit)
    delay = "0 s"                 # computation delay; default 0 (the rig applies u[k]
                                  # at the sample instant)

    [controller]                  # structure of G (see ControllerStructure)
    integrators = 1
    real_zeros = 2
    complex_poles = 1
    thesis = "G_4.54"
    # G = {gain = 0.04, integrators = 1, zeros = [3.8, 38.0], poles = [185.0, 185.0]}
    #                             # optional: the design's own G (a library name, {num, den}
    #                             # or a normalized-form table); qft analyze verifies it
    #                             # (and F) by default, before the thesis pair

    [prefilter]
    structure = "2 real poles"    # see hydroqft.qft.prefilter.STRUCTURES
    thesis = "F_4.55"
    # F = {...}                   # optional: the design's own F (with G)
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft.budget import LimitError, check_work, limit
from hydroqft.errors import ConfigError, HydroqftError
from hydroqft.lti.transfer import TransferFunction, normalized
from hydroqft.qft.prefilter import STRUCTURES
from hydroqft.qft.problem import (
    MAX_DESIGN_FREQUENCY,
    DesignProblem,
    check_design_frequencies,
    pair_plants,
)
from hydroqft.qft.specs import (
    ControlEffort,
    InputDisturbance,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Tracking,
)
from hydroqft.qft.templates import PlantFamily
from hydroqft.schema import (
    Bool,
    Choice,
    Custom,
    Either,
    Field,
    Float,
    Int,
    ListOf,
    MapOf,
    Quantity,
    Schema,
    Str,
    Table,
    Tagged,
    Tuple,
    Where,
    read_toml,
)

__all__ = ["DATA_DIR", "DESIGN_FILE", "MAX_DESIGN_FREQUENCY", "as_design", "available_designs",
           "check_design_frequencies", "design_rig", "load_design", "pair_plants"]

#: folder of the shipped design files
DATA_DIR = Path(__file__).resolve().parent / "data"

#: plant forms: name -> (coefficient names, formula)
_FORMS = {
    "alpha": (("a1", "a2", "a3"), "a1 / ((s + a2)(s + a3))"),
    "quadratic": (("a1", "a2", "a3"), "a1 / (s^2 + a2 s + a3)"),
}
_SAMPLINGS = ("grid", "vertices", "edges", "random")


def available_designs() -> list[str]:
    """Names of the design files shipped with hydroqft.

    Returns
    -------
    list of str
        Sorted file stems, e.g. ``["force_linear", "force_nonlinear", "position"]``.
    """
    return sorted(p.stem for p in DATA_DIR.glob("*.toml"))


def _form_tf(form: str, a1: float, a2: float, a3: float) -> TransferFunction:
    if form == "alpha":
        return TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3]))
    return TransferFunction([a1], [1.0, a2, a3])


def _linear_models() -> dict[str, tuple[Any, Any]]:
    """Linear plant models a design file can sample over an uncertainty box:
    name -> (plant, its own input-disturbance plant), both f(**coefficients)."""
    from hydroqft.plant import linearized as lin

    return {"force_linear": (lin.force_plant, lin.force_disturbance_plant)}


# ------------------------------------------------------------------- transfer functions
def _library_tf(value: str, where: Where) -> TransferFunction:
    from hydroqft.controllers.library import get

    try:
        return get(value)
    except HydroqftError as exc:
        raise where.fail(str(exc)) from None


_LIBRARY = Custom(_library_tf, "a library name (e.g. 'G_4.54')",
                  accepts=lambda v: isinstance(v, str))
_COEFFS = ListOf(Float(), min_len=1)
_NUM_DEN = Schema({
    "num": Field(_COEFFS, required=True, doc="numerator, descending powers of s"),
    "den": Field(_COEFFS, required=True, doc="denominator, descending powers of s"),
})
_PAIRS = ListOf(Tuple(Float(), Float(), names=("wn", "zeta")))
_NORMALIZED = Schema({
    "gain": Field(Float(), default=1.0, doc="gain"),
    "integrators": Field(Int(0), doc="poles at s = 0"),
    "differentiators": Field(Int(0), doc="zeros at s = 0"),
    "zeros": Field(ListOf(Float()), doc="real zero corners, rad/s"),
    "poles": Field(ListOf(Float()), doc="real pole corners, rad/s"),
    "complex_zeros": Field(_PAIRS, doc="[wn, zeta] pairs"),
    "complex_poles": Field(_PAIRS, doc="[wn, zeta] pairs"),
})


def _tf_table(value: dict, where: Where) -> TransferFunction:
    try:
        if "num" in value or "den" in value:
            vals = _NUM_DEN.read(value, where, context="in a {num, den} table")
            return TransferFunction(vals["num"], vals["den"])
        vals = _NORMALIZED.read(value, where, context="in a normalized-form table (or give "
                                "num and den)")
        return normalized(vals.pop("gain"), **vals)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise where.fail(str(exc)) from None


_TF_TABLE = Custom(_tf_table, "{num, den} or a normalized-form table",
                   accepts=lambda v: isinstance(v, dict))
#: a transfer function: a library name, {num, den} or a normalized-form table
TRANSFER_FUNCTION = Either(_LIBRARY, _TF_TABLE)
#: a weight: a number or a transfer function
WEIGHT = Either(Float(), _LIBRARY, _TF_TABLE)


# ----------------------------------------------------------------------- plant families
_COEFF = Either(Float(), Tuple(Float(), Float(), names=("low", "high")))
_FORM_ROUTE = Schema({
    "form": Field(Choice(tuple(_FORMS)), default="alpha", doc="coefficient form"),
    **{n: Field(_COEFF, required=True, doc="a number or [low, high]") for n in ("a1", "a2",
                                                                                "a3")},
    "nominal": Field(MapOf(Float(), keys=("a1", "a2", "a3")), doc="nominal coefficients"),
    "sampling": Field(Choice(_SAMPLINGS), default="grid", doc="how the box is sampled"),
    "n": Field(Either(Int(1), ListOf(Int(1))), default=3, doc="points per axis (grid)"),
    "seed": Field(Int(0), doc="seed of random sampling"),
})
_TFS_ROUTE = Schema({
    "tfs": Field(ListOf(TRANSFER_FUNCTION, min_len=1), required=True, doc="the members"),
    "nominal": Field(Int(), default=0, doc="index of the nominal member"),
})
_FILE_ROUTE = Schema({
    "file": Field(Str(nonempty=True), required=True, doc="family file, relative to this file"),
    "nominal": Field(Int(), doc="index of the nominal member (default: the file's)"),
})
_MODEL_ROUTE = Schema({
    "model": Field(Choice(("force_linear",)), required=True, doc="linear plant model"),
    "box": Field(Str(nonempty=True), default="4.1", doc="uncertainty box name or path"),
    "uncertain": Field(ListOf(Str(nonempty=True), min_len=1), doc="box symbols to vary"),
    "sampling": Field(Choice(_SAMPLINGS), default="grid", doc="how the box is sampled"),
    "n": Field(Either(Int(1), MapOf(Int(1))), default=3, doc="a count or {symbol = count}"),
    "seed": Field(Int(0), doc="seed of random sampling"),
})
_ROUTE_KEYS = sorted({*_FORM_ROUTE.fields, *_TFS_ROUTE.fields, *_FILE_ROUTE.fields,
                      *_MODEL_ROUTE.fields})


def _route(value: dict, where: Where, model_allowed: bool) -> dict[str, Any]:
    for key, schema in (("file", _FILE_ROUTE), ("tfs", _TFS_ROUTE), ("model", _MODEL_ROUTE)):
        if key in value:
            if key == "model" and not model_allowed:
                raise (where / "model").fail("a [disturbance] family cannot be a model; use "
                                             "form, tfs or file")
            return {"route": key, **schema.read(value, where,
                                                context=f"for a '{key}' family")}
    return {"route": "form", **_FORM_ROUTE.read(value, where, context="for a 'form' family "
                                                 "(or give file, tfs or model)",
                                                 also=_ROUTE_KEYS)}


_PLANT = Custom(lambda v, w: _route(v, w, True), "a plant-family table",
                accepts=lambda v: isinstance(v, dict))
_DISTURBANCE = Custom(lambda v, w: _route(v, w, False), "a plant-family table",
                      accepts=lambda v: isinstance(v, dict))


def _family(spec: dict[str, Any], where: Where, base: Path
            ) -> tuple[list[TransferFunction], TransferFunction]:
    """(plants, nominal) of a validated form / tfs / file route."""
    from hydroqft.ident.family_file import read_family_file

    route = spec["route"]
    if route in ("file", "tfs"):
        if route == "file":
            fp = Path(spec["file"])
            if not fp.is_absolute():
                fp = base / fp
            if not fp.exists():
                raise (where / "file").fail(f"{spec['file']} not found (paths are relative to "
                                            "the design file); write one with `hydroqft "
                                            "equivalent KIND --out DIR`")
            tfs, nom = read_family_file(fp)[:2]
            nom = spec.get("nominal", nom)
        else:
            tfs, nom = spec["tfs"], spec["nominal"]
        if not -len(tfs) <= nom < len(tfs):
            raise (where / "nominal").fail(f"{nom} is not an index into the {len(tfs)} "
                                           "plants")
        return tfs, tfs[nom]
    form = spec["form"]
    fixed = {n: spec[n] for n in _FORMS[form][0] if isinstance(spec[n], float)}
    box = {n: spec[n] for n in _FORMS[form][0] if isinstance(spec[n], tuple)}

    def make(**p: float) -> TransferFunction:
        return _form_tf(form, **fixed, **p)

    nom = spec.get("nominal")
    if not box:
        tf = make()
        return [tf], (make(**{k: v for k, v in nom.items() if k not in fixed}) if nom else tf)
    _check_plant_count(where, spec["sampling"], spec["n"], len(box))
    fam = PlantFamily.from_box(make, box, sampling=spec["sampling"], n=spec["n"],
                               seed=spec.get("seed"))
    center = {k: 0.5 * (a + b) for k, (a, b) in box.items()}
    if nom:
        center.update({k: v for k, v in nom.items() if k in box})
    return fam.transfer_functions, make(**center)


def _model_family(spec: dict[str, Any], where: Where):
    """(plants, nominal, own disturbance plants) of a validated ``model`` route."""
    from hydroqft.params.uncertainty import load_box

    make_p, make_d = _linear_models()[spec["model"]]
    try:
        box = load_box(spec["box"])
    except HydroqftError as exc:
        raise (where / "box").fail(str(exc)) from None
    entries = box.entries
    uncertain = spec.get("uncertain", list(entries))
    for i, sym in enumerate(uncertain):
        if sym not in entries:
            raise (where / "uncertain" / i).fail(f"{sym!r} is not in the box; use some of "
                                                 f"{', '.join(entries)}")
    fixed = {k: e.nominal for k, e in entries.items() if k not in uncertain}
    n = spec["n"]
    if isinstance(n, dict):
        for key in n:
            if key not in uncertain:
                raise (where / "n" / key).fail(f"not one of the uncertain parameters "
                                               f"{', '.join(uncertain)}")
        if spec["sampling"] in ("edges", "random"):
            raise (where / "n").fail(f"{spec['sampling']} sampling takes one count, not a "
                                     "table")
        n = [n.get(k, 2) for k in uncertain]
    points = box.subset(uncertain).sample(spec["sampling"], n, spec.get("seed"))
    plants = [make_p(**fixed, **pt) for pt in points]
    dist = [make_d(**fixed, **pt) for pt in points]
    nominal = make_p(**{k: e.nominal for k, e in entries.items()})
    return plants, nominal, dist



# -------------------------------------------------------------------------------- specs
_SPEC_COMMON = {
    "w_lo": Field(Float(0.0, MAX_DESIGN_FREQUENCY), doc="lowest frequency of the spec, rad/s"),
    "w_hi": Field(Float(0.0, MAX_DESIGN_FREQUENCY, low_open=True),
                  doc="highest frequency of the spec, rad/s"),
    "bounds_w_lo": Field(Float(0.0, MAX_DESIGN_FREQUENCY),
                         doc="lowest frequency at which design() bounds it"),
    "name": Field(Str(), doc="a label for your reference"),
    "margin_db": Field(Float(0.0, 20.0), doc="margin the spec requires, dB (default 0.5): "
                       "design bounds are tightened by it, verification reports it"),
}
_WEIGHTS = ("M", "W", "weight")


def _weighted(extra: dict[str, Field] | None = None) -> Schema:
    return Schema({**{k: Field(WEIGHT, doc="the weight (one of M, W, weight)")
                      for k in _WEIGHTS}, **_SPEC_COMMON, **(extra or {})},
                  exclusive=[_WEIGHTS])


_SPEC = Tagged("kind", {
    "stability": _weighted(),
    "sensitivity": _weighted(),
    "input_disturbance": _weighted({"disturbance": Field(Bool(), default=True,
                                                         doc="false: P2 = P")}),
    "control_effort": _weighted(),
    "sensor_noise": _weighted(),
    "tracking": Schema({"Tu": Field(WEIGHT, required=True, doc="upper bound"),
                        "Tl": Field(WEIGHT, required=True, doc="lower bound"),
                        **_SPEC_COMMON}),
})
_SPEC_CLASSES = {"stability": RobustStability, "sensitivity": Sensitivity,
                 "control_effort": ControlEffort, "sensor_noise": SensorNoise}


def _specs(items: list[dict[str, Any]], p2_family: PlantFamily | None, where: Where) -> list:
    out = []
    for i, s in enumerate(items):
        here = where / i
        kind = s["kind"]
        kw = {k: s[k] for k in ("w_lo", "w_hi") if k in s}
        if "margin_db" in s:
            kw["required_margin_db"] = s["margin_db"]
        try:
            if kind == "tracking":
                out.append(Tracking(Tu=s["Tu"], Tl=s["Tl"], **kw))
                continue
            w = next((s[k] for k in _WEIGHTS if k in s), None)
            if w is None:
                raise here.fail(f"{kind} needs a weight M (or W / weight)")
            if kind == "input_disturbance":
                out.append(InputDisturbance(W=w, disturbance_plant=p2_family
                                            if s["disturbance"] else None, **kw))
            elif kind in ("stability", "sensitivity"):
                out.append(_SPEC_CLASSES[kind](M=w, **kw))
            else:
                out.append(_SPEC_CLASSES[kind](W=w, **kw))
        except ConfigError:
            raise
        except HydroqftError as exc:
            raise here.fail(str(exc)) from None
    return out


# ------------------------------------------------------------------------------- schema

_FREQ = Float(0.0, MAX_DESIGN_FREQUENCY, low_open=True)
_FREQS = ListOf(_FREQ, max_len=int(limit("[design] frequencies").high))
_EXTRA_FREQS = ListOf(_FREQ, max_len=int(limit("[design] extra_frequencies").high))


#: the schema of a design file (see the module docstring)
DESIGN_FILE = Schema({
    "name": Field(Str(nonempty=True), doc="design name (default: the file name)"),
    "description": Field(Str(), default="", doc="what the design is"),
    "plant": Field(_PLANT, required=True, doc="the plant family [plant]"),
    "disturbance": Field(_DISTURBANCE, doc="the P2 family of input_disturbance specs"),
    "specs": Field(ListOf(_SPEC, min_len=1), required=True, doc="the specifications "
                   "[[specs]]"),
    "design": Field(Table(Schema({
        "frequencies": Field(_FREQS, required=True, doc="design frequencies, rad/s"),
        "extra_frequencies": Field(_EXTRA_FREQS, default=[], doc="bound frequencies of design()"),
        "dense_ratio": Field(Float(0.0), default=1.1, doc="0 (off) or in (1, 10]"),
        "seed": Field(Int(0), default=0, doc="seed of the loop shaping"),
        "maxiter": Field(Int(1), default=150, doc="loop-shaping iterations"),
        "output_unit": Field(Str(), doc="unit of the output, for figures"),
    })), required=True, doc="[design]"),
    "loop": Field(Table(Schema({
        "sample_rate": Field(Quantity("Hz", 0.0, limit("[loop] sample_rate").high),
                             doc="the rig's f_samp, checked against it (the rate comes from "
                             "the rig); 0: a continuous design"),
        "delay": Field(Quantity("s", 0.0, limit("[loop] delay").high), default=0.0,
                       doc="computation delay"),
        "rig": Field(Str(nonempty=True), doc="the actuator the design is for when none is "
                     "given (--config wins): a built-in rig name or a rig TOML, relative "
                     "to the file; its f_samp is the rate"),
    })), default={}, doc="the sampled loop [loop]"),
    "controller": Field(Table(Schema({
        **{k: Field(Int(0), doc=f"number of {k.replace('_', ' ')}")
           for k in ("integrators", "real_zeros", "real_poles", "complex_poles")},
        "corner_range": Field(Tuple(Float(), Float(), names=("low", "high")),
                              doc="search range of the corners, rad/s"),
        "damping_range": Field(Tuple(Float(), Float(), names=("low", "high")),
                               doc="search range of the damping ratios"),
        "gain_decades": Field(Float(), doc="gain search range, decades"),
        "upper_frequency": Field(Float(), doc="top of the controller-gain cost band "
                                 "(pi x sample rate), rad/s"),
        "corner_fraction": Field(Float(), doc="highest corner / upper_frequency"),
        "thesis": Field(Str(nonempty=True), doc="the thesis's controller (library name)"),
        "G": Field(TRANSFER_FUNCTION, doc="the design's own controller (qft analyze "
                   "verifies it by default): a library name, {num, den} or a "
                   "normalized-form table"),
    })), default={}, doc="structure of G"),
    "prefilter": Field(Table(Schema({
        "structure": Field(Choice(tuple(STRUCTURES)), default="2 real poles",
                           doc="prefilter structure"),
        "thesis": Field(Str(nonempty=True), doc="the thesis's prefilter (library name)"),
        "F": Field(TRANSFER_FUNCTION, doc="the design's own prefilter (with G)"),
    })), default={"structure": "2 real poles"}, doc="structure of F"),
})


def _rig_source(name: str, folder: Path, where: Where) -> str:
    """The ``--config`` of the rig a design file names in ``[loop] rig``: a built-in name
    as it is, a TOML path relative to the file's folder made whole."""
    from hydroqft.params.actuator import BUILTIN_RIGS

    if name in BUILTIN_RIGS:
        return name
    path = Path(name) if Path(name).is_absolute() else folder / name
    if not path.is_file():
        raise where.fail(f"no rig file {name!r} (give a built-in rig: "
                         f"{', '.join(BUILTIN_RIGS)}, or a TOML path relative to the file)")
    return str(path)


def _file_rig(name: str, folder: Path, where: Where) -> Any:
    """The rig a design file names in ``[loop] rig`` (:func:`_rig_source`), loaded."""
    from hydroqft.errors import ParameterFileError
    from hydroqft.params.actuator import ActuatorParameters

    source = _rig_source(name, folder, where)
    try:
        return ActuatorParameters.from_toml(source)
    except ParameterFileError as exc:
        raise where.fail(str(exc)) from None


def design_rig(path_or_name: str | os.PathLike) -> str | None:
    """The rig a design file is for (its ``[loop] rig``), as a ``--config`` value.

    Parameters
    ----------
    path_or_name : str or os.PathLike
        A ``.toml`` path or the name of a shipped design.

    Returns
    -------
    str or None
        A built-in rig name or a whole path; None when the file names no rig.

    Raises
    ------
    ConfigError
        The file is missing or malformed, or names a rig file that does not exist.
    """
    p = _design_path(path_or_name)
    loop = read_toml(p, what="design file").get("loop", {})
    name = loop.get("rig") if isinstance(loop, dict) else None
    if not isinstance(name, str) or not name:
        return None
    return _rig_source(name, p.parent, Where(p.name) / "loop" / "rig")


def loop_rate(loop: dict[str, Any], rig: Any, where: Where) -> float | None:
    """The sampled loop's rate of a design file: the rig's ``f_samp``, the one source.

    Parameters
    ----------
    loop : dict
        The file's validated ``[loop]`` table.
    rig : ActuatorParameters or None
        The actuator the controller will run on (None: the built-in default actuator).
    where : Where
        The file, for the message.

    Returns
    -------
    float or None, Hz
        The rig's rate, or None for a continuous design (``sample_rate = 0``).

    Raises
    ------
    ConfigError
        The file states a rate other than the rig's.
    """
    if rig is None:
        from hydroqft.params.actuator import ActuatorParameters

        rig = ActuatorParameters.default()
    rate = float(rig.sample_rate)
    stated = loop.get("sample_rate")
    if stated is None:
        return rate
    if stated == 0.0:
        return None
    if not math.isclose(stated, rate, rel_tol=1e-9):
        raise (where / "loop" / "sample_rate").fail(
            f"{stated:g} Hz differs from the rig's f_samp {rate:g} Hz; the rig's rate is the "
            "loop's: remove the line, or give the rig that runs at this rate (--config)")
    return rate


def _check_plant_count(where: Where, sampling: str, n: Any, dims: int) -> None:
    """Refuse a grid family of more plants than the documented limit, before building it."""
    if sampling != "grid":
        return
    counts = list(n) if isinstance(n, list | tuple) else [n] * dims
    plants = math.prod(int(c) for c in counts[:dims]) if counts else 1
    lim = limit("[plant] plants")
    if plants > lim.high:
        raise (where / "n").fail(f"a grid of {' x '.join(map(str, counts[:dims]))} = "
                                 f"{plants} plants is over the limit of {lim.high:.0f} "
                                 f"({lim.reason}); give a smaller n")


def _check_frequency_counts(name: str, raw: Any) -> None:
    """Refuse more design frequencies than the documented limit, naming it."""
    des = raw.get("design") if isinstance(raw, dict) else None
    for key in ("frequencies", "extra_frequencies"):
        value = des.get(key) if isinstance(des, dict) else None
        if isinstance(value, list):
            lim = limit(f"[design] {key}")
            if len(value) > lim.high:
                raise LimitError(f"{name}: [design] {key} has {len(value)} frequencies, over "
                                 f"the limit of {lim.high:.0f} ({lim.reason}); give fewer")


#: the phase grid of the bounds (-360..0 deg at 1 deg), for the work estimate
BOUND_PHASES = 361


def _check_bound_work(name: str, plants: int, frequencies: int, specs: int) -> None:
    """Refuse a design whose bounds take more than the documented number of evaluations
    (``plants x frequencies x phases x specs``), before any bound is computed."""
    lim = limit("design bound evaluations")
    check_work(f"{name}: bounds of {plants} plants x {frequencies} frequencies x "
               f"{BOUND_PHASES} phases x {specs} specs", float(plants) * frequencies
               * BOUND_PHASES * specs, lim.high, "evaluations",
               fix="give fewer plants ([plant] n, sampling) or frequencies")


def _design_path(path_or_name: str | os.PathLike) -> Path:
    """The file of a design: the path itself, or the shipped file of a bare name."""
    p = Path(os.fspath(path_or_name))
    if not p.suffix and not p.exists():
        p = DATA_DIR / f"{p.name}.toml"
    if not p.exists():
        raise ConfigError(f"design file {path_or_name!s} not found; shipped designs: "
                          f"{', '.join(available_designs())}")
    return p


def load_design(path_or_name: str | os.PathLike, *, rig: Any = None) -> DesignProblem:
    """Load a design file by path or by shipped name (e.g. ``"force_nonlinear"``).

    Parameters
    ----------
    path_or_name : str or os.PathLike
        A ``.toml`` path or the name of a shipped design (:func:`available_designs`).
    rig : ActuatorParameters, optional
        The actuator the controller runs on: its ``f_samp`` is the sampled loop's rate
        (default: the file's ``[loop] rig``, else the built-in default actuator).  A
        ``[loop] sample_rate`` in the file is only checked against it.

    Returns
    -------
    DesignProblem
        The validated design problem.

    Raises
    ------
    ConfigError
        Missing or malformed file, unknown key, bad value, or a problem that does not
        hold together (e.g. a design frequency outside every spec); one line naming the
        file and the key path.
    """
    p = _design_path(path_or_name)
    raw = read_toml(p, what="design file")
    where = Where(p.name)
    _check_frequency_counts(p.name, raw)
    values = DESIGN_FILE.read(raw, where)
    p2 = None
    dist: list = []
    own = None
    plant = values["plant"]
    if plant["route"] == "model":
        plants, nominal, own = _model_family(plant, where / "plant")
    else:
        plants, nominal = _family(plant, where / "plant", p.parent)
    if own is not None and "disturbance" not in values:
        # the model's own disturbance path, one P2 per plant (same parameters)
        p2 = PlantFamily.from_transfer_functions(own)
    if "disturbance" in values:
        dist, _ = _family(values["disturbance"], where / "disturbance", p.parent)
        plants, p2 = pair_plants(plants, dist)
    family = PlantFamily.from_transfer_functions(plants, nominal=nominal)
    specs = _specs(values["specs"], p2, where / "specs")
    des = values["design"]
    _check_bound_work(p.name, len(family), len(des["frequencies"])
                      + len(des["extra_frequencies"]), len(specs))
    loop = values["loop"]
    if rig is None and "rig" in loop:
        rig = _file_rig(loop["rig"], p.parent, where / "loop" / "rig")
    rate = loop_rate(loop, rig, where)
    ctrl = dict(values["controller"])
    thesis_g = ctrl.pop("thesis", None)
    own_g = ctrl.pop("G", None)
    pf = values["prefilter"]
    for key, lib in (("controller", thesis_g), ("prefilter", pf.get("thesis"))):
        if lib is not None:
            _library_tf(lib, where / key / "thesis")
    try:
        d = DesignProblem.from_parts(family, specs, des["frequencies"], ctrl, nominal=nominal,
                              prefilter_structure=pf["structure"],
                              extra_frequencies=des["extra_frequencies"],
                              name=values.get("name", p.stem),
                              description=values["description"], seed=des["seed"],
                              maxiter=des["maxiter"], dense_ratio=des["dense_ratio"],
                              sample_rate=rate or None, delay=loop.get("delay", 0.0))
    except ConfigError:
        raise
    except HydroqftError as exc:
        raise ConfigError(f"{p.name}: {exc}") from None
    bwlo = tuple(s.get("bounds_w_lo") for s in values["specs"])
    return dataclasses.replace(d, thesis_G=thesis_g, thesis_F=pf.get("thesis"),
                               bounds_w_lo=bwlo, disturbance_tfs=tuple(dist), path=str(p),
                               raw=raw, G=own_g, F=pf.get("F"))


def as_design(problem: DesignProblem | str | os.PathLike) -> DesignProblem:
    """A :class:`~hydroqft.qft.problem.DesignProblem` as it is, or the design file loaded by
    :func:`load_design`.

    Parameters
    ----------
    problem : DesignProblem, str or path-like
        A design problem, a design file path or a shipped design's name.

    Returns
    -------
    DesignProblem
    """
    return problem if isinstance(problem, DesignProblem) else load_design(problem)
