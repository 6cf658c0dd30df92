/* The master's per-step FMI calls, made from C: harness/fmu.py uses it when it is built.
 *
 * A call through ctypes costs about half a microsecond of argument handling, and the master
 * makes a dozen FMI calls per communication step; from here a call costs what the FMU's
 * function costs. The functions take what the caller already holds as integers: the
 * address of the FMU's function (from ctypes), the fmi2Component, and the addresses of
 * ctypes buffers the caller keeps alive (value references, values). They return the FMI
 * status; the caller turns an error status into its exception, as with ctypes.
 *
 *   real(fn, component, vr, n, values[, new]) -> status fmi2GetReal or fmi2SetReal; with
 *       ``new`` (a sequence of n floats) the values are first written from it
 *   transfer(get, source, source_vr, set, target, target_vr, n, values) -> code
 *       fmi2GetReal of the source into values, then fmi2SetReal of them on the target;
 *       code 0: both returned fmi2OK or fmi2Warning; 16 + status: the get failed (the set
 *       was not made); 32 + status: the set failed
 *   do_step(fn, component, t, h) -> status              fmi2DoStep(component, t, h, true),
 *       with the GIL released (a native model may compute while another thread runs)
 *
 * No FMI header is needed: the three signatures are written out (fmi2Component is a
 * pointer, fmi2ValueReference an unsigned int, fmi2Real a double, fmi2Boolean an int).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

typedef int (*RealFn)(void *, const unsigned int *, size_t, double *);
typedef int (*DoStepFn)(void *, double, double, int);

static int pointer(PyObject *obj, void **out)
{
    *out = PyLong_AsVoidPtr(obj);
    return (*out == NULL && PyErr_Occurred()) ? -1 : 0;
}

static int pointers(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t expected,
                    const char *usage, void **out)
{
    if (nargs != expected) {
        PyErr_Format(PyExc_TypeError, "%s takes %zd arguments, got %zd", usage, expected,
                     nargs);
        return -1;
    }
    for (Py_ssize_t i = 0; i < expected; i++)
        if (pointer(args[i], &out[i]) < 0) return -1;
    return 0;
}

static PyObject *py_real(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    void *p[5];
    if (pointers(args, nargs < 5 ? nargs : 5, 5, "real(fn, component, vr, n, values[, new])",
                 p) < 0) return NULL;
    if (nargs > 6) {
        PyErr_SetString(PyExc_TypeError, "real(fn, component, vr, n, values[, new]) takes 5 "
                                         "or 6 arguments");
        return NULL;
    }
    size_t n = (size_t)p[3];
    double *values = (double *)p[4];
    if (nargs == 6) {  /* write the new values first, all or none */
        PyObject *seq = PySequence_Fast(args[5], "real: new values must be a sequence");
        if (!seq) return NULL;
        if ((size_t)PySequence_Fast_GET_SIZE(seq) != n) {
            PyErr_Format(PyExc_ValueError, "real: %zu values expected, got %zd", n,
                         PySequence_Fast_GET_SIZE(seq));
            Py_DECREF(seq);
            return NULL;
        }
        PyObject **items = PySequence_Fast_ITEMS(seq);
        double staged[64], *to = n <= 64 ? staged : PyMem_Malloc(n * sizeof(double));
        if (!to) { Py_DECREF(seq); return PyErr_NoMemory(); }
        for (size_t i = 0; i < n; i++) {
            to[i] = PyFloat_AsDouble(items[i]);
            if (to[i] == -1.0 && PyErr_Occurred()) {
                if (to != staged) PyMem_Free(to);
                Py_DECREF(seq);
                return NULL;
            }
        }
        for (size_t i = 0; i < n; i++) values[i] = to[i];
        if (to != staged) PyMem_Free(to);
        Py_DECREF(seq);
    }
    RealFn fn = (RealFn)p[0];
    return PyLong_FromLong(fn(p[1], (const unsigned int *)p[2], n, values));
}

static PyObject *py_transfer(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    void *p[8];
    if (pointers(args, nargs, 8, "transfer(get, source, source_vr, set, target, target_vr, "
                                 "n, values)", p) < 0) return NULL;
    RealFn get = (RealFn)p[0], set = (RealFn)p[3];
    size_t n = (size_t)p[6];
    double *values = (double *)p[7];
    int status = get(p[1], (const unsigned int *)p[2], n, values);
    if (status > 1) return PyLong_FromLong(16 + status);
    status = set(p[4], (const unsigned int *)p[5], n, values);
    return PyLong_FromLong(status > 1 ? 32 + status : 0);
}

static PyObject *py_do_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    void *fn, *component;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "do_step(fn, component, t, h) takes 4 arguments");
        return NULL;
    }
    if (pointer(args[0], &fn) < 0 || pointer(args[1], &component) < 0) return NULL;
    double t = PyFloat_AsDouble(args[2]);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    double h = PyFloat_AsDouble(args[3]);
    if (h == -1.0 && PyErr_Occurred()) return NULL;
    int status;
    Py_BEGIN_ALLOW_THREADS
    status = ((DoStepFn)fn)(component, t, h, 1);
    Py_END_ALLOW_THREADS
    return PyLong_FromLong(status);
}

static PyMethodDef methods[] = {
    {"real", (PyCFunction)(void (*)(void))py_real, METH_FASTCALL,
     "real(fn, component, vr, n, values[, new]) -> status: fmi2GetReal or fmi2SetReal"},
    {"transfer", (PyCFunction)(void (*)(void))py_transfer, METH_FASTCALL,
     "transfer(get, source, source_vr, set, target, target_vr, n, values) -> code"},
    {"do_step", (PyCFunction)(void (*)(void))py_do_step, METH_FASTCALL,
     "do_step(fn, component, t, h) -> status (GIL released during the call)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_fmi_calls",
    "The master's per-step FMI calls made from C (see harness/_fmi_calls.c).", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__fmi_calls(void) { return PyModule_Create(&module); }
