"""Issue 28: a seeded fuzz suite over the CLI flags and the design, scenario, rig and box
TOML files and log headers.  Every generated case must end in exit 0 or 2 (one line on
stderr, no traceback) within its time budget and write no file outside ``--out``.

The commands run in-process through :func:`hydroqft.cli.main`; the long computations
they start (a run, a sweep, a design, a certificate) are replaced by a stub that records
"accepted", so what is tested is the validation that must happen before any work: a
case that reaches the stub has passed every check.  ``HYDROQFT_FUZZ_SEED`` picks another
seed (default 0, so CI is deterministic); ``HYDROQFT_FUZZ_SCALE`` multiplies the counts.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import os
import random
import time
import tomllib
from pathlib import Path
from typing import Any

import pytest

import hydroqft.cli as cli
from hydroqft.errors import HydroqftError

ROOT = Path(__file__).resolve().parents[1] / "src" / "hydroqft"
SEED = int(os.environ.get("HYDROQFT_FUZZ_SEED", "0"))
SCALE = float(os.environ.get("HYDROQFT_FUZZ_SCALE", "1"))
#: seconds one case may take (the budget of a validation, far above the typical 20 ms)
CASE_BUDGET_S = 3.0
COUNTS = {"flags": 400, "scenario": 700, "design": 400, "rig": 400, "box": 200, "log": 300}


def _n(kind: str) -> int:
    return max(1, int(COUNTS[kind] * SCALE))


class _Accepted(Exception):
    """Raised by the stubs: the command passed its checks and would start the work."""


def _stub(*args: Any, **kwargs: Any) -> Any:
    raise _Accepted


@pytest.fixture(scope="module")
def stubbed():
    mp = pytest.MonkeyPatch()
    import hydroqft.contact.certificate.report as certificate
    import hydroqft.ident.equivalent as equivalent
    import hydroqft.qft as qft
    import hydroqft.sim.runner as runner
    import hydroqft.studies.design_report as design_report
    import hydroqft.studies.rig_design as rig_design
    import hydroqft.sweep as sweep
    import hydroqft.sweep.main as sweep_main

    for module, name in ((runner, "run_scenario"), (sweep_main, "run_sweep"),
                         (design_report, "compare"), (rig_design, "design_on_rig"),
                         (qft, "analyze"), (certificate, "certify_contact"),
                         (sweep, "worst_case"), (equivalent, "model_based_family"),
                         (equivalent, "family_from_records")):
        mp.setattr(module, name, _stub)
    mp.setattr(cli, "build_parser", functools.lru_cache(maxsize=1)(cli.build_parser))
    mp.setattr(qft, "load_design", _loaded_once(qft.load_design))   # the CLI's (qd.)
    yield
    mp.undo()


def _loaded_once(load_design):
    """``load_design`` remembered per (file, rig) once it has loaded: the flag cases name
    the same few shipped designs again and again (124 qft cases, 0.1-0.5 s a load, 7.7 of
    the flag test's 10.5 s), and a shipped file on one rig loads to the same problem each
    time; a refusal is not remembered (it is raised again by a fresh load). The design
    files' own validation is test_fuzz_design_files'."""
    done: dict[tuple, Any] = {}

    def load(path_or_name, *, rig=None):
        key = (os.fspath(path_or_name), rig)
        try:
            return done[key]
        except KeyError:
            done[key] = problem = load_design(path_or_name, rig=rig)
            return problem
        except TypeError:                # an unhashable rig: no memory
            return load_design(path_or_name, rig=rig)

    return load


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def run_case(argv: list[str], work: Path, outs: tuple[Path, ...] = ()) -> str:
    """Run `argv` in `work`; "accepted", "0" or "2" (anything else fails the test)."""
    before = _files(work)
    err, out = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    code: Any
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = cli.main(argv)
    except _Accepted:
        code = "accepted"
    except SystemExit as exc:        # argparse: --help (0) or a usage error (2)
        code = exc.code
    elapsed = time.perf_counter() - t0
    text = err.getvalue()
    assert "Traceback" not in text, (argv, text)
    assert code in ("accepted", 0, 2), (argv, code, text)
    if code == 2:
        lines = [ln for ln in text.splitlines() if ln.startswith("hydroqft: error:")]
        assert len(lines) == 1 and "\n" not in lines[0], (argv, text)
    assert elapsed < CASE_BUDGET_S, (argv, elapsed)
    new = {f for f in _files(work) - before
           if not any(Path(work, f).resolve().is_relative_to(o.resolve()) for o in outs)}
    assert not new, (argv, sorted(new))
    return str(code)


# ---------------------------------------------------------------------- values
def _number(rng: random.Random) -> str:
    return rng.choice(["0", "1", "2", "3", "-1", "-0", "5", "20", "1e3", "1e6", "1e9",
                       "1e12", str(10**30), "2.5", "nan", "inf", "-inf", "0x10", "1_000",
                       "", " ", "abc", "1e", "١٢", "1" * 40, str(rng.randint(-10, 10**7))])


def _size(rng: random.Random) -> str:
    return rng.choice(["2GiB", "1TiB", "1000TiB", "500 MB", "1e9", "0", "-1GB", "1 XB", "",
                       "nan", "8GiB", "1KiB", "1e300", str(rng.randint(1, 10**12))])


def _duration(rng: random.Random) -> str:
    return rng.choice(["24h", "1 h", "30 min", "3600", "0", "-5 s", "1e12 s", "abc", "5 m",
                       "1 s", "1e9 h", "nan s", ""])


def _quantity(rng: random.Random, unit: str) -> Any:
    return rng.choice([0, 1, -1, 1e-9, 1e30, -1e30, 2.5, f"1 {unit}", f"-1 {unit}",
                       f"1e6 {unit}", f"1e12 {unit}", f"0 {unit}", "1 kg", "abc", "", True,
                       [1, 2], {"a": 1}, f"1e-6 {unit}", f"3 m{unit}", 10**20])


SCENARIOS = ["fig4.20", "fig5.7", "table6.1", "fig2.4", "nope", "fig4.20.toml", ""]
DESIGNS = ["force_nonlinear", "position", "force_linear", "nope", ""]
BOXES = ["4.1", "4.2", "5.1", "9.9", "", "box.toml"]
PARAMS = ["p_s", "k_e", "beta", "m_a", "x_star", "f_samp", "nope", "", "A_i"]


def _flag_case(rng: random.Random, out: str) -> list[str]:
    """A random command line of one of the subcommands."""
    kind = rng.choice(["simulate", "sweep", "design", "rig", "analyze", "worst", "equiv",
                       "certify", "export", "misc"])
    args: list[str]
    if kind == "simulate":
        args = ["simulate", rng.choice(SCENARIOS), "--out", out]
        if rng.random() < 0.5:
            value = rng.choice(["1500psi", "1e9 Pa", "-1", "x", "35 kN/m", "1e40 Pa"])
            args += ["--set", f"{rng.choice(PARAMS)}={value}"]
        if rng.random() < 0.4:
            args += ["--max-steps", _number(rng)]
        if rng.random() < 0.4:
            args += ["--max-memory", _size(rng)]
    elif kind == "sweep":
        args = ["sweep", rng.choice(SCENARIOS), "--samples", _number(rng), "--out", out]
        args += rng.choice([[], ["--method", rng.choice(["lhs", "grid", "vertices", "x"])]])
        args += rng.choice([[], ["--seed", _number(rng)], ["--workers", _number(rng)],
                            ["--box", rng.choice(BOXES)], ["--max-memory", _size(rng)],
                            ["--max-time", _duration(rng)]])
    elif kind in ("design", "rig"):
        args = ["qft", "design", rng.choice(DESIGNS)]
        if kind == "rig":
            args += ["--rig", rng.choice(SCENARIOS), "--box", rng.choice(BOXES)]
            for flag in ("--rounds", "--samples", "--seed", "--workers"):
                if rng.random() < 0.4:
                    args += [flag, _number(rng)]
            args += rng.choice([[], ["--max-memory", _size(rng)],
                                ["--max-time", _duration(rng)]])
    elif kind == "analyze":
        args = ["qft", "analyze", rng.choice(DESIGNS)]
        args += rng.choice([[], ["--controller", rng.choice(["G_4.54", "G_5.20", "x"])]])
    elif kind == "worst":
        args = ["worst-case", rng.choice(SCENARIOS), "--metric",
                rng.choice(["settling_time", "overshoot_percent", "nope"])]
        for flag in ("--seed-samples", "--starts", "--generations", "--maxiter", "--seed",
                     "--workers"):
            if rng.random() < 0.3:
                args += [flag, _number(rng)]
    elif kind == "equiv":
        args = ["equivalent", rng.choice(["force", "position", "nope"]), "--method", "model"]
        for flag in ("--samples", "--outputs", "--seed"):
            if rng.random() < 0.4:
                args += [flag, _number(rng)]
        args += rng.choice([[], ["--box", rng.choice(BOXES)]])
    elif kind == "certify":
        args = ["contact", "certify", "--scenario", rng.choice(SCENARIOS)]
        args += rng.choice([[], ["--box", rng.choice(BOXES)], ["--config", "nope.toml"]])
    elif kind == "export":
        args = ["export-c", "--out", out, "--rate", rng.choice(["200 Hz", "0 Hz", "-1 Hz",
                                                               "1e12 Hz", "abc", "500Hz"])]
    else:
        args = rng.choice([["parameters"], ["scenarios"], ["nope"], ["simulate"],
                           ["sweep", "--help"], ["qft"], ["--version"]])
    if rng.random() < 0.05:
        args.insert(rng.randrange(len(args) + 1), rng.choice(["--nope", "-x", "--json"]))
    return args


def test_fuzz_cli_flags(stubbed, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = random.Random(SEED)
    out = tmp_path / "out"
    seen: dict[str, int] = {}
    for _ in range(_n("flags")):
        code = run_case(_flag_case(rng, str(out)), tmp_path, (out,))
        seen[code] = seen.get(code, 0) + 1
    # the generator reaches both sides: refusals and accepted requests
    n = _n("flags")
    assert seen.get("2", 0) > 0.2 * n and seen.get("accepted", 0) > 0.02 * n, seen


# ------------------------------------------------------------------- TOML files
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dump_toml(doc: dict[str, Any]) -> str:
    """A small TOML writer: scalars, lists and tables (arrays of tables inline)."""
    lines = [f'"{k}" = {_toml_value(v)}' for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f'["{k}"]')
            lines += [f'"{kk}" = {_toml_value(vv)}' for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


def mutate(doc: dict[str, Any], rng: random.Random, units: tuple[str, ...]) -> dict[str, Any]:
    """A copy of `doc` with one to three random changes (a value replaced, a key removed
    or an unknown key added)."""
    doc = tomllib.loads(dump_toml(doc))           # a deep copy
    for _ in range(rng.randint(1, 3)):
        paths = _paths(doc)
        if not paths:
            break
        path = rng.choice(paths)
        parent: Any = doc
        for p in path[:-1]:
            parent = parent[p]
        action = rng.random()
        if action < 0.1 and isinstance(parent, dict):
            del parent[path[-1]]
        elif action < 0.2 and isinstance(parent, dict):
            parent[rng.choice(["nope", "Duration", "min_dwel", "scenarioz"])] = 1
        else:
            parent[path[-1]] = _quantity(rng, rng.choice(units))
    return doc


def _toml_cases(kind: str, base: Path, units: tuple[str, ...], argv, tmp_path: Path) -> dict:
    rng = random.Random(f"{SEED}-{kind}")
    doc = tomllib.loads(base.read_text())
    out = tmp_path / "out"
    seen: dict[str, int] = {}
    for i in range(_n(kind)):
        f = tmp_path / f"{kind}{i % 7}.toml"
        f.write_text(dump_toml(mutate(doc, rng, units)))
        code = run_case(argv(f, out), tmp_path, (out,))
        seen[code] = seen.get(code, 0) + 1
    return seen


def test_fuzz_scenario_files(stubbed, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ROOT / "sim" / "data" / "scenarios" / "table6.1.toml"
    seen = _toml_cases("scenario", base, ("s", "m", "N", "Hz"),
                       lambda f, out: ["simulate", str(f), "--out", str(out)], tmp_path)
    assert seen.get("2", 0) > 0 and seen.get("accepted", 0) > 0, seen


def test_fuzz_rig_files(stubbed, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ROOT / "params" / "data" / "thesis_calibrated_rig.toml"
    seen = _toml_cases("rig", base, ("Pa", "m", "kg", "N/m", "Hz"),
                       lambda f, out: ["simulate", "fig4.20", "--config", str(f), "--out",
                                       str(out)], tmp_path)
    assert seen.get("2", 0) > 0 and seen.get("accepted", 0) > 0, seen


def test_fuzz_box_files(stubbed, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = ROOT / "params" / "data" / "table_4_2.toml"
    seen = _toml_cases("box", base, ("Pa", "m", "kg"),
                       lambda f, out: ["sweep", "fig4.20", "--box", str(f), "--samples", "4",
                                       "--out", str(out)], tmp_path)
    assert seen.get("2", 0) > 0, seen


def test_fuzz_design_files(tmp_path):
    """Design files through the schema and the documented limits (``load_design`` builds
    the family too, 0.1 s a file: a few of them run whole below)."""
    from hydroqft.qft import design_file as D
    from hydroqft.schema import Where

    rng = random.Random(f"{SEED}-design")
    for name in ("force_nonlinear", "position"):
        doc = tomllib.loads((D.DATA_DIR / f"{name}.toml").read_text())
        for i in range(_n("design") // 2):
            raw = tomllib.loads(dump_toml(mutate(doc, rng, ("s", "Hz", "rad/s"))))
            t0 = time.perf_counter()
            try:
                D._check_frequency_counts("d.toml", raw)
                D.DESIGN_FILE.read(raw, Where("d.toml"))
                if i % 25 == 0:               # a few whole loads, family and problem
                    f = tmp_path / "d.toml"
                    f.write_text(dump_toml(raw))
                    D.load_design(f)
            except HydroqftError as exc:
                assert "\n" not in str(exc)
            assert time.perf_counter() - t0 < CASE_BUDGET_S


def test_fuzz_log_headers(tmp_path):
    """CSV logs with random headers, separators, encodings and rows: read or refused with
    one line (the reader ``identify`` and ``equivalent --method logs`` share)."""
    from hydroqft.cli.common import read_records

    rng = random.Random(f"{SEED}-log")
    names = ["t", "u", "y", "time", "record", "", " u", "U", "y ", "\ufeffu", "é", "1", "u,y"]
    for i in range(_n("log")):
        cols = [rng.choice(names) for _ in range(rng.randint(0, 5))]
        sep = rng.choice([",", ";", "\t", ",,"])
        body = "\n".join(sep.join(rng.choice(["0", "1.5", "nan", "x", "", "1e400", "-3"])
                                  for _ in cols) for _ in range(rng.randint(0, 6)))
        text = sep.join(cols) + "\n" + body
        f = tmp_path / f"log{i % 5}.csv"
        f.write_bytes(text.encode(rng.choice(["utf-8", "utf-8-sig", "latin-1"]),
                                  errors="replace"))
        try:
            read_records([str(f)], rng.choice([None, "t"]), "u", "y",
                         rng.choice([None, "record"]))
        except HydroqftError as exc:
            assert "\n" not in str(exc)


# ------------------------------------------------------------------ memory cap
@pytest.mark.skipif(not hasattr(os, "fork") or not Path("/proc/self/statm").exists(),
                    reason="needs ulimit -v (Linux)")
def test_memory_cap_refuses_before_allocating(tmp_path):
    """Under ``ulimit -v 1.5 GiB`` a sweep whose tables would need 1.1 GiB (inside the
    default 2 GiB budget) is refused by the estimate, one line and exit 2, not by a
    MemoryError traceback; so is a ``--max-memory`` above what the process can get."""
    import subprocess
    import sys

    def capped(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(["bash", "-c", 'ulimit -v 1500000 && exec "$@"', "capped",
                               sys.executable, "-m", "hydroqft", *argv],
                              capture_output=True, text=True, cwd=tmp_path, timeout=120)

    for argv, needle in ((("sweep", "fig4.20", "--samples", "1000000"),
                          "this process can get"),
                         (("simulate", "fig4.20", "--max-memory", "2GiB"),
                          "--max-memory 2GiB: this process can get at most")):
        r = capped(*argv)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []
