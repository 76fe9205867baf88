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
