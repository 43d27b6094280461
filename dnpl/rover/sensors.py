"""The rover's sensors: the paper's noise table, sample rates, and the time-stamped reading types."""

from __future__ import annotations

import math
from dataclasses import dataclass

# Paper §5, Table "Used sensors and its variances". The printed units (m/s, m/s², rad/s) do not
# fit variances; by default we take the paper's word ("variance"), `noise_as_std=True` reads the
# same numbers as standard deviations (CLI `--noise-as std`).
ENCODER_TABLE_VALUE = 0.002  # v_l, v_r: wheel surface speed, (m/s)² as a variance
ACCEL_TABLE_VALUE = 0.25  # a: acceleration along body x, (m/s²)² as a variance
GYRO_TABLE_VALUE = 0.00017  # ω: yaw rate, (rad/s)² as a variance

# Sample rates. The P3-AT's microcontroller sends one SIP (with wheel velocities) every 100 ms.
# The IMU (imu3000 gyro, kxtf9 accelerometer on a Raspberry Pi) can run far faster; 50 Hz keeps
# the gyro's heading integration fine-grained and fits the run-time budget (docs/rover.md).
ENCODER_RATE_HZ = 10
IMU_RATE_HZ = 50

# The SIP reports wheel velocities as integer mm/s: a wheel slower than half of that reads an
# exact 0 (no noise), which is how the estimators recognise a rover at rest.
ENCODER_ZERO_MPS = 0.0005


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the sensor noise: encoder m/s, accelerometer m/s², gyro rad/s."""

    encoder_sigma: float
    accel_sigma: float
    gyro_sigma: float

    @classmethod
    def from_table(cls, noise_as_std: bool = False) -> "SensorNoise":
        """The paper's table read as variances (default) or as standard deviations."""
        vals = (ENCODER_TABLE_VALUE, ACCEL_TABLE_VALUE, GYRO_TABLE_VALUE)
        if not noise_as_std:
            vals = tuple(math.sqrt(v) for v in vals)
        return cls(*vals)


@dataclass(frozen=True, slots=True)
class EncoderReading:
    """Wheel surface speeds (m/s, forward positive) at time `time_s` (s), from the wheel encoders."""

    time_s: float
    v_left: float
    v_right: float


@dataclass(frozen=True, slots=True)
class ImuReading:
    """Accelerometer along body x (m/s²) and gyroscope yaw rate (rad/s, CCW positive) at `time_s`."""

    time_s: float
    accel_x: float
    gyro_z: float


Reading = EncoderReading | ImuReading
