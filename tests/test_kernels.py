"""The compiled kernels (slewing.kernels) against the readable path they are compiled from.

Both paths evaluate the same ``@jitable`` element functions, so they agree to rounding (the
kernels fuse multiply-adds and evaluate tanh by mathfn.tanh_poly: the last bits differ). The
tolerance is 1e-9 of each column's scale (its largest magnitude in the readable run): speed, flow,
pressure, torque and swash all cross zero during a manoeuvre, where a pointwise relative error
means nothing, and an absolute bound at 1e-9 of the column's range is the same statement as
"relative 1e-9" everywhere the column is large.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numba
import numpy as np
import pytest

from azimuthsim.cosim.scheduler import SlewingRun, simulate_step
from azimuthsim.errors import DivergenceError, InputError
from azimuthsim.params import SlewingParams
from azimuthsim.scenarios import paper
from azimuthsim.slewing.azimuth_optimizer import TWO_PI, ieee_remainder

RTOL = 1e-9
WithSection = Callable[..., SlewingParams]

JOBS = [(t, opt, paper.ASYNC_PERIOD_S) for opt in (False, True) for t in paper.TARGETS_DEG]
JOBS.append((180.0, True, paper.SYNC_PERIOD_S))


def assert_runs_match(compiled: SlewingRun, python: SlewingRun) -> None:
    for field in dataclasses.fields(SlewingRun):
        a, b = getattr(compiled, field.name), getattr(python, field.name)
        assert a.shape == b.shape, field.name
        if field.name in ("time_s", "setpoint_rad"):
            assert np.array_equal(a, b), field.name
            continue
        scale = float(np.max(np.abs(b))) if b.size else 0.0
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale, err_msg=field.name)


@pytest.mark.parametrize(("target_deg", "optimize", "outer_s"), JOBS)
def test_compiled_step_matches_python_on_paper_scenarios(
    reference_params: SlewingParams, target_deg: float, optimize: bool, outer_s: float
) -> None:
    s = paper.step_scenario(target_deg, optimize, outer_period_s=outer_s)
    assert_runs_match(simulate_step(reference_params, s, engine="compiled"),
                      simulate_step(reference_params, s))


def test_compiled_step_matches_with_load_fault_and_offset(physical_params: SlewingParams) -> None:
    s = paper.step_scenario(-30.0, True, duration_s=8.0)
    s = dataclasses.replace(s, initial_azimuth_rad=math.radians(400.0), load_torque_Nm=40.0,
                            healthy_motors=4)
    assert_runs_match(simulate_step(physical_params, s, engine="compiled"),
                      simulate_step(physical_params, s))


def test_compiled_divergence_raises_the_same_diagnosis(
    physical_params: SlewingParams, with_section: WithSection
) -> None:
    p = with_section(physical_params, "motor",
                     shaft_inertia_kg_m2=physical_params.motor.shaft_inertia_kg_m2 / 100)
    coarse = with_section(p, "numerics", substeps=1)
    s = paper.step_scenario(90.0, False, duration_s=5.0)
    with pytest.raises(DivergenceError) as py_err:
        simulate_step(coarse, s)
    with pytest.raises(DivergenceError) as jit_err:
        simulate_step(coarse, s, engine="compiled")
    # the same tick and the same advice; the state printed may differ in its last digits (the
    # kernel fuses multiply-adds and evaluates tanh by mathfn.tanh_poly)
    py_msg, jit_msg = str(py_err.value), str(jit_err.value)
    assert jit_msg.split("(")[0] == py_msg.split("(")[0]
    advice = "fastest plant eigenvalue"
    assert jit_msg.split(advice)[1] == py_msg.split(advice)[1]
    assert "substeps" in jit_msg


def test_unknown_engine_is_an_input_error(paper_params: SlewingParams) -> None:
    s = paper.step_scenario(90.0, True, duration_s=1.0)
    with pytest.raises(InputError, match="engine"):
        simulate_step(paper_params, s, engine="fortran")


def test_compiled_ieee_remainder_equals_math_remainder() -> None:
    compiled = numba.njit(lambda x: ieee_remainder(x, TWO_PI))
    xs = [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -5 * math.pi, TWO_PI, -TWO_PI, 1e12,
          -1e12, 5e-324, math.nextafter(math.pi, 4.0), math.radians(185.0), math.radians(270.0)]
    xs += list(np.random.default_rng(0).uniform(-1e4, 1e4, 1000))
    for x in xs:
        r = math.remainder(float(x), TWO_PI)
        assert compiled(float(x)) == r and ieee_remainder(float(x), TWO_PI) == r, x
