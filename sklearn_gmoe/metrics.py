"""The paper's metrics as scikit-learn scorers, for ``GridSearchCV(scoring=...)``.

Each scorer is called as ``scorer(estimator, X, y, groups=None)`` where ``estimator`` is a
fitted :class:`~sklearn_gmoe.GMoERegressorClassifier`,
:class:`~sklearn_gmoe.LSTMRegressorClassifier` or a Pipeline ending in one; the metrics are
those of the estimator's ``evaluate`` (the columns of the paper's Table I), on the same windows
(``groups``: the recording of each frame, so that no window straddles two). Greater is better
for every scorer, so errors are negated. With ``sklearn.set_config(enable_metadata_routing=True)``
the scorers request ``groups``: ``cross_validate(..., params={"groups": groups})`` and
``GridSearchCV(...).fit(X, y, groups=groups)`` pass each test fold's groups to them.

Examples
--------
>>> from sklearn.model_selection import GridSearchCV, TimeSeriesSplit
>>> from sklearn_gmoe.metrics import SCORERS
>>> sorted(SCORERS)
['accuracy', 'neg_mae', 'neg_total_loss']
>>> search = GridSearchCV(None, {}, scoring=SCORERS, refit="neg_mae", cv=TimeSeriesSplit(3))
"""

import numpy as np
from sklearn.metrics._scorer import _BaseScorer
from sklearn.utils.metadata_routing import MetadataRequest

from .preprocessing import split_pipeline

__all__ = ["METRICS", "action_codes", "evaluate", "accuracy_scorer", "neg_mae_scorer",
           "neg_total_loss_scorer", "SCORERS"]

#: The Table I metrics, in the order ``evaluate`` returns them.
METRICS = ("total_loss", "action_loss", "motion_loss", "accuracy", "mae")


def evaluate(model, X, y, groups=None, per_step=False):
    """The Table I metrics of an estimator, or of a Pipeline ending in one.

    Parameters
    ----------
    model : fitted estimator or Pipeline
        A :class:`~sklearn_gmoe.GMoERegressorClassifier`, an
        :class:`~sklearn_gmoe.LSTMRegressorClassifier` or a Pipeline ending in one; ``X`` goes
        through the steps before it.
    X : array-like of shape (n_frames, n_channels)
        Frames in time order, in the units of the recording.
    y : array-like of shape (n_frames,)
        Action label of each frame.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame.
    per_step : bool, default=False
        Metrics per horizon step, arrays of shape (horizon,).

    Returns
    -------
    metrics : dict
        As :meth:`~sklearn_gmoe.GMoERegressorClassifier.evaluate` returns them.
    """
    transformers, estimator = split_pipeline(model)
    if transformers is not None:
        X = transformers.transform(X)
    return estimator.evaluate(X, y, groups=groups, per_step=per_step)


def action_codes(classes, labels):
    """Index of each label in the sorted ``classes``, -1 for a label not in them.

    An action unknown to a model (-1) is always an error in the accuracy and is left out of
    the action loss.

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
    >>> from sklearn_gmoe.metrics import action_codes
    >>> action_codes(np.array(["standing", "walking"]), ["walking", "running", "standing"])
    array([ 1, -1,  0])
    """
    classes, labels = np.asarray(classes), np.asarray(labels)
    return np.where(np.isin(labels, classes), np.searchsorted(classes, labels), -1)


# The Table I math, written once: sums per horizon step over batches of forecasts, then the
# metrics from the sums (so that a long recording is scored chunk by chunk).
def step_sums(actions, *, log_proba=None, labels=None, predicted=None, motion=None):
    """Per-horizon-step sums behind the Table I metrics, for one batch of forecasts.

    Parameters
    ----------
    actions : ndarray of int, shape (n, horizon)
        True action codes (:func:`action_codes`; -1 for an action the model does not know).
    log_proba : ndarray of shape (n, horizon, n_classes), default=None
        Forecast action log-probabilities (for the action loss; their argmax for the accuracy).
    labels : ndarray of int, shape (n, horizon), default=None
        Forecast action codes, for a model without probabilities.
    predicted, motion : ndarray of shape (n, horizon, n_targets), default=None
        Forecast and true motion, in the same (standardized) units.

    Returns
    -------
    sums : dict
        Arrays of shape (horizon,) for what the inputs give; ``forecasts`` (n), ``horizon`` and
        ``targets`` (ints) always.
    """
    sums = {"forecasts": len(actions), "horizon": actions.shape[1],
            "targets": 0 if motion is None else motion.shape[-1]}
    if labels is None and log_proba is not None:
        labels = log_proba.argmax(-1)
    if labels is not None:
        sums["correct"] = ((labels == actions) & (actions >= 0)).sum(axis=0)
    if log_proba is not None:
        seen = actions >= 0
        picked = np.take_along_axis(log_proba, np.maximum(actions, 0)[..., None], axis=-1)[..., 0]
        sums["log_loss"] = -(picked * seen).sum(axis=0, dtype=np.float64)
        sums["seen"] = seen.sum(axis=0)
    if predicted is not None:
        error = predicted.astype(np.float64) - motion
        sums["squared"] = np.square(error).sum(axis=(0, 2))
        sums["absolute"] = np.abs(error).sum(axis=(0, 2))
    return sums


def add_sums(total, sums):
    """The sums of two batches (``total`` None: ``sums``)."""
    if total is None:
        return sums
    shape = ("horizon", "targets")
    return {key: value if key in shape else total[key] + value for key, value in sums.items()}


def table_i(sums, *, b1, b2, penalty=0.0, per_step=False):
    """The Table I metrics from :func:`step_sums`: over all horizon steps, or per step.

    ``total_loss`` is ``b1 * action_loss + b2 * motion_loss + penalty``; ``action_loss`` the
    cross-entropy of the known actions, ``motion_loss`` the MSE and ``mae`` the MAE over the
    targets, ``accuracy`` the share of forecast actions that are right. NaN where the sums lack
    what a metric needs (a reference without probabilities has no action loss).

    Returns
    -------
    metrics : dict
        ``{name: float}``, or ``{name: ndarray of shape (horizon,)}`` with ``per_step``.
    """
    horizon = sums["horizon"]
    forecasts = sums["forecasts"] if per_step else sums["forecasts"] * horizon
    nan = np.full(horizon, np.nan) if per_step else np.nan

    def total(key):
        return sums[key] if per_step else np.sum(sums[key])

    def ratio(key, count):
        return total(key) / count if key in sums else nan

    action_loss = ratio("log_loss", total("seen")) if "seen" in sums else nan
    motion_loss = ratio("squared", forecasts * sums["targets"])
    metrics = {
        "total_loss": b1 * action_loss + b2 * motion_loss + penalty,
        "action_loss": action_loss,
        "motion_loss": motion_loss,
        "accuracy": ratio("correct", forecasts),
        "mae": ratio("absolute", forecasts * sums["targets"]),
    }
    if per_step:
        return {name: np.asarray(value, dtype=np.float64) for name, value in metrics.items()}
    return {name: float(value) for name, value in metrics.items()}


class _TableIScorer(_BaseScorer):
    """A Table I metric as a scorer: ``scorer(estimator, X, y, groups=None)``.

    A scikit-learn scorer object (so that multi-metric searches route metadata to it) that
    requests ``groups`` under metadata routing: with several recordings in a test fold, it
    scores the windows :func:`evaluate` scores, none straddling two recordings.
    """

    def __init__(self, metric, sign):
        # (response_method is never called: the metrics come from evaluate)
        super().__init__(score_func=evaluate, sign=sign, kwargs={}, response_method="predict")
        self._metric = metric

    def __call__(self, estimator, X, y, groups=None):
        return self._score(None, estimator, X, y, groups=groups)

    def _score(self, method_caller, estimator, X, y_true, groups=None, **kwargs):
        if kwargs.get("sample_weight") is not None:
            raise ValueError("sample_weight is not supported: every window counts the same.")
        return self._sign * float(evaluate(estimator, X, y_true, groups=groups)[self._metric])

    def _get_metadata_request(self):
        request = MetadataRequest(owner=self)
        request.score.add_request(param="groups", alias=True)
        return request

    def __repr__(self):
        return f"{'' if self._sign > 0 else 'neg_'}{self._metric}_scorer"


#: Action accuracy over all horizon steps (the paper's *accuracy*):
#: ``accuracy_scorer(estimator, X, y, groups=None)``.
accuracy_scorer = _TableIScorer("accuracy", 1)

#: Negated motion MAE in standardized units over targets and horizon (the paper's *mae*).
neg_mae_scorer = _TableIScorer("mae", -1)

#: Negated total loss ``b1 L1 + b2 L2`` plus penalties (the paper's *total loss*); not
#: comparable across different ``b1``, ``b2``: prefer accuracy and MAE to choose gains.
neg_total_loss_scorer = _TableIScorer("total_loss", -1)


#: All scorers by name, for multi-metric search: ``GridSearchCV(scoring=SCORERS, refit=...)``.
SCORERS = {
    "accuracy": accuracy_scorer,
    "neg_mae": neg_mae_scorer,
    "neg_total_loss": neg_total_loss_scorer,
}
