"""Recordings of the paper's sensor stack (being split into modules; see _synthetic)."""

from ._synthetic import GRAVITY, SUPPORTED_ACTIONS, RecordingGapWarning, load_recording, make_recording
from ._synthetic import __all__
