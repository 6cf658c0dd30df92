/* The plant's inner loop in plain C (no Python): included by the Python extension
 * plant/_dynamics_kernel.c and by the standalone plant FMU, so both run the same code.
 *
 * The same equations as plant/dynamics.py (inertia_terms, bias_terms, solve_sym3,
 * generalized_forces, accelerations) and plant/integrate.py (step_rk4), written with the
 * same operations in the same order, so that they give the same doubles as the Python
 * definition (IEEE arithmetic, the same libm, no contraction into fused multiply-adds: compile
 * with -ffp-contract=off). tests/test_dynamics_kernel.py holds the two bit for bit. Every
 * function returns ARM_OK or an error code (ARM_DOMAIN, ARM_NOT_PD).
 *
 * The actuator lag (tau_a > 0, integrate.step_rk4_lag) is a step of its own, step_rk4_lag;
 * step_rk4 is the ideal current source (tau_a = 0) and stays exactly what it was.
 */
#ifndef AFCAFL_DYNAMICS_CORE_H
#define AFCAFL_DYNAMICS_CORE_H

#include <math.h>

/* plant.params.InertiaCoefficients */
typedef struct { double a1, a2, a3, b12, b13, b23, l1, l2, l3; } Coeffs;

/* what the functions return: 0, or why they could not */
enum { ARM_OK = 0, ARM_DOMAIN = -1 /* an infinite angle */, ARM_NOT_PD = -2 /* H */ };

typedef struct {
    double kt, current[3], tau_d[3], f_tip[2];
} Load;

/* math.sin / math.cos raise on an infinite argument; so does this (ARM_DOMAIN) */
static int finite_angle(double x) { return !isinf(x); }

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
    if (!finite_angle(a1) || !finite_angle(a12) || !finite_angle(a123)) return ARM_DOMAIN;
    double x3 = k->l3 * cos(a123), y3 = k->l3 * sin(a123);
    double x2 = k->l2 * cos(a12) + x3, y2 = k->l2 * sin(a12) + y3;
    double x1 = k->l1 * cos(a1) + x2, y1 = k->l1 * sin(a1) + y2;
    out[0] = kt * u->current[0] + u->tau_d[0] + x1 * fy - y1 * fx;
    out[1] = kt * u->current[1] + u->tau_d[1] + x2 * fy - y2 * fx;
    out[2] = kt * u->current[2] + u->tau_d[2] + x3 * fy - y3 * fx;
    return 0;
}

/* H(q) as its six entries (H11, H12, H13, H22, H23, H33), as dynamics.inertia_terms; the
 * controller's model IN (mode afc_model) too */
static void inertia_terms(const Coeffs *k, double q2, double q3, double out[6])
{
    double c2 = cos(q2), c3 = cos(q3), c23 = cos(q2 + q3);
    double t12 = k->b12 * c2, t13 = k->b13 * c23, t23 = k->b23 * c3;
    double m33 = k->a3;
    double m23 = m33 + t23;
    double m13 = m23 + t13;
    double m22 = k->a2 + m33 + 2.0 * t23;
    double m12 = m22 + t12 + t13;
    double m11 = k->a1 + m22 + 2.0 * (t12 + t13);
    out[0] = m11, out[1] = m12, out[2] = m13, out[3] = m22, out[4] = m23, out[5] = m33;
}

/* qdd = H^-1 (tau - h), as dynamics.accelerations with bias_terms and solve_sym3 inlined */
static int accelerations(const Coeffs *k, const double q[3], const double qd[3],
                         const double tau[3], double out[3])
{
    double q2 = q[1], q3 = q[2];
    if (!finite_angle(q2) || !finite_angle(q2 + q3) || !finite_angle(q3)) return ARM_DOMAIN;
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
    double m[6];
    inertia_terms(k, q2, q3, m);
    double m11 = m[0], m12 = m[1], m13 = m[2], m22 = m[3], m23 = m[4], m33 = m[5];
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
    return ARM_NOT_PD;
}

static int joint_accelerations(const Coeffs *k, const double q[3], const double qd[3],
                               const Load *u, double out[3])
{
    double tau[3];
    if (generalized_forces(k, q, u, tau) < 0) return ARM_DOMAIN;
    return accelerations(k, q, qd, tau, out);
}

/* the RK4 step with the loads of its stages at 0 (ua), h/2 (ub, two stages) and h (ue), as
 * integrate._rk4 */
static int rk4(const Coeffs *k, double q[3], double qd[3], const Load *ua, const Load *ub,
               const Load *ue, double h)
{
    double a[3], b[3], c[3], d[3], qb[3], vb[3], qc[3], vc[3], qe[3], ve[3];
    double hh = 0.5 * h;
    int e;
    if ((e = joint_accelerations(k, q, qd, ua, a)) < 0) return e;
    for (int i = 0; i < 3; i++) { qb[i] = q[i] + hh * qd[i]; vb[i] = qd[i] + hh * a[i]; }
    if ((e = joint_accelerations(k, qb, vb, ub, b)) < 0) return e;
    for (int i = 0; i < 3; i++) { qc[i] = q[i] + hh * vb[i]; vc[i] = qd[i] + hh * b[i]; }
    if ((e = joint_accelerations(k, qc, vc, ub, c)) < 0) return e;
    for (int i = 0; i < 3; i++) { qe[i] = q[i] + h * vc[i]; ve[i] = qd[i] + h * c[i]; }
    if ((e = joint_accelerations(k, qe, ve, ue, d)) < 0) return e;
    double h6 = h / 6.0;
    for (int i = 0; i < 3; i++) {
        double qn = q[i] + h6 * (qd[i] + 2.0 * (vb[i] + vc[i]) + ve[i]);
        double vn = qd[i] + h6 * (a[i] + 2.0 * (b[i] + c[i]) + d[i]);
        q[i] = qn;
        qd[i] = vn;
    }
    return 0;
}

/* one classical Runge-Kutta step, as integrate.step_rk4 */
static int step_rk4(const Coeffs *k, double q[3], double qd[3], const Load *u, double h)
{
    return rk4(k, q, qd, u, u, u, h);
}

/* The actuator lag: the motor current i_a follows the commanded current I (u->current) through
 * di_a/dt = (I - i_a) / tau_a. The command is held over a step, so i_a has the closed form
 * I + (i_a(0) - I) exp(-t / tau_a): the step advances i_a exactly (stable and accurate for any
 * h / tau_a: no stiffness) and the arm's RK4 stages see the actual current at their times
 * (0, h/2, h/2, h). decay_half = exp(-(h/2) / tau_a), decay = exp(-h / tau_a), as
 * integrate.lag_decays. */
static void lag_decays(double tau_a, double h, double *decay_half, double *decay)
{
    *decay_half = exp(-(0.5 * h) / tau_a);
    *decay = exp(-h / tau_a);
}

/* one RK4 step of the arm with the lag, as integrate.step_rk4_lag: ia (the actual current,
 * A) is advanced with q and qd */
static int step_rk4_lag(const Coeffs *k, double q[3], double qd[3], double ia[3], const Load *u,
                        double h, double decay_half, double decay)
{
    Load ua = *u, ub = *u, ue = *u;  /* the loads at the stage times: the actual current */
    for (int i = 0; i < 3; i++) {
        double gap = ia[i] - u->current[i];
        ua.current[i] = ia[i];
        ub.current[i] = u->current[i] + gap * decay_half;
        ue.current[i] = u->current[i] + gap * decay;
    }
    int e = rk4(k, q, qd, &ua, &ub, &ue, h);
    if (e < 0) return e;
    for (int i = 0; i < 3; i++) ia[i] = ue.current[i];
    return 0;
}

typedef struct { double x, y, xd, yd, jx[3], jy[3], jdqd_x, jdqd_y; } TipTerms;

/* plant.kinematics.tip_terms: the tip position, velocity, Jacobian rows and Jdot qd (the
 * plant's outputs x, y, xd, yd; the controller's RMAC) */
#if defined(__GNUC__)
__attribute__((unused))
#endif
static void tip_terms(const double l[3], const double q[3], const double qd[3], TipTerms *k) {
    double l1 = l[0], l2 = l[1], l3 = l[2];
    double q1 = q[0], q2 = q[1], q3 = q[2];
    double w1 = qd[0];
    double w2 = w1 + qd[1];
    double w3 = w2 + qd[2];
    double a12 = q1 + q2;
    double a123 = a12 + q3;
    double c1 = cos(q1), s1 = sin(q1);
    double c12 = cos(a12), s12 = sin(a12);
    double c123 = cos(a123), s123 = sin(a123);
    double x3 = l3 * c123, y3 = l3 * s123;
    double x2 = l2 * c12 + x3, y2 = l2 * s12 + y3;
    double x1 = l1 * c1 + x2, y1 = l1 * s1 + y2;
    k->jx[0] = -y1; k->jx[1] = -y2; k->jx[2] = -y3;
    k->jy[0] = x1; k->jy[1] = x2; k->jy[2] = x3;
    k->x = x1;
    k->y = y1;
    k->xd = k->jx[0] * qd[0] + k->jx[1] * qd[1] + k->jx[2] * qd[2];
    k->yd = k->jy[0] * qd[0] + k->jy[1] * qd[1] + k->jy[2] * qd[2];
    k->jdqd_x = -(l1 * c1 * w1 * w1 + l2 * c12 * w2 * w2 + x3 * w3 * w3);
    k->jdqd_y = -(l1 * s1 * w1 * w1 + l2 * s12 * w2 * w2 + y3 * w3 * w3);
}

#endif
