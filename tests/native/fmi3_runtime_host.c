/* A native FMI 3 Co-Simulation importer for the tests (C only, dlopen(RTLD_NOW | RTLD_LOCAL),
 * nothing preloaded): the FMI 3 counterpart of fmi2_host.c, smaller.
 *
 * usage: fmi3_runtime_host LIBRARY TOKEN RESOURCE_PATH STEPS STEP_SIZE [OPTION...]
 *   OPTION: real VR VALUE               fmi3SetFloat64 in initialisation mode
 *           input VR                    before each step: 0.1 + 0.5 sin(3 t)
 *           output VR                   printed after each step: "out STEP v..."
 *           expect-init STATUS          fmi3ExitInitializationMode must return STATUS
 * Prints "init status S", the outputs, "freed", "done"; exit status 0 only if every status
 * was the expected one. */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define MAX_ITEMS 32

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[status %d %s] %s\n", (int)status, category ? category : "", message ? message : "");
}

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: fmi3_runtime_host LIBRARY TOKEN RESOURCE_PATH STEPS STEP_SIZE [OPTION...]\n");
        return 2;
    }
    int steps = atoi(argv[4]);
    double h = atof(argv[5]);
    fmi3ValueReference starts[MAX_ITEMS], inputs[MAX_ITEMS], outputs[MAX_ITEMS];
    double start_values[MAX_ITEMS];
    int n_starts = 0, n_inputs = 0, n_outputs = 0, expect_init = fmi3OK;
    for (int i = 6; i < argc; i++) {
        if (!strcmp(argv[i], "real") && i + 2 < argc && n_starts < MAX_ITEMS) {
            starts[n_starts] = (fmi3ValueReference)strtoul(argv[i + 1], NULL, 10);
            start_values[n_starts++] = atof(argv[i + 2]);
            i += 2;
        } else if (!strcmp(argv[i], "input") && i + 1 < argc && n_inputs < MAX_ITEMS) {
            inputs[n_inputs++] = (fmi3ValueReference)strtoul(argv[++i], NULL, 10);
        } else if (!strcmp(argv[i], "output") && i + 1 < argc && n_outputs < MAX_ITEMS) {
            outputs[n_outputs++] = (fmi3ValueReference)strtoul(argv[++i], NULL, 10);
        } else if (!strcmp(argv[i], "expect-init") && i + 1 < argc) {
            expect_init = atoi(argv[++i]);
        } else {
            fprintf(stderr, "cannot parse argument %d: %s\n", i, argv[i]);
            return 2;
        }
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
#define LOAD(f)                                              \
    f##TYPE *f;                                              \
    *(void **)(&f) = dlsym(library, #f);                     \
    if (!f) {                                                \
        fprintf(stderr, "missing %s\n", #f);                 \
        return 1;                                            \
    }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3EnterInitializationMode) LOAD(fmi3ExitInitializationMode)
    LOAD(fmi3SetFloat64) LOAD(fmi3GetFloat64) LOAD(fmi3DoStep) LOAD(fmi3Terminate) LOAD(fmi3FreeInstance)
#undef LOAD
    fmi3Instance c = fmi3InstantiateCoSimulation("native3", argv[2], argv[3], fmi3False, fmi3True, fmi3False,
                                                 fmi3False, NULL, 0, NULL, logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3InstantiateCoSimulation failed\n");
        return 1;
    }
    int failed = fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK;
    for (int i = 0; !failed && i < n_starts; i++) {
        failed = fmi3SetFloat64(c, &starts[i], 1, &start_values[i], 1) != fmi3OK;
    }
    fmi3Status status = failed ? fmi3Error : fmi3ExitInitializationMode(c);
    printf("init status %d\n", (int)status);
    failed = failed || (int)status != expect_init;
    int stepping = !failed && status == fmi3OK;
    for (int k = 0; stepping && k < steps; k++) {
        double t = k * h;
        for (int i = 0; i < n_inputs; i++) {
            double u = 0.1 + 0.5 * sin(3.0 * t);
            failed = failed || fmi3SetFloat64(c, &inputs[i], 1, &u, 1) != fmi3OK;
        }
        fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
        double last = 0.0;
        failed = failed || fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last) != fmi3OK;
        double values[MAX_ITEMS];
        failed = failed || (n_outputs && fmi3GetFloat64(c, outputs, (size_t)n_outputs, values, (size_t)n_outputs) != fmi3OK);
        if (failed) break;
        printf("out %d", k);
        for (int i = 0; i < n_outputs; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    if (stepping) fmi3Terminate(c);
    fmi3FreeInstance(c);
    printf("freed\n");
    dlclose(library);
    printf(failed ? "failed\n" : "done\n");
    fflush(stdout);
    return failed ? 1 : 0;
}
