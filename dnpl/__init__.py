"""dnpl: an interpreter for Deep Neural Programs (Selyunin, Ratasich, Bartocci, Grosu), and its Python API.

    import dnpl
    prog = dnpl.load("programs/parking.dnp")        # or dnpl.load_source(text)
    r = prog.run(seed=1, actuator_noise=0.05)        # a RunResult
    s = dnpl.sweep(prog, runs=100, seed=1, jobs=2)   # a SweepResult
    d = dnpl.analyze(dnpl.load_source(text))         # a Distribution (exact, no rover)
    best = dnpl.optimize(prog, {"t": (0, 5)}, maximize="x")  # an Optimum

Names are imported when first used (PEP 562), so `import dnpl` and `dnpl --help` stay fast.
"""

__version__ = "0.1.0"

_API = {
    "load": "dnpl.engine.run",
    "load_source": "dnpl.engine.run",
    "Program": "dnpl.engine.run",
    "RunResult": "dnpl.engine.run",
    "Pose": "dnpl.engine.run",
    "PoseError": "dnpl.engine.run",
    "Trajectory": "dnpl.engine.run",
    "RunOptions": "dnpl.engine.options",
    "RoverOptions": "dnpl.engine.options",
    "analyze": "dnpl.engine.exact",
    "Distribution": "dnpl.engine.exact",
    "sweep": "dnpl.experiments.sweep",
    "optimize": "dnpl.experiments.optimize",
    "report": "dnpl.experiments.report",
    "Report": "dnpl.experiments.report",
    "Optimum": "dnpl.experiments.optimize",
    "SweepResult": "dnpl.experiments.sweep",
    "RunRecord": "dnpl.experiments.sweep.records",
    "Interrupted": "dnpl.errors",
    "DnplError": "dnpl.errors",
    "UsageError": "dnpl.errors",
    "InputError": "dnpl.errors",
    "ClusterLost": "dnpl.errors",
    "DnplSyntaxError": "dnpl.errors",
    "StaticError": "dnpl.errors",
    "DnplRuntimeError": "dnpl.errors",
    "render_error": "dnpl.render",
    "examples": "dnpl.shipped",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> object:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'dnpl' has no attribute {name!r}")
    import importlib  # here: `import dnpl` itself imports nothing

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next lookup does not come here
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
