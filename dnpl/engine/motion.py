"""Motion control of the Engine block: one GBN node driven as a straight move or a turn in place.

A motion's target is fixed when it starts: for a move the point g = p₀ + t·u (u the unit vector of
the start heading, negated for `backward`); for a turn the heading θ₀ ± t. The progress is
u·(p − p₀) along the initial target vector, so it keeps growing past the target even on a
deviating path (the paper's scalar-product rule: target − progress = d₀·d(t)/|d₀|, negative once
the rover has crossed the line through g perpendicular to d₀).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from dnpl.errors import DnplRuntimeError
from dnpl.geometry import Pose, wrap_angle
from dnpl.rover.interface import true_pose_reader
from dnpl.rover.robot import CONTROL_PERIOD_S, SETTLE_TIME_S

if TYPE_CHECKING:
    from dnpl.fusion.estimators import Estimator
    from dnpl.gbn.model import Node
    from dnpl.rover.interface import RoverInterface

MOVE_SPEED_MPS = 0.2  # practical parking speeds (rover.md)
TURN_RATE_RADPS = 0.4
# Approach: the last MOVE_RAMP_M / TURN_RAMP_RAD before the target are driven slower, down to
# the floor fraction, so the wheel lag (τ = 0.15 s) overshoots millimetres, not centimetres.
MOVE_RAMP_M = 0.10
TURN_RAMP_RAD = 0.15
SLOW_FRACTION = 0.25
# A straight move holds the heading it started with (fused heading, proportional correction),
# as a robot's "drive straight" primitive does: unequal wheel gains would otherwise bend it.
HEADING_GAIN_PER_S = 2.0
MAX_HEADING_CORRECTION_RADPS = 0.3
DEFAULT_MAX_SIM_TIME_S = 120.0


class SimTimeExceeded(DnplRuntimeError):
    """The rover drove past the bound on simulated time (`--max-sim-time`): a run's runtime error, an expert's
    failed attempt."""


@dataclass
class Motion:
    """One GBN node being executed: its kind, direction sign, target and where it started."""

    index: int  # 0-based
    kind: str  # "move" | "turn"
    sign: float  # +1 forward/left, −1 backward/right
    target: float = 0.0  # metres or radians, fixed at the start
    started: bool = False
    x0: float = 0.0
    y0: float = 0.0
    ux: float = 0.0
    uy: float = 0.0
    turned: float = 0.0  # accumulated heading change in the motion's direction, rad
    last_theta: float = 0.0
    theta0: float = 0.0  # heading at the start (a move holds it)
    executed: float | None = None
    true0: Pose | None = None  # the true pose at the start (set by begin() with stop_on_truth)


@dataclass
class LogRow:
    """One control cycle of the trajectory log (`true_pose` None: the rover reports no ground truth)."""

    time_s: float
    true_pose: Pose | None
    est_pose: Pose
    v_cmd: float
    w_cmd: float
    motion: int  # 1-based, 0 when stopped between motions


class Driver:
    """Executes motions on a rover: one control cycle at a time, progress from the estimate (or the truth).

    The seam of a control cycle is `step(v, ω)`: command the rover, let one control period pass, feed its readings
    to the estimator. By default the Driver does it itself (`step_here`); a batch of runs stepped in lockstep hands
    in a `step` that waits for the batch's one vectorised step instead, with `rover` and `estimator` its views of
    this run (the same interface: `time`, and the truth if it has any; `pose`).
    """

    def __init__(
        self,
        rover: RoverInterface,
        estimator: Estimator,
        max_sim_time_s: float = DEFAULT_MAX_SIM_TIME_S,
        keep_log: bool = False,
        stop_on_truth: bool = False,
        step: Callable[[float, float], None] | None = None,
    ) -> None:
        self.rover = rover
        self.true_pose = true_pose_reader(rover)  # the truth for the log, None from a rover without it
        self.estimator = estimator
        self.step = self.step_here if step is None else step
        self.max_sim_time_s = max_sim_time_s
        self.keep_log = keep_log
        self.log: list[LogRow] = []
        self.stop_on_truth = stop_on_truth  # the expert watches the real rover

    def begin(self, m: Motion, target: float) -> None:
        """Fix the motion's target when it starts: the point g = p₀ + t·u, or the heading θ₀ ± t."""
        x, y, th = self.estimator.pose
        m.started = True
        m.target = float(target)
        m.x0, m.y0 = x, y
        m.ux, m.uy = m.sign * math.cos(th), m.sign * math.sin(th)
        m.last_theta = th
        m.theta0 = th
        if self.stop_on_truth:
            m.true0 = self._truth()

    def progress(self, m: Motion) -> float:
        """Distance along the initial target vector (m) or angle turned (rad), from the estimate."""
        if m.kind == "move":
            x, y, _ = self.estimator.pose
            return m.ux * (x - m.x0) + m.uy * (y - m.y0)
        return m.turned

    def true_progress(self, m: Motion) -> float:
        """The same measure on the true pose (for the expert, who sees the rover)."""
        assert m.true0 is not None, "true_progress() needs a driver that stops on the truth"
        x0, y0, th0 = m.true0
        x, y, th = self._truth()
        if m.kind == "move":
            return m.sign * (math.cos(th0) * (x - x0) + math.sin(th0) * (y - y0))
        return m.sign * (th - th0)

    def _truth(self) -> Pose:
        pose = self.true_pose()
        if pose is None:
            raise ValueError("a driver that stops on the truth needs a rover with ground truth")
        return pose

    def cycle(self, m: Motion) -> None:
        """One control cycle towards the target, slowing down over the last ramp."""
        done = self.true_progress(m) if self.stop_on_truth else self.progress(m)
        remaining = m.target - done
        if m.kind == "move":
            frac = min(1.0, max(SLOW_FRACTION, remaining / MOVE_RAMP_M))
            hold = -HEADING_GAIN_PER_S * wrap_angle(self.estimator.pose[2] - m.theta0)  # heading hold
            hold = max(-MAX_HEADING_CORRECTION_RADPS, min(MAX_HEADING_CORRECTION_RADPS, hold))
            self._drive(m.sign * MOVE_SPEED_MPS * frac, hold, m.index + 1)
        else:
            frac = min(1.0, max(SLOW_FRACTION, remaining / TURN_RAMP_RAD))
            self._drive(0.0, m.sign * TURN_RATE_RADPS * frac, m.index + 1)
            self._track_turn(m)

    def _track_turn(self, m: Motion) -> None:
        th = self.estimator.pose[2]
        m.turned += m.sign * wrap_angle(th - m.last_theta)
        m.last_theta = th

    def step_here(self, v: float, w: float) -> None:
        """One control cycle on this rover alone: command, one control period, its readings into the estimator."""
        rover = self.rover
        rover.command(v, w)
        self.estimator.process(rover.advance(CONTROL_PERIOD_S))

    def _drive(self, v: float, w: float, motion: int) -> None:
        rover, est = self.rover, self.estimator
        self.step(v, w)
        if self.keep_log:
            self.log.append(LogRow(rover.time, self.true_pose(), est.pose, v, w, motion))
        if rover.time > self.max_sim_time_s:
            raise SimTimeExceeded(
                f"simulated time bound exceeded: the rover has driven {self.max_sim_time_s:g} s",
                notes=["a motion that never ends? raise the bound with --max-sim-time S"],
            )

    def stop(self, m: Motion | None) -> None:
        """Command zero and let the wheels settle (the executed value includes the coast)."""
        for _ in range(round(SETTLE_TIME_S / CONTROL_PERIOD_S)):
            self._drive(0.0, 0.0, 0)
            if m is not None and m.kind == "turn" and m.started:
                self._track_turn(m)

    def finish(self, m: Motion) -> float:
        """Stop, and return the executed value of the motion (0 if it never started)."""
        if not m.started:
            return 0.0
        self.stop(m)
        m.executed = self.progress(m)
        return m.executed


def motion_for(node: Node, index: int) -> Motion:
    """A Motion for GBN node `index` (0-based)."""
    sign = 1.0 if node.direction in ("forward", "left") else -1.0
    return Motion(index, node.motion_type, sign)
