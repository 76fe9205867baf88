"""What a fitted model says, as tables people read: forecasts, training histories, results.

:func:`forecast` and :func:`forecast_table` give a model's action probabilities and motion
forecast of every frame (in the units of the frames); :func:`history_frame` the training
histories as one tidy table; :func:`format_table` the results of
:func:`~sklearn_gmoe.experiment.run_experiment` as text.
"""

import numpy as np
import pandas as pd
from sklearn.pipeline import Pipeline
from sklearn.utils import Bunch

from .metrics import MOTION_ERRORS
from .preprocessing import split_pipeline
from .uncertainty import half_width, has_spread
from .windows import horizon_steps

__all__ = ["forecast", "forecast_table", "format_table", "history_frame"]


# ---------------------------------------------------------------------------------- forecasts
def forecast(model, X, groups=None, steps=None, coverage=0.9):
    """Action probabilities and motion forecast of every frame, the motion in the units of ``X``,
    with its standard deviation and prediction interval when the model has them.

    Parameters
    ----------
    model : fitted estimator or Pipeline
        A Pipeline's steps before the estimator transform ``X`` first; the motion is in the
        units the estimator sees (those of ``X`` without such steps: N and N m for the wrenches,
        whatever the estimator's ``body_mass``).
    X : DataFrame or array-like of shape (n_frames, n_channels)
        Frames in time order.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame.
    steps : sequence of int or None, default=None
        Only these horizon steps (1 is the next frame); None: all.
    coverage : float, default=0.9
        Probability of the prediction interval.

    Returns
    -------
    result : Bunch
        ``proba`` (n_frames, horizon, n_classes): the action probabilities of the next
        ``horizon`` frames; ``motion`` (n_frames, horizon, n_targets): the forecast target
        channels; ``std``, ``lower`` and ``upper`` (same shape): its standard deviation and the
        bounds of its ``coverage`` interval (None for a model without uncertainty);
        ``classes`` and ``targets``: the names along the last axes. Row ``t`` is forecast from
        the window ending at frame ``t``.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.reporting import forecast
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> model = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz"], body_mass=79.0,
    ...                                 gate_hidden=(8,), expert_hidden=4, max_epochs=1,
    ...                                 random_state=0).fit(X, y)
    >>> result = forecast(model, X)
    >>> result.proba.shape[:2], result.motion.shape
    ((500, 5), (500, 5, 1))
    >>> bool(result.motion.mean() > 100)  # newtons, not body weights
    True
    """
    transformers, estimator = split_pipeline(model)
    Xt = X if transformers is None else transformers.transform(X)
    std = lower = upper = None
    step_index = horizon_steps(steps, estimator.horizon)
    if has_spread(estimator):
        motion, std = estimator.predict(Xt, groups=groups, steps=steps, return_std=True)
        half = half_width(std, coverage, estimator.interval_quantiles_, step_index)
        lower, upper = motion - half, motion + half
    else:
        motion = estimator.predict(Xt, groups=groups, steps=steps)
    proba = estimator.predict_action_proba(Xt, groups=groups)[:, step_index]
    return Bunch(
        proba=proba,
        motion=motion,
        std=std,
        lower=lower,
        upper=upper,
        classes=np.asarray(estimator.classes_),
        targets=np.asarray(estimator.target_names_),
        steps=step_index + 1,
    )


def forecast_table(model, X, groups=None, steps=None, std=False, start_time=None):
    """The forecast of every frame as a tidy table, one row per frame and horizon step.

    Parameters
    ----------
    model : fitted estimator or Pipeline
        See :func:`forecast`.
    X : DataFrame or array-like of shape (n_frames, n_channels)
        Frames in time order; the index of a DataFrame (seconds, as
        :func:`~sklearn_gmoe.datasets.load_recording` gives) is the time.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame.
    steps : sequence of int or None, default=None
        Only these horizon steps (1 is the next frame); None: all.
    std : bool, default=False
        Also a column ``<channel>_std`` per forecast channel: the forecast's standard deviation
        (a model with ``uncertainty``).
    start_time : float or None, default=None
        The time of the first frame in the clock of the log, e.g. ``X.attrs["start_time"]`` of
        :func:`~sklearn_gmoe.datasets.load_recording` (epoch seconds). Given, ``time`` is in
        that clock (the index plus ``start_time``) and a column ``elapsed_s`` after it keeps
        the index, the seconds from the first frame. None: ``time`` is the index.

    Returns
    -------
    table : DataFrame of n_frames * horizon rows (n_frames * len(steps))
        ``time``: the frame the forecast is made at (the window ends there; the first
        ``window - 1`` frames of a recording have a window padded with its first frame);
        with ``start_time``, ``elapsed_s``: the same in seconds from the first frame;
        ``step``: 1 to ``horizon``, the forecast frame is ``step`` frames later;
        ``action``: the most likely action at that step; ``probability``: its probability;
        then one column per forecast channel, in the units of ``X`` (rad, N, N m), and with
        ``std`` their standard deviations.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.reporting import forecast_table
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> model = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz"], gate_hidden=(8,),
    ...                                 expert_hidden=4, max_epochs=1, random_state=0).fit(X, y)
    >>> table = forecast_table(model, X)
    >>> table.shape
    (2500, 5)
    >>> list(table.columns)
    ['time', 'step', 'action', 'probability', 'l_shoe_fz']
    >>> list(forecast_table(model, X, steps=[1], start_time=1652278714.4).columns[:3])
    ['time', 'elapsed_s', 'step']
    """
    result = forecast(model, X, groups=groups, steps=steps)
    if std and result.std is None:
        raise ValueError("std=True needs a model with a forecast spread: a "
                         "GMoERegressorClassifier with uncertainty=True (the default).")
    n_frames, horizon, n_targets = result.motion.shape
    time_index = X.index.to_numpy() if isinstance(X, pd.DataFrame) else np.arange(n_frames)
    best = result.proba.argmax(-1)
    times = {"time": np.repeat(time_index, horizon)}
    if start_time is not None:
        times = {"time": times["time"] + float(start_time), "elapsed_s": times["time"]}
    table = pd.DataFrame(
        {
            **times,
            "step": np.tile(result.steps, n_frames),
            "action": result.classes[best].ravel(),
            "probability": np.take_along_axis(result.proba, best[..., None], -1).ravel(),
        }
    )
    parts = [table, pd.DataFrame(result.motion.reshape(-1, n_targets), columns=list(result.targets))]
    if std:
        parts.append(pd.DataFrame(result.std.reshape(-1, n_targets),
                                  columns=[f"{name}_std" for name in result.targets]))
    return pd.concat(parts, axis=1)


# ---------------------------------------------------------------------------------- histories
def _histories(history):
    """Normalize to {label: [list of per-epoch dicts, ...]}."""

    def one(item):
        if isinstance(item, Pipeline):
            item = split_pipeline(item, fitted=False)[1]
        item = getattr(item, "history_", item)
        if isinstance(item, list) and (not item or isinstance(item[0], dict)):
            return list(item)
        raise TypeError(
            f"expected a fitted estimator, a Pipeline ending in one or a skorch History, got "
            f"{type(item).__name__}"
        )

    def trials(item):
        if isinstance(item, (list, tuple)) and item and not isinstance(item[0], dict):
            return [one(i) for i in item]
        return [one(item)]

    if isinstance(history, dict):
        return {str(label): trials(item) for label, item in history.items()}
    return {"": trials(history)}


_HISTORY_KEYS = (
    "train_loss", "valid_loss", "train_action_loss", "valid_action_loss",
    *(f"{part}_motion_{error}" for error in MOTION_ERRORS.values() for part in ("train", "valid")),
    "train_accuracy", "valid_accuracy", "train_mae", "valid_mae", "event_lr", "dur",
)


def history_frame(history):
    """Training histories as a tidy table: one row per model, trial and epoch.

    Parameters
    ----------
    history : estimator, Pipeline, skorch History, list of them, or dict
        One fit; a list of fits (trials); or ``{model name: one or a list}``. A DataFrame
        returned by this function passes through.

    Returns
    -------
    frame : DataFrame
        ``model``, ``trial`` (0, 1, ...), ``epoch`` (1, 2, ...) and the per-epoch values of
        ``history_``: ``train_loss``, ``valid_loss``, ``train_action_loss``, ... ``dur``.

    Examples
    --------
    >>> from sklearn_gmoe.reporting import history_frame
    >>> fake = [{"epoch": 1, "train_loss": 1.0}, {"epoch": 2, "train_loss": 0.5}]
    >>> history_frame({"GMoE": fake})[["model", "trial", "epoch", "train_loss"]]
      model  trial  epoch  train_loss
    0  GMoE      0      1         1.0
    1  GMoE      0      2         0.5
    """
    if isinstance(history, pd.DataFrame):
        return history
    rows = []
    for label, trials in _histories(history).items():
        for trial, epochs in enumerate(trials):
            for number, row in enumerate(epochs, start=1):
                values = {key: row[key] for key in _HISTORY_KEYS if key in row}
                rows.append({"model": label, "trial": trial, "epoch": number, **values})
    return pd.DataFrame(rows, columns=["model", "trial", "epoch", *_HISTORY_KEYS]).dropna(
        axis=1, how="all"
    )


# ---------------------------------------------------------------------------------- results
def _cell(mean, std, digits=3):
    if mean is None or not np.isfinite(mean):
        return "—"
    if std is None or not np.isfinite(std):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _count(n):
    if n is None or not np.isfinite(n):
        return "—"
    if n >= 1e6:
        return f"{n / 1e6:.2f} M"
    if n >= 1e3:
        return f"{n / 1e3:.1f} k"
    return str(int(n))


def _epochs(epochs, cap):
    if not np.isfinite(epochs):
        return "—"
    return f"{epochs:.1f}" + (f" / {cap:.0f}" if np.isfinite(cap) else "")


def format_table(table):
    """The results table as text, ``mean ± std`` and ``—`` where a metric does not apply.

    Parameters
    ----------
    table : DataFrame
        ``result.table`` of :func:`run_experiment`.

    Returns
    -------
    text : str

    Examples
    --------
    >>> from sklearn_gmoe.experiment import PAPER_TABLE
    >>> from sklearn_gmoe.reporting import format_table
    >>> print(format_table(PAPER_TABLE))
    model     total loss       accuracy            MAE  parameters
    --------------------------------------------------------------
    GMoE   2.150 ± 0.320  0.780 ± 0.020  0.480 ± 0.020      2.21 M
    LSTM   2.740 ± 0.420  0.720 ± 0.050  0.520 ± 0.020      5.35 M
    """

    def get(row, key):
        value = row.get(key, np.nan)
        return np.nan if value is None else float(value)

    columns = {
        "model": lambda name, row: str(name),
        "total loss": lambda name, row: _cell(get(row, "total_loss"), get(row, "total_loss_std")),
        "accuracy": lambda name, row: _cell(get(row, "accuracy"), get(row, "accuracy_std")),
        "MAE": lambda name, row: _cell(get(row, "mae"), get(row, "mae_std")),
        "parameters": lambda name, row: _count(get(row, "parameters")),
    }
    if "fit_time_s" in table:
        columns["fit time (s)"] = lambda name, row: _cell(
            get(row, "fit_time_s"), get(row, "fit_time_std"), digits=0)
    if "epochs" in table:
        columns["epochs"] = lambda name, row: _epochs(get(row, "epochs"), get(row, "max_epochs"))
    header = list(columns)
    lines = [[cell(name, row) for cell in columns.values()] for name, row in table.iterrows()]
    widths = [max(len(r[i]) for r in [header, *lines]) for i in range(len(header))]

    def fmt(cells):  # model names left-aligned, numbers right-aligned
        return "  ".join(cell.ljust(w) if i == 0 else cell.rjust(w)
                         for i, (cell, w) in enumerate(zip(cells, widths)))

    return "\n".join([fmt(header), "-" * len(fmt(header)), *map(fmt, lines)])
