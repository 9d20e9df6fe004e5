/*
 * A plain FMI co-simulation host (no Python in this program), one source for FMI 2.0 and FMI 3.0:
 * build it with -DFMI_VERSION=2 (the default) or -DFMI_VERSION=3.
 *
 * dlopen the FMU's shared library, instantiate, initialise, step, read Real (Float64) variables,
 * terminate and free. Two modes:
 *
 *   run LIB RESOURCES TOKEN STEPS H VR...
 *       run one FMU without inputs: print the variables VR... at t_0 and after each of STEPS steps of
 *       size H (t_k = k H, no accumulated rounding), one line per communication point
 *       "row <t> <value of each VR>". A call may return OK or Warning. Used by
 *       auvcosim.orchestrator.cosim.hosts.run_fmu_c (auv-cosim interop: the closed loop as one FMU).
 *   cycles LIB RESOURCES TOKEN VR_IN VALUE_IN VR_OUT STEPS H
 *       set one input during initialisation, STEPS steps of size H, read one output; the whole cycle
 *       twice in the same process (a fresh instance must start from the start values again); print
 *       "cycle <k> <value of VR_OUT>" per cycle. Every call must return OK. Used by the FMU tests to
 *       prove an FMU runs in a process that is not a Python interpreter.
 *
 * RESOURCES is the resources folder as the standard passes it: a file:// URI (FMI 2.0) or a native
 * path ending in '/' (FMI 3.0); TOKEN the guid (2.0) or instantiation token (3.0). Values are printed
 * with %.17g (they round-trip).
 * Exit: 0 on success; 2 usage, 3 loading, 4 a call failed (named on stderr), 5 instantiation failed.
 *
 * Build:   gcc -DFMI_VERSION=2 -I<fmpy>/c-code fmi_host.c -ldl   (the FMI headers shipped with FMPy)
 * Run a pythonfmu FMU with LD_PRELOAD=<libpython> (its library does not link libpython, pythonfmu
 * issue #202) and PYTHONHOME / PYTHONPATH of a Python with numpy. Deliberately no dlclose() and no
 * pythonfmu-specific clean-up: the exit path is made safe inside the FMUs (fmus/fmi2.py, fmus/fmi3.py).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef FMI_VERSION
#define FMI_VERSION 2
#endif

static int strict = 0;   /* cycles mode: only OK passes; run mode: OK or Warning */

#define LOAD(var, name)                                                              \
    var = (name##TYPE*)dlsym(lib, #name);                                            \
    if (var == NULL) {                                                               \
        fprintf(stderr, "missing symbol %s\n", #name);                               \
        return 3;                                                                    \
    }

#define CHECK(call)                                                                  \
    do {                                                                             \
        int st_ = (int)(call);                                                       \
        if (st_ > STATUS_WARNING || (strict && st_ != STATUS_OK)) {                  \
            fprintf(stderr, "%s returned status %d\n", #call, st_);                  \
            return 4;                                                                \
        }                                                                            \
    } while (0)

#if FMI_VERSION == 2
#include "fmi2Functions.h"

typedef fmi2Component Instance;
typedef fmi2Real Real;
typedef fmi2ValueReference ValueReference;
#define STATUS_OK fmi2OK
#define STATUS_WARNING fmi2Warning

static fmi2InstantiateTYPE* fmi2Instantiate_;
static fmi2SetupExperimentTYPE* fmi2SetupExperiment_;
static fmi2EnterInitializationModeTYPE* fmi2EnterInitializationMode_;
static fmi2ExitInitializationModeTYPE* fmi2ExitInitializationMode_;
static fmi2SetRealTYPE* fmi2SetReal_;
static fmi2GetRealTYPE* fmi2GetReal_;
static fmi2DoStepTYPE* fmi2DoStep_;
static fmi2TerminateTYPE* fmi2Terminate_;
static fmi2FreeInstanceTYPE* fmi2FreeInstance_;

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

static fmi2CallbackFunctions callbacks;

static int load(void* lib)
{
    LOAD(fmi2Instantiate_, fmi2Instantiate)
    LOAD(fmi2SetupExperiment_, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode_, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode_, fmi2ExitInitializationMode)
    LOAD(fmi2SetReal_, fmi2SetReal)
    LOAD(fmi2GetReal_, fmi2GetReal)
    LOAD(fmi2DoStep_, fmi2DoStep)
    LOAD(fmi2Terminate_, fmi2Terminate)
    LOAD(fmi2FreeInstance_, fmi2FreeInstance)
    memset(&callbacks, 0, sizeof callbacks);
    callbacks.logger = host_logger;
    callbacks.allocateMemory = calloc;
    callbacks.freeMemory = free;
    return 0;
}

static Instance instantiate(const char* token, const char* resources)
{
    return fmi2Instantiate_("chost", fmi2CoSimulation, token, resources, &callbacks, fmi2False, fmi2False);
}

/* set up the experiment (start 0, the stop time if stop_defined) and enter initialisation mode */
static int enter_initialization(Instance c, int stop_defined, Real stop)
{
    CHECK(fmi2SetupExperiment_(c, fmi2False, 0.0, 0.0, stop_defined ? fmi2True : fmi2False, stop));
    CHECK(fmi2EnterInitializationMode_(c));
    return 0;
}

static int exit_initialization(Instance c) { CHECK(fmi2ExitInitializationMode_(c)); return 0; }
static int set_reals(Instance c, const ValueReference* vr, size_t n, const Real* v) { CHECK(fmi2SetReal_(c, vr, n, v)); return 0; }
static int get_reals(Instance c, const ValueReference* vr, size_t n, Real* v) { CHECK(fmi2GetReal_(c, vr, n, v)); return 0; }
static int do_step(Instance c, Real t, Real h) { CHECK(fmi2DoStep_(c, t, h, fmi2True)); return 0; }
static int terminate(Instance c) { CHECK(fmi2Terminate_(c)); return 0; }
static void free_instance(Instance c) { fmi2FreeInstance_(c); }

#elif FMI_VERSION == 3
#include "fmi3Functions.h"

typedef fmi3Instance Instance;
typedef fmi3Float64 Real;
typedef fmi3ValueReference ValueReference;
#define STATUS_OK fmi3OK
#define STATUS_WARNING fmi3Warning

static fmi3InstantiateCoSimulationTYPE* fmi3InstantiateCoSimulation_;
static fmi3EnterInitializationModeTYPE* fmi3EnterInitializationMode_;
static fmi3ExitInitializationModeTYPE* fmi3ExitInitializationMode_;
static fmi3SetFloat64TYPE* fmi3SetFloat64_;
static fmi3GetFloat64TYPE* fmi3GetFloat64_;
static fmi3DoStepTYPE* fmi3DoStep_;
static fmi3TerminateTYPE* fmi3Terminate_;
static fmi3FreeInstanceTYPE* fmi3FreeInstance_;

static void host_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env;
    /* FMI 3.0: the message is plain text, not a printf format */
    fprintf(stderr, "[%d|%s] %s\n", (int)status, category ? category : "", message ? message : "");
}

static int load(void* lib)
{
    LOAD(fmi3InstantiateCoSimulation_, fmi3InstantiateCoSimulation)
    LOAD(fmi3EnterInitializationMode_, fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode_, fmi3ExitInitializationMode)
    LOAD(fmi3SetFloat64_, fmi3SetFloat64)
    LOAD(fmi3GetFloat64_, fmi3GetFloat64)
    LOAD(fmi3DoStep_, fmi3DoStep)
    LOAD(fmi3Terminate_, fmi3Terminate)
    LOAD(fmi3FreeInstance_, fmi3FreeInstance)
    return 0;
}

static Instance instantiate(const char* token, const char* resources)
{
    return fmi3InstantiateCoSimulation_("chost", token, resources, fmi3False, fmi3False, fmi3False, fmi3False,
                                        NULL, 0, NULL, host_logger, NULL);
}

/* enter initialisation mode (start 0, the stop time if stop_defined) */
static int enter_initialization(Instance c, int stop_defined, Real stop)
{
    CHECK(fmi3EnterInitializationMode_(c, fmi3False, 0.0, 0.0, stop_defined ? fmi3True : fmi3False, stop));
    return 0;
}

static int exit_initialization(Instance c) { CHECK(fmi3ExitInitializationMode_(c)); return 0; }
static int set_reals(Instance c, const ValueReference* vr, size_t n, const Real* v) { CHECK(fmi3SetFloat64_(c, vr, n, v, n)); return 0; }
static int get_reals(Instance c, const ValueReference* vr, size_t n, Real* v) { CHECK(fmi3GetFloat64_(c, vr, n, v, n)); return 0; }

static int do_step(Instance c, Real t, Real h)
{
    fmi3Boolean event = fmi3False, terminate_ = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    CHECK(fmi3DoStep_(c, t, h, fmi3True, &event, &terminate_, &early, &last));
    return 0;
}

static int terminate(Instance c) { CHECK(fmi3Terminate_(c)); return 0; }
static void free_instance(Instance c) { fmi3FreeInstance_(c); }

#else
#error "FMI_VERSION must be 2 or 3"
#endif

/* an error of a step above: return its code */
#define TRY(call)                                                                    \
    do {                                                                             \
        int rc_ = (call);                                                            \
        if (rc_ != 0) return rc_;                                                    \
    } while (0)

static void print_row(Real t, const Real* values, size_t n)
{
    printf("row %.17g", t);
    for (size_t i = 0; i < n; ++i) printf(" %.17g", values[i]);
    putchar('\n');
}

static int run(const char* token, const char* resources, long steps, Real h, const ValueReference* vrs, size_t n)
{
    Real* values = calloc(n ? n : 1, sizeof *values);
    if (values == NULL) return 2;
    Instance c = instantiate(token, resources);
    if (c == NULL) {
        fprintf(stderr, "instantiation failed\n");
        return 5;
    }
    TRY(enter_initialization(c, 1, steps * h));
    TRY(exit_initialization(c));
    if (n) TRY(get_reals(c, vrs, n, values));
    print_row(0.0, values, n);
    for (long k = 1; k <= steps; ++k) {
        TRY(do_step(c, (k - 1) * h, h));   /* t_k = k h: no accumulated rounding */
        if (n) TRY(get_reals(c, vrs, n, values));
        print_row(k * h, values, n);
    }
    fflush(stdout);
    TRY(terminate(c));
    free_instance(c);
    free(values);
    return 0;
}

static int cycles(const char* token, const char* resources, ValueReference vr_in, Real value_in,
                  ValueReference vr_out, int steps, Real h)
{
    for (int cycle = 0; cycle < 2; ++cycle) {
        Instance c = instantiate(token, resources);
        if (c == NULL) {
            fprintf(stderr, "instantiation failed in cycle %d\n", cycle);
            return 5;
        }
        TRY(enter_initialization(c, 0, 0.0));
        TRY(set_reals(c, &vr_in, 1, &value_in));
        TRY(exit_initialization(c));
        Real t = 0.0;
        for (int k = 0; k < steps; ++k) {
            TRY(do_step(c, t, h));
            t += h;
        }
        Real out = 0.0;
        TRY(get_reals(c, &vr_out, 1, &out));
        printf("cycle %d %.17g\n", cycle, out);
        fflush(stdout);
        TRY(terminate(c));
        free_instance(c);
    }
    return 0;
}

int main(int argc, char** argv)
{
    int is_run = argc >= 7 && strcmp(argv[1], "run") == 0;
    int is_cycles = argc == 10 && strcmp(argv[1], "cycles") == 0;
    if (!is_run && !is_cycles) {
        fprintf(stderr, "usage: %s run LIB RESOURCES TOKEN STEPS H VR...\n"
                        "       %s cycles LIB RESOURCES TOKEN VR_IN VALUE_IN VR_OUT STEPS H\n", argv[0], argv[0]);
        return 2;
    }
    void* lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 3;
    }
    TRY(load(lib));
    const char* resources = argv[3];
    const char* token = argv[4];
    if (is_cycles) {
        strict = 1;
        return cycles(token, resources, (ValueReference)strtoul(argv[5], NULL, 10), strtod(argv[6], NULL),
                      (ValueReference)strtoul(argv[7], NULL, 10), atoi(argv[8]), strtod(argv[9], NULL));
    }
    size_t n = (size_t)(argc - 7);
    ValueReference* vrs = calloc(n ? n : 1, sizeof *vrs);
    if (vrs == NULL) return 2;
    for (size_t i = 0; i < n; ++i) vrs[i] = (ValueReference)strtoul(argv[7 + i], NULL, 10);
    int rc = run(token, resources, strtol(argv[5], NULL, 10), strtod(argv[6], NULL), vrs, n);
    free(vrs);
    return rc;
}
