"""OnlinePredictor: frame by frame, the same forecasts as the estimator on the recording."""

import pickle
from copy import deepcopy

import numpy as np
import pandas as pd
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.online import Forecast, OnlinePredictor
from sklearn_gmoe.preprocessing import BodyWeightNormalizer

N_STEPPED = 60  # frames stepped one by one in the equivalence tests


@pytest.fixture(scope="module")
def recording(online_recording):
    return online_recording


@pytest.fixture(scope="module")
def models(online_models):
    return online_models


def _step_all(predictor, X):
    """Step every row of X (an array row, or a Series by name for a DataFrame)."""
    rows = X if isinstance(X, np.ndarray) else [X.iloc[t] for t in range(len(X))]
    return [predictor.step(row) for row in rows]


@pytest.mark.parametrize(
    "model", ["gmoe", "gmoe-forest", "gmoe-2x2", "gmoe-long-linear", "gmoe-absolute", "lstm-array", "body-mass",
              "body-mass-channel", "pipeline-generic"]
)
def test_online_equals_batch_on_every_frame(models, recording, model, frames_for, batch_outputs):
    """Frame by frame, including the padded first frames, equals the estimator on the recording."""
    estimator = models[model]
    X = frames_for(model, recording[0])[:N_STEPPED]
    forecasts = _step_all(OnlinePredictor(estimator), X)

    proba = np.stack([f.action_proba for f in forecasts])
    motion = np.stack([f.motion for f in forecasts])
    final = estimator[-1] if isinstance(estimator, Pipeline) else estimator
    batch_proba, batch_motion, batch_actions, batch_std = batch_outputs(estimator, X)
    np.testing.assert_allclose(proba, batch_proba, rtol=0, atol=1e-4)
    np.testing.assert_allclose(motion, batch_motion, rtol=1e-4, atol=1e-4)
    if batch_std is None:
        assert all(f.std is None for f in forecasts)
    else:
        np.testing.assert_allclose(np.stack([f.std for f in forecasts]), batch_std, rtol=1e-4,
                                   atol=1e-4)
    assert [f.next_action for f in forecasts] == list(batch_actions[:, 0])
    assert all(f.classes is final.classes_ for f in forecasts)
    assert list(forecasts[0].target_names) == list(final.target_names_)
    assert isinstance(forecasts[0], Forecast)


def test_first_frames_are_padded_with_the_first_frame(models, recording):
    """The first forecasts see a window repeating frame 0, as the estimator pads."""
    estimator = models["gmoe"]
    X = recording[0]
    first = OnlinePredictor(estimator).step(X.iloc[0])
    padded = X.iloc[[0] * estimator.window]  # five copies of frame 0
    np.testing.assert_allclose(first.motion, estimator.predict(padded)[-1], rtol=1e-4, atol=1e-4)
    # ...and a window of real history gives another forecast.
    assert not np.allclose(first.motion, estimator.predict(X.iloc[:5])[-1], rtol=1e-4, atol=1e-4)


def test_frames_by_name_in_any_order(models, recording):
    X = recording[0].iloc[:20]
    by_position = _step_all(OnlinePredictor(models["gmoe"]), X.to_numpy())
    rng = np.random.default_rng(0)
    by_dict, by_series = OnlinePredictor(models["gmoe"]), OnlinePredictor(models["gmoe"])
    for t, expected in enumerate(by_position):
        order = rng.permutation(X.columns)
        from_dict = by_dict.step({name: X[name].iloc[t] for name in order})
        from_series = by_series.step(X.iloc[t][order])
        for got in (from_dict, from_series):
            np.testing.assert_array_equal(got.motion, expected.motion)
            np.testing.assert_array_equal(got.action_proba, expected.action_proba)
    # A one-row DataFrame is a frame by name too.
    row = X.iloc[[0]][list(reversed(X.columns))]
    np.testing.assert_array_equal(
        OnlinePredictor(models["gmoe"]).step(row).motion, by_position[0].motion
    )


def test_reset_starts_a_new_recording(models, recording):
    X = recording[0].to_numpy()
    first, second = X[100:130], X[300:320]
    predictor = OnlinePredictor(models["gmoe"])
    _step_all(predictor, first)
    carried_over = predictor.step(second[0])  # the window still holds the first recording
    predictor.reset()
    assert predictor.n_frames == 0
    after_reset = _step_all(predictor, second)
    fresh = _step_all(OnlinePredictor(models["gmoe"]), second)
    for got, expected in zip(after_reset, fresh):
        np.testing.assert_array_equal(got.motion, expected.motion)
        np.testing.assert_array_equal(got.action_proba, expected.action_proba)
    assert predictor.n_frames == len(second)
    assert not np.allclose(carried_over.motion, fresh[0].motion, rtol=1e-4, atol=1e-4)


def _with(frame, **changes):
    frame = dict(frame)
    frame.update(changes)
    return frame


@pytest.mark.parametrize(
    "make_frame, message",
    [
        (lambda f: f.to_numpy()[:-1], r"shape \(143,\).*144 channels"),
        (lambda f: np.stack([f.to_numpy()] * 2), r"shape \(2, 144\)"),
        (lambda f: f.drop("l_shoe_fz").to_dict(), r"lacks 1 channels \['l_shoe_fz'\]"),
        (lambda f: _with(f, l_shoe_fzz=1.0), r"1 unknown channels \['l_shoe_fzz'\]"),
        (lambda f: _with(f, r_shoe_tx=np.nan), r"nan in channel 'r_shoe_tx'"),
        (lambda f: _with(f, r_shoe_tx=None), r"nan in channel 'r_shoe_tx'"),
        (lambda f: _with(f, l_shoe_fz=np.inf), r"inf in channel 'l_shoe_fz'"),
        (lambda f: _with(f, l_shoe_fz="heavy"), r"non-numeric value 'heavy' in channel 'l_shoe_fz'"),
        (lambda f: np.where(f.index == "l_shoe_fz", np.nan, f.to_numpy()), r"'l_shoe_fz'"),
        (lambda f: pd.concat([f, f.iloc[:1]]), r"more than once: \['jL5S1_rotx_val'\]"),
        (lambda f: pd.DataFrame([f, f]), r"one frame; got a DataFrame of 2 rows"),
    ],
)
def test_bad_frames_get_a_clear_error_and_leave_the_state(models, recording, make_frame, message):
    X = recording[0]
    predictor = OnlinePredictor(models["gmoe"])
    predictor.step(X.iloc[0])
    with pytest.raises(ValueError, match=message):
        predictor.step(make_frame(X.iloc[1]))
    assert predictor.n_frames == 1
    # The rejected frame left no trace: the next good frame continues the recording.
    np.testing.assert_array_equal(
        predictor.step(X.iloc[1]).motion, _step_all(OnlinePredictor(models["gmoe"]), X[:2])[1].motion
    )


def test_frame_errors_without_channel_names(models, recording):
    X = recording[0]
    predictor = OnlinePredictor(models["lstm-array"])
    assert predictor.channels is None
    with pytest.raises(ValueError, match="without channel names"):
        predictor.step(X.iloc[0])
    frame = X.to_numpy()[0].copy()
    frame[7] = np.nan
    with pytest.raises(ValueError, match="nan in channel 'channel 7'"):
        predictor.step(frame)


def test_not_fitted_and_wrong_estimators(models):
    with pytest.raises(NotFittedError):
        OnlinePredictor(GMoERegressorClassifier())
    with pytest.raises(NotFittedError):
        OnlinePredictor(make_pipeline(BodyWeightNormalizer(), LSTMRegressorClassifier()))
    with pytest.raises(TypeError, match="GMoERegressorClassifier or LSTMRegressorClassifier"):
        OnlinePredictor(StandardScaler())


def test_a_predictor_cannot_be_copied_and_a_new_one_from_a_copied_estimator_forecasts_the_same(
        models, recording):
    """Copies of its buffers would no longer share memory (a copied predictor used to forecast
    other numbers, silently): the error says what to do instead."""
    X = recording[0].to_numpy()[:12]
    estimator = models["gmoe-long-linear"]
    predictor = OnlinePredictor(estimator)
    _step_all(predictor, X[:10])
    for copy in (pickle.dumps, deepcopy):
        with pytest.raises(TypeError, match=r"make a new OnlinePredictor\(estimator\)"):
            copy(predictor)
    again = OnlinePredictor(pickle.loads(pickle.dumps(estimator)))
    expected = [f.motion for f in _step_all(predictor, X[10:])]
    _step_all(again, X[:10])
    np.testing.assert_array_equal(np.stack([f.motion for f in _step_all(again, X[10:])]),
                                  np.stack(expected))


def test_the_predictor_describes_its_model_and_counts_frames(models, recording):
    X = recording[0]
    estimator = models["body-mass-channel"]
    predictor = OnlinePredictor(estimator)
    assert (predictor.window, predictor.horizon) == (5, 5)
    assert list(predictor.channels) == list(X.columns) + ["body_mass"]
    assert predictor.n_channels == X.shape[1] + 1
    assert list(predictor.classes) == sorted(recording[1].unique())
    assert list(predictor.target_names) == list(estimator.target_names_)
    frames = X.assign(body_mass=79.0)
    for t in range(3):
        forecast = predictor.step(frames.iloc[t])
        # the next action is the most likely one of the first horizon step
        assert forecast.next_action == predictor.classes[forecast.action_proba[0].argmax()]
    assert predictor.n_frames == 3
    assert repr(predictor) == ("OnlinePredictor(GMoERegressorClassifier, window=5, horizon=5, "
                               "n_frames=3)")


# ------------------------------------------------------------------ adapted intervals
def test_forecast_keeps_its_fields_and_adds_the_adapted_interval(models, recording):
    assert Forecast._fields == ("action_proba", "motion", "classes", "target_names",
                                "next_action", "std", "lower", "upper")
    X = recording[0]
    plain = OnlinePredictor(models["gmoe"]).step(X.iloc[0])
    assert plain.lower is None and plain.upper is None and plain.std is not None
    adapting = OnlinePredictor(models["gmoe"], adapt=True)
    first = adapting.step(X.iloc[0])
    # the first interval is the calibrated one of the default coverage, 0.9
    lower, upper = models["gmoe"].predict_interval(X.iloc[:1], coverage=0.9)
    np.testing.assert_allclose(first.lower, lower[0], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(first.upper, upper[0], rtol=1e-4, atol=1e-4)
    np.testing.assert_array_equal(first.motion, plain.motion)


def test_adapt_is_stored_as_given_and_copied(models):
    from sklearn_gmoe.adaptation import AdaptiveIntervals

    adapter = AdaptiveIntervals(coverage=0.5, gamma=0.03)
    predictor = OnlinePredictor(models["gmoe"], adapt=adapter)
    assert predictor.adapt is adapter and predictor.adapter is not adapter
    assert predictor.adapter.get_params() == adapter.get_params()
    assert OnlinePredictor(models["gmoe"], adapt=True).adapter.get_params() == \
        AdaptiveIntervals().get_params()
    assert OnlinePredictor(models["gmoe"]).adapter is None
    with pytest.raises(ValueError, match="adapt must be True, False or an AdaptiveIntervals"):
        OnlinePredictor(models["gmoe"], adapt=0.9)


def test_reset_and_bad_frames_leave_the_adaptation_as_a_fresh_one(models, recording):
    from sklearn_gmoe.adaptation import AdaptiveIntervals

    X = recording[0]
    adapter = AdaptiveIntervals(gamma=0.05)
    predictor = OnlinePredictor(models["gmoe"], adapt=adapter)
    _step_all(predictor, X.iloc[100:130])
    assert not np.allclose(predictor.adapter.state_, predictor.adapter.initial_)
    predictor.reset()
    np.testing.assert_array_equal(predictor.adapter.state_, predictor.adapter.initial_)
    assert predictor.adapter.n_scored_.sum() == 0
    frames = X.iloc[:20]
    got = []
    for t in range(len(frames)):
        if t == 10:  # a rejected frame scores nothing
            with pytest.raises(ValueError, match="nan in channel"):
                predictor.step(_with(frames.iloc[t], l_shoe_fz=np.nan))
        got.append(predictor.step(frames.iloc[t]))
    fresh = _step_all(OnlinePredictor(models["gmoe"], adapt=adapter), frames)
    for a, b in zip(got, fresh):
        np.testing.assert_array_equal(a.lower, b.lower)
        np.testing.assert_array_equal(a.upper, b.upper)


@pytest.mark.parametrize("make_frame, channel", [
    (lambda f: f.to_numpy().astype(str), "jL5S1_rotx_val"),  # numpy reads these as numbers
    (lambda f: f.astype(str), "jL5S1_rotx_val"),
    (lambda f: _with(f, l_shoe_fz="1.5"), "l_shoe_fz"),
    (lambda f: np.where(f.index == "r_shoe_tx", "2", f.to_numpy().astype(object)), "r_shoe_tx"),
], ids=["array", "series", "dict", "object-array"])
def test_text_of_numbers_is_refused_as_predict_refuses_it(models, recording, make_frame, channel):
    X = recording[0]
    predictor = OnlinePredictor(models["gmoe"])
    with pytest.raises(ValueError, match=rf"non-numeric value '[-0-9.e]+' in channel '{channel}'"):
        predictor.step(make_frame(X.iloc[1]))
    assert predictor.n_frames == 0
    with pytest.raises(ValueError, match="non-numeric|text"):
        models["gmoe"].predict(X.iloc[:3].astype(str))
