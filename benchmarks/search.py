"""Which parameters of the GMoE a search can tell apart: each one's score range against seed noise.

A search that scores its settings within the noise of the seed cannot tell them apart, yet
``GridSearchCV`` still ranks them and refits a "best". Two protocols measure that noise.

Synthetic grid search (the default; a few minutes on 2 cores). On the recording of the grid
search example (``examples/plot_grid_search.py``: ``make_recording(duration=100, mass=79,
random_state=5)``, its small network, ``TimeSeriesSplit(2)``), ``GridSearchCV`` scores every
setting of the grid with ``random_state=0``; the best setting (greatest ``neg_mae``) is then
scored on the same folds with seeds 1 and 2. Printed: every setting's mean test MAE and
accuracy, then, for the MAE and the accuracy, one line for the whole grid and one per searched
parameter: the range (max - min) of the score across the parameter's values, the other
parameters at the best setting, next to the range across the three seeds of the best setting,
and whether the parameter moves the score beyond that seed range. The default grid is the one
of issue 29 (``b1`` 0.5 / 2, ``b2`` 0.05 / 1, ``experts_per_action`` 1 / 2, 2 epochs: 8
settings); ``--param NAME=V1/V2/...`` (repeatable, values as Python literals, e.g.
``gate_hidden=(64,32)/(16,8)``) searches another grid, ``--epochs`` sets ``max_epochs``.

Verdicts measured with it (the scorers' MAE and the accuracy of the actions over the horizon;
about 1.5 min for 4 settings, 3.5 min for 8 on 2 shared cores):

- the issue's grid (2 epochs): the 8 settings within 0.0002 of MAE and 0.0003 of accuracy,
  inside the seed ranges (0.0002 and 0.0004); ``b1`` and ``b2`` move neither score at all (to 4
  decimals), ``experts_per_action`` by 0.0002 / 0.0003: cannot tell apart.
- the example's former grid, ``--epochs 3 --param b1=0.02/1.0 --param b2=0.2/5.0``: all four
  settings the same to 4 decimals, seed range 0.0005 for both scores: cannot tell apart. In
  these few epochs the network corrects the linear paths little, and the gains only weigh the
  network's loss.
- the example's grid, ``--epochs 3 --param window=1/3 --param "linear_gate=None/'logistic'"``:
  ``window`` moves the MAE by 0.026 and the accuracy by 0.011, ``linear_gate`` the accuracy by
  0.52 and the MAE by 0.0014, against a seed range of 0.0005 for both: both tell apart.
- also measured (3 epochs, with ``window`` 1 / 3): ``alphas`` (10,) against the default's
  choice moves the MAE by 0.026-0.047 and not the accuracy; ``alphas`` (10,) / (1e4,) the MAE
  by 0.079; ``Cs`` (0.01,) / (1,) the accuracy by 0.035 and not the MAE.

Real logs (``--logs``, all shared logs, or ``--logs NAME,...``; skipped with a message when
``../shared/data/`` lacks them): one-at-a-time variations of the default GMoE. On each log,
split in time 70/20/10 as ``benchmarks/quality.py`` does
(``sklearn_gmoe.experiment.split_in_time``): fit on the first 90 % (the last 20 % of it as the
early-stopping validation part) and score on the last 10 %. The default
``GMoERegressorClassifier(random_state=0)`` is fitted with seeds 0, 1, 2; each variation changes
one parameter of the seed-0 default: ``b1`` 0.5 / 2, ``b2`` 0.05 / 1, ``experts_per_action`` 2,
``window`` 5, ``l1`` 1e-4, ``l2`` 1e-4, ``lr`` 3e-4, ``gate_lr`` 3e-4.

Printed per log: the test part's 1 s MAE (mean over the 25 steps and 78 targets) in the
standardized units of the *training part* (quality.py's ``network_row``: every test frame with
its horizon in the test part, windows reaching back), the next-action accuracy on the same
frames (argmax of ``predict_proba``, as ``score``), each with its change from the seed-0
default, and the spread (max - min) of the default over seeds 0, 1, 2. A parameter "matters"
when its change exceeds that spread: flag ``m`` for the MAE, ``a`` for the accuracy.

Note: each action of the real logs is one block, so the test part holds an action the training
part lacks; next-action accuracy there is ~0 for every setting (see quality.py).

Run: ``OMP_NUM_THREADS=1 python benchmarks/search.py --logs`` (``--quick``: 2 epochs, first
log only; ``--logs NAME,...`` picks log file names). Run time on 2 shared cores: about 30 s a
fit, 13 fits a log: 7 min for lifting_2022_04_19, about 13 min for lifting_2022_05_11;
``--quick`` 1.5 min.

Verdict (full runs, one log at a time):

- lifting_2022_04_19 (seed spread of the MAE 0.0056 around 0.278): ``b1`` (0.5, 2) and ``b2``
  (0.05, 1) move the 1 s MAE by 0.001-0.003, inside the seed spread, as do
  ``experts_per_action``, ``window``, ``l2`` and ``gate_lr``; ``lr`` 3e-4 (+0.026) and ``l1``
  1e-4 (+0.006) move it beyond. Accuracy is 0 on that test part (unseen action) for all but one.
- lifting_2022_05_11 (seed spread 0.0062 around 1.103): nothing moves it beyond the seed spread.
  ``b1`` and ``b2`` by at most 0.0003; ``experts_per_action`` 2 +0.0034, ``window`` 5 +0.0038,
  ``l1`` 1e-4 +0.0062 (at the spread), ``l2`` 1e-4 -0.0021, ``lr`` 3e-4 +0.0013, ``gate_lr``
  3e-4 +0.0003. Accuracy is 0 throughout (unseen action).

So the gains ``b1`` and ``b2`` do not matter for the default (the Adam argument of the user
guide); the learning rate and the l1 penalty are the parameters worth a search, and only on
the 2022-04-19 log did they move the MAE beyond the seed.
"""

import argparse
import ast
import os
import sys
import time

import numpy as np
import torch
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, TimeSeriesSplit, cross_validate

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from quality import DATA, HORIZON, LOGS, Split, network_row, row  # noqa: E402

from sklearn_gmoe import GMoERegressorClassifier  # noqa: E402
from sklearn_gmoe.datasets import load_recording, make_recording  # noqa: E402
from sklearn_gmoe.metrics import SCORERS  # noqa: E402

SEEDS = (0, 1, 2)
# the grid of issue 29: 8 settings that a 2-epoch search scored the same
ISSUE_GRID = {"b1": [0.5, 2.0], "b2": [0.05, 1.0], "experts_per_action": [1, 2]}
VARIATIONS = [("b1", 0.5), ("b1", 2.0), ("b2", 0.05), ("b2", 1.0), ("experts_per_action", 2),
              ("window", 5), ("l1", 1e-4), ("l2", 1e-4), ("lr", 3e-4), ("gate_lr", 3e-4)]


def score(split, params, seed, max_epochs):
    """1 s MAE (training part's standardized units) and next-action accuracy on the test part."""
    make = lambda s: GMoERegressorClassifier(random_state=s, **params)  # noqa: E731
    tic = time.perf_counter()
    motion, action, note = network_row(make, split, seed, max_epochs)
    test = split.test(make(seed).window)
    r = row(motion, test, np.zeros(HORIZON), action)
    return float(r["mae"].mean()), r["accuracy"], f"{note}; {time.perf_counter() - tic:.0f} s total"


def parse_param(text):
    """``NAME=V1/V2/...`` -> (NAME, [V1, V2, ...]), each value a Python literal."""
    name, sep, values = text.partition("=")
    if not sep or not values:
        raise argparse.ArgumentTypeError(f"expected NAME=V1/V2/..., got {text!r}")
    return name.strip(), [ast.literal_eval(v.strip()) for v in values.split("/")]


def example_estimator(max_epochs):
    """The grid search example's scaled-down GMoE."""
    return GMoERegressorClassifier(body_mass=79.0, gate_hidden=(64, 32), expert_hidden=16,
                                   lr=3e-3, batch_size=64, max_epochs=max_epochs, random_state=0)


def verdict(score_range, seed_range):
    return "moves the score" if score_range > seed_range else "cannot tell apart"


def spread_lines(settings, scores, best, seed_scores, label):
    """One line for the whole grid, one per searched parameter: the range of ``scores`` across
    the parameter's values (the others as in setting ``best``) beside the range of
    ``seed_scores`` (the best setting, one score per seed)."""
    seed_range = float(np.ptp(seed_scores))
    seeds = f"seed range {seed_range:.4f} across {len(seed_scores)} seeds"
    lines = [f"{label}, all {len(settings)} settings: score range {np.ptp(scores):.4f} | {seeds}"
             f" -> {verdict(np.ptp(scores), seed_range)}"]
    for name in settings[best]:
        same = [i for i, p in enumerate(settings)
                if all(p[k] == v for k, v in settings[best].items() if k != name)]
        values = "/".join(format(settings[i][name], "g") if isinstance(settings[i][name], float)
                          else str(settings[i][name]) for i in same)
        r = float(np.ptp([scores[i] for i in same]))
        lines.append(f"{label}, {name} ({values}): score range {r:.4f} across values | {seeds}"
                     f" -> {verdict(r, seed_range)}")
    return lines


def synthetic_search(grid, max_epochs, seeds=SEEDS):
    """The grid searched on the example's recording with seed 0, the best setting refitted with
    the other seeds on the same folds; prints the settings and the spreads."""
    X, y = make_recording(duration=100.0, mass=79.0, random_state=5)
    est, cv = example_estimator(max_epochs), TimeSeriesSplit(2)
    scoring = {k: SCORERS[k] for k in ("neg_mae", "accuracy")}
    n = int(np.prod([len(v) for v in grid.values()]))
    print(f"synthetic recording ({len(X)} frames), {max_epochs} epochs, {n} settings x "
          f"{cv.n_splits} folds, then the best with seeds {', '.join(map(str, seeds[1:]))}",
          flush=True)
    tic = time.perf_counter()
    search = GridSearchCV(est, grid, scoring=scoring, refit=False, cv=cv).fit(X, y)
    res = search.cv_results_
    settings, mae, acc = res["params"], -res["mean_test_neg_mae"], res["mean_test_accuracy"]
    best = int(np.argmin(mae))
    header = f"{'setting':58s} {'MAE':>7s} {'acc':>7s}"
    print(header + "\n" + "-" * len(header))
    for i, p in enumerate(settings):
        text = ", ".join(f"{k}={v}" for k, v in p.items()) + (" (best)" if i == best else "")
        print(f"{text:58s} {mae[i]:7.4f} {acc[i]:7.4f}")
    seed_mae, seed_acc = [mae[best]], [acc[best]]
    for seed in seeds[1:]:
        r = cross_validate(clone(est).set_params(**settings[best], random_state=seed), X, y,
                           cv=cv, scoring=scoring)
        seed_mae.append(-r["test_neg_mae"].mean())
        seed_acc.append(r["test_accuracy"].mean())
        print(f"{'best, seed ' + str(seed):58s} {seed_mae[-1]:7.4f} {seed_acc[-1]:7.4f}")
    print()
    for line in (spread_lines(settings, mae, best, seed_mae, "MAE")
                 + spread_lines(settings, acc, best, seed_acc, "accuracy")):
        print(line)
    print(f"({time.perf_counter() - tic:.0f} s)")


def logs_protocol(logs, max_epochs, quick):
    """The one-at-a-time variations of the default on the shared real logs."""
    for name in logs:
        path = os.path.join(DATA, name)
        if not os.path.exists(path):
            print(f"{name}: not found in {DATA}, skipped")
            continue
        X, y = load_recording(path)
        split = Split(X, y)
        print(f"\n{name}: {len(X)} frames, test frames {split.parts[2].start}-{len(X) - 1}"
              + (" (--quick: 2 epochs)" if quick else ""), flush=True)
        header = f"{'setting':26s} {'1 s MAE':>8s} {'dMAE':>8s} {'acc':>6s} {'dacc':>7s}  note"
        print(header + "\n" + "-" * len(header), flush=True)
        base = [score(split, {}, seed, max_epochs) for seed in SEEDS]
        mae0, acc0 = base[0][0], base[0][1]
        for seed, (mae, acc, note) in zip(SEEDS, base):
            print(f"{'default, seed ' + str(seed):26s} {mae:8.4f} {mae - mae0:+8.4f} {acc:6.3f} "
                  f"{acc - acc0:+7.3f}  {note}", flush=True)
        spread_mae = np.ptp([b[0] for b in base])
        spread_acc = np.ptp([b[1] for b in base])
        print(f"{'seed spread (max-min)':26s} {'':8s} {spread_mae:8.4f} {'':6s} {spread_acc:7.3f}")
        matters = {"MAE": set(), "accuracy": set()}
        for key, value in VARIATIONS:
            mae, acc, note = score(split, {key: value}, 0, max_epochs)
            flag = ("m" if abs(mae - mae0) > spread_mae else "-") + ("a" if abs(acc - acc0) > spread_acc else "-")
            for kind, hit in zip(("MAE", "accuracy"), flag):
                if hit != "-":
                    matters[kind].add(key)
            print(f"{key + '=' + format(value, 'g'):26s} {mae:8.4f} {mae - mae0:+8.4f} {acc:6.3f} "
                  f"{acc - acc0:+7.3f} {flag} {note}", flush=True)
        for kind, keys in matters.items():
            print(f"{kind} moved beyond the seed spread on {name} by: {sorted(keys) or 'none'}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--param", action="append", type=parse_param, metavar="NAME=V1/V2",
                        help="a searched parameter and its values (repeatable); default: the "
                             "grid of issue 29")
    parser.add_argument("--epochs", type=int, default=2, help="max_epochs of the synthetic search")
    parser.add_argument("--logs", nargs="?", const=",".join(LOGS), default=None,
                        help="the real-log protocol instead, on these comma-separated logs "
                             "(all shared logs without a value)")
    parser.add_argument("--quick", action="store_true", help="real logs: 2 epochs, first log only")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.logs is None:
        synthetic_search(dict(args.param) if args.param else ISSUE_GRID, args.epochs)
        return
    logs = args.logs.split(",")[: 1 if args.quick else None]
    logs_protocol(logs, 2 if args.quick else None, args.quick)


if __name__ == "__main__":
    main()
