/* The FMI 2 instance shared by fmi2_functions.c (lifecycle) and fmi2_values.c (values). */
#ifndef FASCDF_FMI2_INSTANCE_H
#define FASCDF_FMI2_INSTANCE_H

#include "fmi2Functions.h"
#include "slave.h"

typedef enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION_MODE = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    STEP_FAILED = 1 << 3,
    TERMINATED = 1 << 4,
    ERROR_STATE = 1 << 5,
} State;

#define ANY_STATE (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR_STATE)
#define CAN_GET ANY_STATE
#define CAN_SET (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE)
#define CAN_SAVE (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED)

typedef struct {
    Slave slave;
    char *name;
    fmi2CallbackFunctions callbacks;
    State state;
    double last_successful_time;
    char **strings; /* what the last fmi2GetString returned, owned here */
    size_t string_count;
} Instance;

/* 0 (after logging why) if `function` may not be called in the instance's state. */
int fmi2_allowed(Instance *instance, const char *function, unsigned states);

/* The status a call returns; OK/Warning move to `next`, an Error to the Error state. */
fmi2Status fmi2_finish(Instance *instance, int status, State next);

/* Free what the last fmi2GetString returned. */
void fmi2_release_strings(Instance *instance);

#define INSTANCE(function, states)                                          \
    Instance *instance = (Instance *)c;                                     \
    if (!instance) return fmi2Error;                                        \
    if (!fmi2_allowed(instance, function, states)) return fmi2Error;

#endif
