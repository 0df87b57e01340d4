"""The seed's model on filterpy's ``UnscentedKalmanFilter`` (Merwe sigma points).

State space: ``x = [p_wb(3), v_wb(3), b_a(3)]``, attitude from the IMU as in ``ekf``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from estwork.conventions import gravity_w
from estwork.filters.base import Estimate, ImuSample, Innovation, Measurement, nis_of
from estwork.filters.common import (
    attitude_input,
    measurement_R,
    names_for,
    psd_sqrt,
    sensor_extrinsics,
    step_s,
)
from estwork.filters.models import seed_propagate, seed_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["SeedUkf"]


class SeedUkf:
    """UKF with the IMU attitude as input (DESIGN §3 ``ukf``)."""

    name: ClassVar[str] = "ukf"
    needs_orientation: ClassVar[bool] = True

    def __init__(self, tuning: Tuning) -> None:
        self.tuning = tuning
        self.state_names = names_for("p", "v", "ba")
        self.cov_names = self.state_names
        self.n = 9
        self._g_w = gravity_w(tuning.gravity_mps2)
        self._p_bs, _ = sensor_extrinsics(tuning)
        self._R_wb = np.eye(3)
        self._t_ns: int | None = None
        points = MerweScaledSigmaPoints(
            self.n, alpha=tuning.ukf_alpha, beta=tuning.ukf_beta, kappa=tuning.ukf_kappa, sqrt_method=psd_sqrt
        )
        self.ukf = UnscentedKalmanFilter(
            dim_x=self.n, dim_z=3, dt=0.01, hx=self._hx, fx=self._fx, points=points, sqrt_fn=psd_sqrt
        )

    @property
    def t_ns(self) -> int:
        """Time of the current state [ns]."""
        return -1 if self._t_ns is None else self._t_ns

    def _fx(self, x: FloatArray, dt: float, f_b: FloatArray | None = None) -> FloatArray:
        assert f_b is not None
        return seed_propagate(x, self._R_wb, f_b, dt, self._g_w, bias=True)

    def _hx(self, x: FloatArray) -> FloatArray:
        return x[0:3] + self._R_wb @ self._p_bs

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Set ``x``, ``P`` and the time; sigma points are drawn from them."""
        self.ukf.x = np.asarray(x0, dtype=np.float64).copy()
        self.ukf.P = np.asarray(P0, dtype=np.float64).copy()
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """Unscented transform of the IMU model over the step."""
        dt_s = step_s(self._t_ns, imu.t_ns, self.name)
        self._R_wb = attitude_input(imu, self.name)
        if dt_s == 0.0:
            return  # a sample at the current time only refreshes the attitude input
        self.ukf.Q = seed_Q(self.n, dt_s, self.tuning.process, bias=True, lever=False)
        self.ukf.predict(dt=dt_s, f_b=imu.f_b)
        self._t_ns = imu.t_ns

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the residual ``z`` gives: the position only."""
        del z
        return 3

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Unscented update with the measured sensor position."""
        R = measurement_R(z, self.tuning, with_orientation=False)
        saved = self.snapshot()
        self.ukf.update(z.p_ws.copy(), R=R)
        nu, S = self.ukf.y.copy(), self.ukf.S.copy()
        nis = nis_of(nu, S)
        if gate is not None and nis > gate:
            self.restore(saved)
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        # the next update (same stamp) must see sigma points of this posterior
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Copy of the state."""
        return Estimate(self.t_ns, self.ukf.x.copy(), self.ukf.P.copy())

    def snapshot(self) -> tuple[int | None, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Everything predict/update change (the sigma points included)."""
        u = self.ukf
        return (self._t_ns, u.x.copy(), u.P.copy(), u.sigmas_f.copy(), self._R_wb.copy())

    def restore(self, snapshot: tuple[int | None, FloatArray, FloatArray, FloatArray, FloatArray]) -> None:
        """Go back to a snapshot."""
        t, x, P, sig, R = snapshot
        self._t_ns = t
        self.ukf.x, self.ukf.P, self.ukf.sigmas_f, self._R_wb = x.copy(), P.copy(), sig.copy(), R.copy()
