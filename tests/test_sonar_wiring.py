"""`--sonar` and `--sonar-outliers` end to end: the options, the run's JSON and summary, the readings in --log,
the echo points in --plot, :pose, dnpl expert, runs without --sonar exactly as on main, and a run on another
BLAS kernel (another CPU, emulated) the same run."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from close_text import assert_close_text

from dnpl.cli.main import build_parser
from dnpl.cli.options import run_options
from dnpl.engine.log import SONAR_LOG_HEADER, sonar_log_path
from dnpl.engine.options import RoverOptions, RunOptions
from dnpl.errors import UsageError
from dnpl.rover.robot import SIM_RATE_HZ
from dnpl.rover.scene import default_scene
from dnpl.rover.sonar import DEFAULT_OUTLIER_PROB, FRONT_RING, P3AT_SONAR, REAR_RING, SONAR_PERIOD_S

ROOT = Path(__file__).resolve().parent.parent
PARKING = "programs/parking.dnp"  # relative, run from ROOT: the plot's title names it
SEED = 5
VERDICTS = {"accepted", "rejected", "no echo", "unpredictable"}


def dnpl(*args: str, cwd=ROOT, stdin: str | None = None, code: int = 0, env=()) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONIOENCODING": "utf-8", **dict(env)}
    proc = subprocess.run(
        [sys.executable, "-m", "dnpl", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        input=stdin,
        timeout=180,
    )
    assert proc.returncode == code, proc.stderr
    return proc


def in_process(capsys, *argv: str, stdin: str | None = None, monkeypatch=None) -> str:
    """stdout of `dnpl ARGV` run in this process (exit 0 and no error on stderr asserted)."""
    from dnpl.cli.main import main

    if stdin is not None:
        assert monkeypatch is not None
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 0 and "error" not in err, err
    return out


# --- options -------------------------------------------------------------------------------------------


def parse(argv: list[str]) -> RunOptions:
    return run_options(build_parser().parse_args(["run", "-c", "skip", *argv]))


@pytest.mark.parametrize(
    "options",
    [
        RunOptions(rover=RoverOptions(sonar=True)),
        RunOptions(rover=RoverOptions(sonar=True, sonar_outliers=0.0)),
        RunOptions(rover=RoverOptions(sonar=True, sonar_outliers=1.0, slip=0.1, start_noise=0.05)),
        RunOptions(rover=RoverOptions(sonar=True, sonar_outliers=DEFAULT_OUTLIER_PROB)),
    ],
    ids=lambda o: " ".join(o.to_argv()),
)
def test_sonar_options_round_trip_through_argv(options):
    assert parse(options.to_argv()) == options


def test_sonar_flags_and_python_keywords():
    assert parse(["--sonar"]).rover == RoverOptions(sonar=True)
    assert parse(["--sonar", "--sonar-outliers", "0.2"]).rover.sonar_outliers == 0.2
    assert RunOptions(rover=RoverOptions(sonar=True, sonar_outliers=0.2)).to_argv() == [
        "--sonar",
        "--sonar-outliers",
        "0.2",
    ]
    o = RunOptions.from_keywords(sonar=True, sonar_outliers=0)
    assert o.rover == RoverOptions(sonar=True, sonar_outliers=0.0) and type(o.rover.sonar_outliers) is float
    assert RoverOptions(sonar=True).sonar_outlier_prob == DEFAULT_OUTLIER_PROB == 0.05
    assert RoverOptions(sonar=True, sonar_outliers=0.3).sonar_outlier_prob == 0.3
    assert RoverOptions().sonar is False  # off by default, as in the paper


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"sonar": True, "sonar_outliers": 1.5}, "sonar_outliers: must be between 0 and 1, got 1.5"),
        ({"sonar": True, "sonar_outliers": -0.1}, "sonar_outliers: must be between 0 and 1, got -0.1"),
        ({"sonar": True, "sonar_outliers": "0.1"}, "sonar_outliers: not a number: '0.1'"),
        ({"sonar": True, "sonar_outliers": float("nan")}, "sonar_outliers: not a finite number: nan"),
        ({"sonar": 1}, "sonar: must be True or False, got 1"),
        ({"sonar_outliers": 0.1}, "sonar_outliers: needs sonar=True"),
        ({"sonar_outliers": DEFAULT_OUTLIER_PROB}, "sonar_outliers: needs sonar=True"),  # even the default value
        ({"sonar": True, "fusion": False}, "sonar=True and fusion=False: dead reckoning cannot fuse sonar ranges"),
    ],
)
def test_bad_sonar_options_are_usage_errors(kwargs, message):
    with pytest.raises(UsageError) as info:
        RoverOptions(**kwargs)
    assert info.value.message == message


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--sonar-outliers", "0.1"], "error: --sonar-outliers: needs --sonar"),
        (["--sonar", "--sonar-outliers", "2"], "error: --sonar-outliers: must be between 0 and 1, got 2.0"),
        (["--sonar", "--no-fusion"], "error: --sonar and --no-fusion: dead reckoning cannot fuse sonar ranges"),
    ],
)
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_the_command_line_refuses_them_before_running(capsys, command, argv, message):
    from dnpl.cli.main import main

    extra = ["--runs", "2"] if command == "sweep" else []
    assert main([command, str(ROOT / PARKING), *extra, *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines()[0] == message
    assert captured.err.splitlines()[-1] == f"note: see 'dnpl {command} --help'"


def test_sonar_without_fusion_is_refused_by_the_python_api():
    import dnpl

    with pytest.raises(UsageError, match="sonar=True and fusion=False"):
        dnpl.load(ROOT / PARKING).run(seed=1, sonar=True, fusion=False)


def test_sonar_for_a_program_without_the_rover_is_refused():
    proc = dnpl("run", "-c", "x = 1", "--sonar", code=2)
    assert proc.stderr.startswith("error: --sonar: the program does not use the rover\n")


@pytest.mark.parametrize("command", ["run", "sweep", "repl", "expert"])
def test_every_rover_command_takes_the_sonar_flags(command):
    args = {"run": ["-c", "x"], "sweep": ["-c", "x", "--runs", "1"], "repl": [], "expert": ["-n", "1"]}[command]
    parsed = build_parser().parse_args([command, *args, "--sonar", "--sonar-outliers", "0.25"])
    assert (parsed.sonar, parsed.sonar_outliers) == (True, 0.25)
    help_text = " ".join(parsed.command_parser.format_help().split())
    assert "--sonar " in help_text and "--sonar-outliers P" in help_text


# --- one sonar run: --json, the summary, --log, --plot --------------------------------------------------


@pytest.fixture(scope="module")
def sonar_run(tmp_path_factory):
    """parking.dnp with --sonar and --json, --log, --plot; the same seed's summary without them."""
    d = tmp_path_factory.mktemp("sonar")
    log, png = d / "run.csv", d / "run.png"
    record = json.loads(
        dnpl("run", PARKING, "--seed", str(SEED), "--sonar", "--json", "--log", str(log), "--plot", str(png)).stdout
    )
    summary = dnpl("run", PARKING, "--seed", str(SEED), "--sonar").stdout
    with open(d / "run.sonar.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return record, summary, rows, log, png


def pings(sim_time_s: float) -> int:
    """Firings of the rings up to `sim_time_s` (one per 40 ms, both rings at once)."""
    return round(sim_time_s * SIM_RATE_HZ) // round(SONAR_PERIOD_S * SIM_RATE_HZ)


def test_json_has_the_sonar_counts(sonar_run):
    d, *_ = sonar_run
    keys = list(d)
    assert keys[keys.index("executed") + 1] == "sonar" and keys[-2:] == ["output", "variables"]
    s = d["sonar"]
    assert list(s) == ["outlier_prob", "readings", "outliers", "accepted", "rejected", "no_echo", "unpredictable"]
    assert s["outlier_prob"] == DEFAULT_OUTLIER_PROB
    assert all(type(v) is int for k, v in s.items() if k != "outlier_prob")
    # two readings per 40 ms over the whole run, and the filter judged every one of them exactly once
    assert s["readings"] == 2 * pings(d["sim_time"])
    assert s["accepted"] + s["rejected"] + s["no_echo"] + s["unpredictable"] == s["readings"]
    # 5 % outliers: within 4 standard errors of the binomial count
    n, p = s["readings"], DEFAULT_OUTLIER_PROB
    assert abs(s["outliers"] - n * p) < 4 * math.sqrt(n * p * (1 - p)), s
    assert s["accepted"] > 0.8 * (s["accepted"] + s["rejected"])  # most echoes pass the gate
    assert d["success"] is True  # the nominal parking with sonar (docs/rover.md: 100 of 100 seeds)


def test_summary_says_the_sonar_counts(sonar_run):
    d, summary, *_ = sonar_run
    lines = summary.splitlines()
    assert lines[4].endswith(f"estimate: UKF fusion + sonar, seed: {SEED}")
    s = d["sonar"]
    assert lines[5] == (
        f"sonar: {s['readings']} readings (outliers 0.05): {s['accepted']} accepted, {s['rejected']} rejected by "
        f"the gate, {s['no_echo']} no echo, {s['unpredictable']} unpredictable"
    )
    assert len(lines) == 6


def test_the_python_api_gives_the_same_run(sonar_run):
    import dnpl

    d, *_ = sonar_run
    r = dnpl.load(ROOT / PARKING).run(seed=SEED, sonar=True)
    assert r.sonar == d["sonar"] and r.as_dict()["final_pose"] == d["final_pose"]
    assert r.session.rover.sonar is not None and r.session.estimator.ranges is not None


def test_log_has_one_row_per_sonar_reading(sonar_run):
    d, _, rows, log, _ = sonar_run
    assert ",".join(rows[0]) == SONAR_LOG_HEADER
    body = rows[1:]
    assert len(body) == d["sonar"]["readings"]
    times = [float(r[0]) for r in body]
    assert times == sorted(times)
    # both rings fire together every 40 ms: two rows per time stamp, front unit then rear unit, in sequence
    period = round(SONAR_PERIOD_S * SIM_RATE_HZ)
    for k in range(0, len(body), 2):
        front, rear = body[k], body[k + 1]
        assert front[0] == rear[0] and round(float(front[0]) * SIM_RATE_HZ) == (k // 2 + 1) * period
        assert int(front[1]) == FRONT_RING[(k // 2) % 8] and int(rear[1]) == REAR_RING[(k // 2) % 8]
    counts = {v: sum(r[3] == v for r in body) for v in VERDICTS}
    assert counts == {
        "accepted": d["sonar"]["accepted"],
        "rejected": d["sonar"]["rejected"],
        "no echo": d["sonar"]["no_echo"],
        "unpredictable": d["sonar"]["unpredictable"],
    }
    for r in body:
        no_echo = r[2] == ""
        assert no_echo == (r[3] == "no echo") == (r[7] == "") == (r[8] == ""), r
    # the trajectory file beside it is the usual one
    assert log.read_text(encoding="utf-8").splitlines()[0].startswith("time,true_x,true_y,true_theta,est_x")


def test_numpy_reads_the_sonar_log_as_the_docs_say(sonar_run):
    d, _, _, log, _ = sonar_run
    table = np.genfromtxt(log.with_name("run.sonar.csv"), delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert table.dtype.names == tuple(SONAR_LOG_HEADER.split(","))
    assert len(table) == d["sonar"]["readings"]
    no_echo = table["verdict"] == "no echo"
    assert np.isnan(table["range"][no_echo]).all() and np.isfinite(table["range"][~no_echo]).all()
    assert np.isnan(table["hit_x"][no_echo]).all() and table["unit"].dtype.kind == "i"


def test_log_hit_points_are_the_echoes_in_the_world(sonar_run):
    """Each hit point lies `range` along the unit's beam axis from its mount at the true pose, and the accepted
    ones lie on the scene's surfaces (within the cone's half-opening, 7.5°, and the noise)."""
    _, _, rows, _, _ = sonar_run
    segments = np.array(default_scene().segments(), dtype=float)
    checked = 0
    for r in rows[1:]:
        if r[2] == "":
            continue
        unit, rng_m = int(r[1]), float(r[2])
        x, y, th, hx, hy = (float(v) for v in r[4:9])
        m = P3AT_SONAR.mounts[unit]
        ox = x + math.cos(th) * m.x_m - math.sin(th) * m.y_m
        oy = y + math.sin(th) * m.x_m + math.cos(th) * m.y_m
        assert math.hypot(hx - ox, hy - oy) == pytest.approx(rng_m, abs=2e-5)  # %.6g in the file
        bearing = math.atan2(hy - oy, hx - ox)
        assert abs(math.remainder(bearing - th - m.heading_rad, math.tau)) < 1e-3
        if r[3] == "accepted":
            assert _distance_to_segments(hx, hy, segments) < 2 * math.sin(math.radians(7.5) / 2) * rng_m + 0.06
            checked += 1
    assert checked > 100


def _distance_to_segments(px: float, py: float, seg: np.ndarray) -> float:
    a, b = seg[:, :2], seg[:, 2:]
    ab = b - a
    t = np.clip(((np.array([px, py]) - a) * ab).sum(axis=1) / (ab * ab).sum(axis=1), 0.0, 1.0)
    closest = a + t[:, None] * ab
    return float(np.min(np.hypot(closest[:, 0] - px, closest[:, 1] - py)))


def test_the_sonar_log_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    assert sonar_log_path("out/run.csv") == "out/run.sonar.csv"
    assert sonar_log_path("RUN.CSV") == "RUN.sonar.csv"
    assert sonar_log_path("trajectory") == "trajectory.sonar.csv"
    with pytest.raises(UsageError, match=r"--log /dev/stdout: with --sonar the log is two files"):
        sonar_log_path("/dev/stdout")


def test_a_log_whose_readings_file_would_overwrite_an_input_is_refused(tmp_path):
    gbn = tmp_path / "g.sonar.csv"
    gbn.write_bytes((ROOT / "programs" / "parking.gbn.csv").read_bytes())
    proc = dnpl("run", PARKING, "--sonar", "--gbn", str(gbn), "--log", str(tmp_path / "g.csv"), code=2)
    assert f"error: --log {gbn} would overwrite the GBN {gbn}; choose another file" in proc.stderr
    assert not (tmp_path / "g.csv").exists()


def test_a_log_to_a_descriptor_with_sonar_is_refused_before_the_run():
    proc = dnpl("run", PARKING, "--sonar", "--log", "/dev/stdout", code=2)
    assert proc.stdout == "" and proc.stderr.startswith("error: --log /dev/stdout: with --sonar the log is two")


def colour_pixels(img: np.ndarray, hex_colour: str, tol: float = 0.02) -> int:
    rgb = np.array([int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return int(np.all(np.abs(img[:, :, :3] - rgb) < tol, axis=2).sum())


def test_plot_draws_the_echo_points(sonar_run, tmp_path):
    """The sonar run's picture against the same picture drawn without its sonar rows: the accepted (purple) and
    rejected (red) echo colours come from the hit points."""
    import matplotlib.image as mpimg

    from dnpl.engine.plot import plot_run

    d, _, _rows, log, png = sonar_run
    img = mpimg.imread(png)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600
    from types import SimpleNamespace

    from dnpl.engine.motion import LogRow

    with open(log, newline="", encoding="utf-8") as fh:
        traj = [
            LogRow(
                float(r[0]), tuple(map(float, r[1:4])), tuple(map(float, r[4:7])), float(r[7]), float(r[8]), int(r[9])
            )
            for r in list(csv.reader(fh))[1:]
        ]
    outcome = SimpleNamespace(success=d["success"], final_pose=tuple(d["final_pose"].values()))
    bare = tmp_path / "bare.png"
    plot_run(str(bare), default_scene(), traj, outcome, "no sonar rows")
    without = mpimg.imread(bare)
    assert colour_pixels(img, "#9467bd") > 20 * max(1, colour_pixels(without, "#9467bd"))  # tab:purple
    assert d["sonar"]["rejected"] > 0
    assert colour_pixels(img, "#d62728") > colour_pixels(without, "#d62728") + 10  # tab:red crosses


# --- :pose, dnpl expert ----------------------------------------------------------------------------------


def test_pose_shows_the_last_readings_and_the_counts():
    from dnpl.cli import repl

    out, err = io.StringIO(), io.StringIO()
    s = repl.Session(3, out, err)
    s.gbn_path = str(ROOT / "programs" / "parking.gbn.csv")
    s.rover_options = RoverOptions(sonar=True, sonar_outliers=0.0)
    lines = iter(":rover on\nmoving();\nmoving();\n:pose\n:reset\n:pose".splitlines())
    repl.loop(s, lambda prompt: next(lines, None), False)
    assert err.getvalue() == ""
    poses = out.getvalue().split("true      x=")[1:]
    assert len(poses) == 2
    for pose in poses:
        assert "\nsonar front (m)  0:" in pose and "\nsonar rear (m)  8:" in pose
    binding = s.rt.binding
    assert binding.rover.sonar.config.outlier_prob == 0.0
    # after :reset the rover is bound afresh, with its sonar: 1 s standing, 25 pings of two readings
    counts = binding.estimator.range_counts.as_dict()
    assert sum(counts.values()) == 2 * pings(1.0)
    assert (
        poses[1]
        .rstrip()
        .endswith("sonar readings: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in counts.items()))
    )
    front = next(line for line in poses[1].splitlines() if line.startswith("sonar front"))
    last = binding.rover.sonar.last
    assert all(f"{u}:" + ("-" if last[u].range_m is None else f"{last[u].range_m:.2f}") in front for u in FRONT_RING)


def test_repl_flags_reach_the_rover(capsys, monkeypatch):
    from dnpl.cli.main import main

    monkeypatch.chdir(ROOT)  # the REPL's rover GBN: programs/parking.gbn.csv
    sonar = in_process(capsys, "repl", "--seed", "2", "--rover", "--sonar", stdin=":pose\n", monkeypatch=monkeypatch)
    assert "sonar rear (m)" in sonar and "sonar readings: accepted" in sonar
    plain = in_process(capsys, "repl", "--seed", "2", "--rover", stdin=":pose\n", monkeypatch=monkeypatch)
    assert "true      x=" in plain and "sonar" not in plain
    assert main(["repl", "--sonar-outliers", "0.1"]) == 2
    assert capsys.readouterr().err.startswith("error: --sonar-outliers: needs --sonar")


def test_expert_gives_its_rover_and_its_filter_the_sonar(monkeypatch):
    import dnpl.fusion.estimators as estimators
    import dnpl.rover.robot as robot
    from dnpl.experiments.expert import demonstrations
    from dnpl.rng import Rng
    from dnpl.rover.sonar import SonarConfig

    seen: list = []

    class Watched(estimators.UkfEstimator):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            seen.append(self)

    monkeypatch.setattr(estimators, "UkfEstimator", Watched)
    rovers: list = []
    original = robot.SimulatedRover

    def watched_rover(*a, **kw):
        rovers.append(original(*a, **kw))
        return rovers[-1]

    monkeypatch.setattr(robot, "SimulatedRover", watched_rover)
    good, _failed, _timed_out = demonstrations(Rng(4), 1, default_scene(), sonar=SonarConfig(outlier_prob=0.2))
    assert len(good) == 1 and seen and rovers
    assert all(r.sonar is not None and r.sonar.config.outlier_prob == 0.2 for r in rovers)
    assert all(e.ranges is not None and e.range_counts.accepted > 0 for e in seen)


def test_expert_command_with_sonar(capsys):
    plain = in_process(capsys, "expert", "-n", "2", "--seed", "1")
    sonar = in_process(capsys, "expert", "-n", "2", "--seed", "1", "--sonar")
    again = in_process(capsys, "expert", "-n", "2", "--seed", "1", "--sonar")
    clean = in_process(capsys, "expert", "-n", "2", "--seed", "1", "--sonar", "--sonar-outliers", "0")
    assert sonar == again  # the same seed, the same traces
    assert len({plain, sonar, clean}) == 3  # the sonar's draws (and their outlier rate) reach the expert's rover
    assert [line.split(",")[:4] for line in sonar.splitlines()] == [line.split(",")[:4] for line in plain.splitlines()]
    bad = dnpl("expert", "-n", "1", "--sonar-outliers", "0.1", code=2)
    assert bad.stderr.startswith("error: --sonar-outliers: needs --sonar")


# --- a sweep with sonar -----------------------------------------------------------------------------------


def test_a_sonar_sweep_does_not_depend_on_the_jobs():
    import dnpl

    prog = dnpl.load(ROOT / PARKING)
    one = dnpl.sweep(prog, runs=2, seed=7, jobs=1, sonar=True, sonar_outliers=0.1)
    two = dnpl.sweep(prog, runs=2, seed=7, jobs=2, sonar=True, sonar_outliers=0.1)
    assert one.records == two.records and one.csv() == two.csv()
    assert "--sonar --sonar-outliers 0.1" in one.replay
    assert prog.run(seed=one.records[0].seed, sonar=True, sonar_outliers=0.1).success == one.records[0].success


# --- without --sonar, exactly main's runs ------------------------------------------------------------------

# What main (72fe6ff, the sonar library merge, before this wiring) writes for
# `dnpl run programs/parking.dnp --seed 3 --slip 0.1 --start-noise 0.02 --json --log l.csv --plot p.png`
# run from the repository's folder, that run's summary, `dnpl expert -n 2 --seed 1`, and the REPL session
# ":rover on / moving(); / moving(); / :pose" with --seed 1: written by 72fe6ff's own code into data/main_72fe6ff/.
# The floats carry the UKF's last bits, so they are compared to relative 1e-9 (close_text.py); the --log and
# the summary print them rounded. (Until this was parsed, sha256 digests pinned these bytes: on another CPU
# the JSON and the traces differed in the 14th digit.)
MAIN = ROOT / "tests" / "data" / "main_72fe6ff"


def test_runs_without_sonar_are_mains_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    flags = ["--seed", "3", "--slip", "0.1", "--start-noise", "0.02"]
    log, png = tmp_path / "l.csv", tmp_path / "p.png"
    run = in_process(capsys, "run", PARKING, *flags, "--json", "--log", str(log), "--plot", str(png))
    assert_close_text(run, (MAIN / "run.json").read_text(), "the --json record")
    assert_close_text(log.read_text(), (MAIN / "log.csv").read_text(), "the --log", significant=6)
    summary = in_process(capsys, "run", PARKING, *flags)
    assert_close_text(summary, (MAIN / "summary.txt").read_text(), "the summary", rounded=True)
    expert = in_process(capsys, "expert", "-n", "2", "--seed", "1")
    assert_close_text(expert, (MAIN / "expert.csv").read_text(), "dnpl expert's traces")
    session = ":rover on\nmoving();\nmoving();\n:pose\n"
    repl = in_process(capsys, "repl", "--seed", "1", stdin=session, monkeypatch=monkeypatch)
    assert_close_text(repl, (MAIN / "repl.txt").read_text(), "the REPL's :pose", rounded=True)
    # The plot is the run's trajectory and nothing else (no echo points): the same bytes as drawing the same
    # run's log in this process (a PNG's bytes are a property of one installation: its matplotlib).
    from dnpl.engine.plot import plot_run
    from dnpl.engine.run import load_source

    result = load_source((ROOT / PARKING).read_text(), PARKING).run(3, options=parse(flags[2:]))
    assert result.session is not None and result.seed == 3
    again = tmp_path / "again.png"
    title = f"{PARKING}  seed 3: {'success' if result.success else 'failure'} ({result.reason})"  # as cmd_run
    plot_run(str(again), result.session.scene, result.session.driver.log, result, title)
    assert png.read_bytes() == again.read_bytes()
    assert not (tmp_path / "l.sonar.csv").exists()


# --- another machine, emulated ------------------------------------------------------------------------------


def test_a_sonar_run_on_another_blas_kernel_is_the_same_run(capsys, monkeypatch):
    """numpy's OpenBLAS (built with DYNAMIC_ARCH) picks its kernel for the CPU at start-up, and OPENBLAS_CORETYPE
    overrides the choice: Prescott is an old Intel kernel without AVX or FMA. With it the UKF's floats change in
    their last bits as on another CPU (measured here: this run's JSON has other bytes, a pose moves by up to 7e-13
    relative), and the run must stay the same run: every count, verdict and text equal, every float within 1e-9.
    Where numpy's BLAS is no OpenBLAS the variable is ignored and the two runs are simply the same bytes."""
    monkeypatch.chdir(ROOT)
    args = ["run", PARKING, "--seed", "3", "--sonar", "--slip", "0.1", "--start-noise", "0.02", "--json"]
    here = in_process(capsys, *args)
    there = dnpl(*args, env={"OPENBLAS_CORETYPE": "Prescott"}).stdout
    assert_close_text(there, here, "the run under OPENBLAS_CORETYPE=Prescott")
    assert '"sonar": {' in here  # the range model's linear algebra ran too
