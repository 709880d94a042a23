/* The shared FMI layer: what every component's model code sees.
 *
 * A component implements three functions (below) and reads and writes its variables
 * through M(field), a field of the ModelData struct generated from its
 * variables.toml. Everything the FMI standard demands (instance lifecycle,
 * call-sequence checks, value-reference dispatch, logging, status) lives here and in
 * fmi_common.c, fmi2_api.c and fmi3_api.c, once for every component.
 */
#ifndef FMI_COMMON_H
#define FMI_COMMON_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum { STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL } Status;
typedef enum { TYPE_FLOAT64, TYPE_INT32, TYPE_BOOLEAN } VarType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_LOCAL } Causality;

typedef struct {
    unsigned int vr;
    VarType type;
    Causality causality;
    bool tunable;
    size_t offset;      /* offsetof(ModelData, field) */
    const char *name;
    unsigned int run;   /* Float64: rows from this one on that are one block (0 for other types) */
} VariableInfo;

typedef enum {
    STATE_INSTANTIATED   = 1 << 0,
    STATE_INITIALIZATION = 1 << 1,
    STATE_STEP           = 1 << 2,
    STATE_TERMINATED     = 1 << 3,
    STATE_ERROR          = 1 << 4,
    STATE_FATAL          = 1 << 5,
} ModelState;

#ifdef FMI_COMMON_TABLES
#include <string.h>

/* The OR of the bits of x - x over the n doubles at p: 0 when every one is finite (x - x is
 * +0 for a finite x, NaN for an infinite or NaN one; a directed rounding mode may give -0,
 * which only sends the caller to its exact, slower check). */
static inline uint64_t nonfinite_bits(const void *p, size_t n) {
    uint64_t bad = 0;
    for (size_t k = 0; k < n; k++) {
        double x, d;
        uint64_t bits;
        memcpy(&x, (const char *)p + k * sizeof(double), sizeof x);
        d = x - x;
        memcpy(&bits, &d, sizeof bits);
        bad |= bits;
    }
    return bad;
}
#endif

#include "model_variables.h"

typedef struct ModelInstance ModelInstance;

/* Set by the FMI 2 / FMI 3 layer: forwards one formatted message to the importer's logger. */
typedef void (*LogMessageFn)(const ModelInstance *comp, Status status, const char *category,
                             const char *message);

struct ModelInstance {
    char *instanceName;
    int fmiVersion;
    void *environment;
    void *logger;             /* the importer's callback, typed by the version layer */
    LogMessageFn logMessage;
    bool loggingOn;
    ModelState state;
    double startTime;
    double time;              /* communication point reached by the last DoStep */
    bool stopTimeDefined;
    double stopTime;
    uint64_t nSteps;          /* DoStep calls since initialisation */
    bool dirty;               /* inputs or parameters set since outputs were calculated */
    bool parametersChanged;   /* a tunable parameter was set in step mode */
    bool terminateRequested;  /* the model asks the importer to stop */
    ModelData data;
};

/* The model's data: M(leg_length[i]) reads like the paper. */
#define M(v) (comp->data.v)

/* ---- implemented by each component ------------------------------------------------ */

/* Check parameters and inputs; compute derived data and the outputs from the current
 * inputs without advancing any state. Called at ExitInitializationMode, when outputs
 * are read during initialisation after a set, and after a tunable parameter changed. */
Status model_initialize(ModelInstance *comp);

/* Advance from t to t + h with the inputs as set before the call; afterwards the
 * outputs hold their values at t + h. */
Status model_do_step(ModelInstance *comp, double t, double h);

/* ---- services of the shared layer -------------------------------------------------- */

/* A message under logEvents, sent only while debug logging is on. */
void log_event(const ModelInstance *comp, const char *format, ...)
    __attribute__((format(printf, 2, 3)));

/* A warning, always sent to the importer. */
void log_warning(const ModelInstance *comp, const char *format, ...)
    __attribute__((format(printf, 2, 3)));

/* Log at `status` (discard, error, fatal) and return it: `return log_status(comp, ...)`. */
Status log_status(const ModelInstance *comp, Status status, const char *format, ...)
    __attribute__((format(printf, 3, 4)));

/* Parameter checks that log "parameter NAME = VALUE must be ..." and return an error.
 * They keep the worst status in *status so a model can check all and report all. */
void check_positive(const ModelInstance *comp, Status *status, const char *name, double value);
void check_nonnegative(const ModelInstance *comp, Status *status, const char *name, double value);
void check_finite(const ModelInstance *comp, Status *status, const char *name, double value);
void check_range(const ModelInstance *comp, Status *status, const char *name, double value,
                 double lo, double hi);
/* A positive parameter with a physical lower bound (the `min` of variables.toml): logs
 * "parameter NAME = VALUE UNIT is below its minimum LO UNIT (...)" when 0 < value < lo (a
 * value <= 0 is check_positive's to report). */
void check_minimum(const ModelInstance *comp, Status *status, const char *name, double value,
                   double lo, const char *unit);

/* Bounded work per call: DoStep(t, h) would do `count` units of work (`what`: "samples",
 * "solver steps"), one per `period` s of the parameter `name`. An Error naming t, h, the
 * parameter and the maximum unless count <= max (count may be any double, h / period
 * before rounding, inf or NaN). A model calls it before it does any of the work. */
Status check_work(const ModelInstance *comp, double t, double h, double count, double max,
                  const char *what, const char *name, double period);

/* Stroke violations (legs as bits of `violations`, `previous` the last call's): whether
 * to log them now (*log) and the status to return, for the parameter leg.stroke_status
 * (STROKE_WARN_ONCE: a warning with its message when the set of legs changes, OK while it
 * stays; STROKE_WARN_EACH: a warning with its message on every call; STROKE_ERROR). */
enum { STROKE_WARN_ONCE = 1, STROKE_WARN_EACH = 2, STROKE_ERROR = 3 };
Status stroke_status(int mode, int violations, int previous, bool *log);
void check_stroke_mode(const ModelInstance *comp, Status *status, int mode);

/* The worse of two statuses. */
static inline Status worst(Status a, Status b) { return a > b ? a : b; }

/* ---- used by the FMI 2 / FMI 3 layers only ------------------------------------------ */

ModelInstance *common_instantiate(const char *instanceName, int fmiVersion,
                                  const char *token, void *environment, void *logger,
                                  LogMessageFn logMessage, bool loggingOn);
void common_free(ModelInstance *comp);
/* A call in a state that does not allow it: logs, moves to the error state, returns false. */
bool common_refuse(ModelInstance *comp, const char *function);

/* Whether comp may be called in its state (one of `states`); else common_refuse. Inline: it
 * is on the path of every get, set and step. */
static inline bool common_allowed(ModelInstance *comp, const char *function, int states) {
    if (!comp) return false;
    return (comp->state & states) ? true : common_refuse(comp, function);
}

/* Every FMI entry point returns through here: an error moves the instance to the error
 * state, a fatal to the fatal state. */
static inline Status common_finish(ModelInstance *comp, Status status) {
    if (comp && status >= STATUS_ERROR) {
        if (status == STATUS_ERROR && comp->state != STATE_FATAL) comp->state = STATE_ERROR;
        if (status == STATUS_FATAL) comp->state = STATE_FATAL;
    }
    return status;
}

Status common_setup_experiment(ModelInstance *comp, double startTime, bool stopTimeDefined,
                               double stopTime);
Status common_enter_initialization(ModelInstance *comp);
Status common_exit_initialization(ModelInstance *comp);
Status common_do_step(ModelInstance *comp, double t, double h);
Status common_terminate(ModelInstance *comp);
Status common_reset(ModelInstance *comp);
Status common_not_supported(ModelInstance *comp, const char *function);

/* Value-reference dispatch: one scalar per call; they log and return an error for an
 * unknown reference, a wrong type, a variable that cannot be set now, a non-finite value. */
Status common_get_float64(ModelInstance *comp, const char *f, unsigned int vr, double *value);
Status common_get_int32(ModelInstance *comp, const char *f, unsigned int vr, int32_t *value);
Status common_get_boolean(ModelInstance *comp, const char *f, unsigned int vr, bool *value);
Status common_set_float64(ModelInstance *comp, const char *f, unsigned int vr, double value);
Status common_set_int32(ModelInstance *comp, const char *f, unsigned int vr, int32_t value);
Status common_set_boolean(ModelInstance *comp, const char *f, unsigned int vr, bool value);
/* Float64 get/set of nvr references: a run of consecutive references that the generated
 * table makes one block (VariableInfo.run) is found with one index lookup and copied as a
 * block (Set: the causality and state checked once, every value of the run checked finite
 * before any is stored); the same statuses and messages as calling the scalar functions in
 * order. Get ends with an error naming the first non-finite value it read (NaN never leaves
 * an FMU with OK, in any state, the error state included). */
Status common_get_float64s(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                           double values[]);
Status common_set_float64s(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                           const double values[]);
/* FMI 3 passes nValues besides nvr: an error unless they are equal. */
Status common_count_mismatch(ModelInstance *comp, const char *f, size_t nvr, size_t nValues);
static inline Status common_begin_get(ModelInstance *comp, const char *f, size_t nvr, size_t nValues) {
    return nvr == nValues ? STATUS_OK : common_count_mismatch(comp, f, nvr, nValues);
}
static inline Status common_begin_set(ModelInstance *comp, const char *f, size_t nvr, size_t nValues) {
    return nvr == nValues ? STATUS_OK : common_count_mismatch(comp, f, nvr, nValues);
}

#endif /* FMI_COMMON_H */
