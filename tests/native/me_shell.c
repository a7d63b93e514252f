/* A small Model Exchange FMU shell for the master's ME tests: FMI 2 (-DME_FMI=2) or FMI 3
 * (-DME_FMI=3) from one source, around a model in a header (-DME_MODEL='"me_events.h"').
 * tests/me_c_fmus.py compiles it and writes the modelDescription.xml.
 *
 * The model header defines MODEL_NX states, MODEL_NZ event indicators, MODEL_NR Reals
 * (value references 1..MODEL_NR, in r[]), and the functions model_defaults (start values),
 * model_initialize (states from the parameters, at the end of initialisation),
 * model_derivatives, model_indicators, model_outputs, model_event (the event update, which
 * may change states, set terminate or a next event time) and model_step_event (after an
 * integrator step: whether to enter Event Mode). It is included twice: first its sizes and
 * its Model type, then (MODEL_FUNCTIONS defined) its functions, which may call shell_log.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* FMI(name): this version's name of a function both versions have with the same arguments */
#if ME_FMI == 3
#include "fmi3FunctionTypes.h"
#define GLUE_FMI 3
#define FMI(name) fmi3##name
#define FMI_DERIVATIVES fmi3GetContinuousStateDerivatives
typedef fmi3Status ShellStatus;
typedef fmi3Instance ShellInstance;
typedef fmi3Boolean ShellBoolean;
#else
#include "fmi2FunctionTypes.h"
#define GLUE_FMI 2
#define FMI(name) fmi2##name
#define FMI_DERIVATIVES fmi2GetDerivatives
typedef fmi2Status ShellStatus;
typedef fmi2Component ShellInstance;
typedef fmi2Boolean ShellBoolean;
#endif
#include "fmu_glue.h"

typedef struct {
    int needs_update, values_changed, terminate, next_defined;
    double next_time;
} EventResult;

#include ME_MODEL   /* first pass: sizes and the Model type */

typedef struct Shell {
    double r[MODEL_NR + 1];
    double x[MODEL_NX > 0 ? MODEL_NX : 1];
    double time;
    int initializing;   /* in Initialization Mode: states are computed from the parameters on a get */
    int failed;         /* set by the model: GetDerivatives returns Error from then on */
    Model m;
    Glue glue;
} Shell;

__attribute__((unused)) static void shell_log(Shell *s, int status, const char *message)
{
    glue_log(&s->glue, status, "logEvents", message);
}

#define MODEL_FUNCTIONS
#include ME_MODEL   /* second pass: the model's functions */

static Shell *shell_new(const char *name)
{
    Shell *s = calloc(1, sizeof(Shell));
    if (!s)
        return NULL;
    model_defaults(s);
    glue_name(&s->glue, name, "me");
    return s;
}

static int shell_get(Shell *s, const unsigned vr[], size_t n, double out[])
{
    if (s->initializing)
        model_initialize(s);
    model_outputs(s);
    model_derivatives(s, &s->r[MODEL_DER_VR]);         /* the derivatives as variables */
    if (MODEL_NZ > 0)
        model_indicators(s, &s->r[MODEL_INDICATOR_VR]);  /* FMI 3: the indicators too */
    for (size_t i = 0; i < n; i++) {
        if (vr[i] > MODEL_NR)
            return 3;
        out[i] = vr[i] == 0 ? s->time : s->r[vr[i]];   /* 0: FMI 3's independent variable, time */
    }
    return 0;
}

static int shell_set(Shell *s, const unsigned vr[], size_t n, const double in[])
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] < 1 || vr[i] > MODEL_NR)
            return 3;
        s->r[vr[i]] = in[i];
    }
    return 0;
}

/* the event update (fmi2NewDiscreteStates / fmi3UpdateDiscreteStates) into either's outputs */
static void shell_update(Shell *s, ShellBoolean *needed, ShellBoolean *terminate, ShellBoolean *nominals,
                         ShellBoolean *values, ShellBoolean *next_defined, double *next_time)
{
    EventResult e;
    memset(&e, 0, sizeof e);
    model_event(s, &e);
    *needed = e.needs_update != 0;
    *terminate = e.terminate != 0;
    *nominals = 0;
    *values = e.values_changed != 0;
    *next_defined = e.next_defined != 0;
    *next_time = e.next_time;
}

/* ------------------------------------------- the functions both versions have alike */
EXPORT ShellStatus FMI(ExitInitializationMode)(ShellInstance instance)
{
    ((Shell *)instance)->initializing = 0;
    model_initialize(instance);
    return (ShellStatus)0;
}

EXPORT ShellStatus FMI(EnterEventMode)(ShellInstance instance) { (void)instance; return (ShellStatus)0; }
EXPORT ShellStatus FMI(EnterContinuousTimeMode)(ShellInstance instance) { (void)instance; return (ShellStatus)0; }
EXPORT ShellStatus FMI(Terminate)(ShellInstance instance) { (void)instance; return (ShellStatus)0; }
EXPORT ShellStatus FMI(Reset)(ShellInstance instance) { (void)instance; return (ShellStatus)3; }

EXPORT ShellStatus FMI(CompletedIntegratorStep)(ShellInstance instance, ShellBoolean noSetFMUStatePriorToCurrentPoint,
                                                ShellBoolean *enterEventMode, ShellBoolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = model_step_event(instance) != 0;
    *terminateSimulation = 0;
    return (ShellStatus)0;
}

EXPORT ShellStatus FMI(SetTime)(ShellInstance instance, double time)
{
    ((Shell *)instance)->time = time;
    return (ShellStatus)0;
}

/* the state and indicator calls: OK, or Error for a wrong size */
EXPORT ShellStatus FMI(SetContinuousStates)(ShellInstance instance, const double x[], size_t nx)
{
    if (nx != MODEL_NX)
        return (ShellStatus)3;
    memcpy(((Shell *)instance)->x, x, nx * sizeof(double));
    return (ShellStatus)0;
}

EXPORT ShellStatus FMI(GetContinuousStates)(ShellInstance instance, double x[], size_t nx)
{
    if (nx != MODEL_NX)
        return (ShellStatus)3;
    memcpy(x, ((Shell *)instance)->x, nx * sizeof(double));
    return (ShellStatus)0;
}

#ifndef ME_OMIT_DERIVATIVES   /* a broken FMU for the bad-input tests */
EXPORT ShellStatus FMI_DERIVATIVES(ShellInstance instance, double dx[], size_t nx)
{
    Shell *s = instance;
    if (nx != MODEL_NX)
        return (ShellStatus)3;
    model_derivatives(s, dx);
    return (ShellStatus)(s->failed ? 3 : 0);
}
#endif

EXPORT ShellStatus FMI(GetEventIndicators)(ShellInstance instance, double z[], size_t nz)
{
    if (nz != MODEL_NZ)
        return (ShellStatus)3;
    model_indicators(instance, z);
    return (ShellStatus)0;
}

EXPORT ShellStatus FMI(GetNominalsOfContinuousStates)(ShellInstance instance, double nominals[], size_t nx)
{
    (void)instance;
    for (size_t i = 0; i < nx; i++)
        nominals[i] = 1.0;
    return (ShellStatus)0;
}

#if ME_FMI == 3
/* ------------------------------------------------------------------ FMI 3 */
EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String token, fmi3String resources,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage)
{
    (void)token; (void)resources; (void)visible; (void)loggingOn;
    Shell *s = shell_new(instanceName);
    return glue_keep_logger(s, s ? &s->glue : NULL, environment, logMessage);
}

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
    fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Shell *)instance)->time = startTime;
    ((Shell *)instance)->initializing = 1;
    return fmi3OK;
}

EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    shell_update(instance, discreteStatesNeedUpdate, terminateSimulation, nominalsChanged, valuesChanged,
                 nextEventTimeDefined, nextEventTime);
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    (void)instance;
    *n = MODEL_NZ;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    (void)instance;
    *n = MODEL_NX;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float64 values[], size_t nValues)
{
    if (nvr != nValues)
        return fmi3Error;
    return (fmi3Status)shell_get(instance, vr, nvr, values);
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 values[], size_t nValues)
{
    if (nvr != nValues)
        return fmi3Error;
    return (fmi3Status)shell_set(instance, vr, nvr, values);
}

/* the rest of the FMI 3 API: present for importers that bind every function, never used */
UNUSED(fmi3InstantiateCoSimulation) UNUSED(fmi3InstantiateScheduledExecution) UNUSED(fmi3DoStep)
UNUSED(fmi3EnterStepMode) UNUSED(fmi3GetOutputDerivatives) UNUSED(fmi3ActivateModelPartition)
UNUSED(fmi3DeserializeFMUState) UNUSED(fmi3EnterConfigurationMode) UNUSED(fmi3EvaluateDiscreteStates)
UNUSED(fmi3ExitConfigurationMode) UNUSED(fmi3FreeFMUState) UNUSED(fmi3GetAdjointDerivative) UNUSED(fmi3GetBinary)
UNUSED(fmi3GetBoolean) UNUSED(fmi3GetClock) UNUSED(fmi3GetDirectionalDerivative) UNUSED(fmi3GetFMUState)
UNUSED(fmi3GetFloat32) UNUSED(fmi3SetFloat32)
UNUSED(fmi3GetInt16) UNUSED(fmi3GetInt32) UNUSED(fmi3GetInt64) UNUSED(fmi3GetInt8)
UNUSED(fmi3GetIntervalDecimal) UNUSED(fmi3GetIntervalFraction)
UNUSED(fmi3GetNumberOfVariableDependencies) UNUSED(fmi3GetShiftDecimal)
UNUSED(fmi3GetShiftFraction) UNUSED(fmi3GetString) UNUSED(fmi3GetUInt16) UNUSED(fmi3GetUInt32)
UNUSED(fmi3GetUInt64) UNUSED(fmi3GetUInt8) UNUSED(fmi3GetVariableDependencies)
UNUSED(fmi3SerializeFMUState) UNUSED(fmi3SerializedFMUStateSize) UNUSED(fmi3SetBinary) UNUSED(fmi3SetBoolean)
UNUSED(fmi3SetClock) UNUSED(fmi3SetFMUState) UNUSED(fmi3SetInt16)
UNUSED(fmi3SetInt32) UNUSED(fmi3SetInt64) UNUSED(fmi3SetInt8) UNUSED(fmi3SetIntervalDecimal)
UNUSED(fmi3SetIntervalFraction) UNUSED(fmi3SetShiftDecimal) UNUSED(fmi3SetShiftFraction) UNUSED(fmi3SetString)
UNUSED(fmi3SetUInt16) UNUSED(fmi3SetUInt32) UNUSED(fmi3SetUInt64) UNUSED(fmi3SetUInt8)

#else
/* ------------------------------------------------------------------ FMI 2 */
EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type type, fmi2String guid, fmi2String resources,
    const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)guid; (void)resources; (void)visible; (void)loggingOn;
    if (type != fmi2ModelExchange)
        return NULL;
    Shell *s = shell_new(instanceName);
    return glue_keep_logger(s, s ? &s->glue : NULL, callbacks);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Shell *)c)->time = startTime;
    return fmi2OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ((Shell *)c)->initializing = 1;
    return fmi2OK;
}

EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    shell_update(c, &info->newDiscreteStatesNeeded, &info->terminateSimulation,
                 &info->nominalsOfContinuousStatesChanged, &info->valuesOfContinuousStatesChanged,
                 &info->nextEventTimeDefined, &info->nextEventTime);
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    return (fmi2Status)shell_get(c, vr, nvr, value);
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    return (fmi2Status)shell_set(c, vr, nvr, value);
}

UNUSED(fmi2DeSerializeFMUstate) UNUSED(fmi2FreeFMUstate) UNUSED(fmi2GetBoolean)
UNUSED(fmi2GetDirectionalDerivative) UNUSED(fmi2GetFMUstate) UNUSED(fmi2GetInteger)
UNUSED(fmi2GetString) UNUSED(fmi2SerializeFMUstate) UNUSED(fmi2SerializedFMUstateSize)
UNUSED(fmi2SetBoolean) UNUSED(fmi2SetFMUstate) UNUSED(fmi2SetInteger) UNUSED(fmi2SetString)
#endif
