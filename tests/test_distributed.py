"""A search distributed by Dask over worker processes gives the in-process search's results."""

import numpy as np
import pytest
import torch
from sklearn.model_selection import GridSearchCV, TimeSeriesSplit

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.datasets import make_recording

distributed = pytest.importorskip("distributed")


def test_a_search_on_a_local_dask_cluster_gives_the_in_process_results():
    import joblib

    X, y = make_recording(duration=30.0, random_state=0)
    est = GMoERegressorClassifier(window=3, horizon=4, targets=["l_shoe_fz", "r_shoe_fz"],
                                  gate_hidden=(8,), expert_hidden=4, max_epochs=1, random_state=0)
    grid = {"b2": [0.1, 1.0], "expert_hidden": [4, 6]}
    # the workers run one torch thread each: the same arithmetic in-process
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        local = GridSearchCV(est, grid, cv=TimeSeriesSplit(2)).fit(X, y)
    finally:
        torch.set_num_threads(threads)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        with joblib.parallel_backend("dask"):
            remote = GridSearchCV(est, grid, cv=TimeSeriesSplit(2)).fit(X, y)
        # two worker processes, besides this one
        assert len(client.scheduler_info()["workers"]) == 2
    for key, value in local.cv_results_.items():
        if not key.endswith("_time"):
            np.testing.assert_array_equal(remote.cv_results_[key], value, err_msg=key)
    assert remote.best_params_ == local.best_params_
