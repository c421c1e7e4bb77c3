"""Gain-scheduled PD swash-plate controller, eqs. (11), (12), on the motor-angle error (14).

    alpha_d = K_P e + K_D de/dt                                         (11)
    (K_P, K_D) = near gains if |delta_beta| <= pi/2, far gains otherwise (12)

e is the motor-angle error: the motor rotation delta_phi = k delta_beta of eq. (14) asked for at
the last outer tick, less what the motor has turned since. Between outer ticks the target is held,
so de/dt = -omega_M: the derivative acts on the measured motor speed (no derivative kick when the
outer loop updates the target). The output is saturated at the swash limit, or lower where the
controller limits the motor speed (:func:`speed_limited_swash`): a real slewing controller's
rate limit, with which the drive runs at its speed ceiling on large turns (docs/parameters.md).
"""

from __future__ import annotations

from typing import NamedTuple

from azimuthsim.jit import jitable
from azimuthsim.params.schema import ControllerParams
from azimuthsim.slewing.swash_plate import saturate


class Gains(NamedTuple):
    kp_rad_per_rad: float
    kd_rad_s_per_rad: float


@jitable
def gain_schedule(delta_beta_rad: float, threshold_rad: float, near: Gains, far: Gains) -> Gains:
    """Eq. (12) on flat values: ``near`` for |delta beta| <= threshold, else ``far``."""
    if abs(delta_beta_rad) <= threshold_rad:
        return near
    return far


def gain_sets(c: ControllerParams) -> tuple[Gains, Gains]:
    """The (near, far) gain sets of eq. (12) from the controller parameters."""
    return (Gains(c.kp_near_rad_per_rad, c.kd_near_rad_s_per_rad),
            Gains(c.kp_far_rad_per_rad, c.kd_far_rad_s_per_rad))


def scheduled_gains(delta_beta_rad: float, c: ControllerParams) -> Gains:
    """Eq. (12): the near set for |delta beta| <= threshold (pi/2 in the paper), else far."""
    near, far = gain_sets(c)
    return gain_schedule(delta_beta_rad, c.schedule_threshold_rad, near, far)


@jitable
def speed_limited_swash(
    swash_limit_rad: float, pump_gain_m3_per_s_per_rad: float, displacement_m3_per_rad: float,
    motor_speed_limit_rad_per_s: float,
) -> float:
    """Saturation of eq. (11): the swash range alpha_max, or the swash angle whose delivery
    n_p k_p alpha (eq. 17) feeds the healthy motors D_M at omega_max, if that is smaller
    (motor_speed_limit 0: no such limit, the paper's controller)."""
    if motor_speed_limit_rad_per_s > 0.0:
        return min(swash_limit_rad, displacement_m3_per_rad * motor_speed_limit_rad_per_s
                   / pump_gain_m3_per_s_per_rad)
    return swash_limit_rad


@jitable
def swash_command(
    motor_angle_target_rad: float, motor_angle_rad: float, motor_speed_rad_per_s: float,
    gains: Gains, swash_limit_rad: float,
) -> float:
    """Eq. (11) with e = target - theta_M and de/dt = -omega_M, saturated at +-alpha_max."""
    error = motor_angle_target_rad - motor_angle_rad
    error_rate = -motor_speed_rad_per_s
    return saturate(gains.kp_rad_per_rad * error + gains.kd_rad_s_per_rad * error_rate,
                    swash_limit_rad)
