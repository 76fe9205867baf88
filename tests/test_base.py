"""ForecastNet, the estimators' shared contract: shapes, labels, targets, groups, determinism, scikit-learn integration, fit's control (interruption, warm start, classes), predict and evaluate."""

import pickle

import numpy as np
import pandas as pd
import pytest
import sklearn
from skorch.callbacks import Callback
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import GridSearchCV, GroupKFold, TimeSeriesSplit, cross_validate
from sklearn.pipeline import make_pipeline

from sklearn_gmoe.channels import PAPER_TARGETS
from sklearn_gmoe.preprocessing import BodyWeightNormalizer


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_outputs_have_the_documented_shapes(recording, kind, small):
    X, y = recording
    est = small(kind).fit(X, y)
    n = len(X)
    assert est.predict(X).shape == (n, 5, len(small.targets))
    proba = est.predict_proba(X)
    assert proba.shape == (n, len(est.classes_))
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=1e-5)
    steps = est.predict_action_proba(X)
    assert steps.shape == (n, 5, len(est.classes_))
    np.testing.assert_allclose(steps.sum(axis=2), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(steps[:, 0], proba)
    np.testing.assert_array_equal(est.predict_action(X), est.classes_[steps.argmax(-1)])
    assert list(est.target_names_) == small.targets
    assert list(est.feature_names_in_) == list(X.columns) and est.n_features_in_ == 144


def test_string_labels_and_the_none_class(recording, small):
    X, y = recording
    labels = y.replace({"standing": "None"})
    est = small("gmoe").fit(X, labels)
    assert "None" in est.classes_ and list(est.classes_) == sorted(set(labels))
    assert set(np.unique(est.predict_action(X))) <= set(est.classes_)


def test_targets_by_index_and_all_channels(recording, small):
    X, y = recording
    by_index = small("gmoe", targets=[X.columns.get_loc(c) for c in small.targets]).fit(X.to_numpy(), y)
    np.testing.assert_allclose(by_index.predict(X.to_numpy()), small("gmoe").fit(X, y).predict(X), rtol=1e-5)
    paper = small("gmoe", targets=None).fit(X, y)  # None: the paper's targets, by name
    assert list(paper.target_names_) == list(PAPER_TARGETS)
    assert paper.predict(X.iloc[:10]).shape == (10, 5, 78)
    unnamed = small("gmoe", targets=None).fit(X.to_numpy(), y)  # by position in the paper's order
    np.testing.assert_array_equal(unnamed.target_indices_, paper.target_indices_)
    # without any of the paper's channels: every channel
    other = small("gmoe", targets=None).fit(X.iloc[:, :7].rename(columns=lambda c: f"c_{c}"), y)
    assert other.predict(X.iloc[:10, :7].rename(columns=lambda c: f"c_{c}")).shape == (10, 5, 7)


def test_same_seed_same_results_other_seed_other_results(recording, small):
    X, y = recording
    first = small("gmoe").fit(X, y)
    again = small("gmoe").fit(X, y)
    np.testing.assert_array_equal(first.predict(X), again.predict(X))
    assert first.history_[:, "train_loss"] == again.history_[:, "train_loss"]
    other = small("gmoe", random_state=1).fit(X, y)
    assert not np.allclose(first.predict(X), other.predict(X))


def test_clone_get_set_params(fitted, small):
    params = fitted.get_params(deep=False)
    for name, value in small.gmoe.items():
        assert params[name] == value
    copy = clone(fitted)
    assert copy.get_params(deep=False)["expert_hidden"] == 8
    assert not hasattr(copy, "classes_")
    copy.set_params(b1=0.5, expert_hidden=12, optimizer__weight_decay=1e-4)
    assert copy.b1 == 0.5 and copy.expert_hidden == 12


def test_pickle_round_trip_predicts_the_same(recording, fitted):
    X, _ = recording
    restored = pickle.loads(pickle.dumps(fitted))
    np.testing.assert_array_equal(restored.predict(X), fitted.predict(X))
    np.testing.assert_array_equal(restored.predict_proba(X), fitted.predict_proba(X))


def test_pipeline_and_grid_search(recording, small):
    X, y = recording
    pipe = make_pipeline(BodyWeightNormalizer(mass=79.0), small("gmoe", max_epochs=1))
    search = GridSearchCV(
        pipe,
        {"gmoeregressorclassifier__b1": [0.5, 1.0], "gmoeregressorclassifier__expert_hidden": [4, 8]},
        cv=TimeSeriesSplit(2),
    ).fit(X, y)
    assert len(search.cv_results_["params"]) == 4
    # each candidate's score is its pipeline's next-action accuracy on each test fold
    train, test = next(TimeSeriesSplit(2).split(X))
    params = search.cv_results_["params"][0]
    by_hand = clone(pipe).set_params(**params).fit(X.iloc[train], y.iloc[train])
    assert search.cv_results_["split0_test_score"][0] == by_hand.score(X.iloc[test], y.iloc[test])
    assert search.predict_proba(X).shape == (len(X), len(np.unique(y)))
    # The forecast comes in the units of the final step's input: wrenches per body weight.
    j = small.targets.index("l_shoe_fz")
    assert np.abs(search.predict(X)[..., j]).max() < 5


def test_groups_make_each_recording_predicted_on_its_own(recording, fitted):
    X, _ = recording
    first, second = X.iloc[:400], X.iloc[400:700]
    both = pd.concat([first, second])
    groups = np.repeat(["a", "b"], [400, 300])
    np.testing.assert_allclose(fitted.predict(both, groups=groups)[400:], fitted.predict(second), rtol=1e-5)
    # without groups, the first frames of the second recording see the end of the first
    assert not np.allclose(fitted.predict(both)[400], fitted.predict(second)[0])


def _asks_for_groups(small):
    """A small GMoE that asks for ``groups`` in fit and score; its linear path's window fixed
    (the choice by recordings, which groups start, is not what the routing tests test)."""
    est = small("gmoe", max_epochs=1, linear_window=5)
    return est.set_fit_request(groups=True).set_score_request(groups=True)


def test_group_k_fold_over_recordings_through_metadata_routing(recording, small):
    X, y = recording
    groups = np.repeat([0, 1, 2], len(X) // 3)
    with sklearn.config_context(enable_metadata_routing=True):
        est = _asks_for_groups(small)
        result = cross_validate(est, X, y, cv=GroupKFold(3), params={"groups": groups},
                                return_estimator=True, return_indices=True)
    assert result["test_score"].shape == (3,)
    # each fold trained on two recordings and scored on the third, which it never saw
    for model, train, test, score in zip(result["estimator"], result["indices"]["train"],
                                         result["indices"]["test"], result["test_score"]):
        assert len(np.unique(groups[test])) == 1 and groups[test][0] not in groups[train]
        assert score == model.score(X.iloc[test], y.iloc[test])


def test_pipeline_scores_with_groups_through_metadata_routing(recording, small):
    X, y = recording
    groups = np.repeat([0, 1, 2], len(X) // 3)
    with sklearn.config_context(enable_metadata_routing=True):
        est = _asks_for_groups(small)
        pipe = make_pipeline(BodyWeightNormalizer(), est)
        result = cross_validate(pipe, X, y, cv=GroupKFold(3), params={"groups": groups},
                                return_estimator=True, return_indices=True)
    for model, test, score in zip(result["estimator"], result["indices"]["test"], result["test_score"]):
        assert score == model[-1].score(model[0].transform(X.iloc[test]), y.iloc[test])


def test_predict_before_fit_raises_not_fitted(recording, small):
    X, _ = recording
    with pytest.raises(NotFittedError):
        small("gmoe").predict(X)


class _InterruptAfter(Callback):
    """Raises KeyboardInterrupt (as Ctrl-C does) after ``n`` training batches."""

    def __init__(self, n):
        self.n = n

    def on_batch_end(self, net, training=False, **kwargs):
        if training:
            self.n -= 1
            if self.n == 0:
                raise KeyboardInterrupt


def test_an_interrupted_fit_keeps_the_best_weights_and_warns(recording, small):
    X, y = recording
    one_epoch = small("gmoe", max_epochs=1).fit(X, y)
    batches = one_epoch.history_[-1, "train_batch_count"]
    est = small("gmoe", max_epochs=3, callbacks=[("stop", _InterruptAfter(batches + 3))])
    with pytest.warns(UserWarning, match=r"interrupted after 1 complete epoch\(s\).*epoch 1"):
        est.fit(X, y)
    assert est.interrupted_ and len(est.history_) == 1 and est.best_epoch() == 1
    # the three updates of epoch 2 are undone: the network is that of one epoch
    np.testing.assert_array_equal(est.predict(X), one_epoch.predict(X))
    assert not one_epoch.interrupted_


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_partial_fit_says_to_use_warm_start(recording, kind, small):
    X, y = recording
    est = small(kind)
    assert not hasattr(est, "partial_fit")  # so that scikit-learn never calls it
    with pytest.raises(AttributeError, match="has no attribute 'partial_fit'") as error:
        est.partial_fit(X, y)
    assert "warm_start=True" in str(error.value.__cause__)


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_declared_classes_fix_the_outputs_whatever_fit_sees(recording, kind, small):
    X, y = recording
    actions = sorted(y.unique())
    part = y != actions[0]  # a fold that lacks one action
    est = small(kind, max_epochs=1, classes=actions).fit(X[part.to_numpy()], y[part])
    assert list(est.classes_) == actions
    assert est.predict_proba(X).shape == (len(X), len(actions))
    assert set(est.predict_action(X).ravel()) <= set(actions)
    with pytest.raises(ValueError, match=r"not in classes=.*\['jumping'\] \(first at row 3\)"):
        small(kind, classes=actions).fit(X.iloc[:50], y.iloc[:50].where(np.arange(50) != 3, "jumping"))


def test_warm_start_keeps_the_actions_and_standardization(recording, small):
    X, y = recording
    first = y != "walking"
    est = small("gmoe", max_epochs=1, warm_start=True).fit(X[first.to_numpy()], y[first])
    classes, mean = est.classes_.copy(), est.scaler_.mean_.copy()
    est.fit(X.iloc[:800][first.to_numpy()[:800]], y.iloc[:800][first.iloc[:800]])
    assert len(est.history_) == 2  # the second fit continued the first
    np.testing.assert_array_equal(est.classes_, classes)
    np.testing.assert_array_equal(est.scaler_.mean_, mean)
    with pytest.raises(ValueError, match=r"actions not in the network trained on.*'walking'"):
        est.fit(X, y)


def test_predict_returns_only_the_steps_and_targets_asked_for(recording, fitted):
    X, _ = recording
    full = fitted.predict(X)
    names = list(fitted.target_names_)
    part = fitted.predict(X, steps=[5, 1], targets=[names[2], names[0]])
    np.testing.assert_array_equal(part, full[:, [4, 0]][:, :, [2, 0]])
    np.testing.assert_array_equal(fitted.predict(X, targets=[1]), full[:, :, [1]])
    with pytest.raises(ValueError, match="steps must be horizon steps from 1 to 5"):
        fitted.predict(X, steps=[0])
    with pytest.raises(ValueError, match="'l_shoe_tz' is a column of X but not a forecast target"):
        fitted.predict(X, targets=["l_shoe_tz"])
    with pytest.raises(ValueError, match="targets names channels that are not in"):
        fitted.predict(X, targets=["no_such_channel"])


def test_evaluate_matches_a_hand_computed_accuracy_and_mae(recording, fitted, small):
    X, y = recording
    metrics = fitted.evaluate(X, y, per_step=True)
    assert metrics["accuracy"].shape == (5,)
    actions = fitted.predict_action(X)
    motion = fitted.predict(X)
    frames = np.arange(4, len(X) - 5)  # a full window behind, a full horizon ahead
    future = frames[:, None] + np.arange(1, 6)
    hand_accuracy = (actions[frames] == y.to_numpy()[future]).mean(axis=0)
    np.testing.assert_allclose(metrics["accuracy"], hand_accuracy)
    # the unit of every error: each target's standard deviation over all the frames of fit
    targets = X[small.targets].to_numpy()
    scale = targets.std(axis=0)
    np.testing.assert_allclose(fitted.error_scale_, scale)
    truth = targets[future]
    error = np.abs(motion[frames] - truth)
    hand_mae = (error / scale).mean(axis=(0, 2))
    np.testing.assert_allclose(metrics["mae"], hand_mae, rtol=1e-4)
    # per target, times the unit: the MAE in the units of X
    per_target = fitted.evaluate(X, y, per_target=True)["mae"]
    np.testing.assert_allclose(per_target * fitted.error_scale_, error.mean(axis=(0, 1)), rtol=1e-4)
    assert fitted.score(X, y) == pytest.approx(hand_accuracy[0])
    overall = fitted.evaluate(X, y)
    assert overall["accuracy"] == pytest.approx(hand_accuracy.mean())
    assert overall["total_loss"] == pytest.approx(overall["action_loss"] + 0.2 * overall["mse"], rel=1e-5)


def test_history_and_evaluate_name_each_loss_by_its_error(recording, fitted, small):
    X, y = recording
    # the default trains on the absolute error: its motion loss is the MAE of the batch
    row = fitted.history_[-1]
    assert "train_motion_mae" in row and "valid_motion_mae" in row and "train_motion_loss" not in row
    for batch in (batch for batch in row["batches"] if "train_mae" in batch):
        assert batch["train_motion_mae"] == pytest.approx(batch["train_mae"], rel=1e-6)
    paper = small("lstm", max_epochs=1).fit(X, y)  # the squared error
    assert "train_motion_mse" in paper.history_[-1] and "train_motion_mae" not in paper.history_[-1]
    # evaluate's motion loss is the squared error whatever the network trained on
    metrics = fitted.evaluate(X, y)
    assert "mse" in metrics and "motion_loss" not in metrics
    frames = np.arange(4, len(X) - 5)
    future = frames[:, None] + np.arange(1, 6)
    scale = X[small.targets].to_numpy().std(axis=0)
    errors = (fitted.predict(X)[frames] - X[small.targets].to_numpy()[future]) / scale
    assert metrics["mse"] == pytest.approx(np.square(errors).mean(), rel=1e-4)


def test_early_stopping_watches_the_motion_loss_by_its_name(recording, small):
    X, y = recording
    est = small("gmoe", monitor="valid_motion_mae", max_epochs=3).fit(X, y)
    assert est.best_epoch() == 1 + int(np.argmin(est.history_[:, "valid_motion_mae"]))
    with pytest.raises(ValueError, match="monitor='valid_motion_mse'.*'valid_motion_mae'"):
        small("gmoe", monitor="valid_motion_mse").fit(X, y)
    with pytest.raises(ValueError, match="monitor"):
        small("gmoe", monitor="valid_motion_loss").fit(X, y)  # the old name, ambiguous


def test_actions_unseen_in_fit_count_as_errors(recording, fitted):
    X, y = recording
    renamed = y.replace({"walking": "jumping"})
    with pytest.warns(UserWarning, match=r"not seen in fit: \['jumping'\]"):
        metrics = fitted.evaluate(X, renamed, per_step=True)
    reference = fitted.evaluate(X, y, per_step=True)
    frames = np.arange(4, len(X) - 5)
    future = frames[:, None] + np.arange(1, 6)
    walking = (y.to_numpy()[future] == "walking").mean(axis=0)
    correct_walking = ((fitted.predict_action(X)[frames] == "walking") & (y.to_numpy()[future] == "walking")).mean(axis=0)
    np.testing.assert_allclose(metrics["accuracy"], reference["accuracy"] - correct_walking)
    assert walking.min() > 0
    # the action loss is the cross-entropy over the frames of known actions only
    proba = fitted.predict_action_proba(X)[frames]
    truth = y.to_numpy()[future]
    known = truth != "walking"
    codes = np.searchsorted(fitted.classes_, np.where(known, truth, fitted.classes_[0]))
    picked = np.take_along_axis(proba, codes[..., None], axis=2)[..., 0]
    expected = [-np.log(picked[known[:, k], k]).mean() for k in range(5)]
    np.testing.assert_allclose(metrics["action_loss"], expected, rtol=1e-4)


def test_weight_penalties_enter_the_total_loss(recording, small):
    X, y = recording
    plain = small("gmoe", max_epochs=1).fit(X, y)
    penalized = small("gmoe", max_epochs=1, l1=1e-3, l2=1e-3).fit(X, y)
    metrics = penalized.evaluate(X, y)
    # the penalties of every weight matrix (not biases, not normalization scales)
    weights = [p.detach().double() for name, p in penalized.module_.named_parameters()
               if p.dim() >= 2 and name.rsplit(".", 1)[-1].startswith("weight")]
    penalty = 1e-3 * sum(float(w.abs().sum()) for w in weights) + 1e-3 * sum(float(w.square().sum()) for w in weights)
    assert penalty > 0.1
    assert metrics["total_loss"] == pytest.approx(
        metrics["action_loss"] + 0.2 * metrics["mse"] + penalty, rel=1e-5)
    plain_metrics = plain.evaluate(X, y)
    assert plain_metrics["total_loss"] == pytest.approx(
        plain_metrics["action_loss"] + 0.2 * plain_metrics["mse"], rel=1e-5
    )


# ------------------------------------------------------------------ the frame rate
def test_fit_records_the_frame_rate_of_the_time_index(fitted, recording):
    assert fitted.frame_rate is None
    assert fitted.frame_rate_ == 25.0  # make_recording's index, 0.04 s apart


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_the_frame_rate_parameter_wins_and_arrays_are_25_hz(recording, small, kind):
    X, y = recording
    part, labels = X.iloc[:300], y.iloc[:300]
    assert small(kind, max_epochs=1, frame_rate=50).fit(part, labels).frame_rate_ == 50.0
    assert small(kind, max_epochs=1, targets=[0, 1]).fit(
        part.to_numpy(), labels.to_numpy()).frame_rate_ == 25.0
    assert small(kind, max_epochs=1).fit(part.iloc[::4], labels.iloc[::4]).frame_rate_ == 6.25


def test_another_frame_rate_at_prediction_is_warned_once_per_call(fitted, recording):
    import warnings

    X, y = recording
    slow = X.iloc[::4]
    message = (r"X is sampled at 6.25 Hz, the model was trained at 25 Hz: resample it "
               r"\(load_recording\(path, fs=25\)\)")
    for method in ("predict", "predict_proba", "predict_action_proba", "predict_action"):
        with pytest.warns(UserWarning, match=message) as record:
            getattr(fitted, method)(slow)
        assert len([w for w in record if "sampled at" in str(w.message)]) == 1, method
    with pytest.warns(UserWarning, match=message):
        fitted.evaluate(slow, y.iloc[::4])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fitted.predict(X)  # the same rate
        jittered = X.set_axis(X.index * 1.04)  # 4 % off: within the tolerance
        fitted.predict(jittered)
        fitted.predict(X.reset_index(drop=True))  # a RangeIndex: nothing to compare
        fitted.predict(X.iloc[::4].reset_index(drop=True))
        fitted.predict(X.iloc[:50])  # a slice keeps the rate


def test_arrays_are_never_checked_for_their_rate(recording, small):
    import warnings

    X, y = recording
    est = small("gmoe", max_epochs=1, targets=[0, 1]).fit(X.to_numpy()[:300], y.to_numpy()[:300])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est.predict(X.to_numpy()[::4])
    # A model without frame_rate_ (saved before it) reads as 25 Hz.
    del est.frame_rate_
    with pytest.warns(UserWarning, match="the model was trained at 25 Hz"):
        est.predict(pd.DataFrame(X.to_numpy()[::4], index=X.index[::4]))


def test_recordings_one_after_the_other_keep_their_rate(fitted, recording):
    """Each recording's index starting again at 0 (with groups), or a frame repeated, is no
    error at fit or prediction: the rate is that of the steps forward."""
    import warnings

    X, y = recording
    two = pd.concat([X.iloc[:100], X.iloc[:100]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fitted.predict(two, groups=np.repeat([0, 1], 100))
        fitted.predict(X.iloc[[0] * fitted.window])  # one frame, repeated
    with pytest.warns(UserWarning, match="sampled at 6.25 Hz"):
        fitted.predict(pd.concat([X.iloc[:400:4], X.iloc[:400:4]]), groups=np.repeat([0, 1], 100))


def test_evaluate_reports_errors_in_one_unit_whatever_the_model_standardizes_by(recording, small):
    # A floor under the standardization's scales, another validation part or the wrenches
    # divided by the body weight change the model's own units, not those of its errors.
    X, y = recording
    targets = X[small.targets].to_numpy()
    for params in ({"scale_floor": 0.0, "validation_fraction": 0.2},
                   {"scale_floor": 50.0, "validation_fraction": 0.4}, {"body_mass": 75.0}):
        model = small("gmoe", **params).fit(X, y)
        assert not np.allclose(model.scaler_.scale_[model.target_indices_], targets.std(axis=0))
        motion = model.predict(X)
        frames = np.arange(4, len(X) - 5)
        error = np.abs(motion[frames] - targets[frames[:, None] + np.arange(1, 6)])
        expected = (error / targets.std(axis=0)).mean()
        assert model.evaluate(X, y)["mae"] == pytest.approx(expected, rel=1e-4)
