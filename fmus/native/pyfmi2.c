/*
 * FMI 2.0 Co-Simulation layer for the project's Python FMUs.
 *
 * One library serves every FMU the project builds and every instance in a process: the FMU's
 * binary (native/loader.c) makes sure the right Python runtime is in the process, then loads
 * this layer by soname and forwards the FMI calls to it. The layer joins that runtime (or
 * starts it in a native host, once per process under the process-wide guard), loads the
 * slave object described by resources/afcafl_fmu.json through the generic
 * resources/fmu_bootstrap.py, and maps each FMI call onto one method of fmus.framework's
 * FmuModel. It replaces pythonfmu's binary because that one
 *   - links one libpython into any host (a host of another Python version gets two runtimes),
 *   - turns every Python exception into fmi2Fatal and frees the instance behind it,
 *   - drops error messages unless the host turned debug logging on,
 *   - finalizes the interpreter when the library unloads (hosts abort at exit with numpy).
 * Real and Integer values live in buffers shared with Python, so fmi2Get/SetReal are copies;
 * outputs are recomputed lazily (only when an input, a parameter or the state has changed).
 * The interpreter is never finalized and this library is linked with -z nodelete.
 */
#define _GNU_SOURCE
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "common.h"

/* the process-wide guard (guard.c): one per process, whichever FMU or build loaded it */
void afcafl_guard_lock(void);
void afcafl_guard_unlock(void);

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5
} State;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_GET (ST_INIT | ST_STEP | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define ST_SET (ST_INSTANTIATED | ST_INIT | ST_STEP)

/* Bits of the per-variable access masks the slave publishes: settable in which state, and
 * two facts from the ModelStructure that let a get skip refreshing the outputs. */
#define SET_INSTANTIATED 1
#define SET_INIT 2
#define SET_STEP 4
#define IS_INPUT 8         /* an input: a new value makes only feedthrough outputs stale */
#define NO_FEEDTHROUGH 16  /* its value does not depend on the inputs (state-only outputs,
                              inputs and parameters) */

typedef struct {
    char *instanceName;
    char *guid;            /* the FMU's GUID: whose FMU states this instance accepts */
    fmi2CallbackFunctions cb;
    int loggingOn;
    State state;
    double time;
    int dirty;             /* outputs in the buffers are stale */
    int dirtyInputs;       /* only inputs changed since the last refresh (step mode): outputs
                              marked NO_FEEDTHROUGH are still current */
    int nCategories;
    char **categories;     /* enabled debug categories; none = all */
    PyObject *slave;
    PyObject *logQueue;
    Py_buffer views[4];    /* reals, integers, real access, integer access */
    int nViews;
    PyObject *strings;     /* keeps the strings of the last fmi2GetString alive */
    PyObject *refreshFn;   /* the slave's _fmi_refresh and _fmi_do_step, looked up once: */
    PyObject *doStepFn;    /* they run at every communication point */
    int eagerOutputs;      /* the slave computes its outputs at the end of every doStep */
} Comp;

typedef struct SavedState {
    unsigned magic;
    struct SavedState *next; /* in the list of live states (g_states) */
    char *owner;           /* GUID of the FMU that made it */
    State state;
    double time;
    PyObject *py;          /* the slave's own state object */
    PyObject *bytes;       /* cached serialization */
} SavedState;

#define STATE_MAGIC 0x41464353u /* "AFCS" */
#define SER_VERSION 1u

/* ------------------------------------------------------------------------------------------ */
/* logging                                                                                    */

static int category_enabled(const Comp *c, const char *category)
{
    if (!c->loggingOn) return 0;
    if (c->nCategories == 0) return 1;
    for (int i = 0; i < c->nCategories; i++) {
        if (strcmp(c->categories[i], "logAll") == 0) return 1;
        if (category && strcmp(c->categories[i], category) == 0) return 1;
    }
    return 0;
}

/* Errors and warnings always reach the host; informational messages only when enabled. */
static void emit(const Comp *c, fmi2Status status, const char *category, const char *msg)
{
    if (!c || !c->cb.logger) return;
    if (status == fmi2OK && !category_enabled(c, category)) return;
    char *buf = host_safe_text(msg);
    if (!buf) return;
    c->cb.logger(c->cb.componentEnvironment, c->instanceName, status,
                 category ? category : "logAll", buf);
    free(buf);
}

static void logf_(const Comp *c, fmi2Status status, const char *category, const char *fmt, ...)
{
    char buf[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(c, status, category, buf);
}

#define LOG_ERROR(c, ...) logf_((c), fmi2Error, "logStatusError", __VA_ARGS__)

/* Deliver what the slave queued: a list of (status, category, message) tuples. GIL held. */
static void drain_log(Comp *c)
{
    if (!c->logQueue || !PyList_Check(c->logQueue)) return;
    Py_ssize_t n = PyList_Size(c->logQueue);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = PyList_GetItem(c->logQueue, i);
        long status = 0;
        const char *category = NULL, *msg = NULL;
        if (PyTuple_Check(item) && PyTuple_Size(item) == 3) {
            status = PyLong_AsLong(PyTuple_GetItem(item, 0));
            PyObject *cat = PyTuple_GetItem(item, 1);
            if (cat && PyUnicode_Check(cat)) category = PyUnicode_AsUTF8(cat);
            PyObject *m = PyTuple_GetItem(item, 2);
            if (m && PyUnicode_Check(m)) msg = PyUnicode_AsUTF8(m);
        }
        if (PyErr_Occurred()) PyErr_Clear();
        if (status < fmi2OK || status > fmi2Pending) status = fmi2Error;
        emit(c, (fmi2Status)status, category, msg ? msg : "(unreadable log message)");
    }
    PyList_SetSlice(c->logQueue, 0, n, NULL);
}

/* Log the pending Python exception with its traceback (one line, its message, when brief);
 * GIL held. */
static void log_exception_as(const Comp *c, const char *where, int brief)
{
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    if (!type) return;
    PyErr_NormalizeException(&type, &value, &tb);
    int interrupted = PyErr_GivenExceptionMatches(type, PyExc_KeyboardInterrupt);
    PyObject *text = NULL;
    PyObject *mod = brief ? NULL : PyImport_ImportModule("traceback");
    if (mod) {
        PyObject *lines = PyObject_CallMethod(mod, "format_exception", "OOO", type,
                                              value ? value : Py_None, tb ? tb : Py_None);
        if (lines) {
            PyObject *empty = PyUnicode_FromString("");
            if (empty) text = PyUnicode_Join(empty, lines);
            Py_XDECREF(empty);
            Py_DECREF(lines);
        }
        Py_DECREF(mod);
    }
    if (!text && value) text = PyObject_Str(value);
    PyErr_Clear();
    const char *s = text ? PyUnicode_AsUTF8(text) : NULL;
    PyErr_Clear();
    if (brief)
        logf_(c, fmi2Error, "logStatusError", "%s: %s", where, s ? s : "(no message)");
    else
        logf_(c, fmi2Error, "logStatusError", "%s: Python exception\n%s", where,
              s ? s : "(no message)");
    Py_XDECREF(text);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    /* give a Ctrl-C back to a Python host instead of swallowing it */
    if (interrupted) PyErr_SetInterrupt();
}

static void log_exception(const Comp *c, const char *where) { log_exception_as(c, where, 0); }

/* ------------------------------------------------------------------------------------------ */
/* interpreter                                                                                */

/* Start CPython when the host is not a Python process; returns 0 or fills err. The FMU's
 * binary has put the recorded libpython into the global scope (or checked that the host's
 * runtime is of the FMU's version). Under the process-wide guard: whichever FMU and thread
 * comes first starts it, once. */
static int ensure_python(const char *resources, char *err, size_t nerr)
{
    afcafl_guard_lock();
    if (Py_IsInitialized()) {
        afcafl_guard_unlock();
        return 0;
    }
    char *exe = python_record(resources, "executable");
    PyConfig config;
    PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0;
    config.parse_argv = 0;
    config.buffered_stdio = 0;
    PyStatus st = PyStatus_Ok();
    if (exe) {
        /* the build environment's interpreter: sys.prefix and site-packages follow from it */
        st = PyConfig_SetBytesString(&config, &config.executable, exe);
        if (!PyStatus_Exception(st))
            st = PyConfig_SetBytesString(&config, &config.program_name, exe);
    }
    if (!PyStatus_Exception(st)) st = Py_InitializeFromConfig(&config);
    PyConfig_Clear(&config);
    if (PyStatus_Exception(st)) {
        snprintf(err, nerr, "cannot start the Python interpreter %s: %s",
                 exe ? exe : "(none recorded)", st.err_msg ? st.err_msg : "unknown error");
        free(exe);
        afcafl_guard_unlock();
        return -1;
    }
    free(exe);
    PyEval_SaveThread(); /* release the GIL; every call takes it with PyGILState_Ensure */
    afcafl_guard_unlock();
    return 0;
}

/* ------------------------------------------------------------------------------------------ */
/* calls into the slave                                                                       */

static int get_views(Comp *c)
{
    PyObject *bufs = PyObject_CallMethod(c->slave, "_fmi_buffers", NULL);
    if (!bufs) return -1;
    if (!PyTuple_Check(bufs) || PyTuple_Size(bufs) != 4) {
        Py_DECREF(bufs);
        PyErr_SetString(PyExc_TypeError, "_fmi_buffers must return 4 buffers");
        return -1;
    }
    const Py_ssize_t itemsize[4] = {sizeof(double), sizeof(fmi2Integer), 1, 1};
    for (int i = 0; i < 4; i++) {
        if (PyObject_GetBuffer(PyTuple_GetItem(bufs, i), &c->views[i],
                               PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
            Py_DECREF(bufs);
            return -1;
        }
        c->nViews = i + 1;
        if (c->views[i].itemsize != itemsize[i]) {
            Py_DECREF(bufs);
            PyErr_Format(PyExc_TypeError, "buffer %d has item size %zd, expected %zd", i,
                         c->views[i].itemsize, itemsize[i]);
            return -1;
        }
    }
    Py_DECREF(bufs);
    return 0;
}

#define N_REAL(c) ((size_t)((c)->views[0].len / (Py_ssize_t)sizeof(double)))
#define N_INT(c) ((size_t)((c)->views[1].len / (Py_ssize_t)sizeof(fmi2Integer)))
#define REALS(c) ((double *)(c)->views[0].buf)
#define INTS(c) ((fmi2Integer *)(c)->views[1].buf)
#define REAL_ACCESS(c) ((unsigned char *)(c)->views[2].buf)
#define INT_ACCESS(c) ((unsigned char *)(c)->views[3].buf)

/* Map a Python return value onto a status; NULL means an exception escaped the framework. */
static fmi2Status to_status(Comp *c, PyObject *r, const char *where)
{
    fmi2Status s;
    if (!r) {
        log_exception(c, where);
        s = fmi2Error;
    } else {
        long v = PyLong_Check(r) ? PyLong_AsLong(r) : -1;
        if (PyErr_Occurred()) PyErr_Clear();
        if (v < fmi2OK || v > fmi2Fatal) {
            LOG_ERROR(c, "%s: the slave returned %s instead of a status", where,
                      Py_TYPE(r)->tp_name);
            s = fmi2Error;
        } else {
            s = (fmi2Status)v;
        }
        Py_DECREF(r);
    }
    drain_log(c);
    return s;
}

/* Call a method returning a status, GIL taken here. args may be NULL; it is consumed. */
static fmi2Status call(Comp *c, const char *method, PyObject *args)
{
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = NULL;
    PyObject *fn = PyObject_GetAttrString(c->slave, method);
    if (fn) {
        r = args ? PyObject_CallObject(fn, args) : PyObject_CallNoArgs(fn);
        Py_DECREF(fn);
    }
    Py_XDECREF(args);
    fmi2Status s = to_status(c, r, method);
    PyGILState_Release(g);
    return s;
}

/* The same for a hot method, bound once into *slot (released with the instance), called
 * with (t, h) or, when with_times is 0, without arguments. */
static fmi2Status call_cached(Comp *c, PyObject **slot, const char *method, int with_times,
                              double t, double h)
{
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = NULL;
    if (!*slot) *slot = PyObject_GetAttrString(c->slave, method);
    if (*slot) {
        if (!with_times) {
            r = PyObject_CallNoArgs(*slot);
        } else {
            PyObject *args = Py_BuildValue("(dd)", t, h);
            if (args) r = PyObject_CallObject(*slot, args);
            Py_XDECREF(args);
        }
    }
    fmi2Status s = to_status(c, r, method);
    PyGILState_Release(g);
    return s;
}

static fmi2Status refresh(Comp *c)
{
    if (!c->dirty && !c->dirtyInputs) return fmi2OK;
    fmi2Status s = call_cached(c, &c->refreshFn, "_fmi_refresh", 0, 0.0, 0.0);
    if (s <= fmi2Warning) c->dirty = c->dirtyInputs = 0;
    return s;
}

/* refresh unless only inputs changed and none of these Reals depends on them */
static fmi2Status refresh_for(Comp *c, const fmi2ValueReference vr[], size_t nvr)
{
    if (!c->dirty) {
        if (!c->dirtyInputs) return fmi2OK;
        const unsigned char *access = REAL_ACCESS(c);
        size_t i = 0;
        while (i < nvr && (access[vr[i]] & NO_FEEDTHROUGH)) i++;
        if (i == nvr) return fmi2OK;
    }
    return refresh(c);
}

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
    }
    return "unknown";
}

static int allowed(Comp *c, const char *fn, int states)
{
    if (c->state & states) return 1;
    LOG_ERROR(c, "%s is not allowed in state '%s'", fn, state_name(c->state));
    return 0;
}

static fmi2Status fail(Comp *c, fmi2Status s)
{
    if (s >= fmi2Error) c->state = ST_ERROR;
    return s;
}

static void describe_vr(Comp *c, const char *kind, fmi2ValueReference vr, char *out, size_t n)
{
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = PyObject_CallMethod(c->slave, "_fmi_describe", "sI", kind, (unsigned)vr);
    const char *s = r && PyUnicode_Check(r) ? PyUnicode_AsUTF8(r) : NULL;
    snprintf(out, n, "%s", s ? s : "?");
    if (PyErr_Occurred()) PyErr_Clear();
    Py_XDECREF(r);
    PyGILState_Release(g);
}

static int set_bit_for_state(State s)
{
    switch (s) {
    case ST_INSTANTIATED: return SET_INSTANTIATED;
    case ST_INIT: return SET_INIT;
    case ST_STEP: return SET_STEP;
    default: return 0;
    }
}

/* Check that every value reference exists and may be set now; log the first that does not. */
static int check_set(Comp *c, const char *fn, const char *kind, const fmi2ValueReference vr[],
                     size_t nvr, size_t count, const unsigned char *access)
{
    int bit = set_bit_for_state(c->state);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= count) {
            LOG_ERROR(c, "%s: no %s variable has value reference %u", fn, kind, vr[i]);
            return 0;
        }
        if (!(access[vr[i]] & bit)) {
            char name[256];
            describe_vr(c, kind, vr[i], name, sizeof name);
            LOG_ERROR(c, "%s: %s may not be set in state '%s'", fn, name,
                      state_name(c->state));
            return 0;
        }
    }
    return 1;
}

static int check_get(Comp *c, const char *fn, const char *kind, const fmi2ValueReference vr[],
                     size_t nvr, size_t count)
{
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= count) {
            LOG_ERROR(c, "%s: no %s variable has value reference %u", fn, kind, vr[i]);
            return 0;
        }
    }
    return 1;
}

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *l = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; l && i < nvr; i++)
        PyList_SET_ITEM(l, (Py_ssize_t)i, PyLong_FromUnsignedLong(vr[i]));
    return l;
}

#define COMP(c) ((Comp *)(c))
#define CHECK_COMP(c)                                                                         \
    do {                                                                                      \
        if (!(c)) return fmi2Error;                                                           \
    } while (0)
#define CHECK_ARRAY(c, fn, arr, n)                                                            \
    do {                                                                                      \
        if ((n) > 0 && !(arr)) {                                                              \
            LOG_ERROR(COMP(c), "%s: %s is NULL", fn, #arr);                                   \
            return fmi2Error;                                                                 \
        }                                                                                     \
    } while (0)

/* ------------------------------------------------------------------------------------------ */
/* FMI 2.0 API                                                                                */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static void free_comp(Comp *c)
{
    if (!c) return;
    if (c->slave || c->nViews || c->logQueue || c->strings || c->refreshFn || c->doStepFn) {
        PyGILState_STATE g = PyGILState_Ensure();
        for (int i = 0; i < c->nViews; i++) PyBuffer_Release(&c->views[i]);
        Py_XDECREF(c->strings);
        Py_XDECREF(c->logQueue);
        Py_XDECREF(c->refreshFn);
        Py_XDECREF(c->doStepFn);
        Py_XDECREF(c->slave);
        PyGILState_Release(g);
    }
    for (int i = 0; i < c->nCategories; i++) free(c->categories[i]);
    free(c->categories);
    free(c->instanceName);
    free(c->guid);
    free(c);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Comp *c = calloc(1, sizeof(Comp));
    if (!c) return NULL;
    c->instanceName = strdup(instanceName ? instanceName : "");
    c->guid = strdup(fmuGUID ? fmuGUID : "");
    if (functions) c->cb = *functions;
    c->loggingOn = loggingOn == fmi2True;
    c->state = ST_INSTANTIATED;
    c->dirty = 1;
    if (!functions || !functions->logger) {
        /* FMI 2.0 requires a logger; without one no error could be reported */
        free_comp(c);
        return NULL;
    }
    if (!instanceName || !*instanceName) {
        LOG_ERROR(c, "fmi2Instantiate: instanceName must not be empty");
        free_comp(c);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        LOG_ERROR(c, "fmi2Instantiate: this FMU supports Co-Simulation only");
        free_comp(c);
        return NULL;
    }
    if (!c->guid || !*c->guid) {
        LOG_ERROR(c, "fmi2Instantiate: fmuGUID is empty; pass the guid of modelDescription.xml");
        free_comp(c);
        return NULL;
    }
    char *resources = file_uri_to_path(fmuResourceLocation);
    char err[1024] = {0};
    if (!resources || ensure_python(resources, err, sizeof err) != 0) {
        LOG_ERROR(c, "fmi2Instantiate: %s", resources ? err : "fmuResourceLocation must be a "
                  "file URI of this machine (file:///...)");
        free(resources);
        free_comp(c);
        return NULL;
    }

    PyGILState_STATE g = PyGILState_Ensure();
    int ok = 0;
    char bootstrap[4200];
    snprintf(bootstrap, sizeof bootstrap, "%s/fmu_bootstrap.py", resources);
    /* import resources/fmu_bootstrap.py under a private name; it loads the slave in isolation */
    PyObject *util = PyImport_ImportModule("importlib.util");
    PyObject *spec = NULL, *mod = NULL, *slave = NULL;
    if (util) spec = PyObject_CallMethod(util, "spec_from_file_location", "ss",
                                         "_afcafl_fmu_bootstrap", bootstrap);
    if (spec && spec != Py_None) mod = PyObject_CallMethod(util, "module_from_spec", "O", spec);
    if (mod) {
        PyObject *loader = PyObject_GetAttrString(spec, "loader");
        PyObject *r = loader ? PyObject_CallMethod(loader, "exec_module", "O", mod) : NULL;
        Py_XDECREF(r);
        Py_XDECREF(loader);
        if (r) {
            PyObject *logq = PyList_New(0);
            c->logQueue = logq;
            slave = PyObject_CallMethod(mod, "instantiate", "ssssiiO", c->instanceName,
                                        resources, fmuResourceLocation,
                                        fmuGUID ? fmuGUID : "", visible == fmi2True,
                                        c->loggingOn, logq);
        }
    }
    if (!PyErr_Occurred() && spec == Py_None)
        PyErr_Format(PyExc_FileNotFoundError, "%s not found", bootstrap);
    if (slave && slave != Py_None) {
        c->slave = slave;
        slave = NULL;
        if (get_views(c) == 0) {
            ok = 1;
            PyObject *eager = PyObject_GetAttrString(c->slave, "EAGER_OUTPUTS");
            c->eagerOutputs = eager && PyObject_IsTrue(eager) == 1;
            Py_XDECREF(eager);
            PyErr_Clear();  /* no such attribute: not eager */
        }
    }
    if (!ok) {
        if (PyErr_Occurred()) log_exception(c, "fmi2Instantiate");
        drain_log(c);
        LOG_ERROR(c, "fmi2Instantiate: the model could not be instantiated (resources: %s)",
                  resources);
    } else {
        drain_log(c);
    }
    Py_XDECREF(slave);
    Py_XDECREF(mod);
    Py_XDECREF(spec);
    Py_XDECREF(util);
    PyGILState_Release(g);
    free(resources);
    if (!ok) {
        free_comp(c);
        return NULL;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c) free_comp(COMP(c));
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    CHECK_ARRAY(c, "fmi2SetDebugLogging", categories, nCategories);
    if (nCategories) { /* the slave knows its categories (those of the model description) */
        PyGILState_STATE g = PyGILState_Ensure();
        PyObject *names = PyList_New((Py_ssize_t)nCategories);
        for (size_t i = 0; names && i < nCategories; i++)
            PyList_SET_ITEM(names, (Py_ssize_t)i,
                            PyUnicode_FromString(categories[i] ? categories[i] : ""));
        PyObject *args = names ? PyTuple_Pack(1, names) : NULL;
        Py_XDECREF(names);
        PyGILState_Release(g);
        if (call(m, "_fmi_check_categories", args) > fmi2Warning) return fmi2Error;
    }
    for (int i = 0; i < m->nCategories; i++) free(m->categories[i]);
    free(m->categories);
    m->categories = NULL;
    m->nCategories = 0;
    m->loggingOn = loggingOn == fmi2True;
    if (nCategories) {
        m->categories = calloc(nCategories, sizeof(char *));
        if (!m->categories) return fmi2Error;
        for (size_t i = 0; i < nCategories; i++) m->categories[i] = strdup(categories[i]);
        m->nCategories = (int)nCategories;
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime)) ||
        (toleranceDefined && !(tolerance > 0))) {
        LOG_ERROR(m, "fmi2SetupExperiment: invalid arguments (start %g, stop %g, tolerance %g)",
                  startTime, stopTimeDefined ? stopTime : NAN,
                  toleranceDefined ? tolerance : NAN);
        return fmi2Error;
    }
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *stop = stopTimeDefined ? PyFloat_FromDouble(stopTime) : Py_NewRef(Py_None);
    PyObject *tol = toleranceDefined ? PyFloat_FromDouble(tolerance) : Py_NewRef(Py_None);
    PyObject *args = Py_BuildValue("(dNN)", startTime, stop, tol);
    PyGILState_Release(g);
    fmi2Status s = call(m, "_fmi_setup_experiment", args);
    if (s <= fmi2Warning) m->time = startTime;
    return s;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    fmi2Status s = call(m, "_fmi_enter_initialization", NULL);
    m->dirty = 1;
    if (s <= fmi2Warning) m->state = ST_INIT;
    return fail(m, s);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    fmi2Status s = call(m, "_fmi_exit_initialization", NULL);
    m->dirty = 1;
    if (s <= fmi2Warning) m->state = ST_STEP;
    return fail(m, s);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2Terminate", ST_STEP | ST_STEP_FAILED)) return fmi2Error;
    fmi2Status s = call(m, "_fmi_terminate", NULL);
    if (s <= fmi2Warning) m->state = ST_TERMINATED;
    return fail(m, s);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    fmi2Status s = call(m, "_fmi_reset", NULL);
    m->dirty = 1;
    m->time = 0.0;
    if (s <= fmi2Warning) m->state = ST_INSTANTIATED;
    return fail(m, s);
}

/* --- values --------------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2GetReal", ST_GET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetReal", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetReal", value, nvr);
    if (!check_get(m, "fmi2GetReal", "Real", vr, nvr, N_REAL(m))) return fmi2Error;
    fmi2Status s = fmi2OK;
    if (m->state != ST_ERROR) {
        s = refresh_for(m, vr, nvr);
        if (s > fmi2Warning) return fail(m, s);
    }
    const double *r = REALS(m);
    for (size_t i = 0; i < nvr; i++) value[i] = r[vr[i]];
    return s;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2GetInteger", ST_GET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetInteger", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetInteger", value, nvr);
    if (!check_get(m, "fmi2GetInteger", "Integer", vr, nvr, N_INT(m))) return fmi2Error;
    fmi2Status s = fmi2OK;
    if (m->state != ST_ERROR) {
        s = refresh(m);
        if (s > fmi2Warning) return fail(m, s);
    }
    const fmi2Integer *r = INTS(m);
    for (size_t i = 0; i < nvr; i++) value[i] = r[vr[i]];
    return s;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2SetReal", ST_SET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SetReal", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetReal", value, nvr);
    if (!check_set(m, "fmi2SetReal", "Real", vr, nvr, N_REAL(m), REAL_ACCESS(m)))
        return fmi2Error;
    double *r = REALS(m);
    const unsigned char *access = REAL_ACCESS(m);
    for (size_t i = 0; i < nvr; i++) {
        if (r[vr[i]] != value[i] || isnan(value[i])) {
            r[vr[i]] = value[i];
            /* in step mode an input stales the feedthrough outputs alone; anything else
             * (and anything in initialization) stales everything */
            if (m->state == ST_STEP && (access[vr[i]] & IS_INPUT)) m->dirtyInputs = 1;
            else m->dirty = 1;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2SetInteger", ST_SET)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SetInteger", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetInteger", value, nvr);
    if (!check_set(m, "fmi2SetInteger", "Integer", vr, nvr, N_INT(m), INT_ACCESS(m)))
        return fmi2Error;
    fmi2Integer *r = INTS(m);
    for (size_t i = 0; i < nvr; i++) {
        if (r[vr[i]] != value[i]) {
            r[vr[i]] = value[i];
            m->dirty = 1;
        }
    }
    return fmi2OK;
}

/* Booleans and strings are few and rare: they go through Python. */
static fmi2Status get_py(Comp *c, const char *fn, const char *kind, const fmi2ValueReference vr[],
                         size_t nvr, void *out)
{
    if (!allowed(c, fn, ST_GET)) return fmi2Error;
    if (c->state != ST_ERROR) {
        fmi2Status s = refresh(c);
        if (s > fmi2Warning) return fail(c, s);
    }
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status s = fmi2OK;
    PyObject *r = PyObject_CallMethod(c->slave, "_fmi_get", "sN", kind, vr_list(vr, nvr));
    if (!r || !PyList_Check(r) || PyList_Size(r) != (Py_ssize_t)nvr) {
        if (PyErr_Occurred()) log_exception(c, fn);
        drain_log(c);
        Py_XDECREF(r);
        PyGILState_Release(g);
        return fmi2Error;
    }
    if (strcmp(kind, "String") == 0) {
        Py_XDECREF(c->strings);
        c->strings = r; /* keeps the UTF-8 buffers alive until the next call */
        for (size_t i = 0; i < nvr; i++) {
            const char *str = PyUnicode_AsUTF8(PyList_GetItem(r, (Py_ssize_t)i));
            ((fmi2String *)out)[i] = str ? str : "";
        }
    } else {
        for (size_t i = 0; i < nvr; i++)
            ((fmi2Boolean *)out)[i] = PyObject_IsTrue(PyList_GetItem(r, (Py_ssize_t)i)) == 1;
        Py_DECREF(r);
    }
    if (PyErr_Occurred()) {
        log_exception(c, fn);
        s = fmi2Error;
    }
    drain_log(c);
    PyGILState_Release(g);
    return s;
}

static fmi2Status set_py(Comp *c, const char *fn, const char *kind, const fmi2ValueReference vr[],
                         size_t nvr, const void *in)
{
    if (!allowed(c, fn, ST_SET)) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; values && i < nvr; i++) {
        PyObject *v;
        if (strcmp(kind, "String") == 0) {
            const char *s = ((const fmi2String *)in)[i];
            v = PyUnicode_DecodeUTF8(s ? s : "", (Py_ssize_t)strlen(s ? s : ""), "replace");
        } else {
            v = PyBool_FromLong(((const fmi2Boolean *)in)[i] != fmi2False);
        }
        PyList_SET_ITEM(values, (Py_ssize_t)i, v);
    }
    PyObject *args = Py_BuildValue("(sNNi)", kind, vr_list(vr, nvr), values,
                                   set_bit_for_state(c->state));
    PyGILState_Release(g);
    fmi2Status s = call(c, "_fmi_set", args);
    c->dirty = 1;
    return s;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2GetBoolean", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetBoolean", value, nvr);
    return get_py(COMP(c), "fmi2GetBoolean", "Boolean", vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2GetString", vr, nvr);
    CHECK_ARRAY(c, "fmi2GetString", value, nvr);
    return get_py(COMP(c), "fmi2GetString", "String", vr, nvr, (void *)value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2SetBoolean", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetBoolean", value, nvr);
    return set_py(COMP(c), "fmi2SetBoolean", "Boolean", vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    CHECK_COMP(c);
    CHECK_ARRAY(c, "fmi2SetString", vr, nvr);
    CHECK_ARRAY(c, "fmi2SetString", value, nvr);
    return set_py(COMP(c), "fmi2SetString", "String", vr, nvr, value);
}

/* --- stepping ------------------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK_COMP(c);
    Comp *m = COMP(c);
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
    fmi2Status s = call_cached(m, &m->doStepFn, "_fmi_do_step", 1, currentCommunicationPoint,
                               communicationStepSize);
    /* an eager slave's outputs are those of the new state and the inputs held */
    m->dirty = !(m->eagerOutputs && s <= fmi2Warning);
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
    LOG_ERROR(COMP(c), "fmi2CancelStep: doStep never runs asynchronously here");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    CHECK_COMP(c);
    (void)s;
    (void)value;
    LOG_ERROR(COMP(c), "fmi2GetStatus: no asynchronous step can be pending");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK_COMP(c);
    if (s == fmi2LastSuccessfulTime && value) {
        *value = COMP(c)->time;
        return fmi2OK;
    }
    LOG_ERROR(COMP(c), "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    CHECK_COMP(c);
    (void)s;
    (void)value;
    LOG_ERROR(COMP(c), "fmi2GetIntegerStatus: no integer status is available");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    CHECK_COMP(c);
    if (s == fmi2Terminated && value) {
        *value = COMP(c)->state == ST_STEP_FAILED ? fmi2True : fmi2False;
        return fmi2OK;
    }
    LOG_ERROR(COMP(c), "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    CHECK_COMP(c);
    (void)s;
    (void)value;
    LOG_ERROR(COMP(c), "fmi2GetStringStatus: no string status is available");
    return fmi2Discard;
}

/* --- FMU state ------------------------------------------------------------------------------ */

/* The FMU states alive in the process: a pointer a host hands back is looked up here before
 * it is read, so a freed, foreign or made-up pointer is refused rather than dereferenced. */
static SavedState *g_states;
static pthread_mutex_t g_states_lock = PTHREAD_MUTEX_INITIALIZER;

static SavedState *new_saved(const Comp *m)
{
    SavedState *st = calloc(1, sizeof *st);
    if (!st) return NULL;
    st->owner = strdup(m->guid);
    st->magic = STATE_MAGIC;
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

static void free_saved(SavedState *st)
{
    if (!st) return;
    pthread_mutex_lock(&g_states_lock);
    for (SavedState **p = &g_states; *p; p = &(*p)->next) {
        if (*p == st) {
            *p = st->next;
            break;
        }
    }
    pthread_mutex_unlock(&g_states_lock);
    st->magic = 0;
    PyGILState_STATE g = PyGILState_Ensure();
    Py_XDECREF(st->py);
    Py_XDECREF(st->bytes);
    PyGILState_Release(g);
    free(st->owner);
    free(st);
}

static SavedState *as_saved(Comp *m, fmi2FMUstate s, const char *fn)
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

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    if (!allowed(m, "fmi2GetFMUstate", ST_ANY & ~ST_ERROR)) return fmi2Error;
    CHECK_ARRAY(c, "fmi2GetFMUstate", FMUstate, 1);
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *py = PyObject_CallMethod(m->slave, "_fmi_get_state", NULL);
    if (!py) log_exception(m, "fmi2GetFMUstate");
    drain_log(m);
    PyGILState_Release(g);
    if (!py) return fmi2Error;
    SavedState *st = *FMUstate ? as_saved(m, *FMUstate, "fmi2GetFMUstate") : NULL;
    if (*FMUstate && !st) {
        g = PyGILState_Ensure();
        Py_DECREF(py);
        PyGILState_Release(g);
        return fmi2Error;
    }
    if (!st) {
        st = new_saved(m);
        if (!st) return fmi2Error;
    } else {
        g = PyGILState_Ensure();
        Py_CLEAR(st->py);
        Py_CLEAR(st->bytes);
        PyGILState_Release(g);
    }
    st->py = py;
    st->state = m->state;
    st->time = m->time;
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    SavedState *st = as_saved(m, FMUstate, "fmi2SetFMUstate");
    if (!st) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    Py_INCREF(st->py);
    PyObject *args = PyTuple_Pack(1, st->py);
    Py_DECREF(st->py);
    PyGILState_Release(g);
    fmi2Status s = call(m, "_fmi_set_state", args);
    if (s <= fmi2Warning) {
        m->state = st->state;
        m->time = st->time;
        m->dirty = 1;
    }
    return fail(m, s);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK_COMP(c);
    if (!FMUstate || !*FMUstate) return fmi2OK;
    SavedState *st = as_saved(COMP(c), *FMUstate, "fmi2FreeFMUstate");
    if (!st) return fmi2Error;
    free_saved(st);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Header of a serialized state: magic, version, C state, time, then the slave's bytes. */
typedef struct {
    unsigned magic, version, state, reserved;
    double time;
} SerHeader;

static PyObject *serialized(Comp *m, SavedState *st)
{
    if (st->bytes) return st->bytes;
    PyObject *b = PyObject_CallMethod(m->slave, "_fmi_serialize", "O", st->py);
    if (b && !PyBytes_Check(b)) {
        Py_DECREF(b);
        b = NULL;
        PyErr_SetString(PyExc_TypeError, "_fmi_serialize must return bytes");
    }
    st->bytes = b;
    return b;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    SavedState *st = as_saved(m, FMUstate, "fmi2SerializedFMUstateSize");
    if (!st || !size) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *b = serialized(m, st);
    if (!b) log_exception(m, "fmi2SerializedFMUstateSize");
    drain_log(m);
    if (b) *size = sizeof(SerHeader) + (size_t)PyBytes_Size(b);
    PyGILState_Release(g);
    return b ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    SavedState *st = as_saved(m, FMUstate, "fmi2SerializeFMUstate");
    if (!st) return fmi2Error;
    CHECK_ARRAY(c, "fmi2SerializeFMUstate", serializedState, size);
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status s = fmi2OK;
    PyObject *b = serialized(m, st);
    if (!b) {
        log_exception(m, "fmi2SerializeFMUstate");
        s = fmi2Error;
    } else if (size != sizeof(SerHeader) + (size_t)PyBytes_Size(b)) {
        LOG_ERROR(m, "fmi2SerializeFMUstate: size %zu does not match "
                     "fmi2SerializedFMUstateSize (%zu)",
                  size, sizeof(SerHeader) + (size_t)PyBytes_Size(b));
        s = fmi2Error;
    } else {
        SerHeader h = {STATE_MAGIC, SER_VERSION, (unsigned)st->state, 0, st->time};
        memcpy(serializedState, &h, sizeof h);
        memcpy(serializedState + sizeof h, PyBytes_AsString(b), (size_t)PyBytes_Size(b));
    }
    drain_log(m);
    PyGILState_Release(g);
    return s;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    CHECK_COMP(c);
    Comp *m = COMP(c);
    CHECK_ARRAY(c, "fmi2DeSerializeFMUstate", serializedState, size);
    CHECK_ARRAY(c, "fmi2DeSerializeFMUstate", FMUstate, 1);
    SerHeader h;
    if (size < sizeof h) {
        LOG_ERROR(m, "fmi2DeSerializeFMUstate: %zu bytes are too few for a state", size);
        return fmi2Error;
    }
    memcpy(&h, serializedState, sizeof h);
    if (h.magic != STATE_MAGIC || h.version != SER_VERSION || !(h.state & ST_ANY)) {
        LOG_ERROR(m, "fmi2DeSerializeFMUstate: not a serialized state of this FMU");
        return fmi2Error;
    }
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *py = PyObject_CallMethod(m->slave, "_fmi_deserialize", "y#",
                                       serializedState + sizeof h,
                                       (Py_ssize_t)(size - sizeof h));
    if (!py) log_exception_as(m, "fmi2DeSerializeFMUstate", 1); /* the reason, one line */
    drain_log(m);
    PyGILState_Release(g);
    if (!py) return fmi2Error;
    if (*FMUstate) fmi2FreeFMUstate(c, FMUstate);
    SavedState *st = new_saved(m);
    if (!st) return fmi2Error;
    st->state = (State)h.state;
    st->time = h.time;
    st->py = py;
    *FMUstate = st;
    return fmi2OK;
}

/* --- not provided --------------------------------------------------------------------------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown,
        (void)dvUnknown;
    CHECK_COMP(c);
    LOG_ERROR(COMP(c), "fmi2GetDirectionalDerivative: providesDirectionalDerivative is false");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK_COMP(c);
    LOG_ERROR(COMP(c), "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    CHECK_COMP(c);
    LOG_ERROR(COMP(c), "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
    return fmi2Error;
}
