"""The Engine block (paper §5.1.2): Listing 1's builtins driving a rover through the GBN's motions.

A motion is one GBN node. Its target is fixed when the motion starts: for a move the point
g = p₀ + t·u (u the unit vector of the start heading, negated for `backward`); for a turn the
heading θ₀ ± t. getPose() is the progress u·(p − p₀) along the initial target vector, so it
keeps growing past the target even on a deviating path (the paper's scalar-product rule:
target − getPose() = d₀·d(t)/|d₀|, negative once the rover has crossed the line through g
perpendicular to d₀). updateTargetLocations() stops the rover, records the executed value and
resamples the remaining targets from the GBN given every executed value (§5.1.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dnpl.errors import DnplRuntimeError
from dnpl.rover.robot import CONTROL_PERIOD_S, SETTLE_TIME_S
from dnpl.rover.scene import wrap_angle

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
    true0: tuple = ()


@dataclass
class LogRow:
    """One control cycle of the trajectory log."""

    time_s: float
    true_pose: tuple
    est_pose: tuple
    v_cmd: float
    w_cmd: float
    motion: int  # 1-based, 0 when stopped between motions


class Driver:
    """Executes motions on a rover: one control cycle at a time, progress from the estimate (or the truth)."""

    def __init__(self, rover, estimator, max_sim_time_s: float = DEFAULT_MAX_SIM_TIME_S, keep_log: bool = False,
                 stop_on_truth: bool = False):
        self.rover = rover
        self.estimator = estimator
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
            tx, ty, tth = self.rover.true_pose
            m.true0 = (tx, ty, tth)

    def progress(self, m: Motion) -> float:
        """Distance along the initial target vector (m) or angle turned (rad), from the estimate."""
        if m.kind == "move":
            x, y, _ = self.estimator.pose
            return m.ux * (x - m.x0) + m.uy * (y - m.y0)
        return m.turned

    def true_progress(self, m: Motion) -> float:
        """The same measure on the true pose (for the expert, who sees the rover)."""
        x0, y0, th0 = m.true0
        x, y, th = self.rover.true_pose
        if m.kind == "move":
            return m.sign * (math.cos(th0) * (x - x0) + math.sin(th0) * (y - y0))
        return m.sign * (th - th0)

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

    def _drive(self, v: float, w: float, motion: int) -> None:
        rover, est = self.rover, self.estimator
        rover.command(v, w)
        est.process(rover.advance(CONTROL_PERIOD_S))
        if self.keep_log:
            self.log.append(LogRow(rover.time, rover.true_pose, est.pose, v, w, motion))
        if rover.time > self.max_sim_time_s:
            raise DnplRuntimeError(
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


def motion_for(node, index: int) -> Motion:
    """A Motion for GBN node `index` (0-based)."""
    sign = 1.0 if node.direction in ("forward", "left") else -1.0
    return Motion(index, node.motion_type, sign)


@dataclass
class Engine:
    """Binds a program to a rover, an estimator and a GBN; one per run."""

    gbn: object
    driver: Driver
    rng: object

    def __post_init__(self):
        self.targets = list(self.gbn.sample_rest(self.rng, []))  # the initial command vector (§5.1.1)
        self.executed: list[float] = []
        self.resamples = 0
        self.motion: Motion | None = self._motion(0)
        self.finished = False

    # --- what the program sees ----------------------------------------------------------------

    def variables(self) -> dict[str, float]:
        """targetLocationK and sigmaK (K = 1..n), and Listing 1's progress variables at 0."""
        out = {}
        for k, (t, s2) in enumerate(zip(self.targets, self.gbn.variance.tolist()), start=1):
            out[f"targetLocation{k}"] = t
            out[f"sigma{k}"] = s2
        out["currentDistance"] = 0.0
        out["currentAngle"] = 0.0
        return out

    def _motion(self, index: int) -> Motion | None:
        if index >= len(self.gbn.nodes):
            return None
        return motion_for(self.gbn.nodes[index], index)

    def _current(self, kind: str, fn: str) -> Motion:
        m = self.motion
        if m is None:
            raise DnplRuntimeError(
                f"{fn}() after the last motion: the GBN has {len(self.gbn.nodes)} motions and all are done"
            )
        if m.kind != kind:
            node = self.gbn.nodes[m.index]
            other = "turning()" if m.kind == "turn" else "moving()"
            raise DnplRuntimeError(
                f"{fn}() during motion {m.index + 1}, which is a {node} in the GBN",
                notes=[f"motion {m.index + 1} needs {other}; the program and the GBN's motion sequence disagree"],
            )
        return m

    def cycle(self, state: dict, kind: str) -> None:
        """moving()/turning(): one control cycle of the current motion."""
        m = self._current(kind, "moving" if kind == "move" else "turning")
        if not m.started:
            self.driver.begin(m, state.get(f"targetLocation{m.index + 1}", self.targets[m.index]))
        self.driver.cycle(m)

    def measured(self, kind: str) -> float:
        """getPose()/getAngle(): the current motion's progress so far."""
        fn = "getPose" if kind == "move" else "getAngle"
        m = self._current(kind, fn)
        if not m.started:
            verb = "moving()" if kind == "move" else "turning()"
            raise DnplRuntimeError(f"{fn}() before any motion: call {verb} first")
        return self.driver.progress(m)

    def update_targets(self, state: dict, resample: bool = True) -> None:
        """updateTargetLocations(): finish the motion, record it, resample the rest given all executed (§5.1.1).

        nextMotion() is the same without the resampling (the classic program keeps its plan).
        """
        m = self.motion
        if m is None:
            fn = "updateTargetLocations" if resample else "nextMotion"
            raise DnplRuntimeError(f"{fn}() after the last motion: the GBN has {len(self.gbn.nodes)} motions")
        self.executed.append(self.driver.finish(m))
        if resample:
            rest = self.gbn.sample_rest(self.rng, self.executed)
            self.targets[len(self.executed):] = rest
            if rest:
                self.resamples += 1
            for k in range(len(self.executed), len(self.targets)):
                state[f"targetLocation{k + 1}"] = self.targets[k]
        state["currentDistance"] = 0.0
        state["currentAngle"] = 0.0
        self.motion = self._motion(m.index + 1)

    def finish(self) -> None:
        """At the end of the program: stop the rover and record a motion left open (Listing 1's last)."""
        if self.finished:
            return
        self.finished = True
        m = self.motion
        if m is not None and m.started:
            self.executed.append(self.driver.finish(m))
            self.motion = None
        else:
            self.driver.stop(None)

    def _index(self, k: float) -> int:
        """0-based index of motion k (1-based, a whole number within the GBN)."""
        n = len(self.gbn.nodes)
        if k != int(k) or not 1 <= k <= n:
            raise DnplRuntimeError(f"no motion {k:g}: the GBN has motions 1 to {n}")
        return int(k) - 1

    # --- builtins --------------------------------------------------------------------------------

    def builtins(self):
        """The rover functions of the builtin registry, bound to this engine."""
        from dnpl.builtins import ROVER_FUNCTIONS, Builtin

        impl = {
            "moving": lambda rt: self.cycle(rt.globals, "move"),
            "turning": lambda rt: self.cycle(rt.globals, "turn"),
            "getPose": lambda rt: self.measured("move"),
            "getAngle": lambda rt: self.measured("turn"),
            "updateTargetLocations": lambda rt: self.update_targets(rt.globals),
            "nextMotion": lambda rt: self.update_targets(rt.globals, resample=False),
            "motionCount": lambda rt: float(len(self.gbn.nodes)),
            "motionIsTurn": lambda rt, k: 1.0 if self.gbn.nodes[self._index(k)].motion_type == "turn" else 0.0,
            "motionTarget": lambda rt, k: rt.globals[f"targetLocation{self._index(k) + 1}"],
            "motionVariance": lambda rt, k: rt.globals[f"sigma{self._index(k) + 1}"],
        }
        return [
            Builtin(name, params, impl[name], doc, returns_value=value, group="rover")
            for name, (params, doc, value) in ROVER_FUNCTIONS.items()
        ]
