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

import numpy as np
import torch

from .network import GuidedLoss
from .windows import PREDICT_CHUNK, forward_chunks

__all__ = ["LEVELS", "SPREAD_LR", "has_spread", "initialize_spread", "fit_spread", "calibrate", "half_width"]

#: Levels of the quantiles kept for prediction intervals (``interval_quantiles_``).
LEVELS = np.linspace(0.0, 1.0, 101)

#: Initial learning rate of the spreads' training (:func:`fit_spread`).
SPREAD_LR = 1e-3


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
    with torch.no_grad():  # in float64, the shared forecast as the network makes it (or 0)
        forecast = module.shared_forecast(train.windows.double().to(next(module.parameters()).device))
    forecast = forecast.cpu().numpy() if torch.is_tensor(forecast) else forecast
    error = train.motion.numpy().astype(np.float64) - forecast
    scale = (np.abs(error).mean(axis=0) if spread == "laplace"
             else np.sqrt(np.square(error).mean(axis=0)))
    with torch.no_grad():
        module.experts.spread.bias.copy_(torch.as_tensor(np.log(np.maximum(scale, 1e-3))).reshape(1, -1))


def _spread_inputs(module, dataset, device):
    """What the spreads read, for every window of ``dataset`` (the network in inference
    mode): the experts' normalized LSTM states ``(experts, n, hidden)`` and the gate's
    log-weights ``(n, horizon, experts)``."""
    module.eval()
    states, log_weights = [], []
    with torch.no_grad():
        for start in range(0, len(dataset), PREDICT_CHUNK):
            x = dataset.windows[start : start + PREDICT_CHUNK].to(device)
            # TEMPORARY (the old behaviour, to check the refactor bit for bit): the LSTMs over
            # the whole input window, not the experts' window the network reads.
            states.append(module.experts.norm(module.experts.lstm(x)[:, :, -1]))
            log_weights.append(module.gate(x))
    return torch.cat(states, dim=1), torch.cat(log_weights)


def fit_spread(module, train, valid, *, spread, lr, batch_size, max_epochs, patience, device="cpu"):
    """Train the experts' spread heads on the likelihood of the mixture (the forecast and the
    gate fixed), by Adam at ``lr`` over the training windows in mini-batches of ``batch_size``,
    keeping the epoch of the best likelihood on the validation windows (``valid``, may be None;
    ``patience`` epochs without an improvement of 1e-4 stop, at most ``max_epochs``).

    Returns the mean negative log-likelihood after each epoch, on the validation windows (the
    training windows without them).
    """
    experts, heads = module.experts, module.experts.spread

    def nll(dataset, states, log_weights, rows):
        x = dataset.windows[rows].to(device)
        with torch.no_grad():  # the experts' forecasts, as the network makes them
            forecasts = experts(states[:, rows]) + module.shared_forecast(x)
        log_scales = experts.log_scales(states[:, rows])
        return GuidedLoss.spread_nll(log_weights[rows], forecasts, log_scales,
                                     dataset.motion[rows].to(device), spread)

    def mean_nll(dataset, inputs):
        with torch.no_grad():
            chunks = torch.arange(len(dataset)).split(PREDICT_CHUNK)
            return float(sum(len(rows) * nll(dataset, *inputs, rows) for rows in chunks)) / len(dataset)

    def weights():
        return {k: v.clone() for k, v in heads.state_dict().items()}

    monitored = valid if valid is not None and len(valid) else None
    train_inputs = _spread_inputs(module, train, device)
    valid_inputs = None if monitored is None else _spread_inputs(module, monitored, device)
    optimizer = torch.optim.Adam(heads.parameters(), lr=lr)
    best = (np.inf if monitored is None else mean_nll(monitored, valid_inputs), weights())
    history, misses = [], 0
    for _ in range(max_epochs):
        for rows in torch.randperm(len(train)).split(batch_size * 8):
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
            if misses >= patience:
                break
    if monitored is not None:
        heads.load_state_dict(best[1])
    return np.asarray(history)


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
    windows = valid.windows.numpy()
    window = windows.shape[1]
    rows = np.arange(len(windows))[:, None] * window + np.arange(window)
    errors = []
    for part, out in forward_chunks(module, windows.reshape(-1, windows.shape[-1]), rows, device=device):
        errors.append((valid.motion.numpy()[part] - out.motion) / np.sqrt(out.variance))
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
