"""The example programs that ship with dnpl: programs/ of the checkout, copied into the wheel as `dnpl/programs`.

`programs/` at the top of the checkout is the one source (pyproject's force-include copies it into the
wheel), so an installed dnpl and a checkout find the same files: the parking programs with their GBNs
(NAME.gbn.csv beside NAME.dnp, which a rover run reads by default) and programs/examples/*.dnp. A shipped
example is named by its file name without `.dnp` (`parking`, `listing1`, `frequency`); `dnpl run parking`
runs it when no file `parking` exists (an existing path always wins).
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
# The programs folder of a checkout, relative to its root: `dnpl report --programs`'s default there.
CHECKOUT_PROGRAMS = "programs"


def programs_dir() -> Path:
    """The shipped programs: the installed package's copy, else the checkout's programs/."""
    packaged = _PACKAGE / "programs"
    return packaged if packaged.is_dir() else _PACKAGE.parent / "programs"


def examples() -> dict[str, Path]:
    """Every shipped example program by name (`parking`, `parking_classic`, `listing1`, `frequency`, …) → its file."""
    root = programs_dir()
    found = sorted(root.glob("*.dnp")) + sorted((root / "examples").glob("*.dnp"))
    return {p.stem: p for p in found}


def example(name: str) -> Path | None:
    """The shipped example `name` (with or without `.dnp`), or None."""
    return examples().get(name.removesuffix(".dnp")) if "/" not in name else None


def shipped_gbn() -> Path:
    """The parking programs' GBN (learned from the expert's demonstrations): the REPL's rover without --gbn."""
    return programs_dir() / "parking.gbn.csv"
