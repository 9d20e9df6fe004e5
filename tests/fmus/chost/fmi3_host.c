/*
 * Minimal FMI 3.0 co-simulation host used by tests/fmus/test_fmi3.py (the FMI 3 twin of fmi2_host.c).
 *
 * It proves that a pythonfmu3 FMU loads and runs in a process that is NOT a Python interpreter:
 * dlopen the FMU's shared library, fmi3InstantiateCoSimulation, set one Float64 input, run `steps`
 * fmi3DoStep calls of size `h`, read one Float64 output, terminate and free; then the whole cycle a
 * second time in the same process (a fresh instance must start from the start values again), and exit
 * 0 only if every call returned fmi3OK.
 *
 * Usage:
 *   fmi3_host LIB RESOURCE_PATH INSTANTIATION_TOKEN VR_IN VALUE_IN VR_OUT STEPS H
 * RESOURCE_PATH is a native path ending in '/' (FMI 3.0 passes a path, not a URI).
 * prints, one line per cycle:  "cycle <k> <value of VR_OUT after STEPS steps>"  (%.17g)
 *
 * Build: gcc -I<fmpy>/c-code fmi3_host.c -ldl   (headers of the FMI 3.0 standard as shipped with FMPy)
 * Run with LD_PRELOAD=<libpython> (the wrapper library does not link libpython, as in pythonfmu 0.7.0).
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

static void host_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env;
    /* FMI 3.0: the message is plain text, not a printf format */
    fprintf(stderr, "[%d|%s] %s\n", (int)status, category ? category : "", message ? message : "");
}

#define LOAD(name)                                                                   \
    name##TYPE* name = (name##TYPE*)dlsym(lib, #name);                               \
    if (name == NULL) {                                                              \
        fprintf(stderr, "missing symbol %s\n", #name);                               \
        return 3;                                                                    \
    }

#define CHECK(call)                                                                  \
    do {                                                                             \
        fmi3Status st_ = (call);                                                     \
        if (st_ != fmi3OK) {                                                         \
            fprintf(stderr, "%s returned status %d\n", #call, (int)st_);             \
            return 4;                                                                \
        }                                                                            \
    } while (0)

int main(int argc, char** argv)
{
    if (argc != 9) {
        fprintf(stderr, "usage: %s LIB RESOURCE_PATH INSTANTIATION_TOKEN VR_IN VALUE_IN VR_OUT STEPS H\n",
                argv[0]);
        return 2;
    }
    const char* lib_path = argv[1];
    const char* resources = argv[2];
    const char* token = argv[3];
    fmi3ValueReference vr_in = (fmi3ValueReference)strtoul(argv[4], NULL, 10);
    fmi3Float64 value_in = strtod(argv[5], NULL);
    fmi3ValueReference vr_out = (fmi3ValueReference)strtoul(argv[6], NULL, 10);
    int steps = atoi(argv[7]);
    fmi3Float64 h = strtod(argv[8], NULL);

    void* lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 3;
    }
    LOAD(fmi3InstantiateCoSimulation)
    LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode)
    LOAD(fmi3SetFloat64)
    LOAD(fmi3GetFloat64)
    LOAD(fmi3DoStep)
    LOAD(fmi3Terminate)
    LOAD(fmi3FreeInstance)

    for (int cycle = 0; cycle < 2; ++cycle) {
        fmi3Instance c = fmi3InstantiateCoSimulation("chost", token, resources, fmi3False, fmi3False,
                                                     fmi3False, fmi3False, NULL, 0, NULL, host_logger, NULL);
        if (c == NULL) {
            fprintf(stderr, "fmi3InstantiateCoSimulation failed in cycle %d\n", cycle);
            return 5;
        }
        CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        CHECK(fmi3SetFloat64(c, &vr_in, 1, &value_in, 1));
        CHECK(fmi3ExitInitializationMode(c));
        fmi3Float64 t = 0.0;
        for (int k = 0; k < steps; ++k) {
            fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
            fmi3Float64 last = t;
            CHECK(fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last));
            t += h;
        }
        fmi3Float64 out = 0.0;
        CHECK(fmi3GetFloat64(c, &vr_out, 1, &out, 1));
        printf("cycle %d %.17g\n", cycle, out);
        fflush(stdout);
        CHECK(fmi3Terminate(c));
        fmi3FreeInstance(c);
    }
    /* Deliberately no dlclose() and no pythonfmu3-specific clean-up: this is a plain FMI host. The exit
       path of the wrapper is made safe inside the FMU (fmus/fmi3.py, fix_exit_of). */
    return 0;
}
