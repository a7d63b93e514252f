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
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)instance->host_logger;
    if (logger) logger(instance->host_environment, (fmi3Status)status, category, message);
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
    Instance *instance = instance_new("fmi3InstantiateCoSimulation", instanceName, 3, instanceEnvironment,
                                      (void (*)(void))logMessage, log_to_host, loggingOn);
    if (!instance) return NULL;
    char *resources = NULL;
    if (eventModeUsed) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi3InstantiateCoSimulation: event mode is not supported "
                  "(hasEventMode is false)");
    } else if (!resourcePath || !(resources = strdup(resourcePath))) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi3InstantiateCoSimulation: no resource path given");
    } else {
        for (size_t n = strlen(resources); n > 1 && resources[n - 1] == '/'; n--) resources[n - 1] = '\0';
        return instance_start(instance, "fmi3InstantiateCoSimulation", resources, "instantiationToken",
                              instantiationToken, visible, "pythonfmu3.fmi3slave", "Fmi3Slave");
    }
    instance_free(instance);
    return NULL;
}

/* fmi3FreeInstance, fmi3SetDebugLogging, fmi3ExitInitializationMode, fmi3Terminate, fmi3Reset */
RUNTIME_DEFINE_COMMON_CALLS(fmi3, fmi3Instance)

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    /* as pythonfmu3's binary: the Python API has no place for the experiment here; the
       runtime checks the steps against it */
    (void)toleranceDefined, (void)tolerance;
    INSTANCE("fmi3EnterInitializationMode", ALLOWED(ENTER_INITIALIZATION))
    if (instance_set_experiment(instance, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime) !=
        SLAVE_OK)
        return fmi3Error;
    return FINISH(slave_call_simple(&instance->slave, "fmi3EnterInitializationMode", "enter_initialization_mode", NULL),
                  INITIALIZATION_MODE);
}

/* do_step through the slave (no fast path): the status and terminateSimulation of its result. */
static int plain_step(Instance *instance, double time, double step_size, fmi3Boolean *terminate) {
    static const char function[] = "fmi3DoStep";
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *args = instance_step_arguments(time, step_size);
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
    INSTANCE("fmi3DoStep", ALLOWED(DO_STEP))
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        char message[128];
        snprintf(message, sizeof message, "fmi3DoStep: argument %s is NULL",
                 !eventHandlingNeeded   ? "eventHandlingNeeded"
                 : !terminateSimulation ? "terminateSimulation"
                 : !earlyReturn         ? "earlyReturn"
                                        : "lastSuccessfulTime");
        return (fmi3Status)instance_fail(instance, message);
    }
    if (instance_check_step(instance, "fmi3DoStep", currentCommunicationPoint, communicationStepSize) != SLAVE_OK)
        return fmi3Error;
    /* the fast path's refused step is a block that cannot go on (fmi_contract.h, choice 1) */
    fmi3Boolean terminate = false;
    int status = instance->slave.step
        ? slave_step(&instance->slave, "fmi3DoStep", currentCommunicationPoint, communicationStepSize)
        : plain_step(instance, currentCommunicationPoint, communicationStepSize, &terminate);
    instance_stepped(instance, status, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = false;
    *terminateSimulation = terminate || status == SLAVE_DISCARD;
    *earlyReturn = false;
    *lastSuccessfulTime = instance->last_successful_time;
    return FINISH(status, instance->state);
}

/* ---- what pythonfmu3 slaves do not provide (the list shared with the compiled blocks:
   c/fmu/fmi3_unsupported.h) ------------------------------------------------------------- */

static fmi3Status fmi3_unsupported_call(fmi3Instance c, const char *function, const char *why) {
    INSTANCE(function, ANY_STATE)
    char message[256];
    snprintf(message, sizeof message, "%s is not supported: %s", function, why);
    return (fmi3Status)instance_fail(instance, message); /* an Error, as every other one (fmi_contract.h) */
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
FMI3_DEFINE_REFUSED_MODEL_EXCHANGE_INSTANTIATION
FMI3_UNSUPPORTED_FUNCTIONS(FMI3_DEFINE_UNSUPPORTED)
FMI3_MODEL_EXCHANGE_FUNCTIONS(FMI3_DEFINE_UNSUPPORTED)

FMI3_DEFINE_UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "the model description lists the dependencies",
                        (fmi3Instance instance, fmi3ValueReference dependent, size_t *nDependencies),
                        (void)dependent, (void)nDependencies)
FMI3_DEFINE_UNSUPPORTED(fmi3GetVariableDependencies, "the model description lists the dependencies",
                        (fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                         fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                         fmi3DependencyKind dependencyKinds[], size_t nDependencies),
                        (void)dependent, (void)elementIndicesOfDependent, (void)independents,
                        (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies)
