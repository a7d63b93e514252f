/* The call sequences of the FMI conformance suite (tests/test_conformance.py) on the harness of
 * conformance.h, written once for both FMI versions; COMMON_SEQUENCES lists them for
 * run_sequences. The sequences name what they test; the statuses the standard requires are the
 * suite's. Header-only; included by each host (fmi2_conformance.c, fmi3_conformance.c). */
#ifndef FASCDF_TEST_CONFORMANCE_SEQUENCES_H
#define FASCDF_TEST_CONFORMANCE_SEQUENCES_H

#include "conformance.h"

/* ---- the sequences --------------------------------------------------------------------------- */

static void normal_run(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    double y = 0.0;
    initialise(api, fmu, c, r);
    for (int k = 0; k < 3; k++) {
        note(r, set_input(api, fmu, c, 0.1 * (k + 1)));
        note(r, api->do_step(c, k * STEP, STEP));
    }
    note(r, api->get_real(c, &fmu->output, 1, &y));
    print_value(r->name, "output", y);
    note(r, api->terminate(c));
    api->free_instance(c);
}

static void get_in_instantiated(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    double y;
    if (!c) return;
    note(r, api->get_real(c, &fmu->output, 1, &y));
    api->free_instance(c);
}

static void step_in_instantiated(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    (void)fmu;
    if (!c) return;
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
}

static void step_in_initialization(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    (void)fmu;
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
}

static void enter_twice(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    (void)fmu;
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    api->free_instance(c);
}

static void exit_twice(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->exit_initialization(c));
    api->free_instance(c);
}

static void terminate_in_instantiated(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    (void)fmu;
    if (!c) return;
    note(r, api->terminate(c));
    api->free_instance(c);
}

static void terminate_in_initialization(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    (void)fmu;
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->terminate(c));
    api->free_instance(c);
}

/* terminate twice; get after terminate; step and set after terminate */
static void after_terminate(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    double y;
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    note(r, api->terminate(c));
    note(r, api->get_real(c, &fmu->output, 1, &y));
    note(r, set_input(api, fmu, c, 0.5));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->terminate(c));
    note(r, api->terminate(c));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->terminate(c));
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
}

/* NULL arrays with n > 0: the value array of a get (parameter in initialisation mode, output
   in step mode), the value reference array, the value array of a set; n = 0 with NULLs is fine. */
static void null_arrays(const Calls *api, const Fmu *fmu, Record *r) {
    double y = 0.0;
    void *c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->get_real(c, &fmu->parameter, 1, NULL));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->get_real(c, &fmu->input, 1, NULL));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_real(c, NULL, 0, NULL));
    note(r, api->set_real(c, NULL, 0, NULL));
    note(r, api->get_real(c, &fmu->output, 1, NULL));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_real(c, NULL, 1, &y));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->set_real(c, &fmu->input, 1, NULL));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->set_real(c, NULL, 1, &y));
    api->free_instance(c);
}

static void unknown_value_references(const Calls *api, const Fmu *fmu, Record *r) {
    static const Vr unknown = UNKNOWN_VR;
    double y = 0.0;
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_real(c, &unknown, 1, &y));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->set_real(c, &unknown, 1, &y));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->set_real(c, &unknown, 1, &y));
    api->free_instance(c);
}

static void wrong_types(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_integer(c, &fmu->output, 1));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->set_integer(c, &fmu->parameter, 1));
    api->free_instance(c);
}

static void set_what_cannot_be_set(const Calls *api, const Fmu *fmu, Record *r) {
    double value = 1.0;
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->set_real(c, &fmu->output, 1, &value));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, api->set_real(c, &fmu->output, 1, &value));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->set_real(c, &fmu->parameter, 1, &value));
    api->free_instance(c);
}

/* A non-finite input: Discard, then the status queries; a step after it is an Error. */
static void nan_input(const Calls *api, const Fmu *fmu, Record *r) {
    int terminated = -1;
    double last = -1.0, y = 0.0;
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    note(r, set_input(api, fmu, c, NAN));
    note(r, api->do_step(c, STEP, STEP));
    note(r, api->after_discard(c, &terminated, &last));
    print_value(r->name, "terminated", terminated);
    print_value(r->name, "last_successful_time", last);
    note(r, api->get_real(c, &fmu->output, 1, &y));
    note(r, api->terminate(c));
    note(r, api->reset(c));
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, set_input(api, fmu, c, INFINITY));
    note(r, api->do_step(c, 0.0, STEP));
    note(r, api->do_step(c, STEP, STEP));
    note(r, api->terminate(c));
    api->free_instance(c);
}

/* A refused parameter: ExitInitializationMode is an Error; get for diagnosis, no terminate,
   reset and a good run. */
static void bad_parameter(const Calls *api, const Fmu *fmu, Record *r) {
    double value = fmu->bad_value;
    void *c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, set_starts(api, fmu, c));
    note(r, api->set_real(c, &fmu->parameter, 1, &value));
    note(r, api->exit_initialization(c));
    note(r, api->get_real(c, &fmu->parameter, 1, &value));
    note(r, api->terminate(c));
    note(r, api->reset(c));
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    note(r, api->terminate(c));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    value = NAN;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, set_starts(api, fmu, c));
    note(r, api->set_real(c, &fmu->parameter, 1, &value));
    note(r, api->exit_initialization(c));
    api->free_instance(c);
}

/* Reset and reuse: the same run twice on one instance gives the same output. */
static void reset_and_reuse(const Calls *api, const Fmu *fmu, Record *r) {
    double y[2] = {0.0, 0.0};
    void *c = start(api, r);
    if (!c) return;
    for (int round = 0; round < 2; round++) {
        initialise(api, fmu, c, r);
        for (int k = 0; k < 3; k++) {
            note(r, set_input(api, fmu, c, 0.2));
            note(r, api->do_step(c, k * STEP, STEP));
        }
        note(r, api->get_real(c, &fmu->output, 1, &y[round]));
        note(r, api->reset(c));
    }
    print_value(r->name, "difference", y[1] - y[0]);
    api->free_instance(c);
}

/* currentCommunicationPoint: forward, back, within a few ulps (accepted). */
static void communication_points(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    note(r, api->do_step(c, 0.5, STEP));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    note(r, api->do_step(c, STEP, STEP));
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, 0.1));
    note(r, api->do_step(c, nextafter(nextafter(0.1, 1.0), 1.0), 0.1)); /* 2 ulps late: accepted */
    note(r, api->do_step(c, 0.2, 0.1));                                   /* back by the same: accepted */
    api->free_instance(c);
}

/* Step sizes and points that are no step: zero, negative, NaN, infinite; a step past the stop time. */
static void bad_steps(const Calls *api, const Fmu *fmu, Record *r) {
    const double points[][2] = {{0.0, 0.0}, {0.0, -STEP}, {0.0, NAN}, {0.0, INFINITY}, {NAN, STEP},
                                {0.0, 2 * STOP_TIME}};
    for (size_t i = 0; i < sizeof points / sizeof points[0]; i++) {
        void *c = start(api, r);
        if (!c) return;
        initialise(api, fmu, c, r);
        note(r, api->do_step(c, points[i][0], points[i][1]));
        api->free_instance(c);
    }
}

/* One huge step with no stop time (a plant would need 1e10 sub-steps). */
static void huge_step(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 0, 0.0, 0.0));
    note(r, set_starts(api, fmu, c));
    note(r, api->exit_initialization(c));
    note(r, api->do_step(c, 0.0, 1e6));
    api->free_instance(c);
}

static void wrong_token_and_fmu_state(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = api->instantiate(r->name, 0);
    note(r, c ? 0 : 3);
    if (c) api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_fmu_state(c));
    api->free_instance(c);
}

/* An instance freed in every state (no status; the host must survive it). */
static void free_in_every_state(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
}

/* Instance names: NULL, empty and only white space are refused (NULL), a name with spaces in it
   is one (fmi_contract.h, choice 7). */
static void instance_names(const Calls *api, const Fmu *fmu, Record *r) {
    static const char *const refused[] = {NULL, "", " \t"};
    (void)fmu;
    for (size_t k = 0; k < sizeof refused / sizeof refused[0]; k++) {
        void *c = api->instantiate(refused[k], 1);
        note(r, c ? 0 : 3);
        if (c) api->free_instance(c);
    }
    void *c = api->instantiate(" a name ", 1);
    note(r, c ? 0 : 3);
    if (c) api->free_instance(c);
}

/* SetDebugLogging: every category (n = 0), known ones on and off; an unknown category is an
   Error (choice 8), so the instance is in the Error state; NULL categories with n > 0 and a
   NULL category are Errors too. */
static void debug_logging(const Calls *api, const Fmu *fmu, Record *r) {
    static const char *const known[] = {"logStatusError", "logAll"};
    static const char *const unknown[] = {"logStatusWarning", "logEverything"};
    static const char *const null_entry[] = {NULL};
    (void)fmu;
    void *c = start(api, r);
    if (!c) return;
    note(r, api->set_debug_logging(c, 1, 0, NULL));
    note(r, api->set_debug_logging(c, 1, 2, known));
    note(r, api->set_debug_logging(c, 0, 2, known));
    note(r, api->set_debug_logging(c, 1, 2, unknown));
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->set_debug_logging(c, 1, 1, NULL));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->set_debug_logging(c, 1, 1, null_entry));
    api->free_instance(c);
}

/* A get and a set of a type no variable has: an empty request is OK (choice 9), one value an
   Error (the instance then in the Error state: the step is refused); no get in Instantiated. */
static void empty_requests(const Calls *api, const Fmu *fmu, Record *r) {
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_unused_type(c, NULL, 0));
    note(r, api->set_unused_type(c, NULL, 0));
    note(r, api->get_unused_type(c, &fmu->output, 1));
    note(r, api->do_step(c, 0.0, STEP));
    api->free_instance(c);
    c = start(api, r);
    if (!c) return;
    note(r, api->get_unused_type(c, NULL, 0));
    api->free_instance(c);
}

/* A function neither twin offers: an Error like any other, so the instance is in the Error state. */
static void unsupported_call(const Calls *api, const Fmu *fmu, Record *r) {
    double y = 0.0;
    void *c = start(api, r);
    if (!c) return;
    initialise(api, fmu, c, r);
    note(r, api->get_directional_derivative(c));
    note(r, api->do_step(c, 0.0, STEP));
    note(r, api->get_real(c, &fmu->output, 1, &y));
    api->free_instance(c);
}

/* An experiment that starts at 2 s: the first step must start there. */
static void start_time(const Calls *api, const Fmu *fmu, Record *r) {
    for (int at_start = 0; at_start < 2; at_start++) {
        void *c = start(api, r);
        if (!c) return;
        note(r, api->enter(c, 1, 2.0, STOP_TIME));
        note(r, set_starts(api, fmu, c));
        note(r, api->exit_initialization(c));
        note(r, api->do_step(c, at_start ? 2.0 : 0.0, STEP));
        api->free_instance(c);
    }
}

static const NamedSequence COMMON_SEQUENCES[] = {
    {"normal_run", normal_run},
    {"get_in_instantiated", get_in_instantiated},
    {"step_in_instantiated", step_in_instantiated},
    {"step_in_initialization", step_in_initialization},
    {"enter_twice", enter_twice},
    {"exit_twice", exit_twice},
    {"terminate_in_instantiated", terminate_in_instantiated},
    {"terminate_in_initialization", terminate_in_initialization},
    {"after_terminate", after_terminate},
    {"null_arrays", null_arrays},
    {"unknown_value_references", unknown_value_references},
    {"wrong_types", wrong_types},
    {"set_what_cannot_be_set", set_what_cannot_be_set},
    {"nan_input", nan_input},
    {"bad_parameter", bad_parameter},
    {"reset_and_reuse", reset_and_reuse},
    {"communication_points", communication_points},
    {"bad_steps", bad_steps},
    {"huge_step", huge_step},
    {"wrong_token_and_fmu_state", wrong_token_and_fmu_state},
    {"free_in_every_state", free_in_every_state},
    {"instance_names", instance_names},
    {"debug_logging", debug_logging},
    {"empty_requests", empty_requests},
    {"unsupported_call", unsupported_call},
    {"start_time", start_time},
};
#define N_COMMON_SEQUENCES (sizeof COMMON_SEQUENCES / sizeof COMMON_SEQUENCES[0])

/* A host's main: argv[1] loaded with dlopen(RTLD_NOW | RTLD_LOCAL) as vendor tools do, its
   functions looked up by load (0, or 2 after printing what is missing), then every common
   sequence and the version's own. */
static int conformance_main(int argc, char **argv, const Calls *api, const NamedSequence *own, size_t n_own,
                            int (*load)(void *library)) {
    if (argc >= 8) {
        void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
        if (!library) {
            fprintf(stderr, "dlopen failed: %s\n", dlerror());
            return 2;
        }
        if (load(library) != 0) return 2;
        fmu_token = argv[2];
        fmu_resources = argv[3];
    }
    return run_sequences(argc, argv, api, COMMON_SEQUENCES, N_COMMON_SEQUENCES, own, n_own);
}

#endif
