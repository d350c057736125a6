/* Clean load/unload (fmi2-conformance MI-03, SM-03, STATE-11; issue 18 item 2): a C host that,
 * CYCLES times, dlopen()s the FMU's library, runs a whole life cycle through it and dlclose()s
 * it again, and checks the library really left the process (RTLD_NOLOAD finds it no more).
 * Run under valgrind memcheck by tests_py/test_load_unload.py: anything the FMU allocated and
 * did not free by its last fmi2FreeInstance is then orphaned and reported "definitely lost".
 *
 *   load_cycles <library.so> <guid> <resourceUri> <vr_real_output> <vr_real_input> <cycles>
 *
 * Per cycle: a refused fmi2Instantiate (wrong GUID); instantiate; setup; init; 20 steps of
 * 1 ms with an input set between them; getReal; FMU state get / size / serialize / deserialize
 * / set / free, a truncated and a bit-flipped buffer (refused); one state left for
 * fmi2FreeInstance to free; an illegal call (logged); reset; init again; 5 steps; terminate;
 * free; dlclose. Exit 0 and "OK" only if every call returned what it must. */
#include <dlfcn.h>
#include <malloc.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static int n_errors_logged = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char buf[2048];
    va_list ap;
    (void)env;
    (void)name;
    (void)category;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    if (status >= fmi2Error) n_errors_logged++;
}

#define SYM(name)                                                                        \
    name##TYPE *name = (name##TYPE *)dlsym(h, #name);                                     \
    if (!name) { printf("FAIL missing symbol %s\n", #name); return 2; }

#define CHECK(expr, want)                                                                \
    do {                                                                                 \
        fmi2Status s_ = (expr);                                                          \
        if (s_ != (want)) {                                                              \
            printf("FAIL cycle %d: %s returned %d, expected %d\n", cycle, #expr, s_, want); \
            return 1;                                                                    \
        }                                                                                \
    } while (0)

static int run_cycle(int cycle, const char *lib, const char *guid, const char *res,
                     fmi2ValueReference vr_out, fmi2ValueReference vr_in) {
    void *h = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("FAIL dlopen: %s\n", dlerror()); return 2; }
    SYM(fmi2Instantiate) SYM(fmi2FreeInstance) SYM(fmi2SetupExperiment)
    SYM(fmi2EnterInitializationMode) SYM(fmi2ExitInitializationMode) SYM(fmi2Terminate)
    SYM(fmi2Reset) SYM(fmi2GetReal) SYM(fmi2SetReal) SYM(fmi2DoStep) SYM(fmi2GetFMUstate)
    SYM(fmi2SetFMUstate) SYM(fmi2FreeFMUstate) SYM(fmi2SerializedFMUstateSize)
    SYM(fmi2SerializeFMUstate) SYM(fmi2DeSerializeFMUstate)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    if (fmi2Instantiate("bad", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", res,
                        &cb, fmi2False, fmi2False)) {
        printf("FAIL a wrong GUID was accepted\n");
        return 1;
    }
    fmi2Component c = fmi2Instantiate("cyc", fmi2CoSimulation, guid, res, &cb, fmi2False,
                                      fmi2True);
    if (!c) { printf("FAIL instantiate\n"); return 1; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    CHECK(fmi2EnterInitializationMode(c), fmi2OK);
    CHECK(fmi2ExitInitializationMode(c), fmi2OK);
    double t = 0.0, u = 0.0, y = NAN;
    CHECK(fmi2GetReal(c, &vr_in, 1, &u), fmi2OK);
    for (int k = 0; k < 20; k++) {
        if (k == 10) CHECK(fmi2SetReal(c, &vr_in, 1, &u), fmi2OK);
        CHECK(fmi2DoStep(c, t, 1e-3, fmi2True), fmi2OK);
        t = (k + 1) * 1e-3;
    }
    CHECK(fmi2GetReal(c, &vr_out, 1, &y), fmi2OK);
    if (!isfinite(y)) { printf("FAIL output %g\n", y); return 1; }

    fmi2FMUstate st = NULL, st2 = NULL, kept = NULL;
    size_t n = 0;
    CHECK(fmi2GetFMUstate(c, &st), fmi2OK);
    CHECK(fmi2GetFMUstate(c, &st), fmi2OK); /* overwritten in place */
    CHECK(fmi2SerializedFMUstateSize(c, st, &n), fmi2OK);
    fmi2Byte *buf = malloc(n);
    CHECK(fmi2SerializeFMUstate(c, st, buf, n), fmi2OK);
    CHECK(fmi2DeSerializeFMUstate(c, buf, n, &st2), fmi2OK);
    CHECK(fmi2SetFMUstate(c, st2), fmi2OK);
    CHECK(fmi2DeSerializeFMUstate(c, buf, n / 2, &st2), fmi2Error); /* truncated */
    buf[n / 3] ^= 0x10;
    CHECK(fmi2Reset(c), fmi2OK);
    CHECK(fmi2DeSerializeFMUstate(c, buf, n, &st2), fmi2Error); /* bit flipped */
    free(buf);
    CHECK(fmi2Reset(c), fmi2OK);
    CHECK(fmi2FreeFMUstate(c, &st), fmi2OK);
    CHECK(fmi2FreeFMUstate(c, &st2), fmi2OK);
    CHECK(fmi2GetFMUstate(c, &kept), fmi2OK); /* left for fmi2FreeInstance (SM-03) */

    CHECK(fmi2DoStep(c, 0.0, 1e-3, fmi2True), fmi2Error); /* illegal in Instantiated */
    CHECK(fmi2Reset(c), fmi2OK);
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, 1.0), fmi2OK);
    CHECK(fmi2EnterInitializationMode(c), fmi2OK);
    CHECK(fmi2ExitInitializationMode(c), fmi2OK);
    t = 0.0;
    for (int k = 0; k < 5; k++) {
        CHECK(fmi2DoStep(c, t, 1e-3, fmi2True), fmi2OK);
        t = (k + 1) * 1e-3;
    }
    CHECK(fmi2Terminate(c), fmi2OK);
    fmi2FreeInstance(c);
    if (dlclose(h) != 0) { printf("FAIL dlclose: %s\n", dlerror()); return 1; }
    void *again = dlopen(lib, RTLD_NOW | RTLD_NOLOAD);
    if (again) {
        printf("FAIL cycle %d: the library is still loaded after dlclose\n", cycle);
        dlclose(again);
        return 1;
    }
    return 0;
}

/* anonymous resident memory (heap, anonymous mappings) from /proc/self/statm: resident
 * less the file-backed and shared pages, in kB; -1 if unavailable. (The file-backed part,
 * the library's own pages mapped at each dlopen, varies with the page cache's fault-around
 * when other processes read files; a leak is anonymous memory.) */
static long anon_kb(void) {
    long pages = -1, resident = -1, shared = -1;
    FILE *f = fopen("/proc/self/statm", "r");
    if (!f) return -1;
    if (fscanf(f, "%ld %ld %ld", &pages, &resident, &shared) != 3) resident = -1;
    fclose(f);
    return resident < 0 ? -1 : (resident - shared) * 4;
}

/* bytes malloc has handed out and not had back (arena chunks in use + mmapped chunks):
 * what a leak raises, independent of the heap's fragmentation and high-water mark */
static size_t heap_in_use(void) {
    struct mallinfo2 m = mallinfo2();
    return m.uordblks + m.hblkhd;
}

int main(int argc, char **argv) {
    if (argc != 7) {
        fprintf(stderr, "usage: load_cycles lib.so guid resourceUri vr_out vr_in cycles\n");
        return 64;
    }
    fmi2ValueReference vr_out = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    fmi2ValueReference vr_in = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    int cycles = atoi(argv[6]);
    for (int cycle = 1; cycle <= cycles; cycle++) {
        int rc = run_cycle(cycle, argv[1], argv[2], argv[3], vr_out, vr_in);
        if (rc != 0) return rc;
        printf("cycle %d done, anon %ld kB, heap %zu B\n", cycle, anon_kb(), heap_in_use());
    }
    /* per cycle: the wrong GUID, the truncated and the bit-flipped state, the illegal DoStep */
    if (n_errors_logged != 4 * cycles) {
        printf("FAIL %d error lines logged, expected %d\n", n_errors_logged, 4 * cycles);
        return 1;
    }
    printf("OK\n");
    return 0;
}
