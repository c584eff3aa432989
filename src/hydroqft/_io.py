"""Atomic file output and the JSON sanitizer.

Every file hydroqft writes goes through these helpers, so that an interrupted
or failing command never leaves a half-written file behind: data is written to
a temporary file in the destination directory, flushed to disk and then moved
over the target with :func:`os.replace`, which is atomic on POSIX and Windows.
:func:`staged_directory` extends this to a whole set of output files.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Collection, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "atomic_write_bytes",
    "atomic_write_csv",
    "atomic_write_group",
    "atomic_write_json",
    "atomic_write_text",
    "json_ready",
    "json_text",
    "staged_directory",
]

StrPath = str | os.PathLike[str]


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Read once at import (single-threaded then): os.umask can only be read by setting it.
_NEW_FILE_MODE = 0o666 & ~_read_umask()


def _fsync_dir(directory: Path) -> None:
    """Flush a directory entry to disk (POSIX only; a no-op where unsupported)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write_bytes(path: StrPath, data: bytes) -> None:
    """Write `data` to `path` atomically.

    The bytes go to a hidden temporary file in the same directory, which is
    fsynced and then moved over `path` with :func:`os.replace`.  Parent
    directories are created as needed.  If anything fails, the temporary file
    is removed, `path` keeps its previous content (or stays absent) and the
    exception propagates.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    data : bytes
        Content to write.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        mode = target.stat().st_mode & 0o7777
    except FileNotFoundError:
        mode = _NEW_FILE_MODE
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.{os.getpid()}-",
                                    suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp_name, mode)
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise
    _fsync_dir(target.parent)


def atomic_write_text(path: StrPath, text: str, encoding: str = "utf-8") -> None:
    """Write `text` to `path` atomically (see :func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    text : str
        Content; newlines are written as given (no platform translation).
    encoding : str, default "utf-8"
        Text encoding.
    """
    atomic_write_bytes(path, text.encode(encoding))


def atomic_write_group(files: Mapping[StrPath, bytes]) -> None:
    """Write several files as one: every file gets its new content, or (when anything
    fails) every file keeps its previous one.

    Each content goes to a hidden temporary file beside its target and is fsynced; only
    then are the targets replaced, one :func:`os.replace` after another.  When a replace
    fails, the files already replaced get their previous content back (from hard-link
    backups taken before the first replace; a file that did not exist is removed) and
    the exception propagates.  A crash of the machine *between* two replaces can still
    leave the group mixed; no other failure does.

    Parameters
    ----------
    files : mapping of path to bytes
        Destination -> content.
    """
    targets = [Path(t) for t in files]
    temps: list[str] = []
    backups: dict[Path, Path | None] = {}
    done: list[Path] = []
    try:
        for target, data in zip(targets, files.values(), strict=True):
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent,
                                       prefix=f".{target.name}.{os.getpid()}-", suffix=".tmp")
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            try:
                mode = target.stat().st_mode & 0o7777
            except FileNotFoundError:
                mode = _NEW_FILE_MODE
            os.chmod(tmp, mode)
        for target in targets:
            backup = None
            if target.exists():
                backup = target.with_name(f".{target.name}.{os.getpid()}-backup.tmp")
                with contextlib.suppress(FileNotFoundError):
                    backup.unlink()
                os.link(target, backup)
            backups[target] = backup
        for target, tmp in zip(targets, temps, strict=True):
            os.replace(tmp, target)
            done.append(target)
    except BaseException:
        for target in done:
            with contextlib.suppress(OSError):
                b = backups.get(target)
                if b is None:
                    target.unlink()
                else:
                    os.replace(b, target)
        for tmp in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    finally:
        for b in backups.values():
            if b is not None:
                with contextlib.suppress(OSError):
                    b.unlink()
    for d in {t.parent for t in targets}:
        _fsync_dir(d)


def json_text(obj: Any, *, indent: int = 2, sort_keys: bool = False) -> str:
    """The strict JSON text :func:`atomic_write_json` writes (with its final newline)."""
    return json.dumps(json_ready(obj), indent=indent, sort_keys=sort_keys,
                      allow_nan=False) + "\n"


def json_ready(obj: Any, *, drop_keys: Collection[str] = ()) -> Any:
    """A strict-JSON copy of ``obj``: the one sanitizer every JSON output goes through.

    Parameters
    ----------
    obj : object
        Nested dicts, lists and tuples of numbers, strings, numpy scalars and
        arrays, paths and dataclass instances.
    drop_keys : collection of str, optional
        Mapping keys left out at every level (e.g. wall-clock timings).

    Returns
    -------
    object
        Dicts with ``str`` keys, lists (from tuples and arrays), numpy scalars
        as Python numbers, complex numbers as ``[real, imag]``, paths as
        strings, dataclasses as dicts and NaN/inf as ``None``; anything else
        (str, int, bool, None, or an object :func:`json.dumps` rejects) as it is.

    Examples
    --------
    >>> json_ready({"a": np.float64("nan"), 2: (np.arange(2), 1j), "t": 3}, drop_keys={"t"})
    {'a': None, '2': [[0, 1], [0.0, 1.0]]}
    """
    def clean(x: Any) -> Any:
        if isinstance(x, dict):
            return {k if isinstance(k, str) else str(k): clean(v)
                    for k, v in x.items() if k not in drop_keys}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        if isinstance(x, np.ndarray):
            return clean(x.tolist())
        if isinstance(x, complex | np.complexfloating):
            return [clean(float(x.real)), clean(float(x.imag))]
        if isinstance(x, os.PathLike):
            return os.fspath(x)
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            return clean(dataclasses.asdict(x))
        if not isinstance(x, str) and hasattr(x, "item"):
            x = x.item()
        if isinstance(x, float):
            return float(x) if math.isfinite(x) else None
        return x

    return clean(obj)


def atomic_write_json(path: StrPath, obj: Any, *, indent: int = 2, sort_keys: bool = False) -> None:
    """Serialise `obj` as JSON and write it to `path` atomically.

    ``obj`` goes through :func:`json_ready` (numpy values, paths, dataclasses
    and complex numbers to plain JSON values; NaN and infinities become
    ``null``) so that the output is strict JSON.  The document is fully
    serialised before anything is written, so an unserialisable object raises
    :class:`TypeError` and leaves `path` untouched.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    obj : object
        JSON-serialisable data (after the conversions above).
    indent : int, default 2
        Indentation of the output.
    sort_keys : bool, default False
        Sort mapping keys.
    """
    atomic_write_text(path, json_text(obj, indent=indent, sort_keys=sort_keys))


def atomic_write_csv(
    path: StrPath, dataframe: pd.DataFrame, *, index: bool = False, **to_csv_kwargs: Any
) -> None:
    """Write a pandas DataFrame to `path` as CSV, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    dataframe : pandas.DataFrame
        Table to write.
    index : bool, default False
        Write the row index as the first column.
    **to_csv_kwargs
        Further keyword arguments for :meth:`pandas.DataFrame.to_csv`.
    """
    buffer = io.StringIO()
    to_csv_kwargs.setdefault("lineterminator", "\n")
    dataframe.to_csv(buffer, index=index, **to_csv_kwargs)
    atomic_write_text(path, buffer.getvalue())


def _missing_ancestors(directory: Path) -> list[Path]:
    """Return `directory` and those of its parents that do not exist yet, outermost first."""
    missing = []
    while not directory.exists() and directory != directory.parent:
        missing.append(directory)
        directory = directory.parent
    return missing[::-1]


def _commit(staging: Path, final: Path) -> None:
    """Move every file under `staging` into `final`, keeping relative paths."""
    moves: list[tuple[Path, Path]] = []
    for root, dirs, files in os.walk(staging):
        rel = Path(root).relative_to(staging)
        for name in dirs:
            if (final / rel / name).exists() and not (final / rel / name).is_dir():
                raise FileExistsError(f"cannot replace file {final / rel / name} by a directory")
        for name in files:
            if (final / rel / name).is_dir():
                raise IsADirectoryError(f"cannot replace directory {final / rel / name} by a file")
            moves.append((Path(root, name), final / rel / name))
    final.mkdir(parents=True, exist_ok=True)
    for src, dst in moves:
        with contextlib.suppress(OSError), open(src, "rb") as fh:
            os.fsync(fh.fileno())
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)
    for directory in {dst.parent for _, dst in moves} | {final}:
        _fsync_dir(directory)


@contextlib.contextmanager
def staged_directory(final_dir: StrPath) -> Iterator[Path]:
    """Stage output files in a temporary directory and publish them on success.

    Yields a fresh hidden directory next to `final_dir` (same parent, hence
    same filesystem).  When the ``with`` block finishes normally, every file
    written there (subdirectories included) is moved into `final_dir` with
    :func:`os.replace`, creating `final_dir` if needed and overwriting files of
    the same name; other files already in `final_dir` are kept.  If the block
    raises, the staging directory is deleted, `final_dir` is left untouched
    (and not created if it did not exist) and the exception propagates.

    Parameters
    ----------
    final_dir : str or os.PathLike
        Directory that receives the files.

    Yields
    ------
    pathlib.Path
        The staging directory to write into.

    Raises
    ------
    NotADirectoryError
        If `final_dir` exists and is not a directory.

    Examples
    --------
    >>> with staged_directory("results/run1") as tmp:  # doctest: +SKIP
    ...     atomic_write_json(tmp / "summary.json", {"ok": True})
    """
    final = Path(final_dir).absolute()
    if final.exists() and not final.is_dir():
        raise NotADirectoryError(f"output path {final} exists and is not a directory")
    created_parents = _missing_ancestors(final.parent)
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=final.parent,
                                prefix=f".{final.name}.staging-{os.getpid()}-"))
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for directory in reversed(created_parents):
            with contextlib.suppress(OSError):
                directory.rmdir()  # only succeeds while still empty
        raise
    try:
        _commit(staging, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
