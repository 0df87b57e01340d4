"""Error-state INS on filterpy's ``ExtendedKalmanFilter`` (DESIGN §3 ``eskf``).

State space: nominal ``[p_wb(3), v_wb(3), q_wb(4), b_a(3), b_g(3)]``; filterpy
holds the error state ``δx = [δp(3), δv(3), δθ(3), δb_a(3), δb_g(3)]`` (zero
between updates) and its covariance.  Attitude comes from integrating the gyro,
so no IMU orientation is needed; position-only and full-pose measurements of a
sensor at ``p_bs``, ``q_bs`` correct it.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estwork.conventions import (
    gravity_w,
    quat_conjugate_single,
    quat_exp_single,
    quat_log_single,
    quat_multiply_single,
    skew,
)
from estwork.filters.base import (
    Estimate,
    ImuSample,
    Innovation,
    Linearization,
    Measurement,
    Snapshot,
    Transition,
    nis_of,
)
from estwork.filters.common import (
    INS_COV,
    INS_STATE,
    check_covariance,
    measurement_extrinsics,
    measurement_R,
    sensor_extrinsics,
)
from estwork.filters.filter_base import FilterBase
from estwork.filters.models import ins_Q, ins_step_into, pose_H_ins, position_H_ins
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["Eskf", "inject_error"]

_Q_CACHE = 64
"""Step lengths whose ``Q`` is kept (``reprocess`` splits steps at measurement stamps)."""


def inject_error(x_nom: FloatArray, dx: FloatArray) -> FloatArray:
    """``x ⊞ δx``: add the error state to the nominal state (``q ⊗ Exp(δθ)``), shape (16,)."""
    out = x_nom.copy()
    out[0:6] += dx[0:6]
    q = quat_multiply_single(x_nom[6:10], quat_exp_single(dx[6:9]))
    out[6:10] = q / np.linalg.norm(q)
    out[10:16] += dx[9:15]
    return out


def pose_residual(z: Measurement, h_p: FloatArray, q_ws_pred: FloatArray | None) -> FloatArray:
    """``z ⊖ h``: position difference, then ``Log(q̂_wsᵀ ⊗ q_ws)`` when orientation is measured."""
    nu_p = z.p_ws - h_p
    if q_ws_pred is None or z.q_ws is None:
        return nu_p
    dtheta = quat_log_single(quat_multiply_single(quat_conjugate_single(q_ws_pred), z.q_ws))
    return np.concatenate([nu_p, dtheta])


class _ErrorStateEKF(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF on the error state, which is zero after every reset: ``δx = F δx`` stays 0."""

    def predict_x(self, u: Any = 0) -> None:
        """``δx = F δx = 0``: nothing to compute (the nominal state is propagated by the filter)."""


class Eskf(FilterBase):
    """15-state error-state INS filter."""

    name: ClassVar[str] = "eskf"
    needs_orientation: ClassVar[bool] = False

    def __init__(self, tuning: Tuning) -> None:
        self.tuning = tuning
        self._set_layout(INS_STATE, INS_COV)
        self.kf = _ErrorStateEKF(dim_x=15, dim_z=3)
        self._p_bs, self._q_bs = sensor_extrinsics(tuning)
        self._g_w = gravity_w(tuning.gravity_mps2)
        g0, g1, g2 = self._g_w.tolist()
        self._g_floats = (g0, g1, g2)
        self._F = np.eye(15)  # F = ∂f/∂δx: its constant entries kept, the rest written per step
        self.kf.F = self._F
        self._x_nom = np.zeros(16)
        self._t_ns = None
        self._Q: dict[float, FloatArray] = {}

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Nominal state ``x0`` (16) and error covariance ``P0`` (15×15)."""
        x0 = np.asarray(x0, dtype=np.float64).copy()
        x0[6:10] /= np.linalg.norm(x0[6:10])
        self._x_nom = x0
        self.kf.x = np.zeros((15, 1))
        self.kf.P = np.asarray(P0, dtype=np.float64).reshape(15, 15).copy()
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """Propagate the nominal state; ``P = F P Fᵀ + Q`` on the error state.

        The nominal step and ``F`` come from :func:`~estwork.filters.models.ins_step_into`
        (``F`` rewritten in place); ``Q`` is cached per step length.
        """
        t_from, t_ns = self._t_ns, imu.t_ns
        dt_s = (
            (t_ns - t_from) * 1e-9
            if t_from is not None and t_ns >= t_from
            else self._step_s(t_ns)  # raises: not initialised, or backwards
        )
        if dt_s == 0.0:
            return
        x_next = ins_step_into(self._x_nom, imu.omega_b, imu.f_b, dt_s, self._g_floats, self._F)
        Q = self._Q.get(dt_s)  # Q depends on the step length only: cached
        if Q is None:
            if len(self._Q) > _Q_CACHE:
                self._Q.clear()
            Q = self._Q[dt_s] = ins_Q(dt_s, self.tuning.process)
        self.kf.Q = Q
        self.kf.predict()  # δx = F δx = 0; P = F P Fᵀ + Q
        self._x_nom = x_next
        self._t_ns = t_ns

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the residual ``z`` gives: 6 for a pose, 3 for a position."""
        return 6 if z.q_ws is not None else 3

    def predict_position(self, z: Measurement) -> FloatArray:
        """``h(x) = p_wb + R_wb p_bs``: the sensor position the filter expects [m], shape (3,)."""
        return position_H_ins(self._x_nom, measurement_extrinsics(z, self._p_bs, self._q_bs)[0])[0]

    def transition(self) -> Transition:
        """Error-state ``F`` and ``Q`` of the last step (linearised at the nominal state).

        ``F`` is a copy (the filter rewrites its own in place every step); ``Q`` is shared with
        the per-step-length cache, which never writes an array it handed out.
        """
        return Transition(self.kf.F.copy(), self.kf.Q)

    def linearize(self, z: Measurement) -> Linearization:
        """``ν = z ⊖ h(x̂)``, the error-state Jacobian ``H`` and ``R`` of a position or a pose."""
        full = z.q_ws is not None
        p_bs, q_bs = measurement_extrinsics(z, self._p_bs, self._q_bs)  # z's sensor
        if full:
            h_p, q_pred, H = pose_H_ins(self._x_nom, p_bs, q_bs)
        else:
            (h_p, H), q_pred = position_H_ins(self._x_nom, p_bs), None
        R = measurement_R(z, self.tuning, with_orientation=full)
        return Linearization(pose_residual(z, h_p, q_pred), H, R)  # ν = z ⊖ h(x̂)

    def correct(self, dx: FloatArray, dP: FloatArray) -> None:
        """``x = x̂ ⊞ δx``, ``P = P − ΔP``, then the reset of the error state."""
        P = self.kf.P - dP
        P = 0.5 * (P + P.T)
        check_covariance(P, self.name, self.t_ns)
        self.kf.P = P
        self._inject(np.asarray(dx, dtype=np.float64))

    def _inject(self, dx: FloatArray) -> None:
        """``x = x̂ ⊞ δx``; ``P = G P Gᵀ`` with the reset Jacobian; δx back to zero."""
        self._x_nom = inject_error(self._x_nom, dx)
        G = np.eye(15)  # reset Jacobian: δθ⁺ = (I − ½[δθ]×) δθ
        G[6:9, 6:9] -= 0.5 * skew(dx[6:9])
        self.kf.P = G @ self.kf.P @ G.T
        self.kf.x = np.zeros((15, 1))

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Correct with a position or a full pose, then inject and reset the error state."""
        lin = self.linearize(z)
        nu, H, R = lin.nu, lin.H, lin.R
        S = H @ self.kf.P @ H.T + R
        nis = nis_of(nu, S)
        if self._rejects(nis, gate):
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        k = len(nu)
        self.kf.update(nu.reshape(k, 1), HJacobian=lambda _x: H, Hx=lambda _x: np.zeros((k, 1)), R=R)
        self._inject(self.kf.x.ravel().copy())
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Nominal state (16, quaternion with ``qw ≥ 0``) and error covariance (15×15)."""
        x = self._x_nom.copy()
        if x[9] < 0:
            x[6:10] = -x[6:10]
        return Estimate(self.t_ns, x, self.kf.P.copy())

    def estimate_arrays(self) -> tuple[int, FloatArray, FloatArray]:
        """``(t_ns, x, P)`` of :meth:`estimate`, the filter's own arrays where no sign flip is needed."""
        x = self._x_nom
        if x[9] < 0:
            x = x.copy()
            x[6:10] = -x[6:10]
        return self.t_ns, x, self.kf.P

    def estimate_from(self, snapshot: Snapshot) -> Estimate:
        """The estimate at ``snapshot`` (its covariance shared: no restore ever writes it)."""
        x_nom, P = snapshot.arrays
        x = x_nom.copy()
        if x[9] < 0:
            x[6:10] = -x[6:10]
        return Estimate(-1 if snapshot.t_ns is None else snapshot.t_ns, x, P)

    def _arrays(self) -> tuple[FloatArray, ...]:
        return (self._x_nom, self.kf.P)

    def _load(self, arrays: tuple[FloatArray, ...]) -> None:
        self._x_nom, self.kf.P = arrays
        self.kf.x = np.zeros((15, 1))

    def _covariance(self) -> FloatArray:
        P: FloatArray = self.kf.P
        return P

    def _set_covariance(self, P: FloatArray) -> None:
        self.kf.P = P
