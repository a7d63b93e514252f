/* Classical fixed-step RK4 for a Model Exchange component in the compiled loop, with state
 * events located by the Illinois variant of regula falsi (see me_component.h).
 *
 * The same arithmetic, in the same order, as fascdf/fmi/integrators.py Rk4 (the Python loop),
 * so both loops give the same bits (-ffp-contract=off): n = max(1, ceil(span / max_substep *
 * (1 - 1e-12))) equal sub-steps per advance, the indicators' signs compared after each, the
 * first crossing located to RK4_ROOT_TOLERANCE relative, completedIntegratorStep after each
 * sub-step (and after a located crossing, whose answer is then not asked).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "me_component.h"
#include "rk4.h"

/* integrators.py RK4_ROOT_TOLERANCE */
#define RK4_ROOT_TOLERANCE 1e-12
#define RK4_ROOT_ITERATIONS 100

int ml_me_rk4_reset(ml_me *me, double t)
{
    me->t = t;
    if (me->nz)
        return ml_me_indicators(me, t, me->x, me->z0);
    return 0;
}

static int me_rhs(void *me, double t, const double *x, double *dx)
{
    return ml_me_rhs(me, t, x, dx);
}

/* One RK4 step of size h from (t, xs) into out (rk4.h). */
static int rk4_step(ml_me *me, double t, const double *xs, double h, double *out)
{
    if (ml_rk4_step(me_rhs, me, me->nx, me->work, t, xs, h, out))
        return 1;
    me->rhs_evaluations += 4;
    return 0;
}

static int crossed(double a, double b)
{
    return (a > 0.0) != (b > 0.0);
}

/* The first zero crossing in (t_start, me->t]: me->t and me->x put just past it (Rk4._locate). */
static int locate(ml_me *me, double t_start, const double *x_start)
{
    int32_t index = 0;
    while (index < me->nz && !crossed(me->z0[index], me->z1[index]))
        index++;
    double *trial = me->work + 6 * me->nx;
    double a = t_start, b = me->t;
    double fa = me->z0[index], fb = me->z1[index];
    int side = 0;
    for (int i = 0; i < RK4_ROOT_ITERATIONS; i++) {
        if (b - a <= RK4_ROOT_TOLERANCE * fmax(1.0, fabs(b)))
            break;
        double c = fb != fa ? b - fb * (b - a) / (fb - fa) : 0.5 * (a + b);
        if (!(a < c && c < b))
            c = 0.5 * (a + b);
        if (rk4_step(me, t_start, x_start, c - t_start, trial))
            return 1;
        if (ml_me_indicators(me, c, trial, me->z1))
            return 1;
        const double fc = me->z1[index];
        if ((fc > 0.0) == (fa > 0.0)) {
            a = c;
            fa = fc;
            if (side == -1)
                fb *= 0.5;
            side = -1;
        } else {
            b = c;
            fb = fc;
            if (side == 1)
                fa *= 0.5;
            side = 1;
        }
    }
    if (rk4_step(me, t_start, x_start, b - t_start, me->x))   /* b: on the far side of the crossing */
        return 1;
    me->t = b;
    return 0;
}

int ml_me_rk4_advance(ml_me *me, double t_stop, int *state_event, int *step_event)
{
    *state_event = *step_event = 0;
    const double span = t_stop - me->t;
    if (span <= 0.0)
        return 0;
    const double count = ceil(span / me->max_substep * (1.0 - 1e-12));
    const int64_t n = count < 1.0 ? 1 : (int64_t)count;
    const double t0 = me->t;
    double *x_start = me->work + 5 * me->nx;
    for (int64_t i = 0; i < n; i++) {
        const double t_next = i == n - 1 ? t_stop : t0 + (double)(i + 1) * (span / (double)n);
        for (int32_t j = 0; j < me->nx; j++)
            x_start[j] = me->x[j];
        const double t_start = me->t;
        if (rk4_step(me, t_start, x_start, t_next - t_start, me->x))
            return 1;
        me->t = t_next;
        me->steps += 1;
        int enter = 0;
        if (me->nz) {
            if (ml_me_indicators(me, me->t, me->x, me->z1))
                return 1;
            int any = 0;
            for (int32_t j = 0; j < me->nz; j++)
                any |= crossed(me->z0[j], me->z1[j]);
            if (any) {
                if (locate(me, t_start, x_start))
                    return 1;
                me->state_events += 1;
                if (ml_me_completed(me, me->t, me->x, &enter))
                    return 1;
                *state_event = 1;
                return 0;
            }
            for (int32_t j = 0; j < me->nz; j++)
                me->z0[j] = me->z1[j];
        }
        if (ml_me_completed(me, me->t, me->x, &enter))
            return 1;
        if (enter) {
            me->step_events += 1;
            *step_event = 1;
            return 0;
        }
    }
    return 0;
}
