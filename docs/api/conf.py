"""Sphinx configuration of the hydroqft API reference.

Build (warnings as errors, as CI does in ``tests/test_docs.py``)::

    pip install '.[docs]'
    sphinx-build -W --keep-going -b html docs/api docs/_build

The package is imported from ``src/`` so the reference builds from a checkout
without installing it.  Each subpackage page holds one ``hydroqft-modules``
directive (defined below), which documents every public module of that
subpackage with ``automodule``; a module added to the package appears in the
reference without editing these pages.
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import re
import sys
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))

import hydroqft  # noqa: E402

project = "hydroqft"
author = "hydroqft contributors"
copyright = "hydroqft contributors"  # noqa: A001
release = hydroqft.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_theme_options = {"page_width": "1200px", "sidebar_width": "260px"}

autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "signature"

# numpydoc: the class docstring documents the constructor; no member tables
# (autodoc lists the members), no type cross-references (the type lines carry
# units, e.g. ``omega : array_like, rad/s``, which are not Python names).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True
# No numpydoc validation checks in the build: with autodoc, numpydoc also
# validates the imported names it is shown (``dataclass``, ``njit``, ...), so even
# PR01/RT01 alone give hundreds of warnings (errors under -W) that say nothing
# about hydroqft.  Section coverage is measured by
# benchmarks/docstring_coverage.py instead.
numpydoc_validation_checks: set[str] = set()

# Docstrings shown verbatim (a literal block) instead of parsed as reST: they
# are plain-text layouts (command synopses, aligned equations) that reST reads
# as broken markup.  Listed by the object's full name; remove an entry once that
# docstring is valid reST.
VERBATIM_DOCSTRINGS = {
    "hydroqft.cli",
    "hydroqft.lti.transfer.NormalizedForm",
    "hydroqft.lti.normalized.NormalizedForm",
    "hydroqft.plant.inverse",
}

myst_heading_anchors = 3


_ABS = re.compile(r"(?<![\\`])\|(?=[^\s|`])([^|`]*?[^\s|`\\])\|(?![_`])")
_LITERAL_SPAN = re.compile(r"(`+)(?:.*?)\1")


def _escape_bars(text: str) -> str:
    """Escape ``|x|`` (absolute values) outside backquoted spans of one line."""
    out, last = [], 0
    for match in _LITERAL_SPAN.finditer(text):
        out.append(_ABS.sub(r"\\|\1\\|", text[last:match.start()]))
        out.append(match.group(0))
        last = match.end()
    out.append(_ABS.sub(r"\\|\1\\|", text[last:]))
    return "".join(out)


def plain_docstring(app: Sphinx, what: str, name: str, obj: object, options: object,
                    lines: list[str]) -> None:
    """Read ``|v|`` as an absolute value and show the verbatim docstrings verbatim.

    hydroqft defines no reST substitutions, so every ``|...|`` in a docstring is
    an absolute value (``|v|``, ``|dp|``); it is escaped outside literal blocks,
    inline literals and doctest lines.  Objects in :data:`VERBATIM_DOCSTRINGS`
    get their docstring as one literal block; a dataclass of physical
    parameters gets the table of its fields (:func:`parameter_fields_table`).
    """
    if name in VERBATIM_DOCSTRINGS:
        lines[:] = ["::", ""] + [f"    {line}" for line in lines] + [""]
        return
    if what == "class":
        lines.extend(parameter_fields_table(obj))
    literal_indent: int | None = None
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if not stripped or indent > literal_indent:
                continue
            literal_indent = None
        if stripped.startswith((">>>", "... ")):
            continue
        lines[i] = _escape_bars(line)
        if stripped.endswith("::"):
            literal_indent = indent


def parameter_fields_table(obj: object) -> list[str]:
    """reST table of a dataclass's fields from their metadata (symbol, unit, ...).

    Parameters
    ----------
    obj : object
        Any object; only a dataclass whose every field carries ``symbol``,
        ``unit`` and ``description`` metadata (as
        :class:`hydroqft.params.actuator.ActuatorParameters`) gets a table.

    Returns
    -------
    list of str
        The lines of a ``list-table`` (empty for any other object), so the
        reference lists the fields from the same metadata that drives
        validation, ``--set`` and ``hydroqft parameters``.
    """
    if not dataclasses.is_dataclass(obj) or not isinstance(obj, type):
        return []
    fields = dataclasses.fields(obj)
    keys = ("symbol", "unit", "description")
    if not fields or not all(all(k in f.metadata for k in keys) for f in fields):
        return []

    def bound(value: float) -> str:
        return f"{value:g}"

    lines = ["", ".. rubric:: Fields", "", ".. list-table::", "   :header-rows: 1",
             "   :widths: 22 10 10 42 16", "",
             "   * - field", "     - symbol", "     - unit", "     - description",
             "     - range"]
    for f in fields:
        meta = f.metadata
        low, high = meta.get("lower"), meta.get("upper")
        opening = "(" if low is None or meta.get("lower_open", True) else "["
        closing = ")" if high is None else "]"
        span = ("" if low is None and high is None else
                f"{opening}{'-inf' if low is None else bound(low)}, "
                f"{'inf' if high is None else bound(high)}{closing}")
        lines += [f"   * - ``{f.name}``", f"     - ``{meta['symbol']}``",
                  f"     - {meta['unit']}", f"     - {meta['description']}",
                  f"     - {span}"]
    return lines + [""]


def public_modules(package: str) -> list[str]:
    """The public modules of ``package`` (one level down, no subpackages), sorted.

    Parameters
    ----------
    package : str
        Dotted name of a hydroqft package.

    Returns
    -------
    list of str
        Dotted names; names with a leading underscore are left out.
    """
    module = importlib.import_module(package)
    names = []
    for info in pkgutil.iter_modules(module.__path__, package + "."):
        if info.name.rsplit(".", 1)[1].startswith("_"):
            continue
        if info.ispkg:
            continue
        names.append(info.name)
    return sorted(names)


class HydroqftModules(SphinxDirective):
    """``.. hydroqft-modules:: hydroqft.plant``: one section per public module.

    Options: ``:exclude:`` (space-separated dotted names to leave out).
    """

    required_arguments = 1
    option_spec = {"exclude": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        package = self.arguments[0]
        exclude = set(self.options.get("exclude", "").split())
        lines: list[str] = []
        for name in public_modules(package):
            if name in exclude:
                continue
            lines += [name, "-" * len(name), "", f".. automodule:: {name}", ""]
        return self.parse_text_to_nodes("\n".join(lines), allow_section_headings=True)


def compile_numpydoc_template_once() -> None:
    """numpydoc (1.11) loads and compiles its docstring template (Jinja) anew for every
    docstring it renders: about 2700 times in this build, 7 s of its 45. Compile it once
    per builder and pass it in; the pages are byte-identical. A numpydoc without the
    functions wrapped here keeps its own behaviour."""
    import numpydoc.docscrape_sphinx as ds
    import numpydoc.numpydoc as nd

    original = getattr(nd, "get_doc_object", None)
    if (original is not ds.get_doc_object or not hasattr(ds, "get_doc_object_orig")
            or getattr(original, "compiled_template_once", False)):
        return
    templates: dict[int, object] = {}

    def get_doc_object(obj, what=None, doc=None, config=None, builder=None):
        config = {} if config is None else config
        template = templates.get(id(builder))
        if template is None:        # numpydoc's own call, which puts the template in config
            result = original(obj, what=what, doc=doc, config=config, builder=builder)
            templates[id(builder)] = config["template"]
            return result
        return ds.get_doc_object_orig(obj, what=what, doc=doc,
                                      config={**config, "template": template},
                                      class_doc=ds.SphinxClassDoc,
                                      func_doc=ds.SphinxFunctionDoc, obj_doc=ds.SphinxObjDoc)

    get_doc_object.compiled_template_once = True
    nd.get_doc_object = get_doc_object


def setup(app: Sphinx) -> dict[str, bool]:
    compile_numpydoc_template_once()
    app.add_directive("hydroqft-modules", HydroqftModules)
    app.connect("autodoc-process-docstring", plain_docstring, priority=600)
    return {"parallel_read_safe": True}
