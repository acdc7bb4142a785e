/* Small dense linear algebra for the block models: row-major matrices. The functions that compute a matrix
 * exponential return 0, or -1 when their work space cannot be allocated. */
#ifndef EPS_LINALG_H
#define EPS_LINALG_H

#define EPS_LINALG_MAX 16  /* the largest augmented matrix of eps_zoh and eps_foh */

/* E = exp(A): scaling and squaring with the diagonal Pade(13) approximant (Higham 2005). */
int eps_expm(int n, const double *A, double *E);

/* Exact zero-order-hold discretization of x' = A x + B w with w held over [0, h]:
 * exp([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, I]]. A is n x n, B is n x m, n + m <= EPS_LINALG_MAX. */
int eps_zoh(int n, int m, const double *A, const double *B, double h, double *Phi, double *Gamma);

/* Exact step of x' = A x + B0 v + B1 (v1 + s t), t in [0, h], with v held and the B1 inputs ramping from their
 * start values v1 (part of v) with slope s: x(h) = Phi x(0) + Gamma0 v + Gamma1 s (first-order hold).
 * A is n x n, B0 n x m, B1 n x q, n + m + 2 q <= EPS_LINALG_MAX. */
int eps_foh(int n, int m, int q, const double *A, const double *B0, const double *B1, double h, double *Phi,
            double *Gamma0, double *Gamma1);

/* Exact step of x' = A x + B w(t) for the polynomial input w(t) = sum_k c_k t^k / k!, k = 0..degree, t in [0, h]
 * (models/column.py poly_discretize): x(h) = Phi x(0) + sum_k Gamma_k c_k. A is n x n, B n x m; Gamma holds the
 * degree + 1 matrices Gamma_k (n x m each) one after the other. Any size (work space on the heap). */
int eps_poly(int n, int m, int degree, const double *A, const double *B, double h, double *Phi, double *Gamma);

/* y = M x for a rows x cols matrix M (y must not alias x). */
void eps_matvec(int rows, int cols, const double *M, const double *x, double *y);

#endif
