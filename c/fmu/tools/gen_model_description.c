/*
 * gen_model_description.c - writes a block's modelDescription.xml (FMI 2.0 or 3.0) to stdout.
 *
 * A build-time host tool (fascdf/tools/build/compiled.py compiles it with the block's
 * variables.c and runs it; it is not part of the FMU binary). It prints the same table the
 * library is built from (FMU_MODEL), so the XML and the binary cannot disagree about
 * value references, types, start values or dependencies.
 *
 * usage: gen_model_description 2 SOURCE_FILE...   (FMI 2: listed under <SourceFiles>)
 *        gen_model_description 3                  (FMI 3: sources/buildDescription.xml lists them)
 *
 * The text follows the pythonfmu / pythonfmu3 blocks' modelDescription.xml as fascdf's glue
 * writes it (tab indentation, element and attribute order, FMI 2 start values as "%.16g",
 * FMI 3 start values as Python's repr), so the interface sections are textually identical;
 * no generation date is written (reproducible builds).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"
#include "fmu_text.h"
#include "fmu_token.h"

/* SI base-unit exponents of every unit the blocks use, as the BaseUnit attributes that
   fascdf_common/fmi_slave.py's _BASE_UNITS writes (in its key order). */
typedef struct {
    const char *name;
    const char *base_unit;
} unit_definition;

static const unit_definition UNITS[] = { /* sorted by name, as Python's sorted() sorts */
    { "1/s", "s=\"-1\"" },
    { "Hz", "s=\"-1\"" },
    { "N.m", "kg=\"1\" m=\"2\" s=\"-2\"" },
    { "N.m.s/rad", "kg=\"1\" m=\"2\" s=\"-1\" rad=\"-1\"" },
    { "kg", "kg=\"1\"" },
    { "kg.m2", "kg=\"1\" m=\"2\"" },
    { "m", "m=\"1\"" },
    { "m/s2", "m=\"1\" s=\"-2\"" },
    { "rad", "rad=\"1\"" },
    { "rad/s", "rad=\"1\" s=\"-1\"" },
    { "rad/s2", "rad=\"1\" s=\"-2\"" },
    { "s", "s=\"1\"" },
};
#define N_UNITS ((int)(sizeof UNITS / sizeof UNITS[0]))

static int fmi_version;
/* The block offers Model Exchange beside Co-Simulation (its table has state derivatives). */
static int model_exchange;

/* The 0-based scalar index of the first element of variable v. */
static int first_scalar(int v)
{
    int k, start = 0;
    for (k = 0; k < v; ++k) {
        start += fmu_element_count(&FMU_MODEL.variables[k]);
    }
    return start;
}

/* What an output or local depends on in the model structure: with Model Exchange, its
   inputs and continuous states (a superset of its step dependencies). */
static const int *dependencies_of(const fmu_variable *x)
{
    return model_exchange && x->me_dependencies != NULL ? x->me_dependencies : x->output_dependencies;
}

static int is_input(int v)
{
    return FMU_MODEL.variables[v].causality == FMU_INPUT;
}

/* Does the output depend on an input in Model Exchange that it does not depend on in
   Co-Simulation? One ModelStructure holds both interfaces; such an output gets fascdf's
   annotation <CoSimulationDependencies>, the inputs it depends on in Co-Simulation, so that
   fascdf's Co-Simulation master schedules the block as its twin (docs/paper-notes.md C7). */
static int co_simulation_dependencies_differ(const fmu_variable *x)
{
    const int *me = x->me_dependencies, *cs = x->output_dependencies;
    int i, j, found;
    if (!model_exchange || x->causality != FMU_OUTPUT || me == NULL || cs == NULL) {
        return 0;
    }
    for (i = 0; me[i] != FMU_END; ++i) {
        if (!is_input(me[i])) {
            continue;
        }
        for (found = 0, j = 0; cs[j] != FMU_END; ++j) {
            found |= cs[j] == me[i];
        }
        if (!found) {
            return 1;
        }
    }
    return 0;
}

/* The names (FMI 2: of every element) of the inputs an output depends on in Co-Simulation. */
static void put_co_simulation_dependencies(const fmu_variable *x)
{
    const int *cs = x->output_dependencies;
    int j, k, first = 1;
    printf("<CoSimulationDependencies>");
    for (j = 0; cs[j] != FMU_END; ++j) {
        const fmu_variable *input = &FMU_MODEL.variables[cs[j]];
        int count = fmi_version == 2 ? fmu_element_count(input) : 1;
        if (!is_input(cs[j])) {
            continue;
        }
        for (k = 0; k < count; ++k, first = 0) {
            if (fmi_version == 2 && input->rows > 0) {
                printf("%s%s[%d]", first ? "" : " ", input->name, k + 1);
            } else {
                printf("%s%s", first ? "" : " ", input->name);
            }
        }
    }
    printf("</CoSimulationDependencies>\n");
}

/* fascdf's annotations of a variable (FMI 2: Tool, FMI 3: Annotation), if it has any. */
static void annotations(const fmu_variable *x)
{
    int differ = co_simulation_dependencies_differ(x);
    if (x->choices == NULL && !differ) {
        return;
    }
    printf(fmi_version == 2 ? "\t\t\t<Annotations>\n\t\t\t\t<Tool name=\"fascdf\">\n"
                            : "\t\t\t<Annotations>\n\t\t\t\t<Annotation type=\"fascdf\">\n");
    if (x->choices != NULL) {
        printf("\t\t\t\t\t<Choices>%s</Choices>\n", x->choices);
    }
    if (differ) {
        printf("\t\t\t\t\t");
        put_co_simulation_dependencies(x);
    }
    printf(fmi_version == 2 ? "\t\t\t\t</Tool>\n\t\t\t</Annotations>\n" : "\t\t\t\t</Annotation>\n\t\t\t</Annotations>\n");
}

static void put_escaped(const char *text)
{
    for (; *text != '\0'; ++text) {
        switch (*text) {
        case '&': fputs("&amp;", stdout); break;
        case '<': fputs("&lt;", stdout); break;
        case '>': fputs("&gt;", stdout); break;
        case '"': fputs("&quot;", stdout); break;
        case '\n': fputs("&#10;", stdout); break;
        default: putchar(*text); break;
        }
    }
}

static void attribute(const char *name, const char *value)
{
    printf(" %s=\"", name);
    put_escaped(value);
    putchar('"');
}

/* min/max as the Python glue writes them (format(value, ".17g")). */
static void range(const fmu_variable *x)
{
    if (x->has_min) {
        printf(" min=\"%.17g\"", x->min);
    }
    if (x->has_max) {
        printf(" max=\"%.17g\"", x->max);
    }
}

static const char *causality_name(fmu_causality causality)
{
    switch (causality) {
    case FMU_PARAMETER: return "parameter";
    case FMU_CALCULATED_PARAMETER: return "calculatedParameter";
    case FMU_INPUT: return "input";
    case FMU_OUTPUT: return "output";
    case FMU_LOCAL: return "local";
    }
    return "local";
}

static int is_unknown(const fmu_variable *v)
{
    return v->causality == FMU_OUTPUT || v->causality == FMU_CALCULATED_PARAMETER || v->causality == FMU_LOCAL;
}

/* Table sanity the XML relies on; returns 0 or exits with a message. */
static void check_table(void)
{
    int v, k;
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        const fmu_variable *x = &FMU_MODEL.variables[v];
        const int *lists[2];
        lists[0] = x->output_dependencies;
        lists[1] = x->initial_dependencies;
        if (x->name == NULL) {
            fprintf(stderr, "variable %d of %s has no table entry\n", v, FMU_MODEL.identifier);
            exit(1);
        }
        if ((x->causality == FMU_OUTPUT && (lists[0] == NULL || lists[1] == NULL))
            || (x->causality == FMU_CALCULATED_PARAMETER && lists[1] == NULL)
            || (x->causality == FMU_LOCAL && (x->me_dependencies == NULL || lists[1] == NULL))
            || (x->is_derivative && (x->state < 0 || x->state >= FMU_MODEL.n_variables
                                     || fmu_element_count(&FMU_MODEL.variables[x->state]) != fmu_element_count(x)))) {
            fprintf(stderr, "%s: dependency list missing\n", x->name);
            exit(1);
        }
        for (k = 0; k < 2; ++k) {
            int j;
            for (j = 0; lists[k] != NULL && lists[k][j] != FMU_END; ++j) {
                if ((j > 0 && lists[k][j] <= lists[k][j - 1]) || lists[k][j] < 0
                    || lists[k][j] >= FMU_MODEL.n_variables) {
                    fprintf(stderr, "%s: dependencies must be ascending table indices\n", x->name);
                    exit(1);
                }
            }
        }
        if (x->unit != NULL) {
            int known = 0;
            for (k = 0; k < N_UNITS; ++k) {
                known |= strcmp(UNITS[k].name, x->unit) == 0;
            }
            if (!known) {
                fprintf(stderr, "%s: no UnitDefinition for unit %s\n", x->name, x->unit);
                exit(1);
            }
        }
    }
}

static void unit_definitions(void)
{
    int k, v;
    printf("\t<UnitDefinitions>\n");
    for (k = 0; k < N_UNITS; ++k) { /* UNITS is sorted by name, as Python's sorted() sorts */
        int used = fmi_version == 3 && strcmp(UNITS[k].name, "s") == 0; /* the unit of `time` */
        for (v = 0; v < FMU_MODEL.n_variables; ++v) {
            const char *unit = FMU_MODEL.variables[v].unit;
            used |= unit != NULL && strcmp(unit, UNITS[k].name) == 0;
        }
        if (!used) {
            continue;
        }
        printf("\t\t<Unit");
        attribute("name", UNITS[k].name);
        printf(">\n\t\t\t<BaseUnit %s", UNITS[k].base_unit);
        printf("/>\n\t\t</Unit>\n");
    }
    printf("\t</UnitDefinitions>\n");
}

static void log_categories(void)
{
    static const char *const statuses[] = { "Warning", "Discard", "Error", "Fatal" };
    char description[64];
    int k;
    printf("\t<LogCategories>\n");
    for (k = 0; k < CONTRACT_LOG_CATEGORY_COUNT; ++k) { /* the ones fmiXSetDebugLogging accepts */
        if (k < 4) {
            snprintf(description, sizeof description, "Log messages with fmi%d%s status.", fmi_version, statuses[k]);
        } else {
            snprintf(description, sizeof description, "Log all messages.");
        }
        printf("\t\t<Category");
        attribute("name", CONTRACT_LOG_CATEGORIES[k]);
        attribute("description", description);
        printf("/>\n");
    }
    printf("\t</LogCategories>\n");
    printf("\t<DefaultExperiment startTime=\"0.0\" stopTime=\"30.0\" stepSize=\"0.0001\"/>\n");
}

/* The XML declaration, the root element's attributes and the start of <CoSimulation. */
static void document_start(void)
{
    printf("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    printf("<fmiModelDescription fmiVersion=\"%d.0\"", fmi_version);
    attribute("modelName", FMU_MODEL.identifier);
    attribute(fmi_version == 2 ? "guid" : "instantiationToken", FMU_TOKEN);
    attribute("generationTool", "fascdf build (compiled C)");
    attribute("variableNamingConvention", "structured");
    attribute("description", FMU_MODEL.description);
    attribute("author", FMU_MODEL.author);
    if (model_exchange && fmi_version == 2) {
        printf(" numberOfEventIndicators=\"0\"");
    }
    printf(">\n");
}

/* <ModelExchange ...: the flags of both versions (FMI 2 lists the sources, then closes it). */
static void model_exchange_start(void)
{
    printf("\t<ModelExchange");
    attribute("needsExecutionTool", "false");
    attribute(fmi_version == 2 ? "completedIntegratorStepNotNeeded" : "needsCompletedIntegratorStep",
              fmi_version == 2 ? "true" : "false");
    attribute("canBeInstantiatedOnlyOncePerProcess", "false");
    attribute(fmi_version == 2 ? "canGetAndSetFMUstate" : "canGetAndSetFMUState", "false");
    attribute(fmi_version == 2 ? "canSerializeFMUstate" : "canSerializeFMUState", "false");
    attribute("modelIdentifier", FMU_MODEL.identifier);
    attribute(fmi_version == 2 ? "providesDirectionalDerivative" : "providesDirectionalDerivatives", "true");
}

/* ---------------------------------------------------------------------------------- FMI 2 */

static void fmi2_variables(void)
{
    char name[64], description[256];
    int v, k, vr = 0;
    printf("\t<ModelVariables>\n");
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        const fmu_variable *x = &FMU_MODEL.variables[v];
        int count = fmu_element_count(x);
        for (k = 0; k < count; ++k, ++vr) {
            if (x->rows == 0) {
                snprintf(name, sizeof name, "%s", x->name);
                snprintf(description, sizeof description, "%s", x->description);
            } else if (x->cols == 0 && x->is_derivative) { /* der(mu[1]), the structured convention */
                snprintf(name, sizeof name, "%.*s[%d])", (int)strlen(x->name) - 1, x->name, k + 1);
                snprintf(description, sizeof description, x->element_description, k + 1);
            } else if (x->cols == 0) {
                snprintf(name, sizeof name, "%s[%d]", x->name, k + 1);
                snprintf(description, sizeof description, x->element_description, k + 1);
            } else {
                snprintf(name, sizeof name, "%s[%d,%d]", x->name, k / x->cols + 1, k % x->cols + 1);
                snprintf(description, sizeof description, x->element_description, k / x->cols + 1,
                         k % x->cols + 1);
            }
            printf("\t\t<ScalarVariable");
            attribute("name", name);
            printf(" valueReference=\"%d\"", vr);
            attribute("description", description);
            attribute("causality", causality_name(x->causality));
            attribute("variability", x->variability == FMU_FIXED ? "fixed" : "continuous");
            if (is_unknown(x)) {
                attribute("initial", "calculated");
            }
            switch (x->type) {
            case FMU_REAL:
                printf(">\n\t\t\t<Real");
                if (x->real_start != NULL) {
                    printf(" start=\"%.16g\"", x->real_start[k]);
                }
                if (x->unit != NULL) {
                    attribute("unit", x->unit);
                }
                if (x->is_derivative) {
                    printf(" derivative=\"%d\"", first_scalar(x->state) + k + 1);
                }
                range(x);
                break;
            case FMU_INTEGER:
                printf(">\n\t\t\t<Integer start=\"%d\"", x->integer_start);
                range(x);
                break;
            case FMU_STRING:
                printf(">\n\t\t\t<String");
                attribute("start", x->string_start);
                break;
            case FMU_BOOLEAN: break;
            }
            printf("/>\n");
            annotations(x);
            printf("\t\t</ScalarVariable>\n");
        }
    }
    printf("\t</ModelVariables>\n");
}

/* The 1-based scalar indices of every element of the listed variables; element `own` only of
   the variable `self` (an output that is its own continuous state depends on itself alone). */
static void fmi2_dependency_list(const int *list, int self, int own)
{
    int j, k, first = 1;
    for (j = 0; list[j] != FMU_END; ++j) {
        int start = first_scalar(list[j]);
        for (k = 0; k < fmu_element_count(&FMU_MODEL.variables[list[j]]); ++k) {
            if (list[j] == self && k != own) {
                continue;
            }
            printf("%s%d", first ? "" : " ", start + k + 1);
            first = 0;
        }
    }
}

/* Outputs, Derivatives (Model Exchange), InitialUnknowns: each scalar and its dependencies. */
static void fmi2_structure(void)
{
    static const char *const lists[3] = { "Outputs", "Derivatives", "InitialUnknowns" };
    int pass, v, k, index;
    printf("\t<ModelStructure>\n");
    for (pass = 0; pass < 3; ++pass) {
        if (pass == 1 && !model_exchange) {
            continue;
        }
        printf("\t\t<%s>\n", lists[pass]);
        for (v = 0, index = 1; v < FMU_MODEL.n_variables; ++v) {
            const fmu_variable *x = &FMU_MODEL.variables[v];
            int count = fmu_element_count(x);
            int listed = pass == 0 ? x->causality == FMU_OUTPUT : pass == 1 ? x->is_derivative : is_unknown(x);
            for (k = 0; k < count; ++k, ++index) {
                if (!listed) {
                    continue;
                }
                printf("\t\t\t<Unknown index=\"%d\" dependencies=\"", index);
                fmi2_dependency_list(pass < 2 ? dependencies_of(x) : x->initial_dependencies, v, k);
                printf("\"/>\n");
            }
        }
        printf("\t\t</%s>\n", lists[pass]);
    }
    printf("\t</ModelStructure>\n");
}

static void fmi2_source_files(int n_sources, char **sources)
{
    int k;
    printf(">\n\t\t<SourceFiles>\n");
    for (k = 0; k < n_sources; ++k) {
        printf("\t\t\t<File");
        attribute("name", sources[k]);
        printf("/>\n");
    }
    printf("\t\t</SourceFiles>\n");
}

static void fmi2_document(int n_sources, char **sources)
{
    document_start();
    if (model_exchange) {
        model_exchange_start();
        fmi2_source_files(n_sources, sources);
        printf("\t</ModelExchange>\n");
    }
    printf("\t<CoSimulation");
    attribute("needsExecutionTool", "false");
    attribute("canHandleVariableCommunicationStepSize", "true");
    attribute("canInterpolateInputs", "false");
    attribute("canBeInstantiatedOnlyOncePerProcess", "false");
    attribute("canGetAndSetFMUstate", "false");
    attribute("canSerializeFMUstate", "false");
    attribute("modelIdentifier", FMU_MODEL.identifier);
    attribute("providesDirectionalDerivative", "false");
    fmi2_source_files(n_sources, sources);
    printf("\t</CoSimulation>\n");
    unit_definitions();
    log_categories();
    fmi2_variables();
    fmi2_structure();
    printf("</fmiModelDescription>\n");
}

/* ---------------------------------------------------------------------------------- FMI 3 */

static const char *fmi3_type_element(fmu_type type)
{
    switch (type) {
    case FMU_REAL: return "Float64";
    case FMU_INTEGER: return "Int32";
    case FMU_STRING: return "String";
    case FMU_BOOLEAN: return "Boolean";
    }
    return "Float64";
}

static void fmi3_variables(void)
{
    char text[32];
    int v, k;
    printf("\t<ModelVariables>\n");
    printf("\t\t<Float64 name=\"time\" valueReference=\"0\" description=\"Simulation time\" "
           "causality=\"independent\" variability=\"continuous\" unit=\"s\"/>\n");
    for (v = 0; v < FMU_MODEL.n_variables; ++v) {
        const fmu_variable *x = &FMU_MODEL.variables[v];
        int count = fmu_element_count(x);
        int children = x->rows > 0 || x->type == FMU_STRING || co_simulation_dependencies_differ(x);
        printf("\t\t<%s", fmi3_type_element(x->type));
        attribute("name", x->name);
        printf(" valueReference=\"%d\"", v + 1);
        attribute("description", x->description);
        attribute("causality", causality_name(x->causality));
        attribute("variability", x->variability == FMU_FIXED ? "fixed" : "continuous");
        if (is_unknown(x)) {
            attribute("initial", "calculated");
        }
        if (x->type == FMU_REAL && x->real_start != NULL) {
            printf(" start=\"");
            for (k = 0; k < count; ++k) {
                fmu_format_double(x->real_start[k], text, sizeof text);
                printf("%s%s", k > 0 ? " " : "", text);
            }
            putchar('"');
        }
        if (x->type == FMU_INTEGER) {
            printf(" start=\"%d\"", x->integer_start);
        }
        if (x->unit != NULL) {
            attribute("unit", x->unit);
        }
        range(x);
        if (x->is_derivative) {
            printf(" derivative=\"%d\"", x->state + 1);
        }
        if (!children) {
            printf("/>\n");
            continue;
        }
        printf(">\n");
        annotations(x); /* the schema puts Annotations before Start and Dimension */
        if (x->type == FMU_STRING) {
            printf("\t\t\t<Start");
            attribute("value", x->string_start);
            printf("/>\n");
        }
        if (x->rows > 0) {
            printf("\t\t\t<Dimension start=\"%d\"/>\n", x->rows);
        }
        if (x->cols > 0) {
            printf("\t\t\t<Dimension start=\"%d\"/>\n", x->cols);
        }
        printf("\t\t</%s>\n", fmi3_type_element(x->type));
    }
    printf("\t</ModelVariables>\n");
}

/* Output, ContinuousStateDerivative (Model Exchange), InitialUnknown, by value reference. */
static void fmi3_structure(void)
{
    static const char *const elements[3] = { "Output", "ContinuousStateDerivative", "InitialUnknown" };
    int pass, v, j;
    printf("\t<ModelStructure>\n");
    for (pass = 0; pass < 3; ++pass) {
        for (v = 0; v < FMU_MODEL.n_variables; ++v) {
            const fmu_variable *x = &FMU_MODEL.variables[v];
            const int *list = pass < 2 ? dependencies_of(x) : x->initial_dependencies;
            if (pass == 0 ? x->causality != FMU_OUTPUT : pass == 1 ? !x->is_derivative : !is_unknown(x)) {
                continue;
            }
            printf("\t\t<%s valueReference=\"%d\" dependencies=\"", elements[pass], v + 1);
            for (j = 0; list[j] != FMU_END; ++j) {
                printf("%s%d", j > 0 ? " " : "", list[j] + 1);
            }
            printf("\"/>\n");
        }
    }
    printf("\t</ModelStructure>\n");
}

static void fmi3_document(void)
{
    document_start();
    if (model_exchange) {
        model_exchange_start();
        printf("/>\n");
    }
    printf("\t<CoSimulation");
    attribute("needsExecutionTool", "false");
    attribute("canBeInstantiatedOnlyOncePerProcess", "false");
    attribute("canGetAndSetFMUState", "false");
    attribute("canSerializeFMUState", "false");
    attribute("modelIdentifier", FMU_MODEL.identifier);
    attribute("canHandleVariableCommunicationStepSize", "true");
    attribute("hasEventMode", "false");
    attribute("providesIntermediateUpdate", "false");
    printf("/>\n");
    unit_definitions();
    log_categories();
    fmi3_variables();
    fmi3_structure();
    printf("</fmiModelDescription>\n");
}

int main(int argc, char **argv)
{
    if (argc < 2 || (strcmp(argv[1], "2") != 0 && strcmp(argv[1], "3") != 0)) {
        fprintf(stderr, "usage: gen_model_description 2|3 [SOURCE_FILE...]\n");
        return 2;
    }
    fmi_version = atoi(argv[1]);
    check_table();
    for (int v = 0; v < FMU_MODEL.n_variables; ++v) {
        model_exchange |= FMU_MODEL.variables[v].is_derivative;
    }
    if (fmi_version == 2) {
        fmi2_document(argc - 2, argv + 2);
    } else {
        fmi3_document();
    }
    return ferror(stdout) ? 1 : 0;
}
