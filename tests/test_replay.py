"""replay: a logged recording streamed through the online predictor, at the frame rate."""

import importlib
import io

import numpy as np
import pytest

from sklearn_gmoe.online import Forecast, OnlinePredictor
from sklearn_gmoe.replay import replay

# The module, not the function of the same name (the package may export both).
replay_module = importlib.import_module("sklearn_gmoe.replay")


class FakeClock:
    """Stands for the ``time`` module replay reads: a clock that moves only when told (a
    step's duration) or when replay sleeps, and a record of the sleeps asked for."""

    def __init__(self):
        self.now = 100.0
        self.sleeps = []

    def perf_counter(self):
        return self.now

    def sleep(self, seconds):
        self.sleeps.append(seconds)
        self.now += seconds


@pytest.fixture
def clock(monkeypatch):
    fake = FakeClock()
    monkeypatch.setattr(replay_module, "time", fake)
    return fake


CLASSES = np.array(["a", "b"])
PROBA = {"a": [0.7, 0.3], "b": [0.2, 0.8]}


def scripted(predictor, clock, actions, durations_ms):
    """Make ``predictor.step`` answer ``actions`` in turn, each step taking its duration on the
    fake clock; returns the list of the frames it was given."""
    received = []

    def step(frame):
        t = len(received)
        received.append(np.array(frame, dtype=float))
        clock.now += durations_ms[t] / 1000.0
        proba = np.array([PROBA[actions[t]]] * predictor.horizon)
        return Forecast(action_proba=proba, motion=None, classes=CLASSES, target_names=None,
                        next_action=actions[t])

    predictor.step = step
    return received


def test_replay_prints_changes_that_hold_and_periodic_lines(online_models, online_recording,
                                                            clock):
    X = online_recording[0].iloc[:12]
    X = X.set_axis(np.arange(12.0), axis=0)[X.columns[::-1]]  # seconds; channels reversed
    predictor = OnlinePredictor(online_models["gmoe"])
    actions = list("aaababbbaaaa")
    durations = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 40]
    received = scripted(predictor, clock, actions, durations)
    y = list("aaaabbbbbaaa")
    out = io.StringIO()
    summary = replay(predictor, X, y, rate=None, file=out, every=4.0, hold=3)

    # replay hands the predictor each frame in its channel order
    expected_frames = X[list(predictor.channels)].to_numpy()
    np.testing.assert_array_equal(np.stack(received), expected_frames)
    lines = out.getvalue().splitlines()
    rows = [line.split() for line in lines[3:-2]]
    # t=0: the first frame; 4 and 8: every 4 s; 7: 'b' held 3 frames (t=5..7), a change (*);
    # the flickers at t=3 and t=5 are not shown; 11: the last frame. Measured: y[t + 1].
    assert rows == [
        ["0.00", "a", "0.70", "a", "1.00"],
        ["4.00", "a", "0.70", "b", "5.00"],
        ["7.00", "b", "0.80", "b", "8.00", "*"],
        ["8.00", "a", "0.70", "a", "9.00"],
        ["11.00", "a", "0.70", "40.00"],
    ]
    # the predicted next action vs the label of the next frame: wrong at t=4 only
    assert summary["next_action_accuracy"] == pytest.approx(10 / 11)
    assert summary["steps"] == 12
    assert summary["median_ms"] == pytest.approx(6.5)
    assert summary["max_ms"] == pytest.approx(40.0)
    # numpy's linear percentile: between the two largest, 11 and 40, at 0.99 * 11 = 10.89
    assert summary["p99_ms"] == pytest.approx(11 + 0.89 * 29)
    assert summary["budget_ms"] is None and summary["late"] == 0
    assert clock.sleeps == []  # rate=None: as fast as possible
    assert lines[0] == ("Replaying 12 frames (11.0 s) through GMoERegressorClassifier, at full "
                        "speed.")
    assert lines[-2] == "12 steps: median 6.50 ms, p99 36.81 ms, max 40.00 ms a step."
    assert lines[-1] == "The predicted next action was the measured one at 90.9% of the frames."


def test_replay_keeps_the_rate(online_models, online_recording, clock):
    """At 100 frames/s frame t is due 10 t ms after the start: replay sleeps until then, and
    not at all when a slow step has made it late."""
    X = online_recording[0].iloc[:5].to_numpy()
    predictor = OnlinePredictor(online_models["lstm-array"])
    scripted(predictor, clock, list("aaaaa"), [4, 12, 3, 3, 25])
    summary = replay(predictor, X, rate=100.0, file=None)
    # t=0 at 0 ms (ends at 4); t=1 due at 10: sleep 6 (ends at 22); t=2 due at 20: late, no
    # sleep (ends at 25); t=3 due at 30: sleep 5 (ends at 33); t=4 due at 40: sleep 7
    np.testing.assert_allclose(clock.sleeps, [0.006, 0.005, 0.007], rtol=0, atol=1e-9)
    assert summary["budget_ms"] == 10.0
    assert summary["late"] == 2  # the steps of 12 and 25 ms
    assert summary["steps"] == 5 and summary["median_ms"] == pytest.approx(4.0)
    assert "next_action_accuracy" not in summary


def test_replay_at_the_rate_prints_the_budget(online_models, online_recording, clock):
    X = online_recording[0].iloc[:4]
    predictor = OnlinePredictor(online_models["gmoe"])
    scripted(predictor, clock, list("abba"), [10, 30, 10, 50])
    out = io.StringIO()
    replay(predictor, X, rate=25.0, file=out)
    lines = out.getvalue().splitlines()
    assert lines[0].endswith("at 25 frames/s (40 ms a frame).")
    # median 20 ms: 50.0% of the 40 ms budget; one step (50 ms) over it
    assert lines[-1].endswith("(50.0% of the 40 ms budget, 1 over it).")
    # frames due at 0, 40, 80, 120 ms; steps end at 10, 70, 90 ms
    np.testing.assert_allclose(clock.sleeps, [0.030, 0.010, 0.030], rtol=0, atol=1e-9)


def test_replay_prints_the_live_prediction_and_summarizes(online_models, online_recording):
    X, y = online_recording
    estimator = online_models["gmoe"]
    out = io.StringIO()
    summary = replay(estimator, X, y, rate=None, file=out, every=5.0)

    assert summary["steps"] == len(X)
    assert summary["budget_ms"] is None and summary["late"] == 0
    next_action = estimator.predict_action(X)[:, 0]
    assert summary["next_action_accuracy"] == pytest.approx(np.mean(next_action[:-1] == y[1:]))

    lines = out.getvalue().splitlines()
    assert lines[0].startswith(f"Replaying {len(X)} frames")
    assert lines[-2].startswith(f"{len(X)} steps: median")
    rows = [line.split() for line in lines[3:-2]]
    times = X.index.to_numpy()
    printed = []
    for row in rows:  # each line shows the prediction and measured label at its time
        t = int(np.argmin(np.abs(times - float(row[0]))))
        printed.append(t)
        assert row[1] == next_action[t]
        assert row[3] == (y.iloc[t + 1] if t + 1 < len(X) else row[3])
    assert rows[-1][0] == f"{times[-1]:.2f}"  # the last frame is shown
    # a line at the first frame of every 5 s of the recording...
    for mark in np.arange(0.0, times[-1], 5.0):
        assert int(np.flatnonzero(times >= mark)[0]) in printed, mark
    # ... and the other lines are changes of the predicted action, marked
    for previous, row in zip(rows, rows[1:]):
        if row[-1] == "*":
            assert row[1] != previous[1]
    periodic = {int(np.flatnonzero(times >= m)[0]) for m in np.arange(0.0, times[-1], 5.0)}
    for t, row in zip(printed, rows):
        assert row[-1] == "*" or t in periodic or t == len(X) - 1


def test_replay_resets_a_predictor_it_is_given(online_models, online_recording):
    frames = online_recording[0]
    X = frames.iloc[:8]
    predictor = OnlinePredictor(online_models["gmoe"])
    for t in range(30, 40):  # another recording before
        predictor.step(frames.iloc[t])
    replay(predictor, X, rate=None, file=None)
    assert predictor.n_frames == len(X)  # reset first, then every frame
    fresh = OnlinePredictor(online_models["gmoe"])
    for t in range(len(X)):
        fresh.step(X.iloc[t])
    # the predictor continues exactly as a fresh one that stepped the same frames
    following = frames.iloc[8]
    np.testing.assert_array_equal(predictor.step(following).motion, fresh.step(following).motion)


def test_replay_errors_name_the_frame(online_models, online_recording):
    X = online_recording[0].iloc[:10].copy()
    X.iloc[6, X.columns.get_loc("l_shoe_fz")] = np.nan
    with pytest.raises(ValueError, match=r"Frame 6 \(time 0.24 s\).*'l_shoe_fz'"):
        replay(online_models["gmoe"], X, rate=None, file=None)
    with pytest.raises(ValueError, match=r"lacks 1 of the model's channels: \['r_shoe_tz'\]"):
        replay(online_models["gmoe"], X.drop(columns="r_shoe_tz"), rate=None, file=None)
    with pytest.raises(ValueError, match="y has 3 labels but X has 6 frames"):
        replay(online_models["gmoe"], X.iloc[:6], y=["walking"] * 3, rate=None, file=None)
    with pytest.raises(ValueError, match=r"at least one frame; got shape \(0, 144\)"):
        replay(online_models["gmoe"], X.iloc[:0], rate=None, file=None)


def test_replay_reports_the_coverage_of_the_adapted_intervals(online_models, online_recording):
    from sklearn_gmoe.adaptation import AdaptiveIntervals, backtest

    X = online_recording[0].iloc[:120]
    estimator = online_models["gmoe"]
    adapter = AdaptiveIntervals(coverage=0.8, gamma=0.05)
    out = io.StringIO()
    summary = replay(estimator, X, rate=None, file=out, adapt=adapter)
    # every forecast whose truth is in the recording, all targets and steps, as backtest
    result = backtest(estimator, X, adapter=adapter)
    inside, static = [], []
    for k in range(1, estimator.horizon + 1):
        truth = result.truth[k:]
        inside.append((truth >= result.lower[:-k, k - 1]) & (truth <= result.upper[:-k, k - 1]))
        static.append((truth >= result.static_lower[:-k, k - 1])
                      & (truth <= result.static_upper[:-k, k - 1]))
    assert summary["coverage"] == 0.8
    assert summary["adapted_coverage"] == pytest.approx(np.concatenate(inside).mean(), abs=1e-12)
    assert summary["calibrated_coverage"] == pytest.approx(np.concatenate(static).mean(),
                                                           abs=1e-12)
    assert summary["adapted_coverage"] != summary["calibrated_coverage"]
    assert out.getvalue().splitlines()[-1] == (
        f"The adapted 80% intervals held {100 * summary['adapted_coverage']:.1f}% of the true "
        f"values (calibrated ones: {100 * summary['calibrated_coverage']:.1f}%)."
    )
    assert "adapted_coverage" not in replay(estimator, X.iloc[:10], rate=None, file=None)


def test_replay_reports_the_gains_of_the_adapted_forecasts(online_models, online_recording):
    from sklearn_gmoe.adaptation import AdaptiveForecast
    from sklearn_gmoe.online import OnlinePredictor

    X = online_recording[0].iloc[:120]
    estimator = online_models["gmoe"]
    adapter = AdaptiveForecast(prior=5.0)
    out = io.StringIO()
    summary = replay(estimator, X, rate=None, file=out, adapt_forecast=adapter)
    # the gains a predictor adapting the same way ends with, after the same frames
    online = OnlinePredictor(estimator, adapt_forecast=adapter)
    for t in range(len(X)):
        online.step(X.iloc[t])
    gain = np.median(online.forecast_adapter.gain_, axis=1)
    assert not np.allclose(gain, 1.0)  # the forecasts did adapt
    np.testing.assert_allclose(summary["forecast_gain"], gain, rtol=1e-12)
    assert out.getvalue().splitlines()[-1] == (
        f"The forecast changes from the last frame ended scaled by a median gain of "
        f"{gain[0]:.2f} at the first step and {gain[-1]:.2f} at the last (1: as the model "
        f"forecasts; below 1: toward zero velocity)."
    )
    assert "forecast_gain" not in replay(estimator, X.iloc[:10], rate=None, file=None)
