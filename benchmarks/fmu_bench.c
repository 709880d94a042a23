/* Native benchmark harness: load an FMI 2.0 co-simulation binary and step it in a tight
 * loop, driving chosen Real inputs with offset + amplitude * sin(2 pi f t), and print the
 * cost of one step (set inputs + fmi2DoStep [+ get outputs]) in microseconds as one JSON
 * line.
 *
 *   fmu_bench LIBRARY GUID STEPS STEP_SIZE FREQ_HZ SPEC ...
 *
 * with each SPEC one of
 *   VR:OFFSET:AMPLITUDE[:PHASE]  a Real input (PHASE in rad, default 0: pi/2 with
 *                                AMPLITUDE * 2 pi FREQ drives a velocity input that matches
 *                                a position input)
 *   p:VR=VALUE                   a Real parameter set in initialisation mode
 *   g:VR                         a Real output read with one fmi2GetReal after every DoStep,
 *                                as a master reads what it connects
 * Wall and process CPU time per step are printed. The inputs are tabulated for one period
 * before the timed loop, so the figure is the FMU's (fmi2SetReal + fmi2DoStep
 * [+ fmi2GetReal]), not sin()'s.
 *
 * Run by benchmarks/bench_kinematics.py, which compares it with stepping the same FMU
 * from fmpy in the same script.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_INPUTS 64

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    if (status > fmi2OK) fprintf(stderr, "[%s] %s: %s\n", name, category, message);
}

static double clock_s(clockid_t id) {
    struct timespec ts;
    clock_gettime(id, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double now(void) { return clock_s(CLOCK_MONOTONIC); }

/* CPU time of this process: on a loaded machine the time the loop actually ran */
static double cpu(void) { return clock_s(CLOCK_PROCESS_CPUTIME_ID); }

#define LOAD(name)                                                               \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                          \
    if (!name) {                                                                 \
        fprintf(stderr, "missing symbol %s\n", #name);                           \
        return 2;                                                                \
    }

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: %s LIBRARY GUID STEPS STEP_SIZE FREQ_HZ VR:OFFSET:AMPLITUDE...\n",
                argv[0]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], dlerror());
        return 2;
    }
    LOAD(fmi2Instantiate)
    LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2SetReal)
    LOAD(fmi2GetReal)
    LOAD(fmi2DoStep)
    LOAD(fmi2FreeInstance)

    long steps = atol(argv[3]);
    double h = atof(argv[4]), freq = atof(argv[5]);
    int n = 0, n_par = 0, n_out = 0;
    fmi2ValueReference vr[MAX_INPUTS], par_vr[MAX_INPUTS], out_vr[MAX_INPUTS];
    double offset[MAX_INPUTS], amplitude[MAX_INPUTS], phase[MAX_INPUTS], par[MAX_INPUTS];
    double out[MAX_INPUTS];
    for (int k = 6; k < argc; k++) {
        unsigned int r;
        if (n < MAX_INPUTS) phase[n] = 0;
        if (argv[k][0] == 'p' && n_par < MAX_INPUTS &&
            sscanf(argv[k], "p:%u=%lf", &r, &par[n_par]) == 2) {
            par_vr[n_par++] = r;
        } else if (argv[k][0] == 'g' && n_out < MAX_INPUTS && sscanf(argv[k], "g:%u", &r) == 1) {
            out_vr[n_out++] = r;
        } else if (n < MAX_INPUTS &&
                   sscanf(argv[k], "%u:%lf:%lf:%lf", &r, &offset[n], &amplitude[n], &phase[n]) >= 3) {
            vr[n++] = r;
        } else {
            fprintf(stderr, "bad spec %s (want VR:OFFSET:AMPLITUDE[:PHASE], p:VR=VALUE or g:VR; "
                    "at most %d of each)\n", argv[k], MAX_INPUTS);
            return 2;
        }
    }
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "", &callbacks,
                                      fmi2False, fmi2False);
    if (!c) return 1;
    if (fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) > fmi2Warning ||
        fmi2EnterInitializationMode(c) > fmi2Warning ||
        (n_par > 0 && fmi2SetReal(c, par_vr, n_par, par) > fmi2Warning) ||
        fmi2ExitInitializationMode(c) > fmi2Warning)
        return 1;
    /* the inputs of one period (or of every step), tabulated so that the timed loop
     * measures the FMU, not sin() */
    long period = steps;
    if (freq > 0 && fabs(1 / (freq * h) - floor(1 / (freq * h) + 0.5)) < 1e-9)
        period = (long)floor(1 / (freq * h) + 0.5);
    if (period > steps) period = steps;
    double *table = malloc(sizeof(double) * (size_t)(period > 0 ? period : 1) * (size_t)(n > 0 ? n : 1));
    if (!table) return 1;
    for (long k = 0; k < period; k++) {
        double w = 6.283185307179586 * freq * (k * h);
        for (int i = 0; i < n; i++) table[k * n + i] = offset[i] + amplitude[i] * sin(w + phase[i]);
    }
    long failures = 0;
    double t0 = now(), c0 = cpu();
    for (long k = 0; k < steps; k++) {
        double t = k * h;
        fmi2SetReal(c, vr, n, &table[(k % period) * n]);
        if (fmi2DoStep(c, t, h, fmi2True) > fmi2Warning) failures++;
        if (n_out > 0 && fmi2GetReal(c, out_vr, n_out, out) > fmi2Warning) failures++;
    }
    double elapsed = now() - t0, cpu_elapsed = cpu() - c0;
    fmi2FreeInstance(c);
    free(table);
    printf("{\"steps\": %ld, \"us_per_step\": %.4f, \"cpu_us_per_step\": %.4f, "
           "\"failures\": %ld}\n", steps, 1e6 * elapsed / steps, 1e6 * cpu_elapsed / steps,
           failures);
    return 0;
}
