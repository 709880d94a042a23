/*
 * A test FMU that asks the importer to end the simulation (tests/master/test_terminate.py).
 *
 * One source for FMI 2.0 (-DFMI_VERSION=2) and FMI 3.0 (-DFMI_VERSION=3) co-simulation.
 * Variables (value references):
 *   1  y        output     the FMU's time, s
 *   2  stop_at  parameter  the time at which it asks to stop, s
 *   3  mode     parameter  how it asks, from the first step that reaches stop_at:
 *                          0: FMI 3 terminateSimulation with OK, the step completed
 *                             (FMI 2 cannot say this with OK: it returns OK and goes on)
 *                          1: FMI 3 early return (earlyReturn, lastSuccessfulTime = stop_at)
 *                             with OK; FMI 2 as mode 0
 *                          2: Discard and the terminate flag (FMI 2 fmi2Terminated with
 *                             fmi2LastSuccessfulTime = stop_at, FMI 3 terminateSimulation)
 *                          3: Discard without the terminate flag
 * Every other function of the standard is a stub in a second file (stubs.c, generated
 * by the test) that returns Error.
 */
#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#if FMI_VERSION == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

typedef struct {
    double time, stop_at, mode;
    bool terminated;        /* asked to stop (fmi2Terminated) */
    double last;            /* fmi2LastSuccessfulTime */
} Instance;

static void reset(Instance *c)
{
    c->time = 0.0;
    c->stop_at = INFINITY;
    c->mode = 0.0;
    c->terminated = false;
    c->last = 0.0;
}

static Instance *new_instance(void)
{
    Instance *c = calloc(1, sizeof *c);
    if (c)
        reset(c);
    return c;
}

static double *variable(Instance *c, unsigned vr)
{
    switch (vr) {
    case 1: return &c->time;
    case 2: return &c->stop_at;
    case 3: return &c->mode;
    default: return NULL;
    }
}

static int get(Instance *c, const unsigned *vr, size_t n, double *values)
{
    for (size_t k = 0; k < n; k++) {
        const double *v = variable(c, vr[k]);
        if (!v)
            return 3;
        values[k] = *v;
    }
    return 0;
}

static int set(Instance *c, const unsigned *vr, size_t n, const double *values)
{
    for (size_t k = 0; k < n; k++) {
        double *v = variable(c, vr[k]);
        if (!v || vr[k] == 1)
            return 3;
        *v = values[k];
    }
    return 0;
}

/* The step from t by h: 0 (OK), 2 (Discard); *ask: 0 none, 1 terminate, 2 early return */
static int step(Instance *c, double t, double h, int *ask)
{
    *ask = 0;
    if (t + h < c->stop_at - 1e-12) {
        c->time = t + h;
        return 0;
    }
    switch ((int)c->mode) {
    case 0:
        c->time = t + h;
        *ask = 1;
        return 0;
    case 1:
        c->time = c->stop_at;
        *ask = 2;
        return 0;
    case 2:
        c->terminated = true;
        c->last = c->stop_at;
        *ask = 1;
        return 2;
    default:
        return 2;
    }
}

#if FMI_VERSION == 2
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String token,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    (void)name; (void)token; (void)resources; (void)functions; (void)visible; (void)logging;
    return type == fmi2CoSimulation ? new_instance() : NULL;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_on, fmi2Real stop)
{
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    ((Instance *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { reset(c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    return (fmi2Status)get(c, vr, n, v);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[])
{
    return (fmi2Status)set(c, vr, n, v);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    int ask;
    (void)no_prior;
    return (fmi2Status)step(c, t, h, &ask);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (s != fmi2Terminated)
        return fmi2Discard;
    *value = ((Instance *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s != fmi2LastSuccessfulTime)
        return fmi2Discard;
    *value = ((Instance *)c)->last;
    return fmi2OK;
}
#else
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[])
{
    (void)c; (void)on; (void)n; (void)cat;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean event_mode, fmi3Boolean early_allowed,
    const fmi3ValueReference required[], size_t n_required, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)event_mode;
    (void)early_allowed; (void)required; (void)n_required; (void)env; (void)log; (void)update;
    return new_instance();
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tol_on, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stop_on, fmi3Float64 stop)
{
    (void)tol_on; (void)tol; (void)stop_on; (void)stop;
    ((Instance *)c)->time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { reset(c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 v[], size_t nv)
{
    return nv == n ? (fmi3Status)get(c, vr, n, v) : fmi3Error;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nv)
{
    return nv == n ? (fmi3Status)set(c, vr, n, v) : fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last)
{
    Instance *inst = c;
    int ask;
    int status = step(inst, t, h, &ask);
    (void)no_prior;
    *event = fmi3False;
    *terminate = ask == 1 ? fmi3True : fmi3False;
    *early = ask == 2 ? fmi3True : fmi3False;
    *last = inst->time;
    return (fmi3Status)status;
}
#endif
