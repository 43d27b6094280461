"""The robustness report: sweep every controller under every perturbation; report.md, report.json, differences.png.

The grid is data: CONTROLLERS (a program, its GBN, its run options, the conditions it runs under and the
controllers it is compared with) × CONDITIONS (nominal, or a perturbation of the simulated world: run options).
Every cell is one `dnpl sweep` with the report's seed, so each can be reproduced alone with the command printed
beside it, and run i of every cell has the same seed, so two cells pair run for run; all cells share one pool of
workers, and the same seed gives the same numbers whatever the number of jobs. The first controller, the DNP, is
the reference; every other controller's success rate is compared with the DNP's and the calibrated DNP's (or, with
the sonar, theirs with the sonar) under the same perturbation (`dnpl.experiments.report.differences`).
"""

from __future__ import annotations

import datetime
import os
import platform
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dnpl.errors import InputError, StaticError
from dnpl.figures import DEFAULT_DPI
from dnpl.shipped import CHECKOUT_PROGRAMS

if TYPE_CHECKING:
    from dnpl.engine.run import Program
    from dnpl.experiments.report.checkpoint import Checkpoint

# The GBN every controller runs with: learned from the expert's demonstrations (the README's regeneration commands).
GBN = "parking.gbn.csv"


@dataclass(frozen=True)
class Controller:
    """A column of the grid: a program of --programs DIR, the GBN it runs with (a file of the same folder: a new
    controller names one, it needs no copy beside its program) and its run options (keywords of Program.run)."""

    title: str
    program: str
    about: str  # one line for the report's legend
    options: dict[str, Any] = field(default_factory=dict)
    only: tuple[str, ...] | None = None  # the conditions it runs under (titles); None: every one
    # the controllers its differences are from, the main one first (a title or several); None: the reference
    against: str | tuple[str, ...] | None = None
    gbn: str = GBN

    def runs_under(self, condition: Condition) -> bool:
        if condition.needs_sonar and not self.options.get("sonar"):
            return False
        return self.only is None or condition.title in self.only

    @property
    def bases(self) -> tuple[str, ...]:
        """The controllers its differences are from, the main one first."""
        if self.against is None:
            return () if self.title == REFERENCE else (REFERENCE,)
        return (self.against,) if isinstance(self.against, str) else self.against


@dataclass(frozen=True)
class Condition:
    """A row of the grid (the report calls it a perturbation): run options that perturb the simulated world (none:
    nominal), and what the sensors see of it. The simulator's own `dnpl.rover.robot.Perturbation` is what the
    options become in a run."""

    title: str
    options: dict[str, Any]
    seen: str  # what the rover's sensors see of it (physics, true whatever the runs show)
    needs_sonar: bool = False  # a world of the sonar rings (their beam, their surfaces): run with the sonar only


# Under part of l1 only: the first reverse runs along y = 1.05 from x = 2.00 to ≈ 1.34; the rectangle
# holds 0.25 m of it and no other motion (α1 turns at x ≈ 1.34, the diagonal leaves towards the spot).
# At slip 0.2 l1 really ends ≈ 5 cm short of where the estimate puts it (measured, 50 runs: DNP 42 %,
# classic 84 %; at 0.3 both parked under 10 %, which tells nothing apart).
SLIP_PATCH = (1.55, 0.80, 1.80, 1.30)
# The rows with sonar: nominal, and what encoders, accelerometer and gyro cannot observe (issue: sonar).
SONAR_ROWS = (
    "nominal",
    "slip patch 0.2 under l1",
    "slip 0.05 (whole floor)",
    "slip 0.10 (whole floor)",
    "start error 0.05",
)
# A sonar world the filter's model does not follow (issue 19): the world's beam twice the model's 15° (cast with 9
# rays), or smooth surfaces that echo a ray only within 30° of their normal (beyond: a late echo after one bounce,
# or none). 30° is our choice: no source gives a figure for painted car bodies and a curb at 50 kHz. Nominal and
# under whole-floor slip 0.10, where the matched sonar made the most difference.
BEAM_30 = {"sonar_beam": 30.0}
SPECULAR_30 = {"sonar_incidence": 30.0}
MISMATCH_ROWS = (
    "sonar world beam 30°",
    "sonar world specular beyond 30°",
    "slip 0.10, sonar world beam 30°",
    "slip 0.10, sonar world specular beyond 30°",
)
# The controllers' bases: the DNP and the calibrated DNP (without sonar), and the same two with the sonar.
CALIBRATED = "DNP (calibrated)"
DNP_BASES = ("DNP", CALIBRATED)
SONAR_BASES = ("DNP + sonar", "DNP (calibrated) + sonar")

CONTROLLERS = [
    Controller(
        "DNP",
        "parking.dnp",
        "Listing 1 on seven motions: nwhile loops on targets sampled from the GBN, resampled after every motion",
    ),
    Controller(
        CALIBRATED,
        "parking_calibrated.dnp",
        "parking.dnp with an offset added to every target, calibrated by `dnpl calibrate` so that its mean "
        "executed motions are the GBN's means (the loops and the resampling untouched)",
        against="DNP",
    ),
    Controller(
        "DNP, crisp loops",
        "parking_crisp.dnp",
        "parking.dnp with `while` instead of `nwhile`: the same sampled and resampled targets, crisp stops",
        against=DNP_BASES,
    ),
    Controller(
        "DNP without resampling",
        "parking_noresample.dnp",
        "parking.dnp with nextMotion() instead of updateTargetLocations(): the same sampled start, never resampled",
        against=DNP_BASES,
    ),
    Controller(
        "classic (calibrated)",
        "parking_classic.dnp",
        "crisp while loops on fixed thresholds calibrated so that its mean executed motions are the GBN's means",
        against=DNP_BASES,
    ),
    Controller(
        "classic at the means",
        "parking_classic_means.dnp",
        "the same program with every threshold at the GBN's mean (the expert's overshoot counted twice)",
        against=DNP_BASES,
    ),
    Controller(
        "replan",
        "parking_replan.dnp",
        "crisp loops, each motion planned from the pose estimate with the expert's geometry and mean preferences",
        against=DNP_BASES,
    ),
    Controller(
        "DNP, encoders only",
        "parking.dnp",
        "parking.dnp with --no-fusion (dead reckoning)",
        {"fusion": False},
        against=DNP_BASES,
    ),
    # With the P3-AT's sonar rings fused (`--sonar`, outliers at the default rate), under what the other sensors
    # cannot see, and in sonar worlds the filter's model does not follow: does the DNP adapt once slip and a start
    # error are observable? The others with sonar are compared with the DNP and the calibrated DNP with sonar, those
    # two with themselves without.
    Controller(
        "DNP + sonar",
        "parking.dnp",
        "parking.dnp with --sonar: the UKF also fuses the 16 sonar ranges",
        {"sonar": True},
        only=SONAR_ROWS + MISMATCH_ROWS,
        against="DNP",
    ),
    Controller(
        "DNP (calibrated) + sonar",
        "parking_calibrated.dnp",
        "the calibrated DNP with --sonar",
        {"sonar": True},
        only=SONAR_ROWS + MISMATCH_ROWS,
        against=("DNP + sonar", CALIBRATED),
    ),
    Controller(
        "DNP, crisp loops + sonar",
        "parking_crisp.dnp",
        "the DNP with crisp loops, with --sonar",
        {"sonar": True},
        only=SONAR_ROWS,
        against=SONAR_BASES,
    ),
    Controller(
        "classic + sonar",
        "parking_classic.dnp",
        "the calibrated classic program with --sonar",
        {"sonar": True},
        only=SONAR_ROWS + MISMATCH_ROWS,
        against=SONAR_BASES,
    ),
    Controller(
        "replan + sonar",
        "parking_replan.dnp",
        "the replanning program with --sonar: it aims at the spot's coordinates",
        {"sonar": True},
        only=SONAR_ROWS + MISMATCH_ROWS,
        against=SONAR_BASES,
    ),
    # Listing 1 on a GBN that also holds the sensed pose (issue 21): the resampling conditioned on what the estimate
    # knows of where the rover is, not only on the executed values; with the sonar the estimate knows a start error.
    Controller(
        "DNP with state nodes",
        "parking_state.dnp",
        "Listing 1 on a GBN with state nodes: the remaining targets resampled given every executed value and every "
        "pose sensed at a motion boundary (the estimate, in the spot's frame)",
        gbn="parking_state.gbn.csv",
    ),
    Controller(
        "DNP with state nodes + sonar",
        "parking_state.dnp",
        "the same with --sonar: the sensed poses are the sonar-corrected estimate (differences from the DNP + sonar)",
        {"sonar": True},
        only=SONAR_ROWS,
        against="DNP + sonar",
        gbn="parking_state.gbn.csv",
    ),
]
REFERENCE = CONTROLLERS[0].title

MISMATCH_SEEN = "the sonar's readings are not what the filter's model expects (beam, surfaces)"
CONDITIONS = [
    Condition("nominal", {}, "—"),
    Condition("actuator noise 0.05", {"actuator_noise": 0.05}, "yes: the encoders count what the wheels do"),
    Condition("actuator noise 0.10", {"actuator_noise": 0.1}, "yes: the encoders count what the wheels do"),
    Condition("turn skid 0.2", {"turn_skid": 0.2}, "yes: the gyro measures the true rotation"),
    Condition(
        "slip patch 0.2 under l1",
        {"slip": 0.2, "slip_patch": SLIP_PATCH},
        "no: the encoders count wheel turns, not ground travel (the sonar sees it)",
    ),
    Condition(
        "slip 0.05 (whole floor)",
        {"slip": 0.05},
        "no: the encoders count wheel turns, not ground travel (the sonar sees it)",
    ),
    Condition(
        "slip 0.10 (whole floor)",
        {"slip": 0.1},
        "no: the encoders count wheel turns, not ground travel (the sonar sees it)",
    ),
    Condition("gyro bias 0.01 rad/s", {"gyro_bias": 0.01}, "partly: learned at rest, integrated while moving"),
    Condition("start error 0.05", {"start_noise": 0.05}, "no: only the sonar measures the absolute pose"),
    Condition("stop error 0.01 m", {"stop_error": 0.01}, "yes: the encoders and the IMU see the wheels run on"),
    Condition("stop error 0.02 m", {"stop_error": 0.02}, "yes: the encoders and the IMU see the wheels run on"),
    Condition("wheel scale +0.03", {"wheel_scale": 0.03}, "partly: the encoders are 3 % off, the gyro is not"),
    Condition("wheel scale -0.03", {"wheel_scale": -0.03}, "partly: the encoders are 3 % off, the gyro is not"),
    Condition("sonar world beam 30°", BEAM_30, MISMATCH_SEEN, needs_sonar=True),
    Condition("sonar world specular beyond 30°", SPECULAR_30, MISMATCH_SEEN, needs_sonar=True),
    Condition("slip 0.10, sonar world beam 30°", {"slip": 0.1, **BEAM_30}, MISMATCH_SEEN, needs_sonar=True),
    Condition(
        "slip 0.10, sonar world specular beyond 30°", {"slip": 0.1, **SPECULAR_30}, MISMATCH_SEEN, needs_sonar=True
    ),
]


def cells(
    controllers: Sequence[Controller] | None = None, conditions: Sequence[Condition] | None = None
) -> list[tuple[Controller, Condition]]:
    """The grid's cells in order: every controller under every condition it runs under."""
    controllers = CONTROLLERS if controllers is None else controllers
    conditions = CONDITIONS if conditions is None else conditions
    return [(c, p) for c in controllers for p in conditions if c.runs_under(p)]


def check_programs(programs: str) -> None:
    """Every controller's program and GBN is in the folder (before anything runs or is written)."""
    for c in CONTROLLERS:
        for name in (c.program, c.gbn):
            path = Path(programs) / name
            if not path.is_file():
                what = "program" if name == c.program else "GBN"
                raise InputError(
                    f"no {path}: the {what} of the controller '{c.title}' is not in the programs folder {programs}",
                    notes=[
                        "the folder (--programs DIR; default ./programs if there is one, else the shipped programs) "
                        "holds every controller's program and GBN: docs/robustness.md's table"
                    ],
                )


def require_rover(program: Program, path: str, title: str) -> None:
    """A controller's program parks the rover: one that calls no rover builtin is refused, named (a StaticError)."""
    from dnpl.engine.run import uses_rover

    if not uses_rover(program.linked):
        raise StaticError(
            f"{path}: the program calls no rover builtin; the report's controller '{title}' parks the rover",
            notes=["every program of the programs folder (--programs DIR) drives the rover (moving(), getPose(), …)"],
        )


def check_output_folder(folder: str) -> None:
    """The report can be written into `folder` (or the folder can be made): checked before the grid runs,
    so that a bad -o fails in a second, not after the whole grid. Nothing is created here. Another user's
    symlink in a shared folder on the way is refused (`dnpl.outpath`), as for every output."""
    from dnpl.outpath import refuse_planted_links

    if folder == "":
        raise InputError("-o '': an empty name names no folder")
    refuse_planted_links(folder)
    path = Path(folder)
    if path.exists():
        if not path.is_dir():
            raise InputError(f"-o {folder}: it is a file, not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise InputError(f"-o {folder}: the folder is not writable")
        return
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"-o {folder}: cannot create it, {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"-o {folder}: cannot create it, {parent} is not writable")


REPORT_FILES = ("report.md", "report.json", "differences.png")  # what `write_report` writes into the folder
WRITTEN = (*REPORT_FILES, "checkpoint.json")  # and the checkpoint beside them while the grid runs


def run_grid(
    runs: int,
    seed: int | None,
    jobs: int | None,
    programs: str,
    progress: Callable[[int], None] | None = None,
    sources: dict[str, str] | None = None,
    scheduler: str | None = None,
    outputs: Iterable[tuple[str, str | None]] = (),
    batch: int | None = None,
    checkpoint: Checkpoint | None = None,
    note: Callable[[str], None] | None = None,
    progress_for: Callable[[int], Callable[[int], None]] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Sweep every cell with `runs` runs and the sweep seed `seed` (None: a fresh one), all cells over one pool
    (or one Dask cluster: `scheduler`; `batch` runs stepped together per worker, as in `dnpl.sweep`).

    Returns (meta, one result dict per finished cell). `sources` (a dict) receives the programs' texts, for error
    carets. `outputs` (flag, path) are checked against every file the grid reads before any run starts.
    `checkpoint` (`checkpoint.Checkpoint`): cells whose fingerprint it holds are taken from it, not run (without
    `seed`, the checkpoint's seed is used), and every cell finished is saved into it; `note(text)` is told what was
    resumed. `progress_for(runs to do)` makes the progress callback once that number is known. A stopping
    signal ends the sweeps: meta's `interrupted` is then True (`stopped_by` the signal) and only the finished
    cells are returned.
    """
    from dnpl import __version__
    from dnpl.engine.options import RunOptions
    from dnpl.engine.run import load
    from dnpl.experiments.report.checkpoint import fingerprint
    from dnpl.experiments.report.differences import add_differences
    from dnpl.experiments.sweep import RUNS, check_batch, check_executor, prepare, sweep_cells, sweep_command
    from dnpl.fileio import refuse_clobbering
    from dnpl.optionspec import SEED, check_value
    from dnpl.rng import fresh_seed

    runs, (jobs, scheduler) = check_value(RUNS, runs), check_executor(jobs, scheduler)
    batch = check_batch(batch)
    if seed is None and checkpoint is not None and checkpoint.seed is not None:
        seed = checkpoint.seed
        if note is not None:
            note(f"no --seed: the seed of {checkpoint.path}, {seed}")
    seed = fresh_seed() if seed is None else check_value(SEED, seed)
    check_programs(programs)
    grid = cells()
    loaded: dict[str, Program] = {}
    jobs_ = []
    inputs = []
    for c, p in grid:
        path = os.path.join(programs, c.program)
        if path not in loaded:
            loaded[path] = load(path, sources=sources)
            require_rover(loaded[path], path, c.title)
        options = RunOptions.from_keywords(gbn=os.path.join(programs, c.gbn), **c.options, **p.options)
        job, _rover = prepare(loaded[path], options)
        jobs_.append(job)
        inputs += loaded[path].inputs(options)
    refuse_clobbering(outputs, inputs)
    keys = [fingerprint(job, runs, seed) for job in jobs_]
    found: list[dict[str, Any] | None] = [checkpoint.stats(k) if checkpoint else None for k in keys]
    todo = [i for i, st in enumerate(found) if st is None]
    if checkpoint is not None and note is not None and len(todo) < len(grid):
        note(
            f"resuming from {checkpoint.path}: {len(grid) - len(todo)} of {len(grid)} cells done with the same "
            f"programs, GBNs, options, seed and runs; {len(todo)} to run"
        )

    def finished(j: int, stats: dict[str, Any]) -> None:
        i = todo[j]
        if checkpoint is not None:
            c, p = grid[i]
            checkpoint.save(keys[i], seed, {"controller": c.title, "perturbation": p.title, "stats": stats})

    start = time.monotonic()
    workers, stopped = jobs or os.cpu_count() or 1, None
    if todo:
        bar = progress_for(runs * len(todo)) if progress_for is not None else progress
        workers, ran, stopped = sweep_cells([jobs_[i] for i in todo], runs, seed, jobs, scheduler, bar, finished, batch)
        for i, st in zip(todo, ran):
            found[i] = st
    wall = time.monotonic() - start
    results = []
    for (c, p), job, stats in zip(grid, jobs_, found):
        if stats is not None:
            results.append(
                {
                    "controller": c.title,
                    "perturbation": p.title,
                    "runs": runs,
                    "command": sweep_command(job, runs, seed),
                }
                | stats
            )
    add_differences(results, REFERENCE, {c.title: c.bases for c in CONTROLLERS})
    meta = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "version": __version__,
        "python": platform.python_version(),
        "seed": seed,
        "runs": runs,
        "jobs": workers,
        "batch": batch,
        "scheduler": scheduler,
        "wall_time_s": wall,
        "reference": REFERENCE,
        "controllers": [
            {
                "title": c.title,
                "program": c.program,
                "gbn": c.gbn,
                "about": c.about,
                "options": c.options,
                "only": [p.title for p in CONDITIONS if c.runs_under(p)],
                "against": list(c.bases),
            }
            for c in CONTROLLERS
        ],
        "perturbations": [{"title": p.title, "options": p.options, "seen": p.seen} for p in CONDITIONS],
        "cells": len(grid),
        "resumed": len(grid) - len(todo),
        "interrupted": stopped is not None and len(results) < len(grid),  # a signal after the last run: whole
        "stopped_by": stopped if len(results) < len(grid) else None,
    }
    if programs != CHECKOUT_PROGRAMS:
        meta["programs"] = programs  # the folder as given, which report.md names (the checkout's: no key, as before)
    return meta, results


def write_report(
    folder: str,
    meta: dict[str, Any],
    results: list[dict[str, Any]],
    dpi: int = DEFAULT_DPI,
    learning: dict[str, Any] | None = None,
) -> list[Path]:
    """Write report.md, report.json and differences.png (at `dpi`) into `folder` (created if need be), each
    atomically; with `learning` (`dnpl.experiments.learning.run_learning`) its section is in both."""
    from dnpl import jsonout
    from dnpl.experiments.report.markdown import render_markdown
    from dnpl.experiments.report.plot import plot_differences
    from dnpl.fileio import atomic_write_text
    from dnpl.outpath import refuse_planted_links

    out = Path(folder)
    refuse_planted_links(folder)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create '{out}': {exc.strerror or exc}") from None
    paths = [out / name for name in REPORT_FILES]
    text = render_markdown(meta, results)
    report: dict[str, Any] = {"meta": meta, "cells": results}
    if learning is not None:
        from dnpl.experiments.report.learning import learning_markdown

        text += "\n" + learning_markdown(learning, results, meta.get("programs", CHECKOUT_PROGRAMS))
        report["learning"] = learning
    atomic_write_text(str(paths[0]), text)
    atomic_write_text(str(paths[1]), jsonout.dumps(report, indent=1) + "\n")
    plot_differences(str(paths[2]), meta, results, dpi)
    return paths
