"""PyTorch networks of the paper: the Guided Mixture of Experts and the LSTM baseline.

Both networks map a window of standardized frames ``(batch, window, channels)`` to

- action log-probabilities ``(batch, horizon, n_classes)``, and
- a motion forecast ``(batch, horizon, n_targets)`` in standardized units.

Both also have ``action_log_proba(x)``, the action output alone (the gate, for the GMoE), which
is all that ``predict_proba`` needs. :mod:`~sklearn_gmoe.steppers` evaluates a fitted network
one new frame at a time, as the online predictor needs. This module depends on ``torch`` and
``numpy`` only; data handling lives in the estimators.
"""

import math

import torch
from torch import nn

__all__ = ["GMoENetwork", "LSTMNetwork", "GuidedLoss", "mixture_moments", "spread_variance"]


class _LSTM(nn.Module):
    """A Keras-style LSTM layer (one bias vector, forget bias 1) run for several experts at once.

    The paper's networks were written in Keras, whose LSTM has a single bias per gate; keeping
    that makes the parameter counts the paper reports (2.21 M and 5.35 M) come out exactly.
    ``n_experts`` independent LSTMs share the input and run as one batched computation, so the
    mixture costs no Python loop over experts.
    """

    def __init__(self, input_size, hidden_size, n_experts=1):
        super().__init__()
        self.hidden_size = hidden_size
        self.n_experts = n_experts
        # The input kernels of all experts side by side: one matrix product projects the window.
        self.weight_ih = nn.Parameter(torch.empty(input_size, n_experts * 4 * hidden_size))
        self.weight_hh = nn.Parameter(torch.empty(n_experts, hidden_size, 4 * hidden_size))
        self.bias = nn.Parameter(torch.empty(n_experts, 4 * hidden_size))
        self.reset_parameters()

    def reset_parameters(self):
        # Keras defaults: Glorot-uniform input kernel, orthogonal recurrent kernel, forget bias 1.
        hidden = self.hidden_size
        limit = math.sqrt(6.0 / (self.weight_ih.shape[0] + 4 * hidden))
        with torch.no_grad():
            self.weight_ih.uniform_(-limit, limit)
            for expert in self.weight_hh:
                nn.init.orthogonal_(expert)
            self.bias.zero_()
            self.bias[:, hidden : 2 * hidden] = 1.0

    def forward(self, x):
        """Run the LSTMs over ``x``, ``(batch, steps, input)``, shared by all experts.

        Returns the hidden states of every step, ``(experts, batch, steps, hidden)``.
        """
        batch, steps, _ = x.shape
        projected = (x @ self.weight_ih).reshape(batch, steps, self.n_experts, -1)
        projected = projected.permute(2, 0, 1, 3) + self.bias[:, None, None, :]
        hidden = self.hidden_size
        states = []
        for step in range(steps):
            if step == 0:  # zero initial state: no recurrent product, no forget term
                gates = projected[:, :, 0]
            else:
                gates = torch.baddbmm(projected[:, :, step], h, self.weight_hh)
            i_f = torch.sigmoid(gates[..., : 2 * hidden])  # input and forget gates
            g = torch.tanh(gates[..., 2 * hidden : 3 * hidden])
            o = torch.sigmoid(gates[..., 3 * hidden :])
            i, f = i_f[..., :hidden], i_f[..., hidden:]
            c = i * g if step == 0 else f * c + i * g
            h = o * torch.tanh(c)
            states.append(h)
        return torch.stack(states, dim=2)


class _ExpertBatchNorm(nn.Module):
    """Batch normalization of ``(experts, batch, features)``, with statistics per expert."""

    def __init__(self, n_experts, n_features):
        super().__init__()
        self.norm = nn.BatchNorm1d(n_experts * n_features)

    def forward(self, x):
        n_experts, batch, n_features = x.shape
        flat = x.permute(1, 0, 2).reshape(batch, n_experts * n_features)
        return self.norm(flat).reshape(batch, n_experts, n_features).permute(1, 0, 2)


class _ExpertLinear(nn.Module):
    """``n_experts`` dense layers applied to ``(experts, batch, in)`` in one batched product."""

    def __init__(self, n_experts, in_features, out_features, zero=False):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(n_experts, in_features, out_features))
        self.bias = nn.Parameter(torch.zeros(n_experts, out_features))
        if not zero:  # Glorot-uniform (zero: no draw from the random generator)
            limit = math.sqrt(6.0 / (in_features + out_features))
            nn.init.uniform_(self.weight, -limit, limit)

    def forward(self, x):
        return torch.baddbmm(self.bias[:, None, :], x, self.weight)


def _dense(in_features, out_features):
    """A Glorot-initialized dense layer, as Keras builds them."""
    layer = nn.Linear(in_features, out_features)
    nn.init.xavier_uniform_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


class GMoENetwork(nn.Module):
    """Guided Mixture of Experts (the paper's Fig. 2).

    The gate classifies the future actions; each expert forecasts the motion of one action;
    the forecast is the gate-weighted sum of the experts, ``y = sum_i P(a_i | X) y_i``
    (the paper's Eq. 8). Two options, off in the paper's network, start the forecast from the
    present instead of from scratch:

    - ``residual``: each expert forecasts the *change* of the target channels from the last
      frame of the window, ``y_i = x_last + d_i``; the experts' output layers start at zero, so
      that an untrained network forecasts zero velocity (the last frame repeated);
    - ``linear``: a linear map of the flattened window shared by all experts (the estimator fits
      it in closed form, as a ridge regression, before training), the experts adding
      action-specific corrections: ``y_i = x_last + linear(X) + d_i``. It may read a longer
      window than the gate and the experts (``linear_window``): the network's input is then the
      last ``linear_window`` frames, of which the gate and the experts read the last ``window``.

    A third option does the same for the gate: with ``linear_gate``, the gate's logits are a
    linear map of the flattened window (the estimator fits it as a multinomial logistic
    regression before training) plus the dense layers' output, whose last layer starts at zero,
    so that an untrained gate is that logistic regression.

    With ``spread``, each expert also forecasts the spread of its forecast, a log-scale per
    horizon step and channel (``"laplace"``: ``b_i``, variance ``2 b_i^2``; ``"gaussian"``:
    ``sigma_i``), from its LSTM state with the gradient stopped: the spread learns from the
    forecast's errors (:meth:`GuidedLoss.spread_nll`) and never changes the forecast. The
    network then also returns the variance of the mixture (:func:`mixture_moments`).

    Parameters
    ----------
    n_channels : int
        Channels per frame.
    n_classes : int
        Number of actions.
    n_targets : int
        Number of forecast channels.
    window : int, default=5
        Frames the gate and the experts read.
    horizon : int, default=25
        Future steps to forecast.
    gate_hidden : sequence of int, default=(1024, 512)
        Units of the gate's dense layers (each ReLU, BatchNorm, Dropout).
    expert_hidden : int, default=78
        LSTM units of each expert.
    experts_per_action : int, default=1
        Experts per action; the gate splits the action's probability among them.
    dropout : float, default=0.4
        Dropout rate of the gate.
    target_indices : sequence of int or None, default=None
        Positions of the forecast channels among the input channels; required by ``residual``.
    residual : bool, default=False
        Forecast the change from the last frame (see above).
    linear : bool, default=False
        Add the shared linear path (see above), initialized at zero.
    linear_window : int or None, default=None
        Frames the linear path reads; None: ``window``. The network's input window is the longer
        of the two (:attr:`input_window`).
    linear_gate : bool, default=False
        Add the gate's linear path (see above), initialized at zero.
    spread : {"laplace", "gaussian"} or None, default=None
        The distribution of each expert's forecast (see above); None: no spread (the paper).
    """

    def __init__(
        self,
        n_channels,
        n_classes,
        n_targets,
        window=5,
        horizon=25,
        gate_hidden=(1024, 512),
        expert_hidden=78,
        experts_per_action=1,
        dropout=0.4,
        target_indices=None,
        residual=False,
        linear=False,
        linear_gate=False,
        spread=None,
        linear_window=None,
    ):
        super().__init__()
        if spread not in (None, "laplace", "gaussian"):
            raise ValueError(f"spread must be 'laplace', 'gaussian' or None, got {spread!r}")
        self.n_classes = n_classes
        self.n_targets = n_targets
        self.horizon = horizon
        self.window = window
        self.linear_window = window if linear_window is None else linear_window
        #: Frames of the network's input: the gate and the experts read the last ``window``.
        self.input_window = max(window, self.linear_window) if linear else window
        self.experts_per_action = experts_per_action
        n_experts = n_classes * experts_per_action
        self.n_experts = n_experts
        self.residual = residual
        if residual:
            if target_indices is None or len(target_indices) != n_targets:
                raise ValueError("a residual GMoENetwork needs the n_targets target_indices")
            self.register_buffer("target_indices", torch.as_tensor(target_indices, dtype=torch.int64))

        layers = [nn.Flatten()]
        width = window * n_channels
        for units in gate_hidden:
            layers += [_dense(width, units), nn.ReLU(), nn.BatchNorm1d(units), nn.Dropout(dropout)]
            width = units
        layers.append(_dense(width, horizon * n_experts))
        self.gate = nn.Sequential(*layers)
        self.linear_gate = None
        if linear_gate:  # the dense layers correct the linear gate, from zero
            self.linear_gate = nn.Linear(window * n_channels, horizon * n_experts)
            for param in (*self.linear_gate.parameters(), layers[-1].weight):
                nn.init.zeros_(param)

        self.expert_lstm = _LSTM(n_channels, expert_hidden, n_experts)
        self.expert_norm = _ExpertBatchNorm(n_experts, expert_hidden)
        self.expert_head = _ExpertLinear(n_experts, expert_hidden, horizon * n_targets)
        if residual:  # an untrained residual network forecasts zero velocity
            nn.init.zeros_(self.expert_head.weight)
        self.linear = None
        if linear:
            self.linear = nn.Linear(self.linear_window * n_channels, horizon * n_targets)
            nn.init.zeros_(self.linear.weight)
            nn.init.zeros_(self.linear.bias)
        # Drawing nothing at random, so that training draws what it would without it.
        self.spread = spread
        self.expert_spread = None
        if spread is not None:  # log-scales; the estimator sets the bias from the data
            self.expert_spread = _ExpertLinear(n_experts, expert_hidden, horizon * n_targets, zero=True)

    def scale_experts(self, factors):
        """Multiply the experts' outputs at each horizon step by its factor, ``(horizon,)``: a
        residual network then forecasts its shared part (the last frame, plus the linear path)
        plus that share of the experts' corrections; at 0 the shared part alone, whatever the
        gate says."""
        factors = torch.as_tensor(factors, dtype=self.expert_head.weight.dtype)
        columns = factors.repeat_interleave(self.n_targets)  # (horizon * targets,), steps first
        with torch.no_grad():
            self.expert_head.weight.mul_(columns)
            self.expert_head.bias.mul_(columns)

    def gate_log_weights(self, x):
        """Log of the gate's weights of the experts, ``(batch, horizon, experts)``."""
        x = x[:, -self.window :]
        logits = self.gate(x)
        if self.linear_gate is not None:
            logits = logits + self.linear_gate(x.flatten(1))
        logits = logits.reshape(x.shape[0], self.horizon, self.n_experts)
        return torch.log_softmax(logits, dim=-1)

    def _action_log_proba(self, log_weights):
        # log P(action) = log of the summed weights of its experts
        shape = (*log_weights.shape[:2], self.n_classes, self.experts_per_action)
        return torch.logsumexp(log_weights.reshape(shape), dim=-1)

    def action_log_proba(self, x):
        """The gate alone: action log-probabilities ``(batch, horizon, n_classes)``."""
        return self._action_log_proba(self.gate_log_weights(x))

    def shared_forecast(self, x):
        """What every expert's forecast starts from, ``(batch, horizon, targets)``, or 0."""
        shared = 0.0
        if self.residual:
            shared = x[:, -1, self.target_indices][:, None, :]
        if self.linear is not None:
            linear = self.linear(x[:, -self.linear_window :].flatten(1))
            linear = linear.reshape(x.shape[0], self.horizon, self.n_targets)
            shared = shared + linear
        return shared

    def forward(self, x, return_experts=False, return_spread=True):
        """``(action log-probabilities, forecast)``, then with ``return_experts`` the experts'
        log-weights ``(batch, horizon, experts)`` and forecasts ``(experts, batch, horizon,
        targets)``, then with ``spread`` (and ``return_spread``, which training steps turn off:
        their loss has no use for it) the mixture's variance ``(batch, horizon, targets)`` (and
        with ``return_experts`` the experts' log-scales, shaped as their forecasts)."""
        log_weights = self.gate_log_weights(x)
        states = self.expert_lstm(x[:, -self.window :])
        last_state = self.expert_norm(states[:, :, -1])  # (experts, batch, hidden)
        shape = (self.n_experts, x.shape[0], self.horizon, self.n_targets)
        experts = self.expert_head(last_state).reshape(shape)
        shared = self.shared_forecast(x)
        weights = log_weights.exp().permute(2, 0, 1).unsqueeze(-1)  # (experts, batch, horizon, 1)
        change = (weights * experts).sum(dim=0)
        motion = change + shared  # the weights sum to 1
        log_proba = self._action_log_proba(log_weights)
        out = (log_proba, motion)
        if return_experts:
            out = (*out, log_weights, experts + shared)
        if self.spread is not None and return_spread:
            log_scales = self.expert_spread(last_state.detach()).reshape(shape)
            variance = mixture_moments(weights, experts, spread_variance(log_scales, self.spread),
                                       mean=change)[1]
            out = (*out, variance, log_scales) if return_experts else (*out, variance)
        return out


def spread_variance(log_scales, spread):
    """The variance of a forecast of log-scale ``s``: ``2 exp(2 s)`` (Laplace, scale ``b =
    exp(s)``) or ``exp(2 s)`` (Gaussian, ``sigma = exp(s)``)."""
    variance = torch.exp(2.0 * log_scales)
    return 2.0 * variance if spread == "laplace" else variance


def mixture_moments(weights, means, variances, mean=None):
    """Mean and variance of a mixture, per horizon step and channel.

    ``mean = sum_i p_i mu_i`` and ``variance = sum_i p_i (sigma_i^2 + mu_i^2) - mean^2``,
    computed as ``sum_i p_i (sigma_i^2 + (mu_i - mean)^2)`` (the same, never negative).

    Parameters
    ----------
    weights : Tensor of shape (experts, batch, horizon, 1)
        The mixture weights ``p_i`` (summing to 1 over the experts).
    means, variances : Tensor of shape (experts, batch, horizon, targets)
        Each expert's ``mu_i`` and ``sigma_i^2``.
    mean : Tensor of shape (batch, horizon, targets), default=None
        ``sum_i p_i mu_i`` when the caller has it.

    Returns
    -------
    mean, variance : Tensor of shape (batch, horizon, targets)
    """
    if mean is None:
        mean = (weights * means).sum(dim=0)
    variance = (weights * (variances + (means - mean).square())).sum(dim=0)
    return mean, variance


class LSTMNetwork(nn.Module):
    """The paper's comparison model: separate LSTM stacks for actions and for motion.

    This is the "parallel" architecture of the paper's Fig. 1 (top): the action stack and the
    motion stack share only the input.

    Parameters
    ----------
    n_channels, n_classes, n_targets, window, horizon
        As in :class:`GMoENetwork`.
    action_hidden : sequence of int, default=(512, 256, 128, 16)
        LSTM units of the action stack, each followed by BatchNorm; its last state feeds a dense
        layer and a per-step softmax.
    motion_hidden : sequence of int, default=(512, 256, 128, 64)
        LSTM units of the motion stack, each followed by BatchNorm; the states of all window
        steps are flattened into a dense layer to ``horizon x n_targets``.
    """

    def __init__(
        self,
        n_channels,
        n_classes,
        n_targets,
        window=5,
        horizon=25,
        action_hidden=(512, 256, 128, 16),
        motion_hidden=(512, 256, 128, 64),
    ):
        super().__init__()
        self.n_classes = n_classes
        self.n_targets = n_targets
        self.horizon = horizon
        self.action_stack = self._stack(n_channels, action_hidden)
        self.action_head = _dense(action_hidden[-1], horizon * n_classes)
        self.motion_stack = self._stack(n_channels, motion_hidden)
        self.motion_head = _dense(window * motion_hidden[-1], horizon * n_targets)

    @staticmethod
    def _stack(n_channels, hidden):
        layers = nn.ModuleList()
        width = n_channels
        for units in hidden:
            layers.append(nn.ModuleList([_LSTM(width, units), _SequenceBatchNorm(units)]))
            width = units
        return layers

    @staticmethod
    def _run(stack, x):
        for lstm, norm in stack:
            x = norm(lstm(x)[0])  # (batch, steps, units)
        return x

    def action_log_proba(self, x):
        """The action stack alone: log-probabilities ``(batch, horizon, n_classes)``."""
        actions = self._run(self.action_stack, x)[:, -1]
        logits = self.action_head(actions).reshape(x.shape[0], self.horizon, self.n_classes)
        return torch.log_softmax(logits, dim=-1)

    def forward(self, x):
        motion = self._run(self.motion_stack, x).flatten(1)
        motion = self.motion_head(motion).reshape(x.shape[0], self.horizon, self.n_targets)
        return self.action_log_proba(x), motion


class _SequenceBatchNorm(nn.Module):
    """Batch normalization of ``(batch, steps, features)`` over batch and steps, as Keras does."""

    def __init__(self, n_features):
        super().__init__()
        self.norm = nn.BatchNorm1d(n_features)

    def forward(self, x):
        return self.norm(x.transpose(1, 2)).transpose(1, 2)


class GuidedLoss(nn.Module):
    """The paper's loss (Eq. 9): ``L = b1 * L1 + b2 * L2``.

    ``L1`` is the categorical cross-entropy of the actions, ``L2`` the error of the motion, both
    averaged over samples and horizon steps (and targets for ``L2``).

    The paper's ``L2`` is *cooperative*: the error of the mixture, so experts share the blame for
    it and the gate of a :class:`GMoENetwork` receives gradients from both terms, its experts
    only from ``L2``. The *competitive* ``L2`` (Jacobs et al., 1991; the paper's discussion) is
    each expert's own error weighted by the gate's probability of that expert,
    ``sum_i P(i | X) err(y_i - y)``: an expert's gradient comes only from its own error, and the
    gate learns to weigh the experts that forecast best.

    Parameters
    ----------
    b1 : float, default=1.0
        Gain of the action loss.
    b2 : float, default=0.2
        Gain of the motion loss.
    mixture : {"cooperative", "competitive"}, default="cooperative"
        Which motion error (see above); "competitive" needs the experts' forecasts in the
        network output (``GMoENetwork(x, return_experts=True)``).
    motion_loss : {"mse", "l1", "huber"}, default="mse"
        Squared error (the paper's), absolute error, or Huber loss with delta 1 (standardized
        units).
    """

    def __init__(self, b1=1.0, b2=0.2, mixture="cooperative", motion_loss="mse"):
        super().__init__()
        self.b1 = b1
        self.b2 = b2
        self.mixture = mixture
        self.motion_loss = motion_loss

    def _error(self, error):
        if self.motion_loss == "mse":
            return error.square()
        if self.motion_loss == "l1":
            return error.abs()
        if self.motion_loss == "huber":
            return nn.functional.huber_loss(error, torch.zeros_like(error), reduction="none")
        raise ValueError(f"motion_loss must be 'mse', 'l1' or 'huber', got {self.motion_loss!r}")

    def forward(self, y_pred, y_true):
        """Return ``(total, action_loss, motion_loss)``.

        ``y_pred`` is the network output ``(action_log_proba, motion)``, followed for the
        competitive loss by ``(expert_log_weights, expert_motion)``; ``y_true`` is
        ``(actions, motion)`` with actions as class indices ``(batch, horizon)``.
        """
        action_log_proba, motion = y_pred[:2]
        actions, motion_true = y_true
        action_loss = nn.functional.nll_loss(action_log_proba.flatten(0, 1), actions.flatten())
        if self.mixture == "cooperative":
            motion_loss = self._error(motion - motion_true).mean()
        elif self.mixture == "competitive":
            if len(y_pred) < 4:
                raise ValueError("the competitive loss needs the experts' forecasts")
            log_weights, experts = y_pred[2:4]
            # (experts, batch, horizon): each expert's own error, weighted by its probability
            errors = self._error(experts - motion_true).mean(dim=-1)
            motion_loss = (log_weights.exp().permute(2, 0, 1) * errors).sum(dim=0).mean()
        else:
            raise ValueError(f"mixture must be 'cooperative' or 'competitive', got {self.mixture!r}")
        return self.b1 * action_loss + self.b2 * motion_loss, action_loss, motion_loss

    @staticmethod
    def spread_nll(log_weights, experts, log_scales, motion_true, spread):
        """Negative log-likelihood of the true motion under the mixture of the experts'
        distributions, ``-log sum_i p_i f_i(y)`` per horizon step and channel, averaged.

        ``f_i`` is the Laplace (``spread="laplace"``, the likelihood whose maximum is the least
        absolute error) or Gaussian (least squares) density of mean ``experts[i]`` and log-scale
        ``log_scales[i]``. The weights and the means enter with their gradients stopped: this
        loss trains the spreads only, and leaves the forecast as the motion loss makes it.
        """
        log_weights = log_weights.detach().permute(2, 0, 1).unsqueeze(-1)  # (experts, b, h, 1)
        error = (motion_true - experts.detach()) * torch.exp(-log_scales)
        if spread == "laplace":  # f = exp(-|y - mu| / b) / (2 b)
            log_density = -error.abs() - log_scales - math.log(2.0)
        else:  # f = exp(-(y - mu)^2 / (2 s^2)) / (s sqrt(2 pi))
            log_density = -0.5 * error.square() - log_scales - 0.5 * math.log(2.0 * math.pi)
        return -torch.logsumexp(log_weights + log_density, dim=0).mean()
