"""QFT design files (TOML): load a design problem, analyse a given design or run one.

A design file states the plant family, the specifications, the design
frequencies, the controller and prefilter structures and, optionally, the
thesis's own controller and prefilter (by :mod:`hydroqft.control.library`
name).  Shipped files (``hydroqft/qft/data``): ``force_nonlinear``,
``position``, ``force_linear``.  Schema::

    name = "force_nonlinear"
    description = "..."

    [plant]                       # form "alpha":     a1 / ((s + a2)(s + a3))
    # or: file = "force_family.toml" (a family file of `hydroqft equivalent --out`)
    # or: model = "force_linear" (4.18), box = "4.1", uncertain = [...], sampling, n
    #     (n: a count or {symbol = count}); its disturbance path (4.20) gives P2
    form = "alpha"                # form "quadratic": a1 / (s^2 + a2 s + a3)
    sampling = "grid"             # grid | vertices | edges | random
    n = 3
    a1 = [1.7e4, 2.59e5]          # [low, high] or a fixed number
    a2 = [-0.0025, 0.048]
    a3 = [17.3, 45.6]
    nominal = {a1 = ..., ...}     # optional, default the box centre
    # or: tfs = [{num = [...], den = [...]}, ...] with nominal = <index>

    [disturbance]                 # optional: P2 family for input_disturbance specs
    form = "quadratic"            # (same keys as [plant]); every plant is paired
    ...                           # with every disturbance plant (independent ranges)

    [[specs]]
    kind = "stability"            # stability | sensitivity | input_disturbance |
    M = 1.4                       # tracking | control_effort | sensor_noise
    # weights: number, library name, {num, den} or {gain, integrators, zeros,
    # poles, complex_zeros, complex_poles} (normalized form); w_lo / w_hi optional
    # tracking: Tu, Tl; input_disturbance: W (+ disturbance = false to use P2 = P)
    # bounds_w_lo: lowest frequency at which design() computes this spec's bound
    # (verification always checks the spec's full range)

    [design]
    frequencies = [...]           # design frequencies (rad/s)
    extra_frequencies = [...]     # optional, bound frequencies used by design() only
    dense_ratio = 1.1             # optional: design() also bounds a geometric grid of this
                                  # ratio from max(frequencies)/100 to 10 max(frequencies)
                                  # (resonances cannot slip between bound frequencies);
                                  # 0 turns it off
    seed = 0
    output_unit = "N"             # optional, for figures (qft design --out)

    [controller]                  # structure of G (see ControllerStructure)
    integrators = 1
    real_zeros = 2
    complex_poles = 1
    thesis = "G_4.54"

    [prefilter]
    structure = "2 real poles"    # see hydroqft.qft.prefilter.STRUCTURES
    thesis = "F_4.55"

:func:`analyze` verifies a controller/prefilter pair (default the thesis's)
over the family with :func:`hydroqft.qft.analysis.verify`; :func:`design`
computes the bounds, shapes the loop (:func:`~hydroqft.qft.loopshaping.shape_loop`),
fits the prefilter and then verifies the result the same way.  Both return
the same JSON-ready keys; the verdict is always the verification's.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, normalized
from hydroqft.qft.analysis import nominal_stability, verify
from hydroqft.qft.bounds import compute_bounds
from hydroqft.qft.loopshaping import ControllerStructure, DirectChecks, shape_loop
from hydroqft.qft.prefilter import STRUCTURES, fit_prefilter, prefilter_band
from hydroqft.qft.specs import (
    ControlEffort,
    InputDisturbance,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Tracking,
)
from hydroqft.qft.templates import PlantFamily

__all__ = ["DATA_DIR", "Design", "analyze", "available_designs", "design", "load_design",
           "with_family"]

DATA_DIR = Path(__file__).resolve().parent / "data"

_FORMS = {
    "alpha": (("a1", "a2", "a3"), "a1 / ((s + a2)(s + a3))"),
    "quadratic": (("a1", "a2", "a3"), "a1 / (s^2 + a2 s + a3)"),
}


def _form_tf(form: str, a1: float, a2: float, a3: float) -> TransferFunction:
    if form == "alpha":
        return TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3]))
    return TransferFunction([a1], [1.0, a2, a3])


#: linear plant models a design file can sample over an uncertainty box:
#: name -> (plant, its own input-disturbance plant), both f(**coefficients)
def _linear_models():
    from hydroqft.plant import linearized as lin

    return {"force_linear": (lin.force_plant, lin.force_disturbance_plant)}


def _model_family(sec: Mapping, what: str):
    """(plants, nominal, own disturbance plants) of a ``[plant] model = ...`` table."""
    from hydroqft.params.uncertainty import load_box

    allowed = {"model", "box", "uncertain", "sampling", "n", "seed"}
    if set(sec) - allowed:
        raise HydroqftError(f"{what}: unknown keys {sorted(set(sec) - allowed)} for a model "
                            f"family; use {sorted(allowed)}")
    models = _linear_models()
    name = sec["model"]
    if name not in models:
        raise HydroqftError(f"{what}.model {name!r} unknown; use one of {sorted(models)}")
    make_p, make_d = models[name]
    try:
        box = load_box(str(sec.get("box", "4.1")))
    except Exception as exc:
        raise HydroqftError(f"{what}.box: {exc}") from None
    entries = box.entries
    uncertain = list(sec.get("uncertain", list(entries)))
    unknown = [u for u in uncertain if u not in entries]
    if unknown:
        raise HydroqftError(f"{what}.uncertain: {unknown} not in the box; use some of "
                            f"{sorted(entries)}")
    fixed = {k: e.nominal for k, e in entries.items() if k not in uncertain}
    ranges = {k: (entries[k].low, entries[k].high) for k in uncertain}
    n = sec.get("n", 3)
    if isinstance(n, Mapping):
        if set(n) - set(uncertain):
            raise HydroqftError(f"{what}.n: unknown parameters {sorted(set(n) - set(uncertain))}")
        n = [int(n.get(k, 2)) for k in uncertain]

    from hydroqft.qft.templates import ParameterBox

    pbox = ParameterBox(ranges)
    sampling = sec.get("sampling", "grid")
    if sampling == "grid":
        points = pbox.grid(n)
    elif sampling == "vertices":
        points = pbox.vertices()
    elif sampling == "edges":
        points = pbox.edges(int(n))
    elif sampling == "random":
        points = pbox.random(int(n), sec.get("seed"))
    else:
        raise HydroqftError(f"{what}.sampling {sampling!r} unknown; use grid, vertices, "
                            "edges or random")
    plants = [make_p(**fixed, **pt) for pt in points]
    dist = [make_d(**fixed, **pt) for pt in points]
    nominal = make_p(**{k: e.nominal for k, e in entries.items()})
    return plants, nominal, dist


def available_designs() -> list[str]:
    """Names of the design files shipped with hydroqft."""
    return sorted(p.stem for p in DATA_DIR.glob("*.toml"))


@dataclass(frozen=True, eq=False)
class Design:
    """A loaded design problem (see the module docstring for the file format)."""

    name: str
    description: str
    family: PlantFamily
    nominal: TransferFunction
    specs: tuple
    omega: np.ndarray
    extra_omega: np.ndarray
    structure: ControllerStructure
    prefilter_structure: str
    thesis_G: str | None = None
    thesis_F: str | None = None
    tracking: Tracking | None = None
    seed: int = 0
    maxiter: int = 150
    dense_ratio: float = 1.1
    bounds_w_lo: tuple = ()
    disturbance_tfs: tuple = ()
    path: str | None = None
    raw: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_parts(cls, family, specs, frequencies, structure, *, nominal=None,
                   prefilter_structure: str = "2 real poles", extra_frequencies=(),
                   name: str = "design", description: str = "", seed: int = 0,
                   maxiter: int = 150, dense_ratio: float = 1.1) -> Design:
        """A design problem from Python objects (the notebook route; same meaning as the
        TOML keys): ``family`` a :class:`PlantFamily` of transfer functions (or a list of
        hydroqft / python-control transfer functions), ``specs`` spec objects,
        ``frequencies`` the design frequencies, ``structure`` a
        :class:`ControllerStructure` or a mapping such as ``{"integrators": 1,
        "real_zeros": 2, "complex_poles": 1}``; ``nominal`` defaults to the family's."""
        from hydroqft.lti.transfer import as_transfer_function

        if not isinstance(family, PlantFamily):
            family = PlantFamily.from_transfer_functions(list(family))
        if family.transfer_functions is None:
            raise HydroqftError("Design.from_parts needs a family of transfer functions "
                                "(the nominal-stability check needs P0 as a rational TF)")
        nominal = (family.nominal_plant if nominal is None
                   else as_transfer_function(nominal, "nominal"))
        specs = tuple(specs)
        if not specs:
            raise HydroqftError("no specifications given; pass at least one spec")
        omega = _freqs(frequencies, "frequencies")
        dense_ratio = _check_problem(specs, omega, prefilter_structure, dense_ratio)
        st = (structure if isinstance(structure, ControllerStructure)
              else ControllerStructure.from_mapping(structure))
        return cls(name=name, description=description, family=family, nominal=nominal,
                   specs=specs, omega=omega,
                   extra_omega=_freqs(list(extra_frequencies), "extra_frequencies"),
                   structure=st, prefilter_structure=prefilter_structure,
                   tracking=next((sp for sp in specs if isinstance(sp, Tracking)), None),
                   seed=int(seed), maxiter=int(maxiter), dense_ratio=dense_ratio,
                   bounds_w_lo=(None,) * len(specs))


# --------------------------------------------------------------------------- parsing
def _library_tf(name: str) -> TransferFunction:
    from hydroqft.control.library import get

    try:
        return get(name)
    except Exception as exc:  # ScenarioError -> HydroqftError with the design context
        raise HydroqftError(str(exc)) from None


def _tf(value, what: str):
    """A weight/TF: number, library name, {num, den} or normalized-form table."""
    if isinstance(value, bool):
        raise HydroqftError(f"{what}: expected a number or a transfer function, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        return _library_tf(value)
    if isinstance(value, Mapping):
        if "num" in value or "den" in value:
            if set(value) - {"num", "den"}:
                raise HydroqftError(f"{what}: a {{num, den}} table takes no other keys")
            try:
                return TransferFunction(value["num"], value["den"])
            except KeyError as exc:
                raise HydroqftError(f"{what}: give both num and den") from exc
        keys = {"gain", "integrators", "zeros", "poles", "complex_zeros", "complex_poles",
                "differentiators"}
        if set(value) - keys:
            raise HydroqftError(f"{what}: unknown keys {sorted(set(value) - keys)}; use "
                                f"num/den or {sorted(keys)}")
        kw = dict(value)
        try:
            return normalized(float(kw.pop("gain", 1.0)), **kw)
        except (TypeError, ValueError) as exc:
            raise HydroqftError(f"{what}: {exc}") from None
    raise HydroqftError(f"{what}: expected a number, a library name, {{num, den}} or a "
                        "normalized-form table")


def _paired(plants: list, dist: list) -> tuple[list, PlantFamily]:
    """Every plant with every disturbance plant (independent ranges): (plants, P2 family)."""
    p2 = PlantFamily.from_transfer_functions([q for _ in plants for q in dist])
    return [pl for pl in plants for _ in dist], p2


def _check_problem(specs, omega: np.ndarray, prefilter_structure: str, dense_ratio,
                   where: str = "") -> float:
    """Checks shared by design files and :meth:`Design.from_parts`; returns dense_ratio."""
    if omega.size == 0:
        raise HydroqftError(f"{where}no design frequencies; give at least one")
    for w in omega:
        if not any(sp.w_lo <= w <= sp.w_hi for sp in specs):
            raise HydroqftError(f"{where}design frequency {w:g} rad/s is outside the "
                                "frequency range of every spec; remove it or widen a spec's "
                                "w_lo/w_hi")
    if prefilter_structure not in STRUCTURES:
        raise HydroqftError(f"{where}prefilter structure {prefilter_structure!r} unknown; use "
                            f"one of {list(STRUCTURES)}")
    if (isinstance(dense_ratio, bool) or not isinstance(dense_ratio, (int, float))
            or not (dense_ratio == 0 or 1.0 < dense_ratio <= 10.0)):
        raise HydroqftError(f"{where}dense_ratio must be 0 (off) or a number in (1, 10]")
    return float(dense_ratio)


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise HydroqftError(f"{path}: invalid TOML: {exc}") from None


def _family(sec: Mapping, what: str, base: Path | None = None
            ) -> tuple[list[TransferFunction], TransferFunction]:
    """(plants, nominal) of a [plant]/[disturbance] table."""
    if "file" in sec:
        if set(sec) - {"file", "nominal"}:
            raise HydroqftError(f"{what}: a family file table takes only file (and nominal)")
        fp = Path(str(sec["file"]))
        if not fp.is_absolute() and base is not None:
            fp = base / fp
        if not fp.exists():
            raise HydroqftError(f"{what}.file {sec['file']!s} not found (paths are relative "
                                "to the design file); write one with `hydroqft equivalent "
                                "KIND --out DIR`")
        doc = _read_toml(fp)
        if "tfs" not in doc:
            raise HydroqftError(f"{fp}: not a plant family file (no [[tfs]])")
        sub = {"tfs": doc["tfs"], "nominal": sec.get("nominal", doc.get("nominal", 0))}
        return _family(sub, f"{what} ({fp.name})")
    if "tfs" in sec:
        tfs = [_tf(t, f"{what}.tfs[{k}]") for k, t in enumerate(sec["tfs"])]
        if not tfs or not all(isinstance(t, TransferFunction) for t in tfs):
            raise HydroqftError(f"{what}.tfs must be a non-empty list of {{num, den}} tables")
        nom = sec.get("nominal", 0)
        if isinstance(nom, bool) or not isinstance(nom, int) or not -len(tfs) <= nom < len(tfs):
            raise HydroqftError(f"{what}.nominal must be an index into tfs")
        return tfs, tfs[nom]
    form = sec.get("form", "alpha")
    if form not in _FORMS:
        raise HydroqftError(f"{what}.form {form!r} unknown; use one of {sorted(_FORMS)} "
                            "or give tfs")
    names = _FORMS[form][0]
    fixed, box = {}, {}
    for n in names:
        if n not in sec:
            raise HydroqftError(f"{what}: parameter {n} of {_FORMS[form][1]} missing")
        v = sec[n]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            fixed[n] = float(v)
        elif isinstance(v, list) and len(v) == 2:
            box[n] = (float(v[0]), float(v[1]))
        else:
            raise HydroqftError(f"{what}.{n} must be a number or [low, high]")

    def make(**p):
        return _form_tf(form, **fixed, **p)

    nom = sec.get("nominal")
    if nom is not None and not isinstance(nom, Mapping):
        raise HydroqftError(f"{what}.nominal must be a table of parameter values")
    if not box:
        tf = make()
        return [tf], (make(**{k: v for k, v in nom.items() if k not in fixed})
                      if nom else tf)
    fam = PlantFamily.from_box(make, box, sampling=sec.get("sampling", "grid"),
                               n=sec.get("n", 3), seed=sec.get("seed"))
    center = {k: 0.5 * (a + b) for k, (a, b) in box.items()}
    if nom:
        unknown = set(nom) - set(box) - set(fixed)
        if unknown:
            raise HydroqftError(f"{what}.nominal: unknown parameters {sorted(unknown)}")
        center.update({k: float(v) for k, v in nom.items() if k in box})
    return fam.transfer_functions, make(**center)


_SPEC_KEYS = {"kind", "M", "W", "weight", "Tu", "Tl", "w_lo", "w_hi", "disturbance", "name",
              "bounds_w_lo"}


def _specs(items, p2_family) -> list:
    out = []
    for i, s in enumerate(items):
        what = f"specs[{i}]"
        if not isinstance(s, Mapping) or "kind" not in s:
            raise HydroqftError(f"{what} needs a kind")
        unknown = set(s) - _SPEC_KEYS
        if unknown:
            raise HydroqftError(f"{what}: unknown keys {sorted(unknown)}")
        kw = {k: float(s[k]) for k in ("w_lo", "w_hi") if k in s}
        kind = s["kind"]
        wt = s.get("M", s.get("W", s.get("weight")))
        if kind == "tracking":
            if "Tu" not in s or "Tl" not in s:
                raise HydroqftError(f"{what}: tracking needs Tu and Tl")
            out.append(Tracking(Tu=_tf(s["Tu"], f"{what}.Tu"), Tl=_tf(s["Tl"], f"{what}.Tl"),
                                **kw))
            continue
        if wt is None:
            raise HydroqftError(f"{what}: {kind} needs M (or W / weight)")
        w = _tf(wt, f"{what}.weight")
        if kind == "stability":
            out.append(RobustStability(M=w, **kw))
        elif kind == "sensitivity":
            out.append(Sensitivity(M=w, **kw))
        elif kind == "input_disturbance":
            use = s.get("disturbance", True)
            out.append(InputDisturbance(W=w, disturbance_plant=p2_family if use else None,
                                        **kw))
        elif kind == "control_effort":
            out.append(ControlEffort(W=w, **kw))
        elif kind == "sensor_noise":
            out.append(SensorNoise(W=w, **kw))
        else:
            raise HydroqftError(f"{what}: unknown kind {kind!r}; use stability, sensitivity, "
                                "input_disturbance, tracking, control_effort or sensor_noise")
    if not out:
        raise HydroqftError("design file has no [[specs]]")
    return out


def _freqs(v, what: str) -> np.ndarray:
    w = np.asarray(v if v is not None else [], dtype=float)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise HydroqftError(f"{what} must be a list of frequencies > 0 (rad/s)")
    return np.unique(w)


def load_design(path_or_name) -> Design:
    """Load a design file by path or by shipped name (e.g. ``"force_nonlinear"``)."""
    p = Path(os.fspath(path_or_name))
    if not p.suffix and not p.exists():
        p = DATA_DIR / f"{p.name}.toml"
    if not p.exists():
        raise HydroqftError(f"design file {path_or_name!s} not found; shipped designs: "
                            f"{', '.join(available_designs())}")
    raw = _read_toml(p)
    if "plant" not in raw:
        raise HydroqftError(f"{p}: no [plant] table")
    p2 = None
    dist: list = []
    own = None
    if "model" in raw["plant"]:
        plants, nominal, own = _model_family(raw["plant"], "plant")
    else:
        plants, nominal = _family(raw["plant"], "plant", p.parent)
    if own is not None and "disturbance" not in raw:
        # the model's own disturbance path, one P2 per plant (same parameters)
        p2 = PlantFamily.from_transfer_functions(own)
    if "disturbance" in raw:
        dist, _ = _family(raw["disturbance"], "disturbance", p.parent)
        plants, p2 = _paired(plants, dist)
    family = PlantFamily.from_transfer_functions(plants, nominal=nominal)
    specs = _specs(raw.get("specs", []), p2)
    des = raw.get("design", {})
    omega = _freqs(des.get("frequencies"), "design.frequencies")
    extra = _freqs(des.get("extra_frequencies", []), "design.extra_frequencies")
    ctrl = dict(raw.get("controller", {}))
    thesis_G = ctrl.pop("thesis", None)
    structure = ControllerStructure.from_mapping(ctrl)
    pf = dict(raw.get("prefilter", {}))
    thesis_F = pf.pop("thesis", None)
    pstruct = pf.pop("structure", "2 real poles")
    dense_ratio = _check_problem(specs, omega, pstruct, des.get("dense_ratio", 1.1),
                                 f"{p.name}: ")
    for lib in (thesis_G, thesis_F):
        if lib is not None:
            _library_tf(lib)
    tracking = next((s for s in specs if isinstance(s, Tracking)), None)
    bwlo = tuple(None if "bounds_w_lo" not in s else float(s["bounds_w_lo"])
                 for s in raw.get("specs", []))
    return Design(name=str(raw.get("name", p.stem)), description=str(raw.get("description", "")),
                  family=family, nominal=nominal, specs=tuple(specs), omega=omega,
                  extra_omega=extra, structure=structure, prefilter_structure=pstruct,
                  thesis_G=thesis_G, thesis_F=thesis_F, tracking=tracking,
                  seed=int(des.get("seed", 0)), maxiter=int(des.get("maxiter", 150)),
                  dense_ratio=dense_ratio,
                  bounds_w_lo=bwlo, disturbance_tfs=tuple(dist), path=str(p), raw=raw)


def _median_member(tfs: list[TransferFunction], omega: np.ndarray) -> int:
    """Index of the plant closest (log magnitude and phase) to the family's median response."""
    r = np.array([t.freqresp(omega) for t in tfs])
    feat = np.concatenate([20.0 * np.log10(np.abs(r)), np.unwrap(np.angle(r), axis=1)
                           * (20.0 / np.pi)], axis=1)
    return int(np.argmin(np.sum((feat - np.median(feat, axis=0)) ** 2, axis=1)))


def with_family(design: Design | str | os.PathLike, plants, *, nominal=None,
                disturbance=None, name: str | None = None) -> Design:
    """The design problem of ``design`` over another plant family (same specs, frequencies,
    structures).

    ``plants``: transfer functions (for example ``EquivalentFamily.transfer_functions``)
    or a :class:`PlantFamily` of them; ``nominal``: a transfer function, an index into
    ``plants`` or ``None`` (the member closest to the family's median frequency response at
    the design frequencies).  ``disturbance``: the ``P2`` family of input-disturbance specs
    (default: the design file's); as in :func:`load_design`, every plant is paired with
    every disturbance plant.
    """
    from hydroqft.lti.transfer import as_transfer_function, is_control_system

    d = _as_design(design)
    if isinstance(plants, PlantFamily):
        plants = plants.transfer_functions or []
    plants = [as_transfer_function(t, f"with_family: plant {k}")
              for k, t in enumerate(list(plants))]
    if not plants:
        raise HydroqftError("with_family: plants must be a non-empty list of transfer "
                            "functions")
    if is_control_system(nominal):
        nominal = as_transfer_function(nominal, "with_family: nominal")
    if disturbance is not None:
        disturbance = [as_transfer_function(t, f"with_family: disturbance plant {k}")
                       for k, t in enumerate(list(disturbance))]
    if nominal is None:
        nominal = plants[_median_member(plants, d.omega)]
    elif not isinstance(nominal, TransferFunction):
        if isinstance(nominal, bool) or not isinstance(nominal, (int, np.integer)) \
                or not -len(plants) <= int(nominal) < len(plants):
            raise HydroqftError("with_family: nominal must be a TransferFunction or an index "
                                "into plants")
        nominal = plants[int(nominal)]
    dist = list(d.disturbance_tfs if disturbance is None else disturbance)
    if disturbance is not None and (not dist or not all(isinstance(t, TransferFunction)
                                                        for t in dist)):
        raise HydroqftError("with_family: disturbance must be a non-empty list of "
                            "TransferFunction")
    p2 = None
    if dist:
        plants, p2 = _paired(plants, dist)
    specs = tuple(dataclasses.replace(s, disturbance_plant=p2)
                  if isinstance(s, InputDisturbance) and s.disturbance_plant is not None
                  else s for s in d.specs)
    family = PlantFamily.from_transfer_functions(plants, nominal=nominal)
    tracking = next((s for s in specs if isinstance(s, Tracking)), None)
    return dataclasses.replace(d, name=name or d.name, family=family, nominal=nominal,
                               specs=specs, tracking=tracking, disturbance_tfs=tuple(dist))


# --------------------------------------------------------------------------- running
def _tf_json(tf: TransferFunction | None):
    if tf is None:
        return None
    return {"num": [float(v) for v in tf.num_coeffs], "den": [float(v) for v in tf.den_coeffs],
            "normalized": str(tf)}


def _report(d: Design, G: TransferFunction, F: TransferFunction | None, source: str) -> dict:
    res = verify(d.family, G, F, d.specs)
    nom = nominal_stability(d.nominal, G)
    stab = res.stability
    return {
        "design": d.name,
        "source": source,
        "controller": _tf_json(G),
        "prefilter": _tf_json(F),
        "nominal_stable": bool(nom.ok),
        "family_stable": None if stab is None else bool(stab.stable),
        "satisfied": bool(res.satisfied),
        "ok": bool(res.ok),
        "specs": res.to_json(),
    }


def _as_design(d) -> Design:
    return d if isinstance(d, Design) else load_design(d)


def analyze(design: Design | str | os.PathLike, G: TransferFunction | None = None,
            F: TransferFunction | None = None) -> dict:
    """Verify ``G``/``F`` (default the design file's thesis pair) over the family.

    Returns ``{design, source, controller, prefilter, nominal_stable,
    family_stable, satisfied, ok, specs}``; ``controller``/``prefilter`` are
    ``{num, den, normalized}`` (descending powers), ``specs`` the list of
    ``{name, satisfied, worst_margin_db, worst_frequency}`` of
    :meth:`VerificationResult.to_json`.
    """
    from hydroqft.lti.transfer import as_transfer_function

    d = _as_design(design)
    source = "given"
    G = None if G is None else as_transfer_function(G, "G")
    F = None if F is None else as_transfer_function(F, "F")
    if G is None:
        if d.thesis_G is None:
            raise HydroqftError(f"design {d.name!r} names no thesis controller; pass G")
        G = _library_tf(d.thesis_G)
        source = "thesis"
    if F is None and d.thesis_F is not None and source == "thesis":
        F = _library_tf(d.thesis_F)
    return _report(d, G, F, source)


#: prefilter structures tried after the design file's own, simplest first
_PREFILTER_FALLBACK = ("2 real poles", "1 zero 2 poles", "3 real poles", "1 zero 3 poles")
#: step (dB) by which design() narrows the tracking band when no prefilter fits
TRACKING_SLACK_STEP_DB = 0.25
#: tracking spread design() leaves unused from the start (``Tracking.slack_db``, bounds
#: only; at most half the allowed spread): room for the prefilter between grid points
TRACKING_SAFETY_DB = 0.05


def _tightened(specs, slack_db: float):
    """Tracking specs whose bounds ask for ``slack_db`` less spread (see ``Tracking``)."""
    if slack_db <= 0:
        return list(specs)
    return [dataclasses.replace(s, slack_db=slack_db) if isinstance(s, Tracking) else s
            for s in specs]


def _local_minima(check, limit: int = 4) -> list[float]:
    """Up to ``limit`` frequencies of the deepest local minima of a failed check's margin."""
    m = np.min(check.margin_db, axis=1)
    w = check.omega
    idx = [i for i in range(m.size) if m[i] < 0
           and (i == 0 or m[i] <= m[i - 1]) and (i == m.size - 1 or m[i] <= m[i + 1])]
    idx.sort(key=lambda i: m[i])
    return [float(w[i]) for i in idx[:limit]]


def _fit_prefilter(d: Design, G: TransferFunction, w_band: np.ndarray):
    band = prefilter_band(d.family, G, d.tracking.Tu, d.tracking.Tl, w_band)
    order = [d.prefilter_structure] + [s for s in _PREFILTER_FALLBACK
                                       if s != d.prefilter_structure]
    best = None
    for st in order:
        fit = fit_prefilter(band, structure=st)
        if fit.feasible:
            return band, fit
        if best is None or fit.worst_margin_db > best.worst_margin_db:
            best = fit
    return band, best


def design(design: Design | str | os.PathLike, *, seed: int | None = None,
           maxiter: int | None = None, refine_rounds: int = 5) -> dict:
    """Bounds -> loop shaping -> prefilter fit -> :func:`verify`, refined until verified.

    Bounds are exact only at their frequencies, so a loop can still violate a spec
    between them (near a lightly damped disturbance resonance, say).  After each round
    the result is verified on the dense grid; the deepest violations of each failed
    spec are added to the bound frequencies and the loop is re-shaped from the previous
    optimum (at most ``refine_rounds`` times).  When the tracking band is wide enough
    but no prefilter of the file's structure fits it, the other structures of
    :data:`_PREFILTER_FALLBACK` are tried; if none fits, the best prefilter found is fixed
    and the loop is re-shaped with exact ``|F T_k|`` checks at the violated frequencies
    (it adapts its closed-loop shape to that ``F``); from the third round on the tracking
    band is also narrowed by :data:`TRACKING_SLACK_STEP_DB` per round, which gives the
    prefilter room.  Same keys as :func:`analyze`; the extra key ``optimizer`` holds the
    shaper's and prefilter fit's own view and the ``rounds``.  The verdict
    (``satisfied``, ``ok``, ``specs``) comes from the dense-grid verification only.
    """
    from hydroqft.qft.analysis import default_verification_grid

    d = _as_design(design)
    seed = d.seed if seed is None else seed
    maxiter = d.maxiter if maxiter is None else maxiter
    w_dense = np.empty(0)
    if d.dense_ratio > 0:
        wmax = float(d.omega.max())
        n = int(np.ceil(np.log(1000.0) / np.log(d.dense_ratio))) + 1
        w_dense = np.geomspace(wmax / 100.0, 10.0 * wmax, n)
    w_bounds = np.unique(np.concatenate([d.omega, d.extra_omega, w_dense]))
    specs0 = [s if lo is None else dataclasses.replace(s, w_lo=max(s.w_lo, lo))
              for s, lo in zip(d.specs, d.bounds_w_lo, strict=True)]
    w_band = default_verification_grid(800)
    slack = TRACKING_SAFETY_DB
    x0 = None
    rounds = []
    w_direct = np.empty(0)
    F_direct = None
    bounds = None
    best = None

    def quality(res):
        worst = min((c.worst_margin_db for c in res.checks), default=np.inf)
        return (bool(res.ok), float(worst))

    for rnd in range(refine_rounds + 1):
        specs_r = _tightened(specs0, slack)
        if bounds is None or rounds[-1]["tracking_slack_db"] != slack:
            bounds = compute_bounds(d.family, specs_r, w_bounds)
        direct = None
        if w_direct.size:
            direct = DirectChecks(d.family, specs_r, w_direct, F=F_direct)
        kw = dict(seed=seed, maxiter=maxiter, w_hf=10.0 * float(d.omega.max()), direct=direct)
        shaped = shape_loop(bounds, d.nominal, d.structure, x0=x0, polish_only=x0 is not None,
                            **kw)
        if x0 is not None and not shaped.feasible:      # polish not enough: search again
            shaped = shape_loop(bounds, d.nominal, d.structure, x0=x0, **kw)
        G, F, fit, band = shaped.G, None, None, None
        if d.tracking is not None:
            band, fit = _fit_prefilter(d, G, w_band)
            F = fit.F
        res = verify(d.family, G, F, d.specs)
        rounds.append({"round": rnd, "bound_frequencies": int(w_bounds.size),
                       "direct_frequencies": int(w_direct.size),
                       "prefilter_fixed": F_direct is not None,
                       "tracking_slack_db": slack, "loop_feasible": bool(shaped.feasible),
                       "violated": res.violated})
        if best is None or quality(res) > best[0]:
            best = (quality(res), shaped, G, F, fit)
        if res.ok or rnd == refine_rounds:
            break
        if not shaped.feasible:
            if F_direct is None:
                break       # the bounds themselves cannot be met: more frequencies won't help
            # the loop cannot follow that fixed prefilter: back to spread checks + slack
            F_direct = None
            slack += TRACKING_SLACK_STEP_DB
            x0 = best[1].x
            continue
        add: list[float] = []
        for c in res.checks:
            if c.satisfied:
                continue
            if c.kind == "tracking" and band is not None:
                bad = band.infeasible_frequencies
                if bad.size:        # the loop lets the closed loops spread too much there
                    add.extend(float(w) for w in bad[np.argsort(band.width_db[~band.feasible])]
                               [:4])
                else:               # no prefilter of the structures fits the band's shape:
                    F_direct = F    # let the loop adapt its shape to the best F found
                    add.extend(_local_minima(c))
                    if rnd >= 2:
                        slack += TRACKING_SLACK_STEP_DB
            else:
                add.extend(_local_minima(c))
        new = np.setdiff1d(np.asarray(add, dtype=float), w_direct)
        if new.size == 0 and rounds[-1]["tracking_slack_db"] == slack:
            break
        w_direct = np.unique(np.concatenate([w_direct, new]))
        x0 = shaped.x
    _, shaped, G, F, fit = best
    out = _report(d, G, F, "design")
    out["optimizer"] = {
        "loop": shaped.to_json(),
        "prefilter_fit": None if fit is None else {
            "feasible": bool(fit.feasible), "worst_margin_db": float(fit.worst_margin_db),
            "binding_frequency": float(fit.binding_frequency), "F": str(fit.F),
            "structure": fit.structure},
        "rounds": rounds,
    }
    return out
