/*
 * The co-simulation master's native kernel: runs a compiled schedule for many base steps
 * per call from Python (stewartsim/kernel.py builds the operations; stewartsim/execution.py
 * calls sk_run in chunks).
 *
 * A plan is a flat list of operations per tick of the schedule's period (CSR: the
 * operations of tick n are ops[first[n % period]] .. ops[first[n % period + 1] - 1]),
 * then a list of observer operations run after every step with the tick reached. Every
 * GET, SET and DOSTEP is exactly the FMI call the Python master makes through its ports
 * and steppers (same function, instance, value references, buffers), so the two paths
 * give bit-identical results. Time is integer nanoseconds: the communication point of
 * step n is (double)(start + n * step) / 1e9, which is what Python's int / int gives for
 * times below 2^53 ns (kernel.py checks that bound).
 *
 * The run stops at the first status above Warning (fmi2Warning = fmi3Warning = 1) and
 * reports which operation of which step failed; what was recorded up to the last
 * completed step stays in the recorder rows.
 *
 * An FMI 3 step that asks to end the simulation (terminateSimulation or earlyReturn with
 * OK or Warning) stops the run with SK_REQUEST: an early return at once (its step is not
 * completed), terminateSimulation after the rest of that tick and its observers (the
 * step is completed). The result holds the flags of the step that stopped the run (for a
 * failed FMI 3 step too), so the Python side reports the request as its loop does.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#if defined(_WIN32)
#define SK_EXPORT __declspec(dllexport)
#else
#define SK_EXPORT __attribute__((visibility("default")))
#endif

/* Operation codes (kernel.py mirrors them) */
enum {
    SK_GET2 = 1,    /* fmi2GetReal(instance, vr, n, values) */
    SK_SET2 = 2,    /* fmi2SetReal(instance, vr, n, values) */
    SK_STEP2 = 3,   /* fmi2DoStep(instance, t, h, fmi2True) */
    SK_SCEN2 = 4,   /* values[j] = table[row][cols[j]], then fmi2SetReal */
    SK_GET3 = 5,    /* fmi3GetFloat64(instance, vr, n, values, n) */
    SK_SET3 = 6,    /* fmi3SetFloat64(instance, vr, n, values, n) */
    SK_STEP3 = 7,   /* fmi3DoStep(instance, t, h, fmi3True, &event, &terminate, &early, &last) */
    SK_SCEN3 = 8,   /* as SK_SCEN2 with fmi3SetFloat64 */
    SK_RECORD = 9   /* row `count` of data = values[0 .. n-1]; ticks[count] = time in ns */
};

/* Internal failures (negative, never an FMI status) */
enum { SK_BAD_CODE = -1, SK_NO_ROOM = -2, SK_NO_SAMPLE = -3, SK_REQUEST = -4 };

typedef union {
    fmi2GetRealTYPE *get2;
    fmi2SetRealTYPE *set2;
    fmi2DoStepTYPE *step2;
    fmi3GetFloat64TYPE *get3;
    fmi3SetFloat64TYPE *set3;
    fmi3DoStepTYPE *step3;
} sk_function;

typedef struct {
    int32_t code;           /* SK_* */
    int32_t every;          /* observer operations: only on ticks that are multiples (>= 1) */
    sk_function fn;         /* the FMU's C function */
    void *instance;         /* fmi2Component / fmi3Instance */
    const void *vr;         /* value references, n of them (unsigned int / uint32_t) */
    size_t n;               /* values moved */
    double *values;         /* GET: destination; SET, SCEN: source; RECORD: the row */
    double h;               /* DOSTEP: communication step size, s */
    const double *table;    /* SCEN: sampled scenario, `stride` values per row */
    const int64_t *cols;    /* SCEN: table column of each of the n values */
    int64_t stride;         /* SCEN: values per table row */
    int64_t offset;         /* SCEN: table row of step n is n + offset */
    int64_t table_rows;     /* SCEN: rows in table */
    double *data;           /* RECORD: rows of n values */
    int64_t *ticks;         /* RECORD: time of each row, ns */
    int64_t count;          /* RECORD: rows written (in/out) */
    int64_t capacity;       /* RECORD: rows available */
} sk_op;

typedef struct {
    const sk_op *ops;       /* the operations of every tick of the period, tick by tick */
    const int64_t *first;   /* period + 1 indices into ops */
    int64_t period;         /* ticks in the schedule's period */
    sk_op *observe;         /* run after each step with the tick reached */
    int64_t n_observe;
    int64_t start_ticks;    /* start time, ns */
    int64_t step_ticks;     /* base step, ns */
} sk_plan;

typedef struct {
    int64_t done;           /* steps completed */
    int64_t tick;           /* failure: the step (step operation) or tick reached (observer) */
    int64_t op;             /* failure: index into ops or observe */
    int32_t status;         /* failure: FMI status > Warning, or SK_BAD_CODE.. (< 0); else 0 */
    int32_t observer;       /* failure: 1 when it is an observer operation */
    int32_t step_status;    /* SK_REQUEST: the FMI status of the step that asked */
    int32_t terminate;      /* FMI 3 step that stopped the run: terminateSimulation */
    int32_t early;          /* ... earlyReturn */
    int32_t pad;
    double last;            /* ... lastSuccessfulTime, s */
} sk_result;

/* What an FMI 3 step returned through its pointers */
typedef struct {
    fmi3Boolean terminate, early;
    fmi3Float64 last;
} sk_flags;

/* One GET, SET or DOSTEP; returns the FMI status (or an internal code < 0). An FMI 3
 * DOSTEP writes its terminateSimulation, earlyReturn and lastSuccessfulTime to *flags. */
static int sk_call(const sk_op *op, double t, sk_flags *flags)
{
    switch (op->code) {
    case SK_GET2:
        return (int)op->fn.get2(op->instance, op->vr, op->n, op->values);
    case SK_SET2:
        return (int)op->fn.set2(op->instance, op->vr, op->n, op->values);
    case SK_STEP2:
        return (int)op->fn.step2(op->instance, t, op->h, fmi2True);
    case SK_GET3:
        return (int)op->fn.get3(op->instance, op->vr, op->n, op->values, op->n);
    case SK_SET3:
        return (int)op->fn.set3(op->instance, op->vr, op->n, op->values, op->n);
    case SK_STEP3: {
        fmi3Boolean event = fmi3False;
        flags->terminate = fmi3False;
        flags->early = fmi3False;
        flags->last = t;
        return (int)op->fn.step3(op->instance, t, op->h, fmi3True, &event, &flags->terminate,
                                 &flags->early, &flags->last);
    }
    default:
        return SK_BAD_CODE;
    }
}

/* Scenario inputs of step n: copy the sampled row into the port's buffer, then set it. */
static int sk_scenario(const sk_op *op, int64_t n)
{
    int64_t row = n + op->offset;
    const double *src;
    size_t j;
    if (row < 0 || row >= op->table_rows)
        return SK_NO_SAMPLE;
    src = op->table + row * op->stride;
    for (j = 0; j < op->n; j++)
        op->values[j] = src[op->cols[j]];
    if (op->code == SK_SCEN2)
        return (int)op->fn.set2(op->instance, op->vr, op->n, op->values);
    return (int)op->fn.set3(op->instance, op->vr, op->n, op->values, op->n);
}

static int sk_record(sk_op *op, int64_t ticks_ns)
{
    if (op->count >= op->capacity)
        return SK_NO_ROOM;
    if (op->n)
        memcpy(op->data + (size_t)op->count * op->n, op->values, op->n * sizeof(double));
    op->ticks[op->count] = ticks_ns;
    op->count++;
    return 0;
}

/* sizeof(sk_op), sizeof(sk_plan), sizeof(sk_result): kernel.py checks its mirror. */
SK_EXPORT int64_t sk_layout(int which)
{
    switch (which) {
    case 0: return (int64_t)sizeof(sk_op);
    case 1: return (int64_t)sizeof(sk_plan);
    case 2: return (int64_t)sizeof(sk_result);
    case 3: return (int64_t)offsetof(sk_op, count);
    default: return -1;
    }
}

static void sk_keep_flags(sk_result *result, const sk_flags *flags)
{
    result->terminate = flags->terminate ? 1 : 0;
    result->early = flags->early ? 1 : 0;
    result->last = flags->last;
}

/*
 * Run steps tick .. tick + steps - 1. Returns 0 when all are done, else the failing status
 * or SK_REQUEST (see sk_result). result->done counts the steps whose operations all
 * succeeded (an observer failure after step n counts step n as done, as the Python master
 * does; so does a terminateSimulation request in step n, an early return does not).
 */
SK_EXPORT int sk_run(const sk_plan *plan, int64_t tick, int64_t steps, sk_result *result)
{
    int64_t n, end = tick + steps;
    memset(result, 0, sizeof *result);
    for (n = tick; n < end; n++) {
        const double t = (double)(plan->start_ticks + n * plan->step_ticks) / 1e9;
        const int64_t p = n % plan->period;
        const int64_t reached = n + 1;
        int64_t k, request = -1;
        sk_flags flags = {fmi3False, fmi3False, 0.0};
        for (k = plan->first[p]; k < plan->first[p + 1]; k++) {
            const sk_op *op = &plan->ops[k];
            int status = (op->code == SK_SCEN2 || op->code == SK_SCEN3)
                             ? sk_scenario(op, n) : sk_call(op, t, &flags);
            const int asks = op->code == SK_STEP3 && (flags.terminate || flags.early);
            if (status > fmi2Warning || status < 0 || (asks && flags.early)) {
                result->done = n - tick;
                result->tick = n;
                result->op = k;
                result->status = status > fmi2Warning || status < 0 ? status : SK_REQUEST;
                result->step_status = status;
                if (op->code == SK_STEP3)
                    sk_keep_flags(result, &flags);
                return result->status;
            }
            if (asks && request < 0) {      /* the first request of this tick */
                request = k;
                result->step_status = status;
                sk_keep_flags(result, &flags);
            }
        }
        for (k = 0; k < plan->n_observe; k++) {
            sk_op *op = &plan->observe[k];
            int status;
            if (op->every > 1 && reached % op->every != 0)
                continue;
            status = op->code == SK_RECORD
                         ? sk_record(op, plan->start_ticks + reached * plan->step_ticks)
                         : sk_call(op, t, &flags);
            if (status > fmi2Warning || status < 0) {
                result->done = reached - tick;
                result->tick = reached;
                result->op = k;
                result->status = status;
                result->observer = 1;
                return status;
            }
        }
        if (request >= 0) {
            result->done = reached - tick;
            result->tick = n;
            result->op = request;
            result->status = SK_REQUEST;
            return SK_REQUEST;
        }
    }
    result->done = steps;
    return 0;
}
