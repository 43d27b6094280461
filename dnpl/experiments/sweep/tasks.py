"""What a sweep hands its workers: the job (texts, not paths), one run on a worker, and the tasks in a bounded window.

A job carries the program's text, the texts of the modules it imports (with how each import was
resolved) and its GBN file's text, so a worker on another machine links and runs it without reading
a file (no shared filesystem). Every executor (the local pool, a Dask cluster) runs a task with
`run_one`, so the same seed gives the same record wherever it runs.

Tasks are made as they are handed out (position p → job p // runs, run p % runs, its seed), and at
most `window` positions past the first unfinished one are out at a time: the records waiting to be
passed on in order are never more than that, whatever the number of runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import signal
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from dnpl.engine.options import RunOptions
from dnpl.experiments.signals import critical
from dnpl.experiments.sweep.records import RunRecord, run_seed

if TYPE_CHECKING:
    from dnpl.engine.lockstep import World
    from dnpl.gbn.model import GBN
    from dnpl.lang.modules import Linked
    from dnpl.rover.scene import Scene

# What a job carries of one import: (importer file, module name), (module file, identity, text) (`modules.ship`).
Shipped = tuple[tuple[str, str], tuple[str, str, str]]

CRASH_HOOK = "DNPL_SWEEP_CRASH_SEED_INDEX"  # test hook: the worker taking run i kills itself (SIGKILL)
Task = tuple[int, int, int, int]  # (position, job index, run index, seed)


@dataclass(frozen=True)
class Job:
    """A program to run many times, with everything a worker needs to run it and nothing it would have to read.

    `shipped`: ((importer file, module name), (module file, identity, text)) for every import
    (`dnpl.lang.modules.ship`); `gbn`: (path, text) of a rover program's GBN file, None for a pure program;
    `constants`: (name, value) of the top-level constants set on the parse (`Program.with_constants`); `keep`:
    the final variables a rover run's record keeps (a pure run's record keeps every numeric one); `scene`: a rover
    run's scene, read once from its `--scene` file (None: the default scene); `bags`: write each run as a ROS bag.
    """

    name: str
    text: str
    options: RunOptions
    shipped: tuple[Shipped, ...] = ()
    gbn: tuple[str, str] | None = None
    constants: tuple[tuple[str, float], ...] = ()
    keep: tuple[str, ...] = ()
    scene: Scene | None = None
    bags: BagFolder | None = None
    # identifies what a worker parses and links (so not the constants, set on the linked parse): its cache's key
    digest: str = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        h = hashlib.sha256(repr((self.name, self.text, self.options, self.shipped, self.gbn)).encode())
        object.__setattr__(self, "digest", h.hexdigest())

    def with_constants(self, values: Mapping[str, float]) -> Job:
        """The job with top-level constants set (on top of its own), e.g. a calibration round's thresholds; the names
        must be constants of the program (`dnpl.engine.constants.Constants.find`)."""
        merged = dict(self.constants) | {name: float(v) for name, v in values.items()}
        return dataclasses.replace(self, constants=tuple(merged.items()))

    @property
    def sources(self) -> dict[str, str]:
        """Every text of the job by its file name, for error carets."""
        return {self.name: self.text, **{file: text for _where, (file, _key, text) in self.shipped}}


@dataclass(frozen=True)
class BagFolder:
    """Where a sweep writes one ROS bag per run (`--bags DIR`): `run<i>-seed<seed>.<kind>` in `folder`, the index
    padded to `width` digits so the names sort in run order; `kind` 'mcap' or 'bag'; topics renamed by `remap`."""

    folder: str
    kind: str = "mcap"
    remap: tuple[tuple[str, str], ...] = ()
    width: int = 1

    def path(self, index: int, seed: int) -> str:
        return os.path.join(self.folder, f"run{index:0{self.width}d}-seed{seed}.{self.kind}")


_PREPARED: dict[str, tuple[Linked, GBN | None]] = {}  # job digest → (Linked, GBN or None), per worker process
_MAX_PREPARED = 64


def linked_job(job: Job) -> tuple[Linked, GBN | None]:
    """(Linked, GBN or None): the job linked from its shipped texts and its GBN parsed from its text, once per worker
    process, with the job's constants set on the linked parse."""
    from dnpl.engine.constants import with_constants

    got = _PREPARED.get(job.digest)
    if got is None:
        from dnpl.engine.run import link_program
        from dnpl.gbn.dag_files import read_network
        from dnpl.lang.runtime import ensure_recursion_limit

        ensure_recursion_limit()
        linked = link_program(job.name, job.text, job.sources, shipped=dict(job.shipped))
        got = (linked, read_network(*job.gbn) if job.gbn is not None else None)
        if len(_PREPARED) >= _MAX_PREPARED:
            _PREPARED.clear()
        _PREPARED[job.digest] = got
    linked, gbn = got
    return with_constants(linked, dict(job.constants)), gbn


def crash_index() -> int | None:
    crash = os.environ.get(CRASH_HOOK, "")
    return int(crash) if crash.strip().lstrip("-").isdigit() else None


def run_one(job: Job, index: int, seed: int, crash: int | None = None, world: World | None = None) -> RunRecord:
    """Run `index` of `job` with generator seed `seed`, as a record; an error is a record with the rendered error.

    `world`: the run's seat in a batch of runs stepped together (`dnpl.experiments.sweep.batched`)."""
    from dnpl.errors import DnplError, internal_error_text
    from dnpl.render import render_error

    if index == crash:
        os.kill(os.getpid(), signal.SIGKILL)
    try:
        from dnpl.engine.run import execute

        linked, gbn = linked_job(job)
        bags = job.bags
        result = execute(
            job.name,
            linked,
            job.options,
            seed,
            gbn=gbn,
            world=world,
            scene=job.scene,
            record=bags is not None,
            trajectory=False,  # the record keeps no trajectory
        )
        if bags is not None and result.session is not None:
            result.write_bag(bags.path(index, seed), dict(bags.remap))
        return RunRecord.from_result(index, result, job.keep)
    except DnplError as err:
        return RunRecord(index, seed, error=render_error(err, job.sources))
    except Exception as exc:  # a bug in dnpl: still one record with the seed, so it can be replayed
        return RunRecord(index, seed, error=internal_error_text(exc))


class Ordered:
    """Hands out the tasks of `jobs` × `runs` in order, takes their records in any order, and passes each record
    on to `release(job index, record)` in task order; `progress(done)` is told as records arrive.

    `take()` returns None while `window` tasks past the first unfinished one are out, so the records held
    waiting for an earlier one are at most `window`.
    """

    def __init__(
        self,
        jobs: int,
        runs: int,
        seed: int,
        release: Callable[[int, RunRecord], None],
        window: int,
        progress: Callable[[int], None] | None = None,
    ) -> None:
        self.total, self.runs, self.seed = jobs * runs, runs, seed
        self.release, self.window, self.progress = release, window, progress
        self.handed = 0  # tasks handed out
        self.passed = 0  # records passed on (the first unfinished task's position)
        self.arrived = 0
        self._held: dict[int, RunRecord] = {}

    @property
    def more(self) -> bool:
        """Are there tasks not handed out yet?"""
        return self.handed < self.total

    @property
    def held(self) -> int:
        return len(self._held)

    def take(self) -> Task | None:
        """The next task, or None (all handed out, or the window is full until an earlier record arrives)."""
        if self.handed >= self.total or self.handed >= self.passed + self.window:
            return None
        p = self.handed
        self.handed += 1
        j, i = divmod(p, self.runs)
        return (p, j, i, run_seed(self.seed, i))

    def put(self, position: int, record: RunRecord) -> None:
        if position < self.passed or position in self._held or position >= self.handed:
            return  # a duplicate (a task that ran twice) or a stray: the first record stands
        self._held[position] = record
        self.arrived += 1
        with critical():  # a record is in the summary and the rows, or in neither
            while self.passed in self._held:
                self.release(self.passed // self.runs, self._held[self.passed])
                del self._held[self.passed]
                self.passed += 1
        if self.progress is not None:
            self.progress(self.arrived)

    def drain(self) -> None:
        """Pass on the records still held (after an interruption: the tasks before them never finished)."""
        with critical():
            for p in sorted(self._held):
                self.release(p // self.runs, self._held.pop(p))
