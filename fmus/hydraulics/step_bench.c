/* Benchmark host (not part of the FMU): the Hydraulics model's cost per macro step with its own
 * integrator (TR-BDF2, as inside fmi2DoStep) and with SUNDIALS CVODE linked statically, on the
 * same compiled equations and the same recorded inputs. bench/hydraulics.py drives it.
 *
 *     hydraulics_step_bench METHOD RTOL INPUT OUTPUT NAME...
 *
 * METHOD: trbdf2 (or trbdf2-profile, below) | cvode-dq (CVODE BDF, dense, difference-quotient
 * Jacobian) | cvode-jac (the model's analytic Jacobian: the stiff block, the spools' constant 2x2
 * blocks) | cvode-keep (as cvode-jac, but its history carried across the input jumps instead of a
 * restart per step).
 * INPUT (text): "dt K", a line of start values "name=value ...", then K lines of the inputs held
 * over each macro step: 5 commands (swing..bucket), 4 lengths, 4 velocities, swing speed.
 * OUTPUT (binary doubles): K wall times of the steps (s), then (K + 1) rows of the NAMEd outputs.
 * It prints the integrator's counters summed over the run; for TR-BDF2 also the nonzeros of the
 * stiff block's LU factors (diagonal included) at each macro step's end, outside the timing
 * (METHOD trbdf2-profile: without them, so that a profile sees the FMU's own work only).
 *
 * It includes the FMU's source so that it can reach the model struct and its integrator glue;
 * the model is driven through its variable table and callbacks exactly as the framework does. */
#define _POSIX_C_SOURCE 199309L
#include "hydraulics_fmu.c"

#include <stdlib.h>
#include <time.h>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#define INPUTS (SECTION_COUNT + 2 * CYLINDER_COUNT + 1)

static const fmu_variable *find(const char *name)
{
    size_t i;
    for (i = 0; i < fmu_model_definition.variable_count; i++) {
        if (strcmp(fmu_model_definition.variables[i].name, name) == 0) {
            return &fmu_model_definition.variables[i];
        }
    }
    fprintf(stderr, "step_bench: no variable %s\n", name);
    exit(2);
}

static double *real_at(hydraulics *m, const fmu_variable *v)
{
    return (double *)((unsigned char *)m + v->offset);
}

static void set_by_name(hydraulics *m, const char *name, double value)
{
    const fmu_variable *v = find(name);
    if (v->type == FMU_REAL) {
        *real_at(m, v) = value;
    } else {
        *(int *)((unsigned char *)m + v->offset) = (int)value;
    }
}

/* What the framework does at instantiation: zeroed struct, every start value. */
static void start_values(hydraulics *m)
{
    size_t i;
    memset(m, 0, sizeof *m);
    for (i = 0; i < fmu_model_definition.variable_count; i++) {
        const fmu_variable *v = &fmu_model_definition.variables[i];
        if (v->initial == FMU_EXACT || v->causality == FMU_INPUT) {
            set_by_name(m, v->name, v->start);
        }
    }
}

static void hold_inputs(hydraulics *m, const double *u)
{
    int i;
    for (i = 0; i < SECTION_COUNT; i++) {
        m->inputs.command[i] = u[i];
    }
    for (i = 0; i < CYLINDER_COUNT; i++) {
        m->inputs.length[i] = u[SECTION_COUNT + i];
        m->inputs.velocity[i] = u[SECTION_COUNT + CYLINDER_COUNT + i];
    }
    m->inputs.swing_speed = u[INPUTS - 1];
}

/* Nonzeros of the stiff block's LU factors (diagonal included) at the model's state, for the
 * Newton matrix of a step of dt: how sparse factor() finds them. */
static int lu_nonzeros(hydraulics *m, double t, double dt)
{
    integration in;
    newton_matrix matrix;
    int i, count = STIFF_STATE_COUNT;
    in.model = m;
    in.matrix = &matrix;
    in.t_from = t;
    if (factor(&in, t, m->x, (1.0 - 0.5 * sqrt(2.0)) * dt, NULL)) {
        return 0;
    }
    for (i = 0; i < STIFF_STATE_COUNT; i++) {
        count += matrix.lower_count[i] + matrix.upper_count[i];
    }
    return count;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- CVODE on the same equations ---------------------------------------------------------------- */

typedef struct {
    hydraulics *model;
    double t_from;
} cvode_context;

static int cvode_rates(sunrealtype t, N_Vector y, N_Vector ydot, void *user)
{
    const cvode_context *c = user;
    hydraulic_rates(&c->model->parameters, &c->model->inputs, t - c->t_from, N_VGetArrayPointer(y),
                    N_VGetArrayPointer(ydot), NULL, NULL);
    return 0;
}

/* The model's Jacobian: the stiff block (analytic), the spools' linear blocks; the energies and
 * the pressures' dependence on the spools left out, as in the FMU's own Newton matrix. */
static int cvode_jacobian(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *user, N_Vector t1,
                          N_Vector t2, N_Vector t3)
{
    const cvode_context *c = user;
    const hydraulic_parameters *p = &c->model->parameters;
    double rates_out[STATE_COUNT];
    stiff_jacobian jacobian;
    int i, k, s;
    (void)fy, (void)t1, (void)t2, (void)t3;
    hydraulic_rates(p, &c->model->inputs, t - c->t_from, N_VGetArrayPointer(y), rates_out, NULL, &jacobian);
    SUNMatZero(J);
    for (i = 0; i < STIFF_STATE_COUNT; i++) {
        for (k = 0; k < STIFF_STATE_COUNT; k++) {
            SM_ELEMENT_D(J, i, k) = jacobian[i][k];
        }
    }
    for (s = 0; s < SECTION_COUNT; s++) {
        const double w = p->spool_frequency;
        SM_ELEMENT_D(J, X_SPOOL + s, X_SPOOL_RATE + s) = 1.0;
        SM_ELEMENT_D(J, X_SPOOL_RATE + s, X_SPOOL + s) = -w * w;
        SM_ELEMENT_D(J, X_SPOOL_RATE + s, X_SPOOL_RATE + s) = -2.0 * p->spool_damping * w;
    }
    return 0;
}

int main(int argc, char **argv)
{
    static hydraulics model; /* host program: one instance */
    FILE *in, *out;
    double dt, rtol, u[INPUTS], *seconds, *row;
    long k, steps;
    int i, names, use_cvode, analytic, restart, count_nonzeros;
    const fmu_variable **outputs;
    char why[512], token[256];
    SUNContext sun = NULL;
    void *cvode = NULL;
    N_Vector y = NULL, atol = NULL;
    SUNMatrix matrix = NULL;
    SUNLinearSolver solver = NULL;
    cvode_context context;
    long cvode_steps = 0, cvode_rhs = 0, cvode_jacobians = 0, nonzeros = 0;

    if (argc < 6) {
        fprintf(stderr, "usage: %s trbdf2|trbdf2-profile|cvode-dq|cvode-jac|cvode-keep RTOL INPUT OUTPUT NAME...\n",
                argv[0]);
        return 2;
    }
    use_cvode = strncmp(argv[1], "cvode", 5) == 0;
    analytic = strcmp(argv[1], "cvode-jac") == 0 || strcmp(argv[1], "cvode-keep") == 0;
    restart = strcmp(argv[1], "cvode-keep") != 0;
    count_nonzeros = strcmp(argv[1], "trbdf2-profile") != 0;
    rtol = atof(argv[2]);
    in = fopen(argv[3], "r");
    out = fopen(argv[4], "wb");
    if (in == NULL || out == NULL || fscanf(in, "%lf %ld", &dt, &steps) != 2) {
        fprintf(stderr, "step_bench: cannot read %s or write %s\n", argv[3], argv[4]);
        return 2;
    }
    names = argc - 5;
    outputs = malloc((size_t)names * sizeof *outputs);
    seconds = malloc((size_t)steps * sizeof *seconds);
    row = malloc((size_t)names * sizeof *row);
    for (i = 0; i < names; i++) {
        outputs[i] = find(argv[5 + i]);
    }

    start_values(&model);
    {
        static char line[8192];
        char *cursor = line;
        int used;
        double value;
        if (fgets(line, sizeof line, in) == NULL || fgets(line, sizeof line, in) == NULL) { /* rest of line 1, line 2 */
            return 2;
        }
        while (sscanf(cursor, " %255[^= \n]=%lf%n", token, &value, &used) == 2) {
            set_by_name(&model, token, value);
            cursor += used;
        }
    }
    if (fmu_model_definition.validate(&model, why, sizeof why)) {
        fprintf(stderr, "step_bench: %s\n", why);
        return 1;
    }
    fmu_model_definition.initialize(&model, 0.0);

    if (use_cvode) {
        if (SUNContext_Create(NULL, &sun) != 0) {
            return 1;
        }
        y = N_VNew_Serial(STATE_COUNT, sun);
        atol = N_VNew_Serial(STATE_COUNT, sun);
        for (i = 0; i < STATE_COUNT; i++) {
            NV_Ith_S(y, i) = model.x[i];
        }
        for (i = 0; i < (int)fmu_model_definition.variable_count; i++) {
            const fmu_variable *v = &fmu_model_definition.variables[i];
            if (v->derivative_of != NULL) {
                const fmu_variable *state = &fmu_model_definition.variables[*v->derivative_of];
                const int index = (int)((state->offset - offsetof(hydraulics, x)) / sizeof(double));
                NV_Ith_S(atol, index) = rtol * (state->nominal > 0.0 ? state->nominal : 1.0);
            }
        }
        context.model = &model;
        context.t_from = 0.0;
        cvode = CVodeCreate(CV_BDF, sun);
        CVodeInit(cvode, cvode_rates, 0.0, y);
        CVodeSVtolerances(cvode, rtol, atol);
        CVodeSetUserData(cvode, &context);
        CVodeSetMaxNumSteps(cvode, 100000);
        matrix = SUNDenseMatrix(STATE_COUNT, STATE_COUNT, sun);
        solver = SUNLinSol_Dense(y, matrix, sun);
        CVodeSetLinearSolver(cvode, solver, matrix);
        if (analytic) {
            CVodeSetJacFn(cvode, cvode_jacobian);
        }
    }

    fmu_model_definition.evaluate(&model, 0.0);
    for (i = 0; i < names; i++) {
        row[i] = *real_at(&model, outputs[i]);
    }
    fseek(out, (long)(steps * (long)sizeof(double)), SEEK_SET);
    fwrite(row, sizeof(double), (size_t)names, out);
    for (k = 0; k < steps; k++) {
        const double t0 = (double)k * dt, t1 = (double)(k + 1) * dt;
        double begin;
        for (i = 0; i < INPUTS; i++) {
            if (fscanf(in, "%lf", &u[i]) != 1) {
                fprintf(stderr, "step_bench: input row %ld is short\n", k);
                return 2;
            }
        }
        hold_inputs(&model, u);
        begin = now();
        if (use_cvode) {
            sunrealtype reached;
            context.t_from = t0;
            if (restart) {
                CVodeReInit(cvode, t0, y); /* the inputs jump at every communication point */
            }
            CVodeSetStopTime(cvode, t1);
            if (CVode(cvode, t1, y, &reached, CV_NORMAL) < 0) {
                fprintf(stderr, "step_bench: CVODE failed at t = %g s\n", t0);
                return 1;
            }
            seconds[k] = now() - begin;
            if (restart || k == steps - 1) {
                long count; /* CVodeReInit resets the counters: add them up step by step */
                CVodeGetNumSteps(cvode, &count);
                cvode_steps += count;
                CVodeGetNumRhsEvals(cvode, &count);
                cvode_rhs += count;
                CVodeGetNumJacEvals(cvode, &count);
                cvode_jacobians += count;
            }
            for (i = 0; i < STATE_COUNT; i++) {
                model.x[i] = NV_Ith_S(y, i);
            }
        } else {
            if (fmu_model_definition.advance(&model, t0, t1, rtol, why, sizeof why)) {
                fprintf(stderr, "step_bench: %s\n", why);
                return 1;
            }
            seconds[k] = now() - begin;
            nonzeros += count_nonzeros ? lu_nonzeros(&model, t1, dt) : 0;
        }
        fmu_model_definition.evaluate(&model, t1);
        for (i = 0; i < names; i++) {
            row[i] = *real_at(&model, outputs[i]);
        }
        fwrite(row, sizeof(double), (size_t)names, out);
    }
    fseek(out, 0, SEEK_SET);
    fwrite(seconds, sizeof(double), (size_t)steps, out);
    fclose(out);
    fclose(in);
    if (use_cvode) {
        printf("steps %ld rhs %ld jacobians %ld\n", cvode_steps, cvode_rhs, cvode_jacobians);
        CVodeFree(&cvode);
        SUNLinSolFree(solver);
        SUNMatDestroy(matrix);
        N_VDestroy(y);
        N_VDestroy(atol);
        SUNContext_Free(&sun);
    } else {
        printf("steps %ld rejected %ld newton_failures %ld rhs %ld jacobians %ld refreshes %ld lu_nonzeros %ld\n",
               model.work.accepted, model.work.rejected, model.work.newton_failures, model.work.evaluations,
               model.work.factorizations, model.work.matrix_refreshes, nonzeros);
    }
    free(outputs);
    free(seconds);
    free(row);
    return 0;
}
