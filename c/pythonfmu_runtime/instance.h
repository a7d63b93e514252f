/* The FMU instance of both FMI versions (instance.c: lifecycle, states; values.c: values and
 * FMU states through the slave). fmi2_*.c and fmi3_*.c translate their standard's calls,
 * types and state names onto these; nothing here includes an FMI header. */
#ifndef FASCDF_INSTANCE_H
#define FASCDF_INSTANCE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi_contract.h" /* c/fmu: the states and what each call is allowed in, shared with the compiled blocks */
#include "slave.h"

typedef enum {
    INSTANTIATED = CONTRACT_INSTANTIATED,
    INITIALIZATION_MODE = CONTRACT_INITIALIZATION_MODE,
    STEP_MODE = CONTRACT_STEP_MODE,           /* FMI 2 StepComplete */
    STEP_DISCARDED = CONTRACT_STEP_DISCARDED, /* the last step returned Discard (FMI 2 StepFailed) */
    TERMINATED = CONTRACT_TERMINATED,
    ERROR_STATE = CONTRACT_ERROR,
} State;

/* The rows of the contract's table (c/fmu/fmi_contract.h). */
#define ALLOWED(call) CONTRACT_ALLOWED[CONTRACT_##call]
#define ANY_STATE ALLOWED(RESET)
#define CAN_GET ALLOWED(GET)
#define CAN_SET ALLOWED(SET)
#define CAN_SAVE ALLOWED(FMU_STATE)

typedef struct {
    Slave slave;
    char *name;
    State state;
    int fmi_version;                /* 2 or 3: the standard's names of the states */
    void *host_environment;         /* the importer's environment and logger, handed back by */
    void (*host_logger)(void);      /* the version's log function (cast to its logger type) */
    double start_time;              /* the experiment (fmi2SetupExperiment, fmi3EnterInitializationMode) */
    int stop_defined;
    double stop_time;
    double time;                    /* where the next step must start: the end of the last one */
    double last_successful_time;    /* what fmi2GetRealStatus reports */
    char **strings;                 /* what the last get of Strings returned, owned here */
    size_t string_count;
} Instance;

/* A new instance (state 0 until instance_start) whose slave logs through `log` with the
 * instance as context; NULL if out of memory, or (after logging why, for `function`) if
 * `name` is no instance name (fmi_contract.h, choice 7). */
Instance *instance_new(const char *function, const char *name, int fmi_version, void *host_environment,
                       void (*host_logger)(void), SlaveLogFunction log, int logging_on);

/* Check the token, join or start Python and create the slave from the FMU's resources folder
 * (freed here): the instance in state Instantiated, or NULL after logging why (the instance
 * freed). */
Instance *instance_start(Instance *instance, const char *function, char *resources, const char *token_attribute,
                         const char *token, int visible, const char *base_module, const char *base_class);

void instance_free(Instance *instance);

/* 0 (after logging why) if `function` may not be called in the instance's state. */
int instance_allowed(Instance *instance, const char *function, unsigned states);

/* fmiXSetDebugLogging (fmi_contract.h, choice 8): the categories checked; messages with
 * status OK reach the host while logAll is on (nCategories = 0: every category). SLAVE_OK, or
 * SLAVE_ERROR after instance_fail. */
int instance_set_debug_logging(Instance *instance, const char *function, int logging_on, size_t n,
                               const char *const categories[]);

/* Log `message` as an Error, enter the Error state and return SLAVE_ERROR. */
int instance_fail(Instance *instance, const char *message);

/* The arrays of a get or set (contract_check_arrays): 1, or 0 after instance_fail. */
int instance_check_arrays(Instance *instance, const char *function, size_t n, const void *vr, const void *values);

/* The experiment (contract_check_experiment), recorded: SLAVE_OK, or SLAVE_ERROR after instance_fail. */
int instance_set_experiment(Instance *instance, const char *function, double start, int stop_defined, double stop);

/* Before a step (contract_check_step): SLAVE_OK, or SLAVE_ERROR after instance_fail. */
int instance_check_step(Instance *instance, const char *function, double time, double step_size);

/* After a step that returned `status`: the time, the last successful time, the state of a Discard. */
void instance_stepped(Instance *instance, int status, double time, double step_size);

/* The status a call returns (a SLAVE_* code, which is the FMI status); OK/Warning move to
 * `next`, an Error to the Error state. */
int instance_finish(Instance *instance, int status, State next);

/* The start of a call on instance c of type `states`: returns `error` from the calling
 * function if c is NULL or the call is not allowed now; defines `instance`. */
#define INSTANCE_OR_RETURN(function, states, error)                     \
    Instance *instance = (Instance *)c;                                 \
    if (!instance) return error;                                        \
    if (!instance_allowed(instance, function, states)) return error;

/* The calls both FMI versions make alike, for prefix fmiX (fmi2 or fmi3) and the standard's
 * instance type, on the including file's INSTANCE and FINISH: fmiXFreeInstance,
 * fmiXSetDebugLogging (on or off for the slave's own categories), fmiXExitInitializationMode,
 * fmiXTerminate and fmiXReset (a fresh slave object; the last successful time back to 0). */
#define RUNTIME_DEFINE_COMMON_CALLS(fmiX, InstanceType)                                                          \
    void fmiX##FreeInstance(InstanceType c) {                                                                    \
        if (c) instance_free((Instance *)c);                                                                     \
    }                                                                                                            \
    fmiX##Status fmiX##SetDebugLogging(InstanceType c, fmiX##Boolean loggingOn, size_t nCategories,              \
                                       const fmiX##String categories[]) {                                        \
        INSTANCE(#fmiX "SetDebugLogging", ALLOWED(SET_DEBUG_LOGGING))                                            \
        return (fmiX##Status)instance_set_debug_logging(instance, #fmiX "SetDebugLogging", loggingOn == fmiX##True, \
                                                        nCategories, (const char *const *)categories);          \
    }                                                                                                            \
    fmiX##Status fmiX##ExitInitializationMode(InstanceType c) {                                                  \
        INSTANCE(#fmiX "ExitInitializationMode", INITIALIZATION_MODE)                                            \
        return FINISH(instance_exit_initialization(instance, #fmiX "ExitInitializationMode"), STEP_MODE);        \
    }                                                                                                            \
    fmiX##Status fmiX##Terminate(InstanceType c) {                                                               \
        INSTANCE(#fmiX "Terminate", ALLOWED(TERMINATE))                                                          \
        return FINISH(slave_call_simple(&instance->slave, #fmiX "Terminate", "terminate", NULL), TERMINATED);    \
    }                                                                                                            \
    fmiX##Status fmiX##Reset(InstanceType c) {                                                                   \
        INSTANCE(#fmiX "Reset", ALLOWED(RESET))                                                                  \
        instance_set_experiment(instance, #fmiX "Reset", 0.0, 0, 0.0);                                           \
        return FINISH(slave_recreate(&instance->slave, #fmiX "Reset"), INSTANTIATED);                            \
    }

/* The six FMU-state functions on values.c, for FMI 2 (fmiX fmi2, St FMUstate, Deserialize
 * DeSerialize) or FMI 3 (fmi3, FMUState, Deserialize), on the including file's INSTANCE and
 * FINISH: get and set need a state that can be saved (CAN_SAVE) and move it only to Error. */
#define RUNTIME_DEFINE_FMU_STATE_CALLS(fmiX, InstanceType, St, Deserialize)                                      \
    fmiX##Status fmiX##Get##St(InstanceType c, fmiX##St *FMUState) {                                             \
        INSTANCE(#fmiX "Get" #St, CAN_SAVE)                                                                      \
        return FINISH(values_get_state(instance, #fmiX "Get" #St, FMUState), instance->state);                   \
    }                                                                                                            \
    fmiX##Status fmiX##Set##St(InstanceType c, fmiX##St FMUState) {                                              \
        INSTANCE(#fmiX "Set" #St, CAN_SAVE)                                                                      \
        return FINISH(values_set_state(instance, #fmiX "Set" #St, FMUState), instance->state);                   \
    }                                                                                                            \
    fmiX##Status fmiX##Free##St(InstanceType c, fmiX##St *FMUState) {                                            \
        INSTANCE(#fmiX "Free" #St, ANY_STATE)                                                                    \
        return (fmiX##Status)values_free_state(instance, #fmiX "Free" #St, FMUState);                            \
    }                                                                                                            \
    fmiX##Status fmiX##Serialized##St##Size(InstanceType c, fmiX##St FMUState, size_t *size) {                   \
        INSTANCE(#fmiX "Serialized" #St "Size", ANY_STATE)                                                       \
        return (fmiX##Status)values_serialise_state(instance, #fmiX "Serialized" #St "Size", FMUState, NULL,     \
                                                    size);                                                       \
    }                                                                                                            \
    fmiX##Status fmiX##Serialize##St(InstanceType c, fmiX##St FMUState, fmiX##Byte serializedState[],            \
                                     size_t size) {                                                              \
        INSTANCE(#fmiX "Serialize" #St, ANY_STATE)                                                               \
        return (fmiX##Status)values_serialise_state(instance, #fmiX "Serialize" #St, FMUState,                   \
                                                    (unsigned char *)serializedState, &size);                    \
    }                                                                                                            \
    fmiX##Status fmiX##Deserialize##St(InstanceType c, const fmiX##Byte serializedState[], size_t size,          \
                                       fmiX##St *FMUState) {                                                     \
        INSTANCE(#fmiX #Deserialize #St, ANY_STATE)                                                              \
        return (fmiX##Status)values_deserialise_state(instance, #fmiX #Deserialize #St,                          \
                                                      (const unsigned char *)serializedState, size, FMUState);   \
    }

/* Free what the last get of Strings returned. */
void instance_release_strings(Instance *instance);

/* slave.exit_initialization_mode(), then the fast path's binding: SLAVE_OK or SLAVE_ERROR. */
int instance_exit_initialization(Instance *instance, const char *function);

/* (time, step_size) as a new tuple for do_step, or NULL. GIL held. */
PyObject *instance_step_arguments(double time, double step_size);

/* ---- values.c ---------------------------------------------------------------------------- */

/* The C types of the FMI value arrays. */
typedef enum {
    VALUE_DOUBLE,      /* fmi2Real, fmi3Float64 */
    VALUE_INT32,       /* fmi2Integer (int), fmi3Int32 */
    VALUE_INT64,       /* fmi3Int64 */
    VALUE_UINT64,      /* fmi3UInt64 (an int, or pythonfmu3's ctypes.c_uint64) */
    VALUE_INT_BOOLEAN, /* fmi2Boolean: int, fmi2True or fmi2False */
    VALUE_BOOL,        /* fmi3Boolean: bool */
    VALUE_STRING,      /* fmi2String, fmi3String: owned by the instance until the next get */
} ValueType;

/* getter(vrs) through the slave: its n_values values into out (at positions where[i], or
 * 0..n_values-1). SLAVE_OK or SLAVE_ERROR (logged). */
int values_get(Instance *instance, const char *function, const char *getter, ValueType type, const uint32_t vr[],
               size_t nvr, void *out, size_t n_values, const size_t *where);

/* setter(vrs, values) through the slave, the values read from in (at positions where[i], or
 * 0..n_values-1). SLAVE_OK or SLAVE_ERROR (logged). */
int values_set(Instance *instance, const char *function, const char *setter, ValueType type, const uint32_t vr[],
               size_t nvr, const void *in, size_t n_values, const size_t *where);

/* FMU states: the slave's _get_fmu_state() object, held as the fmi2FMUstate / fmi3FMUState.
 * Each returns SLAVE_OK or SLAVE_ERROR (logged). */
int values_get_state(Instance *instance, const char *function, void **state);
int values_set_state(Instance *instance, const char *function, void *state);
int values_free_state(Instance *instance, const char *function, void **state);
/* The serialised state's length into *size, and (if out) its bytes, if *size allows. */
int values_serialise_state(Instance *instance, const char *function, void *state, unsigned char *out, size_t *size);
int values_deserialise_state(Instance *instance, const char *function, const unsigned char *bytes, size_t size,
                             void **state);

#endif
