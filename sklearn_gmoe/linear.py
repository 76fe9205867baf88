"""The closed-form linear paths: a ridge regression of the change over the horizon and a
multinomial logistic regression of the actions, on the flattened input window.

The default GMoE fits them before its networks train (the experts' shared linear path, the
gate's linear path); :mod:`~sklearn_gmoe.references` scores the same models on their own.
"""

import numpy as np
import torch
from sklearn.linear_model import RidgeCV

__all__ = ["ridge_features", "fold_ridge_features", "ridge_sums", "ridge_from_sums", "ridge_fold_errors",
           "fit_ridge", "fit_logistic"]


def ridge_features(windows, targets):
    """``(n, window, channels)`` -> the window with the target channels relative to the last
    frame, flattened, followed by the last frame: ``(n, (window + 1) * channels)``.

    A linear map of these is a linear map of the window (:func:`fold_ridge_features`); the
    ridge penalty on them prefers forecasts that depend on how the targets move, not where
    they are, which carries over to postures not seen in training.
    """
    relative = windows.copy()
    relative[:, :, targets] -= windows[:, -1:, targets]
    return np.concatenate([relative.reshape(len(windows), -1), windows[:, -1]], axis=1)


def fold_ridge_features(coef, window, n_channels, targets):
    """Weights ``(out, window * channels)`` on the window equal to ``coef`` on its features."""
    relative = coef[:, : window * n_channels].reshape(len(coef), window, n_channels)
    weight = relative.copy()
    # sum_s W_s (x_s - x_last) over the target channels: the last frame gets -sum_s W_s
    weight[:, -1, targets] -= relative[:, :, targets].sum(axis=1)
    weight[:, -1] += coef[:, window * n_channels :]
    return weight.reshape(len(coef), -1)


def _ridge_eigen(features, change):
    """The ridge regression of ``change`` on ``features`` for any alpha, from one
    eigendecomposition of the centered ``F'F = V diag(eigenvalues) V'`` (an SVD of F costs 50x
    more here): ``(eigenvalues, V, V' F'D, feature mean, change mean)``."""
    feature_mean, change_mean = features.mean(axis=0), change.mean(axis=0)
    centered = features - feature_mean
    eigenvalues, vectors = np.linalg.eigh(centered.T @ centered)
    projected = vectors.T @ (centered.T @ (change - change_mean))
    return np.maximum(eigenvalues, 0.0), vectors, projected, feature_mean, change_mean


def _ridge_path(features, change, alphas):
    """``(alpha, coef (in, out), intercept (out,))`` for every alpha, from one
    eigendecomposition."""
    eigenvalues, vectors, projected, feature_mean, change_mean = _ridge_eigen(features, change)
    for alpha in alphas:  # (F'F + alpha I)^-1 F'D
        coef = vectors @ (projected / (eigenvalues + alpha)[:, None])  # (in, out)
        yield alpha, coef, change_mean - feature_mean @ coef


def ridge_sums(features, change):
    """The sums a ridge regression of ``change`` on ``features`` is computed from: ``[count,
    feature sums, F'F, F'D, change sums]``. Those of several chunks of samples add up, term by
    term, to those of all of them (memory bounded by a chunk)."""
    return [len(features), features.sum(axis=0), features.T @ features, features.T @ change,
            change.sum(axis=0)]


def _ridge_eigen_sums(sums):
    """:func:`_ridge_eigen` from :func:`ridge_sums`: the centered ``F'F`` and ``F'D`` are the
    sums less ``n`` times the outer products of the means."""
    n, f_sum, gram, cross, d_sum = sums
    feature_mean, change_mean = f_sum / n, d_sum / n
    eigenvalues, vectors = np.linalg.eigh(gram - n * np.outer(feature_mean, feature_mean))
    projected = vectors.T @ (cross - n * np.outer(feature_mean, change_mean))
    return np.maximum(eigenvalues, 0.0), vectors, projected, feature_mean, change_mean


def ridge_from_sums(sums, alpha):
    """The ridge regression of one ``alpha`` from :func:`ridge_sums`: ``(coef (out, in),
    intercept (out,))``."""
    eigenvalues, vectors, projected, feature_mean, change_mean = _ridge_eigen_sums(sums)
    coef = vectors @ (projected / (eigenvalues + float(alpha))[:, None])  # (in, out)
    return coef.T, change_mean - feature_mean @ coef


def ridge_fold_errors(features, change, alphas, folds):
    """The absolute error of the ridge regression of each alpha on each fold of ``folds`` (the
    fold, e.g. the recording, of each sample) by the fit on the others, summed over the folds:
    ``(len(alphas),)``.

    The sums of each fold (:func:`ridge_sums`) are computed once; the fit without a fold
    subtracts its sums from the totals, so that leaving out each of many folds costs one pass
    over the samples, not one per fold.
    """
    alphas = [float(a) for a in alphas]
    errors = np.zeros(len(alphas))
    labels = np.unique(folds)
    sums = [ridge_sums(features[folds == fold], change[folds == fold]) for fold in labels]
    total = [sum(parts) for parts in zip(*sums)]
    for fold, held_sums in zip(labels, sums):
        eigenvalues, vectors, projected, feature_mean, change_mean = _ridge_eigen_sums(
            [t - h for t, h in zip(total, held_sums)])  # the other folds'
        held = folds == fold
        # the held-out forecasts in the eigenbasis: no coefficients to form for each alpha
        rotated, residual = (features[held] - feature_mean) @ vectors, change[held] - change_mean
        for i, alpha in enumerate(alphas):
            errors[i] += np.abs(rotated @ (projected / (eigenvalues + alpha)[:, None]) - residual).sum()
    return errors


def fit_ridge(features, change, valid, alphas, folds=None, fit_mask=None):
    """Ridge regression for every alpha from one eigendecomposition; the best validation MAE.

    Returns ``(coef (out, in), intercept (out,), alpha)``. With ``folds`` (the fold, e.g. the
    recording, of each sample), alpha is the one of the best MAE on each fold by the fit on the
    others (leave one fold out), and the regression is fitted on the samples of ``fit_mask``
    (all by default). Without
    validation samples or folds, alpha is chosen by generalized cross-validation
    (:class:`~sklearn.linear_model.RidgeCV`).
    """
    alphas = [float(a) for a in alphas]
    if folds is not None:
        alpha = alphas[0] if len(alphas) == 1 else alphas[int(np.argmin(
            ridge_fold_errors(features, change, alphas, folds)))]
        fitted = slice(None) if fit_mask is None else fit_mask
        _, coef, intercept = next(_ridge_path(features[fitted], change[fitted], [alpha]))
        return coef.T, intercept, alpha
    if valid is None and len(alphas) > 1:
        alphas = [RidgeCV(alphas=alphas).fit(features, change).alpha_]
    best = None
    for alpha, coef, intercept in _ridge_path(features, change, alphas):
        if valid is None:
            return coef.T, intercept, alpha
        mae = np.abs(valid[0] @ coef + intercept - valid[1]).mean()
        if best is None or mae < best[0]:
            best = (mae, coef.T, intercept, alpha)
    return best[1:]


def _logistic_path(features, codes, n_classes, Cs, max_iter):
    """``(C, weight (in, horizon * classes), bias)`` for every ``C`` from the strongest penalty
    to the weakest, each fit starting from the last; the tensors are updated in place by the
    next fit."""
    horizon = codes.shape[1]
    weight = torch.zeros(features.shape[1], horizon * n_classes, requires_grad=True)
    bias = torch.zeros(weight.shape[1], requires_grad=True)
    for C in Cs:
        optimizer = torch.optim.LBFGS([weight, bias], max_iter=max_iter, line_search_fn="strong_wolfe")

        def closure():
            optimizer.zero_grad()
            ce = _cross_entropy(features, codes, weight, bias, n_classes).sum()
            loss = (weight.square().sum() / 2 + C * ce) / len(features)
            loss.backward()
            return loss

        optimizer.step(closure)
        yield C, weight, bias


def _cross_entropy(x, y, weight, bias, n_classes):
    """The cross-entropy of the actions ``y (n, horizon)``, summed over the samples, per step."""
    logits = (x @ weight + bias).reshape(len(x), y.shape[1], n_classes)
    return torch.nn.functional.cross_entropy(logits.transpose(1, 2), y, reduction="none").sum(0)


def fit_logistic(train, valid, n_classes, Cs, max_iter=40, folds=None, step_C=None, fit_mask=None):
    """Multinomial logistic regressions of the action at each horizon step on the flattened
    window, each step with the ``C`` of the best validation cross-entropy (the middle ``C``
    without validation).

    ``train`` and ``valid`` are ``(features (n, in), codes (n, horizon))`` tensors. The
    objective of each step is scikit-learn's, ``sum(W ** 2) / 2 + C * sum(cross-entropy)``; the
    steps are fitted together by L-BFGS, from the strongest penalty to the weakest, each fit
    starting from the last. With ``folds`` (the fold, e.g. the recording, of each training
    sample), each step's ``C`` is the one of the best cross-entropy on each fold by the fit on
    the others (leave one fold out), and the regressions are fitted on the samples of
    ``fit_mask`` (all of ``train`` by default). With
    ``step_C`` (a ``C`` per step), or a single ``C`` in ``Cs``, each step is fitted with its
    own, without a choice. Returns ``(coef (horizon * classes, in), intercept (horizon *
    classes,), C (horizon,))``, with the classes of each step together.
    """
    Cs = sorted(float(c) for c in Cs)
    features, codes = train[0].float(), train[1]
    horizon = codes.shape[1]
    if step_C is None and len(Cs) == 1:  # nothing to choose
        step_C = np.full(horizon, Cs[0])
    if folds is not None and step_C is None:
        scores = np.zeros((len(Cs), horizon))
        for fold in np.unique(folds):
            held = torch.as_tensor(folds == fold)
            for i, (_, weight, bias) in enumerate(
                    _logistic_path(features[~held], codes[~held], n_classes, Cs, max_iter)):
                with torch.no_grad():
                    scores[i] += _cross_entropy(features[held], codes[held], weight, bias, n_classes).numpy()
        step_C = np.asarray(Cs)[scores.argmin(axis=0)]
    if fit_mask is not None:
        features, codes = features[torch.as_tensor(fit_mask)], codes[torch.as_tensor(fit_mask)]
    if step_C is not None:
        Cs = sorted(set(float(c) for c in step_C))
    elif valid is None:
        Cs = [Cs[len(Cs) // 2]]
    best = [np.inf] * horizon, torch.zeros(horizon * n_classes, features.shape[1]), \
        torch.zeros(horizon * n_classes), np.zeros(horizon)
    for C, weight, bias in _logistic_path(features, codes, n_classes, Cs, max_iter):
        with torch.no_grad():
            if step_C is not None:  # the steps of this C
                scores = np.where(np.asarray(step_C) == C, -np.inf, np.inf)
            elif valid is not None:
                scores = _cross_entropy(valid[0].float(), valid[1], weight, bias, n_classes)
            else:
                scores = [0.0] * horizon
            for step, score in enumerate(scores):
                if score < best[0][step]:
                    columns = slice(step * n_classes, (step + 1) * n_classes)
                    best[0][step] = float(score)
                    best[1][columns] = weight[:, columns].T
                    best[2][columns] = bias[columns]
                    best[3][step] = C
    return best[1:]
