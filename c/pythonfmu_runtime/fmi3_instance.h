/* The FMI 3 instance shared by fmi3_functions.c (lifecycle) and fmi3_values.c (values). */
#ifndef FASCDF_FMI3_INSTANCE_H
#define FASCDF_FMI3_INSTANCE_H

#include "fmi3Functions.h"
#include "slave.h"

typedef enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION_MODE = 1 << 1,
    STEP_MODE = 1 << 2,
    STEP_DISCARDED = 1 << 3, /* the last fmi3DoStep returned Discard */
    TERMINATED = 1 << 4,
    ERROR_STATE = 1 << 5,
} State;

#define ANY_STATE (INSTANTIATED | INITIALIZATION_MODE | STEP_MODE | STEP_DISCARDED | TERMINATED | ERROR_STATE)
#define CAN_GET ANY_STATE
#define CAN_SET (INSTANTIATED | INITIALIZATION_MODE | STEP_MODE)
#define CAN_SAVE (INSTANTIATED | INITIALIZATION_MODE | STEP_MODE | STEP_DISCARDED | TERMINATED)

typedef struct {
    Slave slave;
    char *name;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    State state;
    char **strings; /* what the last fmi3GetString returned, owned here */
    size_t string_count;
} Instance;

/* 0 (after logging why) if `function` may not be called in the instance's state. */
int fmi3_allowed(Instance *instance, const char *function, unsigned states);

/* The status a call returns; OK/Warning move to `next`, an Error to the Error state. */
fmi3Status fmi3_finish(Instance *instance, int status, State next);

/* Free what the last fmi3GetString returned. */
void fmi3_release_strings(Instance *instance);

#define INSTANCE(function, states)                                          \
    Instance *instance = (Instance *)c;                                     \
    if (!instance) return fmi3Error;                                        \
    if (!fmi3_allowed(instance, function, states)) return fmi3Error;

#endif
