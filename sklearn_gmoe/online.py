"""Real-time use of a fitted model: frame-by-frame prediction, log replay and ONNX export.

On a robot or an exoskeleton the frames arrive one at a time, at 25 Hz in the paper (a 40 ms
budget per frame), and at every frame the model forecasts the next second.
:class:`OnlinePredictor` keeps the last ``window`` frames and answers each new frame with the
action probabilities and the motion forecast of the next ``horizon`` frames, exactly as the
estimator's ``predict*`` methods would on the same window, in under a millisecond for the
paper's network on one CPU thread. :func:`replay` streams a logged recording through it, as the paper's online
pipeline streamed the sensor data, and :func:`export_onnx` writes the network, its
standardization and the unit conversion of the motion to an ONNX file for use outside Python
(C++, C#, ... through onnxruntime).
"""

import json
import sys
import time
import warnings
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import pandas as pd
import torch
from torch import nn

from .estimator import split_pipeline
from .network import GMoENetwork
from .preprocessing import BodyWeightNormalizer

__all__ = ["Forecast", "OnlinePredictor", "replay", "export_onnx"]


class Forecast(NamedTuple):
    """What :meth:`OnlinePredictor.step` returns for one frame.

    Attributes
    ----------
    action_proba : ndarray of shape (horizon, n_classes)
        ``action_proba[k]`` are the probabilities of the actions at frame ``t + k + 1``, in the
        order of ``classes``.
    motion : ndarray of shape (horizon, n_targets)
        ``motion[k]`` forecasts the target channels at frame ``t + k + 1``, in the units the
        forecasting estimator sees, as its ``predict`` gives them: those of X, or after a
        Pipeline's transformers (shoe wrenches per body weight after a BodyWeightNormalizer).
    classes : ndarray of shape (n_classes,)
        The action labels, the estimator's ``classes_``.
    target_names : ndarray of shape (n_targets,)
        The forecast channels, the estimator's ``target_names_``.
    next_action : object
        The most likely action of the next frame, ``classes[action_proba[0].argmax()]``.
    """

    action_proba: np.ndarray
    motion: np.ndarray
    classes: np.ndarray
    target_names: np.ndarray
    next_action: object


# ---------------------------------------------------------------------------------------------
# Steppers: the network run on ring buffers of standardized frames
# ---------------------------------------------------------------------------------------------


class _WindowStepper:
    """Runs the estimator's network on the last ``window`` standardized frames.

    The frames live in a ring buffer written twice (at ``i`` and ``i + window``), so the window
    in time order is always the contiguous slice ``frames[i + 1 : i + 1 + window]``: no copy and
    no allocation per frame. The buffers are torch tensors with numpy views of the same memory:
    numpy does the small element-wise work (less overhead per call), torch the matrix products.
    """

    def __init__(self, net):
        self.window = net.window
        self.module = net.module_
        self.device = torch.device(net.device)
        # The estimator's standardization, ``scaler_.transform``, in the same float64 operations.
        self.mean, self.scale = net.scaler_.mean_, net.scaler_.scale_
        self.standardized = np.empty(net.n_features_in_)
        self.frames = torch.zeros(2 * self.window, net.n_features_in_)
        self._frames = self.frames.numpy()
        self.position = -1  # ring index of the newest frame; -1 before the first

    def reset(self):
        self.position = -1

    def push(self, values):
        """Add a frame (float64, units of X); return ``(proba, motion)`` of its window.

        ``proba`` is ``(horizon, n_classes)``, ``motion`` ``(horizon, n_targets)`` standardized,
        both float32 arrays. The first frame after :meth:`reset` fills the whole window, as the
        estimator pads a recording's first windows with its earliest frame.
        """
        fill = self.position < 0
        self.position = 0 if fill else (self.position + 1) % self.window
        x = np.subtract(values, self.mean, out=self.standardized)
        x /= self.scale
        if fill:
            self._frames[:] = x
        else:
            self._frames[self.position] = x
            self._frames[self.position + self.window] = x
        self._store(fill)
        return self._forward(self.position + 1)

    def _store(self, fill):
        """Per-frame work on the newest frame, ``frames[position]``."""

    def _forward(self, start):
        self.module.eval()
        window = self.frames[None, start : start + self.window].to(self.device)
        log_proba, motion = self.module(window)
        return log_proba[0].exp().cpu().numpy(), motion[0].cpu().numpy()


class _GMoEStepper(_WindowStepper):
    """The function of :class:`~sklearn_gmoe.network.GMoENetwork` for one window, restated.

    The same function, computed with less work and fewer operations per frame:

    - an expert's LSTM input projection of a frame does not depend on the frame's position in
      the window, so it is computed once, when the frame arrives, and kept in a ring buffer;
    - the batch normalizations (their inference statistics) are folded into the dense layers
      that follow them, and dropout, an identity at inference, is dropped;
    - the LSTM gates are reordered to (input, forget, output, cell) and the first three scaled
      by 1/2 (exact in floating point), so that one ``tanh`` gives all the gates:
      ``sigmoid(x) = (1 + tanh(x / 2)) / 2``;
    - the outputs go into preallocated buffers;
    - a residual network adds the last frame's targets, and each linear path (of the experts,
      of the gate) one product of the window (already contiguous in the ring buffer) with its
      weights.

    :meth:`build` returns None for a network it does not know; the predictor then runs
    the network itself (:class:`_WindowStepper`).
    """

    @classmethod
    def build(cls, net):
        module = net.module_
        if type(module) is not GMoENetwork:
            return None
        gate = _fold_dense_layers(module.gate)
        return None if gate is None else cls(net, gate)

    def __init__(self, net, gate):
        super().__init__(net)
        module = net.module_
        lstm = module.expert_lstm
        self.n_experts, self.hidden = experts, hidden = lstm.n_experts, lstm.hidden_size
        self.horizon, self.n_classes = module.horizon, module.n_classes
        self.gate = gate
        self.gate_out = [torch.empty(1, bias.shape[0]) for _, bias, _ in gate]
        with torch.no_grad():
            order = [0, 1, 3, 2]  # i, f, g, o -> i, f, o, g
            halve = torch.tensor([0.5, 0.5, 0.5, 1.0])[:, None]

            def gates_last(weight):  # (..., experts * 4 * hidden) reordered and scaled
                blocks = weight.detach().cpu().reshape(*weight.shape[:-1], 4, hidden)
                return (blocks[..., order, :] * halve).reshape(weight.shape).contiguous()

            self.w_ih = gates_last(lstm.weight_ih.reshape(-1, experts, 4 * hidden)).reshape(
                -1, experts * 4 * hidden
            )
            self.bias = gates_last(lstm.bias).reshape(-1)
            self.w_hh = gates_last(lstm.weight_hh)
            # The expert batch norm folded into each expert's dense head.
            scale, shift = _batch_norm_affine(module.expert_norm.norm)
            weight = module.expert_head.weight.detach().cpu()
            self.head_weight = (scale.reshape(experts, hidden, 1) * weight).contiguous()
            self.head_bias = torch.bmm(shift.reshape(experts, 1, hidden), weight)
            self.head_bias += module.expert_head.bias.detach().cpu()[:, None]
        self.targets = module.target_indices.cpu().numpy() if module.residual else None
        self.linear, self.linear_gate = (
            None if layer is None
            else (layer.weight.detach().cpu().T.contiguous(), layer.bias.detach().cpu().clone())
            for layer in (module.linear, module.linear_gate)
        )
        if self.linear is not None:
            self.shared = torch.empty(1, self.linear[1].shape[0])
        if self.linear_gate is not None:
            self.gate_linear_out = torch.empty(1, self.linear_gate[1].shape[0])
        self.projections = torch.zeros(self.window, experts, 1, 4 * hidden)
        self.gates = torch.empty(experts, 1, 4 * hidden)
        self.state = torch.empty(experts, 1, hidden)  # h
        self.experts = torch.empty(experts, 1, self.head_weight.shape[-1])
        self._gates, self._state = self.gates.numpy(), self.state.numpy()
        self._cell = np.empty((experts, 1, hidden), np.float32)
        self._product = np.empty_like(self._cell)
        # Views of the buffers, made once: indexing a tensor costs more than a list.
        window = self.window
        self._newest = [self.frames[k : k + 1] for k in range(window)]
        self._slots = [self.projections[k] for k in range(window)]
        self._windows = [self.frames[k : k + window].view(1, -1) for k in range(window + 1)]

    def _store(self, fill):
        slot = self._slots[self.position]
        torch.addmm(self.bias, self._newest[self.position], self.w_ih, out=slot.view(1, -1))
        if fill:
            self.projections.copy_(slot.expand_as(self.projections))

    def _forward(self, start):
        # Gate: logits of the experts at each horizon step -> mixture weights and actions.
        x = self._windows[start]
        for (weight, bias, relu), out in zip(self.gate, self.gate_out):
            x = torch.addmm(bias, x, weight, out=out)
            if relu:
                x.relu_()
        if self.linear_gate is not None:
            x += torch.addmm(self.linear_gate[1], self._windows[start], self.linear_gate[0],
                             out=self.gate_linear_out)
        weights = torch.softmax(x.view(self.horizon, self.n_experts), dim=-1).numpy()
        proba = weights
        if self.n_experts > self.n_classes:  # an action's probability is that of its experts
            proba = weights.reshape(self.horizon, self.n_classes, -1).sum(-1)
        # Experts: LSTMs over the window from a zero state; the last state feeds the heads.
        hidden, g, c, h, product = self.hidden, self._gates, self._cell, self._state, self._product
        i, f, o, cell = (g[..., k * hidden : (k + 1) * hidden] for k in range(4))
        ifo = g[..., : 3 * hidden]
        for step in range(self.window):
            projection = self._slots[(start + step) % self.window]
            if step:
                torch.baddbmm(projection, self.state, self.w_hh, out=self.gates)
            else:  # zero initial state: the gates are the input projection
                self.gates.copy_(projection)
            np.tanh(g, out=g)
            ifo *= 0.5
            ifo += 0.5
            if step:
                c *= f
                c += np.multiply(i, cell, out=product)
            else:
                np.multiply(i, cell, out=c)
            np.multiply(o, np.tanh(c, out=h), out=h)
        torch.baddbmm(self.head_bias, self.state, self.head_weight, out=self.experts)
        experts = self.experts.numpy().reshape(self.n_experts, self.horizon, -1)
        experts *= weights.T[:, :, None]
        motion = experts.sum(0)
        if self.linear is not None:
            torch.addmm(self.linear[1], self._windows[start], self.linear[0], out=self.shared)
            motion += self.shared.numpy().reshape(self.horizon, -1)
        if self.targets is not None:
            motion += self._frames[start + self.window - 1, self.targets]
        return proba, motion


def _batch_norm_affine(norm):
    """``(scale, shift)`` of a BatchNorm layer at inference: ``norm(x) = x * scale + shift``."""
    with torch.no_grad():
        scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
        return scale.cpu(), (norm.bias - norm.running_mean * scale).cpu()


def _fold_dense_layers(gate):
    """The gate as ``[(weight (in, out), bias (out,), relu)]``, batch norms folded in.

    Returns None for a layer it does not know (the predictor then runs the network itself).
    """
    layers, pending = [], None
    for layer in gate:
        if isinstance(layer, nn.Linear):
            weight, bias = layer.weight.detach().cpu().T, layer.bias.detach().cpu()
            if pending is not None:  # (x * scale + shift) @ W + b
                scale, shift = pending
                bias, weight, pending = bias + shift @ weight, scale[:, None] * weight, None
            layers.append([weight.contiguous(), bias.clone(), False])
        elif isinstance(layer, nn.ReLU) and layers and pending is None:
            layers[-1][2] = True
        elif isinstance(layer, nn.BatchNorm1d) and pending is None:
            pending = _batch_norm_affine(layer)
        elif not isinstance(layer, (nn.Dropout, nn.Flatten)):
            return None
    if pending is not None or not layers:
        return None
    return [tuple(layer) for layer in layers]


# ---------------------------------------------------------------------------------------------
# The online predictor
# ---------------------------------------------------------------------------------------------


class OnlinePredictor:
    """Predict actions and motion frame by frame, as the frames of a recording arrive.

    The predictor keeps the last ``window`` frames. :meth:`step` takes the newest frame and
    returns the probabilities of the actions and the forecast of the target channels over the
    next ``horizon`` frames: the same numbers as the estimator's :meth:`predict_action_proba`
    and :meth:`predict` give for that frame of the whole recording, the first frames included
    (their window is padded with the recording's first frame, as the estimator does).

    For the GMoE network the predictor computes the network's function with less work per
    frame: each frame's LSTM input projection is computed once when it arrives, the batch
    normalizations are folded into the dense layers and the buffers are preallocated. A step of
    the paper's network (2.21 M parameters) takes about half a millisecond on one CPU thread
    (``benchmarks/bench_online.py``); run ``torch.set_num_threads(1)`` for steady timings.
    Other networks run as they are, on a ring buffer of standardized frames.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        A fitted estimator, or a fitted Pipeline ending with one. The Pipeline's other steps
        are applied to each frame on its own, so they must transform frames one by one (as
        :class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer` does). The predictor copies
        the weights it needs: make a new one after fitting the estimator again.

    Attributes
    ----------
    window, horizon : int
        The estimator's input window and forecast horizon, in frames.
    channels : ndarray of str or None
        Names of the input channels, in the order an array frame must follow (None when the
        estimator was fitted on an array without names).
    n_channels : int
        Values per frame.
    classes : ndarray of shape (n_classes,)
        The action labels, the columns of ``action_proba``.
    target_names : ndarray of shape (n_targets,)
        The forecast channels, the columns of ``motion``.
    n_frames : int
        Frames stepped since the last :meth:`reset`.

    See Also
    --------
    replay : Stream a logged recording through a predictor, printing its live predictions.
    export_onnx : The network for use outside Python, through onnxruntime.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.online import OnlinePredictor
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz", "r_shoe_fz"],
    ...                               gate_hidden=(32,), expert_hidden=8, max_epochs=1,
    ...                               random_state=0).fit(X, y)
    >>> online = OnlinePredictor(est)
    >>> for t in range(10):               # frames arrive one at a time
    ...     forecast = online.step(X.iloc[t])
    >>> forecast.action_proba.shape == (5, len(est.classes_)), forecast.motion.shape
    (True, (5, 2))
    >>> np.allclose(forecast.motion, est.predict(X.iloc[:10])[-1], atol=1e-4)
    True
    >>> forecast.next_action in est.classes_
    True
    >>> online.reset()                    # a new recording starts
    """

    def __init__(self, estimator):
        self.estimator = estimator
        self._transformers, net = split_pipeline(estimator)
        # Body-weight normalization is a factor per channel: applied as such, it costs nothing.
        self._factors, other = _frame_factors(self._transformers, estimator.n_features_in_)
        if other is None:
            self._transformers = None
        self._net = net
        self.window, self.horizon = net.window, net.horizon
        self.n_channels = estimator.n_features_in_
        self.channels = getattr(estimator, "feature_names_in_", None)
        self._positions = (
            None if self.channels is None else {name: i for i, name in enumerate(self.channels)}
        )
        self._channels_out = getattr(net, "feature_names_in_", None)
        self.classes, self.target_names = net.classes_, net.target_names_
        self._stepper = _GMoEStepper.build(net) or _WindowStepper(net)
        self.reset()

    def __repr__(self):
        return (
            f"OnlinePredictor({type(self.estimator).__name__}, window={self.window}, "
            f"horizon={self.horizon}, n_frames={self.n_frames})"
        )

    def reset(self):
        """Forget the past frames: the next frame starts a new recording."""
        self._stepper.reset()
        self.n_frames = 0

    def step(self, frame):
        """Add the newest frame and forecast the next ``horizon`` frames.

        Parameters
        ----------
        frame : array-like of shape (n_channels,), dict or pandas Series
            The frame's values in the units of X: an array in the order of ``channels``, or a
            mapping (dict, Series, one-row DataFrame) from channel name to value, in any order.

        Returns
        -------
        forecast : Forecast
            Named tuple of ``action_proba`` (horizon, n_classes), ``motion`` (horizon,
            n_targets) in the units of the estimator's input (see :class:`Forecast`),
            ``classes``, ``target_names`` and ``next_action``,
            the most likely action of the next frame.

        Raises
        ------
        ValueError
            If the frame has the wrong number of values, unknown or missing channel names, or a
            missing, non-numeric or infinite value (the message names the channel).
        """
        values = self._frame_values(frame)
        if self._factors is not None:
            values = values * self._factors
        elif self._transformers is not None:
            values = self._transform(values)
        with torch.inference_mode():
            proba, motion = self._stepper.push(values)
        self.n_frames += 1
        proba = proba.astype(np.float64)
        return Forecast(
            action_proba=proba,
            motion=self._net._to_units(motion),
            classes=self.classes,
            target_names=self.target_names,
            next_action=self.classes[proba[0].argmax()],
        )

    # ------------------------------------------------------------------ frame checks
    def _frame_values(self, frame):
        """The frame as float64 values in channel order, checked."""
        if isinstance(frame, pd.DataFrame):
            if len(frame) != 1:
                raise ValueError(
                    f"step takes one frame; got a DataFrame of {len(frame)} rows (use the "
                    f"estimator's predict for a block of frames)."
                )
            frame = frame.iloc[0]
        if isinstance(frame, (Mapping, pd.Series)):
            values = self._values_by_name(frame)
        else:
            try:
                values = np.asarray(frame, dtype=np.float64)
            except (TypeError, ValueError):
                flat = np.asarray(frame, dtype=object).ravel()
                self._raise_non_numeric(range(len(flat)), flat)
            if values.ndim == 2 and len(values) == 1:
                values = values[0]
            if values.shape != (self.n_channels,):
                raise ValueError(
                    f"The frame has shape {values.shape}; the model takes one frame of "
                    f"{self.n_channels} channels, shape ({self.n_channels},)"
                    + (" (a dict or Series by channel name also works)." if self.channels is not
                       None else ".")
                )
        self._check_finite(values, self.channels, "frame")
        return values

    def _values_by_name(self, frame):
        if self._positions is None:
            raise ValueError(
                "The model was fitted on an array without channel names: pass the frame as an "
                f"array of its {self.n_channels} values in the order of the training columns."
            )
        if isinstance(frame, pd.Series):
            if frame.index.has_duplicates:
                twice = frame.index[frame.index.duplicated()].unique().tolist()
                raise ValueError(f"The frame lists channels more than once: {twice[:5]}.")
            keys, items = frame.index.tolist(), frame.tolist()
        else:
            keys, items = list(frame.keys()), list(frame.values())
        positions = [self._positions.get(key, -1) for key in keys]
        if len(positions) != self.n_channels or -1 in positions:
            unknown = [key for key, at in zip(keys, positions) if at < 0]
            missing = sorted(set(self._positions) - set(keys), key=self._positions.get)
            problems = []
            if missing:
                problems.append(f"lacks {len(missing)} channels {missing[:5]}")
            if unknown:
                problems.append(f"has {len(unknown)} unknown channels {unknown[:5]}")
            raise ValueError(
                f"The frame {' and '.join(problems)}; the model takes the "
                f"{self.n_channels} channels of `channels`, by name in any order."
            )
        values = np.empty(self.n_channels)
        try:
            values[positions] = items
        except (TypeError, ValueError):
            self._raise_non_numeric(keys, items)
        return values

    def _raise_non_numeric(self, keys, items):
        for key, item in zip(keys, items):
            try:
                float(item)
            except (TypeError, ValueError):
                where = key if isinstance(key, str) else self._channel_name(self.channels, key)
                raise ValueError(
                    f"The frame has the non-numeric value {item!r} in channel {where!r}."
                ) from None
        raise ValueError("The frame must be numbers, one per channel.")

    @staticmethod
    def _channel_name(names, position):
        return names[position] if names is not None else f"channel {position}"

    def _check_finite(self, values, names, what):
        finite = np.isfinite(values)
        if not finite.all():
            bad = np.flatnonzero(~finite)
            listed = [self._channel_name(names, k) for k in bad[:5]]
            raise ValueError(
                f"The {what} has {values[bad[0]]} in channel {listed[0]!r}"
                + (f" ({len(bad)} non-finite values, in {listed})" if len(bad) > 1 else "")
                + ": interpolate or hold the last good value before stepping."
            )

    def _transform(self, values):
        """The Pipeline's transformers applied to one frame."""
        transformers = self._transformers
        if self.channels is not None:
            row = pd.DataFrame(values[None], columns=self.channels)
        else:
            row = values[None]
        out = transformers.transform(row)
        if isinstance(out, pd.DataFrame) and self._channels_out is not None:
            if not out.columns.equals(pd.Index(self._channels_out)):
                raise ValueError(
                    "The Pipeline's transformers give other channels than the estimator was "
                    "fitted on."
                )
        out = np.asarray(out, dtype=np.float64)
        if out.shape != (1, self._net.n_features_in_):
            raise ValueError(
                f"The Pipeline's transformers turned a frame into shape {out.shape}; the "
                f"estimator takes {self._net.n_features_in_} channels per frame. The steps "
                f"before the estimator must transform frames one by one."
            )
        self._check_finite(out[0], self._channels_out, "transformed frame")
        return out[0]


# ---------------------------------------------------------------------------------------------
# Replay of a logged recording
# ---------------------------------------------------------------------------------------------


def replay(estimator, X, y=None, *, rate=25.0, file=sys.stdout, every=5.0, hold=3):
    """Stream a logged recording frame by frame through an :class:`OnlinePredictor`.

    As the paper's online pipeline streamed the sensor data to the network, the frames of ``X``
    are stepped one at a time, at ``rate`` frames per second, and the live prediction is
    printed: the time, the most likely next action and its probability, the label measured at
    the next frame (when ``y`` is given) and the time the step took. So that the terminal stays
    readable a line is printed when the predicted action changes (and has held for ``hold``
    frames), and every ``every`` seconds; a summary of the latencies ends the output.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier, Pipeline or OnlinePredictor
        A fitted model (see :class:`OnlinePredictor`), or a predictor, which is reset first.
    X : DataFrame or array-like of shape (n_frames, n_channels)
        The recording, frames in time order, in the units the model was fitted on. A numeric
        index of a DataFrame (as :func:`~sklearn_gmoe.datasets.load_recording` gives, seconds
        from the start) gives the printed times.
    y : array-like of shape (n_frames,), default=None
        Measured action label of each frame, printed beside the prediction and scored.
    rate : float or None, default=25.0
        Frames per second, as the sensors stream them (the paper resamples to 25 Hz);
        None or 0 steps as fast as possible.
    file : file-like or None, default=sys.stdout
        Where to print; None prints nothing.
    every : float, default=5.0
        Seconds of recording between periodic lines (frames at ``rate``, or 25 Hz, without
        a time index).
    hold : int, default=3
        Frames a new predicted action must hold before its line is printed, so that a
        prediction flickering between two actions does not flood the output.

    Returns
    -------
    summary : dict
        ``steps`` (frames stepped), ``median_ms``, ``p99_ms`` and ``max_ms`` (latency of a
        step), ``budget_ms`` (``1000 / rate``, None without a rate), ``late`` (steps that took
        longer than the budget) and, with ``y``, ``next_action_accuracy`` (share of frames
        whose predicted next action is the label measured at the next frame).

    See Also
    --------
    OnlinePredictor : The frame-by-frame predictor replay drives.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.online import replay
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz"], gate_hidden=(32,),
    ...                               expert_hidden=8, max_epochs=1, random_state=0).fit(X, y)
    >>> summary = replay(est, X, y, rate=None, file=None)
    >>> summary["steps"]
    500
    """
    predictor = estimator if isinstance(estimator, OnlinePredictor) else OnlinePredictor(estimator)
    predictor.reset()
    frames, times = _replay_frames(predictor, X)
    n_frames = len(frames)
    labels = None
    if y is not None:
        labels = np.asarray(y.to_numpy() if isinstance(y, pd.Series) else y)
        if labels.shape != (n_frames,):
            raise ValueError(
                f"y must give the measured label of each frame: {n_frames} values, got shape "
                f"{labels.shape}."
            )
    fs = rate if rate else 25.0
    if times is None:
        times = np.arange(n_frames) / fs
    budget = 1000.0 / rate if rate else None
    out = _Printer(file)
    what = type(predictor._net).__name__
    pace = f"{rate:g} frames/s ({budget:.0f} ms a frame)" if rate else "full speed"
    out(f"Replaying {n_frames} frames ({times[-1] - times[0]:.1f} s) through {what}, at {pace}.")
    out(
        f"A line when the predicted next action changes (*), and every {every:g} s."
        + (" 'measured' is the label of the next frame." if labels is not None else "")
    )
    out(
        f"{'time [s]':>9}  {'next action':<14}{'prob':>6}"
        + (f"  {'measured':<14}" if labels is not None else "  ")
        + f"{'step [ms]':>9}"
    )
    latencies = np.empty(n_frames)
    hits = 0
    shown, candidate, streak, next_line = None, None, 0, times[0]
    start = time.perf_counter()
    for t in range(n_frames):
        if rate:
            delay = start + t / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        tic = time.perf_counter()
        try:
            forecast = predictor.step(frames[t])
        except ValueError as error:
            raise ValueError(f"Frame {t} (time {times[t]:.2f} s): {error}") from None
        latencies[t] = (time.perf_counter() - tic) * 1e3
        action = forecast.next_action
        measured = labels[t + 1] if labels is not None and t + 1 < n_frames else None
        hits += measured is not None and action == measured
        streak = streak + 1 if action == candidate else 1
        candidate = action
        changed = action != shown and streak >= hold
        if changed or times[t] >= next_line or t == n_frames - 1:
            proba = forecast.action_proba[0, forecast.classes == action][0]
            out(
                f"{times[t]:9.2f}  {str(action):<14}{proba:6.2f}"
                + (f"  {'' if measured is None else str(measured):<14}" if labels is not None
                   else "  ")
                + f"{latencies[t]:9.2f}"
                + ("  *" if changed and shown is not None else "")
            )
            shown = action
            while next_line <= times[t]:
                next_line += every
    summary = {
        "steps": n_frames,
        "median_ms": float(np.median(latencies)),
        "p99_ms": float(np.percentile(latencies, 99)),
        "max_ms": float(latencies.max()),
        "budget_ms": budget,
        "late": int((latencies > budget).sum()) if budget else 0,
    }
    if labels is not None and n_frames > 1:
        summary["next_action_accuracy"] = hits / (n_frames - 1)
    line = (
        f"{n_frames} steps: median {summary['median_ms']:.2f} ms, p99 {summary['p99_ms']:.2f} ms, "
        f"max {summary['max_ms']:.2f} ms a step"
    )
    if budget:
        line += (
            f" ({100 * summary['median_ms'] / budget:.1f}% of the {budget:.0f} ms budget, "
            f"{summary['late']} over it)"
        )
    out(line + ".")
    if "next_action_accuracy" in summary:
        out(
            f"The predicted next action was the measured one at "
            f"{100 * summary['next_action_accuracy']:.1f}% of the frames."
        )
    return summary


class _Printer:
    """Print lines to ``file`` as they come (flushed), or nowhere when ``file`` is None."""

    def __init__(self, file):
        self.file = file

    def __call__(self, line):
        if self.file is not None:
            print(line, file=self.file, flush=True)


def _replay_frames(predictor, X):
    """Rows of ``X`` as float64 arrays in the predictor's channel order, and their times."""
    times = None
    if isinstance(X, pd.DataFrame):
        index = X.index
        if pd.api.types.is_numeric_dtype(index) and not isinstance(index, pd.RangeIndex):
            times = index.to_numpy(dtype=np.float64)
        if predictor.channels is not None:
            missing = [name for name in predictor.channels if name not in X.columns]
            if missing:
                raise ValueError(
                    f"X lacks {len(missing)} of the model's channels: {missing[:5]}."
                )
            X = X[list(predictor.channels)]
        values = X.to_numpy()
    else:
        values = np.asarray(X)
    if values.ndim != 2 or len(values) == 0:
        raise ValueError(
            f"X must be frames, shape (n_frames, n_channels) with at least one frame; got shape "
            f"{values.shape}."
        )
    return values, times


# ---------------------------------------------------------------------------------------------
# Export
# ---------------------------------------------------------------------------------------------


class _DeployedNetwork(nn.Module):
    """The fitted network from raw frames to outputs in the units of X, for export.

    ``frames`` ``(batch, window, n_channels)`` in the units of X -> (optional per-channel factors
    of the Pipeline's body-weight normalization) -> the estimator's standardization -> network
    -> action probabilities and the motion in the units of the estimator's input (as its
    ``predict`` gives them: after a body-weight normalization, wrenches per body weight).
    """

    def __init__(self, net, factors=None):
        super().__init__()
        self.network = net.module_
        scaler, targets = net.scaler_, net.target_indices_

        def buffer(values):
            return torch.as_tensor(np.asarray(values, dtype=np.float32))

        self.register_buffer("factors", None if factors is None else buffer(factors))
        self.register_buffer("mean", buffer(scaler.mean_))
        self.register_buffer("scale", buffer(scaler.scale_))
        self.register_buffer("target_mean", buffer(scaler.mean_[targets]))
        self.register_buffer("target_scale", buffer(scaler.scale_[targets]))

    def forward(self, frames):
        if self.factors is not None:
            frames = frames * self.factors
        log_proba, motion = self.network((frames - self.mean) / self.scale)
        return log_proba.exp(), motion * self.target_scale + self.target_mean


def _frame_factors(transformers, n_channels):
    """The Pipeline's transformers as per-channel factors, when all are BodyWeightNormalizers.

    Returns ``(factors, None)``, ``factors`` None without transformers, or ``(None, name)`` with
    the name of the first step that is not a BodyWeightNormalizer.
    """
    if transformers is None:
        return None, None
    factors = np.ones(n_channels)
    for name, step in transformers.steps:
        if step in (None, "passthrough"):
            continue
        if not isinstance(step, BodyWeightNormalizer):
            return None, name
        factors[step.columns_] *= 1.0 / (step.mass * step.g)  # as its transform computes
    return factors, None


def export_onnx(estimator, path, *, opset=17):
    """Write the fitted network to an ONNX file, from raw frames to outputs in the units of X.

    The ONNX model takes the input windows as the sensors give them and includes the rest: the
    body-weight normalization of a Pipeline's
    :class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer` steps, the estimator's
    standardization, the network (at inference: batch norms with their running statistics, no
    dropout) and the conversion of the motion out of standardized units.

    - input ``frames``: float32 ``(batch, window, n_channels)``, the last ``window`` frames in
      time order, channels in the order of the estimator's ``feature_names_in_``;
    - output ``action_proba``: float32 ``(batch, horizon, n_classes)``;
    - output ``motion``: float32 ``(batch, horizon, n_targets)``, in the units of the
      estimator's input, as ``predict`` gives them (wrenches per body weight after a
      Pipeline's BodyWeightNormalizer).

    The model's metadata (``metadata_props``) records ``classes``, ``target_names`` and
    ``channels`` (JSON lists) and ``window`` and ``horizon``. Its outputs equal the estimator's
    ``predict_action_proba`` and ``predict`` on the same windows (to float32 precision). Pad the
    first windows of a recording with its first frame, as the estimator does.

    The export uses the TorchScript-based exporter of ``torch.onnx`` (deprecated in favour of
    the ``torch.export``-based one but, for these networks, exact and about 20 times faster).

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        Fitted; a Pipeline's steps before the estimator must be BodyWeightNormalizers.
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
    >>> from sklearn_gmoe.online import export_onnx
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz", "r_shoe_fz"],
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
    >>> proba, motion = session.run(None, {"frames": frames[None, 100 - window : 100]})
    >>> proba.shape == (1, 5, len(classes)), motion.shape
    (True, (1, 5, 2))
    >>> next_action = classes[proba[0, 0].argmax()]
    >>> bool(np.allclose(motion[0], est.predict(X)[99], rtol=1e-4, atol=1e-4))
    True
    """
    import onnx  # the ``export`` extra

    transformers, net = split_pipeline(estimator)
    factors, other = _frame_factors(transformers, estimator.n_features_in_)
    if other is not None:
        step = transformers.named_steps[other]
        raise ValueError(
            f"Cannot export the Pipeline step {other!r} ({type(step).__name__}): only "
            f"BodyWeightNormalizer steps go into the ONNX model. Export the final estimator "
            f"and apply the other steps to the frames before the model."
        )
    model = _DeployedNetwork(net, factors)
    model = model.to("cpu").eval()
    example = torch.as_tensor(
        np.broadcast_to(net.scaler_.mean_, (1, net.window, net.n_features_in_)).copy(),
        dtype=torch.float32,
    )
    path = str(path)
    names = getattr(estimator, "feature_names_in_", None)
    if names is None:
        names = [f"x{i}" for i in range(estimator.n_features_in_)]
    metadata = {
        "classes": json.dumps(np.asarray(net.classes_).tolist()),
        "target_names": json.dumps(np.asarray(net.target_names_).tolist()),
        "channels": json.dumps(np.asarray(names).tolist()),
        "window": str(net.window),
        "horizon": str(net.horizon),
        "producer": f"sklearn-gmoe {type(net).__name__}",
    }
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            (example,),
            path,
            input_names=["frames"],
            output_names=["action_proba", "motion"],
            dynamic_axes={"frames": {0: "batch"}, "action_proba": {0: "batch"},
                          "motion": {0: "batch"}},
            opset_version=opset,
            dynamo=False,
        )
    proto = onnx.load(path)
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(proto, path)
    return path
