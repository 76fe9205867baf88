"""The training callbacks: early stopping that notes its stop, early stopping that switches
the experts off where they do not help, the moving average of the weights, and the per-epoch
scores of ``history_``."""

import numpy as np
import torch
from skorch.callbacks import Callback, PassthroughScoring
from skorch.callbacks import EarlyStopping as _SkorchEarlyStopping
from torch.optim.swa_utils import get_ema_multi_avg_fn

__all__ = ["EarlyStopping", "ExpertsOffEarlyStopping", "WeightAveraging", "epoch_scores",
           "validation_scores"]


class WeightAveraging(Callback):
    """An exponential moving average of the network's trained weights over the training steps,
    which is the network that is validated, kept by early stopping and returned; training goes
    on from the raw weights.

    After every training batch, ``average = decay * average + (1 - decay) * weights``
    (:func:`torch.optim.swa_utils.get_ema_multi_avg_fn`), for the parameters that train (those
    with a gradient after the first batch) and whose names do not start with one of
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
        Weight of the average at each step, in [0, 1): 0.995 averages over about 200 steps.
    exclude : tuple of str, default=()
        Prefixes of the names of parameters left raw (``("gate.",)``: the gate's).

    Attributes
    ----------
    average_ : list of torch.Tensor
        The averaged parameters, during training (None after it: the network holds them then).

    Examples
    --------
    The estimators add it by their ``ema_decay`` (0.995 for the default GMoE, whose gate keeps
    its raw weights; None for the paper's networks):

    >>> from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier
    >>> averaging = dict(GMoERegressorClassifier().get_default_callbacks())["weight_averaging"]
    >>> averaging.decay, averaging.exclude
    (0.995, ('gate.',))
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
                self._params = [param for name, param in net.module_.named_parameters()
                                if param.grad is not None and not name.startswith(tuple(self.exclude))]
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


class ExpertsOffEarlyStopping(EarlyStopping):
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
            scores = validation_scores(net, self._valid)
            self.start_score_, self._start_steps = scores[self.monitor], scores["mae_per_step"]

    def on_train_end(self, net, **kwargs):
        super().on_train_end(net, **kwargs)
        valid, self._valid = self._valid, None  # no copy of the data in the fitted estimator
        if valid is None:
            return
        self.experts_off_ = validation_scores(net, valid)["mae_per_step"] >= self._start_steps
        if self.experts_off_.any():
            net.module_.switch_off_experts(np.flatnonzero(self.experts_off_))
            self._sink(f"Experts switched off at {int(self.experts_off_.sum())} of {net.horizon} "
                       f"horizon steps (no better than their shared part on validation).",
                       verbose=net.verbose)


def validation_scores(net, dataset):
    """The motion scores of ``net``'s network as it is on ``dataset``: its motion loss
    (``valid_motion_mae`` for ``motion_loss="l1"``;
    :meth:`~sklearn_gmoe.base.ForecastNet.motion_metric`), ``valid_mae`` and ``mae_per_step``
    (horizon,)."""
    motion_loss, steps, count = 0.0, 0.0, 0
    for batch in net.get_iterator(dataset, training=False):
        _, (actions, motion) = batch
        y_pred = net.evaluation_step(batch, training=False)
        with torch.no_grad():
            motion_loss += len(motion) * float(net.criterion_(y_pred, (actions, motion))[2])
            error = (y_pred[1] - motion).abs().mean(dim=2)  # (batch, horizon)
        steps = steps + error.sum(dim=0).cpu().numpy().astype(np.float64)
        count += len(motion)
    steps = steps / count
    return {f"valid_{net.motion_metric()}": motion_loss / count, "valid_mae": float(steps.mean()),
            "mae_per_step": steps}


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
