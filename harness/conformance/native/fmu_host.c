/*
 * A minimal native (non-Python) FMI 2.0 Co-Simulation host for the tests: it loads an
 * extracted FMU's binary with dlopen(RTLD_LOCAL), as FMI Library based tools do, with no
 * LD_PRELOAD or environment set up for it, and drives it through one scenario:
 *
 *   fmu_host DIR MODEL GUID VR run      instantiate, initialize, 100 steps of 1 ms, free
 *   fmu_host DIR MODEL GUID VR errors   calls in the wrong state and bad arguments
 *   fmu_host DIR MODEL GUID VR state    get / set / serialize / deserialize the FMU state
 *   fmu_host DIR MODEL GUID VR threads  4 threads at once, each its own instance, run as "run"
 *
 * Arguments after the scenario set parameters before initialization: "S<vr>=text" a String,
 * "I<vr>=number" an Integer (e.g. the controller's fuzzy system file and mode).
 *
 * VR is the value reference of a Real output it reads; "state" also sets the Real with
 * value reference 0 (an input of both FMUs) to 0.5 first, so that the plant moves.
 *
 * It prints one "key value" line per result and the FMU's log messages as "log ..." lines;
 * the test parses them. Exit status 0 when the scenario ran to its end.
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    char buf[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    for (char *p = buf; *p; p++)
        if (*p == '\n') *p = '|';
    printf("log %s %d %s %s\n", name, (int)status, category ? category : "-", buf);
}

#define LOAD(name) name = (name##TYPE *)dlsym(lib, #name)
#define DECLARE(name) static name##TYPE *name;
DECLARE(fmi2Instantiate) DECLARE(fmi2FreeInstance) DECLARE(fmi2SetupExperiment)
DECLARE(fmi2EnterInitializationMode) DECLARE(fmi2ExitInitializationMode) DECLARE(fmi2DoStep)
DECLARE(fmi2GetReal) DECLARE(fmi2SetReal) DECLARE(fmi2SetString) DECLARE(fmi2SetInteger)
DECLARE(fmi2Terminate) DECLARE(fmi2Reset) DECLARE(fmi2GetFMUstate) DECLARE(fmi2SetFMUstate)
DECLARE(fmi2FreeFMUstate) DECLARE(fmi2SerializedFMUstateSize) DECLARE(fmi2SerializeFMUstate)
DECLARE(fmi2DeSerializeFMUstate)

static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
static const char *g_guid, *g_uri;
static char **g_assign;
static int g_nassign;
static fmi2ValueReference g_vr0;

/* the "S<vr>=text" / "I<vr>=number" arguments */
static void assign(fmi2Component c)
{
    for (int i = 0; i < g_nassign; i++) {
        const char *a = g_assign[i], *eq = strchr(a, '=');
        if (!eq) continue;
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(a + 1, NULL, 10);
        if (a[0] == 'S') {
            fmi2String v = eq + 1;
            printf("set_string %u %d\n", vr, fmi2SetString(c, &vr, 1, &v));
        } else if (a[0] == 'I') {
            fmi2Integer v = (fmi2Integer)strtol(eq + 1, NULL, 10);
            printf("set_integer %u %d\n", vr, fmi2SetInteger(c, &vr, 1, &v));
        }
    }
}

/* one instance through "run" (no printing: for the threads) */
static void *run_thread(void *arg)
{
    double *out = arg;
    char name[32];
    snprintf(name, sizeof name, "thread%d", (int)(out[1]));
    fmi2Component c = fmi2Instantiate(name, fmi2CoSimulation, g_guid, g_uri, &cb, fmi2False,
                                      fmi2False);
    out[0] = -1e300;
    if (!c) return NULL;
    int failed = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning
                 || fmi2EnterInitializationMode(c) > fmi2Warning
                 || fmi2ExitInitializationMode(c) > fmi2Warning;
    for (int k = 0; k < 100 && !failed; k++) failed = fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True) > 1;
    if (!failed && fmi2GetReal(c, &g_vr0, 1, &out[0]) > fmi2Warning) out[0] = -1e300;
    fmi2FreeInstance(c);
    return NULL;
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s DIR MODEL GUID VR run|errors|state|threads [S<vr>=text "
                        "I<vr>=number ...]\n", argv[0]);
        return 2;
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        printf("dlopen_error %s\n", dlerror());
        return 3;
    }
    LOAD(fmi2Instantiate);
    LOAD(fmi2FreeInstance);
    LOAD(fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode);
    LOAD(fmi2DoStep);
    LOAD(fmi2GetReal);
    LOAD(fmi2SetReal);
    LOAD(fmi2SetString);
    LOAD(fmi2SetInteger);
    LOAD(fmi2Terminate);
    LOAD(fmi2Reset);
    LOAD(fmi2GetFMUstate);
    LOAD(fmi2SetFMUstate);
    LOAD(fmi2FreeFMUstate);
    LOAD(fmi2SerializedFMUstateSize);
    LOAD(fmi2SerializeFMUstate);
    LOAD(fmi2DeSerializeFMUstate);
    if (!fmi2Instantiate || !fmi2DoStep || !fmi2DeSerializeFMUstate) {
        printf("dlsym_error missing FMI functions\n");
        return 3;
    }
    g_guid = argv[3];
    g_uri = uri;
    g_assign = argv + 6;
    g_nassign = argc - 6;
    g_vr0 = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    const char *scenario = argv[5];
    if (strcmp(scenario, "threads") == 0) { /* first instantiations race each other */
        pthread_t threads[4];
        double results[4][2];
        for (int i = 0; i < 4; i++) {
            results[i][1] = i;
            pthread_create(&threads[i], NULL, run_thread, results[i]);
        }
        for (int i = 0; i < 4; i++) pthread_join(threads[i], NULL);
        for (int i = 0; i < 4; i++) printf("thread_value %d %.17g\n", i, results[i][0]);
        dlclose(lib);
        printf("end\n");
        return 0;
    }
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, argv[3], uri, &cb, fmi2False,
                                      fmi2False);
    printf("instantiate %s\n", c ? "ok" : "null");
    if (!c) return 4;
    assign(c);
    fmi2ValueReference vr0 = g_vr0;
    double value = 0.0;
    if (strcmp(scenario, "errors") == 0) {
        printf("doStep_before_init %d\n", fmi2DoStep(c, 0.0, 1e-3, fmi2True));
        printf("exit_before_enter %d\n", fmi2ExitInitializationMode(c));
        fmi2ValueReference bad = 100000;
        printf("get_unknown_vr %d\n", fmi2GetReal(c, &bad, 1, &value));
    }
    printf("setup %d\n", fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    printf("enter %d\n", fmi2EnterInitializationMode(c));
    printf("exit %d\n", fmi2ExitInitializationMode(c));
    double t = 0.0;
    int failed = 0;
    for (int k = 0; k < 100 && !failed; k++) {
        failed = fmi2DoStep(c, t, 1e-3, fmi2True) > fmi2Warning;
        t = (k + 1) * 1e-3;
    }
    printf("steps %s\n", failed ? "failed" : "ok");
    printf("get %d\n", fmi2GetReal(c, &vr0, 1, &value));
    printf("value %.17g\n", value);

    if (strcmp(scenario, "errors") == 0) {
        printf("negative_step %d\n", fmi2DoStep(c, t, -1e-3, fmi2True));
        printf("zero_step %d\n", fmi2DoStep(c, t, 0.0, fmi2True));
        printf("wrong_time %d\n", fmi2DoStep(c, t + 1.0, 1e-3, fmi2True));
        printf("enter_again %d\n", fmi2EnterInitializationMode(c));
    }
    if (strcmp(scenario, "state") == 0) {
        /* drive the first Real input (the plant's I[1]) so that the state really moves */
        fmi2ValueReference in0 = 0;
        double drive = 0.5;
        printf("set_input %d\n", fmi2SetReal(c, &in0, 1, &drive));
        fmi2FMUstate s = NULL;
        printf("get_state %d\n", fmi2GetFMUstate(c, &s));
        double before[2];
        t = 0.1;
        for (int k = 0; k < 50; k++) {
            fmi2DoStep(c, t, 1e-3, fmi2True);
            t = 0.1 + (k + 1) * 1e-3;
        }
        fmi2GetReal(c, &vr0, 1, &before[0]);
        size_t n = 0;
        printf("state_size %d\n", fmi2SerializedFMUstateSize(c, s, &n));
        fmi2Byte *bytes = malloc(n);
        printf("serialize %d\n", fmi2SerializeFMUstate(c, s, bytes, n));
        fmi2FMUstate s2 = NULL;
        printf("deserialize %d\n", fmi2DeSerializeFMUstate(c, bytes, n, &s2));
        printf("set_state %d\n", fmi2SetFMUstate(c, s2));
        t = 0.1;  /* where the state was taken: 100 steps of 1 ms */
        for (int k = 0; k < 50; k++) {
            fmi2DoStep(c, t, 1e-3, fmi2True);
            t = 0.1 + (k + 1) * 1e-3;
        }
        fmi2GetReal(c, &vr0, 1, &before[1]);
        printf("replay_values %.17g %.17g\n", before[0], before[1]);
        printf("replay_identical %d\n", memcmp(&before[0], &before[1], sizeof(double)) == 0);
        printf("free_state %d\n", fmi2FreeFMUstate(c, &s));
        fmi2FreeFMUstate(c, &s2);
        free(bytes);
        printf("reset %d\n", fmi2Reset(c));
        printf("enter_after_reset %d\n", fmi2EnterInitializationMode(c));
        printf("exit_after_reset %d\n", fmi2ExitInitializationMode(c));
        t = 0.0;
    }
    printf("terminate %d\n", fmi2Terminate(c));
    fmi2FreeInstance(c);
    printf("freed\n");
    dlclose(lib);
    printf("end\n");
    return 0;
}
