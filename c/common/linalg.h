/*
 * linalg.h - the small dense linear algebra the blocks need (no FMI here).
 *
 * Matrices are row-major arrays of n x n doubles (entry (i, j) at a[i * n + j]), n at most
 * LA_MAX: the largest is the observer's 3(m + q) x 3(m + q) hold block, m = 2, q <= 4.
 */
#ifndef FASCDF_LINALG_H
#define FASCDF_LINALG_H

#define LA_MAX 18
#define LA_CELLS (LA_MAX * LA_MAX)

/* Work arrays of la_expm (about 36 KB): kept in the caller's instance rather than on the
   stack, which may be small on a real-time target. */
typedef struct {
    long double X[LA_CELLS], X2[LA_CELLS], X4[LA_CELLS], X6[LA_CELLS], X8[LA_CELLS], odd[LA_CELLS], V[LA_CELLS];
} la_workspace;

/*
 * E = expm(A) for the n x n matrix A: scaling and squaring with the diagonal [8/8] Pade
 * approximant, all in long double. A is scaled by 2^-s so that ||A||_1 2^-s <= 1/2, where the
 * [8/8] approximant is accurate to 2e-24 relative, far below long double precision
 * (64-bit significand on x86-64: about 11 guard bits over double), so the rounded result is
 * in practice the correctly rounded exponential. Returns 0, or -1 (E filled with NaN) if A
 * is not finite or n is out of range.
 */
int la_expm(int n, const double *A, double *E, la_workspace *work);

/*
 * Solve A x = b (n x n, n <= LA_MAX) by Gaussian elimination with partial pivoting (the
 * first largest pivot, as LAPACK's dgesv). Returns 0, or -1 if a pivot is exactly zero.
 */
int la_solve(int n, const double *A, const double *b, double *x);

/*
 * Numerical rank of the rows x cols matrix A (row-major, both <= LA_MAX): the number of
 * singular values above rtol times the largest (0 for a zero matrix). The singular values
 * come from one-sided Jacobi rotations in long double.
 */
int la_rank(int rows, int cols, const double *A, double rtol);

/* C = A B for n x n matrices (C must not alias A or B); sums run from k = 0 upwards. */
void la_multiply(int n, const double *A, const double *B, double *C);

#endif
