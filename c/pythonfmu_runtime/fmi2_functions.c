/* The FMI 2.0 Co-Simulation API over a pythonfmu Fmi2Slave.
 *
 * In step mode, Real inputs and outputs named by the slave's native_step_binding() live in
 * C buffers: fmi2SetReal / fmi2GetReal of them touch only C memory, and fmi2DoStep is one
 * Python call. Everything else (parameters, other types, slaves without a binding) goes
 * through the slave's own methods, as pythonfmu's binary does. A Python exception in a call
 * is logged with its text and returns fmi2Error; the instance can then still be freed. */
#define _GNU_SOURCE
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_instance.h"

const char *const slave_real_getter = "get_real";
const char *const slave_real_setter = "set_real";

static void log_to_host(void *context, int status, const char *category, const char *message) {
    Instance *instance = context;
    fmi2CallbackLogger logger = (fmi2CallbackLogger)instance->host_logger;
    if (logger) logger(instance->host_environment, instance->name, (fmi2Status)status, category, "%s", message);
}


/* file:///a/b%20c, file://localhost/a, file:/a or a plain path -> /a/b c (no trailing slash). */
static char *resource_folder(const char *location) {
    const char *path = location;
    if (strncmp(path, "file://localhost/", 17) == 0) path += 16;
    else if (strncmp(path, "file:///", 8) == 0) path += 7;
    else if (strncmp(path, "file:/", 6) == 0) path += 5;
    char *folder = malloc(strlen(path) + 1);
    if (!folder) return NULL;
    size_t n = 0;
    for (const char *p = path; *p; p++) {
        if (p[0] == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            char hex[3] = {p[1], p[2], 0};
            folder[n++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            folder[n++] = *p;
        }
    }
    while (n > 1 && folder[n - 1] == '/') n--;
    folder[n] = '\0';
    return folder;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *instance = instance_new("fmi2Instantiate", instanceName, 2,
                                      functions ? functions->componentEnvironment : NULL,
                                      functions ? (void (*)(void))functions->logger : NULL, log_to_host,
                                      loggingOn == fmi2True);
    if (!instance) return NULL;
    char *resources = NULL;
    if (fmuType != fmi2CoSimulation) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi2Instantiate: this FMU supports Co-Simulation only");
    } else if (!fmuResourceLocation || !(resources = resource_folder(fmuResourceLocation))) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi2Instantiate: no resource location given");
    } else {
        return instance_start(instance, "fmi2Instantiate", resources, "guid", fmuGUID, visible == fmi2True,
                              "pythonfmu.fmi2slave", "Fmi2Slave");
    }
    instance_free(instance);
    return NULL;
}

/* fmi2FreeInstance, fmi2SetDebugLogging, fmi2ExitInitializationMode, fmi2Terminate, fmi2Reset */
RUNTIME_DEFINE_COMMON_CALLS(fmi2, fmi2Component)

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE("fmi2SetupExperiment", ALLOWED(SETUP_EXPERIMENT))
    if (instance_set_experiment(instance, "fmi2SetupExperiment", startTime, stopTimeDefined == fmi2True, stopTime) !=
        SLAVE_OK)
        return fmi2Error;
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, "fmi2SetupExperiment", &gil) != 0) return FINISH(SLAVE_ERROR, 0);
    PyObject *args = py.PyTuple_New(3);
    if (args) {
        py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(startTime));
        if (stopTimeDefined) {
            py.PyTuple_SetItem(args, 1, py.PyFloat_FromDouble(stopTime));
        } else {
            py.Py_IncRef(py.none);
            py.PyTuple_SetItem(args, 1, py.none);
        }
        if (toleranceDefined) {
            py.PyTuple_SetItem(args, 2, py.PyFloat_FromDouble(tolerance));
        } else {
            py.Py_IncRef(py.none);
            py.PyTuple_SetItem(args, 2, py.none);
        }
    }
    PyObject *result = args ? slave_call(&instance->slave, "fmi2SetupExperiment", "setup_experiment", args) : NULL;
    python_release(result);
    slave_leave(gil);
    return FINISH(result ? SLAVE_OK : SLAVE_ERROR, INSTANTIATED);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE("fmi2EnterInitializationMode", ALLOWED(ENTER_INITIALIZATION))
    return FINISH(slave_call_simple(&instance->slave, "fmi2EnterInitializationMode", "enter_initialization_mode", NULL),
                  INITIALIZATION_MODE);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    INSTANCE("fmi2DoStep", ALLOWED(DO_STEP))
    if (instance_check_step(instance, "fmi2DoStep", currentCommunicationPoint, communicationStepSize) != SLAVE_OK)
        return fmi2Error;
    int status;
    if (instance->slave.step) {
        status = slave_step(&instance->slave, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
    } else {
        PyGILStateToken gil;
        if (slave_enter(&instance->slave, "fmi2DoStep", &gil) != 0) return FINISH(SLAVE_ERROR, 0);
        PyObject *args = instance_step_arguments(currentCommunicationPoint, communicationStepSize);
        PyObject *result = args ? slave_call(&instance->slave, "fmi2DoStep", "do_step", args) : NULL;
        int accepted = result ? py.PyObject_IsTrue(result) : -1;
        if (result && accepted < 0) slave_report_exception(&instance->slave, "fmi2DoStep");
        python_release(result);
        slave_leave(gil);
        status = accepted < 0 ? SLAVE_ERROR : accepted ? SLAVE_OK : SLAVE_DISCARD;
    }
    instance_stepped(instance, status, currentCommunicationPoint, communicationStepSize);
    return FINISH(status, instance->state);
}

/* fmi2DoStep never returns fmi2Pending: there is never a step to cancel (an illegal call). */
fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE("fmi2CancelStep", ALLOWED(CANCEL_STEP))
    return fmi2OK;
}

