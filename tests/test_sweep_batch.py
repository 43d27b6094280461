"""`--batch K`: a sweep's rows, summary and replays do not depend on K, the jobs or the executor; a worker that dies
holding a batch loses only the run that kills it; K is checked like every option."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_helpers import dnpl_main

from dnpl.experiments.sweep.records import run_seed

ROOT = Path(__file__).resolve().parent.parent
PARKING = str(ROOT / "programs" / "parking.dnp")
PERTURBED = ["--actuator-noise", "0.1", "--stop-error", "0.02"]


def sweep(capsys, tmp_path, name, *argv):
    out = tmp_path / f"{name}.csv"
    code, text, err = dnpl_main(capsys, "sweep", *argv, "--json", "--out", str(out))
    summary = json.loads(text)
    for key in ("wall_time_s", "jobs"):
        summary.pop(key)
    return code, summary, out.read_bytes(), err


def test_rows_and_summary_do_not_depend_on_the_batch_or_the_jobs(capsys, tmp_path):
    common = [PARKING, "--runs", "10", "--seed", "4", *PERTURBED]
    code, one, rows, err = sweep(capsys, tmp_path, "one", *common, "--batch", "1", "--jobs", "1")
    assert code == 0, err
    for name, argv in (("k3j2", ["--batch", "3", "--jobs", "2"]), ("k64", ["--batch", "64", "--jobs", "1"])):
        code, summary, got, err = sweep(capsys, tmp_path, name, *common, *argv)
        assert code == 0, err
        assert got == rows, name  # byte for byte, in run order
        assert summary == one, name
    assert "--batch" not in one["command"]  # the results do not depend on it: the reproducing command omits it


def test_the_sonar_sweep_too(capsys, tmp_path):
    common = [PARKING, "--runs", "4", "--seed", "5", "--sonar", "--jobs", "1"]
    _, one, rows, _ = sweep(capsys, tmp_path, "one", *common, "--batch", "1")
    _, batched, got, _ = sweep(capsys, tmp_path, "four", *common, "--batch", "4")
    assert got == rows and batched == one


def test_a_worker_killed_holding_a_batch_loses_only_the_run_that_killed_it(capsys, tmp_path, monkeypatch):
    common = [PARKING, "--runs", "8", "--seed", "6", "--jobs", "2", "--batch", "4"]
    _, _, clean_rows, _ = sweep(capsys, tmp_path, "clean", *common)
    monkeypatch.setenv("DNPL_SWEEP_CRASH_SEED_INDEX", "2")
    code, crashed, rows, err = sweep(capsys, tmp_path, "crashed", *common)
    assert code == 4 and "1 of 8 runs failed to run" in err
    assert [(e["index"], e["seed"]) for e in crashed["errors"]] == [(2, run_seed(6, 2))]
    assert "SIGKILL" in crashed["errors"][0]["message"]
    lines, clean_lines = rows.decode().splitlines(), clean_rows.decode().splitlines()
    assert len(lines) == len(clean_lines) == 9
    assert [line for k, line in enumerate(lines) if k != 3] == [line for k, line in enumerate(clean_lines) if k != 3]


def test_a_program_without_the_rover_runs_one_at_a_time_with_any_batch(capsys, tmp_path):
    common = ["-c", "nif (0 < 1, 3.14159265) y = 1; else y = 0; print(y)", "--runs", "30", "--seed", "2"]
    _, one, rows, _ = sweep(capsys, tmp_path, "one", *common, "--batch", "1")
    _, many, got, _ = sweep(capsys, tmp_path, "many", *common, "--batch", "16")
    assert got == rows and many == one


@pytest.mark.parametrize("value", ["0", "-3", "1.5", "x", "4097"])
def test_a_bad_batch_is_a_usage_error(capsys, value):
    for command in (["sweep", PARKING, "--runs", "2"], ["report", "--runs", "2", "-o", "x"]):
        code, out, err = dnpl_main(capsys, *command, "--batch", value)
        assert code == 2 and out == "" and "--batch" in err and "Traceback" not in err


def test_optimize_refuses_a_batch_for_a_program_without_the_rover(capsys):
    code, _out, err = dnpl_main(
        capsys, "optimize", "-c", "t = 0.5; nif (t > 0.3, 0.1) y = 1; else y = 0;", "--param", "t=0:1",
        "--maximize", "y", "--batch", "8",
    )  # fmt: skip
    assert code == 2 and "--batch" in err


def test_calibrate_with_a_batch_is_calibrate_without(tmp_path):
    from dnpl.engine.run import load
    from dnpl.experiments.calibrate import calibrate

    program = load(ROOT / "programs" / "parking_classic.dnp")
    mu = [0.65, 1.0, 0.3, 0.17, 0.33, 0.8, 0.15]
    got = [calibrate(program, mu, runs=4, rounds=1, seed=3, jobs=1, batch=k) for k in (1, 4)]
    assert got[0] == got[1]


@pytest.mark.cluster
def test_a_local_cluster_with_a_batch_writes_the_pools_rows(capsys, tmp_path):
    common = [PARKING, "--runs", "8", "--seed", "7", *PERTURBED, "--jobs", "2"]
    _, pool, rows, _ = sweep(capsys, tmp_path, "pool", *common, "--batch", "1")
    code, dask, got, err = sweep(capsys, tmp_path, "dask", *common, "--batch", "4", "--scheduler", "local")
    assert code == 0 and err == "", err
    assert got == rows
    assert {**dask, "scheduler": None} == pool


def test_a_report_with_a_batch_on_two_jobs_is_the_report_of_batch_1(capsys, tmp_path, monkeypatch):
    from dnpl.experiments.report import grid as report

    monkeypatch.setattr(
        report,
        "CONTROLLERS",
        [
            report.Controller("DNP", "parking.dnp", "the DNP"),
            report.Controller("classic (calibrated)", "parking_classic.dnp", "crisp", only=("nominal",)),
        ],
    )
    monkeypatch.setattr(
        report,
        "CONDITIONS",
        [report.Condition("nominal", {}, "—"), report.Condition("stop error 0.02 m", {"stop_error": 0.02}, "yes")],
    )
    monkeypatch.chdir(ROOT)
    written = {}
    for k in ("1", "3"):
        out = tmp_path / f"k{k}"
        code, _, err = dnpl_main(
            capsys, "report", "--runs", "3", "--seed", "8", "--jobs", "2", "--batch", k, "-o", str(out)
        )
        assert code == 0, err
        doc = json.loads((out / "report.json").read_text())
        meta = doc.pop("meta")
        assert meta["batch"] == int(k)
        md = (out / "report.md").read_text(encoding="utf-8").splitlines()
        # every byte but the provenance line (its date, wall time and batch differ from one report to the next)
        written[k] = (
            doc,
            [line for line in md if not line.startswith("Generated by")],
            (out / "differences.png").read_bytes(),
        )
    assert written["3"] == written["1"]


@pytest.mark.slow  # about 7 s: report cells of four sonar worlds
def test_cells_of_different_sonar_worlds_share_a_worker_in_batches():
    # The report's sonar worlds in one worker's lockstep: a specular world (an incidence limit) and the plain one
    # need benches of their own (they once shared one, and every run of the specular cells failed to run).
    from dnpl.engine.options import RunOptions
    from dnpl.engine.run import load
    from dnpl.experiments.sweep import prepare, sweep_cells

    program = load(str(ROOT / "programs" / "parking.dnp"))
    worlds = [{}, {"sonar_incidence": 30.0}, {"sonar_beam": 30.0}]
    jobs = [prepare(program, RunOptions.from_keywords(sonar=True, **w))[0] for w in worlds]
    _workers, batched, _stopped = sweep_cells(jobs, 3, 5, 1, None, batch=9)
    _workers, alone, _stopped = sweep_cells(jobs, 3, 5, 1, None, batch=1)
    assert all(st is not None and st["errors"] == 0 for st in batched), batched
    assert batched == alone
