"""Interpreter overhead: 10⁶ iterations of one nif and two assignments, dnpl vs the same loop in plain Python.

Both as whole processes, best of --repeats (default 3), in one command: `python -m dnpl run -c PROGRAM --seed 1`
(start-up, parse, compile, run) against `python -c LOOP`, the loop written by hand with the same
`dnpl.lang.guard.check` and `Rng.normal` (a function with local variables: the fastest plain Python; it imports
what it uses, numpy through dnpl.rng). Then the same two in this process, start-up left out. The printed counts
must agree. Each process's CPU time is printed beside its wall time (on a loaded machine the wall time also
measures the neighbours). Target (issue 24): the whole-process wall ratio ≤ 1.2; exit 1 above it.

Usage: python bench/bench_interp.py [--n 1000000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import subprocess
import sys
import time
from typing import Any

from dnpl.lang.program import install, load_program
from dnpl.lang.runtime import Runtime
from dnpl.rng import Rng

SOURCE = """x = 0; a = 1; i = 0; n = 0;
while (i < {n}) {{ nif (x < a, 3.14159265) n = n + 1; else skip; i = i + 1; }}
print(n)
"""
# The loop by hand: same check(), same Rng.normal, same diff (x < a: a − x − ε).
HAND = """from dnpl.lang.guard import check
from dnpl.rng import Rng


def main(n, seed):
    normal = Rng(seed).normal
    eps = 5e-324
    x, a, i, count = 0.0, 1.0, 0.0, 0.0
    while i < n:
        if check(a - x - eps, 3.14159265, normal):
            count = count + 1
        i = i + 1
    return count
"""
MAX_RATIO = 1.2
# The children may write bytecode caches, as an installed package has them (pip compiles them at install time):
# with PYTHONDONTWRITEBYTECODE set, an editable checkout recompiles every dnpl module at each start (about 0.1 s).
# The first of the best-of rounds writes them.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def run_dnpl(n: int, seed: int) -> tuple[float, str]:
    """Parse, check, compile and run the DNP program through the real API, in this process."""
    t0 = time.perf_counter()
    out = io.StringIO()
    rt = Runtime(Rng(seed), out, max_steps=n + 1)
    denotation = install(rt, load_program("<bench>", SOURCE.format(n=n), {}, rt.registry))
    denotation(rt.globals)
    return time.perf_counter() - t0, out.getvalue().strip()


def run_python(n: int, seed: int) -> tuple[float, str]:
    """The hand-written loop (HAND), in this process."""
    namespace: dict[str, Any] = {}
    exec(HAND, namespace)
    t0 = time.perf_counter()
    count = namespace["main"](n, seed)
    return time.perf_counter() - t0, str(int(count))


def children_cpu() -> float:
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


def process(argv: list[str]) -> tuple[float, float, str]:
    """Wall time, CPU time and stdout of one whole process."""
    t0, c0 = time.perf_counter(), children_cpu()
    done = subprocess.run(argv, capture_output=True, text=True, check=True, env=ENV)
    return time.perf_counter() - t0, children_cpu() - c0, done.stdout.strip()


def best(repeats: int, runs: dict[str, list[str]]) -> dict[str, tuple[float, float, str]]:
    """The best wall and CPU time of each command over `repeats` rounds (the commands interleaved), its output."""
    got: dict[str, tuple[float, float, str]] = {}
    for _ in range(repeats):
        for name, argv in runs.items():
            wall, used, out = process(argv)
            old = got.get(name, (wall, used, out))
            got[name] = (min(wall, old[0]), min(used, old[1]), out)
    return got


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="iterations")
    ap.add_argument("--repeats", type=int, default=3)
    opts = ap.parse_args()
    n = opts.n
    program = SOURCE.format(n=n)
    steps = str(max(n + 1, 10_000_000))
    got = best(
        opts.repeats,
        {
            "dnpl": [sys.executable, "-m", "dnpl", "run", "-c", program, "--seed", "1", "--max-steps", steps],
            "python": [sys.executable, "-c", f"{HAND}\nprint(int(main({n}, 1)))"],
        },
    )
    (t_dnpl, c_dnpl, out_dnpl), (t_py, c_py, out_py) = got["dnpl"], got["python"]
    ratio, cpu_ratio = t_dnpl / t_py, c_dnpl / c_py
    in_dnpl, in_out = run_dnpl(n, seed=1)
    in_py, in_py_out = run_python(n, seed=1)
    print(f"iterations      {n}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"whole processes, best of {opts.repeats}:")
    print(f"  dnpl          {t_dnpl:.3f} s wall, {c_dnpl:.3f} s CPU   (then-branch taken {out_dnpl} times)")
    print(f"  plain Python  {t_py:.3f} s wall, {c_py:.3f} s CPU   (then-branch taken {out_py} times)")
    print(f"  ratio         {ratio:.2f} wall, {cpu_ratio:.2f} CPU  (limit {MAX_RATIO}, on the wall time)")
    print("in this process (start-up left out; the parse included):")
    print(f"  dnpl          {in_dnpl:.3f} s;  plain Python {in_py:.3f} s;  ratio {in_dnpl / in_py:.2f}")
    if len({out_dnpl, out_py, in_out, in_py_out}) != 1:
        print("error: the programs disagree", file=sys.stderr)
        return 1
    return 0 if ratio <= MAX_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
