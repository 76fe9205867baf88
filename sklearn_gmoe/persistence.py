"""Model files that run no code when loaded: tensors in safetensors, everything else in JSON.

:func:`save` writes one ``.safetensors`` file holding a fitted estimator of this package, or a
Pipeline of scikit-learn's and this package's transformers ending in one, and :func:`load`
reads it back. The network's weights (and, if asked, the optimizer's state) are tensors; the
parameters, the fitted attributes (classes, scaler, channel names, ...) and the training history
are JSON in the file's header. Loading only builds objects of the classes the file names from
scikit-learn, skorch, PyTorch and this package, and never unpickles anything, unlike
``joblib.load``, which runs whatever code a file holds (use joblib only for files you trust).
"""

import importlib
import json
import os

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from sklearn.base import BaseEstimator
from sklearn.pipeline import Pipeline
from skorch.history import History

from . import __version__

__all__ = ["save", "load"]

FORMAT = "sklearn-gmoe"
FORMAT_VERSION = "1"

# Classes a file may name, by the package they come from.
_PACKAGES = ("sklearn.", "sklearn_gmoe.", "skorch.", "torch.optim.", "torch.nn.", "torch.utils.data.")


def _is_network_estimator(obj):
    from .base import ForecastNet

    return isinstance(obj, ForecastNet)


def _class_name(cls):
    return f"{cls.__module__}.{cls.__qualname__}"


def _named_class(name, path):
    module, _, qualname = name.rpartition(".")
    if not module.startswith(_PACKAGES) and f"{module}." not in _PACKAGES:
        raise ValueError(f"{path}: names the class {name!r}, which a model file may not hold "
                         f"(only classes of {', '.join(p.rstrip('.') for p in _PACKAGES)}).")
    try:
        return getattr(importlib.import_module(module), qualname)
    except (ImportError, AttributeError):
        raise ValueError(f"{path}: names the class {name!r}, which this installation does not "
                         f"have (a file from another version of sklearn-gmoe or scikit-learn?)."
                         ) from None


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
    raise ValueError(f"cannot save {what}: {type(value).__name__} values have no safe file format "
                     f"(set it to a plain value, or use joblib for files you trust).")


def _decode(value, tensors, path):
    if isinstance(value, list):
        return [_decode(v, tensors, path) for v in value]
    if not isinstance(value, dict):
        return value
    if "__tuple__" in value:
        return tuple(_decode(v, tensors, path) for v in value["__tuple__"])
    if "__dict__" in value:
        return {k: _decode(v, tensors, path) for k, v in value["__dict__"].items()}
    if "__array__" in value:
        return tensors[value["__array__"]].numpy().copy()
    if "__objects__" in value:
        dtype = object if value["dtype"] == "O" else np.dtype(value["dtype"])
        return np.array(value["__objects__"], dtype=dtype).reshape(value["shape"])
    if "__class__" in value:
        return _named_class(value["__class__"], path)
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


# The estimators' fitted attributes besides the network, its optimizer and history (stored on
# their own) and what skorch's ``initialize`` rebuilds.
_FITTED = ("n_features_in_", "feature_names_in_", "target_indices_", "target_names_", "classes_",
           "linear_alpha_", "gate_C_", "interrupted_", "std_scale_", "interval_quantiles_",
           "spread_history_")


def _encode_estimator(est, name, tensors, optimizer):
    if not hasattr(est, "module_"):
        raise ValueError(f"cannot save step {name!r}: the {type(est).__name__} is not fitted.")
    params = est.get_params(deep=False)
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
        "fitted": _encode_items(((k, v) for k, v in vars(est).items() if k in _FITTED),
                                "attribute", name, tensors),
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
                tensors[f"{name}/optimizer/{index}/{key}"] = torch.as_tensor(tensor).contiguous()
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


def _decode_transformer(header, tensors, path):
    cls = _named_class(header["class"], path)
    if not (isinstance(cls, type) and issubclass(cls, BaseEstimator)):
        raise ValueError(f"{path}: {header['class']!r} is not an estimator")
    step = cls(**{k: _decode(v, tensors, path) for k, v in header["params"].items()})
    for key, value in header["fitted"].items():
        setattr(step, key, _decode(value, tensors, path))
    if header.get("output") is not None:
        step.set_output(transform=header["output"])
    return step


def _decode_estimator(header, name, tensors, path):
    est = _decode_transformer(header, tensors, path)
    if not _is_network_estimator(est):
        raise ValueError(f"{path}: {header['class']!r} is not an estimator of sklearn-gmoe")
    est.scaler_ = _decode_transformer(header["scaler"], tensors, path)
    normalizer = header.get("normalizer")  # files written before body_mass have none
    est.normalizer_ = None if normalizer is None else _decode_transformer(normalizer, tensors, path)
    est.initialize()
    prefix = f"{name}/module/"
    state = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    try:
        est.module_.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(f"{path}: the network's weights do not fit its parameters "
                         f"({str(error).splitlines()[0]})") from None
    frozen = set(header["frozen"])
    for key, param in est.module_.named_parameters():
        param.requires_grad_(key not in frozen)
    est.history = History(header["history"])
    if header["optimizer"] is not None:
        saved = header["optimizer"]
        state = {int(i): {key: tensors[f"{name}/optimizer/{i}/{key}"] for key in keys}
                 for i, keys in saved["state"].items()}
        est.optimizer_.load_state_dict({"state": state, "param_groups": saved["param_groups"]})
    return est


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
    ValueError
        For a model that is not fitted, holds callbacks, or has a step or parameter with no safe
        file format (it is named).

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
    metadata = {"format": FORMAT, "format_version": FORMAT_VERSION,
                "sklearn_gmoe_version": __version__, "model": json.dumps(header)}
    save_file(tensors, os.fspath(path), metadata=metadata)


def load(path):
    """Read a model written by :func:`save`; no code from the file runs.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`save` (or ``gmoe train``).

    Returns
    -------
    model : estimator or Pipeline
        The model as saved: identical predictions.

    Raises
    ------
    ValueError
        Naming the file, when it is not a model file of this package, comes from an incompatible
        version, or names a class this installation lacks.

    See Also
    --------
    save : Write a model file.
    """
    path = os.fspath(path)
    try:
        tensors = load_file(path)
        from safetensors import safe_open

        with safe_open(path, framework="pt") as handle:
            metadata = handle.metadata() or {}
    except (SafetensorError, OSError, ValueError) as error:
        if isinstance(error, FileNotFoundError):
            raise
        raise ValueError(f"{path}: not a sklearn-gmoe model file (not a safetensors file: "
                         f"{error})") from None
    if metadata.get("format") != FORMAT:
        raise ValueError(f"{path}: not a sklearn-gmoe model file (a safetensors file without "
                         f"its header).")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{path}: written in model file format {metadata.get('format_version')!r} by "
            f"sklearn-gmoe {metadata.get('sklearn_gmoe_version')}; this sklearn-gmoe "
            f"({__version__}) reads format {FORMAT_VERSION!r}."
        )
    header = json.loads(metadata["model"])
    if "estimator" in header:
        return _decode_estimator(header["estimator"], "estimator", tensors, path)
    steps = []
    for name, kind, step in header["pipeline"]["steps"]:
        steps.append((name, _decode_estimator(step, name, tensors, path) if kind == "estimator"
                      else _decode_transformer(step, tensors, path)))
    return Pipeline(steps, verbose=header["pipeline"]["params"]["verbose"])
