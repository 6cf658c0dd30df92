/* The benchmark's closed loop in one C loop, no FMI: the plant kernel (plant/dynamics_core.h)
 * and the controller in plain C (controller/native/law.h), coupled as the master couples the
 * FMUs with loose coupling in the order reference, controller, disturbance, plant: at each
 * communication point the controller gets the plant's outputs computed with the inputs held
 * over the previous step (qdd and tau of the previous current and tip force), then the plant
 * gets the new current and the tip force for the next step. The reference is the circle of
 * controller/trajectory.py, the disturbance the tip pulse train of
 * harness/experiment/disturbances.py (given in steps). Compiled at bench time by
 * harness/studies/bench.py (cc -O2 -ffp-contract=off, libc and libm only) and driven through
 * ctypes; tests/test_flavours.py holds its trajectory to the master's on the FMUs.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "dynamics_core.h"
#include "law.h"

/* the loop's scenario; the controller's parameters are the FMU's defaults with `mode` */
typedef struct {
    Coeffs arm;                     /* plant.params.InertiaCoefficients */
    double kt;                      /* N.m/A */
    double q0[3];                   /* rad; qd0 = 0 */
    double h;                       /* communication step (s) */
    long steps;                     /* communication points 1..steps after t = 0 */
    int substeps;                   /* RK4 sub-steps per communication step */
    int mode;                       /* AFC_PD .. AFC_MODEL */
    double center[2], radius, speed;        /* the circle (m, m, m/s) */
    long pulse_first, pulse_width, pulse_period;   /* steps */
    double pulse_force[2];          /* N, base frame */
    double bound;                   /* a tracking error above it ends the run (m) */
    long record_every;              /* record every this many points (and the last) */
} cd_scenario;

/* one recorded point: t, x, y, q[3], I[3], IN[3] (the diagonal in use) */
enum { CD_RECORD = 12 };

/* Runs the loop; returns the number of recorded rows (record holds room for
 * steps / record_every + 2), or -1 with err set. *seconds: the loop's wall time (the
 * controller's setup excluded); *points: communication points reached (steps + 1 unless the
 * run diverged). */
long cd_run(const cd_scenario *sc, double *record, double *seconds, long *points, char *err,
            size_t err_size)
{
    afc_config cfg;
    afc_config_default(&cfg);
    cfg.mode = sc->mode;
    fzs_estimator est;
    int structure = sc->mode == AFC_AFCAFL_FULL ? FZS_FULL : FZS_DIAGONAL;
    int with_estimator = sc->mode != AFC_MODEL;
    if (with_estimator && fzs_load_builtin(&est, structure, err, err_size) != FZS_OK)
        return -1;
    afc_controller c;
    if (afc_controller_init(&c, &cfg, with_estimator ? &est : NULL, err, err_size) != AFC_OK) {
        if (with_estimator) fzs_free(&est);
        return -1;
    }
    afc_state s;
    afc_state_init(&s);
    double q[3], qd[3] = {0.0, 0.0, 0.0}, current[3] = {0.0, 0.0, 0.0};
    memcpy(q, sc->q0, sizeof q);
    double held[2] = {0.0, 0.0};   /* the tip force held over the previous step */
    double w = sc->speed / sc->radius, r = sc->radius;
    double l1 = sc->arm.l1, l2 = sc->arm.l2, l3 = sc->arm.l3;
    double hs = sc->h / sc->substeps;
    afc_output out;
    long rows = 0, k = 0;
    int failed = 0;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k <= sc->steps; k++) {
        double t = k * sc->h;
        if (k > 0) {  /* the step from the previous point, inputs held */
            Load u = {sc->kt, {current[0], current[1], current[2]}, {0.0, 0.0, 0.0},
                      {held[0], held[1]}};
            for (int i = 0; i < sc->substeps; i++)
                if (step_rk4(&sc->arm, q, qd, &u, hs) < 0) { failed = 1; break; }
            if (failed) break;
            afc_advance(&c, &s, &out, (k - 1) * sc->h, sc->h);
        }
        /* the disturbance of the next step (the pulse's clock); at t = 0 already applied */
        long kp = k - sc->pulse_first;
        int active = kp >= 0 && kp % sc->pulse_period < sc->pulse_width;
        double force[2] = {active ? sc->pulse_force[0] : 0.0, active ? sc->pulse_force[1] : 0.0};
        if (k == 0) { held[0] = force[0]; held[1] = force[1]; }
        /* the plant's outputs at this point: qdd and tau of the inputs held */
        afc_inputs in;
        Load u = {sc->kt, {current[0], current[1], current[2]}, {0.0, 0.0, 0.0},
                  {held[0], held[1]}};
        if (joint_accelerations(&sc->arm, q, qd, &u, in.qdd) < 0) { failed = 1; break; }
        for (int i = 0; i < 3; i++) {
            in.q[i] = q[i];
            in.qd[i] = qd[i];
            in.tau[i] = sc->kt * current[i];
        }
        /* the reference (controller/trajectory.py Circle.at) */
        double cw = cos(w * t), sw = sin(w * t);
        in.x_ref = sc->center[0] + r * cw;
        in.y_ref = sc->center[1] + r * sw;
        in.xd_ref = -r * w * sw;
        in.yd_ref = r * w * cw;
        in.xdd_ref = -r * w * w * cw;
        in.ydd_ref = -r * w * w * sw;
        if (afc_control(&c, &s, t, &in, &out) != AFC_OK) { failed = 1; break; }
        for (int i = 0; i < 3; i++) current[i] = out.current[i];
        held[0] = force[0];
        held[1] = force[1];
        /* the tip (plant.kinematics.tip_terms) and the tracking error */
        double a12 = q[0] + q[1], a123 = a12 + q[2];
        double x3 = l3 * cos(a123), y3 = l3 * sin(a123);
        double x2 = l2 * cos(a12) + x3, y2 = l2 * sin(a12) + y3;
        double x = l1 * cos(q[0]) + x2, y = l1 * sin(q[0]) + y2;
        double e = hypot(x - in.x_ref, y - in.y_ref);
        int stop = !(e <= sc->bound);
        if (k % sc->record_every == 0 || k == sc->steps || stop) {
            double *row = record + rows * CD_RECORD;
            double v[CD_RECORD] = {t, x, y, q[0], q[1], q[2], current[0], current[1], current[2],
                                   out.inertia[0], out.inertia[3], out.inertia[5]};
            memcpy(row, v, sizeof v);
            rows++;
        }
        if (stop) { k++; break; }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    *seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    *points = k;
    afc_controller_free(&c);
    if (with_estimator) fzs_free(&est);
    if (failed) {
        snprintf(err, err_size, "the C loop failed at t = %.6g s (a non-finite state, input "
                 "or a singular H)", k * sc->h);
        return -1;
    }
    return rows;
}
