/* The harness of the FMI conformance suite (tests/test_conformance.py): the Calls table each
 * host fills in (fmi2_conformance.c, fmi3_conformance.c), the record of a sequence's statuses
 * and the command line; the sequences, written once for both FMI versions, are in
 * conformance_sequences.h. Each sequence runs on fresh instances of one FMU and prints
 *   SEQ <name> <status> <status> ...     the status of every call, in order (instantiation:
 *                                        0 for an instance, 3 for NULL)
 *   VALUE <name> <key> <value>           a value the suite compares between twins (%.17g)
 * A crash of the FMU ends the host there: the suite sees the missing sequences. The
 * sequences name what they test; the statuses the standard requires are the suite's.
 * Header-only; each host is one translation unit built with -Wall -Wextra -Werror. */
#ifndef FASCDF_TEST_CONFORMANCE_H
#define FASCDF_TEST_CONFORMANCE_H

#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef unsigned int Vr; /* fmi2ValueReference and fmi3ValueReference are both 32-bit unsigned */

#define MAX_STARTS 16
#define MAX_STATUSES 64
#define UNKNOWN_VR 999999u
#define STOP_TIME 10.0
#define STEP 1e-3

typedef struct {
    char kind; /* 'r', 'i', 's' */
    Vr vr;
    const char *text;
} Start;

/* What the suite tells the host about the FMU (command line). */
typedef struct {
    Vr input, output, parameter; /* a Real input, a Real output, a fixed Real parameter */
    double bad_value;            /* a value of `parameter` that ExitInitializationMode refuses */
    Start starts[MAX_STARTS];    /* set in initialisation mode before every exit */
    int n_starts;
} Fmu;

/* The FMI calls a sequence makes, for either version. A NULL pointer argument is passed on
   as NULL. Every function returns the FMI status. */
typedef struct {
    void *(*instantiate)(const char *name, int right_token);
    /* FMI 2: fmi2SetupExperiment then fmi2EnterInitializationMode (the worse status);
       FMI 3: fmi3EnterInitializationMode */
    int (*enter)(void *c, int stop_defined, double start, double stop);
    int (*exit_initialization)(void *c);
    int (*set_real)(void *c, const Vr *vr, size_t n, const double *values);
    int (*get_real)(void *c, const Vr *vr, size_t n, double *values);
    int (*get_integer)(void *c, const Vr *vr, size_t n); /* of a Real: a wrong type */
    int (*set_integer)(void *c, const Vr *vr, size_t n);
    int (*set_start)(void *c, const Start *start);
    int (*do_step)(void *c, double t, double h);
    /* After a Discard. FMI 2: fmi2GetBooleanStatus(fmi2Terminated) and fmi2GetRealStatus(
       fmi2LastSuccessfulTime); FMI 3: what the last fmi3DoStep returned. Worse status. */
    int (*after_discard)(void *c, int *terminated, double *last_successful_time);
    int (*terminate)(void *c);
    int (*reset)(void *c);
    int (*get_fmu_state)(void *c);
    void (*free_instance)(void *c);
    int (*set_debug_logging)(void *c, int on, size_t n, const char *const categories[]);
    /* a get and a set of a type no variable of these FMUs has (FMI 2: Boolean, FMI 3: Float32);
       with n = 0 the arrays passed are NULL */
    int (*get_unused_type)(void *c, const Vr *vr, size_t n);
    int (*set_unused_type)(void *c, const Vr *vr, size_t n);
    int (*get_directional_derivative)(void *c); /* no unknowns, no knowns */
} Calls;

typedef struct {
    const char *name;
    int statuses[MAX_STATUSES];
    int n;
} Record;

static void note(Record *r, int status) {
    if (r->n < MAX_STATUSES) r->statuses[r->n++] = status;
}

static void print_record(const Record *r) {
    printf("SEQ %s", r->name);
    for (int i = 0; i < r->n; i++) printf(" %d", r->statuses[i]);
    printf("\n");
    fflush(stdout);
}

static void print_value(const char *sequence, const char *key, double value) {
    printf("VALUE %s %s %.17g\n", sequence, key, value);
}

/* A fresh instance (status 0 noted) or NULL (3 noted). */
static void *start(const Calls *api, Record *r) {
    void *c = api->instantiate(r->name, 1);
    note(r, c ? 0 : 3);
    return c;
}

static int set_starts(const Calls *api, const Fmu *fmu, void *c) {
    int worst = 0;
    for (int i = 0; i < fmu->n_starts; i++) {
        int s = api->set_start(c, &fmu->starts[i]);
        if (s > worst) worst = s;
    }
    return worst;
}

/* enter (stop time STOP_TIME), the starts, exit: three statuses. */
static void initialise(const Calls *api, const Fmu *fmu, void *c, Record *r) {
    note(r, api->enter(c, 1, 0.0, STOP_TIME));
    note(r, set_starts(api, fmu, c));
    note(r, api->exit_initialization(c));
}

static int set_input(const Calls *api, const Fmu *fmu, void *c, double value) {
    return api->set_real(c, &fmu->input, 1, &value);
}

typedef void (*Sequence)(const Calls *api, const Fmu *fmu, Record *r);

typedef struct {
    const char *name;
    Sequence run;
} NamedSequence;

/* The token (FMI 2: the GUID; FMI 3: the instantiationToken) and the resources (FMI 2: a URI,
   FMI 3: a path) of the FMU the host runs: argv[2] and argv[3]. */
static const char *fmu_token, *fmu_resources;

/* Look up prefix#field (fmi2DoStep, ...) in `library` into table.field, or print what is
   missing and return 2 from the calling function. */
#define CONFORMANCE_LOAD(library, table, prefix, field)                  \
    *(void **)(&table.field) = dlsym(library, prefix #field);            \
    if (!table.field) {                                                  \
        fprintf(stderr, "missing %s%s\n", prefix, #field);               \
        return 2;                                                        \
    }

/* argv: LIBRARY TOKEN RESOURCES INPUT_VR OUTPUT_VR PARAMETER_VR BAD_VALUE [real|integer|string VR VALUE]...
   (LIBRARY, TOKEN and RESOURCES are the host's); then ONLY NAME... runs only those sequences. */
static int parse_fmu(int argc, char **argv, Fmu *fmu, int *first_only) {
    if (argc < 8) return -1;
    fmu->input = (Vr)strtoul(argv[4], NULL, 10);
    fmu->output = (Vr)strtoul(argv[5], NULL, 10);
    fmu->parameter = (Vr)strtoul(argv[6], NULL, 10);
    fmu->bad_value = atof(argv[7]);
    int i = 8;
    *first_only = argc;
    while (i < argc) {
        if (!strcmp(argv[i], "only")) {
            *first_only = i + 1;
            break;
        }
        if (i + 2 >= argc || fmu->n_starts >= MAX_STARTS || !strchr("ris", argv[i][0])) return -1;
        fmu->starts[fmu->n_starts++] = (Start){argv[i][0], (Vr)strtoul(argv[i + 1], NULL, 10), argv[i + 2]};
        i += 3;
    }
    return 0;
}

static int wanted(const char *name, int argc, char **argv, int first_only) {
    if (first_only >= argc) return 1;
    for (int i = first_only; i < argc; i++) {
        if (!strcmp(argv[i], name)) return 1;
    }
    return 0;
}

/* Every common sequence, then the version's own; "done" last. */
static int run_sequences(int argc, char **argv, const Calls *api, const NamedSequence *common, size_t n_common,
                         const NamedSequence *own, size_t n_own) {
    Fmu fmu;
    int first_only;
    memset(&fmu, 0, sizeof fmu);
    if (parse_fmu(argc, argv, &fmu, &first_only) != 0) {
        fprintf(stderr, "usage: %s LIBRARY TOKEN RESOURCES INPUT_VR OUTPUT_VR PARAMETER_VR BAD_VALUE "
                        "[real|integer|string VR VALUE]... [only NAME...]\n", argv[0]);
        return 2;
    }
    for (size_t k = 0; k < n_common + n_own; k++) {
        const NamedSequence *s = k < n_common
                                     ? &common[k]
                                     : &own[k - n_common];
        if (!wanted(s->name, argc, argv, first_only)) continue;
        Record record = {s->name, {0}, 0};
        s->run(api, &fmu, &record);
        print_record(&record);
    }
    printf("done\n");
    return 0;
}

#endif
