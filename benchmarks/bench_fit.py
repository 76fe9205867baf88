"""Fit time and peak memory of the default GMoE against the number of frames (issue 30).

What it measures: ``GMoERegressorClassifier(targets=[the six channels], horizon=25,
random_state=0)`` (the default otherwise; ``--max-epochs`` caps it) fitted with ``groups`` =
session on the first sessions of the 20 real people of ``../shared/data/hapt/`` (read by
``people.load_sessions``, persons and sessions in order), whole sessions up to the number of
frames closest to each size of ``--sizes``. Each size runs in a fresh subprocess (its peak RSS,
``ru_maxrss`` of that child by ``os.wait4``, is the peak memory of imports, data and fit
together; ``VmHWM`` before the fit says how much of it the imports and data are), with
``torch.set_num_threads(--threads)`` (and ``OMP_NUM_THREADS`` etc. set to it when unset).

One line per size: sessions, frames, windows (training + validation), epochs run (and the best),
fit seconds, seconds per epoch (the mean of ``history_[:, 'dur']``), the spreads' epochs, peak
memory, and the growth of the fit time from the previous size: the exponent
``log(t2 / t1) / log(n2 / n1)`` (1: linear in the frames, 2: quadratic).

Then where each fit's time went, timed by wrapping, in the benchmark's process only, the
package's functions at the module attribute their caller reads (``sklearn_gmoe.estimator``'s
``fit_logistic``, ``fit_ridge``, ``ridge_fold_errors``, ``initialize_spread``, ``fit_spread``,
``calibrate``; ``sklearn_gmoe.uncertainty._spread_inputs``; ``sklearn_gmoe.base.WindowDataset``)
and the estimator's methods on its class (``_choose_window``, ``_initialize_from_data``,
``_after_training``, ``initialize``, ``_samples``, ``_targets``, skorch's ``fit_loop``,
``run_single_epoch``, ``notify``, and its iterators, whose batch fetches are the data
loading). Nested phases are indented; each share is of the whole fit. ``prepare, other`` is the
rest of ``fit`` (checks, scaler, unit conversion); ``fit_loop, other`` the rest of skorch's
loop. A last table gives each phase's seconds at every size and its growth exponent from the
first size to the last (two sizes at least; the smallest, one session, is validated in time,
the others leave each session out in turn).

Run (the machine's other work inflates the times: the header gives the load average)::

    OMP_NUM_THREADS=1 python benchmarks/bench_fit.py                      # 10k, 30k, 100k
    OMP_NUM_THREADS=1 python benchmarks/bench_fit.py --sizes 10000,30000 --max-epochs 2
    python benchmarks/bench_fit.py --sizes 370000                         # about 7 minutes
    python benchmarks/bench_fit.py --device cuda --threads 4
    python benchmarks/bench_fit.py --sizes 30000 --params '{"batch_size": 256, "lr": 8e-4}'

Without the data the benchmark says so and exits 0; ``--device cuda`` without CUDA says so and
exits 0.

Measured output of the default (``OMP_NUM_THREADS=1 python benchmarks/bench_fit.py --sizes
370000``, 1 thread, the 2-core development machine, load average 2 to 2.7)::

    reference: 1,226 s for 100k frames (6 people, best epoch 6), over an hour for 370k; target: 370k frames under 600 s, peak < 4 GB
      frames sess  windows  epochs    fit s    cpu s  s/epoch spread ep  peak MB  growth g/epoch
      365252   41   363243  26(21)    403.3    376.3     10.4        12     2944

    share of the fit (403.3 s; its breakdown, summed up)
      training epochs                55.9 %     validation passes            11.3 %
      prepare (the forest gate)       9.9 %     fit_spread (after training)  13.8 %
      _choose_window (ridge folds)    5.6 %     data loading (batches)        6.3 %

With ``--params '{"gate": "network", "gate_standardize": "fit"}'``: 545.0 s, 40 epochs (best
37), peak 2605 MB.

The same fit before the logistic path's bound of 50,000 windows (the rest as above, a load of 2
to 4): 842.5 s, 393 s of it the two logistic fits. Before ``epoch_windows`` and the batch of 128
(batch 32, every window an epoch; a load of 4 to 5 from other work): 10k frames 370.6 s (31
epochs), 30k 335.1 s (6 epochs, best 1), 100k stopped unfinished after 1,261 s.
"""

import argparse
import functools
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REFERENCE = ("reference: 1,226 s for 100k frames (6 people, best epoch 6), over an hour for "
             "370k; target: 370k frames under 600 s, peak < 4 GB")
DEFAULT_SIZES = "10000,30000,100000"
RESULT = "BENCH_FIT_RESULT "
LEGEND = ("epochs: run (best); cpu s: the fit's CPU time, all threads (a busy machine inflates "
          "fit s, not cpu s); growth: log(t2/t1)/log(n2/n1) of the fit time from the previous "
          "size; g/epoch: the same of s/epoch")


# ---------------------------------------------------------------------------- the child: one fit
class _Timer:
    """Cumulative wall time per phase; phases nest (``a/b``: b while in a)."""

    def __init__(self, sync=None):
        self.seconds, self.calls, self.stack, self.sync = {}, {}, [], sync

    def wrap(self, name, fn):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            return self.run(name, fn, *args, **kwargs)
        return timed

    def run(self, name, fn, *args, **kwargs):
        self.stack.append(name)
        key = "/".join(self.stack)
        if self.sync:
            self.sync()
        tic = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            if self.sync:
                self.sync()
            self.seconds[key] = self.seconds.get(key, 0.0) + time.perf_counter() - tic
            self.calls[key] = self.calls.get(key, 0) + 1
            self.stack.pop()


class _TimedIterator:
    """An iterator (skorch's DataLoader) whose batch fetches are timed as ``name``."""

    def __init__(self, iterator, timer, name):
        self._iterator, self._timer, self._name = iterator, timer, name

    def __len__(self):
        return len(self._iterator)

    def __getattr__(self, attr):
        return getattr(self._iterator, attr)

    def __iter__(self):
        it = iter(self._iterator)
        while True:
            try:
                batch = self._timer.run(self._name, next, it)
            except StopIteration:
                return
            yield batch


def _instrument(timer):
    """Timing wrappers around the phases of ``GMoERegressorClassifier.fit`` (this process only)."""
    from sklearn_gmoe import GMoERegressorClassifier, base, estimator, uncertainty

    cls = GMoERegressorClassifier
    for name in ("fit_logistic", "fit_ridge", "ridge_fold_errors", "initialize_spread",
                 "fit_spread", "calibrate"):
        if hasattr(estimator, name):
            setattr(estimator, name, timer.wrap(name, getattr(estimator, name)))
    if hasattr(uncertainty, "_spread_inputs"):  # the states and weights the spreads read
        uncertainty._spread_inputs = timer.wrap("spread inputs (network forward)",
                                                uncertainty._spread_inputs)
    if hasattr(base, "WindowDataset"):
        base.WindowDataset = timer.wrap("WindowDataset (tensors)", base.WindowDataset)
    methods = {"_samples": "windows (_samples)", "_targets": "targets (_targets)",
               "initialize": "initialize (network)", "_choose_window": "_choose_window",
               "_initialize_from_data": "_initialize_from_data", "fit_loop": "fit_loop",
               "_after_training": "_after_training"}
    for method, label in methods.items():
        if hasattr(cls, method):
            setattr(cls, method, timer.wrap(label, getattr(cls, method)))

    run_single_epoch = cls.run_single_epoch

    def timed_epoch(self, iterator, training, prefix, step_fn, **kwargs):
        name = "training epochs" if training else "validation passes"
        return timer.run(name, run_single_epoch, self, iterator, training, prefix, step_fn, **kwargs)

    cls.run_single_epoch = timed_epoch

    get_iterator = cls.get_iterator

    def timed_iterator(self, dataset, training=False):
        iterator = get_iterator(self, dataset, training=training)
        return _TimedIterator(iterator, timer, "data loading (batches)")

    cls.get_iterator = timed_iterator

    notify = cls.notify

    def timed_notify(self, method_name, **kwargs):
        if method_name in ("on_batch_begin", "on_batch_end"):
            name = "callbacks per batch (EMA, ...)"
        elif method_name in ("on_epoch_begin", "on_epoch_end"):
            name = "callbacks per epoch (scores, stopping)"
        else:
            name = f"callbacks {method_name}"
        return timer.run(name, notify, self, method_name, **kwargs)

    cls.notify = timed_notify
    return cls


def _vm(field):
    try:
        with open("/proc/self/status") as handle:
            line = next(line for line in handle if line.startswith(field))
        return int(line.split()[1]) / 1024
    except (OSError, StopIteration):
        return float("nan")


def _child(args):
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    sys.path.insert(0, HERE)
    import people  # benchmarks/people.py: the loader of the HAPT files

    timer = _Timer(torch.cuda.synchronize if args.device == "cuda" else None)
    cls = _instrument(timer)

    tic = time.perf_counter()
    lengths, persons = [], 0
    sessions = []
    n_persons = len({f.split("_exp")[0] for f in os.listdir(people.DATA) if f.startswith("hapt_user")})
    while persons < n_persons:  # enough persons for the size (about 18,000 frames a person)
        persons = min(n_persons, max(persons + 1, math.ceil(args.child / 17000) + 1))
        sessions = people.load_sessions(people.DATA, persons=persons)
        if sum(len(X) for _, _, X, _ in sessions) >= args.child:
            break
    lengths = np.cumsum([len(X) for _, _, X, _ in sessions])
    k = int(np.argmin(np.abs(lengths - args.child))) + 1  # whole sessions, closest to the size
    sessions = sessions[:k]
    import pandas as pd

    n_people = len({person for person, *_ in sessions})

    X = pd.concat([X for _, _, X, _ in sessions])
    y = np.concatenate([labels for *_, labels in sessions])
    groups = np.repeat(np.arange(len(sessions)), [len(X) for _, _, X, _ in sessions])
    load_s = time.perf_counter() - tic
    del sessions  # the frames are in X

    windows = {}
    initialize_from_data = cls._initialize_from_data

    def count(self, train, valid):
        windows["train"], windows["valid"] = len(train), 0 if valid is None else len(valid)
        return initialize_from_data(self, train, valid)

    cls._initialize_from_data = count
    params = {**({"max_epochs": args.max_epochs} if args.max_epochs else {}),
              **json.loads(args.params or "{}")}
    est = cls(targets=people.CHANNELS, horizon=25, random_state=0, device=args.device, **params)
    hwm_before = _vm("VmHWM")
    if args.device == "cuda":
        torch.cuda.reset_peak_memory_stats()
    cpu = time.process_time()
    timer.run("fit", est.fit, X, y, groups=groups)
    cpu = time.process_time() - cpu  # the CPU time of the fit, every thread
    history = est.history_
    result = {
        "size": args.child, "sessions": int(k), "persons": n_people, "frames": len(X),
        "windows": windows.get("train", 0) + windows.get("valid", 0),
        "train_windows": windows.get("train", 0), "valid_windows": windows.get("valid", 0),
        "epochs": len(history), "best_epoch": est.best_epoch(),
        "dur_sum": float(np.sum(history[:, "dur"])), "load_s": load_s,
        "fit_s": timer.seconds["fit"], "fit_cpu_s": cpu, "spread_epochs": len(getattr(est, "spread_history_", None) if getattr(est, "spread_history_", None) is not None else []),
        "linear_window": getattr(est, "linear_window_", None),
        "validation": getattr(est, "validation_", None),
        "hwm_before_mib": hwm_before, "hwm_mib": _vm("VmHWM"),
        "cuda_peak_mib": (torch.cuda.max_memory_allocated() / 2 ** 20 if args.device == "cuda" else None),
        "seconds": timer.seconds, "calls": timer.calls,
        "threads": torch.get_num_threads(),
    }
    print(RESULT + json.dumps(result, default=lambda o: o.item() if hasattr(o, "item") else str(o)),
          flush=True)


# ---------------------------------------------------------------------------- the parent: the table
def _run_size(size, args):
    env = dict(os.environ)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env.setdefault(name, str(args.threads))
    command = [sys.executable, os.path.abspath(__file__), "--child", str(size), "--threads",
               str(args.threads), "--device", args.device]
    if args.max_epochs:
        command += ["--max-epochs", str(args.max_epochs)]
    if args.params:
        command += ["--params", args.params]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, env=env, text=True)
    out = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    lines = [line for line in out.splitlines() if line.startswith(RESULT)]
    if process.returncode or not lines:
        print(out)
        raise SystemExit(f"the fit of size {size} failed (exit status {process.returncode})")
    result = json.loads(lines[-1][len(RESULT):])
    result["peak_mib"] = usage.ru_maxrss / 1024  # KiB on Linux
    return result


def _exponent(t1, t2, n1, n2):
    if not (t1 > 0 and t2 > 0 and n2 != n1):
        return float("nan")
    return math.log(t2 / t1) / math.log(n2 / n1)


HEADER = (f"{'frames':>8} {'sess':>4} {'windows':>8} {'epochs':>7} {'fit s':>8} {'cpu s':>8} {'s/epoch':>8} "
          f"{'spread ep':>9} {'peak MB':>8} {'growth':>7} {'g/epoch':>7}")


def _row(r, previous):
    def per_epoch_of(result):
        return result["dur_sum"] / max(result["epochs"], 1)

    per_epoch = per_epoch_of(r)
    growth = ("" if previous is None
              else f"{_exponent(previous['fit_s'], r['fit_s'], previous['frames'], r['frames']):7.2f} "
                   f"{_exponent(per_epoch_of(previous), per_epoch, previous['frames'], r['frames']):7.2f}")
    epochs = f"{r['epochs']}({r['best_epoch']})"
    peak = r["peak_mib"] * 2 ** 20 / 1e6
    cpu = r.get("fit_cpu_s", float("nan"))  # runs saved before it have none
    return (f"{r['frames']:>8} {r['sessions']:>4} {r['windows']:>8} {epochs:>7} {r['fit_s']:8.1f} "
            f"{cpu:8.1f} {per_epoch:8.1f} {r['spread_epochs']:>9} {peak:8.0f} {growth:>7}")


def _tree(seconds):
    """The phases under ``fit``, as (depth, label, key), children after their parent, each
    level in the order of their seconds."""
    keys = [k for k in seconds if k.startswith("fit/")]
    children = {}
    for key in keys:
        children.setdefault(key.rsplit("/", 1)[0], []).append(key)
    out = []

    def walk(parent, depth):
        for key in sorted(children.get(parent, []), key=lambda k: -seconds[k]):
            out.append((depth, key.rsplit("/", 1)[1], key))
            walk(key, depth + 1)
    walk("fit", 0)
    return out


def _with_rest(seconds):
    """The phases and, for ``fit`` and ``fit/fit_loop``, what their timed children leave."""
    seconds = dict(seconds)
    for parent, label in (("fit", "prepare, other"), ("fit/fit_loop", "fit_loop, other")):
        if parent not in seconds:
            continue
        direct = [k for k in seconds if "/" in k and k.rsplit("/", 1)[0] == parent]
        seconds[f"{parent}/{label}"] = seconds[parent] - sum(seconds[k] for k in direct)
    return seconds


def _breakdown(r):
    seconds = _with_rest(r["seconds"])
    fit = seconds["fit"]
    print(f"\n{r['frames']} frames ({r['sessions']} sessions, validation={r['validation']}, "
          f"linear window {r['linear_window']}, {r['train_windows']} training + "
          f"{r['valid_windows']} validation windows): fit {fit:.1f} s; data files read in "
          f"{r['load_s']:.1f} s (outside the fit); epochs by history_ 'dur': {r['dur_sum']:.1f} s "
          f"({100 * r['dur_sum'] / fit:.0f} %); peak RSS {r['peak_mib']:.0f} MiB, "
          f"{r['hwm_before_mib']:.0f} MiB before the fit"
          + (f"; CUDA peak {r['cuda_peak_mib']:.0f} MiB" if r.get("cuda_peak_mib") else ""))
    for depth, label, key in _tree(seconds):
        calls = r["calls"].get(key)
        print(f"  {'  ' * depth}{label:<{44 - 2 * depth}} {seconds[key]:8.1f} s "
              f"{100 * seconds[key] / fit:5.1f} %" + (f"  ({calls} calls)" if calls else ""))


def _growth_table(results):
    first, last = results[0], results[-1]
    s0, s1 = _with_rest(first["seconds"]), _with_rest(last["seconds"])
    print(f"\nseconds per phase at each size; growth exponent from {first['frames']} to "
          f"{last['frames']} frames (1 = linear)")
    print(f"  {'phase':<52}" + "".join(f"{r['frames']:>9}" for r in results) + f"{'growth':>8}")
    for depth, label, key in _tree(s1):
        cells = "".join(f"{_with_rest(r['seconds']).get(key, 0.0):9.1f}" for r in results)
        growth = _exponent(s0.get(key, 0.0), s1[key], first["frames"], last["frames"])
        print(f"  {'  ' * depth}{label:<{52 - 2 * depth}}{cells}{growth:8.2f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default=DEFAULT_SIZES,
                        help="frames per fit, comma separated (370000: all 20 people, about 7 minutes)")
    parser.add_argument("--max-epochs", type=int, default=None, help="cap on the epochs (default: the estimator's)")
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    parser.add_argument("--params", default=None,
                        help='other estimator parameters, JSON (a lever: \'{"batch_size": 256, "lr": 8e-4}\')')
    parser.add_argument("--json", default=None, help="save the results to this file")
    parser.add_argument("--from-json", default=None,
                        help="print the tables of saved runs (--json files, comma separated) instead")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.child is not None:
        return _child(args)
    if args.from_json:
        results = []
        for path in args.from_json.split(","):
            with open(path) as handle:
                results += json.load(handle)
        results.sort(key=lambda r: r["frames"])
        print(REFERENCE)
        print(LEGEND)
        print(HEADER)
        for i, result in enumerate(results):
            print(_row(result, results[i - 1] if i else None))
        return _tables(results)
    data = os.path.join(HERE, "..", "..", "shared", "data", "hapt")
    if not os.path.isdir(data):
        print(f"no HAPT data at {os.path.normpath(data)}: nothing measured")
        return 0
    if args.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            print("--device cuda: torch.cuda.is_available() is False here; nothing measured")
            return 0
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    load = os.getloadavg()
    print(f"bench_fit: default GMoE, targets = the six HAPT channels, horizon 25, random_state 0, "
          f"max_epochs {args.max_epochs or 'default (early stopping)'}"
          + (f", params {args.params}" if args.params else "") + f"; device {args.device}, "
          f"{args.threads} thread(s), {os.cpu_count()} cores, load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start")
    print(REFERENCE)
    print(LEGEND)
    print(HEADER, flush=True)
    results = []
    for size in sizes:
        result = _run_size(size, args)
        print(_row(result, results[-1] if results else None), flush=True)
        results.append(result)
        if args.json:  # after each size: a later failure keeps what was measured
            with open(args.json, "w") as handle:
                json.dump(results, handle, indent=1)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end")
    return _tables(results)


def _tables(results):
    for result in results:
        _breakdown(result)
    if len(results) > 1:
        _growth_table(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
