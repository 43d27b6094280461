"""Sweeps on Dask: a LocalCluster of 2 processes gives the pool's rows byte for byte; the job travels with its tasks
(its files deleted before the runs); real `dask scheduler` / `dask worker` processes on 127.0.0.1, one killed
mid-sweep; Ctrl-C; the report's cells; and --scheduler without dask is a usage error naming the extra.

The tests that start a cluster are marked `cluster` (`pytest -m cluster`, which CI runs): a minute at least. The
default run keeps one of them, the job travelling with its tasks to a LocalCluster, and the usage errors."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import dnpl_main

import dnpl
import dnpl.cli.main
from dnpl.engine.options import RunOptions
from dnpl.experiments.sweep import execute, prepare

ROOT = Path(__file__).resolve().parent.parent
PARKING = str(ROOT / "programs" / "parking.dnp")
DASK = str(Path(sys.executable).with_name("dask"))


def records_of(jobs, runs, seed, workers, scheduler):
    got: list = []
    execute(jobs, runs, seed, workers, scheduler, lambda j, r: got.append((j, r)), None)
    return got


@pytest.mark.cluster
def test_a_local_cluster_writes_the_pools_rows_byte_for_byte(capsys, tmp_path):
    pool_csv, dask_csv = tmp_path / "pool.csv", tmp_path / "dask.csv"
    common = [PARKING, "--runs", "12", "--seed", "3", "--actuator-noise", "0.1", "--jobs", "2", "--json"]
    code, out, err = dnpl_main(capsys, "sweep", *common, "--out", str(pool_csv))
    assert code == 0, err
    pool = json.loads(out)
    code, out, err = dnpl_main(capsys, "sweep", *common, "--scheduler", "local", "--out", str(dask_csv))
    assert code == 0 and err == "", err
    dask = json.loads(out)
    assert dask_csv.read_bytes() == pool_csv.read_bytes()
    assert dask["scheduler"] == "local" and dask["jobs"] == 2 and pool["scheduler"] is None
    for key in ("wall_time_s", "scheduler"):
        pool.pop(key), dask.pop(key)
    assert dask == pool  # the whole summary: same seed, same statistics


def write_job_files(folder: Path) -> tuple[Path, Path]:
    """A rover program importing a module beside it, with its GBN; a pure one whose module raises in some runs."""
    folder.mkdir()
    shutil.copy(ROOT / "stdlib" / "motion.dnp", folder / "mymotion.dnp")
    shutil.copy(ROOT / "programs" / "parking_stdlib.gbn.csv", folder / "rover.gbn.csv")
    (folder / "rover.dnp").write_text("import mymotion;\npark();\n")
    (folder / "risky.dnp").write_text("def inverse(x) {\n    return 1 / x;\n}\n")
    (folder / "pure.dnp").write_text("import risky;\nnif (0 < 0, 1) y = inverse(2); else y = inverse(0);\nprint(y)\n")
    return folder / "rover.dnp", folder / "pure.dnp"


def test_the_job_travels_with_its_tasks(tmp_path):
    rover_path, pure_path = write_job_files(tmp_path / "job")
    rover, is_rover = prepare(dnpl.load(rover_path), RunOptions())
    pure, _ = prepare(dnpl.load(pure_path), RunOptions())
    assert is_rover and rover.gbn[0].endswith("rover.gbn.csv") and len(rover.shipped) == 1
    shutil.rmtree(tmp_path / "job")  # no worker can read them now: everything must come with the tasks
    pool = records_of([rover, pure], 6, 8, 2, None)
    dask = records_of([rover, pure], 6, 8, 1, "local")  # one worker: the number of workers does not matter
    assert dask == pool
    errors = [r.error for j, r in dask if r.error]
    assert [r.success for j, r in dask if j == 0] == [r.success for j, r in pool if j == 0]
    assert errors and all("division by zero" in e and "return 1 / x;" in e for e in errors)  # the module's line


# ---------------------------------------------------------------- a scheduler and two workers as real processes


def start(argv: list[str], log: Path, env: dict) -> subprocess.Popen:
    return subprocess.Popen(argv, stdout=open(log, "wb"), stderr=subprocess.STDOUT, env=env, cwd=log.parent)


@pytest.fixture
def scheduler_and_workers(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    info = tmp_path / "scheduler.json"
    procs = [
        start(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address", "127.0.0.1:0",
             "--scheduler-file", str(info)],
            tmp_path / "scheduler.log",
            env,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        workers = []
        for k in range(2):  # --no-nanny: a killed worker stays dead, the other one has to finish its runs
            log = tmp_path / f"worker{k}.log"
            workers.append(
                start(
                    [DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--dashboard-address", "127.0.0.1:0"],
                    log,
                    env,
                )
            )
        procs += workers
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, workers, procs[0]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)


@pytest.mark.cluster
def test_a_worker_killed_mid_sweep_its_runs_go_elsewhere(scheduler_and_workers):
    address, workers, _scheduler = scheduler_and_workers
    prog = dnpl.load(PARKING)
    pool = dnpl.sweep(prog, 30, seed=9, jobs=2)
    killed_at = []

    def progress(done: int) -> None:
        if done >= 6 and not killed_at:
            workers[0].send_signal(signal.SIGKILL)
            killed_at.append(done)

    result = dnpl.sweep(prog, 30, seed=9, progress=progress, scheduler=address)
    assert killed_at and killed_at[0] < 30 and workers[0].wait(timeout=30) == -signal.SIGKILL
    assert result.jobs == 2 and result.completed == 30 and result.errors == []
    assert result.records == pool.records and result.csv() == pool.csv()


@pytest.mark.cluster
def test_a_run_that_keeps_killing_its_worker_is_reported_with_its_seed(tmp_path):
    from dnpl.experiments.sweep.records import run_seed

    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "DNPL_SWEEP_CRASH_SEED_INDEX": "4",  # the worker taking run 4 kills itself, on every attempt
        "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",  # Dask gives up after 2 dead workers, not 4
    }
    argv = ["-c", "nif (0 < 1, 3.14159265) y = 1; else y = 0;", "--runs", "12", "--seed", "2", "--jobs", "2"]
    proc = subprocess.run([sys.executable, "-m", "dnpl", "sweep", *argv, "--scheduler", "local", "--json",
                           "--out", str(tmp_path / "rows.csv")], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=180)  # fmt: skip
    assert proc.returncode == 4, proc.stderr
    d = json.loads(proc.stdout)
    assert d["completed"] == 11 and d["failed_to_run"] == 1
    assert [(e["index"], e["seed"]) for e in d["errors"]] == [(4, run_seed(2, 4))]
    assert "KilledWorker" in d["errors"][0]["message"] and "1 of 12 runs failed to run" in proc.stderr
    rows = (tmp_path / "rows.csv").read_text().splitlines()
    assert len(rows) == 13 and "KilledWorker" in rows[5] and rows[6].endswith(",")


SLOW_RUNS = "x = 0; while (x < 3000) { x = x + 1 }"  # a pure program whose runs take a few ms each


def executed(address: str) -> int:
    """The tasks the cluster's workers have run so far (asked by a client of our own, closed again)."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        return sum(client.run(lambda dask_worker: dask_worker.state.executed_count).values())


@pytest.mark.cluster
def test_a_scheduler_killed_mid_sweep_ends_it_with_the_runs_done_and_no_dask_lines(scheduler_and_workers, tmp_path):
    # Was: the sweep waited for ever, and Dask's "distributed.client - ERROR - Failed to reconnect" reached stderr.
    address, _workers, scheduler = scheduler_and_workers
    rows = tmp_path / "rows.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dnpl", "sweep", "-c", SLOW_RUNS, "--runs", "100000", "--seed", "4", "--batch", "1",
         "--scheduler", address, "--json", "--out", str(rows)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while executed(address) < 6 and time.monotonic() < deadline:  # batches have run and come back
            time.sleep(0.5)
        scheduler.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        out, err = proc.communicate(timeout=60)
        took = time.monotonic() - killed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 5, err
    assert took < 10  # it ends in about a second (docs/sweep.md)
    d = json.loads(out)
    done = d["completed"] + d["failed_to_run"]
    assert d["interrupted"] and 0 < d["completed"] < 100000 and d["not_run"] == 100000 - done
    assert (
        d["cluster_lost"] == f"--scheduler {address}: lost the Dask scheduler mid-sweep (the connection to it closed)"
    )
    assert err.splitlines() == [
        f"error: {d['cluster_lost']}",
        f"note: {done:,} of 100,000 runs were done: they are in the summary and in {rows}",
        "note: run it again when the cluster is back",
    ]
    lines = rows.read_text().splitlines()
    indices = [int(line.split(",")[0]) for line in lines[1:]]  # the batches lost in flight leave gaps
    assert lines[0] == "index,seed,var:x,error" and len(indices) == done and indices == sorted(set(indices))


def after_runs(runs: int, act) -> tuple:
    """A progress(done) that calls `act()` once `runs` runs are done, and the list that gets the moment it did."""
    acted: list[float] = []

    def progress(done: int) -> None:
        if done >= runs and not acted:
            act()
            acted.append(time.monotonic())

    return progress, acted


@pytest.mark.cluster
def test_the_api_raises_cluster_lost_with_the_partial_result_and_restores_dasks_loggers(scheduler_and_workers):
    import logging

    address, _workers, scheduler = scheduler_and_workers
    progress, killed = after_runs(50, lambda: scheduler.send_signal(signal.SIGKILL))
    prog = dnpl.load_source(SLOW_RUNS)
    with pytest.raises(dnpl.ClusterLost) as caught:
        dnpl.sweep(prog, 100000, seed=4, batch=1, progress=progress, scheduler=address)
    assert time.monotonic() - killed[0] < 10
    err = caught.value
    assert isinstance(err, dnpl.InputError) and err.exit_code == 5 and "lost the Dask scheduler mid-sweep" in str(err)
    partial = err.partial
    assert partial.interrupted and partial.cluster_lost == err.message and partial.completed >= 50
    done = partial.records
    assert len(done) == partial.completed and [r.index for r in done] == sorted({r.index for r in done})
    pool = dnpl.sweep(prog, done[-1].index + 1, seed=4, jobs=1).records
    assert done == [pool[r.index] for r in done]  # the runs done (some lost in flight) are the pool's runs
    assert not logging.getLogger("distributed.client").disabled and not logging.getLogger("distributed").disabled


@pytest.mark.cluster
def test_a_scheduler_that_stops_answering_ends_the_sweep(scheduler_and_workers, monkeypatch):
    # A stopped scheduler (or one whose machine is cut off) keeps the connection open: only asking it tells.
    from dnpl.experiments.sweep import cluster

    monkeypatch.setattr(cluster, "SILENT_S", 3.0)  # 30 s in use; the worker count is asked every ASK_S (2 s)
    address, _workers, scheduler = scheduler_and_workers
    progress, stopped = after_runs(20, lambda: scheduler.send_signal(signal.SIGSTOP))
    with pytest.raises(
        dnpl.ClusterLost, match=r"the Dask scheduler stopped answering \(no answer within 3 s\)"
    ) as caught:
        dnpl.sweep(dnpl.load_source(SLOW_RUNS), 100000, seed=4, batch=1, progress=progress, scheduler=address)
    took = time.monotonic() - stopped[0]
    scheduler.send_signal(signal.SIGCONT)
    assert took < cluster.ASK_S + 3 + 10 and caught.value.partial.completed >= 20


@pytest.mark.cluster
def test_a_cluster_left_without_workers_ends_the_sweep(scheduler_and_workers, monkeypatch):
    from dnpl.experiments.sweep import cluster

    monkeypatch.setattr(cluster, "WORKERS_TIMEOUT_S", 3)  # 60 s in use
    address, workers, _scheduler = scheduler_and_workers
    progress, gone = after_runs(20, lambda: [worker.send_signal(signal.SIGKILL) for worker in workers])

    with pytest.raises(dnpl.ClusterLost, match="the Dask scheduler has had no worker for 3 s") as caught:
        dnpl.sweep(dnpl.load_source(SLOW_RUNS), 100000, seed=4, batch=1, progress=progress, scheduler=address)
    assert time.monotonic() - gone[0] < 3 + 10 and caught.value.partial.completed >= 20


def test_jobs_with_an_address_or_a_bad_address_is_a_usage_error(capsys):
    code, _out, err = dnpl_main(capsys, "sweep", "-c", "x = 1", "--runs", "2", "--jobs", "2", "--scheduler",
                                "tcp://127.0.0.1:8786")  # fmt: skip
    assert code == 2 and "--jobs: the Dask cluster at tcp://127.0.0.1:8786" in err
    code, _out, err = dnpl_main(capsys, "sweep", "-c", "x = 1", "--runs", "2", "--scheduler", "tcp://nowhere")
    assert code == 2 and "--scheduler: expected 'local' or a scheduler address" in err


@contextlib.contextmanager
def _silent_peer():
    """A TCP port that accepts connections and never answers (like an HTTP server waiting for its request)."""
    import socket

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    try:
        yield server.getsockname()[1]
    finally:
        server.close()


def test_a_tls_address_without_dasks_tls_settings_is_exit_5_naming_it(capsys):
    # Was a TypeError, exit 1 (ws:// to an HTTP server a WebSocketError, an HTTP reply a MemoryError).
    with _silent_peer() as port:
        code, _out, err = dnpl_main(
            capsys, "sweep", "-c", "x = 1", "--runs", "2", "--scheduler", f"tls://127.0.0.1:{port}"
        )
    assert code == 5 and f"error: --scheduler tls://127.0.0.1:{port}: cannot connect: TypeError: TLS" in err
    assert "Traceback" not in err and len(err.splitlines()) == 2


@contextlib.contextmanager
def _http_peer():
    """A TCP port where an HTTP server (or proxy) answers whatever it is sent with a 400 reply and closes."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:  # the timeout, or the socket closed
                continue
            with conn:
                conn.settimeout(2.0)
                try:
                    conn.recv(65536)
                    conn.sendall(
                        b"HTTP/1.1 400 Bad Request\r\nContent-Length: 11\r\nConnection: close\r\n\r\nBad Request"
                    )
                except OSError:
                    pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        stop.set()
        thread.join(2.0)
        server.close()


@pytest.mark.cluster
@pytest.mark.parametrize("protocol", ["tcp", "ws"])
def test_an_http_server_at_the_address_is_exit_5_naming_it(capsys, protocol):
    # Was exit 1: tcp:// read the HTTP reply as a frame length (MemoryError, 3 EiB), ws:// a WebSocketError.
    with _http_peer() as port:
        start = time.monotonic()
        code, _out, err = dnpl_main(
            capsys, "sweep", "-c", "x = 1", "--runs", "2", "--scheduler", f"{protocol}://127.0.0.1:{port}"
        )
        took = time.monotonic() - start
    assert code == 5 and f"error: --scheduler {protocol}://127.0.0.1:{port}: cannot connect: " in err, err
    assert "Traceback" not in err and len(err.splitlines()) == 2 and took < 30


@pytest.mark.cluster
def test_a_peer_that_never_answers_ends_within_the_connect_timeout(capsys):
    # Was still waiting at 280 s with an HTTP server at the address.
    from dnpl.experiments.sweep.dask_connect import CONNECT_TIMEOUT_S

    with _silent_peer() as port:
        start = time.monotonic()
        code, _out, err = dnpl_main(
            capsys, "sweep", "-c", "x = 1", "--runs", "2", "--scheduler", f"tcp://127.0.0.1:{port}"
        )
        took = time.monotonic() - start
    assert code == 5 and f"--scheduler tcp://127.0.0.1:{port}: cannot connect: no Dask scheduler answered" in err
    assert took < CONNECT_TIMEOUT_S + 10


def test_a_local_clusters_scratch_is_a_private_folder_removed_after(monkeypatch):
    # Was the shared /tmp/dask-scratch-space.
    import distributed

    from dnpl.experiments.sweep.cluster import run_cluster

    seen: dict = {}

    def fake_cluster(**kwargs):
        folder = kwargs["local_directory"]
        seen.update(folder=folder, mode=os.stat(folder).st_mode & 0o777)
        raise RuntimeError("stop here")

    monkeypatch.setattr(distributed, "LocalCluster", fake_cluster)
    with pytest.raises(dnpl.InputError, match="the LocalCluster could not start: RuntimeError: stop here"):
        run_cluster([], None, 1, "local")  # type: ignore[arg-type]
    assert seen["mode"] == 0o700 and "dask-scratch-space" not in seen["folder"]
    assert not os.path.exists(seen["folder"])


def sweep_under_fd_limit(limit: int, *argv: str) -> subprocess.CompletedProcess:
    import resource

    def lower() -> None:
        resource.setrlimit(resource.RLIMIT_NOFILE, (limit, resource.getrlimit(resource.RLIMIT_NOFILE)[1]))

    return subprocess.run([sys.executable, "-m", "dnpl", "sweep", *argv], capture_output=True, text=True,
                          preexec_fn=lower, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=180)  # fmt: skip


@pytest.mark.cluster
def test_a_local_cluster_under_a_low_open_file_limit_is_capped_or_refused_cleanly(tmp_path):
    # Was: "RuntimeError: Nanny failed to start" and its traceback, exit 1 (--jobs 4 under `ulimit -n 56`).
    from dnpl.experiments.sweep.dask_connect import LOCAL_FD_BASE, LOCAL_FDS_PER_WORKER

    argv = ["-c", "nif (0 < 1, 0.5) y = 1; else y = 0;", "--runs", "40", "--seed", "2", "--scheduler", "local"]
    pool = sweep_under_fd_limit(1024, *argv[:-2], "--jobs", "1", "--json")
    assert pool.returncode == 0, pool.stderr
    proc = sweep_under_fd_limit(56, *argv, "--jobs", "4", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    room = (56 - LOCAL_FD_BASE) // LOCAL_FDS_PER_WORKER  # less the few files open at the start
    assert 1 <= d["jobs"] < 4 and d["jobs"] <= room and d["completed"] == 40
    assert proc.stderr == (
        f"dnpl sweep: --jobs 4: {d['jobs']} worker processes, as many as the open-file limit (56, `ulimit -n`) "
        "leaves room for\n"
    )
    assert d["variables"] == json.loads(pool.stdout)["variables"]
    proc = sweep_under_fd_limit(24, *argv, "--jobs", "4")  # not even one worker: refused, one screen
    assert proc.returncode == 5 and proc.stdout == ""
    assert proc.stderr.startswith("error: --scheduler local: the LocalCluster could not start: ")
    assert "Too many open files" in proc.stderr and len(proc.stderr.splitlines()) == 2


# ---------------------------------------------------------------- Ctrl-C, the report, no dask


@pytest.mark.cluster
@pytest.mark.parametrize(
    "sig, group, status",
    [(signal.SIGINT, True, 130), (signal.SIGTERM, False, 143)],
    ids=["ctrl-c-to-the-group", "sigterm-to-dnpl"],
)
def test_stopping_a_sweep_on_a_local_cluster_prints_the_partial_summary(tmp_path, sig, group, status):
    proc = subprocess.Popen(
        [sys.executable, "-m", "dnpl", "sweep", PARKING, "--runs", "10000", "--seed", "1", "--jobs", "2",
         "--scheduler", "local", "--out", str(tmp_path / "rows.csv")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        start_new_session=True,
    )  # fmt: skip
    try:
        time.sleep(10)  # the cluster starts, its workers import dnpl and run
        if group:
            os.killpg(proc.pid, sig)  # a terminal's Ctrl-C: the whole group, the Dask workers too
        else:
            os.kill(proc.pid, sig)
        out, err = (s.decode() for s in proc.communicate(timeout=60))
    finally:  # a failure leaves nothing running
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == status, err
    assert "INTERRUPTED" in out and "interrupted after" in err and "Traceback" not in err and "Error" not in err
    rows = (tmp_path / "rows.csv").read_text().splitlines()
    assert rows[0].startswith("index,seed,success") and f"interrupted after {len(rows) - 1} of 10000" in err


@pytest.mark.cluster
def test_the_reports_cells_on_a_local_cluster(monkeypatch):
    from dnpl.experiments.report import grid as report
    from dnpl.experiments.report.grid import run_grid

    monkeypatch.chdir(ROOT)
    # a corner of the grid with every kind of cell: options, a subset of rows, another base
    keep = ("DNP", "DNP, encoders only", "DNP + sonar", "classic + sonar")
    monkeypatch.setattr(report, "CONTROLLERS", [c for c in report.CONTROLLERS if c.title in keep])
    monkeypatch.setattr(report, "CONDITIONS", report.CONDITIONS[4:7])
    _meta, pool = run_grid(1, 4, 2, "programs")
    _meta, dask = run_grid(1, 4, 2, "programs", scheduler="local")
    assert dask == pool


def test_scheduler_without_dask_is_a_usage_error_naming_the_extra(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now fails, as when not installed
    code, out, err = dnpl_main(capsys, "sweep", "-c", "x = 1", "--runs", "2", "--scheduler", "local")
    assert (code, out) == (2, "") and "dask.distributed is not installed" in err and "dnpl[cluster]" in err
    monkeypatch.chdir(ROOT)
    code, out, err = dnpl_main(capsys, "report", "--runs", "1", "--scheduler", "local", "-o", str(tmp_path / "r"))
    assert code == 2 and "dnpl[cluster]" in err and not (tmp_path / "r").exists()


def test_the_pool_imports_no_dask():
    code = (
        "import sys, dnpl; p = dnpl.load_source('x = 1'); dnpl.sweep(p, 3, seed=1, jobs=1); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout  # fmt: skip
    assert out.strip() == "[]"
