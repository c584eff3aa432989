"""Check that ``hydroqft reproduce`` still writes the reference outputs byte for byte.

The references in ``benchmarks/reference/{quick,full}/`` (``thesis_vs_hydroqft.csv``,
``qft/controllers.json``) were written by ``hydroqft reproduce [--quick]`` on the
commit before the 0.3 restructuring (013e932).  A move or merge that changes no
algorithm must leave them byte-identical; this script runs the reproduce, compares
the files and prints one row per file.

Usage::

    python benchmarks/check_reproduce_unchanged.py [--quick] [--keep DIR]

Exit 0 when every file is identical, 1 otherwise (the first differing CSV rows are
printed).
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="compare the quick run")
    ap.add_argument("--keep", help="write the run here (default: a temporary folder)")
    args = ap.parse_args(argv)
    kind = "quick" if args.quick else "full"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep or tmp) / "reproduce"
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
            ok = new.is_file() and ref.read_bytes() == new.read_bytes()
            same &= ok
            print(f"{name:<26} {_digest(ref):<18} "
                  f"{_digest(new) if new.is_file() else 'missing':<18} {'yes' if ok else 'NO'}")
            if not ok and new.is_file():
                print("\n".join(_diff_lines(ref, new)))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
