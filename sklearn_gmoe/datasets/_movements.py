"""The body model of the synthetic recording: what each action looks like on the 144 channels.

The rest posture and its per-recording offsets, the conventions of the joint channels (anatomical
degrees of freedom, the spine), gait templates, the subjects (:func:`draw_subject`, and the
:data:`GENERIC_SUBJECT` of the recordings without one) and one generator per action
(:data:`GENERATORS`): given the times of the frames where the action contributes, a random
generator and the context (body weight, subject, and per block the turning direction and weight
bias), it returns the joint angle deviations from rest and their rates (deg, deg/s) and the shoe
wrenches (N, N m). :func:`~sklearn_gmoe.datasets.make_recording` sequences, cross-fades and adds
noise to them.
"""

import numpy as np

from ..channels import JOINTS

__all__ = ["GENERATORS", "GENERIC_SUBJECT", "OFFSET_SCALE", "REST", "SUBJECT_RANGES", "Motion",
           "draw_subject"]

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
#: Rest posture (deg), one value per joint of :data:`~sklearn_gmoe.channels.JOINTS`.
REST = np.array([_REST_DEG.get(joint, 0.0) for joint in JOINTS])
#: Per-recording posture offsets (deg, standard deviation); the ball-of-foot joints stay at 0, as in
#: the logs.
OFFSET_SCALE = np.array([0.0 if "BallFoot" in joint else 1.0 for joint in JOINTS])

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


#: The person of the recordings drawn without a subject: 1.75 m, 79 kg, the gait of the templates
#: (stride and arm swing amplitudes 1, 3 deg of forward trunk lean in walking, stance over 61 % of a
#: stride) and a cadence drawn per recording (``None``: 0.9 to 1.05 strides/s).
GENERIC_SUBJECT = {"height": 1.75, "mass": 79.0, "cadence": None, "stride_amplitude": 1.0,
                   "arm_swing": 1.0, "trunk_lean": 3.0, "stance": 0.61}

#: Ranges of the subjects' traits (uniform draws): height (m) and body mass index (kg/m^2), which
#: give the mass; the cadence's factor around the natural stride frequency of the height
#: (0.975 strides/s at 1.75 m, in ``sqrt(1.75 / height)`` as a pendulum of the leg length); the
#: amplitude of the sagittal leg curves and of the arm swing (factors of the templates), the forward
#: trunk lean in walking (deg) and the stance fraction of a stride, after adult gait data.
SUBJECT_RANGES = {"height": (1.55, 1.95), "bmi": (19.0, 29.0), "cadence_factor": (0.93, 1.07),
                  "stride_amplitude": (0.88, 1.12), "arm_swing": (0.5, 1.5),
                  "trunk_lean": (0.0, 6.0), "stance": (0.58, 0.64)}
_CADENCE = 0.975  # strides/s of the generic subject, the middle of its per-recording range


def draw_subject(seed):
    """The traits of the person of seed ``seed`` (an int), as in :data:`GENERIC_SUBJECT`.

    Drawn from :data:`SUBJECT_RANGES` by a generator of its own (the same seed gives the same person,
    whatever else is drawn): height, mass (body mass index times height squared), cadence
    (``0.975 * sqrt(1.75 / height)`` strides/s times the cadence factor), stride and arm swing
    amplitudes, trunk lean and stance fraction. Values are Python floats.
    """
    rng = np.random.default_rng([int(seed), 0x5B])  # not the stream of a session of the same seed
    ranges = SUBJECT_RANGES
    height = rng.uniform(*ranges["height"])
    mass = rng.uniform(*ranges["bmi"]) * height ** 2
    cadence = _CADENCE * np.sqrt(GENERIC_SUBJECT["height"] / height) \
        * rng.uniform(*ranges["cadence_factor"])
    traits = {"height": height, "mass": mass, "cadence": cadence}
    for name in ("stride_amplitude", "arm_swing", "trunk_lean", "stance"):
        traits[name] = rng.uniform(*ranges[name])
    return {name: round(float(value), 6) for name, value in traits.items()}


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


class Motion:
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


def _foot_wrench(fz, fx, fy, x_cop, y_cop, free_moment, size=1.0):
    """Wrench (fx, fy, fz, tx, ty, tz) of a force applied at the centre of pressure.

    The torques are about the shoe sensor origin: ``r x F`` with ``r = (x_cop, y_cop, 0)``, plus the
    free moment about the vertical. ``size`` scales the centre of pressure (the foot's length over
    that of the generic subject).
    """
    if size != 1.0:
        x_cop, y_cop = size * x_cop, size * y_cop
    return np.stack([fx, fy, fz, y_cop * fz, -x_cop * fz,
                     x_cop * fy - y_cop * fx + free_moment], axis=1)


#: Centre of pressure in quiet stance (m, shoe frame, x forward, y to the left) and the free moment
#: of the shoes per newton of vertical force (m), as in the standing frames of the logs.
_COP_X_STAND = 0.07
_COP_Y_STAND = 0.01
_FREE_MOMENT = 0.006


def _person(ctx):
    """The subject of the context and its foot size relative to the generic subject."""
    subject = ctx.get("subject") or GENERIC_SUBJECT
    return subject, subject["height"] / GENERIC_SUBJECT["height"]


def _walking(t, rng, ctx):
    n = len(t)
    motion = Motion(n)
    bw = ctx["body_weight"]
    subject, foot = _person(ctx)
    stride = rng.uniform(0.9, 1.05)  # strides per second, unless the subject has a cadence
    if subject["cadence"] is not None:
        stride = subject["cadence"]
    arm = subject["arm_swing"]
    phase_r, rate = _stride_phase(t, rng, stride, variability=0.035)
    amp, amp_rate = _smooth_noise(t, rng, 0.05, 0.3, 1)
    amp = 1.0 + 0.025 * amp[:, 0]
    amp_rate = 0.025 * amp_rate[:, 0]
    scale = rng.uniform(0.95, 1.03, 3) * subject["stride_amplitude"]
    stance = subject["stance"]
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
        motion.dof("shoulder_flexion", side, 2 + 14 * arm * np.cos(arg),
                   -14 * arm * w * np.sin(arg) * rate)
        motion.dof("shoulder_abduction", side, 3 + 0 * t, 0 * t)
        arg = w * (phase - 0.56)
        motion.dof("elbow_flexion", side, 20 + 8 * arm * np.cos(arg),
                   -8 * arm * w * np.sin(arg) * rate)

        profile, s, on = _vertical_profile(phase, stance, 0.6, 0.32)
        fz = bw * profile * amp
        lateral = _LATERAL[side]
        fx = -0.13 * np.sin(2 * np.pi * s) * fz  # braking, then propulsion
        fy = -lateral * (0.035 + 0.02 * np.sin(np.pi * s)) * fz  # towards the midline
        x_cop = np.where(on, -0.03 + 0.19 * s, _COP_X_STAND)  # heel to toe
        y_cop = lateral * (0.012 - 0.02 * s)
        free = -lateral * (_FREE_MOMENT + 0.004 * np.sin(2 * np.pi * s)) * fz
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, free, foot))
    # trunk: counter-rotation against the pelvis, lateral sway and forward lean at the step rate
    w = 2 * np.pi
    arg = w * (phase_r - 0.52)
    motion.spine("z", 5 * np.cos(arg), -5 * w * np.sin(arg) * rate)
    arg = 2 * w * (phase_r - 0.15)
    motion.spine("x", 3 * np.cos(arg), -6 * w * np.sin(arg) * rate)
    arg = 2 * w * (phase_r - 0.05)
    motion.spine("y", subject["trunk_lean"] + 1.5 * np.cos(arg), -3 * w * np.sin(arg) * rate)
    arg = w * (phase_r - 0.52)
    motion.joint("jC1Head_rotz", -2.5 * np.cos(arg), 2.5 * w * np.sin(arg) * rate)
    arg = 2 * w * (phase_r - 0.3)
    motion.joint("jC1Head_roty", 1.0 * np.cos(arg), -2 * w * np.sin(arg) * rate)
    return motion, np.concatenate(wrenches[::-1], axis=1)  # left shoe first


def _rotating(t, rng, ctx):
    n = len(t)
    motion = Motion(n)
    bw = ctx["body_weight"]
    turn = ctx["turn_direction"]  # +1 turning left, -1 right, per block
    subject, foot = _person(ctx)
    stride = rng.uniform(0.7, 0.85)
    if subject["cadence"] is not None:  # the subject's steps are faster or slower alike
        stride *= subject["cadence"] / _CADENCE
    phase_r, rate = _stride_phase(t, rng, stride, variability=0.05)
    stance = 0.7
    wrenches = []
    w = 2 * np.pi
    for side, offset in zip(_SIDES, (0.0, 0.5)):
        lateral = _LATERAL[side]
        inner = turn * lateral  # +1 for the leg on the side of the turn, which leads
        gain = 1.0 + 0.18 * inner
        phase = phase_r + offset
        value, dvalue = _gait_curves(_TURN * subject["stride_amplitude"], phase)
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
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, free, foot))
    arg = w * phase_r
    motion.spine("z", 6 * turn + 3 * np.cos(arg), -3 * w * np.sin(arg) * rate)
    motion.spine("x", -2 * turn + 0 * t, 0 * t)  # lean into the turn
    motion.spine("y", 2 + 0 * t, 0 * t)
    motion.joint("jC1Head_rotz", 12 * turn + 2 * np.cos(arg), -2 * w * np.sin(arg) * rate)
    return motion, np.concatenate(wrenches[::-1], axis=1)


def _standing(t, rng, ctx):
    n = len(t)
    motion = Motion(n)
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
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, -lateral * _FREE_MOMENT * fz,
                                     _person(ctx)[1]))
    return motion, np.concatenate(wrenches, axis=1)


def _none(t, rng, ctx):
    """Other movements: arm gestures, looking around, trunk motion and weight shifts in place."""
    n = len(t)
    motion = Motion(n)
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
        wrenches.append(_foot_wrench(fz, fx, fy, x_cop, y_cop, -lateral * _FREE_MOMENT * fz,
                                     _person(ctx)[1]))
    return motion, np.concatenate(wrenches, axis=1)


#: Motion and shoe wrenches of each action: ``GENERATORS[action](t, rng, ctx)`` returns a
#: :class:`Motion` over the frames at times ``t`` and their wrenches, shape ``(len(t), 12)`` in
#: the order of :data:`~sklearn_gmoe.channels.WRENCHES`; ``ctx`` holds ``body_weight`` (N),
#: optionally ``subject`` (traits as in :data:`GENERIC_SUBJECT`, which is the default) and, per
#: frame, ``turn_direction`` (+1 left, -1 right) and ``weight_bias`` (share on the left foot). The
#: subject sets the walking cadence (and scales the turning steps' rate alike), the amplitudes of
#: the sagittal leg curves in walking and turning and of the arm swing, the trunk lean and stance
#: fraction in walking, and through its height the length of the feet, over which the centre of
#: pressure moves (torques); the generators draw the same numbers from ``rng`` whoever the subject.
GENERATORS = {"walking": _walking, "rotating": _rotating, "standing": _standing, "none": _none}
