/* The AFCAFL controller in plain C: see law.h. Each function names the Python it mirrors;
 * the arithmetic is that function's, operation for operation, left to right. */
#include "law.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#endif
#include "../../plant/dynamics_core.h"      /* tip_terms; inertia_terms: the model IN */
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

/* --- configuration --------------------------------------------------------------------- */

void afc_config_default(afc_config *c) {
    memset(c, 0, sizeof *c);
    c->mode = AFC_AFCAFL;                     /* the FMU's default */
    c->Kp = 800.0;
    c->Kd = 600.0;
    c->Kt = 0.263;
    c->l[0] = 0.25; c->l[1] = 0.2236; c->l[2] = 0.2;
    c->phi0 = 0.379083;
    c->m[0] = 0.25; c->m[1] = 0.2236; c->m[2] = 0.2;
    c->m_payload = 0.01;
    c->Td_filter = 0.0;
    c->IN_scale = 1.0;
    c->IN_sample_period = 0.0;
    c->jacobian_min_det = 1e-4;
    c->jacobian_damping = 1e-2;
}

static int bad(char *err, size_t size, const char *name, double v, const char *what) {
    char r[40];
    fzs_repr_float(v, r, sizeof r);
    if (err && size) snprintf(err, size, "%s = %s %s", name, r, what);
    return AFC_BAD_CONFIG;
}

typedef struct { const char *name; double value; } Named;

int afc_config_check(const afc_config *c, char *err, size_t size) {
    /* PDGains (built first by the FMU) */
    if (!(isfinite(c->Kp) && c->Kp > 0)) return bad(err, size, "Kp", c->Kp,
                                                   "must be positive and finite");
    if (!(isfinite(c->Kd) && c->Kd > 0)) return bad(err, size, "Kd", c->Kd,
                                                   "must be positive and finite");
    /* ControllerConfig.__post_init__, in its order */
    Named positive[] = {{"Kt", c->Kt}, {"jacobian_damping", c->jacobian_damping},
                        {"IN_scale", c->IN_scale}, {"l[1]", c->l[0]}, {"l[2]", c->l[1]},
                        {"l[3]", c->l[2]}};
    Named nonnegative[] = {{"Td_filter", c->Td_filter},
                           {"IN_sample_period", c->IN_sample_period},
                           {"jacobian_min_det", c->jacobian_min_det}};
    size_t np = sizeof positive / sizeof *positive, nn = sizeof nonnegative / sizeof *nonnegative;
    for (size_t i = 0; i < np + nn + 1; i++) {
        Named v = i < np ? positive[i] : i < np + nn ? nonnegative[i - np]
                                                     : (Named){"phi0", c->phi0};
        if (!isfinite(v.value)) return bad(err, size, v.name, v.value, "is not finite");
    }
    for (size_t i = 0; i < np; i++)
        if (positive[i].value <= 0) return bad(err, size, positive[i].name, positive[i].value,
                                               "must be > 0");
    for (size_t i = 0; i < nn; i++)
        if (nonnegative[i].value < 0) return bad(err, size, nonnegative[i].name,
                                                 nonnegative[i].value, "must be >= 0");
    if (c->mode < AFC_PD || c->mode > AFC_MODEL) {
        if (err && size) snprintf(err, size, "mode = %d is not a controller mode (1 pd, 2 "
                                  "afcafl, 3 afcafl_full, 4 afc_model)", c->mode);
        return AFC_BAD_CONFIG;
    }
    if (c->mode == AFC_MODEL) {
        /* plant.params.validate of ArmParameters(l, m, m_payload, Kt) */
        const char *mn[3] = {"m[1]", "m[2]", "m[3]"};
        for (int i = 0; i < 3; i++) {
            if (!isfinite(c->m[i])) return bad(err, size, mn[i], c->m[i], "is not finite");
            if (c->m[i] <= 0) return bad(err, size, mn[i], c->m[i], "must be > 0");
        }
        if (!isfinite(c->m_payload)) return bad(err, size, "m_payload", c->m_payload,
                                                "is not finite");
        if (c->m_payload < 0) return bad(err, size, "m_payload", c->m_payload, "must be >= 0");
    }
    return AFC_OK;
}

/* plant.params._inertia_coefficients of the point-mass arm (com = l, no link inertia) */
static void model_coefficients(afc_controller *c) {
    const afc_config *g = &c->config;
    double l1 = g->l[0], l2 = g->l[1], l3 = g->l[2];
    double m1 = g->m[0], m2 = g->m[1];
    double c1 = l1, c2 = l2;
    double i1 = 0.0, i2 = 0.0;
    /* link3_with_payload */
    double m3_link = g->m[2], c3_link = l3, i3_link = 0.0, mp = g->m_payload;
    double m3 = m3_link + mp;
    double c3 = (m3_link * c3_link + mp * l3) / m3;
    double i3 = i3_link + m3_link * pow(c3_link - c3, 2.0) + mp * pow(l3 - c3, 2.0);
    c->coeffs.a1 = i1 + m1 * c1 * c1 + (m2 + m3) * l1 * l1;
    c->coeffs.a2 = i2 + m2 * c2 * c2 + m3 * l2 * l2;
    c->coeffs.a3 = i3 + m3 * c3 * c3;
    c->coeffs.b12 = (m2 * c2 + m3 * l2) * l1;
    c->coeffs.b13 = m3 * c3 * l1;
    c->coeffs.b23 = m3 * c3 * l2;
    c->coeffs.l1 = l1; c->coeffs.l2 = l2; c->coeffs.l3 = l3;
}

int afc_controller_init(afc_controller *c, const afc_config *cfg, const fzs_estimator *est,
                        char *err, size_t size) {
    memset(c, 0, sizeof *c);
    int rc = afc_config_check(cfg, err, size);
    if (rc != AFC_OK) return rc;
    c->config = *cfg;
    if (cfg->mode == AFC_MODEL) {
        model_coefficients(c);
        return AFC_OK;
    }
    int wanted = cfg->mode == AFC_AFCAFL_FULL ? FZS_FULL : FZS_DIAGONAL;
    const char *kind = wanted == FZS_FULL ? "full" : "diagonal";
    static const char *labels[] = {"", "pd", "afcafl", "afcafl_full", "afc_model"};
    if (!est || est->structure == FZS_NOT_IN) {
        if (err && size) snprintf(err, size, "mode %s needs a %s IN system%s%s",
                                  labels[cfg->mode], kind, est ? ": " : ", got none",
                                  est ? est->not_in_reason : "");
        return AFC_BAD_CONFIG;
    }
    if (est->structure != wanted) {
        if (err && size) snprintf(err, size, "%s is a %s IN system; mode %s needs a %s one",
                                  est->name, est->structure == FZS_FULL ? "full" : "diagonal",
                                  labels[cfg->mode], kind);
        return AFC_BAD_CONFIG;
    }
    c->estimator = est;
    c->work = malloc(fz_work_size(&est->system));
    if (!c->work) {
        if (err && size) snprintf(err, size, "out of memory");
        return AFC_NO_MEMORY;
    }
    return AFC_OK;
}

void afc_controller_free(afc_controller *c) {
    free(c->work);
    memset(c, 0, sizeof *c);
}

void afc_state_init(afc_state *s) {
    memset(s, 0, sizeof *s);                  /* None, 0.0, None, 0.0 */
}

/* --- rmac.py --------------------------------------------------------------------------- */

static double det3(double a[3][3]) {
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]));
}

/* Cramer's rule, rmac._solve3 */
static void solve3(double a[3][3], const double b[3], double det, double x[3]) {
    double a11 = a[0][0], a12 = a[0][1], a13 = a[0][2];
    double a21 = a[1][0], a22 = a[1][1], a23 = a[1][2];
    double a31 = a[2][0], a32 = a[2][1], a33 = a[2][2];
    double b1 = b[0], b2 = b[1], b3 = b[2];
    x[0] = (b1 * (a22 * a33 - a23 * a32) - a12 * (b2 * a33 - a23 * b3)
            + a13 * (b2 * a32 - a22 * b3)) / det;
    x[1] = (a11 * (b2 * a33 - a23 * b3) - b1 * (a21 * a33 - a23 * a31)
            + a13 * (a21 * b3 - b2 * a31)) / det;
    x[2] = (a11 * (a22 * b3 - b2 * a32) - a12 * (a21 * b3 - b2 * a31)
            + b1 * (a21 * a32 - a22 * a31)) / det;
}

/* rmac.damped_solve; Python's sum() starts from the integer 0 and adds left to right
 * (plain additions up to Python 3.11; 3.12 made sum() of floats compensated) */
static void damped_solve(double a[3][3], const double b[3], double damping,
                         double x[3]) {
    double aat[3][3], y[3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += a[i][k] * a[j][k];
            aat[i][j] = s + (i == j ? damping * damping : 0.0);
        }
    solve3(aat, b, det3(aat), y);
    for (int i = 0; i < 3; i++) {
        double s = 0.0;
        for (int k = 0; k < 3; k++) s += a[k][i] * y[k];
        x[i] = s;
    }
}

/* rmac.joint_acceleration_reference (with task_acceleration) */
static void rmac(const afc_config *g, const afc_inputs *in, afc_output *out) {
    TipTerms kin;
    tip_terms(g->l, in->q, in->qd, &kin);
    const double *q = in->q, *qd = in->qd;
    double pos[3] = {kin.x, kin.y, q[0] + q[1] + q[2]};
    double vel[3] = {kin.xd, kin.yd, qd[0] + qd[1] + qd[2]};
    double ref[3] = {in->x_ref, in->y_ref, g->phi0};
    double ref_d[3] = {in->xd_ref, in->yd_ref, 0.0};
    double ref_dd[3] = {in->xdd_ref, in->ydd_ref, 0.0};
    double kp = g->Kp, kd = g->Kd;
    for (int i = 0; i < 3; i++)
        out->xdd_ref[i] = ref_dd[i] + kd * (ref_d[i] - vel[i]) + kp * (ref[i] - pos[i]);
    double rhs[3] = {out->xdd_ref[0] - kin.jdqd_x, out->xdd_ref[1] - kin.jdqd_y,
                     out->xdd_ref[2]};
    double ja[3][3] = {{kin.jx[0], kin.jx[1], kin.jx[2]}, {kin.jy[0], kin.jy[1], kin.jy[2]},
                       {1.0, 1.0, 1.0}};
    double det = det3(ja);
    out->damped = !(fabs(det) >= g->jacobian_min_det);   /* also catches a NaN determinant */
    if (out->damped) damped_solve(ja, rhs, g->jacobian_damping, out->qdd_ref);
    else solve3(ja, rhs, det, out->qdd_ref);
    for (int i = 0; i < 3; i++) out->task_error[i] = ref[i] - pos[i];
    out->det_ja = det;
}

/* --- afc.py and law.py ----------------------------------------------------------------- */

static void sym3_times(const double m[6], const double v[3], double out[3]) {
    double m11 = m[0], m12 = m[1], m13 = m[2], m22 = m[3], m23 = m[4], m33 = m[5];
    out[0] = m11 * v[0] + m12 * v[1] + m13 * v[2];
    out[1] = m12 * v[0] + m22 * v[1] + m23 * v[2];
    out[2] = m13 * v[0] + m23 * v[1] + m33 * v[2];
}

/* law._sample_due */
static int sample_due(const afc_config *g, const afc_state *s, double t) {
    double at = fabs(t);
    return g->IN_sample_period == 0 || !s->has_in_held
           || t >= s->next_sample - 1e-9 * (at > 1.0 ? at : 1.0);
}

int afc_same_outputs_at(const afc_controller *c, const afc_state *s, double t1, double t2) {
    return t1 == t2 || sample_due(&c->config, s, t1) == sample_due(&c->config, s, t2);
}

void afc_estimate(afc_controller *c, const double q[3], double inertia[6]) {
    if (c->config.mode == AFC_MODEL) {        /* estimators.ModelInertia */
        Coeffs k = {c->coeffs.a1, c->coeffs.a2, c->coeffs.a3, c->coeffs.b12, c->coeffs.b13,
                    c->coeffs.b23, c->coeffs.l1, c->coeffs.l2, c->coeffs.l3};
        inertia_terms(&k, q[1], q[2], inertia);
        return;
    }
    fzs_inertia(c->estimator, q, inertia, c->work);
}

int afc_control(afc_controller *c, const afc_state *s, double t, const afc_inputs *in,
                afc_output *out) {
    const afc_config *g = &c->config;
    const double *v = (const double *)(const void *)in;
    for (size_t i = 0; i < sizeof *in / sizeof(double); i++)
        if (!isfinite(v[i])) {
            double *o = (double *)(void *)out;
            for (size_t k = 0; k < offsetof(afc_output, damped) / sizeof(double); k++)
                o[k] = NAN;
            out->damped = 0;
            return AFC_NONFINITE_INPUT;
        }
    rmac(g, in, out);
    double *inertia = out->inertia;
    if (sample_due(g, s, t)) {
        afc_estimate(c, in->q, inertia);
        if (g->IN_scale != 1.0)
            for (int i = 0; i < 6; i++) inertia[i] = g->IN_scale * inertia[i];
    } else {
        memcpy(inertia, s->in_held, sizeof s->in_held);
    }
    /* afc.disturbance_estimate */
    double iq[3];
    sym3_times(inertia, in->qdd, iq);
    for (int i = 0; i < 3; i++) out->td_raw[i] = in->tau[i] - iq[i];
    double td[3] = {out->td_raw[0], out->td_raw[1], out->td_raw[2]};
    if (g->Td_filter > 0 && s->has_td_filtered) {
        double a = s->last_step / (g->Td_filter + s->last_step);
        const double *prev = s->td_filtered;
        for (int i = 0; i < 3; i++) td[i] = prev[i] + a * (out->td_raw[i] - prev[i]);
    }
    memcpy(out->td_estimate, td, sizeof td);
    /* afc.afc_current */
    double m[3], ic[3];
    sym3_times(inertia, out->qdd_ref, m);
    double kt = g->Kt;
    for (int i = 0; i < 3; i++) ic[i] = m[i] / kt;
    if (g->mode == AFC_PD)
        for (int i = 0; i < 3; i++) out->current[i] = ic[i];
    else
        for (int i = 0; i < 3; i++) out->current[i] = ic[i] + td[i] / kt;
    return AFC_OK;
}

void afc_advance(const afc_controller *c, afc_state *s, const afc_output *out, double t,
                 double h) {
    const afc_config *g = &c->config;
    if (g->IN_sample_period > 0 && sample_due(g, s, t)) {
        double period = g->IN_sample_period;
        memcpy(s->in_held, out->inertia, sizeof s->in_held);
        s->has_in_held = 1;
        s->next_sample = (floor(t / period + 1e-9) + 1) * period;
    }
    s->has_td_filtered = 1;
    memcpy(s->td_filtered, out->td_estimate, sizeof s->td_filtered);
    s->last_step = h;
}
