/*
 * fmu_model_exchange.c - the Model Exchange part of the FMI layer, shared by FMI 2 and 3
 * (fmi2_me.c, fmi3_me.c map their calls onto it; see fmu_layer.h).
 *
 * The continuous states and their derivatives are variables of the block's table (a
 * derivative names its state), so their values live in the instance's value array like
 * every other: setting the states writes them there, getting the derivatives (or any
 * output) first asks the block to evaluate its right-hand side when states, time or inputs
 * changed (model_me_evaluate). The blocks have no state events and no discrete states; a
 * block may have time events (model_me_event), at which its non-smooth inputs switch branch.
 */
#include <math.h>
#include <stdio.h>

#include "fmu_layer.h"
#include "fmu_text.h"

int fmu_me_state_count(void)
{
    int v, n = 0;
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        if (FMU_MODEL.variables[v].is_derivative) {
            n += fmu_element_count(&FMU_MODEL.variables[v]);
        }
    }
    return n;
}

/* The scalar index of each state (or of its derivative), in state order (the order of the
   derivatives in the table): one pass over the table for a whole vector. */
typedef struct {
    int variable, element;
} state_cursor;

static int next_state_scalar(const fmu_instance *c, state_cursor *at, int derivative)
{
    while (at->variable < FMU_MODEL.n_variables) {
        const fmu_variable *x = &FMU_MODEL.variables[at->variable];
        if (x->is_derivative && at->element < fmu_element_count(x)) {
            return c->offset[derivative ? at->variable : x->state] + at->element++;
        }
        at->variable += 1;
        at->element = 0;
    }
    return -1; /* not reached: the caller checked the count */
}

int fmu_me_is_state(int v)
{
    int k;
    for (k = 0; k < FMU_MODEL.n_variables; ++k) {
        if (FMU_MODEL.variables[k].is_derivative && FMU_MODEL.variables[k].state == v) {
            return 1;
        }
    }
    return 0;
}

void fmu_me_refresh(fmu_instance *c)
{
    if (c->model_exchange && c->stale && (c->state & (FMU_EVENT_MODE | FMU_CONTINUOUS_TIME_MODE))) {
        model_me_evaluate(c);
        c->stale = 0;
    }
}

fmu_status fmu_me_enter_event_mode(fmu_instance *c, const char *function)
{
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK(ENTER_EVENT_MODE))) {
        return FMU_ERROR;
    }
    c->state = FMU_EVENT_MODE;
    return FMU_OK;
}

fmu_status fmu_me_update_discrete_states(fmu_instance *c, const char *function, int *next_defined,
                                         double *next_time)
{
    double next = 0.0;
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK(UPDATE_DISCRETE_STATES))) {
        return FMU_ERROR;
    }
    *next_defined = model_me_event(c, &next);
    *next_time = *next_defined ? next : 0.0;
    c->stale = 1;
    return FMU_OK;
}

fmu_status fmu_me_enter_continuous_time_mode(fmu_instance *c, const char *function)
{
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK(ENTER_CONTINUOUS_TIME_MODE))) {
        return FMU_ERROR;
    }
    c->state = FMU_CONTINUOUS_TIME_MODE;
    return FMU_OK;
}

fmu_status fmu_me_completed_integrator_step(fmu_instance *c, const char *function)
{
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK(COMPLETED_INTEGRATOR_STEP))) {
        return FMU_ERROR;
    }
    return FMU_OK; /* no state events, no dynamic state selection: nothing to report */
}

fmu_status fmu_me_set_time(fmu_instance *c, const char *function, double time)
{
    char text[32];
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK(SET_TIME))) {
        return FMU_ERROR;
    }
    if (!isfinite(time)) {
        fmu_format_double(time, text, sizeof text);
        return fmu_fail(c, "%s: time must be finite, got %s", function, text);
    }
    c->time = time;
    c->stale = 1;
    return FMU_OK;
}

/* A states-sized array: allowed now, not NULL, exactly the number of states. */
static int check_vector(fmu_instance *c, const char *function, unsigned mask, const void *x, size_t n,
                        const char *what)
{
    int expected = fmu_me_state_count();
    if (c == NULL || !fmu_allowed(c, function, mask)) {
        return 0;
    }
    if (n > 0 && x == NULL) {
        (void)fmu_fail(c, "%s: argument %s is NULL", function, what);
        return 0;
    }
    if (n != (size_t)expected) {
        (void)fmu_fail(c, "%s: the FMU has %d continuous states, got %lu", function, expected, (unsigned long)n);
        return 0;
    }
    return 1;
}

fmu_status fmu_me_set_states(fmu_instance *c, const char *function, const double x[], size_t n)
{
    state_cursor at = { 0, 0 };
    size_t i;
    if (!check_vector(c, function, FMU_MASK(SET_CONTINUOUS_STATES), x, n, "states")) {
        return FMU_ERROR;
    }
    for (i = 0; i < n; ++i) {
        c->real[next_state_scalar(c, &at, 0)] = x[i];
    }
    c->stale = 1;
    return FMU_OK;
}

fmu_status fmu_me_get_states(fmu_instance *c, const char *function, double x[], size_t n)
{
    state_cursor at = { 0, 0 };
    size_t i;
    if (!check_vector(c, function, FMU_MASK(GET_CONTINUOUS_STATES), x, n, "states")) {
        return FMU_ERROR;
    }
    for (i = 0; i < n; ++i) {
        x[i] = c->real[next_state_scalar(c, &at, 0)];
    }
    return FMU_OK;
}

fmu_status fmu_me_get_derivatives(fmu_instance *c, const char *function, double dx[], size_t n)
{
    state_cursor at = { 0, 0 };
    size_t i;
    if (!check_vector(c, function, FMU_MASK(GET_CONTINUOUS_STATES), dx, n, "derivatives")) {
        return FMU_ERROR;
    }
    fmu_me_refresh(c);
    for (i = 0; i < n; ++i) {
        dx[i] = c->real[next_state_scalar(c, &at, 1)];
    }
    return FMU_OK;
}

fmu_status fmu_me_get_nominals(fmu_instance *c, const char *function, double x[], size_t n)
{
    size_t i;
    if (!check_vector(c, function, FMU_MASK(GET_NOMINALS), x, n, "nominals")) {
        return FMU_ERROR;
    }
    for (i = 0; i < n; ++i) {
        x[i] = 1.0; /* angles, rates and disturbance states of order one */
    }
    return FMU_OK;
}

fmu_status fmu_me_get_event_indicators(fmu_instance *c, const char *function, const double indicators[], size_t n)
{
    (void)indicators;
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK(GET_CONTINUOUS_STATES))) {
        return FMU_ERROR;
    }
    if (n != 0) {
        return fmu_fail(c, "%s: the FMU has no event indicators, got %lu", function, (unsigned long)n);
    }
    return FMU_OK;
}

fmu_status fmu_me_directional_derivative(fmu_instance *c, const char *function, const int unknown[], size_t n_unknown,
                                         const int known[], size_t n_known, const double dv_known[],
                                         double dv_unknown[], const char *why)
{
    char name[64];
    size_t i, j;
    if (c == NULL) {
        return FMU_ERROR;
    }
    if (!c->model_exchange) {
        return fmu_not_supported(c, function, why);
    }
    if (!fmu_allowed(c, function, FMU_MASK(DIRECTIONAL_DERIVATIVE))) {
        return FMU_ERROR;
    }
    if ((n_unknown > 0 && (unknown == NULL || dv_unknown == NULL)) || (n_known > 0 && (known == NULL || dv_known == NULL))) {
        return fmu_fail(c, "%s: a NULL array argument with a nonzero count", function);
    }
    for (i = 0; i < n_unknown; ++i) {
        const fmu_variable *x = &FMU_MODEL.variables[c->owner[unknown[i]]];
        if (x->causality != FMU_OUTPUT && !x->is_derivative) {
            fmu_element_name(c, unknown[i], name, sizeof name);
            return fmu_fail(c, "%s: unknown %s is neither an output nor a state derivative", function, name);
        }
    }
    for (j = 0; j < n_known; ++j) {
        const fmu_variable *x = &FMU_MODEL.variables[c->owner[known[j]]];
        if (x->causality != FMU_INPUT && !fmu_me_is_state(c->owner[known[j]])) {
            fmu_element_name(c, known[j], name, sizeof name);
            return fmu_fail(c, "%s: known %s is neither an input nor a continuous state", function, name);
        }
    }
    fmu_me_refresh(c);
    for (i = 0; i < n_unknown; ++i) {
        double sum = 0.0;
        for (j = 0; j < n_known; ++j) {
            sum += model_me_partial(c, unknown[i], known[j]) * dv_known[j];
        }
        dv_unknown[i] = sum;
    }
    return FMU_OK;
}
