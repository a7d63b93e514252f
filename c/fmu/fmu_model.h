/*
 * fmu_model.h - what a block gives the shared FMI layer, and what the layer gives a block.
 *
 * The FMI 2 and FMI 3 Co-Simulation layers (fmi2_cs.c, fmi3_cs.c) and the generator of
 * modelDescription.xml (tools/gen_model_description.c) are written once; a block is a
 * folder with
 *   - config.h:    the indices of its variables in its table (enum, table order);
 *   - variables.c: the table itself, `const fmu_model FMU_MODEL` (names, types, causality,
 *                  variability, shape, start values, units, descriptions, dependencies);
 *   - model.c:     the three hooks below, on top of its numerics (a core with no FMI).
 * The same table drives the runtime (types, what may be set when, start values) and the
 * XML, so they cannot disagree.
 *
 * Values live in flat arrays indexed by the scalar index: the position of a scalar in the
 * FMI 2 variable list, where an array variable W (4 x 4) is the sixteen scalars W[1,1],
 * W[1,2], ... (row-major, 1-based names, like the pythonfmu blocks). FMI 2 value references
 * are these scalar indices; FMI 3 value references are 1 + the table index (0 is `time`),
 * an array being one variable.
 */
#ifndef FASCDF_FMU_MODEL_H
#define FASCDF_FMU_MODEL_H

#include <stddef.h>

#include "fmi_contract.h" /* the states and the table of what is allowed in each */

/* Status codes: the numbers of fmi2Status and fmi3Status, which agree. */
typedef enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 } fmu_status;

/* FMU_BOOLEAN: no block has one; it lets the Boolean get/set calls refuse every variable
   by the same type check. */
typedef enum { FMU_REAL, FMU_INTEGER, FMU_STRING, FMU_BOOLEAN } fmu_type;
/* FMU_LOCAL: a Model Exchange state that is no output, or a state derivative. */
typedef enum { FMU_PARAMETER, FMU_CALCULATED_PARAMETER, FMU_INPUT, FMU_OUTPUT, FMU_LOCAL } fmu_causality;
typedef enum { FMU_FIXED, FMU_CONTINUOUS } fmu_variability;

/* The end of a dependency list (lists hold table indices, ascending). */
#define FMU_END (-1)

typedef struct {
    const char *name;               /* FMI 3 name; FMI 2 element names are name[i] or name[i,j] */
    fmu_type type;
    fmu_causality causality;
    fmu_variability variability;
    int rows, cols;                 /* 0, 0: scalar; n, 0: vector of n; n, m: n x m matrix */
    const double *real_start;       /* one value per element; NULL for outputs (no start) */
    int integer_start;
    const char *string_start;
    const char *unit;               /* NULL: none */
    const char *description;        /* of the variable (FMI 3) and of a scalar (FMI 2) */
    const char *element_description; /* FMI 2 elements: printf format taking the 1-based index
                                        (vector) or row and column (matrix) */
    const int *output_dependencies;  /* outputs: what they depend on in step mode (inputs) */
    const int *me_dependencies;      /* outputs and locals in Model Exchange: inputs and continuous
                                        states (NULL: the block has no Model Exchange) */
    const int *initial_dependencies; /* outputs and calculated parameters: at initialisation */
    int has_min, has_max;            /* declared range (FMI min/max), as the Python block declares it */
    double min, max;
    int is_derivative, state;        /* Model Exchange: the derivative of variable `state` (same shape) */
    const char *choices;             /* String parameters: the values accepted, space-separated
                                        (a fascdf tool annotation); NULL: none declared */
} fmu_variable;

typedef struct {
    const char *identifier;          /* modelName = modelIdentifier, e.g. "CdfObserverC" */
    const char *description;
    const char *author;
    const fmu_variable *variables;
    int n_variables;
    size_t state_size;               /* bytes of the block's numerical state (zeroed) */
} fmu_model;

/* The block's table (its variables.c). */
extern const fmu_model FMU_MODEL;

/* Number of scalars of a variable (1 for a scalar). */
static inline int fmu_element_count(const fmu_variable *v)
{
    if (v->rows == 0) {
        return 1;
    }
    return v->cols == 0 ? v->rows : v->rows * v->cols;
}

/* Where an instance is (the FMI 2 and FMI 3 state machines map onto these). */
typedef enum {
    FMU_INSTANTIATED = CONTRACT_INSTANTIATED,
    FMU_INITIALIZATION_MODE = CONTRACT_INITIALIZATION_MODE,
    FMU_STEP_MODE = CONTRACT_STEP_MODE,       /* FMI 2 StepComplete, FMI 3 Step Mode */
    FMU_STEP_FAILED = CONTRACT_STEP_DISCARDED, /* after a discarded step (FMI 2 StepFailed) */
    FMU_TERMINATED = CONTRACT_TERMINATED,
    FMU_ERROR_STATE = CONTRACT_ERROR,
    FMU_EVENT_MODE = CONTRACT_EVENT_MODE,                     /* Model Exchange */
    FMU_CONTINUOUS_TIME_MODE = CONTRACT_CONTINUOUS_TIME_MODE /* Model Exchange */
} fmu_state;

#define FMU_LOG_CATEGORIES CONTRACT_LOG_CATEGORY_COUNT /* CONTRACT_LOG_CATEGORIES, in that order */
typedef struct fmu_instance fmu_instance;

struct fmu_instance {
    int fmi_version;                 /* 2 or 3 */
    int model_exchange;              /* instantiated for Model Exchange (else Co-Simulation) */
    int stale;                       /* Model Exchange: states, time or inputs changed since the
                                        outputs and derivatives were computed */
    char *name;
    fmu_state state;
    /* memory: the importer's (FMI 2) or calloc/free (FMI 3) */
    void *(*allocate)(size_t count, size_t size);
    void (*release)(void *pointer);
    /* logging: the layer's function hands a formatted message to the importer */
    void (*emit)(const fmu_instance *c, fmu_status status, const char *category, const char *message);
    void *host_environment;
    void (*host_logger)(void);       /* the importer's logger, cast back by the layer */
    int logging_on;
    int category_on[FMU_LOG_CATEGORIES];
    /* time */
    double start_time;
    int stop_defined;                /* a stop time was set (fmi2SetupExperiment, fmi3EnterInitializationMode) */
    double stop_time;
    double time;                     /* the communication point the values belong to */
    double last_successful_time;
    /* values by scalar index (only the array of the variable's type is used) */
    int n_scalars;
    double *real;
    int *integer;
    char **string;
    int *offset;                     /* table index -> scalar index of its first element */
    int *owner;                      /* scalar index -> table index */
    void *model;                     /* the block's state, FMU_MODEL.state_size bytes */
    char message[4096];              /* scratch for log messages */
};

/* --- what the layer gives a block ------------------------------------------------------ */

/* Values by table index (k: 0-based element, row-major for matrices). */
double *fmu_reals(fmu_instance *c, int variable);
const char *fmu_string(const fmu_instance *c, int variable);
int fmu_integer(const fmu_instance *c, int variable);

/* Are all Real inputs finite? If not, log "input NAME is non-finite (x) at t = t" (status
   Error, as the pythonfmu blocks do) and return 0: the block then refuses the step. */
int fmu_inputs_finite(fmu_instance *c, double t);

/* Log "Identifier: text" (errors always, other statuses when logging is on for them). */
void fmu_log(fmu_instance *c, fmu_status status, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* --- what a block gives the layer (its model.c) ----------------------------------------- */

/* Initialisation mode: recompute the outputs (and calculated parameters) from the values
   set so far; called on entering it and after every set in it. Must not fail. */
void model_initialization_outputs(fmu_instance *c);

/* fmi2/3ExitInitializationMode: check every parameter and build the block. On a problem
   write "; "-separated messages naming each offending parameter and its rule into
   problems (always NUL-terminated) and return how many there were; 0: ready to step, with
   the outputs at the start time published. */
int model_configure(fmu_instance *c, char *problems, size_t size);

/* Advance from time t by h > 0. FMU_OK, or FMU_DISCARD after logging why (a non-finite
   input or state), or FMU_ERROR after logging why. */
fmu_status model_do_step(fmu_instance *c, double t, double h);

/* Model Exchange: the outputs and state derivatives from the continuous states (their
   variables' values), the inputs and c->time. Called before a get when something changed. */
void model_me_evaluate(fmu_instance *c);

/* Model Exchange, event mode (after initialisation and at every event): update what is
   discrete (the block's branch of a non-smooth input), then 1 and the next time event in
   *next_time, or 0 if there is none. */
int model_me_event(fmu_instance *c, double *next_time);

/* The exact partial derivative of the scalar `unknown` (an output or a state derivative)
   with respect to the scalar `known` (an input or a continuous state), at the current
   values (model_me_evaluate has run). */
double model_me_partial(fmu_instance *c, int unknown, int known);

#endif
