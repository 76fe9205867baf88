"""AdaptiveIntervals, AdaptiveForecast and backtest: intervals and forecasts that adapt per horizon
step as the truth arrives."""

import numpy as np
import pytest
from scipy.stats import norm

from sklearn_gmoe.adaptation import AdaptiveForecast, AdaptiveIntervals, backtest, interval_coverage
from sklearn_gmoe.online import OnlinePredictor
from sklearn_gmoe.uncertainty import LEVELS, half_width


class NormalModel:
    """Stands for a fitted model whose calibration says the errors are standard normal in units
    of the std, at every one of ``horizon`` steps, for ``n_targets`` targets."""

    def __init__(self, horizon=3, n_targets=4):
        quantiles = norm.ppf(0.5 + 0.5 * np.minimum(LEVELS, 1 - 1e-6))
        self.interval_quantiles_ = np.repeat(quantiles[:, None], horizon, axis=1)
        self.horizon = horizon
        self.target_names_ = np.array([f"target {j}" for j in range(n_targets)])


def run_stream(adapter, truth):
    """Step a forecast of 0 with std 1 at every frame of ``truth`` (n_frames, n_targets):
    the intervals (n_frames, horizon, n_targets) x 2 and the level after each frame's update."""
    h, n_targets = adapter.horizon_, adapter.n_targets_
    motion, std = np.zeros((h, n_targets)), np.ones((h, n_targets))
    lower, upper, levels = [], [], []
    for row in truth:
        low, up = adapter.step(row, motion, std)
        lower.append(low)
        upper.append(up)
        levels.append(adapter.state_.copy())
    return np.stack(lower), np.stack(upper), np.stack(levels)


def shifted_stream(n_frames, n_targets, scale_after, seed=0):
    """Standard normal truths whose noise is ``scale_after`` times larger in the second half
    (per target: an array of scales)."""
    rng = np.random.default_rng(seed)
    truth = rng.standard_normal((n_frames, n_targets))
    truth[n_frames // 2:] *= scale_after
    return truth


def test_the_level_of_step_k_moves_k_frames_after_the_first_forecast():
    """Every truth is far outside: step k's miss level first moves at frame k (when the
    forecast of frame 0 for frame k is scored), then by gamma * (alpha - 1) each frame."""
    gamma = 0.02
    adapter = AdaptiveIntervals(coverage=0.9, gamma=gamma).start(NormalModel(horizon=4))
    _, _, alpha = run_stream(adapter, np.full((10, 4), 100.0))
    for k in range(1, 5):
        misses = np.maximum(0, np.arange(10) - k + 1)  # updates of step k up to each frame
        np.testing.assert_allclose(alpha[:, k - 1], 0.1 + gamma * (0.1 - 1.0) * misses, atol=1e-12)
    np.testing.assert_array_equal(adapter.n_scored_, [9, 8, 7, 6])
    assert adapter.n_covered_.sum() == 0


def test_a_miss_widens_only_its_own_step_and_the_first_interval_is_the_calibrated_one():
    model = NormalModel(horizon=3, n_targets=2)
    adapter = AdaptiveIntervals(coverage=0.8, gamma=0.05).start(model)
    motion, std = np.zeros((3, 2)), np.full((3, 2), 2.0)
    lower, upper = adapter.step(None, motion, std)
    expected = half_width(std[None], 0.8, model.interval_quantiles_, steps=[0, 1, 2])[0]
    np.testing.assert_allclose(upper, expected, rtol=1e-12)
    np.testing.assert_allclose(lower, -expected, rtol=1e-12)
    # frame 1: step 1 of frame 0's forecast misses one target of two -> err 0.5
    lower, upper = adapter.step(np.array([0.0, 50.0]), motion, std)
    alpha = 0.2 + 0.05 * (0.2 - 0.5)
    np.testing.assert_allclose(adapter.state_, [alpha, 0.2, 0.2], atol=1e-12)
    np.testing.assert_allclose(upper[0], 2.0 * norm.ppf(0.5 + 0.5 * (1 - alpha)), rtol=2e-3)
    np.testing.assert_allclose(upper[1:], expected[1:], rtol=1e-12)


def test_levels_beyond_the_calibration_are_clipped_and_come_back():
    """alpha <= 0: the widest calibrated interval, alpha keeps moving and comes back one
    update at a time; alpha >= 1: an empty interval, the forecast itself."""
    model = NormalModel(horizon=1, n_targets=1)
    gamma = 0.05
    adapter = AdaptiveIntervals(coverage=0.9, gamma=gamma).start(model)
    lower, upper, alpha = run_stream(adapter, np.full((10, 1), 1e3))  # every value missed
    assert alpha[-1, 0] == pytest.approx(0.1 - 9 * gamma * 0.9)
    np.testing.assert_allclose(upper[-1], model.interval_quantiles_[-1, 0])
    np.testing.assert_allclose(lower[-1], -model.interval_quantiles_[-1, 0])
    _, upper, alpha = run_stream(adapter, np.full((400, 1), 0.5))  # inside, until too narrow
    np.testing.assert_allclose(np.diff(alpha[:20, 0]), gamma * 0.1)  # back at 0.1 * gamma a frame
    # then it hovers where the interval is +-0.5: 38 % coverage
    assert abs(1 - alpha[-100:, 0].mean() - (2 * norm.cdf(0.5) - 1)) < 0.03
    assert abs(upper[-100:].mean() - 0.5) < 0.05
    adapter.reset()
    _, upper, alpha = run_stream(adapter, np.zeros((200, 1)))  # always inside: alpha grows
    assert alpha[-1, 0] == pytest.approx(0.1 + 199 * gamma * 0.1) and alpha[-1, 0] > 1
    assert upper[-1, 0, 0] == 0.0 and upper[-30, 0, 0] > 0.0


@pytest.mark.parametrize("method", ["aci", "quantile"])
def test_the_adapted_coverage_returns_to_the_target_after_a_shift(method):
    """The noise doubles halfway: the calibrated 90 % intervals then cover about 59 %, the
    adapted ones about 90 %. Tolerance: over the last N = 2000 frames the sum of the updates
    of a step telescopes, |coverage - 0.9| <= (range of the level + gamma) / (gamma N), 0.03
    for "aci" with gamma 0.02 (level within [-0.1, 1.1]); the quantile tracker (level in
    stds, up to the largest error, ~8) has a looser bound and does as well on this seed."""
    n = 8000
    truth = shifted_stream(n, n_targets=4, scale_after=2.0)
    adapter = AdaptiveIntervals(coverage=0.9, gamma=0.02, method=method).start(NormalModel())
    lower, upper, _ = run_stream(adapter, truth)
    adapted = interval_coverage(lower[-2000:], upper[-2000:], truth[-2000:])
    static = interval_coverage(np.full_like(lower, -norm.ppf(0.95))[-2000:],
                               np.full_like(upper, norm.ppf(0.95))[-2000:], truth[-2000:])
    np.testing.assert_allclose(adapted, 0.9, atol=0.03)
    np.testing.assert_allclose(static, 2 * norm.cdf(norm.ppf(0.95) / 2) - 1, atol=0.03)
    before = interval_coverage(lower[2000:4000], upper[2000:4000], truth[2000:4000])
    np.testing.assert_allclose(before, 0.9, atol=0.03)  # and it stayed there before the shift


def test_per_target_levels_adapt_each_target_on_its_own():
    """Only target 0's noise doubles. One level per step brings the average over the targets
    to 90 %, target 0 under it and the others over; one level per target brings each there."""
    n = 8000
    truth = shifted_stream(n, n_targets=4, scale_after=np.array([2.0, 1.0, 1.0, 1.0]))
    per_target = {}
    for flag in (False, True):
        adapter = AdaptiveIntervals(gamma=0.02, per_target=flag).start(NormalModel())
        lower, upper, levels = run_stream(adapter, truth)
        assert levels.shape[1:] == ((3, 4) if flag else (3,))
        per_target[flag] = [interval_coverage(lower[-2000:, :, [j]], upper[-2000:, :, [j]],
                                              truth[-2000:, [j]]).mean() for j in range(4)]
    shared, own = np.array(per_target[False]), np.array(per_target[True])
    assert abs(shared.mean() - 0.9) < 0.03 and shared[0] < 0.8 and shared[1:].min() > 0.93
    np.testing.assert_allclose(own, 0.9, atol=0.03)


def test_backtest_sees_no_frame_after_its_own(online_models, online_recording):
    """Changing the frames after t changes nothing of the forecasts and intervals at or
    before t."""
    X, _ = online_recording
    X = X.iloc[:80]
    adapter, forecast_adapter = AdaptiveIntervals(gamma=0.05), AdaptiveForecast(prior=5.0)
    first = backtest(online_models["gmoe"], X, adapter=adapter, forecast_adapter=forecast_adapter)
    changed = X.copy()
    changed.iloc[41:] = changed.iloc[41:].to_numpy()[::-1] * 3.0
    second = backtest(online_models["gmoe"], changed, adapter=adapter, forecast_adapter=forecast_adapter)
    for name in ("motion", "static_motion", "std", "lower", "upper", "level"):
        np.testing.assert_array_equal(getattr(first, name)[:41], getattr(second, name)[:41])
        assert not np.array_equal(getattr(first, name)[41:], getattr(second, name)[41:]), name
    assert not np.allclose(first.level[41:], second.level[41:])  # the later truths do count


def test_backtest_starts_each_recording_afresh_and_keeps_the_calibrated_intervals(
        online_models, online_recording):
    X, _ = online_recording
    X = X.iloc[:60]
    model = online_models["gmoe"]
    twice = X.iloc[np.r_[0:60, 0:60]]
    groups = np.repeat([7, 3], 60)
    result = backtest(model, twice, groups, adapter=AdaptiveIntervals(gamma=0.05),
                      forecast_adapter=AdaptiveForecast(prior=5.0))
    assert not np.allclose(result.level[-1], result.level[0])  # the levels moved
    assert not np.allclose(result.motion[59], result.static_motion[59])  # the forecasts too
    for name in ("motion", "lower", "upper", "level", "truth"):
        np.testing.assert_array_equal(getattr(result, name)[:60], getattr(result, name)[60:])
    np.testing.assert_array_equal(result.recording, groups == 3)
    lower, upper = model.predict_interval(twice, groups, coverage=0.9)
    np.testing.assert_array_equal(result.static_motion, model.predict(twice, groups))
    np.testing.assert_allclose(result.motion[[0, 60]], result.static_motion[[0, 60]], rtol=1e-12)  # gain 1
    np.testing.assert_allclose(result.static_lower, lower, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(result.static_upper, upper, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(result.lower[[0, 60]], lower[[0, 60]], rtol=1e-12, atol=1e-12)
    # a forecast is never scored on the other recording's frames
    alone = interval_coverage(result.lower[:60], result.upper[:60], result.truth[:60])
    np.testing.assert_allclose(result.coverage(), alone)


def test_interval_coverage_scores_after_the_burn_in_within_the_recording():
    truth = np.array([[0.0], [1.0], [5.0], [0.0], [1.0]])
    lower, upper = np.zeros((5, 2, 1)), np.full((5, 2, 1), 2.0)
    groups = [0, 0, 0, 1, 1]
    # step 1: frames 1, 2 (made at 0, 1) and 4 (made at 3): 2 of 3; step 2: frame 2: 0 of 1
    np.testing.assert_allclose(interval_coverage(lower, upper, truth, groups), [2 / 3, 0.0])
    # burn_in 1: step 1 made at 1 (frame 2, missed) only; step 2 made at 1: none
    np.testing.assert_allclose(interval_coverage(lower, upper, truth, groups, burn_in=1),
                               [0.0, np.nan])


@pytest.mark.parametrize("model", ["gmoe", "body-mass-channel", "pipeline-generic"])
def test_online_adapted_intervals_equal_the_backtest(online_models, online_recording,
                                                     frames_for, model):
    estimator = online_models[model]
    X = frames_for(model, online_recording[0])[:70]
    adapter = AdaptiveIntervals(coverage=0.8, gamma=0.05, per_target=True)
    forecast_adapter = AdaptiveForecast(forgetting=0.99)
    online = OnlinePredictor(estimator, adapt=adapter, adapt_forecast=forecast_adapter)
    forecasts = [online.step(X.iloc[t]) for t in range(len(X))]
    result = backtest(estimator, X, adapter=adapter, forecast_adapter=forecast_adapter)
    np.testing.assert_allclose(np.stack([f.motion for f in forecasts]), result.motion,
                               rtol=1e-4, atol=1e-4)
    assert np.abs(result.motion - result.static_motion).max() > 1e-2  # adapted indeed
    np.testing.assert_allclose(np.stack([f.lower for f in forecasts]), result.lower,
                               rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.stack([f.upper for f in forecasts]), result.upper,
                               rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(online.adapter.state_, 1 - result.level[-1], atol=1e-6)
    assert np.ptp(result.level[:, -1]) > 0.05  # the last step's levels did move
    assert adapter.get_params()["gamma"] == 0.05 and not hasattr(adapter, "state_")  # untouched
    assert not hasattr(forecast_adapter, "n_frames_")


def test_a_model_without_spread_cannot_adapt(online_models, online_recording):
    X = online_recording[0].to_numpy()[:20]
    lstm = online_models["lstm-array"]
    with pytest.raises(ValueError, match="LSTMRegressorClassifier forecasts no spread, so its "
                                         "intervals cannot adapt"):
        backtest(lstm, X)
    with pytest.raises(ValueError, match="forecasts no spread"):
        OnlinePredictor(lstm, adapt=True)


@pytest.mark.parametrize("params, match", [
    (dict(coverage=1.0), r"coverage must be a probability in \(0, 1\), got 1.0"),
    (dict(gamma=-0.1), "gamma must be a learning rate >= 0, got -0.1"),
    (dict(method="pid"), r"method must be one of \('aci', 'quantile'\), got 'pid'"),
])
def test_parameters_are_checked(params, match):
    with pytest.raises(ValueError, match=match):
        AdaptiveIntervals(**params).start(NormalModel())


class ForecastModel:
    """Stands for a fitted model with ``horizon`` steps and ``n_targets`` targets."""

    def __init__(self, horizon=3, n_targets=2):
        self.horizon = horizon
        self.target_names_ = np.array([f"target {j}" for j in range(n_targets)])


def overshooting_stream(n_frames, horizon, n_targets, factor=2.0, seed=0):
    """Random-walk truths (n_frames, n_targets) and forecasts (n_frames, horizon, n_targets)
    whose change from the last frame is ``factor`` times the true change, exactly (the last
    forecasts, past the end, forecast no change)."""
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.standard_normal((n_frames + horizon, n_targets)), axis=0)
    future = truth[np.arange(n_frames)[:, None] + np.arange(1, horizon + 1)]
    motion = truth[:n_frames, None] + factor * (future - truth[:n_frames, None])
    return truth[:n_frames], motion


@pytest.mark.parametrize("forgetting", [1.0, 0.9])
@pytest.mark.parametrize("prior", [0.0, 7.0])
def test_the_gain_is_the_forgotten_least_squares_fit_shrunk_by_the_prior(forgetting, prior):
    """Forecast changes twice the true ones: the fit of every step is 1/2, and the gain moves
    from 1 to 1/2 as the scored forecasts (forgotten) outnumber the prior; the forecast issued
    is the last frame plus the gain times the model's change."""
    horizon, n = 4, 30
    truth, motion = overshooting_stream(n, horizon, n_targets=3)
    adapter = AdaptiveForecast(forgetting=forgetting, prior=prior).start(ForecastModel(horizon, 3))
    for t in range(n):
        adapted = adapter.step(truth[t], motion[t])
    scored = n - np.arange(1, horizon + 1)  # step k: the forecasts made at 0 ... n - 1 - k
    np.testing.assert_array_equal(adapter.n_scored_, scored)
    count = np.array([np.sum(forgetting ** np.arange(s)) for s in scored])[:, None]
    expected = (count * 0.5 + prior) / (count + prior)
    np.testing.assert_allclose(adapter.gain_, np.broadcast_to(expected, (horizon, 3)), rtol=1e-12)
    np.testing.assert_allclose(adapted, truth[-1] + expected * (motion[-1] - truth[-1]), rtol=1e-12)


def test_the_gain_of_step_k_moves_k_frames_after_the_first_forecast():
    """A forecast is scored only when the frame it forecasts arrives: after k frames, the
    steps 1 ... k - 1 have learned, the others still give the model's forecast."""
    horizon = 5
    truth, motion = overshooting_stream(20, horizon, n_targets=2)
    adapter = AdaptiveForecast(prior=0.0).start(ForecastModel(horizon, 2))
    for k in range(1, horizon + 1):
        adapted = adapter.step(truth[k - 1], motion[k - 1])
        np.testing.assert_allclose(adapter.gain_[: k - 1], 0.5, rtol=1e-12)
        np.testing.assert_array_equal(adapter.gain_[k - 1 :], 1.0)
        np.testing.assert_allclose(adapted[k - 1 :], motion[k - 1, k - 1 :], rtol=1e-12)
    adapter.reset()
    np.testing.assert_allclose(adapter.step(truth[0], motion[0]), motion[0], rtol=1e-12)


def test_a_forecast_that_moves_nothing_keeps_gain_one():
    """A target whose forecast never changes (S_xx = 0) keeps the model's forecast, gain 1."""
    truth, motion = overshooting_stream(10, 2, n_targets=2)
    motion[:, :, 1] = truth[:, None, 1]
    adapter = AdaptiveForecast(prior=0.0).start(ForecastModel(2, 2))
    for t in range(10):
        adapted = adapter.step(truth[t], motion[t])
    np.testing.assert_array_equal(adapter.gain_[:, 1], 1.0)
    np.testing.assert_array_equal(adapted[:, 1], truth[-1, 1])


def test_backtest_without_intervals_adapts_the_forecasts_of_any_model(online_models,
                                                                     online_recording):
    X = online_recording[0].to_numpy()[:80]
    lstm = online_models["lstm-array"]
    result = backtest(lstm, X, adapter=False, forecast_adapter=True)
    assert result.lower is None and result.std is None and result.level is None
    np.testing.assert_array_equal(result.static_motion, lstm.predict(X))
    assert not np.allclose(result.motion[40:], result.static_motion[40:])
    # the errors it reports, per step, over the forecasts whose frame is in the recording
    for adapted, motion in ((True, result.motion), (False, result.static_motion)):
        expected = [np.abs(result.truth[k:] - motion[:-k, k - 1]).mean() for k in range(1, lstm.horizon + 1)]
        np.testing.assert_allclose(result.mae(adapted=adapted), expected, rtol=1e-12)
        late = [np.abs(result.truth[10 + k:] - motion[10:-k, k - 1]).mean() for k in range(1, lstm.horizon + 1)]
        np.testing.assert_allclose(result.mae(burn_in=10, adapted=adapted), late, rtol=1e-12)


@pytest.mark.parametrize("params, match", [
    (dict(forgetting=0.0), r"forgetting must be in \(0, 1\], got 0.0"),
    (dict(forgetting=1.5), r"forgetting must be in \(0, 1\], got 1.5"),
    (dict(prior=-1.0), "prior must be a number of pseudo-forecasts >= 0, got -1.0"),
])
def test_forecast_adaptation_parameters_are_checked(params, match):
    with pytest.raises(ValueError, match=match):
        AdaptiveForecast(**params).start(ForecastModel())


def test_the_options_of_the_online_predictor_are_checked(online_models):
    with pytest.raises(ValueError, match="adapt_forecast must be True, False or an AdaptiveForecast, got 'yes'"):
        OnlinePredictor(online_models["gmoe"], adapt_forecast="yes")
    with pytest.raises(ValueError, match="forecast_adapter must be True, False or an AdaptiveForecast"):
        backtest(online_models["gmoe"], np.zeros((5, 3)), forecast_adapter=AdaptiveIntervals())
