/* What fmi3_functions.c and fmi3_values.c share: the instance of both versions (instance.h)
 * and the FMI 3 form of a call's start and end. */
#ifndef FASCDF_FMI3_INSTANCE_H
#define FASCDF_FMI3_INSTANCE_H

#include "fmi3Functions.h"
#include "instance.h"

/* Defines `instance` from the call's c, or returns fmi3Error (NULL, or not allowed now). */
#define INSTANCE(function, states) INSTANCE_OR_RETURN(function, states, fmi3Error)

/* The call's status; OK/Warning move to `next`, an Error to the Error state. */
#define FINISH(status, next) ((fmi3Status)instance_finish(instance, status, next))

#endif
