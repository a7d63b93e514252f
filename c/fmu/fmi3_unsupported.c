/*
 * fmi3_unsupported.c - the FMI 3 functions of what these FMUs do not offer.
 *
 * Every function of fmi3Functions.h is exported (an importer may look any of them up), but
 * Scheduled Execution, Co-Simulation's event mode, clocks, FMU state, adjoint derivatives, output derivatives and configuration mode are not provided (their
 * capability flags are false or absent in modelDescription.xml): these return fmi3Error
 * with a message saying so (or NULL for the other instantiation functions), and gets and
 * sets of types no variable has succeed only for an empty request. The functions that
 * fascdf's pythonfmu runtime refuses too are listed once, in fmi3_unsupported.h.
 */
#include <stddef.h>

#include "fmi3Functions.h"
#include "fmi3_layer.h"
#include "fmi3_unsupported.h"
#include "fmu_layer.h"

static fmi3Status fmi3_unsupported_call(fmi3Instance instance, const char *function, const char *why)
{
    return (fmi3Status)fmu_not_supported((fmu_instance *)instance, function, why);
}

static fmi3Instance fmi3_refuse_instantiation(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                                              const char *function)
{
    fmi3_log_without_instance(environment, logMessage, function, "only Co-Simulation and Model Exchange are supported");
    return NULL;
}

#define NO_EVENT_MODE "hasEventMode=\"false\""
#define NO_CLOCKS "the FMU has no clocks"
#define NO_FMU_STATE "canGetAndSetFMUState=\"false\""
#define NO_SERIALIZATION "canSerializeFMUState=\"false\""

#define FMI3_WHY_EVENT_MODE NO_EVENT_MODE
#define FMI3_WHY_STEP_MODE NO_EVENT_MODE ": the FMU is in Step Mode after fmi3ExitInitializationMode"
#define FMI3_WHY_CLOCKS NO_CLOCKS
#define FMI3_WHY_CONFIGURATION "the FMU has no structural parameters"
#define FMI3_WHY_PARTITION "Scheduled Execution is not supported"
#define FMI3_WHY_OUTPUT_DERIVATIVES "maxOutputDerivativeOrder=\"0\""
#define FMI3_WHY_ADJOINT "providesAdjointDerivatives=\"false\""

FMI3_DEFINE_REFUSED_INSTANTIATIONS
FMI3_UNSUPPORTED_FUNCTIONS(FMI3_DEFINE_UNSUPPORTED)

/* --- types no variable has ---------------------------------------------------------- */

FMI3_DEFINE_TYPES_NEITHER_HAS
FMI3_DEFINE_REFUSED_TYPE(Int64)
FMI3_DEFINE_REFUSED_TYPE(UInt64)
FMI3_DEFINE_REFUSED_TYPE(Boolean)

/* --- FMU state ------------------------------------------------------------------------ */

/* fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize,
   fmi3SerializeFMUState, fmi3DeserializeFMUState */
FMI_DEFINE_NO_FMU_STATE(fmi3, fmi3Instance, fmi3_unsupported_call, FMUState, Deserialize, NO_FMU_STATE,
                        NO_SERIALIZATION)
