/* Shared FMI glue: instances, the state machine, checked variable access (see eps_instance.h); the FMU
 * state is eps_state.c. */
#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eps_instance.h"
#include "eps_state.h"

#define COOKIE 0x455053464d55ULL     /* "EPSFMU": a live instance */
#define MSG_LEN 1024

/* ---- registry of live instances ----------------------------------------------------------
 * Every entry point looks its instance pointer up here before touching it, so a NULL, freed or
 * foreign pointer is answered with Error instead of a crash, and a second FreeInstance is a no-op.
 * (Not detectable: a freed pointer that the allocator has handed to a new instance meanwhile.) */

static EpsInstance *registry = NULL;
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;

EpsInstance *eps_lookup(void *p)
{
    EpsInstance *found = NULL;
    if (!p) return NULL;
    pthread_mutex_lock(&registry_lock);
    for (EpsInstance *c = registry; c; c = c->next) {
        if (c == p) {
            found = c;
            break;
        }
    }
    pthread_mutex_unlock(&registry_lock);
    return (found && found->cookie == COOKIE) ? found : NULL;
}

static int unregister(void *p)
{
    int found = 0;
    pthread_mutex_lock(&registry_lock);
    for (EpsInstance **link = &registry; *link; link = &(*link)->next) {
        if (*link == p) {
            *link = (*link)->next;
            found = 1;
            break;
        }
    }
    pthread_mutex_unlock(&registry_lock);
    return found;
}

/* ---- messages ------------------------------------------------------------------------------ */

static void vlog(const EpsInstance *c, EpsStatus status, const char *fmt, va_list ap)
{
    char msg[MSG_LEN];
    const char *category = status >= EPS_ERROR ? "logStatusError" : status == EPS_WARNING ? "logStatusWarning" : "logAll";
    if (!c || !c->emit) return;
    /* errors are always reported; anything else only with debug logging on */
    if (status < EPS_ERROR && !c->logging_on) return;
    vsnprintf(msg, sizeof msg, fmt, ap);
    c->emit(c, status, category, msg);
}

void eps_log(const EpsInstance *c, EpsStatus status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, fmt, ap);
    va_end(ap);
}

EpsStatus eps_fail(EpsInstance *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(c, EPS_ERROR, fmt, ap);
    va_end(ap);
    c->state = ST_ERROR;
    return EPS_ERROR;
}

const char *eps_state_name(const EpsInstance *c, int state)
{
    switch (state) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP: return c->fmi_version == 2 ? "StepComplete" : "StepMode";
    case ST_EVENT: return "EventMode";
    case ST_CONT: return "ContinuousTimeMode";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    default: return "?";
    }
}

int eps_enter(EpsInstance *c, const char *fn, int allowed)
{
    char list[256] = "";
    if (c->state & allowed) return 1;
    for (int bit = 1; bit < ST_ANY; bit <<= 1) {
        if (!(allowed & bit)) continue;
        if (list[0]) strncat(list, ", ", sizeof list - strlen(list) - 1);
        strncat(list, eps_state_name(c, bit), sizeof list - strlen(list) - 1);
    }
    eps_fail(c, "%s: not allowed in state %s (allowed in: %s)", fn, eps_state_name(c, c->state),
             list[0] ? list : "no state of this FMU");
    return 0;
}

int eps_need_iface(EpsInstance *c, const char *fn, EpsInterface iface)
{
    if (c->iface == iface) return 1;
    eps_fail(c, "%s: a %s function, but this instance was instantiated for %s", fn,
             iface == EPS_ME ? "Model Exchange" : "Co-Simulation",
             c->iface == EPS_ME ? "Model Exchange" : "Co-Simulation");
    return 0;
}

static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusError", "logStatusFatal", "logAll"};

EpsStatus eps_set_debug_logging(EpsInstance *c, const char *fn, int on, size_t n, const char *const cats[])
{
    if (n > 0 && !cats) return eps_fail(c, "%s: categories is NULL with nCategories = %zu", fn, n);
    for (size_t i = 0; i < n; i++) {
        int known = 0;
        if (!cats[i]) return eps_fail(c, "%s: categories[%zu] is NULL", fn, i);
        for (size_t k = 0; k < sizeof CATEGORIES / sizeof *CATEGORIES; k++)
            if (strcmp(cats[i], CATEGORIES[k]) == 0) known = 1;
        if (!known) return eps_fail(c, "%s: unknown log category \"%s\"", fn, cats[i]);
    }
    c->logging_on = on ? 1 : 0;
    return EPS_OK;
}

/* ---- life cycle --------------------------------------------------------------------------- */

static void set_start_values(EpsInstance *c)
{
    for (unsigned i = 0; i < c->m->n_vars; i++) c->v[i] = c->m->vars[i].start;
    memset(c->x, 0, sizeof c->x);
    memset(c->work, 0, c->m->work_size);
    c->time = 0.0;
    c->has_stop = 0;
    c->ready = 0;
    c->dirty = 1;
}

EpsInstance *eps_instantiate(int fmi_version, EpsInterface iface, const char *name, const char *token,
                             EpsLogFn emit, EpsAnyFn logger, void *env, int logging_on)
{
    EpsInstance probe;  /* only to report a failed instantiation through the importer's logger */
    memset(&probe, 0, sizeof probe);
    probe.m = &eps_model;
    probe.name = (char *)(name ? name : "?");
    probe.fmi_version = fmi_version;
    probe.emit = emit;
    probe.logger = logger;
    probe.env = env;
    const char *fn = fmi_version == 2 ? "fmi2Instantiate"
                     : iface == EPS_ME ? "fmi3InstantiateModelExchange" : "fmi3InstantiateCoSimulation";

    if (!name || !name[0]) {
        eps_log(&probe, EPS_ERROR, "%s: instanceName must be a non-empty string", fn);
        return NULL;
    }
    if (!token || strcmp(token, eps_model.token) != 0) {
        eps_log(&probe, EPS_ERROR, "%s: %s \"%s\" does not match this binary (%s \"%s\"): wrong or rebuilt FMU?", fn,
                fmi_version == 2 ? "fmuGUID" : "instantiationToken", token ? token : "(NULL)",
                eps_model.identifier, eps_model.token);
        return NULL;
    }
    if (eps_model.n_x > EPS_MAX_X || eps_model.n_states > eps_model.n_x) {
        eps_log(&probe, EPS_ERROR, "%s: model state layout %u/%u exceeds %d", fn, eps_model.n_states, eps_model.n_x,
                EPS_MAX_X);
        return NULL;
    }
    EpsInstance *c = calloc(1, sizeof *c);
    if (c) {
        c->name = malloc(strlen(name) + 1);
        c->v = calloc(eps_model.n_vars, sizeof(double));
        c->dv = calloc((size_t)EPS_MAX_ORDER * eps_model.n_vars, sizeof(double));
        c->dout = calloc(eps_model.n_vars, sizeof(double));
        c->work = calloc(1, eps_model.work_size ? eps_model.work_size : 1);
    }
    if (!c || !c->name || !c->v || !c->dv || !c->dout || !c->work) {
        eps_log(&probe, EPS_ERROR, "%s: out of memory", fn);
        if (c) {
            free(c->name);
            free(c->v);
            free(c->dv);
            free(c->dout);
            free(c->work);
            free(c);
        }
        return NULL;
    }
    strcpy(c->name, name);
    c->cookie = COOKIE;
    c->m = &eps_model;
    c->fmi_version = fmi_version;
    c->iface = iface;
    c->state = ST_INSTANTIATED;
    c->logging_on = logging_on ? 1 : 0;
    c->emit = emit;
    c->logger = logger;
    c->env = env;
    set_start_values(c);
    pthread_mutex_lock(&registry_lock);
    c->next = registry;
    registry = c;
    pthread_mutex_unlock(&registry_lock);
    return c;
}

void eps_free_instance(void *p)
{
    if (!p || !unregister(p)) return;
    EpsInstance *c = (EpsInstance *)p;
    eps_free_fmu_states(c);
    c->cookie = 0;
    free(c->name);
    free(c->v);
    free(c->dv);
    free(c->dout);
    free(c->work);
    free(c);
}

void eps_clear_input_derivatives(EpsInstance *c)
{
    if (c->dv_order) memset(c->dv, 0, (size_t)EPS_MAX_ORDER * c->m->n_vars * sizeof(double));
    c->dv_order = 0;
}

void eps_reset(EpsInstance *c)
{
    set_start_values(c);
    eps_clear_input_derivatives(c);
    c->state = ST_INSTANTIATED;
}

/* ---- parameters ----------------------------------------------------------------------------- */

int eps_enum_ok(const EpsVar *var, double value)
{
    return value >= 1 && value <= var->n_items && value == floor(value);
}

/* 0 if every parameter in v satisfies its rule and the block's own rules; else writes the reason. */
int eps_check_parameters(const double *v, char *msg, size_t len)
{
    const EpsModel *m = &eps_model;
    for (unsigned i = 0; i < m->n_vars; i++) {
        const EpsVar *var = &m->vars[i];
        const double x = v[i];
        if (var->causality != EPS_PARAMETER) continue;
        if (var->type == EPS_ENUM) {
            if (!eps_enum_ok(var, x)) {
                snprintf(msg, len, "%s = %.17g: must be 1..%d (%s)", var->name, x, var->n_items, var->items);
                return 1;
            }
            continue;
        }
        if (!isfinite(x)) {
            snprintf(msg, len, "%s = %.17g: must be finite", var->name, x);
            return 1;
        }
        if (var->rule == EPS_RULE_POSITIVE && !(x > 0)) {
            snprintf(msg, len, "%s = %.17g: must be > 0 (rule: positive)", var->name, x);
            return 1;
        }
        if (var->rule == EPS_RULE_NONNEGATIVE && !(x >= 0)) {
            snprintf(msg, len, "%s = %.17g: must be >= 0 (rule: nonnegative)", var->name, x);
            return 1;
        }
    }
    if (m->check && m->check(v, msg, len)) return 1;
    return 0;
}

/* Validate the parameters and derive the block constants. */
static int prepare(EpsInstance *c, const char *fn)
{
    char msg[512];
    if (eps_check_parameters(c->v, msg, sizeof msg)) {
        eps_fail(c, "%s: %s: invalid parameter %s", fn, c->m->identifier, msg);
        return 0;
    }
    c->m->setup(c->v, c->work);
    c->ready = 1;
    return 1;
}

/* Recompute outputs, state and derivative variables if inputs, parameters or states changed. */
static int refresh(EpsInstance *c, const char *fn)
{
    const EpsModel *m = c->m;
    double dx[EPS_MAX_X];
    if (!c->dirty) return 1;
    if (c->state == ST_INIT) {  /* initial values from the parameters set so far */
        if (!c->ready && !prepare(c, fn)) return 0;
        m->initial_state(c->v, c->work, c->x);
    } else if (!c->ready) {
        return 1;  /* nothing computed yet (e.g. Error before initialization): the start values stand */
    }
    if (c->iface == EPS_ME && m->track_inputs) m->track_inputs(c->v, c->work, c->x);
    for (unsigned i = 0; i < m->n_states; i++) c->v[m->state_vrs[i]] = c->x[i];
    m->outputs(c->v, c->work, c->x);
    if (m->n_states > 0) {
        m->derivatives(c->v, c->work, c->x, dx);
        for (unsigned i = 0; i < m->n_states; i++)
            if (m->vars[m->derivative_vrs[i]].causality == EPS_LOCAL) c->v[m->derivative_vrs[i]] = dx[i];
    }
    c->dirty = 0;
    return 1;
}

EpsStatus eps_setup_experiment(EpsInstance *c, const char *fn, double start, int stop_defined, double stop)
{
    if (!isfinite(start)) return eps_fail(c, "%s: startTime = %g: must be finite", fn, start);
    if (stop_defined && !(isfinite(stop) && stop >= start))
        return eps_fail(c, "%s: stopTime = %g: must be finite and >= startTime = %g", fn, stop, start);
    c->time = start;
    c->has_stop = stop_defined ? 1 : 0;
    c->stop_time = stop;
    return EPS_OK;
}

/* Communication points equal up to rounding of the importer's time arithmetic (far below any step). */
static int same_time(double a, double b, double h)
{
    return fabs(a - b) <= 1e-6 * h + 8 * DBL_EPSILON * fabs(b);
}

EpsStatus eps_exit_init(EpsInstance *c, const char *fn)
{
    if (!prepare(c, fn)) return EPS_ERROR;
    c->m->initial_state(c->v, c->work, c->x);
    c->dirty = 1;
    c->state = (c->iface == EPS_ME || c->event_mode_used) ? ST_EVENT : ST_STEP;
    return EPS_OK;
}

static int finite_state(EpsInstance *c, const char *fn)
{
    for (unsigned i = 0; i < c->m->n_x; i++) {
        if (!isfinite(c->x[i])) {
            eps_fail(c, "%s: %s: internal state x[%u] became non-finite at t = %.17g", fn, c->m->identifier, i,
                     c->time);
            return 0;
        }
    }
    return 1;
}

EpsStatus eps_do_step(EpsInstance *c, const char *fn, double t, double h)
{
    if (!(h > 0) || !isfinite(h))
        return eps_fail(c, "%s: communicationStepSize = %g: must be > 0 and finite", fn, h);
    if (!isfinite(t)) return eps_fail(c, "%s: currentCommunicationPoint = %g: must be finite", fn, t);
    if (!same_time(t, c->time, h))
        return eps_fail(c, "%s: currentCommunicationPoint = %.15g is not the FMU's current time %.15g", fn, t,
                        c->time);
    if (c->has_stop && t + h > c->stop_time && !same_time(t + h, c->stop_time, h))
        return eps_fail(c, "%s: the step from %.15g by %.15g ends past the stop time %.15g of the experiment",
                        fn, t, h, c->stop_time);
    char why[400];
    if (c->m->step(c->v, c->dv_order ? c->dv : NULL, c->dv_order, c->work, c->x, h, why, sizeof why) != 0)
        return eps_fail(c, "%s: %s", fn, why);
    if (c->dv_order) {  /* each input ends the step at its polynomial's value; the derivatives are used up */
        for (unsigned i = 0; i < c->m->n_vars; i++)
            c->v[i] += eps_input_increment(c->dv, c->dv_order, c->m->n_vars, i, h, NULL);
        eps_clear_input_derivatives(c);
    }
    c->time = t + h;
    c->dirty = 1;
    return finite_state(c, fn) ? EPS_OK : EPS_ERROR;
}

/* Checks shared by the input- and output-derivative calls: the block provides them, orders 1 to EPS_MAX_ORDER
 * (inputs) or 1 (outputs), and every value reference names a Real of the given causality. */
static int check_derivative_call(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const int *order,
                                 const void *values, int causality)
{
    if (!c->m->output_derivatives)
        return eps_unsupported(c, fn, causality == EPS_INPUT
                               ? "input derivatives are not supported (canInterpolateInputs=false)"
                               : "output derivatives are not provided (maxOutputDerivativeOrder=0)"), 0;
    if (n && (!vr || !order || !values)) return eps_fail(c, "%s: an array argument is NULL with n = %zu", fn, n), 0;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= c->m->n_vars)
            return eps_fail(c, "%s: %s has no variable with value reference %u", fn, c->m->identifier, vr[i]), 0;
        const EpsVar *var = &c->m->vars[vr[i]];
        if (var->type != EPS_REAL || var->causality != causality)
            return eps_fail(c, "%s: %s (value reference %u) is not a Real %s", fn, var->name, vr[i],
                            causality == EPS_INPUT ? "input" : "output"), 0;
        if (causality == EPS_INPUT && (order[i] < 1 || order[i] > EPS_MAX_ORDER))
            return eps_fail(c, "%s: %s: derivative order %d: orders 1 to %d are accepted", fn, var->name, order[i],
                            EPS_MAX_ORDER), 0;
        if (causality == EPS_OUTPUT && order[i] != 1)
            return eps_fail(c, "%s: %s: derivative order %d: only order 1 is provided", fn, var->name, order[i]), 0;
    }
    return 1;
}

EpsStatus eps_set_input_derivatives(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const int *order,
                                    const double *values)
{
    if (!check_derivative_call(c, fn, vr, n, order, values, EPS_INPUT)) return EPS_ERROR;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(values[i]))
            return order[i] == 1
                   ? eps_fail(c, "%s: d/dt %s = %g: must be finite", fn, c->m->vars[vr[i]].name, values[i])
                   : eps_fail(c, "%s: d^%d/dt^%d %s = %g: must be finite", fn, order[i], order[i],
                              c->m->vars[vr[i]].name, values[i]);
    for (size_t i = 0; i < n; i++) {
        c->dv[(size_t)(order[i] - 1) * c->m->n_vars + vr[i]] = values[i];
        if (order[i] > c->dv_order) c->dv_order = order[i];
    }
    return EPS_OK;
}

EpsStatus eps_get_output_derivatives(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const int *order,
                                     double *out)
{
    if (!check_derivative_call(c, fn, vr, n, order, out, EPS_OUTPUT)) return EPS_ERROR;
    double *all = c->dout;
    memset(all, 0, sizeof(double) * c->m->n_vars);
    if (c->dv_order && c->m->pending_rates) {   /* derivatives set for the next step: at its start */
        double x[EPS_MAX_X];
        memcpy(x, c->x, sizeof(double) * (size_t)c->m->n_x);
        c->m->pending_rates(c->dv, x);
        c->m->output_derivatives(c->v, c->work, x, all);
    } else {
        c->m->output_derivatives(c->v, c->work, c->x, all);
    }
    for (size_t i = 0; i < n; i++) out[i] = all[vr[i]];
    return EPS_OK;
}

/* ---- variables --------------------------------------------------------------------------------- */

static const char *CAUSALITY[] = {"parameter", "input", "output", "local"};

/* NULL if var may be set in the current state, else the reason. */
static const char *not_settable(const EpsInstance *c, const EpsVar *var)
{
    switch (var->causality) {
    case EPS_OUTPUT: return "is an output and cannot be set";
    case EPS_LOCAL: return "is a calculated local variable and cannot be set";
    case EPS_INPUT: return NULL;
    default: break;
    }
    if (c->state & (ST_INSTANTIATED | ST_INIT)) return NULL;
    if (var->variability == EPS_FIXED) return "is a fixed parameter and cannot change after initialization";
    if (c->state == ST_CONT) return "is a tunable parameter and can change only in Event Mode";
    return NULL;
}

static int check_vrs(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const void *values, int type,
                     long time_vr)
{
    if (!vr) {
        eps_fail(c, "%s: vr is NULL with nvr = %zu", fn, n);
        return 0;
    }
    if (!values) {
        eps_fail(c, "%s: value is NULL with nvr = %zu", fn, n);
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (time_vr >= 0 && (long)vr[i] == time_vr) {
            if (type == EPS_REAL) continue;
            eps_fail(c, "%s: value reference %u is time, a Float64", fn, vr[i]);
            return 0;
        }
        if (vr[i] >= c->m->n_vars) {
            eps_fail(c, "%s: %s has no variable with value reference %u", fn, c->m->identifier, vr[i]);
            return 0;
        }
        const EpsVar *var = &c->m->vars[vr[i]];
        if (var->type != type) {
            eps_fail(c, "%s: value reference %u (%s) is %s", fn, vr[i], var->name,
                     var->type == EPS_ENUM ? "an Enumeration, not a Real" : "a Real, not an Enumeration");
            return 0;
        }
    }
    return 1;
}

EpsStatus eps_get_real(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, double *out, long time_vr)
{
    if (n == 0) return EPS_OK;
    if (!check_vrs(c, fn, vr, n, out, EPS_REAL, time_vr) || !refresh(c, fn)) return EPS_ERROR;
    for (size_t i = 0; i < n; i++) out[i] = (time_vr >= 0 && (long)vr[i] == time_vr) ? c->time : c->v[vr[i]];
    return EPS_OK;
}

EpsStatus eps_set_real(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const double *in, long time_vr)
{
    if (n == 0) return EPS_OK;
    if (!check_vrs(c, fn, vr, n, in, EPS_REAL, time_vr)) return EPS_ERROR;
    for (size_t i = 0; i < n; i++) {  /* check all before changing anything */
        if (time_vr >= 0 && (long)vr[i] == time_vr)
            return eps_fail(c, "%s: time (value reference %u) is the independent variable and cannot be set", fn,
                            vr[i]);
        const EpsVar *var = &c->m->vars[vr[i]];
        const char *why = not_settable(c, var);
        if (why) return eps_fail(c, "%s: %s (%s) %s", fn, var->name, CAUSALITY[var->causality], why);
        if (!isfinite(in[i])) return eps_fail(c, "%s: %s = %g: must be finite", fn, var->name, in[i]);
    }
    for (size_t i = 0; i < n; i++) {
        c->v[vr[i]] = in[i];
        if (c->m->vars[vr[i]].causality == EPS_PARAMETER && (c->state & (ST_INSTANTIATED | ST_INIT))) c->ready = 0;
    }
    c->dirty = 1;
    return EPS_OK;
}

EpsStatus eps_get_enum(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, int64_t *out64, int *out32)
{
    if (n == 0) return EPS_OK;
    if (!check_vrs(c, fn, vr, n, out64 ? (const void *)out64 : (const void *)out32, EPS_ENUM, -1)) return EPS_ERROR;
    for (size_t i = 0; i < n; i++) {
        const double x = c->v[vr[i]];
        if (out64) out64[i] = (int64_t)x;
        else out32[i] = (int)x;
    }
    return EPS_OK;
}

EpsStatus eps_set_enum(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const int64_t *in64,
                       const int *in32)
{
    if (n == 0) return EPS_OK;
    if (!check_vrs(c, fn, vr, n, in64 ? (const void *)in64 : (const void *)in32, EPS_ENUM, -1)) return EPS_ERROR;
    for (size_t i = 0; i < n; i++) {
        const EpsVar *var = &c->m->vars[vr[i]];
        const int64_t value = in64 ? in64[i] : (int64_t)in32[i];
        const char *why = not_settable(c, var);
        if (why) return eps_fail(c, "%s: %s (%s) %s", fn, var->name, CAUSALITY[var->causality], why);
        if (value < 1 || value > var->n_items)
            return eps_fail(c, "%s: %s = %lld: must be 1..%d (%s)", fn, var->name, (long long)value, var->n_items,
                            var->items);
    }
    for (size_t i = 0; i < n; i++) {
        c->v[vr[i]] = (double)(in64 ? in64[i] : (int64_t)in32[i]);
        if (c->state & (ST_INSTANTIATED | ST_INIT)) c->ready = 0;
    }
    c->dirty = 1;
    return EPS_OK;
}

EpsStatus eps_no_variables(EpsInstance *c, const char *fn, const char *type, const unsigned *vr, size_t n)
{
    if (n == 0) return EPS_OK;
    if (!vr) return eps_fail(c, "%s: vr is NULL with nvr = %zu", fn, n);
    return eps_fail(c, "%s: %s has no %s variables (value reference %u)", fn, c->m->identifier, type, vr[0]);
}

EpsStatus eps_unsupported(EpsInstance *c, const char *fn, const char *what)
{
    return eps_fail(c, "%s: %s", fn, what);
}

/* ---- Model Exchange ------------------------------------------------------------------------------ */

static int check_nx(EpsInstance *c, const char *fn, const void *p, size_t nx, const char *what)
{
    if (nx != c->m->n_states) {
        eps_fail(c, "%s: %s has %u continuous states, called with %zu", fn, c->m->identifier, c->m->n_states, nx);
        return 0;
    }
    if (nx > 0 && !p) {
        eps_fail(c, "%s: %s is NULL", fn, what);
        return 0;
    }
    return 1;
}

EpsStatus eps_set_time(EpsInstance *c, const char *fn, double t)
{
    if (!isfinite(t)) return eps_fail(c, "%s: time = %g: must be finite", fn, t);
    c->time = t;
    return EPS_OK;
}

EpsStatus eps_set_states(EpsInstance *c, const char *fn, const double *x, size_t nx)
{
    if (!check_nx(c, fn, x, nx, "x")) return EPS_ERROR;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return eps_fail(c, "%s: x[%zu] (%s) = %g: must be finite", fn, i, c->m->vars[c->m->state_vrs[i]].name, x[i]);
    memcpy(c->x, x, nx * sizeof(double));
    c->dirty = 1;
    return EPS_OK;
}

EpsStatus eps_get_states(EpsInstance *c, const char *fn, double *x, size_t nx)
{
    if (!check_nx(c, fn, x, nx, "x") || !refresh(c, fn)) return EPS_ERROR;
    memcpy(x, c->x, nx * sizeof(double));
    return EPS_OK;
}

EpsStatus eps_get_derivatives(EpsInstance *c, const char *fn, double *dx, size_t nx)
{
    if (!check_nx(c, fn, dx, nx, "derivatives") || !refresh(c, fn)) return EPS_ERROR;
    if (!c->ready) return eps_fail(c, "%s: the model is not initialized", fn);
    if (nx > 0) c->m->derivatives(c->v, c->work, c->x, dx);  /* refresh has tracked the inputs */
    return EPS_OK;
}

EpsStatus eps_get_nominals(EpsInstance *c, const char *fn, double *x, size_t nx)
{
    if (!check_nx(c, fn, x, nx, "x_nominal")) return EPS_ERROR;
    memcpy(x, c->m->nominals, nx * sizeof(double));
    return EPS_OK;
}

EpsStatus eps_get_event_indicators(EpsInstance *c, const char *fn, double *z, size_t nz)
{
    (void)z;
    if (nz != 0) return eps_fail(c, "%s: %s has no event indicators, called with %zu", fn, c->m->identifier, nz);
    return EPS_OK;
}
