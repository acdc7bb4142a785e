/* SteeringColumn physics: paper eqs. (1)-(2), as models/column.py.
 *
 *   Jv theta_v'' = tau_v - k (theta_v - theta_s) - Bv theta_v'
 *   JT theta_s'' = k (theta_v - theta_s) - N2^2 Bm theta_s' + tau_a / N1 + N2 u,  JT = Jc + N2^2 Jm + Jw / N1^2
 *
 * State s = [theta_v, theta_s, omega_v, omega_s]; inputs [tau_v, tau_a, u] = [tau_driver, tau_load, tau_motor].
 * Co-Simulation: exact zero-order-hold step s+ = Phi s + Gamma w, Phi and Gamma from the matrix exponential
 * of the augmented 7x7 matrix, cached per step size; with input derivatives dw the exact first-order-hold step
 * s+ = Phi s + Gamma0 w + Gamma1 dw (10x10 matrix, cached too); with derivatives of order 2 or 3 the exact step of
 * the cubic inputs (16x16 matrix: s and a chain of four integrators per input). x[4] keeps tau_driver's rate at
 * the end of the last step (alpha_sw's output derivative). Model Exchange: s' = Ac s + Bc w.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "SteeringColumn_vars.h"
#include "eps_linalg.h"

typedef struct {
    double Ac[16], Bc[12];   /* s' = Ac s + Bc w */
    double h;                /* step size of the cached discretization; 0 = none */
    double Phi[16], Gamma[12];
    double h_ramp;           /* step size of the cached first-order-hold discretization; 0 = none */
    double PhiR[16], Gamma0[12], Gamma1[12];
    double h_poly;           /* step size of the cached polynomial-input discretization; 0 = none */
    double PhiP[16], GammaP[(EPS_MAX_ORDER + 1) * 12];
} ColumnWork;

static double total_inertia(const double *v)
{
    return v[VR_Jc] + pow(v[VR_N2], 2) * v[VR_Jm] + v[VR_Jw] / pow(v[VR_N1], 2);
}

static void setup(const double *v, void *work)
{
    ColumnWork *w = (ColumnWork *)work;
    const double Jv = v[VR_Jv], k = v[VR_k], Bv = v[VR_Bv], N1 = v[VR_N1], N2 = v[VR_N2], Bm = v[VR_Bm];
    const double JT = total_inertia(v);
    memset(w, 0, sizeof *w);
    w->Ac[0 * 4 + 2] = 1.0;
    w->Ac[1 * 4 + 3] = 1.0;
    w->Ac[2 * 4 + 0] = -k / Jv;
    w->Ac[2 * 4 + 1] = k / Jv;
    w->Ac[2 * 4 + 2] = -Bv / Jv;
    w->Ac[3 * 4 + 0] = k / JT;
    w->Ac[3 * 4 + 1] = -k / JT;
    w->Ac[3 * 4 + 3] = -pow(N2, 2) * Bm / JT;
    w->Bc[2 * 3 + 0] = 1.0 / Jv;
    w->Bc[3 * 3 + 1] = 1.0 / (N1 * JT);
    w->Bc[3 * 3 + 2] = N2 / JT;
    w->h = 0.0;
}

static void initial_state(const double *v, const void *work, double *x)
{
    (void)work;
    x[0] = v[VR_theta_sw_0];
    x[1] = v[VR_theta_s_0];
    x[2] = v[VR_omega_sw_0];
    x[3] = v[VR_omega_s_0];
    x[4] = 0.0;
}

static int advance(const double *v, const double *dv, int order, void *work, double *x, double h, char *msg,
                   size_t len)
{
    ColumnWork *w = (ColumnWork *)work;
    static const unsigned IN[3] = {VR_tau_driver, VR_tau_load, VR_tau_motor};
    const double in[3] = {v[VR_tau_driver], v[VR_tau_load], v[VR_tau_motor]};
    double a[4], b[4];
    if (order >= 2) {  /* models/column.py ColumnStepper.step with derivatives: the exact polynomial step */
        double c[3];
        if (h != w->h_poly) {
            if (eps_poly(4, 3, EPS_MAX_ORDER, w->Ac, w->Bc, h, w->PhiP, w->GammaP) != 0)
                return snprintf(msg, len, "out of memory for the polynomial step"), 1;
            w->h_poly = h;
        }
        eps_matvec(4, 4, w->PhiP, x, a);
        eps_matvec(4, 3, w->GammaP, in, b);
        for (int i = 0; i < 4; i++) a[i] += b[i];
        for (int k = 1; k <= EPS_MAX_ORDER; k++) {
            for (int j = 0; j < 3; j++) c[j] = dv[(k - 1) * EPS_N_VARS + IN[j]];
            eps_matvec(4, 3, w->GammaP + k * 12, c, b);
            for (int i = 0; i < 4; i++) a[i] += b[i];
        }
        for (int i = 0; i < 4; i++) x[i] = a[i];
        return 0;
    }
    if (order == 1 && (dv[VR_tau_driver] != 0.0 || dv[VR_tau_load] != 0.0 || dv[VR_tau_motor] != 0.0)) {
        const double rate[3] = {dv[VR_tau_driver], dv[VR_tau_load], dv[VR_tau_motor]};
        double r[4];
        if (h != w->h_ramp) {
            if (eps_foh(4, 3, 3, w->Ac, w->Bc, w->Bc, h, w->PhiR, w->Gamma0, w->Gamma1) != 0)
                return snprintf(msg, len, "out of memory for the first-order-hold step"), 1;
            w->h_ramp = h;
        }
        eps_matvec(4, 4, w->PhiR, x, a);
        eps_matvec(4, 3, w->Gamma0, in, b);
        eps_matvec(4, 3, w->Gamma1, rate, r);
        for (int i = 0; i < 4; i++) x[i] = a[i] + b[i] + r[i];
        return 0;
    }
    if (h != w->h) {
        if (eps_zoh(4, 3, w->Ac, w->Bc, h, w->Phi, w->Gamma) != 0)
            return snprintf(msg, len, "out of memory for the zero-order-hold step"), 1;
        w->h = h;
    }
    eps_matvec(4, 4, w->Phi, x, a);
    eps_matvec(4, 3, w->Gamma, in, b);
    for (int i = 0; i < 4; i++) x[i] = a[i] + b[i];
    return 0;
}

static int step(const double *v, const double *dv, int order, void *work, double *x, double h, char *msg,
                size_t len)
{
    if (advance(v, dv, order, work, x, h, msg, len) != 0) return 1;
    eps_input_increment(dv, order, EPS_N_VARS, VR_tau_driver, h, &x[4]);  /* tau_driver's rate at the end */
    return 0;
}

static double wheel_acceleration(const double *v, double tau_v, const double *x)
{
    const double twist = x[0] - x[1];
    return (tau_v - v[VR_k] * twist - v[VR_Bv] * x[2]) / v[VR_Jv];
}

/* Every output into out[VR_*] from the state x and the driver torque tau_v. The outputs are linear in (x, tau_v),
   so the same map gives their derivatives from (dx/dt, dtau_v/dt). */
static void column_outputs(const double *v, double tau_v, const double *x, double *out)
{
    const double twist = x[0] - x[1];
    out[VR_theta_sw] = x[0];
    out[VR_omega_sw] = x[2];
    out[VR_alpha_sw] = wheel_acceleration(v, tau_v, x);
    out[VR_theta_s] = x[1];
    out[VR_omega_s] = x[3];
    out[VR_torsion] = twist;
    out[VR_tau_torsion] = v[VR_k] * twist;
    out[VR_delta] = x[1] / v[VR_N1];
    out[VR_delta_dot] = x[3] / v[VR_N1];
}

static void outputs(double *v, const void *work, const double *x)
{
    (void)work;
    column_outputs(v, v[VR_tau_driver], x, v);
}

static void derivatives(const double *v, const void *work, const double *x, double *dx)
{
    (void)work;
    const double twist = x[0] - x[1];
    const double N2 = v[VR_N2];
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = wheel_acceleration(v, v[VR_tau_driver], x);
    dx[3] = (v[VR_k] * twist - pow(N2, 2) * v[VR_Bm] * x[3] + v[VR_tau_load] / v[VR_N1] + N2 * v[VR_tau_motor])
            / total_inertia(v);
}

static void pending_rates(const double *dv, double *x)
{
    x[4] = dv[VR_tau_driver];
}

/* models/column.py output_derivatives at the end of the last step: x[4] is tau_driver's rate there */
static void output_derivatives(const double *v, const void *work, const double *x, double *dout)
{
    double s[4];
    derivatives(v, work, x, s);  /* [omega_sw, omega_s, alpha_sw, alpha_s] */
    column_outputs(v, x[4], s, dout);
}

const EpsModel eps_model = {
    .identifier = EPS_MODEL_IDENTIFIER, .token = EPS_TOKEN,
    .n_vars = EPS_N_VARS, .vars = EPS_VARIABLES,
    .n_x = EPS_N_X, .n_states = EPS_N_STATES,
    .state_vrs = EPS_STATE_VRS, .derivative_vrs = EPS_DERIVATIVE_VRS, .nominals = EPS_NOMINALS,
    .work_size = sizeof(ColumnWork),
    .check = NULL, .setup = setup, .initial_state = initial_state, .step = step,
    .outputs = outputs, .derivatives = derivatives, .track_inputs = NULL, .output_derivatives = output_derivatives,
    .pending_rates = pending_rates,
};
