"""The API reference builds with warnings as errors, and the README's Python examples run."""

from __future__ import annotations

import importlib.util
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import hydroqft

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"
README = ROOT / "README.md"


def _missing(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is None
    except (ImportError, ValueError):
        return True


needs_sphinx = pytest.mark.skipif(
    any(_missing(name) for name in ("sphinx", "numpydoc", "myst_parser")),
    reason="the API reference needs sphinx, numpydoc and myst-parser: pip install '.[docs]'",
)


def readme_blocks(language: str) -> list[str]:
    """The fenced code blocks of README.md in ``language``, in order."""
    text = README.read_text(encoding="utf-8")
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


def _is_redirect(name: str) -> bool:
    """A package that moved in 0.3 and only redirects to its new path (docs/architecture.md)."""
    init = ROOT / "src" / "hydroqft" / name / "__init__.py"
    return "= redirect(__name__" in init.read_text(encoding="utf-8")


def subpackages() -> list[str]:
    """The public subpackages of hydroqft (``plant``, ``qft``, ...), redirects left out."""
    return sorted(info.name for info in pkgutil.iter_modules(hydroqft.__path__)
                  if info.ispkg and not info.name.startswith("_") and not _is_redirect(info.name))


@needs_sphinx
def test_api_reference_builds_without_warnings(tmp_path: Path) -> None:
    # Sphinx's "dummy" builder reads, transforms and resolves every page as the HTML one does
    # (so missing cross-references, bad directives and numpydoc errors all warn), but writes
    # no HTML: about a third of the build's time (measured 32.8 s against 47.7 s); what only
    # the HTML writer could warn about (theme, static paths) is not checked here
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "dummy",
               "-d", str(tmp_path / "doctrees"), str(API), str(tmp_path / "out")]
    run = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert run.returncode == 0, f"sphinx-build -W failed:\n{run.stdout}\n{run.stderr}"
    import pickle

    from docutils import nodes

    with open(tmp_path / "doctrees" / "plant.doctree", "rb") as fh:
        page = pickle.load(fh)
    ids = {i for node in page.findall(nodes.Element) for i in node.get("ids", [])}
    # autodoc really documented the modules (also the numba-compiled functions)
    assert "hydroqft.plant.orifice.orifice_flow" in ids
    assert "hydroqft.plant.linearized.operating_point" in ids


def test_every_subpackage_has_a_reference_page() -> None:
    index = (API / "index.rst").read_text(encoding="utf-8")
    toctree_entries = set(re.findall(r"^   (\w+)$", index, flags=re.M))
    for name in subpackages():
        page = API / f"{name}.rst"
        assert page.is_file(), f"docs/api/{name}.rst is missing: add a page for hydroqft.{name}"
        assert f".. hydroqft-modules:: hydroqft.{name}" in page.read_text(encoding="utf-8")
        assert name in toctree_entries, f"add {name} to the Reference toctree of docs/api/index.rst"
    top = (API / "hydroqft.rst").read_text(encoding="utf-8")
    assert ".. hydroqft-modules:: hydroqft" in top
    assert "hydroqft" in toctree_entries


def test_every_markdown_guide_is_in_the_reference() -> None:
    index = (API / "index.rst").read_text(encoding="utf-8")
    for guide in sorted((ROOT / "docs").glob("*.md")):
        wrapper = API / "guide" / f"{guide.stem}.rst"
        assert wrapper.is_file(), (f"docs/{guide.name} is not in the API reference: add "
                                   f"docs/api/guide/{guide.stem}.rst (an include of it)")
        assert f"../../{guide.name}" in wrapper.read_text(encoding="utf-8")
        assert f"   guide/{guide.stem}\n" in index, f"add guide/{guide.stem} to docs/api/index.rst"


def test_readme_has_python_examples() -> None:
    assert len(readme_blocks("python")) >= 2
    # the shell blocks are not run here; the first two are the install/test commands
    assert readme_blocks("bash")[0].startswith("python3 -m venv .venv")


@pytest.mark.parametrize("index", range(len(readme_blocks("python"))))
def test_readme_python_example_runs(index: int, tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    source = readme_blocks("python")[index]
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__readme__"}
    try:
        exec(compile(source, f"README.md python block {index + 1}", "exec"), namespace)
    finally:
        plt.close("all")
