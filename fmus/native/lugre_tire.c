/* LuGreTire physics: modified LuGre self-aligning torque plus the sticking torque (paper eqs. (9)-(23)),
 * operation for operation as models/tire.py (TireModel.coefficients / step / derivatives / outputs).
 *
 * State z = [zbar_y, zhat_y, z_z]; inputs delta, delta_dot, v. With the inputs frozen each state
 * equation is linear in its own state,  z_i' = a_i - b_i z_i (+ c zbar_y for zhat_y),  so the
 * Co-Simulation step is the exact exponential update; Model Exchange returns the same right-hand side.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "LuGreTire_vars.h"

enum { MODE_CONSISTENT = 1, MODE_PAPER = 2 };
#define N_MOMENTS 18

typedef struct {
    double piece[3][4];          /* (a, b, c0, c1): f_n = c0 + c1 zeta on [a, b] */
    double moments[N_MOMENTS];   /* M_n = int zeta^n f_n */
    double Fn, G, H, GFL;        /* normal load, first and second moments, G / (Fn L) */
} TireWork;

typedef struct {
    double beta, vry;
    double a1, b1, a2, b2, c, a3, b3;
} Coefficients;

/* ---- load distribution (LoadDistribution) ------------------------------------------------ */

static double moment(const TireWork *w, int n)
{
    double total = 0.0;
    for (int i = 0; i < 3; i++) {
        const double a = w->piece[i][0], b = w->piece[i][1], c0 = w->piece[i][2], c1 = w->piece[i][3];
        total += c0 * (pow(b, n + 1) - pow(a, n + 1)) / (n + 1) + c1 * (pow(b, n + 2) - pow(a, n + 2)) / (n + 2);
    }
    return total;
}

/* (I0, I1, Z D0, Z D1) with I_n = int zeta^n f_n exp(-zeta/Z) and D_n = M_n - I_n. */
static void weighted(const TireWork *w, double Z, double out[4])
{
    const double L = w->piece[2][1];
    if (Z >= 2 * L) {  /* moment series, no cancellation */
        const double eps = 1.0 / Z;
        double zd0 = 0.0, zd1 = 0.0, term = 1.0;
        for (int k = 1; k < 16; k++) {
            zd0 += term * w->moments[k];
            zd1 += term * w->moments[k + 1];
            term *= -eps / (k + 1);
        }
        out[0] = w->Fn - zd0 * eps;
        out[1] = w->G - zd1 * eps;
        out[2] = zd0;
        out[3] = zd1;
        return;
    }
    double I0 = 0.0, I1 = 0.0;
    for (int i = 0; i < 3; i++) {
        const double a = w->piece[i][0], b = w->piece[i][1], c0 = w->piece[i][2], c1 = w->piece[i][3];
        const double Ea = exp(-a / Z), Eb = exp(-b / Z);
        const double F0 = Z * (Ea - Eb);
        const double F1 = Z * (Ea * (a + Z) - Eb * (b + Z));
        const double F2 = Z * (Ea * (a * a + 2 * Z * a + 2 * Z * Z) - Eb * (b * b + 2 * Z * b + 2 * Z * Z));
        I0 += c0 * F0 + c1 * F1;
        I1 += c0 * F1 + c1 * F2;
    }
    out[0] = I0;
    out[1] = I1;
    out[2] = Z * (w->Fn - I0);
    out[3] = Z * (w->G - I1);
}

/* Powers are written pow(x, 2) where the Python writes x ** 2, so both round alike. */

/* ---- algebraic pieces -------------------------------------------------------------------- */

static double stribeck(const double *v, double vrx, double vry)
{
    const double n = hypot(vrx, vry);
    if (n == 0.0) return v[VR_mu_sy];
    const double mkx = v[VR_mu_kx], mky = v[VR_mu_ky], msx = v[VR_mu_sx], msy = v[VR_mu_sy];
    const double gk = hypot(pow(mkx, 2) * vrx, pow(mky, 2) * vry) / hypot(mkx * vrx, mky * vry);
    const double gs = hypot(pow(msx, 2) * vrx, pow(msy, 2) * vry) / hypot(msx * vrx, msy * vry);
    return gk + (gs - gk) * exp(-pow(n / v[VR_vs], v[VR_gamma]));
}

static double c0y(const double *v, double vrx, double vry)
{
    const double mkx = v[VR_mu_kx], mky = v[VR_mu_ky];
    const double num = hypot(pow(mkx, 2) * vrx, pow(mky, 2) * vry);
    if (num == 0.0) return 0.0;
    return num / stribeck(v, vrx, vry) * v[VR_sigma0y] / pow(mky, 2);
}

static void kappa_nu(const double *v, const TireWork *w, double C0, double speed, double *kappa, double *nu)
{
    if ((int)v[VR_kappa_nu_mode] == MODE_PAPER) {
        *kappa = v[VR_kappa_paper];
        *nu = v[VR_nu_paper];
        return;
    }
    const double Z = (speed == 0.0) ? INFINITY : (C0 > 0 ? speed / C0 : INFINITY);
    if (isinf(Z)) {  /* small-slip limit; also |omega r| = 0, where the terms vanish anyway */
        *kappa = w->Fn / w->G;
        *nu = 2 * w->G / w->H;
        return;
    }
    double r[4];
    weighted(w, Z, r);
    *kappa = r[0] / r[2];
    *nu = r[1] / r[3] + r[2] / r[3];
}

static double g_z(const double *v, double phidot)
{
    const double q = phidot / v[VR_phidot_s];
    return v[VR_mu_kz] + (v[VR_mu_sz] - v[VR_mu_kz]) * exp(-pow(q, 2));
}

static Coefficients coefficients(const double *v, const TireWork *w)
{
    Coefficients k;
    const double delta = v[VR_delta], delta_dot = v[VR_delta_dot], speed_in = v[VR_v];
    const double speed = fabs(speed_in);
    k.beta = -v[VR_k_beta] * (speed / v[VR_v_ref]) * delta;
    const double vrx = speed_in - speed_in * cos(k.beta);
    k.vry = -speed_in * sin(k.beta);
    const double C0 = c0y(v, vrx, k.vry);
    double kappa, nu;
    kappa_nu(v, w, C0, speed, &kappa, &nu);
    k.b1 = C0 + kappa * speed;
    const double rate = C0 + nu * speed, floor_rate = v[VR_min_decay_rate];
    k.b2 = floor_rate > rate ? floor_rate : rate;
    k.a1 = k.vry;
    k.a2 = w->GFL * k.vry;
    k.c = speed / v[VR_L];
    k.a3 = delta_dot;
    k.b3 = v[VR_sigma0z] * fabs(delta_dot) / g_z(v, delta_dot);
    return k;
}

static double phi1(double x)  /* (1 - exp(-x)) / x */
{
    if (fabs(x) < 1e-8) return 1.0 - 0.5 * x;
    return -expm1(-x) / x;
}

static double exp_diff(double b1, double b2, double h)  /* (exp(-b1 h) - exp(-b2 h)) / (b2 - b1) */
{
    return h * exp(-b1 * h) * phi1((b2 - b1) * h);
}

/* ---- EpsModel ------------------------------------------------------------------------------ */

static int check(const double *v, char *msg, size_t len)
{
    const double zl = v[VR_zeta_L], zr = v[VR_zeta_R], L = v[VR_L];
    if (!(0 < zl && zl < zr && zr < L)) {
        snprintf(msg, len, "zeta_L, zeta_R = %.17g, %.17g: must satisfy 0 < zeta_L < zeta_R < L = %.17g",
                 zl, zr, L);
        return 1;
    }
    return 0;
}

static void setup(const double *v, void *work)
{
    TireWork *w = (TireWork *)work;
    const double L = v[VR_L], zl = v[VR_zeta_L], zr = v[VR_zeta_R], Fmax = v[VR_F_max];
    const double rise = Fmax / zl, fall = Fmax / (L - zr);
    const double pieces[3][4] = {{0.0, zl, 0.0, rise}, {zl, zr, Fmax, 0.0}, {zr, L, fall * L, -fall}};
    memcpy(w->piece, pieces, sizeof pieces);
    for (int n = 0; n < N_MOMENTS; n++) w->moments[n] = moment(w, n);
    w->Fn = w->moments[0];
    w->G = w->moments[1];
    w->H = w->moments[2];
    w->GFL = w->G / (w->Fn * L);
}

static void initial_state(const double *v, const void *work, double *x)
{
    (void)v;
    (void)work;
    x[0] = x[1] = x[2] = x[3] = x[4] = x[5] = 0.0;
}

static void frozen_step(const double *v, void *work, double *x, double h)
{
    const Coefficients k = coefficients(v, (const TireWork *)work);
    const double zb0 = x[0], zh0 = x[1], zz0 = x[2];
    const double zb = zb0 * exp(-k.b1 * h) + k.a1 * h * phi1(k.b1 * h);
    double zh;
    if (k.b1 * h > 1e-12) {  /* zhat forced by zbar(s) = zinf + d exp(-b1 s) */
        const double zinf = k.a1 / k.b1, d = zb0 - zinf;
        zh = zh0 * exp(-k.b2 * h) + (k.a2 + k.c * zinf) * h * phi1(k.b2 * h) + k.c * d * exp_diff(k.b1, k.b2, h);
    } else {                 /* zbar(s) = zbar0 + a1 s */
        const double zmid = zb0 + 0.5 * k.a1 * h;
        zh = zh0 * exp(-k.b2 * h) + (k.a2 + k.c * zmid) * h * phi1(k.b2 * h);
    }
    x[0] = zb;
    x[1] = zh;
    x[2] = zz0 * exp(-k.b3 * h) + k.a3 * h * phi1(k.b3 * h);
}

/* inputs delta, delta_dot, v and the slots x[3..5] that keep their rates at the end of the last step */
static const unsigned RATE_VRS[3] = {VR_delta, VR_delta_dot, VR_v};
#define RATE_DT 1e-7  /* models/tire.py RATE_DT */

/* models/tire.py TireModel.step: with input derivatives the inputs frozen at their polynomials' midpoint values */
static int step(const double *v, const double *dv, int order, void *work, double *x, double h, char *msg,
                size_t len)
{
    double mid[EPS_N_VARS];
    int moving = 0;
    (void)msg;
    (void)len;
    memcpy(mid, v, sizeof mid);
    for (int i = 0; i < 3; i++) {
        const unsigned vr = RATE_VRS[i];
        for (int k = 1; k <= order; k++) moving |= dv[(k - 1) * EPS_N_VARS + vr] != 0.0;
        mid[vr] = v[vr] + eps_input_increment(dv, order, EPS_N_VARS, vr, 0.5 * h, NULL);
        eps_input_increment(dv, order, EPS_N_VARS, vr, h, &x[3 + i]);  /* the rate at the end of the step */
    }
    frozen_step(moving ? mid : v, work, x, h);
    return 0;
}

static void outputs(double *v, const void *work, const double *x);
static void rhs(const Coefficients *k, const double *x, double *dx);

static void pending_rates(const double *dv, double *x)
{
    for (int i = 0; i < 3; i++) x[3 + i] = dv[RATE_VRS[i]];
}

/* models/tire.py TireModel.output_rates with the input rates at the end of the last step */
static void output_derivatives(const double *v, const void *work, const double *x, double *dout)
{
    static const unsigned OUT[4] = {VR_tau_load, VR_M_sa, VR_M_st, VR_beta};
    double plus[EPS_N_VARS], minus[EPS_N_VARS], xp[3], xm[3], dz[3];
    const Coefficients k = coefficients(v, (const TireWork *)work);
    rhs(&k, x, dz);
    memcpy(plus, v, sizeof plus);
    memcpy(minus, v, sizeof minus);
    for (int i = 0; i < 3; i++) {
        xp[i] = x[i] + RATE_DT * dz[i];
        xm[i] = x[i] - RATE_DT * dz[i];
        plus[RATE_VRS[i]] = v[RATE_VRS[i]] + RATE_DT * x[3 + i];
        minus[RATE_VRS[i]] = v[RATE_VRS[i]] - RATE_DT * x[3 + i];
    }
    outputs(plus, work, xp);
    outputs(minus, work, xm);
    for (int i = 0; i < 4; i++) dout[OUT[i]] = (plus[OUT[i]] - minus[OUT[i]]) / (2 * RATE_DT);
}

static void rhs(const Coefficients *k, const double *x, double *dx)
{
    dx[0] = k->a1 - k->b1 * x[0];
    dx[1] = k->a2 - k->b2 * x[1] + k->c * x[0];
    dx[2] = k->a3 - k->b3 * x[2];
}

static void derivatives(const double *v, const void *work, const double *x, double *dx)
{
    const Coefficients k = coefficients(v, (const TireWork *)work);
    rhs(&k, x, dx);
}

static void outputs(double *v, const void *work, const double *x)
{
    const TireWork *w = (const TireWork *)work;
    const Coefficients k = coefficients(v, w);
    double dz[3];
    rhs(&k, x, dz);
    const double L = v[VR_L], speed = fabs(v[VR_v]);
    const double m_sa = w->Fn * L * (v[VR_sigma0y] * (0.5 * x[0] - x[1]) + v[VR_sigma1y] * (0.5 * dz[0] - dz[1])
                                     + v[VR_sigma2y] * (0.5 - w->GFL) * k.vry);
    const double m_st = -L * w->Fn * (v[VR_sigma0z] * x[2] + v[VR_sigma1z] * dz[2] + v[VR_sigma2z] * v[VR_delta_dot])
                        * exp(-speed / v[VR_v_k]);
    v[VR_tau_load] = m_sa + m_st;
    v[VR_M_sa] = m_sa;
    v[VR_M_st] = m_st;
    v[VR_beta] = k.beta;
}

const EpsModel eps_model = {
    .identifier = EPS_MODEL_IDENTIFIER, .token = EPS_TOKEN,
    .n_vars = EPS_N_VARS, .vars = EPS_VARIABLES,
    .n_x = EPS_N_X, .n_states = EPS_N_STATES,
    .state_vrs = EPS_STATE_VRS, .derivative_vrs = EPS_DERIVATIVE_VRS, .nominals = EPS_NOMINALS,
    .work_size = sizeof(TireWork),
    .check = check, .setup = setup, .initial_state = initial_state, .step = step,
    .outputs = outputs, .derivatives = derivatives, .track_inputs = NULL, .output_derivatives = output_derivatives,
    .pending_rates = pending_rates,
};
