/* ABI-02 cross-check: a C master built against the official FMI 2.0 headers (as shipped by
 * fmpy in fmpy/c-code). It dlopen()s the FMU's shared library, dlsym()s all 34 Co-Simulation
 * functions into the header's own function-pointer types, and runs a short simulation with a
 * real variadic C logger that formats messages with vsnprintf (like fmpy's logger proxy).
 *
 *   abi_check <library.so> <guid> <resourceUri> <vr_of_a_real_output>
 *
 * Prints the sizes/alignments of the header types (checked by test_abi_header.py) and exits 0
 * only if every step returned the expected status. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static int n_errors_logged = 0;
static int n_logged = 0;
static int steps_finished = 0;
static void *const ENV = (void *)0x5EED;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char buf[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap); /* the FMU escapes % so this is safe (LOG-05) */
    va_end(ap);
    n_logged++;
    if (status >= fmi2Error) n_errors_logged++;
    if (env != ENV) { printf("FAIL logger got env %p\n", env); exit(3); }
    printf("log [%s] %d %s: %s\n", name, (int)status, category, buf);
}

static void step_finished(fmi2ComponentEnvironment env, fmi2Status status) {
    (void)status;
    if (env == ENV) steps_finished++;
}

#define LOAD(name)                                                                       \
    name##TYPE *p_##name = (name##TYPE *)dlsym(h, #name);                                 \
    if (!p_##name) { printf("FAIL missing symbol %s\n", #name); return 2; }               \
    n_syms++;

#define CHECK(expr, want)                                                                \
    do {                                                                                 \
        fmi2Status s_ = (expr);                                                          \
        if (s_ != (want)) { printf("FAIL %s returned %d, expected %d\n", #expr, s_, want); \
                            return 1; }                                                  \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage\n"); return 64; }
    printf("sizeof fmi2CallbackFunctions %zu align %zu\n", sizeof(fmi2CallbackFunctions),
           _Alignof(fmi2CallbackFunctions));
    printf("offsetof componentEnvironment %zu\n",
           offsetof(fmi2CallbackFunctions, componentEnvironment));
    printf("sizeof fmi2Real %zu\n", sizeof(fmi2Real));
    printf("sizeof fmi2Integer %zu\n", sizeof(fmi2Integer));
    printf("sizeof fmi2Boolean %zu\n", sizeof(fmi2Boolean));
    printf("sizeof fmi2ValueReference %zu\n", sizeof(fmi2ValueReference));
    printf("sizeof fmi2Status %zu\n", sizeof(fmi2Status));
    printf("sizeof fmi2StatusKind %zu\n", sizeof(fmi2StatusKind));
    printf("sizeof fmi2Type %zu\n", sizeof(fmi2Type));
    printf("sizeof fmi2Component %zu\n", sizeof(fmi2Component));
    printf("sizeof size_t %zu\n", sizeof(size_t));

    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("FAIL dlopen: %s\n", dlerror()); return 2; }
    int n_syms = 0;
    LOAD(fmi2GetTypesPlatform) LOAD(fmi2GetVersion) LOAD(fmi2SetDebugLogging)
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode) LOAD(fmi2Terminate)
    LOAD(fmi2Reset) LOAD(fmi2GetReal) LOAD(fmi2GetInteger) LOAD(fmi2GetBoolean)
    LOAD(fmi2GetString) LOAD(fmi2SetReal) LOAD(fmi2SetInteger) LOAD(fmi2SetBoolean)
    LOAD(fmi2SetString) LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
    LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate)
    LOAD(fmi2GetDirectionalDerivative) LOAD(fmi2SetRealInputDerivatives)
    LOAD(fmi2GetRealOutputDerivatives) LOAD(fmi2DoStep) LOAD(fmi2CancelStep)
    LOAD(fmi2GetStatus) LOAD(fmi2GetRealStatus) LOAD(fmi2GetIntegerStatus)
    LOAD(fmi2GetBooleanStatus) LOAD(fmi2GetStringStatus)
    printf("symbols %d\n", n_syms);

    if (strcmp(p_fmi2GetTypesPlatform(), fmi2TypesPlatform) != 0) {
        printf("FAIL types platform %s\n", p_fmi2GetTypesPlatform()); return 1; }
    if (strcmp(p_fmi2GetVersion(), fmi2Version) != 0) {
        printf("FAIL version %s\n", p_fmi2GetVersion()); return 1; }

    fmi2CallbackFunctions cb = {logger, calloc, free, step_finished, ENV};
    fmi2Component c = p_fmi2Instantiate("abi", fmi2CoSimulation, argv[2], argv[3], &cb,
                                        fmi2False, fmi2False);
    if (!c) { printf("FAIL instantiate\n"); return 1; }
    memset(&cb, 0, sizeof cb); /* INST-05: the FMU must have copied the struct */

    CHECK(p_fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, 1.0), fmi2OK);
    CHECK(p_fmi2EnterInitializationMode(c), fmi2OK);
    CHECK(p_fmi2ExitInitializationMode(c), fmi2OK);
    double t = 0.0;
    for (int k = 0; k < 10; k++) {
        CHECK(p_fmi2DoStep(c, t, 0.01, fmi2True), fmi2OK);
        t += 0.01;
    }
    fmi2ValueReference vr[2] = {0, (fmi2ValueReference)strtoul(argv[4], NULL, 10)};
    fmi2Real val[2] = {NAN, NAN};
    CHECK(p_fmi2GetReal(c, vr, 2, val), fmi2OK);
    printf("time %.17g output %.17g\n", val[0], val[1]);
    if (val[0] != t || !isfinite(val[1])) { printf("FAIL values\n"); return 1; }
    fmi2Real lst = -1;
    CHECK(p_fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &lst), fmi2OK);
    if (lst != t) { printf("FAIL last successful time %.17g\n", lst); return 1; }

    fmi2FMUstate st = NULL;
    size_t n = 0;
    CHECK(p_fmi2GetFMUstate(c, &st), fmi2OK);
    CHECK(p_fmi2SerializedFMUstateSize(c, st, &n), fmi2OK);
    fmi2Byte *buf = malloc(n);
    CHECK(p_fmi2SerializeFMUstate(c, st, buf, n), fmi2OK);
    fmi2FMUstate st2 = NULL;
    CHECK(p_fmi2DeSerializeFMUstate(c, buf, n, &st2), fmi2OK);
    CHECK(p_fmi2SetFMUstate(c, st2), fmi2OK);
    CHECK(p_fmi2FreeFMUstate(c, &st), fmi2OK);
    CHECK(p_fmi2FreeFMUstate(c, &st2), fmi2OK);
    if (st || st2) { printf("FAIL FreeFMUstate did not clear the pointer\n"); return 1; }
    free(buf);

    /* an illegal call is logged through the C logger (vsnprintf must cope with the text) */
    CHECK(p_fmi2DoStep(c, t + 0.5, 0.01, fmi2True), fmi2Error);
    CHECK(p_fmi2Reset(c), fmi2OK);
    CHECK(p_fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    CHECK(p_fmi2EnterInitializationMode(c), fmi2OK);
    CHECK(p_fmi2ExitInitializationMode(c), fmi2OK);
    CHECK(p_fmi2DoStep(c, 0.0, 0.01, fmi2False), fmi2OK);
    CHECK(p_fmi2Terminate(c), fmi2OK);
    p_fmi2FreeInstance(c);
    p_fmi2FreeInstance(NULL);
    printf("steps_finished %d errors_logged %d logged %d\n", steps_finished, n_errors_logged,
           n_logged);
    /* 11 successful steps; whether the rejected DoStep also reports is left open (STEP-10) */
    if (steps_finished < 11 || steps_finished > 12) { printf("FAIL stepFinished count\n"); return 1; }
    if (n_errors_logged != 1) { printf("FAIL expected exactly one error line\n"); return 1; }
    if (dlclose(h) != 0) { printf("FAIL dlclose\n"); return 1; }
    printf("OK\n");
    return 0;
}
