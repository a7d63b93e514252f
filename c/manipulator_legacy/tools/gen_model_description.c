/*
 * gen_model_description.c - writes ManipulatorC's modelDescription.xml to stdout.
 *
 * A build-time host tool (fascdf/build_c.py compiles and runs it; it is not part of the
 * FMU binary). It prints the variable table of model_variables.c, so the XML and the
 * compiled FMU cannot disagree about value references, types or start values.
 *
 * usage: gen_model_description SOURCE_FILE...   (listed under <SourceFiles>)
 *
 * The layout follows the Python FMU's modelDescription.xml (tab indentation, element
 * order, start values printed with "%.16g" as pythonfmu does); no generation date is
 * written (reproducible builds).
 */
#include <stdio.h>
#include <string.h>

#include "manipulator_guid.h"
#include "model_variables.h"

/* Print text with the XML attribute escapes (&, <, >, "). */
static void put_escaped(const char *text)
{
    for (; *text != '\0'; ++text) {
        switch (*text) {
        case '&': fputs("&amp;", stdout); break;
        case '<': fputs("&lt;", stdout); break;
        case '>': fputs("&gt;", stdout); break;
        case '"': fputs("&quot;", stdout); break;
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

static const char *causality_name(mc_causality causality)
{
    switch (causality) {
    case MC_PARAMETER: return "parameter";
    case MC_CALCULATED_PARAMETER: return "calculatedParameter";
    case MC_INPUT: return "input";
    case MC_OUTPUT: return "output";
    }
    return "local";
}

static const char *variability_name(mc_variability variability)
{
    switch (variability) {
    case MC_FIXED: return "fixed";
    case MC_TUNABLE: return "tunable";
    case MC_DISCRETE: return "discrete";
    case MC_CONTINUOUS: return "continuous";
    }
    return "continuous";
}

static const char *type_element(mc_type type)
{
    switch (type) {
    case MC_REAL: return "Real";
    case MC_INTEGER: return "Integer";
    case MC_BOOLEAN: return "Boolean";
    case MC_STRING: return "String";
    }
    return "Real";
}

/* Declared ranges and the values a String parameter accepts, as the Python glue writes them
 * (fascdf_common/block_glue.py: VariableSpec minimum/maximum/choices). */
static const struct { int vr; const char *min; const char *max; } RANGES[] = { { VR_q, "1", "4" } };
static const struct { int vr; const char *choices; } CHOICES[] = { { VR_d2_shape, "triangle square sine none" } };

static void base_unit_exponent(const char *name, int exponent)
{
    if (exponent != 0) {
        printf(" %s=\"%d\"", name, exponent);
    }
}

int main(int argc, char **argv)
{
    int k, vr;

    printf("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    printf("<fmiModelDescription fmiVersion=\"2.0\"");
    attribute("modelName", MC_MODEL_IDENTIFIER);
    attribute("guid", MC_GUID);
    attribute("generationTool", "fascdf build_c");
    attribute("variableNamingConvention", "structured");
    attribute("description", MC_MODEL_DESCRIPTION);
    attribute("author", MC_AUTHOR);
    printf(">\n");

    printf("\t<CoSimulation");
    attribute("needsExecutionTool", "false");
    attribute("canHandleVariableCommunicationStepSize", "true");
    attribute("canInterpolateInputs", "false");
    attribute("canBeInstantiatedOnlyOncePerProcess", "false");
    attribute("canGetAndSetFMUstate", "false");
    attribute("canSerializeFMUstate", "false");
    attribute("modelIdentifier", MC_MODEL_IDENTIFIER);
    attribute("providesDirectionalDerivative", "false");
    if (argc > 1) {
        printf(">\n\t\t<SourceFiles>\n");
        for (k = 1; k < argc; ++k) {
            printf("\t\t\t<File");
            attribute("name", argv[k]);
            printf("/>\n");
        }
        printf("\t\t</SourceFiles>\n\t</CoSimulation>\n");
    } else {
        printf("/>\n");
    }

    printf("\t<UnitDefinitions>\n");
    for (k = 0; k < MC_N_UNITS; ++k) {
        printf("\t\t<Unit");
        attribute("name", MC_UNITS[k].name);
        printf(">\n\t\t\t<BaseUnit");
        base_unit_exponent("kg", MC_UNITS[k].kg);
        base_unit_exponent("m", MC_UNITS[k].m);
        base_unit_exponent("s", MC_UNITS[k].s);
        base_unit_exponent("rad", MC_UNITS[k].rad);
        printf("/>\n\t\t</Unit>\n");
    }
    printf("\t</UnitDefinitions>\n");

    printf("\t<LogCategories>\n");
    for (k = 0; k < MC_N_LOG_CATEGORIES; ++k) {
        printf("\t\t<Category");
        attribute("name", MC_LOG_CATEGORIES[k]);
        attribute("description", MC_LOG_CATEGORY_DESCRIPTIONS[k]);
        printf("/>\n");
    }
    printf("\t</LogCategories>\n");

    printf("\t<DefaultExperiment");
    attribute("startTime", MC_DEFAULT_START_TIME);
    attribute("stopTime", MC_DEFAULT_STOP_TIME);
    attribute("stepSize", MC_DEFAULT_STEP_SIZE);
    printf("/>\n");

    printf("\t<ModelVariables>\n");
    for (vr = 0; vr < MC_N_VARIABLES; ++vr) {
        const mc_variable *v = &MC_VARIABLES[vr];
        printf("\t\t<ScalarVariable");
        attribute("name", v->name);
        printf(" valueReference=\"%d\"", vr);
        attribute("description", v->description);
        attribute("causality", causality_name(v->causality));
        attribute("variability", variability_name(v->variability));
        if (v->causality == MC_OUTPUT || v->causality == MC_CALCULATED_PARAMETER) {
            attribute("initial", "calculated");
        }
        printf(">\n\t\t\t<%s", type_element(v->type));
        if (v->has_start) {
            switch (v->type) {
            case MC_REAL: printf(" start=\"%.16g\"", v->real_start); break;
            case MC_INTEGER: printf(" start=\"%d\"", v->integer_start); break;
            case MC_BOOLEAN: printf(" start=\"%s\"", v->integer_start ? "true" : "false"); break;
            case MC_STRING: attribute("start", v->string_start); break;
            }
        }
        if (v->unit != NULL) {
            attribute("unit", v->unit);
        }
        for (k = 0; k < (int)(sizeof RANGES / sizeof RANGES[0]); ++k) {
            if (RANGES[k].vr == vr) {
                attribute("min", RANGES[k].min);
                attribute("max", RANGES[k].max);
            }
        }
        printf("/>\n");
        for (k = 0; k < (int)(sizeof CHOICES / sizeof CHOICES[0]); ++k) {
            if (CHOICES[k].vr == vr) {
                printf("\t\t\t<Annotations>\n\t\t\t\t<Tool name=\"fascdf\">\n\t\t\t\t\t<Choices>");
                put_escaped(CHOICES[k].choices);
                printf("</Choices>\n\t\t\t\t</Tool>\n\t\t\t</Annotations>\n");
            }
        }
        printf("\t\t</ScalarVariable>\n");
    }
    printf("\t</ModelVariables>\n");

    /* ModelStructure: see MC_INITIAL_DEPENDENCIES in model_variables.h. */
    printf("\t<ModelStructure>\n\t\t<Outputs>\n");
    for (vr = 0; vr < MC_N_VARIABLES; ++vr) {
        if (MC_VARIABLES[vr].causality == MC_OUTPUT) {
            printf("\t\t\t<Unknown index=\"%d\" dependencies=\"\"/>\n", vr + 1);
        }
    }
    printf("\t\t</Outputs>\n\t\t<InitialUnknowns>\n");
    for (k = 0; k < MC_N_OUTPUTS; ++k) {
        const mc_dependencies *d = &MC_INITIAL_DEPENDENCIES[k];
        int j;
        printf("\t\t\t<Unknown index=\"%d\" dependencies=\"", d->unknown + 1);
        for (j = 0; j < d->count; ++j) {
            if (j > 0 && d->known[j] <= d->known[j - 1]) {
                fprintf(stderr, "MC_INITIAL_DEPENDENCIES of %s: not ascending\n", MC_VARIABLES[d->unknown].name);
                return 1;
            }
            printf("%s%d", j > 0 ? " " : "", d->known[j] + 1);
        }
        printf("\"/>\n");
    }
    printf("\t\t</InitialUnknowns>\n");
    printf("\t</ModelStructure>\n");
    printf("</fmiModelDescription>\n");
    return ferror(stdout) ? 1 : 0;
}
