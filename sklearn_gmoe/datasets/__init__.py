"""Recordings of the paper's sensor stack: a log loader and an embedded synthetic recording.

The paper's pipeline (Xsens suit through inverse kinematics, iFeel sensorized shoes, resampled to
25 Hz) writes one space-separated text file per session, with a header row: ``time`` (seconds, epoch),
the 66 joint angles ``*_val`` (rad), the 66 joint velocities ``*_vel`` (rad/s), the 12 shoe wrench
channels ``l_shoe_fx`` ... ``r_shoe_tz`` (N, N m) and, once annotated, a ``label`` column.

:func:`load_recording` reads such a log into ``(X, y)``: a float64 DataFrame of the 144 channels of
:data:`sklearn_gmoe.channels.CHANNELS` indexed by time in seconds from the start, and the per-frame
action labels. It can resample to a uniform rate and reports gaps in time.
:func:`stack_recordings` stacks several recordings into the ``(X, y, groups)`` the estimators take.

:func:`make_recording` synthesizes a recording in the same format for users without data: a person
walking in a room and switching between walking, rotating (turning), standing and other movements,
with gait-driven joint motion and shoe forces of realistic shape and scale; its ``subject`` and
``session`` seeds draw a person and the sensor calibration of a session, for testing generalization
to new people and sessions under known shifts.
"""

# The loader is in _logs, the synthetic recording in _synthetic (its body model in _movements),
# the stacking of several recordings in _stack, what they share in _base. GRAVITY and
# SUPPORTED_ACTIONS are public too, as before, not in __all__, and so are draw_subject and
# draw_session: the traits of a subject and the calibration of a session that
# make_recording(subject=..., session=...) uses, without making a recording.
from ._logs import RecordingGapWarning, load_recording
from ._movements import draw_subject  # noqa: F401
from ._stack import stack_recordings
from ._synthetic import GRAVITY, SUPPORTED_ACTIONS, draw_session, make_recording  # noqa: F401

__all__ = ["RecordingGapWarning", "load_recording", "make_recording", "stack_recordings"]
