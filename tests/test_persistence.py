"""Model files: identical predictions after loading, no code from the file, clear errors."""

import json
import re

import numpy as np
import pytest
from safetensors import safe_open
from safetensors.torch import save_file
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier, load, save
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.persistence import TRUSTED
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
    assert set(named_classes(header_of(path))) <= set(TRUSTED)  # as written, on the list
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
    assert loaded.validation_ == est.validation_ == "time"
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


def header_of(path):
    with safe_open(path, framework="pt") as handle:
        return json.loads(handle.metadata()["model"])


def named_classes(value):
    """The names of classes (and functions) in a model file's header."""
    if isinstance(value, list):
        return [name for v in value for name in named_classes(v)]
    if not isinstance(value, dict):
        return []
    own = [value[key] for key in ("class", "__class__") if isinstance(value.get(key), str)]
    return own + [name for k, v in value.items() if k not in ("class", "__class__")
                  for name in named_classes(v)]


@pytest.fixture(scope="module")
def small_model(recording):
    """A small fitted GMoE, the one in ``small_file``: read it, never change it."""
    X, y = recording
    return gmoe(max_epochs=1).fit(X, y)


@pytest.fixture(scope="module")
def small_file(small_model, tmp_path_factory):
    """A small saved model (its path), to read and to tamper with."""
    path = tmp_path_factory.mktemp("saved") / "model.safetensors"
    save(small_model, path)
    return path


def saved_contents(path):
    """The tensors and metadata of a saved model file."""
    with safe_open(path, framework="pt") as handle:
        return {k: handle.get_tensor(k) for k in handle.keys()}, handle.metadata()


def tampered(small_file, path, edit, tensors=None):
    """A copy of the small model file at ``path`` whose header ``edit(header)`` changed (in
    place, or returning the new header), without a checksum, as earlier versions wrote files
    (and as anyone may write one)."""
    saved, metadata = saved_contents(small_file)
    metadata.pop("checksum")
    header = header_of(small_file)
    header = edit(header) or header
    save_file({**saved, **(tensors or {})}, path, metadata={**metadata, "model": json.dumps(header)})
    return path


def in_pipeline(*steps):
    """An edit making the small model the last step of a Pipeline after ``steps``."""
    def edit(header):
        return {"pipeline": {"params": {"memory": None, "verbose": False},
                             "steps": [*steps, ["estimator", "estimator", header["estimator"]]]}}
    return edit


def set_param(key, value):
    def edit(header):
        header["estimator"]["params"][key] = value
    return edit


FUNCTION = "sklearn.datasets._svmlight_format_io.dump_svmlight_file"  # where it is defined
REEXPORTED_FUNCTION = "sklearn.datasets.dump_svmlight_file"
FUNCTION_TRANSFORMER = "sklearn.preprocessing._function_transformer.FunctionTransformer"
#: torch.load, reachable as an attribute of scikit-learn: a name that is not where it is defined
REEXPORTED = "sklearn.externals.array_api_compat.torch.load"


def function_step(marker, name=FUNCTION):
    """The issue's step: a FunctionTransformer writing a file at ``marker`` when it transforms."""
    return ["run", "transformer", {
        "class": FUNCTION_TRANSFORMER,
        "params": {"func": {"__class__": name},
                   "kw_args": {"__dict__": {"f": str(marker), "y": [0, 0, 0]}}},
        "fitted": {}, "output": None}]


def test_loading_runs_no_class_the_file_names_outside_the_libraries(small_file, tmp_path):
    evil = tampered(small_file, tmp_path / "evil.safetensors",
                    lambda header: header["estimator"].update({"class": "os.system"}))
    with pytest.raises(ValueError, match=r"evil.safetensors: names 'os.system', which a model "
                                         r"file may not hold unless you trust it.*trusted=\['os.system'\]"):
        load(evil)


def test_a_function_transformer_step_is_refused_unless_trusted(recording, small_file, tmp_path):
    import sklearn.datasets
    from sklearn.preprocessing import FunctionTransformer

    X, _ = recording
    marker = tmp_path / "written-by-the-file.txt"
    crafted = tampered(small_file, tmp_path / "crafted.safetensors", in_pipeline(function_step(marker)))
    with pytest.raises(ValueError, match=rf"crafted.safetensors: names '{FUNCTION_TRANSFORMER}'.*"
                                         rf"trusted=\['{FUNCTION_TRANSFORMER}'\]"):
        load(crafted)
    # Trusting the class is not enough: its func= is a function, refused unless trusted too.
    with pytest.raises(ValueError, match=rf"crafted.safetensors: names '{FUNCTION}'"):
        load(crafted, trusted=[FunctionTransformer])
    assert not marker.exists()
    # Both trusted (the objects, or their names): it loads, and the step does what it says.
    for trusted in ([FunctionTransformer, sklearn.datasets.dump_svmlight_file],
                    [FUNCTION_TRANSFORMER, FUNCTION]):
        model = load(crafted, trusted=trusted)
        assert type(model[0]) is FunctionTransformer
        assert model[0].func is sklearn.datasets.dump_svmlight_file
        assert not marker.exists()
    model[0].transform(X.iloc[:3])
    assert marker.exists()


def test_a_function_as_a_parameter_is_refused_unless_trusted(recording, small_file, tmp_path):
    import sklearn.datasets

    crafted = tampered(small_file, tmp_path / "function.safetensors",
                       set_param("iterator_train__collate_fn", {"__class__": FUNCTION}))
    with pytest.raises(ValueError, match=rf"function.safetensors: names '{FUNCTION}', which a "
                                         rf"model file may not hold.*trusted=\['{FUNCTION}'\]"):
        load(crafted)
    loaded = load(crafted, trusted=[sklearn.datasets.dump_svmlight_file])
    assert loaded.iterator_train__collate_fn is sklearn.datasets.dump_svmlight_file
    # A class as a parameter value must be on the list too (as optimizer=torch.optim.Adam is).
    for name in (FUNCTION, "sklearn.linear_model._base.LinearRegression", "torch.optim.lbfgs.LBFGS"):
        crafted = tampered(small_file, tmp_path / "optimizer.safetensors",
                           set_param("optimizer", {"__class__": name}))
        with pytest.raises(ValueError, match=rf"optimizer.safetensors: names '{name}'"):
            load(crafted)


def test_a_reexported_name_is_refused_even_for_a_trusted_object(small_file, tmp_path):
    import sklearn.datasets
    import torch

    assert _resolves(REEXPORTED) is torch.load  # a real route to torch.load on this installation
    for edit in (set_param("optimizer", {"__class__": REEXPORTED}),
                 lambda header: header["estimator"].update({"class": REEXPORTED}),
                 in_pipeline(["load", "transformer", {"class": REEXPORTED, "params": {},
                                                      "fitted": {}, "output": None}])):
        crafted = tampered(small_file, tmp_path / "reexport.safetensors", edit)
        with pytest.raises(ValueError, match=rf"reexport.safetensors: names '{REEXPORTED}'.*"
                                             rf"where it is defined"):
            load(crafted)
        with pytest.raises(ValueError, match=rf"reexport.safetensors: names '{REEXPORTED}'"):
            load(crafted, trusted=[torch.load])  # trusted where it is defined, not there
    # A trusted function named where it is not defined: refused; accepted by that very name.
    marker = tmp_path / "marker.txt"
    crafted = tampered(small_file, tmp_path / "reexport.safetensors",
                       in_pipeline(function_step(marker, name=REEXPORTED_FUNCTION)))
    with pytest.raises(ValueError, match=rf"names '{REEXPORTED_FUNCTION}'"):
        load(crafted, trusted=[FUNCTION_TRANSFORMER, sklearn.datasets.dump_svmlight_file])
    model = load(crafted, trusted=[FUNCTION_TRANSFORMER, REEXPORTED_FUNCTION])
    assert model[0].func is sklearn.datasets.dump_svmlight_file


def _resolves(name):
    import importlib

    module, _, attribute = name.rpartition(".")
    return getattr(importlib.import_module(module), attribute)


def test_what_is_not_a_class_of_its_kind_is_refused(small_file, tmp_path):
    attribute = "sklearn_gmoe.persistence.FORMAT"  # a string, not a class
    crafted = tampered(small_file, tmp_path / "attribute.safetensors",
                       set_param("optimizer", {"__class__": attribute}))
    with pytest.raises(ValueError, match=rf"attribute.safetensors: names '{attribute}', which a "
                                         r"model file may not hold"):
        load(crafted)
    with pytest.raises(ValueError, match=rf"attribute.safetensors: names '{attribute}', given to "
                                         r"trusted=, which is a str, neither a class nor a function"):
        load(crafted, trusted=[attribute])
    # Classes of the list in the wrong place are refused before they are built.
    crafted = tampered(small_file, tmp_path / "kind.safetensors",
                       lambda header: header["estimator"].update({"class": "torch.optim.adam.Adam"}))
    with pytest.raises(ValueError, match=r"kind.safetensors: 'torch.optim.adam.Adam' is not an "
                                         r"estimator of sklearn-gmoe"):
        load(crafted)
    crafted = tampered(small_file, tmp_path / "kind.safetensors", in_pipeline(
        ["step", "transformer", {"class": "torch.optim.adam.Adam", "params": {}, "fitted": {}}]))
    with pytest.raises(ValueError, match=r"kind.safetensors: 'torch.optim.adam.Adam' is not a "
                                         r"transformer"):
        load(crafted)
    with pytest.raises(ValueError, match=rf"kind.safetensors: names '{FUNCTION}' as a class, but "
                                         r"it is a function"):
        load(tampered(small_file, tmp_path / "kind.safetensors", in_pipeline(
            ["step", "transformer", {"class": FUNCTION, "params": {}, "fitted": {}}])),
             trusted=[FUNCTION])
    # Any scikit-learn estimator is not a step; an attribute save never writes is not set.
    crafted = tampered(small_file, tmp_path / "step.safetensors", in_pipeline(
        ["lr", "transformer", {"class": "sklearn.linear_model._base.LinearRegression",
                               "params": {}, "fitted": {}}]))
    with pytest.raises(ValueError, match=r"step.safetensors: names 'sklearn.linear_model._base."
                                         r"LinearRegression', which a model file may not hold"):
        load(crafted)
    crafted = tampered(small_file, tmp_path / "attr.safetensors",
                       lambda header: header["estimator"]["scaler"]["fitted"].update(
                           {"transform": {"__class__": "torch.optim.adam.Adam"}}))
    with pytest.raises(ValueError, match=r"attr.safetensors: sets the attribute 'transform' of a "
                                         r"StandardScaler"):
        load(crafted)


def test_damaged_headers_and_bad_trusted_lists_are_clear_errors(small_file, tmp_path):
    crafted = tampered(small_file, tmp_path / "damaged.safetensors",
                       lambda header: header["estimator"].pop("params") and None)
    with pytest.raises(ValueError, match=r"damaged.safetensors: a damaged or incompatible model "
                                         r"file header \(KeyError: 'params'\)"):
        load(crafted)
    crafted = tampered(small_file, tmp_path / "unknown.safetensors", set_param("no_such", 1))
    with pytest.raises(ValueError, match=r"unknown.safetensors: .*no_such"):
        load(crafted)
    with pytest.raises(TypeError, match="trusted= takes a list"):
        load(small_file, trusted="os.system")
    with pytest.raises(TypeError, match="trusted= takes classes, functions or dotted names"):
        load(small_file, trusted=[3])


def test_files_written_before_still_load(recording, small_file, tmp_path):
    """Files of earlier versions name their classes as today's save does; they load as before,
    also when the classes' modules are spelled out (in case a later library moves them)."""
    X, _ = recording
    expected = load(small_file).predict(X)
    names = named_classes(header_of(small_file))
    assert {"sklearn_gmoe.estimator.GMoERegressorClassifier", "sklearn_gmoe.network.GMoENetwork",
            "sklearn_gmoe.network.GuidedLoss", "torch.optim.adam.Adam",
            "torch.utils.data.dataloader.DataLoader", "skorch.dataset.Dataset",
            "sklearn.preprocessing._data.StandardScaler"} == set(names)

    def old_names(header):  # the names as sklearn-gmoe 0.x wrote them, literally
        est = header["estimator"]
        est["class"] = "sklearn_gmoe.estimator.GMoERegressorClassifier"
        est["scaler"]["class"] = "sklearn.preprocessing._data.StandardScaler"
        for key, name in (("module", "sklearn_gmoe.network.GMoENetwork"),
                          ("criterion", "sklearn_gmoe.network.GuidedLoss"),
                          ("optimizer", "torch.optim.adam.Adam"),
                          ("iterator_train", "torch.utils.data.dataloader.DataLoader"),
                          ("iterator_valid", "torch.utils.data.dataloader.DataLoader"),
                          ("dataset", "skorch.dataset.Dataset")):
            est["params"][key] = {"__class__": name}
        est["normalizer"] = None

    old = tampered(small_file, tmp_path / "old.safetensors", old_names)
    np.testing.assert_array_equal(load(old).predict(X), expected)
    # Public names of the listed classes are on the list too.
    public = tampered(small_file, tmp_path / "public.safetensors",
                      set_param("optimizer", {"__class__": "torch.optim.Adam"}))
    np.testing.assert_array_equal(load(public).predict(X), expected)


def test_files_that_are_not_models_are_clear_errors(small_file, tmp_path):
    text = tmp_path / "notes.safetensors"
    text.write_text("not a model\n")
    with pytest.raises(ValueError, match=r"notes.safetensors: not a sklearn-gmoe model file"):
        load(text)
    bare = tmp_path / "bare.safetensors"
    save_file({}, bare)
    with pytest.raises(ValueError, match=r"bare.safetensors: not a sklearn-gmoe model file"):
        load(bare)
    tensors, metadata = saved_contents(small_file)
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


def test_the_frame_rate_is_saved_and_loaded(recording, small_file, tmp_path):
    X, _ = recording
    assert header_of(small_file)["estimator"]["fitted"]["frame_rate_"] == 25.0
    assert load(small_file).frame_rate_ == 25.0

    def at(rate):
        def edit(header):
            header["estimator"]["fitted"]["frame_rate_"] = rate
            header["estimator"]["params"]["frame_rate"] = rate
        return edit

    slow = load(tampered(small_file, tmp_path / "slow.safetensors", at(6.25)))
    assert slow.frame_rate_ == 6.25 and slow.frame_rate == 6.25
    with pytest.warns(UserWarning, match="X is sampled at 25 Hz, the model was trained at 6.25 Hz"):
        slow.predict(X.iloc[:50])


def test_files_written_before_the_frame_rate_load_at_25_hz(recording, small_file, tmp_path):
    import warnings

    X, _ = recording

    def without(header):
        del header["estimator"]["fitted"]["frame_rate_"]
        del header["estimator"]["params"]["frame_rate"]

    old = load(tampered(small_file, tmp_path / "old.safetensors", without))
    assert not hasattr(old, "frame_rate_") and old.frame_rate is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(old.predict(X), load(small_file).predict(X))
    with pytest.warns(UserWarning, match="X is sampled at 6.25 Hz, the model was trained at 25 Hz"):
        old.predict(X.iloc[::4])


def public_fitted(est):
    """The names of the public fitted attributes of ``est`` (scikit-learn's ``name_``)."""
    return {name for name in vars(est) if name.endswith("_") and not name.startswith("_")}


def assert_same_value(got, expected, name):
    if isinstance(expected, np.generic):  # numpy's scalars come back as Python's
        expected = expected.item()
    if isinstance(expected, np.ndarray):
        assert isinstance(got, np.ndarray) and got.dtype == expected.dtype, name
        np.testing.assert_array_equal(got, expected, err_msg=name)
    else:
        assert type(got) is type(expected) and got == expected, name


#: What skorch builds again on load (the network, its loss and optimizer, its bookkeeping): the
#: same objects, not the same values; the weights are the predictions' test.
REBUILT = {"module_", "criterion_", "optimizer_", "callbacks_", "prefixes_", "gate_classifier_",
           "cuda_dependent_attributes_", "init_context_", "initialized_", "virtual_params_"}


def test_every_fitted_attribute_is_restored_by_load(recording, small_model, tmp_path):
    X, _ = recording
    est = small_model
    # A fitted attribute the package may add in fit one day, under no list of save's.
    est.added_in_fit_ = np.array([0.5, 2.0])
    try:
        save(est, tmp_path / "model.safetensors")
    finally:
        del est.added_in_fit_
    loaded = load(tmp_path / "model.safetensors")
    assert public_fitted(loaded) == public_fitted(est) | {"added_in_fit_"}
    np.testing.assert_array_equal(loaded.added_in_fit_, [0.5, 2.0])
    for name in sorted(public_fitted(est) - REBUILT - {"history_", "scaler_", "normalizer_"}):
        assert_same_value(getattr(loaded, name), getattr(est, name), name)
    assert list(loaded.history_) == list(est.history_)
    for name in ("mean_", "scale_", "var_", "n_samples_seen_"):
        assert_same_value(getattr(loaded.scaler_, name), getattr(est.scaler_, name), name)
    assert loaded.normalizer_ is est.normalizer_ is None
    for name in REBUILT & public_fitted(est):
        assert type(getattr(loaded, name)) is type(getattr(est, name)), name
    np.testing.assert_array_equal(loaded.predict(X), est.predict(X))


def test_saving_into_a_missing_folder_names_the_folder(small_model, tmp_path):
    missing = tmp_path / "missing_dir"
    with pytest.raises(FileNotFoundError, match=rf"the folder {re.escape(str(missing))} does not "
                                                r"exist"):
        save(small_model, missing / "m.safetensors")
    assert not missing.exists()


def test_saving_an_unfitted_estimator_says_it_is_not_fitted(recording, tmp_path):
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError, match="This GMoERegressorClassifier is not fitted yet: "
                                             "call fit before save") as error:
        save(gmoe(), tmp_path / "m.safetensors")
    assert "step" not in str(error.value)
    X, _ = recording
    scaled = make_pipeline(StandardScaler().fit(X), lstm())
    with pytest.raises(NotFittedError, match="The Pipeline's step 'lstmregressorclassifier', a "
                                             "LSTMRegressorClassifier, is not fitted yet"):
        save(scaled, tmp_path / "m.safetensors")
    assert not (tmp_path / "m.safetensors").exists()


@pytest.mark.parametrize("compress", [0, 3, "gzip"], ids=["plain", "zlib", "gzip"])
def test_a_joblib_file_is_named_a_pickle_to_load_only_if_trusted(small_model, tmp_path, compress):
    import joblib

    path = tmp_path / "x.joblib"
    joblib.dump(small_model, path, compress=compress)
    with pytest.raises(ValueError, match=r"x.joblib: not a sklearn-gmoe model file: it is a "
                                         r"(compressed )?joblib .*only if you trust the file, load "
                                         r"it with joblib.load") as error:
        load(path)
    assert "header too large" not in str(error.value)


def flip_bit(path, offset, bit=0x01):
    data = bytearray(path.read_bytes())
    data[offset] ^= bit
    path.write_bytes(bytes(data))


def header_bounds(path):
    """``(start, stop)`` bytes of the safetensors header (JSON) of the file at ``path``."""
    length = int.from_bytes(path.read_bytes()[:8], "little")
    return 8, 8 + length


def test_a_corrupted_file_is_refused_by_its_checksum(recording, small_file, tmp_path):
    import shutil

    X, _ = recording
    assert saved_contents(small_file)[1]["checksum"].startswith("sha256:")
    _, stop = header_bounds(small_file)
    size = small_file.stat().st_size
    # one bit in the data of the tensors: the weights' last bytes, a float of one weight
    weights = tmp_path / "weights.safetensors"
    shutil.copy(small_file, weights)
    flip_bit(weights, size - 3)
    # one bit in the JSON: max_epochs 1 becomes 0, still a valid header
    header = tmp_path / "header.safetensors"
    shutil.copy(small_file, header)
    at = small_file.read_bytes().index(b'max_epochs\\": 1') + len(b'max_epochs\\": ')
    assert stop > at
    flip_bit(header, at)
    assert json.loads(saved_contents(header)[1]["model"])["estimator"]["params"]["max_epochs"] == 0
    for corrupted in (weights, header):
        with pytest.raises(ValueError, match=rf"{corrupted.name}: the file is corrupted: its "
                                             r"contents do not match the checksum .*\(SHA-256 "
                                             r"mismatch\)"):
            load(corrupted)
    # A file written before the checksum, without one, loads as it did.
    tensors, metadata = saved_contents(small_file)
    del metadata["checksum"]
    old = tmp_path / "old.safetensors"
    save_file(tensors, old, metadata=metadata)
    np.testing.assert_array_equal(load(old).predict(X), load(small_file).predict(X))
