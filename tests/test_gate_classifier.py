"""A scikit-learn classifier as the action model (``gate=``): fit, predictions, out-of-fold
probabilities, parameters, model files, the online predictor and the export."""

import os
from copy import deepcopy

import numpy as np
import pandas as pd
import pytest
import torch
from sklearn.base import clone
from sklearn.ensemble import ExtraTreesClassifier
from sklearn.linear_model import LinearRegression
from sklearn.model_selection import GridSearchCV
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.tree import DecisionTreeClassifier

from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier
from sklearn_gmoe.export import export_onnx
from sklearn_gmoe.online import OnlinePredictor
from sklearn_gmoe.persistence import load, save
from sklearn_gmoe.network import Gate
from sklearn_gmoe.preprocessing import RunningStandardizer, WindowSummary, forecast_windows
from sklearn_gmoe.windows import WindowDataset

TINY = dict(gate_hidden=(16,), expert_hidden=8, window=3, horizon=4,
            targets=["l_shoe_fz", "r_shoe_fz"], max_epochs=2, random_state=0)
#: Declared up front: "jumping" is in no frame, so no classifier fit sees it.
CLASSES = ["jumping", "rotating", "standing", "walking"]


@pytest.fixture(scope="module")
def knn_model(recording):
    X, y = recording
    return GMoERegressorClassifier(gate=KNeighborsClassifier(5), gate_standardize="fit", classes=CLASSES,
                                   **TINY).fit(X, y)


@pytest.fixture(scope="module")
def running_model(recording):
    """Extra trees on the summaries of 6 frames standardized by their recording's statistics."""
    X, y = recording
    gate = make_pipeline(WindowSummary(X.shape[1]), ExtraTreesClassifier(10, random_state=0))
    return GMoERegressorClassifier(gate=gate, gate_window=6, gate_standardize="recording",
                                   **TINY).fit(X, y)


@pytest.fixture(scope="module")
def forest_model(recording):
    """gate="forest", on frames standardized by their recording's statistics."""
    X, y = recording
    return GMoERegressorClassifier(gate="forest", gate_standardize="recording", **TINY).fit(X, y)


@pytest.fixture(scope="module")
def summary_model(recording):
    """Extra trees on the summaries of 6 frames, two experts per action."""
    X, y = recording
    gate = make_pipeline(WindowSummary(X.shape[1]), ExtraTreesClassifier(10, random_state=0))
    return GMoERegressorClassifier(gate=gate, gate_window=6, experts_per_action=2,
                                   gate_standardize="fit", **TINY).fit(X, y)


def _windows(est, X, frames):
    """Each frame's last ``frames`` standardized frames, padded with the first, flattened
    oldest first (written here from the definition, not by the estimator's code)."""
    Xs = (X.to_numpy() - est.scaler_.mean_) / est.scaler_.scale_
    rows = np.maximum(np.arange(len(Xs))[:, None] + np.arange(-frames + 1, 1), 0)
    return Xs[rows].reshape(len(Xs), -1).astype(np.float32)


def _classifier_proba(est, X, frames):
    """``(n, horizon, classes)`` from the fitted classifier's own probabilities."""
    proba = est.gate_classifier_.predict_proba(_windows(est, X, frames))
    out = np.zeros((len(X), est.horizon, len(est.classes_)))
    for step, (p, classes) in enumerate(zip(proba, est.gate_classifier_.classes_)):
        out[:, step, classes] = p
    return out


def _uncorrected(est):
    """``est`` with the gate network's corrections at zero: the classifier's gate."""
    est = deepcopy(est)
    with torch.no_grad():
        est.module_.gate.dense[-1].weight.zero_()
        est.module_.gate.dense[-1].bias.zero_()
    return est


def test_probabilities_are_the_classifiers_corrected(knn_model, recording):
    X, _ = recording
    expected = _classifier_proba(knn_model, X, frames=3)
    # the trained corrections move the classifier's probabilities ...
    assert np.abs(knn_model.predict_action_proba(X) - expected).max() > 1e-3
    # ... which are the gate's without them
    est = _uncorrected(knn_model)
    proba = est.predict_action_proba(X)
    np.testing.assert_allclose(proba, expected, atol=1e-5)
    np.testing.assert_allclose(est.predict_proba(X), expected[:, 0], atol=1e-5)
    # columns in classes_ order, the action no window had at (about) 0
    assert list(est.classes_) == CLASSES
    assert proba[..., 0].max() < 1e-5
    np.testing.assert_allclose(proba.sum(-1), 1.0, atol=1e-6)
    assert est.predict_action(X).shape == (len(X), 4)


def test_classifier_weights_mix_the_experts(knn_model, recording):
    """A classifier certain of one action gives that action's expert's forecast alone."""
    X, _ = recording
    est = deepcopy(knn_model)
    windows = _windows(est, X, 3)
    # certain of "standing" (code 2) at every horizon step
    est.gate_classifier_ = KNeighborsClassifier(1).fit(windows[:2], [[2] * 4] * 2)
    Xs = (X.to_numpy()[7:10] - est.scaler_.mean_) / est.scaler_.scale_
    x = torch.as_tensor(Xs[None], dtype=torch.float32)
    module = est.module_.eval()
    with torch.no_grad():  # the experts alone, without any gate
        experts = module.experts(module.experts.states(x)) + module.shared_forecast(x)
    expected = est.units_.to_units(experts[2].numpy(), None)
    np.testing.assert_allclose(est.predict(X.iloc[:10])[-1], expected[0], rtol=1e-4, atol=1e-3)
    assert not np.allclose(est.predict(X.iloc[:10])[-1], knn_model.predict(X.iloc[:10])[-1])


def test_gate_window_and_experts_per_action(summary_model, recording):
    X, _ = recording
    assert summary_model.input_window_ == 6
    assert summary_model.gate_windows_.shape[1] == 6 * X.shape[1]
    summary_model = _uncorrected(summary_model)
    proba = summary_model.predict_action_proba(X)
    np.testing.assert_allclose(proba, _classifier_proba(summary_model, X, frames=6), atol=1e-5)
    # each action's probability split evenly between its two experts
    Xs = (X.to_numpy()[:6] - summary_model.scaler_.mean_) / summary_model.scaler_.scale_
    log_proba = np.log(np.maximum(proba[5], 1e-7)).reshape(1, -1)
    window = np.concatenate([Xs, np.repeat(log_proba, 6, 0)], axis=1)
    with torch.no_grad():
        weights = summary_model.module_.gate(torch.as_tensor(window[None], dtype=torch.float32))
    weights = weights.exp()[0].numpy().reshape(4, -1, 2)
    np.testing.assert_allclose(weights[..., 0], weights[..., 1], atol=1e-6)
    np.testing.assert_allclose(weights.sum(-1), proba[5], atol=1e-5)


def test_forest_gate_reads_its_long_window_and_its_last_second(forest_model, recording):
    X, _ = recording
    assert forest_model.input_window_ == 250  # FOREST_WINDOW frames, the network's 15
    trees = forest_model.gate_classifier_
    assert len(trees.estimators_) == 30 and trees.min_samples_leaf == 5
    # its features: each channel's summary over the last 250 frames and over the last 25
    Xs = (X.to_numpy() - forest_model.scaler_.mean_) / forest_model.scaler_.scale_
    frames = RunningStandardizer().transform(Xs)  # gate_standardize="recording"
    n = X.shape[1]
    first = forest_model.gate_windows_[0]
    assert first.shape == (9 * n,)
    t = int(np.flatnonzero(np.isclose(frames[:, 0], first[4 * n], atol=1e-5))[0])
    assert t < 249  # the first training windows: padded with the first frame, as in prediction
    window = frames[np.maximum(np.arange(t - 249, t + 1), 0)]
    np.testing.assert_allclose(first[:n], window.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(first[2 * n : 3 * n], window.min(0), atol=1e-5)
    np.testing.assert_allclose(first[5 * n : 6 * n], window[-25:].mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(first[8 * n :], window[-25:].max(0), atol=1e-5)
    # a recording shorter than the window is padded with its first frame, as online
    assert forest_model.predict_action_proba(X.iloc[:30]).shape == (30, 4, 3)


def test_window_summary():
    windows = np.arange(12.0).reshape(1, 12)  # 3 frames of 4 channels
    frames = windows.reshape(3, 4)
    summary = WindowSummary(4).fit_transform(windows)
    expected = np.concatenate([frames.mean(0), frames.std(0), frames[0], frames[2], frames[2]])
    np.testing.assert_allclose(summary[0], expected)
    with pytest.raises(ValueError, match="n_channels=5"):
        WindowSummary(5).fit(windows)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_window_summary_means_and_deviations_are_numpys_to_the_bit(dtype):
    # the forest's splits compare these features with thresholds: a last bit that differs
    # between the batch summaries and the online ones could send a window down another branch
    frames = (np.random.default_rng(0).normal(size=(7, 250, 3)) * 40 + 900).astype(dtype)
    summary = WindowSummary(3, recent=25).summarize(frames)
    for block, expected in ((0, frames.mean(1)), (1, frames.std(1)),
                            (5, frames[:, -25:].mean(1)), (6, frames[:, -25:].std(1))):
        np.testing.assert_array_equal(summary[:, 3 * block : 3 * block + 3], expected)


def _out_of_fold(est, Xs, actions, recording):
    """What ``_fit_gate`` gives the network beside each frame's window: the classifier's
    log-probabilities."""
    _, _, complete = forecast_windows(len(Xs), recording, est._input_window(), est.horizon, None)
    return est._fit_gate(Xs, actions, recording, complete, recording), complete


@pytest.mark.parametrize("n_recordings", [2, 1])
def test_out_of_fold_probabilities_never_use_their_own_labels(n_recordings):
    rng = np.random.default_rng(0)
    n, horizon = 600, 3
    Xs = rng.normal(size=(n, 4)).astype(np.float32)
    actions = np.repeat(rng.integers(0, 3, size=(n // 20, 1)), 20, axis=0)[:, [0] * horizon]
    recording = np.repeat(np.arange(2), n // 2) if n_recordings == 2 else np.zeros(n, int)
    est = GMoERegressorClassifier(gate=KNeighborsClassifier(5), window=2, horizon=horizon)
    est.n_features_in_, est.classes_ = 4, np.arange(3)
    before, complete = _out_of_fold(est, Xs, actions, recording)
    # the first recording relabelled at random; with one recording, the first of the
    # GATE_FOLDS folds of time blocks of the gate's window (2 frames) taken in turn
    if n_recordings == 2:
        first = recording == 0
    else:
        _, _, complete = forecast_windows(n, recording, est._input_window(), horizon, None)
        first = complete & ((np.cumsum(complete) - 1) // 2 % 5 == 0)
    relabelled = actions.copy()
    relabelled[first] = rng.integers(0, 3, size=(first.sum(), horizon))
    after, _ = _out_of_fold(est, Xs, relabelled, recording)
    held = first & complete
    np.testing.assert_array_equal(after[held], before[held])
    # ... while the others' do change: their classifier learned the new labels
    assert not np.array_equal(after[~first & complete], before[~first & complete])


def test_invalid_gate_is_a_clear_error(recording):
    X, y = recording
    for gate, got in [("tree", "got 'tree'"), (LinearRegression(), "LinearRegression, which has no")]:
        with pytest.raises(ValueError, match=f'gate must be "network" .* predict_proba.*{got}'):
            GMoERegressorClassifier(gate=gate, **TINY).fit(X, y)


def test_params_clone_and_grid_search(recording):
    X, y = recording
    est = GMoERegressorClassifier(gate=KNeighborsClassifier(5), **{**TINY, "max_epochs": 1})
    assert est.get_params()["gate__n_neighbors"] == 5
    est.set_params(gate__n_neighbors=3)
    assert est.gate.n_neighbors == 3 and not hasattr(est, "gate__n_neighbors")
    assert clone(est).gate.n_neighbors == 3 and clone(est).gate is not est.gate
    assert PAPER_GMOE["gate"] == "network" and GMoERegressorClassifier().gate == "forest"
    split = [(np.arange(1000), np.arange(1000, 1500))]
    search = GridSearchCV(est, {"gate__n_neighbors": [1, 15]}, cv=split, refit=False).fit(X, y)
    assert [p["gate__n_neighbors"] for p in search.cv_results_["params"]] == [1, 15]
    assert np.isfinite(search.cv_results_["mean_test_score"]).all()


@pytest.mark.parametrize("model", ["knn_model", "summary_model", "running_model", "forest_model"])
def test_model_file_round_trip(model, recording, tmp_path, request):
    est = request.getfixturevalue(model)
    X, _ = recording
    path = os.path.join(tmp_path, "model.safetensors")
    save(est, path)
    again = load(path)
    assert type(again.gate_classifier_) is type(est.gate_classifier_)
    np.testing.assert_allclose(again.predict_action_proba(X), est.predict_action_proba(X), atol=1e-6)
    np.testing.assert_allclose(again.predict(X), est.predict(X), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("model", ["knn_model", "summary_model", "running_model", "forest_model"])
def test_online_equals_batch(model, recording, request):
    est = request.getfixturevalue(model)
    X, _ = recording
    X = X.iloc[:40]
    predictor = OnlinePredictor(est)
    forecasts = [predictor.step(X.iloc[t]) for t in range(len(X))]
    np.testing.assert_allclose(np.stack([f.action_proba for f in forecasts]),
                               est.predict_action_proba(X), rtol=0, atol=1e-4)
    np.testing.assert_allclose(np.stack([f.motion for f in forecasts]), est.predict(X),
                               rtol=1e-4, atol=1e-4)


def test_onnx_export_refuses_a_classifier_gate(knn_model, tmp_path):
    with pytest.raises(ValueError, match="gate=KNeighborsClassifier"):
        export_onnx(knn_model, os.path.join(tmp_path, "model.onnx"))


def test_model_file_with_an_untrusted_classifier_needs_trusted(knn_model, recording, tmp_path):
    est = deepcopy(knn_model)
    est.gate = DecisionTreeClassifier(random_state=0)  # not on the TRUSTED list
    est.gate_classifier_ = est._fit_gate_classifier(est.gate_windows_, est.gate_actions_)
    path = os.path.join(tmp_path, "model.safetensors")
    save(est, path)
    name = "sklearn.tree._classes.DecisionTreeClassifier"
    with pytest.raises(ValueError, match=f"trusted=\\['{name}'\\]"):
        load(path)
    again = load(path, trusted=[name])
    X, _ = recording
    np.testing.assert_allclose(again.predict_action_proba(X), est.predict_action_proba(X), atol=1e-6)


def test_recording_standardization_reads_no_future_frame_and_restarts(running_model, recording):
    X, _ = recording
    proba = running_model.predict_action_proba(X.iloc[:600])
    # later frames do not change the earlier frames' actions
    changed = X.iloc[:600].copy()
    changed.iloc[300:] *= 3.0
    np.testing.assert_array_equal(running_model.predict_action_proba(changed)[:300], proba[:300])
    # a recording after another starts its own statistics: as if given alone
    both = pd.concat([X.iloc[1000:1400], X.iloc[:600]])
    groups = np.repeat([1, 0], [400, 600])
    np.testing.assert_allclose(running_model.predict_action_proba(both, groups)[400:], proba, atol=1e-6)
    # ... which the fit's standardization alone would not give: it reads the recording's
    assert not np.allclose(running_model.predict_action_proba(X.iloc[300:600]), proba[300:])
    # the classifier's windows are the recording's standardized frames
    Xs = (X.to_numpy() - running_model.scaler_.mean_) / running_model.scaler_.scale_
    frames = RunningStandardizer().transform(Xs)
    first = running_model.gate_windows_[0].reshape(6, -1)
    assert any(np.allclose(first, frames[np.maximum(np.arange(t - 5, t + 1), 0)], atol=1e-5)
               for t in range(200))


def test_the_gate_network_reads_the_fits_standardization(recording):
    X, y = recording
    params = {**TINY, "max_epochs": 1, "gate": "network"}
    a = GMoERegressorClassifier(**params).fit(X, y)  # gate_standardize="recording", the default
    b = GMoERegressorClassifier(gate_standardize="fit", **params).fit(X, y)
    np.testing.assert_array_equal(a.predict_action_proba(X.iloc[:300]), b.predict_action_proba(X.iloc[:300]))
    assert a.gate_classifier_ is None and OnlinePredictor(a)._running is None


def test_classifier_columns_travel_beside_the_windows():
    windows, gate = np.arange(24.0).reshape(2, 3, 4), np.array([[-1.0, -2.0], [-3.0, -4.0]])
    data = WindowDataset(windows, np.zeros((2, 5), int), np.zeros((2, 5, 1)), gate=gate)
    assert tuple(data.windows.shape) == (2, 3, 4)  # no column per frame kept
    x, _ = data[1]
    np.testing.assert_array_equal(x.numpy()[:, :4], windows[1])
    np.testing.assert_array_equal(x.numpy()[:, 4:], np.repeat(gate[1:], 3, axis=0))
    np.testing.assert_array_equal(data.inputs(np.array([1, 0])).numpy()[1, -1], [8, 9, 10, 11, -1, -2])
    part = data.subset(np.array([1]))
    np.testing.assert_array_equal(part.inputs(0).numpy(), x.numpy())


def test_an_untrained_correction_is_the_classifier():
    """The gate network's corrections start at zero: the gate is the classifier's split."""
    torch.manual_seed(0)
    gate = Gate(n_channels=2, window=3, horizon=4, n_experts=6, hidden=(8,), dropout=0.0,
                linear=False, classifier=3).eval()
    log_proba = torch.log_softmax(torch.randn(5, 4, 3), dim=-1)
    x = torch.cat([torch.randn(5, 3, 2), log_proba.reshape(5, 1, 12).expand(5, 3, 12)], dim=-1)
    with torch.no_grad():
        weights = gate(x).exp().reshape(5, 4, 3, 2)
    np.testing.assert_allclose(weights.sum(-1), log_proba.exp(), atol=1e-6)
    np.testing.assert_allclose(weights[..., 0], weights[..., 1], atol=1e-6)
    with torch.no_grad():  # a correction moves it
        gate.dense[-1].weight.normal_()
        assert not torch.allclose(gate(x).exp().reshape(5, 4, 3, 2).sum(-1), log_proba.exp(), atol=1e-3)
