"""Expert demonstrations (paper §4): a skilled driver parks the simulated rover; successful runs become traces.

The expert watches the real rover (the true pose) and drives seven motions — reverse, turn left,
reverse, turn right, reverse, turn right, reverse — choosing each from where the rover really
is: a diagonal at about 45° (rover.md's plan), bent once by a small right turn, aims at a point
F just in front of the spot; the last turn straightens up there (clear of the front car) and the
last reverse ends at the spot's centre. Where it starts the diagonal varies from run to run and it
is a little imprecise, so later motions compensate for earlier ones.

What is recorded is each motion's executed value measured on the true pose (the simulator's
ground truth, standing in for the lab's tracking of the demonstrations). Recording the rover's
own fused estimate instead adds ~2 cm of encoder noise to every value: the learned coefficients
shrink towards 0 (regression dilution) and parking.dnp then parked 85–92 % of nominal runs
instead of 97–99 % (measured, 60–100 seeds).

With the state recorded (`dnpl expert --record-state`) a demonstration also holds the pose at every motion
boundary — at the start and after each motion, measured on what `record` says (the truth or the rover's
estimate) and expressed in the parking spot's frame — the sensed state of a GBN with state nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from dnpl.engine.motion import DEFAULT_MAX_SIM_TIME_S, Driver, SimTimeExceeded, motion_for
from dnpl.gbn.model import Node
from dnpl.geometry import Pose, in_frame

if TYPE_CHECKING:
    from collections.abc import Callable

    from dnpl.rng import Rng
    from dnpl.rover.robot import Perturbation, SimulatedRover
    from dnpl.rover.scene import Scene
    from dnpl.rover.sonar import SonarConfig

PLAN = (
    Node("move", "backward"),  # l1 along the lane
    Node("turn", "left"),  # α1: tail towards the curb
    Node("move", "backward"),  # l2 first part of the diagonal
    Node("turn", "right"),  # α2: a small bend, aiming at F
    Node("move", "backward"),  # l3 second part, ends at F
    Node("turn", "right"),  # α3: straighten up
    Node("move", "backward"),  # l4 into the spot
)
# Listing 1's five motions: the same without the bend (l1, α1, one diagonal to F, straighten, l3).
PLAN5 = PLAN[:2] + PLAN[4:]
PLANS = {7: PLAN, 5: PLAN5}

# The expert's preferences: mean and standard deviation, drawn once per demonstration.
# The choice of where to start the diagonal varies most; the rest of the plan follows from where
# the rover is. (Wide preferences on the later legs would make each motion depend on more than
# its predecessor, which a chain GBN cannot represent: measured, they doubled the learned σ².)
L1_M = (0.65, 0.025)
BEND_RAD = (math.radians(10.0), math.radians(0.2))  # α2, the bend of the diagonal
L3_M = (0.33, 0.002)  # length of the diagonal's second part
L4_M = (0.15, 0.002)  # F lies this far in front of the goal
# Imprecision of a human at the controls: added to every chosen target.
SLOPPY_M = 0.001
SLOPPY_RAD = math.radians(0.1)
MAX_ATTEMPTS_PER_DEMO = 20


@dataclass
class Demonstration:
    """One expert run: did it park, the executed value of each motion (m or rad) and the pose at the start and after
    each motion (spot's frame: m, m, rad), both measured on the truth or on the estimate (`demonstrate`'s `record`);
    `timed_out`: the attempt was stopped at the bound on simulated time (a failure, its values those driven so far)."""

    success: bool
    values: list[float]
    states: list[Pose]
    timed_out: bool = False

    def row(self) -> list[float]:
        """The nodes of a GBN with state nodes in order: x0 y0 theta0 m1 x1 y1 theta1 …"""
        out = list(self.states[0])
        for value, pose in zip(self.values, self.states[1:]):
            out += [value, *pose]
        return out


def _plan_value(step: int, pose: Pose, goal: Pose, prefs: dict[str, float]) -> float:
    """The expert's choice for motion `step` (0-based) given the true pose before it."""
    x, y, th = pose
    gx, gy = goal[0], goal[1]
    bend, l3, l4 = prefs["bend"], prefs["l3"], prefs["l4"]
    fx, fy = gx + l4, gy  # F: where the diagonal ends
    if step == 0:
        return prefs["l1"]
    if prefs["motions"] == 5:  # l1, α1 aims the tail at F, l2 = the diagonal to F, α2 straightens, l3
        if step == 1:
            return math.atan2(y - fy, x - fx) - th
        step += 2
    if step == 1:  # turn left to the heading whose diagonal, bent once, reaches F
        wx = x - fx - l3 * math.cos(math.atan2(y - fy, x - fx) - bend / 2)
        wy = y - fy - l3 * math.sin(math.atan2(y - fy, x - fx) - bend / 2)
        return math.atan2(wy, wx) - th
    if step == 2:  # reverse l2 along the heading we have, so that the bent second part reaches F
        dx, dy = x - fx, y - fy
        h2 = th - bend
        c1, s1, c2, s2 = math.cos(th), math.sin(th), math.cos(h2), math.sin(h2)
        return (dx * s2 - dy * c2) / (c1 * s2 - s1 * c2)
    if step == 3:  # turn right to aim the tail at F
        return th - math.atan2(y - fy, x - fx)
    if step == 4:  # reverse to F, measured along the heading
        return (x - fx) * math.cos(th) + (y - fy) * math.sin(th)
    if step == 5:  # straighten up
        return th
    return (x - gx) * math.cos(th) + (y - gy) * math.sin(th)  # reverse to the goal


def demonstrate(
    rng: Rng,
    scene: Scene,
    *,
    motions: int = 7,
    noise_as_std: bool = False,
    perturbation: Perturbation | None = None,
    record: str = "truth",
    sonar: SonarConfig | None = None,
    max_sim_time_s: float = DEFAULT_MAX_SIM_TIME_S,
) -> Demonstration:
    """One expert parking run of `motions` (7 or 5) motions on a fresh simulated rover.

    `record` "truth": each value is the motion measured on the true pose; "estimate": on the rover's fused
    estimate, the engine's executed value (what a robot logging itself would write). The expert drives on
    the truth either way. `sonar` (a SonarConfig) gives the rover its sonar rings and its UKF their ranges. An
    attempt whose rover drives longer than `max_sim_time_s` of simulated time is stopped there and fails (`timed_out`).
    """
    if record not in ("truth", "estimate"):
        raise ValueError(f"record must be 'truth' or 'estimate', got {record!r}")
    from dnpl.fusion.estimators import UkfEstimator
    from dnpl.fusion.ranges import RangeModel
    from dnpl.rover.robot import EFFECTIVE_TRACK_M, Perturbation, SimulatedRover
    from dnpl.rover.sonar import P3AT_SONAR

    rover = SimulatedRover(scene, rng, perturbation or Perturbation(), noise_as_std=noise_as_std, sonar=sonar)
    ranges = None if rover.sonar is None else RangeModel(scene.segments(), P3AT_SONAR)  # the filter's model
    estimator = UkfEstimator(scene.start, rover.noise, EFFECTIVE_TRACK_M, ranges=ranges)
    driver = Driver(rover, estimator, max_sim_time_s=max_sim_time_s, stop_on_truth=True)

    def sensed() -> Pose:
        return in_frame(rover.true_pose if record == "truth" else estimator.pose, scene.goal)

    values: list[float] = []
    states: list[Pose] = []
    try:
        _drive_plan(driver, rover, rng, scene, motions, record, sensed, values, states)
    except SimTimeExceeded:
        return Demonstration(False, values, states, timed_out=True)
    return Demonstration(not rover.collided and scene.parked(rover.true_pose), values, states)


def _drive_plan(
    driver: Driver,
    rover: SimulatedRover,
    rng: Rng,
    scene: Scene,
    motions: int,
    record: str,
    sensed: Callable[[], Pose],
    values: list[float],
    states: list[Pose],
) -> None:
    """The expert's plan on `driver`, appending each motion's recorded value and the sensed pose to the lists."""
    driver.stop(None)  # stand still first: the filter's zero-velocity updates calibrate the gyro
    states.append(sensed())
    prefs: dict[str, float] = {
        "l1": rng.gauss(*L1_M),
        "bend": rng.gauss(*BEND_RAD),
        "l3": rng.gauss(*L3_M),
        "l4": rng.gauss(*L4_M),
        "motions": motions,
    }
    for step, node in enumerate(PLANS[motions]):
        target = _plan_value(step, rover.true_pose, scene.goal, prefs)
        target += rng.gauss(0.0, SLOPPY_M if node.motion_type == "move" else SLOPPY_RAD)
        m = motion_for(node, step)
        driver.begin(m, target)
        cycles = 0
        while driver.true_progress(m) < m.target and cycles < 400:
            driver.cycle(m)
            cycles += 1
        executed = driver.finish(m)
        values.append(driver.true_progress(m) if record == "truth" else executed)
        states.append(sensed())


def demonstrations(rng: Rng, n: int, scene: Scene, **kw: Any) -> tuple[list[Demonstration], int, int]:
    """`n` successful demonstrations, the number of failed attempts left out and how many of those were stopped at
    the bound on simulated time (at most MAX_ATTEMPTS_PER_DEMO·n failures: fewer than `n` are returned then)."""
    good: list[Demonstration] = []
    failed = timed_out = 0
    while len(good) < n:
        if failed > MAX_ATTEMPTS_PER_DEMO * max(n, 1):
            break
        demo = demonstrate(rng, scene, **kw)
        if demo.success:
            good.append(demo)
        else:
            failed += 1
            timed_out += demo.timed_out
    return good, failed, timed_out
