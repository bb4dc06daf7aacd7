"""What the ends of the Mechanics FMU's declared ranges cost its integrator: for each parameter
(the others at their start values), at its min, start and max, the accepted and rejected steps per
millisecond over one second from the default start (no forces: the attachment falls into the soil
and its end stops). fmus/mechanics/README.md, "Ranges", quotes it.

    .venv/bin/python studies/mechanics_range_steps.py [--seconds 1.0] [parameter ...]
"""
from __future__ import annotations

import argparse
import shutil
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from cosim.project import ROOT

FMU = ROOT / "build" / "fmus" / "Mechanics.fmu"
STEP = 1e-3


def steps_per_ms(unzipped: str, md, variable, value: float, seconds: float) -> tuple[float, float] | None:
    """None: the value is refused at initialization (a cross-parameter condition)."""
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="range")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        if variable.type == "Integer":
            fmu.setInteger([variable.valueReference], [int(value)])
        else:
            fmu.setReal([variable.valueReference], [value])
        try:
            fmu.exitInitializationMode()
        except FMICallException:
            return None
        count = int(round(seconds / STEP))
        for k in range(count):
            fmu.doStep(k * STEP, STEP)
        refs = {v.name: v.valueReference for v in md.modelVariables}
        accepted, rejected = fmu.getReal([refs["solver.accepted_steps"], refs["solver.rejected_steps"]])
        return accepted / count, rejected / count
    finally:
        fmu.freeInstance()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("parameters", nargs="*", help="parameter names (default: every parameter)")
    parser.add_argument("--seconds", type=float, default=1.0)
    args = parser.parse_args()
    md = read_model_description(str(FMU))
    unzipped = extract(str(FMU), tempfile.mkdtemp(prefix="mechanics_"))
    try:
        chosen = [v for v in md.modelVariables if v.causality == "parameter" and v.type in ("Real", "Integer")
                  and (not args.parameters or v.name in args.parameters)]
        print(f"{'parameter':36s} accepted+rejected steps per ms at min / start / max")
        for variable in chosen:
            cells = []
            for value in (float(variable.min), float(variable.start), float(variable.max)):
                steps = steps_per_ms(unzipped, md, variable, value, args.seconds)
                cells.append(f"{value:g}: " + ("refused" if steps is None else f"{steps[0]:.2f}+{steps[1]:.2f}"))
            print(f"{variable.name:36s} " + "   ".join(cells))
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)


if __name__ == "__main__":
    main()
