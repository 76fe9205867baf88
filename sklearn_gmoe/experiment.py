"""The paper's experiment: GMoE against the LSTM baseline and non-neural references (Table I).

:func:`run_experiment` splits a recording in time as the paper does (the first 70 % of the
frames to train, the next 20 % to stop early, the last 10 % to test), trains the networks over
several seeds and scores them on the test part, next to the references of
:mod:`sklearn_gmoe.references` computed on the same test windows and in the same unit: each
target's standard deviation over the first 90 % of the frames, all that the networks' ``fit``
gets (their ``error_scale_``). The metrics are those of :mod:`sklearn_gmoe.metrics`;
:mod:`sklearn_gmoe.reporting` formats the results.
"""

import time

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.preprocessing import StandardScaler
from sklearn.utils import Bunch
from threadpoolctl import threadpool_limits

from .base import ForecastNet
from .estimator import PAPER_GMOE, GMoERegressorClassifier, LSTMRegressorClassifier
from .metrics import METRICS, action_codes
from .preprocessing import forecast_windows, resolve_targets
from .progress import EpochProgress, FitsProgress
from .references import REFERENCES, reference_scores
from .reporting import history_frame
from .validation import DEFAULT_FRAME_RATE, check_groups, check_labels, recordings_frame_rate

__all__ = ["PAPER_TABLE", "run_experiment", "split_in_time"]

#: The paper's Table I: test-set mean and standard deviation over 10 trials, on its real data.
PAPER_TABLE = pd.DataFrame(
    {
        "total_loss": [2.15, 2.74],
        "total_loss_std": [0.32, 0.42],
        "accuracy": [0.78, 0.72],
        "accuracy_std": [0.02, 0.05],
        "mae": [0.48, 0.52],
        "mae_std": [0.02, 0.02],
        "parameters": [2_210_000, 5_350_000],
    },
    index=pd.Index(["GMoE", "LSTM"], name="model"),
)


def split_in_time(n_frames, fractions=(0.7, 0.2, 0.1)):
    """Consecutive train, validation and test parts of a recording, in time order.

    Parameters
    ----------
    n_frames : int
        Frames of the recording (or of several, stacked).
    fractions : tuple of 3 floats, default=(0.7, 0.2, 0.1)
        Shares of the parts; they must sum to 1. The paper's split.

    Returns
    -------
    train, validation, test : slice
        Row ranges: the first ``round(0.7 n)`` frames, the next ones up to ``round(0.9 n)``,
        the rest.

    Examples
    --------
    >>> from sklearn_gmoe.experiment import split_in_time
    >>> split_in_time(12000)
    (slice(0, 8400, None), slice(8400, 10800, None), slice(10800, 12000, None))
    """
    fractions = tuple(float(f) for f in fractions)
    if len(fractions) != 3 or min(fractions) <= 0 or abs(sum(fractions) - 1) > 1e-9:
        raise ValueError(f"fractions must be 3 positive shares summing to 1, got {fractions}")
    first = int(round(n_frames * fractions[0]))
    second = int(round(n_frames * (fractions[0] + fractions[1])))
    return slice(0, first), slice(first, second), slice(second, n_frames)


def _take(data, part):
    if data is None:
        return None
    if isinstance(data, (pd.DataFrame, pd.Series)):
        return data.iloc[part]
    return np.asarray(data)[part]


def _infer_fs(X, fs):
    """``fs``, else the rate of X's time index (:func:`~sklearn_gmoe.validation.frame_rate`),
    else 25 Hz: an array (or a RangeIndex) is frame numbers, not seconds."""
    if fs is not None:
        return float(fs)
    return recordings_frame_rate(X, default=DEFAULT_FRAME_RATE)  # groups: each from 0


def run_experiment(
    X,
    y,
    *,
    groups=None,
    mass=79.0,
    trials=3,
    networks=None,
    max_epochs=None,
    window=None,
    horizon=25,
    targets=None,
    b1=1.0,
    b2=0.2,
    references=True,
    fs=None,
    random_state=0,
    progress=False,
):
    """The paper's experiment: train on 70 %, stop early on 20 %, test on the last 10 %.

    Each network is fitted ``trials`` times, with seeds ``random_state``, ``random_state + 1``,
    ...: on the first 90 % of the frames with ``validation_fraction=2/9``, so that it trains on
    the first 70 % and stops early on the next 20 %; then it is scored with its ``evaluate`` on
    the last 10 %. The references (see the module's description) are computed once, on the same
    windows of the same parts, in the same unit (channels standardized with the statistics of
    the first 90 %, the unit of the networks' errors, ``error_scale_``); they do not depend on
    the seed.

    Parameters
    ----------
    X : DataFrame of shape (n_frames, n_channels)
        Frames in time order (e.g. from :func:`~sklearn_gmoe.datasets.make_recording` or
        :func:`~sklearn_gmoe.datasets.load_recording`).
    y : array-like of shape (n_frames,)
        Action label of each frame.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame, when ``X`` stacks several: no window crosses from one into
        the next. The split stays in row order.
    mass : float, str or None, default=79.0
        The networks' ``body_mass``: the subject's body mass (kg), or the channel of ``X`` that
        holds each frame's. It does not change the scores of one subject: the networks
        standardize their input.
    trials : int, default=3
        Fits of each network, each with its own seed.
    networks : dict of str to estimator, default=None
        The networks to compare, unfitted (cloned for every trial). None: the package's default
        GMoE, the paper's GMoE and the paper's LSTM baseline, ``{"GMoE":
        GMoERegressorClassifier(), "GMoE (paper)": GMoERegressorClassifier(**PAPER_GMOE),
        "LSTM": LSTMRegressorClassifier()}``.
    max_epochs : int or None, default=None
        Cap on the epochs of every network (the same for all). None keeps each network's own
        (40 by default, with early stopping after 5 epochs without improvement).
    window : int or None, default=None
        Past frames in the input. None: each network keeps its own (the default GMoE 3, the
        paper's networks 5) and the references use the first network's.
    horizon : int, default=25
        Future frames forecast.
    targets : list of str or int, default=None
        Forecast channels. None: as the networks' ``targets=None``, the paper's 78
        (:data:`~sklearn_gmoe.channels.PAPER_TARGETS`: joint angles and shoe wrenches) when
        ``X`` has them, else every channel.
    b1, b2 : float, default=1.0, 0.2
        Gains of the action and motion losses.
    references : bool, default=True
        Also compute the references.
    fs : float or None, default=None
        Frame rate (Hz), for the look-ahead in seconds and the networks' ``frame_rate`` (where
        theirs is None). None: from the time index of ``X``
        (:func:`~sklearn_gmoe.validation.frame_rate`), else 25 (an array's frames).
    random_state : int, default=0
        Seed of the first trial.
    progress : bool, default=False
        Progress bars (tqdm, on stderr) over trials and epochs and one line per trial.

    Returns
    -------
    result : Bunch
        ``table`` (DataFrame, one row per model): mean and std (over trials; ``*_std``, NaN for
        a reference computed once) of ``total_loss``, ``accuracy`` and ``mae`` on the test part,
        ``parameters`` (trainable), ``fit_time_s``, ``epochs``, ``max_epochs``, ``trials``,
        ``kind`` (network or reference) and ``note``; NaN where a metric does not apply.
        ``trials`` (DataFrame, one row per network and trial, with the seed and all metrics);
        ``per_step`` (DataFrame: ``model``, ``kind``, ``trial``, ``step``, ``lookahead_s`` and the metrics
        at each horizon step); ``history`` (DataFrame of :func:`~sklearn_gmoe.reporting.history_frame`);
        ``histories`` ({network: [skorch History per trial]}); ``models`` ({network: fitted
        estimator of the first trial}); ``splits`` ((train, validation, test) slices);
        ``config`` (dict of the settings and sizes).

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.experiment import run_experiment
    >>> X, y = make_recording(duration=30.0, random_state=0)
    >>> result = run_experiment(
    ...     X, y, trials=2, horizon=5, max_epochs=1,
    ...     networks={"GMoE": GMoERegressorClassifier(gate_hidden=(8,), expert_hidden=4)})
    >>> list(result.table.index)
    ['GMoE', 'ridge + logistic regression', 'zero velocity', 'current action continues', 'mean + class prior']
    >>> list(result.table.columns[:6])
    ['total_loss', 'total_loss_std', 'accuracy', 'accuracy_std', 'mae', 'mae_std']
    """
    if not isinstance(X, pd.DataFrame):
        X = pd.DataFrame(np.asarray(X))
    labels = check_labels(y, len(X))
    groups = check_groups(groups, len(X))
    if int(trials) < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    trials = int(trials)
    if networks is None:
        networks = {"GMoE": GMoERegressorClassifier(),
                    "GMoE (paper)": GMoERegressorClassifier(**PAPER_GMOE),
                    "LSTM": LSTMRegressorClassifier()}
    for name, template in networks.items():
        if not isinstance(template, ForecastNet):
            raise TypeError(f"networks[{name!r}] is a {type(template).__name__}: expected a "
                            f"GMoERegressorClassifier or LSTMRegressorClassifier.")
    targets = None if targets is None else list(targets)
    names = np.asarray(X.columns, dtype=object) if all(isinstance(c, str) for c in X.columns) else None
    target_indices = resolve_targets(targets, names, X.shape[1])
    fs = _infer_fs(X, fs)  # an array (now a RangeIndex) is 25 Hz, not 1 Hz
    network_window = window
    if window is None:
        window = next(iter(networks.values())).window if networks else 5
    parts = split_in_time(len(X))
    train, valid, test = parts
    fit_end = valid.stop
    for name, part in zip(("training", "validation", "test"), parts):
        forecast_windows(part.stop - part.start, _take(groups, part), window, horizon,
                         what=f"The {name} part ({part.stop - part.start} of {len(X)} frames)")
    classes = np.unique(labels[:fit_end])
    codes = action_codes(classes, labels)
    validation_fraction = (fit_end - train.stop) / fit_end  # 2/9, exactly on the frame

    bars = FitsProgress(progress, total=trials * len(networks))
    records, per_step, histories, models = [], [], {}, {}
    config = {
        "frames": len(X),
        "fs": fs,
        "duration_s": len(X) / fs,
        "actions": [str(c) for c in classes],
        "n_targets": len(target_indices),
        "window": window,
        "horizon": horizon,
        "b1": b1,
        "b2": b2,
        "split": {"train": [train.start, train.stop], "validation": [valid.start, valid.stop],
                  "test": [test.start, test.stop]},
        "trials": trials,
        "seeds": [random_state + i for i in range(trials)],
        "max_epochs": max_epochs,
        "mass": mass,
    }
    start_all = time.perf_counter()

    table_rows = {}
    if references:
        bars.status("references")
        values = X.to_numpy(dtype=np.float64)
        # one unit for every row: the standardization of all the frames the networks' fit gets
        Z = StandardScaler().fit(values[:fit_end]).transform(values)
        # Small problems: one thread is faster than two fighting over a busy machine.
        with threadpool_limits(limits=1):
            references_scored = reference_scores(
                Z, codes, len(classes), groups, parts, window, horizon, target_indices, b1, b2
            )

    for trial, seed in enumerate(config["seeds"]):
        summary = []
        for name, template in networks.items():
            params = {"horizon": horizon, "targets": targets, "body_mass": mass, "b1": b1,
                      "b2": b2, "validation_fraction": validation_fraction, "random_state": seed}
            if getattr(template, "frame_rate", None) is None:
                params["frame_rate"] = fs
            if network_window is not None:
                params["window"] = network_window
            if max_epochs is not None:
                params["max_epochs"] = max_epochs
            if progress:
                extra = list(template.callbacks or [])
                params["callbacks"] = extra + [
                    ("progress", EpochProgress(f"{name} trial {trial + 1}/{trials}"))
                ]
            model = estimator = clone(template).set_params(**params)
            tic = time.perf_counter()
            model.fit(_take(X, slice(0, fit_end)), labels[:fit_end], _take(groups, slice(0, fit_end)))
            fit_time = time.perf_counter() - tic
            if progress:  # the fitted model keeps no reference to the bar
                estimator.set_params(callbacks=extra or None)
            X_test, y_test, g_test = _take(X, test), labels[test], _take(groups, test)
            metrics = model.evaluate(X_test, y_test, g_test)
            steps = model.evaluate(X_test, y_test, g_test, per_step=True)
            epochs = len(estimator.history_)
            records.append({"model": name, "trial": trial, "seed": seed, **metrics,
                            "parameters": estimator.n_parameters_, "fit_time_s": fit_time,
                            "epochs": epochs, "max_epochs": estimator.max_epochs})
            per_step.append(_step_frame(name, "network", trial, steps, fs))
            histories.setdefault(name, []).append(estimator.history_)
            if trial == 0:
                models[name] = model
            summary.append(f"{name} loss {metrics['total_loss']:.3f} acc {metrics['accuracy']:.3f} "
                           f"mae {metrics['mae']:.3f} ({epochs} ep, {fit_time:.0f} s)")
            bars.update()
        bars.write(f"trial {trial + 1}/{trials} (seed {seed}): " + " | ".join(summary))
    bars.close()

    trials_frame = pd.DataFrame(records)
    for name in networks:
        rows = trials_frame[trials_frame["model"] == name]
        row = {}
        for metric in ("total_loss", "accuracy", "mae"):
            row[metric] = rows[metric].mean()
            row[f"{metric}_std"] = rows[metric].std() if len(rows) > 1 else np.nan
        row.update(parameters=int(rows["parameters"].iloc[0]),
                   fit_time_s=rows["fit_time_s"].mean(),
                   fit_time_std=rows["fit_time_s"].std() if len(rows) > 1 else np.nan,
                   epochs=rows["epochs"].mean(), max_epochs=int(rows["max_epochs"].iloc[0]),
                   trials=len(rows), kind="network", note="")
        table_rows[name] = row
    if references:
        for name, (scores, n_parameters, fit_time, note) in references_scored.items():
            row = {}
            for metric in ("total_loss", "accuracy", "mae"):
                row[metric] = float(np.mean(scores[metric]))
                row[f"{metric}_std"] = np.nan
            row.update(parameters=int(n_parameters), fit_time_s=fit_time, fit_time_std=np.nan,
                       epochs=np.nan, max_epochs=np.nan, trials=1, kind="reference",
                       note="; ".join(filter(None, [REFERENCES[name], note])))
            table_rows[name] = row
            per_step.append(_step_frame(name, "reference", 0, scores, fs))
        config["reference_choice"] = references_scored["ridge + logistic regression"][3]
    table = pd.DataFrame.from_dict(table_rows, orient="index")
    table.index.name = "model"
    config["wall_time_s"] = time.perf_counter() - start_all
    return Bunch(
        table=table,
        trials=trials_frame,
        per_step=pd.concat(per_step, ignore_index=True),
        history=history_frame(histories),
        histories=histories,
        models=models,
        splits=parts,
        config=config,
    )


def _step_frame(name, kind, trial, steps, fs):
    horizon = len(steps["accuracy"])
    frame = pd.DataFrame({"model": name, "kind": kind, "trial": trial,
                          "step": np.arange(1, horizon + 1)})
    frame["lookahead_s"] = frame["step"] / fs
    for metric in METRICS:
        frame[metric] = np.asarray(steps[metric], dtype=float)
    return frame
