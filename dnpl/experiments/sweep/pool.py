"""The local pool: worker processes forked from the sweep, one pipe and one task each; none outlives the sweep.

The parent waits on every pipe and every process sentinel, so it always knows which task a worker
holds: a worker that dies has its task recorded as crashed (with the seed) and is replaced; a run
that raises comes back as a record with the rendered error. Every task ends as exactly one record,
so a sweep never drops a run and never waits on a dead worker.

No worker outlives its parent, however the parent ends (Ctrl-C, SIGTERM, SIGHUP, SIGKILL, the OOM
killer): a forked worker closes the parent's ends of every pipe it inherited (its own and those of
the workers forked before it), so when the parent is gone its pipe reads end of file and it exits;
on Linux the kernel also kills it at once (`prctl(PR_SET_PDEATHSIG, SIGKILL)`), even mid-run.
Workers ignore SIGINT, SIGTERM and SIGHUP: a terminal's Ctrl-C or `timeout` signals the whole
process group, and it is the parent that decides (it kills the busy workers and prints the summary).

Each worker costs the parent `FDS_PER_WORKER` file descriptors, so the pool never starts more
workers than the open-file limit (RLIMIT_NOFILE) leaves room for (`fd_room`).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections import deque
from typing import TYPE_CHECKING

from dnpl.errors import DnplRuntimeError
from dnpl.experiments.sweep.records import RunRecord
from dnpl.experiments.sweep.tasks import Job, Ordered, Task, crash_index, run_one

if TYPE_CHECKING:
    from multiprocessing.connection import Connection
    from multiprocessing.context import ForkContext, SpawnContext

FDS_PER_WORKER = 3  # the parent's end of the worker's pipe, and the two pipes of multiprocessing's fork Popen
FD_RESERVE = 32  # for the program, the GBN, --out and its scratch file, and what the interpreter holds
NO_PDEATHSIG_HOOK = "DNPL_SWEEP_NO_PDEATHSIG"  # test hook: rely on the closed pipe ends alone
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _open_fds() -> int:
    for folder in ("/proc/self/fd", "/dev/fd"):
        try:
            return len(os.listdir(folder))
        except OSError:
            continue
    return FD_RESERVE


def fd_room(reserve: int = FD_RESERVE, per_worker: int = FDS_PER_WORKER) -> int | None:
    """How many workers the open-file limit leaves room for now, `reserve` descriptors kept and `per_worker` for
    each (the pool's by default; None: no limit)."""
    try:
        import resource
    except ImportError:  # not POSIX
        return None
    soft, _hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY:
        return None
    return max(0, (soft - _open_fds() - reserve) // per_worker)


def _die_with_parent(parent_pid: int) -> None:
    """Linux: have the kernel SIGKILL this process when its parent dies; exit now if it died already."""
    if sys.platform.startswith("linux") and not os.environ.get(NO_PDEATHSIG_HOOK):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # no prctl: the closed pipe ends still end the worker when it next waits
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(0)


def _worker(conn: Connection, jobs: list[Job], inherited: list[Connection], parent_pid: int, batch: int) -> None:
    """Take (position, job index, run index, seed) from `conn`, run it, send back (position, record); stop on None
    or end of file (the parent is gone). With `batch` > 1 the parent sends up to that many tasks ahead, and they
    run in lockstep (`batched.Batch`): each record goes back as its run ends."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)  # the parent's to handle
    for other in inherited:  # the parent's ends: held here, they would keep our pipe open after the parent died
        other.close()
    _die_with_parent(parent_pid)
    crash = crash_index()
    if batch > 1:
        _batch_worker(conn, jobs, crash)
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        position, job_index, index, seed = msg
        record = run_one(jobs[job_index], index, seed, crash)
        try:
            conn.send((position, record))
        except OSError:  # the parent is gone
            return


def _batch_worker(conn: Connection, jobs: list[Job], crash: int | None) -> None:
    """The worker's loop with `--batch` K: new tasks join between the batch's steps (waiting only when idle)."""
    from dnpl.experiments.sweep.batched import Batch

    runs = Batch(jobs, crash)
    while True:
        try:
            while not runs.running or conn.poll():
                msg = conn.recv()
                if msg is None:
                    return
                runs.add(msg)
            for done in runs.step():
                conn.send(done)
        except (EOFError, OSError):  # the parent is gone
            return


def _context() -> ForkContext | SpawnContext:
    import multiprocessing

    # fork: workers inherit the imported modules (numpy, filterpy, the interpreter), so they start warm.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork") if "fork" in methods else multiprocessing.get_context("spawn")


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with status {exitcode}"


class _Slot:
    """One worker process, its pipe, and the tasks it holds (by position; none when idle)."""

    conn: Connection  # the parent's end

    def __init__(self, ctx: ForkContext | SpawnContext, jobs: list[Job], others: list[_Slot], batch: int) -> None:
        parent, child = ctx.Pipe(duplex=True)
        # Only a forked child inherits the parent's ends; a spawned one starts with none.
        inherited = [parent, *(s.conn for s in others)] if ctx.get_start_method() == "fork" else []
        self.process = ctx.Process(target=_worker, args=(child, jobs, inherited, os.getpid(), batch), daemon=True)
        try:
            self.process.start()
        finally:
            child.close()  # so the parent sees end of file when the worker dies
        self.conn = parent
        self.tasks: dict[int, Task] = {}
        self.alone = False  # it holds one task retried alone, and takes no other until it is done

    def close(self) -> None:
        self.conn.close()
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=1)
        try:
            self.process.close()  # its sentinel pipes
        except ValueError:  # still running after SIGKILL and a second: leave it to the daemon cleanup
            pass


def batch_size(jobs: list[Job], batch: int, tasks: int, workers: int) -> int:
    """The runs a worker holds at once: `batch` (at most its share of the tasks) for rover jobs; one for programs
    without the rover, which have nothing to step together."""
    if batch <= 1 or all(job.gbn is None for job in jobs):
        return 1
    return max(1, min(batch, -(-tasks // workers)))


def run_pool(jobs: list[Job], order: Ordered, workers: int, batch: int = 1) -> int:
    """Run every task of `order` over at most `workers` forked processes; returns how many ran at once.

    Each worker holds up to `batch_size` tasks (`--batch`: they run in lockstep). Records go to `order.put` as they
    arrive. A worker that dies holding one task has it recorded as crashed; holding several, each is run again
    alone (the one that kills its worker alone is recorded). On KeyboardInterrupt (Ctrl-C, or SIGTERM/SIGHUP
    turned into one by the caller) the busy workers are killed; in every case every worker is gone on return.
    """
    from multiprocessing.connection import wait

    ctx = _context()
    slots: list[_Slot] = []
    size = batch_size(jobs, batch, order.total, workers)
    alone: deque[Task] = deque()  # tasks of a batch whose worker died: each to be run alone

    def send(slot: _Slot, task: Task) -> bool:
        slot.tasks[task[0]] = task
        try:
            slot.conn.send(task)
        except OSError:
            return False  # the worker is dead; its sentinel reports it and its tasks are handled then
        return True

    def assign(slot: _Slot) -> None:
        if slot.alone:
            return
        if alone:
            if not slot.tasks:
                slot.alone = True
                send(slot, alone.popleft())
            return
        while len(slot.tasks) < size:
            task = order.take()
            if task is None or not send(slot, task):
                return

    def start() -> _Slot | None:
        try:
            slot = _Slot(ctx, jobs, slots, size)
        except OSError as exc:  # no processes or descriptors left: go on with the workers we have
            if not slots:
                raise DnplRuntimeError(f"cannot start a worker process: {exc.strerror or exc}") from None
            return None
        return slot

    def crashed(slot: _Slot) -> None:
        slot.process.join(timeout=1)
        held = sorted(slot.tasks.values())
        slot.tasks.clear()
        if len(held) > 1:
            alone.extend(held)  # which of them killed it? each alone will tell
            return
        for position, _job, index, seed in held:
            order.put(
                position, RunRecord(index, seed, error=f"worker process {_death(slot.process.exitcode)} during the run")
            )

    try:
        for _ in range(workers):
            slot = start()
            if slot is None:
                break
            slots.append(slot)
            assign(slot)
        started = len(slots)
        while True:
            busy = [s for s in slots if s.tasks]
            if not busy:
                for slot in slots:  # the window may have opened
                    assign(slot)
                if not any(s.tasks for s in slots):
                    break
                continue
            ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy], timeout=0.5))
            for i, slot in enumerate(slots):
                if not slot.tasks:
                    continue
                dead = slot.process.sentinel in ready
                try:
                    while slot.tasks and (slot.conn in ready or dead) and slot.conn.poll():
                        position, record = slot.conn.recv()
                        slot.tasks.pop(position, None)
                        slot.alone = False
                        order.put(position, record)
                except (EOFError, OSError):
                    dead = True
                if dead or not slot.process.is_alive():
                    crashed(slot)
                    slot.close()
                    replacement = start() if order.more or alone else None
                    if replacement is None:
                        del slots[i]
                        break  # the list changed: look again
                    slots[i] = replacement
            for slot in slots:
                assign(slot)
        for position, _job, index, seed in alone:  # every worker died and none could be started again
            order.put(position, RunRecord(index, seed, error="no worker process was left to run it"))
    finally:
        _stop(slots)
    return started


def _stop(slots: list[_Slot]) -> None:
    """Idle workers are told to stop; busy ones (an interrupted sweep) are killed: they ignore SIGTERM."""
    for slot in slots:
        if slot.tasks:
            slot.process.kill()
            continue
        try:
            slot.conn.send(None)
        except OSError:
            pass
    deadline = time.monotonic() + 2.0
    for slot in slots:
        slot.process.join(timeout=max(0.0, deadline - time.monotonic()))
        slot.close()
