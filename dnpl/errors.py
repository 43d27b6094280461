"""One error hierarchy for every user-facing problem: spans, exit codes, diagnostics, "did you mean".

It imports no dnpl module, so every module may raise these; the one renderer (`file:line:col: error: …`,
the line, a caret) is `dnpl.render`. Nothing from a file or a name reaches a terminal raw: `str()` of an
error escapes control characters as `escape_text` does (the renderer's rule, written here once).
"""

from __future__ import annotations

import difflib
import errno
import signal
import unicodedata
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

# Exit codes (documented in docs/cli.md).
EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_STATIC = 3
EXIT_RUNTIME = 4
EXIT_INPUT = 5
EXIT_INTERRUPTED = 130


_ESCAPED_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})


def escape_char(ch: str) -> str:
    """The character itself, or its Python escape when printing it raw could move the cursor or hide text."""
    if ch == "\t" or unicodedata.category(ch) not in _ESCAPED_CATEGORIES:
        return ch
    code = ord(ch)
    if ch == "\r":
        return "\\r"
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def escape_text(text: str) -> str:
    """`text` with every character escaped as in a source line, except newlines (a message may span lines)."""
    if text.isprintable():
        return text
    return "".join(ch if ch == "\n" else escape_char(ch) for ch in text)


@dataclass(frozen=True)
class Span:
    """A place in a source file; 1-based line and column, end inclusive of the last character."""

    file: str
    line: int
    column: int
    end_line: int | None = None
    end_column: int | None = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


@dataclass(frozen=True)
class Frame:
    """One entry of a DNP-level traceback: a call made at `span` into procedure `name`."""

    name: str
    span: Span


class DnplError(Exception):
    """A problem the user can fix; rendered without a Python traceback."""

    exit_code = EXIT_INTERNAL
    severity = "error"

    def __init__(
        self,
        message: str,
        span: Span | None = None,
        *,
        notes: Iterable[str] = (),
        source_line: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.span = span
        self.notes = list(notes)
        self.source_line = source_line
        self.frames: list[Frame] = []  # innermost call last

    def __str__(self) -> str:
        return escape_text(f"{self.span}: {self.message}" if self.span else self.message)


class UsageError(DnplError):
    """Bad command line: unknown option, value out of range."""

    exit_code = EXIT_USAGE


class InputError(DnplError):
    """A file that cannot be used: missing, unreadable, not UTF-8, malformed CSV, bad values."""

    exit_code = EXIT_INPUT


class MissingFileError(InputError, FileNotFoundError):
    """An input file that does not exist: an InputError (exit 5) that is also the FileNotFoundError Python code
    expects (`except FileNotFoundError`, `except OSError`); `filename` is the path."""

    def __init__(self, message: str, filename: str, **kw: Any) -> None:
        super().__init__(message, **kw)
        self.errno, self.strerror, self.filename = errno.ENOENT, "No such file or directory", filename


class UnreadableFileError(InputError, PermissionError):
    """An input file that may not be read: an InputError (exit 5) that is also a PermissionError."""

    def __init__(self, message: str, filename: str, **kw: Any) -> None:
        super().__init__(message, **kw)
        self.errno, self.strerror, self.filename = errno.EACCES, "Permission denied", filename


class ClusterLost(InputError):
    """The Dask cluster a sweep ran on was lost midway (its scheduler gone, or no worker left for a minute): exit 5,
    naming the address. `partial` is the result of the runs done (`dnpl.sweep`: a SweepResult; None elsewhere)."""

    partial: object = None


class StreamError(InputError):
    """Standard output cannot be written: closed (`>&-`), full (`/dev/full`), an I/O error. Exit 5 like a bad file;
    the REPL ends its session on it (every further answer would be lost too)."""


class DnplSyntaxError(DnplError):
    """The program does not parse."""

    exit_code = EXIT_STATIC

    def __init__(self, message: str, span: Span | None = None, *, incomplete: bool = False, **kw: Any) -> None:
        super().__init__(message, span, **kw)
        self.incomplete = incomplete  # the parser ran out of input (the REPL asks for more)


class StaticError(DnplError):
    """A problem found without running: undefined name, arity, duplicate definition, bad import."""

    exit_code = EXIT_STATIC


class DnplRuntimeError(DnplError):
    """A problem found while running: division by zero, NaN in a guard, the step bound, …"""

    exit_code = EXIT_RUNTIME


@dataclass
class Diagnostic:
    """A static finding that is not fatal (a warning) or is (an error), for `dnpl check`."""

    severity: str
    message: str
    span: Span | None
    notes: list[str] = field(default_factory=list)
    source_line: str | None = None  # shown instead of the file's line (a module that is not UTF-8)
    exit_code: int = EXIT_STATIC  # EXIT_INPUT for a module that cannot be read

    @classmethod
    def of(cls, err: DnplError) -> Diagnostic:
        """The error a parse or a link raised, as a diagnostic."""
        return cls("error", err.message, err.span, list(err.notes), err.source_line, err.exit_code)


class StaticErrors(StaticError):
    """Every static error of a program at once, in `dnpl check`'s order: raised before anything runs."""

    def __init__(self, diagnostics: list[Diagnostic]) -> None:
        first = diagnostics[0]
        super().__init__(first.message, first.span, notes=first.notes, source_line=first.source_line)
        self.diagnostics = diagnostics
        # An imported module that cannot be read is a bad input file (exit 5), like the program itself.
        self.exit_code = max(d.exit_code for d in diagnostics)


class SignalInterrupt(KeyboardInterrupt):
    """A stopping signal (SIGINT, SIGTERM, SIGHUP: `dnpl.experiments.signals`), raised like Ctrl-C; `signum` is the signal (exit status 128 + signum)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Interrupted(SignalInterrupt):
    """A stopping signal that ended a Python API call (`dnpl.sweep`, `dnpl.report`, `dnpl.optimize`, `dnpl.analyze`):
    a KeyboardInterrupt, so a script's loop ends as Ctrl-C ends any Python code, that carries `partial`, the result
    of the work done so far (None when nothing was done), marked interrupted. The caller that wants the partial
    result returned instead passes `on_interrupt="return"`."""

    def __init__(self, signum: int, partial: object, what: str) -> None:
        super().__init__(signum)
        self.partial, self.what = partial, what

    def __str__(self) -> str:
        shown = "the partial result is in .partial" if self.partial is not None else "nothing was finished"
        return f"{signal.Signals(self.signum).name}: {self.what} ({shown})"


ON_INTERRUPT = ("raise", "return")


def check_on_interrupt(value: object) -> str:
    """The API's `on_interrupt`: "raise" (Interrupted, the default) or "return" (the partial result)."""
    if value not in ON_INTERRUPT:
        raise wrong_type("on_interrupt", '"raise" or "return"', value)
    return str(value)


# Like CPython's NameError suggestions: among more names than this, none is searched (it costs a
# comparison with each name, for each error).
MAX_HINT_CANDIDATES = 750


def internal_error_text(exc: BaseException) -> str:
    """What the CLI, the REPL and a sweep's records say about an exception that is a bug in dnpl."""
    return (
        f"dnpl: internal error: {type(exc).__name__}: {exc}\n"
        "note: this is a bug in dnpl; run again with --traceback and report it"
    )


def wrong_type(argument: str, wanted: str, value: object, notes: Iterable[str] = ()) -> UsageError:
    """The one message for a Python API argument of the wrong type: it names the argument and what it wants."""
    if value is None or isinstance(value, (bool, int, float)):
        got = repr(value)
    elif isinstance(value, (str, bytes)):
        shown = repr(value) if len(value) <= 40 else repr(value[:37]) + "…"
        got = f"{type(value).__name__} {shown}"
    else:
        got = f"{type(value).__module__}.{type(value).__qualname__}".removeprefix("builtins.")
    return UsageError(f"{argument}: expected {wanted}, got {got}", notes=notes)


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """A 'did you mean' note for a misspelt name, or None (also when there are too many candidates)."""
    names = sorted(set(candidates) - {name})  # a name is never suggested for itself
    if len(names) > MAX_HINT_CANDIDATES:
        return None
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None
