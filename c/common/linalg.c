/*
 * linalg.c - matrix exponential, linear solve and numerical rank (see linalg.h).
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "linalg.h"

/* The degree of the diagonal Pade approximant of expm. */
#define PADE_DEGREE 8

void la_multiply(int n, const double *A, const double *B, double *C)
{
    int i, j, k;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            double sum = 0.0;
            for (k = 0; k < n; ++k) {
                sum += A[i * n + k] * B[k * n + j];
            }
            C[i * n + j] = sum;
        }
    }
}

static void ld_multiply(int n, const long double *A, const long double *B, long double *C)
{
    int i, j, k;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            long double sum = 0.0L;
            for (k = 0; k < n; ++k) {
                sum += A[i * n + k] * B[k * n + j];
            }
            C[i * n + j] = sum;
        }
    }
}

static long double ld_norm1(int n, const long double *A)
{
    long double best = 0.0L;
    int i, j;
    for (j = 0; j < n; ++j) {
        long double column = 0.0L;
        for (i = 0; i < n; ++i) {
            column += fabsl(A[i * n + j]);
        }
        if (column > best) {
            best = column;
        }
    }
    return best;
}

/*
 * Solve A X = B for X (n x n each, long double, overwriting B with X), partial pivoting.
 * A is destroyed. Returns -1 on an exactly zero pivot (cannot happen for the Pade
 * denominator when ||A||_1 <= 1/2: it is then within 1/2 of the identity).
 */
static int ld_solve_matrix(int n, long double *A, long double *B)
{
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int pivot = k;
        long double largest = fabsl(A[k * n + k]);
        for (i = k + 1; i < n; ++i) {
            if (fabsl(A[i * n + k]) > largest) {
                largest = fabsl(A[i * n + k]);
                pivot = i;
            }
        }
        if (largest == 0.0L) {
            return -1;
        }
        if (pivot != k) {
            for (j = 0; j < n; ++j) {
                long double swap = A[k * n + j];
                A[k * n + j] = A[pivot * n + j];
                A[pivot * n + j] = swap;
                swap = B[k * n + j];
                B[k * n + j] = B[pivot * n + j];
                B[pivot * n + j] = swap;
            }
        }
        for (i = k + 1; i < n; ++i) {
            long double factor = A[i * n + k] / A[k * n + k];
            if (factor == 0.0L) {
                continue;
            }
            for (j = k; j < n; ++j) {
                A[i * n + j] -= factor * A[k * n + j];
            }
            for (j = 0; j < n; ++j) {
                B[i * n + j] -= factor * B[k * n + j];
            }
        }
    }
    for (k = n - 1; k >= 0; --k) {
        for (j = 0; j < n; ++j) {
            long double sum = B[k * n + j];
            for (i = k + 1; i < n; ++i) {
                sum -= A[k * n + i] * B[i * n + j];
            }
            B[k * n + j] = sum / A[k * n + k];
        }
    }
    return 0;
}

int la_expm(int n, const double *A, double *E, la_workspace *work)
{
    /* The scaled matrix and its even powers; once V and odd are formed, the power slots are
       reused for U = X odd, the numerator V + U and the denominator V - U. */
    long double *X = work->X, *X2 = work->X2, *X4 = work->X4, *X6 = work->X6, *X8 = work->X8;
    long double *odd = work->odd, *V = work->V, *U = X2, *numerator = X4, *denominator = X6;
    long double coefficient[PADE_DEGREE + 1], norm, scale;
    int i, j, k, s = 0, cells = n * n;

    if (n < 1 || n > LA_MAX) {
        return -1;
    }
    for (k = 0; k < cells; ++k) {
        X[k] = (long double)A[k];
    }
    norm = ld_norm1(n, X);
    if (!isfinite(norm)) {
        for (k = 0; k < cells; ++k) {
            E[k] = NAN;
        }
        return -1;
    }
    while (norm > 0.5L) {
        norm *= 0.5L;
        s += 1;
    }
    scale = ldexpl(1.0L, -s); /* a power of two: the scaling itself is exact */
    for (k = 0; k < cells; ++k) {
        X[k] *= scale;
    }
    /* c_0 = 1, c_k = c_{k-1} (m - k + 1) / (k (2m - k + 1)) */
    coefficient[0] = 1.0L;
    for (k = 1; k <= PADE_DEGREE; ++k) {
        coefficient[k] = coefficient[k - 1] * (long double)(PADE_DEGREE - k + 1)
                         / (long double)(k * (2 * PADE_DEGREE - k + 1));
    }
    ld_multiply(n, X, X, X2);
    ld_multiply(n, X2, X2, X4);
    ld_multiply(n, X4, X2, X6);
    ld_multiply(n, X4, X4, X8);
    /* U = X (c1 I + c3 X^2 + c5 X^4 + c7 X^6), V = c0 I + c2 X^2 + c4 X^4 + c6 X^6 + c8 X^8 */
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            int at = i * n + j;
            long double identity = i == j ? 1.0L : 0.0L;
            odd[at] = coefficient[1] * identity + coefficient[3] * X2[at] + coefficient[5] * X4[at]
                      + coefficient[7] * X6[at];
            V[at] = coefficient[0] * identity + coefficient[2] * X2[at] + coefficient[4] * X4[at]
                    + coefficient[6] * X6[at] + coefficient[8] * X8[at];
        }
    }
    ld_multiply(n, X, odd, U);
    for (k = 0; k < cells; ++k) {
        numerator[k] = V[k] + U[k];
        denominator[k] = V[k] - U[k];
    }
    if (ld_solve_matrix(n, denominator, numerator) != 0) {
        for (k = 0; k < cells; ++k) {
            E[k] = NAN;
        }
        return -1;
    }
    for (i = 0; i < s; ++i) { /* undo the scaling: exp(X)^(2^s) */
        ld_multiply(n, numerator, numerator, X);
        memcpy(numerator, X, sizeof(long double) * (size_t)cells);
    }
    for (k = 0; k < cells; ++k) {
        E[k] = (double)numerator[k];
    }
    return 0;
}

int la_solve(int n, const double *A, const double *b, double *x)
{
    double M[LA_CELLS], r[LA_MAX];
    int i, j, k;
    if (n < 1 || n > LA_MAX) {
        return -1;
    }
    memcpy(M, A, sizeof(double) * (size_t)(n * n));
    memcpy(r, b, sizeof(double) * (size_t)n);
    for (k = 0; k < n; ++k) {
        int pivot = k;
        double largest = fabs(M[k * n + k]);
        for (i = k + 1; i < n; ++i) {
            if (fabs(M[i * n + k]) > largest) {
                largest = fabs(M[i * n + k]);
                pivot = i;
            }
        }
        if (largest == 0.0) {
            return -1;
        }
        if (pivot != k) {
            for (j = 0; j < n; ++j) {
                double swap = M[k * n + j];
                M[k * n + j] = M[pivot * n + j];
                M[pivot * n + j] = swap;
            }
            {
                double swap = r[k];
                r[k] = r[pivot];
                r[pivot] = swap;
            }
        }
        for (i = k + 1; i < n; ++i) {
            double factor = M[i * n + k] / M[k * n + k];
            for (j = k; j < n; ++j) {
                M[i * n + j] -= factor * M[k * n + j];
            }
            r[i] -= factor * r[k];
        }
    }
    for (k = n - 1; k >= 0; --k) {
        double sum = r[k];
        for (i = k + 1; i < n; ++i) {
            sum -= M[k * n + i] * x[i];
        }
        x[k] = sum / M[k * n + k];
    }
    return 0;
}

/* One-sided Jacobi: rotate column pairs until all are orthogonal; the singular values are
   then the column norms. Converges quadratically; 60 sweeps is far beyond what a 6 x 6
   needs (about 6-8). */
int la_rank(int rows, int cols, const double *A, double rtol)
{
    long double U[LA_CELLS], norms[LA_MAX], largest = 0.0L;
    int i, p, q, sweep, rank = 0;

    if (rows < 1 || cols < 1 || rows > LA_MAX || cols > LA_MAX) {
        return 0;
    }
    for (i = 0; i < rows * cols; ++i) {
        U[i] = (long double)A[i];
    }
    for (sweep = 0; sweep < 60; ++sweep) {
        int rotated = 0;
        for (p = 0; p < cols - 1; ++p) {
            for (q = p + 1; q < cols; ++q) {
                long double alpha = 0.0L, beta = 0.0L, gamma = 0.0L, zeta, t, c, s;
                for (i = 0; i < rows; ++i) {
                    alpha += U[i * cols + p] * U[i * cols + p];
                    beta += U[i * cols + q] * U[i * cols + q];
                    gamma += U[i * cols + p] * U[i * cols + q];
                }
                if (gamma == 0.0L || fabsl(gamma) <= LDBL_EPSILON * sqrtl(alpha * beta)) {
                    continue;
                }
                rotated = 1;
                zeta = (beta - alpha) / (2.0L * gamma);
                t = (zeta >= 0.0L ? 1.0L : -1.0L) / (fabsl(zeta) + sqrtl(1.0L + zeta * zeta));
                c = 1.0L / sqrtl(1.0L + t * t);
                s = c * t;
                for (i = 0; i < rows; ++i) {
                    long double up = U[i * cols + p], uq = U[i * cols + q];
                    U[i * cols + p] = c * up - s * uq;
                    U[i * cols + q] = s * up + c * uq;
                }
            }
        }
        if (!rotated) {
            break;
        }
    }
    for (q = 0; q < cols; ++q) {
        long double sum = 0.0L;
        for (i = 0; i < rows; ++i) {
            sum += U[i * cols + q] * U[i * cols + q];
        }
        norms[q] = sqrtl(sum);
        if (norms[q] > largest) {
            largest = norms[q];
        }
    }
    if (!(largest > 0.0L)) {
        return 0;
    }
    for (q = 0; q < cols; ++q) {
        if (norms[q] > (long double)rtol * largest) {
            rank += 1;
        }
    }
    return rank;
}
