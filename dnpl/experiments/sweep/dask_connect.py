"""Connecting a sweep to a Dask cluster within bounded seconds, its workers checked, Dask's own log lines kept quiet.

- An address (`--scheduler tcp://HOST:PORT`, also tls://, ws://, wss://): connected within
  `CONNECT_TIMEOUT_S` (+1 s) or an InputError (exit 5) naming it, whatever the peer does (stays silent,
  answers HTTP, speaks no Dask); a first worker within `WORKERS_TIMEOUT_S` or a UsageError.
- `local`: a LocalCluster of the sweep's worker count, capped to the room the open-file limit leaves
  (`local_fd_room`: the scheduler, the nannies and their comms all live in this process), its scratch in
  the folder given (a private one), SIGINT blocked while its threads and processes start.
- `quiet()`: while a sweep runs, the `distributed`, `tornado` and `asyncio` loggers are disabled (Dask's
  config gives `distributed.client` its own level and stderr handler, so the parent's level alone is not
  enough) and warnings ignored; all restored after.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import warnings
from collections.abc import Iterator
from typing import TYPE_CHECKING

from dnpl.errors import DnplError, InputError, UsageError

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

EXTRA = "pip install 'dnpl[cluster]'"
CONNECT_TIMEOUT_S = 10
WORKERS_TIMEOUT_S = 60  # to wait for a first worker to join the scheduler (and, mid-sweep, for one to come back)
QUIET_LOGGERS = ("distributed", "tornado", "asyncio")
# A LocalCluster's descriptors in this process, measured with dask.distributed 2026.11 (`docs/sweep.md`): 15 for
# its scheduler, client and event loop, 9 for each worker (its nanny's pipes and the comms to it); rounded up, with
# room for the sweep's own files (the program, --out and its scratch file).
LOCAL_FD_BASE = 32
LOCAL_FDS_PER_WORKER = 10


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Dask's own log lines and warnings (a lost worker, a closing comm, a failed reconnect) stay off the sweep's
    stderr while it runs; its errors reach us as exceptions or as the client's status."""
    with contextlib.suppress(ImportError):  # (without it, `connect` says what to install)
        import distributed  # noqa: F401  (first: importing it gives its loggers their levels and handlers)
    names = [
        name
        for name in logging.Logger.manager.loggerDict
        if any(name == top or name.startswith(top + ".") for top in QUIET_LOGGERS)
    ]
    loggers = [logging.getLogger(name) for name in {*names, *QUIET_LOGGERS}]
    saved = [(logger, logger.disabled) for logger in loggers]
    top = logging.getLogger("distributed")
    level = top.level
    top.setLevel(logging.CRITICAL)  # its children made meanwhile inherit it
    for logger in loggers:
        logger.disabled = True
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for logger, disabled in saved:
            logger.disabled = disabled
        top.setLevel(level)


def local_fd_room() -> int | None:
    """How many LocalCluster workers the open-file limit leaves room for now (None: no limit)."""
    from dnpl.experiments.sweep.pool import fd_room

    return fd_room(LOCAL_FD_BASE, LOCAL_FDS_PER_WORKER)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while a LocalCluster starts: the threads it starts inherit the mask, and so do
    the worker processes they spawn (also those a nanny restarts later), so a terminal's Ctrl-C, which signals
    the whole process group, reaches only the sweep (which cancels and closes), not the workers (which would
    print tracebacks). A Ctrl-C meanwhile waits until the block ends."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    from multiprocessing import resource_tracker

    # Started now, from here: starting it later, from a thread of the cluster, would unblock SIGINT in that thread.
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def connect(scheduler: str, workers: int, scratch: str) -> tuple[Client, LocalCluster | None]:
    """(client, LocalCluster or None); a LocalCluster's workers keep their scratch files in `scratch`."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UsageError(
            "--scheduler: dask.distributed is not installed", notes=[f"install the cluster extra: {EXTRA}"]
        ) from None
    if scheduler == "local":
        cluster = None
        try:
            with _sigint_blocked():
                cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",  # its HTTP server, on a free port of this machine only
                    silence_logs=logging.CRITICAL,
                    local_directory=scratch,  # not the shared /tmp/dask-scratch-space
                )
            return Client(cluster), cluster
        except BaseException as exc:  # a Ctrl-C held back while it started lands here
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
            if isinstance(exc, (OSError, RuntimeError)):  # Dask's "Nanny failed to start" wraps the OSError
                raise _local_failed(exc) from None
            raise
    client = _client_within(Client, scheduler)
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        client.close()
        raise UsageError(
            f"--scheduler {scheduler}: no worker joined within {WORKERS_TIMEOUT_S} s ({exc or 'timeout'})",
            notes=[f"start one on each machine with: dask worker {scheduler}"],
        ) from None
    return client, None


def _local_failed(exc: BaseException) -> DnplError:
    """A LocalCluster that could not start (a worker's nanny, a port, the open-file limit) as an InputError."""
    chain: list[BaseException] = []
    node: BaseException | None = exc
    while node is not None and len(chain) < 20:
        chain.append(node)
        node = node.__cause__ or node.__context__
    cause = next((e for e in chain if isinstance(e, OSError)), chain[-1])  # "Too many open files", a busy port
    why = f"{type(exc).__name__}: {exc}" + (f" ({type(cause).__name__}: {cause})" if cause is not exc else "")
    return InputError(
        f"--scheduler local: the LocalCluster could not start: {_shorten(why)}",
        notes=["see `ulimit -n` (each worker needs about 10 open files here), or sweep without --scheduler"],
    )


def _client_within(make: type[Client], scheduler: str) -> Client:
    """A Client of `scheduler`, connected within CONNECT_TIMEOUT_S or an InputError (exit 5) naming the address.

    Dask's own timeout covers the TCP connection, not a peer that accepts and then never answers like a
    scheduler (an HTTP server waits for a request): the connection is made in a daemon thread, waited for
    here. Whatever it raises — an HTTP reply read as a frame length (MemoryError), tls:// without Dask's TLS
    configuration (TypeError), ws:// to a server that is not Dask's (WebSocketError) — is the same error."""
    got: list[Client] = []
    failed: list[BaseException] = []
    lock = threading.Lock()
    gave_up = threading.Event()  # a Client made after this is closed at once, not left connected

    def connect() -> None:
        try:
            client = make(scheduler, timeout=CONNECT_TIMEOUT_S)
        except BaseException as exc:  # reported by the waiting thread
            failed.append(exc)
            return
        with lock:
            if not gave_up.is_set():
                got.append(client)
                return
        with contextlib.suppress(Exception):
            client.close()

    thread = threading.Thread(target=connect, name="dnpl-dask-connect", daemon=True)
    thread.start()
    thread.join(CONNECT_TIMEOUT_S + 1.0)
    with lock:
        if got:
            return got[0]
        gave_up.set()
    why = (
        f"{type(failed[0]).__name__}: {failed[0]}"
        if failed
        else f"no Dask scheduler answered within {CONNECT_TIMEOUT_S} s"
    )
    raise InputError(
        f"--scheduler {scheduler}: cannot connect: {_shorten(why)}",
        notes=["start one with: dask scheduler (tls:// also needs Dask's TLS settings, distributed.comm.tls.*)"],
    )


def _shorten(text: str, width: int = 200) -> str:
    return text if len(text) <= width else text[: width - 1] + "…"
