"""Data in: dicts and DataFrames, borrowed or converted columns, and the bad inputs that are a
ValueError naming the column (and the row); the library's refusals as mmnarx.Error."""

import threading

import numpy as np
import pytest

import mmnarx
from conftest import read_csv


def record(rows=400):
    """y(k) = 0.5 y(k−1) + u(k−1) for an exciting u, and a column c the fits do not read."""
    k = np.arange(rows)
    u = np.sin(0.1 * k) + np.cos(0.37 * k)
    y = np.zeros(rows)
    for i in range(1, rows):
        y[i] = 0.5 * y[i - 1] + u[i - 1]
    return {"u": u, "y": y, "c": np.ones(rows)}


def test_a_known_system_is_identified_exactly():
    # the paper's model and estimate: no constant term, least squares
    model = mmnarx.fit(record(), y="y", u="u", n=1, p=0, intercept=False, output_error=False)
    assert model.terms == [["y(k-1)", "u(k-1)"]]
    np.testing.assert_allclose(model.theta[0], [0.5, 1.0], atol=1e-12)
    assert model.indices(record(), skip=3)["rmse"] < 1e-12
    # the defaults add a constant term, which the data leave at zero
    default = mmnarx.fit(record(), y="y", u="u", n=1, p=0)
    assert default.terms == [["y(k-1)", "u(k-1)", "1"]]
    np.testing.assert_allclose(default.theta[0], [0.5, 1.0, 0.0], atol=1e-9)


def test_integer_and_strided_columns_give_the_same_model():
    data = record()
    ints = {"u": np.round(100 * data["u"]).astype(np.int32), "y": data["y"]}
    as_floats = {"u": ints["u"].astype(np.float64), "y": data["y"]}
    strided = {"u": np.repeat(as_floats["u"], 2)[::2], "y": data["y"]}
    reference = mmnarx.fit(as_floats, y="y", u="u").to_json()
    assert mmnarx.fit(ints, y="y", u="u").to_json() == reference
    assert mmnarx.fit(strided, y="y", u="u").to_json() == reference


def test_a_dataframe_equals_the_dict(tanks):
    pd = pytest.importorskip("pandas")
    data = read_csv(tanks / "train.csv")
    frame = pd.DataFrame(data)
    frame["note"] = "not a number"  # columns the model does not read may hold anything
    options = dict(y="y", u="u", inputs=["y"], smax=2)
    model = mmnarx.fit(frame, **options)
    assert model.to_json() == mmnarx.fit(data, **options).to_json()
    test = pd.DataFrame(read_csv(tanks / "test.csv"))
    np.testing.assert_array_equal(model.simulate(test, skip=5), model.simulate(dict(test), skip=5))


@pytest.mark.parametrize(
    "change, options, needles",
    [
        (lambda d: d.pop("u"), {}, ["no column 'u'", "columns present: y, c"]),
        (lambda d: d["u"].__setitem__(17, np.nan), {}, ["column 'u', row 17", "NaN"]),
        (lambda d: d["y"].__setitem__(3, np.inf), {}, ["column 'y', row 3"]),
        (lambda d: d.__setitem__("u", d["u"].astype(str)), {}, ["column 'u'", "dtype"]),
        (lambda d: d.__setitem__("u", d["u"].reshape(200, 2)), {}, ["column 'u'", "dimensions"]),
        (lambda d: d.__setitem__("u", d["u"][:-1]), {}, ["column 'u' has 399 rows"]),
        (lambda d: None, dict(n=(3, 1)), ["n:"]),
        (lambda d: None, dict(zones=[1.0]), ["need schedule"]),
        (lambda d: None, dict(schedule="u"), ["needs zones"]),
        (lambda d: None, dict(schedule="u", zones="auto:x"), ["auto:K takes a whole number"]),
        (lambda d: None, dict(search="best"), ["search='best'", "exhaustive, greedy"]),
        (lambda d: None, dict(kappa=(0, 0, 0)), ["kappa"]),
        (lambda d: None, dict(in_sample=True, validation_fraction=0.2), ["at most one"]),
        (lambda d: None, dict(max_terms=3), ["need search='greedy'"]),
        (lambda d: None, dict(n=4, p=0), ["p"]),
    ],
)
def test_bad_input_is_a_value_error(change, options, needles):
    data = record()
    change(data)
    with pytest.raises(ValueError) as e:
        mmnarx.fit(data, y="y", u="u", **options)
    for needle in needles:
        assert needle.lower() in str(e.value).lower(), str(e.value)


def test_simulation_inputs_are_checked_too():
    model = mmnarx.fit(record(), y="y", u="u")
    data = record()
    data["u"][250] = np.nan
    with pytest.raises(ValueError, match="column 'u', row 250"):
        model.simulate(data)
    with pytest.raises(ValueError, match="nothing left to score"):
        model.simulate(record(), skip=400)
    with pytest.raises(ValueError, match="single model"):
        model.simulate(record(), switching="hierarchical")


def test_library_refusals_are_mmnarx_errors(tmp_path):
    data = record()
    with pytest.raises(mmnarx.FitError, match="collinear"):
        mmnarx.fit({"y": data["y"], "u": data["y"]}, y="y", u="u", n=1, p=0)
    with pytest.raises(mmnarx.FitError, match="too few samples"):
        mmnarx.fit({"y": data["y"][:6], "u": data["u"][:6]}, y="y", u="u")
    with pytest.raises(mmnarx.ModelFileError, match="not a valid mmnarx model file"):
        mmnarx.Model.from_json("{}")
    with pytest.raises(mmnarx.ModelFileError, match="cannot read"):
        mmnarx.load(tmp_path / "missing.json")
    assert issubclass(mmnarx.FitError, mmnarx.Error) and not issubclass(mmnarx.Error, ValueError)


def test_the_fit_releases_the_gil():
    k = np.arange(100_000)
    data = {"u": np.sin(0.01 * k) + np.sin(0.37 * k), "v": np.cos(0.05 * k)}
    data["y"] = np.convolve(data["u"] + 0.2 * data["v"] ** 2, [0.0, 1.0, 0.5, 0.25])[: len(k)]
    worker = threading.Thread(
        target=mmnarx.fit, args=(data,), kwargs=dict(y="y", u="u", inputs=["v"], nk=(1, 3))
    )
    counted = 0
    worker.start()
    while worker.is_alive():
        counted += 1
    worker.join()
    # with the GIL held for the whole fit this thread could not count past a handful
    assert counted > 1000, counted
