/* Random legal and illegal FMI call sequences against one FMU binary (FMI 2 or 3).
 *
 *   fuzz LIBRARY VERSION TOKEN SEED CALLS VR:TYPE...      (TYPE r = Float64, i = Int32, b = Boolean)
 *
 * Calls lifecycle functions in any order, sets random values (NaN, Inf, huge, tiny, random)
 * to random references, steps with odd times and step sizes, and gets every variable.
 * Counts the calls that take more than 1 s and the Float64 getter calls that return a
 * non-finite value with OK or Warning (the first few of each on stderr) and goes on; a
 * crash or a hang (alarm, 20 s per call) ends the process abnormally. Prints
 * "calls N slow S nonfinite F" at the end and exits 1 when S or F is not 0.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

typedef void (*logger2)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    logger2 logger;
    void *(*alloc)(size_t, size_t);
    void (*freemem)(void *);
    void *stepFinished;
    void *env;
} Callbacks2;

static void logger_fmi2(void *e, const char *n, int s, const char *c, const char *m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}
static void logger_fmi3(void *e, int s, const char *c, const char *m) { (void)e; (void)s; (void)c; (void)m; }

static uint64_t rng;
static uint64_t next(void) {
    rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
    return rng;
}
static double uniform(void) { return (next() >> 11) * (1.0 / 9007199254740992.0); }
static double odd_value(void) {
    switch (next() % 10) {
    case 0: return NAN;
    case 1: return INFINITY * ((next() & 1) ? 1 : -1);
    case 2: return 1e308 * ((next() & 1) ? 1 : -1);
    case 3: return 1e-308;
    case 4: return 0.0;
    case 5: return -1.0;
    default: return (uniform() - 0.5) * pow(10.0, (double)(next() % 7) - 3);
    }
}
static double odd_step(void) {
    switch (next() % 12) {
    case 0: return NAN;
    case 1: return -1e-3;
    case 2: return 0.0;
    case 3: return 1e-12;
    case 4: return 1.0;
    case 5: return 1e4;
    case 6: return (next() & 1) ? 1e15 : INFINITY;
    default: return 1e-3;
    }
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void *lib;
static void *sym(const char *name) {
    void *f = dlsym(lib, name);
    if (!f) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return f;
}

static long calls, slow, nonfinite;
static double started;
#define TIMED(expr) (started = now(), calls++, (expr))
static void check_time(const char *what) {
    double took = now() - started;
    if (took > 1.0 && slow++ < 5)
        fprintf(stderr, "%s took %.2f s (call %ld)\n", what, took, calls);
}

int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: fuzz LIB VERSION TOKEN SEED CALLS VR:TYPE...\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    int version = atoi(argv[2]);
    const char *token = argv[3];
    rng = strtoull(argv[4], NULL, 10) * 2654435761u + 88172645463325252ull;
    long budget = atol(argv[5]);
    int n = argc - 6;
    unsigned int *vr = calloc(n + 1, sizeof(unsigned int));
    char *type = calloc(n + 1, 1);
    unsigned int *reals = calloc(n + 1, sizeof(unsigned int));
    int nreal = 0;
    for (int k = 0; k < n; k++) {
        vr[k] = (unsigned int)strtoul(argv[6 + k], NULL, 10);
        type[k] = strchr(argv[6 + k], ':')[1];
        if (type[k] == 'r') reals[nreal++] = vr[k];
    }
    double *values = calloc(nreal + 1, sizeof(double));
    Callbacks2 cb = {logger_fmi2, calloc, free, NULL, NULL};
    void *c = NULL;
    double t = 0;
    while (calls < budget) {
        alarm(20);  /* a call that hangs ends the process */
        if (!c) {
            if (version == 2) {
                void *(*inst)(const char *, int, const char *, const char *, const Callbacks2 *, int, int) = sym("fmi2Instantiate");
                c = TIMED(inst("fuzz%s", 1, (next() % 50) ? token : "{bad%n}", "", &cb, 0, (int)(next() & 1)));
            } else {
                void *(*inst)(const char *, const char *, const char *, bool, bool, bool, bool, const void *, size_t, void *, void (*)(void *, int, const char *, const char *), void *) = sym("fmi3InstantiateCoSimulation");
                c = TIMED(inst("fuzz%s", (next() % 50) ? token : "{bad%n}", "", false, (bool)(next() & 1), false, false, NULL, 0, NULL, logger_fmi3, NULL));
            }
            check_time("instantiate");
            t = 0;
            continue;
        }
        int op = (int)(next() % 12);
        unsigned int r = n ? vr[next() % n] : 0;
        int status = 0;
        if (version == 2) {
            switch (op) {
            case 0: { int (*f)(void *, int, double, double, int, double) = sym("fmi2SetupExperiment"); status = TIMED(f(c, 0, 0, 0.0, (int)(next() & 1), 10.0)); break; }
            case 1: { int (*f)(void *) = sym("fmi2EnterInitializationMode"); status = TIMED(f(c)); break; }
            case 2: { int (*f)(void *) = sym("fmi2ExitInitializationMode"); status = TIMED(f(c)); break; }
            case 3: case 4: { int (*f)(void *, double, double, int) = sym("fmi2DoStep"); double h = odd_step(); double at = (next() % 8) ? t : odd_value(); status = TIMED(f(c, at, h, 1)); if (status <= 1) t = at + h; break; }
            case 5: case 6: { int (*f)(void *, const unsigned int *, size_t, const double *) = sym("fmi2SetReal"); double v = odd_value(); status = TIMED(f(c, &r, 1, &v)); break; }
            case 7: { int (*f)(void *, const unsigned int *, size_t, const int *) = sym("fmi2SetInteger"); int v = (int)(next() % 7) - 3; if (next() % 4 == 0) v = 2000000000; status = TIMED(f(c, &r, 1, &v)); break; }
            case 8: { int (*f)(void *, const unsigned int *, size_t, const int *) = sym("fmi2SetBoolean"); int v = (int)(next() & 1); status = TIMED(f(c, &r, 1, &v)); break; }
            case 9: { int (*f)(void *) = sym((next() & 1) ? "fmi2Terminate" : "fmi2Reset"); status = TIMED(f(c)); t = 0; break; }
            case 10: { void (*f)(void *) = sym("fmi2FreeInstance"); started = now(); calls++; f(c); c = NULL; break; }
            default: break;
            }
        } else {
            switch (op) {
            case 0: case 1: { int (*f)(void *, bool, double, double, bool, double) = sym("fmi3EnterInitializationMode"); status = TIMED(f(c, false, 0, 0.0, (bool)(next() & 1), 10.0)); break; }
            case 2: { int (*f)(void *) = sym("fmi3ExitInitializationMode"); status = TIMED(f(c)); break; }
            case 3: case 4: { int (*f)(void *, double, double, bool, bool *, bool *, bool *, double *) = sym("fmi3DoStep"); bool a, b, e; double last; double h = odd_step(); double at = (next() % 8) ? t : odd_value(); status = TIMED(f(c, at, h, true, &a, &b, &e, &last)); if (status <= 1) t = at + h; break; }
            case 5: case 6: { int (*f)(void *, const unsigned int *, size_t, const double *, size_t) = sym("fmi3SetFloat64"); double v = odd_value(); status = TIMED(f(c, &r, 1, &v, 1)); break; }
            case 7: { int (*f)(void *, const unsigned int *, size_t, const int32_t *, size_t) = sym("fmi3SetInt32"); int32_t v = (int32_t)(next() % 7) - 3; if (next() % 4 == 0) v = 2000000000; status = TIMED(f(c, &r, 1, &v, 1)); break; }
            case 8: { int (*f)(void *, const unsigned int *, size_t, const bool *, size_t) = sym("fmi3SetBoolean"); bool v = (bool)(next() & 1); status = TIMED(f(c, &r, 1, &v, 1)); break; }
            case 9: { int (*f)(void *) = sym((next() & 1) ? "fmi3Terminate" : "fmi3Reset"); status = TIMED(f(c)); t = 0; break; }
            case 10: { void (*f)(void *) = sym("fmi3FreeInstance"); started = now(); calls++; f(c); c = NULL; break; }
            default: break;
            }
        }
        (void)status;
        check_time("a call");
        if (c && nreal) {  /* every Float64 after every call */
            if (version == 2) {
                int (*g)(void *, const unsigned int *, size_t, double *) = sym("fmi2GetReal");
                status = TIMED(g(c, reals, nreal, values));
            } else {
                int (*g)(void *, const unsigned int *, size_t, double *, size_t) = sym("fmi3GetFloat64");
                status = TIMED(g(c, reals, nreal, values, nreal));
            }
            check_time("get");
            if (status <= 1)
                for (int k = 0; k < nreal; k++)
                    if (!isfinite(values[k])) {
                        if (nonfinite++ < 5)
                            fprintf(stderr, "get returned %g for value reference %u with status "
                                    "%d (call %ld)\n", values[k], reals[k], status, calls);
                        break;
                    }
        }
    }
    if (c) {
        void (*f)(void *) = sym(version == 2 ? "fmi2FreeInstance" : "fmi3FreeInstance");
        f(c);
    }
    free(vr); free(type); free(reals); free(values);
    printf("calls %ld slow %ld nonfinite %ld\n", calls, slow, nonfinite);
    return slow || nonfinite ? 1 : 0;
}
