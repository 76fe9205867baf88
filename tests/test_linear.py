"""The closed-form linear paths: the experts' shared ridge regression of the change and the gate's logistic regression, with their penalties chosen on validation."""

import numpy as np
import torch


def test_the_linear_path_is_a_ridge_regression_of_the_change(recording, small):
    from sklearn.linear_model import Ridge

    from sklearn_gmoe.linear import ridge_features

    X, y = recording
    est = small("gmoe", window=3, max_epochs=1, refit=False).fit(X, y)  # the path training starts from
    assert est.linear_alpha_ in est.alphas
    Z = est.units_.to_inputs(X.to_numpy())[0].astype(np.float64)
    targets = est.target_indices_
    train_end = round(len(X) * 0.8)
    t = np.arange(2, train_end - 5)  # training frames with a full window and horizon
    windows = Z[t[:, None] + np.arange(-2, 1)]
    change = Z[t[:, None] + np.arange(1, 6)][:, :, targets] - Z[t][:, None, targets]
    ridge = Ridge(alpha=est.linear_alpha_).fit(ridge_features(windows, targets), change.reshape(len(t), -1))
    linear = est.module_.linear
    with torch.no_grad():
        path = linear(torch.as_tensor(windows.reshape(len(t), -1), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(path, ridge.predict(ridge_features(windows, targets)), rtol=1e-3, atol=1e-4)
    assert not linear.weight.requires_grad  # fixed while the experts train


def test_the_linear_gate_is_a_logistic_regression_of_the_actions(recording, small):
    from sklearn.linear_model import LogisticRegression

    X, y = recording
    # One horizon step, so that the gate's linear path is one scikit-learn LogisticRegression.
    est = small("gmoe", window=2, horizon=1, Cs=(0.01,), max_epochs=1, validation_fraction=0.0,
                experts_per_action=2).fit(X, y)
    np.testing.assert_array_equal(est.gate_C_, [0.01])
    Z = est.units_.to_inputs(X.to_numpy())[0].astype(np.float64)
    t = np.arange(1, len(X) - 1)  # frames with a full window and horizon
    windows = Z[t[:, None] + np.arange(-1, 1)].reshape(len(t), -1)
    codes = np.searchsorted(est.classes_, np.asarray(y)[t + 1])
    logistic = LogisticRegression(C=0.01, max_iter=1000, tol=1e-8).fit(windows, codes)
    gate = est.module_.gate.linear
    with torch.no_grad():
        logits = gate(torch.as_tensor(windows, dtype=torch.float32)).numpy().astype(np.float64)
    # Both experts of an action carry its logit: summed, their weights are its probability.
    np.testing.assert_array_equal(logits[:, 0::2], logits[:, 1::2])
    proba = np.exp(logits[:, 0::2]) / np.exp(logits[:, 0::2]).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(proba, logistic.predict_proba(windows), atol=1e-3)
    assert not gate.weight.requires_grad  # fixed while the gate's dense layers train


def test_the_linear_gate_penalty_is_chosen_on_validation(recording, small):
    from sklearn_gmoe.linear import fit_logistic

    X, y = recording
    est = small("gmoe", Cs=(1e-4, 0.1), max_epochs=1).fit(X, y)
    # The weaker penalty forecasts the actions of this recording far better at every step (as
    # the fit shows on its validation part): an all-but-flat gate is never chosen.
    np.testing.assert_array_equal(est.gate_C_, [0.1] * est.horizon)
    features = torch.randn(50, 3)
    codes = torch.zeros(50, 2, dtype=torch.int64)
    _, _, C = fit_logistic((features, codes), None, 2, (10.0, 0.1, 1.0))
    np.testing.assert_array_equal(C, [1.0, 1.0])  # without validation, the middle one


def test_each_step_of_the_linear_gate_has_its_own_penalty():
    from sklearn_gmoe.linear import fit_logistic

    # Step 0's action follows the first feature, step 1's is noise: on validation, step 0 wants
    # the weak penalty, step 1 the strong one (its best gate is the class prior).
    generator = torch.Generator().manual_seed(0)
    # 30 features for 100 training samples: the weak penalty fits step 1's noise.
    features = torch.randn(400, 30, generator=generator)
    codes = torch.stack([(features[:, 0] > 0).long(), torch.randint(0, 2, (400,), generator=generator)], 1)
    train, valid = (features[:100], codes[:100]), (features[100:], codes[100:])
    coef, intercept, C = fit_logistic(train, valid, 2, (1e-4, 10.0))
    np.testing.assert_array_equal(C, [10.0, 1e-4])
    assert abs(coef[1, 0] - coef[0, 0]) > 1.0  # step 0: a steep boundary on the first feature
    assert float(coef[2:].abs().max()) < 1e-2  # step 1: all but flat


def test_fit_ridge_is_scikit_learns_ridge_for_the_alpha_of_the_best_validation_mae():
    from sklearn.linear_model import Ridge

    from sklearn_gmoe.linear import fit_ridge

    rng = np.random.default_rng(0)
    features = rng.normal(size=(120, 6))
    targets = features @ rng.normal(size=(6, 3)) + 0.5 + rng.normal(scale=2.0, size=(120, 3))
    train, valid = (features[:80], targets[:80]), (features[80:], targets[80:])
    alphas = (0.01, 10.0, 1e4)
    coef, intercept, alpha = fit_ridge(*train, valid, alphas)
    maes = {a: np.abs(Ridge(alpha=a).fit(*train).predict(valid[0]) - valid[1]).mean() for a in alphas}
    assert alpha == min(maes, key=maes.get)
    ridge = Ridge(alpha=alpha).fit(*train)
    np.testing.assert_allclose(coef, ridge.coef_, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(intercept, ridge.intercept_, rtol=1e-8)
    # without validation samples, generalized cross-validation chooses
    from sklearn.linear_model import RidgeCV

    _, _, alpha = fit_ridge(*train, None, alphas)
    assert alpha == RidgeCV(alphas=alphas).fit(*train).alpha_


def test_the_ridge_from_the_sums_of_chunks_is_scikit_learns_ridge_on_all_samples():
    from sklearn.linear_model import Ridge

    from sklearn_gmoe.linear import ridge_from_sums, ridge_sums

    rng = np.random.default_rng(3)
    # features far from zero on average: the centering from sums must still be exact
    features = rng.normal(size=(150, 5)) + 4.0
    targets = features @ rng.normal(size=(5, 2)) - 1.0 + rng.normal(size=(150, 2))
    chunks = [ridge_sums(features[a:b], targets[a:b]) for a, b in ((0, 64), (64, 128), (128, 150))]
    coef, intercept = ridge_from_sums([sum(terms) for terms in zip(*chunks)], 3.0)
    ridge = Ridge(alpha=3.0).fit(features, targets)
    np.testing.assert_allclose(coef, ridge.coef_, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(intercept, ridge.intercept_, rtol=1e-8)


def test_the_folded_weights_are_the_same_linear_map_of_the_window():
    from sklearn_gmoe.linear import fold_ridge_features, ridge_features

    rng = np.random.default_rng(1)
    windows = rng.normal(size=(7, 3, 4))  # 7 windows of 3 frames of 4 channels
    targets = [0, 2]
    coef = rng.normal(size=(5, 4 * 4))  # 5 outputs on (window + 1) x channels features
    weight = fold_ridge_features(coef, 3, 4, targets)
    np.testing.assert_allclose(windows.reshape(7, -1) @ weight.T,
                               ridge_features(windows, targets) @ coef.T, rtol=1e-12, atol=1e-12)
    # the features: target channels relative to the last frame, then the last frame
    features = ridge_features(windows, targets).reshape(7, 4, 4)
    np.testing.assert_allclose(features[:, :3, targets], windows[:, :, targets] - windows[:, -1:, targets])
    np.testing.assert_array_equal(features[:, :3, [1, 3]], windows[:, :, [1, 3]])
    np.testing.assert_array_equal(features[:, 3], windows[:, -1])


def test_penalties_by_leaving_out_each_recording():
    from sklearn.linear_model import Ridge

    from sklearn_gmoe.linear import fit_logistic, fit_ridge

    rng = np.random.default_rng(2)
    features = rng.normal(size=(90, 5))
    # three recordings, each with an offset of its own that a weak penalty fits into the slopes
    folds = np.repeat([0, 1, 2], 30)
    targets = features[:, :2] + 3.0 * folds[:, None] * features[:, 1:3] + rng.normal(size=(90, 2))
    alphas = (0.1, 100.0)
    coef, intercept, alpha = fit_ridge(features, targets, None, alphas, folds=folds)
    errors = {a: sum(np.abs(Ridge(alpha=a).fit(features[folds != f], targets[folds != f])
                            .predict(features[folds == f]) - targets[folds == f]).sum() for f in range(3))
              for a in alphas}
    assert alpha == min(errors, key=errors.get)
    np.testing.assert_allclose(coef, Ridge(alpha=alpha).fit(features, targets).coef_, rtol=1e-8)

    x = torch.as_tensor(features, dtype=torch.float32)
    codes = torch.stack([(x[:, 0] > 0).long(), torch.as_tensor(folds == 2).long()], 1)  # step 1: the recording
    _, _, C = fit_logistic((x, codes), None, 2, (1e-4, 10.0), folds=folds)
    # step 0 generalizes across recordings (weak penalty); step 1's action never appears in two
    # recordings of a fold's training part, so nothing carries to the held-out one
    assert C[0] == 10.0
    given = fit_logistic((x, codes), None, 2, (1e-4, 10.0), step_C=[10.0, 1e-4])
    np.testing.assert_array_equal(given[2], [10.0, 1e-4])
    alone = fit_logistic((x, codes[:, :1]), None, 2, (10.0,))

    def proba(coef, intercept):
        return torch.softmax(x @ coef[:2].T + intercept[:2], dim=1).numpy()

    # step 0 as if fitted alone (both by L-BFGS stopped after 40 iterations: to 1e-3)
    np.testing.assert_allclose(proba(*given[:2]), proba(*alone[:2]), atol=1e-3)


def test_refit_fits_the_linear_path_on_every_frame(recording, small):
    from sklearn.linear_model import Ridge

    from sklearn_gmoe.linear import ridge_features

    X, y = recording
    est = small("gmoe", window=3, max_epochs=1, refit=True, uncertainty=False).fit(X, y)
    Z = est.units_.to_inputs(X.to_numpy())[0].astype(np.float64)
    targets, cut = est.target_indices_, round(len(X) * 0.8)
    # the training part's windows and the validation part's, each inside its own part
    t = np.r_[np.arange(2, cut - 5), np.arange(cut + 2, len(X) - 5)]
    windows = Z[t[:, None] + np.arange(-2, 1)]
    change = Z[t[:, None] + np.arange(1, 6)][:, :, targets] - Z[t][:, None, targets]
    ridge = Ridge(alpha=est.linear_alpha_).fit(ridge_features(windows, targets), change.reshape(len(t), -1))
    with torch.no_grad():
        path = est.module_.linear(torch.as_tensor(windows.reshape(len(t), -1), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(path, ridge.predict(ridge_features(windows, targets)), rtol=1e-3, atol=1e-4)


def _delayed_recordings(n_recordings=3, n_frames=240, delay=8, seed=0):
    """Recordings whose target channel ``b`` is channel ``a`` ``delay`` frames late: its next
    5 frames are in ``a``'s last 8, which a window of 3 frames cannot see."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    frames, labels, groups = [], [], []
    for recording in range(n_recordings):
        a = np.convolve(rng.normal(size=n_frames + delay + 4), np.ones(5) / 5, mode="valid")
        b = a[: n_frames]
        frames.append(np.c_[a[delay : delay + n_frames], b, rng.normal(size=(n_frames, 2))])
        labels.append(np.where(np.arange(n_frames) // 40 % 2, "lift", "walk"))
        groups.append(np.full(n_frames, recording))
    X = pd.DataFrame(np.concatenate(frames), columns=["a", "b", "noise_1", "noise_2"])
    return X, np.concatenate(labels), np.concatenate(groups)


def test_linear_window_auto_is_chosen_by_held_out_recordings_only():
    """"auto": with validation by recordings, the longer window that sees the delayed channel
    (10 or 15 frames, of LINEAR_WINDOWS: 25 does no better); with validation in time, or an
    int, no choice."""
    from sklearn_gmoe import GMoERegressorClassifier
    from sklearn_gmoe.estimator import LINEAR_WINDOWS

    X, y, groups = _delayed_recordings()
    params = dict(window=3, horizon=5, targets=["b"], gate_hidden=(8,), expert_hidden=4, max_epochs=1,
                  alphas=(1.0,), uncertainty=False, random_state=0, gate="network")  # its window: 3
    by_recording = GMoERegressorClassifier(**params).fit(X, y, groups=groups)
    assert by_recording.validation_ == "recordings"
    assert by_recording.linear_window_ in (10, 15) and {10, 15} <= set(LINEAR_WINDOWS)
    assert by_recording.input_window_ == by_recording.linear_window_
    assert by_recording.module_.linear.in_features == by_recording.linear_window_ * 4
    assert by_recording.module_.gate.dense[1].in_features == 3 * 4  # the gate reads the window
    in_time = GMoERegressorClassifier(**params, validation="time").fit(X, y, groups=groups)
    assert in_time.linear_window_ == in_time.input_window_ == 3
    given = GMoERegressorClassifier(**params, linear_window=6).fit(X, y, groups=groups)
    assert given.linear_window_ == given.input_window_ == 6
    shorter = GMoERegressorClassifier(**params, linear_window=2).fit(X, y, groups=groups)
    assert shorter.linear_window_ == 2 and shorter.input_window_ == 3

    # The longer window forecasts the delayed channel on a recording none of them saw.
    X_new, _, _ = _delayed_recordings(n_recordings=1, seed=1)
    truth = X_new["b"].to_numpy()[np.arange(20, 230)[:, None] + np.arange(1, 6)]
    errors = [np.abs(est.predict(X_new)[20:230, :, 0] - truth).mean() for est in (by_recording, in_time)]
    assert errors[0] < 0.5 * errors[1]


def test_linear_window_must_be_a_positive_int_or_auto(recording, small):
    import pytest

    X, y = recording
    for bad in (0, "long", 2.5):
        with pytest.raises(ValueError, match="linear_window"):
            small("gmoe", linear_window=bad).fit(X.iloc[:200], y.iloc[:200])


def test_a_single_penalty_of_the_linear_gate_is_used_at_every_step():
    from sklearn_gmoe.linear import fit_logistic

    generator = torch.Generator().manual_seed(0)
    features = torch.randn(120, 4, generator=generator)
    codes = torch.stack([(features[:, 0] > 0).long(), (features[:, 1] > 0).long()], 1)
    folds = np.repeat([0, 1, 2], 40)
    mask = folds < 2
    # one C: no choice, with or without folds, and the fit uses the samples of fit_mask only
    coef, intercept, C = fit_logistic((features, codes), None, 2, (0.5,), folds=folds,
                                      fit_mask=mask)
    np.testing.assert_array_equal(C, [0.5, 0.5])
    alone = fit_logistic((features[torch.as_tensor(mask)], codes[torch.as_tensor(mask)]), None, 2,
                         (0.5,))
    np.testing.assert_array_equal(coef, alone[0])
    np.testing.assert_array_equal(intercept, alone[1])
    everything = fit_logistic((features, codes), None, 2, (0.5,))[0]
    assert not torch.equal(coef, everything)  # the held-out recording was left out


def test_the_gates_penalty_follows_the_validation(recording, small):
    X, y = recording
    X, y = X.iloc[:900], y.iloc[:900]
    by_recording = small("gmoe", max_epochs=1).fit(X, y, groups=np.repeat(["a", "b", "c"], 300))
    # held out whole recordings: 0.1 at every step, nothing chosen
    np.testing.assert_array_equal(by_recording.gate_C_, [0.1] * by_recording.horizon)
    # one recording: each step's choice of (0.01, 0.1, 1) on the time tail, as when asked
    X, y = X.iloc[:300], y.iloc[:300]
    by_time = small("gmoe", max_epochs=1).fit(X, y)
    grid = small("gmoe", max_epochs=1, Cs=(1.0, 0.01, 0.1)).fit(X, y)
    np.testing.assert_array_equal(by_time.gate_C_, grid.gate_C_)
    assert set(by_time.gate_C_) <= {0.01, 0.1, 1.0} and set(by_time.gate_C_) != {0.1}



def test_the_logistic_path_is_fitted_on_every_kth_window_beyond_its_bound(recording, small, monkeypatch):
    from sklearn_gmoe import estimator
    from sklearn_gmoe.linear import fit_logistic

    seen = []

    def recorded(train, valid, *args, **kwargs):
        seen.append((train[0].numpy().copy(), None if valid is None else len(valid[0])))
        return fit_logistic(train, valid, *args, **kwargs)

    monkeypatch.setattr(estimator, "fit_logistic", recorded)
    monkeypatch.setattr(estimator, "LOGISTIC_WINDOWS", 100)
    X, y = recording
    est = small("gmoe", window=3, max_epochs=1, refit=False).fit(X.iloc[:600], y.iloc[:600])
    (features, n_valid), = seen
    # the training part, frames 0-479: windows of 3 frames ending at t = 2 ... 474 (horizon 5),
    # 473 of them; every 5th (ceil(473 / 100)) is t = 2, 7, ..., 472
    ends = np.arange(2, 475, 5)
    Xs = est.units_.to_inputs(X.to_numpy()[:600])[0]
    expected = np.stack([Xs[t - 2 : t + 1].ravel() for t in ends])
    np.testing.assert_allclose(features, expected, rtol=1e-6, atol=1e-6)
    assert n_valid <= 100
