/* The master's stepping loop in C (harness/engine/master.py, Master._run_c): the
 * communication points of a run through the FMUs' own fmi2DoStep, fmi2GetReal and fmi2SetReal
 * (function pointers from the binaries fmpy loaded; an FMI 3.0 instance's fmi3DoStep,
 * fmi3GetFloat64 and fmi3SetFloat64 on whole arrays), from a plan the Python master computes:
 *
 *   loop_plan(plan) -> capsule       plan: a dict (master.py's _c_plan says what it holds)
 *   loop_run(capsule, k_from, k_to, rows, row, watch) -> (code, k, row, detail)
 *       the points k_from .. k_to - 1 (0 is initialization: recorded and watched, not
 *       stepped); the recorded rows (time, then the recorded values) go into the float64
 *       array rows from row on, the watched values of point k into row k - k_from of watch.
 *       code 0: every point done (k = k_to); 1: an FMI call returned more than fmi2Warning at
 *       point k, detail (instance, function, status); 2: the algebraic loop was not solved at
 *       point k, detail the residual; 3: a recorded value is not finite at point k (its row
 *       written); 4: the guard stopped at point k (the watched tip is at or near the bound):
 *       the row of point k is at `row` even when k is not a recording point (not counted).
 *       The GIL is released while the loop runs (taken back for the inverse Jacobian).
 *   loop_state(capsule) -> (iterations, residual evaluations, jinv or None, tear history,
 *       what each source wrote last)
 *
 * Every operation is the Python loop's, in its order: the same FMI calls with the same values,
 * the loop solver of broyden.h, the arm's sources as harness/experiment/native/sources.c
 * computes them (the engine knows only what a source reads and writes), so the same doubles.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>

#include "broyden.h"
#include "../experiment/native/sources.h"

PyObject *afcafl_list_of(const double *v, Py_ssize_t n);  /* _fmi_calls.c */

typedef int (*RealFn)(void *, const unsigned int *, size_t, double *);
typedef int (*DoStepFn)(void *, double, double, int);
/* FMI 3.0's: the values' count after the value references; fmi3Boolean is C's bool */
typedef int (*Float64Fn)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*DoStep3Fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {
    void *component;
    int fmi3;                 /* which of the two sets of functions it has */
    DoStepFn step; RealFn get, set;
    DoStep3Fn step3; Float64Fn get3, set3;
} Inst;
/* n variables of one instance, at positions pos of a transfer's values: their nvr value
 * references give the nbuf values of buf, variable i at buf[at[i]] (at NULL: at i; an FMI
 * 3.0 instance's arrays hold several, and a port that sets names each once) */
typedef struct {
    int inst; size_t n, nvr, nbuf;
    unsigned int *vr; Py_ssize_t *pos, *at; double *buf;
} Port;
typedef struct { Py_ssize_t nget, nset, width; Port *get, *set; double *values; } Transfer;

enum { OP_TRANSFER = 0, OP_SOURCE = 1 };
enum { LOOSE = 0, JACOBI = 1, STRONG = 2 };
typedef struct {
    NativeSource native;      /* what it computes (harness/experiment/native/sources.c) */
    Py_ssize_t read, write;   /* transfers: read -1 when the source reads nothing */
    Py_ssize_t n;             /* values written */
    double last[SOURCE_MAX_VALUES];
    int have_last;
} Source;

typedef struct {
    Py_ssize_t ninst, ntr, npass, nsi, nsrc, nout;
    Inst *inst;
    Transfer *tr;
    int coupling;
    int *pass_op;
    Py_ssize_t *pass_index, *si_into, *si_out, *outside;
    Py_ssize_t jacobi, inside;
    Source *src;
    /* strong coupling: the tears */
    Py_ssize_t ntear, write_tears, read_tear_sources, read_tears;
    double tol;
    long max_it;
    PyObject *invert;
    double *J, *hist, *u, *r, *work, *shifted, *rs, *columns;
    int have_j, nhist;
    long iterations, evaluations;
    /* recording and watching */
    Py_ssize_t record, nrec, watch, nwatch;
    long record_every, last_point;
    int guard[4];
    double bound;
    int has_guard;
    double h;
    /* the failure of the current run call */
    int fail_inst, fail_status;
    const char *fail_function;
    PyThreadState *released;
    PyObject *arena;  /* a list of the plan's allocations (bytearrays) */
} Loop;

/* --- memory: zeroed blocks owned by the loop ---------------------------------------------- */

static void *alloc(Loop *L, size_t size)
{
    PyObject *b = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)(size ? size : 1));
    if (!b) return NULL;
    if (PyList_Append(L->arena, b) < 0) { Py_DECREF(b); return NULL; }
    Py_DECREF(b);
    memset(PyByteArray_AS_STRING(b), 0, size ? size : 1);
    return PyByteArray_AS_STRING(b);
}

/* --- FMI calls ---------------------------------------------------------------------------- */

static int failed(Loop *L, int inst, const char *function, int status)
{
    L->fail_inst = inst;
    L->fail_function = function;
    L->fail_status = status;
    return -1;
}

static int gets(Loop *L, const Transfer *T)
{
    for (Py_ssize_t g = 0; g < T->nget; g++) {
        const Port *p = &T->get[g];
        const Inst *in = &L->inst[p->inst];
        int status = in->fmi3 ? in->get3(in->component, p->vr, p->nvr, p->buf, p->nbuf)
                              : in->get(in->component, p->vr, p->n, p->buf);
        if (status > 1)
            return failed(L, p->inst, in->fmi3 ? "fmi3GetFloat64" : "fmi2GetReal", status);
        for (size_t i = 0; i < p->n; i++)
            T->values[p->pos[i]] = p->buf[p->at ? (size_t)p->at[i] : i];
    }
    return 0;
}

static int sets(Loop *L, const Transfer *T)
{
    for (Py_ssize_t s = 0; s < T->nset; s++) {
        const Port *p = &T->set[s];
        const Inst *in = &L->inst[p->inst];
        for (size_t i = 0; i < p->n; i++)
            p->buf[p->at ? (size_t)p->at[i] : i] = T->values[p->pos[i]];
        int status = in->fmi3 ? in->set3(in->component, p->vr, p->nvr, p->buf, p->nbuf)
                              : in->set(in->component, p->vr, p->n, p->buf);
        if (status > 1)
            return failed(L, p->inst, in->fmi3 ? "fmi3SetFloat64" : "fmi2SetReal", status);
    }
    return 0;
}

/* one instance's doStep (FMI 3.0's results unused: these FMUs neither have events nor
 * return early, and a discarded step is its status) */
static int step_instance(Loop *L, Py_ssize_t i, double t, double h)
{
    const Inst *in = &L->inst[i];
    if (!in->fmi3) {
        int s = in->step(in->component, t, h, 1);
        return s > 1 ? failed(L, (int)i, "fmi2DoStep", s) : 0;
    }
    bool event = false, terminate = false, early = false;
    double last = t;
    int s = in->step3(in->component, t, h, true, &event, &terminate, &early, &last);
    return s > 1 ? failed(L, (int)i, "fmi3DoStep", s) : 0;
}

static int transfer(Loop *L, Py_ssize_t t)
{
    return (gets(L, &L->tr[t]) < 0 || sets(L, &L->tr[t]) < 0) ? -1 : 0;
}

/* --- sources: what they read and write around native_source_values ---------------------- */

static int apply_source(Loop *L, Source *s, long k)
{
    double values[SOURCE_MAX_VALUES];
    if (s->read >= 0 && gets(L, &L->tr[s->read]) < 0) return -1;
    native_source_values(&s->native, k, L->h, s->read >= 0 ? L->tr[s->read].values : NULL,
                         values);
    if (s->have_last) {  /* the values it wrote last: no FMI call (nan != nan: it goes) */
        int same = 1;
        for (Py_ssize_t i = 0; i < s->n; i++)
            if (values[i] != s->last[i]) { same = 0; break; }
        if (same) return 0;
    }
    Transfer *w = &L->tr[s->write];
    memcpy(w->values, values, sizeof(double) * (size_t)s->n);
    if (sets(L, w) < 0) return -1;
    memcpy(s->last, values, sizeof(double) * (size_t)s->n);
    s->have_last = 1;
    return 0;
}

static int apply_sources(Loop *L, long k)
{
    for (Py_ssize_t i = 0; i < L->nsrc; i++)
        if (apply_source(L, &L->src[i], k) < 0) return -1;
    return 0;
}

static int apply_source_instances(Loop *L)
{
    for (Py_ssize_t i = 0; i < L->nsi; i++)
        if (transfer(L, L->si_into[i]) < 0 || transfer(L, L->si_out[i]) < 0) return -1;
    return 0;
}

/* --- strong coupling: the tears solved as LoopSolver.solve does ---------------------------- */

enum { LOOP_FAILED = -2 };

static int residual(void *ctx, const double *u, double *r)
{
    Loop *L = ctx;
    Transfer *w = &L->tr[L->write_tears], *rd = &L->tr[L->read_tear_sources];
    memcpy(w->values, u, sizeof(double) * (size_t)L->ntear);
    if (sets(L, w) < 0 || transfer(L, L->inside) < 0) return -1;
    L->evaluations++;
    if (gets(L, rd) < 0) return -1;
    for (Py_ssize_t i = 0; i < L->ntear; i++) r[i] = rd->values[i] - u[i];
    return 0;
}

/* LoopSolver._start: the inverse Jacobian by forward differences, inverted by the Python
 * function the plan gives (numpy's, as the Python loop's); 0, 1 when it is singular, -1 on an
 * FMI failure, -3 on a Python error */
static int start_jacobian(Loop *L)
{
    Py_ssize_t n = L->ntear;
    double eps = 1e-7 * (1.0 + broyden_max_abs(L->u, n));
    for (Py_ssize_t k = 0; k < n; k++) {
        memcpy(L->shifted, L->u, sizeof(double) * (size_t)n);
        L->shifted[k] += eps;
        if (residual(L, L->shifted, L->rs) < 0) return -1;
        for (Py_ssize_t i = 0; i < n; i++) L->columns[k * n + i] = (L->rs[i] - L->r[i]) / eps;
    }
    PyEval_RestoreThread(L->released);
    int code = -3;
    PyObject *cols = PyList_New(n), *got = NULL;
    if (!cols) goto done;
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *c = afcafl_list_of(L->columns + k * n, n);
        if (!c) goto done;
        PyList_SET_ITEM(cols, k, c);
    }
    got = PyObject_CallOneArg(L->invert, cols);
    if (!got) goto done;
    if (got == Py_None) { code = 1; goto done; }
    if (!PyList_Check(got) || PyList_GET_SIZE(got) != n) {
        PyErr_SetString(PyExc_TypeError, "loop_run: the inverse must be a list of n rows");
        goto done;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *row = PyList_GET_ITEM(got, i);
        if (!PyList_Check(row) || PyList_GET_SIZE(row) != n) {
            PyErr_SetString(PyExc_TypeError, "loop_run: an inverse's row must have n values");
            goto done;
        }
        for (Py_ssize_t c = 0; c < n; c++) {
            L->J[i * n + c] = PyFloat_AsDouble(PyList_GET_ITEM(row, c));
            if (PyErr_Occurred()) goto done;
        }
    }
    L->have_j = 1;
    code = 0;
done:
    Py_XDECREF(cols);
    Py_XDECREF(got);
    L->released = PyEval_SaveThread();
    return code;
}

/* 0 solved; -1 FMI failure; LOOP_FAILED (L->r the residual); -3 Python error */
static int solve(Loop *L)
{
    Py_ssize_t n = L->ntear;
    double *u = L->u;
    if (L->nhist < 2) {
        if (gets(L, &L->tr[L->read_tears]) < 0) return -1;
        memcpy(u, L->tr[L->read_tears].values, sizeof(double) * (size_t)n);
    } else {  /* the last two solutions extrapolated linearly: hist[1] the last */
        for (Py_ssize_t i = 0; i < n; i++) u[i] = 2.0 * L->hist[n + i] - L->hist[i];
    }
    if (residual(L, u, L->r) < 0) return -1;
    long it = 0;
    for (;;) {
        int updated = 0;
        int code = broyden_iterate(n, L->J, &L->have_j, u, L->r, L->tol, L->max_it, &it,
                                   L->work, residual, L, &updated);
        if (code == 0) {
            L->iterations += it;
            break;
        }
        if (code < 0) return -1;
        if (code == 1) {
            int started = start_jacobian(L);
            if (started < 0) return started;
            if (started == 0) continue;
        }
        L->have_j = 0;
        return LOOP_FAILED;
    }
    if (L->nhist == 2) memcpy(L->hist, L->hist + n, sizeof(double) * (size_t)n);
    else L->nhist++;
    memcpy(L->hist + (L->nhist - 1) * n, u, sizeof(double) * (size_t)n);
    return 0;
}

/* --- one communication point's coupling (Master._couple after a step) --------------------- */

static int couple(Loop *L, long k)
{
    switch (L->coupling) {
    case LOOSE:
        for (Py_ssize_t i = 0; i < L->npass; i++) {
            int bad = L->pass_op[i] == OP_TRANSFER ? transfer(L, L->pass_index[i])
                                                   : apply_source(L, &L->src[L->pass_index[i]], k);
            if (bad < 0) return -1;
        }
        return 0;
    case JACOBI: {
        Transfer *T = &L->tr[L->jacobi];
        if (gets(L, T) < 0 || apply_sources(L, k) < 0 || apply_source_instances(L) < 0)
            return -1;
        return sets(L, T);
    }
    default:
        if (apply_sources(L, k) < 0) return -1;
        for (Py_ssize_t i = 0; i < L->nout; i++)
            if (transfer(L, L->outside[i]) < 0) return -1;
        if (!L->ntear) return transfer(L, L->inside);
        return solve(L);
    }
}

/* --- the plan ----------------------------------------------------------------------------- */

static PyObject *item(PyObject *plan, const char *key)
{
    PyObject *v = PyDict_GetItemString(plan, key);  /* borrowed */
    if (!v) PyErr_Format(PyExc_KeyError, "loop_plan: the plan has no %s", key);
    return v;
}

static int get_long(PyObject *plan, const char *key, long *out)
{
    PyObject *v = item(plan, key);
    if (!v) return -1;
    *out = PyLong_AsLong(v);
    return (*out == -1 && PyErr_Occurred()) ? -1 : 0;
}

static int get_double(PyObject *plan, const char *key, double *out)
{
    PyObject *v = item(plan, key);
    if (!v) return -1;
    *out = PyFloat_AsDouble(v);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

static int index_of(PyObject *obj, Py_ssize_t limit, Py_ssize_t *out, int allow_none)
{
    *out = PyLong_AsSsize_t(obj);
    if (*out == -1 && PyErr_Occurred()) return -1;
    if (*out < (allow_none ? -1 : 0) || *out >= limit) {
        PyErr_Format(PyExc_IndexError, "loop_plan: index %zd out of range (%zd)", *out, limit);
        return -1;
    }
    return 0;
}

/* ports: a sequence of (instance, value references, positions in the transfer's values), an
 * FMI 3.0 instance's with (..., each variable's place among the values, their count) */
static int parse_ports(Loop *L, PyObject *list, Py_ssize_t width, Port **out, Py_ssize_t *count)
{
    PyObject *seq = PySequence_Fast(list, "loop_plan: ports must be a sequence");
    if (!seq) return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    Port *ports = alloc(L, sizeof(Port) * (size_t)n);
    if (!ports) goto fail;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *inst, *vrs, *pos, *places = NULL;
        Py_ssize_t nbuf = -1;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, i), "OOO|On", &inst, &vrs, &pos,
                              &places, &nbuf))
            goto fail;
        Py_ssize_t idx;
        if (index_of(inst, L->ninst, &idx, 0) < 0) goto fail;
        Py_ssize_t m = PySequence_Size(pos), nvr = PySequence_Size(vrs);
        if (m < 0 || nvr < 0 || (places ? PySequence_Size(places) != m || nbuf < 1
                                        : nvr != m)) {
            PyErr_SetString(PyExc_ValueError, "loop_plan: a port's vrs, positions and places "
                            "differ");
            goto fail;
        }
        if (!places) nbuf = m;
        Port *p = &ports[i];
        p->inst = (int)idx;
        p->n = (size_t)m;
        p->nvr = (size_t)nvr;
        p->nbuf = (size_t)nbuf;
        p->vr = alloc(L, sizeof(unsigned int) * (size_t)nvr);
        p->pos = alloc(L, sizeof(Py_ssize_t) * (size_t)m);
        p->buf = alloc(L, sizeof(double) * (size_t)nbuf);
        p->at = places ? alloc(L, sizeof(Py_ssize_t) * (size_t)m) : NULL;
        if (!p->vr || !p->pos || !p->buf || (places && !p->at)) goto fail;
        for (Py_ssize_t j = 0; j < nvr; j++) {
            PyObject *v = PySequence_GetItem(vrs, j);
            unsigned long vr = v ? PyLong_AsUnsignedLong(v) : 0;
            Py_XDECREF(v);
            if (!v || PyErr_Occurred()) goto fail;
            p->vr[j] = (unsigned int)vr;
        }
        for (Py_ssize_t j = 0; j < m; j++) {
            PyObject *q = PySequence_GetItem(pos, j);
            PyObject *a = places ? PySequence_GetItem(places, j) : NULL;
            Py_ssize_t at = -1, in_buf = -1;
            int bad = !q || index_of(q, width, &at, 0) < 0
                      || (places && (!a || index_of(a, nbuf, &in_buf, 0) < 0));
            Py_XDECREF(q);
            Py_XDECREF(a);
            if (bad) goto fail;
            p->pos[j] = at;
            if (p->at) p->at[j] = in_buf;
        }
    }
    *out = ports;
    *count = n;
    Py_DECREF(seq);
    return 0;
fail:
    Py_DECREF(seq);
    return -1;
}

static int parse_indices(Loop *L, PyObject *plan, const char *key, Py_ssize_t limit,
                         Py_ssize_t **out, Py_ssize_t *count)
{
    PyObject *v = item(plan, key);
    if (!v) return -1;
    PyObject *seq = PySequence_Fast(v, "loop_plan: a list of indices expected");
    if (!seq) return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    *out = alloc(L, sizeof(Py_ssize_t) * (size_t)n);
    int bad = !*out;
    for (Py_ssize_t i = 0; !bad && i < n; i++)
        bad = index_of(PySequence_Fast_GET_ITEM(seq, i), limit, &(*out)[i], 0) < 0;
    Py_DECREF(seq);
    *count = n;
    return bad ? -1 : 0;
}

static int parse_source(Loop *L, PyObject *obj, Source *s)
{
    PyObject *spec, *last, *reals, *ints;
    Py_ssize_t read, write;
    int type, kind;
    if (!PyArg_ParseTuple(obj, "OnnO", &spec, &read, &write, &last)) return -1;
    if (!PyArg_ParseTuple(spec, "iiOO", &type, &kind, &reals, &ints)) return -1;
    if (read < -1 || read >= L->ntr || write < 0 || write >= L->ntr) {
        PyErr_SetString(PyExc_IndexError, "loop_plan: a source's transfer is out of range");
        return -1;
    }
    s->read = read;
    s->write = write;
    Py_ssize_t nr = PySequence_Size(reals), ni = PySequence_Size(ints);
    if (nr < 0 || ni < 0) return -1;
    if (nr > SOURCE_MAX_REALS || ni > SOURCE_MAX_INTS) {
        PyErr_SetString(PyExc_ValueError, "loop_plan: a source has too many parameters");
        return -1;
    }
    double p[SOURCE_MAX_REALS];
    long long q[SOURCE_MAX_INTS];
    for (Py_ssize_t i = 0; i < nr; i++) {
        PyObject *v = PySequence_GetItem(reals, i);
        p[i] = v ? PyFloat_AsDouble(v) : -1.0;
        Py_XDECREF(v);
    }
    for (Py_ssize_t i = 0; i < ni; i++) {
        PyObject *v = PySequence_GetItem(ints, i);
        q[i] = v ? PyLong_AsLongLong(v) : -1;
        Py_XDECREF(v);
    }
    if (PyErr_Occurred()) return -1;
    int n_values, reads_tip;
    if (native_source_init(&s->native, type, kind, p, (int)nr, q, (int)ni, &n_values,
                           &reads_tip) < 0)
        goto bad;
    s->n = n_values;
    /* a source that reads the tip has x and y first among its reads */
    if (L->tr[write].width != s->n || (reads_tip && (read < 0 || L->tr[read].width < 2)))
        goto bad;
    if (last != Py_None) {
        if (PySequence_Size(last) != s->n) goto bad;
        for (Py_ssize_t i = 0; i < s->n; i++) {
            PyObject *v = PySequence_GetItem(last, i);
            s->last[i] = v ? PyFloat_AsDouble(v) : -1.0;
            Py_XDECREF(v);
        }
        if (PyErr_Occurred()) return -1;
        s->have_last = 1;
    }
    return 0;
bad:
    PyErr_Format(PyExc_ValueError, "loop_plan: source type %d kind %d: bad parameters or "
                 "transfers", type, kind);
    return -1;
}

static int parse_floats(PyObject *obj, double *out, Py_ssize_t n)
{
    if (PySequence_Size(obj) != n) {
        if (!PyErr_Occurred())
            PyErr_Format(PyExc_ValueError, "loop_plan: %zd values expected", n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *v = PySequence_GetItem(obj, i);
        out[i] = v ? PyFloat_AsDouble(v) : -1.0;
        Py_XDECREF(v);
        if (PyErr_Occurred()) return -1;
    }
    return 0;
}

static void loop_free(PyObject *capsule)
{
    Loop *L = PyCapsule_GetPointer(capsule, "afcafl.loop");
    if (!L) return;
    Py_XDECREF(L->invert);
    Py_XDECREF(L->arena);
    PyMem_Free(L);
}

static int parse_plan(Loop *L, PyObject *plan)
{
    PyObject *v, *seq;
    long coupling;
    /* instances */
    if (!(v = item(plan, "instances"))) return -1;
    if (!(seq = PySequence_Fast(v, "loop_plan: instances"))) return -1;
    L->ninst = PySequence_Fast_GET_SIZE(seq);
    L->inst = alloc(L, sizeof(Inst) * (size_t)L->ninst);
    for (Py_ssize_t i = 0; L->inst && i < L->ninst; i++) {
        PyObject *c, *st, *g, *s;
        int version = 2;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, i), "OOOO|i", &c, &st, &g, &s,
                              &version)) {
            Py_DECREF(seq);
            return -1;
        }
        Inst *in = &L->inst[i];
        in->component = PyLong_AsVoidPtr(c);
        in->fmi3 = version == 3;
        void *fst = PyLong_AsVoidPtr(st), *fg = PyLong_AsVoidPtr(g), *fs = PyLong_AsVoidPtr(s);
        if (in->fmi3) {
            in->step3 = (DoStep3Fn)fst;
            in->get3 = (Float64Fn)fg;
            in->set3 = (Float64Fn)fs;
        } else {
            in->step = (DoStepFn)fst;
            in->get = (RealFn)fg;
            in->set = (RealFn)fs;
        }
        if (!fst || !fg || !fs || (version != 2 && version != 3)) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_ValueError, "loop_plan: an instance without functions");
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    if (!L->inst) return -1;
    /* transfers */
    if (!(v = item(plan, "transfers"))) return -1;
    if (!(seq = PySequence_Fast(v, "loop_plan: transfers"))) return -1;
    L->ntr = PySequence_Fast_GET_SIZE(seq);
    L->tr = alloc(L, sizeof(Transfer) * (size_t)L->ntr);
    for (Py_ssize_t i = 0; L->tr && i < L->ntr; i++) {
        PyObject *g, *s;
        Transfer *T = &L->tr[i];
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, i), "OOn", &g, &s, &T->width)
            || !(T->values = alloc(L, sizeof(double) * (size_t)(T->width > 0 ? T->width : 1)))
            || parse_ports(L, g, T->width, &T->get, &T->nget) < 0
            || parse_ports(L, s, T->width, &T->set, &T->nset) < 0) {
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    if (!L->tr) return -1;
    if (get_long(plan, "coupling", &coupling) < 0) return -1;
    if (coupling < LOOSE || coupling > STRONG) {
        PyErr_SetString(PyExc_ValueError, "loop_plan: coupling must be 0, 1 or 2");
        return -1;
    }
    L->coupling = (int)coupling;
    /* sources */
    if (!(v = item(plan, "sources"))) return -1;
    if (!(seq = PySequence_Fast(v, "loop_plan: sources"))) return -1;
    L->nsrc = PySequence_Fast_GET_SIZE(seq);
    L->src = alloc(L, sizeof(Source) * (size_t)L->nsrc);
    for (Py_ssize_t i = 0; L->src && i < L->nsrc; i++)
        if (parse_source(L, PySequence_Fast_GET_ITEM(seq, i), &L->src[i]) < 0) {
            Py_DECREF(seq);
            return -1;
        }
    Py_DECREF(seq);
    if (!L->src) return -1;
    /* the Gauss-Seidel pass: (op, index) */
    if (!(v = item(plan, "passes"))) return -1;
    if (!(seq = PySequence_Fast(v, "loop_plan: passes"))) return -1;
    L->npass = PySequence_Fast_GET_SIZE(seq);
    L->pass_op = alloc(L, sizeof(int) * (size_t)L->npass);
    L->pass_index = alloc(L, sizeof(Py_ssize_t) * (size_t)L->npass);
    for (Py_ssize_t i = 0; L->pass_op && L->pass_index && i < L->npass; i++) {
        int op;
        PyObject *idx;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(seq, i), "iO", &op, &idx)
            || index_of(idx, op == OP_SOURCE ? L->nsrc : L->ntr, &L->pass_index[i], 0) < 0) {
            Py_DECREF(seq);
            return -1;
        }
        L->pass_op[i] = op;
    }
    Py_DECREF(seq);
    if (!L->pass_op || !L->pass_index) return -1;
    Py_ssize_t nsi_out;
    if (parse_indices(L, plan, "source_instances_into", L->ntr, &L->si_into, &L->nsi) < 0
        || parse_indices(L, plan, "source_instances_out_of", L->ntr, &L->si_out, &nsi_out) < 0
        || parse_indices(L, plan, "outside", L->ntr, &L->outside, &L->nout) < 0)
        return -1;
    if (nsi_out != L->nsi) {
        PyErr_SetString(PyExc_ValueError, "loop_plan: source instances' transfers differ");
        return -1;
    }
    if (!(v = item(plan, "jacobi")) || index_of(v, L->ntr, &L->jacobi, 1) < 0) return -1;
    if (!(v = item(plan, "inside")) || index_of(v, L->ntr, &L->inside, 1) < 0) return -1;
    if ((L->coupling == JACOBI && L->jacobi < 0) || (L->coupling == STRONG && L->inside < 0)) {
        PyErr_SetString(PyExc_ValueError, "loop_plan: the coupling's transfers are missing");
        return -1;
    }
    /* the tears */
    if (!(v = item(plan, "tears"))) return -1;
    if (v != Py_None) {
        PyObject *w, *rs, *rt, *jinv, *hist;
        if (!PyArg_ParseTuple(v, "OOO", &w, &rs, &rt)
            || index_of(w, L->ntr, &L->write_tears, 0) < 0
            || index_of(rs, L->ntr, &L->read_tear_sources, 0) < 0
            || index_of(rt, L->ntr, &L->read_tears, 0) < 0)
            return -1;
        Py_ssize_t n = L->ntear = L->tr[L->write_tears].width;
        if (n < 1 || L->tr[L->read_tear_sources].width != n || L->tr[L->read_tears].width != n) {
            PyErr_SetString(PyExc_ValueError, "loop_plan: the tears' transfers differ in size");
            return -1;
        }
        if (get_double(plan, "tolerance", &L->tol) < 0
            || get_long(plan, "max_iterations", &L->max_it) < 0
            || !(L->invert = item(plan, "invert")) || !(jinv = item(plan, "jinv"))
            || !(hist = item(plan, "history")))
            return -1;
        Py_INCREF(L->invert);
        L->J = alloc(L, sizeof(double) * (size_t)(n * n));
        L->columns = alloc(L, sizeof(double) * (size_t)(n * n));
        L->hist = alloc(L, sizeof(double) * (size_t)(2 * n));
        L->u = alloc(L, sizeof(double) * (size_t)n);
        L->r = alloc(L, sizeof(double) * (size_t)n);
        L->shifted = alloc(L, sizeof(double) * (size_t)n);
        L->rs = alloc(L, sizeof(double) * (size_t)n);
        L->work = alloc(L, sizeof(double) * (size_t)(5 * n));
        if (!L->J || !L->columns || !L->hist || !L->u || !L->r || !L->shifted || !L->rs
            || !L->work)
            return -1;
        if (jinv != Py_None) {
            if (PySequence_Size(jinv) != n) {
                if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "loop_plan: jinv");
                return -1;
            }
            for (Py_ssize_t i = 0; i < n; i++) {
                PyObject *row = PySequence_GetItem(jinv, i);
                int bad = !row || parse_floats(row, L->J + i * n, n) < 0;
                Py_XDECREF(row);
                if (bad) return -1;
            }
            L->have_j = 1;
        }
        Py_ssize_t nh = PySequence_Size(hist);
        if (nh < 0 || nh > 2) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_ValueError, "loop_plan: at most two tear solutions");
            return -1;
        }
        for (Py_ssize_t i = 0; i < nh; i++) {
            PyObject *row = PySequence_GetItem(hist, i);
            int bad = !row || parse_floats(row, L->hist + i * n, n) < 0;
            Py_XDECREF(row);
            if (bad) return -1;
        }
        L->nhist = (int)nh;
    }
    /* recording and watching */
    if (!(v = item(plan, "record")) || index_of(v, L->ntr, &L->record, 0) < 0
        || get_long(plan, "record_every", &L->record_every) < 0
        || get_long(plan, "last_point", &L->last_point) < 0
        || get_double(plan, "h", &L->h) < 0
        || !(v = item(plan, "watch")) || index_of(v, L->ntr, &L->watch, 1) < 0)
        return -1;
    if (L->record_every < 1) {
        PyErr_SetString(PyExc_ValueError, "loop_plan: record_every must be >= 1");
        return -1;
    }
    L->nrec = L->tr[L->record].width;
    L->nwatch = L->watch >= 0 ? L->tr[L->watch].width : 0;
    if (!(v = item(plan, "guard"))) return -1;
    if (v != Py_None) {
        if (!PyArg_ParseTuple(v, "iiiid", &L->guard[0], &L->guard[1], &L->guard[2],
                              &L->guard[3], &L->bound))
            return -1;
        for (int i = 0; i < 4; i++)
            if (L->guard[i] < 0 || L->guard[i] >= L->nwatch) {
                PyErr_SetString(PyExc_IndexError, "loop_plan: the guard's index is not watched");
                return -1;
            }
        L->has_guard = 1;
    }
    return 0;
}

PyObject *afcafl_loop_plan(PyObject *self, PyObject *plan)
{
    (void)self;
    if (!PyDict_Check(plan)) {
        PyErr_SetString(PyExc_TypeError, "loop_plan(plan): plan must be a dict");
        return NULL;
    }
    Loop *L = PyMem_Calloc(1, sizeof(Loop));
    if (!L) return PyErr_NoMemory();
    L->jacobi = L->inside = L->watch = -1;
    L->arena = PyList_New(0);
    PyObject *capsule = L->arena ? PyCapsule_New(L, "afcafl.loop", loop_free) : NULL;
    if (!capsule) {
        Py_XDECREF(L->arena);
        PyMem_Free(L);
        return NULL;
    }
    if (parse_plan(L, plan) < 0) {
        Py_DECREF(capsule);
        return NULL;
    }
    return capsule;
}

/* --- running ------------------------------------------------------------------------------ */

static Loop *loop_of(PyObject *capsule)
{
    return PyCapsule_GetPointer(capsule, "afcafl.loop");
}

static int record_row(Loop *L, long k, double *row)
{
    Transfer *T = &L->tr[L->record];
    if (gets(L, T) < 0) return -1;
    row[0] = (double)k * L->h;  /* Clock.t */
    memcpy(row + 1, T->values, sizeof(double) * (size_t)L->nrec);
    return 0;
}

enum { RUN_DONE = 0, RUN_FMI = 1, RUN_LOOP = 2, RUN_NONFINITE = 3, RUN_GUARD = 4 };

PyObject *afcafl_loop_run(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "loop_run(loop, k_from, k_to, rows, row, watch) "
                                         "takes 6 arguments");
        return NULL;
    }
    Loop *L = loop_of(args[0]);
    if (!L) return NULL;
    long k_from = PyLong_AsLong(args[1]), k_to = PyLong_AsLong(args[2]);
    Py_ssize_t row = PyLong_AsSsize_t(args[4]);
    if (PyErr_Occurred()) return NULL;
    if (k_from < 0 || k_to < k_from || k_to > L->last_point + 1) {
        PyErr_Format(PyExc_ValueError, "loop_run: points %ld .. %ld outside 0 .. %ld", k_from,
                     k_to, L->last_point);
        return NULL;
    }
    Py_buffer rows, watch = {0};
    if (PyObject_GetBuffer(args[3], &rows, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return NULL;
    int have_watch = 0;
    PyObject *result = NULL;
    Py_ssize_t width = 1 + L->nrec;
    if (strcmp(rows.format ? rows.format : "B", "d") != 0 || rows.len % (width * 8)) {
        PyErr_Format(PyExc_TypeError, "loop_run: rows must be float64 rows of %zd", width);
        goto out;
    }
    Py_ssize_t nrows = rows.len / (width * 8);
    if (L->watch >= 0) {
        if (PyObject_GetBuffer(args[5], &watch, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
            goto out;
        have_watch = 1;
        if (strcmp(watch.format ? watch.format : "B", "d") != 0
            || watch.len < (Py_ssize_t)((k_to - k_from) * L->nwatch * 8)) {
            PyErr_Format(PyExc_TypeError, "loop_run: watch must hold %ld float64 rows of %zd",
                         k_to - k_from, L->nwatch);
            goto out;
        }
    }
    /* every recording row and the guard's row must fit */
    long last = k_to - 1, points = last < k_from ? 0 : last / L->record_every
                                                    - (k_from - 1 + L->record_every) / L->record_every + 1;
    if (row < 0 || row + points + 2 > nrows) {
        PyErr_SetString(PyExc_ValueError, "loop_run: the rows array is too small");
        goto out;
    }
    double *R = rows.buf, *W = have_watch ? watch.buf : NULL, t_h = L->h;
    long k = k_from;
    int code = RUN_DONE, status = 0;
    L->fail_function = NULL;
    L->released = PyEval_SaveThread();
    for (; k < k_to; k++) {
        if (k > 0) {
            double t = (double)(k - 1) * t_h;
            for (Py_ssize_t i = 0; i < L->ninst; i++)
                if ((status = step_instance(L, i, t, t_h)) < 0) break;
            if (status == 0) status = couple(L, k);
            if (status < 0) { code = status == LOOP_FAILED ? RUN_LOOP : RUN_FMI; break; }
        }
        int recorded = k % L->record_every == 0 || k == L->last_point;
        if (recorded) {
            double *r = R + row * width;
            if (record_row(L, k, r) < 0) { status = -1; code = RUN_FMI; break; }
            row++;
            int finite = 1;
            for (Py_ssize_t i = 1; i < width; i++)
                if (!isfinite(r[i])) finite = 0;
            if (!finite) { code = RUN_NONFINITE; break; }
        }
        if (W) {
            Transfer *T = &L->tr[L->watch];
            if (gets(L, T) < 0) { status = -1; code = RUN_FMI; break; }
            double *w = W + (k - k_from) * L->nwatch;
            memcpy(w, T->values, sizeof(double) * (size_t)L->nwatch);
            if (L->has_guard) {
                /* the monitor's tracking error, within an ulp of Python's math.hypot: stop
                 * where the monitor may end the run (or the error is not finite) */
                double err = hypot(w[L->guard[0]] - w[L->guard[2]], w[L->guard[1]] - w[L->guard[3]]);
                if (!(err <= L->bound * (1.0 - 1e-12))) {
                    if (!recorded && record_row(L, k, R + row * width) < 0) {
                        status = -1;
                        code = RUN_FMI;
                        break;
                    }
                    code = RUN_GUARD;
                    break;
                }
            }
        }
    }
    PyEval_RestoreThread(L->released);
    if (status == -3) goto out;  /* the inverse's Python error */
    PyObject *detail = Py_None;
    if (code == RUN_FMI)
        detail = Py_BuildValue("(isi)", L->fail_inst, L->fail_function, L->fail_status);
    else if (code == RUN_LOOP)
        detail = afcafl_list_of(L->r, L->ntear);
    else
        Py_INCREF(detail);
    if (detail) result = Py_BuildValue("(ilnN)", code, k, row, detail);
out:
    PyBuffer_Release(&rows);
    if (have_watch) PyBuffer_Release(&watch);
    return result;
}

PyObject *afcafl_loop_state(PyObject *self, PyObject *capsule)
{
    (void)self;
    Loop *L = loop_of(capsule);
    if (!L) return NULL;
    Py_ssize_t n = L->ntear;
    PyObject *jinv = Py_None, *hist = PyList_New(L->nhist), *lasts = PyList_New(L->nsrc);
    if (!hist || !lasts) goto fail;
    if (L->have_j) {
        if (!(jinv = PyList_New(n))) goto fail;
        for (Py_ssize_t i = 0; i < n; i++) {
            PyObject *row = afcafl_list_of(L->J + i * n, n);
            if (!row) goto fail;
            PyList_SET_ITEM(jinv, i, row);
        }
    } else {
        Py_INCREF(jinv);
    }
    for (int i = 0; i < L->nhist; i++) {
        PyObject *row = afcafl_list_of(L->hist + i * n, n);
        if (!row) goto fail;
        PyList_SET_ITEM(hist, i, row);
    }
    for (Py_ssize_t i = 0; i < L->nsrc; i++) {
        Source *s = &L->src[i];
        PyObject *last = s->have_last ? PyTuple_New(s->n) : (Py_INCREF(Py_None), Py_None);
        if (!last) goto fail;
        for (Py_ssize_t j = 0; s->have_last && j < s->n; j++) {
            PyObject *x = PyFloat_FromDouble(s->last[j]);
            if (!x) { Py_DECREF(last); goto fail; }
            PyTuple_SET_ITEM(last, j, x);
        }
        PyList_SET_ITEM(lasts, i, last);
    }
    return Py_BuildValue("(llNNN)", L->iterations, L->evaluations, jinv, hist, lasts);
fail:
    Py_XDECREF(hist);
    Py_XDECREF(lasts);
    if (jinv != Py_None) Py_XDECREF(jinv);
    return NULL;
}
