"""Forecast uncertainty: the experts' spreads, trained on the mixture's likelihood after the
forecast, calibrated on the validation part, and the prediction intervals they give.

A network built with ``spread`` forecasts, besides each expert's mean, a log-scale per horizon
step and target (:class:`~sklearn_gmoe.network.GMoENetwork`); the mixture's variance follows
(:func:`~sklearn_gmoe.network.mixture_moments`). The functions here start those heads
(:func:`initialize_spread`), train them with the forecast and the gate fixed
(:func:`fit_spread`), calibrate the resulting standard deviation (:func:`calibrate`) and turn it
into intervals (:func:`half_width`).
"""

import numbers
from copy import deepcopy

import numpy as np
import torch
from torch import nn

from .callbacks import EarlyStopping
from .network import GuidedLoss
from .windows import PREDICT_CHUNK

__all__ = ["LEVELS", "SPREAD_LR", "SPREAD_BATCH", "has_spread", "initialize_spread", "fit_spread", "calibrate", "half_width"]

#: Levels of the quantiles kept for prediction intervals (``interval_quantiles_``).
LEVELS = np.linspace(0.0, 1.0, 101)

#: Initial learning rate of the spreads' training (:func:`fit_spread`).
SPREAD_LR = 1e-3

#: Windows per mini-batch of the spreads' training (:func:`fit_spread`), whatever the network's.
SPREAD_BATCH = 256


def has_spread(estimator):
    """Whether a fitted estimator forecasts a calibrated spread (``uncertainty=True``)."""
    return getattr(estimator, "std_scale_", None) is not None


def initialize_spread(module, train, spread, target_indices):
    """Start each expert's spread at the maximum-likelihood scale of the errors of the
    network's shared forecast on the training windows, per horizon step and channel (the
    forecast of an untrained residual network).

    ``train`` is a :class:`~sklearn_gmoe.windows.WindowDataset`, ``spread`` ``"laplace"`` or
    ``"gaussian"``; a network without a spread is left as it is.
    """
    if module.experts.spread is None:
        return
    device = next(module.parameters()).device
    total = 0.0  # of the absolute or squared errors, in float64, chunk by chunk
    with torch.no_grad():  # the shared forecast as the network makes it (or 0)
        for start in range(0, len(train), PREDICT_CHUNK):
            part = slice(start, start + PREDICT_CHUNK)
            forecast = module.shared_forecast(train.windows[part].double().to(device))
            error = train.motion[part].double() - (forecast.cpu() if torch.is_tensor(forecast) else 0.0)
            total = total + (error.abs() if spread == "laplace" else error.square()).sum(0).numpy()
    scale = total / len(train) if spread == "laplace" else np.sqrt(total / len(train))
    with torch.no_grad():
        module.experts.spread.bias.copy_(torch.as_tensor(np.log(np.maximum(scale, 1e-3))).reshape(1, -1))


def _spread_inputs(module, dataset, device):
    """What the spreads read, for every window of ``dataset`` (the network in inference
    mode): the experts' normalized LSTM states ``(experts, n, hidden)``, over the experts'
    window as the forward pass reads them, and the gate's log-weights ``(n, horizon,
    experts)``."""
    module.eval()
    states, log_weights = [], []
    with torch.no_grad():
        for start in range(0, len(dataset), PREDICT_CHUNK):
            x = dataset.inputs(slice(start, start + PREDICT_CHUNK)).to(device)
            states.append(module.experts.states(x))
            log_weights.append(module.gate(x))
    return torch.cat(states, dim=1), torch.cat(log_weights)


class _SpreadWindows(torch.utils.data.Dataset):
    """The windows of a :class:`~sklearn_gmoe.windows.WindowDataset` as the spreads' training
    reads them, a batch of rows at a time (``dataset[rows]``): the experts' states, windows
    first ``(batch, experts, hidden)`` (skorch counts a batch by its first dimension), and for
    the loss the gate's log-weights, the experts' forecasts (the network's, per batch) and the
    true motion. The states and log-weights are computed once, the network in inference mode."""

    def __init__(self, module, dataset, device):
        self.module, self.dataset, self.device = module, dataset, device
        self.states, self.log_weights = _spread_inputs(module, dataset, device)

    def __len__(self):
        return len(self.dataset)

    def __getitem__(self, rows):
        states = self.states[:, rows]  # (experts, batch, hidden)
        with torch.no_grad():  # the experts' forecasts, as the network makes them
            x = self.dataset.windows[rows].to(self.device)
            forecasts = self.module.experts(states) + self.module.shared_forecast(x)
        motion = self.dataset.motion[rows].to(self.device)
        return states.transpose(0, 1), (self.log_weights[rows], forecasts, motion)


class _Batches:
    """The mini-batches of a :class:`_SpreadWindows`, skorch's iterator of the spreads: at
    each pass (epoch), rows in a new ``torch.randperm`` order or in order."""

    def __init__(self, dataset, batch_size, shuffle=False):
        self.dataset, self.batch_size, self.shuffle = dataset, batch_size, shuffle

    def __iter__(self):
        n = len(self.dataset)
        order = torch.randperm(n) if self.shuffle else torch.arange(n)
        return (self.dataset[rows] for rows in order.split(self.batch_size))


class _LogScales(nn.Module):
    """The experts' spread heads on states windows first: ``(batch, experts, hidden)`` ->
    ``(experts, batch, horizon * targets)``."""

    def __init__(self, heads):
        super().__init__()
        self.heads = heads

    def forward(self, states):
        return self.heads(states.transpose(0, 1))  # the states as the experts hold them


class _SpreadLoss(nn.Module):
    """The mixture's negative log-likelihood (:meth:`~sklearn_gmoe.network.GuidedLoss.spread_nll`)
    of the log-scales, the weights and the forecasts fixed."""

    def __init__(self, spread):
        super().__init__()
        self.spread = spread

    def forward(self, log_scales, y_true):
        log_weights, forecasts, motion = y_true
        return GuidedLoss.spread_nll(log_weights, forecasts, log_scales.reshape(forecasts.shape),
                                     motion, self.spread)


class _BeatTheStart(EarlyStopping):
    """Early stopping (best weights kept) whose first score to beat is the loss of the
    starting weights on ``dataset``, the validation windows: kept where no epoch does better."""

    def __init__(self, dataset, **kwargs):
        super().__init__(**kwargs)
        self.dataset = dataset

    def on_train_begin(self, net, **kwargs):
        super().on_train_begin(net, **kwargs)
        # skorch's validation of an epoch, before the first: the mean of the batches' losses
        losses, sizes = zip(*((net.validation_step(batch)["loss"].item(), len(batch[0]))
                              for batch in net.get_iterator(self.dataset, training=False)))
        self.dynamic_threshold_ = self._calc_new_threshold(np.average(losses, weights=sizes))
        self.best_model_weights_ = deepcopy(net.module_.state_dict())


def fit_spread(module, train, valid, *, spread, lr, batch_size, max_epochs, patience, device="cpu",
               max_windows=None):
    """Train the experts' spread heads on the likelihood of the mixture (the forecast and the
    gate fixed), by Adam at ``lr`` over the training windows in mini-batches of ``batch_size``,
    keeping the epoch of the best likelihood on the validation windows (``valid``, may
    be None; ``patience`` epochs without an improvement of 1e-4 on the starting weights or the
    best epoch stop, at most ``max_epochs``). With ``max_windows``, the training windows and
    the validation windows are each at most that many, drawn once at random (torch's
    generator) where there are more.

    The loop is skorch's: a :class:`skorch.NeuralNet` whose module is the spread heads, its
    optimizer, history and early stopping (best weights restored). The heads read the experts'
    states and the loss the gate's weights and the experts' forecasts, computed by the network
    in inference mode (:class:`_SpreadWindows`).

    Returns the mean negative log-likelihood after each complete epoch, on the validation
    windows (the training windows without them). An interruption (Ctrl-C) ends the training
    with the best weights so far.
    """
    from skorch import NeuralNet
    from skorch.helper import predefined_split

    train = _at_most(train, max_windows)
    monitored = _at_most(valid, max_windows) if valid is not None and len(valid) else None
    train_windows = _SpreadWindows(module, train, device)
    scored = train_windows if monitored is None else _SpreadWindows(module, monitored, device)
    stopping = [] if monitored is None else [("early_stopping", _BeatTheStart(
        scored, monitor="valid_loss", patience=patience, threshold=1e-4, threshold_mode="abs",
        load_best=True))]
    net = NeuralNet(
        _LogScales(module.experts.spread), criterion=_SpreadLoss, criterion__spread=spread,
        optimizer=torch.optim.Adam, lr=lr, max_epochs=max_epochs, batch_size=batch_size,
        iterator_train=_Batches, iterator_train__shuffle=True, iterator_valid=_Batches,
        iterator_valid__batch_size=PREDICT_CHUNK, train_split=predefined_split(scored),
        callbacks=stopping, device=device, verbose=0,
    )
    net.fit(train_windows)  # a Ctrl-C ends it with the best weights so far (skorch's)
    # the epochs that were validated: an interrupted one has no score
    return np.asarray([row["valid_loss"] for row in net.history if "valid_loss" in row])


def _at_most(dataset, n):
    """``dataset``, or ``n`` of its windows drawn at random where it has more."""
    if n is None or len(dataset) <= n:
        return dataset
    return dataset.subset(torch.randperm(len(dataset))[:n].sort().values)


def calibrate(module, valid, device="cpu"):
    """The standard deviation's scale and the intervals' quantiles at each horizon step, from
    the standardized errors of the network on the validation windows (a normal
    distribution's without them).

    Returns ``(std_scale (horizon,), quantiles (len(LEVELS), horizon))``: the root mean square
    of the standardized errors per step, and the quantiles at :data:`LEVELS` of the absolute
    errors in units of the calibrated standard deviation.
    """
    horizon = module.horizon
    if valid is None or len(valid) == 0:
        from scipy.stats import norm

        quantiles = norm.ppf(0.5 + 0.5 * np.minimum(LEVELS, 1 - 1e-6))
        return np.ones(horizon), np.repeat(quantiles[:, None], horizon, axis=1)
    errors = []
    module.eval()
    for start in range(0, len(valid), PREDICT_CHUNK):
        part = slice(start, start + PREDICT_CHUNK)
        with torch.inference_mode():
            out = module(valid.inputs(part).to(device))
        errors.append((valid.motion[part].numpy() - out.motion.cpu().numpy())
                      / np.sqrt(out.variance.cpu().numpy()))
    errors = np.concatenate(errors).astype(np.float64)  # (windows, horizon, targets)
    std_scale = np.sqrt(np.square(errors).mean(axis=(0, 2)))
    scaled = np.abs(errors) / std_scale[None, :, None]
    quantiles = np.quantile(scaled.transpose(1, 0, 2).reshape(horizon, -1), LEVELS, axis=1)
    return std_scale, quantiles


def half_width(std, coverage, quantiles, steps):
    """Half-widths of the ``coverage`` intervals of forecasts of standard deviation ``std``
    ``(n, steps, targets)`` at the 0-based horizon ``steps``, from the calibration
    ``quantiles`` (``interval_quantiles_``).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.uncertainty import LEVELS, half_width
    >>> quantiles = np.repeat(2.0 * LEVELS[:, None], 3, axis=1)  # |error| / std uniform on [0, 2]
    >>> half_width(np.ones((1, 1, 1)), 0.9, quantiles, steps=[2])
    array([[[1.8]]])
    """
    if not (isinstance(coverage, numbers.Real) and 0 < coverage < 1):
        raise ValueError(f"coverage must be a probability in (0, 1), got {coverage!r}.")
    levels = [np.interp(coverage, LEVELS, quantiles[:, k]) for k in steps]
    return np.asarray(levels)[None, :, None] * std
