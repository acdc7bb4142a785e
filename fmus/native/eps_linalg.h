/* Small dense linear algebra for the block models: row-major n x n matrices, n <= EPS_LINALG_MAX. */
#ifndef EPS_LINALG_H
#define EPS_LINALG_H

#define EPS_LINALG_MAX 12

/* E = exp(A): scaling and squaring with the diagonal Pade(13) approximant (Higham 2005). */
void eps_expm(int n, const double *A, double *E);

/* Exact zero-order-hold discretization of x' = A x + B w with w held over [0, h]:
 * exp([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, I]]. A is n x n, B is n x m, n + m <= EPS_LINALG_MAX. */
void eps_zoh(int n, int m, const double *A, const double *B, double h, double *Phi, double *Gamma);

/* y = M x for a rows x cols matrix M (y must not alias x). */
void eps_matvec(int rows, int cols, const double *M, const double *x, double *y);

#endif
