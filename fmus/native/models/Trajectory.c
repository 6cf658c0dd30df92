/*
 * Trajectory, the standalone C model: the reference source of the master as an FMU, the
 * hooks of fmi2_layer.h over controller/native/trajectory.c (controller/trajectory.py bit for
 * bit). The variables are the generated Trajectory_variables.h (fmus/standalone.py, from
 * fmus/trajectory_fmu.py).
 *
 * Time: at initialization the outputs are the trajectory at the start time; after a doStep
 * from t by h at k h, k = round((t + h) / h), when t + h is within 1e-6 steps of k h (the
 * master's Clock: point k of a fixed step h is at k h), at t + h otherwise.
 * Bad parameters (a shape out of range, the Python classes' checks, a path that leaves the
 * arm's reach with phi0 held) are fmi2Error at initialization with one line.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "Trajectory_variables.h"
#include "fmus/native/models/parts/model_info.h"
#include "fmus/native/models/parts/source_model.h"
#include "controller/native/trajectory.h"

typedef char outputs_contiguous[(VR_y_ref == VR_x_ref + 1 && VR_xd_ref == VR_x_ref + 2 &&
                                 VR_yd_ref == VR_x_ref + 3 && VR_xdd_ref == VR_x_ref + 4 &&
                                 VR_ydd_ref == VR_x_ref + 5) ? 1 : -1];

/* samples of the path in the reach check (the circle: 0.1 mm apart at R = 0.1 m) */
#define REACH_SAMPLES 6284

typedef struct {
    double reals[N_REALS];
    fmi2Integer ints[N_INTEGERS];
    traj_shape tr;
    double t;        /* the time of the outputs */
} TrajData;

/* an instance: the shared part's base, then the FMU state */
typedef struct {
    SourceModel base;
    TrajData d;
} Traj;

/* the shape of the parameters; 0, or 1 with one line in err */
static int configure(TrajData *d, char *err, size_t size)
{
    const double *v = d->reals;
    int shape = d->ints[VR_shape];
    if (shape < 1 || shape > CHOICES_shape_COUNT) {
        snprintf(err, size, "shape = %d is not a valid %s (%s)", shape, CHOICES_shape_NAME,
                 CHOICES_shape_LEGEND);
        return 1;
    }
    switch (shape) {
    case TRAJ_CIRCLE:
        traj_circle(&d->tr, v[VR_center], v[VR_center + 1], v[VR_radius], v[VR_speed]);
        break;
    case TRAJ_LINE:
        traj_line(&d->tr, v[VR_line_start], v[VR_line_start + 1], v[VR_line_end],
                  v[VR_line_end + 1], v[VR_line_duration]);
        break;
    default:
        traj_figure8(&d->tr, v[VR_center], v[VR_center + 1], v[VR_half_width],
                     v[VR_half_height], v[VR_period]);
    }
    if (traj_check(&d->tr, err, size)) return 1;
    for (int i = 0; i < 3; i++) {
        double x = v[VR_l + i];
        if (!(isfinite(x) && x > 0)) {
            char r[40];
            sa_repr(x, r, sizeof r);
            snprintf(err, size, "%s = %s must be > 0 and finite", real_names[VR_l + i], r);
            return 1;
        }
    }
    char why[SA_MESSAGE_SIZE];
    if (traj_reach_check(&d->tr, &v[VR_l], v[VR_phi0], REACH_SAMPLES, why, sizeof why)) {
        snprintf(err, size, "%s: %s", CHOICES_shape_ITEMS[shape - 1], why);
        return 1;
    }
    return 0;
}

static fmi2Status initialize(SourceModel *base, const char *hook)
{
    Traj *p = (Traj *)base;
    char err[SA_MESSAGE_SIZE];
    if (configure(&p->d, err, sizeof err)) {
        fmi_log(p->base.inst, fmi2Error, NULL, "%s: %s", hook, err);
        return fmi2Error;
    }
    p->d.t = fmi_time(p->base.inst);
    return fmi2OK;
}

static fmi2Status compute_outputs(SourceModel *base)
{
    Traj *p = (Traj *)base;
    traj_sample s;
    traj_at(&p->d.tr, p->d.t, &s);
    double *o = &p->d.reals[VR_x_ref];
    o[0] = s.x;
    o[1] = s.y;
    o[2] = s.xd;
    o[3] = s.yd;
    o[4] = s.xdd;
    o[5] = s.ydd;
    return fmi2OK;
}

/* --- hooks ------------------------------------------------------------------------------ */

/* the generated tables as the layer reads them */
static const FmiModelInfo model_tables = {MODEL_INFO_TABLES};
static const SourceHooks source_hooks = {MODEL_IDENTIFIER, initialize, compute_outputs};

static void *instantiate(FmiInstance *inst, const char *resources, FmiModelInfo *info)
{
    (void)resources;
    Traj *p = calloc(1, sizeof *p);
    if (!p) {
        fmi_log(inst, fmi2Error, NULL, "instantiate: out of memory");
        return NULL;
    }
    p->base.inst = inst;
    p->base.hooks = &source_hooks;
    /* eager: do_step writes the outputs of the new point */
    sa_model_info(info, &model_tables, p->d.reals, p->d.ints, 1, &p->d, sizeof p->d);
    traj_circle(&p->d.tr, 0, 0, 1, 0);
    return p;
}

static fmi2Status do_step(void *m, double t, double h)
{
    Traj *p = m;
    int64_t k;
    p->d.t = source_point(t + h, h, &k) ? (double)k * h : t + h;
    return compute_outputs(&p->base);
}

static fmi2Status reset(void *m)
{
    Traj *p = m;
    traj_circle(&p->d.tr, 0, 0, 1, 0);
    p->d.t = 0.0;
    return fmi2OK;
}

/* no check_state: a shape out of range reads as NaN (traj_at), no field bounds a loop */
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
    .guid = MODEL_GUID,
};
