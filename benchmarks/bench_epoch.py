"""A training epoch of 8,000 windows, this checkout beside another one (issue 30).

What it measures: the median duration (skorch's ``history_[:, 'dur']``) of the epochs of
``GMoERegressorClassifier()`` (the default) and of ``GMoERegressorClassifier(**PAPER_GMOE)``,
each fitted for 3 epochs without a validation part on the same 8,029-frame synthetic recording
(8,000 training windows, the paper's 78 targets), one torch thread. Each measurement runs in a
fresh process; with ``--baseline DIR`` (another checkout of the package, e.g. ``git worktree
add /tmp/before <commit>``) the two checkouts run in turn, baseline first, ``--repeats`` times,
and the table gives each one's median and the median of the pairwise ratios (this / baseline).

Run::

    python benchmarks/bench_epoch.py                                 # this checkout alone
    python benchmarks/bench_epoch.py --baseline /tmp/before --repeats 3

Measured output (the 2-core development machine, one thread, load average about 1; the
baseline the package before the batch of 128)::

    model            baseline s         this s   ratio  target
    default          5.53 (b 32)     3.52 (b128)    0.65  <= 0.7
    PAPER_GMOE       5.51 (b 32)     5.70 (b 32)    1.03  recipe unchanged
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULT = "BENCH_EPOCH_RESULT "
TARGET = 0.7  # issue 30: at most 0.7 of the epoch before it


def _child():
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier
    from sklearn_gmoe.channels import PAPER_TARGETS
    from sklearn_gmoe.datasets import make_recording

    X, y = make_recording(duration=(8000 + 29) / 25.0, random_state=0)
    out = {}
    for name, params in (("default", {}), ("PAPER_GMOE", PAPER_GMOE)):
        est = GMoERegressorClassifier(**{**params, "max_epochs": 3, "validation_fraction": 0.0},
                                      targets=list(PAPER_TARGETS), random_state=0).fit(X, y)
        out[name] = {"epoch_s": float(np.median(est.history_[:, "dur"])),
                     "batch_size": est.batch_size,
                     "windows": int(sum(b["train_batch_size"] for b in est.history_[-1, "batches"]))}
    print(RESULT + json.dumps(out), flush=True)


def _run(path):
    env = {**os.environ, "PYTHONPATH": path, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, os.path.abspath(__file__), "--child"], env=env,
                          capture_output=True, text=True, cwd=path)
    lines = [line for line in done.stdout.splitlines() if line.startswith(RESULT)]
    if done.returncode or not lines:
        sys.exit(f"bench_epoch: the run in {path} failed:\n{done.stderr[-2000:]}")
    return json.loads(lines[-1][len(RESULT):])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=None, help="another checkout of the package to compare")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each checkout (default 3)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return _child()
    checkouts = ([("baseline", os.path.abspath(args.baseline))] if args.baseline else []) + [("this", ROOT)]
    runs = {name: [] for name, _ in checkouts}
    for _ in range(args.repeats):
        for name, path in checkouts:  # in turn: a drift of the machine's speed hits both
            runs[name].append(_run(path))
    load = os.getloadavg()[0]
    print(f"bench_epoch: one epoch of 8,000 windows, median of {args.repeats} fresh processes each, "
          f"1 thread; load average {load:.1f} at the end")
    header = f"{'model':12s} " + " ".join(f"{name + ' s':>14s}" for name, _ in checkouts)
    if args.baseline:
        header += f" {'ratio':>7s}  target"
    print(header)
    for model in ("default", "PAPER_GMOE"):
        cells = []
        for name, _ in checkouts:
            seconds = statistics.median(r[model]["epoch_s"] for r in runs[name])
            cells.append(f"{seconds:8.2f} (b{runs[name][0][model]['batch_size']:>3d})")
        line = f"{model:12s} " + " ".join(cells)
        if args.baseline:
            ratio = statistics.median(t[model]["epoch_s"] / b[model]["epoch_s"]
                                      for b, t in zip(runs["baseline"], runs["this"]))
            line += f" {ratio:7.2f}  " + (f"<= {TARGET}" if model == "default" else "recipe unchanged")
        print(line)
    print(f"b: batch size; every run trained on {runs['this'][0]['default']['windows']:,} windows "
          "an epoch")
    return 0


if __name__ == "__main__":
    sys.exit(main())
