/*
 * AfcaflController, the standalone C model (no Python): the hooks of fmi2_layer.h over the C
 * controller (controller/native/law.h, fuzzy_system.h), doing what fmus/controller_fmu.py
 * does, message for message. The variables are the generated AfcaflController_variables.h
 * (fmus/standalone.py, from the Python Var definitions).
 *
 * An instance's values, parameters in use and controller state are one CtlData, a plain
 * struct of fixed-width fields (the FMU state the layer copies); the fuzzy system read
 * from the parameters and the controller bound to it are rebuilt from a CtlData when needed
 * (initialization, a restored state with other parameters). The estimator files: empty =
 * the shipped system built in; a relative path is taken from the FMU's resources folder
 * (the shipped files are at afcafl/controller/data/ there, as in the Python FMU).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "AfcaflController_variables.h"
#include "fmus/native/models/parts/model_info.h"
#include "fmus/native/models/parts/controller.h"

/* the tables this file is written for: the 18 inputs one span in afc_inputs' order, the
 * outputs I, IN, Td_est one span */
#define N_INPUTS 18
typedef char inputs_contiguous[(VR_qd == VR_q + 3 && VR_qdd == VR_qd + 3 &&
                                VR_tau == VR_qdd + 3 && VR_x_ref == VR_tau + 3 &&
                                VR_y_ref == VR_x_ref + 1 && VR_xd_ref == VR_y_ref + 1 &&
                                VR_yd_ref == VR_xd_ref + 1 && VR_xdd_ref == VR_yd_ref + 1 &&
                                VR_ydd_ref == VR_xdd_ref + 1 &&
                                sizeof(afc_inputs) == N_INPUTS * sizeof(double)) ? 1 : -1];
typedef char outputs_contiguous[(VR_IN == VR_I + 3 && VR_Td_est == VR_IN + 3) ? 1 : -1];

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
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    char strings[N_STRINGS][STRING_SIZE];
    int32_t configured; /* the parameters were validated: cfg and the estimator are bound */
    afc_config cfg;
    afc_state state;
    int32_t singular;   /* the last outputs used the damped solve (controller_fmu._singular) */
} CtlData;

/* The outputs of the last compute_outputs and what made them: afc_control is a function of
 * the bound controller, the state, the time and the inputs alone (law.h), so a doStep from the
 * same state and inputs (the bytes equal) at a time that gives the same outputs (the layer's
 * time and the master's differ in the last bit) uses them instead of evaluating the fuzzy
 * system a second time at that point. Not part of an FMU state. */
typedef struct {
    int valid;      /* 0 after any (re)binding: the controller they came from is gone */
    double t;
    afc_inputs in;
    afc_state state;
    afc_output out;
} LastOutputs;

typedef struct {
    FmiInstance *inst;
    CtlData d;
    CtlBinding b;   /* what is bound to d (not part of an FMU state) */
    LastOutputs last;
} Ctl;

/* the String starts (the layer writes the Real and Integer ones) */
static void write_string_starts(CtlData *d)
{
    for (int i = 0; i < N_STRINGS; i++) snprintf(d->strings[i], STRING_SIZE, "%s", str_starts[i]);
}

/* controller_fmu.clear_state */
static void clear_state(Ctl *c)
{
    ctl_unbind(&c->b);
    c->last.valid = 0;
    c->d.configured = 0;
    afc_config_default(&c->d.cfg);
    afc_state_init(&c->d.state);
    c->d.singular = 0;
}

/* controller_fmu._configure: validate, read the estimator, bind; 0, or 1 with one line in
 * err */
static int configure(Ctl *c, int reread, char *err, size_t size)
{
    CtlData *d = &c->d;
    c->last.valid = 0;
    if (ctl_configure(&c->b, &ctl_parameters, fmi_resources(c->inst), d->reals, d->ints, d->strings,
                      reread, &d->cfg, err, size))
        return 1;
    d->configured = 1;
    return 0;
}

/* controller_fmu.initialize; `hook` names the call in the message */
static fmi2Status initialize(Ctl *c, const char *hook, int reread)
{
    char err[SA_MESSAGE_SIZE];
    if (configure(c, reread, err, sizeof err)) {
        fmi_log(c->inst, fmi2Error, NULL, "%s: %s", hook, err);
        return fmi2Error;
    }
    afc_state_init(&c->d.state);
    return fmi2OK;
}

/* controller_fmu._write: the outputs, and the near-singular Jacobian warning when the
 * damped solve starts (a line in logEvents when it ends) */
static fmi2Status write_outputs(Ctl *c, double t, const afc_inputs *in, const afc_output *out)
{
    double *o = &c->d.reals[VR_I];
    for (int i = 0; i < 3; i++) {
        o[i] = out->current[i];
        o[6 + i] = out->td_estimate[i];
    }
    o[3] = out->inertia[0];
    o[4] = out->inertia[3];
    o[5] = out->inertia[5];
    return ctl_jacobian_warning(c->inst, &c->d.singular, t, in, out);
}

/* controller_fmu.compute_outputs at time t */
static fmi2Status compute_outputs(Ctl *c, double t)
{
    const double *v = &c->d.reals[VR_q];  /* finite: the layer refuses any other */
    afc_inputs in;
    memcpy(&in, v, sizeof in);
    afc_output out;
    c->last.valid = 0;
    if (afc_control(&c->b.ctl, &c->d.state, t, &in, &out) != AFC_OK) {
        fmi_log(c->inst, fmi2Error, NULL, "refresh: the controller got non-finite inputs");
        return fmi2Error;
    }
    LastOutputs *last = &c->last;
    last->t = t;
    memcpy(&last->in, &in, sizeof in);
    memcpy(&last->state, &c->d.state, sizeof last->state);
    last->out = out;
    last->valid = 1;
    return write_outputs(c, t, &in, &out);
}

/* --- hooks ------------------------------------------------------------------------------ */

/* the generated tables as the layer reads them */
static const FmiModelInfo model_tables = {MODEL_INFO_TABLES};

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    (void)resources; /* the layer keeps it (fmi_resources) */
    Ctl *c = calloc(1, sizeof *c);
    if (!c) {
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    c->inst = inst;
    /* not eager: the inputs always change before the outputs are read */
    sa_model_info(info, &model_tables, c->d.reals, c->d.ints, 0, &c->d, sizeof c->d);
    write_string_starts(&c->d);
    clear_state(c);
    return c;
}

static void free_model(void *m)
{
    Ctl *c = m;
    ctl_unbind(&c->b);
    free(c);
}

static fmi2Status enter_initialization(void *m)
{
    return initialize(m, "enter_initialization", 1);
}

static fmi2Status exit_initialization(void *m)
{
    Ctl *c = m;
    fmi2Status s = initialize(c, "exit_initialization", 1);
    if (s != fmi2OK) return s;
    return compute_outputs(c, fmi_time(c->inst));
}

static fmi2Status refresh(void *m)
{
    Ctl *c = m;
    /* in initialization the parameters may have changed; before it (instantiated) the
     * outputs are those of the parameters as they are */
    if (fmi_in_initialization(c->inst) || !c->b.bound) {
        fmi2Status s = initialize(c, "refresh", 0);
        if (s != fmi2OK) return s;
    }
    return compute_outputs(c, fmi_time(c->inst));
}

/* controller_fmu.step: the outputs at t, then the state advanced */
static fmi2Status do_step(void *m, double t, double h)
{
    Ctl *c = m;
    const double *v = &c->d.reals[VR_q];
    if (!c->b.bound) {
        fmi_log(c->inst, fmi2Error, NULL, "doStep: the controller is not configured");
        return fmi2Error;
    }
    afc_inputs in;
    memcpy(&in, v, sizeof in);
    const LastOutputs *last = &c->last;
    afc_output out;
    if (last->valid && !memcmp(&last->in, &in, sizeof in) &&
        !memcmp(&last->state, &c->d.state, sizeof last->state) &&
        afc_same_outputs_at(&c->b.ctl, &c->d.state, last->t, t))
        out = last->out;
    else
        afc_control(&c->b.ctl, &c->d.state, t, &in, &out);
    afc_advance(&c->b.ctl, &c->d.state, &out, t, h);
    return fmi2OK;
}

static fmi2Status reset(void *m)
{
    Ctl *c = m;
    write_string_starts(&c->d);
    clear_state(c);
    return fmi2OK;
}

static fmi2Status get_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              fmi2String value[])
{
    Ctl *c = m;
    for (size_t i = 0; i < n; i++) value[i] = c->d.strings[vr[i]];
    return fmi2OK;
}

static fmi2Status set_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              const fmi2String value[])
{
    Ctl *c = m;
    return ctl_set_strings(c->inst, &ctl_parameters, c->d.strings, vr, n, value);
}

/* a deserialized state's Strings end inside their fields */
static fmi2Status check_state(void *m, const void *state)
{
    return ctl_check_strings(((Ctl *)m)->inst, &ctl_parameters,
                             ((const CtlData *)state)->strings);
}

/* controller_fmu.restore_internal_state: a configured state re-binds its parameters (the
 * estimator is read again only when its file or mode changed); refused, the layer puts the
 * previous state back */
static fmi2Status state_restored(void *m)
{
    Ctl *c = m;
    if (!c->d.configured) {
        ctl_unbind(&c->b);
        return fmi2OK;
    }
    if (ctl_is_bound_to(&c->b, &ctl_parameters, fmi_resources(c->inst), &c->d.cfg, c->d.strings))
        return fmi2OK;
    afc_state state = c->d.state;
    int32_t singular = c->d.singular;
    char err[SA_MESSAGE_SIZE];
    if (configure(c, 0, err, sizeof err)) {
        fmi_log(c->inst, fmi2Error, NULL, "set_state: %s", err);
        return fmi2Error;
    }
    c->d.state = state;
    c->d.singular = singular;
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
    .guid = MODEL_GUID,
};
