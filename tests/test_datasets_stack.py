"""stack_recordings: several recordings as the (X, y, groups) the estimators take."""

import numpy as np
import pandas as pd
import pytest

from sklearn_gmoe.datasets import make_recording, stack_recordings


@pytest.fixture(scope="module")
def two():
    return make_recording(duration=2.0, random_state=0), make_recording(duration=1.0, random_state=1)


def test_groups_name_the_recording_of_each_frame(two):
    (X0, y0), (X1, y1) = two
    X, y, groups = stack_recordings({"monday": (X0, y0), "tuesday": (X1, y1)})
    assert groups.tolist() == ["monday"] * 50 + ["tuesday"] * 25
    pd.testing.assert_frame_equal(X.iloc[50:], X1)
    assert y.tolist() == y0.tolist() + y1.tolist()
    _, _, numbered = stack_recordings([(X0, y0), (X1, y1)])  # a list: numbered from 0
    assert numbered.tolist() == [0] * 50 + [1] * 25


def test_each_index_is_kept_unless_told_otherwise(two):
    (X0, y0), (X1, y1) = two
    X, y, _ = stack_recordings([(X0, y0), (X1, y1)])
    # the time of each frame in its recording, as the estimators read the frame rate from it
    assert X.index.tolist() == X0.index.tolist() + X1.index.tolist()
    assert y.index.equals(X.index)
    X, y, _ = stack_recordings([(X0, y0), (X1, y1)], ignore_index=True)
    assert isinstance(X.index, pd.RangeIndex) and len(X) == 75 and y.index.equals(X.index)


def test_channels_are_aligned_on_the_first_recordings(two):
    (X0, y0), (X1, y1) = two
    X, _, _ = stack_recordings([(X0, y0), (X1[X1.columns[::-1]], y1)])
    assert X.columns.equals(X0.columns)
    np.testing.assert_array_equal(X.iloc[50:].to_numpy(), X1.to_numpy())


def test_a_recording_with_other_channels_is_named(two):
    (X0, y0), (X1, y1) = two
    with pytest.raises(ValueError, match=r"Recording 'tuesday' has other channels than recording "
                                         r"'monday': missing \['l_shoe_fz'\]; extra \['mass'\]\."):
        stack_recordings({"monday": (X0, y0),
                          "tuesday": (X1.drop(columns="l_shoe_fz").copy().assign(mass=70.0), y1)})


def test_labels_of_every_recording_or_of_none(two):
    (X0, y0), (X1, y1) = two
    X, y, groups = stack_recordings([(X0, None), (X1, None)])
    assert y is None and len(X) == len(groups) == 75
    with pytest.raises(ValueError, match="Recording 1 has no labels"):
        stack_recordings([(X0, y0), (X1, None)])
    with pytest.raises(ValueError, match="Recording 1 has 25 frames but 24 labels"):
        stack_recordings([(X0, y0), (X1, y1.iloc[1:])])
    with pytest.raises(ValueError, match="at least one recording"):
        stack_recordings([])


def test_labels_as_arrays_take_the_frames_index(two):
    (X0, y0), (X1, y1) = two
    _, y, _ = stack_recordings([(X0, y0.to_numpy()), (X1, list(y1))])
    assert y.tolist() == y0.tolist() + y1.tolist()
