"""`dnpl calibrate`: write a classic program whose thresholds, or a DNP whose targets' offsets, make its mean executed
motions the GBN's means."""

from __future__ import annotations

import argparse
import os
import sys
from typing import TYPE_CHECKING

from dnpl.cli.options import Parser, Subcommands, add_option, add_rover_options, command
from dnpl.engine.options import RoverOptions
from dnpl.errors import EXIT_OK, StaticError, UsageError
from dnpl.optionspec import SEED, Integer, Option, OutputName, declared

if TYPE_CHECKING:
    from dnpl.experiments.calibrate import Round

MAX_ROUNDS = 20
DEFAULT_RUNS = 200
DEFAULT_ROUNDS = 5
RUNS = Option("-n", f"runs per round (default {DEFAULT_RUNS})", Integer(2, 1_000_000), "N")
ROUNDS = Option(
    "--rounds",
    f"at most this many corrections, 0 ≤ R ≤ {MAX_ROUNDS} (default {DEFAULT_ROUNDS}); 0 writes the start: the "
    "thresholds at the GBN's means, the offsets at 0",
    Integer(0, MAX_ROUNDS),
    "R",
)
OUTPUT = Option(
    "--output",
    "the calibrated program, written atomically (default and '-': stdout)",
    OutputName(stdout=True),
    "OUT.dnp",
    short="-o",
)


def register(sub: Subcommands, common: Parser) -> None:
    from dnpl.experiments.sweep import BATCH, JOBS

    p = command(
        sub,
        "calibrate",
        common,
        cmd_calibrate,
        help="calibrate a program's stops (a classic program's thresholds, a DNP's offsets) to the demonstrations' "
        "means",
        description="A classic program's thresholds t1..tn start at the GBN's means μ_k; a DNP gets an offset oK "
        "per motion added to targetLocationK before the loop that reads it (written in if it has none), starting "
        "at 0. calibrate runs PROGRAM N times (the seeds of one sweep with --seed), moves each threshold or offset "
        "by μ_k minus its motion's mean executed value, and repeats with the same seeds until every mean executed "
        "value is within one standard error of μ_k or R corrections are made. Writes PROGRAM with only those "
        "numbers replaced (and a DNP's offset lines added); never onto PROGRAM or its GBN.",
        examples=[
            "dnpl calibrate programs/parking_classic.dnp --rounds 0 -o parking_classic_means.dnp",
            "dnpl calibrate parking_classic_means.dnp -n 200 --seed 1 -o parking_classic.dnp",
            "dnpl calibrate programs/parking.dnp -n 200 --seed 1 -o parking_calibrated.dnp",
        ],
    )
    p.add_argument(
        "program",
        metavar="PROGRAM",
        help="a classic program (top-level t1 = …; … tn = …; read by its loops) or a DNP (top-level loops on "
        "targetLocationK)",
    )
    add_option(p, RUNS, "n", DEFAULT_RUNS)
    add_option(p, ROUNDS, "rounds", DEFAULT_ROUNDS)
    add_option(p, SEED, "seed", help="seed of every round's sweep (default: a fresh one, reported)")
    add_option(p, JOBS, "jobs", help=f"worker processes (default: all cores, {os.cpu_count()})")
    add_option(p, BATCH, "batch")
    add_option(p, OUTPUT, "output")
    add_rover_options(p, "the calibration runs in this world")


def cmd_calibrate(args: argparse.Namespace) -> int:
    import dataclasses

    from dnpl.engine.binding import load_gbn
    from dnpl.engine.options import RunOptions
    from dnpl.engine.run import load_source, rover_gbn, uses_rover
    from dnpl.experiments.calibrate import calibrate, find_constants, format_threshold, has_offsets, is_classic
    from dnpl.experiments.signals import interrupting
    from dnpl.experiments.sweep import check_batch
    from dnpl.fileio import atomic_write_text, read_text, refuse_clobbering
    from dnpl.rng import fresh_seed

    rover = RoverOptions(**{f.name: getattr(args, f.name) for f, _opt in declared(RoverOptions)})
    check_batch(args.batch)
    name = args.program
    text = read_text(name, "program")
    args.sources[name] = text
    prog = load_source(text, name, sources=args.sources)
    if not uses_rover(prog.linked):  # before its GBN: a missing NAME.gbn.csv is not what is wrong with it
        raise StaticError(
            f"{name}: the program calls no rover builtin: it has no motion whose stop calibrate could set",
            notes=[
                "calibrate sets a rover program's stops: a classic program's thresholds t1..tn or a DNP's targets' "
                "offsets, read by its loops of motions (as in the shipped `parking_classic` and `parking`)"
            ],
        )
    gbn_path, gbn = load_gbn(rover.gbn, name)
    if gbn.coef is None or not all(node.is_motion for node in gbn.nodes):
        raise UsageError(
            f"{gbn_path}: calibrate needs a chain of motions (the paper's GBN); this one has state nodes or "
            "several parents",
            notes=["a DNP's resampled targets then depend on more than the motion before; not calibrated here"],
        )
    options = RunOptions(rover=dataclasses.replace(rover, gbn=gbn_path))
    rover_gbn(prog.linked, options, name)  # the program against its GBN, before any run
    main = prog.linked.main
    if not is_classic(main) and not has_offsets(main):  # a DNP without its offsets: write them in, at 0
        from dnpl.experiments.calibrate import with_offsets

        text = with_offsets(text, main, [str(n) for n in gbn.nodes], [n.unit for n in gbn.nodes])
        args.sources[name] = text
        prog = load_source(text, name, sources=args.sources)
    kind, _constants = find_constants(prog.linked.main, len(gbn.nodes))  # and its thresholds or offsets
    letter = kind[0]
    refuse_clobbering([("--output", args.output)], prog.inputs(options))
    seed = args.seed if args.seed is not None else fresh_seed()
    if args.seed is None and args.rounds:
        print(f"dnpl: seed={seed}", file=sys.stderr)
    mu = [float(m) for m in gbn.mean]

    def report(r: int, measured: Round) -> None:
        gaps = "  ".join(
            f"{letter}{k} {x - m:+.4f} ({s:.4f})" for k, (m, x, s) in enumerate(zip(mu, measured.mean, measured.se), 1)
        )
        start = "thresholds at the GBN's means" if kind == "threshold" else "offsets at 0"
        what = start if r == 0 else f"after correction {r}"
        print(f"round {r} ({what}), {measured.runs} runs: mean executed − μ (SE): {gaps}", file=sys.stderr)

    with interrupting():  # SIGTERM and SIGHUP stop it like Ctrl-C: workers stopped, nothing written
        calibrated, rounds = calibrate(
            prog,
            mu,
            runs=args.n,
            rounds=args.rounds,
            seed=seed,
            jobs=args.jobs,
            options=options,
            report=report,
            coef=[float(b) for b in gbn.coef],
            batch=args.batch,
        )
    if args.output:
        atomic_write_text(args.output, calibrated)
    else:
        sys.stdout.write(calibrated)
    last = rounds[-1] if rounds else None
    if last is None:
        verdict = ("thresholds at the GBN's means" if kind == "threshold" else "offsets at 0") + " (no runs)"
    elif last.agrees(mu):
        verdict = f"every mean executed value within one SE of μ after {len(rounds) - 1} correction(s)"
    else:
        verdict = f"NOT within one SE of μ after {len(rounds) - 1} corrections (raise --rounds or -n)"
    start = mu if kind == "threshold" else [0.0] * len(mu)
    values = ", ".join(f"{letter}{k} = {format_threshold(v)}" for k, v in enumerate(last.values if last else start, 1))
    print(f"dnpl calibrate: {verdict}: {values}", file=sys.stderr)
    return EXIT_OK
