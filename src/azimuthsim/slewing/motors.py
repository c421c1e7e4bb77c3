"""Hydraulic motors driving the reduction gear: torque balance, eq. (6).

    J d2theta_M/dt2 = p D_M - B_M dtheta_M/dt - sign(dtheta_M/dt) |p| C_f D_M - T_L     (6)

(elastic load G = 0 as in the paper, p_s = 0), plus a constant bearing/seal friction T_c with
the same sign (a Coulomb term independent of pressure, Stribeck-free; docs/parameters.md; zero
in the paper's sets). D_M is the displacement of the healthy motors
together, so torque and flow scale with the healthy count. sign() is smoothed by tanh over
``smoothing_speed`` so that the right-hand side is Lipschitz (docs/numerics.md).
"""

from __future__ import annotations

from azimuthsim.jit import jitable, jitable_inline
from azimuthsim.mathfn import tanh


@jitable
def theoretical_torque(pressure_Pa: float, displacement_m3_per_rad: float) -> float:
    """T_g = (p_1 - p_s) D_M of eq. (6) with p_s = 0."""
    return pressure_Pa * displacement_m3_per_rad


@jitable_inline
def friction_torque(
    pressure_Pa: float, speed_rad_per_s: float, displacement_m3_per_rad: float,
    viscous_Nm_s_per_rad: float, coulomb_coefficient: float, smoothing_speed_rad_per_s: float,
    constant_friction_Nm: float,
) -> float:
    """Viscous plus Coulomb friction of eq. (6): pressure-proportional C_f |p| D_M plus T_c."""
    coulomb = constant_friction_Nm + coulomb_coefficient * abs(pressure_Pa) * (
        displacement_m3_per_rad)
    # the reciprocal is loop-invariant in a batch kernel (hoisted: one division less per call)
    return viscous_Nm_s_per_rad * speed_rad_per_s + coulomb * tanh(
        speed_rad_per_s * (1.0 / smoothing_speed_rad_per_s)
    )


@jitable
def angular_acceleration(
    drive_torque_Nm: float, friction_torque_Nm: float, load_torque_Nm: float, inertia_kg_m2: float
) -> float:
    """Eq. (6) solved for d(omega_M)/dt."""
    return (drive_torque_Nm - friction_torque_Nm - load_torque_Nm) * (1.0 / inertia_kg_m2)
