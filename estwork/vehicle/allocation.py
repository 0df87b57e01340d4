"""Rotor allocation of the hexacopter: ``[τx, τy, τz, T] = A ω²`` and its pseudo-inverse.

``A`` is RotorS' ``calculateAllocationMatrix``: rotor ``i`` at angle ``a_i`` on an arm
of length ``l`` with direction ``d_i`` contributes ``τx = l b sin a_i``, ``τy = −l b cos a_i``,
``τz = −d_i b k_m`` and ``T = b`` per unit ω².  The inverse used by the controllers is
``ω² = A⁺ [J α; T]`` with ``A⁺ = Aᵀ (A Aᵀ)⁻¹`` and ω² clipped to ``[0, ω_max²]``.
"""

from __future__ import annotations

import numpy as np

from estwork.typing import FloatArray
from estwork.vehicle.params import VehicleParams

__all__ = ["Allocator", "allocation_matrix"]


def allocation_matrix(vp: VehicleParams) -> FloatArray:
    """``[τx, τy, τz, T] = A ω²`` (RotorS ``calculateAllocationMatrix``).

    Args:
        vp: Vehicle parameters.

    Returns:
        ``A`` [N m s²/rad², N s²/rad²], shape (4, n_rotors).
    """
    a = np.deg2rad(np.asarray(vp.rotor_angles_deg))
    d = np.asarray(vp.rotor_directions, dtype=np.float64)
    b, arm = vp.thrust_constant, vp.arm_length_m
    return np.vstack(
        [np.sin(a) * arm * b, -np.cos(a) * arm * b, -d * b * vp.moment_constant_m, np.full(len(a), b)]
    )


class Allocator:
    """Rotor speeds from angular acceleration and thrust: ``ω² = A⁺ [J α; T]``, clipped.

    Attributes:
        pinv: ``A⁺ = Aᵀ (A Aᵀ)⁻¹``, shape (n_rotors, 4).
        inertia: Diagonal of the inertia ``J`` [kg m²], shape (3,).
        w_max_sq: Largest ω² [rad²/s²].
    """

    def __init__(self, vp: VehicleParams) -> None:
        A = allocation_matrix(vp)  # noqa: N806
        self.pinv: FloatArray = A.T @ np.linalg.inv(A @ A.T)
        self.inertia: FloatArray = np.asarray(vp.inertia_kgm2, dtype=np.float64)
        self.w_max_sq: float = vp.max_rotor_speed_radps**2

    def rotor_speeds(self, alpha_b: FloatArray, thrust_n: float) -> FloatArray:
        """Rotor speeds for a body angular acceleration and a collective thrust.

        Args:
            alpha_b: Angular acceleration in the body [rad/s²], shape (3,).
            thrust_n: Collective thrust [N].

        Returns:
            Rotor speeds [rad/s], shape (n_rotors,).
        """
        w2 = self.pinv @ np.concatenate([self.inertia * alpha_b, [thrust_n]])
        return np.asarray(np.sqrt(np.clip(w2, 0.0, self.w_max_sq)), dtype=np.float64)
