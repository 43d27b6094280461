"""`dnpl calibrate`: thresholds found and rewritten byte for byte, a DNP's offsets written in and rewritten, the
correction loop, the command's refusals, and rounds that set the constants on the parse measuring what the rewritten
text measures."""

import subprocess
import sys
from pathlib import Path

import pytest

from dnpl.engine.run import load_source
from dnpl.errors import StaticError
from dnpl.experiments import calibrate as cal

ROOT = Path(__file__).resolve().parent.parent
PROGRAMS = ROOT / "programs"

TOY = """// two motions
t1 = 0.5;   // a move
t2 = -1.25e-1;
x = t1 + t2;
def f() { t1 = 3; return t1; }   // not top level: not a threshold
while (currentDistance < t1) { moving(); currentDistance = getPose(); }
"""


def toy(text: str = TOY):
    return load_source(text, "toy.dnp")


def test_thresholds_are_the_top_level_numbers_t1_to_tn():
    found = cal.find_thresholds(toy().linked.main, 2)
    assert [(t.name, t.value) for t in found] == [("t1", 0.5), ("t2", -0.125)]
    out = cal.written(TOY, found, [0.51234, -0.00001])
    assert out == TOY.replace("t1 = 0.5;", "t1 = 0.5123;").replace("t2 = -1.25e-1;", "t2 = 0.0000;")


@pytest.mark.parametrize(
    "text, message",
    [
        ("t1 = 0.5;", "no top-level threshold t2"),
        ("t1 = 0.5; t2 = t1 * 2;", "threshold 't2' is not a constant assignment: its value must be a number"),
        ("t1 = 0.5; t2 = 1; t3 = 2;", "t3: the GBN has 2 motions"),
        ("t1 = 0.5; t2 = 1; t1 = 2;", "threshold 't1' is assigned 2 times at the top level"),
        ("t1 = 0.5; x = 0; nif (x < 1, 1) { t2 = 1 }", "threshold 't2' is not assigned at the top level"),
    ],
)
def test_what_cannot_be_calibrated_is_a_static_error(text, message):
    with pytest.raises(StaticError, match=message):
        cal.find_thresholds(toy(text).linked.main, 2)


def test_the_loop_converges_on_a_response_with_a_slope_and_an_overshoot(monkeypatch):
    # A stand-in for the runs: executed = 0.8·t + overshoot (moves 1.3 cm, turns 3 cm), SE 0.5 mm.
    overshoot = [0.013, 0.03]
    calls = []

    def fake_measure(values):
        calls.append(list(values))
        mean = tuple(0.8 * v + o for v, o in zip(values, overshoot))
        return cal.Round(tuple(values), mean, (0.0005, 0.0005), 10)

    monkeypatch.setattr(cal, "measurer", lambda *args, **kw: fake_measure)
    mu = [0.5, 0.9]
    text, rounds = cal.calibrate(toy(), mu, runs=10, rounds=8, seed=1)
    assert calls[0] == [0.5, 0.9]  # round 0: the thresholds at the means
    assert rounds[-1].agrees(mu) and not rounds[0].agrees(mu)
    assert len(rounds) <= 4  # the secant finds the slope after the first correction
    written = [t.value for t in cal.find_thresholds(toy(text).linked.main, 2)]
    assert written == list(rounds[-1].values)  # what is written is what was measured last
    for w, m, o in zip(written, mu, overshoot):
        assert 0.8 * w + o == pytest.approx(m, abs=0.0005)


def test_zero_rounds_writes_the_means_and_runs_nothing(monkeypatch):
    monkeypatch.setattr(cal, "measurer", lambda *a, **k: pytest.fail("no runs with --rounds 0"))
    text, rounds = cal.calibrate(toy(), [0.66004, 0.88744], runs=10, rounds=0, seed=1)
    assert rounds == [] and "t1 = 0.6600;" in text and "t2 = 0.8874;" in text  # 4 decimals, as written


def test_the_command_changes_only_the_thresholds(tmp_path):
    out = tmp_path / "cal.dnp"
    source = PROGRAMS / "parking_classic_means.dnp"
    cmd = [sys.executable, "-m", "dnpl", "calibrate", str(source), "-n", "4", "--rounds", "1", "--seed", "2"]
    proc = subprocess.run([*cmd, "--jobs", "1", "-o", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "round 0 (thresholds at the GBN's means), 4 runs" in proc.stderr and "round 1" in proc.stderr
    before, after = source.read_text(), out.read_text()
    changed = [(a, b) for a, b in zip(before.splitlines(), after.splitlines()) if a != b]
    assert len(before.splitlines()) == len(after.splitlines()) and 1 <= len(changed) <= 7
    assert all(a.split("=")[0] == b.split("=")[0] and a.split(";")[1:] == b.split(";")[1:] for a, b in changed)
    # with -n 4 nothing is within one SE by chance alone here: the verdict says so and names the remedy
    assert "dnpl calibrate:" in proc.stderr


def test_the_command_never_writes_onto_its_input(tmp_path):
    program = tmp_path / "c.dnp"
    program.write_bytes((PROGRAMS / "parking_classic_means.dnp").read_bytes())
    (tmp_path / "c.gbn.csv").write_bytes((PROGRAMS / "parking.gbn.csv").read_bytes())
    for target, what in ((program, "the program"), (tmp_path / "c.gbn.csv", "the GBN")):
        proc = subprocess.run(
            [sys.executable, "-m", "dnpl", "calibrate", str(program), "--rounds", "0", "-o", str(target)],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 2 and f"would overwrite {what} " in proc.stderr, proc.stderr
    assert program.read_bytes() == (PROGRAMS / "parking_classic_means.dnp").read_bytes()


def test_a_program_whose_targets_no_top_level_loop_reads_is_refused_before_any_run(tmp_path):
    # parking_stdlib.dnp is `import motion; park();`: its loops are the library's, where no offset can go
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "dnpl",
            "calibrate",
            str(PROGRAMS / "parking_stdlib.dnp"),
            "-o",
            str(tmp_path / "x.dnp"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 3 and "no loop of the main program's top level reads targetLocation1, " in proc.stderr
    assert not (tmp_path / "x.dnp").exists()


@pytest.mark.parametrize(
    "extra", [["--rounds", "0"], ["--rounds", "1", "-n", "2"], ["--gbn", "g.csv", "--rounds", "0"]]
)
def test_a_program_without_the_rover_is_refused_for_what_it_lacks(capsys, tmp_path, monkeypatch, extra):
    from cli_helpers import dnpl_main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.dnp").write_text("x = 1;\nprint(x)\n")
    (tmp_path / "g.csv").write_bytes((PROGRAMS / "parking.gbn.csv").read_bytes())
    code, out, err = dnpl_main(capsys, "calibrate", "p.dnp", *extra, "-o", "x.dnp")
    assert (code, out) == (3, "") and not (tmp_path / "x.dnp").exists()
    assert err.startswith("error: p.dnp: the program calls no rover builtin: it has no motion whose stop calibrate ")
    assert "--gbn" not in err and "GBN" not in err


DNP = """// two motions
import math;
nwhile (currentDistance < targetLocation1, sigma1) {   // a move
    moving();
    currentDistance = getPose();
}
updateTargetLocations();
if (1 < 2) {
  while (currentAngle < targetLocation2) { turning(); currentAngle = getAngle(); }
}
  while (currentAngle < targetLocation2) { turning(); currentAngle = getAngle(); }
"""


def test_a_dnp_gets_an_offset_per_target_before_the_loop_that_reads_it():
    main = load_source(DNP, "dnp.dnp").linked.main
    out = cal.with_offsets(DNP, main, ["move backward", "turn left"], ["m", "rad"])
    lines = out.splitlines()
    assert lines[:2] == ["// two motions", "import math;"]  # the leading comments and imports stay first
    assert lines[5:8] == [
        "o1 = 0.0000;   // motion 1: move backward (m)",
        "o2 = 0.0000;   // motion 2: turn left (rad)",
        "",
    ]
    assert lines[8:10] == [
        "targetLocation1 = targetLocation1 + o1;",
        "nwhile (currentDistance < targetLocation1, sigma1) {   // a move",
    ]
    # the first top-level loop on targetLocation2 (not the one inside the if), indented as it is
    assert lines[-2:] == [
        "  targetLocation2 = targetLocation2 + o2;",
        "  while (currentAngle < targetLocation2) { turning(); currentAngle = getAngle(); }",
    ]
    added = {2, 3, 4, 5, 6, 7, 8, len(lines) - 2}  # the comment block, o1, o2, a blank line, the two additions
    assert [ln for i, ln in enumerate(lines) if i not in added] == DNP.splitlines()  # every other line kept
    found = cal.find_offsets(load_source(out, "o.dnp").linked.main, 2)
    assert [(o.name, o.value) for o in found] == [("o1", 0.0), ("o2", 0.0)]
    assert cal.find_constants(load_source(out, "o.dnp").linked.main, 2)[0] == "offset"
    assert cal.written(out, found, [-0.00301, 0.02414]).count("o1 = -0.0030;") == 1


@pytest.mark.parametrize(
    "text, message",
    [
        ("o1 = 0.5;", "no top-level offset o2"),
        ("o1 = 0.5; o2 = o1 * 2;", "offset 'o2' is not a constant assignment: its value must be a number"),
        ("o1 = 0.5; o2 = 1; o3 = 2;", "o3: the GBN has 2 motions, so offsets are o1..o2"),
    ],
)
def test_offsets_follow_the_rules_of_thresholds(text, message):
    with pytest.raises(StaticError, match=message):
        cal.find_offsets(toy(text).linked.main, 2)


def test_a_dnp_is_calibrated_from_offsets_at_zero(monkeypatch):
    # executed = target + offset + a stopping bias; the targets' mean is μ: the offsets converge on −bias
    bias = [0.012, 0.025]
    calls = []

    def fake_measure(values):
        calls.append(list(values))
        return cal.Round(tuple(values), tuple(m + v + b for m, v, b in zip(mu, values, bias)), (0.0005,) * 2, 10)

    monkeypatch.setattr(cal, "measurer", lambda *args, **kw: fake_measure)
    mu = [0.66, 0.86]
    main = load_source(DNP, "dnp.dnp").linked.main
    program = load_source(cal.with_offsets(DNP, main, ["move backward", "turn left"], ["m", "rad"]), "dnp.dnp")
    text, rounds = cal.calibrate(program, mu, runs=10, rounds=5, seed=1)
    assert calls[0] == [0.0, 0.0] and rounds[-1].agrees(mu)
    assert [o.value for o in cal.find_offsets(load_source(text, "c.dnp").linked.main, 2)] == [-0.012, -0.025]
    zero, none = cal.calibrate(program, mu, runs=10, rounds=0, seed=1)
    assert none == [] and zero == program.text


THREE = """nwhile (currentDistance < targetLocation1, sigma1) { moving(); currentDistance = getPose(); }
updateTargetLocations();
nwhile (currentAngle < targetLocation2, sigma2) { turning(); currentAngle = getAngle(); }
nextMotion();
nwhile (currentDistance < targetLocation3, sigma3) { moving(); currentDistance = getPose(); }
"""


def test_a_dnps_offsets_answer_for_their_own_stops_not_for_the_resampled_targets(monkeypatch):
    # Motion 2's target is resampled after motion 1 and moves with what motion 1 executed (the GBN's coefficient
    # b2): its executed mean = μ2 + b2·(m̄1 − μ1) + offset + bias. Correcting each offset by its motion's whole gap
    # counts motion 1's gap twice; by aim − m̄ (μ plus what the motion inherits), every offset is right in one
    # step. Motion 3 keeps its plan (nextMotion()): it inherits nothing, whatever b3.
    mu, b, bias = [0.66, 0.86, 0.40], [0.0, 0.9, -0.7], [-0.003, 0.024, -0.011]
    main = load_source(THREE, "three.dnp").linked.main
    coupling = cal.resampling_coupling(main, b)
    assert coupling == [0.0, 0.9, 0.0]

    def fake_measure(values):
        means, before = [], 0.0
        for m, c, o, e in zip(mu, coupling, values, bias):
            means.append(m + c * before + o + e)
            before = means[-1] - m
        return cal.Round(tuple(values), tuple(means), (0.0005,) * 3, 10)

    monkeypatch.setattr(cal, "measurer", lambda *args, **kw: fake_measure)
    nodes = ["move backward", "turn left", "move backward"]
    program = load_source(cal.with_offsets(THREE, main, nodes, ["m", "rad", "m"]), "three.dnp")
    text, rounds = cal.calibrate(program, mu, runs=10, rounds=5, seed=1, coef=b)
    assert len(rounds) == 2 and rounds[-1].agrees(mu)  # one correction
    written = [o.value for o in cal.find_offsets(load_source(text, "c.dnp").linked.main, 3)]
    assert written == pytest.approx([-v for v in bias], abs=1e-12)
    assert rounds[0].aims(mu, coupling) != list(mu) and rounds[0].aims(mu, [0.0] * 3) == list(mu)
    # without the coupling the same loop needs more corrections: each one counts the inherited gap again
    _text, plain = cal.calibrate(program, mu, runs=10, rounds=5, seed=1)
    assert len(plain) > 2


def test_the_command_writes_a_dnps_offsets(tmp_path):
    out = tmp_path / "cal.dnp"
    cmd = [sys.executable, "-m", "dnpl", "calibrate", str(PROGRAMS / "parking.dnp"), "-n", "2", "--rounds", "1"]
    proc = subprocess.run([*cmd, "--seed", "3", "--jobs", "1", "-o", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "round 0 (offsets at 0), 2 runs: mean executed − μ (SE): o1 " in proc.stderr
    assert "round 1 (after correction 1), 2 runs" in proc.stderr and "dnpl calibrate: " in proc.stderr
    text = out.read_text()
    assert len(cal.find_offsets(load_source(text, str(out)).linked.main, 7)) == 7
    assert text.count("targetLocation3 = targetLocation3 + o3;\nnwhile (currentDistance < targetLocation3") == 1
