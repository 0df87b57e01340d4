"""The seed's EKF family on filterpy's ``ExtendedKalmanFilter``.

State space (``ekf``): ``x = [p_wb(3), v_wb(3), b_a(3)]``; ``ekf-nobias`` drops
``b_a``; ``ekf-lever`` appends the sensor lever arm ``p_bs(3)``.  The attitude is
an input, taken from the IMU's orientation output (the contest's pseudo-AHRS), so
these filters need an IMU that reports one.  Pose measurements use their position:
``z = p_wb + R_wb p_bs``, with the lever arm of the measurement's sensor; ``ekf-lever``'s
estimated lever arm is that of the first sensor (a second sensor uses its given one).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estwork.conventions import gravity_w
from estwork.filters.base import (
    Estimate,
    ImuSample,
    Innovation,
    Linearization,
    Measurement,
    Transition,
    nis_of,
)
from estwork.filters.common import attitude_input, check_covariance, measurement_R, sensor_extrinsics
from estwork.filters.filter_base import FilterBase
from estwork.filters.layout import ACCEL_BIAS, LEVER_ARM, POSITION, VELOCITY, state_layout
from estwork.filters.models import seed_F, seed_propagate, seed_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["SeedEkf"]


class _ImuEKF(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with the nonlinear IMU model in ``predict_x`` (filterpy #181)."""

    bias: bool = True
    x: FloatArray

    def predict_x(self, u: Any = 0) -> None:
        R_wb, f_b, dt_s, g_w = u
        self.x = seed_propagate(self.x.ravel(), R_wb, f_b, dt_s, g_w, bias=self.bias).reshape(-1, 1)


class SeedEkf(FilterBase):
    """EKF with the IMU attitude as input (DESIGN §3 ``ekf``, ``ekf-nobias``, ``ekf-lever``)."""

    name: ClassVar[str] = "ekf"
    needs_orientation: ClassVar[bool] = True

    def __init__(self, tuning: Tuning, *, bias: bool = True, lever: bool = False, name: str = "ekf") -> None:
        self.tuning = tuning
        self.bias = bias
        self.lever = lever
        self.name = name  # type: ignore[misc]
        layout = state_layout(
            POSITION, VELOCITY, *((ACCEL_BIAS,) if bias else ()), *((LEVER_ARM,) if lever else ())
        )
        self._set_layout(layout, layout)
        self.n = len(self.state_names)
        self.kf = _ImuEKF(dim_x=self.n, dim_z=3)
        self.kf.bias = bias
        self._p_bs, self._q_bs = sensor_extrinsics(tuning)
        self._g_w = gravity_w(tuning.gravity_mps2)
        self._R_wb = np.eye(3)
        self._t_ns = None

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Set ``x``, ``P`` and the time."""
        self.kf.x = np.asarray(x0, dtype=np.float64).reshape(self.n, 1).copy()
        self.kf.P = np.asarray(P0, dtype=np.float64).reshape(self.n, self.n).copy()
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """Propagate to ``imu.t_ns`` with the sample held over the step."""
        dt_s = self._step_s(imu.t_ns)
        self._R_wb = attitude_input(imu, self.name)
        if dt_s == 0.0:
            return  # a sample at the current time only refreshes the attitude input
        self.kf.F = seed_F(self.n, self._R_wb, dt_s, bias=self.bias)  # F = ∂f/∂x
        self.kf.Q = seed_Q(self.n, dt_s, self.tuning.process, bias=self.bias, lever=self.lever)
        self.kf.predict(u=(self._R_wb, imu.f_b, dt_s, self._g_w))  # x = f(x, u); P = F P Fᵀ + Q
        self._t_ns = imu.t_ns

    def _h(self, z: Measurement | None = None) -> tuple[FloatArray, FloatArray]:
        """``h(x) = p_wb + R_wb p_bs`` (3,) and its Jacobian ``H`` (3, n) for ``z``'s sensor
        (the tuning's when ``z`` is None or carries no sensor model)."""
        x = self.kf.x.ravel()
        sensor = None if z is None else z.sensor
        estimated = self.lever and (sensor is None or sensor.index == 0)  # the state's p_bs
        p_bs = self._p_bs if sensor is None else sensor.p_bs
        if estimated:
            p_bs = x[self.n - 3 :]
        H = np.zeros((3, self.n))
        H[:, 0:3] = np.eye(3)
        if estimated:
            H[:, self.n - 3 :] = self._R_wb
        return x[0:3] + self._R_wb @ p_bs, H

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the residual ``z`` gives: the position only."""
        del z
        return 3

    def predict_position(self, z: Measurement) -> FloatArray:
        """``h(x) = p_wb + R_wb p_bs``: the sensor position the filter expects [m], shape (3,)."""
        return self._h(z)[0]

    def transition(self) -> Transition:
        """``F`` and ``Q`` of the last step (the model is linear in ``x`` for the given attitude)."""
        return Transition(self.kf.F, self.kf.Q)

    def linearize(self, z: Measurement) -> Linearization:
        """``ν = z − h(x)``, ``H`` and ``R`` of the sensor position at the current state."""
        return self._residual(z)[1]

    def _residual(self, z: Measurement) -> tuple[FloatArray, Linearization]:
        """``h(x)`` (3,) and the linearisation of ``z`` at the current state."""
        h, H = self._h(z)
        R = measurement_R(z, self.tuning, with_orientation=False)
        return h, Linearization(z.p_ws - h, H, R)  # ν = z − h(x)

    def correct(self, dx: FloatArray, dP: FloatArray) -> None:
        """``x = x + δx``, ``P = P − ΔP`` (symmetrised)."""
        P = self.kf.P - dP
        P = 0.5 * (P + P.T)
        check_covariance(P, self.name, self.t_ns)
        self.kf.x = self.kf.x + np.asarray(dx, dtype=np.float64).reshape(self.n, 1)
        self.kf.P = P

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Correct with the measured sensor position."""
        h, lin = self._residual(z)
        nu, H, R = lin.nu, lin.H, lin.R  # ν = z − h(x)
        S = H @ self.kf.P @ H.T + R  # S = H P Hᵀ + R
        nis = nis_of(nu, S)
        if self._rejects(nis, gate):
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        # K = P Hᵀ S⁻¹; x = x + K ν; P = (I − K H) P (I − K H)ᵀ + K R Kᵀ
        self.kf.update(z.p_ws.reshape(3, 1), HJacobian=lambda _x: H, Hx=lambda _x: h.reshape(3, 1), R=R)
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Copy of the state."""
        return Estimate(self.t_ns, self.kf.x.ravel().copy(), self.kf.P.copy())

    def _arrays(self) -> tuple[FloatArray, ...]:
        return (self.kf.x, self.kf.P, self._R_wb)

    def _load(self, arrays: tuple[FloatArray, ...]) -> None:
        self.kf.x, self.kf.P, self._R_wb = arrays

    def _covariance(self) -> FloatArray:
        P: FloatArray = self.kf.P
        return P

    def _set_covariance(self, P: FloatArray) -> None:
        self.kf.P = P
