"""Bugs the type checker found (mypy with check_untyped_defs and the strict modules), each pinned by a test."""

import pytest

from dnpl.experiments.sweep import cluster
from dnpl.experiments.sweep.tasks import Ordered

distributed = pytest.importorskip("distributed")  # the cluster extra (the test extra brings it)


class _Future:
    def __init__(self, key):
        self.key = key


class _Client:
    """The parts of a dask Client that `cluster._run` uses, recording what it submits and cancels."""

    def __init__(self):
        self.submitted = []
        self.cancelled = None

    def run(self, fn, on_error):
        return {"tcp://worker:1": cluster.worker_version()}

    status = "running"

    class scheduler:  # the scheduler's rpc: asked for its worker count
        @staticmethod
        def identity(n_workers=-1):
            return {"n_workers": 1}

    def sync(self, fn, *args, callback_timeout=None, **kwargs):
        return fn(*args, **kwargs)

    def submit(self, *args, **kwargs):
        future = _Future(f"batch-{len(self.submitted)}")
        self.submitted.append(future)
        return future

    def cancel(self, futures):
        self.cancelled = list(futures)


class _Interrupted:
    """as_completed() whose first wait is a Ctrl-C."""

    def __init__(self, *args, **kwargs):
        pass

    def add(self, future):
        pass

    def next_batch(self, block=True):
        raise KeyboardInterrupt


def test_an_interrupted_cluster_sweep_cancels_the_batches_in_flight(monkeypatch):
    # The cancel unpacked the in-flight entries (future, batch, attempts) into two names: the ValueError was
    # swallowed by the suppress(Exception) around it, and no future was ever cancelled.
    monkeypatch.setattr(distributed, "as_completed", _Interrupted)
    client = _Client()
    order = Ordered(1, 10, 1, lambda _job, _record: None, window=100)
    with pytest.raises(KeyboardInterrupt):
        cluster._run(client, [("a job",)], order, cluster.worker_version())
    assert len(client.submitted) == cluster.IN_FLIGHT  # one worker: IN_FLIGHT batches out when Ctrl-C came
    assert client.cancelled == client.submitted
