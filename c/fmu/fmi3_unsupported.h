/*
 * fmi3_unsupported.h - the FMI 3 functions that neither the compiled blocks
 * (fmi3_unsupported.c) nor fascdf's runtime for pythonfmu slaves
 * (c/pythonfmu_runtime/fmi3_functions.c) offer, listed once for both.
 *
 * Every function of fmi3Functions.h must be exported (an importer may look any of them up),
 * so each FMU defines these as functions that refuse the call. Each of the two libraries
 * gives its own words and its own way to refuse; this header only says which functions, with
 * which parameters, and which reason each one names. A file that includes it defines
 *   - the reasons: FMI3_WHY_EVENT_MODE (event mode, discrete states), FMI3_WHY_STEP_MODE
 *     (fmi3EnterStepMode), FMI3_WHY_CLOCKS (intervals and shifts), FMI3_WHY_CONFIGURATION,
 *     FMI3_WHY_MODEL_EXCHANGE, FMI3_WHY_PARTITION (Scheduled Execution), FMI3_WHY_OUTPUT_DERIVATIVES,
 *     FMI3_WHY_DIRECTIONAL, FMI3_WHY_ADJOINT (string literals);
 *   - static fmi3Status fmi3_unsupported_call(fmi3Instance instance, const char *function,
 *     const char *why): the refusal of a call on an instance (NULL allowed);
 *   - static fmi3Instance fmi3_refuse_instantiation(fmi3InstanceEnvironment environment,
 *     fmi3LogMessageCallback logMessage, const char *function): log (logger NULL allowed),
 *     return NULL;
 * and then expands FMI3_UNSUPPORTED_FUNCTIONS(FMI3_DEFINE_UNSUPPORTED) and
 * FMI3_DEFINE_REFUSED_INSTANTIATIONS (the pythonfmu runtime, Co-Simulation only, also
 * FMI3_MODEL_EXCHANGE_FUNCTIONS(FMI3_DEFINE_UNSUPPORTED) and
 * FMI3_DEFINE_REFUSED_MODEL_EXCHANGE_INSTANTIATION).
 *
 * Get and set of a type no variable has: FMI3_DEFINE_REFUSED_TYPE(Type) defines fmi3GetType
 * and fmi3SetType on the including file's
 *   fmi3Status fmi3_refuse_type(fmi3Instance instance, const char *function,
 *                               const fmi3ValueReference vr[], size_t nvr, const char *type, int setting);
 * FMI3_DEFINE_TYPES_NEITHER_HAS defines them for the types that neither the compiled blocks
 * (Float64, Int32, String) nor pythonfmu3 slaves (Float64, Int32, Int64, UInt64, Boolean,
 * String) have, Clock included. Both answer them alike (c/fmu/fmi_contract.h, choice 9): an
 * empty request (nvr = 0) is OK in a state that allows the get or set, anything else an Error.
 */
#ifndef FASCDF_FMI3_UNSUPPORTED_H
#define FASCDF_FMI3_UNSUPPORTED_H

#include <stddef.h>

#include "fmi3Functions.h"
#include "fmi_unsupported.h"

/* name, reason, parameters, the (void) casts: see fmi_unsupported.h. */
#define FMI3_DEFINE_UNSUPPORTED(...) FMI_DEFINE_UNSUPPORTED(fmi3Status, fmi3_unsupported_call, __VA_ARGS__)

#define FMI3_UNSUPPORTED_FUNCTIONS(X)                                                                            \
    X(fmi3EnterStepMode, FMI3_WHY_STEP_MODE, (fmi3Instance instance), (void)0)                                   \
    X(fmi3EvaluateDiscreteStates, FMI3_WHY_EVENT_MODE, (fmi3Instance instance), (void)0)                         \
    X(fmi3EnterConfigurationMode, FMI3_WHY_CONFIGURATION, (fmi3Instance instance), (void)0)                      \
    X(fmi3ExitConfigurationMode, FMI3_WHY_CONFIGURATION, (fmi3Instance instance), (void)0)                       \
    X(fmi3GetIntervalDecimal, FMI3_WHY_CLOCKS,                                                                  \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]),                                             \
      (void)valueReferences, (void)nValueReferences, (void)intervals, (void)qualifiers)                         \
    X(fmi3GetIntervalFraction, FMI3_WHY_CLOCKS,                                                                 \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]),                     \
      (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions, (void)qualifiers)       \
    X(fmi3GetShiftDecimal, FMI3_WHY_CLOCKS,                                                                     \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       fmi3Float64 shifts[]),                                                                                    \
      (void)valueReferences, (void)nValueReferences, (void)shifts)                                              \
    X(fmi3GetShiftFraction, FMI3_WHY_CLOCKS,                                                                    \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       fmi3UInt64 counters[], fmi3UInt64 resolutions[]),                                                         \
      (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions)                         \
    X(fmi3SetIntervalDecimal, FMI3_WHY_CLOCKS,                                                                  \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       const fmi3Float64 intervals[]),                                                                           \
      (void)valueReferences, (void)nValueReferences, (void)intervals)                                           \
    X(fmi3SetIntervalFraction, FMI3_WHY_CLOCKS,                                                                 \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),                                             \
      (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions)                         \
    X(fmi3SetShiftDecimal, FMI3_WHY_CLOCKS,                                                                     \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       const fmi3Float64 shifts[]),                                                                              \
      (void)valueReferences, (void)nValueReferences, (void)shifts)                                              \
    X(fmi3SetShiftFraction, FMI3_WHY_CLOCKS,                                                                    \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),                                             \
      (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions)                         \
    X(fmi3ActivateModelPartition, FMI3_WHY_PARTITION,                                                           \
      (fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime),                    \
      (void)clockReference, (void)activationTime)                                                               \
    X(fmi3GetOutputDerivatives, FMI3_WHY_OUTPUT_DERIVATIVES,                                                    \
      (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,               \
       const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues),                                          \
      (void)valueReferences, (void)nValueReferences, (void)orders, (void)values, (void)nValues)                 \
    X(fmi3GetAdjointDerivative, FMI3_WHY_ADJOINT,                                                               \
      (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,                             \
       const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,               \
       fmi3Float64 sensitivity[], size_t nSensitivity),                                                          \
      (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity,  \
      (void)nSensitivity)

/* Model Exchange, its event mode and directional derivatives: refused by the pythonfmu runtime
   only (the compiled blocks offer them, fmi3_me.c). */
#define FMI3_MODEL_EXCHANGE_FUNCTIONS(X)                                                                           \
    X(fmi3EnterEventMode, FMI3_WHY_EVENT_MODE, (fmi3Instance instance), (void)0)                                 \
    X(fmi3UpdateDiscreteStates, FMI3_WHY_EVENT_MODE,                                                            \
      (fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean *terminateSimulation,           \
       fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean *valuesOfContinuousStatesChanged,            \
       fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime),                                           \
      (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged,        \
      (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime)                   \
    X(fmi3GetDirectionalDerivative, FMI3_WHY_DIRECTIONAL,                                                       \
      (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,                             \
       const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,               \
       fmi3Float64 sensitivity[], size_t nSensitivity),                                                          \
      (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity,  \
      (void)nSensitivity)                                                                                        \
    X(fmi3EnterContinuousTimeMode, FMI3_WHY_MODEL_EXCHANGE, (fmi3Instance instance), (void)0)                    \
    X(fmi3CompletedIntegratorStep, FMI3_WHY_MODEL_EXCHANGE,                                                     \
      (fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode,         \
       fmi3Boolean *terminateSimulation),                                                                        \
      (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation)                   \
    X(fmi3SetTime, FMI3_WHY_MODEL_EXCHANGE, (fmi3Instance instance, fmi3Float64 time), (void)time)               \
    X(fmi3SetContinuousStates, FMI3_WHY_MODEL_EXCHANGE,                                                         \
      (fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates),                   \
      (void)continuousStates, (void)nContinuousStates)                                                          \
    X(fmi3GetContinuousStateDerivatives, FMI3_WHY_MODEL_EXCHANGE,                                               \
      (fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates),                              \
      (void)derivatives, (void)nContinuousStates)                                                               \
    X(fmi3GetEventIndicators, FMI3_WHY_MODEL_EXCHANGE,                                                          \
      (fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators),                           \
      (void)eventIndicators, (void)nEventIndicators)                                                            \
    X(fmi3GetContinuousStates, FMI3_WHY_MODEL_EXCHANGE,                                                         \
      (fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates),                         \
      (void)continuousStates, (void)nContinuousStates)                                                          \
    X(fmi3GetNominalsOfContinuousStates, FMI3_WHY_MODEL_EXCHANGE,                                               \
      (fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates),                                 \
      (void)nominals, (void)nContinuousStates)                                                                  \
    X(fmi3GetNumberOfEventIndicators, FMI3_WHY_MODEL_EXCHANGE, (fmi3Instance instance, size_t *nEventIndicators), \
      (void)nEventIndicators)                                                                                    \
    X(fmi3GetNumberOfContinuousStates, FMI3_WHY_MODEL_EXCHANGE,                                                 \
      (fmi3Instance instance, size_t *nContinuousStates), (void)nContinuousStates)

/* The Model Exchange instantiation (refused by the pythonfmu runtime only). */
#define FMI3_DEFINE_REFUSED_MODEL_EXCHANGE_INSTANTIATION                                                           \
    fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,              \
                                              fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn, \
                                              fmi3InstanceEnvironment instanceEnvironment,                         \
                                              fmi3LogMessageCallback logMessage)                                   \
    {                                                                                                              \
        (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;          \
        return fmi3_refuse_instantiation(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange");         \
    }

/* Scheduled Execution's instantiation: neither offers it. */
#define FMI3_DEFINE_REFUSED_INSTANTIATIONS                                                                         \
    fmi3Instance fmi3InstantiateScheduledExecution(                                                                \
        fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,      \
        fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,     \
        fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,                            \
        fmi3UnlockPreemptionCallback unlockPreemption)                                                             \
    {                                                                                                              \
        (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;          \
        (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;                                           \
        return fmi3_refuse_instantiation(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution");    \
    }

/* fmi3GetType and fmi3SetType of a type no variable has (Float32, Int8, ...: the fmi3Type
   value arrays), both on fmi3_refuse_type. */
#define FMI3_DEFINE_REFUSED_TYPE(Type)                                                                             \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3##Type values[], \
                             size_t nValues)                                                                       \
    {                                                                                                              \
        (void)values, (void)nValues;                                                                               \
        return fmi3_refuse_type(instance, "fmi3Get" #Type, vr, nvr, #Type, 0);                                     \
    }                                                                                                              \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                     \
                             const fmi3##Type values[], size_t nValues)                                            \
    {                                                                                                              \
        (void)values, (void)nValues;                                                                               \
        return fmi3_refuse_type(instance, "fmi3Set" #Type, vr, nvr, #Type, 1);                                     \
    }

/* The same for Binary, whose values come with their sizes. */
#define FMI3_DEFINE_REFUSED_BINARY                                                                                 \
    fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[], \
                             fmi3Binary values[], size_t nValues)                                                  \
    {                                                                                                              \
        (void)valueSizes, (void)values, (void)nValues;                                                             \
        return fmi3_refuse_type(instance, "fmi3GetBinary", vr, nvr, "Binary", 0);                                  \
    }                                                                                                              \
    fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                     \
                             const size_t valueSizes[], const fmi3Binary values[], size_t nValues)                 \
    {                                                                                                              \
        (void)valueSizes, (void)values, (void)nValues;                                                             \
        return fmi3_refuse_type(instance, "fmi3SetBinary", vr, nvr, "Binary", 1);                                  \
    }

/* The same for Clock, whose values have no count. */
#define FMI3_DEFINE_REFUSED_CLOCK                                                                                  \
    fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])   \
    {                                                                                                              \
        (void)values;                                                                                              \
        return fmi3_refuse_type(instance, "fmi3GetClock", vr, nvr, "Clock", 0);                                    \
    }                                                                                                              \
    fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                      \
                            const fmi3Clock values[])                                                              \
    {                                                                                                              \
        (void)values;                                                                                              \
        return fmi3_refuse_type(instance, "fmi3SetClock", vr, nvr, "Clock", 1);                                    \
    }

#define FMI3_DEFINE_TYPES_NEITHER_HAS                                                                              \
    FMI3_DEFINE_REFUSED_CLOCK                                                                                      \
    FMI3_DEFINE_REFUSED_TYPE(Float32)                                                                              \
    FMI3_DEFINE_REFUSED_TYPE(Int8)                                                                                 \
    FMI3_DEFINE_REFUSED_TYPE(UInt8)                                                                                \
    FMI3_DEFINE_REFUSED_TYPE(Int16)                                                                                \
    FMI3_DEFINE_REFUSED_TYPE(UInt16)                                                                               \
    FMI3_DEFINE_REFUSED_TYPE(UInt32)                                                                               \
    FMI3_DEFINE_REFUSED_BINARY

#endif
