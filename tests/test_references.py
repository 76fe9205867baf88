"""The non-neural references: what they forecast and how they are scored, on small arrays."""

import numpy as np
import pytest

from sklearn_gmoe.experiment import split_in_time
from sklearn_gmoe.metrics import action_codes
from sklearn_gmoe.references import REFERENCES, persistence_scores, reference_scores


def test_unknown_actions_count_as_errors():
    codes = action_codes(np.array(["a", "b"]), ["a", "a", "c", "c", "c", "b"])
    assert codes.tolist() == [0, 0, -1, -1, -1, 1]
    Z = np.zeros((6, 1))
    scores = persistence_scores(Z, codes, None, window=1, horizon=1, target_indices=[0])
    # frames 0..4 forecast 1..5: a->a right, a->c wrong, c->c unknown (wrong), c->c, c->b wrong
    assert scores["current action continues"]["accuracy"].tolist() == [0.2]


def test_zero_velocity_is_the_change_since_the_last_frame():
    # z_t = t^3 in channel 1 (channel 0 is not a target); window 2, horizon 2: the complete
    # windows end at t = 1..5 (a past frame before, two frames after, in 8 frames)
    t = np.arange(8.0)
    Z = np.column_stack([np.ones(8), t ** 3])
    scores = persistence_scores(Z, np.zeros(8, int), None, window=2, horizon=2,
                                target_indices=[1])["zero velocity"]
    ends = np.arange(1, 6)
    errors = np.array([(ends + k) ** 3 - ends ** 3 for k in (1, 2)])  # (step, window)
    np.testing.assert_allclose(scores["mae"], np.abs(errors).mean(axis=1))
    np.testing.assert_allclose(scores["mse"], np.square(errors).mean(axis=1))
    # it forecasts no actions: no accuracy, no action loss, so no total loss
    assert np.isnan(scores["accuracy"]).all() and np.isnan(scores["action_loss"]).all()
    assert np.isnan(scores["total_loss"]).all()


def test_persistence_stays_inside_each_recording():
    # two recordings of 4 frames; window 2, horizon 2: one complete window each, ending at 1, 5
    t = np.arange(8.0)
    Z = (t ** 3)[:, None]
    codes = np.array([0, 0, 1, 1, 1, 0, 0, 0])
    scores = persistence_scores(Z, codes, [0] * 4 + [1] * 4, window=2, horizon=2,
                                target_indices=[0])
    ends = np.array([1, 5])
    errors = np.array([(ends + k) ** 3 - ends ** 3 for k in (1, 2)])
    np.testing.assert_allclose(scores["zero velocity"]["mae"], np.abs(errors).mean(axis=1))
    # frame 1 (action 0) forecasts 2, 3 (action 1): wrong twice; frame 5 (0) forecasts 6, 7: right
    np.testing.assert_allclose(scores["current action continues"]["accuracy"], [0.5, 0.5])
    # no motion forecast: no MAE
    assert np.isnan(scores["current action continues"]["mae"]).all()


@pytest.fixture(scope="module")
def sine_scores():
    """The references on a noise-free sine and cosine (channel 0 the target) whose training and
    validation parts hold action 0 only and whose test part holds action 1 at frames 190-194."""
    n, window, horizon = 200, 2, 3
    t = np.arange(n)
    Z = np.column_stack([np.sin(0.3 * t), np.cos(0.3 * t)])
    codes = np.zeros(n, int)
    codes[190:195] = 1
    parts = split_in_time(n)
    scores = reference_scores(Z, codes, 2, None, parts, window, horizon, [0], 1.0, 0.2)
    # the test part's complete windows end at frames 181..196; their future frames
    ends = np.arange(181, 197)
    future = ends[:, None] + np.arange(1, horizon + 1)  # (16, 3)
    return scores, Z, codes, future


def test_references_come_in_table_order(sine_scores):
    scores, *_ = sine_scores
    assert list(scores) == list(REFERENCES)


def test_the_class_prior_is_the_training_frequencies_plus_one(sine_scores):
    scores, Z, codes, future = sine_scores
    metrics, n_parameters, fit_time, note = scores["mean + class prior"]
    prior = np.array([140 + 1, 0 + 1]) / 142  # 140 training frames of action 0, none of 1
    ones = (codes[future] == 1).sum(axis=0)  # per step
    np.testing.assert_allclose(metrics["accuracy"], 1 - ones / 16)
    expected_loss = -(np.log(prior[0]) * (16 - ones) + np.log(prior[1]) * ones) / 16
    np.testing.assert_allclose(metrics["action_loss"], expected_loss, rtol=1e-6)
    # the forecast is the mean of the training part's 140 frames
    error = Z[future, 0] - Z[:140, 0].mean()
    np.testing.assert_allclose(metrics["mae"], np.abs(error).mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(metrics["mse"], np.square(error).mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(metrics["total_loss"],
                               expected_loss + 0.2 * np.square(error).mean(axis=0), rtol=1e-5)
    assert (n_parameters, fit_time, note) == (2 + 1, 0.0, "")


def test_a_step_that_saw_one_action_forecasts_it(sine_scores):
    scores, _, codes, future = sine_scores
    metrics, _, _, note = scores["ridge + logistic regression"]
    ones = (codes[future] == 1).sum(axis=0)
    # training saw action 0 only: it is forecast everywhere, right on its frames
    np.testing.assert_allclose(metrics["accuracy"], 1 - ones / 16)
    # with near certainty (the unpenalized intercept), but not the certainty of a constant: an
    # action the training part lacks costs less than the clip of log(1e-12) on its frames, and
    # the frames of action 0 cost something too
    assert np.all(ones > 0)
    assert np.all((metrics["action_loss"] > 0) & (metrics["action_loss"] < -np.log(1e-12) * ones / 16))
    # noise-free: the weakest ridge penalty wins; all C tie, the first is kept
    assert note == "alpha=1, C=0.0001 chosen on the validation part"


def test_the_linear_references_count_their_coefficients(sine_scores):
    scores, *_ = sine_scores
    _, n_parameters, _, _ = scores["ridge + logistic regression"]
    # ridge: 3 steps x 1 target outputs from 2 frames x 2 channels, with intercepts; logistic:
    # 3 steps x 2 actions from the same 4 inputs, with intercepts
    assert n_parameters == (3 * 4 + 3) + (3 * 2 * 4 + 3 * 2)


def test_the_fit_free_references_are_the_persistence_scores_of_the_test_part(sine_scores):
    scores, Z, codes, _ = sine_scores
    alone = persistence_scores(Z[180:].astype(np.float32), codes[180:], None, window=2,
                               horizon=3, target_indices=[0])
    for name in ("zero velocity", "current action continues"):
        metrics, n_parameters, fit_time, note = scores[name]
        assert (n_parameters, fit_time, note) == (0, 0.0, "")
        for key in ("accuracy", "mae", "mse"):
            np.testing.assert_allclose(metrics[key], alone[name][key], rtol=1e-6)
