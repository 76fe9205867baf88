"""Checks of what the estimators are given: frames, action labels and recordings.

Each check returns the input as the estimators use it, or raises a ``ValueError`` that names
the problem (which channel, which row, what was expected).
"""

import warnings

import numpy as np
import pandas as pd
from sklearn.utils.validation import check_array, validate_data

__all__ = ["check_frames", "check_channels", "check_labels", "check_groups", "check_no_time_column",
           "frame_rate", "DEFAULT_FRAME_RATE", "TIME_COLUMNS"]

#: Frames per second of the paper's logs, and of data without a time index (an array, or a
#: DataFrame indexed by frame number): a fitted model without ``frame_rate_`` reads as this.
DEFAULT_FRAME_RATE = 25.0


def check_groups(groups, n_frames):
    """``groups`` as an array of one recording per frame (None stays None), or a clear error."""
    if groups is None:
        return None
    groups = np.asarray(groups)
    if groups.shape != (n_frames,):
        raise ValueError(
            f"groups must give the recording of each frame: expected {n_frames} values, "
            f"got shape {groups.shape}."
        )
    return groups


def check_labels(y, n_frames):
    """The action label of each frame as an array, or a clear error (missing, wrong length)."""
    if y is None:
        raise ValueError("This estimator requires y to be passed, but the target y is None: give "
                         "the action label of each frame.")
    labels = np.asarray(y.to_numpy() if isinstance(y, pd.Series) else y)
    if labels.ndim != 1:
        raise ValueError(f"y must be 1-D, one action label per frame; got shape {labels.shape}.")
    if len(labels) != n_frames:
        raise ValueError(f"y has {len(labels)} labels but X has {n_frames} frames.")
    missing = pd.isna(labels)
    if missing.any():
        raise ValueError(
            f"y has a missing label at row {int(np.flatnonzero(missing)[0])}. The label "
            f"'None' is a class; read files with pandas keep_default_na=False."
        )
    return labels


#: Column names (compared in lower case) that are a log's time stamps, not a sensor channel.
TIME_COLUMNS = ("time", "timestamp", "timestamps")


def check_no_time_column(names):
    """Raise if one of the channel ``names`` is a time column (``time``, ``timestamp`` or
    ``timestamps``, in any case), as ``pandas.read_csv`` of a log gives it.

    Parameters
    ----------
    names : sequence of str
        The column names of X.

    Raises
    ------
    ValueError
        Naming the column and how to take it out of the channels.

    Examples
    --------
    >>> from sklearn_gmoe.validation import check_no_time_column
    >>> check_no_time_column(["l_shoe_fz", "r_shoe_fz"])
    >>> check_no_time_column(["Time", "l_shoe_fz"])
    Traceback (most recent call last):
    ...
    ValueError: X has a column 'Time', the time of each frame, not a sensor channel: the model would take it as an input. Drop it, X.drop(columns="Time"), or make it the index, X.set_index("Time") (load_recording gives the time as the index).
    """
    for name in names:
        if name.lower() in TIME_COLUMNS:
            raise ValueError(
                f"X has a column {name!r}, the time of each frame, not a sensor channel: the "
                f"model would take it as an input. Drop it, X.drop(columns=\"{name}\"), or make "
                f"it the index, X.set_index(\"{name}\") (load_recording gives the time as the "
                f"index)."
            )


def frame_rate(X, default=None):
    """The frame rate (Hz) of X, from its time index, or ``default`` where X has none.

    The time index is in seconds, as :func:`~sklearn_gmoe.datasets.load_recording` gives it
    (a ``DatetimeIndex`` or ``TimedeltaIndex`` is read in seconds too); the rate is one over
    the median of its differences, so that a few dropped frames do not change it. An array,
    a Series or DataFrame with a ``RangeIndex`` or an integer index (frame numbers, as
    ``X[mask]`` of a frame without time leaves them), one with a non-numeric index, or fewer
    than two frames give ``default``.

    Parameters
    ----------
    X : array-like, Series or DataFrame of shape (n_frames, ...)
        Frames in time order.
    default : float or None, default=None
        What to return where X has no time index.

    Returns
    -------
    rate : float or None
        Frames per second, or ``default``.

    Raises
    ------
    ValueError
        Where the time index does not increase from frame to frame (unsorted or repeated
        times), naming the first row where it does not.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from sklearn_gmoe.validation import frame_rate
    >>> frame_rate(pd.DataFrame({"a": np.zeros(4)}, index=[0.0, 0.04, 0.08, 0.12]))
    25.0
    >>> frame_rate(np.zeros((4, 1)), default=25.0)
    25.0
    """
    times = _index_times(X)
    if times is None:
        return default
    index = X.index
    steps = np.diff(times)
    bad = ~(steps > 0)  # NaN too
    if bad.any():
        row = int(np.flatnonzero(bad)[0]) + 1
        raise ValueError(
            f"The time index of X does not increase at row {row} ({index[row - 1]} then "
            f"{index[row]}): the frame rate needs the frames in time order, each at a time "
            f"of its own. Sort X by its index (X.sort_index()) and drop repeated times, or "
            f"give the frame rate."
        )
    return float(round(1.0 / np.median(steps), 9))  # 25.0, not 24.999999999999996


def _index_times(X):
    """The time index of X in seconds (float64), or None where it has none (see frame_rate)."""
    index = getattr(X, "index", None)
    if not isinstance(X, (pd.DataFrame, pd.Series)) or isinstance(index, pd.RangeIndex) or len(index) < 2:
        return None
    if isinstance(index, (pd.DatetimeIndex, pd.TimedeltaIndex)):
        return np.asarray((index - index[0]) / pd.Timedelta(seconds=1), dtype=float)
    if pd.api.types.is_float_dtype(index.dtype):
        return index.to_numpy(dtype=float)
    return None  # frame numbers, labels: no time


def recordings_frame_rate(X, default=None):
    """:func:`frame_rate`, for X that may hold several recordings one after the other (each
    index starting again at 0, with ``groups``): the median of the steps forward only; no
    error. ``default`` where there is none."""
    times = _index_times(X)
    if times is None:
        return default
    steps = np.diff(times)
    steps = steps[steps > 0]
    return float(round(1.0 / np.median(steps), 9)) if len(steps) else default


def check_frames(estimator, X, reset):
    """Frames as float64 values for ``estimator``, checked: numeric, finite, and the channels
    seen in fit (by name and number).

    In :meth:`fit` (``reset``) this is scikit-learn's ``validate_data``, and a column named
    ``time`` or ``timestamp`` (:func:`check_no_time_column`) is an error. At prediction the
    same checks run by hand: ``validate_data`` on a DataFrame of 144 channels costs about
    3 ms per call (``benchmarks/bench_online.py``), the whole budget of a prediction; a time
    column there is one not seen in fit, which :func:`check_channels` reports.
    """
    names = None
    if isinstance(X, pd.DataFrame):
        if reset:  # first: a time column of timestamps is also non-numeric
            check_no_time_column([name for name in X.columns if isinstance(name, str)])
        dtypes = X.dtypes
        if all(pd.api.types.is_numeric_dtype(dtype) for dtype in set(dtypes)):
            non_numeric = []
        else:
            non_numeric = [c for c, d in dtypes.items() if not pd.api.types.is_numeric_dtype(d)]
        if non_numeric:
            raise ValueError(
                f"X has non-numeric channels {non_numeric[:5]}: every channel must be numeric "
                f"(encode the action labels in y, not in X)."
            )
        names = np.asarray(X.columns, dtype=object)
        if not all(isinstance(name, str) for name in names):
            names = None
        elif X.columns.has_duplicates:
            duplicated = list(dict.fromkeys(X.columns[X.columns.duplicated()]))
            raise ValueError(f"X has duplicate channel names {duplicated[:5]}: each channel "
                             f"needs a name of its own.")
    elif isinstance(X, np.ndarray):
        _check_not_text(X)
    if reset:
        values = validate_data(estimator, X, reset=True, dtype=np.float64, ensure_all_finite=False)
    else:
        if names is not None:
            values = X.to_numpy(dtype=np.float64)
        else:
            values = check_array(X, dtype=np.float64, ensure_all_finite=False)
        if values.ndim != 2 or values.shape[0] == 0:
            raise ValueError(f"X must be 2-D with one row per frame; got shape {values.shape}.")
        check_channels(estimator, names, values.shape[1])
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        fitted_names = getattr(estimator, "feature_names_in_", None)
        column = fitted_names[col] if fitted_names is not None else f"column {col}"
        label = f"row {row}" + (f" (index {_label(X.index[row])})" if names is not None else "")
        value = "NaN" if np.isnan(values[row, col]) else values[row, col]
        raise ValueError(
            f"X contains {value} in channel {column!r} at {label}; "
            f"{int(bad.sum())} non-finite values (NaN or infinity) in all. Interpolate or "
            f"drop them first."
        )
    return values


def _check_not_text(values):
    """Refuse an array holding text, as the checks of a DataFrame's columns do: numpy reads text
    such as ``"1.5"`` as a number without a word. Numbers pass on their dtype alone."""
    kind = values.dtype.kind
    if kind not in "SUO":
        return
    text = (np.ones(values.shape, dtype=bool) if kind in "SU"
            else np.vectorize(lambda v: isinstance(v, (str, bytes)), otypes=[bool])(values))
    if values.size and text.any():
        first = np.argwhere(text)[0]
        where = f" at row {first[0]}, column {first[1]}" if values.ndim == 2 else ""
        raise ValueError(
            f"X holds text, not numbers ({_label(values[tuple(first)])}{where}): every channel "
            f"must be numeric (encode the action labels in y, not in X)."
        )


def _label(value):
    """An index label for a message: numbers plain (``2.4``, not ``np.float64(2.4)``), text
    quoted."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value) if isinstance(value, str) else str(value)


def check_channels(estimator, names, n_channels):
    """The channels of X at prediction time (``names`` or None, ``n_channels``) must be those
    ``estimator`` saw in fit, in the same order."""
    fitted = getattr(estimator, "feature_names_in_", None)
    if fitted is not None and names is not None and not np.array_equal(names, fitted):
        missing = [c for c in fitted if c not in set(names)]
        unseen = [c for c in names if c not in set(fitted)]
        if missing or unseen:
            raise ValueError(
                f"X does not have the channels seen in fit: missing {missing[:5]}, "
                f"not seen in fit {unseen[:5]}."
            )
        first = int(np.flatnonzero(names != fitted)[0])
        raise ValueError(
            f"X has the channels of fit in another order (column {first} is {names[first]!r}, "
            f"fit had {fitted[first]!r}): select them as X[est.feature_names_in_]."
        )
    if fitted is not None and names is None:
        warnings.warn(
            f"X has no channel names, but {type(estimator).__name__} was fitted with names: "
            f"its columns are taken in the order of fit.",
            UserWarning,
            stacklevel=3,
        )
    if n_channels != estimator.n_features_in_:
        raise ValueError(
            f"X has {n_channels} features, but {type(estimator).__name__} is expecting "
            f"{estimator.n_features_in_} features as input (the channels of fit)."
        )
