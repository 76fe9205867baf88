"""Generalization of the forecasts: to another session, another recording, another person.

The benchmark that decides the package's defaults on generalization (issue 18). Each setting
fits every model on some recordings and scores it on others; one table per test set, models as
rows. The models fit as a user would fit them: the networks (``targets=PAPER_TARGETS``,
``horizon=25``) with their own validation (``validation="auto"``: the last training recording
when ``fit`` gets several, else the last 20 % of the frames; for early stopping, the closed-form
penalties and, with ``uncertainty=True``, the interval calibration), the references choosing
their window and penalty on that same part (``quality.ridge_reference``,
``quality.action_references``). Everything is scored in one unit, a ``StandardScaler`` fitted
on all the training frames (the networks' ``error_scale_``), on every test frame with a full window of 10 frames and the 25-frame horizon inside its
recording, for the paper's 78 targets.

Settings (``--settings``):

- ``sessions``: across sessions, on the two shared real logs (``../shared/data/``; skipped when
  absent): fitted on one whole log, scored on every frame of the other, both directions;
- ``loro``: leave one recording out over four synthetic recordings (``make_recording`` with
  subject, session and ``random_state`` 0, 1, 2, 3; three with ``--quick``): fitted on the
  others (``groups``), scored on the one left out; the mean over the folds (with only two real
  logs, leave-one-out is ``sessions``);
- ``subjects``: fitted on synthetic subjects 0-2 (sessions 0-2, ``groups``), scored on an unseen
  subject (3) in a new session (13), and on a seen subject (0) in a new session (10);
- ``within``: one synthetic recording four times as long (subject 0, session 0) split in time as
  ``quality.py``: fitted on the first 90 % (so 72/18 with the networks' own validation), scored
  on the last 10 %.

Synthetic recordings last ``--duration`` seconds (120; 30 with ``--quick``), each with its own
``random_state``, so that no test recording repeats a training one's actions.

Columns: the 1 s MAE (mean over the 25 steps), the MAE at 40 ms, 200 ms and 1 s, how many of the
25 steps are worse than zero velocity (``>zv``), the 1 s MAE of the forecasts adapted online
(``adMAE``: ``backtest`` with ``forecast_adapter=True``, on the same frames, from the first frame
of each test recording), the next frame's action accuracy, the
anticipation (accuracy at ``t+k`` over the forecasts whose true action at ``t+k`` differs from
the one at ``t``, mean over ``k``; 0 for "current action continues" by construction), the
coverage of the 50 % and 90 % intervals of ``predict_interval`` (models with
``uncertainty=True``) and, with ``sklearn_gmoe.adaptation`` installed, the coverage of its
adaptive conformal intervals around the adapted forecasts (``backtest``, as
``OnlinePredictor(adapt=True, adapt_forecast=True)``, after a 10 s burn-in in each test
recording, on every forecast with its horizon in the recording). Below each table: the models that beat zero
velocity at every step and ridge on the change over 1 s.

Rows (``--models``, substrings): the default ``GMoERegressorClassifier``, the one with
``PAPER_GMOE``, ``LSTMRegressorClassifier`` (``--seeds`` seeds each, mean shown), zero velocity
(the last frame repeated), ridge on the flattened window, ridge on the change from the last frame
(``sklearn_gmoe.linear.ridge_features``; the default GMoE's linear path alone), logistic
regression and random forest (window 3, next action only) and "current action continues" (an
oracle: it reads the current label).

Caveat on the real logs (``../shared/data/README.md``): each action is one block in a fixed
order and the labels differ between the two logs (12 actions in one, 10 in the other; the
"stooping" postures differ, and every classifier collapses to about 10 % across them). Action
accuracy across the logs is no claim; their motion columns are.

Run: ``python benchmarks/generalization.py`` (``--settings``, ``--models``, ``--seeds``,
``--epochs``, ``--duration``). ``--quick`` (at most 2 epochs, 30 s recordings, three in
``loro``) takes about 7 minutes on 2 shared cores, a third of it the references' window and
penalty search. The full run (at most 40 epochs, early stopping) was not measured: from the
quick run's epoch times (about 11 s per epoch for the three networks on 1,800 training windows,
in proportion to the windows), about 2.5 to 3.5 hours on 2 cores, half of it ``loro``.
"""

import argparse
import importlib.util
import os
import sys
import time

import numpy as np
import torch
from sklearn.preprocessing import StandardScaler

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import quality  # noqa: E402  (benchmarks/quality.py: the references and the networks' rows)

from sklearn_gmoe.channels import PAPER_TARGETS  # noqa: E402
from sklearn_gmoe.datasets import load_recording, make_recording, stack_recordings  # noqa: E402
from sklearn_gmoe.experiment import split_in_time  # noqa: E402
from sklearn_gmoe.metrics import action_codes  # noqa: E402
from sklearn_gmoe.preprocessing import segment_starts  # noqa: E402

HORIZON, WINDOWS, NETWORKS = quality.HORIZON, quality.WINDOWS, quality.NETWORKS
STEPS = (1, 5, 25)  # 40 ms, 200 ms, 1 s
COVERAGES = (0.5, 0.9)
BURN_IN = 250  # 10 s at 25 Hz
DEFAULT = NETWORKS["GMoE (default)"](0)
VALIDATION, MODE = DEFAULT.validation_fraction, getattr(DEFAULT, "validation", "time")
ADAPTATION = importlib.util.find_spec("sklearn_gmoe.adaptation") is not None
SETTINGS = ("sessions", "loro", "subjects", "within")
KEYS = ("mae", "admae", "accuracy", "anticipation", "cov50", "cov90", "ad50", "ad90")


class Stack:
    """Recordings stacked in row order, standardized; duck-types ``quality.Split`` (``parts``,
    ``targets``, ``samples``, ``test``) for its references.

    Training stacks (``scaler=None``) hold out what the networks hold out (``validation="auto"``:
    the last recording when there are several, else the last ``VALIDATION`` of the rows) and fit
    the scaler on all their frames; test stacks take the training stack's scaler and
    actions. Samples are the frames with ``max(WINDOWS)`` frames of history and the horizon in
    their recording (and part).
    """

    def __init__(self, recordings, scaler=None, classes=None):
        self.X, labels, self.groups = stack_recordings(recordings, ignore_index=True)
        self.labels = np.asarray(labels)
        n, values = len(self.X), self.X.to_numpy(np.float64)
        whole = MODE == "recordings" or (MODE == "auto" and len(recordings) > 1)  # as the networks
        valid = (self.groups == self.groups[-1]) if whole else np.arange(n) >= round(n * (1 - VALIDATION))
        valid &= scaler is None
        # the unit of every error: all the frames of the training stack, those the networks'
        # fit gets (the unit of their evaluate, error_scale_)
        self.scaler = scaler or StandardScaler().fit(values)
        self.Z = self.scaler.transform(values)
        self.targets = np.array([self.X.columns.get_loc(c) for c in PAPER_TARGETS])
        self.classes = np.unique(self.labels) if classes is None else classes
        self.codes = action_codes(self.classes, self.labels)
        self.parts = (~valid, valid)
        starts, stops = segment_starts(n, 2 * self.groups + valid)
        self.usable = (np.arange(n) - starts >= max(WINDOWS) - 1) & (stops - np.arange(n) > HORIZON)
        self.test_stack = None

    def frames(self, part=None):
        return np.flatnonzero(self.usable if part is None else self.usable & part)

    def samples(self, part, window):
        t = self.frames(part)
        windows = self.Z[t[:, None] + np.arange(1 - window, 1)]
        future = t[:, None] + np.arange(1, HORIZON + 1)
        return {"windows": windows, "flat": windows.reshape(len(t), -1), "last": self.Z[t][:, self.targets],
                "motion": self.Z[future][:, :, self.targets], "actions": self.codes[future],
                "current": self.codes[t], "group": self.groups[t]}

    def test(self, window):
        return self.test_stack.samples(None, window)


def scores(test, motion=None, actions=None, intervals=None, adapted=None, adapted_motion=None):
    """The columns of one row on ``test`` (samples): ``actions`` (n, horizon) or (n,) codes,
    ``intervals`` {coverage: (lower, upper)} standardized, ``adapted`` {coverage: value},
    ``adapted_motion`` the online-adapted forecasts, standardized."""
    out = dict.fromkeys(KEYS)
    if motion is not None:
        out["mae"] = np.abs(motion - test["motion"]).mean(axis=(0, 2))
    if adapted_motion is not None:
        out["admae"] = float(np.abs(adapted_motion - test["motion"]).mean())
    if actions is not None:
        actions = actions if actions.ndim == 2 else actions[:, None]
        out["accuracy"] = float(np.mean(actions[:, 0] == test["actions"][:, 0]))
        if actions.shape[1] == HORIZON:
            changed = test["actions"] != test["current"][:, None]
            hits = [np.mean(actions[changed[:, k], k] == test["actions"][changed[:, k], k])
                    for k in range(HORIZON) if changed[:, k].any()]
            out["anticipation"] = float(np.mean(hits)) if hits else None
    for c, (lower, upper) in (intervals or {}).items():
        out[f"cov{round(100 * c)}"] = float(np.mean((lower <= test["motion"]) & (test["motion"] <= upper)))
    for c, value in (adapted or {}).items():
        out[f"ad{round(100 * c)}"] = value
    return out


def mean_scores(rows):
    """Mean of each column over seeds or folds (None where no row has it)."""
    out = {}
    for key in KEYS:
        values = [r[key] for r in rows if r[key] is not None]
        out[key] = np.mean(values, axis=0) if values else None
    return out


def network_rows(label, train, tests, seed, max_epochs):
    """Fit one network on ``train``; its scores on each test set of ``tests`` (a Stack and the
    {name: groups} of its test sets)."""
    stack, sets = tests
    est = NETWORKS[label](seed)
    est.set_params(targets=list(PAPER_TARGETS), horizon=HORIZON,
                   **({"max_epochs": max_epochs} if max_epochs else {}))
    tic = time.perf_counter()
    est.fit(train.X, train.labels, groups=train.groups)
    epoch = np.mean(est.history_[:, "dur"])
    note = f"{len(est.history_)} epochs ({epoch:.1f} s each), fit {time.perf_counter() - tic:.0f} s"
    t = stack.frames()
    mean, scale = train.scaler.mean_[train.targets], train.scaler.scale_[train.targets]
    if not np.allclose(est.error_scale_, scale):  # the frames given to fit are not the stack
        print(f"note: {label} reports its errors in another unit than this table")
    motion = (est.predict(stack.X, stack.groups)[t] - mean) / scale
    codes = action_codes(train.classes, est.classes_[est.predict_action_proba(stack.X, stack.groups).argmax(-1)])[t]
    intervals = {}
    if getattr(est, "uncertainty", False):
        for c in COVERAGES:
            lower, upper = est.predict_interval(stack.X, stack.groups, coverage=c)
            intervals[c] = ((lower[t] - mean) / scale, (upper[t] - mean) / scale)
    test, out = stack.samples(None, 1), {}
    for name, groups in sets.items():
        keep = np.isin(test["group"], groups)
        adapted, adapted_motion = {}, None
        if ADAPTATION and intervals:  # as OnlinePredictor(adapt=..., adapt_forecast=True)
            from sklearn_gmoe.adaptation import AdaptiveIntervals, backtest
            rows = np.flatnonzero(np.isin(stack.groups, groups))
            for c in COVERAGES:
                result = backtest(est, stack.X.iloc[rows], stack.groups[rows],
                                  adapter=AdaptiveIntervals(coverage=c), forecast_adapter=True)
                covered = result.coverage(BURN_IN)  # NaN: a recording shorter than the burn-in
                adapted[c] = None if np.isnan(covered).all() else float(np.nanmean(covered))
            adapted_motion = (result.motion[np.searchsorted(rows, t[keep])] - mean) / scale
        out[name] = scores({k: v[keep] for k, v in test.items()}, motion[keep], codes[keep],
                           {c: (lo[keep], up[keep]) for c, (lo, up) in intervals.items()}, adapted,
                           adapted_motion)
    return out, note


def reference_rows(train, tests, use):
    """Zero velocity, the ridges and the action references on each test set."""
    stack, sets = tests
    train.test_stack = stack
    test = stack.samples(None, 1)
    predicted = {"zero velocity": ({"motion": np.repeat(test["last"][:, None], HORIZON, axis=1)},
                                   "the last frame repeated")}
    for label, change in (("ridge", False), ("ridge on the change", True)):
        if use(label):
            motion, note = quality.ridge_reference(train, change)
            predicted[label] = ({"motion": motion}, note)
    if any(use(w) for w in ("logistic", "forest", "current")):
        for label, (actions, note) in quality.action_references(train).items():
            if label == "current action continues":  # the same action over the horizon
                actions = np.repeat(actions[:, None], HORIZON, axis=1)
            predicted[label] = ({"actions": actions}, note)
    out = {name: {} for name in sets}
    for name, groups in sets.items():
        keep = np.isin(test["group"], groups)
        for label, (what, note) in predicted.items():
            out[name][label] = (scores({k: v[keep] for k, v in test.items()},
                                       **{k: v[keep] for k, v in what.items()}), note)
    return out


def evaluate(train_recordings, test_sets, args):
    """Every chosen model fitted on ``train_recordings``, scored on each of ``test_sets``
    ({name: recordings}): {name: {row: (scores, note)}}."""
    train = Stack(train_recordings)
    names = list(test_sets)
    stack = Stack([r for name in names for r in test_sets[name]], scaler=train.scaler, classes=train.classes)
    counts = np.cumsum([0] + [len(test_sets[name]) for name in names])
    tests = (stack, {name: np.arange(counts[i], counts[i + 1]) for i, name in enumerate(names)})
    tables = {name: {} for name in names}
    for label in NETWORKS:
        if args.use(label):
            runs = [network_rows(label, train, tests, seed, args.max_epochs) for seed in range(args.seeds)]
            for name in names:
                tables[name][label] = (mean_scores([r[name] for r, _ in runs]),
                                       (f"mean of {args.seeds} seeds; " if args.seeds > 1 else "") + runs[0][1])
    for name, rows in reference_rows(train, tests, args.use).items():
        tables[name].update({k: v for k, v in rows.items() if args.use(k) or k == "zero velocity"})
    return tables


def print_table(title, rows):
    print(f"\n{title}")
    header = (f"{'model':24s} {'1 s MAE':>7s} " + " ".join(f"{s * 40:>4d}ms" for s in STEPS)
              + f" {'>zv':>3s} {'adMAE':>6s} {'acc':>5s} {'antic':>5s} {'cov50':>5s} {'cov90':>5s} {'ad50':>5s} {'ad90':>5s}  note")
    print(header + "\n" + "-" * len(header))
    zv = rows["zero velocity"][0]["mae"]
    for label, (r, note) in rows.items():
        mae = r["mae"]
        cells = (f"{mae.mean():7.4f} " + " ".join(f"{mae[s - 1]:6.4f}" for s in STEPS) + f" {int((mae > zv).sum()):3d}"
                 if mae is not None else " ".join(f"{'—':>{w}s}" for w in (7, 6, 6, 6, 3)))
        rest = (f"{r['admae']:6.4f} " if r["admae"] is not None else f"{'—':>6s} ") + " ".join(
            f"{r[k]:5.3f}" if r[k] is not None else f"{'—':>5s}" for k in KEYS[2:])
        print(f"{label:24s} {cells} {rest}  {note}", flush=True)
    if "ridge on the change" in rows:
        bar = rows["ridge on the change"][0]["mae"].mean()
        best = [label for label, (r, _) in rows.items() if r["mae"] is not None and label != "zero velocity"
                and (r["mae"] <= zv).all() and r["mae"].mean() < bar]
        print(f"beat zero velocity at every step and ridge on the change ({bar:.4f}): {', '.join(best) or 'none'}")


def synthetic(subject, session, seed, args):
    return make_recording(duration=args.duration, random_state=seed, subject=subject, session=session)


def across_sessions(args):
    paths = [os.path.join(quality.DATA, name) for name in quality.LOGS]
    if not all(os.path.exists(p) for p in paths):
        print(f"\nsessions: the real logs are not in {quality.DATA}; skipped")
        return
    logs = [load_recording(p) for p in paths]
    for i, j in ((0, 1), (1, 0)):
        rows = evaluate([logs[i]], {quality.LOGS[j]: [logs[j]]}, args)[quality.LOGS[j]]
        print_table(f"Across sessions: fitted on all of {quality.LOGS[i]} ({len(logs[i][0])} frames), "
                    f"scored on every frame of {quality.LOGS[j]} ({len(logs[j][0])} frames; action "
                    f"accuracy no claim, see the docstring)", rows)


def leave_one_recording_out(args):
    n = 3 if args.quick else 4
    recordings = [synthetic(s, s, s, args) for s in range(n)]
    folds = [evaluate([r for k, r in enumerate(recordings) if k != out], {"out": [recordings[out]]}, args)["out"]
             for out in range(n)]
    rows = {label: (mean_scores([fold[label][0] for fold in folds]), folds[0][label][1] + " (fold 1)")
            for label in folds[0]}
    print_table(f"Leave one recording out: {n} synthetic recordings (subject = session = random_state = "
                f"0..{n - 1}, {args.duration:g} s each), fitted on {n - 1} with groups, scored on the "
                f"other; mean of {n} folds", rows)


def across_subjects(args):
    train = [synthetic(s, s, s, args) for s in range(3)]
    tables = evaluate(train, {"unseen": [synthetic(3, 13, 103, args)], "seen": [synthetic(0, 10, 100, args)]}, args)
    head = f"Across subjects: fitted on synthetic subjects 0-2 (sessions 0-2, {args.duration:g} s each, groups), scored on"
    print_table(f"{head} subject 3 in a new session (13)", tables["unseen"])
    print_table(f"{head} subject 0 (seen) in a new session (10)", tables["seen"])


def within_recording(args):
    X, y = make_recording(duration=4 * args.duration, random_state=0, subject=0, session=0)
    end = split_in_time(len(X))[1].stop
    rows = evaluate([(X.iloc[:end], y.iloc[:end])], {"test": [(X.iloc[end:], y.iloc[end:])]}, args)["test"]
    print_table(f"Within a recording: synthetic subject 0, session 0 ({4 * args.duration:g} s), fitted on the "
                f"first 90 % ({round((1 - VALIDATION) * 90)}/{round(VALIDATION * 90)} with the "
                f"networks' own validation), scored on the last 10 %", rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated among {SETTINGS}")
    parser.add_argument("--models", default=None, help="comma-separated substrings of row names")
    parser.add_argument("--seeds", type=int, default=1, help="seeds per network (mean shown)")
    parser.add_argument("--epochs", type=int, default=None, help="max_epochs of the networks")
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds per synthetic recording (default 120, 30 with --quick)")
    parser.add_argument("--quick", action="store_true", help="2 epochs, 30 s synthetic recordings")
    args = parser.parse_args(argv)
    args.max_epochs = args.epochs or (2 if args.quick else None)
    args.duration = args.duration or (30.0 if args.quick else 120.0)
    wanted = None if args.models is None else args.models.lower().split(",")
    args.use = lambda name: wanted is None or any(w in name.lower() for w in wanted)
    torch.set_num_threads(1)
    print(f"adaptation: {'sklearn_gmoe.adaptation.backtest' if ADAPTATION else 'not installed (—)'}; "
          f"networks' max_epochs: {args.max_epochs or 'their default'}; seeds: {args.seeds}")
    run = {"sessions": across_sessions, "loro": leave_one_recording_out, "subjects": across_subjects,
           "within": within_recording}
    start = time.perf_counter()
    for setting in args.settings.split(","):
        tic = time.perf_counter()
        run[setting](args)
        print(f"[{setting}: {time.perf_counter() - tic:.0f} s]", flush=True)
    print(f"\nelapsed: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
