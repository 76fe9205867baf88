"""The synthetic recording: :func:`make_recording`.

A recording in the format of the logs for users without data: a person walking in a room and
switching between walking, rotating (turning), standing and other movements, with gait-driven joint
motion and shoe forces of realistic shape and scale. This module draws the sequence of actions,
cross-fades the motion between them, adds sensor noise and the calibration of the session
(:func:`draw_session`); what each action looks like, and who the subject is, is in
:mod:`sklearn_gmoe.datasets._movements`.
"""

import numpy as np
import pandas as pd
from sklearn.utils import check_random_state

from ..channels import CHANNELS, JOINTS, WRENCHES
from ..validation import DEFAULT_FRAME_RATE
from ._base import check_positive, check_seed, label_series
from ._movements import GENERATORS, GENERIC_SUBJECT, OFFSET_SCALE, REST, draw_subject

__all__ = ["GRAVITY", "SESSION_RANGES", "SUPPORTED_ACTIONS", "draw_session", "make_recording"]

#: Standard gravity (m/s^2): the body weight is ``mass * GRAVITY``.
GRAVITY = 9.81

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


#: Ranges of the calibration of a session (uniform draws, per channel): the suit's joint angle
#: offsets (deg; none on the ball-of-foot joints, which stay at 0 as in the logs), and for each shoe
#: channel a gain, an offset (N for forces, N m for torques) and a linear drift of that offset (N and
#: N m per minute).
SESSION_RANGES = {"angle_offset": (-3.0, 3.0), "force_gain": (0.95, 1.05),
                  "force_offset": (-5.0, 5.0), "torque_offset": (-0.5, 0.5),
                  "force_drift": (-1.0, 1.0), "torque_drift": (-0.1, 0.1)}


def draw_session(seed):
    """The sensor calibration of the session of seed ``seed`` (an int), drawn from
    :data:`SESSION_RANGES` by a generator of its own.

    Returns a dict of dicts of Python floats: ``angle_offset`` (rad, by ``*_val`` channel),
    ``gain`` (by shoe channel), ``offset`` (N or N m) and ``drift`` (N/s or N m/s).
    """
    rng = np.random.default_rng([int(seed), 0x5E])  # not the stream of a subject of the same seed
    ranges = SESSION_RANGES
    angle = np.deg2rad(rng.uniform(*ranges["angle_offset"], len(JOINTS)) * (OFFSET_SCALE > 0))
    gain = rng.uniform(*ranges["force_gain"], len(WRENCHES))
    force = np.array([name[-2] == "f" for name in WRENCHES])  # l_shoe_fx ... r_shoe_tz
    offset = np.where(force, rng.uniform(*ranges["force_offset"], len(WRENCHES)),
                      rng.uniform(*ranges["torque_offset"], len(WRENCHES)))
    drift = np.where(force, rng.uniform(*ranges["force_drift"], len(WRENCHES)),
                     rng.uniform(*ranges["torque_drift"], len(WRENCHES))) / 60.0
    angles = [f"{joint}_val" for joint in JOINTS]
    return {"angle_offset": dict(zip(angles, map(float, angle))),
            "gain": dict(zip(WRENCHES, map(float, gain))),
            "offset": dict(zip(WRENCHES, map(float, offset))),
            "drift": dict(zip(WRENCHES, map(float, drift)))}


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


def make_recording(duration=480.0, fs=DEFAULT_FRAME_RATE, mass=None,
                   actions=("walking", "rotating", "standing", "none"), random_state=None,
                   subject=None, session=None):
    """Synthesize a labelled recording of a person walking in a room, in the format of the logs.

    The recording follows the paper's experiment (under 8 minutes of a subject walking naturally in a
    room, four annotated actions) with the sensor stack of the paper: the 66 joint angles and
    velocities of the inverse kinematics and the wrenches of the two sensorized shoes. The person
    switches between actions at random, with smooth transitions, so that models trained on it face
    the same problems as on real data: short windows, transient phases and class imbalance.

    Recordings of several people and sessions make a testbed of generalization with known shifts:
    ``subject`` draws a person (body size and mass, gait style, cadence) and ``session`` the sensor
    calibration of a recording session, each from a seed of its own, independently of
    ``random_state``, which draws what happens in the recording.

    Parameters
    ----------
    duration : float, default=480.0
        Length of the recording in seconds.
    fs : float, default=25.0
        Sampling rate in Hz (the paper resamples to 25 Hz).
    mass : float or None, default=None
        Body mass in kg. It scales the shoe forces and torques (body weight ``mass * 9.81`` N); the
        motion does not depend on it. None: the subject's mass, 79 kg without ``subject``. A mass
        given with ``subject`` replaces the subject's, the rest of the person stays.
    actions : sequence of str, default=("walking", "rotating", "standing", "none")
        The actions the person performs, among ``"walking"``, ``"rotating"`` (turning on the spot),
        ``"standing"`` (quiet stance) and ``"none"`` (other movements in place). Only these labels
        appear.
    random_state : int, numpy.random.RandomState, numpy.random.Generator or None, default=None
        Seed of the recording: the action sequence (blocks, durations, turning directions, weight
        biases), the cadence (without ``subject``) and its drift, the stride-to-stride and
        per-recording gait amplitudes, the posture offsets of the day (about 1 deg), all the
        movements and the sensor noise. The same integer gives the same recording; with the same
        ``random_state`` two subjects or two sessions perform the same sequence of actions, with
        the same noise.
    subject : int or None, default=None
        Seed of the person (``sklearn_gmoe.datasets.draw_subject``), drawn uniformly from these
        ranges: height 1.55 to 1.95 m and body mass index 19 to 29 kg/m^2, so a mass of 46 to 110 kg; a walking cadence of ``0.975 * sqrt(1.75 / height)`` strides/s
        times 0.93 to 1.07 (0.86 to 1.11 strides/s, taller people stride slower), which also
        scales the rate of the turning steps; the amplitude of the sagittal hip, knee and ankle
        curves in walking and turning (0.88 to 1.12 times the templates), of the arm and elbow
        swing (0.5 to 1.5 times), a forward trunk lean in walking of 0 to 6 deg and a stance
        fraction of 0.58 to 0.64 of a stride; the feet are as long as the height says (the
        centre of pressure and so the torques scale with ``height / 1.75``). None: the generic
        person of the default recording (1.75 m, 79 kg, gait of the templates, 3 deg of lean,
        stance 0.61, a cadence drawn per recording from 0.9 to 1.05 strides/s).
    session : int or None, default=None
        Seed of the calibration of the recording session (``sklearn_gmoe.datasets.draw_session``),
        constant over the recording and drawn uniformly per channel: joint angle offsets of -3 to 3 deg (the suit's calibration;
        none on the ball-of-foot joints), shoe gains of 0.95 to 1.05, offsets of -5 to 5 N and
        -0.5 to 0.5 N m and a linear drift of those offsets of -1 to 1 N/min and -0.1 to 0.1
        N m/min. The angles read ``true + offset``, the velocities are unchanged and each shoe
        channel reads ``gain * true + offset + drift * time`` (noise included in ``true``).
        None: a perfect calibration.

    Returns
    -------
    X : pandas.DataFrame of shape (round(duration * fs), 144)
        The channels of :data:`~sklearn_gmoe.channels.CHANNELS` in that order, float64: angles (rad),
        velocities (rad/s), shoe forces (N) and torques (N m). The index, named ``"time"``, is the
        time in seconds from 0, at ``1 / fs`` steps. With ``subject``, ``X.attrs["subject"]`` holds
        the person's ``seed``, ``height`` (m), ``mass`` (kg, the one used), ``cadence``
        (strides/s), ``stride_amplitude``, ``arm_swing``, ``trunk_lean`` (deg) and ``stance``;
        with ``session``, ``X.attrs["session"]`` holds its ``seed`` and, by channel,
        ``angle_offset`` (rad), ``gain``, ``offset`` (N, N m) and ``drift`` (per s). Without them
        ``X.attrs`` is empty.
    y : pandas.Series of str
        The action label of each frame (name ``"label"``, same index as ``X``).

    Raises
    ------
    ValueError
        If ``duration``, ``fs`` or ``mass`` is not a positive number, ``subject`` or ``session``
        is not None or a non-negative integer, or ``actions`` is empty, repeats a name or names an
        unsupported action (the message lists the supported ones).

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
      and 1.2 N on horizontal forces, 0.3 N m on torques. Each recording draws its own cadence
      (without a subject), gait amplitudes (a few percent, on top of the subject's) and small
      posture offsets (about 1 deg) around a rest posture taken from real logs.
    - Subjects differ in what the wearable sensors see of them: mass (the wrenches), cadence,
      amplitudes, lean, stance fraction and foot length; the vertical forces of the two feet sum
      to the subject's body weight in quiet stance and on average over strides. The rest posture
      is the same for all (its offsets come with ``random_state`` and ``session``).

    What is not: no whole-body dynamics (forces are not derived from the motion through a model of
    the body, so e.g. vertical accelerations and force are only consistent on average), no walking
    path or room geometry, no speed changes beyond the cadence drift, no inverse kinematics artefacts
    (angle wrapping, marker drift), no delay between the sensors, no drift of the suit, and
    subjects only as far as the traits above go: segment lengths do not enter the joint angles, and
    mass does not change the motion. Do not expect accuracies on it to carry over to real data as
    numbers; it is for examples, tests and checking that models learn what they should.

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

    Two subjects with the same ``random_state`` do the same things with other bodies:

    >>> X1, y1 = make_recording(duration=60.0, subject=1, random_state=0)
    >>> X2, y2 = make_recording(duration=60.0, subject=2, random_state=0)
    >>> bool((y1 == y2).all())
    True
    >>> person = X2.attrs["subject"]
    >>> sorted(person)  # doctest: +NORMALIZE_WHITESPACE
    ['arm_swing', 'cadence', 'height', 'mass', 'seed', 'stance', 'stride_amplitude',
     'trunk_lean']
    >>> bool(1.55 <= person["height"] <= 1.95 and 0.86 <= person["cadence"] <= 1.11)
    True
    >>> body_weight = person["mass"] * 9.81
    >>> bool(abs((X2["l_shoe_fz"] + X2["r_shoe_fz"]).mean() / body_weight - 1) < 0.05)
    True

    Two sessions of subject 1 differ by the calibration only: constant angle offsets, the same
    velocities, shoe readings through gains, offsets and drifts:

    >>> Xa, _ = make_recording(duration=60.0, subject=1, session=1, random_state=0)
    >>> Xb, _ = make_recording(duration=60.0, subject=1, session=2, random_state=0)
    >>> shift = Xb["jRightKnee_roty_val"] - Xa["jRightKnee_roty_val"]
    >>> offsets = [Xs.attrs["session"]["angle_offset"]["jRightKnee_roty_val"] for Xs in (Xa, Xb)]
    >>> bool(np.allclose(shift, offsets[1] - offsets[0], rtol=0, atol=1e-12))
    True
    >>> bool((Xa["jRightKnee_roty_vel"] == Xb["jRightKnee_roty_vel"]).all())
    True
    >>> gain = Xb.attrs["session"]["gain"]["l_shoe_fz"]
    >>> bool(0.95 <= gain <= 1.05)
    True
    """
    duration = check_positive(duration, "duration")
    fs = check_positive(fs, "fs")
    subject, session = check_seed(subject, "subject"), check_seed(session, "session")
    person = GENERIC_SUBJECT if subject is None else draw_subject(subject)
    mass = person["mass"] if mass is None else check_positive(mass, "mass")
    if subject is not None:
        person = {**person, "mass": mass}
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
    offsets = rng.normal(0.0, 1.0, len(JOINTS)) * OFFSET_SCALE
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
        if subject is not None:
            ctx["subject"] = person
        seed = generator_seeds[SUPPORTED_ACTIONS.index(action)]
        motion, force = GENERATORS[action](t[rows], np.random.default_rng(seed), ctx)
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
    angles[:] = np.deg2rad(q + (REST + offsets))
    angles += noise_rng.normal(0.0, np.deg2rad(0.15), angles.shape)
    velocities[:] = np.deg2rad(qd)
    velocities += noise_rng.normal(0.0, 0.03, velocities.shape)
    force_noise = np.array([1.2, 1.2, 2.0, 0.3, 0.3, 0.3] * 2)
    values[:, 2 * len(JOINTS):] = wrench + noise_rng.normal(0.0, 1.0, wrench.shape) * force_noise
    if session is not None:
        calibration = draw_session(session)
        angles += np.array(list(calibration["angle_offset"].values()))
        readings = values[:, 2 * len(JOINTS):]
        readings *= np.array(list(calibration["gain"].values()))
        readings += np.array(list(calibration["offset"].values()))
        readings += np.outer(t, list(calibration["drift"].values()))

    index = pd.Index(t, dtype=np.float64, name="time")
    X = pd.DataFrame(values, columns=list(CHANNELS), index=index, copy=False)
    if subject is not None:
        X.attrs["subject"] = {"seed": subject, **person}
    if session is not None:
        X.attrs["session"] = {"seed": session, **calibration}
    labels = np.asarray(actions, dtype=object)[sequence[block]]
    return X, label_series(labels, index)

