"""The parts of a `dnpl.fusion.batch.BatchUkf`: one epoch's readings for some filters (a pending one rebuilt from
its readings; which runs settle), the gate's outcome, the filters' guarded square roots, stacked block-diagonal
noise, and one filter seen as an estimator (`FilterView`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, SupportsIndex

import numpy as np

from dnpl.fusion.model import IB, ITH, IV, IW, IX, IY, RobustSqrt
from dnpl.fusion.ranges import VERDICTS, RangeCounts
from dnpl.geometry import Pose
from dnpl.readings import ReadingBatch

if TYPE_CHECKING:
    from dnpl.geometry import FloatArray

_COUNTS = ("accepted", "rejected", "no_echo", "unpredictable")


class GuardedSqrt(RobustSqrt):
    """A filter's square root in a batch: a fallback that raises (a non-finite matrix) fails this filter only."""

    error: Exception | None = None

    def fallback(self, M: FloatArray) -> FloatArray:
        try:
            return super().fallback(M)
        except Exception as exc:  # the filter has diverged; the others go on
            self.error = exc
            return np.full_like(M, np.nan)


class Sqrts:
    """The square roots of some filters, by position (what `core.sigma_points` asks for when a Cholesky fails)."""

    def __init__(self, sqrts: list[GuardedSqrt], cols: np.ndarray) -> None:
        self._sqrts, self._cols = sqrts, cols

    def __getitem__(self, k: SupportsIndex) -> GuardedSqrt:
        return self._sqrts[int(self._cols[k])]


@dataclass
class Epoch:
    """One epoch's readings for some filters (indices `e` into the process call's columns)."""

    e: np.ndarray
    t: np.ndarray
    imu: np.ndarray
    imu_m: np.ndarray
    enc: np.ndarray
    enc_m: np.ndarray  # moving encoders only (at rest: the zero-velocity update instead)
    rest: np.ndarray
    unit: np.ndarray
    echo: np.ndarray
    rng: np.ndarray
    son_m: np.ndarray


@dataclass
class Gated:
    """The gate's outcome for an epoch: `at` maps epoch positions to its rows (−1: not gated)."""

    at: np.ndarray  # epoch position → row of the gate's arrays (−1: not gated)
    passed: np.ndarray
    h: np.ndarray
    z: np.ndarray
    r: np.ndarray


def diag(v: FloatArray) -> FloatArray:
    """Diagonal matrices (K, m, m) of rows v (K, m)."""
    K, m = v.shape
    out = np.zeros((K, m, m))
    out[:, np.arange(m), np.arange(m)] = v
    return out


def block_diag(blocks: Sequence[FloatArray]) -> FloatArray:
    """Block-diagonal matrices (K, m, m) from stacks of square blocks."""
    K = len(blocks[0])
    m = sum(b.shape[1] for b in blocks)
    out = np.zeros((K, m, m))
    i = 0
    for b in blocks:
        k = b.shape[1]
        out[:, i : i + k, i : i + k] = b
        i += k
    return out


def pending_epoch(cols: np.ndarray, refs: np.ndarray, batches: dict[int, ReadingBatch]) -> Epoch:
    """The pending epochs `refs` ((batch number, tick, row) each, of `batches`) of the filters in `cols`, with a
    zero-velocity update."""
    parts = []
    for number in np.unique(refs[:, 0]).tolist():
        m = np.flatnonzero(refs[:, 0] == number)
        b, js, rs = batches[number], refs[m, 1], refs[m, 2]
        parts.append((m, b, js, rs))
    U = max(b.sonar_unit.shape[2] for _, b, _, _ in parts)
    K = len(cols)
    t, imu, imu_m = np.zeros(K), np.zeros((K, 2)), np.zeros(K, dtype=bool)
    unit, echo, rng, son_m = np.zeros((K, U), np.int64), np.zeros((K, U), bool), np.zeros((K, U)), np.zeros(K, bool)
    for m, b, js, rs in parts:
        t[m] = (b.tick0[rs] + js + 1) / b.rate_hz
        imu[m], imu_m[m] = b.imu[js, rs], b.imu_mask[js, rs]
        u = b.sonar_unit.shape[2]
        if u:
            unit[m, :u], echo[m, :u], rng[m, :u] = b.sonar_unit[js, rs], b.sonar_echo[js, rs], b.sonar_range[js, rs]
            son_m[m] = b.sonar_mask[js, rs]
    none = np.zeros(K, dtype=bool)
    return Epoch(cols, t, imu, imu_m, np.zeros((K, 2)), none, ~none, unit, echo, rng, son_m)


def settles_of(b: ReadingBatch) -> np.ndarray:
    """(ticks, K): whether each run's next encoder reading after that tick, within `b`, reads both wheels at rest."""
    rest: np.ndarray = b.encoder_mask & (b.encoder[..., 0] == 0.0) & (b.encoder[..., 1] == 0.0)
    out = np.zeros_like(rest)
    for j in range(b.ticks - 2, -1, -1):
        out[j] = np.where(b.encoder_mask[j + 1], rest[j + 1], out[j + 1])
    return out


class _Filters(Protocol):
    """What a `FilterView` reads of its `dnpl.fusion.batch.BatchUkf` (which imports this module)."""

    X: np.ndarray
    P: np.ndarray
    time: np.ndarray
    counts: np.ndarray
    keep: np.ndarray
    column: dict[int, int]
    sqrts: list[GuardedSqrt]
    verdict_log: list[tuple[np.ndarray, ...]]


class FilterView:
    """One filter of a `BatchUkf`, read as an estimator (`UkfEstimator`'s attributes)."""

    def __init__(self, batch: _Filters, slot: int) -> None:
        self._batch = batch
        self.slot = slot
        # the filter's state when it left the batch: x, P, time, range counts, square root, verdicts
        self._final: (
            tuple[FloatArray, FloatArray, float, list[int], GuardedSqrt, dict[tuple[float, int], str] | None] | None
        ) = None

    def _col(self) -> int:
        return self._batch.column[self.slot]

    def snapshot(self) -> None:
        """Keep the filter's state in the view (it is leaving the batch)."""
        b, c = self._batch, self._col()
        self._final = (
            b.X[c].copy(),
            b.P[c].copy(),
            float(b.time[c]),
            b.counts[c].tolist(),
            b.sqrts[c],
            self.range_verdicts,
        )

    @property
    def x(self) -> FloatArray:
        return self._final[0] if self._final else self._batch.X[self._col()]

    @property
    def P(self) -> FloatArray:
        return self._final[1] if self._final else self._batch.P[self._col()]

    @property
    def time_s(self) -> float:
        return self._final[2] if self._final else float(self._batch.time[self._col()])

    @property
    def range_counts(self) -> RangeCounts:
        counts = self._final[3] if self._final else self._batch.counts[self._col()].tolist()
        return RangeCounts(**dict(zip(_COUNTS, counts)))

    @property
    def sqrt(self) -> RobustSqrt:
        """The counted square root (jitter_count, eigen_count)."""
        return self._final[4] if self._final else self._batch.sqrts[self._col()]

    @property
    def range_verdicts(self) -> dict[tuple[float, int], str] | None:
        """(time, unit) → what the gate made of that reading, as `UkfEstimator.range_verdicts` (None unless kept)."""
        if self._final:
            return self._final[5]
        b = self._batch
        if not b.keep[self._col()]:
            return None
        out: dict[tuple[float, int], str] = {}
        for slots, times, units, codes in b.verdict_log:
            for i in np.flatnonzero(slots == self.slot).tolist():
                t = float(times[i])
                for unit, code in zip(units[i].tolist(), codes[i].tolist()):
                    out[(t, unit)] = VERDICTS[code]
        return out

    @range_verdicts.setter
    def range_verdicts(self, value: dict[tuple[float, int], str] | None) -> None:
        """Assign a dict (its contents are not used) to start keeping the verdicts, None to stop."""
        self._batch.keep[self._col()] = value is not None

    @property
    def pose(self) -> Pose:
        x = self.x.tolist()
        return (x[IX], x[IY], x[ITH])

    @property
    def velocity(self) -> tuple[float, float]:
        x = self.x.tolist()
        return (x[IV], x[IW])

    @property
    def gyro_bias(self) -> float:
        """Estimated gyro bias, rad/s."""
        return float(self.x[IB])
