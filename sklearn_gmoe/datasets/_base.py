"""What the log loader and the synthetic recording share: argument checks and the ``(X, y)`` format.

Both :func:`~sklearn_gmoe.datasets.load_recording` and :func:`~sklearn_gmoe.datasets.make_recording`
return the labels as a ``"label"`` Series of str on the time index of ``X``, and check rates
(and the generator's duration and mass) the same way; :func:`check_seed` checks the generator's
subject and session seeds.
"""

import numbers

import numpy as np
import pandas as pd

__all__ = ["check_positive", "check_seed", "label_series"]


def label_series(labels, index):
    """The per-frame labels as a Series of str named ``"label"`` on ``index``."""
    return pd.Series(np.asarray(labels, dtype=object), index=index, name="label").astype(str)


def check_positive(value, name):
    """``value`` as a float if it is a positive finite real number (not a bool), else ValueError
    naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) \
            or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def check_seed(value, name):
    """``value`` as an int if it is None or a non-negative integer (not a bool), else ValueError
    naming ``name``."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{name} must be None or a non-negative integer seed, got {value!r}")
    return int(value)
