/*
 * fmu_table.h - entry builders for a block's variable table (its variables.c).
 *
 * Each builder is one fmu_variable initialiser; a table is an array indexed by the block's
 * enum (config.h) with designated initialisers, so every row is tied to its index:
 *
 *     [V_u] = FMU_REAL_INPUT("u", 0.0, "N.m", "Control torque, held over the communication step"),
 *
 * Start values and dependency lists are compound literals (static storage at file scope).
 */
#ifndef FASCDF_FMU_TABLE_H
#define FASCDF_FMU_TABLE_H

#include "fmu_model.h"

/* A start-value list and a dependency list (table indices, ascending). */
#define FMU_STARTS(...) ((const double[]){ __VA_ARGS__ })
#define FMU_DEPENDS(...) ((const int[]){ __VA_ARGS__, FMU_END })
#define FMU_NO_DEPENDENCIES ((const int[]){ FMU_END })

#define FMU_REAL_INPUT(NAME, START, UNIT, DESCRIPTION)                                           \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_INPUT, .variability = FMU_CONTINUOUS,      \
      .real_start = FMU_STARTS(START), .unit = UNIT, .description = DESCRIPTION }

#define FMU_REAL_OUTPUT(NAME, UNIT, DESCRIPTION, STEP_DEPENDENCIES, INITIAL_DEPENDENCIES)         \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_OUTPUT, .variability = FMU_CONTINUOUS,     \
      .unit = UNIT, .description = DESCRIPTION, .output_dependencies = STEP_DEPENDENCIES,          \
      .initial_dependencies = INITIAL_DEPENDENCIES }

#define FMU_REAL_VECTOR_OUTPUT(NAME, N, DESCRIPTION, ELEMENT_DESCRIPTION, STEP_DEPENDENCIES,      \
                               INITIAL_DEPENDENCIES)                                              \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_OUTPUT, .variability = FMU_CONTINUOUS,     \
      .rows = N, .description = DESCRIPTION, .element_description = ELEMENT_DESCRIPTION,          \
      .output_dependencies = STEP_DEPENDENCIES, .initial_dependencies = INITIAL_DEPENDENCIES }

#define FMU_REAL_PARAMETER(NAME, START, UNIT, DESCRIPTION)                                       \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_PARAMETER, .variability = FMU_FIXED,       \
      .real_start = FMU_STARTS(START), .unit = UNIT, .description = DESCRIPTION }

#define FMU_REAL_VECTOR_PARAMETER(NAME, N, STARTS, DESCRIPTION, ELEMENT_DESCRIPTION)              \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_PARAMETER, .variability = FMU_FIXED,       \
      .rows = N, .real_start = STARTS, .description = DESCRIPTION,                                \
      .element_description = ELEMENT_DESCRIPTION }

#define FMU_REAL_MATRIX_PARAMETER(NAME, ROWS, COLS, STARTS, DESCRIPTION, ELEMENT_DESCRIPTION)     \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_PARAMETER, .variability = FMU_FIXED,       \
      .rows = ROWS, .cols = COLS, .real_start = STARTS, .description = DESCRIPTION,               \
      .element_description = ELEMENT_DESCRIPTION }

#define FMU_REAL_VECTOR_CALCULATED(NAME, N, DESCRIPTION, ELEMENT_DESCRIPTION, INITIAL_DEPENDENCIES) \
    { .name = NAME, .type = FMU_REAL, .causality = FMU_CALCULATED_PARAMETER,                      \
      .variability = FMU_FIXED, .rows = N, .description = DESCRIPTION,                            \
      .element_description = ELEMENT_DESCRIPTION, .initial_dependencies = INITIAL_DEPENDENCIES }

#define FMU_INTEGER_PARAMETER(NAME, START, DESCRIPTION)                                          \
    { .name = NAME, .type = FMU_INTEGER, .causality = FMU_PARAMETER, .variability = FMU_FIXED,    \
      .integer_start = START, .description = DESCRIPTION }

#define FMU_STRING_PARAMETER(NAME, START, DESCRIPTION)                                           \
    { .name = NAME, .type = FMU_STRING, .causality = FMU_PARAMETER, .variability = FMU_FIXED,     \
      .string_start = START, .description = DESCRIPTION }

#endif
