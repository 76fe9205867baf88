"""Training and prediction speed of the paper configuration, on one CPU thread.

Prints each figure beside the reference of issue #2:

- one training epoch over 8,000 windows at each model's batch size (target: at most 5 s; references measured on
  this machine class: a plain PyTorch port with a Python loop over 4 experts 8.0 s, the same
  network in Keras 9.1 s);
- ``predict`` + ``predict_proba`` on a single 5-frame window through the public API (target: at
  most 3 ms; the paper reports 30 ms per step, Keras here about 65 ms).

Run: ``python benchmarks/bench_core.py`` (about a minute). Timings are medians of repeats.
"""

import time

import numpy as np
import torch

from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.datasets import make_recording


def paper_targets(X):
    return [c for c in X.columns if c.endswith("_val") or "shoe" in c]


def epoch_seconds(estimator_class, X, y, epochs=3, **params):
    """Median epoch duration from skorch's history (training and validation passes)."""
    params = {**params, "max_epochs": epochs, "validation_fraction": 0.0}
    est = estimator_class(**params, targets=paper_targets(X), random_state=0)
    est.fit(X, y)
    return float(np.median(est.history_[:, "dur"])), est


def single_window_ms(est, X, repeats=300):
    window = X.iloc[: est.window]
    for _ in range(20):
        est.predict(window), est.predict_proba(window)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        est.predict(window)
        est.predict_proba(window)
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main():
    torch.set_num_threads(1)
    # 8,000 training windows: 8,029 frames minus the window and horizon at the ends
    X, y = make_recording(duration=(8000 + 29) / 25.0, random_state=0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread, {len(X)} frames")
    for name, params in (("GMoE (default)", {}), ("GMoE (PAPER_GMOE)", PAPER_GMOE)):
        seconds, gmoe = epoch_seconds(GMoERegressorClassifier, X, y, **params)
        print(f"{name} ({gmoe.n_parameters_ / 1e6:.2f} M trainable parameters) epoch over 8,000 "
              f"windows, batch {gmoe.batch_size}: {seconds:.2f} s   [target <= 5 s; the paper network 6.1 s "
              f"before; plain PyTorch port 8.0 s, Keras 9.1 s]")
        latency = single_window_ms(gmoe, X)
        print(f"{name} predict + predict_proba, one {gmoe.window}-frame window: {latency:.2f} ms   "
              f"[target <= 3 ms; paper 30 ms, Keras 65 ms]")
    seconds, lstm = epoch_seconds(LSTMRegressorClassifier, X, y, epochs=1)
    print(f"LSTM baseline ({lstm.n_parameters_ / 1e6:.2f} M parameters) epoch: {seconds:.2f} s   [no target]")
    latency = single_window_ms(lstm, X, repeats=100)
    print(f"LSTM baseline predict + predict_proba, one window: {latency:.2f} ms   [no target]")


if __name__ == "__main__":
    main()
