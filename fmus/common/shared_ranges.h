/* Declared ranges of the quantities several FMUs take: the system parameters of
 * scenarios/system.toml (one value set into every FMU that binds it), so one range for all of
 * them. What a mini to mid-size excavator (about 1.5 to 40 t; the machine file's is 21 t) can
 * have; each FMU's equations hold over all of it (tests/test_parameter_ranges.py). The Mechanics
 * declares its cylinders' Lmin and stroke narrower (kinematics.h): they are its geometry, which
 * stays assemblable only near the design, so for those system parameters its range is the one
 * that binds. */
#ifndef SHARED_RANGES_H
#define SHARED_RANGES_H

#include "fmu_model.h"

/* Pa, absolute: a tank vented at 5000 m (0.54 bar) to one pressurised at 2 bar */
#define TANK_PRESSURE_RANGE FMU_BETWEEN(0.5e5, 3.0e5)
/* Pa, absolute: the main relief (a mini's 200-250 bar) and the port reliefs (up to 420 bar) */
#define RELIEF_PRESSURE_RANGE FMU_BETWEEN(100e5, 450e5)
/* fraction of the spool stroke: zero-lapped to a wide dead band */
#define SPOOL_OVERLAP_RANGE FMU_BETWEEN(0.0, 0.4)

/* A cylinder: a 1.5 t mini's bucket cylinder (50 mm bore, 0.45 m stroke) to a 40 t machine's arm
 * cylinder (190 mm, 2 m); booms have up to three in parallel. m; the rod less than the bore. */
#define COUNT_RANGE FMU_BETWEEN(1.0, 3.0)
#define BORE_RANGE FMU_BETWEEN(0.04, 0.25)
#define ROD_RANGE FMU_BETWEEN(0.02, 0.2)
#define MIN_LENGTH_RANGE FMU_BETWEEN(0.4, 3.5)
#define STROKE_RANGE FMU_BETWEEN(0.2, 2.5)

#endif
