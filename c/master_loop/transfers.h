/* The value transfers of a component and the recording (ml_transfer: one fmi2SetReal / fmi2GetReal /
 * fmi3{Set,Get}Float{64,32} call), shared by the step loop (master_loop.c) and the
 * continuous loop (continuous_loop.c). Internal to the library (not exported).
 */
#ifndef FASCDF_MASTER_LOOP_TRANSFERS_H
#define FASCDF_MASTER_LOOP_TRANSFERS_H

#include "fmi3FunctionTypes.h"
#include "master_loop.h"

/* Copy the component's in_values into the transfer's raw buffer as the FMU takes them, and set them. */
fmi3Status ml_transfer_set(const ml_component *c, const ml_transfer *t);
/* Get the values and copy them into the component's out_values. */
fmi3Status ml_transfer_get(const ml_component *c, const ml_transfer *t);

/* After step `done` (steps done so far): a row of times and samples every record_interval
   steps; 1 when the record is full (a bug on the Python side), else 0. */
int ml_record(ml_system *s, int64_t done);

#endif
