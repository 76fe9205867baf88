"""The training callbacks: early stopping that notes its stop, early stopping that switches
the experts off where they do not help, and the per-epoch scores of ``history_``."""

import numpy as np
import torch
from skorch.callbacks import EarlyStopping as _SkorchEarlyStopping
from skorch.callbacks import PassthroughScoring

__all__ = ["EarlyStopping", "ExpertsOffEarlyStopping", "epoch_scores", "validation_scores"]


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
    (``valid_motion_mae`` for ``motion_loss="l1"``, :meth:`~sklearn_gmoe.base.ForecastNet.motion_metric`),
    ``valid_mae`` and ``mae_per_step`` (horizon,)."""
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
