"""Variable swash-plate pump (A4VG): delivery, flow limit and pressure cut-off, eqs. (2), (17)."""

from __future__ import annotations

from azimuthsim.jit import jitable
from azimuthsim.slewing.swash_plate import saturate


@jitable
def commanded_flow(
    swash_rad: float, speed_rad_per_s: float, gain_m3_per_rad2: float, flow_limit_m3_per_s: float
) -> float:
    """Eqs. (2), (17): Q_p = n_p * k_p * alpha, clipped to the flow limiter |Q_p| <= Q_max."""
    return saturate(speed_rad_per_s * gain_m3_per_rad2 * swash_rad, flow_limit_m3_per_s)


@jitable
def cut_off_flow(
    flow_command_m3_per_s: float,
    holding_flow_m3_per_s: float,
    pressure_Pa: float,
    pressure_limit_Pa: float,
) -> float:
    """Flow that enters the high-pressure chamber once the pressure limit acts.

    Ideal pressure limiting (Fig. 5i): at |p| = p_max the A4VG pressure cut-off (pump pushing
    against the pressure) de-strokes the pump, or the cross-port relief valve (motor over-running
    the pump) by-passes the difference, so that no more oil is compressed into the chamber. The
    chamber then receives exactly the holding flow, and dp/dt = 0. Below the limit the command
    passes unchanged.
    """
    if pressure_Pa >= pressure_limit_Pa and flow_command_m3_per_s > holding_flow_m3_per_s:
        return holding_flow_m3_per_s
    if pressure_Pa <= -pressure_limit_Pa and flow_command_m3_per_s < holding_flow_m3_per_s:
        return holding_flow_m3_per_s
    return flow_command_m3_per_s


@jitable
def delivered_flow(
    flow_command_m3_per_s: float, chamber_flow_m3_per_s: float, pressure_Pa: float
) -> float:
    """What the pump itself delivers while the pressure limit acts.

    When the pump pushes against the pressure it has built (command and pressure of one sign),
    the cut-off de-strokes it towards zero: it delivers the chamber's holding flow if that has the
    command's sign, else nothing (the cross-port relief valve then passes the holding flow). When
    the motor over-runs the pump (command against the pressure), the relief valve by-passes the
    difference and the pump delivers its command unchanged.
    """
    if chamber_flow_m3_per_s != flow_command_m3_per_s and flow_command_m3_per_s * pressure_Pa > 0:
        if chamber_flow_m3_per_s * flow_command_m3_per_s > 0:
            return chamber_flow_m3_per_s
        return 0.0
    return flow_command_m3_per_s


@jitable
def cut_off_delivery(
    flow_command_m3_per_s: float, pressure_Pa: float, pressure_limit_Pa: float,
    override_Pa: float,
) -> float:
    """Pump delivery under a pressure cut-off with a finite override band (``override_Pa`` > 0).

    While the pump pushes into the pressure it builds (command and pressure of one sign), the
    A4VG's pressure cut-off swivels it back: the delivery falls linearly from the command at
    |p| = p_max to zero at |p| = p_max + band (a proportional pressure controller with the
    band as its droop). Against the pressure (the motors over-run the pump) the command passes.
    """
    if flow_command_m3_per_s * pressure_Pa > 0.0:
        excess = (abs(pressure_Pa) - pressure_limit_Pa) / override_Pa
        if excess >= 1.0:
            return 0.0
        if excess > 0.0:
            return flow_command_m3_per_s * (1.0 - excess)
    return flow_command_m3_per_s


@jitable
def relief_flow(
    pressure_Pa: float, pressure_limit_Pa: float, override_Pa: float, flow_limit_m3_per_s: float,
) -> float:
    """Flow the cross-port relief valves pass from the high- to the low-pressure side [m^3/s].

    The valves crack at p_max + band and pass the pump's rated flow Q_max one band higher
    (a linear pressure override, the valve's flow gradient Q_max / band); the sign is that of p.
    """
    excess = abs(pressure_Pa) - pressure_limit_Pa - override_Pa
    if excess <= 0.0:
        return 0.0
    q = flow_limit_m3_per_s * excess / override_Pa
    return q if pressure_Pa > 0.0 else -q
