"""The Filter protocol and the values that pass through it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from estwork.typing import FloatArray

__all__ = [
    "Estimate",
    "Filter",
    "ImuSample",
    "Innovation",
    "Linearization",
    "LinearizedFilter",
    "Measurement",
    "SensorModel",
    "Snapshot",
    "Transition",
]


class ImuSample(NamedTuple):
    """One IMU sample, held over the interval that ends at its stamp.

    Attributes:
        t_ns: Sample stamp [ns].
        omega_b: Gyro ω_wb_b [rad/s], shape (3,).
        f_b: Specific force f_b [m/s²], shape (3,).
        q_wb: Orientation R_wb reported by the IMU (x, y, z, w), or None.
        R_wb: The same orientation as a rotation matrix, row-major, shape (9,), where the
            replay computed it for every sample at once
            (:func:`~estwork.conventions.quat_to_rotmat_rows` of ``q_wb``), or None.
        end_ns: For a sample restamped by :meth:`at`, its own stamp [ns] (the end of the
            interval it covers, where ``q_wb`` holds); None for a sample at its own stamp.
    """

    t_ns: int
    omega_b: FloatArray
    f_b: FloatArray
    q_wb: FloatArray | None = None
    R_wb: FloatArray | None = None
    end_ns: int | None = None

    def at(self, t_ns: int) -> ImuSample:
        """The same sample restamped (to split a step at a measurement stamp).

        A filter that takes ``q_wb`` as its attitude uses it for the whole interval's specific
        force, and for what it measures at ``t_ns`` the attitude interpolated between the step's
        start and ``end_ns``.
        """
        end = self.t_ns if self.end_ns is None else self.end_ns
        return ImuSample(t_ns, self.omega_b, self.f_b, self.q_wb, self.R_wb, end)


@dataclass(frozen=True, slots=True, eq=False)
class SensorModel:
    """The pose sensor a measurement came from: where it sits on the body and how noisy it is.

    A log with several pose sensors gives each measurement its sensor's model
    (Stone Soup's ``Detection.measurement_model``); filters read ``h``'s extrinsics
    and ``R`` from it, so every strategy gets the right model through ``update(z)``.

    Attributes:
        index: Position of the sensor in the replay's sensor list (0 = the first ``--pose-topic``).
        name: Topic or stream of the sensor.
        p_bs: Sensor origin in the body frame [m], shape (3,).
        q_bs: Sensor orientation in the body frame (x, y, z, w), shape (4,).
        position_std_m: Position noise σ [m] (used when the message carries no covariance).
        orientation_std_rad: Orientation noise σ [rad].
        use_message_covariance: Use the message's variances when it carries them.
    """

    index: int
    name: str
    p_bs: FloatArray
    q_bs: FloatArray
    position_std_m: float
    orientation_std_rad: float
    use_message_covariance: bool = True


class Measurement(NamedTuple):
    """A position or pose of the sensor frame ``s`` in the world.

    Attributes:
        t_ns: Measurement stamp [ns] (capture time).
        t_recv_ns: Arrival time [ns].
        p_ws: Sensor position [m], shape (3,).
        q_ws: Sensor orientation (x, y, z, w), or None for position-only sensors.
        var: Variances from the message ``(var_px, var_py, var_pz[, var_rx, var_ry, var_rz])``
            [m², rad²], or None.
        sensor: The sensor's model when the log has several pose sensors; None: the
            filter's tuning describes the (only) sensor.
        stamp_var: Position variance from the stamp's uncertainty, ``σ_t² v²`` per world
            axis [m²], shape (3,), added to the position block of ``R``; or None.
    """

    t_ns: int
    t_recv_ns: int
    p_ws: FloatArray
    q_ws: FloatArray | None = None
    var: FloatArray | None = None
    sensor: SensorModel | None = None
    stamp_var: FloatArray | None = None

    @property
    def lag_ns(self) -> int:
        """Arrival minus stamp [ns]."""
        return self.t_recv_ns - self.t_ns


class Innovation(NamedTuple):
    """What an update saw.

    Attributes:
        t_ns: Measurement stamp [ns].
        nu: Innovation ν = z ⊖ h(x), shape (k,).
        S: Innovation covariance, shape (k, k).
        nis: ``νᵀ S⁻¹ ν``.
        accepted: Whether the update was applied (False when gated).
    """

    t_ns: int
    nu: FloatArray
    S: FloatArray
    nis: float
    accepted: bool


class Estimate(NamedTuple):
    """A filter's state at one instant (copies).

    Attributes:
        t_ns: Time of the state [ns].
        x: State in the filter's output layout (``state_names``), shape (n,).
        P: Covariance of the filter's (error) state (``cov_names``), shape (m, m).
    """

    t_ns: int
    x: FloatArray
    P: FloatArray


class Snapshot(NamedTuple):
    """Copy of everything ``predict``/``update`` change; only the filter that took it reads it.

    Attributes:
        t_ns: Time of the state [ns], None before ``initialize``.
        arrays: The filter's own state (``x``, ``P`` and whatever else its steps change):
            copies that ``restore`` copies again (a snapshot can be restored many times), or
            references where the filter never writes those arrays in place.
    """

    t_ns: int | None
    arrays: tuple[Any, ...]


@runtime_checkable
class Filter(Protocol):
    """What every estwork filter provides (see DESIGN §3).

    ``state_names`` name the entries of ``Estimate.x`` (``px … baz``, ``qx … qw``);
    ``cov_names`` name the rows of ``Estimate.P`` (error-state names for error-state
    filters, e.g. ``thx`` for attitude).  ``blocks`` and ``cov_blocks`` map the block
    names of :mod:`estwork.filters.layout` (``position``, ``velocity``, ``attitude``,
    ``accel_bias``, ``gyro_bias``, ``lever_arm``) to slices of ``x`` and rows of ``P``;
    whatever needs a block asks for it by name.
    """

    name: ClassVar[str]
    needs_orientation: ClassVar[bool]
    state_names: tuple[str, ...]
    cov_names: tuple[str, ...]
    blocks: Mapping[str, slice]
    cov_blocks: Mapping[str, slice]

    def initialize(self, x0: FloatArray, P0: FloatArray, t_ns: int) -> None: ...

    def predict(self, imu: ImuSample) -> None: ...  # a sample at the current time: inputs only

    def measurement_dim(self, z: Measurement) -> int: ...

    def update(self, z: Measurement, gate: float | None = None) -> Innovation: ...

    def predict_position(self, z: Measurement) -> FloatArray:
        """``h(x)``'s position part: where the filter expects the sensor origin ``p_ws`` [m], shape (3,)."""
        ...

    def inflate_covariance(self, dP: FloatArray) -> None:
        """``P = P + dP`` (state and time unchanged), shape (m, m) as ``cov_names``."""
        ...

    def estimate(self) -> Estimate: ...

    def snapshot(self) -> Snapshot: ...

    def restore(self, snapshot: Snapshot) -> None: ...

    @property
    def t_ns(self) -> int: ...


@dataclass(frozen=True, slots=True)
class Transition:
    """The linearised transition of one predict step, ``δx' = F δx + w``, ``w ~ N(0, Q)``.

    Attributes:
        F: State (error-state) transition Jacobian ∂f/∂x, rows and columns as ``cov_names``,
            shape (m, m).
        Q: Process noise of the step, shape (m, m).
    """

    F: FloatArray
    Q: FloatArray


@dataclass(frozen=True, slots=True)
class Linearization:
    """A measurement's residual and Jacobian at the filter's current state, without updating.

    Attributes:
        nu: Innovation ``ν = z ⊖ h(x)``, shape (k,).
        H: Jacobian of ``h`` with respect to the (error) state, shape (k, m).
        R: Measurement covariance, shape (k, k).
    """

    nu: FloatArray
    H: FloatArray
    R: FloatArray


@runtime_checkable
class LinearizedFilter(Filter, Protocol):
    """A filter whose steps are (or are linearised to) ``F``, ``Q``, ``H``: the EKF family.

    What the one-correction delay strategies (``larsen``, ``retrodict``) ask of a filter:
    the transition of its last step, a measurement's residual and Jacobian at the current
    state, and a correction computed outside.  Unscented filters do not provide it.
    """

    def transition(self) -> Transition:
        """``F`` and ``Q`` of the last ``predict`` that advanced the time (references; do not modify)."""
        ...

    def linearize(self, z: Measurement) -> Linearization:
        """``ν``, ``H``, ``R`` of ``z`` at the current state (the state is not changed)."""
        ...

    def correct(self, dx: FloatArray, dP: FloatArray) -> None:
        """Apply a correction computed outside: ``x = x ⊞ δx``, ``P = P − ΔP`` (then any reset).

        Args:
            dx: Error-state correction, shape (m,).
            dP: Covariance reduction, shape (m, m).

        Raises:
            CovarianceError: The corrected covariance is not finite or has a negative variance.
        """
        ...


def nis_of(nu: FloatArray, S: FloatArray) -> float:
    """``νᵀ S⁻¹ ν`` through a Cholesky solve (inf where ``S`` is not positive definite, NaN where it has NaN).

    ``ν`` shape (k,), ``S`` (k, k).  Up to :data:`_SMALL_DIM` rows the factorisation runs on
    Python floats (a pose residual is 3 or 6 long, where numpy's per-call cost dominates).
    """
    k = len(nu)
    if k > _SMALL_DIM:
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return float("inf")
        u = np.linalg.solve(L, nu)
        return float(u @ u)
    s = S.tolist()
    v = nu.tolist()
    rows: list[list[float]] = []  # L, row by row
    total = 0.0
    for i in range(k):
        row = s[i]
        li: list[float] = []
        for j in range(i):
            lj = rows[j]
            acc = row[j]
            for m in range(j):
                acc -= li[m] * lj[m]
            li.append(acc / lj[j])
        d = row[i]
        for m in range(i):
            d -= li[m] * li[m]
        if not d > 0.0:
            return math.nan if math.isnan(d) else math.inf  # NaN propagates, as numpy's factorisation lets it
        li.append(math.sqrt(d))
        rows.append(li)
    w: list[float] = []  # forward substitution: L w = ν
    for i in range(k):
        li = rows[i]
        acc = v[i]
        for m in range(i):
            acc -= li[m] * w[m]
        wi = acc / li[i]
        w.append(wi)
        total += wi * wi
    return total


_SMALL_DIM = 6
"""Residuals up to this long get :func:`nis_of`'s Python-float Cholesky."""
