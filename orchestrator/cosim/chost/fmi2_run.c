/*
 * A plain FMI 2.0 co-simulation host (no Python in this program): run one FMU without inputs.
 *
 * dlopen the FMU's shared library, instantiate, set up the experiment, initialise, then print the
 * Real variables VR... at t_0 and after each of STEPS doStep calls of size H, terminate and free.
 * Used by auvcosim.orchestrator.hosts.run_fmu_c (auv-cosim interop) to run the closed loop as one FMU.
 *
 * Usage:   fmi2_run LIB RESOURCE_URI GUID STEPS H VR...
 * Output:  one line per communication point: "row <t> <value of each VR>"   (%.17g: round-trips)
 * Exit:    0 if every call returned fmi2OK (or fmi2Warning), else non-zero with the call on stderr.
 *
 * Build:   gcc -I<fmpy>/c-code fmi2_run.c -ldl   (the FMI 2.0 headers shipped with FMPy)
 * Run a pythonfmu FMU with LD_PRELOAD=<libpython> (its library does not link libpython) and
 * PYTHONHOME / PYTHONPATH of a Python with numpy.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void host_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s|%d|%s] ", instance ? instance : "?", (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define LOAD(name)                                                                   \
    name##TYPE* name = (name##TYPE*)dlsym(lib, #name);                               \
    if (name == NULL) {                                                              \
        fprintf(stderr, "missing symbol %s\n", #name);                               \
        return 3;                                                                    \
    }

#define CHECK(call)                                                                  \
    do {                                                                             \
        fmi2Status st_ = (call);                                                     \
        if (st_ > fmi2Warning) {                                                     \
            fprintf(stderr, "%s returned status %d\n", #call, (int)st_);             \
            return 4;                                                                \
        }                                                                            \
    } while (0)

static void print_row(fmi2Real t, const fmi2Real* values, size_t n)
{
    printf("row %.17g", t);
    for (size_t i = 0; i < n; ++i) printf(" %.17g", values[i]);
    putchar('\n');
}

int main(int argc, char** argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s LIB RESOURCE_URI GUID STEPS H VR...\n", argv[0]);
        return 2;
    }
    const char* lib_path = argv[1];
    const char* resources = argv[2];
    const char* guid = argv[3];
    long steps = strtol(argv[4], NULL, 10);
    fmi2Real h = strtod(argv[5], NULL);
    size_t n = (size_t)(argc - 6);
    fmi2ValueReference* vrs = calloc(n ? n : 1, sizeof *vrs);
    fmi2Real* values = calloc(n ? n : 1, sizeof *values);
    if (vrs == NULL || values == NULL) return 2;
    for (size_t i = 0; i < n; ++i) vrs[i] = (fmi2ValueReference)strtoul(argv[6 + i], NULL, 10);

    void* lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 3;
    }
    LOAD(fmi2Instantiate)
    LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2GetReal)
    LOAD(fmi2DoStep)
    LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance)

    fmi2CallbackFunctions callbacks;
    memset(&callbacks, 0, sizeof callbacks);
    callbacks.logger = host_logger;
    callbacks.allocateMemory = calloc;
    callbacks.freeMemory = free;

    fmi2Component c = fmi2Instantiate("chost", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 5;
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, steps * h));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    if (n) CHECK(fmi2GetReal(c, vrs, n, values));
    print_row(0.0, values, n);
    for (long k = 1; k <= steps; ++k) {
        CHECK(fmi2DoStep(c, (k - 1) * h, h, fmi2True));   /* t_k = k h: no accumulated rounding */
        if (n) CHECK(fmi2GetReal(c, vrs, n, values));
        print_row(k * h, values, n);
    }
    fflush(stdout);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    free(vrs);
    free(values);
    return 0;
}
