"""Co-simulation of an FMU exported by `mmnarx export fmu`, by FMPy.

usage:
  python cosim.py FMU REFERENCE.csv OUT.txt --measurements MEASUREMENTS.csv [--preview]
  python cosim.py FMU REFERENCE.csv OUT.txt --plant 'PLANT COMMAND'

With --measurements, over recorded measurements (a CSV with a column per FMU measurement
input, by name); with --plant, in closed loop with a plant process speaking mmnarx's line
protocol (header, values at k = 0, then one line of measurements per control sent), with the
reference preview, as `mmnarx control --plant-cmd` runs it. At sample k the inputs are the
measurements at k, r(k) and, with the preview, r_ahead_j = r(min(k + j, N - 1)) and the parameter
preview at its largest; then one fmi2DoStep; the control after it is written to OUT.txt (one per
line, shortest round trip). First `fmpy.validation.validate_fmu` must report no problem (printed,
and exit 1 otherwise).
"""

import argparse
import csv
import shutil
import subprocess
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu


class Controller:
    """The FMU instantiated for one loop of `n` samples on the reference `r`."""

    def __init__(self, fmu, r, preview):
        md = read_model_description(fmu)
        self.inputs = [v for v in md.modelVariables if v.causality == "input"]
        (self.output,) = [v for v in md.modelVariables if v.causality == "output"]
        (depth,) = [v for v in md.modelVariables if v.name == "preview"]
        ahead = [v for v in self.inputs if v.name.startswith("r_ahead_")]
        self.r = r
        self.unzipdir = extract(fmu)
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="controller",
        )
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.setInteger([depth.valueReference], [len(ahead) if preview else 0])
        self.slave.exitInitializationMode()

    def step(self, k, measured):
        """The control at k from `measured` (name -> value)."""
        n = len(self.r)
        values = []
        for v in self.inputs:
            if v.name == "r":
                values.append(self.r[k])
            elif v.name.startswith("r_ahead_"):
                values.append(self.r[min(k + int(v.name[len("r_ahead_"):]), n - 1)])
            else:
                values.append(measured[v.name])
        self.slave.setReal([v.valueReference for v in self.inputs], values)
        self.slave.doStep(currentCommunicationPoint=float(k), communicationStepSize=1.0)
        return self.slave.getReal([self.output.valueReference])[0]

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def replay(ctl, path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    n = min(len(rows), len(ctl.r))
    return [ctl.step(k, {name: float(x) for name, x in rows[k].items()}) for k in range(n)]


def closed_loop(ctl, command):
    plant = subprocess.Popen(
        command, shell=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    names = plant.stdout.readline().strip().split(",")
    controls = []
    n = len(ctl.r)
    for k in range(n):
        values = [float(x) for x in plant.stdout.readline().strip().split(",")]
        u = ctl.step(k, dict(zip(names, values)))
        controls.append(u)
        if k + 1 < n:
            plant.stdin.write(f"{u!r}\n")
            plant.stdin.flush()
    plant.stdin.close()
    plant.wait()
    return controls


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("fmu")
    parser.add_argument("reference")
    parser.add_argument("out")
    parser.add_argument("--measurements")
    parser.add_argument("--preview", action="store_true")
    parser.add_argument("--plant")
    args = parser.parse_args()
    problems = validate_fmu(args.fmu)
    print(f"fmpy.validate_fmu: {len(problems)} problems")
    for p in problems:
        print(p)
    if problems:
        return 1
    with open(args.reference, newline="") as f:
        r = [float(row["r"]) for row in csv.DictReader(f)]
    ctl = Controller(args.fmu, r, args.preview or args.plant is not None)
    if args.plant is not None:
        controls = closed_loop(ctl, args.plant)
    else:
        controls = replay(ctl, args.measurements)
    ctl.close()
    with open(args.out, "w") as f:
        f.writelines(f"{u!r}\n" for u in controls)
    return 0


if __name__ == "__main__":
    sys.exit(main())
