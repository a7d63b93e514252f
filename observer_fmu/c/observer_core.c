/*
 * observer_core.c - the CDF observer (see observer_core.h and README.md).
 *
 * Agreement with the Python block rests on three things:
 *   - the per-step update (ob_step) does the IEEE operations of ManipulatorObserver.step in
 *     the same order (sums from the first term up, -ffp-contract=off, libm's sin);
 *   - the discretisation matrices are (in practice) correctly rounded: la_expm evaluates the
 *     3n x 3n hold block in long double. This matters because the sampled observer is
 *     sensitive to its propagator Ad ~ I + h (F - L C): a change of one ulp in Ad shifts the
 *     estimates by up to (1/(alpha h)) ulp, so a sloppy exponential would cost agreement.
 *     SciPy's expm is itself off by an ulp or two in a few entries; the estimates then still
 *     agree to about 1e-14 relative (measured; README.md);
 *   - the gain comes from Ackermann's formula evaluated as cdf_observer.ackermann_gain does
 *     (np.poly's convolutions, Horner's scheme for p(F), then a solve with partial pivoting).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "linalg.h"
#include "observer_core.h"

int ob_parse_input_hold(const char *name, ob_input_hold *hold)
{
    if (name != NULL && strcmp(name, "extrapolate") == 0) {
        *hold = OB_EXTRAPOLATE;
        return 0;
    }
    if (name != NULL && strcmp(name, "zoh") == 0) {
        *hold = OB_ZOH;
        return 0;
    }
    return -1;
}

/* F of (18) for m = 2: z1' = z2, z2' = ... + S mu, mu' = W mu (row-major n x n). */
static void augmented_system(const ob_parameters *p, double *F)
{
    int i, j, n = OB_M + p->q;
    memset(F, 0, sizeof(double) * (size_t)(n * n));
    F[0 * n + 1] = 1.0;
    for (j = 0; j < p->q; ++j) {
        F[(OB_M - 1) * n + OB_M + j] = p->S[j];
    }
    for (i = 0; i < p->q; ++i) {
        for (j = 0; j < p->q; ++j) {
            F[(OB_M + i) * n + OB_M + j] = p->W[i][j];
        }
    }
}

/* rank of H1 = [S; S W; ...; S W^(q-1)] (17). */
static int disturbance_observability_rank(const ob_parameters *p)
{
    double H1[Q_MAX * Q_MAX];
    int i, j, k, q = p->q;
    for (j = 0; j < q; ++j) {
        H1[j] = p->S[j];
    }
    for (k = 1; k < q; ++k) { /* row k = row k-1 times W */
        for (j = 0; j < q; ++j) {
            double sum = 0.0;
            for (i = 0; i < q; ++i) {
                sum += H1[(k - 1) * q + i] * p->W[i][j];
            }
            H1[k * q + j] = sum;
        }
    }
    return la_rank(q, q, H1, OB_RANK_RTOL);
}

/* L = p(F) H2^{-1} e_n with p(s) = (s + alpha)^n; returns rank H2 (n: L is filled). */
static int ackermann_gain(int n, const double *F, double alpha, double *L)
{
    double H2[OB_N_MAX * OB_N_MAX], P[OB_N_MAX * OB_N_MAX], PF[OB_N_MAX * OB_N_MAX];
    double coefficients[OB_N_MAX + 1], next[OB_N_MAX + 1], e_n[OB_N_MAX], x[OB_N_MAX];
    int i, j, k, rank, length = 1;

    memset(H2, 0, sizeof H2);
    H2[0] = 1.0; /* C = e_1 */
    for (k = 1; k < n; ++k) { /* row k = row k-1 times F */
        for (j = 0; j < n; ++j) {
            double sum = 0.0;
            for (i = 0; i < n; ++i) {
                sum += H2[(k - 1) * n + i] * F[i * n + j];
            }
            H2[k * n + j] = sum;
        }
    }
    rank = la_rank(n, n, H2, OB_RANK_RTOL);
    if (rank != n) {
        return rank;
    }
    /* np.poly of n roots at -alpha: repeated convolution with [1, alpha], highest power first */
    coefficients[0] = 1.0;
    for (k = 0; k < n; ++k) {
        next[0] = coefficients[0] * 1.0;
        for (i = 1; i < length; ++i) {
            next[i] = coefficients[i] * 1.0 + coefficients[i - 1] * alpha;
        }
        next[length] = coefficients[length - 1] * alpha;
        length += 1;
        memcpy(coefficients, next, sizeof(double) * (size_t)length);
    }
    /* Horner: P = P F + c I for each coefficient c */
    memset(P, 0, sizeof P);
    for (k = 0; k < length; ++k) {
        la_multiply(n, P, F, PF);
        for (i = 0; i < n; ++i) {
            for (j = 0; j < n; ++j) {
                P[i * n + j] = PF[i * n + j] + (i == j ? coefficients[k] : 0.0);
            }
        }
    }
    for (i = 0; i < n; ++i) {
        e_n[i] = i == n - 1 ? 1.0 : 0.0;
    }
    if (la_solve(n, H2, e_n, x) != 0) {
        return n - 1; /* singular despite the rank test: report it as unobservable */
    }
    for (i = 0; i < n; ++i) {
        double sum = 0.0;
        for (j = 0; j < n; ++j) {
            sum += P[i * n + j] * x[j];
        }
        L[i] = sum;
    }
    return n;
}

int ob_design_observer(const ob_parameters *p, ob_design *design, fmu_problems *problems)
{
    char text[32], name[32];
    ob_input_hold hold;
    int i, j, before = problems->count, alpha_valid = 0, model_valid;

    /* In the order of the model variables. */
    if (fmu_check_finite(problems, "alpha", p->alpha)) {
        if (!(p->alpha >= 1.0)) {
            fmu_format_double(p->alpha, text, sizeof text);
            fmu_problem(problems, "alpha must be a finite number >= 1 (Section 3), got %s", text);
        } else {
            alpha_valid = 1;
        }
    }
    mp_check_physical(problems, &p->physical);
    model_valid = mp_check_disturbance_order(problems, p->q, Q_MAX);
    if (model_valid) { /* only the leading q x q block is used, so only it must be finite */
        for (i = 0; i < p->q; ++i) {
            for (j = 0; j < p->q; ++j) {
                snprintf(name, sizeof name, "W[%d,%d]", i + 1, j + 1);
                model_valid &= fmu_check_finite(problems, name, p->W[i][j]);
            }
        }
        for (j = 0; j < p->q; ++j) {
            snprintf(name, sizeof name, "S[%d]", j + 1);
            model_valid &= fmu_check_finite(problems, name, p->S[j]);
        }
    }
    if (ob_parse_input_hold(p->input_hold, &hold) != 0) {
        fmu_problem(problems, "input_hold must be one of " OB_INPUT_HOLD_LIST ", got '%s'",
                    p->input_hold != NULL ? p->input_hold : "(null)");
    }
    if (model_valid) {
        int rank = disturbance_observability_rank(p);
        if (rank != p->q) {
            fmu_problem(problems,
                        "Assumption 1 violated: the disturbance model (W, S) is not observable, rank H1 = %d < "
                        "q = %d (H1 = [S; S W; ...; S W^%d] of eq. (17)); choose S so that every mode of W shows "
                        "in d1 = S mu, or reduce q", rank, p->q, p->q - 1);
            model_valid = 0;
        }
    }
    if (model_valid && alpha_valid) {
        int n = OB_M + p->q, rank;
        memset(design, 0, sizeof *design);
        design->n = n;
        design->q = p->q;
        augmented_system(p, design->F);
        for (j = 0; j < p->q; ++j) {
            design->S[j] = p->S[j];
        }
        rank = ackermann_gain(n, design->F, p->alpha, design->L);
        if (rank != n) {
            fmu_problem(problems, "(F, C) is not observable: rank H2 = %d < m + q = %d (eq. (20)); the disturbance "
                        "model must satisfy Assumption 1", rank, n);
        }
        for (i = 0; rank == n && i < n; ++i) { /* a range guard: (s + alpha)^n overflows for a huge alpha */
            if (!isfinite(design->L[i])) {
                fmu_format_double(p->alpha, text, sizeof text);
                fmu_problem(problems, "alpha = %s gives a non-finite observer gain L; choose a smaller alpha", text);
                break;
            }
        }
    }
    return problems->count - before;
}

void ob_init(ob_observer *o, const ob_parameters *p, const ob_design *design)
{
    memset(o, 0, sizeof *o);
    o->design = *design;
    if (ob_parse_input_hold(p->input_hold, &o->hold) != 0) {
        o->hold = OB_EXTRAPOLATE; /* unreachable after ob_design_observer */
    }
    o->inv_a = 1.0 / p->physical.a;
    o->kg = mp_gravity_gain(&p->physical);
    o->kd = mp_damping_ratio(&p->physical);
}

/* hold_discretisation: expm of [[A h, I h, 0], [0, 0, I], [0, 0, 0]] gives Ad, B0, B1. */
int ob_discretise(ob_observer *o, double h)
{
    double block[LA_CELLS], E[LA_CELLS];
    double B0[OB_N_MAX][OB_N_MAX], B1[OB_N_MAX][OB_N_MAX], c_y[OB_N_MAX];
    int i, j, n = o->design.n, size = 3 * n, finite = 1;

    memset(block, 0, sizeof block);
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) { /* A = F - L C, C = e_1 (np.outer(L, C)) */
            double a = o->design.F[i * n + j] - o->design.L[i] * (j == 0 ? 1.0 : 0.0);
            block[i * size + j] = a * h;
        }
        block[i * size + n + i] = 1.0 * h;
        block[(n + i) * size + 2 * n + i] = 1.0;
    }
    la_expm(size, block, E, &o->work);
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            o->Ad[i][j] = E[i * size + j];
            B0[i][j] = E[i * size + n + j];
            B1[i][j] = E[i * size + 2 * n + j];
            finite &= isfinite(o->Ad[i][j]) && isfinite(B0[i][j]) && isfinite(B1[i][j]);
        }
        c_y[i] = o->design.L[i];
    }
    if (!finite) { /* the range guard of check_propagator: a gain so large that (F - L C) h overflows */
        return -1;
    }
    c_y[0] -= o->kd; /* c_y = L - (sigma/a) e_1 */
    for (i = 0; i < n; ++i) {
        double b0 = 0.0, b1 = 0.0;
        for (j = 0; j < n; ++j) {
            b0 += B0[i][j] * c_y[j];
            b1 += B1[i][j] * c_y[j];
        }
        o->b0y[i] = b0;
        o->b1y[i] = b1;
        o->b02[i] = B0[i][1];
        o->b12[i] = B1[i][1];
    }
    o->h = h;
    o->discretised = 1;
    return 0;
}

void ob_reset(ob_observer *o, double y)
{
    memset(o->state, 0, sizeof o->state);
    o->has_previous = 0;
    o->previous_y = 0.0;
    o->y_end = y;
}

void ob_step(ob_observer *o, double y, double u)
{
    double next[OB_N_MAX];
    double sin_y = sin(y);
    double f0 = u * o->inv_a - o->kg * sin_y;
    int i, j, n = o->design.n;
    for (i = 0; i < n; ++i) {
        double sum = 0.0;
        for (j = 0; j < n; ++j) {
            sum += o->Ad[i][j] * o->state[j];
        }
        next[i] = sum + o->b0y[i] * y + o->b02[i] * f0;
    }
    if (o->hold == OB_EXTRAPOLATE && o->has_previous) {
        double dy = y - o->previous_y;
        double df = -o->kg * (sin(y + dy) - sin_y);
        for (i = 0; i < n; ++i) {
            next[i] = next[i] + o->b1y[i] * dy + o->b12[i] * df;
        }
        o->y_end = y + dy;
    } else {
        o->y_end = y;
    }
    o->previous_y = y;
    o->has_previous = 1;
    memcpy(o->state, next, sizeof(double) * (size_t)n);
}

double ob_d1_hat(const ob_observer *o)
{
    return ob_d1_hat_of(o, &o->state[OB_M]);
}

double ob_d1_hat_of(const ob_observer *o, const double *mu_hat)
{
    double sum = 0.0;
    int j;
    for (j = 0; j < o->design.q; ++j) {
        sum += o->design.S[j] * mu_hat[j];
    }
    return sum;
}

double ob_y_dot_hat(const ob_observer *o)
{
    return o->state[1] - o->kd * o->y_end;
}
