"""How far a slewing thruster can turn within the next outer period, from its present state.

The thrust allocation needs, per hydraulic azimuth and outer tick, the directions the thruster
can point to by the end of the period (qp-slew's wedge). The paper gives a hand-set rate bound
(eq. 20); a mean rate of a turn from rest ignores where the thruster is now (already slewing,
braking, loaded, degraded). Here the bound is the model itself: the thruster's own PD (eq. 11,
the far gain set of eq. 12, as for a half-turn command) and plant (slewing.plant) are run
forward over one outer period from the present state, once with a target half a turn ahead
(eq. 14 with delta_beta = +pi) and once half a turn back, inputs held (load torque, healthy
motors). The two azimuth changes bound the window [lo, hi] the thruster can reach.

Conservative by construction (:func:`slew_window`): a degraded thruster's window is cut to the
intact thruster's under the same load, and a loaded one's to the intact, unloaded thruster's,
all from the same state, so a loaded or degraded thruster never gets a larger window than the
intact (and unloaded) one, even where its model would turn faster (a flow-limited drive with
fewer motors, a load torque that pushes the turn along), and the window shrinks monotonically
as motors are lost.

Everything is ``@jitable``: :func:`fleet_slew_windows` runs compiled in the DP loop (dp.kernels)
and as Python in the readable paths and tests; `azimuthsim constraints` reports the same
function from rest.
"""

from __future__ import annotations

import math

from azimuthsim.jit import jitable
from azimuthsim.params.schema import SlewingParams
from azimuthsim.slewing.gear import azimuth_from_motor_angle, motor_angle_from_azimuth
from azimuthsim.slewing.pd_controller import Gains, swash_command
from azimuthsim.slewing.plant import REST, PlantConstants, PlantState, plant_constants, rk4_advance
from azimuthsim.slewing.slewing_system import swash_limit


@jitable
def reachable_turn(
    x: PlantState, direction: float, n_ticks: int, gear_ratio: float, gains: Gains,
    swash_limit_rad: float, load_torque_Nm: float, displacement_m3_per_rad: float,
    c: PlantConstants, inner_period_s: float, substeps: int,
) -> float:
    """Azimuth change [rad] after ``n_ticks`` inner periods of the PD (eq. 11) driving the plant
    towards a target half a turn in ``direction`` (+1 or -1) from the present motor angle."""
    target = x.motor_angle_rad + motor_angle_from_azimuth(direction * math.pi, gear_ratio)
    y = x
    for _ in range(n_ticks):
        alpha_d = swash_command(target, y.motor_angle_rad, y.motor_speed_rad_per_s, gains,
                                swash_limit_rad)
        y = rk4_advance(y, alpha_d, load_torque_Nm, displacement_m3_per_rad, c, inner_period_s,
                        substeps)
    if not math.isfinite(y.motor_angle_rad):
        return 0.0
    return azimuth_from_motor_angle(y.motor_angle_rad - x.motor_angle_rad, gear_ratio)


@jitable
def slew_window(
    x: PlantState, n_ticks: int, gear_ratio: float, gains: Gains, swash_limit_rad: float,
    load_torque_Nm: float, displacement_m3_per_rad: float, intact_swash_limit_rad: float,
    intact_displacement_m3_per_rad: float, c: PlantConstants, inner_period_s: float,
    substeps: int,
) -> tuple[float, float]:
    """(lo, hi): the azimuth changes [rad] reachable within ``n_ticks`` turning back and ahead
    as hard as the controller allows, each no larger than the intact thruster's under the same
    load and the intact, unloaded thruster's, from the same state (module docstring)."""
    hi = reachable_turn(x, 1.0, n_ticks, gear_ratio, gains, swash_limit_rad, load_torque_Nm,
                        displacement_m3_per_rad, c, inner_period_s, substeps)
    lo = reachable_turn(x, -1.0, n_ticks, gear_ratio, gains, swash_limit_rad, load_torque_Nm,
                        displacement_m3_per_rad, c, inner_period_s, substeps)
    degraded = displacement_m3_per_rad != intact_displacement_m3_per_rad
    if degraded:  # no more than the intact thruster under the same load
        hi = min(hi, reachable_turn(x, 1.0, n_ticks, gear_ratio, gains, intact_swash_limit_rad,
                                    load_torque_Nm, intact_displacement_m3_per_rad, c,
                                    inner_period_s, substeps))
        lo = max(lo, reachable_turn(x, -1.0, n_ticks, gear_ratio, gains,
                                    intact_swash_limit_rad, load_torque_Nm,
                                    intact_displacement_m3_per_rad, c, inner_period_s,
                                    substeps))
    if load_torque_Nm != 0.0:  # ... nor than the intact, unloaded one
        hi = min(hi, reachable_turn(x, 1.0, n_ticks, gear_ratio, gains, intact_swash_limit_rad,
                                    0.0, intact_displacement_m3_per_rad, c, inner_period_s,
                                    substeps))
        lo = max(lo, reachable_turn(x, -1.0, n_ticks, gear_ratio, gains,
                                    intact_swash_limit_rad, 0.0, intact_displacement_m3_per_rad,
                                    c, inner_period_s, substeps))
    if lo > hi:  # both sides pushed the same way by the clamp: the state's own drift
        mid = 0.5 * (lo + hi)
        lo = hi = mid
    return lo, hi


def slew_window_from_rest(
    p: SlewingParams, *, healthy_motors: int, load_torque_Nm: float, outer_period_s: float,
    inner_period_s: float,
) -> tuple[float, float]:
    """:func:`slew_window` of a thruster at rest (what `azimuthsim constraints` and the
    slewing-envelope study report as the allocation's slew limit per outer period)."""
    n_ticks = round(outer_period_s / inner_period_s)
    full = p.motor.motors_installed
    return slew_window(
        REST, n_ticks, p.motor.gear_ratio,
        Gains(p.controller.kp_far_rad_per_rad, p.controller.kd_far_rad_s_per_rad),
        swash_limit(p, healthy_motors), load_torque_Nm,
        p.total_displacement_m3_per_rad(healthy_motors), swash_limit(p, full),
        p.total_displacement_m3_per_rad(full), plant_constants(p), inner_period_s,
        p.numerics.substeps)
