"""Tests of the online predictor, the log replay and the ONNX export."""

import io
import json
import time

import numpy as np
import pandas as pd
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import FunctionTransformer, StandardScaler

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.export import export_onnx
from sklearn_gmoe.online import Forecast, OnlinePredictor
from sklearn_gmoe.replay import replay
from sklearn_gmoe.preprocessing import BodyWeightNormalizer, SlidingWindows

TARGETS = ["jRightKnee_roty_val", "jLeftHip_roty_vel", "l_shoe_fz", "r_shoe_tx"]
N_STEPPED = 60  # frames stepped one by one in the equivalence tests
TINY = dict(window=5, horizon=5, targets=TARGETS, max_epochs=2, random_state=0)


@pytest.fixture(scope="module")
def recording():
    X, y = make_recording(duration=20.0, random_state=1)
    assert y.nunique() > 2  # several actions, so that the mixture matters
    return X, y


@pytest.fixture(scope="module")
def models(recording):
    """Small fitted models: the ways a model reaches the online predictor."""
    X, y = recording
    target_positions = [X.columns.get_loc(name) for name in TARGETS]
    normalizer = BodyWeightNormalizer(mass=79.0).fit(X)
    # A normalization in a transformer the predictor knows nothing of.
    generic = Pipeline([
        ("normalize", FunctionTransformer(normalizer.transform).fit(X)),
        ("gmoe", GMoERegressorClassifier(gate_hidden=(32,), expert_hidden=8, **TINY)),
    ]).fit(X, y)
    return {
        "gmoe": GMoERegressorClassifier(gate_hidden=(32,), expert_hidden=8, **TINY).fit(X, y),
        # The paper's absolute experts, without the residual and the linear path.
        "gmoe-absolute": GMoERegressorClassifier(
            gate_hidden=(32,), expert_hidden=8, residual=False, linear_path=None, **TINY
        ).fit(X, y),
        # Two gate layers (two batch norms to fold) and two experts per action.
        "gmoe-2x2": GMoERegressorClassifier(
            gate_hidden=(32, 16), expert_hidden=8, experts_per_action=2, **TINY
        ).fit(X, y),
        # Fitted on an array: frames without channel names.
        "lstm-array": LSTMRegressorClassifier(
            action_hidden=(16, 8), motion_hidden=(16, 8), **{**TINY, "targets": target_positions}
        ).fit(X.to_numpy(), y.to_numpy()),
        # The body-weight normalization inside: one mass, or a channel with each frame's.
        "body-mass": GMoERegressorClassifier(gate_hidden=(32,), expert_hidden=8, body_mass=79.0,
                                             **TINY).fit(X, y),
        "body-mass-channel": GMoERegressorClassifier(
            gate_hidden=(32,), expert_hidden=8, body_mass="body_mass", **TINY
        ).fit(_frames_for("body-mass-channel", X), y),
        "pipeline-generic": generic,
    }


def _frames_for(model, X):
    if model == "body-mass-channel":  # two subjects, one after the other
        return X.assign(body_mass=np.where(np.arange(len(X)) < len(X) // 3, 79.0, 61.5))
    return X.to_numpy() if model == "lstm-array" else X


def _batch(estimator, X):
    """The estimator's predictions for every frame of X: action probabilities, motion, actions
    and the motion's standard deviation (None without uncertainty)."""
    final = estimator
    if isinstance(estimator, Pipeline):  # a Pipeline routes predict only
        final, X = estimator[-1], estimator[:-1].transform(X)
    std = final.predict(X, return_std=True)[1] if getattr(final, "uncertainty", False) else None
    return final.predict_action_proba(X), final.predict(X), final.predict_action(X), std


def _step_all(predictor, X):
    """Step every row of X (an array row, or a Series by name for a DataFrame)."""
    rows = X if isinstance(X, np.ndarray) else [X.iloc[t] for t in range(len(X))]
    return [predictor.step(row) for row in rows]


@pytest.mark.parametrize(
    "model", ["gmoe", "gmoe-2x2", "gmoe-absolute", "lstm-array", "body-mass", "body-mass-channel",
              "pipeline-generic"]
)
def test_online_equals_batch_on_every_frame(models, recording, model):
    """Frame by frame, including the padded first frames, equals the estimator on the recording."""
    estimator = models[model]
    X = _frames_for(model, recording[0])[:N_STEPPED]
    forecasts = _step_all(OnlinePredictor(estimator), X)

    proba = np.stack([f.action_proba for f in forecasts])
    motion = np.stack([f.motion for f in forecasts])
    final = estimator[-1] if isinstance(estimator, Pipeline) else estimator
    batch_proba, batch_motion, batch_actions, batch_std = _batch(estimator, X)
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


def _windows(X, window):
    """Every frame's input window in the units of X, padded with the first frame."""
    return SlidingWindows(window).fit_transform(np.asarray(X, dtype=np.float64)).astype(np.float32)


@pytest.mark.parametrize("model", ["gmoe-2x2", "gmoe-absolute", "lstm-array", "body-mass",
                                   "body-mass-channel"])
def test_onnx_round_trip_equals_estimator(models, recording, model, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    estimator = models[model]
    X = _frames_for(model, recording[0])
    path = export_onnx(estimator, tmp_path / "model.onnx")

    session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    final = estimator[-1] if isinstance(estimator, Pipeline) else estimator
    proba, motion, *std = session.run(None, {"frames": _windows(X, final.window)})  # all at once
    batch_proba, batch_motion, _, batch_std = _batch(estimator, X)
    np.testing.assert_allclose(proba, batch_proba, rtol=0, atol=1e-4)
    np.testing.assert_allclose(motion, batch_motion, rtol=1e-4, atol=1e-4)
    if batch_std is None:
        assert not std
    else:
        np.testing.assert_allclose(std[0], batch_std, rtol=1e-4, atol=1e-4)
    # One window, as a robot would run it.
    proba_one, *_ = session.run(None, {"frames": _windows(X, final.window)[[42]]})
    np.testing.assert_allclose(proba_one[0], proba[42], rtol=0, atol=1e-6)

    meta = session.get_modelmeta().custom_metadata_map
    assert json.loads(meta["classes"]) == list(final.classes_)
    assert json.loads(meta["target_names"]) == list(final.target_names_)
    assert int(meta["window"]) == final.window and int(meta["horizon"]) == final.horizon
    channels = json.loads(meta["channels"])
    if model == "lstm-array":
        assert channels == [f"x{i}" for i in range(X.shape[1])]
    else:
        assert channels == list(X.columns)


def test_onnx_refuses_transformers_it_cannot_export(models, recording, tmp_path):
    pipeline = Pipeline([("scale", StandardScaler().fit(recording[0])), ("gmoe", models["gmoe"])])
    with pytest.raises(ValueError, match="Cannot export the Pipeline step 'scale'"):
        export_onnx(pipeline, tmp_path / "model.onnx")


def test_replay_prints_the_live_prediction_and_summarizes(models, recording):
    X, y = recording
    estimator = models["gmoe"]
    out = io.StringIO()
    summary = replay(estimator, X, y, rate=None, file=out, every=5.0)

    assert summary["steps"] == len(X)
    assert 0 < summary["median_ms"] <= summary["p99_ms"] <= summary["max_ms"]
    assert summary["budget_ms"] is None and summary["late"] == 0
    next_action = estimator.predict_action(X)[:, 0]
    assert summary["next_action_accuracy"] == pytest.approx(np.mean(next_action[:-1] == y[1:]))

    lines = out.getvalue().splitlines()
    assert lines[0].startswith(f"Replaying {len(X)} frames")
    assert lines[-2].startswith(f"{len(X)} steps: median")
    rows = [line.split() for line in lines[3:-2]]
    assert 2 <= len(rows) < len(X) / 3  # changes and every 5 s, not a line per frame
    times = X.index.to_numpy()
    for row in rows:  # each line shows the prediction and measured label at its time
        t = int(np.argmin(np.abs(times - float(row[0]))))
        assert row[1] == next_action[t]
        assert row[3] == (y.iloc[t + 1] if t + 1 < len(X) else row[3])
    assert rows[-1][0] == f"{times[-1]:.2f}"  # the last frame is shown


def test_replay_keeps_the_rate(models, recording):
    X = recording[0].iloc[:20]
    start = time.perf_counter()
    summary = replay(models["lstm-array"], X.to_numpy(), rate=200.0, file=None)
    assert time.perf_counter() - start >= 19 / 200.0
    assert summary["steps"] == 20 and summary["budget_ms"] == 5.0
    assert "next_action_accuracy" not in summary


def test_replay_errors_name_the_frame(models, recording):
    X = recording[0].iloc[:10].copy()
    X.iloc[6, X.columns.get_loc("l_shoe_fz")] = np.nan
    with pytest.raises(ValueError, match=r"Frame 6 \(time 0.24 s\).*'l_shoe_fz'"):
        replay(models["gmoe"], X, rate=None, file=None)
    with pytest.raises(ValueError, match=r"lacks 1 of the model's channels: \['r_shoe_tz'\]"):
        replay(models["gmoe"], X.drop(columns="r_shoe_tz"), rate=None, file=None)
    with pytest.raises(ValueError, match="y has 3 labels but X has 6 frames"):
        replay(models["gmoe"], X.iloc[:6], y=["walking"] * 3, rate=None, file=None)
