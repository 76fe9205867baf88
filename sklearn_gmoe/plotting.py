"""Figures of the paper: training curves (Fig. 4), forecast snapshots (Fig. 5), look-ahead curves.

matplotlib is imported when a function is called (``pip install sklearn-gmoe[plots]``). Each
function returns a :class:`matplotlib.figure.Figure`; save it with ``fig.savefig(path)``.
"""

import numpy as np
import pandas as pd

from .channels import ANGLES, LEFT_SHOE_VERTICAL_FORCE, RIGHT_KNEE_FLEXION, VELOCITIES, WRENCHES
from .preprocessing import split_pipeline
from .validation import DEFAULT_FRAME_RATE, recordings_frame_rate

__all__ = ["action_colors", "plot_history", "plot_horizon", "plot_snapshot"]

#: The paper's colors of its four actions (Fig. 5): none black, rotating blue, standing red,
#: walking green.
PAPER_COLORS = {"none": "black", "rotating": "tab:blue", "standing": "tab:red",
                "walking": "tab:green"}

#: Color of the forecast marks, used by no action.
FORECAST_COLOR = "tab:purple"

#: Colors of the other actions, in order of use: every two of them, of the paper's colors and
#: the forecast color are at least 30 apart in CIE76 delta-E (the lifting logs' 12 actions drew
#: gold and olive, 26 apart, which were hard to tell apart), and none is pale on white.
_OTHER_COLORS = ("tab:orange", "tab:cyan", "tab:olive", "tab:brown", "blue", "deeppink",
                 "darkolivegreen", "burlywood", "indigo", "darkgoldenrod", "darkslategray",
                 "fuchsia", "blueviolet", "palevioletred", "darkseagreen")


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError(
            "plotting needs matplotlib: pip install 'sklearn-gmoe[plots]' (or pip install "
            "matplotlib)"
        ) from None
    return plt


def action_colors(classes):
    """A color per action, the paper's for its four actions and distinct ones for others.

    Up to 15 other actions get colors that are clearly apart (and apart from the paper's and
    the forecast marks' purple); more actions repeat them.

    Parameters
    ----------
    classes : sequence of str
        Action labels (e.g. ``estimator.classes_``).

    Returns
    -------
    colors : dict
        ``{label: matplotlib color}``; the same label always gets the same color for the
        same ``classes``.

    Examples
    --------
    >>> from sklearn_gmoe.plotting import action_colors
    >>> action_colors(["none", "rotating", "standing", "walking"])["walking"]
    'tab:green'
    """
    colors, others = {}, iter(_OTHER_COLORS * (1 + len(classes) // len(_OTHER_COLORS)))
    for label in classes:
        key = str(label).lower()
        colors[label] = PAPER_COLORS.get(key) or next(others)
    return colors


# ---------------------------------------------------------------------------------- Fig. 4
_HISTORY_PANELS = (
    ("loss", "total loss  b1 L1 + b2 L2"),
    ("action_loss", "action loss L1 (cross-entropy)"),
    ("motion", None),  # the motion loss L2, titled by the error each model trained on
    ("accuracy", "action accuracy"),
    ("mae", "motion MAE (training units)"),
)

#: The error of each motion loss that ``history_`` records (``train_motion_<error>``).
MOTION_ERROR_NAMES = {"mae": "absolute error (MAE)", "mse": "squared error (MSE)", "huber": "Huber"}


def _motion_columns(rows):
    """``{error: (train column, valid column)}`` of the motion losses in a model's history
    rows (``train_motion_mae``, ...)."""
    errors = [c[len("train_motion_"):] for c in rows if c.startswith("train_motion_")
              and not rows[c].isna().all()]
    return {error: (f"train_motion_{error}", f"valid_motion_{error}") for error in errors}


def _motion_title(errors):
    """The motion panel's title from ``{model: [errors]}``: the error if all models share it,
    else the models of each error ("MAE: GMoE · MSE: GMoE (paper), LSTM")."""
    named = {model: ", ".join(found) for model, found in errors.items() if found}
    if len(set(named.values())) == 1:
        error = next(iter(named.values()))
        return f"motion loss L2: {MOTION_ERROR_NAMES.get(error, error)} (training units)"
    title = "motion loss L2 (training loss, training units)"
    by_error = {}
    for model, error in named.items():
        by_error.setdefault(error, []).append(model)
    return title + ("\n" + " · ".join(f"{error.upper() if error != 'huber' else 'Huber'}: "
                                        f"{', '.join(filter(None, models))}"
                                        for error, models in by_error.items()) if by_error else "")


def _band(ax, x, frame, color, style, label):
    """Mean line and a ± std band over trials (rows: trials, columns: x)."""
    mean = frame.mean(axis=0).to_numpy(dtype=float)
    line = ax.plot(x, mean, style, color=color, label=label)[0]
    if len(frame) > 1:
        std = frame.std(axis=0, ddof=0).to_numpy(dtype=float)
        ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.2, linewidth=0)
    return line


def plot_history(history, *, title=None):
    """Training and validation curves over the epochs, as the paper's Fig. 4.

    Five panels: the total loss, the action loss and the motion loss (left, Fig. 4a); the
    action accuracy and the motion MAE (right, Fig. 4b). Training is drawn solid, validation
    dashed; with several trials, the line is the mean and the band ± one standard deviation
    over the trials that reached that epoch.

    The losses are those the models trained on, as ``history_`` names them: the motion loss
    panel draws ``train_motion_mae`` for the default GMoE (``motion_loss="l1"``),
    ``train_motion_mse`` for the paper's networks, and says which in its title (``evaluate``'s
    ``mse`` is the squared error whatever the training error).

    Parameters
    ----------
    history : estimator, Pipeline, skorch History, list of them, dict, or DataFrame
        A fitted :class:`~sklearn_gmoe.GMoERegressorClassifier` or
        :class:`~sklearn_gmoe.LSTMRegressorClassifier` (or a Pipeline ending in one, or its
        ``history_``); a list of them (trials); ``{model name: one or a list}`` to compare
        models; or the ``history`` DataFrame of :func:`~sklearn_gmoe.experiment.run_experiment`.
    title : str, default=None
        Title of the figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
        Its first five axes are the panels, in the order above; the legend, below them, is
        ``fig.legends[0]``.

    Examples
    --------
    >>> from sklearn_gmoe.plotting import plot_history
    >>> fake = [{"train_loss": 1.0 / e, "valid_loss": 1.2 / e, "train_accuracy": 0.5}
    ...         for e in (1, 2, 3)]
    >>> fig = plot_history({"GMoE": [fake, fake]})
    >>> [ax.get_title() for ax in fig.axes][:2]
    ['total loss  b1 L1 + b2 L2', 'action loss L1 (cross-entropy)']
    """
    from .reporting import history_frame

    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    frame = history_frame(history)
    if frame.empty:
        raise ValueError("the history is empty: was the estimator fitted?")
    fig = plt.figure(figsize=(11, 8), layout="constrained")
    grid = fig.add_gridspec(6, 2)
    axes = [fig.add_subplot(grid[0:2, 0]), fig.add_subplot(grid[2:4, 0]),
            fig.add_subplot(grid[4:6, 0]), fig.add_subplot(grid[0:3, 1]),
            fig.add_subplot(grid[3:6, 1])]
    models = list(dict.fromkeys(frame["model"]))
    for ax, (key, name) in zip(axes, _HISTORY_PANELS):
        errors = {}
        for m, model in enumerate(models):
            rows = frame[frame["model"] == model]
            columns = {"": (f"train_{key}", f"valid_{key}")}
            if key == "motion":
                columns = _motion_columns(rows)
                errors[model] = list(columns)
            for error, pair in columns.items():
                for column, prefix, style in zip(pair, ("training", "validation"), ("-", "--")):
                    if column not in rows or rows[column].isna().all():
                        continue
                    wide = rows.pivot(index="trial", columns="epoch", values=column)
                    label = " ".join(filter(None, [model, prefix]))
                    _band(ax, wide.columns.to_numpy(), wide, f"C{m}", style, label)
        if name is None:
            name = _motion_title(errors)
        ax.set_title(name)
        ax.set_xlabel("epoch")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    # below the panels, where it hides no curve (inside the first one, it covered the first
    # epochs); one column per model, training above validation
    handles = {line.get_label(): line for ax in axes for line in ax.get_lines()}
    if handles:
        fig.legend(handles.values(), handles.keys(), loc="outside lower center",
                   ncols=len(models), fontsize="small")
    n_trials = frame.groupby("model")["trial"].nunique().max()
    if title is None and n_trials > 1:
        title = f"Training (solid) and validation (dashed): mean ± std over {n_trials} trials"
    if title:
        fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------------------- look-ahead
def _per_step_frame(per_step, fs):
    """``plot_horizon``'s input as the ``per_step`` table of ``run_experiment``."""
    if isinstance(fs, bool) or not isinstance(fs, (int, float, np.number)) or not 0 < fs < np.inf:
        raise ValueError(f"fs must be the frame rate in Hz, a positive number; got {fs!r}")
    if isinstance(per_step, pd.DataFrame):
        frame = per_step
        if "lookahead_s" not in frame and "step" in frame:
            frame = frame.assign(lookahead_s=frame["step"] / fs)
        frame = frame if "trial" in frame else frame.assign(trial=0)
        missing = [c for c in ("model", "lookahead_s", "accuracy", "mae") if c not in frame]
        if missing:
            raise ValueError(f"per_step has no column(s) {missing}: expected the per_step table of "
                             f"run_experiment (model, trial, lookahead_s or step, accuracy, mae)")
        return frame
    if not isinstance(per_step, dict) or not per_step:
        raise TypeError(
            f"per_step must be the per_step DataFrame of run_experiment, what "
            f"evaluate(per_step=True) returns (a dict of per-step arrays), or a dict of those "
            f"by model name; got {type(per_step).__name__}"
        )
    if any(isinstance(v, dict) or (isinstance(v, (list, tuple)) and v
                                   and all(isinstance(trial, dict) for trial in v))
           for v in per_step.values()):
        models = per_step  # {model name: metrics, or a list of them (trials)}
    else:
        models = {"": per_step}  # one model's metrics
    frames = []
    for name, trials in models.items():
        trials = [trials] if isinstance(trials, dict) else trials
        if not (isinstance(trials, (list, tuple)) and trials
                and all(isinstance(metrics, dict) for metrics in trials)):
            raise TypeError(f"per_step[{name!r}] must be what evaluate(per_step=True) returns, "
                            f"a dict of per-step arrays, or a list of them (trials); got "
                            f"{type(trials).__name__}")
        for trial, metrics in enumerate(trials):
            frames.append(_metrics_frame(name, trial, metrics, fs))
    return pd.concat(frames, ignore_index=True)


def _metrics_frame(name, trial, metrics, fs):
    present = [m for m in ("accuracy", "mae") if m in metrics]
    if not present:
        raise ValueError(f"the per-step metrics{f' of {name!r}' if name else ''} have neither "
                         f"'accuracy' nor 'mae' (keys {sorted(metrics)[:8]}): pass what "
                         f"evaluate(per_step=True) returns")
    columns = {m: np.asarray(metrics[m], dtype=float) for m in present}
    shapes = {m: v.shape for m, v in columns.items()}
    if any(len(shape) != 1 for shape in shapes.values()) or len(set(shapes.values())) > 1:
        raise ValueError(f"the per-step metrics{f' of {name!r}' if name else ''} must be arrays "
                         f"of shape (horizon,), one value per step (evaluate(per_step=True)); "
                         f"got shapes {shapes}")
    horizon = next(iter(shapes.values()))[0]
    steps = np.arange(1, horizon + 1)
    return pd.DataFrame({"model": name, "kind": "network", "trial": trial, "step": steps,
                         "lookahead_s": steps / fs, "accuracy": columns.get("accuracy", np.nan),
                         "mae": columns.get("mae", np.nan)})


def plot_horizon(per_step, *, fs=DEFAULT_FRAME_RATE, title=None):
    """Action accuracy and motion MAE against the look-ahead, one line per model.

    Parameters
    ----------
    per_step : DataFrame or dict
        One of:

        - the ``per_step`` table of :func:`~sklearn_gmoe.experiment.run_experiment` (columns
          ``model``, ``trial``, ``lookahead_s``, ``accuracy``, ``mae``, optionally ``kind``;
          ``step`` instead of ``lookahead_s`` is read at ``fs``). Networks are drawn solid,
          with a ± std band over trials; rows of ``kind`` "reference" dashed;
        - what :meth:`~sklearn_gmoe.GMoERegressorClassifier.evaluate` (or
          :func:`~sklearn_gmoe.metrics.evaluate`) returns with ``per_step=True``: a dict of
          arrays of shape (horizon,), ``accuracy`` and ``mae`` among them; one line, no legend;
        - a dict of those by model name, ``{"GMoE": metrics, "LSTM": metrics}``, or by model
          name a list of them (trials: mean and ± std band).
    fs : float, default=25.0
        The frame rate in Hz, turning horizon step ``k`` into the look-ahead ``k / fs`` s, for
        the dicts of ``evaluate`` and a table with ``step`` only.
    title : str, default=None
        Title of the figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
        Two axes: accuracy, then MAE. A model without a metric (e.g. the accuracy of a
        motion-only reference) has no line there.

    Raises
    ------
    TypeError
        If ``per_step`` is none of the above.
    ValueError
        If a table misses columns, or the metrics have neither ``accuracy`` nor ``mae`` or are
        not arrays of one value per step.

    Examples
    --------
    >>> import numpy as np
    >>> import pandas as pd
    >>> from sklearn_gmoe.plotting import plot_horizon
    >>> per_step = pd.DataFrame({"model": "GMoE", "trial": 0, "lookahead_s": [0.04, 0.08],
    ...                          "accuracy": [0.9, 0.8], "mae": [0.3, 0.4]})
    >>> fig = plot_horizon(per_step)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['action accuracy', 'motion MAE (SDs of the fit frames)']
    >>> metrics = {"accuracy": np.array([0.9, 0.8]), "mae": np.array([0.3, 0.4])}
    >>> fig = plot_horizon(metrics)  # as est.evaluate(X, y, per_step=True) returns them
    >>> fig.axes[1].get_lines()[0].get_xdata().tolist()
    [0.04, 0.08]
    """
    plt = _pyplot()
    per_step = _per_step_frame(per_step, fs)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    models = list(dict.fromkeys(per_step["model"]))
    for m, model in enumerate(models):
        rows = per_step[per_step["model"] == model]
        reference = "kind" in rows and (rows["kind"] == "reference").all()
        for ax, metric in zip(axes, ("accuracy", "mae")):
            if rows[metric].isna().all():
                continue
            wide = rows.pivot(index="trial", columns="lookahead_s", values=metric)
            _band(ax, wide.columns.to_numpy(), wide, f"C{m}", "--" if reference else "-o",
                  model)
    for ax, label in zip(axes, ("action accuracy", "motion MAE (SDs of the fit frames)")):
        ax.set_xlabel("look-ahead (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        for line in ax.get_lines():
            line.set_markersize(3)
    axes[0].set_title("Action accuracy at each step of the horizon")
    axes[1].set_title("Motion MAE at each step of the horizon")
    handles = {line.get_label(): line for ax in axes for line in ax.get_lines()
               if not line.get_label().startswith("_")}  # an unnamed model: "_child0"
    if handles:
        fig.legend(handles.values(), handles.keys(), loc="outside right center", fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------------------- Fig. 5
def _unit(channel):
    """Factor to plotting units and the unit's name, from the channel's kind."""
    if channel in ANGLES:
        return np.degrees(1.0), "deg"
    if channel in VELOCITIES:
        return np.degrees(1.0), "deg/s"
    if channel in WRENCHES:
        return 1.0, "N" if channel[-2] == "f" else "N m"
    return 1.0, ""


def _describe(channel):
    names = {RIGHT_KNEE_FLEXION: "right knee flexion",
             LEFT_SHOE_VERTICAL_FORCE: "left shoe vertical force"}
    return names.get(channel, channel)


def _transitions(labels):
    return np.flatnonzero(labels[1:] != labels[:-1]) + 1


def _auto_instants(times, labels, n_instants, past, ahead, fs):
    """Instants around the first label change with room for ``past`` before and the horizon."""
    changes = _transitions(labels)
    margin = int(np.ceil((past + 1.0) * fs))
    ok = [i for i in changes if margin <= i < len(times) - margin - int(np.ceil(ahead * fs))]
    centre = ok[0] if ok else len(times) // 2
    offsets = np.linspace(-1.0, 1.0, n_instants) if n_instants > 1 else np.zeros(1)
    return times[centre] + offsets


def plot_snapshot(model, X, y=None, *, groups=None, instants=None, n_instants=4,
                  channels=(RIGHT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE), past=2.0, title=None):
    """Snapshots of the forecast at a few instants, as the paper's Fig. 5.

    One column per instant ``t``. Top row: the action probabilities; solid lines are the
    probabilities of the next action estimated at each frame up to ``t``, circles the
    probabilities forecast at ``t`` over the horizon; a colored strip at the top shows the
    measured (annotated) action, when ``y`` is given. Next rows: each channel (by default the
    right knee flexion angle in degrees and the left shoe vertical force in N), measured as a
    black line, and the forecast made at ``t`` over the horizon as circles.

    Parameters
    ----------
    model : fitted estimator or Pipeline
        As :func:`~sklearn_gmoe.reporting.forecast` takes it.
    X : DataFrame of shape (n_frames, n_channels)
        Frames in time order; its index is the time in seconds (as the loaders give), or the
        frame number otherwise (a ``RangeIndex`` or integers: frames at the model's
        ``frame_rate_``, 25 Hz for a model saved without it).
    y : array-like of shape (n_frames,), default=None
        Measured actions. Without it, the instants are chosen around a change of the predicted
        next action.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame.
    instants : sequence of float, default=None
        Times of the snapshots (the nearest frame is used). None: ``n_instants`` instants from
        1 s before to 1 s after the first change of action with enough frames around it.
    n_instants : int, default=4
        Number of snapshots when ``instants`` is None.
    channels : sequence of str, default=(RIGHT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE)
        Forecast channels to draw, one row each; angles are drawn in degrees.
    past : float, default=2.0
        Seconds of history drawn before each instant.
    title : str, default=None
        Title of the figure; None describes the marks.

    Returns
    -------
    fig : matplotlib.figure.Figure
        Axes row by row: ``1 + len(channels)`` rows of ``len(instants)`` columns.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.plotting import plot_snapshot
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> model = GMoERegressorClassifier(horizon=5, targets=["jRightKnee_roty_val", "l_shoe_fz"],
    ...                                 gate_hidden=(8,), expert_hidden=4, max_epochs=1,
    ...                                 random_state=0).fit(X, y)
    >>> fig = plot_snapshot(model, X, y, n_instants=3)
    >>> len(fig.axes)
    9
    """
    from .reporting import forecast

    plt = _pyplot()
    if not isinstance(X, pd.DataFrame):
        raise TypeError("X must be a DataFrame with the channel names (as the loaders give)")
    result = forecast(model, X, groups=groups)
    targets = list(result.targets)
    missing = [c for c in channels if c not in targets]
    if missing:
        raise ValueError(f"the model does not forecast {missing}; it forecasts {targets[:5]}...")
    missing = [c for c in channels if c not in X.columns]
    if missing:
        raise ValueError(f"X has no channel {missing}")
    net = split_pipeline(model)[1]
    indexed = recordings_frame_rate(X)  # None: frame numbers, at the model's rate
    fs = indexed if indexed is not None else getattr(net, "frame_rate_", DEFAULT_FRAME_RATE)
    if indexed is None:
        times = np.arange(len(X)) / fs
    elif isinstance(X.index, (pd.DatetimeIndex, pd.TimedeltaIndex)):
        times = np.asarray((X.index - X.index[0]) / pd.Timedelta(seconds=1), dtype=float)
    else:
        times = X.index.to_numpy(dtype=float)
    horizon = result.proba.shape[1]
    ahead = horizon / fs
    labels = None if y is None else np.asarray(y)
    if instants is None:
        basis = labels if labels is not None else result.classes[result.proba[:, 0].argmax(-1)]
        instants = _auto_instants(times, basis, n_instants, past, ahead, fs)
    instants = np.atleast_1d(np.asarray(instants, dtype=float))
    colors = action_colors(result.classes)

    rows = 1 + len(channels)
    fig, axes = plt.subplots(rows, len(instants), figsize=(3.2 * len(instants) + 1.5, 2.6 * rows),
                             sharey="row", squeeze=False, layout="constrained")
    for col, instant in enumerate(instants):
        t = int(np.argmin(np.abs(times - instant)))
        lo = max(0, t - int(round(past * fs)))
        hi = min(len(times), t + horizon + 1)
        span, future = times[lo:t + 1], times[t] + np.arange(1, horizon + 1) / fs
        ax = axes[0, col]
        for c, label in enumerate(result.classes):
            # P(a_{s+1}) estimated at frame s, drawn at the frame it is about
            ax.plot(span + 1 / fs, result.proba[lo:t + 1, 0, c], "-", color=colors[label],
                    label=str(label))
            ax.plot(future, result.proba[t, :, c], "o", color=colors[label], markersize=3.5,
                    markerfacecolor="none")
        if labels is not None:  # the annotated action, a strip above the probabilities
            for s in range(lo, hi):
                ax.broken_barh([(times[s] - 0.5 / fs, 1.0 / fs)], (1.06, 0.06),
                               color=colors.get(labels[s], "lightgray"), linewidth=0)
        ax.set_ylim(-0.03, 1.15)
        ax.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
        ax.set_title(f"t = {times[t]:.1f} s")
        for r, channel in enumerate(channels, start=1):
            factor, unit = _unit(channel)
            ax = axes[r, col]
            ax.plot(times[lo:hi], X[channel].to_numpy()[lo:hi] * factor, "-", color="black",
                    label="measured")
            k = targets.index(channel)
            if result.lower is not None:  # the 90 % prediction interval
                ax.fill_between(future, result.lower[t, :, k] * factor,
                                result.upper[t, :, k] * factor, color=FORECAST_COLOR, alpha=0.2,
                                linewidth=0)
            ax.plot(future, result.motion[t, :, k] * factor, "o", color=FORECAST_COLOR,
                    markersize=3.5, markerfacecolor="none", label="forecast at t")
        for r in range(rows):
            axes[r, col].axvline(times[t], color="gray", linestyle=":", linewidth=1)
            axes[r, col].grid(alpha=0.3)
        axes[-1, col].set_xlabel("time (s)")
    axes[0, 0].set_ylabel("action probability")
    for r, channel in enumerate(channels, start=1):
        axes[r, 0].set_ylabel(f"{_describe(channel)} ({_unit(channel)[1]})".replace(" ()", ""))
    handles = [plt.Line2D([], [], color=colors[c], label=str(c)) for c in result.classes]
    handles += [plt.Line2D([], [], color="gray", marker="o", linestyle="none",
                           markerfacecolor="none", label="action forecast at t"),
                plt.Line2D([], [], color=FORECAST_COLOR, marker="o", linestyle="none",
                           markerfacecolor="none", label="channel forecast at t"),
                plt.Line2D([], [], color="black", label="measured")]
    if result.lower is not None:
        handles.append(plt.matplotlib.patches.Patch(color=FORECAST_COLOR, alpha=0.2,
                                                    label="90 % interval"))
    fig.legend(handles=handles, loc="outside right center", fontsize="small")
    if title is None:
        title = (f"Lines up to t: estimated at each frame; circles: forecast at t for the next "
                 f"{ahead:.2g} s" + ("; band: its 90 % interval" if result.lower is not None else "")
                 + ("; strip: annotated action" if labels is not None else ""))
    fig.suptitle(title)
    return fig
