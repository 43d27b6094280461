"""The REPL: incomplete vs invalid input, :p against the paper, :sample, determinism, the rover hook, a real terminal."""

from __future__ import annotations

import io
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dnpl.cli import repl
from dnpl.errors import DnplSyntaxError
from dnpl.lang import ast


def session(seed=1, **kw):
    out, err = io.StringIO(), io.StringIO()
    return repl.Session(seed, out, err, **kw), out, err


def feed(s, text, interactive=False):
    lines = iter(text.splitlines())
    repl.loop(s, lambda prompt: next(lines, None), interactive)
    return s


# --- complete, incomplete, invalid ---------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "{",
        "x = 1 +",
        "/* a comment",
        "nwhile (x < 3, 1)",
        "nif (x < 1,",
        "f(1,",
        "1 +",
        "(2",
        "def f(x) {",
        "nif (x < 1, 1) y = 1 else",
    ],
)
def test_incomplete(text):
    with pytest.raises(repl.Incomplete):
        repl.parse_input(text, "<t>")


@pytest.mark.parametrize(
    "text, column", [("x = = 2", 5), ("foo bar", 5), ("1 + * 2", 5), ("else x = 1", 1), ("x = 1 )", 7), ("}", 1)]
)
def test_invalid_is_reported_at_once(text, column):
    with pytest.raises(DnplSyntaxError) as info:
        repl.parse_input(text, "<t>")
    assert not info.value.incomplete
    assert info.value.span.line == 1 and info.value.span.column == column


def test_complete_statement_and_expression():
    assert isinstance(repl.parse_input("nif (x < 1, 1) y = 1", "<t>"), ast.Program)
    node = repl.parse_input("x\n  + foo", "<t>")
    assert isinstance(node, ast.BinOp)
    # the expression keeps the user's own lines and columns
    assert (node.right.span.line, node.right.span.column) == (2, 5)


def test_expression_error_points_at_user_columns():
    s, _out, err = session()
    feed(s, "1 +\n  bar")
    assert "<repl-1>:2:3: error: undefined variable 'bar'" in err.getvalue()
    assert "      bar\n      ^~~" in err.getvalue()


def test_continuation_is_one_input_and_else_after_closing_brace():
    s, out, _ = session()
    feed(s, "nif (1 < 2, 0) {\n y = 3\n} else { y = 4 }\ny")
    assert out.getvalue() == "3\n"


# --- :p, the paper's numbers -----------------------------------------------------------------


@pytest.mark.parametrize(
    "sigma2, p, q",
    [("0.16", "0.99379", "1.0946"), ("3.14159265", "0.713687", "1.88987"), ("16", "0.598706", "3.35725")],
)
def test_p_paper_values(sigma2, p, q):
    s, out, err = session()
    feed(s, f"x = 0; a = 1\n:p x < a, {sigma2}")
    assert err.getvalue() == ""
    line = out.getvalue().strip()
    assert f"p={p} " in line and f"interval=[-{q}, {q}]" in line and line.startswith("diff=1 sigma2=")


def test_p_draws_nothing_and_changes_nothing():
    s, _out, err = session(seed=3)
    feed(s, "def noisy() { global g; g = 5; nif (0 < 1, 1) h = 1; return 1 }\n:p noisy() < 2, 1")
    assert err.getvalue() == "" and "g" not in s.rt.globals
    t, _, _ = session(seed=3)
    assert s.rt.rng.normal() == t.rt.rng.normal()


# --- :sample ----------------------------------------------------------------------------------


P_NIF_PI = 0.713687  # Φ(1/√π), the paper's worked example


def histogram_bins(text: str, name: str) -> list[tuple[float, float, int, str]]:
    """(low, high, count, bar) of each bin of variable `name`'s histogram in :sample output."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"  {name}: n="))
    bins = []
    for line in lines[start + 1 : start + 11]:
        m = re.fullmatch(r"    \[(\S+), (\S+)[)\]] +(#*) +(\d+)", line)
        assert m, line
        bins.append((float(m[1]), float(m[2]), int(m[4]), m[3]))
    return bins


def test_sample_restores_state_and_counts_branches():
    s, out, err = session()
    n = 4000
    feed(s, f"x = 0; a = 1\n:sample {n} nif (x < a, 3.14159265) {{ y = 1; x = 7 }} else y = 2")
    assert err.getvalue() == ""
    assert s.rt.globals == {"x": 0.0, "a": 1.0}
    text = out.getvalue()
    m = re.search(r"  1:14 nif \(x < a\): then (\d+) \((\S+)%\), else (\d+) \((\S+)%\)", text)
    then, other = int(m[1]), int(m[3])
    assert then + other == n and m[2] == f"{100 * then / n:.1f}" and m[4] == f"{100 * other / n:.1f}"
    assert abs(then - n * P_NIF_PI) <= 4 * math.sqrt(n * P_NIF_PI * (1 - P_NIF_PI))  # P(then) = p (§3)
    # y is 1 (then) or 2 (else): ten bins from 1 to 2, the counts at both ends, the fullest bar 40 wide
    bins = histogram_bins(text, "y")
    assert [(lo, hi) for lo, hi, _, _ in bins] == [
        (pytest.approx(1 + k / 10), pytest.approx(1.1 + k / 10)) for k in range(10)
    ]
    assert [c for _, _, c, _ in bins] == [then] + [0] * 8 + [other]
    assert bins[0][3] == "#" * 40 and bins[-1][3] == "#" * round(40 * other / then)
    m = re.search(rf"  x: n={n} mean=(\S+) sd=\S+ min=0 max=7\n", text)  # x = 7 in the then-branch
    assert m and float(m[1]) == pytest.approx(7 * then / n, rel=1e-5)


def test_sample_nwhile_iteration_distribution():
    """:sample of a counter loop: the mean iteration count and the histogram's counts against the exact
    exit distribution, each within 4 standard errors."""
    from test_evaluate import exit_distribution, phi

    s, out, err = session(seed=5)
    n = 4000
    feed(s, f":sample {n} {{ i = 0; nwhile (i < 3, 1) {{ i = i + 1 }} }}")
    assert err.getvalue() == ""
    text = out.getvalue()
    probs = exit_distribution([phi(3 - k) for k in range(30)])
    mean = sum(k * p for k, p in enumerate(probs))
    sd = math.sqrt(sum((k - mean) ** 2 * p for k, p in enumerate(probs)))
    m = re.search(rf"nwhile \(i < 3\): entered {n} times, iterations mean=(\S+) min=(\d+) max=(\d+)", text)
    assert m, text
    assert abs(float(m[1]) - mean) <= 4 * sd / math.sqrt(n)
    lo, hi = int(m[2]), int(m[3])
    assert hi - lo <= 10  # so each bin of i's histogram holds one whole number
    bins = histogram_bins(text, "i")
    assert sum(c for _, _, c, _ in bins) == n
    for a, b, c, _ in bins:
        ks = [k for k in range(lo, hi + 1) if a <= k < b or (b == hi and k == hi)]
        assert len(ks) <= 1, (a, b)
        p = probs[ks[0]] if ks else 0.0  # a bin between two whole numbers stays empty
        assert abs(c - n * p) <= 4 * math.sqrt(n * p * (1 - p)), (a, b, c, n * p)


def test_same_seed_repeats_a_sample():
    s, out, _ = session()
    statement = ":sample 50 nif (0 < 1, 1) y = 1 else y = 0"
    feed(s, f":seed 7\n{statement}\n:seed 7\n{statement}\n:seed 8\n{statement}")
    blocks = [re.sub(r"<repl-\d+>", "<repl>", b) for b in out.getvalue().split("seed=")[1:]]
    assert blocks[0] == blocks[1] != blocks[2]


def test_help_alias():
    s, out, err = session()
    feed(s, ":help")
    text = out.getvalue()
    assert text.startswith("Commands:\n") and err.getvalue() == ""
    feed(s, ":h")
    assert out.getvalue() == text + text


def test_sample_nwhile_iterations():
    s, out, _ = session()
    feed(s, ":sample 10 { n = 0; while (n < 3) { n = n + 1 } }")
    assert "entered 10 times, iterations mean=3 min=3 max=3" in out.getvalue()
    assert "n: n=10 mean=3 sd=0 min=3 max=3" in out.getvalue()


# --- sessions ---------------------------------------------------------------------------------

SESSION = "x = 0\nnwhile (x < 4, 1) {\n x = x + 1\n}\nx\n:sample 50 nif (x > 2, 2) y = 1\n:p x > 2, 2\n"


def test_same_seed_same_output_different_seed_differs():
    outs = []
    for seed in (11, 11, 12, 13):
        s, out, err = session(seed)
        feed(s, SESSION * 3)
        outs.append(out.getvalue() + err.getvalue())
    assert outs[0] == outs[1]
    assert len({outs[1], outs[2], outs[3]}) == 3


def test_redefinition_and_late_binding():
    s, out, err = session()
    feed(s, "def a() { return b() }\ndef b() { return 1 }\na()\ndef b() { return 2 }\na()")
    assert out.getvalue() == "1\n2\n" and err.getvalue() == ""


def test_static_error_leaves_procedures_as_they_were():
    s, out, err = session()
    feed(s, "def f() { return 1 }\ndef f() { return 2 }; pi = 3\nf()")
    assert "cannot assign to constant 'pi'" in err.getvalue()
    assert out.getvalue() == "1\n"


def test_scripted_exit_status_is_first_error():
    s, _, _ = session()
    feed(s, "z = 0\nx = 1 / z\nx = = 1")  # a runtime error (4) first, then a syntax error (3)
    assert s.status == 4
    s, _, _ = session()
    feed(s, "x = 1\nx")
    assert s.status == 0


def test_unknown_command_did_you_mean():
    s, _, err = session()
    feed(s, ":vras")
    assert "unknown command ':vras'" in err.getvalue() and "did you mean ':vars'?" in err.getvalue()


# --- the rover hook ------------------------------------------------------------------------------


PARKING_GBN = str(Path(__file__).resolve().parent.parent / "programs" / "parking.gbn.csv")


def test_rover_binds_and_moves_step_by_step():
    s, out, err = session(seed=9)
    s.gbn_path = PARKING_GBN
    feed(s, ":rover on\nmoving();\nmoving();\nd = getPose();\nd\n:pose\n:reset\n:pose")
    assert err.getvalue() == ""
    text = out.getvalue()
    assert text.count("true      x=") == 2 and text.count("estimate  x=") == 2
    moved = float(next(line for line in text.splitlines() if line[:1].isdigit()))
    assert 0.0 < moved < 0.05  # two 0.1 s cycles from rest at ≤ 0.2 m/s


def test_rover_without_a_gbn_takes_the_shipped_one_anywhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no programs/ here
    s, out, err = session()
    feed(s, ":rover on\n:pose")
    assert err.getvalue() == "" and "rover bound" in out.getvalue() and "motion 1 of 7" in out.getvalue()
    s, _, err = session()
    s.gbn_path = str(tmp_path / "none.gbn.csv")
    feed(s, ":rover on\n:pose")
    assert "cannot open GBN file" in err.getvalue() and "no such file" in err.getvalue()
    assert "no rover is bound" in err.getvalue()


def test_history_failures_are_ignored(tmp_path, monkeypatch):
    import readline

    from dnpl.cli.repl_complete import History

    (tmp_path / ".dnpl_history").mkdir()  # a directory: reading and writing it fail
    history = History(readline, str(tmp_path / ".dnpl_history"))
    history.begin()
    history.done("x = 1")  # nothing raised; the entry is in the session's history all the same
    assert readline.get_history_item(readline.get_current_history_length()) == "x = 1"


# --- a real terminal -------------------------------------------------------------------------------


def terminal(home: Path, columns: int = 80, env: dict | None = None):
    """`dnpl repl --seed 1` on a pseudo-terminal (stdin a tty: prompts, readline, Ctrl-C, Ctrl-D), HOME = `home`."""
    from pty_helpers import Terminal

    env = {"HOME": str(home), "PYTHONIOENCODING": "utf-8", **(env or {})}
    return Terminal([sys.executable, "-m", "dnpl", "repl", "--seed", "1"], columns=columns, env=env)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs a pseudo-terminal")
def test_terminal_session(tmp_path):
    t = terminal(tmp_path)
    try:
        assert "repl (seed=1)" in t.expect("dnp> ")
        t.write("x = 2\n")
        t.expect("dnp> ")
        t.write("{\n")
        t.expect("...> ")  # an open brace asks for more
        t.write("x = 3\n")
        t.expect("...> ")
        # A SIGINT that lands while readline is still writing the prompt, before it waits for input,
        # is only noticed at the next keystroke (CPython's readline loop); a person is never that
        # fast, so wait until the REPL is waiting.
        time.sleep(0.3)
        t.write("\x03")  # Ctrl-C drops the unfinished input
        t.expect("dnp> ")
        t.write("x\n")
        assert "\r\n2\r\n" in t.expect("dnp> ")  # x = 3 never ran
        t.write("x = = 1\n")
        t.expect("dnp> ")  # invalid: reported, no continuation prompt
        t.write("nwhile (0 < 1, 0) { skip }\n")
        time.sleep(0.5)
        t.write("\x03")  # Ctrl-C interrupts a running loop
        assert "interrupted" in t.expect("dnp> ")
        t.write("x + 1\n")
        assert "\r\n3\r\n" in t.expect("dnp> ")
        t.write("\x04")  # Ctrl-D ends the session with status 0
        t.read_to_end()
        assert t.proc.returncode == 0
    finally:
        t.close()
    assert "x = 2\n" in (tmp_path / ".dnpl_history").read_text()


# `dnpl repl` with a window made wide and known: right after the banner the session sleeps, having said so.
SLOW_START = """\
import sys, time
from dnpl.cli import repl_session
from dnpl.cli.entry import main

say = repl_session.Session.say

def say_then_wait(self, text):
    say(self, text)
    if " repl (seed=" in text:  # the banner: what runs next, up to the first prompt, is the window
        print("[window]", flush=True)
        time.sleep(2.0)

repl_session.Session.say = say_then_wait
sys.exit(main(["repl", "--seed", "1"]))
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs a pseudo-terminal")
def test_ctrl_c_between_the_banner_and_the_first_prompt_keeps_the_session(tmp_path):
    from pty_helpers import Terminal

    (tmp_path / "slow_start.py").write_text(SLOW_START)
    env = {"HOME": str(tmp_path), "PYTHONIOENCODING": "utf-8", "PYTHONPATH": str(Path(__file__).parent.parent)}
    t = Terminal([sys.executable, str(tmp_path / "slow_start.py")], env=env)
    try:
        t.expect("[window]\r\n")
        t.write("\x03")  # Ctrl-C typed while the session starts: the terminal sends SIGINT at once
        # The session survives it, and the Ctrl-C is delivered, not dropped: its fresh prompt comes on a line of its
        # own (the interrupted input's newline), after the terminal's echo of it.
        shown = t.expect("dnp> ")
        assert "\r\n" in shown, shown
        time.sleep(0.3)  # readline waiting for input (see test_terminal_session)
        t.write("print(1)\n")
        assert "\r\n1\r\n" in t.expect("dnp> ")
        t.write("\x04")
        shown = t.read_to_end()
        assert t.proc.returncode == 0 and "interrupted" not in shown and "Traceback" not in shown, shown
    finally:
        t.close()


def test_piped_session_has_no_prompt():
    proc = subprocess.run([sys.executable, "-m", "dnpl", "repl"], input=b"1 + 1\n", capture_output=True, timeout=60)
    assert proc.stdout == b"2\n" and proc.returncode == 0
    assert proc.stderr.startswith(b"dnpl: seed=")  # no --seed: the seed is reported for a replay


# --- completion, history, :help NAME (issue 22, item 6) ---------------------------------------------


def test_completion_offers_what_the_session_knows():
    from dnpl.cli.repl_complete import Completer

    s, _, _ = session()
    feed(s, "counter = 1\ndef double(a) { return 2 * a }\nimport math;")
    c = Completer(s)
    assert c.candidates("cou", "") == ["counter"]
    assert c.candidates("dou", "x = ") == ["double"]
    assert "sqrt" in c.candidates("sq", "") and c.candidates("nwh", "") == ["nwhile"]
    assert c.candidates("cla", "") == ["clamp"]  # the standard library's procedures
    assert c.candidates("mo", "import ") == ["motion"] and c.candidates("ma", "x = 1; import ") == ["math"]
    assert c.candidates(":he", "") == [":help"] and ":sample" in c.candidates(":", "")
    assert "sqrt" in c.candidates("sq", ":help ") and ":sample" in c.candidates(":sa", ":help ")
    assert c.candidates(":he", "x = ") == []  # a ':' word in the middle of DNP input is no command
    assert c.candidates("mov", "") == ["moving"]  # the rover's builtins (which :help lists too)


def test_help_name_shows_that_one():
    s, out, err = session()
    feed(s, ":help sqrt\n:help :sample\n:help sample\n:help clamp\n:help pi\n:help moving\n:help sqr")
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("sqrt(x)  square root") and len(lines) == 6
    assert lines[1] == lines[2] and lines[1].startswith(":sample N STATEMENT  run STATEMENT N times")
    assert lines[3].endswith("(import math;)") and lines[4].startswith("pi = 3.14159")
    assert "needs --rover or :rover on" in lines[5]
    assert "no command, builtin or procedure named 'sqr'" in err.getvalue() and "did you mean 'sqrt'?" in err.getvalue()


def test_history_file_keeps_a_multi_line_input_as_one_entry(tmp_path):
    import readline

    from dnpl.cli.repl_complete import History

    path = tmp_path / "h"
    path.write_text("old \\\\ one\n")
    h = History(readline, str(path))
    assert readline.get_history_item(readline.get_current_history_length()) == "old \\ one"
    h.begin()
    for line in ("def f(a) {", "  return a * 2", "}"):
        readline.add_history(line)  # what readline does with each line typed
    h.done("def f(a) {\n  return a * 2\n}")
    assert readline.get_history_item(readline.get_current_history_length()) == "def f(a) {\n  return a * 2\n}"
    assert path.read_text() == "old \\\\ one\ndef f(a) {\\n  return a * 2\\n}\n"
    History(readline, str(path))  # the next session reads it back whole
    assert readline.get_history_item(readline.get_current_history_length()) == "def f(a) {\n  return a * 2\n}"


def test_history_is_trimmed_to_its_length(tmp_path):
    import readline

    from dnpl.cli.repl_complete import HISTORY_LENGTH, History

    path = tmp_path / "h"
    path.write_text("".join(f"x = {i}\n" for i in range(HISTORY_LENGTH + 50)))
    History(readline, str(path))
    kept = path.read_text().splitlines()
    assert (
        len(kept) == HISTORY_LENGTH and kept[0] == "x = 50" and readline.get_current_history_length() == HISTORY_LENGTH
    )


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs a pseudo-terminal")
def test_tab_completes_and_a_block_comes_back_whole_and_sighup_keeps_history(tmp_path):
    import signal

    t = terminal(tmp_path)
    try:
        t.expect("dnp> ")
        t.write("counter = 41\r")
        t.expect("dnp> ")
        t.write("coun\t + 1\r")  # Tab completes the name
        assert "counter + 1\r\n42\r\n" in t.expect("dnp> ")
        t.write("def twice(a) {\r")
        t.expect("...> ")
        t.write("return 2 * a\r")
        t.expect("...> ")
        t.write("}\r")
        t.expect("dnp> ")
        t.write("twi\t(4)\r")
        assert "twice(4)\r\n8\r\n" in t.expect("dnp> ")
        t.write("\x1b[A\x1b[A\r")  # Up twice: the whole definition, one entry, entered again
        t.expect("dnp> ")
        t.write(":he\t sqrt\r")
        assert "sqrt(x)  square root" in t.expect("dnp> ")
        t.proc.send_signal(signal.SIGHUP)  # the terminal closes: no clean exit
        t.proc.wait(timeout=20)
    finally:
        t.close()
    entries = (tmp_path / ".dnpl_history").read_text().splitlines()
    block = "def twice(a) {\\nreturn 2 * a\\n}"
    assert entries == ["counter = 41", "counter + 1", block, "twice(4)", block, ":help sqrt"]


def test_sample_of_subnormal_values_is_a_histogram_not_a_crash():
    # The bins' width, a tenth of 5e-324, underflowed to 0: ZeroDivisionError, exit 1.
    s, out, err = session()
    s.command(":sample 100 nif (0 < 1, 1) z = 5e-324; else z = 0")
    assert err.getvalue() == ""
    bins = [line for line in out.getvalue().splitlines() if line.startswith("    [")]
    assert len(bins) == 10 and sum(int(line.split()[-1]) for line in bins) == 100


@pytest.mark.parametrize(
    "command, message",
    [
        (":seed \u0661\u0662", ":seed: not a seed"),
        (":sample \uff15 x = 1", ":sample: the count must be a whole number"),
        (":sample 1_0 x = 1", ":sample: the count must be a whole number"),
        (":vars extra", ":vars takes no argument"),
    ],
)
def test_repl_numbers_are_ascii_digits_and_vars_takes_no_argument(command, message):
    # int() and str.isdigit() took other scripts' digits and '1_0'; :vars ignored its argument.
    s, out, err = session()
    s.command(command)
    assert message in err.getvalue() and out.getvalue() == ""
