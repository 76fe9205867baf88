"""Online adaptation of the prediction intervals, as the truth of each forecast arrives.

The intervals of ``predict_interval`` are calibrated once, on the validation part
(:func:`~sklearn_gmoe.uncertainty.calibrate`): on a new subject or a new task they cover too
much or too little. In real time the truth of every forecast arrives 1 to ``horizon`` frames
after it was made, and :class:`AdaptiveIntervals` uses it: **adaptive conformal inference**
(Gibbs & Candes 2021, *Adaptive conformal inference under distribution shift*) run per horizon
step, with the delay of each step. The forecast of step ``k`` made at frame ``t`` is scored when
frame ``t + k`` arrives; then step ``k``'s miss level moves,
``alpha <- alpha + gamma * (1 - coverage - err)``, ``err`` the share of the targets whose truth
fell outside the interval that was issued. The interval at a level is the model's own,
``motion -+ q * std``, with ``q`` the calibration quantile (``interval_quantiles_``) at coverage
``1 - alpha``.

:class:`~sklearn_gmoe.online.OnlinePredictor` (``adapt=``) runs it frame by frame;
:func:`backtest` gives the same numbers for a whole recording at once.
"""

import numbers
from typing import NamedTuple

import numpy as np
from sklearn.base import BaseEstimator

from .preprocessing import split_pipeline
from .uncertainty import LEVELS
from .validation import check_frames, check_groups

__all__ = ["AdaptiveIntervals", "Backtest", "backtest", "interval_coverage"]

METHODS = ("aci", "quantile")


class AdaptiveIntervals(BaseEstimator):
    """Prediction intervals whose level adapts, per horizon step, to the misses observed so far.

    Every frame, :meth:`step` takes the truth of the newest frame, scores with it the intervals
    issued ``1 ... horizon`` frames before (each for the step that lands on this frame), moves
    the level of each step, and issues the intervals of the new forecast. An interval at frame
    ``t`` thus depends on the truths of the frames up to ``t`` only, and the level of step ``k``
    first moves ``k`` frames after the first forecast.

    Parameters
    ----------
    coverage : float, default=0.9
        Target share of the true values inside the intervals, in (0, 1).
    gamma : float, default=0.01
        Learning rate. With ``"aci"``, the change of the miss level ``alpha`` per scored forecast
        (Gibbs & Candes use 0.005; 0.01 recovers from a shift in a few hundred frames, 10-20 s
        at 25 Hz); with ``"quantile"``, the change of ``q`` per scored forecast, relative to the
        calibrated ``q`` of ``coverage``.
    method : {"aci", "quantile"}, default="aci"
        ``"aci"``: adaptive conformal inference, ``alpha <- alpha + gamma (1 - coverage - err)``,
        the interval that of the calibration at coverage ``1 - alpha``, clipped to [0, 1]: at
        ``alpha <= 0`` the widest interval of the calibration (the largest error of the
        validation part, in stds), at ``alpha >= 1`` an empty one (the forecast itself); alpha
        itself is not clipped, so that it comes back once the misses stop. ``"quantile"``: the
        quantile tracking of conformal PID control (Angelopoulos et al. 2023), ``q <- q + gamma
        q_0 (err - 1 + coverage)`` directly on the half-width ``q`` in stds, started at the
        calibrated ``q_0``, unbounded above (widths of 0 below zero).
    per_target : bool, default=False
        One level per horizon step and target, each scored on its own target; False: one level
        per step, ``err`` the share of the targets missed by that step's forecast.

    Attributes
    ----------
    quantiles_ : ndarray of shape (len(LEVELS), horizon)
        The model's calibration, ``interval_quantiles_``.
    horizon_, n_targets_ : int
        The model's forecast horizon and number of targets.
    initial_ : ndarray of shape (horizon,) or (horizon, n_targets)
        The level of a new recording: ``1 - coverage`` (``"aci"``) or ``q_0`` (``"quantile"``).
    state_ : ndarray, the shape of ``initial_``
        The current level of each step (and target).
    n_frames_ : int
        Frames stepped since :meth:`reset`.
    n_scored_ : ndarray of shape (horizon,)
        Forecasts scored per step (each of ``n_targets_`` values) since :meth:`reset`.
    n_covered_, n_covered_static_ : ndarray of shape (horizon,)
        Values inside the adapted, and the calibrated (unadapted), intervals since :meth:`reset`.

    See Also
    --------
    backtest : The same for a whole recording.
    sklearn_gmoe.online.OnlinePredictor : Frame-by-frame forecasts, with ``adapt=``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.adaptation import AdaptiveIntervals
    >>> from sklearn_gmoe.uncertainty import LEVELS
    >>> class Model:              # a calibration: |error| / std uniform on [0, 2], 3 steps
    ...     interval_quantiles_ = np.repeat(2.0 * LEVELS[:, None], 3, axis=1)
    ...     target_names_ = np.array(["knee"])
    >>> adapter = AdaptiveIntervals(coverage=0.9, gamma=0.05).start(Model())
    >>> motion, std = np.zeros((3, 1)), np.ones((3, 1))
    >>> adapter.step(None, motion, std)[1].ravel()          # the calibrated interval
    array([1.8, 1.8, 1.8])
    >>> lower, upper = adapter.step(np.array([5.0]), motion, std)   # step 1 missed
    >>> upper.ravel().round(3)
    array([1.89, 1.8 , 1.8 ])
    """

    def __init__(self, coverage=0.9, gamma=0.01, method="aci", per_target=False):
        self.coverage = coverage
        self.gamma = gamma
        self.method = method
        self.per_target = per_target

    def start(self, estimator):
        """Read the calibration of a fitted model and start a new recording.

        Parameters
        ----------
        estimator : GMoERegressorClassifier or Pipeline
            Fitted with ``uncertainty=True``: anything with ``interval_quantiles_`` and
            ``target_names_``.

        Returns
        -------
        self : AdaptiveIntervals

        Raises
        ------
        ValueError
            If the model forecasts no spread, or a parameter is out of its range.
        """
        self._check_params()
        if hasattr(estimator, "steps"):
            estimator = split_pipeline(estimator)[1]
        quantiles = getattr(estimator, "interval_quantiles_", None)
        if quantiles is None:
            raise ValueError(
                f"This {type(estimator).__name__} forecasts no spread, so its intervals cannot "
                f"adapt: fit a GMoERegressorClassifier with uncertainty=True (the default)."
            )
        self.quantiles_ = np.asarray(quantiles, dtype=np.float64)
        if self.quantiles_.ndim != 2 or len(self.quantiles_) != len(LEVELS):
            raise ValueError(f"interval_quantiles_ must have shape ({len(LEVELS)}, horizon); got "
                             f"{self.quantiles_.shape}.")
        self.horizon_ = self.quantiles_.shape[1]
        self.n_targets_ = len(estimator.target_names_)
        shape = (self.horizon_, self.n_targets_) if self.per_target else (self.horizon_,)
        self._columns = np.arange(self.horizon_).reshape((-1,) + (1,) * (len(shape) - 1))
        q0 = self.quantile_at(np.full(shape, float(self.coverage)))
        self._q0 = q0 if self.per_target else q0[:, None]
        self._static = np.broadcast_to(self._q0, (self.horizon_, self.n_targets_)).copy()
        self.initial_ = np.full(shape, 1.0 - self.coverage) if self.method == "aci" else q0.copy()
        self._steps = np.arange(1, self.horizon_ + 1)
        self.reset()
        return self

    def _check_params(self):
        if not (isinstance(self.coverage, numbers.Real) and 0 < self.coverage < 1):
            raise ValueError(f"coverage must be a probability in (0, 1), got {self.coverage!r}.")
        if not (isinstance(self.gamma, numbers.Real) and self.gamma >= 0):
            raise ValueError(f"gamma must be a learning rate >= 0, got {self.gamma!r}.")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}.")

    def reset(self):
        """Forget the pending forecasts and start the levels again: a new recording."""
        h, n = self.horizon_, self.n_targets_
        self.state_ = self.initial_.copy()
        self.n_frames_ = 0
        # The bounds (adapted lower, calibrated lower, adapted upper, calibrated upper) of the
        # pending forecasts, by the frame they land on: [(s + k) % horizon, k - 1] for step k
        # of frame s.
        self._pending = np.zeros((h, h, 4, n))
        self._landing = [(s + self._steps) % h for s in range(h)]
        self.n_scored_ = np.zeros(h, dtype=np.int64)
        self._missed = np.zeros((h, 2), dtype=np.int64)  # adapted, calibrated

    @property
    def n_covered_(self):
        """Values inside the adapted intervals since :meth:`reset`, per step."""
        return self.n_scored_ * self.n_targets_ - self._missed[:, 0]

    @property
    def n_covered_static_(self):
        """Values inside the calibrated intervals since :meth:`reset`, per step."""
        return self.n_scored_ * self.n_targets_ - self._missed[:, 1]

    def quantile_at(self, coverage):
        """The calibration quantile ``q`` of ``|error| / std`` at ``coverage`` (clipped to
        [0, 1]), linear between :data:`~sklearn_gmoe.uncertainty.LEVELS`, per step: ``coverage``
        of shape (horizon,) or (horizon, n_targets)."""
        c = np.clip(coverage, 0.0, 1.0)
        below = np.clip(np.searchsorted(LEVELS, c, side="right") - 1, 0, len(LEVELS) - 2)
        frac = (c - LEVELS[below]) / (LEVELS[below + 1] - LEVELS[below])
        table = self.quantiles_
        return table[below, self._columns] * (1.0 - frac) + table[below + 1, self._columns] * frac

    def half_scale(self):
        """The current half-width of each step's (and target's) interval, in stds, shape
        (horizon, n_targets)."""
        if self.method == "aci":
            q = self.quantile_at(1.0 - self.state_)
        else:
            q = np.maximum(self.state_, 0.0)
        return q if self.per_target else np.broadcast_to(q[:, None], (self.horizon_, self.n_targets_))

    def half_scale_static(self):
        """The half-width of the calibrated (unadapted) intervals at ``coverage``, in stds,
        shape (horizon, n_targets)."""
        return self._static.copy()

    def update(self, truth):
        """Score the pending forecasts that land on the newest frame and move the levels.

        Parameters
        ----------
        truth : ndarray of shape (n_targets,)
            The target channels of the newest frame, in the units of the forecasts.
        """
        t, h = self.n_frames_, self.horizon_
        if t == 0:
            return
        rows = slice(None) if t >= h else slice(0, t)  # step k's forecast, made at t - k
        block = self._pending[t % h, rows]
        miss = (truth < block[:, :2]) | (truth > block[:, 2:])  # (steps, 2, targets)
        missed = miss.sum(axis=2)
        self.n_scored_[rows] += 1
        self._missed[rows] += missed
        err = miss[:, 0] if self.per_target else missed[:, 0] / self.n_targets_
        alpha = 1.0 - self.coverage
        if self.method == "aci":
            self.state_[rows] += self.gamma * (alpha - err)
        else:
            scale = self._q0[rows] if self.per_target else self._q0[rows, 0]
            self.state_[rows] += self.gamma * scale * (err - alpha)

    def issue(self, motion, std):
        """The adapted intervals of the newest forecast, kept to be scored later.

        Parameters
        ----------
        motion, std : ndarray of shape (horizon, n_targets)
            The forecast of the next ``horizon`` frames and its standard deviation.

        Returns
        -------
        lower, upper : ndarray of shape (horizon, n_targets)
        """
        bounds = np.empty((self.horizon_, 4, self.n_targets_))
        half = np.multiply(self.half_scale(), std, out=bounds[:, 2])
        static = np.multiply(self._static, std, out=bounds[:, 3])
        np.subtract(motion, half, out=bounds[:, 0])
        np.subtract(motion, static, out=bounds[:, 1])
        bounds[:, 2:] += motion[:, None]
        self._pending[self._landing[self.n_frames_ % self.horizon_], self._steps - 1] = bounds
        self.n_frames_ += 1
        return bounds[:, 0], bounds[:, 2]

    def step(self, truth, motion, std):
        """:meth:`update` with the newest frame's ``truth`` (skipped when None), then
        :meth:`issue` its forecast: the adapted ``(lower, upper)``."""
        if truth is not None:
            self.update(truth)
        return self.issue(motion, std)


class Backtest(NamedTuple):
    """What :func:`backtest` returns: at every frame, what the online predictor would give.

    Attributes
    ----------
    motion, std : ndarray of shape (n_frames, horizon, n_targets)
        The forecast and its standard deviation (``predict(X, return_std=True)``).
    lower, upper : ndarray of shape (n_frames, horizon, n_targets)
        The adapted intervals.
    static_lower, static_upper : ndarray of shape (n_frames, horizon, n_targets)
        The calibrated intervals at the same coverage (``predict_interval``).
    level : ndarray of shape (n_frames, horizon) or (n_frames, horizon, n_targets)
        The level the intervals of each frame were issued at: the coverage ``1 - alpha`` of
        ``"aci"`` (may leave [0, 1]), the half-width ``q`` in stds of ``"quantile"``.
    truth : ndarray of shape (n_frames, n_targets)
        The target channels of X.
    position : ndarray of shape (n_frames,)
        Frames since the start of each frame's recording.
    recording : ndarray of shape (n_frames,)
        Number of each frame's recording (0, 1, ... in order of appearance).
    """

    motion: np.ndarray
    std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    static_lower: np.ndarray
    static_upper: np.ndarray
    level: np.ndarray
    truth: np.ndarray
    position: np.ndarray
    recording: np.ndarray

    def coverage(self, burn_in=0, adapted=True):
        """Share of the true values inside the (adapted, or the calibrated) intervals, over
        the targets, per horizon step, of the forecasts made ``burn_in`` frames or more into
        their recording (see :func:`interval_coverage`)."""
        lower, upper = (self.lower, self.upper) if adapted else (self.static_lower, self.static_upper)
        return interval_coverage(lower, upper, self.truth, self.recording, burn_in=burn_in)


def interval_coverage(lower, upper, truth, groups=None, *, burn_in=0):
    """Share of the true values inside the intervals, per horizon step.

    Parameters
    ----------
    lower, upper : ndarray of shape (n_frames, horizon, n_targets)
        ``[t, k]`` the interval for frame ``t + k + 1``, made at frame ``t``.
    truth : ndarray of shape (n_frames, n_targets)
        The true values of every frame.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame (contiguous); a forecast is scored only if its frame lies in the
        recording of the forecast.
    burn_in : int, default=0
        Score only forecasts made at least ``burn_in`` frames after the start of their recording.

    Returns
    -------
    coverage : ndarray of shape (horizon,)
        NaN for a step without a scored forecast.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.adaptation import interval_coverage
    >>> truth = np.array([[0.0], [1.0], [5.0]])
    >>> lower, upper = np.zeros((3, 2, 1)), np.full((3, 2, 1), 2.0)
    >>> interval_coverage(lower, upper, truth)   # step 1: frames 1, 2; step 2: frame 2
    array([0.5, 0. ])
    """
    n, h = lower.shape[:2]
    recording, position = _recordings(check_groups(groups, n), n)
    out = np.full(h, np.nan)
    for k in range(1, h + 1):
        made = np.arange(n - k)
        made = made[(recording[made + k] == recording[made]) & (position[made] >= burn_in)]
        if len(made):
            y = truth[made + k]
            inside = (y >= lower[made, k - 1]) & (y <= upper[made, k - 1])
            out[k - 1] = inside.mean()
    return out


def _recordings(groups, n):
    """Number of each frame's recording (a new one where ``groups`` changes) and its position
    in it."""
    if groups is None:
        return np.zeros(n, dtype=np.int64), np.arange(n)
    starts = np.r_[True, groups[1:] != groups[:-1]] if n else np.zeros(0, bool)
    recording = np.cumsum(starts) - 1
    first = np.flatnonzero(starts)
    return recording, np.arange(n) - first[recording]


def backtest(estimator, X, groups=None, *, adapter=None):
    """The adapted intervals a recording would have got online, frame by frame, in one call.

    The forecasts and their standard deviations are the estimator's (``predict(X, groups,
    return_std=True)``, exactly what :class:`~sklearn_gmoe.online.OnlinePredictor` gives frame
    by frame); the levels are then updated in time order, as online: the interval at frame
    ``t`` uses the true values of the frames up to ``t`` only. Each recording (a run of equal
    ``groups``) starts from the calibrated level.

    Parameters
    ----------
    estimator : GMoERegressorClassifier or Pipeline
        Fitted with ``uncertainty=True``.
    X : array-like or DataFrame of shape (n_frames, n_channels)
        Frames in time order; the target channels among them are the truth.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame; frames of one recording contiguous.
    adapter : AdaptiveIntervals or None, default=None
        The adaptation (its parameters; it is not changed); None: ``AdaptiveIntervals()``.

    Returns
    -------
    result : Backtest
        The forecasts, the adapted and the calibrated intervals and the levels of every frame;
        ``result.coverage(burn_in)`` scores them.

    Raises
    ------
    ValueError
        If the model forecasts no spread.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.adaptation import AdaptiveIntervals, backtest
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz", "r_shoe_fz"],
    ...                               gate_hidden=(32,), expert_hidden=8, max_epochs=1,
    ...                               random_state=0).fit(X, y)
    >>> result = backtest(est, X, adapter=AdaptiveIntervals(coverage=0.9, gamma=0.02))
    >>> result.lower.shape, result.level.shape
    ((500, 5, 2), (500, 5))
    >>> bool(abs(result.coverage().mean() - 0.9) < 0.1)
    True
    """
    adapter = AdaptiveIntervals() if adapter is None else adapter
    adapter = AdaptiveIntervals(**adapter.get_params()).start(estimator)
    transformers, net = split_pipeline(estimator)
    Xt = X if transformers is None else transformers.transform(X)
    motion, std = net.predict(Xt, groups, return_std=True)
    truth = check_frames(net, Xt, reset=False)[:, net.target_indices_]
    n = len(motion)
    recording, position = _recordings(check_groups(groups, n), n)
    lower, upper = np.empty_like(motion), np.empty_like(motion)
    level = np.empty((n,) + adapter.initial_.shape)
    to_level = (lambda s: 1.0 - s) if adapter.method == "aci" else (lambda s: s)
    for t in range(n):
        if position[t] == 0:
            adapter.reset()
        lower[t], upper[t] = adapter.step(truth[t], motion[t], std[t])
        level[t] = to_level(adapter.state_)
    half = adapter.half_scale_static()[None] * std
    return Backtest(motion, std, lower, upper, motion - half, motion + half, level, truth,
                    position, recording)
