"""Accuracy of an estimated trajectory against associated truth: RMSE, ATE and RPE.

Every function takes arrays already associated sample by sample (row ``i`` of the
estimate and of the truth belong to the same stamp ``t_ns[i]``).  Definitions follow
evo and rpg_trajectory_evaluation:

- ATE: position error after an :class:`~estwork.eval.align.Alignment`, ``eᵢ = p_trueᵢ − (s R p_estᵢ + t)``.
- RPE: for index pairs ``(i, j)``, ``E = (T_true,i⁻¹ T_true,j)⁻¹ (T_est,i⁻¹ T_est,j)``; the
  translation error is ``‖t(E)‖`` [m], the rotation error the angle of ``R(E)`` [deg].
- Attitude error: the angle of ``q_true⁻¹ ⊗ q_est`` [deg].
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estwork.conventions import canonical_quat_batch, quat_log_batch, quat_to_rotmat_batch
from estwork.errors import DataError
from estwork.eval.align import Alignment, AlignmentTransform, align
from estwork.typing import FloatArray, IntArray

__all__ = [
    "AteResult",
    "ErrorStats",
    "RpeResult",
    "RpeUnit",
    "VectorRmse",
    "ate",
    "attitude_error_deg",
    "attitude_error_rotvec",
    "attitude_rmse",
    "error_stats",
    "rpe",
    "rpe_pairs",
    "vector_rmse",
]


@dataclass(frozen=True, slots=True)
class ErrorStats:
    """Summary of non-negative error magnitudes (unit given by the caller).

    Attributes:
        rmse: Root mean square.
        mean: Mean.
        median: Median.
        max: Maximum.
        count: Number of samples.
    """

    rmse: float
    mean: float
    median: float
    max: float
    count: int

    def as_dict(self, prefix: str, unit: str) -> dict[str, float | int]:
        """``{prefix}_rmse_{unit}``, ``_mean_``, ``_median_``, ``_max_`` and ``{prefix}_count``."""
        return {
            f"{prefix}_rmse_{unit}": self.rmse,
            f"{prefix}_mean_{unit}": self.mean,
            f"{prefix}_median_{unit}": self.median,
            f"{prefix}_max_{unit}": self.max,
            f"{prefix}_count": self.count,
        }


def error_stats(magnitude: FloatArray) -> ErrorStats:
    """RMSE, mean, median and maximum of error magnitudes.

    Non-finite errors propagate (a diverged filter's RMSE is inf or nan, not an exception).

    Args:
        magnitude: Error magnitudes, shape (N,), N ≥ 1.

    Returns:
        The statistics.

    Raises:
        DataError: No samples.
    """
    e = np.asarray(magnitude, dtype=np.float64).ravel()
    if not len(e):
        msg = "No error samples to summarise; is the truth's span disjoint from the estimate's?"
        raise DataError(msg)
    return ErrorStats(
        rmse=float(np.sqrt(np.mean(e**2))),
        mean=float(np.mean(e)),
        median=float(np.median(e)),
        max=float(np.max(e)),
        count=len(e),
    )


@dataclass(frozen=True, slots=True)
class VectorRmse:
    """RMSE of a 3-vector error per axis and of its norm.

    Attributes:
        x: RMSE of the x component.
        y: RMSE of the y component.
        z: RMSE of the z component.
        norm: ``sqrt(mean(‖e‖²))``.
        count: Number of samples.
    """

    x: float
    y: float
    z: float
    norm: float
    count: int

    def as_dict(self, name: str, unit: str) -> dict[str, Any]:
        """``{name}_rmse_{unit}`` (norm) and ``{name}_rmse_xyz_{unit}`` ([x, y, z]), as in metrics.json."""
        return {f"{name}_rmse_{unit}": self.norm, f"{name}_rmse_xyz_{unit}": [self.x, self.y, self.z]}


def _vectors(a: FloatArray, b: FloatArray, width: int, what: str) -> tuple[FloatArray, FloatArray]:
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != width or x.shape != y.shape:
        msg = f"{what} needs two (N, {width}) arrays of one shape; got {x.shape} and {y.shape}"
        raise ValueError(msg)
    return x, y


def vector_rmse(error: FloatArray) -> VectorRmse:
    """Per-axis and norm RMSE of a 3-vector error (position [m], velocity [m/s], bias ...).

    Args:
        error: ``estimate − truth``, shape (N, 3), N ≥ 1 (non-finite values propagate).

    Returns:
        The RMSEs, in the unit of ``error``.

    Raises:
        DataError: No samples.
    """
    e = np.asarray(error, dtype=np.float64)
    if e.ndim != 2 or e.shape[1] != 3:
        msg = f"vector_rmse needs an (N, 3) error; got {e.shape}"
        raise ValueError(msg)
    norm = error_stats(np.linalg.norm(e, axis=1))
    x, y, z = (float(v) for v in np.sqrt(np.mean(e**2, axis=0)))
    return VectorRmse(x=x, y=y, z=z, norm=norm.rmse, count=norm.count)


def attitude_error_rotvec(q_est_wb: FloatArray, q_true_wb: FloatArray) -> FloatArray:
    """Attitude error as a body-frame rotation vector, ``Log(q_true⁻¹ ⊗ q_est)`` [rad].

    Args:
        q_est_wb: Estimated attitudes, x,y,z,w, shape (N, 4).
        q_true_wb: True attitudes, x,y,z,w, shape (N, 4).

    Returns:
        Rotation vectors [rad], angle in [0, π], shape (N, 3); NaN rows where either quaternion
        is not finite or has zero norm (a diverged filter's).
    """
    q_e, q_t = _vectors(q_est_wb, q_true_wb, 4, "attitude_error_rotvec")
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(q_e).all(axis=1) & np.isfinite(q_t).all(axis=1))
    norms = np.stack([np.linalg.norm(np.where(finite[:, None], q, 1.0), axis=1) for q in (q_e, q_t)])
    valid: NDArray[np.bool_] = np.asarray(finite & (norms > 0).all(axis=0))
    if not valid.all():
        out = np.full((len(q_e), 3), np.nan)
        if valid.any():
            out[valid] = attitude_error_rotvec(q_e[valid], q_t[valid])
        return out
    q_t_inv = canonical_quat_batch(q_t) * np.array([-1.0, -1.0, -1.0, 1.0])
    # q_true⁻¹ ⊗ q_est, Hamilton product, vectorised
    x1, y1, z1, w1 = q_t_inv.T
    x2, y2, z2, w2 = canonical_quat_batch(q_e).T
    dq = np.column_stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    )
    return quat_log_batch(canonical_quat_batch(dq))


def attitude_error_deg(q_est_wb: FloatArray, q_true_wb: FloatArray) -> FloatArray:
    """Angle of ``q_true⁻¹ ⊗ q_est`` [deg], shape (N,), in [0, 180]."""
    return np.asarray(np.degrees(np.linalg.norm(attitude_error_rotvec(q_est_wb, q_true_wb), axis=1)))


def attitude_rmse(q_est_wb: FloatArray, q_true_wb: FloatArray) -> VectorRmse:
    """RMSE of the attitude error [deg]: per body axis of its rotation vector, and of its angle.

    Args:
        q_est_wb: Estimated attitudes, x,y,z,w, shape (N, 4).
        q_true_wb: True attitudes, x,y,z,w, shape (N, 4).

    Returns:
        The RMSEs in degrees (``norm`` is the RMS of the error angle).
    """
    return vector_rmse(np.degrees(attitude_error_rotvec(q_est_wb, q_true_wb)))


@dataclass(frozen=True, slots=True)
class AteResult:
    """Absolute trajectory error: position error after an alignment.

    Attributes:
        alignment: The alignment used.
        transform: The fitted transform estimate → truth.
        error_m: ``‖p_true − (s R p_est + t)‖`` per sample [m], shape (N,).
        stats: Summary of ``error_m`` [m].
    """

    alignment: Alignment
    transform: AlignmentTransform
    error_m: FloatArray
    stats: ErrorStats

    def as_dict(self) -> dict[str, float | int]:
        """``ate_<alignment>_{rmse,mean,median,max}_m``, ``ate_<alignment>_count``; sim3 adds its scale."""
        out = self.stats.as_dict(f"ate_{self.alignment.value}", "m")
        if self.alignment is Alignment.SIM3:
            out["ate_sim3_scale"] = self.transform.s
        return out


def ate(p_est_wb: FloatArray, p_true_wb: FloatArray, alignment: Alignment | str = Alignment.SE3) -> AteResult:
    """Absolute trajectory error (evo's APE of the translation part after its alignment).

    Args:
        p_est_wb: Estimated positions [m], shape (N, 3).
        p_true_wb: Associated true positions [m], shape (N, 3).
        alignment: ``none``, ``se3``, ``posyaw`` or ``sim3``.

    Returns:
        The per-sample error and its RMSE, mean, median and maximum.

    Raises:
        DataError: Degenerate, empty or non-finite input.
    """
    kind = Alignment(alignment)
    p_e, p_t = _vectors(p_est_wb, p_true_wb, 3, "ate")
    transform = align(p_e, p_t, kind)
    error_m = np.linalg.norm(p_t - transform.apply(p_e), axis=1)
    return AteResult(kind, transform, error_m, error_stats(error_m))


class RpeUnit(Enum):
    """Unit of the window between the two poses of an RPE pair."""

    FRAMES = "frames"
    """Index distance (evo ``Unit.frames``)."""
    METERS = "m"
    """Distance travelled along the true path (evo ``Unit.meters``)."""
    SECONDS = "s"
    """Time between the stamps."""


def rpe_pairs(
    t_ns: IntArray,
    p_true_wb: FloatArray,
    delta: float,
    unit: RpeUnit | str,
    *,
    all_pairs: bool = False,
    rel_tol: float = 0.1,
) -> IntArray:
    """Index pairs ``(i, j)`` one window apart, chosen on the truth (evo's ``pairs_from_reference``).

    Consecutive pairs (``all_pairs=False``, evo's default) chain windows: each pair starts
    where the previous one ended, starting at index 0; a window ends at the first sample at
    least ``delta`` after its start (path length accumulated sample to sample, for metres).
    With ``all_pairs`` every index starts a window: for frames ``j = i + delta``; for metres
    and seconds ``j`` is the later sample whose distance (time) from ``i`` is closest to
    ``delta``, kept when within ``rel_tol·delta`` of it.

    Args:
        t_ns: Stamps [ns], shape (N,), increasing.
        p_true_wb: True positions [m], shape (N, 3).
        delta: Window length in ``unit`` (frames: a positive integer).
        unit: ``frames``, ``m`` or ``s``.
        all_pairs: Overlapping windows from every index.
        rel_tol: Relative tolerance of ``all_pairs`` windows in metres or seconds.

    Returns:
        Pairs, shape (M, 2), int64.

    Raises:
        DataError: No pair fits (the trajectory is shorter than one window).
        ValueError: A non-positive ``delta`` or a fractional number of frames.
    """
    kind = RpeUnit(unit)
    t = np.asarray(t_ns, dtype=np.int64)
    p = np.asarray(p_true_wb, dtype=np.float64)
    n = len(p)
    if not delta > 0 or (kind is RpeUnit.FRAMES and float(delta) != int(delta)):
        msg = f"RPE window must be positive (and whole for frames); got {delta} {kind.value}"
        raise ValueError(msg)
    if kind is RpeUnit.FRAMES:
        step = int(delta)
        if all_pairs:
            starts = np.arange(max(n - step, 0), dtype=np.int64)
            pairs = np.column_stack([starts, starts + step])
        else:
            ids = np.arange(0, n, step, dtype=np.int64)
            pairs = np.column_stack([ids[:-1], ids[1:]])
    else:
        if kind is RpeUnit.METERS:
            along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
            span = float(delta)
        else:
            along = (t - (t[0] if n else 0)).astype(np.float64)
            span = float(delta) * 1e9
        if all_pairs:
            rows: list[tuple[int, int]] = []
            for i in range(n - 1):
                rest = along[i + 1 :] - along[i]
                k = int(np.argmin(np.abs(rest - span)))
                if abs(rest[k] - span) <= rel_tol * span:
                    rows.append((i, i + 1 + k))
            pairs = np.array(rows, dtype=np.int64).reshape(-1, 2)
        elif kind is RpeUnit.METERS:
            # evo's filter_pairs_by_path: path since the last kept index, reset at each window end
            kept = [0]
            run = 0.0
            steps = np.diff(along)
            for i in range(1, n):
                run += float(steps[i - 1])
                if run >= span:
                    kept.append(i)
                    run = 0.0
            pairs = np.column_stack([kept[:-1], kept[1:]]).astype(np.int64)
        else:
            kept = [0]
            while True:
                j = int(np.searchsorted(along, along[kept[-1]] + span, side="left"))
                if j >= n:
                    break
                kept.append(j)
            pairs = np.column_stack([kept[:-1], kept[1:]]).astype(np.int64)
    if not len(pairs):
        msg = f"RPE window {delta} {kind.value} exceeds the trajectory ({n} samples); use a shorter one"
        raise DataError(msg)
    return np.asarray(pairs, dtype=np.int64)


@dataclass(frozen=True, slots=True)
class RpeResult:
    """Relative pose error over windows of one length.

    Attributes:
        delta: Window length, in ``unit``.
        unit: Window unit.
        pairs: Index pairs ``(i, j)``, shape (M, 2).
        translation_error_m: ``‖t(E)‖`` per pair [m], shape (M,).
        rotation_error_deg: Angle of ``R(E)`` per pair [deg], shape (M,).
        translation: Summary of ``translation_error_m`` [m].
        rotation: Summary of ``rotation_error_deg`` [deg].
    """

    delta: float
    unit: RpeUnit
    pairs: IntArray
    translation_error_m: FloatArray
    rotation_error_deg: FloatArray
    translation: ErrorStats
    rotation: ErrorStats

    def as_dict(self) -> dict[str, float | int]:
        """``rpe_<delta><unit>_trans_{rmse,...}_m`` and ``rpe_<delta><unit>_rot_{rmse,...}_deg``."""
        tag = f"rpe_{self.delta:g}{self.unit.value}"
        return self.translation.as_dict(f"{tag}_trans", "m") | self.rotation.as_dict(f"{tag}_rot", "deg")


def _poses(p_wb: FloatArray, q_wb: FloatArray) -> tuple[FloatArray, FloatArray]:
    return quat_to_rotmat_batch(canonical_quat_batch(q_wb)), np.asarray(p_wb, dtype=np.float64)


def rpe(
    t_ns: IntArray,
    p_est_wb: FloatArray,
    q_est_wb: FloatArray,
    p_true_wb: FloatArray,
    q_true_wb: FloatArray,
    *,
    delta: float,
    unit: RpeUnit | str,
    all_pairs: bool = False,
    rel_tol: float = 0.1,
) -> RpeResult:
    """Relative pose error: ``E = (T_true,i⁻¹ T_true,j)⁻¹ (T_est,i⁻¹ T_est,j)`` over windows.

    Equal to evo's ``RPE`` (translation part and rotation angle in degrees) with
    ``pairs_from_reference=True``; no alignment is needed, RPE is invariant to one.

    Args:
        t_ns: Stamps [ns], shape (N,).
        p_est_wb: Estimated positions [m], shape (N, 3).
        q_est_wb: Estimated attitudes x,y,z,w, shape (N, 4).
        p_true_wb: True positions [m], shape (N, 3).
        q_true_wb: True attitudes x,y,z,w, shape (N, 4).
        delta: Window length in ``unit``.
        unit: ``frames``, ``m`` (along the true path) or ``s``.
        all_pairs: Overlapping windows from every index (see :func:`rpe_pairs`).
        rel_tol: Relative window tolerance with ``all_pairs``.

    Returns:
        Per-pair errors and their summaries.

    Raises:
        DataError: No window fits in the trajectory.
    """
    p_e, p_t = _vectors(p_est_wb, p_true_wb, 3, "rpe")
    _vectors(q_est_wb, q_true_wb, 4, "rpe")
    if len(np.asarray(t_ns)) != len(p_e):
        msg = f"rpe needs one stamp per pose; got {len(np.asarray(t_ns))} stamps for {len(p_e)} poses"
        raise ValueError(msg)
    kind = RpeUnit(unit)
    pairs = rpe_pairs(t_ns, p_t, delta, kind, all_pairs=all_pairs, rel_tol=rel_tol)
    i, j = pairs[:, 0], pairs[:, 1]
    R_e, _ = _poses(p_e, q_est_wb)
    R_t, _ = _poses(p_t, q_true_wb)
    # relative poses: R_ij = R_iᵀ R_j, t_ij = R_iᵀ (p_j − p_i)
    R_e_ij = np.einsum("nki,nkj->nij", R_e[i], R_e[j])
    t_e_ij = np.einsum("nki,nk->ni", R_e[i], p_e[j] - p_e[i])
    R_t_ij = np.einsum("nki,nkj->nij", R_t[i], R_t[j])
    t_t_ij = np.einsum("nki,nk->ni", R_t[i], p_t[j] - p_t[i])
    # E = Δ_true⁻¹ Δ_est: R_E = R_tᵀ R_e, t_E = R_tᵀ (t_e − t_t)
    R_E = np.einsum("nki,nkj->nij", R_t_ij, R_e_ij)
    t_E = np.einsum("nki,nk->ni", R_t_ij, t_e_ij - t_t_ij)
    trans = np.linalg.norm(t_E, axis=1)
    # angle = atan2(‖vee(R − Rᵀ)‖ / 2, (tr R − 1) / 2): accurate at small and large angles alike
    vee = np.column_stack(
        [R_E[:, 2, 1] - R_E[:, 1, 2], R_E[:, 0, 2] - R_E[:, 2, 0], R_E[:, 1, 0] - R_E[:, 0, 1]]
    )
    rot = np.degrees(
        np.arctan2(np.linalg.norm(vee, axis=1) / 2.0, (np.trace(R_E, axis1=1, axis2=2) - 1.0) / 2.0)
    )
    return RpeResult(
        delta=float(delta),
        unit=kind,
        pairs=pairs,
        translation_error_m=trans,
        rotation_error_deg=rot,
        translation=error_stats(trans),
        rotation=error_stats(rot),
    )
