/* A tiny compiled Co-Simulation FMU for the master's loop tests: FMI 2 (-DTOY_FMI=2) or
 * FMI 3 (-DTOY_FMI=3) from one source. tests/toy_c_fmus.py writes its modelDescription.xml.
 *
 * Variables (value references):
 *   1 u      input   FMI 3: Float64 array [3]; FMI 2: u (one Real)   -> y = gain * u (feedthrough)
 *   2 w      input   FMI 3: Float32; FMI 2: Real                    -> integrated: acc += w h (held)
 *   3 y      output  gain * u (FMI 3: array [3])
 *   4 s      output  sum(u) + acc (FMI 3: Float32)
 *   5 c      output  t + h (the end of the step just taken; no inputs)
 *  10 gain, 11 fault_time, 12 fault_kind   parameters
 * From the step that ends after fault_time on, fault_kind 1 makes doStep return Error, 2 makes
 * c NaN, 3 makes c 1e9, 4 sets terminateSimulation (FMI 3), 5 makes the Float64 getter
 * return Error, 6 makes doStep return Warning (which must not stop a run).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if TOY_FMI == 3
#include "fmi3FunctionTypes.h"
#define GLUE_FMI 3
#else
#include "fmi2FunctionTypes.h"
#define GLUE_FMI 2
#endif
#include "fmu_glue.h"
#define N_U (TOY_FMI == 3 ? 3 : 1)

typedef struct {
    double u[3], y[3], w, s, acc, c, gain, fault_time, fault_kind;
    int failing_get;
    Glue glue;
} Toy;

static void toy_log(Toy *toy, int status, const char *message)
{
    glue_log(&toy->glue, status, "logStatusError", message);
}

static Toy *toy_new(const char *name)
{
    Toy *toy = calloc(1, sizeof(Toy));
    if (!toy)
        return NULL;
    toy->gain = 2.0;
    toy->fault_time = 1e300;
    glue_name(&toy->glue, name, "toy");
    return toy;
}

static void toy_outputs(Toy *toy)
{
    double sum = 0.0;
    for (int i = 0; i < N_U; i++) {
        toy->y[i] = toy->gain * toy->u[i];
        sum += toy->u[i];
    }
#if TOY_FMI == 3
    toy->s = (float)(sum + toy->acc);
#else
    toy->s = sum + toy->acc;
#endif
}

/* 0 OK, 1 Warning, 3 Error; *terminate for fault 4 */
static int toy_step(Toy *toy, double t, double h, int *terminate)
{
    char message[128];
    toy->acc += toy->w * h;
    toy_outputs(toy);
    toy->c = t + h;
    *terminate = 0;
    if (t + h <= toy->fault_time)
        return 0;
    switch ((int)toy->fault_kind) {
    case 1:
        snprintf(message, sizeof message, "injected fault: doStep fails at t = %.9g", t);
        toy_log(toy, 3, message);
        return 3;
    case 2: toy->c = NAN; return 0;
    case 3: toy->c = 1e9; return 0;
    case 4: *terminate = 1; return 0;
    case 5: toy->failing_get = 1; return 0;
    case 6:
        toy_log(toy, 1, "injected warning");
        return 1;
    default: return 0;
    }
}

static double *toy_real(Toy *toy, unsigned vr, size_t *size)
{
    *size = 1;
    switch (vr) {
    case 1: *size = N_U; return toy->u;
    case 2: return &toy->w;
    case 3: *size = N_U; return toy->y;
    case 4: return &toy->s;
    case 5: return &toy->c;
    case 10: return &toy->gain;
    case 11: return &toy->fault_time;
    case 12: return &toy->fault_kind;
    default: return NULL;
    }
}

#if TOY_FMI == 3
/* ------------------------------------------------------------------ FMI 3 */
EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String token, fmi3String resources,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment environment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)token; (void)resources; (void)visible; (void)loggingOn; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)intermediateUpdate;
    Toy *toy = toy_new(instanceName);
    return glue_keep_logger(toy, toy ? &toy->glue : NULL, environment, logMessage);
}


EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
    fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)instance; (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Toy *toy = instance;
    toy_outputs(toy);
    return fmi3OK;
}

EXPORT fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
EXPORT fmi3Status fmi3Reset(fmi3Instance instance) { (void)instance; return fmi3Error; }

EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePrior,
    fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
    fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePrior;
    int terminate;
    const int status = toy_step(instance, t, h, &terminate);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = t + h;
    return (fmi3Status)status;
}

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float64 values[], size_t nValues)
{
    Toy *toy = instance;
    size_t k = 0;
    if (toy->failing_get) {
        toy_log(toy, 3, "injected fault: fmi3GetFloat64 fails");
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        size_t size;
        const double *value = toy_real(toy, vr[i], &size);
        if (!value || vr[i] == 2 || vr[i] == 4 || k + size > nValues)
            return fmi3Error;
        for (size_t j = 0; j < size; j++)
            values[k++] = value[j];
    }
    return k == nValues ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 values[], size_t nValues)
{
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++) {
        size_t size;
        double *value = toy_real(instance, vr[i], &size);
        if (!value || vr[i] == 2 || vr[i] == 4 || k + size > nValues)
            return fmi3Error;
        for (size_t j = 0; j < size; j++)
            value[j] = values[k++];
    }
    return k == nValues ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float32 values[], size_t nValues)
{
    if (nvr != nValues)
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        size_t size;
        const double *value = toy_real(instance, vr[i], &size);
        if (!value || (vr[i] != 2 && vr[i] != 4))
            return fmi3Error;
        values[i] = (float)*value;
    }
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float32 values[], size_t nValues)
{
    if (nvr != nValues)
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        size_t size;
        double *value = toy_real(instance, vr[i], &size);
        if (!value || vr[i] != 2)
            return fmi3Error;
        *value = values[i];
    }
    return fmi3OK;
}

/* the rest of the FMI 3 API: present for importers that bind every function, never used */
UNUSED(fmi3ActivateModelPartition) UNUSED(fmi3CompletedIntegratorStep) UNUSED(fmi3DeserializeFMUState)
UNUSED(fmi3EnterConfigurationMode) UNUSED(fmi3EnterContinuousTimeMode) UNUSED(fmi3EnterEventMode)
UNUSED(fmi3EnterStepMode) UNUSED(fmi3EvaluateDiscreteStates) UNUSED(fmi3ExitConfigurationMode)
UNUSED(fmi3FreeFMUState) UNUSED(fmi3GetAdjointDerivative) UNUSED(fmi3GetBinary) UNUSED(fmi3GetBoolean)
UNUSED(fmi3GetClock) UNUSED(fmi3GetContinuousStateDerivatives) UNUSED(fmi3GetContinuousStates)
UNUSED(fmi3GetDirectionalDerivative) UNUSED(fmi3GetEventIndicators) UNUSED(fmi3GetFMUState)
UNUSED(fmi3GetInt16) UNUSED(fmi3GetInt32) UNUSED(fmi3GetInt64) UNUSED(fmi3GetInt8)
UNUSED(fmi3GetIntervalDecimal) UNUSED(fmi3GetIntervalFraction) UNUSED(fmi3GetNominalsOfContinuousStates)
UNUSED(fmi3GetNumberOfContinuousStates) UNUSED(fmi3GetNumberOfEventIndicators)
UNUSED(fmi3GetNumberOfVariableDependencies) UNUSED(fmi3GetOutputDerivatives) UNUSED(fmi3GetShiftDecimal)
UNUSED(fmi3GetShiftFraction) UNUSED(fmi3GetString) UNUSED(fmi3GetUInt16) UNUSED(fmi3GetUInt32)
UNUSED(fmi3GetUInt64) UNUSED(fmi3GetUInt8) UNUSED(fmi3GetVariableDependencies)
UNUSED(fmi3InstantiateModelExchange) UNUSED(fmi3InstantiateScheduledExecution) UNUSED(fmi3SerializeFMUState)
UNUSED(fmi3SerializedFMUStateSize) UNUSED(fmi3SetBinary) UNUSED(fmi3SetBoolean) UNUSED(fmi3SetClock)
UNUSED(fmi3SetContinuousStates) UNUSED(fmi3SetFMUState) UNUSED(fmi3SetInt16)
UNUSED(fmi3SetInt32) UNUSED(fmi3SetInt64) UNUSED(fmi3SetInt8) UNUSED(fmi3SetIntervalDecimal)
UNUSED(fmi3SetIntervalFraction) UNUSED(fmi3SetShiftDecimal) UNUSED(fmi3SetShiftFraction) UNUSED(fmi3SetString)
UNUSED(fmi3SetTime) UNUSED(fmi3SetUInt16) UNUSED(fmi3SetUInt32) UNUSED(fmi3SetUInt64) UNUSED(fmi3SetUInt8)
UNUSED(fmi3UpdateDiscreteStates)

#else
/* ------------------------------------------------------------------ FMI 2 */
EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type type, fmi2String guid, fmi2String resources,
    const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)type; (void)guid; (void)resources; (void)visible; (void)loggingOn;
    Toy *toy = toy_new(instanceName);
    return glue_keep_logger(toy, toy ? &toy->glue : NULL, callbacks);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)c; (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined; (void)stopTime;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { toy_outputs(c); return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePrior)
{
    (void)noSetFMUStatePrior;
    int terminate;
    return (fmi2Status)toy_step(c, t, h, &terminate);
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Toy *toy = c;
    if (toy->failing_get) {
        toy_log(toy, 3, "injected fault: fmi2GetReal fails");
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        size_t size;
        const double *v = toy_real(toy, vr[i], &size);
        if (!v)
            return fmi2Error;
        value[i] = *v;
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    for (size_t i = 0; i < nvr; i++) {
        size_t size;
        double *v = toy_real(c, vr[i], &size);
        if (!v)
            return fmi2Error;
        *v = value[i];
    }
    return fmi2OK;
}

UNUSED(fmi2CancelStep) UNUSED(fmi2DeSerializeFMUstate) UNUSED(fmi2FreeFMUstate) UNUSED(fmi2GetBoolean)
UNUSED(fmi2GetBooleanStatus) UNUSED(fmi2GetDirectionalDerivative) UNUSED(fmi2GetFMUstate) UNUSED(fmi2GetInteger)
UNUSED(fmi2GetIntegerStatus) UNUSED(fmi2GetRealOutputDerivatives) UNUSED(fmi2GetRealStatus) UNUSED(fmi2GetStatus)
UNUSED(fmi2GetString) UNUSED(fmi2GetStringStatus) UNUSED(fmi2SerializeFMUstate) UNUSED(fmi2SerializedFMUstateSize)
UNUSED(fmi2SetBoolean) UNUSED(fmi2SetFMUstate) UNUSED(fmi2SetInteger) UNUSED(fmi2SetRealInputDerivatives)
UNUSED(fmi2SetString)
#endif
