"""The synthetic recording: :func:`make_recording`.

A recording in the format of the logs for users without data: a person walking in a room and
switching between walking, rotating (turning), standing and other movements, with gait-driven joint
motion and shoe forces of realistic shape and scale. This module draws the sequence of actions,
cross-fades the motion between them and adds sensor noise; what each action looks like is in
:mod:`sklearn_gmoe.datasets._movements`.
"""

import numpy as np
import pandas as pd
from sklearn.utils import check_random_state

from ..channels import CHANNELS, JOINTS, WRENCHES
from ._base import check_positive, label_series
from ._movements import GENERATORS, OFFSET_SCALE, REST

__all__ = ["GRAVITY", "SUPPORTED_ACTIONS", "make_recording"]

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
    duration = check_positive(duration, "duration")
    fs = check_positive(fs, "fs")
    mass = check_positive(mass, "mass")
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

    index = pd.Index(t, dtype=np.float64, name="time")
    X = pd.DataFrame(values, columns=list(CHANNELS), index=index, copy=False)
    labels = np.asarray(actions, dtype=object)[sequence[block]]
    return X, label_series(labels, index)

