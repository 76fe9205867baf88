"""The Table I metrics: action codes, per-step sums, the metrics from them, the scorers."""

import numpy as np
import pytest
import sklearn
from sklearn.base import BaseEstimator
from sklearn.model_selection import GridSearchCV, GroupKFold, cross_validate
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import FunctionTransformer

from sklearn_gmoe.metrics import (METRICS, SCORERS, accuracy_scorer, action_codes, add_sums,
                                  evaluate, neg_mae_scorer, neg_total_loss_scorer, step_sums,
                                  table_i)
from sklearn_gmoe.preprocessing import BodyWeightNormalizer


# ---------------------------------------------------------------------------------- codes
def test_action_codes_index_the_sorted_classes():
    classes = np.array(["standing", "walking"])
    assert action_codes(classes, ["walking", "running", "standing"]).tolist() == [1, -1, 0]
    assert action_codes(np.array([2, 5, 9]), [9, 9, 3, 2, 5]).tolist() == [2, 2, -1, 0, 1]
    assert action_codes(classes, []).tolist() == []


# ---------------------------------------------------------------------------------- sums
# Two forecasts over a horizon of 2, three classes; the true action of forecast 1 at step 0 is
# unknown to the model (-1).
ACTIONS = np.array([[0, 2], [-1, 1]])
PROBA = np.array([
    [[0.5, 0.3, 0.2], [0.1, 0.1, 0.8]],  # argmax 0 (right), 2 (right)
    [[0.2, 0.7, 0.1], [0.6, 0.3, 0.1]],  # argmax 1 (unknown: wrong), 0 (wrong)
])
PREDICTED = np.array([[[1.0, 2.0], [0.0, 0.0]], [[3.0, -1.0], [2.0, 2.0]]])
MOTION = np.array([[[0.0, 2.0], [1.0, -1.0]], [[1.0, 1.0], [2.0, 0.0]]])
# errors: [[1, 0], [-1, 1]] and [[2, -2], [0, 2]] -> per step: |e| sums 1 + 4 = 5, 2 + 2 = 4;
# e^2 sums 1 + 8 = 9, 2 + 4 = 6


def test_step_sums_by_hand():
    sums = step_sums(ACTIONS, log_proba=np.log(PROBA), predicted=PREDICTED, motion=MOTION)
    assert (sums["forecasts"], sums["horizon"], sums["targets"]) == (2, 2, 2)
    assert sums["correct"].tolist() == [1, 1]
    assert sums["seen"].tolist() == [1, 2]  # the unknown action is left out of the loss
    np.testing.assert_allclose(sums["log_loss"], [-np.log(0.5), -np.log(0.8) - np.log(0.3)])
    np.testing.assert_allclose(sums["absolute"], [5.0, 4.0])
    np.testing.assert_allclose(sums["squared"], [9.0, 6.0])


def test_step_sums_of_labels_without_probabilities():
    labels = np.array([[0, 0], [-1, 1]])  # an unknown forecast equal to an unknown truth: wrong
    sums = step_sums(ACTIONS, labels=labels)
    assert sums["correct"].tolist() == [1, 1]
    assert "log_loss" not in sums and "seen" not in sums and "squared" not in sums
    assert sums["targets"] == 0
    # labels given with probabilities: the accuracy is of the labels
    both = step_sums(ACTIONS, log_proba=np.log(PROBA), labels=np.zeros((2, 2), int))
    assert both["correct"].tolist() == [1, 0]


def test_add_sums_adds_the_batches_and_keeps_the_sizes():
    first = step_sums(ACTIONS[:1], log_proba=np.log(PROBA[:1]), predicted=PREDICTED[:1],
                      motion=MOTION[:1])
    second = step_sums(ACTIONS[1:], log_proba=np.log(PROBA[1:]), predicted=PREDICTED[1:],
                       motion=MOTION[1:])
    assert add_sums(None, first) is first
    total = add_sums(first, second)
    whole = step_sums(ACTIONS, log_proba=np.log(PROBA), predicted=PREDICTED, motion=MOTION)
    assert (total["forecasts"], total["horizon"], total["targets"]) == (2, 2, 2)
    assert set(total) == set(whole)
    for key in ("correct", "seen", "log_loss", "absolute", "squared"):
        np.testing.assert_allclose(total[key], whole[key])


# ---------------------------------------------------------------------------------- Table I
def test_table_i_by_hand():
    sums = step_sums(ACTIONS, log_proba=np.log(PROBA), predicted=PREDICTED, motion=MOTION)
    metrics = table_i(sums, b1=1.0, b2=0.2, penalty=0.5)
    assert list(metrics) == list(METRICS)
    action_loss = -(np.log(0.5) + np.log(0.8) + np.log(0.3)) / 3  # over the 3 known actions
    motion_loss = (9.0 + 6.0) / 8  # 2 forecasts x 2 steps x 2 targets
    assert metrics["action_loss"] == pytest.approx(action_loss)
    assert metrics["mse"] == pytest.approx(motion_loss)
    assert metrics["accuracy"] == pytest.approx(2 / 4)
    assert metrics["mae"] == pytest.approx((5.0 + 4.0) / 8)
    assert metrics["total_loss"] == pytest.approx(action_loss + 0.2 * motion_loss + 0.5)
    assert all(type(value) is float for value in metrics.values())


def test_table_i_per_step_by_hand():
    sums = step_sums(ACTIONS, log_proba=np.log(PROBA), predicted=PREDICTED, motion=MOTION)
    metrics = table_i(sums, b1=0.5, b2=2.0, per_step=True)
    action_loss = np.array([-np.log(0.5), -(np.log(0.8) + np.log(0.3)) / 2])
    motion_loss = np.array([9.0, 6.0]) / 4  # 2 forecasts x 2 targets
    np.testing.assert_allclose(metrics["action_loss"], action_loss)
    np.testing.assert_allclose(metrics["mse"], motion_loss)
    np.testing.assert_allclose(metrics["accuracy"], [0.5, 0.5])
    np.testing.assert_allclose(metrics["mae"], [5.0 / 4, 4.0 / 4])
    np.testing.assert_allclose(metrics["total_loss"], 0.5 * action_loss + 2.0 * motion_loss)
    assert all(value.shape == (2,) for value in metrics.values())


def test_table_i_is_nan_for_what_the_sums_lack():
    labels_only = table_i(step_sums(ACTIONS, labels=np.zeros((2, 2), int)), b1=1.0, b2=0.2)
    assert labels_only["accuracy"] == pytest.approx(0.25)
    for name in ("total_loss", "action_loss", "mse", "mae"):
        assert np.isnan(labels_only[name]), name
    motion_only = table_i(step_sums(ACTIONS, predicted=PREDICTED, motion=MOTION), b1=1.0,
                          b2=0.2, per_step=True)
    np.testing.assert_allclose(motion_only["mae"], [1.25, 1.0])
    assert np.isnan(motion_only["accuracy"]).all() and np.isnan(motion_only["total_loss"]).all()


# ---------------------------------------------------------------------------------- scorers
class FakeForecaster(BaseEstimator):
    """Stands for a fitted forecasting estimator: ``evaluate`` gives metrics that say what it
    was given (the sum of X, the number of frames, the groups)."""

    def fit(self, X, y=None):
        self.classes_ = np.unique(y)
        return self

    def predict_action_proba(self, X):
        raise AssertionError("the scorers score through evaluate")

    predict = predict_action_proba  # (scikit-learn's multi-metric scoring looks for it)

    def evaluate(self, X, y, groups=None, per_step=False, per_target=False):
        X = np.asarray(X, dtype=float)
        self.seen_ = (X, np.asarray(y), None if groups is None else np.asarray(groups), per_step)
        return {"total_loss": float(X.sum()), "action_loss": 0.0, "mse": 0.0,
                "accuracy": float(len(X)),
                "mae": -1.0 if groups is None else float(np.sum(groups))}


X4 = np.arange(8.0).reshape(4, 2)  # sums to 28
Y4 = np.array(["a", "b", "a", "b"])


def test_evaluate_passes_the_frames_through_the_pipeline_steps_first():
    model = FakeForecaster().fit(X4, Y4)
    pipe = Pipeline([("double", FunctionTransformer(lambda Z: 2 * Z).fit(X4)), ("fake", model)])
    metrics = evaluate(pipe, X4, Y4, groups=[1, 1, 2, 2], per_step=True)
    assert metrics["total_loss"] == 56.0  # it scored 2 X
    seen_X, seen_y, seen_groups, per_step = model.seen_
    np.testing.assert_array_equal(seen_X, 2 * X4)
    assert seen_y.tolist() == Y4.tolist() and seen_groups.tolist() == [1, 1, 2, 2] and per_step
    assert evaluate(model, X4, Y4)["total_loss"] == 28.0  # an estimator alone: X as it is


def test_evaluate_needs_a_fitted_forecaster():
    with pytest.raises(TypeError, match="Expected a GMoERegressorClassifier"):
        evaluate(FunctionTransformer().fit(X4), X4, Y4)
    with pytest.raises(sklearn.exceptions.NotFittedError):
        evaluate(FakeForecaster(), X4, Y4)


def test_scorers_are_the_signed_metrics_of_evaluate():
    model = FakeForecaster().fit(X4, Y4)
    assert accuracy_scorer(model, X4, Y4) == 4.0
    assert neg_mae_scorer(model, X4, Y4) == 1.0  # -(-1): no groups
    assert neg_mae_scorer(model, X4, Y4, groups=[3, 3, 4, 4]) == -14.0
    assert neg_total_loss_scorer(model, X4, Y4) == -28.0
    assert SCORERS == {"accuracy": accuracy_scorer, "neg_mae": neg_mae_scorer,
                       "neg_total_loss": neg_total_loss_scorer}
    assert [repr(s) for s in SCORERS.values()] == ["accuracy_scorer", "neg_mae_scorer",
                                                   "neg_total_loss_scorer"]


def test_scorers_refuse_sample_weights():
    model = FakeForecaster().fit(X4, Y4)
    with pytest.raises(ValueError, match="sample_weight is not supported"):
        accuracy_scorer._score(None, model, X4, Y4, sample_weight=np.ones(4))


def test_scorers_get_each_test_folds_groups_through_metadata_routing():
    X = np.ones((12, 1))
    y = np.array(["a", "b"] * 6)
    groups = np.repeat([1, 10, 100], 4)
    cv = GroupKFold(3)
    with sklearn.config_context(enable_metadata_routing=True):
        result = cross_validate(FakeForecaster(), X, y, cv=cv, scoring=SCORERS,
                                params={"groups": groups})
    folds = [test for _, test in cv.split(X, y, groups)]
    # neg_mae is minus the sum of the groups the scorer was given: those of the test fold
    np.testing.assert_array_equal(result["test_neg_mae"], [-groups[t].sum() for t in folds])
    np.testing.assert_array_equal(result["test_accuracy"], [4.0, 4.0, 4.0])


# ---------------------------------------------------------------------------------- with the estimators
def test_the_scorers_score_a_fitted_estimator_and_a_pipeline_as_evaluate_does(recording, fitted, small):
    X, y = recording
    metrics = fitted.evaluate(X, y)
    assert accuracy_scorer(fitted, X, y) == metrics["accuracy"]
    assert neg_mae_scorer(fitted, X, y) == -metrics["mae"]
    assert neg_total_loss_scorer(fitted, X, y) == -metrics["total_loss"]
    pipe = make_pipeline(BodyWeightNormalizer(), small("gmoe", max_epochs=1)).fit(X, y)
    assert accuracy_scorer(pipe, X, y) == pipe[-1].evaluate(pipe[0].transform(X), y)["accuracy"]


def test_a_multi_metric_search_scores_each_fold_by_evaluate(recording, small):
    X, y = recording
    # two splits in time whose test parts hold only actions seen in training
    cv = [(np.arange(0, 1000), np.arange(1000, 1500)), (np.arange(0, 1200), np.arange(1200, 1500))]
    search = GridSearchCV(small("gmoe", max_epochs=1), {"b2": [0.1, 1.0]}, cv=cv, scoring=SCORERS,
                          refit="neg_mae").fit(X, y)
    train, test = cv[0]
    by_hand = small("gmoe", max_epochs=1, b2=1.0).fit(X.iloc[train], y.iloc[train])
    expected = by_hand.evaluate(X.iloc[test], y.iloc[test])
    assert search.cv_results_["split0_test_neg_mae"][1] == -expected["mae"]
    assert search.cv_results_["split0_test_accuracy"][1] == expected["accuracy"]
    assert search.best_index_ == np.argmax(search.cv_results_["mean_test_neg_mae"])


# ---------------------------------------------------------------------------------- intervals
def _normal_quantiles(horizon):
    """``interval_quantiles_`` of a calibrated normal forecast: |error| / std is half-normal."""
    from scipy.stats import norm

    from sklearn_gmoe.uncertainty import LEVELS

    return np.repeat(norm.ppf(0.5 + 0.5 * np.minimum(LEVELS, 1 - 1e-9))[:, None], horizon, axis=1)


def test_interval_metrics_by_hand():
    # one forecast, horizon 1, two targets; uniform calibration: |error| / std uniform on [0, 2]
    from sklearn_gmoe.uncertainty import LEVELS

    quantiles = 2.0 * LEVELS[:, None]
    predicted = np.zeros((1, 1, 2))
    motion = np.array([[[0.5, 3.0]]])  # inside the 90 % interval (+-1.8), and 1.2 outside it
    std = np.ones((1, 1, 2))
    sums = step_sums(np.zeros((1, 1), int), predicted=predicted, motion=motion, std=std, quantiles=quantiles)
    metrics = table_i(sums, b1=1.0, b2=0.2)
    assert metrics["coverage"] == pytest.approx(0.5)
    # Winkler: width 3.6 each, plus 2 / 0.1 x 1.2 for the miss
    assert metrics["interval_score"] == pytest.approx((3.6 + 3.6 + 20 * 1.2) / 2)
    # CRPS from the 20 quantiles q_tau = sign(tau - 1/2) 2 |2 tau - 1| (a uniform on [-2, 2])
    taus = (np.arange(20) + 0.5) / 20
    q = 2 * (2 * taus - 1)

    def crps(y):
        r = y - q
        return 2 * np.mean(np.maximum(taus * r, (taus - 1) * r))

    assert metrics["crps"] == pytest.approx((crps(0.5) + crps(3.0)) / 2)


def test_a_calibrated_normal_forecast_covers_as_it_says_and_has_the_normals_crps():
    rng = np.random.default_rng(0)
    n, horizon, targets = 4000, 2, 3
    std = rng.uniform(0.5, 2.0, size=(n, horizon, targets))
    motion = rng.normal(size=std.shape) * std
    sums = step_sums(np.zeros((n, horizon), int), predicted=np.zeros_like(motion), motion=motion,
                     std=std, quantiles=_normal_quantiles(horizon))
    metrics = table_i(sums, b1=1.0, b2=0.2, per_step=True)
    # 24,000 draws: the standard error of a coverage of 0.9 is 0.002 a step
    np.testing.assert_allclose(metrics["coverage"], 0.9, atol=0.01)
    # the CRPS of a normal forecast of its own draws is std / sqrt(pi) on average (the 20
    # quantiles leave out the tails beyond 2.5 % and 97.5 %: 2 % less)
    np.testing.assert_allclose(metrics["crps"], std.mean() / np.sqrt(np.pi), rtol=0.04)
    # a forecast twice too confident covers less and scores worse
    narrow = table_i(step_sums(np.zeros((n, horizon), int), predicted=np.zeros_like(motion),
                               motion=motion, std=std / 2, quantiles=_normal_quantiles(horizon)),
                     b1=1.0, b2=0.2, per_step=True)
    assert np.all(narrow["coverage"] < 0.65) and np.all(narrow["interval_score"] > metrics["interval_score"])
    assert np.all(narrow["crps"] > metrics["crps"])


def test_evaluate_scores_the_intervals_of_predict_interval(recording, fitted):
    from sklearn_gmoe.metrics import INTERVAL_METRICS, neg_coverage_error_scorer

    X, y = recording
    metrics = fitted.evaluate(X, y, per_step=True)
    lower, upper = fitted.predict_interval(X, coverage=0.9)
    frames = np.arange(4, len(X) - 5)
    future = frames[:, None] + np.arange(1, 6)
    truth = X[fitted.target_names_].to_numpy()[future]
    inside = (truth >= lower[frames]) & (truth <= upper[frames])
    np.testing.assert_allclose(metrics["coverage"], inside.mean(axis=(0, 2)), atol=1e-3)
    assert neg_coverage_error_scorer(fitted, X, y) == pytest.approx(-abs(inside.mean() - 0.9), abs=1e-3)
    assert set(INTERVAL_METRICS) <= set(metrics)
