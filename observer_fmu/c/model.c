/*
 * model.c - CdfObserverC on the shared FMI layer: the hooks of c/fmu/fmu_model.h around
 * observer_core.c (the behaviour of observer_fmu/cdf_observer_slave.py).
 */
#include <math.h>
#include <string.h>

#include "config.h"
#include "fmu_model.h"
#include "fmu_text.h"
#include "manipulator_interface.h"
#include "observer_core.h"

MANIPULATOR_PHYSICAL_PARAMETERS_IN_ORDER;

static void derivatives(fmu_instance *c);

static void read_parameters(fmu_instance *c, ob_parameters *p)
{
    const double *W = fmu_reals(c, V_W), *S = fmu_reals(c, V_S);
    int i, j;
    p->alpha = *fmu_reals(c, V_alpha);
    p->physical = manipulator_physical_parameters(c, V_a);
    p->q = fmu_integer(c, V_q);
    for (i = 0; i < Q_MAX; ++i) {
        for (j = 0; j < Q_MAX; ++j) {
            p->W[i][j] = W[i * Q_MAX + j];
        }
        p->S[i] = S[i];
    }
    p->input_hold = fmu_string(c, V_input_hold);
}

/* L[k] = the gain, 0 beyond m + q. */
static void publish_gain(fmu_instance *c, const ob_design *design)
{
    double *L = fmu_reals(c, V_L);
    int k;
    for (k = 0; k < OB_N_MAX; ++k) {
        L[k] = k < design->n ? design->L[k] : 0.0;
    }
}

/* The estimates start at zero; y'_hat = z2_hat - (sigma/a) y with the measured y. */
static void initial_estimates(fmu_instance *c)
{
    double a = *fmu_reals(c, V_a), sigma = *fmu_reals(c, V_sigma), y = *fmu_reals(c, V_y);
    double *mu_hat = fmu_reals(c, V_mu_hat);
    int k;
    *fmu_reals(c, V_z1_hat) = 0.0;
    *fmu_reals(c, V_z2_hat) = 0.0;
    for (k = 0; k < Q_MAX; ++k) {
        mu_hat[k] = 0.0;
    }
    *fmu_reals(c, V_d1_hat) = 0.0;
    *fmu_reals(c, V_y_dot_hat) = a != 0.0 ? -sigma / a * y : 0.0;
}

/* In initialisation mode the gain follows the design parameters when they are valid (bad
   ones are reported at fmi2/3ExitInitializationMode). */
void model_initialization_outputs(fmu_instance *c)
{
    ob_parameters parameters;
    ob_design design;
    char ignored[8];
    fmu_problems none;
    initial_estimates(c);
    fmu_problems_init(&none, ignored, sizeof ignored);
    read_parameters(c, &parameters);
    if (ob_design_observer(&parameters, &design, &none) == 0) {
        publish_gain(c, &design);
        /* the Model Exchange initial unknowns: the derivatives at the zero estimate (the block
           is set up again when initialisation ends) */
        ob_init((ob_observer *)c->model, &parameters, &design);
        derivatives(c);
    }
}

int model_configure(fmu_instance *c, char *problems, size_t size)
{
    ob_parameters parameters;
    ob_design design;
    fmu_problems list;
    fmu_problems_init(&list, problems, size);
    read_parameters(c, &parameters);
    if (ob_design_observer(&parameters, &design, &list) > 0) {
        return list.count;
    }
    /* discretised at the first step, when the step size is known */
    ob_init((ob_observer *)c->model, &parameters, &design);
    publish_gain(c, &design);
    initial_estimates(c);
    derivatives(c);
    return 0;
}

/* The Model Exchange locals der(z1_hat), der(z2_hat), der(mu_hat): the continuous-time
   observer (23), Yhat' = (F - L C) Yhat + phi_bar(y) + L y + E u/a, from the estimates'
   values and the inputs (0 beyond m + q). */
static void derivatives(fmu_instance *c)
{
    const ob_observer *o = (const ob_observer *)c->model;
    double Y[OB_N_MAX], dY[OB_N_MAX];
    double y = *fmu_reals(c, V_y), u = *fmu_reals(c, V_u);
    const double *mu_hat = fmu_reals(c, V_mu_hat);
    int i, j, n = o->design.n;
    Y[0] = *fmu_reals(c, V_z1_hat);
    Y[1] = *fmu_reals(c, V_z2_hat);
    for (j = 0; j < Q_MAX; ++j) {
        Y[OB_M + j] = mu_hat[j];
    }
    for (i = 0; i < OB_N_MAX; ++i) {
        double sum = 0.0;
        if (i >= n) {
            dY[i] = 0.0;
            continue;
        }
        for (j = 0; j < n; ++j) {
            sum += (o->design.F[i * n + j] - (j == 0 ? o->design.L[i] : 0.0)) * Y[j];
        }
        dY[i] = sum + o->design.L[i] * y;
    }
    dY[0] += -o->kd * y;                        /* phi_1 = -(sigma/a) y */
    dY[1] += -o->kg * sin(y) + u * o->inv_a;    /* phi_2 + eta u */
    *fmu_reals(c, V_der_z1_hat) = dY[0];
    *fmu_reals(c, V_der_z2_hat) = dY[1];
    for (j = 0; j < Q_MAX; ++j) {
        fmu_reals(c, V_der_mu_hat)[j] = dY[OB_M + j];
    }
}

/* math.isclose(a, b, rel_tol=1e-12): the Python block keeps its discretisation then. */
static int same_step(double a, double b)
{
    return fabs(a - b) <= 1e-12 * (fabs(a) > fabs(b) ? fabs(a) : fabs(b));
}

fmu_status model_do_step(fmu_instance *c, double t, double h)
{
    ob_observer *o = (ob_observer *)c->model;
    double *mu_hat = fmu_reals(c, V_mu_hat);
    char text[32];
    int k, finite = 1;
    if (!fmu_inputs_finite(c, t)) {
        return FMU_DISCARD;
    }
    if (!o->discretised || !same_step(o->h, h)) { /* a new step size keeps the estimate and the last sample */
        if (!o->discretised) {
            ob_reset(o, *fmu_reals(c, V_y));
        }
        if (ob_discretise(o, h) != 0) { /* an Error, as the Python block's ObserverDesignError */
            char step[32];
            fmu_format_double(*fmu_reals(c, V_alpha), text, sizeof text);
            fmu_format_double(h, step, sizeof step);
            fmu_log(c, FMU_ERROR, "alpha = %s with the step h = %s s gives a non-finite propagator "
                    "exp((F - L C) h); choose a smaller alpha or a shorter step", text, step);
            return FMU_ERROR;
        }
    }
    ob_step(o, *fmu_reals(c, V_y), *fmu_reals(c, V_u));
    *fmu_reals(c, V_z1_hat) = o->state[0];
    *fmu_reals(c, V_z2_hat) = o->state[1];
    for (k = 0; k < o->design.q; ++k) {
        mu_hat[k] = o->state[OB_M + k];
    }
    *fmu_reals(c, V_d1_hat) = ob_d1_hat(o);
    *fmu_reals(c, V_y_dot_hat) = ob_y_dot_hat(o);
    derivatives(c);
    for (k = 0; k < o->design.n; ++k) {
        finite &= isfinite(o->state[k]) != 0;
    }
    if (!finite) {
        fmu_format_double(t + h, text, sizeof text);
        fmu_log(c, FMU_ERROR, "estimate became non-finite at t = %s", text);
        return FMU_DISCARD;
    }
    return FMU_OK;
}

/* --- Model Exchange ------------------------------------------------------------------- */

void model_me_evaluate(fmu_instance *c)
{
    const ob_observer *o = (const ob_observer *)c->model;
    *fmu_reals(c, V_d1_hat) = ob_d1_hat_of(o, fmu_reals(c, V_mu_hat));
    /* Section 4, after (33): the measured y (a direct feedthrough; docs/paper-notes.md C7) */
    *fmu_reals(c, V_y_dot_hat) = *fmu_reals(c, V_z2_hat) - o->kd * *fmu_reals(c, V_y);
    derivatives(c);
}

int model_me_event(fmu_instance *c, double *next_time)
{
    (void)c, (void)next_time;
    return 0; /* smooth: no time events */
}

/* The row index in Y = [z1, z2, mu] of a scalar of z1_hat, z2_hat, mu_hat or their
   derivatives; -1 for any other variable. */
static int estimate_index(int v, int k)
{
    switch (v) {
    case V_z1_hat: case V_der_z1_hat: return 0;
    case V_z2_hat: case V_der_z2_hat: return 1;
    case V_mu_hat: case V_der_mu_hat: return OB_M + k;
    default: return -1;
    }
}

double model_me_partial(fmu_instance *c, int unknown, int known)
{
    const ob_observer *o = (const ob_observer *)c->model;
    int u = c->owner[unknown], x = c->owner[known], n = o->design.n;
    int i = estimate_index(u, unknown - c->offset[u]), j = estimate_index(x, known - c->offset[x]);
    int derivative = u == V_der_z1_hat || u == V_der_z2_hat || u == V_der_mu_hat;
    if (derivative) {
        if (i >= n) {
            return 0.0;
        }
        if (x == V_y) {
            return o->design.L[i] + (i == 0 ? -o->kd : i == 1 ? -o->kg * cos(*fmu_reals(c, V_y)) : 0.0);
        }
        if (x == V_u) {
            return i == 1 ? o->inv_a : 0.0;
        }
        return j >= 0 && j < n ? o->design.F[i * n + j] - (j == 0 ? o->design.L[i] : 0.0) : 0.0;
    }
    switch (u) {
    case V_d1_hat: return x == V_mu_hat && j - OB_M < o->design.q ? o->design.S[j - OB_M] : 0.0;
    case V_y_dot_hat: return x == V_z2_hat ? 1.0 : x == V_y ? -o->kd : 0.0;
    default: return i >= 0 && i == j && x == u ? 1.0 : 0.0; /* an estimate is its own state */
    }
}
