"""The paper's experiment: GMoE against the LSTM baseline and trivial references (Table I).

:func:`run_experiment` splits a recording in time as the paper does (the first 70 % of the
frames to train, the next 20 % to stop early, the last 10 % to test), trains the networks over
several seeds and scores them on the test part, next to non-neural references computed on the
same test windows and in the same standardized units:

- *mean and class prior*: the mean of each target and the action frequencies of the training
  frames, whatever the input (what a model that learned nothing scores);
- *ridge and logistic regression*: linear models on the flattened input window, a ridge
  regression for the motion (``alpha`` chosen on the validation part by MAE) and one
  multinomial logistic regression per horizon step for the actions (``C`` chosen on the
  validation part by accuracy);
- *zero velocity*: the motion stays as in the last frame of the window;
- *current action continues*: the action of the last frame lasts the whole horizon. It reads the
  current label, which the networks never see: it is a reference, not a competitor.

The helpers :func:`evaluate` and :func:`forecast` work with a fitted estimator or with the
``Pipeline(BodyWeightNormalizer, estimator)`` that :func:`make_model` builds and ``gmoe train``
saves.
"""

import sys
import time
import warnings

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LogisticRegression, Ridge
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils import Bunch
from skorch.callbacks import Callback
from threadpoolctl import threadpool_limits

from .channels import CHANNELS, PAPER_TARGETS
from .metrics import evaluate
from .preprocessing import BodyWeightNormalizer, SlidingWindows

__all__ = [
    "PAPER_TABLE",
    "TARGETS",
    "EpochProgress",
    "forecast",
    "forecast_table",
    "format_table",
    "history_frame",
    "action_codes",
    "make_model",
    "persistence_scores",
    "run_experiment",
    "split_in_time",
]

#: The forecast channels of the paper's experiment (:data:`~sklearn_gmoe.channels.PAPER_TARGETS`).
TARGETS = PAPER_TARGETS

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

#: Metrics of a model on the test part, as the estimators' ``evaluate`` returns them.
METRICS = ("total_loss", "action_loss", "motion_loss", "accuracy", "mae")

#: Grids searched on the validation part for the linear references.
RIDGE_ALPHAS = (1.0, 10.0, 100.0, 1000.0, 10000.0)
LOGISTIC_CS = (1e-4, 1e-3, 1e-2)

#: Names and descriptions of the references, in table order.
REFERENCES = {
    "ridge + logistic regression": "linear models on the flattened window",
    "zero velocity": "motion stays as in the last frame",
    "current action continues": "reads the current label, which the networks do not see",
    "mean + class prior": "training-frame mean and action frequencies, whatever the input",
}


# ---------------------------------------------------------------------------------- models
def _estimators():
    from .estimator import GMoERegressorClassifier, LSTMRegressorClassifier

    return GMoERegressorClassifier, LSTMRegressorClassifier


def _final_estimator(model, fitted=False):
    from .estimator import split_pipeline

    return split_pipeline(model, fitted=fitted)[1]


def _transform(model, X):
    """``X`` through the steps of ``model`` before its estimator."""
    from .estimator import split_pipeline

    transformers, _ = split_pipeline(model, fitted=False)
    return X if transformers is None else transformers.transform(X)


def make_model(network="gmoe", *, mass=79.0, **params):
    """A network behind the body-weight normalization, as ``gmoe train`` saves it.

    Parameters
    ----------
    network : {"gmoe", "lstm"} or estimator, default="gmoe"
        :class:`~sklearn_gmoe.GMoERegressorClassifier`, :class:`~sklearn_gmoe.LSTMRegressorClassifier`
        or an unfitted instance of either (cloned).
    mass : float or None, default=79.0
        Body mass of the subject (kg): the shoe wrenches are divided by the body weight first, as
        the paper does. None leaves the channels as they are.
    **params
        Parameters of the network, e.g. ``window``, ``horizon``, ``targets``, ``max_epochs``.

    Returns
    -------
    model : Pipeline
        ``Pipeline([BodyWeightNormalizer(mass), network])``, or ``Pipeline([network])`` without a
        mass. Fit it with ``groups`` routed to the network:
        ``model.fit(X, y, **{f"{model.steps[-1][0]}__groups": groups})``.

    Examples
    --------
    >>> from sklearn_gmoe.experiment import make_model
    >>> model = make_model("gmoe", mass=70.0, horizon=10, max_epochs=2)
    >>> [name for name, _ in model.steps]
    ['bodyweightnormalizer', 'gmoeregressorclassifier']
    """
    gmoe, lstm = _estimators()
    if isinstance(network, str):
        classes = {"gmoe": gmoe, "lstm": lstm}
        if network.lower() not in classes:
            raise ValueError(f"network must be 'gmoe', 'lstm' or an estimator, got {network!r}")
        estimator = classes[network.lower()](**params)
    else:
        estimator = clone(_final_estimator(network)).set_params(**params)
    if mass is None:
        return Pipeline([(type(estimator).__name__.lower(), estimator)])
    return make_pipeline(BodyWeightNormalizer(mass=mass), estimator)


def _fit(model, X, y, groups):
    params = {} if groups is None else {f"{model.steps[-1][0]}__groups": groups}
    return model.fit(X, y, **params)


def forecast(model, X, groups=None, steps=None):
    """Action probabilities and motion forecast of every frame, the motion in the units of ``X``.

    Parameters
    ----------
    model : fitted estimator or Pipeline
        A Pipeline's steps before the estimator must be per-channel scalings with an
        ``inverse_transform`` (as :class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer`):
        the forecast is mapped back through them, so that wrenches come out in N and N m.
    X : DataFrame or array-like of shape (n_frames, n_channels)
        Frames in time order.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame.
    steps : sequence of int or None, default=None
        Only these horizon steps (1 is the next frame); None: all.

    Returns
    -------
    result : Bunch
        ``proba`` (n_frames, horizon, n_classes): the action probabilities of the next
        ``horizon`` frames; ``motion`` (n_frames, horizon, n_targets): the forecast target
        channels; ``classes`` and ``targets``: the names along the last axes. Row ``t`` is
        forecast from the window ending at frame ``t``.

    Examples
    --------
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.experiment import forecast, make_model
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> model = make_model("gmoe", horizon=5, targets=["l_shoe_fz"], gate_hidden=(8,),
    ...                    expert_hidden=4, max_epochs=1, random_state=0).fit(X, y)
    >>> result = forecast(model, X)
    >>> result.proba.shape[:2], result.motion.shape
    ((500, 5), (500, 5, 1))
    >>> bool(result.motion.mean() > 100)  # newtons, not body weights
    True
    """
    estimator = _final_estimator(model)
    Xt = _transform(model, X)
    motion = estimator.predict(Xt, groups=groups, steps=steps)
    proba = estimator.predict_action_proba(Xt, groups=groups)[:, estimator._horizon_steps(steps)]
    if isinstance(model, Pipeline) and len(model.steps) > 1:
        # Per-channel affine maps: two probe frames (zeros and ones) give offset and scale.
        probe = np.zeros((2, estimator.n_features_in_))
        probe[1] = 1.0
        names = getattr(estimator, "feature_names_in_", None)
        if names is not None:
            probe = pd.DataFrame(probe, columns=names)
        back = np.asarray(model[:-1].inverse_transform(probe))[:, estimator.target_indices_]
        motion = motion * (back[1] - back[0]) + back[0]
    return Bunch(
        proba=proba,
        motion=motion,
        classes=np.asarray(estimator.classes_),
        targets=np.asarray(estimator.target_names_),
        steps=estimator._horizon_steps(steps) + 1,
    )


def forecast_table(model, X, groups=None, steps=None):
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

    Returns
    -------
    table : DataFrame of n_frames * horizon rows (n_frames * len(steps))
        ``time``: the frame the forecast is made at (the window ends there; the first
        ``window - 1`` frames of a recording have a window padded with its first frame);
        ``step``: 1 to ``horizon``, the forecast frame is ``step`` frames later;
        ``action``: the most likely action at that step; ``probability``: its probability;
        then one column per forecast channel, in the units of ``X`` (rad, N, N m).

    Examples
    --------
    >>> from sklearn_gmoe.datasets import make_recording
    >>> from sklearn_gmoe.experiment import forecast_table, make_model
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> model = make_model("gmoe", horizon=5, targets=["l_shoe_fz"], gate_hidden=(8,),
    ...                    expert_hidden=4, max_epochs=1, random_state=0).fit(X, y)
    >>> table = forecast_table(model, X)
    >>> table.shape
    (2500, 5)
    >>> list(table.columns)
    ['time', 'step', 'action', 'probability', 'l_shoe_fz']
    """
    result = forecast(model, X, groups=groups, steps=steps)
    n_frames, horizon, n_targets = result.motion.shape
    time_index = X.index.to_numpy() if isinstance(X, pd.DataFrame) else np.arange(n_frames)
    best = result.proba.argmax(-1)
    table = pd.DataFrame(
        {
            "time": np.repeat(time_index, horizon),
            "step": np.tile(result.steps, n_frames),
            "action": result.classes[best].ravel(),
            "probability": np.take_along_axis(result.proba, best[..., None], -1).ravel(),
        }
    )
    motion = pd.DataFrame(result.motion.reshape(-1, n_targets), columns=list(result.targets))
    return pd.concat([table, motion], axis=1)


# ---------------------------------------------------------------------------------- progress
class EpochProgress(Callback):
    """A skorch callback drawing a tqdm progress bar over the epochs of a fit (on stderr).

    Does nothing when tqdm is not installed.

    Parameters
    ----------
    desc : str, default="epochs"
        Label of the bar.
    leave : bool, default=False
        Keep the bar on screen when training ends.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.experiment import EpochProgress
    >>> est = GMoERegressorClassifier(callbacks=[("progress", EpochProgress("GMoE"))])
    """

    def __init__(self, desc="epochs", leave=False):
        self.desc = desc
        self.leave = leave

    def on_train_begin(self, net, **kwargs):
        try:
            from tqdm.auto import tqdm
        except ImportError:
            self.bar_ = None
            return
        self.bar_ = tqdm(total=net.max_epochs, desc=self.desc, unit="epoch", leave=self.leave,
                         file=sys.stderr, dynamic_ncols=True)

    def on_epoch_end(self, net, **kwargs):
        bar = getattr(self, "bar_", None)
        if bar is not None:
            row = net.history[-1]
            shown = {key: f"{row[key]:.3f}" for key in ("train_loss", "valid_loss") if key in row}
            bar.set_postfix(shown, refresh=False)
            bar.update()

    def on_train_end(self, net, **kwargs):
        bar = getattr(self, "bar_", None)
        if bar is not None:
            bar.close()
        self.bar_ = None  # a fitted model pickles without the bar


# ---------------------------------------------------------------------------------- splits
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


def _windows(n_frames, groups, window, horizon):
    """Past and future rows of each frame, and which frames have both complete."""
    past, past_ok = SlidingWindows(window).window_indices(n_frames, groups)
    future, future_ok = SlidingWindows(horizon, direction="future").window_indices(n_frames, groups)
    return past, future, past_ok & future_ok


# ---------------------------------------------------------------------------------- references
def action_codes(classes, labels):
    """Index of each label in ``classes``, -1 for a label not in them (as ``evaluate`` counts).

    Parameters
    ----------
    classes : ndarray of shape (n_classes,)
        Sorted action labels (an estimator's ``classes_``).
    labels : array-like of shape (n_frames,)
        Action label of each frame.

    Returns
    -------
    codes : ndarray of int, shape (n_frames,)

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.experiment import action_codes
    >>> action_codes(np.array(["standing", "walking"]), ["walking", "running", "standing"])
    array([ 1, -1,  0])
    """
    from .estimator import _action_codes

    return _action_codes(classes, labels)


def _cross_entropy(proba, codes):
    """Per-step cross-entropy of ``proba`` (n, horizon, classes) at the true ``codes``.

    Actions unknown to the model (code -1) are left out, as ``evaluate`` does.
    """
    seen = codes >= 0
    picked = np.take_along_axis(proba, np.maximum(codes, 0)[..., None], axis=-1)[..., 0]
    return -(np.log(np.clip(picked, 1e-12, None)) * seen).sum(axis=0) / seen.sum(axis=0)


def _scores(b1, b2, codes, motion, proba=None, labels=None, predicted=None):
    """Per-step metrics of a reference; NaN for what it does not predict."""
    horizon = codes.shape[1]
    nan = np.full(horizon, np.nan)
    scores = dict.fromkeys(METRICS, nan)
    if labels is None and proba is not None:
        labels = proba.argmax(-1)
    if labels is not None:  # an action unknown to the model (-1) is always an error
        scores["accuracy"] = ((labels == codes) & (codes >= 0)).mean(axis=0)
    if proba is not None:
        scores["action_loss"] = _cross_entropy(proba, codes)
    if predicted is not None:
        scores["motion_loss"] = ((predicted - motion) ** 2).mean(axis=(0, 2))
        scores["mae"] = np.abs(predicted - motion).mean(axis=(0, 2))
    if proba is not None and predicted is not None:
        scores["total_loss"] = b1 * scores["action_loss"] + b2 * scores["motion_loss"]
    return scores


def _samples(Z, codes, groups, part, window, horizon, target_indices):
    """Flattened windows, future actions and future motion of the frames of one part."""
    Zp, cp = Z[part], codes[part]
    past, future, ok = _windows(len(Zp), _take(groups, part), window, horizon)
    if not ok.any():
        raise ValueError(
            f"a part of the split ({len(Zp)} frames) is shorter than window + horizon = "
            f"{window + horizon} frames: use a longer recording"
        )
    windows = Zp[past[ok]]
    return Bunch(
        inputs=windows.reshape(len(windows), -1),
        last=windows[:, -1],
        current=cp[ok],
        actions=cp[future[ok]],
        motion=Zp[:, target_indices][future[ok]],
    )


def persistence_scores(Z, codes, groups, *, window, horizon, target_indices):
    """Scores of the references that need no fitting: what is now, continues.

    The motion stays as in the last frame of the window (zero velocity); the action of the last
    frame lasts the whole horizon (it reads the current label, which a network never sees).

    Parameters
    ----------
    Z : ndarray of shape (n_frames, n_channels)
        Standardized frames (the estimator's ``scaler_``).
    codes : ndarray of shape (n_frames,)
        Action of each frame as an index into the model's classes (:func:`action_codes`).
    groups : array-like of shape (n_frames,) or None
        Recording of each frame.
    window, horizon : int
        As the estimator's; scores are on frames with a full window and horizon.
    target_indices : array-like of int
        Positions of the forecast channels.

    Returns
    -------
    scores : dict
        ``{"zero velocity": metrics, "current action continues": metrics}``, each metric an
        array over the horizon (NaN where it does not apply).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.experiment import persistence_scores
    >>> Z = np.arange(8.0)[:, None]
    >>> scores = persistence_scores(Z, np.zeros(8, int), None, window=2, horizon=2,
    ...                               target_indices=[0])
    >>> scores["zero velocity"]["mae"]
    array([1., 2.])
    """
    target_indices = np.asarray(target_indices)
    samples = _samples(Z, codes, groups, slice(None), window, horizon, target_indices)
    return _no_fit_scores(samples, target_indices, 1.0, 0.2)


def _no_fit_scores(samples, target_indices, b1, b2):
    """Zero velocity and current action on the samples of a part."""
    horizon = samples.actions.shape[1]
    current = np.repeat(samples.current[:, None], horizon, axis=1)
    zero_velocity = np.repeat(samples.last[:, None, target_indices], horizon, axis=1)
    return {
        "zero velocity": _scores(b1, b2, samples.actions, samples.motion, predicted=zero_velocity),
        "current action continues": _scores(b1, b2, samples.actions, samples.motion,
                                            labels=current),
    }


def _fit_step(inputs, actions, C):
    """The logistic regression of one horizon step (a constant where it saw one action only)."""
    if np.unique(actions).size < 2:
        return int(actions[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return LogisticRegression(C=C, max_iter=300).fit(inputs, actions)


def _step_proba(model, inputs, n_classes):
    """Probabilities over all ``n_classes``, also those a step never saw in training."""
    proba = np.zeros((len(inputs), n_classes))
    if isinstance(model, LogisticRegression):
        proba[:, model.classes_] = model.predict_proba(inputs)
    else:
        proba[:, model] = 1.0
    return proba


def _logistic_per_step(train, valid, n_classes):
    """One logistic regression per horizon step; ``C`` chosen on the validation part.

    ``C`` is the one of :data:`LOGISTIC_CS` with the best validation accuracy over 5 horizon
    steps spread from the first to the last (fitting every step for every ``C`` would triple
    the cost for the same choice); every step is then fitted with it.
    """
    horizon = train.actions.shape[1]
    probe_steps = np.unique(np.linspace(0, horizon - 1, 5).round().astype(int))
    best = None
    for C in LOGISTIC_CS:
        fitted = {k: _fit_step(train.inputs, train.actions[:, k], C) for k in probe_steps}
        accuracy = np.mean([
            (_step_proba(fitted[k], valid.inputs, n_classes).argmax(-1) == valid.actions[:, k]).mean()
            for k in probe_steps
        ])
        if best is None or accuracy > best[0]:
            best = (accuracy, C, fitted)
    _, C, fitted = best
    models = [fitted[k] if k in fitted else _fit_step(train.inputs, train.actions[:, k], C)
              for k in range(horizon)]
    return models, C


def _references(Z, codes, n_classes, groups, parts, window, horizon, target_indices, b1, b2):
    """Fit and score the references: {name: (per-step scores, parameters, fit time, note)}."""
    # float32 as the networks: the same solutions, at half the cost.
    Z = Z.astype(np.float32)
    train, valid, test = (
        _samples(Z, codes, groups, part, window, horizon, target_indices) for part in parts
    )
    out = {}

    # Ridge (motion, alpha by validation MAE) and logistic regression per step (actions).
    start = time.perf_counter()
    flat = train.motion.reshape(len(train.motion), -1)
    best = None
    for alpha in RIDGE_ALPHAS:
        ridge = Ridge(alpha=alpha).fit(train.inputs, flat)
        mae = np.abs(ridge.predict(valid.inputs) - valid.motion.reshape(len(valid.motion), -1)).mean()
        if best is None or mae < best[0]:
            best = (mae, alpha, ridge)
    _, alpha, ridge = best
    classifiers, C = _logistic_per_step(train, valid, n_classes)
    fit_time = time.perf_counter() - start
    predicted = ridge.predict(test.inputs).reshape(test.motion.shape)
    proba = np.stack([_step_proba(m, test.inputs, n_classes) for m in classifiers], axis=1)
    n_parameters = ridge.coef_.size + ridge.intercept_.size + sum(
        m.coef_.size + m.intercept_.size for m in classifiers if isinstance(m, LogisticRegression)
    )
    out["ridge + logistic regression"] = (
        _scores(b1, b2, test.actions, test.motion, proba=proba, predicted=predicted),
        n_parameters,
        fit_time,
        f"alpha={alpha:g}, C={C:g} chosen on the validation part",
    )

    # Zero velocity and current action: nothing to fit.
    no_fit = _no_fit_scores(test, target_indices, b1, b2)
    out["zero velocity"] = (no_fit["zero velocity"], 0, 0.0, "")
    out["current action continues"] = (no_fit["current action continues"], 0, 0.0, "")

    # The mean of the targets (0 in standardized units) and the actions' training frequencies.
    train_codes = codes[parts[0]]
    counts = np.bincount(train_codes[train_codes >= 0], minlength=n_classes) + 1.0  # no log(0)
    prior = np.broadcast_to(counts / counts.sum(), (*test.actions.shape, n_classes))
    out["mean + class prior"] = (
        _scores(b1, b2, test.actions, test.motion, proba=prior,
                predicted=np.zeros_like(test.motion)),
        n_classes + len(target_indices),
        0.0,
        "",
    )
    return out


# ---------------------------------------------------------------------------------- history
def _histories(history):
    """Normalize to {label: [list of per-epoch dicts, ...]}."""

    def one(item):
        if isinstance(item, Pipeline):
            item = item.steps[-1][1]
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
    "train_loss", "valid_loss", "train_action_loss", "valid_action_loss", "train_motion_loss",
    "valid_motion_loss", "train_accuracy", "valid_accuracy", "train_mae", "valid_mae",
    "event_lr", "dur",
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
    >>> from sklearn_gmoe.experiment import history_frame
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


# ---------------------------------------------------------------------------------- experiment
def _default_targets(X):
    names = list(X.columns) if isinstance(X, pd.DataFrame) else None
    if names is not None and set(TARGETS) <= set(names):
        return list(TARGETS)
    if names is None and np.shape(X)[1] == len(CHANNELS):
        return [CHANNELS.index(name) for name in TARGETS]
    return None


def _infer_fs(X, fs):
    if fs is not None:
        return float(fs)
    if isinstance(X, pd.DataFrame) and pd.api.types.is_numeric_dtype(X.index) and len(X) > 1:
        step = float(np.median(np.diff(X.index.to_numpy(dtype=float))))
        if step > 0:
            return 1.0 / step
    return 25.0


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
    windows of the same parts, in the same standardized units (channels standardized with the
    statistics of the training part, as the networks do); they do not depend on the seed.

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
    mass : float or None, default=79.0
        Body mass (kg) for :class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer`; None
        skips it. It does not change the scores: the networks standardize their input.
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
        Forecast channels. None: the paper's 78 (:data:`TARGETS`: joint angles and shoe
        wrenches) when ``X`` has them, else every channel.
    b1, b2 : float, default=1.0, 0.2
        Gains of the action and motion losses.
    references : bool, default=True
        Also compute the references.
    fs : float or None, default=None
        Frame rate (Hz), for the look-ahead in seconds. None: from the time index of ``X``,
        else 25.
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
        at each horizon step); ``history`` (DataFrame of :func:`history_frame`);
        ``histories`` ({network: [skorch History per trial]}); ``models`` ({network: fitted
        Pipeline of the first trial}); ``splits`` ((train, validation, test) slices);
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
    labels = np.asarray(y.to_numpy() if isinstance(y, pd.Series) else y)
    if labels.shape != (len(X),):
        raise ValueError(f"y must give one label per frame: {len(X)} frames, y of shape {labels.shape}")
    if groups is not None:
        groups = np.asarray(groups)
    if int(trials) < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    trials = int(trials)
    if networks is None:
        from .estimator import PAPER_GMOE

        gmoe, lstm = _estimators()
        networks = {"GMoE": gmoe(), "GMoE (paper)": gmoe(**PAPER_GMOE), "LSTM": lstm()}
    targets = _default_targets(X) if targets is None else list(targets)
    fs = _infer_fs(X, fs)
    network_window = window
    if window is None:
        window = _final_estimator(next(iter(networks.values()))).window if networks else 5
    parts = split_in_time(len(X))
    train, valid, test = parts
    fit_end = valid.stop
    for name, part in zip(("training", "validation", "test"), parts):
        if part.stop - part.start < window + horizon:
            raise ValueError(
                f"the {name} part has {part.stop - part.start} frames (of {len(X)}), fewer than "
                f"window + horizon = {window + horizon}: use a longer recording"
            )
    classes = np.unique(labels[:fit_end])
    codes = action_codes(classes, labels)
    validation_fraction = (fit_end - train.stop) / fit_end  # 2/9, exactly on the frame

    bars = _Progress(progress, total=trials * len(networks))
    records, per_step, histories, models = [], [], {}, {}
    config = {
        "frames": len(X),
        "fs": fs,
        "duration_s": len(X) / fs,
        "actions": [str(c) for c in classes],
        "n_targets": len(targets) if targets is not None else X.shape[1],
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
        Z = StandardScaler().fit(values[train]).transform(values)
        target_indices = (
            np.arange(X.shape[1]) if targets is None else
            np.array([X.columns.get_loc(t) if isinstance(t, str) else int(t) for t in targets])
        )
        # Small problems: one thread is faster than two fighting over a busy machine.
        with threadpool_limits(limits=1):
            reference_scores = _references(
                Z, codes, len(classes), groups, parts, window, horizon, target_indices, b1, b2
            )

    for trial, seed in enumerate(config["seeds"]):
        summary = []
        for name, template in networks.items():
            params = {"horizon": horizon, "targets": targets, "b1": b1, "b2": b2,
                      "validation_fraction": validation_fraction, "random_state": seed}
            if network_window is not None:
                params["window"] = network_window
            if max_epochs is not None:
                params["max_epochs"] = max_epochs
            if progress:
                extra = list(_final_estimator(template).callbacks or [])
                params["callbacks"] = extra + [
                    ("progress", EpochProgress(f"{name} trial {trial + 1}/{trials}"))
                ]
            model = make_model(template, mass=mass, **params)
            tic = time.perf_counter()
            _fit(model, _take(X, slice(0, fit_end)), labels[:fit_end], _take(groups, slice(0, fit_end)))
            fit_time = time.perf_counter() - tic
            estimator = _final_estimator(model)
            if progress:  # the fitted model keeps no reference to the bar
                estimator.set_params(callbacks=extra or None)
            X_test, y_test, g_test = _take(X, test), labels[test], _take(groups, test)
            metrics = evaluate(model, X_test, y_test, g_test)
            steps = evaluate(model, X_test, y_test, g_test, per_step=True)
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
        for name, (scores, n_parameters, fit_time, note) in reference_scores.items():
            row = {}
            for metric in ("total_loss", "accuracy", "mae"):
                row[metric] = float(np.mean(scores[metric]))
                row[f"{metric}_std"] = np.nan
            row.update(parameters=int(n_parameters), fit_time_s=fit_time, fit_time_std=np.nan,
                       epochs=np.nan, max_epochs=np.nan, trials=1, kind="reference",
                       note="; ".join(filter(None, [REFERENCES[name], note])))
            table_rows[name] = row
            per_step.append(_step_frame(name, "reference", 0, scores, fs))
        config["reference_choice"] = reference_scores["ridge + logistic regression"][3]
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


class _Progress:
    """A tqdm bar over the fits, and one-line messages that do not break it (stderr)."""

    def __init__(self, enabled, total):
        self.bar = None
        self.enabled = enabled
        if enabled:
            try:
                from tqdm.auto import tqdm
            except ImportError:
                return
            self.bar = tqdm(total=total, desc="fits", unit="fit", file=sys.stderr,
                            dynamic_ncols=True)

    def status(self, text):
        if self.bar is not None:
            self.bar.set_description(text)

    def update(self):
        if self.bar is not None:
            self.bar.set_description("fits")
            self.bar.update()

    def write(self, text):
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def close(self):
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------------- printing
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
    >>> from sklearn_gmoe.experiment import PAPER_TABLE, format_table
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
