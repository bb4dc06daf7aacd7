/* The master's step loop: coupling.h. Gauss-Seidel and Jacobi as in cosim.master's docstrings. */
#include "coupling.h"

#include <math.h>

static int fail(coupling_run *run, long k, int status, coupling_function function, size_t stage, size_t link)
{
    run->failure.step = k;
    run->failure.status = status;
    run->failure.function = (int)function;
    run->failure.stage = (int)stage;
    run->failure.link = (int)link;
    run->failure.index = -1;
    run->failure.part = COUPLING_COUPLED;
    return status;
}

/* 0 when the count values a call gave are finite, else COUPLING_NOT_FINITE with the first that is not. */
static int check_finite(coupling_run *run, long k, const double *values, size_t count, coupling_function function,
                        size_t stage, size_t link)
{
    for (size_t j = 0; j < count; ++j) {
        if (!isfinite(values[j])) {
            fail(run, k, COUPLING_NOT_FINITE, function, stage, link);
            run->failure.index = (int)j;
            run->failure.value = values[j];
            return COUPLING_NOT_FINITE;
        }
    }
    return 0;
}

/* The macro step at whose start the values a stage's link reads at step k hold: k + 1 when the
 * link's source has stepped already (Gauss-Seidel, a stage before this one), else k. */
static long step_of_values(const coupling_run *run, size_t s, const coupling_link *link, long k)
{
    for (size_t before = 0; before < s && !run->jacobi; ++before) {
        if (run->stages[before].component == link->source) {
            return k + 1;
        }
    }
    return k;
}

/* A ramped link whose source has stepped already: its values at t + h (Gauss-Seidel). */
static int ramped_ahead(const coupling_run *run, const coupling_link *link)
{
    return run->interpolate && link->ramped && !link->lagging;
}

/* Every input link of the stage: the source's outputs into row k; for ramped links their rates into
 * slopes row k, and for those read at t + h the values into row k + 1, where the next step starts. */
static int read_inputs(coupling_run *run, size_t s, long k, double *row)
{
    const coupling_stage *stage = &run->stages[s];
    for (size_t i = stage->first_link; i < stage->first_link + stage->link_count; ++i) {
        const coupling_link *link = &run->links[i];
        double *values = row + link->column, *slopes = run->slopes + (values - run->history);
        double *read = ramped_ahead(run, link) ? run->scratch + link->column : values;
        int status = (int)link->get(link->source, link->source_refs, link->count, read);
        if (status > fmi2Warning) {
            return fail(run, k, status, COUPLING_GET_REAL, s, i);
        }
        status = check_finite(run, k, read, link->count, COUPLING_GET_REAL, s, i);
        if (status) {
            run->failure.step = step_of_values(run, s, link, k);
            return status;
        }
        if (!run->interpolate || !link->ramped) {
            continue;
        }
        if (link->lagging) {
            status = (int)link->get_derivatives(link->source, link->source_refs, link->count, run->orders, slopes);
            if (status > fmi2Warning) {
                return fail(run, k, status, COUPLING_GET_DERIVATIVES, s, i);
            }
            status = check_finite(run, k, slopes, link->count, COUPLING_GET_DERIVATIVES, s, i);
            if (status) {
                return status;
            }
        } else {
            for (size_t j = 0; j < link->count; ++j) {
                slopes[j] = (read[j] - values[j]) / run->macro_step;
                values[j + run->width] = read[j];
            }
        }
    }
    return 0;
}

/* Every input link of the stage, from row k; a lagging link half a step ahead when asked, on the
 * line through rows k - 1 and k (the input's mean over the step to come); a ramped link with its
 * rates when asked. */
static int write_inputs(coupling_run *run, size_t s, long k, const double *row)
{
    const coupling_stage *stage = &run->stages[s];
    for (size_t i = stage->first_link; i < stage->first_link + stage->link_count; ++i) {
        const coupling_link *link = &run->links[i];
        const double *values = row + link->column;
        if (run->extrapolate && link->lagging && k >= 1) {
            const double *past = values - run->width;
            double *ahead = run->scratch + link->column;
            for (size_t j = 0; j < link->count; ++j) {
                ahead[j] = run->weights[0] * past[j] + run->weights[1] * values[j];
            }
            values = ahead;
        }
        int status = (int)link->set(link->target, link->target_refs, link->count, values);
        if (status > fmi2Warning) {
            return fail(run, k, status, COUPLING_SET_REAL, s, i);
        }
        if (run->interpolate && link->ramped) {
            const double *slopes = run->slopes + (row - run->history) + link->column;
            status = (int)link->set_derivatives(link->target, link->target_refs, link->count, run->orders, slopes);
            if (status > fmi2Warning) {
                return fail(run, k, status, COUPLING_SET_DERIVATIVES, s, i);
            }
        }
    }
    return 0;
}

/* Row 0 of the ramped links whose sources step first: their values at the start. */
static int read_start(coupling_run *run)
{
    for (size_t s = 0; s < run->stage_count; ++s) {
        const coupling_stage *stage = &run->stages[s];
        for (size_t i = stage->first_link; i < stage->first_link + stage->link_count; ++i) {
            const coupling_link *link = &run->links[i];
            if (ramped_ahead(run, link)) {
                int status = (int)link->get(link->source, link->source_refs, link->count,
                                            run->history + link->column);
                if (status > fmi2Warning) {
                    return fail(run, 0, status, COUPLING_GET_REAL, s, i);
                }
                status = check_finite(run, 0, run->history + link->column, link->count, COUPLING_GET_REAL, s, i);
                if (status) {
                    return status;
                }
            }
        }
    }
    return 0;
}

static int do_step(coupling_run *run, size_t s, long k, double t)
{
    const coupling_stage *stage = &run->stages[s];
    int status = (int)stage->do_step(stage->component, t, run->macro_step, fmi2True);
    return status > fmi2Warning ? fail(run, k, status, COUPLING_DO_STEP, s, 0) : 0;
}

/* The coupled FMUs' macro step k. */
static int coupled_step(coupling_run *run, long k)
{
    double t = run->start_time + (double)k * run->macro_step;
    double *row = run->history + (size_t)k * run->width;
    int status = 0;
    if (run->jacobi) {
        /* every FMU from the others' outputs at t */
        for (size_t s = 0; s < run->stage_count && !status; ++s) {
            status = read_inputs(run, s, k, row);
        }
        for (size_t s = 0; s < run->stage_count && !status; ++s) {
            status = write_inputs(run, s, k, row);
            if (!status) {
                status = do_step(run, s, k, t);
            }
        }
    } else {
        /* each FMU from the outputs of those before it at t + h, of those after it at t */
        for (size_t s = 0; s < run->stage_count && !status; ++s) {
            status = read_inputs(run, s, k, row);
            if (!status) {
                status = write_inputs(run, s, k, row);
            }
            if (!status) {
                status = do_step(run, s, k, t);
            }
        }
    }
    return status;
}

/* Every record's outputs at step k into its row of the table. */
static int take_records(coupling_run *run, long k)
{
    double *row = run->table + (size_t)(k / run->record_every) * run->table_width;
    for (size_t r = 0; r < run->record_count; ++r) {
        const coupling_record *record = &run->records[r];
        int status = (int)record->get(record->component, record->refs, record->count, row + record->column);
        if (status > fmi2Warning) {
            status = fail(run, k, status, COUPLING_GET_REAL, 0, r);
        } else {
            status = check_finite(run, k, row + record->column, record->count, COUPLING_GET_REAL, 0, r);
        }
        if (status) {
            run->failure.part = COUPLING_RECORD;
            return status;
        }
    }
    return 0;
}

/* The sampled FMUs at the sample instant k: each input link read and given in turn, then every
 * sampled FMU's step over the sample period. */
static int sample(coupling_run *run, long k)
{
    double t = run->start_time + (double)k * run->macro_step;
    int status = 0;
    for (size_t s = 0; s < run->sampled_count && !status; ++s) {
        const coupling_stage *stage = &run->sampled[s];
        for (size_t i = stage->first_link; i < stage->first_link + stage->link_count && !status; ++i) {
            const coupling_link *link = &run->sampled_links[i];
            double *values = run->sampled_values + link->column;
            status = (int)link->get(link->source, link->source_refs, link->count, values);
            if (status > fmi2Warning) {
                status = fail(run, k, status, COUPLING_GET_REAL, s, i);
                break;
            }
            status = check_finite(run, k, values, link->count, COUPLING_GET_REAL, s, i);
            if (status) {
                break;
            }
            status = (int)link->set(link->target, link->target_refs, link->count, values);
            status = status > fmi2Warning ? fail(run, k, status, COUPLING_SET_REAL, s, i) : 0;
        }
    }
    for (size_t s = 0; s < run->sampled_count && !status; ++s) {
        const coupling_stage *stage = &run->sampled[s];
        status = (int)stage->do_step(stage->component, t, (double)run->sample_multiple * run->macro_step, fmi2True);
        status = status > fmi2Warning ? fail(run, k, status, COUPLING_DO_STEP, s, 0) : 0;
    }
    if (status) {
        run->failure.part = COUPLING_SAMPLED;
    }
    return status;
}

int coupling_run_steps(coupling_run *run, long first, long last)
{
    for (long k = first; k < last; ++k) {
        int status = k % run->record_every == 0 ? take_records(run, k) : 0;
        if (!status && k % run->sample_multiple == 0) {
            status = sample(run, k);
        }
        if (!status && k == 0 && run->interpolate) {
            status = read_start(run);
        }
        if (!status) {
            status = coupled_step(run, k);
        }
        if (status) {
            return status;
        }
    }
    return 0;
}

int coupling_finish(coupling_run *run, long k)
{
    int status = k % run->record_every == 0 ? take_records(run, k) : 0;
    return status ? status : coupling_read(run, k);
}

int coupling_read(coupling_run *run, long k)
{
    double *row = run->history + (size_t)k * run->width;
    for (size_t s = 0; s < run->stage_count; ++s) {
        const coupling_stage *stage = &run->stages[s];
        for (size_t i = stage->first_link; i < stage->first_link + stage->link_count; ++i) {
            const coupling_link *link = &run->links[i];
            int status = (int)link->get(link->source, link->source_refs, link->count, row + link->column);
            if (status > fmi2Warning) {
                return fail(run, k, status, COUPLING_GET_REAL, s, i);
            }
            status = check_finite(run, k, row + link->column, link->count, COUPLING_GET_REAL, s, i);
            if (status) {
                return status;
            }
        }
    }
    return 0;
}
