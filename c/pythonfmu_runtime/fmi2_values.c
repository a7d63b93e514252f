/* FMI 2 values: get/set of the four types, FMU states, status queries. */
#define _GNU_SOURCE
#include <stdlib.h>
#include <string.h>

#include "fmi2_instance.h"
#include "fmi2_unsupported.h"

/* getter(vrs) as a tuple of nvr items (new reference), or NULL after logging. GIL held. */
static PyObject *get_tuple(Instance *instance, const char *function, const char *getter, const fmi2ValueReference vr[],
                           size_t nvr) {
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
    } else if (py.PyTuple_Size(values) != (Py_ssize_t)nvr) {
        slave_log(&instance->slave, SLAVE_ERROR, "%s: %s() returned %zd values for %zu value references", function,
                  getter, py.PyTuple_Size(values), nvr);
        python_release(values);
        values = NULL;
    }
    return values;
}

/* setter(vrs, values); `values` is a new list (stolen). SLAVE_OK or SLAVE_ERROR. GIL held. */
static int set_list(Instance *instance, const char *function, const char *setter, const fmi2ValueReference vr[],
                    size_t nvr, PyObject *values) {
    PyObject *args = py.PyTuple_New(2);
    PyObject *vrs = slave_vr_list(vr, nvr);
    if (!args || !vrs || !values) {
        python_release(args);
        python_release(vrs);
        python_release(values);
        slave_report_exception(&instance->slave, function);
        return SLAVE_ERROR;
    }
    py.PyTuple_SetItem(args, 0, vrs);
    py.PyTuple_SetItem(args, 1, values);
    PyObject *result = slave_call(&instance->slave, function, setter, args);
    python_release(result);
    return result ? SLAVE_OK : SLAVE_ERROR;
}

typedef enum { REAL, INTEGER, BOOLEAN, STRING } Kind;

static const char *const getters[] = {"get_real", "get_integer", "get_boolean", "get_string"};
static const char *const setters[] = {"set_real", "set_integer", "set_boolean", "set_string"};

/* Converts item i of `values` (a tuple from the slave) into out[i]: 0, or -1 with an
 * exception set. */
static int store_item(Instance *instance, Kind kind, PyObject *item, void *out, size_t i) {
    switch (kind) {
    case REAL: ((fmi2Real *)out)[i] = py.PyFloat_AsDouble(item); break;
    case INTEGER: ((fmi2Integer *)out)[i] = (fmi2Integer)py.PyLong_AsLong(item); break;
    case BOOLEAN: {
        int truth = py.PyObject_IsTrue(item);
        ((fmi2Boolean *)out)[i] = truth > 0 ? fmi2True : fmi2False;
        return truth < 0 ? -1 : 0;
    }
    case STRING: {
        PyObject *text = py.PyObject_Str(item);
        const char *utf8 = text ? py.PyUnicode_AsUTF8AndSize(text, NULL) : NULL;
        char *copy = utf8 ? strdup(utf8) : NULL;
        python_release(text);
        if (!copy) return -1;
        instance->strings[instance->string_count++] = copy;
        ((fmi2String *)out)[i] = copy;
        return 0;
    }
    }
    return py.PyErr_Occurred() ? -1 : 0;
}

static PyObject *make_item(Kind kind, const void *in, size_t i) {
    switch (kind) {
    case REAL: return py.PyFloat_FromDouble(((const fmi2Real *)in)[i]);
    case INTEGER: return py.PyLong_FromLong(((const fmi2Integer *)in)[i]);
    case BOOLEAN: return py.PyBool_FromLong(((const fmi2Boolean *)in)[i] != fmi2False);
    case STRING: {
        fmi2String text = ((const fmi2String *)in)[i];
        return py.PyUnicode_FromString(text ? text : "");
    }
    }
    return NULL;
}

/* Values through the slave's getter: the vrs listed, into out (at positions `where`, or 0..n-1). */
static int get_through_slave(Instance *instance, const char *function, Kind kind, const fmi2ValueReference vr[],
                             size_t n, void *out, const size_t *where) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    int status = SLAVE_ERROR;
    if (kind == STRING) {
        fmi2_release_strings(instance);
        instance->strings = calloc(n ? n : 1, sizeof *instance->strings);
        if (!instance->strings) goto done;
    }
    PyObject *values = get_tuple(instance, function, getters[kind], vr, n);
    if (!values) goto done;
    status = SLAVE_OK;
    for (size_t i = 0; i < n && status == SLAVE_OK; i++) {
        if (store_item(instance, kind, py.PyTuple_GetItem(values, (Py_ssize_t)i), out, where ? where[i] : i) != 0 ||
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

static int set_through_slave(Instance *instance, const char *function, Kind kind, const fmi2ValueReference vr[],
                             size_t n, const void *in, const size_t *where) {
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *values = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; values && i < n; i++) {
        py.PyList_SetItem(values, (Py_ssize_t)i, make_item(kind, in, where ? where[i] : i));
    }
    int status = py.PyErr_Occurred() ? (python_release(values), slave_report_exception(&instance->slave, function),
                                        SLAVE_ERROR)
                                     : set_list(instance, function, setters[kind], vr, n, values);
    slave_leave(gil);
    return status;
}

/* Reals: the bound ones from the C buffers, the rest (if any) through the slave. */
static int real_access(Instance *instance, const char *function, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real *get, const fmi2Real *set) {
    Slave *slave = &instance->slave;
    size_t missing = 0;
    for (size_t i = 0; i < nvr; i++) {
        int32_t slot = slave_slot(slave, vr[i]);
        if (slot > 0) {
            if (get) get[i] = slave->inputs[slot - 1];
            else slave->inputs[slot - 1] = set[i];
        } else if (slot < 0) {
            if (get) {
                get[i] = slave->outputs[-slot - 1];
            } else {
                slave_log(slave, SLAVE_ERROR, "%s: value reference %u is an output; outputs cannot be set", function,
                          vr[i]);
                return SLAVE_ERROR;
            }
        } else {
            missing++;
        }
    }
    if (!missing) return SLAVE_OK;
    if (missing == nvr) {
        return get ? get_through_slave(instance, function, REAL, vr, nvr, get, NULL)
                   : set_through_slave(instance, function, REAL, vr, nvr, set, NULL);
    }
    fmi2ValueReference *asked = malloc(missing * sizeof *asked);
    size_t *where = malloc(missing * sizeof *where);
    int status = SLAVE_ERROR;
    if (asked && where) {
        size_t k = 0;
        for (size_t i = 0; i < nvr; i++) {
            if (!slave_slot(slave, vr[i])) {
                asked[k] = vr[i];
                where[k++] = i;
            }
        }
        status = get ? get_through_slave(instance, function, REAL, asked, missing, get, where)
                     : set_through_slave(instance, function, REAL, asked, missing, set, where);
    }
    free(asked);
    free(where);
    return status;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INSTANCE("fmi2GetReal", CAN_GET)
    if (!nvr) return fmi2OK;
    return fmi2_finish(instance, real_access(instance, "fmi2GetReal", vr, nvr, value, NULL), instance->state);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    INSTANCE("fmi2SetReal", CAN_SET)
    if (!nvr) return fmi2OK;
    return fmi2_finish(instance, real_access(instance, "fmi2SetReal", vr, nvr, NULL, value), instance->state);
}

#define GETTER(Type, kind)                                                                                      \
    fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2##Type value[]) { \
        INSTANCE("fmi2Get" #Type, CAN_GET)                                                                      \
        if (!nvr) return fmi2OK;                                                                                \
        int status = get_through_slave(instance, "fmi2Get" #Type, kind, vr, nvr, value, NULL);                  \
        return fmi2_finish(instance, status, instance->state);                                                  \
    }
#define SETTER(Type, kind)                                                                                            \
    fmi2Status fmi2Set##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2##Type value[]) { \
        INSTANCE("fmi2Set" #Type, CAN_SET)                                                                            \
        if (!nvr) return fmi2OK;                                                                                      \
        int status = set_through_slave(instance, "fmi2Set" #Type, kind, vr, nvr, value, NULL);                        \
        return fmi2_finish(instance, status, instance->state);                                                        \
    }
GETTER(Integer, INTEGER)
GETTER(Boolean, BOOLEAN)
GETTER(String, STRING)
SETTER(Integer, INTEGER)
SETTER(Boolean, BOOLEAN)
SETTER(String, STRING)

/* ---- FMU states: the slave's _get_fmu_state() object, held as the fmi2FMUstate ---------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2GetFMUstate", CAN_SAVE)
    int status = slave_store_inputs(&instance->slave, "fmi2GetFMUstate");
    PyGILStateToken gil;
    if (status != SLAVE_OK || slave_enter(&instance->slave, "fmi2GetFMUstate", &gil) != 0)
        return fmi2_finish(instance, SLAVE_ERROR, instance->state);
    PyObject *state = slave_call(&instance->slave, "fmi2GetFMUstate", "_get_fmu_state", NULL);
    if (state) {
        python_release((PyObject *)*FMUstate); /* FMI 2: a state passed in may be overwritten */
        *FMUstate = state;
    }
    slave_leave(gil);
    return fmi2_finish(instance, state ? SLAVE_OK : SLAVE_ERROR, instance->state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    INSTANCE("fmi2SetFMUstate", CAN_SAVE)
    PyGILStateToken gil;
    if (!FMUstate || slave_enter(&instance->slave, "fmi2SetFMUstate", &gil) != 0)
        return fmi2_finish(instance, SLAVE_ERROR, instance->state);
    PyObject *args = py.PyTuple_New(1);
    py.Py_IncRef((PyObject *)FMUstate);
    py.PyTuple_SetItem(args, 0, (PyObject *)FMUstate);
    PyObject *result = slave_call(&instance->slave, "fmi2SetFMUstate", "_set_fmu_state", args);
    python_release(result);
    slave_leave(gil);
    int status = result ? slave_reload_bound(&instance->slave, "fmi2SetFMUstate") : SLAVE_ERROR;
    return fmi2_finish(instance, status, instance->state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2FreeFMUstate", ANY_STATE)
    if (!FMUstate || !*FMUstate) return fmi2OK;
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, "fmi2FreeFMUstate", &gil) != 0) return fmi2Error;
    python_release((PyObject *)*FMUstate);
    *FMUstate = NULL;
    slave_leave(gil);
    return fmi2OK;
}

/* The slave's _fmu_state_to_bytes(state) (new bytes object) or NULL. GIL held. */
static PyObject *state_bytes(Instance *instance, const char *function, fmi2FMUstate FMUstate) {
    PyObject *args = py.PyTuple_New(1);
    py.Py_IncRef((PyObject *)FMUstate);
    py.PyTuple_SetItem(args, 0, (PyObject *)FMUstate);
    return slave_call(&instance->slave, function, "_fmu_state_to_bytes", args);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    INSTANCE("fmi2SerializedFMUstateSize", ANY_STATE)
    PyGILStateToken gil;
    if (!FMUstate || slave_enter(&instance->slave, "fmi2SerializedFMUstateSize", &gil) != 0) return fmi2Error;
    PyObject *bytes = state_bytes(instance, "fmi2SerializedFMUstateSize", FMUstate);
    char *data = NULL;
    Py_ssize_t n = 0;
    int ok = bytes && py.PyBytes_AsStringAndSize(bytes, &data, &n) == 0;
    if (bytes && !ok) slave_report_exception(&instance->slave, "fmi2SerializedFMUstateSize");
    if (ok) *size = (size_t)n;
    python_release(bytes);
    slave_leave(gil);
    return ok ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    INSTANCE("fmi2SerializeFMUstate", ANY_STATE)
    PyGILStateToken gil;
    if (!FMUstate || slave_enter(&instance->slave, "fmi2SerializeFMUstate", &gil) != 0) return fmi2Error;
    PyObject *bytes = state_bytes(instance, "fmi2SerializeFMUstate", FMUstate);
    char *data = NULL;
    Py_ssize_t n = 0;
    int ok = bytes && py.PyBytes_AsStringAndSize(bytes, &data, &n) == 0;
    if (bytes && !ok) slave_report_exception(&instance->slave, "fmi2SerializeFMUstate");
    if (ok && (size_t)n > size) {
        slave_log(&instance->slave, SLAVE_ERROR, "fmi2SerializeFMUstate: the state needs %zd bytes, got %zu", n, size);
        ok = 0;
    }
    if (ok) memcpy(serializedState, data, (size_t)n);
    python_release(bytes);
    slave_leave(gil);
    return ok ? fmi2OK : fmi2Error;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2DeSerializeFMUstate", ANY_STATE)
    PyGILStateToken gil;
    if (slave_enter(&instance->slave, "fmi2DeSerializeFMUstate", &gil) != 0) return fmi2Error;
    PyObject *args = py.PyTuple_New(1);
    PyObject *bytes = py.PyBytes_FromStringAndSize(serializedState, (Py_ssize_t)size);
    PyObject *state = NULL;
    if (args && bytes) {
        py.PyTuple_SetItem(args, 0, bytes);
        state = slave_call(&instance->slave, "fmi2DeSerializeFMUstate", "_fmu_state_from_bytes", args);
    } else {
        python_release(args);
        python_release(bytes);
        slave_report_exception(&instance->slave, "fmi2DeSerializeFMUstate");
    }
    if (state) *FMUstate = state;
    slave_leave(gil);
    return state ? fmi2OK : fmi2Error;
}

/* ---- not provided by pythonfmu slaves ------------------------------------------------------ */

/* The list shared with the compiled blocks: c/fmu/fmi2_unsupported.h. */
static fmi2Status fmi2_unsupported_call(fmi2Component c, const char *function, const char *why) {
    INSTANCE(function, ANY_STATE)
    slave_log(&instance->slave, SLAVE_ERROR, "%s is not supported: %s", function, why);
    return fmi2Error;
}

#define FMI2_WHY_DIRECTIONAL "providesDirectionalDerivative is false"
#define FMI2_WHY_INPUT_DERIVATIVES "canInterpolateInputs is false"
#define FMI2_WHY_OUTPUT_DERIVATIVES "maxOutputDerivativeOrder is 0"

FMI2_UNSUPPORTED_FUNCTIONS(FMI2_DEFINE_UNSUPPORTED)

/* fmi2DoStep never returns fmi2Pending, so only the last successful time can be asked. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    INSTANCE("fmi2GetRealStatus", ANY_STATE)
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = instance->last_successful_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}
