/* FMI 3 values: get/set of the types pythonfmu3 slaves have (Float64, Int32, Int64, UInt64,
 * Boolean, String; arrays serialised row-major, nValues in all), FMU states. */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3_instance.h"
#include "fmi3_unsupported.h"

typedef enum { FLOAT64, INT32, INT64, UINT64, BOOLEAN, STRING } Kind;

static const char *const getters[] = {"get_float64", "get_int32", "get_int64", "get_uint64", "get_boolean",
                                      "get_string"};
static const char *const setters[] = {"set_float64", "set_int32", "set_int64", "set_uint64", "set_boolean",
                                      "set_string"};
static const ValueType value_types[] = {VALUE_DOUBLE, VALUE_INT32, VALUE_INT64, VALUE_UINT64, VALUE_BOOL,
                                        VALUE_STRING};

static int get_through_slave(Instance *instance, const char *function, Kind kind, const fmi3ValueReference vr[],
                             size_t nvr, void *out, size_t n_values) {
    return values_get(instance, function, getters[kind], value_types[kind], vr, nvr, out, n_values, NULL);
}

static int set_through_slave(Instance *instance, const char *function, Kind kind, const fmi3ValueReference vr[],
                             size_t nvr, const void *in, size_t n_values) {
    return values_set(instance, function, setters[kind], value_types[kind], vr, nvr, in, n_values, NULL);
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
    if (!instance_check_arrays(instance, "fmi3GetFloat64", nvr, vr, values)) return fmi3Error;
    if (!nvr) return fmi3OK;
    return FINISH(float64_access(instance, "fmi3GetFloat64", vr, nvr, values, NULL, nValues), instance->state);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    INSTANCE("fmi3SetFloat64", CAN_SET)
    if (!instance_check_arrays(instance, "fmi3SetFloat64", nvr, vr, values)) return fmi3Error;
    if (!nvr) return fmi3OK;
    return FINISH(float64_access(instance, "fmi3SetFloat64", vr, nvr, NULL, values, nValues), instance->state);
}

#define ACCESSORS(Type, kind)                                                                                     \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3##Type values[],      \
                             size_t nValues) {                                                                    \
        INSTANCE("fmi3Get" #Type, CAN_GET)                                                                        \
        if (!instance_check_arrays(instance, "fmi3Get" #Type, nvr, vr, values)) return fmi3Error;                 \
        if (!nvr) return fmi3OK;                                                                                  \
        return FINISH(get_through_slave(instance, "fmi3Get" #Type, kind, vr, nvr, values, nValues), instance->state); \
    }                                                                                                             \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3##Type values[], \
                             size_t nValues) {                                                                    \
        INSTANCE("fmi3Set" #Type, CAN_SET)                                                                        \
        if (!instance_check_arrays(instance, "fmi3Set" #Type, nvr, vr, values)) return fmi3Error;                 \
        if (!nvr) return fmi3OK;                                                                                  \
        return FINISH(set_through_slave(instance, "fmi3Set" #Type, kind, vr, nvr, values, nValues), instance->state); \
    }
ACCESSORS(Int32, INT32)
ACCESSORS(Int64, INT64)
ACCESSORS(UInt64, UINT64)
ACCESSORS(Boolean, BOOLEAN)
ACCESSORS(String, STRING)

/* Types no pythonfmu3 slave has (the stubs of c/fmu/fmi3_unsupported.h), as the compiled blocks
   answer them (fmi_contract.h, choice 9): an empty request is a valid call, anything else an Error. */
static fmi3Status fmi3_refuse_type(fmi3Instance c, const char *function, const fmi3ValueReference vr[], size_t nvr,
                                   const char *type, int setting) {
    INSTANCE(function, setting ? CAN_SET : CAN_GET)
    char message[256];
    if (nvr == 0) return fmi3OK;
    if (vr == NULL) snprintf(message, sizeof message, "%s: NULL value reference array", function);
    else snprintf(message, sizeof message, "%s: value reference %u: pythonfmu3 slaves have no %s variables", function,
                  vr[0], type);
    return (fmi3Status)instance_fail(instance, message);
}

FMI3_DEFINE_TYPES_NEITHER_HAS

/* ---- FMU states (values.c) ----------------------------------------------------------------- */

/* fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize, fmi3SerializeFMUState,
   fmi3DeserializeFMUState */
RUNTIME_DEFINE_FMU_STATE_CALLS(fmi3, fmi3Instance, FMUState, Deserialize)
