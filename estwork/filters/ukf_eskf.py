"""Error-state INS on filterpy's ``UnscentedKalmanFilter`` (DESIGN §3 ``ukf-eskf``).

State space: ``x = [p_wb(3), v_wb(3), θ(3), b_a(3), b_g(3)]`` where the attitude is
``q_wb = q_ref ⊗ Exp(θ)`` about a reference quaternion kept outside the UKF (the
MRP/rotation-vector workaround of filterpy #283).  After every predict and update
the mean ``θ`` is folded into ``q_ref`` and reset to zero, so the sigma points
always live in a small chart around the estimate.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from estwork.conventions import (
    gravity_w,
    quat_conjugate_single,
    quat_exp_single,
    quat_log_single,
    quat_multiply_single,
    quat_to_rotmat_single,
)
from estwork.filters.base import Estimate, ImuSample, Innovation, Measurement, nis_of
from estwork.filters.common import (
    INS_COV,
    INS_STATE,
    measurement_extrinsics,
    measurement_R,
    psd_sqrt,
    sensor_extrinsics,
)
from estwork.filters.filter_base import FilterBase
from estwork.filters.models import ins_propagate, ins_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["UkfEskf"]

_NO_DEFAULT_DT_S = float("nan")
"""filterpy's UKF wants a default step; every predict passes its own ``dt_s``, so none is kept."""


class UkfEskf(FilterBase):
    """15-state INS filter with unscented propagation and update."""

    name: ClassVar[str] = "ukf-eskf"
    needs_orientation: ClassVar[bool] = False

    def __init__(self, tuning: Tuning) -> None:
        self.tuning = tuning
        self._set_layout(INS_STATE, INS_COV)
        self._p_bs, self._q_bs = sensor_extrinsics(tuning)
        self._g_w = gravity_w(tuning.gravity_mps2)
        self._q_ref = np.array([0.0, 0.0, 0.0, 1.0])
        self._t_ns = None
        points = MerweScaledSigmaPoints(
            15, alpha=tuning.ukf_alpha, beta=tuning.ukf_beta, kappa=tuning.ukf_kappa, sqrt_method=psd_sqrt
        )
        self.ukf = UnscentedKalmanFilter(
            dim_x=15,
            dim_z=3,
            dt=_NO_DEFAULT_DT_S,
            hx=self._hx,
            fx=self._fx,
            points=points,
            sqrt_fn=psd_sqrt,
        )

    def _nominal(self, x: FloatArray, q_ref: FloatArray) -> FloatArray:
        return np.concatenate([x[0:6], quat_multiply_single(q_ref, quat_exp_single(x[6:9])), x[9:15]])

    def _fx(
        self,
        x: FloatArray,
        dt: float,
        *,
        omega_b: FloatArray,
        f_b: FloatArray,
        q_next: FloatArray,
    ) -> FloatArray:
        """INS model of every sigma point over ``dt`` [s], ``θ'`` relative to ``q_next`` (``fx`` hook)."""
        nom = ins_propagate(self._nominal(x, self._q_ref), omega_b, f_b, dt, self._g_w)
        out = np.empty(15)
        out[0:6] = nom[0:6]
        # θ' relative to the next reference
        out[6:9] = quat_log_single(quat_multiply_single(quat_conjugate_single(q_next), nom[6:10]))
        out[9:15] = nom[10:16]
        return out

    def _hx(
        self,
        x: FloatArray,
        q_ws_ref: FloatArray | None = None,
        p_bs: FloatArray | None = None,
        q_bs: FloatArray | None = None,
    ) -> FloatArray:
        """Sensor position (and rotation residual against ``q_ws_ref``) of a sigma point (``hx`` hook).

        ``p_bs``/``q_bs`` are the measurement's sensor extrinsics (the tuning's when None).
        """
        q = quat_multiply_single(self._q_ref, quat_exp_single(x[6:9]))
        p_s = x[0:3] + quat_to_rotmat_single(q) @ (self._p_bs if p_bs is None else p_bs)
        if q_ws_ref is None:
            return p_s
        q_ws = quat_multiply_single(q, self._q_bs if q_bs is None else q_bs)
        dtheta = quat_log_single(quat_multiply_single(quat_conjugate_single(q_ws_ref), q_ws))
        return np.concatenate([p_s, dtheta])

    def _recenter(self) -> None:
        """Fold the mean θ into ``q_ref`` and redraw the sigma points."""
        q = quat_multiply_single(self._q_ref, quat_exp_single(self.ukf.x[6:9]))
        self._q_ref = q / np.linalg.norm(q)
        self.ukf.x[6:9] = 0.0
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Nominal state ``x0`` (16: p, v, q, b_a, b_g) and covariance ``P0`` (15×15)."""
        x0 = np.asarray(x0, dtype=np.float64)
        self._q_ref = x0[6:10] / np.linalg.norm(x0[6:10])
        self.ukf.x = np.concatenate([x0[0:6], np.zeros(3), x0[10:16]])
        self.ukf.P = np.asarray(P0, dtype=np.float64).reshape(15, 15).copy()
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """Propagate every sigma point through the INS model."""
        dt_s = self._step_s(imu.t_ns)
        if dt_s == 0.0:
            return
        mean = self._nominal(self.ukf.x, self._q_ref)
        q_next = quat_multiply_single(mean[6:10], quat_exp_single((imu.omega_b - mean[13:16]) * dt_s))
        self.ukf.Q = ins_Q(dt_s, self.tuning.process)
        self.ukf.predict(dt=dt_s, omega_b=imu.omega_b, f_b=imu.f_b, q_next=q_next)
        self._q_ref = q_next / np.linalg.norm(q_next)
        self._recenter()
        self._t_ns = imu.t_ns

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the residual ``z`` gives: 6 for a pose, 3 for a position."""
        return 6 if z.q_ws is not None else 3

    def predict_position(self, z: Measurement) -> FloatArray:
        """``h(x) = p_wb + R_wb p_bs`` at the mean: the sensor position expected [m], shape (3,)."""
        p_bs = measurement_extrinsics(z, self._p_bs, self._q_bs)[0]
        return self._hx(np.asarray(self.ukf.x, dtype=np.float64), p_bs=p_bs)

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Unscented update with a position or a pose."""
        R = measurement_R(z, self.tuning, with_orientation=z.q_ws is not None)
        saved = self.snapshot()
        p_bs, q_bs = measurement_extrinsics(z, self._p_bs, self._q_bs)  # z's sensor
        if z.q_ws is not None:
            q_ws_ref = quat_multiply_single(self._q_ref, q_bs)
            dtheta = quat_log_single(quat_multiply_single(quat_conjugate_single(q_ws_ref), z.q_ws))
            zvec = np.concatenate([z.p_ws, dtheta])
            self.ukf.update(zvec, R=R, q_ws_ref=q_ws_ref, p_bs=p_bs, q_bs=q_bs)
        else:
            self.ukf.update(z.p_ws.copy(), R=R, p_bs=p_bs)
        nu, S = np.asarray(self.ukf.y).ravel().copy(), self.ukf.S.copy()
        nis = nis_of(nu, S)
        if self._rejects(nis, gate):
            self.restore(saved)
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        self._recenter()
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Nominal state (16, ``qw ≥ 0``) and covariance (15×15)."""
        x = self._nominal(self.ukf.x, self._q_ref)
        if x[9] < 0:
            x[6:10] = -x[6:10]
        return Estimate(self.t_ns, x, self.ukf.P.copy())

    def _arrays(self) -> tuple[FloatArray, ...]:
        u = self.ukf
        return (u.x, u.P, u.sigmas_f, self._q_ref)

    def _load(self, arrays: tuple[FloatArray, ...]) -> None:
        self.ukf.x, self.ukf.P, self.ukf.sigmas_f, self._q_ref = arrays

    def _covariance(self) -> FloatArray:
        P: FloatArray = self.ukf.P
        return P

    def _set_covariance(self, P: FloatArray) -> None:
        self.ukf.P = P
        self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
