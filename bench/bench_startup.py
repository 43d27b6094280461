"""Start-up: the wall time of `dnpl run programs/parking.dnp --seed 1` against Python's own start in the same command.

Usage: python bench/bench_startup.py [--repeat N] [--importtime]

Each command is started N times (default 7), interleaved so that a change of load hits all of them alike, and
its median wall time printed: `python -c pass` (the interpreter), `python -c "import numpy"` (what the rover
needs at least), `dnpl check` of the program (the CLI, the parser and its cached tables) and the run itself (the
target: under 0.5 s on the 2-core machine when idle). The ratios are against the two baselines. With
`--importtime` the modules the run imports that take more than 50 ms (cumulative, from `python -X importtime`)
are listed, and whether scipy.stats, matplotlib, filterpy or dask is among them (the run needs none of them).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROGRAM = str(ROOT / "programs" / "parking.dnp")
DNPL = [sys.executable, "-m", "dnpl"]
COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
    "dnpl check parking.dnp": [*DNPL, "check", PROGRAM],
    "dnpl run parking.dnp --seed 1": [*DNPL, "run", PROGRAM, "--seed", "1"],
}
NOT_NEEDED = ("scipy.stats", "matplotlib", "filterpy", "dask", "distributed")
# The children may write bytecode caches, as on any installed package (pip compiles them at install time): with
# PYTHONDONTWRITEBYTECODE set (some CI images and sandboxes set it) an editable checkout would recompile every
# dnpl module at every start, about 0.1 s that no installed dnpl pays. The warm-up start writes the caches.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def wall(argv: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, env=ENV)
    return time.perf_counter() - start


def imports(argv: list[str]) -> list[tuple[float, str]]:
    """(cumulative seconds, module indented by its depth) of each import of `argv` (a `python -m …` command)."""
    done = subprocess.run(
        [argv[0], "-X", "importtime", *argv[1:]], capture_output=True, text=True, check=True, cwd=ROOT, env=ENV
    )
    found = []
    for line in done.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _self, cumulative, name = line[len("import time:") :].split("|")
        found.append((int(cumulative) / 1e6, name.rstrip()))
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--importtime", action="store_true")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores, {args.repeat} starts of each")
    for argv in COMMANDS.values():  # warm the page cache and the parser's table cache
        wall(argv)
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeat):
        for name, argv in COMMANDS.items():
            times[name].append(wall(argv))
    median = {name: statistics.median(ts) for name, ts in times.items()}
    for name, ts in times.items():
        print(f"{name:32} median {median[name]:.3f} s (min {min(ts):.3f}, max {max(ts):.3f})")
    run = median["dnpl run parking.dnp --seed 1"]
    python, numpy = median["python -c pass"], median["python -c 'import numpy'"]
    print(f"ratio run / python -c pass: {run / python:.1f}; run / import numpy: {run / numpy:.1f}")
    print(f"the run {'is' if run < 0.5 else 'is not'} under the 0.5 s target ({run:.3f} s at this load)")
    if args.importtime:
        found = imports(COMMANDS["dnpl run parking.dnp --seed 1"])
        for seconds, name in found:
            if seconds > 0.05:  # over 50 ms, cumulative, indented as Python nests them
                print(f"  {name:50} {seconds * 1000:7.1f} ms")
        heavy = sorted({n.strip() for _s, n in found if n.strip().startswith(NOT_NEEDED)})
        print("not needed but imported: " + (", ".join(heavy) if heavy else "none of " + ", ".join(NOT_NEEDED)))


if __name__ == "__main__":
    main()
