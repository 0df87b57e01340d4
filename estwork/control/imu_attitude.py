"""What the attitude loop reads from the IMU: its attitude and rates, optionally filtered.

The contest's attitude controller flies on the IMU's orientation output (a pseudo-AHRS whose
attitude is tilted by the accelerometer error, so it carries the accelerometer's white noise,
about 0.04/9.81 ≈ 4 mrad per sample) and on the raw gyro (white noise 3.4 mrad/s, offset up to
0.02 rad/s).  Fed through the attitude gain, the AHRS noise is what makes the vehicle's rates
jitter in hover.  :class:`ImuAttitude` is a Mahony-type complementary filter on those two
signals (nothing else):

    q ← q ⊗ Exp((ω_m − b̂) dt)                 gyro prediction
    e = Log(q⁻¹ ⊗ q_ahrs)                      attitude residual in b [rad]
    q ← q ⊗ Exp(k_q dt e),  b̂ ← b̂ − k_b dt e   correction towards the AHRS, gyro offset

and the rates the damping term sees are ``ω_m − b̂``, low-passed at ``rate_cutoff_hz``.  With
``attitude_gain_per_s = 0`` the AHRS attitude and the raw gyro pass through unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estwork.control.kernels import imu_attitude_step
from estwork.typing import FloatArray

__all__ = ["ImuAttitude", "ImuAttitudeParams"]


@dataclass(frozen=True, slots=True)
class ImuAttitudeParams:
    """Settings of the attitude loop's IMU prefilter.

    Attributes:
        attitude_gain_per_s: k_q, pull towards the AHRS attitude [1/s]; 0 passes the AHRS
            attitude and raw gyro through.
        bias_gain_per_s2: k_b, gyro offset estimation gain [1/s²]; 0 estimates none.
        rate_cutoff_hz: Cut-off of the first-order low-pass on the rates [Hz]; 0 for none.
    """

    attitude_gain_per_s: float = 0.0
    bias_gain_per_s2: float = 0.0
    rate_cutoff_hz: float = 0.0

    def __post_init__(self) -> None:
        for name in ("attitude_gain_per_s", "bias_gain_per_s2", "rate_cutoff_hz"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                msg = f"{name} must be >= 0, got {value}"
                raise ValueError(msg)


class ImuAttitude:
    """Attitude ``q_wb`` and rates ``ω_b`` for the attitude loop from IMU samples."""

    def __init__(self, params: ImuAttitudeParams) -> None:
        self.p = params
        self.q_wb = np.array([0.0, 0.0, 0.0, 1.0])
        self.b_g = np.zeros(3)
        self.omega_b = np.zeros(3)
        self._started = False
        self._params = np.array([params.attitude_gain_per_s, params.bias_gain_per_s2, params.rate_cutoff_hz])

    def update(self, omega_m_b: FloatArray, q_ahrs_wb: FloatArray, dt_s: float) -> None:
        """Take one IMU sample (compiled: :func:`estwork.control.kernels.imu_attitude_step`).

        Args:
            omega_m_b: Measured rates [rad/s], shape (3,).
            q_ahrs_wb: The IMU's orientation output (x, y, z, w).
            dt_s: Sample period [s].
        """
        q_wb, b_g, omega_b = self.q_wb.copy(), self.b_g.copy(), self.omega_b.copy()
        imu_attitude_step(
            np.asarray(omega_m_b, dtype=np.float64),
            np.asarray(q_ahrs_wb, dtype=np.float64),
            float(dt_s),
            self._params,
            self._started,
            q_wb,
            b_g,
            omega_b,
        )
        self.q_wb, self.b_g, self.omega_b = q_wb, b_g, omega_b
        self._started = True
