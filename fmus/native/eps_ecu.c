/* EpsEcu physics: LQR assist u = -K x_hat on measurements or observer estimates, as fmus/eps_ecu.py.
 *
 * Paper state x = [omega_v, omega_s, theta_v - theta_s] with A, B, G of models/column.state_space; the
 * extended state xe = [x, tau_v, tau_a] with Ae = [[A, G], [0, 0]], Be = [B; 0; 0]; continuous-time gains:
 *   known-input observer  x3' = (A - L C1) x3 + [B G L] [u, tau_driver_known, tau_load_known, omega_s_meas]
 *   extended observer     xe' = (Ae - Le Ce) xe + [Be Le] [u, omega_s_meas, tau_torsion_meas]
 *   C1 = [0 1 0], Ce = [[0 1 0 0 0], [0 0 k 0 0]].
 * Modes: off = 1 (u = 0), state_feedback = 2 (x_hat = the measurements), observer_known_inputs = 3 (x3),
 * extended_observer = 4 (xe[1..3]); the torque estimates are xe[4..5] except in mode 3 (the known torques).
 *
 * Co-Simulation: per step the command u of the last communication point is held, the known torques are
 * held, the sensors (omega_s, tau_torsion) ramp linearly from their previous to their present values, and
 * both observers take the exact step of that (first-order hold, cached per step size); then the sensors
 * are sampled and u = -K x_hat. The outputs depend on this internal state only.
 * Model Exchange: the same observers in continuous time with u = -K x_hat at every instant.
 * Internal state x = [x3 (3), xe (5) | u, x_meas (3), y_prev (2)]: the first 8 are the continuous states.
 */
#include <math.h>
#include <string.h>

#include "EpsEcu_vars.h"
#include "eps_linalg.h"

enum { MODE_OFF = 1, MODE_STATE_FEEDBACK = 2, MODE_KNOWN_INPUTS = 3, MODE_EXTENDED = 4 };
enum { X3 = 0, XE = 3, U = 8, XMEAS = 9, YPREV = 12 };  /* offsets in x */

typedef struct {
    double A3[9], B3[12], L3[3];    /* known-input observer, inputs [u, tau_v, tau_a, omega_s] */
    double Ae[25], Be[15], Le[10];  /* extended observer, inputs [u, omega_s, tau_torsion] */
    double h;                       /* step size of the cached discretizations; 0 = none */
    double Phi3[9], G03[12], G13[3], Phie[25], G0e[15], G1e[10];
} EcuWork;

static void setup(const double *v, void *work)
{
    EcuWork *w = (EcuWork *)work;
    const double Jv = v[VR_Jv], k = v[VR_k], Bv = v[VR_Bv], N1 = v[VR_N1], N2 = v[VR_N2], Bm = v[VR_Bm];
    const double JT = v[VR_Jc] + pow(N2, 2) * v[VR_Jm] + v[VR_Jw] / pow(N1, 2);
    const double A[3][3] = {{-Bv / Jv, 0.0, -k / Jv}, {0.0, -pow(N2, 2) * Bm / JT, k / JT}, {1.0, -1.0, 0.0}};
    const double B[3] = {0.0, N2 / JT, 0.0};
    const double G[3][2] = {{1.0 / Jv, 0.0}, {0.0, 1.0 / (N1 * JT)}, {0.0, 0.0}};
    const double L[3] = {v[VR_L_1], v[VR_L_2], v[VR_L_3]};
    const double Le[5][2] = {{v[VR_Le_1_1], v[VR_Le_1_2]}, {v[VR_Le_2_1], v[VR_Le_2_2]}, {v[VR_Le_3_1], v[VR_Le_3_2]},
                             {v[VR_Le_4_1], v[VR_Le_4_2]}, {v[VR_Le_5_1], v[VR_Le_5_2]}};
    const double C1[3] = {0.0, 1.0, 0.0};
    const double Ce[2][5] = {{0.0, 1.0, 0.0, 0.0, 0.0}, {0.0, 0.0, k, 0.0, 0.0}};
    double Aext[5][5] = {{0.0}};

    memset(w, 0, sizeof *w);
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) w->A3[i * 3 + j] = A[i][j] - L[i] * C1[j];
        w->B3[i * 4 + 0] = B[i];
        w->B3[i * 4 + 1] = G[i][0];
        w->B3[i * 4 + 2] = G[i][1];
        w->B3[i * 4 + 3] = L[i];
        w->L3[i] = L[i];
        for (int j = 0; j < 3; j++) Aext[i][j] = A[i][j];
        Aext[i][3] = G[i][0];
        Aext[i][4] = G[i][1];
    }
    for (int i = 0; i < 5; i++) {
        for (int j = 0; j < 5; j++) w->Ae[i * 5 + j] = Aext[i][j] - (Le[i][0] * Ce[0][j] + Le[i][1] * Ce[1][j]);
        w->Be[i * 3 + 0] = i < 3 ? B[i] : 0.0;
        w->Be[i * 3 + 1] = w->Le[i * 2 + 0] = Le[i][0];
        w->Be[i * 3 + 2] = w->Le[i * 2 + 1] = Le[i][1];
    }
    w->h = 0.0;
}

/* x_hat by mode; `meas` are the measurements the mode state_feedback uses */
static const double *estimate(const double *v, const double *x, const double *meas)
{
    switch ((int)v[VR_mode]) {
    case MODE_STATE_FEEDBACK: return meas;
    case MODE_KNOWN_INPUTS: return x + X3;
    default: return x + XE;
    }
}

static double command(const double *v, const double *x)
{
    const double *xh = estimate(v, x, x + XMEAS);
    if ((int)v[VR_mode] == MODE_OFF) return 0.0;
    return -(v[VR_K_1] * xh[0] + v[VR_K_2] * xh[1] + v[VR_K_3] * xh[2]);
}

/* sample the sensors, then the command: the end of every step, the start of the run, and (Model Exchange)
 * every instant */
static void sample(const double *v, double *x)
{
    x[XMEAS + 0] = v[VR_omega_sw_meas];
    x[XMEAS + 1] = v[VR_omega_s_meas];
    x[XMEAS + 2] = v[VR_torsion_meas];
    x[YPREV + 0] = v[VR_omega_s_meas];
    x[YPREV + 1] = v[VR_tau_torsion_meas];
    x[U] = command(v, x);
}

static void initial_state(const double *v, const void *work, double *x)
{
    (void)work;
    memset(x, 0, (YPREV + 2) * sizeof(double));
    sample(v, x);
}

static void step(const double *v, void *work, double *x, double h)
{
    EcuWork *w = (EcuWork *)work;
    const double y[2] = {v[VR_omega_s_meas], v[VR_tau_torsion_meas]};
    const double slope[2] = {(y[0] - x[YPREV]) / h, (y[1] - x[YPREV + 1]) / h};
    const double in3[4] = {x[U], v[VR_tau_driver_known], v[VR_tau_load_known], x[YPREV]};
    const double ine[3] = {x[U], x[YPREV], x[YPREV + 1]};
    double a[5], b[5], c[5];
    if (h != w->h) {
        eps_foh(3, 4, 1, w->A3, w->B3, w->L3, h, w->Phi3, w->G03, w->G13);
        eps_foh(5, 3, 2, w->Ae, w->Be, w->Le, h, w->Phie, w->G0e, w->G1e);
        w->h = h;
    }
    eps_matvec(3, 3, w->Phi3, x + X3, a);
    eps_matvec(3, 4, w->G03, in3, b);
    for (int i = 0; i < 3; i++) x[X3 + i] = a[i] + b[i] + w->G13[i] * slope[0];
    eps_matvec(5, 5, w->Phie, x + XE, a);
    eps_matvec(5, 3, w->G0e, ine, b);
    eps_matvec(5, 2, w->G1e, slope, c);
    for (int i = 0; i < 5; i++) x[XE + i] = a[i] + b[i] + c[i];
    sample(v, x);
}

static void outputs(double *v, const void *work, const double *x)
{
    (void)work;
    const double *xh = estimate(v, x, x + XMEAS);
    const int known = (int)v[VR_mode] == MODE_KNOWN_INPUTS;
    v[VR_tau_motor] = x[U];
    v[VR_omega_sw_hat] = xh[0];
    v[VR_omega_s_hat] = xh[1];
    v[VR_torsion_hat] = xh[2];
    v[VR_tau_driver_hat] = known ? v[VR_tau_driver_known] : x[XE + 3];
    v[VR_tau_load_hat] = known ? v[VR_tau_load_known] : x[XE + 4];
}

static void derivatives(const double *v, const void *work, const double *x, double *dx)
{
    const EcuWork *w = (const EcuWork *)work;
    const double u = x[U];  /* tracked: u = -K x_hat now */
    const double in3[4] = {u, v[VR_tau_driver_known], v[VR_tau_load_known], v[VR_omega_s_meas]};
    const double ine[3] = {u, v[VR_omega_s_meas], v[VR_tau_torsion_meas]};
    double a[5], b[5];
    eps_matvec(3, 3, w->A3, x + X3, a);
    eps_matvec(3, 4, w->B3, in3, b);
    for (int i = 0; i < 3; i++) dx[X3 + i] = a[i] + b[i];
    eps_matvec(5, 5, w->Ae, x + XE, a);
    eps_matvec(5, 3, w->Be, ine, b);
    for (int i = 0; i < 5; i++) dx[XE + i] = a[i] + b[i];
}

static void track_inputs(const double *v, const void *work, double *x)
{
    (void)work;
    sample(v, x);
}

const EpsModel eps_model = {
    .identifier = EPS_MODEL_IDENTIFIER, .token = EPS_TOKEN,
    .n_vars = EPS_N_VARS, .vars = EPS_VARIABLES,
    .n_x = EPS_N_X, .n_states = EPS_N_STATES,
    .state_vrs = EPS_STATE_VRS, .derivative_vrs = EPS_DERIVATIVE_VRS, .nominals = EPS_NOMINALS,
    .work_size = sizeof(EcuWork),
    .check = NULL, .setup = setup, .initial_state = initial_state, .step = step,
    .outputs = outputs, .derivatives = derivatives, .track_inputs = track_inputs,
};
