"""The denotational evaluator (§3): every AST node becomes, once, a function State → State (or State → ℝ)."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Callable, TextIO

from dnpl import ast
from dnpl.builtins import Registry, core_registry
from dnpl.errors import DnplRuntimeError, Frame, Span, StaticError, did_you_mean
from dnpl.guard import DIFF, check, check_traced, fmt
from dnpl.rng import Rng

State = dict  # variable name → float
Denotation = Callable[[State], State]
Meaning = Callable[[State], float]

DEFAULT_MAX_STEPS = 10_000_000
MAX_CALL_DEPTH = 1000
# Building and applying denotations recurses once or twice per level of nesting (syntax.MAX_NESTING
# levels at most) and a few times per procedure call: the interpreter needs more than Python's
# default 1000 frames.
_RECURSION_LIMIT = 60_000


def ensure_recursion_limit() -> None:
    """Raise Python's recursion limit to what nested programs and recursive procedures need."""
    if sys.getrecursionlimit() < _RECURSION_LIMIT:
        sys.setrecursionlimit(_RECURSION_LIMIT)
_INF = math.inf


class _Return(Exception):
    """Unwinds a procedure body to its call with the returned value."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


@dataclass
class Procedure:
    """A procedure known to a run; its body is compiled once, after all names are known."""

    name: str
    params: tuple[str, ...]
    node: ast.Def
    locals: frozenset = frozenset()
    globals: frozenset = frozenset()
    body: Denotation | None = None


@dataclass
class Runtime:
    """What one run owns: the state, the generator, the streams, the step bound, the builtins."""

    rng: Rng
    out: TextIO
    trace: TextIO | None = None
    max_steps: int = DEFAULT_MAX_STEPS
    registry: Registry = field(default_factory=core_registry)
    globals: State = field(default_factory=dict)
    constants: dict = field(default_factory=dict)  # name → float (builtin and module constants)
    procedures: dict = field(default_factory=dict)  # name → Procedure
    binding: object = None  # e.g. the rover engine

    def __post_init__(self):
        ensure_recursion_limit()
        self.budget = [self.max_steps]
        self.depth = 0
        for c in self.registry.constants.values():
            self.constants.setdefault(c.name, c.value)


def assigned_names(node: ast.Node) -> set[str]:
    """Every name assigned anywhere inside `node` (not looking into nested procedure definitions)."""
    return {s.name for s in ast.statements(node) if isinstance(s, ast.Assign)}


def global_names(node: ast.Node) -> set[str]:
    """Names declared `global` anywhere inside a procedure body."""
    return {name for s in ast.statements(node) if isinstance(s, ast.Global) for name in s.names}


def _const(node: ast.Node, constants: dict) -> float | None:
    """The value of a constant expression known at compile time, else None."""
    if isinstance(node, ast.Number):
        return node.value
    if isinstance(node, ast.Neg):
        v = _const(node.operand, constants)
        return None if v is None else -v
    return None


class Compiler:
    """Turns AST nodes into denotations for one run (the runtime is captured by the closures)."""

    def __init__(self, rt: Runtime, proc: Procedure | None = None):
        self.rt = rt
        self.proc = proc  # None at top level

    # --- statements ------------------------------------------------------------------------

    def stmt(self, node: ast.Node) -> Denotation:
        return getattr(self, "s_" + type(node).__name__)(node)

    def s_Skip(self, node):
        # [[skip]](x) = x
        return _identity

    def s_Assign(self, node: ast.Assign):
        # [[x_i := E]](x) = x[x_i ↦ [[E]](x)]
        name = node.name
        if name in self.rt.constants:
            raise StaticError(f"cannot assign to constant '{name}'", node.span)
        value = self.expr(node.value)
        if self.proc is not None and name in self.proc.globals:
            g = self.rt.globals

            def assign_global(state):
                g[name] = value(state)
                return state

            return assign_global

        def assign(state):
            state[name] = value(state)
            return state

        return assign

    def s_ExprStmt(self, node: ast.ExprStmt):
        call = self.call(node.call, want_value=False)

        def call_stmt(state):
            call(state)
            return state

        return call_stmt

    def s_Seq(self, node: ast.Seq):
        # [[S1; S2]](x) = [[S2]]([[S1]](x))
        parts = tuple(self.stmt(s) for s in node.body if not isinstance(s, (ast.Skip, ast.Global)))
        if not parts:
            return _identity
        if len(parts) == 1:
            return parts[0]
        if len(parts) == 2:
            s1, s2 = parts

            def seq2(state):
                return s2(s1(state))

            return seq2

        def seq(state):
            for s in parts:
                state = s(state)
            return state

        return seq

    def s_Def(self, node):
        raise StaticError("a procedure can only be defined at the top level of a file", node.span)

    s_Import = s_Def

    def s_Global(self, node):
        return _identity

    def s_Return(self, node: ast.Return):
        if self.proc is None:
            raise StaticError("'return' outside a procedure", node.span)
        value = self.expr(node.value) if node.value is not None else None

        def ret(state):
            raise _Return(value(state) if value is not None else None)

        return ret

    def s_NIf(self, node: ast.NIf):
        # [[nif(l # r, σ²) S1 else S2]](x) = check·[[S1]](x) + ¬check·[[S2]](x)
        decide = self.guard(node, ("then", "else"))
        then = self.stmt(node.then)
        orelse = self.stmt(node.orelse) if node.orelse is not None else _identity

        def nif(state):
            if decide(state):
                return then(state)
            return orelse(state)

        return nif

    def s_NWhile(self, node: ast.NWhile):
        # [[nwhile(l # r, σ²){S1}]](x) = ¬check·x + check·[[nwhile(l # r, σ²){S1}]]([[S1]](x))
        # The whole check is redone before every iteration.
        decide = self.guard(node, ("loop", "exit"))
        body = self.stmt(node.body)
        budget = self.rt.budget
        max_steps = self.rt.max_steps
        span = node.span

        def nwhile(state):
            while decide(state):
                budget[0] -= 1
                if budget[0] < 0:
                    raise DnplRuntimeError(
                        f"step bound exceeded: more than {max_steps} loop iterations",
                        span,
                        notes=["raise the bound with --max-steps N"],
                    )
                state = body(state)
            return state

        return nwhile

    def guard(self, node, outcomes) -> Callable[[State], bool]:
        """The check of a nif/nwhile/if/while as a function State → bool (sampled for σ² > 0)."""
        g = node.guard
        sign, eps = DIFF[g.op]
        left, right = self.expr(g.left), self.expr(g.right)
        lspan, rspan, sspan = g.left.span, g.right.span, node.sigma2.span
        s2_const = _const(node.sigma2, self.rt.constants)
        if s2_const is not None and not (0.0 <= s2_const < _INF):
            raise StaticError(f"the variance sigma2 must be finite and ≥ 0, not {fmt(s2_const)}", sspan)
        sigma2 = self.expr(node.sigma2)
        normal = self.rt.rng.normal

        def bad_value(l, r):
            which, span, v = ("left", lspan, l) if not (-_INF < l < _INF) else ("right", rspan, r)
            return DnplRuntimeError(f"the {which} side of the guard is {fmt(v)}; a guard needs finite values", span)

        def bad_sigma2(s2):
            return DnplRuntimeError(f"the variance sigma2 must be finite and ≥ 0, not {fmt(s2)}", sspan)

        trace = self.rt.trace
        if trace is not None:
            span = node.span
            where = f"{span.file}:{span.line}:{span.column} {node.kind}"
            yes, no = outcomes

            def traced(state):
                l = left(state)
                r = right(state)
                if not (-_INF < l < _INF and -_INF < r < _INF):
                    raise bad_value(l, r)
                s2 = sigma2(state)
                if not (0.0 <= s2 < _INF):
                    raise bad_sigma2(s2)
                dec = check_traced(sign * (l - r) - eps, s2, normal)
                trace.write(
                    f"{where} diff={fmt(dec.diff)} sigma2={fmt(s2)} p={fmt(dec.p)} "
                    f"interval=[{fmt(dec.q1)}, {fmt(dec.q2)}] sample={fmt(dec.sample)} -> {yes if dec.taken else no}\n"
                )
                return dec.taken

            return traced

        rc = _const(g.right, self.rt.constants)
        if s2_const == 0.0:
            if rc is not None:

                def crisp_const(state):
                    l = left(state)
                    if not -_INF < l < _INF:
                        raise bad_value(l, rc)
                    return sign * (l - rc) - eps >= 0.0

                return crisp_const

            def crisp(state):
                l = left(state)
                r = right(state)
                if not (-_INF < l < _INF and -_INF < r < _INF):
                    raise bad_value(l, r)
                return sign * (l - r) - eps >= 0.0

            return crisp
        if s2_const is not None:
            s2c = s2_const

            def sampled_const(state):
                l = left(state)
                r = right(state)
                if not (-_INF < l < _INF and -_INF < r < _INF):
                    raise bad_value(l, r)
                return check(sign * (l - r) - eps, s2c, normal)

            return sampled_const

        def sampled(state):
            l = left(state)
            r = right(state)
            if not (-_INF < l < _INF and -_INF < r < _INF):
                raise bad_value(l, r)
            s2 = sigma2(state)
            if not (0.0 <= s2 < _INF):
                raise bad_sigma2(s2)
            return check(sign * (l - r) - eps, s2, normal)

        return sampled

    # --- expressions -----------------------------------------------------------------------

    def expr(self, node: ast.Node) -> Meaning:
        return getattr(self, "e_" + type(node).__name__)(node)

    def e_Number(self, node: ast.Number):
        c = node.value
        return lambda state: c

    def _is_local(self, name: str) -> bool:
        return self.proc is not None and name in self.proc.locals

    def e_Var(self, node: ast.Var):
        name, span, rt = node.name, node.span, self.rt
        if self._is_local(name):
            proc = self.proc.name

            def local(state):
                try:
                    return state[name]
                except KeyError:
                    raise DnplRuntimeError(
                        f"local variable '{name}' is read before it is assigned in procedure {proc}()",
                        span,
                        notes=[f"{proc}() assigns '{name}', so '{name}' is local there; "
                               f"declare `global {name};` to use the global variable"],
                    ) from None

            return local
        if name in rt.constants:
            c = rt.constants[name]
            return lambda state: c
        if self.proc is None:

            def var(state):
                try:
                    return state[name]
                except KeyError:
                    raise self.undefined(name, span, state) from None

            return var
        g = rt.globals

        def global_var(state):
            try:
                return g[name]
            except KeyError:
                raise self.undefined(name, span, g) from None

        return global_var

    def undefined(self, name: str, span: Span, state: State) -> DnplRuntimeError:
        known = list(state) + list(self.rt.constants)
        if self.proc is not None:
            known += list(self.rt.globals)
        hint = did_you_mean(name, known)
        return DnplRuntimeError(f"undefined variable '{name}'", span, notes=[hint] if hint else [])

    def e_Neg(self, node: ast.Neg):
        c = _const(node, self.rt.constants)
        if c is not None:
            return lambda state: c
        f = self.expr(node.operand)
        return lambda state: -f(state)

    def e_BinOp(self, node: ast.BinOp):
        op, span = node.op, node.span
        lf, rf = self.expr(node.left), self.expr(node.right)
        rc = _const(node.right, self.rt.constants)
        if op in "+-*" and rc is not None and isinstance(node.left, ast.Var) and self._reads_state(node.left.name):
            return self._var_op_const(node.left, op, rc)
        if op == "+":
            if rc is not None:
                return lambda s: lf(s) + rc
            return lambda s: lf(s) + rf(s)
        if op == "-":
            if rc is not None:
                return lambda s: lf(s) - rc
            return lambda s: lf(s) - rf(s)
        if op == "*":
            if rc is not None:
                return lambda s: lf(s) * rc
            return lambda s: lf(s) * rf(s)
        word = "division" if op == "/" else "remainder"

        def zero():
            return DnplRuntimeError(f"{word} by zero", node.right.span if node.right.span.line else span)

        if op == "/":
            if rc is not None and rc != 0.0:
                return lambda s: lf(s) / rc

            def div(s):
                try:
                    return lf(s) / rf(s)
                except ZeroDivisionError:
                    raise zero() from None

            return div

        def mod(s):
            try:
                return lf(s) % rf(s)
            except ZeroDivisionError:
                raise zero() from None

        return mod

    def _reads_state(self, name: str) -> bool:
        """A variable read straight from the state dict passed in (top-level global, or a local)."""
        if self._is_local(name):
            return True
        return self.proc is None and name not in self.rt.constants

    def _var_op_const(self, var: ast.Var, op: str, c: float) -> Meaning:
        """x + c, x − c, x · c with the read of x inlined (the commonest expressions in loops)."""
        slow = self.e_Var(var)  # raises the right error when x is missing
        name = var.name
        if op == "+":

            def add(s):
                try:
                    return s[name] + c
                except KeyError:
                    return slow(s) + c

            return add
        if op == "-":

            def sub(s):
                try:
                    return s[name] - c
                except KeyError:
                    return slow(s) - c

            return sub

        def mul(s):
            try:
                return s[name] * c
            except KeyError:
                return slow(s) * c

        return mul

    def e_Call(self, node: ast.Call):
        return self.call(node, want_value=True)

    def call(self, node: ast.Call, want_value: bool) -> Meaning:
        name, span, rt = node.name, node.span, self.rt
        args = tuple(self.expr(a) for a in node.args)
        n = len(args)
        proc = rt.procedures.get(name)
        if proc is not None:
            return self._call_procedure(proc, args, span, want_value)
        builtin = rt.registry.functions.get(name)
        if builtin is None:

            def unknown(state):
                hint = did_you_mean(name, list(rt.registry.functions) + list(rt.procedures))
                raise DnplRuntimeError(f"unknown function '{name}'", span, notes=[hint] if hint else [])

            return unknown
        if not builtin.accepts(n):

            def wrong_arity(state):
                raise DnplRuntimeError(
                    f"{name}() takes {builtin.arity_text()}, but {n} {'was' if n == 1 else 'were'} given",
                    span,
                    notes=[f"signature: {builtin.signature()}"],
                )

            return wrong_arity
        if want_value and not builtin.returns_value:
            raise StaticError(f"{name}() has no value; call it as a statement", span)
        fn = builtin.function

        def fail(exc):
            if isinstance(exc, DnplRuntimeError):
                if exc.span is None:
                    exc.span = span
                return exc
            return DnplRuntimeError(f"{name}(): {exc}", span)

        if n == 0:

            def call0(state):
                try:
                    return fn(rt)
                except (DnplRuntimeError, ValueError, OverflowError, ZeroDivisionError) as exc:
                    raise fail(exc) from None

            return call0
        if n == 1:
            (a,) = args

            def call1(state):
                x = a(state)
                try:
                    return fn(rt, x)
                except (DnplRuntimeError, ValueError, OverflowError, ZeroDivisionError) as exc:
                    raise fail(exc) from None

            return call1

        def calln(state):
            xs = [a(state) for a in args]
            try:
                return fn(rt, *xs)
            except (DnplRuntimeError, ValueError, OverflowError, ZeroDivisionError) as exc:
                raise fail(exc) from None

        return calln

    def _call_procedure(self, proc: Procedure, args, span: Span, want_value: bool) -> Meaning:
        rt, name, params = self.rt, proc.name, proc.params
        n = len(args)
        if n != len(params):

            def wrong_arity(state):
                raise DnplRuntimeError(
                    f"{name}() takes {len(params)} argument{'s' if len(params) != 1 else ''}, but {n} "
                    f"{'was' if n == 1 else 'were'} given",
                    span,
                    notes=[f"{name}({', '.join(params)}) is defined at {proc.node.span}"],
                )

            return wrong_arity

        def call(state):
            frame = {p: a(state) for p, a in zip(params, args)}
            if rt.depth >= MAX_CALL_DEPTH:
                raise DnplRuntimeError(
                    f"recursion too deep in procedure {name}() (more than {MAX_CALL_DEPTH} nested calls)", span
                )
            rt.depth += 1
            try:
                proc.body(frame)
                value = None
            except _Return as r:
                value = r.value
            except DnplRuntimeError as exc:
                exc.frames.insert(0, Frame(name, span))
                raise
            finally:
                rt.depth -= 1
            if value is None and want_value:
                raise DnplRuntimeError(f"procedure {name}() returned no value", span,
                                       notes=["end it with `return E;` to use it in an expression"])
            return value

        return call


def _identity(state):
    return state


def define_procedures(rt: Runtime, defs: list[ast.Def]) -> None:
    """Register procedures (hoisted: callable before their definition), then compile their bodies."""
    for d in defs:
        if d.name in rt.procedures:
            raise StaticError(f"procedure {d.name}() is defined twice", d.span,
                              notes=[f"first definition at {rt.procedures[d.name].node.span}"])
        if d.name in rt.registry.functions:
            raise StaticError(f"procedure {d.name}() would hide the builtin of the same name", d.span)
        gl = frozenset(global_names(d.body))
        locals_ = frozenset((set(d.params) | assigned_names(d.body)) - gl)
        rt.procedures[d.name] = Procedure(d.name, d.params, d, locals_, gl)
    for d in defs:
        proc = rt.procedures[d.name]
        proc.body = Compiler(rt, proc).stmt(d.body)


def top_level(body: ast.Seq) -> ast.Seq:
    """A file's statements without its definitions and imports (those are hoisted / linked)."""
    return ast.Seq(tuple(s for s in body.body if not isinstance(s, (ast.Def, ast.Import))), span=body.span)


def compile_program(rt: Runtime, program: ast.Program) -> Denotation:
    """[[program]]: hoist its procedures, then build the denotation of its statements."""
    defs = [s for s in program.body.body if isinstance(s, ast.Def)]
    define_procedures(rt, defs)
    return Compiler(rt).stmt(top_level(program.body))


def run(rt: Runtime, program: ast.Program) -> State:
    """Apply the program's denotation to the run's global state."""
    return compile_program(rt, program)(rt.globals)
