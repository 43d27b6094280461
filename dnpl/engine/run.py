"""A run of a program: load and link it once (`Program`), then seed, bind the rover if it uses it, apply, judge.

This is the Python API behind `dnpl run` (the command is `load` + `Program.run` + printing):

    prog = dnpl.load("programs/parking.dnp")
    r = prog.run(seed=1, actuator_noise=0.05)
    r.success, r.final_pose.x, r.trajectory.true[:, 0]
"""

from __future__ import annotations

import dataclasses
import io
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, TextIO, cast

from dnpl.engine.builtins import ROVER_NAMES, rover_registry
from dnpl.engine.options import RunOptions
from dnpl.errors import UsageError, wrong_type
from dnpl.lang import ast
from dnpl.lang.builtins import Registry
from dnpl.lang.modules import Linked, Shipped
from dnpl.lang.program import install, load_program
from dnpl.lang.runtime import Runtime
from dnpl.optionspec import SEED, check_value
from dnpl.rng import Rng, fresh_seed

if TYPE_CHECKING:
    from typing import Unpack

    import numpy as np
    from numpy.typing import NDArray

    from dnpl.engine.binding import RoverSession
    from dnpl.engine.lockstep import World
    from dnpl.engine.motion import LogRow
    from dnpl.engine.options import RoverKeywords
    from dnpl.gbn.model import GBN
    from dnpl.rover.interface import RoverInterface
    from dnpl.rover.scene import Scene


def uses_rover(linked: Linked) -> bool:
    """Does the program (or a module it imports) call a rover function?"""
    return any(ast.calls_any(p.body, ROVER_NAMES) for p in linked.modules + [linked.main])


def link_program(
    name: str, text: str, sources: dict[str, str], registry: Registry | None = None, shipped: Shipped | None = None
) -> Linked:
    """Parse, link and check a program (against the rover's registry by default): `dnpl check`'s errors stop it.

    `shipped` (`dnpl.lang.modules.ship`) gives its imports' texts, so no file is read (a sweep's worker)."""
    return load_program(name, text, sources, registry or rover_registry(), shipped=shipped)


class Pose(NamedTuple):
    """A pose in the scene's frame: metres, radians counter-clockwise from +x."""

    x: float
    y: float
    theta: float


class PoseError(NamedTuple):
    """The final pose in the goal's frame: along the curb (m), across it (m), heading (rad)."""

    longitudinal: float
    lateral: float
    heading: float


class Trajectory(NamedTuple):
    """One row per 0.1 s control cycle: time (n,) s, true and estimated (n, 3) poses, command (n, 2) v m/s and
    ω rad/s, motion (n,) the 1-based motion number (0 while the rover stands between motions). `true` is None
    for a rover without ground truth."""

    time: NDArray[np.float64]
    true: NDArray[np.float64] | None
    estimated: NDArray[np.float64]
    command: NDArray[np.float64]
    motion: NDArray[np.int_]


def _trajectory(log: Sequence[LogRow]) -> Trajectory:
    import numpy as np

    nan = (float("nan"),) * 3
    truth = any(r.true_pose is not None for r in log)
    return Trajectory(
        np.array([r.time_s for r in log], dtype=float),
        np.array([r.true_pose or nan for r in log], dtype=float).reshape(-1, 3) if truth else None,
        np.array([r.est_pose for r in log], dtype=float).reshape(-1, 3),
        np.array([(r.v_cmd, r.w_cmd) for r in log], dtype=float).reshape(-1, 2),
        np.array([r.motion for r in log], dtype=int),
    )


@dataclass
class RunResult:
    """What one run produced. The rover fields are None for a program that does not use the rover; a rover run
    that is not judged (`judged` False: the rover reports no ground truth) has no success, collision, final_pose
    or pose_error, and its `estimated_pose` and `estimated_pose_error` say where the rover thinks it ended."""

    seed: int
    output: list[str]  # the printed lines
    variables: dict[str, float]  # the final state
    success: bool | None = None  # parked within tolerance without contact (judged on the true pose)
    collision: bool | None = None
    reason: str | None = None
    final_pose: Pose | None = None  # true
    estimated_pose: Pose | None = None
    pose_error: PoseError | None = None
    judged: bool | None = None  # a rover run: judged on the truth (False: the rover has none)
    estimated_pose_error: PoseError | None = None  # the estimate in the goal's frame
    sim_time: float | None = None  # s
    resamples: int | None = None
    targets: list[float] | None = None  # the GBN targets after the last resampling, m or rad
    executed: list[float] | None = None  # the executed value of each motion, m or rad
    sensed: list[Pose] | None = None  # the estimate in the spot's frame (m, m, rad) at the start and after each motion
    trajectory: Trajectory | None = None  # None also for a run made with execute(..., trajectory=False)
    sonar: dict[str, Any] | None = None  # with --sonar: outlier_prob, readings, outliers and RangeCounts' four counts
    session: RoverSession | None = field(default=None, repr=False)  # scene, rover, estimator, driver, engine

    @property
    def uses_rover(self) -> bool:
        return self.session is not None

    def write_bag(self, path: str, remap: Mapping[str, str] | None = None) -> None:
        """Write the run as a ROS bag (`.mcap`: ROS 2 with MCAP storage, `.bag`: ROS 1), topics renamed by `remap`
        ({key or default name: new name}, `dnpl.ros.recording.DEFAULT_BAG_TOPICS`); a run made with `record=True`."""
        from dnpl.ros.bag_write import write_bag

        if self.session is None or self.session.recorder is None:
            raise ValueError("write_bag() needs a rover run made with record=True")
        write_bag(path, self.session.recording(), remap)

    def __repr__(self) -> str:
        """One line, whatever the run printed or assigned: `RunResult(seed=1, success=True, sim_time=24.3 s, …)`."""
        parts = [f"seed={self.seed}"]
        if self.judged is False:
            parts.append("judged=False")
        if self.final_pose is not None:
            x, y, th = self.final_pose
            parts += [f"success={self.success}", f"collision={self.collision}", f"reason={short_repr(self.reason, 60)}"]
            parts += [f"sim_time={self.sim_time:.1f} s", f"final_pose=({x:.3f}, {y:.3f}, {th:.3f})"]
            parts.append(f"resamples={self.resamples}")
        parts.append(f"output={short_repr(self.output, 80, 'line')}")
        parts.append(f"variables={short_repr(self.variables, 120, 'variable')}")
        return f"RunResult({', '.join(parts)})"

    def as_dict(self) -> dict[str, Any]:
        """What `dnpl run --json` prints (a run that is not judged adds "judged": false and "estimated_pose_error")."""
        d: dict[str, Any] = {"seed": self.seed}
        if self.judged is not None and self.estimated_pose is not None:

            def pose(p: Pose | None) -> dict[str, float] | None:
                return None if p is None else {"x": p[0], "y": p[1], "theta": p[2]}

            def error(e: PoseError | None) -> dict[str, float] | None:
                return None if e is None else {"longitudinal": e[0], "lateral": e[1], "heading": e[2]}

            if not self.judged:
                d["judged"] = False
            d.update(
                {
                    "success": self.success,
                    "collision": self.collision,
                    "reason": self.reason,
                    "final_pose": pose(self.final_pose),
                    "estimated_pose": pose(self.estimated_pose),
                    "pose_error": error(self.pose_error),
                }
            )
            if not self.judged:
                d["estimated_pose_error"] = error(self.estimated_pose_error)
            d.update(
                {
                    "sim_time": self.sim_time,
                    "resamples": self.resamples,
                    "targets": self.targets,
                    "executed": self.executed,
                }
            )
            if self.sonar is not None:
                d["sonar"] = self.sonar
        d["output"] = self.output
        d["variables"] = self.variables
        return d


def short_repr(value: object, limit: int, unit: str | None = None) -> str:
    """`repr(value)` if it has at most `limit` characters; else a count (`12 lines`) or its cut beginning."""
    text = repr(value)
    if len(text) <= limit:
        return text
    if unit is not None and isinstance(value, (list, tuple, dict)):
        return f"<{len(value):,} {unit}{'s' if len(value) != 1 else ''}>"
    return text[: limit - 1] + "…"


def text_stream(name: str, stream: TextIO | None) -> TextIO | None:
    """`stream` if it is None or a text stream; a UsageError naming the argument for anything else (a binary
    stream, a number)."""
    mode = getattr(stream, "mode", "")
    if stream is None:
        return None
    if (
        isinstance(stream, (io.RawIOBase, io.BufferedIOBase))
        or (isinstance(mode, str) and "b" in mode)
        or not callable(getattr(stream, "write", None))
    ):
        raise wrong_type(
            name, "a text stream (an object with write(str): sys.stdout, io.StringIO(), open(f, 'w'))", stream
        )
    return stream


class _Tee(io.StringIO):
    """Keeps what the program prints (unless `keep` is False) and passes it on to `stream` as it is printed."""

    def __init__(self, stream: TextIO | None = None, keep: bool = True) -> None:
        super().__init__()
        self.stream, self.keep = stream, keep

    def write(self, text: str) -> int:
        if self.stream is not None:
            self.stream.write(text)
        return super().write(text) if self.keep else len(text)

    def flush(self) -> None:
        if self.stream is not None:
            self.stream.flush()


def binds_rover(linked: Linked, options: RunOptions) -> bool:
    """Does a run with `options` bind the rover (the program calls a rover function, or --rover)? Rover options
    for a run that does not are a UsageError."""
    from dnpl.engine.binding import require_no_rover_options

    if options.bind_rover or uses_rover(linked):
        return True
    require_no_rover_options(options)
    return False


def rover_gbn(linked: Linked, options: RunOptions, name: str) -> GBN | None:
    """The GBN of a program that uses the rover, checked against the program; None for other programs
    (which may not be given rover options)."""
    from dnpl.engine.binding import load_gbn
    from dnpl.engine.gbn_check import check_program_against_gbn

    if not binds_rover(linked, options):
        return None
    path, gbn = load_gbn(options.rover.gbn, name)
    check_program_against_gbn(linked, gbn, path)
    return gbn


def execute(
    name: str,
    linked: Linked,
    options: RunOptions,
    seed: int,
    out: TextIO | None = None,
    trace: TextIO | None = None,
    keep_output: bool = True,
    gbn: GBN | None = None,
    world: World | None = None,
    *,
    scene: Scene | None = None,
    rover: RoverInterface | None = None,
    record: bool = False,
    trajectory: bool = True,
) -> RunResult:
    """Run a linked program once with generator seed `seed`; printed lines are kept and also written to `out`.

    `gbn`: the rover program's GBN, already read and checked (a sweep's worker gets it with the task);
    None reads it from the options' file (or NAME.gbn.csv beside the program) when the program uses the rover.
    `world(rover options, runtime)`: the rover, estimator and control cycle of the run when it binds the rover
    (`dnpl.engine.lockstep`: a seat in a batch of runs); None builds its own.
    `scene`: the run's scene, already read (else the options' `--scene` file, else the default scene). `rover`: a
    rover to drive instead of the simulated one (which the options' perturbations build: they are refused with
    one). `record`: keep what a ROS bag of the run needs (`RunResult.write_bag`). `trajectory`: keep the Driver's
    log, a row per control cycle, as `RunResult.trajectory` (False: None; a sweep's record does not use it)."""
    if rover is not None:
        from dnpl.engine.options import refuse_simulator_options

        refuse_simulator_options(options.rover, f"a rover handed in ({type(rover).__name__})")
    printed = _Tee(out, keep_output)
    rt = Runtime(Rng(seed), printed, trace=trace, max_steps=options.max_steps, time_limit=options.time_limit)
    if trace is not None:
        trace.write(f"dnpl: seed={seed}\n")
    session = None
    if gbn is None and rover is not None and not (options.bind_rover or uses_rover(linked)):
        options = dataclasses.replace(options, bind_rover=True)  # a rover handed in is bound, as with --rover
    gbn = rover_gbn(linked, options, name) if gbn is None else gbn
    if gbn is not None:
        from dnpl.engine.binding import RoverSession

        seat = {"rover": rover} if world is None else world(options.rover, rt)
        session = RoverSession(options.rover, rt.rng, gbn, scene=scene, record=record, trajectory=trajectory, **seat)
        session.bind(rt)
    denotation = install(rt, linked)
    denotation(rt.globals)
    result = RunResult(seed, printed.getvalue().splitlines(), dict(rt.globals))
    if session is not None:
        o = session.outcome()
        result.success, result.collision, result.reason = o.success, o.collision, o.reason
        result.judged = o.judged
        result.final_pose = None if o.final_pose is None else Pose(*o.final_pose)
        result.estimated_pose = Pose(*o.estimated_pose)
        result.pose_error = None if o.pose_error is None else PoseError(*o.pose_error)
        result.estimated_pose_error = None if o.estimated_pose_error is None else PoseError(*o.estimated_pose_error)
        result.sim_time, result.resamples = o.sim_time, o.resamples
        result.targets, result.executed = o.targets, o.executed
        result.sensed = [Pose(*p) for p in o.sensed]
        result.trajectory = _trajectory(session.driver.log) if trajectory else None
        result.sonar = session.sonar_summary()
        result.session = session
    return result


@dataclass(frozen=True, eq=False)
class Program:
    """A parsed and linked DNP program, ready to run any number of times.

    `sources` maps every file it read (the program and its modules) to its text, for error carets:
    `dnpl.render_error(err, prog.sources)`.
    """

    name: str
    text: str
    linked: Linked = field(repr=False)
    sources: dict[str, str] = field(repr=False, compare=False)
    constants: tuple[tuple[str, float], ...] = ()  # top-level constants set by `with_constants`, (name, value)

    def __repr__(self) -> str:
        lines = self.text.count("\n") + (not self.text.endswith("\n"))
        shown = f", constants={dict(self.constants)!r}" if self.constants else ""
        rover = ", uses_rover=True" if self.uses_rover else ""
        return f"Program({short_repr(self.name, 120)}, {lines} line{'s' if lines != 1 else ''}{rover}{shown})"

    def with_constants(self, values: Mapping[str, float]) -> Program:
        """This program with top-level constants set (`{"t": 0.5}`) as if its text assigned those numbers: a new
        Program sharing the parse (nothing is parsed or checked again); `text` stays the file's, `source_text()`
        has the numbers written in. A name that is not one top-level `NAME = number;` is a StaticError."""
        from dnpl.engine.constants import Constants, with_constants
        from dnpl.errors import StaticError, did_you_mean

        found = Constants(self.linked.main)
        for name in values:
            if found.find(name) is None:
                hint = did_you_mean(name, found.top)
                raise StaticError(f"{self.name} has no top-level constant '{name}'", notes=[hint] if hint else [])
        merged = dict(self.constants) | {name: float(v) for name, v in values.items()}
        return dataclasses.replace(self, linked=with_constants(self.linked, merged), constants=tuple(merged.items()))

    def source_text(self) -> str:
        """The program's text with the constants `with_constants` set written in (every other character kept)."""
        if not self.constants:
            return self.text
        from dnpl.engine.constants import constant_text

        return constant_text(self.linked.main, self.text, dict(self.constants))

    @property
    def uses_rover(self) -> bool:
        """Does the program (or a module it imports) call a rover function?"""
        return uses_rover(self.linked)

    @property
    def files(self) -> list[str]:
        """The program's file and those of the modules it imports (inputs an output must not overwrite)."""
        return [self.name, *(p.file for p in self.linked.modules)]

    def inputs(self, options: RunOptions | None = None) -> list[tuple[str, str]]:
        """Every file a run with `options` reads, as (what, path): the program, each module it imports, and for a
        rover run the GBN it uses (`--gbn`, else NAME.gbn.csv beside the program) — what no output may replace."""
        options = options if options is not None else RunOptions()
        out = [("the program", self.name), *(("the imported module", p.file) for p in self.linked.modules)]
        if options.bind_rover or self.uses_rover:
            from dnpl.engine.binding import default_gbn_path

            gbn = options.rover.gbn if options.rover.gbn is not None else default_gbn_path(self.name)
            if gbn is not None:
                out.append(("the GBN", str(gbn)))
            if options.rover.scene is not None:
                out.append(("the scene", options.rover.scene))
        return out

    def run(
        self,
        seed: int | None = None,
        *,
        max_steps: int | None = None,
        trace: TextIO | None = None,
        rover: bool | RoverInterface | None = None,
        out: TextIO | None = None,
        keep_output: bool = True,
        options: RunOptions | None = None,
        record: bool = False,
        **rover_options: Unpack[RoverKeywords],
    ) -> RunResult:
        """Run once. `seed` None draws a fresh one (in the result); `trace` a text stream for the guard trace;
        `out` a text stream that also gets the printed lines as they are printed (`keep_output=False`: only there,
        `output` stays empty, for programs that print millions of lines); `rover=True` binds the simulated rover
        to a program that calls no rover function, and `rover=` an object with the rover interface
        (`dnpl.rover.interface.RoverInterface`: time, command, advance) drives that rover instead of the simulated
        one (a rover without `truth()` gives a run that is not judged); `record=True` keeps what
        `RunResult.write_bag` needs; rover options (`slip=0.1`, `fusion=False`, `gbn="x.csv"`, `scene="x.toml"`, …)
        as keywords, or all options at once as `options=RunOptions(...)` (keywords then override it)."""
        keywords: dict[str, Any] = dict(rover_options)
        if max_steps is not None:
            keywords["max_steps"] = max_steps
        handed = None
        if isinstance(rover, bool):
            keywords["rover"] = rover
        elif rover is not None:
            handed = _checked_rover(rover)
        options = RunOptions.from_keywords(options, **keywords)
        seed = fresh_seed() if seed is None else check_value(SEED, seed)
        trace, out = text_stream("trace", trace), text_stream("out", out)
        if not isinstance(keep_output, bool):
            raise wrong_type("keep_output", "True or False", keep_output)
        if not isinstance(record, bool):
            raise wrong_type("record", "True or False", record)
        return execute(self.name, self.linked, options, seed, out, trace, keep_output, rover=handed, record=record)


def _checked_rover(rover: object) -> RoverInterface:
    """`rover` if it has the rover interface (time, command, advance), else a UsageError saying what it lacks."""
    missing = [name for name in ("time", "command", "advance") if not hasattr(rover, name)]
    if missing:
        raise UsageError(
            f"rover: a {type(rover).__name__} is not a rover (it has no {', '.join(missing)})",
            notes=["rover=True binds the simulated rover; an object needs time, command(v, ω) and advance(d)"],
        )
    return cast("RoverInterface", rover)  # checked by name: a Protocol's isinstance checks no more


def load_source(text: str, name: str = "<string>", *, sources: dict[str, str] | None = None) -> Program:
    """A Program from its text; `name` is what errors and traces call it. `sources` (a dict) receives every
    file's text as it is read, also when loading fails, so that the error can be drawn with its caret."""
    if not isinstance(text, str):
        hint = ["a file's program: dnpl.load(path)"] if isinstance(text, os.PathLike) else []
        raise wrong_type("text", "the program's text, a str", text, notes=hint)
    if not isinstance(name, str):
        raise wrong_type("name", "a str", name)
    if sources is not None and not isinstance(sources, dict):
        raise wrong_type("sources", "a dict (it receives every file's text)", sources)
    sources = {} if sources is None else sources
    sources[name] = text
    return Program(name, text, link_program(name, text, sources), sources)


def load(path: str | os.PathLike[str], *, sources: dict[str, str] | None = None) -> Program:
    """A Program from a file (modules it imports are read beside it, then from the standard library).

    `path` is a str or an os.PathLike (pathlib.Path) naming a text file; bytes are refused (decode a bytes path
    with os.fsdecode; program text goes to `load_source`). A missing file raises an InputError that is also a
    FileNotFoundError, an unreadable one a PermissionError."""
    from dnpl.fileio import read_text

    name = os.fspath(path) if isinstance(path, os.PathLike) else path
    if not isinstance(name, str):
        notes = ["decode a bytes path with os.fsdecode(path); program text goes to dnpl.load_source(text)"]
        notes = notes if isinstance(name, bytes) else []
        raise wrong_type("path", "a file name, a str or an os.PathLike such as pathlib.Path", path, notes=notes)
    return load_source(read_text(name, "program"), name, sources=sources)


def require_program(value: object, argument: str = "program") -> Program:
    """`value` if it is a Program; else the UsageError that says how to make one (the API's entry points)."""
    if isinstance(value, Program):
        return value
    notes = []
    if isinstance(value, (str, os.PathLike)):
        notes = [f"load it first: dnpl.load({os.fspath(value)!r}), or dnpl.load_source(text) for a program's text"]
    raise wrong_type(argument, "a dnpl.Program (from dnpl.load(path) or dnpl.load_source(text))", value, notes=notes)
