/*
 * ThreeLinkArm, the standalone C model (no Python): the hooks of fmi2_layer.h over the plant
 * kernel plant/dynamics_core.h, doing what fmus/plant_fmu.py does, message for message.
 * The variables are the generated ThreeLinkArm_variables.h (fmus/standalone.py, from the
 * Python Var definitions).
 *
 * Everything an instance has is one PlantData (buffers, parameters in use, state): a plain
 * struct of fixed-width fields, the FMU state the layer copies and serializes. The solver is
 * rk4 alone (bit for bit with the Python FMU); dop853 / lsoda need the Python FMU.
 *
 * Model Exchange (the same binary): the continuous states q, qd, i_a (state_refs: the lag's
 * current, constant 0 with tau_a = 0) and their derivatives qd, qdd and (I - i_a) / tau_a;
 * the host integrates them. The Co-Simulation outputs and numbers are untouched: the
 * variables only this build has (i_a, der(...)) are written beside them.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "ThreeLinkArm_variables.h"
#include "fmus/native/models/parts/model_info.h"
#include "fmus/native/models/parts/plant.h"

/* the tables this file is written for: the inputs I, tau_d, F_tip one span, the outputs q ..
 * yd one span (in the order written below) */
typedef char inputs_contiguous[(VR_tau_d == VR_I + 3 && VR_F_tip == VR_tau_d + 3 &&
                                SIZE_F_tip == 2) ? 1 : -1];
typedef char me_states[(N_STATES == PLANT_N_STATES) ? 1 : -1];  /* q, qd, i_a */
typedef char outputs_contiguous[(VR_qd == VR_q + 3 && VR_qdd == VR_qd + 3 &&
                                 VR_tau == VR_qdd + 3 && VR_x == VR_tau + 3 &&
                                 VR_y == VR_x + 1 && VR_xd == VR_y + 1 && VR_yd == VR_xd + 1)
                                ? 1 : -1];

/* where the plant's parameters are in the buffers (parts/plant.h) */
static const PlantParameters plant_parameters = {
    .l = VR_l, .m = VR_m, .m_payload = VR_m_payload, .Kt = VR_Kt, .tau_a = VR_tau_a,
    .q0 = VR_q0, .qd0 = VR_qd0, .max_substep = VR_max_substep, .rtol = VR_rtol,
    .atol = VR_atol, .solver = VR_solver, .max_evaluations = VR_max_evaluations,
    .real_names = real_names, .solver_count = CHOICES_solver_COUNT,
    .solver_name = CHOICES_solver_NAME, .solver_legend = CHOICES_solver_LEGEND,
    .solver_items = CHOICES_solver_ITEMS};

typedef struct {
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    PlantCore c;    /* the arm in use and the state (q, qd and i_a with tau_a > 0) */
} PlantData;

typedef struct {
    FmiInstance *inst;
    PlantData d;
} Plant;

/* plant_fmu.clear_state: the start values' arm (PAPER_ARM), at q0 at rest */
static void clear_state(PlantData *d)
{
    plant_set_arm(&d->c, d->reals, &plant_parameters);
    d->c.lagged = 0;
    d->c.tau_a = 0.0;
    for (int i = 0; i < 3; i++) {
        d->c.q[i] = real_starts[VR_q0 + i];
        d->c.qd[i] = 0.0;
        d->c.ia[i] = 0.0;
    }
}

/* plant_fmu.initialize; `hook` names the call in the message ("enter_initialization") */
static fmi2Status initialize(Plant *p, const char *hook)
{
    char err[SA_MESSAGE_SIZE];
    if (plant_check(p->d.reals, p->d.ints, &plant_parameters, MODEL_IDENTIFIER, err,
                    sizeof err)) {
        fmi_log(p->inst, fmi2Error, NULL, "%s: %s", hook, err);
        return fmi2Error;
    }
    plant_set_arm(&p->d.c, p->d.reals, &plant_parameters);
    /* with the lag, the motors start at rest */
    plant_start(&p->d.c, p->d.reals, &plant_parameters);
    return fmi2OK;
}

/* the derivatives of the states (q, qd, i_a) with the inputs held, and the torque of the
 * actual current; `hook` names the call in a message */
static fmi2Status derivatives(Plant *p, const char *hook, double dx[N_STATES],
                              double torque[3])
{
    const double *v = &p->d.reals[VR_I];  /* finite: the layer refuses any other */
    int e = plant_derivatives(&p->d.c, v, v + 3, v + 6, dx, torque);
    if (e < 0) {
        fmi_log(p->inst, fmi2Error, NULL, "%s: %s", hook, plant_error_text(e));
        return fmi2Error;
    }
    return fmi2OK;
}

/* plant_fmu.compute_outputs: q .. yd of the state and the inputs held (and the Model
 * Exchange variables: i_a, the derivatives) */
static fmi2Status compute_outputs(Plant *p)
{
    PlantData *d = &p->d;
    double dx[N_STATES], torque[3];
    fmi2Status s = derivatives(p, "refresh", dx, torque);
    if (s != fmi2OK) return s;
    const double *qdd = dx + 3;
    TipTerms kin;  /* of the arm in use: its lengths are k's */
    double l[3] = {d->c.k.l1, d->c.k.l2, d->c.k.l3};
    tip_terms(l, d->c.q, d->c.qd, &kin);
    double *o = &d->reals[VR_q];
    for (int i = 0; i < 3; i++) {
        o[i] = d->c.q[i];
        o[3 + i] = d->c.qd[i];
        o[6 + i] = qdd[i];
        o[9 + i] = torque[i];
        d->reals[VR_i_a + i] = d->c.ia[i];
    }
    o[12] = kin.x;
    o[13] = kin.y;
    o[14] = kin.xd;
    o[15] = kin.yd;
    for (int i = 0; i < N_STATES; i++) d->reals[derivative_refs[i]] = dx[i];
    return fmi2OK;
}

/* --- hooks ------------------------------------------------------------------------------ */

/* the generated tables as the layer reads them */
static const FmiModelInfo model_tables = {MODEL_INFO_TABLES};

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    (void)resources;
    Plant *p = calloc(1, sizeof *p);
    if (!p) {
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    p->inst = inst;
    /* eager: a master reads q, qd and the tip after every step */
    sa_model_info(info, &model_tables, p->d.reals, p->d.ints, 1, &p->d, sizeof p->d);
    clear_state(&p->d);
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
    return compute_outputs(p);
}

static fmi2Status refresh(void *m)
{
    Plant *p = m;
    if (fmi_in_initialization(p->inst)) {  /* the parameters may have changed */
        fmi2Status s = initialize(p, "refresh");
        if (s != fmi2OK) return s;
    }
    return compute_outputs(p);
}

/* plant_fmu.step with integrate.advance / advance_lagged (rk4), then the outputs of the new
 * state (eager) */
static fmi2Status do_step(void *m, double t, double h)
{
    Plant *p = m;
    PlantData *d = &p->d;
    const double *v = &d->reals[VR_I];
    Load u;  /* the command held */
    plant_load(&d->c, v, v + 3, v + 6, 0, &u);
    fmi2Status s = plant_advance(p->inst, &d->c, &u, t, h);
    if (s != fmi2OK) return s;
    return compute_outputs(p);
}

static fmi2Status reset(void *m)
{
    Plant *p = m;
    clear_state(&p->d);
    return fmi2OK;
}

/* --- Model Exchange: the states q, qd, i_a (state_refs' order) ------------------------- */

static fmi2Status get_states(void *m, double x[])
{
    plant_get_states(&((Plant *)m)->d.c, x);
    return fmi2OK;
}

static fmi2Status set_states(void *m, const double x[])
{
    plant_set_states(&((Plant *)m)->d.c, x);
    return fmi2OK;
}

static fmi2Status get_derivatives(void *m, double dx[])
{
    Plant *p = m;
    if (fmi_in_initialization(p->inst)) {  /* the parameters may have changed */
        fmi2Status s = initialize(p, "get_derivatives");
        if (s != fmi2OK) return s;
    }
    double torque[3];
    return derivatives(p, "get_derivatives", dx, torque);
}

/* no check_state: no field of PlantData is an index, a loop bound or a choice (the sub-step
 * count from max_substep is capped in plant_advance) */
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
    .get_strings = NULL,  /* no String variables: the layer refuses every String vr */
    .set_strings = NULL,
    .get_booleans = NULL,
    .set_booleans = NULL,
    .get_states = get_states,
    .set_states = set_states,
    .get_derivatives = get_derivatives,
    .nominals = NULL,          /* 1 rad, 1 rad/s, 1 A */
    .update_discrete = NULL,   /* no discrete state: no events */
    .guid = MODEL_GUID,
};
