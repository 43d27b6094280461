"""The builtin registry: name, parameters, function, one-line doc; the seam the rover binds through."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Callable

from dnpl.errors import DnplRuntimeError


@dataclass(frozen=True)
class Builtin:
    """A function callable from DNP: `function(runtime, *args)` returns a float, or None for no value."""

    name: str
    params: tuple[str, ...]
    function: Callable
    doc: str
    variadic: bool = False  # params[-1] may repeat (at least len(params) arguments)
    returns_value: bool = True
    group: str = "core"

    def accepts(self, n: int) -> bool:
        return n >= len(self.params) if self.variadic else n == len(self.params)

    def signature(self) -> str:
        ps = list(self.params)
        if self.variadic:
            ps[-1] += ", ..."
        return f"{self.name}({', '.join(ps)})"

    def arity_text(self) -> str:
        return arguments_text(len(self.params), self.variadic)


def arguments_text(n: int, at_least: bool = False) -> str:
    """'1 argument', '2 arguments', 'at least 1 argument'."""
    return f"{'at least ' if at_least else ''}{n} argument{'s' if n != 1 else ''}"


def wrong_arity_message(name: str, takes: str, given: int) -> str:
    """The one wording of an arity error, for the evaluator and `dnpl check` alike."""
    return f"{name}() takes {takes}, but {given} {'was' if given == 1 else 'were'} given"


@dataclass(frozen=True)
class Constant:
    """A read-only name such as pi."""

    name: str
    value: float
    doc: str


def format_number(x: float) -> str:
    """print's format: integral values without a fraction, others as repr (they round-trip)."""
    if math.isfinite(x) and abs(x) < 1e16 and x == int(x):
        return str(int(x))
    return repr(x)


def _print(rt, *values):
    rt.out.write(" ".join(format_number(v) for v in values) + "\n")


def _min(rt, *values):
    return min(values)


def _max(rt, *values):
    return max(values)


def _math1(fn):
    return lambda rt, x: fn(x)


def _rover_unbound(name: str):
    def unbound(rt, *args):
        raise DnplRuntimeError(
            f"the rover is not bound: {name}() needs a rover",
            notes=["run a program that calls rover functions with `dnpl run` (it binds the simulated rover), "
                   "or try them in `dnpl repl --rover`"],
        )

    return unbound


class Registry:
    """Functions and constants visible to a program; a copy is made per run so bindings never leak."""

    def __init__(self, functions=(), constants=()):
        self.functions: dict[str, Builtin] = {b.name: b for b in functions}
        self.constants: dict[str, Constant] = {c.name: c for c in constants}

    def copy(self) -> "Registry":
        return Registry(self.functions.values(), self.constants.values())

    def add(self, builtin: Builtin) -> None:
        self.functions[builtin.name] = builtin

    def names(self) -> list[str]:
        return sorted(set(self.functions) | set(self.constants))


ROVER_FUNCTIONS = {
    "moving": ((), "run one 0.1 s control cycle of the current straight move", False),
    "turning": ((), "run one 0.1 s control cycle of the current turn in place", False),
    "getPose": ((), "distance travelled in the current move (m), along the initial target vector", True),
    "getAngle": ((), "angle turned in the current turn (rad), in the motion's direction", True),
    "updateTargetLocations": ((), "finish the motion: record it, resample the remaining targets, go to the next", False),
    "nextMotion": ((), "finish the motion and go to the next without resampling (the classic program)", False),
    "motionCount": ((), "the number of motions (nodes) of the GBN", True),
    "motionIsTurn": (("k",), "1 if motion k (1-based) is a turn, 0 if it is a move", True),
    "motionTarget": (("k",), "the current target of motion k: the value of targetLocationK", True),
    "motionVariance": (("k",), "the GBN's variance of motion k: the value of sigmaK", True),
}


# Variables the rover binding supplies before the program starts (targetLocationK, sigmaK for K = 1..n,
# and the progress variables of Listing 1, which updateTargetLocations() resets to 0).
_BINDING_VARIABLE = re.compile(r"(targetLocation|sigma)[1-9][0-9]*|currentDistance|currentAngle")


def is_binding_variable(name: str) -> bool:
    """True for names the rover binding defines (known to `dnpl check` in programs that use the rover)."""
    return _BINDING_VARIABLE.fullmatch(name) is not None


def core_registry() -> Registry:
    """The builtins every program has (the rover ones report that no rover is bound)."""
    functions = [
        Builtin("print", ("value",), _print, "print the values separated by one space, then a newline",
                variadic=True, returns_value=False),
        Builtin("abs", ("x",), _math1(abs), "absolute value of x"),
        Builtin("min", ("x",), _min, "the smallest argument", variadic=True),
        Builtin("max", ("x",), _max, "the largest argument", variadic=True),
        Builtin("sqrt", ("x",), _math1(math.sqrt), "square root of x (x ≥ 0)"),
        Builtin("exp", ("x",), _math1(math.exp), "e to the power x"),
        Builtin("log", ("x",), _math1(math.log), "natural logarithm of x (x > 0)"),
        Builtin("sin", ("x",), _math1(math.sin), "sine of x (radians)"),
        Builtin("cos", ("x",), _math1(math.cos), "cosine of x (radians)"),
        Builtin("atan2", ("y", "x"), lambda rt, y, x: math.atan2(y, x), "angle of the point (x, y) in radians, in (−π, π]"),
    ]
    for name, (params, doc, value) in ROVER_FUNCTIONS.items():
        functions.append(Builtin(name, params, _rover_unbound(name), doc, returns_value=value, group="rover"))
    constants = [Constant("pi", math.pi, "the ratio of a circle's circumference to its diameter")]
    return Registry(functions, constants)
