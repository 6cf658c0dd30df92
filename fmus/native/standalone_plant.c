/*
 * ThreeLinkArm, the standalone C model (no Python): the hooks of fmi2_layer.h over the plant
 * kernel plant/dynamics_core.h, doing what fmus/plant_fmu.py does, message for message.
 * The variables are the generated ThreeLinkArm_variables.h (fmus/standalone.py, from the
 * Python Var definitions).
 *
 * Everything an instance has is one PlantData (buffers, parameters in use, state): a plain
 * struct, so an FMU state is a copy of it and its serialization its bytes. The solver is
 * rk4 alone (bit for bit with the Python FMU); dop853 / lsoda need the Python FMU.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"
#include "ThreeLinkArm_variables.h"
#include "standalone_common.h"
#include "plant/dynamics_core.h"

/* the tables this file is written for: the inputs I, tau_d, F_tip one span, the outputs q ..
 * yd one span (in the order written below) */
#define N_INPUTS (SIZE_I + SIZE_tau_d + SIZE_F_tip)
typedef char inputs_contiguous[(VR_tau_d == VR_I + 3 && VR_F_tip == VR_tau_d + 3 &&
                                SIZE_F_tip == 2) ? 1 : -1];
typedef char outputs_contiguous[(VR_qd == VR_q + 3 && VR_qdd == VR_qd + 3 &&
                                 VR_tau == VR_qdd + 3 && VR_x == VR_tau + 3 &&
                                 VR_y == VR_x + 1 && VR_xd == VR_y + 1 && VR_yd == VR_xd + 1)
                                ? 1 : -1];

/* the solver numbers (plant_fmu.SOLVER); rk4 alone runs here */
#define SOLVER_RK4 1
/* more RK4 sub-steps in one doStep than this: the step is discarded (a host would hang) */
#define MAX_SUBSTEPS 100000000.0

typedef struct {
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    /* the arm in use (plant_fmu: self.arm, self.lagged, self.solver_options) */
    Coeffs k;
    double kt, tau_a, max_substep;
    int lagged;
    /* the state: q, qd and the actual motor current i_a (with tau_a > 0) */
    double q[3], qd[3], ia[3];
} PlantData;

typedef struct {
    FmiInstance *inst;
    PlantData d;
} Plant;

/* plant.params._inertia_coefficients of the point-mass arm (com = l, no link inertia), with
 * link3_with_payload: the operations of the Python definition */
static void inertia_coefficients(const double l[3], const double mass[3], double mp,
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

/* the arm of the values in the buffers (no checks) */
static void set_arm(PlantData *d)
{
    inertia_coefficients(&d->reals[VR_l], &d->reals[VR_m], d->reals[VR_m_payload], &d->k);
    d->kt = d->reals[VR_Kt];
    d->tau_a = d->reals[VR_tau_a];
    d->lagged = d->tau_a > 0;
    d->max_substep = d->reals[VR_max_substep];
}

/* plant_fmu.clear_state: the start values' arm (PAPER_ARM), at q0 at rest */
static void clear_state(PlantData *d)
{
    set_arm(d);
    d->lagged = 0;
    d->tau_a = 0.0;
    for (int i = 0; i < 3; i++) {
        d->q[i] = real_starts[VR_q0 + i];
        d->qd[i] = 0.0;
        d->ia[i] = 0.0;
    }
}

static void write_starts(PlantData *d)
{
    memcpy(d->reals, real_starts, sizeof d->reals);
    for (int i = 0; i < N_INTEGERS; i++) d->ints[i] = int_starts[i];
}

/* plant.params._check of one value: 0, or 1 with the message in err */
static int check_value(const char *name, double v, int positive, int nonnegative, char *err,
                       size_t size)
{
    char r[40];
    sa_repr(v, r, sizeof r);
    if (!isfinite(v)) { snprintf(err, size, "%s = %s is not finite", name, r); return 1; }
    if (positive && v <= 0) { snprintf(err, size, "%s = %s must be > 0", name, r); return 1; }
    if (nonnegative && v < 0) { snprintf(err, size, "%s = %s must be >= 0", name, r); return 1; }
    return 0;
}

/* plant_fmu._configure: validate the parameters (the Python FMU's messages, in its order)
 * and take the arm from them; 0, or 1 with one line in err */
static int configure(PlantData *d, char *err, size_t size)
{
    const double *v = d->reals;
    /* ArmParameters (plant.params.validate): l, m, m_payload, Kt, tau_a */
    for (int i = 0; i < 3; i++)
        if (check_value(real_names[VR_l + i], v[VR_l + i], 1, 0, err, size)) return 1;
    for (int i = 0; i < 3; i++)
        if (check_value(real_names[VR_m + i], v[VR_m + i], 1, 0, err, size)) return 1;
    if (check_value("m_payload", v[VR_m_payload], 0, 1, err, size)) return 1;
    if (check_value("Kt", v[VR_Kt], 1, 0, err, size)) return 1;
    if (check_value("tau_a", v[VR_tau_a], 0, 1, err, size)) return 1;
    for (int i = 0; i < 6; i++) {
        int vr = i < 3 ? VR_q0 + i : VR_qd0 + i - 3;
        if (!isfinite(v[vr])) {
            char r[40];
            sa_repr(v[vr], r, sizeof r);
            snprintf(err, size, "%s = %s is not finite", real_names[vr], r);
            return 1;
        }
    }
    int solver = d->ints[VR_solver];
    if (solver < 1 || solver > CHOICES_solver_COUNT) {
        snprintf(err, size, "solver = %d is not a valid %s (%s)", solver, CHOICES_solver_NAME,
                 CHOICES_solver_LEGEND);
        return 1;
    }
    if (solver != SOLVER_RK4) {
        snprintf(err, size, "solver = %d (%s) needs the Python FMU of ThreeLinkArm "
                 "(fmus/build/ThreeLinkArm.fmu, with scipy); this standalone C build "
                 "integrates with rk4 only", solver, CHOICES_solver_ITEMS[solver - 1]);
        return 1;
    }
    const int positive[3] = {VR_max_substep, VR_rtol, VR_atol};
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
    if (d->ints[VR_max_evaluations] < 1) {
        snprintf(err, size, "max_evaluations = %d must be >= 1", d->ints[VR_max_evaluations]);
        return 1;
    }
    set_arm(d);
    return 0;
}

/* plant_fmu.initialize; `hook` names the call in the message ("enter_initialization") */
static fmi2Status initialize(Plant *p, const char *hook)
{
    char err[SA_MESSAGE_SIZE];
    if (configure(&p->d, err, sizeof err)) {
        fmi_log(p->inst, fmi2Error, NULL, "%s: %s", hook, err);
        return fmi2Error;
    }
    for (int i = 0; i < 3; i++) {
        p->d.q[i] = p->d.reals[VR_q0 + i];
        p->d.qd[i] = p->d.reals[VR_qd0 + i];
        p->d.ia[i] = 0.0;  /* with the lag, the motors start at rest */
    }
    return fmi2OK;
}

/* plant_fmu.compute_outputs at time t: q .. yd of the state and the inputs held */
static fmi2Status compute_outputs(Plant *p, double t)
{
    PlantData *d = &p->d;
    double v[N_INPUTS];
    size_t bad[N_INPUTS];
    size_t nbad = sa_read_inputs(d->reals, VR_I, N_INPUTS, v, bad);
    double raw[N_INPUTS];
    memcpy(raw, v, sizeof raw);
    if (nbad) sa_substitute(VR_I, v, bad, nbad);  /* the outputs they do not reach */
    Load u;
    u.kt = d->kt;
    for (int i = 0; i < 3; i++) {
        u.current[i] = d->lagged ? d->ia[i] : v[i];  /* the torque of the actual current */
        u.tau_d[i] = v[3 + i];
    }
    u.f_tip[0] = v[6];
    u.f_tip[1] = v[7];
    double qdd[3];
    int e = joint_accelerations(&d->k, d->q, d->qd, &u, qdd);
    if (e < 0) {
        fmi_log(p->inst, fmi2Error, NULL, "refresh: %s", e == ARM_DOMAIN ?
                "ValueError: math domain error (an infinite angle)" :
                "LinAlgError: matrix is not positive definite (the inertia matrix)");
        return fmi2Error;
    }
    TipTerms kin;  /* of the arm in use: its lengths are k's */
    double l[3] = {d->k.l1, d->k.l2, d->k.l3};
    tip_terms(l, d->q, d->qd, &kin);
    double *o = &d->reals[VR_q];
    for (int i = 0; i < 3; i++) {
        o[i] = d->q[i];
        o[3 + i] = d->qd[i];
        o[6 + i] = qdd[i];
        o[9 + i] = u.kt * u.current[i];
    }
    o[12] = kin.x;
    o[13] = kin.y;
    o[14] = kin.xd;
    o[15] = kin.yd;
    if (nbad) return sa_mask_outputs(p->inst, d->reals, t, VR_I, raw, bad, nbad);
    return fmi2OK;
}

/* --- hooks ------------------------------------------------------------------------------ */

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    (void)resources;
    Plant *p = calloc(1, sizeof *p);
    if (!p) {
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    p->inst = inst;
    write_starts(&p->d);
    clear_state(&p->d);
    memset(info, 0, sizeof *info);
    info->reals = p->d.reals;
    info->nReals = N_REALS;
    info->realAccess = real_access;
    info->realNames = real_names;
    info->ints = p->d.ints;
    info->nInts = N_INTEGERS;
    info->intAccess = int_access;
    info->intNames = int_names;
    info->nStrings = 0;
    info->nBooleans = 0;
    info->logCategories = log_categories;
    info->eagerOutputs = 1;  /* a master reads q, qd and the tip after every step */
    return p;
}

static void free_model(void *m) { free(m); }

static fmi2Status enter_initialization(void *m)
{
    return initialize(m, "enter_initialization");
}

static fmi2Status exit_initialization(void *m)
{
    Plant *p = m;
    fmi2Status s = initialize(p, "exit_initialization");
    if (s != fmi2OK) return s;
    return compute_outputs(p, fmi_time(p->inst));
}

static fmi2Status refresh(void *m)
{
    Plant *p = m;
    if (fmi_in_initialization(p->inst)) {  /* the parameters may have changed */
        fmi2Status s = initialize(p, "refresh");
        if (s != fmi2OK) return s;
    }
    return compute_outputs(p, fmi_time(p->inst));
}

/* substeps(dt, max_substep) of plant.integrate */
static double substeps(double dt, double max_substep)
{
    double n = ceil(dt / max_substep * (1.0 - 1e-12));
    return n > 1.0 ? n : 1.0;
}

static double max_abs(const double v[3])
{
    double m = fabs(v[0]);
    if (fabs(v[1]) > m) m = fabs(v[1]);
    if (fabs(v[2]) > m) m = fabs(v[2]);
    return m;
}

/* plant_fmu.step with integrate.advance / advance_lagged (rk4), then the outputs of the new
 * state (eager) */
static fmi2Status do_step(void *m, double t, double h)
{
    Plant *p = m;
    PlantData *d = &p->d;
    double v[N_INPUTS];
    size_t bad[N_INPUTS];
    size_t nbad = sa_read_inputs(d->reals, VR_I, N_INPUTS, v, bad);
    if (nbad) return sa_reject_step(p->inst, t, h, VR_I, v, bad, nbad);
    double nd = substeps(h, d->max_substep);
    if (!(nd <= MAX_SUBSTEPS)) {
        char a[40], b[40], r[40];
        sa_g(t, 9, a, sizeof a);
        sa_g(t + h, 9, b, sizeof b);
        sa_repr(d->max_substep, r, sizeof r);
        fmi_log(p->inst, fmi2Discard, NULL, "doStep rejected: the step from %s s to %s s "
                "needs %.3g RK4 sub-steps of at most max_substep = %s s (this build takes at "
                "most %.0f): the state is unchanged", a, b, nd, r, MAX_SUBSTEPS);
        return fmi2Discard;
    }
    long n = (long)nd;
    double hs = h / (double)n;
    Load u;
    u.kt = d->kt;
    memcpy(u.current, v, sizeof u.current);
    memcpy(u.tau_d, v + 3, sizeof u.tau_d);
    memcpy(u.f_tip, v + 6, sizeof u.f_tip);
    double q[3], qd[3], ia[3], decay_half = 0.0, decay = 0.0;
    memcpy(q, d->q, sizeof q);
    memcpy(qd, d->qd, sizeof qd);
    memcpy(ia, d->ia, sizeof ia);
    if (d->lagged) lag_decays(d->tau_a, hs, &decay_half, &decay);
    for (long k = 0; k < n; k++) {
        double q0[3], qd0[3];
        memcpy(q0, q, sizeof q);
        memcpy(qd0, qd, sizeof qd);
        int e = d->lagged ? step_rk4_lag(&d->k, q, qd, ia, &u, hs, decay_half, decay)
                          : step_rk4(&d->k, q, qd, &u, hs);
        int finite = e == 0;
        for (int i = 0; finite && i < 3; i++)
            finite = isfinite(q[i]) && isfinite(qd[i]) && (!d->lagged || isfinite(ia[i]));
        if (!finite) {  /* integrate._rk4_failure's message */
            char a[40], b[40], c[40], mq[40], mqd[40];
            sa_g(t + (double)k * hs, 9, a, sizeof a);
            sa_g(t, 9, b, sizeof b);
            sa_g(t + h, 9, c, sizeof c);
            sa_g(max_abs(q0), 3, mq, sizeof mq);
            sa_g(max_abs(qd0), 3, mqd, sizeof mqd);
            fmi_log(p->inst, fmi2Discard, NULL, "doStep rejected: rk4: the state or its "
                    "acceleration overflowed to non-finite values in sub-step %ld of %ld "
                    "(from |q| <= %s rad, |qd| <= %s rad/s), at t = %s s (in the step from "
                    "%s s to %s s)", k + 1, n, mq, mqd, a, b, c);
            return fmi2Discard;
        }
    }
    memcpy(d->q, q, sizeof q);
    memcpy(d->qd, qd, sizeof qd);
    if (d->lagged) memcpy(d->ia, ia, sizeof ia);
    return compute_outputs(p, t + h);
}

static fmi2Status reset(void *m)
{
    Plant *p = m;
    write_starts(&p->d);
    clear_state(&p->d);
    return fmi2OK;
}

static fmi2Status get_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              fmi2String value[])
{
    (void)vr; (void)value;
    if (n) fmi_log(((Plant *)m)->inst, fmi2Error, NULL, "ThreeLinkArm has no String variables");
    return n ? fmi2Error : fmi2OK;
}

static fmi2Status set_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              const fmi2String value[])
{
    (void)vr; (void)value;
    if (n) fmi_log(((Plant *)m)->inst, fmi2Error, NULL, "ThreeLinkArm has no String variables");
    return n ? fmi2Error : fmi2OK;
}

static fmi2Status save_state(void *m, void **blob)
{
    Plant *p = m;
    fmi2Status s = sa_save(&p->d, sizeof p->d, blob);
    if (s != fmi2OK) fmi_log(p->inst, fmi2Error, NULL, "get_state: out of memory");
    return s;
}

static fmi2Status restore_state(void *m, const void *blob)
{
    Plant *p = m;
    memcpy(&p->d, blob, sizeof p->d);
    return fmi2OK;
}

static void free_state(void *blob) { free(blob); }

static fmi2Status serialize(void *m, const void *blob, unsigned char **bytes, size_t *size)
{
    Plant *p = m;
    fmi2Status s = sa_serialize(blob, sizeof p->d, bytes, size);
    if (s != fmi2OK) fmi_log(p->inst, fmi2Error, NULL, "serialize: out of memory");
    return s;
}

static fmi2Status deserialize(void *m, const unsigned char *bytes, size_t size, void **blob)
{
    Plant *p = m;
    return sa_deserialize(p->inst, bytes, size, sizeof p->d, blob);
}

const FmiModelHooks fmi_model_hooks = {
    .instantiate = instantiate,
    .free_model = free_model,
    .setup_experiment = NULL,
    .enter_initialization = enter_initialization,
    .exit_initialization = exit_initialization,
    .refresh = refresh,
    .do_step = do_step,
    .terminate = NULL,
    .reset = reset,
    .get_strings = get_strings,
    .set_strings = set_strings,
    .get_booleans = NULL,
    .set_booleans = NULL,
    .save_state = save_state,
    .restore_state = restore_state,
    .free_state = free_state,
    .serialize = serialize,
    .deserialize = deserialize,
};
