"""Resumable parameter sweeps: joblib on one machine, ``dask.distributed`` beyond it.

Each finished task is appended to a JSON-lines results file as soon as it completes (one line,
flushed and fsynced), keyed by the task's ``key``; only this process writes it. A sweep that
is interrupted — killed, out of time, a crashed worker — resumes by running the same call
again: tasks whose key is already in the file are skipped, and a half-written last line is
ignored.

On one machine the tasks run through joblib (``"loky"`` processes by default, or another
registered backend). With ``scheduler`` they run on a Dask cluster: ``"local"`` starts a
``LocalCluster`` of ``n_workers`` single-threaded worker processes, an address
(``"tcp://host:8786"``) joins a running scheduler. A task whose worker dies is run again on
another one by the scheduler; its row is still written once (a key already written is never
written again). ``backend="ray"`` runs them as Ray tasks instead: on the Ray cluster at
``RAY_ADDRESS`` if that is set, else on a local Ray instance started (and stopped) here. Ray's
own tasks, not its joblib backend, which cannot hand rows back as they finish; a task whose
worker dies is run again by Ray, its row still written once. Dask and Ray come with the
``cluster`` extra (``pip install visalign_opt[cluster]``).
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from joblib import Parallel, delayed, parallel_config

from ._validate import choice, integer, output_path
from .exceptions import InputError, ParameterError

#: how long joining a scheduler may take before it is an error [s] (a scheduler that is up
#: answers in milliseconds; Dask retries a refused connection until then)
CONNECT_TIMEOUT = 5.0
#: the configuration and environment of a ``"local"`` cluster's workers (give remote ones the
#: environment): one thread per native pool, as joblib gives its process workers, and the
#: worker's own
#: bookkeeping on its event loop slowed down — the 20 ms tick, the 10 ms stack sampling and
#: the 0.1-0.5 s monitors wake the loop thread, which then takes the GIL from the task: a
#: simulated alignment ran 30-50 % slower on a worker than in a plain process (a 300-world
#: sweep 38 % slower than joblib's)
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
}
#: one thread per native pool (what joblib gives its process workers; Ray's too)
THREAD_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                     "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
                                     "NUMEXPR_NUM_THREADS")}
WORKER_ENV = {
    **THREAD_ENV,
    # the same settings for a remote `dask worker` started with this environment
    **{"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
       for key, value in WORKER_CONFIG.items()},
}


#: the ``backend`` of :func:`run_sweep` that runs the tasks on Ray (not a joblib backend)
RAY_BACKEND = "ray"


def load_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Read a results file; a truncated last line (an interrupted write) is dropped.

    Lines that are not JSON objects (corruption) are skipped like a truncated one.

    Raises:
        InputError: ``path`` is not a path, or is a folder or unreadable.
    """
    if not isinstance(path, str | os.PathLike) or not os.fspath(path):
        raise InputError(f"results_path must be a path, got {path!r}", name="results_path")
    p = Path(path)
    if not p.exists():
        return []
    try:
        text = p.read_text(errors="replace")
    except OSError as err:
        raise InputError(f"cannot read results file {p}: {err.strerror or err}",
                         name="results_path") from err
    rows = []
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            continue  # a line cut short by an interruption: that task runs again
        if isinstance(row, dict):
            rows.append(row)
    return rows


def _pyarrow() -> tuple[Any, Any]:
    """``pyarrow`` and ``pyarrow.parquet``; a :class:`ParameterError` when not installed."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise ParameterError("Parquet needs pyarrow: pip install visalign_opt[data]",
                             name="pyarrow") from None
    return pyarrow, pyarrow.parquet


def write_parquet(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write sweep rows as a Parquet table, one row per task (needs ``pyarrow``).

    Columns are the union of the rows' keys (a key a row lacks is null there); nested values
    (lists, dicts) are stored as JSON text. Read it back with :func:`read_parquet`, pandas or
    any Arrow reader.

    Raises:
        ParameterError: ``rows`` not a sequence of dicts, or ``pyarrow`` missing.
        InputError: ``path`` cannot be written, or the rows cannot form a table.
    """
    if isinstance(rows, str | bytes | dict) or not isinstance(rows, Sequence) or not all(
            isinstance(r, dict) for r in rows):
        raise ParameterError("rows must be a sequence of dicts", name="rows")
    pa, pq = _pyarrow()
    out = output_path(path, "path", suffixes=(".parquet",))
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    flat = [{k: (json.dumps(row[k], default=float) if isinstance(row.get(k), list | dict)
                 else row.get(k)) for k in columns} for row in rows]
    try:
        table = pa.Table.from_pylist(flat)
        out.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, out)
    except (pa.ArrowException, OSError) as err:
        raise InputError(f"cannot write the rows to {out}: {err}", name="path") from err
    return out


def read_parquet(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a table :func:`write_parquet` wrote (nested values stay JSON text).

    Raises:
        ParameterError: ``pyarrow`` missing.
        InputError: ``path`` missing or not a Parquet file.
    """
    pa, pq = _pyarrow()
    if not isinstance(path, str | os.PathLike) or not Path(path).is_file():
        raise InputError(f"no Parquet file at {path!r}", name="path")
    try:
        return pq.read_table(path).to_pylist()
    except (pa.ArrowException, OSError) as err:
        raise InputError(f"cannot read {path}: {err}", name="path") from err


def _drop_partial_tail(path: Path) -> None:
    """Cut a last line that an interruption left without its newline."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _append(path: Path, row: dict[str, Any]) -> None:
    try:
        with path.open("a") as fh:
            fh.write(json.dumps(row, default=float) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        raise InputError(f"results_path: cannot append to {path}: {err.strerror or err}",
                         name="results_path") from err


def run_sweep(
    task: Callable[[Any], dict[str, Any]],
    items: Sequence[Any],
    keys: Sequence[str],
    *,
    results_path: str | os.PathLike[str],
    n_jobs: int = 1,
    backend: str | None = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run ``task(item)`` for every item not yet in ``results_path``; return all results.

    Args:
        task: a picklable function returning a JSON-serialisable dict for one item.
        items: the work items (e.g. (scenario, controller) pairs).
        keys: a unique string per item, stored as ``"key"`` in each result row.
        results_path: the JSON-lines file results are appended to (created if absent).
        n_jobs: joblib workers (-1: all cores); not used with ``scheduler``.
        backend: joblib backend name; None uses joblib's default (loky processes);
            ``"ray"`` Ray (the cluster at ``RAY_ADDRESS``, or a local instance of ``n_jobs``
            CPUs).
        scheduler: None (joblib), ``"local"`` (a Dask ``LocalCluster`` on this machine) or
            the address of a running Dask scheduler (``"tcp://host:8786"``).
        n_workers: worker processes of the ``"local"`` cluster (default: one per core).
        progress: show a tqdm progress bar.

    Returns:
        All result rows for ``keys``, finished earlier or now, in the order of ``items``.

    Raises:
        ParameterError: ``task`` not callable, ``keys`` not unique strings one per item,
            ``n_jobs`` 0 or not an integer, an unknown ``backend``, ``backend`` with
            ``scheduler`` (or joblib's ``"dask"`` backend, which needs one), ``n_workers``
            without ``scheduler="local"``, Dask (or, for ``"ray"``, Ray) not installed.
        InputError: ``results_path`` cannot be written (checked before any task runs), or
            the scheduler cannot be reached.
    """
    if not callable(task):
        raise ParameterError(f"task must be callable, got {type(task).__name__}", name="task")
    for name, seq in (("items", items), ("keys", keys)):
        if isinstance(seq, str | bytes | dict) or not isinstance(seq, Sequence):
            raise ParameterError(f"{name} must be a sequence, got {type(seq).__name__}",
                                 name=name)
    if not all(isinstance(k, str) for k in keys):
        raise ParameterError("keys must be strings", name="keys")
    if len(items) != len(keys) or len(set(keys)) != len(keys):
        raise ParameterError("keys must be unique and one per item", name="keys")
    n_jobs = integer(n_jobs, "n_jobs", minimum=-1024, maximum=1024)
    if n_jobs == 0:
        raise ParameterError("n_jobs must be >= 1, or negative for all cores but |n_jobs| - 1 "
                             "(-1: all cores), not 0", name="n_jobs", value=n_jobs)
    _check_cluster(backend, scheduler, n_workers)
    if backend == RAY_BACKEND:
        _check_ray()
    elif backend is not None:
        from joblib.parallel import BACKENDS

        choice(backend, "backend", sorted({*BACKENDS, RAY_BACKEND}))
    if not isinstance(progress, bool):
        raise ParameterError(f"progress must be a bool, got {progress!r}", name="progress")
    path = output_path(results_path, "results_path")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _drop_partial_tail(path)
    except OSError as err:
        raise InputError(f"results_path: cannot write {path}: {err.strerror or err}",
                         name="results_path") from err
    done = {row["key"]: row for row in load_results(path) if isinstance(row.get("key"), str)}
    todo = [(k, it) for k, it in zip(keys, items, strict=True) if k not in done]
    if todo and scheduler is not None:
        with _dask_client(scheduler, n_workers) as client:
            _collect(_dask_results(client, task, todo), len(todo), path, done, progress)
    elif todo and backend == RAY_BACKEND:
        with _ray_session(n_jobs):
            _collect(_ray_results(task, todo), len(todo), path, done, progress)
    elif todo:
        config: dict[str, Any] = {"n_jobs": n_jobs}
        if backend is not None:
            config["backend"] = backend
        with parallel_config(**config):
            runner = Parallel(return_as="generator_unordered")
            _collect(runner(delayed(_keyed)(task, k, it) for k, it in todo), len(todo), path,
                     done, progress)
    return [done[k] for k in keys if k in done]


def _collect(results: Iterable[dict[str, Any]], total: int, path: Path,
             done: dict[str, dict[str, Any]], progress: bool) -> None:
    """Append each finished row once (a key already written is never written again)."""
    if progress:
        from tqdm.auto import tqdm

        results = tqdm(results, total=total, desc="sweep", unit="task", dynamic_ncols=True)
    for row in results:
        if row["key"] in done:
            continue
        _append(path, row)
        done[row["key"]] = row


def _check_cluster(backend: str | None, scheduler: Any, n_workers: Any) -> None:
    """Refuse inconsistent cluster options before any work starts."""
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ParameterError(f"scheduler must be 'local' or a scheduler address, got "
                                 f"{scheduler!r}", name="scheduler")
        if backend is not None:
            raise ParameterError("give either a joblib backend or a Dask scheduler, not both",
                                 name="backend")
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ParameterError("a Dask scheduler needs dask.distributed: pip install "
                                 "visalign_opt[cluster]", name="scheduler") from None
    elif backend == "dask":
        raise ParameterError("joblib's dask backend needs a Dask client: give scheduler='local' "
                             "or a scheduler address (monte_carlo.py --scheduler)",
                             name="backend")
    if n_workers is not None:
        integer(n_workers, "n_workers", minimum=1, maximum=1024)
        if scheduler != "local":
            raise ParameterError("n_workers applies to scheduler='local' only",
                                 name="n_workers")


def _check_ray() -> None:
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ParameterError("the ray backend needs Ray: pip install visalign_opt[cluster]",
                             name="backend") from None


@contextlib.contextmanager
def _ray_session(n_jobs: int) -> Iterator[None]:
    """Ray joined at ``RAY_ADDRESS``, or a local instance; closed on exit if started here.

    A local instance (``n_jobs`` CPUs if positive, else all) is started here and shut down on
    exit; a cluster that was already joined (``ray.init`` by the caller) is used as it is.
    """
    import ray

    started = not ray.is_initialized()
    if started:
        if os.environ.get("RAY_ADDRESS"):
            ray.init(address=os.environ["RAY_ADDRESS"], log_to_driver=False)
        else:  # one thread per native pool in each worker, as joblib's processes have
            ray.init(num_cpus=n_jobs if n_jobs > 0 else None, include_dashboard=False,
                     log_to_driver=False,
                     runtime_env={"env_vars": THREAD_ENV})
    try:
        yield
    finally:
        if started:
            ray.shutdown()


@contextlib.contextmanager
def _dask_client(scheduler: str, n_workers: int | None) -> Iterator[Any]:
    """A Dask client, closed on exit (with the ``LocalCluster`` it started, if any).

    ``scheduler`` ``"local"`` starts a cluster here; an address joins a running scheduler.
    """
    from distributed import Client, LocalCluster

    if scheduler == "local":
        import dask

        with dask.config.set(WORKER_CONFIG):  # the nannies pass it on to their workers
            cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=None, env=WORKER_ENV)
        with cluster, Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler!r}: {err}",
                         name="scheduler") from None
    with client:
        yield client


def _dask_results(client: Any, task: Callable[[Any], dict[str, Any]],
                  todo: list[tuple[str, Any]]) -> Iterable[dict[str, Any]]:
    """The rows of ``todo`` as the cluster finishes them (a lost worker's tasks rerun)."""
    from distributed import as_completed

    run = uuid.uuid4().hex[:12]  # this sweep's keys never meet another's on the scheduler
    futures = client.map(_keyed_single_threaded, [task] * len(todo), [k for k, _ in todo],
                         [it for _, it in todo], key=[f"sweep-{run}-{k}" for k, _ in todo],
                         pure=False)
    for future in as_completed(futures):
        yield future.result()


def _ray_results(task: Callable[[Any], dict[str, Any]],
                 todo: list[tuple[str, Any]]) -> Iterable[dict[str, Any]]:
    """The rows of ``todo`` as Ray finishes them (one CPU each; a lost worker's rerun)."""
    import ray

    remote = ray.remote(num_cpus=1, max_retries=3)(_keyed)
    pending = [remote.remote(task, key, item) for key, item in todo]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        yield ray.get(ready[0])


def _keyed(task: Callable[[Any], dict[str, Any]], key: str, item: Any) -> dict[str, Any]:
    return {"key": key, **task(item)}


def _keyed_single_threaded(task: Callable[[Any], dict[str, Any]], key: str, item: Any
                           ) -> dict[str, Any]:
    """:func:`_keyed` on a Dask worker, OpenCV's thread pool limited to one thread.

    A Dask worker process runs one task at a time here; OpenCV's pool (and, unless the
    worker's environment limits them — :data:`WORKER_ENV`, which a ``"local"`` cluster
    sets — the BLAS and OpenMP ones) would otherwise take every core of the host and fight
    the other workers. joblib's process workers get the same limits from joblib.
    """
    import cv2

    cv2.setNumThreads(1)
    return _keyed(task, key, item)
