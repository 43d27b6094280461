"""Runs stepped in lockstep (`dnpl.engine.lockstep`, `--batch K`) are the runs alone: every seed's judgement,
resamples, poses, executed motions and sonar counts equal `dnpl run --seed S`'s (bit for bit, on one installation),
the generator ends where it ends alone, whatever K and whichever runs share the batch; and a run that fails — a DNP
runtime error, the step bound, the simulated-time bound, a diverged filter — fails alone, with its single error."""

from __future__ import annotations

import functools
import gc
import math
from pathlib import Path

import pytest

from dnpl.engine.lockstep import Lockstep
from dnpl.engine.options import RunOptions
from dnpl.engine.run import execute, load, load_source, rover_gbn
from dnpl.errors import DnplError
from dnpl.render import render_error

PROGRAMS = Path(__file__).resolve().parent.parent / "programs"

PARKING = load(PROGRAMS / "parking.dnp")
CONDITIONS = {
    "nominal": {},
    "slip": {"slip": 0.1},
    "slip patch": {"slip": 0.2, "slip_patch": (1.55, 0.80, 1.80, 1.30)},
    "start error": {"start_noise": 0.05},
    "stop error": {"stop_error": 0.02},
    "actuator noise": {"actuator_noise": 0.1},
    "sonar": {"sonar": True},
    "sonar, start error": {"sonar": True, "start_noise": 0.05},
    "encoders only": {"fusion": False},
}


SEEDS = (100, 101, 102)


def outcome(run) -> tuple:
    """What a run is: its judgement, resamples, poses, motions, sonar counts, variables, output, the generator's
    next draw (so also how many it drew), or the rendered error."""
    if isinstance(run, BaseException):
        return ("error", render_error(run, PARKING.sources) if isinstance(run, DnplError) else repr(run))
    trajectory = run.trajectory
    return (
        run.success,
        run.collision,
        run.reason,
        run.resamples,
        tuple(run.final_pose),
        tuple(run.estimated_pose),
        tuple(run.targets),
        tuple(run.executed),
        run.sim_time,
        run.sonar,
        run.output,
        run.variables,
        trajectory.time.tobytes() + trajectory.true.tobytes() + trajectory.estimated.tobytes(),
        run.session.engine.rng.normal(),
    )


def alone(program, options: RunOptions, seed: int):
    """The run alone (`dnpl run --seed S`); parking.dnp's once per (options, seed) in this module."""
    return parking_alone(options, seed) if program is PARKING else run_alone(program, options, seed)


@functools.cache
def parking_alone(options: RunOptions, seed: int):
    return run_alone(PARKING, options, seed)


def run_alone(program, options: RunOptions, seed: int):
    try:
        return outcome(
            execute(program.name, program.linked, options, seed, gbn=rover_gbn(program.linked, options, program.name))
        )
    except DnplError as err:
        return outcome(err)


def together(program, runs: list[tuple[RunOptions, int]], size: int, world_of=None) -> list:
    """Each (options, seed) run in one Lockstep, at most `size` at a time, new runs joining as others end."""
    lockstep = Lockstep()
    results: dict[int, object] = {}
    handles = {}
    pending = list(enumerate(runs))

    def run(k: int, options: RunOptions, seed: int):
        def body(world):
            w = world if world_of is None else world_of(k, world)
            try:
                gbn = rover_gbn(program.linked, options, program.name)
                return execute(program.name, program.linked, options, seed, gbn=gbn, world=w)
            except DnplError as err:
                return err

        return body

    while pending or lockstep.running:
        while pending and lockstep.running < size:
            k, (options, seed) = pending.pop(0)
            handles[id(lockstep.start(run(k, options, seed)))] = k
        for handle, value in lockstep.step():
            results[handles[id(handle)]] = value
    return [outcome(results[k]) for k in range(len(runs))]


@pytest.mark.parametrize("condition", list(CONDITIONS))
def test_runs_together_are_the_runs_alone(condition):
    options = RunOptions.from_keywords(**CONDITIONS[condition])
    seeds = SEEDS
    expected = [alone(PARKING, options, s) for s in seeds]
    assert together(PARKING, [(options, s) for s in seeds], size=2) == expected


@pytest.mark.slow  # about 10 s: every world at several sizes
def test_worlds_mixed_in_one_lockstep_and_any_size():
    """Every condition's runs in one lockstep (benches by world: with and without sonar, UKF and dead reckoning),
    joining and leaving at different times, at K = 1, 5 and 32: each run is its run alone."""
    runs = [(RunOptions.from_keywords(**CONDITIONS[c]), SEEDS[k % len(SEEDS)]) for k, c in enumerate(CONDITIONS)]
    expected = [alone(PARKING, o, s) for o, s in runs]
    for size in (1, 5, 32):
        assert together(PARKING, runs, size) == expected


@pytest.mark.slow
@pytest.mark.parametrize("condition", ["nominal", "slip", "start error", "stop error", "sonar"])
def test_two_hundred_seeds_together_are_the_runs_alone(condition):
    options = RunOptions.from_keywords(**CONDITIONS[condition])
    seeds = list(range(200))
    assert together(PARKING, [(options, s) for s in seeds], size=64) == [alone(PARKING, options, s) for s in seeds]


# ---------------------------------------------------------------- failures stay with their run

FAILING = """
z = 0;
nwhile (currentDistance < targetLocation1, sigma1) { moving(); currentDistance = getPose(); }
updateTargetLocations();
nif (0 < 1, 1) y = 1; else y = 1 / z;
nwhile (currentAngle < targetLocation2, sigma2) { turning(); currentAngle = getAngle(); }
updateTargetLocations();
"""


def program_with_gbn(text: str):
    prog = load_source(text, "<failing>")
    return prog, RunOptions.from_keywords(gbn=str(PROGRAMS / "parking.gbn.csv"))


def assert_each_alone(program, runs, size=8, world_of=None, alone_of=None):
    expected = [alone_of(k, o, s) if alone_of else alone(program, o, s) for k, (o, s) in enumerate(runs)]
    got = together(program, runs, size, world_of)
    assert got == expected
    return expected


def test_a_runtime_error_fails_its_run_alone():
    prog, options = program_with_gbn(FAILING)
    expected = assert_each_alone(prog, [(options, s) for s in range(12)])
    errors = [e for e in expected if e[0] == "error"]
    assert errors and len(errors) < len(expected)  # p ≈ 0.16 per run: some divide by zero, some do not
    assert all("division by zero" in e[1] for e in errors)


def test_the_step_bound_and_the_simulated_time_bound_fail_their_runs_alone():
    """Bounds at the median of ten runs' loop iterations and simulated times: about half the runs exceed each."""
    base = RunOptions.from_keywords(**CONDITIONS["actuator noise"])
    seeds = range(8)
    gbn = rover_gbn(PARKING.linked, base, PARKING.name)
    runs = [execute(PARKING.name, PARKING.linked, base, s, gbn=gbn) for s in seeds]
    iterations = sorted(int((r.trajectory.motion > 0).sum()) for r in runs)  # one moving()/turning() per iteration
    times = sorted(r.sim_time for r in runs)
    for bound, words in (({"max_steps": iterations[4]}, "step bound"), ({"max_sim_time": times[4]}, "time bound")):
        options = RunOptions.from_keywords(base, **bound)
        expected = assert_each_alone(PARKING, [(options, s) for s in seeds])
        errors = [e for e in expected if e[0] == "error"]
        assert 0 < len(errors) < len(expected), bound
        assert all(words in e[1] for e in errors), bound


def alone_poisoned(options: RunOptions, seed: int, cycle: int):
    """The run alone, its UKF's covariance made non-finite before its `cycle`-th control cycle's readings."""
    from dnpl.engine.binding import perturbation
    from dnpl.fusion.estimators import make_estimator
    from dnpl.rover.robot import EFFECTIVE_TRACK_M, SimulatedRover
    from dnpl.rover.scene import default_scene

    def world(rover_options, rt):
        scene = default_scene()
        rover = SimulatedRover(scene, rt.rng, perturbation(rover_options))
        est = make_estimator(scene.start, rover.noise, EFFECTIVE_TRACK_M)
        count = [0]

        def step(v, w):
            count[0] += 1
            if count[0] == cycle:
                est.ukf.P[3, 3] = math.nan
                est.ukf._fresh = False
            rover.command(v, w)
            est.process(rover.advance(0.1))

        return {"rover": rover, "estimator": est, "step": step}

    gbn = rover_gbn(PARKING.linked, options, PARKING.name)
    try:
        return outcome(execute(PARKING.name, PARKING.linked, options, seed, gbn=gbn, world=world))
    except Exception as exc:  # a DnplError, or what a sweep records as an internal error
        return outcome(exc)


def poisoned_seat(world, cycle: int):
    """The lockstep's world for a run, its filter's covariance made non-finite before its `cycle`-th step."""

    def seat(rover_options, rt):
        got = world(rover_options, rt)
        inner, view = got["step"], got["estimator"].view
        count = [0]

        def step(v, w):
            count[0] += 1
            if count[0] == cycle:
                filters = view._batch
                c = filters.column[view.slot]
                filters.P[c, 3, 3] = math.nan
                filters.fresh[c] = False
            inner(v, w)

        return {**got, "step": step}

    return seat


def test_a_diverged_filter_fails_its_run_alone_with_its_single_error():
    """Run 2's covariance is made non-finite at its 30th control cycle, alone and in the batch: it fails with the
    error it has alone, at the same place; every other run is its run alone."""
    options, bad, cycle = RunOptions(), 2, 30
    runs = [(options, 300 + k) for k in range(6)]
    expected = [alone(PARKING, o, s) if k != bad else alone_poisoned(o, s, cycle) for k, (o, s) in enumerate(runs)]
    assert expected[bad][0] == "error" and all(e[0] != "error" for k, e in enumerate(expected) if k != bad)
    got = together(PARKING, runs, 4, lambda k, world: poisoned_seat(world, cycle) if k == bad else world)
    assert got == expected


def test_an_exception_in_a_run_is_its_value_and_the_others_go_on():
    """A run whose function raises a non-DNP exception (a bug) ends with it; the Lockstep raises it, and the run is
    gone from its bench."""
    lockstep: Lockstep = Lockstep()
    options = RunOptions()
    gbn = rover_gbn(PARKING.linked, options, PARKING.name)

    def boom(world):
        raise RuntimeError("boom")

    lockstep.start(lambda world: execute(PARKING.name, PARKING.linked, options, 1, gbn=gbn, world=world))
    lockstep.start(boom)
    with pytest.raises(RuntimeError, match="boom"):
        while lockstep.running:
            lockstep.step()
    assert gc.get_freeze_count() == 0  # what a step froze is unfrozen when a run's exception escapes it


def test_runs_leave_no_cyclic_garbage_and_nothing_frozen():
    """A Lockstep freezes what its runs keep between steps (out of the collector's walks), and unfreezes it when the
    last run ends; a run that ended leaves nothing that only a collection would free (seat and greenlet let go)."""
    options = RunOptions()
    runs = [(options, s) for s in SEEDS] * 2
    together(PARKING, runs[:2], 2)  # warm: caches filled once
    gc.collect()
    collecting = gc.isenabled()
    gc.disable()
    try:
        got = together(PARKING, runs, 3)
        assert gc.get_freeze_count() == 0
        assert gc.collect() == 0
    finally:
        if collecting:
            gc.enable()
    assert got == [alone(PARKING, o, s) for o, s in runs]


@pytest.mark.parametrize("enabled", [True, False])
def test_the_collector_is_left_as_it_was_and_a_hosts_freeze_kept(enabled):
    """A Lockstep pauses the process's collector within a step: on or off before, it is the same after; what the
    host froze itself (before a fork, say) stays frozen."""
    options = RunOptions()
    runs = [(options, s) for s in SEEDS]
    host = [[k] for k in range(1000)]  # what the host keeps, and freezes
    before = gc.isenabled()
    gc.freeze()
    try:
        (gc.enable if enabled else gc.disable)()
        got = together(PARKING, runs, 2)
        assert gc.isenabled() is enabled
        tracked = {id(o) for o in gc.get_objects()}  # the permanent generation's objects are not among them
        assert id(host) not in tracked and not any(id(h) in tracked for h in host)
    finally:
        gc.unfreeze()
        (gc.enable if before else gc.disable)()
    assert got == [alone(PARKING, o, s) for o, s in runs]


def test_locksteps_in_two_threads_leave_the_collector_on():
    """Two Locksteps stepping at once in two threads (a Dask worker's tasks): the collector is on again after both,
    and each thread's runs are its runs alone."""
    import threading

    options = RunOptions()
    runs = [(options, s) for s in SEEDS]
    got: dict[int, list] = {}
    assert gc.isenabled()
    threads = [threading.Thread(target=lambda k=k: got.__setitem__(k, together(PARKING, runs, 2))) for k in (0, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert got[0] == got[1] == [alone(PARKING, o, s) for o, s in runs]
