"""`dnpl report`: the grid the issues ask for, differences with paired Newcombe intervals (the unpaired ones kept),
Holm's correction, findings that follow made-up numbers, report.json's keys, the figure, -o checked before the grid,
and docs/robustness.md's table of the committed report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import dnpl_main

from dnpl.experiments.intervals import holm, newcombe_difference, newcombe_paired, wilson
from dnpl.experiments.report import findings as fd
from dnpl.experiments.report import grid as report
from dnpl.experiments.report.differences import add_differences, pair_table

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "docs" / "report" / "report.json"
ROBUSTNESS = ROOT / "docs" / "robustness.md"  # the committed report's table, findings and claim paragraphs


def made_up(
    rates: dict[str, dict[str, int]],
    n: int = 200,
    against: dict[str, str | tuple[str, ...]] | None = None,
    outcomes: dict[tuple[str, str], str] | None = None,
):
    """meta and cells for {perturbation: {controller: successes}} out of n runs each (the first controller is
    the reference; `against` names other bases for some; `outcomes` the runs' outcomes of some cells, "1" parked
    and "0" not, which pair them), as run_grid makes them."""
    controllers = list(next(iter(rates.values())))
    against = against or {}
    meta = {
        "runs": n,
        "reference": controllers[0],
        "controllers": [{"title": c, "against": against.get(c, controllers[0])} for c in controllers],
        "perturbations": [{"title": p, "seen": "?"} for p in rates],
    }
    cells = []
    for p, row in rates.items():
        for c, s in row.items():
            ci = wilson(s, n)
            cells.append(
                {"controller": c, "perturbation": p, "runs": n, "completed": n, "successes": s}
                | {"success_rate": s / n, "ci95": list(ci) if ci else None}
                | ({"outcomes": outcomes[(p, c)]} if outcomes and (p, c) in outcomes else {})
            )
    add_differences(cells, controllers[0], {c: a for c, a in against.items()})
    return meta, cells


# ---------------------------------------------------------------- the grid


def test_the_grid_is_the_issues():
    assert [c.title for c in report.CONTROLLERS] == [
        "DNP",
        "DNP (calibrated)",
        "DNP, crisp loops",
        "DNP without resampling",
        "classic (calibrated)",
        "classic at the means",
        "replan",
        "DNP, encoders only",
        "DNP + sonar",
        "DNP (calibrated) + sonar",
        "DNP, crisp loops + sonar",
        "classic + sonar",
        "replan + sonar",
        "DNP with state nodes",
        "DNP with state nodes + sonar",
    ]
    assert report.REFERENCE == "DNP"
    options = [p.options for p in report.CONDITIONS]
    assert options == [
        {},
        {"actuator_noise": 0.05},
        {"actuator_noise": 0.1},
        {"turn_skid": 0.2},
        {"slip": 0.2, "slip_patch": report.SLIP_PATCH},
        {"slip": 0.05},
        {"slip": 0.1},
        {"gyro_bias": 0.01},
        {"start_noise": 0.05},
        {"stop_error": 0.01},
        {"stop_error": 0.02},
        {"wheel_scale": 0.03},
        {"wheel_scale": -0.03},
        {"sonar_beam": 30.0},
        {"sonar_incidence": 30.0},
        {"slip": 0.1, "sonar_beam": 30.0},
        {"slip": 0.1, "sonar_incidence": 30.0},
    ]
    # 8 controllers × the 13 perturbations, 5 with the sonar under its 5 rows, 4 of them under the 4 mismatch rows;
    # the DNP with state nodes (13) and with state nodes + sonar (5)
    assert len(report.cells()) == 8 * 13 + 5 * 5 + 4 * 4 + 13 + 5
    sonar = [(c.title, p.title) for c, p in report.cells() if c.options.get("sonar")]
    seen_not = {p.title for p in report.CONDITIONS if p.seen.startswith("no:")}
    assert {p for _c, p in sonar} == {"nominal", *seen_not, *report.MISMATCH_ROWS}
    mismatch = {c for c, p in sonar if p in report.MISMATCH_ROWS}
    assert mismatch == {"DNP + sonar", "DNP (calibrated) + sonar", "classic + sonar", "replan + sonar"}
    assert all(c.options.get("sonar") for c, p in report.cells() if p.needs_sonar)  # never without the sonar
    by = {c.title: c for c in report.CONTROLLERS}
    assert by["DNP"].bases == () and by["DNP (calibrated)"].bases == ("DNP",)
    assert by["classic (calibrated)"].bases == ("DNP", "DNP (calibrated)")
    assert by["classic + sonar"].bases == ("DNP + sonar", "DNP (calibrated) + sonar")
    for c in report.CONTROLLERS:  # every program is shipped, and the GBN it names
        assert (ROOT / "programs" / c.program).is_file() and (ROOT / "programs" / c.gbn).is_file()


def test_a_controller_names_its_gbn_and_needs_no_copy_beside_its_program(tmp_path, monkeypatch):
    # a new controller in a folder where its program has no NAME.gbn.csv beside it: the grid runs it with its GBN
    for name in ("parking.dnp", "parking.gbn.csv"):
        (tmp_path / name).write_bytes((ROOT / "programs" / name).read_bytes())
    (tmp_path / "mine.dnp").write_bytes((ROOT / "programs" / "parking_noresample.dnp").read_bytes())
    mine = report.Controller("mine", "mine.dnp", "a new controller")
    monkeypatch.setattr(report, "CONTROLLERS", [report.CONTROLLERS[0], mine])
    monkeypatch.setattr(report, "CONDITIONS", report.CONDITIONS[:1])
    meta, cells = report.run_grid(1, 3, 1, str(tmp_path))
    assert not (tmp_path / "mine.gbn.csv").exists() and [c["completed"] for c in cells] == [1, 1]
    assert meta["controllers"][1]["gbn"] == "parking.gbn.csv" and "--gbn" in cells[1]["command"]


def test_a_controller_can_run_under_some_perturbations_only():
    # what a sonar row needs: one entry, under slip and start error only
    sonar = report.Controller("DNP + sonar", "parking.dnp", "with sonar", {}, only=("start error 0.05",))
    grid = report.cells([*report.CONTROLLERS, sonar])
    assert [p.title for c, p in grid if c is sonar] == ["start error 0.05"]
    meta, cells = made_up({"nominal": {"DNP": 190, "DNP + sonar": 180}, "start error 0.05": {"DNP": 100, "X": 1}})
    assert fd.table(meta, [c for c in cells if c["controller"] != "X"]).count("—") == 1  # a missing cell is a dash


# ---------------------------------------------------------------- differences and findings


def test_a_controller_compared_with_another_base():
    # classic + sonar is compared with the DNP + sonar, the DNP + sonar with the DNP: each sentence names its base
    meta, cells = made_up(
        {
            "nominal": {"DNP": 196, "DNP + sonar": 198, "classic + sonar": 197},
            "slip": {"DNP": 56, "DNP + sonar": 190, "classic + sonar": 150},
        },
        against={"classic + sonar": "DNP + sonar"},
    )
    by = {(c["controller"], c["perturbation"]): c for c in cells}
    assert by[("classic + sonar", "slip")]["difference"] == pytest.approx(-0.2)  # 150 − 190, not 150 − 56
    assert by[("DNP + sonar", "slip")]["difference"] == pytest.approx(0.67)
    text = "\n".join(fd.findings(meta, cells))
    assert "DNP + sonar parks more often than the DNP under 1 of the 2 perturbations (slip)" in text
    assert (
        "classic + sonar parks more often than the DNP + sonar under none of the 2 perturbations, less often under 1"
        in text
    )
    assert "Per perturbation (differences from the DNP + sonar in percentage points" in text
    assert fd.difference_table(meta, cells, "DNP + sonar").splitlines()[0] == "| perturbation | classic + sonar |"
    assert fd.difference_table(meta, cells).splitlines()[0] == "| perturbation | DNP + sonar |"


def test_differences_are_newcombe_intervals_against_the_dnp():
    _meta, cells = made_up({"nominal": {"DNP": 190, "classic": 170, "replan": 190}})
    by = {c["controller"]: c for c in cells}
    assert "difference" not in by["DNP"]
    assert by["classic"]["difference"] == pytest.approx(-0.1)
    assert by["classic"]["difference_ci95"] == pytest.approx(list(newcombe_difference(170, 200, 190, 200)))
    assert by["replan"]["difference"] == 0.0 and fd.verdict(by["replan"]) == "no difference"
    assert fd.verdict(by["classic"]) == "less often"


def test_findings_follow_the_numbers_dnp_better():
    meta, cells = made_up(
        {"nominal": {"DNP": 196, "classic": 170, "replan": 160}, "slip": {"DNP": 150, "classic": 100, "replan": 90}}
    )
    text = "\n".join(fd.findings(meta, cells))
    assert "The DNP parks more often than every other controller under nominal and slip." in text
    assert (
        "classic parks more often than the DNP under none of the 2 perturbations, less often under all of them" in text
    )
    assert "- slip: DNP 75.0 %; less often: classic (-25.0 [" in text
    assert "no difference" not in text.replace("no differently", "")


def test_findings_follow_the_numbers_dnp_worse():
    meta, cells = made_up({"nominal": {"DNP": 150, "classic": 190}, "slip": {"DNP": 100, "classic": 160}})
    text = "\n".join(fd.findings(meta, cells))
    assert "Under no perturbation does the DNP park more often than every other controller." in text
    assert "Under no perturbation does it park more often than any of them." in text
    assert "classic parks more often than the DNP under all 2 perturbations, less often under none" in text
    rates = {"nominal": {"DNP": 150, "classic": 190, "replan": 120}, "slip": {"DNP": 100, "classic": 160, "replan": 60}}
    text = "\n".join(fd.findings(*made_up(rates)))
    assert "The most controllers it parks more often than under one perturbation is 1 (under nominal and slip)." in text
    assert "- nominal: DNP 75.0 %; more often: classic (+20.0 [" in text


def test_findings_follow_the_numbers_no_difference():
    meta, cells = made_up({"nominal": {"DNP": 190, "classic": 188}, "slip": {"DNP": 120, "classic": 125}})
    text = "\n".join(fd.findings(meta, cells))
    assert "classic parks more often than the DNP under none of the 2 perturbations, less often under none, " in text
    assert "and no differently (the interval holds 0) under all of them." in text
    assert "- slip: DNP 60.0 %; no difference: classic." in text
    assert "Under no perturbation does the DNP park more often than every other controller." in text


def test_findings_follow_the_numbers_mixed():
    rates = {
        "nominal": {"DNP": 190, "classic": 189, "replan": 191},
        "noise": {"DNP": 180, "classic": 150, "replan": 199},  # DNP above classic, below replan
        "slip": {"DNP": 100, "classic": 60, "replan": 50},  # DNP above both
        "skid": {"DNP": 100, "classic": 160, "replan": 102},  # classic above the DNP
    }
    meta, cells = made_up(rates)
    text = "\n".join(fd.findings(meta, cells))
    assert "The DNP parks more often than every other controller under slip." in text
    assert "Elsewhere, the most controllers it parks more often than under one perturbation is 1 (under noise)." in text
    assert (
        "classic parks more often than the DNP under 1 of the 4 perturbations (skid), less often under 2 (noise and "
        "slip), and no differently (the interval holds 0) under the other 1." in text
    )
    assert (
        "replan parks more often than the DNP under 1 of the 4 perturbations (noise), less often under 1 (slip), "
        "and no differently (the interval holds 0) under the other 2." in text
    )
    assert "- noise: DNP 90.0 %; more often: replan (+9.5 [" in text and "less often: classic (-15.0 [" in text
    # change the numbers and the sentences change with them
    rates["skid"]["classic"] = 101
    text2 = "\n".join(fd.findings(*made_up(rates)))
    assert "classic parks more often than the DNP under none of the 4 perturbations" in text2


def runs(parked_both: int, this_only: int, base_only: int, neither: int) -> tuple[str, str]:
    """Outcome strings of two cells with this table of pairs (run i of one against run i of the other)."""
    this = "1" * parked_both + "1" * this_only + "0" * base_only + "0" * neither
    base = "1" * parked_both + "0" * this_only + "1" * base_only + "0" * neither
    return this, base


def test_cells_that_share_their_seeds_get_the_paired_interval_and_keep_the_unpaired_one():
    # 200 runs: the classic parks 134, the DNP 116; 110 runs both, 24 only the classic, 6 only the DNP
    this, base = runs(110, 24, 6, 60)
    meta, cells = made_up(
        {"start error": {"DNP": 116, "classic": 134}},
        outcomes={("start error", "DNP"): base, ("start error", "classic"): this},
    )
    cell = next(c for c in cells if c["controller"] == "classic")
    entry = cell["differences"]["DNP"]
    assert entry["pairs"] == {"both": 110, "only_this": 24, "only_base": 6, "neither": 60}
    assert cell["difference_ci95"] == entry["ci95"] == pytest.approx(list(newcombe_paired(110, 24, 6, 60)))
    assert cell["difference_ci95_unpaired"] == pytest.approx(list(newcombe_difference(134, 200, 116, 200)))
    assert cell["difference"] == pytest.approx(0.09)
    # the unpaired interval holds 0, the paired one does not: the verdict is the paired one's, and it says so
    assert cell["difference_ci95_unpaired"][0] < 0 < cell["difference_ci95"][0]
    assert fd.verdict(cell) == "more often"
    text = "\n".join(fd.multiplicity_sentences(meta, cells))
    assert "Pairing the runs changes 1 verdict from the unpaired intervals': classic vs DNP under start error:" in text
    assert "The report makes 1 comparisons (paired intervals); 1 of their 95 % intervals exclude 0." in text


def test_pair_table_pairs_run_i_with_run_i_and_skips_runs_that_did_not_run():
    assert pair_table("110-0", "1010-") == (1, 1, 1, 0)  # run 4: "-" in this cell; run 5: "-" in the base
    assert pair_table(*runs(3, 2, 1, 4)) == (3, 2, 1, 4)


def test_holm_over_all_the_reports_comparisons_keeps_the_strong_verdicts_only():
    # three controllers against the DNP under two perturbations: six comparisons; two borderline, one strong
    rates = {
        "nominal": {"DNP": 180, "a": 189, "b": 180, "c": 181},
        "slip": {"DNP": 100, "a": 160, "b": 101, "c": 99},
    }
    out = {}
    out[("nominal", "DNP")], out[("nominal", "a")] = runs(178, 11, 2, 9)[::-1]  # DNP 180, a 189: 11 against 2
    out[("slip", "a")], out[("slip", "DNP")] = runs(100, 60, 0, 40)  # a 160, DNP 100: 60 v 0
    meta, cells = made_up(rates, outcomes=out)
    entries = [e for c in cells for e in (c.get("differences") or {}).values()]
    assert len(entries) == 6
    p = [e["p_value"] for e in entries]
    assert [e["holm"] for e in entries] == holm(p)
    by = {(c["perturbation"], c["controller"]): c for c in cells}
    strong, border = by[("slip", "a")]["differences"]["DNP"], by[("nominal", "a")]["differences"]["DNP"]
    assert strong["holm"] and strong["p_value"] < 1e-10
    assert fd.verdict(by[("nominal", "a")]) == "more often" and 0.05 / 5 < border["p_value"] < 0.05
    assert not border["holm"]  # 2nd smallest of 6: compared with 0.05/5
    text = "\n".join(fd.multiplicity_sentences(meta, cells))
    assert (
        "The report makes 6 comparisons (2 paired intervals, 4 unpaired); 2 of their 95 % intervals exclude 0." in text
    )
    assert "With Holm's correction for all 6 (family-wise 5 %), 1 of these verdicts stand and 1 do not: " in text
    assert "a vs DNP under nominal (+4.5 [" in text
    table = fd.difference_table(meta, cells)
    assert f"**{fd.difference_text(by[('nominal', 'a')])}** |" in table  # bold, no *: it does not survive
    assert f"**{fd.difference_text(by[('slip', 'a')])}**\\*" in table


def test_a_controller_is_compared_with_each_of_its_bases():
    meta, cells = made_up(
        {
            "nominal": {"DNP": 196, "DNP (calibrated)": 199, "classic": 200},
            "slip": {"DNP": 100, "DNP (calibrated)": 160, "classic": 160},
        },
        against={"DNP (calibrated)": "DNP", "classic": ("DNP", "DNP (calibrated)")},
    )
    by = {(c["perturbation"], c["controller"]): c for c in cells}
    assert set(by[("slip", "classic")]["differences"]) == {"DNP", "DNP (calibrated)"}
    assert by[("slip", "classic")]["difference"] == pytest.approx(0.3)  # the main base: the DNP
    assert fd.verdict(by[("slip", "classic")], "DNP (calibrated)") == "no difference"
    text = "\n".join(fd.findings(meta, cells))
    assert "classic parks more often than the DNP under 1 of the 2 perturbations (slip)" in text
    assert "classic parks more often than the DNP (calibrated) under none of the 2 perturbations" in text
    assert "Per perturbation (differences from the DNP (calibrated) in percentage points" in text
    assert fd.difference_table(meta, cells, "DNP (calibrated)").splitlines()[0] == "| perturbation | classic |"


def test_an_interval_touching_zero_is_no_difference():
    cell = {"difference": 0.05, "difference_ci95": [0.0, 0.1]}
    assert fd.verdict(cell) == "no difference"
    assert fd.verdict({"difference": None, "difference_ci95": None}) is None


# ---------------------------------------------------------------- the command


SMALL = dict(
    controllers=[
        report.Controller("DNP", "parking.dnp", "the DNP"),
        report.Controller("classic (calibrated)", "parking_classic.dnp", "crisp"),
        report.Controller("DNP, encoders only", "parking.dnp", "dead reckoning", {"fusion": False}, only=("nominal",)),
    ],
    perturbations=[
        report.Condition("nominal", {}, "—"),
        report.Condition("stop error 0.02 m", {"stop_error": 0.02}, "yes"),
    ],
)


def small_grid(monkeypatch):
    monkeypatch.setattr(report, "CONTROLLERS", SMALL["controllers"])
    monkeypatch.setattr(report, "CONDITIONS", SMALL["perturbations"])


def test_report_writes_tables_json_and_figure(capsys, tmp_path, monkeypatch):
    small_grid(monkeypatch)
    monkeypatch.chdir(ROOT)
    out = tmp_path / "new" / "report"
    code, _, err = dnpl_main(capsys, "report", "--runs", "3", "--seed", "4", "--jobs", "2", "-o", str(out))
    assert code == 0, err
    md = (out / "report.md").read_text(encoding="utf-8")
    doc = json.loads((out / "report.json").read_text())
    cells = doc["cells"]
    assert len(cells) == 5  # encoders only runs under nominal only
    assert "learning" not in doc  # no case of "Learning from its own runs" has its condition in this grid
    keys = {"controller", "perturbation", "runs", "successes", "success_rate", "ci95", "collisions"}
    for c in cells:
        assert keys <= set(c) and c["runs"] == 3
        assert ("difference" in c and "difference_ci95" in c) == (c["controller"] != "DNP")
    for c in cells:
        if c["controller"] != "DNP":
            base = next(b for b in cells if b["controller"] == "DNP" and b["perturbation"] == c["perturbation"])
            assert c["difference"] == pytest.approx(c["success_rate"] - base["success_rate"])
    assert "| stop error 0.02 m | yes | " in md and "## Findings (computed from the numbers above)" in md
    gbn = "--gbn programs/parking.gbn.csv"  # every controller names its GBN
    assert f"`dnpl sweep programs/parking_classic.dnp --runs 3 --seed 4 {gbn} --stop-error 0.02`" in md
    assert f"`dnpl sweep programs/parking.dnp --runs 3 --seed 4 {gbn} --no-fusion`" in md
    assert "- **classic (calibrated)**: `programs/parking_classic.dnp` with the GBN `programs/parking.gbn.csv` —" in md
    for line in fd.findings(doc["meta"], cells):
        assert line in md
    import matplotlib.image as mpimg

    img = mpimg.imread(out / "differences.png")
    colours = np.unique((img[:, :, :3] * 255).round().astype(int).reshape(-1, 3), axis=0)
    assert img.shape[0] > 150 and img.shape[1] > 300 and len(colours) > 20  # a chart, not a blank canvas
    # a cell of the report is the sweep its command names
    cell = next(c for c in cells if c["controller"] == "classic (calibrated)" and c["perturbation"] != "nominal")
    code, sweep_out, _ = dnpl_main(capsys, *cell["command"].split()[1:], "--jobs", "1", "--json")
    assert code == 0 and json.loads(sweep_out)["successes"] == cell["successes"]


def test_report_without_programs_is_a_clear_error(capsys, tmp_path):
    code, _, err = dnpl_main(
        capsys, "report", "--runs", "1", "--programs", str(tmp_path / "nope"), "-o", str(tmp_path / "r")
    )
    assert code == 5 and "--programs DIR" in err and not (tmp_path / "r").exists()


def programs_copy(folder: Path) -> Path:
    """A copy of the shipped programs and GBNs in `folder` (created), for `--programs DIR`."""
    folder.mkdir()
    for path in (ROOT / "programs").glob("*.*"):
        (folder / path.name).write_bytes(path.read_bytes())
    return folder


@pytest.mark.parametrize("broken", ["no rover", "missing"])
def test_a_bad_program_of_the_programs_folder_is_named(capsys, tmp_path, monkeypatch, broken):
    folder = programs_copy(tmp_path / "mine")
    monkeypatch.setattr("dnpl.experiments.sweep.sweep_cells", lambda *a, **k: pytest.fail("the grid ran"))
    if broken == "no rover":
        (folder / "parking_crisp.dnp").write_text("x = 1;\nprint(x)\n")
    else:
        (folder / "parking_crisp.dnp").unlink()
    argv = ["report", "--runs", "1", "--programs", str(folder), "-o", str(tmp_path / "r"), "--learning-rounds", "0"]
    code, _, err = dnpl_main(capsys, *argv)
    path = folder / "parking_crisp.dnp"
    if broken == "no rover":
        assert code == 3 and err.startswith(f"error: {path}: the program calls no rover builtin; the report's "), err
    else:
        assert code == 5 and err.startswith(f"error: no {path}: the program of the controller 'DNP, crisp loops' ")
    assert "--gbn" not in err and not (tmp_path / "r").exists()


def test_the_report_names_the_programs_folder_it_was_given(capsys, tmp_path, monkeypatch):
    small_grid(monkeypatch)
    monkeypatch.chdir(tmp_path)
    programs_copy(tmp_path / "my progs")
    code, _, err = dnpl_main(capsys, "report", "--runs", "2", "--seed", "4", "--programs", "my progs", "-o", "r")
    assert code == 0, err
    md = (tmp_path / "r" / "report.md").read_text(encoding="utf-8")
    assert "Generated by `dnpl report --runs 2 --seed 4 --programs 'my progs' -o DIR` on " in md
    assert "- **classic (calibrated)**: `my progs/parking_classic.dnp` with the GBN `my progs/parking.gbn.csv` —" in md
    assert "`dnpl sweep 'my progs/parking.dnp' --runs 2 --seed 4 --gbn 'my progs/parking.gbn.csv' --no-fusion`" in md
    assert "programs/" not in md.replace("my progs/", "")
    assert json.loads((tmp_path / "r" / "report.json").read_text())["meta"]["programs"] == "my progs"


@pytest.mark.parametrize("case", ["file", "below a file", "unwritable"])
def test_a_bad_output_folder_fails_before_the_grid(capsys, tmp_path, monkeypatch, case):
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(report, "run_grid", lambda *a, **k: pytest.fail("the grid ran"))
    (tmp_path / "f").write_text("x")
    target = {"file": tmp_path / "f", "below a file": tmp_path / "f" / "r", "unwritable": tmp_path / "ro" / "r"}[case]
    if case == "unwritable":  # root may write anywhere: the check is os.access, so ask it as a user would be told
        (tmp_path / "ro").mkdir()
        real = report.os.access
        monkeypatch.setattr(report.os, "access", lambda p, m: False if str(p).endswith("ro") else real(p, m))
    code, _, err = dnpl_main(capsys, "report", "--runs", "1", "-o", str(target))
    message = {"file": "it is a file, not a folder", "below a file": "is a file", "unwritable": "is not writable"}
    assert code == 5 and message[case] in err, err
    assert not (tmp_path / "ro" / "r").exists()


# ---------------------------------------------------------------- the committed report and docs/robustness.md


def test_the_committed_report_has_the_grid_and_200_runs_per_cell():
    # The committed report is regenerated once per release (docs/development.md), so a controller added to the grid
    # since may be missing from it (it is then the grid's controllers in order, some left out), never wrong: every
    # controller it holds has the grid's cells, each of 200 runs or more.
    doc = json.loads(COMMITTED.read_text())
    cells = doc["cells"]
    committed = [c["title"] for c in doc["meta"]["controllers"]]
    assert committed == [c.title for c in report.CONTROLLERS if c.title in committed] and "DNP" in committed
    assert [p["title"] for p in doc["meta"]["perturbations"]] == [p.title for p in report.CONDITIONS]
    grid = [(c.title, p.title) for c, p in report.cells() if c.title in committed]
    assert [(c["controller"], c["perturbation"]) for c in cells] == grid
    assert all(c["runs"] >= 200 and c["completed"] == c["runs"] for c in cells)
    for c in cells:
        assert c["ci95"] == pytest.approx(list(wilson(c["successes"], c["completed"])))


def test_the_committed_reports_differences_are_paired_run_for_run_and_corrected_for_multiplicity():
    # recomputed from the runs' outcomes the report keeps: the table of pairs, both intervals, the p-values, Holm
    from dnpl.experiments.intervals import interval_p_value

    doc = json.loads(COMMITTED.read_text())
    grid = {(c["controller"], c["perturbation"]): c for c in doc["cells"]}
    entries = []
    for c in doc["cells"]:
        assert len(c["outcomes"]) == c["runs"] and c["outcomes"].count("1") == c["successes"]
        for base, e in (c.get("differences") or {}).items():
            b = grid[(base, c["perturbation"])]
            table = pair_table(c["outcomes"], b["outcomes"])
            assert e["pairs"] == dict(zip(("both", "only_this", "only_base", "neither"), table))
            assert e["ci95"] == pytest.approx(list(newcombe_paired(*table)), rel=1e-12)
            unpaired = newcombe_difference(c["successes"], c["completed"], b["successes"], b["completed"])
            assert e["ci95_unpaired"] == pytest.approx(list(unpaired), rel=1e-12)
            assert e["p_value"] == pytest.approx(interval_p_value(lambda z, t=table: newcombe_paired(*t, z=z)))
            entries.append(e)
    bases = {c.title: c.bases for c in report.CONTROLLERS}
    expected = sum(len([b for b in bases[c["controller"]] if (b, c["perturbation"]) in grid]) for c in doc["cells"])
    assert len(entries) == expected > 200  # every controller against each of its bases, wherever both ran
    assert [e["holm"] for e in entries] == holm([e["p_value"] for e in entries])


def test_the_robustness_page_table_is_the_committed_reports():
    doc = json.loads(COMMITTED.read_text())
    page = ROBUSTNESS.read_text(encoding="utf-8")
    table = page.split("<!-- report-table:start -->\n")[1].split("<!-- report-table:end -->")[0]
    assert table == fd.robustness_table(doc["meta"], doc["cells"])
    found = page.split("<!-- report-findings:start -->\n")[1].split("<!-- report-findings:end -->")[0]
    assert found == fd.robustness_findings(doc["meta"], doc["cells"])


def quoted_numbers(text: str, doc) -> tuple[set[str], set[str], int, int]:
    """(the rates "97.0 %" `text` quotes that are no cell's of `doc`, the differences "+7.0 [+2.4, +12.1]" that are
    no cell's — paired or unpaired, from any base —, how many rates it quotes, how many differences)."""
    import re

    rates = {f"{100 * c[k]:.1f}" for c in doc["cells"] for k in ("success_rate", "collision_rate")}
    differences = {
        fd.difference_text(c, base, ci)
        for c in doc["cells"]
        for base in c.get("differences") or {}
        for ci in ("ci95", "ci95_unpaired")
    }
    quoted_rates = re.findall(r"(\d+\.\d) %", text)  # every quote counts, also two cells' equal rates
    quoted_differences = re.findall(r"[+-]\d+\.\d \[[+-]\d+\.\d, [+-]\d+\.\d\]", text)
    return (
        set(quoted_rates) - rates,
        set(quoted_differences) - differences,
        len(quoted_rates),
        len(quoted_differences),
    )


def test_the_robustness_page_statement_quotes_only_committed_numbers():
    # every rate ("97.0 %") and every difference ("+7.0 [+2.4, +12.1]") the statement quotes is a cell's
    doc = json.loads(COMMITTED.read_text())
    page = ROBUSTNESS.read_text(encoding="utf-8")
    claim = page.split("<!-- report-claim:start -->\n")[1].split("<!-- report-claim:end -->")[0]
    bad_rates, bad_differences, n_rates, n_differences = quoted_numbers(claim, doc)
    assert n_rates >= 10 and n_differences >= 10
    assert not bad_rates and not bad_differences, (bad_rates, bad_differences)


def test_the_readmes_summary_of_the_report_quotes_only_committed_numbers():
    doc = json.loads(COMMITTED.read_text())
    readme = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    rows = [line for line in readme if line.startswith(("| nominal: parking.dnp", "| the paper's claim"))]
    assert len(rows) == 2
    bad_rates, bad_differences, n_rates, _n = quoted_numbers("\n".join(rows), doc)
    assert n_rates >= 4 and not bad_rates and not bad_differences, (bad_rates, bad_differences)
