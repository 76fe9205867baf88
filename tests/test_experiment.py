"""The experiment: splits, trials, references on the same test frames; its reports."""

import numpy as np
import pandas as pd
import pytest

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.channels import PAPER_TARGETS
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.experiment import run_experiment, split_in_time
from sklearn_gmoe.metrics import action_codes
from sklearn_gmoe.preprocessing import BodyWeightNormalizer
from sklearn_gmoe.references import persistence_scores
from sklearn_gmoe.reporting import forecast, forecast_table, format_table, history_frame

WINDOW, HORIZON = 5, 5
REFERENCES = ["ridge + logistic regression", "zero velocity", "current action continues",
              "mean + class prior"]


def tiny_networks():
    return {
        "GMoE": GMoERegressorClassifier(gate_hidden=(16,), expert_hidden=8),
        "LSTM": LSTMRegressorClassifier(action_hidden=(16, 8), motion_hidden=(16, 8)),
    }


@pytest.fixture(scope="module")
def recording():
    return make_recording(duration=40.0, random_state=3)


@pytest.fixture(scope="module")
def result(recording):
    X, y = recording
    return run_experiment(X, y, trials=2, networks=tiny_networks(), max_epochs=2,
                          window=WINDOW, horizon=HORIZON, random_state=0)


@pytest.mark.parametrize("n_frames", [1000, 1237, 12000])
def test_split_is_70_20_10_in_time_without_overlap(n_frames):
    train, valid, test = split_in_time(n_frames)
    assert (train.start, train.stop, valid.stop, test.stop) == (
        0, valid.start, test.start, n_frames)
    sizes = np.array([train.stop, valid.stop - valid.start, test.stop - test.start])
    assert np.all(np.abs(sizes - np.array([0.7, 0.2, 0.1]) * n_frames) <= 1)


def test_split_rejects_bad_fractions():
    with pytest.raises(ValueError, match="sum"):
        split_in_time(100, (0.5, 0.2, 0.2))


def test_table_has_every_model_and_column(result):
    table = result.table
    assert list(table.index) == ["GMoE", "LSTM", *REFERENCES]
    for column in ("total_loss", "total_loss_std", "accuracy", "accuracy_std", "mae", "mae_std",
                   "parameters", "fit_time_s", "epochs", "max_epochs", "trials", "kind", "note"):
        assert column in table
    networks = table.loc[["GMoE", "LSTM"]]
    assert networks[["total_loss", "accuracy", "mae"]].notna().all().all()
    assert networks[["total_loss_std", "accuracy_std", "mae_std"]].notna().all().all()
    assert (networks["max_epochs"] == 2).all() and (networks["epochs"] <= 2).all()
    assert networks.loc["GMoE", "parameters"] == result.models["GMoE"].n_parameters_
    # what a reference does not predict is missing, not zero
    assert np.isnan(table.loc["zero velocity", "accuracy"])
    assert np.isnan(table.loc["zero velocity", "total_loss"])
    assert np.isnan(table.loc["current action continues", "mae"])
    assert table.loc[REFERENCES, ["total_loss_std", "accuracy_std", "mae_std"]].isna().all().all()
    assert "current label" in table.loc["current action continues", "note"]


def test_networks_fit_on_the_training_part_and_stop_on_the_validation_part(result, recording):
    X, _ = recording
    train, valid, _ = result.splits
    model = result.models["GMoE"]
    assert model.body_mass == 79.0  # run_experiment's mass
    normalized = BodyWeightNormalizer(mass=79.0).fit_transform(X).to_numpy()
    # the estimator standardizes with the statistics of exactly the training part
    np.testing.assert_allclose(model.scaler_.mean_, normalized[train].mean(axis=0))
    assert model.validation_fraction * valid.stop == pytest.approx(valid.stop - train.stop)


def _by_hand(X, y, part, targets):
    """Zero-velocity MAE and current-action accuracy on the complete windows of one part."""
    values = X.to_numpy()
    train = split_in_time(len(X))[0]
    mean, std = values[train].mean(axis=0), values[train].std(axis=0)
    Z = (values - mean) / std
    cols = [X.columns.get_loc(c) for c in targets]
    labels = np.asarray(y)
    errors, hits = [], []
    for t in range(part.start + WINDOW - 1, part.stop - HORIZON):
        for k in range(1, HORIZON + 1):
            errors.append(np.abs(Z[t + k, cols] - Z[t, cols]))
            hits.append(labels[t + k] == labels[t])
    return np.mean(errors), np.mean(hits)


def test_references_are_scored_on_the_same_test_frames(result, recording):
    X, y = recording
    mae, accuracy = _by_hand(X, y, result.splits[2], PAPER_TARGETS)
    # the references run in float32, as the networks
    assert result.table.loc["zero velocity", "mae"] == pytest.approx(mae, rel=1e-5)
    assert result.table.loc["current action continues", "accuracy"] == pytest.approx(accuracy)


def test_trials_differ_by_seed_and_a_seed_repeats(result, recording):
    trials = result.trials
    assert list(trials["seed"]) == [0, 0, 1, 1]
    gmoe = trials[trials["model"] == "GMoE"]
    assert gmoe["mae"].iloc[0] != gmoe["mae"].iloc[1]
    X, y = recording
    again = run_experiment(X, y, trials=1, networks=tiny_networks(), max_epochs=2,
                           window=WINDOW, horizon=HORIZON, references=False, random_state=1)
    columns = ["total_loss", "accuracy", "mae", "epochs"]
    np.testing.assert_array_equal(again.trials[columns].to_numpy(),
                                  trials[trials["seed"] == 1][columns].to_numpy())


def test_per_step_and_history_tables(result):
    per_step = result.per_step
    gmoe = per_step[(per_step["model"] == "GMoE") & (per_step["trial"] == 0)]
    assert list(gmoe["step"]) == list(range(1, HORIZON + 1))
    np.testing.assert_allclose(gmoe["lookahead_s"], np.arange(1, HORIZON + 1) / 25.0)
    # the per-step accuracies average to the table's (same frames at every step)
    mean_over_trials = per_step[per_step["model"] == "GMoE"].groupby("trial")["accuracy"].mean()
    assert mean_over_trials.mean() == pytest.approx(result.table.loc["GMoE", "accuracy"])
    assert set(per_step.loc[per_step["model"] == "zero velocity", "kind"]) == {"reference"}
    history = result.history
    epochs = result.trials.set_index(["model", "trial"])["epochs"]
    counts = history.groupby(["model", "trial"]).size()
    assert counts.sort_index().tolist() == epochs.sort_index().tolist()
    assert history_frame(result.histories).equals(history)


def test_forecast_is_the_estimators_in_the_units_of_the_recording(result, recording):
    X, _ = recording
    model = result.models["GMoE"]
    out = forecast(model, X, steps=[1, 4])
    assert list(out.targets) == list(PAPER_TARGETS)
    np.testing.assert_array_equal(out.motion, model.predict(X, steps=[1, 4]))
    np.testing.assert_array_equal(out.proba, model.predict_action_proba(X)[:, [0, 3]])
    fz = list(out.targets).index("l_shoe_fz")
    assert np.median(out.motion[..., fz]) > 100  # newtons, not body weights


def test_forecast_table_is_tidy(result, recording):
    X, _ = recording
    frames = X.iloc[100:140]
    table = forecast_table(result.models["GMoE"], frames)
    out = forecast(result.models["GMoE"], frames)
    assert len(table) == 40 * HORIZON
    assert list(table.columns[:4]) == ["time", "step", "action", "probability"]
    row = table[(table["time"] == frames.index[7]) & (table["step"] == 3)].iloc[0]
    assert row["probability"] == pytest.approx(out.proba[7, 2].max())
    assert row["action"] == out.classes[out.proba[7, 2].argmax()]
    assert row["l_shoe_fz"] == pytest.approx(out.motion[7, 2, list(out.targets).index("l_shoe_fz")])


def test_unknown_actions_count_as_errors():
    codes = action_codes(np.array(["a", "b"]), ["a", "a", "c", "c", "c", "b"])
    assert codes.tolist() == [0, 0, -1, -1, -1, 1]
    Z = np.zeros((6, 1))
    scores = persistence_scores(Z, codes, None, window=1, horizon=1, target_indices=[0])
    # frames 0..4 forecast 1..5: a->a right, a->c wrong, c->c unknown (wrong), c->c, c->b wrong
    assert scores["current action continues"]["accuracy"].tolist() == [0.2]


def test_too_short_a_recording_is_a_clear_error():
    X, y = make_recording(duration=4.0, random_state=0)
    with pytest.raises(ValueError, match="window \\+ horizon"):
        run_experiment(X, y, networks=tiny_networks(), trials=1, max_epochs=1)


def test_format_table_marks_what_does_not_apply(result):
    lines = format_table(result.table).splitlines()
    gmoe = next(line for line in lines if line.startswith("GMoE"))
    zero = next(line for line in lines if line.startswith("zero velocity"))
    assert gmoe.count("±") >= 3
    assert zero.split()[2:4] == ["—", "—"]  # total loss and accuracy
    table = pd.DataFrame({"total_loss": [np.nan], "accuracy": [0.5], "mae": [np.nan],
                          "parameters": [1234]}, index=["x"])
    assert format_table(table).splitlines()[-1].split() == ["x", "—", "0.500", "—", "1.2", "k"]
