/* One classical RK4 step, shared by the Model Exchange components of the step loop (me_rk4.c)
 * and the continuous loop (continuous_loop.c): fascdf.fmi.integrators.Rk4._step's operations in
 * its order, so that both compiled loops give their Python loops' bits. Internal to the library.
 */
#ifndef FASCDF_MASTER_LOOP_RK4_H
#define FASCDF_MASTER_LOOP_RK4_H

#include <stdint.h>

/* The right-hand side: dx = f(t, x); nonzero when a call into an FMU failed. */
typedef int (*ml_rhs)(void *context, double t, const double *x, double *dx);

/* From (t, xs) over h into out; work holds 5 n doubles. Nonzero as soon as rhs fails. */
static inline int ml_rk4_step(ml_rhs rhs, void *context, int32_t n, double *work, double t, const double *xs,
                              double h, double *out)
{
    double *k1 = work, *k2 = k1 + n, *k3 = k2 + n, *k4 = k3 + n, *stage = k4 + n;
    const double half = 0.5 * h;
    for (int32_t i = 0; i < n; i++)
        stage[i] = xs[i];
    if (rhs(context, t, stage, k1))
        return 1;
    for (int32_t i = 0; i < n; i++)
        stage[i] = xs[i] + half * k1[i];
    if (rhs(context, t + half, stage, k2))
        return 1;
    for (int32_t i = 0; i < n; i++)
        stage[i] = xs[i] + half * k2[i];
    if (rhs(context, t + half, stage, k3))
        return 1;
    for (int32_t i = 0; i < n; i++)
        stage[i] = xs[i] + h * k3[i];
    if (rhs(context, t + h, stage, k4))
        return 1;
    const double sixth = h / 6.0;
    for (int32_t i = 0; i < n; i++)
        out[i] = xs[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return 0;
}

#endif
