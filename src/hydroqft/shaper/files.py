"""The design file the loop shaper saves: TOML text and the controller tables."""

from __future__ import annotations

import json
import math
from typing import Any

from hydroqft.errors import HydroqftError
from hydroqft.shaper.controller import EditableController

__all__ = ["normalized_table", "toml_text"]


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise HydroqftError(f"cannot write a {type(v).__name__} to TOML")


def toml_text(doc: dict, header: str = "") -> str:
    """A TOML document: top-level keys, ``[tables]`` and ``[[arrays of tables]]``.

    Parameters
    ----------
    doc : dict
        Parsed TOML (tables of scalars, lists and inline tables).
    header : str
        Comment lines put first (without ``#``).

    Returns
    -------
    str
        The document; :func:`tomllib.loads` gives ``doc`` back.
    """
    lines = [f"# {h}" for h in header.splitlines()]
    tables = []
    for k, v in doc.items():
        if isinstance(v, dict):
            tables.append((k, v, False))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((k, v, True))
        else:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v, many in tables:
        for item in (v if many else [v]):
            lines.append("")
            lines.append(f"[[{_toml_key(k)}]]" if many else f"[{_toml_key(k)}]")
            lines += [f"{_toml_key(a)} = {_toml_value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


def normalized_table(c: EditableController) -> dict:
    """The design file's ``[controller] G`` table of a controller (its rational part).

    Parameters
    ----------
    c : EditableController
        The controller or prefilter.

    Returns
    -------
    dict
        ``gain``, and the non-empty ``integrators``, ``differentiators``, ``zeros``,
        ``poles`` (rad/s), ``complex_zeros``, ``complex_poles`` (``[wn rad/s, zeta]``).
    """
    f = c.factors()
    out: dict[str, Any] = {"gain": float(f["gain"])}
    for k in ("integrators", "differentiators"):
        if f[k]:
            out[k] = int(f[k])
    for k in ("zeros", "poles"):
        if f[k]:
            out[k] = [float(x) for x in f[k]]
    for k in ("complex_zeros", "complex_poles"):
        if f[k]:
            out[k] = [[float(a), float(b)] for a, b in f[k]]
    return out
