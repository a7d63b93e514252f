/* What the tests' small compiled FMUs (toy_fmu.c, me_shell.c) share: the export attribute, the
 * logger of either FMI version with the instance's name, and the functions whose bodies are the
 * same in every such FMU (version strings, free, debug logging, never-used functions). Define
 * GLUE_FMI (2 or 3) and include the version's fmiXFunctionTypes.h first.
 */
#ifndef FASCDF_TEST_FMU_GLUE_H
#define FASCDF_TEST_FMU_GLUE_H

#include <stdio.h>
#include <stdlib.h>

#define EXPORT __attribute__((visibility("default")))
/* a function of the API an importer may bind but these FMUs never offer */
#define UNUSED(name) EXPORT int name(void) { return 3; }

typedef struct {
    char name[64];
#if GLUE_FMI == 3
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
#else
    fmi2CallbackFunctions callbacks;
#endif
} Glue;

static void glue_name(Glue *g, const char *name, const char *fallback)
{
    snprintf(g->name, sizeof g->name, "%s", name ? name : fallback);
}

__attribute__((unused)) static void glue_log(const Glue *g, int status, const char *category, const char *message)
{
#if GLUE_FMI == 3
    if (g->log)
        g->log(g->environment, (fmi3Status)status, category, message);
#else
    if (g->callbacks.logger)
        g->callbacks.logger(g->callbacks.componentEnvironment, g->name, (fmi2Status)status, category, "%s", message);
#endif
}

/* the importer's logger, kept at instantiation (an instance NULL: allocation failed, nothing kept) */
#if GLUE_FMI == 3
static void *glue_keep_logger(void *instance, Glue *g, fmi3InstanceEnvironment environment,
                              fmi3LogMessageCallback log)
{
    if (instance) {
        g->environment = environment;
        g->log = log;
    }
    return instance;
}
#else
static void *glue_keep_logger(void *instance, Glue *g, const fmi2CallbackFunctions *callbacks)
{
    if (instance && callbacks)
        g->callbacks = *callbacks;
    return instance;
}
#endif

#if GLUE_FMI == 3
EXPORT const char *fmi3GetVersion(void) { return "3.0"; }
EXPORT void fmi3FreeInstance(fmi3Instance instance) { free(instance); }
EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[])
{
    (void)instance; (void)on; (void)n; (void)categories;
    return fmi3OK;
}
#else
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}
#endif

#endif
