"""Plant-family files: an :class:`~hydroqft.ident.equivalent.FamilyResult` as TOML.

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
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft._io import atomic_write_text
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.schema import (
    Choice,
    Field,
    Float,
    Int,
    ListOf,
    Schema,
    Table,
    Tuple,
    Where,
    read_toml,
)

KINDS = ("force", "position", "force-disturbance", "position-disturbance")
FORMS = ("alpha", "quadratic")
SOURCES = ("model", "experiment", "logs")
_FORM_COMMENT = {"alpha": "a1/((s+a2)(s+a3))", "quadratic": "a1/(s^2+a2 s+a3)"}


def nominal_index(alphas) -> int:
    """Index of the member closest to the coefficient-wise median.

    ``alpha_1`` is compared on a log scale (when all are positive); each
    coefficient is normalized by its spread.

    Parameters
    ----------
    alphas : array_like
        ``(n, 3)`` coefficients ``alpha_1, alpha_2, alpha_3`` of the members.

    Returns
    -------
    int
        Index of the nominal member.
    """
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
    """The family-file text of ``family`` (see the module docstring).

    Parameters
    ----------
    family : FamilyResult
        The family to write (finite coefficients, at least one member).
    source : str
        How it was obtained: ``"model"``, ``"experiment"`` or ``"logs"``.

    Returns
    -------
    str
        The TOML text (coefficients in descending powers of s, SI units).
    """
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
    """Write ``family`` to ``path`` atomically (a failure leaves no partial file).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    family : FamilyResult
        The family (see :func:`family_toml`).
    source : str
        ``"model"``, ``"experiment"`` or ``"logs"``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    text = family_toml(family, source=source)
    atomic_write_text(path, text)
    return Path(path)


def _ranges_ok(values: tuple[float, ...]) -> str | None:
    return None if values[0] <= values[1] else f"[{values[0]!r}, {values[1]!r}] is not [min, max]"


_COEFFS = ListOf(Float(), min_len=1)
_RANGE = Tuple(Float(), Float(), names=("min", "max"), check=_ranges_ok)

#: the schema of a plant-family file (see the module docstring)
FAMILY_FILE = Schema({
    "kind": Field(Choice(KINDS), required=True, doc="which plant the family models"),
    "form": Field(Choice(FORMS), required=True, doc="coefficient form of the members"),
    "source": Field(Choice(SOURCES), required=True, doc="how the family was obtained"),
    "pairs": Field(Int(0), required=True, doc="number of fitted input-output pairs"),
    "worst_fit_percent": Field(Float(), required=True, doc="worst fit of the members, %"),
    "nominal": Field(Int(), required=True, doc="index of the nominal member into tfs"),
    "ranges": Field(Table(Schema({name: Field(_RANGE, required=True, doc=f"[min, max] of "
                                              f"{name}") for name in ("alpha_1", "alpha_2",
                                                                      "alpha_3")})),
                    required=True, doc="coefficient ranges"),
    "tfs": Field(ListOf(Table(Schema({
        "num": Field(_COEFFS, required=True, doc="numerator, descending powers of s"),
        "den": Field(_COEFFS, required=True, doc="denominator, descending powers of s"),
    })), min_len=1), required=True, doc="the members ([[tfs]])"),
})


def read_family_file(path) -> tuple[list[TransferFunction], int, dict[str, Any]]:
    """Read a family file (the one reader of the format, also behind a QFT design file's
    ``[plant] file = ...``).

    Parameters
    ----------
    path : str or os.PathLike
        The family file.

    Returns
    -------
    tfs : list of TransferFunction
        The members.
    nominal : int
        Index of the nominal member.
    meta : dict
        kind, form, source, pairs, worst_fit_percent and ranges.

    Raises
    ------
    ConfigError
        Missing, unreadable or malformed file, unknown key or bad value (one line).
    """
    p = Path(path)
    doc = read_toml(p, what="family file", hint="check the path or run 'hydroqft equivalent "
                    "KIND --out DIR'")
    where = Where(p.name)
    values = FAMILY_FILE.read(doc, where)
    tfs = []
    for i, entry in enumerate(values["tfs"]):
        if entry["den"][0] == 0.0:
            raise (where / "tfs" / i / "den").fail("zero leading coefficient; drop leading "
                                                   "zeros")
        try:
            tfs.append(TransferFunction(entry["num"], entry["den"]))
        except (ValueError, HydroqftError) as exc:
            raise (where / "tfs" / i).fail(f"not a transfer function ({exc}); check num and "
                                           "den") from None
    nominal = values["nominal"]
    if not 0 <= nominal < len(tfs):
        raise (where / "nominal").fail(f"nominal = {nominal} is not an index into the "
                                       f"{len(tfs)} tfs; use an integer in 0..{len(tfs) - 1}")
    meta = {"kind": values["kind"], "form": values["form"], "source": values["source"],
            "pairs": values["pairs"], "worst_fit_percent": values["worst_fit_percent"],
            "ranges": {k: list(v) for k, v in values["ranges"].items()}}
    return tfs, nominal, meta
