"""Tests of sklearn_gmoe.datasets._movements: the body model of the synthetic recording.

The generators are called directly, without the sensor noise and the cross-fades that
make_recording adds, so that the relationships they promise hold to within rounding or a small
numerical error.
"""

import numpy as np
import pytest

from sklearn_gmoe.channels import JOINTS, WRENCHES
from sklearn_gmoe.datasets import SUPPORTED_ACTIONS
from sklearn_gmoe.datasets._movements import GENERATORS, OFFSET_SCALE, REST

ACTIONS = ("walking", "rotating", "standing", "none")
BODY_WEIGHT = 700.0  # N


def generate(action, seconds=6.0, fs=1000.0, turn=1.0, bias=0.5, seed=0):
    """Times, motion and wrenches of one action over ``seconds`` (one block: constant context)."""
    t = np.arange(int(round(seconds * fs))) / fs
    ctx = {"body_weight": BODY_WEIGHT, "turn_direction": np.full(t.size, turn),
           "weight_bias": np.full(t.size, bias)}
    motion, wrench = GENERATORS[action](t, np.random.default_rng(seed), ctx)
    return t, motion, wrench


def channel(wrench, name):
    return wrench[:, WRENCHES.index(name)]


def test_one_generator_per_supported_action():
    assert set(GENERATORS) == set(SUPPORTED_ACTIONS) == set(ACTIONS)
    assert REST.shape == OFFSET_SCALE.shape == (len(JOINTS),)
    # the ball-of-foot joints are not modelled: at 0 in the rest posture, no offsets (as in the logs)
    ball_foot = np.array(["BallFoot" in joint for joint in JOINTS])
    assert ball_foot.sum() == 6
    assert (REST[ball_foot] == 0).all() and (OFFSET_SCALE[ball_foot] == 0).all()
    assert (OFFSET_SCALE[~ball_foot] > 0).all()


@pytest.mark.parametrize("action", ACTIONS)
def test_rates_are_the_time_derivatives_of_the_angles(action):
    t, motion, _ = generate(action)
    assert motion.q.shape == motion.qd.shape == (len(JOINTS), t.size)
    gradient = np.gradient(motion.q, t, axis=1)[:, 1:-1]  # central differences (ends: one-sided)
    rate = motion.qd[:, 1:-1]
    moving = np.abs(rate).max(axis=1) > 1.0  # deg/s
    assert moving.sum() >= 10
    for k in range(len(JOINTS)):
        # central differences at 1 kHz are within about 1e-3 of the peak rate of gait curves
        tolerance = 3e-3 * max(np.abs(rate[k]).max(), 1.0)
        np.testing.assert_allclose(rate[k], gradient[k], rtol=0, atol=tolerance, err_msg=JOINTS[k])


@pytest.mark.parametrize("action", ACTIONS)
def test_torques_are_those_of_the_force_at_a_centre_of_pressure_under_the_shoe(action):
    _, _, wrench = generate(action, seconds=20.0, fs=100.0, turn=-1.0)
    assert wrench.shape == (2000, len(WRENCHES))
    for side in ("l", "r"):
        fz = channel(wrench, f"{side}_shoe_fz")
        assert (fz >= 0).all()  # the ground pushes the foot up; no pull
        loaded = fz > 1.0
        x = -channel(wrench, f"{side}_shoe_ty")[loaded] / fz[loaded]
        y = channel(wrench, f"{side}_shoe_tx")[loaded] / fz[loaded]
        assert ((x > -0.06) & (x < 0.2)).all() and (np.abs(y) < 0.04).all()
        # the horizontal forces are a fraction of the vertical one (friction), never larger
        horizontal = np.hypot(channel(wrench, f"{side}_shoe_fx"), channel(wrench, f"{side}_shoe_fy"))
        assert (horizontal <= 0.3 * fz + 1e-9).all()
        # a foot in the air: the whole wrench of its shoe is zero
        swing = fz == 0
        assert swing.any() == (action in ("walking", "rotating"))
        columns = [WRENCHES.index(f"{side}_shoe_{c}") for c in ("fx", "fy", "tx", "ty", "tz")]
        assert (wrench[swing][:, columns] == 0).all()


def test_other_movements_shift_the_weight_between_feet_but_keep_all_of_it():
    _, _, wrench = generate("none", seconds=30.0, fs=50.0)
    left, right = channel(wrench, "l_shoe_fz"), channel(wrench, "r_shoe_fz")
    np.testing.assert_allclose(left + right, BODY_WEIGHT, rtol=1e-12)
    assert np.ptp(left / BODY_WEIGHT) > 0.1  # weight shifts


@pytest.mark.parametrize("bias", [0.45, 0.55])
def test_standing_puts_the_weight_bias_on_the_left_foot(bias):
    _, _, wrench = generate("standing", seconds=60.0, fs=50.0, bias=bias)
    left, right = channel(wrench, "l_shoe_fz"), channel(wrench, "r_shoe_fz")
    total = left + right
    assert np.abs(total / BODY_WEIGHT - 1.0).max() < 0.02  # quiet stance: body weight, barely moving
    assert abs(np.mean(left / total) - bias) < 0.02


@pytest.mark.parametrize("action, swing", [("walking", 0.39), ("rotating", 0.30)])
def test_stepping_feet_carry_the_body_weight_on_average_and_nothing_in_swing(action, swing):
    _, _, wrench = generate(action, seconds=120.0, fs=50.0)
    left, right = channel(wrench, "l_shoe_fz"), channel(wrench, "r_shoe_fz")
    assert abs(np.mean(left + right) / BODY_WEIGHT - 1.0) < 0.03
    for fz in (left, right):
        # exactly zero in swing, a fraction of the stride of 1 - stance
        assert abs(np.mean(fz == 0) - swing) < 0.04
        assert abs(np.mean(fz) / BODY_WEIGHT - 0.5) < 0.03
    assert not ((left == 0) & (right == 0)).any()  # always a foot on the ground


def test_rotating_turns_the_head_and_trunk_and_pushes_sideways_towards_the_turn():
    head, trunk = JOINTS.index("jC1Head_rotz"), JOINTS.index("jL5S1_rotz")
    for turn in (1.0, -1.0):  # +1: to the left, where +rotz and +y point
        _, motion, wrench = generate("rotating", seconds=20.0, fs=50.0, turn=turn)
        assert turn * motion.q[head].mean() > 8.0  # deg
        assert turn * motion.q[trunk].mean() > 4.0
        fy = channel(wrench, "l_shoe_fy") + channel(wrench, "r_shoe_fy")
        assert turn * fy.mean() > 0.02 * BODY_WEIGHT


def test_walking_legs_alternate_half_a_stride_apart():
    t, motion, _ = generate("walking", seconds=30.0, fs=100.0)
    right = -motion.q[JOINTS.index("jRightHip_roty")]  # hip flexion lowers Hip_roty
    left = -motion.q[JOINTS.index("jLeftHip_roty")]
    assert 35.0 < np.ptp(right) < 50.0  # 30 deg of flexion to 10 deg of extension
    assert np.corrcoef(right, left)[0, 1] < -0.8
    # shifting one leg by half a stride (about 0.5 s at 0.9 to 1.05 strides/s) gives the other
    lags = np.arange(30, 80)
    match = [np.corrcoef(right[:-lag], left[lag:])[0, 1] for lag in lags]
    assert max(match) > 0.95
    assert 0.45 <= lags[int(np.argmax(match))] / 100.0 <= 0.58
