/* controller/trajectory.py in plain C99: see trajectory.h. Every expression below is the
 * Python one with its evaluation order made explicit (Python's a * b * c is (a * b) * c;
 * x ** n is py_pow(x, n), libm's pow as CPython's float power calls it). */
#include "trajectory.h"

#include <math.h>
#include <stdio.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846  /* math.pi */
#endif

/* x ** y as CPython computes it: libm's pow. The exponent goes through a volatile so that the
 * compiler cannot fold pow(x, 2.0) into x * x, which is not always libm's pow(x, 2.0)
 * (measured: (1 - tau) ** 2 at t = 0.0727 s of the default line differs by one ulp). */
static double py_pow(double x, double y)
{
    volatile double e = y;
    return pow(x, e);
}

void traj_circle(traj_shape *tr, double cx, double cy, double radius, double speed)
{
    *tr = (traj_shape){0};
    tr->shape = TRAJ_CIRCLE;
    tr->center[0] = cx;
    tr->center[1] = cy;
    tr->radius = radius;
    tr->speed = speed;
}

void traj_line(traj_shape *tr, double x0, double y0, double x1, double y1, double duration)
{
    *tr = (traj_shape){0};
    tr->shape = TRAJ_LINE;
    tr->start[0] = x0;
    tr->start[1] = y0;
    tr->end[0] = x1;
    tr->end[1] = y1;
    tr->duration = duration;
}

void traj_figure8(traj_shape *tr, double cx, double cy, double half_width, double half_height,
                  double period)
{
    *tr = (traj_shape){0};
    tr->shape = TRAJ_FIGURE8;
    tr->center[0] = cx;
    tr->center[1] = cy;
    tr->half_width = half_width;
    tr->half_height = half_height;
    tr->period = period;
}

static int all_finite(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

int traj_check(const traj_shape *tr, char *err, size_t size)
{
    switch (tr->shape) {
    case TRAJ_CIRCLE:
        if (!(tr->radius > 0 && isfinite(tr->speed))) {
            snprintf(err, size, "circle needs radius > 0 and a finite speed, got radius = %.17g"
                     " m, speed = %.17g m/s", tr->radius, tr->speed);
            return -1;
        }
        if (!(all_finite(tr->center, 2) && isfinite(tr->radius))) {
            snprintf(err, size, "circle: center (%.17g, %.17g) m and radius %.17g m must be "
                     "finite", tr->center[0], tr->center[1], tr->radius);
            return -1;
        }
        return 0;
    case TRAJ_LINE:
        if (!(tr->duration > 0)) {
            snprintf(err, size, "line duration must be > 0, got %.17g s", tr->duration);
            return -1;
        }
        if (!(all_finite(tr->start, 2) && all_finite(tr->end, 2) && isfinite(tr->duration))) {
            snprintf(err, size, "line: start (%.17g, %.17g) m, end (%.17g, %.17g) m and "
                     "duration %.17g s must be finite", tr->start[0], tr->start[1],
                     tr->end[0], tr->end[1], tr->duration);
            return -1;
        }
        return 0;
    case TRAJ_FIGURE8:
        if (!(tr->period > 0 && isfinite(tr->period))) {
            snprintf(err, size, "figure8 period must be > 0 and finite, got %.17g s",
                     tr->period);
            return -1;
        }
        if (!(all_finite(tr->center, 2) && isfinite(tr->half_width)
              && isfinite(tr->half_height))) {
            snprintf(err, size, "figure8: center (%.17g, %.17g) m, half width %.17g m and "
                     "half height %.17g m must be finite", tr->center[0], tr->center[1],
                     tr->half_width, tr->half_height);
            return -1;
        }
        return 0;
    default:
        snprintf(err, size, "unknown trajectory shape %d", tr->shape);
        return -1;
    }
}

/* Circle.at */
static void circle_at(const traj_shape *tr, double t, traj_sample *o)
{
    double w = tr->speed / tr->radius;
    double r = tr->radius;
    double c = cos(w * t), s = sin(w * t);
    o->x = tr->center[0] + r * c;
    o->y = tr->center[1] + r * s;
    o->xd = -r * w * s;
    o->yd = r * w * c;
    o->xdd = -r * w * w * c;
    o->ydd = -r * w * w * s;
}

/* Line.at */
static void line_at(const traj_shape *tr, double t, traj_sample *o)
{
    double d = tr->duration;
    double tau = t / d;
    if (0.0 > tau) tau = 0.0;  /* max(t / d, 0.0): the first unless the second is larger */
    if (1.0 < tau) tau = 1.0;  /* min(..., 1.0) */
    double s = py_pow(tau, 3.0) * (10 - 15 * tau + 6 * tau * tau);
    int inside = 0 < tau && tau < 1;
    double sd = inside ? 30 * tau * tau * py_pow(1 - tau, 2.0) / d : 0.0;
    double sdd = inside ? 60 * tau * (1 - tau) * (1 - 2 * tau) / py_pow(d, 2.0) : 0.0;
    double dx = tr->end[0] - tr->start[0], dy = tr->end[1] - tr->start[1];
    o->x = tr->start[0] + s * dx;
    o->y = tr->start[1] + s * dy;
    o->xd = sd * dx;
    o->yd = sd * dy;
    o->xdd = sdd * dx;
    o->ydd = sdd * dy;
}

/* FigureEight.at */
static void figure8_at(const traj_shape *tr, double t, traj_sample *o)
{
    double w = 2 * M_PI / tr->period;
    double a = tr->half_width, b = tr->half_height;
    double s1 = sin(w * t), c1 = cos(w * t);
    double s2 = sin(2 * w * t), c2 = cos(2 * w * t);
    o->x = tr->center[0] + a * s1;
    o->y = tr->center[1] + 0.5 * b * s2;
    o->xd = a * w * c1;
    o->yd = b * w * c2;
    o->xdd = -a * w * w * s1;
    o->ydd = -2 * b * w * w * s2;
}

void traj_at(const traj_shape *tr, double t, traj_sample *out)
{
    switch (tr->shape) {
    case TRAJ_CIRCLE: circle_at(tr, t, out); break;
    case TRAJ_LINE: line_at(tr, t, out); break;
    case TRAJ_FIGURE8: figure8_at(tr, t, out); break;
    default: *out = (traj_sample){NAN, NAN, NAN, NAN, NAN, NAN};
    }
}

double traj_span(const traj_shape *tr)
{
    switch (tr->shape) {
    case TRAJ_CIRCLE: return tr->speed != 0 ? 2 * M_PI * tr->radius / fabs(tr->speed) : 0.0;
    case TRAJ_LINE: return tr->duration;
    case TRAJ_FIGURE8: return tr->period;
    default: return 0.0;
    }
}

/* 0 if the tip at p is reachable with orientation phi; else its wrist distance in *r */
static int out_of_reach(const traj_sample *p, const double l[3], double phi, double *r)
{
    double wx = p->x - l[2] * cos(phi), wy = p->y - l[2] * sin(phi);
    double r2 = wx * wx + wy * wy;
    double cos_q2 = (r2 - l[0] * l[0] - l[1] * l[1]) / (2 * l[0] * l[1]);
    *r = sqrt(r2);
    return !(-1.0 <= cos_q2 && cos_q2 <= 1.0);
}

int traj_reach_check(const traj_shape *tr, const double l[3], double phi, long samples,
                     char *err, size_t size)
{
    if (samples < 1) samples = 1;
    double span = traj_span(tr);  /* one pass covers the path: periodic, or held at its end */
    for (long i = 0; i <= samples; i++) {
        double t = span * (double)i / (double)samples;
        traj_sample p;
        traj_at(tr, t, &p);
        double r = NAN;
        if (!isfinite(p.x) || !isfinite(p.y) || out_of_reach(&p, l, phi, &r)) {
            snprintf(err, size, "the trajectory leaves the workspace: at t = %.6g s the tip "
                     "(%.6g, %.6g) m with phi = %.6g rad is unreachable: the wrist point is "
                     "%.6g m from the base, links 1-2 reach %.6g to %.6g m (total reach "
                     "%.6g m)", t, p.x, p.y, phi, r, fabs(l[0] - l[1]), l[0] + l[1],
                     l[0] + l[1] + l[2]);
            return -1;
        }
        if (span == 0) break;  /* a point */
    }
    return 0;
}
