/* EpsEcu physics: the C twin of models/ecu.py (EcuStepper); the mode table and the state layout come from
 * models/ecu.py through the generated EpsEcu_vars.h.
 *
 * Paper state x = [omega_v, omega_s, theta_v - theta_s] with A, B, G of models/column.state_space.
 *   known-input observer  x3' = (A - L C1) x3 + [B G L] [u, tau_driver_known, tau_load_known, omega_s_meas]
 *   extended observer     xe' = (Ae - Le Ce) xe + [Be Le] [u, omega_s_meas, tau_torsion_meas]
 *     xe = [x, tau_v, tau_a], Ae = [[A, G], [0, 0]]
 *   decoupled observer    xd' = (Ad - Ld Cd) xd + [Bd Ld] [u, omega_s_meas, tau_torsion_meas]
 *     xd = [x, tau_v, tau_v', tau_a, tau_a'], ramp model of both torques
 *   C1 = [0 1 0], Ce and Cd pick omega_s and k * torsion.
 * Modes (ECU_* tables): which estimate feeds u = -K x_hat (- k_ff tau_v_hat with feedforward), which torque
 * estimates are output (-1: the known inputs), u = 0 when the command is off.
 *
 * Co-Simulation: per step the command u of the last communication point is held, the known torques are
 * held, the sensors (omega_s, tau_torsion) ramp linearly from their previous to their present values, and
 * every observer takes the exact step of that (first-order hold, cached per step size); then the sensors
 * are sampled and u is recomputed. The outputs depend on this internal state only.
 * With input derivatives (models/ecu.py step_linear) the sensors ramp from their last sample to their values at
 * the end of the step, the known torques ramp with their rates and u ramps with the slope announced as the
 * output derivative of tau_motor (the slope its receiver gets); the output derivatives are the observers'
 * derivatives at the last sample, the measured state's slope over the last step and the known torques' rates.
 * With derivatives of order 2 or 3 (models/ecu.py step_poly) the command law runs continuously within the step:
 * u(t) = -K x_hat(t), and each observer with the observers the command reads is one linear system driven by the
 * input polynomials, stepped exactly (eps_poly, cached per mode and step size); output derivatives at the end of
 * the step from the end state and the inputs and rates there (kept in x: known_rate, x_meas_rate).
 * sampling = start_of_step (models/ecu.py step_sampled): the inputs are the samples at the step's start t; the
 * observers take the held step over the interval before (the sample before to this one, with the command and the
 * known torques of then), the command for t + h is the mode's from the estimate at t, and the estimate outputs
 * are the observers advanced to t + h by their zero-order-hold models (predicted). Input derivatives play no
 * part (a sample is a value) and the command, held until the next sample, has derivative 0.
 * Model Exchange: the same observers in continuous time with u computed at every instant.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "EpsEcu_vars.h"
#include "eps_linalg.h"

typedef struct {
    int n, m;            /* states, inputs v */
    double F[49], Bin[49], B1[14];   /* x' = F x + Bin v; B1: the sensor columns of Bin */
    double Phi[49], G0[49], G1[14];  /* the cached first-order-hold step */
    double PhiR[49], G0R[49], G1R[49];  /* ... and that of every input ramping (input derivatives) */
} Observer;

#define ECU_N_OBS (ECU_N_X3 + ECU_N_XE + ECU_N_XD)  /* x3, xe, xd: the first states of x */
#define ECU_N_POLY_IN 7  /* models/ecu.py POLY_INPUTS: the known torques, the sensors, the measured state */

/* models/ecu.py EcuStepper.poly_blocks: one observer and the observers the command reads, stepped together */
typedef struct {
    int n, idx[ECU_N_OBS];   /* the block's states in x */
    int first, count;        /* the observer it updates */
    double Phi[ECU_N_OBS * ECU_N_OBS], Gamma[(EPS_MAX_ORDER + 1) * ECU_N_OBS * ECU_N_POLY_IN];
} PolyBlock;

/* a zero-order-hold model that carries an estimate over one step (sampling start_of_step) */
typedef struct {
    int n, m;
    double A[49], B[21], Phi[49], Gamma[21];
} Model;

typedef struct {
    Observer known, ext, dec;
    Model column, extended, decoupled;   /* models/ecu.py prediction_models */
    double h_predict;    /* step size of the models' cached discretization; 0 = none */
    double h;            /* step size of the cached discretizations; 0 = none */
    double h_ramp;       /* the same for the ramps of every input */
    double h_poly;       /* the same for the polynomial step of mode poly_mode */
    int poly_mode;
    PolyBlock poly[3];   /* x3, xe, xd, each with the observers the command reads */
} EcuWork;

/* F = Ax - Lx C, Bin = [Bx | Lx] for the outputs omega_s (state 1) and k * torsion (state 2) */
static void two_sensor_observer(Observer *o, int n, const double *Ax, const double *Bx, const double *Lx, double k)
{
    o->n = n;
    o->m = 3;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) o->F[i * n + j] = Ax[i * n + j];
        o->F[i * n + 1] -= Lx[i * 2 + 0];
        o->F[i * n + 2] -= Lx[i * 2 + 1] * k;
        o->Bin[i * 3 + 0] = Bx[i];
        o->Bin[i * 3 + 1] = o->B1[i * 2 + 0] = Lx[i * 2 + 0];
        o->Bin[i * 3 + 2] = o->B1[i * 2 + 1] = Lx[i * 2 + 1];
    }
}

/* The values of the gain whose value references are vr (ECU_GAIN_*, rows first), into out. */
static void gather(const double *v, const unsigned *vr, int n, double *out)
{
    for (int i = 0; i < n; i++) out[i] = v[vr[i]];
}

static void setup(const double *v, void *work)
{
    EcuWork *w = (EcuWork *)work;
    const double Jv = v[VR_Jv], k = v[VR_k], Bv = v[VR_Bv], N1 = v[VR_N1], N2 = v[VR_N2], Bm = v[VR_Bm];
    const double JT = v[VR_Jc] + pow(N2, 2) * v[VR_Jm] + v[VR_Jw] / pow(N1, 2);
    const double A[3][3] = {{-Bv / Jv, 0.0, -k / Jv}, {0.0, -pow(N2, 2) * Bm / JT, k / JT}, {1.0, -1.0, 0.0}};
    const double B[3] = {0.0, N2 / JT, 0.0};
    const double G[3][2] = {{1.0 / Jv, 0.0}, {0.0, 1.0 / (N1 * JT)}, {0.0, 0.0}};
    double L[ECU_N_GAIN_L], Le[ECU_N_GAIN_Le], Ld[ECU_N_GAIN_Ld];
    double Ae[25] = {0.0}, Be[5] = {0.0}, Ad[49] = {0.0}, Bd[7] = {0.0};

    gather(v, ECU_GAIN_L, ECU_N_GAIN_L, L);
    gather(v, ECU_GAIN_Le, ECU_N_GAIN_Le, Le);
    gather(v, ECU_GAIN_Ld, ECU_N_GAIN_Ld, Ld);
    memset(w, 0, sizeof *w);
    w->known.n = 3;
    w->known.m = 4;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            w->known.F[i * 3 + j] = A[i][j] - (j == 1 ? L[i] : 0.0);
            Ae[i * 5 + j] = Ad[i * 7 + j] = A[i][j];
        }
        w->known.Bin[i * 4 + 0] = Be[i] = Bd[i] = B[i];
        w->known.Bin[i * 4 + 1] = G[i][0];
        w->known.Bin[i * 4 + 2] = G[i][1];
        w->known.Bin[i * 4 + 3] = w->known.B1[i] = L[i];
        Ae[i * 5 + 3] = Ad[i * 7 + 3] = G[i][0];
        Ae[i * 5 + 4] = Ad[i * 7 + 5] = G[i][1];
    }
    Ad[3 * 7 + 4] = Ad[5 * 7 + 6] = 1.0;
    two_sensor_observer(&w->ext, 5, Ae, Be, Le, k);
    two_sensor_observer(&w->dec, 7, Ad, Bd, Ld, k);
    w->column.n = w->column.m = 3;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) w->column.A[i * 3 + j] = A[i][j];
        w->column.B[i * 3 + 0] = B[i];
        w->column.B[i * 3 + 1] = G[i][0];
        w->column.B[i * 3 + 2] = G[i][1];
    }
    w->extended.n = 5;
    w->decoupled.n = 7;
    w->extended.m = w->decoupled.m = 1;
    memcpy(w->extended.A, Ae, sizeof Ae);
    memcpy(w->extended.B, Be, sizeof Be);
    memcpy(w->decoupled.A, Ad, sizeof Ad);
    memcpy(w->decoupled.B, Bd, sizeof Bd);
    w->h = 0.0;
}

static double torque_at(const double *v, const double *x, int at, unsigned known_vr)
{
    return at < 0 ? v[known_vr] : x[at];
}

static double command(const double *v, const double *x)
{
    const int mode = (int)v[VR_mode];
    const double *xh = x + ECU_ESTIMATE_AT[mode];
    double u;
    if (!ECU_COMMAND_ON[mode]) return 0.0;
    u = -(v[ECU_GAIN_K[0]] * xh[0] + v[ECU_GAIN_K[1]] * xh[1] + v[ECU_GAIN_K[2]] * xh[2]);
    if (ECU_FEEDFORWARD[mode]) u -= v[ECU_GAIN_k_ff] * torque_at(v, x, ECU_DRIVER_TORQUE_AT[mode], VR_tau_driver_known);
    return u;
}

/* sensor noise as models/ecu.py sensor_noise: counter-based splitmix64 hashes, then Box-Muller */
static uint64_t mix64(uint64_t z)
{
    z += 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double sensor_noise(double seed, int channel, double tick)
{
    const uint64_t key = mix64((uint64_t)(int64_t)seed ^ mix64(((uint64_t)channel << 40) + (uint64_t)tick));
    const double u1 = ((double)(mix64(key) >> 11) + 0.5) * 0x1p-53;
    const double u2 = (double)(mix64(key ^ 0xD1B54A32D192ED03ull) >> 11) * 0x1p-53;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * 3.141592653589793 * u2);
}

/* the sensors (omega_s, tau_torsion) as the observers read sample `tick` */
static void read_sensors(const double *v, double tick, double *y)
{
    const double rms[2] = {v[VR_noise_omega_s], v[VR_noise_tau_torsion]};
    y[0] = v[VR_omega_s_meas];
    y[1] = v[VR_tau_torsion_meas];
    for (int i = 0; i < 2; i++)
        if (rms[i] > 0.0) y[i] += rms[i] * sensor_noise(v[VR_noise_seed], i, tick);
}

/* store the sensors as read and the measurements, then the command: the end of every step, the start of
 * the run, and (Model Exchange, no noise) every instant */
static void sample(const double *v, double *x, const double *y)
{
    x[ECU_X_MEAS + 0] = v[VR_omega_sw_meas];
    x[ECU_X_MEAS + 1] = v[VR_omega_s_meas];
    x[ECU_X_MEAS + 2] = v[VR_torsion_meas];
    x[ECU_Y_PREV + 0] = y[0];
    x[ECU_Y_PREV + 1] = y[1];
    x[ECU_U] = command(v, x);
}

static void initial_state(const double *v, const void *work, double *x)
{
    double y[2];
    (void)work;
    memset(x, 0, EPS_N_X * sizeof(double));
    read_sensors(v, 0.0, y);
    sample(v, x, y);
}

/* x = Phi x + G0 in + G1 slope: one observer's first-order-hold step with q ramping inputs */
static void hold_step(const Observer *o, const double *Phi, const double *G0, const double *G1, int q, double *x,
                      const double *in, const double *slope)
{
    double a[7], b[7], c[7];
    eps_matvec(o->n, o->n, Phi, x, a);
    eps_matvec(o->n, o->m, G0, in, b);
    eps_matvec(o->n, q, G1, slope, c);
    for (int i = 0; i < o->n; i++) x[i] = a[i] + b[i] + c[i];
}

/* the step of the sensors ramping (G1: their columns), and that of every input ramping (input derivatives) */
static void observer_step(const Observer *o, double *x, const double *in, const double *slope)
{
    hold_step(o, o->Phi, o->G0, o->G1, o->m == 4 ? 1 : 2, x, in, slope);
}

static void ramp_step(const Observer *o, double *x, const double *in, const double *slope)
{
    hold_step(o, o->PhiR, o->G0R, o->G1R, o->m, x, in, slope);
}

static void observer_derivatives(const Observer *o, const double *x, const double *in, double *dx);

/* d/dt of the whole internal state as far as outputs need it: the observers at the last sample (u held, the
 * sensors as sampled), the measured state's slope of the last step; 0 elsewhere */
static void state_rates(const double *v, const EcuWork *w, const double *x, double *rate)
{
    const double in3[4] = {x[ECU_U], v[VR_tau_driver_known], v[VR_tau_load_known], x[ECU_Y_PREV]};
    const double in2[3] = {x[ECU_U], x[ECU_Y_PREV], x[ECU_Y_PREV + 1]};
    memset(rate, 0, EPS_N_X * sizeof(double));
    observer_derivatives(&w->known, x + ECU_X3, in3, rate + ECU_X3);
    observer_derivatives(&w->ext, x + ECU_XE, in2, rate + ECU_XE);
    observer_derivatives(&w->dec, x + ECU_XD, in2, rate + ECU_XD);
    for (int i = 0; i < 3; i++) rate[ECU_X_MEAS + i] = x[ECU_X_MEAS_RATE + i];
}

/* d/dt of [tau_motor, omega_sw_hat, omega_s_hat, torsion_hat, tau_driver_hat, tau_load_hat] */
static void output_rates(const double *v, const EcuWork *w, const double *x, const double *known_rate, double *r)
{
    double rate[EPS_N_X];
    const int mode = (int)v[VR_mode];
    const int d = ECU_DRIVER_TORQUE_AT[mode], l = ECU_LOAD_TORQUE_AT[mode];
    state_rates(v, w, x, rate);
    const double *xr = rate + ECU_ESTIMATE_AT[mode];
    r[1] = xr[0];
    r[2] = xr[1];
    r[3] = xr[2];
    r[4] = d < 0 ? known_rate[0] : rate[d];
    r[5] = l < 0 ? known_rate[1] : rate[l];
    r[0] = 0.0;
    if (ECU_COMMAND_ON[mode] && (int)v[VR_sampling] == SAMPLING_END_OF_STEP) {   /* start_of_step holds u */
        r[0] = -(v[ECU_GAIN_K[0]] * xr[0] + v[ECU_GAIN_K[1]] * xr[1] + v[ECU_GAIN_K[2]] * xr[2]);
        if (ECU_FEEDFORWARD[mode]) r[0] -= v[ECU_GAIN_k_ff] * r[4];
    }
}

/* models/ecu.py EcuStepper.step_linear */
static int step_linear(const double *v, const double *dv, EcuWork *w, double *x, double h)
{
    Observer *obs[3] = {&w->known, &w->ext, &w->dec};
    const double known_rate[2] = {dv[VR_tau_driver_known], dv[VR_tau_load_known]};
    double r[6], end[EPS_N_VARS], y[2];
    if (h != w->h_ramp) {
        for (int i = 0; i < 3; i++)
            if (eps_foh(obs[i]->n, obs[i]->m, obs[i]->m, obs[i]->F, obs[i]->Bin, obs[i]->Bin, h, obs[i]->PhiR,
                        obs[i]->G0R, obs[i]->G1R) != 0) return 1;
        w->h_ramp = h;
    }
    output_rates(v, w, x, known_rate, r);
    for (unsigned i = 0; i < EPS_N_VARS; i++) end[i] = v[i] + h * dv[i];  /* the inputs at the end of the step */
    read_sensors(end, x[ECU_TICK] + 1.0, y);
    x[ECU_TICK] += 1.0;
    const double slope[2] = {(y[0] - x[ECU_Y_PREV]) / h, (y[1] - x[ECU_Y_PREV + 1]) / h};
    const double in3[4] = {x[ECU_U], v[VR_tau_driver_known], v[VR_tau_load_known], x[ECU_Y_PREV]};
    const double s3[4] = {r[0], known_rate[0], known_rate[1], slope[0]};
    const double in2[3] = {x[ECU_U], x[ECU_Y_PREV], x[ECU_Y_PREV + 1]};
    const double s2[3] = {r[0], slope[0], slope[1]};
    ramp_step(&w->known, x + ECU_X3, in3, s3);
    ramp_step(&w->ext, x + ECU_XE, in2, s2);
    ramp_step(&w->dec, x + ECU_XD, in2, s2);
    x[ECU_X_MEAS_RATE + 0] = dv[VR_omega_sw_meas];
    x[ECU_X_MEAS_RATE + 1] = dv[VR_omega_s_meas];
    x[ECU_X_MEAS_RATE + 2] = dv[VR_torsion_meas];
    x[ECU_KNOWN_RATE + 0] = known_rate[0];
    x[ECU_KNOWN_RATE + 1] = known_rate[1];
    sample(end, x, y);
    return 0;
}

/* the FMU inputs in models/ecu.py POLY_INPUTS order */
static const unsigned POLY_VRS[ECU_N_POLY_IN] = {VR_tau_driver_known, VR_tau_load_known, VR_omega_s_meas,
                                                 VR_tau_torsion_meas, VR_omega_sw_meas, VR_omega_s_meas,
                                                 VR_torsion_meas};

static void add_observer(const Observer *o, int first, const int *w_cols, double *F, double *Bu, double *Bw)
{
    for (int i = 0; i < o->n; i++) {
        for (int j = 0; j < o->n; j++) F[(first + i) * ECU_N_OBS + first + j] = o->F[i * o->n + j];
        Bu[first + i] = o->Bin[i * o->m];
        for (int j = 1; j < o->m; j++) Bw[(first + i) * ECU_N_POLY_IN + w_cols[j - 1]] = o->Bin[i * o->m + j];
    }
}

/* models/ecu.py EcuStepper.closed_loop: X' = A X + B w with the mode's command u = cx X + cw w at every instant */
static void closed_loop(const double *v, const EcuWork *w, int mode, double *A, double *B)
{
    static const int KNOWN_COLS[3] = {0, 1, 2}, TWO_COLS[2] = {2, 3};
    double Bu[ECU_N_OBS] = {0.0}, cx[ECU_N_OBS] = {0.0}, cw[ECU_N_POLY_IN] = {0.0};
    double K[ECU_N_GAIN_K];
    gather(v, ECU_GAIN_K, ECU_N_GAIN_K, K);
    memset(A, 0, sizeof(double) * ECU_N_OBS * ECU_N_OBS);
    memset(B, 0, sizeof(double) * ECU_N_OBS * ECU_N_POLY_IN);
    add_observer(&w->known, ECU_X3, KNOWN_COLS, A, Bu, B);
    add_observer(&w->ext, ECU_XE, TWO_COLS, A, Bu, B);
    add_observer(&w->dec, ECU_XD, TWO_COLS, A, Bu, B);
    if (ECU_COMMAND_ON[mode]) {
        const int at = ECU_ESTIMATE_AT[mode], d = ECU_DRIVER_TORQUE_AT[mode];
        for (int i = 0; i < 3; i++) {
            if (at == ECU_X_MEAS) cw[4 + i] = -K[i];
            else cx[at + i] = -K[i];
        }
        if (ECU_FEEDFORWARD[mode]) {
            if (d < 0) cw[0] -= v[ECU_GAIN_k_ff];
            else cx[d] -= v[ECU_GAIN_k_ff];
        }
    }
    for (int i = 0; i < ECU_N_OBS; i++) {
        for (int j = 0; j < ECU_N_OBS; j++) A[i * ECU_N_OBS + j] += Bu[i] * cx[j];
        for (int j = 0; j < ECU_N_POLY_IN; j++) B[i * ECU_N_POLY_IN + j] += Bu[i] * cw[j];
    }
}

/* models/ecu.py EcuStepper.step_poly: the command law u(t) runs continuously; the exact step of the 15 observer
 * states driven by the 7 input polynomials, then the inputs sampled at the end */
static int step_poly(const double *v, const double *dv, int order, EcuWork *w, double *x, double h, char *msg,
                     size_t len)
{
    const int mode = (int)v[VR_mode];
    double in[ECU_N_POLY_IN], X[ECU_N_OBS], b[ECU_N_OBS], end[EPS_N_VARS], y[2];
    if (v[VR_noise_omega_s] > 0.0 || v[VR_noise_tau_torsion] > 0.0) {
        const int first = v[VR_noise_omega_s] > 0.0;
        return snprintf(msg, len, "%s = %g: sensor noise models sampled sensors and needs held or order-1 inputs, "
                        "not input derivatives of order %d", first ? "noise_omega_s" : "noise_tau_torsion",
                        first ? v[VR_noise_omega_s] : v[VR_noise_tau_torsion], order), 1;
    }
    if (h != w->h_poly || mode != w->poly_mode) {
        static const int FIRST[3] = {ECU_X3, ECU_XE, ECU_XD}, COUNT[3] = {ECU_N_X3, ECU_N_XE, ECU_N_XD};
        double A[ECU_N_OBS * ECU_N_OBS], B[ECU_N_OBS * ECU_N_POLY_IN], Ab[ECU_N_OBS * ECU_N_OBS],
               Bb[ECU_N_OBS * ECU_N_POLY_IN];
        int read[3];
        closed_loop(v, w, mode, A, B);
        for (int o = 0; o < 3; o++) {
            read[o] = ECU_COMMAND_ON[mode] && ((ECU_ESTIMATE_AT[mode] == FIRST[o])
                      || (ECU_FEEDFORWARD[mode] && ECU_DRIVER_TORQUE_AT[mode] >= FIRST[o]
                          && ECU_DRIVER_TORQUE_AT[mode] < FIRST[o] + COUNT[o]));
        }
        for (int o = 0; o < 3; o++) {
            PolyBlock *pb = &w->poly[o];
            pb->n = 0;
            pb->first = FIRST[o];
            pb->count = COUNT[o];
            for (int q = 0; q < 3; q++)
                if (q == o || read[q])
                    for (int i = 0; i < COUNT[q]; i++) pb->idx[pb->n++] = FIRST[q] + i;
            for (int i = 0; i < pb->n; i++) {
                for (int j = 0; j < pb->n; j++) Ab[i * pb->n + j] = A[pb->idx[i] * ECU_N_OBS + pb->idx[j]];
                for (int j = 0; j < ECU_N_POLY_IN; j++) Bb[i * ECU_N_POLY_IN + j] = B[pb->idx[i] * ECU_N_POLY_IN + j];
            }
            if (eps_poly(pb->n, ECU_N_POLY_IN, EPS_MAX_ORDER, Ab, Bb, h, pb->Phi, pb->Gamma) != 0)
                return snprintf(msg, len, "out of memory for the polynomial step"), 1;
        }
        w->h_poly = h;
        w->poly_mode = mode;
    }
    for (int o = 0; o < 3; o++) {
        const PolyBlock *pb = &w->poly[o];
        double xb[ECU_N_OBS], a[ECU_N_OBS];
        for (int i = 0; i < pb->n; i++) xb[i] = x[pb->idx[i]];
        eps_matvec(pb->n, pb->n, pb->Phi, xb, a);
        for (int k = 0; k <= EPS_MAX_ORDER; k++) {
            for (int j = 0; j < ECU_N_POLY_IN; j++)
                in[j] = k == 0 ? v[POLY_VRS[j]] : k <= order ? dv[(k - 1) * EPS_N_VARS + POLY_VRS[j]] : 0.0;
            eps_matvec(pb->n, ECU_N_POLY_IN, pb->Gamma + k * pb->n * ECU_N_POLY_IN, in, b);
            for (int i = 0; i < pb->n; i++) a[i] += b[i];
        }
        for (int i = 0; i < pb->n; i++)
            if (pb->idx[i] >= pb->first && pb->idx[i] < pb->first + pb->count) X[pb->idx[i]] = a[i];
    }
    memcpy(x, X, sizeof X);
    /* the inputs at the end of the step and their rates there */
    memcpy(end, v, sizeof end);
    for (int j = 0; j < ECU_N_POLY_IN; j++) {
        const unsigned vr = POLY_VRS[j];
        double rate;
        end[vr] = v[vr] + eps_input_increment(dv, order, EPS_N_VARS, vr, h, &rate);
        if (j < 2) x[ECU_KNOWN_RATE + j] = rate;
        if (j >= 4) x[ECU_X_MEAS_RATE + j - 4] = rate;
    }
    x[ECU_TICK] += 1.0;
    y[0] = end[VR_omega_s_meas];
    y[1] = end[VR_tau_torsion_meas];
    sample(end, x, y);
    return 0;
}

static int step_held(const double *v, EcuWork *w, double *x, double h, char *msg, size_t len);
static int step_sampled(const double *v, EcuWork *w, double *x, double h, char *msg, size_t len);

static int step(const double *v, const double *dv, int order, void *work, double *x, double h, char *msg,
                size_t len)
{
    EcuWork *w = (EcuWork *)work;
    if ((int)v[VR_sampling] == SAMPLING_START_OF_STEP)   /* a sample is a value: input derivatives play no part */
        return step_sampled(v, w, x, h, msg, len);
    if (order >= 2) return step_poly(v, dv, order, w, x, h, msg, len);
    if (order == 1) {
        if (step_linear(v, dv, w, x, h) != 0) return snprintf(msg, len, "out of memory for the first-order hold"), 1;
        return 0;
    }
    return step_held(v, w, x, h, msg, len);
}

/* models/ecu.py EcuStepper.step_held: the inputs held, the sensors ramping from their last sample */
static int step_held(const double *v, EcuWork *w, double *x, double h, char *msg, size_t len)
{
    Observer *obs[3] = {&w->known, &w->ext, &w->dec};
    double y[2];
    if (h != w->h) {
        for (int i = 0; i < 3; i++)
            if (eps_foh(obs[i]->n, obs[i]->m, obs[i]->m == 4 ? 1 : 2, obs[i]->F, obs[i]->Bin, obs[i]->B1, h,
                        obs[i]->Phi, obs[i]->G0, obs[i]->G1) != 0)
                return snprintf(msg, len, "out of memory for the first-order hold"), 1;
        w->h = h;
    }
    read_sensors(v, x[ECU_TICK] + 1.0, y);
    x[ECU_TICK] += 1.0;
    const double slope[2] = {(y[0] - x[ECU_Y_PREV]) / h, (y[1] - x[ECU_Y_PREV + 1]) / h};
    const double in3[4] = {x[ECU_U], v[VR_tau_driver_known], v[VR_tau_load_known], x[ECU_Y_PREV]};
    const double in2[3] = {x[ECU_U], x[ECU_Y_PREV], x[ECU_Y_PREV + 1]};
    observer_step(&w->known, x + ECU_X3, in3, slope);
    observer_step(&w->ext, x + ECU_XE, in2, slope);
    observer_step(&w->dec, x + ECU_XD, in2, slope);
    for (int i = 0; i < 3; i++) x[ECU_X_MEAS_RATE + i] = 0.0;
    x[ECU_KNOWN_RATE + 0] = x[ECU_KNOWN_RATE + 1] = 0.0;
    sample(v, x, y);
    return 0;
}

/* the models' zero-order-hold steps of length h (cached) */
static int prediction(EcuWork *w, double h)
{
    Model *models[3] = {&w->column, &w->extended, &w->decoupled};
    if (h == w->h_predict) return 0;
    for (int i = 0; i < 3; i++)
        if (eps_zoh(models[i]->n, models[i]->m, models[i]->A, models[i]->B, h, models[i]->Phi, models[i]->Gamma) != 0)
            return 1;
    w->h_predict = h;
    return 0;
}

/* models/ecu.py EcuStepper.step_sampled */
static int step_sampled(const double *v, EcuWork *w, double *x, double h, char *msg, size_t len)
{
    const double applied = x[ECU_U];   /* the command the plant applies over this step */
    if (x[ECU_PRIMED] != 0.0) {
        double before[EPS_N_VARS];   /* the sensors now, the known torques of the step before */
        memcpy(before, v, sizeof before);
        before[VR_tau_driver_known] = x[ECU_KNOWN_PREV];
        before[VR_tau_load_known] = x[ECU_KNOWN_PREV + 1];
        x[ECU_U] = x[ECU_U_PREV];
        if (step_held(before, w, x, h, msg, len) != 0) return 1;
    } else {   /* the first step: the inputs now are the sample at the start */
        double y[2];
        read_sensors(v, x[ECU_TICK], y);
        sample(v, x, y);
    }
    x[ECU_PRIMED] = 1.0;
    x[ECU_U_PREV] = applied;
    x[ECU_KNOWN_PREV] = v[VR_tau_driver_known];
    x[ECU_KNOWN_PREV + 1] = v[VR_tau_load_known];
    x[ECU_U] = command(v, x);
    x[ECU_H] = h;
    if (prediction(w, h) != 0) return snprintf(msg, len, "out of memory for the prediction"), 1;
    return 0;
}

/* ahead = one estimate carried over the step by its model: Phi x + Gamma in */
static void carry(const Model *m, const double *x, const double *in, double *ahead)
{
    double a[7], b[7];
    eps_matvec(m->n, m->n, m->Phi, x, a);
    eps_matvec(m->n, m->m, m->Gamma, in, b);
    for (int i = 0; i < m->n; i++) ahead[i] = a[i] + b[i];
}

/* models/ecu.py EcuStepper.predicted: the estimates at the end of the step just taken (start_of_step). The
 * models' steps are a cache of the work (rebuilt here after a setup, say when an FMU state with other parameters
 * is restored); were there no memory for them, the estimates would stay those of the step's start. */
static void predicted(const double *v, EcuWork *w, const double *x, double *ahead)
{
    const int mode = (int)v[VR_mode];
    const double u = x[ECU_U_PREV];
    memcpy(ahead, x, EPS_N_X * sizeof(double));
    if ((int)v[VR_sampling] != SAMPLING_START_OF_STEP || x[ECU_PRIMED] == 0.0 || prediction(w, x[ECU_H]) != 0) return;
    const double known[3] = {u, v[VR_tau_driver_known], v[VR_tau_load_known]};
    const double torques[3] = {u, torque_at(v, x, ECU_DRIVER_TORQUE_AT[mode], VR_tau_driver_known),
                               torque_at(v, x, ECU_LOAD_TORQUE_AT[mode], VR_tau_load_known)};
    carry(&w->column, x + ECU_X3, known, ahead + ECU_X3);
    carry(&w->column, x + ECU_X_MEAS, torques, ahead + ECU_X_MEAS);
    carry(&w->extended, x + ECU_XE, &u, ahead + ECU_XE);
    carry(&w->decoupled, x + ECU_XD, &u, ahead + ECU_XD);
}

static void outputs(double *v, const void *work, const double *now)
{
    const int mode = (int)v[VR_mode];
    double x[EPS_N_X];
    predicted(v, (EcuWork *)work, now, x);   /* the work is the instance's own: its cache may be filled here */
    const double *xh = x + ECU_ESTIMATE_AT[mode];
    v[VR_tau_motor] = x[ECU_U];
    v[VR_omega_sw_hat] = xh[0];
    v[VR_omega_s_hat] = xh[1];
    v[VR_torsion_hat] = xh[2];
    v[VR_tau_driver_hat] = torque_at(v, x, ECU_DRIVER_TORQUE_AT[mode], VR_tau_driver_known);
    v[VR_tau_load_hat] = torque_at(v, x, ECU_LOAD_TORQUE_AT[mode], VR_tau_load_known);
}

static void observer_derivatives(const Observer *o, const double *x, const double *in, double *dx)
{
    double a[7], b[7];
    eps_matvec(o->n, o->n, o->F, x, a);
    eps_matvec(o->n, o->m, o->Bin, in, b);
    for (int i = 0; i < o->n; i++) dx[i] = a[i] + b[i];
}

static void derivatives(const double *v, const void *work, const double *x, double *dx)
{
    const EcuWork *w = (const EcuWork *)work;
    const double u = x[ECU_U];  /* tracked: u computed now */
    const double in3[4] = {u, v[VR_tau_driver_known], v[VR_tau_load_known], v[VR_omega_s_meas]};
    const double in2[3] = {u, v[VR_omega_s_meas], v[VR_tau_torsion_meas]};
    observer_derivatives(&w->known, x + ECU_X3, in3, dx + ECU_X3);
    observer_derivatives(&w->ext, x + ECU_XE, in2, dx + ECU_XE);
    observer_derivatives(&w->dec, x + ECU_XD, in2, dx + ECU_XD);
}

static void track_inputs(const double *v, const void *work, double *x)
{
    const double y[2] = {v[VR_omega_s_meas], v[VR_tau_torsion_meas]};
    (void)work;
    sample(v, x, y);
}

static void pending_rates(const double *dv, double *x)
{
    x[ECU_X_MEAS_RATE + 0] = dv[VR_omega_sw_meas];
    x[ECU_X_MEAS_RATE + 1] = dv[VR_omega_s_meas];
    x[ECU_X_MEAS_RATE + 2] = dv[VR_torsion_meas];
    x[ECU_KNOWN_RATE + 0] = dv[VR_tau_driver_known];
    x[ECU_KNOWN_RATE + 1] = dv[VR_tau_load_known];
}

static void output_derivatives(const double *v, const void *work, const double *x, double *dout)
{
    const double known_rate[2] = {x[ECU_KNOWN_RATE], x[ECU_KNOWN_RATE + 1]};
    double r[6];
    output_rates(v, (const EcuWork *)work, x, known_rate, r);
    dout[VR_tau_motor] = r[0];
    dout[VR_omega_sw_hat] = r[1];
    dout[VR_omega_s_hat] = r[2];
    dout[VR_torsion_hat] = r[3];
    dout[VR_tau_driver_hat] = r[4];
    dout[VR_tau_load_hat] = r[5];
}

const EpsModel eps_model = {
    .identifier = EPS_MODEL_IDENTIFIER, .token = EPS_TOKEN,
    .n_vars = EPS_N_VARS, .vars = EPS_VARIABLES,
    .n_x = EPS_N_X, .n_states = EPS_N_STATES,
    .state_vrs = EPS_STATE_VRS, .derivative_vrs = EPS_DERIVATIVE_VRS, .nominals = EPS_NOMINALS,
    .work_size = sizeof(EcuWork),
    .check = NULL, .setup = setup, .initial_state = initial_state, .step = step,
    .outputs = outputs, .derivatives = derivatives, .track_inputs = track_inputs,
    .output_derivatives = output_derivatives, .pending_rates = pending_rates,
};
