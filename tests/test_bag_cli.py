"""`dnpl run --bag` and `dnpl sweep --bags DIR`: every bag read back with rosbags (the MCAP one with the mcap reader too)
and compared with the run's `--log` and `--out`; the options' errors before anything runs."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from cli_helpers import dnpl_main
from test_bags import TYPES

pytest.importorskip("rosbags")  # the test extra installs it: a skip here is a broken install
from rosbags.highlevel import AnyReader

ROOT = Path(__file__).resolve().parent.parent
PARKING = str(ROOT / "programs" / "parking.dnp")
TOPICS = {topic: kind for topic, kind in TYPES.items() if not topic.startswith("/sonar/")}  # test_bags' own


def read_bag(path) -> tuple[dict[str, str], dict[str, list]]:
    """(topic → type, topic → [(log time ns, message)]) of every message, read with rosbags."""
    out: dict[str, list] = {}
    with AnyReader([Path(path)]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ns, reader.deserialize(raw, conn.msgtype)))
    return types, out


def rows(path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def g6(v: float) -> str:
    return f"{v:.6g}"


def yaw(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))


def stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One run with the sonar, as both kinds of bag, with its logs."""
    import dnpl.cli.main

    folder = tmp_path_factory.mktemp("run")

    for kind in ("mcap", "bag"):
        argv = ["run", PARKING, "--seed", "7", "--sonar", "--bag", str(folder / f"run.{kind}")]
        argv += ["--log", str(folder / f"{kind}.csv")]
        assert dnpl.cli.main.main(argv) == 0
    return folder


@pytest.mark.parametrize("kind", ["mcap", "bag"])
def test_the_bag_agrees_with_the_log(recorded, kind):
    types, got = read_bag(recorded / f"run.{kind}")
    assert types == {**TOPICS, **{f"/sonar/{u}": "sensor_msgs/msg/Range" for u in range(16)}}
    log = rows(recorded / f"{kind}.csv")
    assert (recorded / "mcap.csv").read_text() == (recorded / "bag.csv").read_text()  # one seed, one run
    # one estimate, one truth, one command and one tf per control cycle of the log
    for topic in ("/odometry/filtered", "/ground_truth", "/cmd_vel", "/tf"):
        assert len(got[topic]) == len(log), topic
    for row, (t, est), (t_truth, truth), (t_cmd, cmd) in zip(
        log, got["/odometry/filtered"], got["/ground_truth"], got["/cmd_vel"]
    ):
        time_ns = round(float(row["time"]) * 1e9)
        assert t == stamp(est) == t_truth == time_ns
        assert t_cmd == time_ns - 100_000_000  # the command starts the 0.1 s cycle the row ends
        p, q = est.pose.pose.position, truth.pose.pose.position
        assert (g6(p.x), g6(p.y), g6(q.x), g6(q.y)) == (row["est_x"], row["est_y"], row["true_x"], row["true_y"])
        assert yaw(est.pose.pose.orientation) == pytest.approx(float(row["est_theta"]), rel=1e-5, abs=1e-6)
        true_theta = math.remainder(float(row["true_theta"]), math.tau)
        assert yaw(truth.pose.pose.orientation) == pytest.approx(true_theta, rel=1e-5, abs=1e-6)
        assert (g6(cmd.linear.x), g6(cmd.angular.z)) == (row["v_cmd"], row["omega_cmd"])
        cov = est.pose.covariance
        assert cov[0] > 0 and cov[7] > 0 and cov[35] > 0  # the filter's P[:3, :3]
    # the sonar: every reading of FILE.sonar.csv on /sonar/N, at its time, its range (float32)
    readings = rows(recorded / f"{kind}.sonar.csv")
    assert sum(len(got[f"/sonar/{u}"]) for u in range(16)) == len(readings) > 1000
    at = {(u, t): msg for u in range(16) for t, msg in got[f"/sonar/{u}"]}
    for r in readings:
        msg = at[(int(r["unit"]), round(float(r["time"]) * 1e9))]
        if r["range"] == "":
            assert math.isinf(msg.range)
        else:
            printed = float(r["range"])  # %.6g of the double; the message holds it as a float32
            half_unit = 0.5 * 10.0 ** (math.floor(math.log10(printed)) - 5)
            assert abs(msg.range - printed) <= half_unit + 1e-7 * printed


def test_the_mcap_bag_reads_with_the_mcap_library(recorded):
    from mcap.reader import make_reader

    _types, got = read_bag(recorded / "run.mcap")
    counts: dict[str, int] = {}
    with open(recorded / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert schema.name == (TOPICS.get(channel.topic) or "sensor_msgs/msg/Range")
            if channel.topic == "/cmd_vel":
                assert message.log_time == got["/cmd_vel"][counts["/cmd_vel"] - 1][0]
    assert counts == {topic: len(msgs) for topic, msgs in got.items()}


def test_topics_renamed_to_rosarias(tmp_path, capsys):
    bag = tmp_path / "r.bag"
    flags = ["--bag-topic", "cmd_vel=/RosAria/cmd_vel", "--bag-topic", "/odom=/RosAria/pose"]
    code, _, err = dnpl_main(capsys, "run", PARKING, "--seed", "3", "--bag", str(bag), *flags)
    assert code == 0, err
    types, _ = read_bag(bag)
    assert types["/RosAria/cmd_vel"] == "geometry_msgs/msg/Twist" and "/cmd_vel" not in types
    assert types["/RosAria/pose"] == "nav_msgs/msg/Odometry" and "/odom" not in types


def test_a_sweep_writes_one_bag_per_run(tmp_path, capsys):
    bags, out = tmp_path / "bags", tmp_path / "rows.csv"
    argv = ["sweep", PARKING, "--runs", "3", "--seed", "2", "--jobs", "2", "--bags", str(bags), "--out", str(out)]
    code, _, err = dnpl_main(capsys, *argv, "--bag-format", "bag")
    assert code == 0, err
    table = rows(out)
    names = sorted(p.name for p in bags.iterdir())
    assert names == [f"run{r['index']}-seed{r['seed']}.bag" for r in table]
    for r in table:
        _types, got = read_bag(bags / f"run{r['index']}-seed{r['seed']}.bag")
        last = got["/ground_truth"][-1][1].pose.pose.position
        assert (last.x, last.y) == (float(r["x"]), float(r["y"]))  # the record's final pose, exactly
    # a worker's bag is `dnpl run --seed SEED_i --bag`'s, byte for byte
    first = table[0]
    again = tmp_path / "again.bag"
    code, _, _ = dnpl_main(capsys, "run", PARKING, "--seed", first["seed"], "--bag", str(again))
    assert code == 0 and again.read_bytes() == (bags / names[0]).read_bytes()


@pytest.mark.slow  # about 5 s: three bag sweeps
def test_the_bags_folder_is_made_padded_and_checked(tmp_path, capsys):
    deep = tmp_path / "a" / "b"
    code, _, err = dnpl_main(
        capsys, "sweep", PARKING, "--runs", "11", "--seed", "1", "--jobs", "2", "--bags", str(deep)
    )
    assert code == 0, err
    names = sorted(p.name for p in deep.iterdir())
    assert len(names) == 11 and names[0].startswith("run00-seed") and names[-1].startswith("run10-seed")
    assert all(n.endswith(".mcap") for n in names)


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["sweep", PARKING, "--runs", "1", "--bag", "x.mcap"], 2, "error: --bag: a sweep runs many times; --bags DIR"),
        (["sweep", PARKING, "--runs", "1", "--bag-format", "bag"], 2, "error: --bag-format: needs --bags DIR"),
        (
            ["sweep", PARKING, "--runs", "1", "--bags", "B", "--bag-format", "db3"],
            2,
            "--bag-format: must be mcap or bag",
        ),
        (["sweep", "-c", "x = 1", "--runs", "1", "--bags", "B"], 2, "--bags: the program does not use the rover"),
        (["sweep", PARKING, "--runs", "1", "--bags", "B", "--batch", "4"], 2, "--batch 4 cannot be given with it"),
        (["run", PARKING, "--bag-topic", "odom=/o"], 2, "error: --bag-topic: needs --bag FILE"),
        (["run", PARKING, "--bag", "r.bag", "--bag-topic", "odom"], 2, "--bag-topic: expected KEY=/NAME"),
        (["run", PARKING, "--bag", "r.bag", "--bag-topic", "wheels=/w"], 2, "cannot remap 'wheels'"),
        (["run", PARKING, "--bag", "r.db3"], 2, "the name must end in .mcap"),
        (["run", PARKING, "--bag", PARKING], 2, "would overwrite the program"),
        (["run", "-c", "x = 1", "--bag", "r.bag"], 2, "error: --bag: the program does not use the rover"),
        (["run", PARKING, "--bag", "no/such/r.bag"], 5, "error: cannot write 'no/such/r.bag': no folder 'no/such'"),
    ],
)
def test_bad_bag_options(tmp_path, capsys, monkeypatch, argv, code, message):
    monkeypatch.chdir(tmp_path)
    got, out, err = dnpl_main(capsys, *argv)
    assert (got, out) == (code, "") and message in err and len(err.splitlines()) <= 4, err
    assert list(tmp_path.iterdir()) == []  # refused before anything is written, the bags' folder too


def test_no_bag_replaces_an_input(tmp_path, capsys):
    folder = tmp_path / "bags"
    folder.mkdir()
    program = folder / "run0-seed1.mcap"  # a program whose name is a bag's
    program.write_text(Path(PARKING).read_text())
    (folder / "run0-seed1.gbn.csv").write_text((ROOT / "programs" / "parking.gbn.csv").read_text())
    code, _, err = dnpl_main(capsys, "sweep", str(program), "--runs", "1", "--bags", str(folder))
    assert code == 2 and f"the bags' names would overwrite the program {program}" in err
    (tmp_path / "file").write_text("")
    code, _, err = dnpl_main(capsys, "sweep", PARKING, "--runs", "1", "--bags", str(tmp_path / "file"))
    assert code == 5 and "cannot write bags into" in err and "it is not a folder" in err
