"""Plant-family files: an :class:`~hydroqft.ident.equivalent.EquivalentFamily` as TOML.

The file is what a QFT design file points at (the QFT loader reads the top-level ``tfs``
and ``nominal``)::

    # hydroqft plant family
    kind = "force"          # force | position | force-disturbance | position-disturbance
    form = "alpha"          # alpha: a1/((s+a2)(s+a3)); quadratic: a1/(s^2+a2 s+a3)
    source = "model"        # model | experiment | logs
    pairs = 200
    worst_fit_percent = 97.1
    nominal = 0             # index into tfs
    [ranges]
    alpha_1 = [min, max]
    alpha_2 = [min, max]
    alpha_3 = [min, max]
    [[tfs]]
    num = [...]             # descending powers of s
    den = [...]

``nominal`` is the member closest to the coefficient-wise median of the family (distance
in units of each coefficient's spread, alpha_1 on a log scale).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_text
from ..errors import HydroqftError
from ..lti import TransferFunction

KINDS = ("force", "position", "force-disturbance", "position-disturbance")
FORMS = ("alpha", "quadratic")
SOURCES = ("model", "experiment", "logs")
_FORM_COMMENT = {"alpha": "a1/((s+a2)(s+a3))", "quadratic": "a1/(s^2+a2 s+a3)"}


def nominal_index(alphas) -> int:
    """Index of the member closest to the coefficient-wise median (log scale for alpha_1,
    each coefficient normalized by its spread)."""
    a = np.array(alphas, dtype=float)
    if a.ndim != 2 or a.shape[0] == 0:
        raise HydroqftError("nominal_index needs a non-empty (n, 3) array of coefficients")
    if np.all(a[:, 0] > 0):
        a[:, 0] = np.log(a[:, 0])
    med = np.median(a, axis=0)
    spread = np.ptp(a, axis=0)
    spread[spread == 0.0] = 1.0
    dist = np.sum(((a - med) / spread) ** 2, axis=1)
    return int(np.argmin(dist))


def _num(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise HydroqftError(f"cannot write the non-finite value {x} to a family file; "
                            "drop the member that produced it")
    return repr(x)


def _array(values) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def family_toml(family, *, source: str = "model") -> str:
    """The family-file text of ``family`` (see the module docstring)."""
    kind = family.kind.removesuffix("-experiment")
    if kind not in KINDS:
        raise HydroqftError(f"family kind '{family.kind}' cannot be written; use one of "
                            f"{', '.join(KINDS)}")
    if source not in SOURCES:
        raise HydroqftError(f"source '{source}' is not one of {', '.join(SOURCES)}")
    form = getattr(family, "form", "alpha")
    alphas = np.asarray(family.alphas, dtype=float)
    bad = np.flatnonzero(~np.all(np.isfinite(alphas), axis=1)) if alphas.ndim == 2 else []
    if len(bad):
        raise HydroqftError(f"cannot write non-finite coefficients (member {int(bad[0])}) to "
                            "a family file; drop the member that produced them")
    tfs = family.transfer_functions
    if not tfs:
        raise HydroqftError("the family is empty; nothing to write")
    ranges = family.ranges()
    lines = [
        "# hydroqft plant family",
        f'kind = "{kind}"',
        f'form = "{form}"                 # {_FORM_COMMENT[form]}',
        f'source = "{source}"',
        f"pairs = {len(tfs)}",
        f"worst_fit_percent = {_num(np.min(family.fit_percent))}",
        f"nominal = {nominal_index(family.alphas)}                    # index into tfs",
        "[ranges]",
    ]
    lines += [f"{name} = {_array(ranges[name])}" for name in ("alpha_1", "alpha_2", "alpha_3")]
    for tf in tfs:
        lines += ["[[tfs]]", f"num = {_array(tf.num_coeffs)}", f"den = {_array(tf.den_coeffs)}"]
    return "\n".join(lines) + "\n"


def write_family_file(path, family, *, source: str = "model") -> Path:
    """Write ``family`` to ``path`` atomically (a failure leaves no partial file)."""
    text = family_toml(family, source=source)
    atomic_write_text(path, text)
    return Path(path)


def _fail(path, problem: str, fix: str) -> HydroqftError:
    return HydroqftError(f"{path}: {problem}; {fix}")


def _finite_list(path, value, name: str) -> list[float]:
    if not isinstance(value, list) or not value:
        raise _fail(path, f"{name} must be a non-empty list of numbers", "write e.g. [1.0, 2.0]")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _fail(path, f"{name} holds {v!r}, not a number", "use plain numbers")
        if not math.isfinite(v):
            raise _fail(path, f"{name} holds {v}", "replace NaN / inf by finite numbers")
        out.append(float(v))
    return out


def read_family_file(path) -> tuple[list[TransferFunction], int, dict[str, Any]]:
    """Read a family file; returns ``(transfer functions, nominal index, meta)`` where meta
    holds kind, form, source, pairs, worst_fit_percent and ranges."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _fail(p, "no such family file", "check the path or run 'hydroqft equivalent "
                    "KIND --out DIR'") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(p, f"cannot be read ({exc})", "check the file") from None
    except tomllib.TOMLDecodeError as exc:
        raise _fail(p, f"is not valid TOML ({exc})", "fix the syntax") from None
    for key in ("kind", "form", "source", "pairs", "worst_fit_percent", "nominal", "ranges",
                "tfs"):
        if key not in doc:
            raise _fail(p, f"missing key '{key}'",
                        "rewrite it with 'hydroqft equivalent KIND --out DIR'")
    if doc["kind"] not in KINDS:
        raise _fail(p, f"kind '{doc['kind']}' is unknown", f"use one of {', '.join(KINDS)}")
    if doc["form"] not in FORMS:
        raise _fail(p, f"form '{doc['form']}' is unknown", f"use one of {', '.join(FORMS)}")
    if doc["source"] not in SOURCES:
        raise _fail(p, f"source '{doc['source']}' is unknown",
                    f"use one of {', '.join(SOURCES)}")
    tfs_doc = doc["tfs"]
    if not isinstance(tfs_doc, list) or not tfs_doc:
        raise _fail(p, "tfs is empty", "add at least one [[tfs]] table with num and den")
    tfs = []
    for i, entry in enumerate(tfs_doc):
        if not isinstance(entry, dict) or "num" not in entry or "den" not in entry:
            raise _fail(p, f"tfs[{i}] lacks num or den", "give both, descending powers of s")
        num = _finite_list(p, entry["num"], f"tfs[{i}].num")
        den = _finite_list(p, entry["den"], f"tfs[{i}].den")
        if den[0] == 0.0:
            raise _fail(p, f"tfs[{i}].den has a zero leading coefficient",
                        "drop leading zeros")
        try:
            tfs.append(TransferFunction(num, den))
        except (ValueError, HydroqftError) as exc:
            raise _fail(p, f"tfs[{i}] is not a transfer function ({exc})",
                        "check num and den") from None
    nominal = doc["nominal"]
    if isinstance(nominal, bool) or not isinstance(nominal, int) \
            or not 0 <= nominal < len(tfs):
        raise _fail(p, f"nominal = {nominal!r} is not an index into the {len(tfs)} tfs",
                    f"use an integer in 0..{len(tfs) - 1}")
    ranges = doc["ranges"]
    if not isinstance(ranges, dict):
        raise _fail(p, "ranges must be a table", "write [ranges] with alpha_1..alpha_3")
    out_ranges = {}
    for name in ("alpha_1", "alpha_2", "alpha_3"):
        if name not in ranges:
            raise _fail(p, f"missing key 'ranges.{name}'", "give [min, max]")
        r = _finite_list(p, ranges[name], f"ranges.{name}")
        if len(r) != 2 or r[0] > r[1]:
            raise _fail(p, f"ranges.{name} = {r} is not [min, max]", "give [min, max]")
        out_ranges[name] = r
    for key in ("pairs", "worst_fit_percent"):
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _fail(p, f"{key} = {v!r} is not a finite number", "give a number")
    meta = {"kind": doc["kind"], "form": doc["form"], "source": doc["source"],
            "pairs": int(doc["pairs"]), "worst_fit_percent": float(doc["worst_fit_percent"]),
            "ranges": out_ranges}
    return tfs, int(nominal), meta
