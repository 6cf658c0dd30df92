/*
 * Disturbance, the standalone C model: the master's disturbance source as an FMU, the hooks
 * of fmi2_layer.h with harness/experiment/disturbances.py written in C beside them (the same
 * operations in the same order: the same doubles). The variables are the generated
 * Disturbance_variables.h (fmus/standalone.py, from fmus/disturbance_fmu.py).
 *
 * Any step a master gives (a variable step, 1e-14 s, one that divides nothing): the outputs
 * are the load at the time of the communication point, held by the master over its step.
 * That time is the start time at initialization; after a doStep from t by h it is k h,
 * k = round((t + h) / h), when t + h is within 1e-6 steps of k h (the master's Clock: point
 * k of a fixed step h is at k h, so a fixed-step run gives the Python source's doubles), and
 * t + h otherwise (the Trajectory FMU's rule). An edge (the torque's start, a pulse's start
 * and end) is reached at a point within 1e-9 max(1, |t|) s of it (the controller's sampler's
 * rule): a pulse acts from the first point at or after its start to the first at or after
 * its end, exactly the pulse when the step divides its edges; one that lies wholly between
 * two points is not seen (doStep says so: fmi2Warning, one line). The sine is sampled at the
 * point and held.
 * Bad parameters (a kind out of range: the message gives the legend; a pulse period that is
 * not positive, a width below 0) are fmi2Error at initialization.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "Disturbance_variables.h"
#include "fmus/native/models/parts/model_info.h"
#include "fmus/native/models/parts/source_model.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846  /* math.pi */
#endif

enum { KIND_NONE = 1, KIND_TORQUE, KIND_PULSE, KIND_SPRING, KIND_SINE };

typedef struct {
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    int32_t kind;
    int32_t pad;                             /* the layout is the same on every platform */
    double t;                                /* the time of the outputs */
} DistData;

/* an instance: the shared part's base, then the FMU state */
typedef struct {
    SourceModel base;
    DistData d;
} Dist;

/* how close to an edge a point counts as on it (controller/law.py's _sample_due) */
static double edge_tolerance(double t) { return 1e-9 * fmax(1.0, fabs(t)); }

/* the start of the pulse that is on or last began at t (-inf before the first one) */
static double pulse_start_at(const double *v, double t)
{
    double first = v[VR_pulse_first], period = v[VR_pulse_period];
    double j = t - first, eps = edge_tolerance(t);
    if (j < -eps) return -INFINITY;
    return first + floor((j + eps) / period) * period;
}

/* TipPulse.active at time t: in [start, start + width) of a pulse, edges to the tolerance */
static int pulse_on(const double *v, double t)
{
    double a = pulse_start_at(v, t);
    return t - a < v[VR_pulse_width] - edge_tolerance(t);
}

/* a parameter that must be `must`: 0 if `ok`, else 1 with its message */
static int refuse_unless(int ok, const double *v, int vr, const char *must, char *err,
                         size_t size)
{
    if (ok) return 0;
    char r[40];
    sa_repr(v[vr], r, sizeof r);
    snprintf(err, size, "%s = %s must be %s", real_names[vr], r, must);
    return 1;
}

static int configure(DistData *d, char *err, size_t size)
{
    const double *v = d->reals;
    int kind = d->ints[VR_kind];
    if (kind < 1 || kind > CHOICES_kind_COUNT) {
        snprintf(err, size, "kind = %d is not a valid %s (%s)", kind, CHOICES_kind_NAME,
                 CHOICES_kind_LEGEND);
        return 1;
    }
    d->kind = kind;
    switch (kind) {
    case KIND_PULSE: {  /* (the layer refuses a value that is not finite at the set) */
        double w = v[VR_pulse_width], period = v[VR_pulse_period];
        return refuse_unless(w >= 0, v, VR_pulse_width, "at least 0", err, size)
            || refuse_unless(period > 0, v, VR_pulse_period, "positive", err, size);
    }
    case KIND_SPRING: {
        int ho = d->ints[VR_spring_horizontal_only];
        if (ho != 0 && ho != 1) {
            snprintf(err, size, "spring_horizontal_only = %d must be 0 or 1", ho);
            return 1;
        }
        return 0;
    }
    default:
        return 0;
    }
}

static fmi2Status initialize(SourceModel *base, const char *hook)
{
    Dist *p = (Dist *)base;
    char err[SA_MESSAGE_SIZE];
    if (configure(&p->d, err, sizeof err)) {
        fmi_log(p->base.inst, fmi2Error, NULL, "%s: %s", hook, err);
        return fmi2Error;
    }
    p->d.t = fmi_time(p->base.inst);
    return fmi2OK;
}

/* the plant_inputs of the kind at the outputs' time from the tip (x, y) */
static fmi2Status compute_outputs(SourceModel *base)
{
    Dist *p = (Dist *)base;
    DistData *d = &p->d;
    double *v = d->reals;
    double tau[3] = {0.0, 0.0, 0.0}, f[2] = {0.0, 0.0};
    switch (d->kind) {
    case KIND_TORQUE:  /* ConstantTorque */
        if (d->t >= v[VR_torque_start] - edge_tolerance(d->t))
            for (int i = 0; i < 3; i++) tau[i] = v[VR_torque + i];
        break;
    case KIND_PULSE:  /* TipPulse.active */
        if (pulse_on(v, d->t)) {
            f[0] = v[VR_pulse_force];
            f[1] = v[VR_pulse_force + 1];
        }
        break;
    case KIND_SPRING: {  /* TipSpring */
        double s = v[VR_spring_stiffness];
        f[0] = -s * (v[VR_x] - v[VR_spring_anchor]);
        f[1] = d->ints[VR_spring_horizontal_only] ? 0.0 : -s * (v[VR_y] - v[VR_spring_anchor + 1]);
        break;
    }
    case KIND_SINE: {  /* SinusoidalTorque, at Clock.t */
        double s = sin(2 * M_PI * v[VR_sine_frequency] * d->t);
        for (int i = 0; i < 3; i++) tau[i] = v[VR_sine_amplitude + i] * s;
        break;
    }
    default:
        break;
    }
    memcpy(&v[VR_tau_d], tau, sizeof tau);
    memcpy(&v[VR_F_tip], f, sizeof f);
    return fmi2OK;
}

/* --- hooks ------------------------------------------------------------------------------ */

/* the generated tables as the layer reads them */
static const FmiModelInfo model_tables = {MODEL_INFO_TABLES};
static const SourceHooks source_hooks = {MODEL_IDENTIFIER, initialize, compute_outputs};

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    (void)resources;
    Dist *p = calloc(1, sizeof *p);
    if (!p) {
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    p->base.inst = inst;
    p->base.hooks = &source_hooks;
    /* not eager: the outputs need the tip of the new point */
    sa_model_info(info, &model_tables, p->d.reals, p->d.ints, 0, &p->d, sizeof p->d);
    p->d.kind = KIND_NONE;
    return p;
}

/* the time of the point a step from t by h lands on (the header's rule) */
static double point_time(double t, double h)
{
    int64_t k;
    return source_point(t + h, h, &k) ? (double)k * h : t + h;
}

static fmi2Status do_step(void *m, double t, double h)
{
    Dist *p = m;
    DistData *d = &p->d;
    double from = d->t, to = point_time(t, h);
    d->t = to;
    const double *v = d->reals;
    /* pulses that can be missed: of a width above the tolerance, with gaps between them */
    if (d->kind != KIND_PULSE || !(v[VR_pulse_width] > edge_tolerance(to))
        || v[VR_pulse_width] >= v[VR_pulse_period])
        return fmi2OK;
    /* the first pulse that begins after `from`: unseen if it also ends by `to` */
    double a = pulse_start_at(v, from);
    a = a == -INFINITY ? v[VR_pulse_first] : a + v[VR_pulse_period];
    double b = a + v[VR_pulse_width];
    if (!(a > from + edge_tolerance(from) && to >= b - edge_tolerance(to))) return fmi2OK;
    char sa[40], sb[40], sf[40], st[40], sh[40];
    sa_repr(a, sa, sizeof sa);
    sa_repr(b, sb, sizeof sb);
    sa_repr(from, sf, sizeof sf);
    sa_repr(to, st, sizeof st);
    sa_repr(h, sh, sizeof sh);
    fmi_log(p->base.inst, fmi2Warning, NULL, "doStep: the pulse from %s s to %s s lies between "
            "the communication points %s s and %s s: a step of %s s does not see it (a step "
            "of at most pulse_width does)", sa, sb, sf, st, sh);
    return fmi2Warning;
}

static fmi2Status reset(void *m)
{
    Dist *p = m;
    p->d.kind = KIND_NONE;
    p->d.t = 0.0;
    return fmi2OK;
}

/* a deserialized state: its kind one of the choices */
static fmi2Status check_state(void *m, const void *state)
{
    const DistData *d = state;
    if (d->kind >= KIND_NONE && d->kind <= CHOICES_kind_COUNT) return fmi2OK;
    fmi_log(((SourceModel *)m)->inst, fmi2Error, NULL, "fmi2DeSerializeFMUstate: the state's "
            "kind (%d) is out of range: it was not made by this FMU", (int)d->kind);
    return fmi2Error;
}

const FmiModelHooks fmi_model_hooks = {
    .instantiate = instantiate,
    .free_model = source_free_model,
    .setup_experiment = NULL,
    .enter_initialization = source_enter_initialization,
    .exit_initialization = source_exit_initialization,
    .refresh = source_refresh,
    .do_step = do_step,
    .terminate = NULL,
    .reset = reset,
    .get_strings = source_get_strings,
    .set_strings = source_set_strings,
    .get_booleans = NULL,
    .set_booleans = NULL,
    .check_state = check_state,
    .guid = MODEL_GUID,
};
