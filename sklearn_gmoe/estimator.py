"""scikit-learn estimators for simultaneous action and motion forecasting, built on skorch.

:class:`GMoERegressorClassifier` is the paper's Guided Mixture of Experts;
:class:`LSTMRegressorClassifier` is the paper's comparison model with the same interface.
Both take frames (one row per time step, rows in time order) and per-frame action labels, and
learn to forecast, from the last ``window`` frames, the actions and the target channels of the
next ``horizon`` frames.
"""

import numbers
import warnings

import numpy as np
import pandas as pd
import torch
from skorch import NeuralNet
from skorch.callbacks import EarlyStopping, LRScheduler, PassthroughScoring
from sklearn.base import BaseEstimator
from sklearn.preprocessing import StandardScaler
from sklearn.linear_model import RidgeCV
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.metaestimators import available_if
from sklearn.utils.validation import check_array, check_is_fitted, check_random_state, validate_data

from .network import GMoENetwork, GuidedLoss, LSTMNetwork
from .metrics import action_codes, add_sums, step_sums, table_i
from .preprocessing import (BodyWeightNormalizer, SlidingWindows, _resolve_channels,
                            _resolve_targets, check_groups, check_labels, forecast_windows)

__all__ = ["GMoERegressorClassifier", "LSTMRegressorClassifier", "PAPER_GMOE"]

# Frames per forward pass at prediction time: bounds memory on long recordings.
_PREDICT_CHUNK = 2048

# Levels of the quantiles kept for prediction intervals (``interval_quantiles_``).
_LEVELS = np.linspace(0.0, 1.0, 101)

# The per-epoch metrics recorded in ``history_`` besides skorch's train_loss and valid_loss,
# with whether lower is better.
_EPOCH_METRICS = {"action_loss": True, "motion_loss": True, "accuracy": False, "mae": True}


class _WindowDataset(torch.utils.data.Dataset):
    """Input windows with their future actions and motion, as tensors."""

    def __init__(self, windows, actions, motion):
        self.windows = torch.as_tensor(windows, dtype=torch.float32)
        self.actions = torch.as_tensor(actions, dtype=torch.int64)
        self.motion = torch.as_tensor(motion, dtype=torch.float32)

    def __len__(self):
        return len(self.windows)

    def __getitem__(self, i):
        return self.windows[i], (self.actions[i], self.motion[i])


class _NoSingletonBatches(torch.utils.data.Sampler):
    """Mini-batches of ``batch_size`` indices of ``sampler``, none of a single index.

    Batch normalization cannot train on one sample. Where the last batch would hold one index,
    the batch before it gives it one of its own (sizes ``batch_size - 1`` and 2); a dataset of
    one sample gives the batch ``[i, i]``, whose mean loss is that sample's. Every other batch
    is what ``DataLoader(batch_size=batch_size)`` gives, in the same order.
    """

    def __init__(self, sampler, batch_size):
        self.sampler = sampler
        self.batch_size = batch_size

    def __iter__(self):
        batches = list(torch.utils.data.BatchSampler(self.sampler, self.batch_size, drop_last=False))
        if batches and len(batches[-1]) == 1:
            if len(batches) > 1:
                batches[-1].insert(0, batches[-2].pop())
            else:
                batches[-1].append(batches[-1][0])
        return iter(batches)

    def __len__(self):
        return -(-len(self.sampler) // self.batch_size)


class _EarlyStopping(EarlyStopping):
    """skorch's early stopping, which stops by raising KeyboardInterrupt, noting that it did
    (``stopped_``), so that a stop is not taken for the user's Ctrl-C."""

    def on_train_begin(self, net, **kwargs):
        super().on_train_begin(net, **kwargs)
        self.stopped_ = False

    def on_epoch_end(self, net, **kwargs):
        try:
            super().on_epoch_end(net, **kwargs)
        except KeyboardInterrupt:
            self.stopped_ = True
            raise


class _EarlyStoppingFromStart(_EarlyStopping):
    """Early stopping on a motion score, with the experts switched off as a candidate too.

    A residual network whose experts' output layers are zero forecasts its shared part (zero
    velocity, plus the linear path), whatever the gate. After training, at every horizon step
    where the best epoch's validation MAE is not below that of the shared part alone, the
    experts' outputs are set back to zero (the gate of the best epoch is kept): the experts'
    corrections are used only at the steps where they helped on validation.
    """

    def on_train_begin(self, net, X=None, y=None, **kwargs):
        super().on_train_begin(net, X=X, y=y, **kwargs)
        self._valid = X[1] if isinstance(X, tuple) else None
        self.start_score_ = np.inf
        self.experts_off_ = np.zeros(net.horizon, dtype=bool)
        if self._valid is not None:
            scores = net._validation_scores(self._valid)
            self.start_score_, self._start_steps = scores[self.monitor], scores["mae_per_step"]

    def on_train_end(self, net, **kwargs):
        super().on_train_end(net, **kwargs)
        valid, self._valid = self._valid, None  # no copy of the data in the fitted estimator
        if valid is None:
            return
        self.experts_off_ = net._validation_scores(valid)["mae_per_step"] >= self._start_steps
        if self.experts_off_.any():
            net.module_.switch_off_experts(np.flatnonzero(self.experts_off_))
            self._sink(f"Experts switched off at {int(self.experts_off_.sum())} of {net.horizon} "
                       f"horizon steps (no better than their shared part on validation).",
                       verbose=net.verbose)


class _ForecastNet(NeuralNet):
    """What the two estimators share: data checks, windowing, training loop and predictions.

    Subclasses define ``module``, ``_network_params`` and their ``__init__``.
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
        "patience": [Interval(numbers.Integral, 1, None, closed="left")],
        "max_epochs": [Interval(numbers.Integral, 1, None, closed="left")],
        "batch_size": [Interval(numbers.Integral, 1, None, closed="left")],
        "lr": [Interval(numbers.Real, 0, None, closed="neither")],
        "monitor": [StrOptions({"valid_loss", "valid_motion_loss", "valid_mae"})],
        "tol": [Interval(numbers.Real, 0, None, closed="left")],
        "random_state": ["random_state"],
    }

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
        """Whether the network, its experts switched off, is a forecast worth keeping."""
        return False

    def _epoch_metrics(self):
        """The metrics recorded per epoch besides the loss, with whether lower is better."""
        return _EPOCH_METRICS

    def _validation_scores(self, dataset):
        """The motion scores of the network as it is: ``valid_motion_loss``, ``valid_mae`` and
        ``mae_per_step`` (horizon,)."""
        motion_loss, steps, count = 0.0, 0.0, 0
        for batch in self.get_iterator(dataset, training=False):
            _, (actions, motion) = batch
            y_pred = self.evaluation_step(batch, training=False)
            with torch.no_grad():
                motion_loss += len(motion) * float(self.criterion_(y_pred, (actions, motion))[2])
                error = (y_pred[1] - motion).abs().mean(dim=2)  # (batch, horizon)
            steps = steps + error.sum(dim=0).cpu().numpy().astype(np.float64)
            count += len(motion)
        steps = steps / count
        return {"valid_motion_loss": motion_loss / count, "valid_mae": float(steps.mean()),
                "mae_per_step": steps}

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
        """skorch's iterators; the training one never yields a batch of one sample."""
        if not training:
            return super().get_iterator(dataset, training=False)
        kwargs = self.get_params_for("iterator_train")
        batch_size = kwargs.pop("batch_size", self.batch_size)
        batch_size = len(dataset) if batch_size == -1 else batch_size
        shuffle = kwargs.pop("shuffle", False)
        sampler = (torch.utils.data.RandomSampler if shuffle else torch.utils.data.SequentialSampler)(dataset)
        return self.iterator_train(dataset, batch_sampler=_NoSingletonBatches(sampler, batch_size), **kwargs)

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
        callbacks = list(super().get_default_callbacks())
        for name, lower_is_better in self._epoch_metrics().items():
            for prefix in ("train", "valid"):
                callbacks.append(
                    (
                        f"{prefix}_{name}",
                        PassthroughScoring(
                            f"{prefix}_{name}",
                            lower_is_better=lower_is_better,
                            on_train=prefix == "train",
                        ),
                    )
                )
        callbacks.append(
            ("lr_decay", LRScheduler(torch.optim.lr_scheduler.StepLR, step_size=5, gamma=0.9))
        )
        if self.validation_fraction > 0:
            from_start = self._starts_from_forecast() and self.monitor != "valid_loss"
            stopping = _EarlyStoppingFromStart if from_start else _EarlyStopping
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
                "motion_loss": motion_loss,
                "accuracy": (y_pred[0].argmax(-1) == actions).float().mean(),
                "mae": (y_pred[1] - motion).abs().mean(),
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

    def _check_frames(self, X, reset):
        """Validate frames: numeric, finite, and the channels seen in fit (by name and number).

        In :meth:`fit` (``reset``) this is scikit-learn's ``validate_data``. At prediction the
        same checks run by hand: ``validate_data`` on a DataFrame of 144 channels costs about
        3 ms per call (``benchmarks/bench_online.py``), the whole budget of a prediction.
        """
        names = None
        if isinstance(X, pd.DataFrame):
            dtypes = X.dtypes
            if all(pd.api.types.is_numeric_dtype(dtype) for dtype in set(dtypes)):
                non_numeric = []
            else:
                non_numeric = [c for c, d in dtypes.items() if not pd.api.types.is_numeric_dtype(d)]
            if non_numeric:
                raise ValueError(
                    f"X has non-numeric channels {non_numeric[:5]}: every channel must be numeric "
                    f"(encode the action labels in y, not in X)."
                )
            names = np.asarray(X.columns, dtype=object)
            if not all(isinstance(name, str) for name in names):
                names = None
            elif X.columns.has_duplicates:
                duplicated = list(dict.fromkeys(X.columns[X.columns.duplicated()]))
                raise ValueError(f"X has duplicate channel names {duplicated[:5]}: each channel "
                                 f"needs a name of its own.")
        if reset:
            values = validate_data(self, X, reset=True, dtype=np.float64, ensure_all_finite=False)
        else:
            if names is not None:
                values = X.to_numpy(dtype=np.float64)
            else:
                values = check_array(X, dtype=np.float64, ensure_all_finite=False)
            if values.ndim != 2 or values.shape[0] == 0:
                raise ValueError(f"X must be 2-D with one row per frame; got shape {values.shape}.")
            self._check_channels(names, values.shape[1])
        bad = ~np.isfinite(values)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            fitted_names = getattr(self, "feature_names_in_", None)
            column = fitted_names[col] if fitted_names is not None else f"column {col}"
            label = f"row {row}" + (f" (index {X.index[row]!r})" if names is not None else "")
            value = "NaN" if np.isnan(values[row, col]) else values[row, col]
            raise ValueError(
                f"X contains {value} in channel {column!r} at {label}; "
                f"{int(bad.sum())} non-finite values (NaN or infinity) in all. Interpolate or "
                f"drop them first."
            )
        return values

    def _check_channels(self, names, n_channels):
        """The channels of X at prediction time must be those of fit, in the same order."""
        fitted = getattr(self, "feature_names_in_", None)
        if fitted is not None and names is not None and not np.array_equal(names, fitted):
            missing = [c for c in fitted if c not in set(names)]
            unseen = [c for c in names if c not in set(fitted)]
            if missing or unseen:
                raise ValueError(
                    f"X does not have the channels seen in fit: missing {missing[:5]}, "
                    f"not seen in fit {unseen[:5]}."
                )
            first = int(np.flatnonzero(names != fitted)[0])
            raise ValueError(
                f"X has the channels of fit in another order (column {first} is {names[first]!r}, "
                f"fit had {fitted[first]!r}): select them as X[est.feature_names_in_]."
            )
        if fitted is not None and names is None:
            warnings.warn(
                f"X has no channel names, but {type(self).__name__} was fitted with names: "
                f"its columns are taken in the order of fit.",
                UserWarning,
                stacklevel=3,
            )
        if n_channels != self.n_features_in_:
            raise ValueError(
                f"X has {n_channels} features, but {type(self).__name__} is expecting "
                f"{self.n_features_in_} features as input (the channels of fit)."
            )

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
        targets = _resolve_targets(self.targets, names, n_channels, exclude=mass)
        if mass is not None and mass in targets:
            raise ValueError(f"targets include the body-mass channel {self.body_mass!r}: it is a "
                             f"unit, not a signal to forecast.")
        return targets

    def _normalize(self, values):
        """Frames with the wrenches divided by the body weight, and each frame's body weight
        (N), or ``(values, None)`` without ``body_mass``."""
        if self.normalizer_ is None:
            return values, None
        return self.normalizer_._apply(values.copy())

    def _inputs(self, values):
        """The network's inputs from checked frames: ``(standardized float32 frames, body
        weight of each frame or None)``. Every path to the network goes through here."""
        values, weight = self._normalize(values)
        inputs = ((values - self.scaler_.mean_) / self.scaler_.scale_).astype(np.float32)
        if weight is not None and self.normalizer_.mass_column_ is not None:
            inputs[:, self.normalizer_.mass_column_] = 0.0  # a unit, not a signal
        return inputs, weight

    # ------------------------------------------------------------------ windows
    def _samples(self, n_frames, groups, what="X"):
        """Past and future rows of each frame, and which frames have both complete."""
        return forecast_windows(n_frames, groups, self.window, self.horizon, what)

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
        values = self._check_frames(X, reset=not warm)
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
        validation = np.arange(n_frames) >= round(n_frames * (1 - self.validation_fraction))
        # The validation part is a recording of its own: no training window reaches into it.
        recording = pd.factorize(groups)[0] if groups is not None else np.zeros(n_frames, int)
        past_rows, future_rows, samples = self._samples(n_frames, 2 * recording + validation, None)
        train, valid = samples & ~validation, samples & validation
        parts = [(~validation, "training")] + [(validation, "validation")] * (self.validation_fraction > 0)
        for part, name in parts:
            if not (samples & part).any():  # the error, for this part alone
                self._samples(int(part.sum()), recording[part],
                              f"The {name} part of X (validation_fraction="
                              f"{self.validation_fraction}, {int(part.sum())} of {n_frames} frames)")
        if not warm:
            self.scaler_ = StandardScaler().fit(self._normalize(values)[0][~validation])
        Xs, _ = self._inputs(values)

        def dataset(mask):
            actions, motion = self._targets(Xs, codes, future_rows, mask)
            return _WindowDataset(Xs[past_rows[mask]], actions, motion)

        datasets = (dataset(train), dataset(valid) if valid.any() else None)
        seed = None
        if self.random_state is not None:
            seed = int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max))
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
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
        key = f"{self.monitor}_best"
        best = [row["epoch"] for row in self.history_ if row.get(key)]
        return best[-1] if best else None

    def _initialize_from_data(self, train, valid):
        """Set what the network computes in closed form from the training and validation
        datasets (``valid`` may be None) before training (nothing here)."""

    def _after_training(self, train, valid):
        """Fit what follows training, on the training and validation datasets (``valid`` may
        be None): nothing here."""

    def _frames(self, X, groups=None):
        """The network's inputs (:meth:`_inputs`) and the rows of each frame's window."""
        check_is_fitted(self)
        Xs, weight = self._inputs(self._check_frames(X, reset=False))
        groups = check_groups(groups, len(Xs))
        rows, _ = SlidingWindows(self.window).window_indices(len(Xs), groups)
        return Xs, weight, rows

    def _forward(self, Xs, rows, motion=True):
        """The network on the windows ``Xs[rows]``, chunk by chunk (memory bounded by a chunk
        besides what the caller keeps): yields ``(rows slice, action log-probabilities,
        standardized motion or None, its variance or None)``. Without motion only the action
        part runs (the gate); the variance comes from a network with a spread."""
        module = self.module_
        module.eval()
        for start in range(0, len(rows), _PREDICT_CHUNK):
            with torch.inference_mode():
                batch = torch.from_numpy(Xs[rows[start : start + _PREDICT_CHUNK]]).to(self.device)
                out = module(batch) if motion else (module.action_log_proba(batch),)
                out = [part.cpu().numpy() for part in out] + [None, None]
            yield slice(start, start + len(batch)), out[0], out[1], out[2]

    def _action_log_proba(self, X, groups=None):
        Xs, _, rows = self._frames(X, groups)
        return np.concatenate([log_proba for _, log_proba, *_ in self._forward(Xs, rows, motion=False)])

    def _to_units(self, motion, weight=None, out=None, targets=slice(None), shift=True):
        """Standardized motion ``(n, steps, targets)`` (of the ``targets`` positions among the
        forecast channels) back to the units of X, into ``out`` if given: the wrenches times
        ``weight``, the body weight of the frame each forecast is made at. Without ``shift``
        (a spread, not a value) the standardization's mean is not added."""
        channels = self.target_indices_[targets]
        out = np.multiply(motion, self.scaler_.scale_[channels], out=out, dtype=np.float64)
        if shift:
            out += self.scaler_.mean_[channels]
        if weight is not None:
            wrench = np.zeros(self.n_features_in_, dtype=bool)  # (np.isin costs 60 us a call)
            wrench[self.normalizer_.columns_] = True
            out[..., wrench[channels]] *= weight[:, None, None]
        return out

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
        half = self._half_width(std, coverage, steps)
        return motion - half, motion + half

    def _half_width(self, std, coverage, steps=None):
        """Half-widths of the ``coverage`` intervals of forecasts of standard deviation ``std``
        ``(n, steps, targets)`` at the horizon ``steps``."""
        if not (isinstance(coverage, numbers.Real) and 0 < coverage < 1):
            raise ValueError(f"coverage must be a probability in (0, 1), got {coverage!r}.")
        quantiles = [np.interp(coverage, _LEVELS, self.interval_quantiles_[:, k])
                     for k in self._horizon_steps(steps)]
        return np.asarray(quantiles)[None, :, None] * std

    def _predict(self, X, groups, steps, targets, spread):
        """``predict``: the motion, and with ``spread`` its standard deviation, in units."""
        check_is_fitted(self)
        if spread and not self._has_spread():
            raise ValueError(
                f"This {type(self).__name__} forecasts no spread: fit a GMoERegressorClassifier "
                f"with uncertainty=True (the default) for return_std and predict_interval."
            )
        Xs, weight, rows = self._frames(X, groups)
        step_index = self._horizon_steps(steps)
        target_index = _resolve_channels(targets, np.asarray(self.target_names_, dtype=object),
                                         len(self.target_indices_), "targets")
        out = np.empty((len(rows), len(step_index), len(target_index)))
        std = np.empty_like(out) if spread else None
        for part, _, motion, variance in self._forward(Xs, rows):
            chunk_weight = None if weight is None else weight[part]
            self._to_units(motion[:, step_index][:, :, target_index], chunk_weight, out=out[part],
                           targets=target_index)
            if spread:
                self._std_to_units(variance[:, step_index][:, :, target_index], chunk_weight,
                                   out=std[part], steps=step_index, targets=target_index)
        return (out, std) if spread else out

    def _has_spread(self):
        """Whether the fitted model forecasts a calibrated spread (``uncertainty=True``)."""
        return getattr(self, "std_scale_", None) is not None

    def _std_to_units(self, variance, weight=None, out=None, steps=slice(None), targets=slice(None)):
        """The network's variance ``(n, steps, targets)`` (of the 0-based horizon ``steps`` and
        the ``targets`` positions) as the calibrated standard deviation in the units of X."""
        std = np.sqrt(variance, dtype=np.float64)
        std *= self.std_scale_[steps][None, :, None]
        return self._to_units(std, weight, out=out, targets=targets, shift=False)

    def _horizon_steps(self, steps):
        """0-based positions of the 1-based horizon ``steps`` (all when None)."""
        if steps is None:
            return np.arange(self.horizon)
        values = np.asarray(steps)
        if values.ndim != 1 or values.size == 0 or values.dtype.kind not in "iu" \
                or values.min() < 1 or values.max() > self.horizon:
            raise ValueError(f"steps must be horizon steps from 1 to {self.horizon} (1 is the next "
                             f"frame); got {steps!r}.")
        return values - 1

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

    def evaluate(self, X, y, groups=None, per_step=False):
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

        Returns
        -------
        metrics : dict
            ``total_loss`` (``b1 * action_loss + b2 * motion_loss`` plus the weight penalties,
            as the paper reports it), ``action_loss`` (cross-entropy), ``motion_loss`` (MSE),
            ``accuracy`` (of the actions over the horizon steps) and ``mae`` (over targets and
            horizon steps), the errors in standardized units.
        """
        check_is_fitted(self)
        Xs, _ = self._inputs(self._check_frames(X, reset=False))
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
        # Sums per horizon step, chunk by chunk: memory bounded by a chunk, not the recording.
        sums = None
        frames = np.flatnonzero(samples)
        for part, log_proba, predicted, _ in self._forward(Xs, past_rows[frames]):
            actions, motion = self._targets(Xs, codes, future_rows, frames[part])
            sums = add_sums(sums, step_sums(actions, log_proba=log_proba, predicted=predicted,
                                            motion=motion))
        with torch.no_grad():
            penalty = float(self._penalty())
        return table_i(sums, b1=self.b1, b2=self.b2, penalty=penalty, per_step=per_step)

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


_COMMON_PARAMETERS = """
    window : int, default={window}
        Past frames the network sees (``N = 5`` in the paper: 0.2 s at 25 Hz).
    horizon : int, default=25
        Future frames to forecast (``T = 25``: 1 s at 25 Hz).
    targets : list of str or int, or None, default=None
        Channels to forecast, by name (X a DataFrame) or position. None: the paper's targets
        (:data:`~sklearn_gmoe.channels.PAPER_TARGETS`, the joint angles and shoe wrenches) that
        X has, by name, or by position for an array of the paper's 144 channels; every channel
        when X has none of them.
    classes : array-like or None, default=None
        Every action, declared up front: ``classes_`` and the columns of the probabilities
        follow it even where ``fit`` sees only some of them (a cross-validation fold, a
        recording); a label of ``y`` not in it is an error. None: the actions ``fit`` sees.
    body_mass : float, str or None, default=None
        Body mass (kg) by which the shoe wrenches are divided (times g) before the network, as
        the paper does (:class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer`); forecasts
        come back in the units of X (N, N m) all the same. A name: the channel of X that holds
        the body mass of each frame, for recordings of several subjects in one fit (it is not an
        input of the network, nor a target). None: the wrenches as they are. With one subject
        a number changes nothing (the network standardizes its inputs).
    b1 : float, default=1.0
        Gain of the action loss ``L1`` (cross-entropy) in ``L = b1 L1 + b2 L2``.
    b2 : float, default=0.2
        Gain of the motion loss ``L2`` (mean squared error, standardized units).
"""

_TRAINING_PARAMETERS = """
    l1, l2 : float, default=0.0
        Penalties on the sum of absolute and squared weights of every weight matrix, added to
        the loss. The paper used 1e-2 each, which forecast worse here (user guide, "The model
        and loss"; benchmarks/penalties.py).
    validation_fraction : float, default=0.2
        Last part of the training frames held out, in time order, for early stopping (best
        weights kept). 0 trains for ``max_epochs`` without it.
    patience : int, default=5
        Epochs without an improvement of at least ``tol`` of ``monitor`` before training stops.
    monitor : {{"valid_loss", "valid_motion_loss", "valid_mae"}}, default="{monitor}"
        What early stopping watches on the validation part: the total loss (the paper's), the
        motion loss or the motion MAE.
    tol : float, default={tol}
        Smallest improvement of ``monitor`` that counts.
    random_state : int, RandomState instance or None, default=None
        Seeds weight initialization, dropout and batch shuffling; the same seed gives identical
        results. None draws from torch's global generator.
    optimizer : torch optimizer class, default=torch.optim.Adam
        Its arguments go by ``optimizer__<name>``. The learning rate decays by 0.9 every 5 epochs
        (``callbacks__lr_decay__gamma``, ``callbacks__lr_decay__step_size``).
    lr : float, default={lr}
        Initial learning rate.
    max_epochs : int, default=40
        Most epochs to train.
    batch_size : int, default=32
        Windows per mini-batch; mini-batches are shuffled within the training part (a last
        mini-batch of one window takes one from the batch before it: batch normalization
        cannot train on a single window).
    callbacks : list of (name, callback) or None, default=None
        Extra skorch callbacks.
    verbose : int, default=0
        1 prints skorch's table of epochs.
    device : str, default="cpu"
        Torch device.
    **kwargs
        Other skorch parameters, routed by prefix: ``module__``, ``optimizer__``,
        ``iterator_train__``, ``callbacks__<name>__``.
"""

_ATTRIBUTES = """
    classes_ : ndarray of shape (n_classes,)
        Action labels, sorted; the columns of the probabilities.
    n_features_in_ : int
        Channels per frame.
    feature_names_in_ : ndarray of shape (`n_features_in_`,)
        Channel names, when X was a DataFrame with string column names.
    target_indices_ : ndarray of int
        Positions of the forecast channels.
    normalizer_ : BodyWeightNormalizer or None
        The body-weight normalization of the wrenches (``body_mass``), or None.
    target_names_ : ndarray of str
        Names of the forecast channels (``x<i>`` without column names).
    scaler_ : sklearn.preprocessing.StandardScaler
        Standardization of the channels, fitted on the training frames.
    module_ : torch.nn.Module
        The trained network.
    history_ : skorch.History
        Per epoch: ``train_loss`` / ``valid_loss`` (total loss), ``train_action_loss``,
        ``train_motion_loss``, ``train_accuracy``, ``train_mae`` and their ``valid_`` twins,
        ``event_lr`` (learning rate) and ``dur`` (seconds).
    n_parameters_ : int
        Trainable parameters of the network.
    interrupted_ : bool
        Whether the last :meth:`fit` was interrupted (Ctrl-C): it then returns normally, with a
        warning, and the network keeps the best weights so far.
"""


class GMoERegressorClassifier(_ForecastNet):
    __doc__ = f"""Guided Mixture of Experts: forecast actions and motion together.

    From the last ``window`` frames the gate predicts, for every step of the horizon, the
    probabilities of the actions; one expert per action forecasts the target channels; the
    forecast is the mixture ``y = sum_i P(a_i | X) y_i`` (the paper's Eq. 8). The loss is
    ``b1 * L1 + b2 * L2`` (Eq. 9): the gate learns from both terms, each expert only from the
    motion term.

    The defaults keep the paper's structure and change what measurably forecasts better on real
    recordings (``benchmarks/quality.py``): the experts forecast the change from the last frame
    (``residual``) on top of a shared linear path fitted in closed form (``linear_path``), with a
    window of 3 frames, the absolute error as motion loss, a learning rate of 1e-4 for the
    experts (1e-3 for the gate) and early stopping on the validation MAE.
    :data:`PAPER_GMOE` holds the paper's network and training exactly:
    ``GMoERegressorClassifier(**PAPER_GMOE)`` has 2.21 M trainable parameters with the paper's
    144 channels, 4 actions and 78 targets (the default ``targets=None``).

    Parameters
    ----------{_COMMON_PARAMETERS.format(window=3)}    experts_per_action : int, default=1
        Experts per action; the gate splits each action's probability among its experts.
    gate_hidden : tuple of int, default=(1024, 512)
        Units of the gate's dense layers (each ReLU, BatchNorm, Dropout).
    expert_hidden : int, default=78
        LSTM units of each expert (its last state goes through BatchNorm and a dense layer).
    dropout : float, default=0.4
        Dropout rate of the gate.
    residual : bool, default=True
        The experts forecast the change of each target channel from the last frame of the
        window; their output layers start at zero, so that before training the forecast is
        zero velocity (the last frame repeated). False: absolute forecasts, as in the paper.
        Needs the targets among the input channels.
    linear_path : {{"ridge"}} or None, default="ridge"
        A linear map of the window shared by all experts, which add action-specific
        corrections to it. "ridge": fitted in closed form on the training windows before the
        networks train, as a ridge regression of the change over the horizon on the window
        (target channels taken relative to the last frame, plus the last frame), with ``alpha``
        from ``alphas`` chosen by the MAE on the validation part (by generalized
        cross-validation without one); then kept fixed. Needs ``residual``. None: no linear
        path (the paper).
    alphas : tuple of float, default=(1, 10, 100, 1e3, 1e4, 1e5)
        Ridge penalties tried for the linear path.
    linear_gate : {{"logistic"}} or None, default="logistic"
        A linear map of the window inside the gate, to which its dense layers add corrections
        (their last layer starts at zero). "logistic": fitted before the networks train, as a
        multinomial logistic regression of the action at each horizon step on the window, with
        the inverse penalty ``C`` of each step from ``Cs``, chosen by the cross-entropy on the
        validation part (the middle of ``Cs`` without one); then kept fixed. None: the gate's
        dense layers alone (the paper).
    Cs : tuple of float, default=(0.01, 0.1, 1)
        Inverse penalties tried for the gate's linear path, as ``C`` of
        :class:`~sklearn.linear_model.LogisticRegression`.
    mixture : {{"cooperative", "competitive"}}, default="cooperative"
        The motion loss ``L2``: the error of the mixture (the paper's), or each expert's own
        error weighted by its gate probability (see :class:`~sklearn_gmoe.network.GuidedLoss`).
    motion_loss : {{"mse", "l1", "huber"}}, default="l1"
        The error in ``L2``: squared (the paper's), absolute, or Huber (delta 1, standardized
        units). The absolute error forecast best on the real logs; ``evaluate`` reports the
        MSE as ``motion_loss`` whatever the training error.
    gate_lr : float or None, default=1e-3
        Initial learning rate of the gate; the experts learn at ``lr``. The gate classifies
        from scratch and needs the larger steps; the experts only correct the linear path. None:
        ``lr`` for all.
    uncertainty : bool, default=True
        The experts also forecast the spread of their forecast (a Laplace scale with
        ``motion_loss="l1"``, a Gaussian one otherwise: the distributions whose likelihood the
        motion loss maximizes). After training, the spreads are trained on the likelihood of
        the mixture, the forecast and the gate fixed (so that the forecast is that of
        ``uncertainty=False``), with early stopping on the validation likelihood, then
        calibrated on the validation part. ``predict(X, return_std=True)`` and
        :meth:`predict_interval` give them (user guide, "Forecast uncertainty"). False: the
        paper's network.{_TRAINING_PARAMETERS.format(monitor="valid_mae", tol=1e-4, lr=1e-4)}
    Attributes
    ----------{_ATTRIBUTES}    linear_alpha_ : float or None
        Ridge penalty chosen for the linear path (None without one).
    gate_C_ : ndarray of shape (horizon,) or None
        Inverse penalty chosen for the gate's linear path at each horizon step (None without
        one).
    std_scale_ : ndarray of shape (horizon,) or None
        With ``uncertainty``: the factor of the mixture's standard deviation at each horizon
        step that makes it the root mean square of the standardized errors on the validation
        part (1 without one); None without ``uncertainty``.
    spread_history_ : ndarray or None
        With ``uncertainty``: the mean negative log-likelihood of the mixture on the validation
        windows (the training windows without them) after each epoch of the spreads' training.
    interval_quantiles_ : ndarray of shape (101, horizon) or None
        With ``uncertainty``: quantiles (at levels 0, 0.01, ... 1) of the absolute errors on the
        validation part in units of the calibrated standard deviation, from which
        :meth:`predict_interval` takes its half-widths (a normal distribution's without a
        validation part); None without ``uncertainty``.

    See Also
    --------
    LSTMRegressorClassifier : The paper's comparison model.
    PAPER_GMOE : The paper's network and training.
    sklearn_gmoe.online.OnlinePredictor : Frame-by-frame prediction.

    Notes
    -----
    Darvish, Ivaldi and Pucci, "Simultaneous Action Recognition and Human Whole-Body Motion and
    Dynamics Prediction from Wearable Sensors", IEEE-RAS Humanoids 2022.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=60.0, random_state=1)
    >>> est = GMoERegressorClassifier(horizon=10, targets=["l_shoe_fz", "r_shoe_fz"],
    ...                               max_epochs=2, random_state=0).fit(X, y)
    >>> est.predict(X).shape
    (1500, 10, 2)
    >>> est.predict_proba(X).shape
    (1500, 4)
    >>> list(est.classes_)
    ['none', 'rotating', 'standing', 'walking']
    """

    _parameter_constraints = {
        **_ForecastNet._parameter_constraints,
        "experts_per_action": [Interval(numbers.Integral, 1, None, closed="left")],
        "gate_hidden": [tuple, list],
        "expert_hidden": [Interval(numbers.Integral, 1, None, closed="left")],
        "dropout": [Interval(numbers.Real, 0, 1, closed="left")],
        "residual": ["boolean"],
        "linear_path": [StrOptions({"ridge"}), None],
        "alphas": [tuple, list],
        "linear_gate": [StrOptions({"logistic"}), None],
        "Cs": [tuple, list],
        "mixture": [StrOptions({"cooperative", "competitive"})],
        "motion_loss": [StrOptions({"mse", "l1", "huber"})],
        "gate_lr": [Interval(numbers.Real, 0, None, closed="neither"), None],
        "uncertainty": ["boolean"],
    }

    def __init__(
        self,
        window=3,
        horizon=25,
        targets=None,
        classes=None,
        body_mass=None,
        b1=1.0,
        b2=0.2,
        experts_per_action=1,
        gate_hidden=(1024, 512),
        expert_hidden=78,
        dropout=0.4,
        residual=True,
        linear_path="ridge",
        alphas=(1.0, 10.0, 100.0, 1e3, 1e4, 1e5),
        linear_gate="logistic",
        Cs=(0.01, 0.1, 1.0),
        mixture="cooperative",
        motion_loss="l1",
        gate_lr=1e-3,
        uncertainty=True,
        l1=0.0,
        l2=0.0,
        validation_fraction=0.2,
        patience=5,
        monitor="valid_mae",
        tol=1e-4,
        random_state=None,
        *,
        optimizer=torch.optim.Adam,
        lr=1e-4,
        max_epochs=40,
        batch_size=32,
        callbacks=None,
        verbose=0,
        device="cpu",
        **kwargs,
    ):
        kwargs.setdefault("module", GMoENetwork)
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
        self.window = window
        self.horizon = horizon
        self.targets = targets
        self.classes = classes
        self.body_mass = body_mass
        self.b1 = b1
        self.b2 = b2
        self.experts_per_action = experts_per_action
        self.gate_hidden = gate_hidden
        self.expert_hidden = expert_hidden
        self.dropout = dropout
        self.residual = residual
        self.linear_path = linear_path
        self.alphas = alphas
        self.linear_gate = linear_gate
        self.Cs = Cs
        self.mixture = mixture
        self.motion_loss = motion_loss
        self.gate_lr = gate_lr
        self.uncertainty = uncertainty
        self.l1 = l1
        self.l2 = l2
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.monitor = monitor
        self.tol = tol
        self.random_state = random_state

    def _check_params(self):
        super()._check_params()
        if self.linear_path is not None and not self.residual:
            raise ValueError(
                f"linear_path={self.linear_path!r} forecasts the change from the last frame: it "
                f"needs residual=True."
            )

    def _spread(self):
        """The distribution of the experts' forecasts: the one the motion loss fits, or None."""
        if not self.uncertainty:
            return None
        return "laplace" if self.motion_loss == "l1" else "gaussian"

    def _network_params(self):
        return {
            "spread": self._spread(),
            "gate_hidden": tuple(self.gate_hidden),
            "expert_hidden": self.expert_hidden,
            "experts_per_action": self.experts_per_action,
            "dropout": self.dropout,
            "target_indices": tuple(int(i) for i in self.target_indices_),
            "residual": bool(self.residual),
            "linear": self.linear_path is not None,
            "linear_gate": self.linear_gate is not None,
        }

    def _criterion_params(self):
        return {"mixture": self.mixture, "motion_loss": self.motion_loss}

    def _starts_from_forecast(self):
        return bool(self.residual)

    def get_params_for_optimizer(self, prefix, named_parameters):
        """Optimizer arguments, the gate's parameters in a group of their own at ``gate_lr``."""
        named = list(named_parameters)
        args, kwargs = super().get_params_for_optimizer(prefix, named)
        if prefix != "optimizer" or self.gate_lr is None:
            return args, kwargs
        gate = {id(param) for name, param in named if name.startswith("gate.")}
        groups = []
        for group in args[0]:
            rest = [param for param in group["params"] if id(param) not in gate]
            if rest:
                groups.append({**group, "params": rest})
            mine = [param for param in group["params"] if id(param) in gate]
            if mine:
                groups.append({**group, "params": mine, "lr": self.gate_lr})
        return (groups,), kwargs

    def infer(self, x, **fit_params):
        """The network's output; with the competitive loss, the experts' forecasts as well."""
        if self.mixture == "competitive":
            fit_params = {**fit_params, "return_experts": True}
        return super().infer(x, **fit_params)

    def _initialize_from_data(self, train, valid):
        """Fit the linear paths of the experts (a ridge regression of the change, in closed
        form) and of the gate (a logistic regression of the actions), and start the spreads."""
        self.linear_alpha_ = self.gate_C_ = None
        if self.linear_gate is not None:
            coef, intercept, self.gate_C_ = _fit_logistic(
                *(None if d is None else (d.windows.flatten(1), d.actions) for d in (train, valid)),
                len(self.classes_), self.Cs,
            )
            # The experts of an action share its logit: their summed weight is its probability.
            shape = (self.horizon, len(self.classes_), 1, -1)
            self._freeze(self.module_.linear_gate,
                         coef.reshape(shape).expand(-1, -1, self.experts_per_action, -1).flatten(0, 2),
                         intercept.reshape(shape[:-1]).expand(-1, -1, self.experts_per_action).flatten())
        if self.linear_path is not None:
            targets = self.target_indices_

            def samples(dataset):  # the windows and future motion the network trains on
                windows = dataset.windows.numpy().astype(np.float64)
                change = dataset.motion.numpy() - windows[:, -1:, targets]
                return _ridge_features(windows, targets), change.reshape(len(windows), -1)

            coef, intercept, self.linear_alpha_ = _fit_ridge(
                *samples(train), None if valid is None else samples(valid), self.alphas
            )
            weight = _fold_ridge_features(coef, self.window, self.n_features_in_, targets)
            self._freeze(self.module_.linear, torch.as_tensor(weight), torch.as_tensor(intercept))
        self._initialize_spread(train)

    def _initialize_spread(self, train):
        """Start each expert's spread at the maximum-likelihood scale of the errors of the
        network's shared forecast on the training windows, per horizon step and channel (the
        forecast of an untrained residual network)."""
        module = self.module_
        if module.expert_spread is None:
            return
        windows = train.windows.numpy().astype(np.float64)
        shape = (len(windows), self.horizon, len(self.target_indices_))
        forecast = np.zeros(shape)
        if module.residual:
            forecast += windows[:, -1:, self.target_indices_]
        if module.linear is not None:
            weight, bias = (p.detach().cpu().numpy().astype(np.float64) for p in module.linear.parameters())
            forecast += (windows.reshape(len(windows), -1) @ weight.T + bias).reshape(shape)
        error = train.motion.numpy() - forecast
        scale = (np.abs(error).mean(axis=0) if self._spread() == "laplace"
                 else np.sqrt(np.square(error).mean(axis=0)))
        with torch.no_grad():
            module.expert_spread.bias.copy_(torch.as_tensor(np.log(np.maximum(scale, 1e-3))).reshape(1, -1))

    def _after_training(self, train, valid):
        """With ``uncertainty``, train the spreads, then calibrate them on ``valid``."""
        self.std_scale_ = self.interval_quantiles_ = self.spread_history_ = None
        if not self.uncertainty:
            return
        self._fit_spread(train, valid)
        self._calibrate(valid)

    def _spread_inputs(self, dataset):
        """What the spreads read, for every window of ``dataset`` (the network in inference
        mode): the experts' normalized LSTM states ``(experts, n, hidden)`` and the gate's
        log-weights ``(n, horizon, experts)``."""
        module = self.module_.eval()
        states, log_weights = [], []
        with torch.no_grad():
            for start in range(0, len(dataset), _PREDICT_CHUNK):
                x = dataset.windows[start : start + _PREDICT_CHUNK].to(self.device)
                states.append(module.expert_norm(module.expert_lstm(x)[:, :, -1]))
                log_weights.append(module._gate_log_weights(x))
        return torch.cat(states, dim=1), torch.cat(log_weights)

    def _fit_spread(self, train, valid):
        """Train the experts' spread heads on the likelihood of the mixture (the forecast and
        the gate fixed), by Adam at ``gate_lr`` (``lr`` without one) over the training windows,
        keeping the epoch of the best likelihood on the validation windows (patience
        ``patience``, at most ``max_epochs``); ``spread_history_`` holds the likelihoods."""
        module = self.module_
        spread = self._spread()
        shape = (module.n_experts, -1, self.horizon, len(self.target_indices_))

        def nll(dataset, states, log_weights, rows):
            x = dataset.windows[rows].to(self.device)
            with torch.no_grad():  # the experts' forecasts, as the network makes them
                experts = module.expert_head(states[:, rows]).reshape(shape) + module._shared(x)
            log_scales = module.expert_spread(states[:, rows]).reshape(experts.shape)
            return GuidedLoss.spread_nll(log_weights[rows], experts, log_scales,
                                         dataset.motion[rows].to(self.device), spread)

        def mean_nll(dataset, inputs):
            with torch.no_grad():
                chunks = torch.arange(len(dataset)).split(_PREDICT_CHUNK)
                return float(sum(len(rows) * nll(dataset, *inputs, rows) for rows in chunks)) / len(dataset)

        def weights():
            return {k: v.clone() for k, v in module.expert_spread.state_dict().items()}

        monitored = valid if valid is not None and len(valid) else None
        train_inputs = self._spread_inputs(train)
        valid_inputs = None if monitored is None else self._spread_inputs(monitored)
        optimizer = torch.optim.Adam(module.expert_spread.parameters(), lr=self.gate_lr or self.lr)
        best = (np.inf if monitored is None else mean_nll(monitored, valid_inputs), weights())
        history, misses = [], 0
        for _ in range(self.max_epochs):
            for rows in torch.randperm(len(train)).split(self.batch_size * 8):
                optimizer.zero_grad()
                nll(train, *train_inputs, rows).backward()
                optimizer.step()
            if monitored is None:
                history.append(mean_nll(train, train_inputs))
                continue
            history.append(mean_nll(monitored, valid_inputs))
            if history[-1] < best[0] - 1e-4:
                best, misses = (history[-1], weights()), 0
            else:
                misses += 1
                if misses >= self.patience:
                    break
        if monitored is not None:
            module.expert_spread.load_state_dict(best[1])
        self.spread_history_ = np.asarray(history)

    def _calibrate(self, valid):
        """The standard deviation's scale and the intervals' quantiles at each horizon step,
        from the standardized errors of the validation windows (a normal distribution's
        without them)."""
        if valid is None or len(valid) == 0:
            from scipy.stats import norm

            self.std_scale_ = np.ones(self.horizon)
            quantiles = norm.ppf(0.5 + 0.5 * np.minimum(_LEVELS, 1 - 1e-6))
            self.interval_quantiles_ = np.repeat(quantiles[:, None], self.horizon, axis=1)
            return
        windows = valid.windows.numpy()
        rows = np.arange(len(windows))[:, None] * self.window + np.arange(self.window)
        errors = []
        for part, _, motion, variance in self._forward(windows.reshape(-1, windows.shape[-1]), rows):
            errors.append((valid.motion.numpy()[part] - motion) / np.sqrt(variance))
        errors = np.concatenate(errors).astype(np.float64)  # (windows, horizon, targets)
        self.std_scale_ = np.sqrt(np.square(errors).mean(axis=(0, 2)))
        scaled = np.abs(errors) / self.std_scale_[None, :, None]
        self.interval_quantiles_ = np.quantile(
            scaled.transpose(1, 0, 2).reshape(self.horizon, -1), _LEVELS, axis=1)

    @staticmethod
    def _freeze(layer, weight, bias):
        """Set a linear layer to a fitted ``weight (out, in)`` and ``bias``, kept fixed."""
        with torch.no_grad():
            layer.weight.copy_(weight)
            layer.bias.copy_(bias)
        layer.requires_grad_(False)


def _ridge_features(windows, targets):
    """``(n, window, channels)`` -> the window with the target channels relative to the last
    frame, flattened, followed by the last frame: ``(n, (window + 1) * channels)``.

    A linear map of these is a linear map of the window (:func:`_fold_ridge_features`); the
    ridge penalty on them prefers forecasts that depend on how the targets move, not where
    they are, which carries over to postures not seen in training.
    """
    relative = windows.copy()
    relative[:, :, targets] -= windows[:, -1:, targets]
    return np.concatenate([relative.reshape(len(windows), -1), windows[:, -1]], axis=1)


def _fold_ridge_features(coef, window, n_channels, targets):
    """Weights ``(out, window * channels)`` on the window equal to ``coef`` on its features."""
    relative = coef[:, : window * n_channels].reshape(len(coef), window, n_channels)
    weight = relative.copy()
    # sum_s W_s (x_s - x_last) over the target channels: the last frame gets -sum_s W_s
    weight[:, -1, targets] -= relative[:, :, targets].sum(axis=1)
    weight[:, -1] += coef[:, window * n_channels :]
    return weight.reshape(len(coef), -1)


def _fit_ridge(features, change, valid, alphas):
    """Ridge regression for every alpha from one eigendecomposition; the best validation MAE.

    Returns ``(coef (out, in), intercept (out,), alpha)``. Without validation samples, alpha is
    chosen by generalized cross-validation (:class:`~sklearn.linear_model.RidgeCV`).
    """
    alphas = [float(a) for a in alphas]
    if valid is None:
        alphas = [RidgeCV(alphas=alphas).fit(features, change).alpha_]
    feature_mean, change_mean = features.mean(axis=0), change.mean(axis=0)
    centered = features - feature_mean
    # (F'F + alpha I)^-1 F'D for every alpha from F'F = V diag(eigenvalues) V' (an SVD of F
    # costs 50x more here)
    eigenvalues, vectors = np.linalg.eigh(centered.T @ centered)
    projected = vectors.T @ (centered.T @ (change - change_mean))
    best = None
    for alpha in alphas:
        coef = vectors @ (projected / (np.maximum(eigenvalues, 0.0) + alpha)[:, None])  # (in, out)
        intercept = change_mean - feature_mean @ coef
        if valid is None:
            return coef.T, intercept, alpha
        mae = np.abs(valid[0] @ coef + intercept - valid[1]).mean()
        if best is None or mae < best[0]:
            best = (mae, coef.T, intercept, alpha)
    return best[1:]


def _fit_logistic(train, valid, n_classes, Cs, max_iter=40):
    """Multinomial logistic regressions of the action at each horizon step on the flattened
    window, each step with the ``C`` of the best validation cross-entropy (the middle ``C``
    without validation).

    ``train`` and ``valid`` are ``(features (n, in), codes (n, horizon))`` tensors. The
    objective of each step is scikit-learn's, ``sum(W ** 2) / 2 + C * sum(cross-entropy)``; the
    steps are fitted together by L-BFGS, from the strongest penalty to the weakest, each fit
    starting from the last. Returns ``(coef (horizon * classes, in), intercept (horizon *
    classes,), C (horizon,))``, with the classes of each step together.
    """
    Cs = sorted(float(c) for c in Cs)
    if valid is None:
        Cs = [Cs[len(Cs) // 2]]
    features, codes = train[0].float(), train[1]
    horizon = codes.shape[1]
    weight = torch.zeros(features.shape[1], horizon * n_classes, requires_grad=True)
    bias = torch.zeros(weight.shape[1], requires_grad=True)

    def cross_entropy(x, y):  # summed over the samples, per step
        logits = (x @ weight + bias).reshape(len(x), horizon, n_classes)
        return torch.nn.functional.cross_entropy(logits.transpose(1, 2), y, reduction="none").sum(0)

    best = [np.inf] * horizon, torch.zeros_like(weight.T), torch.zeros_like(bias), np.zeros(horizon)
    for C in Cs:
        optimizer = torch.optim.LBFGS([weight, bias], max_iter=max_iter, line_search_fn="strong_wolfe")

        def closure():
            optimizer.zero_grad()
            loss = (weight.square().sum() / 2 + C * cross_entropy(features, codes).sum()) / len(features)
            loss.backward()
            return loss

        optimizer.step(closure)
        with torch.no_grad():
            scores = cross_entropy(valid[0].float(), valid[1]) if valid is not None else [0.0] * horizon
            for step, score in enumerate(scores):
                if score < best[0][step]:
                    columns = slice(step * n_classes, (step + 1) * n_classes)
                    best[0][step] = float(score)
                    best[1][columns] = weight[:, columns].T
                    best[2][columns] = bias[columns]
                    best[3][step] = C
    return best[1:]


#: The paper's GMoE network and training, as keyword arguments of
#: :class:`GMoERegressorClassifier`: ``GMoERegressorClassifier(**PAPER_GMOE)`` (with the default
#: ``targets=None``, the paper's 78) is the network of the paper's Table I (2,212,604 trainable parameters with 144 channels and
#: 4 actions): window 5, absolute forecasts by the experts, no linear path, the cooperative MSE
#: loss, Adam at 1e-3 decayed by 0.9 every 5 epochs, batch 32, early stopping on the validation
#: total loss (patience 5, improvements of 0.01). The paper's l1/l2 penalties of 1e-2 are left
#: at 0 as in the estimators' defaults (they forecast worse; ``l1=1e-2, l2=1e-2`` adds them).
PAPER_GMOE = {
    "window": 5,
    "horizon": 25,
    "b1": 1.0,
    "b2": 0.2,
    "experts_per_action": 1,
    "gate_hidden": (1024, 512),
    "expert_hidden": 78,
    "dropout": 0.4,
    "residual": False,
    "linear_path": None,
    "linear_gate": None,
    "mixture": "cooperative",
    "motion_loss": "mse",
    "gate_lr": None,
    "uncertainty": False,
    "validation_fraction": 0.2,
    "patience": 5,
    "monitor": "valid_loss",
    "tol": 0.01,
    "lr": 1e-3,
    "max_epochs": 40,
    "batch_size": 32,
}


class LSTMRegressorClassifier(_ForecastNet):
    __doc__ = f"""The paper's comparison model: parallel LSTM stacks for actions and for motion.

    Same interface, loss and training as :class:`GMoERegressorClassifier`; the action stack and
    the motion stack share only the input (the paper's Fig. 1, top). The defaults are the paper's
    network: 5.35 M trainable parameters with 144 channels, 4 actions, 78 targets, window 5 and
    horizon 25.

    Parameters
    ----------{_COMMON_PARAMETERS.format(window=5)}    action_hidden : tuple of int, default=(512, 256, 128, 16)
        LSTM units of the action stack, each followed by BatchNorm.
    motion_hidden : tuple of int, default=(512, 256, 128, 64)
        LSTM units of the motion stack, each followed by BatchNorm.{_TRAINING_PARAMETERS.format(
        monitor="valid_loss", tol=0.01, lr=1e-3)}
    Attributes
    ----------{_ATTRIBUTES}
    See Also
    --------
    GMoERegressorClassifier : The Guided Mixture of Experts.

    Examples
    --------
    >>> from sklearn_gmoe import LSTMRegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=60.0, random_state=1)
    >>> est = LSTMRegressorClassifier(horizon=10, targets=["l_shoe_fz"], action_hidden=(32, 16),
    ...                               motion_hidden=(32, 16), max_epochs=2, random_state=0)
    >>> est.fit(X, y).predict_action(X).shape
    (1500, 10)
    """

    _parameter_constraints = {
        **_ForecastNet._parameter_constraints,
        "action_hidden": [tuple, list],
        "motion_hidden": [tuple, list],
    }

    def __init__(
        self,
        window=5,
        horizon=25,
        targets=None,
        classes=None,
        body_mass=None,
        b1=1.0,
        b2=0.2,
        action_hidden=(512, 256, 128, 16),
        motion_hidden=(512, 256, 128, 64),
        l1=0.0,
        l2=0.0,
        validation_fraction=0.2,
        patience=5,
        monitor="valid_loss",
        tol=0.01,
        random_state=None,
        *,
        optimizer=torch.optim.Adam,
        lr=1e-3,
        max_epochs=40,
        batch_size=32,
        callbacks=None,
        verbose=0,
        device="cpu",
        **kwargs,
    ):
        kwargs.setdefault("module", LSTMNetwork)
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
        self.window = window
        self.horizon = horizon
        self.targets = targets
        self.classes = classes
        self.body_mass = body_mass
        self.b1 = b1
        self.b2 = b2
        self.action_hidden = action_hidden
        self.motion_hidden = motion_hidden
        self.l1 = l1
        self.l2 = l2
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.monitor = monitor
        self.tol = tol
        self.random_state = random_state

    def _network_params(self):
        return {"action_hidden": tuple(self.action_hidden), "motion_hidden": tuple(self.motion_hidden)}
