"""Transformers for wearable-sensor recordings: windows of frames and body-weight normalization.

A recording is a 2-D array of frames, one row per time step in time order. Several recordings
can be stacked; ``groups`` then gives the recording of each row, and no window ever mixes frames
of two recordings (a change of the group value between two consecutive rows is a boundary).
"""

import numbers

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, OneToOneFeatureMixin, TransformerMixin
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from .channels import CHANNELS, WRENCHES

__all__ = ["SlidingWindows", "BodyWeightNormalizer", "segment_starts"]


def segment_starts(n_frames, groups=None):
    """Index of the first frame of the segment (recording) each frame belongs to.

    Parameters
    ----------
    n_frames : int
        Number of frames.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame. A segment is a run of consecutive frames with the same value;
        None means a single recording.

    Returns
    -------
    starts, stops : ndarray of shape (n_frames,)
        For each frame, the index of the first frame of its segment and one past the last.

    Examples
    --------
    >>> starts, stops = segment_starts(5, groups=["a", "a", "b", "b", "b"])
    >>> starts.tolist(), stops.tolist()
    ([0, 0, 2, 2, 2], [2, 2, 5, 5, 5])
    """
    if groups is None:
        return np.zeros(n_frames, dtype=np.intp), np.full(n_frames, n_frames, dtype=np.intp)
    groups = np.asarray(groups)
    if groups.shape != (n_frames,):
        raise ValueError(
            f"groups must have one value per frame: expected shape ({n_frames},), "
            f"got {groups.shape}."
        )
    boundary = np.ones(n_frames, dtype=bool)
    boundary[1:] = groups[1:] != groups[:-1]
    first = np.flatnonzero(boundary)
    segment = np.cumsum(boundary) - 1
    last = np.append(first[1:], n_frames)
    return first[segment], last[segment]


class SlidingWindows(TransformerMixin, BaseEstimator):
    """Turn frames into windows of consecutive frames, ``(n_frames, window, n_channels)``.

    Row ``t`` of the output holds the past frames ``t - window + 1, ..., t`` (``direction="past"``,
    the network input) or the future frames ``t + 1, ..., t + window`` (``direction="future"``,
    the forecast horizon). Where a recording does not reach that far, the window is padded with
    its earliest (past) or latest (future) frame; :meth:`window_indices` tells which windows are
    complete.

    Parameters
    ----------
    window : int, default=5
        Frames per window.
    direction : {"past", "future"}, default="past"
        Whether a window looks back from its frame (including it) or ahead of it (excluding it).

    Attributes
    ----------
    n_features_in_ : int
        Channels per frame seen in :meth:`fit`.
    feature_names_in_ : ndarray of shape (`n_features_in_`,)
        Channel names, when ``X`` had string column names.

    See Also
    --------
    GMoERegressorClassifier : Uses past windows as input and future windows as targets.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.arange(6.0).reshape(3, 2)
    >>> SlidingWindows(window=2).fit_transform(X)[:, :, 0]
    array([[0., 0.],
           [0., 2.],
           [2., 4.]])
    >>> SlidingWindows(window=2, direction="future").fit_transform(X)[:, :, 0]
    array([[2., 4.],
           [4., 4.],
           [4., 4.]])
    """

    _parameter_constraints = {
        "window": [Interval(numbers.Integral, 1, None, closed="left")],
        "direction": [StrOptions({"past", "future"})],
    }

    def __init__(self, window=5, direction="past"):
        self.window = window
        self.direction = direction

    def fit(self, X, y=None):
        """Record the number (and names) of channels.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Frames in time order.
        y : None
            Ignored.

        Returns
        -------
        self : SlidingWindows
        """
        self._validate_params()
        validate_data(self, X, reset=True)
        return self

    def window_indices(self, n_frames, groups=None):
        """Row indices of each window and whether it is complete.

        Parameters
        ----------
        n_frames : int
            Number of frames.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame (see :func:`segment_starts`).

        Returns
        -------
        indices : ndarray of shape (n_frames, window)
            ``indices[t]`` are the rows of the window of frame ``t``, padding included.
        complete : ndarray of shape (n_frames,)
            True where the window needed no padding.
        """
        self._validate_params()
        starts, stops = segment_starts(n_frames, groups)
        frames = np.arange(n_frames)
        if self.direction == "past":
            raw = frames[:, None] + np.arange(1 - self.window, 1)
            return np.maximum(raw, starts[:, None]), raw[:, 0] >= starts
        raw = frames[:, None] + np.arange(1, self.window + 1)
        return np.minimum(raw, stops[:, None] - 1), raw[:, -1] < stops

    def transform(self, X, groups=None):
        """Stack the window of every frame.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Frames in time order.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame; windows never cross a change of recording.

        Returns
        -------
        windows : ndarray of shape (n_frames, window, n_channels)
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        indices, _ = self.window_indices(X.shape[0], groups)
        return X[indices]


class BodyWeightNormalizer(OneToOneFeatureMixin, TransformerMixin, BaseEstimator):
    """Divide the shoe force and torque channels by the body weight, as the paper does.

    Other channels pass through unchanged. A DataFrame comes back as a DataFrame with the same
    columns and index.

    Parameters
    ----------
    mass : float, default=79.0
        Body mass of the subject in kg.
    g : float, default=9.81
        Gravitational acceleration in m/s^2.
    columns : list of str or int, or None, default=None
        Channels to normalize. None takes the shoe wrench channels (``l_shoe_fx`` ... ``r_shoe_tz``)
        by name; for an array without names, it takes the last 12 channels when there are 144
        (the paper's channel order) and is an error otherwise.

    Attributes
    ----------
    columns_ : ndarray of int
        Positions of the normalized channels.
    n_features_in_ : int
        Channels seen in :meth:`fit`.
    feature_names_in_ : ndarray of shape (`n_features_in_`,)
        Channel names, when ``X`` had string column names.

    Examples
    --------
    >>> import pandas as pd
    >>> X = pd.DataFrame({"jRightKnee_roty_val": [0.1, 0.2], "l_shoe_fz": [775.0, 0.0]})
    >>> BodyWeightNormalizer(mass=79.0).fit_transform(X).round(3)
       jRightKnee_roty_val  l_shoe_fz
    0                  0.1        1.0
    1                  0.2        0.0
    """

    _parameter_constraints = {
        "mass": [Interval(numbers.Real, 0, None, closed="neither")],
        "g": [Interval(numbers.Real, 0, None, closed="neither")],
        "columns": [list, tuple, np.ndarray, None],
    }

    def __init__(self, mass=79.0, g=9.81, columns=None):
        self.mass = mass
        self.g = g
        self.columns = columns

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        # A gap stays a gap: NaN passes through, the estimator downstream reports where it is.
        tags.input_tags.allow_nan = True
        return tags

    def fit(self, X, y=None):
        """Find the wrench channels.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Frames.
        y : None
            Ignored.

        Returns
        -------
        self : BodyWeightNormalizer
        """
        self._validate_params()
        X = validate_data(self, X, reset=True, ensure_all_finite="allow-nan")
        names = getattr(self, "feature_names_in_", None)
        self.columns_ = _resolve_channels(self.columns, names, X.shape[1], "columns", WRENCHES)
        return self

    def transform(self, X):
        """Divide the wrench channels by ``mass * g``.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Frames.

        Returns
        -------
        X_normalized : ndarray or DataFrame of shape (n_frames, n_channels)
            A DataFrame (same columns and index) when ``X`` is one.
        """
        return self._scale(X, 1.0 / (self.mass * self.g))

    def inverse_transform(self, X):
        """Multiply the wrench channels back by ``mass * g``.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Normalized frames.

        Returns
        -------
        X_original : ndarray or DataFrame of shape (n_frames, n_channels)
        """
        return self._scale(X, self.mass * self.g)

    def _scale(self, X, factor):
        check_is_fitted(self)
        frame = X if isinstance(X, pd.DataFrame) else None
        values = validate_data(
            self, X, reset=False, ensure_all_finite="allow-nan", dtype=(np.float64, np.float32), copy=True
        )
        values[:, self.columns_] *= factor
        if frame is not None:
            return pd.DataFrame(values, columns=frame.columns, index=frame.index)
        return values


def _resolve_channels(selection, names, n_channels, what, default_names=None):
    """Positions of the channels in ``selection`` (names or indices), with a clear error.

    ``selection=None`` means ``default_names`` (those present by name; all 144 of the paper's
    order for an unnamed array), or every channel when ``default_names`` is None.
    """
    if selection is None:
        if default_names is None:
            return np.arange(n_channels)
        if names is not None:
            found = np.flatnonzero(np.isin(names, default_names))
            if found.size == 0:
                raise ValueError(
                    f"No channel of X is one of {list(default_names)[:3]}...; pass {what}=."
                )
            return found
        if n_channels == len(CHANNELS):
            return np.flatnonzero(np.isin(CHANNELS, default_names))
        raise ValueError(
            f"X has no channel names and {n_channels} channels, not the {len(CHANNELS)} of the "
            f"paper's order: pass {what}= as indices, or X as a DataFrame."
        )
    selection = list(selection)
    if not selection:
        raise ValueError(f"{what} is empty.")
    positions = []
    lookup = {name: i for i, name in enumerate(names)} if names is not None else {}
    unknown = []
    for item in selection:
        if isinstance(item, str):
            if item in lookup:
                positions.append(lookup[item])
            else:
                unknown.append(item)
        elif isinstance(item, (int, np.integer)) and -n_channels <= item < n_channels:
            positions.append(int(item) % n_channels)
        else:
            raise ValueError(f"{what} has {item!r}, not a channel name or an index < {n_channels}.")
    if unknown:
        where = "the columns of X" if names is not None else "X (an array without column names)"
        raise ValueError(f"{what} names channels that are not in {where}: {unknown}.")
    if len(set(positions)) != len(positions):
        raise ValueError(f"{what} lists a channel twice.")
    return np.asarray(positions)
