/* The continuous mode in C: every Model Exchange component of a system integrated together by
 * fixed-step RK4 on one state vector, the connections evaluated at every right-hand-side
 * evaluation (fascdf/sim/continuous.py is the reference this is tested against, bit for bit).
 *
 * mc_run() runs communication steps [k_begin, k_end) on the structures of the step loop
 * (ml_system: the components' value transfers, held and direct inputs in step order, the
 * exchange slots, bounds and recording) plus one mc_component per component (its Model
 * Exchange functions and its states' place in x). The arithmetic and the order of the FMI
 * calls that matter are those of the Python loop (fascdf.fmi.integrators.Rk4 over
 * fascdf.sim.continuous._Flattened), so both give the same bits (-ffp-contract=off):
 *
 * - per communication step [t_k, t_k+1]: up to the next time event of any component, or the
 *   step's end when the event is within 1e-13 relative of it; n = max(1, ceil(span /
 *   max_substep * (1 - 1e-12))) equal RK4 sub-steps; after each, the point is evaluated and
 *   every component's CompletedIntegratorStep called; a time event, or a step event
 *   (enterEventMode), is an event of the whole system, as in a flattened model: every
 *   component enters Event Mode, then passes in step order (each component's inputs from the
 *   current values, one NewDiscreteStates / UpdateDiscreteStates, its outputs published, so a
 *   component's new discrete values reach those after it in the same pass and those before it
 *   in the next) until no component asks for another (at most 100 passes), then every
 *   component's EnterContinuousTimeMode, its states read back and its next time event; the
 *   integration goes on from there, up to the earliest time event of any component;
 * - a right-hand-side evaluation: time and states into every component, then in step order
 *   each component's inputs (the sources' values of the same instant) and outputs, then every
 *   held input once more (its source may come later in the order), then the derivatives;
 * - at t_k+1: the outputs (of the last sub-step's evaluation, or evaluated anew after an
 *   event) checked against their bounds, a row recorded every record_interval steps.
 *
 * Systems with event indicators stay in the Python loop (no root finding here).
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "master_loop.h"
#include "rk4.h"
#include "transfers.h"

#define ML_EXPORT __attribute__((visibility("default")))
#define MC_ABI_VERSION 2
/* more event iterations than this at one instant is an error (MAX_EVENT_ITERATIONS in Python) */
#define MC_MAX_EVENT_ITERATIONS 100

/* ml_outcome.call of a failed Model Exchange call: MC_CALL_BASE + one of these */
enum {
    MC_SET_TIME = 0, MC_SET_STATES = 1, MC_GET_DERIVATIVES = 2, MC_COMPLETED = 3, MC_ENTER_EVENT_MODE = 4,
    MC_UPDATE_DISCRETE_STATES = 5, MC_ENTER_CONTINUOUS_TIME_MODE = 6, MC_GET_STATES = 7
};
#define MC_CALL_BASE 3
/* ml_outcome.code beyond master_loop.h's: the event iteration did not settle */
#define MC_EVENT_LOOP 7

/* One Model Exchange component, in the step order of ml_system.components. */
typedef struct {
    int32_t fmi_version;
    int32_t nx;                   /* its continuous states */
    int32_t offset;               /* the first of them in mc_system.x */
    int32_t asking;               /* its last update asked for another event iteration */
    void *instance;
    void *set_time, *set_states, *get_derivatives, *completed, *get_states;
    void *enter_event_mode, *update_discrete_states, *enter_continuous_time_mode;
    double next_event;            /* the time event it asked for; NAN: none */
} mc_component;

/* The run: the step loop's structures, the joint state vector and the integrator's counters. */
typedef struct {
    int32_t abi_version;
    int32_t nx;
    ml_system *system;
    mc_component *components;     /* system->n_components of them */
    double *x;                    /* nx: the states of all components */
    double *work;                 /* 6 nx: k1..k4, stage, x_start */
    double max_substep;
    double t;                     /* the integrator's time */
    int32_t started;              /* 0 until the first point has been evaluated */
    int32_t failed_component;     /* for a failure reported through ml_outcome, also here */
    double failure_time;          /* the loop's time when it failed (the message's t) */
    int64_t steps, rhs_evaluations, step_events, time_events;
} mc_system;

typedef struct {
    mc_system *m;
    ml_outcome *out;
    bool fresh;                   /* the last evaluation was of (fresh_time, m->x), after a sub-step */
    double fresh_time;
} mc_run_state;

static int fail_call(mc_run_state *r, int32_t component, int32_t call, int status)
{
    r->out->component = component;
    r->out->call = MC_CALL_BASE + call;
    r->out->part = 0;
    r->out->status = status;
    r->out->code = ML_STATUS;
    return 1;
}

static int fail_transfer(mc_run_state *r, int32_t component, int32_t call, int32_t part, int status)
{
    r->out->component = component;
    r->out->call = call;
    r->out->part = part;
    r->out->status = status;
    r->out->code = ML_STATUS;
    return 1;
}

static int stopped_by(mc_run_state *r, int32_t component, int32_t call, int32_t code)
{
    r->out->component = component;
    r->out->call = MC_CALL_BASE + call;
    r->out->code = code;
    return 1;
}

static int set_time(mc_run_state *r, int32_t i, double t)
{
    const mc_component *c = &r->m->components[i];
    const int status = (int)((fmi2SetTimeTYPE *)c->set_time)(c->instance, t);
    return status > 1 ? fail_call(r, i, MC_SET_TIME, status) : 0;
}

static int set_states(mc_run_state *r, int32_t i, const double *x)
{
    const mc_component *c = &r->m->components[i];
    const int status = (int)((fmi2SetContinuousStatesTYPE *)c->set_states)(c->instance, x + c->offset,
                                                                             (size_t)c->nx);
    return status > 1 ? fail_call(r, i, MC_SET_STATES, status) : 0;
}

/* Component i's inputs into the FMU (its in_values as they are). */
static int set_inputs(mc_run_state *r, int32_t i)
{
    ml_component *c = &r->m->system->components[i];
    for (int32_t p = 0; c->n_in > 0 && p < c->n_sets; p++) {
        const fmi3Status status = ml_transfer_set(c, &c->sets[p]);
        if (status > fmi3Warning)
            return fail_transfer(r, i, ML_CALL_SET, p, (int)status);
    }
    return 0;
}

static void take_held(ml_component *c, const double *current)
{
    for (int32_t j = 0; j < c->n_held; j++)
        c->in_values[c->held_position[j]] = current[c->held_slot[j]] * c->held_scale[j];
}

/* Its held and direct inputs from the current values. */
static void take_inputs(ml_component *c, const double *current)
{
    take_held(c, current);
    for (int32_t j = 0; j < c->n_direct; j++)
        c->in_values[c->direct_position[j]] = current[c->direct_slot[j]] * c->direct_scale[j];
}

/* Component i's outputs into the current values. */
static int publish(mc_run_state *r, int32_t i)
{
    ml_component *c = &r->m->system->components[i];
    if (c->n_out <= 0)
        return 0;
    for (int32_t p = 0; p < c->n_gets; p++) {
        const fmi3Status status = ml_transfer_get(c, &c->gets[p]);
        if (status > fmi3Warning)
            return fail_transfer(r, i, ML_CALL_GET, p, (int)status);
    }
    for (int32_t j = 0; j < c->n_out; j++)
        r->m->system->current[c->first_slot + j] = c->out_values[j];
    return 0;
}

/* The connections at the point set before: in step order each component's inputs, then its
   outputs published; then every held input once more (Flattened.evaluate's two passes). */
static int exchange(mc_run_state *r)
{
    ml_system *s = r->m->system;
    double *current = s->current;
    for (int32_t i = 0; i < s->n_components; i++) {
        take_inputs(&s->components[i], current);
        if (set_inputs(r, i) || publish(r, i))
            return 1;
    }
    for (int32_t i = 0; i < s->n_components; i++) {
        ml_component *c = &s->components[i];
        if (c->n_held == 0)
            continue;
        take_held(c, current);
        if (set_inputs(r, i))
            return 1;
    }
    return 0;
}

/* Time and states into every component (those with states), then the connections. */
static int evaluate(mc_run_state *r, double t, const double *x)
{
    const int32_t n = r->m->system->n_components;
    r->fresh = false;
    for (int32_t i = 0; i < n; i++) {
        if (r->m->components[i].nx == 0)
            continue;
        if (set_time(r, i, t) || set_states(r, i, x))
            return 1;
    }
    return exchange(r);
}

/* The joint right-hand side at (t, x) into dx. */
static int rhs(mc_run_state *r, double t, const double *x, double *dx)
{
    if (evaluate(r, t, x))
        return 1;
    const int32_t n = r->m->system->n_components;
    for (int32_t i = 0; i < n; i++) {
        const mc_component *c = &r->m->components[i];
        if (c->nx == 0)
            continue;
        const int status = (int)((fmi2GetDerivativesTYPE *)c->get_derivatives)(c->instance, dx + c->offset,
                                                                                 (size_t)c->nx);
        if (status > 1)
            return fail_call(r, i, MC_GET_DERIVATIVES, status);
    }
    return 0;
}

static int system_rhs(void *r, double t, const double *x, double *dx)
{
    return rhs(r, t, x, dx);
}

/* One RK4 step of size h from (t, xs) into out (rk4.h). */
static int rk4_step(mc_run_state *r, double t, const double *xs, double h, double *out)
{
    mc_system *m = r->m;
    if (ml_rk4_step(system_rhs, r, m->nx, m->work, t, xs, h, out))
        return 1;
    m->rhs_evaluations += 4;
    return 0;
}

/* The point reached evaluated, then every component's CompletedIntegratorStep; *enter: one
   of them asked for Event Mode (a step event). The evaluation set the time and states of the
   components that have states (a component without sets only its time here, as the Python
   loop's completed_function does). */
static int completed(mc_run_state *r, double t, const double *x, bool *enter)
{
    if (evaluate(r, t, x))
        return 1;
    r->fresh = true;
    r->fresh_time = t;
    *enter = false;
    const int32_t n = r->m->system->n_components;
    for (int32_t i = 0; i < n; i++) {
        const mc_component *c = &r->m->components[i];
        if (c->nx == 0 && set_time(r, i, t))
            return 1;
        int status;
        bool asks, terminate;
        if (c->fmi_version == 2) {
            fmi2Boolean e = fmi2False, s = fmi2False;
            status = (int)((fmi2CompletedIntegratorStepTYPE *)c->completed)(c->instance, fmi2True, &e, &s);
            asks = e != fmi2False;
            terminate = s != fmi2False;
        } else {
            fmi3Boolean e = fmi3False, s = fmi3False;
            status = (int)((fmi3CompletedIntegratorStepTYPE *)c->completed)(c->instance, fmi3True, &e, &s);
            asks = e;
            terminate = s;
        }
        if (status > 1)
            return fail_call(r, i, MC_COMPLETED, status);
        if (terminate)
            return stopped_by(r, i, MC_COMPLETED, ML_TERMINATED);
        *enter = *enter || asks;
    }
    return 0;
}

/* One NewDiscreteStates / UpdateDiscreteStates of component i: *needed, its next time event. */
static int update_discrete_states(mc_run_state *r, int32_t i, bool *needed)
{
    mc_component *c = &r->m->components[i];
    int status;
    bool terminate, defined;
    double next;
    if (c->fmi_version == 2) {
        fmi2EventInfo info = { 0 };
        status = (int)((fmi2NewDiscreteStatesTYPE *)c->update_discrete_states)(c->instance, &info);
        *needed = info.newDiscreteStatesNeeded != fmi2False;
        terminate = info.terminateSimulation != fmi2False;
        defined = info.nextEventTimeDefined != fmi2False;
        next = info.nextEventTime;
    } else {
        fmi3Boolean update = fmi3False, stop = fmi3False, nominals = fmi3False, values = fmi3False;
        fmi3Boolean has_next = fmi3False;
        fmi3Float64 when = 0.0;
        status = (int)((fmi3UpdateDiscreteStatesTYPE *)c->update_discrete_states)(
            c->instance, &update, &stop, &nominals, &values, &has_next, &when);
        *needed = update;
        terminate = stop;
        defined = has_next;
        next = when;
    }
    if (status > 1)
        return fail_call(r, i, MC_UPDATE_DISCRETE_STATES, status);
    if (terminate)
        return stopped_by(r, i, MC_UPDATE_DISCRETE_STATES, ML_TERMINATED);
    c->next_event = defined ? next : NAN;
    c->asking = *needed;
    return 0;
}

/* The joint event iteration at an event of any component (Flattened.events): every component
   in Event Mode; passes in step order (its inputs from the current values, one update, its
   outputs published) until none asks for another, at most MC_MAX_EVENT_ITERATIONS; then every
   component in Continuous-Time Mode, its states into x. */
static int events(mc_run_state *r, double *x)
{
    ml_system *s = r->m->system;
    const int32_t n = s->n_components;
    r->fresh = false;
    for (int32_t i = 0; i < n; i++) {
        mc_component *c = &r->m->components[i];
        const int status = (int)((fmi2EnterEventModeTYPE *)c->enter_event_mode)(c->instance);
        if (status > 1)
            return fail_call(r, i, MC_ENTER_EVENT_MODE, status);
    }
    bool asking = true;
    for (int iteration = 0; iteration < MC_MAX_EVENT_ITERATIONS && asking; iteration++) {
        asking = false;
        for (int32_t i = 0; i < n; i++) {
            take_inputs(&s->components[i], s->current);
            bool needed;
            if (set_inputs(r, i) || update_discrete_states(r, i, &needed) || publish(r, i))
                return 1;
            asking = asking || needed;
        }
    }
    if (asking)   /* the components still asking are those with mc_component.asking set */
        return stopped_by(r, 0, MC_UPDATE_DISCRETE_STATES, MC_EVENT_LOOP);
    for (int32_t i = 0; i < n; i++) {
        mc_component *c = &r->m->components[i];
        int status = (int)((fmi2EnterContinuousTimeModeTYPE *)c->enter_continuous_time_mode)(c->instance);
        if (status > 1)
            return fail_call(r, i, MC_ENTER_CONTINUOUS_TIME_MODE, status);
        if (c->nx > 0) {
            status = (int)((fmi2GetContinuousStatesTYPE *)c->get_states)(c->instance, x + c->offset, (size_t)c->nx);
            if (status > 1)
                return fail_call(r, i, MC_GET_STATES, status);
        }
    }
    return 0;
}

/* The earliest time event of any component; NAN: none. */
static double next_event(const mc_system *m)
{
    double next = NAN;
    for (int32_t i = 0; i < m->system->n_components; i++) {
        const double e = m->components[i].next_event;
        if (!isnan(e) && (isnan(next) || e < next))
            next = e;
    }
    return next;
}

/* RK4 from m->t towards t_stop (Rk4.advance): *step_event when a component asked for Event
   Mode after a sub-step (the integration stops there). */
static int advance(mc_run_state *r, double t_stop, bool *step_event)
{
    mc_system *m = r->m;
    *step_event = false;
    const double span = t_stop - m->t;
    if (!(span > 0.0))
        return 0;
    const double count = ceil(span / m->max_substep * (1.0 - 1e-12));
    const int64_t n = count < 1.0 ? 1 : (int64_t)count;
    const double t0 = m->t;
    double *x_start = m->work + 5 * m->nx;
    for (int64_t i = 0; i < n; i++) {
        const double t_next = i == n - 1 ? t_stop : t0 + (double)(i + 1) * (span / (double)n);
        for (int32_t j = 0; j < m->nx; j++)
            x_start[j] = m->x[j];
        const double t_start = m->t;
        if (rk4_step(r, t_start, x_start, t_next - t_start, m->x))
            return 1;
        m->t = t_next;
        m->steps += 1;
        bool enter;
        if (completed(r, m->t, m->x, &enter))
            return 1;
        if (enter) {
            m->step_events += 1;
            *step_event = true;
            return 0;
        }
    }
    return 0;
}

/* The point t_k+1 as the outputs are sampled: evaluated, unless the last sub-step's
   completion evaluated it (the same values: no output depends on a held input, whose value
   the second pass of an evaluation may change, fascdf/sim/schedule.py). */
static int sample(mc_run_state *r, double t)
{
    if (r->fresh && r->fresh_time == t)
        return 0;
    return evaluate(r, t, r->m->x);
}

/* The first output beyond its bound (NaN fails both comparisons), in step order. */
static int check_bounds(mc_run_state *r)
{
    ml_system *s = r->m->system;
    for (int32_t i = 0; i < s->n_components; i++) {
        const ml_component *c = &s->components[i];
        const double *values = s->current + c->first_slot;
        const double *bounds = s->bounds + c->first_slot;
        for (int32_t j = 0; j < c->n_out; j++) {
            if (!(values[j] >= -bounds[j] && values[j] <= bounds[j])) {
                r->out->component = i;
                r->out->index = j;
                r->out->value = values[j];
                r->out->code = isfinite(values[j]) ? ML_BOUND : ML_NON_FINITE;
                return 1;
            }
        }
    }
    return 0;
}

static int32_t failed(mc_run_state *r, double t)
{
    r->m->failed_component = r->out->component;
    r->m->failure_time = t;
    return r->out->code;
}

ML_EXPORT int32_t mc_run(mc_system *m, int64_t k_begin, int64_t k_end, ml_outcome *out)
{
    out->code = ML_DONE;
    out->component = out->call = out->part = out->index = -1;
    out->status = 0;
    out->value = 0.0;
    out->steps_done = k_begin;
    if (m == NULL || m->abi_version != MC_ABI_VERSION || m->system == NULL
        || m->system->abi_version != ML_ABI_VERSION || k_begin < 0 || k_end < k_begin
        || m->system->record_interval < 1 || !(m->max_substep > 0.0))
        return out->code = ML_BAD_INPUT;
    ml_system *s = m->system;
    mc_run_state run = { m, out, false, 0.0 };
    mc_run_state *r = &run;
    const double h = s->step;
    double t = m->t;
    if (!m->started) {
        if (sample(r, t))
            return failed(r, t);
        m->started = 1;
    }
    for (int64_t k = k_begin; k < k_end; k++) {
        out->steps_done = k;
        if (s->stop_flag != NULL && *s->stop_flag)
            return out->code = ML_STOPPED;
        const double end = s->start_time + (double)(k + 1) * h;
        const double eps = 1e-13 * fmax(1.0, fabs(end));
        while (end - t > eps) {
            const double upcoming = next_event(m);
            const bool none = isnan(upcoming);
            const double stop = none || upcoming >= end - eps ? end : upcoming;
            bool step_event;
            if (advance(r, stop, &step_event))
                return failed(r, t);
            t = m->t;
            const bool time_event = !none && upcoming <= t + eps;
            m->time_events += time_event;
            if (step_event || time_event) {
                if (events(r, m->x))
                    return failed(r, t);
                m->t = t;
            }
        }
        t = end;
        m->t = t;
        if (sample(r, t))
            return failed(r, t);
        if (check_bounds(r))
            return failed(r, t);
        out->steps_done = k + 1;
        if (ml_record(s, k + 1))
            return out->code = ML_BAD_INPUT;
    }
    return ML_DONE;
}

/* The size of mc_system and mc_component, for the ctypes mirror to check its layout against. */
ML_EXPORT int32_t mc_layout(int64_t sizes[2])
{
    sizes[0] = (int64_t)sizeof(mc_system);
    sizes[1] = (int64_t)sizeof(mc_component);
    return MC_ABI_VERSION;
}
