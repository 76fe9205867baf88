"""The training callbacks: early stopping that notes its stop, early stopping that keeps the
gate of the best actions and shrinks the experts' corrections where they helped little or not
at all, the moving average of the weights, and the per-epoch scores of ``history_``."""

import numpy as np
import torch
from skorch.callbacks import Callback, PassthroughScoring
from skorch.callbacks import EarlyStopping as _SkorchEarlyStopping
from torch.optim.swa_utils import get_ema_multi_avg_fn

__all__ = ["EarlyStopping", "ExpertShrinkageEarlyStopping", "EXPERT_SCALES", "best_expert_scales",
           "WeightAveraging", "epoch_scores"]


class WeightAveraging(Callback):
    """An exponential moving average of the network's trained weights over the training steps,
    which is the network that is validated, kept by early stopping and returned; training goes
    on from the raw weights.

    After every training batch, ``average = decay * average + (1 - decay) * weights``
    (:func:`torch.optim.swa_utils.get_ema_multi_avg_fn`), for the parameters that train (those
    with a gradient after the first batch) outside the parts of the network named in
    ``exclude``. Before each epoch's validation the averaged weights are put in the network
    (the raw ones set aside), so that the validation scores, the checkpoints of early stopping
    and the weights it restores are the average's; the next epoch trains on from the raw
    weights. Without validation, the
    average is put in at the end of training. Averaging the weights of the last steps is a
    one-network stand-in for an ensemble of networks: it smooths the seed-to-seed and
    step-to-step noise of the experts' corrections.

    Parameters
    ----------
    decay : float
        Weight of the average at each step, in [0, 1): 0.98 averages over about 50 steps,
        0.995 over about 200.
    exclude : tuple of str, default=()
        The parts of the network (its attributes) whose parameters are left raw (``("gate",)``:
        the gate's).

    Attributes
    ----------
    average_ : list of torch.Tensor
        The averaged parameters, during training (None after it: the network holds them then).

    Examples
    --------
    The estimators add it by their ``ema_decay`` (0.98 for the default GMoE, whose gate keeps
    its raw weights; None for the paper's networks):

    >>> from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier
    >>> averaging = dict(GMoERegressorClassifier().get_default_callbacks())["weight_averaging"]
    >>> averaging.decay, averaging.exclude
    (0.98, ('gate',))
    >>> "weight_averaging" in dict(GMoERegressorClassifier(**PAPER_GMOE).get_default_callbacks())
    False
    """

    def __init__(self, decay, exclude=()):
        self.decay = decay
        self.exclude = exclude

    def on_train_begin(self, net, **kwargs):
        self._params = None  # those the first training batch gives a gradient
        self._update = get_ema_multi_avg_fn(self.decay)
        self.average_ = None  # a copy of the first step's weights
        self._raw = None  # the raw weights while the average is in the network

    def _put(self, weights):
        """Copy ``weights`` into the averaged parameters, in place (the optimizer keeps its
        references)."""
        with torch.no_grad():
            for param, weight in zip(self._params, weights):
                param.copy_(weight)

    def on_epoch_begin(self, net, **kwargs):
        if self._raw is not None:  # train on from the raw weights
            self._put(self._raw)
            self._raw = None

    def on_batch_end(self, net, training=False, **kwargs):
        if not training:
            return
        with torch.no_grad():
            if self.average_ is None:
                raw = {id(param) for part in self.exclude
                       for param in getattr(net.module_, part).parameters()}
                self._params = [param for param in net.module_.parameters()
                                if param.grad is not None and id(param) not in raw]
                self.average_ = [param.detach().clone() for param in self._params]
            else:
                self._update(self.average_, [param.detach() for param in self._params], None)

    def on_batch_begin(self, net, training=False, **kwargs):
        if not training and self._raw is None and self.average_ is not None:
            # the epoch's validation, and the checkpoint early stopping may take, see the average
            self._raw = [param.detach().clone() for param in self._params]
            self._put(self.average_)

    def on_train_end(self, net, **kwargs):
        if self._raw is None and self.average_ is not None:  # not validated: the average is kept
            self._put(self.average_)
        # no copy of the network kept, and nothing that does not pickle
        self._raw = self.average_ = self._params = self._update = None


class EarlyStopping(_SkorchEarlyStopping):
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


#: The factors :class:`ExpertShrinkageEarlyStopping` tries for the experts' corrections at each
#: horizon step: from 0 (the shared part alone) to 1 (as trained), by tenths.
EXPERT_SCALES = tuple(k / 10 for k in range(11))


class ExpertShrinkageEarlyStopping(EarlyStopping):
    """Early stopping on a motion score, the gate of the best actions, then the experts'
    corrections shrunk at each step.

    A residual network forecasts its shared part (zero velocity, plus the linear path) plus the
    experts' gate-weighted corrections. After training, the network has the weights of the best
    epoch on the monitored motion score, except the gate, whose weights are those of the epoch
    of the best validation action loss (``gate_epoch_``): the gate classifies the actions, and
    its best epoch on a held-out recording is often not the experts'. Then the corrections at
    every horizon step are multiplied by the factor of :data:`EXPERT_SCALES` of the best
    validation MAE at that step (``expert_scale_``; of equal ones, the smallest): they are used
    in the measure that they helped on validation, and not at all (0) where they did not.
    Corrections fitted on one recording are partly its noise; on the next session that noise
    made the forecast worse than zero velocity.
    """

    def on_train_begin(self, net, X=None, y=None, **kwargs):
        super().on_train_begin(net, X=X, y=y, **kwargs)
        self._valid = X[1] if isinstance(X, tuple) else None
        self.expert_scale_ = np.ones(net.horizon)
        self.gate_epoch_, self._gate, self._gate_loss = None, None, np.inf

    def on_epoch_end(self, net, **kwargs):
        loss = net.history_[-1].get("valid_action_loss")
        if loss is not None and loss < self._gate_loss:  # the gate of the best actions so far
            self._gate_loss, self.gate_epoch_ = loss, net.history_[-1]["epoch"]
            self._gate = {k: v.detach().clone() for k, v in net.module_.gate.state_dict().items()}
        super().on_epoch_end(net, **kwargs)

    def on_train_end(self, net, **kwargs):
        super().on_train_end(net, **kwargs)
        valid, self._valid = self._valid, None  # no copy of the data in the fitted estimator
        gate, self._gate = self._gate, None
        if valid is None:
            return
        if gate is not None:
            net.module_.gate.load_state_dict(gate)
        self.expert_scale_ = best_expert_scales(net, valid)
        net.module_.scale_experts(self.expert_scale_)
        off, kept = int((self.expert_scale_ == 0).sum()), int((self.expert_scale_ == 1).sum())
        self._sink(f"Experts' corrections: off at {off}, whole at {kept}, shrunk at "
                   f"{net.horizon - off - kept} of {net.horizon} horizon steps (by their validation MAE).",
                   verbose=net.verbose)


def best_expert_scales(net, dataset):
    """The factor of :data:`EXPERT_SCALES` of the best MAE at each horizon step of
    ``shared + factor * (forecast - shared)`` on ``dataset``, with ``net``'s network as it is:
    ``(horizon,)``."""
    scales = torch.tensor(EXPERT_SCALES, dtype=torch.float64)[:, None, None, None]
    errors = 0.0
    for batch in net.get_iterator(dataset, training=False):
        x, (_, motion) = batch
        forecast = net.evaluation_step(batch, training=False).motion
        with torch.no_grad():
            shared = net.module_.shared_forecast(x.to(forecast.device))
            shared, forecast, motion = (t.double().cpu() for t in (shared, forecast, motion))
            # (scales, batch, horizon, targets)
            error = (shared + scales * (forecast - shared) - motion).abs()
            errors = errors + error.sum(dim=(1, 3)).numpy()
    return np.asarray(EXPERT_SCALES)[np.argmin(errors, axis=0)]


def epoch_scores(metrics):
    """skorch callbacks that record, per epoch, the mean over the batches of each metric
    ``{name: lower_is_better}`` that ``get_loss`` records per batch, as ``train_<name>`` and
    ``valid_<name>``."""
    return [
        (f"{prefix}_{name}",
         PassthroughScoring(f"{prefix}_{name}", lower_is_better=lower_is_better,
                            on_train=prefix == "train"))
        for name, lower_is_better in metrics.items()
        for prefix in ("train", "valid")
    ]
