"""`mmnarx.Controller` against `mmnarx control` on the built-in engine: the plant's
measurements, recorded on their way to the command line's controller, fed to `step`, give the
controls of the command's log."""

import tracemalloc

import numpy as np
import pytest

import mmnarx
from conftest import binary, cli, read_csv

STEPS = 300


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """r = 1, then a lean step to 1.03 and back to 0.98."""
    r = np.ones(STEPS)
    r[100:200] = 1.03
    r[200:] = 0.98
    path = tmp_path_factory.mktemp("reference") / "reference.csv"
    path.write_text("r\n" + "".join(f"{float(v)!r}\n" for v in r))
    return r, path


def closed_loop(tmp_path, model_path, reference_path, flags):
    """`mmnarx control` against the served engine: the plant's lines (header, then one row of
    measurements per step) and the log's controls."""
    recorded = tmp_path / "plant.txt"
    log = tmp_path / "loop.csv"
    plant = f"{binary()} plant engine --seed 3 | tee {recorded}"
    cli(
        "control", "--model", model_path, "--plant-cmd", plant, "--reference", reference_path,
        "--u-min", 0.5, "--u-max", 20, "--out", log, *flags,
    )
    lines = recorded.read_text().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return names, rows, read_csv(log)["u"]


@pytest.mark.parametrize(
    "flags, options",
    [
        ([], {}),
        (["--poles", "0.3,0.2"], dict(poles=[0.3, 0.2])),
        (["--switching", "hierarchical"], dict(switching="hierarchical")),
    ],
)
def test_steps_equal_the_cli_log(tmp_path, engine_model, reference, flags, options):
    model_path, model = engine_model
    r, reference_path = reference
    names, rows, logged = closed_loop(tmp_path, model_path, reference_path, flags)
    assert len(rows) == STEPS and len(logged) == STEPS
    ctl = mmnarx.Controller(model, u_min=0.5, u_max=20, reference=r, **options)
    out = names.index(ctl.output)
    u = [
        ctl.step(y=row[out], r=r[k:], inputs=dict(zip(names, row)))
        for k, row in enumerate(rows)
    ]
    np.testing.assert_allclose(u, logged, rtol=0, atol=1e-12)
    assert 0.5 <= min(u) and max(u) <= 20


def test_a_tuning_file_is_used_and_checked(tmp_path, engine, engine_model, reference):
    model_path, model = engine_model
    r, reference_path = reference
    tuning = tmp_path / "tuning.json"
    cli(
        "tune", "--model", model_path, "--reference", reference_path, "--u-min", 0.5,
        "--u-max", 20, "--out", tuning,
    )
    names, rows, logged = closed_loop(tmp_path, model_path, reference_path, ["--tuning", tuning])
    ctl = mmnarx.Controller(model, u_min=0.5, u_max=20, tuning=tuning)
    out = names.index(ctl.output)
    u = [ctl.step(y=row[out], r=r[k:], inputs=dict(zip(names, row))) for k, row in enumerate(rows)]
    np.testing.assert_allclose(u, logged, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="bounds"):
        mmnarx.Controller(model, u_min=0.5, u_max=10, tuning=tuning)


def test_bad_settings_and_missing_measurements(engine_model):
    _, model = engine_model
    with pytest.raises(ValueError, match="bound"):
        mmnarx.Controller(model, u_min=2, u_max=1)
    ctl = mmnarx.Controller(model, u_min=0.5, u_max=20, poles=[0.5])
    assert set(ctl.inputs) == {"map", "speed", "torque"}
    with pytest.raises(ValueError, match="inputs has no 'torque'"):
        ctl.step(y=1.0, r=1.0, inputs={"map": 60.0, "speed": 2000.0})


def test_a_step_allocates_only_its_result(engine_model):
    _, model = engine_model
    ctl = mmnarx.Controller(model, u_min=0.5, u_max=20, poles=[0.5])
    inputs = {"map": 60.0, "speed": 2000.0, "torque": 60.0}
    for _ in range(50):
        ctl.step(y=1.0, r=1.0, inputs=inputs)
    tracemalloc.start()
    before, _ = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    for _ in range(2000):
        ctl.step(y=1.0, r=1.0, inputs=inputs)
    after, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # one float at a time (24 bytes) and the loop's own objects; a list or a string per step
    # would add up over the 2000 steps or raise the peak
    assert after - before < 256 and peak - before < 512, (before, after, peak)
