"""Frames, constants and quaternion helpers: the only home of rotation conventions.

Quaternions are Hamilton, unit norm, stored **x, y, z, w** (ROS field order and
SciPy's default).  ``q_wb`` maps body vectors to world: ``v_w = R(q_wb) @ v_b``.
Other orders appear only at boundaries and are converted here
(:func:`xyzw_to_wxyz`, :func:`wxyz_to_xyzw`).  The world frame ``w`` is z-up with
gravity ``G_W = [0, 0, -9.81]`` m/s², as in the EuRoC contest simulator.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from estwork.typing import FloatArray

__all__ = [
    "GRAVITY_MPS2",
    "G_W",
    "QUAT_COLUMNS",
    "Mat3f",
    "Quatf",
    "Vec3f",
    "axis_rotmat_single",
    "canonical_quat_batch",
    "gravity_w",
    "mat3_multiply_floats",
    "quat_conjugate_single",
    "quat_exp_batch",
    "quat_exp_floats",
    "quat_exp_single",
    "quat_log_batch",
    "quat_log_floats",
    "quat_log_single",
    "quat_multiply_batch",
    "quat_multiply_floats",
    "quat_multiply_single",
    "quat_norm_error",
    "quat_slerp_batch",
    "quat_slerp_floats",
    "quat_to_rotmat_batch",
    "quat_to_rotmat_floats",
    "quat_to_rotmat_rows",
    "quat_to_rotmat_single",
    "relative_rotvec_batch",
    "right_jacobian",
    "right_jacobian_floats",
    "rotate_batch",
    "rotmat_to_quat_batch",
    "rpy_to_quat_batch",
    "skew",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]

GRAVITY_MPS2: float = 9.81
"""Magnitude of gravity used by default [m/s²] (contest simulator value)."""

G_W: FloatArray = np.array([0.0, 0.0, -GRAVITY_MPS2])
"""Gravity in the z-up world frame [m/s²], shape (3,)."""

QUAT_COLUMNS: tuple[str, str, str, str] = ("qx", "qy", "qz", "qw")
"""DataFrame column names of a quaternion, in storage order."""


def gravity_w(magnitude_mps2: float = GRAVITY_MPS2) -> FloatArray:
    """Gravity vector in the z-up world frame.

    Args:
        magnitude_mps2: |g| [m/s²].

    Returns:
        ``[0, 0, -magnitude_mps2]``, shape (3,).
    """
    return np.array([0.0, 0.0, -float(magnitude_mps2)])


def xyzw_to_wxyz(q_xyzw: FloatArray) -> FloatArray:
    """Reorder quaternions from x,y,z,w to w,x,y,z (evo, GTSAM, EuRoC CSV).

    Args:
        q_xyzw: Quaternions, shape (4,) or (N, 4).

    Returns:
        The same quaternions as w,x,y,z, same shape.
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    return q[..., [3, 0, 1, 2]]


def wxyz_to_xyzw(q_wxyz: FloatArray) -> FloatArray:
    """Reorder quaternions from w,x,y,z to x,y,z,w.

    Args:
        q_wxyz: Quaternions, shape (4,) or (N, 4).

    Returns:
        The same quaternions as x,y,z,w, same shape.
    """
    q = np.asarray(q_wxyz, dtype=np.float64)
    return q[..., [1, 2, 3, 0]]


# --------------------------------------------------------------------------- batch helpers
# Arrays of many samples, shape (N, 4) / (N, 3) (a single (4,) / (3,) works too).  Quaternion
# results are canonicalised to qw >= 0.  Products, rotations, Exp, Log, matrices and
# roll-pitch-yaw are numpy with libm's sin/cos/atan2 (Python's math) per sample, in the
# operation order of SciPy's ``Rotation`` (its Cython kernels): the same floats, bit for bit,
# without importing ``scipy.spatial`` (a few tenths of a second of a cold start, e.g. for
# ``estwork simulate``).  Matrix input and slerp still go through SciPy, imported inside.


def _libm(fn: Callable[..., float], *x: FloatArray) -> FloatArray:
    """``fn`` (``math.sin``, ``cos``, ``atan2``) on each element of the 1-D arrays ``x``.

    libm's results, as SciPy's Cython kernels get them (numpy's ufuncs may use SIMD
    implementations of their own, which need not round as libm does), shape (N,).
    """
    return np.fromiter(map(fn, *(a.tolist() for a in x)), dtype=np.float64, count=len(x[0]))


def _quat_rows(q_xyzw: FloatArray) -> tuple[FloatArray, bool]:
    """Quaternions as normalised rows (a copy, shape (N, 4)) and whether a single (4,) was given.

    Raises:
        ValueError: The shape is not (4,) or (N, 4), or a quaternion's norm is zero or NaN.
    """
    q, single = _rows(q_xyzw, 4, "quaternions")
    return _normalised(q), single


def _normalised(q: FloatArray) -> FloatArray:
    """Rows of ``q`` (N, 4) divided by their norm ``√(((x² + y²) + z²) + w²)``."""
    norm = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3])
    if not np.all(norm > 0.0):  # zero or NaN
        msg = "Found quaternions of zero or undefined (NaN) norm."
        raise ValueError(msg)
    return q / norm[:, None]


def _vec_rows(v: FloatArray) -> tuple[FloatArray, bool]:
    """Vectors as rows (a copy, shape (N, 3)) and whether a single (3,) was given."""
    return _rows(v, 3, "vectors")


def _rows(a: FloatArray, k: int, what: str) -> tuple[FloatArray, bool]:
    """``a`` as rows (a float64 copy, shape (N, k)) and whether a single (k,) was given.

    Raises:
        ValueError: The shape is not (k,) or (N, k).
    """
    rows = np.array(a, dtype=np.float64)
    single = rows.ndim == 1
    if single:
        rows = rows[None, :]
    if rows.ndim != 2 or rows.shape[1] != k:
        msg = f"Expected {what} of shape ({k},) or (N, {k}), got {np.shape(a)}."
        raise ValueError(msg)
    return rows, single


def _compose(p: FloatArray, q: FloatArray) -> FloatArray:
    """Rows of ``p ⊗ q`` (N, 4) from rows (N or 1, 4): ``p_w q_v + q_w p_v + p_v × q_v``."""
    if len(p) != len(q) and len(p) != 1 and len(q) != 1:
        msg = f"Cannot compose {len(p)} rotations with {len(q)}."
        raise ValueError(msg)
    px, py, pz, pw = p.T
    qx, qy, qz, qw = q.T
    out = np.empty((max(len(p), len(q)), 4))
    out[:, 0] = pw * qx + qw * px + (py * qz - pz * qy)
    out[:, 1] = pw * qy + qw * py + (pz * qx - px * qz)
    out[:, 2] = pw * qz + qw * pz + (px * qy - py * qx)
    out[:, 3] = pw * qw - px * qx - py * qy - pz * qz
    return out


def _matrices(q: FloatArray) -> FloatArray:
    """Rotation matrices (N, 3, 3) of unit quaternion rows (N, 4)."""
    x, y, z, w = q.T
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    m = np.empty((len(q), 3, 3))
    m[:, 0, 0] = x2 - y2 - z2 + w2
    m[:, 1, 0] = 2 * (xy + zw)
    m[:, 2, 0] = 2 * (xz - yw)
    m[:, 0, 1] = 2 * (xy - zw)
    m[:, 1, 1] = -x2 + y2 - z2 + w2
    m[:, 2, 1] = 2 * (yz + xw)
    m[:, 0, 2] = 2 * (xz + yw)
    m[:, 1, 2] = 2 * (yz - xw)
    m[:, 2, 2] = -x2 - y2 + z2 + w2
    return m


def _rotvecs(q: FloatArray) -> FloatArray:
    """Rotation vectors (N, 3) of unit quaternion rows (N, 4), angle in [0, π]."""
    x, y, z, w = q.T
    # the sign with w > 0 (ties on w = 0 broken by x, then y, then z)
    flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
    q = np.where(flip[:, None], q * -1.0, q)
    x, y, z, w = q.T
    angle = 2 * _libm(math.atan2, np.sqrt(x * x + y * y + z * z), w)
    small = angle <= 1e-3
    angle2 = angle * angle
    scale = np.where(small, 2 + angle2 / 12 + 7 * angle2 * angle2 / 2880, 1.0)
    large = ~small
    scale[large] = angle[large] / _libm(math.sin, angle[large] / 2)
    return scale[:, None] * q[:, :3]


def _axis_quats(angle_rad: FloatArray, axis: int) -> FloatArray:
    """Quaternion rows (N, 4) of rotations by ``angle_rad`` (N,) about the unit axis ``axis`` (0 = x)."""
    q = np.zeros((len(angle_rad), 4))
    q[:, 3] = _libm(math.cos, angle_rad / 2)
    q[:, axis] = _libm(math.sin, angle_rad / 2)
    return q


def _from_rotvecs(v: FloatArray) -> FloatArray:
    """Quaternion rows (N, 4) of rotation vector rows (N, 3), not canonicalised."""
    x, y, z = v.T
    angle = np.sqrt(x * x + y * y + z * z)
    small = angle <= 1e-3
    angle2 = angle * angle
    scale = np.where(small, 0.5 - angle2 / 48 + angle2 * angle2 / 3840, 1.0)
    large = ~small
    scale[large] = _libm(math.sin, angle[large] / 2) / angle[large]
    q = np.empty((len(v), 4))
    q[:, :3] = scale[:, None] * v
    q[:, 3] = _libm(math.cos, angle / 2)
    return q


def quat_norm_error(q_xyzw: FloatArray) -> FloatArray:
    """Deviation of each quaternion's norm from one, ``| |q| - 1 |``.

    Args:
        q_xyzw: Quaternions, shape (N, 4).

    Returns:
        Absolute norm error, shape (N,).
    """
    return np.asarray(np.abs(np.linalg.norm(np.asarray(q_xyzw, dtype=np.float64), axis=-1) - 1.0))


def canonical_quat_batch(q_xyzw: FloatArray) -> FloatArray:
    """Normalise quaternions and flip their sign so that ``qw >= 0``.

    Args:
        q_xyzw: Quaternions, shape (4,) or (N, 4), any non-zero norm.

    Returns:
        Unit quaternions with non-negative w, same shape.
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    sign = np.where(q[..., 3:4] < 0.0, -1.0, 1.0)
    return np.asarray(q * sign, dtype=np.float64)


def quat_to_rotmat_batch(q_xyzw: FloatArray) -> FloatArray:
    """Rotation matrices of quaternions.

    Args:
        q_xyzw: Unit quaternions ``q_ab``, shape (4,) or (N, 4).

    Returns:
        ``R_ab`` with ``v_a = R_ab @ v_b``, shape (3, 3) or (N, 3, 3).
    """
    q, single = _quat_rows(q_xyzw)
    m = _matrices(q)
    return m[0] if single else m


def rotmat_to_quat_batch(R_ab: FloatArray) -> FloatArray:  # noqa: N803
    """Quaternions of rotation matrices, canonicalised to ``qw >= 0``.

    Args:
        R_ab: Rotation matrices, shape (3, 3) or (N, 3, 3).

    Returns:
        ``q_ab`` as x,y,z,w, shape (4,) or (N, 4).
    """
    from scipy.spatial.transform import Rotation

    return canonical_quat_batch(Rotation.from_matrix(R_ab).as_quat())


def quat_multiply_batch(q_ab: FloatArray, q_bc: FloatArray) -> FloatArray:
    """Hamilton product ``q_ac = q_ab ⊗ q_bc``.

    Args:
        q_ab: Quaternions, shape (4,) or (N, 4).
        q_bc: Quaternions, shape (4,) or (N, 4).

    Returns:
        ``q_ac``, canonicalised to ``qw >= 0``.
    """
    a, single_a = _quat_rows(q_ab)
    b, single_b = _quat_rows(q_bc)
    q_ac = _normalised(_compose(a, b))
    return canonical_quat_batch(q_ac[0] if single_a and single_b else q_ac)


def rotate_batch(q_ab: FloatArray, v_b: FloatArray, *, inverse: bool = False) -> FloatArray:
    """Express vectors of frame b in frame a: ``v_a = R(q_ab) @ v_b``.

    Args:
        q_ab: Quaternions, shape (4,) or (N, 4).
        v_b: Vectors, shape (3,) or (N, 3).
        inverse: Apply ``R(q_ab)ᵀ`` instead (vectors of a expressed in b).

    Returns:
        ``v_a`` (or ``v_b`` when ``inverse``), shape (3,) or (N, 3).
    """
    q, single_q = _quat_rows(q_ab)
    v, single_v = _vec_rows(v_b)
    if len(q) != len(v) and len(q) != 1 and len(v) != 1:
        msg = f"Expected as many rotations as vectors (or a single one), got {len(q)} and {len(v)}."
        raise ValueError(msg)
    R_ab = _matrices(q)  # noqa: N806
    if inverse:
        R_ab = np.swapaxes(R_ab, -1, -2)  # noqa: N806
    if len(q) == 1 and len(v) == 1:
        v_a = np.matmul(R_ab, v[0])
    elif len(q) == 1:  # one rotation, many vectors: rows out, nothing transposed
        v_a = np.matmul(R_ab, v, axes=[(-2, -1), (-1, -2), (-1, -2)])[0]
    else:
        v_a = np.einsum("ijk,ik->ij", R_ab, v)
    return np.asarray(v_a[0] if single_q and single_v else v_a, dtype=np.float64)


def quat_exp_batch(dtheta: FloatArray) -> FloatArray:
    """Exponential map from a rotation vector to a quaternion, ``Exp(δθ)``.

    Args:
        dtheta: Rotation vectors [rad], shape (3,) or (N, 3).

    Returns:
        Unit quaternions x,y,z,w with ``qw >= 0``, shape (4,) or (N, 4).
    """
    v, single = _vec_rows(dtheta)
    q = _from_rotvecs(v)
    return canonical_quat_batch(q[0] if single else q)


def quat_slerp_batch(t_key_s: FloatArray, q_key_xyzw: FloatArray, t_s: FloatArray) -> FloatArray:
    """Spherical linear interpolation of key quaternions at times inside their span.

    Args:
        t_key_s: Key times [s], strictly increasing, shape (K,).
        q_key_xyzw: Key quaternions (any non-zero norm), shape (K, 4).
        t_s: Query times [s] within ``[t_key_s[0], t_key_s[-1]]``, shape (N,).

    Returns:
        Unit quaternions canonicalised to ``qw >= 0``, shape (N, 4).
    """
    if not len(t_s):
        return np.empty((0, 4))
    from scipy.spatial.transform import Rotation, Slerp

    t_key = np.asarray(t_key_s, dtype=np.float64)
    t_q = np.asarray(t_s, dtype=np.float64)
    # Only the keys that bracket the queries: each query interpolates between its two
    # neighbouring keys alone, so a few stamps of a long key series cost what they need.
    lo = max(int(np.searchsorted(t_key, t_q.min(), side="left")) - 1, 0)
    hi = min(max(int(np.searchsorted(t_key, t_q.max(), side="left")) + 1, lo + 2), len(t_key))
    keys = Rotation.from_quat(np.asarray(q_key_xyzw)[lo:hi])
    q = Slerp(t_key[lo:hi], keys)(t_q).as_quat()
    return canonical_quat_batch(q)


def quat_log_batch(q_xyzw: FloatArray) -> FloatArray:
    """Logarithm map from a quaternion to its rotation vector, ``Log(q)``.

    Args:
        q_xyzw: Unit quaternions, shape (4,) or (N, 4).

    Returns:
        Rotation vectors [rad] with angle in [0, π], shape (3,) or (N, 3).
    """
    q, single = _quat_rows(q_xyzw)
    rotvec = _rotvecs(q)
    return rotvec[0] if single else rotvec


def relative_rotvec_batch(q_wa: FloatArray, q_wb: FloatArray) -> FloatArray:
    """Rotation vectors of the relative rotations ``Log(q_waᵀ ⊗ q_wb)``.

    Args:
        q_wa: Unit quaternions, shape (4,) or (N, 4).
        q_wb: Unit quaternions, shape (4,) or (N, 4).

    Returns:
        ``Log(q_ab)`` [rad], angle in [0, π], in frame a, shape (3,) or (N, 3).
    """
    a, single_a = _quat_rows(q_wa)
    b, single_b = _quat_rows(q_wb)
    rotvec = _rotvecs(_normalised(_compose(a * np.array([-1.0, -1.0, -1.0, 1.0]), b)))
    return rotvec[0] if single_a and single_b else rotvec


def rpy_to_quat_batch(rpy_rad: FloatArray | tuple[float, float, float]) -> FloatArray:
    """Quaternions of roll-pitch-yaw angles (fixed axes x, y, z: ``R = Rz(yaw) Ry(pitch) Rx(roll)``).

    Args:
        rpy_rad: Roll, pitch, yaw [rad], shape (3,) or (N, 3).

    Returns:
        Unit quaternions x,y,z,w with ``qw >= 0``, shape (4,) or (N, 4).
    """
    rpy, single = _vec_rows(np.asarray(rpy_rad, dtype=np.float64))
    q = _axis_quats(rpy[:, 0], 0)  # fixed axes: q = q_z(yaw) ⊗ q_y(pitch) ⊗ q_x(roll)
    q = _compose(_axis_quats(rpy[:, 1], 1), q)
    q = _compose(_axis_quats(rpy[:, 2], 2), q)
    return canonical_quat_batch(q[0] if single else q)


# --------------------------------------------------------------------------- single-sample helpers
# Filters call these once per step: plain numpy on (3,)/(4,) arrays, no SciPy object overhead.
# Each agrees with its batch twin above (tests/test_conventions.py checks it), quaternions
# included: both canonicalise to qw >= 0.  They do not renormalise: give them unit inputs.


def skew(v: FloatArray) -> FloatArray:
    """Cross-product matrix ``[v]×`` with ``[v]× u = v × u``, shape (3, 3)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def axis_rotmat_single(axis: str, angle_rad: float) -> FloatArray:
    """Rotation matrix of one rotation about a coordinate axis.

    Args:
        axis: ``"x"``, ``"y"`` or ``"z"``.
        angle_rad: Angle [rad], right-handed about the axis.

    Returns:
        ``R`` with ``v_a = R @ v_b`` for frame b rotated by the angle from a, shape (3, 3).

    Raises:
        ValueError: When ``axis`` is not one of x, y, z.
    """
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    if axis == "x":
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    if axis == "y":
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    if axis == "z":
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    msg = f"axis must be 'x', 'y' or 'z', got {axis!r}"
    raise ValueError(msg)


def _floats(v: FloatArray) -> list[float]:
    """The entries of a small vector as Python floats (``float(c)`` of each; ``tolist`` when float64)."""
    if isinstance(v, np.ndarray) and v.dtype == np.float64:
        out: list[float] = v.tolist()
        return out
    return [float(c) for c in v]


def quat_to_rotmat_single(q_xyzw: FloatArray) -> FloatArray:
    """Rotation matrix of one unit quaternion; same result as the batch :func:`quat_to_rotmat_batch`.

    Args:
        q_xyzw: Unit quaternion ``q_ab``, shape (4,).

    Returns:
        ``R_ab`` with ``v_a = R_ab @ v_b``, shape (3, 3).
    """
    x, y, z, w = _floats(q_xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_multiply_single(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a ⊗ b`` of two unit quaternions (x, y, z, w), canonicalised.

    Same result as the batch :func:`quat_multiply_batch` for unit inputs, without renormalising.

    Args:
        a: Quaternion, shape (4,).
        b: Quaternion, shape (4,).

    Returns:
        ``a ⊗ b`` with ``qw >= 0``, shape (4,).
    """
    ax, ay, az, aw = _floats(a)
    bx, by, bz, bw = _floats(b)
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = aw * bw - ax * bx - ay * by - az * bz
    if w < 0.0:
        return np.array([-x, -y, -z, -w])
    return np.array([x, y, z, w])


def quat_conjugate_single(q: FloatArray) -> FloatArray:
    """Inverse (conjugate) of one unit quaternion, canonicalised.

    Args:
        q: Quaternion, shape (4,).

    Returns:
        ``q⁻¹`` with ``qw >= 0``, shape (4,).
    """
    if q[3] < 0.0:
        return np.array([q[0], q[1], q[2], -q[3]], dtype=np.float64)
    return np.array([-q[0], -q[1], -q[2], q[3]], dtype=np.float64)


def quat_exp_single(phi: FloatArray) -> FloatArray:
    """``Exp(φ)`` of one rotation vector as a unit quaternion, canonicalised.

    Same result as the batch :func:`quat_exp_batch`.

    Args:
        phi: Rotation vector [rad], shape (3,).

    Returns:
        Unit quaternion x,y,z,w with ``qw >= 0``, shape (4,).
    """
    angle = float(np.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2))
    if angle < 1e-8:
        half = 0.5 - angle * angle / 48.0  # sin(θ/2)/θ to second order
        return np.array([phi[0] * half, phi[1] * half, phi[2] * half, 1.0 - angle * angle / 8.0])
    s = np.sin(angle / 2) / angle
    c = np.cos(angle / 2)
    if c < 0.0:  # angle > π: -q is the same rotation with qw >= 0
        s, c = -s, -c
    return np.array([phi[0] * s, phi[1] * s, phi[2] * s, c])


def quat_log_single(q: FloatArray) -> FloatArray:
    """``Log(q)`` of one unit quaternion; same result as the batch :func:`quat_log_batch`.

    Args:
        q: Unit quaternion, shape (4,); ``q`` and ``-q`` give the same result.

    Returns:
        Rotation vector [rad] with angle in [0, π], shape (3,).
    """
    x, y, z, w = _floats(q)
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = float(np.sqrt(x * x + y * y + z * z))
    if n < 1e-8:
        return np.array([2 * x, 2 * y, 2 * z], dtype=np.float64) / max(w, 1e-300) * (1 - n * n / (3 * w * w))
    angle = 2.0 * float(np.arctan2(n, w))
    return np.array([x, y, z], dtype=np.float64) * (angle / n)


def right_jacobian(phi: FloatArray) -> FloatArray:
    """Right Jacobian of SO(3), ``Exp(φ + δ) ≈ Exp(φ) Exp(J_r(φ) δ)``, shape (3, 3)."""
    angle = float(np.linalg.norm(phi))
    K = skew(phi)  # noqa: N806
    if angle < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    a2 = angle * angle
    sh, ch = math.sin(angle / 2), math.cos(angle / 2)  # 1 − cos θ = 2 sin²(θ/2), sin θ = 2 sin(θ/2) cos(θ/2)
    return np.asarray(
        np.eye(3) - 2 * sh * sh / a2 * K + (angle - 2 * sh * ch) / (a2 * angle) * K @ K,
        dtype=np.float64,
    )


# --------------------------------------------------------------------------- plain-float helpers
# The single-sample maps on tuples of Python floats, for per-sample loops that make no array
# (horizon's output predictor).  Matrices are row-major 9-tuples.  Each agrees with its
# single-sample twin (tests/test_conventions.py); the product is not canonicalised.

Vec3f = tuple[float, float, float]
"""A 3-vector as Python floats."""

Quatf = tuple[float, float, float, float]
"""A quaternion (x, y, z, w) as Python floats."""

Mat3f = tuple[float, float, float, float, float, float, float, float, float]
"""A 3×3 matrix as Python floats, row-major."""


def quat_multiply_floats(a: Quatf, b: Quatf) -> Quatf:
    """Hamilton product ``a ⊗ b`` (x, y, z, w), not canonicalised (``±`` of :func:`quat_multiply_single`)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quat_normalize_floats(q: Quatf) -> Quatf:
    """``q / |q|`` (x, y, z, w)."""
    k = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] * k, q[1] * k, q[2] * k, q[3] * k)


def quat_to_rotmat_floats(q_xyzw: Quatf) -> Mat3f:
    """``R_ab`` of a unit quaternion ``q_ab``, row-major (as :func:`quat_to_rotmat_single` writes it)."""
    x, y, z, w = q_xyzw
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    )


def quat_to_rotmat_rows(q_xyzw: FloatArray) -> FloatArray:
    """:func:`quat_to_rotmat_floats` of every row at once: the same operations, the same bits.

    Args:
        q_xyzw: Quaternions ``q_ab`` (x, y, z, w), shape (N, 4) (used as given, not normalised).

    Returns:
        ``R_ab`` of each row, row-major, shape (N, 9).
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((len(q), 9))
    out[:, 0] = 1 - 2 * (y * y + z * z)
    out[:, 1] = 2 * (x * y - z * w)
    out[:, 2] = 2 * (x * z + y * w)
    out[:, 3] = 2 * (x * y + z * w)
    out[:, 4] = 1 - 2 * (x * x + z * z)
    out[:, 5] = 2 * (y * z - x * w)
    out[:, 6] = 2 * (x * z - y * w)
    out[:, 7] = 2 * (y * z + x * w)
    out[:, 8] = 1 - 2 * (x * x + y * y)
    return out


def quat_exp_floats(phi: Vec3f) -> Quatf:
    """``Exp(φ)`` of a rotation vector [rad], a unit quaternion with ``qw ≥ 0`` (:func:`quat_exp_single`)."""
    p0, p1, p2 = phi
    angle = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    if angle < 1e-8:
        half = 0.5 - angle * angle / 48.0  # sin(θ/2)/θ to second order
        return (p0 * half, p1 * half, p2 * half, 1.0 - angle * angle / 8.0)
    s = math.sin(angle / 2) / angle
    c = math.cos(angle / 2)
    if c < 0.0:  # angle > π: -q is the same rotation with qw >= 0
        s, c = -s, -c
    return (p0 * s, p1 * s, p2 * s, c)


def quat_log_floats(q: Quatf) -> Vec3f:
    """``Log(q)`` [rad] of a unit quaternion, angle in [0, π] (:func:`quat_log_single`)."""
    x, y, z, w = q
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-8:
        k = 2.0 / max(w, 1e-300) * (1 - n * n / (3 * w * w))
        return (x * k, y * k, z * k)
    k = 2.0 * math.atan2(n, w) / n
    return (x * k, y * k, z * k)


def quat_slerp_floats(a: Quatf, b: Quatf, s: float) -> Quatf:
    """The rotation a fraction ``s`` of the way from ``a`` to ``b``: ``a ⊗ Exp(s Log(a⁻¹ ⊗ b))``.

    Unit quaternions (x, y, z, w); the shorter way round (``Log`` takes the angle in [0, π]).
    """
    t0, t1, t2 = quat_log_floats(quat_multiply_floats((-a[0], -a[1], -a[2], a[3]), b))
    return quat_multiply_floats(a, quat_exp_floats((s * t0, s * t1, s * t2)))


def right_jacobian_floats(phi: Vec3f) -> Mat3f:
    """Right Jacobian ``J_r(φ)`` of SO(3), row-major (:func:`right_jacobian`).

    ``J_r = I − α[φ]× + β[φ]×²`` with ``α = (1 − cos θ)/θ²``, ``β = (θ − sin θ)/θ³``
    (½ and ⅙ below 1e-6 rad), both from the half angle: ``α = 2 sin²(θ/2)/θ²`` (no
    cancellation), ``sin θ = 2 sin(θ/2) cos(θ/2)`` (the sine and cosine ``Exp(φ)`` needs).
    """
    x, y, z = phi
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-6:
        a, b = 0.5, 1.0 / 6.0
    else:
        a2 = angle * angle
        sh, ch = math.sin(angle / 2), math.cos(angle / 2)
        a, b = 2 * sh * sh / a2, (angle - 2 * sh * ch) / (a2 * angle)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z  # [φ]×² = φφᵀ − θ²I
    return (
        1 - b * (yy + zz),
        a * z + b * xy,
        -a * y + b * xz,
        -a * z + b * xy,
        1 - b * (xx + zz),
        a * x + b * yz,
        a * y + b * xz,
        -a * x + b * yz,
        1 - b * (xx + yy),
    )


def mat3_multiply_floats(A: Mat3f, B: Mat3f) -> Mat3f:  # noqa: N803
    """``A B`` of two row-major 3×3 matrices given as 9 floats."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a1 * b3 + a2 * b6,
        a0 * b1 + a1 * b4 + a2 * b7,
        a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6,
        a3 * b1 + a4 * b4 + a5 * b7,
        a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6,
        a6 * b1 + a7 * b4 + a8 * b7,
        a6 * b2 + a7 * b5 + a8 * b8,
    )
