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
case; a second run over the same CSV computes only the cases it lacks (resume). When the
sweep ends, or is interrupted, the CSV is rewritten in the order of the cases, with each
value written as ``repr`` of its Python value, so the same sweep gives the same file on any
scheduler and in any order of completion.

Timeouts: a task receives ``timeout`` (s) and is expected to stop by itself (the robustness
task passes a deadline to the master, which checks it about 200 times per run); the engine
also gives up on a case it has waited for more than ``2 timeout + grace`` seconds, writes it
with outcome ``timeout`` and replaces the pool (whose stuck process is terminated). On Dask only the task's own
deadline applies (a worker cannot stop a running task). A task that raises gives the row
outcome ``error: <exception>`` and the sweep goes on.
"""
from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import io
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
    """The rows of an earlier (possibly interrupted) run of ``sweep`` into ``path``, by key;
    a file with other columns is refused."""
    if not path.exists():
        return {}
    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        if tuple(reader.fieldnames or ()) != sweep.columns:
            raise ValueError(f"{path} holds columns {reader.fieldnames}, not those of this "
                             f"sweep {list(sweep.columns)}: choose another output folder")
        return {tuple(row[k] for k in sweep.keys): row for row in reader}


def _write_ordered(path: Path, sweep: Sweep, cases: Sequence[dict], done: dict) -> None:
    with atomic_file(path, newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(sweep.columns)
        for case in cases:
            row = done.get(_key(sweep, case))
            if row is not None:
                writer.writerow([row[c] for c in sweep.columns])


def run_sweep(sweep: Sweep, cases: Sequence[dict], csv_path, shared: Any = None,
              scheduler: str = "processes", workers: int | None = None,
              timeout: float = 60.0, progress: bool = False,
              grace: float = GRACE) -> list[dict]:
    """Run the cases ``csv_path`` lacks; returns every case's row (str values, as in the
    CSV) in the order of ``cases``. Ctrl-C raises :class:`SweepInterrupted` after the CSV
    is rewritten with the finished rows."""
    check_scheduler(scheduler)
    csv_path = Path(csv_path)
    done = {key: row for key, row in read_rows(csv_path, sweep).items()}
    wanted = {_key(sweep, case) for case in cases}
    done = {key: row for key, row in done.items() if key in wanted}
    todo = [case for case in cases if _key(sweep, case) not in done]
    _write_ordered(csv_path, sweep, cases, done)
    bar = _bar(len(cases), len(cases) - len(todo), progress)
    try:
        with open(csv_path, "a", newline="") as stream:
            writer = csv.writer(stream)

            def finished(case: dict, result: dict) -> None:
                row = {**{k: _cell(case[k]) for k in sweep.keys},
                       **{f: _cell(result.get(f, "")) for f in sweep.fields}}
                writer.writerow([row[c] for c in sweep.columns])
                stream.flush()
                done[_key(sweep, case)] = row
                if bar is not None:
                    bar.update(1)

            runner = _run_processes if scheduler == "processes" else _run_dask
            runner(sweep, todo, shared, scheduler, workers, timeout, grace, finished)
    except KeyboardInterrupt:
        _write_ordered(csv_path, sweep, cases, done)
        raise SweepInterrupted([done[_key(sweep, c)] for c in cases
                                if _key(sweep, c) in done]) from None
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
    workers = workers or os.cpu_count() or 1
    limit = 2.0 * timeout + grace
    queue = list(todo)
    while queue:
        pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=_set_shared,
                                      initargs=(shared,))
        running: dict[cf.Future, tuple[dict, float]] = {}
        stuck = False
        try:
            while queue or running:
                while queue and len(running) < workers:   # at most one case per worker
                    case = queue.pop(0)
                    running[pool.submit(_call_with_shared, sweep.task, case, timeout)] = (
                        case, time.monotonic())
                ready, _ = cf.wait(running, timeout=1.0, return_when=cf.FIRST_COMPLETED)
                for future in ready:
                    case, _ = running.pop(future)
                    finished(case, _result(sweep, future))
                now = time.monotonic()
                late = [f for f, (_, start) in running.items() if now - start > limit]
                if late:
                    for future in late:
                        finished(running.pop(future)[0], _given_up(sweep))
                    queue = [case for case, _ in running.values()] + queue
                    running.clear()
                    stuck = True
                    break
        finally:
            if stuck or queue or running:
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
            pool.shutdown(wait=not (stuck or queue or running), cancel_futures=True)


# --- Dask ------------------------------------------------------------------------------------
def _run_dask(sweep, todo, shared, scheduler, workers, timeout, grace, finished) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError("the Dask schedulers need dask.distributed: pip install "
                         "'vskwalk[dask]'") from None
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                               threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    futures = {}
    try:
        # (in a list: a dict would be scattered as one datum per key)
        on_workers = client.scatter([shared], broadcast=True)[0]
        futures = {client.submit(sweep.task, case, on_workers, timeout, pure=False): case
                   for case in todo}
        for future in as_completed(futures):
            finished(futures.pop(future), _result(sweep, future))
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _result(sweep: Sweep, future) -> dict:
    """The task's row, or an outcome naming the exception it raised (a sweep goes on)."""
    try:
        return future.result()
    except Exception as error:      # a failing case is a row, not the end of the sweep
        return {sweep.outcome_field: f"error: {type(error).__name__}: {error}"}


# --- FMU files as data -------------------------------------------------------------------------
def fmu_bundle(fmu_dir) -> dict[str, bytes]:
    """The FMU files of ``fmu_dir`` as {file name: bytes}: what a sweep ships to workers."""
    return {path.name: path.read_bytes() for path in sorted(Path(fmu_dir).glob("*.fmu"))}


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
