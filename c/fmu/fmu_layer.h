/*
 * fmu_layer.h - the part of the FMI layer that FMI 2 and FMI 3 share (fmu_instance.c):
 * instances, values, logging, status handling, the checks of every get and set, and the
 * initialisation and step logic that calls the block's hooks. fmi2_cs.c and fmi3_cs.c
 * only translate their standard's calls, types and state names onto it.
 */
#ifndef FASCDF_FMU_LAYER_H
#define FASCDF_FMU_LAYER_H

#include "fmu_model.h"

#include "fmi_contract.h"

/* The states each kind of call is allowed in: the rows of the table in fmi_contract.h,
   shared with the pythonfmu runtime (fmu_state's bits are the contract's, fmu_model.h). */
#define FMU_MASK(call) CONTRACT_ALLOWED[CONTRACT_##call]
#define FMU_ANY_STATE FMU_MASK(RESET)
#define FMU_MASK_ENTER_INITIALIZATION FMU_MASK(ENTER_INITIALIZATION)
#define FMU_MASK_EXIT_INITIALIZATION FMU_MASK(EXIT_INITIALIZATION)
#define FMU_MASK_DO_STEP FMU_MASK(DO_STEP)
#define FMU_MASK_TERMINATE FMU_MASK(TERMINATE)
#define FMU_MASK_GET FMU_MASK(GET)
#define FMU_MASK_SET FMU_MASK(SET)

/* A new instance in state Instantiated with every value at its start, or NULL (out of memory). */
fmu_instance *fmu_instantiate(int fmi_version, const char *name, void *(*allocate)(size_t, size_t),
                              void (*release)(void *),
                              void (*emit)(const fmu_instance *, fmu_status, const char *, const char *),
                              void *host_environment, void (*host_logger)(void), int logging_on);
void fmu_free(fmu_instance *c);

/* Every value back to its start, the block's state zeroed; 0, or -1 if out of memory. */
int fmu_reset_values(fmu_instance *c);

/* The name of the instance's state as its standard calls it. */
const char *fmu_state_name(const fmu_instance *c);

/* Log an error, enter the Error state and return FMU_ERROR. */
fmu_status fmu_fail(fmu_instance *c, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* Is `function` allowed in the current state? If not: log, enter Error, return 0. */
int fmu_allowed(fmu_instance *c, const char *function, unsigned mask);

/* The start of every get and set: is it allowed now (FMU_MASK_SET or FMU_MASK_GET), and are
   the value reference and value arrays there when nvr > 0? Logs and enters Error (returns 0)
   if not. */
int fmu_check_request(fmu_instance *c, const char *function, size_t nvr, const void *vr, const void *values,
                      int setting);

/* Can `variable` (table index; scalar: the element for FMI 2, -1 for the whole FMI 3
   variable) be read or (setting != 0) written as `type` now? Logs, naming the variable and
   its value reference vr, and enters Error (returns 0) if not. */
int fmu_check_variable(fmu_instance *c, const char *function, unsigned vr, int variable, int scalar,
                       fmu_type type, int setting);

/* The FMI 2 name of a scalar: "y", "S[2]", "W[1,2]". */
void fmu_element_name(const fmu_instance *c, int scalar, char *buffer, size_t size);

/* Name of a type in the standard's words (Real/Float64, Integer/Int32, String). */
const char *fmu_type_name(const fmu_instance *c, fmu_type type);

/* Store a copy of a string value; FMU_OK or FMU_ERROR (logged). */
fmu_status fmu_store_string(fmu_instance *c, const char *function, int scalar, const char *value);

/* After values were set: in initialisation mode the outputs follow them. */
void fmu_values_changed(fmu_instance *c);

/* The calls both standards make alike. A NULL instance gets FMU_ERROR (there is nothing to log to). */
fmu_status fmu_set_debug_logging(fmu_instance *c, const char *function, int logging_on, size_t n,
                                 const char *const categories[]);
/* Enter initialisation mode for an experiment from start_time (to stop_time if stop_defined),
   after checking it (contract_check_experiment). */
fmu_status fmu_enter_initialization(fmu_instance *c, const char *function, double start_time, int stop_defined,
                                    double stop_time);
fmu_status fmu_exit_initialization(fmu_instance *c, const char *function);
fmu_status fmu_do_step(fmu_instance *c, const char *function, double t, double h);
fmu_status fmu_terminate(fmu_instance *c, const char *function);
fmu_status fmu_reset(fmu_instance *c, const char *function);

/* The calls the FMI 2 and FMI 3 APIs map alike onto the layer, defined for prefix fmiX (fmi2 or
   fmi3) and the standard's instance type: fmiXGetVersion, fmiXSetDebugLogging, fmiXFreeInstance,
   fmiXExitInitializationMode, fmiXTerminate and fmiXReset (back to Instantiated with the start
   values, and the start time of fmi2SetupExperiment too). */
#define FMU_DEFINE_COMMON_CALLS(fmiX, Instance)                                                            \
    const char *fmiX##GetVersion(void)                                                                     \
    {                                                                                                      \
        return fmiX##Version;                                                                              \
    }                                                                                                      \
    fmiX##Status fmiX##SetDebugLogging(Instance instance, fmiX##Boolean loggingOn, size_t nCategories,     \
                                       const fmiX##String categories[])                                    \
    {                                                                                                      \
        return (fmiX##Status)fmu_set_debug_logging((fmu_instance *)instance, #fmiX "SetDebugLogging",      \
                                                   loggingOn != 0, nCategories, categories);               \
    }                                                                                                      \
    void fmiX##FreeInstance(Instance instance)                                                             \
    {                                                                                                      \
        fmu_free((fmu_instance *)instance);                                                                \
    }                                                                                                      \
    fmiX##Status fmiX##ExitInitializationMode(Instance instance)                                           \
    {                                                                                                      \
        return (fmiX##Status)fmu_exit_initialization((fmu_instance *)instance, #fmiX "ExitInitializationMode"); \
    }                                                                                                      \
    fmiX##Status fmiX##Terminate(Instance instance)                                                        \
    {                                                                                                      \
        return (fmiX##Status)fmu_terminate((fmu_instance *)instance, #fmiX "Terminate");                   \
    }                                                                                                      \
    fmiX##Status fmiX##Reset(Instance instance)                                                            \
    {                                                                                                      \
        return (fmiX##Status)fmu_reset((fmu_instance *)instance, #fmiX "Reset");                           \
    }

/* --- Model Exchange (fmu_model_exchange.c), shared by fmi2_me.c and fmi3_me.c ------------ */

/* The continuous states: the variables some derivative in the table names (in the order of
   the derivatives, which is the order of ModelStructure/Derivatives), element by element. */
int fmu_me_state_count(void);
/* Is variable v (table index) a continuous state? */
int fmu_me_is_state(int v);

/* Outputs and derivatives up to date (Model Exchange, after states, time or inputs changed). */
void fmu_me_refresh(fmu_instance *c);

fmu_status fmu_me_enter_event_mode(fmu_instance *c, const char *function);
/* fmi2NewDiscreteStates / fmi3UpdateDiscreteStates: the next time event, if any. */
fmu_status fmu_me_update_discrete_states(fmu_instance *c, const char *function, int *next_defined,
                                         double *next_time);
fmu_status fmu_me_enter_continuous_time_mode(fmu_instance *c, const char *function);
fmu_status fmu_me_completed_integrator_step(fmu_instance *c, const char *function);
fmu_status fmu_me_set_time(fmu_instance *c, const char *function, double time);
/* x[0..n-1]: states (set or get), derivatives, nominals; n must be the number of states. */
fmu_status fmu_me_set_states(fmu_instance *c, const char *function, const double x[], size_t n);
fmu_status fmu_me_get_states(fmu_instance *c, const char *function, double x[], size_t n);
fmu_status fmu_me_get_derivatives(fmu_instance *c, const char *function, double dx[], size_t n);
fmu_status fmu_me_get_nominals(fmu_instance *c, const char *function, double x[], size_t n);
/* The blocks have no state events: n must be 0. */
fmu_status fmu_me_get_event_indicators(fmu_instance *c, const char *function, const double indicators[], size_t n);
/* dv_unknown = J dv_known with J the exact partial derivatives of the scalars `unknown` (outputs,
   state derivatives) with respect to the scalars `known` (inputs, states); `why` is the
   refusal's reason for a Co-Simulation instance. */
fmu_status fmu_me_directional_derivative(fmu_instance *c, const char *function, const int unknown[], size_t n_unknown,
                                         const int known[], size_t n_known, const double dv_known[],
                                         double dv_unknown[], const char *why);

/* A function the FMU does not support (its capability flag is false): Error with a message. */
fmu_status fmu_not_supported(fmu_instance *c, const char *function, const char *why);

#endif
