/* The master's compiled inner loop (see README.md).
 *
 * ml_run() runs communication steps [k_begin, k_end) of the schedule the Python master
 * derived: per step and per component in step order, set the held inputs (sources' values
 * at t_k), then the direct inputs (sources already stepped: values at t_k+1), fmiXDoStep,
 * get the outputs, check them (finite, within bounds), publish them to the exchange slots;
 * then record a row every record_interval steps. It does exactly the arithmetic of the
 * Python loop in fascdf/sim/master.py (value * scale, t_k = start + k h), so both give the
 * same bits; it is compiled with -ffp-contract=off so that no multiply-add is fused.
 *
 * Any FMI status above Warning, a non-finite or out-of-bound output, terminateSimulation,
 * or the stop flag ends the call at once with an ml_outcome that says where; the Python
 * side turns it into the same exception and message as its own loop.
 */
#define _POSIX_C_SOURCE 200809L

#include "master_loop.h"
#include "transfers.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdbool.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define ML_EXPORT __attribute__((visibility("default")))

/* Sleep only while more than this is left before a slot; the OS wakes a sleeper up to
   about 0.1 ms late, so the last stretch is spun (as the Pacer in master.py does). */
#ifndef ML_SPIN_NS
#define ML_SPIN_NS 1000000LL
#endif

ML_EXPORT int64_t ml_now_ns(void);

/* A cheap time stamp for the optional profile: the x86 time stamp counter (constant rate on
   current CPUs), else the monotonic clock in nanoseconds. */
ML_EXPORT int64_t ml_ticks(void)
{
#if defined(__x86_64__) || defined(__i386__)
    return (int64_t)__builtin_ia32_rdtsc();
#else
    return ml_now_ns();
#endif
}

ML_EXPORT int64_t ml_now_ns(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (int64_t)now.tv_sec * 1000000000LL + (int64_t)now.tv_nsec;
}

/* Hold step k until its slot origin + k * period; a step that starts after its slot is
   late (its lateness is kept), one late by more than a period is an overrun. The slots
   never move: a late run catches up. */
static void wait_for_slot(ml_system *s, int64_t k)
{
    if (s->origin_ns == 0)
        s->origin_ns = ml_now_ns();
    const int64_t target = s->origin_ns + (int64_t)llround((double)k * s->period * 1e9);
    int64_t now = ml_now_ns();
    double lateness = 0.0;
    if (now < target) {
        if (target - now > ML_SPIN_NS) {
            const int64_t wake = target - ML_SPIN_NS;
            struct timespec until = { (time_t)(wake / 1000000000LL), (long)(wake % 1000000000LL) };
            /* EINTR (a signal) only ends the sleep early: the spin below still holds the slot */
            (void)clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &until, NULL);
        }
        while (ml_now_ns() < target) {
        }
    } else if (k > 0) {
        lateness = (double)(now - target) * 1e-9;
        s->late_steps += 1;
        s->total_lateness += lateness;
        if (lateness > s->max_lateness)
            s->max_lateness = lateness;
        if (lateness > s->period)
            s->overruns += 1;
    }
    if (k < s->lateness_size)
        s->lateness[k] = lateness;
}

fmi3Status ml_transfer_set(const ml_component *c, const ml_transfer *t)
{
    if (t->n_positions > 0) {
        if (t->fmi_type == ML_FLOAT32) {
            float *raw = (float *)t->raw;
            for (int32_t i = 0; i < t->n_positions; i++)
                raw[t->raw_index[i]] = (float)c->in_values[t->value_index[i]];
        } else {
            double *raw = (double *)t->raw;
            for (int32_t i = 0; i < t->n_positions; i++)
                raw[t->raw_index[i]] = c->in_values[t->value_index[i]];
        }
    }
    if (c->fmi_version == 2)
        return (fmi3Status)((fmi2SetRealTYPE *)t->function)(
            (fmi2Component)c->instance, t->vrs, t->nvr, (const fmi2Real *)t->raw);
    if (t->fmi_type == ML_FLOAT32)
        return ((fmi3SetFloat32TYPE *)t->function)(
            (fmi3Instance)c->instance, t->vrs, t->nvr, (const fmi3Float32 *)t->raw, t->n_raw);
    return ((fmi3SetFloat64TYPE *)t->function)(
        (fmi3Instance)c->instance, t->vrs, t->nvr, (const fmi3Float64 *)t->raw, t->n_raw);
}

fmi3Status ml_transfer_get(const ml_component *c, const ml_transfer *t)
{
    fmi3Status status;
    if (c->fmi_version == 2)
        status = (fmi3Status)((fmi2GetRealTYPE *)t->function)(
            (fmi2Component)c->instance, t->vrs, t->nvr, (fmi2Real *)t->raw);
    else if (t->fmi_type == ML_FLOAT32)
        status = ((fmi3GetFloat32TYPE *)t->function)(
            (fmi3Instance)c->instance, t->vrs, t->nvr, (fmi3Float32 *)t->raw, t->n_raw);
    else
        status = ((fmi3GetFloat64TYPE *)t->function)(
            (fmi3Instance)c->instance, t->vrs, t->nvr, (fmi3Float64 *)t->raw, t->n_raw);
    if (status > fmi3Warning || t->n_positions == 0)
        return status;
    if (t->fmi_type == ML_FLOAT32) {
        const float *raw = (const float *)t->raw;
        for (int32_t i = 0; i < t->n_positions; i++)
            c->out_values[t->value_index[i]] = (double)raw[t->raw_index[i]];
    } else {
        const double *raw = (const double *)t->raw;
        for (int32_t i = 0; i < t->n_positions; i++)
            c->out_values[t->value_index[i]] = raw[t->raw_index[i]];
    }
    return status;
}

static int32_t fail_status(ml_outcome *out, int32_t component, int32_t call, int32_t part, int status)
{
    out->component = component;
    out->call = call;
    out->part = part;
    out->status = status;
    return out->code = ML_STATUS;
}

static int32_t fail_value(ml_outcome *out, int32_t code, int32_t component, int32_t index, double value)
{
    out->component = component;
    out->index = index;
    out->value = value;
    return out->code = code;
}

/* One component's part of step k: inputs, doStep, outputs, checks, publication. */
static int32_t step_component(ml_system *s, int32_t i, double t, ml_outcome *out)
{
    ml_component *c = &s->components[i];
    double *current = s->current;
    int64_t mark = s->profile ? ml_ticks() : 0;
    for (int32_t j = 0; j < c->n_direct; j++)
        c->in_values[c->direct_position[j]] = current[c->direct_slot[j]] * c->direct_scale[j];
    if (c->n_in > 0) {
        for (int32_t p = 0; p < c->n_sets; p++) {
            const fmi3Status status = ml_transfer_set(c, &c->sets[p]);
            if (status > fmi3Warning)
                return fail_status(out, i, ML_CALL_SET, p, (int)status);
        }
    }
    if (s->profile) {
        const int64_t now = ml_ticks();
        s->profile[3 * i + ML_CALL_SET] += now - mark;
        mark = now;
    }
    fmi3Status status;
    if (c->fmi_version == 2) {
        status = (fmi3Status)((fmi2DoStepTYPE *)c->do_step)((fmi2Component)c->instance, t, s->step, fmi2True);
    } else {
        status = ((fmi3DoStepTYPE *)c->do_step)((fmi3Instance)c->instance, t, s->step, fmi3True,
                                                (fmi3Boolean *)c->event_handling_needed,
                                                (fmi3Boolean *)c->terminate_simulation,
                                                (fmi3Boolean *)c->early_return, c->last_successful_time);
    }
    if (status > fmi3Warning)
        return fail_status(out, i, ML_CALL_DO_STEP, 0, (int)status);
    if (c->fmi_version == 3 && (*c->terminate_simulation || *c->early_return)) {
        out->component = i;
        return out->code = ML_TERMINATED;
    }
    if (s->profile) {
        const int64_t now = ml_ticks();
        s->profile[3 * i + ML_CALL_DO_STEP] += now - mark;
        mark = now;
    }
    if (c->n_out > 0) {
        for (int32_t p = 0; p < c->n_gets; p++) {
            status = ml_transfer_get(c, &c->gets[p]);
            if (status > fmi3Warning)
                return fail_status(out, i, ML_CALL_GET, p, (int)status);
        }
    }
    if (s->profile)
        s->profile[3 * i + ML_CALL_GET] += ml_ticks() - mark;
    /* one pass in output order: the first output that is non-finite or beyond its bound
       (NaN fails both comparisons) is the one reported, as in the Python loop */
    const double *values = c->out_values;
    const double *bounds = s->bounds + c->first_slot;
    for (int32_t j = 0; j < c->n_out; j++) {
        if (!(values[j] >= -bounds[j] && values[j] <= bounds[j]))
            return fail_value(out, isfinite(values[j]) ? ML_BOUND : ML_NON_FINITE, i, j, values[j]);
    }
    double *published = current + c->first_slot;
    for (int32_t j = 0; j < c->n_out; j++)
        published[j] = values[j];
    return ML_DONE;
}

/* SIGINT and SIGTERM while ml_run runs: Python's own handler would only run after the call
   returns (a whole chunk later), so for the duration of the call a C handler sets the stop
   flag at once and passes the signal on to the handler it replaced (Python's, which records
   which signal it was). Signals ignored when the call starts (a background job's SIGINT)
   stay ignored. Only one call at a time holds the handlers (a second, concurrent loop in
   another thread stops at its chunk's end, as before). */
static const int ML_STOP_SIGNALS[2] = { SIGINT, SIGTERM };
static struct sigaction ml_replaced[2];
static bool ml_replaced_set[2];
static volatile int32_t *volatile ml_signal_flag;
static volatile int ml_handlers_held;

static void ml_on_stop_signal(int signum)
{
    volatile int32_t *flag = ml_signal_flag;
    if (flag != NULL)
        *flag = 1;
    for (int i = 0; i < 2; i++) {
        if (ML_STOP_SIGNALS[i] != signum || !ml_replaced_set[i])
            continue;
        if (ml_replaced[i].sa_flags & SA_SIGINFO) {
            if (ml_replaced[i].sa_sigaction != NULL)
                ml_replaced[i].sa_sigaction(signum, NULL, NULL);
        } else if (ml_replaced[i].sa_handler != SIG_DFL && ml_replaced[i].sa_handler != SIG_IGN) {
            ml_replaced[i].sa_handler(signum);
        }
    }
}

static bool ml_catch_stop_signals(volatile int32_t *flag)
{
    if (flag == NULL || !__sync_bool_compare_and_swap(&ml_handlers_held, 0, 1))
        return false;
    ml_signal_flag = flag;
    for (int i = 0; i < 2; i++) {
        struct sigaction current, mine;
        ml_replaced_set[i] = false;
        if (sigaction(ML_STOP_SIGNALS[i], NULL, &current) != 0 || current.sa_handler == SIG_IGN)
            continue;
        ml_replaced[i] = current;
        ml_replaced_set[i] = true;
        memset(&mine, 0, sizeof mine);
        mine.sa_handler = ml_on_stop_signal;
        sigemptyset(&mine.sa_mask);
        if (sigaction(ML_STOP_SIGNALS[i], &mine, NULL) != 0)
            ml_replaced_set[i] = false;
    }
    return true;
}

static void ml_release_stop_signals(void)
{
    for (int i = 0; i < 2; i++) {
        if (ml_replaced_set[i])
            (void)sigaction(ML_STOP_SIGNALS[i], &ml_replaced[i], NULL);
        ml_replaced_set[i] = false;
    }
    ml_signal_flag = NULL;
    __sync_lock_release(&ml_handlers_held);
}

static int32_t ml_run_steps(ml_system *s, int64_t k_begin, int64_t k_end, ml_outcome *out);

int ml_record(ml_system *s, int64_t done)
{
    if (done % s->record_interval != 0)
        return 0;
    if (s->rows >= s->max_rows)
        return 1;
    s->times[s->rows] = s->start_time + (double)done * s->step;
    double *row = s->samples + s->rows * s->n_record;
    for (int32_t j = 0; j < s->n_record; j++)
        row[j] = s->current[s->record_slots[j]];
    s->rows += 1;
    return 0;
}

ML_EXPORT int32_t ml_run(ml_system *s, int64_t k_begin, int64_t k_end, ml_outcome *out)
{
    const bool caught = s != NULL && ml_catch_stop_signals(s->stop_flag);
    const int32_t code = ml_run_steps(s, k_begin, k_end, out);
    if (caught)
        ml_release_stop_signals();
    return code;
}

static int32_t ml_run_steps(ml_system *s, int64_t k_begin, int64_t k_end, ml_outcome *out)
{
    out->code = ML_DONE;
    out->component = out->call = out->part = out->index = -1;
    out->status = 0;
    out->value = 0.0;
    out->steps_done = k_begin;
    if (s == NULL || s->abi_version != ML_ABI_VERSION || k_begin < 0 || k_end < k_begin
        || s->record_interval < 1)
        return out->code = ML_BAD_INPUT;
    const double h = s->step;
    for (int64_t k = k_begin; k < k_end; k++) {
        out->steps_done = k;
        if (s->stop_flag != NULL && *s->stop_flag)
            return out->code = ML_STOPPED;
        if (s->period > 0.0)
            wait_for_slot(s, k);
        const int64_t step_start = s->profile ? ml_ticks() : 0;
        const double t = s->start_time + (double)k * h;
        /* every held input first: they read the slots before any component of this step
           has published its new outputs */
        for (int32_t i = 0; i < s->n_components; i++) {
            ml_component *c = &s->components[i];
            for (int32_t j = 0; j < c->n_held; j++)
                c->in_values[c->held_position[j]] = s->current[c->held_slot[j]] * c->held_scale[j];
        }
        for (int32_t i = 0; i < s->n_components; i++) {
            const int32_t code = step_component(s, i, t, out);
            if (code != ML_DONE)
                return code;
        }
        out->steps_done = k + 1;
        if (ml_record(s, k + 1))
            return out->code = ML_BAD_INPUT;
        if (s->profile)
            s->profile[3 * s->n_components] += ml_ticks() - step_start;
    }
    return ML_DONE;
}

/* The sizes of the structures, for the ctypes mirror to check its layout against. */
ML_EXPORT int32_t ml_layout(int64_t sizes[4])
{
    sizes[0] = (int64_t)sizeof(ml_transfer);
    sizes[1] = (int64_t)sizeof(ml_component);
    sizes[2] = (int64_t)sizeof(ml_system);
    sizes[3] = (int64_t)sizeof(ml_outcome);
    return ML_ABI_VERSION;
}
