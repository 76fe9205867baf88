"""Non-neural references, scored as the networks are (Table I metrics, in the networks' unit).

What a forecast has to beat, fitted and scored on the same windows of the same parts as the
networks of :func:`~sklearn_gmoe.experiment.run_experiment`:

- *ridge and logistic regression*: linear models on the flattened input window, a ridge
  regression for the motion (``alpha`` of :data:`RIDGE_ALPHAS` chosen on the validation part
  by MAE) and a multinomial logistic regression per horizon step for the actions (``C`` of
  :data:`LOGISTIC_CS` chosen for each step by the validation cross-entropy), fitted by the
  same closed forms (:mod:`~sklearn_gmoe.linear`) as the default GMoE's linear paths;
- *zero velocity*: the motion stays as in the last frame of the window;
- *current action continues*: the action of the last frame lasts the whole horizon. It reads the
  current label, which the networks never see: it is a reference, not a competitor;
- *mean and class prior*: the mean of each target and the action frequencies of the training
  frames, whatever the input (what a model that learned nothing scores).
"""

import time

import numpy as np
import torch
from sklearn.utils import Bunch

from .linear import fit_logistic, fit_ridge
from .metrics import step_sums, table_i
from .preprocessing import forecast_windows

__all__ = ["REFERENCES", "persistence_scores", "reference_scores"]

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


def _samples(Z, codes, groups, part, window, horizon, target_indices):
    """Flattened windows, future actions and future motion of the frames of one part."""
    Zp, cp = Z[part], codes[part]
    past, future, ok = forecast_windows(len(Zp), None if groups is None else np.asarray(groups)[part],
                                        window, horizon, what=f"A part of the split ({len(Zp)} frames)")
    windows = Zp[past[ok]]
    return Bunch(
        inputs=windows.reshape(len(windows), -1),
        last=windows[:, -1],
        current=cp[ok],
        actions=cp[future[ok]],
        motion=Zp[:, target_indices][future[ok]],
    )


def _scores(b1, b2, actions, motion, proba=None, labels=None, predicted=None):
    """Per-step Table I metrics of a reference; NaN for what it does not predict."""
    log_proba = None if proba is None else np.log(np.clip(proba, 1e-12, None))
    sums = step_sums(actions, log_proba=log_proba, labels=labels, predicted=predicted,
                     motion=None if predicted is None else motion)
    return table_i(sums, b1=b1, b2=b2, per_step=True)


def persistence_scores(Z, codes, groups, *, window, horizon, target_indices):
    """Scores of the references that need no fitting: what is now, continues.

    The motion stays as in the last frame of the window (zero velocity); the action of the last
    frame lasts the whole horizon (it reads the current label, which a network never sees).

    Parameters
    ----------
    Z : ndarray of shape (n_frames, n_channels)
        Frames in the unit of the errors to report (the target channels divided by an
        estimator's ``error_scale_``, say).
    codes : ndarray of shape (n_frames,)
        Action of each frame as an index into the model's classes
        (:func:`~sklearn_gmoe.metrics.action_codes`).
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
    >>> from sklearn_gmoe.references import persistence_scores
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


def reference_scores(Z, codes, n_classes, groups, parts, window, horizon, target_indices, b1, b2):
    """Fit the references on the training part (choices on the validation part) and score them
    on the test part: ``{name: (per-step scores, parameters, fit time, note)}``.

    ``Z`` are the standardized frames (the errors are in their unit), ``codes`` the action of
    each frame (:func:`action_codes`), ``parts`` the (train, validation, test) slices of
    :func:`~sklearn_gmoe.experiment.split_in_time`.
    """
    # float32 as the networks: the same solutions, at half the cost.
    Z = Z.astype(np.float32)
    train, valid, test = (
        _samples(Z, codes, groups, part, window, horizon, target_indices) for part in parts
    )
    out = {}

    # Ridge (motion, alpha by validation MAE) and logistic regression per step (actions, C by
    # validation cross-entropy): the closed forms of the default GMoE's linear paths.
    start = time.perf_counter()
    flat = [part.motion.reshape(len(part.motion), -1) for part in (train, valid)]
    coef, intercept, alpha = fit_ridge(train.inputs.astype(np.float64), flat[0],
                                       (valid.inputs.astype(np.float64), flat[1]), RIDGE_ALPHAS)
    weight, bias, C = fit_logistic(*[(torch.as_tensor(part.inputs), torch.as_tensor(part.actions))
                                     for part in (train, valid)], n_classes, LOGISTIC_CS)
    fit_time = time.perf_counter() - start
    predicted = (test.inputs.astype(np.float64) @ coef.T + intercept).reshape(test.motion.shape)
    with torch.no_grad():
        logits = torch.as_tensor(test.inputs) @ weight.T + bias
        proba = torch.softmax(logits.reshape(*test.actions.shape, n_classes), dim=-1).double().numpy()
    out["ridge + logistic regression"] = (
        _scores(b1, b2, test.actions, test.motion, proba=proba, predicted=predicted),
        coef.size + intercept.size + weight.numel() + bias.numel(),
        fit_time,
        f"alpha={alpha:g}, C={' / '.join(f'{c:g}' for c in np.unique(C))} chosen on the validation part",
    )

    # Zero velocity and current action: nothing to fit.
    no_fit = _no_fit_scores(test, target_indices, b1, b2)
    out["zero velocity"] = (no_fit["zero velocity"], 0, 0.0, "")
    out["current action continues"] = (no_fit["current action continues"], 0, 0.0, "")

    # The mean of the targets over the training part and the actions' training frequencies.
    train_codes = codes[parts[0]]
    train_mean = Z[parts[0]][:, target_indices].mean(axis=0)
    counts = np.bincount(train_codes[train_codes >= 0], minlength=n_classes) + 1.0  # no log(0)
    prior = np.broadcast_to(counts / counts.sum(), (*test.actions.shape, n_classes))
    out["mean + class prior"] = (
        _scores(b1, b2, test.actions, test.motion, proba=prior,
                predicted=np.broadcast_to(train_mean, test.motion.shape)),
        n_classes + len(target_indices),
        0.0,
        "",
    )
    return out
