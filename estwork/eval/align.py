"""Trajectory alignment before an absolute error: none, SE(3), 4-DoF position + yaw, Sim(3).

All alignments solve the least-squares problem ``p_true ≈ s R p_est + t`` over
associated positions (Umeyama 1991).  ``posyaw`` restricts ``R`` to a rotation
about the gravity axis z and fixes ``s = 1``: the four directions a visual-inertial
estimator cannot observe, as rpg_trajectory_evaluation aligns VIO (Zhang and
Scaramuzza 2018).  ``se3`` and ``sim3`` match evo's ``align=True`` and
``align=True, correct_scale=True``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from estwork.conventions import canonical_quat_batch, quat_to_rotmat_batch, rotmat_to_quat_batch
from estwork.errors import DataError
from estwork.typing import FloatArray

__all__ = [
    "Alignment",
    "AlignmentTransform",
    "align",
    "posyaw_alignment",
    "umeyama_alignment",
]

_RANK_TOL = 1e-12
"""Relative singular value below which the cross-covariance is treated as rank deficient."""


class Alignment(Enum):
    """How an estimate is aligned to the truth before its absolute error is taken."""

    NONE = "none"
    """Identity: the estimate is already in the truth's frame."""
    SE3 = "se3"
    """Rotation and translation (6 DoF)."""
    POSYAW = "posyaw"
    """Translation and yaw about the world z axis (4 DoF), the unobservable directions of VIO."""
    SIM3 = "sim3"
    """Rotation, translation and scale (7 DoF), for monocular estimates."""


@dataclass(frozen=True, slots=True)
class AlignmentTransform:
    """A similarity ``p_true = s R p_est + t`` from the estimate's world into the truth's.

    Attributes:
        R: Rotation, shape (3, 3).
        t: Translation [m], shape (3,).
        s: Scale (1 unless Sim(3)).
    """

    R: FloatArray
    t: FloatArray
    s: float

    @classmethod
    def identity(cls) -> AlignmentTransform:
        """The transform of :attr:`Alignment.NONE`."""
        return cls(np.eye(3), np.zeros(3), 1.0)

    def apply(self, p_wb: FloatArray) -> FloatArray:
        """Positions in the truth's world frame.

        Args:
            p_wb: Estimated positions [m], shape (N, 3).

        Returns:
            ``s R p + t`` [m], shape (N, 3).
        """
        return np.asarray(self.s * np.asarray(p_wb, dtype=np.float64) @ self.R.T + self.t, dtype=np.float64)

    def apply_rotation(self, q_wb: FloatArray) -> FloatArray:
        """Attitudes in the truth's world frame, ``R ⊗ q_wb``.

        Args:
            q_wb: Estimated attitudes, quaternions x,y,z,w, shape (N, 4).

        Returns:
            Rotated attitudes x,y,z,w with ``qw >= 0``, shape (N, 4).
        """
        R_wb = quat_to_rotmat_batch(canonical_quat_batch(q_wb))
        return rotmat_to_quat_batch(np.einsum("ij,njk->nik", self.R, R_wb))


def _check(p_est: FloatArray, p_true: FloatArray, minimum: int) -> tuple[FloatArray, FloatArray]:
    src = np.asarray(p_est, dtype=np.float64)
    dst = np.asarray(p_true, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        msg = f"Alignment needs two (N, 3) position arrays of one shape; got {src.shape} and {dst.shape}"
        raise ValueError(msg)
    if len(src) < minimum:
        msg = f"Alignment needs at least {minimum} associated positions; got {len(src)}"
        raise DataError(msg)
    if not (np.isfinite(src).all() and np.isfinite(dst).all()):
        msg = "Alignment got non-finite positions; drop the rows outside the truth span first"
        raise DataError(msg)
    return src, dst


def umeyama_alignment(
    p_est: FloatArray, p_true: FloatArray, *, with_scale: bool = False
) -> AlignmentTransform:
    """Least-squares SE(3) or Sim(3) alignment ``p_true ≈ s R p_est + t`` (Umeyama 1991).

    The same closed form as ``evo.core.geometry.umeyama_alignment``.

    Args:
        p_est: Estimated positions [m], shape (N, 3), N ≥ 3.
        p_true: Associated true positions [m], shape (N, 3).
        with_scale: Estimate the scale ``s`` (Sim(3)); else ``s = 1`` (SE(3)).

    Returns:
        The transform.

    Raises:
        DataError: Fewer than three positions, non-finite ones, or positions that do not
            determine a rotation (all equal or all on one line).
    """
    src, dst = _check(p_est, p_true, 3)
    mu_src, mu_dst = src.mean(axis=0), dst.mean(axis=0)
    x_src, x_dst = src - mu_src, dst - mu_dst
    # Σ = 1/N Σᵢ (dstᵢ − μ_dst)(srcᵢ − μ_src)ᵀ = U D Vᵀ
    cov = x_dst.T @ x_src / len(src)
    U, d, Vt = np.linalg.svd(cov)
    if d[0] <= 0.0 or d[1] <= _RANK_TOL * d[0]:
        msg = (
            f"Alignment is degenerate: the {len(src)} positions are all equal or collinear "
            f"(singular values {d.tolist()}); use Alignment.NONE or a longer trajectory"
        )
        raise DataError(msg)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    # s = tr(D S) / σ²_src
    s = float(np.trace(np.diag(d) @ S) / np.mean(np.sum(x_src**2, axis=1))) if with_scale else 1.0
    return AlignmentTransform(R, mu_dst - s * R @ mu_src, s)


def posyaw_alignment(p_est: FloatArray, p_true: FloatArray) -> AlignmentTransform:
    """Least-squares translation + yaw alignment (4 DoF, rotation about world z, ``s = 1``).

    Maximising ``Σᵢ x_trueᵢ · R_z(θ) x_estᵢ`` over centred positions gives the closed form
    ``θ = atan2(Σ (x_e y_t − y_e x_t), Σ (x_e x_t + y_e y_t))`` (rpg_trajectory_evaluation's
    ``get_best_yaw``); then ``t = μ_true − R_z(θ) μ_est``.

    Args:
        p_est: Estimated positions [m], shape (N, 3), N ≥ 2.
        p_true: Associated true positions [m], shape (N, 3).

    Returns:
        The transform, with ``R`` a rotation about z.

    Raises:
        DataError: Fewer than two positions, non-finite ones, or no horizontal spread
            (yaw undetermined).
    """
    src, dst = _check(p_est, p_true, 2)
    mu_src, mu_dst = src.mean(axis=0), dst.mean(axis=0)
    x_src, x_dst = src - mu_src, dst - mu_dst
    a = float(np.sum(x_src[:, 0] * x_dst[:, 1] - x_src[:, 1] * x_dst[:, 0]))
    b = float(np.sum(x_src[:, 0] * x_dst[:, 0] + x_src[:, 1] * x_dst[:, 1]))
    spread = float(np.sqrt(np.sum(x_src[:, :2] ** 2) * np.sum(x_dst[:, :2] ** 2)))
    if spread <= 0.0 or np.hypot(a, b) <= _RANK_TOL * spread:
        msg = (
            f"Yaw alignment is degenerate: the {len(src)} positions have no horizontal spread "
            "that fixes the yaw; use Alignment.NONE or a trajectory that moves in x-y"
        )
        raise DataError(msg)
    theta = float(np.arctan2(a, b))
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return AlignmentTransform(R, mu_dst - R @ mu_src, 1.0)


def align(p_est: FloatArray, p_true: FloatArray, alignment: Alignment | str) -> AlignmentTransform:
    """The transform of one alignment kind.

    Args:
        p_est: Estimated positions [m], shape (N, 3).
        p_true: Associated true positions [m], shape (N, 3).
        alignment: An :class:`Alignment` or its value (``"none"``, ``"se3"``, ``"posyaw"``, ``"sim3"``).

    Returns:
        The transform (the identity for ``none``).

    Raises:
        DataError: Degenerate or non-finite positions (see the alignment functions).
        ValueError: An unknown alignment name or mismatched shapes.
    """
    kind = Alignment(alignment)
    if kind is Alignment.NONE:
        _check(p_est, p_true, 1)
        return AlignmentTransform.identity()
    if kind is Alignment.POSYAW:
        return posyaw_alignment(p_est, p_true)
    return umeyama_alignment(p_est, p_true, with_scale=kind is Alignment.SIM3)
