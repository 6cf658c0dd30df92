/* The AFCAFL controller in plain C99 (libc + libm): controller/law.py, rmac.py and afc.py
 * written with the same operations in the same order, so that it gives the Python
 * definition's doubles (same libm, compiled with -ffp-contract=off);
 * tests/test_controller_c.py holds the two together.
 *
 * For an FMU's model.c:
 *
 *   afc_config cfg;  afc_config_default(&cfg);          parameters -> cfg fields
 *   fzs_estimator est;                                    (mode 1-3: a fuzzy IN system)
 *   fzs_load_builtin(&est, FZS_DIAGONAL, err, n)          or fzs_load_file(&est, path, ...)
 *   afc_controller c;
 *   afc_controller_init(&c, &cfg, &est, err, sizeof err)  at initialization (checks cfg)
 *   afc_state s;  afc_state_init(&s);                     the state: a plain struct
 *   afc_control(&c, &s, t, &inputs, &out)                 at every get (pure in s)
 *   afc_advance(&c, &s, &out, t, h)                       at every doStep
 *   afc_controller_free(&c);  fzs_free(&est);
 *
 * afc_state holds no pointers: FMU state get/set is a struct copy, serialization its bytes.
 * One afc_controller per FMU instance (it owns the fuzzy evaluator's scratch); an
 * fzs_estimator may be shared by instances (it is not changed by evaluation).
 */
#ifndef AFCAFL_LAW_H
#define AFCAFL_LAW_H

#include <stddef.h>
#include <stdint.h>

#include "fuzzy_system.h"

#ifdef __cplusplus
extern "C" {
#endif

/* law.Mode, as the FMU parameter `mode` numbers them */
enum { AFC_PD = 1, AFC_AFCAFL = 2, AFC_AFCAFL_FULL = 3, AFC_MODEL = 4 };

/* what the functions return */
enum { AFC_OK = 0, AFC_BAD_CONFIG = -1, AFC_NO_MEMORY = -2, AFC_NONFINITE_INPUT = -3 };

/* law.ControllerConfig and the masses of the model IN, named as the FMU parameters */
typedef struct {                    /* fixed-width fields: part of an FMU's state */
    int32_t mode;                   /* AFC_PD .. AFC_MODEL */
    double Kp, Kd;                  /* RMAC gains (1/s2, 1/s), on x, y and phi */
    double Kt;                      /* N.m/A */
    double l[3];                    /* link lengths (m) */
    double phi0;                    /* end orientation held (rad) */
    double m[3], m_payload;         /* point masses (kg), mode AFC_MODEL only */
    double Td_filter;               /* s, 0: no filter */
    double IN_scale;                /* factor on the IN estimate */
    double IN_sample_period;        /* s, 0: IN at every call */
    double jacobian_min_det;        /* m2 */
    double jacobian_damping;
} afc_config;

/* law.ControllerState; has_* = 0 stands for Python's None */
typedef struct {                    /* fixed-width fields: part of an FMU's state */
    int32_t has_td_filtered;
    double td_filtered[3];          /* filter output at the last committed point (N.m) */
    double last_step;               /* length of the step since that point (s) */
    int32_t has_in_held;
    double in_held[6];              /* IN held by the sampler (11, 12, 13, 22, 23, 33) */
    double next_sample;             /* when the sampler evaluates IN again (s) */
} afc_state;

/* the 18 controller inputs, in the FMU's order (also readable as double[18]) */
typedef struct {
    double q[3], qd[3], qdd[3], tau[3];
    double x_ref, y_ref, xd_ref, yd_ref, xdd_ref, ydd_ref;
} afc_inputs;

/* law.ControlOutput with rmac.RmacResult flattened */
typedef struct {                    /* fixed-width fields: part of an FMU's state */
    double current[3];              /* Ia (A): the output I */
    double inertia[6];              /* IN in use; the output IN is inertia[0], [3], [5] */
    double td_estimate[3];          /* Td* after the optional filter (N.m): Td_est */
    double td_raw[3];               /* Td* = tau - IN qdd (N.m) */
    double qdd_ref[3], xdd_ref[3], task_error[3];
    double det_ja;                  /* det of the augmented Jacobian (m2) */
    int32_t damped;                 /* the near-singular damped solve was used */
} afc_output;

typedef struct {
    afc_config config;
    struct { double a1, a2, a3, b12, b13, b23, l1, l2, l3; } coeffs;   /* model IN */
    const fzs_estimator *estimator; /* modes 1-3; not owned */
    void *work;                     /* the evaluator's scratch, owned */
} afc_controller;

/* the defaults of ControllerConfig and of the FMU (mode AFC_AFCAFL, the paper's arm) */
void afc_config_default(afc_config *cfg);

/* AFC_OK, or AFC_BAD_CONFIG with one line in err naming the parameter (the messages of
 * ControllerConfig / PDGains / ArmParameters) */
int afc_config_check(const afc_config *cfg, char *err, size_t err_size);

/* Check cfg and bind the estimator: modes AFC_PD and AFC_AFCAFL need a diagonal one,
 * AFC_AFCAFL_FULL a full one, AFC_MODEL none (pass NULL; it is ignored). */
int afc_controller_init(afc_controller *c, const afc_config *cfg, const fzs_estimator *est,
                        char *err, size_t err_size);
void afc_controller_free(afc_controller *c);

/* ControllerState() */
void afc_state_init(afc_state *s);

/* law.control at time t (s): a pure function of (c's config, s, t, in). Every input must
 * be finite: else AFC_NONFINITE_INPUT and every output NaN. */
int afc_control(afc_controller *c, const afc_state *s, double t, const afc_inputs *in,
                afc_output *out);

/* 1 when afc_control from s gives the same outputs at t1 as at t2 (the time enters them only
 * through whether the IN sampler is due) */
int afc_same_outputs_at(const afc_controller *c, const afc_state *s, double t1, double t2);

/* law.advance: the state after a step from t of length h (s), given the outputs at t */
void afc_advance(const afc_controller *c, afc_state *s, const afc_output *out, double t,
                 double h);

/* the estimator's IN at q alone (estimator(q) in law.py, before IN_scale) */
void afc_estimate(afc_controller *c, const double q[3], double inertia[6]);

#ifdef __cplusplus
}
#endif

#endif
