"""Model files: identical predictions after loading, no code from the file, clear errors."""

import json

import numpy as np
import pytest
from safetensors import safe_open
from safetensors.torch import save_file
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier, load, save
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.preprocessing import BodyWeightNormalizer

TARGETS = ["jRightKnee_roty_val", "l_shoe_fz"]
SMALL = dict(window=3, horizon=4, targets=TARGETS, max_epochs=2, random_state=0)


@pytest.fixture(scope="module")
def recording():
    return make_recording(duration=30.0, random_state=0)


def gmoe(**kwargs):
    return GMoERegressorClassifier(**{**SMALL, "gate_hidden": (16,), "expert_hidden": 8, **kwargs})


def lstm(**kwargs):
    return LSTMRegressorClassifier(**{**SMALL, "action_hidden": (8,), "motion_hidden": (8,), **kwargs})


@pytest.mark.parametrize("make", [
    lambda: gmoe(),
    lambda: lstm(),
    lambda: make_pipeline(BodyWeightNormalizer(mass=70.0), gmoe(experts_per_action=2)),
    lambda: make_pipeline(StandardScaler().set_output(transform="pandas"), lstm()),
], ids=["gmoe", "lstm", "bodyweight-gmoe", "scaler-lstm"])
def test_a_loaded_model_predicts_identically(recording, tmp_path, make):
    X, y = recording
    model = make().fit(X, y)
    path = tmp_path / "model.safetensors"
    save(model, path)
    again = load(path)
    assert type(again) is type(model)
    for method in ("predict", "predict_proba"):
        np.testing.assert_array_equal(getattr(again, method)(X), getattr(model, method)(X))
    est, loaded = (m[-1] if hasattr(m, "steps") else m for m in (model, again))
    if hasattr(model, "steps"):
        for (name, step), (name_again, step_again) in zip(model.steps[:-1], again.steps[:-1]):
            assert name == name_again and type(step) is type(step_again)
            np.testing.assert_array_equal(step_again.transform(X), step.transform(X))
    np.testing.assert_array_equal(loaded.classes_, est.classes_)
    np.testing.assert_array_equal(loaded.feature_names_in_, est.feature_names_in_)
    assert loaded.get_params(deep=False).keys() == est.get_params(deep=False).keys()
    assert loaded.window == est.window and loaded.targets == est.targets
    assert [row["valid_mae"] for row in loaded.history_] == [row["valid_mae"] for row in est.history_]
    Xt = model[:-1].transform(X) if hasattr(model, "steps") else X
    assert loaded.evaluate(Xt, y) == est.evaluate(Xt, y)


def test_the_optimizer_state_is_saved_only_when_asked(recording, tmp_path):
    X, y = recording
    est = gmoe().fit(X, y)
    save(est, tmp_path / "small.safetensors")
    save(est, tmp_path / "full.safetensors", optimizer=True)
    with safe_open(tmp_path / "small.safetensors", framework="pt") as small:
        assert not [k for k in small.keys() if "/optimizer/" in k]
    # With it, training continues exactly where it stopped (frozen linear paths stay frozen).
    loaded = load(tmp_path / "full.safetensors")
    assert not loaded.module_.linear.weight.requires_grad
    for model in (est, loaded):
        model.set_params(warm_start=True, max_epochs=1).fit(X, y)
    np.testing.assert_array_equal(loaded.predict(X), est.predict(X))


def saved_contents(recording, path):
    """The tensors and metadata of a freshly saved small model, to tamper with."""
    X, y = recording
    save(gmoe(max_epochs=1).fit(X, y), path)
    with safe_open(path, framework="pt") as handle:
        return {k: handle.get_tensor(k) for k in handle.keys()}, handle.metadata()


def test_loading_runs_no_class_the_file_names_outside_the_libraries(recording, tmp_path):
    tensors, metadata = saved_contents(recording, tmp_path / "model.safetensors")
    header = json.loads(metadata["model"])
    header["estimator"]["class"] = "os.system"
    evil = tmp_path / "evil.safetensors"
    save_file(tensors, evil, metadata={**metadata, "model": json.dumps(header)})
    with pytest.raises(ValueError, match=r"evil.safetensors: names the class 'os.system', which a model file may not hold"):
        load(evil)


def test_files_that_are_not_models_are_clear_errors(recording, tmp_path):
    text = tmp_path / "notes.safetensors"
    text.write_text("not a model\n")
    with pytest.raises(ValueError, match=r"notes.safetensors: not a sklearn-gmoe model file"):
        load(text)
    bare = tmp_path / "bare.safetensors"
    save_file({}, bare)
    with pytest.raises(ValueError, match=r"bare.safetensors: not a sklearn-gmoe model file"):
        load(bare)
    tensors, metadata = saved_contents(recording, tmp_path / "model.safetensors")
    future = tmp_path / "future.safetensors"
    save_file(tensors, future, metadata={**metadata, "format_version": "99"})
    with pytest.raises(ValueError, match=r"future.safetensors: written in model file format '99'"):
        load(future)


def test_what_cannot_be_saved_safely_is_named(recording, tmp_path):
    X, y = recording
    with pytest.raises(ValueError, match="not fitted"):
        save(gmoe(), tmp_path / "m.safetensors")
    from skorch.callbacks import PrintLog

    with pytest.raises(ValueError, match=r"callbacks.*set_params\(callbacks=None\)"):
        save(gmoe(max_epochs=1, callbacks=[("log", PrintLog())]).fit(X, y), tmp_path / "m.safetensors")
    with pytest.raises(ValueError, match="not an estimator of sklearn-gmoe"):
        save(make_pipeline(StandardScaler()).fit(X), tmp_path / "m.safetensors")


class _Marker:
    """Unpickling this creates a file: the proof that a loader ran the file's code."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_a_pickle_that_would_run_code_is_never_unpickled(tmp_path, capsys):
    import joblib

    from sklearn_gmoe.cli import main

    marker = tmp_path / "code-ran"
    crafted = tmp_path / "model.safetensors"
    joblib.dump(_Marker(str(marker)), crafted)
    with pytest.raises(ValueError, match="model.safetensors: not a sklearn-gmoe model file"):
        load(crafted)
    log = tmp_path / "log.txt"
    X, y = make_recording(duration=4.0, random_state=0)
    X.assign(label=y).reset_index().to_csv(log, sep=" ", index=False)
    assert main(["evaluate", str(crafted), str(log)]) == 2
    assert "not a sklearn-gmoe model file" in capsys.readouterr().err
    assert not marker.exists()
