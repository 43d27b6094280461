"""The numbers of a sweep: the running summary of its records, updated in run order, and its text and JSON forms."""

from __future__ import annotations

import math
from typing import Any

from dnpl.experiments.intervals import wilson
from dnpl.experiments.sweep.records import RunRecord
from dnpl.experiments.sweep.running import FirstN, Quantiles
from dnpl.moments import RunningMoments

MAX_LISTED = 1000  # failed seeds and failed runs kept for the summary (their counts are exact)
MAX_LINES = 1000  # distinct printed lines counted one by one; further distinct lines are counted together


def moments(m: RunningMoments) -> dict[str, Any]:
    """{mean, std} as the JSON has them: None where there is no number (no runs; a std above 1.8e308)."""
    return {k: v if v is not None and math.isfinite(v) else None for k, v in (("mean", m.mean), ("std", m.std))}


class _Variable:
    """One final variable of a pure program over the runs: moments, quantiles, and the runs that left it ±inf/nan."""

    __slots__ = ("moments", "nonfinite", "quantiles", "runs")

    def __init__(self) -> None:
        self.runs = 0
        self.nonfinite = 0
        self.moments = RunningMoments()
        self.quantiles = Quantiles()

    def add(self, x: float) -> None:
        self.runs += 1
        if not math.isfinite(x):
            self.nonfinite += 1  # left out of its statistics (a quantile has no room for them), counted
            return
        self.moments.add(x)
        self.quantiles.add(x)

    def as_dict(self) -> dict[str, Any]:
        m, q = self.moments, self.quantiles
        return {
            "runs": self.runs,
            **moments(m),
            "min": m.min,
            "max": m.max,
            "q05": q.quantile(0.05),
            "q50": q.quantile(0.5),
            "q95": q.quantile(0.95),
            "nonfinite": self.nonfinite,
            "quantiles_exact": q.exact,
        }


class Summary:
    """A sweep's statistics, updated run by run in run order: its memory does not grow with the runs.

    Runs that failed to run are counted (the first `MAX_LISTED` kept with their seeds), not averaged.
    """

    def __init__(self, rover: bool) -> None:
        self.rover = rover
        self.completed = 0
        self.errors: FirstN[RunRecord] = FirstN(MAX_LISTED)  # RunRecords of runs that raised or whose worker died
        self.successes = self.collisions = 0
        self.not_judged = 0  # rover runs on a rover without ground truth: counted, not in the rates
        self.failed: FirstN[int] = FirstN(MAX_LISTED)  # seeds of failed parkings
        self.pose = (RunningMoments(), RunningMoments(), RunningMoments())  # longitudinal m, lateral m, heading rad
        self.sim_time = RunningMoments()
        self.variables: dict[str, _Variable] = {}
        self.lines: dict[str, int] = {}
        self.other_lines = 0  # prints of lines beyond the first MAX_LINES distinct ones

    def add(self, r: RunRecord) -> None:
        if r.error is not None:
            self.errors.add(r)
            return
        self.completed += 1
        if self.rover:
            if r.judged is False:
                self.not_judged += 1
                if r.sim_time is not None:
                    self.sim_time.add(r.sim_time)
                return
            self.successes += bool(r.success)
            self.collisions += bool(r.collision)
            if not r.success:
                self.failed.add(r.seed)
            if r.pose_error is not None:
                for m, v in zip(self.pose, r.pose_error):
                    m.add(v)
            if r.sim_time is not None:
                self.sim_time.add(r.sim_time)
            return
        for name, value in r.variables.items():
            var = self.variables.get(name)
            if var is None:
                var = self.variables[name] = _Variable()
            var.add(value)
        for line in r.output:
            if line in self.lines:
                self.lines[line] += 1
            elif len(self.lines) < MAX_LINES:
                self.lines[line] = 1
            else:
                self.other_lines += 1

    def stats(self) -> dict[str, Any]:
        """The statistics as `dnpl sweep --json` has them (rates over the runs that ran and were judged)."""
        n = self.completed
        out: dict[str, Any] = {"completed": n, "failed_to_run": self.errors.count}
        if self.rover:
            n -= self.not_judged
            ci, cci = wilson(self.successes, n), wilson(self.collisions, n)
            out.update(
                {
                    "successes": self.successes,
                    "success_rate": self.successes / n if n else None,
                    "ci95": list(ci) if ci else None,
                    "collisions": self.collisions,
                    "collision_rate": self.collisions / n if n else None,
                    "collision_ci95": list(cci) if cci else None,
                    "failed_parkings": self.failed.count,
                    "failed_seeds": list(self.failed.items),
                    "pose_error": {
                        name: moments(m) for name, m in zip(("longitudinal", "lateral", "heading"), self.pose)
                    },
                    "sim_time": moments(self.sim_time),
                    "not_judged": self.not_judged,
                }
            )
            return out
        out["variables"] = {name: self.variables[name].as_dict() for name in sorted(self.variables)}
        # Mean number of times per run the line was printed: for a program printing one line, the fraction of runs.
        ordered = sorted(self.lines.items(), key=lambda kv: (-kv[1], kv[0]))
        out["printed"] = {line: c / n for line, c in ordered}
        out["printed_other"] = self.other_lines / n if n else 0.0
        return out


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _num(x: float | None) -> str:
    return f"{'n/a':>11}" if x is None else f"{x:>11.6g}"


def format_summary(
    head: dict[str, Any], stats: dict[str, Any], errors: list[RunRecord], *, rover: bool, replay: str
) -> str:
    """The human summary printed by `dnpl sweep` (`errors`: the first runs that failed to run)."""
    where = f"{head['jobs']} job{'s' if head['jobs'] != 1 else ''}"
    if head.get("scheduler"):
        where = f"{head['jobs']} Dask worker{'s' if head['jobs'] != 1 else ''} ({head['scheduler']})"
    lines = [
        f"dnpl sweep: {head['program']}: {head['runs']} runs, seed {head['seed']}, {where}, {head['wall_time_s']:.1f} s"
        + (" (CLUSTER LOST)" if head.get("cluster_lost") else " (INTERRUPTED)" if head.get("interrupted") else "")
    ]
    n = stats["completed"]
    if rover:
        not_judged = stats.get("not_judged", 0)
        if not_judged:
            lines.append(
                f"not judged: {not_judged}/{n} runs (the rover reports no ground truth): left out of the rates"
            )
            n -= not_judged
        ci = stats["ci95"]
        ci_text = f" (95 % Wilson CI {_pct(ci[0])} – {_pct(ci[1])})" if ci else ""
        lines.append(f"success: {stats['successes']}/{n} = {_pct(stats['success_rate'])}{ci_text}")
        lines.append(f"collisions: {stats['collisions']}/{n} = {_pct(stats['collision_rate'])}")
        pe = stats["pose_error"]
        if n:
            deg = math.degrees
            lines.append(
                "final pose error, mean ± std: "
                f"longitudinal {pe['longitudinal']['mean']:+.3f} ± {pe['longitudinal']['std']:.3f} m, "
                f"lateral {pe['lateral']['mean']:+.3f} ± {pe['lateral']['std']:.3f} m, "
                f"heading {deg(pe['heading']['mean']):+.2f} ± {deg(pe['heading']['std']):.2f} deg"
            )
        failed, count = stats["failed_seeds"], stats["failed_parkings"]
        shown = ", ".join(str(s) for s in failed[:20])
        if count > 20:
            shown += f", … ({count - 20} more; " + (
                "see --json)" if count <= MAX_LISTED else "the first 1,000 in --json)"
            )
        lines.append(f"failed parkings: {count}" + (f"; seeds: {shown}" if count else ""))
    else:
        lines.append(f"runs completed: {n}")
        variables = stats["variables"]
        if variables:
            lines.append(
                f"{'variable':<16} {'runs':>9} {'mean':>11} {'std':>11} {'min':>11} {'q05':>11} {'q50':>11} "
                f"{'q95':>11} {'max':>11}"
            )
            for name, s in variables.items():
                lines.append(
                    f"{name:<16} {s['runs']:>9} "
                    + " ".join(_num(s[k]) for k in ("mean", "std", "min", "q05", "q50", "q95", "max"))
                )
            for name, s in variables.items():
                if s["nonfinite"]:
                    lines.append(f"  {name}: {s['nonfinite']} runs ended with ±inf or nan, left out of its statistics")
        printed = stats["printed"]
        if printed:
            lines.append("printed lines (times per run):")
            for i, (line, f) in enumerate(printed.items()):
                if i == 20:
                    lines.append(f"  … {len(printed) - 20} more distinct lines (see --json)")
                    break
                lines.append(f"  {f:8.4f}  {line}")
            if stats["printed_other"]:
                lines.append(f"  {stats['printed_other']:8.4f}  (other lines, beyond the first {MAX_LINES:,} distinct)")
    count = stats["failed_to_run"]
    lines.append(f"failed to run: {count}")
    for r in errors[:10]:
        lines.append(f"  run {r.index}, seed {r.seed}: {r.error.splitlines()[0] if r.error else ''}")
    if count > 10:
        lines.append(
            f"  … {count - 10} more (" + ("see --json)" if count <= MAX_LISTED else "the first 1,000 in --json)")
        )
    lines.append(f"replay run i: {replay}")
    return "\n".join(lines) + "\n"


def to_json(head: dict[str, Any], stats: dict[str, Any], errors: list[RunRecord]) -> dict[str, Any]:
    """The `--json` object: the sweep's header, its statistics, and the first runs that failed to run."""
    d = dict(head)
    d.update(stats)
    d["errors"] = [{"index": r.index, "seed": r.seed, "message": r.error} for r in errors]
    return d
