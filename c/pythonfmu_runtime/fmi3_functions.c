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
#include "fmi3_unsupported.h"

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

/* ---- what pythonfmu3 slaves do not provide (the list shared with the compiled blocks:
   c/fmu/fmi3_unsupported.h) ------------------------------------------------------------- */

static fmi3Status fmi3_unsupported_call(fmi3Instance c, const char *function, const char *why) {
    INSTANCE(function, ANY_STATE)
    slave_log(&instance->slave, SLAVE_ERROR, "%s is not supported: %s", function, why);
    return fmi3Error;
}

static fmi3Instance fmi3_refuse_instantiation(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                                              const char *function) {
    (void)function;
    if (logMessage) logMessage(environment, fmi3Error, "logStatusError", "this FMU is Co-Simulation only");
    return NULL;
}

#define CO_SIMULATION_ONLY "this FMU is Co-Simulation only"
#define NO_EVENT_MODE "it has no event mode and no clocks"
#define FMI3_WHY_EVENT_MODE NO_EVENT_MODE
#define FMI3_WHY_STEP_MODE NO_EVENT_MODE
#define FMI3_WHY_CLOCKS NO_EVENT_MODE
#define FMI3_WHY_CONFIGURATION "it has no structural parameters"
#define FMI3_WHY_MODEL_EXCHANGE CO_SIMULATION_ONLY
#define FMI3_WHY_PARTITION CO_SIMULATION_ONLY
#define FMI3_WHY_OUTPUT_DERIVATIVES "maxOutputDerivativeOrder is 0"
#define FMI3_WHY_DIRECTIONAL "providesDirectionalDerivatives is false"
#define FMI3_WHY_ADJOINT "providesAdjointDerivatives is false"

FMI3_DEFINE_REFUSED_INSTANTIATIONS
FMI3_UNSUPPORTED_FUNCTIONS(FMI3_DEFINE_UNSUPPORTED)

FMI3_DEFINE_UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "the model description lists the dependencies",
                        (fmi3Instance instance, fmi3ValueReference dependent, size_t *nDependencies),
                        (void)dependent, (void)nDependencies)
FMI3_DEFINE_UNSUPPORTED(fmi3GetVariableDependencies, "the model description lists the dependencies",
                        (fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                         fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                         fmi3DependencyKind dependencyKinds[], size_t nDependencies),
                        (void)dependent, (void)elementIndicesOfDependent, (void)independents,
                        (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies)
FMI3_DEFINE_UNSUPPORTED(fmi3GetClock, NO_EVENT_MODE,
                        (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]),
                        (void)vr, (void)nvr, (void)values)
FMI3_DEFINE_UNSUPPORTED(fmi3SetClock, NO_EVENT_MODE,
                        (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]),
                        (void)vr, (void)nvr, (void)values)
