"""The package against the command line built from the same tree: the same model file, byte
for byte, and the same simulated outputs and indices, on the shipped Cascaded Tanks record and
on the built-in engine."""

import json

import numpy as np
import pytest

import mmnarx
from conftest import ENGINE_FLAGS, cli, read_csv

# (command-line options, the same as keyword arguments of mmnarx.fit)
TANKS_FITS = [
    (["--inputs", "y", "--smax", "3"], dict(inputs=["y"], smax=3)),
    (
        ["--n", "1..2", "--p", "0..2", "--search", "greedy", "--max-terms", "6"],
        dict(n=(1, 2), p="0..2", search="greedy", max_terms=6),
    ),
    (["--output-error", "--n", "2", "--p", "1"], dict(output_error=True, n=2, p=1)),
    (
        ["--no-intercept", "--least-squares", "--n", "2", "--p", "1"],
        dict(intercept=False, output_error=False, n=2, p=1),
    ),
    (
        ["--schedule", "y", "--zones", "5", "--buffer", "1", "--local", "hard", "--least-squares"],
        dict(schedule="y", zones=[5.0], buffer=1.0, local="hard", output_error=False),
    ),
]


def check_simulation(model_path, model, data_path, skip):
    """`mmnarx simulate --out` and `Model.simulate` / `Model.indices` on one record."""
    sim_csv = model_path.with_suffix(".sim.csv")
    printed = cli("simulate", "--model", model_path, "--data", data_path, "--skip", skip, "--out", sim_csv)
    data = read_csv(data_path)
    y_sim = model.simulate(data, skip=skip)
    start = printed["skip"]
    assert np.isnan(y_sim[:start]).all() and np.isfinite(y_sim[start:]).all()
    expected = read_csv(sim_csv)["y_sim"]
    assert len(y_sim) == len(expected)
    np.testing.assert_allclose(y_sim[start:], expected[start:], rtol=0, atol=1e-12)
    ix = model.indices(data, skip=skip)
    for key in ("rmse", "max_abs_error", "nrmse"):
        assert ix[key] == pytest.approx(printed[key], rel=1e-12, abs=1e-15)
    assert (ix["J"], ix["e_m"]) == (ix["rmse"], ix["max_abs_error"])
    assert (ix["samples"], ix["skip"]) == (printed["samples"], start)
    # independently: the root-mean-square and the largest error of the scored rows
    e = data[model.output][start:] - y_sim[start:]
    assert ix["rmse"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
    assert ix["max_abs_error"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)


@pytest.mark.parametrize("flags, options", TANKS_FITS)
def test_tanks_fit_and_simulation_equal_the_cli(tmp_path, tanks, flags, options):
    path = tmp_path / "model.json"
    cli("fit", "--data", tanks / "train.csv", "--y", "y", "--u", "u", *flags, "--out", path)
    model = mmnarx.fit(read_csv(tanks / "train.csv"), y="y", u="u", **options)
    assert model.to_json() == path.read_text()
    check_simulation(path, model, tanks / "test.csv", skip=10)


def test_engine_multiple_model_equals_the_cli(engine, engine_model):
    path, model = engine_model
    assert model.kind == "multiple" and len(model.terms) == 4
    assert model.to_json() == path.read_text()
    check_simulation(path, model, engine / "test.csv", skip=10)


def test_automatic_zones_equal_the_cli(tmp_path, engine):
    path = tmp_path / "auto.json"
    flags = ["--inputs", "map,speed", "--schedule", "torque", "--zones", "auto:3"]
    cli("fit", "--data", engine / "train.csv", "--y", "lambda", "--u", "u", *flags, "--out", path)
    model = mmnarx.fit(
        read_csv(engine / "train.csv"), y="lambda", u="u", inputs=["map", "speed"],
        schedule=["torque"], zones="auto:3",
    )
    assert model.to_json() == path.read_text()


def test_model_files_round_trip(tmp_path, engine_model):
    path, model = engine_model
    loaded = mmnarx.load(path)
    assert loaded.to_json() == path.read_text()
    again = mmnarx.Model.from_json(model.to_json())
    assert again.to_json() == model.to_json()
    saved = tmp_path / "saved.json"
    model.save(saved)
    assert saved.read_bytes() == path.read_bytes()


def test_auto_equals_the_cli(tmp_path, tanks):
    path = tmp_path / "auto.json"
    cli("fit", "--auto", "--data", tanks / "train.csv", "--y", "y", "--u", "u", "--out", path)
    model = mmnarx.fit(read_csv(tanks / "train.csv"), y="y", u="u", auto=True)
    assert model.to_json() == path.read_text()


def test_auto_refuses_the_settings_it_chooses(tanks):
    data = read_csv(tanks / "train.csv")
    with pytest.raises(ValueError, match="smax cannot be given with auto=True"):
        mmnarx.fit(data, y="y", u="u", auto=True, smax=3)
    with pytest.raises(ValueError, match="budget needs auto=True"):
        mmnarx.fit(data, y="y", u="u", budget=10.0)
    with pytest.raises(ValueError, match="rows are too few"):
        mmnarx.fit({k: v[:500] for k, v in data.items()}, y="y", u="u", auto=True)


def test_several_records_equal_the_cli(tmp_path, tanks):
    """A list of tables is several records, as `--data` repeated; an error names the record."""
    train = read_csv(tanks / "train.csv")
    half = len(train["y"]) // 2
    parts = [{k: v[:half] for k, v in train.items()}, {k: v[half:] for k, v in train.items()}]
    paths = []
    for i, part in enumerate(parts):
        path = tmp_path / f"part{i}.csv"
        names = list(part)
        rows = np.column_stack([part[n] for n in names])
        with open(path, "w") as f:
            f.write(",".join(names) + "\n")
            for row in rows:
                f.write(",".join(repr(float(v)) for v in row) + "\n")
        paths.append(path)
    out = tmp_path / "records.json"
    flags = ["--n", "2", "--p", "1", "--least-squares"]
    cli("fit", "--data", paths[0], "--data", paths[1], "--y", "y", "--u", "u", *flags, "--out", out)
    model = mmnarx.fit(parts, y="y", u="u", n=2, p=1, output_error=False)
    assert model.to_json() == out.read_text()
    # not the naive concatenation: the second record's first rows are its own initial condition
    joined = mmnarx.fit(train, y="y", u="u", n=2, p=1, output_error=False)
    assert joined.to_json() != model.to_json()
    # several validation records: `--validation` repeated, each free run from its own first rows
    cli(
        "fit", "--data", tanks / "train.csv", "--validation", paths[0], "--validation", paths[1],
        "--y", "y", "--u", "u", *flags, "--out", out,
    )
    scored = mmnarx.fit(train, y="y", u="u", n=2, p=1, output_error=False, validation=parts)
    assert scored.to_json() == out.read_text()
    lag = scored.max_lag
    assert json.loads(out.read_text())["model"]["indices"]["samples"] == len(train["y"]) - 2 * lag
    with pytest.raises(ValueError, match="record 1: .*'y'"):
        mmnarx.fit([parts[0], {"u": parts[1]["u"]}], y="y", u="u", n=2, p=1)
    with pytest.raises(ValueError, match="empty list of records"):
        mmnarx.fit([], y="y", u="u")


def test_local_fits_that_would_not_run_are_refused(tanks):
    """`local` sets the per-mode least-squares fits: refused where none runs, as by the CLI."""
    train = read_csv(tanks / "train.csv")
    with pytest.raises(ValueError, match="output_error=False"):
        mmnarx.fit(train, y="y", u="u", schedule="y", zones=[5.0], local="hard")
    with pytest.raises(ValueError, match="local needs schedule"):
        mmnarx.fit(train, y="y", u="u", local="hard")
