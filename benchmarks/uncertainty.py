"""Forecast uncertainty of the default GMoE on held-out data (issue #11).

For each recording (the two shared real logs, then the embedded synthetic one), the paper's
split in time: the default estimator trains on the first 70 % of the frames, stops early and
calibrates its spread on the next 20 % (``validation_fraction=2/9`` of the first 90 %) and is
scored on the last 10 %, on every test frame with a full horizon. Then across the logs: fitted
on the first 90 % of one log, scored on every frame of the other.

Prints, beside the targets of the issue:

- the empirical coverage of the 50 % and 90 % prediction intervals (``predict_interval``), over
  all targets, at horizon steps 1, 5, 10, 25 and over the horizon (targets 40-60 % and
  85-95 %), and the same for the uncalibrated mixture (``mean -+ z * std`` with the network's
  own spread and a normal ``z``) for comparison;
- whether the width means something: the mean absolute error of the forecasts whose predicted
  standard deviation is in its top decile over that of the bottom decile, within each horizon
  step and target channel (median over them; target >= 1.5), and pooled over steps and
  channels in the unit of ``evaluate`` (``error_scale_``: each target's standard deviation over
  the frames given to ``fit``);
- the motion MAE of ``predict`` (1 s horizon, in that unit), which is that of
  ``uncertainty=False`` by construction (checked here on the first log).

Run: ``python benchmarks/uncertainty.py`` (about 10 minutes on 2 cores).
"""

import argparse
import os
import time

import numpy as np
import torch
from scipy.stats import norm

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.datasets import load_recording, make_recording
from sklearn_gmoe.experiment import split_in_time

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
LOGS = ("lifting_2022_04_19_25hz.txt", "lifting_2022_05_11_25hz.txt")
STEPS = (1, 5, 10, 25)
COVERAGES = (0.5, 0.9)
TARGET = {0.5: "40-60 %", 0.9: "85-95 %"}


def recordings(synthetic=True):
    for name in LOGS:
        path = os.path.join(DATA, name)
        if os.path.exists(path):
            yield name[8:18], load_recording(path)
        else:
            print(f"{name}: not in {DATA}, skipped")
    if synthetic:
        yield "synthetic", make_recording(duration=480.0, random_state=0)


def truth(est, X):
    """The frames with a full window and horizon in ``X``, and their true future."""
    frames = np.arange(est.input_window_ - 1, len(X) - est.horizon)
    values = X[list(est.target_names_)].to_numpy(np.float64)
    return frames, values[frames[:, None] + np.arange(1, est.horizon + 1)]


def scores(est, X):
    frames, actual = truth(est, X)
    mean, std = est.predict(X, return_std=True)
    mean, std = mean[frames], std[frames]
    scale = est.error_scale_  # the unit of evaluate's errors
    error = np.abs(actual - mean)
    out = {"mae": float((error / scale).mean()), "n": len(frames), "targets": error.shape[2]}
    for coverage in COVERAGES:
        lower, upper = est.predict_interval(X, coverage=coverage)
        inside = (actual >= lower[frames]) & (actual <= upper[frames])
        out[coverage] = inside.mean(axis=(0, 2))
        out[f"inside {coverage}"] = inside.sum(axis=(0, 2))
        # uncalibrated: the network's own spread, a normal quantile
        raw = std / est.std_scale_[None, :, None] * norm.ppf(0.5 + coverage / 2)
        out[f"raw {coverage}"] = (error <= raw).mean(axis=(0, 2))
    ratios = np.empty(std.shape[1:])
    for k in range(std.shape[1]):
        for c in range(std.shape[2]):
            low, high = np.quantile(std[:, k, c], [0.1, 0.9])
            top, bottom = error[std[:, k, c] >= high, k, c], error[std[:, k, c] <= low, k, c]
            ratios[k, c] = top.mean() / max(bottom.mean(), 1e-12)
    out["ratio per step and channel"] = ratios
    out["ratio per step"] = np.array([_ratio(std[:, k] / scale, error[:, k] / scale)
                                      for k in range(std.shape[1])])
    out["ratio pooled"] = _ratio(std / scale, error / scale)
    return out


def _ratio(std, error):
    """Mean error where ``std`` is in its top decile over that in its bottom decile."""
    std, error = std.ravel(), error.ravel()
    low, high = np.quantile(std, [0.1, 0.9])
    return error[std >= high].mean() / error[std <= low].mean()


def report(name, out):
    print(f"  {name}: 1 s MAE {out['mae']:.4f} (SDs of the fit frames)")
    for coverage in COVERAGES:
        for kind in ("", "raw "):
            values = out[f"{kind}{coverage}" if kind else coverage]
            steps = " ".join(f"{values[k - 1]:.3f}" for k in STEPS)
            label = "calibrated" if not kind else "uncalibrated"
            print(f"    {coverage:.0%} interval, {label:12s} coverage at steps 1/5/10/25: {steps} | "
                  f"horizon {values.mean():.3f}   [target {TARGET[coverage]}]")
    print(f"    mean |error| where the std is in its top decile / bottom decile   [target >= 1.5]:"
          f" all forecasts {out['ratio pooled']:.2f}")
    for label, ratios in (("within each step, channels pooled", out["ratio per step"]),
                          ("within each step and channel (median over channels)",
                           np.median(out["ratio per step and channel"], axis=1))):
        print(f"      {label}: steps 1/5/10/25 {' '.join(f'{ratios[k - 1]:.2f}' for k in STEPS)}, "
              f"smallest {ratios.min():.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real-only", action="store_true", help="skip the synthetic recording")
    args = parser.parse_args()
    torch.manual_seed(0)
    fitted, test_scores = {}, {}
    print("Within each recording: train 70 %, stop early and calibrate on 20 %, test on 10 %")
    for name, (X, y) in recordings(synthetic=not args.real_only):
        train, valid, test = split_in_time(len(X))
        tic = time.perf_counter()
        est = GMoERegressorClassifier(validation_fraction=(valid.stop - train.stop) / valid.stop,
                                      random_state=0).fit(X.iloc[: valid.stop], y.iloc[: valid.stop])
        print(f"{name}: {len(X)} frames, fitted in {time.perf_counter() - tic:.0f} s "
              f"({len(est.history_)} epochs); std scale per step 1/25: {est.std_scale_[0]:.2f} "
              f"{est.std_scale_[-1]:.2f}")
        # the test windows read the validation frames before the test part, as the networks' do
        start = test.start - est.window + 1
        test_scores[name] = scores(est, X.iloc[start:])
        report("test part", test_scores[name])
        fitted[name] = (est, X, y)
        if name == LOGS[0][8:18]:
            plain = GMoERegressorClassifier(
                uncertainty=False, validation_fraction=est.validation_fraction, random_state=0,
            ).fit(X.iloc[: valid.stop], y.iloc[: valid.stop])
            same = np.array_equal(plain.predict(X.iloc[start:]), est.predict(X.iloc[start:]))
            print(f"  predict with uncertainty=False: identical forecasts: {same}")
    real = [name for name in fitted if name != "synthetic"]
    print("Rolling origin on the real logs: test blocks of 10 % at 70-80 %, 80-90 % and 90-100 % of "
          "each log, each model trained on the frames before the block (its last 20 % of the "
          "log for validation and calibration)")
    for name in real:
        X, y = fitted[name][1], fitted[name][2]
        folds = []
        for end in (0.8, 0.9, 1.0):
            stop, test_start = round(end * len(X)), round((end - 0.1) * len(X))
            valid_start = round((end - 0.3) * len(X))
            est = GMoERegressorClassifier(validation_fraction=(test_start - valid_start) / test_start,
                                          random_state=0).fit(X.iloc[:test_start], y.iloc[:test_start])
            folds.append(scores(est, X.iloc[test_start - est.window + 1 : stop]))
        for coverage in COVERAGES:
            per_fold = [f[coverage].mean() for f in folds]
            pooled = sum(f[f"inside {coverage}"].sum() for f in folds) / sum(
                f["n"] * f["targets"] * len(f[coverage]) for f in folds)
            print(f"  {name}: {coverage:.0%} interval coverage over the horizon, per block "
                  f"{' '.join(f'{c:.3f}' for c in per_fold)}, all blocks {pooled:.3f}   "
                  f"[target {TARGET[coverage]}]")
        ratios = [f["ratio pooled"] for f in folds]
        steps = np.min([f["ratio per step"] for f in folds], axis=0)
        print(f"  {name}: error ratio top/bottom std decile per block {' '.join(f'{r:.1f}' for r in ratios)}"
              f"; within each step, smallest over blocks and steps {steps.min():.2f}")
    if len(real) == 2:
        tests = [test_scores[name] for name in real]
        n = sum(t["n"] for t in tests)
        print(f"Both real logs' test parts together ({n} forecasts per step):")
        for coverage in COVERAGES:
            inside = sum(t[f"inside {coverage}"] for t in tests) / (n * tests[0]["targets"])
            print(f"    {coverage:.0%} interval coverage at steps 1/5/10/25: "
                  f"{' '.join(f'{inside[k - 1]:.3f}' for k in STEPS)} | horizon {inside.mean():.3f}"
                  f"   [target {TARGET[coverage]}]")
    if len(real) == 2:
        print("Across logs: fitted on one log, scored on every frame of the other")
        for source, target in (real, real[::-1]):
            report(f"{source} -> {target}", scores(fitted[source][0], fitted[target][1]))


if __name__ == "__main__":
    main()
