"""Reading program text: files, `-c` code and stdin, with every way that can fail turned into an InputError."""

from __future__ import annotations

import sys
from pathlib import Path

from dnpl.errors import InputError, Span


def decode(data: bytes, name: str) -> str:
    """UTF-8 text, or an InputError pointing at the first byte that is not UTF-8."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[: exc.start]
        line = before.count(b"\n") + 1
        col = exc.start - (before.rfind(b"\n") + 1) + 1
        shown = data.split(b"\n")[line - 1].decode("utf-8", errors="replace")
        raise InputError(f"{name} is not UTF-8 text (byte 0x{data[exc.start]:02x})", Span(name, line, col),
                         source_line=shown) from None
    return text.removeprefix("\ufeff")


def read_text(path: str | Path, what: str = "file") -> str:
    """The text of a file, with a clear error for missing, unreadable, directory or non-UTF-8 input."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"cannot open {what} '{path}': no such file") from None
    except IsADirectoryError:
        raise InputError(f"cannot open {what} '{path}': it is a directory") from None
    except PermissionError:
        raise InputError(f"cannot open {what} '{path}': permission denied") from None
    except OSError as exc:
        raise InputError(f"cannot read {what} '{path}': {exc.strerror or exc}") from None
    return decode(data, str(path))


def load_program_text(file: str | None, code: str | None) -> tuple[str, str]:
    """(name, text) of the program to run: `-c CODE`, `-` for stdin, or a file."""
    if code is not None:
        return "<string>", code
    if file == "-":
        return "<stdin>", decode(sys.stdin.buffer.read(), "<stdin>")
    return file, read_text(file, "program")
