"""The input checks: every bad frame, label, channel and parameter gets an error that names it."""

import numpy as np
import pytest
from skorch.callbacks import Callback


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_frames_name_the_channel_and_row(recording, bad, small):
    X, y = recording
    X = X.copy()
    X.iloc[17, 3] = bad
    with pytest.raises(ValueError, match=rf"channel '{X.columns[3]}' at row 17"):
        small("gmoe").fit(X, y)


def test_bad_labels_and_lengths_are_explained(recording, small):
    X, y = recording
    with pytest.raises(ValueError, match="y has 99 labels but X has 100 frames"):
        small("gmoe").fit(X.iloc[:100], y.iloc[:99])
    labels = y.iloc[:200].astype(object).copy()
    labels.iloc[7] = np.nan
    with pytest.raises(ValueError, match="missing label at row 7.*keep_default_na"):
        small("gmoe").fit(X.iloc[:200], labels)
    with pytest.raises(ValueError, match="at least window \\+ horizon = 10 frames"):
        small("gmoe", validation_fraction=0.0).fit(X.iloc[:8], y.iloc[:8])


def test_non_numeric_channels_are_named(recording, small):
    X, y = recording
    X = X.iloc[:200].copy()
    X["label"] = y.iloc[:200]
    with pytest.raises(ValueError, match=r"non-numeric channels \['label'\]"):
        small("gmoe").fit(X, y.iloc[:200])


def test_missing_or_reordered_channels_at_predict(recording, fitted):
    X, _ = recording
    with pytest.raises(ValueError, match=r"missing \['l_shoe_fz'\]"):
        fitted.predict(X.drop(columns="l_shoe_fz"))
    with pytest.raises(ValueError, match="another order.*column 0 is 'r_shoe_tz'"):
        fitted.predict(X[X.columns[::-1]])
    with pytest.raises(ValueError, match="X has 143 features, but GMoERegressorClassifier is expecting 144 features"):
        fitted.predict(X.to_numpy()[:, :-1])


def test_duplicate_channel_names_are_an_error(recording, small):
    X, y = recording
    twice = X.rename(columns={X.columns[1]: X.columns[0]})
    with pytest.raises(ValueError, match=rf"duplicate channel names \['{X.columns[0]}'\]"):
        small("gmoe").fit(twice, y)


@pytest.mark.parametrize(
    "params, match",
    [
        ({"window": 0}, "window"),
        ({"horizon": 0}, "horizon"),
        ({"b1": -1.0}, "b1"),
        ({"b2": -0.1}, "b2"),
        ({"validation_fraction": 1.0}, "validation_fraction"),
        ({"targets": ["no_such_channel"]}, r"not in the columns of X: \['no_such_channel'\]"),
    ],
)
def test_invalid_hyperparameters_are_named(recording, params, match, small):
    X, y = recording
    with pytest.raises(ValueError, match=match):
        small("gmoe", **params).fit(X.iloc[:200], y.iloc[:200])


def test_groups_give_the_recording_of_each_frame():
    from sklearn_gmoe.validation import check_groups

    assert check_groups(None, 4) is None
    np.testing.assert_array_equal(check_groups(["a", "a", "b"], 3), ["a", "a", "b"])
    with pytest.raises(ValueError, match="expected 3 values, got shape \\(2,\\)"):
        check_groups([0, 1], 3)


def test_frames_named_by_position_without_channel_names(fitted, recording):
    from sklearn_gmoe.validation import check_frames

    X, _ = recording
    values = X.to_numpy()[:10].copy()
    values[4, 7] = np.nan
    with pytest.warns(UserWarning, match="no channel names"), \
            pytest.raises(ValueError, match=rf"NaN in channel '{X.columns[7]}' at row 4;"):
        check_frames(fitted, values, reset=False)


# ---------------------------------------------------------------------------------- validation part
class _Windows(Callback):
    """Keeps the first input frame of every window of the training and validation datasets."""

    def on_train_begin(self, net, X=None, **kwargs):
        train, valid = X
        self.train, self.valid = train.windows[:, 0].clone(), valid.windows[:, 0].clone()


def test_with_several_recordings_the_last_one_is_held_out_whole(recording, small):
    X, y = recording
    X, y = X.iloc[:900], y.iloc[:900]
    groups = np.repeat(["a", "b", "c"], 300)
    windows = _Windows()
    # the linear path's window fixed at the window: windows of 5 frames
    est = small("gmoe", max_epochs=1, linear_window=5, callbacks=[("windows", windows)])
    est.fit(X, y, groups=groups)
    assert est.validation_ == "recordings"
    # window 5, horizon 5: 291 windows in each recording; the validation ones are all of "c"
    assert (len(windows.train), len(windows.valid)) == (2 * 291, 291)
    first = est.units_.to_inputs(X.to_numpy())[0][:, 0]
    np.testing.assert_allclose(np.sort(windows.valid[:, 0].numpy()), np.sort(first[600:891]), rtol=1e-6)
    np.testing.assert_allclose(np.sort(windows.train[:, 0].numpy()),
                               np.sort(np.r_[first[:291], first[300:591]]), rtol=1e-6)
    # the standardization knows the training recordings only
    np.testing.assert_allclose(est.scaler_.mean_, X.iloc[:600].mean().to_numpy(), rtol=1e-9, atol=1e-12)


def test_a_group_value_seen_again_later_is_another_recording_held_out_alone(recording, small):
    X, y = recording
    X, y = X.iloc[:900], y.iloc[:900]
    windows = _Windows()
    est = small("gmoe", max_epochs=1, linear_window=5, callbacks=[("windows", windows)])
    est.fit(X, y, groups=np.repeat(["a", "b", "a"], 300))  # three recordings, as the windows see
    assert est.validation_ == "recordings"
    # only the last 300 frames are held out: 291 windows of 5 frames and horizon 5 in each run
    assert (len(windows.train), len(windows.valid)) == (2 * 291, 291)
    np.testing.assert_allclose(est.scaler_.mean_, X.iloc[:600].mean().to_numpy(), rtol=1e-9, atol=1e-12)


def test_validation_by_recordings_needs_recordings(recording, small):
    X, y = recording
    with pytest.raises(ValueError, match="validation='recordings' holds out whole recordings, but fit got 1"):
        small("gmoe", validation="recordings").fit(X.iloc[:300], y.iloc[:300])
    est = small("gmoe", max_epochs=1).fit(X.iloc[:300], y.iloc[:300], groups=np.zeros(300))
    assert est.validation_ == "time"


# ---------------------------------------------------------------------------------- time columns
@pytest.mark.parametrize("name", ["time", "Time", "TIME", "timestamp", "Timestamps"])
def test_a_time_column_in_fit_is_named_with_how_to_drop_it(recording, small, name):
    X, y = recording
    # as pandas.read_csv of a log gives it: the time a column among the channels
    frames = X.iloc[:200].reset_index().rename(columns={"time": name})
    with pytest.raises(ValueError, match=rf"X has a column '{name}', the time of each frame.*"
                                         rf'X.drop\(columns="{name}"\).*X.set_index\("{name}"\)'):
        small("gmoe").fit(frames, y.iloc[:200])


def test_a_time_column_of_timestamps_is_named_as_a_time_column(recording, small):
    import pandas as pd

    X, y = recording
    frames = X.iloc[:200].copy()
    frames.insert(0, "timestamp", pd.Timestamp("2022-05-11") + pd.to_timedelta(X.index[:200], "s"))
    # not "non-numeric channels ... encode the action labels in y"
    with pytest.raises(ValueError, match="X has a column 'timestamp', the time of each frame"):
        small("gmoe").fit(frames, y.iloc[:200])


def test_only_time_names_are_time_columns():
    from sklearn_gmoe.validation import check_no_time_column

    # neither a short name nor one that only contains "time" is taken for the time
    check_no_time_column(["t", "lifetime", "time_s", "jLeftKnee_roty_val", "l_shoe_fz"])
    with pytest.raises(ValueError, match="'TimeStamp'"):
        check_no_time_column(["l_shoe_fz", "TimeStamp"])


def test_a_time_column_at_prediction_is_a_channel_not_seen_in_fit(recording, fitted):
    from sklearn_gmoe.validation import check_frames

    X, _ = recording
    frames = X.iloc[:20].reset_index()
    with pytest.raises(ValueError, match=r"not seen in fit \['time'\]"):
        check_frames(fitted, frames, reset=False)
    with pytest.raises(ValueError, match=r"not seen in fit \['time'\]"):
        fitted.predict(frames)


# ------------------------------------------------------------------ frame_rate
def test_frame_rate_is_inferred_from_the_time_index(recording):
    import pandas as pd

    from sklearn_gmoe.validation import frame_rate

    X, _ = recording
    assert frame_rate(X) == 25.0  # make_recording's seconds, as load_recording gives
    assert frame_rate(X.iloc[::4]) == 6.25
    assert frame_rate(X["l_shoe_fz"]) == 25.0  # a Series too
    times = np.arange(10) * 0.04
    dropped = np.delete(times, [3, 6])  # a few dropped frames: the median step
    assert frame_rate(pd.DataFrame({"a": np.zeros(8)}, index=dropped)) == 25.0
    dated = pd.DataFrame({"a": np.zeros(5)}, index=pd.date_range("2024", periods=5, freq="10ms"))
    assert frame_rate(dated) == 100.0


def test_the_default_frame_rate_is_one_constant_everywhere(recording, fitted):
    import copy
    import io
    import warnings

    from sklearn_gmoe import cli
    from sklearn_gmoe.base import ForecastNet
    from sklearn_gmoe.datasets import make_recording
    from sklearn_gmoe.plotting import plot_horizon
    from sklearn_gmoe.replay import replay
    from sklearn_gmoe.validation import DEFAULT_FRAME_RATE, frame_rate

    assert DEFAULT_FRAME_RATE == 25.0 and ForecastNet.DEFAULT_FRAME_RATE == DEFAULT_FRAME_RATE
    # make_recording's frames come at it; gmoe replay streams at it unless told (None: the
    # constant, resolved when the command runs)
    assert frame_rate(make_recording(duration=1.0, random_state=0)[0]) == DEFAULT_FRAME_RATE
    assert cli._parser().parse_args(["replay", "m", "log"]).rate is None
    # a model without frame_rate_ (saved before it) reads as the constant
    old = copy.deepcopy(fitted)
    del old.frame_rate_
    X, _ = recording
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        old.predict(X.iloc[:20])  # frames at 25 Hz: no warning
    with pytest.warns(UserWarning, match="the model was trained at 25 Hz"):
        old.predict(X.iloc[:40:2])  # 12.5 Hz
    printed = io.StringIO()
    replay(old, X.iloc[:10], rate="model", file=printed)
    assert "at 25 frames/s (40 ms a frame)" in printed.getvalue().splitlines()[0]
    # plot_horizon reads the steps of evaluate's dicts at it: step 1 is 40 ms ahead
    figure = plot_horizon({"accuracy": np.ones(5), "mae": np.ones(5)})
    assert figure.axes[0].lines[0].get_xdata()[0] == pytest.approx(1 / DEFAULT_FRAME_RATE)


def test_frame_rate_without_a_time_index_is_the_default(recording):
    import pandas as pd

    from sklearn_gmoe.validation import frame_rate

    X, _ = recording
    assert frame_rate(X.to_numpy()) is None
    assert frame_rate(X.to_numpy(), default=25.0) == 25.0
    assert frame_rate(X.reset_index(drop=True), default=25.0) == 25.0  # RangeIndex
    numbered = X.reset_index(drop=True).iloc[[0, 1, 2, 5]]  # frame numbers, not seconds
    assert frame_rate(numbered, default=25.0) == 25.0
    assert frame_rate(X.set_index(X.index.astype(str)), default=7.0) == 7.0
    assert frame_rate(X.iloc[:1], default=25.0) == 25.0


@pytest.mark.parametrize("index, row", [([0.0, 0.04, 0.04, 0.12], 2), ([0.0, 0.08, 0.04], 2),
                                        ([0.04, 0.0, 0.08], 1), ([0.0, np.nan, 0.08], 1)])
def test_frame_rate_of_a_non_increasing_index_is_a_clear_error(index, row):
    import pandas as pd

    from sklearn_gmoe.validation import frame_rate

    X = pd.DataFrame({"a": np.zeros(len(index))}, index=index)
    with pytest.raises(ValueError, match=rf"does not increase at row {row} .*X.sort_index\(\)"):
        frame_rate(X)


def test_frame_rate_parameter_is_validated(recording, small):
    X, y = recording
    for bad in (0, -25.0, "25"):
        with pytest.raises(ValueError, match="frame_rate"):
            small("gmoe", frame_rate=bad).fit(X.iloc[:200], y.iloc[:200])


def test_messages_give_times_as_plain_numbers(recording, fitted, tmp_path):
    from sklearn_gmoe.datasets import load_recording

    X, _ = recording
    X = X.copy()
    X.iloc[60, 2] = np.nan  # at 2.4 s
    with pytest.raises(ValueError, match=rf"channel '{X.columns[2]}' at row 60 \(index 2\.4\d*\)") \
            as error:
        fitted.predict(X)
    assert "np.float64" not in str(error.value)
    # a log whose time goes back, from 102.36 s to 2.4 s
    log = X.iloc[:5].fillna(0.0).reset_index()
    log["time"] = [100.0, 101.0, 102.36, 2.4, 103.0]
    log.to_csv(tmp_path / "log.txt", sep=" ", index=False)
    with pytest.raises(ValueError, match=r"time does not strictly increase: 2\.4 at data row 4 "
                                         r"\(line 5 of the file\) follows 102\.36") as error:
        load_recording(tmp_path / "log.txt")
    assert "np.float64" not in str(error.value)


def test_an_array_of_text_is_refused_as_a_dataframe_of_text_is(recording, fitted, small):
    X, y = recording
    numbers_as_text = X.iloc[:20].to_numpy().astype(str)  # numpy would read them as numbers
    with pytest.raises(ValueError, match=r"X holds text, not numbers \('[-0-9.e]+' at row 0, "
                                         r"column 0\): every channel must be numeric"):
        fitted.predict(numbers_as_text)
    with pytest.raises(ValueError, match=r"X holds text, not numbers \('1.5' at row 3, column 7\)"):
        frames = X.iloc[:20].to_numpy().astype(object)
        frames[3, 7] = "1.5"
        small("gmoe").fit(frames, y.iloc[:20])
