/*
 * What the two source models (models/Trajectory.c, models/Disturbance.c) share: the hooks
 * that are the same for a model that is one plain struct with no String variables
 * (initialization and refresh over the model's own two hooks, String refusal, the instance
 * freed), and the communication point of a step (the master's Clock).
 *
 * A source model's instance begins with a SourceModel (`base`, bound to the model's
 * SourceHooks), then its data: one plain struct, the FMU state. The model's initialize
 * validates the parameters and sets the state from them (fmi2Error with one line naming the
 * call `hook`); its compute_outputs writes the outputs.
 */
#ifndef AFCAFL_PARTS_SOURCE_MODEL_H
#define AFCAFL_PARTS_SOURCE_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "fmus/native/fmi2/fmi2_layer.h"

typedef struct SourceModel SourceModel;

typedef struct {
    const char *model;      /* its modelIdentifier, for messages */
    fmi2Status (*initialize)(SourceModel *p, const char *hook);
    fmi2Status (*compute_outputs)(SourceModel *p);
} SourceHooks;

struct SourceModel {
    FmiInstance *inst;
    const SourceHooks *hooks;
};

/* initialize on entering and on exiting initialization mode, the outputs after it; a
 * refresh in initialization mode validates the parameters again (they may have changed) */
fmi2Status source_enter_initialization(void *m);
fmi2Status source_exit_initialization(void *m);
fmi2Status source_refresh(void *m);
void source_free_model(void *m);
/* no String variables: any get or set of one is fmi2Error */
fmi2Status source_get_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              fmi2String value[]);
fmi2Status source_set_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              const fmi2String value[]);

/* the number of the communication point t lands on with a fixed step h (rint: Python's
 * round, half to even), if t is within 1e-6 steps of it: 1 and *k, else 0. A master's
 * fixed-step time, k h or a floating-point sum of steps (3.9e-10 steps off after 5000), lands
 * on its point; the time after a variable step, or a tiny one (whose grid means nothing),
 * almost never does, and is taken as given. */
int source_point(double t, double h, int64_t *k);

#endif
