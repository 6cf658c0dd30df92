/*
 * A minimal native FMI 3.0 host for the tests (fmu_host.c's counterpart): it loads an
 * extracted FMU's binary for the platform it was built for (FMI3_PLATFORM, e.g.
 * "aarch64-linux"; dlopen(RTLD_LOCAL), or LoadLibrary on Windows) and runs one scenario:
 *
 *   fmu3_host DIR MODEL TOKEN trace|me [SETTINGS...]
 *
 * "trace" reads from standard input: a line "h N NIN NOUT", a line of NIN inputs and a line
 * of NOUT outputs, each "vr:count" (an FMI 3.0 value reference and its number of Float64
 * values), then N lines of the inputs' values (one line a step, set before the step). It
 * prints "row 0 v1 .. vM" (%.17g, exact) after initialization and "row K ..." after step K,
 * "trace_failed K STATUS" if a step fails.
 *
 * "me" reads and prints the same on the FMU's Model Exchange side: explicit Euler steps of h
 * over its continuous states (inputs set in continuous-time mode before each step), the time
 * events it announces (fmi3UpdateDiscreteStates' nextEventTime) handled in event mode at the
 * end of the step that reaches them (an announced time within h * 1e-9 after a step's end
 * counts as reached).
 *
 * SETTINGS set parameters before initialization: "E<vr>=n" an Enumeration (fmi3SetInt64),
 * "I<vr>=n" an Int32, "R<vr>=x" a Float64, "S<vr>=text" a String. The FMU's log messages are
 * printed as "log ..." lines. Exit status 0 when the scenario ran to its end.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#ifndef FMI3_PLATFORM
#error "build with -DFMI3_PLATFORM=\"<arch>-<os>\" (the binaries/ folder it runs)"
#endif

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(Library lib, const char *name)
{
    return (void *)GetProcAddress(lib, name);
}
static const char *library_error(void) { return "LoadLibrary failed"; }
#define EXTENSION ".dll"
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }
static const char *library_error(void) { return dlerror(); }
#ifdef __APPLE__
#define EXTENSION ".dylib"
#else
#define EXTENSION ".so"
#endif
#endif

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env;
    printf("log %d %s %s\n", (int)status, category ? category : "", message ? message : "");
}

typedef struct {
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetFloat64TYPE *get_float64;
    fmi3SetInt32TYPE *set_int32;
    fmi3SetInt64TYPE *set_int64;
    fmi3SetStringTYPE *set_string;
    fmi3DoStepTYPE *do_step;
    fmi3TerminateTYPE *terminate;
    /* Model Exchange */
    fmi3InstantiateModelExchangeTYPE *instantiate_me;
    fmi3GetNumberOfContinuousStatesTYPE *n_states;
    fmi3UpdateDiscreteStatesTYPE *update_discrete;
    fmi3EnterContinuousTimeModeTYPE *enter_continuous;
    fmi3EnterEventModeTYPE *enter_event;
    fmi3GetContinuousStatesTYPE *get_states;
    fmi3SetContinuousStatesTYPE *set_states;
    fmi3GetContinuousStateDerivativesTYPE *get_derivatives;
    fmi3SetTimeTYPE *set_time;
    fmi3CompletedIntegratorStepTYPE *completed_step;
} Api;

static int load(Library lib, Api *a)
{
#define SYM(field, name)                                                                      \
    if (!(a->field = library_symbol(lib, name))) {                                            \
        printf("missing_symbol %s\n", name);                                                  \
        return 0;                                                                             \
    }
    SYM(instantiate, "fmi3InstantiateCoSimulation") SYM(free_instance, "fmi3FreeInstance")
    SYM(enter_init, "fmi3EnterInitializationMode") SYM(exit_init, "fmi3ExitInitializationMode")
    SYM(set_float64, "fmi3SetFloat64") SYM(get_float64, "fmi3GetFloat64")
    SYM(set_int32, "fmi3SetInt32") SYM(set_int64, "fmi3SetInt64")
    SYM(set_string, "fmi3SetString") SYM(do_step, "fmi3DoStep") SYM(terminate, "fmi3Terminate")
    SYM(instantiate_me, "fmi3InstantiateModelExchange")
    SYM(n_states, "fmi3GetNumberOfContinuousStates")
    SYM(update_discrete, "fmi3UpdateDiscreteStates")
    SYM(enter_continuous, "fmi3EnterContinuousTimeMode") SYM(enter_event, "fmi3EnterEventMode")
    SYM(get_states, "fmi3GetContinuousStates") SYM(set_states, "fmi3SetContinuousStates")
    SYM(get_derivatives, "fmi3GetContinuousStateDerivatives") SYM(set_time, "fmi3SetTime")
    SYM(completed_step, "fmi3CompletedIntegratorStep")
#undef SYM
    return 1;
}

static int apply(const Api *a, fmi3Instance inst, const char *s)
{
    char kind = s[0];
    char *end;
    fmi3ValueReference vr = (fmi3ValueReference)strtoul(s + 1, &end, 10);
    if (*end != '=') return 0;
    const char *text = end + 1;
    fmi3Int64 e = strtoll(text, NULL, 10);
    fmi3Int32 i = (fmi3Int32)strtol(text, NULL, 10);
    fmi3Float64 r = strtod(text, NULL);
    switch (kind) {
    case 'E': return a->set_int64(inst, &vr, 1, &e, 1) == fmi3OK;
    case 'I': return a->set_int32(inst, &vr, 1, &i, 1) == fmi3OK;
    case 'R': return a->set_float64(inst, &vr, 1, &r, 1) == fmi3OK;
    case 'S': return a->set_string(inst, &vr, 1, &text, 1) == fmi3OK;
    default: return 0;
    }
}

/* "vr:count" tokens */
static int read_refs(size_t n, fmi3ValueReference *vr, size_t *count, size_t *total)
{
    *total = 0;
    for (size_t i = 0; i < n; i++) {
        unsigned v, c;
        if (scanf(" %u:%u", &v, &c) != 2) return 0;
        vr[i] = v;
        count[i] = c;
        *total += c;
    }
    return 1;
}

/* Model Exchange: the event iteration at the FMU's time (in event mode), then back to
 * continuous-time mode; the next time event in *next (*defined 0: none), the states read
 * again into x */
static int handle_event(const Api *a, fmi3Instance inst, double *x, size_t nx, int *defined,
                        double *next)
{
    fmi3Boolean need = fmi3True, terminate, nominals, values, has_next;
    fmi3Float64 t_next = 0.0;
    while (need) {
        if (a->update_discrete(inst, &need, &terminate, &nominals, &values, &has_next,
                               &t_next) > fmi3Warning || terminate)
            return 0;
    }
    *defined = has_next == fmi3True;
    *next = t_next;
    return a->enter_continuous(inst) <= fmi3Warning &&
           a->get_states(inst, x, nx) <= fmi3Warning;
}

/* one explicit Euler step of h from t; time events reached are handled */
static int me_step(const Api *a, fmi3Instance inst, double t, double h, double *x, double *dx,
                   size_t nx, int *defined, double *next)
{
    if (a->get_derivatives(inst, dx, nx) > fmi3Warning) return 0;
    for (size_t i = 0; i < nx; i++) x[i] += h * dx[i];
    fmi3Boolean enter, terminate;
    if (a->set_time(inst, t + h) > fmi3Warning || a->set_states(inst, x, nx) > fmi3Warning ||
        a->completed_step(inst, fmi3True, &enter, &terminate) > fmi3Warning || terminate)
        return 0;
    if (enter || (*defined && *next <= t + h + 1e-9 * h))
        return a->enter_event(inst) <= fmi3Warning &&
               handle_event(a, inst, x, nx, defined, next);
    return 1;
}

int main(int argc, char **argv)
{
    int me = argc >= 5 && strcmp(argv[4], "me") == 0;
    if (argc < 5 || (!me && strcmp(argv[4], "trace") != 0)) {
        fprintf(stderr, "usage: %s DIR MODEL TOKEN trace|me [SETTINGS...]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1], *model = argv[2], *token = argv[3];
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/" FMI3_PLATFORM "/%s" EXTENSION, dir, model);
    snprintf(resources, sizeof resources, "%s/resources/", dir);
    Library lib = open_library(path);
    if (!lib) {
        printf("load_failed %s %s\n", path, library_error());
        return 1;
    }
    Api a;
    if (!load(lib, &a)) return 1;
    fmi3Instance inst =
        me ? a.instantiate_me("fmu3_host", token, resources, fmi3False, fmi3False, NULL,
                              log_message)
           : a.instantiate("fmu3_host", token, resources, fmi3False, fmi3False, fmi3False,
                           fmi3False, NULL, 0, NULL, log_message, NULL);
    if (!inst) {
        printf("instantiate_failed\n");
        return 1;
    }
    for (int i = 5; i < argc; i++) {
        if (!apply(&a, inst, argv[i])) {
            printf("setting_failed %s\n", argv[i]);
            return 1;
        }
    }
    double h;
    size_t steps, nin, nout, tin, tout;
    if (scanf("%lf %zu %zu %zu", &h, &steps, &nin, &nout) != 4) return 2;
    fmi3ValueReference *in = calloc(nin + 1, sizeof *in), *out = calloc(nout + 1, sizeof *out);
    size_t *cin = calloc(nin + 1, sizeof *cin), *cout = calloc(nout + 1, sizeof *cout);
    if (!in || !out || !cin || !cout || !read_refs(nin, in, cin, &tin) ||
        !read_refs(nout, out, cout, &tout))
        return 2;
    double *u = calloc(tin + 1, sizeof *u), *y = calloc(tout + 1, sizeof *y);
    if (!u || !y) return 2;
    if (a.enter_init(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0) > fmi3Warning ||
        a.exit_init(inst) > fmi3Warning) {
        printf("initialization_failed\n");
        return 1;
    }
    size_t nx = 0;
    double *x = NULL, *dx = NULL, next = 0.0;
    int defined = 0;
    if (me) {
        if (a.n_states(inst, &nx) > fmi3Warning || !(x = calloc(nx + 1, sizeof *x)) ||
            !(dx = calloc(nx + 1, sizeof *dx)) ||
            !handle_event(&a, inst, x, nx, &defined, &next)) {
            printf("initialization_failed me\n");
            return 1;
        }
    }
    for (size_t k = 0; k <= steps; k++) {
        if (k > 0) {
            for (size_t i = 0; i < tin; i++)
                if (scanf("%lf", &u[i]) != 1) return 2;
            if (tin && a.set_float64(inst, in, nin, u, tin) > fmi3Warning) {
                printf("trace_failed %zu set\n", k);
                return 1;
            }
            double t = (double)(k - 1) * h;
            if (me) {
                if (!me_step(&a, inst, t, h, x, dx, nx, &defined, &next)) {
                    printf("trace_failed %zu me\n", k);
                    return 1;
                }
            } else {
                fmi3Boolean event, terminate, early;
                fmi3Float64 last;
                fmi3Status s = a.do_step(inst, t, h, fmi3True, &event, &terminate, &early,
                                         &last);
                if (s > fmi3Warning) {
                    printf("trace_failed %zu %d\n", k, (int)s);
                    return 1;
                }
            }
        }
        if (a.get_float64(inst, out, nout, y, tout) > fmi3Warning) {
            printf("trace_failed %zu get\n", k);
            return 1;
        }
        printf("row %zu", k);
        for (size_t i = 0; i < tout; i++) printf(" %.17g", y[i]);
        printf("\n");
    }
    a.terminate(inst);
    a.free_instance(inst);
    printf("done\n");
    return 0;
}
