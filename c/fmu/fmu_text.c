/*
 * fmu_text.c - number formatting and problem lists (see fmu_text.h).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_text.h"

void fmu_format_double(double x, char *buffer, size_t size)
{
    char scientific[40], digits[24], out[48];
    const char *mantissa;
    char *e;
    int precision, exponent, n_digits = 0, negative, length = 0, k;

    if (size == 0) {
        return;
    }
    if (isnan(x)) {
        snprintf(buffer, size, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(buffer, size, x > 0.0 ? "inf" : "-inf");
        return;
    }
    for (precision = 1; precision <= 17; ++precision) { /* the shortest digits that read back */
        snprintf(scientific, sizeof scientific, "%.*e", precision - 1, x);
        if (strtod(scientific, NULL) == x) {
            break;
        }
    }
    negative = scientific[0] == '-';
    mantissa = scientific + negative;
    e = strchr(scientific, 'e');
    exponent = e != NULL ? atoi(e + 1) : 0;
    for (; *mantissa != '\0' && *mantissa != 'e'; ++mantissa) {
        if (*mantissa >= '0' && *mantissa <= '9' && n_digits < (int)sizeof digits - 1) {
            digits[n_digits++] = *mantissa;
        }
    }
    digits[n_digits] = '\0';
    if (negative) {
        out[length++] = '-';
    }
    if (exponent >= -4 && exponent < 16) { /* fixed notation, at least one fractional digit */
        if (exponent >= 0) {
            for (k = 0; k <= exponent; ++k) {
                out[length++] = k < n_digits ? digits[k] : '0';
            }
            out[length++] = '.';
            if (n_digits > exponent + 1) {
                for (k = exponent + 1; k < n_digits; ++k) {
                    out[length++] = digits[k];
                }
            } else {
                out[length++] = '0';
            }
        } else {
            out[length++] = '0';
            out[length++] = '.';
            for (k = 0; k < -exponent - 1; ++k) {
                out[length++] = '0';
            }
            for (k = 0; k < n_digits; ++k) {
                out[length++] = digits[k];
            }
        }
        out[length] = '\0';
    } else {
        out[length++] = digits[0];
        if (n_digits > 1) {
            out[length++] = '.';
            for (k = 1; k < n_digits; ++k) {
                out[length++] = digits[k];
            }
        }
        snprintf(out + length, sizeof out - (size_t)length, "e%c%02d", exponent < 0 ? '-' : '+',
                 exponent < 0 ? -exponent : exponent);
    }
    snprintf(buffer, size, "%s", out);
}

void fmu_problems_init(fmu_problems *list, char *buffer, size_t size)
{
    list->buffer = buffer;
    list->size = size;
    list->length = 0;
    list->count = 0;
    if (size > 0) {
        buffer[0] = '\0';
    }
}

void fmu_problem(fmu_problems *list, const char *format, ...)
{
    va_list args;
    int written;
    list->count += 1;
    if (list->size == 0 || list->length + 1 >= list->size) {
        return; /* full: keep counting, the text is truncated */
    }
    if (list->count > 1) {
        written = snprintf(list->buffer + list->length, list->size - list->length, "; ");
        if (written > 0) {
            list->length += (size_t)written;
        }
        if (list->length >= list->size) {
            list->length = list->size - 1;
            return;
        }
    }
    va_start(args, format);
    written = vsnprintf(list->buffer + list->length, list->size - list->length, format, args);
    va_end(args);
    if (written > 0) {
        list->length += (size_t)written;
    }
    if (list->length >= list->size) {
        list->length = list->size - 1;
    }
}

int fmu_check_finite(fmu_problems *list, const char *name, double x)
{
    char text[32];
    if (isfinite(x)) {
        return 1;
    }
    fmu_format_double(x, text, sizeof text);
    fmu_problem(list, "%s must be finite, got %s", name, text);
    return 0;
}
