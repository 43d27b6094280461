"""The filter's model, shared by every UKF here: state layout, noise, process and measurement models, Merwe weights,
and the robust square root (Cholesky, then jitter, then eigen).

Nothing here imports filterpy or scipy: the fast filters (`dnpl.fusion.fast`, `dnpl.fusion.batch`) start without
them, and only the filterpy reference (`dnpl.fusion.ukf`) pays for their import.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Literal, cast

import numpy as np
from numpy.linalg import _umath_linalg

from dnpl.geometry import wrap_angle

if TYPE_CHECKING:
    from dnpl.geometry import FloatArray

# State vector: position x, y (m), heading θ (rad), speed v (m/s), yaw rate ω (rad/s),
# acceleration a along body x (m/s²), gyro bias b (rad/s).
IX, IY, ITH, IV, IW, IA, IB = range(7)
DIM_X = 7

# Process noise spectral densities (variance per second) of a constant-acceleration,
# constant-turn-rate model: Q = diag(Q_RATE)·dt. Every state gets Q > 0 (Cholesky health).
# a and ω must follow the wheels' 0.15 s lag (a jumps by ~1.3 m/s² at a 0.2 m/s step).
Q_RATE = np.array([1e-6, 1e-6, 1e-7, 1e-3, 0.5, 20.0, 1e-8])
# Initial uncertainty about the nominal start (the estimator cannot observe start_noise).
P0_DIAG = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-2, 0.005**2])
# Skid-steer wheels say little reliable about rotation: an extra N(0, 0.3²) (rad/s)² on the
# yaw rate implied by the encoders (the antisymmetric direction of R), so the gyro leads
# and turn skid barely leaks into the gyro-bias state.
ENCODER_YAW_SIGMA_RADPS = 0.3
# Zero-velocity update when both encoders read an exact 0 (wheels at rest): v, ω, a ≈ 0.
ZUPT_SIGMA = np.array([0.002, 0.002, 0.05])
# Merwe sigma points: α = 0.3 keeps W0 = λ/(n+λ) ≈ −10 (α = 1e-3 would give −10⁶).
ALPHA, BETA, KAPPA = 0.3, 2.0, 0.0
N_SIGMA = 2 * DIM_X + 1


def merwe_weights(
    n: int = DIM_X, alpha: float = ALPHA, beta: float = BETA, kappa: float = KAPPA
) -> tuple[FloatArray, FloatArray, float]:
    """(Wm, Wc, n + λ) of Merwe's scaled sigma points, computed as filterpy's MerweScaledSigmaPoints does."""
    lambda_ = alpha**2 * (n + kappa) - n
    c = 0.5 / (n + lambda_)
    Wm = np.full(2 * n + 1, c)
    Wc = np.full(2 * n + 1, c)
    Wc[0] = lambda_ / (n + lambda_) + (1 - alpha**2 + beta)
    Wm[0] = lambda_ / (n + lambda_)
    return Wm, Wc, lambda_ + n


_TWO_PI = 2.0 * np.pi
_WRAP_FAST_MIN = 64  # elements from which checking for the fast path pays (its two reductions cost ~2 µs)


def wrap(a: FloatArray) -> FloatArray:
    """Angles (rad, scalar or array) wrapped to (−π, π]: π − ((π − a) mod 2π).

    When every π − a already lies in [0, 2π) the remainder is that number itself (fmod is exact), so a large
    array skips numpy's slow float remainder: the same bits (tests/test_fusion_fast.py checks the edges)."""
    t = np.pi - a
    if getattr(t, "size", 0) >= _WRAP_FAST_MIN and t.min() >= 0.0 and t.max() < _TWO_PI:  # NaN: not taken
        return np.pi - t
    return np.pi - np.mod(t, _TWO_PI)


def residual_x(a: FloatArray, b: FloatArray) -> FloatArray:
    """State difference a − b (rows or single vectors) with the heading difference wrapped."""
    d = np.subtract(a, b)
    d[..., ITH] = wrap(d[..., ITH])
    return d


def state_add(x: FloatArray, dx: FloatArray) -> FloatArray:
    """State x + dx with the heading wrapped."""
    s = np.add(x, dx)
    if s.ndim == 1:
        s[ITH] = wrap_angle(float(s[ITH]))
    else:
        s[:, ITH] = wrap(s[:, ITH])
    return s


def state_mean(sigmas: FloatArray, Wm: FloatArray) -> FloatArray:
    """Weighted mean of sigma points; headings averaged as offsets from sigma point 0."""
    m = Wm @ sigmas
    th0 = sigmas[0, ITH]
    m[ITH] = wrap_angle(th0 + float(Wm @ wrap(sigmas[:, ITH] - th0)))
    return m


def process_model(s: FloatArray, dt: float | FloatArray) -> FloatArray:
    """Propagate state rows `s` by `dt` s: constant a and ω, motion along the mid-step heading.

    `s` may carry leading axes (filters × sigma points) with `dt` broadcast against them (one dt per
    filter: shape (K, 1)). Sigma-point headings are left unwrapped (every difference and mean wraps),
    saving a wrap per call; a single state vector is wrapped.
    """
    out = s.copy()
    th, v, w, a = s[..., ITH], s[..., IV], s[..., IW], s[..., IA]
    dist = v * dt + 0.5 * a * dt * dt
    thm = th + 0.5 * w * dt
    out[..., IX] += dist * np.cos(thm)
    out[..., IY] += dist * np.sin(thm)
    out[..., ITH] = th + w * dt
    if out.ndim == 1:
        out[ITH] = wrap_angle(float(out[ITH]))
    out[..., IV] = v + a * dt
    return out


# Measurement models, vectorised over sigma-point rows (each happens to be linear: z = H s,
# applied as s @ Hᵀ). None of them measures an angle.
def _rows(*rows: dict[int, float]) -> FloatArray:
    H = np.zeros((len(rows), DIM_X))
    for i, row in enumerate(rows):
        for j, c in row.items():
            H[i, j] = c
    return np.ascontiguousarray(H.T)


HT_IMU = _rows({IA: 1.0}, {IW: 1.0, IB: 1.0})
HT_REST = _rows({IV: 1.0}, {IW: 1.0}, {IA: 1.0})


def encoder_model(track_m: float) -> Callable[[FloatArray], FloatArray]:
    """h of the wheel encoders: surface speeds (v_l, v_r) = (v − ω·b/2, v + ω·b/2) m/s, b = `track_m`.

    The track is a parameter of the filter (the robot's geometry), given by whoever knows the robot.
    """
    ht = encoder_ht(track_m)

    def h_encoders(s: FloatArray) -> FloatArray:
        return s @ ht

    return h_encoders


def encoder_ht(track_m: float) -> FloatArray:
    """Hᵀ (7 × 2) of the wheel encoders (see `encoder_model`)."""
    return _rows({IV: 1.0, IW: -0.5 * track_m}, {IV: 1.0, IW: 0.5 * track_m})


def h_imu(s: FloatArray) -> FloatArray:
    """Accelerometer a (m/s², body x; no centripetal part at the rotation centre) and gyro ω + bias (rad/s)."""
    return s @ HT_IMU


def h_rest(s: FloatArray) -> FloatArray:
    """Zero-velocity pseudo-measurement of (v, ω, a)."""
    return s @ HT_REST


def encoder_noise(encoder_sigma: float, track_m: float) -> FloatArray:
    """R (2 × 2) of the wheel encoders: each wheel's σ² plus the skid-steer yaw term (ENCODER_YAW_SIGMA_RADPS)."""
    se2 = encoder_sigma**2
    yaw2 = (ENCODER_YAW_SIGMA_RADPS * 0.5 * track_m) ** 2
    return np.array([[se2 + yaw2, -yaw2], [-yaw2, se2 + yaw2]])


def _cholesky_up_via_lower(M: FloatArray) -> FloatArray:
    return np.swapaxes(_umath_linalg.cholesky_lo(np.swapaxes(M, -1, -2)), -1, -2)


# U with UᵀU = M from M's upper triangle, on one matrix or a stack, NaN where M is not positive definite (and
# numpy's "invalid" floating-point flag raised: call it under np.errstate(invalid="ignore")). numpy ≥ 2.0's
# gufunc runs LAPACK's potrf on the upper triangle, as scipy's dpotrf(lower=0) does, with the same bits; older
# numpy factors the transpose from below (the same matrix, last bits may differ).
cholesky_up_raw: Callable[[FloatArray], FloatArray] = getattr(_umath_linalg, "cholesky_up", _cholesky_up_via_lower)


def cholesky_upper(M: FloatArray) -> FloatArray | None:
    """U with UᵀU = M from the upper triangle of M (LAPACK potrf's rule), or None when M is not positive definite."""
    with np.errstate(invalid="ignore"):
        U = cholesky_up_raw(M)
    return None if np.isnan(U[..., -1, -1]).any() else U


def fallback_sqrt(M: FloatArray) -> tuple[FloatArray, Literal["jitter", "eigen"]]:
    """The square root of a matrix Cholesky refused: (U, "jitter" | "eigen") with UᵀU ≈ M.

    M is symmetrized, then factored with a growing jitter ε·I (ε = 1e-12 × the mean diagonal, ×1000 per try,
    three tries); when all fail, an eigendecomposition with the negative eigenvalues clipped to 0.
    """
    M = 0.5 * (M + M.T)
    eps = 1e-12 * max(float(np.trace(M)) / len(M), 1e-12)
    eye = np.eye(len(M))
    for _ in range(3):
        try:
            return cast("FloatArray", np.linalg.cholesky(M + eps * eye).T), "jitter"  # numpy: floating[Any]
        except np.linalg.LinAlgError:
            eps *= 1000.0
    w, V = np.linalg.eigh(M)
    return (V * np.sqrt(np.clip(w, 0.0, None))).T, "eigen"


class RobustSqrt:
    """Upper-triangular-style square root U with UᵀU = M: Cholesky, then jitter, then eigen (counted).

    `first` is the Cholesky tried first (U or None); the filterpy reference passes LAPACK's potrf.
    """

    def __init__(self, first: Callable[[FloatArray], FloatArray | None] = cholesky_upper) -> None:
        self.jitter_count = 0
        self.eigen_count = 0
        self._first = first

    def __call__(self, M: FloatArray) -> FloatArray:
        U = self._first(M)
        if U is not None:
            return U
        return self.fallback(M)

    def fallback(self, M: FloatArray) -> FloatArray:
        """The jitter or eigen square root of M, counted."""
        U, kind = fallback_sqrt(M)
        if kind == "jitter":
            self.jitter_count += 1
        else:
            self.eigen_count += 1
        return U
