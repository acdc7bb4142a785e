/* The stepping kernel: runs fixed communication steps of an instantiated co-simulation plan in C.

   Generic master code: it knows FMI functions, value references and store slots, never a model. Python
   (cosim/kernel.py) fills the tables below from the exchange (cosim/exchange.py) and hands the kernel
   segments of ticks between events, progress updates and signal-chunk boundaries. Per tick n, exactly as
   the Python loop (cosim/master.py _loop): copy the input signals of tick n into the store, record the row
   of tick n and check it (abort bound, non-finite), then step every slave from t = t0 + n h in plan order.

   Order-1 input derivatives follow cosim/interpolation.py: the first slave's set starts the macro step (the
   store is snapshotted, the previous snapshot kept), each receiver sets its inputs, then (for 'stepped' inputs)
   their values at the step's start, then its input derivatives; a source's output derivatives are read after
   its outputs. The slopes of input signals are precomputed by Python per tick (a second chunk).

   A multi-rate or sampled plan (cosim/rates.py) has a schedule: tick n runs entry n mod its hyperperiod, a
   list of set, step and get calls, each slave stepping with its own step (step_scheduled).
   A Model Exchange partition is a slave of its own kind (PARTITION_SLAVE): its step, cosim/me_kernel.c me_step,
   integrates its instances over the step in C and reads their recorded variables on recorded steps.

   Only Real (FMI 2) / Float64 (FMI 3) inputs and outputs are handled; Python falls back for other types.
   Arithmetic matches numpy's separately rounded multiply and add (built with -ffp-contract=off). */
#define _POSIX_C_SOURCE 199309L   /* clock_gettime */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

typedef int (*fmi2_set_t)(void *, const unsigned int *, size_t, const double *);
typedef int (*fmi2_get_t)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi2_step_t)(void *, double, double, int);
typedef int (*fmi3_set_t)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*fmi3_get_t)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*fmi2_set_der_t)(void *, const unsigned int *, size_t, const int *, const double *);
typedef int (*fmi2_get_der_t)(void *, const unsigned int *, size_t, const int *, double *);
typedef int (*fmi3_get_der_t)(void *, const uint32_t *, size_t, const int32_t *, double *, size_t);
typedef int (*fmi3_step_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*partition_step_t)(void *, double, double, int);   /* cosim/me_kernel.c me_step */

enum { CALL_SET = 0, CALL_STEP = 1, CALL_GET = 2 };
enum { SEGMENT_DONE = 0, RUN_DONE = 1, FMI_FAILED = 2, ABORTED = 3 };
enum { SLOPE_SIGNAL = 0, SLOPE_STEPPED = 1, SLOPE_OWN = 2, SLOPE_LAST_TWO = 3 };   /* interpolation.py kinds */
#define TERMINATED 100   /* pseudo status: an FMI 3 FMU asked to terminate (cosim.instance.TERMINATED) */
#define EARLY_RETURN 101 /* pseudo status: an FMI 3 FMU returned early (cosim.instance.EARLY_RETURN) */
#define PARTITION_SLAVE 0 /* Slave.version of the Model Exchange partition: step is me_step, handle its state */

/* One slave. The input table is one row per input: value reference, store slot, scale, offset. The derivative
   table is one row per input with a derivative: its kind and its row in the input table. */
typedef struct {
    int version;                 /* 2 or 3, or PARTITION_SLAVE (no inputs or outputs of its own: me_step sets and
                                    reads its instances, and reads their recorded variables when recording) */
    void *handle;
    void *set, *step, *get;      /* the FMU's own fmi2SetReal/fmi2DoStep/fmi2GetReal (or fmi3 Float64) */
    int64_t n_in;
    const unsigned int *in_vr;
    const intptr_t *in_src;      /* the exchange's arrays: events rewrite them in place */
    const double *in_scale, *in_offset;
    int convert;                 /* multiply and add (as the Python setter decides once per group) */
    double *in_buf;              /* n_in values */
    int64_t n_wired, n_read;     /* outputs read every step (a prefix) / on recorded steps */
    const unsigned int *out_vr;
    int64_t out_first;           /* store slot of the first read output */
    /* order-1 input derivatives (an FMI 2 receiver) */
    void *set_der;               /* fmi2SetRealInputDerivatives */
    int64_t n_der;
    const unsigned int *der_vr;
    const int *der_order;        /* all 1 */
    const int64_t *der_kind, *der_entry, *der_column;   /* kind, input-table row, slope-chunk column (signals) */
    double *der_buf;
    int64_t n_stepped;           /* 'stepped' inputs: their values are set again from the step's start */
    const int64_t *stepped;      /* rows of the derivative table */
    const unsigned int *stepped_vr;
    double *stepped_buf;
    /* output derivatives read for other slaves (a source) */
    void *get_der;               /* fmi2GetRealOutputDerivatives / fmi3GetOutputDerivatives */
    int64_t n_rate;
    const unsigned int *rate_vr;
    const int *rate_order;       /* all 1 */
    const int64_t *rate_slot;    /* store slot of each output: its rate goes to rates[slot] */
    double *rate_buf;
} Slave;

/* The schedule of a multi-rate or sampled plan (cosim/rates.py Schedule): the calls of tick n are those of entry
   n mod hyperperiod, first[e] .. first[e + 1] - 1. Call i: its kind (CALL_SET, CALL_STEP, CALL_GET), the slave
   whose tables it uses (a component that sets the inputs of a late step in two parts has a second slave entry
   after the plan's, holding the inputs set at the start), the slave a failure names (owner), and for a step the
   ticks back to the start of the step it takes. Per slave entry: its step and its period in ticks (a get reads
   every recorded variable when a recorded tick comes before its next get). */
typedef struct {
    int64_t hyperperiod;
    const int64_t *first;
    const int64_t *kind, *slave, *owner, *back;
    const double *size;
    const int64_t *span;
} Schedule;

typedef struct {
    int64_t n_slaves;
    Slave *slaves;               /* in plan order (then a schedule's extra entries) */
    int jacobi;                  /* 1: set all, step all, get all; 0: Gauss-Seidel, per slave set, step, get */
    double *store;
    double t0, h;
    int64_t steps, every;
    int64_t n_cols;              /* recorded columns, time included */
    const intptr_t *rec_src;
    const double *rec_scale, *rec_offset;
    double *rows;                /* the Recorder's rows, n_cols each */
    int64_t row, next_row;       /* next row to write; next tick to record (-1 after the last) */
    double bound;                /* largest allowed magnitude of a recorded value */
    int64_t n_sig, sig_first;    /* input signals: count and first store slot */
    const double *chunk;         /* signal values, rows = ticks from chunk_first */
    int64_t chunk_first;
    /* input derivatives */
    int derivatives;             /* 1: the first slave's set snapshots the store (cosim.interpolation begin) */
    int first;                   /* no macro step has started yet */
    int64_t n_store;
    double *snapshot, *previous; /* the store at the start of this macro step and of the previous one */
    double *rates;               /* the sources' output derivatives, by store slot */
    const int8_t *constant;      /* per store slot: an input overridden by an event (slope 0) */
    const double *slopes;        /* input signals' slopes, rows = ticks from chunk_first */
    int64_t n_slopes;
    /* outcome of the last call */
    int64_t fail_slave, fail_call, fail_status, fail_column;
    double last_time;            /* lastSuccessfulTime of an FMI 3 doStep that ended the simulation */
    double last_h, t_stop;       /* the last step's size and the stop time (a stop off the step grid) */
    const Schedule *schedule;    /* NULL: every slave steps every tick (step_all) */
} Plan;

static int set_inputs(Slave *s, const double *store) {
    if (s->n_in == 0) return 0;
    for (int64_t i = 0; i < s->n_in; i++) {
        double v = store[s->in_src[i]];
        if (s->convert) {
            v = v * s->in_scale[i];
            v = v + s->in_offset[i];
        }
        s->in_buf[i] = v;
    }
    if (s->version == 2) return ((fmi2_set_t)s->set)(s->handle, s->in_vr, (size_t)s->n_in, s->in_buf);
    return ((fmi3_set_t)s->set)(s->handle, s->in_vr, (size_t)s->n_in, s->in_buf, (size_t)s->n_in);
}

static void begin_step(Plan *p) {
    double *swap = p->previous;
    p->previous = p->snapshot;
    p->snapshot = swap;
    for (int64_t j = 0; j < p->n_store; j++) p->snapshot[j] = p->store[j];
    if (p->first) {
        for (int64_t j = 0; j < p->n_store; j++) p->previous[j] = p->store[j];
        p->first = 0;
    }
}

/* The input derivatives of tick n, as DerivativeExchange's set_rates. */
static int set_derivatives(Plan *p, Slave *s, int64_t n) {
    const double *store = p->store, *snap = p->snapshot, *prev = p->previous;
    double h = p->h;
    for (int64_t i = 0; i < s->n_der; i++) {
        int64_t e = s->der_entry[i];
        intptr_t src = s->in_src[e];
        double k = s->in_scale[e], r;
        if (p->constant[src]) r = 0.0;
        else if (s->der_kind[i] == SLOPE_SIGNAL) r = p->slopes[(n - p->chunk_first) * p->n_slopes + s->der_column[i]];
        else if (s->der_kind[i] == SLOPE_STEPPED) { r = k * (store[src] - snap[src]); r = r / h; }
        else if (s->der_kind[i] == SLOPE_OWN) r = k * p->rates[src];
        else { r = k * (snap[src] - prev[src]); r = r / h; }
        s->der_buf[i] = r;
    }
    if (s->n_stepped) {
        for (int64_t m = 0; m < s->n_stepped; m++) {
            int64_t e = s->der_entry[s->stepped[m]];
            double v = snap[s->in_src[e]] * s->in_scale[e];
            s->stepped_buf[m] = v + s->in_offset[e];
        }
        int status = ((fmi2_set_t)s->set)(s->handle, s->stepped_vr, (size_t)s->n_stepped, s->stepped_buf);
        if (status > 1) return status;
    }
    return ((fmi2_set_der_t)s->set_der)(s->handle, s->der_vr, (size_t)s->n_der, s->der_order, s->der_buf);
}

static int get_rates(Plan *p, Slave *s) {
    int status;
    if (s->version == 2)
        status = ((fmi2_get_der_t)s->get_der)(s->handle, s->rate_vr, (size_t)s->n_rate, s->rate_order, s->rate_buf);
    else
        status = ((fmi3_get_der_t)s->get_der)(s->handle, s->rate_vr, (size_t)s->n_rate, (const int32_t *)s->rate_order,
                                               s->rate_buf, (size_t)s->n_rate);
    for (int64_t i = 0; i < s->n_rate; i++) p->rates[s->rate_slot[i]] = s->rate_buf[i];
    return status;
}

/* A slave's set (the macro step's start for the first), as the chained Python setters: every call, worst status. */
static int set_slave(Plan *p, int64_t k, int64_t n) {
    Slave *s = &p->slaves[k];
    if (k == 0 && p->derivatives) begin_step(p);
    int status = set_inputs(s, p->store);
    if (s->n_der) {
        int more = set_derivatives(p, s, n);
        if (more > status) status = more;
    }
    return status;
}

static int do_step(Slave *s, double t, double h, double *last, int recording) {
    if (s->version == 2) return ((fmi2_step_t)s->step)(s->handle, t, h, 1);
    if (s->version == PARTITION_SLAVE) return ((partition_step_t)s->step)(s->handle, t, h, recording);
    bool event = false, terminate = false, early = false;
    int status = ((fmi3_step_t)s->step)(s->handle, t, h, true, &event, &terminate, &early, last);
    if (terminate && status <= 2) return TERMINATED;   /* an FMU that ends the simulation may also say discard */
    return (early && status <= 1) ? EARLY_RETURN : status;
}

static int get_outputs(Slave *s, double *store, int recording) {
    int64_t n = recording ? s->n_read : s->n_wired;
    if (n == 0) return 0;
    double *out = store + s->out_first;
    if (s->version == 2) return ((fmi2_get_t)s->get)(s->handle, s->out_vr, (size_t)n, out);
    return ((fmi3_get_t)s->get)(s->handle, s->out_vr, (size_t)n, out, (size_t)n);
}

static int get_slave(Plan *p, Slave *s, int recording) {
    int status = get_outputs(s, p->store, recording);
    if (s->n_rate) {
        int more = get_rates(p, s);
        if (more > status) status = more;
    }
    return status;
}

static int failed(Plan *p, int64_t slave, int64_t call, int status) {
    p->fail_slave = slave;
    p->fail_call = call;
    p->fail_status = status;
    return FMI_FAILED;
}

static int step_all(Plan *p, int64_t n, double t, int recording) {
    int status;
    double h = n == p->steps - 1 ? p->last_h : p->h;
    if (p->jacobi) {
        for (int64_t k = 0; k < p->n_slaves; k++)
            if ((status = set_slave(p, k, n)) > 1) return failed(p, k, CALL_SET, status);
        for (int64_t k = 0; k < p->n_slaves; k++)
            if ((status = do_step(&p->slaves[k], t, h, &p->last_time, recording)) > 1)
                return failed(p, k, CALL_STEP, status);
        for (int64_t k = 0; k < p->n_slaves; k++)
            if ((status = get_slave(p, &p->slaves[k], recording)) > 1) return failed(p, k, CALL_GET, status);
        return SEGMENT_DONE;
    }
    for (int64_t k = 0; k < p->n_slaves; k++) {
        Slave *s = &p->slaves[k];
        if ((status = set_slave(p, k, n)) > 1) return failed(p, k, CALL_SET, status);
        if ((status = do_step(s, t, h, &p->last_time, recording)) > 1) return failed(p, k, CALL_STEP, status);
        if ((status = get_slave(p, s, recording)) > 1) return failed(p, k, CALL_GET, status);
    }
    return SEGMENT_DONE;
}

/* Tick n of a scheduled plan, as cosim.algorithms.Scheduled. A late step starts `back` ticks before t. */
static int step_scheduled(Plan *p, int64_t n, double t) {
    const Schedule *r = p->schedule;
    int64_t entry = n % r->hyperperiod, end = n + 1;
    for (int64_t i = r->first[entry]; i < r->first[entry + 1]; i++) {
        int64_t k = r->slave[i];
        Slave *s = &p->slaves[k];
        int status;
        if (r->kind[i] == CALL_SET) status = set_inputs(s, p->store);
        else if (r->kind[i] == CALL_STEP)
            status = do_step(s, r->back[i] ? p->t0 + (double)(n - r->back[i]) * p->h : t, r->size[k], &p->last_time,
                             p->next_row >= 0 && p->next_row - end < r->span[k]);
        else status = get_outputs(s, p->store, p->next_row >= 0 && p->next_row - end < r->span[k]);
        if (status > 1) return failed(p, r->owner[i], r->kind[i], status);
    }
    return SEGMENT_DONE;
}

/* Record the row of tick n at time t; ABORTED (fail_column set) when a value breaks the bound. */
static int record(Plan *p, int64_t n, double t) {
    double *store = p->store, *row = p->rows + p->row * p->n_cols;
    store[0] = t;
    for (int64_t j = 0; j < p->n_cols; j++) {
        double v = store[p->rec_src[j]] * p->rec_scale[j];
        row[j] = v + p->rec_offset[j];
    }
    p->row++;
    if (n == p->steps) p->next_row = -1;
    else p->next_row = (n + p->every < p->steps) ? n + p->every : p->steps;
    for (int64_t j = 1; j < p->n_cols; j++)
        if (!(fabs(row[j]) <= p->bound)) {   /* false for nan and inf too */
            p->fail_column = j - 1;
            return ABORTED;
        }
    return SEGMENT_DONE;
}

#ifndef KERNEL_SOURCE_HASH
#define KERNEL_SOURCE_HASH "unknown"
#endif

/* The hash of the kernel.c this library was compiled from: Python refuses a library built from another one. */
EXPORT const char *kernel_source_hash(void) { return KERNEL_SOURCE_HASH; }

/* Run ticks first .. end - 1; the run ends after the row of tick `last` (the last tick, or the one a stop request
   was seen at). *reached is the tick where it stopped (end, last, or the failed one). */
EXPORT int kernel_run(Plan *p, int64_t first, int64_t end, int64_t last, int64_t *reached) {
    for (int64_t n = first; n < end; n++) {
        double t = n == p->steps ? p->t_stop : p->t0 + (double)n * p->h;
        *reached = n;
        if (p->n_sig) {
            const double *values = p->chunk + (n - p->chunk_first) * p->n_sig;
            for (int64_t j = 0; j < p->n_sig; j++) p->store[p->sig_first + j] = values[j];
        }
        if (n == p->next_row) {
            int outcome = record(p, n, t);
            if (outcome != SEGMENT_DONE) return outcome;
        }
        if (n == last) return RUN_DONE;
        int outcome = p->schedule ? step_scheduled(p, n, t) : step_all(p, n, t, n + 1 == p->next_row);
        if (outcome != SEGMENT_DONE) return outcome;
    }
    *reached = end;
    return SEGMENT_DONE;
}

static double seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* One tick of the C floor of a scheduled plan: its schedule's calls, inputs copied from their store slots. */
static void floor_scheduled(Plan *p, int64_t n, double t) {
    const Schedule *r = p->schedule;
    int64_t entry = n % r->hyperperiod, end = n + 1;
    int64_t next_row = (end + p->every - 1) / p->every * p->every;
    if (next_row > p->steps) next_row = p->steps;
    if (p->n_sig) {
        const double *values = p->chunk + (n - p->chunk_first) * p->n_sig;
        for (int64_t j = 0; j < p->n_sig; j++) p->store[p->sig_first + j] = values[j];
    }
    for (int64_t i = r->first[entry]; i < r->first[entry + 1]; i++) {
        int64_t k = r->slave[i];
        Slave *s = &p->slaves[k];
        if (r->kind[i] == CALL_SET) {
            if (!s->n_in) continue;
            for (int64_t j = 0; j < s->n_in; j++) s->in_buf[j] = p->store[s->in_src[j]];
            if (s->version == 2) ((fmi2_set_t)s->set)(s->handle, s->in_vr, (size_t)s->n_in, s->in_buf);
            else ((fmi3_set_t)s->set)(s->handle, s->in_vr, (size_t)s->n_in, s->in_buf, (size_t)s->n_in);
        } else if (r->kind[i] == CALL_STEP) {
            do_step(s, r->back[i] ? p->t0 + (double)(n - r->back[i]) * p->h : t, r->size[k], &p->last_time, 0);
        } else {
            get_outputs(s, p->store, next_row - end < r->span[k]);
        }
    }
}

/* The C floor: `count` steps from tick `first` of the same FMI calls in plan order, with the same data flow at
   its barest: the input signals of each tick are copied into the store from the chunk, each input is copied
   from its store slot (no unit conversion), and each slave sets, steps and gets (all read variables on the
   steps that end on a recorded tick, as kernel_run does, else the connected ones); input derivatives are
   computed and set as in kernel_run (so the FMUs see the same slopes) and sources read their output
   derivatives; no recording, no checks. A scheduled plan makes its schedule's calls (floor_scheduled).
   Returns the seconds taken. */
EXPORT double kernel_floor(Plan *p, int64_t first, int64_t count) {
    double begin = seconds();
    for (int64_t n = first; n < first + count; n++) {
        double t = p->t0 + (double)n * p->h;
        if (p->schedule) {
            floor_scheduled(p, n, t);
            continue;
        }
        int recording = (n + 1) % p->every == 0 || n + 1 >= p->steps;
        if (p->n_sig) {
            const double *values = p->chunk + (n - p->chunk_first) * p->n_sig;
            for (int64_t j = 0; j < p->n_sig; j++) p->store[p->sig_first + j] = values[j];
        }
        for (int64_t k = 0; k < p->n_slaves; k++) {
            Slave *s = &p->slaves[k];
            if (k == 0 && p->derivatives) begin_step(p);
            if (s->n_in) {
                for (int64_t i = 0; i < s->n_in; i++) s->in_buf[i] = p->store[s->in_src[i]];
                if (s->version == 2) ((fmi2_set_t)s->set)(s->handle, s->in_vr, (size_t)s->n_in, s->in_buf);
                else ((fmi3_set_t)s->set)(s->handle, s->in_vr, (size_t)s->n_in, s->in_buf, (size_t)s->n_in);
            }
            if (s->n_der) set_derivatives(p, s, n);
            do_step(s, t, p->h, &p->last_time, recording);
            get_slave(p, s, recording);
        }
    }
    return seconds() - begin;
}

/* Bare doStep of one instance, `count` steps from t0 (the bench's per-FMU figure); returns the seconds taken,
   or -1 when a step fails. */
EXPORT double kernel_dosteps(int version, void *handle, void *step, double t0, double h, int64_t count) {
    Slave s = {0};
    s.version = version;
    s.handle = handle;
    s.step = step;
    double last = 0.0;
    double begin = seconds();
    for (int64_t n = 0; n < count; n++)
        if (do_step(&s, t0 + (double)n * h, h, &last, 0) > 1) return -1.0;
    return seconds() - begin;
}
