/*
 * model_variables.h - the FMI interface of ManipulatorC, as data.
 *
 * One table (model_variables.c) describes every FMI variable; it is the single source
 * of truth for both the runtime (fmi2_manipulator.c: types, causality, start values,
 * which variables may be set when) and the build-time generator of modelDescription.xml
 * (tools/gen_model_description.c). The interface mirrors the Python FMU `Manipulator`
 * (plant_fmu/manipulator_slave.py) variable for variable, in the same order.
 *
 * Value references are the positions in the table (0 .. MC_N_VARIABLES - 1), i.e. the
 * same numbers the Python FMU uses.
 */
#ifndef MANIPULATORC_MODEL_VARIABLES_H
#define MANIPULATORC_MODEL_VARIABLES_H

#define MC_MODEL_IDENTIFIER "ManipulatorC"
#define MC_MODEL_DESCRIPTION \
    "Single-link robotic manipulator (30) with heterogeneous disturbances d1 (exosystem) and d2 (bounded)"
#define MC_AUTHOR "fascdf"

/* Largest disturbance model carried; q selects the leading q x q block of W. */
#define MC_Q_MAX 4

/* Value references (= table index). */
enum {
    VR_u, VR_y, VR_y_dot, VR_d1, VR_d2,
    VR_a, VR_sigma, VR_M, VR_g, VR_l,
    VR_y0, VR_y_dot0,
    VR_q,
    VR_W_1_1, VR_W_1_2, VR_W_1_3, VR_W_1_4,
    VR_W_2_1, VR_W_2_2, VR_W_2_3, VR_W_2_4,
    VR_W_3_1, VR_W_3_2, VR_W_3_3, VR_W_3_4,
    VR_W_4_1, VR_W_4_2, VR_W_4_3, VR_W_4_4,
    VR_S_1, VR_S_2, VR_S_3, VR_S_4,
    VR_mu0_1, VR_mu0_2, VR_mu0_3, VR_mu0_4,
    VR_d2_shape, VR_d2_amplitude, VR_d2_frequency, VR_max_substep,
    MC_N_VARIABLES
};

/* W[i,j] (1-based) -> value reference; S[j], mu0[j] likewise. */
#define VR_W(i, j) (VR_W_1_1 + ((i) - 1) * MC_Q_MAX + ((j) - 1))
#define VR_S(j) (VR_S_1 + ((j) - 1))
#define VR_MU0(j) (VR_mu0_1 + ((j) - 1))

typedef enum { MC_REAL, MC_INTEGER, MC_BOOLEAN, MC_STRING } mc_type;
typedef enum { MC_PARAMETER, MC_CALCULATED_PARAMETER, MC_INPUT, MC_OUTPUT } mc_causality;
typedef enum { MC_FIXED, MC_TUNABLE, MC_DISCRETE, MC_CONTINUOUS } mc_variability;

typedef struct {
    const char *name;           /* FMI name (structured naming convention) */
    mc_type type;
    mc_causality causality;
    mc_variability variability;
    int has_start;              /* 0 for outputs (initial = "calculated") */
    double real_start;          /* start value by type; the others are unused */
    int integer_start;
    const char *string_start;
    const char *unit;           /* NULL: no unit */
    const char *description;
} mc_variable;

extern const mc_variable MC_VARIABLES[MC_N_VARIABLES];

/*
 * ModelStructure. No output depends directly on the input u (u enters y'' only), so the
 * <Outputs> dependency lists are empty. <InitialUnknowns>: the parameters each output
 * depends on when initialisation ends (as the Python FMU declares them).
 */
#define MC_N_OUTPUTS 4
#define MC_MAX_DEPENDENCIES 9
typedef struct {
    int unknown;                       /* value reference of the output */
    int count;
    int known[MC_MAX_DEPENDENCIES];    /* value references, ascending */
} mc_dependencies;

extern const mc_dependencies MC_INITIAL_DEPENDENCIES[MC_N_OUTPUTS];

/* A UnitDefinition: exponents of the SI base units it is made of. */
typedef struct {
    const char *name;
    int kg, m, s, rad;
} mc_unit;

#define MC_N_UNITS 11
extern const mc_unit MC_UNITS[MC_N_UNITS]; /* sorted by name (byte order) */

/* DefaultExperiment, as written in modelDescription.xml (Section 5.1 of the paper). */
#define MC_DEFAULT_START_TIME "0.0"
#define MC_DEFAULT_STOP_TIME "30.0"
#define MC_DEFAULT_STEP_SIZE "0.0001"

/* LogCategories (same as the Python FMU's). */
#define MC_N_LOG_CATEGORIES 5
extern const char *const MC_LOG_CATEGORIES[MC_N_LOG_CATEGORIES];
extern const char *const MC_LOG_CATEGORY_DESCRIPTIONS[MC_N_LOG_CATEGORIES];

#endif
