/* The fuzzy evaluator as a Python extension: controller/fuzzy/compiled.py builds the tables,
 * the core controller/native/fuzzy_eval.c (plain C, shared with the standalone controller)
 * checks and evaluates them. This file is only the Python glue: buffers in, tuples out.
 *
 * Same semantics as skfuzzy's (see controller/fuzzy/system.py);
 * the table layout is in controller/native/fuzzy_eval.h.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "../native/fuzzy_eval.h"

/* inputs and outputs are converted on the stack: evaluate runs no Python code while it
 * uses the kernel's scratch, so threads cannot interleave there */
#define MAX_VARIABLES FZ_MAX_VARIABLES

typedef struct {
    PyObject_HEAD
    fz_system system;
    int ready;
    PyObject *names;                        /* input names, for error messages */
    void *work;                             /* scratch (one evaluation at a time: the GIL) */
} Kernel;

/* --- construction ---------------------------------------------------------------------- */

/* a view of a C-contiguous buffer of 8-byte integers (is_int) or doubles */
static int get_buffer(PyObject *obj, int is_int, Py_buffer *view) {
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    const char *f = view->format ? view->format : "B";
    int ok = view->itemsize == 8 && (is_int ? (strcmp(f, "l") == 0 || strcmp(f, "q") == 0)
                                            : strcmp(f, "d") == 0);
    if (!ok) {
        PyBuffer_Release(view);
        PyErr_Format(PyExc_TypeError, "fuzzy kernel: expected a contiguous buffer of %s",
                     is_int ? "int64" : "float64");
        return -1;
    }
    return 0;
}

static int Kernel_init(Kernel *self, PyObject *args, PyObject *kwds) {
    static char *keywords[] = {"ints", "reals", "names", NULL};
    PyObject *ints, *reals, *names;
    if (self->ready) {
        PyErr_SetString(PyExc_RuntimeError, "fuzzy kernel: already initialised");
        return -1;
    }
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOO!", keywords, &ints, &reals,
                                     &PyTuple_Type, &names))
        return -1;
    Py_buffer iv, rv;
    if (get_buffer(ints, 1, &iv) < 0) return -1;
    if (get_buffer(reals, 0, &rv) < 0) { PyBuffer_Release(&iv); return -1; }
    char err[200];
    int rc = fz_system_init(&self->system, iv.buf, iv.len / 8, rv.buf, rv.len / 8, err,
                            sizeof err);
    PyBuffer_Release(&iv);
    PyBuffer_Release(&rv);
    if (rc == FZ_NO_MEMORY) { PyErr_NoMemory(); return -1; }
    if (rc != FZ_OK) { PyErr_SetString(PyExc_ValueError, err); return -1; }
    self->ready = 1;
    Py_INCREF(names);
    self->names = names;
    self->work = PyMem_Malloc(fz_work_size(&self->system));
    if (!self->work) { PyErr_NoMemory(); return -1; }
    if (PyTuple_GET_SIZE(names) != self->system.n_in) {
        PyErr_SetString(PyExc_ValueError, "fuzzy kernel: one name per input needed");
        return -1;
    }
    return 0;
}

static void Kernel_dealloc(Kernel *self) {
    PyTypeObject *type = Py_TYPE(self);
    fz_system_free(&self->system);
    PyMem_Free(self->work);
    Py_XDECREF(self->names);
    type->tp_free((PyObject *)self);
    Py_DECREF(type);
}

/* --- evaluation ------------------------------------------------------------------------ */

static PyObject *Kernel_evaluate(Kernel *k, PyObject *const *args, Py_ssize_t nargs) {
    double x[MAX_VARIABLES], y[MAX_VARIABLES];
    if (nargs != 1) {
        PyErr_SetString(PyExc_TypeError, "evaluate() takes one sequence of inputs");
        return NULL;
    }
    PyObject *seq = PySequence_Fast(args[0], "evaluate() takes a sequence of inputs");
    if (!seq) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    if (!k->ready) {
        Py_DECREF(seq);
        PyErr_SetString(PyExc_RuntimeError, "fuzzy kernel: not initialised");
        return NULL;
    }
    if (n != k->system.n_in) {
        Py_DECREF(seq);
        PyErr_Format(PyExc_ValueError, "expected %zd inputs, got %zd", (Py_ssize_t)k->system.n_in, n);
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
    fz_evaluate(&k->system, x, y, k->work);
    PyObject *result = PyTuple_New(k->system.n_out);
    if (!result) return NULL;
    for (Py_ssize_t o = 0; o < k->system.n_out; o++) {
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
    "controller.fuzzy._kernel.Kernel", sizeof(Kernel), 0, Py_TPFLAGS_DEFAULT, Kernel_slots,
};

static int module_exec(PyObject *module) {
    PyObject *type = PyType_FromSpec(&Kernel_spec);
    if (!type) return -1;
    if (PyModule_AddObject(module, "Kernel", type) < 0) { Py_DECREF(type); return -1; }
    return 0;
}

static PyModuleDef_Slot module_slots[] = {{Py_mod_exec, (void *)module_exec}, {0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "_kernel",
    "The fuzzy evaluator compiled (see controller/fuzzy_compiled.py).", 0, NULL, module_slots,
    NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModuleDef_Init(&module_def); }
