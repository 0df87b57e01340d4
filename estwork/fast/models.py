"""The models' predict and update as the event loop calls them, chosen by the workspace's type.

The loop runs ``ekf``/``eskf`` with ``ws`` None and ``ukf``/``ukf-eskf`` with their
sigma-point workspace.  :func:`model_predict` and :func:`model_update` resolve at
compile time to the calls of one kind only, so each specialisation of the loop
compiles (and loads from the cache) its own two models and not the other two: numba
prunes a branch on ``ws is None`` only where ``ws`` is None, not where it is a tuple.
Within a kind the model code (``ip[IP_MODEL]``) picks the model at run time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba.core import types
from numba.extending import overload

from estwork.fast.ekf import ekf_predict, ekf_update
from estwork.fast.eskf import eskf_predict, eskf_update
from estwork.fast.layout import MODEL_EKF, MODEL_UKF, STATUS_OK, STATUS_SINGULAR
from estwork.fast.linalg import hold
from estwork.fast.ukf import ukf_predict, ukf_update
from estwork.fast.ukf_eskf import ukf_eskf_predict, ukf_eskf_update

__all__ = ["model_predict", "model_update"]

_INLINE: Any = {"forceinline": True, "error_model": "numpy"}


def model_predict(*args: Any) -> int:
    """``status = model_predict(model, x, P, aux, i, dt, imu, fp, scr, ws)``, compiled code only.

    Propagates ``x``, ``P`` over ``dt`` [s] with IMU sample ``i`` (``aux`` the attitude input
    of ``ekf``/``ukf``); returns ``STATUS_OK`` or the status of a covariance without a
    square root (sigma-point models).
    """
    del args
    msg = "model_predict runs inside compiled code only"
    raise NotImplementedError(msg)


def model_update(*args: Any) -> tuple[float, bool, int]:
    """``nis, accepted, status = model_update(model, x, P, aux, j, full, use_gate, threshold, ...)``.

    Compiled code only; the arguments continue ``fp, meas, scr, ws, covariance``.  Corrects
    with measurement ``j``; ``status`` is ``STATUS_OK``, ``STATUS_SINGULAR`` (S without
    inverse) or that of a covariance without a square root.  ``covariance`` False lets the
    ``ekf`` leave ``P`` as it was (:func:`estwork.fast.ekf.ekf_update`); the other models
    always update it.
    """
    del args
    msg = "model_update runs inside compiled code only"
    raise NotImplementedError(msg)


@overload(model_predict, jit_options=_INLINE)
def _predict_of(
    model: Any, x: Any, P: Any, aux: Any, i: Any, dt: Any, imu: Any, fp: Any, scr: Any, ws: Any
) -> Callable[..., int]:
    if isinstance(ws, types.NoneType):

        def plain(
            model: Any, x: Any, P: Any, aux: Any, i: Any, dt: Any, imu: Any, fp: Any, scr: Any, ws: Any
        ) -> int:
            omega, f_b, q_wb = imu[1], imu[2], imu[3]
            W, M, V = scr[0], scr[1], scr[2]
            if model == MODEL_EKF:
                ekf_predict(x, P, aux, q_wb, f_b, i, dt, fp, W)
            else:
                eskf_predict(x, P, omega, f_b, i, dt, fp, W, M, V)
            hold(x, P, aux, imu, fp, scr, omega, f_b, q_wb, W, M, V)
            return STATUS_OK

        return plain

    def sigma(
        model: Any, x: Any, P: Any, aux: Any, i: Any, dt: Any, imu: Any, fp: Any, scr: Any, ws: Any
    ) -> int:
        if model == MODEL_UKF:
            return ukf_predict(x, P, aux, imu[3], imu[2], i, dt, fp, ws)
        return ukf_eskf_predict(x, P, imu[1], imu[2], i, dt, fp, ws)

    return sigma


@overload(model_update, jit_options=_INLINE)
def _update_of(
    model: Any,
    x: Any,
    P: Any,
    aux: Any,
    j: Any,
    full: Any,
    use_gate: Any,
    threshold: Any,
    fp: Any,
    meas: Any,
    scr: Any,
    ws: Any,
    covariance: Any,
) -> Callable[..., tuple[float, bool, int]]:
    if isinstance(ws, types.NoneType):

        def plain(
            model: Any,
            x: Any,
            P: Any,
            aux: Any,
            j: Any,
            full: Any,
            use_gate: Any,
            threshold: Any,
            fp: Any,
            meas: Any,
            scr: Any,
            ws: Any,
            covariance: Any,
        ) -> tuple[float, bool, int]:
            p_ws, q_ws, r_diag = meas[2], meas[3], meas[4]
            W, M, V, nu = scr
            if model == MODEL_EKF:
                nis, accepted, ok = ekf_update(
                    x, P, aux, p_ws[j], r_diag[j], use_gate, threshold, fp, W, V, nu, covariance
                )
            else:
                nis, accepted, ok = eskf_update(
                    x, P, p_ws[j], q_ws[j], full, r_diag[j], use_gate, threshold, fp, W, M, V, nu
                )
            hold(x, P, aux, fp, meas, scr, p_ws, q_ws, r_diag, W, M, V, nu)
            return nis, accepted, STATUS_OK if ok else STATUS_SINGULAR

        return plain

    def sigma(
        model: Any,
        x: Any,
        P: Any,
        aux: Any,
        j: Any,
        full: Any,
        use_gate: Any,
        threshold: Any,
        fp: Any,
        meas: Any,
        scr: Any,
        ws: Any,
        covariance: Any,
    ) -> tuple[float, bool, int]:
        p_ws, q_ws, r_diag = meas[2], meas[3], meas[4]
        V, nu = scr[2], scr[3]
        if model == MODEL_UKF:
            return ukf_update(x, P, aux, p_ws[j], r_diag[j], use_gate, threshold, fp, ws, V[0], nu)
        return ukf_eskf_update(x, P, p_ws[j], q_ws[j], full, r_diag[j], use_gate, threshold, fp, ws, V[0], nu)

    return sigma
