"""The seed's EKF family on filterpy's ``ExtendedKalmanFilter``.

State space (``ekf``): ``x = [p_wb(3), v_wb(3), b_a(3)]``; ``ekf-nobias`` drops
``b_a``; ``ekf-lever`` appends the sensor lever arm ``p_bs(3)``.  The attitude is
an input, taken from the IMU's orientation output (the contest's pseudo-AHRS), so
these filters need an IMU that reports one.  Pose measurements use their position:
``z = p_wb + R_wb p_bs``, with the lever arm of the measurement's sensor; ``ekf-lever``'s
estimated lever arm is that of the first sensor (a second sensor uses its given one).
With ``imu_orientation = "force_aligned"`` (:class:`~estwork.filters.tuning.Tuning`) the
bias acts along the measured specific force only (``seed_bias_matrix``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estwork.conventions import gravity_w, quat_slerp_floats, quat_to_rotmat_floats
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
from estwork.filters.common import attitude_input, check_covariance, measurement_R, sensor_extrinsics
from estwork.filters.filter_base import FilterBase
from estwork.filters.layout import ACCEL_BIAS, LEVER_ARM, POSITION, VELOCITY, state_layout
from estwork.filters.models import I3, force_aligned_B_floats, force_aligned_force_floats, seed_Q
from estwork.filters.tuning import Tuning
from estwork.typing import FloatArray

__all__ = ["SeedEkf"]

_Q_CACHE = 64
"""Step lengths whose ``Q`` is kept (``reprocess`` splits steps at measurement stamps)."""


class _ImuEKF(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with the nonlinear IMU model in ``predict_x`` (filterpy #181).

    ``u = (R_wb, f_b, dt_s, g_w)`` as Python floats (``R_wb`` row-major, 9 values): the
    step of :func:`~estwork.filters.models.seed_propagate` written out on scalars, since
    the numpy calls of a 3-vector model cost more than its arithmetic.
    """

    bias: bool = True
    force_aligned: bool = False
    x: FloatArray

    def predict_x(self, u: Any = 0) -> None:
        (r00, r01, r02, r10, r11, r12, r20, r21, r22), (f0, f1, f2), dt_s, (g0, g1, g2) = u
        p0, p1, p2, v0, v1, v2, *rest = self.x.ravel().tolist()
        if self.bias and self.force_aligned:  # a = f − f̂ f̂ᵀ b_a (seed_bias_matrix)
            f0, f1, f2 = force_aligned_force_floats((f0, f1, f2), rest)
        elif self.bias:
            f0, f1, f2 = f0 - rest[0], f1 - rest[1], f2 - rest[2]  # a = f − b_a
        a0 = r00 * f0 + r01 * f1 + r02 * f2 + g0  # a_w = R (f − b_a) + g
        a1 = r10 * f0 + r11 * f1 + r12 * f2 + g1
        a2 = r20 * f0 + r21 * f1 + r22 * f2 + g2
        h = 0.5 * dt_s * dt_s
        # p' = p + T v + ½T² a_w;  v' = v + T a_w
        out = [
            p0 + dt_s * v0 + h * a0,
            p1 + dt_s * v1 + h * a1,
            p2 + dt_s * v2 + h * a2,
            v0 + dt_s * a0,
            v1 + dt_s * a1,
            v2 + dt_s * a2,
            *rest,
        ]
        self.x = np.array(out).reshape(-1, 1)


class SeedEkf(FilterBase):
    """EKF with the IMU attitude as input (DESIGN §3 ``ekf``, ``ekf-nobias``, ``ekf-lever``)."""

    name: ClassVar[str] = "ekf"
    needs_orientation: ClassVar[bool] = True
    attitude_matrix_input: ClassVar[bool] = True
    """``predict`` takes the attitude input from ``ImuSample.R_wb`` where the replay gives it."""
    fresh_estimate_arrays: ClassVar[bool] = True
    """``x`` and ``P`` are never written in place: filterpy's steps, :meth:`correct` and
    restores all assign new arrays."""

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
        self.force_aligned = tuning.imu_orientation == "force_aligned"
        self.kf.force_aligned = self.force_aligned
        self._p_bs, self._q_bs = sensor_extrinsics(tuning)
        self._p_bs_list: list[float] = self._p_bs.tolist()
        self._g_w = gravity_w(tuning.gravity_mps2)
        self._r: Sequence[float] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # R_wb, row-major
        self._q_in: Any = None  # the attitude input as a quaternion (x, y, z, w); None: none yet
        self._R: FloatArray | None = None  # R_wb as an array, made when asked for
        self._t_ns = None
        self._g_list = self._g_w.tolist()
        self._F = np.eye(self.n)  # F = ∂f/∂x, its constant blocks kept, the rest written per step
        # F's buffer as flat doubles: one entry written through a memoryview costs a fraction of
        # a numpy element or fancy-index assignment, and predict writes 18 of them per step
        self._F_mem = memoryview(self._F.data).cast("B").cast("d")
        self._F_R = tuple(i * self.n + j for i in range(6) for j in range(6, 9))  # F[0:6, 6:9]
        self._F_dt_s = 0.0
        self._F_c = self._F_d = 0.0  # −½T², −T of the step length in F
        self._Q: dict[float, FloatArray] = {}
        self.kf.F = self._F
        self._H = np.zeros((3, self.n))  # ∂h/∂x without the lever-arm block
        self._H[:, 0:3] = I3
        self._R_meas = measurement_R(Measurement(0, 0, np.zeros(3)), tuning, with_orientation=False)

    @property
    def _R_wb(self) -> FloatArray:
        """The attitude input ``R_wb`` of the last sample, shape (3, 3)."""
        if self._R is None:
            self._R = np.array(self._r).reshape(3, 3)
        return self._R

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None:
        """Set ``x``, ``P`` and the time."""
        self.kf.x = np.asarray(x0, dtype=np.float64).reshape(self.n, 1).copy()
        self.kf.P = np.asarray(P0, dtype=np.float64).reshape(self.n, self.n).copy()
        self._t_ns = int(t_ns)

    def predict(self, imu: ImuSample) -> None:
        """Propagate to ``imu.t_ns`` with the sample held over the step.

        ``F`` (:func:`~estwork.filters.models.seed_F`) is one array whose attitude-dependent
        blocks are rewritten in place; ``Q`` (:func:`~estwork.filters.models.seed_Q`) is
        cached per step length.
        """
        t_from, t_ns = self._t_ns, imu.t_ns
        dt_s = (
            (t_ns - t_from) * 1e-9
            if t_from is not None and t_ns >= t_from
            else self._step_s(t_ns)  # raises: not initialised, or backwards
        )
        split = imu.end_ns is not None and imu.end_ns > t_ns  # a step cut at a measurement stamp
        if split and dt_s == 0.0:
            return  # cut where the filter is: its attitude input stays the one it has
        q_before = self._q_in
        R_wb = imu.R_wb
        if R_wb is not None:
            r = self._r = R_wb.tolist()  # R_wb row-major, on Python floats
            self._q_in = imu.q_wb
        else:
            q = imu.q_wb
            if q is None:
                q = attitude_input(imu, self.name)  # raises: this filter needs the IMU orientation
            r = self._r = quat_to_rotmat_floats(q.tolist())  # the same values, made here
            self._q_in = q
        self._R = None
        if dt_s == 0.0:
            return  # a sample at the current time only refreshes the attitude input
        if dt_s != self._F_dt_s:
            self._set_step(dt_s)
        f_b = imu.f_b.tolist()
        if self.bias:  # F[0:3, 6:9] = −½T² B;  F[3:6, 6:9] = −T B (B = R, or (R f̂) f̂ᵀ force aligned)
            c, d, m = self._F_c, self._F_d, self._F_mem
            B = force_aligned_B_floats(r, f_b) if self.force_aligned else r
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = B
            i0, i1, i2, i3, i4, i5, i6, i7, i8, j0, j1, j2, j3, j4, j5, j6, j7, j8 = self._F_R
            m[i0] = c * r0
            m[i1] = c * r1
            m[i2] = c * r2
            m[i3] = c * r3
            m[i4] = c * r4
            m[i5] = c * r5
            m[i6] = c * r6
            m[i7] = c * r7
            m[i8] = c * r8
            m[j0] = d * r0
            m[j1] = d * r1
            m[j2] = d * r2
            m[j3] = d * r3
            m[j4] = d * r4
            m[j5] = d * r5
            m[j6] = d * r6
            m[j7] = d * r7
            m[j8] = d * r8
        self.kf.predict(u=(r, f_b, dt_s, self._g_list))  # x = f(x, u); P = F P Fᵀ + Q
        self._t_ns = t_ns
        if split and q_before is not None and t_from is not None and imu.end_ns is not None:
            self._attitude_at(q_before, (t_ns - t_from) / (imu.end_ns - t_from))

    def _attitude_at(self, q_before: Any, s: float) -> None:
        """After a cut step: the attitude input a fraction ``s`` of the way from the step's start
        to the sample's stamp (what is measured at the cut sees it; the force used the sample's)."""
        q_from = q_before.tolist() if isinstance(q_before, np.ndarray) else q_before
        q_to = self._q_in.tolist() if isinstance(self._q_in, np.ndarray) else self._q_in
        q_mid = quat_slerp_floats(tuple(q_from), tuple(q_to), s)
        self._q_in = q_mid
        self._r = quat_to_rotmat_floats(q_mid)
        self._R = None

    def _set_step(self, dt_s: float) -> None:
        """``F``'s blocks and ``Q`` that depend on the step length only."""
        self._F[0:3, 3:6] = dt_s * I3
        self._F_dt_s = dt_s
        self._F_c, self._F_d = -0.5 * dt_s * dt_s, -dt_s
        Q = self._Q.get(dt_s)
        if Q is None:
            if len(self._Q) > _Q_CACHE:
                self._Q.clear()
            Q = self._Q[dt_s] = seed_Q(self.n, dt_s, self.tuning.process, bias=self.bias, lever=self.lever)
        self.kf.Q = Q

    def _h(self, z: Measurement | None = None) -> tuple[FloatArray, FloatArray]:
        """``h(x) = p_wb + R_wb p_bs`` (3,) and its Jacobian ``H`` (3, n) for ``z``'s sensor
        (the tuning's when ``z`` is None or carries no sensor model)."""
        sensor = None if z is None else z.sensor
        if self.lever and (sensor is None or sensor.index == 0):  # the state's p_bs
            x = self.kf.x.ravel()
            H = self._H.copy()
            H[:, self.n - 3 :] = self._R_wb
            return x[0:3] + self._R_wb @ x[self.n - 3 :], H
        # a given lever arm: H = [I 0] is constant; h on Python floats (a 3-vector's numpy
        # calls cost more than its arithmetic)
        b0, b1, b2 = self._p_bs_list if sensor is None else sensor.p_bs.tolist()
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = self._r
        x0, x1, x2 = self.kf.x[0:3, 0].tolist()
        h = [
            x0 + (r0 * b0 + r1 * b1 + r2 * b2),
            x1 + (r3 * b0 + r4 * b1 + r5 * b2),
            x2 + (r6 * b0 + r7 * b1 + r8 * b2),
        ]
        return np.array(h), self._H

    def measurement_dim(self, z: Measurement) -> int:
        """Size of the residual ``z`` gives: the position only."""
        del z
        return 3

    def predict_position(self, z: Measurement) -> FloatArray:
        """``h(x) = p_wb + R_wb p_bs``: the sensor position the filter expects [m], shape (3,)."""
        return self._h(z)[0]

    def transition(self) -> Transition:
        """``F`` and ``Q`` of the last step (the model is linear in ``x`` for the given attitude).

        ``F`` is a copy (the filter rewrites its own in place every step); ``Q`` is shared with
        the per-step-length cache, which never writes an array it handed out.
        """
        return Transition(self.kf.F.copy(), self.kf.Q)

    def linearize(self, z: Measurement) -> Linearization:
        """``ν = z − h(x)``, ``H`` and ``R`` of the sensor position at the current state."""
        return self._residual(z)[1]

    def _residual(self, z: Measurement) -> tuple[FloatArray, Linearization]:
        """``h(x)`` (3,) and the linearisation of ``z`` at the current state."""
        h, H = self._h(z)
        return h, Linearization(z.p_ws - h, H, self._R_of(z))  # ν = z − h(x)

    def _R_of(self, z: Measurement) -> FloatArray:
        """``R`` (3, 3) of ``z``: the tuning's, unless its sensor, message covariance or stamp differ."""
        plain = z.var is None or not self.tuning.measurement.use_message_covariance
        if z.sensor is None and z.stamp_var is None and plain:
            return self._R_meas  # the same for every measurement
        R: FloatArray = measurement_R(z, self.tuning, with_orientation=False)
        return R

    def correct(self, dx: FloatArray, dP: FloatArray) -> None:
        """``x = x + δx``, ``P = P − ΔP`` (symmetrised)."""
        P = self.kf.P - dP
        P = 0.5 * (P + P.T)
        check_covariance(P, self.name, self.t_ns)
        self.kf.x = self.kf.x + np.asarray(dx, dtype=np.float64).reshape(self.n, 1)
        self.kf.P = P

    def update(self, z: Measurement, gate: float | None = None) -> Innovation:
        """Correct with the measured sensor position.

        Without a gate, ``ν``, ``S`` and the NIS are filterpy's own (its ``y`` and ``S``), read after
        the update.
        """
        h, H = self._h(z)
        R = self._R_of(z)
        kf = self.kf
        if gate is None:
            # K = P Hᵀ S⁻¹; x = x + K ν; P = (I − K H) P (I − K H)ᵀ + K R Kᵀ
            kf.update(z.p_ws.reshape(3, 1), HJacobian=lambda _x: H, Hx=lambda _x: h.reshape(3, 1), R=R)
            nu_post: FloatArray = kf.y.ravel()  # ν = z − h(x), as filterpy formed it
            S_post: FloatArray = kf.S
            return Innovation(z.t_ns, nu_post, S_post, nis_of(nu_post, S_post), accepted=True)
        nu = z.p_ws - h  # ν = z − h(x)
        P = self.kf.P
        S = P[0:3, 0:3] + R if H is self._H else H @ P @ H.T + R  # S = H P Hᵀ + R; H = [I 0]
        nis = nis_of(nu, S)
        if self._rejects(nis, gate):
            return Innovation(z.t_ns, nu, S, nis, accepted=False)
        kf.update(z.p_ws.reshape(3, 1), HJacobian=lambda _x: H, Hx=lambda _x: h.reshape(3, 1), R=R)
        return Innovation(z.t_ns, nu, S, nis, accepted=True)

    def estimate(self) -> Estimate:
        """Copy of the state."""
        return Estimate(self.t_ns, self.kf.x.ravel().copy(), self.kf.P.copy())

    def estimate_arrays(self) -> tuple[int, FloatArray, FloatArray]:
        """``(t_ns, x, P)`` without copies (the filter's own arrays)."""
        return self.t_ns, self.kf.x.ravel(), self.kf.P

    def estimate_from(self, snapshot: Snapshot) -> Estimate:
        """The estimate at ``snapshot``; shares its arrays, which no restore ever writes."""
        x, P, *_ = snapshot.arrays
        return Estimate(-1 if snapshot.t_ns is None else snapshot.t_ns, x.ravel(), P)

    def _arrays(self) -> tuple[Any, ...]:
        """``x``, ``P``, ``R_wb``'s values and its quaternion (never written in place)."""
        return (self.kf.x, self.kf.P, self._r, self._q_in)

    def _load(self, arrays: tuple[Any, ...]) -> None:
        self.kf.x, self.kf.P, self._r, self._q_in = arrays
        self._R = None

    def _covariance(self) -> FloatArray:
        P: FloatArray = self.kf.P
        return P

    def _set_covariance(self, P: FloatArray) -> None:
        self.kf.P = P
