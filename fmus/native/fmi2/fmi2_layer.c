/*
 * The project's one FMI 2.0 layer (fmi2_layer.h): the fmi2* functions of Co-Simulation and
 * Model Exchange over the model hooks of the binary (fmi_model_hooks). It owns the FMI state
 * machines (Model Exchange's event and continuous-time modes too) and the call-sequence
 * checks, the directional derivatives (central differences over the model's state hooks),
 * logging with debug categories, the value-reference and set-ability checks from the
 * model's access masks, the declared range of every set (finite, min, max),
 * the lazy refresh of the outputs, the doStep time checks, the status functions, the fmuGUID
 * check, FMU state get/set/free/serialize (one checked format for every model; the registry
 * of live states, freed with their instance), fmi2Reset, the reading of files named by a
 * parameter, and the messages' rules (host_text.h). It knows no model and no Python.
 *
 * Everything is per instance (FmiInstance); the registry of live FMU states is the only
 * process-wide data (under a mutex).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#ifdef _WIN32
#include <io.h>
#define WIN32_LEAN_AND_MEAN  /* MultiByteToWideChar alone, not DDE's ST_* names */
#include <windows.h>
#else
#include <unistd.h>
#endif

#include "fmi2_layer.h"
#include "file_uri.h"
#include "host_text.h"

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
    ST_EVENT = 1 << 6,     /* Model Exchange: event mode */
    ST_CONT = 1 << 7       /* Model Exchange: continuous-time mode */
} State;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR \
                | ST_EVENT | ST_CONT)
#define ST_GET (ST_INIT | ST_STEP | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR | ST_EVENT | ST_CONT)
#define ST_SET (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT)
/* the states of each interface (an FMU state of one is refused by an instance of the other) */
#define ST_CS_ONLY (ST_STEP | ST_STEP_FAILED)
#define ST_ME_ONLY (ST_EVENT | ST_CONT)

struct FmiInstance {
    char *instanceName;
    char *guid;            /* the FMU's GUID: whose FMU states this instance accepts */
    char *resources;       /* the decoded fmuResourceLocation (fmi_resources) */
    fmi2CallbackFunctions cb;
    int loggingOn;
    int me;                /* instantiated for Model Exchange */
    State state;
    double time;
    int dirty;             /* outputs in the buffers are stale */
    int dirtyInputs;       /* only inputs changed since the last refresh (step mode): outputs
                              marked FMI_NO_FEEDTHROUGH are still current */
    size_t nCategories;
    char **categories;     /* enabled debug categories; none = all */
    void *model;           /* what the instantiate hook returned */
    FmiModelInfo info;
    unsigned long errors;  /* error messages logged: a model that said why is not repeated */
};

#define HOOKS fmi_model_hooks

/* ------------------------------------------------------------------------------------------ */
/* logging                                                                                    */

static const char *status_category(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "logEvents";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static int category_enabled(const FmiInstance *c, const char *category)
{
    if (!c->loggingOn) return 0;
    if (c->nCategories == 0) return 1;
    for (size_t i = 0; i < c->nCategories; i++) {
        if (strcmp(c->categories[i], "logAll") == 0) return 1;
        if (strcmp(c->categories[i], category) == 0) return 1;
    }
    return 0;
}

/* Errors and warnings always reach the host; informational messages only when enabled. */
void fmi_log(FmiInstance *c, fmi2Status status, const char *category, const char *fmt,
             ...)
{
    if (!c || !c->cb.logger) return;
    if (status >= fmi2Error) c->errors++;
    if (!category) category = status_category(status);
    if (status == fmi2OK && !category_enabled(c, category)) return;
    char stack[2048], *text = stack, *heap = NULL;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(stack, sizeof stack, fmt, ap);
    va_end(ap);
    if (n < 0) return;
    if ((size_t)n >= sizeof stack && (heap = malloc((size_t)n + 1))) { /* a long traceback */
        va_start(ap, fmt);
        vsnprintf(heap, (size_t)n + 1, fmt, ap);
        va_end(ap);
        text = heap;
    }
    char *safe = host_text(text);
    free(heap);
    if (!safe) return;
    c->cb.logger(c->cb.componentEnvironment, c->instanceName, status, category, safe);
    free(safe);
}

#define LOG_ERROR(c, ...) fmi_log((c), fmi2Error, "logStatusError", __VA_ARGS__)

double fmi_time(const FmiInstance *c) { return c->time; }
const char *fmi_instance_name(const FmiInstance *c) { return c->instanceName; }
const char *fmi_resources(const FmiInstance *c) { return c->resources; }

void fmi_write_starts(const FmiModelInfo *info)
{
    if (info->realStarts) memcpy(info->reals, info->realStarts, info->nReals * sizeof(double));
    if (info->intStarts)
        memcpy(info->ints, info->intStarts, info->nInts * sizeof(fmi2Integer));
}
const char *fmi_guid(const FmiInstance *c) { return c->guid; }
int fmi_in_initialization(const FmiInstance *c) { return c->state == ST_INIT; }
int fmi_initialized(const FmiInstance *c) { return !(c->state & (ST_INSTANTIATED | ST_INIT)); }
int fmi_model_exchange(const FmiInstance *c) { return c->me; }

/* ------------------------------------------------------------------------------------------ */
/* helpers                                                                                    */

static const char *state_name(State s)
{
    switch (s) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initialization mode";
    case ST_STEP: return "step complete";
    case ST_STEP_FAILED: return "step failed";
    case ST_TERMINATED: return "terminated";
    case ST_ERROR: return "error";
    case ST_EVENT: return "event mode";
    case ST_CONT: return "continuous-time mode";
    }
    return "unknown";
}

static int allowed(FmiInstance *c, const char *fn, int states)
{
    if (c->state & states) return 1;
    LOG_ERROR(c, "%s is not allowed in state '%s'", fn, state_name(c->state));
    return 0;
}

static fmi2Status fail(FmiInstance *c, fmi2Status s)
{
    if (s >= fmi2Error) c->state = ST_ERROR;
    return s;
}

/* The variables of one type, as the model described them. */
typedef struct {
    const char *kind;                  /* "Real", "Integer", "String", "Boolean" */
    size_t count;
    const unsigned char *access;
    const char *const *names;
} Kind;

static Kind kind_of(const FmiInstance *c, char type)
{
    const FmiModelInfo *i = &c->info;
    switch (type) {
    case 'r': return (Kind){"Real", i->nReals, i->realAccess, i->realNames};
    case 'i': return (Kind){"Integer", i->nInts, i->intAccess, i->intNames};
    case 's': return (Kind){"String", i->nStrings, i->stringAccess, i->stringNames};
    default: return (Kind){"Boolean", i->nBooleans, i->booleanAccess, i->booleanNames};
    }
}

static const char *var_name(const Kind *k, fmi2ValueReference vr, char *buf, size_t n)
{
    if (k->names && vr < k->count && k->names[vr]) return k->names[vr];
    snprintf(buf, n, "the %s with value reference %u", k->kind, vr);
    return buf;
}

static int set_bit_for_state(State s)
{
    switch (s) {
    case ST_INSTANTIATED: return FMI_SET_INSTANTIATED;
    case ST_INIT: return FMI_SET_INIT;
    case ST_STEP: return FMI_SET_STEP;
    case ST_EVENT: return FMI_SET_STEP;
    /* between events only the inputs may change (a tunable parameter waits for an event) */
    case ST_CONT: return FMI_IS_INPUT;
    default: return 0;
    }
}

static int check_get(FmiInstance *c, const char *fn, const Kind *k,
                     const fmi2ValueReference vr[], size_t nvr)
{
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= k->count) {
            LOG_ERROR(c, "%s: no %s variable has value reference %u", fn, k->kind, vr[i]);
            return 0;
        }
    }
    return 1;
}

/* Check that every value reference exists and may be set now; log the first that does not. */
static int check_set(FmiInstance *c, const char *fn, const Kind *k,
                     const fmi2ValueReference vr[], size_t nvr)
{
    int bit = set_bit_for_state(c->state);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= k->count) {
            LOG_ERROR(c, "%s: no %s variable has value reference %u", fn, k->kind, vr[i]);
            return 0;
        }
        if (!(k->access[vr[i]] & bit) ||
            (bit == FMI_IS_INPUT && !(k->access[vr[i]] & FMI_SET_STEP))) {
            char buf[64];
            LOG_ERROR(c, "%s: %s may not be set in state '%s'", fn,
                      var_name(k, vr[i], buf, sizeof buf), state_name(c->state));
            return 0;
        }
    }
    return 1;
}

static fmi2Status refresh(FmiInstance *c)
{
    if (!c->dirty && !c->dirtyInputs) return fmi2OK;
    fmi2Status s = HOOKS.refresh(c->model);
    if (s <= fmi2Warning) c->dirty = c->dirtyInputs = 0;
    return s;
}

/* refresh unless only inputs changed and none of these Reals depends on them */
static fmi2Status refresh_for(FmiInstance *c, const fmi2ValueReference vr[], size_t nvr)
{
    if (!c->dirty) {
        if (!c->dirtyInputs) return fmi2OK;
        const unsigned char *access = c->info.realAccess;
        size_t i = 0;
        while (i < nvr && (access[vr[i]] & FMI_NO_FEEDTHROUGH)) i++;
        if (i == nvr) return fmi2OK;
    }
    return refresh(c);
}

#define INST(c) ((FmiInstance *)(c))
#define CHECK_COMP(c)                                                                         \
    do {                                                                                      \
        if (!(c)) return fmi2Error;                                                           \
    } while (0)
#define CHECK_ARRAY(c, fn, arr, n)                                                            \
    do {                                                                                      \
        if ((n) > 0 && !(arr)) {                                                              \
            LOG_ERROR(INST(c), "%s: %s is NULL", fn, #arr);                                   \
            return fmi2Error;                                                                 \
        }                                                                                     \
    } while (0)

/* ------------------------------------------------------------------------------------------ */
/* instances                                                                                  */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static void free_categories(FmiInstance *c)
{
    for (size_t i = 0; i < c->nCategories; i++) free(c->categories[i]);
    free(c->categories);
    c->categories = NULL;
    c->nCategories = 0;
}

static void free_states_of(const FmiInstance *c);

static void free_instance(FmiInstance *c)
{
    if (!c) return;
    free_states_of(c); /* before the model: a state hook may need it alive (Python) */
    if (c->model) HOOKS.free_model(c->model);
    free_categories(c);
    free(c->instanceName);
    free(c->guid);
    free(c->resources);
    free(c);
}

/* The first hook the model must provide and lacks, or NULL. */
static const char *missing_hook(void)
{
    const FmiModelHooks *h = &HOOKS;
#define REQUIRE(name)                                                                         \
    if (!h->name) return #name;
    REQUIRE(instantiate) REQUIRE(free_model) REQUIRE(enter_initialization)
    REQUIRE(exit_initialization) REQUIRE(refresh) REQUIRE(do_step) REQUIRE(reset)
#undef REQUIRE
    return NULL;
}

/* A Model Exchange model without what the layer needs of its states. */
static int me_incomplete(const FmiModelInfo *i)
{
    if (!HOOKS.get_derivatives) return 0;
    return !i->nStates || !i->stateRefs || !i->derivativeRefs || !HOOKS.get_states ||
           !HOOKS.set_states;
}

/* What the model's description lacks for its variables, or NULL. */
static const char *incomplete_info(const FmiModelInfo *i)
{
    if (i->nReals && (!i->reals || !i->realAccess)) return "Real buffer or access masks";
    if (i->nInts && (!i->ints || !i->intAccess)) return "Integer buffer or access masks";
    if (i->nStrings && (!i->stringAccess || !HOOKS.get_strings || !HOOKS.set_strings))
        return "String access masks or hooks";
    if (i->nBooleans && (!i->booleanAccess || !HOOKS.get_booleans || !HOOKS.set_booleans))
        return "Boolean access masks or hooks";
    const FmiModelHooks *h = &HOOKS;
    if (me_incomplete(i)) return "continuous states (their count, value references and "
                                   "the get_states / set_states hooks)";
    if (i->state ? !i->stateSize
                 : !h->save_state || !h->restore_state || !h->free_state || !h->serialize ||
                   !h->deserialize)
        return "FMU state (a state struct and its size, or the five state hooks)";
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)visible; /* no model has a user interface */
    /* FMI 2.0 requires a logger; without one no error could be reported */
    if (!functions || !functions->logger) return NULL;
    FmiInstance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->cb = *functions;
    c->instanceName = host_text(instanceName); /* it is only ever part of messages */
    c->guid = strdup(fmuGUID ? fmuGUID : "");
    c->loggingOn = loggingOn == fmi2True;
    c->me = fmuType == fmi2ModelExchange;
    c->state = ST_INSTANTIATED;
    c->dirty = 1;
    if (!c->instanceName || !c->guid) {
        free_instance(c);
        return NULL;
    }
    const char *problem = NULL, *hook = missing_hook();
    if (!*c->instanceName) problem = "instanceName must not be empty";
    else if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange)
        problem = "fmuType must be fmi2ModelExchange or fmi2CoSimulation";
    else if (c->me && !HOOKS.get_derivatives)
        problem = "this FMU supports Co-Simulation only (its modelDescription.xml has no "
                  "<ModelExchange>)";
    else if (!*c->guid) problem = "fmuGUID is empty; pass the guid of modelDescription.xml";
    if (problem || hook) {
        if (problem) LOG_ERROR(c, "fmi2Instantiate: %s", problem);
        else LOG_ERROR(c, "fmi2Instantiate: the model linked into this FMU has no %s hook", hook);
        free_instance(c);
        return NULL;
    }
    /* an FMU unpacked over another build's folder, or a host that read another description */
    if (HOOKS.guid && strcmp(c->guid, HOOKS.guid) != 0) {
        LOG_ERROR(c, "fmi2Instantiate: fmuGUID %s is not this FMU's GUID %s: the "
                     "modelDescription.xml read is not the one this binary was built with",
                  c->guid, HOOKS.guid);
        free_instance(c);
        return NULL;
    }
    char *resources = c->resources = file_uri_to_path(fmuResourceLocation);
    if (!resources) {
        LOG_ERROR(c, "fmi2Instantiate: fmuResourceLocation must be a file URI of this machine "
                     "(file:///...), got '%s'", fmuResourceLocation ? fmuResourceLocation
                                                                    : "(null)");
        free_instance(c);
        return NULL;
    }
    unsigned long said = c->errors;
    c->model = HOOKS.instantiate(c, resources, &c->info);
    const char *incomplete = c->model ? incomplete_info(&c->info) : NULL;
    if (!c->model && c->errors == said) {
        LOG_ERROR(c, "fmi2Instantiate: the model could not be instantiated (resources: %s)",
                  resources);
    } else if (incomplete) {
        LOG_ERROR(c, "fmi2Instantiate: the model gave no %s", incomplete);
    }
    if (!c->model || incomplete) {
        free_instance(c);
        return NULL;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c) free_instance(INST(c));
}

static int known_category(const FmiInstance *c, const char *name)
{
    for (const char *const *k = c->info.logCategories; k && *k; k++)
        if (strcmp(*k, name) == 0) return 1;
    return 0;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    CHECK_ARRAY(c, "fmi2SetDebugLogging", categories, nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        if (categories[i] && known_category(m, categories[i])) continue;
        char known[1024] = "";
        size_t used = 0;
        for (const char *const *k = m->info.logCategories; k && *k && used < sizeof known;
             k++)
            used += (size_t)snprintf(known + used, sizeof known - used, "%s%s",
                                     used ? ", " : "", *k);
        LOG_ERROR(m, "fmi2SetDebugLogging: unknown log category '%s'; this FMU has %s",
                  categories[i] ? categories[i] : "(null)", *known ? known : "none");
        return fmi2Error;
    }
    char **copy = nCategories ? calloc(nCategories, sizeof(char *)) : NULL;
    if (nCategories && !copy) return fmi2Error;
    for (size_t i = 0; i < nCategories; i++) {
        if (!(copy[i] = strdup(categories[i]))) {
            while (i--) free(copy[i]);
            free(copy);
            return fmi2Error;
        }
    }
    free_categories(m);
    m->categories = copy;
    m->nCategories = nCategories;
    m->loggingOn = loggingOn == fmi2True;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime)) ||
        (toleranceDefined && !(tolerance > 0))) {
        LOG_ERROR(m, "fmi2SetupExperiment: invalid arguments (start %g, stop %g, tolerance %g)",
                  startTime, stopTimeDefined ? stopTime : NAN,
                  toleranceDefined ? tolerance : NAN);
        return fmi2Error;
    }
    fmi2Status s = !HOOKS.setup_experiment ? fmi2OK
                   : HOOKS.setup_experiment(m->model, startTime, stopTimeDefined == fmi2True,
                                            stopTime, toleranceDefined == fmi2True, tolerance);
    if (s <= fmi2Warning) m->time = startTime;
    return s;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    fmi2Status s = HOOKS.enter_initialization(m->model);
    m->dirty = 1;
    if (s <= fmi2Warning) m->state = ST_INIT;
    return fail(m, s);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    fmi2Status s = HOOKS.exit_initialization(m->model);
    m->dirty = 1;
    if (s <= fmi2Warning) m->state = m->me ? ST_EVENT : ST_STEP;
    return fail(m, s);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2Terminate", ST_STEP | ST_STEP_FAILED | ST_EVENT | ST_CONT))
        return fmi2Error;
    fmi2Status s = HOOKS.terminate ? HOOKS.terminate(m->model) : fmi2OK;
    if (s <= fmi2Warning) m->state = ST_TERMINATED;
    return fail(m, s);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    fmi_write_starts(&m->info);
    fmi2Status s = HOOKS.reset(m->model);
    m->dirty = 1;
    m->dirtyInputs = 0;
    m->time = 0.0;
    if (s <= fmi2Warning) m->state = ST_INSTANTIATED;
    return fail(m, s);
}

/* ------------------------------------------------------------------------------------------ */
/* values                                                                                     */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2GetReal", ST_GET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetReal", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetReal", value, nvr);
    Kind k = kind_of(m, 'r');
    if (!check_get(m, "fmi2GetReal", &k, vr, nvr)) return fmi2Error;
    fmi2Status s = fmi2OK;
    if (m->state != ST_ERROR) {
        s = refresh_for(m, vr, nvr);
        if (s > fmi2Warning) return fail(m, s);
    }
    const double *r = m->info.reals;
    for (size_t i = 0; i < nvr; i++) value[i] = r[vr[i]];
    return s;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2GetInteger", ST_GET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetInteger", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetInteger", value, nvr);
    Kind k = kind_of(m, 'i');
    if (!check_get(m, "fmi2GetInteger", &k, vr, nvr)) return fmi2Error;
    fmi2Status s = fmi2OK;
    if (m->state != ST_ERROR) {
        s = refresh(m);
        if (s > fmi2Warning) return fail(m, s);
    }
    const fmi2Integer *r = m->info.ints;
    for (size_t i = 0; i < nvr; i++) value[i] = r[vr[i]];
    return s;
}

/* The first value outside its variable's declared range (FMI_FINITE, min, max), logged as
 * "fn: name = value is not finite" / "... is below its minimum m" / "... above its maximum
 * m"; 1 when every value is in range. Reals (`reals`) or Integers (`ints`). */
static int in_range(FmiInstance *c, const char *fn, const Kind *k,
                    const fmi2ValueReference vr[], size_t nvr, const fmi2Real reals[],
                    const fmi2Integer ints[])
{
    const FmiModelInfo *in = &c->info;
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        const char *why = NULL;
        char value[40], bound[40] = "";
        if (reals) {
            double v = reals[i];
            double lo = in->realMin ? in->realMin[r] : -INFINITY;
            double hi = in->realMax ? in->realMax[r] : INFINITY;
            if ((k->access[r] & FMI_FINITE) && !isfinite(v)) {
                why = "is not finite";
            } else if (isnan(v) && (lo > -INFINITY || hi < INFINITY)) {
                why = "is not a number";
            } else if (v < lo || v > hi) {
                why = v < lo ? "is below its minimum " : "is above its maximum ";
                fmi_repr_double(v < lo ? lo : hi, bound, sizeof bound);
            }
            if (why) fmi_repr_double(v, value, sizeof value);
        } else {
            fmi2Integer v = ints[i];
            fmi2Integer lo = in->intMin ? in->intMin[r] : INT_MIN;
            fmi2Integer hi = in->intMax ? in->intMax[r] : INT_MAX;
            if (v < lo || v > hi) {
                why = v < lo ? "is below its minimum " : "is above its maximum ";
                snprintf(bound, sizeof bound, "%d", v < lo ? lo : hi);
                snprintf(value, sizeof value, "%d", v);
            }
        }
        if (why) {
            char buf[64];
            LOG_ERROR(c, "%s: %s = %s %s%s", fn, var_name(k, r, buf, sizeof buf), value, why,
                      bound);
            return 0;
        }
    }
    return 1;
}

/* A refused value (out of range, not settable now) leaves every value and the instance's
 * state as they were: the set is all or nothing, and the host may go on (fmi2_layer.h). */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2SetReal", ST_SET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SetReal", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetReal", value, nvr);
    Kind k = kind_of(m, 'r');
    if (!check_set(m, "fmi2SetReal", &k, vr, nvr)) return fmi2Error;
    if (!in_range(m, "fmi2SetReal", &k, vr, nvr, value, NULL)) return fmi2Error;
    double *r = m->info.reals;
    const unsigned char *access = m->info.realAccess;
    for (size_t i = 0; i < nvr; i++) {
        if (r[vr[i]] != value[i] || isnan(value[i])) {
            r[vr[i]] = value[i];
            /* in step mode an input stales the feedthrough outputs alone; anything else
             * (and anything in initialization) stales everything */
            if (m->state == ST_STEP && (access[vr[i]] & FMI_IS_INPUT)) m->dirtyInputs = 1;
            else m->dirty = 1;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2SetInteger", ST_SET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SetInteger", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetInteger", value, nvr);
    Kind k = kind_of(m, 'i');
    if (!check_set(m, "fmi2SetInteger", &k, vr, nvr)) return fmi2Error;
    if (!in_range(m, "fmi2SetInteger", &k, vr, nvr, NULL, value)) return fmi2Error;
    fmi2Integer *r = m->info.ints;
    for (size_t i = 0; i < nvr; i++) {
        if (r[vr[i]] != value[i]) {
            r[vr[i]] = value[i];
            m->dirty = 1;
        }
    }
    return fmi2OK;
}

/* Strings and Booleans live in the model: checked here, read and written by its hooks. */
static fmi2Status get_in_model(FmiInstance *m, const char *fn, char type,
                               const fmi2ValueReference vr[], size_t nvr, void *out)
{
    if (!allowed(m, fn, ST_GET)) return fmi2Error;
    Kind k = kind_of(m, type);
    if (!check_get(m, fn, &k, vr, nvr)) return fmi2Error;
    fmi2Status s = fmi2OK;
    if (m->state != ST_ERROR) {
        s = refresh(m);
        if (s > fmi2Warning) return fail(m, s);
    }
    if (nvr == 0) return s;
    fmi2Status g = type == 's' ? HOOKS.get_strings(m->model, vr, nvr, (fmi2String *)out)
                               : HOOKS.get_booleans(m->model, vr, nvr, (fmi2Boolean *)out);
    return g > s ? g : s;
}

static fmi2Status set_in_model(FmiInstance *m, const char *fn, char type,
                               const fmi2ValueReference vr[], size_t nvr, const void *in)
{
    if (!allowed(m, fn, ST_SET)) return fmi2Error;
    Kind k = kind_of(m, type);
    if (!check_set(m, fn, &k, vr, nvr)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmi2Status s = type == 's'
                   ? HOOKS.set_strings(m->model, vr, nvr, (const fmi2String *)in)
                   : HOOKS.set_booleans(m->model, vr, nvr, (const fmi2Boolean *)in);
    m->dirty = 1;
    return s;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2GetBoolean", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetBoolean", value, nvr);
    return get_in_model(INST(c), "fmi2GetBoolean", 'b', vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2GetString", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetString", value, nvr);
    return get_in_model(INST(c), "fmi2GetString", 's', vr, nvr, (void *)value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2SetBoolean", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetBoolean", value, nvr);
    return set_in_model(INST(c), "fmi2SetBoolean", 'b', vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2SetString", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetString", value, nvr);
    return set_in_model(INST(c), "fmi2SetString", 's', vr, nvr, value);
}

/* ------------------------------------------------------------------------------------------ */
/* the text of values in messages, and files named by a parameter                             */

void fmi_repr_double(double v, char *out, size_t size)
{
    if (isnan(v)) { snprintf(out, size, "nan"); return; }
    if (isinf(v)) { snprintf(out, size, v > 0 ? "inf" : "-inf"); return; }
    char e[40];
    int p = 0;
    for (; p < 17; p++) { /* the shortest digits that read back as v */
        snprintf(e, sizeof e, "%.*e", p, v);
        if (strtod(e, NULL) == v) break;
    }
    int exp = atoi(strchr(e, 'e') + 1);
    if (exp >= -4 && exp < 16) {
        int decimals = p - exp > 0 ? p - exp : 0;
        snprintf(out, size, "%.*f", decimals, v);
        if (!strchr(out, '.')) {
            size_t n = strlen(out);
            if (n + 2 < size) memcpy(out + n, ".0", 3);
        }
    } else {
        snprintf(out, size, "%s", e);
    }
}

void fmi_repr_str(const char *s, char *out, size_t size)
{
    char quote = strchr(s, '\'') && !strchr(s, '"') ? '"' : '\'';
    size_t n = 0;
    if (size < 8) { if (size) out[0] = 0; return; }
    out[n++] = quote;
    for (const unsigned char *p = (const unsigned char *)s; *p && n + 6 < size; p++) {
        if (*p == '\\' || *p == (unsigned char)quote) { out[n++] = '\\'; out[n++] = (char)*p; }
        else if (*p == '\n') { out[n++] = '\\'; out[n++] = 'n'; }
        else if (*p == '\r') { out[n++] = '\\'; out[n++] = 'r'; }
        else if (*p == '\t') { out[n++] = '\\'; out[n++] = 't'; }
        else if (*p < 0x20 || *p == 0x7f) n += (size_t)snprintf(out + n, size - n, "\\x%02x", *p);
        else out[n++] = (char)*p;
    }
    out[n++] = quote;
    out[n] = 0;
}

/* Python's str(OSError) after the path: "PATH: cannot read: [Errno 2] No such file or
 * directory: 'PATH'"; returns the errno */
static int file_os_error(const char *path, int code, char *err, size_t err_size)
{
    size_t n = 4 * strlen(path) + 8;
    char *r = malloc(n);
    if (r) fmi_repr_str(path, r, n);
    snprintf(err, err_size, "%s: cannot read: [Errno %d] %s: %s", path, code, strerror(code),
             r ? r : path);
    free(r);
    return code;
}

static const char *file_kind(unsigned mode)
{
    if (S_ISCHR(mode)) return "a character device";
#ifdef S_ISBLK
    if (S_ISBLK(mode)) return "a block device";
#endif
#ifdef S_ISFIFO
    if (S_ISFIFO(mode)) return "a FIFO";
#endif
#ifdef S_ISSOCK
    if (S_ISSOCK(mode)) return "a socket";
#endif
    return "not a regular file";
}

/* The file's descriptor, opened for reading without waiting and without handing it to a
 * child process. Paths are UTF-8 (FMI's strings): on Windows through the wide-character API,
 * so that a path with non-ASCII characters names the same file as on Linux. */
#ifdef _WIN32
typedef struct _stat64 FileStat;
static int open_untrusted(const char *path)
{
    int n = MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, NULL, 0);
    wchar_t *wide = n > 0 ? malloc((size_t)n * sizeof *wide) : NULL;
    if (!wide) {
        errno = n > 0 ? ENOMEM : ENOENT;  /* not UTF-8: no file has that name */
        return -1;
    }
    MultiByteToWideChar(CP_UTF8, 0, path, -1, wide, n);
    int fd = _wopen(wide, _O_RDONLY | _O_BINARY | _O_NOINHERIT);
    free(wide);
    return fd;
}
static int stat_fd(int fd, FileStat *st) { return _fstat64(fd, st); }
static long read_fd(int fd, char *buf, size_t n)
{
    return _read(fd, buf, (unsigned)(n > INT_MAX ? INT_MAX : n));
}
static void close_fd(int fd) { _close(fd); }
#else
typedef struct stat FileStat;
/* O_NONBLOCK: opening a FIFO with no writer would wait for one */
static int open_untrusted(const char *path)
{
    return open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
}
static int stat_fd(int fd, FileStat *st) { return fstat(fd, st); }
static long read_fd(int fd, char *buf, size_t n) { return (long)read(fd, buf, n); }
static void close_fd(int fd) { close(fd); }
#endif

int fmi_read_file(const char *path, size_t max_bytes, char **text, size_t *len, char *err,
                  size_t err_size)
{
    *text = NULL;
    *len = 0;
    int fd = open_untrusted(path);
    if (fd < 0) return file_os_error(path, errno, err, err_size);
    FileStat st;
    if (stat_fd(fd, &st) != 0) {
        int code = errno;
        close_fd(fd);
        return file_os_error(path, code, err, err_size);
    }
    if (S_ISDIR(st.st_mode)) {
        close_fd(fd);
        return file_os_error(path, EISDIR, err, err_size);
    }
    if (!S_ISREG(st.st_mode)) {
        close_fd(fd);
        snprintf(err, err_size, "%s: cannot read: not a regular file (%s)", path,
                 file_kind((unsigned)st.st_mode));
        return -1;
    }
    if ((uintmax_t)st.st_size > max_bytes) {
        close_fd(fd);
        snprintf(err, err_size, "%s: cannot read: %jd bytes, more than the %zu a file named by "
                 "a parameter may have", path, (intmax_t)st.st_size, max_bytes);
        return -1;
    }
    /* room for the size seen and one byte more: a file that grew is noticed, not read on */
    size_t cap = (size_t)st.st_size + 1, n = 0;
    char *buf = malloc(cap + 1);
    int code = buf ? 0 : ENOMEM;
    while (!code) {
        if (n == cap) {
            if (cap > max_bytes) break; /* more than max_bytes: refused below */
            size_t more = cap * 2 > max_bytes + 1 ? max_bytes + 1 : cap * 2;
            char *grown = realloc(buf, more + 1);
            if (!grown) { code = ENOMEM; break; }
            buf = grown;
            cap = more;
        }
        long got = read_fd(fd, buf + n, cap - n);
        if (got < 0 && errno == EINTR) continue;
        if (got < 0) code = errno;
        else if (got == 0) break;
        else n += (size_t)got;
    }
    close_fd(fd);
    if (code) {
        free(buf);
        return file_os_error(path, code, err, err_size);
    }
    if (n > max_bytes) {
        free(buf);
        snprintf(err, err_size, "%s: cannot read: more than the %zu bytes a file named by a "
                 "parameter may have", path, max_bytes);
        return -1;
    }
    buf[n] = 0;
    *text = buf;
    *len = n;
    return 0;
}

/* ------------------------------------------------------------------------------------------ */
/* stepping and status                                                                        */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (m->me) {
        LOG_ERROR(m, "fmi2DoStep: this instance was made for Model Exchange (fmi2Instantiate "
                     "with fmi2ModelExchange): its host integrates it");
        return fmi2Error;
    }
    if (!allowed(m, "fmi2DoStep", ST_STEP)) return fmi2Error;
    if (!(communicationStepSize > 0) || !isfinite(communicationStepSize)) {
        LOG_ERROR(m, "fmi2DoStep: the communication step size must be positive and finite, "
                     "got %g", communicationStepSize);
        return fmi2Error;
    }
    double tol = 1e-9 * fmax(1.0, fabs(m->time)) + 1e-6 * communicationStepSize;
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - m->time) > tol) {
        LOG_ERROR(m, "fmi2DoStep: currentCommunicationPoint %.17g does not match the FMU's "
                     "time %.17g", currentCommunicationPoint, m->time);
        return fmi2Error;
    }
    fmi2Status s = HOOKS.do_step(m->model, currentCommunicationPoint, communicationStepSize);
    /* an eager model's outputs are those of the new state and the inputs held */
    m->dirty = !(m->info.eagerOutputs && s <= fmi2Warning);
    m->dirtyInputs = 0;
    if (s <= fmi2Warning) {
        m->time = currentCommunicationPoint + communicationStepSize;
    } else if (s == fmi2Discard) {
        m->state = ST_STEP_FAILED;
    }
    return fail(m, s);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    CHECK_COMP(c);
    LOG_ERROR(INST(c), "fmi2CancelStep: doStep never runs asynchronously here");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    CHECK_COMP(c);
    (void)s;
    (void)value;
    LOG_ERROR(INST(c), "fmi2GetStatus: no asynchronous step can be pending");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK_COMP(c);
    if (s == fmi2LastSuccessfulTime && value) {
        *value = INST(c)->time;
        return fmi2OK;
    }
    LOG_ERROR(INST(c), "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    CHECK_COMP(c);
    (void)s;
    (void)value;
    LOG_ERROR(INST(c), "fmi2GetIntegerStatus: no integer status is available");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    CHECK_COMP(c);
    if (s == fmi2Terminated && value) {
        *value = INST(c)->state == ST_STEP_FAILED ? fmi2True : fmi2False;
        return fmi2OK;
    }
    LOG_ERROR(INST(c), "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    CHECK_COMP(c);
    (void)s;
    (void)value;
    LOG_ERROR(INST(c), "fmi2GetStringStatus: no string status is available");
    return fmi2Discard;
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state                                                                                  */

typedef struct SavedState {
    unsigned magic;
    struct SavedState *next;  /* in the list of live states (g_states) */
    const FmiInstance *maker; /* the instance that made or deserialized it: freed with it */
    char *owner;              /* GUID of the FMU that made it */
    State state;
    double time;
    int copied;               /* blob is a copy of the model's state struct (info.state) */
    void *blob;               /* that copy, or the state hooks' snapshot */
    unsigned char *bytes;     /* the hooks' serialization of the snapshot, made once */
    size_t nbytes;
} SavedState;

#define STATE_MAGIC 0x41464353u /* "AFCS" */

/* The FMU states alive in the process: a pointer a host hands back is looked up here before
 * it is read, so a freed, foreign or made-up pointer is refused rather than dereferenced. */
static SavedState *g_states;
static pthread_mutex_t g_states_lock = PTHREAD_MUTEX_INITIALIZER;

static int has_state_struct(const FmiInstance *m) { return m->info.state != NULL; }

static void free_blob(int copied, void *blob)
{
    if (!blob) return;
    if (copied) free(blob);
    else HOOKS.free_state(blob);
}

static SavedState *new_saved(FmiInstance *m, int copied, void *blob, State state,
                             double time)
{
    SavedState *st = calloc(1, sizeof *st);
    if (st) st->owner = strdup(m->guid);
    if (!st || !st->owner) {
        free(st);
        free_blob(copied, blob);
        LOG_ERROR(m, "out of memory for an FMU state");
        return NULL;
    }
    st->magic = STATE_MAGIC;
    st->maker = m;
    st->copied = copied;
    st->blob = blob;
    st->state = state;
    st->time = time;
    pthread_mutex_lock(&g_states_lock);
    st->next = g_states;
    g_states = st;
    pthread_mutex_unlock(&g_states_lock);
    return st;
}

static int is_live(const SavedState *st)
{
    pthread_mutex_lock(&g_states_lock);
    const SavedState *p = g_states;
    while (p && p != st) p = p->next;
    pthread_mutex_unlock(&g_states_lock);
    return p != NULL;
}

static void release_saved(SavedState *st)
{
    st->magic = 0;
    free_blob(st->copied, st->blob);
    free(st->bytes);
    free(st->owner);
    free(st);
}

static void free_saved(SavedState *st)
{
    pthread_mutex_lock(&g_states_lock);
    for (SavedState **p = &g_states; *p; p = &(*p)->next) {
        if (*p == st) {
            *p = st->next;
            break;
        }
    }
    pthread_mutex_unlock(&g_states_lock);
    release_saved(st);
}

/* Every state the instance made or deserialized and the host did not free: FMI 2.0 ties a
 * state to its instance, so a host that frees the instance (a rollback, a crashed study)
 * leaks none. Released outside the lock (the Python bridge's free_state takes the GIL). */
static void free_states_of(const FmiInstance *c)
{
    SavedState *mine = NULL;
    pthread_mutex_lock(&g_states_lock);
    for (SavedState **p = &g_states; *p;) {
        SavedState *st = *p;
        if (st->maker == c) {
            *p = st->next;
            st->next = mine;
            mine = st;
        } else {
            p = &st->next;
        }
    }
    pthread_mutex_unlock(&g_states_lock);
    while (mine) {
        SavedState *next = mine->next;
        release_saved(mine);
        mine = next;
    }
}

static SavedState *as_saved(FmiInstance *m, fmi2FMUstate s, const char *fn)
{
    SavedState *st = (SavedState *)s;
    if (!st || !is_live(st) || st->magic != STATE_MAGIC) {
        LOG_ERROR(m, "%s: %p is not an FMU state made by fmi2GetFMUstate or "
                     "fmi2DeSerializeFMUstate of this FMU (or it was freed)", fn, s);
        return NULL;
    }
    if (strcmp(st->owner, m->guid) != 0) {
        LOG_ERROR(m, "%s: the FMU state belongs to another FMU (GUID %s), not to this one "
                     "(GUID %s)", fn, st->owner, m->guid);
        return NULL;
    }
    return st;
}

/* A snapshot of the model: a copy of its state struct, or its save_state hook's. */
static fmi2Status snapshot(FmiInstance *m, void **blob)
{
    *blob = NULL;
    if (has_state_struct(m)) {
        if (!(*blob = malloc(m->info.stateSize))) {
            LOG_ERROR(m, "fmi2GetFMUstate: out of memory for an FMU state of %zu bytes",
                      m->info.stateSize);
            return fmi2Error;
        }
        memcpy(*blob, m->info.state, m->info.stateSize);
        return fmi2OK;
    }
    fmi2Status s = HOOKS.save_state(m->model, blob);
    if (s > fmi2Warning || !*blob) {
        free_blob(0, *blob);
        *blob = NULL;
        return fmi2Error;
    }
    return s;
}

/* The saved state into the model; a state_restored hook that refuses it leaves the model's
 * state as it was. */
static fmi2Status restore(FmiInstance *m, const SavedState *st)
{
    if (!st->copied) return HOOKS.restore_state(m->model, st->blob);
    size_t n = m->info.stateSize;
    void *previous = HOOKS.state_restored ? malloc(n) : NULL;
    if (HOOKS.state_restored && !previous) {
        LOG_ERROR(m, "fmi2SetFMUstate: out of memory");
        return fmi2Error;
    }
    if (previous) memcpy(previous, m->info.state, n);
    memcpy(m->info.state, st->blob, n);
    fmi2Status s = HOOKS.state_restored ? HOOKS.state_restored(m->model) : fmi2OK;
    if (s > fmi2Warning) memcpy(m->info.state, previous, n);
    free(previous);
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!allowed(m, "fmi2GetFMUstate", ST_ANY & ~ST_ERROR)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetFMUstate", FMUstate, 1);
    SavedState *st = NULL;
    if (*FMUstate && !(st = as_saved(m, *FMUstate, "fmi2GetFMUstate"))) return fmi2Error;
    void *blob = NULL;
    fmi2Status s = snapshot(m, &blob);
    if (s > fmi2Warning) return fmi2Error;
    int copied = has_state_struct(m);
    if (!st) {
        if (!(st = new_saved(m, copied, blob, m->state, m->time))) return fmi2Error;
        *FMUstate = st;
        return s;
    }
    free_blob(st->copied, st->blob); /* the host reuses its state: overwrite it */
    free(st->bytes);
    st->bytes = NULL;
    st->nbytes = 0;
    st->copied = copied;
    st->blob = blob;
    st->state = m->state;
    st->time = m->time;
    return s;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    SavedState *st = as_saved(m, FMUstate, "fmi2SetFMUstate");
    if (!st) return fmi2Error;
    if (st->state & (m->me ? ST_CS_ONLY : ST_ME_ONLY)) {
        LOG_ERROR(m, "fmi2SetFMUstate: the FMU state is one of a %s instance (in state '%s'); "
                     "this instance was made for %s", m->me ? "Co-Simulation" : "Model Exchange",
                  state_name(st->state), m->me ? "Model Exchange" : "Co-Simulation");
        return fmi2Error;
    }
    fmi2Status s = restore(m, st);
    if (s <= fmi2Warning) {
        m->state = st->state;
        m->time = st->time;
        m->dirty = 1;
        m->dirtyInputs = 0;
    }
    return fail(m, s);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK_COMP(c);
    if (!FMUstate || !*FMUstate) return fmi2OK;
    SavedState *st = as_saved(INST(c), *FMUstate, "fmi2FreeFMUstate");
    if (!st) return fmi2Error;
    free_saved(st);
    *FMUstate = NULL;
    return fmi2OK;
}

/* A serialized state, the same format for every model: this header, the model identifier and
 * the GUID (modelLength and guidLength bytes, no terminators), then the payload: the model's
 * state struct (its stateSize bytes) or its serialize hook's bytes. Fixed-width fields in the
 * writer's byte order (byteOrder shows another); checksum: CRC-32 (zlib's crc32) of all the
 * bytes with the checksum field 0. The layer checks all of it before a model sees a byte. */
typedef struct {
    char magic[8];          /* SER_MAGIC, no terminator */
    uint32_t byteOrder;     /* SER_BYTE_ORDER as the writer stores it */
    uint32_t version;       /* SER_VERSION */
    uint32_t headerSize;    /* sizeof(SerHeader) */
    uint32_t fmiState;      /* the layer's State */
    double time;
    uint32_t modelLength, guidLength;
    uint64_t payloadSize;
    uint32_t checksum;
    uint32_t reserved;      /* 0 */
} SerHeader;

#define SER_MAGIC "AFCAFLfs"
#define SER_BYTE_ORDER 0x01020304u
#define SER_VERSION 3u     /* 3: one format for every model, with its identity and a checksum */
#define SER_NAME_MAX 255u  /* the longest model identifier or GUID a state may name */

typedef char ser_header_has_no_padding[sizeof(SerHeader) == 56 ? 1 : -1];
/* the models' state structs hold fmi2Integer (int) buffers: 32 bits on every FMI platform */
typedef char fmi2_integer_is_32_bits[sizeof(fmi2Integer) == 4 ? 1 : -1];

/* CRC-32 (ISO-HDLC: zlib's crc32, Python's zlib.crc32) a byte at a time, through a table
 * made on each checksum (2,048 shifts, a few microseconds): bit by bit, deserializing the
 * closed loop's 12 kB state took about 160 us (42 with the table), so that a host trying
 * states spent its time here */
typedef struct { uint32_t of_byte[256]; } Crc32Table;

static void crc32_table(Crc32Table *table)
{
    for (uint32_t i = 0; i < 256; i++) {
        uint32_t crc = i;
        for (int k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
        table->of_byte[i] = crc;
    }
}

static uint32_t crc32_update(const Crc32Table *table, uint32_t crc, const unsigned char *p,
                             size_t n)
{
    crc = ~crc;
    while (n--) crc = table->of_byte[(crc ^ *p++) & 0xFFu] ^ (crc >> 8);
    return ~crc;
}

/* The checksum of a serialized state: its header (the checksum field as 0), then the rest. */
static uint32_t ser_checksum(SerHeader h, const unsigned char *rest, size_t n)
{
    Crc32Table table;
    crc32_table(&table);
    h.checksum = 0;
    return crc32_update(&table, crc32_update(&table, 0, (const unsigned char *)&h, sizeof h),
                        rest, n);
}

static const char *model_identifier(const FmiInstance *m)
{
    return m->info.modelIdentifier ? m->info.modelIdentifier : "";
}

/* The payload of a state: the struct's copy, or the model's bytes, made on first use. */
static int payload(FmiInstance *m, SavedState *st, const unsigned char **bytes, size_t *n)
{
    if (st->copied) {
        *bytes = st->blob;
        *n = m->info.stateSize;
        return 1;
    }
    if (!st->bytes) {
        unsigned char *out = NULL;
        size_t size = 0;
        fmi2Status s = HOOKS.serialize(m->model, st->blob, &out, &size);
        if (s > fmi2Warning || (!out && size)) {
            free(out);
            return 0;
        }
        if (!(st->bytes = out ? out : malloc(1))) return 0; /* 0 bytes: still "made" */
        st->nbytes = size;
    }
    *bytes = st->bytes;
    *n = st->nbytes;
    return 1;
}

static size_t serialized_size(const FmiInstance *m, const SavedState *st, size_t npayload)
{
    return sizeof(SerHeader) + strlen(model_identifier(m)) + strlen(st->owner) + npayload;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    SavedState *st = as_saved(m, FMUstate, "fmi2SerializedFMUstateSize");
    if (!st) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SerializedFMUstateSize", size, 1);
    const unsigned char *bytes;
    size_t n;
    if (!payload(m, st, &bytes, &n)) return fmi2Error;
    *size = serialized_size(m, st, n);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    SavedState *st = as_saved(m, FMUstate, "fmi2SerializeFMUstate");
    if (!st) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SerializeFMUstate", serializedState, size);
    const unsigned char *bytes;
    size_t n;
    if (!payload(m, st, &bytes, &n)) return fmi2Error;
    if (size != serialized_size(m, st, n)) {
        LOG_ERROR(m, "fmi2SerializeFMUstate: size %zu does not match "
                     "fmi2SerializedFMUstateSize (%zu)", size, serialized_size(m, st, n));
        return fmi2Error;
    }
    const char *model = model_identifier(m);
    size_t nmodel = strlen(model), nguid = strlen(st->owner);
    SerHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, SER_MAGIC, sizeof h.magic);
    h.byteOrder = SER_BYTE_ORDER;
    h.version = SER_VERSION;
    h.headerSize = (uint32_t)sizeof h;
    h.fmiState = (uint32_t)st->state;
    h.time = st->time;
    h.modelLength = (uint32_t)nmodel;
    h.guidLength = (uint32_t)nguid;
    h.payloadSize = n;
    unsigned char *out = (unsigned char *)serializedState, *rest = out + sizeof h;
    memcpy(rest, model, nmodel);
    memcpy(rest + nmodel, st->owner, nguid);
    if (n) memcpy(rest + nmodel + nguid, bytes, n);
    h.checksum = ser_checksum(h, rest, size - sizeof h);
    memcpy(out, &h, sizeof h);
    return fmi2OK;
}

static int is_state(uint32_t s)
{
    return s == ST_INSTANTIATED || s == ST_INIT || s == ST_STEP || s == ST_STEP_FAILED ||
           s == ST_TERMINATED || s == ST_EVENT || s == ST_CONT;
}

/* Why these bytes are not a state this instance may deserialize (one line into why), or 0;
 * on 0, *payloadAt is where the payload starts. Nothing of the model is called. */
static int refuse_bytes(const FmiInstance *m, const unsigned char *b, size_t size,
                        SerHeader *h, size_t *payloadAt, char *why, size_t nwhy)
{
    if (size < sizeof *h) {
        snprintf(why, nwhy, "%zu bytes are too few for a serialized FMU state (its header "
                 "alone has %zu)", size, sizeof *h);
        return 1;
    }
    memcpy(h, b, sizeof *h);
    if (memcmp(h->magic, SER_MAGIC, sizeof h->magic) != 0) {
        snprintf(why, nwhy, "the bytes are not a serialized FMU state of an afcafl FMU (no %s "
                 "header)", SER_MAGIC);
        return 1;
    }
    if (h->byteOrder != SER_BYTE_ORDER) {
        snprintf(why, nwhy, "the FMU state was serialized on a machine of another byte order");
        return 1;
    }
    if (h->version != SER_VERSION || h->headerSize != sizeof *h || h->reserved != 0) {
        snprintf(why, nwhy, "the FMU state has format version %u (header of %u bytes); this "
                 "FMU reads version %u (%zu)", h->version, h->headerSize, SER_VERSION,
                 sizeof *h);
        return 1;
    }
    size_t rest = size - sizeof *h;
    if (h->modelLength > SER_NAME_MAX || h->guidLength > SER_NAME_MAX ||
        h->modelLength + h->guidLength > rest ||
        h->payloadSize != rest - h->modelLength - h->guidLength) {
        snprintf(why, nwhy, "the FMU state's lengths (model %u, GUID %u, payload %llu bytes) "
                 "do not add up to its %zu bytes: it was cut or changed", h->modelLength,
                 h->guidLength, (unsigned long long)h->payloadSize, size);
        return 1;
    }
    uint32_t sum = ser_checksum(*h, b + sizeof *h, rest);
    if (sum != h->checksum) {
        snprintf(why, nwhy, "the FMU state's checksum is 0x%08x, its bytes give 0x%08x: they "
                 "were changed", h->checksum, sum);
        return 1;
    }
    const char *model = (const char *)b + sizeof *h, *guid = model + h->modelLength;
    const char *mine = model_identifier(m);
    if (h->modelLength != strlen(mine) || memcmp(model, mine, h->modelLength) != 0 ||
        h->guidLength != strlen(m->guid) || memcmp(guid, m->guid, h->guidLength) != 0) {
        snprintf(why, nwhy, "the FMU state belongs to another FMU (%.*s, GUID %.*s), not to "
                 "this one (%s, GUID %s)", (int)h->modelLength, model, (int)h->guidLength,
                 guid, mine, m->guid);
        return 1;
    }
    if (!is_state(h->fmiState) || !isfinite(h->time)) {
        snprintf(why, nwhy, "the FMU state has an unknown FMI state (%u) or a time that is "
                 "not finite", h->fmiState);
        return 1;
    }
    if (has_state_struct(m) && h->payloadSize != m->info.stateSize) {
        snprintf(why, nwhy, "the FMU state holds %llu bytes of model state; this FMU's has "
                 "%zu", (unsigned long long)h->payloadSize, m->info.stateSize);
        return 1;
    }
    *payloadAt = sizeof *h + h->modelLength + h->guidLength;
    return 0;
}

/* The model's state from checked payload bytes: a copy its check_state hook accepts, or the
 * deserialize hook's snapshot. */
static fmi2Status model_state(FmiInstance *m, const unsigned char *bytes, size_t n, void **blob)
{
    *blob = NULL;
    if (!has_state_struct(m)) {
        fmi2Status s = HOOKS.deserialize(m->model, bytes, n, blob);
        if (s > fmi2Warning || !*blob) {
            free_blob(0, *blob);
            *blob = NULL;
            return fmi2Error;
        }
        return s;
    }
    if (!(*blob = malloc(n ? n : 1))) {
        LOG_ERROR(m, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    memcpy(*blob, bytes, n); /* aligned for the model's struct */
    fmi2Status s = HOOKS.check_state ? HOOKS.check_state(m->model, *blob) : fmi2OK;
    if (s > fmi2Warning) {
        free(*blob);
        *blob = NULL;
        return fmi2Error;
    }
    return s;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    CHECK_ARRAY(c, "fmi2DeSerializeFMUstate", serializedState, size);
    CHECK_ARRAY(c, "fmi2DeSerializeFMUstate", FMUstate, 1);
    const unsigned char *b = (const unsigned char *)serializedState;
    SerHeader h;
    size_t at = 0;
    char why[1024];
    if (refuse_bytes(m, b, size, &h, &at, why, sizeof why)) {
        LOG_ERROR(m, "fmi2DeSerializeFMUstate: %s", why);
        return fmi2Error;
    }
    void *blob = NULL;
    fmi2Status s = model_state(m, b + at, size - at, &blob);
    if (s > fmi2Warning) return fmi2Error;
    int copied = has_state_struct(m);
    if (*FMUstate && fmi2FreeFMUstate(c, FMUstate) != fmi2OK) {
        free_blob(copied, blob);
        return fmi2Error;
    }
    SavedState *st = new_saved(m, copied, blob, (State)h.fmiState, h.time);
    if (!st) return fmi2Error;
    *FMUstate = st;
    return s;
}

/* ------------------------------------------------------------------------------------------ */
/* Model Exchange                                                                             */

/* An ME function's checks: a Model Exchange instance in one of `states`. */
static int me_allowed(FmiInstance *m, const char *fn, int states)
{
    if (!m->me) {
        LOG_ERROR(m, "%s: this instance was made for Co-Simulation (fmi2Instantiate with "
                     "fmi2CoSimulation): Model Exchange functions are refused", fn);
        return 0;
    }
    return allowed(m, fn, states);
}

/* the host's array length against the model's count of continuous states */
static int me_count(FmiInstance *m, const char *fn, size_t nx)
{
    if (nx == m->info.nStates) return 1;
    LOG_ERROR(m, "%s: nx is %zu, but this FMU has %zu continuous states "
                 "(numberOfContinuousStates)", fn, nx, m->info.nStates);
    return 0;
}

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2EnterEventMode", ST_EVENT | ST_CONT)) return fmi2Error;
    m->state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2NewDiscreteStates", ST_EVENT)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2NewDiscreteStates", eventInfo, 1);
    FmiEventUpdate e;
    memset(&e, 0, sizeof e);
    fmi2Status s = HOOKS.update_discrete ? HOOKS.update_discrete(m->model, &e) : fmi2OK;
    m->dirty = 1;
    if (s > fmi2Warning) return fail(m, s);
    /* the model's update is complete in one call: no further iteration is needed */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = e.terminate ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = e.statesChanged ? fmi2True : fmi2False;
    int next = e.nextEventDefined && isfinite(e.nextEventTime);
    eventInfo->nextEventTimeDefined = next ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next ? e.nextEventTime : 0.0;
    return s;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2EnterContinuousTimeMode", ST_EVENT)) return fmi2Error;
    m->state = ST_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2CompletedIntegratorStep", ST_CONT)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2CompletedIntegratorStep", enterEventMode, 1);
    CHECK_ARRAY(c, "fmi2CompletedIntegratorStep", terminateSimulation, 1);
    /* no step events: the models' events are time events the host was told of */
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2SetTime", ST_EVENT | ST_CONT)) return fmi2Error;
    if (!isfinite(time)) {
        LOG_ERROR(m, "fmi2SetTime: the time must be finite, got %g", time);
        return fmi2Error;
    }
    if (time != m->time) m->dirty = 1;
    m->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2SetContinuousStates", ST_CONT)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SetContinuousStates", x, nx);
    if (!me_count(m, "fmi2SetContinuousStates", nx))
        return fmi2Error;
    for (size_t i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            char buf[64], v[40];
            Kind k = kind_of(m, 'r');
            fmi_repr_double(x[i], v, sizeof v);
            LOG_ERROR(m, "fmi2SetContinuousStates: %s = %s is not finite (state %zu of %zu); "
                         "the states are unchanged",
                      var_name(&k, m->info.stateRefs[i], buf, sizeof buf), v, i + 1, nx);
            return fmi2Error;
        }
    }
    fmi2Status s = HOOKS.set_states(m->model, x);
    m->dirty = 1;
    return fail(m, s);
}

#define ST_ME_GET (ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2GetDerivatives", ST_ME_GET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetDerivatives", derivatives, nx);
    if (!me_count(m, "fmi2GetDerivatives", nx)) return fmi2Error;
    fmi2Status s = HOOKS.get_derivatives(m->model, derivatives);
    return m->state == ST_ERROR ? s : fail(m, s);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators;
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2GetEventIndicators", ST_ME_GET)) return fmi2Error;
    if (ni != 0) {  /* no state events: numberOfEventIndicators is 0 */
        LOG_ERROR(m, "fmi2GetEventIndicators: ni is %zu, but this FMU has no event indicators "
                     "(numberOfEventIndicators 0)", ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2GetContinuousStates", ST_ME_GET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetContinuousStates", x, nx);
    if (!me_count(m, "fmi2GetContinuousStates", nx))
        return fmi2Error;
    return HOOKS.get_states(m->model, x);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!me_allowed(m, "fmi2GetNominalsOfContinuousStates", ST_INSTANTIATED | ST_ME_GET))
        return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx);
    if (!me_count(m, "fmi2GetNominalsOfContinuousStates", nx))
        return fmi2Error;
    if (HOOKS.nominals) return HOOKS.nominals(m->model, x_nominal);
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* Directional derivatives (Model Exchange): d(unknowns)/d(knowns) . dvKnown by central
 * differences over the model's hooks, the knowns being continuous states or Real inputs and
 * the unknowns state derivatives or any Real (outputs through a refresh). The instance is
 * left as it was (states, inputs, outputs refreshed on the next get). */

/* the index of vr among the model's states (or derivatives), or -1 */
static long state_index(const unsigned int *refs, size_t n, fmi2ValueReference vr)
{
    for (size_t i = 0; i < n; i++)
        if (refs[i] == vr) return (long)i;
    return -1;
}

#define DD_MAX_STATES 64  /* the most states a directional derivative handles */

/* the unknowns at the states x and the knowns' inputs moved by `shift` dvKnown */
static fmi2Status dd_evaluate(FmiInstance *m, const double *x, const double *inputs,
                              const fmi2ValueReference known[], size_t nKnown,
                              const fmi2Real dv[], double shift,
                              const fmi2ValueReference unknown[], size_t nUnknown, double *out)
{
    size_t n = m->info.nStates;
    double xs[DD_MAX_STATES], dx[DD_MAX_STATES];
    memcpy(xs, x, n * sizeof *x);
    for (size_t j = 0; j < nKnown; j++) {
        long i = state_index(m->info.stateRefs, n, known[j]);
        if (i >= 0) xs[i] += shift * dv[j];
        else m->info.reals[known[j]] = inputs[j] + shift * dv[j];
    }
    fmi2Status s = HOOKS.set_states(m->model, xs);
    if (s > fmi2Warning) return s;
    m->dirty = 1;
    fmi2Status d = HOOKS.get_derivatives(m->model, dx);
    if (d > s) s = d;
    if (s > fmi2Warning) return s;
    int outputs = 0;
    for (size_t k = 0; k < nUnknown; k++) {
        long i = state_index(m->info.derivativeRefs, n, unknown[k]);
        if (i >= 0) out[k] = dx[i];
        else outputs = 1;
    }
    if (outputs) {
        fmi2Status r = refresh(m);
        if (r > s) s = r;
        if (s > fmi2Warning) return s;
        for (size_t k = 0; k < nUnknown; k++)
            if (state_index(m->info.derivativeRefs, n, unknown[k]) < 0)
                out[k] = m->info.reals[unknown[k]];
    }
    return s;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    static const char *fn = "fmi2GetDirectionalDerivative";
    CHECK_COMP(c);
    FmiInstance *m = INST(c);
    if (!m->me) {
        LOG_ERROR(m, "%s: providesDirectionalDerivative is false for Co-Simulation (a Model "
                     "Exchange instance of this FMU provides it)", fn);
        return fmi2Error;
    }
    if (!me_allowed(m, fn, ST_EVENT | ST_CONT)) return fmi2Error;
    CHECK_ARRAY(c, fn, vUnknown_ref, nUnknown);
    CHECK_ARRAY(c, fn, dvUnknown, nUnknown);
    CHECK_ARRAY(c, fn, vKnown_ref, nKnown);
    CHECK_ARRAY(c, fn, dvKnown, nKnown);
    size_t n = m->info.nStates;
    Kind k = kind_of(m, 'r');
    if (n > DD_MAX_STATES) {
        LOG_ERROR(m, "%s: %zu continuous states are more than it handles (%d)", fn, n,
                  DD_MAX_STATES);
        return fmi2Error;
    }
    if (!check_get(m, fn, &k, vUnknown_ref, nUnknown) ||
        !check_get(m, fn, &k, vKnown_ref, nKnown))
        return fmi2Error;
    double scale = 0.0;
    for (size_t j = 0; j < nKnown; j++) {
        fmi2ValueReference vr = vKnown_ref[j];
        if (state_index(m->info.stateRefs, n, vr) < 0 && !(k.access[vr] & FMI_IS_INPUT)) {
            char buf[64];
            LOG_ERROR(m, "%s: %s is neither a continuous state nor an input (the knowns of a "
                         "directional derivative)", fn, var_name(&k, vr, buf, sizeof buf));
            return fmi2Error;
        }
        if (!isfinite(dvKnown[j])) {
            LOG_ERROR(m, "%s: dvKnown[%zu] is not finite", fn, j);
            return fmi2Error;
        }
        if (fabs(dvKnown[j]) > scale) scale = fabs(dvKnown[j]);
    }
    if (scale == 0.0) {  /* no direction: no change */
        for (size_t i = 0; i < nUnknown; i++) dvUnknown[i] = 0.0;
        return fmi2OK;
    }
    if (nKnown > DD_MAX_STATES) {
        LOG_ERROR(m, "%s: %zu knowns are more than it handles (%d)", fn, nKnown, DD_MAX_STATES);
        return fmi2Error;
    }
    double x[DD_MAX_STATES], inputs[DD_MAX_STATES], size = 0.0;
    double *plus = malloc(2 * (nUnknown ? nUnknown : 1) * sizeof *plus);
    if (!plus) {
        LOG_ERROR(m, "%s: out of memory", fn);
        return fmi2Error;
    }
    fmi2Status s = HOOKS.get_states(m->model, x);
    if (s > fmi2Warning) {
        free(plus);
        return fail(m, s);
    }
    for (size_t j = 0; j < nKnown; j++) {
        long i = state_index(m->info.stateRefs, n, vKnown_ref[j]);
        inputs[j] = i >= 0 ? x[i] : m->info.reals[vKnown_ref[j]];
        if (fabs(inputs[j]) > size) size = fabs(inputs[j]);
    }
    /* the step along dvKnown: the cube root of the rounding error, relative to the knowns'
     * size (central differences: truncation and rounding balanced) */
    double eps = 6e-6 * (1.0 + size) / scale;
    double *minus = plus + (nUnknown ? nUnknown : 1);
    fmi2Status a = dd_evaluate(m, x, inputs, vKnown_ref, nKnown, dvKnown, eps, vUnknown_ref,
                               nUnknown, plus);
    fmi2Status b = a > fmi2Warning ? a
                   : dd_evaluate(m, x, inputs, vKnown_ref, nKnown, dvKnown, -eps,
                                 vUnknown_ref, nUnknown, minus);
    /* the instance as it was: its states, its inputs, outputs made again on the next get */
    fmi2Status r = HOOKS.set_states(m->model, x);
    for (size_t j = 0; j < nKnown; j++)
        if (state_index(m->info.stateRefs, n, vKnown_ref[j]) < 0)
            m->info.reals[vKnown_ref[j]] = inputs[j];
    m->dirty = 1;
    s = a > b ? a : b;
    if (r > s) s = r;
    if (s <= fmi2Warning)
        for (size_t i = 0; i < nUnknown; i++) dvUnknown[i] = (plus[i] - minus[i]) / (2.0 * eps);
    free(plus);
    return fail(m, s);
}

/* ------------------------------------------------------------------------------------------ */
/* not provided                                                                               */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK_COMP(c);
    LOG_ERROR(INST(c), "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK_COMP(c);
    LOG_ERROR(INST(c), "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
    return fmi2Error;
}
