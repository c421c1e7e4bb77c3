/* thruster.c: the FMI 2.0 co-simulation functions of the native AzimuthThruster FMU.

   The semantics are those of src/azimuthsim/fmu/slaves.py::AzimuthThruster and
   fmu/core.py::ThrusterCore: one communication step is one call of the generated
   as_step_loop (slewing/kernels.py::step_loop) over n inner ticks, with the configuration of
   cosim/scheduler.py::step_loop_config; the state changes only by a whole accepted step. No
   equation is written here: the few small functions below mirror named Python functions with
   the same operations in the same order (bit-identical results). */
#include "fmi2_common.h"

#define AS_N_OUT 8

typedef struct as_thruster {
    as_common base; /* first member: an as_common * is an as_thruster * */
    double x[4];       /* swash, p, omega_M, theta_M at the last accepted communication point */
    double command[4]; /* held outer command: phi*, delta_beta, kp, kd (NaN: none yet) */
    int64_t healthy;   /* healthy motors of the last accepted step */
    int64_t ratio;     /* inner ticks per outer tick */
    double out[AS_N_OUT]; /* the outputs (before initialization: the plant at rest) */
    as_PlantConstants c;
    double *setpoint;  /* n + 1 copies of the setpoint for as_step_loop, reused */
    int64_t setpoint_cap, setpoint_len; /* capacity; leading entries equal to setpoint_value */
    double setpoint_value;
} as_thruster;

/* ------------------------------------------------------------------ mirrors of Python */

/* params/schema.py::SlewingParams.total_displacement_m3_per_rad */
static double total_displacement_m3_per_rad(const double *v, int64_t healthy_motors) {
    return (double)healthy_motors * v[AS_VR_motor_displacement_per_motor_m3_per_rad];
}

/* params/schema.py::SlewingParams.full_stroke_flow_m3_per_s */
static double full_stroke_flow_m3_per_s(const double *v) {
    return v[AS_VR_pump_speed_rad_per_s] * v[AS_VR_pump_max_displacement_m3_per_rad];
}

/* params/schema.py::SlewingParams.pump_gain_m3_per_s_per_rad */
static double pump_gain_m3_per_s_per_rad(const double *v) {
    return full_stroke_flow_m3_per_s(v) / v[AS_VR_pump_swash_limit_rad];
}

/* params/schema.py::SlewingParams.max_motor_speed_rad_per_s */
static double max_motor_speed_rad_per_s(const double *v, int64_t healthy_motors) {
    return v[AS_VR_pump_flow_limit_m3_per_s] / total_displacement_m3_per_rad(v, healthy_motors);
}

/* slewing/slewing_system.py::swash_limit */
static double swash_limit(const double *v, int64_t healthy_motors) {
    return as_speed_limited_swash(v[AS_VR_pump_swash_limit_rad], pump_gain_m3_per_s_per_rad(v),
                                  total_displacement_m3_per_rad(v, healthy_motors),
                                  v[AS_VR_controller_motor_speed_limit_rad_per_s]);
}

/* slewing/slewing_system.py::speed_bound */
static double speed_bound(const double *v, int64_t n_motors) {
    return 1e3 * as_pymax(max_motor_speed_rad_per_s(v, n_motors > 1 ? n_motors : 1), 1.0);
}

/* slewing/plant.py::plant_constants (integrator: the build's numerics.integrator code) */
static as_PlantConstants plant_constants(const double *v) {
    as_PlantConstants c;
    c.pump_speed_rad_per_s = v[AS_VR_pump_speed_rad_per_s];
    c.pump_gain_m3_per_rad2 =
        v[AS_VR_pump_max_displacement_m3_per_rad] / v[AS_VR_pump_swash_limit_rad];
    c.flow_limit_m3_per_s = v[AS_VR_pump_flow_limit_m3_per_s];
    c.swash_time_constant_s = v[AS_VR_pump_swash_time_constant_s];
    c.chamber_volume_m3 = v[AS_VR_circuit_chamber_volume_m3];
    c.bulk_modulus_Pa = v[AS_VR_circuit_bulk_modulus_Pa];
    c.leakage_m3_per_s_per_Pa = v[AS_VR_circuit_leakage_coefficient_m3_per_s_per_Pa];
    c.pressure_limit_Pa = v[AS_VR_circuit_pressure_limit_Pa];
    c.displacement_per_motor_m3_per_rad = v[AS_VR_motor_displacement_per_motor_m3_per_rad];
    c.inertia_kg_m2 = v[AS_VR_motor_shaft_inertia_kg_m2];
    c.viscous_Nm_s_per_rad = v[AS_VR_motor_viscous_damping_Nm_s_per_rad];
    c.coulomb_coefficient = v[AS_VR_motor_coulomb_friction_coefficient];
    c.smoothing_speed_rad_per_s = v[AS_VR_motor_friction_smoothing_speed_rad_per_s];
    c.constant_friction_Nm = v[AS_VR_motor_constant_friction_Nm];
    c.pressure_override_Pa = v[AS_VR_circuit_pressure_override_Pa];
    c.integrator = AS_INTEGRATOR;
    return c;
}

/* fmu/core.py::thruster_outputs, in the order of the output slots below */
static void thruster_outputs(const double x[4], const double *v, int64_t healthy_motors,
                             double out[AS_N_OUT]) {
    double k = v[AS_VR_motor_gear_ratio];
    double disp = total_displacement_m3_per_rad(v, healthy_motors);
    as_Flows f = as_flows(x[0], x[1], x[2], disp, plant_constants(v));
    out[0] = as_azimuth_from_motor_angle(x[3], k);   /* azimuth_rad */
    out[1] = as_azimuth_from_motor_angle(x[2], k);   /* slew_rate_rad_per_s */
    out[2] = x[3];                                   /* motor_angle_rad */
    out[3] = x[2];                                   /* motor_speed_rad_per_s */
    out[4] = f.pump_delivery_m3_per_s;               /* pump_flow_m3_per_s */
    out[5] = x[1];                                   /* pressure_Pa */
    out[6] = as_theoretical_torque(x[1], disp);      /* motor_torque_Nm */
    out[7] = x[0];                                   /* swash_angle_rad */
}

/* fmu/core.py::initial_state: the plant at rest at the initial azimuth */
static void initial_state(const double *v, double x[4]) {
    x[0] = 0.0;
    x[1] = 0.0;
    x[2] = 0.0;
    x[3] = as_motor_angle_from_azimuth(v[AS_VR_initial_azimuth_rad], v[AS_VR_motor_gear_ratio]);
}

/* The parameter set as params_from_dict validates it: the schema ranges, then
   SlewingParams.__post_init__'s flow-limit check. 0 when valid. */
static int check_params(const as_common *b, char *msg, size_t n) {
    const double *v = b->values;
    char t[40];
    if (as_check_schema(b, msg, n)) return 1;
    if (v[AS_VR_pump_flow_limit_m3_per_s] > full_stroke_flow_m3_per_s(v) * (1 + 1e-12)) {
        snprintf(msg, n, "pump.flow_limit_m3_per_s = %s m^3/s is out of range: allowed 0 < x <= "
                 "speed_rad_per_s*max_displacement_m3_per_rad = %g m^3/s (the pump's "
                 "full-stroke flow)", as_repr(v[AS_VR_pump_flow_limit_m3_per_s], t),
                 full_stroke_flow_m3_per_s(v));
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ hooks */

static int output_slot(fmi2ValueReference vr) {
    switch (vr) {
    case AS_VR_azimuth_rad: return 0;
    case AS_VR_slew_rate_rad_per_s: return 1;
    case AS_VR_motor_angle_rad: return 2;
    case AS_VR_motor_speed_rad_per_s: return 3;
    case AS_VR_pump_flow_m3_per_s: return 4;
    case AS_VR_pressure_Pa: return 5;
    case AS_VR_motor_torque_Nm: return 6;
    case AS_VR_swash_angle_rad: return 7;
    default: return -1;
    }
}

static double as_model_output(const as_common *b, fmi2ValueReference vr) {
    int slot = output_slot(vr);
    return slot < 0 ? NAN : ((const as_thruster *)b)->out[slot];
}

/* slaves.py::AzimuthThruster.parameters_changed: before initialization, the outputs are the
   plant at rest for the parameters as set, or those of the last accepted set while refused. */
static void at_rest(as_thruster *m) {
    char msg[AS_MSG];
    double x[4];
    const double *v = m->base.values;
    if (check_params(&m->base, msg, sizeof msg)) return;
    if (!isfinite(v[AS_VR_initial_azimuth_rad])) return;
    initial_state(v, x);
    thruster_outputs(x, v, (int64_t)v[AS_VR_motor_motors_installed], m->out);
}

static void as_model_changed(as_common *b, int parameters, int inputs) {
    (void)inputs; /* the inputs are checked at the next step */
    if (parameters && !b->initialized) at_rest((as_thruster *)b);
}

static void as_model_reset(as_common *b) {
    as_thruster *m = (as_thruster *)b;
    int i;
    for (i = 0; i < 4; ++i) {
        m->x[i] = NAN;
        m->command[i] = NAN;
    }
    for (i = 0; i < AS_N_OUT; ++i) m->out[i] = NAN;
    m->healthy = 0;
    m->ratio = 1;
    m->setpoint_len = 0;
    at_rest(m);
}

/* ------------------------------------------------------------------ the step */

/* n + 1 entries of `value` in the reused setpoint buffer (grown only when a longer step needs
   it; refilled only where it does not hold the value already). */
static int fill_setpoint(as_thruster *m, int64_t len, double value) {
    int64_t i, start;
    if (len > m->setpoint_cap) {
        int64_t cap = m->setpoint_cap * 2 > len ? m->setpoint_cap * 2 : len;
        double *p = (double *)m->base.cb.allocateMemory((size_t)cap, sizeof(double));
        if (p == NULL) return 0;
        if (m->setpoint != NULL) m->base.cb.freeMemory(m->setpoint);
        m->setpoint = p;
        m->setpoint_cap = cap;
        m->setpoint_len = 0;
    }
    start = memcmp(&value, &m->setpoint_value, sizeof value) == 0 ? m->setpoint_len : 0;
    for (i = start; i < len; ++i) m->setpoint[i] = value;
    if (start == 0 || len > m->setpoint_len) m->setpoint_len = len;
    m->setpoint_value = value;
    return 1;
}

static fmi2Status exit_initialization(as_thruster *m) {
    as_common *b = &m->base;
    const double *v = b->values;
    char msg[AS_MSG];
    int64_t inner_ns, outer_ns, start_ns;
    int external = v[AS_VR_external_outer_loop] != 0.0;
    as_call(b, "fmi2ExitInitializationMode()");
    if (!as_expect(b, "fmi2ExitInitializationMode", AS_IN(AS_INITIALIZATION),
                   "in initialization mode"))
        return fmi2Error;
    /* slaves.py::_exit_initialization: params_from_dict, then ThrusterConfig.create */
    if (check_params(b, msg, sizeof msg)) return as_fail(b, "parameters refused: %s", msg);
    if (!as_check_period(v[AS_VR_inner_period_s], "inner_period_s", msg, sizeof msg) ||
        !as_seconds_to_ns(v[AS_VR_inner_period_s], "inner period", &inner_ns, msg, sizeof msg))
        return as_fail(b, "parameters refused: %s", msg);
    if (external) {
        outer_ns = inner_ns; /* the outer period is the controller FMU's business */
    } else {
        char t[40], u[40];
        if (!as_check_period(v[AS_VR_outer_period_s], "outer_period_s", msg, sizeof msg) ||
            !as_seconds_to_ns(v[AS_VR_outer_period_s], "outer period", &outer_ns, msg,
                              sizeof msg))
            return as_fail(b, "parameters refused: %s", msg);
        if (outer_ns % inner_ns != 0)
            return as_fail(b, "parameters refused: outer period %s s is not an integer "
                           "multiple of the inner period %s s",
                           as_repr(v[AS_VR_outer_period_s], t),
                           as_repr(v[AS_VR_inner_period_s], u));
    }
    if (!as_time_to_ns(b->start_time_s, "start time", &start_ns, msg, sizeof msg) ||
        !as_check_finite("initial_azimuth_rad", v[AS_VR_initial_azimuth_rad], "rad", msg,
                         sizeof msg))
        return as_fail(b, "parameters refused: %s", msg);
    /* ThrusterCore.__init__ */
    m->c = plant_constants(v);
    m->ratio = outer_ns / inner_ns;
    m->healthy = (int64_t)v[AS_VR_motor_motors_installed];
    initial_state(v, m->x);
    m->command[0] = m->command[1] = m->command[2] = m->command[3] = NAN;
    thruster_outputs(m->x, v, m->healthy, m->out);
    b->start_ns = start_ns;
    b->period_ns = inner_ns;
    b->tick = 0;
    b->initialized = 1;
    b->phase = AS_STEPPING;
    /* the common steps (one tick, or one outer period) never allocate */
    if (!fill_setpoint(m, m->ratio + 1 > 2 ? m->ratio + 1 : 2, v[AS_VR_azimuth_setpoint_rad]))
        return as_fail(b, "fmi2ExitInitializationMode: out of memory");
    return fmi2OK;
}

/* core.py::ThrusterCore.check_inputs: every input, whether the mode uses it or not. */
static int check_inputs(const as_thruster *m, char *msg, size_t n) {
    const double *v = m->base.values;
    double healthy = v[AS_VR_healthy_motors];
    double installed = v[AS_VR_motor_motors_installed];
    char t[24], u[24];
    if (!as_check_finite("azimuth_setpoint_rad", v[AS_VR_azimuth_setpoint_rad], "rad", msg, n) ||
        !as_check_finite("load_torque_Nm", v[AS_VR_load_torque_Nm], "N*m", msg, n))
        return 0;
    if (!(healthy >= 1.0 && healthy <= installed)) {
        snprintf(msg, n, "healthy_motors = %s (-) is out of range: allowed 1 <= x <= %s "
                 "(motor.motors_installed)", as_i64((int64_t)healthy, t),
                 as_i64((int64_t)installed, u));
        return 0;
    }
    return as_check_finite("motor_angle_target_rad", v[AS_VR_motor_angle_target_rad], "rad", msg,
                           n) &&
           as_check_gain("kp_rad_per_rad", v[AS_VR_kp_rad_per_rad], "rad/rad", msg, n) &&
           as_check_gain("kd_rad_s_per_rad", v[AS_VR_kd_rad_s_per_rad], "rad*s/rad", msg, n);
}

static fmi2Status do_step(as_thruster *m, fmi2Real t, fmi2Real h) {
    as_common *b = &m->base;
    const double *v = b->values;
    char msg[AS_MSG], ts[40], ns[24];
    int64_t n = 0, time_ns, end_ns = 0, stop, healthy;
    int external = v[AS_VR_external_outer_loop] != 0.0;
    double x[4], command[4];
    as_StepLoop cfg;
    as_array sp, xa, ca, out;
    fmi2Status begun = as_step_begin(b, t, h, "inner period", &n, &end_ns, ts, msg, sizeof msg);
    if (begun != fmi2OK) return begun;
    time_ns = b->start_ns + b->tick * b->period_ns;
    if (!check_inputs(m, msg, sizeof msg))
        return as_discard(b, "step at t = %s s refused: %s", as_repr(t, ts), msg);
    if (!as_within_stop(b, end_ns, h, msg, sizeof msg)) /* FMI 2.0: fmi2Error */
        return as_fail(b, "step at t = %s s refused: %s", as_repr(t, ts), msg);
    healthy = (int64_t)v[AS_VR_healthy_motors];
    if (external) { /* delta_beta is the controller's output; the inner loop uses phi*, gains */
        command[0] = v[AS_VR_motor_angle_target_rad];
        command[1] = NAN;
        command[2] = v[AS_VR_kp_rad_per_rad];
        command[3] = v[AS_VR_kd_rad_s_per_rad];
    } else {
        memcpy(command, m->command, sizeof command);
    }
    memcpy(x, m->x, sizeof x); /* the state changes only by a whole, accepted step */
    /* cosim/scheduler.py::step_loop_config */
    cfg.optimize = v[AS_VR_optimize] != 0.0;
    cfg.gear_ratio = v[AS_VR_motor_gear_ratio];
    cfg.threshold_rad = v[AS_VR_controller_schedule_threshold_rad];
    cfg.near.kp_rad_per_rad = v[AS_VR_controller_kp_near_rad_per_rad];
    cfg.near.kd_rad_s_per_rad = v[AS_VR_controller_kd_near_rad_s_per_rad];
    cfg.far.kp_rad_per_rad = v[AS_VR_controller_kp_far_rad_per_rad];
    cfg.far.kd_rad_s_per_rad = v[AS_VR_controller_kd_far_rad_s_per_rad];
    cfg.swash_limit_rad = swash_limit(v, healthy);
    cfg.load_torque_Nm = v[AS_VR_load_torque_Nm];
    cfg.load_damping_Nm_s_per_rad = 0.0;
    cfg.load_friction_Nm = 0.0;
    cfg.displacement_m3_per_rad = total_displacement_m3_per_rad(v, healthy);
    cfg.inner_period_ns = b->period_ns;
    cfg.substeps = (int64_t)v[AS_VR_numerics_substeps];
    cfg.ratio = m->ratio;
    cfg.n_ticks = n;
    cfg.speed_bound_rad_per_s = speed_bound(v, healthy);
    cfg.command_delay_periods = 0;
    cfg.first_tick = b->tick;
    cfg.outer_updates = !external;
    cfg.record = false;
    if (!fill_setpoint(m, n + 1, v[AS_VR_azimuth_setpoint_rad]))
        return as_fail(b, "step at t = %s s refused: out of memory for %s ticks", as_repr(t, ts),
                       as_i64(n, ns));
    sp.data = m->setpoint;
    sp.rows = n + 1;
    sp.cols = 1;
    xa.data = x;
    xa.rows = 4;
    xa.cols = 1;
    ca.data = command;
    ca.rows = 4;
    ca.cols = 1;
    out.data = NULL;
    out.rows = 8;
    out.cols = 0;
    stop = as_step_loop(sp, cfg, m->c, xa, ca, out);
    if (stop != n) { /* core.py: DivergenceError, the instance can go no further */
        char ds[40], s0[40], s1[40], s2[40], s3[40];
        double t_div = (double)(time_ns + (stop + 1) * b->period_ns) / AS_NS_PER_S;
        return as_fail(b, "step at t = %s s refused: the slewing diverged at t = %s s "
                       "(non-finite state or |omega_M| beyond %g rad/s): state (swash %s rad, "
                       "p %s Pa, omega_M %s rad/s, theta_M %s rad)", as_repr(t, ts), as_repr(t_div, ds),
                       cfg.speed_bound_rad_per_s, as_repr(x[0], s0), as_repr(x[1], s1),
                       as_repr(x[2], s2), as_repr(x[3], s3));
    }
    memcpy(m->x, x, sizeof x);
    memcpy(m->command, command, sizeof command);
    b->tick += n;
    m->healthy = healthy;
    thruster_outputs(m->x, v, m->healthy, m->out);
    return fmi2OK;
}

static void model_free(as_thruster *m) {
    if (m->setpoint != NULL) m->base.cb.freeMemory(m->setpoint);
}

#define AS_MODEL as_thruster
#include "fmi2_functions.h"
