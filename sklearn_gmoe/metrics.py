"""The paper's metrics as scikit-learn scorers, for ``GridSearchCV(scoring=...)``.

Each scorer is called as ``scorer(estimator, X, y, groups=None)`` where ``estimator`` is a
fitted :class:`~sklearn_gmoe.GMoERegressorClassifier`,
:class:`~sklearn_gmoe.LSTMRegressorClassifier` or a Pipeline ending in one; the metrics are
those of the estimator's ``evaluate`` (the columns of the paper's Table I), on the same windows
(``groups``: the recording of each frame, so that no window straddles two), with errors in the
unit of the estimator's ``error_scale_`` (each target's standard deviation over all the frames
given to its ``fit``): models fitted on the same frames compare. Greater is better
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

__all__ = ["METRICS", "INTERVAL_METRICS", "INTERVAL_COVERAGE", "action_codes", "evaluate",
           "accuracy_scorer", "neg_mae_scorer", "neg_total_loss_scorer", "SCORERS",
           "neg_coverage_error_scorer", "neg_interval_score_scorer", "neg_crps_scorer",
           "INTERVAL_SCORERS", "MOTION_ERRORS"]

#: The Table I metrics, in the order ``evaluate`` returns them: the motion loss of Table I
#: (``L2``) is its ``mse``, whatever error the network trained on.
METRICS = ("total_loss", "action_loss", "mse", "accuracy", "mae")

#: The name of each motion loss (``motion_loss="l1"``, ...) by the error it is: ``history_``
#: records the training motion loss as ``train_motion_<error>`` and ``valid_motion_<error>``.
MOTION_ERRORS = {"l1": "mae", "mse": "mse", "huber": "huber"}

#: The scores of the forecast's distribution that ``evaluate`` adds for a model with a spread
#: (``uncertainty=True``; NaN otherwise): the share of true values inside the
#: :data:`INTERVAL_COVERAGE` interval, its interval (Winkler) score and the CRPS.
INTERVAL_METRICS = ("coverage", "interval_score", "crps")

#: The probability of the interval that ``coverage`` and ``interval_score`` score.
INTERVAL_COVERAGE = 0.9

# The quantile levels of the CRPS: the midpoints of 20 equal parts of (0, 1).
_CRPS_LEVELS = (np.arange(20) + 0.5) / 20


def evaluate(model, X, y, groups=None, per_step=False, per_target=False):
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
    per_target : bool, default=False
        ``mae`` and ``mse`` per target too (a last axis of length ``n_targets``).

    Returns
    -------
    metrics : dict
        As :meth:`~sklearn_gmoe.GMoERegressorClassifier.evaluate` returns them: errors in the
        unit of the estimator's ``error_scale_``, the standard deviation of each target over
        all the frames given to its ``fit``.
    """
    transformers, estimator = split_pipeline(model)
    if transformers is not None:
        X = transformers.transform(X)
    return estimator.evaluate(X, y, groups=groups, per_step=per_step, per_target=per_target)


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
def step_sums(actions, *, log_proba=None, labels=None, predicted=None, motion=None, std=None,
              quantiles=None):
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
        Forecast and true motion, in the same units (each target divided by its scale).
    std : ndarray of shape (n, horizon, n_targets), default=None
        The forecast's calibrated standard deviation, in those units (for the interval
        metrics, with ``quantiles``).
    quantiles : ndarray of shape (101, horizon), default=None
        The calibration of the intervals (an estimator's ``interval_quantiles_``): the
        distribution of ``|error| / std`` at levels 0, 0.01, ... 1. The forecast's quantile at
        level ``tau`` is ``predicted + sign(tau - 1/2) * q(|2 tau - 1|) * std``.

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
        sums["squared_targets"] = np.square(error).sum(axis=0)  # (horizon, targets)
        sums["absolute_targets"] = np.abs(error).sum(axis=0)
        sums["squared"] = sums["squared_targets"].sum(axis=1)
        sums["absolute"] = sums["absolute_targets"].sum(axis=1)
    if std is not None:
        sums.update(_interval_sums(motion - predicted.astype(np.float64), std, quantiles))
    return sums


def _interval_sums(error, std, quantiles):
    """Sums of the interval metrics over forecasts and targets, per horizon step, from the
    errors ``truth - forecast`` and the calibrated spread."""
    from .uncertainty import LEVELS

    def ratio(coverage):  # (horizon,): half-width of the coverage interval in units of std
        return np.array([np.interp(coverage, LEVELS, quantiles[:, k]) for k in range(quantiles.shape[1])])

    alpha = 1.0 - INTERVAL_COVERAGE
    half = ratio(INTERVAL_COVERAGE)[None, :, None] * std
    outside = np.maximum(np.abs(error) - half, 0.0)
    # the Winkler score: width, plus 2 / alpha times the distance to the interval when outside
    winkler = 2.0 * half + (2.0 / alpha) * outside
    pinball = 0.0
    for tau in _CRPS_LEVELS:  # CRPS = 2 * integral over tau of the pinball loss of quantile tau
        quantile_offset = np.sign(tau - 0.5) * ratio(abs(2.0 * tau - 1.0))[None, :, None] * std
        residual = error - quantile_offset
        pinball = pinball + np.maximum(tau * residual, (tau - 1.0) * residual)
    crps = 2.0 * pinball / len(_CRPS_LEVELS)
    return {"covered": (outside == 0).sum(axis=(0, 2)), "winkler": winkler.sum(axis=(0, 2)),
            "crps": crps.sum(axis=(0, 2))}


def add_sums(total, sums):
    """The sums of two batches (``total`` None: ``sums``)."""
    if total is None:
        return sums
    shape = ("horizon", "targets")
    return {key: value if key in shape else total[key] + value for key, value in sums.items()}


def table_i(sums, *, b1, b2, penalty=0.0, per_step=False, per_target=False):
    """The Table I metrics from :func:`step_sums`: over all horizon steps, or per step.

    ``total_loss`` is ``b1 * action_loss + b2 * mse + penalty``; ``action_loss`` the
    cross-entropy of the known actions, ``mse`` the MSE and ``mae`` the MAE over the
    targets, ``accuracy`` the share of forecast actions that are right. NaN where the sums lack
    what a metric needs (a reference without probabilities has no action loss). With the
    interval sums (``std`` given to :func:`step_sums`), also :data:`INTERVAL_METRICS`:
    ``coverage``, ``interval_score`` (the Winkler score of the :data:`INTERVAL_COVERAGE`
    interval, its width plus ``2 / (1 - coverage)`` times any miss) and ``crps`` (the
    continuous ranked probability score of the forecast distribution, from 20 of its
    quantiles), averaged over targets. With ``per_target``, ``mae`` and ``mse`` are per target
    instead: arrays of shape ``(n_targets,)``, or ``(horizon, n_targets)`` with ``per_step``.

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
    mse = ratio("squared", forecasts * sums["targets"])
    metrics = {
        "total_loss": b1 * action_loss + b2 * mse + penalty,
        "action_loss": action_loss,
        "mse": mse,
        "accuracy": ratio("correct", forecasts),
        "mae": ratio("absolute", forecasts * sums["targets"]),
    }
    if "covered" in sums:
        count = forecasts * sums["targets"]
        metrics.update(coverage=ratio("covered", count), interval_score=ratio("winkler", count),
                       crps=ratio("crps", count))
    if per_step:
        metrics = {name: np.asarray(value, dtype=np.float64) for name, value in metrics.items()}
    else:
        metrics = {name: float(value) for name, value in metrics.items()}
    if per_target and "absolute_targets" in sums:
        for name, key in (("mae", "absolute_targets"), ("mse", "squared_targets")):
            metrics[name] = (sums[key] if per_step else sums[key].sum(axis=0)) / forecasts
    return metrics


class _TableIScorer(_BaseScorer):
    """A Table I metric as a scorer: ``scorer(estimator, X, y, groups=None)``.

    A scikit-learn scorer object (so that multi-metric searches route metadata to it) that
    requests ``groups`` under metadata routing: with several recordings in a test fold, it
    scores the windows :func:`evaluate` scores, none straddling two recordings.
    """

    def __init__(self, metric, sign, target=None):
        # (response_method is never called: the metrics come from evaluate)
        super().__init__(score_func=evaluate, sign=sign, kwargs={}, response_method="predict")
        self._metric = metric
        self._target = target  # score the distance of the metric to it

    def __call__(self, estimator, X, y, groups=None):
        return self._score(None, estimator, X, y, groups=groups)

    def _score(self, method_caller, estimator, X, y_true, groups=None, **kwargs):
        if kwargs.get("sample_weight") is not None:
            raise ValueError("sample_weight is not supported: every window counts the same.")
        value = float(evaluate(estimator, X, y_true, groups=groups)[self._metric])
        return self._sign * (value if self._target is None else abs(value - self._target))

    def _get_metadata_request(self):
        request = MetadataRequest(owner=self)
        request.score.add_request(param="groups", alias=True)
        return request

    def __repr__(self):
        error = "" if self._target is None else "_error"
        return f"{'' if self._sign > 0 else 'neg_'}{self._metric}{error}_scorer"


#: Action accuracy over all horizon steps (the paper's *accuracy*):
#: ``accuracy_scorer(estimator, X, y, groups=None)``.
accuracy_scorer = _TableIScorer("accuracy", 1)

#: Negated motion MAE over targets and horizon (the paper's *mae*), in the unit of the
#: estimator's ``error_scale_``.
neg_mae_scorer = _TableIScorer("mae", -1)

#: Negated total loss ``b1 L1 + b2 L2`` plus penalties (the paper's *total loss*); not
#: comparable across different ``b1``, ``b2``: prefer accuracy and MAE to choose gains.
neg_total_loss_scorer = _TableIScorer("total_loss", -1)


#: Negated distance of the :data:`INTERVAL_COVERAGE` interval's coverage from its probability:
#: 0 for an interval that covers as it says (a model with ``uncertainty=True``).
neg_coverage_error_scorer = _TableIScorer("coverage", -1, target=INTERVAL_COVERAGE)

#: Negated interval (Winkler) score of the :data:`INTERVAL_COVERAGE` interval.
neg_interval_score_scorer = _TableIScorer("interval_score", -1)

#: Negated CRPS of the forecast distribution.
neg_crps_scorer = _TableIScorer("crps", -1)

#: The scorers of the forecast's distribution, for models with ``uncertainty=True``.
INTERVAL_SCORERS = {
    "neg_coverage_error": neg_coverage_error_scorer,
    "neg_interval_score": neg_interval_score_scorer,
    "neg_crps": neg_crps_scorer,
}


#: All scorers by name, for multi-metric search: ``GridSearchCV(scoring=SCORERS, refit=...)``.
SCORERS = {
    "accuracy": accuracy_scorer,
    "neg_mae": neg_mae_scorer,
    "neg_total_loss": neg_total_loss_scorer,
}
