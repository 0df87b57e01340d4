"""Index layout of the parameter, state and count vectors that the compiled kernels share.

The kernels take their scalars packed in two vectors (``fp`` float64, ``ip`` int64)
and report counts in one int64 vector, so that one compiled signature serves every
tuning and strategy.  Names here are plain module constants, which numba folds in.
"""

from __future__ import annotations

__all__ = [
    "COUNT_NAMES",
    "N_COUNTS",
    "N_FP",
    "N_IP",
    "STATUS_NAMES",
]

# ----------------------------------------------------------------- models and strategies
MODEL_EKF = 0
"""The seed EKF: ``x = [p_wb, v_wb, b_a]`` (9), IMU attitude as input."""
MODEL_ESKF = 1
"""The error-state INS: nominal ``[p_wb, v_wb, q_wb, b_a, b_g]`` (16), error covariance 15×15."""
MODEL_UKF = 2
"""The seed model on sigma points: ``x = [p_wb, v_wb, b_a]`` (9), IMU attitude as input."""
MODEL_UKF_ESKF = 3
"""The INS on sigma points: nominal ``[p_wb, v_wb, q_wb, b_a, b_g]`` (16), covariance 15×15 of
``[p, v, θ, b_a, b_g]`` with ``q_wb = q_ref ⊗ Exp(θ)``."""

STRATEGY_NAIVE = 0
STRATEGY_DROP = 1
STRATEGY_REPROCESS = 2

# ----------------------------------------------------------------- float parameters ``fp``
FP_GRAVITY = 0  # |g| [m/s²]; g_w = [0, 0, -|g|]
FP_P_BS = 1  # 3 values: sensor origin in the body [m]
FP_Q_BS = 4  # 4 values: sensor orientation in the body (x, y, z, w), unit
FP_KIN_STEP = 8  # 1.0: position/velocity noise as per-step variances, 0.0: accel density
FP_Q_PP = 9  # per-step position variance [m²]
FP_Q_VV = 10  # per-step velocity variance [m²/s²]
FP_S2_ACC = 11  # accel noise density² [(m/s²)²/Hz]
FP_BA_STEP = 12  # per-step accel-bias variance, NaN: from the density
FP_BA_D2 = 13  # accel-bias random walk density² [(m/s³)²/Hz]
FP_TH_STEP = 14  # per-step attitude variance, NaN: from the density
FP_TH_D2 = 15  # gyro noise density² [(rad/s)²/Hz]
FP_BG_STEP = 16  # per-step gyro-bias variance, NaN: from the density
FP_BG_D2 = 17  # gyro-bias random walk density² [(rad/s²)²/Hz]
FP_GATE_GAP_S = 18  # gate: seconds without an accepted update that release it
FP_GATE_THR3 = 19  # gate: NIS bound of a 3-dimensional residual
FP_GATE_THR6 = 20  # gate: NIS bound of a 6-dimensional residual
FP_UKF_SCALE = 21  # sigma points: λ + n (Merwe), the factor of P under the square root
FP_FORCE_ALIGNED = 22  # 1.0: ekf/ukf bias along the measured force only (imu_orientation force_aligned)
N_FP = 23

# ----------------------------------------------------------------- integer parameters ``ip``
IP_MODEL = 0
IP_STRATEGY = 1
IP_TOLERANCE_NS = 2  # drop: measurements older than this are dropped
IP_HORIZON_NS = 3  # reprocess: history horizon
IP_GATE_ON = 4
IP_GATE_MAX_REJECTIONS = 5
IP_FIRST = 6  # index of the IMU sample the filter starts at
IP_POSE_ORIENTATION = 7  # eskf: measurements carry an orientation (6-dim residual)
IP_CARRY = 8  # reprocess, ekf: carry a late correction through the stored steps (0: re-run them)
IP_LIGHT = 9  # reprocess: a step keeps its state and covariance only where a stamp may restore it
N_IP = 10

# ----------------------------------------------------------------- counts
C_STEPS = 0
C_APPLIED = 1
C_GATED = 2
C_DROPPED = 3
C_TOO_LATE = 4
C_REPROCESSED = 5
C_READMITTED = 6
C_REJECTED = 7
C_ROWS = 8  # innovation rows written
C_STATUS = 9  # one of STATUS_*
C_FAIL_INDEX = 10  # IMU index of the step that failed (or the last one done, for SINGULAR)
C_FAIL_T_NS = 11  # filter time when it failed [ns]
N_COUNTS = 12

COUNT_NAMES = (
    "imu_steps",
    "updates_applied",
    "updates_gated",
    "updates_dropped",
    "updates_too_late",
    "reprocessed_steps",
    "gate_readmissions",
    "gate_rejections",
)
"""Names of the first counts, in index order (``C_STEPS`` …  ``C_REJECTED``)."""

STATUS_OK = 0
STATUS_STATE_NOT_FINITE = 1
STATUS_COV_NOT_FINITE = 2
STATUS_COV_NEGATIVE = 3
STATUS_SINGULAR = 4  # S could not be inverted (filterpy raises LinAlgError)
STATUS_CAPACITY = 5  # the reprocess history outgrew its arrays (the wrapper retries larger)
STATUS_LIGHT = 6  # reprocess would restore a step kept without its covariance (the wrapper retries, all kept)

STATUS_NAMES = (
    "ok",
    "state_not_finite",
    "covariance_not_finite",
    "covariance_negative",
    "singular_innovation_covariance",
    "history_capacity",
    "history_entry_without_covariance",
)
"""Names of the statuses, in code order."""
