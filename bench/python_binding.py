"""What the Python binding adds to a fit: `mmnarx.fit` on 100 000 rows (wall time, columns read
from numpy and copied into the library's record included) against the in-process fit time that
`mmnarx fit --json` reports for the same rows (CSV loading excluded), minimum of RUNS each.

    python bench/python_binding.py [path/to/mmnarx]      # with the package installed
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import mmnarx

ROWS, RUNS = 100_000, 7
OPTIONS = dict(inputs=["v"], n=(1, 3), p=(0, 3), nk=(1, 3))
FLAGS = ["--inputs", "v", "--n", "1..3", "--p", "0..3", "--nk", "1..3"]


def record():
    """A polynomial NARX plant under multisine inputs, with measurement noise."""
    rng = np.random.default_rng(1)
    k = np.arange(ROWS)
    u = np.sin(0.013 * k) + 0.5 * np.sin(0.37 * k) + 0.2 * rng.standard_normal(ROWS)
    v = np.cos(0.005 * k)
    y = np.zeros(ROWS)
    for i in range(2, ROWS):
        y[i] = 0.6 * y[i - 1] - 0.1 * y[i - 2] + u[i - 1] + 0.3 * u[i - 1] * v[i - 1] + 0.1 * v[i - 1] ** 2
    return {"u": u, "v": v, "y": y + 0.01 * rng.standard_normal(ROWS)}


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/mmnarx"
    data = record()
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "record.csv"
        np.savetxt(csv, np.column_stack([data["u"], data["v"], data["y"]]), delimiter=",",
                   header="u,v,y", comments="", fmt="%.17g")
        cli = []
        for _ in range(RUNS):
            out = subprocess.run(
                [binary, "fit", "--data", str(csv), "--y", "y", "--u", "u", *FLAGS,
                 "--out", str(Path(tmp) / "m.json"), "--json"],
                capture_output=True, text=True, check=True,
            )
            cli.append(json.loads(out.stdout.splitlines()[-1])["seconds"])
        same = mmnarx.load(Path(tmp) / "m.json").to_json()
    python = []
    for _ in range(RUNS):
        start = time.perf_counter()
        model = mmnarx.fit(data, y="y", u="u", **OPTIONS)
        python.append(time.perf_counter() - start)
    print(f"rows {ROWS}, runs {RUNS}, same model file as the CLI (from the CSV): {model.to_json() == same}")
    print(f"CLI in-process fit: min {min(cli) * 1e3:.1f} ms, median {np.median(cli) * 1e3:.1f} ms")
    print(f"mmnarx.fit:         min {min(python) * 1e3:.1f} ms, median {np.median(python) * 1e3:.1f} ms")
    print(f"binding overhead at the minimum: {100 * (min(python) / min(cli) - 1):+.1f} %")


if __name__ == "__main__":
    main()
