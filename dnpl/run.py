"""One run of a program: link, seed, bind (the rover when the program uses it), compile once, apply."""

from __future__ import annotations

import sys

from dnpl import ast
from dnpl.evaluate import Runtime, compile_program, define_procedures, Compiler
from dnpl.modules import Linked, load_linked
from dnpl.rng import Rng, fresh_seed


def add_binding_options(parser) -> None:
    """Options of `dnpl run` that configure bindings (the rover); none yet."""


def install(rt: Runtime, linked: Linked):
    """Put the linked program's constants and procedures into the runtime; return the main denotation."""
    for name, (value, _span) in linked.constants.items():
        rt.constants[name] = value
    define_procedures(rt, linked.definitions())
    return Compiler(rt).stmt(linked.main.body)


def run_program(name: str, text: str, args) -> int:
    """`dnpl run`: exit code 0 when the program ran to its end."""
    builtin_constants = {c.name: c.value for c in Runtime.__dataclass_fields__["registry"].default_factory().constants.values()}
    linked = load_linked(name, text, args.sources, builtin_constants)
    seed = args.seed if args.seed is not None else fresh_seed()
    rt = Runtime(Rng(seed), sys.stdout, trace=sys.stderr if args.trace else None, max_steps=args.max_steps)
    if rt.trace is not None:
        rt.trace.write(f"dnpl: seed={seed}\n")
    denotation = install(rt, linked)
    denotation(rt.globals)
    return 0
