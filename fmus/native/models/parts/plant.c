/* The plant part of the standalone models (plant.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant.h"
#include "model_info.h"

/* the solver numbers (plant_fmu.SOLVER); rk4 alone runs here */
#define SOLVER_RK4 1
/* more RK4 sub-steps in one doStep than this: the step is discarded (a host would hang) */
#define MAX_SUBSTEPS 100000000.0

/* plant.params._inertia_coefficients of the point-mass arm (com = l, no link inertia), with
 * link3_with_payload: the operations of the Python definition */
static void plant_inertia_coefficients(const double l[3], const double mass[3], double mp,
                                       Coeffs *k)
{
    double l1 = l[0], l2 = l[1], l3 = l[2];
    double m1 = mass[0], m2 = mass[1];
    double c1 = l1, c2 = l2;
    double i1 = 0.0, i2 = 0.0;
    double m3_link = mass[2], c3_link = l3, i3_link = 0.0;
    double m3 = m3_link + mp;
    double c3 = (m3_link * c3_link + mp * l3) / m3;
    double i3 = i3_link + m3_link * pow(c3_link - c3, 2.0) + mp * pow(l3 - c3, 2.0);
    k->a1 = i1 + m1 * c1 * c1 + (m2 + m3) * l1 * l1;
    k->a2 = i2 + m2 * c2 * c2 + m3 * l2 * l2;
    k->a3 = i3 + m3 * c3 * c3;
    k->b12 = (m2 * c2 + m3 * l2) * l1;
    k->b13 = m3 * c3 * l1;
    k->b23 = m3 * c3 * l2;
    k->l1 = l1;
    k->l2 = l2;
    k->l3 = l3;
}

void plant_set_arm(PlantCore *c, const double *reals, const PlantParameters *p)
{
    plant_inertia_coefficients(&reals[p->l], &reals[p->m], reals[p->m_payload], &c->k);
    c->kt = reals[p->Kt];
    c->tau_a = reals[p->tau_a];
    c->lagged = c->tau_a > 0;
    c->max_substep = reals[p->max_substep];
}

/* plant.params._check of one value: 0, or 1 with the message in err */
static int plant_check_value(const char *name, double v, int positive, int nonnegative,
                             char *err, size_t size)
{
    char r[40];
    sa_repr(v, r, sizeof r);
    if (!isfinite(v)) { snprintf(err, size, "%s = %s is not finite", name, r); return 1; }
    if (positive && v <= 0) { snprintf(err, size, "%s = %s must be > 0", name, r); return 1; }
    if (nonnegative && v < 0) { snprintf(err, size, "%s = %s must be >= 0", name, r); return 1; }
    return 0;
}

int plant_check(const double *v, const fmi2Integer *ints, const PlantParameters *p,
                const char *model, char *err, size_t size)
{
    const char *const *real_names = p->real_names;
    /* ArmParameters (plant.params.validate): l, m, m_payload, Kt, tau_a */
    for (int i = 0; i < 3; i++)
        if (plant_check_value(real_names[p->l + i], v[p->l + i], 1, 0, err, size)) return 1;
    for (int i = 0; i < 3; i++)
        if (plant_check_value(real_names[p->m + i], v[p->m + i], 1, 0, err, size)) return 1;
    if (plant_check_value("m_payload", v[p->m_payload], 0, 1, err, size)) return 1;
    if (plant_check_value("Kt", v[p->Kt], 1, 0, err, size)) return 1;
    if (plant_check_value("tau_a", v[p->tau_a], 0, 1, err, size)) return 1;
    int solver = ints[p->solver];
    if (solver < 1 || solver > p->solver_count) {
        snprintf(err, size, "solver = %d is not a valid %s (%s)", solver, p->solver_name,
                 p->solver_legend);
        return 1;
    }
    if (solver != SOLVER_RK4) {
        if (strcmp(model, "ThreeLinkArm") == 0)
            snprintf(err, size, "solver = %d (%s) needs the Python FMU of ThreeLinkArm "
                     "(fmus/build/ThreeLinkArm.fmu, with scipy); this standalone C build "
                     "integrates with rk4 only", solver, p->solver_items[solver - 1]);
        else
            snprintf(err, size, "solver = %d (%s) needs the Python FMU of ThreeLinkArm "
                     "(fmus/build/ThreeLinkArm.fmu, with scipy, coupled with the controller "
                     "by a master); %s integrates with rk4 only", solver,
                     p->solver_items[solver - 1], model);
        return 1;
    }
    const int positive[3] = {p->max_substep, p->rtol, p->atol};
    for (int i = 0; i < 3; i++) {
        double x = v[positive[i]];
        if (!(isfinite(x) && x > 0)) {
            char r[40];
            sa_repr(x, r, sizeof r);
            snprintf(err, size, "%s = %s must be positive and finite", real_names[positive[i]],
                     r);
            return 1;
        }
    }
    if (ints[p->max_evaluations] < 1) {
        snprintf(err, size, "max_evaluations = %d must be >= 1", ints[p->max_evaluations]);
        return 1;
    }
    return 0;
}

void plant_start(PlantCore *c, const double *reals, const PlantParameters *p)
{
    for (int i = 0; i < 3; i++) {
        c->q[i] = reals[p->q0 + i];
        c->qd[i] = reals[p->qd0 + i];
        c->ia[i] = 0.0;
    }
}

void plant_load(const PlantCore *c, const double current[3], const double tau_d[3],
                const double f_tip[2], int actual, Load *u)
{
    u->kt = c->kt;
    for (int i = 0; i < 3; i++) {
        u->current[i] = actual && c->lagged ? c->ia[i] : current[i];
        u->tau_d[i] = tau_d[i];
    }
    u->f_tip[0] = f_tip[0];
    u->f_tip[1] = f_tip[1];
}

const char *plant_error_text(int e)
{
    return e == ARM_DOMAIN ? "ValueError: math domain error (an infinite angle)"
                           : "LinAlgError: matrix is not positive definite (the inertia matrix)";
}

/* substeps(dt, max_substep) of plant.integrate */
static double plant_substeps(double dt, double max_substep)
{
    double n = ceil(dt / max_substep * (1.0 - 1e-12));
    return n > 1.0 ? n : 1.0;
}

static double plant_max_abs(const double v[3])
{
    double m = fabs(v[0]);
    if (fabs(v[1]) > m) m = fabs(v[1]);
    if (fabs(v[2]) > m) m = fabs(v[2]);
    return m;
}

fmi2Status plant_advance(FmiInstance *inst, PlantCore *c, const Load *u, double t, double h)
{
    double nd = plant_substeps(h, c->max_substep);
    if (!(nd <= MAX_SUBSTEPS)) {
        char a[40], b[40], r[40];
        sa_g(t, 9, a, sizeof a);
        sa_g(t + h, 9, b, sizeof b);
        sa_repr(c->max_substep, r, sizeof r);
        fmi_log(inst, fmi2Discard, NULL, "doStep rejected: the step from %s s to %s s "
                "needs %.3g RK4 sub-steps of at most max_substep = %s s (this build takes at "
                "most %.0f): the state is unchanged", a, b, nd, r, MAX_SUBSTEPS);
        return fmi2Discard;
    }
    long n = (long)nd;
    double hs = h / (double)n;
    double q[3], qd[3], ia[3], decay_half = 0.0, decay = 0.0;
    memcpy(q, c->q, sizeof q);
    memcpy(qd, c->qd, sizeof qd);
    memcpy(ia, c->ia, sizeof ia);
    if (c->lagged) lag_decays(c->tau_a, hs, &decay_half, &decay);
    for (long k = 0; k < n; k++) {
        double q0[3], qd0[3];
        memcpy(q0, q, sizeof q);
        memcpy(qd0, qd, sizeof qd);
        int e = c->lagged ? step_rk4_lag(&c->k, q, qd, ia, u, hs, decay_half, decay)
                          : step_rk4(&c->k, q, qd, u, hs);
        int finite = e == 0;
        for (int i = 0; finite && i < 3; i++)
            finite = isfinite(q[i]) && isfinite(qd[i]) && (!c->lagged || isfinite(ia[i]));
        if (!finite) {  /* integrate._rk4_failure's message */
            char a[40], b[40], cc[40], mq[40], mqd[40];
            sa_g(t + (double)k * hs, 9, a, sizeof a);
            sa_g(t, 9, b, sizeof b);
            sa_g(t + h, 9, cc, sizeof cc);
            sa_g(plant_max_abs(q0), 3, mq, sizeof mq);
            sa_g(plant_max_abs(qd0), 3, mqd, sizeof mqd);
            fmi_log(inst, fmi2Discard, NULL, "doStep rejected: rk4: the state or its "
                    "acceleration overflowed to non-finite values in sub-step %ld of %ld "
                    "(from |q| <= %s rad, |qd| <= %s rad/s), at t = %s s (in the step from "
                    "%s s to %s s)", k + 1, n, mq, mqd, a, b, cc);
            return fmi2Discard;
        }
    }
    memcpy(c->q, q, sizeof q);
    memcpy(c->qd, qd, sizeof qd);
    if (c->lagged) memcpy(c->ia, ia, sizeof ia);
    return fmi2OK;
}

void plant_get_states(const PlantCore *c, double x[PLANT_N_STATES])
{
    memcpy(x, c->q, sizeof c->q);
    memcpy(x + 3, c->qd, sizeof c->qd);
    memcpy(x + 6, c->ia, sizeof c->ia);
}

void plant_set_states(PlantCore *c, const double x[PLANT_N_STATES])
{
    memcpy(c->q, x, sizeof c->q);
    memcpy(c->qd, x + 3, sizeof c->qd);
    memcpy(c->ia, x + 6, sizeof c->ia);
}

int plant_derivatives(const PlantCore *c, const double current[3], const double tau_d[3],
                      const double f_tip[2], double dx[PLANT_N_STATES], double torque[3])
{
    Load u;  /* the torque of the actual current */
    plant_load(c, current, tau_d, f_tip, 1, &u);
    int e = joint_accelerations(&c->k, c->q, c->qd, &u, dx + 3);
    if (e < 0) return e;
    for (int i = 0; i < 3; i++) {
        dx[i] = c->qd[i];
        dx[6 + i] = c->lagged ? (current[i] - c->ia[i]) / c->tau_a : 0.0;
        if (torque) torque[i] = u.kt * u.current[i];
    }
    return 0;
}
