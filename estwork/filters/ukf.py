"""The seed's model on filterpy's ``UnscentedKalmanFilter`` (Merwe sigma points).

State space: ``x = [p_wb(3), v_wb(3), b_a(3)]``, attitude from the IMU as in ``ekf``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from estwork.conventions import gravity_w, quat_slerp_floats, quat_to_rotmat_floats
from estwork.filters.base import Estimate, ImuSample, Innovation, Measurement, nis_of
from estwork.filters.common import (
    attitude_input,
    measurement_extrinsics,
    measurement_R,
    psd_sqrt,
    sensor_extrinsics,
)
from estwork.filters.filter_base import FilterBase
from estwork.filters.layout import ACCEL_BIAS, POSITION, VELOCITY, state_layout
from estwork.filters.models import seed_propagate, seed_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["SeedUkf"]

_NO_DEFAULT_DT_S = float("nan")
"""filterpy's UKF wants a default step; every predict passes its own ``dt_s``, so none is kept."""


class SeedUkf(FilterBase):
    """UKF with the IMU attitude as input (DESIGN §3 ``ukf``)."""

    name: ClassVar[str] = "ukf"
    needs_orientation: ClassVar[bool] = True

    def __init__(self, tuning: Tuning) -> None:
        self.tuning = tuning
        layout = state_layout(POSITION, VELOCITY, ACCEL_BIAS)
        self._set_layout(layout, layout)
        self.n = 9
        self._g_w = gravity_w(tuning.gravity_mps2)
        self._force_aligned = tuning.imu_orientation == "force_aligned"
        self._p_bs, self._q_bs = sensor_extrinsics(tuning)
        self._R_wb = np.eye(3)
        self._q_in = np.array([0.0, 0.0, 0.0, 1.0])  # the attitude input as a quaternion (with _R_wb)
        self._t_ns = None
        points = MerweScaledSigmaPoints(
            self.n, alpha=tuning.ukf_alpha, beta=tuning.ukf_beta, kappa=tuning.ukf_kappa, sqrt_method=psd_sqrt
        )
        self.ukf = UnscentedKalmanFilter(
            dim_x=self.n,
            dim_z=3,
            dt=_NO_DEFAULT_DT_S,
            hx=self._hx,
            fx=self._fx,
            points=points,
            sqrt_fn=psd_sqrt,
        )

    def _fx(self, x: FloatArray, dt: float, *, f_b: FloatArray) -> FloatArray:
        """``x' = f(x, u)`` of the seed model over ``dt`` [s] (filterpy's ``fx`` hook)."""
        return seed_propagate(x, self._R_wb, f_b, dt, self._g_w, bias=True, force_aligned=self._force_aligned)

    def _hx(self, x: FloatArray, p_bs: FloatArray | None = None) -> FloatArray:
        """``h(x) = p_wb + R_wb p_bs`` (filterpy's ``hx`` hook; ``p_bs`` of the measurement's sensor)."""
        return x[0:3] + self._R_wb @ (self._p_bs if p_bs is None else p_bs)

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Set ``x``, ``P`` and the time; sigma points are drawn from them."""
        self.ukf.x = np.asarray(x0, dtype=np.float64).copy()
        self.ukf.P = np.asarray(P0, dtype=np.float64).copy()
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """Unscented transform of the IMU model over the step.

        A step cut at a measurement stamp (``imu.end_ns`` after it) holds the sample's attitude
        for the force and leaves, for what is measured at the cut, the attitude interpolated
        between the step's start and the sample's stamp (as :class:`~estwork.filters.ekf.SeedEkf`).
        """
        t_from = self._t_ns
        dt_s = self._step_s(imu.t_ns)
        split = imu.end_ns is not None and imu.end_ns > imu.t_ns
        if split and dt_s == 0.0:
            return  # cut where the filter is: its attitude input stays
        q_before = self._q_in
        self._R_wb = attitude_input(imu, self.name)
        assert imu.q_wb is not None  # attitude_input raised otherwise
        self._q_in = imu.q_wb
        if dt_s == 0.0:
            return  # a sample at the current time only refreshes the attitude input
        self.ukf.Q = seed_Q(self.n, dt_s, self.tuning.process, bias=True, lever=False)
        self.ukf.predict(dt=dt_s, f_b=imu.f_b)
        self._t_ns = imu.t_ns
        if split and t_from is not None:
            assert imu.end_ns is not None
            s = (imu.t_ns - t_from) / (imu.end_ns - t_from)
            q_mid = quat_slerp_floats(tuple(np.asarray(q_before).tolist()), tuple(self._q_in.tolist()), s)
            self._q_in = np.array(q_mid)
            self._R_wb = np.array(quat_to_rotmat_floats(q_mid)).reshape(3, 3)

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the residual ``z`` gives: the position only."""
        del z
        return 3

    def predict_position(self, z: Measurement) -> FloatArray:
        """``h(x) = p_wb + R_wb p_bs`` at the mean: the sensor position expected [m], shape (3,)."""
        p_bs = measurement_extrinsics(z, self._p_bs, self._q_bs)[0]
        return self._hx(np.asarray(self.ukf.x, dtype=np.float64), p_bs)

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Unscented update with the measured sensor position."""
        R = measurement_R(z, self.tuning, with_orientation=False)
        saved = self.snapshot()
        self.ukf.update(z.p_ws.copy(), R=R, p_bs=measurement_extrinsics(z, self._p_bs, self._q_bs)[0])
        nu, S = self.ukf.y.copy(), self.ukf.S.copy()
        nis = nis_of(nu, S)
        if self._rejects(nis, gate):
            self.restore(saved)
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        # the next update (same stamp) must see sigma points of this posterior
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Copy of the state."""
        return Estimate(self.t_ns, self.ukf.x.copy(), self.ukf.P.copy())

    def _arrays(self) -> tuple[Any, ...]:
        u = self.ukf
        return (u.x, u.P, u.sigmas_f, self._R_wb, self._q_in)  # the sigma points included

    def _load(self, arrays: tuple[Any, ...]) -> None:
        self.ukf.x, self.ukf.P, self.ukf.sigmas_f, self._R_wb, self._q_in = arrays

    def _covariance(self) -> FloatArray:
        P: FloatArray = self.ukf.P
        return P

    def _set_covariance(self, P: FloatArray) -> None:
        self.ukf.P = P
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
