/* controller.c: the FMI 2.0 co-simulation functions of the native AzimuthController FMU.

   The semantics are those of src/azimuthsim/fmu/slaves.py::AzimuthController and
   fmu/core.py::ControllerCore / controller_command: a sampled map. Its outputs are the outer
   command (the generated as_outer_command, slewing_system.py::outer_command) for the inputs
   set now (direct feedthrough, recomputed at every set), the last accepted one while an input
   or the parameters are refused; a step must be a whole multiple of outer_period_s (at most
   1 000 000 of them), and is refused (fmi2Discard) while an input or the command it gives is
   not finite. No equation is written here. */
#include "fmi2_common.h"

typedef struct as_controller {
    as_common base; /* first member: an as_common * is an as_controller * */
    as_OuterCommand command; /* the outputs: the command for the last inputs accepted */
} as_controller;

/* ------------------------------------------------------------------ mirrors of Python */

/* fmu/core.py::controller_command (slewing_system.py::outer_update with pd_controller.py::
   gain_sets): the command for the inputs; 0 with the message when refused. */
static int controller_command(const double *v, as_OuterCommand *out, char *msg, size_t n) {
    as_Gains near, far;
    as_OuterCommand c;
    double setpoint = v[AS_VR_azimuth_setpoint_rad], theta = v[AS_VR_motor_angle_rad];
    char t[40], u[40];
    if (!as_check_finite("azimuth_setpoint_rad", setpoint, "rad", msg, n) ||
        !as_check_finite("motor_angle_rad", theta, "rad", msg, n))
        return 0;
    near.kp_rad_per_rad = v[AS_VR_controller_kp_near_rad_per_rad];
    near.kd_rad_s_per_rad = v[AS_VR_controller_kd_near_rad_s_per_rad];
    far.kp_rad_per_rad = v[AS_VR_controller_kp_far_rad_per_rad];
    far.kd_rad_s_per_rad = v[AS_VR_controller_kd_far_rad_s_per_rad];
    c = as_outer_command(setpoint, theta, v[AS_VR_optimize] != 0.0, v[AS_VR_motor_gear_ratio],
                         v[AS_VR_controller_schedule_threshold_rad], near, far);
    if (!(isfinite(c.motor_angle_target_rad) && isfinite(c.delta_beta_rad) &&
          isfinite(c.gains.kp_rad_per_rad) && isfinite(c.gains.kd_rad_s_per_rad))) {
        snprintf(msg, n, "motor_angle_rad = %s rad with azimuth_setpoint_rad = %s rad gives a "
                 "non-finite command: allowed inputs whose motor-angle target is a finite "
                 "number", as_repr(theta, t), as_repr(setpoint, u));
        return 0;
    }
    *out = c;
    return 1;
}

/* ------------------------------------------------------------------ hooks */

static double as_model_output(const as_common *b, fmi2ValueReference vr) {
    const as_OuterCommand *c = &((const as_controller *)b)->command;
    switch (vr) {
    case AS_VR_motor_angle_target_rad: return c->motor_angle_target_rad;
    case AS_VR_kp_rad_per_rad: return c->gains.kp_rad_per_rad;
    case AS_VR_kd_rad_s_per_rad: return c->gains.kd_rad_s_per_rad;
    case AS_VR_delta_beta_rad: return c->delta_beta_rad;
    default: return NAN;
    }
}

/* slaves.py::AzimuthController._update_command: the command for the inputs and parameters as
   set now; the last one kept while an input (logged, with status warning: the set itself is
   accepted and the next step is refused) or the parameters (silently) are refused. */
static void update_command(as_controller *m, int log) {
    char msg[AS_MSG];
    if (!m->base.initialized && as_check_schema(&m->base, msg, sizeof msg)) return;
    if (!controller_command(m->base.values, &m->command, msg, sizeof msg) && log)
        as_log(&m->base, fmi2Warning, AS_LOG_WARNING, "%s; the outputs keep their last values "
               "and the next step is refused", msg);
}

static void as_model_changed(as_common *b, int parameters, int inputs) {
    (void)parameters;
    update_command((as_controller *)b, inputs);
}

static void as_model_reset(as_common *b) {
    as_controller *m = (as_controller *)b;
    m->command.motor_angle_target_rad = NAN;
    m->command.delta_beta_rad = NAN;
    m->command.gains.kp_rad_per_rad = NAN;
    m->command.gains.kd_rad_s_per_rad = NAN;
    update_command(m, 0);
}

/* ------------------------------------------------------------------ init and step */

static fmi2Status exit_initialization(as_controller *m) {
    as_common *b = &m->base;
    const double *v = b->values;
    char msg[AS_MSG];
    int64_t outer_ns, start_ns;
    as_call(b, "fmi2ExitInitializationMode()");
    if (!as_expect(b, "fmi2ExitInitializationMode", AS_IN(AS_INITIALIZATION),
                   "in initialization mode"))
        return fmi2Error;
    /* slaves.py::_exit_initialization: params_from_dict, then ControllerCore.create */
    if (as_check_schema(b, msg, sizeof msg) ||
        !as_check_period(v[AS_VR_outer_period_s], "outer_period_s", msg, sizeof msg) ||
        !as_seconds_to_ns(v[AS_VR_outer_period_s], "outer_period_s", &outer_ns, msg,
                          sizeof msg) ||
        !as_time_to_ns(b->start_time_s, "start time", &start_ns, msg, sizeof msg))
        return as_fail(b, "parameters refused: %s", msg);
    b->start_ns = start_ns;
    b->period_ns = outer_ns;
    b->tick = 0;
    b->initialized = 1;
    b->phase = AS_STEPPING;
    update_command(m, 0); /* an input refused: the next step says so */
    return fmi2OK;
}

/* core.py::ControllerCore.step */
static fmi2Status do_step(as_controller *m, fmi2Real t, fmi2Real h) {
    as_common *b = &m->base;
    char msg[AS_MSG], ts[40];
    int64_t n = 0, end_ns = 0;
    as_OuterCommand c;
    fmi2Status begun = as_step_begin(b, t, h, "outer period", &n, &end_ns, ts, msg, sizeof msg);
    if (begun != fmi2OK) return begun;
    if (!controller_command(b->values, &c, msg, sizeof msg))
        return as_discard(b, "step at t = %s s refused: %s", as_repr(t, ts), msg);
    if (!as_within_stop(b, end_ns, h, msg, sizeof msg)) /* FMI 2.0: fmi2Error */
        return as_fail(b, "step at t = %s s refused: %s", as_repr(t, ts), msg);
    m->command = c;
    b->tick += n;
    return fmi2OK;
}

static void model_free(as_controller *m) { (void)m; }

#define AS_MODEL as_controller
#include "fmi2_functions.h"
