"""Windowing and body-weight normalization transformers."""

import numpy as np
import pandas as pd
import pytest
from sklearn.utils.estimator_checks import check_estimator

from sklearn_gmoe.channels import CHANNELS, WRENCHES
from sklearn_gmoe.preprocessing import (BodyWeightNormalizer, RunningStandardizer, SlidingWindows,
                                       WindowSummary, segment_starts)


@pytest.mark.parametrize(
    "estimator",
    [SlidingWindows(), SlidingWindows(window=3, direction="future"), BodyWeightNormalizer(columns=[0]),
     WindowSummary(1)],
    ids=["past", "future", "bodyweight", "summary"],
)
def test_sklearn_checks(estimator):
    expected = {}
    if isinstance(estimator, SlidingWindows):
        # A window is made of neighbouring rows: reordering the frames must change it.
        expected["check_methods_sample_order_invariance"] = "windows depend on the frame order"
        expected["check_methods_subset_invariance"] = "windows depend on the neighbouring frames"
    check_estimator(estimator, expected_failed_checks=expected)


def test_segment_starts_follow_changes_of_group():
    starts, stops = segment_starts(6, groups=[7, 7, 3, 3, 3, 7])
    assert starts.tolist() == [0, 0, 2, 2, 2, 5]
    assert stops.tolist() == [2, 2, 5, 5, 5, 6]


def test_segment_starts_rejects_groups_of_another_length():
    with pytest.raises(ValueError, match=r"expected 4 values, got shape \(3,\)"):
        segment_starts(4, groups=[0, 0, 1])


def test_past_windows_end_at_their_frame_and_pad_with_the_earliest_frame():
    X = np.arange(10.0)[:, None] * [1.0, 10.0]
    windows = SlidingWindows(window=3).fit_transform(X)
    assert windows.shape == (10, 3, 2)
    np.testing.assert_array_equal(windows[5, :, 0], [3, 4, 5])
    np.testing.assert_array_equal(windows[0, :, 0], [0, 0, 0])
    np.testing.assert_array_equal(windows[1, :, 0], [0, 0, 1])
    np.testing.assert_array_equal(windows[5, :, 1], [30, 40, 50])


def test_future_windows_start_after_their_frame_and_pad_with_the_latest_frame():
    X = np.arange(10.0)[:, None]
    windows = SlidingWindows(window=3, direction="future").fit_transform(X)
    np.testing.assert_array_equal(windows[2, :, 0], [3, 4, 5])
    np.testing.assert_array_equal(windows[8, :, 0], [9, 9, 9])


def test_windows_never_cross_a_recording_boundary():
    X = np.arange(8.0)[:, None]
    groups = [0, 0, 0, 0, 1, 1, 1, 1]
    past = SlidingWindows(window=3).fit(X)
    future = SlidingWindows(window=2, direction="future").fit(X)
    np.testing.assert_array_equal(past.transform(X, groups)[4, :, 0], [4, 4, 4])
    np.testing.assert_array_equal(past.transform(X, groups)[5, :, 0], [4, 4, 5])
    np.testing.assert_array_equal(future.transform(X, groups)[3, :, 0], [3, 3])
    _, complete_past = past.window_indices(8, groups)
    _, complete_future = future.window_indices(8, groups)
    assert complete_past.tolist() == [False, False, True, True, False, False, True, True]
    assert complete_future.tolist() == [True, True, False, False, True, True, False, False]


def test_windows_check_channels_at_transform():
    windows = SlidingWindows().fit(pd.DataFrame({"a": [1.0, 2.0], "b": [3.0, 4.0]}))
    with pytest.raises(ValueError, match="same order"):
        windows.transform(pd.DataFrame({"b": [1.0], "a": [2.0]}))


def _frames():
    rng = np.random.RandomState(0)
    return pd.DataFrame(rng.randn(4, len(CHANNELS)) * 100, columns=CHANNELS)


def test_body_weight_divides_only_the_wrenches():
    X = _frames()
    out = BodyWeightNormalizer(mass=80.0, g=10.0).fit_transform(X)
    assert isinstance(out, pd.DataFrame)
    assert list(out.columns) == list(CHANNELS)
    pd.testing.assert_frame_equal(out[list(WRENCHES)], X[list(WRENCHES)] / 800.0)
    others = [c for c in CHANNELS if c not in WRENCHES]
    pd.testing.assert_frame_equal(out[others], X[others])


def test_body_weight_inverse_restores_the_frames():
    X = _frames()
    normalizer = BodyWeightNormalizer(mass=79.0).fit(X)
    pd.testing.assert_frame_equal(normalizer.inverse_transform(normalizer.transform(X)), X)


def test_body_weight_keeps_names_with_set_output_and_takes_the_paper_order_for_arrays():
    X = _frames()
    by_name = BodyWeightNormalizer().set_output(transform="pandas").fit_transform(X)
    assert list(by_name.columns) == list(CHANNELS)
    by_order = BodyWeightNormalizer().fit_transform(X.to_numpy())
    np.testing.assert_allclose(by_order, by_name.to_numpy())


def test_body_weight_needs_to_know_the_wrench_channels():
    with pytest.raises(ValueError, match="pass columns="):
        BodyWeightNormalizer().fit(np.ones((3, 5)))
    with pytest.raises(ValueError, match=r"not in the columns of X: \['l_shoe_fq'\]"):
        BodyWeightNormalizer(columns=["l_shoe_fq"]).fit(_frames())
    with pytest.raises(ValueError, match="mass"):
        BodyWeightNormalizer(mass=-1.0).fit(_frames())


def test_a_channel_index_out_of_range_is_shown_as_a_plain_number():
    from sklearn_gmoe.preprocessing import resolve_channels

    with pytest.raises(ValueError, match=r"targets has 200, not a channel name or an index < 10") \
            as error:
        resolve_channels(np.array([1, 200]), None, 10, "targets")
    assert "np.int64" not in str(error.value)


def test_recordings_are_runs_of_equal_groups_numbered_in_row_order():
    from sklearn_gmoe.preprocessing import recording_numbers, segment_starts

    groups = ["b", "b", "a", "a", "a", "b", 7]
    numbers = recording_numbers(groups, 7)
    assert numbers.tolist() == [0, 0, 1, 1, 1, 2, 3]  # "b" again later: a recording of its own
    # the recordings whose starts segment_starts gives, windows and targets staying inside them
    starts, _ = segment_starts(7, groups)
    assert np.array_equal(np.unique(starts, return_inverse=True)[1], numbers)
    assert recording_numbers(None, 3).tolist() == [0, 0, 0] and len(recording_numbers([], 0)) == 0
    with pytest.raises(ValueError, match="expected 3 values"):
        recording_numbers(["a"], 3)


def _running_by_definition(frames, prior):
    """Each frame standardized by the mean and variance of the frames so far with ``prior``
    frames of mean 0 and variance 1 before them, written from the definition frame by frame."""
    out = []
    for i in range(len(frames)):
        seen = frames[: i + 1]
        count = prior + i + 1
        mean = seen.sum(0) / count
        variance = (prior + np.square(seen).sum(0)) / count - mean ** 2
        out.append((frames[i] - mean) / np.sqrt(np.maximum(variance, 0.01)))
    return np.array(out)


def test_running_standardizer_follows_its_definition_and_restarts_each_recording():
    rng = np.random.default_rng(0)
    frames = rng.normal(3.0, 2.0, size=(30, 2))
    groups = np.repeat(["a", "b"], [12, 18])
    out = RunningStandardizer(prior=5).transform(frames, groups)
    np.testing.assert_allclose(out[:12], _running_by_definition(frames[:12], 5), rtol=1e-12)
    np.testing.assert_allclose(out[12:], _running_by_definition(frames[12:], 5), rtol=1e-12)
    # a long recording ends near its own standardization
    long = rng.normal(3.0, 2.0, size=(5000, 1))
    last = RunningStandardizer(prior=5).transform(long)[-1000:]
    assert abs(last.mean()) < 0.1 and abs(last.std() - 1) < 0.1


def test_running_standardizer_online_uses_no_future_frame():
    rng = np.random.default_rng(1)
    frames = rng.normal(size=(40, 3))
    batch = RunningStandardizer(prior=10).transform(frames)
    online = RunningStandardizer(prior=10)
    np.testing.assert_allclose([online.push(frame) for frame in frames], batch, rtol=1e-12)
    changed = frames.copy()
    changed[25:] += 100.0  # later frames change: the earlier ones' standardization does not
    np.testing.assert_array_equal(RunningStandardizer(prior=10).transform(changed)[:25], batch[:25])
    online.reset()  # a new recording
    np.testing.assert_allclose(online.push(frames[0]), batch[0], rtol=1e-12)
