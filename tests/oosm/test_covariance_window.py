"""The compiled covariance steps of ``horizon``'s output predictor against dense products of the
models' own ``F`` (:mod:`estwork.filters.models`), and its compiled INS step against the plain-float one."""

from __future__ import annotations

import numpy as np
import pytest

from estwork.conventions import (
    quat_exp_floats,
    quat_multiply_floats,
    quat_normalize_floats,
    quat_to_rotmat_floats,
)
from estwork.filters.models import ins_F, seed_bias_matrix, seed_F
from estwork.oosm import covariance_window as cw
from estwork.oosm.output_predictor import raw_step


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def _scratch(m: int, rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return np.zeros((rows, cw.ROW)), np.zeros((rows, m, m)), np.zeros((3, 16, 16)), np.zeros((8, 3, 3))


def _unit_q(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


@pytest.mark.parametrize("n", [6, 9, 12])
@pytest.mark.parametrize("force_aligned", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_the_seed_step_is_the_dense_product_with_seed_F(n: int, force_aligned: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    R_wb = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    f_b = rng.normal(0, 3, 3) + np.array([0.0, 0.0, 9.8])
    dt_s = 0.005 + 0.01 * rng.random()
    bias = n >= 9
    F = seed_F(n, R_wb, dt_s, bias=bias, f_b=f_b, force_aligned=force_aligned)
    B = seed_bias_matrix(R_wb, f_b, force_aligned=force_aligned)
    P0, Q = _spd(rng, n), np.diag(rng.random(n))
    blk, qw, W, M = _scratch(n, 4)
    P = P0.copy()
    cw.seed_step(P, True, tuple(B.ravel().tolist()), dt_s, Q, blk, qw, 2, n, W, M)
    np.testing.assert_allclose(P, F @ P0 @ F.T + Q, rtol=1e-13, atol=1e-12)
    assert blk[2, cw.DT] == dt_s
    np.testing.assert_array_equal(qw[2], Q)
    P_not = P0.copy()  # carry False: the row is written, P left
    cw.seed_step(P_not, False, tuple(B.ravel().tolist()), dt_s, Q, blk, qw, 1, n, W, M)
    np.testing.assert_array_equal(P_not, P0)


def _ins_case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    x_nom = np.concatenate([rng.normal(size=6), _unit_q(rng), rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3)])
    omega_b, f_b = rng.normal(0, 2, 3), rng.normal(0, 5, 3) + np.array([0, 0, 9.8])
    return x_nom, omega_b, f_b, 0.004 + 0.006 * rng.random()


@pytest.mark.parametrize("seed", range(5))
def test_the_ins_step_is_the_plain_float_step_and_the_dense_product_with_ins_F(seed: int) -> None:
    x_nom, omega_b, f_b, dt_s = _ins_case(seed)
    rng = np.random.default_rng(100 + seed)
    dq = tuple(_unit_q(rng).tolist())  # the predictor's accumulated correction
    q_raw = quat_normalize_floats(quat_multiply_floats((-dq[0], -dq[1], -dq[2], dq[3]), tuple(x_nom[6:10])))
    s = (*rng.normal(size=6).tolist(), *q_raw)  # raw state whose corrected attitude is x_nom's
    a = tuple((f_b - x_nom[10:13]).tolist())
    w = tuple((omega_b - x_nom[13:16]).tolist())
    P0, Q = _spd(rng, 15), np.diag(rng.random(15))
    blk, qw, W, M = _scratch(15, 3)
    P = P0.copy()
    out = cw.ins_step(P, True, s, dq, w, a, dt_s, Q, blk, qw, 1, W, M)
    # the state: q ⊗ Exp(w dt), then the raw (u, r) with the force in the new frame
    q_new = quat_normalize_floats(
        quat_multiply_floats(q_raw, quat_exp_floats((w[0] * dt_s, w[1] * dt_s, w[2] * dt_s)))
    )
    expected = raw_step(s, quat_to_rotmat_floats(q_new), a, dt_s) + q_new
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-14)
    # the covariance: F of the model at the corrected state (R(δq ⊗ q) = x_nom's attitude)
    F = ins_F(x_nom, omega_b, f_b, dt_s)
    np.testing.assert_allclose(P, F @ P0 @ F.T + Q, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("ins", [False, True])
def test_anchor_and_follow_are_the_dense_window_products(ins: bool) -> None:
    rng = np.random.default_rng(7)
    m = 15 if ins else 12
    rows, Fs, Qs = 9, [], []
    blk, qw, W, M = _scratch(m, rows)
    for k in range(1, rows):  # row 0: no step (the window's first state)
        Q = np.diag(rng.random(m) * 1e-3)
        if ins:
            x_nom, omega_b, f_b, dt_s = _ins_case(k)
            s = (0.0,) * 6 + tuple(x_nom[6:10].tolist())
            a = tuple((f_b - x_nom[10:13]).tolist())
            w = tuple((omega_b - x_nom[13:16]).tolist())
            cw.ins_step(np.zeros((m, m)), False, s, (0.0, 0.0, 0.0, 1.0), w, a, dt_s, Q, blk, qw, k, W, M)
            Fs.append(ins_F(x_nom, omega_b, f_b, dt_s))
        else:
            R_wb, dt_s = np.linalg.qr(rng.normal(size=(3, 3)))[0], 0.01 * (1 + rng.random())
            B = tuple(R_wb.ravel().tolist())
            cw.seed_step(np.zeros((m, m)), False, B, dt_s, Q, blk, qw, k, m, W, M)
            Fs.append(seed_F(m, R_wb, dt_s, bias=True))
        Qs.append(Q)

    def dense(P: np.ndarray, lo: int, hi: int, add_q: bool) -> np.ndarray:
        for k in range(lo, hi):
            P = Fs[k - 1] @ P @ Fs[k - 1].T + (Qs[k - 1] if add_q else 0.0)
        return P

    P_d, P_old, P_on = _spd(rng, m), _spd(rng, m), _spd(rng, m)
    P = np.zeros((m, m))
    cw.anchor(P, P_d, blk, qw, 0, rows, ins, W, M)  # row 0 holds no step and is skipped
    np.testing.assert_allclose(P, dense(P_d, 1, rows, True), rtol=1e-11, atol=1e-9)
    passed, lo = 2, 5  # the filter passed rows 2 … 4; rows 5 … 8 are still ahead of it
    D = P_d - dense(P_old, passed, lo, True)
    expected = P_on + dense(D, lo, rows, False)
    P = P_on.copy()
    cw.follow(P, P_d, P_old, blk, qw, passed, lo, rows, ins, np.zeros((m, m)), np.zeros((m, m)), W, M)
    np.testing.assert_allclose(P, 0.5 * (expected + expected.T), rtol=1e-10, atol=1e-8)


_COMPILE_CHECK = """
import json, sys
from estwork.filters.registry import default_tuning, make_filter
from estwork.oosm import covariance_window as cw
from estwork.oosm.output_predictor import OutputPredictor
from estwork.replay import replay
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

name = sys.argv[1]
kernels = {"seed_step": cw.seed_step, "ins_step": cw.ins_step, "anchor": cw.anchor, "follow": cw.follow}
log = synthetic_log(SyntheticSpec(duration_s=3.0), seed=2)
tuning = default_tuning(name)
OutputPredictor(make_filter(name, tuning))
before = {k: sorted(map(str, d.signatures)) for k, d in kernels.items()}
est = replay(log, name, "horizon", tuning, init="truth")
after = {k: sorted(map(str, d.signatures)) for k, d in kernels.items()}
print(json.dumps({"before": before, "after": after, "applied": est.stats.updates_applied}))
"""


@pytest.mark.parametrize(("filter_name", "step"), [("ekf", "seed_step"), ("eskf", "ins_step")])
def test_the_window_kernels_compile_before_the_replay_with_the_types_it_calls_them_with(
    filter_name: str, step: str
) -> None:
    """The predictor compiles its kernels when it is made, outside the replay's timed loop (a fresh
    process, so that nothing compiled them before): a replay then adds no signature; a compile inside
    the loop would show as a slow strategy in every comparison."""
    import json
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", _COMPILE_CHECK, filter_name],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    assert doc["applied"] > 0
    for kernel in (step, "anchor", "follow"):
        assert len(doc["before"][kernel]) == 1, kernel  # compiled (or loaded) when the predictor was made
    assert doc["after"] == doc["before"]
