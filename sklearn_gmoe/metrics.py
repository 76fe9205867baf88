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

from sklearn.metrics._scorer import _BaseScorer
from sklearn.utils.metadata_routing import MetadataRequest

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
