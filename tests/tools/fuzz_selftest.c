/* A deliberately bad FMI 2 library for the fuzzer's self-test (tests/tools/test_fuzz.py):
 * its first fmi2DoStep takes 1.2 s and fmi2GetReal returns NaN with OK. The fuzzer must
 * count both and fail. With -DUSE_AFTER_FREE, fmi2SetReal writes to a freed heap block
 * (an instrumented fuzzer must stop at AddressSanitizer's report). Only the
 * functions the fuzzer calls, with its own prototypes. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <time.h>

static int instance, slept;

void *fmi2Instantiate(void) { return &instance; }
void fmi2FreeInstance(void *c) { (void)c; }
int fmi2SetupExperiment(void) { return 0; }
int fmi2EnterInitializationMode(void) { return 0; }
int fmi2ExitInitializationMode(void) { return 0; }
int fmi2Terminate(void) { return 0; }
int fmi2Reset(void) { return 0; }
#ifdef USE_AFTER_FREE
int fmi2SetReal(void)
{
    volatile double *volatile block = malloc(2 * sizeof(double));
    free((void *)block);
    block[0] = 1.0;     /* volatile both ways: kept, and no warning */
    return 0;
}
#else
int fmi2SetReal(void) { return 0; }
#endif
int fmi2SetInteger(void) { return 0; }
int fmi2SetBoolean(void) { return 0; }

int fmi2DoStep(void)
{
    if (!slept) {
        struct timespec pause = {1, 200000000};
        slept = 1;
        nanosleep(&pause, NULL);
    }
    return 0;
}

int fmi2GetReal(void *c, const unsigned *vr, size_t n, double *values)
{
    (void)c; (void)vr;
    for (size_t k = 0; k < n; k++)
        values[k] = NAN;
    return 0;
}
