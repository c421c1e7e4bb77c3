"""The one linearisation of the plant: the Jacobian of ``slewing.plant.derivatives`` itself.

Everything linear in the package is derived from here, never typed in a second time: the
stability analysis of the integrator (``slewing.stability.jacobian``: eigenvalues, RK4 / Euler
amplification, recommended substeps) and the paper's linear model (``analysis.linear``: the
state space of eqs. 16, 4, 7 that the closed loop and its discretisation use). The closed
forms written out in those modules' docstrings (and the transfer functions of eqs. 8, 9) are
documentation, checked against this Jacobian by tests/test_numerics.py and tests/test_linear.py.

The state is (alpha, p, omega_M, theta_M), the input the swash command alpha_d. The partial
derivatives are central differences of ``derivatives`` with steps far inside its smooth pieces
(1e-7 rad of swash, 1e-6 of the pressure scale, 1e-6 of the friction smoothing speed): the
plant is linear in alpha, p and omega apart from the tanh of the friction law and the limiter,
so the truncation error is ~(h / w_s)^2 = 1e-12 of the friction slope and the rounding error
~1e-10 of the entries. At a kink (a saturation boundary) a central difference gives the mean of
the two one-sided slopes: evaluate away from kinks, or remove the limiter
(:func:`without_pressure_limiter`) for the "limiter not yet acting" case.
"""

from __future__ import annotations

import math

import numpy as np

from azimuthsim.slewing.plant import PlantConstants, derivatives

STATE_NAMES = ("alpha", "p", "omega_M", "theta_M")


def without_pressure_limiter(c: PlantConstants) -> PlantConstants:
    """The constants with the pressure limiter taken out (no cut-off, no relief): the plant as
    it is before the limiter acts."""
    return c._replace(pressure_limit_Pa=math.inf, pressure_override_Pa=0.0)


def only_viscous_friction(c: PlantConstants) -> PlantConstants:
    """The constants without the friction terms the paper's linear model leaves out: the
    pressure-proportional C_f of eq. (6) and the constant bearing/seal torque (B_M stays)."""
    return c._replace(coulomb_coefficient=0.0, constant_friction_Nm=0.0)


def plant_jacobian(
    c: PlantConstants, displacement_m3_per_rad: float, *, swash_rad: float = 0.0,
    pressure_Pa: float = 0.0, motor_speed_rad_per_s: float = 0.0,
    swash_command_rad: float = 0.0, load_torque_Nm: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(A, b): A = d f / d x (4 x 4) and b = d f / d alpha_d (4,) of ``plant.derivatives`` at
    the given point, state order :data:`STATE_NAMES` (theta_M does not enter f: its column is
    zero; its row is d theta_M/dt = omega_M)."""
    x0 = (swash_rad, pressure_Pa, motor_speed_rad_per_s)
    steps = (1e-7, 1e-6 * max(abs(pressure_Pa), 1e6), 1e-6 * c.smoothing_speed_rad_per_s)

    def f(x: list[float], u: float) -> np.ndarray:
        return np.array(derivatives(x[0], x[1], x[2], u, load_torque_Nm,
                                    displacement_m3_per_rad, c))

    A = np.zeros((4, 4))
    for j, h in enumerate(steps):
        hi, lo = list(x0), list(x0)
        hi[j] += h
        lo[j] -= h
        A[:, j] = (f(hi, swash_command_rad) - f(lo, swash_command_rad)) / (2.0 * h)
    hu = 1e-7
    b = (f(list(x0), swash_command_rad + hu) - f(list(x0), swash_command_rad - hu)) / (2.0 * hu)
    return A, b
