"""`dnpl sweep`: load a program, run it many times in parallel (`dnpl.experiments.sweep`), print the summary."""

from __future__ import annotations

import argparse
import os
import sys
from typing import TYPE_CHECKING

from dnpl.cli.options import (
    JSON,
    LOG,
    PLOT,
    Parser,
    Subcommands,
    add_option,
    add_program_arguments,
    add_run_options,
    command,
    program_source,
    run_options,
)
from dnpl.cli.progress import Progress, add_progress_option
from dnpl.cli.ros import BAG, BAG_TOPIC, remap
from dnpl.errors import EXIT_OK, EXIT_RUNTIME, ClusterLost, UsageError
from dnpl.optionspec import SEED

if TYPE_CHECKING:
    from dnpl.experiments.sweep import SweepResult


def register(sub: Subcommands, common: Parser) -> None:
    from dnpl.experiments.sweep import BATCH, JOBS, MAX_JOBS, OUT, RUNS, SEED_FORMULA
    from dnpl.experiments.sweep.bags import BAG_FORMAT, BAGS
    from dnpl.experiments.sweep.cluster import SCHEDULER

    p = command(
        sub,
        "sweep",
        common,
        cmd_sweep,
        help="run a program many times in parallel and summarise the outcomes",
        description="Run a program N times with seeds derived from --seed, over --jobs worker processes, and "
        "summarise: success rate with a 95 % Wilson interval for rover programs, statistics of the final "
        f"variables and printed lines for pure programs. Run i uses {SEED_FORMULA}; "
        "`dnpl run PROGRAM --seed SEED_i [same options]` replays it. Exit 0 when every run ran (whether or not "
        "it parked), 4 when some run raised or its worker died, 3 for static errors, 5 for an unusable input (e.g. no "
        "GBN), 2 for usage; stopped by a "
        "signal, the summary of the runs so far and 128 + the signal (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP).",
        examples=[
            "dnpl sweep parking --runs 200 --seed 1 --jobs 2",
            "dnpl sweep programs/parking.dnp --runs 1000 --seed 1 --slip 0.1 --json --out runs.csv",
            "dnpl sweep -c 'nif (0 < 1, 3.14159265) y = 1; else y = 0' --runs 10000 --seed 1",
            "dnpl sweep parking --runs 100000 --scheduler tcp://127.0.0.1:8786",
        ],
    )
    add_program_arguments(p)
    add_option(p, RUNS, "runs", required=True)
    add_option(p, SEED, "seed", help="seed of the sweep (default: a fresh one, reported)")
    add_option(p, JOBS, "jobs", help=f"worker processes, at most {MAX_JOBS} (default: all cores, {os.cpu_count()})")
    add_option(p, SCHEDULER, "scheduler")
    add_option(p, BATCH, "batch")
    add_option(p, OUT, "out")
    add_option(p, JSON, "json", False, help="print one JSON object with the sweep's summary on stdout")
    add_progress_option(p)
    add_option(p, BAGS, "bags")
    add_option(p, BAG_FORMAT, "bag_format", "mcap")
    add_option(p, BAG_TOPIC, "bag_topic", repeat=True)
    # Always refused (every run would overwrite the one file), so not listed: kept for the message that says what to do.
    add_option(p, LOG, "log", help=argparse.SUPPRESS)
    add_option(p, PLOT, "plot", help=argparse.SUPPRESS)
    add_option(p, BAG, "bag", help=argparse.SUPPRESS)
    add_run_options(p)


def capped_note(command: str, jobs: int | None, used: int, fd_capped: bool) -> None:
    """One line on stderr when the open-file limit left room for fewer workers than --jobs asked."""
    if fd_capped and jobs is not None:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        print(
            f"dnpl {command}: --jobs {jobs}: {used} worker processes, as many as the open-file limit "
            f"({soft}, `ulimit -n`) leaves room for",
            file=sys.stderr,
        )


def print_summary(result: SweepResult, args: argparse.Namespace) -> None:
    """The summary on stdout (--json: one object), after the note on workers the open-file limit capped."""
    from dnpl import jsonout

    capped_note("sweep", args.jobs, result.jobs, result.fd_capped)
    sys.stdout.write(jsonout.dumps(result.summary) + "\n" if args.json else result.text())
    sys.stdout.flush()


def cmd_sweep(args: argparse.Namespace) -> int:
    from dnpl.engine.run import load_source
    from dnpl.experiments.signals import exit_status, interrupting
    from dnpl.experiments.sweep import SweepResult, check_batch, check_executor, sweep

    name, text = program_source(args)
    options = run_options(args)
    check_executor(args.jobs, args.scheduler)
    check_batch(args.batch)
    for flag, path in (("--log", args.log), ("--plot", args.plot)):  # every run would overwrite the same file
        if path:
            raise UsageError(f"{flag}: a sweep runs many times; replay one run with `dnpl run --seed SEED {flag} …`")
    if args.bag:
        raise UsageError("--bag: a sweep runs many times; --bags DIR writes one bag per run")
    bag_topics = remap(args.bag_topic, "--bag-topic")
    if not args.bags and (bag_topics or args.bag_format != "mcap"):
        raise UsageError(f"{'--bag-topic' if bag_topics else '--bag-format'}: needs --bags DIR")
    prog = load_source(text, name, sources=args.sources)  # linked once, before any worker starts
    progress = Progress(args.runs, mode=args.progress)
    try:
        with interrupting():  # SIGTERM (timeout) and SIGHUP (a closed terminal) stop it like Ctrl-C
            result = sweep(
                prog,
                args.runs,
                args.seed,
                args.jobs,
                progress,
                options=options,
                out=args.out,
                keep_records=False,
                scheduler=args.scheduler,
                batch=args.batch,
                bags=args.bags,
                bag_format=args.bag_format,
                bag_topics=bag_topics,
                on_interrupt="return",  # the summary of the runs so far, then 128 + the signal
            )
    except KeyboardInterrupt as exc:  # before the first run started: nothing to summarise
        progress.close()
        print("interrupted", file=sys.stderr)
        return exit_status(exc)
    except ClusterLost as exc:  # the summary of the runs done (their rows are in --out), then the error: exit 5
        progress.close()
        if isinstance(exc.partial, SweepResult):
            print_summary(exc.partial, args)
        raise
    finally:
        progress.close()
    print_summary(result, args)
    if result.interrupted:
        done = result.completed + result.failed_to_run
        print(f"dnpl sweep: interrupted after {done} of {args.runs} runs", file=sys.stderr)
        return exit_status(result.stopped_by)
    if result.failed_to_run:
        print(
            f"dnpl sweep: {result.failed_to_run} of {args.runs} runs failed to run (seeds in the summary)",
            file=sys.stderr,
        )
        return EXIT_RUNTIME
    return EXIT_OK
