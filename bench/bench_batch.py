"""Benchmark of `--batch K`: runs/s of parking.dnp sweeps stepped one run at a time against K runs in lockstep.

In one command, one worker process, the same seeds: a sweep of programs/parking.dnp at `--batch 1` and at each K
of --batch (default 16, 64 and 256), without and with --sonar, then (with --report N) the report's whole grid at
N runs a cell at `--batch 1` and at the default K. Each sweep is timed --repeats times, the Ks interleaved so a
change of load hits them alike; the best wall and the best CPU time count (on a loaded machine the wall time
measures the neighbours; the CPU time of the process and its worker is the work done). The records must be the
same whatever K (exit status 1 if not); the ratio to `--batch 1` is printed beside each figure, with the load
average. The report line also gives the wall time `dnpl report --runs 200` would take on all cores of an idle
machine, scaled from the measured grid's CPU time (an estimate, said so).
Targets (issue 24): parking ≥ 10× the runs/s of --batch 1, with --sonar ≥ 5×; the report under 5 minutes.

Run: nice -n 10 .venv/bin/python bench/bench_batch.py [--runs 256,1024] [--batch 16,64,256] [--report 4]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import dnpl
from dnpl.engine.options import RunOptions
from dnpl.experiments.report.grid import run_grid
from dnpl.experiments.sweep import DEFAULT_BATCH, execute, prepare
from dnpl.experiments.sweep.records import RunRecord

ROOT = Path(__file__).resolve().parent.parent
PROGRAM = ROOT / "programs" / "parking.dnp"
SEED = 2024
TARGETS = {False: 10.0, True: 5.0}  # --sonar → the runs/s ratio the issue asks of the default K
REPORT_RUNS, REPORT_LIMIT_S = 200, 300.0


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def cpu() -> float:
    """CPU seconds of this process and its finished children (the sweep's worker)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def timed(run: Callable[[], Any]) -> tuple[float, float, Any]:
    """(wall s, CPU s, result) of run()."""
    wall, used = time.perf_counter(), cpu()
    got = run()
    return time.perf_counter() - wall, cpu() - used, got


def sweep_records(job: Any, runs: int, batch: int) -> list[RunRecord]:
    records: list[RunRecord] = []
    execute([job], runs, SEED, 1, None, lambda _j, r: records.append(r), None, batch)
    return records


Best = dict[int, tuple[float, float]]  # K → (best wall s, best CPU s)


def best_of(repeats: int, batches: list[int], run: Callable[[int], Any]) -> tuple[Best, dict[int, Any]]:
    """The best wall and CPU time of each K over `repeats` rounds (the Ks interleaved) and each K's results."""
    best: Best = {}
    results: dict[int, Any] = {}
    for _ in range(repeats):
        for k in batches:
            wall, used, got = timed(partial(run, k))
            old = best.get(k, (wall, used))
            best[k] = (min(old[0], wall), min(old[1], used))
            results[k] = got
    return best, results


def rates(runs: int, best: Best, k: int) -> str:
    """Runs/s of K in wall and CPU time, each with its ratio to K = 1."""
    (wall, used), (wall1, used1) = best[k], best[1]
    return (
        f"{runs / wall:7.2f} runs/s wall (× {wall1 / wall:5.2f}), "
        f"{runs / used:7.2f} runs per CPU s (× {used1 / used:5.2f} of --batch 1)"
    )


def parking(runs: int, batches: list[int], repeats: int, sonar: bool) -> int:
    job, _ = prepare(dnpl.load(PROGRAM), RunOptions.from_keywords(None, sonar=sonar))
    best, records = best_of(repeats, [1, *batches], lambda k: sweep_records(job, runs, k))
    name = "parking --sonar" if sonar else "parking"
    status = 0
    print(f"{name}: {runs} runs, 1 job, best of {repeats}; load average after: {load()}")
    for k in [1, *batches]:
        target = f" (target ≥ {TARGETS[sonar]:g}×)" if k == DEFAULT_BATCH else ""
        print(f"  --batch {k:>4}: {rates(runs, best, k)}{target}")
        if records[k] != records[1]:
            print(f"FAIL: the records of --batch {k} differ from --batch 1")
            status = 1
    return status


def report(runs: int, repeats: int, jobs: int) -> int:
    def cells(k: int) -> list[dict[str, Any]]:
        results = run_grid(runs, SEED, 1, str(ROOT / "programs"), batch=k)[1]
        for cell in results:
            cell.pop("wall_time_s", None)
        return results

    batches = [1, DEFAULT_BATCH]
    best, results = best_of(repeats, batches, cells)
    total = len(results[1]) * runs
    print(f"report grid: {len(results[1])} cells × {runs} runs, 1 job, best of {repeats}; load average: {load()}")
    for k in batches:
        estimate = len(results[1]) * REPORT_RUNS * best[k][1] / total / jobs
        print(
            f"  --batch {k:>4}: {rates(total, best, k)}; `dnpl report --runs {REPORT_RUNS}` on {jobs} idle "
            f"cores ≈ {estimate:.0f} s (scaled from the CPU time, an estimate; limit {REPORT_LIMIT_S:.0f} s)"
        )
    if results[DEFAULT_BATCH] != results[1]:
        print("FAIL: the report's cells differ between --batch 1 and the default")
        return 1
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument(
        "--runs",
        default="256",
        help="runs of each parking sweep, comma-separated (e.g. 256,1024: a sweep that refills its batches too; 0: none)",
    )
    ap.add_argument("--batch", default="16,64,256", help="the Ks compared with --batch 1 (comma-separated)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--report", type=int, default=0, metavar="N", help="also the report's grid at N runs a cell")
    ap.add_argument("--no-sonar", action="store_true", help="skip the --sonar sweeps")
    opts = ap.parse_args()
    batches = [int(k) for k in opts.batch.split(",") if int(k) != 1]
    print(f"cores: {os.cpu_count()}, default K: {DEFAULT_BATCH}, load average before: {load()}")
    status = 0
    sizes = [int(n) for n in opts.runs.split(",") if int(n) > 0]  # --runs 0: the report's grid alone
    for sonar in (False, True)[: 1 if opts.no_sonar else 2]:
        for runs in sizes:
            status |= parking(runs, batches, opts.repeats, sonar)
    if opts.report:
        status |= report(opts.report, opts.repeats, os.cpu_count() or 1)
    return status


if __name__ == "__main__":
    sys.exit(main())
