"""Runs of rover programs stepped in lockstep: one greenlet per run, their rovers and filters as arrays.

Each run keeps its own interpreter state: its program runs in a greenlet of its own (`dnpl.engine.run.execute`,
unchanged) whose Driver's control cycle (`step(v, ω)`, the seam of `dnpl.engine.motion.Driver`) posts the command
and hands control back to the stepper. When every run of a bench has posted its command, the stepper steps them
all at once — `BatchRover.command`, `BatchRover.advance(0.1)`, `BatchUkf.process` — and resumes each run, which
runs its program on to its next control cycle (or to its end):

    lockstep = Lockstep()
    handle = lockstep.start(lambda world: execute(..., world=world))   # world: builds the run's seat when it binds
    while lockstep.running:
        for handle, value in lockstep.step(): ...                      # runs that ended in this step, in order

A bench holds the runs that can share arrays: the same scene geometry, the same sonar hardware (or none) and the
same estimator kind (the UKF, or dead reckoning fed each run's column of readings). Every run's numbers are those
of the same run alone (`dnpl run --seed S`): its draws come from its own generator in the single run's order, the
batched rover and filter are the single ones' arithmetic to the bit (tests/test_lockstep.py), and a run that
fails (a runtime error, the step or simulated-time bound, a diverged filter) ends alone, as it would alone.

The cyclic garbage collector: K live runs hold a large, long-lived heap (each run's compiled program is some
hundreds of closures and cells, its log a row per control cycle), and Python's collector walks all of it at each
full collection, which comes each time that heap has grown by a quarter: about a fifth of a batch's time at
K = 256. A run makes no cyclic garbage (an ended run's seat lets go of its greenlet and its closures), so the
collector is paused within a step, what is alive after it is frozen (`gc.freeze`: left out of collections), and
once as many runs as the batch held have ended since the last time, everything is unfrozen and collected once;
nothing stays frozen after the last run ends, and a collector that was off stays off. Locksteps stepping in
several threads at once (a Dask worker's) share the collector: it is back on when the last of them leaves its
step, only a Lockstep stepping alone freezes, and what a host froze itself is never unfrozen. Only when garbage
is reclaimed changes, never what a run computes.

A run's wall-time limit (`--time-limit`) counts the time its own program ran plus its share of each batched step
(the step's time over the runs in it), not the time it waited while the other runs ran theirs.
"""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import greenlet

from dnpl.fusion.estimators import FusionDivergedError
from dnpl.rover.robot import CONTROL_PERIOD_S

if TYPE_CHECKING:
    from dnpl.engine.options import RoverOptions
    from dnpl.fusion.batch import BatchUkf
    from dnpl.fusion.estimators import Estimator
    from dnpl.fusion.ranges import RangeModel
    from dnpl.geometry import Pose
    from dnpl.lang.runtime import Runtime
    from dnpl.rover.batch import BatchRover
    from dnpl.rover.batch_state import RunView
    from dnpl.rover.scene import Scene

T = TypeVar("T")
# What `execute(..., world=...)` calls when the run binds its rover: (its options, its runtime) → the keywords of
# `RoverSession` (rover, estimator, step).
World = Callable[["RoverOptions", "Runtime"], dict[str, Any]]


class SeatRover:
    """One run's rover in a bench: the batch's view of it, with the time and true pose of the last step kept as
    attributes (the Driver reads them every control cycle); everything else is the view's."""

    def __init__(self, view: RunView) -> None:
        self.view = view
        self.time: float = view.time
        self.true_pose: Pose = view.true_pose

    def __getattr__(self, name: str) -> Any:
        return getattr(self.view, name)


class SeatFilter:
    """One run's UKF in a bench: the batch's view of it, with the pose of the last step kept as an attribute."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self.pose: Pose = view.pose

    @property
    def range_verdicts(self) -> Any:
        return self.view.range_verdicts

    @range_verdicts.setter
    def range_verdicts(self, value: Any) -> None:
        self.view.range_verdicts = value

    def __getattr__(self, name: str) -> Any:
        return getattr(self.view, name)


@dataclass(eq=False)
class _Seat:
    """One run: its greenlet, its runtime, where it sits (bench, slot) and the command it posted."""

    run: Any  # its greenlet
    rt: Runtime | None = None
    bench: _Bench | None = None
    slot: int = -1
    estimator: Any = None  # SeatFilter, or a DeadReckoning fed its column of readings
    rover: SeatRover | None = None
    v: float = 0.0
    w: float = 0.0
    failure: BaseException | None = None  # raised in the run when it resumes (its filter diverged)
    told: bool = False  # the failure was handed to the run (once)


@dataclass(eq=False)
class _Bench:
    """The runs sharing one BatchRover (and one BatchUkf, for UKF runs); `seats` by slot."""

    rovers: BatchRover
    filters: BatchUkf | None
    ranges: RangeModel | None
    seats: dict[int, _Seat] = field(default_factory=dict)
    share_s: float = 0.0  # the last step's time per run


@dataclass(eq=False)
class Handle(Generic[T]):
    """A run started in a Lockstep; `start` returns it and `step` hands it back with the run's value."""

    seat: _Seat


# The collector is the process's, and Locksteps may step in several threads at once (a Dask worker runs a task per
# thread): the first one into a step turns the collector off and the last one out turns it back on, if it was on;
# only a Lockstep stepping alone freezes, and only what a Lockstep froze is unfrozen (never what the host froze
# itself, e.g. before a fork).
_collector = threading.Lock()
_stepping = 0  # Locksteps within a step, in every thread
_was_enabled = False  # the collector's state when the first of them began
_frozen = False  # the permanent generation holds what a Lockstep froze, and nothing a host froze


def _pause_collector() -> None:
    global _stepping, _was_enabled
    with _collector:
        if _stepping == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        _stepping += 1


def _restart_collector() -> None:
    global _stepping
    with _collector:
        _stepping -= 1
        if _stepping == 0 and _was_enabled:
            gc.enable()


def _host_froze() -> bool:
    """Does the permanent generation hold what the host froze? (`gc.get_freeze_count` walks it: asked once a
    Lockstep.)"""
    with _collector:
        return not _frozen and gc.get_freeze_count() > 0


def _freeze() -> None:
    global _frozen
    with _collector:
        if _stepping == 1:
            gc.freeze()
            _frozen = True


def _unfreeze() -> None:
    global _frozen
    with _collector:
        if _frozen:
            gc.unfreeze()
            _frozen = False


class Lockstep(Generic[T]):
    """Runs stepped in lockstep in this thread; see the module's docstring."""

    def __init__(self) -> None:
        self._hub = greenlet.getcurrent()
        self._new: list[tuple[Handle[T], Callable[[World], T]]] = []
        self._benches: dict[Hashable, _Bench] = {}
        self._handles: dict[int, Handle[T]] = {}  # id(seat) → its handle
        self._ended: list[tuple[Handle[T], T]] = []
        self.running = 0
        self._turnover = 0  # runs ended since the last full collection
        self._largest = 0  # the most runs alive at once since then
        self._may_freeze = not _host_froze()  # never mixed with what the host froze itself

    def start(self, fn: Callable[[World], T]) -> Handle[T]:
        """A run `fn(world)`, started at the next `step` (`world` builds its seat when it binds the rover)."""
        seat = _Seat(None)
        handle: Handle[T] = Handle(seat)
        self._handles[id(seat)] = handle
        self._new.append((handle, fn))
        self.running += 1
        return handle

    def step(self) -> list[tuple[Handle[T], T]]:
        """Start the new runs, step every bench once, resume its runs; the runs that ended, in the order they did.

        An exception that escapes a run's `fn` is raised here (after the bench's other runs stop at their next
        control cycle, they stay suspended: the Lockstep is then unusable)."""
        new, self._new = self._new, []
        _pause_collector()  # within a step the runs make no cyclic garbage; what they keep is frozen after it
        try:
            for handle, fn in new:
                seat = handle.seat
                seat.run = greenlet.greenlet(self._body(seat, fn))
                self._resume(seat)
            for bench in list(self._benches.values()):
                if bench.seats:
                    self._advance(bench)
            ended, self._ended = self._ended, []
            self._collect(len(ended))
        except BaseException:
            _unfreeze()
            raise
        finally:
            _restart_collector()
        return ended

    def _collect(self, ended: int) -> None:
        """Unfreeze and collect once the batch has turned over (see the module's docstring), or the last run ended."""
        self._largest = max(self._largest, self.running + ended)
        self._turnover += ended
        if self.running == 0:
            _unfreeze()
            self._turnover = self._largest = 0  # a batch started later counts from its own start
        elif self._turnover >= self._largest:
            _unfreeze()
            gc.collect()
            self._turnover = self._largest = 0
        elif self._may_freeze:
            _freeze()  # what the runs keep (and all else alive) out of the collector's walks

    # -- inside a run ---------------------------------------------------------------------

    def _body(self, seat: _Seat, fn: Callable[[World], T]) -> Callable[[], T]:
        def world(options: RoverOptions, rt: Runtime) -> dict[str, Any]:
            return self._seat(seat, options, rt)

        return lambda: fn(world)

    def _seat(self, seat: _Seat, options: RoverOptions, rt: Runtime) -> dict[str, Any]:
        """The run binds its rover: a slot in the bench of its world; its rover, estimator and control cycle."""
        from dnpl.engine.binding import perturbation, scene_of, sonar_config
        from dnpl.fusion.estimators import make_estimator
        from dnpl.rover.robot import EFFECTIVE_TRACK_M

        scene = scene_of(options)  # as RoverSession builds it (the --scene file, else the default scene)
        sonar = sonar_config(options)
        bench = self._bench(scene, sonar, options.fusion)
        slot = bench.rovers.add(
            rt.rng, perturbation(options), scene=scene, noise_as_std=options.noise_as == "std", sonar=sonar
        )
        view = bench.rovers.view(slot)
        estimator: Estimator | SeatFilter
        if bench.filters is not None:
            got = bench.filters.add(scene.start, view.noise, EFFECTIVE_TRACK_M, ranges=bench.ranges)
            assert got == slot, "a bench adds and removes its rovers and filters together"
            estimator = SeatFilter(bench.filters.view(slot))
        else:
            estimator = make_estimator(scene.start, view.noise, EFFECTIVE_TRACK_M, fusion=False)
        seat.rt, seat.bench, seat.slot = rt, bench, slot
        seat.rover, seat.estimator = SeatRover(view), estimator
        bench.seats[slot] = seat
        return {"rover": seat.rover, "estimator": estimator, "step": self._step_of(seat)}

    def _step_of(self, seat: _Seat) -> Callable[[float, float], None]:
        hub = self._hub
        clock = time.monotonic

        def step(v: float, w: float) -> None:
            """The run's control cycle: post the command, wait for the bench's step, go on from its readings."""
            seat.v, seat.w = v, w
            rt = seat.rt
            if rt is not None and rt.deadline is not None:
                t0 = clock()
                hub.switch()
                assert seat.bench is not None
                rt.deadline += (clock() - t0) - seat.bench.share_s  # the time it waited is not its own
            else:
                hub.switch()
            if seat.failure is not None:
                failure, seat.failure = seat.failure, None
                raise failure

        return step

    # -- the stepper ----------------------------------------------------------------------

    def _bench(self, scene: Scene, sonar: Any, fusion: bool) -> _Bench:
        """The bench of runs in this scene's geometry with these sonars (None: none) and this estimator."""
        hardware = None if sonar is None else (sonar.spec, sonar.rings, sonar.period_s, sonar.incidence_limit_rad)
        geometry = (scene.obstacles, scene.curb_y, scene.rover_length_m, scene.rover_width_m)
        key = (geometry, hardware, fusion)
        bench = self._benches.get(key)
        if bench is None:
            from dnpl.engine.binding import FILTER_SONAR  # the filter's model, whatever the world's rings do
            from dnpl.fusion.batch import BatchUkf
            from dnpl.fusion.ranges import RangeModel
            from dnpl.rover.batch import BatchRover

            ranges = None if sonar is None or not fusion else RangeModel(scene.segments(), FILTER_SONAR)
            bench = _Bench(BatchRover(scene), BatchUkf() if fusion else None, ranges)
            self._benches[key] = bench
        return bench

    def _advance(self, bench: _Bench) -> None:
        """One control period for every run of the bench (each has posted its command), then resume each."""
        import numpy as np

        t0 = time.monotonic()
        rovers, filters = bench.rovers, bench.filters
        slots = rovers.slots
        seats = [bench.seats[s] for s in slots]
        rovers.command(np.array([s.v for s in seats]), np.array([s.w for s in seats]))
        readings = rovers.advance(CONTROL_PERIOD_S)
        if filters is not None:
            filters.process(readings)
            for slot, why in filters.diverged.items():
                seat = bench.seats[slot]
                if not seat.told:
                    seat.failure, seat.told = _diverged(why), True
            poses = filters.poses.tolist()
            for seat, pose in zip(seats, poses):
                seat.estimator.pose = (pose[0], pose[1], pose[2])
        else:
            for k, seat in enumerate(seats):
                seat.estimator.process(readings.readings(k))
        times = rovers.times.tolist()
        true = rovers.true_poses.tolist()
        for seat, t, pose in zip(seats, times, true):
            rover = seat.rover
            assert rover is not None
            rover.time, rover.true_pose = t, (pose[0], pose[1], pose[2])
        bench.share_s = (time.monotonic() - t0) / len(seats)
        for seat in seats:
            self._resume(seat)

    def _resume(self, seat: _Seat) -> None:
        """Run the seat's program on to its next control cycle; if it ended, it leaves its bench."""
        value = seat.run.switch()
        if not seat.run.dead:
            return
        bench = seat.bench
        if bench is not None:
            del bench.seats[seat.slot]
            bench.rovers.remove(seat.slot)
            if bench.filters is not None:
                bench.filters.remove(seat.slot)
        self.running -= 1
        self._ended.append((self._handles.pop(id(seat)), value))
        # the seat, its greenlet and the run's closures refer to each other: without those references what the
        # run leaves is freed at once, not by a collection
        seat.run = seat.rt = seat.bench = seat.estimator = seat.rover = None


def _diverged(why: BaseException) -> BaseException:
    """What the run raises when its filter diverged: the single filter's error (FusionDivergedError for a
    non-finite state; the square root's own error when, alone, that error would have stopped it)."""
    if type(why) is ValueError and str(why) == "non-finite state or covariance":
        return FusionDivergedError("sensor fusion diverged (non-finite state or covariance)")
    return why
