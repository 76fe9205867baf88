"""Which parameters of the default GMoE matter: one-at-a-time variations against seed noise.

Protocol. On each shared real lifting log (``../shared/data/``, skipped with a message when
absent), split in time 70/20/10 as ``benchmarks/quality.py`` does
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

Run: ``OMP_NUM_THREADS=1 python benchmarks/search.py`` (``--quick``: 2 epochs, first log only;
``--logs`` picks log file names). Run time on 2 shared cores: about 30 s a fit, 13 fits a log:
7 min for lifting_2022_04_19, about 13 min for lifting_2022_05_11; ``--quick`` 1.5 min.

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
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from quality import DATA, HORIZON, LOGS, Split, network_row, row  # noqa: E402

from sklearn_gmoe import GMoERegressorClassifier  # noqa: E402

SEEDS = (0, 1, 2)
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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", default=",".join(LOGS), help="comma-separated log file names")
    parser.add_argument("--quick", action="store_true", help="2 epochs, first log only")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    max_epochs = 2 if args.quick else None
    logs = args.logs.split(",")[: 1 if args.quick else None]
    for name in logs:
        path = os.path.join(DATA, name)
        if not os.path.exists(path):
            print(f"{name}: not found in {DATA}, skipped")
            continue
        from sklearn_gmoe.datasets import load_recording
        X, y = load_recording(path)
        split = Split(X, y)
        print(f"\n{name}: {len(X)} frames, test frames {split.parts[2].start}-{len(X) - 1}"
              + (" (--quick: 2 epochs)" if args.quick else ""), flush=True)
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


if __name__ == "__main__":
    main()
