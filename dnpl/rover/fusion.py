"""Pose estimation from the rover's readings: a filterpy UKF (encoders + IMU) and encoder dead reckoning."""

from __future__ import annotations

import math
from typing import Iterable, Protocol

import numpy as np
from scipy.linalg.lapack import dpotrf
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from dnpl.errors import DnplRuntimeError
from dnpl.rover.robot import EFFECTIVE_TRACK_M
from dnpl.rover.scene import Pose, wrap_angle
from dnpl.rover.sensors import EncoderReading, ImuReading, Reading, SensorNoise

# State vector: position x, y (m), heading θ (rad), speed v (m/s), yaw rate ω (rad/s),
# acceleration a along body x (m/s²), gyro bias b (rad/s).
IX, IY, ITH, IV, IW, IA, IB = range(7)
DIM_X = 7
HALF_TRACK_M = 0.5 * EFFECTIVE_TRACK_M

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


class FusionDivergedError(DnplRuntimeError):
    """The filter's state or covariance became non-finite."""


def wrap(a):
    """Angles (rad, scalar or array) wrapped to (−π, π]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def residual_x(a, b):
    """State difference a − b (rows or single vectors) with the heading difference wrapped."""
    d = np.subtract(a, b)
    d[..., ITH] = wrap(d[..., ITH])
    return d


def state_add(x, dx):
    """State x + dx with the heading wrapped."""
    s = np.add(x, dx)
    if s.ndim == 1:
        s[ITH] = wrap_angle(float(s[ITH]))
    else:
        s[:, ITH] = wrap(s[:, ITH])
    return s


def state_mean(sigmas, Wm):
    """Weighted mean of sigma points; headings averaged as offsets from sigma point 0."""
    m = Wm @ sigmas
    th0 = sigmas[0, ITH]
    m[ITH] = wrap_angle(th0 + float(Wm @ wrap(sigmas[:, ITH] - th0)))
    return m


def process_model(s, dt):
    """Propagate state rows `s` by `dt` s: constant a and ω, motion along the mid-step heading.

    Sigma-point headings are left unwrapped (every difference and mean wraps), saving a
    wrap per call; a single state vector is wrapped.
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
def _rows(*rows):
    H = np.zeros((len(rows), DIM_X))
    for i, row in enumerate(rows):
        for j, c in row.items():
            H[i, j] = c
    return np.ascontiguousarray(H.T)


_HT_ENCODERS = _rows({IV: 1.0, IW: -HALF_TRACK_M}, {IV: 1.0, IW: HALF_TRACK_M})
_HT_IMU = _rows({IA: 1.0}, {IW: 1.0, IB: 1.0})
_HT_REST = _rows({IV: 1.0}, {IW: 1.0}, {IA: 1.0})


def h_encoders(s):
    """Wheel surface speeds (v_l, v_r) = (v − ω·b/2, v + ω·b/2) m/s, b the effective track."""
    return s @ _HT_ENCODERS


def h_imu(s):
    """Accelerometer a (m/s², body x; no centripetal part at the rotation centre) and gyro ω + bias (rad/s)."""
    return s @ _HT_IMU


def h_rest(s):
    """Zero-velocity pseudo-measurement of (v, ω, a)."""
    return s @ _HT_REST


class RobustSqrt:
    """Upper-triangular-style square root U with UᵀU = M: Cholesky, then jitter, then eigen."""

    def __init__(self):
        self.jitter_count = 0
        self.eigen_count = 0

    def __call__(self, M):
        # LAPACK potrf reads only the upper triangle: the result is that of the symmetrized M.
        U, info = dpotrf(M, lower=0, clean=1)
        if info == 0:
            return U
        M = 0.5 * (M + M.T)
        eps = 1e-12 * max(float(np.trace(M)) / len(M), 1e-12)
        eye = np.eye(len(M))
        for _ in range(3):
            try:
                U = np.linalg.cholesky(M + eps * eye).T
                self.jitter_count += 1
                return U
            except np.linalg.LinAlgError:
                eps *= 1000.0
        self.eigen_count += 1
        w, V = np.linalg.eigh(M)
        return (V * np.sqrt(np.clip(w, 0.0, None))).T


class _SigmaPoints(MerweScaledSigmaPoints):
    """filterpy's Merwe points, generated in one vectorised step (same points, same weights)."""

    def sigma_points(self, x, P):
        n = self.n
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * P)
        # x ± rows of U; headings stay unwrapped (differences and means wrap them).
        return x + np.concatenate((np.zeros((1, n)), U, -U))


def unscented_transform(sigmas, Wm, Wc, noise_cov=None, mean_fn=None, residual_fn=None):
    """filterpy's unscented transform, vectorised for a residual function that takes rows."""
    x = Wm @ sigmas if mean_fn is None else mean_fn(sigmas, Wm)
    y = sigmas - x if residual_fn is None else residual_fn(sigmas, x)
    P = (y.T * Wc) @ y
    if noise_cov is not None:
        P = P + noise_cov
    return x, P


class RoverUKF(UnscentedKalmanFilter):
    """filterpy's UnscentedKalmanFilter with vectorised fx/hx and sigma points kept fresh.

    filterpy 2.0.0's update() reuses `sigmas_f` from predict(); a second update after one
    predict would use the prior's points. Here every update after another update first
    regenerates the sigma points from the current (x, P). R must be a full matrix.
    """

    def __init__(self, x0, P0, Q_rate, dt=0.02):
        self.sqrt = RobustSqrt()
        points = _SigmaPoints(DIM_X, ALPHA, BETA, KAPPA, sqrt_method=self.sqrt, subtract=residual_x)
        super().__init__(
            dim_x=DIM_X, dim_z=2, dt=dt, hx=h_imu, fx=process_model, points=points,
            sqrt_fn=self.sqrt, x_mean_fn=state_mean, residual_x=residual_x, state_add=state_add,
        )
        self.x = np.array(x0, dtype=float)
        self.P = np.array(P0, dtype=float)
        self.Q_rate = np.asarray(Q_rate, dtype=float)
        self._fresh = False  # do sigmas_f belong to the current (x, P)?
        self._Q_cache: dict[float, np.ndarray] = {}

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = (fx or self.fx)(sigmas, dt, **fx_args)

    def predict(self, dt=None, UT=None, fx=None, **fx_args):
        dt = self._dt if dt is None else dt
        key = round(dt * 1e9)  # the sensor clocks give a handful of distinct dt values
        Q = self._Q_cache.get(key)
        if Q is None:
            if len(self._Q_cache) > 64:
                self._Q_cache.clear()
            Q = self._Q_cache[key] = np.diag(self.Q_rate * dt)
        self.Q = Q
        super().predict(dt=dt, UT=UT or unscented_transform, fx=fx, **fx_args)
        self._fresh = True  # filterpy regenerated sigmas_f from the prior (x, P)

    def update(self, z, R=None, UT=None, hx=None, angle_mask=None, **hx_args):
        """One update with measurement z (m,), full R (m×m), vectorised hx; angle_mask wraps z parts."""
        if z is None:
            return super().update(None)
        R = self.R if R is None else np.asarray(R, dtype=float)
        z = np.asarray(z, dtype=float)
        if R.shape != (len(z), len(z)):
            raise ValueError(f"R must be a full {len(z)}×{len(z)} matrix, got shape {R.shape}")
        hx = hx or self.hx
        if not self._fresh:
            self.sigmas_f = self.points_fn.sigma_points(self.x, self.P)

        if angle_mask is None:
            residual_z = np.subtract
        else:
            def residual_z(a, b):
                d = np.subtract(a, b)
                d[..., angle_mask] = wrap(d[..., angle_mask])
                return d

        self.sigmas_h = hx(self.sigmas_f, **hx_args)
        if UT is None and angle_mask is None and self.z_mean is None:
            # the unscented transform inlined, keeping the residuals for the cross covariance
            zp = self.Wm @ self.sigmas_h
            dz = self.sigmas_h - zp
            self.S = (dz.T * self.Wc) @ dz + R
        else:
            zp, self.S = (UT or unscented_transform)(self.sigmas_h, self.Wm, self.Wc, R, self.z_mean, residual_z)
            dz = residual_z(self.sigmas_h, zp)
        self.SI = _inv(self.S)
        dx = self.residual_x(self.sigmas_f, self.x)
        Pxz = (dx.T * self.Wc) @ dz
        self.K = Pxz @ self.SI
        self.y = residual_z(z, zp)
        self.x = self.state_add(self.x, self.K @ self.y)
        P = self.P - self.K @ self.S @ self.K.T
        self.P = 0.5 * (P + P.T)
        self.z = z.copy()
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()
        self._log_likelihood = self._likelihood = self._mahalanobis = None
        self._fresh = False


class Estimator(Protocol):
    """What the engine uses: feed readings in time order, read the pose."""

    time_s: float

    def process(self, readings: Iterable[Reading]) -> None:
        """Consume readings (time-ordered, each newer than the last processed)."""

    @property
    def pose(self) -> Pose:
        """Estimated (x m, y m, θ rad in (−π, π])."""

    @property
    def velocity(self) -> tuple[float, float]:
        """Estimated forward speed (m/s) and yaw rate (rad/s)."""


class UkfEstimator:
    """Sensor fusion (paper §5, Sensor Fusion block): encoders + accelerometer + gyro in a UKF.

    Readings sharing a time stamp form one epoch: predict with the real dt to it, then one
    stacked update (block-diagonal R). Both encoders at an exact 0 replace the encoder
    update by a zero-velocity update (v, ω, a = 0), see `_group`.
    """

    def __init__(self, start: Pose, noise: SensorNoise, start_time_s: float = 0.0):
        x0 = np.zeros(DIM_X)
        x0[:3] = start
        x0[ITH] = wrap_angle(start[2])
        self.ukf = RoverUKF(x0, np.diag(P0_DIAG), Q_RATE)
        self.time_s = start_time_s
        se2 = noise.encoder_sigma**2
        yaw2 = (ENCODER_YAW_SIGMA_RADPS * HALF_TRACK_M) ** 2
        self.R_encoders = np.array([[se2 + yaw2, -yaw2], [-yaw2, se2 + yaw2]])
        self.R_imu = np.diag([noise.accel_sigma**2, noise.gyro_sigma**2])
        self.R_rest = np.diag(ZUPT_SIGMA**2)
        self._rest = None  # (x, P, time, IMU epochs since) saved at the last at-rest encoder reading

    def _epoch(self, t: float, group: list[Reading], rest: bool = False) -> None:
        """Predict to `t`, then one stacked update; `rest` adds a zero-velocity update."""
        dt = t - self.time_s
        if dt > 0:
            self.ukf.predict(dt=dt)
            self.time_s = t
        zs, Rs, hs = [], [], []
        for r in group:
            if type(r) is ImuReading:
                zs.append((r.accel_x, r.gyro_z))
                Rs.append(self.R_imu)
                hs.append(h_imu)
            elif type(r) is EncoderReading:
                if not _at_rest(r):
                    zs.append((r.v_left, r.v_right))
                    Rs.append(self.R_encoders)
                    hs.append(h_encoders)
            else:
                raise TypeError(f"unknown reading {r!r}")
        if rest:
            zs.append((0.0, 0.0, 0.0))
            Rs.append(self.R_rest)
            hs.append(h_rest)
        if len(zs) == 1:
            self.ukf.update(np.array(zs[0]), R=Rs[0], hx=hs[0])
        elif zs:
            self.ukf.update(np.concatenate(zs), R=block_diag(Rs), hx=_stacked(hs))

    def _group(self, t: float, group: list[Reading]) -> None:
        """Process one epoch; replay the IMU epochs since the last rest reading if still at rest.

        Both encoders at an exact 0 mean the wheels are at rest now. If they were at rest at
        the previous encoder reading too, they were at rest in between: the IMU-only epochs
        processed meanwhile are replayed from the saved state with zero-velocity updates, so
        the gyro's bias, not the yaw rate, explains their gyro readings.
        """
        encoders = [r for r in group if type(r) is EncoderReading]
        if not encoders:
            self._epoch(t, group)
            if self._rest is not None:
                self._rest[3].append((t, group))
            return
        if not all(_at_rest(r) for r in encoders):
            self._rest = None
            self._epoch(t, group)
            return
        if self._rest is not None:
            x, P, time_s, pending = self._rest
            self.ukf.x, self.ukf.P, self.time_s = x, P, time_s
            self.ukf._fresh = False
            for tp, gp in pending:
                self._epoch(tp, gp, rest=True)
        self._epoch(t, group, rest=True)
        self._rest = (self.ukf.x.copy(), self.ukf.P.copy(), self.time_s, [])

    def process(self, readings: Iterable[Reading]) -> None:
        group: list[Reading] = []
        t = None
        for r in readings:
            if r.time_s != t and group:
                self._group(t, group)
                group = []
            t = r.time_s
            group.append(r)
        if group:
            self._group(t, group)
        x, P = self.ukf.x, self.ukf.P
        if not (np.isfinite(x).all() and np.isfinite(P).all()):
            raise FusionDivergedError("sensor fusion diverged (non-finite state or covariance)")

    @property
    def pose(self) -> Pose:
        x = self.ukf.x
        return (float(x[IX]), float(x[IY]), float(x[ITH]))

    @property
    def velocity(self) -> tuple[float, float]:
        x = self.ukf.x
        return (float(x[IV]), float(x[IW]))

    @property
    def gyro_bias(self) -> float:
        """Estimated gyro bias, rad/s."""
        return float(self.ukf.x[IB])

    @property
    def pose_covariance(self) -> np.ndarray:
        """3×3 covariance of (x, y, θ): m², m·rad, rad²."""
        return self.ukf.P[:3, :3].copy()


def _at_rest(r: EncoderReading) -> bool:
    """Both wheels read an exact 0 (slower than the SIP's 1 mm/s resolution)."""
    return r.v_left == 0.0 and r.v_right == 0.0


def _inv(S):
    """Inverse of a small symmetric positive definite matrix (closed form for 2×2)."""
    if S.shape == (2, 2):
        a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
        det = a * d - b * c
        return np.array([[d, -b], [-c, a]]) / det
    return np.linalg.inv(S)


def block_diag(blocks):
    """Block-diagonal matrix from square blocks."""
    n = sum(len(b) for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        k = len(b)
        out[i : i + k, i : i + k] = b
        i += k
    return out


def _stacked(hs):
    """One measurement function stacking the outputs of `hs`."""
    return lambda s: np.concatenate([h(s) for h in hs], axis=-1)


class DeadReckoning:
    """Encoder-only odometry (the `--no-fusion` comparison): integrates v and ω, ignores the IMU."""

    def __init__(self, start: Pose, start_time_s: float = 0.0, track_m: float = EFFECTIVE_TRACK_M):
        self.x, self.y, self.theta = float(start[0]), float(start[1]), wrap_angle(start[2])
        self.time_s = start_time_s
        self.track_m = track_m
        self._v = self._w = 0.0

    def process(self, readings: Iterable[Reading]) -> None:
        for r in readings:
            if type(r) is not EncoderReading:
                continue
            dt = r.time_s - self.time_s
            v = 0.5 * (r.v_left + r.v_right)
            w = (r.v_right - r.v_left) / self.track_m
            if dt > 0:  # each reading holds over the interval that ends at it
                thm = self.theta + 0.5 * w * dt
                self.x += v * dt * math.cos(thm)
                self.y += v * dt * math.sin(thm)
                self.theta = wrap_angle(self.theta + w * dt)
                self.time_s = r.time_s
            self._v, self._w = v, w

    @property
    def pose(self) -> Pose:
        return (self.x, self.y, self.theta)

    @property
    def velocity(self) -> tuple[float, float]:
        return (self._v, self._w)


def make_estimator(start: Pose, noise: SensorNoise, fusion: bool = True, start_time_s: float = 0.0):
    """The UKF (fusion=True) or dead reckoning (fusion=False), starting at `start`."""
    if fusion:
        return UkfEstimator(start, noise, start_time_s)
    return DeadReckoning(start, start_time_s)
