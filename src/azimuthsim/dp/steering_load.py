"""Hydrodynamic steering torque on an azimuth thruster in the DP loop (the T_L of eq. 6).

A ducted propeller in a cross-flow turns the stream it draws in into its own axis: the water
entering the disc with the transverse velocity v_perp leaves along the axis, so the thruster
takes the transverse momentum flux m_dot v_perp as a side force at the disc (a momentum balance
over the stream tube, the argument behind the side force of a propeller in oblique flow). It is
an order-of-magnitude model, rather a low one: the open-disc mass flow below is 1/sqrt(2) of a
ducted propeller's whose wake does not contract, and the duct's own ring-wing lift is left out.
The mass flow is that of Rankine-Froude actuator-disc momentum theory (the model behind the
bollard-pull relation T ~ n^2 of Fossen 2021 sec. 9.1):

    m_dot = rho A (V_a + u_i),   u_i = -V_a / 2 + sqrt(V_a^2 / 4 + |T| / (2 rho A))

with V_a >= 0 the axial inflow into the disc (flow from ahead of the thrust direction). The side
force acts at the disc, a lever d ahead of the vertical steering axis along the thrust direction
(d > 0: a pulling propeller whose nozzle sits ahead of the leg; d < 0: pushing). About the
steering axis (z down, positive = increasing azimuth, from +x towards +y):

    tau_steer = d m_dot (v_perp - d omega_az),   v_perp = v_w . (-sin a, cos a)

where v_w is the water velocity relative to the thruster's steering axis in b (current less
the hull's velocity there, u - r y, v + r x), a the azimuth and omega_az the slew rate: slewing
moves the disc sideways at d omega_az, so the term -d^2 m_dot omega_az damps the slewing (at full
thrust and 2.4 rpm about 18 kN m at the ring). Zero thrust and zero inflow give zero torque
(m_dot = 0); the torque is odd in the relative cross-flow. It reaches the motors
through the gear (eq. 15): T_L = -tau_steer / k at the motor shaft (eq. 6 subtracts T_L from
the drive; a torque that turns the azimuth forward helps positive motor rotation).

The lever d is not published for the FS-3510; docs/dp.md ("Loads on the slewing") argues the
value of the HYSY 286 layout and its size against the drive's stall torque.
"""

from __future__ import annotations

import math

from azimuthsim.jit import jitable


@jitable
def disc_mass_flow(thrust_N: float, axial_inflow_m_per_s: float, disc_area_m2: float,
                   rho_kg_per_m3: float) -> float:
    """m_dot = rho A (V_a + u_i) of actuator-disc momentum theory (module docstring) [kg/s]."""
    va = max(axial_inflow_m_per_s, 0.0)
    ui = -0.5 * va + math.sqrt(0.25 * va * va + abs(thrust_N) / (2.0 * rho_kg_per_m3
                                                                  * disc_area_m2))
    return rho_kg_per_m3 * disc_area_m2 * (va + ui)


@jitable
def steering_torque(thrust_N: float, azimuth_rad: float, slew_rate_rad_per_s: float,
                    water_u_m_per_s: float, water_v_m_per_s: float, propeller_diameter_m: float,
                    lever_m: float, rho_kg_per_m3: float) -> float:
    """tau_steer [N m] about the steering axis (module docstring); ``water_u/v``: the water
    velocity relative to the steering axis in b."""
    c, s = math.cos(azimuth_rad), math.sin(azimuth_rad)
    v_axial = -(water_u_m_per_s * c + water_v_m_per_s * s)  # flow into the disc from ahead
    v_perp = -water_u_m_per_s * s + water_v_m_per_s * c - lever_m * slew_rate_rad_per_s
    area = 0.25 * math.pi * propeller_diameter_m * propeller_diameter_m
    return lever_m * disc_mass_flow(thrust_N, v_axial, area, rho_kg_per_m3) * v_perp


@jitable
def motor_load_torque(steering_torque_Nm: float, gear_ratio: float) -> float:
    """T_L of eq. (6) at the motor shaft for a steering torque at the slewing ring."""
    return -steering_torque_Nm / gear_ratio
