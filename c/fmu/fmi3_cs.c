/*
 * fmi3_cs.c - the FMI 3.0 Co-Simulation API of every block, written once.
 *
 * Like fmi2_cs.c, a thin mapping onto fmu_instance.c (state machine, logging, status
 * handling, value checks); FMI3_FUNCTION_PREFIX is not defined, so the plain fmi3 names are
 * exported and nothing else (-fvisibility=hidden). Functions of interfaces and capabilities
 * these FMUs do not offer (Model Exchange, Scheduled Execution, event mode, clocks, FMU
 * state, derivatives, configuration mode) are in fmi3_unsupported.c.
 *
 * Value references: 0 is the independent variable `time`, 1 + k the k-th variable of the
 * block's table; an array (W, S, mu_hat, L, ...) is one value reference whose values are
 * its elements in row-major order.
 *
 * FMI 3 states used: Instantiated, InitializationMode, StepMode, StepDiscarded (after
 * fmi3DoStep returned fmi3Discard with terminateSimulation = true: only getting values,
 * terminate, reset and free are accepted), Terminated, Error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmi3_layer.h"
#include "fmu_layer.h"
#include "fmu_token.h" /* FMU_TOKEN: the instantiationToken, generated at build time */

#define TIME_VR 0u

static void emit(const fmu_instance *c, fmu_status status, const char *category, const char *message)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)c->host_logger;
    if (logger != NULL) {
        logger(c->host_environment, (fmi3Status)status, category, message);
    }
}

void fmi3_log_without_instance(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logger,
                               const char *function, const char *text)
{
    char message[1024];
    if (logger == NULL) {
        return;
    }
    snprintf(message, sizeof message, "%s: %s: %s", FMU_MODEL.identifier, function, text);
    logger(environment, fmi3Error, "logStatusError", message);
}

/* ------------------------------------------------------------------------------------ */
/* Common functions                                                                     */
/* ------------------------------------------------------------------------------------ */

/* fmi3GetVersion, fmi3SetDebugLogging, fmi3FreeInstance, fmi3ExitInitializationMode,
   fmi3Terminate, fmi3Reset */
FMU_DEFINE_COMMON_CALLS(fmi3, fmi3Instance)

fmi3Instance fmi3_new_instance(const char *function, fmi3String instanceName, fmi3String instantiationToken,
                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                               fmi3LogMessageCallback logMessage, int model_exchange)
{
    fmu_instance *c;
    char text[512];
    if (!contract_check_instance_name(instanceName, text, sizeof text)) {
        fmi3_log_without_instance(instanceEnvironment, logMessage, function, text);
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, FMU_TOKEN) != 0) {
        snprintf(text, sizeof text, "instantiationToken '%s' does not match this FMU's '%s'",
                 instantiationToken != NULL ? instantiationToken : "(null)", FMU_TOKEN);
        fmi3_log_without_instance(instanceEnvironment, logMessage, function, text);
        return NULL;
    }
    c = fmu_instantiate(3, instanceName, calloc, free, emit, instanceEnvironment, (void (*)(void))logMessage,
                        loggingOn);
    if (c == NULL) {
        fmi3_log_without_instance(instanceEnvironment, logMessage, function, "out of memory");
        return NULL;
    }
    c->model_exchange = model_exchange;
    return c;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath;        /* no resources */
    (void)visible;             /* no user interface */
    (void)earlyReturnAllowed;  /* steps always complete */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;  /* providesIntermediateUpdate="false" */
    if (eventModeUsed) {
        fmi3_log_without_instance(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation",
                                  "eventModeUsed = true, but this FMU has no event mode (hasEventMode=\"false\")");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        fmi3_log_without_instance(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation",
                                  "requiredIntermediateVariables given, but this FMU provides no intermediate "
                                  "update (providesIntermediateUpdate=\"false\")");
        return NULL;
    }
    return fmi3_new_instance("fmi3InstantiateCoSimulation", instanceName, instantiationToken, loggingOn,
                             instanceEnvironment, logMessage, 0);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmu_instance *c = (fmu_instance *)instance;
    (void)toleranceDefined; /* fixed-step numerics: no tolerance to honour */
    (void)tolerance;
    if (c == NULL || !fmu_allowed(c, "fmi3EnterInitializationMode", FMU_MASK_ENTER_INITIALIZATION)) {
        return fmi3Error;
    }
    return (fmi3Status)fmu_enter_initialization(c, "fmi3EnterInitializationMode", startTime, stopTimeDefined,
                                                stopTime);
}

/* ------------------------------------------------------------------------------------ */
/* Getting and setting values                                                           */
/* ------------------------------------------------------------------------------------ */

/*
 * Check a get or set of `type` (state, pointers, value references, types, settability,
 * and that nValues is the number of values the references stand for). Returns 1 if all is
 * well. `time` (vr 0) is a readable Float64.
 */
static int check_access(fmu_instance *c, const char *function, const fmi3ValueReference vr[], size_t nvr,
                        const void *values, size_t n_values, fmu_type type, int setting)
{
    size_t k, expected = 0;
    if (!fmu_check_request(c, function, nvr, vr, values, setting)) {
        return 0;
    }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] == TIME_VR && type == FMU_REAL) {
            if (setting) {
                (void)fmu_fail(c, "%s: variable time (valueReference 0) is the independent variable and "
                               "cannot be set", function);
                return 0;
            }
            expected += 1;
            continue;
        }
        if (vr[k] == TIME_VR || vr[k] > (fmi3ValueReference)FMU_MODEL.n_variables) {
            if (vr[k] == TIME_VR) {
                (void)fmu_fail(c, "%s: variable time (valueReference 0) is of type Float64, not %s", function,
                               fmu_type_name(c, type));
            } else {
                (void)fmu_fail(c, "%s: unknown value reference %u", function, vr[k]);
            }
            return 0;
        }
        if (!fmu_check_variable(c, function, vr[k], (int)vr[k] - 1, -1, type, setting)) {
            return 0;
        }
        expected += (size_t)fmu_element_count(&FMU_MODEL.variables[vr[k] - 1]);
    }
    if (expected != n_values) {
        (void)fmu_fail(c, "%s: nValues is %lu, but the value references stand for %lu values", function,
                       (unsigned long)n_values, (unsigned long)expected);
        return 0;
    }
    return 1;
}

/* fmi3GetFloat64/Int32/String: `values` is the fmi3 array of that type, each variable's
   elements in row-major order. */
static fmi3Status get_values(fmi3Instance instance, const char *function, const fmi3ValueReference vr[], size_t nvr,
                             void *values, size_t nValues, fmu_type type)
{
    fmu_instance *c = (fmu_instance *)instance;
    size_t k, at = 0;
    int e;
    if (c == NULL || !check_access(c, function, vr, nvr, values, nValues, type, 0)) {
        return fmi3Error;
    }
    for (k = 0; k < nvr; ++k) {
        int variable = (int)vr[k] - 1, first, count;
        if (vr[k] == TIME_VR) { /* check_access let it through for Float64 only */
            ((fmi3Float64 *)values)[at++] = c->time;
            continue;
        }
        first = c->offset[variable];
        count = fmu_element_count(&FMU_MODEL.variables[variable]);
        switch (type) {
        case FMU_REAL: memcpy(&((fmi3Float64 *)values)[at], &c->real[first], sizeof(double) * (size_t)count); break;
        case FMU_INTEGER:
            for (e = 0; e < count; ++e) {
                ((fmi3Int32 *)values)[at + (size_t)e] = c->integer[first + e];
            }
            break;
        case FMU_STRING: /* valid until the variable is set again */
            for (e = 0; e < count; ++e) {
                ((fmi3String *)values)[at + (size_t)e] = c->string[first + e];
            }
            break;
        case FMU_BOOLEAN: break; /* no variable has it: fmi3_refuse_type answers these calls */
        }
        at += (size_t)count;
    }
    return fmi3OK;
}

/* fmi3SetFloat64/Int32/String: `values` as for get_values. */
static fmi3Status set_values(fmi3Instance instance, const char *function, const fmi3ValueReference vr[], size_t nvr,
                             const void *values, size_t nValues, fmu_type type)
{
    fmu_instance *c = (fmu_instance *)instance;
    size_t k, at = 0;
    int e;
    if (c == NULL || !check_access(c, function, vr, nvr, values, nValues, type, 1)) {
        return fmi3Error;
    }
    for (k = 0; k < nvr; ++k) { /* never `time`: check_access refuses to set it */
        int variable = (int)vr[k] - 1, first = c->offset[variable];
        int count = fmu_element_count(&FMU_MODEL.variables[variable]);
        switch (type) {
        case FMU_REAL:
            memcpy(&c->real[first], &((const fmi3Float64 *)values)[at], sizeof(double) * (size_t)count);
            break;
        case FMU_INTEGER:
            for (e = 0; e < count; ++e) {
                c->integer[first + e] = ((const fmi3Int32 *)values)[at + (size_t)e];
            }
            break;
        case FMU_STRING:
            for (e = 0; e < count; ++e) {
                if (fmu_store_string(c, function, first + e, ((const fmi3String *)values)[at + (size_t)e]) != FMU_OK) {
                    return fmi3Error;
                }
            }
            break;
        case FMU_BOOLEAN: break;
        }
        at += (size_t)count;
    }
    fmu_values_changed(c);
    return fmi3OK;
}

/* fmi3GetType and fmi3SetType on get_values and set_values. */
#define DEFINE_ACCESSORS(Type, type)                                                                              \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3##Type values[], \
                             size_t nValues)                                                                      \
    {                                                                                                             \
        return get_values(instance, "fmi3Get" #Type, vr, nvr, values, nValues, type);                             \
    }                                                                                                             \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                    \
                             const fmi3##Type values[], size_t nValues)                                           \
    {                                                                                                             \
        return set_values(instance, "fmi3Set" #Type, vr, nvr, values, nValues, type);                             \
    }

DEFINE_ACCESSORS(Float64, FMU_REAL)
DEFINE_ACCESSORS(Int32, FMU_INTEGER)
DEFINE_ACCESSORS(String, FMU_STRING)

fmi3Status fmi3_refuse_type(fmi3Instance instance, const char *function, const fmi3ValueReference vr[],
                            size_t nvr, const char *type, int setting)
{
    fmu_instance *c = (fmu_instance *)instance;
    if (c == NULL || !fmu_allowed(c, function, setting ? FMU_MASK_SET : FMU_MASK_GET)) {
        return fmi3Error;
    }
    if (nvr == 0) {
        return fmi3OK;
    }
    if (vr == NULL) {
        return (fmi3Status)fmu_fail(c, "%s: NULL value reference array", function);
    }
    if (vr[0] == TIME_VR) {
        return (fmi3Status)fmu_fail(c, "%s: variable time (valueReference 0) is of type Float64, not %s", function,
                                    type);
    }
    if (vr[0] > (fmi3ValueReference)FMU_MODEL.n_variables) {
        return (fmi3Status)fmu_fail(c, "%s: unknown value reference %u", function, vr[0]);
    }
    return (fmi3Status)fmu_fail(c, "%s: variable %s (valueReference %u) is of type %s, not %s", function,
                                FMU_MODEL.variables[vr[0] - 1].name, vr[0],
                                fmu_type_name(c, FMU_MODEL.variables[vr[0] - 1].type), type);
}

/* ------------------------------------------------------------------------------------ */
/* Variable dependencies (the ModelStructure of modelDescription.xml, from the same table) */
/* ------------------------------------------------------------------------------------ */

static const int *dependencies_of(fmu_instance *c, const char *function, fmi3ValueReference dependent)
{
    const fmu_variable *v;
    if (dependent == TIME_VR || dependent > (fmi3ValueReference)FMU_MODEL.n_variables) {
        (void)fmu_fail(c, "%s: value reference %u is not an output or calculated parameter", function, dependent);
        return NULL;
    }
    v = &FMU_MODEL.variables[dependent - 1];
    if ((v->causality == FMU_OUTPUT || v->is_derivative) && c->state != FMU_INSTANTIATED
        && c->state != FMU_INITIALIZATION_MODE) {
        return c->model_exchange && v->me_dependencies != NULL ? v->me_dependencies : v->output_dependencies;
    }
    if (v->causality == FMU_OUTPUT || v->causality == FMU_CALCULATED_PARAMETER || v->is_derivative) {
        return v->initial_dependencies;
    }
    (void)fmu_fail(c, "%s: variable %s (valueReference %u) is not an output or calculated parameter", function,
                   v->name, dependent);
    return NULL;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    fmu_instance *c = (fmu_instance *)instance;
    const int *list;
    size_t n = 0;
    if (c == NULL || !fmu_allowed(c, "fmi3GetNumberOfVariableDependencies", FMU_ANY_STATE)) {
        return fmi3Error;
    }
    list = dependencies_of(c, "fmi3GetNumberOfVariableDependencies", valueReference);
    if (list == NULL || nDependencies == NULL) {
        return list == NULL ? fmi3Error
                            : (fmi3Status)fmu_fail(c, "fmi3GetNumberOfVariableDependencies: NULL nDependencies");
    }
    while (list[n] != FMU_END) {
        n += 1;
    }
    *nDependencies = n;
    return fmi3OK;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    fmu_instance *c = (fmu_instance *)instance;
    const int *list;
    size_t n = 0, k;
    if (c == NULL || !fmu_allowed(c, "fmi3GetVariableDependencies", FMU_ANY_STATE)) {
        return fmi3Error;
    }
    list = dependencies_of(c, "fmi3GetVariableDependencies", dependent);
    if (list == NULL) {
        return fmi3Error;
    }
    while (list[n] != FMU_END) {
        n += 1;
    }
    if (n != nDependencies) {
        return (fmi3Status)fmu_fail(c, "fmi3GetVariableDependencies: nDependencies is %lu, the variable has %lu",
                                    (unsigned long)nDependencies, (unsigned long)n);
    }
    if (n > 0 && (elementIndicesOfDependent == NULL || independents == NULL || elementIndicesOfIndependents == NULL
                  || dependencyKinds == NULL)) {
        return (fmi3Status)fmu_fail(c, "fmi3GetVariableDependencies: NULL array");
    }
    for (k = 0; k < n; ++k) { /* every element depends on every element of each listed variable */
        elementIndicesOfDependent[k] = 0;
        independents[k] = (fmi3ValueReference)(list[k] + 1);
        elementIndicesOfIndependents[k] = 0;
        dependencyKinds[k] = fmi3Dependent;
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------ */
/* Co-Simulation                                                                        */
/* ------------------------------------------------------------------------------------ */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    fmu_instance *c = (fmu_instance *)instance;
    fmi3Status status;
    (void)noSetFMUStatePriorToCurrentPoint; /* no FMU state is kept */
    if (c == NULL) {
        return fmi3Error;
    }
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL) {
        return (fmi3Status)fmu_fail(c, "fmi3DoStep: argument %s is NULL",
                                    eventHandlingNeeded == NULL ? "eventHandlingNeeded"
                                    : terminateSimulation == NULL ? "terminateSimulation"
                                    : earlyReturn == NULL       ? "earlyReturn"
                                                                : "lastSuccessfulTime");
    }
    status = (fmi3Status)fmu_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    /* a discarded step cannot be retried: stop (fmi_contract.h, choice 1) */
    *terminateSimulation = status == fmi3Discard ? fmi3True : fmi3False;
    *lastSuccessfulTime = c->last_successful_time;
    return status;
}
