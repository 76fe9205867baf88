"""Recordings of the paper's sensor stack: a log loader and an embedded synthetic recording.

The paper's pipeline (Xsens suit through inverse kinematics, iFeel sensorized shoes, resampled to
25 Hz) writes one space-separated text file per session, with a header row: ``time`` (seconds, epoch),
the 66 joint angles ``*_val`` (rad), the 66 joint velocities ``*_vel`` (rad/s), the 12 shoe wrench
channels ``l_shoe_fx`` ... ``r_shoe_tz`` (N, N m) and, once annotated, a ``label`` column.

:func:`load_recording` reads such a log into ``(X, y)``: a float64 DataFrame of the 144 channels of
:data:`sklearn_gmoe.channels.CHANNELS` indexed by time in seconds from the start, and the per-frame
action labels. It can resample to a uniform rate and reports gaps in time.

:func:`make_recording` synthesizes a recording in the same format for users without data: a person
walking in a room and switching between walking, rotating (turning), standing and other movements,
with gait-driven joint motion and shoe forces of realistic shape and scale.
"""

import numbers
import os
import warnings

import numpy as np
import pandas as pd
from sklearn.utils import check_random_state

from ..channels import ANGLES, CHANNELS, JOINTS, WRENCHES

__all__ = ["RecordingGapWarning", "load_recording", "make_recording"]

GRAVITY = 9.81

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


# --------------------------------------------------------------------------------------------------
# Loading logs
# --------------------------------------------------------------------------------------------------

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
        named ``"time"``, is the time in seconds from the first frame.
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
        value that is not a finite number (column, row and line are named), an empty label, a row
        with more fields than the header, a column name given twice, or times that do not strictly
        increase; or if ``fs`` is not a positive number.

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
    """
    if fs is not None:
        fs = _check_positive(fs, "fs")
    name = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    where = f"{name}: " if name is not None else ""

    frame = _read_table(path, where)
    if frame.shape[1] == 0:
        raise ValueError(f"{where}the file is empty (no header row)")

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
        raise ValueError(f"{where}time does not strictly increase: {time[i]!r} "
                         f"{_where_row(i, name)} follows {time[i - 1]!r}")
    time = time - time[0]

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
    y = None if labels is None else _label_series(labels, index)
    if return_segments:
        return X, y, pd.Series(segments, index=index, name="segment", dtype=np.int64)
    return X, y


def _read_table(path, where):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)
            return pd.read_csv(path, sep=r"\s+", header=0, index_col=False, dtype={"label": str},
                               keep_default_na=False, na_values=[], skip_blank_lines=True)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{where}the file is empty (no header row)") from None
    except (pd.errors.ParserError, pd.errors.ParserWarning) as error:
        raise ValueError(f"{where}cannot parse the file as a space-separated log with a header "
                         f"row (a row with more fields than the header?): {error}") from None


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


def _label_series(labels, index):
    return pd.Series(np.asarray(labels, dtype=object), index=index, name="label").astype(str)


def _check_positive(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) \
            or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


# --------------------------------------------------------------------------------------------------
# Synthetic recording
# --------------------------------------------------------------------------------------------------

#: Supported actions, the transition probabilities between them (no self-transitions; restricted to
#: the requested actions and renormalized) and the range of their durations (s).
_TRANSITIONS = {
    "walking": {"rotating": 0.45, "standing": 0.35, "none": 0.20},
    "rotating": {"walking": 0.60, "standing": 0.25, "none": 0.15},
    "standing": {"walking": 0.50, "rotating": 0.20, "none": 0.30},
    "none": {"walking": 0.40, "rotating": 0.20, "standing": 0.40},
}
_DURATIONS = {"walking": (5.0, 12.0), "rotating": (3.0, 8.0), "standing": (3.0, 10.0),
              "none": (3.0, 10.0)}
SUPPORTED_ACTIONS = tuple(_TRANSITIONS)

#: Full width (s) of the cross-fade of the motion between two actions, centred on the label switch.
_CROSSFADE = 0.5

_JOINT = {joint: k for k, joint in enumerate(JOINTS)}

#: Quiet-stance posture (deg), from the standing frames of the paper's lifting logs (rounded).
_REST_DEG = {
    "jL5S1_rotx": 2.1, "jRightHip_rotx": 3.2, "jLeftHip_rotx": 1.1, "jLeftHip_roty": 2.1,
    "jLeftHip_rotz": 2.5, "jLeftKnee_rotx": -0.4, "jLeftKnee_roty": 4.6, "jLeftKnee_rotz": -1.3,
    "jLeftAnkle_rotx": -2.2, "jLeftAnkle_roty": -3.4, "jLeftAnkle_rotz": -4.4,
    "jRightHip_roty": 2.6, "jRightHip_rotz": -12.7, "jRightKnee_rotx": -0.3, "jRightKnee_roty": 3.4,
    "jRightKnee_rotz": 0.7, "jRightAnkle_rotx": -0.6, "jRightAnkle_roty": -2.6,
    "jRightAnkle_rotz": -3.3, "jL5S1_roty": 5.2, "jL5S1_rotz": -3.3, "jL4L3_rotx": 0.9,
    "jL4L3_roty": 2.3, "jL4L3_rotz": -1.4, "jL1T12_rotx": 0.9, "jL1T12_roty": 2.3,
    "jL1T12_rotz": -1.4, "jT9T8_rotx": 0.6, "jT9T8_roty": 1.7, "jT9T8_rotz": -1.1,
    "jLeftC7Shoulder_rotx": -5.5, "jT1C7_rotx": -0.7, "jRightC7Shoulder_rotx": 8.3,
    "jRightC7Shoulder_roty": 11.4, "jRightC7Shoulder_rotz": 3.5, "jRightShoulder_rotx": 74.0,
    "jRightShoulder_roty": -7.3, "jRightShoulder_rotz": 19.0, "jRightElbow_rotx": 1.1,
    "jRightElbow_roty": 8.0, "jRightElbow_rotz": 1.6, "jRightWrist_rotx": -2.6,
    "jRightWrist_roty": 0.7, "jRightWrist_rotz": 0.2, "jT1C7_roty": 16.4, "jT1C7_rotz": -0.3,
    "jC1Head_rotx": -1.3, "jC1Head_roty": -5.7, "jC1Head_rotz": -0.8, "jLeftC7Shoulder_roty": 13.7,
    "jLeftC7Shoulder_rotz": 3.6, "jLeftShoulder_rotx": -81.9, "jLeftShoulder_roty": -0.6,
    "jLeftShoulder_rotz": -21.6, "jLeftElbow_rotx": -1.1, "jLeftElbow_roty": 12.4,
    "jLeftElbow_rotz": -0.7, "jLeftWrist_rotx": 4.9, "jLeftWrist_roty": 1.1,
    "jLeftWrist_rotz": -1.9,
}
_REST = np.array([_REST_DEG.get(joint, 0.0) for joint in JOINTS])
#: Per-recording posture offsets (deg, standard deviation); the ball-of-foot joints stay at 0, as in
#: the logs.
_OFFSET_SCALE = np.array([0.0 if "BallFoot" in joint else 1.0 for joint in JOINTS])

#: Anatomical degrees of freedom: joint axis and sign (right side, left side) of the channel that
#: increases with the movement. Read off the lifting logs (squat: hip flexion lowers ``Hip_roty``,
#: knee flexion raises ``Knee_roty``; arms reaching forward raise the right ``Shoulder_rotz`` and
#: lower the left one) and completed with the mirror symmetry of the model.
_DOF = {
    "hip_flexion": ("Hip_roty", -1.0, -1.0),
    "hip_adduction": ("Hip_rotx", 1.0, -1.0),
    "hip_internal_rotation": ("Hip_rotz", 1.0, -1.0),
    "knee_flexion": ("Knee_roty", 1.0, 1.0),
    "knee_rotx": ("Knee_rotx", 1.0, 1.0),
    "knee_rotz": ("Knee_rotz", 1.0, -1.0),
    "ankle_dorsiflexion": ("Ankle_roty", -1.0, -1.0),
    "ankle_inversion": ("Ankle_rotx", 1.0, -1.0),
    "ankle_rotz": ("Ankle_rotz", 1.0, -1.0),
    "shoulder_flexion": ("Shoulder_rotz", 1.0, -1.0),
    "shoulder_abduction": ("Shoulder_rotx", -1.0, 1.0),
    "elbow_flexion": ("Elbow_rotz", 1.0, -1.0),
    "elbow_roty": ("Elbow_roty", 1.0, 1.0),
    "wrist_rotx": ("Wrist_rotx", 1.0, -1.0),
    "wrist_roty": ("Wrist_roty", 1.0, 1.0),
}
#: The inverse kinematics spreads trunk motion over the lumbar and thoracic joints in fixed ratios
#: (L4L3 and L1T12 move together), as in the logs. Flexion (forward) is +roty, lateral bending to
#: the right +rotx, axial rotation to the left +rotz.
_SPINE = (("jL5S1", 1.0), ("jL4L3", 0.43), ("jL1T12", 0.43), ("jT9T8", 0.32))
_SIDES = ("Right", "Left")
_LATERAL = {"Right": -1.0, "Left": 1.0}  # +y points to the left


def _fourier_template(points, harmonics):
    """Smooth periodic curve through ``(phase, value)`` keypoints: truncated Fourier series."""
    phase, value = np.asarray(points, dtype=float).T
    grid = np.linspace(0.0, 1.0, 512, endpoint=False)
    basis = _fourier_basis(grid, harmonics)[0]
    coef, *_ = np.linalg.lstsq(basis, np.interp(grid, phase, value), rcond=None)
    return coef


def _fourier_basis(phase, harmonics):
    """Fourier basis ``[1, cos(2 pi k p), sin(2 pi k p)]`` and its derivative along ``p``."""
    n = len(phase)
    cos = np.empty((n, harmonics))
    sin = np.empty((n, harmonics))
    cos[:, 0] = np.cos(2.0 * np.pi * phase)
    sin[:, 0] = np.sin(2.0 * np.pi * phase)
    for k in range(1, harmonics):  # angle addition, cheaper than more trigonometric calls
        cos[:, k] = cos[:, k - 1] * cos[:, 0] - sin[:, k - 1] * sin[:, 0]
        sin[:, k] = sin[:, k - 1] * cos[:, 0] + cos[:, k - 1] * sin[:, 0]
    w = 2.0 * np.pi * np.arange(1, harmonics + 1)
    basis = np.concatenate([np.ones((n, 1)), cos, sin], axis=1)
    dbasis = np.concatenate([np.zeros((n, 1)), -sin * w, cos * w], axis=1)
    return basis, dbasis


_HARMONICS = 6
#: Sagittal gait curves over a stride from heel strike (deg), after normative gait data: hip flexion
#: 30 deg at heel strike to 10 deg of extension at push-off; knee flexion with the loading bump and
#: the 60 deg swing peak; ankle plantarflexion at push-off.
_GAIT = np.stack([
    _fourier_template([(0, 30), (0.1, 27), (0.3, 10), (0.5, -9), (0.58, -6), (0.75, 18),
                       (0.87, 32), (1, 30)], _HARMONICS),
    _fourier_template([(0, 0), (0.14, 15), (0.38, 1), (0.5, 6), (0.62, 37), (0.73, 60),
                       (0.86, 27), (0.96, 1), (1, 0)], _HARMONICS),
    _fourier_template([(0, 0), (0.07, -6), (0.2, 3), (0.45, 10), (0.55, 5), (0.63, -16),
                       (0.72, -8), (0.82, 1), (0.92, 1), (1, 0)], _HARMONICS),
], axis=1)
#: Turning steps: smaller and slower, the knee lifts the foot to reposition it.
_TURN = np.stack([
    _fourier_template([(0, 14), (0.3, 8), (0.6, 4), (0.8, 16), (1, 14)], 4),
    _fourier_template([(0, 4), (0.2, 9), (0.5, 4), (0.65, 14), (0.78, 28), (0.9, 10), (1, 4)], 4),
    _fourier_template([(0, 0), (0.3, 5), (0.6, 6), (0.72, -8), (0.85, 0), (1, 0)], 4),
], axis=1)


def _gait_curves(coef, phase):
    """Values (n, m) and derivatives with respect to the phase of templates at ``phase``."""
    harmonics = (coef.shape[0] - 1) // 2
    basis, dbasis = _fourier_basis(np.mod(phase, 1.0), harmonics)
    return basis @ coef, dbasis @ coef


def _smooth_noise(t, rng, low, high, count):
    """``count`` smooth random signals of unit variance, with frequencies in ``[low, high]`` Hz.

    Each signal is a random mix of a shared bank of sines (so they are weakly correlated, like the
    joints of a coordinated movement). Returns the values and the time derivatives, (n, count).
    """
    terms = min(4 + 2 * count, 24)
    freq = rng.uniform(low, high, terms)
    arg = np.outer(t, 2.0 * np.pi * freq) + rng.uniform(0.0, 2.0 * np.pi, terms)
    mix = rng.normal(size=(terms, count))
    mix *= np.sqrt(2.0 / np.sum(mix ** 2, axis=0, keepdims=True))
    return np.sin(arg) @ mix, np.cos(arg) @ (mix * (2.0 * np.pi * freq)[:, None])


def _stride_phase(t, rng, frequency, variability):
    """Gait phase (strides) with a slowly varying cadence, and its rate (strides/s).

    The instantaneous stride frequency is ``frequency * (1 + variability * g(t))`` with ``g`` a smooth
    unit-variance signal; the phase is its exact integral.
    """
    terms = 5
    freq = rng.uniform(0.03, 0.3, terms)
    phase0 = rng.uniform(0.0, 2.0 * np.pi, terms)
    amp = rng.uniform(0.5, 1.5, terms)
    amp *= np.sqrt(2.0 / np.sum(amp ** 2))
    arg = np.outer(t, 2.0 * np.pi * freq) + phase0
    g = np.sin(arg) @ amp
    integral = (np.cos(phase0) - np.cos(arg)) @ (amp / (2.0 * np.pi * freq))
    phase = rng.uniform() + frequency * (t + variability * integral)
    return phase, frequency * (1.0 + variability * g)


class _Motion:
    """Joint angle deviations from the rest posture (deg) and their rates (deg/s), joint-major."""

    def __init__(self, n):
        self.q = np.zeros((len(JOINTS), n))
        self.qd = np.zeros((len(JOINTS), n))

    def joint(self, joint, value, rate, sign=1.0):
        k = _JOINT[joint]
        self.q[k] += sign * value
        self.qd[k] += sign * rate

    def dof(self, dof, side, value, rate):
        axis, right, left = _DOF[dof]
        self.joint(f"j{side}{axis}", value, rate, right if side == "Right" else left)

    def spine(self, axis, value, rate):
        for joint, ratio in _SPINE:
            self.joint(f"{joint}_rot{axis}", ratio * value, ratio * rate)


def _vertical_profile(phase, stance, sharpness, dip):
    """Vertical force over stance in body weights (0 in swing), M-shaped for ``dip`` > 0.

    ``sin(pi s)**sharpness * (1 - dip cos(4 pi s))`` over the stance progress ``s``, scaled so that
    the foot carries on average half the body weight over a stride.
    """
    def shape(s):
        return np.sin(np.pi * s) ** sharpness * (1.0 - dip * np.cos(4.0 * np.pi * s))

    s = np.mod(phase, 1.0) / stance
    on = s < 1.0
    s = np.where(on, s, 0.0)
    norm = 0.5 / stance / np.mean(shape(np.linspace(0.0, 1.0, 2001)))
    return np.where(on, norm * shape(s), 0.0), s, on


def _foot_wrench(fz, fx, fy, x_cop, y_cop, free_moment):
    """Wrench (fx, fy, fz, tx, ty, tz) of a force applied at the centre of pressure.

    The torques are about the shoe sensor origin: ``r x F`` with ``r = (x_cop, y_cop, 0)``, plus the
    free moment about the vertical.
    """
    return np.stack([fx, fy, fz, y_cop * fz, -x_cop * fz,
                     x_cop * fy - y_cop * fx + free_moment], axis=1)


#: Centre of pressure in quiet stance (m, shoe frame, x forward, y to the left) and the free moment
#: of the shoes per newton of vertical force (m), as in the standing frames of the logs.
_COP_X_STAND = 0.07
_COP_Y_STAND = 0.01
_FREE_MOMENT = 0.006


def _walking(t, rng, ctx):
    n = len(t)
    motion = _Motion(n)
    bw = ctx["body_weight"]
    stride = rng.uniform(0.9, 1.05)  # strides per second
    phase_r, rate = _stride_phase(t, rng, stride, variability=0.035)
    amp, amp_rate = _smooth_noise(t, rng, 0.05, 0.3, 1)
    amp = 1.0 + 0.025 * amp[:, 0]
    amp_rate = 0.025 * amp_rate[:, 0]
    scale = rng.uniform(0.95, 1.03, 3)
    stance = 0.61
    wrenches = []
    for side, offset in zip(_SIDES, (0.0, 0.5)):
        phase = phase_r + offset
        value, dvalue = _gait_curves(_GAIT * scale, phase)
        value_rate = dvalue * rate[:, None]
        # amplitude varies from stride to stride
        q = value * amp[:, None]
        qd = value_rate * amp[:, None] + value * amp_rate[:, None]
        for k, dof in enumerate(("hip_flexion", "knee_flexion", "ankle_dorsiflexion")):
            motion.dof(dof, side, q[:, k], qd[:, k])
        knee, knee_rate = q[:, 1], qd[:, 1]
        motion.dof("knee_rotz", side, 0.12 * knee, 0.12 * knee_rate)
        motion.dof("knee_rotx", side, -0.04 * knee, -0.04 * knee_rate)
        w = 2 * np.pi
        arg = w * (phase - 0.2)
        motion.dof("hip_adduction", side, 5 * np.cos(arg), -5 * w * np.sin(arg) * rate)
        arg = w * (phase - 0.1)
        motion.dof("hip_internal_rotation", side, 4 * np.cos(arg), -4 * w * np.sin(arg) * rate)
        arg = w * (phase - 0.3)
        motion.dof("ankle_inversion", side, 3 * np.cos(arg), -3 * w * np.sin(arg) * rate)
        # arm swing: the arm is forward when the leg of the same side is back
        arg = w * (phase - 0.52)
        motion.dof("shoulder_flexion", side, 2 + 14 * np.cos(arg), -14 * w * np.sin(arg) * rate)
        motion.dof("shoulder_abduction", side, 3 + 0 * t, 0 * t)
        arg = w * (phase - 0.56)
        motion.dof("elbow_flexion", side, 20 + 8 * np.cos(arg), -8 * w * np.sin(arg) * rate)

        profile, s, on = _vertical_profile(phase, stance, 0.6, 0.32)
        fz = bw * profile * amp
        lateral = _LATERAL[side]
        fx = -0.13 * np.sin(2 * np.pi * s) * fz  # braking, then propulsion
        fy = -lateral * (0.035 + 0.02 * np.sin(np.pi * s)) * fz  # towards the midline
        x_cop = np.where(on, -0.03 + 0.19 * s, _COP_X_STAND)  # heel to toe
        y_cop = lateral * (0.012 - 0.02 * s)
        free = -lateral * (_FREE_MOMENT + 0.004 * np.sin(2 * np.pi * s)) * fz
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, free))
    # trunk: counter-rotation against the pelvis, lateral sway and forward lean at the step rate
    w = 2 * np.pi
    arg = w * (phase_r - 0.52)
    motion.spine("z", 5 * np.cos(arg), -5 * w * np.sin(arg) * rate)
    arg = 2 * w * (phase_r - 0.15)
    motion.spine("x", 3 * np.cos(arg), -6 * w * np.sin(arg) * rate)
    arg = 2 * w * (phase_r - 0.05)
    motion.spine("y", 3 + 1.5 * np.cos(arg), -3 * w * np.sin(arg) * rate)
    arg = w * (phase_r - 0.52)
    motion.joint("jC1Head_rotz", -2.5 * np.cos(arg), 2.5 * w * np.sin(arg) * rate)
    arg = 2 * w * (phase_r - 0.3)
    motion.joint("jC1Head_roty", 1.0 * np.cos(arg), -2 * w * np.sin(arg) * rate)
    return motion, np.concatenate(wrenches[::-1], axis=1)  # left shoe first


def _rotating(t, rng, ctx):
    n = len(t)
    motion = _Motion(n)
    bw = ctx["body_weight"]
    turn = ctx["turn_direction"]  # +1 turning left, -1 right, per block
    stride = rng.uniform(0.7, 0.85)
    phase_r, rate = _stride_phase(t, rng, stride, variability=0.05)
    stance = 0.7
    wrenches = []
    w = 2 * np.pi
    for side, offset in zip(_SIDES, (0.0, 0.5)):
        lateral = _LATERAL[side]
        inner = turn * lateral  # +1 for the leg on the side of the turn, which leads
        gain = 1.0 + 0.18 * inner
        phase = phase_r + offset
        value, dvalue = _gait_curves(_TURN, phase)
        for k, dof in enumerate(("hip_flexion", "knee_flexion", "ankle_dorsiflexion")):
            motion.dof(dof, side, gain * value[:, k], gain * dvalue[:, k] * rate)
        knee, knee_rate = gain * value[:, 1], gain * dvalue[:, 1] * rate
        motion.dof("knee_rotz", side, 0.12 * knee, 0.12 * knee_rate)
        # hip yaw: the leading leg opens (external rotation), the other closes, and both oscillate
        arg = w * (phase - 0.7)
        motion.dof("hip_internal_rotation", side, -8 * inner + 7 * np.cos(arg),
                   -7 * w * np.sin(arg) * rate)
        arg = w * (phase - 0.25)
        motion.dof("hip_adduction", side, 3 * np.cos(arg), -3 * w * np.sin(arg) * rate)
        arg = w * (phase - 0.5)
        motion.dof("shoulder_flexion", side, 4 + 5 * np.cos(arg), -5 * w * np.sin(arg) * rate)
        motion.dof("shoulder_abduction", side, 8 + 0 * t, 0 * t)
        motion.dof("elbow_flexion", side, 25 + 0 * t, 0 * t)

        profile, s, on = _vertical_profile(phase, stance, 0.6, 0.12)
        fz = bw * profile
        fx = -0.05 * np.sin(2 * np.pi * s) * fz
        fy = (-lateral * 0.03 + turn * 0.07) * fz  # the feet push sideways to turn the body
        x_cop = np.where(on, 0.02 + 0.1 * s, _COP_X_STAND)
        y_cop = lateral * (0.01 - 0.015 * s)
        free = (-lateral * _FREE_MOMENT + turn * 0.012) * fz  # twisting torque of the pivot
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, free))
    arg = w * phase_r
    motion.spine("z", 6 * turn + 3 * np.cos(arg), -3 * w * np.sin(arg) * rate)
    motion.spine("x", -2 * turn + 0 * t, 0 * t)  # lean into the turn
    motion.spine("y", 2 + 0 * t, 0 * t)
    motion.joint("jC1Head_rotz", 12 * turn + 2 * np.cos(arg), -2 * w * np.sin(arg) * rate)
    return motion, np.concatenate(wrenches[::-1], axis=1)


def _standing(t, rng, ctx):
    n = len(t)
    motion = _Motion(n)
    bw = ctx["body_weight"]
    slow, slow_rate = _smooth_noise(t, rng, 0.02, 0.12, 4)
    sway, sway_rate = _smooth_noise(t, rng, 0.15, 0.7, 6)
    # antero-posterior sway (ankle strategy) and medio-lateral weight shifts
    ap, ap_rate = 0.6 * slow[:, 0] + 0.4 * sway[:, 0], 0.6 * slow_rate[:, 0] + 0.4 * sway_rate[:, 0]
    ml, ml_rate = 0.6 * slow[:, 1] + 0.4 * sway[:, 1], 0.6 * slow_rate[:, 1] + 0.4 * sway_rate[:, 1]
    share = ctx["weight_bias"] + 0.035 * ml  # fraction of the weight on the left foot
    for side in _SIDES:
        motion.dof("ankle_dorsiflexion", side, 1.2 * ap, 1.2 * ap_rate)
        motion.dof("hip_flexion", side, -0.5 * ap, -0.5 * ap_rate)
        # weight on the left foot: pelvis shifted left, left hip adducted, right hip abducted
        sign = 1.0 if side == "Left" else -1.0
        motion.dof("hip_adduction", side, sign * 1.5 * ml, sign * 1.5 * ml_rate)
        motion.dof("knee_flexion", side, 1.0 + 0 * t, 0 * t)
        motion.dof("shoulder_flexion", side, 1.5 * sway[:, 2 if side == "Right" else 3],
                   1.5 * sway_rate[:, 2 if side == "Right" else 3])
        motion.dof("elbow_flexion", side, 8 + 2 * sway[:, 4], 2 * sway_rate[:, 4])
    motion.spine("y", 0.8 * slow[:, 2], 0.8 * slow_rate[:, 2])
    motion.spine("x", 0.6 * ml, 0.6 * ml_rate)
    motion.joint("jC1Head_rotz", 4 * slow[:, 3], 4 * slow_rate[:, 3])
    motion.joint("jC1Head_roty", 1.5 * sway[:, 5], 1.5 * sway_rate[:, 5])

    total = bw * (1.0 + 0.004 * sway[:, 5])
    wrenches = []
    for side in ("Left", "Right"):
        lateral = _LATERAL[side]
        fz = total * (share if side == "Left" else 1.0 - share)
        fx = bw * 0.004 * sway[:, 0] + 0 * fz
        fy = -lateral * 0.013 * fz
        x_cop = _COP_X_STAND + 0.012 * ap
        y_cop = lateral * _COP_Y_STAND + 0.004 * ml
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, -lateral * _FREE_MOMENT * fz))
    return motion, np.concatenate(wrenches, axis=1)


def _none(t, rng, ctx):
    """Other movements: arm gestures, looking around, trunk motion and weight shifts in place."""
    n = len(t)
    motion = _Motion(n)
    bw = ctx["body_weight"]
    g, g_rate = _smooth_noise(t, rng, 0.12, 0.6, 16)
    b = np.tanh(g)  # bounded gestures
    b_rate = (1.0 - b ** 2) * g_rate
    for k, side in enumerate(_SIDES):
        o = 6 * k
        motion.dof("shoulder_flexion", side, 35 + 30 * b[:, o], 30 * b_rate[:, o])
        motion.dof("shoulder_abduction", side, 15 + 12 * b[:, o + 1], 12 * b_rate[:, o + 1])
        motion.dof("elbow_flexion", side, 60 + 35 * b[:, o + 2], 35 * b_rate[:, o + 2])
        motion.dof("elbow_roty", side, 10 * b[:, o + 3], 10 * b_rate[:, o + 3])
        motion.dof("wrist_rotx", side, 15 * b[:, o + 4], 15 * b_rate[:, o + 4])
        motion.dof("wrist_roty", side, 12 * b[:, o + 5], 12 * b_rate[:, o + 5])
    motion.spine("y", 5 + 5 * b[:, 12], 5 * b_rate[:, 12])
    motion.spine("z", 7 * b[:, 13], 7 * b_rate[:, 13])
    motion.joint("jC1Head_rotz", 15 * b[:, 14], 15 * b_rate[:, 14])
    motion.joint("jC1Head_roty", 6 * b[:, 15], 6 * b_rate[:, 15])

    shift, shift_rate = _smooth_noise(t, rng, 0.08, 0.3, 2)
    s = np.tanh(1.2 * shift[:, 0])
    s_rate = (1.0 - s ** 2) * 1.2 * shift_rate[:, 0]
    share = 0.5 + 0.22 * s  # weight on the left foot
    for side in _SIDES:
        sign = 1.0 if side == "Left" else -1.0
        motion.dof("hip_adduction", side, sign * 5 * s, sign * 5 * s_rate)
        # the unloaded knee unlocks
        motion.dof("knee_flexion", side, 5 - sign * 5 * s, -sign * 5 * s_rate)
        motion.dof("ankle_inversion", side, sign * 2 * s, sign * 2 * s_rate)
    motion.spine("x", -2.5 * s, -2.5 * s_rate)
    wrenches = []
    for side in ("Left", "Right"):
        lateral = _LATERAL[side]
        fz = bw * (share if side == "Left" else 1.0 - share)
        fx = bw * 0.012 * shift[:, 1]
        fy = -lateral * 0.015 * fz + bw * 0.02 * s_rate
        x_cop = _COP_X_STAND + 0.02 * b[:, 12]
        y_cop = lateral * _COP_Y_STAND + 0.008 * s
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, -lateral * _FREE_MOMENT * fz))
    return motion, np.concatenate(wrenches, axis=1)


_GENERATORS = {"walking": _walking, "rotating": _rotating, "standing": _standing, "none": _none}


def _check_actions(actions):
    if isinstance(actions, str):
        actions = (actions,)
    try:
        actions = tuple(actions)
    except TypeError:
        raise ValueError(f"actions must be a sequence of action names, got {actions!r}") from None
    supported = ", ".join(repr(a) for a in SUPPORTED_ACTIONS)
    if not actions:
        raise ValueError(f"actions must name at least one action; supported: {supported}")
    unknown = [a for a in actions if not isinstance(a, str) or a not in _TRANSITIONS]
    if unknown:
        raise ValueError(f"unknown action(s) {', '.join(map(repr, unknown))}; supported actions "
                         f"are {supported}")
    if len(set(actions)) != len(actions):
        raise ValueError(f"actions must not repeat, got {actions!r}")
    return actions


def _as_generator(random_state):
    if isinstance(random_state, np.random.Generator):
        return random_state
    seed = check_random_state(random_state).randint(np.iinfo(np.int32).max)
    return np.random.default_rng(seed)


def _action_sequence(actions, duration, rng):
    """Markov chain of (action index, duration) blocks covering ``duration`` seconds."""
    m = len(actions)
    matrix = np.zeros((m, m))
    for i, a in enumerate(actions):
        for j, b in enumerate(actions):
            matrix[i, j] = _TRANSITIONS[a].get(b, 0.0)  # never a self-transition
        if matrix[i].sum() > 0:
            matrix[i] /= matrix[i].sum()
    sequence, lengths = [int(rng.integers(m))], []
    total = 0.0
    while True:
        low, high = _DURATIONS[actions[sequence[-1]]]
        lengths.append(rng.uniform(low, high))
        total += lengths[-1]
        if total >= duration or m == 1:
            break
        sequence.append(int(rng.choice(m, p=matrix[sequence[-1]])))
    return np.array(sequence), np.cumsum(lengths)


def make_recording(duration=480.0, fs=25.0, mass=79.0,
                   actions=("walking", "rotating", "standing", "none"), random_state=None):
    """Synthesize a labelled recording of a person walking in a room, in the format of the logs.

    The recording follows the paper's experiment (under 8 minutes of a subject walking naturally in a
    room, four annotated actions) with the sensor stack of the paper: the 66 joint angles and
    velocities of the inverse kinematics and the wrenches of the two sensorized shoes. The person
    switches between actions at random, with smooth transitions, so that models trained on it face
    the same problems as on real data: short windows, transient phases and class imbalance.

    Parameters
    ----------
    duration : float, default=480.0
        Length of the recording in seconds.
    fs : float, default=25.0
        Sampling rate in Hz (the paper resamples to 25 Hz).
    mass : float, default=79.0
        Body mass in kg. It scales the shoe forces and torques (body weight ``mass * 9.81`` N); the
        motion does not depend on it.
    actions : sequence of str, default=("walking", "rotating", "standing", "none")
        The actions the person performs, among ``"walking"``, ``"rotating"`` (turning on the spot),
        ``"standing"`` (quiet stance) and ``"none"`` (other movements in place). Only these labels
        appear.
    random_state : int, numpy.random.RandomState, numpy.random.Generator or None, default=None
        Seed of the recording: the same integer gives the same recording.

    Returns
    -------
    X : pandas.DataFrame of shape (round(duration * fs), 144)
        The channels of :data:`~sklearn_gmoe.channels.CHANNELS` in that order, float64: angles (rad),
        velocities (rad/s), shoe forces (N) and torques (N m). The index, named ``"time"``, is the
        time in seconds from 0, at ``1 / fs`` steps.
    y : pandas.Series of str
        The action label of each frame (name ``"label"``, same index as ``X``).

    Raises
    ------
    ValueError
        If ``duration``, ``fs`` or ``mass`` is not a positive number, or ``actions`` is empty,
        repeats a name or names an unsupported action (the message lists the supported ones).

    See Also
    --------
    load_recording : Load a real log into the same ``(X, y)`` format.

    Notes
    -----
    What is modelled:

    - Actions form a Markov chain over blocks with no self-transitions (each action is followed by
      one of the others, with fixed probabilities) and durations drawn uniformly, 5 to 12 s for
      walking and 3 to 10 s (rotating 3 to 8 s) for the others; the last block is cut at
      ``duration``. The motion cross-fades over 0.5 s centred on each label switch (smooth blend of
      the two actions, C2-continuous), so transient frames exist and carry the label of the block
      they belong to.
    - Walking: a gait phase with a cadence of 0.9 to 1.05 strides/s that drifts slowly (about 3.5 %
      stride-to-stride variability, and a few percent in amplitude), driving sagittal hip (30 deg of
      flexion to 10 deg of extension), knee (0 to about 60 deg of flexion) and ankle curves shaped
      after normative gait data, the left leg half a stride behind the right one; hip adduction and
      rotation, arm swing in counter-phase with the leg of the same side, elbow swing, trunk
      counter-rotation and lateral sway and head stabilization.
    - Rotating: turning on the spot in slower, shorter, asymmetric steps (the leg on the side of the
      turn leads), hip yaw opening towards the turn, trunk and head turned towards it, sideways shear
      and a twisting free moment under the shoes. The direction changes from block to block.
    - Standing: quiet stance with antero-posterior (ankle) and medio-lateral (hip) sway, the weight
      shared by the two feet with a bias that changes from block to block.
    - None: other movements in place: arm and wrist gestures, trunk bending and twisting, looking
      around and shifting the weight from one foot to the other.
    - Shoe wrenches are ground reaction forces on the foot in the shoe frame (x forward, y to the
      left, z up, so ``fz`` is positive when loaded, as in the logs). In gait, the vertical force is
      M-shaped over stance with two peaks of about 1.2 body weights, zero in swing, with double
      support; the two feet carry the body weight on average. The antero-posterior force brakes then
      propels, the lateral force points to the midline; torques follow from the force applied at a
      centre of pressure moving from heel to toe in stance (``tx = y fz``, ``ty = -x fz``), plus a
      free moment.
    - Velocities are the analytic time derivatives of the angles (motion and cross-fades), plus
      noise. Sensor noise is white: 0.15 deg on angles, 0.03 rad/s on velocities, 2 N on vertical
      and 1.2 N on horizontal forces, 0.3 N m on torques. Each recording draws its own cadence, gait
      amplitudes and small posture offsets (about 1 deg) around a rest posture taken from real
      logs.

    What is not: no whole-body dynamics (forces are not derived from the motion through a model of
    the body, so e.g. vertical accelerations and force are only consistent on average), no walking
    path or room geometry, no speed changes beyond the cadence drift, no inverse kinematics artefacts
    (angle wrapping, marker or suit drift), no sensor drift or delay, and one generic subject: the
    motion is the same for every ``mass``. Do not expect accuracies on it to carry over to real data
    as numbers; it is for examples, tests and checking that models learn what they should.

    Examples
    --------
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=60.0, random_state=0)
    >>> X.shape
    (1500, 144)
    >>> X.index.name, y.name
    ('time', 'label')
    >>> bool(set(y) <= {"walking", "rotating", "standing", "none"})
    True
    >>> body_weight = 79.0 * 9.81
    >>> bool(abs((X["l_shoe_fz"] + X["r_shoe_fz"]).mean() / body_weight - 1) < 0.05)
    True
    """
    duration = _check_positive(duration, "duration")
    fs = _check_positive(fs, "fs")
    mass = _check_positive(mass, "mass")
    actions = _check_actions(actions)
    rng = _as_generator(random_state)

    n = max(1, int(round(duration * fs)))
    t = np.arange(n) / fs
    sequence, ends = _action_sequence(actions, duration, rng)
    block = np.minimum(np.searchsorted(ends, t, side="right"), len(sequence) - 1)

    # cross-fade weights (and their time derivatives) of the actions, from the nearest switch
    weights = np.zeros((n, len(actions)))
    weight_rate = np.zeros((n, len(actions)))
    if len(sequence) > 1:
        switches = ends[:-1]
        later = np.minimum(np.searchsorted(switches, t), len(switches) - 1)
        earlier = np.maximum(later - 1, 0)
        nearest = np.where(np.abs(t - switches[earlier]) <= np.abs(t - switches[later]),
                           earlier, later)
        x = np.clip((t - switches[nearest]) / _CROSSFADE + 0.5, 0.0, 1.0)
        fade = x ** 3 * (x * (6 * x - 15) + 10)  # smootherstep
        fade_rate = 30 * x ** 2 * (1 - x) ** 2 / _CROSSFADE
        rows = np.arange(n)
        block_before, block_after = nearest, nearest + 1
        weights[rows, sequence[block_before]] = 1.0 - fade
        weights[rows, sequence[block_after]] = fade
        weight_rate[rows, sequence[block_before]] = -fade_rate
        weight_rate[rows, sequence[block_after]] = fade_rate
    else:
        weights[:, sequence[0]] = 1.0
        block_before = block_after = np.zeros(n, dtype=np.intp)

    body_weight = mass * GRAVITY
    turn = rng.choice([-1.0, 1.0], len(sequence))
    bias = 0.5 + rng.uniform(-0.05, 0.05, len(sequence))
    offsets = rng.normal(0.0, 1.0, len(JOINTS)) * _OFFSET_SCALE
    noise_rng = np.random.default_rng(rng.integers(2 ** 63))
    generator_seeds = rng.integers(2 ** 63, size=len(SUPPORTED_ACTIONS))

    q = np.zeros((n, len(JOINTS)))
    qd = np.zeros((n, len(JOINTS)))
    wrench = np.zeros((n, len(WRENCHES)))
    for a, action in enumerate(actions):
        # each action is evaluated only where it contributes: its blocks and the fades around them
        rows = np.flatnonzero(weights[:, a] > 0)
        if not rows.size:
            continue
        w, w_rate = weights[rows, a], weight_rate[rows, a]
        # per-block parameters of this action, valid over its block and the fades around it
        own = np.where(sequence[block_after[rows]] == a, block_after[rows], block_before[rows])
        ctx = {"body_weight": body_weight, "turn_direction": turn[own], "weight_bias": bias[own]}
        seed = generator_seeds[SUPPORTED_ACTIONS.index(action)]
        motion, force = _GENERATORS[action](t[rows], np.random.default_rng(seed), ctx)
        angle = (motion.q * w).T
        rate = (motion.qd * w + motion.q * w_rate).T
        force *= w[:, None]
        # scatter by contiguous runs of frames (slices are much cheaper than fancy indexing)
        cuts = np.r_[0, np.flatnonzero(np.diff(rows) != 1) + 1, rows.size]
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            frames = slice(rows[lo], rows[hi - 1] + 1)
            q[frames] += angle[lo:hi]
            qd[frames] += rate[lo:hi]
            wrench[frames] += force[lo:hi]

    values = np.empty((n, len(CHANNELS)))
    angles, velocities = values[:, :len(JOINTS)], values[:, len(JOINTS):2 * len(JOINTS)]
    angles[:] = np.deg2rad(q + (_REST + offsets))
    angles += noise_rng.normal(0.0, np.deg2rad(0.15), angles.shape)
    velocities[:] = np.deg2rad(qd)
    velocities += noise_rng.normal(0.0, 0.03, velocities.shape)
    force_noise = np.array([1.2, 1.2, 2.0, 0.3, 0.3, 0.3] * 2)
    values[:, 2 * len(JOINTS):] = wrench + noise_rng.normal(0.0, 1.0, wrench.shape) * force_noise

    index = pd.Index(t, dtype=np.float64, name="time")
    X = pd.DataFrame(values, columns=list(CHANNELS), index=index, copy=False)
    labels = np.asarray(actions, dtype=object)[sequence[block]]
    return X, _label_series(labels, index)

