/* The fuzzy evaluator's arithmetic compiled: controller/fuzzy_compiled.py builds the tables.
 *
 * Same semantics as controller/fuzzy_fast.py (and so skfuzzy's, see controller/fuzzy.py):
 * inputs clipped to their universe and interpolated on the sampled terms, rule firing
 * min(memberships) * weight, a term's cut the max over its rules, each output's universe
 * upsampled with the crossing points of its cut terms, aggregate max(min(cut, mf)), trapezoid
 * centroid with skfuzzy's epsilon floor on the area, the midpoint when no rule fires.
 * Where fuzzy_fast.py adds the crossings to precomputed sums, this walks the upsampled
 * universe point by point: a second algorithm, held against the first and against skfuzzy.
 *
 * Tables (all validated at construction, never at evaluation):
 *   ints  = n_in, n_out, n_rules, (points, terms) per input, (points, terms) per output,
 *           antecedent term per rule and input (-1: don't care), consequent term per rule
 *           and output (-1: none), (first, peak, last) positive sample per output term
 *           (first = -1: never positive)
 *   reals = per input: grid, slope[point][term], value[point][term]; rule weights;
 *           per output: grid, mf[term][point], slope[term][point]; midpoints
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* inputs and outputs are converted on the stack: evaluate runs no Python code while it
 * uses the kernel's scratch, so threads cannot interleave there */
#define MAX_VARIABLES 64

typedef struct {
    Py_ssize_t points, terms;
    const double *grid, *slope, *value;     /* value/slope [point * terms + term] */
} InputVar;

typedef struct {
    Py_ssize_t points, terms;
    const double *grid, *mf, *slope;        /* mf/slope [term * points + point] */
    const int64_t *edges;                   /* (first, peak, last) per term */
    double midpoint;
} OutputVar;

typedef struct {
    PyObject_HEAD
    Py_ssize_t n_in, n_out, n_rules, max_in_terms, max_out_terms, max_points;
    InputVar *inputs;
    OutputVar *outputs;
    const int64_t *antecedent, *consequent;
    const double *weights;
    int64_t *ints;                          /* owned copies of the tables */
    double *reals;
    Py_ssize_t n_ints, n_reals;
    PyObject *names;                        /* input names, for error messages */
    /* scratch, sized at construction (one evaluation at a time: the GIL is held) */
    double *mu, *cut, *agg, *cross_u, *cross_f;
    Py_ssize_t *cross_cell;
} Kernel;

/* --- construction ---------------------------------------------------------------------- */

typedef struct { const int64_t *p; Py_ssize_t n, at; } IntReader;
typedef struct { const double *p; Py_ssize_t n, at; } RealReader;

static int take_ints(IntReader *r, Py_ssize_t count, const int64_t **out) {
    if (count < 0 || r->at + count > r->n) {
        PyErr_SetString(PyExc_ValueError, "fuzzy kernel: integer table too short");
        return -1;
    }
    *out = r->p + r->at;
    r->at += count;
    return 0;
}

static int take_reals(RealReader *r, Py_ssize_t count, const double **out) {
    if (count < 0 || r->at + count > r->n) {
        PyErr_SetString(PyExc_ValueError, "fuzzy kernel: real table too short");
        return -1;
    }
    *out = r->p + r->at;
    r->at += count;
    return 0;
}

static int positive(int64_t v) { return v > 0 && v < (1 << 24); }

static int parse(Kernel *k) {
    IntReader ir = {k->ints, k->n_ints, 0};
    RealReader rr = {k->reals, k->n_reals, 0};
    const int64_t *head, *sizes;
    if (take_ints(&ir, 3, &head) < 0) return -1;
    if (!positive(head[0]) || !positive(head[1]) || !positive(head[2])
        || head[0] > MAX_VARIABLES || head[1] > MAX_VARIABLES) {
        PyErr_Format(PyExc_ValueError, "fuzzy kernel: bad table header (at most %d inputs "
                     "and %d outputs)", MAX_VARIABLES, MAX_VARIABLES);
        return -1;
    }
    k->n_in = head[0]; k->n_out = head[1]; k->n_rules = head[2];
    k->inputs = PyMem_Calloc(k->n_in, sizeof(InputVar));
    k->outputs = PyMem_Calloc(k->n_out, sizeof(OutputVar));
    if (!k->inputs || !k->outputs) { PyErr_NoMemory(); return -1; }
    if (take_ints(&ir, 2 * k->n_in, &sizes) < 0) return -1;
    for (Py_ssize_t i = 0; i < k->n_in; i++) {
        InputVar *v = &k->inputs[i];
        if (!positive(sizes[2 * i]) || !positive(sizes[2 * i + 1])) {
            PyErr_SetString(PyExc_ValueError, "fuzzy kernel: bad input sizes");
            return -1;
        }
        v->points = sizes[2 * i]; v->terms = sizes[2 * i + 1];
        if (v->terms > k->max_in_terms) k->max_in_terms = v->terms;
    }
    if (take_ints(&ir, 2 * k->n_out, &sizes) < 0) return -1;
    for (Py_ssize_t o = 0; o < k->n_out; o++) {
        OutputVar *v = &k->outputs[o];
        if (sizes[2 * o] < 2 || !positive(sizes[2 * o]) || !positive(sizes[2 * o + 1])) {
            PyErr_SetString(PyExc_ValueError, "fuzzy kernel: bad output sizes");
            return -1;
        }
        v->points = sizes[2 * o]; v->terms = sizes[2 * o + 1];
        if (v->terms > k->max_out_terms) k->max_out_terms = v->terms;
        if (v->points > k->max_points) k->max_points = v->points;
    }
    if (take_ints(&ir, k->n_rules * k->n_in, &k->antecedent) < 0) return -1;
    if (take_ints(&ir, k->n_rules * k->n_out, &k->consequent) < 0) return -1;
    for (Py_ssize_t r = 0; r < k->n_rules; r++) {
        for (Py_ssize_t i = 0; i < k->n_in; i++) {
            int64_t t = k->antecedent[r * k->n_in + i];
            if (t < -1 || t >= k->inputs[i].terms) {
                PyErr_SetString(PyExc_ValueError, "fuzzy kernel: bad antecedent");
                return -1;
            }
        }
        for (Py_ssize_t o = 0; o < k->n_out; o++) {
            int64_t t = k->consequent[r * k->n_out + o];
            if (t < -1 || t >= k->outputs[o].terms) {
                PyErr_SetString(PyExc_ValueError, "fuzzy kernel: bad consequent");
                return -1;
            }
        }
    }
    for (Py_ssize_t o = 0; o < k->n_out; o++) {
        OutputVar *v = &k->outputs[o];
        if (take_ints(&ir, 3 * v->terms, &v->edges) < 0) return -1;
        for (Py_ssize_t t = 0; t < v->terms; t++) {
            const int64_t *e = v->edges + 3 * t;
            if (e[0] == -1) continue;
            if (!(0 <= e[0] && e[0] <= e[1] && e[1] <= e[2] && e[2] < v->points)) {
                PyErr_SetString(PyExc_ValueError, "fuzzy kernel: bad term edges");
                return -1;
            }
        }
    }
    if (ir.at != ir.n) {
        PyErr_SetString(PyExc_ValueError, "fuzzy kernel: integer table too long");
        return -1;
    }
    for (Py_ssize_t i = 0; i < k->n_in; i++) {
        InputVar *v = &k->inputs[i];
        if (take_reals(&rr, v->points, &v->grid) < 0
            || take_reals(&rr, v->points * v->terms, &v->slope) < 0
            || take_reals(&rr, v->points * v->terms, &v->value) < 0) return -1;
    }
    if (take_reals(&rr, k->n_rules, &k->weights) < 0) return -1;
    for (Py_ssize_t o = 0; o < k->n_out; o++) {
        OutputVar *v = &k->outputs[o];
        if (take_reals(&rr, v->points, &v->grid) < 0
            || take_reals(&rr, v->points * v->terms, &v->mf) < 0
            || take_reals(&rr, v->points * v->terms, &v->slope) < 0) return -1;
    }
    for (Py_ssize_t o = 0; o < k->n_out; o++) {
        const double *m;
        if (take_reals(&rr, 1, &m) < 0) return -1;
        k->outputs[o].midpoint = *m;
    }
    if (rr.at != rr.n) {
        PyErr_SetString(PyExc_ValueError, "fuzzy kernel: real table too long");
        return -1;
    }
    Py_ssize_t n_mu = k->n_in * k->max_in_terms, n_cross = 2 * k->max_out_terms;
    Py_ssize_t n_cut = k->n_out * k->max_out_terms;
    k->mu = PyMem_Calloc(n_mu + n_cut + k->max_points + 2 * n_cross, sizeof(double));
    k->cross_cell = PyMem_Calloc(n_cross, sizeof(Py_ssize_t));
    if (!k->mu || !k->cross_cell) { PyErr_NoMemory(); return -1; }
    k->cut = k->mu + n_mu;
    k->agg = k->cut + n_cut;
    k->cross_u = k->agg + k->max_points;
    k->cross_f = k->cross_u + n_cross;
    return 0;
}

/* a copy of a C-contiguous buffer of 8-byte integers (is_int) or doubles */
static int copy_buffer(PyObject *obj, int is_int, void **out, Py_ssize_t *count) {
    Py_buffer view;
    if (PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    const char *f = view.format ? view.format : "B";
    int ok = view.itemsize == 8 && (is_int ? (strcmp(f, "l") == 0 || strcmp(f, "q") == 0)
                                           : strcmp(f, "d") == 0);
    if (!ok) {
        PyBuffer_Release(&view);
        PyErr_Format(PyExc_TypeError, "fuzzy kernel: expected a contiguous buffer of %s",
                     is_int ? "int64" : "float64");
        return -1;
    }
    *count = view.len / 8;
    void *mem = PyMem_Malloc(view.len ? (size_t)view.len : 1);
    if (!mem) { PyBuffer_Release(&view); PyErr_NoMemory(); return -1; }
    memcpy(mem, view.buf, (size_t)view.len);
    PyBuffer_Release(&view);
    *out = mem;
    return 0;
}

static int Kernel_init(Kernel *self, PyObject *args, PyObject *kwds) {
    static char *keywords[] = {"ints", "reals", "names", NULL};
    PyObject *ints, *reals, *names;
    if (self->ints) {
        PyErr_SetString(PyExc_RuntimeError, "fuzzy kernel: already initialised");
        return -1;
    }
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOO!", keywords, &ints, &reals,
                                     &PyTuple_Type, &names))
        return -1;
    void *ip = NULL, *rp = NULL;
    if (copy_buffer(ints, 1, &ip, &self->n_ints) < 0) return -1;
    if (copy_buffer(reals, 0, &rp, &self->n_reals) < 0) { PyMem_Free(ip); return -1; }
    self->ints = ip;
    self->reals = rp;
    Py_INCREF(names);
    self->names = names;
    if (parse(self) < 0) return -1;
    if (PyTuple_GET_SIZE(names) != self->n_in) {
        PyErr_SetString(PyExc_ValueError, "fuzzy kernel: one name per input needed");
        return -1;
    }
    return 0;
}

static void Kernel_dealloc(Kernel *self) {
    PyTypeObject *type = Py_TYPE(self);
    PyMem_Free(self->ints);
    PyMem_Free(self->reals);
    PyMem_Free(self->inputs);
    PyMem_Free(self->outputs);
    PyMem_Free(self->mu);
    PyMem_Free(self->cross_cell);
    Py_XDECREF(self->names);
    type->tp_free((PyObject *)self);
    Py_DECREF(type);
}

/* --- evaluation ------------------------------------------------------------------------ */

/* largest j with grid[j] <= v (v >= grid[0]), as bisect.bisect_right(grid, v) - 1 */
static Py_ssize_t cell_of(const double *grid, Py_ssize_t n, double v) {
    Py_ssize_t lo = 0, hi = n;              /* grid[lo] <= v < grid[hi] (hi = n: beyond) */
    while (hi - lo > 1) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (grid[mid] <= v) lo = mid; else hi = mid;
    }
    return lo;
}

/* The aggregate at u in cell j: every cut term by numpy.interp on the cell, or the next
 * sample when u has reached it (as fuzzy_fast.py does) */
static double aggregate_at(const OutputVar *v, const double *cut, Py_ssize_t j, double u) {
    double du = u - v->grid[j], width = v->grid[j + 1] - v->grid[j], f = 0.0;
    for (Py_ssize_t t = 0; t < v->terms; t++) {
        if (!(cut[t] > 0)) continue;
        Py_ssize_t at = t * v->points + j;
        double m = du < width ? v->slope[at] * du + v->mf[at] : v->mf[at + 1];
        double c = m < cut[t] ? m : cut[t];
        if (c > f) f = c;
    }
    return f;
}

static void segment(double x1, double y1, double x2, double y2, double *area2, double *moment6) {
    double h = x2 - x1;
    *area2 += h * (y1 + y2);
    *moment6 += h * (y1 * (2 * x1 + x2) + y2 * (x1 + 2 * x2));
}

static double centroid(Kernel *k, const OutputVar *v, const double *cut) {
    Py_ssize_t n = v->points, n_cross = 0;
    double *agg = k->agg;
    /* the aggregate is zero outside the supports of the cut terms, and segments that are
     * zero at both ends add exactly nothing: only [lo, hi] is computed */
    int any = 0;
    Py_ssize_t lo = n, hi = -1;
    for (Py_ssize_t t = 0; t < v->terms; t++) {
        if (!(cut[t] > 0)) continue;
        any = 1;
        const int64_t *e = v->edges + 3 * t;
        if (e[0] < 0) continue;
        if (e[0] - 1 < lo) lo = e[0] - 1;
        if (e[2] + 1 > hi) hi = e[2] + 1;
    }
    if (!any) return v->midpoint;
    if (hi < 0) return v->midpoint;         /* no cut term is positive anywhere: no area */
    if (lo < 0) lo = 0;
    if (hi > n - 1) hi = n - 1;
    for (Py_ssize_t p = lo; p <= hi; p++) agg[p] = 0.0;
    for (Py_ssize_t t = 0; t < v->terms; t++) {
        double c = cut[t];
        if (!(c > 0)) continue;
        const double *m = v->mf + t * n;
        const int64_t *e = v->edges + 3 * t;
        if (e[0] < 0) continue;             /* never positive: adds nothing */
        Py_ssize_t first = e[0], peak = e[1], last = e[2], cells[2];
        for (Py_ssize_t p = first; p <= last; p++) {
            double y = m[p] < c ? m[p] : c;
            if (y > agg[p]) agg[p] = y;
        }
        /* rising edge: the last sample below the cut (the zero before first counts) */
        Py_ssize_t r = first;
        while (r <= peak && m[r] < c) r++;
        cells[0] = (r - 1 >= 0 && r - 1 <= peak - 1) ? r - 1 : -1;
        /* falling edge: the last sample above the cut */
        r = peak;
        while (r <= last && m[r] > c) r++;
        cells[1] = (r - 1 >= peak && r - 1 <= n - 2) ? r - 1 : -1;
        for (int s = 0; s < 2; s++) {
            Py_ssize_t j = cells[s];
            if (j < 0) continue;
            double rise = m[j + 1] - m[j];
            if (rise == 0) rise = 1.0;      /* no cut lands between equal samples */
            double u = v->grid[j] + (c - m[j]) * (v->grid[j + 1] - v->grid[j]) / rise;
            k->cross_cell[n_cross] = j;
            k->cross_u[n_cross] = u;
            n_cross++;
        }
    }
    /* order the crossings by cell, then position (insertion sort: a handful) */
    for (Py_ssize_t a = 1; a < n_cross; a++) {
        Py_ssize_t cell = k->cross_cell[a], b = a;
        double u = k->cross_u[a];
        while (b > 0 && (k->cross_cell[b - 1] > cell
                         || (k->cross_cell[b - 1] == cell && k->cross_u[b - 1] > u))) {
            k->cross_cell[b] = k->cross_cell[b - 1];
            k->cross_u[b] = k->cross_u[b - 1];
            b--;
        }
        k->cross_cell[b] = cell;
        k->cross_u[b] = u;
    }
    for (Py_ssize_t a = 0; a < n_cross; a++)
        k->cross_f[a] = aggregate_at(v, cut, k->cross_cell[a], k->cross_u[a]);
    /* trapezoids over the upsampled universe, kept as 2 x area and 6 x moment */
    double area2 = 0.0, moment6 = 0.0, x = v->grid[lo], y = agg[lo];
    Py_ssize_t a = 0;
    for (Py_ssize_t p = lo; p < hi; p++) {
        for (; a < n_cross && k->cross_cell[a] == p; a++) {
            segment(x, y, k->cross_u[a], k->cross_f[a], &area2, &moment6);
            x = k->cross_u[a];
            y = k->cross_f[a];
        }
        segment(x, y, v->grid[p + 1], agg[p + 1], &area2, &moment6);
        x = v->grid[p + 1];
        y = agg[p + 1];
    }
    if (!(area2 > 0)) return v->midpoint;
    /* skfuzzy divides the moment by max(area, machine epsilon) */
    return moment6 / (3.0 * (area2 > 2 * DBL_EPSILON ? area2 : 2 * DBL_EPSILON));
}

static PyObject *Kernel_evaluate(Kernel *k, PyObject *const *args, Py_ssize_t nargs) {
    double x[MAX_VARIABLES], y[MAX_VARIABLES];
    if (nargs != 1) {
        PyErr_SetString(PyExc_TypeError, "evaluate() takes one sequence of inputs");
        return NULL;
    }
    PyObject *seq = PySequence_Fast(args[0], "evaluate() takes a sequence of inputs");
    if (!seq) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    if (n != k->n_in) {
        Py_DECREF(seq);
        PyErr_Format(PyExc_ValueError, "expected %zd inputs, got %zd", k->n_in, n);
        return NULL;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < n; i++) {
        x[i] = PyFloat_AsDouble(items[i]);
        if (x[i] == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return NULL; }
        if (!isfinite(x[i])) {
            PyErr_Format(PyExc_ValueError, "input %zd (%U) is not finite: %R", i + 1,
                         PyTuple_GET_ITEM(k->names, i), items[i]);
            Py_DECREF(seq);
            return NULL;
        }
    }
    Py_DECREF(seq);
    /* from here to the results no Python code runs */
    double *mu = k->mu;
    for (Py_ssize_t i = 0; i < n; i++) {
        const InputVar *var = &k->inputs[i];
        double lo = var->grid[0], hi = var->grid[var->points - 1];
        double v = x[i] < lo ? lo : x[i] > hi ? hi : x[i];  /* skfuzzy's clip_to_bounds */
        Py_ssize_t j = cell_of(var->grid, var->points, v);
        double off = v - var->grid[j];
        for (Py_ssize_t t = 0; t < var->terms; t++)
            mu[i * k->max_in_terms + t] = var->slope[j * var->terms + t] * off
                                          + var->value[j * var->terms + t];
    }
    /* every rule fires once; each term's cut is the max over its rules */
    Py_ssize_t width = k->max_out_terms;
    double *cut = k->cut;
    for (Py_ssize_t c = 0; c < k->n_out * width; c++) cut[c] = 0.0;
    for (Py_ssize_t r = 0; r < k->n_rules; r++) {
        double firing = INFINITY;           /* a rule of don't cares only never lowers it */
        for (Py_ssize_t i = 0; i < k->n_in; i++) {
            int64_t a = k->antecedent[r * k->n_in + i];
            if (a >= 0 && mu[i * k->max_in_terms + a] < firing)
                firing = mu[i * k->max_in_terms + a];
        }
        firing *= k->weights[r];
        for (Py_ssize_t o = 0; o < k->n_out; o++) {
            int64_t term = k->consequent[r * k->n_out + o];
            if (term >= 0 && firing > cut[o * width + term]) cut[o * width + term] = firing;
        }
    }
    for (Py_ssize_t o = 0; o < k->n_out; o++)
        y[o] = centroid(k, &k->outputs[o], cut + o * width);
    PyObject *result = PyTuple_New(k->n_out);
    if (!result) return NULL;
    for (Py_ssize_t o = 0; o < k->n_out; o++) {
        PyObject *value = PyFloat_FromDouble(y[o]);
        if (!value) { Py_DECREF(result); return NULL; }
        PyTuple_SET_ITEM(result, o, value);
    }
    return result;
}

static PyMethodDef Kernel_methods[] = {
    {"evaluate", (PyCFunction)(void (*)(void))Kernel_evaluate, METH_FASTCALL,
     "evaluate(x) -> tuple of the crisp outputs for the crisp inputs x"},
    {NULL, NULL, 0, NULL},
};

static PyType_Slot Kernel_slots[] = {
    {Py_tp_init, (void *)Kernel_init},
    {Py_tp_dealloc, (void *)Kernel_dealloc},
    {Py_tp_methods, Kernel_methods},
    {Py_tp_new, (void *)PyType_GenericNew},
    {Py_tp_doc, "Kernel(ints, reals, names): a fuzzy system's tables, evaluated in C"},
    {0, NULL},
};

static PyType_Spec Kernel_spec = {
    "controller._fuzzy_kernel.Kernel", sizeof(Kernel), 0, Py_TPFLAGS_DEFAULT, Kernel_slots,
};

static int module_exec(PyObject *module) {
    PyObject *type = PyType_FromSpec(&Kernel_spec);
    if (!type) return -1;
    if (PyModule_AddObject(module, "Kernel", type) < 0) { Py_DECREF(type); return -1; }
    return 0;
}

static PyModuleDef_Slot module_slots[] = {{Py_mod_exec, (void *)module_exec}, {0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "_fuzzy_kernel",
    "The fuzzy evaluator compiled (see controller/fuzzy_compiled.py).", 0, NULL, module_slots,
    NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__fuzzy_kernel(void) { return PyModuleDef_Init(&module_def); }
