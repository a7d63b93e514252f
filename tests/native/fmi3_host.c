/* A native FMI 3 Co-Simulation importer for the tests: it stands for a vendor tool or a
 * real-time target loading FMUs without any Python. Each FMU's binary is loaded with
 * dlopen(RTLD_NOW | RTLD_LOCAL), as such tools do; nothing is preloaded.
 *
 * usage: fmi3_host ROUNDS STEPS STEP_SIZE GROUP...
 *   GROUP:  fmu LIBRARY TOKEN RESOURCE_PATH COPIES [OPTION...]  COPIES instances of one FMU
 *   OPTION: real VR VALUE | integer VR VALUE | string VR TEXT   set in initialisation mode
 *           input VR OFFSET AMPLITUDE OMEGA      before each step: OFFSET + AMPLITUDE sin(OMEGA t)
 *           output VR                            printed after each step (a scalar Float64)
 *           expect-init STATUS                   fmi3ExitInitializationMode must return STATUS
 *           expect-step STEP STATUS              fmi3DoStep number STEP (0-based) must return STATUS
 * (the grammar of tests/native/fmi2_host.c's general form). Each round instantiates every
 * copy, initialises, takes STEPS steps (all instances in turn at each step), terminates,
 * frees and dlcloses the libraries; the next round loads them again. Output lines:
 * "out ROUND GROUP COPY STEP v..." (%.17g), "init|step ... status S", "freed ROUND GROUP COPY",
 * then "mapped libpython N" (N = 1 if a libpython is mapped into the process) and "done".
 * Exit status 0 only if every status was the expected one (OK where none is given). */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define MAX_GROUPS 8
#define MAX_COPIES 8
#define MAX_ITEMS 32

typedef struct {
    char kind; /* 'r', 'i', 's' */
    fmi3ValueReference vr;
    const char *text;
} Start;

typedef struct {
    fmi3ValueReference vr;
    double offset, amplitude, omega;
} Input;

typedef struct {
    const char *library, *token, *resources;
    int copies;
    Start starts[MAX_ITEMS];
    int n_starts;
    Input inputs[MAX_ITEMS];
    int n_inputs;
    fmi3ValueReference outputs[MAX_ITEMS];
    int n_outputs;
    int expect_init, expect_step_index, expect_step;
    void *handle;
    fmi3Instance instances[MAX_COPIES];
    int alive[MAX_COPIES]; /* 1: stepping; 0: finished (to be freed) */
} Group;

typedef struct {
    fmi3InstantiateCoSimulationTYPE *InstantiateCoSimulation;
    fmi3EnterInitializationModeTYPE *EnterInitializationMode;
    fmi3ExitInitializationModeTYPE *ExitInitializationMode;
    fmi3DoStepTYPE *DoStep;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3SetInt32TYPE *SetInt32;
    fmi3SetStringTYPE *SetString;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3TerminateTYPE *Terminate;
    fmi3FreeInstanceTYPE *FreeInstance;
} Api;

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    fprintf(stderr, "[%s status %d %s] %s\n", (const char *)env, (int)status, category ? category : "",
            message ? message : "");
}

static int load(Group *group, Api *api) {
    group->handle = dlopen(group->library, RTLD_NOW | RTLD_LOCAL);
    if (!group->handle) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return -1;
    }
#define LOAD(field, name)                                              \
    *(void **)(&api->field) = dlsym(group->handle, name);              \
    if (!api->field) {                                                 \
        fprintf(stderr, "missing %s in %s\n", name, group->library);   \
        return -1;                                                     \
    }
    LOAD(InstantiateCoSimulation, "fmi3InstantiateCoSimulation")
    LOAD(EnterInitializationMode, "fmi3EnterInitializationMode")
    LOAD(ExitInitializationMode, "fmi3ExitInitializationMode") LOAD(DoStep, "fmi3DoStep")
    LOAD(SetFloat64, "fmi3SetFloat64") LOAD(SetInt32, "fmi3SetInt32") LOAD(SetString, "fmi3SetString")
    LOAD(GetFloat64, "fmi3GetFloat64") LOAD(Terminate, "fmi3Terminate") LOAD(FreeInstance, "fmi3FreeInstance")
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
            g->token = argv[i + 2];
            g->resources = argv[i + 3];
            g->copies = atoi(argv[i + 4]);
            g->expect_step_index = -1;
            if (g->copies < 1 || g->copies > MAX_COPIES) return -1;
            i += 5;
        } else if (g && (!strcmp(word, "real") || !strcmp(word, "integer") || !strcmp(word, "string")) &&
                   i + 2 < argc && g->n_starts < MAX_ITEMS) {
            g->starts[g->n_starts++] = (Start){word[0], (fmi3ValueReference)strtoul(argv[i + 1], NULL, 10), argv[i + 2]};
            i += 3;
        } else if (g && !strcmp(word, "input") && i + 4 < argc && g->n_inputs < MAX_ITEMS) {
            g->inputs[g->n_inputs++] = (Input){(fmi3ValueReference)strtoul(argv[i + 1], NULL, 10), atof(argv[i + 2]),
                                               atof(argv[i + 3]), atof(argv[i + 4])};
            i += 5;
        } else if (g && !strcmp(word, "output") && i + 1 < argc && g->n_outputs < MAX_ITEMS) {
            g->outputs[g->n_outputs++] = (fmi3ValueReference)strtoul(argv[i + 1], NULL, 10);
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

static char names[MAX_GROUPS][MAX_COPIES][32];

static int initialise(Group *g, Api *api, int round, int gi, int copy) {
    char *name = names[gi][copy];
    snprintf(name, sizeof names[gi][copy], "g%dc%d", gi, copy);
    fmi3Instance c = api->InstantiateCoSimulation(name, g->token, g->resources, fmi3False, fmi3True, fmi3False,
                                                  fmi3False, NULL, 0, name, log_message, NULL);
    if (!c) {
        fprintf(stderr, "fmi3InstantiateCoSimulation failed\n");
        return -1;
    }
    g->instances[copy] = c;
    if (api->EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK) {
        fprintf(stderr, "entering initialisation failed\n");
        return -1;
    }
    for (int k = 0; k < g->n_starts; k++) {
        Start *s = &g->starts[k];
        fmi3Status status;
        if (s->kind == 'r') {
            fmi3Float64 value = atof(s->text);
            status = api->SetFloat64(c, &s->vr, 1, &value, 1);
        } else if (s->kind == 'i') {
            fmi3Int32 value = atoi(s->text);
            status = api->SetInt32(c, &s->vr, 1, &value, 1);
        } else {
            fmi3String value = s->text;
            status = api->SetString(c, &s->vr, 1, &value, 1);
        }
        if (status != fmi3OK) {
            fprintf(stderr, "setting start value of %u failed (%d)\n", s->vr, (int)status);
            return -1;
        }
    }
    fmi3Status status = api->ExitInitializationMode(c);
    printf("init %d %d %d status %d\n", round, gi, copy, (int)status);
    if ((int)status != g->expect_init) return -1;
    g->alive[copy] = status == fmi3OK;
    return 0;
}

static int step(Group *g, Api *api, int round, int gi, int copy, int k, double h) {
    fmi3Instance c = g->instances[copy];
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    double t = k * h;
    for (int i = 0; i < g->n_inputs; i++) {
        Input *in = &g->inputs[i];
        fmi3Float64 value = in->offset + in->amplitude * sin(in->omega * t);
        if (api->SetFloat64(c, &in->vr, 1, &value, 1) != fmi3OK) return -1;
    }
    fmi3Status status = api->DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last);
    int expected = k == g->expect_step_index ? g->expect_step : fmi3OK;
    if (status != fmi3OK || k == g->expect_step_index) {
        printf("step %d %d %d %d status %d terminate %d\n", round, gi, copy, k, (int)status, (int)terminate);
        g->alive[copy] = 0;
        return (int)status == expected ? 0 : -1;
    }
    if (g->n_outputs) {
        fmi3Float64 values[MAX_ITEMS];
        if (api->GetFloat64(c, g->outputs, (size_t)g->n_outputs, values, (size_t)g->n_outputs) != fmi3OK) return -1;
        printf("out %d %d %d %d", round, gi, copy, k);
        for (int i = 0; i < g->n_outputs; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    return 0;
}

static int libpython_mapped(void) {
    char line[4096];
    int mapped = 0;
    FILE *maps = fopen("/proc/self/maps", "r");
    if (maps == NULL) return -1;
    while (fgets(line, sizeof line, maps) != NULL) {
        if (strstr(line, "libpython") != NULL) mapped = 1;
    }
    fclose(maps);
    return mapped;
}

int main(int argc, char **argv) {
    Group groups[MAX_GROUPS];
    Api apis[MAX_GROUPS];
    int n_groups = 0;
    if (argc < 5 || parse(argc, argv, groups, &n_groups) != 0) {
        fprintf(stderr, "usage: fmi3_host ROUNDS STEPS STEP_SIZE fmu LIBRARY TOKEN RESOURCE_PATH COPIES [OPTION...]...\n");
        return 2;
    }
    int rounds = atoi(argv[1]), steps = atoi(argv[2]), mapped = 0;
    double h = atof(argv[3]);
    int failed = 0;
    for (int round = 0; round < rounds && !failed; round++) {
        for (int gi = 0; gi < n_groups && !failed; gi++) {
            if (load(&groups[gi], &apis[gi]) != 0) return 1;
            for (int copy = 0; copy < groups[gi].copies && !failed; copy++) {
                failed = initialise(&groups[gi], &apis[gi], round, gi, copy) != 0;
            }
        }
        for (int k = 0; k < steps && !failed; k++) {
            for (int gi = 0; gi < n_groups && !failed; gi++) {
                for (int copy = 0; copy < groups[gi].copies && !failed; copy++) {
                    if (groups[gi].alive[copy]) failed = step(&groups[gi], &apis[gi], round, gi, copy, k, h) != 0;
                }
            }
        }
        mapped |= libpython_mapped();
        fflush(stdout);
        for (int gi = 0; gi < n_groups; gi++) {
            Group *g = &groups[gi];
            for (int copy = 0; copy < g->copies; copy++) {
                if (!g->instances[copy]) continue;
                if (g->alive[copy]) apis[gi].Terminate(g->instances[copy]);
                apis[gi].FreeInstance(g->instances[copy]);
                g->instances[copy] = NULL;
                printf("freed %d %d %d\n", round, gi, copy);
            }
            if (g->handle) dlclose(g->handle);
            g->handle = NULL;
        }
    }
    printf("mapped libpython %d\n", mapped);
    printf(failed ? "failed\n" : "done\n");
    fflush(stdout);
    return failed ? 1 : 0;
}
