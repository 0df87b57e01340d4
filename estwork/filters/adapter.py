"""Run a user's own filterpy filter through estwork (replay, strategies, metrics).

The user supplies the model as plain functions; the adapter drives a filterpy
``KalmanFilter`` or ``ExtendedKalmanFilter`` with them and speaks the Filter
protocol.  Example: a constant-velocity position filter::

    kf = filterpy.kalman.ExtendedKalmanFilter(dim_x=6, dim_z=3)
    f = FilterpyAdapter(kf, names=("px", "py", "pz", "vx", "vy", "vz"),
                        fx=lambda x, imu, dt: F(dt) @ x, F=lambda x, imu, dt: F(dt),
                        Q=lambda dt: Q(dt), hx=lambda x, z: x[:3], H=lambda x, z: H,
                        R=lambda z: 1e-4 * np.eye(3))
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from estwork.filters.base import (
    Estimate,
    ImuSample,
    Innovation,
    Linearization,
    Measurement,
    Transition,
    nis_of,
)
from estwork.filters.common import check_covariance
from estwork.filters.filter_base import FilterBase
from estwork.filters.layout import layout_from_names
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["FilterpyAdapter", "seed_ekf_adapter"]


class FilterpyAdapter(FilterBase):
    """A filterpy KF/EKF with user model functions, as an estwork Filter.

    Blocks (``position``, ``velocity`` …) are the runs of ``names`` that spell one
    exactly (``px py pz``); metrics and strategies find them by that.

    Args:
        kf: ``filterpy.kalman.KalmanFilter`` or ``ExtendedKalmanFilter``.
        names: State names (``px … vz`` for the position and velocity that metrics use).
        fx: ``fx(x, imu, dt_s) -> x'`` process model, x of shape (n,).
        F: ``F(x, imu, dt_s) -> (n, n)`` its Jacobian (the matrix itself for a KF).
        Q: ``Q(dt_s) -> (n, n)`` process noise per step.
        hx: ``hx(x, z) -> (k,)`` predicted measurement.
        H: ``H(x, z) -> (k, n)`` its Jacobian.
        R: ``R(z) -> (k, k)`` measurement noise.
        zvec: ``zvec(z) -> (k,)`` measurement vector (default: ``z.p_ws``).
        needs_orientation: Whether the model reads ``imu.q_wb``.
        name: Name in reports.
        tuning: The tuning a built-in model was written from (None for a model of one's own):
            what mirrors the model elsewhere reads it (``horizon``'s output predictor carries a
            9-state seed model with its ``imu_orientation`` and noise).
    """

    name: ClassVar[str] = "user"
    needs_orientation: ClassVar[bool] = False

    def __init__(
        self,
        kf: Any,  # filterpy's KalmanFilter / ExtendedKalmanFilter (untyped)
        *,
        names: tuple[str, ...],
        fx: Callable[[FloatArray, ImuSample, float], FloatArray],
        F: Callable[[FloatArray, ImuSample, float], FloatArray],
        Q: Callable[[float], FloatArray],
        hx: Callable[[FloatArray, Measurement], FloatArray],
        H: Callable[[FloatArray, Measurement], FloatArray],
        R: Callable[[Measurement], FloatArray],
        zvec: Callable[[Measurement], FloatArray] | None = None,
        needs_orientation: bool = False,
        name: str = "user",
        tuning: Tuning | None = None,
    ) -> None:
        self.kf = kf
        self.tuning = tuning
        self._set_layout(layout_from_names(names), layout_from_names(names, covariance=True))
        self.n = len(names)
        self._fx, self._F, self._Q, self._hx, self._H, self._R = fx, F, Q, hx, H, R
        self._zvec = zvec or (lambda z: z.p_ws)
        self.name = name  # type: ignore[misc]
        self.needs_orientation = needs_orientation  # type: ignore[misc]
        self._t_ns = None
        self._transition: Transition | None = None

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Set the filterpy object's ``x`` (as a column) and ``P``."""
        self.kf.x = np.asarray(x0, dtype=np.float64).reshape(self.n, 1).copy()
        self.kf.P = np.asarray(P0, dtype=np.float64).copy()
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """``x = fx(x)``, ``P = F P Fᵀ + Q``."""
        dt_s = self._step_s(imu.t_ns)
        if dt_s == 0.0:
            return
        x = self.kf.x.ravel()
        F = np.asarray(self._F(x, imu, dt_s), dtype=np.float64)
        Q = np.asarray(self._Q(dt_s), dtype=np.float64)
        self.kf.x = np.asarray(self._fx(x, imu, dt_s), dtype=np.float64).reshape(self.n, 1)
        self.kf.P = F @ self.kf.P @ F.T + Q
        self._transition = Transition(F, Q)
        self._t_ns = imu.t_ns

    def transition(self) -> Transition:
        """The user's ``F`` and ``Q`` of the last step (identity and zero before any step)."""
        if self._transition is None:
            return Transition(np.eye(self.n), np.zeros((self.n, self.n)))
        return self._transition

    def linearize(self, z: Measurement) -> Linearization:
        """``ν = zvec(z) − hx(x, z)``, ``H(x, z)`` and ``R(z)`` at the current state."""
        x = self.kf.x.ravel()
        nu = np.asarray(self._zvec(z), dtype=np.float64) - np.asarray(self._hx(x, z), dtype=np.float64)
        return Linearization(nu, np.asarray(self._H(x, z), dtype=np.float64), np.asarray(self._R(z)))

    def correct(self, dx: FloatArray, dP: FloatArray) -> None:
        """``x = x + δx``, ``P = P − ΔP`` (symmetrised)."""
        P = np.asarray(self.kf.P, dtype=np.float64) - dP
        P = 0.5 * (P + P.T)
        check_covariance(P, self.name, self.t_ns)
        self.kf.x = self.kf.x + np.asarray(dx, dtype=np.float64).reshape(self.n, 1)
        self.kf.P = P

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the user's measurement vector."""
        return len(np.asarray(self._zvec(z)))

    def predict_position(self, z: Measurement) -> FloatArray:
        """First three entries of the user's ``hx(x, z)``: the expected sensor position [m], (3,)."""
        return np.asarray(self._hx(self.kf.x.ravel(), z), dtype=np.float64)[:3]

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Linearised update through filterpy's own ``update``."""
        x = self.kf.x.ravel()
        H, h = np.asarray(self._H(x, z)), np.asarray(self._hx(x, z))
        R = np.asarray(self._R(z))
        zv = np.asarray(self._zvec(z), dtype=np.float64)
        nu = zv - h
        S = H @ self.kf.P @ H.T + R
        nis = nis_of(nu, S)
        if self._rejects(nis, gate):
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        k = len(zv)
        if hasattr(self.kf, "HJacobian") or type(self.kf).__name__ == "ExtendedKalmanFilter":
            self.kf.update(zv.reshape(k, 1), HJacobian=lambda _x: H, Hx=lambda _x: h.reshape(k, 1), R=R)
        else:
            # a linear KalmanFilter: z − H x equals ν for a linear hx
            self.kf.update(zv.reshape(k, 1), R=R, H=H)
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Copy of the state."""
        return Estimate(self.t_ns, self.kf.x.ravel().copy(), np.asarray(self.kf.P).copy())

    def _arrays(self) -> tuple[FloatArray, ...]:
        return (self.kf.x, np.asarray(self.kf.P))

    def _load(self, arrays: tuple[FloatArray, ...]) -> None:
        self.kf.x, self.kf.P = arrays

    def _covariance(self) -> FloatArray:
        return np.asarray(self.kf.P, dtype=np.float64)

    def _set_covariance(self, P: FloatArray) -> None:
        self.kf.P = P


def seed_ekf_adapter(tuning: Tuning) -> FilterpyAdapter:
    """The seed model written as user functions: the adapter's worked example and conformance case.

    State space: ``x = [p_wb(3), v_wb(3), b_a(3)]``, attitude from the IMU's orientation
    output as in ``ekf``; the sensor is taken at the body origin (``z = p_wb``), since
    user functions see no attitude in ``hx``.

    Args:
        tuning: Process and measurement noise, gravity.

    Returns:
        A fresh adapter over filterpy's ``ExtendedKalmanFilter``.
    """
    from filterpy.kalman import ExtendedKalmanFilter

    from estwork.conventions import gravity_w, quat_to_rotmat_single
    from estwork.filters.common import measurement_R
    from estwork.filters.models import seed_F, seed_propagate, seed_Q

    g_w = gravity_w(tuning.gravity_mps2)
    aligned = tuning.imu_orientation == "force_aligned"
    H = np.hstack([np.eye(3), np.zeros((3, 6))])

    def R_wb(imu: ImuSample) -> FloatArray:
        return quat_to_rotmat_single(imu.q_wb) if imu.q_wb is not None else np.eye(3)

    return FilterpyAdapter(
        ExtendedKalmanFilter(dim_x=9, dim_z=3),
        names=("px", "py", "pz", "vx", "vy", "vz", "bax", "bay", "baz"),
        fx=lambda x, imu, dt_s: seed_propagate(
            x, R_wb(imu), imu.f_b, dt_s, g_w, bias=True, force_aligned=aligned
        ),
        F=lambda x, imu, dt_s: seed_F(9, R_wb(imu), dt_s, bias=True, f_b=imu.f_b, force_aligned=aligned),
        Q=lambda dt_s: seed_Q(9, dt_s, tuning.process, bias=True, lever=False),
        hx=lambda x, z: x[:3],
        H=lambda x, z: H,
        R=lambda z: measurement_R(z, tuning, with_orientation=False),
        needs_orientation=True,
        name="seed-ekf-adapter",
        tuning=tuning,
    )
