"""Long work that survives Ctrl-C: `dnpl report` checkpoints each finished cell, writes the finished cells marked
INTERRUPTED, and the same command resumes (issue 22, item 2); `dnpl.report` raises Interrupted with the partial."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import dnpl_main

import dnpl
from dnpl.experiments.report import grid

ROOT = Path(__file__).resolve().parent.parent
PROGRAMS = ROOT / "programs"
VARYING = ("date", "wall_time_s", "resumed", "jobs")  # what differs between two runs of the same report


@pytest.fixture
def small_grid(monkeypatch):
    """Two controllers × two perturbations (4 cells, the DNP first), so a report takes a few seconds."""
    monkeypatch.setattr(grid, "CONTROLLERS", grid.CONTROLLERS[:2])
    monkeypatch.setattr(grid, "CONDITIONS", grid.CONDITIONS[:2])


def stop_after(runs: int):
    """A progress factory whose callback raises KeyboardInterrupt (what Ctrl-C raises) once `runs` runs are done."""
    totals = []

    def factory(total):
        totals.append(total)

        def progress(done):
            if done >= runs:
                raise KeyboardInterrupt

        return progress

    factory.totals = totals
    return factory


def counting():
    totals = []

    def factory(total):
        totals.append(total)
        return lambda done: None

    factory.totals = totals
    return factory


def report_json(folder: Path) -> dict:
    data = json.loads((folder / "report.json").read_text())
    for key in VARYING:
        data["meta"].pop(key)
    return data


def test_an_interrupted_report_is_written_marked_and_resumes_with_fewer_runs(small_grid, tmp_path):
    whole = tmp_path / "whole"
    dnpl.report(1, 3, 1, programs=str(PROGRAMS), output=str(whole))
    assert not (whole / "checkpoint.json").exists()  # a finished report has nothing to resume

    out = tmp_path / "cut"
    with pytest.raises(dnpl.Interrupted) as info:
        dnpl.report(1, 3, 1, programs=str(PROGRAMS), output=str(out), progress=stop_after(2))
    partial = info.value.partial
    assert isinstance(info.value, KeyboardInterrupt) and partial.interrupted and len(partial.cells) == 2
    md = (out / "report.md").read_text()
    assert "**INTERRUPTED** by SIGINT: 2 of 4 cells finished" in md
    cut = json.loads((out / "report.json").read_text())
    assert cut["meta"]["interrupted"] is True and len(cut["cells"]) == 2
    saved = json.loads((out / "checkpoint.json").read_text())
    assert saved["seed"] == 3 and len(saved["cells"]) == 2

    notes: list[str] = []
    runs = counting()
    again = dnpl.report(1, 3, 1, programs=str(PROGRAMS), output=str(out), progress=runs, note=notes.append)
    assert runs.totals == [2]  # two cells of one run: the two checkpointed cells are not run again
    assert any("resuming from" in n and "2 of 4 cells done" in n and "2 to run" in n for n in notes), notes
    assert not again.interrupted and again.meta["resumed"] == 2 and not (out / "checkpoint.json").exists()
    assert report_json(out) == report_json(whole)  # the same numbers as the report that ran in one go
    assert "INTERRUPTED" not in (out / "report.md").read_text()


def test_a_cell_is_resumed_only_if_its_inputs_are_the_same(small_grid, tmp_path):
    programs = tmp_path / "programs"
    shutil.copytree(PROGRAMS, programs)
    out = tmp_path / "r"
    with pytest.raises(dnpl.Interrupted):
        dnpl.report(1, 3, 1, programs=str(programs), output=str(out), progress=stop_after(3))
    saved = json.loads((out / "checkpoint.json").read_text())["cells"].values()
    assert len(saved) == 3
    edited = grid.CONTROLLERS[1]
    kept = [c for c in saved if c["controller"] != edited.title]
    assert 0 < len(kept) < 3
    program = programs / edited.program
    program.write_text(program.read_text() + "\n// edited\n")  # the second controller's program changed
    again = dnpl.report(1, 3, 1, programs=str(programs), output=str(out), progress=stop_after(0), on_interrupt="return")
    assert again.meta["resumed"] == len(kept)  # the DNP's saved cells; the edited controller's cells run again


def test_the_fingerprint_covers_program_gbn_options_seed_and_runs(tmp_path):
    from dnpl.experiments.report.checkpoint import fingerprint
    from dnpl.experiments.sweep import prepare

    gbn = tmp_path / "g.csv"
    gbn.write_bytes((PROGRAMS / "parking.gbn.csv").read_bytes())
    prog = dnpl.load(PROGRAMS / "parking.dnp")

    def key(program=prog, runs=2, seed=3, **options):
        job, _ = prepare(program, dnpl.RunOptions.from_keywords(gbn=str(gbn), **options))
        return fingerprint(job, runs, seed)

    same = key()
    assert key() == same  # nothing changed: the same cell
    tuned = dnpl.load_source("t = 1; nwhile (getPose() < t, 0.1) { moving() }", str(PROGRAMS / "parking.dnp"))
    others = [key(runs=3), key(seed=4), key(slip=0.1), key(program=tuned), key(program=tuned.with_constants({"t": 2}))]
    edited = dnpl.load_source(prog.text + "\n", prog.name)
    others.append(key(program=edited))
    gbn.write_bytes(gbn.read_bytes() + b"\n")
    others.append(key())
    assert len({same, *others}) == 1 + len(others)


def test_without_a_seed_the_checkpoints_seed_is_used(small_grid, tmp_path):
    out = tmp_path / "r"
    with pytest.raises(dnpl.Interrupted):
        dnpl.report(1, 11, 1, programs=str(PROGRAMS), output=str(out), progress=stop_after(1))
    notes: list[str] = []
    done = dnpl.report(1, None, 1, programs=str(PROGRAMS), output=str(out), note=notes.append, progress=counting())
    assert done.meta["seed"] == 11 and done.meta["resumed"] == 1 and any("the seed of" in n for n in notes)


def test_a_damaged_checkpoint_is_said_and_replaced(small_grid, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "checkpoint.json").write_text("{not json")
    notes: list[str] = []
    done = dnpl.report(1, 1, 1, programs=str(PROGRAMS), output=str(out), note=notes.append)
    assert done.meta["resumed"] == 0 and notes[0].startswith(f"not resuming from {out / 'checkpoint.json'}: ")
    assert not (out / "checkpoint.json").exists()


def test_the_report_api_without_a_folder_returns_the_numbers(small_grid):
    r = dnpl.report(1, 2, 1, programs=str(PROGRAMS))
    assert (
        len(r.cells) == 4 and not r.interrupted and r.paths == [] and repr(r) == "Report(runs=1, seed=2, 4 of 4 cells)"
    )
    kept = dnpl.report(1, 2, 1, programs=str(PROGRAMS), progress=stop_after(1), on_interrupt="return")
    assert kept.interrupted and len(kept.cells) == 1 and kept.meta["cells"] == 4  # the first cell, one run


@pytest.mark.slow  # about 15 s: a real report command stopped midway (the API's interruption tests stay in the default suite)
def test_ctrl_c_to_dnpl_report_leaves_a_marked_partial_report(tmp_path):
    """A real SIGINT to the command: exit 130, the finished cells written and marked, the rerun told."""
    out = tmp_path / "r"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dnpl", "report", "--runs", "2", "--seed", "1", "--jobs", "2", "-o", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    checkpoint = out / "checkpoint.json"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (
        checkpoint.exists() and len(json.loads(checkpoint.read_text())["cells"]) >= 2
    ):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    done = len(json.loads(checkpoint.read_text())["cells"])
    assert f"INTERRUPTED** by SIGINT: {done} of " in (out / "report.md").read_text()
    assert "the same command run again resumes" in err and "Traceback" not in err


def test_the_command_says_it_resumes(small_grid, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "r"
    with pytest.raises(dnpl.Interrupted):
        dnpl.report(1, 5, 1, programs="programs", output=str(out), progress=stop_after(2))
    code, _out, err = dnpl_main(capsys, "report", "--runs", "1", "--seed", "5", "--jobs", "1", "-o", str(out))
    assert code == 0 and "resuming from" in err and "2 of 4 cells done" in err and "2 runs in" in err
