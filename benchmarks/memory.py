"""Peak memory of predict and evaluate on a 1-hour recording, next to the size of what they return.

Each measurement runs in a fresh process (peak RSS during the call, reset just before it through
``/proc/self/clear_refs``, minus the RSS before the call),
with a GMoE forecasting the paper's 78 targets over 25 steps (its weights fitted briefly on two
minutes: memory does not depend on them).

    python benchmarks/memory.py [--minutes 60]

Reference (predictions and metrics computed on the whole recording at once instead of chunk by
chunk, same script on the development machine): predict 4.65 GB for a 1.31 GB output, evaluate
3.50 GB to return five numbers.
"""

import argparse
import multiprocessing

REFERENCE = {"predict": "4.65 GB", "evaluate": "3.50 GB"}


def _status_mib(field):
    """``VmRSS`` (now) or ``VmHWM`` (peak since the last reset) of this process, MiB."""
    with open("/proc/self/status") as handle:
        line = next(line for line in handle if line.startswith(field))
    return int(line.split()[1]) / 1024


def _measure(method, minutes, queue):
    import numpy as np
    import torch

    from sklearn_gmoe import GMoERegressorClassifier
    from sklearn_gmoe.channels import PAPER_TARGETS
    from sklearn_gmoe.datasets import make_recording

    torch.set_num_threads(2)
    X, y = make_recording(duration=120.0, random_state=0)
    est = GMoERegressorClassifier(targets=PAPER_TARGETS, max_epochs=1, random_state=0).fit(X, y)
    X, y = make_recording(duration=60.0 * minutes, random_state=1)
    with open("/proc/self/clear_refs", "w") as handle:
        handle.write("5")  # the peak starts again from the present
    before = _status_mib("VmRSS")
    out = est.predict(X) if method == "predict" else est.evaluate(X, y)
    peak = _status_mib("VmHWM")
    size = out.nbytes / 2**20 if isinstance(out, np.ndarray) else 0.0
    queue.put((len(X), max(peak - before, 0.0), size))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    args = parser.parse_args(argv)
    context = multiprocessing.get_context("spawn")
    for method in ("predict", "evaluate"):
        queue = context.Queue()
        process = context.Process(target=_measure, args=(method, args.minutes, queue))
        process.start()
        frames, peak, size = queue.get()
        process.join()
        print(f"{method:9s} {frames:,} frames: peak {peak / 1024:5.2f} GB above the recording "
              f"and the model, output {size / 1024:5.2f} GB   [before: {REFERENCE[method]}]",
              flush=True)


if __name__ == "__main__":
    main()
