/*
 * AfcaflArm, the closed loop in one standalone C FMU (no Python): ThreeLinkArm,
 * AfcaflController and the reference circle, with the AFC algebraic loop solved inside at
 * every communication point, as the strong-coupling master does (harness/engine/master.py,
 * Master._strong and LoopSolver):
 *
 *   at a point t, with the inputs tau_d, F_tip of t: the reference at t; the tear is the
 *   plant's current u (the master tears the controller -> plant connections I); the residual
 *   r(u) = I(q, qd, qdd(u), tau(u), ref) - u, qdd and tau the plant's outputs with current
 *   u (plant/dynamics_core.h), I the controller's (controller/native/law.h); solved with
 *   parts/loop_solver.c (Broyden, the inverse Jacobian kept from point to point) from the guess
 *   the master takes (the last solution, then the last two extrapolated linearly);
 *   doStep(t, h): the plant advances with u held (RK4 with sub-steps, parts/plant.h),
 *   the controller's state with its outputs at the solution (afc_advance), as the master's
 *   doSteps of the two FMUs.
 *
 * A solve for the outputs (a get) starts from the committed solver state and is kept as
 * pending: doStep at the same time with the same inputs commits it, otherwise it solves
 * again from the committed state. So what a run gives does not depend on what the host
 * reads. A loop that does not converge: the outputs I and Td_est read as NaN (fmi2Warning)
 * and doStep is fmi2Discard, each with one line (time, residual).
 *
 * The variables are the generated AfcaflArm_variables.h (fmus/standalone.py, from
 * fmus/loop_fmu.py: the plant's and controller's own Var records). The parameter checks are
 * the two models' (parts/plant.h, parts/controller.h), then the reference's and
 * the workspace (trajectory.h: the circle's checks, its path with phi = phi0 within the
 * first two links' reach), then the loop solver's. Everything but the bound estimator is one
 * plain struct of fixed-width fields, the FMU state the layer copies (check_state: a
 * deserialized one's solver size, iteration limit, history count and flags in range).
 *
 * Model Exchange (the same binary): the plant's states q, qd, i_a are continuous, the host
 * integrates them; the sampled controller runs at time events k Ts (the parameter Ts): at
 * each the loop is solved as at a Co-Simulation point (the same guess, solver and commit)
 * and its solution is held until the next, the controller's state advanced by Ts. The
 * outputs I, IN and Td_est are the held sample's; the tip, the reference and the error are
 * those of the states at the FMU's time.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "AfcaflArm_variables.h"
#include "fmus/native/models/parts/model_info.h"
#include "fmus/native/models/parts/plant.h"
#include "fmus/native/models/parts/controller.h"
#include "fmus/native/models/parts/loop_solver.h"
#include "controller/native/trajectory.h"

/* the tables this file is written for: the inputs tau_d, F_tip one span, the Real outputs
 * x .. q one span in this order */
#define N_INPUTS (SIZE_tau_d + SIZE_F_tip)
typedef char inputs_contiguous[(VR_F_tip == VR_tau_d + 3 && SIZE_F_tip == 2) ? 1 : -1];
typedef char outputs_contiguous[(VR_y == VR_x + 1 && VR_x_ref == VR_y + 1 &&
                                 VR_y_ref == VR_x_ref + 1 && VR_error == VR_y_ref + 1 &&
                                 VR_I == VR_error + 1 && VR_IN == VR_I + 3 &&
                                 VR_Td_est == VR_IN + 3 && VR_q == VR_Td_est + 3) ? 1 : -1];
#define N_TEAR 3  /* the loop's unknowns: the motor currents */
#define MAX_ITERATIONS 10000  /* the largest loop_max_iterations */

/* the reference: controller/native/trajectory.h (the C twin of controller/trajectory.py,
 * bit for bit), the circle of the parameters center, radius, speed; its path is checked
 * against the arm's reach with phi0 held at as many points as the Trajectory FMU does */
#define REACH_SAMPLES 6284

/* the circle of the parameters: its checks and the workspace; 0, or 1 with one line in err */
static int reference_check(const double *v, traj_shape *tr, char *err, size_t size)
{
    traj_circle(tr, v[VR_center], v[VR_center + 1], v[VR_radius], v[VR_speed]);
    if (traj_check(tr, err, size)) return 1;
    if (traj_reach_check(tr, &v[VR_l], v[VR_phi0], REACH_SAMPLES, err, size)) return 1;
    return 0;
}

/* --- the model ---------------------------------------------------------------------------- */

/* one solve of the loop at a point: what it was solved for and what it gave */
/* where the plant's parameters are in the buffers (parts/plant.h) */
static const PlantParameters plant_parameters = {
    .l = VR_l, .m = VR_m, .m_payload = VR_m_payload, .Kt = VR_Kt, .tau_a = VR_tau_a,
    .q0 = VR_q0, .qd0 = VR_qd0, .max_substep = VR_max_substep, .rtol = VR_rtol,
    .atol = VR_atol, .solver = VR_solver, .max_evaluations = VR_max_evaluations,
    .real_names = real_names, .solver_count = CHOICES_solver_COUNT,
    .solver_name = CHOICES_solver_NAME, .solver_legend = CHOICES_solver_LEGEND,
    .solver_items = CHOICES_solver_ITEMS};

/* where the controller's parameters are in the buffers (parts/controller.h) */
typedef char ctl_strings[(N_STRINGS == CTL_N_STRINGS) ? 1 : -1];
typedef char ctl_modes[(CHOICES_mode_COUNT == AFC_MODEL) ? 1 : -1];
static const CtlParameters ctl_parameters = {
    .Kp = VR_Kp, .Kd = VR_Kd, .Kt = VR_Kt, .l = VR_l, .m = VR_m, .phi0 = VR_phi0,
    .m_payload = VR_m_payload, .Td_filter = VR_Td_filter, .IN_scale = VR_IN_scale,
    .IN_sample_period = VR_IN_sample_period, .jacobian_min_det = VR_jacobian_min_det,
    .jacobian_damping = VR_jacobian_damping, .mode = VR_mode,
    .fuzzy_diagonal = VR_fuzzy_diagonal, .fuzzy_full = VR_fuzzy_full, .str_names = str_names,
    .mode_count = CHOICES_mode_COUNT, .mode_name = CHOICES_mode_NAME,
    .mode_legend = CHOICES_mode_LEGEND};

typedef struct {
    double t, inputs[N_INPUTS];     /* the key */
    int32_t converged;
    double u[N_TEAR], size;         /* the solution (or the last iterate) and |r| */
    afc_inputs in;                  /* the controller's inputs at u */
    afc_output out;                 /* its outputs at u */
    LoopSolver solver;              /* the solver after it */
} Solve;

typedef char me_states[(N_STATES == PLANT_N_STATES) ? 1 : -1];  /* the plant's */

typedef struct {
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    char strings[N_STRINGS][STRING_SIZE];
    int32_t configured;             /* the parameters were checked, cfg is bound */
    afc_config cfg;
    traj_shape tr;                  /* the reference */
    PlantCore plant;                /* the arm and its state */
    afc_state ctl;                  /* the controller's state */
    int32_t singular;               /* the last outputs used the damped solve */
    LoopSolver solver;              /* committed: after the last step's solve */
    double t;                       /* the time of the state (the master's Clock: k h) */
    int32_t n_history;              /* solutions of the last two points (master._tear_history) */
    double history[2][N_TEAR];
    int32_t has_pending;
    Solve pending;                  /* the last solve for the outputs, not yet committed */
    /* Model Exchange: the sample held (its solve, committed at its event) and the next */
    int32_t has_held;
    Solve held;
    double first_sample;            /* the time of sample 0 (the start time) */
    int64_t samples;                /* samples taken: the next is at first_sample + samples Ts */
} LoopData;

typedef struct {
    FmiInstance *inst;
    LoopData d;
    CtlBinding b;                   /* the estimator and controller bound to d.cfg */
} Loop;

/* the String starts (the layer writes the Real and Integer ones) */
static void write_string_starts(LoopData *d)
{
    for (int i = 0; i < N_STRINGS; i++) snprintf(d->strings[i], STRING_SIZE, "%s", str_starts[i]);
}

static void clear_state(Loop *m)
{
    ctl_unbind(&m->b);
    LoopData *d = &m->d;
    d->configured = 0;
    afc_config_default(&d->cfg);
    plant_set_arm(&d->plant, d->reals, &plant_parameters);
    plant_start(&d->plant, d->reals, &plant_parameters);
    afc_state_init(&d->ctl);
    d->singular = 0;
    loop_init(&d->solver, N_TEAR, d->reals[VR_loop_tolerance], d->ints[VR_loop_max_iterations]);
    d->t = 0.0;
    d->n_history = 0;
    d->has_pending = 0;
    d->has_held = 0;
    d->first_sample = 0.0;
    d->samples = 0;
    d->ints[VR_loop_iterations] = d->ints[VR_loop_evaluations] = 0;
}

/* the parameters: the plant's checks, the controller's (its estimator read and bound), the
 * reference's and the workspace, the loop solver's; 0, or 1 with one line in err */
static int configure(Loop *m, int reread, char *err, size_t size)
{
    LoopData *d = &m->d;
    if (plant_check(d->reals, d->ints, &plant_parameters, MODEL_IDENTIFIER, err, size))
        return 1;
    afc_config cfg;
    if (ctl_configure(&m->b, &ctl_parameters, fmi_resources(m->inst), d->reals, d->ints, d->strings,
                      reread, &cfg, err, size))
        return 1;
    traj_shape tr;
    if (reference_check(d->reals, &tr, err, size)) return 1;
    double tol = d->reals[VR_loop_tolerance];
    if (!(isfinite(tol) && tol > 0)) {
        char r[40];
        sa_repr(tol, r, sizeof r);
        snprintf(err, size, "loop_tolerance = %s must be positive and finite", r);
        return 1;
    }
    /* loop_max_iterations: its declared range (1 to 10000), the layer's */
    double ts = d->reals[VR_Ts];
    if (!(isfinite(ts) && ts > 0)) {
        char r[40];
        sa_repr(ts, r, sizeof r);
        snprintf(err, size, "Ts = %s must be positive and finite", r);
        return 1;
    }
    d->cfg = cfg;
    d->tr = tr;
    d->configured = 1;
    return 0;
}

/* initialization: the parameters checked, the state from them, no solve yet */
static fmi2Status initialize(Loop *m, const char *hook, int reread)
{
    char err[SA_MESSAGE_SIZE];
    if (configure(m, reread, err, sizeof err)) {
        fmi_log(m->inst, fmi2Error, NULL, "%s: %s", hook, err);
        return fmi2Error;
    }
    LoopData *d = &m->d;
    plant_set_arm(&d->plant, d->reals, &plant_parameters);
    plant_start(&d->plant, d->reals, &plant_parameters);
    afc_state_init(&d->ctl);
    loop_init(&d->solver, N_TEAR, d->reals[VR_loop_tolerance], d->ints[VR_loop_max_iterations]);
    d->t = fmi_time(m->inst);
    d->n_history = 0;
    d->has_pending = 0;
    d->has_held = 0;
    d->first_sample = d->t;
    d->samples = 0;
    d->ints[VR_loop_iterations] = d->ints[VR_loop_evaluations] = 0;
    return fmi2OK;
}

/* The time after a step from t by h: k h, k = round((t + h) / h), when t + h is within 1e-6
 * steps of it (the master's Clock: point k of a fixed step h is at k h, not a sum of steps;
 * the source FMUs' rule, parts/source_model.h), t + h otherwise */
static double point_time(double t, double h)
{
    double n = (t + h) / h, r = rint(n);
    return fabs(n - r) <= 1e-6 ? r * h : t + h;
}

/* the residual's context: the point's fixed part, and the last evaluation */
typedef struct {
    Loop *m;
    double t;
    const double *inputs;           /* tau_d, F_tip */
    traj_sample ref;
    afc_inputs in;
    afc_output out;
} Residual;

/* r(u) = I(u) - u: the plant's qdd and tau with current u (the actual current with a lag,
 * as ThreeLinkArm's outputs), then the control law at them */
static void residual(void *ctx, const double *u, double *r)
{
    Residual *x = ctx;
    LoopData *d = &x->m->d;
    Load load;
    plant_load(&d->plant, u, x->inputs, x->inputs + 3, 1, &load);
    double qdd[3];
    int e = joint_accelerations(&d->plant.k, d->plant.q, d->plant.qd, &load, qdd);
    afc_inputs *in = &x->in;
    for (int i = 0; i < 3; i++) {
        in->q[i] = d->plant.q[i];
        in->qd[i] = d->plant.qd[i];
        in->qdd[i] = e < 0 ? NAN : qdd[i];
        in->tau[i] = load.kt * load.current[i];
    }
    in->x_ref = x->ref.x;
    in->y_ref = x->ref.y;
    in->xd_ref = x->ref.xd;
    in->yd_ref = x->ref.yd;
    in->xdd_ref = x->ref.xdd;
    in->ydd_ref = x->ref.ydd;
    afc_control(&x->m->b.ctl, &d->ctl, x->t, in, &x->out);  /* NaN when an input is not */
    for (int i = 0; i < N_TEAR; i++) r[i] = x->out.current[i] - u[i];
}

/* the loop at t with these inputs, from the committed solver (Master._strong) into *s */
static void solve(Loop *m, double t, const double *inputs, Solve *s)
{
    LoopData *d = &m->d;
    Residual x;
    memset(&x, 0, sizeof x);
    x.m = m;
    x.t = t;
    x.inputs = inputs;
    traj_at(&d->tr, t, &x.ref);
    s->t = t;
    memcpy(s->inputs, inputs, sizeof s->inputs);
    s->solver = d->solver;
    /* the guess: the plant's current input (0 A, then the last solution) for the first two
     * points, then the last two solutions extrapolated linearly */
    double u[N_TEAR], r[N_TEAR];
    for (int i = 0; i < N_TEAR; i++)
        u[i] = d->n_history == 0 ? 0.0 : d->n_history == 1 ? d->history[0][i]
               : 2.0 * d->history[1][i] - d->history[0][i];
    s->converged = loop_solve(&s->solver, residual, &x, u, r) == LOOP_OK;
    memcpy(s->u, u, sizeof s->u);
    s->size = loop_size(r, N_TEAR);
    s->in = x.in;   /* the last evaluation was at u */
    s->out = x.out;
}

/* the pending solve for the FMU's current time and inputs (made now if it is not) */
static const Solve *solved(Loop *m, double t, const double *inputs)
{
    LoopData *d = &m->d;
    if (!(d->has_pending && d->pending.t == t &&
          memcmp(d->pending.inputs, inputs, sizeof d->pending.inputs) == 0)) {
        solve(m, t, inputs, &d->pending);
        d->has_pending = 1;
    }
    return &d->pending;
}

static void not_solved_text(const Solve *s, char *msg, size_t size)
{
    char t[40], r[40];
    sa_g(s->t, 9, t, sizeof t);
    snprintf(r, sizeof r, "%.3e", s->size);
    snprintf(msg, size, "algebraic loop not solved at t = %s s after %d iterations: residual "
             "%s A (tolerance %g)", t, s->solver.max_iterations, r, s->solver.tolerance);
}

/* the Model Exchange variables (qd, i_a, the states' derivatives) with the current of the
 * solve s held: its solution, NaN when it did not converge */
static void me_variables(Loop *m, const Solve *s)
{
    LoopData *d = &m->d;
    double dx[N_STATES], nan3[3] = {NAN, NAN, NAN};
    const double *v = &d->reals[VR_tau_d];
    if (plant_derivatives(&d->plant, s->converged ? s->u : nan3, v, v + 3, dx, NULL) < 0)
        for (int i = 3; i < 6; i++) dx[i] = NAN;
    for (int i = 0; i < 3; i++) {
        d->reals[VR_qd + i] = d->plant.qd[i];
        d->reals[VR_i_a + i] = d->plant.ia[i];
    }
    for (int i = 0; i < N_STATES; i++) d->reals[derivative_refs[i]] = dx[i];
}

/* the outputs at the state's time: the tip, the reference and the error from the state; I,
 * IN, Td_est from the loop solved with the inputs */
static fmi2Status compute_outputs(Loop *m)
{
    LoopData *d = &m->d;
    int me = fmi_model_exchange(m->inst);
    double t = me ? fmi_time(m->inst) : d->t;
    double v[N_INPUTS];  /* finite: the layer refuses any other */
    memcpy(v, &d->reals[VR_tau_d], sizeof v);
    TipTerms kin;
    double l[3] = {d->plant.k.l1, d->plant.k.l2, d->plant.k.l3};
    tip_terms(l, d->plant.q, d->plant.qd, &kin);
    traj_sample ref;
    traj_at(&d->tr, t, &ref);
    double *o = &d->reals[VR_x];
    o[0] = kin.x;
    o[1] = kin.y;
    o[2] = ref.x;
    o[3] = ref.y;
    o[4] = hypot(kin.x - ref.x, kin.y - ref.y);
    for (int i = 0; i < 3; i++) o[14 + i] = d->plant.q[i];
    /* Model Exchange: the sample held (before the first: the loop at this time, as a
     * Co-Simulation point's) */
    const Solve *s = me && d->has_held ? &d->held : solved(m, t, v);
    me_variables(m, s);
    fmi2Status status = fmi2OK;
    if (s->converged) {
        for (int i = 0; i < 3; i++) {
            o[5 + i] = s->out.current[i];
            o[11 + i] = s->out.td_estimate[i];
        }
        status = ctl_jacobian_warning(m->inst, &d->singular, t, &s->in, &s->out);
    } else {
        char msg[SA_MESSAGE_SIZE];
        not_solved_text(s, msg, sizeof msg);
        for (int i = 0; i < 3; i++) o[5 + i] = o[11 + i] = NAN;
        fmi_log(m->inst, fmi2Warning, NULL, "%s: I and Td_est read as NaN", msg);
        status = fmi2Warning;
    }
    o[8] = s->out.inertia[0];  /* IN depends on q alone: it is there either way */
    o[9] = s->out.inertia[3];
    o[10] = s->out.inertia[5];
    return status;
}

/* --- hooks ------------------------------------------------------------------------------ */

/* the generated tables as the layer reads them */
static const FmiModelInfo model_tables = {MODEL_INFO_TABLES};

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    (void)resources; /* the layer keeps it (fmi_resources) */
    Loop *m = calloc(1, sizeof *m);
    if (!m) {
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    m->inst = inst;
    /* not eager: the outputs need the inputs of the new point */
    sa_model_info(info, &model_tables, m->d.reals, m->d.ints, 0, &m->d, sizeof m->d);
    write_string_starts(&m->d);
    clear_state(m);
    return m;
}

static void free_model(void *p)
{
    Loop *m = p;
    ctl_unbind(&m->b);
    free(m);
}

static fmi2Status enter_initialization(void *p)
{
    return initialize(p, "enter_initialization", 1);
}

static fmi2Status exit_initialization(void *p)
{
    return initialize(p, "exit_initialization", 1);
}

static fmi2Status refresh(void *p)
{
    Loop *m = p;
    if (fmi_in_initialization(m->inst) || !m->b.bound) {  /* the parameters may have changed */
        fmi2Status s = initialize(m, "refresh", 0);
        if (s != fmi2OK) return s;
    }
    return compute_outputs(m);
}

/* the loop solved at t (committed), then the plant and the controller advanced over h */
static fmi2Status do_step(void *p, double t, double h)
{
    Loop *m = p;
    LoopData *d = &m->d;
    double v[N_INPUTS];
    memcpy(v, &d->reals[VR_tau_d], sizeof v);
    if (!m->b.bound) {
        fmi_log(m->inst, fmi2Error, NULL, "doStep: the model is not configured");
        return fmi2Error;
    }
    /* the state's time (the layer checked that t is it): a get at this point and this
     * step solve the same loop */
    const Solve *s = solved(m, d->t, v);
    if (!s->converged) {
        char msg[SA_MESSAGE_SIZE], a[40];
        not_solved_text(s, msg, sizeof msg);
        sa_g(t + h, 9, a, sizeof a);
        fmi_log(m->inst, fmi2Discard, NULL, "doStep rejected: %s: the step to %s s is not "
                "taken, the state is unchanged", msg, a);
        return fmi2Discard;
    }
    Load u;  /* the current solved, held over the step */
    plant_load(&d->plant, s->u, v, v + 3, 0, &u);
    PlantCore next = d->plant;
    fmi2Status st = plant_advance(m->inst, &next, &u, t, h);
    if (st != fmi2OK) return st;
    /* committed: the plant, the controller, the solver and its history */
    d->plant = next;
    afc_advance(&m->b.ctl, &d->ctl, &s->out, s->t, h);
    d->t = point_time(s->t, h);
    d->ints[VR_loop_iterations] += (fmi2Integer)(s->solver.iterations - d->solver.iterations);
    d->ints[VR_loop_evaluations] += (fmi2Integer)(s->solver.evaluations - d->solver.evaluations);
    d->solver = s->solver;
    if (d->n_history == 2) memcpy(d->history[0], d->history[1], sizeof d->history[0]);
    memcpy(d->history[d->n_history == 2 ? 1 : d->n_history], s->u, sizeof d->history[0]);
    if (d->n_history < 2) d->n_history++;
    d->has_pending = 0;
    return fmi2OK;
}

/* --- Model Exchange ------------------------------------------------------------------- */

static fmi2Status get_states(void *p, double x[])
{
    plant_get_states(&((Loop *)p)->d.plant, x);
    return fmi2OK;
}

static fmi2Status set_states(void *p, const double x[])
{
    plant_set_states(&((Loop *)p)->d.plant, x);
    return fmi2OK;
}

/* the parameters (re-)checked in initialization mode, as a refresh does */
static fmi2Status configured(Loop *m, const char *hook)
{
    if (fmi_in_initialization(m->inst) || !m->b.bound) return initialize(m, hook, 0);
    return fmi2OK;
}

/* the plant's derivatives with the held current (before the first sample: the loop's
 * solution at this time, not committed) */
static fmi2Status get_derivatives(void *p, double dx[])
{
    Loop *m = p;
    fmi2Status st = configured(m, "get_derivatives");
    if (st != fmi2OK) return st;
    LoopData *d = &m->d;
    const double *v = &d->reals[VR_tau_d];
    const Solve *s = d->has_held ? &d->held : solved(m, fmi_time(m->inst), v);
    if (!s->converged) {
        char msg[SA_MESSAGE_SIZE];
        not_solved_text(s, msg, sizeof msg);
        fmi_log(m->inst, fmi2Error, NULL, "get_derivatives: %s", msg);
        return fmi2Error;
    }
    int e = plant_derivatives(&d->plant, s->u, v, v + 3, dx, NULL);
    if (e < 0) {
        fmi_log(m->inst, fmi2Error, NULL, "get_derivatives: %s", plant_error_text(e));
        return fmi2Error;
    }
    return fmi2OK;
}

/* The time of sample k: k Ts after the first (a product, not a sum of periods). */
static double sample_time(const LoopData *d, int64_t k)
{
    return d->first_sample + (double)k * d->reals[VR_Ts];
}

/* An event: when a sample is due (its time reached, to 1e-9 Ts), the loop solved at the
 * FMU's time with the inputs now (the committed solver, the master's guess), its solution
 * held, the controller advanced by Ts; the next sample's time is the next time event. A
 * second call at the same time takes no second sample. */
static fmi2Status update_discrete(void *p, FmiEventUpdate *e)
{
    Loop *m = p;
    fmi2Status st = configured(m, "update_discrete");
    if (st != fmi2OK) return st;
    LoopData *d = &m->d;
    double t = fmi_time(m->inst), ts = d->reals[VR_Ts];
    if (t >= sample_time(d, d->samples) - 1e-9 * ts) {
        double v[N_INPUTS];
        memcpy(v, &d->reals[VR_tau_d], sizeof v);
        const Solve *s = solved(m, t, v);
        if (!s->converged) {
            char msg[SA_MESSAGE_SIZE];
            not_solved_text(s, msg, sizeof msg);
            fmi_log(m->inst, fmi2Error, NULL, "update_discrete: %s: no current to hold", msg);
            return fmi2Error;
        }
        /* committed, as a Co-Simulation step commits its point's solve */
        d->held = *s;
        d->has_held = 1;
        afc_advance(&m->b.ctl, &d->ctl, &s->out, s->t, ts);
        d->ints[VR_loop_iterations] += (fmi2Integer)(s->solver.iterations -
                                                     d->solver.iterations);
        d->ints[VR_loop_evaluations] += (fmi2Integer)(s->solver.evaluations -
                                                      d->solver.evaluations);
        d->solver = s->solver;
        if (d->n_history == 2) memcpy(d->history[0], d->history[1], sizeof d->history[0]);
        memcpy(d->history[d->n_history == 2 ? 1 : d->n_history], s->u, sizeof d->history[0]);
        if (d->n_history < 2) d->n_history++;
        d->has_pending = 0;
        /* the next sample after t: a host that arrives late skips those it has passed
         * (computed, not counted: a time far ahead costs nothing) */
        double next = floor((t - d->first_sample) / ts + 1e-9) + 1.0;
        d->samples = isfinite(next) && next > (double)d->samples && next < 9e15
                     ? (int64_t)next : d->samples + 1;
        st = ctl_jacobian_warning(m->inst, &d->singular, t, &s->in, &s->out);
    }
    e->nextEventDefined = 1;
    e->nextEventTime = sample_time(d, d->samples);
    return st;
}

static fmi2Status reset(void *p)
{
    Loop *m = p;
    write_string_starts(&m->d);
    clear_state(m);
    return fmi2OK;
}

static fmi2Status get_strings(void *p, const fmi2ValueReference vr[], size_t n,
                              fmi2String value[])
{
    Loop *m = p;
    for (size_t i = 0; i < n; i++) value[i] = m->d.strings[vr[i]];
    return fmi2OK;
}

static fmi2Status set_strings(void *p, const fmi2ValueReference vr[], size_t n,
                              const fmi2String value[])
{
    Loop *m = p;
    return ctl_set_strings(m->inst, &ctl_parameters, m->d.strings, vr, n, value);
}

static int flag(int32_t v) { return v == 0 || v == 1; }

/* a deserialized state: its Strings end inside their fields, and what is an array bound, a
 * loop bound or an index is in range (the solvers, the history's count, the flags) */
static fmi2Status check_state(void *p, const void *state)
{
    Loop *m = p;
    const LoopData *d = state;
    if (ctl_check_strings(m->inst, &ctl_parameters, d->strings) != fmi2OK) return fmi2Error;
    const char *bad = NULL;
    if (!loop_fits(&d->solver, N_TEAR, MAX_ITERATIONS)) bad = "loop solver";
    else if (!flag(d->has_pending) ||
             (d->has_pending && !loop_fits(&d->pending.solver, N_TEAR, MAX_ITERATIONS)))
        bad = "pending solve";
    else if (d->n_history < 0 || d->n_history > 2) bad = "count of past solutions";
    else if (!flag(d->configured) || !flag(d->singular) || !flag(d->has_held)) bad = "flags";
    else if (d->has_held && !loop_fits(&d->held.solver, N_TEAR, MAX_ITERATIONS))
        bad = "held sample";
    else if (d->samples < 0 || d->samples > (int64_t)9e15) bad = "count of samples";
    else if (d->configured && !(isfinite(d->reals[VR_Ts]) && d->reals[VR_Ts] > 0))
        bad = "sample period";
    if (!bad) return fmi2OK;
    fmi_log(m->inst, fmi2Error, NULL, "fmi2DeSerializeFMUstate: the state has its %s out of "
            "range: it was not made by this FMU", bad);
    return fmi2Error;
}

/* a configured state re-binds its parameters (the estimator is read again only when its
 * file or mode changed), as AfcaflController's; refused, the layer puts the previous state
 * back */
static fmi2Status state_restored(void *p)
{
    Loop *m = p;
    if (!m->d.configured) {
        ctl_unbind(&m->b);
        return fmi2OK;
    }
    if (ctl_is_bound_to(&m->b, &ctl_parameters, fmi_resources(m->inst), &m->d.cfg, m->d.strings))
        return fmi2OK;
    afc_config cfg;
    char err[SA_MESSAGE_SIZE];
    if (ctl_configure(&m->b, &ctl_parameters, fmi_resources(m->inst), m->d.reals, m->d.ints,
                      m->d.strings, 0, &cfg, err, sizeof err)) {
        fmi_log(m->inst, fmi2Error, NULL, "set_state: %s", err);
        return fmi2Error;
    }
    return fmi2OK;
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
    .check_state = check_state,
    .state_restored = state_restored,
    .get_states = get_states,
    .set_states = set_states,
    .get_derivatives = get_derivatives,
    .nominals = NULL,          /* 1 rad, 1 rad/s, 1 A */
    .update_discrete = update_discrete,
    .guid = MODEL_GUID,
};
