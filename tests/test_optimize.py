"""`dnpl optimize`: optima against independently computed ones, bounds, the crisp staircase, errors, -o, determinism."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from cli_helpers import dnpl_main
from scipy.optimize import minimize_scalar
from scipy.stats import norm

import dnpl
import dnpl.cli.main
from dnpl.engine.constants import number_text as literal
from dnpl.errors import DnplRuntimeError, StaticError
from dnpl.experiments.optimize import fresh_seed_for, search_constants
from dnpl.experiments.optimize.inputs import ParamRange, check_objective, parse_objective
from dnpl.experiments.sweep.records import run_seed
from dnpl.lang.builtins import core_registry

ROOT = Path(__file__).resolve().parent.parent
CLASSIC_T = str(ROOT / "docs" / "optimize" / "parking_classic_t.dnp")
GBN = str(ROOT / "programs" / "parking.gbn.csv")


def solve(code: str, *params: str, maximize: str | None = None, minimize: str | None = None, **kw):
    prog = dnpl.load_source(code)
    specs = [ParamRange().parse(p) for p in params]
    expression = maximize if maximize is not None else minimize
    assert expression is not None
    return search_constants(prog, specs, expression, maximize=maximize is not None, **kw)


def strict_json(text: str) -> dict:
    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


# --- optima the test computes another way ----------------------------------------------------------------


def test_quadratic_of_a_constant():
    # y = a² − 3a + 1 is smallest at a = 3/2 (dy/da = 2a − 3 = 0), y = −5/4; no guard: the analysis is one path.
    r = solve("a = 0; y = a * a - 3 * a + 1;", "a=-10:10", minimize="y")
    assert r.params["a"] == pytest.approx(1.5, abs=1e-7)
    assert r.objective == pytest.approx(-1.25, abs=1e-12)
    assert r.search.start.values == (0.0,) and r.search.start.objective == 1.0
    assert r.unaccounted == 0.0


def test_nif_success_probability_times_reward():
    # E[r] = t·P(t < a) = t·Φ((a − t)/σ) (§3: diff = a − t − ε for `<`, p = Φ(diff/σ)), σ² = 0.5.
    code = "t = 0.5; a = 2; nif (t < a, 0.5) r = t; else r = 0;"
    r = solve(code, "t=0:4", maximize="r")
    sigma = math.sqrt(0.5)
    expected = minimize_scalar(
        lambda t: -t * norm.cdf((2 - t) / sigma), bounds=(0, 4), method="bounded", options={"xatol": 1e-12}
    )
    assert r.params["t"] == pytest.approx(expected.x, abs=1e-6)
    assert r.objective == pytest.approx(-expected.fun, rel=1e-12)
    # first-order condition Φ(z) = t·φ(z)/σ at z = (a − t)/σ
    z = (2 - r.params["t"]) / sigma
    assert norm.cdf(z) == pytest.approx(r.params["t"] * norm.pdf(z) / sigma, abs=1e-6)


def exit_law_objective(t: float, sigma2: float, goal: float, kmax: int = 60) -> float:
    """E[−(x − goal)²] for `x = 0; nwhile (x < t, σ²) { x = x + 1 }`, from the loop's exit law by hand:
    P(x = k) = Π_{j<k} Φ((t − j)/σ) · Φ(−(t − k)/σ)."""
    sigma = math.sqrt(sigma2)
    stay, total = 1.0, 0.0
    for k in range(kmax):
        total += stay * norm.cdf(-(t - k) / sigma) * -((k - goal) ** 2)
        stay *= norm.cdf((t - k) / sigma)
    return total


def test_smooth_loop_converges_to_the_exit_law_optimum():
    code = "t = 1.5; x = 0; nwhile (x < t, 0.25) { x = x + 1 }"
    r = solve(code, "t=0:6", maximize="0 - (x - 3.3) * (x - 3.3)")
    expected = minimize_scalar(
        lambda t: -exit_law_objective(t, 0.25, 3.3), bounds=(0, 6), method="bounded", options={"xatol": 1e-10}
    )
    assert r.params["t"] == pytest.approx(expected.x, abs=1e-5)
    assert r.objective == pytest.approx(-expected.fun, abs=1e-10)
    assert r.search.path[0].gradient[0] > 0.1  # the start is on a slope
    assert "CONVERGENCE" in r.search.message


def test_crisp_staircase_stalls_at_its_start():
    # The same loop with `while`: x = ⌈t⌉, a staircase; at t = 1.5 the difference quotient is exactly 0.
    code = "t = 1.5; x = 0; while (x < t) { x = x + 1 }"
    r = solve(code, "t=0:6", maximize="0 - (x - 3.3) * (x - 3.3)")
    assert r.evaluations == 1
    assert r.search.path[0].gradient == (0.0,)
    assert r.params == {"t": 1.5}
    assert r.objective == pytest.approx(-((2 - 3.3) ** 2))
    assert "PROJECTED GRADIENT" in r.search.message


# --- bounds ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "box, sense, landing",
    [("a=2:3", "minimize", 2.0), ("a=-4:-1", "minimize", -1.0), ("a=-1:0.5", "maximize", -1.0)],
)
def test_an_optimum_outside_the_box_lands_on_the_bound(box, sense, landing):
    # y = (a − 1.5)² + 1: its minimum a = 1.5 lies outside [2, 3] and [−4, −1]; its maximum on [−1, .5] is at −1.
    lo, hi = (float(v) for v in box[2:].split(":"))
    start = (lo + hi) / 2
    code = f"a = {start}; y = (a - 1.5) * (a - 1.5) + 1;"
    r = solve(code, box, **{sense: "y"})
    assert r.params["a"] == landing
    for e in r.search.path:
        assert lo <= e.values[0] <= hi


def test_fixed_parameter_and_a_local_optimum_on_the_bound():
    # LO = HI fixes a parameter (its gradient is 0). (a − b)² on b ∈ [0, 5] grows from b = 0 only inwards…
    # downwards: b = 0 is a local maximum on the bound, where a local search stays (the global one is b = 5).
    r = solve("a = 2; b = 0; y = (a - b) * (a - b);", "a=2:2", "b=0:5", maximize="y")
    assert r.params == {"a": 2.0, "b": 0.0}
    assert r.search.path[0].gradient[0] == 0.0
    assert r.search.path[0].gradient[1] == pytest.approx(-4.0, rel=1e-8)  # ∂/∂b (a − b)² at b = 0, one-sided
    # from b = 3 it climbs to the other bound
    r = solve("a = 2; b = 3; y = (a - b) * (a - b);", "a=2:2", "b=0:5", maximize="y")
    assert r.params["a"] == 2.0 and r.params["b"] == pytest.approx(5.0, abs=1e-9)
    assert r.objective == pytest.approx(9.0, abs=1e-8)


def test_two_parameters_exact():
    # E[y] for y = −(u − 1)² − (v + 2)² is largest at (1, −2)
    r = solve("u = 0; v = 0; y = 0 - (u - 1) * (u - 1) - (v + 2) * (v + 2);", "u=-5:5", "v=-5:5", maximize="y")
    assert r.params["u"] == pytest.approx(1.0, abs=1e-7)
    assert r.params["v"] == pytest.approx(-2.0, abs=1e-7)


# --- errors ------------------------------------------------------------------------------------------------

PROG = "t = 0.5;\nx = 0;\nnwhile (x < t, 1) { x = x + 1 }\n"


@pytest.mark.parametrize(
    "args, code, message",
    [
        (["--param", "tt=0:1", "--maximize", "x"], 3, "--param:1:1: error: unknown parameter 'tt'"),
        (["--param", "t=0:1", "--maximize", "abs(x, 1)"], 3, "--maximize:1:1: error: abs() takes"),
        (["--param", "t=1:0", "--maximize", "x"], 2, "error: --param: LO must be ≤ HI, got 't=1:0'"),
        (["--param", "t=0:inf", "--maximize", "x"], 2, "error: --param: HI of 't=0:inf': not a finite number"),
        (["--param", "t=0", "--maximize", "x"], 2, "error: --param: expected NAME=LO:HI"),
        (["--param", "t=0.6:1", "--maximize", "x"], 2, "the start 0.5 (t at "),
        (["--param", "t=0:1", "--param", "t=0:2", "--maximize", "x"], 2, "parameter 't' is given twice"),
        (["--param", "t=0:1", "--maximize", "x = 1"], 3, "--maximize:1:3: error: unexpected '='"),
        (["--param", "t=0:1", "--maximize", "x; y = 1"], 3, "--maximize must be one expression"),
        (["--param", "t=0:1", "--maximize", ""], 3, "unexpected end of input, expected an expression"),
        (["--param", "t=0:1", "--maximize", "xx + 1"], 3, "--maximize:1:1: error: undefined variable 'xx'"),
        (["--param", "t=0:1", "--maximize", "success"], 2, "--maximize success: the program does not use the rover"),
        (["--param", "t=0:1", "--maximize", "x", "--minimize", "x"], 2, "--maximize and --minimize"),
        (["--param", "t=0:1"], 2, "no objective"),
        (["--param", "t=0:1", "--maximize", "x", "--runs", "10"], 2, "error: --runs: a program without the rover"),
        (["--param", "t=0:1", "--maximize", "x", "--slip", "0.1"], 2, "--slip: the program does not use the rover"),
        (["--param", "t=0:1", "--maximize", "moving()"], 3, "moving"),
    ],
)
def test_usage_and_static_errors(tmp_path, capsys, args, code, message):
    path = tmp_path / "p.dnp"
    path.write_text(PROG)
    got, out, err = dnpl_main(capsys, "optimize", str(path), *args)
    assert got == code, err
    assert message in err
    assert "Traceback" not in err and out == ""
    if code == 2:
        assert "note: see 'dnpl optimize --help'" in err


def test_unknown_parameter_has_a_caret_and_a_did_you_mean(tmp_path, capsys):
    path = tmp_path / "p.dnp"
    path.write_text("thresh = 0.5;\nx = thresh;\n")
    code, _out, err = dnpl_main(capsys, "optimize", str(path), "--param", "thres=0:1", "--maximize", "x")
    assert code == 3
    assert err.splitlines()[:4] == [
        "--param:1:1: error: unknown parameter 'thres': the program has no top-level assignment `thres = …;`",
        "    thres=0:1",
        "    ^~~~~",
        "note: did you mean 'thresh'?",
    ]


@pytest.mark.parametrize(
    "text, where, message",
    [
        ("a = 1;\nt = 2 * a;\nx = t;\n", "2:5", "parameter 't' is not a constant assignment"),
        ("t = 1;\nx = t;\nt = 2;\n", "3:1", "parameter 't' is assigned 2 times at the top level"),
        ("x = 0;\nnwhile (x < 1, 1) { t = 1; x = x + 1 }\n", "2:21", "parameter 't' is not assigned at the top level"),
        ("def f() { global t; t = 1; }\nf();\nx = t;\n", "1:21", "parameter 't' is not assigned at the top level"),
    ],
)
def test_a_parameter_must_be_one_top_level_literal(tmp_path, capsys, text, where, message):
    path = tmp_path / "p.dnp"
    path.write_text(text)
    code, _out, err = dnpl_main(capsys, "optimize", str(path), "--param", "t=0:5", "--maximize", "x")
    assert code == 3
    assert err.startswith(f"{path}:{where}: error: {message}"), err


def test_an_error_outcome_is_refused_with_its_probability():
    # z = 0 with probability 1 − Φ(1) ≈ 0.159: the objective 1 / z divides by zero on those runs (exit 4).
    with pytest.raises(DnplRuntimeError) as info:
        solve("t = 0; nif (t < 1, 1) z = 1; else z = 0;", "t=0:1", maximize="1 / z")
    err = info.value
    assert err.exit_code == 4 and err.message == "division by zero"
    assert err.span.file == "--maximize"
    assert any("probability 0.158655" in n for n in err.notes)


def test_rover_objective_names_and_ambiguity():
    node = parse_objective("success - 2 * abs(lateral)", "--maximize", {})
    check_objective(node, core_registry(), {"x"}, rover=True)  # the judgement's names are known
    with pytest.raises(StaticError, match="ambiguous"):
        check_objective(parse_objective("lateral", "--maximize", {}), core_registry(), {"lateral"}, rover=True)
    with pytest.raises(StaticError, match="undefined variable 'lateral'"):
        check_objective(parse_objective("lateral", "--maximize", {}), core_registry(), {"x"}, rover=False)


# --- -o, JSON, determinism ------------------------------------------------------------------------------------


def test_output_replaces_only_the_literals(tmp_path, capsys):
    text = (
        "// tune me: t = 1 is not a parameter here ✓\r\n"
        "u\t=  -0.25 ;   /* keep this */\n"
        "t := 1e-3;\n"
        "x = 0; nwhile (x < t + u * u, 0.3) { x = x + 1 }   // trailing comment, no newline at the end"
    )
    path = tmp_path / "p.dnp"
    path.write_text(text, encoding="utf-8")
    out_path = tmp_path / "tuned.dnp"
    code, out, err = dnpl_main(
        capsys, "optimize", str(path), "--param", "t=0:4", "--param", "u=-1:1", "--maximize", "0 - (x - 2) * (x - 2)",
        "-o", str(out_path), "--json",
    )  # fmt: skip
    assert code == 0, err
    result = strict_json(out)
    tuned = out_path.read_bytes().decode("utf-8")
    t, u = literal(result["params"]["t"]), literal(result["params"]["u"])
    assert tuned == text.replace("-0.25", u, 1).replace("1e-3", t, 1)
    assert float(t) == result["params"]["t"] and float(u) == result["params"]["u"]
    # the tuned program's exact objective is the one reported
    again = solve(tuned, f"t={t}:{t}", f"u={u}:{u}", maximize="0 - (x - 2) * (x - 2)")
    assert again.objective == result["objective"]
    assert path.read_bytes().decode("utf-8") == text  # the input is untouched


def test_output_never_onto_an_input(tmp_path, capsys):
    path = tmp_path / "p.dnp"
    path.write_text(PROG)
    code, _out, err = dnpl_main(capsys, "optimize", str(path), "--param", "t=0:1", "--maximize", "x", "-o", str(path))
    assert code == 2 and "would overwrite the program " in err
    assert path.read_text() == PROG


def test_json_and_the_same_result_twice(tmp_path, capsys):
    path = tmp_path / "p.dnp"
    path.write_text(PROG)
    argv = ["optimize", str(path), "--param", "t=0:4", "--maximize", "0 - (x - 2.5) * (x - 2.5)", "--json"]
    first = dnpl_main(capsys, *argv)
    second = dnpl_main(capsys, *argv)
    assert first == second and first[0] == 0
    result = strict_json(first[1])
    assert set(result) >= {"params", "objective", "evaluations", "start", "path", "unaccounted"}
    assert result["start"] == {"params": {"t": 0.5}, "objective": result["path"][0]["objective"]}
    assert result["evaluations"] == len(result["path"]) and result["kind"] == "exact"


def test_table_output_and_plot(tmp_path, capsys):
    path = tmp_path / "p.dnp"
    path.write_text(PROG)
    png = tmp_path / "o.png"
    code, out, err = dnpl_main(
        capsys, "optimize", str(path), "--param", "t=0:4", "--maximize", "0 - (x - 2.5) * (x - 2.5)", "--plot", str(png)
    )
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith(f"{path}: maximize E[0 - (x - 2.5) * (x - 2.5)], exact (dnpl analyze)")
    assert lines[1].split() == ["eval", "t", "objective"]
    assert lines[2].split()[:3] == [
        "1",
        "0.5",
        format(solve(PROG, "t=0:4", maximize="0 - (x - 2.5) * (x - 2.5)").search.start.objective, ".10g"),
    ]
    assert any(line.startswith("best of ") for line in lines)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _out, err = dnpl_main(capsys, "optimize", str(path), "--param", "t=0:4", "--maximize", "x", "--plot", "o.gif")
    assert code == 2 and "picture format" in err


# --- rover programs --------------------------------------------------------------------------------------------


def test_fresh_seeds_are_disjoint_from_the_search_seeds():
    s = fresh_seed_for(7, 40, 100)
    assert s == 8
    assert not {run_seed(7, i) for i in range(40)} & {run_seed(s, i) for i in range(100)}


@pytest.mark.slow  # about 8 s: two rover optimisations
def test_a_small_rover_optimisation_runs_and_is_reproducible(capsys):
    argv = [
        "optimize", CLASSIC_T, "--gbn", GBN, "--param", "l4=0.05:0.3", "--maximize", "success - abs(longitudinal)",
        "--runs", "2", "--fresh-runs", "2", "--max-evaluations", "3", "--seed", "5", "--json",
    ]  # fmt: skip
    code, out, err = dnpl_main(capsys, *argv, "--jobs", "1")
    assert code == 0, err
    result = strict_json(out)
    assert result["kind"] == "sampled" and result["evaluations"] == 3 and result["seed"] == 5
    assert result["fresh"]["seed"] == 6 and result["fresh"]["runs"] == 2
    for e in result["path"]:
        assert 0.05 <= e["params"]["l4"] <= 0.3
    assert result["start"]["params"] == {"l4": 0.1469}
    # the same seed, another number of jobs: the same bytes
    code2, out2, _err = dnpl_main(capsys, *argv, "--jobs", "2")
    assert code2 == 0 and out2 == out
    # an objective over the judgement evaluates the tuned program itself: `dnpl sweep` of it, same seed and runs,
    # gives the reported mean (common random numbers: the seeds of sweep seed 5 at every evaluation)
    best = max(result["path"], key=lambda e: e["objective"])
    assert result["objective"] == best["objective"] and result["params"] == best["params"]
    text = Path(CLASSIC_T).read_text(encoding="utf-8")
    tuned = text.replace("l4 = 0.1469;", f"l4 = {literal(result['params']['l4'])};", 1)
    assert tuned != text or result["params"]["l4"] == 0.1469
    s = dnpl.sweep(dnpl.load_source(tuned, CLASSIC_T), runs=2, seed=5, jobs=1, gbn=GBN)
    values = [float(r.success) - abs(r.pose_error[0]) for r in s.records]
    assert math.fsum(values) / 2 == result["objective"]


def test_the_demo_numbers_in_docs_are_current(capsys):
    # docs/optimize.md's tables are what bench/optimize_demo.py computes now (--check exits 1 when they differ)
    import importlib.util

    spec = importlib.util.spec_from_file_location("optimize_demo", ROOT / "bench" / "optimize_demo.py")
    assert spec is not None and spec.loader is not None
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    assert demo.main(["--check"]) == 0, capsys.readouterr().err


def test_a_rover_objective_over_a_final_variable(capsys):
    # l4 is a final variable of the program (the parameter itself): it reaches the objective through each run's
    # record, so each evaluation's objective is exactly its l4
    argv = [
        "optimize", CLASSIC_T, "--gbn", GBN, "--param", "l4=0.05:0.3", "--maximize", "l4 + 0 * lateral",
        "--runs", "1", "--fresh-runs", "1", "--max-evaluations", "2", "--seed", "3", "--jobs", "1", "--json",
    ]  # fmt: skip
    code, out, err = dnpl_main(capsys, *argv)
    assert code == 0, err
    result = strict_json(out)
    assert [e["objective"] for e in result["path"]] == [e["params"]["l4"] for e in result["path"]]
    assert result["fresh"]["optimum"]["objective"] == result["params"]["l4"]


def test_a_pure_objective_may_call_the_programs_procedures():
    r = solve("def sq(v) { return v * v } a = 3; y = a - 1;", "a=-5:5", minimize="sq(y)")
    assert r.params["a"] == pytest.approx(1.0, abs=1e-6)


def test_an_objective_variable_a_run_leaves_unassigned_stops_the_search(capsys):
    # zz is assigned on no path that runs, so no run's record has a final value for it
    text = Path(CLASSIC_T).read_text(encoding="utf-8") + "if (currentDistance > 100) { zz = 1 }\n"
    argv = ["optimize", "-c", text, "--gbn", GBN, "--param", "l4=0.05:0.3", "--maximize", "zz", "--runs", "1"]
    code, out, err = dnpl_main(capsys, *argv, "--seed", "1", "--jobs", "1")
    assert code == 4, err
    assert out.startswith("<string>: maximize the mean of zz over 1 run (sweep seed 1")  # the plan came first
    assert "error: at l4=0.1469, 1 of 1 runs ended without a value for 'zz' (first: run 0, seed " in err
    assert "undefined variable 'zz'" in err
