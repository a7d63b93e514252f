/* The FMI 2 host of the conformance suite: the sequences of conformance_sequences.h, and FMI 2's
 * own (fmi2SetupExperiment, the status queries, fmi2CancelStep), on one FMU's binary loaded
 * with dlopen(RTLD_NOW | RTLD_LOCAL) as vendor tools do. Log messages go to stderr.
 * usage: fmi2_conformance LIBRARY GUID RESOURCE_URI INPUT_VR OUTPUT_VR PARAMETER_VR BAD_VALUE
 *        [real|integer|string VR VALUE]... [only NAME...] */
#include <stdarg.h>

#include "fmi2Functions.h"
#include "conformance_sequences.h"

static struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2SetRealTYPE *SetReal;
    fmi2GetRealTYPE *GetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2SetStringTYPE *SetString;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2FreeInstanceTYPE *FreeInstance;
} fmi;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    va_start(args, message);
    fprintf(stderr, "[%s status %d %s] ", name ? name : "", (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *instantiate(const char *name, int right_token) {
    return fmi.Instantiate(name, fmi2CoSimulation, right_token ? fmu_token : "{not-this-fmu}", fmu_resources,
                           &callbacks, fmi2False, fmi2False);
}

static int enter(void *c, int stop_defined, double start_time, double stop) {
    int setup = fmi.SetupExperiment(c, fmi2False, 0.0, start_time, stop_defined ? fmi2True : fmi2False, stop);
    int entered = fmi.EnterInitializationMode(c);
    return setup > entered ? setup : entered;
}

static int exit_initialization(void *c) { return fmi.ExitInitializationMode(c); }
static int set_real(void *c, const Vr *vr, size_t n, const double *v) { return fmi.SetReal(c, vr, n, v); }
static int get_real(void *c, const Vr *vr, size_t n, double *v) { return fmi.GetReal(c, vr, n, v); }

static int get_integer(void *c, const Vr *vr, size_t n) {
    fmi2Integer values[4];
    return fmi.GetInteger(c, vr, n, values);
}

static int set_integer(void *c, const Vr *vr, size_t n) {
    const fmi2Integer values[4] = {1, 1, 1, 1};
    return fmi.SetInteger(c, vr, n, values);
}

static int set_start(void *c, const Start *s) {
    if (s->kind == 'r') {
        fmi2Real value = atof(s->text);
        return fmi.SetReal(c, &s->vr, 1, &value);
    }
    if (s->kind == 'i') {
        fmi2Integer value = atoi(s->text);
        return fmi.SetInteger(c, &s->vr, 1, &value);
    }
    fmi2String value = s->text;
    return fmi.SetString(c, &s->vr, 1, &value);
}

static int do_step(void *c, double t, double h) { return fmi.DoStep(c, t, h, fmi2True); }

static int after_discard(void *c, int *terminated, double *last) {
    fmi2Boolean value = fmi2False;
    int a = fmi.GetBooleanStatus(c, fmi2Terminated, &value);
    int b = fmi.GetRealStatus(c, fmi2LastSuccessfulTime, last);
    *terminated = value == fmi2True;
    return a > b ? a : b;
}

static int terminate(void *c) { return fmi.Terminate(c); }
static int reset(void *c) { return fmi.Reset(c); }

static int get_fmu_state(void *c) {
    fmi2FMUstate state = NULL;
    return fmi.GetFMUstate(c, &state);
}

static void free_instance(void *c) { fmi.FreeInstance(c); }

static int set_debug_logging(void *c, int on, size_t n, const char *const categories[]) {
    return fmi.SetDebugLogging(c, on ? fmi2True : fmi2False, n, categories);
}

static int get_unused_type(void *c, const Vr *vr, size_t n) {
    fmi2Boolean values[4];
    return fmi.GetBoolean(c, vr, n, n ? values : NULL);
}

static int set_unused_type(void *c, const Vr *vr, size_t n) {
    const fmi2Boolean values[4] = {fmi2True, fmi2True, fmi2True, fmi2True};
    return fmi.SetBoolean(c, vr, n, n ? values : NULL);
}

static int get_directional_derivative(void *c) { return fmi.GetDirectionalDerivative(c, NULL, 0, NULL, 0, NULL, NULL); }

static const Calls api = {instantiate, enter, exit_initialization, set_real, get_real, get_integer, set_integer,
                          set_start, do_step, after_discard, terminate, reset, get_fmu_state, free_instance,
                          set_debug_logging, get_unused_type, set_unused_type, get_directional_derivative};

/* ---- FMI 2's own sequences ------------------------------------------------------------------ */

static void setup_experiment(const Calls *calls, const Fmu *fmu, Record *r) {
    void *c = start(calls, r);
    if (!c) return;
    note(r, fmi.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, -1.0)); /* stop before start */
    fmi.FreeInstance(c);
    c = start(calls, r);
    if (!c) return;
    initialise(calls, fmu, c, r);
    note(r, fmi.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0)); /* in step mode */
    fmi.FreeInstance(c);
}

static void status_queries(const Calls *calls, const Fmu *fmu, Record *r) {
    fmi2Boolean terminated = fmi2True;
    fmi2Real last = -1.0;
    fmi2Status pending;
    void *c = start(calls, r);
    if (!c) return;
    note(r, fmi.GetBooleanStatus(c, fmi2Terminated, &terminated)); /* Instantiated */
    fmi.FreeInstance(c);
    c = start(calls, r);
    if (!c) return;
    initialise(calls, fmu, c, r);
    note(r, fmi.DoStep(c, 0.0, STEP, fmi2True));
    note(r, fmi.GetBooleanStatus(c, fmi2Terminated, &terminated));
    note(r, fmi.GetRealStatus(c, fmi2LastSuccessfulTime, &last));
    print_value(r->name, "terminated", terminated == fmi2True);
    print_value(r->name, "last_successful_time", last);
    note(r, fmi.GetStatus(c, fmi2DoStepStatus, &pending));   /* never pending: Discard */
    note(r, fmi.GetRealStatus(c, fmi2DoStepStatus, &last));  /* not a Real status: Discard */
    note(r, fmi.GetRealStatus(c, fmi2LastSuccessfulTime, NULL));
    fmi.FreeInstance(c);
    c = start(calls, r);
    if (!c) return;
    initialise(calls, fmu, c, r);
    note(r, fmi.CancelStep(c));
    fmi.FreeInstance(c);
}

static const NamedSequence FMI2_SEQUENCES[] = {
    {"setup_experiment", setup_experiment},
    {"status_queries", status_queries},
};

static int load(void *library) {
#define LOAD(field) CONFORMANCE_LOAD(library, fmi, "fmi2", field)
    LOAD(Instantiate) LOAD(SetupExperiment) LOAD(EnterInitializationMode) LOAD(ExitInitializationMode)
    LOAD(DoStep) LOAD(CancelStep) LOAD(SetReal) LOAD(GetReal) LOAD(SetInteger) LOAD(GetInteger)
    LOAD(SetString) LOAD(SetBoolean) LOAD(GetBoolean) LOAD(GetStatus) LOAD(GetRealStatus)
    LOAD(GetBooleanStatus) LOAD(SetDebugLogging) LOAD(GetFMUstate) LOAD(GetDirectionalDerivative)
    LOAD(Terminate) LOAD(Reset) LOAD(FreeInstance)
#undef LOAD
    return 0;
}

int main(int argc, char **argv) {
    return conformance_main(argc, argv, &api, FMI2_SEQUENCES, sizeof FMI2_SEQUENCES / sizeof FMI2_SEQUENCES[0],
                            load);
}
