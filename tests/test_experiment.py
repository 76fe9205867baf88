"""run_experiment and split_in_time: the paper's split, the trials, the references beside them."""

import numpy as np
import pytest
from sklearn.preprocessing import StandardScaler

from sklearn_gmoe.channels import PAPER_TARGETS
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.experiment import run_experiment, split_in_time
from sklearn_gmoe.preprocessing import BodyWeightNormalizer
from sklearn_gmoe.reporting import history_frame

WINDOW, HORIZON = 5, 5  # those of conftest's experiment_result
REFERENCES = ["ridge + logistic regression", "zero velocity", "current action continues",
              "mean + class prior"]


@pytest.fixture(scope="module")
def recording(experiment_recording):
    return experiment_recording


@pytest.fixture(scope="module")
def result(experiment_result):
    assert experiment_result.config["window"] == WINDOW
    assert experiment_result.config["horizon"] == HORIZON
    return experiment_result


@pytest.mark.parametrize("n_frames, first, second", [(1000, 700, 900), (1237, 866, 1113),
                                                     (12000, 8400, 10800)])
def test_split_is_70_20_10_in_time_without_overlap(n_frames, first, second):
    train, valid, test = split_in_time(n_frames)
    assert (train.start, train.stop, valid.stop, test.stop) == (
        0, valid.start, test.start, n_frames)
    sizes = np.array([train.stop, valid.stop - valid.start, test.stop - test.start])
    assert np.all(np.abs(sizes - np.array([0.7, 0.2, 0.1]) * n_frames) <= 1)
    # round(0.7 n) and round(0.9 n), by hand
    assert (train.stop, valid.stop) == (first, second)


def test_split_takes_other_fractions():
    assert split_in_time(10, (0.5, 0.3, 0.2)) == (slice(0, 5), slice(5, 8), slice(8, 10))


@pytest.mark.parametrize("fractions", [(0.5, 0.2, 0.2), (0.8, 0.3, -0.1), (0.5, 0.5)])
def test_split_rejects_bad_fractions(fractions):
    with pytest.raises(ValueError, match="sum"):
        split_in_time(100, fractions)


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
    assert networks["trials"].tolist() == [2, 2] and set(networks["kind"]) == {"network"}
    # what a reference does not predict is missing, not zero
    assert np.isnan(table.loc["zero velocity", "accuracy"])
    assert np.isnan(table.loc["zero velocity", "total_loss"])
    assert np.isnan(table.loc["current action continues", "mae"])
    assert table.loc[REFERENCES, ["total_loss_std", "accuracy_std", "mae_std"]].isna().all().all()
    assert "current label" in table.loc["current action continues", "note"]
    assert table.loc[REFERENCES, "trials"].tolist() == [1] * 4
    assert table.loc["zero velocity", "parameters"] == 0


def test_a_networks_row_is_the_mean_and_std_of_its_trials(result):
    for name in ("GMoE", "LSTM"):
        trials = result.trials[result.trials["model"] == name]
        row = result.table.loc[name]
        for metric in ("total_loss", "accuracy", "mae"):
            values = trials[metric].to_numpy()
            assert row[metric] == pytest.approx(values.sum() / 2)
            # the sample standard deviation of two values: |a - b| / sqrt(2)
            assert row[f"{metric}_std"] == pytest.approx(abs(values[0] - values[1]) / np.sqrt(2))
        assert row["epochs"] == trials["epochs"].mean()
        assert row["fit_time_s"] == pytest.approx(trials["fit_time_s"].mean())


def test_a_references_row_averages_its_horizon_steps(result):
    per_step = result.per_step
    for name in REFERENCES:
        steps = per_step[per_step["model"] == name]
        assert len(steps) == HORIZON
        for metric in ("accuracy", "mae"):
            expected = steps[metric].mean() if steps[metric].notna().all() else np.nan
            np.testing.assert_allclose(result.table.loc[name, metric], expected, rtol=1e-12)


def test_the_config_records_the_split_and_the_seeds(result, recording):
    X, y = recording
    config = result.config
    assert len(X) == 1000  # 40 s at 25 Hz
    assert result.splits == (slice(0, 700), slice(700, 900), slice(900, 1000))
    assert config["split"] == {"train": [0, 700], "validation": [700, 900], "test": [900, 1000]}
    assert config["frames"] == 1000
    assert config["fs"] == pytest.approx(25.0)  # from the time index
    assert config["duration_s"] == pytest.approx(40.0)
    assert config["seeds"] == [0, 1] and config["trials"] == 2
    # the actions are those of the frames a network fits on (training and validation parts)
    assert config["actions"] == sorted(np.unique(np.asarray(y)[:900]))
    assert config["n_targets"] == len(PAPER_TARGETS)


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
    fit_end = split_in_time(len(X))[1].stop  # the unit: all the frames the networks' fit gets
    mean, std = values[:fit_end].mean(axis=0), values[:fit_end].std(axis=0)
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


def test_the_class_prior_reference_uses_the_training_frequencies(result, recording):
    X, y = recording
    train, _, test = result.splits
    classes = np.array(result.config["actions"])
    labels = np.asarray(y)
    counts = np.array([(labels[train] == c).sum() for c in classes]) + 1.0
    prior = counts / counts.sum()
    future = [labels[t + k] for t in range(test.start + WINDOW - 1, test.stop - HORIZON)
              for k in range(1, HORIZON + 1)]
    accuracy = np.mean(np.array(future) == classes[prior.argmax()])
    action_loss = -np.mean([np.log(prior[list(classes).index(a)]) for a in future])
    # the training part's mean forecast, in the unit of the fit frames (the first 90 %)
    values = X.to_numpy()[:, [X.columns.get_loc(c) for c in PAPER_TARGETS]]
    scale = values[: result.splits[1].stop].std(axis=0)
    rows = [t + k for t in range(test.start + WINDOW - 1, test.stop - HORIZON)
            for k in range(1, HORIZON + 1)]
    error = (values[rows] - values[train].mean(axis=0)) / scale
    mae, mse = np.abs(error).mean(), np.square(error).mean()
    row = result.table.loc["mean + class prior"]
    assert row["accuracy"] == pytest.approx(accuracy)
    assert row["mae"] == pytest.approx(mae, rel=1e-5)
    assert row["total_loss"] == pytest.approx(1.0 * action_loss + 0.2 * mse, rel=1e-5)
    assert row["parameters"] == len(classes) + len(PAPER_TARGETS)


def test_trials_differ_by_seed_and_a_seed_repeats(result, recording, tiny_networks):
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
    # without references: the networks only
    assert list(again.table.index) == ["GMoE", "LSTM"]
    assert set(again.per_step["kind"]) == {"network"}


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


def test_too_short_a_recording_is_a_clear_error(tiny_networks):
    X, y = make_recording(duration=4.0, random_state=0)
    with pytest.raises(ValueError, match="window \\+ horizon"):
        run_experiment(X, y, networks=tiny_networks(), trials=1, max_epochs=1)


def test_bad_trials_and_networks_are_clear_errors(recording):
    X, y = recording
    with pytest.raises(ValueError, match="trials must be at least 1, got 0"):
        run_experiment(X, y, trials=0)
    with pytest.raises(TypeError, match=r"networks\['scaler'\] is a StandardScaler"):
        run_experiment(X, y, networks={"scaler": StandardScaler()})


def test_an_array_is_read_at_25_hz_not_1_hz(recording, tiny_networks):
    """An array has no time index: its look-ahead is at 25 Hz (or ``fs``), the networks'
    ``frame_rate_`` too."""
    X, y = recording
    X, y = X.iloc[:400].to_numpy(), y.iloc[:400].to_numpy()
    networks = {"GMoE": tiny_networks()["GMoE"]}
    result = run_experiment(X, y, trials=1, networks=networks, max_epochs=1, window=WINDOW,
                            horizon=HORIZON, references=False, targets=[0, 1])
    assert result.config["fs"] == 25.0
    assert result.config["duration_s"] == pytest.approx(400 / 25.0)
    steps = result.per_step.query("model == 'GMoE'")
    np.testing.assert_allclose(steps["lookahead_s"], np.arange(1, HORIZON + 1) * 0.04)
    assert result.models["GMoE"].frame_rate_ == 25.0
    slow = run_experiment(X, y, trials=1, networks=networks, max_epochs=1, window=WINDOW,
                          horizon=HORIZON, references=False, targets=[0, 1], fs=6.25)
    np.testing.assert_allclose(slow.per_step["lookahead_s"], np.arange(1, HORIZON + 1) / 6.25)
    assert slow.models["GMoE"].frame_rate_ == 6.25


def test_the_time_index_gives_the_rate(result):
    assert result.config["fs"] == 25.0
    assert all(model.frame_rate_ == 25.0 for model in result.models.values())


def test_networks_and_references_are_scored_in_one_unit(result, recording):
    # the unit of every row: each target's standard deviation over the first 90 %, all the
    # frames the networks' fit gets, whatever a network standardizes its inputs by
    X, y = recording
    _, valid, test = result.splits
    model = result.models["GMoE"]
    targets = X[list(model.target_names_)].to_numpy()
    scale = targets[: valid.stop].std(axis=0)
    np.testing.assert_allclose(model.error_scale_, scale)
    frames = np.arange(test.start + WINDOW - 1, test.stop - HORIZON)
    motion = model.predict(X.iloc[test.start:])[frames - test.start]
    error = np.abs(motion - targets[frames[:, None] + np.arange(1, HORIZON + 1)]) / scale
    assert result.trials.query("model == 'GMoE' and trial == 0")["mae"].item() == pytest.approx(
        error.mean(), rel=1e-4)
