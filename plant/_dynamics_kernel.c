/* The plant's inner loop compiled: plant/integrate.py calls it when it is built.
 *
 * The same equations as plant/dynamics.py (inertia_terms, bias_terms, solve_sym3,
 * generalized_forces, accelerations) and plant/integrate.py (step_rk4), written with the
 * same operations in the same order, so that both give the same doubles (IEEE arithmetic,
 * the same libm, no contraction into fused multiply-adds: see -ffp-contract=off in
 * pyproject.toml). tests/test_dynamics_kernel.py holds the two bit for bit; the Python
 * code stays the readable definition and is itself held to an RNEA.
 *
 *   accelerations(coeffs, kt, q, qd, current, tau_d, f_tip) -> qdd
 *   advance_rk4(coeffs, kt, q, qd, current, tau_d, f_tip, h, n) -> (q, qd) after n steps of h
 *
 * coeffs is plant.params.InertiaCoefficients (a1, a2, a3, b12, b13, b23, l1, l2, l3);
 * vectors are sequences of floats. Errors are Python's: ValueError("math domain error")
 * for an infinite angle, numpy.linalg.LinAlgError when H is not positive definite.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

typedef struct { double a1, a2, a3, b12, b13, b23, l1, l2, l3; } Coeffs;

typedef struct {
    double kt, current[3], tau_d[3], f_tip[2];
} Load;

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

/* math.sin / math.cos raise on an infinite argument; so does this */
static int finite_angle(double x)
{
    if (isinf(x)) {
        PyErr_SetString(PyExc_ValueError, "math domain error");
        return 0;
    }
    return 1;
}

/* tau_motor + tau_d + J^T F_tip, as dynamics.generalized_forces */
static int generalized_forces(const Coeffs *k, const double q[3], const Load *u, double out[3])
{
    double kt = u->kt, fx = u->f_tip[0], fy = u->f_tip[1];
    if (fx == 0.0 && fy == 0.0) {
        for (int i = 0; i < 3; i++) out[i] = kt * u->current[i] + u->tau_d[i];
        return 0;
    }
    double a1 = q[0];
    double a12 = a1 + q[1];
    double a123 = a12 + q[2];
    if (!finite_angle(a1) || !finite_angle(a12) || !finite_angle(a123)) return -1;
    double x3 = k->l3 * cos(a123), y3 = k->l3 * sin(a123);
    double x2 = k->l2 * cos(a12) + x3, y2 = k->l2 * sin(a12) + y3;
    double x1 = k->l1 * cos(a1) + x2, y1 = k->l1 * sin(a1) + y2;
    out[0] = kt * u->current[0] + u->tau_d[0] + x1 * fy - y1 * fx;
    out[1] = kt * u->current[1] + u->tau_d[1] + x2 * fy - y2 * fx;
    out[2] = kt * u->current[2] + u->tau_d[2] + x3 * fy - y3 * fx;
    return 0;
}

/* qdd = H^-1 (tau - h), as dynamics.accelerations with bias_terms, inertia_terms and
 * solve_sym3 inlined */
static int accelerations(const Coeffs *k, const double q[3], const double qd[3],
                         const double tau[3], double out[3])
{
    double q2 = q[1], q3 = q[2];
    if (!finite_angle(q2) || !finite_angle(q2 + q3) || !finite_angle(q3)) return -1;
    double p = qd[0], r = qd[1], t = qd[2];
    /* bias_terms */
    double u = k->b12 * sin(q2);
    double v = k->b13 * sin(q2 + q3);
    double w = k->b23 * sin(q3);
    double hd11 = -2.0 * (u + v) * r - 2.0 * (v + w) * t;
    double hd12 = -(u + v) * r - (v + 2.0 * w) * t;
    double hd13 = -v * r - (v + w) * t;
    double hd22 = -2.0 * w * t;
    double hd23 = -w * t;
    double half_q2 = -p * ((u + v) * (p + r) + v * t);
    double half_q3 = -((v + w) * p * p + (v + 2.0 * w) * p * r + (v + w) * p * t + w * r * r
                       + w * r * t);
    double h1 = hd11 * p + hd12 * r + hd13 * t;
    double h2 = hd12 * p + hd22 * r + hd23 * t - half_q2;
    double h3 = hd13 * p + hd23 * r - half_q3;
    double b[3] = {tau[0] - h1, tau[1] - h2, tau[2] - h3};
    /* inertia_terms */
    double c2 = cos(q2), c3 = cos(q3), c23 = cos(q2 + q3);
    double t12 = k->b12 * c2, t13 = k->b13 * c23, t23 = k->b23 * c3;
    double m33 = k->a3;
    double m23 = m33 + t23;
    double m13 = m23 + t13;
    double m22 = k->a2 + m33 + 2.0 * t23;
    double m12 = m22 + t12 + t13;
    double m11 = k->a1 + m22 + 2.0 * (t12 + t13);
    /* solve_sym3 (Cholesky) */
    double d1 = m11;
    if (!(d1 > 0.0)) goto not_pd;
    double l11 = sqrt(d1);
    double l21 = m12 / l11;
    double l31 = m13 / l11;
    double d2 = m22 - l21 * l21;
    if (!(d2 > 0.0)) goto not_pd;
    double l22 = sqrt(d2);
    double l32 = (m23 - l31 * l21) / l22;
    double d3 = m33 - l31 * l31 - l32 * l32;
    if (!(d3 > 0.0)) goto not_pd;
    double l33 = sqrt(d3);
    double y1 = b[0] / l11;
    double y2 = (b[1] - l21 * y1) / l22;
    double y3 = (b[2] - l31 * y1 - l32 * y2) / l33;
    double x3 = y3 / l33;
    double x2 = (y2 - l32 * x3) / l22;
    double x1 = (y1 - l21 * x2 - l31 * x3) / l11;
    out[0] = x1;
    out[1] = x2;
    out[2] = x3;
    return 0;
not_pd:
    PyErr_SetString(LinAlgError, "matrix is not positive definite");
    return -1;
}

static int joint_accelerations(const Coeffs *k, const double q[3], const double qd[3],
                               const Load *u, double out[3])
{
    double tau[3];
    if (generalized_forces(k, q, u, tau) < 0) return -1;
    return accelerations(k, q, qd, tau, out);
}

/* one classical Runge-Kutta step, as integrate.step_rk4 */
static int step_rk4(const Coeffs *k, double q[3], double qd[3], const Load *u, double h)
{
    double a[3], b[3], c[3], d[3], qb[3], vb[3], qc[3], vc[3], qe[3], ve[3];
    double hh = 0.5 * h;
    if (joint_accelerations(k, q, qd, u, a) < 0) return -1;
    for (int i = 0; i < 3; i++) { qb[i] = q[i] + hh * qd[i]; vb[i] = qd[i] + hh * a[i]; }
    if (joint_accelerations(k, qb, vb, u, b) < 0) return -1;
    for (int i = 0; i < 3; i++) { qc[i] = q[i] + hh * vb[i]; vc[i] = qd[i] + hh * b[i]; }
    if (joint_accelerations(k, qc, vc, u, c) < 0) return -1;
    for (int i = 0; i < 3; i++) { qe[i] = q[i] + h * vc[i]; ve[i] = qd[i] + h * c[i]; }
    if (joint_accelerations(k, qe, ve, u, d) < 0) return -1;
    double h6 = h / 6.0;
    for (int i = 0; i < 3; i++) {
        double qn = q[i] + h6 * (qd[i] + 2.0 * (vb[i] + vc[i]) + ve[i]);
        double vn = qd[i] + h6 * (a[i] + 2.0 * (b[i] + c[i]) + d[i]);
        q[i] = qn;
        qd[i] = vn;
    }
    return 0;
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
    if (parse(args, &k, q, qd, &u) < 0 || joint_accelerations(&k, q, qd, &u, out) < 0)
        return NULL;
    return triple(out);
}

static PyObject *py_advance_rk4(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    Coeffs k;
    Load u;
    double q[3], qd[3];
    if (nargs != 9) {
        PyErr_SetString(PyExc_TypeError, "advance_rk4(coeffs, kt, q, qd, current, tau_d, "
                                         "f_tip, h, n) takes 9 arguments");
        return NULL;
    }
    if (parse(args, &k, q, qd, &u) < 0) return NULL;
    double h = PyFloat_AsDouble(args[7]);
    if (h == -1.0 && PyErr_Occurred()) return NULL;
    long n = PyLong_AsLong(args[8]);
    if (n == -1 && PyErr_Occurred()) return NULL;
    for (long i = 0; i < n; i++)
        if (step_rk4(&k, q, qd, &u, h) < 0) return NULL;
    PyObject *pq = triple(q), *pqd = pq ? triple(qd) : NULL;
    if (!pqd) { Py_XDECREF(pq); return NULL; }
    return Py_BuildValue("(NN)", pq, pqd);
}

static PyMethodDef methods[] = {
    {"accelerations", (PyCFunction)(void (*)(void))py_accelerations, METH_FASTCALL,
     "accelerations(coeffs, kt, q, qd, current, tau_d, f_tip) -> qdd"},
    {"advance_rk4", (PyCFunction)(void (*)(void))py_advance_rk4, METH_FASTCALL,
     "advance_rk4(coeffs, kt, q, qd, current, tau_d, f_tip, h, n) -> (q, qd)"},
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
