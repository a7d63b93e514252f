/* A native FMI 2 Co-Simulation importer for the tests: it stands for a vendor tool (Modelica,
 * Simulink) that loads FMUs without any Python of its own. Each FMU's binary is loaded with
 * dlopen(RTLD_NOW | RTLD_LOCAL), as such tools do; nothing is preloaded.
 *
 * usage: fmi2_host ROUNDS STEPS STEP_SIZE GROUP...
 *   GROUP:  fmu LIBRARY GUID RESOURCE_URI COPIES [OPTION...]   COPIES instances of one FMU
 *   OPTION: real VR VALUE | integer VR VALUE | string VR TEXT  set in initialisation mode
 *           input VR OFFSET AMPLITUDE OMEGA     before each step: OFFSET + AMPLITUDE sin(OMEGA t)
 *           output VR                           printed after each step
 *           expect-init STATUS                  fmi2ExitInitializationMode must return STATUS
 *           expect-step STEP STATUS             fmi2DoStep number STEP (0-based) must return STATUS
 * Each round instantiates every copy, initialises, takes STEPS steps (all instances in turn
 * at each step), terminates, frees and dlcloses the libraries; the next round loads them
 * again. Output lines: "out ROUND GROUP COPY STEP v..." (%.17g), "init|step ... status S",
 * "freed ROUND GROUP COPY", and "done" last. Exit status 0 only if every status was the
 * expected one (OK where none is given). */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_GROUPS 8
#define MAX_COPIES 8
#define MAX_ITEMS 32

typedef struct {
    char kind; /* 'r', 'i', 's' */
    fmi2ValueReference vr;
    const char *text;
} Start;

typedef struct {
    fmi2ValueReference vr;
    double offset, amplitude, omega;
} Input;

typedef struct {
    const char *library, *guid, *resources;
    int copies;
    Start starts[MAX_ITEMS];
    int n_starts;
    Input inputs[MAX_ITEMS];
    int n_inputs;
    fmi2ValueReference outputs[MAX_ITEMS];
    int n_outputs;
    int expect_init, expect_step_index, expect_step;
    void *handle;
    fmi2Component components[MAX_COPIES];
    int alive[MAX_COPIES]; /* 1: stepping, 0: finished (freed or to be freed) */
} Group;

typedef struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2DoStepTYPE *DoStep;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetStringTYPE *SetString;
    fmi2GetRealTYPE *GetReal;
    fmi2TerminateTYPE *Terminate;
    fmi2FreeInstanceTYPE *FreeInstance;
} Api;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    va_start(args, message);
    fprintf(stderr, "[%s status %d %s] ", name, (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static int load(Group *group, Api *api) {
    group->handle = dlopen(group->library, RTLD_NOW | RTLD_LOCAL);
    if (!group->handle) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return -1;
    }
#define LOAD(field, name)                                                  \
    *(void **)(&api->field) = dlsym(group->handle, name);                  \
    if (!api->field) {                                                     \
        fprintf(stderr, "missing %s in %s\n", name, group->library);       \
        return -1;                                                         \
    }
    LOAD(Instantiate, "fmi2Instantiate") LOAD(SetupExperiment, "fmi2SetupExperiment")
    LOAD(EnterInitializationMode, "fmi2EnterInitializationMode")
    LOAD(ExitInitializationMode, "fmi2ExitInitializationMode") LOAD(DoStep, "fmi2DoStep")
    LOAD(SetReal, "fmi2SetReal") LOAD(SetInteger, "fmi2SetInteger") LOAD(SetString, "fmi2SetString")
    LOAD(GetReal, "fmi2GetReal") LOAD(Terminate, "fmi2Terminate") LOAD(FreeInstance, "fmi2FreeInstance")
#undef LOAD
    return 0;
}

static int parse(int argc, char **argv, Group *groups, int *n_groups) {
    int i = 4;
    *n_groups = 0;
    while (i < argc) {
        const char *word = argv[i];
        Group *g = *n_groups ? &groups[*n_groups - 1] : NULL;
        if (!strcmp(word, "fmu") && i + 4 < argc && *n_groups < MAX_GROUPS) {
            g = &groups[(*n_groups)++];
            memset(g, 0, sizeof *g);
            g->library = argv[i + 1];
            g->guid = argv[i + 2];
            g->resources = argv[i + 3];
            g->copies = atoi(argv[i + 4]);
            g->expect_step_index = -1;
            if (g->copies < 1 || g->copies > MAX_COPIES) return -1;
            i += 5;
        } else if (g && (!strcmp(word, "real") || !strcmp(word, "integer") || !strcmp(word, "string")) &&
                   i + 2 < argc && g->n_starts < MAX_ITEMS) {
            g->starts[g->n_starts++] = (Start){word[0], (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10), argv[i + 2]};
            i += 3;
        } else if (g && !strcmp(word, "input") && i + 4 < argc && g->n_inputs < MAX_ITEMS) {
            g->inputs[g->n_inputs++] = (Input){(fmi2ValueReference)strtoul(argv[i + 1], NULL, 10), atof(argv[i + 2]),
                                               atof(argv[i + 3]), atof(argv[i + 4])};
            i += 5;
        } else if (g && !strcmp(word, "output") && i + 1 < argc && g->n_outputs < MAX_ITEMS) {
            g->outputs[g->n_outputs++] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            i += 2;
        } else if (g && !strcmp(word, "expect-init") && i + 1 < argc) {
            g->expect_init = atoi(argv[i + 1]);
            i += 2;
        } else if (g && !strcmp(word, "expect-step") && i + 2 < argc) {
            g->expect_step_index = atoi(argv[i + 1]);
            g->expect_step = atoi(argv[i + 2]);
            i += 3;
        } else {
            fprintf(stderr, "cannot parse argument %d: %s\n", i, word);
            return -1;
        }
    }
    return *n_groups ? 0 : -1;
}

static int initialise(Group *g, Api *api, int round, int gi, int copy, fmi2CallbackFunctions *callbacks) {
    char name[64];
    snprintf(name, sizeof name, "g%dc%d", gi, copy);
    fmi2Component c = api->Instantiate(name, fmi2CoSimulation, g->guid, g->resources, callbacks, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return -1;
    }
    g->components[copy] = c;
    if (api->SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        api->EnterInitializationMode(c) != fmi2OK) {
        fprintf(stderr, "setup or entering initialisation failed\n");
        return -1;
    }
    for (int k = 0; k < g->n_starts; k++) {
        Start *s = &g->starts[k];
        fmi2Status status;
        if (s->kind == 'r') {
            fmi2Real value = atof(s->text);
            status = api->SetReal(c, &s->vr, 1, &value);
        } else if (s->kind == 'i') {
            fmi2Integer value = atoi(s->text);
            status = api->SetInteger(c, &s->vr, 1, &value);
        } else {
            fmi2String value = s->text;
            status = api->SetString(c, &s->vr, 1, &value);
        }
        if (status != fmi2OK) {
            fprintf(stderr, "setting start value of %u failed (%d)\n", s->vr, (int)status);
            return -1;
        }
    }
    fmi2Status status = api->ExitInitializationMode(c);
    printf("init %d %d %d status %d\n", round, gi, copy, (int)status);
    if ((int)status != g->expect_init) return -1;
    g->alive[copy] = status == fmi2OK;
    return 0;
}

static int step(Group *g, Api *api, int round, int gi, int copy, int k, double h) {
    fmi2Component c = g->components[copy];
    double t = k * h;
    for (int i = 0; i < g->n_inputs; i++) {
        Input *in = &g->inputs[i];
        fmi2Real value = in->offset + in->amplitude * sin(in->omega * t);
        if (api->SetReal(c, &in->vr, 1, &value) != fmi2OK) return -1;
    }
    fmi2Status status = api->DoStep(c, t, h, fmi2True);
    int expected = k == g->expect_step_index ? g->expect_step : fmi2OK;
    if (status != fmi2OK || k == g->expect_step_index) {
        printf("step %d %d %d %d status %d\n", round, gi, copy, k, (int)status);
        g->alive[copy] = 0;
        return (int)status == expected ? 0 : -1;
    }
    if (g->n_outputs) {
        fmi2Real values[MAX_ITEMS];
        if (api->GetReal(c, g->outputs, (size_t)g->n_outputs, values) != fmi2OK) return -1;
        printf("out %d %d %d %d", round, gi, copy, k);
        for (int i = 0; i < g->n_outputs; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    return 0;
}

int main(int argc, char **argv) {
    Group groups[MAX_GROUPS];
    Api apis[MAX_GROUPS];
    int n_groups = 0;
    if (argc < 5 || parse(argc, argv, groups, &n_groups) != 0) {
        fprintf(stderr, "usage: fmi2_host ROUNDS STEPS STEP_SIZE fmu LIBRARY GUID RESOURCE_URI COPIES [OPTION...]...\n");
        return 2;
    }
    int rounds = atoi(argv[1]), steps = atoi(argv[2]);
    double h = atof(argv[3]);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    int failed = 0;
    for (int round = 0; round < rounds && !failed; round++) {
        for (int gi = 0; gi < n_groups && !failed; gi++) {
            if (load(&groups[gi], &apis[gi]) != 0) return 1;
            for (int copy = 0; copy < groups[gi].copies && !failed; copy++) {
                failed = initialise(&groups[gi], &apis[gi], round, gi, copy, &callbacks) != 0;
            }
        }
        for (int k = 0; k < steps && !failed; k++) {
            for (int gi = 0; gi < n_groups && !failed; gi++) {
                for (int copy = 0; copy < groups[gi].copies && !failed; copy++) {
                    if (groups[gi].alive[copy]) failed = step(&groups[gi], &apis[gi], round, gi, copy, k, h) != 0;
                }
            }
        }
        fflush(stdout);
        for (int gi = 0; gi < n_groups; gi++) {
            Group *g = &groups[gi];
            for (int copy = 0; copy < g->copies; copy++) {
                if (!g->components[copy]) continue;
                if (g->alive[copy]) apis[gi].Terminate(g->components[copy]);
                apis[gi].FreeInstance(g->components[copy]);
                g->components[copy] = NULL;
                printf("freed %d %d %d\n", round, gi, copy);
            }
            if (g->handle) dlclose(g->handle);
            g->handle = NULL;
        }
    }
    printf(failed ? "failed\n" : "done\n");
    fflush(stdout);
    return failed ? 1 : 0;
}
