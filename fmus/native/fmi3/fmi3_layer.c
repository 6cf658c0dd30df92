/*
 * The FMI 3.0 front end (fmi3_layer.h): every fmi3* function, each a translation onto the
 * FMI 2.0 layer's fmi2* function that owns the rule (compiled with FMI2_FUNCTION_PREFIX into
 * the same binary, hidden): Co-Simulation, and Model Exchange where the model has it (its
 * event and continuous-time modes, states, derivatives and directional derivatives are the
 * layer's). What FMI 3.0 has and these FMUs do not (Scheduled Execution, event mode in
 * Co-Simulation, clocks, the other numeric types, output derivatives) is refused with
 * fmi3Error and one line saying so.
 *
 * The layer's messages reach the host through relay(): FMI 3.0's logger, the FMI 2.0 name of
 * the function called through (fmi2SetReal) at the start of a message read as the FMI 3.0
 * one the host called (fmi3SetFloat64), and what else names FMI 2.0 (functions, arguments,
 * attributes, states) in FMI 3.0's words (FMI3_WORDS). The FMI 3.0 headers are the standard's (include/,
 * with their licence).
 */
#include <ctype.h>
#include <limits.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "fmus/native/fmi2/host_text.h"
#include "fmus/native/fmi3/fmi3_layer.h"
#include "fmus/native/fmi3/include/fmi3Functions.h"

#ifndef FMI2_FUNCTION_PREFIX
#error "an FMI 3.0 binary compiles the FMI 2.0 layer with FMI2_FUNCTION_PREFIX (hidden)"
#endif

typedef char int32_is_fmi2_integer[sizeof(fmi2Integer) == sizeof(fmi3Int32) ? 1 : -1];
typedef char vr_is_fmi2_vr[sizeof(fmi2ValueReference) == sizeof(fmi3ValueReference) ? 1 : -1];

#define FRONT_MAGIC 0x41463346u /* "AF3F" */

typedef struct {
    unsigned magic;
    fmi2Component c;              /* the FMI 2.0 layer's instance */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;   /* may be NULL: nothing is logged */
    const char *fn2, *fn3;        /* the call being translated (relay's renaming) */
} Front;

static fmi3Status status3(fmi2Status s)
{
    switch (s) {
    case fmi2OK: return fmi3OK;
    case fmi2Warning: return fmi3Warning;
    case fmi2Discard: return fmi3Discard;
    case fmi2Fatal: return fmi3Fatal;
    default: return fmi3Error; /* fmi2Error; fmi2Pending cannot happen (no async step) */
    }
}

/* What the FMI 2.0 layer's messages say in FMI 2.0's words, in FMI 3.0's: its functions,
 * arguments, attributes and states (the function called through, at a message's start, is
 * relay's renaming) */
static const char *const FMI3_WORDS[][2] = {
    {"fmi2Instantiate with fmi2ModelExchange", "fmi3InstantiateModelExchange"},
    {"fmi2Instantiate with fmi2CoSimulation", "fmi3InstantiateCoSimulation"},
    {"fmi2GetFMUstate or fmi2DeSerializeFMUstate", "fmi3GetFMUState or fmi3DeserializeFMUState"},
    {"fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize"},
    {"fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState"}, /* a model's own check */
    {"(numberOfContinuousStates)", "(fmi3GetNumberOfContinuousStates)"},
    {"(numberOfEventIndicators 0)", "(no <EventIndicator>)"},
    {": nx is ", ": nContinuousStates is "},
    {": ni is ", ": nEventIndicators is "},
    {": x is NULL", ": continuousStates is NULL"},
    {": x_nominal is NULL", ": nominals is NULL"},
    {": vUnknown_ref is NULL", ": unknowns is NULL"},
    {": vKnown_ref is NULL", ": knowns is NULL"},
    {"dvKnown[", "seed["},
    {"providesDirectionalDerivative is", "providesDirectionalDerivatives is"},
    {"'step complete'", "'step mode'"},
    {"'step failed'", "'step mode after a discarded step'"},
};

/* text with FMI3_WORDS replaced (malloc'ed; NULL: out of memory) */
static char *in_fmi3_words(const char *text)
{
    size_t n = strlen(text) + 1;
    char *out = malloc(n);
    if (out) memcpy(out, text, n);
    for (size_t w = 0; out && w < sizeof FMI3_WORDS / sizeof FMI3_WORDS[0]; w++) {
        const char *from = FMI3_WORDS[w][0], *to = FMI3_WORDS[w][1];
        size_t nf = strlen(from), nt = strlen(to);
        for (char *at = strstr(out, from); at; at = strstr(at, from)) {
            size_t before = (size_t)(at - out), after = strlen(at + nf);
            char *grown = malloc(before + nt + after + 1);
            if (!grown) {
                free(out);
                return NULL;
            }
            memcpy(grown, out, before);
            memcpy(grown + before, to, nt);
            memcpy(grown + before + nt, at + nf, after + 1);
            free(out);
            out = grown;
            at = out + before + nt;
        }
    }
    return out;
}

/* the layer's logger: its message is plain text already (host_text.h: no bare '%') */
static void relay(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                  fmi2String category, fmi2String message, ...)
{
    (void)instanceName;
    Front *f = env;
    if (!f || !f->log || !message) return;
    size_t n2 = f->fn2 ? strlen(f->fn2) : 0;
    int renamed = n2 && strncmp(message, f->fn2, n2) == 0 &&
                  !isalnum((unsigned char)message[n2]);
    size_t size = (renamed ? strlen(f->fn3) : 0) + strlen(message + (renamed ? n2 : 0)) + 1;
    char *text = malloc(size), *words = NULL;
    if (text) {
        snprintf(text, size, "%s%s", renamed ? f->fn3 : "", message + (renamed ? n2 : 0));
        words = in_fmi3_words(text);
    }
    /* out of memory: the layer's own words rather than none */
    f->log(f->env, status3(status), category, words ? words : message);
    free(words);
    free(text);
}

/* a message before (or without) a layer instance: through the same text rules */
static void say(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *fmt, ...)
{
    if (!log) return;
    char text[FMI_MESSAGE_MAX];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    char *safe = host_text(text);
    if (safe) log(env, fmi3Error, "logStatusError", safe);
    free(safe);
}

static Front *front(fmi3Instance instance)
{
    Front *f = instance;
    return f && f->magic == FRONT_MAGIC ? f : NULL;
}

#define INST(f) ((FmiInstance *)(f)->c)
#define ERROR(f, ...) fmi_log(INST(f), fmi2Error, "logStatusError", __VA_ARGS__)

/* Front *f for a call of fn3 translated onto fn2 (NULL: none); a foreign pointer: fmi3Error */
#define ENTER(instance, name2, name3)                                                         \
    Front *f = front(instance);                                                               \
    if (!f) return fmi3Error;                                                                 \
    f->fn2 = (name2);                                                                         \
    f->fn3 = (name3)

/* ------------------------------------------------------------------------------------------ */
/* instances                                                                                  */

const char *fmi3GetVersion(void) { return fmi3Version; }

/* resourcePath (a folder, maybe with its trailing separator) as the file URI the layer
 * reads: every byte but the unreserved ones and '/' percent-encoded, '\' as '/' */
static char *path_to_uri(const char *path)
{
    size_t n = strlen(path);
    char *uri = malloc(8 + 3 * n + 1), *o = uri;
    if (!uri) return NULL;
    o += sprintf(o, "file://");
    if (path[0] != '/' && path[0] != '\\') *o++ = '/'; /* C:/x: file:///C:/x */
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if (isalnum(*p) || strchr("-._~/:", *p)) *o++ = (char)*p;
        else if (*p == '\\') *o++ = '/';
        else o += sprintf(o, "%%%02X", *p);
    }
    *o = 0;
    return uri;
}

/* An instance of either interface: the token and resource path checked here (FMI 3.0's),
 * the rest (the interface this FMU has, the model) by fmi2Instantiate */
static fmi3Instance instantiate(const char *fn, fmi2Type type, fmi3String instanceName,
                                fmi3String instantiationToken, fmi3String resourcePath,
                                fmi3Boolean visible, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage)
{
    if (!instantiationToken || strcmp(instantiationToken, fmi3_model.instantiationToken)) {
        say(instanceEnvironment, logMessage, "%s: instantiationToken %s is not this FMU's %s: "
            "the modelDescription.xml read is not the one this binary was built with", fn,
            instantiationToken ? instantiationToken : "(null)", fmi3_model.instantiationToken);
        return NULL;
    }
    if (!resourcePath || !*resourcePath) {
        say(instanceEnvironment, logMessage, "%s: resourcePath must name the FMU's resources "
            "folder, got %s", fn, resourcePath ? "''" : "NULL");
        return NULL;
    }
    Front *f = calloc(1, sizeof *f);
    char *uri = path_to_uri(resourcePath);
    if (!f || !uri) {
        free(f);
        free(uri);
        say(instanceEnvironment, logMessage, "%s: out of memory", fn);
        return NULL;
    }
    f->magic = FRONT_MAGIC;
    f->env = instanceEnvironment;
    f->log = logMessage;
    f->fn2 = "fmi2Instantiate";
    f->fn3 = fn;
    const fmi2CallbackFunctions callbacks = {relay, calloc, free, NULL, f};
    f->c = fmi2Instantiate(instanceName, type, fmi3_model.fmi2Guid, uri, &callbacks, visible,
                           loggingOn);
    free(uri);
    if (!f->c) {
        free(f);
        return NULL;
    }
    return f;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)earlyReturnAllowed; /* no step returns early here: allowed or not, nothing changes */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    const char *fn = "fmi3InstantiateCoSimulation";
    const char *problem = NULL;
    if (eventModeUsed) problem = "this FMU has no event mode (hasEventMode=\"false\")";
    else if (nRequiredIntermediateVariables)
        problem = "this FMU provides no intermediate update";
    if (problem) {
        say(instanceEnvironment, logMessage, "%s: %s", fn, problem);
        return NULL;
    }
    return instantiate(fn, fmi2CoSimulation, instanceName, instantiationToken, resourcePath,
                       visible, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    return instantiate("fmi3InstantiateModelExchange", fmi2ModelExchange, instanceName,
                       instantiationToken, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    say(instanceEnvironment, logMessage,
        "fmi3InstantiateScheduledExecution: this FMU has no Scheduled Execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Front *f = front(instance);
    if (!f) return;
    fmi2FreeInstance(f->c);
    f->magic = 0;
    free(f);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[])
{
    ENTER(instance, "fmi2SetDebugLogging", "fmi3SetDebugLogging");
    return status3(fmi2SetDebugLogging(f->c, loggingOn ? fmi2True : fmi2False, nCategories,
                                       categories));
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    ENTER(instance, "fmi2SetupExperiment", "fmi3EnterInitializationMode");
    fmi2Status s = fmi2SetupExperiment(f->c, toleranceDefined ? fmi2True : fmi2False,
                                       tolerance, startTime,
                                       stopTimeDefined ? fmi2True : fmi2False, stopTime);
    if (s > fmi2Warning) return status3(s);
    f->fn2 = "fmi2EnterInitializationMode";
    fmi2Status e = fmi2EnterInitializationMode(f->c);
    return status3(e > s ? e : s);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    ENTER(instance, "fmi2ExitInitializationMode", "fmi3ExitInitializationMode");
    return status3(fmi2ExitInitializationMode(f->c));
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    ENTER(instance, "fmi2Terminate", "fmi3Terminate");
    return status3(fmi2Terminate(f->c));
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    ENTER(instance, "fmi2Reset", "fmi3Reset");
    return status3(fmi2Reset(f->c));
}

/* ------------------------------------------------------------------------------------------ */
/* values                                                                                     */

static const char *type_name(Fmi3Type t)
{
    switch (t) {
    case FMI3_TIME: case FMI3_FLOAT64: return "Float64";
    case FMI3_INT32: return "Int32";
    case FMI3_ENUMERATION: return "Enumeration (fmi3Get/SetInt64)";
    case FMI3_STRING: return "String";
    default: return "Boolean";
    }
}

#define STACK_ELEMENTS 256

/* The FMI 2.0 value references of the elements of vr[] (into `stack`, or malloc'ed beyond
 * STACK_ELEMENTS: free *out when it is not `stack`), time's elements left out (*nTime of
 * them): 0 after logging the first value reference that is not of `want` (of the function
 * `fn` of type `what`), or when the elements are not nValues (the argument `count`). */
static int elements(Front *f, const char *fn, const char *what, Fmi3Type want, int setting,
                    const fmi3ValueReference vr[], size_t nvr, const char *count, size_t nValues,
                    fmi2ValueReference stack[], fmi2ValueReference **out, size_t *n,
                    size_t *nTime)
{
    if (nvr && !vr) {
        ERROR(f, "%s: valueReferences is NULL", fn);
        return 0;
    }
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= fmi3_model.nVariables) {
            ERROR(f, "%s: no variable has value reference %u", fn, (unsigned)vr[i]);
            return 0;
        }
        const Fmi3Variable *v = &fmi3_model.variables[vr[i]];
        int ok = v->type == want || (want == FMI3_FLOAT64 && v->type == FMI3_TIME);
        if (!ok) {
            ERROR(f, "%s: value reference %u is %s, of type %s, not %s", fn, (unsigned)vr[i],
                  v->name, type_name(v->type), what);
            return 0;
        }
        if (setting && v->type == FMI3_TIME) {
            ERROR(f, "%s: time (value reference %u) is the independent variable: it may not "
                     "be set", fn, (unsigned)vr[i]);
            return 0;
        }
        total += v->size;
    }
    if (total != nValues) {
        ERROR(f, "%s: %s is %zu, but the %zu value references have %zu values", fn, count,
              nValues, nvr, total);
        return 0;
    }
    fmi2ValueReference *e = total <= STACK_ELEMENTS ? stack : malloc(total * sizeof *e);
    if (!e) {
        ERROR(f, "%s: out of memory", fn);
        return 0;
    }
    size_t k = 0, t = 0;
    for (size_t i = 0; i < nvr; i++) {
        const Fmi3Variable *v = &fmi3_model.variables[vr[i]];
        if (v->type == FMI3_TIME) t++;
        else
            for (unsigned j = 0; j < v->size; j++) e[k++] = v->first + j;
    }
    *out = e;
    *n = k;
    *nTime = t;
    return 1;
}

#define RELEASE(e, stack)                                                                     \
    do {                                                                                      \
        if ((e) != (stack)) free(e);                                                          \
    } while (0)

/* One fmi3Get/Set function of a type these FMUs have: its name, the layer's function it
 * calls through (relay's renaming), the type it reads or writes and whether it sets. */
typedef struct {
    const char *fn3, *fn2, *what;
    Fmi3Type type;
    int setting;
} Access;

enum { GET_FLOAT64, SET_FLOAT64, GET_INT32, SET_INT32, GET_INT64, SET_INT64, GET_STRING,
       SET_STRING };

static const Access ACCESS[] = {
    [GET_FLOAT64] = {"fmi3GetFloat64", "fmi2GetReal", "Float64", FMI3_FLOAT64, 0},
    [SET_FLOAT64] = {"fmi3SetFloat64", "fmi2SetReal", "Float64", FMI3_FLOAT64, 1},
    [GET_INT32] = {"fmi3GetInt32", "fmi2GetInteger", "Int32", FMI3_INT32, 0},
    [SET_INT32] = {"fmi3SetInt32", "fmi2SetInteger", "Int32", FMI3_INT32, 1},
    /* Enumerations are read and written as Int64 (FMI 3.0); the layer holds them as
     * Integers */
    [GET_INT64] = {"fmi3GetInt64", "fmi2GetInteger", "Int64 (an Enumeration)",
                   FMI3_ENUMERATION, 0},
    [SET_INT64] = {"fmi3SetInt64", "fmi2SetInteger", "Int64 (an Enumeration)",
                   FMI3_ENUMERATION, 1},
    [GET_STRING] = {"fmi3GetString", "fmi2GetString", "String", FMI3_STRING, 0},
    [SET_STRING] = {"fmi3SetString", "fmi2SetString", "String", FMI3_STRING, 1},
};

/* A get's or set's checks (values, then elements()): its FMI 2.0 elements into *e */
static int begin(Front *f, const Access *a, const fmi3ValueReference vr[], size_t nvr,
                 const void *values, size_t nValues, fmi2ValueReference stack[],
                 fmi2ValueReference **e, size_t *n, size_t *nTime)
{
    if (!values && nValues) {
        ERROR(f, "%s: values is NULL", a->fn3);
        return 0;
    }
    return elements(f, a->fn3, a->what, a->type, a->setting, vr, nvr, "nValues", nValues,
                    stack, e, n, nTime);
}

#define ACCESS_PROLOGUE(which)                                                                    const Access *a = &ACCESS[which];                                                             ENTER(instance, a->fn2, a->fn3);                                                              fmi2ValueReference stack[STACK_ELEMENTS], *e;                                                 size_t n, nTime;                                                                              if (!begin(f, a, vr, nvr, values, nValues, stack, &e, &n, &nTime)) return fmi3Error

/* The accesses whose values are the layer's as they are: the call through, nothing else */
#define THROUGH(Name, which, Values, layer_call, LayerValues)                                     fmi3Status fmi3##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                            Values values[], size_t nValues)                                        {                                                                                                 ACCESS_PROLOGUE(which);                                                                       fmi2Status s = layer_call(f->c, e, n, (LayerValues)values);                                   RELEASE(e, stack);                                                                            return status3(s);                                                                        }

THROUGH(SetFloat64, SET_FLOAT64, const fmi3Float64, fmi2SetReal, const fmi2Real *)
THROUGH(GetInt32, GET_INT32, fmi3Int32, fmi2GetInteger, fmi2Integer *)
THROUGH(SetInt32, SET_INT32, const fmi3Int32, fmi2SetInteger, const fmi2Integer *)
THROUGH(GetString, GET_STRING, fmi3String, fmi2GetString, fmi2String *)
THROUGH(SetString, SET_STRING, const fmi3String, fmi2SetString, const fmi2String *)

/* time among the Float64s: the layer's values into their places after */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    ACCESS_PROLOGUE(GET_FLOAT64);
    if (!nTime) {
        fmi2Status s = fmi2GetReal(f->c, e, n, values);
        RELEASE(e, stack);
        return status3(s);
    }
    double *got = malloc((n ? n : 1) * sizeof *got);
    fmi2Status s = got ? fmi2GetReal(f->c, e, n, got) : fmi2Error;
    RELEASE(e, stack);
    if (!got) ERROR(f, "fmi3GetFloat64: out of memory");
    if (s <= fmi2Warning) {
        size_t at = 0, k = 0;
        for (size_t i = 0; i < nvr; i++) {
            const Fmi3Variable *v = &fmi3_model.variables[vr[i]];
            if (v->type == FMI3_TIME) values[at++] = fmi_time(INST(f));
            else
                for (unsigned j = 0; j < v->size; j++) values[at++] = got[k++];
        }
    }
    free(got);
    return status3(s);
}

/* an Enumeration's Int64s as the layer's Integers */
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int64 values[], size_t nValues)
{
    ACCESS_PROLOGUE(GET_INT64);
    fmi2Integer *got = malloc((n ? n : 1) * sizeof *got);
    fmi2Status s = got ? fmi2GetInteger(f->c, e, n, got) : fmi2Error;
    if (!got) ERROR(f, "fmi3GetInt64: out of memory");
    if (got && s <= fmi2Warning)
        for (size_t i = 0; i < n; i++) values[i] = got[i];
    free(got);
    RELEASE(e, stack);
    return status3(s);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int64 values[], size_t nValues)
{
    ACCESS_PROLOGUE(SET_INT64);
    fmi2Integer *narrow = malloc((n ? n : 1) * sizeof *narrow);
    fmi2Status s = fmi2Error;
    if (!narrow) ERROR(f, "fmi3SetInt64: out of memory");
    for (size_t i = 0; narrow && i < n; i++) {
        if (values[i] < INT32_MIN || values[i] > INT32_MAX) {
            /* the layer's range check would see a wrapped value: refuse it here */
            size_t k = 0, v = 0;
            while (k + fmi3_model.variables[vr[v]].size <= i)
                k += fmi3_model.variables[vr[v++]].size;
            ERROR(f, "fmi3SetInt64: %s = %lld is not a value of its enumeration",
                  fmi3_model.variables[vr[v]].name, (long long)values[i]);
            free(narrow);
            narrow = NULL;
            break;
        }
        narrow[i] = (fmi2Integer)values[i];
    }
    if (narrow) s = fmi2SetInteger(f->c, e, n, narrow);
    free(narrow);
    RELEASE(e, stack);
    return status3(s);
}

/* The types no variable of these FMUs has: a call naming none is fmi3OK, any value
 * reference is refused with what it is. */
static fmi3Status no_such_type(fmi3Instance instance, const char *fn, const char *what,
                               const fmi3ValueReference vr[], size_t nvr)
{
    ENTER(instance, NULL, fn);
    if (nvr == 0) return fmi3OK;
    if (!vr) {
        ERROR(f, "%s: valueReferences is NULL", fn);
        return fmi3Error;
    }
    if (vr[0] >= fmi3_model.nVariables) {
        ERROR(f, "%s: no variable has value reference %u", fn, (unsigned)vr[0]);
    } else {
        const Fmi3Variable *v = &fmi3_model.variables[vr[0]];
        ERROR(f, "%s: value reference %u is %s, of type %s, not %s", fn, (unsigned)vr[0],
              v->name, type_name(v->type), what);
    }
    return fmi3Error;
}

#define NO_SUCH_TYPE(Name, What, CType)                                                       \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[],           \
                             size_t nvr, CType values[], size_t nValues)                      \
    {                                                                                         \
        (void)values, (void)nValues;                                                          \
        return no_such_type(instance, "fmi3Get" #Name, What, vr, nvr);                        \
    }                                                                                         \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[],           \
                             size_t nvr, const CType values[], size_t nValues)                \
    {                                                                                         \
        (void)values, (void)nValues;                                                          \
        return no_such_type(instance, "fmi3Set" #Name, What, vr, nvr);                        \
    }

NO_SUCH_TYPE(Float32, "Float32", fmi3Float32)
NO_SUCH_TYPE(Int8, "Int8", fmi3Int8)
NO_SUCH_TYPE(UInt8, "UInt8", fmi3UInt8)
NO_SUCH_TYPE(Int16, "Int16", fmi3Int16)
NO_SUCH_TYPE(UInt16, "UInt16", fmi3UInt16)
NO_SUCH_TYPE(UInt32, "UInt32", fmi3UInt32)
NO_SUCH_TYPE(UInt64, "UInt64", fmi3UInt64)
NO_SUCH_TYPE(Boolean, "Boolean", fmi3Boolean)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", "Binary", vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", "Binary", vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)values;
    return no_such_type(instance, "fmi3GetClock", "Clock", vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)values;
    return no_such_type(instance, "fmi3SetClock", "Clock", vr, nvr);
}

/* ------------------------------------------------------------------------------------------ */
/* stepping                                                                                   */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    ENTER(instance, "fmi2DoStep", "fmi3DoStep");
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        ERROR(f, "fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn and "
                 "lastSuccessfulTime must point to the host's variables");
        return fmi3Error;
    }
    fmi2Status s = fmi2DoStep(f->c, currentCommunicationPoint, communicationStepSize,
                              noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    /* a discarded step leaves the FMU at the step's start, where it can only terminate */
    *terminateSimulation = s == fmi2Discard ? fmi3True : fmi3False;
    *lastSuccessfulTime = fmi_time(INST(f));
    return status3(s);
}

/* What these FMUs do not have (hasEventMode="false" in Co-Simulation,
 * maxOutputDerivativeOrder="0", no structural parameters, no clocks). */
static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why)
{
    ENTER(instance, NULL, fn);
    ERROR(f, "%s: %s", fn, why);
    return fmi3Error;
}

#define NO_EVENT_MODE "this FMU has no event mode in Co-Simulation (hasEventMode=\"false\")"

static int model_exchange(Front *f) { return fmi_model_exchange(INST(f)); }

/* Event mode is Model Exchange's here: a Co-Simulation instance has none */
fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    ENTER(instance, "fmi2EnterEventMode", "fmi3EnterEventMode");
    if (!model_exchange(f)) return unsupported(instance, f->fn3, NO_EVENT_MODE);
    return status3(fmi2EnterEventMode(f->c));
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    ENTER(instance, NULL, "fmi3EnterStepMode");
    return unsupported(instance, f->fn3, model_exchange(f)
        ? "this instance was made for Model Exchange (fmi3InstantiateModelExchange): it has "
          "no step mode"
        : NO_EVENT_MODE ": it is in step mode from fmi3ExitInitializationMode on");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives",
                       "no output derivatives (maxOutputDerivativeOrder=\"0\")");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates",
                       "providesEvaluateDiscreteStates is false");
}

/* fmi2NewDiscreteStates' event information in FMI 3.0's out-arguments (the same facts:
 * discreteStatesNeedUpdate is FMI 2.0's newDiscreteStatesNeeded) */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    ENTER(instance, "fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates");
    if (!model_exchange(f)) return unsupported(instance, f->fn3, NO_EVENT_MODE);
    if (!discreteStatesNeedUpdate || !terminateSimulation ||
        !nominalsOfContinuousStatesChanged || !valuesOfContinuousStatesChanged ||
        !nextEventTimeDefined || !nextEventTime) {
        ERROR(f, "fmi3UpdateDiscreteStates: discreteStatesNeedUpdate, terminateSimulation, "
                 "nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged, "
                 "nextEventTimeDefined and nextEventTime must point to the host's variables");
        return fmi3Error;
    }
    fmi2EventInfo e;
    fmi2Status s = fmi2NewDiscreteStates(f->c, &e);
    if (s > fmi2Warning) return status3(s);
    *discreteStatesNeedUpdate = e.newDiscreteStatesNeeded == fmi2True;
    *terminateSimulation = e.terminateSimulation == fmi2True;
    *nominalsOfContinuousStatesChanged = e.nominalsOfContinuousStatesChanged == fmi2True;
    *valuesOfContinuousStatesChanged = e.valuesOfContinuousStatesChanged == fmi2True;
    *nextEventTimeDefined = e.nextEventTimeDefined == fmi2True;
    *nextEventTime = e.nextEventTime;
    return status3(s);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode", "this FMU has no structural "
                       "parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode", "this FMU has no structural "
                       "parameters");
}

/* The ModelStructure's dependencies (the generated table: modelDescription.xml's lists),
 * whole variables (element index 0: all elements, as providesPerElementDependencies is
 * false), all of kind dependent (no dependenciesKind): before fmi3ExitInitializationMode
 * the <InitialUnknown>s', from then on the <Output>s' and <ContinuousStateDerivative>s'. A
 * variable the phase lists as no unknown (an input, a parameter, a state, a known) has
 * none. */
static int dependencies(Front *f, const char *fn, fmi3ValueReference vr,
                        const Fmi3Dependencies **out)
{
    if (vr >= fmi3_model.nVariables) {
        ERROR(f, "%s: no variable has value reference %u", fn, (unsigned)vr);
        return 0;
    }
    int runtime = fmi_initialized(INST(f));
    const Fmi3Dependencies *table = runtime ? fmi3_model.runtime : fmi3_model.initial;
    size_t n = runtime ? fmi3_model.nRuntime : fmi3_model.nInitial;
    *out = NULL;
    for (size_t i = 0; i < n; i++)
        if (table[i].vr == vr) *out = &table[i];
    return 1;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    ENTER(instance, NULL, "fmi3GetNumberOfVariableDependencies");
    const Fmi3Dependencies *d;
    if (!nDependencies) {
        ERROR(f, "%s: nDependencies is NULL", f->fn3);
        return fmi3Error;
    }
    if (!dependencies(f, f->fn3, valueReference, &d)) return fmi3Error;
    *nDependencies = d ? d->nKnowns : 0;
    return fmi3OK;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    ENTER(instance, NULL, "fmi3GetVariableDependencies");
    const Fmi3Dependencies *d;
    if (!dependencies(f, f->fn3, dependent, &d)) return fmi3Error;
    size_t n = d ? d->nKnowns : 0;
    if (nDependencies != n) {
        ERROR(f, "%s: nDependencies is %zu, but %s has %zu (fmi3GetNumberOfVariableDependencies)",
              f->fn3, nDependencies, fmi3_model.variables[dependent].name, n);
        return fmi3Error;
    }
    if (n && (!elementIndicesOfDependent || !independents || !elementIndicesOfIndependents ||
              !dependencyKinds)) {
        ERROR(f, "%s: elementIndicesOfDependent, independents, elementIndicesOfIndependents "
                 "and dependencyKinds must point to the host's arrays", f->fn3);
        return fmi3Error;
    }
    for (size_t i = 0; i < n; i++) {
        elementIndicesOfDependent[i] = 0;
        independents[i] = d->knowns[i];
        elementIndicesOfIndependents[i] = 0;
        dependencyKinds[i] = fmi3Dependent;
    }
    return fmi3OK;
}

#define DERIVATIVE_ARGS                                                                       \
    fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,            \
        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],          \
        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity

/* The FMI 2.0 elements of a derivative's unknowns and knowns (the Float64 variables named;
 * time is neither) into *u / *k (malloc'ed, or NULL: fmi3Error logged); nU / nK of them
 * must be nUnknownElements / nKnownElements (the arguments named so). */
static int derivative_elements(Front *f, const fmi3ValueReference unknowns[],
                               size_t nUnknowns, const char *uCount, size_t nUElements,
                               const fmi3ValueReference knowns[], size_t nKnowns,
                               const char *kCount, size_t nKElements, fmi2ValueReference **u,
                               fmi2ValueReference **k)
{
    fmi2ValueReference su[STACK_ELEMENTS], sk[STACK_ELEMENTS], *eu = NULL, *ek = NULL;
    size_t nu, nk, tu = 0, tk = 0;
    *u = *k = NULL;
    int ok = elements(f, f->fn3, "Float64", FMI3_FLOAT64, 0, unknowns, nUnknowns, uCount,
                      nUElements, su, &eu, &nu, &tu);
    ok = ok && elements(f, f->fn3, "Float64", FMI3_FLOAT64, 0, knowns, nKnowns, kCount,
                        nKElements, sk, &ek, &nk, &tk);
    if (ok && (tu || tk))
        ERROR(f, "%s: time (value reference 0) is the independent variable: no unknown or "
                 "known of a derivative", f->fn3);
    ok = ok && !tu && !tk;
    /* copies the caller owns (the elements' own may be on this stack) */
    if (ok) {
        *u = malloc((nu ? nu : 1) * sizeof **u);
        *k = malloc((nk ? nk : 1) * sizeof **k);
        if (!*u || !*k) {
            ERROR(f, "%s: out of memory", f->fn3);
            ok = 0;
        } else {
            memcpy(*u, eu, nu * sizeof **u);
            memcpy(*k, ek, nk * sizeof **k);
        }
    }
    if (eu) RELEASE(eu, su);
    if (ek) RELEASE(ek, sk);
    if (!ok) {
        free(*u);
        free(*k);
        *u = *k = NULL;
    }
    return ok;
}

/* The FMI 2.0 layer's central differences (its rules: Model Exchange only, states and
 * inputs as knowns), over the arrays' elements */
fmi3Status fmi3GetDirectionalDerivative(DERIVATIVE_ARGS)
{
    ENTER(instance, "fmi2GetDirectionalDerivative", "fmi3GetDirectionalDerivative");
    fmi2ValueReference *u, *k;
    if ((nSeed && !seed) || (nSensitivity && !sensitivity)) {
        ERROR(f, "fmi3GetDirectionalDerivative: seed or sensitivity is NULL");
        return fmi3Error;
    }
    if (!derivative_elements(f, unknowns, nUnknowns, "nSensitivity", nSensitivity, knowns,
                             nKnowns, "nSeed", nSeed, &u, &k))
        return fmi3Error;
    fmi2Status s = fmi2GetDirectionalDerivative(f->c, u, nSensitivity, k, nSeed, seed,
                                                sensitivity);
    free(u);
    free(k);
    return status3(s);
}

/* seed^T J: one directional derivative a known element (the unit direction), each column
 * weighted by the seed */
fmi3Status fmi3GetAdjointDerivative(DERIVATIVE_ARGS)
{
    ENTER(instance, "fmi2GetDirectionalDerivative", "fmi3GetAdjointDerivative");
    fmi2ValueReference *u, *k;
    if ((nSeed && !seed) || (nSensitivity && !sensitivity)) {
        ERROR(f, "fmi3GetAdjointDerivative: seed or sensitivity is NULL");
        return fmi3Error;
    }
    if (!derivative_elements(f, unknowns, nUnknowns, "nSeed", nSeed, knowns, nKnowns,
                             "nSensitivity", nSensitivity, &u, &k))
        return fmi3Error;
    double *column = malloc((nSeed ? nSeed : 1) * sizeof *column);
    const double one = 1.0;
    fmi2Status s = column ? fmi2OK : fmi2Error;
    if (!column) ERROR(f, "fmi3GetAdjointDerivative: out of memory");
    for (size_t j = 0; s <= fmi2Warning && j < nSensitivity; j++) {
        fmi2Status d = fmi2GetDirectionalDerivative(f->c, u, nSeed, &k[j], 1, &one, column);
        if (d > s) s = d;
        double sum = 0.0;
        for (size_t i = 0; i < nSeed; i++) sum += seed[i] * column[i];
        if (d <= fmi2Warning) sensitivity[j] = sum;
    }
    free(column);
    free(u);
    free(k);
    return status3(s);
}

/* clocks: none */
#define NO_CLOCKS "this FMU has no clocks"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[])
{
    (void)vr, (void)nvr, (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[])
{
    (void)vr, (void)nvr, (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[])
{
    (void)vr, (void)nvr, (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference, (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition",
                       "this FMU has no Scheduled Execution");
}

/* Model Exchange: the layer's functions and rules (a Co-Simulation instance refused there) */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    ENTER(instance, "fmi2EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode");
    return status3(fmi2EnterContinuousTimeMode(f->c));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    ENTER(instance, "fmi2CompletedIntegratorStep", "fmi3CompletedIntegratorStep");
    fmi2Boolean event = fmi2False, terminate = fmi2False;
    fmi2Status s = fmi2CompletedIntegratorStep(
        f->c, noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False,
        enterEventMode ? &event : NULL, terminateSimulation ? &terminate : NULL);
    if (s <= fmi2Warning) {
        *enterEventMode = event == fmi2True;
        *terminateSimulation = terminate == fmi2True;
    }
    return status3(s);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    ENTER(instance, "fmi2SetTime", "fmi3SetTime");
    return status3(fmi2SetTime(f->c, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n)
{
    ENTER(instance, "fmi2SetContinuousStates", "fmi3SetContinuousStates");
    return status3(fmi2SetContinuousStates(f->c, x, n));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{
    ENTER(instance, "fmi2GetContinuousStates", "fmi3GetContinuousStates");
    return status3(fmi2GetContinuousStates(f->c, x, n));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t n)
{
    ENTER(instance, "fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives");
    return status3(fmi2GetDerivatives(f->c, dx, n));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{
    ENTER(instance, "fmi2GetNominalsOfContinuousStates", "fmi3GetNominalsOfContinuousStates");
    return status3(fmi2GetNominalsOfContinuousStates(f->c, x, n));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t n)
{
    ENTER(instance, "fmi2GetEventIndicators", "fmi3GetEventIndicators");
    return status3(fmi2GetEventIndicators(f->c, z, n));
}

/* The counts of the model description (no structural parameter changes them), for a Model
 * Exchange instance alone ("Not allowed in Co-Simulation") */
static fmi3Status count(fmi3Instance instance, const char *fn, size_t *out, size_t n)
{
    ENTER(instance, NULL, fn);
    if (!model_exchange(f)) {
        ERROR(f, "%s: this instance was made for Co-Simulation (fmi3InstantiateCoSimulation): "
                 "Model Exchange functions are refused", fn);
        return fmi3Error;
    }
    if (!out) {
        ERROR(f, "%s: the count's pointer is NULL", fn);
        return fmi3Error;
    }
    *out = n;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    /* no state events: no <EventIndicator> */
    return count(instance, "fmi3GetNumberOfEventIndicators", nEventIndicators, 0);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    return count(instance, "fmi3GetNumberOfContinuousStates", nContinuousStates,
                 fmi3_model.nContinuousStates);
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state: the layer's (one checked byte format, the registry of live states)             */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    ENTER(instance, "fmi2GetFMUstate", "fmi3GetFMUState");
    return status3(fmi2GetFMUstate(f->c, (fmi2FMUstate *)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    ENTER(instance, "fmi2SetFMUstate", "fmi3SetFMUState");
    return status3(fmi2SetFMUstate(f->c, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    ENTER(instance, "fmi2FreeFMUstate", "fmi3FreeFMUState");
    return status3(fmi2FreeFMUstate(f->c, (fmi2FMUstate *)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size)
{
    ENTER(instance, "fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize");
    return status3(fmi2SerializedFMUstateSize(f->c, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    ENTER(instance, "fmi2SerializeFMUstate", "fmi3SerializeFMUState");
    return status3(fmi2SerializeFMUstate(f->c, FMUState, (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    ENTER(instance, "fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState");
    return status3(fmi2DeSerializeFMUstate(f->c, (const fmi2Byte *)serializedState, size,
                                           (fmi2FMUstate *)FMUState));
}
