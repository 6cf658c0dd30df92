/*
 * The plant of the standalone C models, shared by ThreeLinkArm (models/ThreeLinkArm.c) and the
 * closed loop AfcaflArm (models/AfcaflArm.c): the arm from the parameters, their validation
 * (plant_fmu._configure: its messages, in its order) and the RK4 advance over a
 * communication step with its sub-steps and failure messages (plant_fmu.step with
 * integrate.advance / advance_lagged).
 *
 * A model says where the plant's parameters are in its buffers (PlantParameters: its
 * generated VR_ constants, names and the solver's choices; both models declare them from the
 * same Var records).
 */
#ifndef AFCAFL_PARTS_PLANT_H
#define AFCAFL_PARTS_PLANT_H

#include <stddef.h>
#include <stdint.h>

#include "fmus/native/fmi2/fmi2_layer.h"
#include "plant/dynamics_core.h"

/* the arm in use and its state (plant_fmu: self.arm, self.lagged, self.solver_options,
 * self.q, self.qd, self.i_a): a plain struct */
typedef struct {
    Coeffs k;
    double kt, tau_a, max_substep;
    int32_t lagged;
    double q[3], qd[3], ia[3];   /* ia: the actual motor current with tau_a > 0 */
} PlantCore;

/* Where a model keeps the plant's parameters: value references into its Real and Integer
 * buffers (its VR_ constants), the Reals' names, and the solver's choices (CHOICES_solver_*) */
typedef struct {
    int l, m, m_payload, Kt, tau_a, q0, qd0, max_substep, rtol, atol;  /* Reals */
    int solver, max_evaluations;                                        /* Integers */
    const char *const *real_names;
    int solver_count;
    const char *solver_name, *solver_legend;
    const char *const *solver_items;
} PlantParameters;

/* the arm of the parameter values in `reals` (no checks) */
void plant_set_arm(PlantCore *c, const double *reals, const PlantParameters *p);
/* plant_fmu._configure's checks of the parameters in `reals` / `ints` (the Python FMU's
 * messages, in its order); `model` names the FMU whose Python build has the adaptive
 * solvers. 0, or 1 with one line in err */
int plant_check(const double *reals, const fmi2Integer *ints, const PlantParameters *p,
                const char *model, char *err, size_t size);
/* the state at initialization: q0, qd0, the motors at rest (with the lag) */
void plant_start(PlantCore *c, const double *reals, const PlantParameters *p);
/* the load of the commanded current `current`, or with `actual` of the current that flows
 * (the lag's i_a; the command without a lag): the torque of the outputs qdd and tau */
void plant_load(const PlantCore *c, const double current[3], const double tau_d[3],
                const double f_tip[2], int actual, Load *u);
/* the refresh's message for a joint_accelerations error */
const char *plant_error_text(int e);
/* plant_fmu.step with integrate.advance / advance_lagged (rk4): the state from t to t + h
 * with the commanded current, tau_d and F_tip of `u` held (u->current is the command, not
 * the actual current); fmi2Discard with one line and the state unchanged when it cannot */
fmi2Status plant_advance(FmiInstance *inst, PlantCore *c, const Load *u, double t, double h);

/* Model Exchange: the plant's continuous states, in this order: q, qd, i_a (the lag's
 * actual current; constant 0 without a lag) */
#define PLANT_N_STATES 9
void plant_get_states(const PlantCore *c, double x[PLANT_N_STATES]);
void plant_set_states(PlantCore *c, const double x[PLANT_N_STATES]);
/* their derivatives with the commanded current, tau_d and F_tip held: qd, the joint
 * accelerations of the actual current, (current - i_a) / tau_a (0 without a lag); torque
 * (NULL: not wanted): Kt times the actual current. 0, or joint_accelerations' error */
int plant_derivatives(const PlantCore *c, const double current[3], const double tau_d[3],
                      const double f_tip[2], double dx[PLANT_N_STATES], double torque[3]);

#endif
