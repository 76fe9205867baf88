"""PyTorch networks of the paper: the Guided Mixture of Experts and the LSTM baseline.

Both networks map a window of standardized frames ``(batch, window, channels)`` to a
:class:`Forecast`: action log-probabilities ``(batch, horizon, n_classes)``, a motion forecast
``(batch, horizon, n_targets)`` in standardized units, and the fields a network computes only
when asked (None otherwise). The GMoE network is made of parts (:class:`Gate`,
:class:`Experts`, :class:`LinearPath`), each with its forward pass and its folded form for
inference.

Both also have ``action_log_proba(x)``, the action output alone (the gate, for the GMoE), which
is all that ``predict_proba`` needs. :mod:`~sklearn_gmoe.steppers` evaluates a fitted network
one new frame at a time, as the online predictor needs. This module depends on ``torch`` and
``numpy`` only; data handling lives in the estimators.
"""

import math
import re
from typing import NamedTuple, Optional

import torch
from torch import nn

__all__ = ["GMoENetwork", "Gate", "Experts", "LinearPath", "Forecast",
           "LSTMNetwork", "GuidedLoss", "input_window", "mixture_moments", "spread_variance"]


def input_window(window, linear_window=None, gate_window=None):
    """Frames a forecast reads: the gate's and the experts' ``window``, or the longer window of
    the linear path (``linear_window``; None without a linear path) or of a classifier gate
    (``gate_window``; None without one).

    Examples
    --------
    >>> from sklearn_gmoe.network import input_window
    >>> input_window(3), input_window(3, linear_window=15), input_window(5, linear_window=3)
    (3, 15, 5)
    >>> input_window(3, linear_window=15, gate_window=25)
    25
    """
    return max(w for w in (window, linear_window, gate_window) if w is not None)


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
        # (steps, experts, batch, 4 * hidden): each step's gates contiguous. The steps are taken
        # by unbind and the gates by split, whose gradients are put together once (slices
        # would each fill a zero tensor of the whole input in the backward pass).
        projected = projected.permute(1, 2, 0, 3) + self.bias[None, :, None, :]
        hidden = self.hidden_size
        states = []
        for step, inputs in enumerate(projected.unbind(0)):
            # zero initial state: no recurrent product, no forget term
            gates = inputs if step == 0 else torch.baddbmm(inputs, h, self.weight_hh)
            i_f, g, o = gates.split([2 * hidden, hidden, hidden], dim=-1)
            i, f = torch.sigmoid(i_f).chunk(2, dim=-1)  # input and forget gates
            g, o = torch.tanh(g), torch.sigmoid(o)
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


class Forecast(NamedTuple):
    """What a network's forward pass returns; the fields not asked for are None.

    Every caller reads the fields by name: a new field (or a network that fills fewer of them)
    changes no caller.

    Attributes
    ----------
    log_proba : Tensor of shape (batch, horizon, n_classes)
        Action log-probabilities.
    motion : Tensor of shape (batch, horizon, n_targets) or None
        The motion forecast, standardized (None where only the actions were computed).
    variance : Tensor of shape (batch, horizon, n_targets) or None
        The mixture's variance (a GMoE with a spread, unless ``return_spread=False``).
    log_weights : Tensor of shape (batch, horizon, n_experts) or None
        The gate's log-weights of the experts (``return_experts``).
    experts : Tensor of shape (n_experts, batch, horizon, n_targets) or None
        Each expert's forecast, shared part included (``return_experts``).
    log_scales : Tensor of shape (n_experts, batch, horizon, n_targets) or None
        Each expert's log-scale (``return_experts`` with a spread).
    """

    log_proba: torch.Tensor
    motion: Optional[torch.Tensor]
    variance: Optional[torch.Tensor] = None
    log_weights: Optional[torch.Tensor] = None
    experts: Optional[torch.Tensor] = None
    log_scales: Optional[torch.Tensor] = None


def _batch_norm_affine(norm):
    """``(scale, shift)`` of a BatchNorm layer at inference: ``norm(x) = x * scale + shift``."""
    with torch.no_grad():
        scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
        return scale.cpu(), (norm.bias - norm.running_mean * scale).cpu()


def _transposed(layer):
    """``(weight (in, out), bias (out,))`` of a linear layer, copies for inference."""
    return layer.weight.detach().cpu().T.contiguous(), layer.bias.detach().cpu().clone()


class Gate(nn.Module):
    """The action model of a :class:`GMoENetwork`: the log-weights of the experts at each
    horizon step, from the last ``window`` frames.

    Dense layers (each ReLU, BatchNorm, Dropout), and with ``linear`` a linear map of the
    flattened window besides them (fitted by the estimator as a logistic regression), to which
    the dense layers, their last layer started at zero, add corrections.

    With ``classifier``, the gate starts from the action log-probabilities of a classifier
    fitted outside the network (the estimator's ``gate``), which come with each window:
    ``horizon * n_classes`` columns of its last frame after its ``n_channels`` channels, step
    by step, each action's probability split evenly among its experts. The dense layers, their
    last layer started at zero, add corrections to those log-weights, as to the linear path's.

    Parameters
    ----------
    n_channels, window, horizon, n_experts : int
        As in :class:`GMoENetwork`.
    hidden : sequence of int
        Units of the dense layers.
    dropout : float
        Dropout rate of the dense layers.
    linear : bool
        Add the linear path, started at zero.
    classifier : int or None, default=None
        The number of actions of the classifier whose log-probabilities come with each window
        (``n_experts`` a multiple of it), or None: no classifier.
    """

    def __init__(self, n_channels, window, horizon, n_experts, hidden, dropout, linear, classifier=None):
        super().__init__()
        self.window, self.horizon, self.n_experts = window, horizon, n_experts
        self.n_channels, self.n_classes = n_channels, classifier
        if classifier is not None and n_experts % classifier:
            raise ValueError(f"n_experts={n_experts} must be a multiple of the classifier's "
                             f"{classifier} actions")
        layers = [nn.Flatten()]
        width = window * n_channels
        for units in hidden:
            layers += [_dense(width, units), nn.ReLU(), nn.BatchNorm1d(units), nn.Dropout(dropout)]
            width = units
        layers.append(_dense(width, horizon * n_experts))
        #: The layers that train by gradient (the estimator's ``gate_lr``).
        self.dense = nn.Sequential(*layers)
        self.linear = None
        if linear:  # the dense layers correct the linear gate, from zero
            self.linear = nn.Linear(window * n_channels, horizon * n_experts)
            for param in self.linear.parameters():
                nn.init.zeros_(param)
        if linear or classifier is not None:  # ... or the classifier's, from zero
            nn.init.zeros_(layers[-1].weight)

    def forward(self, x):
        """Log-weights of the experts ``(batch, horizon, experts)`` from the windows ``x``,
        ``(batch, frames, channels)``, of which the gate reads the last ``window`` frames (and
        the first ``n_channels`` channels; with ``classifier``, the classifier's columns of
        the last frame follow them)."""
        window = x[:, -self.window :, : self.n_channels]
        logits = self.dense(window)  # (batch, horizon * experts)
        if self.linear is not None:
            logits = logits + self.linear(window.flatten(1))
        logits = logits.reshape(x.shape[0], self.horizon, self.n_experts)
        if self.n_classes is not None:
            log_proba = x[:, -1, self.n_channels :].reshape(x.shape[0], self.horizon, self.n_classes)
            logits = logits + self.expert_log_weights(log_proba)
        return torch.log_softmax(logits, dim=-1)

    def expert_log_weights(self, log_proba):
        """The experts' log-weights from the classifier's action log-probabilities ``(batch,
        horizon, n_classes)``: each action's probability split evenly among its experts."""
        log_proba = torch.log_softmax(log_proba, dim=-1)  # sums to 1 whatever the input's floor
        k = self.n_experts // self.n_classes
        return log_proba if k == 1 else log_proba.repeat_interleave(k, dim=-1) - math.log(k)

    def fold(self):
        """The gate at inference, for one window at a time: ``(layers, linear)``, ``layers``
        the dense layers as ``[(weight (in, out), bias (out,), relu)]`` with the batch
        normalizations folded in and dropout left out, ``linear`` the linear path's
        ``(weight (in, out), bias)`` or None; their logits are ``(horizon * experts,)``.

        Returns None for a layer it does not know (the network then runs as it is).
        """
        layers, pending = [], None
        for layer in self.dense:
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
        return [tuple(layer) for layer in layers], None if self.linear is None else _transposed(self.linear)


class Experts(nn.Module):
    """The experts of a :class:`GMoENetwork`: one LSTM each over the last ``window`` frames,
    whose last state (batch normalized) feeds a dense head to the forecast of every horizon
    step, and with ``spread`` a second head to its log-scales.

    The spread head reads the state with its gradient stopped and starts at zero (drawing
    nothing at random, so that training draws what it would without it).

    Parameters
    ----------
    n_channels, window, horizon, n_experts, n_targets : int
        As in :class:`GMoENetwork`.
    hidden : int
        LSTM units of each expert.
    zero : bool
        Start the forecast head's weights at zero (a residual network's experts then forecast
        no change).
    spread : bool
        Add the spread head.
    """

    def __init__(self, n_channels, window, horizon, n_experts, n_targets, hidden, zero, spread):
        super().__init__()
        self.window, self.n_channels = window, n_channels
        self.shape = (n_experts, horizon, n_targets)
        self.lstm = _LSTM(n_channels, hidden, n_experts)
        self.norm = _ExpertBatchNorm(n_experts, hidden)
        self.head = _ExpertLinear(n_experts, hidden, horizon * n_targets)
        if zero:
            nn.init.zeros_(self.head.weight)
        self.spread = _ExpertLinear(n_experts, hidden, horizon * n_targets, zero=True) if spread else None

    def states(self, x):
        """The normalized last LSTM states ``(experts, batch, hidden)`` of the windows ``x``,
        ``(batch, frames, channels)``, of which the experts read the last ``window`` frames (and
        the first ``n_channels`` channels: a classifier gate's inputs follow them)."""
        return self.norm(self.lstm(x[:, -self.window :, : self.n_channels])[:, :, -1])

    def _reshape(self, out):  # (experts, batch, horizon * targets) -> (experts, batch, horizon, targets)
        experts, horizon, targets = self.shape
        return out.reshape(experts, out.shape[1], horizon, targets)

    def forward(self, states):
        """Each expert's forecast ``(experts, batch, horizon, targets)`` from its state."""
        return self._reshape(self.head(states))

    def log_scales(self, states):
        """Each expert's log-scales, shaped as its forecast, from its state (no gradient to
        the state)."""
        return self._reshape(self.spread(states.detach()))

    def scale(self, factors):
        """Multiply the forecasts at each horizon step by its factor, ``(horizon,)``."""
        factors = torch.as_tensor(factors, dtype=self.head.weight.dtype, device=self.head.weight.device)
        columns = factors.repeat_interleave(self.shape[2])  # (horizon * targets,), steps first
        with torch.no_grad():
            self.head.weight.mul_(columns)
            self.head.bias.mul_(columns)

    def fold(self):
        """The experts at inference, for one window at a time, as a dict of tensors:

        - ``w_ih`` ``(channels, experts * 4 * hidden)``, ``bias`` ``(experts * 4 * hidden,)``
          and ``w_hh`` ``(experts, hidden, 4 * hidden)``: the LSTMs with their gates reordered
          to (input, forget, output, cell) and the first three scaled by 1/2 (exact in floating
          point), so that one ``tanh`` gives all the gates, ``sigmoid(x) = (1 + tanh(x / 2)) / 2``;
        - ``head_weight`` ``(experts, hidden, outputs)`` and ``head_bias`` ``(experts, 1,
          outputs)``: the heads on the raw last state, the batch normalization folded in;
          ``outputs`` is ``horizon * targets``, twice that with a spread (the log-scales'
          head beside the forecast's).
        """
        lstm = self.lstm
        experts, hidden = lstm.n_experts, lstm.hidden_size
        with torch.no_grad():
            order = [0, 1, 3, 2]  # i, f, g, o -> i, f, o, g
            halve = torch.tensor([0.5, 0.5, 0.5, 1.0])[:, None]

            def gates_last(weight):  # (..., experts * 4 * hidden) reordered and scaled
                blocks = weight.detach().cpu().reshape(*weight.shape[:-1], 4, hidden)
                return (blocks[..., order, :] * halve).reshape(weight.shape).contiguous()

            folded = {
                "w_ih": gates_last(lstm.weight_ih.reshape(-1, experts, 4 * hidden)).reshape(
                    -1, experts * 4 * hidden),
                "bias": gates_last(lstm.bias).reshape(-1),
                "w_hh": gates_last(lstm.weight_hh),
            }
            scale, shift = _batch_norm_affine(self.norm.norm)
            weights, biases = [], []
            for head in (self.head, self.spread):
                if head is None:
                    continue
                weight = head.weight.detach().cpu()
                bias = torch.bmm(shift.reshape(experts, 1, hidden), weight)
                bias += head.bias.detach().cpu()[:, None]
                weights.append(scale.reshape(experts, hidden, 1) * weight)
                biases.append(bias)
            folded["head_weight"] = torch.cat(weights, dim=-1).contiguous()
            folded["head_bias"] = torch.cat(biases, dim=-1)
        return folded


class LinearPath(nn.Linear):
    """The linear path shared by the experts of a :class:`GMoENetwork`: a linear map of the
    last ``window`` frames, flattened, to the change of the targets at every horizon step
    (the estimator fits it in closed form, as a ridge regression, and keeps it fixed).

    It starts at zero. As an :class:`~torch.nn.Linear`, it maps flattened windows
    ``(batch, window * channels)`` to ``(batch, horizon * targets)``; :meth:`forecast` takes
    the windows as they are.
    """

    def __init__(self, n_channels, window, horizon, n_targets):
        super().__init__(window * n_channels, horizon * n_targets)
        self.window, self.horizon, self.n_targets = window, horizon, n_targets
        self.n_channels = n_channels
        nn.init.zeros_(self.weight)
        nn.init.zeros_(self.bias)

    def forecast(self, x):
        """The path's change ``(batch, horizon, targets)`` from the windows ``x``, ``(batch,
        frames, channels)``, of which it reads the last ``window`` frames (and the first
        ``n_channels`` channels), in the dtype of ``x`` (float64 where the estimator computes in
        it)."""
        flat = x[:, -self.window :, : self.n_channels].flatten(1)
        if x.dtype == self.weight.dtype:
            out = self(flat)
        else:
            out = flat @ self.weight.to(x.dtype).T + self.bias.to(x.dtype)
        return out.reshape(x.shape[0], self.horizon, self.n_targets)

    def fold(self):
        """The path at inference: ``(weight (in, out), bias (out,))``, rows of ``weight`` frame
        by frame, oldest first."""
        return _transposed(self)


#: How the parameters of a GMoENetwork were named before the parts (model files saved then).
_LEGACY_NAMES = ((re.compile(r"^gate\.(\d+\.)"), r"gate.dense.\1"),
                 (re.compile(r"^linear_gate\."), "gate.linear."),
                 (re.compile(r"^expert_(lstm|norm|head|spread)\."), r"experts.\1."))


class GMoENetwork(nn.Module):
    """Guided Mixture of Experts (the paper's Fig. 2).

    The gate classifies the future actions; each expert forecasts the motion of one action;
    the forecast is the gate-weighted sum of the experts, ``y = sum_i P(a_i | X) y_i``
    (the paper's Eq. 8). The network is three parts, each with its forward pass and its form
    for one window at a time (``fold``, which :mod:`~sklearn_gmoe.steppers` runs frame by
    frame): :attr:`gate` (:class:`Gate`), :attr:`experts` (:class:`Experts`) and, with
    ``linear``, :attr:`linear` (:class:`LinearPath`).

    Two options, off in the paper's network, start the forecast from the present instead of
    from scratch:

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
    classifier_gate : bool, default=False
        The gate starts from the action log-probabilities of a classifier fitted outside the
        network, which come with each window as ``horizon * n_classes`` columns of its last
        frame after the ``n_channels`` channels; its dense layers correct them, from zero
        (:class:`Gate` with ``classifier``), and ``linear_gate`` plays no part.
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
        classifier_gate=False,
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
        self.input_window = input_window(window, self.linear_window if linear else None)
        self.experts_per_action = experts_per_action
        n_experts = n_classes * experts_per_action
        self.n_experts = n_experts
        self.residual = residual
        if residual:
            if target_indices is None or len(target_indices) != n_targets:
                raise ValueError("a residual GMoENetwork needs the n_targets target_indices")
            self.register_buffer("target_indices", torch.as_tensor(target_indices, dtype=torch.int64))
        # Built in this order, the parts draw their initial weights as the network always has.
        self.gate = Gate(n_channels, window, horizon, n_experts, gate_hidden, dropout,
                         linear_gate and not classifier_gate, n_classes if classifier_gate else None)
        # An untrained residual network forecasts zero velocity.
        self.experts = Experts(n_channels, window, horizon, n_experts, n_targets, expert_hidden,
                               zero=residual, spread=spread is not None)
        self.linear = LinearPath(n_channels, self.linear_window, horizon, n_targets) if linear else None
        self.spread = spread

    @staticmethod
    def parameter_name(name):
        """The name of a parameter or buffer of this network from its name in a network saved
        before the parts (``gate.1.weight``: ``gate.dense.1.weight``, ``linear_gate.``:
        ``gate.linear.``, ``expert_lstm.``: ``experts.lstm.``, ...); other names unchanged."""
        for pattern, replacement in _LEGACY_NAMES:
            name = pattern.sub(replacement, name)
        return name

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # The weights of a network saved before the parts load under their names of now.
        for key in [key for key in state_dict if key.startswith(prefix)]:
            name = prefix + self.parameter_name(key[len(prefix) :])
            if name != key:
                state_dict[name] = state_dict.pop(key)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def scale_experts(self, factors):
        """Multiply the experts' outputs at each horizon step by its factor, ``(horizon,)``: a
        residual network then forecasts its shared part (the last frame, plus the linear path)
        plus that share of the experts' corrections; at 0 the shared part alone, whatever the
        gate says."""
        self.experts.scale(factors)

    def _action_log_proba(self, log_weights):
        # log P(action) = log of the summed weights of its experts
        shape = (*log_weights.shape[:2], self.n_classes, self.experts_per_action)
        return torch.logsumexp(log_weights.reshape(shape), dim=-1)

    def action_log_proba(self, x):
        """The gate alone: action log-probabilities ``(batch, horizon, n_classes)``."""
        return self._action_log_proba(self.gate(x))

    def shared_forecast(self, x):
        """What every expert's forecast starts from, ``(batch, horizon, targets)``, or 0, in the
        dtype of ``x``."""
        shared = 0.0
        if self.residual:
            shared = x[:, -1, self.target_indices][:, None, :]
        if self.linear is not None:
            shared = shared + self.linear.forecast(x)
        return shared

    def forward(self, x, return_experts=False, return_spread=True):
        """The :class:`Forecast` of the windows ``x``, ``(batch, input_window, channels)``:
        action log-probabilities and motion; with ``return_experts`` the experts' log-weights
        and forecasts; with ``spread`` (and ``return_spread``, which training steps turn off:
        their loss has no use for it) the mixture's variance, and with ``return_experts`` the
        experts' log-scales."""
        log_weights = self.gate(x)  # (batch, horizon, experts)
        states = self.experts.states(x)  # (experts, batch, hidden)
        experts = self.experts(states)  # (experts, batch, horizon, targets)
        shared = self.shared_forecast(x)
        weights = log_weights.exp().permute(2, 0, 1).unsqueeze(-1)  # (experts, batch, horizon, 1)
        change = (weights * experts).sum(dim=0)
        motion = change + shared  # the weights sum to 1
        out = Forecast(self._action_log_proba(log_weights), motion)
        if return_experts:
            out = out._replace(log_weights=log_weights, experts=experts + shared)
        if self.spread is not None and return_spread:
            log_scales = self.experts.log_scales(states)
            variance = mixture_moments(weights, experts, spread_variance(log_scales, self.spread),
                                       mean=change)[1]
            out = out._replace(variance=variance, log_scales=log_scales if return_experts else None)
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
        """The :class:`Forecast` of the windows ``x``: action log-probabilities and motion."""
        motion = self._run(self.motion_stack, x).flatten(1)
        motion = self.motion_head(motion).reshape(x.shape[0], self.horizon, self.n_targets)
        return Forecast(self.action_log_proba(x), motion)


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
        network's output (``GMoENetwork(x, return_experts=True)``).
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

        ``y_pred`` is the network's :class:`Forecast`, for the competitive loss with the experts'
        log-weights and forecasts (``return_experts``); ``y_true`` is ``(actions, motion)`` with
        actions as class indices ``(batch, horizon)``.
        """
        actions, motion_true = y_true
        action_loss = nn.functional.nll_loss(y_pred.log_proba.flatten(0, 1), actions.flatten())
        if self.mixture == "cooperative":
            motion_loss = self._error(y_pred.motion - motion_true).mean()
        elif self.mixture == "competitive":
            if y_pred.experts is None:
                raise ValueError("the competitive loss needs the experts' forecasts")
            # (experts, batch, horizon): each expert's own error, weighted by its probability
            errors = self._error(y_pred.experts - motion_true).mean(dim=-1)
            motion_loss = (y_pred.log_weights.exp().permute(2, 0, 1) * errors).sum(dim=0).mean()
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
