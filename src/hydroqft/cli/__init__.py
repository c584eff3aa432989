"""The ``hydroqft`` command.

    hydroqft reproduce [--quick] [--config RIG.toml] [--out DIR] [--json]
                                            the thesis end to end, one HTML report
    hydroqft scenarios                      list the built-in scenarios
    hydroqft parameters [--json]            list every actuator parameter
    hydroqft simulate NAME_OR_FILE [--out DIR] [--set SYMBOL=VALUE ...]
                      [--config RIG.toml] [--json] [--no-plot]
    hydroqft identify DATA.csv... --input COL --output COL [--time COL] [--record COL]
                      --num-order M --den-order N [--out DIR] [--json]
                      [--min-fit PERCENT] [--allow-poor-fit]
    hydroqft calibrate LOG.csv... --fit SYMBOLS [--config RIG.toml] [--out DIR]
                       [--starts N] [--bootstrap N] [--profile N] [--ideal-sensors]
                       [--no-plot] [--json]
    hydroqft sweep SCENARIO --samples N [--method lhs] [--workers K | --scheduler ADDR]
                   [--out DIR] [--resume] [--no-plot] [--json]
    hydroqft worst-case SCENARIO --metric NAME [--box 4.2] [--method differential_evolution]
                        [--seed-samples 200 | --start results.parquet] [--workers 2] [--json]
    hydroqft equivalent {force,position,force-disturbance,position-disturbance}
                        [--method model|experiment] [--samples N] [--out DIR] [--json]
    hydroqft qft analyze FILE [--controller G] [--prefilter F] [--json]
    hydroqft qft design FILE [--out DIR] [--no-plot] [--json]
    hydroqft qft design FILE --rig SCENARIO --box BOX [--config RIG.toml] [--rounds N]
                    [--samples N] [--json]
    hydroqft qft shape FILE [--port N] [--no-browser] [--save PATH]
    hydroqft export-c [--out DIR] [--rate 200Hz] [--bumpless] ...
    hydroqft contact certify [--config RIG.toml] [--scenario NAME] [--no-bounce] [--json]

Bad input (unknown scenario or parameter, a value out of range, malformed
TOML) prints one line on stderr and exits with code 2; nothing is written.  So does
an output folder that another hydroqft command is writing into (it is locked while a
command writes).  Ctrl-C exits with code 130 and SIGTERM with 143, each with one line
saying what was kept (see docs/reliability.m

One module per subcommand (:mod:`hydroqft.cli.simulate`, ...), each with its
``cmd_*`` function and an ``add_parser(subparsers)`` that declares its flags;
:func:`build_parser` joins them in the order of ``hydroqft --help``.
"""

from __future__ import annotations

import sys

try:    # a Ctrl-C while the command starts: one line and exit 130, as later (no traceback)
    import argparse
    from collections.abc import Sequence
    from pathlib import Path

    from hydroqft.cli import (
        calibrate,
        commission,
        contact,
        equivalent,
        export_c,
        identify,
        parameters,
        qft,
        reproduce,
        scenarios,
        simulate,
        sweep,
        worst_case,
    )
    from hydroqft.cli.common import (
        EXIT_INTERRUPTED,
        EXIT_POOR_FIT,
        EXIT_TERMINATED,
        EXIT_USAGE,
        Parser,
    )
    from hydroqft.errors import HydroqftError
except KeyboardInterrupt:
    print("hydroqft: interrupted; nothing half-written", file=sys.stderr)
    raise SystemExit(130) from None

__all__ = ["EXIT_INTERRUPTED", "EXIT_POOR_FIT", "EXIT_TERMINATED", "EXIT_USAGE", "SUBCOMMANDS",
           "build_parser", "main"]

#: the subcommand modules, in the order ``hydroqft --help`` lists them
SUBCOMMANDS = (scenarios, parameters, simulate, identify, calibrate, equivalent, sweep,
               worst_case, qft, reproduce, export_c, contact, commission)


def build_parser() -> argparse.ArgumentParser:
    """The ``hydroqft`` parser: ``--version`` and every subcommand module's parser.

    Returns
    -------
    argparse.ArgumentParser
        Its errors print one line on stderr and exit with code 2.
    """
    parser = Parser(prog="hydroqft", description="Robust control of electro-hydraulic "
                    "actuators: virtual test rig of Niksefat (2002).")
    from hydroqft._version import __version__

    parser.add_argument("--version", action="version", version=f"hydroqft {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    for module in SUBCOMMANDS:
        module.add_parser(sub)
    return parser


def _check_out_dir(out) -> None:
    """``--out`` must be a folder or creatable as one (checked before the work starts)."""
    import os

    p = Path(out)
    if p.exists():
        if not p.is_dir():
            raise HydroqftError(f"--out {p} exists and is not a folder; pick a folder path")
        if not os.access(p, os.W_OK):
            raise HydroqftError(f"--out {p} is not writable; pick another folder")
        return
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise HydroqftError(f"--out {p}: {parent} is not a folder; pick a folder path")
    if not os.access(parent, os.W_OK):
        raise HydroqftError(f"--out {p}: cannot create it under {parent} (not writable)")


def _interrupted(exc: KeyboardInterrupt) -> int:
    """One line for Ctrl-C / SIGTERM: what was kept (the notes the code added), exit code."""
    from hydroqft._safety import Terminated

    kept = "; ".join(getattr(exc, "__notes__", ()))
    what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
    print(f"hydroqft: {what}; {kept or 'nothing half-written'}", file=sys.stderr)
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def main(argv: Sequence[str] | None = None) -> int:
    """The ``hydroqft`` command: parse `argv`, run the subcommand, return its exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 for a failed reproduce step, 2 for bad input or an output folder
        in use, 130 on Ctrl-C, 143 on SIGTERM.
    """
    try:    # a Ctrl-C while the parser is built (its modules import numpy): one line, 130
        from hydroqft._safety import interrupt_handlers

        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt as exc:
        code = _interrupted(exc)
        if argv is None:
            _exit_now(code)
        return code
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        _end_command_start()        # from here a Ctrl-C is the command's to handle
        with interrupt_handlers():
            code = _run_command(args)
    except KeyboardInterrupt as exc:     # delivered late, as the command was ending
        code = _interrupted(exc)
    if argv is None and code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        _exit_now(code)
    return code


def _end_command_start() -> None:
    """Give SIGINT back to Python (``KeyboardInterrupt``) where the command's start guard
    (``hydroqft/__init__.py``: one line, exit 130 while the modules import) holds it: the
    command's own handling (clean-up, what was kept) takes over from here."""
    import signal

    if getattr(signal.getsignal(signal.SIGINT), "hydroqft_start_guard", False):
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _exit_now(code: int) -> None:
    """End the process at once after an interrupt (the command's clean-up has run: staging
    removed, locks released, the one line printed): tearing down a large heap at
    interpreter exit can take seconds, and Ctrl-C must stop within two."""
    import os

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _run_command(args: argparse.Namespace) -> int:
    from hydroqft._safety import check_interrupt, interrupt_in

    try:
        out = getattr(args, "out", None)
        if out:
            _check_out_dir(out)      # before any long computation
        try:
            code = int(args.func(args))
            check_interrupt()        # a Ctrl-C that some library code swallowed
            return code
        except KeyboardInterrupt:
            raise
        except Exception as exc:     # Ctrl-C that compiled code wrapped into another error
            interrupt = interrupt_in(exc)
            if interrupt is None:
                raise
            raise interrupt from None
    except HydroqftError as exc:
        print(f"hydroqft: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:          # output piped into e.g. `head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:           # disk full, permissions, ...: one line, no traceback
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"hydroqft: error: cannot write or read {where}{exc.strerror or exc}; check "
              "the path and free space", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
