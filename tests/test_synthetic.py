"""Tests of sklearn_gmoe.datasets._synthetic: make_recording, the synthetic recording."""

import doctest
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sklearn_gmoe.datasets._synthetic as synthetic
from sklearn_gmoe.channels import (
    ANGLES, CHANNELS, JOINTS, LEFT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE, RIGHT_KNEE_FLEXION,
    RIGHT_SHOE_VERTICAL_FORCE, VELOCITIES, WRENCHES,
)
from sklearn_gmoe.datasets import draw_session, draw_subject, load_recording, make_recording

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
ACTIONS = ("walking", "rotating", "standing", "none")
G = 9.81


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
    # units of the logs: angles in rad (within a turn, not degrees), velocities in rad/s (the knee
    # swings at about 6 rad/s); the ball-of-foot joints stay at 0 but for noise, as in the logs
    angles, velocities = X[list(ANGLES)].to_numpy(), X[list(VELOCITIES)].to_numpy()
    assert np.abs(angles).max() < np.pi
    assert 3.0 < np.abs(velocities).max() < 15.0
    ball_foot = [c for c in ANGLES if "BallFoot" in c]
    assert len(ball_foot) == 6 and np.degrees(np.abs(X[ball_foot].to_numpy()).max()) < 1.5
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
    # one action: a single block over the whole recording, with the motion of that action
    body_weight = 79.0 * G
    X1, y1 = make_recording(duration=20.0, actions=("rotating",), random_state=3)
    assert set(y1) == {"rotating"}
    left = X1[LEFT_SHOE_VERTICAL_FORCE].to_numpy() / body_weight
    right = X1[RIGHT_SHOE_VERTICAL_FORCE].to_numpy() / body_weight
    # turning on the spot is stepping: each foot is off the ground part of the time, never both
    for fz in (left, right):
        assert 0.2 < np.mean(fz < 0.05) < 0.4
    assert not ((left < 0.03) & (right < 0.03)).any()
    assert abs(np.mean(left + right) - 1.0) < 0.03
    # one turning direction for the whole block: the head stays turned towards it
    head = np.degrees(X1["jC1Head_rotz_val"].to_numpy())
    assert abs(np.median(head)) > 8.0
    assert np.mean(np.sign(head) == np.sign(np.median(head))) > 0.95
    # an action given as a string is that one action; standing keeps both feet loaded
    X2, y2 = make_recording(duration=20.0, actions="standing", random_state=3)
    assert set(y2) == {"standing"}
    assert (X2[LEFT_SHOE_VERTICAL_FORCE] > 0.3 * body_weight).all()
    assert (X2[RIGHT_SHOE_VERTICAL_FORCE] > 0.3 * body_weight).all()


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


# --------------------------------------------------------------------------------------------------
# make_recording: classes, noise, seeds, arguments
# --------------------------------------------------------------------------------------------------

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
    ({"subject": -1}, "subject"),
    ({"subject": 1.5}, "subject"),
    ({"subject": "ann"}, "subject"),
    ({"session": True}, "session"),
    ({"session": -2}, "session"),
    ({"subject": 1, "mass": 0.0}, "mass"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_recording(**kwargs)


def test_docstring_examples():
    result = doctest.testmod(synthetic, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 20
    assert result.failed == 0


@pytest.mark.skipif(not (DATA / "lifting_2022_04_19_25hz.txt").exists(), reason="shared logs absent")
def test_rest_posture_matches_the_real_logs():
    """The synthetic recording uses the conventions and the quiet-stance posture of the logs."""
    X, y = load_recording(DATA / "lifting_2022_04_19_25hz.txt")
    Xs, ys = make_recording(duration=60.0, random_state=0)
    standing, real_standing = ys.to_numpy() == "standing", y.to_numpy() == "standing"
    assert (Xs[LEFT_SHOE_VERTICAL_FORCE][standing] > 0).all()
    posture = np.degrees(Xs[list(ANGLES)][standing].mean() - X[list(ANGLES)][real_standing].mean())
    assert np.median(np.abs(posture)) < 3.0


# --------------------------------------------------------------------------------------------------
# make_recording: subjects and sessions
# --------------------------------------------------------------------------------------------------

ANGLE_COLUMNS, VELOCITY_COLUMNS, WRENCH_COLUMNS = list(ANGLES), list(VELOCITIES), list(WRENCHES)


def test_without_subject_and_session_the_recording_is_the_default_one():
    for kwargs in ({"duration": 20.0, "random_state": 3},
                   {"duration": 12.0, "fs": 50.0, "mass": 61.0, "actions": ("walking", "none"),
                    "random_state": 4}):
        X, y = make_recording(**kwargs)
        X0, y0 = make_recording(**kwargs, subject=None, session=None)
        pd.testing.assert_frame_equal(X, X0, check_exact=True)
        pd.testing.assert_series_equal(y, y0, check_exact=True)
        assert X.attrs == {}
    # mass=None is 79 kg without a subject, as the default was
    X, _ = make_recording(duration=8.0, random_state=5)
    X79, _ = make_recording(duration=8.0, mass=79.0, random_state=5)
    pd.testing.assert_frame_equal(X, X79, check_exact=True)


def test_subjects_do_the_same_things_with_other_bodies():
    X1, y1 = make_recording(duration=60.0, subject=1, random_state=0)
    X2, y2 = make_recording(duration=60.0, subject=2, random_state=0)
    X0, y0 = make_recording(duration=60.0, random_state=0)
    pd.testing.assert_series_equal(y1, y2)
    pd.testing.assert_series_equal(y1, y0)
    assert X1.shape == X2.shape == (1500, 144) and list(X1.columns) == list(CHANNELS)
    assert np.abs(X1.to_numpy() - X2.to_numpy()).max() > 10.0
    for seed, X in ((1, X1), (2, X2)):
        assert X.attrs["subject"] == {"seed": seed, **draw_subject(seed)}
        assert "session" not in X.attrs
    # another random_state: other actions for the same person
    X3, y3 = make_recording(duration=60.0, subject=1, random_state=1)
    assert X3.attrs["subject"] == X1.attrs["subject"] and not y3.equals(y1)


@pytest.mark.parametrize("subject", [0, 2, 4])
def test_feet_carry_the_body_weight_of_the_subject(subject):
    mass = draw_subject(subject)["mass"]
    X, y = make_recording(duration=40.0, actions=("standing", "walking"), subject=subject,
                          random_state=6)
    assert X.attrs["subject"]["mass"] == mass
    total = (X[LEFT_SHOE_VERTICAL_FORCE] + X[RIGHT_SHOE_VERTICAL_FORCE]).to_numpy() / (mass * G)
    # quiet stance is double support throughout: the feet carry the body weight at every frame
    standing = (y.to_numpy() == "standing") & steady(y)
    assert standing.sum() > 100
    assert np.abs(total[standing] - 1.0).max() < 0.025
    # walking: on average over the strides
    walking = (y.to_numpy() == "walking") & steady(y)
    assert abs(total[walking].mean() - 1.0) < 0.04
    # a mass given with the subject replaces the subject's mass, and only that
    X60, y60 = make_recording(duration=40.0, actions=("standing", "walking"), mass=60.0,
                              subject=subject, random_state=6)
    assert X60.attrs["subject"] == {**X.attrs["subject"], "mass": 60.0}
    pd.testing.assert_frame_equal(X60[ANGLE_COLUMNS + VELOCITY_COLUMNS],
                                  X[ANGLE_COLUMNS + VELOCITY_COLUMNS])
    total60 = (X60[LEFT_SHOE_VERTICAL_FORCE] + X60[RIGHT_SHOE_VERTICAL_FORCE]).to_numpy()
    assert np.abs(total60[standing] / (60.0 * G) - 1.0).max() < 0.025


def heel_strikes(X, mass):
    """Times at which the right foot is loaded again (its vertical force rises through 5 % BW)."""
    on = X[RIGHT_SHOE_VERTICAL_FORCE].to_numpy() > 0.05 * mass * G
    return X.index.to_numpy()[1:][on[1:] & ~on[:-1]]


def test_cadence_and_gait_style_follow_the_subject():
    people = {seed: draw_subject(seed) for seed in (0, 3, 5)}
    recordings = {seed: make_recording(duration=90.0, actions="walking", subject=seed,
                                       random_state=7)[0] for seed in people}
    cadence = {}
    for seed, X in recordings.items():
        strikes = heel_strikes(X, people[seed]["mass"])
        cadence[seed] = (strikes.size - 1) / (strikes[-1] - strikes[0])
        assert abs(cadence[seed] / people[seed]["cadence"] - 1.0) < 0.02, seed
        # stance: the share of the frames with the foot loaded
        loaded = X[LEFT_SHOE_VERTICAL_FORCE].to_numpy() > 0.03 * people[seed]["mass"] * G
        assert abs(loaded.mean() - people[seed]["stance"]) < 0.015, seed
    # the same random_state: the same cadence drift, so the ratios are closer still
    for a, b in ((0, 3), (3, 5)):
        measured = cadence[a] / cadence[b]
        assert abs(measured / (people[a]["cadence"] / people[b]["cadence"]) - 1.0) < 0.005
        # the amplitudes of the leg curves and of the arm swing scale with the subject's
        ratio = np.std(hip_flexion(recordings[a], "Right")) / np.std(hip_flexion(recordings[b],
                                                                                 "Right"))
        expected = people[a]["stride_amplitude"] / people[b]["stride_amplitude"]
        assert abs(ratio / expected - 1.0) < 0.01
        ratio = np.std(shoulder_flexion(recordings[a], "Left")) \
            / np.std(shoulder_flexion(recordings[b], "Left"))
        assert abs(ratio / (people[a]["arm_swing"] / people[b]["arm_swing"]) - 1.0) < 0.01
        # the forward trunk lean moves the mean lumbar flexion (the posture offsets are shared)
        lean = np.degrees(recordings[a]["jL5S1_roty_val"].mean()
                          - recordings[b]["jL5S1_roty_val"].mean())
        assert abs(lean - (people[a]["trunk_lean"] - people[b]["trunk_lean"])) < 0.05


def test_sessions_shift_the_readings_by_their_calibration_only():
    X0, y0 = make_recording(duration=30.0, subject=2, random_state=8)
    X1, y1 = make_recording(duration=30.0, subject=2, session=1, random_state=8)
    X2, y2 = make_recording(duration=30.0, subject=2, session=2, random_state=8)
    t = X0.index.to_numpy()
    pd.testing.assert_series_equal(y0, y1)
    pd.testing.assert_series_equal(y0, y2)
    assert X1.attrs["subject"] == X0.attrs["subject"]
    for seed, X in ((1, X1), (2, X2)):
        calibration = X.attrs["session"]
        assert calibration == {"seed": seed, **draw_session(seed)}
        # angles: the true ones plus a constant offset of a few degrees (none on the ball of foot)
        shift = (X[ANGLE_COLUMNS] - X0[ANGLE_COLUMNS]).to_numpy()
        assert shift.std(axis=0).max() < 1e-12
        offsets = np.array([calibration["angle_offset"][c] for c in ANGLE_COLUMNS])
        np.testing.assert_allclose(shift, np.broadcast_to(offsets, shift.shape), atol=1e-12)
        ball_foot = np.array(["BallFoot" in c for c in ANGLE_COLUMNS])
        assert (offsets[ball_foot] == 0).all()
        assert np.degrees(np.abs(offsets)).max() <= 3.0
        assert np.degrees(np.abs(offsets[~ball_foot])).min() > 0
        # velocities: an offset has no derivative
        pd.testing.assert_frame_equal(X[VELOCITY_COLUMNS], X0[VELOCITY_COLUMNS], check_exact=True)
        # shoes: an affine reading of the true wrench, with a slowly drifting offset
        for c in WRENCH_COLUMNS:
            true, read = X0[c].to_numpy(), X[c].to_numpy()
            expected = calibration["gain"][c] * true + calibration["offset"][c] \
                + calibration["drift"][c] * t
            np.testing.assert_allclose(read, expected, rtol=1e-12, atol=1e-9)
            # the regression of the reading on the truth and the time recovers them, in range
            slope, drift, intercept = np.linalg.lstsq(np.c_[true, t, np.ones_like(t)], read,
                                                      rcond=None)[0]
            assert 0.95 <= slope <= 1.05
            force = c[-2] == "f"
            assert abs(intercept) <= (5.0 if force else 0.5) + 1e-9
            assert abs(drift * 60.0) <= (1.0 if force else 0.1) + 1e-9
    # two sessions differ from each other by the difference of their calibrations
    angle_shift = (X2[ANGLE_COLUMNS] - X1[ANGLE_COLUMNS]).to_numpy()
    assert angle_shift.std(axis=0).max() < 1e-12 and np.abs(angle_shift).max() > np.deg2rad(1.0)
    assert not np.allclose(X1[WRENCH_COLUMNS].to_numpy(), X2[WRENCH_COLUMNS].to_numpy())


def test_sessions_are_drawn_from_the_documented_ranges():
    sessions = [draw_session(seed) for seed in range(200)]
    assert draw_session(3) == draw_session(3) and draw_session(3) != draw_session(4)

    def values(key, kind):
        return np.array([[s[key][c] for c in WRENCH_COLUMNS if c[-2] == kind] for s in sessions])

    angle = np.degrees([[s["angle_offset"][c] for c in ANGLE_COLUMNS] for s in sessions])
    gain = np.array([[s["gain"][c] for c in WRENCH_COLUMNS] for s in sessions])
    for array, (low, high) in ((angle, (-3.0, 3.0)), (gain, (0.95, 1.05)),
                               (values("offset", "f"), (-5.0, 5.0)),
                               (values("offset", "t"), (-0.5, 0.5)),
                               (values("drift", "f") * 60, (-1.0, 1.0)),
                               (values("drift", "t") * 60, (-0.1, 0.1))):
        assert low <= array.min() and array.max() <= high
        assert np.ptp(array) > 0.9 * (high - low)
    # the same seed for a subject and a session: unrelated draws, not the same stream
    assert make_recording(duration=1.0, subject=5, session=5, random_state=0)[0].attrs["subject"] \
        == {"seed": 5, **draw_subject(5)}
    # (were the streams the same, the first uniform draws of both would be equal)
    first_subject = np.array([(draw_subject(seed)["height"] - 1.55) / 0.4 for seed in range(50)])
    first_session = np.array([(np.degrees(draw_session(seed)["angle_offset"][ANGLES[0]]) + 3.0) / 6.0
                              for seed in range(50)])
    assert np.abs(first_subject - first_session).max() > 0.5
    assert abs(np.corrcoef(first_subject, first_session)[0, 1]) < 0.5
