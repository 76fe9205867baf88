"""The units of a fitted model: from raw frames to the network's inputs and back.

The network reads standardized frames whose shoe wrenches are divided by the body weight (with
``body_mass``), and forecasts standardized targets. :class:`FrameUnits` holds the one
conversion each way, used by ``predict``, the online predictor, the reports and, as
:class:`TorchFrameUnits`, the ONNX export.
"""

import numpy as np
import torch
from sklearn.preprocessing import StandardScaler
from torch import nn

__all__ = ["FrameUnits", "TorchFrameUnits", "error_scale", "floored_scale"]


class FrameUnits:
    """Raw frames to the network's inputs, and its standardized forecasts back to units.

    Parameters
    ----------
    scaler : sklearn.preprocessing.StandardScaler
        Fitted on the (body-weight normalized) frames.
    target_indices : array-like of int
        Positions of the forecast channels among the frames' channels.
    normalizer : BodyWeightNormalizer or None, default=None
        Fitted body-weight normalization of the wrenches, or None.
    std_scale : ndarray of shape (horizon,) or None, default=None
        Calibration factor of the forecast's standard deviation at each horizon step
        (needed by :meth:`std_to_units` only).
    error_scale : ndarray of shape (n_targets,) or None, default=None
        The unit of the reported errors (:func:`error_scale`, an estimator's
        ``error_scale_``); None: the standardization's scale of the targets.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.preprocessing import StandardScaler
    >>> from sklearn_gmoe.units import FrameUnits
    >>> frames = np.array([[0.0, 10.0], [2.0, 30.0]])
    >>> units = FrameUnits(StandardScaler().fit(frames), target_indices=[1])
    >>> inputs, weight = units.to_inputs(frames)
    >>> inputs
    array([[-1., -1.],
           [ 1.,  1.]], dtype=float32)
    >>> units.to_units(np.array([[[0.5]]]))  # half a standard deviation above the mean
    array([[[25.]]])
    """

    def __init__(self, scaler, target_indices, normalizer=None, std_scale=None, error_scale=None):
        self.scaler = scaler
        self.target_indices = np.asarray(target_indices)
        self.normalizer = normalizer
        self.std_scale = std_scale
        self.error_scale = error_scale
        self.wrench = None
        if normalizer is not None:
            self.wrench = np.zeros(len(scaler.mean_), dtype=bool)
            self.wrench[normalizer.columns_] = True

    def normalize(self, values):
        """A copy of the frames with the wrenches divided by the body weight, and each frame's
        body weight (N); ``(values, None)`` without a normalizer."""
        if self.normalizer is None:
            return values, None
        return self.normalizer.apply_weight(values.copy())

    def to_inputs(self, values):
        """The network's inputs from checked float frames ``(n, channels)``: ``(standardized
        float32 frames, body weight of each frame or None)``."""
        values, weight = self.normalize(values)
        inputs = ((values - self.scaler.mean_) / self.scaler.scale_).astype(np.float32)
        if weight is not None and self.normalizer.mass_column_ is not None:
            inputs[:, self.normalizer.mass_column_] = 0.0  # a unit, not a signal
        return inputs, weight

    def to_units(self, motion, weight=None, out=None, targets=slice(None), shift=True):
        """Standardized motion ``(n, steps, targets)`` (of the ``targets`` positions among the
        forecast channels) in the units of X, into ``out`` if given: the wrenches times
        ``weight``, the body weight of the frame each forecast is made at. Without ``shift``
        (a spread, not a value) the standardization's mean is not added."""
        channels = self.target_indices[targets]
        out = np.multiply(motion, self.scaler.scale_[channels], out=out, dtype=np.float64)
        if shift:
            out += self.scaler.mean_[channels]
        if weight is not None:
            out[..., self.wrench[channels]] *= weight[:, None, None]
        return out

    def std_to_units(self, variance, weight=None, out=None, steps=slice(None), targets=slice(None)):
        """The network's variance ``(n, steps, targets)`` (of the 0-based horizon ``steps`` and
        the ``targets`` positions) as the calibrated standard deviation in the units of X."""
        std = np.sqrt(variance, dtype=np.float64)
        std *= self.std_scale[steps][None, :, None]
        return self.to_units(std, weight, out=out, targets=targets, shift=False)

    def to_error_units(self, motion):
        """Motion in the units of X ``(..., targets)`` in the unit of the reported errors: each
        target divided by its ``error_scale``. A model saved without one (None) reports in
        its standardization's scale."""
        scale = self.error_scale
        if scale is None:
            scale = self.scaler.scale_[self.target_indices]
        return motion / scale

    def torch(self):
        """The same conversions as a torch module (:class:`TorchFrameUnits`), for export."""
        return TorchFrameUnits(self)


class TorchFrameUnits(nn.Module):
    """:class:`FrameUnits` in torch, float32, on windows ``(batch, window, channels)``: what an
    exported model computes around the network.

    Parameters
    ----------
    units : FrameUnits
    """

    def __init__(self, units):
        super().__init__()
        scaler, targets, normalizer = units.scaler, units.target_indices, units.normalizer

        def buffer(values, dtype=np.float32):
            return torch.as_tensor(np.asarray(values, dtype=dtype))

        self.register_buffer("mean", buffer(scaler.mean_))
        self.register_buffer("scale", buffer(scaler.scale_))
        self.register_buffer("target_mean", buffer(scaler.mean_[targets]))
        self.register_buffer("target_scale", buffer(scaler.scale_[targets]))
        if units.std_scale is not None:  # the calibrated standard deviation, per horizon step
            self.register_buffer("std_scale", buffer(units.std_scale)[:, None])
        self.normalized = normalizer is not None
        self.mass_column = None if normalizer is None else normalizer.mass_column_
        if normalizer is not None:
            self.register_buffer("wrench", buffer(units.wrench, bool))
            self.register_buffer("wrench_target", buffer(units.wrench[targets], bool))
            self.g = float(normalizer.g)
            if self.mass_column is None:
                self.register_buffer("weight", buffer(normalizer.mass * normalizer.g).reshape(1, 1, 1))
            else:
                keep = np.ones(len(scaler.mean_))
                keep[self.mass_column] = 0.0  # a unit, not a signal
                self.register_buffer("keep", buffer(keep))

    def to_inputs(self, frames):
        """Windows in the units of X -> ``(network inputs, body weight (batch, window, 1) or
        None)``."""
        weight = None
        if self.normalized:
            weight = (self.weight if self.mass_column is None
                      else frames[..., self.mass_column : self.mass_column + 1] * self.g)
            frames = torch.where(self.wrench, frames / weight, frames)
        inputs = (frames - self.mean) / self.scale
        if self.normalized and self.mass_column is not None:
            inputs = inputs * self.keep
        return inputs, weight

    def _weighted(self, values, weight):
        """The wrench targets of ``values`` times the body weight of the window's last frame."""
        if weight is None:
            return values
        return torch.where(self.wrench_target, values * weight[:, -1:], values)

    def to_units(self, motion, weight=None):
        """Standardized motion ``(batch, horizon, targets)`` in the units of X."""
        return self._weighted(motion * self.target_scale + self.target_mean, weight)

    def std_to_units(self, variance, weight=None):
        """The network's variance as the calibrated standard deviation in the units of X."""
        return self._weighted(variance.sqrt() * self.std_scale * self.target_scale, weight)


def error_scale(targets):
    """The unit of every reported error: each target's standard deviation over the frames.

    An estimator keeps it as ``error_scale_``, over all the frames given to ``fit``: the errors
    of two models fitted on the same frames then compare, whatever each one's own
    standardization (its validation part, ``scale_floor``, body-mass normalization). The
    scale of a constant target is 1, as in :class:`~sklearn.preprocessing.StandardScaler`.

    Parameters
    ----------
    targets : ndarray of shape (n_frames, n_targets)
        The target channels of the frames, in the units of X.

    Returns
    -------
    scale : ndarray of shape (n_targets,)

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.units import error_scale
    >>> error_scale(np.array([[0.0, 5.0], [2.0, 5.0]]))
    array([1., 1.])
    >>> error_scale(np.array([[0.0], [4.0], [8.0]])).round(3)
    array([3.266])
    """
    return StandardScaler().fit(targets).scale_


def floored_scale(scale, groups, floor):
    """Standardization scales raised to at least ``floor`` times the median scale of their
    group of channels.

    A channel that hardly moves in the training frames (a ball-of-foot angle with a standard
    deviation of 1e-5 rad, say) would otherwise be magnified beyond any other: where it moves
    more, in another session, its standardized values are huge, and so is what a linear map of
    them forecasts. The floor keeps such a channel on the scale of its kind.

    Parameters
    ----------
    scale : ndarray of shape (n_channels,)
        Standard deviations of the channels (a ``StandardScaler``'s ``scale_``).
    groups : dict of lists of int
        Positions of the channels of each kind
        (:func:`~sklearn_gmoe.channels.channel_groups`).
    floor : float
        The share of the group's median scale below which no scale goes; 0 leaves them.

    Returns
    -------
    scale : ndarray of shape (n_channels,)

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.units import floored_scale
    >>> floored_scale(np.array([1e-5, 0.2, 0.3, 10.0]), {"angles": [0, 1, 2], "forces": [3]}, 0.1)
    array([ 0.02,  0.2 ,  0.3 , 10.  ])
    """
    scale = np.array(scale, dtype=np.float64)
    for positions in groups.values():
        scale[positions] = np.maximum(scale[positions], floor * np.median(scale[positions]))
    return scale
