"""Sweeps: run one program many times, over the local pool or a Dask cluster, and summarise the runs (`dnpl sweep`).

Run i of a sweep with seed S uses the generator seed `SeedSequence([S, i]).generate_state(1, uint32)[0]`
(see `dnpl.experiments.sweep.records.run_seed`), so `dnpl run PROGRAM --seed SEED_i [same options]` replays it exactly.

Memory does not grow with the runs: seeds are made as tasks are handed out (`tasks.Ordered`), records
are passed on in run order through a bounded window to the running summary (`summary.Summary`) and to
the rows streamed to `--out` (`rows.RowWriter`), and kept in a list only for small sweeps from Python.
The executors are the local pool (`pool.run_pool`, the default) and a Dask cluster
(`cluster.run_cluster`, with a scheduler); both run each task with `tasks.run_one`, so the records,
and hence the summary and the rows, do not depend on the executor or the number of workers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shlex
import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from dnpl.engine.options import RunOptions
from dnpl.errors import ClusterLost, UsageError, wrong_type
from dnpl.experiments.signals import Interrupted, SignalInterrupt, check_on_interrupt, interrupting
from dnpl.experiments.sweep.cluster import MAX_BATCH, SCHEDULER
from dnpl.experiments.sweep.records import RunRecord
from dnpl.experiments.sweep.summary import Summary, format_summary, to_json
from dnpl.experiments.sweep.tasks import Job, Ordered
from dnpl.optionspec import SEED, Integer, Option, OutputName, check_value, flags_named

if TYPE_CHECKING:
    from typing import Unpack

    from dnpl.engine.options import RunKeywords
    from dnpl.engine.run import Program

# `progress(done)`: told the number of runs completed as they complete.
Progress = Callable[[int], None]

SEED_FORMULA = "seed_i = numpy.random.SeedSequence([seed, i]).generate_state(1, numpy.uint32)[0]"
# Memory is O(workers), so the bound on the runs is one of time: 10⁹ parking runs take a 2-core machine 2 years.
MAX_RUNS = 1_000_000_000
MAX_JOBS = 256  # worker processes; a sweep never starts more than it has runs
KEEP_RECORDS = 100_000  # dnpl.sweep keeps the records of sweeps up to this many runs (≈ 0.5 kB each)
WINDOW = 4096  # runs handed out past the first unfinished one (the records held for ordering)
RUNS = Option("--runs", "number of runs", Integer(1, MAX_RUNS), "N", keyword="runs")
JOBS = Option("--jobs", "worker processes (default: all cores)", Integer(1, MAX_JOBS), "J", keyword="jobs")
# Runs a worker steps together (`batched`): a parking sweep's runs per CPU second still grow ×1.3 from 128 to 256
# (bench/bench_batch.py, docs/sweep.md#batched-runs---batch-k); a worker never holds more than its share of a sweep.
DEFAULT_BATCH = 256
MAX_BATCH_RUNS = 4096
BATCH = Option(
    "--batch",
    f"runs each worker steps together, their rovers and filters as arrays; 1: one run at a time "
    f"(default {DEFAULT_BATCH}; the results are the same whatever K)",
    Integer(1, MAX_BATCH_RUNS),
    "K",
    keyword="batch",
)
OUT = Option("--out", "write one row per run to FILE.csv (atomically)", OutputName(), "FILE.csv", keyword="out")


def program_argv(job: Job) -> list[str]:
    """How to name the job's program on a command line: its file, or `-c CODE` (also for a program read from stdin,
    and for one whose constants were set on the parse: CODE is then its text with those numbers written in)."""
    if job.constants:
        from dnpl.engine.constants import constant_text
        from dnpl.lang.syntax import parse

        return ["-c", constant_text(parse(job.text, job.name), job.text, dict(job.constants))]
    if job.name in ("<string>", "<stdin>"):
        return ["-c", job.text]
    return [job.name]


def prepare(program: Program, options: RunOptions) -> tuple[Job, bool]:
    """Check the program's options once (its GBN, rover options for a pure program) and pack what its runs need
    into a Job: the texts of the program, of its modules and of its GBN file. Returns (job, uses the rover)."""
    from dnpl.engine.run import binds_rover
    from dnpl.lang.modules import ship

    gbn = scene = None
    if binds_rover(program.linked, options):
        from dnpl.engine.binding import gbn_file, scene_of
        from dnpl.engine.gbn_check import check_program_against_gbn
        from dnpl.fileio import MAX_GBN_BYTES, read_text
        from dnpl.gbn.dag_files import read_network

        path = gbn_file(options.rover.gbn, program.name)
        text = read_text(path, "GBN file", MAX_GBN_BYTES)  # read once: what is checked is what the workers get
        check_program_against_gbn(program.linked, read_network(path, text), path)
        gbn = (path, text)
        if options.rover.scene is not None:
            scene = scene_of(options.rover)  # read once, like the GBN: the workers get the Scene
        import importlib

        for module in ("engine.builtins", "engine.motion", "fusion.estimators", "rover.robot", "rover.scene"):
            importlib.import_module(f"dnpl.{module}")  # before forking, so that every worker starts warm
    shipped = tuple(sorted(ship(program.linked, program.sources).items()))
    job = Job(program.name, program.text, options, shipped, gbn, program.constants, scene=scene)
    return job, gbn is not None


def replay_command(job: Job) -> str:
    """The `dnpl run` command line that replays run i (with SEED_i for its seed)."""
    return shlex.join(["dnpl", "run", *program_argv(job), "--seed", "SEED_i", *job.options.to_argv()])


def sweep_command(job: Job, runs: int, seed: int) -> str:
    """The `dnpl sweep` command line that reproduces a sweep."""
    argv = ["dnpl", "sweep", *program_argv(job), "--runs", str(runs), "--seed", str(seed)]
    return shlex.join(argv + job.options.to_argv())


class Execution(NamedTuple):
    """How the tasks ran: workers used, the signal that stopped them (None: all ran), capped by the open-file limit,
    the Dask cluster lost midway (None: it was not)."""

    workers: int
    stopped: int | None
    fd_capped: bool
    lost: ClusterLost | None = None


def check_executor(jobs: int | None, scheduler: str | None) -> tuple[int | None, str | None]:
    """--jobs and --scheduler checked together: a cluster at an address has its own workers."""
    jobs, scheduler = check_value(JOBS, jobs), check_value(SCHEDULER, scheduler)
    if jobs is not None and scheduler not in (None, "local"):
        jobs_, local = JOBS.named(), ("--scheduler local" if flags_named() else 'scheduler="local"')
        raise UsageError(
            f"{jobs_}: the Dask cluster at {scheduler} has the workers started on it",
            notes=[f"{jobs_} sets the processes of the local pool, or of {local}"],
        )
    return jobs, scheduler


def check_batch(batch: int | None) -> int:
    """--batch checked (None: DEFAULT_BATCH)."""
    return DEFAULT_BATCH if batch is None else int(check_value(BATCH, batch))


def execute(
    jobs: list[Job],
    runs: int,
    seed: int,
    workers: int | None,
    scheduler: str | None,
    release: Callable[[int, RunRecord], None],
    progress: Progress | None,
    batch: int | None = None,
) -> Execution:
    """Run every job `runs` times (run i with run_seed(seed, i)); `release(job index, record)` gets the records
    in order; each worker steps up to `batch` runs together (None: DEFAULT_BATCH). Ctrl-C (or SIGTERM/SIGHUP under
    `signals.interrupting`) stops it: the records so far are released."""
    total = len(jobs) * runs
    wanted = min(workers or os.cpu_count() or 1, total)
    lockstep = check_batch(batch)
    held = max(lockstep, 1 if scheduler is None else MAX_BATCH)  # the runs a worker holds at once
    order = Ordered(len(jobs), runs, seed, release, max(WINDOW, 4 * wanted * held), progress)
    used, stopped, capped, lost = wanted, None, False, None
    try:
        with interrupting((signal.SIGINT,)):  # Ctrl-C never cuts a record in two (see signals); the CLI adds TERM, HUP
            room = _fd_room(scheduler)  # the workers this process has descriptors for (None: no limit known)
            if room is not None and room < wanted:
                used, capped = max(1, room), True
            if scheduler is None:
                from dnpl.experiments.sweep.pool import run_pool

                used = run_pool(jobs, order, used, lockstep)
            else:
                from dnpl.experiments.sweep.cluster import run_cluster

                def saw(workers: int) -> None:  # kept if the sweep is stopped midway
                    nonlocal used
                    used = workers

                used = run_cluster(jobs, order, used, scheduler, lockstep, saw)
    except KeyboardInterrupt as exc:
        stopped = getattr(exc, "signum", signal.SIGINT)
    except ClusterLost as exc:  # the runs done are released, like those before a Ctrl-C
        lost = exc
    order.drain()
    return Execution(used, stopped, capped, lost)


def _fd_room(scheduler: str | None) -> int | None:
    """The worker processes the open-file limit leaves room for: the pool's, or a LocalCluster's; a remote
    scheduler's workers use none of ours."""
    if scheduler is None:
        from dnpl.experiments.sweep.pool import fd_room

        return fd_room()
    if scheduler == "local":
        from dnpl.experiments.sweep.dask_connect import local_fd_room

        return local_fd_room()
    return None


@dataclass
class SweepResult:
    """A sweep's statistics, its first failed runs, and its records (sorted by run) if it kept them (else None);
    rover or pure statistics are None for the other kind."""

    job: Job
    rover: bool
    runs: int
    seed: int
    jobs: int  # worker processes (or Dask workers) used
    records: list[RunRecord] | None
    stats: dict[str, Any] = field(repr=False)
    wall_time_s: float = 0.0
    # Ctrl-C, SIGTERM or SIGHUP, or the Dask cluster lost: the statistics are those of the runs completed so far
    interrupted: bool = False
    first_errors: list[RunRecord] = field(default_factory=list, repr=False)
    scheduler: str | None = None
    stopped_by: int | None = None  # the signal that interrupted it
    fd_capped: bool = False  # fewer workers than asked: the open-file limit leaves room for no more
    cluster_lost: str | None = None  # why the sweep ended early when its Dask cluster was lost

    def __repr__(self) -> str:
        """One line: `SweepResult(program='parking.dnp', runs=100, completed=100, success_rate=0.93, …)`."""
        from dnpl.engine.run import short_repr

        parts = [f"program={short_repr(self.program, 80)}", f"runs={self.runs}", f"completed={self.completed}"]
        if self.rover:
            ci = self.ci95
            parts.append(f"success_rate={self.success_rate!r}")
            if ci is not None:
                parts.append(f"ci95=({ci[0]:.4g}, {ci[1]:.4g})")
        else:
            parts.append(f"variables={short_repr(sorted(self.variables or {}), 100, 'variable')}")
        parts += [f"seed={self.seed}", f"jobs={self.jobs}"]
        if self.failed_to_run:
            parts.append(f"failed_to_run={self.failed_to_run}")
        if self.interrupted:
            parts.append("interrupted=True")
        return f"SweepResult({', '.join(parts)})"

    program = property(lambda self: self.job.name)
    options = property(lambda self: self.job.options)
    completed = property(lambda self: self.stats["completed"])
    successes = property(lambda self: self.stats.get("successes"))
    success_rate = property(lambda self: self.stats.get("success_rate"))
    ci95 = property(lambda self: self.stats.get("ci95"))  # 95 % Wilson interval of the success rate
    collisions = property(lambda self: self.stats.get("collisions"))
    collision_rate = property(lambda self: self.stats.get("collision_rate"))
    failed_seeds = property(lambda self: self.stats.get("failed_seeds"))  # the first 1,000
    pose_error = property(lambda self: self.stats.get("pose_error"))  # {longitudinal, lateral, heading: {mean, std}}
    variables = property(lambda self: self.stats.get("variables"))  # pure: {name: {runs, mean, std, min, …}}
    printed = property(lambda self: self.stats.get("printed"))  # pure: {line: times per run}

    @property
    def errors(self) -> list[RunRecord]:
        """The runs that failed to run (raised, or their worker died): the first 1,000; `failed_to_run` counts all."""
        return self.first_errors

    @property
    def failed_to_run(self) -> int:
        return int(self.stats["failed_to_run"])

    @property
    def not_run(self) -> int:
        return self.runs - int(self.completed) - self.failed_to_run

    @property
    def command(self) -> str:
        return sweep_command(self.job, self.runs, self.seed)

    @property
    def replay(self) -> str:
        return replay_command(self.job)

    @property
    def summary(self) -> dict[str, Any]:
        """What `dnpl sweep --json` prints."""
        head = {
            "program": self.program,
            "kind": "rover" if self.rover else "pure",
            "runs": self.runs,
            "seed": self.seed,
            "seed_formula": SEED_FORMULA,
            "jobs": self.jobs,
            "scheduler": self.scheduler,
            "options": self.options.to_argv(),
            "wall_time_s": self.wall_time_s,
            "interrupted": self.interrupted,
            "cluster_lost": self.cluster_lost,
            "not_run": self.not_run,
            "command": self.command,
        }
        return to_json(head, self.stats, self.first_errors)

    def text(self) -> str:
        """The human summary `dnpl sweep` prints."""
        return format_summary(self.summary, self.stats, self.first_errors, rover=self.rover, replay=self.replay)

    def csv(self) -> str:
        """One row per run (what `--out` writes); needs the records (`keep_records`, or `out=` to stream them)."""
        from dnpl.experiments.sweep.rows import to_csv

        if self.records is None:
            raise UsageError(
                f"csv(): this sweep of {self.runs:,} runs kept no records",
                notes=["stream the rows to a file with sweep(..., out='runs.csv'), or pass keep_records=True"],
            )
        return to_csv(self.records, rover=self.rover)


def sweep(
    program: Program,
    runs: int,
    seed: int | None = None,
    jobs: int | None = None,
    progress: Progress | None = None,
    *,
    options: RunOptions | None = None,
    out: str | None = None,
    keep_records: bool | None = None,
    scheduler: str | None = None,
    batch: int | None = None,
    bags: str | None = None,
    bag_format: str = "mcap",
    bag_topics: Mapping[str, str] | None = None,
    on_interrupt: Literal["raise", "return"] = "raise",
    **keywords: Unpack[RunKeywords],
) -> SweepResult:
    """Run `program` (a `dnpl.engine.run.Program`) `runs` times over `jobs` worker processes (default: all cores).

    Run i uses seed_i = SeedSequence([seed, i]) → uint32 (`dnpl.experiments.sweep.records.run_seed`); `seed` None draws
    a fresh one (in the result). `progress(done)` is called as runs complete. Run options as in `Program.run`
    (keywords, or `options=RunOptions(...)`). `out`: a CSV file the rows are streamed to (written atomically at
    the end). `keep_records`: keep every record in `records` (default: for sweeps of at most 100,000 runs).
    `scheduler`: a Dask scheduler's address, or "local" for a LocalCluster of `jobs` processes. `batch`: the runs
    each worker steps together (`--batch`; None: DEFAULT_BATCH, 1: one at a time). Ctrl-C (SIGINT) stops the
    workers and raises `dnpl.Interrupted`, a KeyboardInterrupt whose `partial` is the SweepResult of the runs
    completed so far (`interrupted` set); `on_interrupt="return"` returns that result instead (what `dnpl sweep`
    does). A Dask cluster lost midway (its scheduler gone, or no worker left for a minute) raises
    `dnpl.ClusterLost`, an InputError whose `partial` is that result (`cluster_lost` set, and `out` written with
    the rows done). Results do not depend on `jobs`, `scheduler` or `batch`. `bags`: a folder that gets one ROS bag per
    run, `run<i>-seed<seed>.mcap` (`bag_format` "bag": ROS 1 `.bag`), with the topics renamed by `bag_topics`
    (`dnpl.experiments.sweep.bags`).
    """
    from dnpl.engine.run import require_program
    from dnpl.experiments.sweep.rows import RowWriter
    from dnpl.fileio import refuse_clobbering
    from dnpl.rng import fresh_seed

    program = require_program(program)
    check_on_interrupt(on_interrupt)
    if progress is not None and not callable(progress):
        raise wrong_type("progress", "a function progress(done) or None", progress)
    if keep_records is not None and not isinstance(keep_records, bool):
        raise wrong_type("keep_records", "True, False or None", keep_records)
    runs = check_value(RUNS, runs)
    jobs, scheduler = check_executor(jobs, scheduler)
    if bags is not None:  # a bag's recorder sits in the run's own control cycle, which a batch's stepper replaces
        if batch is not None and check_batch(batch) > 1:
            raise UsageError(f"--bags: the runs are recorded one at a time; --batch {batch} cannot be given with it")
        batch = 1
    batch = check_batch(batch)
    seed = fresh_seed() if seed is None else check_value(SEED, seed)
    out = check_value(OUT, out)
    options = RunOptions.from_keywords(options, **keywords)
    job, rover = prepare(program, options)
    refuse_clobbering([("--out", out)], program.inputs(options))  # the API's callers too, not only the CLI
    if bags is not None:
        from dnpl.experiments.sweep.bags import bag_folder

        if not rover:
            raise UsageError("--bags: the program does not use the rover: a bag holds a rover run")
        job = dataclasses.replace(job, bags=bag_folder(bags, bag_format, bag_topics, runs, program.inputs(options)))
    keep = runs <= KEEP_RECORDS if keep_records is None else bool(keep_records)
    summary = Summary(rover)
    records: list[RunRecord] | None = [] if keep else None
    start = time.monotonic()
    with RowWriter(out, rover=rover) if out else contextlib.nullcontext() as rows:

        def release(_job: int, record: RunRecord) -> None:
            summary.add(record)
            if rows is not None:
                rows.add(record)
            if records is not None:
                records.append(record)

        done = execute([job], runs, seed, jobs, scheduler, release, progress, batch)
    result = SweepResult(
        job,
        rover,
        runs,
        seed,
        done.workers,
        records,
        summary.stats(),
        time.monotonic() - start,
        done.stopped is not None or done.lost is not None,
        list(summary.errors.items),
        scheduler,
        done.stopped,
        done.fd_capped,
        None if done.lost is None else done.lost.message,
    )
    finished = result.completed + result.failed_to_run
    if done.lost is not None:
        where = f" and in {out}" if out else ""
        done.lost.notes.insert(0, f"{finished:,} of {runs:,} runs were done: they are in the summary{where}")
        done.lost.partial = result
        raise done.lost
    if done.stopped is not None and on_interrupt == "raise":
        raise Interrupted(done.stopped, result, f"dnpl.sweep stopped after {finished:,} of {runs:,} runs")
    return result


def run_job(
    job: Job,
    runs: int,
    seed: int,
    jobs: int | None = None,
    progress: Progress | None = None,
    scheduler: str | None = None,
    batch: int | None = None,
) -> list[RunRecord]:
    """The records of `runs` runs of a prepared job (run i with `run_seed(seed, i)`), in run order, over `jobs`
    worker processes or the Dask cluster `scheduler`, `batch` runs stepped together (as in `sweep`): for a caller that measures one program many
    times, prepared once (calibrate's rounds, optimize's evaluations). A signal that stops the runs raises
    SignalInterrupt: part of a measurement is no measurement (and a lost Dask cluster raises ClusterLost)."""
    jobs, scheduler = check_executor(jobs, scheduler)
    records: list[RunRecord] = []
    done = execute([job], runs, seed, jobs, scheduler, lambda _j, record: records.append(record), progress, batch)
    if done.lost is not None:
        raise done.lost
    if done.stopped is not None:
        raise SignalInterrupt(done.stopped)
    return records


def sweep_cells(
    jobs: list[Job],
    runs: int,
    seed: int,
    workers: int | None,
    scheduler: str | None,
    progress: Progress | None = None,
    finished: Callable[[int, dict[str, Any]], None] | None = None,
    batch: int | None = None,
) -> tuple[int, list[dict[str, Any] | None], int | None]:
    """Sweep every job (a cell of `dnpl report`) `runs` times with the same seed, all over one executor (`batch`
    runs stepped together per worker, as in `sweep`).

    `finished(j, stats)` is told each cell as its last run is released (in order: the cells finish one after
    another). Returns (workers used, one statistics dict per job — with `errors`, its runs that failed to run, and
    `outcomes`: one character per run in run order, "1" parked, "0" not, "-" failed to run, what pairs the cells
    run for run; one byte per run and cell, the only part of a report that grows with the runs — or None for a
    cell a stopping signal left unfinished, the signal or None).
    """
    summaries = [Summary(rover=True) for _ in jobs]
    stats: list[dict[str, Any] | None] = [None] * len(jobs)
    released = [0] * len(jobs)
    outcomes = [bytearray(b"-" * runs) for _ in jobs]

    def release(j: int, record: RunRecord) -> None:
        summaries[j].add(record)
        if record.error is None:
            outcomes[j][record.index] = ord("1") if record.success else ord("0")
        released[j] += 1
        if released[j] == runs:
            st = summaries[j].stats()
            st["errors"] = st["failed_to_run"]
            st["outcomes"] = outcomes[j].decode("ascii")
            stats[j] = st
            if finished is not None:
                finished(j, st)

    done = execute(jobs, runs, seed, workers, scheduler, release, progress, batch)
    if done.lost is not None:
        raise done.lost
    return done.workers, stats, done.stopped
