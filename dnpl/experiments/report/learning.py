"""The report's section "Learning from its own runs": its tables and findings, computed from the numbers of
`dnpl.experiments.learning.run_learning` and the grid's cells alone."""

from __future__ import annotations

import posixpath
from typing import Any

from dnpl.experiments.intervals import newcombe_difference
from dnpl.shipped import CHECKOUT_PROGRAMS

NOMINAL = "nominal"


def _pct(cell: dict[str, Any] | None) -> str:
    if cell is None or cell.get("success_rate") is None:
        return "—"
    lo, hi = cell["ci95"]
    return f"{100 * cell['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _diff(a: dict[str, Any] | None, b: dict[str, Any] | None) -> tuple[float, list[float]] | None:
    """a − b in points with Newcombe's interval (None when either is missing)."""
    if not a or not b or not a.get("runs") or not b.get("runs"):
        return None
    ci = newcombe_difference(a["successes"], a["runs"], b["successes"], b["runs"])
    if ci is None:
        return None
    return a["success_rate"] - b["success_rate"], list(ci)


def _diff_text(d: tuple[float, list[float]] | None) -> str:
    if d is None:
        return "—"
    value, (lo, hi) = d
    return f"{100 * value:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def _verdict(d: tuple[float, list[float]] | None, more: str, less: str, same: str) -> str:
    if d is None:
        return "cannot be compared (no runs)"
    lo, hi = d[1]
    return more if lo > 0 else less if hi < 0 else same


Cells = dict[tuple[str, str], dict[str, Any]]  # the grid's cells by (perturbation, controller)


def case_sentences(case: dict[str, Any], grid: Cells) -> list[str]:
    """What one case's numbers say: each learner against where it started, the two against each other, the price."""
    cond, cells = case["condition"], case["cells"]
    dnp0, classic0 = grid.get((cond, case["dnp"])), grid.get((cond, case["classic"]))
    adapted, tuned = cells.get(f"adapted {cond}"), cells.get(f"tuned {cond}")
    gain_a, gain_t = _diff(adapted, dnp0), _diff(tuned, classic0)
    between = _diff(adapted, tuned)
    out = [
        f"Under {cond}, the DNP adapted by dnpl adapt parks {_pct(adapted)} (it started as the {case['dnp']}, "
        f"{_pct(dnp0)}: {_diff_text(gain_a)} points, "
        + _verdict(gain_a, "more often", "less often", "no difference")
        + f"); the classic program tuned by dnpl optimize parks {_pct(tuned)} (the {case['classic']}: {_pct(classic0)}, "
        f"{_diff_text(gain_t)}, " + _verdict(gain_t, "more often", "less often", "no difference") + "). "
        f"The adapted DNP against the tuned classic program: {_diff_text(between)} points, "
        + _verdict(between, "the DNP parks more often", "the classic program parks more often", "no difference")
        + "."
    ]
    price_a = _diff(cells.get(f"adapted {NOMINAL}"), grid.get((NOMINAL, case["dnp"])))
    price_t = _diff(cells.get(f"tuned {NOMINAL}"), grid.get((NOMINAL, case["classic"])))
    out.append(
        f"Nominally the adapted DNP parks {_pct(cells.get(f'adapted {NOMINAL}'))} ({_diff_text(price_a)} points from "
        f"the {case['dnp']}: "
        + _verdict(price_a, "more often", "less often", "no difference")
        + "), the tuned classic "
        f"program {_pct(cells.get(f'tuned {NOMINAL}'))} ({_diff_text(price_t)} from the {case['classic']}: "
        + _verdict(price_t, "more often", "less often", "no difference")
        + ")."
    )
    return out


def learning_markdown(
    learning: dict[str, Any], results: list[dict[str, Any]], programs: str = CHECKOUT_PROGRAMS
) -> str:
    """The report's section: the budgets, a table per case (round by round, then the measurements), the findings.
    `programs`: the report's programs folder (--programs DIR as given); the checkout's `programs` holds the shipped
    GBNs, whose demonstrations the section names."""
    grid: Cells = {(r["perturbation"], r["controller"]): r for r in results}
    R, N, E = learning["rounds"], learning["rounds_runs"], learning["evaluations"]
    if programs == CHECKOUT_PROGRAMS:
        gbns = (
            "The demonstrations behind the GBNs are the shipped ones: `programs/parking.gbn.csv` from 200 nominal "
            "expert runs, `programs/parking_state.gbn.csv` from 200 expert runs under a start error 0.05 (no sonar), "
            "their motions and sensed states recorded on the true pose (docs/development.md's regeneration block)."
        )
    else:
        gbns = (
            f"The GBNs are those of the programs folder: `{posixpath.join(programs, 'parking.gbn.csv')}` and "
            f"`{posixpath.join(programs, 'parking_state.gbn.csv')}`."
        )
    parts = [
        "## Learning from its own runs",
        "",
        f"Budget per condition: {R} rounds × {N} runs for `dnpl adapt` (the DNP's GBN updated from its parked runs, "
        f"the current GBN the normal–Wishart prior), {E} evaluations × {learning['optimize_runs']} runs for "
        "`dnpl optimize --maximize success` over the classic program's move thresholds (Nelder–Mead, the same "
        f"search seeds at every evaluation). Both learn on sweep seeds of their own; the results are measured with "
        f"the report's {learning['runs']} seeds (paired with the grid's cells). {gbns}",
        "",
    ]
    for case in learning["cases"]:
        cond = case["condition"]
        parts += [
            f"### {cond}"
            + (" (" + ", ".join(f"{k}={v}" for k, v in case["options"].items()) + ")" if case["options"] else ""),
            "",
            f"`{case['dnp_program']}` adapted (prior weight {case['prior_weight']:g}) and `{case['classic_program']}` "
            f"tuned over {', '.join(case['params'])}; learning seeds {case['learn_seed']}.",
            "",
            "| runs so far | DNP: round's runs parked (95 % Wilson) | classic: best so far on its search seeds |",
            "|---|---|---|",
        ]
        evaluations = case["evaluations"]
        for r in case["rounds"]:
            used = r["round"] * N
            k = min(len(evaluations), used // learning["optimize_runs"])
            best = f"{100 * evaluations[k - 1]['best_so_far']:.1f} % ({k} evaluations)" if k else "—"
            parts.append(f"| {used} | {_pct(r)} | {best} |")
        cells = case["cells"]
        parts += [
            "",
            "| measured on the report's seeds | under " + cond + " | nominal |",
            "|---|---|---|",
            f"| {case['dnp']} (the start) | {_pct(grid.get((cond, case['dnp'])))} | {_pct(grid.get((NOMINAL, case['dnp'])))} |",
            f"| DNP adapted by dnpl adapt | {_pct(cells.get(f'adapted {cond}'))} | {_pct(cells.get(f'adapted {NOMINAL}'))} |",
            f"| {case['classic']} (the start) | {_pct(grid.get((cond, case['classic'])))} | {_pct(grid.get((NOMINAL, case['classic'])))} |",
            f"| classic tuned by dnpl optimize | {_pct(cells.get(f'tuned {cond}'))} | {_pct(cells.get(f'tuned {NOMINAL}'))} |",
            "",
            *case_sentences(case, grid),
            "",
        ]
    return "\n".join(parts)
