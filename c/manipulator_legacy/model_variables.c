/*
 * model_variables.c - the variable table of ManipulatorC (see model_variables.h).
 *
 * Names, descriptions, units and start values are those of the Python FMU
 * `Manipulator` (plant_fmu/manipulator_slave.py, fascdf_common/manipulator_interface.py);
 * tests/test_c_plant.py checks that the two interfaces are identical.
 */
#include <stddef.h>

#include "model_variables.h"

/* Entry builders. Designated initialisers tie every row to its value reference. */
#define OUTPUT(vr, name, unit, description) \
    [vr] = { name, MC_REAL, MC_OUTPUT, MC_CONTINUOUS, 0, 0.0, 0, NULL, unit, description }
#define INPUT(vr, name, start, unit, description) \
    [vr] = { name, MC_REAL, MC_INPUT, MC_CONTINUOUS, 1, start, 0, NULL, unit, description }
#define REAL_PARAMETER(vr, name, start, unit, description) \
    [vr] = { name, MC_REAL, MC_PARAMETER, MC_FIXED, 1, start, 0, NULL, unit, description }
#define INTEGER_PARAMETER(vr, name, start, description) \
    [vr] = { name, MC_INTEGER, MC_PARAMETER, MC_FIXED, 1, 0.0, start, NULL, NULL, description }
#define STRING_PARAMETER(vr, name, start, description) \
    [vr] = { name, MC_STRING, MC_PARAMETER, MC_FIXED, 1, 0.0, 0, start, NULL, description }

#define W_ENTRY(i, j, start)                                                            \
    REAL_PARAMETER(VR_W_##i##_##j, "W[" #i "," #j "]", start, NULL,                     \
                   "Exosystem matrix W (16), row " #i ", column " #j " (leading q x q block used)")
#define S_ENTRY(j, start) \
    REAL_PARAMETER(VR_S_##j, "S[" #j "]", start, NULL, "Output row S of (16), entry " #j ": d1 = S mu")
#define MU0_ENTRY(j, start) \
    REAL_PARAMETER(VR_mu0_##j, "mu0[" #j "]", start, NULL, "Exosystem initial state mu(0), entry " #j)

const mc_variable MC_VARIABLES[MC_N_VARIABLES] = {
    INPUT(VR_u, "u", 0.0, "N.m", "Control torque, held over the communication step"),
    OUTPUT(VR_y, "y", "rad", "Link angle"),
    OUTPUT(VR_y_dot, "y_dot", "rad/s", "Link angular velocity"),
    OUTPUT(VR_d1, "d1", "rad/s2", "Disturbance d1 = S mu from the exosystem (16)"),
    OUTPUT(VR_d2, "d2", "rad/s2", "Bounded disturbance d2"),
    /* Physical parameters of (30); defaults from Section 5 of the paper. */
    REAL_PARAMETER(VR_a, "a", 0.03, "kg.m2", "Rotational inertia of the link"),
    REAL_PARAMETER(VR_sigma, "sigma", 0.12, "N.m.s/rad", "Damping coefficient"),
    REAL_PARAMETER(VR_M, "M", 0.1, "kg", "Link mass"),
    REAL_PARAMETER(VR_g, "g", 9.8, "m/s2", "Gravitational acceleration"),
    REAL_PARAMETER(VR_l, "l", 0.15, "m", "Distance from the joint axis to the centre of mass"),
    REAL_PARAMETER(VR_y0, "y0", 0.5, "rad", "Initial link angle y(0)"),
    REAL_PARAMETER(VR_y_dot0, "y_dot0", -0.2, "rad/s", "Initial angular velocity y'(0)"),
    /* Exosystem (16); defaults: the paper's sinusoid (48). */
    INTEGER_PARAMETER(VR_q, "q", 2, "Dimension of the disturbance model (16), 1..4"),
    W_ENTRY(1, 1, 0.0), W_ENTRY(1, 2, 1.0), W_ENTRY(1, 3, 0.0), W_ENTRY(1, 4, 0.0),
    W_ENTRY(2, 1, -1.0), W_ENTRY(2, 2, 0.0), W_ENTRY(2, 3, 0.0), W_ENTRY(2, 4, 0.0),
    W_ENTRY(3, 1, 0.0), W_ENTRY(3, 2, 0.0), W_ENTRY(3, 3, 0.0), W_ENTRY(3, 4, 0.0),
    W_ENTRY(4, 1, 0.0), W_ENTRY(4, 2, 0.0), W_ENTRY(4, 3, 0.0), W_ENTRY(4, 4, 0.0),
    S_ENTRY(1, 0.0), S_ENTRY(2, 1.0), S_ENTRY(3, 0.0), S_ENTRY(4, 0.0),
    MU0_ENTRY(1, 1.0), MU0_ENTRY(2, -1.0), MU0_ENTRY(3, 0.0), MU0_ENTRY(4, 0.0),
    /* Bounded disturbance d2 and the integrator. */
    STRING_PARAMETER(VR_d2_shape, "d2_shape", "triangle", "Shape of d2: triangle, square, sine, none"),
    REAL_PARAMETER(VR_d2_amplitude, "d2_amplitude", 2.0, "rad/s2", "Peak value of d2"),
    REAL_PARAMETER(VR_d2_frequency, "d2_frequency", 2.0, "Hz", "Frequency of d2"),
    REAL_PARAMETER(VR_max_substep, "max_substep", 1e-4, "s", "Largest internal RK4 sub-step"),
};

const mc_dependencies MC_INITIAL_DEPENDENCIES[MC_N_OUTPUTS] = {
    { VR_y, 1, { VR_y0 } },
    { VR_y_dot, 1, { VR_y_dot0 } },
    { VR_d1, 9, { VR_q, VR_S_1, VR_S_2, VR_S_3, VR_S_4, VR_mu0_1, VR_mu0_2, VR_mu0_3, VR_mu0_4 } }, /* S mu0 */
    { VR_d2, 3, { VR_d2_shape, VR_d2_amplitude, VR_d2_frequency } }, /* d2(start time) */
};

/* Base-unit exponents (kg, m, s, rad), as fascdf_common/fmi_slave.py defines them. */
const mc_unit MC_UNITS[MC_N_UNITS] = {
    { "Hz", 0, 0, -1, 0 },
    { "N.m", 1, 2, -2, 0 },
    { "N.m.s/rad", 1, 2, -1, -1 },
    { "kg", 1, 0, 0, 0 },
    { "kg.m2", 1, 2, 0, 0 },
    { "m", 0, 1, 0, 0 },
    { "m/s2", 0, 1, -2, 0 },
    { "rad", 0, 0, 0, 1 },
    { "rad/s", 0, 0, -1, 1 },
    { "rad/s2", 0, 0, -2, 1 },
    { "s", 0, 0, 1, 0 },
};

const char *const MC_LOG_CATEGORIES[MC_N_LOG_CATEGORIES] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll",
};

const char *const MC_LOG_CATEGORY_DESCRIPTIONS[MC_N_LOG_CATEGORIES] = {
    "Log messages with fmi2Warning status.",
    "Log messages with fmi2Discard status.",
    "Log messages with fmi2Error status.",
    "Log messages with fmi2Fatal status.",
    "Log all messages.",
};
