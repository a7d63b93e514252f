/* The instance of both FMI versions: creation, the state machine's checks, release. */
#define _GNU_SOURCE
#include "instance.h"

#include <stdlib.h>
#include <string.h>

Instance *instance_new(const char *name, const char *const state_names[STATE_COUNT], void *host_environment,
                       void (*host_logger)(void), SlaveLogFunction log, int logging_on) {
    Instance *instance = calloc(1, sizeof *instance);
    if (!instance) return NULL;
    instance->name = strdup(name ? name : "");
    instance->state_names = state_names;
    instance->host_environment = host_environment;
    instance->host_logger = host_logger;
    instance->slave.log = log;
    instance->slave.log_context = instance;
    instance->slave.logging_on = logging_on;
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

static const char *state_name(const Instance *instance) {
    for (int bit = 0; bit < STATE_COUNT - 1; bit++) {
        if (instance->state == (State)(1 << bit)) return instance->state_names[bit];
    }
    return instance->state_names[STATE_COUNT - 1]; /* Error */
}

int instance_allowed(Instance *instance, const char *function, unsigned states) {
    if (instance->state & states) return 1;
    slave_log(&instance->slave, SLAVE_ERROR, "%s is not allowed in state %s", function, state_name(instance));
    return 0;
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
