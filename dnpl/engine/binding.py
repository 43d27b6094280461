"""The rover bound to a run: RoverOptions → scene, simulator, estimator, driver, engine; then the judgement."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from dnpl.engine.judgement import Outcome, judge
from dnpl.engine.options import PERTURBATION_FIELDS, RoverOptions, RunOptions, no_rover_error
from dnpl.errors import InputError, UsageError
from dnpl.geometry import Pose
from dnpl.readings import SonarReading
from dnpl.rover.sonar import P3AT_SONAR, SonarConfig, world_spec

if TYPE_CHECKING:
    from dnpl.gbn.model import GBN
    from dnpl.lang.runtime import Runtime
    from dnpl.rng import Rng
    from dnpl.ros.recording import Recorder, RunRecording
    from dnpl.rover.robot import Perturbation
    from dnpl.rover.scene import Scene


# The filter's model of the sonar rings (the P3-AT's: 15° beam of 5 rays, every surface echoing): the UKF of every
# run expects these ranges, whatever the simulated world's sonar (`sonar_config`) does.
FILTER_SONAR = P3AT_SONAR


def default_gbn_path(program_file: str) -> Path | None:
    """NAME.gbn.csv beside NAME.dnp."""
    if program_file.startswith("<"):
        return None
    p = Path(program_file)
    return p.with_name(p.stem + ".gbn.csv")


def sonar_config(options: RoverOptions) -> SonarConfig | None:
    """The simulated world's SonarConfig of `--sonar` (with `--sonar-outliers`, `--sonar-beam`, `--sonar-rays`,
    `--sonar-incidence`), or None without --sonar. The filter's model of the rings is FILTER_SONAR whatever these say."""
    if not options.sonar:
        return None
    limit = None if options.sonar_incidence is None else math.radians(options.sonar_incidence)
    return SonarConfig(
        spec=world_spec(options.sonar_beam, options.sonar_rays),
        outlier_prob=options.sonar_outlier_prob,
        incidence_limit_rad=limit,
    )


class SonarRow(NamedTuple):
    """One sonar reading of a run: the reading, the true pose at its ping (m, rad), the gate's verdict ("accepted",
    "rejected", "no echo", "unpredictable"; "" if the filter never judged it) and its echo point from the true
    pose (m; None for no echo)."""

    reading: SonarReading
    true_pose: Pose
    verdict: str
    hit: tuple[float, float] | None


def perturbation(options: RoverOptions) -> Perturbation:
    """The simulator's Perturbation of these options (the expert's rover is built from it too)."""
    from dnpl.rover.robot import Perturbation

    return Perturbation(**{name: getattr(options, name) for name in PERTURBATION_FIELDS})


def scene_of(options: RoverOptions) -> Scene:
    """The scene of a run: its `--scene` file, else the default parallel-parking scene."""
    if options.scene is None:
        from dnpl.rover.scene import default_scene

        return default_scene()
    from dnpl.rover.scene_file import load_scene

    return load_scene(options.scene)


class RoverSession:
    """Everything a rover run needs, built from its RoverOptions, the run's generator and its GBN.

    By default the session builds the world of the options: the scene, the simulated rover and the estimator.
    `scene`, `rover` and `estimator` hand in others instead (the same interfaces: `dnpl.rover.scene.Scene`,
    `dnpl.rover.interface.RoverInterface`, `dnpl.fusion.estimators.Estimator`), and `step` the Driver's control
    cycle (`dnpl.engine.motion.Driver`): a batch of runs stepped in lockstep passes its views of one run and a step
    that waits for the batch. A rover handed in may lack ground truth (`truth()`): the run is then not judged.
    `record`: keep what a ROS bag of the run needs (`recording()`; the Driver's own step only).
    """

    def __init__(
        self,
        options: RoverOptions,
        rng: Rng,
        gbn: GBN,
        *,
        scene: Scene | None = None,
        rover: Any = None,
        estimator: Any = None,
        step: Callable[[float, float], None] | None = None,
        record: bool = False,
        trajectory: bool = True,
    ) -> None:
        from dnpl.engine.engine import Engine
        from dnpl.engine.motion import Driver
        from dnpl.fusion.estimators import make_estimator
        from dnpl.fusion.ranges import RangeModel
        from dnpl.rover.interface import rover_noise, rover_sonar_spec, rover_track
        from dnpl.rover.robot import SimulatedRover
        from dnpl.rover.sensors import noise_from_table

        self.options = options
        self.scene = scene if scene is not None else scene_of(options)
        self.perturbation = perturbation(options)
        self.gbn = gbn
        if rover is None:
            rover = SimulatedRover(
                self.scene, rng, self.perturbation, noise_as_std=options.noise_as == "std", sonar=sonar_config(options)
            )
        self.rover = rover
        self.fusion = options.fusion
        self.noise = rover_noise(rover, noise_from_table(options.noise_as == "std"))
        self.track_m = rover_track(rover)
        self.sonar_spec = rover_sonar_spec(rover) if options.sonar else None
        if options.sonar and self.sonar_spec is None:
            raise UsageError(
                f"--sonar: the rover ({type(rover).__name__}) has no sonar",
                notes=["a rover with sonar tells their geometry by its `sonar_spec` (dnpl.rover.interface)"],
            )
        # The filter's model of the simulator's rings is FILTER_SONAR whatever its world does (--sonar-beam, …);
        # a rover handed in is modelled by the geometry it tells.
        model = FILTER_SONAR if self.sonar_spec is not None and isinstance(rover, SimulatedRover) else self.sonar_spec
        if estimator is None:
            ranges = None if model is None else RangeModel(self.scene.segments(), model)
            estimator = make_estimator(self.scene.start, self.noise, self.track_m, fusion=self.fusion, ranges=ranges)
        self.estimator = estimator
        if self.sonar_spec is not None:
            if getattr(self.rover, "sonar", None) is not None:
                # Kept always, like the trajectory: ≈ 50 readings per simulated second (≈ 1,250 per parking).
                self.rover.sonar.history = []
            self._ukf.range_verdicts = {}
        driven: Any = self.rover
        self.recorder: Recorder | None = None
        if record:
            if step is not None:
                raise ValueError("recording a run needs the Driver's own control cycle (no step handed in)")
            from dnpl.ros.recording import Recorder

            driven = self.recorder = Recorder(self.rover)
        # The log is one row per 0.1 s control cycle (≈ 250 per parking), the run's trajectory: kept unless
        # `trajectory` is False (a sweep's record has no use for it).
        self.driver = Driver(
            driven, self.estimator, max_sim_time_s=options.max_sim_time, keep_log=trajectory, step=step
        )
        if self.recorder is not None:
            own, recorder, est = self.driver.step_here, self.recorder, self.estimator

            def recorded_step(v: float, w: float) -> None:
                own(v, w)
                recorder.sample(est)

            self.driver.step = recorded_step
        self.driver.stop(None)  # stand still first: zero-velocity updates calibrate the gyro bias
        self.engine = Engine(self.gbn, self.driver, rng, spot=self.scene.goal)

    @property
    def _ukf(self) -> Any:
        """The estimator of a run with the sonar: a UKF (RoverOptions refuse --sonar with --no-fusion) — the single
        filter, the filterpy reference or a batch's view of one run — which counts what became of the readings
        (`range_counts`, `range_verdicts`)."""
        return self.estimator

    def bind(self, rt: Runtime) -> None:
        """Put the rover builtins into the run's registry and the GBN's variables into its state."""
        from dnpl.engine.builtins import bound_builtins

        for builtin in bound_builtins(self.engine):
            rt.registry.add(builtin)
        rt.globals.update(self.engine.variables())
        rt.binding = self

    def outcome(self) -> Outcome:
        """Finish the run (stop the rover, close an open motion) and judge it on the true pose (not judged: no truth)."""
        from dnpl.rover.interface import truth_of

        self.engine.finish()
        return judge(self.scene, truth_of(self.rover), self.estimator.pose, self.rover.time, self.engine)

    def recording(self) -> RunRecording:
        """What a ROS bag of the run holds (`dnpl.ros.bag_write.write_bag`); a session made with `record=True`."""
        if self.recorder is None:
            raise ValueError("the run kept no recording: run it with record=True")
        return self.recorder.recording(self.scene.start, self.track_m, self.noise, self.sonar_spec)

    def sonar_summary(self) -> dict[str, Any] | None:
        """What became of the sonar readings (`--json`'s "sonar"): None for a run without --sonar. The simulator's
        rings add the outlier rate and the wrong readings they drew; another rover's readings are the filter's count."""
        if self.sonar_spec is None:
            return None
        counts = self._ukf.range_counts.as_dict()
        sonar = getattr(self.rover, "sonar", None)
        if sonar is None:
            return {"readings": sum(counts.values()), **counts}
        history = sonar.history or []
        return {
            "outlier_prob": sonar.config.outlier_prob,
            "readings": len(history),
            "outliers": sonar.outliers,
            **counts,
        }

    def sonar_rows(self) -> list[SonarRow]:
        """Every sonar reading of the run in firing order, with the true pose at its ping, the gate's verdict and
        where it puts the echo seen from the true pose (for --log and --plot); empty without the simulator's rings."""
        from dnpl.rover.sonar import hit_point

        sonar = getattr(self.rover, "sonar", None)
        if sonar is None or sonar.history is None:
            return []
        verdicts = self._ukf.range_verdicts or {}
        return [
            SonarRow(r, pose, verdicts.get((r.time_s, r.unit), ""), hit_point(pose, sonar.spec, r))
            for r, pose in sonar.history
        ]

    def describe_pose(self) -> str:
        """The true and the estimated pose, and with --sonar the last readings and their counts (for :pose)."""
        from dnpl.rover.interface import truth_of

        truth = truth_of(self.rover)
        ex, ey, eth = (v + 0.0 for v in self.estimator.pose)
        m = self.engine.motion
        where = (
            f"motion {m.index + 1} of {len(self.gbn.motions)} ({self.gbn.motions[m.index]})"
            if m
            else "all motions done"
        )
        if truth is None:
            true_line = "true      unknown: the rover reports no ground truth"
        else:
            tx, ty, tth = (v + 0.0 for v in truth.pose)  # + 0.0: no "-0.0" in the printout
            true_line = f"true      x={tx:.3f} m  y={ty:.3f} m  theta={math.degrees(tth):.1f} deg"
        return (
            f"{true_line}\n"
            f"estimate  x={ex:.3f} m  y={ey:.3f} m  theta={math.degrees(eth):.1f} deg\n"
            f"t={self.rover.time:.1f} s, {where}"
        ) + self._describe_sonar()

    def _describe_sonar(self) -> str:
        if self.sonar_spec is None:
            return ""
        counts = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in self._ukf.range_counts.as_dict().items())
        rings = getattr(self.rover, "sonar", None)
        return (f"\n{rings.describe()}" if rings is not None else "") + f"\nsonar readings: {counts}"


def bind_repl_rover(rt: Runtime, gbn_path: str | None = None, options: RoverOptions | None = None) -> RoverSession:
    """Bind a fresh simulated rover to a REPL runtime, using its generator: the world of `options` (the
    `dnpl repl` rover options; default nominal conditions with the UKF) and the GBN `gbn_path` (default: the
    shipped parking GBN, `dnpl.shipped.shipped_gbn`)."""
    from dnpl.shipped import shipped_gbn

    if gbn_path is None:
        gbn_path = str(shipped_gbn())
    _path, gbn = load_gbn(gbn_path, "<repl>")
    session = RoverSession(dataclasses.replace(options or RoverOptions(), gbn=gbn_path), rt.rng, gbn)
    session.bind(rt)
    return session


def gbn_file(gbn_path: str | None, program_file: str) -> str:
    """The GBN file of a rover run: `gbn_path`, else NAME.gbn.csv beside the program (an InputError if there is none)."""
    if gbn_path is not None:
        return gbn_path
    default = default_gbn_path(program_file)
    if default is None or not default.is_file():
        where = f"{default} beside the program" if default else "beside the program"
        raise InputError(f"no GBN for {program_file}: expected {where}, or give --gbn FILE")
    return str(default)


def load_gbn(gbn_path: str | None, program_file: str) -> tuple[str, GBN]:
    """(path, GBN) of `gbn_path`, else of NAME.gbn.csv beside the program."""
    from dnpl.gbn.dag_files import read_network

    path = gbn_file(gbn_path, program_file)
    return path, read_network(path)


def require_no_rover_options(options: RunOptions) -> None:
    """A UsageError when RunOptions set rover options for a program that does not use the rover."""
    given = options.rover_options_given()
    if given:
        raise no_rover_error(given)
