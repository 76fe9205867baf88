"""Export of a fitted model to ONNX, for use outside Python (C++, C#, ... through onnxruntime):
the network, its action model, its standardization and the conversion of the forecast to the
units of the frames, in one file."""

import copy
import json
import warnings

import numpy as np
import torch
from torch import nn

from .estimator import _GATE_FLOOR
from .preprocessing import RunningStandardizer, split_pipeline
from .steppers import FoldedForest
from .uncertainty import has_spread

__all__ = ["export_onnx"]


class _Summary(nn.Module):
    """:meth:`WindowSummary.summarize <sklearn_gmoe.preprocessing.WindowSummary.summarize>`
    in torch: per channel the mean, standard deviation, minimum, maximum and last value of
    windows ``(batch, frames, channels)`` (and of their last ``recent`` frames)."""

    def __init__(self, recent):
        super().__init__()
        self.recent = recent

    @staticmethod
    def _parts(frames):
        mean = frames.mean(1)
        std = (frames - mean[:, None]).square().mean(1).sqrt()
        return [mean, std, frames.amin(1), frames.amax(1)]

    def forward(self, frames):
        parts = self._parts(frames) + [frames[:, -1]]
        if self.recent is not None:
            parts += self._parts(frames[:, -self.recent :])
        return torch.cat(parts, dim=1)


class _ForestGate(nn.Module):
    """A classifier gate of trees (:class:`~sklearn_gmoe.steppers.FoldedForest`) in torch: the
    action log-probabilities ``(batch, horizon * n_classes)`` of windows ``(batch, frames,
    channels)`` of the frames it reads, as the estimator computes them
    (``_gate_window_log_proba``): every tree descends at once, one level a step."""

    def __init__(self, net, forest, summary):
        super().__init__()
        self.window, self.n_channels = net._gate_window(), net.n_features_in_
        self.summary = None if summary is None else _Summary(summary.recent)
        self.depth, self.floor = forest.depth, _GATE_FLOOR
        self.register_buffer("roots", torch.as_tensor(forest._roots, dtype=torch.int64))
        self.register_buffer("left", torch.as_tensor(forest.left, dtype=torch.int64))
        self.register_buffer("right", torch.as_tensor(forest.right, dtype=torch.int64))
        self.register_buffer("feature", torch.as_tensor(forest.feature, dtype=torch.int64))
        self.register_buffer("threshold", torch.as_tensor(forest.threshold, dtype=torch.float64))
        self.register_buffer("leaf", torch.as_tensor(forest.leaf, dtype=torch.int64))
        self.register_buffer("value", torch.as_tensor(forest.value.reshape(len(forest.value), -1)))
        # each (step, action) column of the output: its place in a leaf's (outputs, classes)
        # values, or the last, a zero (an action the step's training windows lacked)
        outputs, positions, codes = forest._scatter
        n_classes = len(net.classes_)
        source = np.full(net.horizon * n_classes, forest.value[0].size)
        source[outputs * n_classes + codes] = outputs * forest.value.shape[2] + positions
        self.register_buffer("source", torch.as_tensor(source, dtype=torch.int64))

    def forward(self, frames):
        frames = frames[:, -self.window :, : self.n_channels]
        x = frames.flatten(1) if self.summary is None else self.summary(frames)
        x = x.to(torch.float64)  # float32 features against float64 thresholds, as scikit-learn
        node = self.roots.expand(x.shape[0], -1)
        for _ in range(self.depth):
            below = torch.gather(x, 1, self.feature[node]) <= self.threshold[node]
            node = torch.where(below, self.left[node], self.right[node])
        proba = self.value[self.leaf[node]].to(torch.float64).mean(1)  # (batch, outputs * classes)
        proba = torch.cat([proba, torch.zeros_like(proba[:, :1])], dim=1)[:, self.source]
        return proba.clamp_min(self.floor).log().to(torch.float32)


def _forest_gate(net):
    """The export's form of ``net``'s classifier gate (None: the gate network); a ValueError
    naming the gate where it is not a forest of trees."""
    classifier = getattr(net, "gate_classifier_", None)
    if classifier is None:
        return None
    forest = FoldedForest.build(classifier)
    if forest is None or forest._scatter is None:
        gate = repr(net.gate) if isinstance(net.gate, str) else f"{type(net.gate).__name__}(...)"
        raise ValueError(
            f"Cannot export the action model gate={gate}: the ONNX export holds forests of "
            f"trees (gate=\"forest\", ExtraTreesClassifier or RandomForestClassifier, alone or "
            f"after a WindowSummary in a Pipeline) and the gate network (gate=\"network\"). "
            f"Run this model in Python (sklearn_gmoe.online.OnlinePredictor).")
    summary = forest.summary if forest.summary is not None else net._gate_summary()
    return _ForestGate(net, forest, summary)


class _DeployedNetwork(nn.Module):
    """The fitted network from raw frames to outputs in the units of X, for export.

    ``frames`` ``(batch, window, n_channels)`` in the units of X -> the estimator's inputs
    (:meth:`FrameUnits.to_inputs <sklearn_gmoe.units.FrameUnits.to_inputs>`: wrenches divided
    by the body weight, standardization) -> the classifier gate's log-probabilities, if any, of
    those inputs or of ``gate_frames`` (the frames standardized by their recording) -> network
    -> action probabilities and the motion in the units of X (the wrenches times the body
    weight of the window's last frame). The network is a CPU copy of the estimator's, which
    stays as it is, on its device.
    """

    def __init__(self, net):
        super().__init__()
        self.network = copy.deepcopy(net.module_).cpu()
        self.units = net.units_.torch()
        self.spread = has_spread(net)
        self.gate = _forest_gate(net)
        self.network_window = net._network_window() if self.gate is not None else None

    def forward(self, frames, gate_frames=None):
        inputs, weight = self.units.to_inputs(frames)
        if self.gate is not None:
            columns = self.gate(inputs if gate_frames is None else gate_frames)
            inputs = inputs[:, -self.network_window :]
            inputs = torch.cat([inputs, columns[:, None].expand(-1, inputs.shape[1], -1)], dim=2)
        out = self.network(inputs)
        motion = self.units.to_units(out.motion, weight)
        if not self.spread:
            return out.log_proba.exp(), motion
        return out.log_proba.exp(), motion, self.units.std_to_units(out.variance, weight)


class _DeployedStep(nn.Module):
    """:class:`_DeployedNetwork` one frame at a time, as the online predictor runs it: the
    newest ``frame`` ``(batch, n_channels)`` and the ``state`` ``(batch, state_size)`` float64
    that the previous step returned (zeros: a recording starts) -> the outputs and the next
    state.

    The state holds the number of frames so far, the last ``window`` frames in the units of X
    (the first frame fills them, as the estimator pads a recording's first windows) and, for a
    gate reading the frames standardized by their recording
    (:class:`~sklearn_gmoe.preprocessing.RunningStandardizer`), the sums of the recording's
    inputs and of their squares and the last frames so standardized.
    """

    def __init__(self, net):
        super().__init__()
        self.deployed = _DeployedNetwork(net)
        self.window, self.n_channels = net.input_window_, net.n_features_in_
        self.running = self.deployed.gate is not None and net.gate_standardize == "recording"
        self.gate_window = net._gate_window() if self.running else 0
        standardizer = RunningStandardizer()
        self.prior, self.floor = float(standardizer.prior), float(standardizer.floor)
        c = self.n_channels
        self.sizes = [1, self.window * c] + ([c, c, self.gate_window * c] if self.running else [])

    @property
    def state_size(self):
        return sum(self.sizes)

    @staticmethod
    def _shift(buffer, newest, first):
        """``buffer`` ``(batch, frames, channels)`` with ``newest`` ``(batch, 1, channels)``
        appended and its oldest frame dropped, or where ``first``, ``newest`` throughout."""
        shifted = torch.cat([buffer[:, 1:], newest], dim=1)
        return torch.where(first[:, :, None], newest.expand_as(buffer), shifted)

    def forward(self, frame, state):
        batch, c = frame.shape[0], self.n_channels
        parts = list(torch.split(state, self.sizes, dim=1))
        count, first = parts[0], parts[0] == 0
        newest = frame[:, None].to(torch.float64)
        frames = self._shift(parts[1].reshape(batch, self.window, c), newest, first)
        parts[0], parts[1] = count + 1, frames.flatten(1)
        gate_frames = None
        if self.running:  # RunningStandardizer.push of the frame's inputs
            inputs = self.deployed.units.to_inputs(frame[:, None])[0][:, 0].to(torch.float64)
            total, squares = parts[2] + inputs, parts[3] + inputs.square()
            n = self.prior + count + 1
            mean = total / n
            variance = ((self.prior + squares) / n - mean.square()).clamp_min(self.floor)
            standardized = ((inputs - mean) / variance.sqrt()).to(torch.float32).to(torch.float64)
            gate_frames = self._shift(parts[4].reshape(batch, self.gate_window, c),
                                      standardized[:, None], first)
            parts[2], parts[3], parts[4] = total, squares, gate_frames.flatten(1)
            gate_frames = gate_frames.to(torch.float32)
        outputs = self.deployed(frames.to(torch.float32), gate_frames)
        return (*outputs, torch.cat(parts, dim=1))


def export_onnx(estimator, path, *, form="window", opset=17):
    """Write the fitted model to an ONNX file, from raw frames to outputs in the units of X.

    The ONNX model includes everything between the sensors and the forecast: the estimator's
    body-weight normalization (``body_mass``) and standardization, its action model (the gate
    network, or a classifier gate of trees: ``gate="forest"``, the default, with its window's
    summaries and, with ``gate_standardize="recording"``, each recording's running
    standardization), the network (at inference: batch norms with their running statistics,
    no dropout) and the conversion of the motion back to the units of X.

    ``form="window"``, for any model whose action model reads the fit's standardization
    (``gate="network"``, or ``gate_standardize="fit"``):

    - input ``frames``: float32 ``(batch, window, n_channels)``, the last ``window`` frames in
      time order (the estimator's ``input_window_``), channels in the order of the estimator's
      ``feature_names_in_``; pad the first windows of a recording with its first frame, as the
      estimator does.

    ``form="step"``, for any model, and the only form for a gate that reads each recording
    standardized by its statistics so far (the default): one frame at a time, as
    :class:`~sklearn_gmoe.online.OnlinePredictor` runs it, for a control loop:

    - input ``frame``: float32 ``(batch, n_channels)``, the newest frame;
    - input ``state``: float64 ``(batch, state_size)``, the ``next_state`` of the previous call,
      or zeros where a recording starts (the model's metadata gives ``state_size``). It holds
      the last frames and the recording's statistics; its layout is the model's own.

    The outputs, both forms:

    - ``action_proba``: float32 ``(batch, horizon, n_classes)``;
    - ``motion``: float32 ``(batch, horizon, n_targets)``, in the units of X (N and N m for
      the wrenches), as ``predict`` gives them;
    - ``std`` (a GMoE with ``uncertainty``): float32 ``(batch, horizon, n_targets)``, the
      standard deviation of ``motion``, as ``predict(X, return_std=True)`` gives it;
    - ``next_state`` (``form="step"``): float64 ``(batch, state_size)``.

    The model's metadata (``metadata_props``) records ``classes``, ``target_names`` and
    ``channels`` (JSON lists), ``window``, ``horizon``, ``form`` and, for ``"step"``,
    ``state_size``. Its outputs equal the estimator's ``predict_action_proba`` and ``predict``
    on the same frames (to float32 precision; a forest's, as the online predictor's, to the
    rounding of its probabilities). A forest adds its trees' nodes to the file: for the
    default fitted on many people, tens of megabytes.

    The export uses the TorchScript-based exporter of ``torch.onnx`` (deprecated in favour of
    the ``torch.export``-based one but, for these networks, exact and about 20 times faster). It
    traces a CPU copy of the network: a model fitted on a GPU (``device="cuda"``) exports the
    same way, and stays on its device.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        Fitted; a Pipeline's steps before the estimator can only be ``"passthrough"``. Its
        action model: the gate network or a classifier gate of trees (other classifiers run in
        Python only).
    path : str or path-like
        The ``.onnx`` file to write.
    form : {"window", "step"}, default="window"
        The model's inputs: the last frames, or the newest frame and a state (see above).
    opset : int, default=17
        ONNX operator set (17 runs on onnxruntime 1.13 and later).

    Returns
    -------
    path : str
        The file written.

    Raises
    ------
    ValueError
        For a Pipeline step other than ``"passthrough"``, a classifier gate other than a
        forest of trees, or ``form="window"`` for a gate that reads each recording's running
        standardization.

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

    The default action model (the forest on each recording's running standardization), one
    frame at a time:

    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz", "r_shoe_fz"], gate_window=50,
    ...                               expert_hidden=8, max_epochs=1, random_state=0).fit(X, y)
    >>> path = export_onnx(est, os.path.join(tempfile.mkdtemp(), "gmoe.onnx"), form="step")
    >>> session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    >>> meta = session.get_modelmeta().custom_metadata_map
    >>> state = np.zeros((1, int(meta["state_size"])))   # a recording starts
    >>> for t in range(100):                              # frames arrive one at a time
    ...     proba, motion, std, state = session.run(None, {"frame": frames[None, t], "state": state})
    >>> bool(np.allclose(motion[0], est.predict(X)[99], rtol=1e-4, atol=1e-4))
    True
    """
    if form not in ("window", "step"):
        raise ValueError(f"form must be \"window\" or \"step\", not {form!r}.")
    transformers, net = split_pipeline(estimator)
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
    model = (_DeployedStep(net) if form == "step" else _DeployedNetwork(net)).eval()
    if form == "window" and model.gate is not None and net.gate_standardize == "recording":
        raise ValueError(
            "Cannot export this model with form=\"window\": its action model reads each "
            "recording standardized by its statistics so far (gate_standardize=\"recording\"), "
            "which a window of frames does not hold. Export it with form=\"step\", one frame "
            "at a time with a state.")
    mean = np.asarray(net.scaler_.mean_, dtype=np.float32)
    if form == "step":
        example = (torch.as_tensor(mean[None]), torch.zeros(1, model.state_size, dtype=torch.float64))
        inputs, last = ["frame", "state"], ["next_state"]
    else:
        example = (torch.as_tensor(np.broadcast_to(mean, (1, net.input_window_, len(mean))).copy()),)
        inputs, last = ["frames"], []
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
        "form": form,
        "producer": f"sklearn-gmoe {type(net).__name__}",
    }
    if form == "step":
        metadata["state_size"] = str(model.state_size)
    spread = (model.deployed if form == "step" else model).spread
    outputs = ["action_proba", "motion"] + ["std"] * spread + last
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            example,
            path,
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={name: {0: "batch"} for name in [*inputs, *outputs]},
            opset_version=opset,
            dynamo=False,
        )
    proto = onnx.load(path)
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(proto, path)
    return path
