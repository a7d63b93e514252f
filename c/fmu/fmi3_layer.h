/*
 * fmi3_layer.h - helpers shared by fmi3_cs.c and fmi3_unsupported.c.
 */
#ifndef FASCDF_FMI3_LAYER_H
#define FASCDF_FMI3_LAYER_H

#include "fmi3Functions.h"

/* Report an error before (or instead of) an instance: "Identifier: function: text". */
void fmi3_log_without_instance(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logger,
                               const char *function, const char *text);

/* A get or set of a type no variable of this FMU has (Float32, Int8, ..., Boolean, Binary):
   only an empty request succeeds; otherwise Error naming the variable and its type. */
fmi3Status fmi3_refuse_type(fmi3Instance instance, const char *function, const fmi3ValueReference vr[],
                            size_t nvr, const char *type, int setting);

#endif
