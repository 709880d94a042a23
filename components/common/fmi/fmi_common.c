/* The shared FMI layer: lifecycle, call-sequence checks, value-reference dispatch,
 * logging and status, independent of the FMI version. */
#define FMI_COMMON_TABLES
#include "fmi_common.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MESSAGE_SIZE 2048

static const char *state_name(ModelState s) {
    switch (s) {
    case STATE_INSTANTIATED: return "Instantiated";
    case STATE_INITIALIZATION: return "InitializationMode";
    case STATE_STEP: return "StepMode";
    case STATE_TERMINATED: return "Terminated";
    case STATE_ERROR: return "Error";
    case STATE_FATAL: return "Fatal";
    }
    return "?";
}

static const char *category_of(Status status) {
    switch (status) {
    case STATUS_OK: return "logEvents";
    case STATUS_WARNING: return "logStatusWarning";
    case STATUS_DISCARD: return "logStatusDiscard";
    default: return "logStatusError";
    }
}

static void vlog(const ModelInstance *comp, Status status, const char *format, va_list args) {
    if (!comp || !comp->logMessage) return;
    if (status == STATUS_OK && !comp->loggingOn) return;
    char message[MESSAGE_SIZE];
    vsnprintf(message, sizeof(message), format, args);
    comp->logMessage(comp, status, category_of(status), message);
}

void log_event(const ModelInstance *comp, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(comp, STATUS_OK, format, args);
    va_end(args);
}

void log_warning(const ModelInstance *comp, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(comp, STATUS_WARNING, format, args);
    va_end(args);
}

Status log_status(const ModelInstance *comp, Status status, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(comp, status, format, args);
    va_end(args);
    return status;
}

void check_finite(const ModelInstance *comp, Status *status, const char *name, double value) {
    if (!isfinite(value))
        *status = worst(*status, log_status(comp, STATUS_ERROR,
                                            "parameter %s = %g must be finite", name, value));
}

void check_positive(const ModelInstance *comp, Status *status, const char *name, double value) {
    if (!(value > 0) || !isfinite(value))
        *status = worst(*status, log_status(comp, STATUS_ERROR,
                                            "parameter %s = %g must be positive and finite",
                                            name, value));
}

void check_nonnegative(const ModelInstance *comp, Status *status, const char *name, double value) {
    if (!(value >= 0) || !isfinite(value))
        *status = worst(*status, log_status(comp, STATUS_ERROR,
                                            "parameter %s = %g must be >= 0 and finite",
                                            name, value));
}

void check_range(const ModelInstance *comp, Status *status, const char *name, double value,
                 double lo, double hi) {
    if (!(value >= lo && value <= hi))
        *status = worst(*status, log_status(comp, STATUS_ERROR,
                                            "parameter %s = %g must be in [%g, %g]",
                                            name, value, lo, hi));
}

void check_minimum(const ModelInstance *comp, Status *status, const char *name, double value,
                   double lo, const char *unit) {
    if (value > 0 && value < lo)
        *status = worst(*status, log_status(comp, STATUS_ERROR,
                                            "parameter %s = %g %s is below its minimum %g %s",
                                            name, value, unit, lo, unit));
}

Status check_work(const ModelInstance *comp, double t, double h, double count, double max,
                  const char *what, const char *name, double period) {
    if (count <= max) return STATUS_OK;
    return log_status(comp, STATUS_ERROR,
                      "DoStep(t = %.17g s, h = %g s) would take %.15g %s of %s = %g s, more than "
                      "the %.0f allowed in one DoStep: step by at most %g s at a time", t, h,
                      count, what, name, period, max, max * period);
}

Status stroke_status(int mode, int violations, int previous, bool *log) {
    *log = false;
    if (!violations) return STATUS_OK;
    if (mode == STROKE_ERROR) {
        *log = true;
        return STATUS_ERROR;
    }
    *log = mode == STROKE_WARN_EACH || violations != previous;
    return *log ? STATUS_WARNING : STATUS_OK;
}

void check_stroke_mode(const ModelInstance *comp, Status *status, int mode) {
    if (mode < STROKE_WARN_ONCE || mode > STROKE_ERROR)
        *status = worst(*status, log_status(comp, STATUS_ERROR,
                                            "parameter leg.stroke_status = %d must be 1 (warn "
                                            "once per change), 2 (warn every step) or 3 (error)",
                                            mode));
}

/* ---- lifecycle ----------------------------------------------------------------------- */

ModelInstance *common_instantiate(const char *instanceName, int fmiVersion, const char *token,
                                  void *environment, void *logger, LogMessageFn logMessage,
                                  bool loggingOn) {
    ModelInstance probe = {0};
    probe.instanceName = (char *)(instanceName ? instanceName : "?");
    probe.environment = environment;
    probe.logger = logger;
    probe.logMessage = logger ? logMessage : NULL;
    probe.fmiVersion = fmiVersion;
    if (!instanceName || !*instanceName) {
        log_status(&probe, STATUS_ERROR, "Missing instance name.");
        return NULL;
    }
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        log_status(&probe, STATUS_ERROR, "Wrong instantiation token: expected %s but was %s",
                   INSTANTIATION_TOKEN, token ? token : "NULL");
        return NULL;
    }
    ModelInstance *comp = calloc(1, sizeof(ModelInstance));
    if (!comp) return NULL;
    *comp = probe;
    size_t n = strlen(instanceName) + 1;
    comp->instanceName = malloc(n);
    if (!comp->instanceName) {
        free(comp);
        return NULL;
    }
    memcpy(comp->instanceName, instanceName, n);
    comp->loggingOn = loggingOn;
    comp->state = STATE_INSTANTIATED;
    set_start_values(&comp->data);
    comp->dirty = true;
    log_event(comp, "Instantiated %s (FMI %d)", MODEL_IDENTIFIER, fmiVersion);
    return comp;
}

void common_free(ModelInstance *comp) {
    if (!comp) return;
    free(comp->instanceName);
    free(comp);
}

bool common_refuse(ModelInstance *comp, const char *function) {
    log_status(comp, STATUS_ERROR, "%s is not allowed in state %s.", function,
               state_name(comp->state));
    if (comp->state != STATE_FATAL) comp->state = STATE_ERROR;
    return false;
}

Status common_setup_experiment(ModelInstance *comp, double startTime, bool stopTimeDefined,
                               double stopTime) {
    if (!isfinite(startTime))
        return log_status(comp, STATUS_ERROR, "startTime = %g must be finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return log_status(comp, STATUS_ERROR, "stopTime = %g must be >= startTime = %g",
                          stopTime, startTime);
    comp->startTime = startTime;
    comp->time = startTime;
    comp->stopTimeDefined = stopTimeDefined;
    comp->stopTime = stopTime;
    return STATUS_OK;
}

static Status check_outputs_finite(ModelInstance *comp, const char *when) {
    /* One pass over the Float64 outputs' blocks (outputs_nonfinite, generated); only when it
     * finds one does the table walk below find the first by value reference and name it. */
    if (!outputs_nonfinite(&comp->data)) return STATUS_OK;
    for (size_t k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *v = &VARIABLES[k];
        if (v->type != TYPE_FLOAT64 || v->causality != CAUSALITY_OUTPUT) continue;
        double value = *(const double *)((const char *)&comp->data + v->offset);
        if (!isfinite(value))
            return log_status(comp, STATUS_ERROR, "%s: output %s = %g is not finite at t = %.17g",
                              when, v->name, value, comp->time);
    }
    return STATUS_OK;
}

static Status calculate(ModelInstance *comp, const char *when) {
    Status status = model_initialize(comp);
    if (status <= STATUS_WARNING) status = worst(status, check_outputs_finite(comp, when));
    if (status <= STATUS_WARNING) comp->dirty = false;
    return status;
}

Status common_enter_initialization(ModelInstance *comp) {
    comp->state = STATE_INITIALIZATION;
    comp->dirty = true;
    return STATUS_OK;
}

Status common_exit_initialization(ModelInstance *comp) {
    Status status = calculate(comp, "ExitInitializationMode");
    if (status <= STATUS_WARNING) {
        comp->state = STATE_STEP;
        comp->nSteps = 0;
        comp->time = comp->startTime;
    }
    return status;
}

Status common_do_step(ModelInstance *comp, double t, double h) {
    double now = fabs(comp->time);  /* fmax(1.0, now), inline (now is never NaN) */
    double tolerance = 1e-9 * (now > 1.0 ? now : 1.0);
    if (!isfinite(t) || fabs(t - comp->time) > tolerance)
        return log_status(comp, STATUS_ERROR,
                          "Expected currentCommunicationPoint = %.17g but was %.17g",
                          comp->time, t);
    if (!(h > 0) || !isfinite(h))
        return log_status(comp, STATUS_ERROR,
                          "Expected communicationStepSize > 0 but was %.17g", h);
    if (comp->stopTimeDefined && t + h > comp->stopTime + tolerance)
        return log_status(comp, STATUS_ERROR,
                          "Step to %.17g passes stopTime = %.17g", t + h, comp->stopTime);
    /* A request to terminate answers the step that made it: an importer that retries
     * anyway (other inputs) gets this step's answer, not the last one's. */
    comp->terminateRequested = false;
    Status status = STATUS_OK;
    if (comp->parametersChanged) {
        status = model_initialize(comp);
        comp->parametersChanged = false;
        if (status > STATUS_WARNING) return status;
    }
    status = worst(status, model_do_step(comp, comp->time, h));
    /* A Discard here is a solve that failed for these inputs (the only Discards the models
     * return): retrying the same step cannot succeed, so ask the importer to stop
     * (fmi2GetBooleanStatus(fmi2Terminated), FMI 3 terminateSimulation). */
    if (status == STATUS_DISCARD) comp->terminateRequested = true;
    if (status > STATUS_DISCARD) return status;
    Status finite = check_outputs_finite(comp, "DoStep");
    if (finite != STATUS_OK) return finite;
    if (status != STATUS_DISCARD) {
        comp->nSteps++;
        comp->time = t + h;
    }
    comp->dirty = false;
    return status;
}

Status common_terminate(ModelInstance *comp) {
    comp->state = STATE_TERMINATED;
    return STATUS_OK;
}

Status common_reset(ModelInstance *comp) {
    comp->state = STATE_INSTANTIATED;
    comp->startTime = comp->time = 0;
    comp->stopTimeDefined = false;
    comp->nSteps = 0;
    comp->terminateRequested = false;
    comp->parametersChanged = false;
    comp->dirty = true;
    set_start_values(&comp->data);
    return STATUS_OK;
}

Status common_not_supported(ModelInstance *comp, const char *function) {
    return log_status(comp, STATUS_ERROR, "%s is not supported by %s.", function,
                      MODEL_IDENTIFIER);
}

/* ---- value references ----------------------------------------------------------------- */

static const VariableInfo *find_variable(unsigned int vr) {
#if VR_INDEX_SIZE > 0
    /* the generated index: one load */
    unsigned int row = vr < VR_INDEX_SIZE ? VR_INDEX[vr] : 0;
    return row ? &VARIABLES[row - 1] : NULL;
#else
    /* references of 65536 and more: VARIABLES is sorted by vr, a binary search */
    size_t lo = 0, hi = N_VARIABLES;
    while (lo < hi) {
        size_t mid = (lo + hi) / 2;
        unsigned int here = VARIABLES[mid].vr;
        if (here == vr) return &VARIABLES[mid];
        if (here < vr) lo = mid + 1; else hi = mid;
    }
    return NULL;
#endif
}

static const char *type_name(VarType t) {
    return t == TYPE_FLOAT64 ? "Float64" : t == TYPE_INT32 ? "Int32" : "Boolean";
}

static const char *causality_name(Causality c) {
    switch (c) {
    case CAUSALITY_PARAMETER: return "a parameter";
    case CAUSALITY_INPUT: return "an input";
    case CAUSALITY_OUTPUT: return "an output";
    default: return "a local";
    }
}

Status common_count_mismatch(ModelInstance *comp, const char *f, size_t nvr, size_t nValues) {
    return log_status(comp, STATUS_ERROR, "%s: expected nValues = %zu but was %zu", f, nvr,
                      nValues);
}

/* An error naming the first non-finite of values[0..nvr) (after a Float64 get). */
static Status check_gotten(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                           const double values[]) {
    for (size_t i = 0; i < nvr; i++)
        if (!isfinite(values[i]))
            return log_status(comp, STATUS_ERROR, "%s: value reference %u is %g%s", f, vr[i],
                              values[i], comp->state == STATE_ERROR
                                  ? " (the instance is in the error state after an earlier error)"
                                  : "");
    return STATUS_OK;
}

/* During initialisation an output read after a set is recomputed from the new values. */
static Status fresh(ModelInstance *comp, const char *f, const VariableInfo *v) {
    if (v && v->causality == CAUSALITY_OUTPUT && comp->state == STATE_INITIALIZATION &&
        comp->dirty)
        return calculate(comp, f);
    return STATUS_OK;
}

static void *address(ModelInstance *comp, const VariableInfo *v) {
    return (char *)&comp->data + v->offset;
}

/* lookup with the variable of vr found already (v, NULL when unknown) */
static Status check_access(ModelInstance *comp, const char *f, unsigned int vr,
                           const VariableInfo *v, VarType type, bool forSet,
                           const VariableInfo **out) {
    *out = NULL;
    if (vr == 0 && type == TYPE_FLOAT64 && !forSet) return STATUS_OK;  /* time */
    if (!v)
        return log_status(comp, STATUS_ERROR, "%s: unknown value reference %u", f, vr);
    if (v->type != type)
        return log_status(comp, STATUS_ERROR,
                          "%s is not allowed for value reference %u (%s is of type %s)", f, vr,
                          v->name, type_name(v->type));
    if (forSet) {
        bool ok;
        switch (v->causality) {
        case CAUSALITY_INPUT:
            ok = true;
            break;
        case CAUSALITY_PARAMETER:
            ok = comp->state & (STATE_INSTANTIATED | STATE_INITIALIZATION) ||
                 (v->tunable && comp->state == STATE_STEP);
            break;
        default:
            ok = false;
        }
        if (!ok)
            return log_status(comp, STATUS_ERROR,
                              "%s is not allowed for value reference %u (%s is %s%s) in state %s",
                              f, vr, v->name, causality_name(v->causality),
                              v->causality == CAUSALITY_PARAMETER ? " that is not tunable" : "",
                              state_name(comp->state));
        if (v->causality == CAUSALITY_PARAMETER && comp->state == STATE_STEP)
            comp->parametersChanged = true;
        comp->dirty = true;
    }
    *out = v;
    return STATUS_OK;
}

static Status lookup(ModelInstance *comp, const char *f, unsigned int vr, VarType type,
                     bool forSet, const VariableInfo **out) {
    return check_access(comp, f, vr, find_variable(vr), type, forSet, out);
}

Status common_get_float64(ModelInstance *comp, const char *f, unsigned int vr, double *value) {
    const VariableInfo *v;
    Status s = lookup(comp, f, vr, TYPE_FLOAT64, false, &v);
    if (s == STATUS_OK) s = fresh(comp, f, v);
    if (s <= STATUS_WARNING) *value = v ? *(double *)address(comp, v) : comp->time;
    return s;
}

Status common_get_int32(ModelInstance *comp, const char *f, unsigned int vr, int32_t *value) {
    const VariableInfo *v;
    Status s = lookup(comp, f, vr, TYPE_INT32, false, &v);
    if (s == STATUS_OK) s = fresh(comp, f, v);
    if (s <= STATUS_WARNING) *value = *(int *)address(comp, v);
    return s;
}

Status common_get_boolean(ModelInstance *comp, const char *f, unsigned int vr, bool *value) {
    const VariableInfo *v;
    Status s = lookup(comp, f, vr, TYPE_BOOLEAN, false, &v);
    if (s == STATUS_OK) s = fresh(comp, f, v);
    if (s <= STATUS_WARNING) *value = *(bool *)address(comp, v);
    return s;
}

static Status refuse_nonfinite(ModelInstance *comp, const char *f, const VariableInfo *v,
                               unsigned int vr, double value) {
    return log_status(comp, STATUS_ERROR, "%s: value %g for %s (value reference %u) is not finite",
                      f, value, v->name, vr);
}

Status common_set_float64(ModelInstance *comp, const char *f, unsigned int vr, double value) {
    const VariableInfo *v;
    Status s = lookup(comp, f, vr, TYPE_FLOAT64, true, &v);
    if (s != STATUS_OK) return s;
    if (!isfinite(value)) return refuse_nonfinite(comp, f, v, vr, value);
    *(double *)address(comp, v) = value;
    return STATUS_OK;
}

Status common_set_int32(ModelInstance *comp, const char *f, unsigned int vr, int32_t value) {
    const VariableInfo *v;
    Status s = lookup(comp, f, vr, TYPE_INT32, true, &v);
    if (s == STATUS_OK) *(int *)address(comp, v) = value;
    return s;
}

Status common_set_boolean(ModelInstance *comp, const char *f, unsigned int vr, bool value) {
    const VariableInfo *v;
    Status s = lookup(comp, f, vr, TYPE_BOOLEAN, true, &v);
    if (s == STATUS_OK) *(bool *)address(comp, v) = value;
    return s;
}

/* ---- the block fast path: runs of consecutive value references ------------------------ */

/* The variable of vr[0] and how many of vr[0..n) are one block with it: the generated run
 * (consecutive references, Float64, one causality and tunability, stored one after the
 * other) as far as the caller's references go on consecutively. 0 when vr[0] is not a Float64
 * variable (time, unknown, another type): the scalar path says what it is. */
static size_t float64_block(const unsigned int vr[], size_t n, const VariableInfo **v) {
    const VariableInfo *row = find_variable(vr[0]);
    *v = row;
    size_t run = row ? row->run : 0;
    if (run > n) run = n;
    if (run == 0) return 0;
    size_t k = 1;
    while (k < run && vr[k] == vr[0] + k) k++;
    return k;
}

/* The bits of x - x: 0 for a finite x (see nonfinite_bits). */
static inline uint64_t nonfinite_bit(double x) {
    double d = x - x;
    uint64_t bits;
    memcpy(&bits, &d, sizeof bits);
    return bits;
}

/* Copy n doubles from src to dst; nonfinite_bits of them, in the same pass. */
static uint64_t copy_float64s(double *dst, const void *src, size_t n) {
    uint64_t bad = 0;
    for (size_t k = 0; k < n; k++) {
        double x;
        memcpy(&x, (const char *)src + k * sizeof(double), sizeof x);
        dst[k] = x;
        bad |= nonfinite_bit(x);
    }
    return bad;
}

/* The scalar path of a get during initialisation with values set since the outputs were
 * calculated (an output read recomputes them first). */
static Status get_float64s_scalar(ModelInstance *comp, const char *f, const unsigned int vr[],
                                  size_t nvr, double values[]) {
    Status status = STATUS_OK;
    for (size_t i = 0; i < nvr; i++) {
        status = worst(status, common_get_float64(comp, f, vr[i], &values[i]));
        if (status > STATUS_DISCARD) return status;
    }
    return worst(status, check_gotten(comp, f, vr, nvr, values));
}

Status common_get_float64s(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                           double values[]) {
    if (comp->state == STATE_INITIALIZATION && comp->dirty)
        return get_float64s_scalar(comp, f, vr, nvr, values);
    /* otherwise no get recomputes: the scalar path returns OK or an error, and every value
     * is written before the finiteness check */
    uint64_t bad = 0;
    for (size_t i = 0; i < nvr;) {
        const VariableInfo *v;
        size_t n = float64_block(vr + i, nvr - i, &v);
        if (n == 0) {
            Status s = common_get_float64(comp, f, vr[i], &values[i]);
            if (s > STATUS_DISCARD) return s;
            bad |= nonfinite_bit(values[i]);
            n = 1;
        } else if (n == 1) {
            double x = *(const double *)address(comp, v);
            values[i] = x;
            bad |= nonfinite_bit(x);
        } else {
            bad |= copy_float64s(&values[i], address(comp, v), n);
        }
        i += n;
    }
    return bad ? check_gotten(comp, f, vr, nvr, values) : STATUS_OK;
}

Status common_set_float64s(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                           const double values[]) {
    for (size_t i = 0; i < nvr;) {
        const VariableInfo *v;
        size_t n = float64_block(vr + i, nvr - i, &v);
        if (n == 0) {  /* not a Float64 variable: the scalar path says why */
            Status s = common_set_float64(comp, f, vr[i], values[i]);
            if (s != STATUS_OK) return s;
            i++;
            continue;
        }
        const VariableInfo *first;  /* causality and state checked once for the block */
        Status s = check_access(comp, f, vr[i], v, TYPE_FLOAT64, true, &first);
        if (s != STATUS_OK) return s;
        double *to = (double *)address(comp, first);
        if (nonfinite_bits(&values[i], n)) {
            /* the values before the first non-finite one are stored, as one by one */
            size_t k = 0;
            for (; isfinite(values[i + k]); k++) to[k] = values[i + k];
            return refuse_nonfinite(comp, f, first + k, vr[i + k], values[i + k]);
        }
        if (n == 1) to[0] = values[i];
        else memcpy(to, &values[i], n * sizeof(double));
        i += n;
    }
    return STATUS_OK;
}
