/* EpsEcu physics: the sampled-data ECU of fmus/eps_ecu.py, one control cycle per sample_time T.
 *
 * Paper state x = [omega_v, omega_s, theta_v - theta_s] with A, B, G of models/column.state_space, and the
 * extended state xe = [x, tau_v, tau_a] with Ae = [[A, G], [0, 0]], Be = [B; 0; 0]. Each cycle:
 *   1. time update with the command u held over the finished interval (exact zero-order hold):
 *        x3_bar = Phi3 x3 + Gam3 [u, tau_driver_known, tau_load_known],  xe_bar = Phie xe + Game u;
 *   2. correction with the sensors present now (current estimator):
 *        x3 = x3_bar + Lc (omega_s_meas - x3_bar[2]),  xe = xe_bar + Lec ([omega_s_meas, tau_torsion_meas] - Ce xe_bar),
 *        Ce = [[0 1 0 0 0], [0 0 k 0 0]];
 *   3. the new command u = -K x_hat, held until the next cycle, with x_hat by mode: off = 1 (u = 0),
 *      state_feedback = 2 (the measurements of this cycle), observer_known_inputs = 3 (x3),
 *      extended_observer = 4 (xe[1..3]).
 * The outputs depend on the internal state only. Internal state: [x3 (3), xe (5), u, x_meas (3)], all
 * discrete: Co-Simulation runs one cycle per doStep (whose size must be T), Model Exchange one per time event.
 */
#include <math.h>
#include <string.h>

#include "EpsEcu_vars.h"
#include "eps_linalg.h"

enum { MODE_OFF = 1, MODE_STATE_FEEDBACK = 2, MODE_KNOWN_INPUTS = 3, MODE_EXTENDED = 4 };
enum { X3 = 0, XE = 3, U = 8, XMEAS = 9 };  /* offsets in the internal state */

typedef struct {
    double Phi3[9], Gam3[9];   /* known-input observer, inputs [u, tau_v, tau_a], period T */
    double Phie[25], Game[5];  /* extended observer, input u, period T */
} EcuWork;

static void setup(const double *v, void *work)
{
    EcuWork *w = (EcuWork *)work;
    const double Jv = v[VR_Jv], k = v[VR_k], Bv = v[VR_Bv], N1 = v[VR_N1], N2 = v[VR_N2], Bm = v[VR_Bm];
    const double JT = v[VR_Jc] + pow(N2, 2) * v[VR_Jm] + v[VR_Jw] / pow(N1, 2);
    const double A[9] = {-Bv / Jv, 0.0, -k / Jv, 0.0, -pow(N2, 2) * Bm / JT, k / JT, 1.0, -1.0, 0.0};
    const double BG[9] = {0.0, 1.0 / Jv, 0.0, N2 / JT, 0.0, 1.0 / (N1 * JT), 0.0, 0.0, 0.0};
    double Ae[25] = {0.0}, Be[5] = {0.0};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) Ae[i * 5 + j] = A[i * 3 + j];
        Ae[i * 5 + 3] = BG[i * 3 + 1];
        Ae[i * 5 + 4] = BG[i * 3 + 2];
        Be[i] = BG[i * 3 + 0];
    }
    eps_zoh(3, 3, A, BG, v[VR_sample_time], w->Phi3, w->Gam3);
    eps_zoh(5, 1, Ae, Be, v[VR_sample_time], w->Phie, w->Game);
}

static const double *estimate(const double *v, const double *x)
{
    switch ((int)v[VR_mode]) {
    case MODE_STATE_FEEDBACK: return x + XMEAS;
    case MODE_KNOWN_INPUTS: return x + X3;
    default: return x + XE;
    }
}

static double command(const double *v, const double *x)
{
    const double *xh = estimate(v, x);
    if ((int)v[VR_mode] == MODE_OFF) return 0.0;
    return -(v[VR_K_1] * xh[0] + v[VR_K_2] * xh[1] + v[VR_K_3] * xh[2]);
}

static void measure(const double *v, double *x)
{
    x[XMEAS + 0] = v[VR_omega_sw_meas];
    x[XMEAS + 1] = v[VR_omega_s_meas];
    x[XMEAS + 2] = v[VR_torsion_meas];
}

static void initial_state(const double *v, const void *work, double *x)
{
    (void)work;
    memset(x, 0, (XMEAS + 3) * sizeof(double));
    measure(v, x);
    x[U] = command(v, x);
}

static void step(const double *v, void *work, double *x, double h)
{
    const EcuWork *w = (const EcuWork *)work;
    const double Lc[3] = {v[VR_L_1], v[VR_L_2], v[VR_L_3]};
    const double Lec[10] = {v[VR_Le_1_1], v[VR_Le_1_2], v[VR_Le_2_1], v[VR_Le_2_2], v[VR_Le_3_1],
                            v[VR_Le_3_2], v[VR_Le_4_1], v[VR_Le_4_2], v[VR_Le_5_1], v[VR_Le_5_2]};
    const double u = x[U], in3[3] = {u, v[VR_tau_driver_known], v[VR_tau_load_known]};
    double a[5], b[5];
    (void)h;  /* always the sample time T: Phi and Gamma are for T */

    eps_matvec(3, 3, w->Phi3, x + X3, a);
    eps_matvec(3, 3, w->Gam3, in3, b);
    for (int i = 0; i < 3; i++) a[i] += b[i];
    const double innov3 = v[VR_omega_s_meas] - a[1];
    for (int i = 0; i < 3; i++) x[X3 + i] = a[i] + Lc[i] * innov3;

    eps_matvec(5, 5, w->Phie, x + XE, a);
    for (int i = 0; i < 5; i++) a[i] += w->Game[i] * u;
    const double innov[2] = {v[VR_omega_s_meas] - a[1], v[VR_tau_torsion_meas] - v[VR_k] * a[2]};
    eps_matvec(5, 2, Lec, innov, b);
    for (int i = 0; i < 5; i++) x[XE + i] = a[i] + b[i];

    measure(v, x);
    x[U] = command(v, x);
}

static void outputs(double *v, const void *work, const double *x)
{
    (void)work;
    const double *xh = estimate(v, x);
    const int known = (int)v[VR_mode] == MODE_KNOWN_INPUTS;
    v[VR_tau_motor] = x[U];
    v[VR_omega_sw_hat] = xh[0];
    v[VR_omega_s_hat] = xh[1];
    v[VR_torsion_hat] = xh[2];
    v[VR_tau_driver_hat] = known ? v[VR_tau_driver_known] : x[XE + 3];
    v[VR_tau_load_hat] = known ? v[VR_tau_load_known] : x[XE + 4];
    v[VR_x3_1] = x[X3 + 0];
    v[VR_x3_2] = x[X3 + 1];
    v[VR_x3_3] = x[X3 + 2];
    v[VR_xe_1] = x[XE + 0];
    v[VR_xe_2] = x[XE + 1];
    v[VR_xe_3] = x[XE + 2];
    v[VR_xe_4] = x[XE + 3];
    v[VR_xe_5] = x[XE + 4];
}

const EpsModel eps_model = {
    .identifier = EPS_MODEL_IDENTIFIER, .token = EPS_TOKEN,
    .n_vars = EPS_N_VARS, .vars = EPS_VARIABLES,
    .n_x = EPS_N_X, .n_states = EPS_N_STATES,
    .state_vrs = EPS_STATE_VRS, .derivative_vrs = EPS_DERIVATIVE_VRS, .nominals = EPS_NOMINALS,
    .work_size = sizeof(EcuWork), .sample_time_vr = EPS_SAMPLE_TIME_VR,
    .check = NULL, .setup = setup, .initial_state = initial_state, .step = step,
    .outputs = outputs, .derivatives = NULL,
};
