"""The reports: forecast, forecast_table, history_frame and format_table."""

import numpy as np
import pandas as pd
import pytest
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer

from sklearn_gmoe.channels import PAPER_TARGETS
from sklearn_gmoe.experiment import PAPER_TABLE
from sklearn_gmoe.reporting import forecast, forecast_table, format_table, history_frame

HORIZON = 5  # that of conftest's experiment_result


@pytest.fixture(scope="module")
def recording(experiment_recording):
    return experiment_recording


@pytest.fixture(scope="module")
def result(experiment_result):
    assert experiment_result.config["horizon"] == HORIZON
    return experiment_result


# ---------------------------------------------------------------------------------- forecast
def test_forecast_is_the_estimators_in_the_units_of_the_recording(result, recording):
    X, _ = recording
    model = result.models["GMoE"]
    out = forecast(model, X, steps=[1, 4])
    assert list(out.targets) == list(PAPER_TARGETS)
    np.testing.assert_array_equal(out.motion, model.predict(X, steps=[1, 4]))
    np.testing.assert_array_equal(out.proba, model.predict_action_proba(X)[:, [0, 3]])
    fz = list(out.targets).index("l_shoe_fz")
    assert np.median(out.motion[..., fz]) > 100  # newtons, not body weights
    assert out.steps.tolist() == [1, 4]
    assert list(out.classes) == list(model.classes_)


def test_forecast_gives_the_estimators_spread_and_interval(result, recording):
    X, _ = recording
    model = result.models["GMoE"]
    frames = X.iloc[200:260]
    out = forecast(model, frames, coverage=0.8)
    _, std = model.predict(frames, return_std=True)
    lower, upper = model.predict_interval(frames, coverage=0.8)
    np.testing.assert_array_equal(out.std, std)
    np.testing.assert_allclose(out.lower, lower)
    np.testing.assert_allclose(out.upper, upper)


def test_forecast_without_a_spread_has_none(result, recording):
    out = forecast(result.models["LSTM"], recording[0].iloc[:30])
    assert out.std is None and out.lower is None and out.upper is None


def test_forecast_applies_a_pipelines_steps_first(result, recording):
    X, _ = recording
    model = result.models["GMoE"]
    frames = X.iloc[300:340]
    halve = FunctionTransformer(lambda Z: Z / 2).fit(frames)
    through = forecast(Pipeline([("halve", halve), ("gmoe", model)]), 2 * frames)
    direct = forecast(model, frames)
    np.testing.assert_allclose(through.motion, direct.motion, rtol=1e-6)
    np.testing.assert_allclose(through.proba, direct.proba, rtol=1e-6)


# ---------------------------------------------------------------------------------- tables
def test_forecast_table_is_tidy(result, recording):
    X, _ = recording
    frames = X.iloc[100:140]
    table = forecast_table(result.models["GMoE"], frames)
    out = forecast(result.models["GMoE"], frames)
    assert len(table) == 40 * HORIZON
    assert list(table.columns[:4]) == ["time", "step", "action", "probability"]
    assert list(table.columns[4:]) == list(PAPER_TARGETS)
    row = table[(table["time"] == frames.index[7]) & (table["step"] == 3)].iloc[0]
    assert row["probability"] == pytest.approx(out.proba[7, 2].max())
    assert row["action"] == out.classes[out.proba[7, 2].argmax()]
    assert row["l_shoe_fz"] == pytest.approx(out.motion[7, 2, list(out.targets).index("l_shoe_fz")])
    # frame after frame, the horizon steps in order
    np.testing.assert_array_equal(table["time"], np.repeat(frames.index.to_numpy(), HORIZON))
    np.testing.assert_array_equal(table["step"], np.tile(np.arange(1, HORIZON + 1), 40))


def test_forecast_table_of_some_steps_and_of_an_array(result, recording):
    X, _ = recording
    frames = X.iloc[100:110]
    model = result.models["GMoE"]
    with pytest.warns(UserWarning, match="no channel names"):
        table = forecast_table(model, frames.to_numpy(), steps=[5, 2])
    # no time index: the frame's position
    np.testing.assert_array_equal(table["time"], np.repeat(np.arange(10), 2))
    np.testing.assert_array_equal(table["step"], [5, 2] * 10)
    k = list(PAPER_TARGETS).index("r_shoe_fz")
    motion = model.predict(frames, steps=[5, 2])
    np.testing.assert_allclose(table["r_shoe_fz"], motion[:, :, k].ravel(), rtol=1e-6)


def test_forecast_table_with_std(result, recording):
    X, _ = recording
    frames = X.iloc[50:60]
    model = result.models["GMoE"]
    table = forecast_table(model, frames, steps=[2], std=True)
    assert list(table.columns[4 + len(PAPER_TARGETS):]) == [f"{c}_std" for c in PAPER_TARGETS]
    _, std = model.predict(frames, steps=[2], return_std=True)
    np.testing.assert_allclose(table["l_shoe_fz_std"],
                               std[:, 0, list(PAPER_TARGETS).index("l_shoe_fz")], rtol=1e-6)
    with pytest.raises(ValueError, match="std=True needs a model with a forecast spread"):
        forecast_table(result.models["LSTM"], frames, std=True)


def test_forecast_table_in_the_clock_of_the_log(result, recording):
    X, _ = recording
    frames = X.iloc[30:45]
    model = result.models["GMoE"]
    start = 1652278714.386596  # epoch seconds, as the logs carry
    table = forecast_table(model, frames, steps=[3, 1], start_time=start)
    plain = forecast_table(model, frames, steps=[3, 1])
    assert list(table.columns[:3]) == ["time", "elapsed_s", "step"]
    # time in the log's clock, elapsed_s the index; the rest as without start_time
    np.testing.assert_allclose(table["time"], np.repeat(frames.index.to_numpy(), 2) + start,
                               rtol=0, atol=1e-6)
    np.testing.assert_array_equal(table["elapsed_s"], plain["time"])
    pd.testing.assert_frame_equal(table.drop(columns=["time", "elapsed_s"]),
                                  plain.drop(columns=["time"]))


# ---------------------------------------------------------------------------------- histories
def test_history_frame_of_fits_by_model_and_trial():
    one = [{"epoch": 1, "train_loss": 2.0, "valid_loss": 3.0, "other": 9},
           {"epoch": 2, "train_loss": 1.0, "valid_loss": 2.5, "other": 9}]
    two = [{"epoch": 1, "train_loss": 4.0, "valid_loss": 5.0}]
    frame = history_frame({"GMoE": [one, two], "LSTM": two})
    # the known per-epoch keys only; the columns no epoch has are left out
    assert list(frame.columns) == ["model", "trial", "epoch", "train_loss", "valid_loss"]
    assert frame.values.tolist() == [["GMoE", 0, 1, 2.0, 3.0], ["GMoE", 0, 2, 1.0, 2.5],
                                     ["GMoE", 1, 1, 4.0, 5.0], ["LSTM", 0, 1, 4.0, 5.0]]
    # one fit without a name; a table passes through
    assert history_frame(one)["model"].tolist() == ["", ""]
    assert history_frame(frame) is frame


def test_history_frame_of_fitted_estimators(result):
    model = result.models["GMoE"]
    frame = history_frame({"GMoE": model, "in a pipeline": Pipeline([("gmoe", model)])})
    for name in ("GMoE", "in a pipeline"):
        rows = frame[frame["model"] == name]
        assert rows["epoch"].tolist() == list(range(1, len(model.history_) + 1))
        np.testing.assert_array_equal(rows["train_loss"], model.history_[:, "train_loss"])
        np.testing.assert_array_equal(rows["valid_mae"], model.history_[:, "valid_mae"])


def test_history_frame_rejects_what_is_not_a_history():
    with pytest.raises(TypeError, match="expected a fitted estimator.*got str"):
        history_frame({"GMoE": "history"})


# ---------------------------------------------------------------------------------- results
def test_format_table_marks_what_does_not_apply(result):
    lines = format_table(result.table).splitlines()
    gmoe = next(line for line in lines if line.startswith("GMoE"))
    zero = next(line for line in lines if line.startswith("zero velocity"))
    assert gmoe.count("±") >= 3
    assert zero.split()[2:4] == ["—", "—"]  # total loss and accuracy
    table = pd.DataFrame({"total_loss": [np.nan], "accuracy": [0.5], "mae": [np.nan],
                          "parameters": [1234]}, index=["x"])
    assert format_table(table).splitlines()[-1].split() == ["x", "—", "0.500", "—", "1.2", "k"]


def test_format_table_of_the_papers_table():
    assert format_table(PAPER_TABLE).splitlines() == [
        "model     total loss       accuracy            MAE  parameters",
        "--------------------------------------------------------------",
        "GMoE   2.150 ± 0.320  0.780 ± 0.020  0.480 ± 0.020      2.21 M",
        "LSTM   2.740 ± 0.420  0.720 ± 0.050  0.520 ± 0.020      5.35 M",
    ]


def test_format_table_with_fit_times_and_epochs():
    table = pd.DataFrame(
        {"total_loss": [1.23456, np.nan], "total_loss_std": [0.1, np.nan],
         "accuracy": [0.5, 0.25], "accuracy_std": [np.nan, np.nan],
         "mae": [0.4, 0.3], "mae_std": [0.01, np.nan], "parameters": [999, 0],
         "fit_time_s": [12.4, 0.0], "fit_time_std": [2.6, np.nan],
         "epochs": [3.5, np.nan], "max_epochs": [40, np.nan]},
        index=["net", "ref"])
    lines = format_table(table).splitlines()
    assert lines[0].split() == ["model", "total", "loss", "accuracy", "MAE", "parameters", "fit",
                               "time", "(s)", "epochs"]
    assert lines[2].split() == ["net", "1.235", "±", "0.100", "0.500", "0.400", "±", "0.010",
                                "999", "12", "±", "3", "3.5", "/", "40"]
    assert lines[3].split() == ["ref", "—", "0.250", "0.300", "0", "0", "—"]
    # the model names left, the numbers right: every line as wide as the rule
    assert {len(line) for line in lines} == {len(lines[1])}
    assert lines[3].startswith("ref ") and lines[3].endswith("—")
