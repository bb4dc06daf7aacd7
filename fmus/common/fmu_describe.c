/* Build-time host program: writes an FMU's modelDescription.xml, its GUID header and
 * documentation/index.html from the model's variable table (fmu_model.h), so the XML and the
 * binary cannot disagree. Linked against the model's sources; run by add_fmu() in
 * fmus/CMakeLists.txt:
 *
 *     <Name>_describe OUTPUT_DIR [SOURCE_FILE ...]
 *
 * SOURCE_FILE names the C files an importer compiles from sources/ (the XML's SourceFiles).
 *
 * It first checks the table against the FMI 2.0 rules (legal causality/variability/initial,
 * start values inside their ranges, known units, consistent states and dependencies, storage
 * inside the model struct) and fails the build with the entry at fault.
 *
 * For a model with a table (fmu_model.table_file) it also writes resources/<table_file>, the default
 * table from the tabulated outputs' start values, which add_fmu ships, and defines FMU_HAS_TABLE in
 * the GUID header so that only such binaries compile the framework's file reading in.
 *
 * The GUID is the FNV-1a 128-bit hash of the XML text written with guid="": it changes exactly when
 * the description does. Files are rewritten only when their content changes, so an unchanged table
 * rebuilds nothing. Host-only code: it may allocate and do I/O freely.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_categories.h"
#include "fmu_model.h"

static const fmu_model *model = &fmu_model_definition;

/* ------------------------------------------------------------------------------------------------
 * Units: each one a variable may name, with its exponents of the SI base units (and rad). Add one
 * here when a model needs it; a unit missing from this table fails the build.
 */
typedef struct {
    const char *name;
    int kg, m, s, A, K, mol, cd, rad;
} unit_definition;

static const unit_definition units[] = {
    {"1", 0, 0, 0, 0, 0, 0, 0, 0},
    {"m", .m = 1},
    {"m/s", .m = 1, .s = -1},
    {"m/s2", .m = 1, .s = -2},
    {"m/s3", .m = 1, .s = -3},
    {"m2", .m = 2},
    {"m3", .m = 3},
    {"m3/s", .m = 3, .s = -1},
    {"m3/s2", .m = 3, .s = -2},
    {"m3/rad", .m = 3, .rad = -1},
    {"rad", .rad = 1},
    {"rad/s", .rad = 1, .s = -1},
    {"rad/s2", .rad = 1, .s = -2},
    {"rad/s3", .rad = 1, .s = -3},
    {"s", .s = 1},
    {"s2", .s = 2},
    {"1/s", .s = -1},
    {"1/s2", .s = -2},
    {"1/m", .m = -1},
    {"1/rad", .rad = -1},
    {"1/(m.s)", .m = -1, .s = -1},
    {"1/(rad.s)", .rad = -1, .s = -1},
    {"s/m", .s = 1, .m = -1},
    {"s/rad", .s = 1, .rad = -1},
    {"kg", .kg = 1},
    {"kg/s", .kg = 1, .s = -1},
    {"kg.m2", .kg = 1, .m = 2},
    {"kg/m3", .kg = 1, .m = -3},
    {"kg/s", .kg = 1, .s = -1},
    {"N/Pa", .m = 2},
    {"N", .kg = 1, .m = 1, .s = -2},
    {"N/m", .kg = 1, .s = -2},
    {"N.s/m", .kg = 1, .s = -1},
    {"N.m", .kg = 1, .m = 2, .s = -2},
    {"N.m/rad", .kg = 1, .m = 2, .s = -2, .rad = -1},
    {"N.m.s/rad", .kg = 1, .m = 2, .s = -1, .rad = -1},
    {"Pa", .kg = 1, .m = -1, .s = -2},
    {"1/Pa", .kg = -1, .m = 1, .s = 2},
    {"Pa/s", .kg = 1, .m = -1, .s = -3},
    {"m3/(s.Pa)", .kg = -1, .m = 4, .s = 1},
    {"Hz", .s = -1},
    {"W", .kg = 1, .m = 2, .s = -3},
    {"J", .kg = 1, .m = 2, .s = -2},
};
#define UNIT_COUNT (sizeof units / sizeof units[0])

static const unit_definition *find_unit(const char *name)
{
    size_t i;
    for (i = 0; i < UNIT_COUNT; ++i) {
        if (strcmp(units[i].name, name) == 0) {
            return &units[i];
        }
    }
    return NULL;
}

/* ------------------------------------------------------------------------------------------------
 * Failing the build
 */

static void die(const char *format, ...)
{
    va_list args;
    fprintf(stderr, "%s_describe: ", model->identifier);
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
    fputc('\n', stderr);
    exit(1);
}

static void die_at(size_t vr, const char *what)
{
    const char *name = model->variables[vr].name;
    die("variable with value reference %zu (%s): %s", vr, name != NULL ? name : "no name", what);
}

/* ------------------------------------------------------------------------------------------------
 * Growing text
 */

typedef struct {
    char *text;
    size_t length, capacity;
} text_buffer;

static void append(text_buffer *b, const char *format, ...)
{
    for (;;) {
        va_list args;
        int n;
        if (b->capacity - b->length < 2) {
            b->capacity = 2 * b->capacity + 4096;
            b->text = realloc(b->text, b->capacity);
            if (b->text == NULL) {
                die("out of memory");
            }
        }
        va_start(args, format);
        n = vsnprintf(b->text + b->length, b->capacity - b->length, format, args);
        va_end(args);
        if (n < 0) {
            die("formatting failed");
        }
        if ((size_t)n < b->capacity - b->length) {
            b->length += (size_t)n;
            return;
        }
        b->capacity = b->length + (size_t)n + 4096;
        b->text = realloc(b->text, b->capacity);
        if (b->text == NULL) {
            die("out of memory");
        }
    }
}

/* Text as XML/HTML character data or attribute value. */
static void append_escaped(text_buffer *b, const char *text)
{
    for (; *text != '\0'; ++text) {
        switch (*text) {
        case '&':
            append(b, "&amp;");
            break;
        case '<':
            append(b, "&lt;");
            break;
        case '>':
            append(b, "&gt;");
            break;
        case '"':
            append(b, "&quot;");
            break;
        default:
            append(b, "%c", *text);
        }
    }
}

/* The shortest decimal form that reads back as the same double. */
static const char *number(double x, char text[32])
{
    int digits;
    for (digits = 15; digits < 17; ++digits) {
        snprintf(text, 32, "%.*g", digits, x);
        if (strtod(text, NULL) == x) {
            return text;
        }
    }
    snprintf(text, 32, "%.17g", x);
    return text;
}

/* ------------------------------------------------------------------------------------------------
 * Names of the enumerations as the XML spells them
 */

static const char *causality_name(fmu_causality c)
{
    static const char *const names[] = {"parameter", "calculatedParameter", "input", "output", "local"};
    return names[c];
}

static const char *variability_name(fmu_variability v)
{
    static const char *const names[] = {"constant", "fixed", "tunable", "discrete", "continuous"};
    return names[v];
}

static const char *initial_name(fmu_initial i)
{
    static const char *const names[] = {NULL, "exact", "approx", "calculated"};
    return names[i];
}

static const char *type_element(fmu_type t)
{
    static const char *const names[] = {"Real", "Integer", "Boolean"};
    return names[t];
}

static int has_start(const fmu_variable *v)
{
    return v->causality == FMU_INPUT || v->initial == FMU_EXACT || v->initial == FMU_APPROX;
}

/* An output the framework fills from the model's table (fmu_model.table_file); its .start is the
 * value of the default table this program writes, and appears in no XML attribute. */
static int is_tabulated(const fmu_variable *v)
{
    return model->table_file != NULL && v->type == FMU_REAL && v->causality == FMU_OUTPUT;
}

/* ------------------------------------------------------------------------------------------------
 * Checks of the table
 */

/* The legal (causality, variability, initial) combinations of FMI 2.0, section 2.2.7. */
static int legal_combination(const fmu_variable *v)
{
    const fmu_variability var = v->variability;
    const fmu_initial ini = v->initial;
    switch (v->causality) {
    case FMU_PARAMETER:
        return (var == FMU_FIXED || var == FMU_TUNABLE) && ini == FMU_EXACT;
    case FMU_CALCULATED_PARAMETER:
        return (var == FMU_FIXED || var == FMU_TUNABLE) && (ini == FMU_CALCULATED || ini == FMU_APPROX);
    case FMU_INPUT:
        return (var == FMU_DISCRETE || var == FMU_CONTINUOUS) && ini == FMU_INITIAL_NONE;
    case FMU_OUTPUT:
        return (var == FMU_CONSTANT && ini == FMU_EXACT) ||
               ((var == FMU_DISCRETE || var == FMU_CONTINUOUS) && ini != FMU_INITIAL_NONE);
    case FMU_LOCAL:
        return (var == FMU_CONSTANT && ini == FMU_EXACT) ||
               ((var == FMU_FIXED || var == FMU_TUNABLE) && (ini == FMU_CALCULATED || ini == FMU_APPROX)) ||
               ((var == FMU_DISCRETE || var == FMU_CONTINUOUS) && ini != FMU_INITIAL_NONE);
    }
    return 0;
}

static int in_range(const fmu_range *r, double x)
{
    if (r == NULL) {
        return 1;
    }
    return (r->min_open ? x > r->min : x >= r->min) && (r->max_open ? x < r->max : x <= r->max);
}

static size_t storage_size(const fmu_variable *v)
{
    return v->type == FMU_REAL ? sizeof(double) : sizeof(int);
}

static int is_state(size_t vr)
{
    size_t i;
    for (i = 0; i < model->variable_count; ++i) {
        if (model->variables[i].derivative_of != NULL && *model->variables[i].derivative_of == vr) {
            return 1;
        }
    }
    return 0;
}

/* FMI 2.0, section 2.2.8: the knowns an Output or Derivative may depend on while running, and the
 * knowns of an InitialUnknown. */
static int known_while_running(size_t vr)
{
    return model->variables[vr].causality == FMU_INPUT || is_state(vr);
}

static int known_at_initialization(size_t vr)
{
    const fmu_variable *v = &model->variables[vr];
    return v->causality == FMU_INPUT || v->initial == FMU_EXACT;
}

static int is_initial_unknown(size_t vr)
{
    const fmu_variable *v = &model->variables[vr];
    size_t i;
    if ((v->causality == FMU_OUTPUT && (v->initial == FMU_APPROX || v->initial == FMU_CALCULATED)) ||
        v->causality == FMU_CALCULATED_PARAMETER) {
        return 1;
    }
    if (v->initial != FMU_APPROX && v->initial != FMU_CALCULATED) {
        return 0;
    }
    for (i = 0; i < model->variable_count; ++i) {
        const unsigned *state = model->variables[i].derivative_of;
        if (state != NULL && (i == vr || *state == vr)) {
            return 1;
        }
    }
    return 0;
}

static void check_dependencies(size_t vr, const fmu_dependencies *d, int (*known)(size_t), const char *list)
{
    size_t i;
    char what[256];
    if (d == NULL) {
        return;
    }
    for (i = 0; i < d->count; ++i) {
        const unsigned k = d->value_references[i];
        if (k >= model->variable_count || !known(k)) {
            snprintf(what, sizeof what, "%s names value reference %u, which is not a known there", list, k);
            die_at(vr, what);
        }
    }
}

static void check_table(void)
{
    const fmu_model *m = model;
    size_t i, k, states = 0;
    if (m->identifier == NULL || m->identifier[0] == '\0' || m->description == NULL || m->version == NULL) {
        die("the model needs an identifier, a description and a version");
    }
    if (m->variables == NULL || m->variable_count == 0 || m->data_size == 0) {
        die("the model has no variables or no data");
    }
    for (i = 0; i < m->variable_count; ++i) {
        const fmu_variable *v = &m->variables[i];
        if (v->name == NULL || v->name[0] == '\0') {
            die_at(i, "no entry (a gap in the value references?)");
        }
        if (v->description == NULL || v->description[0] == '\0') {
            die_at(i, "no description");
        }
        for (k = 0; k < i; ++k) {
            if (strcmp(m->variables[k].name, v->name) == 0) {
                die_at(i, "its name is used twice");
            }
        }
        if (!legal_combination(v)) {
            die_at(i, "illegal combination of causality, variability and initial (FMI 2.0 section 2.2.7)");
        }
        if (v->variability == FMU_CONTINUOUS && v->type != FMU_REAL) {
            die_at(i, "only Real variables can be continuous");
        }
        if (has_start(v) && (!isfinite(v->start) || !in_range(v->range, v->start))) {
            die_at(i, "its start value is not finite or outside its range");
        }
        if (v->range != NULL && !(v->range->min <= v->range->max)) {
            die_at(i, "its range is empty");
        }
        if (v->unit != NULL && find_unit(v->unit) == NULL) {
            die_at(i, "unknown unit (add it to the unit table of fmu_describe.c)");
        }
        if (!(v->nominal >= 0.0 && isfinite(v->nominal))) {
            die_at(i, "its nominal is not finite and >= 0 (0: none)");
        }
        if (v->offset % storage_size(v) != 0 || v->offset + storage_size(v) > m->data_size) {
            die_at(i, "its offset does not point at a member of its type inside the model struct");
        }
        for (k = 0; k < i; ++k) {
            const fmu_variable *w = &m->variables[k];
            if (v->offset < w->offset + storage_size(w) && w->offset < v->offset + storage_size(v)) {
                die_at(i, "its storage overlaps another variable's");
            }
        }
        if (v->derivative_of != NULL) {
            const unsigned s = *v->derivative_of;
            ++states;
            if (s >= m->variable_count || m->variables[s].type != FMU_REAL ||
                m->variables[s].variability != FMU_CONTINUOUS || v->type != FMU_REAL ||
                v->variability != FMU_CONTINUOUS) {
                die_at(i, "a derivative and its state must both be continuous Real variables");
            }
            for (k = 0; k < i; ++k) {
                if (m->variables[k].derivative_of != NULL && *m->variables[k].derivative_of == s) {
                    die_at(i, "its state has another derivative already");
                }
            }
        }
        if (v->depends_on != NULL && v->causality != FMU_OUTPUT && v->derivative_of == NULL) {
            die_at(i, "depends_on is for outputs and derivatives");
        }
        if (v->initially_depends_on != NULL && !is_initial_unknown(i)) {
            die_at(i, "initially_depends_on is for initial unknowns (calculated outputs, states, derivatives)");
        }
        check_dependencies(i, v->depends_on, known_while_running, "depends_on");
        check_dependencies(i, v->initially_depends_on, known_at_initialization, "initially_depends_on");
    }
    if (m->table_file != NULL) {
        size_t tabulated = 0;
        if (m->table_file[0] == '\0' || strpbrk(m->table_file, "/\\%") != NULL) {
            die("table_file %s must be a plain file name inside resources/", m->table_file);
        }
        for (i = 0; i < m->variable_count; ++i) {
            const fmu_variable *v = &m->variables[i];
            if (is_tabulated(v)) {
                ++tabulated;
                if (v->initial != FMU_CALCULATED || !isfinite(v->start) || !in_range(v->range, v->start)) {
                    die_at(i, "a tabulated output is calculated, with a finite default table value (.start) in range");
                }
            }
        }
        if (tabulated == 0) {
            die("table_file %s is given, but the model has no Real output to tabulate", m->table_file);
        }
    }
    if (states > 0 && (m->evaluate == NULL || m->advance == NULL)) {
        die("a model with continuous states needs evaluate() (derivatives) and advance() (Co-Simulation)");
    }
}

/* The higher-order coupling tables (fmu_model.h, fmu_time_derivative): each entry a continuous Real
 * input or output, once, with a double member; an input's member is no variable's storage (the
 * importer writes it, not the model). */
static void check_time_derivatives(const fmu_time_derivative *table, size_t count, fmu_causality causality)
{
    const fmu_model *m = model;
    const char *kind = causality == FMU_INPUT ? "input_derivatives" : "output_derivatives";
    size_t i, k;
    if (count > 0 && table == NULL) {
        die("%s: %zu entries declared, but no table", kind, count);
    }
    for (i = 0; i < count; ++i) {
        const fmu_time_derivative *d = &table[i];
        const fmu_variable *v;
        if (d->value_reference >= m->variable_count) {
            die("%s[%zu]: value reference %u is no variable", kind, i, d->value_reference);
        }
        v = &m->variables[d->value_reference];
        if (v->causality != causality || v->type != FMU_REAL || v->variability != FMU_CONTINUOUS) {
            die_at(d->value_reference, causality == FMU_INPUT ? "input_derivatives: not a continuous Real input"
                                                              : "output_derivatives: not a continuous Real output");
        }
        if (d->offset % sizeof(double) != 0 || d->offset + sizeof(double) > m->data_size) {
            die_at(d->value_reference, "its derivative's offset does not point at a double inside the model struct");
        }
        for (k = 0; k < i; ++k) {
            if (table[k].value_reference == d->value_reference) {
                die_at(d->value_reference, "its derivative is declared twice");
            }
            if (causality == FMU_INPUT && table[k].offset == d->offset) {
                die_at(d->value_reference, "its derivative shares its member with another input's");
            }
        }
        for (k = 0; k < m->variable_count && causality == FMU_INPUT; ++k) {
            const fmu_variable *w = &m->variables[k];
            if (d->offset < w->offset + storage_size(w) && w->offset < d->offset + sizeof(double)) {
                die_at(d->value_reference, "its derivative's member is a variable's storage");
            }
        }
    }
}

/* ------------------------------------------------------------------------------------------------
 * modelDescription.xml
 */

static int compare_unsigned(const void *a, const void *b)
{
    const unsigned x = *(const unsigned *)a, y = *(const unsigned *)b;
    return (x > y) - (x < y);
}

/* dependencies="..." ascending, each once: as ScalarVariable indices (base 1, value reference + 1:
 * FMI 2.0) or as value references (base 0: FMI 3.0). */
static void append_dependencies(text_buffer *b, const fmu_dependencies *d, unsigned base)
{
    unsigned *sorted;
    size_t i;
    if (d == NULL) {
        return; /* absent: depends on all knowns */
    }
    sorted = malloc((d->count + 1) * sizeof *sorted);
    if (sorted == NULL) {
        die("out of memory");
    }
    memcpy(sorted, d->value_references, d->count * sizeof *sorted);
    qsort(sorted, d->count, sizeof *sorted, compare_unsigned);
    append(b, " dependencies=\"");
    for (i = 0; i < d->count; ++i) {
        if (i == 0 || sorted[i] != sorted[i - 1]) {
            append(b, i == 0 ? "%u" : " %u", sorted[i] + base);
        }
    }
    append(b, "\"");
    free(sorted);
}

static void append_unknown(text_buffer *b, size_t vr, const fmu_dependencies *d)
{
    append(b, "      <Unknown index=\"%zu\"", vr + 1);
    append_dependencies(b, d, 1);
    append(b, "/>\n");
}

static void append_capabilities(text_buffer *b, int argc, char **argv)
{
    int i;
    append(b, " canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"false\""
              " canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\""
              " providesDirectionalDerivative=\"%s\">\n",
           model->partials != NULL ? "true" : "false");
    append(b, "    <SourceFiles>\n");
    for (i = 0; i < argc; ++i) {
        append(b, "      <File name=\"");
        append_escaped(b, argv[i]);
        append(b, "\"/>\n");
    }
    append(b, "    </SourceFiles>\n");
}

static int unit_used(const char *name)
{
    size_t i;
    for (i = 0; i < model->variable_count; ++i) {
        if (model->variables[i].unit != NULL && strcmp(model->variables[i].unit, name) == 0) {
            return 1;
        }
    }
    return 0;
}

static void append_units(text_buffer *b)
{
    size_t i;
    append(b, "  <UnitDefinitions>\n");
    for (i = 0; i < UNIT_COUNT; ++i) {
        const unit_definition *u = &units[i];
        if (!unit_used(u->name)) {
            continue;
        }
        append(b, "    <Unit name=\"");
        append_escaped(b, u->name);
        append(b, "\">\n      <BaseUnit");
#define BASE_EXPONENT(member)                                                                       \
    if (u->member != 0) {                                                                           \
        append(b, " " #member "=\"%d\"", u->member);                                                \
    }
        BASE_EXPONENT(kg)
        BASE_EXPONENT(m)
        BASE_EXPONENT(s)
        BASE_EXPONENT(A)
        BASE_EXPONENT(K)
        BASE_EXPONENT(mol)
        BASE_EXPONENT(cd)
        BASE_EXPONENT(rad)
#undef BASE_EXPONENT
        append(b, "/>\n    </Unit>\n");
    }
    append(b, "  </UnitDefinitions>\n");
}

/* A variable's name, value reference, description, causality, variability and initial: the same
 * attributes in FMI 2.0's ScalarVariable and FMI 3.0's typed element. */
static void append_variable_head(text_buffer *b, size_t vr)
{
    const fmu_variable *v = &model->variables[vr];
    append(b, "name=\"");
    append_escaped(b, v->name);
    append(b, "\" valueReference=\"%zu\" description=\"", vr);
    append_escaped(b, v->description);
    append(b, "\" causality=\"%s\" variability=\"%s\"", causality_name(v->causality),
           variability_name(v->variability));
    if (v->initial != FMU_INITIAL_NONE) {
        append(b, " initial=\"%s\"", initial_name(v->initial));
    }
}

/* Its unit, range, nominal, start and state (derivative=, counted from base as dependencies are). */
static void append_variable_values(text_buffer *b, const fmu_variable *v, unsigned base)
{
    char text[32];
    if (v->unit != NULL) {
        append(b, " unit=\"");
        append_escaped(b, v->unit);
        append(b, "\"");
    }
    if (v->range != NULL && v->type != FMU_BOOLEAN) {
        /* XML bounds are inclusive: an open bound is written as its limit, refused at run time. */
        if (isfinite(v->range->min)) {
            append(b, " min=\"%s\"", number(v->range->min, text));
        }
        if (isfinite(v->range->max)) {
            append(b, " max=\"%s\"", number(v->range->max, text));
        }
    }
    if (v->type == FMU_REAL && v->nominal > 0.0) {
        append(b, " nominal=\"%s\"", number(v->nominal, text));
    }
    if (has_start(v)) {
        if (v->type == FMU_REAL) {
            append(b, " start=\"%s\"", number(v->start, text));
        } else if (v->type == FMU_INTEGER) {
            append(b, " start=\"%d\"", (int)v->start);
        } else {
            append(b, " start=\"%s\"", v->start != 0.0 ? "true" : "false");
        }
    }
    if (v->derivative_of != NULL) {
        append(b, " derivative=\"%u\"", *v->derivative_of + base);
    }
}

static void append_variable(text_buffer *b, size_t vr)
{
    const fmu_variable *v = &model->variables[vr];
    append(b, "    <!-- index %zu -->\n    <ScalarVariable ", vr + 1);
    append_variable_head(b, vr);
    append(b, ">\n      <%s", type_element(v->type));
    append_variable_values(b, v, 1);
    append(b, "/>\n    </ScalarVariable>\n");
}

static void append_model_structure(text_buffer *b)
{
    const fmu_model *m = model;
    size_t i;
    int any;
    append(b, "  <ModelStructure>\n");
    for (any = 0, i = 0; i < m->variable_count; ++i) {
        if (m->variables[i].causality == FMU_OUTPUT) {
            append(b, "%s", any++ ? "" : "    <Outputs>\n");
            append_unknown(b, i, m->variables[i].depends_on);
        }
    }
    append(b, "%s", any ? "    </Outputs>\n" : "");
    for (any = 0, i = 0; i < m->variable_count; ++i) {
        if (m->variables[i].derivative_of != NULL) {
            append(b, "%s", any++ ? "" : "    <Derivatives>\n");
            append_unknown(b, i, m->variables[i].depends_on);
        }
    }
    append(b, "%s", any ? "    </Derivatives>\n" : "");
    for (any = 0, i = 0; i < m->variable_count; ++i) {
        if (is_initial_unknown(i)) {
            append(b, "%s", any++ ? "" : "    <InitialUnknowns>\n");
            append_unknown(b, i, m->variables[i].initially_depends_on);
        }
    }
    append(b, "%s", any ? "    </InitialUnknowns>\n" : "");
    append(b, "  </ModelStructure>\n");
}

/* LogCategories and DefaultExperiment: the same in FMI 2.0 and 3.0. */
static void append_categories_and_experiment(text_buffer *b)
{
    const fmu_experiment *e = &model->default_experiment;
    char t0[32], t1[32], tol[32], step[32];
    append(b, "  <LogCategories>\n");
#define CATEGORY_ELEMENT(enumerator, name, description)                                             \
    append(b, "    <Category name=\"%s\" description=\"", name);                                    \
    append_escaped(b, description);                                                                 \
    append(b, "\"/>\n");
    FMU_LOG_CATEGORIES(CATEGORY_ELEMENT)
#undef CATEGORY_ELEMENT
    append(b, "  </LogCategories>\n");
    append(b, "  <DefaultExperiment startTime=\"%s\" stopTime=\"%s\" tolerance=\"%s\" stepSize=\"%s\"/>\n",
           number(e->start_time, t0), number(e->stop_time, t1), number(e->tolerance, tol),
           number(e->step_size, step));
}

static void append_model_description(text_buffer *b, const char *guid, int argc, char **argv)
{
    const fmu_model *m = model;
    size_t i;
    append(b, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    append(b, "<!-- Generated by fmus/common/fmu_describe.c from the variable table of %s: do not edit. -->\n",
           m->identifier);
    append(b, "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"%s\" guid=\"%s\" description=\"",
           m->identifier, guid);
    append_escaped(b, m->description);
    append(b, "\" version=\"");
    append_escaped(b, m->version);
    append(b, "\" generationTool=\"fmus/common/fmu_describe.c\" variableNamingConvention=\"structured\""
              " numberOfEventIndicators=\"0\">\n");
    append(b, "  <ModelExchange modelIdentifier=\"%s\" completedIntegratorStepNotNeeded=\"true\"", m->identifier);
    append_capabilities(b, argc, argv);
    append(b, "  </ModelExchange>\n");
    append(b, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\""
              " canInterpolateInputs=\"%s\" maxOutputDerivativeOrder=\"%d\" canRunAsynchronuously=\"false\"",
           m->identifier, m->input_derivative_count > 0 ? "true" : "false", m->output_derivative_count > 0 ? 1 : 0);
    append_capabilities(b, argc, argv);
    append(b, "  </CoSimulation>\n");
    append_units(b);
    append_categories_and_experiment(b);
    append(b, "  <ModelVariables>\n");
    for (i = 0; i < m->variable_count; ++i) {
        append_variable(b, i);
    }
    append(b, "  </ModelVariables>\n");
    append_model_structure(b);
    append(b, "</fmiModelDescription>\n");
}

/* ------------------------------------------------------------------------------------------------
 * fmi3/modelDescription.xml: the same model for FMI 3.0 (fmu_fmi3.c), from the same table: the same
 * value references, types (Real as Float64, Integer as Int32), units, ranges, starts and
 * dependencies (as value references, FMI 3.0's way); the FMI 2.0 GUID as the instantiation token;
 * the independent variable time, which FMI 3.0 requires, after the table's variables.
 */

static const char *type_element3(fmu_type t)
{
    static const char *const names[] = {"Float64", "Int32", "Boolean"};
    return names[t];
}

static void append_unknown3(text_buffer *b, const char *element, size_t vr, const fmu_dependencies *d)
{
    append(b, "    <%s valueReference=\"%zu\"", element, vr);
    append_dependencies(b, d, 0);
    append(b, "/>\n");
}

static void append_variable3(text_buffer *b, size_t vr)
{
    const fmu_variable *v = &model->variables[vr];
    append(b, "    <%s ", type_element3(v->type));
    append_variable_head(b, vr);
    append_variable_values(b, v, 0);
    append(b, "/>\n");
}

static void append_model_description3(text_buffer *b, const char *guid)
{
    const fmu_model *m = model;
    const char *directional = m->partials != NULL ? "true" : "false";
    size_t i;
    append(b, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    append(b, "<!-- Generated by fmus/common/fmu_describe.c from the variable table of %s: do not edit. -->\n",
           m->identifier);
    append(b, "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"%s\" instantiationToken=\"%s\" description=\"",
           m->identifier, guid);
    append_escaped(b, m->description);
    append(b, "\" version=\"");
    append_escaped(b, m->version);
    append(b, "\" generationTool=\"fmus/common/fmu_describe.c\" variableNamingConvention=\"structured\">\n");
    append(b, "  <ModelExchange modelIdentifier=\"%s\" needsCompletedIntegratorStep=\"false\""
              " canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"%s\"/>\n",
           m->identifier, directional);
    append(b, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\""
              " canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"%s\""
              " maxOutputDerivativeOrder=\"%d\" hasEventMode=\"false\"/>\n",
           m->identifier, directional, m->output_derivative_count > 0 ? 1 : 0);
    append_units(b);
    append_categories_and_experiment(b);
    append(b, "  <ModelVariables>\n");
    for (i = 0; i < m->variable_count; ++i) {
        append_variable3(b, i);
    }
    append(b, "    <Float64 name=\"time\" valueReference=\"%zu\" description=\"the independent variable\""
              " causality=\"independent\" variability=\"continuous\"/>\n",
           m->variable_count);
    append(b, "  </ModelVariables>\n");
    append(b, "  <ModelStructure>\n");
    for (i = 0; i < m->variable_count; ++i) {
        if (m->variables[i].causality == FMU_OUTPUT) {
            append_unknown3(b, "Output", i, m->variables[i].depends_on);
        }
    }
    for (i = 0; i < m->variable_count; ++i) {
        if (m->variables[i].derivative_of != NULL) {
            append_unknown3(b, "ContinuousStateDerivative", i, m->variables[i].depends_on);
        }
    }
    for (i = 0; i < m->variable_count; ++i) {
        if (is_initial_unknown(i)) {
            append_unknown3(b, "InitialUnknown", i, m->variables[i].initially_depends_on);
        }
    }
    append(b, "  </ModelStructure>\n");
    append(b, "</fmiModelDescription>\n");
}

/* FNV-1a, 128 bits (prime 2^88 + 2^8 + 0x3b), on 32-bit limbs, least significant first. */
static void fnv1a_128(const char *text, size_t length, uint32_t h[4])
{
    size_t n, i;
    h[3] = 0x6c62272eu, h[2] = 0x07bb0142u, h[1] = 0x62b82175u, h[0] = 0x6295c58du;
    for (n = 0; n < length; ++n) {
        uint32_t low[4], shifted[4];
        uint64_t carry = 0;
        h[0] ^= (unsigned char)text[n];
        for (i = 0; i < 4; ++i) { /* h * (2^8 + 0x3b) */
            const uint64_t p = (uint64_t)h[i] * 0x13bu + carry;
            low[i] = (uint32_t)p;
            carry = p >> 32;
        }
        shifted[0] = 0; /* h * 2^88 mod 2^128 */
        shifted[1] = 0;
        shifted[2] = h[0] << 24;
        shifted[3] = (h[1] << 24) | (h[0] >> 8);
        for (carry = 0, i = 0; i < 4; ++i) {
            const uint64_t s = (uint64_t)low[i] + shifted[i] + carry;
            h[i] = (uint32_t)s;
            carry = s >> 32;
        }
    }
}

/* ------------------------------------------------------------------------------------------------
 * documentation/index.html
 */

static void append_documentation(text_buffer *b, const char *guid)
{
    const fmu_model *m = model;
    size_t i;
    char text[32];
    append(b, "<!DOCTYPE html>\n<html>\n<head>\n<meta charset=\"utf-8\">\n<title>%s</title>\n", m->identifier);
    append(b, "<style>body{font-family:sans-serif;max-width:70em}td,th{padding:0 .6em;text-align:left}"
              "tr:nth-child(even){background:#eee}</style>\n</head>\n<body>\n");
    append(b, "<h1>%s %s</h1>\n<p>", m->identifier, m->version);
    append_escaped(b, m->description);
    append(b, "</p>\n<p>FMI 2.0 Co-Simulation and Model Exchange; GUID %s. The equations and their sources are"
              " documented in the C files of <code>sources/</code>; this page lists the variables of"
              " <code>modelDescription.xml</code>, generated from the same table.</p>\n",
           guid);
    append(b, "<table>\n<tr><th>name</th><th>causality</th><th>variability</th><th>unit</th><th>start</th>"
              "<th>range</th><th>description</th></tr>\n");
    for (i = 0; i < m->variable_count; ++i) {
        const fmu_variable *v = &m->variables[i];
        append(b, "<tr><td><code>");
        append_escaped(b, v->name);
        append(b, "</code></td><td>%s</td><td>%s</td><td>", causality_name(v->causality),
               variability_name(v->variability));
        append_escaped(b, v->unit != NULL ? v->unit : "");
        append(b, "</td><td>%s</td><td>", has_start(v) || is_tabulated(v) ? number(v->start, text) : "");
        if (v->range != NULL) {
            append(b, "%c%s, ", v->range->min_open ? '(' : '[', number(v->range->min, text));
            append(b, "%s%c", number(v->range->max, text), v->range->max_open ? ')' : ']');
        }
        append(b, "</td><td>");
        append_escaped(b, v->description);
        append(b, "</td></tr>\n");
    }
    append(b, "</table>\n</body>\n</html>\n");
}

/* ------------------------------------------------------------------------------------------------
 * Output
 */

/* resources/<table_file> of the build: the tabulated outputs held at their .start from the default
 * experiment's start to its stop time (one row when they coincide), %.17g so that they read back
 * exactly. */
static void append_default_table(text_buffer *b)
{
    const fmu_experiment *e = &model->default_experiment;
    const double times[2] = {e->start_time, e->stop_time};
    size_t i, r;
    append(b, "time");
    for (i = 0; i < model->variable_count; ++i) {
        if (is_tabulated(&model->variables[i])) {
            append(b, ",%s", model->variables[i].name);
        }
    }
    append(b, "\n");
    for (r = 0; r < (e->stop_time > e->start_time ? 2u : 1u); ++r) {
        append(b, "%.17g", times[r]);
        for (i = 0; i < model->variable_count; ++i) {
            if (is_tabulated(&model->variables[i])) {
                append(b, ",%.17g", model->variables[i].start);
            }
        }
        append(b, "\n");
    }
}

static void write_if_changed(const char *directory, const char *file_name, const text_buffer *b)
{
    char path[4096];
    FILE *f;
    int same = 0;
    snprintf(path, sizeof path, "%s/%s", directory, file_name);
    f = fopen(path, "rb");
    if (f != NULL) {
        char *old = malloc(b->length + 1);
        size_t n = old != NULL ? fread(old, 1, b->length + 1, f) : 0;
        same = old != NULL && n == b->length && memcmp(old, b->text, b->length) == 0;
        free(old);
        fclose(f);
    }
    if (same) {
        return;
    }
    f = fopen(path, "wb");
    if (f == NULL || fwrite(b->text, 1, b->length, f) != b->length || fclose(f) != 0) {
        die("cannot write %s", path);
    }
}

int main(int argc, char **argv)
{
    text_buffer unhashed = {NULL, 0, 0}, xml = {NULL, 0, 0}, header = {NULL, 0, 0}, html = {NULL, 0, 0};
    text_buffer table = {NULL, 0, 0}, xml3 = {NULL, 0, 0};
    uint32_t h[4];
    char guid[64];
    if (argc < 2) {
        fprintf(stderr, "usage: %s OUTPUT_DIR [SOURCE_FILE ...]\n", argv[0]);
        return 2;
    }
    check_table();
    check_time_derivatives(model->input_derivatives, model->input_derivative_count, FMU_INPUT);
    check_time_derivatives(model->output_derivatives, model->output_derivative_count, FMU_OUTPUT);
    append_model_description(&unhashed, "", argc - 2, argv + 2);
    fnv1a_128(unhashed.text, unhashed.length, h);
    snprintf(guid, sizeof guid, "{%08lx-%04lx-%04lx-%04lx-%04lx%08lx}", (unsigned long)h[3],
             (unsigned long)(h[2] >> 16), (unsigned long)(h[2] & 0xffffu), (unsigned long)(h[1] >> 16),
             (unsigned long)(h[1] & 0xffffu), (unsigned long)h[0]);
    append_model_description(&xml, guid, argc - 2, argv + 2);
    append(&header, "/* Generated by fmus/common/fmu_describe.c for %s: do not edit. */\n", model->identifier);
    append(&header, "#ifndef FMU_GUID_H\n#define FMU_GUID_H\n#define FMU_GUID \"%s\"\n", guid);
    if (model->table_file != NULL) { /* compiles the framework's table reader in (fmu_fmi2.c) */
        append(&header, "#define FMU_HAS_TABLE 1\n");
        append_default_table(&table);
    }
    append(&header, "#endif\n");
    append_documentation(&html, guid);
    append_model_description3(&xml3, guid);
    write_if_changed(argv[1], "modelDescription.xml", &xml);
    write_if_changed(argv[1], "fmi3/modelDescription.xml", &xml3);
    write_if_changed(argv[1], "fmu_guid.h", &header);
    write_if_changed(argv[1], "index.html", &html);
    if (model->table_file != NULL) {
        char name[4096];
        snprintf(name, sizeof name, "resources/%s", model->table_file);
        write_if_changed(argv[1], name, &table);
    }
    free(unhashed.text);
    free(xml.text);
    free(xml3.text);
    free(header.text);
    free(html.text);
    free(table.text);
    return 0;
}
