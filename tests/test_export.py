"""export_onnx: the fitted network, its standardization and units, in one ONNX file."""

import json

import numpy as np
import pytest
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_gmoe.export import export_onnx
from sklearn_gmoe.preprocessing import SlidingWindows


def _windows(X, window):
    """Every frame's input window in the units of X, padded with the first frame."""
    return SlidingWindows(window).fit_transform(np.asarray(X, dtype=np.float64)).astype(np.float32)


@pytest.mark.parametrize("model", ["gmoe-2x2", "gmoe-long-linear", "gmoe-absolute", "lstm-array",
                                   "body-mass", "body-mass-channel"])
def test_onnx_round_trip_equals_estimator(online_models, online_recording, model, tmp_path,
                                        frames_for, batch_outputs):
    ort = pytest.importorskip("onnxruntime")
    estimator = online_models[model]
    X = frames_for(model, online_recording[0])
    path = export_onnx(estimator, tmp_path / "model.onnx")

    session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    final = estimator[-1] if isinstance(estimator, Pipeline) else estimator
    proba, motion, *std = session.run(None, {"frames": _windows(X, final.input_window_)})  # all at once
    batch_proba, batch_motion, _, batch_std = batch_outputs(estimator, X)
    np.testing.assert_allclose(proba, batch_proba, rtol=0, atol=1e-4)
    np.testing.assert_allclose(motion, batch_motion, rtol=1e-4, atol=1e-4)
    if batch_std is None:
        assert not std
    else:
        np.testing.assert_allclose(std[0], batch_std, rtol=1e-4, atol=1e-4)
    # One window, as a robot would run it.
    proba_one, *_ = session.run(None, {"frames": _windows(X, final.input_window_)[[42]]})
    np.testing.assert_allclose(proba_one[0], proba[42], rtol=0, atol=1e-6)

    meta = session.get_modelmeta().custom_metadata_map
    assert json.loads(meta["classes"]) == list(final.classes_)
    assert json.loads(meta["target_names"]) == list(final.target_names_)
    assert int(meta["window"]) == final.input_window_ and int(meta["horizon"]) == final.horizon
    assert final.input_window_ == (8 if model == "gmoe-long-linear" else final.window)
    channels = json.loads(meta["channels"])
    if model == "lstm-array":
        assert channels == [f"x{i}" for i in range(X.shape[1])]
    else:
        assert channels == list(X.columns)


def test_onnx_refuses_transformers_it_cannot_export(online_models, online_recording, tmp_path):
    pipeline = Pipeline([("scale", StandardScaler().fit(online_recording[0])),
                         ("gmoe", online_models["gmoe"])])
    with pytest.raises(ValueError, match="Cannot export the Pipeline step 'scale'"):
        export_onnx(pipeline, tmp_path / "model.onnx")


def test_a_pipeline_of_passthrough_steps_exports_its_estimator(online_models, online_recording,
                                                                tmp_path):
    ort = pytest.importorskip("onnxruntime")
    estimator = online_models["gmoe"]
    X = online_recording[0]
    pipeline = Pipeline([("nothing", "passthrough"), ("gmoe", estimator)])
    session = ort.InferenceSession(export_onnx(pipeline, tmp_path / "model.onnx"),
                                   providers=["CPUExecutionProvider"])
    assert [output.name for output in session.get_outputs()] == ["action_proba", "motion", "std"]
    assert [i.name for i in session.get_inputs()] == ["frames"]
    meta = session.get_modelmeta().custom_metadata_map
    assert meta["producer"] == "sklearn-gmoe GMoERegressorClassifier"
    assert json.loads(meta["channels"]) == list(X.columns)
    windows = _windows(X, estimator.window)[100:110]
    _, motion, std = session.run(None, {"frames": windows})
    np.testing.assert_allclose(motion, estimator.predict(X)[100:110], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(std, estimator.predict(X, return_std=True)[1][100:110],
                               rtol=1e-4, atol=1e-4)


def _steps(session, frames, state=None):
    """Each frame of ``frames`` ``(n, batch, channels)`` through a step model in turn, from
    ``state`` (None: zeros, recordings starting): the outputs stacked ``(n, batch, ...)`` and
    the last state."""
    size = int(session.get_modelmeta().custom_metadata_map["state_size"])
    state = np.zeros((frames.shape[1], size)) if state is None else state
    outputs = []
    for frame in frames:
        *out, state = session.run(None, {"frame": frame, "state": state})
        outputs.append(out)
    return [np.stack(column) for column in zip(*outputs)], state


@pytest.mark.parametrize("model", ["gmoe-forest", "gmoe-long-linear", "body-mass-channel"])
def test_onnx_step_form_equals_the_estimator_recording_by_recording(online_models, online_recording,
                                                                   model, tmp_path, frames_for):
    """Two recordings side by side in the batch, then a third from a zero state: each as the
    estimator predicts it alone (the forest's recording standardization from its own start)."""
    ort = pytest.importorskip("onnxruntime")
    estimator = online_models[model]
    X = frames_for(model, online_recording[0])
    session = ort.InferenceSession(export_onnx(estimator, tmp_path / "step.onnx", form="step"),
                                   providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["frame", "state"]
    parts = [X.iloc[:150], X.iloc[150:300], X.iloc[300:420]]
    frames = np.stack([p.to_numpy(np.float32) for p in parts[:2]], axis=1)  # (150, 2, channels)
    (proba, motion, std), state = _steps(session, frames)
    assert np.abs(state).sum() > 0  # the state carries the frames between calls
    (proba_3, motion_3, std_3), _ = _steps(session, parts[2].to_numpy(np.float32)[:, None])
    for k, part in enumerate(parts):
        p, m, s = (proba[:, k], motion[:, k], std[:, k]) if k < 2 else (proba_3[:, 0], motion_3[:, 0], std_3[:, 0])
        np.testing.assert_allclose(p, estimator.predict_action_proba(part), rtol=0, atol=1e-4)
        batch_motion, batch_std = estimator.predict(part, return_std=True)
        np.testing.assert_allclose(m, batch_motion, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(s, batch_std, rtol=1e-4, atol=1e-4)


def test_onnx_window_form_equals_a_forest_gate_on_the_fits_standardization(online_recording, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    from sklearn_gmoe import GMoERegressorClassifier

    X, y = online_recording
    estimator = GMoERegressorClassifier(window=5, horizon=5, targets=["l_shoe_fz", "r_shoe_fz"],
                                        gate_window=20, gate_standardize="fit", expert_hidden=8,
                                        max_epochs=1, random_state=0).fit(X, y)
    assert estimator.input_window_ == 20
    session = ort.InferenceSession(export_onnx(estimator, tmp_path / "model.onnx"),
                                   providers=["CPUExecutionProvider"])
    proba, motion, _ = session.run(None, {"frames": _windows(X, 20)})
    np.testing.assert_allclose(proba, estimator.predict_action_proba(X), rtol=0, atol=1e-4)
    np.testing.assert_allclose(motion, estimator.predict(X), rtol=1e-4, atol=1e-4)


def test_onnx_window_form_refuses_a_gate_on_each_recordings_standardization(online_models, tmp_path):
    with pytest.raises(ValueError, match='gate_standardize="recording".*form="step"'):
        export_onnx(online_models["gmoe-forest"], tmp_path / "model.onnx")
    with pytest.raises(ValueError, match='form must be "window" or "step"'):
        export_onnx(online_models["gmoe"], tmp_path / "model.onnx", form="steps")
