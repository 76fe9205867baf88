"""The skorch net that both estimators are: the training hooks, ``fit`` and the predictions.

:class:`ForecastNet` turns frames and per-frame action labels into windows
(:mod:`~sklearn_gmoe.windows`), trains a network on them with skorch's loop and the package's
callbacks (:mod:`~sklearn_gmoe.callbacks`), and forecasts in the units of X
(:mod:`~sklearn_gmoe.units`). :class:`~sklearn_gmoe.GMoERegressorClassifier` and
:class:`~sklearn_gmoe.LSTMRegressorClassifier` are its two networks.
"""

import numbers
import warnings

import numpy as np
import pandas as pd
import torch
from skorch import NeuralNet
from skorch.callbacks import LRScheduler
from sklearn.base import BaseEstimator
from sklearn.preprocessing import StandardScaler
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.metaestimators import available_if
from sklearn.utils.validation import check_is_fitted, check_random_state

from .callbacks import EarlyStopping, ExpertShrinkageEarlyStopping, WeightAveraging, epoch_scores
from .channels import CHANNELS, channel_groups
from .metrics import INTERVAL_METRICS, MOTION_ERRORS, action_codes, add_sums, step_sums, table_i
from .network import GuidedLoss
from .preprocessing import (BodyWeightNormalizer, SlidingWindows, forecast_windows, recording_numbers,
                            resolve_channels, resolve_targets)
from .progress import best_epoch
from .uncertainty import half_width, has_spread
from .units import FrameUnits, error_scale, floored_scale
from .validation import DEFAULT_FRAME_RATE, check_frames, check_groups, check_labels, recordings_frame_rate
from .windows import NoSingletonBatches, WindowDataset, forward_chunks, horizon_steps

__all__ = ["ForecastNet"]



class ForecastNet(NeuralNet):
    """What the two estimators share: the skorch hooks, ``fit`` and the predictions.

    Subclasses define ``module``, ``_network_params`` and their ``__init__``; they change the
    training through the hooks ``_criterion_params``, ``_starts_from_forecast``,
    ``_epoch_metrics``, ``_initialize_from_data`` and ``_after_training``.
    """

    _parameter_constraints = {
        "window": [Interval(numbers.Integral, 1, None, closed="left")],
        "horizon": [Interval(numbers.Integral, 1, None, closed="left")],
        "targets": [list, tuple, np.ndarray, pd.Index, None],
        "classes": ["array-like", None],
        "body_mass": [Interval(numbers.Real, 0, None, closed="neither"), str, None],
        "b1": [Interval(numbers.Real, 0, None, closed="left")],
        "b2": [Interval(numbers.Real, 0, None, closed="left")],
        "l1": [Interval(numbers.Real, 0, None, closed="left")],
        "l2": [Interval(numbers.Real, 0, None, closed="left")],
        "validation_fraction": [Interval(numbers.Real, 0, 1, closed="left")],
        "validation": [StrOptions({"auto", "time", "recordings"})],
        "scale_floor": [Interval(numbers.Real, 0, None, closed="left")],
        "ema_decay": [Interval(numbers.Real, 0, 1, closed="left"), None],
        "patience": [Interval(numbers.Integral, 1, None, closed="left")],
        "max_epochs": [Interval(numbers.Integral, 1, None, closed="left")],
        "batch_size": [Interval(numbers.Integral, 1, None, closed="left")],
        "epoch_windows": [Interval(numbers.Integral, 1, None, closed="left"), None],
        "lr": [Interval(numbers.Real, 0, None, closed="neither")],
        "monitor": [StrOptions({"valid_loss", "valid_mae",
                                *(f"valid_motion_{error}" for error in MOTION_ERRORS.values())})],
        "tol": [Interval(numbers.Real, 0, None, closed="left")],
        "random_state": ["random_state"],
        "frame_rate": [Interval(numbers.Real, 0, None, closed="neither"), None],
    }

    #: The frame rate (Hz) of a model without ``frame_rate_`` (one saved before it): the paper's.
    DEFAULT_FRAME_RATE = DEFAULT_FRAME_RATE  # sklearn_gmoe.validation's
    #: The parts of the network (its attributes) whose parameters ``ema_decay`` leaves raw.
    NOT_AVERAGED = ()
    #: How far (relative) the rate of X at prediction may be from ``frame_rate_`` unwarned.
    FRAME_RATE_TOLERANCE = 0.05

    def __init__(self, *, optimizer, lr, max_epochs, batch_size, callbacks, verbose, device, **kwargs):
        # skorch parameters that the subclasses' signatures do not show: the loss, no skorch
        # validation split (fit splits in time itself), and mini-batches shuffled every epoch.
        kwargs.setdefault("criterion", GuidedLoss)
        kwargs.setdefault("train_split", None)
        kwargs.setdefault("iterator_train__shuffle", True)
        super().__init__(
            optimizer=optimizer,
            lr=lr,
            max_epochs=max_epochs,
            batch_size=batch_size,
            callbacks=callbacks,
            verbose=verbose,
            device=device,
            **kwargs,
        )

    def _network_params(self):
        """Keyword arguments of the network, besides those of the data."""
        raise NotImplementedError

    def _criterion_params(self):
        """Keyword arguments of the loss besides the gains."""
        return {}

    def _starts_from_forecast(self):
        """Whether the network, its experts' corrections shrunk or off, is a forecast worth
        keeping."""
        return False

    def _epoch_metrics(self):
        """The metrics recorded per epoch in ``history_`` besides skorch's ``train_loss`` and
        ``valid_loss``, with whether lower is better: the two terms of the loss, the action
        accuracy and the MAE."""
        return {"action_loss": True, self.motion_metric(): True, "accuracy": False, "mae": True}

    def motion_metric(self):
        """The name of the motion loss ``L2`` the network trains on, by its error
        (:data:`~sklearn_gmoe.metrics.MOTION_ERRORS`): ``"motion_mae"`` for
        ``motion_loss="l1"``, ``"motion_mse"`` or ``"motion_huber"``; ``history_`` records
        it as ``train_<name>`` and ``valid_<name>``.

        Examples
        --------
        >>> from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier
        >>> GMoERegressorClassifier().motion_metric()
        'motion_mae'
        >>> GMoERegressorClassifier(**PAPER_GMOE).motion_metric()
        'motion_mse'
        """
        loss = {**self._criterion_params(), **self.get_params_for("criterion")}.get(
            "motion_loss", GuidedLoss().motion_loss)
        return f"motion_{MOTION_ERRORS[loss]}"

    # ------------------------------------------------------------------ skorch hooks
    def initialize_module(self):
        """Build the network for the channels, classes and targets seen in :meth:`fit`."""
        kwargs = {
            "n_channels": self.n_features_in_,
            "n_classes": len(self.classes_),
            "n_targets": len(self.target_indices_),
            "window": self.window,
            "horizon": self.horizon,
            **self._network_params(),
            **self.get_params_for("module"),
        }
        self.module_ = self.initialized_instance(self.module, kwargs)
        return self

    def get_iterator(self, dataset, training=False):
        """skorch's iterators; the training one never yields a batch of one sample, and draws
        at most ``epoch_windows`` windows an epoch (a new draw each epoch)."""
        if not training:
            return super().get_iterator(dataset, training=False)
        kwargs = self.get_params_for("iterator_train")
        batch_size = kwargs.pop("batch_size", self.batch_size)
        batch_size = len(dataset) if batch_size == -1 else batch_size
        shuffle = kwargs.pop("shuffle", False)
        if self.epoch_windows is not None and len(dataset) > self.epoch_windows:
            sampler = torch.utils.data.RandomSampler(dataset, num_samples=self.epoch_windows)
        elif shuffle:
            sampler = torch.utils.data.RandomSampler(dataset)
        else:
            sampler = torch.utils.data.SequentialSampler(dataset)
        return self.iterator_train(dataset, batch_sampler=NoSingletonBatches(sampler, batch_size), **kwargs)

    def initialize_criterion(self):
        """Build the loss ``b1 * L1 + b2 * L2`` with this estimator's gains."""
        kwargs = {"b1": self.b1, "b2": self.b2, **self._criterion_params(),
                  **self.get_params_for("criterion")}
        self.criterion_ = self.initialized_instance(self.criterion, kwargs)
        return self

    def get_params_for_optimizer(self, prefix, named_parameters):
        """Optimizer arguments; Adam-like optimizers run fused on CPU unless told otherwise."""
        args, kwargs = super().get_params_for_optimizer(prefix, named_parameters)
        if prefix == "optimizer" and self.optimizer in (torch.optim.Adam, torch.optim.AdamW):
            # Same update as the default implementation, about 1.5x faster per epoch on CPU.
            kwargs.setdefault("fused", True)
        return args, kwargs

    def get_default_callbacks(self):
        """skorch's defaults, the paper's per-epoch metrics, learning-rate decay, early stopping."""
        callbacks = list(super().get_default_callbacks()) + epoch_scores(self._epoch_metrics())
        callbacks.append(
            ("lr_decay", LRScheduler(torch.optim.lr_scheduler.StepLR, step_size=5, gamma=0.9))
        )
        if self.ema_decay is not None:  # before early stopping: it validates the average
            callbacks.append(("weight_averaging", WeightAveraging(self.ema_decay, self.NOT_AVERAGED)))
        if self.validation_fraction > 0:
            from_start = self._starts_from_forecast() and self.monitor != "valid_loss"
            stopping = ExpertShrinkageEarlyStopping if from_start else EarlyStopping
            callbacks.append(
                (
                    "early_stopping",
                    stopping(
                        monitor=self.monitor,
                        patience=self.patience,
                        threshold=self.tol,
                        threshold_mode="abs",
                        load_best=True,
                    ),
                )
            )
        return callbacks

    def get_split_datasets(self, X, y=None, **fit_params):
        """:meth:`fit` hands over the (training, validation) datasets it split in time order."""
        return X

    def get_loss(self, y_pred, y_true, X=None, training=False):
        """The paper's total loss: ``b1 * L1 + b2 * L2`` plus the l1/l2 weight penalties.

        The action and motion losses, accuracy and MAE of each batch go to ``history_``.
        """
        actions, motion = (t.to(self.device) for t in y_true)
        total, action_loss, motion_loss = self.criterion_(y_pred, (actions, motion))
        total = total + self._penalty()
        prefix = "train" if training else "valid"
        with torch.no_grad():
            batch = {
                "action_loss": action_loss,
                self.motion_metric(): motion_loss,
                "accuracy": (y_pred.log_proba.argmax(-1) == actions).float().mean(),
                "mae": (y_pred.motion - motion).abs().mean(),
            }
        for name, value in batch.items():
            self.history.record_batch(f"{prefix}_{name}", value.item())
        return total

    def _penalty(self):
        """l1 and l2 penalties on the weight matrices (not on biases or normalization)."""
        if not (self.l1 or self.l2):
            return 0.0
        penalty = 0.0
        for name, param in self.module_.named_parameters():
            if param.dim() >= 2 and name.rsplit(".", 1)[-1].startswith("weight"):
                if self.l1:
                    penalty = penalty + self.l1 * param.abs().sum()
                if self.l2:
                    penalty = penalty + self.l2 * param.pow(2).sum()
        return penalty

    def get_metadata_routing(self):
        """Metadata routing as for any scikit-learn estimator: ``fit`` and friends take ``groups``.

        skorch's default routes to an internal validation splitter, which these estimators do not
        use: validation is always the last part of the training frames.
        """
        return BaseEstimator.get_metadata_routing(self)

    # ------------------------------------------------------------------ data checks
    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        # fit needs y, the action label of each frame
        tags.target_tags.required = True
        tags.target_tags.one_d_labels = True
        return tags

    def _check_params(self):
        """scikit-learn's validation of the parameters (``_parameter_constraints``), plus the
        checks that relate several parameters (in the subclasses)."""
        BaseEstimator._validate_params(self)
        motion = f"valid_{self.motion_metric()}"
        if self.monitor.startswith("valid_motion_") and self.monitor != motion:
            raise ValueError(f"monitor={self.monitor!r} watches a motion loss the network does not "
                             f"train on: with these parameters history_ records {motion!r}.")

    def _codes(self, labels, warm=False):
        """Index of each label in ``classes_``; an error for a label not in them."""
        codes = action_codes(self.classes_, labels)
        unknown = codes < 0
        if unknown.any():
            new = list(dict.fromkeys(labels[unknown]))
            where = ("the network trained on" if warm else "classes=")
            raise ValueError(
                f"y has actions not in {where} {list(self.classes_)}: {new[:5]} (first at row "
                f"{int(np.flatnonzero(unknown)[0])}). "
                + ("warm_start=True continues training with the actions of the first fit: fit "
                   "without warm_start, or declare every action with classes=." if warm
                   else "Declare every action in classes.")
            )
        return codes

    def _resolve_targets(self, names, n_channels):
        mass = None if self.normalizer_ is None else self.normalizer_.mass_column_
        targets = resolve_targets(self.targets, names, n_channels, exclude=mass)
        if mass is not None and mass in targets:
            raise ValueError(f"targets include the body-mass channel {self.body_mass!r}: it is a "
                             f"unit, not a signal to forecast.")
        return targets

    # ------------------------------------------------------------------ windows
    def _samples(self, n_frames, groups, what="X"):
        """Past and future rows of each frame (the window the network reads, padded with the
        recording's first frame, and its horizon), and which frames have both complete (a
        classifier gate's longer window may be padded, as in prediction)."""
        return forecast_windows(n_frames, groups, self._network_window(), self.horizon, what)

    def _input_window(self):
        """Frames each forecast reads: ``window`` (the GMoE's linear path may read more)."""
        return self.window

    def _network_window(self):
        """Frames of each training window the network reads: the input window here (a
        classifier gate's longer window goes to it as its probabilities)."""
        return self._input_window()

    @property
    def input_window_(self):
        """Frames each forecast of the fitted model reads: ``window``, or the longer window
        of the GMoE's linear path (``linear_window_``). The online predictor keeps this many
        frames, and the ONNX export takes this many."""
        check_is_fitted(self)
        return self._input_window()

    def _choose_window(self, Xs, groups, validation):
        """Choose what the windows depend on, from the standardized frames ``Xs``, their
        segment (``groups``: recording and part) and the ``validation`` mask, before any
        window is made (nothing here)."""

    @property
    def units_(self):
        """The conversions of the fitted model between the units of X and the network's
        (:class:`~sklearn_gmoe.units.FrameUnits`): its inputs from frames, its forecasts and
        their spread back in units."""
        check_is_fitted(self)
        return self._units()

    def _units(self):
        return FrameUnits(self.scaler_, self.target_indices_, self.normalizer_,
                          getattr(self, "std_scale_", None), getattr(self, "error_scale_", None))

    def _targets(self, Xs, codes, future_rows, samples):
        rows = future_rows[samples]
        return codes[rows], Xs[rows[:, :, None], self.target_indices_]

    # ------------------------------------------------------------------ public API
    def fit(self, X, y, groups=None):
        """Train the network on the frames of one or several recordings.

        The last ``validation_fraction`` of the frames (in row order) is held out for early
        stopping; channels are standardized with statistics of the other, training frames.
        Training uses every frame with a full window of history and a full horizon of future
        within its recording.

        With ``warm_start=True`` (a skorch parameter), each ``fit`` after the first continues
        training the network it has, with the channels, targets, actions (``classes_``) and
        standardization (``scaler_``) of the first; an action the first did not know is an
        error (declare all of them with ``classes``).

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        y : array-like of shape (n_frames,)
            Action label of each frame (any hashable labels; the string ``"None"`` is a class).
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame. Windows and targets never cross from one recording
            into another.

        Returns
        -------
        self
            The fitted estimator.
        """
        self._check_params()
        # warm_start continues the network it has: same channels, actions and standardization
        warm = self.warm_start and self.initialized_ and hasattr(self, "scaler_")
        values = check_frames(self, X, reset=not warm)
        if not warm or not hasattr(self, "frame_rate_"):  # warm_start keeps the first fit's
            self.frame_rate_ = float(self.frame_rate if self.frame_rate is not None
                                     else recordings_frame_rate(X, default=self.DEFAULT_FRAME_RATE))
        labels = check_labels(y, len(values))
        groups = check_groups(groups, len(values))
        if not warm:
            names = getattr(self, "feature_names_in_", None)
            self.normalizer_ = None
            if self.body_mass is not None:
                self.normalizer_ = BodyWeightNormalizer(mass=self.body_mass).fit(
                    X if names is not None else values)
            self.target_indices_ = self._resolve_targets(names, values.shape[1])
            self.target_names_ = (
                names[self.target_indices_]
                if names is not None
                else np.array([f"x{i}" for i in self.target_indices_], dtype=object)
            )
            self.classes_ = np.unique(labels if self.classes is None else np.asarray(self.classes))
        codes = self._codes(labels, warm)

        n_frames = len(values)
        recording = recording_numbers(groups, n_frames)
        validation = self._validation_part(recording)
        # The validation part is a recording of its own: no training window reaches into it.
        segments = 2 * recording + validation
        if not warm:
            self._fit_scaler(values, ~validation)
            self.error_scale_ = error_scale(values[:, self.target_indices_])
        Xs, _ = self._units().to_inputs(values)
        if not warm:
            self._choose_window(Xs, segments, validation)
        past_rows, future_rows, samples = self._samples(n_frames, segments, None)
        train, valid = samples & ~validation, samples & validation
        parts = [(~validation, "training")] + [(validation, "validation")] * bool(validation.any())
        for part, name in parts:
            if not (samples & part).any():  # the error, for this part alone
                self._samples(int(part.sum()), recording[part],
                              f"The {name} part of X (validation={self.validation_!r}, "
                              f"validation_fraction={self.validation_fraction}, "
                              f"{int(part.sum())} of {n_frames} frames)")

        gate = self._fit_gate(Xs, codes[future_rows], segments, train, recording)

        def dataset(mask):  # the frames the network reads (a gate's own come with gate)
            actions, motion = self._targets(Xs, codes, future_rows, mask)
            return WindowDataset(Xs[past_rows[mask]], actions, motion, recordings=recording[mask],
                                 gate=None if gate is None else gate[mask])

        datasets = (dataset(train), dataset(valid) if valid.any() else None)
        del gate  # the datasets hold their parts of it
        seed = None
        if self.random_state is not None:
            seed = int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max))
        # the caller's generators are left as they were: the CPU's, and a GPU's on a GPU
        device = torch.device(self.device or "cpu")
        cuda = device.type == "cuda"
        gpu = [device.index if device.index is not None else torch.cuda.current_device()] if cuda else []
        with torch.random.fork_rng(devices=gpu):
            if seed is not None:
                torch.default_generator.manual_seed(seed)
                if cuda:  # the generator of the fit's GPU alone
                    with torch.cuda.device(gpu[0]):
                        torch.cuda.manual_seed(seed)
            if not warm:
                self.initialize()
                self._initialize_from_data(*datasets)
            self.interrupted_ = False
            super().partial_fit(datasets, None)  # skorch's loop; it catches a KeyboardInterrupt
            self._after_training(*datasets)
        if self.interrupted_:
            # early stopping has restored the best weights; the unfinished epoch leaves no row
            if len(self.history_) and "train_loss" not in self.history_[-1]:
                del self.history_[-1]
            best = self.best_epoch()
            kept = (f"the weights of epoch {best} (best on validation so far)" if best is not None
                    else "the weights reached when interrupted")
            warnings.warn(f"Training interrupted after {len(self.history_)} complete epoch(s): the "
                          f"network keeps {kept}.", UserWarning, stacklevel=2)
        return self

    def _validation_part(self, recording):
        """Which frames are held out for early stopping and the closed-form choices: the last
        ``validation_fraction`` of the frames (``validation_="time"``), or the last recording
        (``"recordings"``, with ``validation="auto"`` the choice when ``fit`` gets two or more
        recordings), or none with ``validation_fraction=0``."""
        n_recordings = len(np.unique(recording))
        mode = self.validation
        if mode == "auto":
            mode = "recordings" if n_recordings >= 2 else "time"
        if mode == "recordings" and n_recordings < 2:
            raise ValueError(
                f"validation='recordings' holds out whole recordings, but fit got "
                f"{n_recordings} recording: pass the recording of each frame as groups, or "
                f"validation='time'.")
        self.validation_ = mode
        n_frames = len(recording)
        if self.validation_fraction == 0:
            return np.zeros(n_frames, dtype=bool)
        if mode == "recordings":
            return recording == recording[-1]
        return np.arange(n_frames) >= round(n_frames * (1 - self.validation_fraction))

    def _fit_scaler(self, values, training):
        """The standardization of the channels (``scaler_``), on the (body-weight normalized)
        training frames, each scale at least ``scale_floor`` times the median of its kind."""
        normalized = values if self.normalizer_ is None else self.normalizer_.apply_weight(values.copy())[0]
        self.scaler_ = StandardScaler().fit(normalized[training])
        if self.scale_floor:
            names = getattr(self, "feature_names_in_", None)
            if names is None:
                names = CHANNELS if values.shape[1] == len(CHANNELS) else [""] * values.shape[1]
            self.scaler_.scale_ = floored_scale(self.scaler_.scale_, channel_groups(names), self.scale_floor)

    def fit_loop(self, X, y=None, epochs=None, **fit_params):
        """skorch's training loop, noting an interruption (Ctrl-C, not early stopping)."""
        try:
            return super().fit_loop(X, y, epochs=epochs, **fit_params)
        except KeyboardInterrupt:
            self.interrupted_ = not any(getattr(callback, "stopped_", False)
                                        for _, callback in self.callbacks_)
            raise

    def _no_partial_fit(self):
        raise AttributeError(
            f"{type(self).__name__} does not support partial_fit: fit builds the windows, the "
            f"standardization and the actions from whole recordings. Use warm_start=True to "
            f"continue training with each fit."
        )

    @available_if(_no_partial_fit)
    def partial_fit(self, X, y=None, classes=None, **fit_params):
        """Not supported (the estimators have no ``partial_fit``): windows, the scaler and the
        actions are set up by :meth:`fit`. ``warm_start=True`` makes each :meth:`fit` continue
        training the network it has (same actions, same standardization)."""

    def best_epoch(self):
        """The epoch (from 1) whose weights the network kept: the best on ``monitor``, or
        None when no epoch was validated."""
        check_is_fitted(self)
        return best_epoch(self.history_, self.monitor)

    def _fit_gate(self, Xs, actions, segments, train, recording):
        """Fit an action model outside the network on the standardized frames ``Xs``, each
        frame's future ``actions`` (codes), the ``segments`` no window crosses (recordings and
        their validation parts), the mask of the ``train`` frames and their ``recording``;
        return what it gives the network with each frame's window
        (:class:`~sklearn_gmoe.windows.WindowDataset`'s ``gate``, see :meth:`_gate_inputs`):
        None here."""
        return None

    def _gate_inputs(self, Xs, groups=None):
        """The network's input per frame from the standardized frames ``Xs`` and the recording
        of each frame (``groups``): ``Xs`` here (a classifier gate adds its log-probabilities
        of each frame's window)."""
        return Xs

    def _initialize_from_data(self, train, valid):
        """Set what the network computes in closed form from the training and validation
        datasets (``valid`` may be None) before training (nothing here)."""

    def _after_training(self, train, valid):
        """Fit what follows training, on the training and validation datasets (``valid`` may
        be None): nothing here."""

    def _frames(self, X, groups=None):
        """The network's inputs, their units (:attr:`units_`), the body weight of each frame
        (or None) and the rows of each frame's window, the frames the network reads (a
        classifier gate's longer window gives it the gate's columns)."""
        units = self.units_
        self._check_frame_rate(X)
        Xs, weight = units.to_inputs(check_frames(self, X, reset=False))
        groups = check_groups(groups, len(Xs))
        rows, _ = SlidingWindows(self._network_window()).window_indices(len(Xs), groups)
        return self._gate_inputs(Xs, groups), units, weight, rows

    def _check_frame_rate(self, X):
        """Warn where X's time index gives a rate other than the one the model was trained at
        (``frame_rate_``): its forecast steps would not be the model's. Nothing for arrays or a
        ``RangeIndex`` (the online path passes arrays: it costs nothing there)."""
        if not isinstance(X, pd.DataFrame) or isinstance(X.index, pd.RangeIndex):
            return
        rate = recordings_frame_rate(X)  # several recordings, a repeated frame: no error
        trained = getattr(self, "frame_rate_", self.DEFAULT_FRAME_RATE)
        if rate is not None and abs(rate - trained) > self.FRAME_RATE_TOLERANCE * trained:
            warnings.warn(
                f"X is sampled at {rate:g} Hz, the model was trained at {trained:g} Hz: resample "
                f"it (load_recording(path, fs={trained:g})).",
                UserWarning,
                stacklevel=3,
            )

    def _action_log_proba(self, X, groups=None):
        Xs, _, _, rows = self._frames(X, groups)
        return np.concatenate([chunk.log_proba for _, chunk in
                               forward_chunks(self.module_, Xs, rows, motion=False, device=self.device)])

    def predict(self, X, groups=None, *, steps=None, targets=None, return_std=False):
        """Forecast the target channels of the next ``horizon`` frames after each frame.

        Row ``t`` is predicted from frames ``t - window + 1 ... t``; frames without a full
        history (the first ``window - 1`` of each recording) use a window padded with the
        recording's earliest frame.

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order, with the channels seen in :meth:`fit`.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.
        steps : sequence of int or None, default=None
            Only these horizon steps (1 is the next frame), in this order; None: all. The output
            holds only them, which bounds its memory on long recordings.
        targets : sequence of str or int, or None, default=None
            Only these forecast channels (names of ``target_names_`` or positions among them),
            in this order; None: all.
        return_std : bool, default=False
            Also return the standard deviation of each forecast: that of the mixture of the
            experts' distributions, calibrated on the validation part (``std_scale_``). Needs
            ``uncertainty=True``.

        Returns
        -------
        motion : ndarray of shape (n_frames, n_steps, n_targets)
            ``motion[t, k]`` forecasts frame ``t + k + 1`` (``t + steps[k]``), in the units of X.
        std : ndarray of shape (n_frames, n_steps, n_targets)
            Only with ``return_std``: the standard deviation of each forecast, in the units of X.
        """
        return self._predict(X, groups, steps, targets, spread=return_std)

    def predict_interval(self, X, groups=None, *, coverage=0.9, steps=None, targets=None):
        """Prediction intervals of the forecast: where each future value lies with probability
        ``coverage``.

        The interval is ``motion -+ q * std`` (:meth:`predict` with ``return_std``), ``q`` the
        ``coverage`` quantile of the absolute errors on the validation part in units of ``std``
        at that horizon step (``interval_quantiles_``): on data like the validation part, the
        share of true values inside is ``coverage`` (``benchmarks/uncertainty.py``).

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order, with the channels seen in :meth:`fit`.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.
        coverage : float, default=0.9
            Probability of the interval, in (0, 1).
        steps, targets : sequence or None, default=None
            As in :meth:`predict`.

        Returns
        -------
        lower, upper : ndarray of shape (n_frames, n_steps, n_targets)
            The interval's bounds, in the units of X.
        """
        motion, std = self._predict(X, groups, steps, targets, spread=True)
        half = half_width(std, coverage, self.interval_quantiles_, horizon_steps(steps, self.horizon))
        return motion - half, motion + half

    def _target_positions(self, targets):
        """Positions in ``target_names_`` of the forecast channels ``targets`` of predict (None:
        all), or an error that tells a channel of X that is no target from one X lacks."""
        names = np.asarray(self.target_names_, dtype=object)
        if targets is not None and not isinstance(targets, str):
            inputs = set(getattr(self, "feature_names_in_", ())) - set(names.tolist())
            not_targets = [name for name in targets if isinstance(name, str) and name in inputs]
            if not_targets:
                shown = ", ".join(map(repr, names[:5].tolist())) + (", ..." * (len(names) > 5))
                raise ValueError(
                    f"{not_targets[0]!r} is a column of X but not a forecast target of this "
                    f"model; its {len(names)} targets are: {shown} (target_names_)."
                )
        return resolve_channels(targets, names, len(self.target_indices_), "targets")

    def _predict(self, X, groups, steps, targets, spread):
        """``predict``: the motion, and with ``spread`` its standard deviation, in units."""
        check_is_fitted(self)
        if spread and not has_spread(self):
            raise ValueError(
                f"This {type(self).__name__} forecasts no spread: fit a GMoERegressorClassifier "
                f"with uncertainty=True (the default) for return_std and predict_interval."
            )
        Xs, units, weight, rows = self._frames(X, groups)
        step_index = horizon_steps(steps, self.horizon)
        target_index = self._target_positions(targets)
        out = np.empty((len(rows), len(step_index), len(target_index)))
        std = np.empty_like(out) if spread else None
        for part, chunk in forward_chunks(self.module_, Xs, rows, device=self.device):
            motion, variance = chunk.motion, chunk.variance
            chunk_weight = None if weight is None else weight[part]
            units.to_units(motion[:, step_index][:, :, target_index], chunk_weight, out=out[part],
                           targets=target_index)
            if spread:
                units.std_to_units(variance[:, step_index][:, :, target_index], chunk_weight,
                                   out=std[part], steps=step_index, targets=target_index)
        return (out, std) if spread else out

    def predict_action_proba(self, X, groups=None):
        """Probabilities of the actions at each of the next ``horizon`` frames.

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.

        Returns
        -------
        proba : ndarray of shape (n_frames, horizon, n_classes)
            Columns in the order of ``classes_``; each ``proba[t, k]`` sums to 1.
        """
        return np.exp(self._action_log_proba(X, groups).astype(np.float64))

    def predict_proba(self, X, groups=None):
        """Probabilities of the next frame's action, ``P(a_{t+1} | frames t-window+1..t)``.

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.

        Returns
        -------
        proba : ndarray of shape (n_frames, n_classes)
            Rows sum to 1; columns in the order of ``classes_``.
        """
        return self.predict_action_proba(X, groups)[:, 0]

    def predict_action(self, X, groups=None):
        """Most likely action at each of the next ``horizon`` frames.

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.

        Returns
        -------
        actions : ndarray of shape (n_frames, horizon)
            Labels from ``classes_``.
        """
        return self.classes_[self._action_log_proba(X, groups).argmax(-1)]

    def evaluate(self, X, y, groups=None, per_step=False, per_target=False):
        """The paper's test metrics (Table I) on labelled frames.

        Computed on every frame with a full window of history and a full horizon of future
        within its recording, against the frames and labels that follow it.

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        y : array-like of shape (n_frames,)
            Action label of each frame.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.
        per_step : bool, default=False
            Return each metric per horizon step, arrays of shape (horizon,), instead of the mean.
        per_target : bool, default=False
            Return ``mae`` and ``mse`` per target too, as arrays with a last axis of length
            ``n_targets`` (shape ``(horizon, n_targets)`` with ``per_step``): ``mae *
            error_scale_`` is then the MAE of each target in the units of X.

        Returns
        -------
        metrics : dict
            ``total_loss`` (``b1 * action_loss + b2 * mse`` plus the weight penalties,
            as the paper reports it), ``action_loss`` (cross-entropy), ``mse`` (the motion
            loss of Table I, whatever error the network trained on),
            ``accuracy`` (of the actions over the horizon steps) and ``mae`` (over targets and
            horizon steps); then the scores of the forecast's distribution (NaN for a model
            without a spread): ``coverage`` (the share of true values inside the 90 % interval
            of :meth:`predict_interval`), ``interval_score`` (its Winkler score) and ``crps``
            (:func:`~sklearn_gmoe.metrics.table_i`). Every error is in the unit of
            ``error_scale_``: each target's standard deviation over all the frames given to
            :meth:`fit`, whatever the model's own standardization, so that two models fitted
            on the same frames compare in the same unit.
        """
        self._check_frame_rate(X)
        values = check_frames(self, X, reset=False)
        units = self.units_
        Xs, weight = units.to_inputs(values)
        # the true future motion, in the unit of every reported error
        truth = units.to_error_units(values[:, self.target_indices_])
        labels = check_labels(y, len(Xs))
        groups = check_groups(groups, len(Xs))
        codes = action_codes(self.classes_, labels)  # -1, which no prediction matches
        if (codes < 0).any():
            warnings.warn(
                f"y has actions not seen in fit: {sorted(set(labels[codes < 0].tolist()))[:5]} "
                f"(known: {list(self.classes_)}). The network cannot predict them: they count as "
                f"errors in the accuracy and are left out of the action loss.",
                UserWarning,
                stacklevel=2,
            )
        past_rows, future_rows, samples = self._samples(len(Xs), groups)
        Xs = self._gate_inputs(Xs, groups)
        # Sums per horizon step, chunk by chunk: memory bounded by a chunk, not the recording.
        sums = None
        frames = np.flatnonzero(samples)
        spread = has_spread(self)
        for part, chunk in forward_chunks(self.module_, Xs, past_rows[frames], device=self.device):
            log_proba, predicted, variance = chunk.log_proba, chunk.motion, chunk.variance
            made = frames[part]  # the frame each forecast is made at, whose body weight it takes
            chunk_weight = None if weight is None else weight[made]
            rows = future_rows[made]
            predicted = units.to_error_units(units.to_units(predicted, chunk_weight))
            std = units.to_error_units(units.std_to_units(variance, chunk_weight)) if spread else None
            sums = add_sums(sums, step_sums(codes[rows], log_proba=log_proba, predicted=predicted,
                                            motion=truth[rows], std=std,
                                            quantiles=self.interval_quantiles_ if spread else None))
        with torch.no_grad():
            penalty = float(self._penalty())
        metrics = table_i(sums, b1=self.b1, b2=self.b2, penalty=penalty, per_step=per_step,
                          per_target=per_target)
        nan = np.full(self.horizon, np.nan) if per_step else np.nan
        return {**{name: nan for name in INTERVAL_METRICS}, **metrics}

    def score(self, X, y, groups=None, sample_weight=None):
        """Accuracy of the next frame's action (the first horizon step of :meth:`evaluate`).

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        y : array-like of shape (n_frames,)
            Action label of each frame.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.
        sample_weight : None
            Not supported (a Pipeline passes ``sample_weight=None`` when metadata routing is on).

        Returns
        -------
        accuracy : float
        """
        if sample_weight is not None:
            raise ValueError("sample_weight is not supported: every window counts the same.")
        return float(self.evaluate(X, y, groups=groups, per_step=True)["accuracy"][0])

    @property
    def n_parameters_(self):
        """Number of trainable parameters of the fitted network."""
        check_is_fitted(self)
        return sum(p.numel() for p in self.module_.parameters() if p.requires_grad)
