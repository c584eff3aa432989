"""The QFT engine's split: problem, file, result, refinement settings, no module circle.

The refinement takes one :class:`RefinementSettings`; ``design()``'s keywords build it.
The old names (``Design``, the module constants) keep working with a warning.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import numpy as np
import pytest

import hydroqft
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.qft.design import design, with_family
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.refine import RefinementSettings
from hydroqft.qft.specs import RobustStability, Sensitivity

QFT = Path(hydroqft.__file__).resolve().parent / "qft"
#: modules left out of the circle scan (none: the one verifier, qft/verify.py, has landed)
_IN_PROGRESS: set[str] = set()


def _problem(maxiter: int = 8) -> DesignProblem:
    """Two plants k/(s (s+1)(s+2)) (not a grid: no template refinement), margins 0 dB (no
    fall-back round): a design of exactly 1 + refine_rounds rounds at most."""
    plants = [TransferFunction([k], [1.0, 3.0, 2.0, 0.0]) for k in (1.0, 2.0)]
    specs = [RobustStability(M=1.3, required_margin_db=0.0),
             Sensitivity(M=0.3, w_hi=0.3, required_margin_db=0.0)]
    return DesignProblem.from_parts(plants, specs, [0.1, 0.3, 1.0], {"integrators": 1,
                                                                   "real_zeros": 1},
                                    maxiter=maxiter)


def _coefficients(r) -> list[list[float]]:
    return [list(r.controller.num_coeffs), list(r.controller.den_coeffs)]


# ------------------------------------------------------------------------------ settings
def test_settings_defaults_are_the_old_module_constants():
    """The values design() used before the settings object (docs/qft.md names them)."""
    s = RefinementSettings()
    assert (s.refine_rounds, s.tracking_slack_step_db, s.tracking_safety_db, s.research_db,
            s.template_gap_db, s.max_adequacy_plants, s.max_template_refinements,
            s.prefilter_band_points) == (5, 0.25, 0.05, 0.1, 0.02, 5000, 3, 800)
    assert s.prefilter_fallback == ("2 real poles", "1 zero 2 poles", "3 real poles",
                                    "1 zero 3 poles", "complex poles", "1 pole complex poles")
    assert s.seed is None and s.maxiter is None
    with pytest.raises(Exception, match="frozen|cannot assign"):
        s.refine_rounds = 1


@pytest.mark.parametrize("kw, match", [
    ({"refine_rounds": -1}, "refine_rounds"), ({"refine_rounds": 1.5}, "refine_rounds"),
    ({"seed": True}, "seed"), ({"maxiter": 0}, "maxiter"),
    ({"research_db": -0.1}, "research_db"), ({"template_gap_db": float("nan")}, "template"),
    ({"prefilter_fallback": ("lead-lag",)}, "lead-lag"),
    ({"max_adequacy_plants": 0}, "max_adequacy_plants")])
def test_settings_refuse_bad_values_by_name(kw, match):
    with pytest.raises(HydroqftError, match=match):
        RefinementSettings(**kw)


@pytest.mark.parametrize("name, value", [
    ("TRACKING_SLACK_STEP_DB", 0.25), ("TRACKING_SAFETY_DB", 0.05), ("RESEARCH_DB", 0.1),
    ("TEMPLATE_GAP_DB", 0.02), ("MAX_ADEQUACY_PLANTS", 5000),
    ("MAX_TEMPLATE_REFINEMENTS", 3)])
def test_old_module_constants_warn_and_give_the_defaults(name, value):
    mod = importlib.import_module("hydroqft.qft.design")
    with pytest.warns(DeprecationWarning, match="RefinementSettings"):
        assert getattr(mod, name) == value


def test_keywords_build_the_settings_and_override_them():
    """design(seed=, maxiter=, refine_rounds=) is design(settings=...) with those fields;
    a keyword given beside settings wins over the settings' field."""
    p = _problem()
    by_kw = design(p, seed=3, maxiter=6, refine_rounds=0)
    by_settings = design(p, settings=RefinementSettings(seed=3, maxiter=6, refine_rounds=0))
    both = design(p, refine_rounds=0, settings=RefinementSettings(seed=3, maxiter=6,
                                                                  refine_rounds=4))
    assert _coefficients(by_kw) == _coefficients(by_settings) == _coefficients(both)
    assert len(by_kw.optimizer.rounds) == len(both.optimizer.rounds) == 1
    assert [r.to_json() for r in by_kw.optimizer.rounds] == \
        [r.to_json() for r in by_settings.optimizer.rounds]


def test_seed_none_takes_the_problems_seed():
    p = _problem()
    a = design(p, refine_rounds=0)                           # the problem's seed, 0
    b = design(p, settings=RefinementSettings(seed=0, refine_rounds=0))
    assert _coefficients(a) == _coefficients(b)


def test_rounds_follow_refine_rounds():
    """At most 1 + refine_rounds rounds on a problem without template refinement or
    fall-back; the verdict is the dense-grid verification of the returned pair."""
    p = _problem()
    r = design(p, settings=RefinementSettings(refine_rounds=2))
    assert 1 <= len(r.optimizer.rounds) <= 3
    assert [x.round for x in r.optimizer.rounds] == list(range(len(r.optimizer.rounds)))
    ref = p.verify(r.controller, r.prefilter, source="design")
    assert [c.worst_margin_db for c in ref.checks] == \
        [c.worst_margin_db for c in r.verification.checks]


# ------------------------------------------------------------------------------ problem
def test_design_is_a_deprecated_alias_of_design_problem():
    for module in ("hydroqft.qft.design", "hydroqft.qft.problem"):
        mod = importlib.import_module(module)
        with pytest.warns(DeprecationWarning, match="DesignProblem"):
            alias = mod.Design
        assert alias is DesignProblem


def test_with_family_function_is_the_method():
    p = _problem()
    plants = [TransferFunction([k], [1.0, 3.0, 2.0, 0.0]) for k in (1.0, 1.5, 2.0)]
    a = with_family(p, plants, nominal=1, name="three")
    b = p.with_family(plants, nominal=1, name="three")
    assert a.name == b.name == "three" and len(a.family) == len(b.family) == 3
    w = np.array([0.1, 1.0, 10.0])
    np.testing.assert_array_equal(a.nominal.freqresp(w), plants[1].freqresp(w))
    np.testing.assert_array_equal(a.family.templates(w), b.family.templates(w))


def test_every_name_exported_before_the_split_still_imports():
    from hydroqft.qft import loop, problem, result

    # hydroqft.qft.design, the attribute, is the function: the modules by name
    D, DF, S, SP = (importlib.import_module(f"hydroqft.qft.{m}")
                    for m in ("design", "design_file", "sampled", "specs"))

    old_design = ["DATA_DIR", "DesignResult", "DesignRound", "Infeasibility", "OptimizerInfo",
                  "analyze", "as_run", "as_design", "available_designs", "design",
                  "load_design", "with_family", "loop_curve", "NICHOLS_OMEGA", "VERIFICATION",
                  "EMPTY_BOUND", "LOOP_NOT_FOUND", "NO_PREFILTER_BAND", "STRUCTURE_TOO_SMALL"]
    for name in old_design:
        assert getattr(D, name) is not None, name
    assert D.DesignResult is result.DesignResult and D.loop_curve is result.loop_curve
    for name in ["DATA_DIR", "DESIGN_FILE", "available_designs", "load_design", "pair_plants",
                 "MAX_DESIGN_FREQUENCY", "check_design_frequencies"]:
        assert hasattr(DF, name), name
    assert DF.pair_plants is problem.pair_plants and S.check_loop is loop.check_loop
    for name in ["DEFAULT_REQUIRED_MARGIN_DB", "TRACKING_INFORMATIVE_DB", "BoundGrid",
                 "ControlEffort", "InputDisturbance", "LoopResponse", "QuadraticSpec",
                 "RobustStability", "SensorNoise", "Sensitivity", "Spec", "Tracking",
                 "spec_names", "tracking_spec", "weight_magnitude", "Intervals",
                 "ShapingCheck"]:
        assert hasattr(SP, name), name


# ------------------------------------------------------------------------------ modules
def _qft_imports() -> dict[str, set[str]]:
    """Every qft module -> the qft modules it imports, at top level or inside a function."""
    mods = {}
    for f in QFT.rglob("*.py"):
        parts = f.relative_to(QFT.parent.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        if name not in _IN_PROGRESS:
            mods[name] = f
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                subs = [f"{node.module}.{a.name}" for a in node.names
                        if f"{node.module}.{a.name}" in mods]
                # `from pkg import submodule` imports the submodule, not the package
                targets = subs if len(subs) == len(node.names) else [node.module, *subs]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            edges[m] |= {t for t in targets if t in mods and t != m}
    return edges


def test_no_two_qft_modules_import_each_other():
    edges = _qft_imports()
    assert {"hydroqft.qft.design", "hydroqft.qft.problem", "hydroqft.qft.result",
            "hydroqft.qft.design_file", "hydroqft.qft.refine"} <= set(edges)
    mutual = sorted((a, b) for a in edges for b in edges[a] if a < b and a in edges[b])
    assert mutual == []
    # and no longer cycle: a depth-first search finds no back edge
    state: dict[str, int] = {}

    def visit(u: str, path: list[str]) -> None:
        state[u] = 1
        for v in sorted(edges[u]):
            assert state.get(v) != 1, " -> ".join([*path, u, v])
            if v not in state:
                visit(v, [*path, u])
        state[u] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [])


def test_the_design_layers_import_downwards_only():
    """problem < result < design_file < refine < sampled < design: none imports one above."""
    edges = _qft_imports()
    order = ["problem", "result", "design_file", "refine", "sampled", "design"]
    for i, low in enumerate(order):
        above = {f"hydroqft.qft.{m}" for m in order[i + 1:]}
        assert not edges[f"hydroqft.qft.{low}"] & above, low
