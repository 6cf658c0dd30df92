/* The plant's inner loop compiled (plant/dynamics_core.h) as a Python extension:
 * plant/integrate.py calls it when it is built. tests/test_dynamics_kernel.py holds it to the
 * Python definition bit for bit; the Python code stays the readable definition and is
 * itself held to an RNEA.
 *
 *   accelerations(coeffs, kt, q, qd, current, tau_d, f_tip) -> qdd
 *   advance_rk4(coeffs, kt, q, qd, current, tau_d, f_tip, h, n) -> (q, qd) after n steps of h
 *   advance_rk4_lag(coeffs, kt, q, qd, current, tau_d, f_tip, h, n, i_a, tau_a)
 *       -> (q, qd, i_a) after n steps of h with the actuator lag (current: the command)
 *
 * coeffs is plant.params.InertiaCoefficients (a1, a2, a3, b12, b13, b23, l1, l2, l3);
 * vectors are sequences of floats. Errors are Python's: ValueError("math domain error")
 * for an infinite angle, numpy.linalg.LinAlgError when H is not positive definite.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "dynamics_core.h"

static PyObject *LinAlgError;  /* numpy.linalg.LinAlgError, looked up at import */

static int floats(PyObject *obj, double *out, Py_ssize_t n, const char *what)
{
    PyObject *seq = PySequence_Fast(obj, what);
    if (!seq) return -1;
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", what, n,
                     PySequence_Fast_GET_SIZE(seq));
        Py_DECREF(seq);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(items[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) { Py_DECREF(seq); return -1; }
    }
    Py_DECREF(seq);
    return 0;
}

/* a core error code as the Python definition's exception */
static int raise_for(int code)
{
    if (code == ARM_NOT_PD) PyErr_SetString(LinAlgError, "matrix is not positive definite");
    else PyErr_SetString(PyExc_ValueError, "math domain error");
    return -1;
}


static PyObject *triple(const double v[3])
{
    return Py_BuildValue("(ddd)", v[0], v[1], v[2]);
}

/* the seven leading arguments shared by both functions */
static int parse(PyObject *const *args, Coeffs *k, double q[3], double qd[3], Load *u)
{
    double c[9];
    if (floats(args[0], c, 9, "coeffs") < 0) return -1;
    k->a1 = c[0]; k->a2 = c[1]; k->a3 = c[2];
    k->b12 = c[3]; k->b13 = c[4]; k->b23 = c[5];
    k->l1 = c[6]; k->l2 = c[7]; k->l3 = c[8];
    u->kt = PyFloat_AsDouble(args[1]);
    if (u->kt == -1.0 && PyErr_Occurred()) return -1;
    if (floats(args[2], q, 3, "q") < 0 || floats(args[3], qd, 3, "qd") < 0
        || floats(args[4], u->current, 3, "current") < 0
        || floats(args[5], u->tau_d, 3, "tau_d") < 0
        || floats(args[6], u->f_tip, 2, "f_tip") < 0) return -1;
    return 0;
}

static PyObject *py_accelerations(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    Coeffs k;
    Load u;
    double q[3], qd[3], out[3];
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "accelerations(coeffs, kt, q, qd, current, tau_d, "
                                         "f_tip) takes 7 arguments");
        return NULL;
    }
    if (parse(args, &k, q, qd, &u) < 0) return NULL;
    int e = joint_accelerations(&k, q, qd, &u, out);
    if (e < 0) return raise_for(e), NULL;
    return triple(out);
}

/* the arguments both advance functions start with: (coeffs, kt, q, qd, current, tau_d,
 * f_tip, h, n) */
static int parse_advance(PyObject *const *args, Coeffs *k, double q[3], double qd[3], Load *u,
                         double *h, long *n)
{
    if (parse(args, k, q, qd, u) < 0) return -1;
    *h = PyFloat_AsDouble(args[7]);
    if (*h == -1.0 && PyErr_Occurred()) return -1;
    *n = PyLong_AsLong(args[8]);
    if (*n == -1 && PyErr_Occurred()) return -1;
    return 0;
}

static PyObject *py_advance_rk4(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    Coeffs k;
    Load u;
    double q[3], qd[3], h;
    long n;
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError, "advance_rk4(coeffs, kt, q, qd, current, tau_d, "
                                         "f_tip, h, n) takes 9 arguments");
        return NULL;
    }
    if (parse_advance(args, &k, q, qd, &u, &h, &n) < 0) return NULL;
    for (long i = 0; i < n; i++) {
        int e = step_rk4(&k, q, qd, &u, h);
        if (e < 0) return raise_for(e), NULL;
    }
    PyObject *pq = triple(q), *pqd = pq ? triple(qd) : NULL;
    if (!pqd) { Py_XDECREF(pq); return NULL; }
    return Py_BuildValue("(NN)", pq, pqd);
}

static PyObject *py_advance_rk4_lag(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    Coeffs k;
    Load u;
    double q[3], qd[3], ia[3], h;
    long n;
    if (nargs != 11) {
        PyErr_SetString(PyExc_TypeError, "advance_rk4_lag(coeffs, kt, q, qd, current, tau_d, "
                                         "f_tip, h, n, i_a, tau_a) takes 11 arguments");
        return NULL;
    }
    if (parse_advance(args, &k, q, qd, &u, &h, &n) < 0) return NULL;
    if (floats(args[9], ia, 3, "i_a") < 0) return NULL;
    double tau_a = PyFloat_AsDouble(args[10]);
    if (tau_a == -1.0 && PyErr_Occurred()) return NULL;
    double decay_half, decay;
    lag_decays(tau_a, h, &decay_half, &decay);
    for (long i = 0; i < n; i++) {
        int e = step_rk4_lag(&k, q, qd, ia, &u, h, decay_half, decay);
        if (e < 0) return raise_for(e), NULL;
    }
    return Py_BuildValue("((ddd)(ddd)(ddd))", q[0], q[1], q[2], qd[0], qd[1], qd[2],
                         ia[0], ia[1], ia[2]);
}

static PyMethodDef methods[] = {
    {"accelerations", (PyCFunction)(void (*)(void))py_accelerations, METH_FASTCALL,
     "accelerations(coeffs, kt, q, qd, current, tau_d, f_tip) -> qdd"},
    {"advance_rk4", (PyCFunction)(void (*)(void))py_advance_rk4, METH_FASTCALL,
     "advance_rk4(coeffs, kt, q, qd, current, tau_d, f_tip, h, n) -> (q, qd)"},
    {"advance_rk4_lag", (PyCFunction)(void (*)(void))py_advance_rk4_lag, METH_FASTCALL,
     "advance_rk4_lag(coeffs, kt, q, qd, current, tau_d, f_tip, h, n, i_a, tau_a) "
     "-> (q, qd, i_a)"},
    {NULL, NULL, 0, NULL},
};

static int module_exec(PyObject *module)
{
    (void)module;
    if (!LinAlgError) {
        PyObject *linalg = PyImport_ImportModule("numpy.linalg");
        if (!linalg) return -1;
        LinAlgError = PyObject_GetAttrString(linalg, "LinAlgError");  /* kept for good */
        Py_DECREF(linalg);
        if (!LinAlgError) return -1;
    }
    return 0;
}

static PyModuleDef_Slot slots[] = {{Py_mod_exec, (void *)module_exec}, {0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "_dynamics_kernel",
    "The plant's RK4 step and accelerations compiled (see plant/integrate.py).", 0, methods,
    slots, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__dynamics_kernel(void) { return PyModuleDef_Init(&module_def); }
