/*
 * fmi2_manipulator.c - FMI 2.0 Co-Simulation interface of ManipulatorC.
 *
 * A shared library: the fmi2 functions are exported under their plain names, so
 * FMI2_FUNCTION_PREFIX is deliberately left undefined (fmi2Functions.h then declares
 * `fmi2DoStep` etc. with default visibility; everything else is built hidden).
 *
 * State machine (FMI 2.0.4, section 4.2.4): every function checks that it is allowed in
 * the instance's current state. Any call that returns fmi2Error logs a message through
 * the logger callback and puts the instance in the Error state, from which only the
 * fmi2Get* functions, fmi2Reset and fmi2FreeInstance are accepted. Status kinds that
 * fmi2Get*Status cannot report return fmi2Discard (as the standard prescribes) and
 * leave the state alone. fmi2DoStep is synchronous: it never returns fmi2Pending, so
 * the StepInProgress and StepCanceled states are never entered. A step that cannot be
 * computed (non-finite u or state) returns fmi2Discard and enters StepFailed, as the
 * Python FMU does (see fmi2DoStep).
 *
 * Logging: messages with status fmi2Error or fmi2Fatal always reach the logger; other
 * messages only when debug logging is on for their category (or for "logAll").
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "manipulator_core.h"
#include "manipulator_guid.h" /* MC_GUID, generated at build time from the sources */
#include "model_variables.h"

/* ------------------------------------------------------------------------------------ */
/* Instance                                                                             */
/* ------------------------------------------------------------------------------------ */

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INITIALIZATION_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_IN_PROGRESS = 1 << 3,
    ST_STEP_FAILED = 1 << 4,
    ST_STEP_CANCELED = 1 << 5,
    ST_TERMINATED = 1 << 6,
    ST_ERROR = 1 << 7,
    ST_FATAL = 1 << 8
} instance_state;

/* Where each function may be called (the FMI 2 Co-Simulation state table). */
#define MASK_ANY_LIVE                                                                     \
    (ST_INSTANTIATED | ST_INITIALIZATION_MODE | ST_STEP_COMPLETE | ST_STEP_IN_PROGRESS |  \
     ST_STEP_FAILED | ST_STEP_CANCELED | ST_TERMINATED | ST_ERROR)
#define MASK_SetDebugLogging MASK_ANY_LIVE
#define MASK_Reset                                                                       \
    (ST_INSTANTIATED | ST_INITIALIZATION_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED |      \
     ST_STEP_CANCELED | ST_TERMINATED | ST_ERROR)
#define MASK_SetupExperiment ST_INSTANTIATED
#define MASK_EnterInitializationMode ST_INSTANTIATED
#define MASK_ExitInitializationMode ST_INITIALIZATION_MODE
#define MASK_Terminate (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_STEP_CANCELED)
#define MASK_Get                                                                         \
    (ST_INITIALIZATION_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_STEP_CANCELED |     \
     ST_TERMINATED | ST_ERROR)
#define MASK_Set (ST_INSTANTIATED | ST_INITIALIZATION_MODE | ST_STEP_COMPLETE)
#define MASK_DoStep ST_STEP_COMPLETE
#define MASK_CancelStep ST_STEP_IN_PROGRESS
#define MASK_GetStatus (ST_STEP_COMPLETE | ST_STEP_IN_PROGRESS | ST_STEP_FAILED | ST_TERMINATED)

#define LOG_ALL (MC_N_LOG_CATEGORIES - 1) /* index of "logAll" */

typedef struct {
    char *instance_name;
    fmi2CallbackFunctions callbacks; /* a copy of the importer's struct */
    int category_on[MC_N_LOG_CATEGORIES];
    instance_state state;
    double start_time;
    double last_successful_time; /* end of the last completed step */
    /* Variable values, indexed by value reference; only the slot of its type is used. */
    fmi2Real real[MC_N_VARIABLES];
    fmi2Integer integer[MC_N_VARIABLES];
    char *string[MC_N_VARIABLES];
    mc_plant plant;
    char message[4096]; /* scratch buffer for log messages */
} instance;

static const char *state_name(instance_state state)
{
    switch (state) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INITIALIZATION_MODE: return "InitializationMode";
    case ST_STEP_COMPLETE: return "StepComplete";
    case ST_STEP_IN_PROGRESS: return "StepInProgress";
    case ST_STEP_FAILED: return "StepFailed";
    case ST_STEP_CANCELED: return "StepCanceled";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    case ST_FATAL: return "Fatal";
    }
    return "unknown";
}

static const char *type_name(mc_type type)
{
    switch (type) {
    case MC_REAL: return "Real";
    case MC_INTEGER: return "Integer";
    case MC_BOOLEAN: return "Boolean";
    case MC_STRING: return "String";
    }
    return "unknown";
}

/* ------------------------------------------------------------------------------------ */
/* Memory and logging                                                                   */
/* ------------------------------------------------------------------------------------ */

static void *allocate(const fmi2CallbackFunctions *callbacks, size_t count, size_t size)
{
    if (callbacks->allocateMemory != NULL) {
        return callbacks->allocateMemory(count, size); /* zero-initialised, like calloc */
    }
    return calloc(count, size);
}

static void release(const fmi2CallbackFunctions *callbacks, void *pointer)
{
    if (pointer == NULL) {
        return;
    }
    if (callbacks->freeMemory != NULL) {
        callbacks->freeMemory(pointer);
    } else {
        free(pointer);
    }
}

static char *duplicate(const fmi2CallbackFunctions *callbacks, const char *text)
{
    size_t length = strlen(text);
    char *copy = (char *)allocate(callbacks, length + 1, 1);
    if (copy != NULL) {
        memcpy(copy, text, length + 1);
    }
    return copy;
}

static const char *category_for(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static int category_index(const char *category)
{
    int k;
    for (k = 0; k < MC_N_LOG_CATEGORIES; ++k) {
        if (strcmp(category, MC_LOG_CATEGORIES[k]) == 0) {
            return k;
        }
    }
    return -1;
}

/*
 * Log "ManipulatorC: <message>". The text is formatted here and handed to the logger as
 * the argument of a "%s" format, so a '%' in a message (e.g. in an instance name or a
 * d2_shape value) cannot be misread as a conversion by the importer.
 */
static void log_message(instance *c, fmi2Status status, const char *format, ...)
{
    const char *category = category_for(status);
    int index = category_index(category);
    size_t length;
    va_list args;

    if (c->callbacks.logger == NULL) {
        return;
    }
    if (status < fmi2Error && !(c->category_on[index] || c->category_on[LOG_ALL])) {
        return;
    }
    length = (size_t)snprintf(c->message, sizeof c->message, "%s: ", MC_MODEL_IDENTIFIER);
    va_start(args, format);
    vsnprintf(c->message + length, sizeof c->message - length, format, args);
    va_end(args);
    c->callbacks.logger(c->callbacks.componentEnvironment, c->instance_name, status, category, "%s",
                        c->message);
}

/* Log an error, enter the Error state and return fmi2Error. */
#define FAIL(c, ...) (log_message((c), fmi2Error, __VA_ARGS__), (c)->state = ST_ERROR, fmi2Error)

/* Is `function` allowed now? If not: log, enter the Error state and return 0. */
static int allowed(instance *c, const char *function, unsigned mask)
{
    if ((unsigned)c->state & mask) {
        return 1;
    }
    (void)FAIL(c, "%s: illegal call in state %s", function, state_name(c->state));
    return 0;
}

/* ------------------------------------------------------------------------------------ */
/* Variables                                                                            */
/* ------------------------------------------------------------------------------------ */

/* In initialisation mode the outputs follow the parameters as they are set. */
static void update_initialization_outputs(instance *c)
{
    int j, q = c->integer[VR_q];
    c->real[VR_y] = c->real[VR_y0];
    c->real[VR_y_dot] = c->real[VR_y_dot0];
    c->real[VR_d2] = 0.0;
    if (q >= 1 && q <= MC_Q_MAX) { /* otherwise d1 keeps its value until q is valid */
        double d1 = 0.0;
        for (j = 1; j <= q; ++j) {
            d1 += c->real[VR_S(j)] * c->real[VR_MU0(j)];
        }
        c->real[VR_d1] = d1;
    }
}

/* All variables back to their start values; returns 0, or -1 if out of memory. */
static int reset_values(instance *c)
{
    fmi2ValueReference vr;
    int status = 0;
    for (vr = 0; vr < MC_N_VARIABLES; ++vr) {
        const mc_variable *v = &MC_VARIABLES[vr];
        c->real[vr] = v->real_start;
        c->integer[vr] = v->integer_start;
        release(&c->callbacks, c->string[vr]);
        c->string[vr] = NULL;
        if (v->type == MC_STRING) {
            c->string[vr] = duplicate(&c->callbacks, v->string_start);
            if (c->string[vr] == NULL) {
                status = -1;
            }
        }
    }
    c->start_time = 0.0;
    c->last_successful_time = 0.0;
    memset(&c->plant, 0, sizeof c->plant);
    update_initialization_outputs(c);
    return status;
}

static void read_parameters(const instance *c, mc_parameters *p)
{
    int i, j;
    p->a = c->real[VR_a];
    p->sigma = c->real[VR_sigma];
    p->M = c->real[VR_M];
    p->g = c->real[VR_g];
    p->l = c->real[VR_l];
    p->y0 = c->real[VR_y0];
    p->y_dot0 = c->real[VR_y_dot0];
    p->q = c->integer[VR_q];
    for (i = 1; i <= MC_Q_MAX; ++i) {
        for (j = 1; j <= MC_Q_MAX; ++j) {
            p->W[i - 1][j - 1] = c->real[VR_W(i, j)];
        }
        p->S[i - 1] = c->real[VR_S(i)];
        p->mu0[i - 1] = c->real[VR_MU0(i)];
    }
    p->d2_shape = c->string[VR_d2_shape];
    p->d2_amplitude = c->real[VR_d2_amplitude];
    p->d2_frequency = c->real[VR_d2_frequency];
    p->max_substep = c->real[VR_max_substep];
}

/* The outputs after initialisation and after every step. */
static void publish_outputs(instance *c)
{
    c->real[VR_y] = c->plant.y;
    c->real[VR_y_dot] = c->plant.y_dot;
    c->real[VR_d1] = mc_plant_d1(&c->plant);
    c->real[VR_d2] = mc_d2_value(&c->plant.d2, c->plant.time);
}

/* Common checks of the fmi2Get and fmi2Set functions: state, pointers, value references and types. */
static int check_access(instance *c, const char *function, unsigned mask, const fmi2ValueReference vr[],
                        size_t nvr, const void *values, mc_type type, int setting)
{
    size_t k;
    if (!allowed(c, function, mask)) {
        return 0;
    }
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        (void)FAIL(c, "%s: NULL value reference or value array", function);
        return 0;
    }
    for (k = 0; k < nvr; ++k) {
        const mc_variable *v;
        if (vr[k] >= MC_N_VARIABLES) {
            (void)FAIL(c, "%s: unknown value reference %u", function, vr[k]);
            return 0;
        }
        v = &MC_VARIABLES[vr[k]];
        if (v->type != type) {
            (void)FAIL(c, "%s: variable %s (valueReference %u) is of type %s, not %s", function, v->name,
                       vr[k], type_name(v->type), type_name(type));
            return 0;
        }
        if (!setting) {
            continue;
        }
        if (v->causality == MC_OUTPUT || v->causality == MC_CALCULATED_PARAMETER) {
            (void)FAIL(c, "%s: variable %s (valueReference %u) is an output and cannot be set", function,
                       v->name, vr[k]);
            return 0;
        }
        if (v->causality == MC_PARAMETER && v->variability == MC_FIXED && c->state == ST_STEP_COMPLETE) {
            (void)FAIL(c, "%s: parameter %s (valueReference %u) has variability \"fixed\" and cannot be "
                       "changed after initialization", function, v->name, vr[k]);
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------------------------ */
/* Common functions                                                                     */
/* ------------------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    instance *c = (instance *)component;
    size_t k;
    int index;
    if (c == NULL || !allowed(c, "fmi2SetDebugLogging", MASK_SetDebugLogging)) {
        return fmi2Error;
    }
    if (nCategories == 0) {
        for (index = 0; index < MC_N_LOG_CATEGORIES; ++index) {
            c->category_on[index] = loggingOn != fmi2False;
        }
        return fmi2OK;
    }
    if (categories == NULL) {
        return FAIL(c, "fmi2SetDebugLogging: NULL categories array");
    }
    for (k = 0; k < nCategories; ++k) { /* check all first: no partial change */
        if (categories[k] == NULL || category_index(categories[k]) < 0) {
            return FAIL(c, "fmi2SetDebugLogging: unknown log category '%s'",
                        categories[k] != NULL ? categories[k] : "(null)");
        }
    }
    for (k = 0; k < nCategories; ++k) {
        c->category_on[category_index(categories[k])] = loggingOn != fmi2False;
    }
    return fmi2OK;
}

/* Before an instance exists: report through the importer's logger directly. */
static void log_instantiation_error(const fmi2CallbackFunctions *functions, fmi2String instanceName,
                                    const char *format, ...)
{
    char message[1024];
    size_t length;
    va_list args;
    if (functions == NULL || functions->logger == NULL) {
        return;
    }
    length = (size_t)snprintf(message, sizeof message, "%s: fmi2Instantiate: ", MC_MODEL_IDENTIFIER);
    va_start(args, format);
    vsnprintf(message + length, sizeof message - length, format, args);
    va_end(args);
    functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s",
                      message);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    instance *c;
    int index;
    (void)fmuResourceLocation; /* the FMU has no resources */
    (void)visible;             /* and no user interface */

    if (functions == NULL) {
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_instantiation_error(functions, instanceName, "missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_instantiation_error(functions, instanceName, "only Co-Simulation is supported (fmuType = %d)",
                                (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MC_GUID) != 0) {
        log_instantiation_error(functions, instanceName, "GUID '%s' does not match this FMU's '%s'",
                                fmuGUID != NULL ? fmuGUID : "(null)", MC_GUID);
        return NULL;
    }
    c = (instance *)allocate(functions, 1, sizeof *c);
    if (c == NULL) {
        log_instantiation_error(functions, instanceName, "out of memory");
        return NULL;
    }
    memset(c, 0, sizeof *c);
    c->callbacks = *functions;
    c->instance_name = duplicate(functions, instanceName);
    for (index = 0; index < MC_N_LOG_CATEGORIES; ++index) {
        c->category_on[index] = loggingOn != fmi2False;
    }
    c->state = ST_INSTANTIATED;
    if (c->instance_name == NULL || reset_values(c) != 0) {
        log_instantiation_error(functions, instanceName, "out of memory");
        fmi2FreeInstance(c);
        return NULL;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    instance *c = (instance *)component;
    fmi2CallbackFunctions callbacks;
    fmi2ValueReference vr;
    if (c == NULL) {
        return;
    }
    callbacks = c->callbacks; /* c itself is freed with them */
    for (vr = 0; vr < MC_N_VARIABLES; ++vr) {
        release(&callbacks, c->string[vr]);
    }
    release(&callbacks, c->instance_name);
    release(&callbacks, c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    instance *c = (instance *)component;
    (void)toleranceDefined; /* fixed-step RK4: no tolerance to honour */
    (void)tolerance;
    if (c == NULL || !allowed(c, "fmi2SetupExperiment", MASK_SetupExperiment)) {
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        return FAIL(c, "fmi2SetupExperiment: startTime must be finite, got %g", startTime);
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return FAIL(c, "fmi2SetupExperiment: stopTime (%g) must be >= startTime (%g)", stopTime, startTime);
    }
    c->start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    instance *c = (instance *)component;
    if (c == NULL || !allowed(c, "fmi2EnterInitializationMode", MASK_EnterInitializationMode)) {
        return fmi2Error;
    }
    c->state = ST_INITIALIZATION_MODE;
    update_initialization_outputs(c);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    instance *c = (instance *)component;
    mc_parameters parameters;
    char problems[2048];
    if (c == NULL || !allowed(c, "fmi2ExitInitializationMode", MASK_ExitInitializationMode)) {
        return fmi2Error;
    }
    read_parameters(c, &parameters);
    if (mc_check_parameters(&parameters, problems, sizeof problems) > 0) {
        return FAIL(c, "invalid parameters: %s", problems);
    }
    mc_plant_init(&c->plant, &parameters, c->start_time);
    c->last_successful_time = c->start_time;
    publish_outputs(c);
    c->state = ST_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    instance *c = (instance *)component;
    if (c == NULL || !allowed(c, "fmi2Terminate", MASK_Terminate)) {
        return fmi2Error;
    }
    c->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    instance *c = (instance *)component;
    if (c == NULL || !allowed(c, "fmi2Reset", MASK_Reset)) {
        return fmi2Error;
    }
    if (reset_values(c) != 0) {
        return FAIL(c, "fmi2Reset: out of memory");
    }
    c->state = ST_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------ */
/* Getting and setting values                                                           */
/* ------------------------------------------------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    instance *c = (instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, "fmi2GetReal", MASK_Get, vr, nvr, value, MC_REAL, 0)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        value[k] = c->real[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    instance *c = (instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, "fmi2GetInteger", MASK_Get, vr, nvr, value, MC_INTEGER, 0)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        value[k] = c->integer[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    instance *c = (instance *)component;
    /* There are no Boolean variables: only an empty request succeeds. */
    if (c == NULL || !check_access(c, "fmi2GetBoolean", MASK_Get, vr, nvr, value, MC_BOOLEAN, 0)) {
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    instance *c = (instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, "fmi2GetString", MASK_Get, vr, nvr, value, MC_STRING, 0)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        value[k] = c->string[vr[k]]; /* valid until the variable is set again */
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    instance *c = (instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, "fmi2SetReal", MASK_Set, vr, nvr, value, MC_REAL, 1)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        c->real[vr[k]] = value[k];
    }
    if (c->state == ST_INITIALIZATION_MODE) {
        update_initialization_outputs(c);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    instance *c = (instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, "fmi2SetInteger", MASK_Set, vr, nvr, value, MC_INTEGER, 1)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        c->integer[vr[k]] = value[k];
    }
    if (c->state == ST_INITIALIZATION_MODE) {
        update_initialization_outputs(c);
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    instance *c = (instance *)component;
    if (c == NULL || !check_access(c, "fmi2SetBoolean", MASK_Set, vr, nvr, value, MC_BOOLEAN, 1)) {
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    instance *c = (instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, "fmi2SetString", MASK_Set, vr, nvr, value, MC_STRING, 1)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        if (value[k] == NULL) {
            return FAIL(c, "fmi2SetString: NULL string for %s", MC_VARIABLES[vr[k]].name);
        }
    }
    for (k = 0; k < nvr; ++k) {
        char *copy = duplicate(&c->callbacks, value[k]);
        if (copy == NULL) {
            return FAIL(c, "fmi2SetString: out of memory");
        }
        release(&c->callbacks, c->string[vr[k]]);
        c->string[vr[k]] = copy;
    }
    if (c->state == ST_INITIALIZATION_MODE) {
        update_initialization_outputs(c);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------ */
/* Co-Simulation                                                                        */
/* ------------------------------------------------------------------------------------ */

/*
 * A step that cannot be computed (non-finite input u, or a state that became non-finite)
 * ends like in the Python FMU: an error message, status fmi2Discard, and the StepFailed
 * state, in which fmi2GetRealStatus(fmi2LastSuccessfulTime) gives the start of the failed
 * step and fmi2GetBooleanStatus(fmi2Terminated) is true.
 */
#define DISCARD_STEP(c, ...) \
    (log_message((c), fmi2Error, __VA_ARGS__), (c)->state = ST_STEP_FAILED, fmi2Discard)

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    instance *c = (instance *)component;
    char text[2][32];
    mc_advance_status status;
    (void)noSetFMUStatePriorToCurrentPoint; /* no FMU state is kept */
    if (c == NULL || !allowed(c, "fmi2DoStep", MASK_DoStep)) {
        return fmi2Error;
    }
    if (!isfinite(currentCommunicationPoint)) {
        mc_format_double(currentCommunicationPoint, text[0], sizeof text[0]);
        return FAIL(c, "fmi2DoStep: currentCommunicationPoint must be finite, got %s", text[0]);
    }
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        mc_format_double(communicationStepSize, text[0], sizeof text[0]);
        return FAIL(c, "fmi2DoStep: communicationStepSize must be finite and > 0, got %s", text[0]);
    }
    if (!isfinite(c->real[VR_u])) { /* refused before it reaches the numerics */
        mc_format_double(currentCommunicationPoint, text[0], sizeof text[0]);
        mc_format_double(c->real[VR_u], text[1], sizeof text[1]);
        return DISCARD_STEP(c, "input u is non-finite (%s) at t = %s", text[1], text[0]);
    }
    /* Like the Python FMU, the step starts at the importer's currentCommunicationPoint. */
    status = mc_plant_advance(&c->plant, currentCommunicationPoint, communicationStepSize, c->real[VR_u]);
    if (status == MC_ADVANCE_TOO_MANY_SUBSTEPS) {
        mc_format_double(communicationStepSize, text[0], sizeof text[0]);
        mc_format_double(c->plant.max_substep, text[1], sizeof text[1]);
        return FAIL(c, "fmi2DoStep: a step of %s s needs more than 1e15 sub-steps of max_substep = %s s",
                    text[0], text[1]);
    }
    publish_outputs(c);
    if (!(isfinite(c->plant.y) && isfinite(c->plant.y_dot))) {
        mc_format_double(currentCommunicationPoint + communicationStepSize, text[0], sizeof text[0]);
        mc_format_double(c->real[VR_u], text[1], sizeof text[1]);
        return DISCARD_STEP(c, "state became non-finite at t = %s (u = %s)", text[0], text[1]);
    }
    c->last_successful_time = c->plant.time;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    instance *c = (instance *)component;
    /* fmi2DoStep never returns fmi2Pending, so there is never a step to cancel. */
    if (c == NULL || !allowed(c, "fmi2CancelStep", MASK_CancelStep)) {
        return fmi2Error;
    }
    return fmi2OK;
}

/* A status kind this FMU cannot report: fmi2Discard, state unchanged. */
static fmi2Status status_not_available(instance *c, const char *function, fmi2StatusKind kind)
{
    static const char *const kinds[] = { "fmi2DoStepStatus", "fmi2PendingStatus", "fmi2LastSuccessfulTime",
                                         "fmi2Terminated" };
    const char *name = (unsigned)kind < 4 ? kinds[kind] : "an unknown status kind";
    log_message(c, fmi2Discard, "%s: %s is not available (fmi2DoStep is synchronous and never returns "
                "fmi2Pending)", function, name);
    return fmi2Discard;
}

static int check_status_call(instance *c, const char *function, const void *value)
{
    if (!allowed(c, function, MASK_GetStatus)) {
        return 0;
    }
    if (value == NULL) {
        (void)FAIL(c, "%s: NULL value pointer", function);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value)
{
    instance *c = (instance *)component;
    if (c == NULL || !check_status_call(c, "fmi2GetStatus", value)) {
        return fmi2Error;
    }
    return status_not_available(c, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    instance *c = (instance *)component;
    if (c == NULL || !check_status_call(c, "fmi2GetRealStatus", value)) {
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = c->last_successful_time;
        return fmi2OK;
    }
    return status_not_available(c, "fmi2GetRealStatus", s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value)
{
    instance *c = (instance *)component;
    if (c == NULL || !check_status_call(c, "fmi2GetIntegerStatus", value)) {
        return fmi2Error;
    }
    return status_not_available(c, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value)
{
    instance *c = (instance *)component;
    if (c == NULL || !check_status_call(c, "fmi2GetBooleanStatus", value)) {
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        /* After a failed step the slave cannot go on; otherwise it never asks to stop. */
        *value = c->state == ST_STEP_FAILED ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return status_not_available(c, "fmi2GetBooleanStatus", s);
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value)
{
    instance *c = (instance *)component;
    if (c == NULL || !check_status_call(c, "fmi2GetStringStatus", value)) {
        return fmi2Error;
    }
    return status_not_available(c, "fmi2GetStringStatus", s);
}

/* ------------------------------------------------------------------------------------ */
/* Unsupported capabilities (all false in modelDescription.xml)                         */
/* ------------------------------------------------------------------------------------ */

static fmi2Status not_supported(fmi2Component component, const char *function, const char *capability)
{
    instance *c = (instance *)component;
    if (c == NULL) {
        return fmi2Error;
    }
    return FAIL(c, "%s is not supported (%s)", function, capability);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return not_supported(c, "fmi2GetFMUstate", "canGetAndSetFMUstate=\"false\"");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return not_supported(c, "fmi2SetFMUstate", "canGetAndSetFMUstate=\"false\"");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return not_supported(c, "fmi2FreeFMUstate", "canGetAndSetFMUstate=\"false\"");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    (void)size;
    return not_supported(c, "fmi2SerializedFMUstateSize", "canSerializeFMUstate=\"false\"");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return not_supported(c, "fmi2SerializeFMUstate", "canSerializeFMUstate=\"false\"");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return not_supported(c, "fmi2DeSerializeFMUstate", "canSerializeFMUstate=\"false\"");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return not_supported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative=\"false\"");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return not_supported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs=\"false\"");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return not_supported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=\"0\"");
}
