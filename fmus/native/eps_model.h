/* The contract between a block's physics file and the shared FMI glue.
 *
 * A block file (steering_column.c, lugre_tire.c, eps_ecu.c) holds only equations: it includes its
 * generated variable header <Block>_vars.h (written by build_native.py from the Python VARIABLES
 * declarations) and defines one `const EpsModel eps_model`. It never sees an FMI type, a state
 * machine or a log callback; fmi2_glue.c / fmi3_glue.c and eps_instance.c do all of that.
 *
 * Every variable is stored as a double in an array indexed by value reference (vr = index in
 * VARIABLES, then the native-only state/derivative variables). Enumerations hold 1..n_items.
 */
#ifndef EPS_MODEL_H
#define EPS_MODEL_H

#include <stddef.h>

enum { EPS_REAL = 0, EPS_ENUM = 1 };
enum { EPS_PARAMETER = 0, EPS_INPUT = 1, EPS_OUTPUT = 2, EPS_LOCAL = 3 };
enum { EPS_FIXED = 0, EPS_TUNABLE = 1, EPS_DISCRETE = 2, EPS_CONTINUOUS = 3 };
/* validity rules of models/params.py: any (finite), positive (> 0), nonnegative (>= 0) */
enum { EPS_RULE_ANY = 0, EPS_RULE_POSITIVE = 1, EPS_RULE_NONNEGATIVE = 2 };

#define EPS_MAX_X 32  /* internal state vector: continuous states first, then held values */
#define EPS_MAX_ORDER 3  /* highest input derivative order (fmi2SetRealInputDerivatives), the degree of the
                            blocks' polynomial steps: models/polynomial.py POLY_DEGREE */

/* Input vr's polynomial over a step, v[vr] + sum_k dv_k t^k / k! with dv and order as EpsModel.step gets them
 * (dv may be NULL if order = 0): its increment at t (Horner's form), and its rate at t into *rate unless rate is
 * NULL. models/polynomial.py taylor_at. */
static inline double eps_input_increment(const double *dv, int order, unsigned n_vars, unsigned vr, double t,
                                         double *rate)
{
    double sum = 0.0, r = 0.0;
    for (int k = order; k >= 1; k--) {
        const double d = dv[(size_t)(k - 1) * n_vars + vr];
        sum = d + t / (k + 1) * sum;
        r = d + t / k * r;
    }
    if (rate) *rate = r;
    return t * sum;
}

typedef struct {
    const char *name;
    int type;          /* EPS_REAL or EPS_ENUM */
    int causality;
    int variability;
    int rule;          /* parameters only */
    int n_items;       /* EPS_ENUM: items 1..n_items */
    double start;      /* enumerations: the item number */
    const char *unit;
    const char *items; /* EPS_ENUM: item names, comma separated, for messages */
} EpsVar;

typedef struct {
    const char *identifier;          /* modelIdentifier */
    const char *token;               /* GUID / instantiationToken */
    unsigned n_vars;
    const EpsVar *vars;
    unsigned n_x;                    /* length of the internal state vector x (Co-Simulation and ME) */
    unsigned n_states;               /* Model Exchange continuous states: x[0 .. n_states-1] */
    const unsigned *state_vrs;       /* variable holding continuous state i */
    const unsigned *derivative_vrs;  /* variable holding d(state i)/dt */
    const double *nominals;
    size_t work_size;                /* bytes of the block's private work area (constants, caches) */

    /* Block rules beyond the per-variable ones (run after them): 0 if fine, else writes a message
     * naming the parameter and the rule into msg. May be NULL. */
    int (*check)(const double *v, char *msg, size_t len);
    /* Derive constants from the (validated) parameters into work; invalidates caches. */
    void (*setup)(const double *v, void *work);
    /* Initial continuous state from the parameters. */
    void (*initial_state)(const double *v, const void *work, double *x);
    /* Co-Simulation: advance x over a communication step h > 0 (inputs as the block defines: held, or
     * interpolated from values it keeps in x). order: the highest input derivative order set for this step
     * (fmi2SetRealInputDerivatives), 0 if none; dv: NULL if order = 0, else EPS_MAX_ORDER blocks of n_vars
     * values, dv[(k - 1) * n_vars + vr] the k-th derivative of input vr (0 where not set): over the step input
     * vr is the polynomial v[vr] + sum_k dv_k t^k / k!. Returns 0, or nonzero after writing into msg why the
     * step cannot be taken (x unchanged). */
    int (*step)(const double *v, const double *dv, int order, void *work, double *x, double h, char *msg,
                size_t len);
    /* Every output (and non-state local) into v from x and the current inputs in v. */
    void (*outputs)(double *v, const void *work, const double *x);
    /* Model Exchange: dx/dt at x with the current inputs (NULL if n_states = 0). */
    void (*derivatives)(const double *v, const void *work, const double *x, double *dx);
    /* Model Exchange has no communication steps: values that a Co-Simulation step holds in x beyond the
     * continuous states (the ECU's command and sampled sensors) follow the inputs at every instant. Called
     * before outputs and derivatives of a Model Exchange instance; NULL if there is nothing held. */
    void (*track_inputs)(const double *v, const void *work, double *x);
    /* Co-Simulation: d/dt of every output into dout (by value reference) at the end of the last step, from x
     * (which keeps what the block needs of its inputs' rates at that instant) and the inputs in v. NULL: no
     * input or output derivatives (canInterpolateInputs false, maxOutputDerivativeOrder 0). */
    void (*output_derivatives)(const double *v, const void *work, const double *x, double *dout);
    /* Input derivatives set for the next step (dv: first derivatives, by value reference) into the rate slots of
     * x that output_derivatives reads: output derivatives asked for between setting them and doStep are those
     * at the step's start (right limits where an input jumps). NULL: x keeps no input rates. */
    void (*pending_rates)(const double *dv, double *x);
} EpsModel;

extern const EpsModel eps_model;

#endif
