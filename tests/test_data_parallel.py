"""AcceleratedGMoERegressorClassifier: a real 2-process training on the CPU (gloo) trains as one
process does, and leaves an ordinary model.

The 2-process run is ``accelerate launch`` of tests/data_parallel_script.py; what it is compared
with is GMoERegressorClassifier fitted here on the same frames.
"""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from sklearn_gmoe import GMoERegressorClassifier, load, save
from sklearn_gmoe.data_parallel import AcceleratedGMoERegressorClassifier
from sklearn_gmoe.online import OnlinePredictor

sys.path.insert(0, str(Path(__file__).parent))
from data_parallel_script import PARAMS, recordings  # noqa: E402

SCRIPT = Path(__file__).parent / "data_parallel_script.py"


@pytest.fixture(scope="module")
def one_thread():
    """numpy's BLAS on one thread, as in the launched processes (torch is, for every test):
    on a busy 2-core machine its threads wait on each other, a fit then takes ten times
    longer."""
    with threadpool_limits(limits=1):
        yield


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def launched(tmp_path_factory):
    """The reports of the two processes of ``accelerate launch`` of the script, and its folder."""
    pytest.importorskip("accelerate")
    out = tmp_path_factory.mktemp("data_parallel")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "ACCELERATE_USE_CPU": "1",
           "ACCELERATE_CONFIG_FILE": str(out / "no_config.yaml")}  # no machine's accelerate config
    command = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu",
               "--num_processes", "2", "--num_machines", "1", "--mixed_precision", "no",
               "--dynamo_backend", "no", "--main_process_port", str(_free_port()),
               str(SCRIPT), str(out), "2"]
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    reports = [json.loads((out / f"process{i}.json").read_text()) for i in range(2)]
    forecasts = [np.load(out / f"process{i}.npz") for i in range(2)]
    return reports, forecasts, out


@pytest.fixture(scope="module")
def one_process(one_thread):
    """GMoERegressorClassifier on the same frames, with the same seed."""
    (X, y, groups), _ = recordings()
    return GMoERegressorClassifier(**PARAMS).fit(X, y, groups)


def test_one_process_trains_as_the_estimator(one_thread, one_process):
    pytest.importorskip("accelerate")
    (X, y, groups), (X_test, _) = recordings()
    est = AcceleratedGMoERegressorClassifier(**PARAMS).fit(X, y, groups)
    plain = one_process
    assert est.accelerator.num_processes == 1
    for a, b in zip(est.predict(X_test, return_std=True), plain.predict(X_test, return_std=True)):
        np.testing.assert_array_equal(a, b)
    assert [row["valid_loss"] for row in est.history] == [row["valid_loss"] for row in plain.history]
    np.testing.assert_array_equal(est.to_estimator().predict(X_test), plain.predict(X_test))
    with pytest.raises(ValueError, match=r"save\(model.to_estimator\(\), path\)"):
        save(est, "model.safetensors")


def test_one_process_with_the_forest_gate_trains_as_the_estimator(one_thread):
    # the default's action model: fitted outside the network, its log-probabilities travel
    # beside the windows through the accelerated data loader
    pytest.importorskip("accelerate")
    (X, y, groups), (X_test, _) = recordings()
    params = {**PARAMS, "gate": "forest", "gate_window": 50}
    est = AcceleratedGMoERegressorClassifier(**params).fit(X, y, groups)
    plain = GMoERegressorClassifier(**params).fit(X, y, groups)
    for a, b in zip(est.predict(X_test, return_std=True), plain.predict(X_test, return_std=True)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(est.predict_proba(X_test), plain.predict_proba(X_test))
    np.testing.assert_array_equal(est.to_estimator().predict_proba(X_test), plain.predict_proba(X_test))


def test_two_processes_run(launched):
    reports, _, _ = launched
    assert sorted(report["process_index"] for report in reports) == [0, 1]
    assert all(report["num_processes"] == 2 for report in reports)
    assert all(report["distributed_type"] == "DistributedType.MULTI_CPU" for report in reports)


def test_each_process_trains_on_its_half_of_every_batch(launched, one_process):
    reports, _, _ = launched
    plain = one_process
    steps = [len([b for b in row["batches"] if "train_batch_size" in b]) for row in plain.history]
    n_windows = sum(b["train_batch_size"] for b in plain.history[0]["batches"] if "train_batch_size" in b)
    for report in reports:
        # as many steps an epoch as one process, each of half the batch
        assert [len(sizes) for sizes in report["train_batch_sizes"]] == steps
        assert all(size == plain.batch_size // 2 for sizes in report["train_batch_sizes"] for size in sizes)
    for first, second in zip(reports[0]["windows"], reports[1]["windows"]):
        # together, every training window; shared, at most the filling of the last batch
        assert len(set(first) | set(second)) == n_windows
        assert len(set(first) & set(second)) < plain.batch_size


def test_every_process_holds_the_same_model(launched):
    reports, forecasts, _ = launched
    np.testing.assert_array_equal(forecasts[0]["motion"], forecasts[1]["motion"])
    np.testing.assert_array_equal(forecasts[0]["std"], forecasts[1]["std"])
    assert reports[0]["valid_loss"] == reports[1]["valid_loss"]


def test_two_processes_forecast_as_one(launched, one_process):
    """Within seed noise of one process: over seeds 0-3 of one process, the held-out MAE spans
    0.0008, the accuracy 0.009 and the validation loss after each epoch 0.03 and 0.055; the
    two processes are within 0.002, 0.02 and 0.06 of seed 0 (measured: 0.0002, 0.0014, 0.008
    and 0.011). A model other than one process's (an untrained or diverging network, a closed
    form of part of the frames, a process that trains alone) is not."""
    reports, _, _ = launched
    (_, _, _), (X_test, y_test) = recordings()
    metrics = one_process.evaluate(X_test, y_test)
    assert abs(reports[0]["mae"] - metrics["mae"]) < 0.002
    assert abs(reports[0]["accuracy"] - metrics["accuracy"]) < 0.02
    one = [row["valid_loss"] for row in one_process.history]
    np.testing.assert_allclose(reports[0]["valid_loss"], one, atol=0.06)


def test_the_saved_model_is_an_ordinary_one(launched):
    _, forecasts, out = launched
    (_, _, _), (X_test, _) = recordings()
    model = load(out / "model.safetensors")
    assert type(model) is GMoERegressorClassifier
    motion, std = model.predict(X_test, return_std=True)
    np.testing.assert_array_equal(motion, forecasts[0]["motion"])
    np.testing.assert_array_equal(std, forecasts[0]["std"])
    predictor = OnlinePredictor(model)
    online = [predictor.step(X_test.iloc[t]).motion for t in range(10)]
    np.testing.assert_allclose(online, motion[:10], rtol=1e-4, atol=1e-4)


def test_errors_of_a_launch(launched):
    reports, _, _ = launched
    for report in reports:
        assert "given different frames" in report["errors"]["frames"]
        assert "batch_size=33" in report["errors"]["batch_size"]
        assert "multiple of 2" in report["errors"]["batch_size"]


def test_a_process_whose_accelerator_trains_alone(monkeypatch):
    accelerate = pytest.importorskip("accelerate")
    (X, y, groups), _ = recordings()
    est = AcceleratedGMoERegressorClassifier(**PARAMS, accelerator=accelerate.Accelerator(cpu=True))
    monkeypatch.setenv("WORLD_SIZE", "2")  # launched as 2 processes
    with pytest.raises(ValueError, match="one of 2 launched.*ACCELERATE_USE_CPU=1"):
        est.fit(X, y, groups)


def test_without_accelerate(monkeypatch):
    monkeypatch.setitem(sys.modules, "accelerate", None)  # import accelerate fails
    (X, y, groups), _ = recordings()
    with pytest.raises(ImportError, match=r'pip install "sklearn-gmoe\[accelerate\]"'):
        AcceleratedGMoERegressorClassifier(**PARAMS).fit(X, y, groups)
