"""Check that ``hydroqft reproduce`` still writes the reference outputs byte for byte.

The references in ``benchmarks/reference/{quick,full}/`` (``thesis_vs_hydroqft.csv``,
``qft/controllers.json``) were written by ``hydroqft reproduce [--quick]``: ``full/`` on
the commit before the 0.3 restructuring (013e932), ``quick/`` again on 7a2e3b9, after the
verification grid was extended past the loop's corners (issue 25: it moved the kept
position design), and again after 4c7cd3c, when the rig located stick-slip events inside
the RK4 step (the experimental families and both kept pairs moved); ``full/`` was
re-recorded after that change too.  A move or merge that changes no
algorithm must leave them byte-identical; this script runs the reproduce, compares
the files and prints one row per file.

Usage::

    python benchmarks/check_reproduce_unchanged.py [--quick] [--keep DIR]

Exit 0 when every file is the same, 1 otherwise (the first differences are printed).
``controllers.json`` is compared byte for byte; ``thesis_vs_hydroqft.csv`` by its numeric
columns (``thesis``, ``hydroqft``, ``hydroqft_designed``) for every row of the reference,
keyed by ``ref`` and ``quantity``: a run may add rows and columns (units, "compares",
"why ours differs"), and fill a cell the reference left empty, without a new
reference. ``--from DIR`` compares an existing run.
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
FILES = {"thesis_vs_hydroqft.csv": "thesis_vs_hydroqft.csv",
         "controllers.json": "qft/controllers.json"}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _diff_lines(ref: Path, new: Path, most: int = 8) -> list[str]:
    a = ref.read_text().splitlines()
    b = new.read_text().splitlines()
    out = []
    for i in range(max(len(a), len(b))):
        x = a[i] if i < len(a) else "<missing>"
        y = b[i] if i < len(b) else "<missing>"
        if x != y:
            out.append(f"    line {i + 1}:\n      ref: {x}\n      new: {y}")
            if len(out) >= most:
                break
    return out


#: the CSV's columns that hold numbers (compared by value; the others are words and units)
NUMERIC = ("thesis", "hydroqft", "hydroqft_designed")


def _csv_rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    import csv

    with open(path, newline="") as f:
        return {(r["ref"], r["quantity"]): r for r in csv.DictReader(f)}


def _same_numbers(ref: Path, new: Path) -> tuple[bool, list[str]]:
    """The reference CSV's numeric columns, row by row (keyed by ref and quantity), against
    the new run's: columns and rows the new CSV adds, and its words and units, are free."""
    a, b = _csv_rows(ref), _csv_rows(new)
    out = []
    for key, row in a.items():
        other = b.get(key)
        if other is None:
            out.append(f"    row {key} missing")
            continue
        for col in NUMERIC:
            if row.get(col, "") == "":
                continue      # the reference run did not report it (e.g. our pair's
                #               rebound count, added later): new, not changed
            if row.get(col, "") != other.get(col, ""):
                out.append(f"    {key} {col}:\n      ref: {row.get(col)}\n      new: "
                           f"{other.get(col)}")
    return not out, out[:8]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="compare the quick run")
    ap.add_argument("--keep", help="write the run here (default: a temporary folder)")
    ap.add_argument("--from", dest="existing", help="compare the outputs of an existing "
                    "reproduce folder (of the same mode) instead of running one")
    args = ap.parse_args(argv)
    kind = "quick" if args.quick else "full"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.existing) if args.existing else Path(args.keep or tmp) / "reproduce"
        if not args.existing:
            cmd = [sys.executable, "-m", "hydroqft", "reproduce", "--out", str(out)]
            if args.quick:
                cmd.append("--quick")
            t0 = time.perf_counter()
            run = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if run.returncode != 0:
                print(run.stdout[-2000:], run.stderr[-2000:], sep="\n")
                print(f"reproduce exited {run.returncode}")
                return 1
            print(f"reproduce {kind}: {wall:.1f} s")
        print(f"{'file':<26} {'reference':<18} {'this run':<18} same")
        same = True
        for name, rel in FILES.items():
            ref, new = HERE / "reference" / kind / name, out / rel
            if name.endswith(".csv") and new.is_file():
                ok, diff = _same_numbers(ref, new)
            else:
                ok = new.is_file() and ref.read_bytes() == new.read_bytes()
                diff = _diff_lines(ref, new) if not ok and new.is_file() else []
            same &= ok
            print(f"{name:<26} {_digest(ref):<18} "
                  f"{_digest(new) if new.is_file() else 'missing':<18} {'yes' if ok else 'NO'}")
            if diff:
                print("\n".join(diff))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
