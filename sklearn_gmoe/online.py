"""Real-time use of a fitted model: frame-by-frame prediction.

On a robot or an exoskeleton the frames arrive one at a time, at 25 Hz in the paper (a 40 ms
budget per frame), and at every frame the model forecasts the next second.
:class:`OnlinePredictor` keeps the last ``window`` frames and answers each new frame with the
action probabilities and the motion forecast of the next ``horizon`` frames, exactly as the
estimator's ``predict*`` methods would on the same window, in under a millisecond for the
paper's network on one CPU thread. :func:`~sklearn_gmoe.replay.replay` streams a logged
recording through it; :func:`~sklearn_gmoe.export.export_onnx` writes the same function to an
ONNX file for use outside Python.
"""

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import pandas as pd
import torch

from .adaptation import AdaptiveForecast, AdaptiveIntervals, fresh_adapter
from .preprocessing import RunningStandardizer, split_pipeline
from .steppers import FoldedForest, GMoEStepper, WindowStepper

__all__ = ["Forecast", "OnlinePredictor"]


def _converts(item):
    """Whether ``float(item)`` works."""
    try:
        float(item)
    except (TypeError, ValueError):
        return False
    return True


class Forecast(NamedTuple):
    """What :meth:`OnlinePredictor.step` returns for one frame.

    Attributes
    ----------
    action_proba : ndarray of shape (horizon, n_classes)
        ``action_proba[k]`` are the probabilities of the actions at frame ``t + k + 1``, in the
        order of ``classes``.
    motion : ndarray of shape (horizon, n_targets)
        ``motion[k]`` forecasts the target channels at frame ``t + k + 1``, as ``predict``
        gives them: in the units of X (N and N m for the wrenches, whatever ``body_mass``).
        With ``adapt_forecast``, the adapted forecast
        (:class:`~sklearn_gmoe.adaptation.AdaptiveForecast`).
    classes : ndarray of shape (n_classes,)
        The action labels, the estimator's ``classes_``.
    target_names : ndarray of shape (n_targets,)
        The forecast channels, the estimator's ``target_names_``.
    next_action : object
        The most likely action of the next frame, ``classes[action_proba[0].argmax()]``.
    std : ndarray of shape (horizon, n_targets) or None
        The standard deviation of ``motion``, as ``predict(X, return_std=True)`` gives it (None
        for a model without uncertainty).
    lower, upper : ndarray of shape (horizon, n_targets) or None
        With ``adapt``: the bounds of the adapted interval of ``motion``
        (:class:`~sklearn_gmoe.adaptation.AdaptiveIntervals`); None without.
    """

    action_proba: np.ndarray
    motion: np.ndarray
    classes: np.ndarray
    target_names: np.ndarray
    next_action: object
    std: np.ndarray = None
    lower: np.ndarray = None
    upper: np.ndarray = None


class OnlinePredictor:
    """Predict actions and motion frame by frame, as the frames of a recording arrive.

    The predictor keeps the last ``window`` frames (the estimator's ``input_window_``).
    :meth:`step` takes the newest frame and
    returns the probabilities of the actions and the forecast of the target channels over the
    next ``horizon`` frames: the same numbers as the estimator's :meth:`predict_action_proba`
    and :meth:`predict` give for that frame of the whole recording, the first frames included
    (their window is padded with the recording's first frame, as the estimator does).

    For the GMoE network the predictor computes the network's function with less work per
    frame: each frame's LSTM input projection is computed once when it arrives, the batch
    normalizations are folded into the dense layers and the buffers are preallocated. When the
    linear path reads more frames than the gate and the experts, a worker thread computes, once
    a forecast is out, its products of the frames the next window shares with this one, so that
    the next step only multiplies the new frame (the numbers do not change). Back to back on one
    CPU thread (``benchmarks/bench_online.py``), a step of the paper's network (2.21 M
    parameters) takes about 0.6 ms, of the default GMoE 0.8 to 0.9 ms, and 1.1 ms with both
    adaptations; paced at 25 Hz, with the caches cold between frames, 2.5 to 3 ms. Run
    ``torch.set_num_threads(1)`` for steady timings. The GMoE steps on the CPU from CPU copies
    of its weights, whatever the estimator's ``device`` (a model fitted on a GPU too). Other
    networks run as they are, on the estimator's device, from a ring buffer of standardized
    frames (each window sent there, the outputs brought back); ``load(path, device="cpu")``
    gives a model that runs on the CPU.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        A fitted estimator, or a fitted Pipeline ending with one. The Pipeline's other steps
        are applied to each frame on its own, so they must transform frames one by one (and
        cost their own time per frame: the body-weight normalization is faster inside the
        estimator, ``body_mass``). The predictor copies the weights it needs: make a new one
        after fitting the estimator again.
    adapt : bool or AdaptiveIntervals, default=False
        Adapt the prediction intervals to the misses observed so far: each frame's target
        channels are the truth of the forecasts made 1 ... ``horizon`` frames before, and
        ``lower``/``upper`` of the :class:`Forecast` are the adapted intervals. True uses
        ``AdaptiveIntervals()`` (90 % intervals); an instance gives the parameters (a copy is
        used). Needs a model with uncertainty. The same numbers for a whole recording:
        :func:`~sklearn_gmoe.adaptation.backtest`.
    adapt_forecast : bool or AdaptiveForecast, default=False
        Adapt the forecasts to the truths observed so far: each step's change from the last
        frame is scaled per target by a gain fitted online (recursive least squares with
        forgetting); ``motion`` is the adapted forecast and the intervals are around it. True
        uses ``AdaptiveForecast()``; an instance gives the parameters. The same numbers for a
        whole recording: ``backtest(..., forecast_adapter=)``.

    Attributes
    ----------
    net : GMoERegressorClassifier or LSTMRegressorClassifier
        The estimator that forecasts (the last step of a Pipeline).
    window, horizon : int
        The estimator's input window (``input_window_``) and forecast horizon, in frames.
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
    adapter : AdaptiveIntervals or None
        The intervals' adaptation in use, started on the estimator (its levels:
        ``adapter.state_``).
    forecast_adapter : AdaptiveForecast or None
        The forecasts' adaptation in use (its gains: ``forecast_adapter.gain_``).

    See Also
    --------
    sklearn_gmoe.replay.replay : Stream a logged recording through a predictor, printing its
        live predictions.
    sklearn_gmoe.export.export_onnx : The same function for use outside Python, through
        onnxruntime.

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

    With adapted 90 % intervals (the same as ``backtest`` gives for the recording):

    >>> from sklearn_gmoe.adaptation import AdaptiveIntervals, backtest
    >>> online = OnlinePredictor(est, adapt=AdaptiveIntervals(coverage=0.9, gamma=0.02))
    >>> for t in range(10):
    ...     forecast = online.step(X.iloc[t])
    >>> result = backtest(est, X.iloc[:10], adapter=online.adapt)
    >>> np.allclose(forecast.upper, result.upper[-1], atol=1e-4)
    True
    """

    def __init__(self, estimator, adapt=False, adapt_forecast=False):
        self.estimator = estimator
        self.adapt = adapt
        self.adapt_forecast = adapt_forecast
        self._transformers, net = split_pipeline(estimator)
        self.net = net
        self._units = net.units_
        self.window, self.horizon = net.input_window_, net.horizon
        self.n_channels = estimator.n_features_in_
        self.channels = getattr(estimator, "feature_names_in_", None)
        self._positions = (
            None if self.channels is None else {name: i for i, name in enumerate(self.channels)}
        )
        self._channels_out = getattr(net, "feature_names_in_", None)
        self.classes, self.target_names = net.classes_, net.target_names_
        n_channels = net.n_features_in_
        # a classifier gate runs on the current window each frame: the stepper's, or with
        # gate_standardize="recording" the window of the frames standardized by the recording's
        # (a forest descends all its trees at once: FoldedForest)
        self._running = gate = None
        classifier = getattr(net, "gate_classifier_", None)
        if classifier is not None:
            classifier = FoldedForest.build(classifier) or classifier
            gate = lambda window: net._gate_window_log_proba(window, classifier)  # noqa: E731
            if getattr(net, "gate_standardize", "fit") == "recording":
                self._running = RunningStandardizer()
                self._gate_frames = np.zeros((1, self.window, n_channels), np.float32)
                gate = lambda window: net._gate_window_log_proba(self._gate_frames, classifier)  # noqa: E731
        self._stepper = (GMoEStepper.build(net.module_, self.window, n_channels, gate)
                         or WindowStepper(net.module_, self.window, n_channels, gate_log_proba=gate))
        self.adapter = fresh_adapter(adapt, AdaptiveIntervals, "adapt")
        self.forecast_adapter = fresh_adapter(adapt_forecast, AdaptiveForecast, "adapt_forecast")
        self._adapters = [a for a in (self.forecast_adapter, self.adapter) if a is not None]
        for adapter in self._adapters:
            adapter.start(net)
        self._targets = np.asarray(net.target_indices_)
        self.reset()

    def __repr__(self):
        return (
            f"OnlinePredictor({type(self.estimator).__name__}, window={self.window}, "
            f"horizon={self.horizon}, n_frames={self.n_frames})"
        )

    def __getstate__(self):
        raise TypeError(
            "an OnlinePredictor cannot be copied or pickled (its buffers share memory, and a "
            "worker thread may be filling them): pickle or copy the estimator, and make a new "
            "OnlinePredictor(estimator) from it."
        )

    def reset(self):
        """Forget the past frames: the next frame starts a new recording."""
        self._stepper.reset()
        if self._running is not None:
            self._running.reset()
        self.n_frames = 0
        for adapter in self._adapters:
            adapter.reset()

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
            the most likely action of the next frame, ``std`` and, with ``adapt``, the adapted
            interval ``lower``, ``upper``. The frame's target channels first score the
            intervals of the earlier forecasts that land on it.

        Raises
        ------
        ValueError
            If the frame has the wrong number of values, unknown or missing channel names, or a
            missing, non-numeric or infinite value (the message names the channel).
        """
        values = self._frame_values(frame)
        if self._transformers is not None:
            values = self._transform(values)
        inputs, weight = self._units.to_inputs(values[None])
        if self._running is not None:  # the recording's standardization, the window shifted
            frame = self._running.push(inputs[0])
            if self.n_frames:
                self._gate_frames[0, :-1] = self._gate_frames[0, 1:]
                self._gate_frames[0, -1] = frame
            else:  # the first frame fills the window, as batch predictions pad it
                self._gate_frames[0] = frame
        with torch.inference_mode():
            proba, motion, variance = self._stepper.push(inputs[0])
        self.n_frames += 1
        proba = proba.astype(np.float64)
        motion = self._units.to_units(motion[None], weight)[0]
        std = None if variance is None else self._units.std_to_units(variance[None], weight)[0]
        lower = upper = None
        if self._adapters:
            truth = values[self._targets]
            if self.forecast_adapter is not None:
                motion = self.forecast_adapter.step(truth, motion)
            if self.adapter is not None:
                lower, upper = self.adapter.step(truth, motion, std)
        forecast = Forecast(
            action_proba=proba,
            motion=motion,
            classes=self.classes,
            target_names=self.target_names,
            next_action=self.classes[proba[0].argmax()],
            std=std,
            lower=lower,
            upper=upper,
        )
        self._stepper.prepare()  # the next frame's work that this one allows, while it comes
        return forecast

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
                values = np.asarray(frame)
            except ValueError:  # values that are sequences of several lengths
                raise ValueError("The frame must be numbers, one per channel.") from None
            if values.ndim == 2 and len(values) == 1:
                values = values[0]
            if values.shape != (self.n_channels,):
                raise ValueError(
                    f"The frame has shape {values.shape}; the model takes one frame of "
                    f"{self.n_channels} channels, shape ({self.n_channels},)"
                    + (" (a dict or Series by channel name also works)." if self.channels is not
                       None else ".")
                )
            values = self._numbers(range(self.n_channels), values)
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
            keys, items = frame.index.tolist(), frame.to_numpy()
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
        values[positions] = self._numbers(keys, items)
        return values

    def _numbers(self, keys, items):
        """The frame's values ``items`` (an array or list, of the channels ``keys``) as float64,
        None as NaN (refused by the finite check), or an error naming the first value that is
        not a number. Text is refused even where it reads as one ("1.5", which numpy would
        convert without a word), as predict refuses text. Numbers pass on their dtype alone,
        which keeps a step cheap."""
        try:
            array = np.asarray(items)
        except ValueError:  # a value that is a sequence
            array = None
        if array is not None and array.dtype.kind in "biuf":
            return array.astype(np.float64, copy=False)
        for key, item in zip(keys, items if isinstance(items, list) else array.tolist()):
            if isinstance(item, (str, bytes)) or not (item is None or _converts(item)):
                where = key if isinstance(key, str) else self._channel_name(self.channels, key)
                if isinstance(item, np.generic):  # 'a', not np.str_('a')
                    item = item.item()
                raise ValueError(f"The frame has the non-numeric value {item!r} in channel "
                                 f"{where!r}: each channel takes one number (not text, even "
                                 f"the text of a number).")
        try:
            return np.asarray(items, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("The frame must be numbers, one per channel.") from None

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
        if out.shape != (1, self.net.n_features_in_):
            raise ValueError(
                f"The Pipeline's transformers turned a frame into shape {out.shape}; the "
                f"estimator takes {self.net.n_features_in_} channels per frame. The steps "
                f"before the estimator must transform frames one by one."
            )
        self._check_finite(out[0], self._channels_out, "transformed frame")
        return out[0]
