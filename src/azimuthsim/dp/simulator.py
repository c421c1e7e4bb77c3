"""The DP co-simulation: DP controller and allocation at the outer rate, hydraulic thrusters at
the inner rate, the vessel at the vessel rate (all integer multiples of the inner tick).

Tick order at inner tick k (t_k = k T_in), written down in docs/architecture.md:

1. faults due at t_k take effect (motors lost: the slewing displacement shrinks; thruster lost:
   it is marked unavailable, its propeller spins down and allocation re-plans without it);
2. if k is a vessel tick (k mod N_v = 0): record the row for t_k (vessel pose and velocity,
   errors, each thruster's commanded and actual azimuth and thrust, pressures);
3. if k is an outer tick (k mod N_out = 0): measure the pose (+ optional noise) and the wind,
   run the DP controller (reference model + nonlinear PID + wind feed-forward) -> tau_cmd, run the
   allocation with the thrusters' actual azimuths and availability -> thrust and azimuth commands
   (qp-slew: thrust planned within each hydraulic azimuth's reachable wedge, azimuth command =
   the unconstrained qp direction; docs/dp.md), and run each hydraulic thruster's slewing outer
   loop on its new azimuth command; hold all;
4. every tick: advance each thruster (propeller speed lag; slewing PD + plant) to t_{k+1};
5. if k is a vessel tick: the thrust (actual azimuths and thrusts at t_k) plus the environment
   force at t_k act on the vessel, held over the vessel period; RK4 to t_k + T_v.

Outer before inner when both fall due; the vessel sees the thrusters' state at the start of its
period (zero-order hold).

Execution: this function stops at the event ticks (outer ticks, faults, setpoint changes, the
end) for steps 1-3, and runs the ticks between two events through dp.kernels.dp_segment
(steps 2, 4 and 5), compiled or as plain Python (``engine``; docs/architecture.md).

Rows: the kernels record row k / N_v into one (rows, columns) array indexed by the absolute row
number (:class:`RowWindow`); the completed rows are handed on in blocks of :data:`CHUNK_ROWS`
to row sinks (:class:`RowSink`: the in-memory :class:`ColumnSink` by default, a parquet
writer and the metrics' accumulator for ``azimuthsim dp``) and their memory is given back, so
that a long run's memory stays flat (docs/performance.md).
"""

from __future__ import annotations

import math
import mmap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from azimuthsim import io
from azimuthsim.dp import thrusters as thr
from azimuthsim.dp.allocation import make_allocator
from azimuthsim.dp.dp_controller import add_measurement_noise, design_gains, dp_update
from azimuthsim.dp.dp_controller import initial_state as controller_initial_state
from azimuthsim.dp.environment import build_environment, environment_force, wind_forces_b
from azimuthsim.dp.kernels import (
    Commands,
    EnvironmentSamples,
    column_names,
    dp_segment,
    dp_segment_compiled,
    fleet_slew_windows,
    fleet_slew_windows_compiled,
    record_row,
)
from azimuthsim.dp.layout import active_sectors, in_sector
from azimuthsim.dp.scenario import DPScenario, Fault
from azimuthsim.dp.vessel import linear_damping, mass_matrix
from azimuthsim.errors import DivergenceError, InputError
from azimuthsim.slewing.azimuth_optimizer import shortest_rotation
from azimuthsim.timing import Clock

THRUSTER_MODES = ("ideal", "hydraulic")
ALLOCATORS = ("pinv", "qp", "qp-slew")


SECTOR_CLEARANCE_RAD = math.radians(2.0)
"""How far outside a forbidden sector's edge a hydraulic azimuth is steered when the wanted
direction lies inside the sector: twice the realistic set's largest overshoot (1 deg), so that
the slewing loop's overshoot and tracking error do not carry the thrust into the sector."""

IDEAL_WINDOW_RAD = math.pi
"""Half-width of the window of an ideal azimuth (it turns at once)."""


@dataclass(frozen=True, slots=True)
class DPRun:
    scenario: DPScenario
    thrusters_mode: str
    allocator: str
    columns: dict[str, np.ndarray]  # SI, one row per vessel tick
    thruster_names: tuple[str, ...]

    def to_dataframe(self) -> Any:
        """The run as a pandas DataFrame, one row per vessel tick: the columns of ``azimuthsim
        dp``'s timeseries.parquet, in edge units named in the column (``time_s``, ``north_m``,
        ``AZ1-port_azimuth_deg``, ``..._thrust_kN``; dp.edge_units.edge_block). Empty for a run
        whose rows went to sinks. pandas is an optional dependency (``pip install
        'azimuthsim[pandas]'``); without it, an ImportError saying so."""
        from azimuthsim.dp.edge_units import edge_block

        return io.dataframe(edge_block(self.columns))


ENGINES = ("compiled", "python")

CHUNK_ROWS = 36_000
"""Rows handed to the row sinks at a time (an hour at the default 10 Hz vessel rate): a
parquet row group of ``azimuthsim dp``, and the summation block of dp.metrics, which sums the
same blocks whether the rows come from memory or from a stream."""


class RowSink(Protocol):
    """Where the rows of a run go, block by block, in time order."""

    def begin(self, columns: Sequence[str], n_rows: int) -> None:
        """Called once before the first block: the column names (dp.kernels.column_names, SI)
        and the number of rows the run will record."""

    def write_rows(self, rows: np.ndarray) -> None:
        """The next rows, (m, columns), SI; valid only during the call (copy what is kept)."""


class ColumnSink:
    """The in-memory sink: every row, as one contiguous array per column (DPRun.columns)."""

    def __init__(self) -> None:
        self.columns: dict[str, np.ndarray] = {}
        self._filled = 0

    def begin(self, columns: Sequence[str], n_rows: int) -> None:
        self.columns = {c: np.zeros(n_rows) for c in columns}
        self._filled = 0

    def write_rows(self, rows: np.ndarray) -> None:
        m = rows.shape[0]
        for j, col in enumerate(self.columns.values()):
            col[self._filled:self._filled + m] = rows[:, j]
        self._filled += m


class RowWindow:
    """The run's rows as the kernels write them: one (n_rows, n_columns) float64 array indexed
    by the absolute row number, of which only the rows not yet handed on occupy memory.

    The array lies in a private anonymous memory mapping (zero pages until written); the rows
    handed on to the sinks are never written or read again, and their whole pages are given
    back to the system (madvise MADV_DONTNEED). Where the platform has no madvise the pages
    stay (memory as before, the streaming otherwise the same)."""

    def __init__(self, n_rows: int, n_columns: int, sinks: Sequence[RowSink],
                 chunk_rows: int | None = None) -> None:
        self._sinks = tuple(sinks)
        self._chunk = CHUNK_ROWS if chunk_rows is None else chunk_rows
        self._row_bytes = 8 * n_columns
        nbytes = max(1, n_rows * self._row_bytes)
        self._map: mmap.mmap | None = None
        if hasattr(mmap, "MADV_DONTNEED") and hasattr(mmap, "MAP_ANONYMOUS"):
            self._map = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
            flat = np.frombuffer(self._map, dtype=np.float64, count=n_rows * n_columns)
            self.rows = flat.reshape(n_rows, n_columns)
        else:  # pragma: no cover - platforms without madvise
            self.rows = np.zeros((n_rows, n_columns))
        self._done = 0  # rows handed on
        self._released = 0  # bytes given back, from the start

    def complete(self, n_rows_done: int) -> None:
        """Rows 0 .. n_rows_done - 1 are recorded: hand on every whole block among them."""
        while n_rows_done - self._done >= self._chunk:
            self._hand_on(self._chunk)

    def finish(self) -> None:
        """Every row is recorded: hand on the rest."""
        while self._done < self.rows.shape[0]:
            self._hand_on(min(self._chunk, self.rows.shape[0] - self._done))

    def _hand_on(self, m: int) -> None:
        block = self.rows[self._done:self._done + m]
        for s in self._sinks:
            s.write_rows(block)
        self._done += m
        if self._map is not None:
            end = (self._done * self._row_bytes) // mmap.PAGESIZE * mmap.PAGESIZE
            if end > self._released:
                self._map.madvise(mmap.MADV_DONTNEED, self._released, end - self._released)
                self._released = end


def _first_tick_at(clock: Clock, t_s: float, eps_s: float) -> int:
    """The first inner tick k with t_k >= t_s - eps_s."""
    k = max(0, math.ceil((t_s - eps_s) / clock.inner_period_s))
    while k > 0 and clock.time_s(k - 1) >= t_s - eps_s:
        k -= 1
    while clock.time_s(k) < t_s - eps_s:
        k += 1
    return k


ENVIRONMENT_BYTES_PER_SAMPLE = 256
"""Memory of one vessel step of the precomputed environment (dp.environment's series: wind
speed and direction, wave direction and drift, current, and the temporaries of their
synthesis), rounded up; the time series itself streams (:class:`RowWindow`) unless it is kept
in memory."""


def run_options(sc: DPScenario, thrusters: str, allocator: str, engine: str,
                duration_s: float | None, seed: int | None) -> tuple[float, int]:
    """The run's options checked (InputError), as simulate_dp checks them before it starts:
    (duration in s, seed of the environment), the scenario's where not given."""
    if thrusters not in THRUSTER_MODES:
        raise InputError(f"--thrusters must be one of {', '.join(THRUSTER_MODES)}, "
                         f"got {thrusters!r}")
    if allocator not in ALLOCATORS:
        raise InputError(f"--allocator must be one of {', '.join(ALLOCATORS)}, got {allocator!r}")
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    duration = sc.duration_s if duration_s is None else duration_s
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a finite positive number of seconds, got {duration!r}")
    sc.clock.ticks_for(float(duration))  # a whole number of ticks, within the tick counter
    rng_seed = sc.seed if seed is None else seed
    if isinstance(rng_seed, bool) or not isinstance(rng_seed, int) or rng_seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {rng_seed!r}")
    return float(duration), rng_seed


def _apply_faults_due(pending: list[Fault], t: float, fleet: thr.Fleet,
                      names: tuple[str, ...]) -> None:
    """Step 1 of the tick order: the faults due at t_k take effect (``pending`` in time order)."""
    while pending and pending[0].time_s <= t + 1e-12:
        f = pending.pop(0)
        i = names.index(f.thruster)
        if f.kind == "thruster-lost":
            fleet.lose_thruster(i)
        else:
            fleet.lose_motors(i, f.motors)


def simulate_dp(
    sc: DPScenario,
    *,
    thrusters: str = "hydraulic",
    allocator: str = "qp-slew",
    duration_s: float | None = None,
    seed: int | None = None,
    progress: Callable[[float], None] | None = None,
    engine: str = "compiled",
    slewing_params: str | None = None,
    sinks: Sequence[RowSink] | None = None,
) -> DPRun:
    """Run a DP scenario (module docstring for the tick order).

    ``sinks``: where the rows go (:class:`RowSink`, in blocks of :data:`CHUNK_ROWS`); None
    keeps them in memory (a :class:`ColumnSink`), as DPRun.columns. With sinks given,
    DPRun.columns is empty: what the sinks kept is theirs.

    ``slewing_params`` (a set name or TOML path) runs every hydraulic azimuth with that slewing
    parameter set instead of the layout's (``--slewing-params``).

    ``engine``: "compiled" runs the inner loop between outer events as the numba kernel
    dp.kernels.dp_segment_compiled, "python" runs the same function as plain Python (the
    readable path; same answers to the last bits, some 100 times slower).
    """
    duration, rng_seed = run_options(sc, thrusters, allocator, engine, duration_s, seed)

    clock = sc.clock
    n_ticks = clock.ticks_for(duration)
    nv = sc.vessel_ratio
    h_in = clock.inner_period_s
    h_v = nv * h_in
    specs = sc.thrusters
    names = tuple(s.name for s in specs)
    models = [thr.thruster_model(s, thrusters, slewing_params) for s in specs]
    thr.check_motor_faults(models, [(f.thruster, f.motors) for f in sc.faults
                                    if f.kind == "motors-lost"])
    columns = column_names(names)
    samples = n_ticks // nv + 2
    per_sample = ENVIRONMENT_BYTES_PER_SAMPLE + (8 * len(columns) if sinks is None else 0)
    io.check_memory(samples * per_sample, f"a DP run of {samples:,} vessel steps "
                                          f"({duration:g} s at {h_v:g} s)")
    fleet = thr.Fleet.build(models, 0.0)  # azimuths start pointing forward
    decay = np.array([math.exp(-h_in / s.thrust_time_constant_s) for s in specs])
    x = np.array([*sc.initial_eta_n, 0.0, 0.0, 0.0])  # (eta_n, nu_b)
    vk = sc.vessel.constants
    env = build_environment(sc.environment, sc.vessel, duration + h_v, h_v, rng_seed)
    noise_rng = np.random.default_rng(rng_seed + 1_000_003)
    gains = design_gains(mass_matrix(sc.vessel), linear_damping(sc.vessel), sc.controller)
    cstate = controller_initial_state(x[:3].copy())
    alloc = make_allocator(allocator, specs)
    steer = make_allocator("qp", specs) if allocator == "qp-slew" else None
    pending = sorted(sc.faults, key=lambda f: f.time_s)
    segment = dp_segment_compiled if engine == "compiled" else dp_segment
    windows_of = fleet_slew_windows_compiled if engine == "compiled" else fleet_slew_windows
    windows = np.zeros((len(specs), 2))
    is_azimuth = np.array([s.kind == "azimuth" for s in specs])
    hydraulic = np.array([m.hydraulic for m in models])

    n_rows = n_ticks // nv + 1
    memory = ColumnSink() if sinks is None else None
    targets: Sequence[RowSink] = [memory] if memory is not None else sinks or []
    for sink in targets:
        sink.begin(columns, n_rows)
    recorder = RowWindow(n_rows, len(columns), targets)
    out = recorder.rows
    tau_cmd = np.zeros(3)
    shortfall = np.zeros(3)
    thrust_cmd = np.zeros(len(specs))
    az_cmd = fleet.azimuth_rad.copy()
    setpoint = np.zeros(3)
    # the records the compiled segments read and update in place (dp.kernels)
    cmd = Commands(setpoint=setpoint, tau_cmd=tau_cmd, shortfall=shortfall,
                   azimuth_cmd_rad=az_cmd, thrust_cmd_N=thrust_cmd)
    env_samples = EnvironmentSamples(
        wind_speed_m_per_s=env.wind_speed_m_per_s, wind_from_n_rad=env.wind_from_n_rad,
        wave_from_n_rad=env.wave_from_n_rad, wave_drift_m2=env.wave_drift_m2,
        current_n_m_per_s=env.current_n_m_per_s)
    arrays = thr.fleet_arrays(fleet, decay)
    report_every = max(1, n_ticks // 200)
    # event ticks: where Python takes over (outer ticks, faults, setpoint changes, the end)
    events = set(range(0, n_ticks, clock.ratio)) | {n_ticks}
    events |= {_first_tick_at(clock, f.time_s, 1e-12) for f in pending}
    events |= {_first_tick_at(clock, sp.time_s, 0.0) for sp in sc.setpoints}
    ticks = sorted(k for k in events if k <= n_ticks)

    for idx, k in enumerate(ticks):
        t = clock.time_s(k)
        recorder.complete((k + nv - 1) // nv)  # the rows before t_k are recorded
        # 1. faults due at t_k
        _apply_faults_due(pending, t, fleet, names)
        sp = sc.setpoint_at(t)
        setpoint[:] = (sp.north_m, sp.east_m, sp.heading_rad)
        # 2. the row of t_k (before the outer update; the segments record the others)
        if k % nv == 0:
            kv = k // nv
            env_f = environment_force(
                float(env.wind_speed_m_per_s[kv]), float(env.wind_from_n_rad[kv]),
                float(env.wave_from_n_rad[kv]), float(env.wave_drift_m2[kv]), float(x[2]),
                float(x[3]), float(x[4]), vk)
            record_row(out, kv, t, x, cmd, env_f, fleet.thrust_N(), fleet.azimuth_rad, arrays)
            if not np.all(np.isfinite(x)):
                raise _diverged(t, x)
        if k == n_ticks:
            break
        # 3. outer loop when due
        if clock.outer_due(k):
            eta, nu = x[:3].copy(), x[3:].copy()
            eta_m, nu_m = add_measurement_noise(eta, nu, noise_rng, sc.position_noise_std_m,
                                                sc.heading_noise_std_rad)
            ff = np.zeros(3)
            if sc.controller.wind_feedforward:
                ws, wd = env.wind_speed_m_per_s[k // nv], env.wind_from_n_rad[k // nv]
                ff = wind_forces_b(float(ws), float(wd), eta_m, nu_m, sc.vessel)
            cstate, tau = dp_update(cstate, eta_m, nu_m, setpoint.copy(), ff, sc.outer_period_s,
                                    gains, sc.controller)
            tau_cmd[:] = tau
            avail = fleet.available > 0.5
            az_now = fleet.azimuth_rad.copy()
            # each hydraulic azimuth's reachable window this period (slewing.reach), handed to
            # the allocation as a centre and a half-width; ideal azimuths turn at once
            windows_of(f=arrays, n_ticks=clock.ratio, inner_period_s=h_in, out=windows)
            centre = np.where(hydraulic, az_now + 0.5 * (windows[:, 0] + windows[:, 1]), az_now)
            limits = np.where(hydraulic, 0.5 * (windows[:, 1] - windows[:, 0]),
                              np.where(is_azimuth, IDEAL_WINDOW_RAD, 0.0))
            up = {n: bool(v) for n, v in zip(names, avail, strict=True)}
            for i in (j for j, h in enumerate(hydraulic) if h):
                secs = active_sectors(specs[i], up)
                if any(in_sector(float(centre[i]), sec) for sec in secs) and not any(
                        in_sector(float(az_now[i]), sec) for sec in secs):
                    # a centre inside a sector the thruster is not in would make qp-slew's
                    # wedge look for a way out of it: keep the actual azimuth and the narrower
                    # side of the window, symmetric
                    centre[i] = az_now[i]
                    limits[i] = max(0.0, min(-windows[i, 0], windows[i, 1]))
            # (pinv and qp take no limits: they get the actual azimuths)
            res = alloc.allocate(tau_cmd, centre if steer is not None else az_now, avail,
                                 limits)
            thrust_cmd[:] = res.thrust_N
            alloc_az = np.asarray(res.azimuth_rad, dtype=float)
            # qp-slew plans the thrust with the directions the thrusters can have this period,
            # and steers each hydraulic azimuth to where the unconstrained qp wants it, so that
            # the slewing loop turns at its own speed (docs/dp.md); with every allocator a
            # hydraulic azimuth is steered clear of the sectors in force (steering_target)
            want = alloc_az if steer is None else steer.allocate(tau_cmd, az_now, avail,
                                                                 limits).azimuth_rad
            az_cmd[:] = [steering_target(m, float(w), float(a), float(c), up)
                         for m, w, a, c in zip(models, want, alloc_az, az_now, strict=True)]
            shortfall[:] = res.shortfall_b
            for i, m in enumerate(models):
                # a hydraulic azimuth inside an active sector (entered while the sector was
                # lapsed, or by overshoot) keeps no thrust there
                if m.hydraulic and any(in_sector(float(az_now[i]), sec)
                                       for sec in active_sectors(m.spec, up)):
                    thrust_cmd[i] = 0.0
            shaft_cmd = np.array([thr.shaft_speed_command(s, float(tc))
                                  for s, tc in zip(specs, thrust_cmd, strict=True)])
            fleet.outer_step(az_cmd, shaft_cmd)
            if progress is not None and k % report_every < clock.ratio:
                progress(t)
        # 4.-5. thrusters, vessel and rows up to the next event
        bad = segment(k_start=k, k_stop=ticks[idx + 1], vessel_ratio=nv,
                      inner_period_ns=clock.inner_period_ns,
                      x=x, vk=vk, env=env_samples, cmd=cmd, fleet=arrays, out=out)
        if bad >= 0:
            raise _diverged(clock.time_s(bad), x, fleet, names)
    recorder.finish()
    return DPRun(sc, thrusters, allocator, memory.columns if memory is not None else {}, names)


def _diverged(t_s: float, x: np.ndarray, fleet: thr.Fleet | None = None,
              names: tuple[str, ...] = ()) -> DivergenceError:
    """The diagnosis: which thruster's slewing left the physical region (step_loop's check),
    or else the vessel state."""
    if fleet is not None:
        for i, name in enumerate(names):
            s = fleet.slewing[i]
            if fleet.kind[i] == thr.HYDRAULIC_AZIMUTH and (
                    not np.all(np.isfinite(s))
                    or abs(s[2]) > fleet.speed_bound_rad_per_s[i]):
                return DivergenceError(
                    f"DP simulation diverged at t = {t_s:g} s: the slewing of {name} left the "
                    f"physical region (swash {s[0]:.3g} rad, pressure {s[1]:.3g} Pa, motor "
                    f"speed {s[2]:.3g} rad/s; bound {fleet.speed_bound_rad_per_s[i]:.3g} rad/s)"
                    " - a load torque beyond what the set can hold, or an inner period too "
                    "long for the set's integrator (docs/numerics.md)")
    return DivergenceError(f"DP simulation diverged at t = {t_s:g} s (vessel state "
                           f"{x[:3].tolist()}, {x[3:].tolist()})")


def steering_target(m: thr.ThrusterModel, wanted_rad: float, planned_rad: float,
                    current_rad: float, available: dict[str, bool] | None = None) -> float:
    """Where a hydraulic azimuth is steered: the unconstrained (qp) direction ``wanted_rad``; if
    that lies in a forbidden sector, the sector's edge nearer to the thruster's current azimuth
    (the edge it reaches first, and a choice that does not flip while the wanted direction
    wanders about inside the sector); the sector widened by :data:`SECTOR_CLEARANCE_RAD` on
    each side (a direction within the clearance counts as inside). Other thrusters
    keep the planned direction. The sectors
    are those in force (layout.active_sectors; ``available``: name -> availability, default
    all available).

    Steering to the edge nearer to the *wanted* direction flipped the target between the two
    edges whenever the wanted direction crossed the sector's middle, and the thruster slewed
    back and forth across the sector with little thrust (found by the capability study with a
    stern azimuth lost, docs/studies.md). The result is continuous: the edge nearest the wanted
    angle's own turn count.
    """
    if m.spec.kind != "azimuth" or not m.hydraulic:
        return planned_rad
    for lo0, hi0 in active_sectors(m.spec, available or {}):
        # the sector widened by the clearance on each side: a wanted direction just outside
        # the edge would let the overshoot carry the thrust in
        lo, hi = lo0 - SECTOR_CLEARANCE_RAD, hi0 + SECTOR_CLEARANCE_RAD
        if in_sector(wanted_rad, (lo, hi)):
            d = (wanted_rad - lo) % (2.0 * math.pi)  # 0 < d < hi - lo (in_sector)
            lo_c, hi_c = wanted_rad - d, wanted_rad + (hi - lo - d)
            d_lo = abs(shortest_rotation(current_rad - lo_c))
            d_hi = abs(shortest_rotation(current_rad - hi_c))
            if d_lo <= d_hi:
                return lo_c
            return hi_c
    return wanted_rad
