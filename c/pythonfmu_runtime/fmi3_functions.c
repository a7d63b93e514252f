/* The FMI 3.0 Co-Simulation API over a pythonfmu3 Fmi3Slave.
 *
 * The Python side is called as pythonfmu3's own binary calls it (enter/exit_initialization_mode,
 * do_step -> Fmi3StepResult, get_/set_float64, ...), with the fast step path of slave.h for
 * scalar Float64 inputs and outputs. A Python exception is logged with its text and returns
 * fmi3Error; the instance can then still be freed. Model Exchange, Scheduled Execution, event
 * mode, clocks and the types pythonfmu3 slaves do not have return fmi3Error. */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3_instance.h"

const char *const slave_real_getter = "get_float64";
const char *const slave_real_setter = "set_float64";

static void log_to_host(void *context, int status, const char *category, const char *message) {
    Instance *instance = context;
    if (instance->log_message) instance->log_message(instance->environment, (fmi3Status)status, category, message);
}

static const char *state_name(State state) {
    switch (state) {
    case INSTANTIATED: return "Instantiated";
    case INITIALIZATION_MODE: return "InitializationMode";
    case STEP_MODE: return "StepMode";
    case STEP_DISCARDED: return "StepMode (after a discarded step)";
    case TERMINATED: return "Terminated";
    default: return "Error";
    }
}

int fmi3_allowed(Instance *instance, const char *function, unsigned states) {
    if (instance->state & states) return 1;
    slave_log(&instance->slave, SLAVE_ERROR, "%s is not allowed in state %s", function, state_name(instance->state));
    return 0;
}

fmi3Status fmi3_finish(Instance *instance, int status, State next) {
    if (status == SLAVE_OK || status == SLAVE_WARNING) {
        instance->state = next;
    } else if (status >= SLAVE_ERROR) {
        instance->state = ERROR_STATE;
    }
    return (fmi3Status)status;
}

void fmi3_release_strings(Instance *instance) {
    for (size_t i = 0; i < instance->string_count; i++) free(instance->strings[i]);
    free(instance->strings);
    instance->strings = NULL;
    instance->string_count = 0;
}

static void free_instance(Instance *instance) {
    slave_destroy(&instance->slave);
    fmi3_release_strings(instance);
    free(instance->name);
    free(instance);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables, (void)intermediateUpdate;
    Instance *instance = calloc(1, sizeof *instance);
    if (!instance) return NULL;
    instance->name = strdup(instanceName ? instanceName : "");
    instance->environment = instanceEnvironment;
    instance->log_message = logMessage;
    instance->slave.log = log_to_host;
    instance->slave.log_context = instance;
    instance->slave.logging_on = loggingOn;
    char reason[1024];
    char *resources = NULL;
    if (!instance->name) goto fail;
    if (eventModeUsed) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi3InstantiateCoSimulation: event mode is not supported "
                  "(hasEventMode is false)");
        goto fail;
    }
    if (!resourcePath || !(resources = strdup(resourcePath))) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi3InstantiateCoSimulation: no resource path given");
        goto fail;
    }
    for (size_t n = strlen(resources); n > 1 && resources[n - 1] == '/'; n--) resources[n - 1] = '\0';
    if (slave_check_token(&instance->slave, "fmi3InstantiateCoSimulation", resources, "instantiationToken",
                          instantiationToken) != 0)
        goto fail;
    if (python_attach(reason, sizeof reason) != 0) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi3InstantiateCoSimulation: %s", reason);
        goto fail;
    }
    if (slave_create(&instance->slave, "fmi3InstantiateCoSimulation", resources, instance->name, visible,
                     "pythonfmu3.fmi3slave", "Fmi3Slave") != 0)
        goto fail;
    free(resources);
    instance->state = INSTANTIATED;
    return instance;
fail:
    free(resources);
    free_instance(instance);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU is Co-Simulation only");
    (void)instanceName;
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU is Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (c) free_instance((Instance *)c);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories, (void)categories;
    INSTANCE("fmi3SetDebugLogging", ANY_STATE)
    instance->slave.logging_on = loggingOn;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    /* as pythonfmu3's binary: the Python API has no place for the experiment here */
    (void)toleranceDefined, (void)tolerance, (void)startTime, (void)stopTimeDefined, (void)stopTime;
    INSTANCE("fmi3EnterInitializationMode", INSTANTIATED)
    int status = slave_call_simple(&instance->slave, "fmi3EnterInitializationMode", "enter_initialization_mode", NULL);
    return fmi3_finish(instance, status, INITIALIZATION_MODE);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    INSTANCE("fmi3ExitInitializationMode", INITIALIZATION_MODE)
    int status = slave_call_simple(&instance->slave, "fmi3ExitInitializationMode", "exit_initialization_mode", NULL);
    if (status == SLAVE_OK) status = slave_bind(&instance->slave, "fmi3ExitInitializationMode");
    return fmi3_finish(instance, status, STEP_MODE);
}

/* do_step through the slave (no fast path): the status and terminateSimulation of its result. */
static int plain_step(Instance *instance, double time, double step_size, fmi3Boolean *terminate) {
    static const char function[] = "fmi3DoStep";
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *args = py.PyTuple_New(2);
    if (args) {
        py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(time));
        py.PyTuple_SetItem(args, 1, py.PyFloat_FromDouble(step_size));
    }
    PyObject *result = args ? slave_call(&instance->slave, function, "do_step", args) : NULL;
    int status = SLAVE_ERROR;
    if (result) {
        PyObject *code = py.PyObject_GetAttrString(result, "status");
        if (code) {
            long value = py.PyLong_AsLong(code);
            status = value >= SLAVE_OK && value <= SLAVE_FATAL ? (int)value : SLAVE_ERROR;
            python_release(code);
            PyObject *stop = py.PyObject_GetAttrString(result, "terminateSimulation");
            *terminate = stop && py.PyObject_IsTrue(stop) == 1;
            python_release(stop);
        } else {
            py.PyErr_Clear();
            int truth = py.PyObject_IsTrue(result);
            status = truth < 0 ? SLAVE_ERROR : truth ? SLAVE_OK : SLAVE_DISCARD;
        }
        if (py.PyErr_Occurred()) {
            slave_report_exception(&instance->slave, function);
            status = SLAVE_ERROR;
        }
        python_release(result);
    }
    slave_leave(gil);
    return status;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    INSTANCE("fmi3DoStep", STEP_MODE)
    fmi3Boolean terminate = false;
    int status = instance->slave.step
        ? slave_step(&instance->slave, "fmi3DoStep", currentCommunicationPoint, communicationStepSize)
        : plain_step(instance, currentCommunicationPoint, communicationStepSize, &terminate);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = terminate;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) {
        *lastSuccessfulTime = status <= SLAVE_WARNING ? currentCommunicationPoint + communicationStepSize
                                                      : currentCommunicationPoint;
    }
    if (status == SLAVE_DISCARD) instance->state = STEP_DISCARDED;
    return fmi3_finish(instance, status, STEP_MODE);
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    INSTANCE("fmi3Terminate", STEP_MODE | STEP_DISCARDED | ERROR_STATE)
    return fmi3_finish(instance, slave_call_simple(&instance->slave, "fmi3Terminate", "terminate", NULL), TERMINATED);
}

fmi3Status fmi3Reset(fmi3Instance c) {
    INSTANCE("fmi3Reset", ANY_STATE)
    return fmi3_finish(instance, slave_recreate(&instance->slave, "fmi3Reset"), INSTANTIATED);
}

/* ---- what pythonfmu3 slaves do not provide ------------------------------------------------ */

static fmi3Status unsupported(fmi3Instance c, const char *function, const char *why) {
    INSTANCE(function, ANY_STATE)
    slave_log(&instance->slave, SLAVE_ERROR, "%s is not supported: %s", function, why);
    return fmi3Error;
}

#define CO_SIMULATION_ONLY "this FMU is Co-Simulation only"
#define NO_EVENT_MODE "it has no event mode and no clocks"
#define UNSUPPORTED(name, why, params, ...)            \
    fmi3Status name params {                           \
        (void)0, __VA_ARGS__;                          \
        return unsupported(c, #name, why);             \
    }

UNSUPPORTED(fmi3EnterEventMode, NO_EVENT_MODE, (fmi3Instance c), (void)0)
UNSUPPORTED(fmi3EnterStepMode, NO_EVENT_MODE, (fmi3Instance c), (void)0)
UNSUPPORTED(fmi3EnterConfigurationMode, "it has no structural parameters", (fmi3Instance c), (void)0)
UNSUPPORTED(fmi3ExitConfigurationMode, "it has no structural parameters", (fmi3Instance c), (void)0)
UNSUPPORTED(fmi3EvaluateDiscreteStates, NO_EVENT_MODE, (fmi3Instance c), (void)0)
UNSUPPORTED(fmi3UpdateDiscreteStates, NO_EVENT_MODE,
            (fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d, fmi3Boolean *e, fmi3Boolean *f,
             fmi3Float64 *g), (void)a, (void)b, (void)d, (void)e, (void)f, (void)g)
UNSUPPORTED(fmi3EnterContinuousTimeMode, CO_SIMULATION_ONLY, (fmi3Instance c), (void)0)
UNSUPPORTED(fmi3CompletedIntegratorStep, CO_SIMULATION_ONLY,
            (fmi3Instance c, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d), (void)a, (void)b, (void)d)
UNSUPPORTED(fmi3SetTime, CO_SIMULATION_ONLY, (fmi3Instance c, fmi3Float64 a), (void)a)
UNSUPPORTED(fmi3SetContinuousStates, CO_SIMULATION_ONLY, (fmi3Instance c, const fmi3Float64 a[], size_t b),
            (void)a, (void)b)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, CO_SIMULATION_ONLY, (fmi3Instance c, fmi3Float64 a[], size_t b),
            (void)a, (void)b)
UNSUPPORTED(fmi3GetEventIndicators, CO_SIMULATION_ONLY, (fmi3Instance c, fmi3Float64 a[], size_t b), (void)a,
            (void)b)
UNSUPPORTED(fmi3GetContinuousStates, CO_SIMULATION_ONLY, (fmi3Instance c, fmi3Float64 a[], size_t b), (void)a,
            (void)b)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, CO_SIMULATION_ONLY, (fmi3Instance c, fmi3Float64 a[], size_t b),
            (void)a, (void)b)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, CO_SIMULATION_ONLY, (fmi3Instance c, size_t *a), (void)a)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, CO_SIMULATION_ONLY, (fmi3Instance c, size_t *a), (void)a)
UNSUPPORTED(fmi3ActivateModelPartition, CO_SIMULATION_ONLY, (fmi3Instance c, fmi3ValueReference a, fmi3Float64 b),
            (void)a, (void)b)
UNSUPPORTED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder is 0",
            (fmi3Instance c, const fmi3ValueReference a[], size_t b, const fmi3Int32 d[], fmi3Float64 e[], size_t f),
            (void)a, (void)b, (void)d, (void)e, (void)f)
UNSUPPORTED(fmi3GetDirectionalDerivative, "providesDirectionalDerivatives is false",
            (fmi3Instance c, const fmi3ValueReference a[], size_t b, const fmi3ValueReference d[], size_t e,
             const fmi3Float64 f[], size_t g, fmi3Float64 h[], size_t i),
            (void)a, (void)b, (void)d, (void)e, (void)f, (void)g, (void)h, (void)i)
UNSUPPORTED(fmi3GetAdjointDerivative, "providesAdjointDerivatives is false",
            (fmi3Instance c, const fmi3ValueReference a[], size_t b, const fmi3ValueReference d[], size_t e,
             const fmi3Float64 f[], size_t g, fmi3Float64 h[], size_t i),
            (void)a, (void)b, (void)d, (void)e, (void)f, (void)g, (void)h, (void)i)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "the model description lists the dependencies",
            (fmi3Instance c, fmi3ValueReference a, size_t *b), (void)a, (void)b)
UNSUPPORTED(fmi3GetVariableDependencies, "the model description lists the dependencies",
            (fmi3Instance c, fmi3ValueReference a, size_t b[], fmi3ValueReference d[], size_t e[],
             fmi3DependencyKind f[], size_t g), (void)a, (void)b, (void)d, (void)e, (void)f, (void)g)
UNSUPPORTED(fmi3GetIntervalDecimal, NO_EVENT_MODE,
            (fmi3Instance c, const fmi3ValueReference a[], size_t b, fmi3Float64 d[], fmi3IntervalQualifier e[]),
            (void)a, (void)b, (void)d, (void)e)
UNSUPPORTED(fmi3GetIntervalFraction, NO_EVENT_MODE,
            (fmi3Instance c, const fmi3ValueReference a[], size_t b, fmi3UInt64 d[], fmi3UInt64 e[],
             fmi3IntervalQualifier f[]), (void)a, (void)b, (void)d, (void)e, (void)f)
UNSUPPORTED(fmi3GetShiftDecimal, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            fmi3Float64 d[]), (void)a, (void)b, (void)d)
UNSUPPORTED(fmi3GetShiftFraction, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            fmi3UInt64 d[], fmi3UInt64 e[]), (void)a, (void)b, (void)d, (void)e)
UNSUPPORTED(fmi3SetIntervalDecimal, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            const fmi3Float64 d[]), (void)a, (void)b, (void)d)
UNSUPPORTED(fmi3SetIntervalFraction, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            const fmi3UInt64 d[], const fmi3UInt64 e[]), (void)a, (void)b, (void)d, (void)e)
UNSUPPORTED(fmi3SetShiftDecimal, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            const fmi3Float64 d[]), (void)a, (void)b, (void)d)
UNSUPPORTED(fmi3SetShiftFraction, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            const fmi3UInt64 d[], const fmi3UInt64 e[]), (void)a, (void)b, (void)d, (void)e)
UNSUPPORTED(fmi3GetClock, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b, fmi3Clock d[]),
            (void)a, (void)b, (void)d)
UNSUPPORTED(fmi3SetClock, NO_EVENT_MODE, (fmi3Instance c, const fmi3ValueReference a[], size_t b,
            const fmi3Clock d[]), (void)a, (void)b, (void)d)
