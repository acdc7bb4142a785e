/* Shared FMI glue of the EPS blocks: one instance type for FMI 2.0 and FMI 3.0, Co-Simulation and Model
 * Exchange; the state machine states; variable access that checks every argument. The full FMU state is
 * eps_state.h.
 *
 * fmi2_glue.c and fmi3_glue.c map the FMI functions of their version onto these calls. They check the
 * call against the state machine first (eps_enter), and every EPS_ERROR return has logged a message
 * naming the function and the problem and has put the instance into the Error state. Nothing is changed
 * by a call that fails: arguments are checked before any value is written.
 */
#ifndef EPS_INSTANCE_H
#define EPS_INSTANCE_H

#include <stddef.h>
#include <stdint.h>

#include "eps_model.h"

typedef enum { EPS_OK = 0, EPS_WARNING = 1, EPS_DISCARD = 2, EPS_ERROR = 3, EPS_FATAL = 4 } EpsStatus;
typedef enum { EPS_CS = 1, EPS_ME = 2 } EpsInterface;

/* States of the FMI state machine, as bits so that a function can name the set it is allowed in. */
enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,        /* Initialization Mode */
    ST_STEP = 1 << 2,        /* CS: stepComplete (FMI 2) / Step Mode (FMI 3) */
    ST_EVENT = 1 << 3,       /* ME Event Mode (and FMI 3 CS with event mode) */
    ST_CONT = 1 << 4,        /* ME Continuous-Time Mode */
    ST_TERMINATED = 1 << 5,
    ST_ERROR = 1 << 6,       /* a call returned Error: only getters, FMU state, Reset, Free are allowed */
    ST_ANY = (1 << 7) - 1,
    ST_NONE = 0
};

typedef struct EpsInstance EpsInstance;
typedef void (*EpsLogFn)(const EpsInstance *c, EpsStatus status, const char *category, const char *message);
typedef void (*EpsAnyFn)(void);

typedef struct EpsBlob EpsBlob;

struct EpsInstance {
    uint64_t cookie;
    EpsInstance *next;        /* registry of live instances */
    const EpsModel *m;
    char *name;
    int fmi_version;          /* 2 or 3 */
    EpsInterface iface;
    int state;
    int logging_on;
    EpsLogFn emit;            /* glue function that forwards to the importer's logger */
    EpsAnyFn logger;          /* the importer's callback, cast back by the glue */
    void *env;                /* its environment pointer */
    double time;
    int has_stop;             /* a stop time was defined in the experiment setup */
    double stop_time;
    double *v;                /* every variable by value reference */
    double *dv;               /* input derivatives for the next step only: EPS_MAX_ORDER blocks by value reference */
    int dv_order;             /* the highest derivative order set since the last step; 0 = none */
    double *dout;             /* work space of eps_get_output_derivatives: every variable's derivative */
    double x[EPS_MAX_X];      /* internal state: continuous states first */
    void *work;               /* block constants and caches */
    int ready;                /* parameters validated and set up */
    int dirty;                /* outputs must be recomputed */
    int event_mode_used;      /* FMI 3 Co-Simulation */
    EpsBlob *blobs;           /* FMU states owned by this instance */
};

/* life cycle */
EpsInstance *eps_instantiate(int fmi_version, EpsInterface iface, const char *name, const char *token,
                             EpsLogFn emit, EpsAnyFn logger, void *env, int logging_on);
EpsInstance *eps_lookup(void *p);  /* the live instance p, or NULL (never dereferences an unknown p) */
void eps_free_instance(void *p);   /* ignores NULL, freed and unknown pointers */
void eps_reset(EpsInstance *c);

/* messages and the state machine */
void eps_log(const EpsInstance *c, EpsStatus status, const char *fmt, ...);
EpsStatus eps_fail(EpsInstance *c, const char *fmt, ...);  /* log an error, enter Error; returns EPS_ERROR */
int eps_enter(EpsInstance *c, const char *fn, int allowed);  /* 1 if c->state is in allowed, else fails */
int eps_need_iface(EpsInstance *c, const char *fn, EpsInterface iface);
const char *eps_state_name(const EpsInstance *c, int state);
EpsStatus eps_set_debug_logging(EpsInstance *c, const char *fn, int on, size_t n, const char *const cats[]);

/* initialization and stepping */
EpsStatus eps_setup_experiment(EpsInstance *c, const char *fn, double start, int stop_defined, double stop);
EpsStatus eps_exit_init(EpsInstance *c, const char *fn);
EpsStatus eps_do_step(EpsInstance *c, const char *fn, double t, double h);
/* input derivatives of orders 1 to EPS_MAX_ORDER (for the next step only) and order-1 output derivatives */
EpsStatus eps_set_input_derivatives(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const int *order,
                                    const double *values);
EpsStatus eps_get_output_derivatives(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const int *order,
                                     double *out);

/* variables: Real/Float64 and Enumeration (FMI 2 Integer, FMI 3 Int64); time_vr is FMI 3's time, or -1 */
EpsStatus eps_get_real(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, double *out, long time_vr);
EpsStatus eps_set_real(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, const double *in, long time_vr);
EpsStatus eps_get_enum(EpsInstance *c, const char *fn, const unsigned *vr, size_t n, int64_t *out64, int *out32);
EpsStatus eps_set_enum(EpsInstance *c, const char *fn, const unsigned *vr, size_t n,
                       const int64_t *in64, const int *in32);
EpsStatus eps_no_variables(EpsInstance *c, const char *fn, const char *type, const unsigned *vr, size_t n);
EpsStatus eps_unsupported(EpsInstance *c, const char *fn, const char *what);

/* Model Exchange */
EpsStatus eps_set_time(EpsInstance *c, const char *fn, double t);
EpsStatus eps_set_states(EpsInstance *c, const char *fn, const double *x, size_t nx);
EpsStatus eps_get_states(EpsInstance *c, const char *fn, double *x, size_t nx);
EpsStatus eps_get_derivatives(EpsInstance *c, const char *fn, double *dx, size_t nx);
EpsStatus eps_get_nominals(EpsInstance *c, const char *fn, double *x, size_t nx);
EpsStatus eps_get_event_indicators(EpsInstance *c, const char *fn, double *z, size_t nz);


/* shared with the FMU state (eps_state.c): the checks it repeats on a state before restoring it */
int eps_enum_ok(const EpsVar *var, double value);  /* an Enumeration value 1..n_items */
int eps_check_parameters(const double *v, char *msg, size_t len);  /* 0, or 1 and the broken rule in msg */
void eps_clear_input_derivatives(EpsInstance *c);

#endif
