"""Replay of a logged recording through the online predictor, as the paper's online pipeline
streamed the sensor data: live predictions printed at the frame rate and the latency of each
step."""

import sys
import time

import numpy as np
import pandas as pd

from .online import OnlinePredictor
from .validation import DEFAULT_FRAME_RATE, check_labels

__all__ = ["replay"]


def replay(estimator, X, y=None, *, rate="model", file=sys.stdout, every=5.0, hold=3, adapt=False,
           adapt_forecast=False):
    """Stream a logged recording frame by frame through an :class:`OnlinePredictor`.

    As the paper's online pipeline streamed the sensor data to the network, the frames of ``X``
    are stepped one at a time, at ``rate`` frames per second, and the live prediction is
    printed: the time, the most likely next action and its probability, the label measured at
    the next frame (when ``y`` is given) and the time the step took. So that the terminal stays
    readable a line is printed when the predicted action changes (and has held for ``hold``
    frames), and every ``every`` seconds; a summary of the latencies ends the output, and with
    ``adapt`` the coverage of the adapted prediction intervals, with ``adapt_forecast`` the gains
    the forecasts' changes ended with.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier, Pipeline or OnlinePredictor
        A fitted model (see :class:`OnlinePredictor`), or a predictor, which is reset first.
    X : DataFrame or array-like of shape (n_frames, n_channels)
        The recording, frames in time order, in the units the model was fitted on. A numeric
        index of a DataFrame (as :func:`~sklearn_gmoe.datasets.load_recording` gives, seconds
        from the start) gives the printed times.
    y : array-like of shape (n_frames,), default=None
        Measured action label of each frame, printed beside the prediction and scored.
    rate : float, "model" or None, default="model"
        Frames per second, as the sensors stream them. "model": the rate the model was trained
        at (its ``frame_rate_``; 25 Hz, the paper's, for a model saved without it). None or 0
        steps as fast as possible.
    file : file-like or None, default=sys.stdout
        Where to print; None prints nothing.
    every : float, default=5.0
        Seconds of recording between periodic lines (frames at ``rate``, or the model's
        ``frame_rate_``, without a time index).
    hold : int, default=3
        Frames a new predicted action must hold before its line is printed, so that a
        prediction flickering between two actions does not flood the output.
    adapt : bool or AdaptiveIntervals, default=False
        Adapt the prediction intervals online (``OnlinePredictor(estimator, adapt=adapt)``);
        a predictor given as ``estimator`` keeps its own ``adapt``.
    adapt_forecast : bool or AdaptiveForecast, default=False
        Adapt the forecasts online (``OnlinePredictor(estimator, adapt_forecast=...)``); a
        predictor given as ``estimator`` keeps its own.

    Returns
    -------
    summary : dict
        ``steps`` (frames stepped), ``median_ms``, ``p99_ms`` and ``max_ms`` (latency of a
        step), ``budget_ms`` (``1000 / rate``, None without a rate), ``late`` (steps that took
        longer than the budget) and, with ``y``, ``next_action_accuracy`` (share of frames
        whose predicted next action is the label measured at the next frame); with an
        adapting predictor, ``adapted_coverage`` and ``calibrated_coverage``: the share of the
        true values (all targets and horizon steps of the forecasts whose truth arrived) inside
        the adapted intervals and inside the calibrated ones of the same coverage, and
        ``coverage``, the adaptation's target; with a predictor that adapts its forecasts,
        ``forecast_gain``, the median over the targets of each horizon step's gain at the end
        (``(horizon,)``; below 1 where the forecast changes were shrunk toward zero velocity).

    See Also
    --------
    OnlinePredictor : The frame-by-frame predictor replay drives.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.replay import replay
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz"], gate_hidden=(32,),
    ...                               expert_hidden=8, max_epochs=1, random_state=0).fit(X, y)
    >>> summary = replay(est, X, y, rate=None, file=None)
    >>> summary["steps"]
    500
    """
    if isinstance(estimator, OnlinePredictor):
        predictor = estimator
    else:
        predictor = OnlinePredictor(estimator, adapt=adapt, adapt_forecast=adapt_forecast)
    predictor.reset()
    frames, times = _replay_frames(predictor, X)
    n_frames = len(frames)
    labels = None
    if y is not None:
        labels = check_labels(y, n_frames)
    trained = getattr(predictor.net, "frame_rate_", DEFAULT_FRAME_RATE)
    if isinstance(rate, str):
        if rate != "model":
            raise ValueError(f"rate must be a number of frames per second, 'model' or None; "
                             f"got {rate!r}")
        rate = trained
    fs = rate if rate else trained
    if times is None:
        times = np.arange(n_frames) / fs
    budget = 1000.0 / rate if rate else None
    out = _Printer(file)
    what = type(predictor.net).__name__
    pace = f"{rate:g} frames/s ({budget:.0f} ms a frame)" if rate else "full speed"
    out(f"Replaying {n_frames} frames ({times[-1] - times[0]:.1f} s) through {what}, at {pace}.")
    out(
        f"A line when the predicted next action changes (*), and every {every:g} s."
        + (" 'measured' is the label of the next frame." if labels is not None else "")
    )
    out(
        f"{'time [s]':>9}  {'next action':<14}{'prob':>6}"
        + (f"  {'measured':<14}" if labels is not None else "  ")
        + f"{'step [ms]':>9}"
    )
    latencies = np.empty(n_frames)
    hits = 0
    shown, candidate, streak, next_line = None, None, 0, times[0]
    start = time.perf_counter()
    for t in range(n_frames):
        if rate:
            delay = start + t / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        tic = time.perf_counter()
        try:
            forecast = predictor.step(frames[t])
        except ValueError as error:
            raise ValueError(f"Frame {t} (time {times[t]:.2f} s): {error}") from None
        latencies[t] = (time.perf_counter() - tic) * 1e3
        action = forecast.next_action
        measured = labels[t + 1] if labels is not None and t + 1 < n_frames else None
        hits += measured is not None and action == measured
        streak = streak + 1 if action == candidate else 1
        candidate = action
        changed = action != shown and streak >= hold
        if changed or times[t] >= next_line or t == n_frames - 1:
            proba = forecast.action_proba[0, forecast.classes == action][0]
            out(
                f"{times[t]:9.2f}  {str(action):<14}{proba:6.2f}"
                + (f"  {'' if measured is None else str(measured):<14}" if labels is not None
                   else "  ")
                + f"{latencies[t]:9.2f}"
                + ("  *" if changed and shown is not None else "")
            )
            shown = action
            while next_line <= times[t]:
                next_line += every
    summary = {
        "steps": n_frames,
        "median_ms": float(np.median(latencies)),
        "p99_ms": float(np.percentile(latencies, 99)),
        "max_ms": float(latencies.max()),
        "budget_ms": budget,
        "late": int((latencies > budget).sum()) if budget else 0,
    }
    if labels is not None and n_frames > 1:
        summary["next_action_accuracy"] = hits / (n_frames - 1)
    adapter = predictor.adapter
    if adapter is not None and adapter.n_scored_.sum():
        values = adapter.n_scored_.sum() * adapter.n_targets_
        summary["coverage"] = adapter.coverage
        summary["adapted_coverage"] = float(adapter.n_covered_.sum() / values)
        summary["calibrated_coverage"] = float(adapter.n_covered_static_.sum() / values)
    if predictor.forecast_adapter is not None:
        summary["forecast_gain"] = np.median(predictor.forecast_adapter.gain_, axis=1)
    line = (
        f"{n_frames} steps: median {summary['median_ms']:.2f} ms, p99 {summary['p99_ms']:.2f} ms, "
        f"max {summary['max_ms']:.2f} ms a step"
    )
    if budget:
        line += (
            f" ({100 * summary['median_ms'] / budget:.1f}% of the {budget:.0f} ms budget, "
            f"{summary['late']} over it)"
        )
    out(line + ".")
    if "next_action_accuracy" in summary:
        out(
            f"The predicted next action was the measured one at "
            f"{100 * summary['next_action_accuracy']:.1f}% of the frames."
        )
    if "adapted_coverage" in summary:
        out(
            f"The adapted {100 * summary['coverage']:g}% intervals held "
            f"{100 * summary['adapted_coverage']:.1f}% of the true values (calibrated ones: "
            f"{100 * summary['calibrated_coverage']:.1f}%)."
        )
    if "forecast_gain" in summary:
        gain = summary["forecast_gain"]
        out(
            f"The forecast changes from the last frame ended scaled by a median gain of "
            f"{gain[0]:.2f} at the first step and {gain[-1]:.2f} at the last (1: as the model "
            f"forecasts; below 1: toward zero velocity)."
        )
    return summary


class _Printer:
    """Print lines to ``file`` as they come (flushed), or nowhere when ``file`` is None."""

    def __init__(self, file):
        self.file = file

    def __call__(self, line):
        if self.file is not None:
            print(line, file=self.file, flush=True)


def _replay_frames(predictor, X):
    """Rows of ``X`` as float64 arrays in the predictor's channel order, and their times."""
    times = None
    if isinstance(X, pd.DataFrame):
        index = X.index
        if pd.api.types.is_numeric_dtype(index) and not isinstance(index, pd.RangeIndex):
            times = index.to_numpy(dtype=np.float64)
        if predictor.channels is not None:
            missing = [name for name in predictor.channels if name not in X.columns]
            if missing:
                raise ValueError(
                    f"X lacks {len(missing)} of the model's channels: {missing[:5]}."
                )
            X = X[list(predictor.channels)]
        values = X.to_numpy()
    else:
        values = np.asarray(X)
    if values.ndim != 2 or len(values) == 0:
        raise ValueError(
            f"X must be frames, shape (n_frames, n_channels) with at least one frame; got shape "
            f"{values.shape}."
        )
    return values, times
