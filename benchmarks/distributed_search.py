"""Time of a GridSearchCV in one process and on a local Dask cluster of worker processes.

The same search (8 settings x 3 folds of a small GMoE on 4 minutes of the embedded recording)
runs in this process, then through joblib's Dask backend on a ``LocalCluster`` of ``--workers``
processes of one torch thread each; the script prints both times (and the cluster's start-up)
and whether ``cv_results_`` agree. Needs the extra ``sklearn-gmoe[distributed]``.

    python benchmarks/distributed_search.py [--workers 2]
"""

import argparse
import time

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    import joblib
    import torch
    from distributed import Client, LocalCluster
    from sklearn.model_selection import GridSearchCV, TimeSeriesSplit

    from sklearn_gmoe import GMoERegressorClassifier
    from sklearn_gmoe.datasets import make_recording

    torch.set_num_threads(1)  # as each worker: the same arithmetic, the same results
    X, y = make_recording(duration=240.0, random_state=0)
    est = GMoERegressorClassifier(horizon=10, targets=["l_shoe_fz", "r_shoe_fz"], gate_hidden=(64,),
                                  expert_hidden=16, max_epochs=2, random_state=0)
    grid = {"b1": [0.5, 1.0], "b2": [0.1, 0.5], "expert_hidden": [16, 32]}

    def search():
        return GridSearchCV(est, grid, cv=TimeSeriesSplit(3), refit=False)

    tic = time.perf_counter()
    local = search().fit(X, y)
    in_process = time.perf_counter() - tic
    tic = time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster):
        started = time.perf_counter() - tic
        tic = time.perf_counter()
        with joblib.parallel_backend("dask"):
            remote = search().fit(X, y)
        on_cluster = time.perf_counter() - tic
    same = all(np.array_equal(remote.cv_results_[k], v) for k, v in local.cv_results_.items()
               if not k.endswith("_time"))
    fits = len(local.cv_results_["params"]) * 3
    print(f"{fits} fits: in one process {in_process:.1f} s; on a local Dask cluster of "
          f"{args.workers} worker processes {on_cluster:.1f} s (+ {started:.1f} s to start it); "
          f"cv_results_ {'identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
