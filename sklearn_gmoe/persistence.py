"""Model files that run no code when loaded: tensors in safetensors, everything else in JSON.

:func:`save` writes one ``.safetensors`` file holding a fitted estimator of this package, or a
Pipeline of scikit-learn's and this package's transformers ending in one, and :func:`load`
reads it back. The network's weights (and, if asked, the optimizer's state) are tensors; the
parameters, the fitted attributes (classes, scaler, channel names, ...) and the training history
are JSON in the file's header, with a SHA-256 checksum of both that :func:`load` verifies.
Loading never unpickles anything, unlike ``joblib.load``, which runs whatever code a file holds
(use joblib only for files you trust), and builds only the classes on an explicit list,
``TRUSTED`` (the estimators of this package, their networks and loss, the transformers,
optimizers, data loader and dataset they save), each named where it is defined; any other
class or function a file names is refused unless given to ``trusted=``.

A classifier ``gate`` is stored as its parameters (JSON) and the windows and actions it was
fitted on (``gate_windows_``, ``gate_actions_``: tensors), and fitted again on load: the same
classifier for a deterministic one (k-neighbors) or one with an integer ``random_state``.
The usual classifiers and :class:`~sklearn_gmoe.preprocessing.WindowSummary` are trusted;
another loads with ``trusted=``.

The weights are written from CPU copies, wherever the network was fitted, and are read onto
the CPU, then moved to the estimator's ``device``: a model fitted on a GPU (``device="cuda"``)
loads and predicts on a machine without one, with ``device="cpu"`` and a warning
(``load(path, device="cpu")`` asks for it).
"""

import functools
import hashlib
import importlib
import json
import os
import types
import warnings

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from sklearn.base import BaseEstimator
from sklearn.exceptions import NotFittedError
from sklearn.pipeline import Pipeline
from skorch.exceptions import DeviceWarning
from skorch.history import History

from . import __version__

__all__ = ["save", "load"]

FORMAT = "sklearn-gmoe"
FORMAT_VERSION = "1"

# The packages of the classes save writes as parameter values (module + qualified name).
_PACKAGES = ("sklearn.", "sklearn_gmoe.", "skorch.", "torch.optim.", "torch.nn.", "torch.utils.data.")

#: The classes a model file may name without ``trusted=``: ``{name in files: public name}``. The
#: names in files are those :func:`save` writes (the class's module and qualified name; files of
#: every earlier version hold the same); the class is imported from its public name, and a file
#: may also give that, or where the class is defined in this installation. Derived from the
#: headers of the estimators, Pipelines and optimizers that save writes. Read-only: pass more
#: to ``load(path, trusted=[...])``.
TRUSTED = types.MappingProxyType({
    # the estimators of this package, their networks and loss
    "sklearn_gmoe.estimator.GMoERegressorClassifier": "sklearn_gmoe.GMoERegressorClassifier",
    "sklearn_gmoe.estimator.LSTMRegressorClassifier": "sklearn_gmoe.LSTMRegressorClassifier",
    "sklearn_gmoe.network.GMoENetwork": "sklearn_gmoe.network.GMoENetwork",
    "sklearn_gmoe.network.LSTMNetwork": "sklearn_gmoe.network.LSTMNetwork",
    "sklearn_gmoe.network.GuidedLoss": "sklearn_gmoe.network.GuidedLoss",
    # transformers: the estimators' scaler_ and normalizer_, and Pipeline steps before them
    "sklearn_gmoe.preprocessing.BodyWeightNormalizer":
        "sklearn_gmoe.preprocessing.BodyWeightNormalizer",
    "sklearn_gmoe.preprocessing.SlidingWindows": "sklearn_gmoe.preprocessing.SlidingWindows",
    "sklearn.preprocessing._data.StandardScaler": "sklearn.preprocessing.StandardScaler",
    "sklearn.preprocessing._data.MinMaxScaler": "sklearn.preprocessing.MinMaxScaler",
    "sklearn.preprocessing._data.MaxAbsScaler": "sklearn.preprocessing.MaxAbsScaler",
    "sklearn.preprocessing._data.RobustScaler": "sklearn.preprocessing.RobustScaler",
    # classifier gates (the parameter gate=, refitted on load) and what their Pipelines hold
    "sklearn.neighbors._classification.KNeighborsClassifier": "sklearn.neighbors.KNeighborsClassifier",
    "sklearn.ensemble._forest.ExtraTreesClassifier": "sklearn.ensemble.ExtraTreesClassifier",
    "sklearn.ensemble._forest.RandomForestClassifier": "sklearn.ensemble.RandomForestClassifier",
    "sklearn.linear_model._logistic.LogisticRegression": "sklearn.linear_model.LogisticRegression",
    "sklearn.pipeline.Pipeline": "sklearn.pipeline.Pipeline",
    "sklearn_gmoe.preprocessing.WindowSummary": "sklearn_gmoe.preprocessing.WindowSummary",
    # optimizers (the parameter optimizer=)
    "torch.optim.adam.Adam": "torch.optim.Adam",
    "torch.optim.adamw.AdamW": "torch.optim.AdamW",
    "torch.optim.sgd.SGD": "torch.optim.SGD",
    "torch.optim.rmsprop.RMSprop": "torch.optim.RMSprop",
    "torch.optim.adagrad.Adagrad": "torch.optim.Adagrad",
    "torch.optim.adadelta.Adadelta": "torch.optim.Adadelta",
    "torch.optim.adamax.Adamax": "torch.optim.Adamax",
    "torch.optim.nadam.NAdam": "torch.optim.NAdam",
    "torch.optim.radam.RAdam": "torch.optim.RAdam",
    # skorch's data loader and dataset (iterator_train=, iterator_valid=, dataset=)
    "torch.utils.data.dataloader.DataLoader": "torch.utils.data.DataLoader",
    "skorch.dataset.Dataset": "skorch.dataset.Dataset",
})


def _is_network_estimator(obj):
    from .base import ForecastNet

    return isinstance(obj, ForecastNet)


def _class_name(cls):
    return f"{cls.__module__}.{cls.__qualname__}"


def _import(name):
    """The object at the dotted ``name`` (a module, then attributes), or None."""
    parts = name.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attribute in parts[cut:]:
                obj = getattr(obj, attribute)
        except AttributeError:
            return None
        return obj
    return None


@functools.lru_cache(maxsize=1)
def _builtin_trusted():
    """``{name: class}`` of :data:`TRUSTED`: the names in files, the public ones, where defined."""
    names = {}
    for written, public in TRUSTED.items():
        cls = _import(public)
        if isinstance(cls, type):  # an optimizer this PyTorch lacks is simply not there
            names[written] = names[public] = names[_class_name(cls)] = cls
    return names


def _trusted_names(trusted):
    """``{name: object}`` a file may name: :data:`TRUSTED` and ``trusted`` (None: to import)."""
    names = dict(_builtin_trusted())
    if trusted is None:
        return names
    if isinstance(trusted, (str, type)) or callable(trusted) or not hasattr(trusted, "__iter__"):
        raise TypeError(f"trusted= takes a list of classes, functions or dotted names, not a "
                        f"{type(trusted).__name__}: trusted=[{trusted!r}]")
    for item in trusted:
        if isinstance(item, str):
            names.setdefault(item, None)  # imported if the file names it
        elif (callable(item) and isinstance(getattr(item, "__module__", None), str)
              and isinstance(getattr(item, "__qualname__", None), str)):
            names[_class_name(item)] = item  # the name where it is defined, and only that
        else:
            raise TypeError(f"trusted= takes classes, functions or dotted names; {item!r} is a "
                            f"{type(item).__name__} (give its dotted name as a string).")
    return names


def _named(name, path, names):
    """The class or function ``name`` in the file at ``path``, if ``names`` holds it."""
    if not isinstance(name, str):
        raise ValueError(f"{path}: unreadable class name {name!r} in the file's header")
    if name not in names:
        raise ValueError(
            f"{path}: names {name!r}, which a model file may not hold unless you trust it: load "
            f"builds only the classes of sklearn-gmoe's estimators and what they save "
            f"(sklearn_gmoe.persistence.TRUSTED), each named where it is defined. If you trust "
            f"this file, load it with trusted=[{name!r}] (or the class or function itself, "
            f"if it is defined there).")
    obj = names[name]
    if obj is None:  # a dotted name given to trusted=
        obj = _import(name)
        if obj is None:
            raise ValueError(f"{path}: names {name!r}, given to trusted=, which this "
                             f"installation does not have.")
        if not callable(obj):
            raise ValueError(f"{path}: names {name!r}, given to trusted=, which is a "
                             f"{type(obj).__name__}, neither a class nor a function.")
        names[name] = obj
    return obj


def _named_class(name, path, names, kind):
    """The class ``name`` for a step of ``kind`` ("transformer" or "estimator"), before it is
    built: a trusted class of that kind, or a clear error."""
    from .base import ForecastNet

    cls = _named(name, path, names)
    if not isinstance(cls, type):
        raise ValueError(f"{path}: names {name!r} as a class, but it is a "
                         f"{type(cls).__name__}, not a class.")
    if kind == "estimator" and not issubclass(cls, ForecastNet):
        raise ValueError(f"{path}: {name!r} is not an estimator of sklearn-gmoe")
    if kind == "transformer" and not (issubclass(cls, BaseEstimator) and hasattr(cls, "transform")
                                      and not issubclass(cls, ForecastNet)):
        raise ValueError(f"{path}: {name!r} is not a transformer")
    return cls


# ------------------------------------------------------------------------------ JSON values
def _encode(value, what, tensors, key):
    """``value`` as JSON; numeric arrays go to ``tensors`` under ``key``."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return {"__tuple__": [_encode(v, what, tensors, f"{key}.{i}") for i, v in enumerate(value)]}
    if isinstance(value, list):
        return [_encode(v, what, tensors, f"{key}.{i}") for i, v in enumerate(value)]
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {"__dict__": {k: _encode(v, what, tensors, f"{key}.{k}") for k, v in value.items()}}
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "biuf":
            tensors[key] = torch.from_numpy(np.ascontiguousarray(value))
            return {"__array__": key}
        if value.dtype.kind in "OU" and all(isinstance(v, (str, int, float)) for v in value.ravel()):
            return {"__objects__": [_encode(v, what, tensors, key) for v in value.ravel().tolist()],
                    "shape": list(value.shape), "dtype": value.dtype.str if value.dtype.kind == "U" else "O"}
    if isinstance(value, type) and _class_name(value).startswith(_PACKAGES):
        return {"__class__": _class_name(value)}
    if isinstance(value, BaseEstimator) and _class_name(type(value)).startswith(("sklearn.", "sklearn_gmoe.")):
        # an estimator as a parameter (a classifier gate): its class and parameters, not fitted
        return {"__estimator__": _class_name(type(value)),
                "params": {k: _encode(v, what, tensors, f"{key}.{k}")
                           for k, v in value.get_params(deep=False).items()}}
    raise ValueError(f"cannot save {what}: {type(value).__name__} values have no safe file format "
                     f"(set it to a plain value, or use joblib for files you trust).")


def _decode(value, tensors, path, names):
    if isinstance(value, list):
        return [_decode(v, tensors, path, names) for v in value]
    if not isinstance(value, dict):
        return value
    if "__tuple__" in value:
        return tuple(_decode(v, tensors, path, names) for v in value["__tuple__"])
    if "__dict__" in value:
        return {k: _decode(v, tensors, path, names) for k, v in value["__dict__"].items()}
    if "__array__" in value:
        return tensors[value["__array__"]].numpy().copy()
    if "__objects__" in value:
        dtype = object if value["dtype"] == "O" else np.dtype(value["dtype"])
        return np.array(value["__objects__"], dtype=dtype).reshape(value["shape"])
    if "__class__" in value:  # a class (optimizer=, module=, ...) or a trusted function
        return _named(value["__class__"], path, names)
    if "__estimator__" in value:  # an unfitted scikit-learn estimator (gate=)
        cls = _named(value["__estimator__"], path, names)
        if not (isinstance(cls, type) and issubclass(cls, BaseEstimator)):
            raise ValueError(f"{path}: names {value['__estimator__']!r} as an estimator, but it "
                             f"is not a scikit-learn estimator.")
        return cls(**{k: _decode(v, tensors, path, names) for k, v in value["params"].items()})
    raise ValueError(f"{path}: unreadable value in the file's header")


# ------------------------------------------------------------------------------ objects
def _fitted_attributes(obj):
    return {name: value for name, value in vars(obj).items()
            if name.endswith("_") and not name.startswith("_")}


def _encode_items(items, kind, name, tensors):
    """``{key: value}`` of a step's parameters or fitted attributes (``kind``) as JSON."""
    return {k: _encode(v, f"{kind} {k!r} of step {name!r}", tensors, f"{name}/{kind}/{k}")
            for k, v in items}


def _encode_transformer(step, name, tensors):
    if not _class_name(type(step)).startswith(("sklearn.", "sklearn_gmoe.")):
        raise ValueError(f"cannot save step {name!r}: {type(step).__name__} is not a scikit-learn "
                         f"or sklearn-gmoe transformer (use joblib for files you trust).")
    return {
        "class": _class_name(type(step)),
        "params": _encode_items(step.get_params(deep=False).items(), "parameter", name, tensors),
        "fitted": _encode_items(_fitted_attributes(step).items(), "attribute", name, tensors),
        # set_output(transform="pandas"), which keeps the channel names for the next step
        "output": getattr(step, "_sklearn_output_config", {}).get("transform"),
    }


#: skorch's own state, which ``initialize()`` rebuilds on load: its bookkeeping, besides its
#: components (``module_``, ``criterion_``, ``optimizer_``, ``callbacks_``, ...: one per name
#: in ``prefixes_``, which lists the first three only once they are built), whose weights and
#: optimizer state are stored on their own.
_SKORCH_STATE = ("prefixes_", "cuda_dependent_attributes_", "init_context_", "initialized_",
                 "virtual_params_")
#: The estimators' fitted attributes stored in parts of their own in the header, or rebuilt on
#: load (a classifier gate: fitted again on ``gate_windows_``, which the file holds).
_STORED_APART = ("history_", "scaler_", "normalizer_", "gate_classifier_")


def _not_fitted_state(est):
    """The trailing-underscore attributes of ``est`` that are not its fitted state: skorch's,
    rebuilt on load, and those save stores apart."""
    prefixes = {*getattr(est, "prefixes_", ()), "module", "criterion", "optimizer"}
    return {*_SKORCH_STATE, *_STORED_APART, *(f"{prefix}_" for prefix in prefixes)}


def _estimator_fitted(est):
    """The fitted attributes of an estimator that save writes with its parameters: every public
    name ending in ``_`` (scikit-learn's convention) but skorch's state and the parts stored
    apart, so that a fitted attribute added to the estimators is saved with no list to keep."""
    skip = _not_fitted_state(est)
    return {k: v for k, v in _fitted_attributes(est).items() if k not in skip}


def _encode_estimator(est, name, tensors, optimizer):
    if not hasattr(est, "module_"):
        what = (f"This {type(est).__name__}" if name == "estimator"
                else f"The Pipeline's step {name!r}, a {type(est).__name__},")
        raise NotFittedError(f"{what} is not fitted yet: call fit before save (save writes a "
                             f"trained model).")
    params = est.get_params(deep=False)
    if isinstance(params.get("device"), torch.device):  # written as its name, "cuda:0"
        params["device"] = str(params["device"])
    if params.get("callbacks") is not None:
        raise ValueError(f"cannot save step {name!r}: its callbacks are objects with no safe file "
                         f"format; set_params(callbacks=None) first (they are for training).")
    for key, tensor in est.module_.state_dict().items():
        tensors[f"{name}/module/{key}"] = tensor.detach().cpu().contiguous()
    normalizer = getattr(est, "normalizer_", None)
    header = {
        "class": _class_name(type(est)),
        "params": _encode_items(((k, v) for k, v in params.items() if not k.startswith("_")),
                                "parameter", name, tensors),  # without skorch's own
        "fitted": _encode_items(_estimator_fitted(est).items(), "attribute", name, tensors),
        "scaler": _encode_transformer(est.scaler_, f"{name}.scaler_", tensors),
        "normalizer": (None if normalizer is None
                       else _encode_transformer(normalizer, f"{name}.normalizer_", tensors)),
        "frozen": [k for k, p in est.module_.named_parameters() if not p.requires_grad],
        "history": json.loads(json.dumps(list(est.history_), default=_json_default)),
        "optimizer": None,
    }
    if optimizer:
        state = est.optimizer_.state_dict()
        for index, values in state["state"].items():
            for key, tensor in values.items():
                tensor = torch.as_tensor(tensor).detach().cpu()  # from a GPU's optimizer too
                tensors[f"{name}/optimizer/{index}/{key}"] = tensor.contiguous()
        header["optimizer"] = {
            "state": {str(i): list(v) for i, v in state["state"].items()},
            "param_groups": json.loads(json.dumps(state["param_groups"], default=_json_default)),
        }
    return header


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, torch.Tensor) and value.numel() == 1:
        return value.item()
    raise TypeError(type(value).__name__)


def _decode_transformer(header, tensors, path, names, kind="transformer"):
    cls = _named_class(header["class"], path, names, kind)
    params = {k: _decode(v, tensors, path, names) for k, v in header["params"].items()}
    fitted = {k: _decode(v, tensors, path, names) for k, v in header["fitted"].items()}
    # save writes only fitted attributes (name_), and of an estimator none of skorch's state
    not_fitted = _not_fitted_state(cls) if kind == "estimator" else ()
    for key in fitted:
        if not key.endswith("_") or key.startswith("_") or key in not_fitted:
            raise ValueError(f"{path}: sets the attribute {key!r} of a {cls.__name__}, which is "
                             f"not a fitted attribute save writes")
    step = cls(**params)
    for key, value in fitted.items():
        setattr(step, key, value)
    if header.get("output") is not None:
        step.set_output(transform=header["output"])
    return step


def _decode_estimator(header, name, tensors, path, names, device=None):
    est = _decode_transformer(header, tensors, path, names, kind="estimator")
    est.device = _loaded_device(est.device, device, path)
    est.scaler_ = _decode_transformer(header["scaler"], tensors, path, names)
    normalizer = header.get("normalizer")  # files written before body_mass have none
    est.normalizer_ = (None if normalizer is None
                       else _decode_transformer(normalizer, tensors, path, names))
    if getattr(est, "gate_windows_", None) is not None:  # a classifier gate, fitted again
        est.gate_classifier_ = est._fit_gate_classifier(est.gate_windows_, est.gate_actions_)
    elif hasattr(est, "gate_windows_"):
        est.gate_classifier_ = None
    est.initialize()
    prefix = f"{name}/module/"
    state = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    try:
        est.module_.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(f"{path}: the network's weights do not fit its parameters "
                         f"({str(error).splitlines()[0]})") from None
    # the names of now of a file saved before the GMoE network's parts (load_state_dict renames)
    rename = getattr(est.module_, "parameter_name", lambda key: key)
    frozen = {rename(key) for key in header["frozen"]}
    for key, param in est.module_.named_parameters():
        param.requires_grad_(key not in frozen)
    est.history = History(header["history"])
    if header["optimizer"] is not None:
        saved = header["optimizer"]
        state = {int(i): {key: tensors[f"{name}/optimizer/{i}/{key}"] for key in keys}
                 for i, keys in saved["state"].items()}
        est.optimizer_.load_state_dict({"state": state, "param_groups": saved["param_groups"]})
    return est


def _decode_model(header, tensors, path, names, device=None):
    if "estimator" in header:
        return _decode_estimator(header["estimator"], "estimator", tensors, path, names, device)
    steps = []
    for name, kind, step in header["pipeline"]["steps"]:
        steps.append((name, _decode_estimator(step, name, tensors, path, names, device)
                      if kind == "estimator" else _decode_transformer(step, tensors, path, names)))
    return Pipeline(steps, verbose=header["pipeline"]["params"]["verbose"])


# ------------------------------------------------------------------------------ devices
def _torch_device(device, what):
    """``device`` as a :class:`torch.device`, or an error naming ``what`` gave it."""
    try:
        return torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"{what}={device!r} is not a torch device: give 'cpu', 'cuda', "
                         f"'cuda:1', 'mps', ...") from None


def _has_device(device):
    """Whether this machine has the torch.device ``device``."""
    if device.type == "cuda":
        return torch.cuda.is_available() and (device.index or 0) < torch.cuda.device_count()
    if device.type == "mps":
        return torch.backends.mps.is_available()
    backend = getattr(torch, device.type, None)  # torch.cpu, torch.xpu, ...
    return getattr(backend, "is_available", lambda: True)()


def _missing_device(device):
    """Why this machine lacks the torch.device ``device``, in a few words."""
    if device.type == "cuda" and torch.cuda.is_available():
        return f"it has {torch.cuda.device_count()} CUDA device(s), numbered from 0"
    if device.type == "cuda":
        return "torch.cuda.is_available() is False: no GPU, or a CPU-only build of torch"
    return f"torch finds no {device.type} device"


def _wanted_device(device):
    """load's ``device=`` checked: None, or a device this machine has (as a string)."""
    if device is None:
        return None
    wanted = _torch_device(device, "device")
    if not _has_device(wanted):
        raise ValueError(f"load(path, device={str(device)!r}): this machine has no such device "
                         f"({_missing_device(wanted)}). Load the model with device='cpu'.")
    return str(wanted) if isinstance(device, torch.device) else device


def _loaded_device(saved, device, path):
    """The ``device`` of a loaded estimator: ``device`` (load's, checked), else the one it was
    saved with, or the CPU, with a warning, where this machine lacks that one."""
    if device is not None:
        return device
    if saved is None or _has_device(_torch_device(saved, "the saved device")):
        return saved  # None: skorch's "where the tensors are", here the CPU
    warnings.warn(f"{path} holds a model fitted with device={saved!r}, which this machine lacks "
                  f"({_missing_device(torch.device(saved))}): it runs on the CPU, device='cpu'. "
                  f"load(path, device='cpu') asks for this without the warning.",
                  DeviceWarning, stacklevel=5)
    return "cpu"


# ------------------------------------------------------------------------------ file checks
def _checksum(tensors, model_json):
    """``"sha256:<hex>"`` of the header's JSON and of every tensor (name, dtype, shape, bytes)."""
    digest = hashlib.sha256(model_json.encode("utf-8"))
    for key in sorted(tensors):
        tensor = tensors[key].detach().cpu().contiguous()
        digest.update(f"\0{key}\0{tensor.dtype}\0{tuple(tensor.shape)}\0".encode("utf-8"))
        # the raw bytes, whatever the dtype (numpy has no bfloat16)
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return f"sha256:{digest.hexdigest()}"


# The first bytes of what joblib.dump writes: a pickle (protocol 2 or later), or one compressed
# (compress=: zlib, joblib's default, then gzip, bz2, xz, lzma, lz4).
_PICKLE_STARTS = (b"\x80\x02", b"\x80\x03", b"\x80\x04", b"\x80\x05")
_COMPRESSED_STARTS = (b"\x78\x01", b"\x78\x5e", b"\x78\x9c", b"\x78\xda", b"\x1f\x8b", b"BZh",
                      b"\xfd7zXZ\x00", b"\x5d\x00\x00", b"\x04\x22\x4d\x18")


def _pickle_kind(path):
    """What pickle the file at ``path`` is by its first bytes ("a joblib or pickle file", ...),
    or None. (A safetensors file starts with the 8-byte length of its header, then ``{``.)"""
    try:
        with open(path, "rb") as handle:
            start = handle.read(9)
    except OSError:
        return None
    if start[8:9] == b"{":
        return None
    if start.startswith(_PICKLE_STARTS):
        return "a joblib or pickle file"
    if start.startswith(_COMPRESSED_STARTS):
        return "a compressed joblib file (a pickle)"
    return None


# ------------------------------------------------------------------------------ public API
def save(model, path, *, optimizer=False):
    """Write a fitted model to a ``.safetensors`` file that runs no code when loaded.

    Parameters
    ----------
    model : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        A fitted estimator of this package, or a Pipeline of scikit-learn's and this package's
        transformers (:class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer`,
        :class:`~sklearn.preprocessing.StandardScaler`, ...) ending in one.
    path : str or path-like
        File to write (replaced if it exists).
    optimizer : bool, default=False
        Also save the optimizer's state (about twice the size of the weights), to continue
        training with ``warm_start=True`` exactly where it stopped.

    Raises
    ------
    NotFittedError
        For a model that is not fitted.
    FileNotFoundError
        When the folder of ``path`` does not exist.
    ValueError
        For a model that holds callbacks, or has a step or parameter with no safe file format
        (it is named).

    Notes
    -----
    Every fitted attribute of the estimator (each public name ending in ``_``, but skorch's own
    state, which loading rebuilds) is written. The weights (and the optimizer's state) are
    written from CPU copies, whatever the estimator's ``device``, which is saved as a
    parameter: :func:`load` runs the model there, or on the CPU where the loading machine
    lacks it. The file holds a SHA-256 checksum of its tensors and header, which :func:`load`
    verifies. Classes are written by their module and qualified
    name (where they are defined). A model whose steps or parameters use classes outside
    ``sklearn_gmoe.persistence.TRUSTED`` (a ``FunctionTransformer`` step,
    ``optimizer=torch.optim.LBFGS``, ...) is written too, but :func:`load` reads it only with
    those classes in ``trusted=``.

    See Also
    --------
    load : Read the file back.

    Examples
    --------
    >>> import os, tempfile
    >>> from sklearn_gmoe import GMoERegressorClassifier, load, save
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz"], gate_hidden=(16,),
    ...                               expert_hidden=8, max_epochs=1, random_state=0).fit(X, y)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     save(est, os.path.join(tmp, "model.safetensors"))
    ...     again = load(os.path.join(tmp, "model.safetensors"))
    >>> bool((again.predict(X) == est.predict(X)).all())
    True
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):  # before the work, and not safetensors' temporary file's error
        raise FileNotFoundError(f"cannot save to {path}: the folder {folder} does not exist "
                                f"(create it first).")
    if hasattr(model, "to_estimator"):  # the data-parallel GMoE: its accelerator has no file
        raise ValueError(f"cannot save a {type(model).__name__} as it is: save its ordinary "
                         f"estimator, save(model.to_estimator(), path), which loads, predicts "
                         f"and steps online alike.")
    tensors = {}
    if isinstance(model, Pipeline):
        *transformers, (last_name, last) = model.steps
        steps = [(n, "transformer", _encode_transformer(step, n, tensors)) for n, step in transformers
                 if step not in (None, "passthrough")]
        if not _is_network_estimator(last):
            raise ValueError(f"cannot save the Pipeline: its last step {last_name!r} is a "
                             f"{type(last).__name__}, not an estimator of sklearn-gmoe.")
        steps.append((last_name, "estimator", _encode_estimator(last, last_name, tensors, optimizer)))
        header = {"pipeline": {"params": {"memory": None, "verbose": model.verbose}, "steps": steps}}
    elif _is_network_estimator(model):
        header = {"estimator": _encode_estimator(model, "estimator", tensors, optimizer)}
    else:
        raise ValueError(f"cannot save a {type(model).__name__}: save takes an estimator of "
                         f"sklearn-gmoe or a Pipeline ending in one.")
    model_json = json.dumps(header)
    metadata = {"format": FORMAT, "format_version": FORMAT_VERSION,
                "sklearn_gmoe_version": __version__, "model": model_json,
                "checksum": _checksum(tensors, model_json)}
    save_file(tensors, path, metadata=metadata)


def load(path, *, trusted=None, device=None):
    """Read a model written by :func:`save`; no code from the file runs.

    Loading builds only the classes on the list ``sklearn_gmoe.persistence.TRUSTED`` (the
    estimators of this package, their networks and loss, scikit-learn's scalers and this
    package's transformers, PyTorch's usual optimizers, the data loader and skorch's
    dataset), each named in the file where it is defined, as :func:`save` writes it (or by
    its public name). Any other class or function the file names, as a Pipeline step or as a
    parameter value (a ``FunctionTransformer`` and its ``func=``, another optimizer, a
    re-exported name such as ``sklearn.datasets.dump_svmlight_file``, an attribute that is
    not a class), is refused before anything is imported or built, unless it is in
    ``trusted``.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`save` (or ``gmoe train``).
    trusted : list of class, function or str, default=None
        More classes and functions the file may name, for a file you trust (as in
        ``skops.io.load``): the objects themselves, which the file must name where they are
        defined (``module.qualname``), or dotted names, accepted as the file writes them
        (a re-exported name too) and imported only if the file names them.
    device : str or torch.device, default=None
        Where the loaded estimator runs (its ``device`` parameter): ``"cpu"``, ``"cuda"``, ...
        None: the device it was fitted with, or the CPU where this machine lacks it (a model
        fitted with ``device="cuda"``, on a machine without CUDA), with a ``DeviceWarning``
        (skorch's, a ``UserWarning``) that says so, as skorch does for a pickled net.

    Returns
    -------
    model : estimator or Pipeline
        The model as saved: identical predictions.

    Raises
    ------
    ValueError
        Naming the file, when it is not a model file of this package (a joblib pickle is named
        as such), is corrupted (its contents do not match the SHA-256 checksum save wrote; files
        written before the checksum have none, and load unchecked), comes from an incompatible
        version, names a class this installation lacks, or names a class or function that is
        neither on ``sklearn_gmoe.persistence.TRUSTED`` nor in ``trusted`` (it is named, with
        the ``trusted=`` that would accept it). Also when ``device`` is not a device this
        machine has.
    TypeError
        When ``trusted`` is not a list of classes, functions or dotted names.

    Notes
    -----
    The file's tensors are read onto the CPU and the network is built on the estimator's
    ``device``: a model fitted on a GPU predicts on a CPU-only machine, with the same weights
    (predictions equal to float32 precision; a GPU and a CPU round differently). With
    ``device="cpu"`` on a machine with a GPU, the model runs on the CPU there too.

    See Also
    --------
    save : Write a model file.

    Examples
    --------
    A step that is not on the list (here a ``FunctionTransformer``, which could run any
    function) loads only when trusted:

    >>> import os, tempfile
    >>> from sklearn.pipeline import make_pipeline
    >>> from sklearn.preprocessing import FunctionTransformer
    >>> from sklearn_gmoe import GMoERegressorClassifier, load, save
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> model = make_pipeline(FunctionTransformer(), GMoERegressorClassifier(
    ...     horizon=5, targets=["l_shoe_fz"], gate_hidden=(16,), expert_hidden=8, max_epochs=1,
    ...     random_state=0)).fit(X, y)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "model.safetensors")
    ...     save(model, path)
    ...     try:
    ...         load(path)
    ...     except ValueError as error:
    ...         print("trusted=['sklearn.preprocessing._function_transformer.FunctionTransformer']"
    ...               in str(error))
    ...     again = load(path, trusted=[FunctionTransformer])
    True
    >>> bool((again.predict(X) == model.predict(X)).all())
    True
    """
    path = os.fspath(path)
    names = _trusted_names(trusted)
    device = _wanted_device(device)
    try:
        tensors = load_file(path)
        from safetensors import safe_open

        with safe_open(path, framework="pt") as handle:
            metadata = handle.metadata() or {}
    except (SafetensorError, OSError, ValueError) as error:
        if isinstance(error, FileNotFoundError):
            raise
        pickled = _pickle_kind(path)
        if pickled is not None:
            raise ValueError(
                f"{path}: not a sklearn-gmoe model file: it is {pickled}, as joblib.dump (or "
                f"'gmoe train --out model.joblib') writes. Loading a pickle runs the code it "
                f"holds: only if you trust the file, load it with joblib.load.") from None
        raise ValueError(f"{path}: not a sklearn-gmoe model file (not a safetensors file, or a "
                         f"corrupted one: {error})") from None
    if metadata.get("format") != FORMAT:
        raise ValueError(f"{path}: not a sklearn-gmoe model file (a safetensors file without "
                         f"its header).")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{path}: written in model file format {metadata.get('format_version')!r} by "
            f"sklearn-gmoe {metadata.get('sklearn_gmoe_version')}; this sklearn-gmoe "
            f"({__version__}) reads format {FORMAT_VERSION!r}."
        )
    checksum = metadata.get("checksum")  # files of earlier versions have none
    if checksum is not None and checksum != _checksum(tensors, metadata.get("model", "")):
        raise ValueError(f"{path}: the file is corrupted: its contents do not match the checksum "
                         f"written when it was saved (SHA-256 mismatch). Save the model again, "
                         f"or use another copy of the file.")
    try:
        return _decode_model(json.loads(metadata["model"]), tensors, path, names, device)
    except ValueError as error:
        if str(error).startswith(f"{path}: "):
            raise
        raise ValueError(f"{path}: {error}") from None  # e.g. a parameter the class rejects
    except (KeyError, TypeError, IndexError, AttributeError) as error:
        raise ValueError(f"{path}: a damaged or incompatible model file header "
                         f"({type(error).__name__}: {error})") from None
