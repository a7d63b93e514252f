/*
 * fmi2_cs.c - the FMI 2.0 Co-Simulation API of every block, written once.
 *
 * A shared library exports the plain fmi2 names: FMI2_FUNCTION_PREFIX is deliberately not
 * defined, so fmi2Functions.h gives the functions default visibility while everything else
 * is built hidden (-fvisibility=hidden). The state machine, logging, status handling and
 * value checks are fmu_instance.c's; this file maps the FMI 2 calls and types onto them.
 *
 * FMI 2 states used: Instantiated, InitializationMode, StepComplete, StepFailed (after a
 * discarded step), Terminated, Error. fmi2DoStep is synchronous (never fmi2Pending), so
 * StepInProgress and StepCanceled are never entered.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_unsupported.h"
#include "fmu_layer.h"
#include "fmu_text.h"
#include "fmu_token.h" /* FMU_TOKEN: the GUID, generated at build time from the sources */

#define MASK_GET_STATUS FMU_MASK(GET_STATUS)

static void emit(const fmu_instance *c, fmu_status status, const char *category, const char *message)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->host_logger;
    if (logger != NULL) {
        logger(c->host_environment, c->name, (fmi2Status)status, category, "%s", message);
    }
}

/* Before an instance exists: report through the importer's logger directly. */
static void log_instantiation_error(const fmi2CallbackFunctions *functions, fmi2String instanceName,
                                    const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

static void log_instantiation_error(const fmi2CallbackFunctions *functions, fmi2String instanceName,
                                    const char *format, ...)
{
    char message[1024];
    int length;
    va_list args;
    if (functions == NULL || functions->logger == NULL) {
        return;
    }
    length = snprintf(message, sizeof message, "%s: fmi2Instantiate: ", FMU_MODEL.identifier);
    if (length < 0 || (size_t)length >= sizeof message) {
        length = 0;
    }
    va_start(args, format);
    vsnprintf(message + length, sizeof message - (size_t)length, format, args);
    va_end(args);
    functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s", message);
}

/* ------------------------------------------------------------------------------------ */
/* Common functions                                                                     */
/* ------------------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

/* fmi2GetVersion, fmi2SetDebugLogging, fmi2FreeInstance, fmi2ExitInitializationMode,
   fmi2Terminate, fmi2Reset */
FMU_DEFINE_COMMON_CALLS(fmi2, fmi2Component)

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    fmu_instance *c;
    char reason[160];
    (void)fmuResourceLocation; /* the FMU has no resources */
    (void)visible;             /* and no user interface */
    if (functions == NULL) {
        return NULL;
    }
    if (!contract_check_instance_name(instanceName, reason, sizeof reason)) {
        log_instantiation_error(functions, instanceName != NULL ? instanceName : "", "%s", reason);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        log_instantiation_error(functions, instanceName, "unknown fmuType = %d", (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, FMU_TOKEN) != 0) {
        log_instantiation_error(functions, instanceName, "GUID '%s' does not match this FMU's '%s'",
                                fmuGUID != NULL ? fmuGUID : "(null)", FMU_TOKEN);
        return NULL;
    }
    c = fmu_instantiate(2, instanceName, functions->allocateMemory != NULL ? functions->allocateMemory : calloc,
                        functions->freeMemory != NULL ? functions->freeMemory : free, emit,
                        functions->componentEnvironment, (void (*)(void))functions->logger,
                        loggingOn != fmi2False);
    if (c == NULL) {
        log_instantiation_error(functions, instanceName, "out of memory");
        return NULL;
    }
    c->model_exchange = fmuType == fmi2ModelExchange;
    return c;
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmu_instance *c = (fmu_instance *)component;
    char message[256];
    (void)toleranceDefined; /* fixed-step numerics: no tolerance to honour */
    (void)tolerance;
    if (c == NULL || !fmu_allowed(c, "fmi2SetupExperiment", FMU_MASK(SETUP_EXPERIMENT))) {
        return fmi2Error;
    }
    if (!contract_check_experiment("fmi2SetupExperiment", startTime, stopTimeDefined != fmi2False, stopTime, message,
                                   sizeof message)) {
        return (fmi2Status)fmu_fail(c, "%s", message);
    }
    c->start_time = startTime;
    c->stop_defined = stopTimeDefined != fmi2False;
    c->stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    fmu_instance *c = (fmu_instance *)component;
    if (c == NULL) {
        return fmi2Error;
    }
    return (fmi2Status)fmu_enter_initialization(c, "fmi2EnterInitializationMode", c->start_time, c->stop_defined,
                                                c->stop_time);
}

/* ------------------------------------------------------------------------------------ */
/* Getting and setting values                                                           */
/* ------------------------------------------------------------------------------------ */

/* State, pointers, value references and types of a get or set; 1 if all is well. */
static int check_access(fmu_instance *c, const char *function, const fmi2ValueReference vr[], size_t nvr,
                        const void *values, fmu_type type, int setting)
{
    size_t k;
    if (!fmu_check_request(c, function, nvr, vr, values, setting)) {
        return 0;
    }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] >= (fmi2ValueReference)c->n_scalars) {
            (void)fmu_fail(c, "%s: unknown value reference %u", function, vr[k]);
            return 0;
        }
        if (!fmu_check_variable(c, function, vr[k], c->owner[vr[k]], (int)vr[k], type, setting)) {
            return 0;
        }
    }
    return 1;
}

/* fmi2GetReal/Integer/Boolean/String: `value` is the fmi2 array of that type. */
static fmi2Status get_values(fmi2Component component, const char *function, const fmi2ValueReference vr[],
                             size_t nvr, void *value, fmu_type type)
{
    fmu_instance *c = (fmu_instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, function, vr, nvr, value, type, 0)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        switch (type) {
        case FMU_REAL: ((fmi2Real *)value)[k] = c->real[vr[k]]; break;
        case FMU_INTEGER: ((fmi2Integer *)value)[k] = c->integer[vr[k]]; break;
        case FMU_STRING: ((fmi2String *)value)[k] = c->string[vr[k]]; break; /* valid until set again */
        case FMU_BOOLEAN: break; /* there are no Boolean variables: check_access passed only nvr = 0 */
        }
    }
    return fmi2OK;
}

/* fmi2SetReal/Integer/Boolean/String: `value` is the fmi2 array of that type. */
static fmi2Status set_values(fmi2Component component, const char *function, const fmi2ValueReference vr[],
                             size_t nvr, const void *value, fmu_type type)
{
    fmu_instance *c = (fmu_instance *)component;
    size_t k;
    if (c == NULL || !check_access(c, function, vr, nvr, value, type, 1)) {
        return fmi2Error;
    }
    if (type == FMU_BOOLEAN) { /* there are no Boolean variables: nothing was set */
        return fmi2OK;
    }
    for (k = 0; k < nvr; ++k) {
        switch (type) {
        case FMU_REAL: c->real[vr[k]] = ((const fmi2Real *)value)[k]; break;
        case FMU_INTEGER: c->integer[vr[k]] = ((const fmi2Integer *)value)[k]; break;
        case FMU_STRING:
            if (fmu_store_string(c, function, (int)vr[k], ((const fmi2String *)value)[k]) != FMU_OK) {
                return fmi2Error;
            }
            break;
        case FMU_BOOLEAN: break;
        }
    }
    fmu_values_changed(c);
    return fmi2OK;
}

/* fmi2GetType and fmi2SetType on get_values and set_values. */
#define DEFINE_ACCESSORS(Type, type)                                                                              \
    fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2##Type value[])     \
    {                                                                                                             \
        return get_values(c, "fmi2Get" #Type, vr, nvr, value, type);                                              \
    }                                                                                                             \
    fmi2Status fmi2Set##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2##Type value[]) \
    {                                                                                                             \
        return set_values(c, "fmi2Set" #Type, vr, nvr, value, type);                                              \
    }

DEFINE_ACCESSORS(Real, FMU_REAL)
DEFINE_ACCESSORS(Integer, FMU_INTEGER)
DEFINE_ACCESSORS(Boolean, FMU_BOOLEAN)
DEFINE_ACCESSORS(String, FMU_STRING)

/* ------------------------------------------------------------------------------------ */
/* Co-Simulation                                                                        */
/* ------------------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint; /* no FMU state is kept */
    return (fmi2Status)fmu_do_step((fmu_instance *)component, "fmi2DoStep", currentCommunicationPoint,
                                   communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component component)
{
    fmu_instance *c = (fmu_instance *)component;
    /* fmi2DoStep never returns fmi2Pending, so there is never a step to cancel. */
    if (c == NULL || !fmu_allowed(c, "fmi2CancelStep", FMU_MASK(CANCEL_STEP))) {
        return fmi2Error;
    }
    return fmi2OK;
}

#define NO_KIND (-1)

/* A status query: its checks, then the value of `s` if it is the kind `answered` (the one
   kind the query's type can report here, or NO_KIND), else not available (fmi_contract.h). */
static fmi2Status get_status(fmi2Component component, const char *function, fmi2StatusKind s, void *value,
                             int answered)
{
    fmu_instance *c = (fmu_instance *)component;
    char message[256];
    int status;
    if (c == NULL || !fmu_allowed(c, function, MASK_GET_STATUS)) {
        return fmi2Error;
    }
    status = contract_fmi2_status_query(function, (int)s, answered, value, message, sizeof message);
    if (status == FMU_ERROR) {
        return (fmi2Status)fmu_fail(c, "%s", message);
    }
    if (status == FMU_DISCARD) {
        fmu_log(c, FMU_DISCARD, "%s", message);
        return fmi2Discard;
    }
    if (s == fmi2LastSuccessfulTime) {
        *(fmi2Real *)value = c->last_successful_time;
    } else { /* fmi2Terminated: after a failed step the slave cannot go on; otherwise it never asks to stop */
        *(fmi2Boolean *)value = c->state == FMU_STEP_FAILED ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    return get_status(c, "fmi2GetStatus", s, value, NO_KIND);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    return get_status(c, "fmi2GetRealStatus", s, value, fmi2LastSuccessfulTime);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    return get_status(c, "fmi2GetIntegerStatus", s, value, NO_KIND);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    return get_status(c, "fmi2GetBooleanStatus", s, value, fmi2Terminated);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    return get_status(c, "fmi2GetStringStatus", s, value, NO_KIND);
}

/* ------------------------------------------------------------------------------------ */
/* Unsupported capabilities (all false in modelDescription.xml)                         */
/* ------------------------------------------------------------------------------------ */

static fmi2Status fmi2_unsupported_call(fmi2Component c, const char *function, const char *capability)
{
    return (fmi2Status)fmu_not_supported((fmu_instance *)c, function, capability);
}

#define NO_FMU_STATE "canGetAndSetFMUstate=\"false\""
#define NO_SERIALIZATION "canSerializeFMUstate=\"false\""
#define FMI2_WHY_INPUT_DERIVATIVES "canInterpolateInputs=\"false\""
#define FMI2_WHY_OUTPUT_DERIVATIVES "maxOutputDerivativeOrder=\"0\""

FMI2_UNSUPPORTED_FUNCTIONS(FMI2_DEFINE_UNSUPPORTED)

/* fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate, fmi2SerializedFMUstateSize,
   fmi2SerializeFMUstate, fmi2DeSerializeFMUstate */
FMI_DEFINE_NO_FMU_STATE(fmi2, fmi2Component, fmi2_unsupported_call, FMUstate, DeSerialize, NO_FMU_STATE,
                        NO_SERIALIZATION)
