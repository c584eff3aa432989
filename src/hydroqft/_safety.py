"""Data safety: output-folder locks, content hashes, whole-run staging, leftover cleanup,
worker lifetime and interrupt detection.

* :func:`output_lock` takes an exclusive lock on an output folder for the duration of a
  command (``fcntl.flock`` on ``.hydroqft.lock``, which the kernel releases when the
  holder dies, however it dies; an ``O_EXCL`` lock file with stale-pid detection where
  ``fcntl`` does not exist).  The file names the holder (pid, command, start time), so a
  second command into the same folder fails at once with one line naming it.
* :func:`content_sha256` hashes the canonical JSON of any configuration object
  (dataclasses, numpy arrays, mappings), so a manifest can tell whether the run it
  describes is the one being resumed.
* :func:`staged_run` writes a whole run into ``.staging-<pid>`` inside the output folder
  and publishes it at the end, replacing the previous run's entries; an interrupted run
  leaves the previous results as they were.
* :func:`clean_leftovers` removes the staging folders and temporary files of processes
  that no longer exist (``.staging-<pid>``, ``.<name>.staging-<pid>-*``,
  ``.<name>.<pid>-*.tmp``).
* :func:`die_with_parent` makes a worker process exit when its parent does
  (``prctl(PR_SET_PDEATHSIG)`` on Linux, plus a parent-pid watchdog thread everywhere).
* :class:`Background` runs one independent job in a forked child while the caller goes
  on (in the caller where fork is unsafe or the child dies).
* :func:`interrupt_in` finds a ``KeyboardInterrupt`` that a library (numba, scipy) wrapped
  into another exception, so that Ctrl-C is never mistaken for a failure.
* :func:`interrupt_handlers` turns Ctrl-C and SIGTERM into exceptions at a safe point: when
  the signal arrives while compiled numba code is calling back into Python (numba's glue
  code, which does not survive an exception raised there: a SystemError or a segmentation
  fault) or while llvmlite's wrappers handle LLVM objects (a cached kernel loading),
  raising is retried a few milliseconds later, once control is back in Python;
  so is an interrupt that landed in a finalizer or a garbage-collector callback, where
  CPython would print it as "Exception ignored" and go on.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import hashlib
import json
import math
import os
import re
import shutil
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK_NAME", "Background", "OutputLockedError", "Terminated", "canonical",
           "check_interrupt", "clean_leftovers", "content_sha256", "die_with_parent",
           "in_background", "interrupt_handlers", "interrupt_in", "output_lock", "pid_alive",
           "staged_run"]

#: Name of the lock file inside a locked output folder.
LOCK_NAME = ".hydroqft.lock"
#: Seconds between two checks of the parent pid in a worker.
WATCHDOG_PERIOD_S = 0.5
#: Seconds after which an interrupt that arrived inside numba's (or llvmlite's) glue code
#: is raised again.
INTERRUPT_RETRY_S = 0.01

_PR_SET_PDEATHSIG = 1
_STAGING = re.compile(r"^\.staging-(\d+)$|^\.replaced-(\d+)$|^\..+\.staging-(\d+)-[^/]*$")
_TMP = re.compile(r"^\..+\.(\d+)-[A-Za-z0-9_]+\.tmp$")


class OutputLockedError(HydroqftError):
    """The output folder is being written by another hydroqft command."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so that clean-up code runs."""


# --------------------------------------------------------------------- processes
def pid_alive(pid: int) -> bool:
    """Whether a process with id `pid` exists (a zombie counts as dead).

    Parameters
    ----------
    pid : int
        Process id.

    Returns
    -------
    bool
    """
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # pragma: no cover - Windows without the process
        return False
    with contextlib.suppress(OSError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rpartition(")")[2].split()[0] != "Z"
    return True


def interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The ``KeyboardInterrupt`` that `exc` is or wraps (``__cause__``/``__context__``).

    numba and some C extensions turn a Ctrl-C that arrives inside them into a
    ``SystemError`` (or another error) chained to the ``KeyboardInterrupt``; code that
    catches ``Exception`` must re-raise those.

    Parameters
    ----------
    exc : BaseException
        A caught exception.

    Returns
    -------
    KeyboardInterrupt or None
        The interrupt, or None when `exc` has nothing to do with one.
    """
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


#: packages whose Python code a raised interrupt must not cut short: numba's glue between
#: compiled and Python code, and llvmlite's wrappers of LLVM objects (numba loads a cached
#: kernel through them on its first call; an interrupt raised between two of their calls
#: left an object half made, and the process died of SIGSEGV instead of exiting 130)
GLUE_PACKAGES = ("numba", "llvmlite")


def _in_glue_code(frame: Any) -> bool:
    """Whether the Python frame a signal interrupted is numba's or llvmlite's own code
    (:data:`GLUE_PACKAGES`)."""
    if frame is None:
        return False
    filename = os.path.abspath(frame.f_code.co_filename)
    for name in GLUE_PACKAGES:
        package = sys.modules.get(name)
        path = getattr(package, "__file__", None)
        if path and filename.startswith(os.path.dirname(os.path.abspath(path)) + os.sep):
            return True
    return False


#: the one pending retry of a signal that landed in glue code (:func:`_in_glue_code`;
#: or None)
_retry: threading.Timer | None = None
#: signals received while :func:`interrupt_handlers` was active (a raised interrupt can be
#: swallowed by CPython, e.g. inside an ``isinstance`` check or the import machinery)
_requested: list[int] = []


def check_interrupt() -> None:
    """Raise the interrupt a signal asked for if it was lost on the way (see
    :func:`interrupt_handlers`); nothing when none came.

    Raises
    ------
    KeyboardInterrupt
        :class:`Terminated` for SIGTERM.
    """
    if _requested:
        raise Terminated() if signal.SIGTERM in _requested else KeyboardInterrupt()


def _retry_signal(signum: int) -> None:
    """Deliver `signum` again to the main thread, if our handler is still installed."""
    global _retry
    import _thread

    _retry = None
    if signal.getsignal(signum) is _raise_interrupt:
        _thread.interrupt_main(signum)


def _cancel_retry() -> None:
    global _retry
    if _retry is not None:
        _retry.cancel()
        _retry = None


def _lost_interrupt_hook(unraisable: Any) -> None:
    """``sys.unraisablehook`` while :func:`interrupt_handlers` is active.

    An interrupt raised while Python runs a finalizer (a ``__del__``, a weakref callback, a
    garbage-collector callback) cannot propagate: CPython reports it as "Exception ignored
    in ..." with a traceback, and the run goes on.  Here it is delivered again a few
    milliseconds later, once control is back in ordinary code, and nothing is printed;
    every other unraisable exception goes to the previous hook.
    """
    exc = getattr(unraisable, "exc_value", None)
    if isinstance(exc, KeyboardInterrupt) and _requested:
        _schedule_retry(signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
        return
    (_previous_hook or sys.__unraisablehook__)(unraisable)


def _schedule_retry(signum: int) -> None:
    """Deliver `signum` to the main thread again after :data:`INTERRUPT_RETRY_S`."""
    global _retry
    if _retry is None:            # one retry at a time; a later raise cancels it
        _retry = threading.Timer(INTERRUPT_RETRY_S, _retry_signal, args=(signum,))
        _retry.daemon = True
        _retry.start()


#: the unraisable hook that :func:`interrupt_handlers` replaced
_previous_hook: Any = None


def _raise_interrupt(signum: int, frame: Any) -> None:
    if _in_glue_code(frame):
        _schedule_retry(signum)
        return
    _cancel_retry()
    _requested.append(signum)
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


@contextlib.contextmanager
def interrupt_handlers() -> Iterator[None]:
    """Ctrl-C raises ``KeyboardInterrupt`` and SIGTERM :class:`Terminated`, at a safe point.

    While the ``with`` block runs (main thread only; elsewhere it does nothing), SIGINT
    and SIGTERM raise in the main thread as usual, except when they interrupt numba's
    Python glue code called from compiled code or llvmlite's (:data:`GLUE_PACKAGES`):
    there raising is retried after
    :data:`INTERRUPT_RETRY_S`.  A SIGINT that the process ignores (started in the
    background) stays ignored.  The previous handlers are restored on exit.

    Yields
    ------
    None
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    global _previous_hook
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    _requested.clear()
    hook = sys.unraisablehook
    try:
        if previous[signal.SIGINT] is signal.default_int_handler:
            signal.signal(signal.SIGINT, _raise_interrupt)
        signal.signal(signal.SIGTERM, _raise_interrupt)
        if hook is not _lost_interrupt_hook:
            _previous_hook = hook
            sys.unraisablehook = _lost_interrupt_hook
        yield
    finally:
        if sys.unraisablehook is _lost_interrupt_hook and hook is not _lost_interrupt_hook:
            sys.unraisablehook = hook
        try:
            pending = _retry
            _cancel_retry()
            if pending is not None:
                # a retry already in flight delivers its signal now, to our handler (which
                # raises), not later to the restored default handler (which would turn a
                # clean exit 130 into death by SIGINT)
                pending.join()
                for _ in range(16):   # the main thread runs pending handlers at back edges
                    pass
        finally:
            for sig, handler in previous.items():
                if handler is not None:
                    signal.signal(sig, handler)


def die_with_parent(parent_pid: int) -> None:
    """Make the calling (worker) process exit when process `parent_pid` is gone.

    On Linux the kernel sends SIGKILL when the parent dies (``PR_SET_PDEATHSIG``); a
    daemon thread also checks every :data:`WATCHDOG_PERIOD_S` whether the parent pid
    changed (the portable fallback).  Exits at once if the parent is already gone.

    Parameters
    ----------
    parent_pid : int
        Process id of the parent at the time the worker was started.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(WATCHDOG_PERIOD_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="hydroqft-parent-watchdog", daemon=True).start()


def own_numba_init_lock() -> None:
    """Give this forked child its own lock around the start of numba's thread pool.

    numba guards that start (``get_num_threads``, the first ``parallel=True`` call) with
    a multiprocessing RLock made once per process tree
    (``numba.np.ufunc.parallel._backend_init_process_lock``): a forked child inherits
    that very semaphore.  A child killed while it holds the lock (a sweep worker
    terminated when its pool broke, a :class:`Background` child cancelled) leaves it
    held for good, and every later child, and the parent if it had not started its pool,
    then blocks forever in its first ``get_num_threads``: a CI run hung so in the sweep
    test whose worker dies, its resubmitted chunks waiting in numba's lock.  With the
    lock dropped here numba makes the child its own on first use (the same guard within
    the child; the start it guards is per process).  Call it first thing in a forked
    child; harmless where numba is not imported.
    """
    mod = sys.modules.get("numba.np.ufunc.parallel")
    if mod is not None and hasattr(mod, "_backend_init_process_lock"):
        mod._backend_init_process_lock = None


def start_child(parent_pid: int) -> None:
    """The first steps of a forked worker or child: numba's lock of its own
    (:func:`own_numba_init_lock`), exit with the parent (:func:`die_with_parent`),
    Ctrl-C left to the parent (ignored here) and SIGTERM's default action (not the
    parent's handler, inherited through fork).

    Parameters
    ----------
    parent_pid : int
        Process id of the parent at the time the child was started.
    """
    own_numba_init_lock()
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


#: set in a :class:`Background` child (see :func:`in_background`)
_IN_BACKGROUND = False


def in_background() -> bool:
    """Whether this process is a :class:`Background` child.

    Such a child must not enter numba's thread pool (a ``parallel=True`` kernel: with
    the ``omp`` threading layer a forked child cannot run one after its parent has) and
    has a watchdog thread (so a sweep there would spawn, not fork, its workers): the
    batched rig kernel (:func:`hydroqft.sim.batch.simulate_batch`) then runs on the
    calling thread and a sweep's chunks in the process, with the same results.

    Returns
    -------
    bool
    """
    return _IN_BACKGROUND


def _background_child(conn: Any, fn: Any, args: tuple, parent_pid: int, nice: int) -> None:
    """The forked child of :class:`Background`: ``fn(*args)`` sent back as
    ``(True, value)`` or ``(False, exception)``; Ctrl-C is the parent's."""
    global _IN_BACKGROUND
    _IN_BACKGROUND = True
    start_child(parent_pid)
    if nice:
        os.nice(nice)
    # the inherited objects are the parent's: a collection here would visit them all and
    # copy every page they sit on (fork's copy-on-write); a figure drawn here took 0.71 s
    # against 0.58 s with this (median of 8, in a process holding a reproduce's imports)
    gc.freeze()
    try:
        out: tuple = (True, fn(*args))
    except BaseException as exc:   # the parent re-raises it
        out = (False, exc)
    try:
        conn.send(out)
    except Exception as exc:       # an exception that does not pickle: its line
        conn.send((False, HydroqftError(f"{type(exc).__name__}: {exc}")))
    conn.close()


class Background:
    """``fn(*args)`` in a forked child process while the caller goes on.

    For independent, deterministic work (the same inputs give the same result in any
    process) that would otherwise wait for a core the caller leaves idle.  The child is
    started only where ``fork`` is safe (Linux, no other thread in the caller: the same
    rule as the sweep's workers); elsewhere, and when the child dies without a result
    (killed, out of memory), :meth:`result` runs ``fn`` in the caller instead, so the
    answer never depends on which way it ran.  The child ignores Ctrl-C (the caller's
    to handle) and exits with the caller; :meth:`cancel` kills it.  The job must not
    enter a numba ``parallel=True`` kernel other than through
    :func:`hydroqft.sim.batch.simulate_batch` and the sweeps, which run on one thread
    in the child (:func:`in_background`): with the ``omp`` threading layer a forked
    child cannot run one after its parent has (libgomp is not fork-safe).

    Parameters
    ----------
    fn : callable
        A module-level function.
    *args
        Its arguments (inherited by the child, not pickled); the result is pickled back.
    nice : int, keyword only
        Added to the child's niceness (default 0): work whose result is wanted only later
        yields its core to the caller when more processes than cores are runnable (a
        quick reproduce's position design ran at about 0.8x beside three equal children).
    """

    def __init__(self, fn: Any, *args: Any, nice: int = 0) -> None:
        self._fn, self._args = fn, args
        self._proc: Any = None
        self._conn: Any = None
        if sys.platform.startswith("linux") and threading.active_count() == 1:
            import multiprocessing

            ctx = multiprocessing.get_context("fork")
            recv, send = ctx.Pipe(duplex=False)
            self._proc = ctx.Process(target=_background_child,
                                     args=(send, fn, args, os.getpid(), nice), daemon=True)
            self._proc.start()
            send.close()
            self._conn = recv
        #: whether the work was started in a child process
        self.forked = self._proc is not None

    def result(self) -> Any:
        """Wait for ``fn(*args)`` and return it (or raise what it raised).

        Returns
        -------
        object
            The function's result.
        """
        if self._proc is None:
            return self._fn(*self._args)
        try:
            ok, value = self._conn.recv()
        except (EOFError, OSError):       # died without a result: do it here
            self._finish()
            return self._fn(*self._args)
        self._finish()
        if not ok:
            raise value
        return value

    def cancel(self) -> None:
        """Kill the child if it still runs (after an interrupt or a failure)."""
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
        self._finish()

    def _finish(self) -> None:
        if self._proc is not None:
            self._proc.join(5.0)
            self._conn.close()
            self._proc = None


# ------------------------------------------------------------------------ locks
_HELD: dict[Path, int] = {}
_HELD_GUARD = threading.Lock()


def _holder_text(path: Path) -> str:
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return "another hydroqft command"
    started = info.get("started")
    when = (time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(started))
            if isinstance(started, int | float) else "?")
    return f"pid {info.get('pid')} ({info.get('command', '?')}, started {when})"


def _lock_info(command: str) -> bytes:
    return json.dumps({"pid": os.getpid(), "command": command, "started": time.time(),
                       "host": os.uname().nodename if hasattr(os, "uname") else ""}).encode()


def _busy(directory: Path, path: Path) -> OutputLockedError:
    return OutputLockedError(f"{directory} is in use by {_holder_text(path)}; wait for it to "
                             "finish or choose another output folder")


def _acquire_flock(directory: Path, path: Path, command: str) -> int:
    assert fcntl is not None
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _busy(directory, path) from None
        except OSError:              # a file system without flock (some network mounts)
            os.close(fd)
            return _acquire_excl(directory, path, command)
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the holder removed the file between our open and lock: retry
            os.close(fd)
            continue
        try:
            os.ftruncate(fd, 0)
            os.write(fd, _lock_info(command))
        except BaseException:        # a Ctrl-C here: release (output_lock removes the file)
            os.close(fd)
            raise
        return fd


def _acquire_excl(directory: Path, path: Path, command: str) -> int:
    """An ``O_EXCL`` lock file; one whose holder pid is dead (or unreadable) is stale."""
    for _ in range(3):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            try:
                pid = int(json.loads(path.read_text()).get("pid", 0))
            except (OSError, ValueError, TypeError):
                pid = 0
            with contextlib.suppress(OSError):
                if not pid and time.time() - path.stat().st_mtime < 5.0:
                    raise _busy(directory, path) from None   # being written just now
            if pid and pid_alive(pid):
                raise _busy(directory, path) from None
            with contextlib.suppress(FileNotFoundError):
                path.unlink()        # stale: its holder is dead
            continue
        os.write(fd, _lock_info(command))
        return fd
    raise _busy(directory, path)


@contextlib.contextmanager
def output_lock(directory: str | os.PathLike[str], command: str) -> Iterator[Path]:
    """Hold an exclusive lock on an output folder while the ``with`` block runs.

    The folder is created if needed (and removed again at the end if it is still empty).
    The lock is re-entrant within a process: nested ``output_lock`` calls on the same
    folder share the outer lock.  On leaving, the lock file is removed.

    Parameters
    ----------
    directory : str or os.PathLike
        The output folder.
    command : str
        What holds the lock (``"sweep"``, ``"simulate"``, ...), named in the message
        another command gets.

    Yields
    ------
    pathlib.Path
        The folder (absolute).

    Raises
    ------
    OutputLockedError
        Another live process holds the lock; the message names it (pid, command, start
        time) and the fix.
    """
    folder = Path(directory).absolute()
    with _HELD_GUARD:
        nested = folder in _HELD
        if nested:
            _HELD[folder] += 1
    if nested:
        try:
            yield folder
        finally:
            with _HELD_GUARD:
                _HELD[folder] -= 1
        return
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = -1
    try:
        try:
            fd = (_acquire_flock if fcntl is not None else _acquire_excl)(folder, path,
                                                                         command)
        except OutputLockedError:
            raise
        except BaseException:     # a Ctrl-C while acquiring: leave no lock file behind
            _remove_if_free(path)
            raise
        with _HELD_GUARD:
            _HELD[folder] = 1
        yield folder
    finally:
        if fd >= 0:
            with _HELD_GUARD:
                _HELD.pop(folder, None)
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
            os.close(fd)
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()   # only succeeds while empty


def _remove_if_free(path: Path) -> None:
    """Remove a lock file that no process holds (an acquisition cut short by a signal
    left it); one held by another process, or an ``O_EXCL`` one, stays."""
    if fcntl is None:
        return
    try:
        fd = os.open(path, os.O_RDWR | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------- leftovers
def _owner_pid(name: str) -> int | None:
    m = _STAGING.match(name) or _TMP.match(name)
    if m is None:
        return None
    return int(next(g for g in m.groups() if g is not None))


def clean_leftovers(directory: str | os.PathLike[str], prefix: str = ".") -> list[Path]:
    """Remove staging folders and temporary files of dead processes in `directory`.

    Only names that hydroqft writes and that carry the owner's pid are touched
    (``.staging-<pid>``, ``.replaced-<pid>``, ``.<name>.staging-<pid>-*``,
    ``.<name>.<pid>-*.tmp``), and only when that pid no longer runs.

    Parameters
    ----------
    directory : str or os.PathLike
        Folder to clean (absent: nothing to do).
    prefix : str, default "."
        Only names starting with `prefix` are considered.

    Returns
    -------
    list of pathlib.Path
        What was removed.
    """
    folder = Path(directory)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    for entry in folder.iterdir():
        if not entry.name.startswith(prefix):
            continue
        pid = _owner_pid(entry.name)
        if pid is None or pid == os.getpid() or pid_alive(pid):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                entry.unlink()
        removed.append(entry)
    return removed


# ---------------------------------------------------------------------- staging
@contextlib.contextmanager
def staged_run(out_dir: str | os.PathLike[str], owned: Iterable[str] = (),
               last: str | None = None) -> Iterator[Path]:
    """Write a whole run into ``out_dir/.staging-<pid>`` and publish it at the end.

    On normal exit every top-level entry of the staging folder replaces the entry of the
    same name in `out_dir`, and the entries named in `owned` that this run did not write
    are removed (they belong to the previous run).  Old entries are first moved aside
    (`last`, e.g. the report, first of all), new ones moved in (`last` at the very end),
    so that an old report never sits next to new results.  If the block raises (or the
    process is interrupted), the staging folder is removed and `out_dir` keeps the
    previous run untouched; after a kill, :func:`clean_leftovers` removes it.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The output folder (created if needed).
    owned : iterable of str
        Top-level names a run of this kind writes.
    last : str, optional
        The entry published last and withdrawn first (the run's index, e.g.
        ``report.html``).

    Yields
    ------
    pathlib.Path
        The staging folder to write the run into.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    staging = out / f".staging-{os.getpid()}"
    trash = out / f".replaced-{os.getpid()}"
    for leftover in (staging, trash):
        shutil.rmtree(leftover, ignore_errors=True)
    staging.mkdir()
    try:
        yield staging
        check_interrupt()       # a Ctrl-C that some code swallowed: do not publish
        new = sorted(p.name for p in staging.iterdir())
        old = [n for n in {*new, *owned} if (out / n).exists() or (out / n).is_symlink()]
        old.sort(key=lambda n: (n != last, n))            # withdraw the index first
        new.sort(key=lambda n: (n == last, n))            # publish it last
        trash.mkdir()
        for name in old:
            os.replace(out / name, trash / name)
        for name in new:
            os.replace(staging / name, out / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        shutil.rmtree(trash, ignore_errors=True)


# ------------------------------------------------------------------ content hash
def canonical(obj: Any) -> Any:
    """A JSON-ready, canonical copy of a configuration object.

    Dataclasses become ``{"__type__": name, field: value, ...}`` (fields named
    ``source``, a file's path, are left out: moving a file does not change what it
    says), numpy arrays lists, floats their exact hexadecimal form, mappings sorted by
    key.

    Parameters
    ----------
    obj : object
        Dataclasses, mappings, sequences, numpy values, str, int, float, bool, None.

    Returns
    -------
    object
        Plain JSON values.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"__type__": type(obj).__name__}
        for f in dataclasses.fields(obj):
            if f.name != "source":
                out[f.name] = canonical(getattr(obj, f.name))
        return out
    from hydroqft.lti import TransferFunction

    if isinstance(obj, TransferFunction):      # a control.TransferFunction, not a dataclass
        return {"__type__": "TransferFunction", "num": canonical(obj.num_coeffs),
                "den": canonical(obj.den_coeffs)}
    if isinstance(obj, np.ndarray):
        return [canonical(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        return canonical(obj.item())
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float):
        return obj.hex() if math.isfinite(obj) else repr(obj)
    if isinstance(obj, Mapping):
        return {str(k): canonical(obj[k]) for k in sorted(obj, key=str)}
    if isinstance(obj, list | tuple):
        return [canonical(v) for v in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot hash a {type(obj).__name__}")


def content_sha256(obj: Any) -> str:
    """SHA-256 (hex) of the canonical JSON (:func:`canonical`) of `obj`.

    Parameters
    ----------
    obj : object
        See :func:`canonical`.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    text = json.dumps(canonical(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
