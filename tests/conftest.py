"""Test-wide settings."""

import matplotlib
import torch

# The tests train tiny networks, for which one thread is fastest and is immune to the
# oversubscription of a busy 2-core CI machine.
torch.set_num_threads(1)
matplotlib.use("Agg")


# ------------------------------------------------------------------------------------------
# Shared fitted models, built once for the whole session so that the test modules that read
# them (one per package module) cost no more than one module did.
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from sklearn.pipeline import Pipeline  # noqa: E402
from sklearn.preprocessing import FunctionTransformer  # noqa: E402


# (the package is imported in the fixtures, so that a broken import fails its tests only)

#: The experiment of test_experiment, test_references and test_reporting: its window and horizon.
EXPERIMENT_WINDOW, EXPERIMENT_HORIZON = 5, 5


def _tiny_experiment_networks():
    from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier

    return {
        "GMoE": GMoERegressorClassifier(gate_hidden=(16,), expert_hidden=8),
        "LSTM": LSTMRegressorClassifier(action_hidden=(16, 8), motion_hidden=(16, 8)),
    }


@pytest.fixture
def tiny_networks():
    """A function giving new unfitted networks, those of ``experiment_result``."""
    return _tiny_experiment_networks


@pytest.fixture(scope="session")
def experiment_recording():
    from sklearn_gmoe.datasets import make_recording

    return make_recording(duration=40.0, random_state=3)


@pytest.fixture(scope="session")
def experiment_result(experiment_recording):
    """run_experiment with two tiny networks, two trials of 2 epochs, window 5, horizon 5."""
    from sklearn_gmoe.experiment import run_experiment

    X, y = experiment_recording
    return run_experiment(X, y, trials=2, networks=_tiny_experiment_networks(), max_epochs=2,
                          window=EXPERIMENT_WINDOW, horizon=EXPERIMENT_HORIZON, random_state=0)


#: The channels the online, export and replay tests forecast.
ONLINE_TARGETS = ["jRightKnee_roty_val", "jLeftHip_roty_vel", "l_shoe_fz", "r_shoe_tx"]
#: The gate network (the models the ONNX export takes); "gmoe-forest" is the default's gate.
_ONLINE_TINY = dict(window=5, horizon=5, targets=ONLINE_TARGETS, max_epochs=2, random_state=0,
                    gate="network")


def _online_frames_for(model, X):
    if model == "body-mass-channel":  # two subjects, one after the other
        return X.assign(body_mass=np.where(np.arange(len(X)) < len(X) // 3, 79.0, 61.5))
    return X.to_numpy() if model == "lstm-array" else X


def _batch_outputs(estimator, X):
    """The estimator's predictions for every frame of X: action probabilities, motion, actions
    and the motion's standard deviation (None without uncertainty)."""
    final = estimator
    if isinstance(estimator, Pipeline):  # a Pipeline routes predict only
        final, X = estimator[-1], estimator[:-1].transform(X)
    std = final.predict(X, return_std=True)[1] if getattr(final, "uncertainty", False) else None
    return final.predict_action_proba(X), final.predict(X), final.predict_action(X), std


@pytest.fixture(scope="session")
def online_recording():
    from sklearn_gmoe.datasets import make_recording

    X, y = make_recording(duration=20.0, random_state=1)
    assert y.nunique() > 2  # several actions, so that the mixture matters
    return X, y


@pytest.fixture(scope="session")
def frames_for():
    """``frames_for(name, X)``: the frames of ``X`` as the model ``online_models[name]`` takes them."""
    return _online_frames_for


@pytest.fixture(scope="session")
def batch_outputs():
    """``batch_outputs(estimator, X)``: (action proba, motion, actions, std or None) of X."""
    return _batch_outputs


@pytest.fixture(scope="session")
def online_models(online_recording):
    """Small fitted models: the ways a model reaches the online predictor and the export."""
    from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier
    from sklearn_gmoe.preprocessing import BodyWeightNormalizer

    X, y = online_recording
    target_positions = [X.columns.get_loc(name) for name in ONLINE_TARGETS]
    normalizer = BodyWeightNormalizer(mass=79.0).fit(X)
    tiny = _ONLINE_TINY
    # A normalization in a transformer the predictor knows nothing of.
    generic = Pipeline([
        ("normalize", FunctionTransformer(normalizer.transform).fit(X)),
        ("gmoe", GMoERegressorClassifier(gate_hidden=(32,), expert_hidden=8, **tiny)),
    ]).fit(X, y)
    return {
        "gmoe": GMoERegressorClassifier(gate_hidden=(32,), expert_hidden=8, **tiny).fit(X, y),
        # The paper's absolute experts, without the residual and the linear path.
        "gmoe-absolute": GMoERegressorClassifier(
            gate_hidden=(32,), expert_hidden=8, residual=False, linear_path=None, **tiny
        ).fit(X, y),
        # The default's action model: the forest on recording-standardized frames.
        "gmoe-forest": GMoERegressorClassifier(
            gate_hidden=(32,), expert_hidden=8, **{**tiny, "gate": "forest"}).fit(X, y),
        # Two gate layers (two batch norms to fold) and two experts per action.
        "gmoe-2x2": GMoERegressorClassifier(
            gate_hidden=(32, 16), expert_hidden=8, experts_per_action=2, **tiny
        ).fit(X, y),
        # The linear path reads 8 frames, the gate and the experts 5: the input window is 8.
        "gmoe-long-linear": GMoERegressorClassifier(
            gate_hidden=(32,), expert_hidden=8, linear_window=8, **tiny
        ).fit(X, y),
        # Fitted on an array: frames without channel names.
        "lstm-array": LSTMRegressorClassifier(
            action_hidden=(16, 8), motion_hidden=(16, 8),
            **{**{k: v for k, v in tiny.items() if k != "gate"}, "targets": target_positions}
        ).fit(X.to_numpy(), y.to_numpy()),
        # The body-weight normalization inside: one mass, or a channel with each frame's.
        "body-mass": GMoERegressorClassifier(gate_hidden=(32,), expert_hidden=8, body_mass=79.0,
                                             **tiny).fit(X, y),
        "body-mass-channel": GMoERegressorClassifier(
            gate_hidden=(32,), expert_hidden=8, body_mass="body_mass", **tiny
        ).fit(_online_frames_for("body-mass-channel", X), y),
        "pipeline-generic": generic,
    }


# ------------------------------------------------------------------------------------------
# The estimators' tests (test_base, test_estimator, test_validation, test_callbacks, test_linear,
# test_windows, test_units): one recording, one small fitted GMoE, and small estimators.
class _SmallEstimators:
    """``small(kind, **params)``: a small GMoE (``"gmoe"``) or LSTM (``"lstm"``) of window 5 and
    horizon 5 on four of the recording's channels, 2 epochs, seed 0. The GMoE's gate is the
    gate network, whose training these tests follow (``test_gate_classifier`` tests the
    classifier gates, ``"forest"`` among them)."""

    targets = ["jRightKnee_roty_val", "jLeftHip_roty_val", "l_shoe_fz", "r_shoe_fz"]
    params = dict(window=5, horizon=5, targets=targets, max_epochs=2, random_state=0)
    gmoe = dict(params, gate_hidden=(16,), expert_hidden=8, gate="network")
    lstm = dict(params, action_hidden=(16, 8), motion_hidden=(16, 8))

    def __call__(self, kind, **kwargs):
        from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier

        if kind == "gmoe":
            return GMoERegressorClassifier(**{**self.gmoe, **kwargs})
        return LSTMRegressorClassifier(**{**self.lstm, **kwargs})


@pytest.fixture(scope="session")
def small():
    return _SmallEstimators()


@pytest.fixture(scope="session")
def recording():
    """60 s of the synthetic recording (1500 frames, 4 actions)."""
    from sklearn_gmoe.datasets import make_recording

    return make_recording(duration=60.0, random_state=0)


@pytest.fixture(scope="session")
def fitted(recording, small):
    """``small("gmoe")`` fitted on ``recording``: read it, never fit it again."""
    X, y = recording
    return small("gmoe").fit(X, y)
