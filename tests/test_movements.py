"""Tests of sklearn_gmoe.datasets._movements: the body model of the synthetic recording.

The generators are called directly, without the sensor noise and the cross-fades that
make_recording adds, so that the relationships they promise hold to within rounding or a small
numerical error.
"""

import numpy as np
import pytest

from sklearn_gmoe.channels import JOINTS, WRENCHES
from sklearn_gmoe.datasets import SUPPORTED_ACTIONS, draw_subject
from sklearn_gmoe.datasets._movements import GENERATORS, GENERIC_SUBJECT, OFFSET_SCALE, REST

ACTIONS = ("walking", "rotating", "standing", "none")
BODY_WEIGHT = 700.0  # N


def generate(action, seconds=6.0, fs=1000.0, turn=1.0, bias=0.5, seed=0, subject=None):
    """Times, motion and wrenches of one action over ``seconds`` (one block: constant context)."""
    t = np.arange(int(round(seconds * fs))) / fs
    ctx = {"body_weight": BODY_WEIGHT, "turn_direction": np.full(t.size, turn),
           "weight_bias": np.full(t.size, bias)}
    if subject is not None:
        ctx["subject"] = subject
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


# --------------------------------------------------------------------------------------------------
# subjects
# --------------------------------------------------------------------------------------------------

def person(**traits):
    """The generic subject with a fixed cadence (1 stride/s) and the given traits."""
    return {**GENERIC_SUBJECT, "cadence": 1.0, **traits}


def test_subjects_are_drawn_from_the_documented_ranges():
    people = [draw_subject(seed) for seed in range(300)]
    assert draw_subject(7) == draw_subject(7) and draw_subject(7) != draw_subject(8)
    assert all(set(p) == set(GENERIC_SUBJECT) for p in people)
    values = {name: np.array([p[name] for p in people]) for name in GENERIC_SUBJECT}
    # the ranges of the docstring of make_recording (rounded to 6 decimals)
    for name, (low, high) in {"height": (1.55, 1.95), "mass": (19 * 1.55 ** 2, 29 * 1.95 ** 2),
                              "cadence": (0.86, 1.11), "stride_amplitude": (0.88, 1.12),
                              "arm_swing": (0.5, 1.5), "trunk_lean": (0.0, 6.0),
                              "stance": (0.58, 0.64)}.items():
        v = values[name]
        assert low - 1e-3 <= v.min() and v.max() <= high + 1e-3, name
        assert np.ptp(v) > 0.6 * (high - low), name  # the ranges are used, not a point
    bmi = values["mass"] / values["height"] ** 2
    assert 19.0 - 1e-3 <= bmi.min() and bmi.max() <= 29.0 + 1e-3
    # taller people weigh more and stride slower (a pendulum of the leg), on average
    assert np.corrcoef(values["height"], values["mass"])[0, 1] > 0.3
    assert np.corrcoef(values["height"], values["cadence"])[0, 1] < -0.3
    ratio = values["cadence"] / (0.975 * np.sqrt(1.75 / values["height"]))
    assert 0.93 - 1e-4 <= ratio.min() and ratio.max() <= 1.07 + 1e-4


@pytest.mark.parametrize("action", ACTIONS)
def test_the_generic_subject_is_no_subject_and_every_subject_draws_the_same_numbers(action):
    rngs = []
    outputs = []
    for subject in (None, GENERIC_SUBJECT, draw_subject(3)):
        t = np.arange(500) / 50.0
        ctx = {"body_weight": BODY_WEIGHT, "turn_direction": np.ones(t.size),
               "weight_bias": np.full(t.size, 0.5)}
        if subject is not None:
            ctx["subject"] = subject
        rng = np.random.default_rng(4)
        motion, wrench = GENERATORS[action](t, rng, ctx)
        rngs.append(rng.random())
        outputs.append((motion.q, motion.qd, wrench))
    for a, b in zip(outputs[0], outputs[1]):
        np.testing.assert_array_equal(a, b)
    # the generator's stream stays aligned whoever the subject: the rest of a recording is the same
    assert rngs[0] == rngs[1] == rngs[2]


def test_stride_amplitude_scales_the_sagittal_leg_curves():
    joints = [JOINTS.index(f"j{side}{joint}") for side in ("Right", "Left")
              for joint in ("Hip_roty", "Knee_roty", "Ankle_roty")]
    for action in ("walking", "rotating"):
        _, base, _ = generate(action, seconds=10.0, fs=100.0, subject=person())
        _, wide, _ = generate(action, seconds=10.0, fs=100.0, subject=person(stride_amplitude=1.1))
        np.testing.assert_allclose(wide.q[joints], 1.1 * base.q[joints], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(wide.qd[joints], 1.1 * base.qd[joints], rtol=1e-12, atol=1e-9)
        other = np.setdiff1d(np.arange(len(JOINTS)), joints)
        knee_coupled = [JOINTS.index(f"j{s}Knee_rot{a}") for s in ("Right", "Left") for a in "xz"]
        rest = np.setdiff1d(other, knee_coupled)  # the knee's rotx and rotz follow its flexion
        np.testing.assert_array_equal(wide.q[rest], base.q[rest])


def test_arm_swing_trunk_lean_and_foot_length_of_the_subject():
    t, base, wrench = generate("walking", seconds=10.0, fs=100.0, subject=person())
    _, other, wrench2 = generate("walking", seconds=10.0, fs=100.0,
                                 subject=person(arm_swing=1.4, trunk_lean=5.0, height=1.925))
    for side in ("Right", "Left"):
        for joint, middle in (("Shoulder_rotz", 2.0), ("Elbow_rotz", 20.0)):
            k = JOINTS.index(f"j{side}{joint}")
            sign = np.sign(base.q[k].mean())
            np.testing.assert_allclose(other.q[k] - sign * middle, 1.4 * (base.q[k] - sign * middle),
                                       atol=1e-12)
    for joint, ratio in (("jL5S1", 1.0), ("jL4L3", 0.43), ("jT9T8", 0.32)):
        k = JOINTS.index(f"{joint}_roty")
        np.testing.assert_allclose(other.q[k] - base.q[k], ratio * 2.0, atol=1e-12)  # 5 - 3 deg
        np.testing.assert_array_equal(other.qd[k], base.qd[k])
    # a 10 % longer foot: the same forces, applied 10 % farther from the sensor origin
    forces = [WRENCHES.index(c) for c in WRENCHES if c[-2] == "f"]
    torques = [WRENCHES.index(c) for c in WRENCHES if c[-2] == "t"]
    np.testing.assert_array_equal(wrench2[:, forces], wrench[:, forces])
    for side in ("l", "r"):
        for c in ("tx", "ty"):
            np.testing.assert_allclose(channel(wrench2, f"{side}_shoe_{c}"),
                                       1.1 * channel(wrench, f"{side}_shoe_{c}"), atol=1e-9)
    assert not np.allclose(wrench2[:, torques], wrench[:, torques])


@pytest.mark.parametrize("stance", [0.58, 0.64])
def test_stance_fraction_of_the_subject(stance):
    _, _, wrench = generate("walking", seconds=120.0, fs=50.0, subject=person(stance=stance))
    left, right = channel(wrench, "l_shoe_fz"), channel(wrench, "r_shoe_fz")
    for fz in (left, right):
        assert abs(np.mean(fz > 0) - stance) < 0.01
    # double support over 2 stance - 1 of a stride, the body weight carried on average
    assert abs(np.mean((left > 0) & (right > 0)) - (2 * stance - 1)) < 0.015
    assert abs(np.mean(left + right) / BODY_WEIGHT - 1.0) < 0.03


@pytest.mark.parametrize("cadence", [0.86, 1.1])
def test_cadence_of_the_subject(cadence):
    t, _, wrench = generate("walking", seconds=120.0, fs=100.0, subject=person(cadence=cadence))
    on = channel(wrench, "r_shoe_fz") > 0
    strikes = t[1:][on[1:] & ~on[:-1]]
    measured = (strikes.size - 1) / (strikes[-1] - strikes[0])
    assert abs(measured / cadence - 1.0) < 0.03  # 3.5 % stride-to-stride drift around it
    # turning steps speed up or slow down alike (0.7 to 0.85 steps/s at the generic 0.975)
    _, slow, _ = generate("rotating", seconds=60.0, fs=100.0, subject=person(cadence=0.975))
    _, fast, _ = generate("rotating", seconds=60.0, fs=100.0, subject=person(cadence=cadence))
    knee = JOINTS.index("jRightKnee_roty")
    speed = np.abs(fast.qd[knee]).mean() / np.abs(slow.qd[knee]).mean()
    assert abs(speed / (cadence / 0.975) - 1.0) < 0.05
