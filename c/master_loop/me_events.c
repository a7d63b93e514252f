/* A Model Exchange component's communication step in the compiled loop: the FMU's calls, the
 * events and the event iteration (see me_component.h), behind a doStep-shaped entry
 * (ml_me_do_step2 for FMI 2, ml_me_do_step3 for FMI 3), so that ml_run steps it as it steps a
 * Co-Simulation FMU.
 *
 * me_step is fascdf/fmi/model_exchange.py's do_step and _event_iteration, step for step:
 * changed inputs restart the integrator (an indicator that changes sign there is an event),
 * a due time event, then advance to the end of the step or the next time event, with the
 * event iteration after every state, step or time event. Any failure ends the step with
 * Error and ml_me.reason set; the Python side raises what its own loop raises there. ml_run
 * passes the FMU's instance to doStep, so the component's data is found by instance in a
 * small registry (ml_me_register / ml_me_unregister).
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "me_component.h"

#define ML_EXPORT __attribute__((visibility("default")))
#define ML_ME_MAX 64

static ml_me *ml_me_table[ML_ME_MAX];

ML_EXPORT int32_t ml_me_register(ml_me *me)
{
    if (me->abi_version != ML_ME_ABI_VERSION)
        return -2;
    for (int i = 0; i < ML_ME_MAX; i++) {
        if (!ml_me_table[i] || ml_me_table[i]->instance == me->instance) {
            ml_me_table[i] = me;
            return 0;
        }
    }
    return -1;
}

ML_EXPORT void ml_me_unregister(ml_me *me)
{
    for (int i = 0; i < ML_ME_MAX; i++)
        if (ml_me_table[i] == me)
            ml_me_table[i] = NULL;
}

/* sizeof(ml_me), for the ctypes mirror to check its layout against */
ML_EXPORT int64_t ml_me_layout(void)
{
    return (int64_t)sizeof(ml_me);
}

static ml_me *find(void *instance)
{
    for (int i = 0; i < ML_ME_MAX; i++)
        if (ml_me_table[i] && ml_me_table[i]->instance == instance)
            return ml_me_table[i];
    return NULL;
}

int ml_me_fail(ml_me *me, int32_t reason, int32_t call, int32_t status)
{
    me->reason = reason;
    me->failed_call = call;
    me->status = status;
    return 1;
}

static int checked(ml_me *me, int status, int32_t call)
{
    return status > 1 ? ml_me_fail(me, ML_ME_STATUS, call, status) : 0;
}

/* FMI 2 and 3 take the same arguments for these (instance, then time or a double buffer) */
static int set_time(ml_me *me, double t)
{
    return checked(me, (int)((fmi2SetTimeTYPE *)me->functions[ML_ME_SET_TIME])(me->instance, t), ML_ME_SET_TIME);
}

static int vector_call(ml_me *me, int32_t call, double *values, int32_t n)
{
    typedef int vector_fn(void *, double *, size_t);
    return checked(me, ((vector_fn *)me->functions[call])(me->instance, values, (size_t)n), call);
}

static int set_states(ml_me *me, const double *x)
{
    typedef int set_fn(void *, const double *, size_t);
    const int status = ((set_fn *)me->functions[ML_ME_SET_STATES])(me->instance, x, (size_t)me->nx);
    return checked(me, status, ML_ME_SET_STATES);
}

int ml_me_rhs(ml_me *me, double t, const double *x, double *dx)
{
    if (set_time(me, t) || set_states(me, x))
        return 1;
    return vector_call(me, ML_ME_GET_DERIVATIVES, dx, me->nx);
}

int ml_me_indicators(ml_me *me, double t, const double *x, double *z)
{
    if (set_time(me, t) || (me->nx && set_states(me, x)))
        return 1;
    return vector_call(me, ML_ME_GET_INDICATORS, z, me->nz);
}

int ml_me_completed(ml_me *me, double t, const double *x, int *enter)
{
    if (set_time(me, t) || (me->nx && set_states(me, x)))
        return 1;
    int status, terminate;
    if (me->fmi_version == 2) {
        fmi2Boolean e = fmi2False, s = fmi2False;
        status = (int)((fmi2CompletedIntegratorStepTYPE *)me->functions[ML_ME_COMPLETED])(me->instance, fmi2True,
                                                                                          &e, &s);
        *enter = e != fmi2False;
        terminate = s != fmi2False;
    } else {
        fmi3Boolean e = fmi3False, s = fmi3False;
        status = (int)((fmi3CompletedIntegratorStepTYPE *)me->functions[ML_ME_COMPLETED])(me->instance, fmi3True,
                                                                                          &e, &s);
        *enter = e;
        terminate = s;
    }
    if (checked(me, status, ML_ME_COMPLETED))
        return 1;
    if (terminate) {
        me->fail_time = t;
        return ml_me_fail(me, ML_ME_TERMINATE, ML_ME_COMPLETED, 0);
    }
    return 0;
}

static int reset(ml_me *me, double t)
{
    return me->solver == ML_ME_CVODE ? ml_me_cvode_reset(me, t) : ml_me_rk4_reset(me, t);
}

static int advance(ml_me *me, double t_stop, int *state_event, int *step_event)
{
    if (me->solver == ML_ME_CVODE)
        return ml_me_cvode_advance(me, t_stop, state_event, step_event);
    return ml_me_rk4_advance(me, t_stop, state_event, step_event);
}

/* One fmi2NewDiscreteStates / fmi3UpdateDiscreteStates call. */
static int update_discrete_states(ml_me *me, int *needed, int *terminate, int *next_defined, double *next_time)
{
    int status;
    if (me->fmi_version == 2) {
        fmi2EventInfo info = { fmi2False, fmi2False, fmi2False, fmi2False, fmi2False, 0.0 };
        status = (int)((fmi2NewDiscreteStatesTYPE *)me->functions[ML_ME_NEW_DISCRETE_STATES])(me->instance, &info);
        *needed = info.newDiscreteStatesNeeded != fmi2False;
        *terminate = info.terminateSimulation != fmi2False;
        *next_defined = info.nextEventTimeDefined != fmi2False;
        *next_time = info.nextEventTime;
    } else {
        fmi3Boolean update = fmi3False, stop = fmi3False, nominals = fmi3False, values = fmi3False;
        fmi3Boolean defined = fmi3False;
        fmi3Float64 time = 0.0;
        status = (int)((fmi3UpdateDiscreteStatesTYPE *)me->functions[ML_ME_NEW_DISCRETE_STATES])(
            me->instance, &update, &stop, &nominals, &values, &defined, &time);
        *needed = update;
        *terminate = stop;
        *next_defined = defined;
        *next_time = time;
    }
    return checked(me, status, ML_ME_NEW_DISCRETE_STATES);
}

/* Event Mode at time t: the event iteration, then Continuous-Time Mode (the states re-read,
   the next time event, the integrator restarted, the indicators read). */
static int event_iteration(ml_me *me, double t)
{
    typedef int mode_fn(void *);
    if (checked(me, ((mode_fn *)me->functions[ML_ME_ENTER_EVENT_MODE])(me->instance), ML_ME_ENTER_EVENT_MODE))
        return 1;
    int needed = 1, terminate = 0, next_defined = 0;
    double next_time = 0.0;
    for (int32_t i = 0; i < me->max_event_iterations && needed; i++) {
        if (update_discrete_states(me, &needed, &terminate, &next_defined, &next_time))
            return 1;
        if (terminate) {
            me->fail_time = t;
            return ml_me_fail(me, ML_ME_TERMINATE, ML_ME_NEW_DISCRETE_STATES, 0);
        }
    }
    if (needed) {
        me->fail_time = t;
        return ml_me_fail(me, ML_ME_EVENT_ITERATIONS, ML_ME_NEW_DISCRETE_STATES, 0);
    }
    const int status = ((mode_fn *)me->functions[ML_ME_ENTER_CONTINUOUS_TIME_MODE])(me->instance);
    if (checked(me, status, ML_ME_ENTER_CONTINUOUS_TIME_MODE))
        return 1;
    me->next_defined = next_defined;
    me->next_event = next_time;
    if (me->nx && vector_call(me, ML_ME_GET_STATES, me->x, me->nx))
        return 1;
    if (reset(me, t))
        return 1;
    return me->nz ? ml_me_indicators(me, t, me->x, me->z) : 0;
}

/* New inputs since the last step (the Python side's set_reals keeps the same record). */
static void note_inputs(ml_me *me)
{
    bool changed = false;
    for (int32_t i = 0; i < me->n_inputs; i++)
        changed |= me->inputs[i] != me->last_inputs[i];   /* NaN differs from everything, as in Python */
    if (!changed)
        return;
    for (int32_t i = 0; i < me->n_inputs; i++)
        me->last_inputs[i] = me->inputs[i];
    me->inputs_changed = 1;
}

static int me_step(ml_me *me, double time, double step)
{
    const double end = time + step;
    const double eps = 1e-13 * fmax(1.0, fabs(end));
    note_inputs(me);
    if (me->inputs_changed || me->t != time) {
        me->inputs_changed = 0;
        if (reset(me, time))
            return 1;
        if (me->nz) {   /* new inputs may have moved an indicator across zero: an event here */
            for (int32_t i = 0; i < me->nz; i++)
                me->z_saved[i] = me->z[i];
            if (ml_me_indicators(me, time, me->x, me->z))
                return 1;
            bool moved = false;
            for (int32_t i = 0; i < me->nz; i++)
                moved |= (me->z_saved[i] > 0.0) != (me->z[i] > 0.0);
            if (moved && event_iteration(me, time))
                return 1;
        }
    }
    if (me->next_defined && me->next_event <= time + eps) {
        me->time_events += 1;
        if (event_iteration(me, time))
            return 1;
    }
    double t = time;
    while (end - t > eps) {
        const double stop = !me->next_defined || me->next_event >= end - eps ? end : me->next_event;
        int state_event = 0, step_event = 0;
        if (advance(me, stop, &state_event, &step_event))
            return 1;
        t = me->t;
        const int time_event = me->next_defined && me->next_event <= t + eps;
        if (time_event)
            me->time_events += 1;
        if ((state_event || step_event || time_event) && event_iteration(me, t))
            return 1;
    }
    return 0;
}

static int run_step(void *instance, double time, double step)
{
    ml_me *me = find(instance);
    if (!me)
        return 3;
    me->reason = ML_ME_OK;
    return me_step(me, time, step) ? 3 : 0;
}

ML_EXPORT fmi2Status ml_me_do_step2(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    (void)no_prior;
    return (fmi2Status)run_step(c, t, h);
}

ML_EXPORT fmi3Status ml_me_do_step3(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior,
                                    fmi3Boolean *event_handling_needed, fmi3Boolean *terminate_simulation,
                                    fmi3Boolean *early_return, fmi3Float64 *last_successful_time)
{
    (void)no_prior;
    const int status = run_step(instance, t, h);
    *event_handling_needed = fmi3False;
    *terminate_simulation = fmi3False;
    *early_return = fmi3False;
    *last_successful_time = t + h;
    return (fmi3Status)status;
}
