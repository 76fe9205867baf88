"""Why ``l1 = l2 = 0`` by default: the paper's 1e-2 weight penalties against none, measured.

Trains GMoE in the paper configuration on the embedded recording (480 s, 70/20/10 split in time)
with and without the paper's l1 = l2 = 1e-2 on every weight matrix, and prints the test metrics
of the paper's Table I (accuracy and MAE; the total loss includes the penalty, so it is shown
without it too). Run: ``python benchmarks/penalties.py [--seeds 2] [--max-epochs 40]``.
"""

import argparse

import torch

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.datasets import make_recording


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--max-epochs", type=int, default=40)
    args = parser.parse_args()
    torch.set_num_threads(2)
    X, y = make_recording(duration=480.0, random_state=0)
    targets = [c for c in X.columns if c.endswith("_val") or "shoe" in c]
    fit_end, n = round(0.9 * len(X)), len(X)
    print(f"{'penalty':>10} {'seed':>4} {'epochs':>6} {'accuracy':>8} {'mae':>6} {'L1+0.2 L2':>9} {'total':>7}")
    for penalty in (0.0, 1e-2):
        for seed in range(args.seeds):
            est = GMoERegressorClassifier(
                targets=targets, l1=penalty, l2=penalty, validation_fraction=2 / 9,
                max_epochs=args.max_epochs, random_state=seed,
            ).fit(X.iloc[:fit_end], y.iloc[:fit_end])
            m = est.evaluate(X.iloc[fit_end:n], y.iloc[fit_end:n])
            unpenalized = m["action_loss"] + 0.2 * m["mse"]
            print(f"{penalty:>10g} {seed:>4} {len(est.history_):>6} {m['accuracy']:>8.3f} {m['mae']:>6.3f} "
                  f"{unpenalized:>9.3f} {m['total_loss']:>7.3f}", flush=True)


if __name__ == "__main__":
    main()
