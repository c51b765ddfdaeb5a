"""Shared fixtures: the `mmnarx` binary the Python package is compared with, CSV records as
dicts of numpy arrays, and the built-in engine's records (`mmnarx generate engine`)."""

import csv
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import mmnarx

ROOT = Path(__file__).resolve().parents[2]


def binary():
    """The command line built from the same tree (`MMNARX_BIN`, else target/release/mmnarx)."""
    path = Path(os.environ.get("MMNARX_BIN", ROOT / "target" / "release" / "mmnarx"))
    if not path.exists():
        raise RuntimeError(f"{path} is missing: cargo build --release first (python/ci.sh does)")
    return path


def cli(*args):
    """Runs `mmnarx ARGS --json`; its last stdout line as a dict."""
    out = subprocess.run(
        [str(binary()), *map(str, args), "--json"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def read_csv(path):
    """A CSV file with a header row as a dict of float64 columns."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    values = np.array(rows[1:], dtype=np.float64)
    return {name: np.ascontiguousarray(values[:, i]) for i, name in enumerate(rows[0])}


@pytest.fixture(scope="session")
def engine(tmp_path_factory):
    """`mmnarx generate engine`: the directory with train.csv and test.csv."""
    out = tmp_path_factory.mktemp("engine")
    cli("generate", "engine", "--out", out, "--force")
    return out


@pytest.fixture(scope="session")
def tanks():
    """The Cascaded Tanks benchmark shipped in tests/data."""
    return ROOT / "tests" / "data" / "cascaded_tanks"


ENGINE_FLAGS = [
    "--inputs", "map,speed,lambda", "--n", "1..2", "--p", "0..2", "--nk", "3..4",
    "--no-order-rule", "--invertible", "--intercept", "--kappa", "1,1,0",
    "--schedule", "torque", "--zones", "25,50,100", "--buffer", "12", "--joint-nk",
]
ENGINE_OPTIONS = dict(
    inputs=["map", "speed", "lambda"], n=(1, 2), p=(0, 2), nk=(3, 4), no_order_rule=True,
    invertible=True, intercept=True, kappa=(1, 1, 0), schedule="torque",
    zones=[25, 50, 100], buffer=12.0, joint_nk=True,
)


@pytest.fixture(scope="session")
def engine_model(engine, tmp_path_factory):
    """The scheduled, invertible engine model of the command line (path) and of the package."""
    path = tmp_path_factory.mktemp("engine-model") / "multi.json"
    cli("fit", "--data", engine / "train.csv", "--y", "lambda", "--u", "u", *ENGINE_FLAGS, "--out", path)
    model = mmnarx.fit(read_csv(engine / "train.csv"), y="lambda", u="u", **ENGINE_OPTIONS)
    return path, model
