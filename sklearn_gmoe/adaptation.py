"""Online adaptation to a new session or subject, as the truth of each forecast arrives.

In real time the truth of every forecast arrives 1 to ``horizon`` frames after it was made.
Two adaptations use it, each per horizon step with the delay of that step, and neither reads a
frame after the one it forecasts from:

- :class:`AdaptiveIntervals`: the intervals of ``predict_interval`` are calibrated once, on
  the validation part (:func:`~sklearn_gmoe.uncertainty.calibrate`); on a new subject or a
  new task they cover too much or too little. **Adaptive conformal inference** (Gibbs &
  Candes 2021, *Adaptive conformal inference under distribution shift*) moves each step's
  level: the forecast of step ``k`` made at frame ``t`` is scored when frame ``t + k``
  arrives; then step ``k``'s miss level moves, ``alpha <- alpha + gamma * (1 - coverage -
  err)``, ``err`` the share of the targets whose truth fell outside the interval that was
  issued. The interval at a level is the model's own, ``motion -+ q * std``, with ``q`` the
  calibration quantile (``interval_quantiles_``) at coverage ``1 - alpha``.
- :class:`AdaptiveForecast`: the forecast's change from the last frame, scaled per horizon
  step and target by a gain fitted online by recursive least squares with forgetting. On a new
  session the network's changes are often too large or too small for the new person's way of
  moving; the gain learns by how much, and shrinks the forecast toward zero velocity where it
  misleads.

:class:`~sklearn_gmoe.online.OnlinePredictor` (``adapt=``, ``adapt_forecast=``) runs them
frame by frame; :func:`backtest` gives the same numbers for a whole recording at once.
"""

import numbers
from typing import NamedTuple

import numpy as np
from sklearn.base import BaseEstimator

from .preprocessing import recording_numbers, segment_starts, split_pipeline
from .uncertainty import LEVELS
from .validation import check_frames, check_groups

__all__ = ["AdaptiveForecast", "AdaptiveIntervals", "Backtest", "backtest", "interval_coverage"]

METHODS = ("aci", "quantile")


class _PendingForecasts:
    """The ring of a forecast adaptation's pending forecasts, one slot per frame made
    (``frame % horizon``), and which of them land on the newest frame."""

    def _start_ring(self):
        h = self.horizon_
        # for the newest frame in slot r, the slots of the forecasts made 1 ... h frames before
        self._made = [(r - np.arange(1, h + 1)) % h for r in range(h)]
        self._steps = np.arange(h)

    def _landing(self):
        """``(m, slots)``: the forecasts of steps 1 ... m land on the newest frame, made in
        these slots (m = 0 on a recording's first frame)."""
        t, h = self.n_frames_, self.horizon_
        m = min(t, h)
        return m, self._made[t % h][:m]


class AdaptiveIntervals(_PendingForecasts, BaseEstimator):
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
        self._table = self.quantiles_.ravel()
        q0 = self.quantile_at(np.full(shape, float(self.coverage)))
        self._q0 = q0 if self.per_target else q0[:, None]
        self._static = np.broadcast_to(self._q0, (self.horizon_, self.n_targets_)).copy()
        self.initial_ = np.full(shape, 1.0 - self.coverage) if self.method == "aci" else q0.copy()
        self._start_ring()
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
        # The forecast and the adapted and the calibrated half-widths of the pending forecasts,
        # by the frame made: [s % horizon, (motion, adapted, calibrated), step, target].
        self._pending = np.zeros((h, 3, h, n))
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
        position = np.minimum(np.maximum(coverage, 0.0), 1.0) * (len(LEVELS) - 1)  # LEVELS: uniform
        below = np.minimum(position.astype(np.intp), len(LEVELS) - 2)
        frac = position - below
        flat = below * self.horizon_ + self._columns  # in the raveled (levels, horizon) table
        return self._table[flat] * (1.0 - frac) + self._table[flat + self.horizon_] * frac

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
        m, made = self._landing()
        if m == 0:
            return
        rows = slice(0, m)  # step k's forecast, made at t - k
        block = self._pending[made, :, self._steps[:m]]  # (steps, 3, targets)
        miss = np.abs(truth - block[:, 0])[:, None] > block[:, 1:]  # (steps, 2, targets)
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
        pending = self._pending[self.n_frames_ % self.horizon_]
        pending[0] = motion
        half = np.multiply(self.half_scale(), std, out=pending[1])
        np.multiply(self._static, std, out=pending[2])
        self.n_frames_ += 1
        return motion - half, motion + half

    def step(self, truth, motion, std):
        """:meth:`update` with the newest frame's ``truth`` (skipped when None), then
        :meth:`issue` its forecast: the adapted ``(lower, upper)``."""
        if truth is not None:
            self.update(truth)
        return self.issue(motion, std)


class AdaptiveForecast(_PendingForecasts, BaseEstimator):
    """Forecasts whose change from the last frame adapts, per horizon step and target, to the
    truths observed so far.

    The adapted forecast of step ``k`` is ``last + g_k * (motion_k - last)``: the model's
    forecast change from the last frame's value, times a gain. The gain of each step and
    target is the least-squares fit, on the forecasts scored so far, of the true change on the
    forecast change, with forgetting (recursive least squares of one coefficient): with
    ``S_xx`` the forgotten sum of the squared forecast changes, ``S_xy`` that of their products
    with the true changes and ``n`` the forgotten count,

    ``g = (n * S_xy / S_xx + prior) / (n + prior)``,

    the fit shrunk toward 1 (the model as it is) by ``prior`` pseudo-forecasts. A gain below 1
    moves the forecast toward zero velocity (the last frame repeated) where the model's
    changes overshoot on this recording; above 1 it enlarges changes that fall short. The
    forecast of step ``k`` made at frame ``t`` is scored when frame ``t + k`` arrives, so a
    forecast at frame ``t`` depends on the truths of the frames up to ``t`` only.

    Every frame, :meth:`step` takes the truth of the newest frame (its target channels, also
    the last frame of the new forecast), scores the forecasts that land on it, and adapts the
    new forecast.

    Parameters
    ----------
    forgetting : float, default=0.998
        Weight of the past per frame, in (0, 1]: the fit remembers about ``1 / (1 -
        forgetting)`` forecasts per step (500, 20 s at 25 Hz); 1 never forgets.
    prior : float, default=100.0
        Pseudo-forecasts with gain 1, >= 0: the gain leaves 1 as the scored forecasts
        outnumber them; 0 is the plain least-squares fit.

    Attributes
    ----------
    horizon_, n_targets_ : int
        The model's forecast horizon and number of targets.
    gain_ : ndarray of shape (horizon, n_targets)
        The gain the next forecast gets.
    n_frames_ : int
        Frames stepped since :meth:`reset`.
    n_scored_ : ndarray of shape (horizon,)
        Forecasts scored per step since :meth:`reset`.

    See Also
    --------
    backtest : The same for a whole recording.
    AdaptiveIntervals : The intervals' adaptation.
    sklearn_gmoe.online.OnlinePredictor : Frame-by-frame forecasts, with ``adapt_forecast=``.

    Notes
    -----
    Chosen on the shared lifting logs, trained on one and forecasting the other
    (``benchmarks/generalization.py``): the gain lowered the 1 s MAE by 4 to 6 % (by 4 % on new
    synthetic subjects); forgettings of 0.995 to 0.999 and priors of 30 to 300 did as well to
    within 1 %. A recursive
    least-squares update of the whole linear path (one coefficient per input value) was
    measured too and did worse than no adaptation: a recording of a minute or two is too short
    to fit hundreds of coefficients per target.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.adaptation import AdaptiveForecast
    >>> class Model:                  # 2 steps, 1 target
    ...     horizon = 2
    ...     target_names_ = np.array(["knee"])
    >>> adapter = AdaptiveForecast(prior=0.0).start(Model())
    >>> for t in range(6):           # the truth stays at 0; the model forecasts a change of 1
    ...     motion = adapter.step(np.array([0.0]), np.ones((2, 1)))
    >>> adapter.gain_.ravel(), motion.ravel()    # it learned that nothing moves
    (array([0., 0.]), array([0., 0.]))
    """

    def __init__(self, forgetting=0.998, prior=100.0):
        self.forgetting = forgetting
        self.prior = prior

    def start(self, estimator):
        """Read the shape of a fitted model's forecasts and start a new recording.

        Parameters
        ----------
        estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
            Fitted: anything with ``horizon`` and ``target_names_``.

        Returns
        -------
        self : AdaptiveForecast

        Raises
        ------
        ValueError
            If a parameter is out of its range.
        """
        if not (isinstance(self.forgetting, numbers.Real) and 0 < self.forgetting <= 1):
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}.")
        if not (isinstance(self.prior, numbers.Real) and self.prior >= 0):
            raise ValueError(f"prior must be a number of pseudo-forecasts >= 0, got {self.prior!r}.")
        if hasattr(estimator, "steps"):
            estimator = split_pipeline(estimator)[1]
        self.horizon_, self.n_targets_ = int(estimator.horizon), len(estimator.target_names_)
        self._start_ring()
        self.reset()
        return self

    def reset(self):
        """Forget the scored forecasts and start the gains again at 1: a new recording."""
        h, n = self.horizon_, self.n_targets_
        self.n_frames_ = 0
        self.n_scored_ = np.zeros(h, dtype=np.int64)
        # the forgotten sums of the forecast change squared and times the true change, per
        # step and target, the forgotten count per step, and the gains they give
        self._sums, self._count, self._gain = np.zeros((2, h, n)), np.zeros((h, 1)), np.ones((h, n))
        self._pair = np.empty((2, h, n))
        # the forecast change and the last frame of the pending forecasts, by the frame made
        self._changes, self._last = np.zeros((h, h, n)), np.zeros((h, n))

    @property
    def gain_(self):
        """The gain the next forecast gets, per step and target: ``(horizon, n_targets)``."""
        return self._gain.copy()

    def update(self, truth):
        """Score the pending forecasts that land on the newest frame and refit the gains.

        Parameters
        ----------
        truth : ndarray of shape (n_targets,)
            The target channels of the newest frame, in the units of the forecasts.
        """
        m, made = self._landing()  # step k's forecast, made at t - k
        if m == 0:
            return
        squares, products = self._pair[:, :m]  # of the forecast change and the true change
        squares[:] = self._changes[made, self._steps[:m]]
        np.subtract(truth, self._last[made], out=products)
        np.multiply(products, squares, out=products)
        np.multiply(squares, squares, out=squares)
        self._sums *= self.forgetting
        self._sums[:, :m] += self._pair[:, :m]
        self._count *= self.forgetting
        self._count[:m] += 1.0
        self.n_scored_[:m] += 1
        squares, products = self._sums
        gain = self._gain  # 1 + w (S_xy / S_xx - 1), w = n / (n + prior); 1 where S_xx = 0
        np.divide(products, squares, out=gain, where=squares > 0)
        gain -= 1.0
        gain *= self._count / (self._count + self.prior) if self.prior else (self._count > 0)
        gain += 1.0

    def issue(self, last, motion):
        """The adapted newest forecast, kept to be scored later.

        Parameters
        ----------
        last : ndarray of shape (n_targets,)
            The target channels of the newest frame.
        motion : ndarray of shape (horizon, n_targets)
            The model's forecast of the next ``horizon`` frames.

        Returns
        -------
        motion : ndarray of shape (horizon, n_targets)
        """
        slot = self.n_frames_ % self.horizon_
        change = np.subtract(motion, last, out=self._changes[slot])
        self._last[slot] = last
        self.n_frames_ += 1
        out = np.multiply(self._gain, change)
        out += last
        return out

    def step(self, truth, motion):
        """:meth:`update` with the newest frame's ``truth``, then :meth:`issue` of its
        forecast from it: the adapted ``motion``."""
        self.update(truth)
        return self.issue(truth, motion)


class Backtest(NamedTuple):
    """What :func:`backtest` returns: at every frame, what the online predictor would give.

    Attributes
    ----------
    motion : ndarray of shape (n_frames, horizon, n_targets)
        The forecast: adapted with ``forecast_adapter``, else ``predict(X)``.
    std : ndarray of shape (n_frames, horizon, n_targets) or None
        Its standard deviation (``predict(X, return_std=True)``); None without intervals.
    lower, upper : ndarray of shape (n_frames, horizon, n_targets) or None
        The adapted intervals, around ``motion``; None without intervals (``adapter=False``).
    static_lower, static_upper : ndarray of shape (n_frames, horizon, n_targets) or None
        The calibrated intervals at the same coverage (``predict_interval``).
    level : ndarray of shape (n_frames, horizon) or (n_frames, horizon, n_targets) or None
        The level the intervals of each frame were issued at: the coverage ``1 - alpha`` of
        ``"aci"`` (may leave [0, 1]), the half-width ``q`` in stds of ``"quantile"``.
    truth : ndarray of shape (n_frames, n_targets)
        The target channels of X.
    position : ndarray of shape (n_frames,)
        Frames since the start of each frame's recording.
    recording : ndarray of shape (n_frames,)
        Number of each frame's recording (0, 1, ... in order of appearance).
    static_motion : ndarray of shape (n_frames, horizon, n_targets)
        The model's forecast, ``predict(X)`` (``motion`` itself without ``forecast_adapter``).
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
    static_motion: np.ndarray

    def coverage(self, burn_in=0, adapted=True):
        """Share of the true values inside the (adapted, or the calibrated) intervals, over
        the targets, per horizon step, of the forecasts made ``burn_in`` frames or more into
        their recording (see :func:`interval_coverage`)."""
        lower, upper = (self.lower, self.upper) if adapted else (self.static_lower, self.static_upper)
        return interval_coverage(lower, upper, self.truth, self.recording, burn_in=burn_in)

    def mae(self, burn_in=0, adapted=True):
        """Mean absolute error of the (adapted, or the model's) forecasts, over the targets,
        per horizon step, of the forecasts made ``burn_in`` frames or more into their recording
        with their frame in it, in the units of X: ``(horizon,)``, NaN for a step without
        one."""
        motion = self.motion if adapted else self.static_motion
        return _per_step(lambda made, k, y: np.abs(y - motion[made, k - 1]).mean(),
                         motion.shape[1], self.truth, self.recording, burn_in)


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
    def covered(made, k, y):
        return ((y >= lower[made, k - 1]) & (y <= upper[made, k - 1])).mean()

    return _per_step(covered, lower.shape[1], truth, groups, burn_in)


def _per_step(score, horizon, truth, groups, burn_in):
    """``score(made, k, truth of the frames they forecast)`` of the forecasts of each step
    ``k`` made at frames ``made``, those at least ``burn_in`` frames into their recording
    (``groups``) with their frame ``k`` later in it: ``(horizon,)``, NaN where none."""
    n = len(truth)
    recording, position = _recordings(check_groups(groups, n), n)
    out = np.full(horizon, np.nan)
    for k in range(1, horizon + 1):
        made = np.arange(max(n - k, 0))
        made = made[(recording[made + k] == recording[made]) & (position[made] >= burn_in)]
        if len(made):
            out[k - 1] = score(made, k, truth[made + k])
    return out


def _recordings(groups, n):
    """Number of each frame's recording (:func:`~sklearn_gmoe.preprocessing.recording_numbers`: a
    new one where ``groups`` changes) and its position in it."""
    return recording_numbers(groups, n), np.arange(n) - segment_starts(n, groups)[0]


def fresh_adapter(value, kind, name):
    """A new, unstarted ``kind`` (AdaptiveIntervals or AdaptiveForecast) for the option
    ``value``: True its defaults, an instance its parameters (the instance is not changed),
    False or None none."""
    if value is True:
        return kind()
    if isinstance(value, kind):
        return kind(**value.get_params())
    if value is False or value is None:
        return None
    raise ValueError(f"{name} must be True, False or an {kind.__name__}, got {value!r}.")


def backtest(estimator, X, groups=None, *, adapter=None, forecast_adapter=None):
    """The adapted intervals and forecasts a recording would have got online, frame by frame,
    in one call.

    The forecasts and their standard deviations are the estimator's (``predict(X, groups,
    return_std=True)``, exactly what :class:`~sklearn_gmoe.online.OnlinePredictor` gives frame
    by frame); the forecasts' gains (with ``forecast_adapter``) and then the intervals' levels
    are updated in time order, as online: the forecast and the interval at frame ``t`` use the
    true values of the frames up to ``t`` only. Each recording (a run of equal ``groups``)
    starts from the model as fitted.

    Parameters
    ----------
    estimator : GMoERegressorClassifier, LSTMRegressorClassifier or Pipeline
        Fitted; with ``uncertainty=True`` for the intervals.
    X : array-like or DataFrame of shape (n_frames, n_channels)
        Frames in time order; the target channels among them are the truth.
    groups : array-like of shape (n_frames,), default=None
        Recording of each frame; frames of one recording contiguous.
    adapter : AdaptiveIntervals, bool or None, default=None
        The intervals' adaptation (its parameters; it is not changed); None or True:
        ``AdaptiveIntervals()``; False: no intervals.
    forecast_adapter : AdaptiveForecast, bool or None, default=None
        The forecasts' adaptation (its parameters); True: ``AdaptiveForecast()``; None or
        False: the model's forecasts.

    Returns
    -------
    result : Backtest
        The forecasts, the adapted and the calibrated intervals and the levels of every frame;
        ``result.coverage(burn_in)`` and ``result.mae(burn_in)`` score them.

    Raises
    ------
    ValueError
        If intervals are asked of a model that forecasts no spread.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.adaptation import AdaptiveIntervals, backtest
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=20.0, random_state=0)
    >>> est = GMoERegressorClassifier(horizon=5, targets=["l_shoe_fz", "r_shoe_fz"],
    ...                               gate_hidden=(32,), expert_hidden=8, max_epochs=1,
    ...                               random_state=0).fit(X, y)
    >>> result = backtest(est, X, adapter=AdaptiveIntervals(coverage=0.9, gamma=0.02),
    ...                   forecast_adapter=True)
    >>> result.lower.shape, result.level.shape
    ((500, 5, 2), (500, 5))
    >>> bool(abs(result.coverage().mean() - 0.9) < 0.1)
    True
    >>> result.mae().shape, result.mae(adapted=False).shape   # adapted, and the model's
    ((5,), (5,))
    """
    adapter = fresh_adapter(True if adapter is None else adapter, AdaptiveIntervals, "adapter")
    forecaster = fresh_adapter(forecast_adapter, AdaptiveForecast, "forecast_adapter")
    adapters = [a for a in (forecaster, adapter) if a is not None]
    for each in adapters:
        each.start(estimator)
    transformers, net = split_pipeline(estimator)
    Xt = X if transformers is None else transformers.transform(X)
    static, std = net.predict(Xt, groups, return_std=True) if adapter is not None else (net.predict(Xt, groups), None)
    truth = check_frames(net, Xt, reset=False)[:, net.target_indices_]
    n = len(static)
    recording, position = _recordings(check_groups(groups, n), n)
    motion = np.empty_like(static) if forecaster is not None else static
    lower = upper = level = static_lower = static_upper = None
    if adapter is not None:
        lower, upper = np.empty_like(static), np.empty_like(static)
        level = np.empty((n,) + adapter.initial_.shape)
        to_level = (lambda s: 1.0 - s) if adapter.method == "aci" else (lambda s: s)
    for t in range(n):
        if position[t] == 0:
            for each in adapters:
                each.reset()
        if forecaster is not None:
            motion[t] = forecaster.step(truth[t], static[t])
        if adapter is not None:
            lower[t], upper[t] = adapter.step(truth[t], motion[t], std[t])
            level[t] = to_level(adapter.state_)
    if adapter is not None:
        half = adapter.half_scale_static()[None] * std
        static_lower, static_upper = static - half, static + half
    return Backtest(motion, std, lower, upper, static_lower, static_upper, level, truth,
                    position, recording, static)
