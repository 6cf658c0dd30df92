/* The shared hooks of the two source models (source_model.h). */
#include <math.h>
#include <stdlib.h>

#include "source_model.h"

fmi2Status source_enter_initialization(void *m)
{
    SourceModel *p = m;
    return p->hooks->initialize(p, "enter_initialization");
}

fmi2Status source_exit_initialization(void *m)
{
    SourceModel *p = m;
    fmi2Status s = p->hooks->initialize(p, "exit_initialization");
    return s != fmi2OK ? s : p->hooks->compute_outputs(p);
}

fmi2Status source_refresh(void *m)
{
    SourceModel *p = m;
    if (fmi_in_initialization(p->inst)) {
        fmi2Status s = p->hooks->initialize(p, "refresh");
        if (s != fmi2OK) return s;
    }
    return p->hooks->compute_outputs(p);
}

void source_free_model(void *m) { free(m); }

static fmi2Status no_strings(SourceModel *p, size_t n)
{
    if (n) fmi_log(p->inst, fmi2Error, NULL, "%s has no String variables", p->hooks->model);
    return n ? fmi2Error : fmi2OK;
}

fmi2Status source_get_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              fmi2String value[])
{
    (void)vr; (void)value;
    return no_strings(m, n);
}

fmi2Status source_set_strings(void *m, const fmi2ValueReference vr[], size_t n,
                              const fmi2String value[])
{
    (void)vr; (void)value;
    return no_strings(m, n);
}

int source_point(double t, double h, int64_t *k)
{
    double n = t / h;
    double r = rint(n);
    if (!(fabs(n - r) <= 1e-6)) return 0;
    *k = (int64_t)r;
    return 1;
}
