"""Forecasts for people the model never saw: the 20 real people of HAPT.

The benchmark of issue 31 (item 1): how the default GMoE does on a new person, and on a seen
person's other session, next to simple references, on real recordings of 20 people
(``../shared/data/hapt/``, see its README: a waist IMU, six channels ``acc_x .. acc_z`` in g and
``gyro_x .. gyro_z`` in rad/s, 25 Hz, two sessions a person, three for person 10, per-frame
activity labels, ``None`` where unlabelled). The data are read where they lie; without them the
benchmark says so and exits 0. ``load_recording`` reads the paper's 144-channel logs only, so a
small loader for these files is here.

Settings (``--settings``):

- ``persons`` (leave persons out): the persons, in order, cut into ``--folds`` contiguous
  blocks; each block's sessions are scored with the models fitted on the other persons'
  sessions (``groups`` = session). One table, the mean over the folds.
- ``sessions`` (a seen person's other session): fitted on every person's first session, scored
  on their other sessions (the second; person 10's second and third).

Rows (``--models``, substrings of the names):

- ``GMoE (default)``: ``GMoERegressorClassifier(targets=[the six channels], horizon=25,
  random_state=seed)``, fitted with ``groups``; its own ``validation="auto"`` holds out the last
  training session (early stopping, penalties, linear window, interval calibration).
  Its gate is the default's (``gate="forest"`` on recording-standardized frames); ``--gate
  network`` (the gate network on the fit's standardization), ``extra-trees`` or
  ``nearest-neighbours`` puts another in its place (``GATES``; the estimator's ``gate``), and
  ``--params`` adds other parameters.
- ``zero velocity``: the last frame repeated.
- ``ridge on the change``: the package's closed form (``sklearn_gmoe.linear``: ``ridge_features``,
  ``ridge_fold_errors``, ``fit_ridge``; the default GMoE's linear path alone), forecasting the
  change from the last frame over the 25 steps; window and alpha by the error leaving each
  training person out in turn, then fitted on all the training persons.
- ``logistic regression``: the package's multinomial logistic regression of the action at every
  horizon step (``sklearn_gmoe.linear.fit_logistic``, the GMoE's linear gate alone); window and
  ``C`` (per step) chosen on the held-out training persons (below), then refitted on all.
- ``random forest``, ``extra trees`` (one multi-output forest for the 25 steps),
  ``k-nearest neighbours`` (multi-output, majority of the neighbours' future actions): window
  and one hyperparameter chosen by the mean accuracy over the 25 steps on the held-out training
  persons, then refitted on all.
- ``current action continues``: the current label over the horizon (an oracle: it reads the label
  of the frame it forecasts from, which no model sees).
- ``N-HiTS``, ``TiDE``, ``DLinear``: darts' forecasters (skipped where ``darts`` is not
  importable: an optional benchmark dependency, not the package's), on the standardized
  channels, forecasting the 25 steps from the last 10 (N-HiTS) or 25 frames (TiDE, DLinear; a
  session's first frames padded with its first, as the GMoE pads them), as issue 31's
  hidden-people comparison ran them; darts' default architectures, batches of 256, at most 20
  epochs, stopped after 3 without a better loss on the validation series (the classifiers'
  held-out training persons, not trained on) and the best epoch's weights kept; every test
  frame forecast by ``historical_forecasts`` without retraining. Install it beside the package
  in an environment of its own, with the scikit-learn you have pinned, so that pip takes a
  darts release that accepts it (measured with darts 0.39.0)::

      python -m venv --system-site-packages ../venv-darts
      ../venv-darts/bin/python -m pip install -c constraints.txt "u8darts[torch]" "scikit-learn==$(
          python -c 'import sklearn; print(sklearn.__version__)')"
      OMP_NUM_THREADS=1 ../venv-darts/bin/python benchmarks/people.py --models N-HiTS,TiDE,DLinear

Choices of the references never see the test persons: the classifiers' held-out part is the
last ``max(1, round(0.2 * n))`` of the ``n`` training persons (in ``sessions``, their first
session); the ridge leaves each training person out. The references train on every
``STRIDE``-th usable training frame (0.2 s apart: neighbouring frames at 25 Hz are near
duplicates, and the forests and neighbours would cost 5 times more) and see every channel
standardized by a ``StandardScaler`` over all the training frames.

Columns (every model scored on the same test frames: each frame of a test session with
``LONGEST`` = 15 frames of history and its whole 25-frame horizon in the session; a longer
window, the ridge's, the GMoE's linear path's or darts', is padded at a session's start with its
first frame, as the GMoE pads it):

- ``acc``: next-action (t+1) accuracy over all these frames (``None`` is a class, as for the
  GMoE); ``acc lab``: over the frames whose action at t+1 is labelled (not ``None``);
- ``bal acc``: ``balanced_accuracy_score`` at t+1 over the labelled frames (an action the
  training persons lack counts, always missed);
- ``antic``: anticipation, the accuracy at t+k over the forecasts whose true action at t+k differs
  from the one at t, the mean over k = 1 .. 25 (0 for "current action continues"): the recall
  of the changes;
- ``prec``: the precision of the changes, the accuracy at t+k over the forecasts whose predicted
  action at t+k differs from the true one at t, the mean over the steps with such forecasts;
  ``F1``: the mean over k of each step's harmonic mean of ``antic`` and ``prec`` (0 at a step
  without predicted changes). ``antic`` alone counts only the frames where the action does
  change: a model that often predicts an action other than the current one, right or wrong,
  gains on it; ``prec`` counts those errors;
- ``1 s MAE``: the motion's mean absolute error over the 25 steps and the six channels, and
  ``>zv``: how many of the 25 steps are worse than zero velocity. UNIT: each channel's standard
  deviation over all the frames given to the GMoE's ``fit`` (its ``error_scale_``; the
  references' scaler is the same);
- ``ad90``: coverage of the adapted 90 % intervals (``sklearn_gmoe.adaptation.backtest`` with
  ``AdaptiveIntervals(coverage=0.9)``, as ``OnlinePredictor(adapt=True)`` gives them frame by
  frame), over the forecasts made 10 s or more into each test session with their horizon in it;
- ``fit s``: wall time of the fit (with the references, their choice too), mean over folds.

Run: ``OMP_NUM_THREADS=1 python benchmarks/people.py`` runs everything at full size: 20 persons,
5 folds, the GMoE to its own early stopping (up to 40 epochs). Each GMoE epoch trains on at most
20,000 windows (``epoch_windows``). On the 2-core machine, the GMoE's fit on 16 persons (290,000
frames) took 7 to 10 minutes a fold, about 45 minutes for the GMoE's rows of both settings
(``--models GMoE``); the classifiers' choices and fits about 12 minutes a fold and 7 minutes
for ``sessions``; darts' three forecasters 11 to 15 minutes a fold and 8 minutes for
``sessions``: everything at full size takes about 4 hours (one setting at a time, or
``--models``, on both cores).
Bounds: ``--persons N`` (the first N persons), ``--folds K``, ``--max-epochs E``, ``--settings``,
``--models``, ``--seed``; ``--csv PATH`` saves the rows.

A small configuration: ``OMP_NUM_THREADS=1 python benchmarks/people.py --persons 4 --folds 2
--max-epochs 2`` (two folds of 2 persons; ``sessions``: 4 first sessions, 4 second ones), every
row, took about 20 minutes on the shared 2-core machine, and darts' rows 4 minutes more.
"""

import argparse
import glob
import importlib.util
import json
import os
import re
import shutil
import sys
import tempfile
import time
import warnings

import numpy as np
import pandas as pd
import torch
from scipy.stats import mode
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.metrics import balanced_accuracy_score
from sklearn.neighbors import KNeighborsClassifier, NearestNeighbors
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import generalization  # noqa: E402  (benchmarks/generalization.py: scores, burn-in, adaptation)
import quality  # noqa: E402  (benchmarks/quality.py: the references' grids)

from sklearn_gmoe import GMoERegressorClassifier  # noqa: E402
from sklearn_gmoe.datasets import stack_recordings  # noqa: E402
from sklearn_gmoe.preprocessing import WindowSummary, segment_starts  # noqa: E402
from sklearn_gmoe.linear import fit_logistic, fit_ridge, ridge_features, ridge_fold_errors  # noqa: E402
from sklearn_gmoe.metrics import action_codes  # noqa: E402

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data", "hapt")
CHANNELS = ["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z"]
UNLABELLED = "None"
HORIZON = quality.HORIZON  # 25 frames, 1 s
BURN_IN = generalization.BURN_IN  # 10 s at 25 Hz
RIDGE_WINDOWS = (1, 3, 5, 10, 15, 25)
PARAMS = {}  # --params: other parameters of the GMoE's row

#: --gate: a scikit-learn classifier as the GMoE's gate (its parameters, by the seed).
GATES = {
    # the paper's gate network, reading the frames as the experts do
    "network": lambda seed: {"gate": "network", "gate_standardize": "fit"},
    # extra trees on each channel's mean, std, min, max and last value over 25 frames (1 s)
    "extra-trees": lambda seed: {"gate_window": 25, "gate_standardize": "fit", "gate": make_pipeline(
        WindowSummary(len(CHANNELS)), ExtraTreesClassifier(min_samples_leaf=5, random_state=seed))},
    "nearest-neighbours": lambda seed: {"gate_window": 3, "gate": KNeighborsClassifier(15),
                                        "gate_standardize": "fit"},
}
CLASSIFIER_WINDOWS = (1, 3, 10)
# every model forecasts from the same frames: those with this many frames of history in their
# session (0.6 s); a longer window is padded with the session's first frame
LONGEST = 15
STRIDE = 5  # the references train on every 5th frame (0.2 s apart)
HELD_SHARE = 0.2  # the share of the training persons the classifiers' choices hold out
SETTINGS = ("persons", "sessions")
COLUMNS = ("acc", "acc_lab", "bal_acc", "antic", "prec", "f1", "mae", "zv", "ad90", "fit_s")


def load_sessions(directory, persons=None):
    """``[(person, session, X, labels)]`` of the ``hapt_userUU_expEE.txt.gz`` files of the
    first ``persons`` persons (all by default), in order; X the six channels with the time (s)
    as the index, labels strings (``"None"`` kept: a class, as for the GMoE)."""
    found = []
    for path in sorted(glob.glob(os.path.join(directory, "hapt_user*_exp*.txt.gz"))):
        person, session = map(int, re.search(r"user(\d+)_exp(\d+)", os.path.basename(path)).groups())
        found.append((person, session, path))
    kept = sorted({p for p, _, _ in found})[:persons]
    out = []
    for person, session, path in found:
        if person in kept:
            frame = pd.read_csv(path, sep=" ", index_col="time", keep_default_na=False)
            out.append((person, session, frame[CHANNELS].astype(np.float64), frame["label"].to_numpy(str)))
    return out


class Stack:
    """Sessions stacked in order, standardized, with the frames models forecast from.

    Like ``generalization.Stack`` (whose targets are the paper's 78 channels): a training stack
    fits the scaler on all its frames (those the GMoE's ``fit`` gets, the unit of its
    ``error_scale_``); a test stack takes the training stack's scaler and actions. ``frames``
    are those with ``LONGEST`` frames of history and the horizon in their session.
    """

    def __init__(self, sessions, scaler=None, classes=None):
        # each session's time index kept: the estimators read 25 Hz from it
        self.X, labels, self.groups = stack_recordings([(X, y) for _, _, X, y in sessions])
        self.labels = labels.to_numpy()
        lengths = [len(X) for _, _, X, _ in sessions]
        self.persons = np.repeat([p for p, *_ in sessions], lengths)
        self.sessions = np.repeat([e for _, e, *_ in sessions], lengths)  # HAPT's numbers
        values = self.X.to_numpy()
        self.scaler = scaler or StandardScaler().fit(values)
        self.Z = self.scaler.transform(values)
        self.classes = np.unique(self.labels) if classes is None else classes
        self.codes = action_codes(self.classes, self.labels)
        first, stop = segment_starts(len(values), self.groups)  # of each frame's session
        position, left = np.arange(len(values)) - first, stop - np.arange(len(values))
        self.frames = np.flatnonzero((position >= LONGEST - 1) & (left > HORIZON))
        self.first = first

    def samples(self, window, frames=None):
        """Windows of ``window`` frames, the last frame, the 25 future frames and actions and
        the current action of ``frames`` (by default every usable frame), standardized; a
        window longer than a frame's history padded with its session's first frame."""
        t = self.frames if frames is None else frames
        windows = self.Z[np.maximum(t[:, None] + np.arange(1 - window, 1), self.first[t, None])]
        future = t[:, None] + np.arange(1, HORIZON + 1)
        return {"windows": windows, "flat": windows.reshape(len(t), -1), "last": self.Z[t],
                "motion": self.Z[future], "actions": self.codes[future], "current": self.codes[t]}


def row_scores(test, motion=None, actions=None, ad90=None, fit_s=0.0):
    """The columns of one row; ``generalization.scores`` gives the MAE per step, the next-action
    accuracy over all frames and the anticipation."""
    base = generalization.scores(test, motion, actions)
    out = {"mae": base["mae"], "acc": base["accuracy"], "antic": base["anticipation"],
           "ad90": ad90, "fit_s": fit_s, "acc_lab": None, "bal_acc": None, "prec": None, "f1": None}
    if actions is not None:
        out["prec"], out["f1"] = change_precision(test, actions)
        labelled = test["labelled"]
        truth, guess = test["actions"][labelled, 0], actions[labelled, 0]
        out["acc_lab"] = float(np.mean(truth == guess))
        with warnings.catch_warnings():  # a predicted action the test frames lack
            warnings.simplefilter("ignore")
            out["bal_acc"] = float(balanced_accuracy_score(truth, guess))
    return out


def change_precision(test, actions):
    """The ``prec`` and ``F1`` columns of ``actions`` (n, horizon): the accuracy over the
    forecasts of another action than the true current one, and the harmonic mean of that and
    the accuracy over the true changes, each the mean over the steps (see the columns)."""
    truth, current = test["actions"], test["current"][:, None]
    right, changed, predicted = actions == truth, truth != current, actions != current
    precision, f1 = [], []
    for k in range(truth.shape[1]):
        p = right[predicted[:, k], k].mean() if predicted[:, k].any() else None
        r = right[changed[:, k], k].mean() if changed[:, k].any() else None
        if p is not None:
            precision.append(p)
        if r is not None:
            f1.append(0.0 if p is None or p + r == 0 else 2 * p * r / (p + r))
    return (float(np.mean(precision)) if precision else None), (float(np.mean(f1)) if f1 else None)


def choice_units(train, frames):
    """What the references' choices leave out, per sample of ``frames``: the training persons,
    or the sessions where there is one training person; and their name."""
    if len(np.unique(train.persons)) > 1:
        return train.persons[frames], "person"
    return train.sessions[frames], "session"


def held_units(units):
    """The units (persons or sessions) that the choices hold out: the last ``HELD_SHARE`` of
    them, at least one."""
    kept = np.unique(units)
    return kept[-max(1, round(HELD_SHARE * len(kept))):]


def held_out(train):
    """The training samples of the classifiers' choices (every ``STRIDE``-th usable frame), which
    of them are held out (the last training persons, or the last session of the one training
    person) and a note naming those."""
    frames = train.frames[::STRIDE]
    units, name = choice_units(train, frames)
    held = held_units(units)
    return frames, np.isin(units, held), f"chosen on {name}(s) {', '.join(map(str, held))}"


def gmoe_row(train, test_stack, test, seed, max_epochs):
    est = GMoERegressorClassifier(targets=CHANNELS, horizon=HORIZON, random_state=seed,
                                  **({"max_epochs": max_epochs} if max_epochs else {}), **PARAMS)
    tic = time.perf_counter()
    est.fit(train.X, train.labels, groups=train.groups)
    fit_s = time.perf_counter() - tic
    if not np.allclose(est.error_scale_, train.scaler.scale_):  # the frames given to fit are not the stack
        print("note: the GMoE reports its errors in another unit than this table")
    t = test_stack.frames
    mean, scale = train.scaler.mean_, train.scaler.scale_
    motion = (est.predict(test_stack.X, test_stack.groups)[t] - mean) / scale
    proba = est.predict_action_proba(test_stack.X, test_stack.groups)[t]
    actions = action_codes(train.classes, est.classes_[proba.argmax(-1)])
    ad90 = None
    if generalization.ADAPTATION:  # as OnlinePredictor(adapt=True): the intervals adapt, not the forecast
        from sklearn_gmoe.adaptation import AdaptiveIntervals, backtest
        result = backtest(est, test_stack.X, test_stack.groups, adapter=AdaptiveIntervals(coverage=0.9))
        covered = result.coverage(BURN_IN)  # NaN: a session shorter than the burn-in
        ad90 = None if np.isnan(covered).all() else float(np.nanmean(covered))
    note = (f"{len(est.history_)} epochs ({np.mean(est.history_[:, 'dur']):.0f} s each), linear window "
            f"{est.linear_window_}, alpha {est.linear_alpha_:g}")
    return row_scores(test, motion, actions, ad90, fit_s), note


def ridge_row(train, test_stack, test):
    """Ridge on the change: window and alpha leaving each training person out (the package's
    closed form, as the GMoE's linear path chooses its own leaving each recording out)."""
    tic = time.perf_counter()
    frames = train.frames[::STRIDE]
    units, name = choice_units(train, frames)
    best = None
    for window in RIDGE_WINDOWS:
        s = train.samples(window, frames)
        features = ridge_features(s["windows"], np.arange(len(CHANNELS)))
        change = (s["motion"] - s["last"][:, None]).reshape(len(frames), -1)
        errors = ridge_fold_errors(features, change, quality.ALPHAS, units)
        if best is None or errors.min() < best[0]:
            best = (errors.min(), window, quality.ALPHAS[int(np.argmin(errors))], features, change)
    _, window, alpha, features, change = best
    coef, intercept, _ = fit_ridge(features, change, None, [alpha], folds=units)  # one alpha: fit on all
    s = test_stack.samples(window)
    change = ridge_features(s["windows"], np.arange(len(CHANNELS))) @ coef.T + intercept
    motion = change.reshape(s["motion"].shape) + s["last"][:, None]
    return (row_scores(test, motion, fit_s=time.perf_counter() - tic),
            f"window {window}, alpha {alpha:g}; chosen leaving each training {name} out")


def logistic_row(train, test_stack, test):
    """The package's logistic regression per horizon step: window and each step's C on the
    held-out training persons (cross-entropy), refitted on all the training persons."""
    tic = time.perf_counter()
    frames, held, where = held_out(train)
    n_classes = len(train.classes)

    def tensors(s, rows=slice(None)):
        return torch.as_tensor(s["flat"][rows], dtype=torch.float32), torch.as_tensor(s["actions"][rows])

    best = None
    for window in CLASSIFIER_WINDOWS:
        s = train.samples(window, frames)
        coef, intercept, C = fit_logistic(tensors(s, ~held), tensors(s, held), n_classes, quality.CS)
        features, codes = tensors(s, held)
        with torch.no_grad():
            logits = (features @ coef.T + intercept).reshape(len(codes), HORIZON, n_classes)
            loss = float(torch.nn.functional.cross_entropy(logits.transpose(1, 2), codes))
        if best is None or loss < best[0]:
            best = (loss, window, C, s)
    _, window, C, s = best
    coef, intercept, _ = fit_logistic(tensors(s), None, n_classes, quality.CS, step_C=C)
    features = torch.as_tensor(test_stack.samples(window)["flat"], dtype=torch.float32)
    with torch.no_grad():
        logits = (features @ coef.T + intercept).reshape(len(features), HORIZON, n_classes)
    actions = logits.argmax(-1).numpy()
    Cs = "/".join(f"{c:g}" for c in np.unique(C))
    return (row_scores(test, actions=actions, fit_s=time.perf_counter() - tic),
            f"window {window}, C {Cs}; {where}")


def classifier_row(make, grid, train, test_stack, test, seed):
    """A multi-output classifier of the 25 future actions: window and ``grid`` (one parameter's
    values) by the held-out training persons' mean accuracy over the steps, refitted on all."""
    tic = time.perf_counter()
    frames, held, where = held_out(train)
    name, values = grid
    best = None
    for window in CLASSIFIER_WINDOWS:
        s = train.samples(window, frames)
        for value in values:
            model = make(**{name: value}, seed=seed).fit(s["flat"][~held], s["actions"][~held])
            accuracy = np.mean(model.predict(s["flat"][held]) == s["actions"][held])
            if best is None or accuracy > best[0]:
                best = (accuracy, window, value, s)
    _, window, value, s = best
    model = make(**{name: value}, seed=seed).fit(s["flat"], s["actions"])
    actions = model.predict(test_stack.samples(window)["flat"])
    return (row_scores(test, actions=actions, fit_s=time.perf_counter() - tic),
            f"window {window}, {name} {value}; {where}")


def knn_row(train, test_stack, test):
    """k-nearest neighbours on the standardized flattened window, the majority of the
    neighbours' 25 future actions: window and k on the held-out training persons (one
    neighbour search per window for every k), refitted on all."""
    tic = time.perf_counter()
    frames, held, where = held_out(train)
    ks = (5, 20, 50)
    best = None
    for window in CLASSIFIER_WINDOWS:
        s = train.samples(window, frames)
        nearest = NearestNeighbors(n_neighbors=max(ks)).fit(s["flat"][~held])
        neighbours = s["actions"][~held][nearest.kneighbors(s["flat"][held], return_distance=False)]
        for k in ks:
            guess = mode(neighbours[:, :k], axis=1, keepdims=False).mode  # ties: the lowest code, as sklearn
            accuracy = np.mean(guess == s["actions"][held])
            if best is None or accuracy > best[0]:
                best = (accuracy, window, k, s)
    _, window, k, s = best
    model = KNeighborsClassifier(n_neighbors=k).fit(s["flat"], s["actions"])
    actions = model.predict(test_stack.samples(window)["flat"])
    return (row_scores(test, actions=actions, fit_s=time.perf_counter() - tic),
            f"window {window}, k {k}; {where}")


def forest(kind):
    def make(min_samples_leaf, seed):
        # 50 trees and no leaf under 5 samples: a forest of the 25 steps' actions costs 5 times
        # one of the next action's, and full-depth trees were 4 times slower still
        return kind(n_estimators=50, min_samples_leaf=min_samples_leaf, random_state=seed, n_jobs=1)
    return make


#: darts forecasters (``--models N-HiTS`` etc.; skipped where darts is not installed): the
#: frames each reads, as the hidden-people comparison of issue 31 ran them, and their class.
DARTS = {"N-HiTS": (10, "NHiTSModel"), "TiDE": (25, "TiDEModel"), "DLinear": (25, "DLinearModel")}
DARTS_EPOCHS, DARTS_PATIENCE, DARTS_BATCH = 20, 3, 256


def _series(stack, pad=0):
    """darts ``TimeSeries`` of each session of ``stack``, standardized, each preceded by ``pad``
    copies of its first frame (as the GMoE pads a window at a session's start)."""
    from darts import TimeSeries

    first, _ = segment_starts(len(stack.Z), stack.groups)
    out = []
    for start in np.unique(first):
        values = stack.Z[first == start].astype(np.float32)
        out.append(TimeSeries.from_values(np.concatenate([np.repeat(values[:1], pad, 0), values])))
    return out


def darts_row(name, train, test_stack, test, seed):
    """A darts forecaster on the standardized channels: fitted on the training persons but the
    classifiers' held-out ones, which are its validation series (early stopping on their
    loss); then forecasting every test frame from its last frames (``historical_forecasts``
    without retraining)."""
    import logging

    import darts.models
    from pytorch_lightning.callbacks import EarlyStopping

    logging.getLogger("pytorch_lightning").setLevel(logging.ERROR)
    window, kind = DARTS[name]
    tic = time.perf_counter()
    units, unit = choice_units(train, np.arange(len(train.Z)))
    validation = held_units(units)  # the classifiers' held-out persons
    held = np.isin(units, validation)
    fit_part, valid_part = (_Part(train, ~held), _Part(train, held))
    work = tempfile.mkdtemp(prefix="people-darts-")
    model = getattr(darts.models, kind)(
        input_chunk_length=window, output_chunk_length=HORIZON, n_epochs=DARTS_EPOCHS,
        batch_size=DARTS_BATCH, random_state=seed, save_checkpoints=True, work_dir=work,
        model_name=name, force_reset=True,
        pl_trainer_kwargs={"accelerator": "cpu", "enable_progress_bar": False, "logger": False,
                           "enable_model_summary": False,
                           "callbacks": [EarlyStopping("val_loss", patience=DARTS_PATIENCE)]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(_series(fit_part), val_series=_series(valid_part), verbose=False)
        epochs = model.epochs_trained
        # the weights of the best validation loss, as the GMoE's early stopping keeps them
        model = type(model).load_from_checkpoint(name, work_dir=work, best=True)
        shutil.rmtree(work, ignore_errors=True)
        pad = max(0, window - LONGEST)  # test frames have LONGEST frames of history
        forecasts = model.historical_forecasts(
            _series(test_stack, pad), start=LONGEST + pad, start_format="position",
            forecast_horizon=HORIZON, stride=1, retrain=False, last_points_only=False, verbose=False)
    motion = np.stack([f.values() for session in forecasts for f in session])
    return (row_scores(test, motion, fit_s=time.perf_counter() - tic),
            f"{window} frames, {epochs} epochs (best kept); validated on training {unit}(s) "
            f"{', '.join(map(str, validation))}")


class _Part:
    """The frames of ``stack`` in ``mask`` (whole sessions), as ``_series`` reads them."""

    def __init__(self, stack, mask):
        self.Z, self.groups = stack.Z[mask], stack.groups[mask]


def evaluate(train_sessions, test_sessions, args):
    """Every chosen model fitted on ``train_sessions``, scored on ``test_sessions``:
    ``{row: (scores, note)}``."""
    train = Stack(train_sessions)
    test_stack = Stack(test_sessions, scaler=train.scaler, classes=train.classes)
    test = test_stack.samples(1)
    test["labelled"] = test_stack.labels[test_stack.frames + 1] != UNLABELLED
    rows = {}

    def run(label, function, *arguments):
        if args.use(label):
            tic = time.perf_counter()
            rows[label] = function(*arguments)
            print(f"  {label}: {time.perf_counter() - tic:.0f} s", flush=True)

    run("GMoE (default)", gmoe_row, train, test_stack, test, args.seed, args.max_epochs)
    rows["zero velocity"] = (row_scores(test, np.repeat(test["last"][:, None], HORIZON, axis=1)),
                             "the last frame repeated")
    run("ridge on the change", ridge_row, train, test_stack, test)
    run("logistic regression", logistic_row, train, test_stack, test)
    run("random forest", classifier_row, forest(RandomForestClassifier), ("min_samples_leaf", (5, 50)),
        train, test_stack, test, args.seed)
    run("extra trees", classifier_row, forest(ExtraTreesClassifier), ("min_samples_leaf", (5, 50)),
        train, test_stack, test, args.seed)
    run("k-nearest neighbours", knn_row, train, test_stack, test)
    if importlib.util.find_spec("darts") is not None:
        for name in DARTS:
            run(name, darts_row, name, train, test_stack, test, args.seed)
    if args.use("current action continues"):
        rows["current action continues"] = (
            row_scores(test, actions=np.repeat(test["current"][:, None], HORIZON, axis=1)),
            "reads the current label")
    return rows, len(train.X), len(test["current"])


def mean_rows(folds):
    """Mean of each column over the folds (None where no fold has it); the notes of fold 1."""
    out = {}
    for label in folds[0]:
        scores = {}
        for key in COLUMNS:
            if key == "zv":
                continue
            values = [fold[label][0][key] for fold in folds if fold[label][0][key] is not None]
            scores[key] = np.mean(values, axis=0) if values else None
        out[label] = (scores, folds[0][label][1] + (" (fold 1)" if len(folds) > 1 else ""))
    zv = out["zero velocity"][0]["mae"]
    for scores, _ in out.values():
        scores["zv"] = None if scores["mae"] is None else int((scores["mae"] > zv).sum())
    return out


def print_table(title, rows):
    print(f"\n{title}")
    print("Errors in each channel's SD over all the frames given to fit (the GMoE's error_scale_).")
    header = (f"{'model':26s} {'acc':>6s} {'acc lab':>7s} {'bal acc':>7s} {'antic':>6s} {'prec':>6s} "
              f"{'F1':>6s} {'1 s MAE':>7s} "
              f"{'>zv':>3s} {'ad90':>6s} {'fit s':>7s}  note")
    print(header + "\n" + "-" * len(header))
    for label, (r, note) in rows.items():
        def cell(key, width, form="{:.3f}"):
            value = r[key]
            return f"{'—':>{width}s}" if value is None else f"{form.format(value):>{width}s}"
        mae = None if r["mae"] is None else float(np.mean(r["mae"]))
        print(f"{label:26s} {cell('acc', 6)} {cell('acc_lab', 7)} {cell('bal_acc', 7)} {cell('antic', 6)} "
              f"{cell('prec', 6)} {cell('f1', 6)} {'—' if mae is None else f'{mae:.3f}':>7s} {cell('zv', 3, '{:d}')} {cell('ad90', 6)} "
              f"{cell('fit_s', 7, '{:.0f}')}  {note}", flush=True)


def table_records(setting, rows):
    """The CSV rows of one table (the 1 s MAE as its mean over the steps)."""
    for label, (r, note) in rows.items():
        record = {"setting": setting, "model": label}
        record.update({k: (float(np.mean(r[k])) if k == "mae" and r[k] is not None else r[k]) for k in COLUMNS})
        yield {**record, "note": note}


def leave_persons_out(sessions, args):
    persons = sorted({p for p, *_ in sessions})
    blocks = np.array_split(np.array(persons), args.folds)
    folds = []
    for i, block in enumerate(blocks):
        print(f"fold {i + 1}/{len(blocks)}: test persons {', '.join(map(str, block))}", flush=True)
        rows, n_train, n_test = evaluate([s for s in sessions if s[0] not in block],
                                         [s for s in sessions if s[0] in block], args)
        print(f"  {n_train} training frames, {n_test} test forecasts", flush=True)
        folds.append(rows)
    rows = mean_rows(folds)
    names = "; ".join(f"{b[0]}-{b[-1]}" if len(b) > 1 else f"{b[0]}" for b in blocks)
    print_table(f"Leave persons out: {len(persons)} persons in {len(blocks)} folds ({names}), fitted on "
                f"the other persons' sessions, scored on the left-out persons' sessions; mean of "
                f"{len(blocks)} folds", rows)
    return rows


def other_sessions(sessions, args):
    first = {}
    for s in sessions:
        first.setdefault(s[0], s)
    train = list(first.values())
    tests = [s for s in sessions if s is not first[s[0]]]
    print("sessions: fitted on the first session of each person, scored on the others", flush=True)
    rows, n_train, n_test = evaluate(train, tests, args)
    rows = mean_rows([rows])
    print_table(f"A seen person's other session: fitted on the first session of persons "
                f"{train[0][0]}-{train[-1][0]} ({n_train} frames), scored on their other "
                f"{len(tests)} sessions ({n_test} forecasts)", rows)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--persons", type=int, default=20, help="use the first N persons (default 20)")
    parser.add_argument("--folds", type=int, default=5, help="folds of persons in 'persons' (default 5)")
    parser.add_argument("--max-epochs", type=int, default=None, help="the GMoE's max_epochs (default its own)")
    parser.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated among {SETTINGS}")
    parser.add_argument("--models", default=None, help="comma-separated substrings of row names")
    parser.add_argument("--seed", type=int, default=0, help="random_state of the GMoE and the forests")
    parser.add_argument("--csv", default=None, help="save the rows to this CSV file")
    parser.add_argument("--data", default=DATA, help="the HAPT directory (default ../shared/data/hapt)")
    parser.add_argument("--params", default=None,
                        help="other parameters of the default GMoE, JSON (a lever to compare)")
    parser.add_argument("--gate", choices=sorted(GATES), default=None,
                        help="another gate for the GMoE (default: its own, gate=\"forest\")")
    args = parser.parse_args(argv)
    PARAMS.clear()
    PARAMS.update(json.loads(args.params or "{}"))
    if args.gate:
        PARAMS.update(GATES[args.gate](args.seed))
    settings = args.settings.split(",")
    unknown = set(settings) - set(SETTINGS)
    if unknown:
        parser.error(f"unknown settings {sorted(unknown)}; choose among {SETTINGS}")
    wanted = None if args.models is None else args.models.lower().split(",")
    args.use = lambda name: wanted is None or any(w in name.lower() for w in wanted)

    if not glob.glob(os.path.join(args.data, "hapt_user*_exp*.txt.gz")):
        print(f"people: no HAPT sessions in {os.path.normpath(args.data)}; skipped")
        return 0
    sessions = load_sessions(args.data, args.persons)
    persons = sorted({p for p, *_ in sessions})
    if len(persons) < 2:
        parser.error("--persons must be 2 or more (the references' choices leave one out)")
    if "persons" in settings and not 2 <= args.folds <= len(persons):
        parser.error(f"--folds must be between 2 and the number of persons ({len(persons)})")
    torch.set_num_threads(1)
    darts_version = None
    if importlib.util.find_spec("darts") is not None:
        import darts

        darts_version = f"darts {darts.__version__}"
    print(f"people: {len(persons)} persons ({persons[0]}-{persons[-1]}), {len(sessions)} sessions, "
          f"{sum(len(s[2]) for s in sessions)} frames from {os.path.normpath(args.data)}")
    print(f"settings: {', '.join(settings)}; folds: {args.folds if 'persons' in settings else '—'}; GMoE max_epochs: "
          f"{args.max_epochs or 'its default (40, early stopping)'}; other GMoE parameters: "
          f"{PARAMS or 'none'}; seed: {args.seed}; models: "
          f"{args.models or 'all'}; references on every {STRIDE}th training frame; test frames with "
          f"{LONGEST} frames of history and the {HORIZON}-frame horizon in their session")
    print(f"adaptation: {'sklearn_gmoe.adaptation.backtest' if generalization.ADAPTATION else 'not installed (—)'}; "
          f"darts (N-HiTS, TiDE, DLinear): {darts_version or 'not installed, skipped'}; "
          f"torch threads: {torch.get_num_threads()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    run = {"persons": leave_persons_out, "sessions": other_sessions}
    records, start = [], time.perf_counter()
    for setting in settings:
        tic = time.perf_counter()
        records.extend(table_records(setting, run[setting](sessions, args)))
        print(f"[{setting}: {time.perf_counter() - tic:.0f} s]", flush=True)
    if args.csv:
        pd.DataFrame.from_records(records).to_csv(args.csv, index=False, float_format="%.4f")
        print(f"rows saved to {args.csv}")
    print(f"\nelapsed: {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
