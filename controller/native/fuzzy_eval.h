/* The fuzzy evaluator's core in plain C99 (libc + libm, no Python): a Mamdani system held
 * as tables, evaluated with the semantics of controller/fuzzy/system.py (skfuzzy's).
 *
 * Used by the Python extension controller/fuzzy/_kernel.c (the tables come from
 * controller/fuzzy/compiled.py `_tables`) and by the C controller (controller/native/law.c,
 * the tables from the C readers in fuzzy_system.c, which build them the same way). One
 * algorithm, one piece of code: both give the same doubles.
 *
 * Tables (all validated by fz_system_init, never at evaluation):
 *   ints  = n_in, n_out, n_rules, (points, terms) per input, (points, terms) per output,
 *           antecedent term per rule and input (-1: don't care), consequent term per rule
 *           and output (-1: none), (first, peak, last) positive sample per output term
 *           (first = -1: never positive, or no rule uses the term)
 *   reals = per input: grid, slope[point][term], value[point][term]; rule weights;
 *           per output: grid, mf[term][point], slope[term][point]; midpoints
 *
 * A system is immutable once built and may be shared by threads; each evaluation needs a
 * scratch buffer of fz_work_size(system) bytes of its own (one per thread or instance).
 * Compile with -ffp-contract=off (no fused multiply-adds), as the extension is.
 */
#ifndef AFCAFL_FUZZY_EVAL_H
#define AFCAFL_FUZZY_EVAL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* at most this many inputs and outputs (evaluation converts them on the stack) */
#define FZ_MAX_VARIABLES 64

enum { FZ_OK = 0, FZ_BAD_TABLES = -1, FZ_NO_MEMORY = -2 };

typedef struct {
    ptrdiff_t points, terms;
    const double *grid, *slope, *value;     /* value/slope [point * terms + term] */
} fz_input;

typedef struct {
    ptrdiff_t points, terms;
    const double *grid, *mf, *slope;        /* mf/slope [term * points + point] */
    const int64_t *edges;                   /* (first, peak, last) per term */
    double midpoint;
} fz_output;

typedef struct {
    ptrdiff_t n_in, n_out, n_rules, max_in_terms, max_out_terms, max_points;
    fz_input *inputs;
    fz_output *outputs;
    const int64_t *antecedent, *consequent;
    const double *weights;
    int64_t *ints;                          /* owned copies of the tables */
    double *reals;
    ptrdiff_t n_ints, n_reals;
} fz_system;

/* Build *s from the tables (copied). FZ_OK, or FZ_BAD_TABLES with a one-line message in
 * err (as "fuzzy kernel: ..."), or FZ_NO_MEMORY. On failure *s holds nothing to free
 * (fz_system_free is still safe). */
int fz_system_init(fz_system *s, const int64_t *ints, ptrdiff_t n_ints, const double *reals,
                   ptrdiff_t n_reals, char *err, size_t err_size);

/* Release what fz_system_init allocated; *s is zeroed. */
void fz_system_free(fz_system *s);

/* Bytes of scratch one evaluation of s needs. */
size_t fz_work_size(const fz_system *s);

/* The crisp outputs y[0..n_out) for the crisp inputs x[0..n_in), which must be finite (the
 * caller checks: this does not). work: fz_work_size(s) bytes, suitably aligned (malloc). */
void fz_evaluate(const fz_system *s, const double *x, double *y, void *work);

#ifdef __cplusplus
}
#endif

#endif
