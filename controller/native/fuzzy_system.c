/* Readers of fuzzy systems in plain C99: see fuzzy_system.h.
 *
 * A file is read into a small model (variables, terms, rules, with the line each came
 * from), validated with the rules and the messages of controller/fuzzy/system.py `validate` (and
 * fis.py's for .fis), then sampled into the evaluator's tables exactly as
 * controller/fuzzy/compiled.py `_tables` does (numpy.linspace universes, skfuzzy's
 * membership functions, numpy.interp slopes, each used output term's positive support and
 * peak). The JSON reader is written here for this format: strict RFC 8259 (as Python's
 * json.loads, which this mirrors: NaN and Infinity refused, duplicate keys refused).
 *
 * Errors unwind with longjmp to the public entry point, which frees the work arena.
 */
#include "fuzzy_system.h"

#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FORMAT "afcafl-mamdani/1"
#define MAX_POINTS ((1 << 24) - 1)          /* the evaluator's limit on sizes */
#define DEFAULT_POINTS 101                  /* fis.DEFAULT_POINTS */

/* --- arena and errors ------------------------------------------------------------------ */

typedef struct Block { struct Block *next; size_t used, size; } Block;

typedef struct {
    Block *blocks;
    jmp_buf jump;
    const char *origin;
    char *err;
    size_t err_size;
    int code;
    const char *prefix;                     /* put before the message (a .fis section) */
} Ctx;

static void arena_free(Ctx *c) {
    while (c->blocks) { Block *b = c->blocks; c->blocks = b->next; free(b); }
}

static void out_of_memory(Ctx *c) {
    if (c->err && c->err_size) snprintf(c->err, c->err_size, "%s: out of memory", c->origin);
    c->code = FZS_NO_MEMORY;
    longjmp(c->jump, 1);
}

static void *alloc(Ctx *c, size_t n) {
    n = (n + 15) & ~(size_t)15;
    Block *b = c->blocks;
    if (!b || b->size - b->used < n) {
        size_t size = n > 65536 ? n : 65536;
        b = malloc(sizeof(Block) + 16 + size);
        if (!b) out_of_memory(c);
        b->next = c->blocks; b->used = 0; b->size = size;
        c->blocks = b;
    }
    void *p = (char *)(b + 1) + 16 + b->used;
    b->used += n;
    memset(p, 0, n);
    return p;
}

/* "ORIGIN: line N: message" (line 0: no line), one line: newlines become spaces */
static void fail(Ctx *c, int line, const char *fmt, ...) {
    if (c->err && c->err_size) {
        const char *pre = c->prefix ? c->prefix : "";
        int n = line > 0 ? snprintf(c->err, c->err_size, "%s: line %d: %s", c->origin, line, pre)
                         : snprintf(c->err, c->err_size, "%s: %s", c->origin, pre);
        if (n >= 0 && (size_t)n < c->err_size) {
            va_list ap;
            va_start(ap, fmt);
            vsnprintf(c->err + n, c->err_size - (size_t)n, fmt, ap);
            va_end(ap);
        }
        for (char *p = c->err; *p; p++) if (*p == '\n' || *p == '\r') *p = ' ';
    }
    c->code = FZS_ERROR;
    longjmp(c->jump, 1);
}

/* --- text helpers: Python's repr of str and float, fuzzy._num ------------------------- */

typedef struct { char *p; size_t n, cap; } Buf;

static void buf_add(Ctx *c, Buf *b, const char *s, size_t n) {
    if (b->n + n + 1 > b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 64;
        while (cap < b->n + n + 1) cap *= 2;
        char *p = alloc(c, cap);
        if (b->n) memcpy(p, b->p, b->n);
        b->p = p; b->cap = cap;
    }
    memcpy(b->p + b->n, s, n);
    b->n += n;
    b->p[b->n] = 0;
}

static void buf_str(Ctx *c, Buf *b, const char *s) { buf_add(c, b, s, strlen(s)); }

static void buf_fmt(Ctx *c, Buf *b, const char *fmt, ...) {
    char tmp[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    buf_str(c, b, tmp);
}

static const char *done(Ctx *c, Buf *b) { if (!b->p) buf_add(c, b, "", 0); return b->p; }

/* repr(str) for messages (the string's bytes, UTF-8, as they are) */
static const char *repr_str(Ctx *c, const char *s, size_t n) {
    Buf b = {0};
    int single = memchr(s, '\'', n) == NULL || memchr(s, '"', n) != NULL;
    char q = single ? '\'' : '"';
    buf_add(c, &b, &q, 1);
    for (size_t i = 0; i < n; i++) {
        unsigned char ch = (unsigned char)s[i];
        if (ch == '\\' || ch == (unsigned char)q) { char e[2] = {'\\', (char)ch}; buf_add(c, &b, e, 2); }
        else if (ch == '\n') buf_str(c, &b, "\\n");
        else if (ch == '\r') buf_str(c, &b, "\\r");
        else if (ch == '\t') buf_str(c, &b, "\\t");
        else if (ch < 0x20 || ch == 0x7f) buf_fmt(c, &b, "\\x%02x", ch);
        else buf_add(c, &b, (const char *)&ch, 1);
    }
    buf_add(c, &b, &q, 1);
    return done(c, &b);
}

static const char *repr(Ctx *c, const char *s) { return repr_str(c, s, strlen(s)); }

/* Python's repr(float): the shortest digits that read back, fixed notation for decimal
 * exponents -4 to 15, else d.ddde+XX */
void fzs_repr_float(double v, char *out, size_t size) {
    if (isnan(v)) { snprintf(out, size, "nan"); return; }
    if (isinf(v)) { snprintf(out, size, v > 0 ? "inf" : "-inf"); return; }
    char e[40];
    int p = 0;
    for (; p < 17; p++) {
        snprintf(e, sizeof e, "%.*e", p, v);
        if (strtod(e, NULL) == v) break;
    }
    int exp = atoi(strchr(e, 'e') + 1);
    if (exp >= -4 && exp < 16) {
        int decimals = p - exp > 0 ? p - exp : 0;
        snprintf(out, size, "%.*f", decimals, v);
        if (!strchr(out, '.')) {
            size_t n = strlen(out);
            if (n + 2 < size) memcpy(out + n, ".0", 3);
        }
    } else {
        snprintf(out, size, "%s", e);       /* C writes at least two exponent digits too */
    }
}

static void float_text(double v, char *out, size_t size) { fzs_repr_float(v, out, size); }

static const char *repr_float(Ctx *c, double v) {
    char t[40];
    float_text(v, t, sizeof t);
    Buf b = {0};
    buf_str(c, &b, t);
    return done(c, &b);
}

/* fuzzy._num: integral values without '.0' */
static const char *num(Ctx *c, double v) {
    if (isfinite(v) && v == floor(v) && fabs(v) < 1e15) {
        Buf b = {0};
        buf_fmt(c, &b, "%.0f", v == 0 ? 0.0 : v);
        return done(c, &b);
    }
    return repr_float(c, v);
}

/* fuzzy._nums: [a, b, c] */
static const char *nums(Ctx *c, const double *v, int n) {
    Buf b = {0};
    buf_str(c, &b, "[");
    for (int i = 0; i < n; i++) { if (i) buf_str(c, &b, ", "); buf_str(c, &b, num(c, v[i])); }
    buf_str(c, &b, "]");
    return done(c, &b);
}

static int is_identifier(const char *s, size_t n) {
    if (n == 0 || strlen(s) != n) return 0;
    if (!(s[0] == '_' || (s[0] >= 'A' && s[0] <= 'Z') || (s[0] >= 'a' && s[0] <= 'z')))
        return 0;
    for (size_t i = 1; i < n; i++) {
        char ch = s[i];
        if (!(ch == '_' || (ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z')
              || (ch >= '0' && ch <= '9'))) return 0;
    }
    return 1;
}

/* --- the model ------------------------------------------------------------------------- */

enum { TRIMF, TRAPMF, GAUSSMF, UNKNOWN_MF };
static const char *MF_NAMES[] = {"trimf", "trapmf", "gaussmf"};
static const int MF_COUNT[] = {3, 4, 2};
static const char *MF_PARAMS[] = {"a b c", "a b c d", "sigma c"};
static const char *MF_ORDER[] = {"a <= b <= c", "a <= b <= c <= d", ""};

typedef struct {
    const char *name; size_t name_len;
    const char *kind;                       /* as written */
    int k;                                  /* TRIMF .. UNKNOWN_MF */
    double *p; int np;
    int line;
} Term;

typedef struct {
    const char *name; size_t name_len;
    double lo, hi;
    long long points;
    Term *terms; int n_terms;
    int line;                               /* where the variable starts */
    int name_line, range_line, points_line;
    const char *title;                      /* .fis: its section, "[Input1]" */
} Var;

typedef struct {
    const char **ante, **cons;              /* term names, NULL: none */
    int *ante_line, *cons_line;
    int *ante_i, *cons_i;                   /* resolved term indices, -1: none */
    double weight;
    int line, weight_line;
} Rule;

typedef struct {
    const char *name; size_t name_len;
    int name_line;
    const char *methods[4]; int method_line[4];
    Var *in; int n_in; int in_line;
    Var *out; int n_out; int out_line;
    Rule *rules; int n_rules; int rules_line;
} Model;

static const char *METHOD_FIELDS[4] = {"and_method", "implication", "aggregation",
                                       "defuzzification"};
static const char *METHOD_VALUES[4] = {"min", "min", "max", "centroid"};

/* numpy.linspace(lo, hi, n) */
static void linspace(double lo, double hi, long long n, double *y) {
    double div = (double)(n - 1), delta = hi - lo, step = delta / div;
    for (long long i = 0; i < n; i++)
        y[i] = step == 0 ? ((double)i / div) * delta + lo : (double)i * step + lo;
    y[n - 1] = hi;
}

/* fuzzy._trimf on one point (skfuzzy.membership.trimf's operations) */
static double trimf(double x, double a, double b, double c) {
    double y = 0.0;
    if (a != b && a < x && x < b) y = (x - a) / (b - a);
    if (b != c && b < x && x < c) y = (c - x) / (c - b);
    if (x == b) y = 1;
    return y;
}

/* MembershipFunction.sample on one point */
static double sample(const Term *t, double x) {
    const double *p = t->p;
    if (t->k == TRIMF) return trimf(x, p[0], p[1], p[2]);
    if (t->k == TRAPMF) {
        double y = 1.0;
        if (x <= p[1]) y = trimf(x, p[0], p[1], p[1]);
        if (x >= p[2]) y = trimf(x, p[2], p[2], p[3]);
        if (x < p[0] || x > p[3]) y = 0.0;
        return y;
    }
    /* gaussmf: np.exp(-((x - mean) ** 2.0) / (2 * sigma ** 2.0)) */
    double sigma = p[0], mean = p[1], d = x - mean;
    return exp(-(d * d) / (2 * pow(sigma, 2.0)));
}

/* fuzzy.validate_variable */
static void validate_variable(Ctx *c, const Var *v, const char *role) {
    Buf pb = {0};
    if (v->title) buf_fmt(c, &pb, "%s: ", v->title);
    c->prefix = v->title ? done(c, &pb) : NULL;
    if (!is_identifier(v->name, v->name_len))
        fail(c, v->name_line, "%s name %s must be an identifier (letters, digits, underscore; "
             "not starting with a digit)", role, repr_str(c, v->name, v->name_len));
    Buf wb = {0};
    buf_fmt(c, &wb, "%s %s", role, repr(c, v->name));
    const char *where = done(c, &wb);
    if (!isfinite(v->lo)) fail(c, v->range_line, "%s: lo must be finite, got %s", where,
                               repr_float(c, v->lo));
    if (!isfinite(v->hi)) fail(c, v->range_line, "%s: hi must be finite, got %s", where,
                               repr_float(c, v->hi));
    if (!(v->lo < v->hi))
        fail(c, v->range_line, "%s: range [%s, %s] is empty: lo must be less than hi", where,
             num(c, v->lo), num(c, v->hi));
    if (v->points < 2 || v->points > MAX_POINTS)
        fail(c, v->points_line, "%s: points must be an integer >= 2%s, got %lld", where,
             v->points > MAX_POINTS ? " (at most 16777215)" : "", v->points);
    double *u = alloc(c, (size_t)v->points * sizeof(double));
    linspace(v->lo, v->hi, v->points, u);
    for (long long i = 0; i + 1 < v->points; i++)
        if (!(u[i + 1] - u[i] > 0))
            fail(c, v->points_line, "%s: %lld points on [%s, %s] repeat values; use fewer points or "
                 "a wider range", where, v->points, num(c, v->lo), num(c, v->hi));
    if (v->n_terms == 0) fail(c, v->line, "%s has no terms", where);
    for (int i = 0; i < v->n_terms; i++) {
        const Term *t = &v->terms[i];
        if (!is_identifier(t->name, t->name_len))
            fail(c, t->line, "%s: term name %s must be an identifier (letters, digits, "
                 "underscore; not starting with a digit)", where,
                 repr_str(c, t->name, t->name_len));
        for (int j = 0; j < i; j++)
            if (strcmp(v->terms[j].name, t->name) == 0)
                fail(c, t->line, "%s: duplicate term name %s", where, repr(c, t->name));
        const char *tn = repr(c, t->name);
        if (t->k == UNKNOWN_MF)
            fail(c, t->line, "%s term %s: unknown membership function kind %s (supported: "
                 "trimf, trapmf, gaussmf)", where, tn, repr(c, t->kind));
        if (t->np != MF_COUNT[t->k]) {
            Buf pb = {0};
            buf_str(c, &pb, "(");
            for (int j = 0; j < t->np; j++) {
                if (j) buf_str(c, &pb, ", ");
                buf_str(c, &pb, repr_float(c, t->p[j]));
            }
            buf_str(c, &pb, t->np == 1 ? ",)" : ")");
            fail(c, t->line, "%s term %s: %s needs %d parameters [%s], got %d: %s", where, tn,
                 MF_NAMES[t->k], MF_COUNT[t->k], MF_PARAMS[t->k], t->np, done(c, &pb));
        }
        static const char *labels[3][4] = {{"a", "b", "c"}, {"a", "b", "c", "d"},
                                           {"sigma", "c"}};
        for (int j = 0; j < t->np; j++)
            if (!isfinite(t->p[j]))
                fail(c, t->line, "%s term %s: parameter %s must be finite, got %s", where, tn,
                     labels[t->k][j], repr_float(c, t->p[j]));
        if (t->k == GAUSSMF) {
            if (!(t->p[0] > 0))
                fail(c, t->line, "%s term %s: gaussmf sigma must be > 0, got %s", where, tn,
                     num(c, t->p[0]));
        } else {
            for (int j = 0; j + 1 < t->np; j++)
                if (t->p[j] > t->p[j + 1])
                    fail(c, t->line, "%s term %s: %s parameters must satisfy %s, got %s",
                         where, tn, MF_NAMES[t->k], MF_ORDER[t->k], nums(c, t->p, t->np));
        }
        int any = 0;
        for (long long j = 0; j < v->points && !any; j++) any = sample(t, u[j]) > 0;
        if (!any)
            fail(c, t->line, "%s term %s: %s %s is zero at every point of the universe "
                 "[%s, %s] (%lld points)", where, tn, MF_NAMES[t->k], nums(c, t->p, t->np),
                 num(c, v->lo), num(c, v->hi), v->points);
    }
    c->prefix = NULL;
}

static const char *term_list(Ctx *c, const Var *v) {
    Buf b = {0};
    for (int i = 0; i < v->n_terms; i++) {
        if (i) buf_str(c, &b, ", ");
        buf_str(c, &b, v->terms[i].name);
    }
    return done(c, &b);
}

/* fuzzy.validate (the rule counts are right by construction here) */
static void validate(Ctx *c, Model *m) {
    if (memchr(m->name, '\'', m->name_len) || memchr(m->name, '\n', m->name_len)
        || strlen(m->name) != m->name_len || strspn(m->name, " \t\n\r\v\f") == m->name_len)
        fail(c, m->name_line, "system name must be a non-empty one-line string without quotes, "
             "got %s", repr_str(c, m->name, m->name_len));
    for (int i = 0; i < 4; i++)
        if (strcmp(m->methods[i], METHOD_VALUES[i]) != 0)
            fail(c, m->method_line[i], "%s %s is not supported: only Mamdani with and_method "
                 "'min', implication 'min', aggregation 'max', defuzzification 'centroid'",
                 METHOD_FIELDS[i], repr(c, m->methods[i]));
    if (m->n_in == 0) fail(c, m->in_line, "the system has no inputs");
    for (int i = 0; i < m->n_in; i++) validate_variable(c, &m->in[i], "input");
    if (m->n_out == 0) fail(c, m->out_line, "the system has no outputs");
    for (int i = 0; i < m->n_out; i++) validate_variable(c, &m->out[i], "output");
    for (int i = 0; i < m->n_in + m->n_out; i++) {
        const Var *v = i < m->n_in ? &m->in[i] : &m->out[i - m->n_in];
        for (int j = 0; j < i; j++) {
            const Var *w = j < m->n_in ? &m->in[j] : &m->out[j - m->n_in];
            if (strcmp(v->name, w->name) == 0)
                fail(c, v->name_line, "duplicate variable name %s (names must be unique "
                     "across inputs and outputs)", repr(c, v->name));
        }
    }
    if (m->n_in > FZ_MAX_VARIABLES || m->n_out > FZ_MAX_VARIABLES)
        fail(c, m->n_in > FZ_MAX_VARIABLES ? m->in_line : m->out_line,
             "at most %d inputs and %d outputs", FZ_MAX_VARIABLES, FZ_MAX_VARIABLES);
    if (m->n_rules == 0) fail(c, m->rules_line, "the system has no rules");
    for (int r = 0; r < m->n_rules; r++) {
        Rule *rule = &m->rules[r];
        int any_in = 0, any_out = 0;
        for (int side = 0; side < 2; side++) {
            const Var *vars = side ? m->out : m->in;
            int n = side ? m->n_out : m->n_in;
            const char **names = side ? rule->cons : rule->ante;
            int *lines = side ? rule->cons_line : rule->ante_line;
            int *index = side ? rule->cons_i : rule->ante_i;
            for (int i = 0; i < n; i++) {
                index[i] = -1;
                if (!names[i]) continue;
                for (int t = 0; t < vars[i].n_terms; t++)
                    if (strcmp(vars[i].terms[t].name, names[i]) == 0) index[i] = t;
                if (index[i] < 0)
                    fail(c, lines[i], "rule %d: %s %s has no term %s (terms: %s)", r + 1,
                         side ? "output" : "input", repr(c, vars[i].name), repr(c, names[i]),
                         term_list(c, &vars[i]));
                if (side) any_out = 1; else any_in = 1;
            }
        }
        if (!any_in)
            fail(c, rule->line, "rule %d: every input is don't care; a rule needs at least one "
                 "input term", r + 1);
        if (!any_out)
            fail(c, rule->line, "rule %d names no output term; a rule needs at least one",
                 r + 1);
        if (!isfinite(rule->weight))
            fail(c, rule->weight_line, "rule %d: weight must be finite, got %s", r + 1,
                 repr_float(c, rule->weight));
        if (!(0 <= rule->weight && rule->weight <= 1))
            fail(c, rule->weight_line, "rule %d: weight must be in [0, 1], got %s", r + 1,
                 num(c, rule->weight));
    }
    for (int o = 0; o < m->n_out; o++) {
        int used = 0;
        for (int r = 0; r < m->n_rules && !used; r++) used = m->rules[r].cons_i[o] >= 0;
        if (!used) fail(c, m->out[o].line, "output %s is not used by any rule",
                        repr(c, m->out[o].name));
    }
}

/* --- the evaluator's tables, as compiled._tables ---------------------------------- */

typedef struct { int64_t *p; size_t n, cap; } Ints;
typedef struct { double *p; size_t n, cap; } Reals;

static void int_add(Ctx *c, Ints *a, int64_t v) {
    if (a->n == a->cap) {
        size_t cap = a->cap ? 2 * a->cap : 256;
        int64_t *p = alloc(c, cap * sizeof *p);
        if (a->n) memcpy(p, a->p, a->n * sizeof *p);
        a->p = p; a->cap = cap;
    }
    a->p[a->n++] = v;
}

static double *real_take(Ctx *c, Reals *a, size_t count) {
    if (a->n + count > a->cap) {
        size_t cap = a->cap ? 2 * a->cap : 4096;
        while (cap < a->n + count) cap *= 2;
        double *p = alloc(c, cap * sizeof *p);
        if (a->n) memcpy(p, a->p, a->n * sizeof *p);
        a->p = p; a->cap = cap;
    }
    double *out = a->p + a->n;
    a->n += count;
    return out;
}

/* mf[term][point] of a variable on its universe */
static double *sampled(Ctx *c, const Var *v, double *grid) {
    size_t n = (size_t)v->points;
    double *mf = alloc(c, (size_t)v->n_terms * n * sizeof(double));
    for (int t = 0; t < v->n_terms; t++)
        for (size_t j = 0; j < n; j++) mf[t * n + j] = sample(&v->terms[t], grid[j]);
    return mf;
}

/* compiled._slopes: numpy.interp's slope of each cell (0 after the last point) */
static double slope_at(const double *grid, const double *m, size_t n, size_t j) {
    return j + 1 < n ? (m[j + 1] - m[j]) / (grid[j + 1] - grid[j]) : 0.0;
}

static void build(Ctx *c, const Model *m, fzs_estimator *e) {
    Ints ints = {0};
    Reals reals = {0};
    int_add(c, &ints, m->n_in); int_add(c, &ints, m->n_out); int_add(c, &ints, m->n_rules);
    for (int i = 0; i < m->n_in; i++) {
        int_add(c, &ints, m->in[i].points); int_add(c, &ints, m->in[i].n_terms);
    }
    for (int o = 0; o < m->n_out; o++) {
        int_add(c, &ints, m->out[o].points); int_add(c, &ints, m->out[o].n_terms);
    }
    for (int r = 0; r < m->n_rules; r++)
        for (int i = 0; i < m->n_in; i++) int_add(c, &ints, m->rules[r].ante_i[i]);
    for (int r = 0; r < m->n_rules; r++)
        for (int o = 0; o < m->n_out; o++) int_add(c, &ints, m->rules[r].cons_i[o]);
    for (int i = 0; i < m->n_in; i++) {
        const Var *v = &m->in[i];
        size_t n = (size_t)v->points, nt = (size_t)v->n_terms;
        double *grid = real_take(c, &reals, n);
        linspace(v->lo, v->hi, v->points, grid);
        double *mf = sampled(c, v, grid);
        double *slope = real_take(c, &reals, n * nt);
        for (size_t j = 0; j < n; j++)
            for (size_t t = 0; t < nt; t++) slope[j * nt + t] = slope_at(grid, mf + t * n, n, j);
        double *value = real_take(c, &reals, n * nt);
        for (size_t j = 0; j < n; j++)
            for (size_t t = 0; t < nt; t++) value[j * nt + t] = mf[t * n + j];
    }
    double *w = real_take(c, &reals, (size_t)m->n_rules);
    for (int r = 0; r < m->n_rules; r++) w[r] = m->rules[r].weight;
    for (int o = 0; o < m->n_out; o++) {
        const Var *v = &m->out[o];
        size_t n = (size_t)v->points, nt = (size_t)v->n_terms;
        double *grid = real_take(c, &reals, n);
        linspace(v->lo, v->hi, v->points, grid);
        double *mf = real_take(c, &reals, n * nt);
        for (size_t t = 0; t < nt; t++)
            for (size_t j = 0; j < n; j++) mf[t * n + j] = sample(&v->terms[t], grid[j]);
        double *slope = real_take(c, &reals, n * nt);
        for (size_t t = 0; t < nt; t++)
            for (size_t j = 0; j < n; j++) slope[t * n + j] = slope_at(grid, mf + t * n, n, j);
        for (size_t t = 0; t < nt; t++) {
            const double *y = mf + t * n;
            int used = 0;
            for (int r = 0; r < m->n_rules && !used; r++)
                used = m->rules[r].cons_i[o] == (int)t;
            long long first = -1, last = -1;
            for (size_t j = 0; j < n; j++)
                if (y[j] > 0) { if (first < 0) first = (long long)j; last = (long long)j; }
            if (!used || first < 0) {
                int_add(c, &ints, -1); int_add(c, &ints, -1); int_add(c, &ints, -1);
                continue;
            }
            /* compiled.unimodal_peak */
            size_t peak = 0;
            for (size_t j = 1; j < n; j++) if (y[j] > y[peak]) peak = j;
            for (size_t j = 0; j < n - 1; j++)
                if (j < peak ? y[j + 1] - y[j] < 0 : y[j + 1] - y[j] > 0)
                    fail(c, v->terms[t].line, "output %s term %s: sampled membership function "
                         "is not unimodal", repr(c, v->name), repr(c, v->terms[t].name));
            int_add(c, &ints, first); int_add(c, &ints, (int64_t)peak); int_add(c, &ints, last);
        }
    }
    double *mid = real_take(c, &reals, (size_t)m->n_out);
    for (int o = 0; o < m->n_out; o++) mid[o] = 0.5 * (m->out[o].lo + m->out[o].hi);
    char err[200];
    int rc = fz_system_init(&e->system, ints.p, (ptrdiff_t)ints.n, reals.p, (ptrdiff_t)reals.n,
                            err, sizeof err);
    if (rc == FZ_NO_MEMORY) out_of_memory(c);
    if (rc != FZ_OK) fail(c, 0, "%s", err);
}

/* estimators.FuzzyInertia's check of the names */
static const char *DIAGONAL_OUTPUTS[3] = {"IN1", "IN2", "IN3"};
static const char *FULL_OUTPUTS[6] = {"IN11", "IN12", "IN13", "IN22", "IN23", "IN33"};

static const char *names_tuple(Ctx *c, const Var *v, int n) {
    Buf b = {0};
    buf_str(c, &b, "(");
    for (int i = 0; i < n; i++) { if (i) buf_str(c, &b, ", "); buf_str(c, &b, repr(c, v[i].name)); }
    buf_str(c, &b, n == 1 ? ",)" : ")");
    return done(c, &b);
}

static void check_estimator(Ctx *c, const Model *m, fzs_estimator *e) {
    e->structure = FZS_NOT_IN;
    int line = 0;
    const char *why = NULL;
    Buf b = {0};
    int inputs_ok = m->n_in == 3 && strcmp(m->in[0].name, "q1") == 0
                    && strcmp(m->in[1].name, "q2") == 0 && strcmp(m->in[2].name, "q3") == 0;
    if (!inputs_ok) {
        line = m->in_line;
        buf_fmt(c, &b, "%s: inputs must be ('q1', 'q2', 'q3'), got %s", e->name,
                names_tuple(c, m->in, m->n_in));
        why = done(c, &b);
    } else {
        for (int s = 0; s < 2 && e->structure == FZS_NOT_IN; s++) {
            int n = s ? 6 : 3;
            const char **wanted = s ? FULL_OUTPUTS : DIAGONAL_OUTPUTS;
            if (m->n_out != n) continue;
            int ok = 1;
            for (int k = 0; k < n && ok; k++) {
                e->order[k] = -1;
                for (int o = 0; o < n; o++)
                    if (strcmp(m->out[o].name, wanted[k]) == 0) e->order[k] = o;
                ok = e->order[k] >= 0;
            }
            if (ok) e->structure = n;
        }
        if (e->structure == FZS_NOT_IN) {
            line = m->out_line;
            buf_fmt(c, &b, "%s: outputs must be ('IN1', 'IN2', 'IN3') (diagonal IN) or ('IN11', "
                    "'IN12', 'IN13', 'IN22', 'IN23', 'IN33') (full IN), got %s", e->name,
                    names_tuple(c, m->out, m->n_out));
            why = done(c, &b);
        }
    }
    if (why) {
        if (line > 0) snprintf(e->not_in_reason, sizeof e->not_in_reason, "%s: line %d: %s",
                               c->origin, line, why);
        else snprintf(e->not_in_reason, sizeof e->not_in_reason, "%s: %s", c->origin, why);
    }
}

/* --- JSON ------------------------------------------------------------------------------ */

enum { J_NULL, J_BOOL, J_NUMBER, J_STRING, J_ARRAY, J_OBJECT };

typedef struct JVal JVal;
struct JVal {
    int type, line;
    int is_int, boolean;
    double number;
    long long integer; int int_ok;          /* J_NUMBER written as an integer that fits */
    const char *text; size_t len;           /* J_STRING (UTF-8, NUL-terminated); number: source */
    JVal **items; const char **keys; size_t *key_lens; int *key_lines; int count;
    char *used;                             /* per key: read by the converter */
};

typedef struct {
    Ctx *c;
    const char *s; size_t n, at;
    int line; size_t line_start;
    int depth;
    const char *what;                       /* "not valid JSON" or the comment's */
} JParser;

static int jcolumn(JParser *p) { return (int)(p->at - p->line_start) + 1; }

static void jfail(JParser *p, const char *msg) {
    fail(p->c, p->line, "%s: %s (column %d)", p->what ? p->what : "not valid JSON", msg,
         jcolumn(p));
}

static void jnewline(JParser *p, size_t at) {
    p->line++;
    p->line_start = at + 1;
}

static void jspace(JParser *p) {
    while (p->at < p->n) {
        char ch = p->s[p->at];
        if (ch == '\n') jnewline(p, p->at);
        else if (ch == '\r') { if (!(p->at + 1 < p->n && p->s[p->at + 1] == '\n')) jnewline(p, p->at); }
        else if (ch != ' ' && ch != '\t') break;
        p->at++;
    }
}

static void utf8_put(Buf *b, Ctx *c, unsigned long cp) {
    char u[4]; size_t n;
    if (cp < 0x80) { u[0] = (char)cp; n = 1; }
    else if (cp < 0x800) { u[0] = (char)(0xC0 | (cp >> 6)); u[1] = (char)(0x80 | (cp & 0x3F)); n = 2; }
    else if (cp < 0x10000) {
        u[0] = (char)(0xE0 | (cp >> 12)); u[1] = (char)(0x80 | ((cp >> 6) & 0x3F));
        u[2] = (char)(0x80 | (cp & 0x3F)); n = 3;
    } else {
        u[0] = (char)(0xF0 | (cp >> 18)); u[1] = (char)(0x80 | ((cp >> 12) & 0x3F));
        u[2] = (char)(0x80 | ((cp >> 6) & 0x3F)); u[3] = (char)(0x80 | (cp & 0x3F)); n = 4;
    }
    buf_add(c, b, u, n);
}

static int hex4(const char *s, unsigned long *out) {
    unsigned long v = 0;
    for (int i = 0; i < 4; i++) {
        char ch = s[i];
        int d = ch >= '0' && ch <= '9' ? ch - '0' : ch >= 'a' && ch <= 'f' ? ch - 'a' + 10
              : ch >= 'A' && ch <= 'F' ? ch - 'A' + 10 : -1;
        if (d < 0) return 0;
        v = v * 16 + (unsigned long)d;
    }
    *out = v;
    return 1;
}

/* a string at p->at (the opening quote) */
static const char *jstring(JParser *p, size_t *len) {
    Buf b = {0};
    int start_col = jcolumn(p);
    p->at++;
    for (;;) {
        if (p->at >= p->n) {
            char m[80];
            snprintf(m, sizeof m, "Unterminated string starting at column %d", start_col);
            jfail(p, m);
        }
        unsigned char ch = (unsigned char)p->s[p->at];
        if (ch == '"') { p->at++; break; }
        if (ch < 0x20) jfail(p, "Invalid control character at");
        if (ch != '\\') {
            size_t run = p->at;
            while (run < p->n && p->s[run] != '"' && p->s[run] != '\\'
                   && (unsigned char)p->s[run] >= 0x20) run++;
            buf_add(p->c, &b, p->s + p->at, run - p->at);
            p->at = run;
            continue;
        }
        if (p->at + 1 >= p->n) jfail(p, "Unterminated string");
        char e = p->s[p->at + 1];
        const char *simple = strchr("\"\\/bfnrt", e);
        if (e && simple) {
            static const char out[] = "\"\\/\b\f\n\r\t";
            buf_add(p->c, &b, &out[simple - "\"\\/bfnrt"], 1);
            p->at += 2;
            continue;
        }
        if (e != 'u') jfail(p, "Invalid \\escape");
        unsigned long cp, lo;
        if (p->at + 6 > p->n || !hex4(p->s + p->at + 2, &cp)) jfail(p, "Invalid \\uXXXX escape");
        p->at += 6;
        if (cp >= 0xD800 && cp <= 0xDBFF && p->at + 6 <= p->n && p->s[p->at] == '\\'
            && p->s[p->at + 1] == 'u' && hex4(p->s + p->at + 2, &lo) && lo >= 0xDC00
            && lo <= 0xDFFF) {
            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
            p->at += 6;
        }
        utf8_put(&b, p->c, cp);
    }
    *len = b.n;
    return done(p->c, &b);
}

static JVal *jvalue(JParser *p);

static JVal *jnew(JParser *p, int type) {
    JVal *v = alloc(p->c, sizeof *v);
    v->type = type;
    v->line = p->line;
    return v;
}

static JVal *jnumber(JParser *p) {
    size_t start = p->at, i = p->at;
    const char *s = p->s;
    int is_int = 1;
    if (i < p->n && s[i] == '-') i++;
    if (i < p->n && s[i] == '0') i++;
    else if (i < p->n && s[i] >= '1' && s[i] <= '9') while (i < p->n && s[i] >= '0' && s[i] <= '9') i++;
    else jfail(p, "Expecting value");
    if (i + 1 < p->n && s[i] == '.' && s[i + 1] >= '0' && s[i + 1] <= '9') {
        is_int = 0;
        i++;
        while (i < p->n && s[i] >= '0' && s[i] <= '9') i++;
    }
    if (i < p->n && (s[i] == 'e' || s[i] == 'E')) {
        size_t j = i + 1;
        if (j < p->n && (s[j] == '+' || s[j] == '-')) j++;
        if (j < p->n && s[j] >= '0' && s[j] <= '9') {
            is_int = 0;
            i = j;
            while (i < p->n && s[i] >= '0' && s[i] <= '9') i++;
        }
    }
    JVal *v = jnew(p, J_NUMBER);
    char *text = alloc(p->c, i - start + 1);
    memcpy(text, s + start, i - start);
    v->text = text; v->len = i - start;
    v->is_int = is_int;
    v->number = strtod(text, NULL);         /* correctly rounded, as Python's float() */
    if (is_int) {
        errno = 0;
        v->integer = strtoll(text, NULL, 10);
        v->int_ok = errno == 0;
    }
    p->at = i;
    return v;
}

static int jliteral(JParser *p, const char *word) {
    size_t n = strlen(word);
    return p->at + n <= p->n && memcmp(p->s + p->at, word, n) == 0;
}

static JVal *jvalue(JParser *p) {
    jspace(p);
    if (p->at >= p->n) jfail(p, "Expecting value");
    if (++p->depth > 200) jfail(p, "nested too deeply");
    char ch = p->s[p->at];
    JVal *v;
    if (ch == '{') {
        v = jnew(p, J_OBJECT);
        p->at++;
        int cap = 0;
        jspace(p);
        if (p->at < p->n && p->s[p->at] == '}') { p->at++; p->depth--; return v; }
        for (;;) {
            jspace(p);
            if (p->at >= p->n || p->s[p->at] != '"')
                jfail(p, "Expecting property name enclosed in double quotes");
            int key_line = p->line;
            size_t klen;
            const char *key = jstring(p, &klen);
            for (int i = 0; i < v->count; i++)
                if (v->key_lens[i] == klen && memcmp(v->keys[i], key, klen) == 0)
                    fail(p->c, key_line, "duplicate key %s", repr_str(p->c, key, klen));
            jspace(p);
            if (p->at >= p->n || p->s[p->at] != ':') jfail(p, "Expecting ':' delimiter");
            p->at++;
            JVal *item = jvalue(p);
            if (v->count == cap) {
                int ncap = cap ? 2 * cap : 8;
                JVal **items = alloc(p->c, (size_t)ncap * sizeof *items);
                const char **keys = alloc(p->c, (size_t)ncap * sizeof *keys);
                size_t *lens = alloc(p->c, (size_t)ncap * sizeof *lens);
                int *lines = alloc(p->c, (size_t)ncap * sizeof *lines);
                if (cap) {
                    memcpy(items, v->items, (size_t)cap * sizeof *items);
                    memcpy(keys, v->keys, (size_t)cap * sizeof *keys);
                    memcpy(lens, v->key_lens, (size_t)cap * sizeof *lens);
                    memcpy(lines, v->key_lines, (size_t)cap * sizeof *lines);
                }
                v->items = items; v->keys = keys; v->key_lens = lens; v->key_lines = lines;
                cap = ncap;
            }
            v->items[v->count] = item; v->keys[v->count] = key; v->key_lens[v->count] = klen;
            v->key_lines[v->count] = key_line;
            v->count++;
            jspace(p);
            if (p->at < p->n && p->s[p->at] == ',') { p->at++; continue; }
            if (p->at < p->n && p->s[p->at] == '}') { p->at++; break; }
            jfail(p, "Expecting ',' delimiter");
        }
        v->used = alloc(p->c, (size_t)v->count + 1);
    } else if (ch == '[') {
        v = jnew(p, J_ARRAY);
        p->at++;
        int cap = 0;
        jspace(p);
        if (p->at < p->n && p->s[p->at] == ']') { p->at++; p->depth--; return v; }
        for (;;) {
            JVal *item = jvalue(p);
            if (v->count == cap) {
                int ncap = cap ? 2 * cap : 8;
                JVal **items = alloc(p->c, (size_t)ncap * sizeof *items);
                if (cap) memcpy(items, v->items, (size_t)cap * sizeof *items);
                v->items = items;
                cap = ncap;
            }
            v->items[v->count++] = item;
            jspace(p);
            if (p->at < p->n && p->s[p->at] == ',') { p->at++; continue; }
            if (p->at < p->n && p->s[p->at] == ']') { p->at++; break; }
            jfail(p, "Expecting ',' delimiter");
        }
    } else if (ch == '"') {
        v = jnew(p, J_STRING);
        v->text = jstring(p, &v->len);
    } else if (jliteral(p, "null")) { v = jnew(p, J_NULL); p->at += 4; }
    else if (jliteral(p, "true")) { v = jnew(p, J_BOOL); v->boolean = 1; p->at += 4; }
    else if (jliteral(p, "false")) { v = jnew(p, J_BOOL); p->at += 5; }
    else if (jliteral(p, "NaN")) fail(p->c, p->line, "NaN is not a finite number");
    else if (jliteral(p, "Infinity")) fail(p->c, p->line, "Infinity is not a finite number");
    else if (jliteral(p, "-Infinity")) fail(p->c, p->line, "-Infinity is not a finite number");
    else v = jnumber(p);
    p->depth--;
    return v;
}

/* json.dumps(value) (ensure_ascii, ", " and ": "), for messages */
static void jdump(Ctx *c, Buf *b, const JVal *v) {
    if (b->n > 60) return;                  /* only the first 40 characters are shown */
    switch (v->type) {
    case J_NULL: buf_str(c, b, "null"); break;
    case J_BOOL: buf_str(c, b, v->boolean ? "true" : "false"); break;
    case J_NUMBER:
        if (v->is_int) buf_add(c, b, v->text, v->len);
        else { char t[40]; float_text(v->number, t, sizeof t);
               buf_str(c, b, isinf(v->number) ? (v->number > 0 ? "Infinity" : "-Infinity") : t); }
        break;
    case J_STRING: {
        buf_str(c, b, "\"");
        const unsigned char *s = (const unsigned char *)v->text;
        for (size_t i = 0; i < v->len; i++) {
            unsigned ch = s[i];
            if (ch == '"' || ch == '\\') { char e[2] = {'\\', (char)ch}; buf_add(c, b, e, 2); }
            else if (ch == '\n') buf_str(c, b, "\\n");
            else if (ch == '\r') buf_str(c, b, "\\r");
            else if (ch == '\t') buf_str(c, b, "\\t");
            else if (ch < 0x20) buf_fmt(c, b, "\\u%04x", ch);
            else if (ch < 0x80) buf_add(c, b, (const char *)&s[i], 1);
            else {                          /* a UTF-8 sequence as \uXXXX */
                unsigned long cp; int extra = ch >= 0xF0 ? 3 : ch >= 0xE0 ? 2 : 1;
                cp = ch & (0x3F >> extra);
                for (int k = 0; k < extra && i + 1 < v->len; k++) cp = (cp << 6) | (s[++i] & 0x3F);
                if (cp >= 0x10000) {
                    cp -= 0x10000;
                    buf_fmt(c, b, "\\u%04lx\\u%04lx", 0xD800 + (cp >> 10), 0xDC00 + (cp & 0x3FF));
                } else buf_fmt(c, b, "\\u%04lx", cp);
            }
        }
        buf_str(c, b, "\"");
        break;
    }
    case J_ARRAY:
        buf_str(c, b, "[");
        for (int i = 0; i < v->count; i++) { if (i) buf_str(c, b, ", "); jdump(c, b, v->items[i]); }
        buf_str(c, b, "]");
        break;
    default:
        buf_str(c, b, "{");
        for (int i = 0; i < v->count; i++) {
            if (i) buf_str(c, b, ", ");
            JVal key = {0};
            key.type = J_STRING; key.text = v->keys[i]; key.len = v->key_lens[i];
            jdump(c, b, &key);
            buf_str(c, b, ": ");
            jdump(c, b, v->items[i]);
        }
        buf_str(c, b, "}");
    }
}

/* fuzzy._json_type */
static const char *jtype(Ctx *c, const JVal *v) {
    static const char *names[] = {"null", "a boolean", "a number", "a string", "a list",
                                  "an object"};
    Buf d = {0};
    jdump(c, &d, v);
    const char *text = done(c, &d);
    /* the first 40 characters (not bytes: the dump is ASCII) */
    Buf b = {0};
    buf_fmt(c, &b, "%s (%.40s)", names[v->type], text);
    return done(c, &b);
}

/* fuzzy._Fields: typed access to one object, naming where it is */
typedef struct { Ctx *c; const JVal *v; const char *where; } Fields;

static Fields fields(Ctx *c, const JVal *v, const char *where) {
    if (v->type != J_OBJECT) fail(c, v->line, "%s must be an object, got %s", where, jtype(c, v));
    Fields f = {c, v, where};
    return f;
}

static const JVal *fget(Fields *f, const char *key, int required) {
    for (int i = 0; i < f->v->count; i++)
        if (f->v->key_lens[i] == strlen(key) && memcmp(f->v->keys[i], key, strlen(key)) == 0) {
            f->v->used[i] = 1;
            return f->v->items[i];
        }
    if (required) fail(f->c, f->v->line, "%s: missing key %s", f->where, repr(f->c, key));
    return NULL;
}

static int has_key(const JVal *v, const char *key) {
    for (int i = 0; i < v->count; i++)
        if (v->key_lens[i] == strlen(key) && memcmp(v->keys[i], key, strlen(key)) == 0) return 1;
    return 0;
}

static const char *fstring(Fields *f, const char *key, const char *fallback, size_t *len,
                           int *line) {
    const JVal *v = fget(f, key, fallback == NULL);
    if (!v) { if (len) *len = strlen(fallback); if (line) *line = f->v->line; return fallback; }
    if (v->type != J_STRING)
        fail(f->c, v->line, "%s: %s must be a string, got %s", f->where, repr(f->c, key),
             jtype(f->c, v));
    if (len) *len = v->len;
    if (line) *line = v->line;
    return v->text;
}

static const JVal *flist(Fields *f, const char *key) {
    const JVal *v = fget(f, key, 1);
    if (v->type != J_ARRAY)
        fail(f->c, v->line, "%s: %s must be a list, got %s", f->where, repr(f->c, key),
             jtype(f->c, v));
    return v;
}

static double *fnumbers(Fields *f, const char *key, int count, int *n, int *line) {
    const JVal *v = flist(f, key);
    Buf d = {0};
    for (int i = 0; i < v->count; i++)
        if (v->items[i]->type != J_NUMBER) {
            jdump(f->c, &d, v);
            fail(f->c, v->line, "%s: %s must be a list of numbers, got %s", f->where,
                 repr(f->c, key), done(f->c, &d));
        }
    if (count >= 0 && v->count != count) {
        jdump(f->c, &d, v);
        fail(f->c, v->line, "%s: %s must have %d numbers, got %s", f->where, repr(f->c, key),
             count, done(f->c, &d));
    }
    double *out = alloc(f->c, (size_t)(v->count + 1) * sizeof(double));
    for (int i = 0; i < v->count; i++) out[i] = v->items[i]->number;
    *n = v->count;
    if (line) *line = v->line;
    return out;
}

static void fdone(Fields *f) {
    for (int i = 0; i < f->v->count; i++)
        if (!f->v->used[i])
            fail(f->c, f->v->key_lines[i], "%s: unknown key %s", f->where,
                 repr_str(f->c, f->v->keys[i], f->v->key_lens[i]));
}

static const char *where_of(Ctx *c, const char *fmt, ...) {
    char tmp[300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    Buf b = {0};
    buf_str(c, &b, tmp);
    return done(c, &b);
}

static int mf_kind(const char *kind) {
    for (int k = 0; k < 3; k++) if (strcmp(kind, MF_NAMES[k]) == 0) return k;
    return UNKNOWN_MF;
}

/* fuzzy._variable_from */
static void variable_from(Ctx *c, const JVal *data, const char *where0, Var *var) {
    Fields f = fields(c, data, where0);
    var->line = data->line;
    var->name = fstring(&f, "name", NULL, &var->name_len, &var->name_line);
    f.where = where_of(c, "%s (%s)", where0, repr_str(c, var->name, var->name_len));
    int n;
    double *range = fnumbers(&f, "range", 2, &n, &var->range_line);
    var->lo = range[0]; var->hi = range[1];
    const JVal *points = fget(&f, "points", 1);
    if (points->type != J_NUMBER || !points->is_int)
        fail(c, points->line, "%s: 'points' must be an integer, got %s", f.where,
             jtype(c, points));
    var->points = points->int_ok ? points->integer : LLONG_MAX;
    var->points_line = points->line;
    const JVal *terms = flist(&f, "terms");
    var->n_terms = terms->count;
    var->terms = alloc(c, (size_t)(terms->count + 1) * sizeof(Term));
    for (int i = 0; i < terms->count; i++) {
        Fields t = fields(c, terms->items[i], where_of(c, "%s.terms[%d]", f.where, i));
        Term *term = &var->terms[i];
        term->line = terms->items[i]->line;
        term->name = fstring(&t, "name", NULL, &term->name_len, NULL);
        term->kind = fstring(&t, "kind", NULL, NULL, NULL);
        term->k = mf_kind(term->kind);
        term->p = fnumbers(&t, "params", -1, &term->np, NULL);
        fdone(&t);
    }
    fstring(&f, "unit", "", NULL, NULL);
    fstring(&f, "description", "", NULL, NULL);
    fdone(&f);
}

/* the variables of the list ``key`` ("inputs" or "outputs"), its line and their count */
static Var *variables_from(Ctx *c, Fields *doc, const char *key, int *line, int *count) {
    const JVal *list = flist(doc, key);
    *line = list->line;
    *count = list->count;
    Var *vars = alloc(c, (size_t)(list->count + 1) * sizeof(Var));
    for (int i = 0; i < list->count; i++)
        variable_from(c, list->items[i], where_of(c, "%s[%d]", key, i), &vars[i]);
    return vars;
}

static const char *var_names(Ctx *c, const Var *v, int n) {
    Buf b = {0};
    for (int i = 0; i < n; i++) { if (i) buf_str(c, &b, ", "); buf_str(c, &b, v[i].name); }
    return done(c, &b);
}

static void alloc_rule(Ctx *c, Rule *r, int n_in, int n_out) {
    r->ante = alloc(c, (size_t)(n_in + 1) * sizeof *r->ante);
    r->cons = alloc(c, (size_t)(n_out + 1) * sizeof *r->cons);
    r->ante_line = alloc(c, (size_t)(n_in + 1) * sizeof(int));
    r->cons_line = alloc(c, (size_t)(n_out + 1) * sizeof(int));
    r->ante_i = alloc(c, (size_t)(n_in + 1) * sizeof(int));
    r->cons_i = alloc(c, (size_t)(n_out + 1) * sizeof(int));
}

/* fuzzy._rule_from */
static void rule_from(Ctx *c, const JVal *data, int number, const Model *m, Rule *rule) {
    Fields f = fields(c, data, where_of(c, "rule %d", number));
    rule->line = data->line;
    alloc_rule(c, rule, m->n_in, m->n_out);
    for (int s = 0; s < 2; s++) {
        const char *key = s ? "then" : "if", *role = s ? "output" : "input";
        const Var *vars = s ? m->out : m->in;
        int n = s ? m->n_out : m->n_in;
        const JVal *sv = fget(&f, key, 1);
        Fields side = fields(c, sv, where_of(c, "rule %d: '%s'", number, key));
        (void)side;
        for (int k = 0; k < sv->count; k++) {
            int found = 0;
            for (int i = 0; i < n && !found; i++)
                found = strlen(vars[i].name) == sv->key_lens[k]
                        && memcmp(vars[i].name, sv->keys[k], sv->key_lens[k]) == 0;
            if (!found)
                fail(c, sv->key_lines[k], "rule %d: '%s' names no %s %s (%ss: %s)", number, key,
                     role, repr_str(c, sv->keys[k], sv->key_lens[k]), role,
                     var_names(c, vars, n));
        }
        const char **names = s ? rule->cons : rule->ante;
        int *lines = s ? rule->cons_line : rule->ante_line;
        for (int i = 0; i < n; i++) {
            names[i] = NULL;
            lines[i] = sv->line;
            for (int k = 0; k < sv->count; k++)
                if (strlen(vars[i].name) == sv->key_lens[k]
                    && memcmp(vars[i].name, sv->keys[k], sv->key_lens[k]) == 0) {
                    const JVal *t = sv->items[k];
                    lines[i] = t->line;
                    if (t->type == J_NULL) break;
                    if (t->type != J_STRING)
                        fail(c, t->line, "rule %d: '%s' %s %s must be a term name, got %s",
                             number, key, role, repr(c, vars[i].name), jtype(c, t));
                    names[i] = t->text;
                }
        }
    }
    const JVal *w = fget(&f, "weight", 0);
    rule->weight = 1.0;
    rule->weight_line = data->line;
    if (w) {
        if (w->type != J_NUMBER)
            fail(c, w->line, "rule %d: 'weight' must be a number, got %s", number, jtype(c, w));
        rule->weight = w->number;
        rule->weight_line = w->line;
    }
    fdone(&f);
}

/* fuzzy.system_from_dict */
static void model_from_json(Ctx *c, const JVal *doc_v, Model *m) {
    Fields doc = fields(c, doc_v, "the document");
    int line;
    const char *fmt = fstring(&doc, "format", NULL, NULL, &line);
    if (strcmp(fmt, FORMAT) != 0)
        fail(c, line, "format %s is not '" FORMAT "'", repr(c, fmt));
    const JVal *methods_v = has_key(doc_v, "methods") ? fget(&doc, "methods", 1) : NULL;
    Fields methods = {0};
    if (methods_v) methods = fields(c, methods_v, "methods");
    m->in = variables_from(c, &doc, "inputs", &m->in_line, &m->n_in);
    m->out = variables_from(c, &doc, "outputs", &m->out_line, &m->n_out);
    const JVal *rules = flist(&doc, "rules");
    m->rules_line = rules->line;
    m->n_rules = rules->count;
    m->rules = alloc(c, (size_t)(rules->count + 1) * sizeof(Rule));
    for (int r = 0; r < rules->count; r++) rule_from(c, rules->items[r], r + 1, m, &m->rules[r]);
    for (int i = 0; i < 4; i++) { m->methods[i] = METHOD_VALUES[i]; m->method_line[i] = doc_v->line; }
    if (methods_v) {
        for (int i = 0; i < 4; i++)
            if (has_key(methods_v, METHOD_FIELDS[i]))
                m->methods[i] = fstring(&methods, METHOD_FIELDS[i], NULL, NULL,
                                        &m->method_line[i]);
        fdone(&methods);
    }
    m->name = fstring(&doc, "name", NULL, &m->name_len, &m->name_line);
    fstring(&doc, "description", "", NULL, NULL);
    fdone(&doc);
}

/* UTF-8 as Python's strict decoder accepts it; the offset of the first bad byte or -1 */
static long long bad_utf8(const unsigned char *s, size_t n) {
    size_t i = 0;
    while (i < n) {
        unsigned ch = s[i];
        if (ch < 0x80) { i++; continue; }
        int extra; unsigned long cp;
        if (ch >= 0xC2 && ch <= 0xDF) { extra = 1; cp = ch & 0x1F; }
        else if (ch >= 0xE0 && ch <= 0xEF) { extra = 2; cp = ch & 0x0F; }
        else if (ch >= 0xF0 && ch <= 0xF4) { extra = 3; cp = ch & 0x07; }
        else return (long long)i;
        for (int k = 1; k <= extra; k++) {
            if (i + (size_t)k >= n || (s[i + k] & 0xC0) != 0x80) return (long long)i;
            cp = (cp << 6) | (s[i + k] & 0x3F);
        }
        if ((extra == 2 && (cp < 0x800 || (cp >= 0xD800 && cp <= 0xDFFF)))
            || (extra == 3 && (cp < 0x10000 || cp > 0x10FFFF))) return (long long)i;
        i += (size_t)extra + 1;
    }
    return -1;
}

static int line_at(const char *s, size_t at) {
    int line = 1;
    for (size_t i = 0; i < at; i++)
        if (s[i] == '\n' || (s[i] == '\r' && !(i + 1 < at && s[i + 1] == '\n'))) line++;
    return line;
}

static void check_text(Ctx *c, const char *text, size_t len) {
    long long badbyte = bad_utf8((const unsigned char *)text, len);
    if (badbyte >= 0)
        fail(c, line_at(text, (size_t)badbyte), "cannot read: not UTF-8 (byte 0x%02x at "
             "offset %lld)", (unsigned char)text[badbyte], badbyte);
}

static void set_name(fzs_estimator *e, const Model *m) {
    snprintf(e->name, sizeof e->name, "%s", m->name);
}

static void finish(Ctx *c, Model *m, fzs_estimator *e) {
    validate(c, m);
    set_name(e, m);
    build(c, m, e);
    check_estimator(c, m, e);
}

static void begin(Ctx *c, fzs_estimator *e, const char *origin, char *err, size_t size) {
    memset(c, 0, sizeof *c);
    memset(e, 0, sizeof *e);
    c->origin = origin ? origin : "<text>";
    c->err = err;
    c->err_size = size;
    if (err && size) err[0] = 0;
}

static int end(Ctx *c, fzs_estimator *e, int failed) {
    arena_free(c);
    if (failed) { fz_system_free(&e->system); return c->code; }
    return FZS_OK;
}

int fzs_read_json(fzs_estimator *e, const char *text, size_t len, const char *origin,
                  char *err, size_t err_size) {
    Ctx c;
    begin(&c, e, origin, err, err_size);
    volatile int failed = setjmp(c.jump);
    if (!failed) {
        check_text(&c, text, len);
        JParser p = {&c, text, len, 0, 1, 0, 0, NULL};
        if (len >= 3 && memcmp(text, "\xEF\xBB\xBF", 3) == 0)
            fail(&c, 1, "not valid JSON: Unexpected UTF-8 BOM (decode using utf-8-sig) "
                 "(column 1)");
        JVal *doc = jvalue(&p);
        jspace(&p);
        if (p.at < p.n) jfail(&p, "Extra data");
        Model m;
        memset(&m, 0, sizeof m);
        model_from_json(&c, doc, &m);
        finish(&c, &m, e);
    }
    return end(&c, e, failed);
}

/* --- MATLAB .fis (controller/fuzzy/fis.py) --------------------------------------------------- */

#define COMMENT "%afcafl "

typedef struct { const char *key; const char *value; int line; } KeyValue;

typedef struct {
    int kind;                               /* 0 System, 1 Input, 2 Output, 3 Rules */
    long number;
    int line;
    const char *title;
    KeyValue *values; int n_values, cap_values;
    const char **rules; int *rule_lines; int n_rules, cap_rules;
    int has_points; long long points; int points_line;
} Section;

static const char *KINDS[] = {"System", "Input", "Output", "Rules"};

static int py_space(unsigned char ch) {
    return ch == ' ' || (ch >= '\t' && ch <= '\r') || (ch >= 0x1c && ch <= 0x1f);
}

/* a copy of s[0..n) stripped (str.strip, ASCII whitespace) */
static char *strip_copy(Ctx *c, const char *s, size_t n) {
    while (n && py_space((unsigned char)*s)) { s++; n--; }
    while (n && py_space((unsigned char)s[n - 1])) n--;
    char *out = alloc(c, n + 1);
    memcpy(out, s, n);
    return out;
}

/* text without Python's leading and trailing white space into buf (of cap bytes): its
 * length, or 0 when it is empty or does not fit */
static size_t py_stripped(const char *text, char *buf, size_t cap) {
    size_t n = strlen(text);
    while (n && py_space((unsigned char)*text)) { text++; n--; }
    while (n && py_space((unsigned char)text[n - 1])) n--;
    if (!n || n >= cap) return 0;
    memcpy(buf, text, n);
    buf[n] = 0;
    return n;
}

/* Python's float(text) for decimal text (sign, digits, '.', exponent; inf, nan) */
static int py_float(const char *text, double *out) {
    char buf[401];
    if (!py_stripped(text, buf, sizeof buf)) return 0;
    const char *s = buf;
    if (*s == '+' || *s == '-') s++;
    static const char *words[] = {"inf", "infinity", "nan"};
    for (int w = 0; w < 3; w++) {
        size_t k = strlen(words[w]);
        if (strlen(s) == k) {
            size_t i = 0;
            while (i < k && (s[i] | 0x20) == words[w][i]) i++;
            if (i == k) {
                double v = w == 2 ? NAN : INFINITY;
                *out = buf[0] == '-' ? -v : v;
                return 1;
            }
        }
    }
    size_t i = 0, digits = 0;
    while (s[i] >= '0' && s[i] <= '9') { i++; digits++; }
    if (s[i] == '.') { i++; while (s[i] >= '0' && s[i] <= '9') { i++; digits++; } }
    if (!digits) return 0;
    if (s[i] == 'e' || s[i] == 'E') {
        i++;
        if (s[i] == '+' || s[i] == '-') i++;
        if (!(s[i] >= '0' && s[i] <= '9')) return 0;
        while (s[i] >= '0' && s[i] <= '9') i++;
    }
    if (s[i]) return 0;
    *out = strtod(buf, NULL);
    return 1;
}

/* Python's int(text) for decimal text (sign, digits) that fits a long long */
static int py_int(const char *text, long long *out) {
    char buf[31];
    if (!py_stripped(text, buf, sizeof buf)) return 0;
    const char *s = buf;
    if (*s == '+' || *s == '-') s++;
    if (!*s) return 0;
    for (const char *p = s; *p; p++) if (!(*p >= '0' && *p <= '9')) return 0;
    errno = 0;
    *out = strtoll(buf, NULL, 10);
    return errno == 0;
}

/* fis._QUOTED at s: '...' with '' for a quote; the end (after the closing quote) or NULL */
static const char *quoted(Ctx *c, const char *s, const char **value) {
    if (*s != '\'') return NULL;
    Buf b = {0};
    const char *p = s + 1;
    for (;;) {
        if (!*p) return NULL;
        if (*p == '\'') {
            if (p[1] == '\'') { buf_add(c, &b, "'", 1); p += 2; continue; }
            break;
        }
        buf_add(c, &b, p, 1);
        p++;
    }
    *value = done(c, &b);
    return p + 1;
}

/* fis._string */
static const char *fis_string(Ctx *c, int line, const char *value, const char *key) {
    const char *v, *end = quoted(c, value, &v);
    if (!end || *end) fail(c, line, "%s must be a quoted string, got %s", key, value);
    return v;
}

static long long fis_integer(Ctx *c, int line, const char *value, const char *key) {
    long long v;
    if (!py_int(value, &v)) fail(c, line, "%s must be an integer, got %s", key, value);
    return v;
}

/* fis._numbers */
static double *fis_numbers(Ctx *c, int line, const char *key, const char *text0, int *count) {
    char *text = strip_copy(c, text0, strlen(text0));
    size_t n = strlen(text);
    if (n >= 2 && text[0] == '[' && text[n - 1] == ']') { text[n - 1] = 0; text++; }
    char *work = alloc(c, strlen(text) + 1);
    strcpy(work, text);
    for (char *p = work; *p; p++) if (*p == ',') *p = ' ';
    int cap = 8, k = 0;
    double *out = alloc(c, (size_t)cap * sizeof(double));
    char *p = work;
    for (;;) {
        while (*p && py_space((unsigned char)*p)) p++;
        if (!*p) break;
        char *start = p;
        while (*p && !py_space((unsigned char)*p)) p++;
        char saved = *p;
        *p = 0;
        double v;
        if (!py_float(start, &v)) fail(c, line, "%s must be numbers, got [%s]", key, text);
        *p = saved;
        if (k == cap) {
            double *more = alloc(c, (size_t)(2 * cap) * sizeof(double));
            memcpy(more, out, (size_t)cap * sizeof(double));
            out = more; cap *= 2;
        }
        out[k++] = v;
    }
    *count = k;
    return out;
}

static KeyValue *section_value(Section *s, const char *key) {
    for (int i = 0; i < s->n_values; i++) if (strcmp(s->values[i].key, key) == 0) return &s->values[i];
    return NULL;
}

/* section.value(key, default): the line and the text */
static const char *svalue(Ctx *c, Section *s, const char *key, const char *fallback, int *line) {
    KeyValue *kv = section_value(s, key);
    if (!kv) {
        if (!fallback) fail(c, s->line, "%s has no %s", s->title, key);
        *line = s->line;
        return fallback;
    }
    *line = kv->line;
    return kv->value;
}

/* fis._meta: the %afcafl comment of a section */
static void fis_meta(Ctx *c, int number, const char *text, size_t len, Section *s) {
    JParser p = {c, text, len, 0, number, 0, 0, "%afcafl comment is not valid JSON"};
    JVal *v = jvalue(&p);
    jspace(&p);
    if (p.at < p.n) jfail(&p, "Extra data");
    if (v->type != J_OBJECT) fail(c, number, "%%afcafl comment must be a JSON object");
    for (int i = 0; i < v->count; i++) {
        const char *key = v->keys[i];
        const JVal *item = v->items[i];
        int ok = s->kind == 0 ? (!strcmp(key, "format") || !strcmp(key, "description"))
                              : (!strcmp(key, "points") || !strcmp(key, "unit")
                                 || !strcmp(key, "description"));
        if (!ok)
            fail(c, number, "unknown key %s in the %%afcafl comment of %s (allowed: %s)",
                 repr_str(c, key, v->key_lens[i]), s->title,
                 s->kind == 0 ? "format, description" : "points, unit, description");
        Buf d = {0};
        if (item->type == J_STRING) buf_str(c, &d, repr_str(c, item->text, item->len));
        else jdump(c, &d, item);
        const char *shown = done(c, &d);
        if (!strcmp(key, "format")
            && !(item->type == J_STRING && strcmp(item->text, FORMAT) == 0)) {
            fail(c, number, "format %s is not '" FORMAT "'", shown);
        }
        if (!strcmp(key, "points")) {
            if (item->type != J_NUMBER || !item->is_int)
                fail(c, number, "points must be an integer, got %s", shown);
            s->has_points = 1;
            s->points = item->int_ok ? item->integer : LLONG_MAX;
            s->points_line = number;
        }
        if ((!strcmp(key, "unit") || !strcmp(key, "description")) && item->type != J_STRING)
            fail(c, number, "%s must be a string, got %s", key, shown);
    }
}

static Section *new_section(Ctx *c, Section **list, int *n, int *cap) {
    if (*n == *cap) {
        int ncap = *cap ? 2 * *cap : 16;
        Section *more = alloc(c, (size_t)ncap * sizeof(Section));
        if (*n) memcpy(more, *list, (size_t)*n * sizeof(Section));
        *list = more; *cap = ncap;
    }
    return &(*list)[(*n)++];
}

/* the next line of text at *at (str.splitlines' separators); NULL at the end */
static const char *next_line(const char *text, size_t len, size_t *at, size_t *line_len) {
    if (*at >= len) return NULL;
    const char *start = text + *at;
    size_t i = *at;
    for (;;) {
        if (i >= len) { *line_len = i - *at; *at = i; return start; }
        unsigned char ch = (unsigned char)text[i];
        size_t sep = 0;
        if (ch == '\r') sep = i + 1 < len && text[i + 1] == '\n' ? 2 : 1;
        else if (ch == '\n' || ch == '\v' || ch == '\f' || (ch >= 0x1c && ch <= 0x1e)) sep = 1;
        else if (ch == 0xC2 && i + 1 < len && (unsigned char)text[i + 1] == 0x85) sep = 2;
        else if (ch == 0xE2 && i + 2 < len && (unsigned char)text[i + 1] == 0x80
                 && ((unsigned char)text[i + 2] == 0xA8 || (unsigned char)text[i + 2] == 0xA9))
            sep = 3;
        if (sep) { *line_len = i - *at; *at = i + sep; return start; }
        i++;
    }
}

/* fis._sections */
static Section *fis_sections(Ctx *c, const char *text, size_t len, int *n_sections,
                             int *last_line) {
    Section *list = NULL;
    int n = 0, cap = 0, number = 0;
    size_t at = 0, raw_len;
    const char *raw;
    while ((raw = next_line(text, len, &at, &raw_len)) != NULL) {
        number++;
        if (memchr(raw, 0, raw_len))   /* C strings end there: refused (Python reads on) */
            fail(c, number, "a NUL character in the line");
        char *line = strip_copy(c, raw, raw_len);
        if (raw_len >= strlen(COMMENT) && memcmp(raw, COMMENT, strlen(COMMENT)) == 0) {
            if (!n) fail(c, number, "%%afcafl comment before [System]");
            fis_meta(c, number, raw + strlen(COMMENT), raw_len - strlen(COMMENT), &list[n - 1]);
            continue;
        }
        if (!*line || *line == '%') continue;
        size_t ll = strlen(line);
        if (line[0] == '[' && line[ll - 1] == ']') {
            int kind = -1;
            size_t klen = 0;
            for (int k = 0; k < 4 && kind < 0; k++) {
                klen = strlen(KINDS[k]);
                if (ll >= klen + 2 && memcmp(line + 1, KINDS[k], klen) == 0) kind = k;
            }
            int digits_ok = kind >= 0;
            for (size_t i = 1 + klen; digits_ok && i < ll - 1; i++)
                digits_ok = line[i] >= '0' && line[i] <= '9';
            if (digits_ok) {
                int has_index = ll - 2 > klen;
                if ((kind == 1 || kind == 2) != has_index)
                    fail(c, number, "unexpected section %s", line);
                Section *s = new_section(c, &list, &n, &cap);
                memset(s, 0, sizeof *s);
                s->kind = kind;
                s->line = number;
                char digits[24] = {0};
                size_t nd = ll - 2 - klen;
                if (nd > 18) nd = 18;
                memcpy(digits, line + 1 + klen, nd);
                s->number = has_index ? strtol(digits, NULL, 10) : 0;
                Buf tb = {0};
                if (s->number) buf_fmt(c, &tb, "[%s%ld]", KINDS[kind], s->number);
                else buf_fmt(c, &tb, "[%s]", KINDS[kind]);
                s->title = done(c, &tb);
                continue;
            }
        }
        if (!n) fail(c, number, "expected [System], got %s", repr(c, line));
        Section *s = &list[n - 1];
        if (s->kind == 3) {
            if (s->n_rules == s->cap_rules) {
                int ncap = s->cap_rules ? 2 * s->cap_rules : 64;
                const char **rules = alloc(c, (size_t)ncap * sizeof *rules);
                int *lines = alloc(c, (size_t)ncap * sizeof *lines);
                if (s->n_rules) {
                    memcpy(rules, s->rules, (size_t)s->n_rules * sizeof *rules);
                    memcpy(lines, s->rule_lines, (size_t)s->n_rules * sizeof *lines);
                }
                s->rules = rules; s->rule_lines = lines; s->cap_rules = ncap;
            }
            s->rules[s->n_rules] = line;
            s->rule_lines[s->n_rules++] = number;
            continue;
        }
        /* fis._KEY_VALUE: ([A-Za-z]\w*)\s*=\s*(.*) */
        size_t k = 0;
        int ok = (line[0] >= 'A' && line[0] <= 'Z') || (line[0] >= 'a' && line[0] <= 'z');
        if (ok) {
            k = 1;
            while (line[k] == '_' || (line[k] >= 'A' && line[k] <= 'Z')
                   || (line[k] >= 'a' && line[k] <= 'z') || (line[k] >= '0' && line[k] <= '9'))
                k++;
        }
        size_t eq = k;
        while (ok && py_space((unsigned char)line[eq])) eq++;
        if (!ok || line[eq] != '=')
            fail(c, number, "expected Key=value in %s, got %s", s->title, repr(c, line));
        char *key = alloc(c, k + 1);
        memcpy(key, line, k);
        if (section_value(s, key)) fail(c, number, "%s repeated in %s", key, s->title);
        if (s->n_values == s->cap_values) {
            int ncap = s->cap_values ? 2 * s->cap_values : 16;
            KeyValue *more = alloc(c, (size_t)ncap * sizeof *more);
            if (s->n_values) memcpy(more, s->values, (size_t)s->n_values * sizeof *more);
            s->values = more; s->cap_values = ncap;
        }
        const char *value = line + eq + 1;
        s->values[s->n_values].key = key;
        s->values[s->n_values].value = strip_copy(c, value, strlen(value));
        s->values[s->n_values].line = number;
        s->n_values++;
    }
    *n_sections = n;
    *last_line = number;
    return list;
}

/* fis._variable */
static void fis_variable(Ctx *c, Section *s, Var *var) {
    for (int i = 0; i < s->n_values; i++) {
        const char *key = s->values[i].key;
        int mf = key[0] == 'M' && key[1] == 'F' && key[2];
        for (const char *p = key + 2; mf && *p; p++) mf = *p >= '0' && *p <= '9';
        if (strcmp(key, "Name") && strcmp(key, "Range") && strcmp(key, "NumMFs") && !mf)
            fail(c, s->values[i].line, "unknown key %s in %s", repr(c, key), s->title);
    }
    int line;
    const char *v = svalue(c, s, "Name", NULL, &line);
    var->name = fis_string(c, line, v, "Name");
    var->name_len = strlen(var->name);
    var->name_line = line;
    var->line = s->line;
    var->title = s->title;
    const char *range = svalue(c, s, "Range", NULL, &line);
    int nb;
    double *bounds = fis_numbers(c, line, "Range", range, &nb);
    if (nb != 2) fail(c, line, "Range must be [lo hi], got %s", range);
    var->lo = bounds[0]; var->hi = bounds[1];
    var->range_line = line;
    v = svalue(c, s, "NumMFs", NULL, &line);
    long long count = fis_integer(c, line, v, "NumMFs");
    if (count > 100000) fail(c, line, "NumMFs=%lld: too many terms", count);
    var->n_terms = count > 0 ? (int)count : 0;
    var->terms = alloc(c, (size_t)(var->n_terms + 1) * sizeof(Term));
    for (int k = 1; k <= var->n_terms; k++) {
        char key[32];
        snprintf(key, sizeof key, "MF%d", k);
        const char *text = svalue(c, s, key, NULL, &line);
        /* fis._MF_LINE: 'name'\s*:\s*'type'\s*,\s*\[params\] */
        const char *name, *kind, *p = quoted(c, text, &name);
        int ok = p != NULL;
        if (ok) { while (py_space((unsigned char)*p)) p++; ok = *p == ':'; }
        if (ok) { p++; while (py_space((unsigned char)*p)) p++; p = quoted(c, p, &kind); ok = p != NULL; }
        if (ok) { while (py_space((unsigned char)*p)) p++; ok = *p == ','; }
        if (ok) { p++; while (py_space((unsigned char)*p)) p++; ok = *p == '['; }
        const char *close = ok ? strchr(p, ']') : NULL;
        ok = ok && close && close[1] == 0;
        if (!ok) fail(c, line, "expected MF%d='name':'type',[params], got %s", k, repr(c, text));
        Term *t = &var->terms[k - 1];
        t->name = name;
        t->name_len = strlen(name);
        t->kind = kind;
        t->k = mf_kind(kind);
        t->line = line;
        if (t->k == UNKNOWN_MF)
            fail(c, line, "membership function type %s is not supported (supported: gaussmf, "
                 "trapmf, trimf)", repr(c, kind));
        char *params = alloc(c, (size_t)(close - p));
        memcpy(params, p + 1, (size_t)(close - p - 1));
        t->p = fis_numbers(c, line, key, params, &t->np);
    }
    for (int i = 0; i < s->n_values; i++) {
        const char *key = s->values[i].key;
        if (key[0] == 'M' && key[1] == 'F' && strcmp(key, "NumMFs")) {
            long long index;
            if (py_int(key + 2, &index) && index > count)
                fail(c, s->values[i].line, "%s but NumMFs=%lld", key, count);
        }
    }
    var->points = s->has_points ? s->points : DEFAULT_POINTS;
    var->points_line = s->has_points ? s->points_line : s->line;
}

/* fis._rule */
static void fis_rule(Ctx *c, int number, int line, const char *text, const Model *m,
                     Rule *rule) {
    /* fis._RULE_LINE: ([-+\d\s]*),([-+\d\s]*)\(([^)]*)\)\s*:\s*(\S+) */
    const char *p = text, *groups[2];
    size_t glen[2];
    int ok = 1;
    for (int g = 0; g < 2 && ok; g++) {
        groups[g] = p;
        while (*p && (strchr("+-0123456789", *p) || py_space((unsigned char)*p))) p++;
        glen[g] = (size_t)(p - groups[g]);
        ok = *p == (g == 0 ? ',' : '(');
        if (ok) p++;
    }
    const char *weight = p, *close = ok ? strchr(p, ')') : NULL;
    ok = ok && close;
    const char *connection = NULL;
    if (ok) {
        p = close + 1;
        while (py_space((unsigned char)*p)) p++;
        ok = *p == ':';
        if (ok) {
            p++;
            while (py_space((unsigned char)*p)) p++;
            connection = p;
            ok = *p != 0;
            for (; ok && *p; p++) ok = !py_space((unsigned char)*p);
        }
    }
    if (!ok)
        fail(c, line, "rule %d: expected 'antecedents, consequents (weight) : connection', got "
             "%s", number, repr(c, text));
    if (strcmp(connection, "1") != 0) {
        if (!strcmp(connection, "2"))
            fail(c, line, "rule %d: OR rules (connection 2) are not supported; only AND rules "
                 "(connection 1)", number);
        fail(c, line, "rule %d: connection %s is not 1 (AND); only AND rules (connection 1)",
             number, repr(c, connection));
    }
    alloc_rule(c, rule, m->n_in, m->n_out);
    rule->line = line;
    rule->weight_line = line;
    for (int s = 0; s < 2; s++) {
        const char *field = s ? "consequent" : "antecedent", *role = s ? "output" : "input";
        const Var *vars = s ? m->out : m->in;
        int nvars = s ? m->n_out : m->n_in;
        char *tokens = alloc(c, glen[s] + 1);
        memcpy(tokens, groups[s], glen[s]);
        long long *idx = alloc(c, (glen[s] + 1) * sizeof(long long));
        int count = 0;
        char *q = tokens;
        for (;;) {
            while (*q && py_space((unsigned char)*q)) q++;
            if (!*q) break;
            char *start = q;
            while (*q && !py_space((unsigned char)*q)) q++;
            char saved = *q;
            *q = 0;
            if (!py_int(start, &idx[count]))
                fail(c, line, "rule %d: %s %s must be integers", number, field,
                     repr(c, strip_copy(c, groups[s], glen[s])));
            *q = saved;
            count++;
        }
        if (count != nvars)
            fail(c, line, "rule %d: %d %s indices for %d %ss", number, count, field, nvars, role);
        const char **names = s ? rule->cons : rule->ante;
        int *lines = s ? rule->cons_line : rule->ante_line;
        for (int i = 0; i < nvars; i++) {
            if (idx[i] < 0)
                fail(c, line, "rule %d: negated term %lld of %s %s is not supported", number,
                     idx[i], role, repr(c, vars[i].name));
            if (idx[i] > vars[i].n_terms)
                fail(c, line, "rule %d: %s %s has no MF%lld (NumMFs=%d)", number, role,
                     repr(c, vars[i].name), idx[i], vars[i].n_terms);
            names[i] = idx[i] ? vars[i].terms[idx[i] - 1].name : NULL;
            lines[i] = line;
        }
    }
    char *w = alloc(c, (size_t)(close - weight) + 1);
    memcpy(w, weight, (size_t)(close - weight));
    if (!py_float(w, &rule->weight))
        fail(c, line, "rule %d: weight %s is not a number", number,
             repr(c, strip_copy(c, w, strlen(w))));
    if (!(0 <= rule->weight && rule->weight <= 1))
        fail(c, line, "rule %d: weight must be in [0, 1], got %s", number,
             strip_copy(c, w, strlen(w)));
    int any = 0;
    for (int i = 0; i < m->n_in; i++) any |= rule->ante[i] != NULL;
    if (!any) fail(c, line, "rule %d: every input is don't care (0)", number);
    any = 0;
    for (int o = 0; o < m->n_out; o++) any |= rule->cons[o] != NULL;
    if (!any) fail(c, line, "rule %d: it names no output term (all 0)", number);
}

static const char *stem(Ctx *c, const char *path) {
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const char *dot = strrchr(base, '.');
    size_t n = dot && dot != base ? (size_t)(dot - base) : strlen(base);
    char *out = alloc(c, n + 1);
    memcpy(out, base, n);
    return out;
}

/* fis._parse */
static void model_from_fis(Ctx *c, const char *text, size_t len, const char *name_hint,
                           Model *m) {
    int n, last_line;
    Section *sections = fis_sections(c, text, len, &n, &last_line);
    if (!n || sections[0].kind != 0)
        fail(c, n ? sections[0].line : 1, "the text does not start with a [System] section");
    Section *sys = &sections[0];
    static const char *known[] = {"Name", "Type", "Version", "NumInputs", "NumOutputs",
                                  "NumRules", "OrMethod", "AndMethod", "ImpMethod", "AggMethod",
                                  "DefuzzMethod"};
    for (int i = 0; i < sys->n_values; i++) {
        int ok = 0;
        for (size_t k = 0; k < sizeof known / sizeof *known; k++)
            ok |= !strcmp(sys->values[i].key, known[k]);
        if (!ok) fail(c, sys->values[i].line, "unknown key %s in [System]",
                      repr(c, sys->values[i].key));
    }
    int line;
    const char *type = svalue(c, sys, "Type", "'mamdani'", &line);
    const char *tv = fis_string(c, line, type, "Type");
    char lower[16] = {0};
    size_t tl = strlen(tv);
    for (size_t i = 0; i < tl && i < 15; i++)
        lower[i] = (char)((tv[i] >= 'A' && tv[i] <= 'Z') ? tv[i] + 32 : tv[i]);
    if (tl != 7 || strcmp(lower, "mamdani"))
        fail(c, line, "Type=%s is not supported: only Mamdani systems (Type='mamdani')", type);
    static const char *method_keys[4] = {"AndMethod", "ImpMethod", "AggMethod", "DefuzzMethod"};
    for (int i = 0; i < 4; i++) {
        char fallback[24];
        snprintf(fallback, sizeof fallback, "'%s'", METHOD_VALUES[i]);
        const char *value = svalue(c, sys, method_keys[i], fallback, &line);
        m->methods[i] = fis_string(c, line, value, method_keys[i]);
        m->method_line[i] = line;
        if (strcmp(m->methods[i], METHOD_VALUES[i]))
            fail(c, line, "%s=%s is not supported (only '%s': Mamdani min/min/max/centroid)",
                 method_keys[i], value, METHOD_VALUES[i]);
    }
    const char *orm = svalue(c, sys, "OrMethod", "'max'", &line);
    if (strcmp(fis_string(c, line, orm, "OrMethod"), "max"))
        fail(c, line, "OrMethod=%s is not supported (only 'max')", orm);
    char *fallback_name = alloc(c, strlen(stem(c, name_hint)) + 3);
    sprintf(fallback_name, "'%s'", stem(c, name_hint));
    const char *name = svalue(c, sys, "Name", fallback_name, &m->name_line);
    m->name = fis_string(c, m->name_line, name, "Name");
    m->name_len = strlen(m->name);
    int count_line[2];
    long long counts[2];
    static const char *count_keys[2] = {"NumInputs", "NumOutputs"};
    for (int i = 0; i < 2; i++) {
        const char *v = svalue(c, sys, count_keys[i], NULL, &count_line[i]);
        counts[i] = fis_integer(c, count_line[i], v, count_keys[i]);
    }
    for (int i = 1; i < n; i++)
        if (sections[i].kind == 0) fail(c, sections[i].line, "a second [System] section");
    for (int kind = 1; kind <= 2; kind++) {
        int found = 0;
        for (int i = 1; i < n; i++) {
            Section *s = &sections[i];
            if (s->kind != kind) continue;
            found++;
            if (s->number != found)
                fail(c, s->line, "expected [%s%d], got %s", KINDS[kind], found, s->title);
        }
        if (found != counts[kind - 1])
            fail(c, count_line[kind - 1], "%s=%lld but the text has %d [%sN] sections",
                 count_keys[kind - 1], counts[kind - 1], found, KINDS[kind]);
        Var *vars = alloc(c, (size_t)(found + 1) * sizeof(Var));
        int k = 0;
        for (int i = 1; i < n; i++)
            if (sections[i].kind == kind) {
                fis_variable(c, &sections[i], &vars[k]);
                validate_variable(c, &vars[k], kind == 1 ? "input" : "output");
                k++;
            }
        if (kind == 1) { m->in = vars; m->n_in = found; m->in_line = count_line[0]; }
        else { m->out = vars; m->n_out = found; m->out_line = count_line[1]; }
    }
    Section *rules = NULL;
    int n_rules_sections = 0;
    for (int i = 1; i < n; i++)
        if (sections[i].kind == 3) {
            n_rules_sections++;
            if (n_rules_sections == 2)
                fail(c, sections[i].line, "expected one [Rules] section, got more");
            rules = &sections[i];
        }
    if (!rules) fail(c, last_line, "expected one [Rules] section, got 0");
    m->rules_line = rules->line;
    KeyValue *nr = section_value(sys, "NumRules");
    if (nr && fis_integer(c, nr->line, nr->value, "NumRules") != rules->n_rules)
        fail(c, nr->line, "NumRules=%s but [Rules] has %d rule lines", nr->value, rules->n_rules);
    m->n_rules = rules->n_rules;
    m->rules = alloc(c, (size_t)(rules->n_rules + 1) * sizeof(Rule));
    for (int r = 0; r < rules->n_rules; r++)
        fis_rule(c, r + 1, rules->rule_lines[r], rules->rules[r], m, &m->rules[r]);
}

int fzs_read_fis(fzs_estimator *e, const char *text, size_t len, const char *origin,
                 char *err, size_t err_size) {
    Ctx c;
    begin(&c, e, origin, err, err_size);
    volatile int failed = setjmp(c.jump);
    if (!failed) {
        check_text(&c, text, len);
        Model m;
        memset(&m, 0, sizeof m);
        model_from_fis(&c, text, len, origin ? origin : "Untitled", &m);
        finish(&c, &m, e);
    }
    return end(&c, e, failed);
}

/* --- files, the built-in systems, evaluation ------------------------------------------- */

static int is_fis(const char *path) {
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const char *dot = strrchr(base, '.');
    if (!dot || dot == base) return 0;
    const char *s = ".fis";
    for (int i = 0; i < 5; i++) {
        char ch = dot[i];
        if (ch >= 'A' && ch <= 'Z') ch = (char)(ch + 32);
        if (ch != s[i]) return 0;
    }
    return 1;
}

/* "PATH: cannot read: " and Python's str(OSError): "[Errno 2] No such file or directory:
 * 'PATH'" (the path as repr(str)) */
static void os_error(char *err, size_t err_size, const char *path, int code) {
    if (!err || !err_size) return;
    size_t n = strlen(path);
    char *r = malloc(4 * n + 3);
    if (!r) { snprintf(err, err_size, "%s: cannot read: %s", path, strerror(code)); return; }
    int single = strchr(path, '\'') == NULL || strchr(path, '"') != NULL;
    char q = single ? '\'' : '"', *o = r;
    *o++ = q;
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if (*p == '\\' || *p == (unsigned char)q) { *o++ = '\\'; *o++ = (char)*p; }
        else if (*p == '\n') { *o++ = '\\'; *o++ = 'n'; }
        else if (*p == '\r') { *o++ = '\\'; *o++ = 'r'; }
        else if (*p == '\t') { *o++ = '\\'; *o++ = 't'; }
        else if (*p < 0x20 || *p == 0x7f) o += sprintf(o, "\\x%02x", *p);
        else *o++ = (char)*p;
    }
    *o++ = q;
    *o = 0;
    snprintf(err, err_size, "%s: cannot read: [Errno %d] %s: %s", path, code, strerror(code), r);
    free(r);
}

int fzs_read_file(fzs_estimator *e, const char *path, char *err, size_t err_size) {
    memset(e, 0, sizeof *e);
    FILE *f = fopen(path, "rb");
    char *text = NULL;
    size_t len = 0, cap = 0;
    if (f) {
        for (;;) {
            if (len == cap) {
                cap = cap ? 2 * cap : 65536;
                char *more = realloc(text, cap);
                if (!more) { free(text); fclose(f); if (err && err_size) snprintf(err, err_size, "%s: out of memory", path); return FZS_NO_MEMORY; }
                text = more;
            }
            size_t got = fread(text + len, 1, cap - len, f);
            len += got;
            if (got == 0) break;
        }
        int bad = ferror(f);
        int saved = errno;
        fclose(f);
        if (bad) {
            free(text);
            os_error(err, err_size, path, saved);
            return FZS_ERROR;
        }
    } else {
        os_error(err, err_size, path, errno);
        return FZS_ERROR;
    }
    int rc = is_fis(path) ? fzs_read_fis(e, text ? text : "", len, path, err, err_size)
                          : fzs_read_json(e, text ? text : "", len, path, err, err_size);
    free(text);
    return rc;
}

int fzs_load_file(fzs_estimator *e, const char *path, char *err, size_t err_size) {
    int rc = fzs_read_file(e, path, err, err_size);
    if (rc != FZS_OK) return rc;
    if (e->structure == FZS_NOT_IN) {
        if (err && err_size) snprintf(err, err_size, "%s", e->not_in_reason);
        fzs_free(e);
        return FZS_ERROR;
    }
    return FZS_OK;
}

int fzs_load_builtin(fzs_estimator *e, int structure, char *err, size_t err_size) {
    int rc;
    if (structure == FZS_DIAGONAL)
        rc = fzs_read_json(e, fzs_builtin_diagonal_json, fzs_builtin_diagonal_json_size,
                           "built-in in_diagonal.fuzzy.json", err, err_size);
    else if (structure == FZS_FULL)
        rc = fzs_read_json(e, fzs_builtin_full_json, fzs_builtin_full_json_size,
                           "built-in in_full.fuzzy.json", err, err_size);
    else {
        memset(e, 0, sizeof *e);
        if (err && err_size) snprintf(err, err_size, "no built-in system of structure %d",
                                      structure);
        return FZS_ERROR;
    }
    if (rc == FZS_OK && e->structure != structure) {
        if (err && err_size) snprintf(err, err_size, "built-in system: %s", e->not_in_reason);
        fzs_free(e);
        return FZS_ERROR;
    }
    return rc;
}

void fzs_inertia(const fzs_estimator *e, const double q[3], double inertia[6], void *work) {
    double y[FZ_MAX_VARIABLES];
    fz_evaluate(&e->system, q, y, work);
    if (e->structure == FZS_DIAGONAL) {
        inertia[0] = y[e->order[0]]; inertia[1] = 0.0; inertia[2] = 0.0;
        inertia[3] = y[e->order[1]]; inertia[4] = 0.0; inertia[5] = y[e->order[2]];
    } else {
        for (int k = 0; k < 6; k++) inertia[k] = y[e->order[k]];
    }
}

void fzs_free(fzs_estimator *e) {
    fz_system_free(&e->system);
    memset(e, 0, sizeof *e);
}
