/* FMI 3 values: get/set of the types pythonfmu3 slaves have (Float64, Int32, Int64, UInt64,
 * Boolean, String; arrays serialised row-major, nValues in all), FMU states. */
#define _GNU_SOURCE
#include <stdlib.h>
#include <string.h>

#include "fmi3_instance.h"
#include "fmi3_unsupported.h"

typedef enum { FLOAT64, INT32, INT64, UINT64, BOOLEAN, STRING } Kind;

static const char *const getters[] = {"get_float64", "get_int32", "get_int64", "get_uint64", "get_boolean",
                                      "get_string"};
static const char *const setters[] = {"set_float64", "set_int32", "set_int64", "set_uint64", "set_boolean",
                                      "set_string"};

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
static int store_item(Instance *instance, Kind kind, PyObject *item, void *out, size_t i) {
    switch (kind) {
    case FLOAT64: ((fmi3Float64 *)out)[i] = py.PyFloat_AsDouble(item); break;
    case INT32: ((fmi3Int32 *)out)[i] = (fmi3Int32)py.PyLong_AsLong(item); break;
    case INT64: ((fmi3Int64 *)out)[i] = (fmi3Int64)py.PyLong_AsLongLong(item); break;
    case UINT64: ((fmi3UInt64 *)out)[i] = (fmi3UInt64)as_uint64(item); break;
    case BOOLEAN: {
        int truth = py.PyObject_IsTrue(item);
        ((fmi3Boolean *)out)[i] = truth > 0;
        return truth < 0 ? -1 : 0;
    }
    case STRING: {
        PyObject *text = py.PyObject_Str(item);
        const char *utf8 = text ? py.PyUnicode_AsUTF8AndSize(text, NULL) : NULL;
        char *copy = utf8 ? strdup(utf8) : NULL;
        python_release(text);
        if (!copy) return -1;
        instance->strings[instance->string_count++] = copy;
        ((fmi3String *)out)[i] = copy;
        return 0;
    }
    }
    return py.PyErr_Occurred() ? -1 : 0;
}

static PyObject *make_item(Kind kind, const void *in, size_t i) {
    switch (kind) {
    case FLOAT64: return py.PyFloat_FromDouble(((const fmi3Float64 *)in)[i]);
    case INT32: return py.PyLong_FromLong(((const fmi3Int32 *)in)[i]);
    case INT64: return py.PyLong_FromLongLong(((const fmi3Int64 *)in)[i]);
    case UINT64: return py.PyLong_FromLongLong((long long)((const fmi3UInt64 *)in)[i]);
    case BOOLEAN: return py.PyBool_FromLong(((const fmi3Boolean *)in)[i]);
    case STRING: {
        fmi3String text = ((const fmi3String *)in)[i];
        return py.PyUnicode_FromString(text ? text : "");
    }
    }
    return NULL;
}

static int get_through_slave(Instance *instance, const char *function, Kind kind, const fmi3ValueReference vr[],
                             size_t nvr, void *out, size_t n_values) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    int status = SLAVE_ERROR;
    if (kind == STRING) {
        fmi3_release_strings(instance);
        instance->strings = calloc(n_values ? n_values : 1, sizeof *instance->strings);
        if (!instance->strings) goto done;
    }
    PyObject *args = py.PyTuple_New(1);
    if (!args) goto done;
    py.PyTuple_SetItem(args, 0, slave_vr_list(vr, nvr));
    PyObject *result = slave_call(&instance->slave, function, getters[kind], args);
    PyObject *values = result ? py.PySequence_Tuple(result) : NULL;
    python_release(result);
    if (!values) {
        if (result) slave_report_exception(&instance->slave, function);
        goto done;
    }
    if (py.PyTuple_Size(values) != (Py_ssize_t)n_values) {
        slave_log(&instance->slave, SLAVE_ERROR, "%s: %s() returned %zd values, the caller expects %zu", function,
                  getters[kind], py.PyTuple_Size(values), n_values);
    } else {
        status = SLAVE_OK;
        for (size_t i = 0; i < n_values && status == SLAVE_OK; i++) {
            if (store_item(instance, kind, py.PyTuple_GetItem(values, (Py_ssize_t)i), out, i) != 0 ||
                py.PyErr_Occurred()) {
                slave_report_exception(&instance->slave, function);
                status = SLAVE_ERROR;
            }
        }
    }
    python_release(values);
done:
    slave_leave(gil);
    return status;
}

static int set_through_slave(Instance *instance, const char *function, Kind kind, const fmi3ValueReference vr[],
                             size_t nvr, const void *in, size_t n_values) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *values = py.PyList_New((Py_ssize_t)n_values);
    for (size_t i = 0; values && i < n_values; i++) py.PyList_SetItem(values, (Py_ssize_t)i, make_item(kind, in, i));
    PyObject *args = py.PyTuple_New(2);
    PyObject *vrs = slave_vr_list(vr, nvr);
    int status = SLAVE_ERROR;
    if (values && args && vrs && !py.PyErr_Occurred()) {
        py.PyTuple_SetItem(args, 0, vrs);
        py.PyTuple_SetItem(args, 1, values);
        PyObject *result = slave_call(&instance->slave, function, setters[kind], args);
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

/* Float64: all bound (scalars, in C) or none of them are touched in C. A mixed call goes
 * through the slave with the C inputs written into it first and read back after. */
static int float64_access(Instance *instance, const char *function, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 *get, const fmi3Float64 *set, size_t n_values) {
    Slave *slave = &instance->slave;
    int all_bound = slave->step && nvr == n_values;
    for (size_t i = 0; all_bound && i < nvr; i++) all_bound = slave_slot(slave, vr[i]) != 0;
    if (all_bound) {
        for (size_t i = 0; i < nvr; i++) {
            int32_t slot = slave_slot(slave, vr[i]);
            if (get) {
                get[i] = slot > 0 ? slave->inputs[slot - 1] : slave->outputs[-slot - 1];
            } else if (slot > 0) {
                slave->inputs[slot - 1] = set[i];
            } else {
                slave_log(slave, SLAVE_ERROR, "%s: value reference %u is an output; outputs cannot be set", function,
                          vr[i]);
                return SLAVE_ERROR;
            }
        }
        return SLAVE_OK;
    }
    if (slave->step && slave_store_inputs(slave, function) != SLAVE_OK) return SLAVE_ERROR;
    int status = get ? get_through_slave(instance, function, FLOAT64, vr, nvr, get, n_values)
                     : set_through_slave(instance, function, FLOAT64, vr, nvr, set, n_values);
    if (status == SLAVE_OK && set && slave->step) status = slave_reload_bound(slave, function);
    return status;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    INSTANCE("fmi3GetFloat64", CAN_GET)
    if (!nvr) return fmi3OK;
    return fmi3_finish(instance, float64_access(instance, "fmi3GetFloat64", vr, nvr, values, NULL, nValues),
                       instance->state);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    INSTANCE("fmi3SetFloat64", CAN_SET)
    if (!nvr) return fmi3OK;
    return fmi3_finish(instance, float64_access(instance, "fmi3SetFloat64", vr, nvr, NULL, values, nValues),
                       instance->state);
}

#define ACCESSORS(Type, kind)                                                                                     \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3##Type values[],      \
                             size_t nValues) {                                                                    \
        INSTANCE("fmi3Get" #Type, CAN_GET)                                                                        \
        if (!nvr) return fmi3OK;                                                                                  \
        return fmi3_finish(instance, get_through_slave(instance, "fmi3Get" #Type, kind, vr, nvr, values, nValues), \
                           instance->state);                                                                      \
    }                                                                                                             \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3##Type values[], \
                             size_t nValues) {                                                                    \
        INSTANCE("fmi3Set" #Type, CAN_SET)                                                                        \
        if (!nvr) return fmi3OK;                                                                                  \
        return fmi3_finish(instance, set_through_slave(instance, "fmi3Set" #Type, kind, vr, nvr, values, nValues), \
                           instance->state);                                                                      \
    }
ACCESSORS(Int32, INT32)
ACCESSORS(Int64, INT64)
ACCESSORS(UInt64, UINT64)
ACCESSORS(Boolean, BOOLEAN)
ACCESSORS(String, STRING)

/* Types no pythonfmu3 slave has (the stubs of c/fmu/fmi3_unsupported.h): an error, whatever
   was asked. */
static fmi3Status fmi3_refuse_type(fmi3Instance c, const char *function, const fmi3ValueReference vr[], size_t nvr,
                                   const char *type, int setting) {
    (void)vr, (void)nvr, (void)type, (void)setting;
    INSTANCE(function, ANY_STATE)
    slave_log(&instance->slave, SLAVE_ERROR, "%s: pythonfmu3 slaves have no variables of this type", function);
    return fmi3Error;
}

FMI3_DEFINE_TYPES_NEITHER_HAS

/* ---- FMU states: the slave's _get_fmu_state() object, held as the fmi3FMUState ------------ */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    INSTANCE("fmi3GetFMUState", CAN_SAVE)
    PyGILStateToken gil;
    if (slave_store_inputs(&instance->slave, "fmi3GetFMUState") != SLAVE_OK ||
        slave_enter(&instance->slave, "fmi3GetFMUState", &gil) != 0)
        return fmi3_finish(instance, SLAVE_ERROR, instance->state);
    PyObject *state = slave_call(&instance->slave, "fmi3GetFMUState", "_get_fmu_state", NULL);
    if (state) {
        python_release((PyObject *)*FMUState);
        *FMUState = state;
    }
    slave_leave(gil);
    return fmi3_finish(instance, state ? SLAVE_OK : SLAVE_ERROR, instance->state);
}

static PyObject *call_with_state(Instance *instance, const char *function, const char *method, PyObject *state) {
    PyObject *args = py.PyTuple_New(1);
    if (!args) return NULL;
    py.Py_IncRef(state);
    py.PyTuple_SetItem(args, 0, state);
    return slave_call(&instance->slave, function, method, args);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    INSTANCE("fmi3SetFMUState", CAN_SAVE)
    PyGILStateToken gil;
    if (!FMUState || slave_enter(&instance->slave, "fmi3SetFMUState", &gil) != 0)
        return fmi3_finish(instance, SLAVE_ERROR, instance->state);
    PyObject *result = call_with_state(instance, "fmi3SetFMUState", "_set_fmu_state", (PyObject *)FMUState);
    python_release(result);
    slave_leave(gil);
    int status = result ? slave_reload_bound(&instance->slave, "fmi3SetFMUState") : SLAVE_ERROR;
    return fmi3_finish(instance, status, instance->state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    INSTANCE("fmi3FreeFMUState", ANY_STATE)
    if (!FMUState || !*FMUState) return fmi3OK;
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, "fmi3FreeFMUState", &gil) != 0) return fmi3Error;
    python_release((PyObject *)*FMUState);
    *FMUState = NULL;
    slave_leave(gil);
    return fmi3OK;
}

/* The serialised state: its bytes copied into out (if size allows) and its length. */
static fmi3Status serialise(fmi3Instance c, const char *function, fmi3FMUState FMUState, fmi3Byte *out,
                            size_t *size) {
    INSTANCE(function, ANY_STATE)
    PyGILStateToken gil;
    if (!FMUState || slave_enter(&instance->slave, function, &gil) != 0) return fmi3Error;
    PyObject *bytes = call_with_state(instance, function, "_fmu_state_to_bytes", (PyObject *)FMUState);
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
    return ok ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    return serialise(c, "fmi3SerializedFMUStateSize", FMUState, NULL, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    return serialise(c, "fmi3SerializeFMUState", FMUState, serializedState, &size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    INSTANCE("fmi3DeserializeFMUState", ANY_STATE)
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, "fmi3DeserializeFMUState", &gil) != 0) return fmi3Error;
    PyObject *bytes = py.PyBytes_FromStringAndSize((const char *)serializedState, (Py_ssize_t)size);
    PyObject *state = bytes ? call_with_state(instance, "fmi3DeserializeFMUState", "_fmu_state_from_bytes", bytes)
                            : NULL;
    if (!bytes) slave_report_exception(&instance->slave, "fmi3DeserializeFMUState");
    python_release(bytes);
    if (state) *FMUState = state;
    slave_leave(gil);
    return state ? fmi3OK : fmi3Error;
}
