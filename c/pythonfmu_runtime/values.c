/* Values and FMU states through the slave, for both FMI versions (instance.h). */
#define _GNU_SOURCE
#include <stdlib.h>
#include <string.h>

#include "instance.h"

/* An unsigned 64-bit value: an int, or pythonfmu3's ctypes.c_uint64 (its .value). */
static unsigned long long as_uint64(PyObject *item) {
    unsigned long long value = py.PyLong_AsUnsignedLongLong(item);
    if (!py.PyErr_Occurred()) return value;
    py.PyErr_Clear();
    PyObject *inner = py.PyObject_GetAttrString(item, "value");
    value = inner ? py.PyLong_AsUnsignedLongLong(inner) : 0;
    python_release(inner);
    return value;
}

/* out[i] from a value the slave returned: 0, or -1 with an exception set. */
static int store_item(Instance *instance, ValueType type, PyObject *item, void *out, size_t i) {
    switch (type) {
    case VALUE_DOUBLE: ((double *)out)[i] = py.PyFloat_AsDouble(item); break;
    case VALUE_INT32: ((int32_t *)out)[i] = (int32_t)py.PyLong_AsLong(item); break;
    case VALUE_INT64: ((int64_t *)out)[i] = (int64_t)py.PyLong_AsLongLong(item); break;
    case VALUE_UINT64: ((uint64_t *)out)[i] = (uint64_t)as_uint64(item); break;
    case VALUE_INT_BOOLEAN:
    case VALUE_BOOL: {
        int truth = py.PyObject_IsTrue(item);
        if (type == VALUE_BOOL) ((bool *)out)[i] = truth > 0;
        else ((int *)out)[i] = truth > 0 ? 1 : 0; /* fmi2True, fmi2False */
        return truth < 0 ? -1 : 0;
    }
    case VALUE_STRING: {
        PyObject *text = py.PyObject_Str(item);
        const char *utf8 = text ? py.PyUnicode_AsUTF8AndSize(text, NULL) : NULL;
        char *copy = utf8 ? strdup(utf8) : NULL;
        python_release(text);
        if (!copy) return -1;
        instance->strings[instance->string_count++] = copy;
        ((const char **)out)[i] = copy;
        return 0;
    }
    }
    return py.PyErr_Occurred() ? -1 : 0;
}

/* in[i] as a Python object (new reference), or NULL. */
static PyObject *make_item(ValueType type, const void *in, size_t i) {
    switch (type) {
    case VALUE_DOUBLE: return py.PyFloat_FromDouble(((const double *)in)[i]);
    case VALUE_INT32: return py.PyLong_FromLong(((const int32_t *)in)[i]);
    case VALUE_INT64: return py.PyLong_FromLongLong(((const int64_t *)in)[i]);
    case VALUE_UINT64: return py.PyLong_FromLongLong((long long)((const uint64_t *)in)[i]);
    case VALUE_INT_BOOLEAN: return py.PyBool_FromLong(((const int *)in)[i] != 0);
    case VALUE_BOOL: return py.PyBool_FromLong(((const bool *)in)[i]);
    case VALUE_STRING: {
        const char *text = ((const char *const *)in)[i];
        return py.PyUnicode_FromString(text ? text : "");
    }
    }
    return NULL;
}

/* getter(vrs) as a tuple of n_values items (new reference), or NULL after logging. GIL held. */
static PyObject *get_tuple(Instance *instance, const char *function, const char *getter, const uint32_t vr[],
                           size_t nvr, size_t n_values) {
    PyObject *args = py.PyTuple_New(1);
    PyObject *vrs = slave_vr_list(vr, nvr);
    if (!args || !vrs) {
        python_release(args);
        python_release(vrs);
        slave_report_exception(&instance->slave, function);
        return NULL;
    }
    py.PyTuple_SetItem(args, 0, vrs);
    PyObject *result = slave_call(&instance->slave, function, getter, args);
    if (!result) return NULL;
    PyObject *values = py.PySequence_Tuple(result);
    python_release(result);
    if (!values) {
        slave_report_exception(&instance->slave, function);
    } else if (py.PyTuple_Size(values) != (Py_ssize_t)n_values) {
        slave_log(&instance->slave, SLAVE_ERROR, "%s: %s() returned %zd values, the caller expects %zu", function,
                  getter, py.PyTuple_Size(values), n_values);
        python_release(values);
        values = NULL;
    }
    return values;
}

int values_get(Instance *instance, const char *function, const char *getter, ValueType type, const uint32_t vr[],
               size_t nvr, void *out, size_t n_values, const size_t *where) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    int status = SLAVE_ERROR;
    if (type == VALUE_STRING) {
        instance_release_strings(instance);
        instance->strings = calloc(n_values ? n_values : 1, sizeof *instance->strings);
        if (!instance->strings) goto done;
    }
    PyObject *values = get_tuple(instance, function, getter, vr, nvr, n_values);
    if (!values) goto done;
    status = SLAVE_OK;
    for (size_t i = 0; i < n_values && status == SLAVE_OK; i++) {
        if (store_item(instance, type, py.PyTuple_GetItem(values, (Py_ssize_t)i), out, where ? where[i] : i) != 0 ||
            py.PyErr_Occurred()) {
            slave_report_exception(&instance->slave, function);
            status = SLAVE_ERROR;
        }
    }
    python_release(values);
done:
    slave_leave(gil);
    return status;
}

int values_set(Instance *instance, const char *function, const char *setter, ValueType type, const uint32_t vr[],
               size_t nvr, const void *in, size_t n_values, const size_t *where) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *values = py.PyList_New((Py_ssize_t)n_values);
    for (size_t i = 0; values && i < n_values; i++) {
        py.PyList_SetItem(values, (Py_ssize_t)i, make_item(type, in, where ? where[i] : i));
    }
    PyObject *args = py.PyTuple_New(2);
    PyObject *vrs = slave_vr_list(vr, nvr);
    int status = SLAVE_ERROR;
    if (values && args && vrs && !py.PyErr_Occurred()) {
        py.PyTuple_SetItem(args, 0, vrs);
        py.PyTuple_SetItem(args, 1, values);
        PyObject *result = slave_call(&instance->slave, function, setter, args);
        status = result ? SLAVE_OK : SLAVE_ERROR;
        python_release(result);
    } else {
        python_release(values);
        python_release(args);
        python_release(vrs);
        slave_report_exception(&instance->slave, function);
    }
    slave_leave(gil);
    return status;
}

/* ---- FMU states ---------------------------------------------------------------------------- */

int values_get_state(Instance *instance, const char *function, void **state) {
    PyGILStateToken gil;
    if (slave_store_inputs(&instance->slave, function) != SLAVE_OK ||
        slave_enter(&instance->slave, function, &gil) != 0)
        return SLAVE_ERROR;
    PyObject *taken = slave_call(&instance->slave, function, "_get_fmu_state", NULL);
    if (taken) {
        python_release((PyObject *)*state); /* a state passed in may be overwritten */
        *state = taken;
    }
    slave_leave(gil);
    return taken ? SLAVE_OK : SLAVE_ERROR;
}

/* slave.<method>(state), or NULL. GIL held. */
static PyObject *call_with_state(Instance *instance, const char *function, const char *method, PyObject *state) {
    PyObject *args = py.PyTuple_New(1);
    if (!args) return NULL;
    py.Py_IncRef(state);
    py.PyTuple_SetItem(args, 0, state);
    return slave_call(&instance->slave, function, method, args);
}

int values_set_state(Instance *instance, const char *function, void *state) {
    PyGILStateToken gil;
    if (!state || slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *result = call_with_state(instance, function, "_set_fmu_state", (PyObject *)state);
    python_release(result);
    slave_leave(gil);
    return result ? slave_reload_bound(&instance->slave, function) : SLAVE_ERROR;
}

int values_free_state(Instance *instance, const char *function, void **state) {
    if (!state || !*state) return SLAVE_OK;
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    python_release((PyObject *)*state);
    *state = NULL;
    slave_leave(gil);
    return SLAVE_OK;
}

int values_serialise_state(Instance *instance, const char *function, void *state, unsigned char *out, size_t *size) {
    PyGILStateToken gil;
    if (!state || slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *bytes = call_with_state(instance, function, "_fmu_state_to_bytes", (PyObject *)state);
    char *data = NULL;
    Py_ssize_t n = 0;
    int ok = bytes && py.PyBytes_AsStringAndSize(bytes, &data, &n) == 0;
    if (bytes && !ok) slave_report_exception(&instance->slave, function);
    if (ok && out) {
        if ((size_t)n > *size) {
            slave_log(&instance->slave, SLAVE_ERROR, "%s: the state needs %zd bytes, got %zu", function, n, *size);
            ok = 0;
        } else {
            memcpy(out, data, (size_t)n);
        }
    }
    if (ok) *size = (size_t)n;
    python_release(bytes);
    slave_leave(gil);
    return ok ? SLAVE_OK : SLAVE_ERROR;
}

int values_deserialise_state(Instance *instance, const char *function, const unsigned char *bytes, size_t size,
                             void **state) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *data = py.PyBytes_FromStringAndSize((const char *)bytes, (Py_ssize_t)size);
    PyObject *made = data ? call_with_state(instance, function, "_fmu_state_from_bytes", data) : NULL;
    if (!data) slave_report_exception(&instance->slave, function);
    python_release(data);
    if (made) *state = made;
    slave_leave(gil);
    return made ? SLAVE_OK : SLAVE_ERROR;
}
