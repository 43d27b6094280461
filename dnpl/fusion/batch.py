"""K UKF estimators at once: `FastUkfEstimator`'s filter, epochs, zero-velocity replay and sonar gate on arrays.

The seam for a batch stepper (the engine's, which steps K programs in lockstep):

    filters = BatchUkf()
    slot = filters.add(start, noise, track_m, ranges=RangeModel | None)   # as make_estimator(...)
    filters.process(batch)              # a dnpl.readings.ReadingBatch: one column per filter, in `filters.slots` order
    filters.view(slot).pose             # (x, y, θ), also velocity, gyro_bias, x, P, range_counts, sqrt, time_s
    filters.diverged                    # slots whose filter became non-finite (each such run fails, as a single
                                        # run raises FusionDivergedError); they are left out of later epochs
    filters.remove(slot)                # the last filter takes its column (as BatchRover.remove does)

`process(batch, slots=[...])` steps only some filters (the batch's columns are then theirs, in that order).
Add and remove the runs of a `dnpl.rover.batch.BatchRover` in the same order and both keep the same column
order, so a rover batch's readings go to the filters as they are.

Each filter computes what a `FastUkfEstimator` (and so the filterpy `UkfEstimator`) fed the same readings
computes, to the bit (tests/test_fusion_batch.py): per tick, the filters with readings at that tick form one
epoch, predicted together (each with its own dt); filters at rest whose previous encoder reading was at rest too
first restore their saved state and replay their pending epochs with zero-velocity updates; then the filters
are grouped by measurement layout (encoders moving, IMU, zero-velocity, number of gated ranges), and each group
is one stacked update of `dnpl.fusion.core`, with the reference's shapes.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from dnpl.fusion import core
from dnpl.fusion.batch_parts import (
    Epoch,
    FilterView,
    Gated,
    GuardedSqrt,
    Sqrts,
    block_diag,
    diag,
    pending_epoch,
    settles_of,
)
from dnpl.fusion.estimators import prior
from dnpl.fusion.model import (
    DIM_X,
    HT_IMU,
    HT_REST,
    ITH,
    IX,
    IY,
    N_SIGMA,
    Q_RATE,
    ZUPT_SIGMA,
    encoder_ht,
    encoder_noise,
)
from dnpl.fusion.ranges import RangeModel, gate_batch
from dnpl.geometry import Pose
from dnpl.readings import ReadingBatch, SensorNoise

if TYPE_CHECKING:
    from numpy.typing import DTypeLike

    from dnpl.geometry import FloatArray

_R_REST = np.diag(ZUPT_SIGMA**2)
_Q_ENTRIES = 65  # RoverUKF's Q cache: cleared when it holds more than 64 entries and a new dt comes
_PENDING = 16  # pending epochs a filter at rest holds at first (an encoder period has 5, 8 with sonar); it grows
_COUNTS = ("accepted", "rejected", "no_echo", "unpredictable")


class BatchUkf:
    """K sensor-fusion UKFs (encoders + IMU + optional sonar ranges) as arrays: (K, 7) states, (K, 7, 7) covariances."""

    X: np.ndarray  # (capacity, 7) states; columns 0…n−1 are the filters
    P: np.ndarray  # (capacity, 7, 7) covariances
    time: np.ndarray  # each filter's time, s
    sig: np.ndarray  # (capacity, 15, 7) sigma points of the current (x, P), valid where `fresh`
    fresh: np.ndarray
    rest: np.ndarray  # a state saved at the last encoder reading, which was at rest: rX, rP, rtime, rcounts
    rX: np.ndarray
    rP: np.ndarray
    rtime: np.ndarray
    counts: np.ndarray  # RangeCounts as (accepted, rejected, no_echo, unpredictable)
    rcounts: np.ndarray
    R_enc: np.ndarray
    R_imu: np.ndarray
    Ht_enc: np.ndarray
    dead: np.ndarray  # diverged: left out of the epochs
    pend_n: np.ndarray  # epochs since the last at-rest encoder reading (while `rest`), replayed if still at rest
    pend: np.ndarray  # (capacity, ≥ _PENDING, 3): each such epoch as (batch number, tick, row) of a ReadingBatch
    model: np.ndarray  # index of the filter's RangeModel in `models` (−1: none, sonar readings are ignored)
    keep: np.ndarray  # keep the gate's verdicts (`FilterView.range_verdicts`)
    qkey: np.ndarray  # each filter's Q cache (`RoverUKF.predict`): keys round(dt·1e9), the dt Q was made of, count
    qdt: np.ndarray
    qn: np.ndarray

    def __init__(self, capacity: int = 8) -> None:
        self.n = 0
        self._ordered = True
        self._alloc(capacity)
        self.sqrts: list[GuardedSqrt] = []
        self.models: list[RangeModel] = []  # the distinct range models (by identity)
        self.views: list[FilterView] = []
        self._batches: dict[int, ReadingBatch] = {}  # the readings pending epochs refer to, by batch number
        self._batch_no = 0
        # (slots, times, units, verdict codes) of every gated epoch of filters that keep verdicts
        self.verdict_log: list[tuple[np.ndarray, ...]] = []
        self._gone: set[int] = set()  # slots that left since the log was last compacted
        self.slot_of: list[int] = []
        self.column: dict[int, int] = {}
        self._next_slot = 0
        self.diverged: dict[int, Exception] = {}  # slot → why

    _ARRAYS: ClassVar[dict[str, tuple[tuple[int, ...], DTypeLike]]] = {  # name: (shape per filter, dtype); r… is the state saved at the last at-rest encoder reading
        "X": ((DIM_X,), float), "P": ((DIM_X, DIM_X), float), "time": ((), float), "sig": ((N_SIGMA, DIM_X), float),
        "fresh": ((), bool), "rest": ((), bool), "rX": ((DIM_X,), float), "rP": ((DIM_X, DIM_X), float),
        "rtime": ((), float), "counts": ((4,), np.int64), "rcounts": ((4,), np.int64), "R_enc": ((2, 2), float),
        "R_imu": ((2, 2), float), "Ht_enc": ((DIM_X, 2), float), "dead": ((), bool), "pend_n": ((), np.int64),
        "pend": ((_PENDING, 3), np.int64), "model": ((), np.int64), "keep": ((), bool),
        "qkey": ((_Q_ENTRIES,), float), "qdt": ((_Q_ENTRIES,), float), "qn": ((), np.int64),
    }  # fmt: skip

    def _alloc(self, C: int) -> None:
        for name, (shape, dtype) in self._ARRAYS.items():
            old = getattr(self, name, None)
            new = np.zeros((C, *(shape if old is None else old.shape[1:])), dtype=dtype)
            if old is not None:
                new[: self.n] = old[: self.n]
            setattr(self, name, new)

    # -- joining and leaving -------------------------------------------------------------
    def add(
        self,
        start: Pose,
        noise: SensorNoise,
        track_m: float,
        start_time_s: float = 0.0,
        ranges: RangeModel | None = None,
    ) -> int:
        """A new filter, as `make_estimator(start, noise, track_m, start_time_s=..., ranges=...)`; its slot."""
        if self.n == len(self.X):
            self._alloc(2 * len(self.X))
        c = self.n
        x0, p0 = prior(start, ranges)
        self.X[c], self.P[c] = x0, np.diag(p0)
        self.time[c] = start_time_s
        self.fresh[c] = self.rest[c] = self.dead[c] = False
        self.counts[c] = 0
        self.R_enc[c] = encoder_noise(noise.encoder_sigma, track_m)
        self.R_imu[c] = np.diag([noise.accel_sigma**2, noise.gyro_sigma**2])
        self.Ht_enc[c] = encoder_ht(track_m)
        slot = self._next_slot
        self._next_slot += 1
        self.pend_n[c] = self.qn[c] = 0
        self.keep[c] = False
        self.model[c] = -1 if ranges is None else self._model_index(ranges)
        self.sqrts.append(GuardedSqrt())
        self.views.append(FilterView(self, slot))
        self.slot_of.append(slot)
        self.column[slot] = c
        self.n += 1
        return slot

    def _model_index(self, ranges: RangeModel) -> int:
        for i, m in enumerate(self.models):
            if m is ranges:
                return i
        self.models.append(ranges)
        return len(self.models) - 1

    def remove(self, slot: int) -> None:
        """Filter `slot` leaves (its view keeps its last state); the last filter moves into its column."""
        c = self.column[slot]
        self.views[c].snapshot()
        del self.column[slot]
        last = self.n - 1
        if c != last:
            for name in self._ARRAYS:
                arr = getattr(self, name)
                arr[c] = arr[last]
            lists: tuple[list[Any], ...] = (self.sqrts, self.views, self.slot_of)
            for lst in lists:
                lst[c] = lst[last]
            self.column[self.slot_of[c]] = c
        for lst in (self.sqrts, self.views, self.slot_of):
            lst.pop()
        self.diverged.pop(slot, None)
        self.n -= 1
        self._gone.add(slot)
        if len(self.verdict_log) > 1000:  # drop the verdicts of filters that have left
            gone = np.array(sorted(self._gone))
            log = [tuple(a[~np.isin(entry[0], gone)] for a in entry) for entry in self.verdict_log]
            self.verdict_log = [entry for entry in log if len(entry[0])]
            self._gone.clear()

    @property
    def slots(self) -> list[int]:
        """The filters, in the column order `process` expects."""
        return list(self.slot_of)

    def view(self, slot: int) -> FilterView:
        """Filter `slot` as an estimator: pose, velocity, gyro_bias, x, P, range_counts, range_verdicts, sqrt."""
        return self.views[self.column[slot]]

    @property
    def poses(self) -> np.ndarray:
        """Every filter's (x, y, θ), (K, 3), in column order."""
        return self.X[: self.n, [IX, IY, ITH]]

    # -- the epochs ----------------------------------------------------------------------
    def process(self, batch: ReadingBatch, slots: Iterable[int] | None = None) -> None:
        """Feed each filter its column of `batch` (the filters of `slots`, or all in column order)."""
        cols = slice(0, self.n) if slots is None else np.array([self.column[s] for s in slots], dtype=np.intp)
        idx = np.arange(self.n)[cols]
        self._ordered = slots is None  # then idx, and every subset of it, is ascending
        number = self._batch_no
        self._batch_no += 1
        self._batches[number] = batch
        settles = settles_of(batch)
        direct = np.zeros(batch.encoder_mask.shape[1], dtype=bool)
        with np.errstate(invalid="ignore"):
            for j in range(batch.ticks):
                self._tick(batch, number, j, idx, settles[j], direct)
        n = self.n
        live = set(np.unique(self.pend[:n, :, 0][np.arange(self.pend.shape[1]) < self.pend_n[:n, None]]).tolist())
        self._batches = {k: b for k, b in self._batches.items() if k in live}
        bad = ~(np.isfinite(self.X[idx]).all(axis=1) & np.isfinite(self.P[idx]).all(axis=(1, 2)))
        for c in idx[bad | self.dead[idx]].tolist():
            self.dead[c] = True
            err = self.sqrts[c].error
            self.diverged.setdefault(self.slot_of[c], err or ValueError("non-finite state or covariance"))

    def _tick(
        self, b: ReadingBatch, number: int, j: int, idx: np.ndarray, settles: np.ndarray, direct: np.ndarray
    ) -> None:
        """Tick j of `b` (batch `number`) for the filters in columns `idx` (row r of `b` is column idx[r]).

        `_UkfFusion._group` on arrays: encoders at rest after encoders at rest replay the pending epochs first;
        encoders moving drop the saved state; an epoch without encoders is pending while a state is saved.

        `settles[r]`: row r's next encoder reading in `b` is at rest, so its pending epochs would be replayed with
        zero-velocity updates when it comes; a filter with a saved state replays them now instead, and its epochs
        up to that reading get their zero-velocity update at once (`direct[r]`): the same epochs, in the same
        order, from the same state, as the replay would do, without the epochs it would throw away."""
        enc_m, imu_m, son_m = b.encoder_mask[j], b.imu_mask[j], b.sonar_mask[j]
        active = (enc_m | imu_m | son_m) & ~self.dead[idx]
        if not active.any():
            return
        rows = np.flatnonzero(active)
        cols = idx[rows]
        enc = b.encoder[j, rows]
        has_enc = enc_m[rows]
        at_rest = has_enc & (enc[:, 0] == 0.0) & (enc[:, 1] == 0.0)
        early = ~has_enc & settles[rows] & self.rest[cols]
        replay = (at_rest | early) & self.rest[cols]
        if replay.any():
            self._replay(cols[replay])
            if early.any():
                self.rest[cols[early]] = False  # its pending epochs are done; the next ones go straight
                self.pend_n[cols[early]] = 0
                direct[rows[early]] = True
        zupt = at_rest | (direct[rows] & ~has_enc)
        U = b.sonar_unit.shape[2]
        ep = Epoch(cols, b.time_s(j)[rows], b.imu[j, rows], imu_m[rows], enc, has_enc & ~at_rest, zupt,
                    b.sonar_unit[j, rows], b.sonar_echo[j, rows], b.sonar_range[j, rows],
                    son_m[rows] if U else np.zeros(len(rows), dtype=bool))  # fmt: skip
        self._epoch(ep)
        self.pend_n[cols[has_enc]] = 0
        direct[rows[has_enc]] = False
        waiting = ~has_enc & self.rest[cols]
        if waiting.any():
            w = cols[waiting]
            if self.pend_n[w].max() == self.pend.shape[1]:  # more epochs between encoder readings than it holds
                self.pend = np.concatenate((self.pend, np.zeros_like(self.pend)), axis=1)
            self.pend[w, self.pend_n[w]] = np.stack((np.full(len(w), number), np.full(len(w), j), rows[waiting]), 1)
            self.pend_n[w] += 1
        self.rest[cols[has_enc & ~at_rest]] = False
        still = cols[at_rest]
        if len(still):
            self.rest[still] = True
            self.rX[still], self.rP[still] = self.X[still], self.P[still]
            self.rtime[still], self.rcounts[still] = self.time[still], self.counts[still]

    def _replay(self, cols: np.ndarray) -> None:
        """At rest since the last at-rest encoder reading: back to the state saved then, and its epochs again with
        zero-velocity updates (`_UkfFusion._group`)."""
        self.X[cols], self.P[cols], self.time[cols] = self.rX[cols], self.rP[cols], self.rtime[cols]
        self.counts[cols] = self.rcounts[cols]  # the replay counts its readings again
        self.fresh[cols] = False
        for i in range(int(self.pend_n[cols].max())):
            c = cols[self.pend_n[cols] > i]
            self._epoch(pending_epoch(c, self.pend[c, i], self._batches))

    def _ix(self, cols: np.ndarray) -> slice | np.ndarray:
        """Columns `cols` (ascending) as a slice when they are consecutive: views instead of copies."""
        if self._ordered and len(cols) and cols[-1] - cols[0] == len(cols) - 1:
            return slice(int(cols[0]), int(cols[-1]) + 1)
        return cols

    def _epoch(self, ep: Epoch) -> None:
        """Predict every filter of the epoch to its time, gate its ranges, and update it with its readings."""
        e = ep.e
        dt = ep.t - self.time[self._ix(e)]
        ahead = dt > 0
        if ahead.all():
            p, t = e, ep.t
        else:
            p, t, dt = e[ahead], ep.t[ahead], dt[ahead]
        if len(p):
            sq = Sqrts(self.sqrts, p)
            ix = self._ix(p)
            Q = core.process_noise(Q_RATE, self._q_dt(ix, dt))
            X, P = core.predict(self.X[ix], self.P[ix], dt[:, None], Q, sq)
            self.X[ix], self.P[ix], self.time[ix] = X, P, t
            self.sig[ix] = core.sigma_points(X, P, sq)
            self.fresh[ix] = True
        n_ok = np.zeros(len(e), dtype=np.int64)
        gate: Gated | None = None
        sonar = ep.son_m & (self.model[e] >= 0)
        linear = ep.imu_m | ep.enc_m | ep.rest
        self._refresh(e[linear | sonar])
        if sonar.any():
            gate = self._gate(ep, np.flatnonzero(sonar))
            n_ok[sonar] = gate.passed
        # one stacked update per layout: (encoders moving, IMU, rest, gated ranges)
        key = ep.enc_m * 1 + ep.imu_m * 2 + ep.rest * 4 + n_ok * 8
        for k in np.unique(key[key > 0]).tolist():
            g = np.flatnonzero(key == k)
            self._update(ep, g, k, gate)

    def _q_dt(self, ix: slice | np.ndarray, dt: FloatArray) -> FloatArray:
        """The dt each filter's Q·dt is made of. `RoverUKF.predict` caches Q by dt rounded to the nanosecond, so
        a dt a float neighbour of one seen before gets that one's Q (the cache keeps 64, then starts again);
        the batch keeps each filter's cache as arrays, so that its Q, and its bits, are the single filter's."""
        keys = np.round(dt * 1e9)
        qkey, qdt, qn = self.qkey[ix], self.qdt[ix], self.qn[ix]
        match = (qkey == keys[:, None]) & (np.arange(_Q_ENTRIES) < qn[:, None])
        found = match.any(axis=1)
        used = np.where(found, qdt[np.arange(len(dt)), match.argmax(axis=1)], dt)
        miss = np.flatnonzero(~found)
        if len(miss):
            at = np.where(qn[miss] > 64, 0, qn[miss])  # a full cache is cleared first
            qkey[miss, at], qdt[miss, at], qn[miss] = keys[miss], dt[miss], at + 1
            if not isinstance(ix, slice):
                self.qkey[ix], self.qdt[ix], self.qn[ix] = qkey, qdt, qn
        return used

    def _refresh(self, cols: np.ndarray) -> None:
        """The sigma points of the current (x, P) for filters whose points are stale (`current_sigmas`)."""
        stale = cols[~self.fresh[cols]]
        if len(stale):
            self.sig[stale] = core.sigma_points(self.X[stale], self.P[stale], Sqrts(self.sqrts, stale))
            self.fresh[stale] = True

    def _gate(self, ep: Epoch, s: np.ndarray) -> Gated:
        """The gate of the epoch's filters at positions `s`, counted (and logged, for filters that keep verdicts)."""
        e = ep.e[s]
        U = ep.unit.shape[1]
        out = Gated(np.full(len(ep.e), -1), np.zeros(len(s), dtype=np.int64), np.zeros((len(s), N_SIGMA, U)),
                     np.zeros((len(s), U)), np.ones((len(s), U)))  # fmt: skip
        out.at[s] = np.arange(len(s))
        verdict = np.zeros((len(s), U), dtype=np.int64)
        models = self.model[e]
        for i in np.unique(models).tolist():
            g = np.flatnonzero(models == i)
            rb = gate_batch(
                self.models[i], self.sig[e[g]], ep.unit[s[g]], ep.echo[s[g]], ep.rng[s[g]], core.WM, core.WC
            )
            out.passed[g], out.h[g], out.z[g], out.r[g], verdict[g] = rb.passed, rb.h, rb.z, rb.r, rb.verdict
        for code in range(4):
            self.counts[e, code] += (verdict == code).sum(axis=1)
        keep = self.keep[e]
        if keep.any():
            slots = np.array(self.slot_of)[e[keep]]
            self.verdict_log.append((slots, ep.t[s[keep]], ep.unit[s[keep]], verdict[keep]))
        return out

    def _update(self, ep: Epoch, g: np.ndarray | slice, key: int, gate: Gated | None) -> None:
        """One stacked update of the epoch's filters at positions `g`, which share measurement layout `key`."""
        c = self._ix(ep.e[g])
        if len(g) == len(ep.e):  # type: ignore[arg-type]  # g is the index array until here
            g = slice(None)
        sig = self.sig[c]
        hs, zs, Rs = [], [], []
        if key & 1:
            hs.append(sig @ self.Ht_enc[c])
            zs.append(ep.enc[g])
            Rs.append(self.R_enc[c])
        if key & 2:
            hs.append(sig @ HT_IMU)
            zs.append(ep.imu[g])
            Rs.append(self.R_imu[c])
        if key & 4:
            hs.append(sig @ HT_REST)
            zs.append(np.zeros((len(sig), 3)))
            Rs.append(np.broadcast_to(_R_REST, (len(sig), 3, 3)))
        n = key >> 3
        if n:
            assert gate is not None
            at = gate.at[g]
            hs.append(gate.h[at, :, :n])
            zs.append(gate.z[at, :n])
            Rs.append(diag(gate.r[at, :n]))
        if len(hs) == 1:
            sigmas_h, z, R = hs[0], zs[0], Rs[0]
        else:
            sigmas_h, z, R = np.concatenate(hs, axis=2), np.concatenate(zs, axis=1), block_diag(Rs)
        X, P = core.update(self.X[c], self.P[c], sig, sigmas_h, z, R, centre_in_S=not n)
        self.X[c], self.P[c] = X, P
        self.fresh[c] = False
