/* Matrix exponential by scaling and squaring with the [13/13] Pade approximant.
 *
 * N. J. Higham, "The scaling and squaring method for the matrix exponential revisited",
 * SIAM J. Matrix Anal. Appl. 26(4), 2005: with ||A/2^s||_1 <= theta_13 the Pade(13) approximant
 * has a backward error below the unit roundoff, so exp(A) = r13(A/2^s)^(2^s).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "eps_linalg.h"

#define NMAX EPS_LINALG_MAX

static const double THETA_13 = 5.371920351148152;

/* Coefficients b_k of the [13/13] Pade approximant of exp. */
static const double PADE13[14] = {
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0,
    1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0};

static void matmul(int n, const double *A, const double *B, double *C)
{
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += A[i * n + k] * B[k * n + j];
            C[i * n + j] = s;
        }
    }
}

static double norm1(int n, const double *A)
{
    double best = 0.0;
    for (int j = 0; j < n; j++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += fabs(A[i * n + j]);
        if (s > best) best = s;
    }
    return best;
}

/* Solve P X = Q in place (Q becomes X) by Gaussian elimination with partial pivoting. */
static void solve(int n, double *P, double *Q)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(P[i * n + k]) > fabs(P[p * n + k])) p = i;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = P[k * n + j]; P[k * n + j] = P[p * n + j]; P[p * n + j] = t;
                t = Q[k * n + j]; Q[k * n + j] = Q[p * n + j]; Q[p * n + j] = t;
            }
        }
        double piv = P[k * n + k];
        for (int i = k + 1; i < n; i++) {
            double f = P[i * n + k] / piv;
            if (f == 0.0) continue;
            for (int j = k; j < n; j++) P[i * n + j] -= f * P[k * n + j];
            for (int j = 0; j < n; j++) Q[i * n + j] -= f * Q[k * n + j];
        }
    }
    for (int k = n - 1; k >= 0; k--) {
        for (int j = 0; j < n; j++) {
            double s = Q[k * n + j];
            for (int i = k + 1; i < n; i++) s -= P[k * n + i] * Q[i * n + j];
            Q[k * n + j] = s / P[k * n + k];
        }
    }
}

int eps_expm(int n, const double *A, double *E)
{
    double *work = calloc(7 * (size_t)n * (size_t)n, sizeof(double));
    if (!work) return -1;
    double *X = work, *X2 = X + n * n, *X4 = X2 + n * n, *X6 = X4 + n * n, *T = X6 + n * n, *U = T + n * n,
           *V = U + n * n;
    const int nn = n * n;
    const double *b = PADE13;

    int s = 0;
    double nrm = norm1(n, A);
    if (nrm > THETA_13) s = (int)ceil(log2(nrm / THETA_13));
    double scale = ldexp(1.0, -s);
    for (int i = 0; i < nn; i++) X[i] = A[i] * scale;

    matmul(n, X, X, X2);
    matmul(n, X2, X2, X4);
    matmul(n, X2, X4, X6);

    /* U = X [X6 (b13 X6 + b11 X4 + b9 X2) + b7 X6 + b5 X4 + b3 X2 + b1 I] */
    for (int i = 0; i < nn; i++) T[i] = b[13] * X6[i] + b[11] * X4[i] + b[9] * X2[i];
    matmul(n, X6, T, U);
    for (int i = 0; i < nn; i++) U[i] += b[7] * X6[i] + b[5] * X4[i] + b[3] * X2[i];
    for (int i = 0; i < n; i++) U[i * n + i] += b[1];
    matmul(n, X, U, T);
    memcpy(U, T, sizeof(double) * nn);

    /* V = X6 (b12 X6 + b10 X4 + b8 X2) + b6 X6 + b4 X4 + b2 X2 + b0 I */
    for (int i = 0; i < nn; i++) T[i] = b[12] * X6[i] + b[10] * X4[i] + b[8] * X2[i];
    matmul(n, X6, T, V);
    for (int i = 0; i < nn; i++) V[i] += b[6] * X6[i] + b[4] * X4[i] + b[2] * X2[i];
    for (int i = 0; i < n; i++) V[i * n + i] += b[0];

    /* (V - U) R = (V + U) */
    for (int i = 0; i < nn; i++) {
        T[i] = V[i] - U[i];
        E[i] = V[i] + U[i];
    }
    solve(n, T, E);

    for (int k = 0; k < s; k++) {
        matmul(n, E, E, T);
        memcpy(E, T, sizeof(double) * nn);
    }
    free(work);
    return 0;
}

int eps_zoh(int n, int m, const double *A, const double *B, double h, double *Phi, double *Gamma)
{
    double M[NMAX * NMAX] = {0}, E[NMAX * NMAX] = {0};
    const int N = n + m;
    memset(M, 0, sizeof(double) * N * N);
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) M[i * N + j] = A[i * n + j] * h;
        for (int j = 0; j < m; j++) M[i * N + n + j] = B[i * m + j] * h;
    }
    if (eps_expm(N, M, E) != 0) return -1;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) Phi[i * n + j] = E[i * N + j];
        for (int j = 0; j < m; j++) Gamma[i * m + j] = E[i * N + n + j];
    }
    return 0;
}

int eps_foh(int n, int m, int q, const double *A, const double *B0, const double *B1, double h, double *Phi,
             double *Gamma0, double *Gamma1)
{
    /* augmented state [x, v, r, s] with r' = s: x' = A x + B0 v + B1 r, r(0) = 0 */
    double M[NMAX * NMAX] = {0}, E[NMAX * NMAX] = {0};
    const int N = n + m + 2 * q;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) M[i * N + j] = A[i * n + j] * h;
        for (int j = 0; j < m; j++) M[i * N + n + j] = B0[i * m + j] * h;
        for (int j = 0; j < q; j++) M[i * N + n + m + j] = B1[i * q + j] * h;
    }
    for (int j = 0; j < q; j++) M[(n + m + j) * N + n + m + q + j] = h;
    if (eps_expm(N, M, E) != 0) return -1;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) Phi[i * n + j] = E[i * N + j];
        for (int j = 0; j < m; j++) Gamma0[i * m + j] = E[i * N + n + j];
        for (int j = 0; j < q; j++) Gamma1[i * q + j] = E[i * N + n + m + q + j];
    }
    return 0;
}

int eps_poly(int n, int m, int degree, const double *A, const double *B, double h, double *Phi, double *Gamma)
{
    /* augmented state [x, w_0, ..., w_degree] with w_k' = w_{k+1}, w_degree' = 0: x' = A x + B w_0 */
    const int N = n + (degree + 1) * m;
    double *M = calloc(2 * (size_t)N * (size_t)N, sizeof(double));
    if (!M) return -1;
    double *E = M + N * N;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) M[i * N + j] = A[i * n + j] * h;
        for (int j = 0; j < m; j++) M[i * N + n + j] = B[i * m + j] * h;
    }
    for (int i = n; i < N - m; i++) M[i * N + i + m] = h;
    const int rc = eps_expm(N, M, E);
    if (rc == 0) {
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < n; j++) Phi[i * n + j] = E[i * N + j];
            for (int k = 0; k <= degree; k++)
                for (int j = 0; j < m; j++) Gamma[(k * n + i) * m + j] = E[i * N + n + k * m + j];
        }
    }
    free(M);
    return rc;
}

void eps_matvec(int rows, int cols, const double *M, const double *x, double *y)
{
    for (int i = 0; i < rows; i++) {
        double s = 0.0;
        for (int j = 0; j < cols; j++) s += M[i * cols + j] * x[j];
        y[i] = s;
    }
}
