/* The Model Exchange partition in C: right-hand side, event indicators, input propagation and CVODE.

   Generic master code: it knows FMI Model Exchange functions, value references and store slots, never a model.
   Python (cosim/me_kernel.py) fills the tables below from the partition (cosim/model_exchange.py) and the
   exchange (cosim/exchange.py): per instance its own FMI functions (from the binary fmpy loaded), its continuous
   inputs (value reference, store slot, scale, offset) and its read outputs (value references, first store slot).
   The SUNDIALS functions are those of the libraries fmpy ships and loads (fmpy.sundials), passed by address, so
   no SUNDIALS header is needed: me_sundials.h declares the few types and functions used.

   me_step integrates one communication step exactly as cosim.model_exchange.Partition.step does in Python, with
   the same FMI calls on the same values in the same order, the same solver settings and the same stops; events
   (state, time and step events) call back into Python, which runs the event iteration. me_step has the
   signature of a partition slave of the stepping kernel (cosim/kernel.c), which calls it in plan order.
   Input signals that drive ME inputs are evaluated at the solver's time (me_signals.h), with the operations of
   cosim/signals.py in the same order (glibc's libm, as numpy's float64 loops on this platform; built with
   -ffp-contract=off). The headers are part of this one translation unit: cosim.compiled.Library hashes them
   with this file. */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "me_signals.h"
#include "me_sundials.h"

#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

/* --- FMI ------------------------------------------------------------------------------------------------------ */
typedef int (*set_time_t)(void *, double);
typedef int (*vector_t)(void *, double *, size_t);   /* Set/GetContinuousStates, derivatives, event indicators */
typedef int (*fmi2_completed_t)(void *, int, int *, int *);
typedef int (*fmi3_completed_t)(void *, bool, bool *, bool *);
typedef int (*fmi2_set_t)(void *, const unsigned int *, size_t, const double *);
typedef int (*fmi2_get_t)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi3_set_t)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*fmi3_get_t)(void *, const uint32_t *, size_t, double *, size_t);

/* the call that failed (cosim/me_kernel.py CALLS) */
enum { CALL_TIME = 0, CALL_SET_X, CALL_GET_X, CALL_DX, CALL_Z, CALL_COMPLETED, CALL_SET, CALL_GET };
/* what failed when fail_model < 0 */
enum { FAILED_CALLBACK = -1, FAILED_LOOP = -2, FAILED_SOLVER = -3 };
enum { STEP_OK = 0, STEP_FAILED = 3 };
#define TERMINATED 100   /* cosim.instance.TERMINATED */
#define LOOP_TOLERANCE 1e-12

typedef struct {
    int version;                 /* 2 or 3 */
    void *handle;
    void *set_time, *set_x, *get_x, *get_dx, *get_z, *completed, *set, *get;
    int64_t nx, nz, x_first, z_first;
    int needs_completed;         /* needsCompletedIntegratorStep */
    int64_t n_in;                /* continuous Real/Float64 inputs */
    const unsigned int *in_vr;
    const intptr_t *in_src;      /* the exchange's arrays: events rewrite them in place */
    const double *in_scale, *in_offset;
    int convert;
    double *in_buf;
    int64_t n_wired, n_read;     /* outputs read at every evaluation (a prefix) / when recording */
    const unsigned int *out_vr;
    int64_t out_first;
    int failed;                  /* after an error or fatal status the FMU gets no more calls */
} Model;

typedef struct {
    int64_t n_models;
    Model *models;               /* in feedthrough order */
    double *store;
    int64_t nx, nz;
    int dummy;                   /* no continuous state: one dummy state x = 1, x' = 0 (as fmpy) */
    int64_t loop_iterations;
    int64_t n_loop;              /* connections among the instances: store slots of their sources */
    const intptr_t *loop_slots;
    double *loop_before;
    int64_t n_sig;
    Signal *signals;
    double *saved_signals;
    int64_t n_ext;               /* inputs from outside the partition (CS outputs, constants of events) */
    const intptr_t *ext_slots;
    double *ext_before;
    int held;                    /* CS outputs reach ME inputs: the solver stops at every communication point */
    int discrete;                /* the partition has discrete inputs: a stop at a signal break is an event */
    int64_t n_breaks;
    const double *breaks;        /* sorted */
    double h, t_last, stop, stop_time;   /* plan.step, last full step's start, run.stop, plan.stop_time */
    double time, next_event;
    double terminated_at;
    int64_t terminated_model;    /* the model whose completedIntegratorStep asked to terminate, or -1 */
    int (*event)(double t);      /* Python: the event iteration at t; 0, 1 (an FMU terminated), -1 (failed) */
    /* solver */
    const Sundials *sun;
    double rtol, max_step;
    long max_num_steps;
    void *context, *mem, *matrix, *solver;
    N_Vector y, abstol;
    double *x;                   /* nx (at least 1) */
    /* outcome */
    int64_t fail_model, fail_call, fail_status;
    double fail_time;
    char message[512];
    int64_t rhs_calls, root_calls, points, resets, events;
} Partition;

/* --- FMI calls -------------------------------------------------------------------------------------------------- */
static int failed(Partition *p, int64_t model, int64_t call, int status, double t) {
    if (p->fail_model == INT64_MIN) {   /* the first failure is the one reported */
        p->fail_model = model;
        p->fail_call = call;
        p->fail_status = status;
        p->fail_time = t;
    }
    if (model >= 0) p->models[model].failed = 1;
    return 1;
}

#define CHECK(p, k, call, expr, t)                                                  \
    do {                                                                              \
        if ((p)->models[k].failed) return failed(p, k, call, 3, t);                   \
        int status_ = (expr);                                                         \
        if (status_ > 1) return failed(p, k, call, status_, t);                       \
    } while (0)

static int set_inputs(Model *m, const double *store) {
    for (int64_t i = 0; i < m->n_in; i++) {
        double v = store[m->in_src[i]];
        if (m->convert) {
            v = v * m->in_scale[i];
            v = v + m->in_offset[i];
        }
        m->in_buf[i] = v;
    }
    if (m->version == 2) return ((fmi2_set_t)m->set)(m->handle, m->in_vr, (size_t)m->n_in, m->in_buf);
    return ((fmi3_set_t)m->set)(m->handle, m->in_vr, (size_t)m->n_in, m->in_buf, (size_t)m->n_in);
}

static int get_outputs(Model *m, double *store, int64_t n) {
    double *out = store + m->out_first;
    if (m->version == 2) return ((fmi2_get_t)m->get)(m->handle, m->out_vr, (size_t)n, out);
    return ((fmi3_get_t)m->get)(m->handle, m->out_vr, (size_t)n, out, (size_t)n);
}

/* --- evaluation ----------------------------------------------------------------------------------------------- */
/* Resolve the connections among the instances at t (time and states already set), as Partition.propagate. */
static int propagate(Partition *p, double t) {
    double *store = p->store;
    for (int64_t j = 0; j < p->n_sig; j++) store[p->signals[j].slot] = signal_at(&p->signals[j], t);
    for (int64_t sweep = 0; sweep < p->loop_iterations; sweep++) {
        for (int64_t j = 0; j < p->n_loop; j++) p->loop_before[j] = store[p->loop_slots[j]];
        for (int64_t k = 0; k < p->n_models; k++) {
            Model *m = &p->models[k];
            if (m->n_in) CHECK(p, k, CALL_SET, set_inputs(m, store), t);
            if (m->n_wired) CHECK(p, k, CALL_GET, get_outputs(m, store, m->n_wired), t);
        }
        if (!p->n_loop) return 0;
        if (sweep) {
            int settled = 1;
            for (int64_t j = 0; j < p->n_loop; j++) {
                double after = store[p->loop_slots[j]];
                if (!(fabs(after - p->loop_before[j]) <= LOOP_TOLERANCE * (1.0 + fabs(after)))) settled = 0;
            }
            if (settled) return 0;
        }
    }
    return failed(p, FAILED_LOOP, 0, 3, t);
}

/* Set time and states of every instance and resolve the connections (Partition.set_point). */
static int set_point(Partition *p, double t, double *x) {
    p->points++;
    for (int64_t k = 0; k < p->n_models; k++) {
        Model *m = &p->models[k];
        CHECK(p, k, CALL_TIME, ((set_time_t)m->set_time)(m->handle, t), t);
        if (m->nx) CHECK(p, k, CALL_SET_X, ((vector_t)m->set_x)(m->handle, x + m->x_first, (size_t)m->nx), t);
    }
    return propagate(p, t);
}

/* The instances' states into x (Partition.states). */
static int get_states(Partition *p, double *x, double t) {
    for (int64_t k = 0; k < p->n_models; k++) {
        Model *m = &p->models[k];
        if (m->nx) CHECK(p, k, CALL_GET_X, ((vector_t)m->get_x)(m->handle, x + m->x_first, (size_t)m->nx), t);
    }
    return 0;
}

static int rhs(double t, N_Vector y, N_Vector ydot, void *data) {
    Partition *p = data;
    double *dx = p->sun->vector_data(ydot);
    p->rhs_calls++;
    if (p->dummy) {   /* fmpy's discrete case: no FMI call */
        dx[0] = 0.0;
        return 0;
    }
    if (set_point(p, t, p->sun->vector_data(y))) return -1;
    for (int64_t k = 0; k < p->n_models; k++) {
        Model *m = &p->models[k];
        if (m->nx) {
            int status_;
            if (m->failed) { failed(p, k, CALL_DX, 3, t); return -1; }
            status_ = ((vector_t)m->get_dx)(m->handle, dx + m->x_first, (size_t)m->nx);
            if (status_ > 1) { failed(p, k, CALL_DX, status_, t); return -1; }
        }
    }
    return 0;
}

static int indicators(double t, N_Vector y, double *z, void *data) {
    Partition *p = data;
    p->root_calls++;
    if (set_point(p, t, p->dummy ? p->x : p->sun->vector_data(y))) return -1;
    for (int64_t k = 0; k < p->n_models; k++) {
        Model *m = &p->models[k];
        if (m->nz) {
            int status_;
            if (m->failed) { failed(p, k, CALL_Z, 3, t); return -1; }
            status_ = ((vector_t)m->get_z)(m->handle, z + m->z_first, (size_t)m->nz);
            if (status_ > 1) { failed(p, k, CALL_Z, status_, t); return -1; }
        }
    }
    return 0;
}

static void error_handler(int line, const char *func, const char *file, const char *msg, int code, void *data,
                          void *context) {
    (void)line;
    (void)context;
    Partition *p = data;
    snprintf(p->message, sizeof p->message, "CVode error (code %d) in module %s, function %s: %s", code,
             func ? func : "?", file ? file : "?", msg ? msg : "");
}

/* --- the solver ----------------------------------------------------------------------------------------------- */
EXPORT void me_free(Partition *p) {
    const Sundials *s = p->sun;
    if (p->mem) s->free(&p->mem);
    if (p->solver) s->solver_free(p->solver);
    if (p->matrix) s->matrix_destroy(p->matrix);
    if (p->y) s->vector_destroy(p->y);
    if (p->abstol) s->vector_destroy(p->abstol);
    if (p->context) s->context_free(&p->context);
    p->mem = p->solver = p->matrix = p->context = NULL;
    p->y = p->abstol = NULL;
}

/* CVODE (BDF, dense direct solver, finite-difference Jacobian) at t0 from the instances' states, with the
   settings of fmpy.sundials.CVodeSolver; abstol: per state. 0, or 1 with the failure set. */
EXPORT int me_init(Partition *p, double t0, const double *abstol) {
    const Sundials *s = p->sun;
    int64_t n = p->dummy ? 1 : p->nx;
    p->fail_model = INT64_MIN;
    p->message[0] = '\0';
    p->terminated_model = -1;
    if (s->context_create(0, &p->context)) goto fail;
    s->clear_err_handlers(p->context);   /* the message goes into the run's error, not to stderr */
    s->push_err_handler(p->context, error_handler, p);
    p->y = s->vector_new(n, p->context);
    p->abstol = s->vector_new(n, p->context);
    if (!p->y || !p->abstol) goto fail;
    double *y = s->vector_data(p->y), *a = s->vector_data(p->abstol);
    if (p->dummy) {
        y[0] = 1.0;
        a[0] = abstol[0];
    } else {
        if (get_states(p, y, t0)) return 1;
        for (int64_t i = 0; i < n; i++) a[i] = abstol[i];
    }
    p->mem = s->create(CV_BDF, p->context);
    if (!p->mem || s->init(p->mem, rhs, t0, p->y) || s->set_user_data(p->mem, p) ||
        s->sv_tolerances(p->mem, p->rtol, p->abstol) || s->root_init(p->mem, (int)p->nz, indicators))
        goto fail;
    p->matrix = s->dense_matrix(n, n, p->context);
    p->solver = p->matrix ? s->dense_solver(p->y, p->matrix, p->context) : NULL;
    if (!p->solver || s->set_linear_solver(p->mem, p->solver, p->matrix) || s->set_max_step(p->mem, p->max_step) ||
        s->set_max_num_steps(p->mem, p->max_num_steps) || s->set_no_inactive_root_warn(p->mem))
        goto fail;
    p->time = t0;
    return 0;
fail:
    if (!p->message[0]) snprintf(p->message, sizeof p->message, "CVode could not be set up");
    return failed(p, FAILED_SOLVER, 0, 3, t0);
}

/* Restart the solver at t from the instances' states (after an event, a jump of an input or a signal break). */
EXPORT int me_reset(Partition *p, double t) {
    const Sundials *s = p->sun;
    p->resets++;
    if (!p->dummy && get_states(p, s->vector_data(p->y), t)) return 1;
    if (s->reinit(p->mem, t, p->y)) {
        if (!p->message[0]) snprintf(p->message, sizeof p->message, "CVodeReInit failed");
        return failed(p, FAILED_SOLVER, 0, 3, t);
    }
    return 0;
}

static double next_break(const Partition *p, double t, double limit) {
    for (int64_t j = 0; j < p->n_breaks; j++)
        if (p->breaks[j] > t + 1e-12 * fmax(1.0, fabs(t))) return fmin(p->breaks[j], limit);
    return limit;
}

static int break_at(const Partition *p, double t) {
    for (int64_t j = 0; j < p->n_breaks; j++)
        if (fabs(p->breaks[j] - t) <= 1e-12 * fmax(1.0, fabs(t))) return 1;
    return 0;
}

/* Read every recorded variable of every instance (Partition.record_get). */
EXPORT int me_record(Partition *p, double t) {
    for (int64_t k = 0; k < p->n_models; k++) {
        Model *m = &p->models[k];
        if (m->n_read) {
            if (m->failed) { failed(p, k, CALL_GET, 3, t); return STEP_FAILED; }
            int status_ = get_outputs(m, p->store, m->n_read);
            if (status_ > 1) { failed(p, k, CALL_GET, status_, t); return STEP_FAILED; }
        }
    }
    return STEP_OK;
}

/* Integrate from t to t + h (to the stop time in a shorter last step; h is the plan's), as the part of
   Partition.step after its discrete inputs and clocked events: restart where an input from outside moved, stop
   at signal breaks and events, event iteration (the Python callback) after state, time and step events.
   Returns STEP_OK, TERMINATED (terminated_at set) or STEP_FAILED (fail_* set). recording: read every recorded
   variable at the end (the stepping kernel's slave; the Python loop reads them itself). */
EXPORT int me_step(Partition *p, double t, double h_unused, int recording) {
    (void)h_unused;
    const Sundials *s = p->sun;
    double *store = p->store;
    double t_end = t < p->t_last ? t + p->h : p->stop_time;
    int outcome = STEP_FAILED;
    for (int64_t j = 0; j < p->n_sig; j++) p->saved_signals[j] = store[p->signals[j].slot];
    int moved = 0;
    for (int64_t j = 0; j < p->n_ext; j++) {
        double v = store[p->ext_slots[j]];
        if (!(v == p->ext_before[j])) moved = 1;   /* numpy.array_equal: nan counts as a change */
    }
    if (moved) {   /* a CS output or an input event moved an input: restart from here */
        for (int64_t j = 0; j < p->n_ext; j++) p->ext_before[j] = store[p->ext_slots[j]];
        if (get_states(p, p->x, t) || set_point(p, t, p->x) || me_reset(p, t)) goto done;
    }
    while (p->time < t_end - 1e-12 * fmax(1.0, fabs(t_end))) {
        /* held inputs jump at every communication point: the solver must not step past one */
        double horizon = p->held ? t_end : next_break(p, p->time, p->stop);
        double t_stop = fmin(horizon, p->next_event);
        double t_reached = p->time;
        double started = p->time;
        s->set_stop_time(p->mem, t_stop);
        p->message[0] = '\0';
        int flag = s->cvode(p->mem, fmin(t_end, t_stop), p->y, &t_reached, CV_NORMAL);
        if (flag < 0) {
            if (p->fail_model == INT64_MIN) {
                if (!p->message[0]) snprintf(p->message, sizeof p->message, "CVode returned %d", flag);
                failed(p, FAILED_SOLVER, 0, 3, started);
            }
            goto done;
        }
        p->time = t_reached;
        double *y = s->vector_data(p->y);
        for (int64_t i = 0; i < p->nx; i++) p->x[i] = y[i];
        if (set_point(p, t_reached, p->x)) goto done;
        int step_event = 0;
        for (int64_t k = 0; k < p->n_models; k++) {
            Model *m = &p->models[k];
            if (!m->needs_completed) continue;
            int enter = 0, terminate = 0;
            if (m->failed) { failed(p, k, CALL_COMPLETED, 3, t_reached); goto done; }
            int status_;
            if (m->version == 2) {
                status_ = ((fmi2_completed_t)m->completed)(m->handle, 1, &enter, &terminate);
            } else {
                bool e = false, q = false;
                status_ = ((fmi3_completed_t)m->completed)(m->handle, true, &e, &q);
                enter = e;
                terminate = q;
            }
            if (status_ > 1) { failed(p, k, CALL_COMPLETED, status_, t_reached); goto done; }
            if (terminate) {
                p->terminated_at = t_reached;
                p->terminated_model = k;
                outcome = TERMINATED;
                goto done;
            }
            step_event |= enter;
        }
        int time_event = t_reached >= p->next_event - 1e-12 * fmax(1.0, fabs(t_reached));
        /* a stop at a signal break is an event when discrete inputs may have jumped there */
        int root = flag == CV_ROOT_RETURN || (flag == CV_TSTOP_RETURN && p->discrete && break_at(p, t_reached));
        if (root || time_event || step_event) {
            p->events++;
            int ended = p->event(t_reached);   /* Python: the event iteration; it sets next_event */
            if (ended < 0) { failed(p, FAILED_CALLBACK, 0, 3, t_reached); goto done; }
            if (ended) {
                p->terminated_at = t_reached;
                outcome = TERMINATED;
                goto done;
            }
            if (me_reset(p, t_reached)) goto done;
        } else if (break_at(p, t_reached)) {
            if (me_reset(p, t_reached)) goto done;
        }
    }
    p->time = t_end;
    outcome = STEP_OK;
done:
    if (outcome != STEP_OK) return outcome;   /* as the Python step: the signals stay at the last evaluation */
    for (int64_t j = 0; j < p->n_sig; j++) store[p->signals[j].slot] = p->saved_signals[j];
    return recording ? me_record(p, t_end) : STEP_OK;
}

/* Derivatives at (t, x) into dx (the scipy solvers' right-hand side): 0, or 1 with the failure set. */
EXPORT int me_derivatives(Partition *p, double t, const double *x, double *dx) {
    for (int64_t i = 0; i < p->nx; i++) p->x[i] = x[i];
    if (set_point(p, t, p->x)) return 1;
    for (int64_t k = 0; k < p->n_models; k++) {
        Model *m = &p->models[k];
        if (m->nx) CHECK(p, k, CALL_DX, ((vector_t)m->get_dx)(m->handle, dx + m->x_first, (size_t)m->nx), t);
    }
    return 0;
}

/* One input signal at t (tests compare it with cosim/signals.py). */
EXPORT double me_signal_at(const Signal *s, double t) { return signal_at(s, t); }

EXPORT void me_counts(Partition *p, long *steps, long *rhs_evals) {
    *steps = 0;
    *rhs_evals = 0;
    if (p->mem) {
        p->sun->num_steps(p->mem, steps);
        p->sun->num_rhs_evals(p->mem, rhs_evals);
    }
}

#ifndef ME_SOURCE_HASH
#define ME_SOURCE_HASH "unknown"
#endif

/* The hash of the sources this library was compiled from (this file and its headers): Python refuses a library
   built from other ones. */
EXPORT const char *me_source_hash(void) { return ME_SOURCE_HASH; }
