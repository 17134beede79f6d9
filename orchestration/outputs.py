"""Where runs write: output paths checked before a run, one writer per output folder, files
replaced atomically, strict JSON.

A run's output folder is checked before anything is simulated (it must be a folder or
creatable), locked while the run writes into it (a second run into the same folder is
refused; the lock is an ``flock``, released by the kernel if the process dies), and every
file in it is written to a temporary file beside it and renamed, so a reader or an
interrupted run never sees half a file. JSON is strict: NaN and infinities become
``null``.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import sys
import tempfile
from pathlib import Path

from plant.component import ParameterError

LOCK_NAME = ".vskwalk.lock"
_UMASK = os.umask(0)
os.umask(_UMASK)


class OutputError(ParameterError):
    """An output path that cannot be written, or that another run is writing."""


def check_output_dir(flag: str, path) -> Path:
    """``path`` if it is a folder or can be created as one (nothing is created)."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise OutputError(f"{flag} {path}: is a link to nothing")
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {path}: exists and is not a folder")
    _check_creatable(flag, path)
    return path


def check_output_file(flag: str, path) -> Path:
    """``path`` if a file can be written there (it may exist; it must not be a folder)."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a folder, not a file")
    _check_creatable(flag, path.parent if str(path.parent) else Path("."))
    return path


def _check_creatable(flag: str, folder: Path) -> None:
    ancestor = folder
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{flag} {folder}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {folder}: {ancestor} is not writable")


@contextlib.contextmanager
def output_lock(flag: str, folder):
    """Create ``folder`` and hold its lock while the block runs; OutputError if it cannot be
    created or another run holds it. The lock file is removed when the block ends."""
    folder = Path(folder)
    lock = folder / LOCK_NAME
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(lock, "a+")
    except OSError as error:
        raise OutputError(f"{flag} {folder}: cannot be created or written "
                          f"({error.strerror or error})") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            owner = handle.read().strip() or "another process"
            raise OutputError(f"{flag} {folder}: another run (pid {owner}) is writing "
                              f"into this folder; choose another --output") from None
        try:
            replaced = os.stat(lock).st_ino != os.fstat(handle.fileno()).st_ino
        except FileNotFoundError:
            replaced = True
        if replaced:      # the run before removed it between our open and our lock
            raise OutputError(f"{flag} {folder}: another run was finishing in this folder; "
                              f"run again") from None
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        try:
            yield folder
        finally:
            with contextlib.suppress(OSError):
                lock.unlink()     # still held: a run waiting on it fails and starts afresh
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextlib.contextmanager
def atomic_file(path, mode: str = "w", **open_kwargs):
    """A file object writing to a temporary file beside ``path``, renamed to ``path`` when
    the block ends without an exception (and removed if it does not)."""
    path = Path(path)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.fchmod(handle, 0o666 & ~_UMASK)    # as open() would create it (mkstemp: 0600)
    try:
        with os.fdopen(handle, mode, **open_kwargs) as stream:
            yield stream
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_file(path) as stream:
        stream.write(text)
    return Path(path)


def strict(value):
    """``value`` with every non-finite float (also numpy's) replaced by None, containers
    copied, numpy scalars and arrays made plain Python: what strict JSON can hold."""
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if hasattr(value, "tolist"):          # numpy scalars and arrays
        return strict(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_text(value, indent: int | None = 1) -> str:
    """Strict JSON of ``value`` (NaN and infinities as null)."""
    return json.dumps(strict(value), indent=indent, allow_nan=False)


def write_json(path, value, indent: int | None = 1) -> Path:
    return write_text(path, json_text(value, indent) + "\n")


def progress_bar(label: str, stop_time: float, enabled: bool = True):
    """A tqdm bar over simulated time on stderr, or None when disabled or stderr is not a
    terminal (a log file gets no bar)."""
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=stop_time, unit="s", desc=label, leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s "
                           "simulated [{elapsed}<{remaining}]")
