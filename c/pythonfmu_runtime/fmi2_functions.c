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
    if (instance->callbacks.logger) {
        instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name, (fmi2Status)status,
                                   category, "%s", message);
    }
}

static const char *state_name(State state) {
    switch (state) {
    case INSTANTIATED: return "Instantiated";
    case INITIALIZATION_MODE: return "InitializationMode";
    case STEP_COMPLETE: return "StepComplete";
    case STEP_FAILED: return "StepFailed";
    case TERMINATED: return "Terminated";
    default: return "Error";
    }
}

int fmi2_allowed(Instance *instance, const char *function, unsigned states) {
    if (instance->state & states) return 1;
    slave_log(&instance->slave, SLAVE_ERROR, "%s is not allowed in state %s", function, state_name(instance->state));
    return 0;
}

fmi2Status fmi2_finish(Instance *instance, int status, State next) {
    if (status == SLAVE_OK || status == SLAVE_WARNING) {
        instance->state = next;
    } else if (status >= SLAVE_ERROR) {
        instance->state = ERROR_STATE;
    }
    return (fmi2Status)status;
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

void fmi2_release_strings(Instance *instance) {
    for (size_t i = 0; i < instance->string_count; i++) free(instance->strings[i]);
    free(instance->strings);
    instance->strings = NULL;
    instance->string_count = 0;
}

static void free_instance(Instance *instance) {
    slave_destroy(&instance->slave);
    fmi2_release_strings(instance);
    free(instance->name);
    free(instance);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *instance = calloc(1, sizeof *instance);
    if (!instance) return NULL;
    instance->name = strdup(instanceName ? instanceName : "");
    if (functions) instance->callbacks = *functions;
    instance->slave.log = log_to_host;
    instance->slave.log_context = instance;
    instance->slave.logging_on = loggingOn == fmi2True;
    instance->last_successful_time = 0.0;
    char reason[1024];
    char *resources = NULL;
    if (!instance->name) goto fail;
    if (fmuType != fmi2CoSimulation) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi2Instantiate: this FMU supports Co-Simulation only");
        goto fail;
    }
    if (!fmuResourceLocation || !(resources = resource_folder(fmuResourceLocation))) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi2Instantiate: no resource location given");
        goto fail;
    }
    if (slave_check_token(&instance->slave, "fmi2Instantiate", resources, "guid", fmuGUID) != 0) goto fail;
    if (python_attach(reason, sizeof reason) != 0) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi2Instantiate: %s", reason);
        goto fail;
    }
    if (slave_create(&instance->slave, "fmi2Instantiate", resources, instance->name, visible == fmi2True,
                     "pythonfmu.fmi2slave", "Fmi2Slave") != 0)
        goto fail;
    free(resources);
    instance->state = INSTANTIATED;
    return instance;
fail:
    free(resources);
    free_instance(instance);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c) free_instance((Instance *)c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    INSTANCE("fmi2SetDebugLogging", ANY_STATE)
    instance->slave.logging_on = loggingOn == fmi2True;
    return fmi2OK;
}

/* slave.<method>(*args) as one FMI call. */
static fmi2Status simple_call(Instance *instance, const char *function, const char *method, PyObject *args,
                              State next) {
    return fmi2_finish(instance, slave_call_simple(&instance->slave, function, method, args), next);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE("fmi2SetupExperiment", INSTANTIATED)
    instance->last_successful_time = startTime;
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, "fmi2SetupExperiment", &gil) != 0) return fmi2_finish(instance, SLAVE_ERROR, 0);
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
    return fmi2_finish(instance, result ? SLAVE_OK : SLAVE_ERROR, INSTANTIATED);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE("fmi2EnterInitializationMode", INSTANTIATED)
    return simple_call(instance, "fmi2EnterInitializationMode", "enter_initialization_mode", NULL,
                       INITIALIZATION_MODE);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE("fmi2ExitInitializationMode", INITIALIZATION_MODE)
    int status = slave_call_simple(&instance->slave, "fmi2ExitInitializationMode", "exit_initialization_mode", NULL);
    if (status == SLAVE_OK) status = slave_bind(&instance->slave, "fmi2ExitInitializationMode");
    return fmi2_finish(instance, status, STEP_COMPLETE);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    INSTANCE("fmi2DoStep", STEP_COMPLETE)
    int status;
    if (instance->slave.step) {
        status = slave_step(&instance->slave, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
    } else {
        PyGILStateToken gil;
        if (slave_enter(&instance->slave, "fmi2DoStep", &gil) != 0) return fmi2_finish(instance, SLAVE_ERROR, 0);
        PyObject *args = py.PyTuple_New(2);
        if (args) {
            py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(currentCommunicationPoint));
            py.PyTuple_SetItem(args, 1, py.PyFloat_FromDouble(communicationStepSize));
        }
        PyObject *result = args ? slave_call(&instance->slave, "fmi2DoStep", "do_step", args) : NULL;
        int accepted = result ? py.PyObject_IsTrue(result) : -1;
        if (result && accepted < 0) slave_report_exception(&instance->slave, "fmi2DoStep");
        python_release(result);
        slave_leave(gil);
        status = accepted < 0 ? SLAVE_ERROR : accepted ? SLAVE_OK : SLAVE_DISCARD;
    }
    if (status == SLAVE_OK) {
        instance->last_successful_time = currentCommunicationPoint + communicationStepSize;
    } else if (status == SLAVE_DISCARD) {
        instance->state = STEP_FAILED;
    }
    return fmi2_finish(instance, status, STEP_COMPLETE);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE("fmi2CancelStep", ANY_STATE)
    slave_log(&instance->slave, SLAVE_ERROR, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending here");
    return fmi2Error;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE("fmi2Terminate", STEP_COMPLETE | STEP_FAILED | ERROR_STATE)
    return simple_call(instance, "fmi2Terminate", "terminate", NULL, TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE("fmi2Reset", ANY_STATE)
    instance->last_successful_time = 0.0;
    return fmi2_finish(instance, slave_recreate(&instance->slave, "fmi2Reset"), INSTANTIATED);
}
