"""The shipped programs and data: parking.dnp and its variants, the GBNs and the commands that make them."""

import contextlib
import io
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from close_text import assert_close_text

import dnpl
import dnpl.cli.main
from dnpl.gbn.dag_files import read_network
from dnpl.gbn.files import read_gbn

ROOT = Path(__file__).resolve().parent.parent
PROGRAMS = ROOT / "programs"
VARIANTS = (
    "parking_calibrated",
    "parking_classic",
    "parking_classic_means",
    "parking_crisp",
    "parking_noresample",
    "parking_replan",
    "parking_stdlib",
)


def run_once(program: Path, seed: int, **options):
    return dnpl.load(program).run(seed, **options)


@pytest.mark.parametrize("seed", [1, 7])
def test_parking_stdlib_is_the_same_run_as_parking(seed):
    a = run_once(PROGRAMS / "parking.dnp", seed).as_dict()
    b = run_once(PROGRAMS / "parking_stdlib.dnp", seed).as_dict()
    assert a == b


def classic_thresholds(name: str) -> list[float]:
    text = (PROGRAMS / name).read_text()
    return [float(x) for x in re.findall(r"^t[1-7] = ([0-9.]+);", text, re.MULTILINE)]


def test_classic_at_the_means_has_the_gbn_means():
    gbn = read_gbn(str(PROGRAMS / "parking.gbn.csv"))
    assert classic_thresholds("parking_classic_means.dnp") == [round(float(m), 4) for m in gbn.mean]


@pytest.mark.parametrize("name", ["parking_classic.dnp", "parking_classic_means.dnp"])
def test_classic_programs_have_crisp_loops_on_top_level_thresholds(name):
    text = (PROGRAMS / name).read_text()
    assert "nwhile" not in text and "updateTargetLocations" not in text  # no GBN sampling, no resampling
    loops = re.findall(r"while \((current\w+) < (\w+)\)", text)
    assert [t for _v, t in loops] == [f"t{k}" for k in range(1, 8)]  # the loops read the thresholds
    assert len(classic_thresholds(name)) == 7


def test_the_two_classic_programs_differ_only_in_their_thresholds():
    means = (PROGRAMS / "parking_classic_means.dnp").read_text().splitlines()
    calibrated = (PROGRAMS / "parking_classic.dnp").read_text().splitlines()
    assert len(means) == len(calibrated)
    changed = [k for k, (a, b) in enumerate(zip(means, calibrated)) if a != b]
    assert [means[k].split("=")[0] for k in changed] == [f"t{k} " for k in range(1, 8)]
    # the calibration lowers every threshold: a crisp loop stops past it and the rover coasts on
    assert all(
        c < m
        for c, m in zip(classic_thresholds("parking_classic.dnp"), classic_thresholds("parking_classic_means.dnp"))
    )


def test_classic_program_does_not_resample():
    result = run_once(PROGRAMS / "parking_classic_means.dnp", 3)
    assert result.resamples == 0
    # The plan it executes is its own thresholds (here the GBN's means), not the engine's sampled targets.
    for executed, threshold in zip(result.executed, classic_thresholds("parking_classic_means.dnp")):
        assert -0.01 < executed - threshold < 0.06  # a crisp stop overshoots; the estimate settles by millimetres


def body(text: str) -> str:
    """A program without its leading comment block."""
    lines = text.splitlines(keepends=True)
    while lines and (lines[0].startswith("//") or not lines[0].strip()):
        lines.pop(0)
    return "".join(lines)


def test_noresample_is_parking_with_next_motion():
    parking = body((PROGRAMS / "parking.dnp").read_text())
    ablation = body((PROGRAMS / "parking_noresample.dnp").read_text())
    assert parking.count("updateTargetLocations();") == 7
    assert ablation == parking.replace("updateTargetLocations();", "nextMotion();")
    result = run_once(PROGRAMS / "parking_noresample.dnp", 3)
    assert result.resamples == 0 and len(result.executed) == 7


def test_crisp_is_parking_with_while_for_nwhile():
    parking = body((PROGRAMS / "parking.dnp").read_text())
    ablation = body((PROGRAMS / "parking_crisp.dnp").read_text())
    assert parking.count("nwhile (") == 7
    assert ablation == re.sub(r"nwhile \((current\w+ < targetLocation\d), sigma\d\)", r"while (\1)", parking)
    result = run_once(PROGRAMS / "parking_crisp.dnp", 3)
    assert result.resamples == 6 and len(result.executed) == 7  # the same resampling


def offsets(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"^o[1-7] = (-?[0-9.]+);", text, re.MULTILINE)]


def test_the_calibrated_dnp_is_parking_with_its_offsets_written_in():
    from dnpl.engine.run import load_source
    from dnpl.experiments.calibrate import find_offsets, with_offsets, written

    parking = (PROGRAMS / "parking.dnp").read_text()
    shipped = (PROGRAMS / "parking_calibrated.dnp").read_text()
    gbn = read_gbn(str(PROGRAMS / "parking.gbn.csv"))
    zero = with_offsets(parking, load_source(parking, "p.dnp").linked.main, gbn.nodes, [n.unit for n in gbn.nodes])
    found = find_offsets(load_source(zero, "z.dnp").linked.main, 7)
    assert written(zero, found, offsets(shipped)) == shipped  # parking.dnp, its offsets, nothing else
    assert len(offsets(shipped)) == 7 and any(o != 0.0 for o in offsets(shipped))
    for k in range(1, 8):  # each offset is added to its target just before the loop that reads it
        assert re.search(rf"targetLocation{k} = targetLocation{k} \+ o{k};\nnwhile \(\w+ < targetLocation{k},", shipped)
    result = run_once(PROGRAMS / "parking_calibrated.dnp", 3)
    assert result.resamples == 6 and len(result.executed) == 7


def test_replan_plans_from_the_estimate_with_crisp_loops():
    text = (PROGRAMS / "parking_replan.dnp").read_text()
    assert "nwhile" not in text and "nif" not in text and "updateTargetLocations" not in text
    for name in ("poseX()", "poseY()", "poseTheta()"):
        assert name in text
    result = run_once(PROGRAMS / "parking_replan.dnp", 3)
    assert result.resamples == 0 and len(result.executed) == 7
    # every planned target is the motion's targetLocationK: what it executed is that plan plus a crisp overshoot
    for k, executed in enumerate(result.executed, start=1):
        assert -0.01 < executed - result.variables[f"targetLocation{k}"] < 0.06  # the estimate settles too


def test_variant_gbns_are_copies_of_the_learned_one():
    learned = (PROGRAMS / "parking.gbn.csv").read_bytes()
    for name in VARIANTS:
        assert (PROGRAMS / f"{name}.gbn.csv").read_bytes() == learned, name


def test_listing1_runs_with_its_five_node_gbn():
    gbn = read_gbn(str(PROGRAMS / "listing1.gbn.csv"))
    assert [str(n) for n in gbn.nodes] == ["move backward", "turn left", "move backward", "turn right", "move backward"]
    result = run_once(PROGRAMS / "listing1.dnp", 2)
    assert result.resamples == 4 and len(result.executed) == 5


def test_same_seed_same_bytes():
    cmd = [sys.executable, "-m", "dnpl", "run", str(PROGRAMS / "parking.dnp"), "--seed", "5", "--json"]
    first = subprocess.run(cmd, capture_output=True, check=True).stdout
    second = subprocess.run(cmd, capture_output=True, check=True).stdout
    assert first == second and b'"seed": 5' in first


def regeneration_commands() -> list[str]:
    """The `dnpl …` / `cp` lines of the regeneration block of docs/development.md."""
    text = (ROOT / "docs" / "development.md").read_text(encoding="utf-8")
    block = text.split("<!-- regenerate-gbn -->")[1].split("```")[1]
    lines = block.splitlines()[1:]  # the first line is the fence's language tag
    return [line.strip() for line in lines if line.strip() and not line.startswith("#")]


# The fast form: the regeneration block (docs/development.md) says -n 200. `dnpl learn` needs one trace more than the GBN's 7 nodes, and
# the demonstrations come from one generator in turn, so the first FEW are the shipped traces' first FEW; the
# calibration runs the program FEW_RUNS times in each of its two rounds.
# With --record-state the GBN has 31 nodes, so its fast form records FEW_STATES = 32 demonstrations.
FEW, FEW_RUNS, FEW_STATES = 10, 4, 32


def few_traces(name: str) -> int:
    """How many demonstrations the fast form records into the trace file `name`."""
    return FEW_STATES if name == "programs/parking_state.traces.csv" else FEW


def fewer(words: list[str]) -> list[str]:
    """A regeneration command in its fast form: `dnpl expert -n FEW` (FEW_STATES with --record-state),
    `dnpl calibrate -n FEW_RUNS --rounds 1`."""
    words = list(words)
    if words[:2] == ["dnpl", "calibrate"] and "--rounds" not in words:
        words += ["--rounds", "1"]
    if "-n" in words:
        few = FEW_RUNS if words[1] == "calibrate" else FEW_STATES if "--record-state" in words else FEW
        words[words.index("-n") + 1] = str(few)
    return words


def regenerate(tmp_path, *, few: bool) -> list[str]:
    """Run the block in tmp_path/programs, which starts with the hand-written programs (the .dnp files); the
    names of the files the commands wrote. `few`: each command in its fast form (`fewer`), run in this process;
    otherwise as written, each in a process of its own as a person runs them."""
    commands = regeneration_commands()
    assert any(c.startswith("dnpl expert") for c in commands) and any(c.startswith("dnpl learn") for c in commands)
    (tmp_path / "programs").mkdir()
    for source in PROGRAMS.glob("*.dnp"):
        shutil.copyfile(source, tmp_path / "programs" / source.name)
    written = []
    for line in commands:
        words = fewer(line.split()) if few else line.split()
        if words[0] == "dnpl" and few:
            with contextlib.chdir(tmp_path), contextlib.redirect_stderr(io.StringIO()) as err:
                code = dnpl.cli.main.main(words[1:])
            assert code == 0, f"{' '.join(words)}: exit {code}\n{err.getvalue()}"
        elif words[0] == "dnpl":
            subprocess.run([sys.executable, "-m", "dnpl", *words[1:]], cwd=tmp_path, check=True, capture_output=True)
        elif words[0] == "cp":
            shutil.copyfile(tmp_path / words[1], tmp_path / words[2])
        else:
            raise AssertionError(f"unexpected command in the regeneration block: {line}")
        written.append(words[words.index("-o") + 1] if words[0] == "dnpl" else words[2])
    shipped = {f"programs/{p.name}" for p in PROGRAMS.glob("*.csv")} - {"programs/paper.gbn.csv"}
    assert shipped <= set(written), f"shipped but not regenerated: {sorted(shipped - set(written))}"
    assert {f"programs/{v}.gbn.csv" for v in VARIANTS} <= set(written)
    assert {"programs/parking_classic_means.dnp", "programs/parking_classic.dnp"} <= set(written)
    assert "programs/parking_calibrated.dnp" in written
    return written


def constants_apart(name: str, regenerated: str) -> None:
    """A regenerated classic program (the calibrated DNP) is the shipped one but for its seven thresholds (offsets)."""
    shipped, got = (ROOT / name).read_text().splitlines(), regenerated.splitlines()
    assert len(got) == len(shipped), name
    changed = [k for k, (a, b) in enumerate(zip(got, shipped)) if a != b]
    assert all(re.fullmatch(r"(t[1-7] = \d|o[1-7] = -?\d)\.\d{4};   // .*", got[k]) for k in changed), name


@pytest.mark.slow  # about 15 s: each documented command runs once (the default suite has the fast checks of every shipped file)
def test_documented_commands_write_every_shipped_file(tmp_path):
    """The fast form of the regeneration block (`fewer`): every command writes its file, and each is what the shipped
    one is made of (the full block: the slow test below)."""
    written = regenerate(tmp_path, few=True)
    for name in written:
        got = (tmp_path / name).read_text()
        if name.endswith(".traces.csv"):  # the shipped traces' first FEW, to the last bits of the UKF's floats
            shipped = (ROOT / name).read_text().splitlines(keepends=True)
            first = [line for line in shipped[1:] if int(line.split(",")[0]) <= few_traces(name)]
            assert_close_text(got, "".join(shipped[:1] + first), name)
        elif name.endswith(".gbn.csv"):  # the same nodes, learned from FEW traces
            gbn, reference = read_network(str(tmp_path / name)), read_network(str(ROOT / name))
            traces = few_traces(name.replace(".gbn.csv", ".traces.csv"))
            assert gbn.nodes == reference.nodes and gbn.prior_size == pytest.approx(traces, abs=0.01), name
            assert got.splitlines()[0] == (ROOT / name).read_text().splitlines()[0], name
        else:
            constants_apart(name, got)
    copies = {(tmp_path / f"programs/{v}.gbn.csv").read_bytes() for v in VARIANTS}
    assert copies == {(tmp_path / "programs/parking.gbn.csv").read_bytes()}
    # the thresholds at the means are the learned GBN's means
    means = read_gbn(str(tmp_path / "programs/parking.gbn.csv")).mean
    text = (tmp_path / "programs/parking_classic_means.dnp").read_text()
    assert re.findall(r"^t[1-7] = ([0-9.]+);", text, re.MULTILINE) == [f"{m:.4f}" for m in means]


@pytest.mark.slow
def test_documented_commands_regenerate_the_shipped_files(tmp_path):
    """The regeneration block as written regenerates every shipped file: the CSVs to relative 1e-9 (their floats
    carry the UKF's last bits, which differ between CPUs), the two classic programs byte for byte.

    A program's thresholds are printed with 4 decimals: a last-bit change could flip one only if it sat within
    ~1e-13 of a rounding boundary, or a crisp loop's stop if its estimate did at the crossing cycle (~2e-11 of a
    5 mm step, over 200 runs × 7 loops × 6 rounds: ~1e-7); checked under OpenBLAS's Prescott kernel, they came
    out byte for byte (`dnpl calibrate -n 200` is minutes: 7 min at load 5)."""
    written = regenerate(tmp_path, few=False)
    for name in written:
        if name.endswith(".csv"):
            assert_close_text((tmp_path / name).read_text(), (ROOT / name).read_text(), name)
        else:
            assert (tmp_path / name).read_bytes() == (ROOT / name).read_bytes(), name
