/*
 * What the standalone C models share besides their parts: the layer's view of a model's
 * generated tables and of its FMU state (a plain struct the layer copies and serializes
 * itself), and Python's text of numbers for the messages (the Python FMUs' one-line messages,
 * word for word). A non-finite or out-of-range input or parameter never reaches a model: the
 * layer refuses it at the set, from the tables' access masks and bounds.
 */
#ifndef AFCAFL_MODEL_INFO_H
#define AFCAFL_MODEL_INFO_H

#include <stddef.h>

#include "fmus/native/fmi2/fmi2_layer.h"

/* the longest message a model writes */
#define SA_MESSAGE_SIZE 2048

/* *info: the model's generated tables (`tables`, its <Model>_variables.h's
 * {MODEL_INFO_TABLES}), its buffers (eager: do_step leaves the new point's outputs in them)
 * and its FMU state: the plain struct `state` of `size` bytes (buffers included). The buffers
 * then hold the start values (the layer writes them again at fmi2Reset). */
void sa_model_info(FmiModelInfo *info, const FmiModelInfo *tables, double *reals,
                   fmi2Integer *ints, int eager, void *state, size_t size);

/* Python's repr of a float: 0.1, 800.0, 1e-05, 1e+16, inf, -inf, nan (the layer's) */
void sa_repr(double v, char *out, size_t size);
/* Python's format(v, ".<digits>g"): C's %g but "nan" for every NaN */
void sa_g(double v, int digits, char *out, size_t size);

#endif
