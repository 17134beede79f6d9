"""One engine for maps of independent cases (the robustness maps, the gait map).

A sweep runs ``task(case, shared, timeout)`` for every case (a dict of the key columns) on a
scheduler and writes one CSV row per case:

* ``"processes"`` (default): a local process pool of ``workers`` processes;
* ``"local"``: a ``dask.distributed`` LocalCluster of ``workers`` single-threaded worker
  processes;
* an address (``tcp://host:8786``): an existing Dask cluster.

``shared`` (for example the FMU files as bytes, :func:`fmu_bundle`) goes to each worker once,
not with each case: as the pool's initializer argument, or scattered to every Dask worker.
Tasks are module-level functions, so that workers import them instead of receiving live
objects.

Every finished row is appended to the CSV at once, so Ctrl-C (or a crash) loses no finished
case; a second run over the same CSV computes only the cases it lacks (resume), and those
that timed out or failed. Rows of other cases already in the file (another grid over the
same folder) are kept. The settings that decide a case's result beside its keys (the gait,
...) are written beside the CSV (``<name>.settings.json``); a CSV of other settings is
refused. When the sweep ends, or is interrupted, the CSV is rewritten in the order of the
cases, with each value written as ``repr`` of its Python value, so the same sweep gives the
same file on any scheduler and in any order of completion.

Timeouts: a task receives ``timeout`` (s) and is expected to stop by itself (the robustness
task passes a deadline to the master, which checks it about 200 times per run); the engine
also gives up on a case it has waited for more than ``2 timeout + grace`` seconds, writes it
with outcome ``timeout`` and replaces the pool (whose stuck process is terminated). On Dask only the task's own
deadline applies (a worker cannot stop a running task). A task that raises gives the row
outcome ``error: <exception>`` and the sweep goes on; a worker that dies is handled as in
:func:`_run_processes`.
"""
from __future__ import annotations

import concurrent.futures as cf
from concurrent.futures.process import BrokenProcessPool
import csv
import hashlib
import io
import json
import numbers
import os
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from .outputs import atomic_file

SCHEDULERS = ("processes", "local")   # or a Dask scheduler address
GRACE = 30.0                           # s beyond 2 timeout before a case is given up on
TIMEOUT_OUTCOME = "timeout"
ERROR_PREFIX = "error: "


@dataclass(frozen=True)
class Sweep:
    """What a sweep computes: ``task(case, shared, timeout) -> dict`` of the ``fields``
    columns for a case named by the ``keys`` columns."""

    task: Callable[[dict, Any, float], dict]
    keys: tuple[str, ...]
    fields: tuple[str, ...]
    outcome_field: str = "outcome"     # where a case given up on says TIMEOUT_OUTCOME

    @property
    def columns(self) -> tuple[str, ...]:
        return (*self.keys, *self.fields)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep; ``rows`` are the finished ones (also in the CSV)."""

    def __init__(self, rows: list[dict]):
        super().__init__(f"sweep interrupted after {len(rows)} cases")
        self.rows = rows


def check_scheduler(text: str) -> str:
    """``text`` if it names a scheduler: one of SCHEDULERS or a Dask address."""
    if text in SCHEDULERS or "://" in text:
        return text
    raise ValueError(f"scheduler must be one of {list(SCHEDULERS)} or a Dask scheduler "
                     f"address such as tcp://host:8786, got {text!r}")


def _cell(value) -> str:
    """A value as the CSV holds it: numbers as their plain Python repr (numpy's too)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    return repr(float(value))


def _key(sweep: Sweep, row: dict) -> tuple:
    return tuple(_cell(row[k]) for k in sweep.keys)


def read_rows(path: Path, sweep: Sweep) -> dict[tuple, dict]:
    """The finished rows of an earlier (possibly interrupted) run of ``sweep`` into
    ``path``, by key: a row cut short by an interruption, a ``timeout`` and an ``error``
    row are left to be computed again. A file with other columns is refused."""
    if not path.exists():
        return {}
    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        if tuple(reader.fieldnames or ()) != sweep.columns:
            raise ValueError(f"{path} holds columns {reader.fieldnames}, not those of this "
                             f"sweep {list(sweep.columns)}: choose another output folder")
        return {tuple(row[k] for k in sweep.keys): row for row in reader
                if None not in row.values() and not _unfinished(row[sweep.outcome_field])}


def _unfinished(outcome: str) -> bool:
    return outcome == TIMEOUT_OUTCOME or outcome.startswith(ERROR_PREFIX)


def settings_path(csv_path: Path) -> Path:
    return csv_path.with_name(csv_path.stem + ".settings.json")


def _check_settings(csv_path: Path, settings: dict) -> None:
    """Refuse to add to a CSV written with other settings (a resumed sweep must be the same
    sweep); record them beside a new one."""
    path = settings_path(csv_path)
    text = json.dumps(settings, sort_keys=True)
    if csv_path.exists() and path.exists() and path.read_text() != text:
        raise ValueError(f"{csv_path} holds a sweep with the settings {path.read_text()}, not "
                         f"{text}: choose another output folder")
    if not path.exists() or path.read_text() != text:
        with atomic_file(path) as stream:
            stream.write(text)


def _write_ordered(path: Path, sweep: Sweep, cases: Sequence[dict], done: dict) -> None:
    """Every row, those of ``cases`` first in their order, then earlier rows of other cases
    (another grid over the same folder) in the order they were found."""
    keys = [_key(sweep, case) for case in cases]
    order = keys + [key for key in done if key not in set(keys)]
    with atomic_file(path, newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(sweep.columns)
        for key in order:
            row = done.get(key)
            if row is not None:
                writer.writerow([row[c] for c in sweep.columns])


def run_sweep(sweep: Sweep, cases: Sequence[dict], csv_path, shared: Any = None,
              scheduler: str = "processes", workers: int | None = None,
              timeout: float = 60.0, progress: bool = False, grace: float = GRACE,
              settings: dict | None = None) -> list[dict]:
    """Run the cases ``csv_path`` lacks; returns every case's row (str values, as in the
    CSV) in the order of ``cases``. ``settings`` (JSON), whatever besides a case's keys
    decides its result (the gait, ...), is kept beside the CSV: a CSV of other settings is
    refused. Ctrl-C raises :class:`SweepInterrupted` after the CSV is rewritten with the
    finished rows."""
    check_scheduler(scheduler)
    csv_path = Path(csv_path)
    done = read_rows(csv_path, sweep)
    _check_settings(csv_path, settings or {})
    todo = [case for case in cases if _key(sweep, case) not in done]
    _write_ordered(csv_path, sweep, cases, done)
    bar = _bar(len(cases), len(cases) - len(todo), progress)
    try:
        with open(csv_path, "a", newline="") as stream:
            writer = csv.writer(stream)

            def finished(case: dict, result: dict) -> None:
                row = {**{k: _cell(case[k]) for k in sweep.keys},
                       **{f: _cell(result.get(f, "")) for f in sweep.fields}}
                done[_key(sweep, case)] = row       # first: the rewrite keeps it
                writer.writerow([row[c] for c in sweep.columns])
                stream.flush()
                if bar is not None:
                    bar.update(1)

            runner = _run_processes if scheduler == "processes" else _run_dask
            runner(sweep, todo, shared, scheduler, workers, timeout, grace, finished)
    except KeyboardInterrupt:
        try:
            _write_ordered(csv_path, sweep, cases, done)
        except KeyboardInterrupt:    # a second Ctrl-C: the appended file stands as it is
            pass
        raise SweepInterrupted([done[_key(sweep, c)] for c in cases
                                if _key(sweep, c) in done]) from None
    except BaseException:
        _write_ordered(csv_path, sweep, cases, done)
        raise
    finally:
        if bar is not None:
            bar.close()
    _write_ordered(csv_path, sweep, cases, done)
    return [done[_key(sweep, case)] for case in cases]


def _bar(total: int, initial: int, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="case", desc="sweep", leave=False)


def _given_up(sweep: Sweep) -> dict:
    return {sweep.outcome_field: TIMEOUT_OUTCOME}


# --- the process pool ------------------------------------------------------------------------
_SHARED: Any = None


def _set_shared(shared) -> None:
    global _SHARED
    _SHARED = shared


def _call_with_shared(task, case, timeout):
    return task(case, _SHARED, timeout)


def _run_processes(sweep, todo, shared, scheduler, workers, timeout, grace, finished) -> None:
    """The pool, at most one case per worker so that each case's start is known.

    A case past 2 timeout + grace is written as ``timeout``; the cases running beside it are
    queued again and a new pool goes on. A worker that dies (a crash in native code, the OOM
    killer) breaks the whole pool: the cases that were running are run again one at a time,
    and the one that breaks a pool on its own is written as ``error: worker died``."""
    workers = workers or os.cpu_count() or 1
    limit = 2.0 * timeout + grace
    queue, suspects = list(todo), []
    while queue or suspects:
        pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=_set_shared,
                                      initargs=(shared,))
        running: dict[cf.Future, tuple[dict, float, bool]] = {}
        healthy = False

        def submit(case, alone):
            future = pool.submit(_call_with_shared, sweep.task, case, timeout)
            running[future] = (case, time.monotonic(), alone)

        try:
            while queue or suspects or running:
                if suspects:
                    if not running:
                        submit(suspects.pop(0), alone=True)
                else:
                    while queue and len(running) < workers:
                        submit(queue.pop(0), alone=False)
                ready, _ = cf.wait(running, timeout=1.0, return_when=cf.FIRST_COMPLETED)
                broken = any(isinstance(f.exception(), BrokenProcessPool) for f in ready)
                for future in ready:
                    if not isinstance(future.exception(), BrokenProcessPool):
                        finished(running.pop(future)[0], _result(sweep, future))
                now = time.monotonic()
                late = [f for f, (_, start, _) in running.items() if now - start > limit]
                if broken or late:
                    for future in late:
                        finished(running.pop(future)[0], _given_up(sweep))
                    for case, _, alone in running.values():
                        if broken and alone:
                            finished(case, {sweep.outcome_field: ERROR_PREFIX + "worker died"})
                        elif broken:
                            suspects.append(case)
                        else:
                            queue.insert(0, case)
                    running.clear()
                    break
            else:
                healthy = True
        finally:
            if not healthy:
                for process in list((getattr(pool, "_processes", None) or {}).values()):
                    process.terminate()
            pool.shutdown(wait=healthy, cancel_futures=True)


# --- Dask ------------------------------------------------------------------------------------
def _run_dask(sweep, todo, shared, scheduler, workers, timeout, grace, finished) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError("the Dask schedulers need dask.distributed: pip install "
                         "'vskwalk[dask]'") from None
    cluster = client = None
    futures = {}
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        # (in a list: a dict would be scattered as one datum per key)
        on_workers = client.scatter([shared], broadcast=True)[0]
        futures = {client.submit(sweep.task, case, on_workers, timeout, pure=False): case
                   for case in todo}
        for future in as_completed(futures):
            finished(futures.pop(future), _result(sweep, future))
    except KeyboardInterrupt:
        if client is not None:
            client.cancel(list(futures))
        raise
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _result(sweep: Sweep, future) -> dict:
    """The task's row, or an outcome naming the exception it raised (a sweep goes on)."""
    try:
        return future.result()
    except Exception as error:      # a failing case is a row, not the end of the sweep
        return {sweep.outcome_field: f"{ERROR_PREFIX}{type(error).__name__}: {error}"}


# --- FMU files as data -------------------------------------------------------------------------
def fmu_bundle(fmu_dir) -> dict[str, bytes]:
    """The FMU files of ``fmu_dir`` as {file name: bytes}: what a sweep ships to workers."""
    return {path.name: path.read_bytes() for path in sorted(Path(fmu_dir).glob("*.fmu"))}


def fmu_bundle_or_dir(fmu_dir, scheduler: str) -> dict:
    """How a sweep's task finds the FMUs (its ``shared`` entries): the folder's path on the
    local process pool, the files as bytes (:func:`fmu_bundle`) for Dask workers, which may
    run on other machines."""
    if scheduler == "processes":
        return {"fmu_dir": str(fmu_dir)}
    return {"fmus": fmu_bundle(fmu_dir)}


def fmu_folder(shared: dict) -> Path:
    """The FMU folder of a task's ``shared`` (:func:`fmu_bundle_or_dir`)."""
    if "fmus" in shared:
        return materialise(shared["fmus"])
    return Path(shared["fmu_dir"])


def materialise(bundle: dict[str, bytes]) -> Path:
    """A folder holding the bundle's FMU files, written once per machine under the cache
    (named by the bundle's digest); the same folder on every later call."""
    from plant.cache import cache_root
    digest = hashlib.sha256()
    for name, payload in sorted(bundle.items()):
        digest.update(name.encode())
        digest.update(hashlib.sha256(payload).digest())
    folder = cache_root() / "sweep-fmus" / digest.hexdigest()[:20]
    if not (folder / ".complete").exists():
        folder.mkdir(parents=True, exist_ok=True)
        for name, payload in bundle.items():
            zipfile.ZipFile(io.BytesIO(payload)).testzip()       # a whole FMU, or an error
            with atomic_file(folder / name, "wb") as stream:
                stream.write(payload)
        (folder / ".complete").touch()
    return folder
