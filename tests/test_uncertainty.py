"""Forecast uncertainty: the mixture's moments, the spreads' likelihood, calibrated intervals."""

import copy
import math

import numpy as np
import pandas as pd
import pytest
import torch

from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier, LSTMRegressorClassifier, load, save
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.metrics import INTERVAL_METRICS, METRICS
from sklearn_gmoe.network import GMoENetwork, GuidedLoss, mixture_moments, spread_variance
from sklearn_gmoe.reporting import forecast

TARGETS = ["jRightKnee_roty_val", "l_shoe_fz"]
SMALL = dict(window=3, horizon=4, targets=TARGETS, gate_hidden=(16,), expert_hidden=8,
             max_epochs=2, random_state=0)


def test_mixture_moments_by_hand():
    # two experts with weights 1/4 and 3/4, means 0 and 2, variances 1 and 4:
    # mean 1.5; variance 1/4 (1 + 0) + 3/4 (4 + 4) - 1.5^2 = 0.25 + 6 - 2.25 = 4
    weights = torch.tensor([0.25, 0.75]).reshape(2, 1, 1, 1)
    means = torch.tensor([0.0, 2.0]).reshape(2, 1, 1, 1)
    variances = torch.tensor([1.0, 4.0]).reshape(2, 1, 1, 1)
    mean, variance = mixture_moments(weights, means, variances)
    assert mean.item() == pytest.approx(1.5) and variance.item() == pytest.approx(4.0)
    # one expert: its own moments
    mean, variance = mixture_moments(torch.ones(1, 1, 1, 1), means[1:], variances[1:])
    assert (mean.item(), variance.item()) == (2.0, 4.0)


def test_spread_variance_and_likelihood_by_hand():
    log_scale = torch.tensor(math.log(0.5))
    assert spread_variance(log_scale, "laplace").item() == pytest.approx(2 * 0.25)
    assert spread_variance(log_scale, "gaussian").item() == pytest.approx(0.25)
    # one expert of mean 1 and scale 0.5, true value 2
    one = dict(log_weights=torch.zeros(1, 1, 1), experts=torch.ones(1, 1, 1, 1),
               log_scales=torch.full((1, 1, 1, 1), math.log(0.5)), motion_true=torch.full((1, 1, 1), 2.0))
    laplace = GuidedLoss.spread_nll(**one, spread="laplace")
    assert laplace.item() == pytest.approx(math.log(2 * 0.5) + 1 / 0.5)
    gaussian = GuidedLoss.spread_nll(**one, spread="gaussian")
    assert gaussian.item() == pytest.approx(0.5 * math.log(2 * math.pi * 0.25) + 0.5 * (1 / 0.5) ** 2)


def test_the_network_variance_is_that_of_its_experts_mixture():
    torch.manual_seed(0)
    net = GMoENetwork(n_channels=3, n_classes=2, n_targets=2, window=2, horizon=3,
                      gate_hidden=(4,), expert_hidden=5, experts_per_action=2, spread="laplace",
                      target_indices=[0, 1], residual=True)
    with torch.no_grad():
        net.experts.spread.weight.normal_()
        net.experts.head.weight.normal_()
    net.eval()
    x = torch.randn(6, 2, 3)
    out = net(x, return_experts=True)
    motion, log_weights, experts, variance, log_scales = (
        out.motion, out.log_weights, out.experts, out.variance, out.log_scales)
    p = log_weights.exp().permute(2, 0, 1).unsqueeze(-1)
    expected_mean = (p * experts).sum(0)
    second_moment = (p * (2 * torch.exp(2 * log_scales) + experts.square())).sum(0)
    torch.testing.assert_close(motion, expected_mean)
    torch.testing.assert_close(variance, second_moment - expected_mean.square(), atol=1e-5, rtol=1e-4)
    assert net(x).variance.shape == (6, 3, 2)  # (batch, horizon, targets)


def test_uncertainty_leaves_the_forecast_as_it_is():
    X, y = make_recording(duration=40.0, random_state=0)
    with_spread = GMoERegressorClassifier(**SMALL).fit(X, y)
    without = GMoERegressorClassifier(**SMALL, uncertainty=False).fit(X, y)
    np.testing.assert_array_equal(with_spread.predict(X), without.predict(X))
    np.testing.assert_array_equal(with_spread.predict_proba(X), without.predict_proba(X))
    scores, plain = with_spread.evaluate(X, y), without.evaluate(X, y)
    assert {m: scores[m] for m in METRICS} == {m: plain[m] for m in METRICS}
    # the scores of the forecast's distribution: for the model with one only
    assert all(np.isnan(plain[m]) and np.isfinite(scores[m]) for m in INTERVAL_METRICS)
    assert without.std_scale_ is None


def test_training_steps_do_not_compute_the_spread(fitted):
    # the loss of a training or validation step has no use for the spread: its head is not run
    calls = []
    hook = fitted.module_.experts.spread.register_forward_hook(lambda *args: calls.append(1))
    try:
        X, y = make_recording(duration=10.0, random_state=1)
        batch = next(iter(fitted.get_iterator(_batch_dataset(fitted, X, y), training=True)))
        fitted.train_step(batch)
        fitted.evaluation_step(batch, training=False)
        assert calls == []
        fitted.predict(X)  # prediction does
        assert calls
    finally:
        hook.remove()


def test_the_spreads_keep_their_best_epoch_or_their_start(fitted):
    """skorch's loop trains the spread heads alone; early stopping keeps the best epoch on the
    validation windows, and the starting heads where no epoch beats them."""
    from sklearn_gmoe.uncertainty import fit_spread

    X, y = make_recording(duration=10.0, random_state=1)
    train, valid = _batch_dataset(fitted, X[:150], y[:150]), _batch_dataset(fitted, X[150:], y[150:])
    module = copy.deepcopy(fitted.module_)
    heads = module.experts.spread
    others = {k: v.clone() for k, v in module.state_dict().items() if not k.startswith("experts.spread.")}
    start = copy.deepcopy(heads.state_dict())
    kwargs = dict(spread=fitted._spread(), batch_size=4, max_epochs=3, patience=2)
    history = fit_spread(module, train, valid, lr=10.0, **kwargs)  # a rate that only overshoots
    assert len(history) == 2  # the patience: 2 epochs, no better than the start
    for key, value in heads.state_dict().items():
        torch.testing.assert_close(value, start[key], rtol=0, atol=0)
    history = fit_spread(module, train, valid, lr=1e-2, **kwargs)
    assert len(history) == 3 and not torch.equal(heads.bias, start["bias"])
    for key, value in module.state_dict().items():  # the rest of the network as it was
        if key in others:
            torch.testing.assert_close(value, others[key], rtol=0, atol=0)


def _batch_dataset(est, X, y):
    """A small training dataset of ``est``'s windows (the estimator's own construction)."""
    from sklearn_gmoe.windows import WindowDataset

    Xs, _ = est.units_.to_inputs(X.to_numpy(np.float64))
    past, future, samples = est._samples(len(Xs), None)
    codes = np.searchsorted(est.classes_, np.asarray(y))
    actions, motion = est._targets(Xs, codes, future, samples)
    return WindowDataset(Xs[past[samples]], actions, motion)


def _regimes(n, seed):
    """A channel that follows z_t = 0.9 z_{t-1} + e_t, with e_t of std 0.2 in calm blocks of 40
    frames and 1.0 in busy ones (the action); another channel says which block."""
    rng = np.random.default_rng(seed)
    busy = (np.arange(n) // 40) % 2 == 1
    sigma = np.where(busy, 1.0, 0.2)
    z = np.zeros(n)
    for t in range(1, n):
        z[t] = 0.9 * z[t - 1] + sigma[t] * rng.standard_normal()
    X = pd.DataFrame({"z": z, "busy": busy.astype(float)})
    return X, pd.Series(np.where(busy, "busy", "calm")), sigma


def test_intervals_cover_known_noise():
    X, y, _ = _regimes(3000, seed=0)
    # the gate network: the spread of each expert, where the gate is sure of the block
    est = GMoERegressorClassifier(gate="network", window=2, horizon=1, targets=["z"], gate_hidden=(8,),
                                  expert_hidden=8, motion_loss="mse", max_epochs=15,
                                  random_state=0).fit(X, y)
    X_new, _, sigma = _regimes(2000, seed=1)  # held out: another draw of the noise
    truth = X_new["z"].to_numpy()[1:]
    _, std = est.predict(X_new, return_std=True)
    std = std[:-1, 0, 0]
    # the forecast's spread is the noise's: 0.2 and 1.0, to within 35 %
    for level in (0.2, 1.0):
        assert np.median(std[sigma[1:] == level]) == pytest.approx(level, rel=0.35)
    for coverage in (0.5, 0.9):
        lower, upper = est.predict_interval(X_new, coverage=coverage)
        inside = (truth >= lower[:-1, 0, 0]) & (truth <= upper[:-1, 0, 0])
        assert abs(inside.mean() - coverage) < 0.05


def test_intervals_and_std_in_units_and_shapes():
    X, y = make_recording(duration=40.0, random_state=0)
    est = GMoERegressorClassifier(**SMALL, body_mass=79.0).fit(X, y)
    motion, std = est.predict(X, return_std=True)
    assert motion.shape == std.shape == (len(X), 4, 2) and (std > 0).all()
    lower90, upper90 = est.predict_interval(X, coverage=0.9)
    lower50, upper50 = est.predict_interval(X, coverage=0.5)
    np.testing.assert_allclose((lower90 + upper90) / 2, motion)
    assert ((upper90 - lower90) > (upper50 - lower50)).all()
    assert np.median(std[..., 1]) > 1  # newtons: the shoe force's spread is in N
    # steps and targets select as in predict
    few, few_std = est.predict(X, steps=[4], targets=["l_shoe_fz"], return_std=True)
    np.testing.assert_array_equal(few_std, std[:, [3]][:, :, [1]])
    lower, _ = est.predict_interval(X, coverage=0.9, steps=[4], targets=["l_shoe_fz"])
    np.testing.assert_allclose(lower, lower90[:, [3]][:, :, [1]])
    result = forecast(est, X, coverage=0.9)
    np.testing.assert_allclose(result.lower, lower90)
    assert len(est.spread_history_) >= 1


def test_uncertainty_errors_are_clear():
    X, y = make_recording(duration=40.0, random_state=0)
    est = GMoERegressorClassifier(**SMALL).fit(X, y)
    with pytest.raises(ValueError, match=r"coverage must be a probability in \(0, 1\)"):
        est.predict_interval(X, coverage=90)
    paper = GMoERegressorClassifier(**{**PAPER_GMOE, **SMALL}).fit(X, y)
    assert paper.module_.experts.spread is None
    with pytest.raises(ValueError, match="forecasts no spread: .*uncertainty=True"):
        paper.predict(X, return_std=True)
    lstm = LSTMRegressorClassifier(window=3, horizon=4, targets=TARGETS, action_hidden=(8,),
                                   motion_hidden=(8,), max_epochs=1).fit(X, y)
    with pytest.raises(ValueError, match="forecasts no spread"):
        lstm.predict_interval(X)
    assert forecast(lstm, X).std is None


def test_without_a_validation_part_the_intervals_are_normal():
    X, y = make_recording(duration=30.0, random_state=0)
    est = GMoERegressorClassifier(**SMALL, validation_fraction=0.0).fit(X, y)
    np.testing.assert_array_equal(est.std_scale_, np.ones(4))
    motion, std = est.predict(X, return_std=True)
    lower, _ = est.predict_interval(X, coverage=0.95)
    np.testing.assert_allclose(motion - lower, 1.959964 * std, rtol=1e-5)


def test_a_saved_model_keeps_its_uncertainty(tmp_path):
    X, y = make_recording(duration=40.0, random_state=0)
    est = GMoERegressorClassifier(**SMALL).fit(X, y)
    save(est, tmp_path / "model.safetensors")
    again = load(tmp_path / "model.safetensors")
    for a, b in zip(est.predict_interval(X, coverage=0.8), again.predict_interval(X, coverage=0.8)):
        np.testing.assert_array_equal(a, b)


def test_an_interrupted_spread_training_keeps_its_complete_epochs(fitted, monkeypatch):
    # Ctrl-C during the second epoch of the spreads: the first epoch's score is kept, no error
    from skorch import NeuralNet

    from sklearn_gmoe.uncertainty import fit_spread

    X, y = make_recording(duration=10.0, random_state=1)
    train, valid = _batch_dataset(fitted, X[:150], y[:150]), _batch_dataset(fitted, X[150:], y[150:])
    module = copy.deepcopy(fitted.module_)
    epochs = []
    run = NeuralNet.run_single_epoch

    def second_interrupted(self, *args, **kwargs):
        epochs.append(1)
        if len(epochs) == 3:  # the training and validation passes of epoch 1, then epoch 2
            raise KeyboardInterrupt
        return run(self, *args, **kwargs)

    monkeypatch.setattr(NeuralNet, "run_single_epoch", second_interrupted)
    history = fit_spread(module, train, valid, spread=fitted._spread(), lr=1e-2, batch_size=4,
                         max_epochs=3, patience=2)
    assert len(history) == 1 and np.isfinite(history[0])
