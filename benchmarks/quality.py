"""Forecast quality of the default GMoE next to the paper's networks and simple references.

On each recording (the two shared real lifting logs when ``../shared/data/`` is there, and the
embedded synthetic recording), split in time 70/20/10 as the paper does: the networks train on
the first 70 % and stop early on the next 20 %; the references fit on the 70 % and choose their
window and penalty on the 20 %; all are scored on the last 10 %. Every model forecasts from the
same test frames (each frame ``t`` of the test part with its whole horizon ``t+1 .. t+25`` in the
test part; a window may reach back before it), in one unit: each channel standardized by the
first 90 % of the frames, all that the networks' ``fit`` gets (the unit of their ``evaluate``,
``error_scale_``), for the paper's 78 targets (66 joint angles, 12 shoe wrenches).

Printed per recording: the 1 s MAE (mean over the 25 steps), the MAE at 40 / 200 / 400 /
1000 ms, how many of the 25 steps are worse than zero velocity, and the accuracy of the next
frame's action. The references:

- zero velocity: the last frame repeated; constant velocity: the last frame's change (finite
  difference of the last two frames) continued;
- ridge: a ridge regression of the future frames on the flattened window (the issue's
  reference), window in (1, 2, 3, 5, 10) and alpha in 1 ... 1e5 chosen on the validation MAE;
- ridge on the change: the same, forecasting the change from the last frame, on the window with
  the target channels relative to the last frame plus the last frame (the default GMoE's linear
  path alone);
- logistic regression and random forest on the flattened window (window 3) for the next
  action, C chosen on validation accuracy; "current action continues" reads the current label.

Across logs (both shared logs present): each model fitted as above on the first 90 % of one log
forecasts every frame of the other (with a full window of 10 frames behind it and its horizon),
in the unit of the training log (its first 90 %), next to zero velocity and the ridge references
(window and alpha chosen on the training log's validation part).

Note on the real logs (their README): each action is one block in a fixed order, so the test
part of each log holds actions that the training part lacks (``None`` in the 2022-04-19 log,
``stoop-back`` in the 2022-05-11 one): next-action accuracy there is 0 for every model that
learns from labels, and the motion test is a forecast of an unseen action.

Run: ``python benchmarks/quality.py`` (about 15 minutes on 2 cores); ``--quick`` caps the
networks at 3 epochs, ``--recordings synthetic`` or a log's file name picks recordings,
``--models GMoE,ridge`` picks rows.
"""

import argparse
import json
import os
import time
import warnings

import numpy as np
import torch
from sklearn.ensemble import RandomForestClassifier
from sklearn.linear_model import LogisticRegression, Ridge
from sklearn.preprocessing import StandardScaler

from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.channels import PAPER_TARGETS
from sklearn_gmoe.datasets import load_recording, make_recording
from sklearn_gmoe.linear import ridge_features
from sklearn_gmoe.experiment import split_in_time
from sklearn_gmoe.metrics import action_codes

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
LOGS = ("lifting_2022_04_19_25hz.txt", "lifting_2022_05_11_25hz.txt")
HORIZON = 25
STEPS = (1, 5, 10, 25)  # 40, 200, 400, 1000 ms at 25 Hz
WINDOWS = (1, 2, 3, 5, 10)
ALPHAS = (1.0, 10.0, 100.0, 1e3, 1e4, 1e5)
CS = (1e-3, 1e-2, 1e-1, 1.0)
NETWORKS = {
    "GMoE (default)": lambda seed: GMoERegressorClassifier(random_state=seed),
    "GMoE (PAPER_GMOE)": lambda seed: GMoERegressorClassifier(**PAPER_GMOE, random_state=seed),
    "LSTM (paper baseline)": lambda seed: LSTMRegressorClassifier(random_state=seed),
}


def recordings(names):
    for name in names:
        if name == "synthetic":
            yield name, *make_recording(duration=480.0, random_state=0)
        elif os.path.exists(os.path.join(DATA, name)):
            X, y = load_recording(os.path.join(DATA, name))
            yield name, X, y
        else:
            print(f"{name}: not found in {DATA}, skipped")


class Split:
    """Standardized frames, action codes and the samples of each part, for any window."""

    def __init__(self, X, y):
        self.X, self.labels = X, np.asarray(y)
        self.parts = split_in_time(len(X))
        values = X.to_numpy(np.float64)
        # the unit of every error: the frames the networks' fit gets (train and validation)
        scaler = StandardScaler().fit(values[: self.parts[1].stop])
        self.mean, self.scale = scaler.mean_, scaler.scale_
        self.Z = scaler.transform(values)
        self.targets = np.array([X.columns.get_loc(c) for c in PAPER_TARGETS])
        self.classes = np.unique(self.labels[: self.parts[1].stop])
        self.codes = action_codes(self.classes, self.labels)

    def samples(self, part, window, first=None):
        """Windows, last target frame, future targets and actions of the frames of ``part``.

        Forecasts are made from the frames ``t`` in ``part`` (from ``first`` on, by default the
        first with ``max(WINDOWS)`` frames of the part behind it; for the test part the first
        frame of the part) whose horizon lies in the part.
        """
        start = part.start + (max(WINDOWS) - 1 if first is None else first)
        t = np.arange(start, part.stop - HORIZON)
        past = t[:, None] + np.arange(1 - window, 1)
        future = t[:, None] + np.arange(1, HORIZON + 1)
        windows = self.Z[past]
        return {
            "windows": windows,
            "flat": windows.reshape(len(t), -1),
            "last": self.Z[t][:, self.targets],
            "previous": self.Z[t - 1][:, self.targets],
            "motion": self.Z[future][:, :, self.targets],
            "actions": self.codes[future],
            "current": self.codes[t],
        }

    def test(self, window):
        return self.samples(self.parts[2], window, first=0)

    def other(self, X, window):
        """The samples of every frame of another recording ``X`` (from its 10th frame on), in
        this split's unit."""
        values = X[self.X.columns].to_numpy(np.float64)
        other = Split.__new__(Split)
        other.X, other.targets = X, self.targets
        other.Z = (values - self.mean) / self.scale
        other.codes = np.full(len(X), -1)
        return other.samples(range(0, len(X)), window)


def row(motion_pred, test, zero_velocity, next_action=None):
    mae = np.abs(motion_pred - test["motion"]).mean(axis=(0, 2)) if motion_pred is not None else None
    accuracy = None if next_action is None else float(np.mean(next_action == test["actions"][:, 0]))
    return {"mae": mae, "worse_than_zv": None if mae is None else int((mae > zero_velocity).sum()),
            "accuracy": accuracy}


def ridge_reference(split, change, test=None):
    """Window and alpha by validation MAE; forecasts of the future frames or of the change, of
    the test part (or of ``test(window)``'s samples)."""
    best = None
    for window in WINDOWS:
        train, valid = (split.samples(p, window) for p in split.parts[:2])

        def features(s):
            return ridge_features(s["windows"], split.targets) if change else s["flat"]

        def goal(s):
            return (s["motion"] - s["last"][:, None] if change else s["motion"]).reshape(len(s["motion"]), -1)

        def forecast(model, s):
            out = model.predict(features(s)).reshape(s["motion"].shape)
            return out + s["last"][:, None] if change else out

        for alpha in ALPHAS:
            model = Ridge(alpha=alpha).fit(features(train), goal(train))
            mae = np.abs(forecast(model, valid) - valid["motion"]).mean()
            if best is None or mae < best[0]:
                best = (mae, window, alpha, model, forecast)
    _, window, alpha, model, forecast = best
    samples = split.test(window) if test is None else test(window)
    return forecast(model, samples), f"window {window}, alpha {alpha:g}"


def action_references(split, window=3):
    train, valid = (split.samples(p, window) for p in split.parts[:2])
    test = split.test(window)
    out = {}
    keep = train["actions"][:, 0] >= 0
    best = None
    for C in CS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = LogisticRegression(C=C, max_iter=500).fit(train["flat"][keep], train["actions"][keep, 0])
        accuracy = np.mean(model.predict(valid["flat"]) == valid["actions"][:, 0])
        if best is None or accuracy > best[0]:
            best = (accuracy, C, model)
    out["logistic regression"] = (best[2].predict(test["flat"]), f"C {best[1]:g}")
    forest = RandomForestClassifier(n_estimators=200, random_state=0, n_jobs=2)
    forest.fit(train["flat"][keep], train["actions"][keep, 0])
    out["random forest"] = (forest.predict(test["flat"]), "200 trees")
    out["current action continues"] = (test["current"], "reads the current label")
    return out


def fit_network(make, split, seed, max_epochs):
    est = make(seed)
    fit_end = split.parts[1].stop
    params = {"targets": list(PAPER_TARGETS), "horizon": HORIZON,
              "validation_fraction": (fit_end - split.parts[0].stop) / fit_end}
    if max_epochs:
        params["max_epochs"] = max_epochs
    est.set_params(**params)
    tic = time.perf_counter()
    est.fit(split.X.iloc[:fit_end], split.labels[:fit_end])
    return est, f"{len(est.history_)} epochs, {time.perf_counter() - tic:.0f} s"


def standardized_motion(est, split, X):
    """The network's forecasts of X in the split's unit (that of its ``error_scale_``)."""
    return (est.predict(X) - split.mean[split.targets]) / split.scale[split.targets]


def across_logs(splits, wanted, max_epochs):
    """Rows of each model fitted on one log and scored on every frame of the other."""
    for (name, split), (other_name, other) in ((splits[0], splits[1]), (splits[1], splits[0])):
        test = split.other(other.X, 1)
        zero_velocity = np.repeat(test["last"][:, None], HORIZON, axis=1)
        zv_mae = np.abs(zero_velocity - test["motion"]).mean(axis=(0, 2))
        rows = {}
        for label, make in NETWORKS.items():
            if wanted(label):
                est, note = fit_network(make, split, 0, max_epochs)
                first = max(WINDOWS) - 1  # the frames Split.samples forecasts from
                motion = standardized_motion(est, split, other.X)[first : first + len(test["motion"])]
                rows[label] = (row(motion, test, zv_mae), note)
        rows["zero velocity"] = (row(zero_velocity, test, zv_mae), "the last frame repeated")
        for label, change in (("ridge", False), ("ridge on the change", True)):
            if wanted(label):
                predicted, note = ridge_reference(split, change, lambda w: split.other(other.X, w))
                rows[label] = (row(predicted, test, zv_mae), note)
        yield f"trained on {name} (first 90 %), tested on all of {other_name}, {len(test['motion'])} forecasts", rows


def network_row(make, split, seed, max_epochs):
    est, note = fit_network(make, split, seed, max_epochs)
    window = est.input_window_  # the frames a forecast reads (the linear path's may be longer)
    start = split.parts[2].start - window + 1  # windows of the test frames reach back
    X_test = split.X.iloc[start:]
    n = len(split.test(window)["motion"])
    motion = standardized_motion(est, split, X_test)[window - 1 : window - 1 + n]
    proba = est.predict_proba(X_test)[window - 1 : window - 1 + n]
    next_action = proba.argmax(-1)  # codes: the estimator's classes_ are split.classes
    return motion, next_action, note


def print_table(title, rows):
    print(f"\n{title}")
    header = (f"{'model':24s} {'1 s MAE':>8s} " + " ".join(f"{s * 40:>5d}ms" for s in STEPS)
              + f" {'>zv':>4s} {'acc':>6s}  note")
    print(header)
    print("-" * len(header))
    for label, (r, note) in rows.items():
        mae = r["mae"]
        if mae is None:
            cells = " ".join(f"{'—':>{w}s}" for w in (8, 7, 7, 7, 7, 4))
        else:
            cells = (f"{mae.mean():8.4f} " + " ".join(f"{mae[s - 1]:7.4f}" for s in STEPS)
                     + f" {r['worse_than_zv']:4d}")
        acc = f"{r['accuracy']:6.3f}" if r["accuracy"] is not None else f"{'—':>6s}"
        print(f"{label:24s} {cells} {acc}  {note}", flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", default=",".join((*LOGS, "synthetic")))
    parser.add_argument("--models", default=None, help="comma-separated substrings of row names")
    parser.add_argument("--seeds", type=int, default=1, help="seeds per network (mean shown)")
    parser.add_argument("--quick", action="store_true", help="networks capped at 3 epochs")
    parser.add_argument("--params", default=None,
                        help="parameters of the default GMoE's row, JSON (a lever to compare)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.params:
        params = json.loads(args.params)
        NETWORKS["GMoE (default)"] = lambda seed: GMoERegressorClassifier(random_state=seed, **params)
        print(f"GMoE (default) with {params}")
    wanted = None if args.models is None else args.models.split(",")

    def use(name):
        return wanted is None or any(w.lower() in name.lower() for w in wanted)

    logs = []
    for name, X, y in recordings(args.recordings.split(",")):
        split = Split(X, y)
        test = split.test(1)
        zero_velocity = np.repeat(test["last"][:, None], HORIZON, axis=1)
        zv_mae = np.abs(zero_velocity - test["motion"]).mean(axis=(0, 2))
        rows = {}
        for label, make in NETWORKS.items():
            if use(label):
                runs = [network_row(make, split, seed, 3 if args.quick else None)
                        for seed in range(args.seeds)]
                scored = [row(motion, test, zv_mae, action) for motion, action, _ in runs]
                mae = np.mean([r["mae"] for r in scored], axis=0)
                rows[label] = ({"mae": mae, "worse_than_zv": int((mae > zv_mae).sum()),
                                "accuracy": float(np.mean([r["accuracy"] for r in scored]))},
                               (f"mean of {args.seeds} seeds; " if args.seeds > 1 else "")
                               + runs[0][2])
        rows["zero velocity"] = (row(zero_velocity, test, zv_mae), "the last frame repeated")
        steps = np.arange(1, HORIZON + 1)[None, :, None]
        constant = test["last"][:, None] + steps * (test["last"] - test["previous"])[:, None]
        rows["constant velocity"] = (row(constant, test, zv_mae), "last change continued")
        for label, change in (("ridge", False), ("ridge on the change", True)):
            if use(label):
                predicted, note = ridge_reference(split, change)
                rows[label] = (row(predicted, test, zv_mae), note)
        if use("logistic") or use("forest") or use("current"):
            for label, (predicted, note) in action_references(split).items():
                rows[label] = (row(None, test, zv_mae, predicted), note)
        print_table(f"{name}: {len(X)} frames, test frames {split.parts[2].start}-{len(X) - 1}, "
                    f"{len(test['motion'])} forecasts; test actions "
                    f"{sorted(set(split.labels[split.parts[2]]))}; {len(split.classes)} actions "
                    f"before the test part", rows)
        if name in LOGS:
            logs.append((name, split))
    if len(logs) == 2:
        for title, rows in across_logs(logs, use, 3 if args.quick else None):
            print_table(f"Across logs: {title}", rows)


if __name__ == "__main__":
    main()
