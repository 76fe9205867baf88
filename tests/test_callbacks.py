"""The training callbacks: early stopping keeps the best weights and is no interruption; the
gate is that of the best validation actions; the experts' corrections are shrunk at each step
by the factor that forecast best on validation, and switched off where they do not help; the
per-epoch scores."""

import warnings

import numpy as np
import pytest
import torch
from torch import nn
from skorch.callbacks import Callback


def test_early_stopping_keeps_the_best_validation_weights(recording, small):
    X, y = recording
    # the paper's training (one rate, MSE, total loss watched): evaluate's total loss is its loss
    est = small("gmoe", max_epochs=8, patience=2, lr=0.05, gate_lr=None, monitor="valid_loss",
                tol=0.01, motion_loss="mse", refit=False).fit(X, y)  # the network's weights alone
    cut = round(len(X) * 0.8)
    # "best" as Keras and skorch mean it: the last epoch that improved by at least 0.01
    best = dict(est.callbacks_)["early_stopping"].best_epoch_
    # this rate overshoots: training stops two epochs (the patience) after the best one
    assert best < 6 and len(est.history_) == best + 2
    # the kept weights score on the validation part what that epoch scored, in training units
    Xv, yv = X.iloc[cut:], y.iloc[cut:]
    metrics = est.evaluate(Xv, yv)
    assert metrics["action_loss"] == pytest.approx(est.history_[best - 1, "valid_action_loss"], rel=1e-4)
    targets = Xv[est.target_names_].to_numpy()
    frames = np.arange(est.window - 1, len(Xv) - est.horizon)
    error = (est.predict(Xv)[frames] - targets[frames[:, None] + np.arange(1, est.horizon + 1)])
    mse = np.square(error / est.scaler_.scale_[est.target_indices_]).mean()
    assert metrics["action_loss"] + 0.2 * mse == pytest.approx(est.history_[best - 1, "valid_loss"], rel=1e-4)
    assert {"valid_action_loss", "valid_accuracy", "valid_mae"} <= set(est.history_[-1])


def test_experts_that_never_help_are_switched_off(recording, small):
    X, y = recording
    # Steps far too large: every epoch's experts forecast worse than the linear path alone.
    est = small("gmoe", window=3, max_epochs=3, lr=10.0).fit(X, y)
    stopping = dict(est.callbacks_)["early_stopping"]
    assert len(stopping.expert_scale_) == est.horizon and np.all(stopping.expert_scale_ == 0)
    head = est.module_.experts.head
    assert torch.all(head.weight == 0) and torch.all(head.bias == 0)
    # The forecast is then the last frame plus the linear path, whatever the gate says.
    Z = torch.as_tensor(est.units_.to_inputs(X.to_numpy())[0])
    window = Z[100:103][None]
    with torch.no_grad():
        expected = est.module_.shared_forecast(window)[0].numpy()
    np.testing.assert_allclose(est.units_.to_units(expected), est.predict(X)[102], rtol=1e-5, atol=1e-5)


def test_the_experts_keep_at_each_step_the_share_of_their_correction_that_forecast_best(recording, small):
    """At every horizon step, shared + s * correction with the kept factor s beats every other
    factor of EXPERT_SCALES on the validation windows (the correction measured before shrinking,
    (forecast - shared) / s, where s > 0)."""
    from sklearn_gmoe.callbacks import EXPERT_SCALES

    X, y = recording
    # Steps large enough that the experts' corrections, which do help, are partly noise.
    # (refit=False: the linear path as the choice saw it, not refitted on every frame after)
    est = small("gmoe", window=3, max_epochs=6, lr=0.1, uncertainty=False, refit=False).fit(X, y)
    scale = dict(est.callbacks_)["early_stopping"].expert_scale_
    assert set(scale) <= set(EXPERT_SCALES) and np.any(scale > 0) and np.any((scale > 0) & (scale < 1))
    Z = est.units_.to_inputs(X.to_numpy())[0]
    cut, targets = round(len(X) * 0.8), est.target_indices_
    t = np.arange(cut + 2, len(X) - 5)  # the validation windows, inside the validation part
    x = torch.as_tensor(Z[t[:, None] + np.arange(-2, 1)])
    truth = Z[t[:, None] + np.arange(1, 6)][:, :, targets]
    with torch.no_grad():
        module = est.module_.eval()
        forecast, shared = module(x).motion.double().numpy(), module.shared_forecast(x).double().numpy()
    for step in np.flatnonzero(scale > 0):
        correction = (forecast[:, step] - shared[:, step]) / scale[step]
        errors = [np.abs(shared[:, step] + s * correction - truth[:, step]).mean() for s in EXPERT_SCALES]
        assert EXPERT_SCALES[int(np.argmin(errors))] == scale[step]
    # where the factor is 0 the forecast is the shared part
    off = scale == 0
    np.testing.assert_allclose(forecast[:, off], np.broadcast_to(shared, forecast.shape)[:, off],
                               rtol=1e-6, atol=1e-6)


class _GateAtEachEpoch(Callback):
    """Keeps the gate's weights and statistics at the end of every epoch."""

    def on_train_begin(self, net, **kwargs):
        self.gates = []

    def on_epoch_end(self, net, **kwargs):
        self.gates.append({k: v.clone() for k, v in net.module_.gate.dense.state_dict().items()})


def test_the_gate_is_that_of_the_epoch_of_the_best_validation_actions(recording, small):
    """Early stopping keeps the experts of the best motion epoch and the gate of the best
    validation action loss, here another epoch."""
    X, y = recording
    gates = _GateAtEachEpoch()
    est = small("gmoe", window=3, max_epochs=5, uncertainty=False, gate_lr=1e-3, batch_size=32,
                lr=1e-4, ema_decay=0.995, callbacks=[("gates", gates)]).fit(X, y)  # the epochs differ
    stopping = dict(est.callbacks_)["early_stopping"]
    action_loss = est.history_[:, "valid_action_loss"]
    assert stopping.gate_epoch_ == 1 + int(np.argmin(action_loss)) != est.best_epoch()
    kept = est.module_.gate.dense.state_dict()  # (the linear path refitted after training)
    for key, value in gates.gates[stopping.gate_epoch_ - 1].items():
        torch.testing.assert_close(kept[key], value, rtol=0, atol=0)
    assert any(not torch.equal(kept[key], value) for key, value in gates.gates[est.best_epoch() - 1].items())


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_early_stopping_is_no_interruption(recording, kind, small):
    # skorch's early stopping ends training by raising KeyboardInterrupt, as Ctrl-C does
    X, y = recording
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "Training interrupted" warning
        est = small(kind, max_epochs=30, patience=1, tol=10.0).fit(X, y)
    assert len(est.history_) == 2 and not est.interrupted_  # stopped by the patience of 1


def test_history_records_the_papers_curves_and_the_learning_rate_decay(recording, small):
    X, y = recording
    est = small("gmoe", max_epochs=6, validation_fraction=0.0).fit(X, y)
    assert len(est.history_) == 6
    # each epoch's score is the mean over its batches, weighted by the batch sizes
    for epoch in est.history_:
        sizes = np.array([batch["train_batch_size"] for batch in epoch["batches"]])
        for key in ["train_loss", "train_action_loss", "train_motion_mae", "train_accuracy", "train_mae"]:
            values = np.array([batch[key] for batch in epoch["batches"]])
            assert epoch[key] == pytest.approx((values * sizes).sum() / sizes.sum(), rel=1e-9)
    np.testing.assert_allclose(est.history_[:, "event_lr"], [est.lr] * 5 + [0.9 * est.lr])


class _Weights:
    """A callback that records the network's parameters around every batch (it runs after
    the estimator's own callbacks): the experts' and the gate's apart."""

    def __init__(self):
        from skorch.callbacks import Callback

        spy = self

        class Spy(Callback):
            def on_batch_begin(self, net, training=False, **kwargs):
                (spy.before_train if training else spy.at_validation).append(spy.copy(net))

            def on_batch_end(self, net, training=False, **kwargs):
                if training:
                    spy.after_step.append(spy.copy(net))

            def on_epoch_end(self, net, **kwargs):
                spy.steps_per_epoch.append(len(spy.after_step))

        self.callback = Spy()
        self.before_train, self.at_validation, self.after_step, self.steps_per_epoch = [], [], [], []

    @staticmethod
    def copy(net):
        """The parameters outside the gate and the gate's, each flattened."""
        gate = {id(p) for p in getattr(net.module_, "gate", nn.Module()).parameters()}
        return {part: torch.cat([torch.zeros(0, dtype=torch.float64)]
                                + [p.detach().flatten().double() for p in net.module_.parameters()
                                   if (id(p) in gate) == (part == "gate")])
                for part in ("experts", "gate")}


def _moving_average(trajectory, decay):
    average = trajectory[0].clone()
    for weights in trajectory[1:]:
        average = decay * average + (1 - decay) * weights
    return average


def test_the_moving_average_of_the_experts_is_validated_and_training_goes_on_from_the_raw(recording, small):
    X, y = recording
    spy = _Weights()
    est = small("gmoe", ema_decay=0.9, max_epochs=2, patience=5, uncertainty=False, refit=False,
                callbacks=[("spy", spy.callback)]).fit(X, y)
    first, second = spy.steps_per_epoch
    n_valid = len(spy.at_validation) // 2
    # each epoch's validation sees the average of every training step so far, in every batch;
    # the gate's raw weights
    for epoch, steps in enumerate((first, second)):
        expected = _moving_average([w["experts"] for w in spy.after_step[:steps]], 0.9)
        for seen in spy.at_validation[epoch * n_valid:(epoch + 1) * n_valid]:
            torch.testing.assert_close(seen["experts"], expected, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(seen["gate"], spy.after_step[steps - 1]["gate"], rtol=0, atol=0)
    # the second epoch trains on from the raw weights of the first, not from their average
    for part in ("experts", "gate"):
        torch.testing.assert_close(spy.before_train[first][part], spy.after_step[first - 1][part],
                                   rtol=0, atol=0)
    assert not torch.allclose(spy.before_train[first]["experts"], spy.at_validation[0]["experts"])
    # the network kept is an average that was validated (early stopping's best epoch)
    kept, validated = _Weights.copy(est), spy.at_validation[(est.best_epoch() - 1) * n_valid]
    for part in ("experts", "gate"):
        torch.testing.assert_close(kept[part], validated[part])


def test_without_validation_fit_returns_the_moving_average(recording, small):
    X, y = recording
    spy = _Weights()
    est = small("gmoe", ema_decay=0.5, max_epochs=2, validation_fraction=0.0, uncertainty=False,
                refit=False, callbacks=[("spy", spy.callback)]).fit(X, y)
    assert spy.at_validation == []
    kept = _Weights.copy(est)
    torch.testing.assert_close(kept["experts"], _moving_average([w["experts"] for w in spy.after_step], 0.5),
                               rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(kept["gate"], spy.after_step[-1]["gate"], rtol=0, atol=0)
    raw = small("gmoe", ema_decay=None, max_epochs=2, validation_fraction=0.0, uncertainty=False,
                refit=False).fit(X, y)
    # the same training steps; None keeps the raw weights of the last one
    for part in ("experts", "gate"):
        torch.testing.assert_close(_Weights.copy(raw)[part], spy.after_step[-1][part], rtol=0, atol=0)


def test_the_lstm_averages_every_weight(recording, small):
    X, y = recording
    spy = _Weights()
    est = small("lstm", ema_decay=0.5, max_epochs=1, validation_fraction=0.0,
                callbacks=[("spy", spy.callback)]).fit(X, y)
    steps = [w["experts"] for w in spy.after_step]  # the LSTM has no gate: every parameter
    torch.testing.assert_close(_Weights.copy(est)["experts"], _moving_average(steps, 0.5),
                               rtol=1e-5, atol=1e-6)
