/* The fast step path: after initialisation the slave's Real inputs and outputs named by its
 * native_step_binding() live in C buffers, and a step is one Python call (README.md).
 *
 * Binding, a sequence of 3 or 6 items:
 *   (input_vrs, output_vrs, step)       step(time, step_size, inputs) -> tuple of the
 *                                       outputs, or None if the slave refused the step;
 *   (input_vrs, output_vrs, do_step, store, input_keys, output_keys)
 *                                       the runtime writes store[input_keys[i]] = input i,
 *                                       calls do_step(time, step_size) and reads
 *                                       store[output_keys[j]]; store is a dict. do_step
 *                                       returns True/False, or an object with a `status`
 *                                       (pythonfmu3's Fmi3StepResult). */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "slave.h"

static void release_keys(PyObject **keys, size_t n, int python_alive) {
    for (size_t i = 0; keys && python_alive && i < n; i++) python_release(keys[i]);
    free(keys);
}

void slave_drop_binding(Slave *slave, int python_alive) {
    if (python_alive) {
        python_release(slave->step);
        python_release(slave->store);
    }
    release_keys(slave->input_keys, slave->n_inputs, python_alive);
    release_keys(slave->output_keys, slave->n_outputs, python_alive);
    free(slave->input_vrs);
    free(slave->output_vrs);
    free(slave->inputs);
    free(slave->outputs);
    free(slave->slot_of_vr);
    slave->step = slave->store = NULL;
    slave->input_keys = slave->output_keys = NULL;
    slave->input_vrs = slave->output_vrs = NULL;
    slave->inputs = slave->outputs = NULL;
    slave->slot_of_vr = NULL;
    slave->n_inputs = slave->n_outputs = slave->slot_count = 0;
}

/* Values of n value references through the slave's Real getter into out. GIL held. */
static int get_through_slave(Slave *slave, const char *function, const uint32_t *vrs, size_t n, double *out) {
    if (!n) return 0;
    PyObject *args = py.PyTuple_New(1);
    if (!args) return -1;
    py.PyTuple_SetItem(args, 0, slave_vr_list(vrs, n));
    PyObject *result = slave_call(slave, function, slave_real_getter, args);
    PyObject *values = result ? py.PySequence_Tuple(result) : NULL;
    python_release(result);
    int status = values && py.PyTuple_Size(values) == (Py_ssize_t)n ? 0 : -1;
    for (size_t i = 0; status == 0 && i < n; i++) {
        out[i] = py.PyFloat_AsDouble(py.PyTuple_GetItem(values, (Py_ssize_t)i));
        if (py.PyErr_Occurred()) status = -1;
    }
    if (status != 0 && result) {
        if (py.PyErr_Occurred()) {
            slave_report_exception(slave, function);
        } else {
            slave_log(slave, SLAVE_ERROR, "%s: %s() did not return %zu numbers", function, slave_real_getter, n);
        }
    }
    python_release(values);
    return status;
}

static int read_vrs(PyObject *sequence, uint32_t **vrs, size_t *n) {
    PyObject *items = sequence ? py.PySequence_Tuple(sequence) : NULL;
    if (!items) return -1;
    *n = (size_t)py.PyTuple_Size(items);
    *vrs = calloc(*n ? *n : 1, sizeof **vrs);
    int status = *vrs ? 0 : -1;
    for (size_t i = 0; status == 0 && i < *n; i++) {
        unsigned long long vr = py.PyLong_AsUnsignedLongLong(py.PyTuple_GetItem(items, (Py_ssize_t)i));
        if (py.PyErr_Occurred() || vr > 0xFFFFFFFFull) status = -1;
        (*vrs)[i] = (uint32_t)vr;
    }
    python_release(items);
    return status;
}

static int read_keys(PyObject *sequence, size_t n, PyObject ***keys) {
    PyObject *items = sequence ? py.PySequence_Tuple(sequence) : NULL;
    if (!items || py.PyTuple_Size(items) != (Py_ssize_t)n) {
        python_release(items);
        return -1;
    }
    *keys = calloc(n ? n : 1, sizeof **keys);
    for (size_t i = 0; *keys && i < n; i++) {
        (*keys)[i] = py.PyTuple_GetItem(items, (Py_ssize_t)i);
        py.Py_IncRef((*keys)[i]);
    }
    python_release(items);
    return *keys ? 0 : -1;
}

static int fill_slots(Slave *slave, const char *function) {
    uint32_t largest = 0;
    for (size_t i = 0; i < slave->n_inputs; i++) largest = slave->input_vrs[i] > largest ? slave->input_vrs[i] : largest;
    for (size_t i = 0; i < slave->n_outputs; i++) largest = slave->output_vrs[i] > largest ? slave->output_vrs[i] : largest;
    slave->slot_count = (size_t)largest + 1;
    slave->slot_of_vr = calloc(slave->slot_count, sizeof *slave->slot_of_vr);
    slave->inputs = calloc(slave->n_inputs ? slave->n_inputs : 1, sizeof *slave->inputs);
    slave->outputs = calloc(slave->n_outputs ? slave->n_outputs : 1, sizeof *slave->outputs);
    if (!slave->slot_of_vr || !slave->inputs || !slave->outputs) {
        slave_log(slave, SLAVE_ERROR, "%s: out of memory", function);
        return -1;
    }
    for (size_t i = 0; i < slave->n_inputs + slave->n_outputs; i++) {
        int is_input = i < slave->n_inputs;
        uint32_t vr = is_input ? slave->input_vrs[i] : slave->output_vrs[i - slave->n_inputs];
        if (slave->slot_of_vr[vr]) {
            slave_log(slave, SLAVE_ERROR, "%s: native_step_binding() names value reference %u twice", function, vr);
            return -1;
        }
        slave->slot_of_vr[vr] = is_input ? (int32_t)(i + 1) : -(int32_t)(i - slave->n_inputs + 1);
    }
    return 0;
}

static int bind_locked(Slave *slave, const char *function, PyObject *binding) {
    Py_ssize_t size = py.PyTuple_Size(binding);
    if (size != 3 && size != 6) {
        slave_log(slave, SLAVE_ERROR, "%s: native_step_binding() must return 3 or 6 items (README.md), got %zd",
                  function, size);
        return -1;
    }
    if (read_vrs(py.PyTuple_GetItem(binding, 0), &slave->input_vrs, &slave->n_inputs) != 0 ||
        read_vrs(py.PyTuple_GetItem(binding, 1), &slave->output_vrs, &slave->n_outputs) != 0) {
        if (py.PyErr_Occurred()) slave_report_exception(slave, function);
        else slave_log(slave, SLAVE_ERROR, "%s: native_step_binding(): value references must be ints", function);
        return -1;
    }
    if (size == 6) {
        PyObject *store = py.PyTuple_GetItem(binding, 3);
        PyObject *empty = py.PyDict_New(); /* PyDict_SetItem writes into dicts (and subclasses) only */
        PyObject *dict_type = empty ? py.PyObject_GetAttrString(empty, "__class__") : NULL;
        int is_dict = store && dict_type && py.PyObject_IsInstance(store, dict_type) == 1;
        python_release(dict_type);
        python_release(empty);
        py.PyErr_Clear();
        if (!is_dict || read_keys(py.PyTuple_GetItem(binding, 4), slave->n_inputs, &slave->input_keys) != 0 ||
            read_keys(py.PyTuple_GetItem(binding, 5), slave->n_outputs, &slave->output_keys) != 0) {
            py.PyErr_Clear();
            slave_log(slave, SLAVE_ERROR, "%s: native_step_binding(): the store must be a dict and there must be one "
                      "key per input and output", function);
            return -1;
        }
        slave->store = store;
        py.Py_IncRef(store);
    }
    if (fill_slots(slave, function) != 0 ||
        get_through_slave(slave, function, slave->input_vrs, slave->n_inputs, slave->inputs) != 0 ||
        get_through_slave(slave, function, slave->output_vrs, slave->n_outputs, slave->outputs) != 0)
        return -1;
    slave->step = py.PyTuple_GetItem(binding, 2);
    py.Py_IncRef(slave->step);
    return 0;
}

int slave_bind(Slave *slave, const char *function) {
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return SLAVE_ERROR;
    slave_drop_binding(slave, 1);
    int status = SLAVE_OK;
    if (slave->slave && py.PyObject_HasAttrString(slave->slave, "native_step_binding") == 1) {
        PyObject *result = slave_call(slave, function, "native_step_binding", NULL);
        PyObject *binding = result ? py.PySequence_Tuple(result) : NULL;
        if (result && !binding) slave_report_exception(slave, function);
        python_release(result);
        if (!binding || bind_locked(slave, function, binding) != 0) {
            slave_drop_binding(slave, 1);
            status = SLAVE_ERROR;
        }
        python_release(binding);
    }
    slave_leave(gil);
    return status;
}

/* SLAVE_OK / SLAVE_DISCARD / ... from what do_step returned. GIL held. */
static int step_status(PyObject *result) {
    if (result == py.true_) return SLAVE_OK;
    if (result == py.false_) return SLAVE_DISCARD;
    PyObject *status = py.PyObject_GetAttrString(result, "status");
    if (!status) {
        py.PyErr_Clear();
        int truth = py.PyObject_IsTrue(result);
        return truth < 0 ? -1 : truth ? SLAVE_OK : SLAVE_DISCARD;
    }
    long value = py.PyLong_AsLong(status);
    python_release(status);
    return value == -1 && py.PyErr_Occurred() ? -1 : value < 0 || value > SLAVE_FATAL ? SLAVE_ERROR : (int)value;
}

/* The store form: inputs into the dict, do_step(time, step_size), outputs from the dict. */
static int step_with_store(Slave *slave, const char *function, PyObject *args) {
    for (size_t i = 0; i < slave->n_inputs; i++) {
        PyObject *value = py.PyFloat_FromDouble(slave->inputs[i]);
        int failed = !value || py.PyDict_SetItem(slave->store, slave->input_keys[i], value) != 0;
        python_release(value);
        if (failed) return -1;
    }
    PyObject *result = py.PyObject_CallObject(slave->step, args);
    if (!result) return -1;
    int status = step_status(result);
    python_release(result);
    if (status < 0) return -1;
    for (size_t j = 0; j < slave->n_outputs; j++) {
        PyObject *value = py.PyDict_GetItem(slave->store, slave->output_keys[j]); /* borrowed */
        if (!value) {
            slave_log(slave, SLAVE_ERROR, "%s: output %zu is missing from the slave's store", function, j);
            return -2;
        }
        slave->outputs[j] = py.PyFloat_AsDouble(value);
    }
    return py.PyErr_Occurred() ? -1 : status;
}

/* The function form: step(time, step_size, inputs) -> outputs or None. */
static int step_with_function(Slave *slave, const char *function, PyObject *args) {
    PyObject *inputs = py.PyTuple_New((Py_ssize_t)slave->n_inputs);
    if (!inputs) return -1;
    for (size_t i = 0; i < slave->n_inputs; i++) {
        py.PyTuple_SetItem(inputs, (Py_ssize_t)i, py.PyFloat_FromDouble(slave->inputs[i]));
    }
    PyObject *full = py.PyTuple_New(3);
    if (!full) {
        python_release(inputs);
        return -1;
    }
    for (int i = 0; i < 2; i++) {
        PyObject *item = py.PyTuple_GetItem(args, i);
        py.Py_IncRef(item);
        py.PyTuple_SetItem(full, i, item);
    }
    py.PyTuple_SetItem(full, 2, inputs);
    PyObject *result = py.PyObject_CallObject(slave->step, full);
    python_release(full);
    if (!result) return -1;
    if (result == py.none) {
        python_release(result);
        slave_drain_logs(slave);
        /* refused (the slave logged why): show the host what the slave holds now */
        return get_through_slave(slave, function, slave->output_vrs, slave->n_outputs, slave->outputs) == 0
            ? SLAVE_DISCARD : -2;
    }
    Py_ssize_t n = py.PyTuple_Size(result); /* -1 (TypeError) if not a tuple */
    for (Py_ssize_t j = 0; n == (Py_ssize_t)slave->n_outputs && j < n; j++) {
        slave->outputs[j] = py.PyFloat_AsDouble(py.PyTuple_GetItem(result, j));
    }
    python_release(result);
    if (n != (Py_ssize_t)slave->n_outputs) {
        py.PyErr_Clear();
        slave_log(slave, SLAVE_ERROR, "%s: the slave's step() returned %zd values, expected a tuple of %zu", function,
                  n, slave->n_outputs);
        return -2;
    }
    return py.PyErr_Occurred() ? -1 : SLAVE_OK;
}

int slave_step(Slave *slave, const char *function, double time, double step_size) {
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *args = py.PyTuple_New(2);
    int status = -1;
    if (args) {
        py.PyTuple_SetItem(args, 0, py.PyFloat_FromDouble(time));
        py.PyTuple_SetItem(args, 1, py.PyFloat_FromDouble(step_size));
        status = slave->store ? step_with_store(slave, function, args) : step_with_function(slave, function, args);
        python_release(args);
    }
    if (status == -1) {
        slave_report_exception(slave, function); /* -1: a Python exception is pending */
        status = SLAVE_ERROR;
    } else if (status < 0) {
        status = SLAVE_ERROR; /* -2: logged already */
    } else if (py.PyList_Size(slave->log_queue) != 0) {
        slave_drain_logs(slave);
    }
    slave_leave(gil);
    return status;
}

int slave_reload_bound(Slave *slave, const char *function) {
    if (!slave->step) return SLAVE_OK;
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return SLAVE_ERROR;
    int ok = get_through_slave(slave, function, slave->input_vrs, slave->n_inputs, slave->inputs) == 0 &&
             get_through_slave(slave, function, slave->output_vrs, slave->n_outputs, slave->outputs) == 0;
    slave_leave(gil);
    return ok ? SLAVE_OK : SLAVE_ERROR;
}

int slave_store_inputs(Slave *slave, const char *function) {
    if (!slave->step || !slave->n_inputs) return SLAVE_OK;
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *args = py.PyTuple_New(2);
    PyObject *values = py.PyList_New((Py_ssize_t)slave->n_inputs);
    for (size_t i = 0; values && i < slave->n_inputs; i++) {
        py.PyList_SetItem(values, (Py_ssize_t)i, py.PyFloat_FromDouble(slave->inputs[i]));
    }
    int status = SLAVE_ERROR;
    if (args && values) {
        py.PyTuple_SetItem(args, 0, slave_vr_list(slave->input_vrs, slave->n_inputs));
        py.PyTuple_SetItem(args, 1, values);
        PyObject *result = slave_call(slave, function, slave_real_setter, args);
        status = result ? SLAVE_OK : SLAVE_ERROR;
        python_release(result);
    } else {
        python_release(args);
        python_release(values);
        slave_report_exception(slave, function);
    }
    slave_leave(gil);
    return status;
}
