"""What the subcommands share: exit codes, the one-line-error parser, ``--set`` and
``--max-memory`` parsing, JSON cleaning and CSV records."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydroqft.errors import HydroqftError

EXIT_USAGE = 2
#: ``identify``: the model is unstable, ill-conditioned or below the fit threshold
EXIT_POOR_FIT = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"hydroqft: error: {message} (see hydroqft --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def parse_sets(items: Sequence[str]) -> dict[str, str]:
    """``--set SYMBOL=VALUE`` items as a dict; a bare number is refused where the SI unit
    is not what users type (:func:`hydroqft.units.require_unit`)."""
    from hydroqft.params.actuator import field_by_key
    from hydroqft.units import require_unit

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise HydroqftError(f"--set expects SYMBOL=VALUE (e.g. --set p_s=1500psi), got "
                                f"'{item}'")
        key, value = key.strip(), value.strip()
        require_unit(value, field_by_key(key).metadata["unit"], key)
        out[key] = value
    return out


_BYTE_UNITS = {"": 1, "B": 1, "KB": 1e3, "MB": 1e6, "GB": 1e9, "TB": 1e12, "KIB": 2**10,
               "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}


def parse_bytes(text: str) -> float:
    """``--max-memory`` text (``"2GiB"``, ``"500 MB"``, ``"1e9"``) in bytes."""
    match = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([A-Za-z]*)\s*", text)
    factor = _BYTE_UNITS.get(match[2].upper()) if match else None
    try:
        value = float(match[1]) * factor if match and factor else math.nan
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise HydroqftError(f"--max-memory {text!r}: give a size such as 2GiB, 500MB or "
                            "4e9 (bytes)")
    return value


def clean(obj: Any) -> Any:
    """JSON-safe copy (:func:`hydroqft._io.json_ready`, imported on use)."""
    from hydroqft._io import json_ready

    return json_ready(obj)


def read_records(paths: Sequence[str], time_col: str | None, in_col: str, out_col: str,
                  record_col: str | None) -> list[tuple[str, Any, Any, Any]]:
    import numpy as np
    import pandas as pd

    records = []
    for path in paths:
        try:
            df = pd.read_csv(path)
        except FileNotFoundError:
            raise HydroqftError(f"data file not found: {path}") from None
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise HydroqftError(f"cannot read {path} as CSV: {str(exc).splitlines()[0]}") \
                from None
        needed = [c for c in (time_col, in_col, out_col, record_col) if c]
        missing = [c for c in needed if c not in df.columns]
        if missing:
            raise HydroqftError(f"{path}: no column(s) {', '.join(missing)}; columns are "
                                f"{', '.join(map(str, df.columns))}")
        groups = df.groupby(record_col, sort=False) if record_col else [(Path(path).stem, df)]
        for key, part in groups:
            try:
                u = part[in_col].to_numpy(dtype=float)
                y = part[out_col].to_numpy(dtype=float)
                t = (part[time_col].to_numpy(dtype=float) if time_col
                     else np.arange(len(part), dtype=float))
            except ValueError:
                raise HydroqftError(f"{path}: non-numeric values in the data columns") \
                    from None
            records.append((f"{Path(path).name}:{key}", t, u, y))
    return records
