/* What fmi2_functions.c and fmi2_values.c share: the instance of both versions (instance.h)
 * and the FMI 2 form of a call's start and end. */
#ifndef FASCDF_FMI2_INSTANCE_H
#define FASCDF_FMI2_INSTANCE_H

#include "fmi2Functions.h"
#include "instance.h"

/* Defines `instance` from the call's c, or returns fmi2Error (NULL, or not allowed now). */
#define INSTANCE(function, states) INSTANCE_OR_RETURN(function, states, fmi2Error)

/* The call's status; OK/Warning move to `next`, an Error to the Error state. */
#define FINISH(status, next) ((fmi2Status)instance_finish(instance, status, next))

#endif
