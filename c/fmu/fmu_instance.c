/*
 * fmu_instance.c - the FMI layer shared by FMI 2 and FMI 3 (see fmu_layer.h).
 *
 * Status handling: every call that returns Error logs a message through the importer's
 * logger (whatever the debug-logging settings: an error must be explained) and puts the
 * instance in the Error state, from which only getting values, reset and free are
 * accepted. A step the block cannot compute (non-finite input or state) is a Discard: the
 * block logs why, the instance enters StepFailed (FMI 2) / StepDiscarded (FMI 3), and only
 * getting values, the status queries, terminate, reset and free are accepted. Invalid
 * parameters make ExitInitializationMode return Error, never Fatal: the importer can free
 * the instance (or reset it) and carry on.
 *
 * Messages are passed to the importer's logger fully formatted (FMI 2: as the argument of
 * a "%s" format), so a '%' in an instance name or a string value is never interpreted.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_layer.h"
#include "fmu_text.h"

#define LOG_ALL (FMU_LOG_CATEGORIES - 1) /* CONTRACT_LOG_CATEGORIES: the statuses', then logAll */

double *fmu_reals(fmu_instance *c, int variable)
{
    return &c->real[c->offset[variable]];
}

const char *fmu_string(const fmu_instance *c, int variable)
{
    return c->string[c->offset[variable]];
}

int fmu_integer(const fmu_instance *c, int variable)
{
    return c->integer[c->offset[variable]];
}

int fmu_inputs_finite(fmu_instance *c, double t)
{
    char value[32], time[32];
    int v;
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        const fmu_variable *variable = &FMU_MODEL.variables[v];
        double x;
        if (variable->causality != FMU_INPUT || variable->type != FMU_REAL) {
            continue;
        }
        x = c->real[c->offset[v]]; /* the inputs are scalars */
        if (!isfinite(x)) {
            fmu_format_double(x, value, sizeof value);
            fmu_format_double(t, time, sizeof time);
            fmu_log(c, FMU_ERROR, "input %s is non-finite (%s) at t = %s", variable->name, value, time);
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------------------------ */
/* Logging                                                                              */
/* ------------------------------------------------------------------------------------ */

static int category_index(fmu_status status)
{
    switch (status) {
    case FMU_WARNING: return 0;
    case FMU_DISCARD: return 1;
    case FMU_ERROR: return 2;
    case FMU_FATAL: return 3;
    default: return LOG_ALL;
    }
}

static void log_va(fmu_instance *c, fmu_status status, const char *format, va_list args)
{
    int index = category_index(status);
    int length;
    if (c->emit == NULL) {
        return;
    }
    if (status < FMU_ERROR && !(c->category_on[index] || c->category_on[LOG_ALL])) {
        return;
    }
    length = snprintf(c->message, sizeof c->message, "%s: ", FMU_MODEL.identifier);
    if (length < 0 || (size_t)length >= sizeof c->message) {
        length = 0;
    }
    vsnprintf(c->message + length, sizeof c->message - (size_t)length, format, args);
    c->emit(c, status, CONTRACT_LOG_CATEGORIES[index], c->message);
}

void fmu_log(fmu_instance *c, fmu_status status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    log_va(c, status, format, args);
    va_end(args);
}

fmu_status fmu_fail(fmu_instance *c, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    log_va(c, FMU_ERROR, format, args);
    va_end(args);
    c->state = FMU_ERROR_STATE;
    return FMU_ERROR;
}

const char *fmu_state_name(const fmu_instance *c)
{
    return contract_state_name(c->fmi_version, (unsigned)c->state);
}

int fmu_allowed(fmu_instance *c, const char *function, unsigned mask)
{
    if ((unsigned)c->state & mask) {
        return 1;
    }
    (void)fmu_fail(c, "%s: illegal call in state %s", function, fmu_state_name(c));
    return 0;
}

int fmu_check_request(fmu_instance *c, const char *function, size_t nvr, const void *vr, const void *values,
                      int setting)
{
    char message[256];
    if (!fmu_allowed(c, function, setting ? FMU_MASK_SET : FMU_MASK_GET)) {
        return 0;
    }
    if (!contract_check_arrays(function, nvr, vr, values, c->fmi_version == 2 ? "nvr" : "nValueReferences",
                               message, sizeof message)) {
        (void)fmu_fail(c, "%s", message);
        return 0;
    }
    if (!setting) {
        fmu_me_refresh(c);
    }
    return 1;
}

const char *fmu_type_name(const fmu_instance *c, fmu_type type)
{
    switch (type) {
    case FMU_REAL: return c->fmi_version == 2 ? "Real" : "Float64";
    case FMU_INTEGER: return c->fmi_version == 2 ? "Integer" : "Int32";
    case FMU_STRING: return "String";
    case FMU_BOOLEAN: return "Boolean";
    }
    return "unknown";
}

/* ------------------------------------------------------------------------------------ */
/* Instances and values                                                                 */
/* ------------------------------------------------------------------------------------ */

static char *duplicate(fmu_instance *c, const char *text)
{
    size_t length = strlen(text);
    char *copy = (char *)c->allocate(length + 1, 1);
    if (copy != NULL) {
        memcpy(copy, text, length + 1);
    }
    return copy;
}

static void release(fmu_instance *c, void *pointer)
{
    if (pointer != NULL) {
        c->release(pointer);
    }
}

fmu_instance *fmu_instantiate(int fmi_version, const char *name, void *(*allocate)(size_t, size_t),
                              void (*release_memory)(void *),
                              void (*emit)(const fmu_instance *, fmu_status, const char *, const char *),
                              void *host_environment, void (*host_logger)(void), int logging_on)
{
    fmu_instance *c = (fmu_instance *)allocate(1, sizeof(fmu_instance));
    int v, k, scalars = 0;
    if (c == NULL) {
        return NULL;
    }
    memset(c, 0, sizeof *c);
    c->fmi_version = fmi_version;
    c->allocate = allocate;
    c->release = release_memory;
    c->emit = emit;
    c->host_environment = host_environment;
    c->host_logger = host_logger;
    for (k = 0; k < FMU_LOG_CATEGORIES; ++k) {
        c->category_on[k] = logging_on != 0;
    }
    c->state = FMU_INSTANTIATED;
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        scalars += fmu_element_count(&FMU_MODEL.variables[v]);
    }
    c->n_scalars = scalars;
    c->name = duplicate(c, name);
    c->real = (double *)allocate((size_t)scalars, sizeof(double));
    c->integer = (int *)allocate((size_t)scalars, sizeof(int));
    c->string = (char **)allocate((size_t)scalars, sizeof(char *));
    c->offset = (int *)allocate((size_t)FMU_MODEL.n_variables, sizeof(int));
    c->owner = (int *)allocate((size_t)scalars, sizeof(int));
    c->model = FMU_MODEL.state_size > 0 ? allocate(1, FMU_MODEL.state_size) : NULL;
    if (c->name == NULL || c->real == NULL || c->integer == NULL || c->string == NULL || c->offset == NULL
        || c->owner == NULL || (FMU_MODEL.state_size > 0 && c->model == NULL)) {
        fmu_free(c);
        return NULL;
    }
    for (v = 0, scalars = 0; v < FMU_MODEL.n_variables; ++v) {
        int count = fmu_element_count(&FMU_MODEL.variables[v]);
        c->offset[v] = scalars;
        for (k = 0; k < count; ++k) {
            c->owner[scalars + k] = v;
        }
        scalars += count;
    }
    if (fmu_reset_values(c) != 0) {
        fmu_free(c);
        return NULL;
    }
    return c;
}

void fmu_free(fmu_instance *c)
{
    int k;
    if (c == NULL) {
        return;
    }
    if (c->string != NULL) {
        for (k = 0; k < c->n_scalars; ++k) {
            release(c, c->string[k]);
        }
    }
    release(c, c->name);
    release(c, c->real);
    release(c, c->integer);
    release(c, c->string);
    release(c, c->offset);
    release(c, c->owner);
    release(c, c->model);
    c->release(c);
}

int fmu_reset_values(fmu_instance *c)
{
    int v, k, status = 0;
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        const fmu_variable *variable = &FMU_MODEL.variables[v];
        int count = fmu_element_count(variable);
        for (k = 0; k < count; ++k) {
            int scalar = c->offset[v] + k;
            c->real[scalar] = variable->real_start != NULL ? variable->real_start[k] : 0.0;
            c->integer[scalar] = variable->integer_start;
            release(c, c->string[scalar]);
            c->string[scalar] = NULL;
            if (variable->type == FMU_STRING) {
                c->string[scalar] = duplicate(c, variable->string_start != NULL ? variable->string_start : "");
                if (c->string[scalar] == NULL) {
                    status = -1;
                }
            }
        }
    }
    if (c->model != NULL) {
        memset(c->model, 0, FMU_MODEL.state_size);
    }
    c->start_time = 0.0;
    c->stop_defined = 0;
    c->stop_time = 0.0;
    c->time = 0.0;
    c->last_successful_time = 0.0;
    return status;
}

void fmu_element_name(const fmu_instance *c, int scalar, char *buffer, size_t size)
{
    int variable = c->owner[scalar], k = scalar - c->offset[variable];
    const fmu_variable *v = &FMU_MODEL.variables[variable];
    if (v->rows == 0) {
        snprintf(buffer, size, "%s", v->name);
    } else if (v->cols == 0 && v->is_derivative) { /* der(mu[1]) */
        snprintf(buffer, size, "%.*s[%d])", (int)strlen(v->name) - 1, v->name, k + 1);
    } else if (v->cols == 0) {
        snprintf(buffer, size, "%s[%d]", v->name, k + 1);
    } else {
        snprintf(buffer, size, "%s[%d,%d]", v->name, k / v->cols + 1, k % v->cols + 1);
    }
}

/* The variable's name for a message (the element's, for an FMI 2 array element). Formatted
   only when a check fails: on the hot path (every value of every get and set) it would cost
   more than the check itself. */
static const char *checked_name(const fmu_instance *c, const fmu_variable *v, int scalar, char *name,
                                size_t size)
{
    if (scalar >= 0) {
        fmu_element_name(c, scalar, name, size);
    } else {
        snprintf(name, size, "%s", v->name);
    }
    return name;
}

int fmu_check_variable(fmu_instance *c, const char *function, unsigned vr, int variable, int scalar,
                       fmu_type type, int setting)
{
    const fmu_variable *v = &FMU_MODEL.variables[variable];
    char name[64];
    if (v->type != type) {
        (void)fmu_fail(c, "%s: variable %s (valueReference %u) is of type %s, not %s", function,
                       checked_name(c, v, scalar, name, sizeof name), vr, fmu_type_name(c, v->type),
                       fmu_type_name(c, type));
        return 0;
    }
    if (!setting) {
        return 1;
    }
    if (v->causality == FMU_OUTPUT || v->causality == FMU_CALCULATED_PARAMETER || v->causality == FMU_LOCAL) {
        (void)fmu_fail(c, "%s: variable %s (valueReference %u) is %s and cannot be set", function,
                       checked_name(c, v, scalar, name, sizeof name), vr,
                       v->causality == FMU_OUTPUT ? "an output"
                       : v->causality == FMU_LOCAL ? "a local (Model Exchange sets states with SetContinuousStates)"
                                                   : "a calculated parameter");
        return 0;
    }
    if (v->causality == FMU_PARAMETER && v->variability == FMU_FIXED
        && !(c->state & (FMU_INSTANTIATED | FMU_INITIALIZATION_MODE))) {
        (void)fmu_fail(c, "%s: parameter %s (valueReference %u) has variability \"fixed\" and cannot be "
                       "changed after initialization", function, checked_name(c, v, scalar, name, sizeof name), vr);
        return 0;
    }
    return 1;
}

fmu_status fmu_store_string(fmu_instance *c, const char *function, int scalar, const char *value)
{
    char *copy;
    if (value == NULL) {
        return fmu_fail(c, "%s: NULL string for %s", function, FMU_MODEL.variables[c->owner[scalar]].name);
    }
    copy = duplicate(c, value);
    if (copy == NULL) {
        return fmu_fail(c, "%s: out of memory", function);
    }
    release(c, c->string[scalar]);
    c->string[scalar] = copy;
    return FMU_OK;
}

void fmu_values_changed(fmu_instance *c)
{
    if (c->state == FMU_INITIALIZATION_MODE) {
        model_initialization_outputs(c);
    }
    c->stale = 1; /* Model Exchange: outputs and derivatives follow the inputs */
}

/* ------------------------------------------------------------------------------------ */
/* Lifecycle                                                                            */
/* ------------------------------------------------------------------------------------ */

fmu_status fmu_set_debug_logging(fmu_instance *c, const char *function, int logging_on, size_t n,
                                 const char *const categories[])
{
    char message[256];
    size_t k;
    int index;
    if (c == NULL || !fmu_allowed(c, function, FMU_ANY_STATE)) {
        return FMU_ERROR;
    }
    if (!contract_check_log_categories(function, n, categories, message, sizeof message)) {
        return fmu_fail(c, "%s", message); /* all checked first: no partial change */
    }
    if (n == 0) {
        for (index = 0; index < FMU_LOG_CATEGORIES; ++index) {
            c->category_on[index] = logging_on != 0;
        }
    }
    for (k = 0; k < n; ++k) {
        c->category_on[contract_log_category(categories[k])] = logging_on != 0;
    }
    return FMU_OK;
}

fmu_status fmu_enter_initialization(fmu_instance *c, const char *function, double start_time, int stop_defined,
                                    double stop_time)
{
    char message[256];
    if (!fmu_allowed(c, function, FMU_MASK_ENTER_INITIALIZATION)) {
        return FMU_ERROR;
    }
    if (!contract_check_experiment(function, start_time, stop_defined, stop_time, message, sizeof message)) {
        return fmu_fail(c, "%s", message);
    }
    c->start_time = start_time;
    c->stop_defined = stop_defined;
    c->stop_time = stop_time;
    c->time = start_time;
    c->state = FMU_INITIALIZATION_MODE;
    model_initialization_outputs(c);
    return FMU_OK;
}

fmu_status fmu_exit_initialization(fmu_instance *c, const char *function)
{
    char problems[2048];
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK_EXIT_INITIALIZATION)) {
        return FMU_ERROR;
    }
    if (model_configure(c, problems, sizeof problems) > 0) {
        return fmu_fail(c, "invalid parameters: %s", problems);
    }
    c->time = c->start_time;
    c->last_successful_time = c->start_time;
    c->state = c->model_exchange ? FMU_EVENT_MODE : FMU_STEP_MODE;
    c->stale = 1;
    return FMU_OK;
}

fmu_status fmu_do_step(fmu_instance *c, const char *function, double t, double h)
{
    char message[512];
    fmu_status status;
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK_DO_STEP)) {
        return FMU_ERROR;
    }
    if (!contract_check_step(function, c->time, t, h, c->stop_defined, c->stop_time, message, sizeof message)) {
        return fmu_fail(c, "%s", message);
    }
    /* Within the tolerance of the check, the step starts at the importer's communication
       point (as in the pythonfmu blocks). */
    status = model_do_step(c, t, h);
    switch (status) {
    case FMU_OK:
    case FMU_WARNING:
        c->time = t + h;
        c->last_successful_time = c->time;
        return status;
    case FMU_DISCARD:
        c->state = FMU_STEP_FAILED;
        return FMU_DISCARD;
    default:
        c->state = FMU_ERROR_STATE;
        return FMU_ERROR;
    }
}

fmu_status fmu_terminate(fmu_instance *c, const char *function)
{
    if (c == NULL || !fmu_allowed(c, function, FMU_MASK_TERMINATE)) {
        return FMU_ERROR;
    }
    c->state = FMU_TERMINATED;
    return FMU_OK;
}

fmu_status fmu_reset(fmu_instance *c, const char *function)
{
    if (c == NULL || !fmu_allowed(c, function, FMU_ANY_STATE)) {
        return FMU_ERROR;
    }
    if (fmu_reset_values(c) != 0) {
        return fmu_fail(c, "%s: out of memory", function);
    }
    c->state = FMU_INSTANTIATED;
    return FMU_OK;
}

fmu_status fmu_not_supported(fmu_instance *c, const char *function, const char *why)
{
    return c == NULL ? FMU_ERROR : fmu_fail(c, "%s is not supported (%s)", function, why);
}
