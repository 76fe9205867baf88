"""A data-parallel training that tests/test_data_parallel.py launches as several processes.

    accelerate launch --multi_gpu --num_processes 2 tests/data_parallel_script.py OUT 2

Each process fits AcceleratedGMoERegressorClassifier on the same two recordings, checks that it
runs as one of the expected number of processes, and writes to the folder OUT what the test
compares (``process<i>.json``, ``process<i>.npz``): its process index, the windows of each of
its training steps, its history, its forecasts on a held-out recording (with their standard
deviation) and their metrics; the main process also saves the model (``model.safetensors``).
Then the errors of a launch: frames that differ between processes, a batch that does not split
among them.
"""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import torch
from skorch.callbacks import Callback

from sklearn_gmoe import save
from sklearn_gmoe.data_parallel import AcceleratedGMoERegressorClassifier
from sklearn_gmoe.datasets import make_recording, stack_recordings

#: The small network and training of the test (and of the estimator it is compared with); the
#: training's rates pinned, so that the tolerances measured with them hold whatever the defaults.
PARAMS = dict(gate="network", gate_hidden=(8,), expert_hidden=4, window=3, horizon=4,
              targets=["l_shoe_fz", "r_shoe_fz"], max_epochs=2, batch_size=32, lr=2e-4,
              gate_lr=6e-4, ema_decay=0.98, random_state=0)


def recordings():
    """The training frames (two recordings, with their groups) and a held-out recording."""
    X, y, groups = stack_recordings([make_recording(duration=30.0, random_state=seed) for seed in (1, 2)])
    return (X, y, groups), make_recording(duration=30.0, random_state=5)


class TrainingWindows(Callback):
    """Records, epoch by epoch, a digest of every window of this process's training steps."""

    def on_train_begin(self, net, **kwargs):
        self.epochs_ = []

    def on_epoch_begin(self, net, **kwargs):
        self.epochs_.append([])

    def on_batch_begin(self, net, batch=None, training=False, **kwargs):
        if training:
            windows = batch[0].cpu().numpy()
            self.epochs_[-1] += [hashlib.sha1(window.tobytes()).hexdigest() for window in windows]


def main(out, processes):
    torch.set_num_threads(1)
    out = Path(out)
    (X, y, groups), (X_test, y_test) = recordings()
    shares = TrainingWindows()
    est = AcceleratedGMoERegressorClassifier(**PARAMS, callbacks=[("shares", shares)]).fit(X, y, groups)
    accelerator = est.accelerator
    assert accelerator.num_processes == processes, (accelerator.num_processes, processes)
    rank = accelerator.process_index
    metrics = est.evaluate(X_test, y_test)
    motion, std = est.predict(X_test, return_std=True)
    np.savez(out / f"process{rank}.npz", motion=motion, std=std)
    report = {
        "process_index": rank,
        "num_processes": accelerator.num_processes,
        "distributed_type": str(accelerator.distributed_type),
        "mae": float(metrics["mae"]),
        "accuracy": float(metrics["accuracy"]),
        "windows": shares.epochs_,
        "train_batch_sizes": [[batch["train_batch_size"] for batch in row["batches"]
                               if "train_batch_size" in batch] for row in est.history],
        "valid_loss": [row["valid_loss"] for row in est.history],
    }
    if accelerator.is_main_process:
        save(est.to_estimator().set_params(callbacks=None), out / "model.safetensors")
    # The errors of a launch, which every process raises alike (no training starts).
    errors = {}
    own = slice(0, len(X) - 10 * rank)  # each process frames of its own
    for name, attempt in [("frames", lambda: est.fit(X.iloc[own], y.iloc[own], groups[own])),
                          ("batch_size", lambda: est.set_params(batch_size=33).fit(X, y, groups))]:
        try:
            attempt()
        except ValueError as error:
            errors[name] = str(error)
    report["errors"] = errors
    (out / f"process{rank}.json").write_text(json.dumps(report))
    accelerator.wait_for_everyone()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
