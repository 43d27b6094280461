"""The rover study of docs/optimize.md: design by optimisation against learning from demonstrations, under slip.

Usage: python bench/optimize_rover.py TUNED_CLASSIC.dnp TUNED_DNP.dnp [--runs 200] [--seed 2] [--demos 200] [--jobs 2]

`dnpl optimize` (the commands in docs/optimize.md) tunes the thresholds of docs/optimize/parking_classic_t.dnp
and the target offsets of docs/optimize/parking_offsets.dnp for success under whole-floor slip 0.10, and
measures each start and optimum again on fresh seeds (sweep seed 2, 200 runs). This script measures, on the
same seeds, what the optimisation is compared with and what it costs:

1. learning from demonstrations given the perturbation: `dnpl expert`'s demonstrations recorded on a rover
   under the same slip (the expert watches the true pose, as always), learned into a GBN (`dnpl learn`), and
   parking.dnp run with that GBN under the slip;
2. the tuned programs without the slip (nominal), beside the programs they were tuned from: the price of the
   design when the perturbation is absent.

Every figure is a success count over the same seeds with its 95 % Wilson interval (the baseline of each row is
measured in the same command).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import dnpl
from dnpl.experiments.expert import PLANS, demonstrations
from dnpl.gbn.files import format_traces, read_traces, write_gbn
from dnpl.gbn.learn import learn
from dnpl.rng import Rng
from dnpl.rover.robot import Perturbation
from dnpl.rover.scene import default_scene

ROOT = Path(__file__).resolve().parent.parent
GBN = str(ROOT / "programs" / "parking.gbn.csv")
SLIP = 0.1


def rate(label: str, program: str, runs: int, seed: int, jobs: int, **options) -> None:
    s = dnpl.sweep(dnpl.load(program), runs=runs, seed=seed, jobs=jobs, **options)
    lo, hi = s.ci95
    print(f"| {label} | {s.successes}/{s.completed} = {100 * s.success_rate:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] |")
    sys.stdout.flush()


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("classic")
    ap.add_argument("dnp")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--demos", type=int, default=200)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    good, failed, _timed_out = demonstrations(Rng(1), a.demos, default_scene(), perturbation=Perturbation(slip=SLIP))
    print(f"expert under slip {SLIP:g}: {len(good)} demonstrations, {failed} failed attempts left out")
    with tempfile.TemporaryDirectory() as tmp:
        traces = os.path.join(tmp, "slip.traces.csv")
        Path(traces).write_text(format_traces(PLANS[7], [d.values for d in good]), encoding="utf-8")
        slip_gbn = os.path.join(tmp, "slip.gbn.csv")
        write_gbn(slip_gbn, learn(read_traces(traces)))
        print(f"\n| program, slip {SLIP:g}, sweep seed {a.seed} | parked |\n|---|---|")
        rate("parking.dnp, GBN learned from nominal demonstrations", str(ROOT / "programs" / "parking.dnp"),
             a.runs, a.seed, a.jobs, slip=SLIP)  # fmt: skip
        rate(f"parking.dnp, GBN learned from demonstrations under slip {SLIP:g}", str(ROOT / "programs" / "parking.dnp"),
             a.runs, a.seed, a.jobs, slip=SLIP, gbn=slip_gbn)  # fmt: skip
    print(f"\n| program, nominal (no slip), sweep seed {a.seed} | parked |\n|---|---|")
    for label, program in (
        ("parking_classic_t.dnp (the GBN's means)", str(ROOT / "docs" / "optimize" / "parking_classic_t.dnp")),
        ("the classic program tuned for slip", a.classic),
        ("parking_offsets.dnp, offsets 0 (parking.dnp)", str(ROOT / "docs" / "optimize" / "parking_offsets.dnp")),
        ("the DNP program tuned for slip", a.dnp),
    ):
        rate(label, program, a.runs, a.seed, a.jobs, gbn=GBN)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
