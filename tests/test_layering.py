"""Import layers of hydroqft, checked on the source (AST) so that they stay.

Every ``import`` and ``from ... import`` statement of every module under
``src/hydroqft`` counts, at module level or inside a function, except those under
``if TYPE_CHECKING:`` (they never run).  The rules:

1. **plotting only draws.**  ``hydroqft.plotting`` imports nothing from the computing
   packages (``sim``, ``ident``, ``qft``, ``control``, ``plant``, ``sweep``,
   ``reproduce``, ``report``, ``cli``) except their result-type modules, the modules
   named ``result``, ``results``, ``modes`` or ``types`` (data classes and enums such
   as :class:`hydroqft.controllers.modes.Mode`).  Results carry what is plotted.
2. **plant is the physics.**  ``hydroqft.plant`` imports nothing from ``sim``, ``qft``,
   ``ident``, ``control``, ``reproduce``, ``sweep``, ``plotting``, ``report`` or ``cli``.
3. **lti is a leaf.**  ``hydroqft.lti`` imports nothing from hydroqft but itself,
   ``errors``, ``_io`` and ``units``.
4. **No private names across modules.**  A name with a leading underscore (not a
   dunder) is never imported from another module (``from x import _name``) nor read
   as an attribute of an imported module (``x._name``).  The one exception is a
   private *module* (a file ``_name.py``, e.g. ``hydroqft.qft._kernels`` or
   ``hydroqft._io``): the modules of the package that holds it, at any depth, may
   import it and its public names; nothing outside that package may.
5. **matplotlib only in plotting.**  No module outside ``hydroqft.plotting`` imports
   matplotlib (so ``import hydroqft`` and every computation run without it).
6. **The loop shaper is a front end.**  Nothing imports ``hydroqft.shaper`` except the
   CLI; the shaper
   imports neither ``hydroqft.plotting`` (the page draws its own SVG) nor ``cli``, and
   only the shaper imports ``http.server`` (the one module that serves a socket).
7. **Floors.**  Every package sits on one floor of :data:`FLOORS` (bottom first, the
   picture in ``docs/architecture.md``) and imports only from its own floor or below;
   the imports that run up a floor are the ones listed in :data:`UP_FLOOR` with their
   reason (at most two).
8. **No circles between packages.**  No two packages import each other, in either
   direction, at module level or lazily.
9. **Redirects are only redirects.**  A module that moved in 0.3 leaves a redirect at
   its old path (``hydroqft._deprecated.redirect``): its file holds that and nothing
   else, it is exempt from rules 7-8, and nothing in ``src/`` imports it.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
ROOT = SRC / "hydroqft"

COMPUTING = ("sim", "ident", "qft", "contact", "studies", "plant", "sweep", "reproduce", "report",
             "cli")
RESULT_TYPE_MODULES = ("result", "results", "modes", "types")
NOT_FOR_PLANT = ("sim", "qft", "ident", "controllers", "contact", "studies", "reproduce", "sweep",
                 "plotting", "report", "cli")
LTI_MAY_USE = ("lti", "errors", "_io", "units", "_deprecated")


@dataclass(frozen=True)
class Import:
    """One imported module (and, for ``from m import n``, the name n) at a source line."""

    importer: str      # dotted module name of the importing file
    path: str          # file, relative to src/
    line: int
    module: str        # absolute dotted module imported from
    name: str | None   # the imported name (None for ``import m``)

    def where(self) -> str:
        what = self.module if self.name is None else f"{self.module} import {self.name}"
        return f"{self.path}:{self.line}: {what}"


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _is_module(dotted: str) -> bool:
    rel = Path(*dotted.split("."))
    return (SRC / rel).with_suffix(".py").is_file() or (SRC / rel / "__init__.py").is_file()


def _resolve(path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = _module_name(path).split(".")
    if not _is_package(path):
        package = package[:-1]
    base = package[:len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _type_checking_lines(tree: ast.AST) -> set[int]:
    """Line numbers of the statements under ``if TYPE_CHECKING:``."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else \
                test.attr if isinstance(test, ast.Attribute) else None
            if name == "TYPE_CHECKING":
                for stmt in node.body:
                    lines.update(range(stmt.lineno, (stmt.end_lineno or stmt.lineno) + 1))
    return lines


def _files() -> list[Path]:
    return sorted(ROOT.rglob("*.py"))


def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _imports(path: Path) -> list[Import]:
    tree = _parse(path)
    skip = _type_checking_lines(tree)
    importer = _module_name(path)
    rel = str(path.relative_to(SRC))
    out = []
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [Import(importer, rel, node.lineno, a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(path, node)
            out += [Import(importer, rel, node.lineno, module, a.name) for a in node.names]
    return out


ALL_IMPORTS = [imp for f in _files() for imp in _imports(f)]


def _targets(imp: Import) -> list[str]:
    """The hydroqft modules an import statement loads: ``from pkg import mod`` loads
    ``pkg.mod`` when that is a module, else ``pkg``."""
    if imp.name is not None and _is_module(f"{imp.module}.{imp.name}"):
        return [f"{imp.module}.{imp.name}"]
    return [imp.module]


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _report(violations: list[str], rule: str) -> None:
    if violations:
        pytest.fail(f"{rule}: {len(violations)} violation(s)\n  " + "\n  ".join(violations))


# ------------------------------------------------------------------------- the rules
def _hydroqft_part(target: str) -> str | None:
    """The top-level part of hydroqft a module belongs to (``sim`` for
    ``hydroqft.sim.runner``), "" for ``hydroqft`` itself, None outside hydroqft."""
    parts = target.split(".")
    if parts[0] != "hydroqft":
        return None
    return parts[1] if len(parts) > 1 else ""


def plotting_violations(imports: list[Import]) -> list[str]:
    """Rule 1."""
    return [imp.where() for imp in imports if _inside(imp.importer, "hydroqft.plotting")
            for target in _targets(imp)
            if _hydroqft_part(target) in COMPUTING
            and target.split(".")[-1] not in RESULT_TYPE_MODULES]


def plant_violations(imports: list[Import]) -> list[str]:
    """Rule 2."""
    return [imp.where() for imp in imports if _inside(imp.importer, "hydroqft.plant")
            for target in _targets(imp) if _hydroqft_part(target) in NOT_FOR_PLANT]


def lti_violations(imports: list[Import]) -> list[str]:
    """Rule 3."""
    return [imp.where() for imp in imports if _inside(imp.importer, "hydroqft.lti")
            for target in _targets(imp)
            if _hydroqft_part(target) is not None
            and _hydroqft_part(target) not in LTI_MAY_USE]


def _private_module_owner(dotted: str) -> str | None:
    """The package that holds the first private module on ``dotted`` (None if none)."""
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if _private(part) and _is_module(".".join(parts[:i + 1])):
            return ".".join(parts[:i])
    return None


def private_import_violations(imports: list[Import]) -> list[str]:
    """Rule 4, import statements: ``from x import _name`` and private modules of
    another package."""
    bad = []
    for imp in imports:
        if _hydroqft_part(imp.module) is None:
            continue
        for target in _targets(imp):
            owner = _private_module_owner(target)
            if owner is not None and not _inside(imp.importer, owner):
                bad.append(imp.where() + "  (private module of another package)")
        if imp.name is not None and _private(imp.name) \
                and not _is_module(f"{imp.module}.{imp.name}"):
            bad.append(imp.where())
    return bad


def private_attribute_violations(path: Path, tree: ast.Module) -> list[str]:
    """Rule 4, attribute access: ``x._name`` where x is a hydroqft module bound by an
    import of the file."""
    importer = _module_name(path)
    bound: dict[str, str] = {}      # local name -> dotted module
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = _resolve(path, node)
            for a in node.names:
                if _hydroqft_part(base) is not None and _is_module(f"{base}.{a.name}"):
                    bound[a.asname or a.name] = f"{base}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.asname and _hydroqft_part(a.name) is not None:
                    bound[a.asname] = a.name
    bad = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in bound and _private(node.attr)):
            continue
        module = bound[node.value.id]
        if _is_module(f"{module}.{node.attr}") and _inside(importer, module):
            continue
        bad.append(f"{path.relative_to(SRC)}:{node.lineno}: {module}.{node.attr}")
    return bad


def matplotlib_violations(imports: list[Import]) -> list[str]:
    """Rule 5."""
    return [imp.where() for imp in imports if imp.module.split(".")[0] == "matplotlib"
            and not _inside(imp.importer, "hydroqft.plotting")]


SHAPER_USERS = ("hydroqft.cli", "hydroqft.cli.qft")
SHAPER_MAY_NOT_USE = ("plotting", "cli")


def shaper_violations(imports: list[Import]) -> list[str]:
    """Rule 6."""
    bad = []
    for imp in imports:
        inside = _inside(imp.importer, "hydroqft.shaper")
        for target in _targets(imp):
            if _inside(target, "hydroqft.shaper") and not inside \
                    and imp.importer not in SHAPER_USERS:
                bad.append(imp.where())
            if inside and _hydroqft_part(target) in SHAPER_MAY_NOT_USE:
                bad.append(imp.where())
        if imp.module.split(".")[0] == "http" and (imp.module == "http.server"
                                                   or imp.name == "server") and not inside:
            bad.append(imp.where() + "  (http.server outside hydroqft.shaper)")
    return bad


def test_plotting_imports_no_computing_code():
    _report(plotting_violations(ALL_IMPORTS), "plotting imports computing code (rule 1)")


def test_plant_does_not_import_higher_layers():
    _report(plant_violations(ALL_IMPORTS), "plant imports sim/qft/ident/control/... (rule 2)")


def test_lti_is_a_leaf():
    _report(lti_violations(ALL_IMPORTS), "lti imports hydroqft beyond errors/_io/units (rule 3)")


def test_no_private_names_across_modules():
    bad = private_import_violations(ALL_IMPORTS)
    for path in _files():
        bad += private_attribute_violations(path, _parse(path))
    _report(sorted(set(bad)), "private names imported across modules (rule 4)")


def test_matplotlib_only_in_plotting():
    _report(matplotlib_violations(ALL_IMPORTS),
            "matplotlib imported outside hydroqft.plotting (rule 5)")


def test_shaper_is_a_front_end():
    _report(shaper_violations(ALL_IMPORTS), "hydroqft.shaper layering (rule 6)")


# ---------------------------------------------------------- the checker itself
def test_checker_sees_relative_and_lazy_imports():
    """The scan resolves relative imports and finds imports inside functions."""
    found = {(imp.importer, imp.module, imp.name) for imp in ALL_IMPORTS}
    # module level, relative, two dots
    assert ("hydroqft.sim.runner", "hydroqft.controllers.library", "tracking_bounds") in found
    # inside a function (ScenarioResult.plot draws with plotting.rig)
    assert ("hydroqft.sim.runner", "hydroqft.plotting.rig", "plot_run") in found
    # a package's __init__ importing its own modules
    assert ("hydroqft.contact", "hydroqft.contact.poles", "mode_poles") in found
    assert _private_module_owner("hydroqft.qft._kernels") == "hydroqft.qft"
    assert _private_module_owner("hydroqft._io") == "hydroqft"
    assert _private_module_owner("hydroqft.sim.runner") is None


def _fake(importer_file: str, source: str) -> tuple[Path, ast.Module, list[Import]]:
    """Imports of ``source`` as if it were the file ``importer_file`` (relative to
    src/hydroqft); nothing is written."""
    path = ROOT / importer_file
    tree = ast.parse(source)
    imps = []
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom):
            imps += [Import(_module_name(path), importer_file, n.lineno, _resolve(path, n),
                            a.name) for a in n.names]
        elif isinstance(n, ast.Import):
            imps += [Import(_module_name(path), importer_file, n.lineno, a.name, None)
                     for a in n.names]
    return path, tree, imps


def test_checker_flags_each_kind_of_violation():
    """Every rule catches a planted violation and passes its allowed counterpart."""
    _, _, imps = _fake("plotting/fake.py", "from ..sim.runner import scenario_envelope\n"
                                           "from ..sim.result import TrackingEnvelope\n"
                                           "from ..controllers.modes import Mode\n"
                                           "from .. import contact\n")
    assert [v.split(": ", 1)[1] for v in plotting_violations(imps)] == [
        "hydroqft.sim.runner import scenario_envelope", "hydroqft import contact"]
    _, _, imps = _fake("plant/fake.py", "from ..sim.profiles import Segment\n"
                                        "from ..signals import Profile\n"
                                        "from . import layout\n")
    assert len(plant_violations(imps)) == 1
    _, _, imps = _fake("lti/fake.py", "from ..errors import HydroqftError\n"
                                      "from .._io import atomic_write_text\n"
                                      "from ..params import actuator\n")
    assert [v.split(": ", 1)[1] for v in lti_violations(imps)] == [
        "hydroqft.params import actuator"]
    _, _, imps = _fake("sweep/fake.py", "from .runner import _scalar\n"
                                        "from .._io import atomic_write_json\n"
                                        "from ..qft import _kernels\n"
                                        "from ..qft._kernels import x\n"
                                        "import matplotlib.pyplot as plt\n")
    assert len(private_import_violations(imps)) == 3
    assert len(matplotlib_violations(imps)) == 1
    _, _, ok = _fake("qft/fake.py", "from . import _kernels\nfrom ._kernels import x\n")
    assert private_import_violations(ok) == []
    _, _, imps = _fake("sim/fake.py", "from ..shaper import serve\nimport http.server\n")
    assert len(shaper_violations(imps)) == 2
    _, _, imps = _fake("shaper/fake.py", "from ..plotting import qft\nimport http.server\n"
                                         "from ..qft.design import analyze\n")
    assert len(shaper_violations(imps)) == 1
    _, _, ok = _fake("cli.py", "from .shaper import serve\n")
    assert shaper_violations(ok) == []
    path, tree, _ = _fake("sweep/fake.py", "from . import runner as r\nr._scalar(1)\n"
                                           "r.summarize\n")
    assert len(private_attribute_violations(path, tree)) == 1


# ------------------------------------------------------------------ floors (rules 7-9)
#: bottom first; a package may import its own floor and those below it
FLOORS: tuple[tuple[str, ...], ...] = (
    ("errors", "units", "_deprecated", "_version", "_display"),
    ("signals", "progress", "_io", "schema", "budget"),
    ("lti",),
    ("_safety",),
    ("params",),
    ("controllers",),
    ("plant",),
    ("plotting",),
    ("sim",),
    ("ident",),
    ("sweep",),
    ("qft",),
    ("contact",),
    ("studies",),
    ("reproduce",),
    ("shaper",),
    ("cli", "__main__", ""),
)
#: the imports allowed to run up a floor: (importer, imported module) -> why
UP_FLOOR: dict[tuple[str, str], str] = {}


def _floor(part: str) -> int:
    for i, floor in enumerate(FLOORS):
        if part in floor:
            return i
    raise AssertionError(f"hydroqft.{part} is on no floor: add it to FLOORS")


def _is_redirect(path: Path) -> bool:
    """A moved module's redirect (``hydroqft.qft`` only redirects three names that left
    it, next to its own contents: it is a package, not a redirect)."""
    return "= redirect(__name__" in path.read_text(encoding="utf-8") \
        and _module_name(path) not in ("hydroqft.qft", "hydroqft._deprecated")


REDIRECTS = {_module_name(p) for p in _files() if _is_redirect(p)}


def _package(module: str) -> str:
    """The floor-bearing part of a hydroqft module: ``sim`` for ``hydroqft.sim.loop``,
    ``errors`` for ``hydroqft.errors``, "" for ``hydroqft``."""
    return _hydroqft_part(module) or ""


def floor_violations(imports: list[Import]) -> list[str]:
    """Rule 7."""
    bad = []
    for imp in imports:
        if imp.importer in REDIRECTS or _hydroqft_part(imp.module) is None:
            continue
        for target in _targets(imp):
            a, b = _package(imp.importer), _package(target)
            if a != b and _floor(b) > _floor(a) and (imp.importer, target) not in UP_FLOOR:
                bad.append(f"{imp.where()}  (hydroqft.{b} is above hydroqft.{a})")
    return bad


def circle_violations(imports: list[Import]) -> list[str]:
    """Rule 8."""
    edges: dict[tuple[str, str], str] = {}
    for imp in imports:
        if imp.importer in REDIRECTS or _hydroqft_part(imp.module) is None:
            continue
        for target in _targets(imp):
            a, b = _package(imp.importer), _package(target)
            if a != b and a and b:
                edges.setdefault((a, b), imp.where())
    return sorted(f"{a} <-> {b}: {edges[(a, b)]} / {edges[(b, a)]}"
                  for (a, b) in edges if (b, a) in edges and a < b)


def redirect_violations(imports: list[Import]) -> list[str]:
    """Rule 9."""
    bad = [imp.where() + "  (imports a redirect module: use the new path)"
           for imp in imports if imp.importer not in REDIRECTS
           for target in _targets(imp) if target in REDIRECTS]
    for path in _files():
        if _module_name(path) not in REDIRECTS:
            continue
        body = [n for n in _parse(path).body
                if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))]
        if len(body) != 2:
            bad.append(f"{path.relative_to(SRC)}: a redirect holds only the redirect")
    return bad


def test_packages_stay_on_their_floors():
    assert len(UP_FLOOR) <= 2
    _report(floor_violations(ALL_IMPORTS), "import up a floor (rule 7)")


def test_no_two_packages_import_each_other():
    _report(circle_violations(ALL_IMPORTS), "packages that import each other (rule 8)")


def test_redirects_are_only_redirects_and_unused():
    assert "hydroqft.control.library" in REDIRECTS
    assert "hydroqft.qft.rig_design" in REDIRECTS
    _report(redirect_violations(ALL_IMPORTS), "redirect modules (rule 9)")


def test_old_import_paths_still_work_and_warn():
    import importlib
    import warnings

    from hydroqft.contact.certificate.modes import certify_mode
    from hydroqft.controllers.library import get
    from hydroqft.studies.rig_design import design_on_rig

    old = importlib.import_module("hydroqft.control.library")
    with pytest.warns(DeprecationWarning, match="hydroqft.controllers.library.get"):
        assert old.get is get
    with pytest.warns(DeprecationWarning, match="hydroqft.studies.rig_design"):
        from hydroqft.qft import design_on_rig as old_design_on_rig
    assert old_design_on_rig is design_on_rig
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from hydroqft.control.certificate import certify_mode as old_certify
    assert old_certify is certify_mode


def test_floor_checker_flags_planted_violations():
    _, _, imps = _fake("params/fake.py", "from ..sim import loop\nfrom ..lti import tustin\n")
    assert [v.split(": ", 1)[1].split("  ")[0] for v in floor_violations(imps)] == [
        "hydroqft.sim import loop"]
    _, _, a = _fake("sim/fake.py", "from ..qft import design\n")
    _, _, b = _fake("qft/fake.py", "from ..sim import loop\n")
    assert len(circle_violations(a + b)) == 1
    _, _, imps = _fake("sim/fake.py", "from ..control.library import get\n")
    assert len(redirect_violations(imps)) == 1


def test_architecture_doc_names_every_package():
    """docs/architecture.md draws the floors: every package of FLOORS is in it."""
    doc = (SRC.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    packages = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()
                and f"hydroqft.{p.name}" not in REDIRECTS}
    missing = sorted(p for p in packages if f"`{p}`" not in doc and f"{p}/" not in doc)
    assert not missing, f"docs/architecture.md does not name: {missing}"
    on_floors = {part for floor in FLOORS for part in floor}
    assert packages <= on_floors, f"packages on no floor: {sorted(packages - on_floors)}"


def test_renamed_keywords_still_work_and_warn():
    from hydroqft._deprecated import renamed_keywords

    @renamed_keywords(fs="sample_rate")
    def period(x, *, sample_rate=1.0):
        return x / sample_rate

    assert period(4.0, sample_rate=2.0) == 2.0
    with pytest.warns(DeprecationWarning, match=r"period\(fs=...\) is now sample_rate"):
        assert period(4.0, fs=4.0) == 1.0
    with pytest.raises(TypeError, match="both 'fs' and 'sample_rate'"):
        period(1.0, fs=1.0, sample_rate=1.0)
