"""Export of a fitted model to ONNX, for use outside Python (C++, C#, ... through onnxruntime):
the network, its standardization and the conversion of the forecast to the units of the
frames, in one file."""

import copy
import json
import warnings

import numpy as np
import torch
from torch import nn

from .preprocessing import split_pipeline
from .uncertainty import has_spread

__all__ = ["export_onnx"]


class _DeployedNetwork(nn.Module):
    """The fitted network from raw frames to outputs in the units of X, for export.

    ``frames`` ``(batch, window, n_channels)`` in the units of X -> the estimator's inputs
    (:meth:`FrameUnits.to_inputs <sklearn_gmoe.units.FrameUnits.to_inputs>`: wrenches divided
    by the body weight, standardization) -> network -> action probabilities and the motion in
    the units of X (the wrenches times the body weight of the window's last frame). The network
    is a CPU copy of the estimator's, which stays as it is, on its device.
    """

    def __init__(self, net):
        super().__init__()
        self.network = copy.deepcopy(net.module_).cpu()
        self.units = net.units_.torch()
        self.spread = has_spread(net)

    def forward(self, frames):
        inputs, weight = self.units.to_inputs(frames)
        out = self.network(inputs)
        motion = self.units.to_units(out.motion, weight)
        if not self.spread:
            return out.log_proba.exp(), motion
        return out.log_proba.exp(), motion, self.units.std_to_units(out.variance, weight)


def export_onnx(estimator, path, *, opset=17):
    """Write the fitted network to an ONNX file, from raw frames to outputs in the units of X.

    The ONNX model takes the input windows as the sensors give them and includes the rest: the
    estimator's body-weight normalization (``body_mass``) and standardization, the network (at
    inference: batch norms with their running statistics, no dropout) and the conversion of the
    motion back to the units of X.

    - input ``frames``: float32 ``(batch, window, n_channels)``, the last ``window`` frames in
      time order (the estimator's ``input_window_``: ``window``, or its linear path's longer
      window), channels in the order of the estimator's ``feature_names_in_``;
    - output ``action_proba``: float32 ``(batch, horizon, n_classes)``;
    - output ``motion``: float32 ``(batch, horizon, n_targets)``, in the units of X (N and N m
      for the wrenches), as ``predict`` gives them;
    - output ``std`` (a GMoE with ``uncertainty``): float32 ``(batch, horizon, n_targets)``, the
      standard deviation of ``motion``, as ``predict(X, return_std=True)`` gives it.

    The model's metadata (``metadata_props``) records ``classes``, ``target_names`` and
    ``channels`` (JSON lists) and ``window`` and ``horizon``. Its outputs equal the estimator's
    ``predict_action_proba`` and ``predict`` on the same windows (to float32 precision). Pad the
    first windows of a recording with its first frame, as the estimator does.

    The export uses the TorchScript-based exporter of ``torch.onnx`` (deprecated in favour of
    the ``torch.export``-based one but, for these networks, exact and about 20 times faster). It
    traces a CPU copy of the network: a model fitted on a GPU (``device="cuda"``) exports the
    same way, and stays on its device.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        Fitted; a Pipeline's steps before the estimator can only be ``"passthrough"``.
    path : str or path-like
        The ``.onnx`` file to write.
    opset : int, default=17
        ONNX operator set (17 runs on onnxruntime 1.13 and later).

    Returns
    -------
    path : str
        The file written.

    Examples
    --------
    Export a fitted model:

    >>> import os, tempfile
    >>> import numpy as np
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.export import export_onnx
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(gate="network", horizon=5, targets=["l_shoe_fz", "r_shoe_fz"],
    ...                               gate_hidden=(32,), expert_hidden=8, max_epochs=1,
    ...                               random_state=0).fit(X, y)
    >>> path = export_onnx(est, os.path.join(tempfile.mkdtemp(), "gmoe.onnx"))

    Load and run it with onnxruntime only (the same in C++ or C# through their onnxruntime
    APIs), without this package or torch:

    >>> import json
    >>> import onnxruntime as ort
    >>> session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    >>> meta = session.get_modelmeta().custom_metadata_map
    >>> window, classes = int(meta["window"]), json.loads(meta["classes"])
    >>> frames = X[json.loads(meta["channels"])].to_numpy(np.float32)
    >>> proba, motion, std = session.run(None, {"frames": frames[None, 100 - window : 100]})
    >>> proba.shape == (1, 5, len(classes)), motion.shape
    (True, (1, 5, 2))
    >>> next_action = classes[proba[0, 0].argmax()]
    >>> bool(np.allclose(motion[0], est.predict(X)[99], rtol=1e-4, atol=1e-4))
    True
    """
    transformers, net = split_pipeline(estimator)
    if getattr(net, "gate_classifier_", None) is not None:
        gate = repr(net.gate) if isinstance(net.gate, str) else f"{type(net.gate).__name__}(...)"
        raise ValueError(
            f"Cannot export a model whose action model is a classifier (gate={gate}): the ONNX "
            f"model holds the network only, and the classifier gate runs outside it. Export a "
            f"model fitted with gate=\"network\", or run this one in Python "
            f"(sklearn_gmoe.online.OnlinePredictor).")
    import onnx  # the ``export`` extra

    steps = transformers.steps if transformers is not None else []
    name = next((n for n, step in steps if step not in (None, "passthrough")), None)
    if name is not None:
        raise ValueError(
            f"Cannot export the Pipeline step {name!r} ({type(transformers.named_steps[name]).__name__}): "
            f"the ONNX model holds the estimator only. Export the final estimator and apply the "
            f"other steps to the frames first (the body-weight normalization goes inside the "
            f"estimator: body_mass=)."
        )
    model = _DeployedNetwork(net).eval()
    example = torch.as_tensor(
        np.broadcast_to(net.scaler_.mean_, (1, net.input_window_, net.n_features_in_)).copy(),
        dtype=torch.float32,
    )
    path = str(path)
    # the estimator's own channels: the Pipeline's steps before it can only pass them through
    names = getattr(net, "feature_names_in_", None)
    if names is None:
        names = [f"x{i}" for i in range(net.n_features_in_)]
    metadata = {
        "classes": json.dumps(np.asarray(net.classes_).tolist()),
        "target_names": json.dumps(np.asarray(net.target_names_).tolist()),
        "channels": json.dumps(np.asarray(names).tolist()),
        "window": str(net.input_window_),
        "horizon": str(net.horizon),
        "producer": f"sklearn-gmoe {type(net).__name__}",
    }
    outputs = ["action_proba", "motion"] + ["std"] * model.spread
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            (example,),
            path,
            input_names=["frames"],
            output_names=outputs,
            dynamic_axes={name: {0: "batch"} for name in ["frames", *outputs]},
            opset_version=opset,
            dynamo=False,
        )
    proto = onnx.load(path)
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(proto, path)
    return path
