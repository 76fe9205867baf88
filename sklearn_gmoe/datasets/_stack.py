"""Several recordings stacked into the ``(X, y, groups)`` that the estimators take."""

from collections.abc import Mapping

import numpy as np
import pandas as pd

__all__ = ["stack_recordings"]


def stack_recordings(recordings, *, ignore_index=False):
    """Stack recordings one after the other into ``(X, y, groups)``.

    The estimators take several recordings as one ``X`` with ``groups``, the recording of each
    frame, so that no input window and no forecast crosses from one recording into the next
    (see :func:`~sklearn_gmoe.preprocessing.segment_starts`). The channels of every recording
    are put in the order of the first recording's; a recording with other channels (one
    missing, or one more) is an error that names it.

    Parameters
    ----------
    recordings : sequence of (X, y) pairs, or dict of them by name
        The recordings in the order to stack them: ``X`` a DataFrame of frames (or an array,
        whose columns are then numbered), ``y`` the action label of each frame or None, as
        :func:`load_recording` and :func:`make_recording` return them. A dict's keys name the
        recordings (the values of ``groups``); a sequence's are numbered 0, 1, ...
    ignore_index : bool, default=False
        Number the rows of the stack 0, 1, ... (a ``RangeIndex``, frames read at the
        estimators' default rate) instead of keeping each recording's index (its time in
        seconds, from which the estimators read the frame rate; it starts again with each
        recording).

    Returns
    -------
    X : DataFrame of shape (n_frames, n_channels)
        The frames of all the recordings, with the first recording's columns.
    y : Series of shape (n_frames,) or None
        Their labels, on the index of ``X``; None where no recording has labels.
    groups : ndarray of shape (n_frames,)
        The name of each frame's recording.

    Raises
    ------
    ValueError
        With no recording; where a recording has other channels than the first, or not one
        label per frame, or no labels while others have them (naming that recording).

    Examples
    --------
    >>> from sklearn_gmoe.datasets import make_recording, stack_recordings
    >>> first = make_recording(duration=2.0, random_state=0)
    >>> second = make_recording(duration=1.0, random_state=1)
    >>> X, y, groups = stack_recordings({"monday": first, "tuesday": second})
    >>> X.shape, y.shape
    ((75, 144), (75,))
    >>> groups[[0, -1]].tolist(), int((groups == "tuesday").sum())
    (['monday', 'tuesday'], 25)
    >>> X, y, groups = stack_recordings([first, (second[0].drop(columns="l_shoe_fz"), None)])
    Traceback (most recent call last):
    ...
    ValueError: Recording 1 has other channels than recording 0: missing ['l_shoe_fz'].
    """
    if isinstance(recordings, Mapping):
        names, pairs = list(recordings), list(recordings.values())
    else:
        pairs = list(recordings)
        names = list(range(len(pairs)))
    if not pairs:
        raise ValueError("stack_recordings needs at least one recording, got none.")
    frames = [X if isinstance(X, pd.DataFrame) else pd.DataFrame(np.asarray(X)) for X, _ in pairs]
    labels = [y for _, y in pairs]
    first, columns, labelled = names[0], frames[0].columns, labels[0] is not None
    for name, X, y in zip(names, frames, labels):
        if set(X.columns) != set(columns):
            differences = {"missing": [c for c in columns if c not in set(X.columns)],
                           "extra": [c for c in X.columns if c not in set(columns)]}
            said = "; ".join(f"{what} {cols!r}" for what, cols in differences.items() if cols)
            raise ValueError(f"Recording {name!r} has other channels than recording {first!r}: "
                             f"{said}.")
        if (y is not None) != labelled:
            raise ValueError(f"Recording {name!r} has {'no ' * labelled}labels (y) and recording "
                             f"{first!r} {'has' if labelled else 'none'}: give the labels of "
                             f"every recording, or of none.")
        if y is not None and len(y) != len(X):
            raise ValueError(f"Recording {name!r} has {len(X)} frames but {len(y)} labels.")
    stacked = pd.concat([X[columns] for X in frames], ignore_index=ignore_index)
    y = None
    if labelled:
        y = pd.concat([y if isinstance(y, pd.Series) else pd.Series(np.asarray(y), index=X.index)
                       for X, y in zip(frames, labels)], ignore_index=ignore_index)
    groups = np.repeat(np.asarray(names), [len(X) for X in frames])
    return stacked, y, groups
