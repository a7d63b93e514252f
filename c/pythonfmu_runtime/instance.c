/* The instance of both FMI versions: creation, the state machine's checks, release. */
#define _GNU_SOURCE
#include "instance.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

Instance *instance_new(const char *function, const char *name, int fmi_version, void *host_environment,
                       void (*host_logger)(void), SlaveLogFunction log, int logging_on) {
    char reason[160];
    Instance *instance = calloc(1, sizeof *instance);
    if (!instance) return NULL;
    instance->name = strdup(name ? name : "");
    instance->fmi_version = fmi_version;
    instance->host_environment = host_environment;
    instance->host_logger = host_logger;
    instance->slave.log = log;
    instance->slave.log_context = instance;
    instance->slave.logging_on = logging_on;
    if (instance->name && !contract_check_instance_name(name, reason, sizeof reason)) {
        slave_log(&instance->slave, SLAVE_ERROR, "%s: %s", function, reason); /* as the compiled blocks refuse it */
        free(instance->name);
        instance->name = NULL;
    }
    if (!instance->name) {
        instance_free(instance);
        return NULL;
    }
    return instance;
}

Instance *instance_start(Instance *instance, const char *function, char *resources, const char *token_attribute,
                         const char *token, int visible, const char *base_module, const char *base_class) {
    char reason[1024];
    int status = slave_check_token(&instance->slave, function, resources, token_attribute, token);
    if (status == 0 && python_attach(reason, sizeof reason) != 0) {
        slave_log(&instance->slave, SLAVE_ERROR, "%s: %s", function, reason);
        status = -1;
    }
    if (status == 0) {
        status = slave_create(&instance->slave, function, resources, instance->name, visible, base_module, base_class);
    }
    free(resources);
    if (status != 0) {
        instance_free(instance);
        return NULL;
    }
    instance->state = INSTANTIATED;
    return instance;
}

void instance_release_strings(Instance *instance) {
    for (size_t i = 0; i < instance->string_count; i++) free(instance->strings[i]);
    free(instance->strings);
    instance->strings = NULL;
    instance->string_count = 0;
}

void instance_free(Instance *instance) {
    slave_destroy(&instance->slave);
    instance_release_strings(instance);
    free(instance->name);
    free(instance);
}

int instance_allowed(Instance *instance, const char *function, unsigned states) {
    char message[256];
    if (instance->state & states) return 1;
    /* the contract's wording and consequence (c/fmu/fmi_contract.h, choice 3) */
    snprintf(message, sizeof message, "%s: illegal call in state %s", function,
             contract_state_name(instance->fmi_version, instance->state));
    instance_fail(instance, message);
    return 0;
}

int instance_set_debug_logging(Instance *instance, const char *function, int logging_on, size_t n,
                               const char *const categories[]) {
    char message[256];
    if (!contract_check_log_categories(function, n, categories, message, sizeof message))
        return instance_fail(instance, message);
    for (size_t k = 0; k < n; k++) {
        if (contract_log_category(categories[k]) == CONTRACT_LOG_CATEGORY_COUNT - 1) n = 0; /* logAll */
    }
    if (n == 0) instance->slave.logging_on = logging_on;
    return SLAVE_OK;
}

int instance_fail(Instance *instance, const char *message) {
    slave_log(&instance->slave, SLAVE_ERROR, "%s", message);
    instance->state = ERROR_STATE;
    return SLAVE_ERROR;
}

int instance_check_arrays(Instance *instance, const char *function, size_t n, const void *vr, const void *values) {
    char message[256];
    if (contract_check_arrays(function, n, vr, values, instance->fmi_version == 2 ? "nvr" : "nValueReferences",
                              message, sizeof message))
        return 1;
    instance_fail(instance, message);
    return 0;
}

int instance_set_experiment(Instance *instance, const char *function, double start, int stop_defined, double stop) {
    char message[256];
    if (!contract_check_experiment(function, start, stop_defined, stop, message, sizeof message))
        return instance_fail(instance, message);
    instance->start_time = instance->time = instance->last_successful_time = start;
    instance->stop_defined = stop_defined;
    instance->stop_time = stop;
    return SLAVE_OK;
}

int instance_check_step(Instance *instance, const char *function, double time, double step_size) {
    char message[512];
    if (contract_check_step(function, instance->time, time, step_size, instance->stop_defined, instance->stop_time,
                            message, sizeof message))
        return SLAVE_OK;
    return instance_fail(instance, message);
}

void instance_stepped(Instance *instance, int status, double time, double step_size) {
    if (status == SLAVE_OK || status == SLAVE_WARNING) {
        instance->time = instance->last_successful_time = time + step_size;
    } else if (status == SLAVE_DISCARD) {
        instance->state = STEP_DISCARDED;
    }
}

int instance_finish(Instance *instance, int status, State next) {
    if (status == SLAVE_OK || status == SLAVE_WARNING) {
        instance->state = next;
    } else if (status >= SLAVE_ERROR) {
        instance->state = ERROR_STATE;
    }
    return status;
}

int instance_exit_initialization(Instance *instance, const char *function) {
    int status = slave_call_simple(&instance->slave, function, "exit_initialization_mode", NULL);
    if (status == SLAVE_OK) status = slave_bind(&instance->slave, function);
    instance->time = instance->last_successful_time = instance->start_time;
    return status;
}

PyObject *instance_step_arguments(double time, double step_size) {
    PyObject *args = py.PyTuple_New(2);
    if (args) {
        py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(time));
        py.PyTuple_SetItem(args, 1, py.PyFloat_FromDouble(step_size));
    }
    return args;
}
