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

from sklearn.pipeline import Pipeline

__all__ = ["accuracy_scorer", "neg_mae_scorer", "neg_total_loss_scorer", "SCORERS"]


def _evaluate(estimator, X, y):
    """``evaluate`` of the final step, on ``X`` transformed by the steps before it."""
    if isinstance(estimator, Pipeline):
        for _, step in estimator.steps[:-1]:
            if step is not None and step != "passthrough":
                X = step.transform(X)
        estimator = estimator.steps[-1][1]
    return estimator.evaluate(X, y)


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
    return _evaluate(estimator, X, y)["accuracy"]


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
    return -_evaluate(estimator, X, y)["mae"]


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
    return -_evaluate(estimator, X, y)["total_loss"]


#: All scorers by name, for multi-metric search: ``GridSearchCV(scoring=SCORERS, refit=...)``.
SCORERS = {
    "accuracy": accuracy_scorer,
    "neg_mae": neg_mae_scorer,
    "neg_total_loss": neg_total_loss_scorer,
}
