"""Windows and mini-batches: training windows stay inside their recording and before validation, batches are shuffled and never hold one window."""

import numpy as np
import pytest
from skorch.callbacks import Callback


def test_no_training_batch_holds_a_single_window():
    from sklearn_gmoe.windows import NoSingletonBatches

    for n in range(1, 100):
        batches = list(NoSingletonBatches(range(n), 32))
        assert min(len(b) for b in batches) >= 2, n
        assert len(batches) == -(-n // 32)
        if n > 1:  # every window once
            assert sorted(i for b in batches for i in b) == list(range(n))


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
@pytest.mark.parametrize("n_windows", [1, 33, 65])
def test_fit_works_when_the_last_batch_would_hold_one_window(recording, kind, n_windows, small):
    X, y = recording
    # window 5 and horizon 5: a recording of n frames has n - 9 full windows
    n = n_windows + 9
    est = small(kind, max_epochs=1, validation_fraction=0.0, batch_size=32).fit(X.iloc[:n], y.iloc[:n])
    # batch normalization trained on every window, none in a batch of its own
    sizes = [batch["train_batch_size"] for batch in est.history_[-1, "batches"]]
    assert min(sizes) >= 2 and sum(sizes) == max(n_windows, 2)


class _DatasetSizes(Callback):
    def on_train_begin(self, net, **kwargs):
        self.sizes = None

    def on_epoch_begin(self, net, dataset_train=None, dataset_valid=None, **kwargs):
        self.sizes = (len(dataset_train), len(dataset_valid))


def test_training_windows_stay_inside_recordings_and_before_validation(recording, small):
    X, y = recording
    X, y = X.iloc[:1000], y.iloc[:1000]
    groups = np.repeat([0, 1], [300, 700])
    sizes = _DatasetSizes()
    est = small("gmoe", max_epochs=1, validation="time", callbacks=[("sizes", sizes)])
    est.fit(X, y, groups=groups)
    # validation = last 200 frames; window 5 and horizon 5 need 9 frames beyond each start
    assert sizes.sizes == ((300 - 9) + (500 - 9), 200 - 9) and est.validation_ == "time"


class _FirstBatches(Callback):
    def initialize(self):
        self.batches = []
        return self

    def on_batch_begin(self, net, batch=None, training=False, **kwargs):
        if training and len(self.batches) < len(net.history_):
            self.batches.append(batch[0].clone())


def test_mini_batches_are_shuffled_every_epoch(recording, small):
    X, y = recording
    first = _FirstBatches()
    est = small("gmoe", callbacks=[("first", first)]).fit(X, y)
    n = est.batch_size  # the first batch in order would be the windows ending at frames 4 ...
    in_order = est.scaler_.transform(X.to_numpy()[: 4 + n]).astype(np.float32)
    assert not np.allclose(first.batches[0].numpy()[:, -1], in_order[4 : 4 + n])
    assert not np.allclose(first.batches[0], first.batches[1])


def test_forward_chunks_are_one_forward_pass_cut_in_chunks(fitted, recording, monkeypatch):
    from sklearn_gmoe import windows

    X, _ = recording
    Xs, _ = fitted.units_.to_inputs(X.to_numpy()[:50])
    rows = np.arange(46)[:, None] + np.arange(5)  # 46 windows of 5 frames
    whole = list(windows.forward_chunks(fitted.module_, Xs, rows))
    monkeypatch.setattr(windows, "PREDICT_CHUNK", 20)
    chunks = list(windows.forward_chunks(fitted.module_, Xs, rows))
    assert [part for part, _ in chunks] == [slice(0, 20), slice(20, 40), slice(40, 46)]
    for field in ("log_proba", "motion", "variance"):
        np.testing.assert_allclose(np.concatenate([getattr(out, field) for _, out in chunks]),
                                   getattr(whole[0][1], field), rtol=1e-5, atol=1e-6)
    gate_only = list(windows.forward_chunks(fitted.module_, Xs, rows, motion=False))
    assert gate_only[-1][1].motion is None
    np.testing.assert_allclose(np.concatenate([out.log_proba for _, out in gate_only]),
                               whole[0][1].log_proba, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("steps", [[0], [6], [1.0], [], [[1, 2]]])
def test_horizon_steps_outside_the_horizon_are_an_error(steps):
    from sklearn_gmoe.windows import horizon_steps

    with pytest.raises(ValueError, match="steps must be horizon steps from 1 to 5"):
        horizon_steps(steps, 5)
    assert list(horizon_steps(None, 3)) == [0, 1, 2]


class _EpochWindows(Callback):
    """The training windows of each epoch, by their bytes."""

    def on_train_begin(self, net, **kwargs):
        self.epochs = []

    def on_epoch_begin(self, net, **kwargs):
        self.epochs.append([])

    def on_batch_begin(self, net, batch=None, training=False, **kwargs):
        if training:
            self.epochs[-1].extend(window.numpy().tobytes() for window in batch[0])


def test_epoch_windows_bounds_each_epoch_with_a_new_draw(recording, small):
    X, y = recording
    seen = _EpochWindows()
    est = small("gmoe", max_epochs=3, validation_fraction=0.0, batch_size=16, epoch_windows=100,
                callbacks=[("seen", seen)]).fit(X.iloc[:600], y.iloc[:600])
    every = _EpochWindows()
    small("gmoe", max_epochs=1, validation_fraction=0.0, callbacks=[("seen", every)]).fit(
        X.iloc[:600], y.iloc[:600])
    all_windows = set(every.epochs[0])
    for epoch in seen.epochs:  # 100 distinct training windows an epoch
        assert len(epoch) == 100 and len(set(epoch)) == 100 and set(epoch) <= all_windows
    assert len(set(seen.epochs[0]) | set(seen.epochs[1]) | set(seen.epochs[2])) > 150
    assert [sum(b["train_batch_size"] for b in row["batches"]) for row in est.history_] == [100] * 3


def test_epoch_windows_above_the_training_windows_changes_nothing(recording, small):
    X, y = recording
    X, y = X.iloc[:600], y.iloc[:600]
    bounded = small("gmoe", max_epochs=2, epoch_windows=10_000, random_state=0).fit(X, y)
    every = small("gmoe", max_epochs=2, epoch_windows=None, random_state=0).fit(X, y)
    np.testing.assert_array_equal(bounded.predict(X), every.predict(X))


def test_the_spreads_train_on_a_draw_of_distinct_windows():
    import torch

    from sklearn_gmoe.uncertainty import _at_most
    from sklearn_gmoe.windows import WindowDataset

    windows = np.arange(50 * 2 * 3, dtype=float).reshape(50, 2, 3)
    data = WindowDataset(windows, np.arange(50)[:, None].repeat(4, 1), np.zeros((50, 4, 1)))
    torch.manual_seed(0)
    drawn = _at_most(data, 20)
    assert len(drawn) == 20 and len(torch.unique(drawn.actions[:, 0])) == 20
    # each window keeps its own actions
    np.testing.assert_array_equal(drawn.windows[:, 0, 0].numpy() / 6, drawn.actions[:, 0].numpy())
    assert _at_most(data, 50) is data and _at_most(data, None) is data
