"""The loader of the logs of the paper's pipeline: :func:`load_recording`.

The paper's pipeline (Xsens suit through inverse kinematics, iFeel sensorized shoes, resampled to
25 Hz) writes one space-separated text file per session, with a header row: ``time`` (seconds, epoch),
the 66 joint angles ``*_val`` (rad), the 66 joint velocities ``*_vel`` (rad/s), the 12 shoe wrench
channels ``l_shoe_fx`` ... ``r_shoe_tz`` (N, N m) and, once annotated, a ``label`` column.
:func:`load_recording` reads such a log into ``(X, y)``, resamples it on request, brings angles
logged whole turns off back to one turn and reports gaps in time.
"""

import os
import re
import warnings

import numpy as np
import pandas as pd

from ..channels import ANGLES, CHANNELS
from ._base import check_positive, label_series

__all__ = ["RecordingGapWarning", "load_recording"]

#: Steps longer than this many nominal periods are gaps.
_GAP_FACTOR = 1.5


class RecordingGapWarning(UserWarning):
    """Warning issued when a recording has gaps in time.

    A gap is a step between consecutive frames longer than 1.5 times the nominal sampling period.
    The ``gaps`` attribute holds one ``(start, end)`` pair per gap, in seconds from the start of the
    recording: the time of the last frame before the gap and of the first frame after it.
    """

    def __init__(self, message, gaps=()):
        super().__init__(message)
        self.gaps = tuple(gaps)


def load_recording(path, *, fs=None, wrap_angles=True, return_segments=False):
    """Load a log of the paper's pipeline (joint states and shoe wrenches, one file per session).

    Parameters
    ----------
    path : str, path-like or file-like
        Space-separated text file with a header row. Required columns: ``time`` (seconds, e.g.
        epoch), the 66 angles ``<joint>_val`` (rad), the 66 velocities ``<joint>_vel`` (rad/s) and the
        12 shoe wrenches ``l_shoe_fx`` ... ``r_shoe_tz`` (N, N m), in any order. Optional: ``label``,
        one string per frame; the label ``None`` (other actions) is kept as the string ``"None"``.
        Other columns are ignored with a warning.
    fs : float or None, default=None
        Resample to this rate (Hz) on a uniform grid: channels are interpolated linearly, labels take
        the value of the nearest frame. Each contiguous segment (see gaps below) is resampled on its
        own grid starting at its first frame, so nothing is interpolated across a gap. ``None`` keeps
        the frames of the file.
    wrap_angles : bool, default=True
        Bring each joint angle channel to one turn: unwrapped in time (no jump of more than π
        between frames; at 25 Hz no joint turns that fast), then shifted by whole turns so that
        its median lies within (-π, π], in each contiguous segment. An angle is defined up to
        whole turns, and the pipeline sometimes logs a channel one turn off (the 2022-05-11
        lifting log's left knee, around ±6.3 rad): standardized with statistics of other
        sessions, such a channel would look like an extreme posture. The motion within a segment
        is unchanged (velocities are not touched). False keeps the values of the file.
    return_segments : bool, default=False
        Also return the segment id of each frame.

    Returns
    -------
    X : pandas.DataFrame of shape (n_frames, 144)
        The channels of :data:`~sklearn_gmoe.channels.CHANNELS`, in that order, as float64. The index,
        named ``"time"``, is the time in seconds from the first frame; ``X.attrs["start_time"]`` is
        the time of the first frame in the log's own clock (its ``time`` column, e.g. epoch
        seconds), so that ``X.index + X.attrs["start_time"]`` is the log's time of each frame.
    y : pandas.Series of str, or None
        The label of each frame (name ``"label"``, same index as ``X``); ``None`` when the file has
        no ``label`` column.
    segments : pandas.Series of int
        Only when ``return_segments=True``: one id per contiguous segment (0, 1, ...; name
        ``"segment"``, same index as ``X``). Pass it as ``groups=`` so that windows never span a gap.

    Raises
    ------
    ValueError
        If the file is empty or has no data rows, misses required columns (they are named), holds a
        value that is not a finite number (column, row and line are named), an empty label, a line
        with fewer or more fields than the header (the line and both counts are named), a column
        name given twice, or times that do not strictly increase; or if ``fs`` is not a positive
        number.

    Warns
    -----
    RecordingGapWarning
        When a step in time is longer than 1.5 times the nominal period, with the times and lengths
        of the gaps. The nominal period is the median step of the file, or ``1 / fs`` when resampling
        to a lower rate (``max(1 / fs, median step)``, so that upsampling a file does not turn every
        step into a gap).
    UserWarning
        When the file has columns that are neither channels, ``time`` nor ``label``.

    See Also
    --------
    make_recording : Synthetic recording in the same format.

    Examples
    --------
    >>> import os, tempfile
    >>> from sklearn_gmoe.datasets import load_recording, make_recording
    >>> X, y = make_recording(duration=10.0, fs=100.0, random_state=0)
    >>> log = X.assign(label=y).reset_index()
    >>> log["time"] += 1650358555.0  # logs carry epoch seconds
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "session.txt")
    ...     log.to_csv(path, sep=" ", index=False)
    ...     X25, y25 = load_recording(path, fs=25.0)
    >>> X25.shape
    (250, 144)
    >>> X25.index.name, y25.name
    ('time', 'label')
    >>> X25.attrs["start_time"]
    1650358555.0
    """
    if fs is not None:
        fs = check_positive(fs, "fs")
    name = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    where = f"{name}: " if name is not None else ""

    frame = _read_table(path, name, where)
    if frame.shape[1] == 0:
        raise ValueError(f"{where}the file is empty (no header row)")
    _check_short_rows(frame, name, where)

    required = ("time",) + CHANNELS
    present = set(frame.columns)
    # pandas renames a repeated column "name" to "name.1", "name.2", ...
    repeated = [c for c in frame.columns
                if isinstance(c, str) and "." in c and c.rsplit(".", 1)[1].isdigit()
                and c.rsplit(".", 1)[0] in present]
    if repeated:
        twice = list(dict.fromkeys(c.rsplit(".", 1)[0] for c in repeated))
        raise ValueError(f"{where}column(s) named more than once in the header: "
                         f"{', '.join(map(repr, twice[:5]))}; each column needs a name of its own")
    missing = [column for column in required if column not in present]
    if missing:
        shown = ", ".join(repr(column) for column in missing[:12])
        more = f" ... ({len(missing)} missing in total)" if len(missing) > 12 else ""
        hint = (" Is it a space-separated log with a header row?"
                if len(missing) > len(required) // 2 else "")
        raise ValueError(f"{where}missing required column(s): {shown}{more}.{hint}")
    extra = [column for column in frame.columns if column not in required and column != "label"]
    if extra:
        warnings.warn(f"{where}ignoring unknown column(s): {', '.join(map(repr, extra))}",
                      UserWarning, stacklevel=2)
    if len(frame) == 0:
        raise ValueError(f"{where}no data rows (only a header)")

    values = np.empty((len(frame), len(required)), dtype=np.float64)
    for k, column in enumerate(required):
        values[:, k] = _numeric_column(frame[column], column, name, where)
    time, channels = values[:, 0], values[:, 1:]

    labels = None
    if "label" in present:
        labels = frame["label"].to_numpy(dtype=object)
        empty = np.flatnonzero([not isinstance(v, str) or not v.strip() for v in labels])
        if empty.size:
            raise ValueError(f"{where}empty label {_where_row(empty[0], name)}; every frame "
                             f"needs a label (other actions are labelled 'None')")

    step = np.diff(time)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = bad[0] + 1
        raise ValueError(f"{where}time does not strictly increase: {float(time[i])} "
                         f"{_where_row(i, name)} follows {float(time[i - 1])}")
    start = float(time[0])
    time = time - start

    if step.size:
        nominal = float(np.median(step))
        if fs is not None:
            nominal = max(nominal, 1.0 / fs)
        is_gap = step > _GAP_FACTOR * nominal
    else:
        is_gap = np.zeros(0, dtype=bool)
    segments = np.concatenate([[0], np.cumsum(is_gap)]).astype(np.int64)
    if is_gap.any():
        _warn_gaps(time, np.flatnonzero(is_gap), nominal, where)

    if wrap_angles:
        channels[:, : len(ANGLES)] = _wrap_angles(channels[:, : len(ANGLES)], segments)
    if fs is not None:
        time, channels, labels, segments = _resample(time, channels, labels, segments, fs)

    index = pd.Index(time, dtype=np.float64, name="time")
    X = pd.DataFrame(channels, columns=list(CHANNELS), index=index)
    X.attrs["start_time"] = start
    y = None if labels is None else label_series(labels, index)
    if return_segments:
        return X, y, pd.Series(segments, index=index, name="segment", dtype=np.int64)
    return X, y


def _read_table(path, name, where):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)
            return pd.read_csv(path, sep=r"\s+", header=0, index_col=False, dtype={"label": str},
                               keep_default_na=False, na_values=[], skip_blank_lines=True)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{where}the file is empty (no header row)") from None
    except (pd.errors.ParserError, pd.errors.ParserWarning) as error:
        # pandas's own count, when it gives one: "Expected 146 fields in line 9, saw 148"
        found = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(error))
        expected = int(found.group(1)) if found else None
        mismatch = _first_mismatched_line(name, expected)
        if mismatch is None and found:
            mismatch = int(found.group(2)), int(found.group(3)), expected
        if mismatch is not None:
            raise ValueError(_fields_message(*mismatch, name, where)) from None
        raise ValueError(f"{where}cannot parse the file as a space-separated log with a header "
                         f"row (a row with more fields than the header?): {error}") from None


def _fields_message(line, count, expected, name, where):
    place = f"line {line} of {name}" if name is not None else f"{where}line {line}"
    return f"{place} has {count} fields, the header has {expected}: {_fields_hint(count, expected)}"


def _fields_hint(count, expected):
    why = ("a value missing?" if count < expected
           else "a value too many, or a label with a space in it?")
    return f"each row needs one value per column ({why})"


def _check_short_rows(frame, name, where):
    """Raise if a data row has fewer fields than the header.

    The reader fills the fields missing at the end of a short row with empty strings (with
    ``keep_default_na=False``), which a whitespace-separated field can never be; a value missing
    in the middle of a row shifts the values after it, so the last column is the one to look at.
    """
    last = frame.iloc[:, -1]
    if pd.api.types.is_numeric_dtype(last.dtype):
        return
    short = np.flatnonzero(last.to_numpy(dtype=object) == "")
    if not short.size:
        return
    mismatch = _first_mismatched_line(name, frame.shape[1])
    if mismatch is None:  # not a file this function can read again: the row of the frame
        i = int(short[0])
        count = int(np.sum(frame.iloc[i].to_numpy(dtype=object) != ""))
        raise ValueError(f"{where}data row {i + 1} has {count} fields, the header has "
                         f"{frame.shape[1]}: {_fields_hint(count, frame.shape[1])}")
    raise ValueError(_fields_message(*mismatch, name, where))


def _first_mismatched_line(name, expected=None):
    """``(line, fields, header fields)`` of the first non-blank line of the file ``name`` whose
    number of whitespace-separated fields is not that of the header (1-based line), or None:
    no such line, no file name, a file that cannot be read, or a header of other than
    ``expected`` fields (not the text the reader parsed, e.g. a compressed file)."""
    if name is None:
        return None
    try:
        with open(name, encoding="utf-8", errors="replace") as handle:
            header = None
            for number, line in enumerate(handle, start=1):
                count = len(line.split())
                if not count:
                    continue
                if header is None:
                    header = count
                    if expected is not None and header != expected:
                        return None
                elif count != header:
                    return number, count, header
    except OSError:
        return None
    return None


def _numeric_column(column, label, name, where):
    if pd.api.types.is_numeric_dtype(column.dtype) and not pd.api.types.is_bool_dtype(column.dtype):
        values = column.to_numpy(dtype=np.float64)
    else:
        values = pd.to_numeric(column, errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = bad[0]
        raw = column.iloc[i]
        text = "" if raw is None or (isinstance(raw, float) and np.isnan(raw)) else str(raw).strip()
        if not text:
            what = "missing value"
        elif np.isnan(values[i]) and text.lower().lstrip("+-") != "nan":
            what = f"non-numeric value {text!r}"
        else:
            what = f"non-finite value {text!r}"
        count = f" ({bad.size} such values in the column)" if bad.size > 1 else ""
        raise ValueError(f"{where}{what} in column {label!r} {_where_row(i, name)}{count}")
    return values


def _where_row(i, name):
    """Describe data row ``i`` (0-based) as 'at data row r (line l of the file)'."""
    line = _line_of_row(i, name) if name is not None else None
    return f"at data row {i + 1}" + (f" (line {line} of the file)" if line is not None else "")


def _line_of_row(i, name):
    """1-based line of data row ``i`` in the file, skipping blank lines as the reader does."""
    try:
        with open(name, encoding="utf-8", errors="replace") as handle:
            seen = -1  # the header is row -1
            for number, line in enumerate(handle, start=1):
                if line.strip():
                    if seen == i:
                        return number
                    seen += 1
    except OSError:
        return None
    return None


def _warn_gaps(time, starts, nominal, where):
    gaps = [(float(time[i]), float(time[i + 1])) for i in starts]
    shown = "; ".join(f"{a:.3f} s to {b:.3f} s ({b - a:.3f} s)" for a, b in gaps[:5])
    more = f"; ... ({len(gaps)} gaps in total)" if len(gaps) > 5 else ""
    message = (f"{where}{len(gaps)} gap(s) in time, steps longer than {_GAP_FACTOR} x the nominal "
               f"period of {nominal:.4g} s (times from the start): {shown}{more}. The recording is "
               f"split into {len(gaps) + 1} segments; use return_segments=True to get their ids.")
    warnings.warn(RecordingGapWarning(message, gaps), stacklevel=3)


def _segment_bounds(segments):
    """``(first, stop)`` rows of each run of equal segment ids."""
    bounds = np.flatnonzero(np.diff(segments)) + 1
    return zip(np.r_[0, bounds], np.r_[bounds, len(segments)])


def _wrap_angles(angles, segments):
    """Each angle channel unwrapped in time and shifted by whole turns to a median within
    (-π, π], per segment."""
    out = np.empty_like(angles)
    for lo, hi in _segment_bounds(segments):
        block = np.unwrap(angles[lo:hi], axis=0)
        turns = np.ceil((np.median(block, axis=0) - np.pi) / (2 * np.pi))  # median - 2π turns in (-π, π]
        out[lo:hi] = block - 2 * np.pi * turns
    return out


def _resample(time, channels, labels, segments, fs):
    """Resample each segment on its own uniform grid (linear channels, nearest labels)."""
    out_time, out_channels, out_labels, out_segments = [], [], [], []
    for lo, hi in _segment_bounds(segments):
        t = time[lo:hi]
        count = int(np.floor((t[-1] - t[0]) * fs + 1e-6)) + 1
        grid = t[0] + np.arange(count) / fs
        if len(t) == 1:
            left = np.zeros(count, dtype=np.intp)
            weight = np.zeros(count)
        else:
            left = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 2)
            weight = np.clip((grid - t[left]) / (t[left + 1] - t[left]), 0.0, 1.0)
        right = np.minimum(left + 1, len(t) - 1)
        block = channels[lo:hi]
        out_channels.append(block[left] * (1.0 - weight)[:, None] + block[right] * weight[:, None])
        out_time.append(grid)
        out_segments.append(np.full(count, segments[lo]))
        if labels is not None:
            out_labels.append(labels[lo:hi][np.where(weight <= 0.5, left, right)])
    return (np.concatenate(out_time), np.concatenate(out_channels),
            None if labels is None else np.concatenate(out_labels), np.concatenate(out_segments))
