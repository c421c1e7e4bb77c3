"""Metrics of a slewing run: signed peaks, final values, settling time."""

from __future__ import annotations

import numpy as np

from azimuthsim.cosim.scheduler import SlewingRun


def signed_peak(x: np.ndarray) -> float:
    """The sample of largest magnitude, with its sign (how the paper quotes -1100 rpm)."""
    return float(x[int(np.argmax(np.abs(x)))])


def settling_time_s(run: SlewingRun, *, band_fraction: float = 0.02,
                    min_band_rad: float = 0.0) -> float:
    """First time after which the azimuth stays within a band around its final setpoint.

    The band is ``band_fraction`` of the commanded rotation (the usual 2 % criterion), but at
    least ``min_band_rad``. The final setpoint is the azimuth the thruster is steering to at the
    end (the last outer loop's motor-angle target over k). Returns inf if never settled.
    """
    final_target = run.steering_target_rad[-1]
    step = abs(final_target - run.azimuth_rad[0])
    band = max(band_fraction * step, min_band_rad)
    outside = np.abs(run.azimuth_rad - final_target) > band
    if outside[-1]:
        return float("inf")
    idx = np.nonzero(outside)[0]
    if idx.size == 0:
        return float(run.time_s[0])
    return float(run.time_s[idx[-1] + 1])


def time_to_fraction_s(run: SlewingRun, fraction: float) -> float:
    """First time the azimuth has covered ``fraction`` of the commanded travel, sign-correct:
    (azimuth - azimuth(0)) / (goal - azimuth(0)) >= fraction, the goal being the azimuth the
    thruster steers to at the end (as in :func:`settling_time_s`). 0 for no travel, inf if
    never reached. The one turn-time metric (constraints table, slewing-envelope study)."""
    az = run.azimuth_rad
    travel = float(run.steering_target_rad[-1]) - float(az[0])
    if travel == 0.0:
        return 0.0
    idx = np.nonzero((az - az[0]) / travel >= fraction)[0]
    return float(run.time_s[idx[0]]) if idx.size else float("inf")


def summary(run: SlewingRun) -> dict[str, float]:
    """Headline SI numbers of one run."""
    return {
        "final_azimuth_rad": float(run.azimuth_rad[-1]),
        "peak_slew_rate_rad_per_s": signed_peak(run.slew_rate_rad_per_s),
        "peak_motor_speed_rad_per_s": signed_peak(run.motor_speed_rad_per_s),
        "peak_pump_flow_m3_per_s": signed_peak(run.pump_flow_m3_per_s),
        "max_pressure_Pa": float(np.max(run.pressure_Pa)),
        "min_pressure_Pa": float(np.min(run.pressure_Pa)),
        "max_motor_torque_Nm": float(np.max(run.motor_torque_Nm)),
        "min_motor_torque_Nm": float(np.min(run.motor_torque_Nm)),
        "settling_time_s": settling_time_s(run),
    }


def reversal_times_s(time_s: np.ndarray, x: np.ndarray, threshold: float) -> np.ndarray:
    """Times at which ``x`` reverses direction by more than ``threshold``: a turning point
    counts once the signal has come back from its extreme by more than ``threshold`` (a
    hysteresis of that size, so noise and small wiggles below it do not count)."""
    times: list[float] = []
    if x.size == 0:
        return np.array(times)
    hi = lo = float(x[0])
    direction = 0  # +1 rising, -1 falling, 0 not yet known
    for t, v in zip(time_s.tolist(), x.tolist(), strict=True):
        if direction >= 0:
            hi = max(hi, v)
            if hi - v > threshold:  # fell back from a maximum
                if direction > 0:
                    times.append(t)
                direction, lo = -1, v
                continue
        if direction <= 0:
            lo = min(lo, v)
            if v - lo > threshold:  # rose back from a minimum
                if direction < 0:
                    times.append(t)
                direction, hi = 1, v
    return np.array(times)


def max_reversals_in_window(time_s: np.ndarray, x: np.ndarray, *, threshold: float,
                            window_s: float, after_s: float = 0.0) -> int:
    """The largest number of reversals of ``x`` by more than ``threshold``
    (:func:`reversal_times_s`) within any window of ``window_s``, from ``after_s`` on: the
    ringing count of the realistic set's requirement (pressure, 1 MPa, 1 s)."""
    sel = time_s >= after_s
    r = reversal_times_s(time_s[sel], x[sel], threshold)
    if r.size == 0:
        return 0
    return int(max(np.count_nonzero((r >= a) & (r < a + window_s)) for a in r))
