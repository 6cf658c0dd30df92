/*
 * AfcaflController, the standalone C model (no Python): the hooks of fmi2_layer.h over the C
 * controller (controller/native/law.h, fuzzy_system.h), doing what fmus/controller_fmu.py
 * does, message for message. The variables are the generated AfcaflController_variables.h
 * (fmus/standalone.py, from the Python Var definitions).
 *
 * An instance's values, parameters in use and controller state are one CtlData, a plain
 * struct (an FMU state is a copy of it, its serialization its bytes); the fuzzy system read
 * from the parameters and the controller bound to it are rebuilt from a CtlData when needed
 * (initialization, a restored state with other parameters). The estimator files: empty =
 * the shipped system built in; a relative path is taken from the FMU's resources folder
 * (the shipped files are at afcafl/controller/data/ there, as in the Python FMU).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"
#include "AfcaflController_variables.h"
#include "standalone_common.h"
#include "controller/native/law.h"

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
typedef char two_strings[(N_STRINGS == 2 && VR_fuzzy_full == VR_fuzzy_diagonal + 1) ? 1 : -1];
typedef char modes[(CHOICES_mode_COUNT == AFC_MODEL) ? 1 : -1];

/* the longest fuzzy_diagonal / fuzzy_full value (bytes, with the NUL) */
#define STRING_SIZE 4096

typedef struct {
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    char strings[N_STRINGS][STRING_SIZE];
    int configured;     /* the parameters were validated: cfg and the estimator are bound */
    afc_config cfg;
    afc_state state;
    int singular;       /* the last outputs used the damped solve (controller_fmu._singular) */
} CtlData;

typedef struct {
    FmiInstance *inst;
    char *resources;
    CtlData d;
    /* what is bound to d (not part of an FMU state): the estimator read and the controller */
    int bound;
    afc_config bound_cfg;
    char bound_path[STRING_SIZE + 1024]; /* the file read ("" = built in) */
    int bound_kind;                      /* FZS_DIAGONAL / FZS_FULL, 0: none (afc_model) */
    fzs_estimator est;
    int has_est;
    afc_controller ctl;
} Ctl;

static const char *const LABELS[] = {"", "pd", "afcafl", "afcafl_full", "afc_model"};

static void write_starts(CtlData *d)
{
    memcpy(d->reals, real_starts, sizeof d->reals);
    for (int i = 0; i < N_INTEGERS; i++) d->ints[i] = int_starts[i];
    for (int i = 0; i < N_STRINGS; i++) snprintf(d->strings[i], STRING_SIZE, "%s", str_starts[i]);
}

static void unbind(Ctl *c)
{
    if (c->bound) afc_controller_free(&c->ctl);
    if (c->has_est) fzs_free(&c->est);
    c->bound = c->has_est = 0;
    c->bound_path[0] = 0;
    c->bound_kind = 0;
}

/* controller_fmu.clear_state */
static void clear_state(Ctl *c)
{
    unbind(c);
    c->d.configured = 0;
    afc_config_default(&c->d.cfg);
    afc_state_init(&c->d.state);
    c->d.singular = 0;
}

/* Python's repr of a str (the path in a message) */
static void repr_str(const char *s, char *out, size_t size)
{
    char quote = strchr(s, '\'') && !strchr(s, '"') ? '"' : '\'';
    size_t n = 0;
    if (size < 8) { if (size) out[0] = 0; return; }
    out[n++] = quote;
    for (const unsigned char *p = (const unsigned char *)s; *p && n + 6 < size; p++) {
        if (*p == '\\' || *p == (unsigned char)quote) { out[n++] = '\\'; out[n++] = (char)*p; }
        else if (*p == '\n') { out[n++] = '\\'; out[n++] = 'n'; }
        else if (*p == '\r') { out[n++] = '\\'; out[n++] = 'r'; }
        else if (*p == '\t') { out[n++] = '\\'; out[n++] = 't'; }
        else if (*p < 0x20 || *p == 0x7f) n += (size_t)snprintf(out + n, size - n, "\\x%02x", *p);
        else out[n++] = (char)*p;
    }
    out[n++] = quote;
    out[n] = 0;
}

/* str(Path(resources) / path) for a relative path (pathlib drops empty and "." parts),
 * the path itself when absolute */
static void resolve_path(const char *resources, const char *path, char *out, size_t size)
{
    char joined[STRING_SIZE + 1024];
    if (path[0] == '/') snprintf(joined, sizeof joined, "%s", path);
    else snprintf(joined, sizeof joined, "%s/%s", resources && *resources ? resources : ".",
                  path);
    size_t n = 0;
    const char *p = joined;
    if (*p == '/' && size > 1) out[n++] = '/';
    int first = 1;
    while (*p) {
        while (*p == '/') p++;
        const char *e = p;
        while (*e && *e != '/') e++;
        size_t len = (size_t)(e - p);
        if (len && !(len == 1 && p[0] == '.')) {
            if (!first && n + 1 < size) out[n++] = '/';
            if (n + len < size) { memcpy(out + n, p, len); n += len; }
            first = 0;
        }
        p = e;
    }
    if (n == 0 && size > 1) out[n++] = '.';
    out[n < size ? n : size - 1] = 0;
}

/* controller_fmu._configure (and _load_estimator): validate the parameters (the Python FMU's
 * messages, in its order), read the estimator and bind the controller; 0, or 1 with one
 * line in err. With reread = 0 an estimator file already read for the same path serves. */
static int configure(Ctl *c, int reread, char *err, size_t size)
{
    CtlData *d = &c->d;
    int mode = d->ints[VR_mode];
    if (mode < 1 || mode > CHOICES_mode_COUNT) {
        snprintf(err, size, "mode = %d is not a valid %s (%s)", mode, CHOICES_mode_NAME,
                 CHOICES_mode_LEGEND);
        return 1;
    }
    afc_config cfg;
    afc_config_default(&cfg);
    const double *v = d->reals;
    cfg.mode = mode;
    cfg.Kp = v[VR_Kp];
    cfg.Kd = v[VR_Kd];
    cfg.Kt = v[VR_Kt];
    for (int i = 0; i < 3; i++) {
        cfg.l[i] = v[VR_l + i];
        cfg.m[i] = v[VR_m + i];
    }
    cfg.phi0 = v[VR_phi0];
    cfg.m_payload = v[VR_m_payload];
    cfg.Td_filter = v[VR_Td_filter];
    cfg.IN_scale = v[VR_IN_scale];
    cfg.IN_sample_period = v[VR_IN_sample_period];
    cfg.jacobian_min_det = v[VR_jacobian_min_det];
    cfg.jacobian_damping = v[VR_jacobian_damping];
    if (afc_config_check(&cfg, err, size) != AFC_OK) return 1;
    /* the estimator (controller_fmu._load_estimator) */
    int kind = mode == AFC_MODEL ? 0 : mode == AFC_AFCAFL_FULL ? FZS_FULL : FZS_DIAGONAL;
    char path[sizeof c->bound_path] = "";
    const char *name = kind == FZS_FULL ? "fuzzy_full" : "fuzzy_diagonal";
    if (kind) {
        const char *value = d->strings[kind == FZS_FULL ? VR_fuzzy_full : VR_fuzzy_diagonal];
        if (*value) resolve_path(c->resources, value, path, sizeof path);
    }
    int same = c->has_est && c->bound_kind == kind && strcmp(c->bound_path, path) == 0
               && !(reread && *path);
    fzs_estimator est;
    memset(&est, 0, sizeof est);
    if (kind && !same) {
        char msg[SA_MESSAGE_SIZE];
        int rc = *path ? fzs_load_file(&est, path, msg, sizeof msg)
                       : fzs_load_builtin(&est, kind, msg, sizeof msg);
        if (rc != FZS_OK) {
            snprintf(err, size, "%s", msg);
            return 1;
        }
        if (est.structure != kind) {
            char r[sizeof path + 64];
            repr_str(path, r, sizeof r);
            snprintf(err, size, "%s = %s is a %s IN system; mode %s needs a %s one", name, r,
                     est.structure == FZS_FULL ? "full" : "diagonal", LABELS[mode],
                     kind == FZS_FULL ? "full" : "diagonal");
            fzs_free(&est);
            return 1;
        }
    }
    if (c->bound) afc_controller_free(&c->ctl);
    c->bound = 0;
    if (kind && !same) {
        if (c->has_est) fzs_free(&c->est);
        c->est = est;
        c->has_est = 1;
    } else if (!kind && c->has_est) {
        fzs_free(&c->est);
        c->has_est = 0;
    }
    c->bound_kind = kind;
    snprintf(c->bound_path, sizeof c->bound_path, "%s", path);
    if (afc_controller_init(&c->ctl, &cfg, kind ? &c->est : NULL, err, size) != AFC_OK) {
        afc_controller_free(&c->ctl);
        return 1;
    }
    c->bound = 1;
    c->bound_cfg = cfg;
    d->cfg = cfg;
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
    if (out->damped == c->d.singular) return fmi2OK;
    c->d.singular = out->damped;
    char ts[40];
    sa_g(t, 6, ts, sizeof ts);
    if (out->damped) {
        char det[40], q[3][48];
        sa_g(out->det_ja, 3, det, sizeof det);
        for (int i = 0; i < 3; i++) {  /* repr(round(x, 6)) */
            char six[64];
            snprintf(six, sizeof six, "%.6f", in->q[i]);
            sa_repr(isfinite(in->q[i]) ? strtod(six, NULL) : in->q[i], q[i], sizeof q[i]);
        }
        fmi_log(c->inst, fmi2Warning, NULL, "t = %s s: near-singular Jacobian (det Ja = %s m2 "
                "at q = (%s, %s, %s)): damped least-squares solve", ts, det, q[0], q[1], q[2]);
        return fmi2Warning;
    }
    fmi_log(c->inst, fmi2OK, NULL, "t = %s s: Jacobian regular again", ts);
    return fmi2OK;
}

/* controller_fmu.compute_outputs at time t */
static fmi2Status compute_outputs(Ctl *c, double t)
{
    double v[N_INPUTS];
    size_t bad[N_INPUTS];
    size_t nbad = sa_read_inputs(c->d.reals, VR_q, N_INPUTS, v, bad);
    if (nbad) {
        unsigned char fed[N_REALS];
        if (sa_reached(VR_q, bad, nbad, fed) == N_REAL_OUTPUTS)  /* nothing to compute */
            return sa_mask_outputs(c->inst, c->d.reals, t, VR_q, v, bad, nbad);
    }
    double raw[N_INPUTS];
    memcpy(raw, v, sizeof raw);
    if (nbad) sa_substitute(VR_q, v, bad, nbad);
    afc_inputs in;
    memcpy(&in, v, sizeof in);
    afc_output out;
    if (afc_control(&c->ctl, &c->d.state, t, &in, &out) != AFC_OK) {
        fmi_log(c->inst, fmi2Error, NULL, "refresh: the controller got non-finite inputs");
        return fmi2Error;
    }
    fmi2Status s = write_outputs(c, t, &in, &out);
    if (nbad) {
        fmi2Status w = sa_mask_outputs(c->inst, c->d.reals, t, VR_q, raw, bad, nbad);
        if (w > s) s = w;
    }
    return s;
}

/* --- hooks ------------------------------------------------------------------------------ */

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    Ctl *c = calloc(1, sizeof *c);
    if (!c || !(c->resources = strdup(resources ? resources : ""))) {
        free(c);
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    c->inst = inst;
    write_starts(&c->d);
    clear_state(c);
    memset(info, 0, sizeof *info);
    info->reals = c->d.reals;
    info->nReals = N_REALS;
    info->realAccess = real_access;
    info->realNames = real_names;
    info->ints = c->d.ints;
    info->nInts = N_INTEGERS;
    info->intAccess = int_access;
    info->intNames = int_names;
    info->nStrings = N_STRINGS;
    info->stringAccess = str_access;
    info->stringNames = str_names;
    info->nBooleans = 0;
    info->logCategories = log_categories;
    info->eagerOutputs = 0;  /* the inputs always change before the outputs are read */
    return c;
}

static void free_model(void *m)
{
    Ctl *c = m;
    unbind(c);
    free(c->resources);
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
    if (fmi_in_initialization(c->inst) || !c->bound) {
        fmi2Status s = initialize(c, "refresh", 0);
        if (s != fmi2OK) return s;
    }
    return compute_outputs(c, fmi_time(c->inst));
}

/* controller_fmu.step: the outputs at t, then the state advanced */
static fmi2Status do_step(void *m, double t, double h)
{
    Ctl *c = m;
    double v[N_INPUTS];
    size_t bad[N_INPUTS];
    size_t nbad = sa_read_inputs(c->d.reals, VR_q, N_INPUTS, v, bad);
    if (nbad) return sa_reject_step(c->inst, t, h, VR_q, v, bad, nbad);
    if (!c->bound) {
        fmi_log(c->inst, fmi2Error, NULL, "doStep: the controller is not configured");
        return fmi2Error;
    }
    afc_inputs in;
    memcpy(&in, v, sizeof in);
    afc_output out;
    afc_control(&c->ctl, &c->d.state, t, &in, &out);
    afc_advance(&c->ctl, &c->d.state, &out, t, h);
    return fmi2OK;
}

static fmi2Status reset(void *m)
{
    Ctl *c = m;
    write_starts(&c->d);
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
    for (size_t i = 0; i < n; i++) {  /* all checked before any is set */
        if (!value[i]) {
            fmi_log(c->inst, fmi2Error, NULL, "set: %s: a NULL string (pass \"\" for the "
                    "built-in system)", str_names[vr[i]]);
            return fmi2Error;
        }
        if (strlen(value[i]) >= STRING_SIZE) {
            fmi_log(c->inst, fmi2Error, NULL, "set: %s: %zu bytes is longer than this FMU "
                    "takes (%d)", str_names[vr[i]], strlen(value[i]), STRING_SIZE - 1);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < n; i++) snprintf(c->d.strings[vr[i]], STRING_SIZE, "%s", value[i]);
    return fmi2OK;
}

static fmi2Status save_state(void *m, void **blob)
{
    Ctl *c = m;
    fmi2Status s = sa_save(&c->d, sizeof c->d, blob);
    if (s != fmi2OK) fmi_log(c->inst, fmi2Error, NULL, "get_state: out of memory");
    return s;
}

/* controller_fmu.restore_internal_state: a configured state re-binds its parameters (the
 * estimator is read again only when its file or mode changed) */
static fmi2Status restore_state(void *m, const void *blob)
{
    Ctl *c = m;
    CtlData saved = c->d;
    memcpy(&c->d, blob, sizeof c->d);
    for (int i = 0; i < N_STRINGS; i++) c->d.strings[i][STRING_SIZE - 1] = 0;
    if (!c->d.configured) {
        unbind(c);
        return fmi2OK;
    }
    if (c->bound && memcmp(&c->bound_cfg, &c->d.cfg, sizeof c->d.cfg) == 0) {
        /* the same configuration: only the estimator file may differ */
        int kind = c->bound_kind;
        char path[sizeof c->bound_path] = "";
        if (kind) {
            const char *v = c->d.strings[kind == FZS_FULL ? VR_fuzzy_full : VR_fuzzy_diagonal];
            if (*v) resolve_path(c->resources, v, path, sizeof path);
        }
        if (strcmp(path, c->bound_path) == 0) return fmi2OK;
    }
    afc_state state = c->d.state;
    int singular = c->d.singular;
    char err[SA_MESSAGE_SIZE];
    if (configure(c, 0, err, sizeof err)) {
        c->d = saved;
        fmi_log(c->inst, fmi2Error, NULL, "set_state: %s", err);
        return fmi2Error;
    }
    c->d.state = state;
    c->d.singular = singular;
    return fmi2OK;
}

static void free_state(void *blob) { free(blob); }

static fmi2Status serialize(void *m, const void *blob, unsigned char **bytes, size_t *size)
{
    Ctl *c = m;
    fmi2Status s = sa_serialize(blob, sizeof c->d, bytes, size);
    if (s != fmi2OK) fmi_log(c->inst, fmi2Error, NULL, "serialize: out of memory");
    return s;
}

static fmi2Status deserialize(void *m, const unsigned char *bytes, size_t size, void **blob)
{
    Ctl *c = m;
    return sa_deserialize(c->inst, bytes, size, sizeof c->d, blob);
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
