"""Transformers for wearable-sensor recordings: windows of frames and body-weight normalization.

A recording is a 2-D array of frames, one row per time step in time order. Several recordings
can be stacked; ``groups`` then gives the recording of each row, and no window ever mixes frames
of two recordings (a change of the group value between two consecutive rows is a boundary).
"""

import numbers

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, OneToOneFeatureMixin, TransformerMixin
from sklearn.pipeline import Pipeline
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from .channels import CHANNELS, PAPER_TARGETS, WRENCHES
from .validation import check_groups

__all__ = ["SlidingWindows", "BodyWeightNormalizer", "WindowSummary", "RunningStandardizer",
           "forecast_windows", "segment_starts", "recording_numbers", "split_pipeline"]


def forecast_windows(n_frames, groups, window, horizon, what="X"):
    """The rows each forecast reads and is scored on: every frame's past window and horizon.

    Parameters
    ----------
    n_frames : int
        Number of frames.
    groups : array-like of shape (n_frames,) or None
        Recording of each frame: windows and horizons never cross from one into the next.
    window, horizon : int
        Past frames the model reads and future frames it forecasts.
    what : str or None, default="X"
        What the frames are, for the error when no frame has a full window and horizon
        (None: no error).

    Returns
    -------
    past : ndarray of shape (n_frames, window)
        Rows of each frame's window (padded with the recording's first frame).
    future : ndarray of shape (n_frames, horizon)
        Rows of the frames it forecasts (padded with the recording's last frame).
    complete : ndarray of bool, shape (n_frames,)
        Frames with a full window of history and a full horizon of future in their recording.

    Examples
    --------
    >>> past, future, complete = forecast_windows(5, None, window=2, horizon=2)
    >>> past[1].tolist(), future[1].tolist(), complete.tolist()
    ([0, 1], [2, 3], [False, True, True, False, False])
    """
    past, past_complete = SlidingWindows(window).window_indices(n_frames, groups)
    future, future_complete = SlidingWindows(horizon, direction="future").window_indices(
        n_frames, groups)
    complete = past_complete & future_complete
    if what is not None and not complete.any():
        shortest = np.min(np.subtract(*segment_starts(n_frames, groups)[::-1])) if n_frames else 0
        raise ValueError(
            f"{what} has no frame with a full window of history and horizon of future: each "
            f"recording needs at least window + horizon = {window + horizon} frames, the "
            f"shortest has {shortest}."
        )
    return past, future, complete


def split_pipeline(model, fitted=True):
    """The frame transformers and the forecasting estimator of a model.

    Parameters
    ----------
    model : estimator or Pipeline
        A :class:`~sklearn_gmoe.GMoERegressorClassifier`, an
        :class:`~sklearn_gmoe.LSTMRegressorClassifier` or a Pipeline ending in one.
    fitted : bool, default=True
        Check that the estimator and the transformers are fitted (NotFittedError otherwise).

    Returns
    -------
    transformers : Pipeline or None
        The steps before the estimator (None when there are none).
    estimator : GMoERegressorClassifier or LSTMRegressorClassifier
        The final step.

    Examples
    --------
    >>> from sklearn.pipeline import make_pipeline
    >>> from sklearn.preprocessing import FunctionTransformer
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> pipe = make_pipeline(FunctionTransformer(), GMoERegressorClassifier())
    >>> transformers, estimator = split_pipeline(pipe, fitted=False)
    >>> len(transformers), type(estimator).__name__
    (1, 'GMoERegressorClassifier')
    """
    transformers, final = None, model
    if isinstance(model, Pipeline):
        final = model.steps[-1][1]
        if len(model.steps) > 1:
            transformers = model[:-1]
    # the forecasting estimators, known by what they do (this module does not import them)
    if not (isinstance(final, BaseEstimator) and hasattr(final, "predict_action_proba")):
        raise TypeError(
            f"Expected a GMoERegressorClassifier or LSTMRegressorClassifier, or a Pipeline ending "
            f"with one; got {type(final).__name__}."
        )
    if fitted:
        check_is_fitted(final)
        for _, step in transformers.steps if transformers is not None else ():
            if step not in (None, "passthrough"):
                check_is_fitted(step)
    return transformers, final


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
    groups = check_groups(groups, n_frames)
    if groups is None:
        return np.zeros(n_frames, dtype=np.intp), np.full(n_frames, n_frames, dtype=np.intp)
    boundary = np.ones(n_frames, dtype=bool)
    boundary[1:] = groups[1:] != groups[:-1]
    first = np.flatnonzero(boundary)
    segment = np.cumsum(boundary) - 1
    last = np.append(first[1:], n_frames)
    return first[segment], last[segment]


def recording_numbers(groups, n_frames):
    """The number of each frame's recording: 0, 1, ... in row order, a new one at each change
    of ``groups`` between consecutive frames (the recordings of
    :func:`segment_starts`: rows of one recording are contiguous,
    ``["a", "a", "b", "b", "a"]`` is three); all 0 with ``groups=None``.

    Parameters
    ----------
    groups : array-like of shape (n_frames,) or None
        Recording of each frame.
    n_frames : int
        Number of frames.

    Returns
    -------
    numbers : ndarray of int of shape (n_frames,)

    Examples
    --------
    >>> from sklearn_gmoe.preprocessing import recording_numbers
    >>> recording_numbers(["a", "a", "b", "b", "a"], 5).tolist()
    [0, 0, 1, 1, 2]
    >>> recording_numbers(None, 3).tolist()
    [0, 0, 0]
    """
    starts, _ = segment_starts(n_frames, groups)
    return np.cumsum(starts == np.arange(n_frames)) - 1


class WindowSummary(TransformerMixin, BaseEstimator):
    """Summarize flattened windows of frames: per channel the mean, standard deviation,
    minimum, maximum and last value over the window's frames.

    Made for a classifier ``gate`` of :class:`~sklearn_gmoe.GMoERegressorClassifier`, which
    reads windows flattened frame by frame, oldest first: ``make_pipeline(WindowSummary(n),
    ExtraTreesClassifier())``. A long window (``gate_window=25``) summarized has ``5 *
    n_channels`` features whatever its length.

    Parameters
    ----------
    n_channels : int
        Channels per frame; a row of X holds ``frames * n_channels`` values.
    recent : int or None, default=None
        Also each channel's mean, standard deviation, minimum and maximum over the last
        ``recent`` frames (a long window's summary and its last second's), after the others.

    Attributes
    ----------
    n_features_in_ : int
        Values per row seen in :meth:`fit`.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.preprocessing import WindowSummary
    >>> windows = np.array([[0.0, 10.0, 2.0, 30.0]])  # 2 frames of 2 channels
    >>> WindowSummary(2).fit_transform(windows).tolist()
    [[1.0, 20.0, 1.0, 10.0, 0.0, 10.0, 2.0, 30.0, 2.0, 30.0]]
    >>> WindowSummary(2, recent=1).fit_transform(windows)[0, 10:].tolist()
    [2.0, 30.0, 0.0, 0.0, 2.0, 30.0, 2.0, 30.0]
    """

    _parameter_constraints = {"n_channels": [Interval(numbers.Integral, 1, None, closed="left")],
                              "recent": [Interval(numbers.Integral, 1, None, closed="left"), None]}

    def __init__(self, n_channels, recent=None):
        self.n_channels = n_channels
        self.recent = recent

    def fit(self, X, y=None):
        """Check that a row of X is whole frames of ``n_channels``."""
        self._validate_params()
        X = validate_data(self, X, reset=True)
        if X.shape[1] % self.n_channels:
            raise ValueError(f"X has {X.shape[1]} values per row, not whole frames of "
                             f"n_channels={self.n_channels}.")
        return self

    def transform(self, X):
        """The summaries ``(n, 5 * n_channels)`` (``9 * n_channels`` with ``recent``): means,
        standard deviations, minima, maxima, last values (and the last ``recent`` frames'
        means, standard deviations, minima, maxima), each block channel by channel."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.summarize(X.reshape(len(X), -1, self.n_channels))

    def summarize(self, frames):
        """The summaries of windows of ``frames`` ``(n, frames, n_channels)``, unchecked (the
        online predictor's, one window at a time)."""
        parts = [*_mean_std(frames), frames.min(1), frames.max(1), frames[:, -1]]
        if self.recent is not None:
            last = frames[:, -self.recent :]
            parts += [*_mean_std(last), last.min(1), last.max(1)]
        return np.concatenate(parts, axis=1)


def _mean_std(frames):
    """``frames.mean(1)`` and ``frames.std(1)`` to the bit, the mean computed once: numpy's
    own steps (``numpy/_core/_methods.py``) without their Python overhead, which was most of
    the summary's time for one window online (other dtypes, whose sums numpy takes in
    another, go through numpy's own)."""
    if frames.dtype not in (np.float32, np.float64):
        return frames.mean(1), frames.std(1)
    count = np.intp(frames.shape[1])
    mean = np.add.reduce(frames, axis=1, keepdims=True)
    np.true_divide(mean, count, out=mean, casting="unsafe")
    deviation = frames - mean
    np.multiply(deviation, deviation, out=deviation)
    std = np.add.reduce(deviation, axis=1)
    np.true_divide(std, count, out=std, casting="unsafe")
    return mean[:, 0], np.sqrt(std, out=std)


class RunningStandardizer:
    """Each frame standardized by its recording's statistics so far: a new wearer is
    calibrated as they start, and no frame reads a later one.

    Frame ``i`` of a recording (from 0), of standardized values ``x_0 .. x_i``, becomes
    ``(x_i - m_i) / s_i`` with ``m_i`` and ``s_i ** 2`` the mean and variance of the frames so
    far, started from those of the fit (0 and 1) with the weight of ``prior`` frames::

        m_i = (x_0 + ... + x_i) / (prior + i + 1)
        s_i ** 2 = (prior + x_0 ** 2 + ... + x_i ** 2) / (prior + i + 1) - m_i ** 2

    (each variance at least ``floor``). :meth:`transform` does it for whole recordings,
    :meth:`push` for one frame at a time (online), with the same result.

    Parameters
    ----------
    prior : int, default=250
        Weight of the fit's statistics, in frames (250: 10 s at 25 Hz).
    floor : float, default=0.01
        Least variance, in the fit's standardized units.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.preprocessing import RunningStandardizer
    >>> x = np.array([[2.0], [2.0], [4.0]])
    >>> RunningStandardizer(prior=1).transform(x).round(3).ravel().tolist()
    [0.816, 0.603, 1.333]
    >>> online = RunningStandardizer(prior=1)
    >>> [round(float(online.push(frame)[0]), 3) for frame in x]
    [0.816, 0.603, 1.333]
    """

    def __init__(self, prior=250, floor=0.01):
        self.prior = prior
        self.floor = floor
        self.reset()

    def transform(self, values, groups=None):
        """``values`` ``(n_frames, n_channels)``, each recording of ``groups`` (None: one)
        standardized by its own running statistics, float64."""
        values = np.asarray(values, dtype=np.float64)
        starts, _ = segment_starts(len(values), groups)
        # sums from each recording's first frame: cumulative sums less those before its start
        total = np.cumsum(values, axis=0)
        squares = np.cumsum(values ** 2, axis=0)
        before = starts - 1
        has = (before >= 0)[:, None]
        total = total - np.where(has, total[np.maximum(before, 0)], 0.0)
        squares = squares - np.where(has, squares[np.maximum(before, 0)], 0.0)
        count = (self.prior + np.arange(len(values)) - starts + 1)[:, None]
        return self._standardize(values, total, squares, count)

    def _standardize(self, values, total, squares, count):
        mean = total / count
        variance = np.maximum((self.prior + squares) / count - mean ** 2, self.floor)
        return (values - mean) / np.sqrt(variance)

    def reset(self):
        """Forget the frames so far: the next frame starts a recording."""
        self._total = self._squares = 0.0
        self._count = self.prior

    def push(self, frame):
        """The newest ``frame`` ``(n_channels,)`` of the recording, standardized (float64)."""
        frame = np.asarray(frame, dtype=np.float64)
        self._total = self._total + frame
        self._squares = self._squares + frame ** 2
        self._count += 1
        return self._standardize(frame, self._total, self._squares, self._count)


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
    columns and index. The estimators run this normalization inside when given ``body_mass``
    and forecast in the units of the frames (N, N m); a BodyWeightNormalizer step *before* an
    estimator in a Pipeline makes it see, and forecast, wrenches per body weight.

    Parameters
    ----------
    mass : float or str, default=79.0
        Body mass of the subject in kg, or the name of the channel that holds the body mass (kg)
        of each frame: recordings of several subjects in one ``X``, each with its own. That
        channel passes through unchanged.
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
    mass_column_ : int or None
        Position of the body-mass channel (``mass`` a name), else None.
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

    Two subjects, each frame with its body mass:

    >>> X = pd.DataFrame({"l_shoe_fz": [775.0, 589.0], "body_mass": [79.0, 60.0]})
    >>> normalizer = BodyWeightNormalizer(mass="body_mass").fit(X)
    >>> normalizer.body_weight(X).round(1)
    array([775. , 588.6])
    >>> normalizer.transform(X).round(3)
       l_shoe_fz  body_mass
    0      1.000       79.0
    1      1.001       60.0
    """

    _parameter_constraints = {
        "mass": [Interval(numbers.Real, 0, None, closed="neither"), str],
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
        """Find the wrench channels (and the body-mass channel).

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
        self.columns_ = resolve_channels(self.columns, names, X.shape[1], "columns", WRENCHES)
        self.mass_column_ = None
        if isinstance(self.mass, str):
            if names is None:
                raise ValueError(f"mass={self.mass!r} names a channel, but X has no channel "
                                 f"names: pass X as a DataFrame.")
            self.mass_column_ = int(resolve_channels([self.mass], names, X.shape[1], "mass")[0])
            if self.mass_column_ in self.columns_:
                raise ValueError(f"The body-mass channel {self.mass!r} is among the channels to "
                                 f"normalize.")
        return self

    def body_weight(self, X):
        """The body weight (N) of each frame, ``mass * g``: what :meth:`transform` divides by.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Frames.

        Returns
        -------
        weight : ndarray of shape (n_frames,)
        """
        check_is_fitted(self)
        values = validate_data(self, X, reset=False, ensure_all_finite="allow-nan")
        return self._body_weight(values)

    def _body_weight(self, values):
        """:meth:`body_weight` of checked values."""
        if self.mass_column_ is None:
            return np.full(len(values), self.mass * self.g)
        mass = values[:, self.mass_column_]
        bad = ~(mass > 0) | ~np.isfinite(mass)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(f"The body-mass channel {self.mass!r} has {mass[row]} at row {row}: "
                             f"a body mass is a positive number of kg.")
        return mass * self.g

    def apply_weight(self, values, divide=True):
        """Checked float ``values`` with the wrenches divided (or multiplied) by the body
        weight, in place, and the body weight of each frame: :meth:`transform` without the
        input checks (the estimators check their frames themselves).

        Parameters
        ----------
        values : ndarray of shape (n_frames, n_channels)
            Frames, float, the channels of fit; changed in place.
        divide : bool, default=True
            Divide the wrenches by the body weight (False: multiply them by it).

        Returns
        -------
        values : ndarray of shape (n_frames, n_channels)
            ``values``, normalized.
        weight : ndarray of shape (n_frames,)
            The body weight (N) of each frame.
        """
        weight = self._body_weight(values)
        # times the reciprocal, not divided by: the same floating-point numbers as ever
        values[:, self.columns_] *= (1.0 / weight if divide else weight)[:, None]
        return values, weight

    def transform(self, X):
        """Divide the wrench channels by the body weight (:meth:`body_weight`).

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Frames.

        Returns
        -------
        X_normalized : ndarray or DataFrame of shape (n_frames, n_channels)
            A DataFrame (same columns and index) when ``X`` is one.
        """
        return self._scale(X, divide=True)

    def inverse_transform(self, X):
        """Multiply the wrench channels back by the body weight.

        Parameters
        ----------
        X : array-like of shape (n_frames, n_channels)
            Normalized frames.

        Returns
        -------
        X_original : ndarray or DataFrame of shape (n_frames, n_channels)
        """
        return self._scale(X, divide=False)

    def _scale(self, X, divide):
        check_is_fitted(self)
        frame = X if isinstance(X, pd.DataFrame) else None
        values = validate_data(
            self, X, reset=False, ensure_all_finite="allow-nan", dtype=(np.float64, np.float32), copy=True
        )
        values = self.apply_weight(values, divide)[0]
        if frame is not None:
            return pd.DataFrame(values, columns=frame.columns, index=frame.index)
        return values


def resolve_channels(selection, names, n_channels, what, default_names=None):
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
            shown = item.item() if isinstance(item, np.generic) else item  # 200, not np.int64(200)
            raise ValueError(f"{what} has {shown!r}, not a channel name or an index < {n_channels}.")
    if unknown:
        where = "the columns of X" if names is not None else "X (an array without column names)"
        raise ValueError(f"{what} names channels that are not in {where}: {unknown}.")
    if len(set(positions)) != len(positions):
        raise ValueError(f"{what} lists a channel twice.")
    return np.asarray(positions)


def resolve_targets(targets, names, n_channels, exclude=None):
    """Positions of the forecast channels: ``targets`` (names or positions), or for None the
    paper's targets that X has (by name, or by position among the paper's 144 channels), or
    every channel (but ``exclude``) when it has none of them."""
    if targets is not None:
        return resolve_channels(targets, names, n_channels, "targets")
    if names is not None:
        found = np.flatnonzero(np.isin(names, PAPER_TARGETS))
    elif n_channels == len(CHANNELS):
        found = np.flatnonzero(np.isin(CHANNELS, PAPER_TARGETS))
    else:
        found = np.arange(0)
    if found.size:
        return found
    return np.delete(np.arange(n_channels), [] if exclude is None else [exclude])
