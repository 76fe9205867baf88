"""scikit-learn estimators for simultaneous action and motion forecasting, built on skorch.

:class:`GMoERegressorClassifier` is the paper's Guided Mixture of Experts;
:class:`LSTMRegressorClassifier` is the paper's comparison model with the same interface.
Both take frames (one row per time step, rows in time order) and per-frame action labels, and
learn to forecast, from the last ``window`` frames, the actions and the target channels of the
next ``horizon`` frames. What they share is :class:`~sklearn_gmoe.base.ForecastNet`.
"""

import numbers

import numpy as np
import torch
from sklearn.base import clone
from sklearn.ensemble import ExtraTreesClassifier
from sklearn.multioutput import MultiOutputClassifier
from sklearn.utils import get_tags
from sklearn.utils._param_validation import Interval, StrOptions

from .base import ForecastNet
from .linear import (fit_logistic, fit_ridge, fold_ridge_features, ridge_features, ridge_fold_errors,
                     ridge_from_sums, ridge_sums)
from .preprocessing import RunningStandardizer, WindowSummary, forecast_windows, segment_starts
from .network import GMoENetwork, LSTMNetwork, input_window
from .windows import PREDICT_CHUNK, WindowDataset
from .uncertainty import SPREAD_BATCH, SPREAD_LR, calibrate, fit_spread, initialize_spread

__all__ = ["GMoERegressorClassifier", "LSTMRegressorClassifier", "PAPER_GMOE", "LINEAR_WINDOWS",
           "GATE_WINDOWS", "GATE_FOLDS", "LOGISTIC_WINDOWS", "FOREST_LEAF", "FOREST_TREES",
           "FOREST_WINDOW", "FOREST_RECENT"]

#: The longer windows ``linear_window="auto"`` tries for the linear path, beside ``window``,
#: when held-out recordings can judge them: up to 1 s at 25 Hz.
LINEAR_WINDOWS = (5, 10, 15, 25)

# ``Cs="auto"``: the gate's inverse penalties tried on one recording's time tail, and the one
# used with validation by recordings (see the parameter).
_TIME_CS, _RECORDINGS_CS = (0.01, 0.1, 1.0), (0.1,)

#: Most training windows a classifier ``gate`` is fitted on: where there are more, every k-th
#: (k the smallest that keeps at most this many), which bounds its memory and fitting time.
GATE_WINDOWS = 20000
#: Most windows the gate network's logistic path (``linear_gate``) is fitted on, every k-th as
#: for :data:`GATE_WINDOWS`: on 20 people's 355,000 training windows its two fits, on all of
#: them, took half of the default's fit.
LOGISTIC_WINDOWS = 50000
#: Folds that a classifier ``gate``'s out-of-fold probabilities leave out in turn: groups of
#: whole recordings (consecutive in row order), or when ``fit`` gets a single recording, time
#: blocks of the gate's window (at least two a fold) taken in turn.
GATE_FOLDS = 5
#: ``gate="forest"``: extra trees of at least this many training windows a leaf, ...
FOREST_LEAF = 5
#: ... this many trees, ...
FOREST_TREES = 30
#: ... on the summaries of this many frames where ``gate_window`` is None (10 s at 25 Hz) ...
FOREST_WINDOW = 250
#: ... and of the last this many of them (1 s).
FOREST_RECENT = 25
# A classifier gate's probabilities are floored at this before their logarithm (a KNeighbors
# vote of 0 would otherwise be an infinite loss).
_GATE_FLOOR = 1e-7


_COMMON_PARAMETERS = """
    window : int, default={window}
        Past frames the network sees (``N = 5`` in the paper: 0.2 s at 25 Hz).
    horizon : int, default=25
        Future frames to forecast (``T = 25``: 1 s at 25 Hz).
    targets : list of str or int, or None, default=None
        Channels to forecast, by name (X a DataFrame) or position. None: the paper's targets
        (:data:`~sklearn_gmoe.channels.PAPER_TARGETS`, the joint angles and shoe wrenches) that
        X has, by name, or by position for an array of the paper's 144 channels; every channel
        when X has none of them.
    classes : array-like or None, default=None
        Every action, declared up front: ``classes_`` and the columns of the probabilities
        follow it even where ``fit`` sees only some of them (a cross-validation fold, a
        recording); a label of ``y`` not in it is an error. None: the actions ``fit`` sees.
    body_mass : float, str or None, default=None
        Body mass (kg) by which the shoe wrenches are divided (times g) before the network, as
        the paper does (:class:`~sklearn_gmoe.preprocessing.BodyWeightNormalizer`); forecasts
        come back in the units of X (N, N m) all the same. A name: the channel of X that holds
        the body mass of each frame, for recordings of several subjects in one fit (it is not an
        input of the network, nor a target). None: the wrenches as they are. With one subject
        a number changes nothing (the network standardizes its inputs).
    b1 : float, default=1.0
        Gain of the action loss ``L1`` (cross-entropy) in ``L = b1 L1 + b2 L2``.
    b2 : float, default=0.2
        Gain of the motion loss ``L2`` (mean squared error, standardized units).
    scale_floor : float, default={scale_floor}
        Each channel is standardized by its standard deviation in the training frames, but by
        no less than ``scale_floor`` times the median of the channels of its kind (joint
        angles, joint velocities, shoe forces, shoe torques;
        :func:`~sklearn_gmoe.units.floored_scale`). A channel that hardly moves in training (a
        ball-of-foot angle) is otherwise magnified beyond all others, and where it moves more,
        in another session, so is its weight in the forecast. 0: plain standardization (the
        paper's).
    frame_rate : float or None, default=None
        The rate (Hz) of the frames the model is trained on, kept as ``frame_rate_``: its
        horizon steps are ``1 / frame_rate_`` s apart, and a DataFrame whose time index gives
        another rate at prediction is warned about. None: inferred from X's time index
        (:func:`~sklearn_gmoe.validation.frame_rate`), else 25 Hz, the paper's.
"""

_TRAINING_PARAMETERS = """
    l1, l2 : float, default=0.0
        Penalties on the sum of absolute and squared weights of every weight matrix, added to
        the loss. The paper used 1e-2 each, which forecast worse here (user guide, "The model
        and loss"; benchmarks/penalties.py).
    validation_fraction : float, default=0.2
        Last part of the training frames held out, in time order, for early stopping (best
        weights kept), with ``validation="time"``. 0 trains for ``max_epochs`` without any
        validation part.
    validation : {{"auto", "time", "recordings"}}, default="auto"
        What the validation part is. "time": the last ``validation_fraction`` of the frames.
        "recordings": the last recording of ``groups``, held out whole, and the closed-form
        choices (the linear paths' penalties) made by leaving out each recording in turn: a
        validation that measures how the model does on a recording it never saw, the next
        session or the next person. "auto": "recordings" when ``fit`` gets two or more
        recordings, "time" otherwise (``validation_`` says which).
    patience : int, default=5
        Epochs without an improvement of at least ``tol`` of ``monitor`` before training stops.
    monitor : {{"valid_loss", "valid_mae", "valid_motion_mae", "valid_motion_mse", \
"valid_motion_huber"}}, default="{monitor}"
        What early stopping watches on the validation part: the total loss (the paper's), the
        motion MAE, or the motion loss the network trains on, named by its error
        (``valid_motion_mae`` for ``motion_loss="l1"``; see :meth:`motion_metric`).
    tol : float, default={tol}
        Smallest improvement of ``monitor`` that counts.
    ema_decay : float or None, default={ema_decay}
        Keep an exponential moving average of {averaged} over the training steps
        (``average = ema_decay * average + (1 - ema_decay) * weights`` after every batch;
        :class:`~sklearn_gmoe.callbacks.WeightAveraging`): the average is what is validated,
        what early stopping keeps and what ``fit`` returns, while training goes on from the raw
        weights. 0.98 averages over about 50 steps (6,400 windows at batch 128), 0.995 over
        about 200. None: the raw weights (the paper's).
    random_state : int, RandomState instance or None, default=None
        Seeds weight initialization, dropout and batch shuffling; the same seed gives identical
        results. None draws from torch's global generator.
    optimizer : torch optimizer class, default=torch.optim.Adam
        Its arguments go by ``optimizer__<name>``. The learning rate decays by 0.9 every 5 epochs
        (``callbacks__lr_decay__gamma``, ``callbacks__lr_decay__step_size``).
    lr : float, default={lr}
        Initial learning rate.
    max_epochs : int, default=40
        Most epochs to train.
    batch_size : int, default={batch_size}
        Windows per mini-batch; mini-batches are shuffled within the training part (a last
        mini-batch of one window takes one from the batch before it: batch normalization
        cannot train on a single window).
    epoch_windows : int or None, default={epoch_windows}
        Most training windows an epoch trains on: where the training part has more, each epoch
        draws this many of them at random, without repeats, a new draw each
        epoch{spread_windows}. An epoch's time, and so early stopping's patience and the
        learning-rate decay, is then bounded whatever the number of recordings. None: every
        window, every epoch (the paper's).
    callbacks : list of (name, callback) or None, default=None
        Extra skorch callbacks.
    verbose : int, default=0
        1 prints skorch's table of epochs.
    device : str, default="cpu"
        Torch device.
    **kwargs
        Other skorch parameters, routed by prefix: ``module__``, ``optimizer__``,
        ``iterator_train__``, ``callbacks__<name>__``.
"""

_ATTRIBUTES = """
    classes_ : ndarray of shape (n_classes,)
        Action labels, sorted; the columns of the probabilities.
    n_features_in_ : int
        Channels per frame.
    feature_names_in_ : ndarray of shape (`n_features_in_`,)
        Channel names, when X was a DataFrame with string column names.
    target_indices_ : ndarray of int
        Positions of the forecast channels.
    normalizer_ : BodyWeightNormalizer or None
        The body-weight normalization of the wrenches (``body_mass``), or None.
    target_names_ : ndarray of str
        Names of the forecast channels (``x<i>`` without column names).
    scaler_ : sklearn.preprocessing.StandardScaler
        Standardization of the channels, fitted on the training frames.
    error_scale_ : ndarray of shape (n_targets,)
        The unit of every error that :meth:`evaluate`, the scorers and the reports give: each
        target's standard deviation over all the frames given to :meth:`fit` (the validation
        part included, no floor, in the units of X), whatever the network's own
        standardization, so that models fitted on the same frames compare. An error of target
        ``j`` times ``error_scale_[j]`` is in its units (rad, rad/s, N, N m):
        ``evaluate(X, y, per_target=True)["mae"] * error_scale_``.
    module_ : torch.nn.Module
        The trained network.
    history_ : skorch.History
        Per epoch: ``train_loss`` / ``valid_loss`` (total loss), ``train_action_loss`` (the
        cross-entropy), the motion loss named by its error (``train_motion_mae`` for
        ``motion_loss="l1"``, ``train_motion_mse`` for "mse", ``train_motion_huber``; see
        :meth:`motion_metric`), ``train_accuracy``, ``train_mae`` and their ``valid_`` twins,
        ``event_lr`` (learning rate) and ``dur`` (seconds).
    n_parameters_ : int
        Trainable parameters of the network.
    interrupted_ : bool
        Whether the last :meth:`fit` was interrupted (Ctrl-C): it then returns normally, with a
        warning, and the network keeps the best weights so far.
    validation_ : {"time", "recordings"}
        What the validation part of the last :meth:`fit` was (``validation``).
    frame_rate_ : float
        The frame rate (Hz) the model was trained at: ``frame_rate``, else that of the time
        index of X in :meth:`fit`, else 25 (a model saved without it reads as 25 Hz).
"""


_GMOE_AVERAGED = """the experts' weights
        (the gate keeps its raw weights: averaged, the gate of an early epoch lags behind, and
        its next-action accuracy on a new synthetic subject fell from 0.95 to 0.60)"""


def _every_kth(n, most):
    """Every k-th of ``n`` rows, k the smallest that keeps at most ``most`` of them."""
    return slice(None, None, max(1, -(-n // most)))


class GMoERegressorClassifier(ForecastNet):
    __doc__ = f"""Guided Mixture of Experts: forecast actions and motion together.

    From the last ``window`` frames the gate predicts, for every step of the horizon, the
    probabilities of the actions; one expert per action forecasts the target channels; the
    forecast is the mixture ``y = sum_i P(a_i | X) y_i`` (the paper's Eq. 8). The loss is
    ``b1 * L1 + b2 * L2`` (Eq. 9): the gate learns from both terms, each expert only from the
    motion term.

    The defaults keep the paper's structure and change what measurably forecasts better on real
    recordings, within one (``benchmarks/quality.py``) and on a session the model never saw
    (``benchmarks/generalization.py``): the experts forecast the change from the last frame
    (``residual``) on top of a shared linear path fitted in closed form (``linear_path``, strongly
    penalized and refitted on every frame), with a window of 3 frames, a floor under each
    channel's standardization scale (``scale_floor``), the absolute error as motion loss, a
    learning rate of 1e-4 for the experts (1e-3 for the gate), a moving average of the
    experts' weights (``ema_decay``) and early stopping on the validation MAE; with several
    recordings, the validation holds out a whole one (``validation``).
    :data:`PAPER_GMOE` holds the paper's network and training exactly:
    ``GMoERegressorClassifier(**PAPER_GMOE)`` has 2.21 M trainable parameters with the paper's
    144 channels, 4 actions and 78 targets (the default ``targets=None``).

    Parameters
    ----------{_COMMON_PARAMETERS.format(window=3, scale_floor=0.1)}    experts_per_action : int, default=1
        Experts per action; the gate splits each action's probability among its experts.
    gate_hidden : tuple of int, default=(1024, 512)
        Units of the gate's dense layers (each ReLU, BatchNorm, Dropout).
    expert_hidden : int, default=78
        LSTM units of each expert (its last state goes through BatchNorm and a dense layer).
    dropout : float, default=0.4
        Dropout rate of the gate.
    gate : "network", "forest" or classifier, default="forest"
        The action model, which gives the experts their weights. "network": the gate network
        of the paper (``gate_hidden``, ``dropout``, ``linear_gate``, ``gate_lr``), trained with
        the experts. "forest": extra trees (:data:`FOREST_TREES` trees, at least
        :data:`FOREST_LEAF` windows a leaf, seeded by ``random_state``) on each channel's
        summary over the last ``gate_window`` frames and over the last :data:`FOREST_RECENT`
        of them (:class:`~sklearn_gmoe.preprocessing.WindowSummary`; :data:`FOREST_WINDOW`
        frames where ``gate_window`` is None). A scikit-learn classifier with ``predict_proba``
        (``KNeighborsClassifier(15)``, ``ExtraTreesClassifier()``, a Pipeline, e.g. with
        :class:`~sklearn_gmoe.preprocessing.WindowSummary`): a clone of it is fitted, before
        the network trains, on the training windows (the last ``gate_window`` frames as
        ``gate_standardize`` gives them, flattened frame by frame, oldest first) and the
        action at every horizon step, as one multi-output fit where the classifier supports
        it, else through :class:`~sklearn.multioutput.MultiOutputClassifier`; at most
        :data:`GATE_WINDOWS` windows (every k-th). Its probabilities (floored at 1e-7,
        columns in ``classes_`` order even where its training windows lack an action), each
        action's split evenly among its ``experts_per_action`` experts, are where the gate
        starts: the gate network's dense layers (``gate_hidden``, ``dropout``, ``gate_lr``;
        their last layer started at zero) add corrections to them as the network trains, and
        the result is the mixture's weights and what :meth:`predict_proba` and
        :meth:`predict_action_proba` return. The experts and the corrections train on
        out-of-fold probabilities, as prediction will see them: those of each recording's
        training windows from a classifier fitted without that recording (the recordings in
        :data:`GATE_FOLDS` groups; with a single recording, without each of as many folds of
        time blocks of the gate's window, taken in turn); the validation part's from the
        classifier fitted on all
        training windows, the one kept (``gate_classifier_``). Its parameters are reached as
        ``gate__<name>`` (``gate__n_neighbors`` in a grid search). A model file stores the
        classifier's parameters and training windows and fits it again when loaded (the same
        classifier for a deterministic one, or one with an int ``random_state``); the ONNX
        export refuses it. Online, a forest (alone or after a ``WindowSummary``) descends its
        trees in numpy (:class:`~sklearn_gmoe.steppers.FoldedForest`); any other classifier's
        ``predict_proba`` is called each frame. It costs more than the gate network: on two
        real people's six channels (``benchmarks/bench_online.py``, both adaptations, one
        thread of the 2-core development machine) a step of ``"forest"`` took 1.4 to 2.1 ms
        back to back and 2.7 to 4.9 ms paced at 25 Hz (the higher figures with other work on
        the machine), against 0.7 to 1.0 and 2.1 to 2.3 ms
        with ``"network"``.
    gate_window : int or None, default=None
        Frames a classifier ``gate`` reads; None: ``window`` (:data:`FOREST_WINDOW` for
        ``gate="forest"``). The network's input (and the
        frames the online predictor keeps) is then the longest of ``window``, the linear
        path's and this (``input_window_``). Ignored by ``gate="network"``. On real people, extra
        trees on the summaries of the last 25 frames told the next action better than on the
        last 3 raw frames (0.661 against 0.597).
    gate_standardize : {{"fit", "recording"}}, default="recording"
        What a classifier ``gate`` reads of each frame. "fit": the frame standardized by the
        fit's statistics, as the experts read it. "recording": standardized again by its own
        recording's statistics so far (:class:`~sklearn_gmoe.preprocessing.RunningStandardizer`,
        the fit's statistics weighing 250 frames at its start), so that a new wearer is
        calibrated as they start; batch predictions take each recording of
        ``groups`` from its first frame, and :class:`~sklearn_gmoe.online.OnlinePredictor` from
        its first frame or :meth:`~sklearn_gmoe.online.OnlinePredictor.reset`. Ignored by
        ``gate="network"``, which reads the frames as the experts do.
    residual : bool, default=True
        The experts forecast the change of each target channel from the last frame of the
        window; their output layers start at zero, so that before training the forecast is
        zero velocity (the last frame repeated). False: absolute forecasts, as in the paper.
        Needs the targets among the input channels.
    linear_path : {{"ridge"}} or None, default="ridge"
        A linear map of the window shared by all experts, which add action-specific
        corrections to it. "ridge": fitted in closed form on the training windows before the
        networks train, as a ridge regression of the change over the horizon on the window
        (target channels taken relative to the last frame, plus the last frame), with ``alpha``
        from ``alphas`` chosen by the MAE on the validation part (by generalized
        cross-validation without one); then kept fixed. Needs ``residual``. None: no linear
        path (the paper).
    alphas : tuple of float, default=(3e3, 1e4, 3e4, 1e5)
        Ridge penalties tried for the linear path, in the standardized units of the window.
        Weaker penalties (down to 1) won within a recording but lost on a new session, as did
        any choice made on one recording's time tail (``benchmarks/generalization.py``).
    linear_window : int or "auto", default="auto"
        Frames the linear path reads (the gate and the experts read ``window``); the network's
        input, the frames the online predictor keeps and the ONNX export takes are the longer
        of the two (``input_window_``). An int: that many. "auto": with validation by
        recordings (``validation_ == "recordings"``), ``window`` or a longer one of
        :data:`~sklearn_gmoe.estimator.LINEAR_WINDOWS`, by the error of the linear path leaving
        out each recording in turn (with the best of ``alphas``, which it then keeps), each
        longer window tried while it does better than the shorter; otherwise ``window``. On new
        synthetic subjects the longer windows forecast much better (a stride spans 25 frames),
        while on the 2022-04-19 log alone the time tail chose 10 frames, which forecast both its
        test seconds and the next session worse than 3: only held-out recordings choose it
        (``benchmarks/generalization.py``).
    linear_gate : {{"logistic"}} or None, default="logistic"
        A linear map of the window inside the gate, to which its dense layers add corrections
        (their last layer starts at zero). "logistic": fitted before the networks train, as a
        multinomial logistic regression of the action at each horizon step on the window, with
        the inverse penalty ``C`` of each step from ``Cs``, chosen by the cross-entropy on the
        validation part (the middle of ``Cs`` without one); then kept fixed (``gate_C_``). It
        is fitted on at most :data:`LOGISTIC_WINDOWS` windows of each part (every k-th).
        None: the gate's dense layers alone (the paper).
    Cs : tuple of float or "auto", default="auto"
        Inverse penalties tried for the gate's linear path, as ``C`` of
        :class:`~sklearn.linear_model.LogisticRegression`; a single one is used at every step.
        "auto": with validation by recordings (``validation_ == "recordings"``), 0.1 at every
        step; otherwise each step's choice of 0.01, 0.1 and 1. Leaving out each synthetic
        subject in turn, the cross-entropy chose 0.01 from the fifth step on, and the gate's
        dense layers, left to learn those steps, then told a new person's next action worse:
        0.884 over four held-out subjects, against 0.985 with 0.1 at every step (a random
        forest: 0.991). Within one real log the choice by step forecast the motion better (the
        2022-04-19 log: 1 s MAE 0.267 against 0.271; ``benchmarks/generalization.py``,
        ``benchmarks/quality.py``).
    mixture : {{"cooperative", "competitive"}}, default="cooperative"
        The motion loss ``L2``: the error of the mixture (the paper's), or each expert's own
        error weighted by its gate probability (see :class:`~sklearn_gmoe.network.GuidedLoss`).
    motion_loss : {{"mse", "l1", "huber"}}, default="l1"
        The error in ``L2``: squared (the paper's), absolute, or Huber (delta 1, standardized
        units). The absolute error forecast best on the real logs. ``history_`` records this
        loss as ``train_motion_mae`` (``"mse"``: ``train_motion_mse``, ``"huber"``:
        ``train_motion_huber``); ``evaluate`` reports Table I's ``mse`` whatever the training
        error.
    gate_lr : float or None, default=6e-4
        Initial learning rate of the gate's dense layers, which correct its logistic path; the
        experts learn at ``lr``, and the spreads, trained after them, at
        :data:`~sklearn_gmoe.uncertainty.SPREAD_LR`. Three times ``lr``: larger steps fit the
        training subjects' postures in the few epochs early stopping allows and classify a new
        subject worse (user guide, "The model and loss"). None: ``lr`` for all.
    uncertainty : bool, default=True
        The experts also forecast the spread of their forecast (a Laplace scale with
        ``motion_loss="l1"``, a Gaussian one otherwise: the distributions whose likelihood the
        motion loss maximizes). After training, the spreads are trained on the likelihood of
        the mixture, the forecast and the gate fixed (so that the forecast is that of
        ``uncertainty=False``), with early stopping on the validation likelihood, then
        calibrated on the validation part. ``predict(X, return_std=True)`` and
        :meth:`predict_interval` give them (user guide, "Forecast uncertainty"). False: the
        paper's network.
    refit : bool, default=True
        After training, fit the linear paths again on the training and the validation
        windows, with the penalties chosen on validation (as
        :class:`~sklearn.linear_model.RidgeCV` refits on all its data): the closed forms then
        use every frame ``fit`` is given. The network keeps the epoch early stopping chose,
        and the spreads their calibration (made before, on windows the paths had not seen).{_TRAINING_PARAMETERS.format(
        monitor="valid_mae", tol=1e-4, lr=2e-4, ema_decay=0.98, averaged=_GMOE_AVERAGED,
        batch_size=128, epoch_windows=20000,
        spread_windows=" (the spreads train on one such draw)")}
    Attributes
    ----------{_ATTRIBUTES}    linear_alpha_ : float or None
        Ridge penalty chosen for the linear path (None without one).
    linear_window_ : int
        Frames the linear path reads (``linear_window``, "auto" resolved).
    gate_C_ : ndarray of shape (horizon,) or None
        Inverse penalty chosen for the gate's linear path at each horizon step (None without
        one).
    gate_classifier_ : classifier or None
        The fitted classifier ``gate`` (None with ``gate="network"``).
    gate_windows_, gate_actions_ : ndarray or None
        What ``gate_classifier_`` was fitted on: the flattened windows it reads (for
        ``gate="forest"``, their summaries) and their action codes (indices in ``classes_``)
        at each horizon step (None with ``gate="network"``).
    std_scale_ : ndarray of shape (horizon,) or None
        With ``uncertainty``: the factor of the mixture's standard deviation at each horizon
        step that makes it the root mean square of the standardized errors on the validation
        part (1 without one); None without ``uncertainty``.
    spread_history_ : ndarray or None
        With ``uncertainty``: the mean negative log-likelihood of the mixture on the validation
        windows (the training windows without them) after each epoch of the spreads' training.
    interval_quantiles_ : ndarray of shape (101, horizon) or None
        With ``uncertainty``: quantiles (at levels 0, 0.01, ... 1) of the absolute errors on the
        validation part in units of the calibrated standard deviation, from which
        :meth:`predict_interval` takes its half-widths (a normal distribution's without a
        validation part); None without ``uncertainty``.

    See Also
    --------
    LSTMRegressorClassifier : The paper's comparison model.
    PAPER_GMOE : The paper's network and training.
    sklearn_gmoe.online.OnlinePredictor : Frame-by-frame prediction.

    Notes
    -----
    Darvish, Ivaldi and Pucci, "Simultaneous Action Recognition and Human Whole-Body Motion and
    Dynamics Prediction from Wearable Sensors", IEEE-RAS Humanoids 2022.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=60.0, random_state=1)
    >>> est = GMoERegressorClassifier(horizon=10, targets=["l_shoe_fz", "r_shoe_fz"],
    ...                               max_epochs=2, random_state=0).fit(X, y)
    >>> est.predict(X).shape
    (1500, 10, 2)
    >>> est.predict_proba(X).shape
    (1500, 4)
    >>> list(est.classes_)
    ['none', 'rotating', 'standing', 'walking']

    A classifier as the action model, reading the summaries of the last 10 frames:

    >>> from sklearn.ensemble import ExtraTreesClassifier
    >>> from sklearn.pipeline import make_pipeline
    >>> from sklearn_gmoe.preprocessing import WindowSummary
    >>> gate = make_pipeline(WindowSummary(X.shape[1]), ExtraTreesClassifier(20, random_state=0))
    >>> est = GMoERegressorClassifier(horizon=10, targets=["l_shoe_fz", "r_shoe_fz"], gate=gate,
    ...                               gate_window=10, max_epochs=2, random_state=0).fit(X, y)
    >>> est.predict_proba(X).shape, est.input_window_
    ((1500, 4), 10)
    """

    _parameter_constraints = {
        **ForecastNet._parameter_constraints,
        "gate": "no_validation",  # _check_params, in words of its own
        "gate_window": [Interval(numbers.Integral, 1, None, closed="left"), None],
        "gate_standardize": [StrOptions({"fit", "recording"})],
        "experts_per_action": [Interval(numbers.Integral, 1, None, closed="left")],
        "gate_hidden": [tuple, list],
        "expert_hidden": [Interval(numbers.Integral, 1, None, closed="left")],
        "dropout": [Interval(numbers.Real, 0, 1, closed="left")],
        "residual": ["boolean"],
        "linear_path": [StrOptions({"ridge"}), None],
        "alphas": [tuple, list],
        "linear_window": [Interval(numbers.Integral, 1, None, closed="left"), StrOptions({"auto"})],
        "linear_gate": [StrOptions({"logistic"}), None],
        "Cs": [tuple, list, StrOptions({"auto"})],
        "mixture": [StrOptions({"cooperative", "competitive"})],
        "motion_loss": [StrOptions({"mse", "l1", "huber"})],
        "gate_lr": [Interval(numbers.Real, 0, None, closed="neither"), None],
        "uncertainty": ["boolean"],
        "refit": ["boolean"],
    }

    NOT_AVERAGED = ("gate",)  # ema_decay averages the experts, not the gate

    def __init__(
        self,
        window=3,
        horizon=25,
        targets=None,
        classes=None,
        body_mass=None,
        b1=1.0,
        b2=0.2,
        experts_per_action=1,
        gate_hidden=(1024, 512),
        expert_hidden=78,
        dropout=0.4,
        gate="forest",
        gate_window=None,
        gate_standardize="recording",
        residual=True,
        linear_path="ridge",
        alphas=(3e3, 1e4, 3e4, 1e5),
        linear_window="auto",
        linear_gate="logistic",
        Cs="auto",
        mixture="cooperative",
        motion_loss="l1",
        gate_lr=6e-4,
        uncertainty=True,
        scale_floor=0.1,
        refit=True,
        l1=0.0,
        l2=0.0,
        validation_fraction=0.2,
        validation="auto",
        patience=5,
        monitor="valid_mae",
        tol=1e-4,
        ema_decay=0.98,
        random_state=None,
        frame_rate=None,
        *,
        optimizer=torch.optim.Adam,
        lr=2e-4,
        max_epochs=40,
        batch_size=128,
        epoch_windows=20000,
        callbacks=None,
        verbose=0,
        device="cpu",
        **kwargs,
    ):
        kwargs.setdefault("module", GMoENetwork)
        super().__init__(
            optimizer=optimizer,
            lr=lr,
            max_epochs=max_epochs,
            batch_size=batch_size,
            callbacks=callbacks,
            verbose=verbose,
            device=device,
            **kwargs,
        )
        self.window = window
        self.horizon = horizon
        self.targets = targets
        self.classes = classes
        self.body_mass = body_mass
        self.b1 = b1
        self.b2 = b2
        self.experts_per_action = experts_per_action
        self.gate_hidden = gate_hidden
        self.expert_hidden = expert_hidden
        self.dropout = dropout
        self.gate = gate
        self.gate_window = gate_window
        self.gate_standardize = gate_standardize
        self.residual = residual
        self.linear_path = linear_path
        self.alphas = alphas
        self.linear_window = linear_window
        self.linear_gate = linear_gate
        self.Cs = Cs
        self.mixture = mixture
        self.motion_loss = motion_loss
        self.gate_lr = gate_lr
        self.uncertainty = uncertainty
        self.scale_floor = scale_floor
        self.refit = refit
        self.l1 = l1
        self.l2 = l2
        self.validation_fraction = validation_fraction
        self.validation = validation
        self.patience = patience
        self.monitor = monitor
        self.tol = tol
        self.ema_decay = ema_decay
        self.random_state = random_state
        self.frame_rate = frame_rate
        self.epoch_windows = epoch_windows

    def _check_params(self):
        super()._check_params()
        named = isinstance(self.gate, str) and self.gate in ("network", "forest")
        if not named and (isinstance(self.gate, str) or not hasattr(self.gate, "predict_proba")):
            what = (f"{self.gate!r}" if isinstance(self.gate, str)
                    else f"{type(self.gate).__name__}, which has no predict_proba")
            raise ValueError(
                f"gate must be \"network\" (the gate network), \"forest\" (extra trees on the "
                f"window's summaries) or a scikit-learn classifier with predict_proba "
                f"(KNeighborsClassifier(15), ExtraTreesClassifier(), a Pipeline ending in one); "
                f"got {what}.")
        if self.linear_path is not None and not self.residual:
            raise ValueError(
                f"linear_path={self.linear_path!r} forecasts the change from the last frame: it "
                f"needs residual=True."
            )

    def _spread(self):
        """The distribution of the experts' forecasts: the one the motion loss fits, or None."""
        if not self.uncertainty:
            return None
        return "laplace" if self.motion_loss == "l1" else "gaussian"

    def _network_params(self):
        return {
            "spread": self._spread(),
            "gate_hidden": tuple(self.gate_hidden),
            "expert_hidden": self.expert_hidden,
            "experts_per_action": self.experts_per_action,
            "dropout": self.dropout,
            "target_indices": tuple(int(i) for i in self.target_indices_),
            "residual": bool(self.residual),
            "linear": self.linear_path is not None,
            "linear_gate": self.linear_gate is not None,
            "linear_window": self._linear_window(),
            "classifier_gate": self._classifier_gate(),
        }

    def _classifier_gate(self):
        """Whether the action model is a classifier (``gate``) rather than the gate network."""
        return not (isinstance(self.gate, str) and self.gate == "network")

    def _gate_window(self):
        if self.gate_window is not None:
            return self.gate_window
        return FOREST_WINDOW if isinstance(self.gate, str) and self.gate == "forest" else self.window

    def _gate_prototype(self):
        """The classifier a classifier gate fits clones of: ``gate``, or for ``"forest"`` the
        extra trees on the window's summaries (see the parameter)."""
        if not (isinstance(self.gate, str) and self.gate == "forest"):
            return self.gate
        seed = self.random_state if isinstance(self.random_state, numbers.Integral) else None
        return ExtraTreesClassifier(FOREST_TREES, min_samples_leaf=FOREST_LEAF, random_state=seed)

    def set_params(self, **params):
        """Set parameters; ``gate__<name>`` sets those of a classifier ``gate`` (skorch would
        keep them as parameters of a component of its own)."""
        nested = {key: params.pop(key) for key in list(params) if key.startswith("gate__")}
        super().set_params(**params)
        if nested:
            if not hasattr(self.gate, "set_params"):
                raise ValueError(f"{sorted(nested)} set parameters of a classifier gate, but "
                                 f"gate={self.gate!r}.")
            self.gate.set_params(**{key[len("gate__") :]: value for key, value in nested.items()})
        return self

    def _linear_window(self):
        """``linear_window_``; ``window`` before a fit (and for model files saved before it)."""
        return getattr(self, "linear_window_", self.window)

    def _input_window(self):
        return input_window(self.window, self._linear_window() if self.linear_path is not None else None,
                            self._gate_window() if self._classifier_gate() else None)

    def _network_window(self):
        return input_window(self.window, self._linear_window() if self.linear_path is not None else None)

    # ------------------------------------------------------------------ classifier gate
    def _gate_features(self, Xs, frames, starts):
        """What a classifier gate reads of the windows of ``frames`` (rows of ``Xs``, the
        frames it reads; ``starts``: the first row of each frame's recording, the padding):
        :meth:`_window_features`, :data:`PREDICT_CHUNK` windows at a time (the rows of every
        window at once would be ``gate_window`` integers a frame)."""
        offsets = np.arange(1 - self._gate_window(), 1)
        parts = []
        for start in range(0, max(len(frames), 1), PREDICT_CHUNK):  # no frames: one empty part
            part = frames[start : start + PREDICT_CHUNK]
            parts.append(self._window_features(Xs[np.maximum(part[:, None] + offsets,
                                                              starts[part, None])]))
        return np.concatenate(parts)

    def _window_features(self, windows):
        """A classifier gate's features of ``windows`` ``(n, frames, channels)``, of which it
        reads the last ``gate_window`` frames: flattened frame by frame, oldest first, or for
        ``gate="forest"`` their summaries (:class:`~sklearn_gmoe.preprocessing.WindowSummary`)."""
        windows = windows[:, -self._gate_window() :, : self.n_features_in_]
        summary = self._gate_summary()
        if summary is not None:
            return summary.summarize(windows).astype(np.float32)
        return windows.reshape(len(windows), -1)

    def _gate_summary(self):
        """The summary ``gate="forest"`` reads of its windows; None for another gate, which
        reads them flattened."""
        if isinstance(self.gate, str) and self.gate == "forest":
            return WindowSummary(self.n_features_in_, recent=FOREST_RECENT)
        return None

    def _fit_gate_classifier(self, features, actions):
        """A clone of ``gate`` fitted on ``features`` and their ``actions`` ``(n, horizon)``:
        one multi-output fit where the classifier supports it."""
        classifier = clone(self._gate_prototype())
        if actions.shape[1] == 1:
            return classifier.fit(features, actions[:, 0])
        if not get_tags(classifier).target_tags.multi_output:
            classifier = MultiOutputClassifier(classifier)
        return classifier.fit(features, actions)

    def _gate_log_proba(self, classifier, features):
        """The action log-probabilities ``(n, horizon, n_classes)``, float32, of a fitted
        gate ``classifier`` on ``features``, columns in ``classes_`` order (an action its
        training windows lacked: the floor)."""
        proba, classes = classifier.predict_proba(features), classifier.classes_
        if not isinstance(proba, list):  # one horizon step
            proba, classes = [proba], [classes]
        out = np.zeros((len(features), self.horizon, len(self.classes_)))
        for step, (step_proba, step_classes) in enumerate(zip(proba, classes)):
            out[:, step, np.asarray(step_classes, dtype=np.int64)] = step_proba
        return np.log(np.maximum(out, _GATE_FLOOR)).astype(np.float32)

    def _gate_columns(self, classifier, Xs, frames, starts):
        """A classifier gate's log-probabilities of the windows of ``frames`` (see
        :meth:`_gate_features`), flattened ``(len(frames), horizon * n_classes)``,
        :data:`PREDICT_CHUNK` windows at a time."""
        out = np.empty((len(frames), self.horizon * len(self.classes_)), np.float32)
        for start in range(0, len(frames), PREDICT_CHUNK):
            part = frames[start : start + PREDICT_CHUNK]
            out[start : start + len(part)] = self._gate_log_proba(
                classifier, self._gate_features(Xs, part, starts)).reshape(len(part), -1)
        return out

    def _gate_out_of_fold(self, Xs, starts, actions, frames, folds, fitted, features, out):
        """Write into ``out`` the out-of-fold log-probabilities of the windows of ``frames``
        (see :meth:`_gate_features`): each fold's from a clone of ``gate`` fitted on the
        windows of the other folds among those ``fitted``, whose ``features`` are given, and
        their ``actions``."""
        among = np.cumsum(fitted) - 1  # the position of each fitted window in features
        for fold in np.unique(folds):
            held = np.flatnonzero(folds == fold)
            train = fitted.copy()
            train[held] = False
            classifier = self._fit_gate_classifier(features[among[train]], actions[frames[train]])
            out[frames[held]] = self._gate_columns(classifier, Xs, frames[held], starts)

    def _gate_frames(self, Xs, groups):
        """The frames a classifier gate reads: ``Xs``, or with ``gate_standardize="recording"``
        each recording of ``groups`` standardized by its running statistics (float32)."""
        if self.gate_standardize == "fit":
            return Xs
        return RunningStandardizer().transform(Xs, groups).astype(np.float32)

    def _fit_gate(self, Xs, actions, segments, train, recording):
        """With a classifier ``gate``: ``gate_classifier_`` fitted on (at most
        :data:`GATE_WINDOWS` of) the training windows, and its log-probabilities of each
        frame's window ``(n_frames, horizon * n_classes)``, which go to the network beside the
        window: out of fold for the training windows (see the parameter), the fitted
        classifier's for the others."""
        self.gate_classifier_ = self.gate_windows_ = self.gate_actions_ = None
        if not self._classifier_gate():
            return None
        Xs = self._gate_frames(Xs, recording)
        starts, _ = segment_starts(len(Xs), segments)
        frames = np.flatnonzero(train)
        fitted = np.zeros(len(frames), dtype=bool)
        fitted[_every_kth(len(frames), GATE_WINDOWS)] = True
        # at most GATE_FOLDS folds: of whole recordings, in order; with one, of time blocks of
        # the gate's window taken in turn (contiguous fifths would each leave whole actions out
        # where a recording performs its actions in blocks)
        recordings, folds = np.unique(recording[frames], return_inverse=True)
        if len(recordings) >= 2:
            folds = folds * min(GATE_FOLDS, len(recordings)) // len(recordings)
        else:  # at least two blocks a fold
            block = max(1, min(self._gate_window(), len(frames) // (2 * GATE_FOLDS)))
            folds = (np.arange(len(frames)) // block) % GATE_FOLDS
        self.gate_windows_ = self._gate_features(Xs, frames[fitted], starts)
        self.gate_actions_ = actions[frames[fitted]]
        inputs = np.zeros((len(Xs), self.horizon * len(self.classes_)), np.float32)
        self._gate_out_of_fold(Xs, starts, actions, frames, folds, fitted, self.gate_windows_, inputs)
        self.gate_classifier_ = self._fit_gate_classifier(self.gate_windows_, self.gate_actions_)
        others = np.flatnonzero(~train)
        inputs[others] = self._gate_columns(self.gate_classifier_, Xs, others, starts)
        return inputs

    def _gate_inputs(self, Xs, groups=None):
        if not self._classifier_gate():
            return Xs
        starts, _ = segment_starts(len(Xs), groups)
        columns = self._gate_columns(self.gate_classifier_, self._gate_frames(Xs, groups),
                                     np.arange(len(Xs)), starts)
        return np.concatenate([Xs, columns], axis=1)

    def _gate_window_log_proba(self, window, classifier=None):
        """The fitted classifier gate's action log-probabilities ``(1, horizon, n_classes)``
        of one ``window`` ``(1, frames, channels)`` of the frames it reads (the online
        predictor's; see :meth:`_gate_frames`), from ``gate_classifier_`` or the same
        ``classifier`` in another form (:class:`~sklearn_gmoe.steppers.FoldedForest`)."""
        classifier = self.gate_classifier_ if classifier is None else classifier
        features = self._window_features(window)
        proba = getattr(classifier, "mapped_proba", lambda *_: None)(features, len(self.classes_))
        if proba is not None and proba.shape[0] == self.horizon:  # FoldedForest: no loop
            return np.log(np.maximum(proba, _GATE_FLOOR)).astype(np.float32)[None]
        return self._gate_log_proba(classifier, features)

    def _choose_window(self, Xs, groups, validation):
        """``linear_window_``: ``linear_window``, or "auto" resolved (see the parameter); a
        choice by recordings also sets ``linear_alpha_``, the penalty of the chosen window."""
        self.linear_alpha_ = None
        self.linear_window_ = self.window if self.linear_window == "auto" else int(self.linear_window)
        if self.linear_window != "auto" or self.linear_path is None or self.validation_ != "recordings":
            return
        # Every candidate on the samples of the longest: the same forecasts, the same folds.
        candidates = sorted({self.window, *(w for w in LINEAR_WINDOWS if w > self.window)})
        past, future, complete = forecast_windows(len(Xs), groups, candidates[-1], self.horizon, None)
        windows = Xs[past[complete]].astype(np.float64)
        motion = Xs[future[complete]][:, :, self.target_indices_]
        folds = groups[complete] // 2  # the recording (groups also mark the validation part)
        if len(np.unique(folds)) < 2:
            return
        best = None  # (error, window, alpha), longer windows while they do better
        for w in candidates:
            errors = ridge_fold_errors(*self._ridge_samples(windows[:, -w:], motion), self.alphas, folds)
            if best is not None and errors.min() >= best[0]:
                break
            best = (errors.min(), w, float(self.alphas[int(np.argmin(errors))]))
        self.linear_window_, self.linear_alpha_ = best[1:]

    def _ridge_samples(self, windows, motion):
        """The linear path's regression: features of the ``windows`` (float64, as many frames
        as it reads) and the change of the target channels over the horizon from their last
        frame, ``(n, horizon * targets)``."""
        targets = self.target_indices_
        change = motion - windows[:, -1:, targets]
        return ridge_features(windows, targets), change.reshape(len(windows), -1)

    def _criterion_params(self):
        return {"mixture": self.mixture, "motion_loss": self.motion_loss}

    def _starts_from_forecast(self):
        return bool(self.residual)

    def get_params_for_optimizer(self, prefix, named_parameters):
        """Optimizer arguments, the gate's parameters in a group of their own at ``gate_lr``."""
        named = list(named_parameters)
        args, kwargs = super().get_params_for_optimizer(prefix, named)
        if prefix != "optimizer" or self.gate_lr is None:
            return args, kwargs
        gate = {id(param) for param in self.module_.gate.dense.parameters()}
        groups = []
        for group in args[0]:
            rest = [param for param in group["params"] if id(param) not in gate]
            if rest:
                groups.append({**group, "params": rest})
            mine = [param for param in group["params"] if id(param) in gate]
            if mine:
                groups.append({**group, "params": mine, "lr": self.gate_lr})
        return (groups,), kwargs

    def infer(self, x, **fit_params):
        """The network's output in the training and validation steps: without the spread (their
        loss does not use it); with the competitive loss, the experts' forecasts as well."""
        fit_params = {"return_spread": False, **fit_params}
        if self.mixture == "competitive":
            fit_params = {**fit_params, "return_experts": True}
        return super().infer(x, **fit_params)

    def _initialize_from_data(self, train, valid):
        """Fit the linear paths of the experts (a ridge regression of the change, in closed
        form) and of the gate (a logistic regression of the actions), and start the spreads."""
        self.gate_C_ = None
        by_recording = self.validation_ == "recordings" and valid is not None
        self._fit_linear_paths(train, valid, by_recording)
        initialize_spread(self.module_, train, self._spread(), self.target_indices_)

    def _fit_linear_paths(self, train, valid, by_recording=False, chosen=False):
        """The closed forms, their penalties chosen on ``valid``, or with ``by_recording`` by
        leaving out each recording of ``train`` and ``valid`` in turn (then fitted on the
        training windows only, so that early stopping still sees new windows); with ``chosen``,
        refitted on ``train`` with the penalties chosen before."""
        alphas, Cs, step_C = self.alphas, self.Cs, None
        if Cs == "auto":  # see the parameter
            Cs = _RECORDINGS_CS if by_recording else _TIME_CS
        if chosen:
            alphas, step_C = [self.linear_alpha_], self.gate_C_
        elif self.linear_alpha_ is not None:  # chosen with linear_window_
            alphas = [self.linear_alpha_]
        folds = None
        if by_recording:
            folds = np.concatenate([train.recordings, valid.recordings])
            fitted_on = np.arange(len(folds)) < len(train)
        if self.linear_gate is not None and not self._classifier_gate():
            kept = [None if d is None else _every_kth(len(d), LOGISTIC_WINDOWS) for d in (train, valid)]
            parts = [None if d is None else (d.windows[k, -self.window :].flatten(1), d.actions[k])
                     for d, k in zip((train, valid), kept)]
            if by_recording:  # C leaving out each recording; the fit on the training part
                both = tuple(torch.cat(pair) for pair in zip(*parts))
                folds_kept = np.concatenate([train.recordings[kept[0]], valid.recordings[kept[1]]])
                coef, intercept, self.gate_C_ = fit_logistic(
                    both, None, len(self.classes_), Cs, folds=folds_kept,
                    fit_mask=np.arange(len(folds_kept)) < len(parts[0][0]))
            else:
                coef, intercept, self.gate_C_ = fit_logistic(*parts, len(self.classes_), Cs,
                                                             step_C=step_C)
            # The experts of an action share its logit: their summed weight is its probability.
            shape = (self.horizon, len(self.classes_), 1, -1)
            self._freeze(self.module_.gate.linear,
                         coef.reshape(shape).expand(-1, -1, self.experts_per_action, -1).flatten(0, 2),
                         intercept.reshape(shape[:-1]).expand(-1, -1, self.experts_per_action).flatten())
        if self.linear_path is not None:
            targets = self.target_indices_

            def samples(dataset, part=slice(None)):  # the windows and motion the network trains on
                windows = dataset.windows[part].numpy()[:, -self._linear_window() :, : self.n_features_in_]
                return self._ridge_samples(windows.astype(np.float64), dataset.motion[part].numpy())

            if len(alphas) == 1:  # no choice: the fit on train, from its sums chunk by chunk
                sums = [ridge_sums(*samples(train, slice(start, start + PREDICT_CHUNK)))
                        for start in range(0, len(train), PREDICT_CHUNK)]
                coef, intercept = ridge_from_sums([sum(terms) for terms in zip(*sums)], alphas[0])
                self.linear_alpha_ = alphas[0]
            elif by_recording:
                features, change = (np.concatenate(pair) for pair in zip(samples(train), samples(valid)))
                coef, intercept, self.linear_alpha_ = fit_ridge(features, change, None, alphas,
                                                                folds=folds, fit_mask=fitted_on)
            else:
                coef, intercept, self.linear_alpha_ = fit_ridge(
                    *samples(train), None if valid is None else samples(valid), alphas
                )
            weight = fold_ridge_features(coef, self._linear_window(), self.n_features_in_, targets)
            self._freeze(self.module_.linear, torch.as_tensor(weight), torch.as_tensor(intercept))

    def _after_training(self, train, valid):
        """With ``uncertainty``, train the spreads, then calibrate them on ``valid``; with
        ``refit``, fit the linear paths again on the training and validation windows."""
        self.std_scale_ = self.interval_quantiles_ = self.spread_history_ = None
        if self.uncertainty:
            self.spread_history_ = fit_spread(
                self.module_, train, valid, spread=self._spread(), lr=SPREAD_LR,
                batch_size=SPREAD_BATCH, max_epochs=self.max_epochs, patience=self.patience,
                device=self.device, max_windows=self.epoch_windows)
            self.std_scale_, self.interval_quantiles_ = calibrate(self.module_, valid, self.device)
        if self.refit and valid is not None and len(valid):
            # every frame, with the penalties chosen on validation (the spreads calibrated before)
            both = WindowDataset(*(torch.cat([getattr(train, name), getattr(valid, name)])
                                   for name in ("windows", "actions", "motion")))
            self._fit_linear_paths(both, None, chosen=True)

    @staticmethod
    def _freeze(layer, weight, bias):
        """Set a linear layer to a fitted ``weight (out, in)`` and ``bias``, kept fixed."""
        with torch.no_grad():
            layer.weight.copy_(weight)
            layer.bias.copy_(bias)
        layer.requires_grad_(False)


#: The paper's GMoE network and training, as keyword arguments of
#: :class:`GMoERegressorClassifier`: ``GMoERegressorClassifier(**PAPER_GMOE)`` (with the default
#: ``targets=None``, the paper's 78) is the network of the paper's Table I (2,212,604 trainable parameters with 144 channels and
#: 4 actions): window 5, absolute forecasts by the experts, no linear path, the cooperative MSE
#: loss, Adam at 1e-3 decayed by 0.9 every 5 epochs, batch 32, early stopping on the validation
#: total loss (patience 5, improvements of 0.01). The paper's l1/l2 penalties of 1e-2 are left
#: at 0 as in the estimators' defaults (they forecast worse; ``l1=1e-2, l2=1e-2`` adds them).
PAPER_GMOE = {
    "gate": "network",
    "gate_standardize": "fit",
    "window": 5,
    "horizon": 25,
    "b1": 1.0,
    "b2": 0.2,
    "experts_per_action": 1,
    "gate_hidden": (1024, 512),
    "expert_hidden": 78,
    "dropout": 0.4,
    "residual": False,
    "linear_path": None,
    "linear_gate": None,
    "mixture": "cooperative",
    "motion_loss": "mse",
    "gate_lr": None,
    "uncertainty": False,
    "scale_floor": 0.0,
    "refit": False,
    "ema_decay": None,
    "validation_fraction": 0.2,
    "patience": 5,
    "monitor": "valid_loss",
    "tol": 0.01,
    "lr": 1e-3,
    "max_epochs": 40,
    "batch_size": 32,
    "epoch_windows": None,
}


class LSTMRegressorClassifier(ForecastNet):
    __doc__ = f"""The paper's comparison model: parallel LSTM stacks for actions and for motion.

    Same interface, loss and training as :class:`GMoERegressorClassifier`; the action stack and
    the motion stack share only the input (the paper's Fig. 1, top). The defaults are the paper's
    network: 5.35 M trainable parameters with 144 channels, 4 actions, 78 targets, window 5 and
    horizon 25.

    Parameters
    ----------{_COMMON_PARAMETERS.format(window=5, scale_floor=0.0)}    action_hidden : tuple of int, default=(512, 256, 128, 16)
        LSTM units of the action stack, each followed by BatchNorm.
    motion_hidden : tuple of int, default=(512, 256, 128, 64)
        LSTM units of the motion stack, each followed by BatchNorm.{_TRAINING_PARAMETERS.format(
        monitor="valid_loss", tol=0.01, lr=1e-3, ema_decay=None, averaged="the network's weights",
        batch_size=32, epoch_windows=None, spread_windows="")}
    Attributes
    ----------{_ATTRIBUTES}
    See Also
    --------
    GMoERegressorClassifier : The Guided Mixture of Experts.

    Examples
    --------
    >>> from sklearn_gmoe import LSTMRegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=60.0, random_state=1)
    >>> est = LSTMRegressorClassifier(horizon=10, targets=["l_shoe_fz"], action_hidden=(32, 16),
    ...                               motion_hidden=(32, 16), max_epochs=2, random_state=0)
    >>> est.fit(X, y).predict_action(X).shape
    (1500, 10)
    """

    _parameter_constraints = {
        **ForecastNet._parameter_constraints,
        "action_hidden": [tuple, list],
        "motion_hidden": [tuple, list],
    }

    def __init__(
        self,
        window=5,
        horizon=25,
        targets=None,
        classes=None,
        body_mass=None,
        b1=1.0,
        b2=0.2,
        action_hidden=(512, 256, 128, 16),
        motion_hidden=(512, 256, 128, 64),
        scale_floor=0.0,
        l1=0.0,
        l2=0.0,
        validation_fraction=0.2,
        validation="auto",
        patience=5,
        monitor="valid_loss",
        tol=0.01,
        ema_decay=None,
        random_state=None,
        frame_rate=None,
        *,
        optimizer=torch.optim.Adam,
        lr=1e-3,
        max_epochs=40,
        batch_size=32,
        epoch_windows=None,
        callbacks=None,
        verbose=0,
        device="cpu",
        **kwargs,
    ):
        kwargs.setdefault("module", LSTMNetwork)
        super().__init__(
            optimizer=optimizer,
            lr=lr,
            max_epochs=max_epochs,
            batch_size=batch_size,
            callbacks=callbacks,
            verbose=verbose,
            device=device,
            **kwargs,
        )
        self.window = window
        self.horizon = horizon
        self.targets = targets
        self.classes = classes
        self.body_mass = body_mass
        self.b1 = b1
        self.b2 = b2
        self.action_hidden = action_hidden
        self.motion_hidden = motion_hidden
        self.scale_floor = scale_floor
        self.l1 = l1
        self.l2 = l2
        self.validation_fraction = validation_fraction
        self.validation = validation
        self.patience = patience
        self.monitor = monitor
        self.tol = tol
        self.ema_decay = ema_decay
        self.random_state = random_state
        self.frame_rate = frame_rate
        self.epoch_windows = epoch_windows

    def _network_params(self):
        return {"action_hidden": tuple(self.action_hidden), "motion_hidden": tuple(self.motion_hidden)}
