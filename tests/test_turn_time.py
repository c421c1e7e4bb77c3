"""The one turn-time metric (analysis.metrics.time_to_fraction_s) is sign-correct: a turn to
port takes as long as the mirror turn to starboard (the plant is odd in the swash command and
the friction is odd in the speed), and a turn that starts away from 0 is measured from its
start. The earlier constraints metric (azimuth >= 0.9 turn) gave 0 s for any negative turn."""

from __future__ import annotations

import math

import pytest

from azimuthsim.analysis.metrics import time_to_fraction_s
from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.params import load_params


@pytest.mark.parametrize("params", ["fs3510-realistic", "fs3510-paper"])
def test_mirror_turns_take_the_same_time(params: str) -> None:
    p = load_params(params)
    times = [time_to_fraction_s(simulate_step(p, StepScenario(
        target_rad=math.radians(sign * 90.0), duration_s=60.0)), 0.9) for sign in (1.0, -1.0)]
    assert 0.5 < times[0] < 60.0
    assert times[1] == times[0]


def test_a_turn_is_measured_from_where_it_starts() -> None:
    p = load_params("fs3510-realistic")
    from_zero = time_to_fraction_s(simulate_step(p, StepScenario(
        target_rad=math.radians(60.0), duration_s=30.0)), 0.9)
    from_100 = time_to_fraction_s(simulate_step(p, StepScenario(
        target_rad=math.radians(160.0), duration_s=30.0,
        initial_azimuth_rad=math.radians(100.0))), 0.9)
    # the same 60 deg turn; only the rounding of the larger angles differs
    assert from_100 == pytest.approx(from_zero, abs=0.011)
    assert time_to_fraction_s(simulate_step(p, StepScenario(
        target_rad=0.0, duration_s=5.0)), 0.9) == 0.0
