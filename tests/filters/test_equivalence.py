"""EKF = UKF = filterpy's linear KalmanFilter on a linear model (IMU attitude = identity)."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from estwork.conventions import gravity_w
from estwork.filters import ImuSample, Measurement, Tuning, make_filter
from estwork.filters.adapter import FilterpyAdapter
from estwork.filters.models import seed_F, seed_Q
from estwork.filters.tuning import MeasurementTuning, ProcessTuning

DT_NS = 10_000_000
TUNING = Tuning(
    process=ProcessTuning(accel_noise_density_mps2_per_rthz=0.05, accel_bias_rw_mps3_per_rthz=0.01),
    measurement=MeasurementTuning(position_std_m=0.02, use_message_covariance=False),
    ukf_alpha=0.5,
)


def _inputs(n: int, seed: int = 0) -> tuple[list[ImuSample], dict[int, Measurement]]:
    rng = np.random.default_rng(seed)
    imus = [
        ImuSample(k * DT_NS, rng.normal(0, 0.1, 3), rng.normal([0, 0, 9.81], 0.5), np.array([0.0, 0, 0, 1]))
        for k in range(1, n + 1)
    ]
    meas = {k: Measurement(k * DT_NS, k * DT_NS, rng.normal(0, 1, 3)) for k in range(5, n + 1, 5)}
    return imus, meas


def _linear_kf(
    x0: np.ndarray, P0: np.ndarray, imus: list[ImuSample], meas: dict[int, Measurement]
) -> KalmanFilter:
    kf = KalmanFilter(dim_x=9, dim_z=3, dim_u=3)
    kf.x, kf.P = x0.reshape(9, 1).copy(), P0.copy()
    dt = DT_NS * 1e-9
    B = np.zeros((9, 3))
    B[0:3] = 0.5 * dt * dt * np.eye(3)
    B[3:6] = dt * np.eye(3)
    H = np.hstack([np.eye(3), np.zeros((3, 6))])
    g = gravity_w()
    for k, imu in enumerate(imus, start=1):
        # x' = F x + B (f + g): the seed model with R = I is linear in x
        kf.predict(
            u=(imu.f_b + g).reshape(3, 1),
            B=B,
            F=seed_F(9, np.eye(3), dt, bias=True),
            Q=seed_Q(9, dt, TUNING.process, bias=True, lever=False),
        )
        if k in meas:
            kf.update(meas[k].p_ws.reshape(3, 1), R=0.02**2 * np.eye(3), H=H)
    return kf


def test_ekf_ukf_and_linear_kalman_filter_agree() -> None:
    imus, meas = _inputs(200)
    x0 = np.array([0.1, -0.2, 1.0, 0.0, 0.1, 0.0, 0.05, -0.02, 0.1])
    P0 = np.diag([0.01] * 3 + [0.1] * 3 + [0.04] * 3)
    results = []
    for name in ("ekf", "ukf"):
        f = make_filter(name, TUNING)
        f.initialize(x0, P0, 0)
        for k, imu in enumerate(imus, start=1):
            f.predict(imu)
            if k in meas:
                f.update(meas[k])
        results.append(f.estimate())
    kf = _linear_kf(x0, P0, imus, meas)
    for est in results:
        np.testing.assert_allclose(est.x, kf.x.ravel(), rtol=0, atol=1e-9)
        np.testing.assert_allclose(est.P, kf.P, rtol=0, atol=1e-9)


def test_a_users_filterpy_filter_runs_through_the_adapter() -> None:
    imus, meas = _inputs(100, seed=3)
    dt = DT_NS * 1e-9
    g = gravity_w()
    B = np.zeros((9, 3))
    B[0:3] = 0.5 * dt * dt * np.eye(3)
    B[3:6] = dt * np.eye(3)
    F = seed_F(9, np.eye(3), dt, bias=True)
    H = np.hstack([np.eye(3), np.zeros((3, 6))])
    adapter = FilterpyAdapter(
        ExtendedKalmanFilter(dim_x=9, dim_z=3),
        names=("px", "py", "pz", "vx", "vy", "vz", "bax", "bay", "baz"),
        fx=lambda x, imu, dt_s: F @ x + B @ (imu.f_b + g),
        F=lambda x, imu, dt_s: F,
        Q=lambda dt_s: seed_Q(9, dt_s, TUNING.process, bias=True, lever=False),
        hx=lambda x, z: x[:3],
        H=lambda x, z: H,
        R=lambda z: 0.02**2 * np.eye(3),
    )
    x0, P0 = np.zeros(9), np.eye(9) * 0.1
    adapter.initialize(x0, P0, 0)
    for k, imu in enumerate(imus, start=1):
        adapter.predict(imu)
        if k in meas:
            adapter.update(meas[k])
    kf = _linear_kf(x0, P0, imus, meas)
    np.testing.assert_allclose(adapter.estimate().x, kf.x.ravel(), atol=1e-9)
    np.testing.assert_allclose(adapter.estimate().P, kf.P, atol=1e-9)


def test_seed_defaults_are_the_slide_values() -> None:
    from pathlib import Path

    import estwork.filters
    from estwork.filters import default_tuning
    from estwork.filters.tuning import load_tuning

    shipped = Path(estwork.filters.__file__).parent / "tunings" / "seed_c3_ekf.toml"
    seed = load_tuning(shipped)
    assert seed.initial.x0 == (0.0, 0.0, 0.08, 0.0, 0.0, 0.0, 0.2, 0.1, -0.3)
    assert seed.initial.p0_var == (0.0,) * 9
    t = default_tuning("ekf")
    assert t.initial.x0 == () and t.initial.p0_var == ()  # the start comes from --init, not the contest's
    for tuning in (seed, t):
        Q = seed_Q(9, 0.01, tuning.process, bias=True, lever=False)
        np.testing.assert_array_equal(np.diag(Q), [1.6e-10] * 6 + [1.6e-7] * 3)
        assert tuning.measurement.position_std_m**2 == 1e-4
        assert not tuning.measurement.use_message_covariance
