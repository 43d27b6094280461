"""The UKF's steps on a stack of K filters: sigma points, predict, the update of one measurement layout.

Arrays: states X (K, 7), covariances P (K, 7, 7), sigma points (K, 15, 7), predicted measurements (K, 15, m),
measurements z (K, m), noise R (K, m, m). Every step does, for each filter, the operations of the filterpy
reference (`dnpl.fusion.ukf.RoverUKF`) in the reference's order and with the reference's shapes: Merwe points
x ± rows of U with UᵀU = (n + λ)P (LAPACK's potrf on P's upper triangle), the process model on every point,
the unscented mean (headings as offsets from point 0), the sum of weighted outer products plus Q·dt, and the
update's sums, gain and P − K S Kᵀ. numpy runs a stacked matmul, Cholesky or inverse as the same BLAS/LAPACK
call per filter, so a filter's numbers do not depend on the others in its stack, nor on K (the tests check the
bits); that is why nothing here sums over a differently shaped array than the reference does (a dot product is
`matmul((K, 1, n), (n,))`, not a (K, n) @ (n,) matrix-vector product, whose rows BLAS may sum in another order).

Call these under `np.errstate(invalid="ignore")`: a Cholesky that fails leaves NaN (and the "invalid" flag),
and the filter's fallback (jitter, then eigen: `dnpl.fusion.model.RobustSqrt`) takes over for that filter only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, SupportsIndex

import numpy as np
from numpy.linalg import _umath_linalg

from dnpl.fusion.model import DIM_X, ITH, N_SIGMA, RobustSqrt, cholesky_up_raw, merwe_weights, process_model, wrap

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from dnpl.geometry import FloatArray

WM, WC, SCALE = merwe_weights()  # Merwe weights (15,) and n + λ
_EYE_DIAG = np.arange(DIM_X) * (DIM_X + 1)  # flat indices of a 7 × 7 matrix's diagonal


class SqrtsByFilter(Protocol):
    """The filters' square roots by position in the stack (a list, or `dnpl.fusion.batch_parts.Sqrts`)."""

    def __getitem__(self, k: SupportsIndex, /) -> RobustSqrt: ...


def sigma_points(X: FloatArray, P: FloatArray, sqrts: SqrtsByFilter) -> FloatArray:
    """The sigma points (K, 15, 7) of K filters, or (15, 7) of one (X (7,), P (7, 7)); a filter whose Cholesky
    fails gets its `sqrts[k]`'s fallback."""
    M = SCALE * P
    U = cholesky_up_raw(M)
    failed = np.isnan(U[..., -1, -1])
    if failed.any():
        if U.ndim == 2:
            U = sqrts[0].fallback(M)
        else:
            for k in np.flatnonzero(failed):
                U[k] = sqrts[k].fallback(M[k])
    # x + 0, x + rows of U, x − rows of U (x + (−u) is x − u to the bit); headings stay unwrapped (differences
    # and means wrap them).
    out = np.empty((*U.shape[:-2], N_SIGMA, DIM_X))
    x = X[..., None, :]
    np.add(X, 0.0, out=out[..., 0, :])
    np.add(x, U, out=out[..., 1 : DIM_X + 1, :])
    np.subtract(x, U, out=out[..., DIM_X + 1 :, :])
    return out


def process_noise(Q_rate: FloatArray, dt: ArrayLike) -> FloatArray:
    """Q = diag(Q_rate·dt) for each filter's dt (K,): (K, 7, 7)."""
    dt = np.asarray(dt, dtype=float)
    Q = np.zeros((len(dt), DIM_X * DIM_X))
    Q[:, _EYE_DIAG] = Q_rate * dt[:, None]
    return Q.reshape(len(dt), DIM_X, DIM_X)


def predict(
    X: FloatArray, P: FloatArray, dt: float | FloatArray, Q: FloatArray, sqrts: SqrtsByFilter
) -> tuple[FloatArray, FloatArray]:
    """(X, P) propagated by dt (a float, or (K, 1) per filter) through the process model, plus Q (K, 7, 7).

    One filter's X (7,), P (7, 7) and Q (7, 7) work too (the single filter), with the same numbers."""
    if np.ndim(dt) == 2:  # (K, 1) → (K, 15): the model's columns (K, 15) then run as one loop each, not K of 15
        dt = np.repeat(dt, N_SIGMA, axis=1)
    f = process_model(sigma_points(X, P, sqrts), dt)
    m = WM @ f
    th0 = f[..., 0, ITH]
    d = wrap(f[..., ITH] - th0[..., None])
    m[..., ITH] = wrap(th0 + np.matmul(d[..., None, :], WM)[..., 0])
    y = f - m[..., None, :]
    y[..., ITH] = wrap(y[..., ITH])
    return m, (np.swapaxes(y, -1, -2) * WC) @ y + Q


def inverse(S: FloatArray) -> FloatArray:
    """Inverses of small symmetric positive definite matrices (..., m, m): the closed form for 2 × 2, else LAPACK."""
    if S.shape[-2:] != (2, 2):
        inv: FloatArray = _umath_linalg.inv(S)
        return inv
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    out = np.empty_like(S)
    out[..., 0, 0] = d
    out[..., 0, 1] = -b
    out[..., 1, 0] = -c
    out[..., 1, 1] = a
    return out / det[..., None, None]


def update(
    X: FloatArray,
    P: FloatArray,
    sig: FloatArray,
    sigmas_h: FloatArray,
    z: FloatArray,
    R: FloatArray,
    centre_in_S: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """(X, P) after one update of every filter with z (K, m), R (K, m, m) and `sigmas_h` = h(sig) (K, 15, m);
    or of one filter (no K axis anywhere).

    centre_in_S=False leaves the centre point's term out of the innovation covariance S (the sonar's
    non-linear range: see `RoverUKF.update`).
    """
    zp = WM @ sigmas_h
    dz = sigmas_h - zp[..., None, :]
    if centre_in_S:
        S = (np.swapaxes(dz, -1, -2) * WC) @ dz + R
    else:
        S = (np.swapaxes(dz[..., 1:, :], -1, -2) * WC[1:]) @ dz[..., 1:, :] + R
    dx = sig - X[..., None, :]
    dx[..., ITH] = wrap(dx[..., ITH])
    K = ((np.swapaxes(dx, -1, -2) * WC) @ dz) @ inverse(S)
    X = X + (K @ (z - zp)[..., None])[..., 0]
    X[..., ITH] = wrap(X[..., ITH])
    P = P - K @ S @ np.swapaxes(K, -1, -2)
    return X, 0.5 * (P + np.swapaxes(P, -1, -2))
