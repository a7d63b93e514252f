/* A native FMI 2 importer's error path (tests only): dlopen(RTLD_NOW | RTLD_LOCAL) an FMU's
 * binary, set start values in initialisation mode, and check that fmi2ExitInitializationMode
 * returns the expected status; a host that gets Error frees the instance and carries on.
 *
 * usage: fmi2_init_probe LIBRARY GUID EXPECTED_STATUS [real VR VALUE | integer VR VALUE | string VR TEXT]...
 * Prints "init status S", then (if S is OK) takes 10 steps of 1e-3 s and terminates, frees,
 * prints "freed", "mapped libpython N" and "done". Exit status 0 iff S == EXPECTED_STATUS. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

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

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: fmi2_init_probe LIBRARY GUID EXPECTED_STATUS [real|integer|string VR VALUE]...\n");
        return 2;
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
#define LOAD(f) f##TYPE *f; *(void **)(&f) = dlsym(library, #f); if (!f) { fprintf(stderr, "missing %s\n", #f); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2SetInteger) LOAD(fmi2SetString) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
#undef LOAD
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("probe", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
    if (!c || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2EnterInitializationMode(c) != fmi2OK) {
        fprintf(stderr, "instantiation or entering initialisation failed\n");
        return 1;
    }
    for (int i = 4; i + 2 < argc; i += 3) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
        fmi2Status status;
        if (!strcmp(argv[i], "real")) {
            fmi2Real value = atof(argv[i + 2]);
            status = fmi2SetReal(c, &vr, 1, &value);
        } else if (!strcmp(argv[i], "integer")) {
            fmi2Integer value = atoi(argv[i + 2]);
            status = fmi2SetInteger(c, &vr, 1, &value);
        } else {
            fmi2String value = argv[i + 2];
            status = fmi2SetString(c, &vr, 1, &value);
        }
        if (status != fmi2OK) {
            fprintf(stderr, "setting %u failed (%d)\n", vr, (int)status);
            return 1;
        }
    }
    fmi2Status status = fmi2ExitInitializationMode(c);
    printf("init status %d\n", (int)status);
    if (status == fmi2OK) {
        for (int k = 0; k < 10; k++) {
            if (fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True) != fmi2OK) {
                fprintf(stderr, "fmi2DoStep %d failed\n", k);
                return 1;
            }
        }
        fmi2Terminate(c);
    }
    fmi2FreeInstance(c);
    printf("freed\n");
    char line[4096];
    int mapped = 0;
    FILE *maps = fopen("/proc/self/maps", "r");
    while (maps && fgets(line, sizeof line, maps)) {
        if (strstr(line, "libpython")) mapped = 1;
    }
    if (maps) fclose(maps);
    printf("mapped libpython %d\n", mapped);
    dlclose(library);
    printf("done\n");
    fflush(stdout);
    return (int)status == atoi(argv[3]) ? 0 : 1;
}
