"""The robustness report (`dnpl report`, `dnpl.report`): the grid of controllers × perturbations and its sweeps (`grid`),
what the numbers say (`findings`: differences with Newcombe intervals, tables, sentences computed from the numbers),
the figure of the differences (`plot`), and the checkpoint that lets an interrupted report resume (`checkpoint`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from dnpl.errors import Interrupted, check_on_interrupt
from dnpl.figures import DEFAULT_DPI, DPI
from dnpl.optionspec import check_value

__all__ = ["Report", "report"]


@dataclass
class Report:
    """A report's numbers: `meta` (seed, runs, controllers, perturbations, …) and `cells` (one dict per finished
    cell: rates with their 95 % intervals, the difference from its base, the command that reproduces it);
    `interrupted` when a signal stopped it (then only the finished cells), `paths` the files written."""

    meta: dict[str, Any]
    cells: list[dict[str, Any]] = field(repr=False)
    paths: list[Path] = field(default_factory=list)
    learning: dict[str, Any] | None = field(default=None, repr=False)  # the section "Learning from its own runs"

    @property
    def interrupted(self) -> bool:
        return bool(self.meta.get("interrupted"))

    @property
    def stopped_by(self) -> int | None:
        stopped = self.meta.get("stopped_by")
        return int(stopped) if stopped is not None else None

    def write(self, folder: str, dpi: int = DEFAULT_DPI) -> list[Path]:
        """report.md, report.json and differences.png (`dpi`, default 150) into `folder` (marked INTERRUPTED if it is)."""
        from dnpl.experiments.report.grid import write_report

        self.paths = write_report(folder, self.meta, self.cells, dpi, self.learning)
        return self.paths

    def __repr__(self) -> str:
        m = self.meta
        done = f"{len(self.cells)} of {m.get('cells', len(self.cells))} cells"
        return f"Report(runs={m['runs']}, seed={m['seed']}, {done}{', interrupted=True' if self.interrupted else ''})"


def default_programs() -> str:
    """`--programs` without a value: ./programs where there is one (a checkout), else the shipped programs."""
    from dnpl.shipped import CHECKOUT_PROGRAMS, programs_dir

    if os.path.isdir(CHECKOUT_PROGRAMS):
        return CHECKOUT_PROGRAMS
    return str(programs_dir())


def report(
    runs: int,
    seed: int | None = None,
    jobs: int | None = None,
    *,
    programs: str | None = None,
    output: str | None = None,
    scheduler: str | None = None,
    sources: dict[str, str] | None = None,
    note: Callable[[str], None] | None = None,
    progress: Callable[[int], Callable[[int], None]] | None = None,
    dpi: int = DEFAULT_DPI,
    on_interrupt: Literal["raise", "return"] = "raise",
    batch: int | None = None,
    learning: Callable[[dict[str, Any]], dict[str, Any] | None] | None = None,
) -> Report:
    """Sweep every controller of `programs` under every perturbation, `runs` runs per cell (`dnpl report`).

    `programs`: the folder of the controllers' programs (default: ./programs if there is one, else the shipped
    examples, `dnpl.examples`). With `output` (a folder) each finished cell is saved in DIR/checkpoint.json as it finishes, cells already
    there with the same programs, GBNs, options, seed and runs are not run again (`note(text)` is told), and
    the report (report.md, report.json, differences.png) is written at the end, the checkpoint then removed.
    Ctrl-C stops the sweeps: the report of the finished cells is written marked INTERRUPTED (with `output`) and
    `dnpl.Interrupted` raised with it as `partial` — or returned, with `on_interrupt="return"`.
    `progress(runs to do)` makes the progress callback; `dpi` the figure's resolution (default 150); `batch` the
    runs each worker steps together (as in `dnpl.sweep`). `learning(meta)`, called after a whole grid, returns the data of the section
    "Learning from its own runs" (`dnpl.experiments.learning.run_learning`, which `dnpl report` passes: it runs
    `dnpl adapt` and `dnpl optimize`, which the report's package does not import), or None for no section; it is
    not checkpointed.
    """
    from dnpl.experiments.report import grid
    from dnpl.experiments.report.checkpoint import Checkpoint

    check_on_interrupt(on_interrupt)
    dpi = check_value(DPI, dpi)
    programs = default_programs() if programs is None else programs
    checkpoint, outputs = None, []
    if output is not None:
        grid.check_output_folder(output)  # before the grid: a bad folder fails now, not after an hour
        # The folder is created when the first cell is saved; a folder not there yet holds no input to clash with.
        if os.path.isdir(output):
            outputs = [("-o", os.path.join(output, name)) for name in grid.WRITTEN]
        checkpoint = Checkpoint(output)
        if checkpoint.problem is not None and note is not None:
            note(f"not resuming from {checkpoint.path}: {checkpoint.problem}; it will be replaced")
    meta, cells = grid.run_grid(
        runs,
        seed,
        jobs,
        programs,
        sources=sources,
        scheduler=scheduler,
        outputs=outputs,
        checkpoint=checkpoint,
        note=note,
        progress_for=progress,
        batch=batch,
    )
    result = Report(meta, cells)
    if learning is not None and not result.interrupted:
        result.learning = learning(meta)
    if output is not None and (cells or not result.interrupted):
        result.write(output, dpi)
        if not result.interrupted and checkpoint is not None:
            checkpoint.remove()
    if result.interrupted and on_interrupt == "raise":
        assert result.stopped_by is not None
        raise Interrupted(result.stopped_by, result, f"dnpl.report stopped after {len(cells)} of {meta['cells']} cells")
    return result
