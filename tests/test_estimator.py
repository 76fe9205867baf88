"""The estimators' contract: shapes, units, groups, determinism, sklearn integration, errors."""

import pickle
import warnings

import numpy as np
import pandas as pd
import pytest
import sklearn
import torch
from skorch.callbacks import Callback
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import GridSearchCV, GroupKFold, TimeSeriesSplit, cross_validate
from sklearn.pipeline import make_pipeline
from sklearn.utils.estimator_checks import check_estimator

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.channels import PAPER_TARGETS, WRENCHES
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.metrics import SCORERS, accuracy_scorer, neg_mae_scorer, neg_total_loss_scorer
from sklearn_gmoe.preprocessing import BodyWeightNormalizer

TARGETS = ["jRightKnee_roty_val", "jLeftHip_roty_val", "l_shoe_fz", "r_shoe_fz"]
SMALL = dict(window=5, horizon=5, targets=TARGETS, max_epochs=2, random_state=0)
SMALL_GMOE = dict(SMALL, gate_hidden=(16,), expert_hidden=8)
SMALL_LSTM = dict(SMALL, action_hidden=(16, 8), motion_hidden=(16, 8))


@pytest.fixture(scope="module")
def recording():
    return make_recording(duration=60.0, random_state=0)


@pytest.fixture(scope="module")
def fitted(recording):
    X, y = recording
    return GMoERegressorClassifier(**SMALL_GMOE).fit(X, y)


def small(kind, **kwargs):
    if kind == "gmoe":
        return GMoERegressorClassifier(**{**SMALL_GMOE, **kwargs})
    return LSTMRegressorClassifier(**{**SMALL_LSTM, **kwargs})


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_outputs_have_the_documented_shapes(recording, kind):
    X, y = recording
    est = small(kind).fit(X, y)
    n = len(X)
    assert est.predict(X).shape == (n, 5, len(TARGETS))
    proba = est.predict_proba(X)
    assert proba.shape == (n, len(est.classes_))
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=1e-5)
    steps = est.predict_action_proba(X)
    assert steps.shape == (n, 5, len(est.classes_))
    np.testing.assert_allclose(steps.sum(axis=2), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(steps[:, 0], proba)
    np.testing.assert_array_equal(est.predict_action(X), est.classes_[steps.argmax(-1)])
    assert list(est.target_names_) == TARGETS
    assert list(est.feature_names_in_) == list(X.columns) and est.n_features_in_ == 144


def test_string_labels_and_the_none_class(recording):
    X, y = recording
    labels = y.replace({"standing": "None"})
    est = small("gmoe").fit(X, labels)
    assert "None" in est.classes_ and list(est.classes_) == sorted(set(labels))
    assert set(np.unique(est.predict_action(X))) <= set(est.classes_)


def test_targets_by_index_and_all_channels(recording):
    X, y = recording
    by_index = small("gmoe", targets=[X.columns.get_loc(c) for c in TARGETS]).fit(X.to_numpy(), y)
    np.testing.assert_allclose(by_index.predict(X.to_numpy()), small("gmoe").fit(X, y).predict(X), rtol=1e-5)
    paper = small("gmoe", targets=None).fit(X, y)  # None: the paper's targets, by name
    assert list(paper.target_names_) == list(PAPER_TARGETS)
    assert paper.predict(X.iloc[:10]).shape == (10, 5, 78)
    unnamed = small("gmoe", targets=None).fit(X.to_numpy(), y)  # by position in the paper's order
    np.testing.assert_array_equal(unnamed.target_indices_, paper.target_indices_)
    # without any of the paper's channels: every channel
    other = small("gmoe", targets=None).fit(X.iloc[:, :7].rename(columns=lambda c: f"c_{c}"), y)
    assert other.predict(X.iloc[:10, :7].rename(columns=lambda c: f"c_{c}")).shape == (10, 5, 7)


def test_forecast_is_in_the_units_of_x(recording):
    # Standardization makes the network blind to a channel's scale: scaling a target channel
    # by 10 and shifting it must scale and shift its forecast the same way, and nothing else.
    X, y = recording
    base = small("gmoe").fit(X, y).predict(X)
    X2 = X.copy()
    X2["l_shoe_fz"] = 10 * X2["l_shoe_fz"] + 3.0
    scaled = small("gmoe").fit(X2, y).predict(X2)
    j = TARGETS.index("l_shoe_fz")
    np.testing.assert_allclose(scaled[..., j], 10 * base[..., j] + 3.0, rtol=1e-4, atol=1e-3)
    others = [i for i in range(len(TARGETS)) if i != j]
    np.testing.assert_allclose(scaled[..., others], base[..., others], rtol=1e-4, atol=1e-5)


def test_body_mass_normalizes_inside_and_forecasts_in_newtons(recording):
    X, y = recording
    inside = small("gmoe", body_mass=70.0).fit(X, y)
    weight = 70.0 * 9.81
    normalized = BodyWeightNormalizer(mass=70.0).fit_transform(X)
    outside = small("gmoe").fit(normalized, y)  # the same network, on wrenches per body weight
    wrench = np.isin(TARGETS, WRENCHES)
    forecast, per_weight = inside.predict(X), outside.predict(normalized)
    np.testing.assert_allclose(forecast[..., wrench], per_weight[..., wrench] * weight, rtol=1e-12)
    np.testing.assert_array_equal(forecast[..., ~wrench], per_weight[..., ~wrench])
    assert inside.evaluate(X, y) == outside.evaluate(normalized, y)


def test_a_body_mass_channel_serves_several_subjects(recording):
    X, y = recording
    # Subject B is subject A, 20 % heavier: the same motion, shoe wrenches 20 % larger.
    a = X.assign(body_mass=70.0)
    b = a.assign(body_mass=84.0)
    b[list(WRENCHES)] *= 1.2
    both = pd.concat([a, b], ignore_index=True)
    labels = pd.concat([y, y], ignore_index=True)
    est = small("gmoe", body_mass="body_mass").fit(both, labels, groups=np.repeat([0, 1], len(X)))
    assert "body_mass" not in est.target_names_
    wrench = np.isin(TARGETS, WRENCHES)
    on_a, on_b = est.predict(a), est.predict(b)
    np.testing.assert_allclose(on_b[..., wrench], 1.2 * on_a[..., wrench], rtol=1e-9)
    np.testing.assert_allclose(on_b[..., ~wrench], on_a[..., ~wrench], rtol=1e-9)
    # the mass is a unit, not an input: the network sees the same frames for A and B
    np.testing.assert_allclose(est.units_.to_inputs(b.to_numpy())[0], est.units_.to_inputs(a.to_numpy())[0], atol=1e-6)
    with pytest.raises(ValueError, match="body-mass channel 'body_mass' has 0.0 at row 3"):
        est.predict(a.assign(body_mass=np.where(np.arange(len(a)) == 3, 0.0, 70.0)))
    with pytest.raises(ValueError, match="targets include the body-mass channel"):
        small("gmoe", body_mass="body_mass", targets=["l_shoe_fz", "body_mass"]).fit(a, y)
    with pytest.raises(ValueError, match="no channel names"):
        small("gmoe", body_mass="body_mass", targets=[0]).fit(a.to_numpy(), y)


def test_same_seed_same_results_other_seed_other_results(recording):
    X, y = recording
    first = small("gmoe").fit(X, y)
    again = small("gmoe").fit(X, y)
    np.testing.assert_array_equal(first.predict(X), again.predict(X))
    assert first.history_[:, "train_loss"] == again.history_[:, "train_loss"]
    other = small("gmoe", random_state=1).fit(X, y)
    assert not np.allclose(first.predict(X), other.predict(X))


def test_clone_get_set_params(fitted):
    params = fitted.get_params(deep=False)
    for name, value in SMALL_GMOE.items():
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


def test_pipeline_and_grid_search(recording):
    X, y = recording
    pipe = make_pipeline(BodyWeightNormalizer(mass=79.0), small("gmoe", max_epochs=1))
    search = GridSearchCV(
        pipe,
        {"gmoeregressorclassifier__b1": [0.5, 1.0], "gmoeregressorclassifier__expert_hidden": [4, 8]},
        cv=TimeSeriesSplit(2),
    ).fit(X, y)
    assert len(search.cv_results_["params"]) == 4
    assert np.all(np.isfinite(search.cv_results_["mean_test_score"]))
    assert search.predict_proba(X).shape == (len(X), len(np.unique(y)))
    # The forecast comes in the units of the final step's input: wrenches per body weight.
    j = TARGETS.index("l_shoe_fz")
    assert np.abs(search.predict(X)[..., j]).max() < 5


def test_multi_metric_search_with_the_papers_scorers(recording):
    X, y = recording
    # two splits in time whose test parts hold only actions seen in training
    cv = [(np.arange(0, 1000), np.arange(1000, 1500)), (np.arange(0, 1200), np.arange(1200, 1500))]
    search = GridSearchCV(small("gmoe", max_epochs=1), {"b2": [0.1, 1.0]}, cv=cv, scoring=SCORERS, refit="neg_mae")
    search.fit(X, y)
    assert np.all(np.isfinite(search.cv_results_["mean_test_neg_mae"]))
    best = np.argmax(search.cv_results_["mean_test_neg_mae"])
    assert search.best_index_ == best
    assert set(search.cv_results_) >= {"mean_test_accuracy", "mean_test_neg_total_loss"}


def test_scorers_are_the_evaluate_metrics(recording, fitted):
    X, y = recording
    metrics = fitted.evaluate(X, y)
    assert accuracy_scorer(fitted, X, y) == metrics["accuracy"]
    assert neg_mae_scorer(fitted, X, y) == -metrics["mae"]
    assert neg_total_loss_scorer(fitted, X, y) == -metrics["total_loss"]
    pipe = make_pipeline(BodyWeightNormalizer(), small("gmoe", max_epochs=1)).fit(X, y)
    Xt = pipe[0].transform(X)
    assert accuracy_scorer(pipe, X, y) == pipe[-1].evaluate(Xt, y)["accuracy"]


def test_evaluate_matches_a_hand_computed_accuracy_and_mae(recording, fitted):
    X, y = recording
    metrics = fitted.evaluate(X, y, per_step=True)
    assert metrics["accuracy"].shape == (5,)
    actions = fitted.predict_action(X)
    motion = fitted.predict(X)
    frames = np.arange(4, len(X) - 5)  # a full window behind, a full horizon ahead
    future = frames[:, None] + np.arange(1, 6)
    hand_accuracy = (actions[frames] == y.to_numpy()[future]).mean(axis=0)
    np.testing.assert_allclose(metrics["accuracy"], hand_accuracy)
    scale = fitted.scaler_.scale_[fitted.target_indices_]
    truth = X[TARGETS].to_numpy()[future]
    hand_mae = (np.abs(motion[frames] - truth) / scale).mean(axis=(0, 2))
    np.testing.assert_allclose(metrics["mae"], hand_mae, rtol=1e-4)
    assert fitted.score(X, y) == pytest.approx(hand_accuracy[0])
    overall = fitted.evaluate(X, y)
    assert overall["accuracy"] == pytest.approx(hand_accuracy.mean())
    assert overall["total_loss"] == pytest.approx(overall["action_loss"] + 0.2 * overall["motion_loss"], rel=1e-5)


class _DatasetSizes(Callback):
    def on_train_begin(self, net, **kwargs):
        self.sizes = None

    def on_epoch_begin(self, net, dataset_train=None, dataset_valid=None, **kwargs):
        self.sizes = (len(dataset_train), len(dataset_valid))


def test_training_windows_stay_inside_recordings_and_before_validation(recording):
    X, y = recording
    X, y = X.iloc[:1000], y.iloc[:1000]
    groups = np.repeat([0, 1], [300, 700])
    sizes = _DatasetSizes()
    small("gmoe", max_epochs=1, callbacks=[("sizes", sizes)]).fit(X, y, groups=groups)
    # validation = last 200 frames; window 5 and horizon 5 need 9 frames beyond each start
    assert sizes.sizes == ((300 - 9) + (500 - 9), 200 - 9)


class _FirstBatches(Callback):
    def initialize(self):
        self.batches = []
        return self

    def on_batch_begin(self, net, batch=None, training=False, **kwargs):
        if training and len(self.batches) < len(net.history_):
            self.batches.append(batch[0].clone())


def test_mini_batches_are_shuffled_every_epoch(recording):
    X, y = recording
    first = _FirstBatches()
    est = small("gmoe", callbacks=[("first", first)]).fit(X, y)
    in_order = est.scaler_.transform(X.to_numpy()[:36]).astype(np.float32)
    assert not np.allclose(first.batches[0].numpy()[:, -1], in_order[4:36])
    assert not np.allclose(first.batches[0], first.batches[1])


def test_groups_make_each_recording_predicted_on_its_own(recording, fitted):
    X, _ = recording
    first, second = X.iloc[:400], X.iloc[400:700]
    both = pd.concat([first, second])
    groups = np.repeat(["a", "b"], [400, 300])
    np.testing.assert_allclose(fitted.predict(both, groups=groups)[400:], fitted.predict(second), rtol=1e-5)
    # without groups, the first frames of the second recording see the end of the first
    assert not np.allclose(fitted.predict(both)[400], fitted.predict(second)[0])


def test_group_k_fold_over_recordings_through_metadata_routing(recording):
    X, y = recording
    groups = np.repeat([0, 1, 2], len(X) // 3)
    with sklearn.config_context(enable_metadata_routing=True):
        est = small("gmoe", max_epochs=1).set_fit_request(groups=True).set_score_request(groups=True)
        result = cross_validate(est, X, y, cv=GroupKFold(3), params={"groups": groups})
    assert result["test_score"].shape == (3,)
    assert np.all((result["test_score"] >= 0) & (result["test_score"] <= 1))


def test_pipeline_scores_with_groups_through_metadata_routing(recording):
    X, y = recording
    groups = np.repeat([0, 1, 2], len(X) // 3)
    with sklearn.config_context(enable_metadata_routing=True):
        est = small("gmoe", max_epochs=1).set_fit_request(groups=True).set_score_request(groups=True)
        pipe = make_pipeline(BodyWeightNormalizer(), est)
        result = cross_validate(pipe, X, y, cv=GroupKFold(3), params={"groups": groups})
    assert np.all(np.isfinite(result["test_score"]))


def test_history_records_the_papers_curves_and_the_learning_rate_decay(recording):
    X, y = recording
    est = small("gmoe", max_epochs=6, validation_fraction=0.0).fit(X, y)
    assert len(est.history_) == 6
    for key in ["train_loss", "train_action_loss", "train_motion_loss", "train_accuracy", "train_mae"]:
        assert all(np.isfinite(est.history_[:, key]))
    np.testing.assert_allclose(est.history_[:, "event_lr"], [est.lr] * 5 + [0.9 * est.lr])


def test_early_stopping_keeps_the_best_validation_weights(recording):
    X, y = recording
    # the paper's training (one rate, MSE, total loss watched): evaluate's total loss is its loss
    est = small("gmoe", max_epochs=8, patience=2, lr=0.05, gate_lr=None, monitor="valid_loss",
                tol=0.01, motion_loss="mse").fit(X, y)
    cut = round(len(X) * 0.8)
    # "best" as Keras and skorch mean it: the last epoch that improved by at least 0.01
    best = dict(est.callbacks_)["early_stopping"].best_epoch_
    assert len(est.history_) < 8 or best < 8
    expected = est.history_[best - 1, "valid_loss"]
    assert est.evaluate(X.iloc[cut:], y.iloc[cut:])["total_loss"] == pytest.approx(expected, rel=1e-4)
    assert {"valid_action_loss", "valid_accuracy", "valid_mae"} <= set(est.history_[-1])


def test_weight_penalties_enter_the_total_loss(recording):
    X, y = recording
    plain = small("gmoe", max_epochs=1).fit(X, y)
    penalized = small("gmoe", max_epochs=1, l1=1e-3, l2=1e-3).fit(X, y)
    metrics = penalized.evaluate(X, y)
    assert metrics["total_loss"] > metrics["action_loss"] + 0.2 * metrics["motion_loss"]
    plain_metrics = plain.evaluate(X, y)
    assert plain_metrics["total_loss"] == pytest.approx(
        plain_metrics["action_loss"] + 0.2 * plain_metrics["motion_loss"], rel=1e-5
    )


def test_experts_per_action_multiplies_the_experts(recording):
    X, y = recording
    one = small("gmoe", max_epochs=1).fit(X, y)
    two = small("gmoe", max_epochs=1, experts_per_action=2).fit(X, y)
    assert two.module_.n_experts == 2 * one.module_.n_experts == 2 * len(one.classes_)
    np.testing.assert_allclose(two.predict_proba(X).sum(axis=1), 1.0, rtol=1e-5)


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
    assert np.all(np.isfinite(metrics["action_loss"])) and walking.min() > 0


def test_predict_before_fit_raises_not_fitted(recording):
    X, _ = recording
    with pytest.raises(NotFittedError):
        small("gmoe").predict(X)


@pytest.mark.parametrize(
    "params, match",
    [
        ({"window": 0}, "window"),
        ({"horizon": 0}, "horizon"),
        ({"b1": -1.0}, "b1"),
        ({"b2": -0.1}, "b2"),
        ({"validation_fraction": 1.0}, "validation_fraction"),
        ({"targets": ["no_such_channel"]}, r"not in the columns of X: \['no_such_channel'\]"),
    ],
)
def test_invalid_hyperparameters_are_named(recording, params, match):
    X, y = recording
    with pytest.raises(ValueError, match=match):
        small("gmoe", **params).fit(X.iloc[:200], y.iloc[:200])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_frames_name_the_channel_and_row(recording, bad):
    X, y = recording
    X = X.copy()
    X.iloc[17, 3] = bad
    with pytest.raises(ValueError, match=rf"channel '{X.columns[3]}' at row 17"):
        small("gmoe").fit(X, y)


def test_bad_labels_and_lengths_are_explained(recording):
    X, y = recording
    with pytest.raises(ValueError, match="y has 99 labels but X has 100 frames"):
        small("gmoe").fit(X.iloc[:100], y.iloc[:99])
    labels = y.iloc[:200].astype(object).copy()
    labels.iloc[7] = np.nan
    with pytest.raises(ValueError, match="missing label at row 7.*keep_default_na"):
        small("gmoe").fit(X.iloc[:200], labels)
    with pytest.raises(ValueError, match="at least window \\+ horizon = 10 frames"):
        small("gmoe", validation_fraction=0.0).fit(X.iloc[:8], y.iloc[:8])


def test_non_numeric_channels_are_named(recording):
    X, y = recording
    X = X.iloc[:200].copy()
    X["label"] = y.iloc[:200]
    with pytest.raises(ValueError, match=r"non-numeric channels \['label'\]"):
        small("gmoe").fit(X, y.iloc[:200])


def test_missing_or_reordered_channels_at_predict(recording, fitted):
    X, _ = recording
    with pytest.raises(ValueError, match=r"missing \['l_shoe_fz'\]"):
        fitted.predict(X.drop(columns="l_shoe_fz"))
    with pytest.raises(ValueError, match="another order.*column 0 is 'r_shoe_tz'"):
        fitted.predict(X[X.columns[::-1]])
    with pytest.raises(ValueError, match="X has 143 features, but GMoERegressorClassifier is expecting 144 features"):
        fitted.predict(X.to_numpy()[:, :-1])


def test_paper_gmoe_is_the_papers_network():
    from sklearn_gmoe import PAPER_GMOE
    from sklearn_gmoe.channels import PAPER_TARGETS

    X, y = make_recording(duration=20.0, random_state=1)
    assert y.nunique() == 4
    est = GMoERegressorClassifier(**PAPER_GMOE, targets=PAPER_TARGETS)
    est.set_params(max_epochs=1, validation_fraction=0.0, random_state=0).fit(X, y)
    assert est.n_parameters_ == 2_212_604
    assert not est.module_.residual and est.module_.linear is None
    assert (est.window, est.lr, est.monitor, est.motion_loss) == (5, 1e-3, "valid_loss", "mse")


def test_the_linear_path_is_a_ridge_regression_of_the_change(recording):
    from sklearn.linear_model import Ridge

    from sklearn_gmoe.linear import ridge_features

    X, y = recording
    est = small("gmoe", window=3, max_epochs=1).fit(X, y)
    assert est.linear_alpha_ in est.alphas
    Z = est.units_.to_inputs(X.to_numpy())[0].astype(np.float64)
    targets = est.target_indices_
    train_end = round(len(X) * 0.8)
    t = np.arange(2, train_end - 5)  # training frames with a full window and horizon
    windows = Z[t[:, None] + np.arange(-2, 1)]
    change = Z[t[:, None] + np.arange(1, 6)][:, :, targets] - Z[t][:, None, targets]
    ridge = Ridge(alpha=est.linear_alpha_).fit(ridge_features(windows, targets), change.reshape(len(t), -1))
    linear = est.module_.linear
    with torch.no_grad():
        path = linear(torch.as_tensor(windows.reshape(len(t), -1), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(path, ridge.predict(ridge_features(windows, targets)), rtol=1e-3, atol=1e-4)
    assert not linear.weight.requires_grad  # fixed while the experts train


def test_the_linear_gate_is_a_logistic_regression_of_the_actions(recording):
    from sklearn.linear_model import LogisticRegression

    X, y = recording
    # One horizon step, so that the gate's linear path is one scikit-learn LogisticRegression.
    est = small("gmoe", window=2, horizon=1, Cs=(0.01,), max_epochs=1, validation_fraction=0.0,
                experts_per_action=2).fit(X, y)
    np.testing.assert_array_equal(est.gate_C_, [0.01])
    Z = est.units_.to_inputs(X.to_numpy())[0].astype(np.float64)
    t = np.arange(1, len(X) - 1)  # frames with a full window and horizon
    windows = Z[t[:, None] + np.arange(-1, 1)].reshape(len(t), -1)
    codes = np.searchsorted(est.classes_, np.asarray(y)[t + 1])
    logistic = LogisticRegression(C=0.01, max_iter=1000, tol=1e-8).fit(windows, codes)
    gate = est.module_.linear_gate
    with torch.no_grad():
        logits = gate(torch.as_tensor(windows, dtype=torch.float32)).numpy().astype(np.float64)
    # Both experts of an action carry its logit: summed, their weights are its probability.
    np.testing.assert_array_equal(logits[:, 0::2], logits[:, 1::2])
    proba = np.exp(logits[:, 0::2]) / np.exp(logits[:, 0::2]).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(proba, logistic.predict_proba(windows), atol=1e-3)
    assert not gate.weight.requires_grad  # fixed while the gate's dense layers train


def test_the_linear_gate_penalty_is_chosen_on_validation(recording):
    from sklearn_gmoe.linear import fit_logistic

    X, y = recording
    est = small("gmoe", Cs=(1e-4, 0.1), max_epochs=1).fit(X, y)
    # The weaker penalty forecasts the actions of this recording far better at every step (as
    # the fit shows on its validation part): an all-but-flat gate is never chosen.
    np.testing.assert_array_equal(est.gate_C_, [0.1] * est.horizon)
    features = torch.randn(50, 3)
    codes = torch.zeros(50, 2, dtype=torch.int64)
    _, _, C = fit_logistic((features, codes), None, 2, (10.0, 0.1, 1.0))
    np.testing.assert_array_equal(C, [1.0, 1.0])  # without validation, the middle one


def test_each_step_of_the_linear_gate_has_its_own_penalty():
    from sklearn_gmoe.linear import fit_logistic

    # Step 0's action follows the first feature, step 1's is noise: on validation, step 0 wants
    # the weak penalty, step 1 the strong one (its best gate is the class prior).
    generator = torch.Generator().manual_seed(0)
    # 30 features for 100 training samples: the weak penalty fits step 1's noise.
    features = torch.randn(400, 30, generator=generator)
    codes = torch.stack([(features[:, 0] > 0).long(), torch.randint(0, 2, (400,), generator=generator)], 1)
    train, valid = (features[:100], codes[:100]), (features[100:], codes[100:])
    coef, intercept, C = fit_logistic(train, valid, 2, (1e-4, 10.0))
    np.testing.assert_array_equal(C, [10.0, 1e-4])
    assert abs(coef[1, 0] - coef[0, 0]) > 1.0  # step 0: a steep boundary on the first feature
    assert float(coef[2:].abs().max()) < 1e-2  # step 1: all but flat


def test_linear_path_needs_the_residual(recording):
    X, y = recording
    with pytest.raises(ValueError, match="residual=True"):
        small("gmoe", residual=False).fit(X, y)


def test_the_gate_learns_at_its_own_rate(recording):
    X, y = recording
    est = small("gmoe", max_epochs=1, lr=1e-4, gate_lr=1e-3).fit(X, y)
    groups = est.optimizer_.param_groups
    gate = {id(p) for p in est.module_.gate.parameters()}
    assert [g["lr"] for g in groups] == [1e-4, 1e-3]
    assert {id(p) for p in groups[1]["params"]} == gate
    assert not gate & {id(p) for p in groups[0]["params"]}
    one_rate = small("gmoe", max_epochs=1, lr=1e-4, gate_lr=None).fit(X, y)
    assert [g["lr"] for g in one_rate.optimizer_.param_groups] == [1e-4]


def test_experts_that_never_help_are_switched_off(recording):
    X, y = recording
    # Steps far too large: every epoch's experts forecast worse than the linear path alone.
    est = small("gmoe", window=3, max_epochs=3, lr=10.0).fit(X, y)
    stopping = dict(est.callbacks_)["early_stopping"]
    assert stopping.experts_off_.all() and len(stopping.experts_off_) == est.horizon
    assert min(est.history_[:, "valid_mae"]) > stopping.start_score_
    head = est.module_.expert_head
    assert torch.all(head.weight == 0) and torch.all(head.bias == 0)
    # The forecast is then the last frame plus the linear path, whatever the gate says.
    Z = torch.as_tensor(est.units_.to_inputs(X.to_numpy())[0])
    window = Z[100:103][None]
    with torch.no_grad():
        expected = est.module_.shared_forecast(window)[0].numpy()
    np.testing.assert_allclose(est.units_.to_units(expected), est.predict(X)[102], rtol=1e-5, atol=1e-5)


def test_experts_that_help_are_kept(recording):
    X, y = recording
    # A setting in which the experts do help on this short recording (with the gate's linear
    # path they do at only two of the five steps).
    est = small("gmoe", window=3, max_epochs=3, lr=1e-3, linear_gate=None).fit(X, y)
    stopping = dict(est.callbacks_)["early_stopping"]
    assert min(est.history_[:, "valid_mae"]) < stopping.start_score_
    assert not stopping.experts_off_.all() and torch.any(est.module_.expert_head.weight != 0)
    # Where the experts stay on, they beat the shared part on validation; elsewhere they are 0.
    head = est.module_.expert_head.weight.detach().reshape(*est.module_.expert_head.weight.shape[:2],
                                                           est.horizon, -1)
    off = torch.as_tensor(stopping.experts_off_)
    assert torch.all(head[:, :, off] == 0) and torch.any(head[:, :, ~off] != 0)


def test_no_training_batch_holds_a_single_window():
    from sklearn_gmoe.windows import NoSingletonBatches

    for n in range(1, 100):
        batches = list(NoSingletonBatches(range(n), 32))
        assert min(len(b) for b in batches) >= 2, n
        assert len(batches) == -(-n // 32)
        if n > 1:  # every window once
            assert sorted(i for b in batches for i in b) == list(range(n))


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
@pytest.mark.parametrize("n_windows", [1, 33, 65])
def test_fit_works_when_the_last_batch_would_hold_one_window(recording, kind, n_windows):
    X, y = recording
    # window 5 and horizon 5: a recording of n frames has n - 9 full windows
    n = n_windows + 9
    est = small(kind, max_epochs=1, validation_fraction=0.0, batch_size=32).fit(X.iloc[:n], y.iloc[:n])
    assert np.isfinite(est.history_[-1, "train_loss"])
    assert np.isfinite(est.predict(X.iloc[:n])).all()


class _InterruptAfter(Callback):
    """Raises KeyboardInterrupt (as Ctrl-C does) after ``n`` training batches."""

    def __init__(self, n):
        self.n = n

    def on_batch_end(self, net, training=False, **kwargs):
        if training:
            self.n -= 1
            if self.n == 0:
                raise KeyboardInterrupt


def test_an_interrupted_fit_keeps_the_best_weights_and_warns(recording):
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
def test_early_stopping_is_no_interruption(recording, kind):
    # skorch's early stopping ends training by raising KeyboardInterrupt, as Ctrl-C does
    X, y = recording
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "Training interrupted" warning
        est = small(kind, max_epochs=30, patience=1, tol=10.0).fit(X, y)
    assert len(est.history_) == 2 and not est.interrupted_  # stopped by the patience of 1


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_partial_fit_says_to_use_warm_start(recording, kind):
    X, y = recording
    est = small(kind)
    assert not hasattr(est, "partial_fit")  # so that scikit-learn never calls it
    with pytest.raises(AttributeError, match="has no attribute 'partial_fit'") as error:
        est.partial_fit(X, y)
    assert "warm_start=True" in str(error.value.__cause__)


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_declared_classes_fix_the_outputs_whatever_fit_sees(recording, kind):
    X, y = recording
    actions = sorted(y.unique())
    part = y != actions[0]  # a fold that lacks one action
    est = small(kind, max_epochs=1, classes=actions).fit(X[part.to_numpy()], y[part])
    assert list(est.classes_) == actions
    assert est.predict_proba(X).shape == (len(X), len(actions))
    assert set(est.predict_action(X).ravel()) <= set(actions)
    with pytest.raises(ValueError, match=r"not in classes=.*\['jumping'\] \(first at row 3\)"):
        small(kind, classes=actions).fit(X.iloc[:50], y.iloc[:50].where(np.arange(50) != 3, "jumping"))


def test_warm_start_keeps_the_actions_and_standardization(recording):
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


def test_duplicate_channel_names_are_an_error(recording):
    X, y = recording
    twice = X.rename(columns={X.columns[1]: X.columns[0]})
    with pytest.raises(ValueError, match=rf"duplicate channel names \['{X.columns[0]}'\]"):
        small("gmoe").fit(twice, y)


def test_scorers_take_groups_directly_and_through_metadata_routing(recording, fitted):
    X, y = recording
    groups = np.repeat([0, 1], [len(X) // 2, len(X) - len(X) // 2])
    for name, scorer in SCORERS.items():
        metric = {"accuracy": "accuracy", "neg_mae": "mae", "neg_total_loss": "total_loss"}[name]
        sign = 1 if name == "accuracy" else -1
        assert scorer(fitted, X, y, groups=groups) == sign * fitted.evaluate(X, y, groups=groups)[metric]
    # the windows across the boundary are left out: not the score of one recording
    assert neg_mae_scorer(fitted, X, y, groups=groups) != neg_mae_scorer(fitted, X, y)
    # cross-validation over recordings gives each test fold's groups to the scorers
    recordings = np.repeat([0, 1, 2], len(X) // 3)
    test = recordings != 0
    seen = []

    def splits():  # one fold: train on recording 0, test on recordings 1 and 2
        yield np.flatnonzero(~test), np.flatnonzero(test)

    with sklearn.config_context(enable_metadata_routing=True):
        est = small("gmoe", max_epochs=1).set_fit_request(groups=True).set_score_request(groups=True)
        result = cross_validate(est, X, y, cv=list(splits()), scoring=SCORERS, params={"groups": recordings},
                                return_estimator=True)
        single = cross_validate(est, X, y, cv=list(splits()), scoring=neg_mae_scorer,
                                params={"groups": recordings}, return_estimator=True)
    model = result["estimator"][0]
    expected = model.evaluate(X[test], y[test], groups=recordings[test])
    assert result["test_neg_mae"][0] == -expected["mae"]
    assert result["test_accuracy"][0] == expected["accuracy"]
    assert single["test_score"][0] == -single["estimator"][0].evaluate(X[test], y[test], groups=recordings[test])["mae"]


def test_predict_returns_only_the_steps_and_targets_asked_for(recording, fitted):
    X, _ = recording
    full = fitted.predict(X)
    names = list(fitted.target_names_)
    part = fitted.predict(X, steps=[5, 1], targets=[names[2], names[0]])
    np.testing.assert_array_equal(part, full[:, [4, 0]][:, :, [2, 0]])
    np.testing.assert_array_equal(fitted.predict(X, targets=[1]), full[:, :, [1]])
    with pytest.raises(ValueError, match="steps must be horizon steps from 1 to 5"):
        fitted.predict(X, steps=[0])
    with pytest.raises(ValueError, match="targets names channels that are not in"):
        fitted.predict(X, targets=["l_shoe_tz"])


# The common checks fit on a few random rows: a window of one frame and a horizon of one, so
# that the frames are enough (with larger windows the order and subset checks fail by design:
# a forecast depends on the frames before it).
SKORCH = "skorch's NeuralNet"
EXPECTED_FAILED_CHECKS = {
    "check_no_attributes_set_in_init": f"{SKORCH} sets history_, initialized_ and "
                                       f"virtual_params_ in __init__",
    "check_do_not_raise_errors_in_init_or_set_params": f"{SKORCH} builds its callbacks in "
                                                       f"set_params, which fails on a non-list",
    "check_set_params": f"{SKORCH} keeps its own state (_params_to_validate) among the "
                        f"parameters",
    "check_fit2d_1sample": "one frame holds no window and horizon: the error says so in those "
                           "words, not in n_samples",
}


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_sklearn_common_checks(kind):
    tiny = dict(window=1, horizon=1, max_epochs=1, validation_fraction=0.0, random_state=0)
    est = (GMoERegressorClassifier(gate_hidden=(4,), expert_hidden=2, **tiny) if kind == "gmoe"
           else LSTMRegressorClassifier(action_hidden=(4,), motion_hidden=(4,), **tiny))
    check_estimator(est, expected_failed_checks=EXPECTED_FAILED_CHECKS)
