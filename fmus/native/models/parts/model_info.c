/* The layer's view of a standalone model and the numbers of its messages (model_info.h). */
#include <math.h>
#include <stdio.h>

#include "model_info.h"

void sa_model_info(FmiModelInfo *info, const FmiModelInfo *tables, double *reals,
                   fmi2Integer *ints, int eager, void *state, size_t size)
{
    *info = *tables;
    info->reals = reals;
    info->ints = ints;
    info->eagerOutputs = eager;
    info->state = state;
    info->stateSize = size;
    fmi_write_starts(info);
}

void sa_repr(double v, char *out, size_t size) { fmi_repr_double(v, out, size); }

void sa_g(double v, int digits, char *out, size_t size)
{
    if (isnan(v)) snprintf(out, size, "nan");
    else snprintf(out, size, "%.*g", digits, v);
}
