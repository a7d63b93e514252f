/* The master's compiled inner loop: the data it runs on.
 *
 * The Python master (fascdf/sim/master.py) builds these structures once per run from the
 * schedule it derived and hands them to ml_run(), which runs communication steps
 * [k_begin, k_end) and returns. fascdf/sim/native_loop.py mirrors every structure field by
 * field with ctypes; ml_layout() lets it check that both agree (ML_ABI_VERSION and sizes).
 */
#ifndef FASCDF_MASTER_LOOP_H
#define FASCDF_MASTER_LOOP_H

#include <stddef.h>
#include <stdint.h>

#define ML_ABI_VERSION 2

/* element type of a transfer's raw buffer */
enum { ML_FLOAT64 = 0, ML_FLOAT32 = 1 };

/* which call of a component failed (ml_outcome.call) */
enum { ML_CALL_SET = 0, ML_CALL_DO_STEP = 1, ML_CALL_GET = 2 };

/* why ml_run returned (ml_outcome.code) */
enum {
    ML_DONE = 0,          /* k_end reached */
    ML_STOPPED = 1,       /* the stop flag was set (Ctrl-C) before step k */
    ML_STATUS = 2,        /* an FMI call returned a status above Warning */
    ML_NON_FINITE = 3,    /* an output became NaN or infinite (the first offending one in order) */
    ML_BOUND = 4,         /* an output left its bound (|value| > bound; the first offending one) */
    ML_TERMINATED = 5,    /* fmi3DoStep set terminateSimulation or earlyReturn */
    ML_BAD_INPUT = 6      /* inconsistent structures (a bug on the Python side) */
};

/* One fmi2SetReal / fmi2GetReal / fmi3{Set,Get}{Float64,Float32} call. */
typedef struct {
    void *function;               /* the FMU's own function */
    const uint32_t *vrs;          /* value references */
    size_t nvr;
    void *raw;                    /* the values as the FMU takes them (double or float) */
    size_t n_raw;                 /* number of values (array elements count one each) */
    int32_t fmi_type;             /* ML_FLOAT64 or ML_FLOAT32 */
    int32_t n_positions;          /* 0: raw IS the component's value buffer, no copy */
    const int32_t *value_index;   /* raw[raw_index[i]] <-> values[value_index[i]] */
    const int32_t *raw_index;
} ml_transfer;

/* One component, in the master's step order. */
typedef struct {
    int32_t fmi_version;          /* 2 or 3 */
    int32_t n_in;                 /* inputs set before each doStep */
    void *instance;               /* fmi2Component / fmi3Instance */
    void *do_step;                /* fmi2DoStep / fmi3DoStep */
    double *in_values;            /* n_in: the values set, in the component's input order */
    int32_t n_held;               /* inputs that take their source's value at t_k */
    int32_t n_direct;             /* inputs that take it at t_k+1 (source stepped before) */
    const int32_t *held_position; /* position in in_values */
    const int32_t *held_slot;     /* source slot in ml_system.current */
    const double *held_scale;
    const int32_t *direct_position;
    const int32_t *direct_slot;
    const double *direct_scale;
    ml_transfer *sets;            /* n_sets calls that set in_values */
    int32_t n_sets;
    int32_t n_gets;
    ml_transfer *gets;            /* n_gets calls that fill out_values */
    double *out_values;           /* n_out outputs, copied to current[first_slot ...] */
    int32_t n_out;
    int32_t first_slot;
    /* fmi3DoStep's output arguments (fmi3Boolean is C99 bool, one byte); unused for FMI 2 */
    uint8_t *event_handling_needed;
    uint8_t *terminate_simulation;
    uint8_t *early_return;
    double *last_successful_time;
} ml_component;

/* The whole run: components, the exchange slots, recording and pacing. */
typedef struct {
    int32_t abi_version;
    int32_t n_components;
    ml_component *components;     /* in step order */
    double *current;              /* n_slots: every connected or recorded output */
    const double *bounds;         /* n_slots: |value| limit of each slot (+inf: none) */
    int32_t n_slots;
    int32_t n_record;
    const int32_t *record_slots;  /* n_record slots written per recorded row */
    int64_t record_interval;      /* a row every record_interval steps */
    double start_time;
    double step;                  /* t_k = start_time + k * step, never accumulated */
    double *times;                /* recorded rows: times[row] */
    double *samples;              /* recorded rows: samples[row * n_record + j], row-major */
    int64_t rows;                 /* rows written so far (in and out) */
    int64_t max_rows;
    volatile int32_t *stop_flag;  /* set (by the Python SIGINT handler) to stop before a step */
    /* pacing against the wall clock (period 0: as fast as possible) */
    double period;                /* wall seconds per step */
    int64_t origin_ns;            /* CLOCK_MONOTONIC of step 0's slot; 0: set at the first step */
    double *lateness;             /* per step k: seconds its start was after its slot (0 on time) */
    int64_t lateness_size;
    int64_t late_steps;           /* steps k > 0 that began after their slot */
    int64_t overruns;             /* ... by more than a whole period */
    double max_lateness;
    double total_lateness;
    /* optional profile (NULL: off): time stamp counter ticks per (component, call), in
       profile[3 * i + ML_CALL_*], and of whole steps in profile[3 * n_components] (waiting
       for a slot excluded); ml_ticks() converts them against the clock */
    int64_t *profile;
} ml_system;

/* Why ml_run returned, and where. */
typedef struct {
    int32_t code;                 /* ML_DONE, ML_STOPPED, ... */
    int32_t component;            /* index in ml_system.components */
    int32_t call;                 /* ML_CALL_SET, ML_CALL_DO_STEP, ML_CALL_GET */
    int32_t part;                 /* which transfer of the sets/gets */
    int32_t index;                /* ML_NON_FINITE, ML_BOUND: output index in the component */
    int32_t status;               /* ML_STATUS: the FMI status */
    int64_t steps_done;           /* steps completed; a failure happened in step steps_done */
    double value;                 /* ML_NON_FINITE, ML_BOUND: the offending value */
} ml_outcome;

#endif
