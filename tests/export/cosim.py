"""Co-simulation of an FMU exported by `mmnarx export fmu`, by FMPy, over recorded measurements.

usage: python cosim.py FMU MEASUREMENTS.csv REFERENCE.csv PREVIEW OUT.txt

MEASUREMENTS.csv has one column per FMU measurement input (any order, by name), REFERENCE.csv a
column `r` at least as long. At sample k the inputs are the measurements of row k, r(k) and, with
PREVIEW = 1, r_ahead_j = r(min(k + j, N - 1)) and the parameter preview at its largest; then one
fmi2DoStep; the output written is the control after it. First `fmpy.validation.validate_fmu` must
report no problem (printed, and exit 1 otherwise).
"""

import csv
import shutil
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu


def main(fmu, measurements, reference, preview, out):
    problems = validate_fmu(fmu)
    print(f"fmpy.validate_fmu: {len(problems)} problems")
    for p in problems:
        print(p)
    if problems:
        return 1
    md = read_model_description(fmu)
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    (output,) = [v for v in md.modelVariables if v.causality == "output"]
    (depth,) = [v for v in md.modelVariables if v.name == "preview"]
    ahead = [v for v in inputs if v.name.startswith("r_ahead_")]
    with open(measurements, newline="") as f:
        rows = list(csv.DictReader(f))
    with open(reference, newline="") as f:
        r = [float(row["r"]) for row in csv.DictReader(f)]
    unzipdir = extract(fmu)
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="controller",
    )
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setInteger([depth.valueReference], [len(ahead) if preview else 0])
    slave.exitInitializationMode()
    n = min(len(rows), len(r))
    controls = []
    for k in range(n):
        values = []
        for v in inputs:
            if v.name == "r":
                values.append(r[k])
            elif v.name.startswith("r_ahead_"):
                j = int(v.name[len("r_ahead_"):])
                values.append(r[min(k + j, n - 1)])
            else:
                values.append(float(rows[k][v.name]))
        slave.setReal([v.valueReference for v in inputs], values)
        slave.doStep(currentCommunicationPoint=float(k), communicationStepSize=1.0)
        controls.append(slave.getReal([output.valueReference])[0])
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    with open(out, "w") as f:
        f.writelines(f"{u!r}\n" for u in controls)
    return 0


if __name__ == "__main__":
    fmu, meas, ref, preview, out = sys.argv[1:6]
    sys.exit(main(fmu, meas, ref, preview == "1", out))
