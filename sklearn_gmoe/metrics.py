"""The paper's metrics as scikit-learn scorers, for ``GridSearchCV(scoring=...)``.

Each scorer is called as ``scorer(estimator, X, y)`` where ``estimator`` is a fitted
:class:`~sklearn_gmoe.GMoERegressorClassifier`, :class:`~sklearn_gmoe.LSTMRegressorClassifier`
or a Pipeline ending in one; the metrics are those of the estimator's ``evaluate`` (the columns
of the paper's Table I). Greater is better for every scorer, so errors are negated.

Examples
--------
>>> from sklearn.model_selection import GridSearchCV, TimeSeriesSplit
>>> from sklearn_gmoe.metrics import SCORERS
>>> sorted(SCORERS)
['accuracy', 'neg_mae', 'neg_total_loss']
>>> search = GridSearchCV(None, {}, scoring=SCORERS, refit="neg_mae", cv=TimeSeriesSplit(3))
"""

__all__ = ["evaluate", "accuracy_scorer", "neg_mae_scorer", "neg_total_loss_scorer", "SCORERS"]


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
    from .estimator import split_pipeline

    transformers, estimator = split_pipeline(model)
    if transformers is not None:
        X = transformers.transform(X)
    return estimator.evaluate(X, y, groups=groups, per_step=per_step)


def accuracy_scorer(estimator, X, y):
    """Action accuracy over all horizon steps (the paper's *accuracy*).

    Parameters
    ----------
    estimator : fitted estimator or Pipeline
    X : array-like of shape (n_frames, n_channels)
    y : array-like of shape (n_frames,)

    Returns
    -------
    accuracy : float
    """
    return evaluate(estimator, X, y)["accuracy"]


def neg_mae_scorer(estimator, X, y):
    """Negated motion MAE in standardized units over targets and horizon (the paper's *mae*).

    Parameters
    ----------
    estimator : fitted estimator or Pipeline
    X : array-like of shape (n_frames, n_channels)
    y : array-like of shape (n_frames,)

    Returns
    -------
    neg_mae : float
    """
    return -evaluate(estimator, X, y)["mae"]


def neg_total_loss_scorer(estimator, X, y):
    """Negated total loss ``b1 L1 + b2 L2`` plus penalties (the paper's *total loss*).

    Not comparable across different ``b1``, ``b2``: prefer accuracy and MAE to choose gains.

    Parameters
    ----------
    estimator : fitted estimator or Pipeline
    X : array-like of shape (n_frames, n_channels)
    y : array-like of shape (n_frames,)

    Returns
    -------
    neg_total_loss : float
    """
    return -evaluate(estimator, X, y)["total_loss"]


#: All scorers by name, for multi-metric search: ``GridSearchCV(scoring=SCORERS, refit=...)``.
SCORERS = {
    "accuracy": accuracy_scorer,
    "neg_mae": neg_mae_scorer,
    "neg_total_loss": neg_total_loss_scorer,
}
