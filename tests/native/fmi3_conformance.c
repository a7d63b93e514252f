/* The FMI 3 host of the conformance suite: the sequences of conformance_sequences.h, and FMI 3's own
 * (nValues, the `time` variable, the experiment of fmi3EnterInitializationMode, what
 * fmi3DoStep returns), on one FMU's binary loaded with dlopen(RTLD_NOW | RTLD_LOCAL).
 * usage: fmi3_conformance LIBRARY TOKEN RESOURCE_PATH INPUT_VR OUTPUT_VR PARAMETER_VR BAD_VALUE
 *        [real|integer|string VR VALUE]... [only NAME...] */
#include "fmi3Functions.h"
#include "conformance_sequences.h"

static struct {
    fmi3InstantiateCoSimulationTYPE *InstantiateCoSimulation;
    fmi3EnterInitializationModeTYPE *EnterInitializationMode;
    fmi3ExitInitializationModeTYPE *ExitInitializationMode;
    fmi3DoStepTYPE *DoStep;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3SetInt32TYPE *SetInt32;
    fmi3GetInt32TYPE *GetInt32;
    fmi3SetStringTYPE *SetString;
    fmi3SetFloat32TYPE *SetFloat32;
    fmi3GetFloat32TYPE *GetFloat32;
    fmi3SetDebugLoggingTYPE *SetDebugLogging;
    fmi3GetFMUStateTYPE *GetFMUState;
    fmi3GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi3TerminateTYPE *Terminate;
    fmi3ResetTYPE *Reset;
    fmi3FreeInstanceTYPE *FreeInstance;
} fmi;

static fmi3Boolean last_terminate = fmi3False, last_early = fmi3True;
static fmi3Float64 last_time = -1.0;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[status %d %s] %s\n", (int)status, category ? category : "", message ? message : "");
}

static void *instantiate(const char *name, int right_token) {
    return fmi.InstantiateCoSimulation(name, right_token ? fmu_token : "{not-this-fmu}", fmu_resources, fmi3False,
                                       fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
}

static int enter(void *c, int stop_defined, double start_time, double stop) {
    return fmi.EnterInitializationMode(c, fmi3False, 0.0, start_time, stop_defined ? fmi3True : fmi3False, stop);
}

static int exit_initialization(void *c) { return fmi.ExitInitializationMode(c); }
static int set_real(void *c, const Vr *vr, size_t n, const double *v) { return fmi.SetFloat64(c, vr, n, v, n); }
static int get_real(void *c, const Vr *vr, size_t n, double *v) { return fmi.GetFloat64(c, vr, n, v, n); }

static int get_integer(void *c, const Vr *vr, size_t n) {
    fmi3Int32 values[4];
    return fmi.GetInt32(c, vr, n, values, n);
}

static int set_integer(void *c, const Vr *vr, size_t n) {
    const fmi3Int32 values[4] = {1, 1, 1, 1};
    return fmi.SetInt32(c, vr, n, values, n);
}

static int set_start(void *c, const Start *s) {
    if (s->kind == 'r') {
        fmi3Float64 value = atof(s->text);
        return fmi.SetFloat64(c, &s->vr, 1, &value, 1);
    }
    if (s->kind == 'i') {
        fmi3Int32 value = atoi(s->text);
        return fmi.SetInt32(c, &s->vr, 1, &value, 1);
    }
    fmi3String value = s->text;
    return fmi.SetString(c, &s->vr, 1, &value, 1);
}

static int do_step(void *c, double t, double h) {
    fmi3Boolean event = fmi3True;
    last_terminate = fmi3False;
    last_early = fmi3True;
    last_time = -1.0;
    return fmi.DoStep(c, t, h, fmi3True, &event, &last_terminate, &last_early, &last_time);
}

static int after_discard(void *c, int *terminated, double *last) {
    (void)c;
    *terminated = last_terminate == fmi3True;
    *last = last_time;
    return last_early == fmi3False ? 0 : 3;
}

static int terminate(void *c) { return fmi.Terminate(c); }
static int reset(void *c) { return fmi.Reset(c); }

static int get_fmu_state(void *c) {
    fmi3FMUState state = NULL;
    return fmi.GetFMUState(c, &state);
}

static void free_instance(void *c) { fmi.FreeInstance(c); }

static int set_debug_logging(void *c, int on, size_t n, const char *const categories[]) {
    return fmi.SetDebugLogging(c, on ? fmi3True : fmi3False, n, categories);
}

static int get_unused_type(void *c, const Vr *vr, size_t n) {
    fmi3Float32 values[4];
    return fmi.GetFloat32(c, vr, n, n ? values : NULL, n);
}

static int set_unused_type(void *c, const Vr *vr, size_t n) {
    const fmi3Float32 values[4] = {1.0f, 1.0f, 1.0f, 1.0f};
    return fmi.SetFloat32(c, vr, n, n ? values : NULL, n);
}

static int get_directional_derivative(void *c) {
    return fmi.GetDirectionalDerivative(c, NULL, 0, NULL, 0, NULL, 0, NULL, 0);
}

static const Calls api = {instantiate, enter, exit_initialization, set_real, get_real, get_integer, set_integer,
                          set_start, do_step, after_discard, terminate, reset, get_fmu_state, free_instance,
                          set_debug_logging, get_unused_type, set_unused_type, get_directional_derivative};

/* ---- FMI 3's own sequences ------------------------------------------------------------------ */

static void values_and_time(const Calls *calls, const Fmu *fmu, Record *r) {
    fmi3Float64 values[2] = {0.0, 0.0};
    void *c = start(calls, r);
    if (!c) return;
    initialise(calls, fmu, c, r);
    note(r, fmi.GetFloat64(c, &fmu->output, 1, values, 2)); /* nValues does not match */
    fmi.FreeInstance(c);
    c = start(calls, r);
    if (!c) return;
    initialise(calls, fmu, c, r);
    note(r, fmi.GetFloat64(c, &fmu->output, 1, NULL, 0)); /* nValues 0 for a scalar */
    fmi.FreeInstance(c);
    c = start(calls, r);
    if (!c) return;
    note(r, enter(c, 1, 0.0, -1.0)); /* stop before start */
    fmi.FreeInstance(c);
}

static void step_results(const Calls *calls, const Fmu *fmu, Record *r) {
    void *c = start(calls, r);
    if (!c) return;
    initialise(calls, fmu, c, r);
    note(r, do_step(c, 0.0, STEP));
    print_value(r->name, "terminate", last_terminate == fmi3True);
    print_value(r->name, "early_return", last_early == fmi3True);
    print_value(r->name, "last_successful_time", last_time);
    note(r, fmi.DoStep(c, STEP, STEP, fmi3True, NULL, NULL, NULL, NULL)); /* outputs may be NULL? no: Error */
    fmi.FreeInstance(c);
}

static const NamedSequence FMI3_SEQUENCES[] = {
    {"values_and_time", values_and_time},
    {"step_results", step_results},
};

static int load(void *library) {
#define LOAD(field) CONFORMANCE_LOAD(library, fmi, "fmi3", field)
    LOAD(InstantiateCoSimulation) LOAD(EnterInitializationMode) LOAD(ExitInitializationMode) LOAD(DoStep)
    LOAD(SetFloat64) LOAD(GetFloat64) LOAD(SetInt32) LOAD(GetInt32) LOAD(SetString) LOAD(SetFloat32)
    LOAD(GetFloat32) LOAD(SetDebugLogging) LOAD(GetFMUState) LOAD(GetDirectionalDerivative) LOAD(Terminate)
    LOAD(Reset) LOAD(FreeInstance)
#undef LOAD
    return 0;
}

int main(int argc, char **argv) {
    return conformance_main(argc, argv, &api, FMI3_SEQUENCES, sizeof FMI3_SEQUENCES / sizeof FMI3_SEQUENCES[0],
                            load);
}
