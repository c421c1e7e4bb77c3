/* fmi2_functions.h: the 34 exported fmi2* functions of a native FMU, hand-written, shared by
   thruster.c and controller.c. The including file defines AS_MODEL (its instance type, with
   `as_common base;` first) and, before including this, the model's hooks:
     static fmi2Status exit_initialization(AS_MODEL *m);
     static fmi2Status do_step(AS_MODEL *m, fmi2Real t, fmi2Real h);
     static void model_free(AS_MODEL *m);     what the instance allocated besides the common part
   Everything else is the common part's (fmi2_common.h). */
#ifndef AZIMUTHSIM_FMI2_FUNCTIONS_H
#define AZIMUTHSIM_FMI2_FUNCTIONS_H

/* ------------------------------------------------------------------ FMI 2.0 functions */

#define AS_SELF(c) ((as_common *)(c))

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    if (c == NULL) return fmi2Error;
    return as_set_debug_logging(AS_SELF(c), loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; /* the parameters are compiled in: no resource is read */
    (void)visible;
    return (fmi2Component)as_instantiate(sizeof(AS_MODEL), instanceName, fmuType, fmuGUID,
                                         functions, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) {
    AS_MODEL *m = (AS_MODEL *)c;
    if (m == NULL) return;
    as_call(&m->base, "fmi2FreeInstance()");
    model_free(m);
    as_free_common(&m->base);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    if (c == NULL) return fmi2Error;
    return as_setup_experiment(AS_SELF(c), toleranceDefined, tolerance, startTime,
                               stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    return as_enter_initialization(AS_SELF(c));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    return exit_initialization((AS_MODEL *)c);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    return as_terminate(AS_SELF(c));
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    return as_reset(AS_SELF(c));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    if (c == NULL) return fmi2Error;
    return as_get(AS_SELF(c), "fmi2GetReal", AS_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    if (c == NULL) return fmi2Error;
    return as_get(AS_SELF(c), "fmi2GetInteger", AS_INTEGER, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    if (c == NULL) return fmi2Error;
    return as_get(AS_SELF(c), "fmi2GetBoolean", AS_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    if (c == NULL) return fmi2Error;
    return as_get_string(AS_SELF(c), vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    if (c == NULL) return fmi2Error;
    return as_set(AS_SELF(c), "fmi2SetReal", AS_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    if (c == NULL) return fmi2Error;
    return as_set(AS_SELF(c), "fmi2SetInteger", AS_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    if (c == NULL) return fmi2Error;
    return as_set(AS_SELF(c), "fmi2SetBoolean", AS_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    if (c == NULL) return fmi2Error;
    return as_set_string(AS_SELF(c), vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2GetFMUstate", "canGetAndSetFMUstate=\"false\"");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    (void)FMUstate;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2SetFMUstate", "canGetAndSetFMUstate=\"false\"");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2FreeFMUstate", "canGetAndSetFMUstate=\"false\"");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    (void)size;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2SerializedFMUstateSize",
                          "canSerializeFMUstate=\"false\"");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serialized[],
                                 size_t size) {
    (void)FMUstate;
    (void)serialized;
    (void)size;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2SerializeFMUstate",
                          "canSerializeFMUstate=\"false\"");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serialized[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)serialized;
    (void)size;
    (void)FMUstate;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2DeSerializeFMUstate",
                          "canSerializeFMUstate=\"false\"");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2GetDirectionalDerivative",
                          "providesDirectionalDerivative=\"false\"");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2SetRealInputDerivatives",
                          "canInterpolateInputs=\"false\"");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2GetRealOutputDerivatives",
                          "maxOutputDerivativeOrder=\"0\"");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    fmi2Status status;
    if (c == NULL) return fmi2Error;
    status = do_step((AS_MODEL *)c, currentCommunicationPoint, communicationStepSize);
    AS_SELF(c)->step_discarded = status == fmi2Discard;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    return as_unsupported(AS_SELF(c), "fmi2CancelStep",
                          "fmi2DoStep never returns fmi2Pending: there is no step to cancel");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    if (c == NULL) return fmi2Error;
    return as_get_status(AS_SELF(c), s, value);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (c == NULL) return fmi2Error;
    return as_get_real_status(AS_SELF(c), s, value);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    if (c == NULL) return fmi2Error;
    return as_get_integer_status(AS_SELF(c), s, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (c == NULL) return fmi2Error;
    return as_get_boolean_status(AS_SELF(c), s, value);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    if (c == NULL) return fmi2Error;
    return as_get_string_status(AS_SELF(c), s, value);
}

#endif /* AZIMUTHSIM_FMI2_FUNCTIONS_H */
