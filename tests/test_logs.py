"""Tests of sklearn_gmoe.datasets._logs: load_recording, the loader of the paper's logs."""

import doctest
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sklearn_gmoe.datasets._logs as logs
from sklearn_gmoe.channels import (
    ANGLES, CHANNELS, JOINTS, LEFT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE, RIGHT_KNEE_FLEXION,
    RIGHT_SHOE_VERTICAL_FORCE,
)
from sklearn_gmoe.datasets import RecordingGapWarning, load_recording, make_recording

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SHARED_LOGS = {"lifting_2022_04_19_25hz.txt": (1304, 10), "lifting_2022_05_11_25hz.txt": (2433, 12)}
EPOCH = 1650358555.427429


def runs(labels):
    """(label, start, stop) of the constant runs of a label array."""
    labels = np.asarray(labels)
    cuts = np.r_[0, np.flatnonzero(labels[1:] != labels[:-1]) + 1, len(labels)]
    return [(labels[a], a, b) for a, b in zip(cuts[:-1], cuts[1:])]


def write_log(path, X, y=None, *, t0=EPOCH, time=None, float_format="%.17g"):
    # %.17g round-trips float64 exactly
    """Write ``(X, y)`` in the format of the paper's logs (epoch time first, label last)."""
    frame = X.copy()
    frame.insert(0, "time", (X.index.to_numpy() if time is None else time) + t0)
    if y is not None:
        frame["label"] = np.asarray(y)
    frame.to_csv(path, sep=" ", index=False, float_format=float_format)
    return path


# --------------------------------------------------------------------------------------------------
# load_recording on written logs
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def short():
    return make_recording(duration=20.0, random_state=2)


@pytest.fixture(scope="module")
def short_log(short, tmp_path_factory):
    """The short recording written once as a log; tests edit copies of its lines."""
    X, y = short
    return write_log(tmp_path_factory.mktemp("logs") / "short.txt", X, y).read_text().splitlines()


def edited(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def fields(lines):
    return [line.split(" ") for line in lines]


def with_times(lines, t):
    """Lines of a log with the time column replaced by ``EPOCH + t``."""
    rows = fields(lines[1:])
    return lines[:1] + [" ".join([repr(float(EPOCH + tk))] + row[1:]) for tk, row in zip(t, rows)]


def test_round_trip(tmp_path, short, short_log):
    X, y = short
    path = edited(tmp_path / "session.txt", short_log)  # as written by write_log
    header = path.read_text().splitlines()[0].split(" ")
    assert header[0] == "time" and header[-1] == "label" and len(header) == 146
    X2, y2 = load_recording(path)
    pd.testing.assert_index_equal(X2.columns, X.columns)
    np.testing.assert_allclose(X2.index.to_numpy(), X.index.to_numpy(), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(X2.to_numpy(), X.to_numpy())
    assert X2.index.name == "time" and (X2.dtypes == np.float64).all()
    pd.testing.assert_series_equal(y2, y, check_index=False)
    # columns in another order load the same
    shuffled = [" ".join(row[::-1]) for row in fields(short_log)]
    X3, _ = load_recording(edited(tmp_path / "shuffled.txt", shuffled))
    np.testing.assert_array_equal(X3.to_numpy(), X.to_numpy())


def test_the_logs_own_time_is_kept_as_the_start_time(tmp_path, short_log):
    lines = list(short_log)
    path = edited(tmp_path / "session.txt", lines)
    logged = np.array([float(line.split(" ", 1)[0]) for line in lines[1:]])
    for fs in (None, 10.0):
        X, _ = load_recording(path, fs=fs)
        assert X.attrs["start_time"] == logged[0]
        # the index from the first frame, the log's time by adding the start
        if fs is None:
            np.testing.assert_allclose(X.index + X.attrs["start_time"], logged, rtol=0, atol=1e-6)
        else:
            np.testing.assert_allclose(np.diff(X.index), 0.1, atol=1e-9)
            assert X.index[0] == 0.0


def test_none_label_is_a_class(tmp_path, short_log):
    lines = [line.rsplit(" ", 1)[0] + " None" if 0 < k <= 10 else line
             for k, line in enumerate(short_log)]
    _, y = load_recording(edited(tmp_path / "none.txt", lines))
    assert not y.isna().any()
    assert (y.iloc[:10] == "None").all() and y.iloc[10] != "None"
    assert isinstance(y.iloc[0], str)


def test_log_without_labels(tmp_path, short, short_log):
    X, _ = short
    X2, y2 = load_recording(edited(tmp_path / "unlabelled.txt", without_columns(short_log, {"label"})))
    assert y2 is None
    np.testing.assert_array_equal(X2.to_numpy(), X.to_numpy())
    _, y3, segments = load_recording(tmp_path / "unlabelled.txt", return_segments=True)
    assert y3 is None and (segments == 0).all()


def test_resample_100hz_to_25hz(tmp_path):
    rng = np.random.default_rng(0)
    n = 600  # 6 s at 100 Hz, with timestamp jitter
    t = np.arange(n) / 100.0 + rng.uniform(-0.002, 0.002, n)
    t[0] = 0.0
    slope = rng.normal(size=len(CHANNELS))
    offset = rng.normal(size=len(CHANNELS))
    values = offset + np.outer(t, slope)
    values[:, 5] = np.sin(2 * np.pi * 0.5 * t)
    X = pd.DataFrame(values, columns=list(CHANNELS), index=pd.Index(t, name="time"))
    labels = np.where(t < 2.337, "standing", np.where(t < 4.0, "walking", "None"))
    path = write_log(tmp_path / "log100.txt", X, labels, time=t)
    X25, y25 = load_recording(path, fs=25.0, wrap_angles=False)  # straight lines, not angles
    expected_time = np.arange(int(np.floor(t[-1] * 25.0)) + 1) / 25.0
    assert len(X25) == len(expected_time) == 150
    np.testing.assert_allclose(X25.index.to_numpy(), expected_time, atol=1e-6)
    grid = X25.index.to_numpy()
    # linear channels are interpolated exactly, a sine to within the interpolation error
    linear = [k for k in range(len(CHANNELS)) if k != 5]
    expected = offset + np.outer(grid, slope)
    np.testing.assert_allclose(X25.to_numpy()[:, linear], expected[:, linear], atol=1e-6)
    np.testing.assert_allclose(X25.iloc[:, 5], np.sin(2 * np.pi * 0.5 * grid), atol=2e-3)
    # labels of the nearest frame
    nearest = np.argmin(np.abs(t[None, :] - grid[:, None]), axis=1)
    np.testing.assert_array_equal(y25.to_numpy(), labels[nearest])
    assert y25.iloc[-1] == "None" and y25.name == "label"
    # not resampling keeps the frames
    X100, _ = load_recording(path)
    assert len(X100) == n


def test_resample_between_25hz_and_other_rates(tmp_path, short):
    X, y = short
    path = write_log(tmp_path / "log25.txt", X, y, t0=0.0)  # exact times: grids hit the frames
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordingGapWarning)  # upsampling is not a gap
        X100, y100 = load_recording(path, fs=100.0)
        X10, y10 = load_recording(path, fs=10.0)
    assert len(X100) == 4 * (len(X) - 1) + 1
    np.testing.assert_allclose(X100.to_numpy()[::4], X.to_numpy(), atol=1e-9)
    assert len(X10) == 200
    np.testing.assert_allclose(X10.to_numpy()[::2], X.to_numpy()[::5], atol=1e-9)
    assert (y10.to_numpy()[::2] == y.to_numpy()[::5]).all()


def test_gap_warns_and_splits_segments(tmp_path, short, short_log):
    X, y = short
    keep = (X.index < 7.99) | (X.index > 9.99)  # drop 8.00 .. 9.96 s: last frame 7.96, next 10.00
    lines = short_log[:1] + [line for line, kept in zip(short_log[1:], keep) if kept]
    path = edited(tmp_path / "gap.txt", lines)
    with pytest.warns(RecordingGapWarning, match=r"7\.960 s to 10\.000 s \(2\.040 s\)") as record:
        X2, y2, segments = load_recording(path, return_segments=True)
    assert issubclass(RecordingGapWarning, UserWarning)
    gaps = [w.message.gaps for w in record if isinstance(w.message, RecordingGapWarning)]
    np.testing.assert_allclose(gaps[0], [(7.96, 10.0)], atol=1e-6)
    assert len(X2) == keep.sum()
    assert segments.name == "segment" and segments.index.equals(X2.index)
    assert segments.dtype.kind == "i"
    assert (segments[X2.index < 8.0] == 0).all() and (segments[X2.index > 9.0] == 1).all()

    # resampling never interpolates across the gap
    with pytest.warns(RecordingGapWarning):
        X10, y10, seg10 = load_recording(path, fs=10.0, return_segments=True)
    grid = X10.index.to_numpy()
    assert not ((grid > 7.96 + 1e-6) & (grid < 10.0 - 1e-6)).any()
    assert set(seg10) == {0, 1}
    t = X2.index.to_numpy()  # times as read (epoch seconds carry about 0.2 us of rounding)
    source = X2
    for segment, mask in ((0, t < 8.0), (1, t > 9.0)):
        part = seg10.to_numpy() == segment
        for channel in (RIGHT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE):
            expected = np.interp(grid[part], t[mask], source[channel].to_numpy()[mask])
            np.testing.assert_allclose(X10[channel].to_numpy()[part], expected, atol=1e-9)
    assert grid[seg10.to_numpy() == 1][0] == pytest.approx(10.0, abs=1e-6)


def test_gap_detection_uses_the_median_step(tmp_path, short, short_log):
    X, y = short
    t = X.index.to_numpy().copy()
    t[100:] += 0.05  # one step of 0.09 s at 25 Hz: longer than 1.5 x 0.04 s
    with pytest.warns(RecordingGapWarning, match="1 gap"):
        _, _, segments = load_recording(edited(tmp_path / "g.txt", with_times(short_log, t)),
                                        return_segments=True)
    assert (segments.to_numpy() == (np.arange(len(t)) >= 100)).all()
    t = X.index.to_numpy().copy()
    t[100:] += 0.015  # 0.055 s: jitter, not a gap
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordingGapWarning)
        load_recording(edited(tmp_path / "j.txt", with_times(short_log, t)))


def without_columns(lines, names):
    header = lines[0].split(" ")
    keep = [k for k, name in enumerate(header) if name not in names]
    rows = [line.split(" ") for line in lines]
    return [" ".join(row[k] for k in keep) for row in rows]


def test_missing_columns(tmp_path, short_log):
    lines = without_columns(short_log, {"jLeftKnee_roty_vel", "r_shoe_tz"})
    with pytest.raises(ValueError, match="missing.*'jLeftKnee_roty_vel'.*'r_shoe_tz'"):
        load_recording(edited(tmp_path / "missing.txt", lines))
    with pytest.raises(ValueError, match="missing.*'time'"):
        load_recording(edited(tmp_path / "no_time.txt", without_columns(short_log, {"time"})))
    comma = [line.replace(" ", ",") for line in short_log[:20]]
    with pytest.raises(ValueError, match="space-separated"):
        load_recording(edited(tmp_path / "comma.txt", comma))


def test_unknown_columns_warn_and_are_ignored(tmp_path, short, short_log):
    lines = [line + (" battery" if k == 0 else " 1.0") for k, line in enumerate(short_log)]
    with pytest.warns(UserWarning, match="battery"):
        X2, _ = load_recording(edited(tmp_path / "extra.txt", lines))
    assert list(X2.columns) == list(CHANNELS)
    np.testing.assert_array_equal(X2.to_numpy(), short[0].to_numpy())


def test_non_numeric_value(tmp_path, short_log):
    lines = list(short_log)
    column = lines[0].split(" ").index("jLeftKnee_roty_vel")
    fields = lines[5].split(" ")  # data row 5, line 6
    fields[column] = "abc"
    lines[5] = " ".join(fields)
    with pytest.raises(ValueError, match=r"'abc'.*'jLeftKnee_roty_vel'.*row 5 \(line 6"):
        load_recording(edited(tmp_path / "text.txt", lines))
    fields[column] = "inf"
    lines[5] = " ".join(fields)
    with pytest.raises(ValueError, match=r"non-finite.*'jLeftKnee_roty_vel'.*row 5"):
        load_recording(edited(tmp_path / "inf.txt", lines))
    # blank lines are skipped, and the line number still points at the bad value
    lines.insert(2, "")
    with pytest.raises(ValueError, match=r"row 5 \(line 7"):
        load_recording(edited(tmp_path / "blank.txt", lines))


def test_time_must_increase(tmp_path, short_log):
    lines = list(short_log)
    lines[51] = lines[50].split(" ", 1)[0] + " " + lines[51].split(" ", 1)[1]  # repeat a time
    with pytest.raises(ValueError, match="time does not strictly increase.*row 51"):
        load_recording(edited(tmp_path / "dup.txt", lines))
    lines = short_log[:1] + short_log[:0:-1]  # backwards
    with pytest.raises(ValueError, match="strictly increase"):
        load_recording(edited(tmp_path / "back.txt", lines))


def test_empty_files(tmp_path, short_log):
    with pytest.raises(ValueError, match="empty"):
        load_recording(edited(tmp_path / "empty.txt", []))
    with pytest.raises(ValueError, match="no data rows"):
        load_recording(edited(tmp_path / "header.txt", short_log[:1]))


def test_missing_label_value(tmp_path, short_log):
    lines = list(short_log)
    n = len(lines[0].split(" "))
    lines[3] = lines[3].rsplit(" ", 1)[0]  # data row 3 loses its label field
    path = edited(tmp_path / "label.txt", lines)
    with pytest.raises(ValueError, match=rf"^line 4 of {re.escape(str(path))} has {n - 1} fields, the header has "
                                         rf"{n}: .*a value missing"):
        load_recording(path)


def test_a_line_with_a_field_missing_names_the_line_and_the_counts(tmp_path, short_log):
    lines = list(short_log)
    n = len(lines[0].split(" "))
    row = lines[16].split(" ")
    del row[50]  # a channel's value missing in the middle: the label shifts into 'r_shoe_tz'
    lines[16] = " ".join(row)
    path = edited(tmp_path / "short_row.txt", lines)
    with pytest.raises(ValueError, match=rf"^line 17 of {re.escape(str(path))} has {n - 1} fields, the header has {n}:"):
        load_recording(path)
    # blank lines count as lines of the file
    lines.insert(3, "")
    with pytest.raises(ValueError, match=rf"line 18 of .* has {n - 1} fields"):
        load_recording(edited(tmp_path / "blank.txt", lines))
    # a file object has no name: the row of the data, and the counts
    with open(path) as handle:
        with pytest.raises(ValueError, match=rf"^data row 16 has {n - 1} fields, the header has {n}:"):
            load_recording(handle)


@pytest.mark.parametrize("row", [1, 7])
def test_row_with_too_many_fields(tmp_path, short_log, row):
    lines = list(short_log)
    n = len(lines[0].split(" "))
    lines[row] += " 1.0 2.0"  # (data row 1: pandas only warns, without a line number)
    path = edited(tmp_path / "long.txt", lines)
    with pytest.raises(ValueError, match=rf"^line {row + 1} of {re.escape(str(path))} has {n + 2} fields, the "
                                         rf"header has {n}: .*a value too many"):
        load_recording(path)
    if row == 7:  # the reader's own line count without a file name
        with open(path) as handle:
            with pytest.raises(ValueError, match=rf"^line 8 has {n + 2} fields, the header has {n}"):
                load_recording(handle)


def test_load_recording_bad_rate(tmp_path, short_log):
    path = edited(tmp_path / "ok.txt", short_log)
    for fs in (0.0, -25.0, np.inf, "25"):
        with pytest.raises(ValueError, match="fs"):
            load_recording(path, fs=fs)


def test_a_column_named_twice_is_an_error(tmp_path):
    X, y = make_recording(duration=2.0, random_state=0)
    twice = X.rename(columns={"l_shoe_fx": "l_shoe_fz"})
    path = write_log(tmp_path / "twice.txt", twice, y)
    with pytest.raises(ValueError, match=r"twice.txt: column\(s\) named more than once in the header: 'l_shoe_fz'"):
        load_recording(path)


def test_docstring_examples():
    result = doctest.testmod(logs, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 8
    assert result.failed == 0


# --------------------------------------------------------------------------------------------------
# load_recording: angles brought to one turn
# --------------------------------------------------------------------------------------------------

def test_angles_one_turn_off_or_wrapping_in_time_are_brought_to_one_turn(tmp_path):
    X, y = make_recording(duration=8.0, random_state=0)
    odd = X.copy()
    odd["jLeftKnee_rotx_val"] -= 2 * np.pi  # one turn off, as in the 2022-05-11 log
    odd["jLeftKnee_rotz_val"] += 4 * np.pi
    # a channel that crosses +-pi: logged wrapped into (-pi, pi]
    crossing = np.linspace(2.8, 3.6, len(X))
    odd["jT9T8_rotx_val"] = np.angle(np.exp(1j * crossing))
    path = write_log(tmp_path / "odd.txt", odd, y)
    loaded, _ = load_recording(path)
    np.testing.assert_allclose(loaded["jLeftKnee_rotx_val"], X["jLeftKnee_rotx_val"], atol=1e-12)
    np.testing.assert_allclose(loaded["jLeftKnee_rotz_val"], X["jLeftKnee_rotz_val"], atol=1e-12)
    # continuous; its median 3.2 is beyond pi: one turn down
    np.testing.assert_allclose(loaded["jT9T8_rotx_val"], crossing - 2 * np.pi, atol=1e-12)
    others = [c for c in X.columns if c not in ("jLeftKnee_rotx_val", "jLeftKnee_rotz_val", "jT9T8_rotx_val")]
    np.testing.assert_allclose(loaded[others].to_numpy(), X[others].to_numpy(), rtol=0, atol=1e-12)
    as_logged, _ = load_recording(path, wrap_angles=False)
    np.testing.assert_allclose(as_logged["jLeftKnee_rotx_val"], odd["jLeftKnee_rotx_val"])
    np.testing.assert_allclose(as_logged["jT9T8_rotx_val"], odd["jT9T8_rotx_val"])


def test_a_median_of_exactly_minus_pi_becomes_pi(tmp_path):
    # the interval is (-pi, pi]: a channel at exactly -pi is shifted one turn up, to pi
    X, y = make_recording(duration=1.0, random_state=0)
    X["jT9T8_rotx_val"] = -np.pi
    X2, _ = load_recording(write_log(tmp_path / "minus_pi.txt", X, y))
    assert (X2["jT9T8_rotx_val"] == np.pi).all()
    X3, _ = load_recording(tmp_path / "minus_pi.txt", wrap_angles=False)
    assert (X3["jT9T8_rotx_val"] == -np.pi).all()


@pytest.mark.skipif(not (DATA / "lifting_2022_05_11_25hz.txt").exists(), reason="shared logs absent")
def test_the_shared_log_one_turn_off_is_brought_to_one_turn():
    X, _ = load_recording(DATA / "lifting_2022_05_11_25hz.txt")
    raw, _ = load_recording(DATA / "lifting_2022_05_11_25hz.txt", wrap_angles=False)
    angles = list(ANGLES)
    assert (raw[angles].median().abs() > np.pi).sum() == 2
    assert (X[angles].median().abs() <= np.pi).all()
    np.testing.assert_allclose(np.diff(X[angles], axis=0), np.diff(raw[angles], axis=0), atol=1e-9)


# --------------------------------------------------------------------------------------------------
# The shared real logs
# --------------------------------------------------------------------------------------------------

def shared_log(name):
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"shared log {path} not available")
    return path


def read_log_text(path):
    """The header and the rows of a log as text fields, read without pandas."""
    with open(path) as handle:
        rows = [line.split() for line in handle if line.strip()]
    return rows[0], rows[1:]


@pytest.mark.parametrize("name", sorted(SHARED_LOGS))
def test_load_shared_logs(name):
    frames, classes = SHARED_LOGS[name]
    X, y = load_recording(shared_log(name))
    assert X.shape == (frames, 144)
    assert list(X.columns) == list(CHANNELS)
    assert (X.dtypes == np.float64).all()
    # the values are those written in the file, column by column, and times count from the first
    header, rows = read_log_text(shared_log(name))
    text = np.array(rows, dtype=object)
    raw, labels = load_recording(shared_log(name), wrap_angles=False)
    for channel in CHANNELS:
        expected = np.array([float(v) for v in text[:, header.index(channel)]])
        np.testing.assert_allclose(raw[channel].to_numpy(), expected, rtol=1e-15, atol=0,
                                   err_msg=channel)
    epoch = np.array([float(v) for v in text[:, header.index("time")]])
    np.testing.assert_allclose(X.index.to_numpy(), epoch - epoch[0], rtol=0, atol=1e-6)
    assert list(labels) == list(text[:, header.index("label")])
    # wrapping moves angles by whole turns only, and leaves velocities and wrenches alone
    turns = (X[list(ANGLES)].to_numpy() - raw[list(ANGLES)].to_numpy()) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    others = [c for c in CHANNELS if c not in ANGLES]
    pd.testing.assert_frame_equal(X[others], raw[others], check_exact=True)
    assert X.index.name == "time" and X.index[0] == 0.0
    step = np.diff(X.index.to_numpy())
    assert np.all(step > 0) and abs(np.median(step) - 0.04) < 0.001  # 25 Hz
    assert y.name == "label" and y.index.equals(X.index)
    assert y.nunique() == classes
    assert "None" in set(y) and not y.isna().any()
    assert {"standing", "stooping", "bending"} <= set(y)
    # labels come in contiguous blocks, the last one is None
    assert len(runs(y.to_numpy())) == classes
    assert y.iloc[-1] == "None" or "back" in y.iloc[-1]
    X25, y25 = load_recording(shared_log(name), fs=25.0)
    assert abs(len(X25) - frames) <= 0.01 * frames
    assert set(y25) == set(y)


def hip_flexion(X, side):
    # hip flexion lowers Hip_roty in the logs (squats, stoops)
    return -np.degrees(X[f"j{side}Hip_roty_val"].to_numpy())


@pytest.mark.parametrize("name", sorted(SHARED_LOGS))
def test_named_channels_match_the_real_logs(name):
    X, y = load_recording(shared_log(name))
    lifting = y.to_numpy() != "None"
    for side, channel in (("Right", RIGHT_KNEE_FLEXION), ("Left", LEFT_KNEE_FLEXION)):
        ranges = {axis: np.ptp(X[f"j{side}Knee_rot{axis}_val"].to_numpy()[lifting])
                  for axis in "xyz"}
        # flexion is the knee axis with the largest sagittal range while squatting and stooping
        assert channel == f"j{side}Knee_rot{max(ranges, key=ranges.get)}_val"
        knee = np.degrees(X[channel].to_numpy()[lifting])
        assert np.percentile(knee, 1) > -5.0  # positive = flexion
        assert knee.max() > 20.0
        # the hip flexes with the knee, lowering Hip_roty (the convention of hip_flexion)
        assert np.corrcoef(knee, hip_flexion(X[lifting], side))[0, 1] > 0.5
    # shoes measure the ground reaction on the foot: positive vertical force
    left, right = X[LEFT_SHOE_VERTICAL_FORCE], X[RIGHT_SHOE_VERTICAL_FORCE]
    assert left.min() > 0 and right.min() > 0
    assert 400.0 < np.median(left + right) < 1200.0


def test_joints_and_channels_agree():
    assert len(JOINTS) == 66 and len(CHANNELS) == 144
    assert RIGHT_KNEE_FLEXION in ANGLES and LEFT_KNEE_FLEXION in ANGLES
    assert LEFT_SHOE_VERTICAL_FORCE == "l_shoe_fz" and RIGHT_SHOE_VERTICAL_FORCE == "r_shoe_fz"
