/* A minimal native FMI 2 Co-Simulation importer (tests only): dlopen an FMU's binary,
 * initialise, take 100 steps of 1e-3 s, print one output, terminate and free.
 * It stands for a vendor tool (Modelica, Simulink) loading our FMUs without Python.
 * usage: fmi2_host LIBRARY.so GUID RESOURCE_URI VALUE_REFERENCE */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    (void)category;
    va_start(args, message);
    fprintf(stderr, "[%s status %d] ", name, (int)status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: fmi2_host LIBRARY.so GUID RESOURCE_URI VALUE_REFERENCE\n");
        return 2;
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(library, #f); if (!f) { fprintf(stderr, "missing %s\n", #f); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, argv[2], argv[3], &callbacks, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 1;
    }
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) {
        fprintf(stderr, "initialisation failed\n");
        return 1;
    }
    for (int k = 0; k < 100; k++) {
        if (fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True) != fmi2OK) {
            fprintf(stderr, "fmi2DoStep %d failed\n", k);
            return 1;
        }
    }
    fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[4]);
    fmi2Real value = 0.0;
    fmi2GetReal(c, &vr, 1, &value);
    printf("value(0.1) = %.17g\n", value);
    fflush(stdout);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    printf("freed\n");
    fflush(stdout);
    return 0;
}
