/* Input signals at a time, with the operations of cosim/signals.py in the same order; included by me_kernel.c. */
#ifndef COSIM_ME_SIGNALS_H
#define COSIM_ME_SIGNALS_H
#include <math.h>
#include <stdint.h>

#define PI 3.141592653589793   /* math.pi */

/* input signal kinds (cosim/me_kernel.py SIGNAL_KINDS; the functions of cosim/signals.py) */
enum { SIG_CONSTANT = 0, SIG_STEP, SIG_RAMP, SIG_SINE, SIG_CHIRP, SIG_DRIVER_PROFILE, SIG_TABLE_LINEAR,
       SIG_TABLE_HOLD };

typedef struct {
    int64_t kind;
    double a[6];                 /* the parameters, in the order of the signal function's signature */
    int64_t n;                   /* table: points */
    const double *times, *values;
    int convert;                 /* a unit conversion wraps the signal: scale * s(t) + offset */
    double scale, offset;
    int64_t slot;                /* store slot */
} Signal;

static double clip01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }

static double table(const Signal *s, double t) {
    const double *xs = s->times, *ys = s->values;
    int64_t n = s->n;
    if (s->kind == SIG_TABLE_HOLD) {   /* clip(searchsorted(times, t, side='right') - 1, 0, n - 1) */
        int64_t lo = 0, hi = n;
        while (lo < hi) {
            int64_t mid = lo + (hi - lo) / 2;
            if (xs[mid] <= t) lo = mid + 1; else hi = mid;
        }
        int64_t i = lo - 1;
        return ys[i < 0 ? 0 : (i > n - 1 ? n - 1 : i)];
    }
    /* numpy.interp: end values held outside, exact at the points */
    if (isnan(t)) return t;
    if (t < xs[0]) return ys[0];
    if (t > xs[n - 1]) return ys[n - 1];
    if (t == xs[n - 1]) return ys[n - 1];
    int64_t lo = 0, hi = n - 1;   /* xs[lo] <= t < xs[hi] */
    while (hi - lo > 1) {
        int64_t mid = lo + (hi - lo) / 2;
        if (xs[mid] <= t) lo = mid; else hi = mid;
    }
    if (t == xs[lo]) return ys[lo];
    double slope = (ys[lo + 1] - ys[lo]) / (xs[lo + 1] - xs[lo]);
    double y = slope * (t - xs[lo]) + ys[lo];
    if (isnan(y)) {
        y = slope * (t - xs[lo + 1]) + ys[lo + 1];
        if (isnan(y) && ys[lo] == ys[lo + 1]) y = ys[lo];
    }
    return y;
}

static double signal_at(const Signal *s, double t) {
    const double *a = s->a;
    double y;
    switch (s->kind) {
    case SIG_CONSTANT:   /* value */
        y = a[0];
        break;
    case SIG_STEP:       /* height, start_time, offset */
        y = a[2] + (t >= a[1] ? a[0] : 0.0);
        break;
    case SIG_RAMP: {     /* height, duration, start_time, offset */
        if (a[1] <= 0.0) { y = a[3] + (t >= a[2] ? a[0] : 0.0); break; }
        y = a[3] + a[0] * clip01((t - a[2]) / a[1]);
        break;
    }
    case SIG_SINE: {     /* amplitude, freq, phase, start_time, offset */
        double tau = t - a[3];
        y = a[4] + (tau >= 0.0 ? a[0] * sin(2.0 * PI * a[1] * tau + a[2]) : 0.0);
        break;
    }
    case SIG_CHIRP: {    /* amplitude, f0, f1, duration, start_time, offset */
        double tau = t - a[4];
        double phase = 2.0 * PI * (a[1] * tau + (a[2] - a[1]) * tau * tau / (2.0 * a[3]));
        y = a[5] + ((tau >= 0.0 && tau <= a[3]) ? a[0] * sin(phase) : 0.0);
        break;
    }
    case SIG_DRIVER_PROFILE: {   /* amplitude, t_release */
        double v = a[0] * (1.0 - exp(-t / 0.3)) * (cos(2.0 * PI * 0.25 * t) + 0.3 * sin(2.0 * PI * 0.75 * t));
        y = t < a[1] ? v : 0.0;
        break;
    }
    default:
        y = table(s, t);
    }
    if (s->convert) {
        y = s->scale * y;
        y = y + s->offset;
    }
    return y;
}

#endif
