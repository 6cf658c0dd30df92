/*
 * A minimal native (non-Python) FMI 2.0 Co-Simulation host for the tests: it loads an
 * extracted FMU's binary with dlopen(RTLD_LOCAL), as FMI Library based tools do, with no
 * LD_PRELOAD or environment set up for it, and drives it through one scenario:
 *
 *   fmu_host DIR MODEL GUID VR run      instantiate, initialize, 100 steps of 1 ms, free
 *   fmu_host DIR MODEL GUID VR errors   calls in the wrong state and bad arguments
 *   fmu_host DIR MODEL GUID VR state    get / set / serialize / deserialize the FMU state
 *   fmu_host DIR MODEL GUID VR threads  4 threads at once, each its own instance, run as "run"
 *   fmu_host DIR MODEL GUID VR trace    steps with inputs read from standard input, outputs
 *                                       printed after each step (the platforms' comparison)
 *
 * "trace" reads: a line "h N NIN NOUT", a line of NIN input value references, a line of NOUT
 * output value references, then N lines of NIN input values (one line a step, set before the
 * step); it prints "row K v1 .. vNOUT" (%.17g, exact) after step K, "row 0" after
 * initialization, and "trace_failed K STATUS" if a step fails.
 *
 * Arguments after the scenario set parameters before initialization: "S<vr>=text" a String,
 * "I<vr>=number" an Integer, "R<vr>=number" a Real; "%XX" in a String's text is the byte XX (e.g. the controller's fuzzy system file and mode).
 *
 * VR is the value reference of a Real output it reads; "state" also sets the Real with
 * value reference 0 (an input of both FMUs) to 0.5 first, so that the plant moves.
 *
 * It prints one "key value" line per result and the FMU's log messages as "log ..." lines;
 * the test parses them. Exit status 0 when the scenario ran to its end.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

/* the binary's loader: dlopen on POSIX, LoadLibrary on Windows (the win64 build of this host
 * runs the FMUs' win64 DLLs under wine) */
#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *library_symbol(Library lib, const char *name)
{
    return (void *)GetProcAddress(lib, name);
}
static void close_library(Library lib) { FreeLibrary(lib); }
static const char *library_error(void) { return "LoadLibrary failed"; }
#define BINARY_FORMAT "%s/binaries/win64/%s.dll"
#define URI_FORMAT "file:///%s/resources"   /* DIR is C:/... */
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void close_library(Library lib) { dlclose(lib); }
static const char *library_error(void) { return dlerror(); }
#define BINARY_FORMAT "%s/binaries/linux64/%s.so"
#define URI_FORMAT "file://%s/resources"    /* DIR is /... */
#endif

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

#define LOAD(name) name = (name##TYPE *)library_symbol(lib, #name)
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

/* "%XX" in a String setting is the byte XX: the UTF-8 bytes of a non-ASCII path reach the FMU
 * as they are, where a Windows program's command line would pass them through its code page */
static void percent_decode(const char *in, char *out, size_t size)
{
    size_t n = 0;
    for (; *in && n + 1 < size; in++) {
        unsigned v;
        if (in[0] == '%' && in[1] && in[2] && sscanf(in + 1, "%2x", &v) == 1) {
            out[n++] = (char)v;
            in += 2;
        } else {
            out[n++] = *in;
        }
    }
    out[n] = 0;
}

/* the "S<vr>=text" / "I<vr>=number" arguments */
static void assign(fmi2Component c)
{
    for (int i = 0; i < g_nassign; i++) {
        const char *a = g_assign[i], *eq = strchr(a, '=');
        if (!eq) continue;
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(a + 1, NULL, 10);
        if (a[0] == 'S') {
            char text[4096];
            percent_decode(eq + 1, text, sizeof text);
            fmi2String v = text;
            printf("set_string %u %d\n", vr, fmi2SetString(c, &vr, 1, &v));
        } else if (a[0] == 'I') {
            fmi2Integer v = (fmi2Integer)strtol(eq + 1, NULL, 10);
            printf("set_integer %u %d\n", vr, fmi2SetInteger(c, &vr, 1, &v));
        } else if (a[0] == 'R') {
            fmi2Real v = strtod(eq + 1, NULL);
            printf("set_real %u %d\n", vr, fmi2SetReal(c, &vr, 1, &v));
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

/* the threads of the "threads" scenario: Windows' own on Windows (the win64 host links the
 * Universal C Runtime alone, fmus/windows_runtime.py: no pthreads library) */
#ifdef _WIN32
typedef HANDLE Thread;
static DWORD WINAPI thread_main(LPVOID arg)
{
    run_thread(arg);
    return 0;
}
static void start_thread(Thread *t, void *arg) { *t = CreateThread(NULL, 0, thread_main, arg, 0, NULL); }
static void join_thread(Thread t)
{
    WaitForSingleObject(t, INFINITE);
    CloseHandle(t);
}
#else
#include <pthread.h>
typedef pthread_t Thread;
static void start_thread(Thread *t, void *arg) { pthread_create(t, NULL, run_thread, arg); }
static void join_thread(Thread t) { pthread_join(t, NULL); }
#endif

/* the "trace" scenario on an initialized instance (see the top of the file) */
static int trace(fmi2Component c)
{
    double h;
    int n, nin, nout;
    if (scanf("%lf %d %d %d", &h, &n, &nin, &nout) != 4 || n < 0 || nin < 0 || nout <= 0
        || nin > 256 || nout > 256) {
        printf("trace_input_error header\n");
        return 1;
    }
    fmi2ValueReference in[256], out[256];
    double u[256], y[256];
    for (int i = 0; i < nin; i++)
        if (scanf("%u", &in[i]) != 1) { printf("trace_input_error inputs\n"); return 1; }
    for (int i = 0; i < nout; i++)
        if (scanf("%u", &out[i]) != 1) { printf("trace_input_error outputs\n"); return 1; }
    for (int k = 0; k <= n; k++) {
        if (k > 0) {
            for (int i = 0; i < nin; i++)
                if (scanf("%lf", &u[i]) != 1) { printf("trace_input_error row %d\n", k); return 1; }
            fmi2Status s = nin ? fmi2SetReal(c, in, (size_t)nin, u) : fmi2OK;
            if (s <= fmi2Warning) s = fmi2DoStep(c, (k - 1) * h, h, fmi2True);
            if (s > fmi2Warning) { printf("trace_failed %d %d\n", k, (int)s); return 1; }
        }
        if (fmi2GetReal(c, out, (size_t)nout, y) > fmi2Warning) {
            printf("trace_failed %d get\n", k);
            return 1;
        }
        printf("row %d", k);
        for (int i = 0; i < nout; i++) printf(" %.17g", y[i]);
        printf("\n");
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s DIR MODEL GUID VR run|errors|state|threads|trace [S|I|R<vr>=value ..."
                        "]\n", argv[0]);
        return 2;
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, BINARY_FORMAT, argv[1], argv[2]);
    snprintf(uri, sizeof uri, URI_FORMAT, argv[1]);
    Library lib = open_library(path);
    if (!lib) {
        printf("dlopen_error %s\n", library_error());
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
        Thread threads[4];
        double results[4][2];
        for (int i = 0; i < 4; i++) {
            results[i][1] = i;
            start_thread(&threads[i], results[i]);
        }
        for (int i = 0; i < 4; i++) join_thread(threads[i]);
        for (int i = 0; i < 4; i++) printf("thread_value %d %.17g\n", i, results[i][0]);
        close_library(lib);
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
    if (strcmp(scenario, "trace") == 0) {
        int failed = trace(c);
        fmi2FreeInstance(c);
        close_library(lib);
        printf("end\n");
        return failed;
    }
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
    close_library(lib);
    printf("end\n");
    return 0;
}
