"""`dnpl expert`'s simulated demonstrations: an attempt past the bound on simulated time is a failed attempt."""

from cli_helpers import dnpl_main

from dnpl.experiments.expert import PLAN, demonstrate, demonstrations
from dnpl.rng import Rng
from dnpl.rover.scene import default_scene

# A nominal attempt drives 22.9–23.6 s of simulated time (seed 1: measured); this bound stops some of them.
TIGHT_S = 23.2


def test_an_attempt_past_the_time_bound_fails_and_the_job_goes_on():
    good, failed, timed_out = demonstrations(Rng(1), 3, default_scene(), max_sim_time_s=TIGHT_S)
    assert len(good) == 3 and all(d.success and not d.timed_out and len(d.values) == len(PLAN) for d in good)
    assert failed >= timed_out >= 1
    # A stopped attempt: a failure with the motions it finished (the bound falls in the last of them).
    rng = Rng(1)
    attempt = demonstrate(rng, default_scene(), max_sim_time_s=TIGHT_S)
    while not attempt.timed_out:
        attempt = demonstrate(rng, default_scene(), max_sim_time_s=TIGHT_S)
    assert not attempt.success and len(attempt.values) < len(PLAN) and len(attempt.states) == len(attempt.values) + 1


def test_expert_counts_the_attempts_past_max_sim_time(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = dnpl_main(
        capsys, "expert", "-n", "3", "--seed", "1", "--max-sim-time", str(TIGHT_S), "-o", "t.csv"
    )
    assert (code, out) == (0, ""), err
    rows = (tmp_path / "t.csv").read_text().splitlines()
    assert rows[0] == "trace,step,motionType,motionDirection,value" and len(rows) == 1 + 3 * len(PLAN)
    _good, failed, timed_out = demonstrations(Rng(1), 3, default_scene(), max_sim_time_s=TIGHT_S)
    assert err == (
        f"dnpl expert: 3 successful demonstrations recorded, {failed} failed attempts left out "
        f"({timed_out} of them stopped at --max-sim-time {TIGHT_S:g} s)\n"
    )


def test_expert_fails_cleanly_when_no_attempt_fits_the_bound(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _out, err = dnpl_main(capsys, "expert", "-n", "1", "--seed", "1", "--max-sim-time", "2", "-o", "t.csv")
    assert code == 4 and not (tmp_path / "t.csv").exists()
    assert err.startswith("error: the expert parked only 0 of 21 times (21 of them stopped at --max-sim-time 2 s)")
