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

from estwork.filters.base import Estimate, ImuSample, Innovation, Measurement, nis_of
from estwork.filters.common import step_s
from estwork.typing import FloatArray

__all__ = ["FilterpyAdapter"]


class FilterpyAdapter:
    """A filterpy KF/EKF with user model functions, as an estwork Filter.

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
    """

    name: ClassVar[str] = "user"
    needs_orientation: ClassVar[bool] = False

    def __init__(
        self,
        kf: Any,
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
    ) -> None:
        self.kf = kf
        self.state_names = names
        self.cov_names = names
        self.n = len(names)
        self._fx, self._F, self._Q, self._hx, self._H, self._R = fx, F, Q, hx, H, R
        self._zvec = zvec or (lambda z: z.p_ws)
        self.name = name  # type: ignore[misc]
        self.needs_orientation = needs_orientation  # type: ignore[misc]
        self._t_ns: int | None = None

    @property
    def t_ns(self) -> int:
        """Time of the current state [ns]."""
        return -1 if self._t_ns is None else self._t_ns

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Set the filterpy object's ``x`` (as a column) and ``P``."""
        self.kf.x = np.asarray(x0, dtype=np.float64).reshape(self.n, 1).copy()
        self.kf.P = np.asarray(P0, dtype=np.float64).copy()
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """``x = fx(x)``, ``P = F P Fᵀ + Q``."""
        dt_s = step_s(self._t_ns, imu.t_ns, self.name)
        if dt_s == 0.0:
            return
        x = self.kf.x.ravel()
        F = np.asarray(self._F(x, imu, dt_s))
        self.kf.x = np.asarray(self._fx(x, imu, dt_s), dtype=np.float64).reshape(self.n, 1)
        self.kf.P = F @ self.kf.P @ F.T + np.asarray(self._Q(dt_s))
        self._t_ns = imu.t_ns

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the user's measurement vector."""
        return len(np.asarray(self._zvec(z)))

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Linearised update through filterpy's own ``update``."""
        x = self.kf.x.ravel()
        H, h = np.asarray(self._H(x, z)), np.asarray(self._hx(x, z))
        R = np.asarray(self._R(z))
        zv = np.asarray(self._zvec(z), dtype=np.float64)
        nu = zv - h
        S = H @ self.kf.P @ H.T + R
        nis = nis_of(nu, S)
        if gate is not None and nis > gate:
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

    def snapshot(self) -> tuple[int | None, FloatArray, FloatArray]:
        """``(t, x, P)``."""
        return (self._t_ns, self.kf.x.copy(), np.asarray(self.kf.P).copy())

    def restore(self, snapshot: tuple[int | None, FloatArray, FloatArray]) -> None:
        """Go back to a snapshot."""
        t, x, P = snapshot
        self._t_ns, self.kf.x, self.kf.P = t, x.copy(), P.copy()
