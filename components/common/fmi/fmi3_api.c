/* FMI 3.0 Co-Simulation entry points, mapped onto the shared layer. */
#include "fmi3Functions.h"
#include "fmi_common.h"

#define ALL_STATES (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP | STATE_TERMINATED | STATE_ERROR)
#define GET_STATES (STATE_INITIALIZATION | STATE_STEP | STATE_TERMINATED | STATE_ERROR)
#define SET_STATES (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP)

#define BEGIN(states)                                                            \
    ModelInstance *comp = (ModelInstance *)instance;                             \
    if (!comp) return fmi3Error;                                                 \
    if (!common_allowed(comp, __func__, (states))) return fmi3Error;              \
    Status status = STATUS_OK;

#define CALL(expr)                                                               \
    do {                                                                         \
        status = worst(status, (expr));                                          \
        if (status > STATUS_DISCARD) goto END;                                   \
    } while (0)

#define FINISH                                                                   \
    goto END; /* keeps the label used in entry points without a CALL */          \
    END:                                                                         \
    return (fmi3Status)common_finish(comp, status);

static void log_message(const ModelInstance *comp, Status status, const char *category,
                        const char *message) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)comp->logger;
    if (logger) logger(comp->environment, (fmi3Status)status, category, message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    BEGIN(ALL_STATES)
    (void)nCategories;
    (void)categories;
    comp->loggingOn = loggingOn;
    FINISH
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    ModelInstance *comp = common_instantiate(instanceName, 3, instantiationToken,
                                             instanceEnvironment, (void *)logMessage,
                                             log_message, loggingOn);
    if (comp && (eventModeUsed || nRequiredIntermediateVariables > 0)) {
        log_status(comp, STATUS_ERROR, "%s has no event mode and no intermediate variables.",
                   MODEL_IDENTIFIER);
        common_free(comp);
        return NULL;
    }
    return comp;
}

void fmi3FreeInstance(fmi3Instance instance) { common_free((ModelInstance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(STATE_INSTANTIATED)
    (void)toleranceDefined;
    (void)tolerance;
    CALL(common_setup_experiment(comp, startTime, stopTimeDefined, stopTime));
    CALL(common_enter_initialization(comp));
    FINISH
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(STATE_INITIALIZATION)
    CALL(common_exit_initialization(comp));
    FINISH
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(STATE_STEP | STATE_ERROR)
    CALL(common_terminate(comp));
    FINISH
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(ALL_STATES)
    CALL(common_reset(comp));
    FINISH
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    BEGIN(GET_STATES)
    CALL(common_begin_get(comp, __func__, nvr, nValues));
    CALL(common_get_float64s(comp, __func__, vr, nvr, values));
    FINISH
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    BEGIN(GET_STATES)
    CALL(common_begin_get(comp, __func__, nvr, nValues));
    for (size_t i = 0; i < nvr; i++) CALL(common_get_int32(comp, __func__, vr[i], &values[i]));
    FINISH
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    BEGIN(GET_STATES)
    CALL(common_begin_get(comp, __func__, nvr, nValues));
    for (size_t i = 0; i < nvr; i++) CALL(common_get_boolean(comp, __func__, vr[i], &values[i]));
    FINISH
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    BEGIN(SET_STATES)
    CALL(common_begin_set(comp, __func__, nvr, nValues));
    CALL(common_set_float64s(comp, __func__, vr, nvr, values));
    FINISH
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    BEGIN(SET_STATES)
    CALL(common_begin_set(comp, __func__, nvr, nValues));
    for (size_t i = 0; i < nvr; i++) CALL(common_set_int32(comp, __func__, vr[i], values[i]));
    FINISH
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    BEGIN(SET_STATES)
    CALL(common_begin_set(comp, __func__, nvr, nValues));
    for (size_t i = 0; i < nvr; i++) CALL(common_set_boolean(comp, __func__, vr[i], values[i]));
    FINISH
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN(STATE_STEP)
    FINISH  /* co-simulation without event mode is in step mode after initialisation */
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    BEGIN(STATE_STEP)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    CALL(common_do_step(comp, currentCommunicationPoint, communicationStepSize));
END:
    if (terminateSimulation) *terminateSimulation = comp->terminateRequested;
    if (lastSuccessfulTime) *lastSuccessfulTime = comp->time;
    return (fmi3Status)common_finish(comp, status);
}

/* ---- what this layer does not offer: every other function of the standard --------- */

#pragma GCC diagnostic ignored "-Wunused-parameter"

#define UNSUPPORTED(name, ...)                                                   \
    fmi3Status name(fmi3Instance instance, __VA_ARGS__) {                        \
        BEGIN(ALL_STATES)                                                        \
        CALL(common_not_supported(comp, #name));                                 \
        FINISH                                                                   \
    }
#define UNSUPPORTED0(name)                                                       \
    fmi3Status name(fmi3Instance instance) {                                     \
        BEGIN(ALL_STATES)                                                        \
        CALL(common_not_supported(comp, #name));                                 \
        FINISH                                                                   \
    }
#define UNSUPPORTED_GET(name, T)                                                 \
    UNSUPPORTED(name, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues)
#define UNSUPPORTED_SET(name, T)                                                 \
    UNSUPPORTED(name, const fmi3ValueReference vr[], size_t nvr, const T values[], size_t nValues)

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String token,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage) {
    if (logMessage)
        logMessage(env, fmi3Error, "logStatusError", MODEL_IDENTIFIER " supports only co-simulation.");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String token, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption) {
    if (logMessage)
        logMessage(env, fmi3Error, "logStatusError", MODEL_IDENTIFIER " supports only co-simulation.");
    return NULL;
}

UNSUPPORTED_GET(fmi3GetFloat32, fmi3Float32)
UNSUPPORTED_GET(fmi3GetInt8, fmi3Int8)
UNSUPPORTED_GET(fmi3GetUInt8, fmi3UInt8)
UNSUPPORTED_GET(fmi3GetInt16, fmi3Int16)
UNSUPPORTED_GET(fmi3GetUInt16, fmi3UInt16)
UNSUPPORTED_GET(fmi3GetUInt32, fmi3UInt32)
UNSUPPORTED_GET(fmi3GetInt64, fmi3Int64)
UNSUPPORTED_GET(fmi3GetUInt64, fmi3UInt64)
UNSUPPORTED_GET(fmi3GetString, fmi3String)
UNSUPPORTED_SET(fmi3SetFloat32, fmi3Float32)
UNSUPPORTED_SET(fmi3SetInt8, fmi3Int8)
UNSUPPORTED_SET(fmi3SetUInt8, fmi3UInt8)
UNSUPPORTED_SET(fmi3SetInt16, fmi3Int16)
UNSUPPORTED_SET(fmi3SetUInt16, fmi3UInt16)
UNSUPPORTED_SET(fmi3SetUInt32, fmi3UInt32)
UNSUPPORTED_SET(fmi3SetInt64, fmi3Int64)
UNSUPPORTED_SET(fmi3SetUInt64, fmi3UInt64)
UNSUPPORTED_SET(fmi3SetString, fmi3String)
UNSUPPORTED(fmi3GetBinary, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
            fmi3Binary values[], size_t nValues)
UNSUPPORTED(fmi3SetBinary, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
            const fmi3Binary values[], size_t nValues)
UNSUPPORTED(fmi3GetClock, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
UNSUPPORTED(fmi3SetClock, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, fmi3ValueReference vr, size_t *n)
UNSUPPORTED(fmi3GetVariableDependencies, fmi3ValueReference dependent, size_t ei[],
            fmi3ValueReference independents[], size_t eii[], fmi3DependencyKind kinds[],
            size_t n)
UNSUPPORTED(fmi3GetFMUState, fmi3FMUState *s)
UNSUPPORTED(fmi3SetFMUState, fmi3FMUState s)
UNSUPPORTED(fmi3FreeFMUState, fmi3FMUState *s)
UNSUPPORTED(fmi3SerializedFMUStateSize, fmi3FMUState s, size_t *size)
UNSUPPORTED(fmi3SerializeFMUState, fmi3FMUState s, fmi3Byte b[], size_t size)
UNSUPPORTED(fmi3DeserializeFMUState, const fmi3Byte b[], size_t size, fmi3FMUState *s)
UNSUPPORTED(fmi3GetDirectionalDerivative, const fmi3ValueReference u[], size_t nu,
            const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
            fmi3Float64 sens[], size_t nsens)
UNSUPPORTED(fmi3GetAdjointDerivative, const fmi3ValueReference u[], size_t nu,
            const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
            fmi3Float64 sens[], size_t nsens)
UNSUPPORTED0(fmi3EnterConfigurationMode)
UNSUPPORTED0(fmi3ExitConfigurationMode)
UNSUPPORTED(fmi3GetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr,
            fmi3Float64 intervals[], fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetIntervalFraction, const fmi3ValueReference vr[], size_t nvr,
            fmi3UInt64 c[], fmi3UInt64 r[], fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetShiftDecimal, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 s[])
UNSUPPORTED(fmi3GetShiftFraction, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 c[],
            fmi3UInt64 r[])
UNSUPPORTED(fmi3SetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr,
            const fmi3Float64 intervals[])
UNSUPPORTED(fmi3SetIntervalFraction, const fmi3ValueReference vr[], size_t nvr,
            const fmi3UInt64 c[], const fmi3UInt64 r[])
UNSUPPORTED(fmi3SetShiftDecimal, const fmi3ValueReference vr[], size_t nvr,
            const fmi3Float64 s[])
UNSUPPORTED(fmi3SetShiftFraction, const fmi3ValueReference vr[], size_t nvr,
            const fmi3UInt64 c[], const fmi3UInt64 r[])
UNSUPPORTED0(fmi3EvaluateDiscreteStates)
UNSUPPORTED(fmi3UpdateDiscreteStates, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *c,
            fmi3Boolean *d, fmi3Boolean *e, fmi3Float64 *f)
UNSUPPORTED0(fmi3EnterEventMode)
UNSUPPORTED0(fmi3EnterContinuousTimeMode)
UNSUPPORTED(fmi3CompletedIntegratorStep, fmi3Boolean noSet, fmi3Boolean *enter,
            fmi3Boolean *terminate)
UNSUPPORTED(fmi3SetTime, fmi3Float64 time)
UNSUPPORTED(fmi3SetContinuousStates, const fmi3Float64 x[], size_t nx)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, fmi3Float64 dx[], size_t nx)
UNSUPPORTED(fmi3GetEventIndicators, fmi3Float64 z[], size_t nz)
UNSUPPORTED(fmi3GetContinuousStates, fmi3Float64 x[], size_t nx)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, fmi3Float64 x[], size_t nx)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, size_t *n)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, size_t *n)
UNSUPPORTED(fmi3GetOutputDerivatives, const fmi3ValueReference vr[], size_t nvr,
            const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
UNSUPPORTED(fmi3ActivateModelPartition, fmi3ValueReference clock, fmi3Float64 t)
