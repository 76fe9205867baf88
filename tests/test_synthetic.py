"""Tests of sklearn_gmoe.datasets: the log loader and the synthetic recording."""

import doctest
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sklearn_gmoe.datasets._synthetic as datasets
from sklearn_gmoe.channels import (
    ANGLES, CHANNELS, JOINTS, LEFT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE, RIGHT_KNEE_FLEXION,
    RIGHT_SHOE_VERTICAL_FORCE, VELOCITIES, WRENCHES,
)
from sklearn_gmoe.datasets import RecordingGapWarning, load_recording, make_recording

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SHARED_LOGS = {"lifting_2022_04_19_25hz.txt": (1304, 10), "lifting_2022_05_11_25hz.txt": (2433, 12)}
ACTIONS = ("walking", "rotating", "standing", "none")
G = 9.81
EPOCH = 1650358555.427429


@pytest.fixture(scope="module")
def recording():
    """A full-length default recording (480 s at 25 Hz, 79 kg)."""
    return make_recording(random_state=0)


def steady(y, margin=0.5):
    """Frames farther than ``margin`` seconds from any label switch (no cross-fade)."""
    t = y.index.to_numpy()
    labels = y.to_numpy()
    switches = t[np.flatnonzero(labels[1:] != labels[:-1]) + 1]
    if switches.size == 0:
        return np.ones(len(t), dtype=bool)
    position = np.clip(np.searchsorted(switches, t), 1, len(switches) - 1) if len(switches) > 1 \
        else np.zeros(len(t), dtype=int)
    distance = np.abs(t - switches[position])
    if len(switches) > 1:
        distance = np.minimum(distance, np.abs(t - switches[position - 1]))
    return distance > margin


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


def hip_flexion(X, side):
    # hip flexion lowers Hip_roty in the logs (squats, stoops)
    return -np.degrees(X[f"j{side}Hip_roty_val"].to_numpy())


def shoulder_flexion(X, side):
    # arms reaching forward raise the right Shoulder_rotz and lower the left one (lifting logs)
    sign = 1.0 if side == "Right" else -1.0
    return sign * np.degrees(X[f"j{side}Shoulder_rotz_val"].to_numpy())


# --------------------------------------------------------------------------------------------------
# make_recording: format
# --------------------------------------------------------------------------------------------------

def test_make_recording_format(recording):
    X, y = recording
    assert list(X.columns) == list(CHANNELS)
    assert X.shape == (12000, 144)
    assert (X.dtypes == np.float64).all()
    assert X.index.name == "time"
    assert X.index.dtype == np.float64
    np.testing.assert_allclose(X.index.to_numpy(), np.arange(12000) / 25.0, atol=1e-12)
    assert np.isfinite(X.to_numpy()).all()
    assert isinstance(y, pd.Series) and y.name == "label"
    assert y.index.equals(X.index)
    assert all(isinstance(label, str) for label in y)
    assert set(y) == set(ACTIONS)


@pytest.mark.parametrize("duration, fs, n", [(10.0, 25.0, 250), (2.0, 100.0, 200), (3.3, 10.0, 33)])
def test_make_recording_length_follows_duration_and_rate(duration, fs, n):
    X, y = make_recording(duration=duration, fs=fs, random_state=1)
    assert X.shape == (n, 144) and len(y) == n
    np.testing.assert_allclose(np.diff(X.index.to_numpy()), 1.0 / fs)


# --------------------------------------------------------------------------------------------------
# make_recording: the action sequence
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_actions_are_a_markov_sequence_of_blocks_of_seconds(seed):
    X, y = make_recording(random_state=seed)
    blocks = runs(y.to_numpy())
    assert {label for label, _, _ in blocks} == set(ACTIONS)  # all four in 480 s
    durations = np.array([(b - a) / 25.0 for _, a, b in blocks])
    # a self-transition would merge two blocks into one longer than the longest duration
    assert durations[:-1].min() >= 3.0 - 1e-9
    assert durations.max() <= 12.0 + 1e-9
    assert len(blocks) >= 480 / 12
    successors = {}
    for (a, _, _), (b, _, _) in zip(blocks[:-1], blocks[1:]):
        assert a != b
        successors.setdefault(a, set()).add(b)
    # random transitions, not a fixed cycle
    assert all(len(nexts) >= 2 for nexts in successors.values())
    assert len({label for label, _, _ in blocks[:8]} | {blocks[0][0]}) > 1


def test_only_requested_actions_are_used():
    X, y = make_recording(duration=120.0, actions=("walking", "standing"), random_state=3)
    assert set(y) == {"walking", "standing"}
    labels = [label for label, _, _ in runs(y.to_numpy())]
    assert all(a != b for a, b in zip(labels[:-1], labels[1:]))
    X1, y1 = make_recording(duration=20.0, actions=("rotating",), random_state=3)
    assert set(y1) == {"rotating"}
    assert np.isfinite(X1.to_numpy()).all()


def test_transitions_are_smooth(recording):
    X, y = recording
    labels = y.to_numpy()
    switch = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    angles = X[list(ANGLES)].to_numpy()
    velocities = X[list(VELOCITIES)].to_numpy()
    step = np.abs(np.diff(angles, axis=0))  # step[k - 1] is the step into frame k
    walking = np.flatnonzero((labels == "walking") & steady(y))
    walking = walking[walking > 0]
    # the fastest regular motion is walking (knee about 6 rad/s): frame-to-frame steps at a label
    # switch stay of that order (a cut between two postures would jump by up to 1 rad)
    assert step[switch - 1].max() <= 1.5 * step[walking - 1].max()
    vstep = np.abs(np.diff(velocities, axis=0))
    assert vstep[switch - 1].max() <= 1.5 * vstep[walking - 1].max()
    # the motion cross-fades over about 0.5 s centred on the switch: right after a switch from
    # walking to standing the legs still move, half a second later the stance is quiet
    legs = [k for k, joint in enumerate(JOINTS) if "Hip" in joint or "Knee" in joint]
    speed = np.abs(velocities[:, legs]).mean(axis=1)
    quiet = np.median(speed[(labels == "standing") & steady(y)])
    into = [k for k in switch if labels[k] == "standing" and labels[k - 1] == "walking"]
    assert len(into) >= 3
    assert np.mean([speed[k + 1:k + 5].mean() for k in into]) > 3 * quiet
    assert np.mean([speed[k + 10:k + 20].mean() for k in into]) < 2 * quiet


# --------------------------------------------------------------------------------------------------
# make_recording: walking kinematics
# --------------------------------------------------------------------------------------------------

def test_knee_flexion_range_in_walking(recording):
    X, y = recording
    walking = (y.to_numpy() == "walking") & steady(y)
    for channel in (RIGHT_KNEE_FLEXION, LEFT_KNEE_FLEXION):
        knee = np.degrees(X[channel].to_numpy()[walking])
        low, high = np.percentile(knee, [1, 99])
        assert -5.0 <= low <= 10.0
        assert 50.0 <= high <= 68.0
        # every stride goes through the swing flexion
        assert knee.max() - knee.min() > 45.0


def test_stride_period_is_about_one_second_with_variability(recording):
    X, y = recording
    labels = y.to_numpy()
    fs = 25.0
    periods, spectral = [], []
    for label, a, b in runs(labels):
        if label != "walking" or b - a < 5 * fs:
            continue
        hip = hip_flexion(X.iloc[a + 13:b - 13], "Right")  # leave out the fades
        hip = hip - hip.mean()
        # spectral peak of the hip angle
        padded = np.zeros(4096)
        padded[:hip.size] = hip * np.hanning(hip.size)
        freqs = np.fft.rfftfreq(padded.size, 1 / fs)
        spectral.append(1.0 / freqs[np.argmax(np.abs(np.fft.rfft(padded)))])
        # upward zero crossings, interpolated
        k = np.flatnonzero((hip[:-1] < 0) & (hip[1:] >= 0))
        crossings = (k + hip[k] / (hip[k] - hip[k + 1])) / fs
        periods.extend(np.diff(crossings))
    periods = np.array(periods)
    assert len(spectral) >= 5 and periods.size > 100
    assert all(0.85 <= p <= 1.2 for p in spectral)
    assert 0.9 <= np.median(periods) <= 1.15
    variability = periods.std() / periods.mean()
    assert 0.01 <= variability <= 0.15  # strides differ, but not wildly


def test_arm_swing_is_in_counter_phase_with_the_leg(recording):
    X, y = recording
    walking = (y.to_numpy() == "walking") & steady(y)
    for side, other in (("Right", "Left"), ("Left", "Right")):
        hip = hip_flexion(X, side)[walking]
        assert np.corrcoef(hip, shoulder_flexion(X, side)[walking])[0, 1] < -0.6
        assert np.corrcoef(hip, shoulder_flexion(X, other)[walking])[0, 1] > 0.6
    # the legs themselves alternate
    right, left = hip_flexion(X, "Right")[walking], hip_flexion(X, "Left")[walking]
    assert np.corrcoef(right, left)[0, 1] < -0.6
    assert 10.0 <= np.ptp(shoulder_flexion(X, "Right")[walking]) <= 60.0


def test_velocities_are_the_derivative_of_the_angles(recording):
    X, y = recording
    t = X.index.to_numpy()
    angles = X[list(ANGLES)].to_numpy()
    velocities = X[list(VELOCITIES)].to_numpy()
    gradient = np.gradient(angles, t, axis=0)
    moving = np.sqrt(np.mean(velocities ** 2, axis=0)) > 0.5  # the big joints: knees, hips, ...
    assert moving.sum() >= 6
    for k in np.flatnonzero(moving):
        error = np.sqrt(np.mean((gradient[:, k] - velocities[:, k]) ** 2))
        assert error / np.sqrt(np.mean(velocities[:, k] ** 2)) < 0.2, ANGLES[k]
        # same scale: the regression slope of the velocity on the finite difference is about 1
        slope = np.dot(gradient[:, k], velocities[:, k]) / np.dot(gradient[:, k], gradient[:, k])
        assert 0.95 < slope < 1.1, ANGLES[k]
    # and for all channels together, including the small motions of the other joints
    assert np.corrcoef(gradient.ravel(), velocities.ravel())[0, 1] > 0.98
    # velocities are measured, not the finite difference itself
    assert not np.allclose(gradient, velocities, atol=1e-3)


# --------------------------------------------------------------------------------------------------
# make_recording: shoe wrenches
# --------------------------------------------------------------------------------------------------

def test_vertical_force_is_m_shaped_in_stance_and_zero_in_swing(recording):
    X, y = recording
    body_weight = 79.0 * G
    walking = (y.to_numpy() == "walking") & steady(y)
    for channel in (LEFT_SHOE_VERTICAL_FORCE, RIGHT_SHOE_VERTICAL_FORCE):
        fz = X[channel].to_numpy() / body_weight
        first, second, valleys, stances = [], [], [], []
        for loaded, a, b in runs(fz > 0.05):
            if not loaded or not walking[max(a - 1, 0):b + 1].all() or a == 0:
                continue
            stance = fz[a:b]
            half = stance.size // 2
            first.append(stance[:half].max())
            second.append(stance[half:].max())
            valleys.append(stance[half - 2:half + 2].min())
            stances.append(stance.size / 25.0)
        first, second, valleys = map(np.array, (first, second, valleys))
        assert first.size > 50
        # two peaks of about 1.1 to 1.3 body weights per stance, a valley between them
        assert 1.1 <= np.median(first) <= 1.3 and 1.1 <= np.median(second) <= 1.3
        assert np.all((first > 1.0) & (first < 1.4) & (second > 1.0) & (second < 1.4))
        assert np.all(valleys < np.minimum(first, second) - 0.15)
        assert 0.45 <= np.median(stances) <= 0.8
        # swing: about 40 % of a stride with no load
        swing = np.abs(fz[walking]) < 0.03
        assert 0.3 <= swing.mean() <= 0.5
    left = X[LEFT_SHOE_VERTICAL_FORCE].to_numpy()[walking] / body_weight
    right = X[RIGHT_SHOE_VERTICAL_FORCE].to_numpy()[walking] / body_weight
    double_support = (left > 0.05) & (right > 0.05)
    assert 0.1 <= double_support.mean() <= 0.35
    assert not ((left < 0.03) & (right < 0.03)).any()  # walking, not running


@pytest.mark.parametrize("mass", [55.0, 79.0, 110.0])
def test_feet_carry_body_weight_on_average(mass):
    X, y = make_recording(duration=240.0, mass=mass, random_state=4)
    body_weight = mass * G
    total = (X[LEFT_SHOE_VERTICAL_FORCE] + X[RIGHT_SHOE_VERTICAL_FORCE]).to_numpy()
    assert abs(total.mean() / body_weight - 1.0) < 0.05
    for action in ACTIONS:
        part = total[y.to_numpy() == action]
        assert abs(part.mean() / body_weight - 1.0) < 0.05, action


def test_mass_scales_the_wrenches_only():
    X1, y1 = make_recording(duration=60.0, mass=50.0, random_state=5)
    X2, y2 = make_recording(duration=60.0, mass=100.0, random_state=5)
    pd.testing.assert_series_equal(y1, y2)
    pd.testing.assert_frame_equal(X1[list(ANGLES + VELOCITIES)], X2[list(ANGLES + VELOCITIES)])
    for channel in WRENCHES:
        ratio = X2[channel].std() / X1[channel].std()
        if X1[channel].std() > 10.0:  # above the sensor noise
            assert 1.9 < ratio < 2.1, channel


def test_standing_shares_the_weight_and_is_quiet(recording):
    X, y = recording
    body_weight = 79.0 * G
    labels = y.to_numpy()
    standing = (labels == "standing") & steady(y)
    walking = (labels == "walking") & steady(y)
    for channel in (LEFT_SHOE_VERTICAL_FORCE, RIGHT_SHOE_VERTICAL_FORCE):
        share = X[channel].to_numpy()[standing] / body_weight
        assert 0.3 < share.min() and share.max() < 0.7
        assert share.std() > 0.005  # sway
    speed = np.sqrt(np.mean(X[list(VELOCITIES)].to_numpy() ** 2, axis=1))
    assert np.median(speed[standing]) < np.median(speed[walking]) / 5


def test_torques_follow_the_force_through_the_centre_of_pressure(recording):
    X, y = recording
    for side in ("l", "r"):
        fz = X[f"{side}_shoe_fz"].to_numpy()
        loaded = fz > 200.0
        cop_x = -X[f"{side}_shoe_ty"].to_numpy()[loaded] / fz[loaded]
        cop_y = X[f"{side}_shoe_tx"].to_numpy()[loaded] / fz[loaded]
        # the centre of pressure stays under the shoe
        assert np.all((cop_x > -0.06) & (cop_x < 0.2))
        assert np.all(np.abs(cop_y) < 0.04)
        walking = (y.to_numpy() == "walking") & steady(y)
        stance = walking & loaded
        # heel to toe: the antero-posterior force brakes early in stance and propels late
        fx = X[f"{side}_shoe_fx"].to_numpy()
        x = -X[f"{side}_shoe_ty"].to_numpy() / np.where(loaded, fz, np.nan)
        assert np.corrcoef(x[stance], fx[stance])[0, 1] > 0.5


def test_actions_differ_in_short_windows():
    """Actions can be told apart from a 0.2 s window (5 frames), on a recording not seen in fit."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    def windows(X, y):
        values = X.to_numpy()
        stack = np.stack([values[k:len(values) - 4 + k] for k in range(5)], axis=1)
        features = np.concatenate([stack.mean(axis=1), stack.std(axis=1)], axis=1)
        return features, y.to_numpy()[4:], steady(y)[4:]

    # two training recordings, so that both turning directions are seen
    parts = [windows(*make_recording(duration=90.0, random_state=seed)) for seed in (10, 12)]
    train = [np.concatenate(arrays) for arrays in zip(*parts)]
    test = windows(*make_recording(duration=120.0, random_state=11))
    model = LinearDiscriminantAnalysis(solver="lsqr", shrinkage=1e-3).fit(train[0], train[1])
    predicted = model.predict(test[0][test[2]])
    truth = test[1][test[2]]
    for action in ACTIONS:
        assert np.mean(predicted[truth == action] == action) > 0.85, action
    # not only the labels differ: each modality separates them on its own
    for columns in (list(ANGLES), list(VELOCITIES), list(WRENCHES)):
        idx = [CHANNELS.index(c) for c in columns]
        idx = idx + [k + len(CHANNELS) for k in idx]
        model = LinearDiscriminantAnalysis(solver="lsqr", shrinkage=1e-3)
        model.fit(train[0][:, idx], train[1])
        assert np.mean(model.predict(test[0][test[2]][:, idx]) == truth) > 0.7


def test_sensor_noise(recording):
    X, y = recording
    body_weight = 79.0 * G
    fz = X[LEFT_SHOE_VERTICAL_FORCE].to_numpy()
    swing = ((y.to_numpy() == "walking") & steady(y)) & (np.abs(fz) < 0.03 * body_weight)
    assert 0.5 < fz[swing].std() < 10.0  # unloaded shoe: noise around zero
    assert abs(np.median(fz[swing])) < 0.01 * body_weight
    # angles: second differences of a quiet stance are dominated by white noise
    standing = (y.to_numpy() == "standing") & steady(y)
    knee = X[RIGHT_KNEE_FLEXION].to_numpy()[standing]
    rough = np.std(np.diff(knee, 2)) / np.sqrt(6)
    assert np.deg2rad(0.03) < rough < np.deg2rad(0.5)


def test_same_seed_same_recording_other_seed_other_recording():
    X1, y1 = make_recording(duration=30.0, random_state=7)
    X2, y2 = make_recording(duration=30.0, random_state=7)
    pd.testing.assert_frame_equal(X1, X2)
    pd.testing.assert_series_equal(y1, y2)
    X3, y3 = make_recording(duration=30.0, random_state=np.random.RandomState(7))
    pd.testing.assert_frame_equal(X1, X3)
    X4, _ = make_recording(duration=30.0, random_state=np.random.default_rng(7))
    X5, _ = make_recording(duration=30.0, random_state=np.random.default_rng(7))
    pd.testing.assert_frame_equal(X4, X5)
    X6, y6 = make_recording(duration=30.0, random_state=8)
    assert not np.allclose(X1.to_numpy(), X6.to_numpy())
    assert np.abs(X1.to_numpy() - X6.to_numpy()).max() > 0.1
    # unseeded calls differ
    assert not np.allclose(make_recording(duration=5.0)[0].to_numpy(),
                           make_recording(duration=5.0)[0].to_numpy())


@pytest.mark.parametrize("kwargs, match", [
    ({"duration": 0.0}, "duration"),
    ({"duration": -3.0}, "duration"),
    ({"duration": np.nan}, "duration"),
    ({"fs": 0.0}, "fs"),
    ({"fs": -25.0}, "fs"),
    ({"mass": 0.0}, "mass"),
    ({"mass": -70.0}, "mass"),
    ({"mass": "heavy"}, "mass"),
    ({"actions": ()}, "at least one"),
    ({"actions": ("walking", "jumping")}, "jumping.*walking.*rotating.*standing.*none"),
    ({"actions": ("walking", "walking")}, "repeat"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_recording(**kwargs)


def test_make_recording_is_fast():
    make_recording(duration=480.0, random_state=0)  # warm up
    best = np.inf
    for seed in range(3):
        start = time.perf_counter()
        make_recording(duration=480.0, random_state=seed)
        best = min(best, time.perf_counter() - start)
    assert best < 1.0


def test_docstring_examples():
    result = doctest.testmod(datasets, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 8
    assert result.failed == 0


# --------------------------------------------------------------------------------------------------
# The shared real logs
# --------------------------------------------------------------------------------------------------

def shared_log(name):
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"shared log {path} not available")
    return path


@pytest.mark.parametrize("name", sorted(SHARED_LOGS))
def test_load_shared_logs(name):
    frames, classes = SHARED_LOGS[name]
    X, y = load_recording(shared_log(name))
    assert X.shape == (frames, 144)
    assert list(X.columns) == list(CHANNELS)
    assert (X.dtypes == np.float64).all() and np.isfinite(X.to_numpy()).all()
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
        # the hip flexes with the knee, lowering Hip_roty (the convention of hip_flexion above)
        assert np.corrcoef(knee, hip_flexion(X[lifting], side))[0, 1] > 0.5
    # shoes measure the ground reaction on the foot: positive vertical force
    left, right = X[LEFT_SHOE_VERTICAL_FORCE], X[RIGHT_SHOE_VERTICAL_FORCE]
    assert left.min() > 0 and right.min() > 0
    assert 400.0 < np.median(left + right) < 1200.0
    # and the synthetic recording uses the same conventions
    Xs, ys = make_recording(duration=60.0, random_state=0)
    standing, real_standing = ys.to_numpy() == "standing", y.to_numpy() == "standing"
    assert (Xs[LEFT_SHOE_VERTICAL_FORCE][standing] > 0).all()
    posture = np.degrees(Xs[list(ANGLES)][standing].mean() - X[list(ANGLES)][real_standing].mean())
    assert np.median(np.abs(posture)) < 3.0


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
    lines[3] = lines[3].rsplit(" ", 1)[0]  # data row 3 loses its label field
    with pytest.raises(ValueError, match=r"empty label at data row 3 \(line 4"):
        load_recording(edited(tmp_path / "label.txt", lines))


def test_row_with_too_many_fields(tmp_path, short_log):
    lines = list(short_log)
    lines[7] += " 1.0 2.0"
    with pytest.raises(ValueError, match="line 8"):
        load_recording(edited(tmp_path / "long.txt", lines))


def test_load_recording_bad_rate(tmp_path, short_log):
    path = edited(tmp_path / "ok.txt", short_log)
    for fs in (0.0, -25.0, np.inf, "25"):
        with pytest.raises(ValueError, match="fs"):
            load_recording(path, fs=fs)


def test_joints_and_channels_agree():
    assert len(JOINTS) == 66 and len(CHANNELS) == 144
    assert RIGHT_KNEE_FLEXION in ANGLES and LEFT_KNEE_FLEXION in ANGLES
    assert LEFT_SHOE_VERTICAL_FORCE == "l_shoe_fz" and RIGHT_SHOE_VERTICAL_FORCE == "r_shoe_fz"


# --------------------------------------------------------------------------------------------------
# load_recording: angles brought to one turn, duplicate columns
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


def test_a_median_of_exactly_minus_pi_becomes_pi():
    angles = np.full((5, 1), -np.pi)
    np.testing.assert_allclose(datasets._wrap_angles(angles, np.zeros(5, int)), np.pi)


@pytest.mark.skipif(not (DATA / "lifting_2022_05_11_25hz.txt").exists(), reason="shared logs absent")
def test_the_shared_log_one_turn_off_is_brought_to_one_turn():
    X, _ = load_recording(DATA / "lifting_2022_05_11_25hz.txt")
    raw, _ = load_recording(DATA / "lifting_2022_05_11_25hz.txt", wrap_angles=False)
    angles = list(ANGLES)
    assert (raw[angles].median().abs() > np.pi).sum() == 2
    assert (X[angles].median().abs() <= np.pi).all()
    np.testing.assert_allclose(np.diff(X[angles], axis=0), np.diff(raw[angles], axis=0), atol=1e-9)


def test_a_column_named_twice_is_an_error(tmp_path):
    X, y = make_recording(duration=2.0, random_state=0)
    twice = X.rename(columns={"l_shoe_fx": "l_shoe_fz"})
    path = write_log(tmp_path / "twice.txt", twice, y)
    with pytest.raises(ValueError, match=r"twice.txt: column\(s\) named more than once in the header: 'l_shoe_fz'"):
        load_recording(path)
