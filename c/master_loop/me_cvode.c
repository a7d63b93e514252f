/* SUNDIALS CVODE for a Model Exchange component in the compiled loop (see me_component.h).
 *
 * The CVODE memory is made on the Python side by fascdf.fmi.integrators.Cvode with the same
 * options as the Python loop's, but with the right-hand side and root functions below (C,
 * user data: the component's ml_me), so CVODE runs without entering Python. Its functions
 * (CVode, CVodeSetStopTime, CVodeReInit, N_VGetArrayPointer) come from the libraries fmpy
 * ships, as addresses: this library links no SUNDIALS of its own. Cvode.advance's steps in
 * its order: one internal step at a time (CV_ONE_STEP) up to a stop time, completedIntegratorStep
 * after each, so both loops make the same calls and get the same bits.
 */
#include <stddef.h>
#include <stdint.h>

#include "me_component.h"

#define ML_EXPORT __attribute__((visibility("default")))

/* cvode.h */
#define CV_SUCCESS 0
#define CV_TSTOP_RETURN 1
#define CV_ROOT_RETURN 2
#define CV_ONE_STEP 2

typedef int cvode_fn(void *mem, double tout, void *yout, double *tret, int itask);
typedef int set_stop_time_fn(void *mem, double tstop);
typedef int reinit_fn(void *mem, double t0, void *y0);
typedef double *array_fn(void *vector);

static double *data(const ml_me *me, void *vector)
{
    return ((array_fn *)me->sundials[ML_CV_ARRAY])(vector);
}

/* CVRhsFn: integrators.py Cvode's f */
ML_EXPORT int ml_me_cvode_rhs(double t, void *y, void *ydot, void *user_data)
{
    ml_me *me = (ml_me *)user_data;
    me->rhs_evaluations += 1;
    if (me->nx == 0) {
        data(me, ydot)[0] = 0.0;
        return 0;
    }
    return ml_me_rhs(me, t, data(me, y), data(me, ydot)) ? -1 : 0;
}

/* CVRootFn: Cvode's g */
ML_EXPORT int ml_me_cvode_roots(double t, void *y, double *gout, void *user_data)
{
    ml_me *me = (ml_me *)user_data;
    return ml_me_indicators(me, t, data(me, y), gout) ? -1 : 0;
}

static int solver_failed(ml_me *me, int32_t call, int flag, double t)
{
    me->cvode_flag = flag;
    me->fail_time = t;
    return ml_me_fail(me, ML_ME_SOLVER, call, 0);
}

int ml_me_cvode_reset(ml_me *me, double t)
{
    me->t = t;
    const int flag = ((reinit_fn *)me->sundials[ML_CV_REINIT])(me->cvode_mem, t, me->y);
    return flag != CV_SUCCESS ? solver_failed(me, ML_CV_REINIT, flag, t) : 0;
}

int ml_me_cvode_advance(ml_me *me, double t_stop, int *state_event, int *step_event)
{
    *state_event = *step_event = 0;
    if (t_stop <= me->t)
        return 0;
    int flag = ((set_stop_time_fn *)me->sundials[ML_CV_SET_STOP_TIME])(me->cvode_mem, t_stop);
    if (flag != CV_SUCCESS)
        return solver_failed(me, ML_CV_SET_STOP_TIME, flag, me->t);
    cvode_fn *cvode = (cvode_fn *)me->sundials[ML_CV_CVODE];
    for (;;) {
        flag = cvode(me->cvode_mem, t_stop, me->y, &me->tret, CV_ONE_STEP);
        if (me->reason != ML_ME_OK)   /* a callback's FMI call failed: that is the error */
            return 1;
        if (flag < 0)
            return solver_failed(me, ML_CV_CVODE, flag, me->tret);
        me->steps += 1;
        me->t = flag == CV_TSTOP_RETURN ? t_stop : me->tret;
        int enter = 0;
        if (ml_me_completed(me, me->t, me->x, &enter))
            return 1;
        if (flag == CV_ROOT_RETURN) {
            me->state_events += 1;
            *state_event = 1;
            *step_event = enter;
            return 0;
        }
        if (enter) {
            me->step_events += 1;
            *step_event = 1;
            return 0;
        }
        if (flag == CV_TSTOP_RETURN || me->t >= t_stop)
            return 0;
    }
}
