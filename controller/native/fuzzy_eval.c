/* The fuzzy evaluator's core: see fuzzy_eval.h. Moved here from controller/fuzzy/_kernel.c
 * unchanged in its arithmetic (the same operations in the same order).
 *
 * Same semantics as controller/fuzzy/definition.py (and so skfuzzy's, see system.py):
 * inputs clipped to their universe and interpolated on the sampled terms, rule firing
 * min(memberships) * weight, a term's cut the max over its rules, each output's universe
 * upsampled with the crossing points of its cut terms, aggregate max(min(cut, mf)), trapezoid
 * centroid with skfuzzy's epsilon floor on the area, the midpoint when no rule fires.
 * Where definition.py sums over the whole upsampled universe with numpy, this walks it
 * point by point: a second algorithm, held against the first and against skfuzzy.
 */
#include "fuzzy_eval.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --- construction ---------------------------------------------------------------------- */

typedef struct { const int64_t *p; ptrdiff_t n, at; } IntReader;
typedef struct { const double *p; ptrdiff_t n, at; } RealReader;

static int fail(char *err, size_t size, const char *message) {
    if (err && size) snprintf(err, size, "%s", message);
    return FZ_BAD_TABLES;
}

static int take_ints(IntReader *r, ptrdiff_t count, const int64_t **out) {
    if (count < 0 || r->at + count > r->n) return -1;
    *out = r->p + r->at;
    r->at += count;
    return 0;
}

static int take_reals(RealReader *r, ptrdiff_t count, const double **out) {
    if (count < 0 || r->at + count > r->n) return -1;
    *out = r->p + r->at;
    r->at += count;
    return 0;
}

static int positive(int64_t v) { return v > 0 && v < (1 << 24); }

#define INTS_SHORT "fuzzy kernel: integer table too short"
#define REALS_SHORT "fuzzy kernel: real table too short"

static int parse(fz_system *k, char *err, size_t size) {
    IntReader ir = {k->ints, k->n_ints, 0};
    RealReader rr = {k->reals, k->n_reals, 0};
    const int64_t *head, *sizes;
    if (take_ints(&ir, 3, &head) < 0) return fail(err, size, INTS_SHORT);
    if (!positive(head[0]) || !positive(head[1]) || !positive(head[2])
        || head[0] > FZ_MAX_VARIABLES || head[1] > FZ_MAX_VARIABLES) {
        if (err && size)
            snprintf(err, size, "fuzzy kernel: bad table header (at most %d inputs and %d "
                     "outputs)", FZ_MAX_VARIABLES, FZ_MAX_VARIABLES);
        return FZ_BAD_TABLES;
    }
    k->n_in = (ptrdiff_t)head[0]; k->n_out = (ptrdiff_t)head[1];
    k->n_rules = (ptrdiff_t)head[2];
    k->inputs = calloc((size_t)k->n_in, sizeof(fz_input));
    k->outputs = calloc((size_t)k->n_out, sizeof(fz_output));
    if (!k->inputs || !k->outputs) return FZ_NO_MEMORY;
    if (take_ints(&ir, 2 * k->n_in, &sizes) < 0) return fail(err, size, INTS_SHORT);
    for (ptrdiff_t i = 0; i < k->n_in; i++) {
        fz_input *v = &k->inputs[i];
        if (!positive(sizes[2 * i]) || !positive(sizes[2 * i + 1]))
            return fail(err, size, "fuzzy kernel: bad input sizes");
        v->points = (ptrdiff_t)sizes[2 * i]; v->terms = (ptrdiff_t)sizes[2 * i + 1];
        if (v->terms > k->max_in_terms) k->max_in_terms = v->terms;
    }
    if (take_ints(&ir, 2 * k->n_out, &sizes) < 0) return fail(err, size, INTS_SHORT);
    for (ptrdiff_t o = 0; o < k->n_out; o++) {
        fz_output *v = &k->outputs[o];
        if (sizes[2 * o] < 2 || !positive(sizes[2 * o]) || !positive(sizes[2 * o + 1]))
            return fail(err, size, "fuzzy kernel: bad output sizes");
        v->points = (ptrdiff_t)sizes[2 * o]; v->terms = (ptrdiff_t)sizes[2 * o + 1];
        if (v->terms > k->max_out_terms) k->max_out_terms = v->terms;
        if (v->points > k->max_points) k->max_points = v->points;
    }
    if (take_ints(&ir, k->n_rules * k->n_in, &k->antecedent) < 0)
        return fail(err, size, INTS_SHORT);
    if (take_ints(&ir, k->n_rules * k->n_out, &k->consequent) < 0)
        return fail(err, size, INTS_SHORT);
    for (ptrdiff_t r = 0; r < k->n_rules; r++) {
        for (ptrdiff_t i = 0; i < k->n_in; i++) {
            int64_t t = k->antecedent[r * k->n_in + i];
            if (t < -1 || t >= k->inputs[i].terms)
                return fail(err, size, "fuzzy kernel: bad antecedent");
        }
        for (ptrdiff_t o = 0; o < k->n_out; o++) {
            int64_t t = k->consequent[r * k->n_out + o];
            if (t < -1 || t >= k->outputs[o].terms)
                return fail(err, size, "fuzzy kernel: bad consequent");
        }
    }
    for (ptrdiff_t o = 0; o < k->n_out; o++) {
        fz_output *v = &k->outputs[o];
        if (take_ints(&ir, 3 * v->terms, &v->edges) < 0) return fail(err, size, INTS_SHORT);
        for (ptrdiff_t t = 0; t < v->terms; t++) {
            const int64_t *e = v->edges + 3 * t;
            if (e[0] == -1) continue;
            if (!(0 <= e[0] && e[0] <= e[1] && e[1] <= e[2] && e[2] < v->points))
                return fail(err, size, "fuzzy kernel: bad term edges");
        }
    }
    if (ir.at != ir.n) return fail(err, size, "fuzzy kernel: integer table too long");
    for (ptrdiff_t i = 0; i < k->n_in; i++) {
        fz_input *v = &k->inputs[i];
        if (take_reals(&rr, v->points, &v->grid) < 0
            || take_reals(&rr, v->points * v->terms, &v->slope) < 0
            || take_reals(&rr, v->points * v->terms, &v->value) < 0)
            return fail(err, size, REALS_SHORT);
    }
    if (take_reals(&rr, k->n_rules, &k->weights) < 0) return fail(err, size, REALS_SHORT);
    for (ptrdiff_t o = 0; o < k->n_out; o++) {
        fz_output *v = &k->outputs[o];
        if (take_reals(&rr, v->points, &v->grid) < 0
            || take_reals(&rr, v->points * v->terms, &v->mf) < 0
            || take_reals(&rr, v->points * v->terms, &v->slope) < 0)
            return fail(err, size, REALS_SHORT);
    }
    for (ptrdiff_t o = 0; o < k->n_out; o++) {
        const double *m;
        if (take_reals(&rr, 1, &m) < 0) return fail(err, size, REALS_SHORT);
        k->outputs[o].midpoint = *m;
    }
    if (rr.at != rr.n) return fail(err, size, "fuzzy kernel: real table too long");
    return FZ_OK;
}

int fz_system_init(fz_system *s, const int64_t *ints, ptrdiff_t n_ints, const double *reals,
                   ptrdiff_t n_reals, char *err, size_t err_size) {
    memset(s, 0, sizeof *s);
    if (n_ints < 0 || n_reals < 0) return fail(err, err_size, "fuzzy kernel: bad table sizes");
    s->ints = malloc(n_ints ? (size_t)n_ints * sizeof(int64_t) : 1);
    s->reals = malloc(n_reals ? (size_t)n_reals * sizeof(double) : 1);
    if (!s->ints || !s->reals) { fz_system_free(s); return FZ_NO_MEMORY; }
    if (n_ints) memcpy(s->ints, ints, (size_t)n_ints * sizeof(int64_t));
    if (n_reals) memcpy(s->reals, reals, (size_t)n_reals * sizeof(double));
    s->n_ints = n_ints;
    s->n_reals = n_reals;
    int rc = parse(s, err, err_size);
    if (rc != FZ_OK) fz_system_free(s);
    return rc;
}

void fz_system_free(fz_system *s) {
    free(s->ints);
    free(s->reals);
    free(s->inputs);
    free(s->outputs);
    memset(s, 0, sizeof *s);
}

/* scratch: mu, cut, agg, cross_u, cross_f (doubles), then cross_cell */
typedef struct {
    double *mu, *cut, *agg, *cross_u, *cross_f;
    ptrdiff_t *cross_cell;
} Scratch;

static size_t scratch_doubles(const fz_system *k) {
    size_t n_mu = (size_t)(k->n_in * k->max_in_terms), n_cross = 2 * (size_t)k->max_out_terms;
    size_t n_cut = (size_t)(k->n_out * k->max_out_terms);
    return n_mu + n_cut + (size_t)k->max_points + 2 * n_cross;
}

size_t fz_work_size(const fz_system *s) {
    return scratch_doubles(s) * sizeof(double) + 2 * (size_t)s->max_out_terms
           * sizeof(ptrdiff_t) + sizeof(double);
}

static Scratch scratch_of(const fz_system *k, void *work) {
    Scratch w;
    size_t n_mu = (size_t)(k->n_in * k->max_in_terms), n_cross = 2 * (size_t)k->max_out_terms;
    size_t n_cut = (size_t)(k->n_out * k->max_out_terms);
    w.mu = work;
    w.cut = w.mu + n_mu;
    w.agg = w.cut + n_cut;
    w.cross_u = w.agg + k->max_points;
    w.cross_f = w.cross_u + n_cross;
    w.cross_cell = (ptrdiff_t *)(void *)(w.mu + scratch_doubles(k));
    return w;
}

/* --- evaluation ------------------------------------------------------------------------ */

/* largest j with grid[j] <= v (v >= grid[0]), as bisect.bisect_right(grid, v) - 1 */
static ptrdiff_t cell_of(const double *grid, ptrdiff_t n, double v) {
    ptrdiff_t lo = 0, hi = n;               /* grid[lo] <= v < grid[hi] (hi = n: beyond) */
    while (hi - lo > 1) {
        ptrdiff_t mid = (lo + hi) / 2;
        if (grid[mid] <= v) lo = mid; else hi = mid;
    }
    return lo;
}

/* The aggregate at u in cell j: every cut term by numpy.interp on the cell, or the next
 * sample when u has reached it */
static double aggregate_at(const fz_output *v, const double *cut, ptrdiff_t j, double u) {
    double du = u - v->grid[j], width = v->grid[j + 1] - v->grid[j], f = 0.0;
    for (ptrdiff_t t = 0; t < v->terms; t++) {
        if (!(cut[t] > 0)) continue;
        ptrdiff_t at = t * v->points + j;
        double m = du < width ? v->slope[at] * du + v->mf[at] : v->mf[at + 1];
        double c = m < cut[t] ? m : cut[t];
        if (c > f) f = c;
    }
    return f;
}

static void segment(double x1, double y1, double x2, double y2, double *area2, double *moment6) {
    double h = x2 - x1;
    *area2 += h * (y1 + y2);
    *moment6 += h * (y1 * (2 * x1 + x2) + y2 * (x1 + 2 * x2));
}

static double centroid(Scratch *k, const fz_output *v, const double *cut) {
    ptrdiff_t n = v->points, n_cross = 0;
    double *agg = k->agg;
    /* the aggregate is zero outside the supports of the cut terms, and segments that are
     * zero at both ends add exactly nothing: only [lo, hi] is computed */
    int any = 0;
    ptrdiff_t lo = n, hi = -1;
    for (ptrdiff_t t = 0; t < v->terms; t++) {
        if (!(cut[t] > 0)) continue;
        any = 1;
        const int64_t *e = v->edges + 3 * t;
        if (e[0] < 0) continue;
        if (e[0] - 1 < lo) lo = (ptrdiff_t)e[0] - 1;
        if (e[2] + 1 > hi) hi = (ptrdiff_t)e[2] + 1;
    }
    if (!any) return v->midpoint;
    if (hi < 0) return v->midpoint;         /* no cut term is positive anywhere: no area */
    if (lo < 0) lo = 0;
    if (hi > n - 1) hi = n - 1;
    for (ptrdiff_t p = lo; p <= hi; p++) agg[p] = 0.0;
    for (ptrdiff_t t = 0; t < v->terms; t++) {
        double c = cut[t];
        if (!(c > 0)) continue;
        const double *m = v->mf + t * n;
        const int64_t *e = v->edges + 3 * t;
        if (e[0] < 0) continue;             /* never positive: adds nothing */
        ptrdiff_t first = (ptrdiff_t)e[0], peak = (ptrdiff_t)e[1], last = (ptrdiff_t)e[2];
        ptrdiff_t cells[2];
        for (ptrdiff_t p = first; p <= last; p++) {
            double y = m[p] < c ? m[p] : c;
            if (y > agg[p]) agg[p] = y;
        }
        /* rising edge: the last sample below the cut (the zero before first counts) */
        ptrdiff_t r = first;
        while (r <= peak && m[r] < c) r++;
        cells[0] = (r - 1 >= 0 && r - 1 <= peak - 1) ? r - 1 : -1;
        /* falling edge: the last sample above the cut */
        r = peak;
        while (r <= last && m[r] > c) r++;
        cells[1] = (r - 1 >= peak && r - 1 <= n - 2) ? r - 1 : -1;
        for (int s = 0; s < 2; s++) {
            ptrdiff_t j = cells[s];
            if (j < 0) continue;
            double rise = m[j + 1] - m[j];
            if (rise == 0) rise = 1.0;      /* no cut lands between equal samples */
            double u = v->grid[j] + (c - m[j]) * (v->grid[j + 1] - v->grid[j]) / rise;
            k->cross_cell[n_cross] = j;
            k->cross_u[n_cross] = u;
            n_cross++;
        }
    }
    /* order the crossings by cell, then position (insertion sort: a handful) */
    for (ptrdiff_t a = 1; a < n_cross; a++) {
        ptrdiff_t cell = k->cross_cell[a], b = a;
        double u = k->cross_u[a];
        while (b > 0 && (k->cross_cell[b - 1] > cell
                         || (k->cross_cell[b - 1] == cell && k->cross_u[b - 1] > u))) {
            k->cross_cell[b] = k->cross_cell[b - 1];
            k->cross_u[b] = k->cross_u[b - 1];
            b--;
        }
        k->cross_cell[b] = cell;
        k->cross_u[b] = u;
    }
    for (ptrdiff_t a = 0; a < n_cross; a++)
        k->cross_f[a] = aggregate_at(v, cut, k->cross_cell[a], k->cross_u[a]);
    /* trapezoids over the upsampled universe, kept as 2 x area and 6 x moment */
    double area2 = 0.0, moment6 = 0.0, x = v->grid[lo], y = agg[lo];
    ptrdiff_t a = 0;
    for (ptrdiff_t p = lo; p < hi; p++) {
        for (; a < n_cross && k->cross_cell[a] == p; a++) {
            segment(x, y, k->cross_u[a], k->cross_f[a], &area2, &moment6);
            x = k->cross_u[a];
            y = k->cross_f[a];
        }
        segment(x, y, v->grid[p + 1], agg[p + 1], &area2, &moment6);
        x = v->grid[p + 1];
        y = agg[p + 1];
    }
    if (!(area2 > 0)) return v->midpoint;
    /* skfuzzy divides the moment by max(area, machine epsilon) */
    return moment6 / (3.0 * (area2 > 2 * DBL_EPSILON ? area2 : 2 * DBL_EPSILON));
}

void fz_evaluate(const fz_system *k, const double *x, double *y, void *work) {
    Scratch w = scratch_of(k, work);
    double *mu = w.mu;
    for (ptrdiff_t i = 0; i < k->n_in; i++) {
        const fz_input *var = &k->inputs[i];
        double lo = var->grid[0], hi = var->grid[var->points - 1];
        double v = x[i] < lo ? lo : x[i] > hi ? hi : x[i];  /* skfuzzy's clip_to_bounds */
        ptrdiff_t j = cell_of(var->grid, var->points, v);
        double off = v - var->grid[j];
        for (ptrdiff_t t = 0; t < var->terms; t++)
            mu[i * k->max_in_terms + t] = var->slope[j * var->terms + t] * off
                                          + var->value[j * var->terms + t];
    }
    /* every rule fires once; each term's cut is the max over its rules */
    ptrdiff_t width = k->max_out_terms;
    double *cut = w.cut;
    for (ptrdiff_t c = 0; c < k->n_out * width; c++) cut[c] = 0.0;
    for (ptrdiff_t r = 0; r < k->n_rules; r++) {
        double firing = INFINITY;           /* a rule of don't cares only never lowers it */
        for (ptrdiff_t i = 0; i < k->n_in; i++) {
            int64_t a = k->antecedent[r * k->n_in + i];
            if (a >= 0 && mu[i * k->max_in_terms + a] < firing)
                firing = mu[i * k->max_in_terms + a];
        }
        firing *= k->weights[r];
        for (ptrdiff_t o = 0; o < k->n_out; o++) {
            int64_t term = k->consequent[r * k->n_out + o];
            if (term >= 0 && firing > cut[o * width + term]) cut[o * width + term] = firing;
        }
    }
    for (ptrdiff_t o = 0; o < k->n_out; o++)
        y[o] = centroid(&w, &k->outputs[o], cut + o * width);
}
