/* FMI 2.0 Co-Simulation entry points, mapped onto the shared layer. */
#include "fmi2Functions.h"
#include "fmi_common.h"

#include <stdbool.h>

#define ALL_STATES (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP | STATE_TERMINATED | STATE_ERROR)
#define GET_STATES (STATE_INITIALIZATION | STATE_STEP | STATE_TERMINATED | STATE_ERROR)
#define SET_STATES (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP)

/* Enter an entry point: a NULL instance or a call in the wrong state is an error. */
#define BEGIN(states)                                                            \
    ModelInstance *comp = (ModelInstance *)c;                                    \
    if (!comp) return fmi2Error;                                                 \
    if (!common_allowed(comp, __func__, (states))) return fmi2Error;              \
    Status status = STATUS_OK;

/* Keep the worst status and leave on an error. */
#define CALL(expr)                                                               \
    do {                                                                         \
        status = worst(status, (expr));                                          \
        if (status > STATUS_DISCARD) goto END;                                   \
    } while (0)

#define FINISH                                                                   \
    goto END; /* keeps the label used in entry points without a CALL */          \
    END:                                                                         \
    return (fmi2Status)common_finish(comp, status);

/* FMI 2 defines the logger's message as a printf format: every '%' of the text (which
 * embeds caller text such as the instance name or a GUID) is sent as "%%". */
static void log_message(const ModelInstance *comp, Status status, const char *category,
                        const char *message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)comp->logger;
    if (!logger) return;
    char escaped[2 * 2048 + 1];
    size_t n = 0;
    for (const char *p = message; *p && n + 2 < sizeof(escaped); p++) {
        if (*p == '%') escaped[n++] = '%';
        escaped[n++] = *p;
    }
    escaped[n] = '\0';
    logger(comp->environment, comp->instanceName, (fmi2Status)status, category, escaped);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(ALL_STATES)
    (void)nCategories;
    (void)categories;
    comp->loggingOn = loggingOn;
    FINISH
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    void *logger = functions ? (void *)functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    if (fmuType != fmi2CoSimulation) {
        ModelInstance probe = {0};
        probe.instanceName = (char *)(instanceName ? instanceName : "?");
        probe.logger = logger;
        probe.environment = env;
        probe.logMessage = log_message;
        log_status(&probe, STATUS_ERROR, "%s supports only co-simulation (fmi2CoSimulation).",
                   MODEL_IDENTIFIER);
        return NULL;
    }
    return common_instantiate(instanceName, 2, fmuGUID, env, logger, log_message, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) { common_free((ModelInstance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(STATE_INSTANTIATED)
    (void)toleranceDefined;
    (void)tolerance;
    CALL(common_setup_experiment(comp, startTime, stopTimeDefined, stopTime));
    FINISH
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(STATE_INSTANTIATED)
    CALL(common_enter_initialization(comp));
    FINISH
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(STATE_INITIALIZATION)
    CALL(common_exit_initialization(comp));
    FINISH
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(STATE_STEP | STATE_ERROR)
    CALL(common_terminate(comp));
    FINISH
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(ALL_STATES)
    CALL(common_reset(comp));
    FINISH
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    BEGIN(GET_STATES)
    CALL(common_begin_get(comp, __func__, nvr, nvr));
    CALL(common_get_float64s(comp, __func__, vr, nvr, value));
    FINISH
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    BEGIN(GET_STATES)
    CALL(common_begin_get(comp, __func__, nvr, nvr));
    for (size_t i = 0; i < nvr; i++) CALL(common_get_int32(comp, __func__, vr[i], &value[i]));
    FINISH
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    BEGIN(GET_STATES)
    CALL(common_begin_get(comp, __func__, nvr, nvr));
    for (size_t i = 0; i < nvr; i++) {
        bool b = false;
        CALL(common_get_boolean(comp, __func__, vr[i], &b));
        value[i] = b ? fmi2True : fmi2False;
    }
    FINISH
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    BEGIN(GET_STATES)
    (void)vr;
    (void)value;
    if (nvr > 0) CALL(common_not_supported(comp, "fmi2GetString (the model has no strings)"));
    FINISH
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    BEGIN(SET_STATES)
    CALL(common_set_float64s(comp, __func__, vr, nvr, value));
    FINISH
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    BEGIN(SET_STATES)
    for (size_t i = 0; i < nvr; i++) CALL(common_set_int32(comp, __func__, vr[i], value[i]));
    FINISH
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    BEGIN(SET_STATES)
    for (size_t i = 0; i < nvr; i++)
        CALL(common_set_boolean(comp, __func__, vr[i], value[i] != fmi2False));
    FINISH
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    BEGIN(SET_STATES)
    (void)vr;
    (void)value;
    if (nvr > 0) CALL(common_not_supported(comp, "fmi2SetString (the model has no strings)"));
    FINISH
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(STATE_STEP)
    (void)noSetFMUStatePriorToCurrentPoint;
    CALL(common_do_step(comp, currentCommunicationPoint, communicationStepSize));
    FINISH
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(STATE_STEP)
    CALL(common_not_supported(comp, __func__));
    FINISH
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(STATE_STEP | STATE_TERMINATED | STATE_ERROR)
    if (s != fmi2DoStepStatus) CALL(common_not_supported(comp, "fmi2GetStatus for this kind"));
    *value = fmi2OK;  /* DoStep always completes synchronously */
    FINISH
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(STATE_STEP | STATE_TERMINATED | STATE_ERROR)
    if (s != fmi2LastSuccessfulTime)
        CALL(common_not_supported(comp, "fmi2GetRealStatus for this kind"));
    *value = comp->time;
    FINISH
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN(STATE_STEP | STATE_TERMINATED | STATE_ERROR)
    (void)s;
    (void)value;
    CALL(common_not_supported(comp, __func__));
    FINISH
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN(STATE_STEP | STATE_TERMINATED | STATE_ERROR)
    if (s != fmi2Terminated) CALL(common_not_supported(comp, "fmi2GetBooleanStatus for this kind"));
    *value = comp->terminateRequested ? fmi2True : fmi2False;
    FINISH
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN(STATE_STEP | STATE_TERMINATED | STATE_ERROR)
    (void)s;
    (void)value;
    CALL(common_not_supported(comp, __func__));
    FINISH
}

/* ---- optional capabilities this layer does not offer (capability flags say so) ---- */

#pragma GCC diagnostic ignored "-Wunused-parameter"

#define UNSUPPORTED(name, ...)                                                   \
    fmi2Status name(fmi2Component c, __VA_ARGS__) {                              \
        BEGIN(ALL_STATES)                                                        \
        CALL(common_not_supported(comp, #name));                                 \
        FINISH                                                                   \
    }

UNSUPPORTED(fmi2GetFMUstate, fmi2FMUstate *s)
UNSUPPORTED(fmi2SetFMUstate, fmi2FMUstate s)
UNSUPPORTED(fmi2FreeFMUstate, fmi2FMUstate *s)
UNSUPPORTED(fmi2SerializedFMUstateSize, fmi2FMUstate s, size_t *n)
UNSUPPORTED(fmi2SerializeFMUstate, fmi2FMUstate s, fmi2Byte b[], size_t n)
UNSUPPORTED(fmi2DeSerializeFMUstate, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
UNSUPPORTED(fmi2GetDirectionalDerivative, const fmi2ValueReference u[], size_t nu,
            const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
UNSUPPORTED(fmi2SetRealInputDerivatives, const fmi2ValueReference vr[], size_t nvr,
            const fmi2Integer order[], const fmi2Real value[])
UNSUPPORTED(fmi2GetRealOutputDerivatives, const fmi2ValueReference vr[], size_t nvr,
            const fmi2Integer order[], fmi2Real value[])
/* Model-exchange functions: exported because the standard's header declares them. */
UNSUPPORTED(fmi2NewDiscreteStates, fmi2EventInfo *info)
UNSUPPORTED(fmi2CompletedIntegratorStep, fmi2Boolean noSet, fmi2Boolean *enter,
            fmi2Boolean *terminate)
UNSUPPORTED(fmi2SetTime, fmi2Real time)
UNSUPPORTED(fmi2SetContinuousStates, const fmi2Real x[], size_t nx)
UNSUPPORTED(fmi2GetDerivatives, fmi2Real dx[], size_t nx)
UNSUPPORTED(fmi2GetEventIndicators, fmi2Real z[], size_t nz)
UNSUPPORTED(fmi2GetContinuousStates, fmi2Real x[], size_t nx)
UNSUPPORTED(fmi2GetNominalsOfContinuousStates, fmi2Real x[], size_t nx)

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN(ALL_STATES)
    CALL(common_not_supported(comp, __func__));
    FINISH
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN(ALL_STATES)
    CALL(common_not_supported(comp, __func__));
    FINISH
}
