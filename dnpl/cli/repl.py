"""`dnpl repl`: read DNP input a statement list at a time (complete → run, incomplete → ask for more, invalid → report).

The session itself (state, inputs, running them) is `dnpl.cli.repl_session`; this module reads the lines
(readline on a terminal, with completion and history from `dnpl.cli.repl_complete`; plain lines from a pipe)
and is the subcommand.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, cast

from dnpl.engine.options import RoverOptions
from dnpl.errors import EXIT_INTERRUPTED, EXIT_OK, InputError
from dnpl.lang.evaluate import DEFAULT_MAX_STEPS
from dnpl.lang.syntax import prepare as prepare_parser
from dnpl.rng import fresh_seed

if TYPE_CHECKING:
    from dnpl.cli.options import Parser, Subcommands
    from dnpl.cli.repl_complete import History
    from dnpl.cli.repl_session import Incomplete, Session, parse_input

__all__ = ["Incomplete", "Session", "cmd_repl", "loop", "parse_input", "register"]

_SESSION_NAMES = ("Incomplete", "Session", "parse_input")


def __getattr__(name: str) -> object:
    """The session's names, imported when first used: `dnpl run` registers this command without loading the REPL
    (its session, commands and :sample took a fifth of the start-up's imports)."""
    if name in _SESSION_NAMES:
        from dnpl.cli import repl_session

        return getattr(repl_session, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


PS1 = "dnp> "
PS2 = "...> "


# --- reading lines ---------------------------------------------------------------------------------


def _read_piped(prompt: str) -> str | None:
    line = sys.stdin.readline()
    if not line:
        return None
    return line.rstrip("\r\n")


def _read_terminal(prompt: str) -> str | None:
    try:
        return input(prompt)
    except EOFError:
        return None


def loop(
    session: Session, read: Callable[[str], str | None], interactive: bool, history: History | None = None
) -> None:
    """The read–eval–print loop: commands at the primary prompt, DNP input everywhere else; each complete input
    (however many lines) is one `history` entry, saved as soon as it is complete."""
    buffer: list[str] = []
    while not session.done:
        if history is not None and not buffer:
            history.begin()
        try:
            line = read(PS2 if buffer else PS1)
        except KeyboardInterrupt:
            if not interactive:
                session.err.write("interrupted\n")
                session.status = session.status or EXIT_INTERRUPTED
                return
            session.out.write("\n")  # Ctrl-C: drop the current input, back to the primary prompt
            session.out.flush()
            buffer.clear()
            continue
        if line is None:  # end of input (Ctrl-D)
            if buffer:
                session.incomplete_error("\n".join(buffer))
            if interactive:
                session.out.write("\n")
            return
        if not buffer:
            if not line.strip():
                continue
            if line.lstrip().startswith(":"):
                if history is not None:
                    history.done(line)
                session.command(line)
                continue
        buffer.append(line)  # (a multi-line entry recalled from the history comes back as one line with newlines)
        text = "\n".join(buffer)
        if session.submit(text):
            if history is not None:
                history.done(text)
            buffer.clear()


# --- the subcommand ------------------------------------------------------------------------------


def register(sub: Subcommands, common: Parser) -> None:
    from dnpl.cli.options import TRACE, add_option, add_rover_options, command
    from dnpl.engine.options import RunOptions
    from dnpl.optionspec import SEED, declaration

    p = command(
        sub,
        "repl",
        common,
        cmd_repl,
        help="an interactive DNP session",
        description="Read DNP input at the 'dnp> ' prompt and run each statement list as soon as it is "
        "complete; ':help' lists the commands. With piped input there are no prompts, and the exit "
        "status is that of the first error (0 if none).",
        examples=["dnpl repl --seed 1", "dnpl repl --rover --slip 0.1 --seed 1", "dnpl repl --trace --max-steps 1000"],
    )
    add_option(p, SEED, "seed", help="seed of the session's generator (default: a fresh one)")
    rover_help = "bind the simulated rover (moving(), getPose(), ...)"
    add_option(p, declaration(RunOptions, "bind_rover"), "rover", False, help=rover_help)
    gbn_help = "GBN of the rover's motions (default: the shipped parking.gbn.csv, learned from the expert's drives)"
    add_option(p, declaration(RoverOptions, "gbn"), "gbn", help=gbn_help)
    add_option(p, TRACE, "trace", False, help="start with :trace on")
    steps_help = (
        f"bound on the steps (loop iterations and procedure calls) of one input (default {DEFAULT_MAX_STEPS:,})"
    )
    add_option(p, declaration(RunOptions, "max_steps"), "max_steps", DEFAULT_MAX_STEPS, help=steps_help)
    time_help = "bound on the wall time of one input (a statement list or a command such as :sample), seconds"
    add_option(p, declaration(RunOptions, "time_limit"), "time_limit", help=time_help)
    # The world of the bound rover (--rover, :rover on, :reset), as in `dnpl run`.
    add_rover_options(p, "of the bound rover, --rover and :rover on, as in dnpl run", skip=("gbn",))


def cmd_repl(args: argparse.Namespace) -> int:
    """Interactive (stdin is a terminal): prompts, history, exit 0. Piped: no prompts, first error's code."""
    from dnpl.engine.options import RoverOptions
    from dnpl.optionspec import declared

    # The bound rover's world, as in `dnpl run` (checked before the banner).
    rover_options = RoverOptions(**{f.name: getattr(args, f.name) for f, _opt in declared(RoverOptions)})
    if sys.stdin is None:  # started with stdin closed (`<&-`)
        raise InputError("cannot read the session from standard input: it is closed")
    interactive = sys.stdin.isatty()
    if interactive:
        held = _Held()  # until the first prompt: a Ctrl-C before it must not end the session
        try:
            return _repl(args, interactive, rover_options, held)
        finally:
            held.release(deliver=False)
    return _repl(args, interactive, rover_options, None)


class _Held:
    """Ctrl-C held from the session's start until `release`, which the first read calls inside the loop's `try`: a
    Ctrl-C typed while the session starts (the banner, --rover's binding, readline's set-up) is noted by a handler of
    its own and raised there, as a Ctrl-C at the prompt (a fresh prompt), instead of ending the session.

    A handler, not a blocked signal: `pthread_sigmask` blocks SIGINT in the main thread only, and the threads that
    numpy's BLAS started at import take it instead (Python then raises KeyboardInterrupt in the main thread all the
    same: measured, the session ended). Python runs a handler in the main thread whichever thread the kernel chose."""

    def __init__(self) -> None:
        self.pending = False
        previous = signal.getsignal(signal.SIGINT)
        self.previous: Callable[..., object] | int | None = None
        if previous not in (signal.SIG_IGN, None):  # ignored (nohup, `&`) or not Python's: left alone
            self.previous = signal.signal(signal.SIGINT, self._note)

    def _note(self, signum: int, frame: object) -> None:
        self.pending = True

    def release(self, deliver: bool = True) -> None:
        """Python's handling of SIGINT back; a Ctrl-C noted meanwhile raised now (with `deliver`) as KeyboardInterrupt."""
        if self.previous is None:
            return
        signal.signal(signal.SIGINT, self.previous)
        self.previous = None
        if self.pending and deliver:
            self.pending = False
            raise KeyboardInterrupt


def _repl(args: argparse.Namespace, interactive: bool, rover_options: RoverOptions, held: _Held | None) -> int:
    from dnpl import __version__

    seed = args.seed if args.seed is not None else fresh_seed()
    if not interactive:
        with contextlib.suppress(AttributeError, ValueError):
            cast(io.TextIOWrapper, sys.stdin).reconfigure(encoding="utf-8", errors="replace")  # bad bytes: U+FFFD
        if args.seed is None:
            sys.stderr.write(f"dnpl: seed={seed}\n")  # so the session can be replayed
    from dnpl.cli.repl_session import Session

    session = Session(
        seed,
        sys.stdout,
        sys.stderr,
        max_steps=args.max_steps,
        time_limit=args.time_limit,
        trace=args.trace,
        show_traceback=args.traceback,
        sources=args.sources,
    )
    session.interactive = interactive
    session.gbn_path = args.gbn
    prepare_parser()  # before the first prompt: a Ctrl-C typed with the first input never lands in it
    session.rover_options = rover_options
    from dnpl.cli.repl_complete import setup_terminal

    history = setup_terminal(session) if interactive else None  # Tab completion, the history file
    if interactive:
        session.say(f"dnpl {__version__} repl (seed={seed}); :help lists the commands, Tab completes, Ctrl-D ends")
    if args.rover:
        session.guarded(session.bind_rover)
    read = _read_terminal if interactive else _read_piped
    if held is not None:
        plain = read

        def read(prompt: str) -> str | None:  # the first read: inside the loop's try
            held.release()
            return plain(prompt)

    loop(session, read, interactive, history)
    return EXIT_OK if interactive else session.status
