/*
 * fmu_text.h - number formatting and problem lists, shared by the blocks, the FMI layers
 * and the modelDescription.xml generator.
 */
#ifndef FASCDF_FMU_TEXT_H
#define FASCDF_FMU_TEXT_H

#include <stddef.h>

/*
 * x as Python's repr(float) writes it: the shortest digits that read back to x, in fixed
 * notation for decimal exponents -4..15 ("0.0001", "2.0", "-0.2"), else with an exponent
 * ("1e-05", "1.5e+16"); "nan", "inf", "-inf". Messages then read like the Python blocks'.
 * Needs at least 32 bytes.
 */
void fmu_format_double(double x, char *buffer, size_t size);

/* Accumulates "; "-separated problem messages into a fixed buffer (truncated if full). */
typedef struct {
    char *buffer;
    size_t size;
    size_t length;
    int count;
} fmu_problems;

void fmu_problems_init(fmu_problems *list, char *buffer, size_t size);

void fmu_problem(fmu_problems *list, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* "name must be finite, got x" unless x is finite; returns 1 if finite. */
int fmu_check_finite(fmu_problems *list, const char *name, double x);

#endif
