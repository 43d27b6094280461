"""Sweeps on a Dask cluster (dask.distributed, the optional `dnpl[cluster]` extra): batches of runs as Dask tasks.

The executor behind `--scheduler ADDRESS` (a running `dask scheduler`) and `--scheduler local` (a
LocalCluster of `--jobs` worker processes on this machine), with the local pool's interface: tasks
from an `Ordered`, records back into it, so the summary, the rows and the progress bar are the same.

- What travels: each task carries the pickled `Job` (program text, imported modules' texts, GBN
  file text, run options) and its batch of (position, run index, seed); a worker links the program
  from those texts (`dnpl.lang.modules.link(..., shipped=...)`), never from a path.
- Batches: sized so that a batch runs about `TARGET_BATCH_S` on a worker (from the run times the
  workers measure), at most `MAX_BATCH` runs, and smaller near the end so that no worker idles long.
  At most `IN_FLIGHT` batches per worker are submitted at a time.
- Failures: a worker that dies loses its batch to the scheduler, which runs it elsewhere (Dask retries
  a task until it has killed `distributed.scheduler.allowed-failures` workers, 3 by default). A batch
  that still fails is split into single runs, and a run that fails alone is a record with its seed, as
  in the pool. A run that raises is a record on the worker, like in the pool.
- Ctrl-C (or SIGTERM/SIGHUP, made KeyboardInterrupt by the CLI) cancels the submitted futures.
- A cluster lost mid-sweep ends it: the client's status is looked at every `POLL_S` while no batch
  finishes, so a scheduler whose connection closes (its process killed, its machine restarted) is
  `ClusterLost` (exit 5, naming the address) within about a second; the scheduler is asked for its
  worker count every `ASK_S`, each question bounded by `SILENT_S`, so one that keeps its connection
  open but is silent (stopped, its machine cut off) is lost after at most `ASK_S` + `SILENT_S`; a
  scheduler left with no worker is lost after `WORKERS_TIMEOUT_S`. The runs done so far stay released (their summary, their rows).
- Connecting, the LocalCluster, and Dask's quiet logs: `dask_connect`.

dask is imported only here and in `dask_connect`, only when a sweep is given a scheduler.
"""

from __future__ import annotations

import contextlib
import pickle
import re
import shutil
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING, Any

from dnpl.errors import ClusterLost, DnplError, UsageError
from dnpl.experiments.sweep.dask_connect import EXTRA, WORKERS_TIMEOUT_S, connect, quiet
from dnpl.experiments.sweep.records import RunRecord
from dnpl.experiments.sweep.tasks import Job, Ordered, Task, crash_index, linked_job, run_one
from dnpl.optionspec import BadValue, Option

if TYPE_CHECKING:
    from distributed import Client, Future

TARGET_BATCH_S = 0.5  # seconds of runs per task: Dask's overhead per task is a few ms
MAX_BATCH = 256
IN_FLIGHT = 2  # batches per worker submitted at a time: one running, one waiting
SOLO_ATTEMPTS = 3  # submissions of a run alone (each with one Dask retry) before it is a failed run
POLL_S = 0.05  # while no batch finishes, the client's status is looked at this often
ASK_S = 2.0  # the scheduler is asked for its worker count this often (workers join and leave)
SILENT_S = 30.0  # a scheduler that does not answer for this long is lost (stopped, or its machine gone)
CANCEL_S = 5.0  # a stopped sweep waits this long at most for its cancellation to reach the scheduler
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-]*):[0-9]{1,5}")


class SchedulerAddress:
    """`local`, or a Dask scheduler's address [tcp://]HOST:PORT (also tls://, ws://, wss://)."""

    def parse(self, text: str) -> str:
        return self.check(text)

    def check(self, value: object) -> str:
        if not isinstance(value, str) or not (value == "local" or _ADDRESS.fullmatch(value)):
            raise BadValue(f"expected 'local' or a scheduler address such as tcp://HOST:8786, got {value!r}")
        if value != "local" and int(value.rsplit(":", 1)[1]) > 65535:
            raise BadValue(f"port must be at most 65535, got {value!r}")
        return value

    def format(self, value: str) -> str:
        return value

    def describe(self) -> str:
        return "'local' or tcp://HOST:PORT"


SCHEDULER = Option(
    "--scheduler",
    "run on a Dask cluster: the address of a running `dask scheduler` (tcp://HOST:8786), or 'local' for a "
    f"LocalCluster of --jobs worker processes (needs {EXTRA})",
    SchedulerAddress(),
    "ADDRESS",
    keyword="scheduler",
)


# ---------------------------------------------------------------- on a worker


def worker_version() -> str:
    from dnpl import __version__

    return __version__


def run_batch(
    job_blob: bytes, batch: bytes, version: str, lockstep: int = 1
) -> tuple[list[tuple[int, RunRecord]], float]:
    """On a worker: run every (position, run index, seed) of the batch, `lockstep` of them stepped together
    (`--batch`); the records (in the batch's order) and the seconds the runs took."""
    from dnpl import __version__

    if version != __version__:
        raise RuntimeError(f"this worker has dnpl {__version__}, the sweep dnpl {version}: install the same on all")
    job = pickle.loads(job_blob)
    crash = crash_index()
    with contextlib.suppress(DnplError):  # (then every run is a record with the error)
        linked_job(job)  # link once per worker process, outside the timed runs
    tasks = pickle.loads(batch)
    start = time.perf_counter()
    if lockstep > 1 and job.gbn is not None:
        from dnpl.experiments.sweep.batched import run_batched

        done = dict(run_batched([job], ((p, 0, i, s) for p, i, s in tasks), lockstep, crash))
        records = [(p, done[p]) for p, _i, _s in tasks]
    else:
        records = [(p, run_one(job, i, s, crash)) for p, i, s in tasks]
    return records, time.perf_counter() - start


# ---------------------------------------------------------------- in the sweep's process


def _check_workers(client: Client) -> None:
    """Every worker must run this dnpl: a worker with another version, or none, is refused up front."""
    from dnpl import __version__

    for address, version in client.run(worker_version, on_error="return").items():
        if isinstance(version, BaseException):
            raise UsageError(
                f"Dask worker {address} cannot run dnpl: {type(version).__name__}: {version}",
                notes=[f"install dnpl {__version__} with the cluster extra on every worker: {EXTRA}"],
            )
        if version != __version__:
            raise UsageError(
                f"Dask worker {address} has dnpl {version}, this is dnpl {__version__}",
                notes=["install the same dnpl version on every worker"],
            )


def _worker_count(client: Client, scheduler: str) -> int:
    """The workers the scheduler has, asked of it now; a scheduler that does not answer within SILENT_S (stopped,
    its machine cut off: the connection stays open) or whose connection closed is ClusterLost. (The client's
    `scheduler_info()` would wait for ever on a stopped scheduler.)"""
    rpc = client.scheduler
    try:
        if rpc is None:
            raise OSError("the client has no connection to it")
        identity = client.sync(rpc.identity, n_workers=0, callback_timeout=SILENT_S)
        return int(identity["n_workers"])
    except Exception as exc:
        _connected(client, scheduler)
        why = f"no answer within {SILENT_S:g} s" if isinstance(exc, TimeoutError) else f"{type(exc).__name__}: {exc}"
        raise _lost(scheduler, f"{{what}} stopped answering ({why})") from None


def _cancel(client: Client, futures: list[Future[Any]]) -> None:
    """Cancel `futures` on the scheduler, waiting CANCEL_S at most (a stopped scheduler never answers)."""

    def cancel() -> None:
        with contextlib.suppress(Exception):
            client.cancel(futures)

    thread = threading.Thread(target=cancel, name="dnpl-dask-cancel", daemon=True)
    thread.start()
    thread.join(CANCEL_S)


def _connected(client: Client, scheduler: str) -> None:
    """ClusterLost if the client's connection to the scheduler closed. Dask cancels every future when it closes,
    then tries to reconnect (its client's timeout, 10 s) and closes: the work in flight is gone either way."""
    if client.status != "running":
        raise _lost(scheduler, "lost {what} mid-sweep (the connection to it closed)") from None


def _lost(scheduler: str, why: str) -> ClusterLost:
    """The error naming the address; `why` says what happened to "{what}" (the scheduler), and may quote Dask."""
    what = "the LocalCluster's scheduler" if scheduler == "local" else "the Dask scheduler"
    return ClusterLost(
        f"--scheduler {scheduler}: {why.replace('{what}', what)}",
        notes=["run it again when the cluster is back"],
    )


class _Batcher:
    """Batches of consecutive tasks of one job, sized from the run time the workers report (and at least the
    `lockstep` runs a worker steps together, while the tasks left allow)."""

    def __init__(self, order: Ordered, lockstep: int = 1) -> None:
        self.order = order
        self.lockstep = lockstep
        self.carried: Task | None = None  # a task of the next job, taken but not batched yet
        self.run_s = 0.0
        self.runs = 0

    def size(self, workers: int) -> int:
        left = self.order.total - self.order.handed
        tail = max(1, left // (IN_FLIGHT * workers))
        least = min(self.lockstep, tail, MAX_BATCH)
        if not self.runs:
            return least
        per_run = max(self.run_s / self.runs, 1e-6)
        return max(least, min(MAX_BATCH, int(TARGET_BATCH_S / per_run), tail))

    def take(self, workers: int) -> list[Task]:
        batch: list[Task] = []
        size = self.size(workers)
        while len(batch) < size:
            task = self.carried or self.order.take()
            self.carried = None
            if task is None:
                break
            if batch and task[1] != batch[0][1]:
                self.carried = task
                break
            batch.append(task)
        return batch

    def measured(self, runs: int, seconds: float) -> None:
        self.runs += runs
        self.run_s += seconds


def run_cluster(
    jobs: list[Job],
    order: Ordered,
    workers: int,
    scheduler: str,
    lockstep: int = 1,
    saw: Callable[[int], None] | None = None,
) -> int:
    """Run every task of `order` on the Dask cluster `scheduler` ('local': a LocalCluster of `workers` processes),
    each task's runs `lockstep` at a time stepped together (`--batch`).

    Returns the largest number of workers the cluster had, also told to `saw` as it grows (so that a sweep
    stopped midway reports it). Records go to `order.put` as batches finish. A LocalCluster's scratch folder is
    a private one (mode 0700) removed after.
    """
    from dnpl import __version__

    scratch = tempfile.mkdtemp(prefix="dnpl-dask-") if scheduler == "local" else ""
    try:
        with quiet():
            client, cluster = connect(scheduler, workers, scratch)
            try:
                return _run(client, jobs, order, __version__, lockstep, saw or _ignore, scheduler)
            finally:
                with contextlib.suppress(Exception):
                    client.close()
                if cluster is not None:
                    with contextlib.suppress(Exception):
                        cluster.close()
    finally:
        if scratch:
            shutil.rmtree(scratch, ignore_errors=True)


def _ignore(workers: int) -> None:
    return None


def _run(
    client: Client,
    jobs: list[Job],
    order: Ordered,
    version: str,
    lockstep: int = 1,
    saw: Callable[[int], None] = _ignore,
    scheduler: str = "local",
) -> int:
    from distributed import as_completed

    _check_workers(client)
    blobs = [pickle.dumps(job) for job in jobs]
    workers = seen = max(1, _worker_count(client, scheduler))
    saw(seen)
    order.window = max(order.window, 2 * IN_FLIGHT * workers * MAX_BATCH)  # enough to keep every worker busy
    checked = staffed = time.monotonic()  # workers last counted; last seen with a worker
    batcher = _Batcher(order, lockstep)
    retry: deque[tuple[Task, int]] = deque()  # (task, attempts so far): single tasks of batches that failed as a whole
    # future's key → (future, its batch, attempts of a single task)
    flying: dict[Hashable, tuple[Future[Any], list[Task], int | None]] = {}
    # Results fetched as they finish, on Dask's event loop: a result whose worker died meanwhile is computed again
    # there (when a worker is left), while this loop goes on watching the cluster.
    done = as_completed(with_results=True, raise_errors=False)

    def submit() -> None:
        while len(flying) < IN_FLIGHT * workers:
            attempts: int | None = 0
            solo_flying = any(a is not None for _f, _b, a in flying.values())
            if retry and not solo_flying:
                # One run alone at a time: a run that kills its worker takes no other retried run with it.
                task, attempts = retry.popleft()
                batch = [task]
            else:
                batch = batcher.take(workers)
                if not batch and retry:
                    return  # only retries are left: the next one goes when the one in flight is done
                attempts = None
            if not batch:
                return
            tasks = pickle.dumps([(p, i, s) for p, _j, i, s in batch])
            # a run retried alone runs alone: a batch whose worker died may hold the run that kills it
            size = lockstep if attempts is None else 1
            future = client.submit(run_batch, blobs[batch[0][1]], tasks, version, size, pure=False, retries=1)
            flying[future.key] = (future, batch, attempts)  # attempts None: a batch of the order
            done.add(future)

    def finished(future: Future[Any], result: Any) -> None:
        _future, batch, attempts = flying.pop(future.key)
        if future.status == "finished":
            records, seconds = result
            batcher.measured(len(records), seconds)
            for position, record in records:
                order.put(position, record)
            return
        _connected(client, scheduler)  # a future cancelled with the connection is no failed batch
        if attempts is None:
            retry.extend((task, 0) for task in batch)  # find the run that fails: each alone
        elif attempts + 1 < SOLO_ATTEMPTS:
            # A run alone can still die with a worker that another run killed (a worker holds
            # IN_FLIGHT tasks): only one that fails every attempt is the culprit.
            retry.append((batch[0], attempts + 1))
        else:
            position, _j, index, seed = batch[0]
            exc = future.exception() if future.status == "error" else None
            why = f"{type(exc).__name__}: {exc}" if exc is not None else f"the task was {future.status}"
            order.put(position, RunRecord(index, seed, error=f"Dask worker failed during the run: {why}"))

    try:
        submit()
        while flying:
            ready = done.next_batch(block=False)
            if not ready:
                _connected(client, scheduler)
                time.sleep(POLL_S)
            for future, result in ready:
                finished(future, result)
            now = time.monotonic()
            if now - checked > ASK_S:  # workers join and leave; a stopped scheduler tells only when asked
                count, checked = _worker_count(client, scheduler), now
                if count:
                    staffed = now
                elif now - staffed > WORKERS_TIMEOUT_S:
                    raise _lost(scheduler, f"{{what}} has had no worker for {WORKERS_TIMEOUT_S} s")
                workers = max(1, count)
                seen = max(seen, workers)
                saw(seen)
                order.window = max(order.window, 2 * IN_FLIGHT * workers * MAX_BATCH)
            submit()
    except ClusterLost:
        raise  # nothing to cancel on a scheduler that is gone
    except BaseException:
        _cancel(client, [f for f, _batch, _attempts in flying.values()])
        raise
    return seen
