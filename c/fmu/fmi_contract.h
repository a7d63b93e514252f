/*
 * fmi_contract.h - the FMI contract of every fascdf FMU, written once for the compiled
 * layer (c/fmu) and the pythonfmu runtime (c/pythonfmu_runtime), FMI 2 and FMI 3:
 * the states, the table of which call is allowed in which state, and the checks of the
 * arguments of a step and of an experiment. Header-only (static functions), no FMI header:
 * statuses and states are plain ints, so both FMI versions and both layers include it.
 *
 * The states (bits, so that a row of the table is a mask):
 *   Instantiated, InitializationMode,
 *   StepMode        FMI 2 StepComplete, FMI 3 Step Mode,
 *   StepDiscarded   FMI 2 StepFailed; FMI 3: Step Mode after fmi3DoStep returned Discard
 *                   with terminateSimulation = true,
 *   Terminated, Error,
 *   EventMode, ContinuousTimeMode   Model Exchange (the compiled blocks; the pythonfmu runtime is
 *                   Co-Simulation only and never enters them).
 * fmi2DoStep never returns fmi2Pending, so FMI 2's StepInProgress and StepCanceled are
 * never entered; these FMUs have no event mode, clocks or configuration mode (FMI 3).
 *
 * Where the standards leave a choice, both layers make the one noted in the table:
 *   (1) FMI 3 has no state after a discarded step; after a Discard the block cannot go on
 *       (its state or an input is not finite), so FMI 3 asks the importer to stop
 *       (terminateSimulation = true) and, like FMI 2's StepFailed, accepts only gets,
 *       fmi3Terminate, reset and free.
 *   (2) FMI 3 does not name an Error state; after an Error both versions accept what FMI 2
 *       does: getting values (for diagnosis), reset and free. Terminate is not accepted
 *       (FMI 2's table; an importer frees or resets the instance).
 *   (3) A call in a state the table does not allow is an Error and puts the instance in
 *       the Error state (FMI 3 3.1: "the FMU must return fmi3Error"; FMI 2 alike).
 *   (4) currentCommunicationPoint must be where the previous step ended (after
 *       initialisation: the start time), within CONTRACT_ULPS units in the last place of
 *       the larger of the two: an importer that computes t = k h or t0 + k h instead of
 *       adding h is a rounding away. A step must not end after a stop time that was set
 *       (the same tolerance).
 *   (5) Model Exchange follows the state tables of FMI 2 (3.2.3) and FMI 3 (3.2): after
 *       fmiXExitInitializationMode the instance is in EventMode; fmi2NewDiscreteStates /
 *       fmi3UpdateDiscreteStates and the switch to ContinuousTimeMode are made there;
 *       states are set and time is advanced in ContinuousTimeMode (time also in EventMode),
 *       inputs are set in both. Getting states, derivatives and event indicators is answered
 *       in InitializationMode (the initial unknowns, from the parameters set so far),
 *       EventMode, ContinuousTimeMode, Terminated and Error; nominals also in Instantiated.
 *   (6) Directional derivatives are answered once the block is configured: by a Model
 *       Exchange instance after initialisation (not in InitializationMode, for the same
 *       reason); the Co-Simulation interface declares them not provided and refuses them.
 *   (7) An instance name that is NULL, empty or only white space (the standards require a
 *       name and leave the FMU's answer open) is refused: instantiation returns NULL after
 *       logging why.
 *   (8) fmiXSetDebugLogging with a category the FMU does not list (or a NULL one) is an Error
 *       (the Reference FMUs' choice) and changes no category; nCategories = 0 sets them all.
 *   (9) A get or set of a type no variable has succeeds for nValueReferences = 0 (an empty
 *       request is a valid call) and is an Error otherwise.
 */
#ifndef FASCDF_FMI_CONTRACT_H
#define FASCDF_FMI_CONTRACT_H

#include <float.h>
#include <math.h> /* isfinite (a macro) */
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmu_text.h" /* fmu_format_double: numbers as Python prints them, as the Python twins do */

#define CONTRACT_INSTANTIATED (1u << 0)
#define CONTRACT_INITIALIZATION_MODE (1u << 1)
#define CONTRACT_STEP_MODE (1u << 2)
#define CONTRACT_STEP_DISCARDED (1u << 3)
#define CONTRACT_TERMINATED (1u << 4)
#define CONTRACT_ERROR (1u << 5)
#define CONTRACT_EVENT_MODE (1u << 6)           /* Model Exchange */
#define CONTRACT_CONTINUOUS_TIME_MODE (1u << 7) /* Model Exchange */
#define CONTRACT_STATE_COUNT 8

/* The table: for each kind of call (a row), the states it is allowed in (x). */
#define CONTRACT_CALLS(ROW)                                                                                  \
    /*   call                       Inst Init Step Disc Term Err  Evt  Cont                                */ \
    ROW(SET_DEBUG_LOGGING,           1,   1,   1,   1,   1,   1,   1,   1) /* fmiXSetDebugLogging          */ \
    ROW(SETUP_EXPERIMENT,            1,   0,   0,   0,   0,   0,   0,   0) /* fmi2SetupExperiment          */ \
    ROW(ENTER_INITIALIZATION,        1,   0,   0,   0,   0,   0,   0,   0)                                   \
    ROW(EXIT_INITIALIZATION,         0,   1,   0,   0,   0,   0,   0,   0)                                   \
    ROW(SET,                         1,   1,   1,   0,   0,   0,   1,   1) /* causality decides too         */ \
    ROW(GET,                         0,   1,   1,   1,   1,   1,   1,   1) /* (2): in Error for diagnosis   */ \
    ROW(DO_STEP,                     0,   0,   1,   0,   0,   0,   0,   0) /* (1): not after a Discard      */ \
    ROW(CANCEL_STEP,                 0,   0,   0,   0,   0,   0,   0,   0) /* fmi2CancelStep: never pending */ \
    ROW(GET_STATUS,                  0,   0,   1,   1,   1,   0,   0,   0) /* fmi2Get*Status                */ \
    ROW(TERMINATE,                   0,   0,   1,   1,   0,   0,   1,   1) /* (2): not in Error             */ \
    ROW(RESET,                       1,   1,   1,   1,   1,   1,   1,   1)                                   \
    ROW(FREE,                        1,   1,   1,   1,   1,   1,   1,   1)                                   \
    ROW(FMU_STATE,                   1,   1,   1,   1,   1,   1,   1,   1) /* refused with a reason anyway  */ \
    /* Model Exchange (5)                                                                                */ \
    ROW(ENTER_EVENT_MODE,            0,   0,   0,   0,   0,   0,   0,   1)                                   \
    ROW(UPDATE_DISCRETE_STATES,      0,   0,   0,   0,   0,   0,   1,   0) /* fmi2NewDiscreteStates        */ \
    ROW(ENTER_CONTINUOUS_TIME_MODE,  0,   0,   0,   0,   0,   0,   1,   0)                                   \
    ROW(COMPLETED_INTEGRATOR_STEP,   0,   0,   0,   0,   0,   0,   0,   1)                                   \
    ROW(SET_TIME,                    0,   0,   0,   0,   0,   0,   1,   1)                                   \
    ROW(SET_CONTINUOUS_STATES,       0,   0,   0,   0,   0,   0,   0,   1)                                   \
    ROW(GET_CONTINUOUS_STATES,       0,   1,   0,   0,   1,   1,   1,   1) /* derivatives, indicators too */ \
    ROW(GET_NOMINALS,                1,   1,   0,   0,   1,   1,   1,   1)                                   \
    ROW(DIRECTIONAL_DERIVATIVE,      0,   0,   0,   0,   1,   1,   1,   1) /* (6)                          */

#define CONTRACT_ENUM_ENTRY(call, i, n, s, d, t, e, v, c) CONTRACT_##call,
typedef enum { CONTRACT_CALLS(CONTRACT_ENUM_ENTRY) CONTRACT_CALL_COUNT } contract_call;
#undef CONTRACT_ENUM_ENTRY

#define CONTRACT_MASK_ENTRY(call, i, n, s, d, t, e, v, c)                                          \
    ((i) * CONTRACT_INSTANTIATED | (n) * CONTRACT_INITIALIZATION_MODE | (s) * CONTRACT_STEP_MODE | \
     (d) * CONTRACT_STEP_DISCARDED | (t) * CONTRACT_TERMINATED | (e) * CONTRACT_ERROR |            \
     (v) * CONTRACT_EVENT_MODE | (c) * CONTRACT_CONTINUOUS_TIME_MODE),

static const unsigned CONTRACT_ALLOWED[CONTRACT_CALL_COUNT] = {CONTRACT_CALLS(CONTRACT_MASK_ENTRY)};
#undef CONTRACT_MASK_ENTRY

/* The standard's name of a state (one bit), for FMI `version` 2 or 3. */
static inline const char *contract_state_name(int version, unsigned state)
{
    static const char *const names[2][CONTRACT_STATE_COUNT] = {
        {"Instantiated", "InitializationMode", "StepComplete", "StepFailed", "Terminated", "Error", "EventMode",
         "ContinuousTimeMode"},
        {"Instantiated", "InitializationMode", "StepMode", "StepDiscarded", "Terminated", "Error", "EventMode",
         "ContinuousTimeMode"},
    };
    for (int bit = 0; bit < CONTRACT_STATE_COUNT; ++bit) {
        if (state == (1u << bit)) {
            return names[version == 3][bit];
        }
    }
    return "unknown";
}

/* Is `call` allowed in `state`? If not, the message: "FUNCTION: illegal call in state S". */
static inline int contract_allows(int version, contract_call call, unsigned state, const char *function,
                                  char *message, size_t size)
{
    if (state & CONTRACT_ALLOWED[call]) {
        return 1;
    }
    snprintf(message, size, "%s: illegal call in state %s", function, contract_state_name(version, state));
    return 0;
}

/* The larger of two magnitudes in units of the last place, for the tolerance of (4). */
#define CONTRACT_ULPS 4.0

/* (no libm call: the pythonfmu runtime is not linked with -lm) */
static inline double contract_magnitude(double x)
{
    return x < 0.0 ? -x : x;
}

static inline int contract_close(double a, double b)
{
    double larger = contract_magnitude(a) > contract_magnitude(b) ? contract_magnitude(a) : contract_magnitude(b);
    return contract_magnitude(a - b) <= CONTRACT_ULPS * DBL_EPSILON * larger;
}

/* A get or set's arrays: value references and values must be there when n > 0. */
static inline int contract_check_arrays(const char *function, size_t n, const void *vr, const void *values,
                                        const char *count_name, char *message, size_t size)
{
    if (n == 0) {
        return 1;
    }
    if (vr == NULL || values == NULL) {
        snprintf(message, size, "%s: argument %s is NULL, but %s = %lu", function,
                 vr == NULL ? "valueReferences" : "values", count_name, (unsigned long)n);
        return 0;
    }
    return 1;
}

/* fmi2SetupExperiment / fmi3EnterInitializationMode: a finite start, a stop not before it. */
static inline int contract_check_experiment(const char *function, double start, int stop_defined, double stop,
                                            char *message, size_t size)
{
    char text[2][32];
    if (isfinite(start) && !(stop_defined && !(stop >= start)))
        return 1;
    /* the numbers are formatted only for a message: formatting them is costly on every call */
    fmu_format_double(start, text[0], sizeof text[0]);
    fmu_format_double(stop, text[1], sizeof text[1]);
    if (!isfinite(start))
        snprintf(message, size, "%s: startTime must be finite, got %s", function, text[0]);
    else
        snprintf(message, size, "%s: stopTime (%s) must be >= startTime (%s)", function, text[1], text[0]);
    return 0;
}

/* A step from t by h when the previous one ended at `expected`: (4) and a positive, finite h. */
static inline int contract_check_step(const char *function, double expected, double t, double h, int stop_defined,
                                      double stop, char *message, size_t size)
{
    char text[4][32];
    const int t_finite = isfinite(t), h_valid = h > 0.0 && isfinite(h), continues = contract_close(t, expected);
    const int past_stop = stop_defined && t + h > stop && !contract_close(t + h, stop);
    if (t_finite && h_valid && continues && !past_stop)
        return 1;
    /* the numbers are formatted only for a message: a doStep must not pay for it (the loop's profile) */
    fmu_format_double(t, text[0], sizeof text[0]);
    fmu_format_double(h, text[1], sizeof text[1]);
    fmu_format_double(expected, text[2], sizeof text[2]);
    fmu_format_double(stop, text[3], sizeof text[3]);
    if (!t_finite)
        snprintf(message, size, "%s: currentCommunicationPoint must be finite, got %s", function, text[0]);
    else if (!h_valid)
        snprintf(message, size, "%s: communicationStepSize must be finite and > 0, got %s", function, text[1]);
    else if (!continues)
        snprintf(message, size, "%s: currentCommunicationPoint = %s, but the previous step ended at %s "
                 "(a step must start where the last one ended)", function, text[0], text[2]);
    else
        snprintf(message, size, "%s: the step from %s by communicationStepSize = %s ends after the stop time %s",
                 function, text[0], text[1], text[3]);
    return 0;
}

/* The instance name of fmi2Instantiate / fmi3Instantiate...: FMI 2 (2.1.5) and FMI 3 require a
   non-NULL name with at least one character that is not white space, and leave what an FMU does
   with another one open: both layers refuse it, (7). 1 if the name is one, else 0 with the
   reason (without the function's name: the layers' instantiation messages name it). */
static inline int contract_check_instance_name(const char *name, char *message, size_t size)
{
    const char *p;
    for (p = name; p != NULL && *p != '\0'; ++p) {
        if (*p != ' ' && *p != '\t' && *p != '\n' && *p != '\v' && *p != '\f' && *p != '\r')
            return 1;
    }
    snprintf(message, size, "instanceName is %s; give a name with at least one character that is not white space "
             "(FMI 2 and FMI 3 require one)", name == NULL ? "NULL" : *name == '\0' ? "empty" : "only white space");
    return 0;
}

/* The log categories of every fascdf FMU, as its modelDescription.xml lists them (the compiled
   blocks' and pythonfmu's and pythonfmu3's defaults alike), in the order of the statuses. */
#define CONTRACT_LOG_CATEGORY_COUNT 5
static const char *const CONTRACT_LOG_CATEGORIES[CONTRACT_LOG_CATEGORY_COUNT] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};

/* The index of a log category in CONTRACT_LOG_CATEGORIES, or -1. */
static inline int contract_log_category(const char *category)
{
    int k;
    for (k = 0; category != NULL && k < CONTRACT_LOG_CATEGORY_COUNT; ++k) {
        if (strcmp(category, CONTRACT_LOG_CATEGORIES[k]) == 0)
            return k;
    }
    return -1;
}

/* fmiXSetDebugLogging's categories, (8): every one must be one of CONTRACT_LOG_CATEGORIES (an
   unknown one is an Error, as in the Reference FMUs), checked before any is applied. */
static inline int contract_check_log_categories(const char *function, size_t n, const char *const categories[],
                                                char *message, size_t size)
{
    size_t k;
    if (n > 0 && categories == NULL) {
        snprintf(message, size, "%s: argument categories is NULL, but nCategories = %lu", function, (unsigned long)n);
        return 0;
    }
    for (k = 0; k < n; ++k) {
        if (contract_log_category(categories[k]) < 0) {
            snprintf(message, size, "%s: unknown log category '%s'; this FMU's categories are logStatusWarning, "
                     "logStatusDiscard, logStatusError, logStatusFatal and logAll", function,
                     categories[k] != NULL ? categories[k] : "(null)");
            return 0;
        }
    }
    return 1;
}

/* An FMI 2 status query (fmi2GetStatus, fmi2GetRealStatus, ...) of `kind` (fmi2StatusKind)
   whose type can answer only `answered` (-1: none): 0 to answer it, or the status with the
   message: Error for a NULL value, Discard for a kind it cannot report (fmi2DoStep is
   synchronous, so there is never a pending step; the standard's "not available"). */
static inline int contract_fmi2_status_query(const char *function, int kind, int answered, const void *value,
                                             char *message, size_t size)
{
    static const char *const kinds[] = {"fmi2DoStepStatus", "fmi2PendingStatus", "fmi2LastSuccessfulTime",
                                        "fmi2Terminated"};
    if (value == NULL) {
        snprintf(message, size, "%s: argument value is NULL", function);
        return 3;
    }
    if (kind != answered) {
        snprintf(message, size, "%s: %s is not available (fmi2DoStep is synchronous and never returns fmi2Pending)",
                 function, kind >= 0 && kind < 4 ? kinds[kind] : "an unknown status kind");
        return 2;
    }
    return 0;
}

#endif
