"""Compiled (numba) kernels of the slewing loop: the same element functions, no second copy.

Every equation the kernels evaluate is an ``@jitable`` function of the readable modules
(swash_plate, pump, pressure, motors, plant, pd_controller, azimuth_optimizer, gear,
slewing_system): numba compiles that very source. The kernels only hold the loops and the
array bookkeeping:

* :func:`step_kernel`: the two-rate loop of ``cosim.scheduler.simulate`` for one thruster and a
  constant setpoint, in the same tick order (docs/architecture.md), filling preallocated arrays.

(The batch kernel of N independent thrusters, which nothing in the package calls, lives in
``benchmarks/batch_kernel.py``.)

``jit.cached_kernel`` compiles with ``cache=True`` (machine code in ``__pycache__``) and keys the
cache by the package's source as well: numba alone checks only this file's timestamp, not those
of the modules it calls, so an edited element function would otherwise keep its old machine
code.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from azimuthsim.jit import cached_kernel
from azimuthsim.slewing.pd_controller import Gains, swash_command
from azimuthsim.slewing.plant import (
    PlantConstants,
    PlantState,
    flows,
    rk4_advance,
)
from azimuthsim.slewing.slewing_system import OuterCommand, outer_command

KERNEL_OPTIONS: dict[str, Any] = {"error_model": "numpy", "fastmath": {"contract"}}
"""numba options of every kernel.

``error_model="numpy"``: no zero-division branch per division (it would keep loops scalar; a
division by zero gives inf/NaN, caught by the divergence checks). ``fastmath={"contract"}``:
the one relaxation of IEEE evaluation order allowed, a * b + c may be fused into one
multiply-add (rounded once instead of twice). Neither reassociation nor "no NaN/inf"
assumptions: the divergence checks must still see NaN. The kernels' results therefore differ
from the readable path's in the last bits only (tests/test_kernels.py bounds it)."""


def step_kernel(
    x0: np.ndarray, setpoint_rad: float, optimize: bool, gear_ratio: float,
    threshold_rad: float, near: Gains, far: Gains, swash_limit_rad: float,
    load_torque_Nm: float, displacement_m3_per_rad: float, c: PlantConstants, period_s: float,
    substeps: int, ratio: int, n_ticks: int, speed_bound_rad_per_s: float, out: np.ndarray,
    x_end: np.ndarray, command_delay_periods: int,
) -> int:
    """Two-rate loop of ``scheduler.simulate`` with a constant setpoint; fills ``out``.

    ``out`` has shape (8, n_ticks + 1): rows theta_M, omega_M, Q_pump, p, alpha, alpha_d,
    delta_beta, motor-angle target. Returns n_ticks when the run completes, or the tick k whose
    advance left the physical region (then ``x_end`` holds the state at t_{k+1} and rows
    0..k of ``out`` are filled); ``x_end`` is the last state either way.
    """
    x = PlantState(x0[0], x0[1], x0[2], x0[3])
    command = outer_command(setpoint_rad, x.motor_angle_rad, optimize, gear_ratio,
                            threshold_rad, near, far)
    # every outer update's command, so that outer tick j can use the one of j - delay
    # (StepScenario.command_delay_periods; delay 0: its own)
    history = np.empty((n_ticks // ratio + 1, 4))
    for k in range(n_ticks + 1):
        # 1. sample; 2. outer loop when due (always at k = 0); 3. inner PD; record row k
        if k % ratio == 0:
            j = k // ratio
            fresh = outer_command(setpoint_rad, x.motor_angle_rad, optimize, gear_ratio,
                                  threshold_rad, near, far)
            history[j, 0] = fresh.motor_angle_target_rad
            history[j, 1] = fresh.delta_beta_rad
            history[j, 2] = fresh.gains.kp_rad_per_rad
            history[j, 3] = fresh.gains.kd_rad_s_per_rad
            i = max(j - command_delay_periods, 0)
            command = OuterCommand(history[i, 0], history[i, 1],
                                   Gains(history[i, 2], history[i, 3]))
        alpha_d = swash_command(command.motor_angle_target_rad, x.motor_angle_rad,
                                x.motor_speed_rad_per_s, command.gains, swash_limit_rad)
        f = flows(x.swash_rad, x.pressure_Pa, x.motor_speed_rad_per_s,
                  displacement_m3_per_rad, c)
        out[0, k] = x.motor_angle_rad
        out[1, k] = x.motor_speed_rad_per_s
        out[2, k] = f.pump_delivery_m3_per_s
        out[3, k] = x.pressure_Pa
        out[4, k] = x.swash_rad
        out[5, k] = alpha_d
        out[6, k] = command.delta_beta_rad
        out[7, k] = command.motor_angle_target_rad
        x_end[0] = x.swash_rad
        x_end[1] = x.pressure_Pa
        x_end[2] = x.motor_speed_rad_per_s
        x_end[3] = x.motor_angle_rad
        if k == n_ticks:
            break
        # 4. advance the plant with the held inputs
        x = rk4_advance(x, alpha_d, load_torque_Nm, displacement_m3_per_rad, c, period_s,
                        substeps)
        if not (math.isfinite(x.swash_rad) and math.isfinite(x.pressure_Pa)
                and math.isfinite(x.motor_speed_rad_per_s)
                and math.isfinite(x.motor_angle_rad)) \
                or abs(x.motor_speed_rad_per_s) > speed_bound_rad_per_s:
            x_end[0] = x.swash_rad
            x_end[1] = x.pressure_Pa
            x_end[2] = x.motor_speed_rad_per_s
            x_end[3] = x.motor_angle_rad
            return k
    return n_ticks


step_kernel = cached_kernel(step_kernel, **KERNEL_OPTIONS)
