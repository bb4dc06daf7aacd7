/* What the FMI 3.0 layer (fmu_fmi3.c, compiled into the same binary as fmu_fmi2.c) reads of an
 * FMI 2.0 instance that no fmi2 function returns. Not exported from any binary. */
#ifndef FMU_INSTANCE_INFO_H
#define FMU_INSTANCE_INFO_H

#include <stddef.h>

#include "fmi2Functions.h"

/* The instance's current time (fmi2Error for no instance). */
fmi2Status fmu_instance_time(fmi2Component c, double *time);

/* Its number of continuous states. */
fmi2Status fmu_instance_state_count(fmi2Component c, size_t *count);

#endif
