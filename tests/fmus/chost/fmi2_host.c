/*
 * Minimal FMI 2.0 co-simulation host used by tests/fmus/test_infrastructure.py.
 *
 * It proves that a pythonfmu FMU loads and runs in a process that is NOT a Python
 * interpreter: dlopen the FMU's shared library, instantiate, set one Real input,
 * run `steps` doStep calls of size `h`, read one Real output, terminate and free;
 * then do the whole cycle a second time in the same process (a fresh instance must
 * start from the start values again), and exit 0 only if every call returned fmi2OK.
 *
 * Usage:
 *   fmi2_host LIB RESOURCE_URI GUID VR_IN VALUE_IN VR_OUT STEPS H
 * prints, one line per cycle:  "cycle <k> <value of VR_OUT after STEPS steps>"  (%.17g)
 *
 * Build: gcc -I<fmpy>/c-code fmi2_host.c -ldl   (headers of the FMI 2.0 standard as shipped with FMPy)
 * Run with LD_PRELOAD=<libpython> (pythonfmu issue #202: the FMU library does not link libpython).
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
        if (st_ != fmi2OK) {                                                         \
            fprintf(stderr, "%s returned status %d\n", #call, (int)st_);             \
            return 4;                                                                \
        }                                                                            \
    } while (0)

int main(int argc, char** argv)
{
    if (argc != 9) {
        fprintf(stderr, "usage: %s LIB RESOURCE_URI GUID VR_IN VALUE_IN VR_OUT STEPS H\n", argv[0]);
        return 2;
    }
    const char* lib_path = argv[1];
    const char* resources = argv[2];
    const char* guid = argv[3];
    fmi2ValueReference vr_in = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    fmi2Real value_in = strtod(argv[5], NULL);
    fmi2ValueReference vr_out = (fmi2ValueReference)strtoul(argv[6], NULL, 10);
    int steps = atoi(argv[7]);
    fmi2Real h = strtod(argv[8], NULL);

    void* lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 3;
    }
    LOAD(fmi2Instantiate)
    LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2SetReal)
    LOAD(fmi2GetReal)
    LOAD(fmi2DoStep)
    LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance)

    fmi2CallbackFunctions callbacks;
    memset(&callbacks, 0, sizeof callbacks);
    callbacks.logger = host_logger;
    callbacks.allocateMemory = calloc;
    callbacks.freeMemory = free;

    for (int cycle = 0; cycle < 2; ++cycle) {
        fmi2Component c = fmi2Instantiate("chost", fmi2CoSimulation, guid, resources, &callbacks,
                                          fmi2False, fmi2False);
        if (c == NULL) {
            fprintf(stderr, "fmi2Instantiate failed in cycle %d\n", cycle);
            return 5;
        }
        CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2SetReal(c, &vr_in, 1, &value_in));
        CHECK(fmi2ExitInitializationMode(c));
        fmi2Real t = 0.0;
        for (int k = 0; k < steps; ++k) {
            CHECK(fmi2DoStep(c, t, h, fmi2True));
            t += h;
        }
        fmi2Real out = 0.0;
        CHECK(fmi2GetReal(c, &vr_out, 1, &out));
        printf("cycle %d %.17g\n", cycle, out);
        fflush(stdout);
        CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
    }
    /* Deliberately no dlclose() and no pythonfmu-specific clean-up: this is a plain FMI host. The exit
       path of pythonfmu 0.7.0 is made safe inside the FMU (fmus/interface.py,
       _reset_pythonfmu_guard_at_exit). */
    return 0;
}
